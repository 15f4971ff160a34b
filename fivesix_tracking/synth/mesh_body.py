"""The person as a skinned triangle mesh: the CC0 MakeHuman body, fitted to a subject, dressed.

The mesh (``data/body_mesh.npz``, derived by ``tools/derive_body_mesh.py``; origin and licence in
``data/SOURCE.md``) is the MakeHuman base body decimated to about 7000 triangles with its skin
weights summed onto our 11 skinning bones (``synth.skinning``). Per sequence, :class:`MeshBody`
gives it a sex, age and weight (MakeHuman macro targets), fits it to the subject's height,
shoulder width, bone lengths, torso and limb girths (one affine map per bone, blended with the
skin weights), and dresses it:

- gown (actions 1-5): the torso and arms' surface stands off the body (smoothed, so the cloth
  bridges the body's hollows), a skirt (MakeHuman's skirt proxy, flared) down to mid-calf,
  the sleeves sag under the arm and fold along it, the skirt and the folds move with time; pink
  gloves over the last 9 cm of the forearm and the hand; trousers and shoes below;
- street clothes (action 6): shirt with long or short sleeves, trousers, bare skin elsewhere;
- hair: a dark layer over the top and back of the skull (thesis Fig. 3.19: black hair has no
  depth).

Surface labels follow each vertex's body region (``synth.labels``): the sleeve folds and the
gloves are arm, the skirt is torso, as in the capsule body (``body.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np
import scipy.sparse as sp

from ..joints import CHEST, HEAD, L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, NECK, R_ELBOW, R_SHOULDER, R_WRIST
from . import labels as L
from . import skinning as S
from .materials import INDEX
from .primitives import PackedScene, pack_triangles
from .scene import TABLE_TOP, TABLE_X, TABLE_Y

REGION_NAMES = ("hips", "torso", "neck", "head", "thigh", "shin", "foot", "shoulder", "upper_arm", "forearm", "hand")
HIPS, TORSO_R, NECK_R, HEAD_R, THIGH, SHIN, FOOT, SHOULDER_R, UPPER_R, FORE_R, HAND_R = range(len(REGION_NAMES))
CUFF_M = 0.09  # the glove covers the last 9 cm of the forearm (as the capsule body)
SKIRT_HEM = 0.26  # the gown's hem, fraction of the height (mid-calf)


@dataclass(frozen=True)
class BodyShape:
    """MakeHuman macro parameters: ``sex`` 0 female .. 1 male, ``age`` 0 (25 y) .. 1 (90 y),
    ``weight`` -1 thin .. 0 average .. 1 heavy."""

    sex: float = 0.5
    age: float = 0.0
    weight: float = 0.0


# The five subjects (thesis 4.2: "different heights and constitutions"); weight follows girth.
_SEX_AGE = {1: (0.9, 0.15), 2: (0.1, 0.1), 3: (0.85, 0.05), 4: (0.8, 0.45), 5: (0.2, 0.2)}


def shape_of(subject) -> BodyShape:
    """The :class:`BodyShape` of a ``synth.subjects.Subject``: the table for subjects 1-5, else
    male for odd ids and female for even ones; weight from the girth (1.25 -> heavy)."""
    sex, age = _SEX_AGE.get(int(subject.id), (0.8 if int(subject.id) % 2 else 0.2, 0.2))
    return BodyShape(sex, age, float(np.clip((subject.girth - 1.0) / 0.25, -1.0, 1.0)))


@dataclass(frozen=True)
class _Data:
    vertices: np.ndarray
    triangles: np.ndarray
    weights: np.ndarray
    region: np.ndarray
    side: np.ndarray
    skirt_vertices: np.ndarray
    skirt_triangles: np.ndarray
    joints: dict
    deltas: dict
    skirt_deltas: dict


@lru_cache(maxsize=1)
def load_mesh() -> _Data:
    """The shipped body mesh (``fivesix_tracking/data/body_mesh.npz``)."""
    with resources.files("fivesix_tracking.data").joinpath("body_mesh.npz").open("rb") as fh:
        z = np.load(fh)
        names = [str(x) for x in z["delta_names"]]
        w = z["weights"].astype(np.float64)
        w /= w.sum(axis=1, keepdims=True)  # stored as float16: make each row sum to 1 again
        return _Data(
            z["vertices"].astype(np.float64), z["triangles"].astype(np.int64), w,
            z["region"].astype(np.int64), z["side"].astype(np.int64),
            z["skirt_vertices"].astype(np.float64), z["skirt_triangles"].astype(np.int64),
            {str(k): v.astype(np.float64) for k, v in zip(z["joint_names"], z["joint_positions"])},
            {k: d.astype(np.float64) for k, d in zip(names, z["deltas"])},
            {k: d.astype(np.float64) for k, d in zip(names, z["skirt_deltas"])},
        )


def _shape_delta(d: dict, s: BodyShape) -> np.ndarray:
    sx = float(np.clip(s.sex, 0.0, 1.0))
    age = float(np.clip(s.age, 0.0, 1.0))
    w = float(np.clip(s.weight, -1.0, 1.0))
    out = (1 - sx) * ((1 - age) * d["female"] + age * d["female_old"]) + sx * ((1 - age) * d["male"] + age * d["male_old"])
    kind = "heavy" if w > 0 else "thin"
    return out + abs(w) * ((1 - sx) * d[f"female_{kind}"] + sx * d[f"male_{kind}"])


def vertex_normals(V: np.ndarray, F: np.ndarray, incidence: sp.csr_matrix | None = None) -> np.ndarray:
    """Area-weighted unit vertex normals (n, 3) of triangles ``F`` over vertices ``V``."""
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    if incidence is None:
        incidence = _incidence(len(V), F)
    n = incidence @ fn
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _incidence(n: int, F: np.ndarray) -> sp.csr_matrix:
    m = len(F)
    return sp.csr_matrix((np.ones(3 * m), (F.reshape(-1), np.repeat(np.arange(m), 3))), shape=(n, m))


def _adjacency(n: int, F: np.ndarray) -> sp.csr_matrix:
    """Row-normalised vertex adjacency (the umbrella Laplacian's averaging operator)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    A = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    A.data[:] = 1.0
    d = np.asarray(A.sum(axis=1)).reshape(-1)
    return sp.diags(1.0 / np.maximum(d, 1.0)) @ A


def _taubin(V: np.ndarray, A: sp.csr_matrix, mask: np.ndarray, iters: int = 6) -> np.ndarray:
    """Taubin smoothing (lambda 0.5, mu -0.53: no shrinkage) of the masked vertices."""
    V = V.copy()
    m = mask[:, None]
    for _ in range(iters):
        for f in (0.5, -0.53):
            V = np.where(m, V + f * (A @ V - V), V)
    return V


def _majority(per_vertex: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Per triangle: the value two of its vertices share, else its first vertex's."""
    a, b, c = per_vertex[F[:, 0]], per_vertex[F[:, 1]], per_vertex[F[:, 2]]
    return np.where((b == c) & (a != b), b, a)


class MeshBody:
    """One subject's dressed, skinned body for one sequence.

    ``subject``: a ``synth.subjects.Subject``; ``clothing``: ``body.Clothing`` (gown or street,
    sleeves, materials, cloth phases and looseness); ``shape``: sex, age and weight (default
    :func:`shape_of`). :meth:`packed` poses it.
    """

    def __init__(self, subject, clothing, shape: BodyShape | None = None):
        self.subject = subject
        self.clothing = clothing
        self.shape = shape if shape is not None else shape_of(subject)
        d = load_mesh()
        V = d.vertices + _shape_delta(d.deltas, self.shape)
        jm = {k: p + self._joint_shift(d, p, V - d.vertices) for k, p in d.joints.items()}
        self.F = d.triangles
        self.W = d.weights
        self.region = d.region
        self.side = d.side
        self._fit(V, jm, d)
        self._dress(d)

    # -- fitting the mesh to the subject ------------------------------------------------------
    @staticmethod
    def _joint_shift(d: _Data, p: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """How far a joint moves with a shape: the mean delta of the vertices within 6 cm."""
        near = np.linalg.norm(d.vertices - p, axis=1) < 0.06
        return delta[near].mean(axis=0) if near.any() else np.zeros(3)

    def _fit(self, V: np.ndarray, jm: dict, d: _Data) -> None:
        s = self.subject
        reg, side = self.region, self.side
        hm = float(V[:, 2].max())
        hs = float(s.height)
        torso_v = V[reg == TORSO_R]
        chest_z = 0.74 * hm
        slab = torso_v[np.abs(torso_v[:, 2] - chest_z) < 0.03]
        chest_m = np.array([0.5 * (slab[:, 0].min() + slab[:, 0].max()), 0.0, chest_z])
        width_m = slab[:, 1].max() - slab[:, 1].min()
        depth_m = slab[:, 0].max() - slab[:, 0].min()
        neck_m = jm["neck"]
        head_m = 0.5 * (jm["head_base"] + jm["head_top"])
        # the subject in the mesh's A pose (arm directions of the mesh, lengths of the subject)
        J = np.zeros((N_JOINTS, 3))
        J[CHEST] = (0.0, 0.0, s.chest_height())
        J[NECK] = (0.0, 0.0, s.neck_height())
        J[HEAD] = (0.0, 0.0, s.head_height())
        Jm = np.zeros((N_JOINTS, 3))
        Jm[CHEST], Jm[NECK], Jm[HEAD] = chest_m, neck_m, head_m
        ratio_w = s.torso_width / width_m
        ratio_d = s.torso_depth / depth_m
        maps = np.zeros((S.N_BONES, 3, 4))
        hip_m = np.array([chest_m[0], 0.0, 0.52 * hm])
        hip_s = np.array([0.0, 0.0, s.hip_height()])
        self.hip_drop = s.chest_height() - s.hip_height()

        def affine(o_m, o_s, axes, scale):
            Sx = axes.T @ np.diag(scale) @ axes  # axes rows: the bone's unit axes
            M = np.zeros((3, 4))
            M[:, :3] = Sx
            M[:, 3] = o_s - Sx @ o_m
            return M

        I3 = np.eye(3)
        maps[S.PELVIS] = affine(hip_m, hip_s, I3, (ratio_d ** 0.7, ratio_w ** 0.7, hs / hm))
        zt = (s.neck_height() - s.hip_height()) / (neck_m[2] - hip_m[2])
        maps[S.TORSO] = affine(chest_m, J[CHEST], I3, (ratio_d, ratio_w, zt))
        # the head at the mesh's proportions (scaled with the neck-to-head-centre length), raised
        # so that the skull's top is at the subject's standing height (less the hair): the
        # subjects' neck and head span 18% of the height, MakeHuman's 15%, the neck takes it up
        sh_ = s.neck_length / np.linalg.norm(head_m - neck_m)
        rise = (hs - 0.012) - (J[NECK][2] + sh_ * (jm["head_top"][2] - neck_m[2]))
        maps[S.HEADB] = affine(neck_m, J[NECK] + np.array([0.0, 0.0, max(rise, 0.0)]), I3, (sh_,) * 3)
        self.arm_axes = {}
        for sd, (sh, el, wr, bc, bu, bf, bh, nm) in {
            1: (R_SHOULDER, R_ELBOW, R_WRIST, S.R_CLAV, S.R_UPPER, S.R_FORE, S.R_HAND, "right"),
            2: (L_SHOULDER, L_ELBOW, L_WRIST, S.L_CLAV, S.L_UPPER, S.L_FORE, S.L_HAND, "left"),
        }.items():
            sm, em, wm = jm[f"{nm}_shoulder"], jm[f"{nm}_elbow"], jm[f"{nm}_wrist"]
            Jm[sh], Jm[el], Jm[wr] = sm, em, wm
            sign = -1.0 if nm == "right" else 1.0
            J[sh] = (sm[0], sign * s.shoulder_width / 2.0, s.shoulder_height())
            u = (em - sm) / np.linalg.norm(em - sm)
            f = (wm - em) / np.linalg.norm(wm - em)
            J[el] = J[sh] + s.upper_arm * u
            J[wr] = J[el] + s.forearm * f
            mine = side == sd

            def radius(region_id, a, b):
                v = V[mine & (reg == region_id)]
                ax = (b - a) / np.linalg.norm(b - a)
                t = (v - a) @ ax / np.linalg.norm(b - a)
                v = v[(t > 0.3) & (t < 0.7)]
                r = v - a - np.outer((v - a) @ ax, ax)
                return float(np.median(np.linalg.norm(r, axis=1)))

            ru = radius(UPPER_R, sm, em)
            rf = radius(FORE_R, em, wm)
            hand = V[mine & (reg == HAND_R)]
            hand_m = float(np.max((hand - wm) @ f)) if len(hand) else 0.18
            maps[bc] = affine(sm, J[sh], I3, (ratio_d, 1.0, zt))
            maps[bu] = affine(sm, J[sh], self._axes(u), (s.upper_arm / np.linalg.norm(em - sm),
                                                        s.upper_arm_radius / ru, s.upper_arm_radius / ru))
            maps[bf] = affine(em, J[el], self._axes(f), (s.forearm / np.linalg.norm(wm - em),
                                                        s.forearm_radius / rf, s.forearm_radius / rf))
            maps[bh] = affine(wm, J[wr], I3, (s.hand_length / hand_m,) * 3)
        self.rest_joints = J
        self.rest = S.skin(V, self.W, maps)
        skirt = d.skirt_vertices + _shape_delta(d.skirt_deltas, self.shape)
        self.skirt_rest = skirt @ maps[S.PELVIS][:, :3].T + maps[S.PELVIS][:, 3]
        self.rest_frames = S.bone_frames(J, self.hip_drop)

    @staticmethod
    def _axes(x: np.ndarray) -> np.ndarray:
        """Rows: ``x`` and two unit vectors orthogonal to it."""
        h = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        y = np.cross(h, x)
        y /= np.linalg.norm(y)
        return np.stack([x, y, np.cross(x, y)])

    # -- clothes ------------------------------------------------------------------------------
    def _dress(self, d: _Data) -> None:
        c = self.clothing
        s = self.subject
        reg, side, F = self.region, self.side, self.F
        n = len(self.rest)
        J = self.rest_joints
        self._inc = _incidence(n, F)
        A = _adjacency(n, F)
        N = vertex_normals(self.rest, F, self._inc)
        self.rest_normals = N
        # position along the arm bones (0 at the proximal joint, 1 at the distal one)
        self.axial = np.zeros(n)
        self.arm_len = np.zeros(n)
        for sd, (sh, el, wr) in {1: (R_SHOULDER, R_ELBOW, R_WRIST), 2: (L_SHOULDER, L_ELBOW, L_WRIST)}.items():
            for regs, a, b in (((SHOULDER_R, UPPER_R), sh, el), ((FORE_R, HAND_R), el, wr)):
                m = (side == sd) & np.isin(reg, regs)
                ab = J[b] - J[a]
                self.axial[m] = (self.rest[m] - J[a]) @ ab / (ab @ ab)
                self.arm_len[m] = np.linalg.norm(ab)
        fore = reg == FORE_R
        cuff = fore & (self.axial > 1.0 - CUFF_M / np.maximum(self.arm_len, 1e-6))
        skin, hair_m = INDEX["skin"], INDEX["hair"]
        mat = np.full(n, skin, dtype=np.int64)
        loose = c.looseness
        off = np.zeros(n)
        if c.gown:
            covered = np.isin(reg, (HIPS, TORSO_R, SHOULDER_R, UPPER_R)) | (fore & ~cuff)
            mat[covered] = c.shirt_material
            mat[cuff | (reg == HAND_R)] = INDEX["glove"]
            off[np.isin(reg, (HIPS, TORSO_R))] = 0.028 * loose
            off[np.isin(reg, (SHOULDER_R, UPPER_R))] = 0.016 * loose
            off[fore & ~cuff] = 0.012 * loose
            off[cuff] = 0.004
            off[reg == HAND_R] = 0.002
            self.sleeve = (np.isin(reg, (SHOULDER_R, UPPER_R)) | (fore & ~cuff))
        else:
            long_ = c.long_sleeves
            shirt = np.isin(reg, (TORSO_R, SHOULDER_R)) | (reg == UPPER_R) & (long_ | (self.axial < 0.5)) | fore & long_
            mat[shirt] = c.shirt_material
            off[shirt] = 0.008 * loose
            self.sleeve = shirt & np.isin(reg, (UPPER_R, FORE_R))
        legs = np.isin(reg, (THIGH, SHIN, FOOT)) | (reg == HIPS) & (not c.gown)
        mat[legs] = c.trousers_material if not c.gown else INDEX["trousers"]
        mat[reg == FOOT] = INDEX["trousers"]  # shoes
        off[legs] = 0.006
        # hair over the top and back of the skull
        hc = J[HEAD]
        rel = self.rest - hc
        head = reg == HEAD_R
        hair = head & ((rel[:, 2] > 0.045) | ((rel[:, 0] < -0.02) & (rel[:, 2] > -0.06)))
        mat[hair] = hair_m
        off[hair] = 0.012
        # the offset field smoothed a little (region borders of a decimated mesh are ragged)
        for _ in range(2):
            off = 0.5 * off + 0.5 * (A @ off)
        base = self.rest
        if c.gown:
            base = _taubin(base, A, np.isin(reg, (HIPS, TORSO_R)))
        self.dressed = base + off[:, None] * N
        self.dressed_normals = vertex_normals(self.dressed, F, self._inc)
        self.mat_v = mat
        self.tri_label = _majority(self._labels(), F).astype(np.uint8)
        self.tri_mat = _majority(mat, F).astype(np.int32)
        self.sleeve_phase = np.where(side == 1, 0.0, 1.7)
        # the skirt: flared from the waist down, cut at the hem, over the legs
        if c.gown:
            sv = self.skirt_rest
            hs = float(s.height)
            top = float(sv[:, 2].max())
            hem = SKIRT_HEM * hs
            Fs = d.skirt_triangles
            Fs = Fs[np.all(sv[Fs, 2] > hem, axis=1)]
            depth = np.clip((top - sv[:, 2]) / max(top - hem, 1e-6), 0.0, 1.0)
            centre = np.array([np.mean(sv[:, 0]), 0.0])
            radial = sv[:, :2] - centre
            rn = np.linalg.norm(radial, axis=1, keepdims=True)
            self.skirt_dir = radial / np.maximum(rn, 1e-9)
            self.skirt_depth = depth
            self.skirt_angle = np.arctan2(radial[:, 1], radial[:, 0])
            flare = (0.012 + 0.05 * depth) * loose
            self.skirt_dressed = sv + np.column_stack([self.skirt_dir * flare[:, None], np.zeros(len(sv))])
            self.skirt_F = Fs
            self.skirt_normals = vertex_normals(self.skirt_dressed, Fs)
        else:
            self.skirt_F = None

    def _labels(self) -> np.ndarray:
        reg, side = self.region, self.side
        lab = np.full(len(reg), L.TORSO, dtype=np.int64)
        lab[np.isin(reg, (NECK_R, HEAD_R))] = L.HEAD
        for sd, (lu, lf, lh) in {1: (L.R_UPPER_ARM, L.R_FOREARM, L.R_HAND),
                                 2: (L.L_UPPER_ARM, L.L_FOREARM, L.L_HAND)}.items():
            m = side == sd
            lab[m & np.isin(reg, (SHOULDER_R, UPPER_R))] = lu
            lab[m & (reg == FORE_R)] = lf
            lab[m & (reg == HAND_R)] = lh
        return lab

    # -- posing -------------------------------------------------------------------------------
    def bone_frames(self, j: np.ndarray) -> np.ndarray:
        """(11, 4, 4) bone->world transforms of the pose ``j`` (9, 3), a hand on the table laid flat."""
        return S.bone_frames(np.asarray(j, np.float64), self.hip_drop, (TABLE_TOP, TABLE_X, TABLE_Y),
                             self.subject.hand_length)

    def posed(self, j: np.ndarray, t: float, frames: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and vertex normals (n, 3) of the dressed body with joints ``j`` (9, 3) at
        time ``t`` (s): skinned, then the sleeves sag and fold. The normals are the dressed rest
        normals carried by the skin's rotations (the sag and folds tilt them a little; the
        shading does not need that). ``frames``: :meth:`bone_frames` of ``j`` if known."""
        if frames is None:
            frames = self.bone_frames(j)
        mats = S.skin_matrices(frames, self.rest_frames)
        V, N0 = S.skin_with_normals(self.dressed, self.dressed_normals, self.W, mats)
        c = self.clothing
        if c.gown and np.any(self.sleeve):
            m = self.sleeve
            ph = c.phases
            # a loose sleeve rests on the arm and hangs below it, most where the arm is level
            bone = np.where((self.region[m] == FORE_R)[:, None],
                            np.where((self.side[m] == 1)[:, None], j[R_WRIST] - j[R_ELBOW], j[L_WRIST] - j[L_ELBOW]),
                            np.where((self.side[m] == 1)[:, None], j[R_ELBOW] - j[R_SHOULDER],
                                     j[L_ELBOW] - j[L_SHOULDER]))
            bz = bone[:, 2] / np.maximum(np.linalg.norm(bone, axis=1), 1e-9)
            level = np.sqrt(np.clip(1.0 - bz * bz, 0.0, 1.0))
            under = np.clip(-N0[m, 2], 0.0, 1.0)
            a = np.clip(self.axial[m], 0.0, 1.0)
            fore = self.region[m] == FORE_R
            profile = np.where(fore, 0.5 * np.sin(np.pi * np.clip(a * 0.9, 0, 1)), np.sin(np.pi * np.clip(0.15 + 0.85 * a, 0, 1)))
            swing = 1.0 + 0.4 * np.sin(2.1 * t + ph[5] + self.sleeve_phase[m])
            sag = 0.04 * c.looseness * swing * profile * level * under
            V[m, 2] -= sag
            # folds: ripples along the sleeve that drift slowly
            x = a * self.arm_len[m]
            V[m] += (0.005 * c.looseness * np.sin(2 * np.pi * x / 0.07 + ph[6] + 0.8 * t + self.sleeve_phase[m]))[:, None] * N0[m]
        return V, N0

    def skirt_posed(self, j: np.ndarray, t: float, frames: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The skirt's vertices and normals at joints ``j``, time ``t``; None without a gown.
        ``frames``: the pose's bone frames if known (only the pelvis's is read, which the table
        does not change)."""
        if self.skirt_F is None:
            return None
        if frames is None:
            frames = S.bone_frames(np.asarray(j, np.float64), self.hip_drop)
        M = S.skin_matrices(frames[[S.PELVIS]], self.rest_frames[[S.PELVIS]])[0]
        ph = self.clothing.phases
        lo = self.clothing.looseness
        dpt = self.skirt_depth
        v = self.skirt_dressed.copy()
        # sway forward/back and sideways, and folds around the hem, growing towards the hem
        v[:, 0] += 0.03 * lo * np.sin(1.7 * t + ph[4]) * dpt
        v[:, 1] += 0.015 * lo * np.sin(2.3 * t + ph[3]) * dpt
        fold = 0.012 * lo * dpt * np.sin(7.0 * self.skirt_angle + ph[7] + 0.6 * t)
        v[:, :2] += self.skirt_dir * fold[:, None]
        return v @ M[:, :3].T + M[:, 3], self.skirt_normals @ M[:, :3].T

    def packed(self, j: np.ndarray, t: float) -> PackedScene:
        """The dressed body at joints ``j`` (9, 3), time ``t`` (s), as packed triangles."""
        frames = self.bone_frames(j)
        V, N = self.posed(j, t, frames)
        sk = self.skirt_posed(j, t, frames)
        if sk is None or not len(self.skirt_F):
            return pack_triangles(V, N, self.F, self.tri_label, self.tri_mat)
        m = len(self.skirt_F)
        return pack_triangles(np.vstack([V, sk[0]]), np.vstack([N, sk[1]]),
                              np.vstack([self.F, self.skirt_F + len(V)]),
                              np.concatenate([self.tri_label, np.full(m, L.TORSO, np.uint8)]),
                              np.concatenate([self.tri_mat, np.full(m, self.clothing.shirt_material, np.int32)]))
