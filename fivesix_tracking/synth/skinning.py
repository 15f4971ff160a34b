"""Linear-blend skinning of the body mesh, driven by the motion's nine joints.

The motion gives joint centres only (chest, neck, head, shoulders, elbows, wrists), no bone
rolls, hips or hands. Each skinning bone's frame is built from those joints by one function
(:func:`bone_frames`), used both for the rest pose and for every posed instant, so the rest
pose reproduces the mesh exactly and a bone whose joints move rigidly moves its vertices
rigidly. What the joints do not say is filled in the way the capsule body did (``body.py``):
the pelvis stays upright under the hip pivot (legs on the floor), the elbow's bend plane sets
the roll of upper arm and forearm, and a hand above the table top is laid flat on it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..joints import CHEST, HEAD, L_ELBOW, L_SHOULDER, L_WRIST, NECK, R_ELBOW, R_SHOULDER, R_WRIST

# skinning bones
PELVIS, TORSO, HEADB, R_CLAV, R_UPPER, R_FORE, R_HAND, L_CLAV, L_UPPER, L_FORE, L_HAND = range(11)
N_BONES = 11
BONE_NAMES = ("pelvis", "torso", "head", "right_clavicle", "right_upper_arm", "right_forearm", "right_hand",
              "left_clavicle", "left_upper_arm", "left_forearm", "left_hand")


def _cross(a, b) -> np.ndarray:
    # np.cross costs ~10x this on single 3-vectors (as in body.py), and a pose calls it ~40 times
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return v / n if n > 1e-12 else v


def _frame(origin: np.ndarray, x: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """4x4 bone->world transform: columns x (unit ``x``), y (``y_hint`` made orthogonal), z."""
    x = _unit(x)
    y = _unit(y_hint - np.dot(y_hint, x) * x)
    z = _cross(x, y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) taking unit vector ``a`` to unit vector ``b`` about ``a x b``."""
    v = _cross(a, b)
    c = float(np.dot(a, b))
    if float(v @ v) < 1e-24:
        return np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def torso_axes(j: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, left, up) unit axes of the torso from the shoulders and the spine (as
    ``body.torso_frame``)."""
    left = _unit(j[L_SHOULDER] - j[R_SHOULDER])
    up = j[NECK] - j[CHEST]
    up = _unit(up - np.dot(up, left) * left)
    return _cross(left, up), left, up


def _bend_normal(u: np.ndarray, f: np.ndarray, fwd: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Normal of the elbow's bend plane (upper arm ``u``, forearm ``f``), continued smoothly to a
    straight arm: a straight arm bends towards the torso's front (the forearm flexes forwards),
    failing that upwards. Bent more than 12 deg it is exactly the bend plane's normal, so a
    forearm turning in that plane turns its vertices rigidly."""
    uu = _unit(u)
    c = _cross(uu, _unit(f))
    s = math.sqrt(float(c @ c))
    hint = _unit(_cross(uu, fwd) + 0.2 * _cross(uu, up))
    w = float(np.clip((s - 0.05) / 0.15, 0.0, 1.0))
    w = w * w * (3.0 - 2.0 * w)  # smoothstep from sin 0.05 to 0.2
    if w >= 1.0:
        return c / s
    return _unit(w * (c / max(s, 1e-12)) + (1.0 - w) * hint)


def bone_frames(j: np.ndarray, hip_drop: float, table: tuple | None = None,
                hand_length: float = 0.18) -> np.ndarray:
    """(11, 4, 4) bone->world transforms of the pose with joints ``j`` (9, 3).

    ``hip_drop`` (m) is the chest-to-hip-pivot distance along the torso's up axis (the pelvis
    hangs there, upright); ``table`` = (top z, (x0, x1), (y0, y1)) lays a hand flat on the table
    top when its centre (``hand_length`` / 2 beyond the wrist) would sink into it (None: never).
    """
    fwd, left, up = torso_axes(j)
    out = np.empty((N_BONES, 4, 4))
    out[TORSO] = _frame(j[CHEST], fwd, left)
    hip = j[CHEST] - hip_drop * up
    heading = np.array([fwd[0], fwd[1], 0.0])
    if abs(heading[0]) + abs(heading[1]) < 1e-6:
        heading = np.array([1.0, 0.0, 0.0])
    out[PELVIS] = _frame(hip, heading, np.array([-heading[1], heading[0], 0.0]))
    out[HEADB] = _frame(j[NECK], j[HEAD] - j[NECK], -fwd)
    for sh, el, wr, bc, bu, bf, bh in ((R_SHOULDER, R_ELBOW, R_WRIST, R_CLAV, R_UPPER, R_FORE, R_HAND),
                                       (L_SHOULDER, L_ELBOW, L_WRIST, L_CLAV, L_UPPER, L_FORE, L_HAND)):
        out[bc] = _frame(j[sh], fwd, left)
        u = j[el] - j[sh]
        f = j[wr] - j[el]
        n = _bend_normal(u, f, fwd, up)
        out[bu] = _frame(j[sh], u, n)
        out[bf] = _frame(j[el], f, n)
        out[bh] = out[bf].copy()
        out[bh][:3, 3] = j[wr]
        if table is not None:
            top, (x0, x1), (y0, y1) = table
            d = _unit(f)
            c = j[wr] + 0.5 * hand_length * d
            if c[2] < top + 0.03 and x0 < c[0] < x1 and y0 < c[1] < y1 and np.hypot(d[0], d[1]) > 1e-3:
                # turn the hand down onto the table about the axis d x flat (the least rotation)
                flat = _unit(np.array([d[0], d[1], 0.0]))
                out[bh][:3, :3] = _rotation_between(d, flat) @ out[bf][:3, :3]
    return out


def skin_matrices(frames: np.ndarray, rest_frames: np.ndarray) -> np.ndarray:
    """(B, 3, 4) rest->posed transforms ``frames[b] @ inv(rest_frames[b])`` (both (B, 4, 4))."""
    R0 = rest_frames[:, :3, :3]
    t0 = rest_frames[:, :3, 3]
    R0t = np.transpose(R0, (0, 2, 1))
    inv = np.zeros_like(rest_frames)
    inv[:, :3, :3] = R0t
    inv[:, :3, 3] = -np.einsum("bij,bj->bi", R0t, t0)
    inv[:, 3, 3] = 1.0
    return (frames @ inv)[:, :3, :]


def skin(vertices: np.ndarray, weights: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """Linear-blend skinning: vertex i goes to ``sum_b weights[i, b] (M_b [v_i; 1])``.

    ``vertices`` (n, 3), ``weights`` (n, B) rows summing to 1, ``mats`` (B, 3, 4); returns (n, 3).
    Raises ``ValueError`` on mismatched shapes.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or w.shape != (len(v), len(mats)):
        raise ValueError(f"skin: vertices {v.shape}, weights {w.shape}, {len(mats)} bones do not match")
    return _lbs(v, w, np.ascontiguousarray(mats, dtype=np.float64), True)


def skin_normals(normals: np.ndarray, weights: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """Rest normals (n, 3) carried by the blended rotations, renormalised."""
    n = _lbs(np.ascontiguousarray(normals, dtype=np.float64), np.ascontiguousarray(weights, dtype=np.float64),
             np.ascontiguousarray(mats, dtype=np.float64), False)
    return n / np.maximum(np.sqrt(np.sum(n * n, axis=1, keepdims=True)), 1e-12)


@njit(cache=True, nogil=True)
def _lbs(v, w, mats, translate):
    """The blended 3x4 (or its 3x3 part, ``translate`` False) of each vertex applied to it."""
    n = v.shape[0]
    nb = mats.shape[0]
    out = np.zeros((n, 3))
    M = np.empty((3, 4))
    for i in range(n):
        M[:, :] = 0.0
        for b in range(nb):
            wb = w[i, b]
            if wb != 0.0:
                for r in range(3):
                    for c in range(4):
                        M[r, c] += wb * mats[b, r, c]
        for r in range(3):
            out[i, r] = M[r, 0] * v[i, 0] + M[r, 1] * v[i, 1] + M[r, 2] * v[i, 2] + (M[r, 3] if translate else 0.0)
    return out


def skin_with_normals(vertices: np.ndarray, normals: np.ndarray, weights: np.ndarray,
                      mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`skin` and :func:`skin_normals` in one pass (each vertex's blended matrix
    formed once): the same numbers bit for bit. Raises ``ValueError`` on mismatched shapes."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    n = np.ascontiguousarray(normals, dtype=np.float64)
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or n.shape != v.shape or w.shape != (len(v), len(mats)):
        raise ValueError(f"skin_with_normals: vertices {v.shape}, normals {n.shape}, weights {w.shape}, "
                         f"{len(mats)} bones do not match")
    V, N = _lbs2(v, n, w, np.ascontiguousarray(mats, dtype=np.float64))
    return V, N / np.maximum(np.sqrt(np.sum(N * N, axis=1, keepdims=True)), 1e-12)


@njit(cache=True, nogil=True)
def _lbs2(v, nrm, w, mats):
    """:func:`_lbs` of the vertices (with translation) and of the normals (without) at once."""
    n = v.shape[0]
    nb = mats.shape[0]
    out_v = np.zeros((n, 3))
    out_n = np.zeros((n, 3))
    for i in range(n):
        # the blended 3x4, summed over the bones in order as _lbs does
        m00 = m01 = m02 = m03 = m10 = m11 = m12 = m13 = m20 = m21 = m22 = m23 = 0.0
        for b in range(nb):
            wb = w[i, b]
            if wb != 0.0:
                m00 += wb * mats[b, 0, 0]
                m01 += wb * mats[b, 0, 1]
                m02 += wb * mats[b, 0, 2]
                m03 += wb * mats[b, 0, 3]
                m10 += wb * mats[b, 1, 0]
                m11 += wb * mats[b, 1, 1]
                m12 += wb * mats[b, 1, 2]
                m13 += wb * mats[b, 1, 3]
                m20 += wb * mats[b, 2, 0]
                m21 += wb * mats[b, 2, 1]
                m22 += wb * mats[b, 2, 2]
                m23 += wb * mats[b, 2, 3]
        x, y, z = v[i, 0], v[i, 1], v[i, 2]
        out_v[i, 0] = m00 * x + m01 * y + m02 * z + m03
        out_v[i, 1] = m10 * x + m11 * y + m12 * z + m13
        out_v[i, 2] = m20 * x + m21 * y + m22 * z + m23
        x, y, z = nrm[i, 0], nrm[i, 1], nrm[i, 2]
        out_n[i, 0] = m00 * x + m01 * y + m02 * z + 0.0
        out_n[i, 1] = m10 * x + m11 * y + m12 * z + 0.0
        out_n[i, 2] = m20 * x + m21 * y + m22 * z + 0.0
    return out_v, out_n
