"""The torso and the body's dimensions from the fused cloud alone (issue 6, thesis 3.3.4 and 5.2).

The thesis fixes chest, neck, head and shoulders from a per-subject body config measured by hand
in a start frame, and uses 27 cm bones and 5 cm cylinders for everybody. The ``default`` profile
needs none of that: this module finds the person in each fused cloud, estimates the torso's pose
(position, yaw, forward lean) and dimensions (height, shoulder width), follows them over time,
and measures the arm bones and the limb radius during the first seconds.

Pieces:

* :func:`estimate_torso`: one cloud -> :class:`TorsoState` (or None without a person). The
  person is the largest blob of a coarse XY occupancy grid; the head top (in the column where the
  head was) gives the height and the head's centre. A horizontal slice of the chest below the
  arm pits gives the torso's cross-section: per angular bin around a guess of its centre, the
  innermost surface (arms and hands are outside the torso, so they do not move it), and a robust
  ellipse through that surface: the torso's centre. The shoulder line (the yaw) is the line
  across which that section is most mirror-symmetric (a body is left-right symmetric; the
  ellipse's axes are not reliable, the front bulges), searched near the ellipse's long axis or
  the prior's yaw; which way the person faces comes from the prior, else the table side. The
  head's offset ahead of the section gives the lean; the shoulder slice's ends along the
  shoulder line, less the shoulders' flesh, the shoulder width. Chest, neck, head and shoulders
  follow by a rigid upper-body model (:meth:`TorsoState.from_pose`).
* :class:`TorsoTracker`: alpha-beta filters on the chest position and the yaw (a 1 m/s walk-in at
  5 Hz is followed without lag, standing still does not jitter; the gains come from time
  constants, so 5 and 30 Hz behave alike), a yaw that jumps more than a person turns rejected;
  height, shoulder width and torso size frozen once stable (~1.5 s); the bones from a
  :class:`BoneLengthEstimator`.
* :class:`BoneLengthEstimator`: per arm and frame (:func:`measure_arm`), the upper arm's axis
  through the shoulder and the run of arm points along it; a bent elbow (the start pose of every
  5six action, most moves) ends the run one arm radius past the elbow; the forearm runs from the
  elbow to the far end of its points less the hand; the radius is the upper arm's points'
  median distance from its axis. Medians over frames and both arms, frozen once converged.

Frames and conventions: the workcell frame (DESIGN: +Z up, the clinician faces +X, towards the
table). ``yaw`` is the facing direction in the XY plane, 0 = +X, counter-clockwise positive;
``lean`` tilts the upper body forward about the hips (positive = forward), as the synthetic
motions' pitch does. The rotation rows are (forward, left, up) of the upper body.

Anthropometry (fractions of the standing height H). Segment data of Winter, *Biomechanics and
Motor Control of Human Movement* (4th ed., 2009, Fig. 4.1, after Drillis & Contini 1966):
acromion 0.818 H, eye 0.936 H, greater trochanter (hip) 0.530 H, upper arm 0.186 H, forearm
0.146 H, hand 0.108 H, biacromial breadth 0.259 H. Those are surface landmarks; we need joint
centres, which lie inside (our assumption: the shoulder joint's centre a few cm below and
inside the acromion), so shoulders at 0.82 H - 5 cm, 0.22 H apart, and an upper arm (joint
centre to elbow) of about 0.172 H. The chest joint is the thesis's torso centroid (0.74 H), the head joint
the head's centre (0.93 H, near the eyes). The five synthetic subjects (``synth/subjects.py``)
were built with the same rules: upper arm / H = 0.165-0.172 (Winter's 0.186 H would
overestimate them by 2.7-3.4 cm), forearm / H = 0.146-0.152, shoulder width / H = 0.196-0.259.
These ratios are only priors; the estimators replace the widths and bones by measurements.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numba as nb
import numpy as np

from ..joints import CHEST, HEAD, L_SHOULDER, N_JOINTS, NECK, R_SHOULDER
from .body_config import BodyConfig, shoulder_of

# -- anthropometric ratios (see the module docstring) -------------------------------------------
HIP_FRACTION = 0.52  # the pivot the upper body leans about (Winter: trochanter 0.530 H)
CHEST_FRACTION = 0.74  # torso centroid
NECK_FRACTION = 0.82  # (Winter: acromion 0.818 H)
HEAD_FRACTION = 0.93  # head centre (Winter: eye 0.936 H)
SHOULDER_BELOW_NECK = 0.05  # m, glenohumeral centre below the neck's level
SHOULDER_WIDTH_FRACTION = 0.22  # joint centres (Winter: biacromial 0.259 H)
UPPER_ARM_FRACTION = 0.172  # joint centre to elbow (Winter: acromion to elbow 0.186 H)
FOREARM_FRACTION = 0.146  # Winter
HAND_FRACTION = 0.108  # Winter: wrist to finger tip
ARM_RADIUS_PRIOR = 0.045  # m, a sleeved upper arm / forearm average
# Measured on the synthetic renderer (not anatomy): the far side of a bent elbow lies this many
# of the upper arm's seen radii beyond the elbow joint, and the 98th percentile of a hand's
# points this far short of the finger tips.
ELBOW_RADII = 1.3
HAND_TIP_UNSEEN = 0.035  # m: the visible forearm and hand end this far short of the finger tips (measured: bench/torso_bench.py)

MIN_HEIGHT, MAX_HEIGHT = 1.2, 2.2  # what counts as a standing person (m)
MIN_PERSON_POINTS = 300

UP = np.array([0.0, 0.0, 1.0])


# ------------------------------------------------------------------------------------------------
# The state


@dataclass(frozen=True)
class TorsoState:
    """The torso of one frame, workcell frame (m, rad).

    ``chest`` ... ``left_shoulder`` (3,) the five torso joints (the seed's body config);
    ``yaw`` the facing direction (0 = +X); ``lean`` the forward tilt of the upper body;
    ``height`` the standing height (top of the head above the floor, upright);
    ``upper_arm``, ``forearm`` bone lengths and ``arm_radius`` the limb radius (estimates: priors
    from the height until measured); ``confidence`` 0..1 (how much of the torso was seen and fitted);
    ``shoulder_width`` between the shoulder joints; ``half_width``/``half_depth`` the chest slice's
    semi-axes (across / front to back, the torso's size for a shape model); ``dims_frozen``
    (height and shoulder width no longer change) and ``bones_frozen`` (bones and radius no longer
    change); ``velocity`` (3,) of the chest (m/s, 0 from a single frame); ``stamp_ns``."""

    chest: np.ndarray
    neck: np.ndarray
    head: np.ndarray
    right_shoulder: np.ndarray
    left_shoulder: np.ndarray
    yaw: float
    lean: float = 0.0
    height: float = float("nan")
    upper_arm: float = float("nan")
    forearm: float = float("nan")
    arm_radius: float = ARM_RADIUS_PRIOR
    confidence: float = 0.0
    shoulder_width: float = float("nan")
    half_width: float = float("nan")
    half_depth: float = float("nan")
    dims_frozen: bool = False
    bones_frozen: bool = False
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    stamp_ns: int | None = None

    # -- construction ------------------------------------------------------------------------
    @staticmethod
    def from_pose(chest: np.ndarray, yaw: float, lean: float, height: float, shoulder_width: float,
                  **kw) -> "TorsoState":
        """The rigid upper-body model: neck, head and shoulders from the chest, the rotation
        (yaw, lean) and the dimensions, by the ratios of the module docstring (the upper body
        turns and leans as one piece). ``kw``: the other fields."""
        c = np.asarray(chest, dtype=float).copy()
        _, l, u = _axes(yaw, lean)
        H = float(height)
        dn = (NECK_FRACTION - CHEST_FRACTION) * H
        sh = c + (dn - SHOULDER_BELOW_NECK) * u
        half = 0.5 * float(shoulder_width)
        kw.setdefault("upper_arm", UPPER_ARM_FRACTION * H)
        kw.setdefault("forearm", FOREARM_FRACTION * H)
        return TorsoState(chest=c, neck=c + dn * u, head=c + (HEAD_FRACTION - CHEST_FRACTION) * H * u,
                          right_shoulder=sh - half * l, left_shoulder=sh + half * l,
                          yaw=float(yaw), lean=float(lean), height=H, shoulder_width=float(shoulder_width), **kw)

    def moved(self, chest: np.ndarray | None = None, yaw: float | None = None, lean: float | None = None,
              **kw) -> "TorsoState":
        """The same body at another pose (the joints rebuilt by :meth:`from_pose`)."""
        fields_ = {k: getattr(self, k) for k in ("upper_arm", "forearm", "arm_radius", "confidence", "half_width",
                                                 "half_depth", "dims_frozen", "bones_frozen", "velocity",
                                                 "stamp_ns")}
        fields_.update(kw)
        h = fields_.pop("height", self.height)
        sw = fields_.pop("shoulder_width", self.shoulder_width)
        return TorsoState.from_pose(self.chest if chest is None else chest, self.yaw if yaw is None else yaw,
                                    self.lean if lean is None else lean, h, sw, **fields_)

    # -- views -------------------------------------------------------------------------------
    def rotation(self) -> np.ndarray:
        """3x3, rows forward, left, up of the upper body in the workcell frame (the lean tilts
        forward and up; left stays horizontal). With ``lean`` 0 it is :func:`.shapes.body_axes`."""
        return np.stack(_axes(self.yaw, self.lean))

    def heading(self) -> np.ndarray:
        """3x3, rows forward, left, up with the lean left out (up = +Z)."""
        return np.stack(_axes(self.yaw, 0.0))

    def joints(self) -> np.ndarray:
        """(9, 3) in ``joints.JOINT_NAMES`` order: the five torso joints, NaN for the arms."""
        j = np.full((N_JOINTS, 3), np.nan)
        j[CHEST], j[NECK], j[HEAD] = self.chest, self.neck, self.head
        j[R_SHOULDER], j[L_SHOULDER] = self.right_shoulder, self.left_shoulder
        return j

    def shoulder(self, side: str) -> np.ndarray:
        return shoulder_of(self, side)

    def body_config(self) -> BodyConfig:
        """The five torso joints as a :class:`.body_config.BodyConfig` (for the KinematicTree and
        the shape model)."""
        return BodyConfig(chest=self.chest.copy(), neck=self.neck.copy(), head=self.head.copy(),
                          right_shoulder=self.right_shoulder.copy(), left_shoulder=self.left_shoulder.copy(),
                          subject="estimated", error_m=None)


def _axes(yaw: float, lean: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cy, sy = math.cos(yaw), math.sin(yaw)
    cl, sl = math.cos(lean), math.sin(lean)
    f0 = np.array([cy, sy, 0.0])
    left = np.array([-sy, cy, 0.0])
    up = cl * UP + sl * f0
    fwd = cl * f0 - sl * UP
    return fwd, left, up


def _quantile(x: np.ndarray, q: float) -> float:
    """The ``q`` (0..1) order statistic of ``x`` (no interpolation; cheaper than np.percentile)."""
    k = int(round(q * (len(x) - 1)))
    return float(np.partition(x, k)[k])


def alpha_beta_gains(dt: float, accel: float, noise: float) -> tuple[float, float]:
    """Steady-state alpha-beta gains (Kalata 1984) for a frame interval ``dt`` (s), a random
    acceleration of ``accel`` (units/s^2) and a measurement noise of ``noise`` (units, one sd):
    tracking index L = accel dt^2 / noise, r = (4 + L - sqrt(8 L + L^2)) / 4, alpha = 1 - r^2,
    beta = 2 (2 - alpha) - 4 r. A higher frame rate gives smaller gains per frame but about the
    same response in time."""
    lam = accel * dt * dt / max(noise, 1e-9)
    r = (4.0 + lam - math.sqrt(8.0 * lam + lam * lam)) / 4.0
    alpha = 1.0 - r * r
    return alpha, 2.0 * (2.0 - alpha) - 4.0 * r


def wrap_angle(a: float) -> float:
    """``a`` into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def height_priors(height: float) -> dict[str, float]:
    """Bone lengths and shoulder width from the standing height (the module docstring's ratios)."""
    h = float(height)
    return {"upper_arm": UPPER_ARM_FRACTION * h, "forearm": FOREARM_FRACTION * h,
            "shoulder_width": SHOULDER_WIDTH_FRACTION * h, "hand": HAND_FRACTION * h}


# ------------------------------------------------------------------------------------------------
# Finding the person: connected blobs of a coarse XY occupancy grid


@nb.njit(cache=True)
def _label_cells(occ: np.ndarray) -> np.ndarray:
    """8-connected components of a 2-D bool grid: labels 1.. (0 = empty)."""
    nx, ny = occ.shape
    lab = np.zeros((nx, ny), dtype=np.int32)
    stack = np.empty((nx * ny, 2), dtype=np.int32)
    cur = 0
    for i in range(nx):
        for j in range(ny):
            if not occ[i, j] or lab[i, j] != 0:
                continue
            cur += 1
            lab[i, j] = cur
            stack[0, 0] = i
            stack[0, 1] = j
            top = 1
            while top > 0:
                top -= 1
                a = stack[top, 0]
                b = stack[top, 1]
                for da in range(-1, 2):
                    for db in range(-1, 2):
                        x = a + da
                        y = b + db
                        if x < 0 or y < 0 or x >= nx or y >= ny:
                            continue
                        if occ[x, y] and lab[x, y] == 0:
                            lab[x, y] = cur
                            stack[top, 0] = x
                            stack[top, 1] = y
                            top += 1
    return lab


def person_mask(cloud: np.ndarray, cell: float = 0.05, min_cell_points: int = 2,
                near: np.ndarray | None = None) -> np.ndarray:
    """Bool (N,): the points of the largest dense blob of ``cloud`` (N, 3) seen from above (an XY
    grid of ``cell`` m, cells with at least ``min_cell_points`` points, 8-connected). With
    ``near`` (2,), a blob within 0.3 m of that XY point wins if it holds at least a third of the
    largest's points (the person being followed, not a larger stray blob)."""
    p = np.asarray(cloud)
    if len(p) == 0:
        return np.zeros(0, dtype=bool)
    has_near = near is not None and bool(np.all(np.isfinite(near)))
    nx_, ny_ = (float(near[0]), float(near[1])) if has_near else (0.0, 0.0)
    if p.dtype not in (np.float32, np.float64):
        p = p.astype(np.float64)
    return _person_blob(np.ascontiguousarray(p), float(cell), int(min_cell_points), has_near, nx_, ny_,
                        int(math.ceil(0.3 / cell)))


@nb.njit(cache=True)
def _person_blob(xy, cell, min_pts, has_near, near_x, near_y, r):
    """The kernel of :func:`person_mask`; ``xy`` (N, >=2), only its first two columns are read."""
    n = xy.shape[0]
    lo0, lo1 = xy[0, 0], xy[0, 1]
    hi0, hi1 = lo0, lo1
    for i in range(n):
        lo0 = min(lo0, xy[i, 0])
        lo1 = min(lo1, xy[i, 1])
        hi0 = max(hi0, xy[i, 0])
        hi1 = max(hi1, xy[i, 1])
    nx = int((hi0 - lo0) / cell) + 1
    ny = int((hi1 - lo1) / cell) + 1
    if nx * ny > 4_000_000:  # a stray point far away: coarser cells rather than a huge grid
        cell *= math.sqrt(nx * ny / 4_000_000.0)
        nx = int((hi0 - lo0) / cell) + 1
        ny = int((hi1 - lo1) / cell) + 1
    flat = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny, dtype=np.int64)
    for i in range(n):
        k = int((xy[i, 0] - lo0) / cell) * ny + int((xy[i, 1] - lo1) / cell)
        flat[i] = k
        counts[k] += 1
    occ = np.zeros((nx, ny), dtype=np.bool_)
    any_occ = False
    for k in range(nx * ny):
        if counts[k] >= min_pts:
            occ[k // ny, k % ny] = True
            any_occ = True
    out = np.zeros(n, dtype=np.bool_)
    if not any_occ:
        return out
    lab = _label_cells(occ)
    nlab = 0
    for i in range(nx):
        for j in range(ny):
            nlab = max(nlab, lab[i, j])
    sizes = np.zeros(nlab + 1, dtype=np.int64)
    for i in range(nx):
        for j in range(ny):
            if lab[i, j] > 0:
                sizes[lab[i, j]] += counts[i * ny + j]
    best = 1
    for k in range(1, nlab + 1):
        if sizes[k] > sizes[best]:
            best = k
    if has_near:
        ki = int((near_x - lo0) / cell)
        kj = int((near_y - lo1) / cell)
        cand = 0
        for i in range(max(ki - r, 0), min(ki + r + 1, nx)):
            for j in range(max(kj - r, 0), min(kj + r + 1, ny)):
                c = lab[i, j]
                if c > 0 and (cand == 0 or sizes[c] > sizes[cand]):
                    cand = c
        if cand > 0 and sizes[cand] * 3 >= sizes[best]:
            best = cand
    for i in range(n):
        k = flat[i]
        out[i] = lab[k // ny, k % ny] == best
    return out


def arm_mask_from(cloud: np.ndarray, arm_points: np.ndarray | None, voxel: float = 0.04) -> np.ndarray:
    """Bool (N,) of the cloud points the arms explain. ``arm_points`` is a bool mask over
    ``cloud`` (used as is) or an (M, 3) array of arm points (e.g. the last frame's, as the
    default tracker passes them): cloud points in a voxel of ``voxel`` m holding one, or next to
    one, are marked (the dilation covers some motion between frames)."""
    n = len(cloud)
    if arm_points is None:
        return np.zeros(n, dtype=bool)
    a = np.asarray(arm_points)
    if a.dtype == bool:
        if a.shape != (n,):
            raise ValueError(f"arm_points mask must have shape ({n},), got {a.shape}")
        return a
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"arm_points must be a bool mask (N,) or points (M, 3), got shape {a.shape}")
    a = a[np.all(np.isfinite(a), axis=1)]
    if len(a) == 0 or n == 0:
        return np.zeros(n, dtype=bool)
    lo = a.min(axis=0) - 2.0 * voxel  # the arm points' box: cloud points outside it are no arm's
    hi = a.max(axis=0) + 2.0 * voxel
    dims = np.floor((hi - lo) / voxel).astype(np.int64) + 2
    if np.prod(dims) > 4_000_000:
        voxel = float(voxel * np.cbrt(np.prod(dims) / 4_000_000.0))
        dims = np.floor((hi - lo) / voxel).astype(np.int64) + 2
    return _mark_voxels(np.ascontiguousarray(cloud, dtype=np.float64), np.ascontiguousarray(a, dtype=np.float64),
                        lo.astype(np.float64), float(voxel), int(dims[0]), int(dims[1]), int(dims[2]))


@nb.njit(cache=True)
def _mark_voxels(cloud, arm, lo, h, nx, ny, nz):
    occ = np.zeros((nx, ny, nz), dtype=np.bool_)
    for k in range(arm.shape[0]):
        i = int((arm[k, 0] - lo[0]) / h)
        j = int((arm[k, 1] - lo[1]) / h)
        m = int((arm[k, 2] - lo[2]) / h)
        for di in range(-1, 2):
            for dj in range(-1, 2):
                for dm in range(-1, 2):
                    a, b, c = i + di, j + dj, m + dm
                    if 0 <= a < nx and 0 <= b < ny and 0 <= c < nz:
                        occ[a, b, c] = True
    out = np.zeros(cloud.shape[0], dtype=np.bool_)
    for k in range(cloud.shape[0]):
        i = int((cloud[k, 0] - lo[0]) / h)
        j = int((cloud[k, 1] - lo[1]) / h)
        m = int((cloud[k, 2] - lo[2]) / h)
        if 0 <= i < nx and 0 <= j < ny and 0 <= m < nz:
            out[k] = occ[i, j, m]
    return out


# ------------------------------------------------------------------------------------------------
# The torso's cross-section: the innermost surface around its centre, and an ellipse through it


@nb.njit(cache=True)
def _innermost(q: np.ndarray, nbins: int, band: float) -> tuple[np.ndarray, np.ndarray]:
    """The innermost surface around the origin: per point of ``q`` (M, 2), whether it lies within
    ``band`` of the smallest radius of its angular bin (``nbins`` around the origin), and per bin
    the mean (x, y) of those points and their count ((nbins, 3)). Arms and hands are outside
    the torso, so the innermost surface seen from the torso's centre is the torso's."""
    M = q.shape[0]
    rmin = np.full(nbins, 1e9)
    b = np.empty(M, dtype=np.int64)
    r = np.empty(M)
    for i in range(M):
        r[i] = math.sqrt(q[i, 0] * q[i, 0] + q[i, 1] * q[i, 1])
        k = int((math.atan2(q[i, 1], q[i, 0]) + math.pi) / (2.0 * math.pi) * nbins)
        if k >= nbins:
            k = nbins - 1
        b[i] = k
        if r[i] < rmin[k]:
            rmin[k] = r[i]
    inner = np.zeros(M, dtype=np.bool_)
    cells = np.zeros((nbins, 3))
    for i in range(M):
        k = b[i]
        if r[i] <= rmin[k] + band:
            inner[i] = True
            cells[k, 0] += q[i, 0]
            cells[k, 1] += q[i, 1]
            cells[k, 2] += 1.0
    for k in range(nbins):
        if cells[k, 2] > 0:
            cells[k, 0] /= cells[k, 2]
            cells[k, 1] /= cells[k, 2]
    return inner, cells


@nb.njit(cache=True)
def _mirror_scores(pts: np.ndarray, yaws: np.ndarray, shifts: np.ndarray, cell: float, reach: float) -> np.ndarray:
    """(len(yaws), len(shifts)): how well the points ``pts`` (M, 2, relative to the torso's
    centre) land on other points when mirrored across the sagittal line of that yaw, moved
    sideways by that shift: per point 1 on an occupied ``cell``, 2/3 next to one, 1/3 two cells
    off (a graded score, so a nearly symmetric section still has one best yaw)."""
    n = int(2.0 * reach / cell) + 5
    occ = np.zeros((n, n))
    for i in range(pts.shape[0]):
        a = int((pts[i, 0] + reach) / cell) + 2
        b = int((pts[i, 1] + reach) / cell) + 2
        if 2 <= a < n - 2 and 2 <= b < n - 2:
            for da in range(-2, 3):
                for db in range(-2, 3):
                    w = 1.0 - max(abs(da), abs(db)) / 3.0
                    if w > occ[a + da, b + db]:
                        occ[a + da, b + db] = w
    out = np.zeros((len(yaws), len(shifts)))
    for k in range(len(yaws)):
        c = math.cos(yaws[k])
        s = math.sin(yaws[k])
        c2 = c * c - s * s  # mirroring across the line at angle yaw: a reflection by 2 yaw
        s2 = 2.0 * s * c
        for m in range(len(shifts)):
            ox = -2.0 * shifts[m] * s  # the line moved sideways by the shift
            oy = 2.0 * shifts[m] * c
            acc = 0.0
            for i in range(pts.shape[0]):
                x = c2 * pts[i, 0] + s2 * pts[i, 1] + ox
                y = s2 * pts[i, 0] - c2 * pts[i, 1] + oy
                a = int((x + reach) / cell) + 2
                b = int((y + reach) / cell) + 2
                if 0 <= a < n and 0 <= b < n:
                    acc += occ[a, b]
            out[k, m] = acc
    return out


def sagittal_yaw(pts: np.ndarray, yaw0: float, span: float = math.radians(24.0), step: float = math.radians(1.0),
                 max_shift: float = 0.03, max_points: int = 200) -> tuple[float, float, float]:
    """The yaw (mod pi) whose sagittal line makes the torso's cross-section ``pts`` (M, 2, the
    innermost surface relative to its centre) most mirror-symmetric, searched within ``span`` of
    ``yaw0`` (coarse to fine, down to ``step``); also the sideways shift of that line (m) and the
    share of points with a mirror partner. The body is left-right symmetric even where the
    section is not an ellipse (the front bulges), which a fitted ellipse's axes are not robust
    to. At most ``max_points`` points are used (an even subsample)."""
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    if len(pts) > max_points:  # contiguous: one kernel specialisation, warmed up at start
        pts = np.ascontiguousarray(pts[:: int(math.ceil(len(pts) / max_points))])
    coarse = max(3.0 * step, span / 8.0)
    yaw, shift = yaw0, 0.0
    sc = None
    for st_yaw, half, st_sh, half_sh in ((coarse, span, 0.015, max_shift), (step, coarse, 0.0025, 0.0075)):
        yaws = yaw + np.arange(-half, half + 1e-9, st_yaw)
        shifts = shift + np.arange(-half_sh, half_sh + 1e-9, st_sh)
        sc = _mirror_scores(pts, yaws, shifts, 0.007, 0.45)
        prof = sc.max(axis=1)
        k = int(np.argmax(prof))
        # the plateau of equally good yaws: its middle
        best = prof[k]
        lo = k
        while lo > 0 and prof[lo - 1] >= best:
            lo -= 1
        hi = k
        while hi < len(prof) - 1 and prof[hi + 1] >= best:
            hi += 1
        yaw = 0.5 * (yaws[lo] + yaws[hi])
        if lo == hi and 0 < k < len(prof) - 1:  # a parabola through the neighbours
            a, b, c = prof[k - 1], prof[k], prof[k + 1]
            den = a - 2.0 * b + c
            if den < 0:
                yaw += float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) * st_yaw
        shift = float(shifts[int(np.argmax(sc[k]))])
    return float(yaw) % math.pi, shift, float(sc.max() / max(len(pts), 1))


@dataclass(frozen=True)
class Ellipse:
    """``centre`` (2,), ``axes`` (2, 2) rows = unit major, minor axis; ``semi`` (major, minor) m;
    ``coverage`` the share of angular bins around the centre that held torso points."""

    centre: np.ndarray
    axes: np.ndarray
    semi: tuple[float, float]
    coverage: float
    inner: np.ndarray | None = None  # (K, 2) the innermost surface's points, relative to ``centre``

    @property
    def aspect(self) -> float:
        return self.semi[0] / max(self.semi[1], 1e-9)


def _direct_ellipse(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray | None:
    """Weighted direct least-squares ellipse (Fitzgibbon, Pilu & Fisher 1999, in the numerically
    stable form of Halir & Flusser 1998): the conic (A, B, C, D, E, F), or None."""
    sw = np.sqrt(w)
    D1 = np.stack([x * x, x * y, y * y], axis=1) * sw[:, None]
    D2 = np.stack([x, y, np.ones_like(x)], axis=1) * sw[:, None]
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        T = -np.linalg.solve(S3, S2.T)
        M = S1 + S2 @ T
        M = np.stack([M[2] / 2.0, -M[1], M[0] / 2.0])
        _, V = np.linalg.eig(M)
    except np.linalg.LinAlgError:
        return None
    V = np.real(V)
    ok = np.nonzero(4.0 * V[0] * V[2] - V[1] ** 2 > 0)[0]
    if len(ok) == 0:
        return None
    a1 = V[:, ok[0]]
    return np.concatenate([a1, T @ a1])


def _conic_to_ellipse(c: np.ndarray):
    """Centre (2,), axes rows (major, minor) and semi-axes (2,) of a conic, or None."""
    if c[0] + c[2] < 0:
        c = -c  # the same conic, positive definite
    A, B, C, D, E, F = c
    Q = np.array([[A, B / 2.0], [B / 2.0, C]])
    try:
        centre = np.linalg.solve(2.0 * Q, -np.array([D, E]))
    except np.linalg.LinAlgError:
        return None
    k = -(F + 0.5 * (D * centre[0] + E * centre[1]))
    ev, V = np.linalg.eigh(Q)
    if not (ev[0] * k > 0 and ev[1] * k > 0):
        return None
    return centre, V.T, np.sqrt(k / ev)  # ev ascending: the first axis is the major one


def _ellipse_residual(xy: np.ndarray, centre: np.ndarray, axes: np.ndarray, semi) -> np.ndarray:
    """Approximate distance (m) of points from an ellipse: its scaled radial offset."""
    loc = (xy - centre) @ np.asarray(axes).T
    r = np.sqrt((loc[:, 0] / semi[0]) ** 2 + (loc[:, 1] / semi[1]) ** 2)
    return (r - 1.0) * np.sqrt(semi[0] * semi[1])


def fit_ellipse_reference(xy: np.ndarray, w: np.ndarray | None = None, iters: int = 3, tol: float = 0.02):
    """:func:`fit_ellipse` in plain numpy (the reference its numba kernel is tested against)."""
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) < 6:
        return None
    w = np.ones(len(xy)) if w is None else np.asarray(w, dtype=np.float64)
    m = xy.mean(axis=0)
    s = 0.2  # conditioning: metres -> about unit coordinates
    x, y = (xy[:, 0] - m[0]) / s, (xy[:, 1] - m[1]) / s
    out = None
    ww = w.copy()
    for _ in range(iters):
        conic = _direct_ellipse(x, y, ww)
        e = None if conic is None else _conic_to_ellipse(conic)
        if e is None:
            break
        c, ax, semi = e
        out = (c * s + m, ax, semi * s)
        u = _ellipse_residual(xy, out[0], ax, out[2]) / tol
        ww = w * np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
        if (ww > 0).sum() < 6:
            break
    return out


def fit_ellipse(xy: np.ndarray, w: np.ndarray | None = None, iters: int = 3, tol: float = 0.02):
    """Robust ellipse through points (M, 2): the direct least-squares fit (Fitzgibbon, Pilu &
    Fisher 1999, in the stable form of Halir & Flusser 1998), refitted with Tukey weights on the
    residual (``tol`` m: points further off get none). Returns (centre (2,), axes (2, 2) rows
    major/minor, semi (2,)) or None. A numba kernel (the fits are on a few dozen points, so numpy's
    per-call overhead would dominate); :func:`fit_ellipse_reference` is the same in numpy."""
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    if len(xy) < 6:
        return None
    w = np.ones(len(xy)) if w is None else np.ascontiguousarray(w, dtype=np.float64)
    r = _fit_ellipse_kernel(xy, w, int(iters), float(tol))
    if not r[0] > 0:
        return None
    return np.array([r[1], r[2]]), np.array([[r[3], r[4]], [-r[4], r[3]]]), np.array([r[5], r[6]])


@nb.njit(cache=True)
def _eig3_real(M):
    """Real eigenvalues (up to 3) and eigenvectors (columns) of a 3x3 real matrix; count."""
    a = -(M[0, 0] + M[1, 1] + M[2, 2])
    b = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0] + M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]
         + M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
    c = -(M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]) - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
          + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
    # depressed cubic t^3 + p t + q, lambda = t - a / 3
    p = b - a * a / 3.0
    q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c
    lams = np.zeros(3)
    n = 0
    disc = q * q / 4.0 + p * p * p / 27.0
    if disc > 0:
        sq = math.sqrt(disc)
        u = -q / 2.0 + sq
        v = -q / 2.0 - sq
        lams[0] = math.copysign(abs(u) ** (1.0 / 3.0), u) + math.copysign(abs(v) ** (1.0 / 3.0), v) - a / 3.0
        n = 1
    else:
        r = math.sqrt(max(-p / 3.0, 0.0))
        if r < 1e-300:
            lams[0] = -a / 3.0
            n = 1
        else:
            phi = math.acos(max(-1.0, min(1.0, -q / (2.0 * r * r * r))))
            for k in range(3):
                lams[k] = 2.0 * r * math.cos((phi - 2.0 * math.pi * k) / 3.0) - a / 3.0
            n = 3
    vecs = np.zeros((3, 3))
    for k in range(n):
        A = M.copy()
        for i in range(3):
            A[i, i] -= lams[k]
        best = -1.0
        for i in range(3):
            j = (i + 1) % 3
            cx = A[i, 1] * A[j, 2] - A[i, 2] * A[j, 1]
            cy = A[i, 2] * A[j, 0] - A[i, 0] * A[j, 2]
            cz = A[i, 0] * A[j, 1] - A[i, 1] * A[j, 0]
            nn = cx * cx + cy * cy + cz * cz
            if nn > best:
                best = nn
                vecs[0, k], vecs[1, k], vecs[2, k] = cx, cy, cz
        nn = math.sqrt(max(best, 1e-300))
        for i in range(3):
            vecs[i, k] /= nn
    return lams, vecs, n


@nb.njit(cache=True)
def _solve3(A, b):
    """x with A x = b for a 3x3 A (Cramer's rule); ok flag."""
    det = (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
           + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))
    x = np.zeros(b.shape)
    if abs(det) < 1e-300:
        return x, False
    inv = np.empty((3, 3))
    inv[0, 0] = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    inv[0, 1] = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    inv[0, 2] = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    inv[1, 0] = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    inv[1, 1] = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    inv[1, 2] = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    inv[2, 0] = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    inv[2, 1] = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    inv[2, 2] = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    for i in range(3):
        for j in range(b.shape[1]):
            acc = 0.0
            for k in range(3):
                acc += inv[i, k] * b[k, j]
            x[i, j] = acc / det
    return x, True


@nb.njit(cache=True)
def _fit_ellipse_kernel(xy, w0, iters, tol):
    """(ok, cx, cy, major x, major y, semi major, semi minor) of :func:`fit_ellipse`."""
    out = np.zeros(7)
    n = xy.shape[0]
    mx = 0.0
    my = 0.0
    for i in range(n):
        mx += xy[i, 0]
        my += xy[i, 1]
    mx /= n
    my /= n
    s = 0.2
    w = w0.copy()
    for _ in range(iters):
        S1 = np.zeros((3, 3))
        S2 = np.zeros((3, 3))
        S3 = np.zeros((3, 3))
        cnt = 0
        for i in range(n):
            if w[i] <= 0:
                continue
            cnt += 1
            x = (xy[i, 0] - mx) / s
            y = (xy[i, 1] - my) / s
            d1 = (x * x, x * y, y * y)
            d2 = (x, y, 1.0)
            for a in range(3):
                for b in range(3):
                    S1[a, b] += w[i] * d1[a] * d1[b]
                    S2[a, b] += w[i] * d1[a] * d2[b]
                    S3[a, b] += w[i] * d2[a] * d2[b]
        if cnt < 6:
            break
        T, ok = _solve3(S3, -S2.T.copy())
        if not ok:
            break
        Mm = S1 + S2 @ T
        M = np.empty((3, 3))
        for b in range(3):
            M[0, b] = Mm[2, b] / 2.0
            M[1, b] = -Mm[1, b]
            M[2, b] = Mm[0, b] / 2.0
        lams, V, nl = _eig3_real(M)
        k = -1
        for j in range(nl):
            if 4.0 * V[0, j] * V[2, j] - V[1, j] ** 2 > 0:
                k = j
                break
        if k < 0:
            break
        A, B, C = V[0, k], V[1, k], V[2, k]
        D = T[0, 0] * A + T[0, 1] * B + T[0, 2] * C
        E = T[1, 0] * A + T[1, 1] * B + T[1, 2] * C
        F = T[2, 0] * A + T[2, 1] * B + T[2, 2] * C
        den = 4.0 * A * C - B * B
        if not den > 0:
            break
        cx = (B * E - 2.0 * C * D) / den
        cy = (B * D - 2.0 * A * E) / den
        kk = -(F + 0.5 * (D * cx + E * cy))
        # the quadratic form's eigen-decomposition (2x2 symmetric)
        tr = A + C
        df = math.sqrt((A - C) ** 2 + B * B)
        e1 = 0.5 * (tr - df)  # smaller eigenvalue: the major axis
        e2 = 0.5 * (tr + df)
        if not (e1 * kk > 0 and e2 * kk > 0):
            break
        if abs(B) > 1e-12:
            vx, vy = e1 - C, B / 2.0
        elif A <= C:
            vx, vy = 1.0, 0.0
        else:
            vx, vy = 0.0, 1.0
        nv = math.sqrt(vx * vx + vy * vy)
        vx /= nv
        vy /= nv
        a1 = math.sqrt(kk / e1) * s
        a2 = math.sqrt(kk / e2) * s
        ccx = cx * s + mx
        ccy = cy * s + my
        out[0], out[1], out[2], out[3], out[4], out[5], out[6] = 1.0, ccx, ccy, vx, vy, a1, a2
        g = math.sqrt(a1 * a2)
        alive = 0
        for i in range(n):
            dx = xy[i, 0] - ccx
            dy = xy[i, 1] - ccy
            u1 = (dx * vx + dy * vy) / a1
            u2 = (-dx * vy + dy * vx) / a2
            u = (math.sqrt(u1 * u1 + u2 * u2) - 1.0) * g / tol
            w[i] = w0[i] * (1.0 - u * u) ** 2 if abs(u) < 1.0 else 0.0
            if w[i] > 0:
                alive += 1
        if alive < 6:
            break
    return out


def torso_section(q: np.ndarray, nbins: int = 32, band: float = 0.015, min_bins: int = 10) -> Ellipse | None:
    """The torso's horizontal cross-section from a slice's points ``q`` (M, 2) relative to a
    guess of its centre (within a few cm): an ellipse through the innermost surface of each
    angular bin (:func:`_innermost`), refitted once around the new centre. None if too few bins
    hold points or no plausible ellipse (semi-axes 4-30 cm) fits."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    shift = np.zeros(2)
    best = None
    for _ in range(2):
        inner, cells = _innermost(q - shift, nbins, band)
        have = cells[:, 2] > 0
        if have.sum() < min_bins:
            return best
        fit = fit_ellipse(cells[have, :2] + shift, w=np.sqrt(cells[have, 2]))
        if fit is None:
            return best
        c, ax, semi = fit
        if not (0.06 <= semi[0] <= 0.30 and 0.04 <= semi[1] <= 0.25) or np.linalg.norm(c) > 0.2:
            return best
        best = Ellipse(c, ax, (float(semi[0]), float(semi[1])), float(have.mean()), q[inner] - c)
        if np.linalg.norm(c - shift) < 0.01:
            break
        shift = c
    return best


# ------------------------------------------------------------------------------------------------
# One frame


@dataclass(frozen=True)
class EstimatorSettings:
    """Tunables of :func:`estimate_torso` (metres unless said)."""

    grid_cell: float = 0.05  # the XY occupancy grid that finds the person
    max_points: int = 6000  # the person's points used (an even subsample of more)
    head_radius: float = 0.15  # horizontal radius of the head column around its centre
    shoulder_band: tuple[float, float] = (0.05, 0.05)  # the shoulder slice: below / above the shoulders
    strip_half: float = 0.07  # half-width of the shoulder strip (about the shoulder girdle's radius)
    strip_reach: float = 0.32  # its half-length along the shoulder line
    max_slice_radius: float = 0.42  # slice points further from the head column are not torso
    yaw_step: float = math.radians(2.0)  # the shoulder-line search
    prior_yaw_window: float = math.radians(20.0)  # searched either side of the prior's yaw
    shoulder_pad: float = 1.6  # the shoulder's flesh beyond the joint along the shoulder line, in arm radii
    arm_clearance: float = 0.12  # arm points nearer than this to the shoulders count as torso
    head_back_offset: float = 0.0  # the head column's centre lies this far behind the head joint
    section_bias: float = 0.005  # the chest section's centre lies this far ahead of the chest joint (clothes)
    lean_limits: tuple[float, float] = (math.radians(-15.0), math.radians(50.0))
    chest_band: tuple[float, float] = (0.25, 0.08)  # the chest slice: this far below the shoulders
    min_aspect: float = 1.12  # a rounder chest section does not give the shoulder line
    # a section at least this elongated overrules a prior whose shoulder line is more than
    # ``overrule_gap`` off its long axis (a track that turned away from the data keeps turning)
    overrule_aspect: float = 1.2
    overrule_gap: float = math.radians(35.0)
    overrule_min_inner: int = 100  # ... and holds this many inner points
    overrule_min_coverage: float = 0.7  # ... around this share of its perimeter
    max_aspect: float = 2.0  # a more elongated section is no trunk (arms across it, few points)
    # a shoulder line more than this off the prior's: its side is chosen as without a prior
    side_gap: float = math.radians(60.0)
    # a section at least this elongated gives the shoulder line by its long axis when the mirror
    # symmetry's line is more than ``sagittal_gap`` off it
    ellipse_aspect: float = 1.35
    sagittal_gap: float = math.radians(8.0)
    # faster than this (m/s, the prior's ``velocity``: the tracker gives the mean over the last
    # 0.6-1 s, not the filter's, which an arm's swing can kick) along the facing line (within
    # 45 degrees), the person faces the way they walk
    walking_speed: float = 0.6


DEFAULT_SETTINGS = EstimatorSettings()


@nb.njit(cache=True)
def _strip_scores(q: np.ndarray, yaws: np.ndarray, half: float, reach: float) -> np.ndarray:
    """For each candidate yaw: the (parabolically weighted) number of points ``q`` (M, 2, relative
    to the torso's centre) inside the strip of half-width ``half`` and half-length ``reach``
    along that yaw's shoulder line."""
    out = np.zeros(len(yaws))
    for k in range(len(yaws)):
        c = math.cos(yaws[k])
        s = math.sin(yaws[k])
        acc = 0.0
        for i in range(q.shape[0]):
            fw = q[i, 0] * c + q[i, 1] * s
            if abs(fw) >= half:
                continue
            lt = -q[i, 0] * s + q[i, 1] * c
            if abs(lt) >= reach:
                continue
            u = fw / half
            acc += 1.0 - u * u
        out[k] = acc
    return out


def shoulder_line(q: np.ndarray, settings: EstimatorSettings = DEFAULT_SETTINGS, around: float | None = None
                  ) -> tuple[float, float, float] | None:
    """The shoulder line through points ``q`` (M, 2) of the shoulder slice, relative to the
    torso's centre: the strip along which the most points lie (the shoulder girdle; arms reaching
    forward lie outside it, arms held sideways along it), then refined by the strip points'
    principal axis. Returns (yaw mod pi, the strip points' median offset forward (m), contrast:
    best score over the score 90 degrees off). ``around``: search only near this yaw."""
    st = settings
    if len(q) < 20:
        return None
    if around is None:
        yaws = np.arange(0.0, math.pi, st.yaw_step)
    else:
        yaws = around + np.arange(-st.prior_yaw_window, st.prior_yaw_window + 1e-9, st.yaw_step)
    q = np.ascontiguousarray(q, dtype=np.float64)
    sc = _strip_scores(q, yaws, st.strip_half, st.strip_reach)
    k = int(np.argmax(sc))
    if not sc[k] > 0:
        return None
    yaw = float(yaws[k])
    # refine: principal axis of the strip's points
    c, s = math.cos(yaw), math.sin(yaw)
    fw = q[:, 0] * c + q[:, 1] * s
    lt = -q[:, 0] * s + q[:, 1] * c
    m = (np.abs(fw) < st.strip_half) & (np.abs(lt) < st.strip_reach)
    if m.sum() >= 10:
        d = q[m] - np.median(q[m], axis=0)
        cov = d.T @ d
        ev, V = np.linalg.eigh(cov)
        major = V[:, 1]
        yaw_r = math.atan2(-major[0], major[1])  # major = left: forward = left x up
        dy = wrap_angle(2.0 * (yaw_r - yaw)) / 2.0  # the same line, either direction
        if abs(dy) < 2.0 * st.yaw_step:
            yaw += dy
            c, s = math.cos(yaw), math.sin(yaw)
            fw = q[:, 0] * c + q[:, 1] * s
            lt = -q[:, 0] * s + q[:, 1] * c
            m = (np.abs(fw) < st.strip_half) & (np.abs(lt) < st.strip_reach)
    off = float(np.median(fw[m])) if m.any() else 0.0
    ortho = _strip_scores(q, np.array([yaw + math.pi / 2.0]), st.strip_half, st.strip_reach)[0]
    return yaw % math.pi, off, float(sc[k] / max(ortho, 1.0))


@nb.njit(cache=True)
def _finite_rows(p):
    """Bool (N,): rows of ``p`` (N, 3) with three finite coordinates."""
    out = np.empty(p.shape[0], dtype=np.bool_)
    for i in range(p.shape[0]):
        out[i] = math.isfinite(p[i, 0]) and math.isfinite(p[i, 1]) and math.isfinite(p[i, 2])
    return out


@nb.njit(cache=True)
def _head_column(P, cx, cy, use_col, r2_col, r2_head):
    """The head in the person's points ``P`` (N, 3): the 6th highest z in the column (within
    ``sqrt(r2_col)`` of (cx, cy) when ``use_col``; all points otherwise, or when the column
    holds fewer than 20), the mean XY of the points up to 6 cm below it, then the mean XY of the
    head's points (within ``sqrt(r2_head)`` of that, 2-22 cm below the top). Returns (top,
    head xy (2,), head point count, min z, max z)."""
    n = P.shape[0]
    best = np.full(6, -1e9)  # the six highest z, descending
    z_lo, z_hi = 1e9, -1e9
    cnt = 0
    for i in range(n):
        z = P[i, 2]
        z_lo = min(z_lo, z)
        z_hi = max(z_hi, z)
    for attempt in range(2):
        col = use_col and attempt == 0
        cnt = 0
        best[:] = -1e9
        for i in range(n):
            if col:
                dx = P[i, 0] - cx
                dy = P[i, 1] - cy
                if dx * dx + dy * dy >= r2_col:
                    continue
            cnt += 1
            z = P[i, 2]
            if z > best[5]:
                k = 5
                while k > 0 and best[k - 1] < z:
                    best[k] = best[k - 1]
                    k -= 1
                best[k] = z
        if cnt >= 20 or not col:
            break
        use_col = False
    top = best[min(5, cnt - 1)] if cnt > 0 else z_hi
    sx, sy, m = 0.0, 0.0, 0
    for i in range(n):
        z = P[i, 2]
        if z > top - 0.06 and z <= top + 0.05:
            if use_col:
                dx = P[i, 0] - cx
                dy = P[i, 1] - cy
                if dx * dx + dy * dy >= r2_col:
                    continue
            sx += P[i, 0]
            sy += P[i, 1]
            m += 1
    hxy = np.zeros(2)
    if m > 0:
        hxy[0], hxy[1] = sx / m, sy / m
    sx, sy, nh = 0.0, 0.0, 0
    for i in range(n):
        z = P[i, 2]
        if z > top - 0.22 and z < top - 0.02:
            dx = P[i, 0] - hxy[0]
            dy = P[i, 1] - hxy[1]
            if dx * dx + dy * dy < r2_head:
                sx += P[i, 0]
                sy += P[i, 1]
                nh += 1
    if nh >= 10:
        hxy[0], hxy[1] = sx / nh, sy / nh
    return top, hxy, nh, z_lo, z_hi


@nb.njit(cache=True)
def _slice(P, arm, z_lo, z_hi, cx, cy, r2, with_arm):
    """Indices of the points of ``P`` (N, 3) with z in (z_lo, z_hi) within sqrt(r2) of (cx, cy)
    in XY, leaving out ``arm`` points unless ``with_arm``."""
    out = np.empty(P.shape[0], dtype=np.int64)
    m = 0
    for i in range(P.shape[0]):
        z = P[i, 2]
        if z <= z_lo or z >= z_hi or (arm[i] and not with_arm):
            continue
        dx = P[i, 0] - cx
        dy = P[i, 1] - cy
        if dx * dx + dy * dy < r2:
            out[m] = i
            m += 1
    return out[:m]


def estimate_torso(cloud: np.ndarray, prior: TorsoState | None = None, arm_points: np.ndarray | None = None,
                   settings: EstimatorSettings = DEFAULT_SETTINGS, diag: dict | None = None) -> TorsoState | None:
    """The torso of one fused cloud (N, 3) (workcell frame; non-finite rows ignored), or None
    when no person is in it.

    How: the person is the largest blob of an XY occupancy grid (:func:`person_mask`); the head
    top (the 6th highest point of the head's column) gives the height, the head column's points
    the head's centre; a slice of the chest below the arm pits gives the torso's cross-section
    (:func:`torso_section`: an ellipse through the innermost surface around the centre, which
    arms and hands outside the torso do not move), hence the torso's centre; the shoulder line
    is the line across which that section is most mirror-symmetric (:func:`sagittal_yaw`, near
    the prior's yaw or the ellipse's long axis); without a section, the shoulder slice's strip of
    most points (:func:`shoulder_line`); the head's offset ahead of the section gives the lean;
    the shoulder slice's ends along the shoulder line, less the shoulders' flesh, the shoulder
    width. Chest, neck, head and shoulders follow by the rigid upper-body model of
    :meth:`TorsoState.from_pose`.

    ``prior``: the torso expected in this frame (e.g. the tracker's prediction): it picks the
    blob and the head column, narrows the shoulder-line search and picks the yaw's branch
    (without one the person is taken to face the table side, +X, or, walking along the table,
    the station), and supplies the dimensions when they are frozen (``dims_frozen``: then only
    the pose is measured). ``arm_points``: the points the tracked arms explain, a bool mask over
    ``cloud`` or (M, 3) points (see :func:`arm_mask_from`); they are left out of the slices
    except near the prior's shoulders (the arm cylinders start there; the shoulders' flesh is
    torso). ``diag``: if given, filled with intermediate results (for tests and tuning).
    """
    st = settings
    p = np.asarray(cloud)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"cloud must be (N, 3), got shape {p.shape}")
    ok = _finite_rows(p)
    if not ok.all():
        p = p[ok]
        if arm_points is not None and np.asarray(arm_points).dtype == bool:
            arm_points = np.asarray(arm_points)[ok]
    if len(p) < MIN_PERSON_POINTS:
        return None
    arm = arm_mask_from(p, arm_points)
    keep = person_mask(p, st.grid_cell, near=prior.chest[:2] if prior is not None else None)
    if keep.sum() < MIN_PERSON_POINTS:
        return None
    P = np.ascontiguousarray(p[keep], dtype=np.float64)
    arm = arm[keep]
    if diag is not None:
        diag["points"] = P
    if len(P) > st.max_points:  # an even subsample is plenty for the torso's few statistics
        k = int(math.ceil(len(P) / st.max_points))
        P, arm = np.ascontiguousarray(P[::k]), np.ascontiguousarray(arm[::k])  # one specialisation
    if prior is not None and arm.any():
        a_idx = np.nonzero(arm)[0]
        A = P[a_idx]
        near_sh = np.minimum(np.sum((A - prior.right_shoulder) ** 2, axis=1),
                             np.sum((A - prior.left_shoulder) ** 2, axis=1)) < st.arm_clearance ** 2
        arm[a_idx[near_sh]] = False
    xy = P[:, :2]
    diag = {} if diag is None else diag

    # --- the head: the top of the column it is in ------------------------------------------------
    if prior is not None:
        top, hxy, n_head, z_lo, z_hi = _head_column(P, float(prior.head[0]), float(prior.head[1]), True,
                                                    (st.head_radius + 0.15) ** 2, st.head_radius ** 2)
    else:
        top, hxy, n_head, z_lo, z_hi = _head_column(P, 0.0, 0.0, False, 0.0, st.head_radius ** 2)
    lean0 = prior.lean if prior is not None else 0.0
    frozen = prior is not None and prior.dims_frozen and np.isfinite(prior.height)
    H = float(prior.height) if frozen else top / (HIP_FRACTION + (1.0 - HIP_FRACTION) * math.cos(lean0))
    if not (MIN_HEIGHT <= H <= MAX_HEIGHT) or z_hi - z_lo < 0.6:
        return None
    hip_z = HIP_FRACTION * H
    # a frozen height: what the head top is off the model is a crouch or the gait's bob
    dz = top - (hip_z + (1.0 - HIP_FRACTION) * H * math.cos(lean0)) if frozen else 0.0
    dz = float(np.clip(dz, -0.08, 0.08))
    sh_up = (NECK_FRACTION - HIP_FRACTION) * H - SHOULDER_BELOW_NECK  # shoulders above the hip pivot
    head_up = (HEAD_FRACTION - HIP_FRACTION) * H
    sh_z = hip_z + sh_up * math.cos(lean0) + dz
    diag.update(top=top, head_xy=hxy.copy(), n_head=n_head)

    # --- the chest's cross-section: centre and shoulder line -------------------------------------
    b_lo, b_hi = sh_z - st.chest_band[0], sh_z - st.chest_band[1]
    b_mid = 0.5 * (b_lo + b_hi)
    # the guess of the section's centre: below the head (the head leads it by the lean); the
    # head is found even when the prior lags (a walk), the section only near its centre
    f_p = _axes(prior.yaw, 0.0)[0][:2] if prior is not None else np.zeros(2)
    c0 = hxy - (head_up - (b_mid - hip_z)) * math.tan(lean0) * f_p
    # the arms are outside the torso: its innermost surface needs no arm mask (a mask from the
    # last frame, dilated, would take bites out of the chest where the arms were)
    sl = _slice(P, arm, b_lo, b_hi, float(c0[0]), float(c0[1]), st.max_slice_radius ** 2, True)
    ell = torso_section(xy[sl] - c0) if len(sl) >= 30 else None
    conf = 1.0
    yaw_line = None
    if ell is not None:
        centre = c0 + ell.centre
        major = ell.axes[0]
        yaw_e = math.atan2(-major[0], major[1]) % math.pi  # major = left: forward = left x up
        # a section that may overrule: elongated as a trunk is (not more: a corrupt one), with
        # enough inner points all round
        sound = st.overrule_aspect <= ell.aspect <= st.max_aspect and len(ell.inner) >= st.overrule_min_inner \
            and ell.coverage >= st.overrule_min_coverage
        overruled = prior is not None and sound and _line_gap(prior.yaw, yaw_e) > st.overrule_gap
        if prior is not None and not overruled:
            yaw0, span = prior.yaw % math.pi, st.prior_yaw_window
        elif ell.aspect >= st.min_aspect:
            yaw0, span = yaw_e, math.radians(24.0)
        else:
            yaw0, span = 0.5 * math.pi, 0.5 * math.pi
        diag["prior_overruled"] = overruled
        if len(ell.inner) >= 20:
            yaw_line, shift, share = sagittal_yaw(ell.inner, yaw0, span)
            if _depth_exceeds_width(ell.inner, yaw_line, 1.0 if prior is None or overruled else 1.25):
                # a section is mirror-symmetric about both its axes: the sagittal one is the short one
                yaw_line, shift, share = sagittal_yaw(ell.inner, yaw_line + 0.5 * math.pi, math.radians(12.0))
            centre = centre + shift * np.array([-math.sin(yaw_line), math.cos(yaw_line)])
            conf *= float(np.clip(share / 0.6, 0.3, 1.0))
            diag.update(sagittal=(yaw_line, shift, share), ellipse_yaw=yaw_e)
            if st.ellipse_aspect <= ell.aspect <= st.max_aspect and _line_gap(yaw_line, yaw_e) > st.sagittal_gap:
                # a section seen from one side mirrors best about a turned axis; an elongated
                # one's long axis is the better line then
                yaw_line = yaw_e if abs(wrap_angle(yaw_e - yaw_line)) < 0.5 * math.pi else yaw_e + math.pi
        elif ell.aspect >= st.min_aspect:
            yaw_line = yaw_e
        conf *= float(np.clip(ell.coverage / 0.7, 0.3, 1.0))
    else:
        centre = c0.copy()
        conf *= 0.5
    diag.update(section=ell, section_centre=centre.copy())

    # --- the shoulder slice: the shoulder line where the section did not give it ----------------
    z0, z1 = sh_z - st.shoulder_band[0], sh_z + st.shoulder_band[1]
    band_all = _slice(P, arm, z0, z1, float(centre[0]), float(centre[1]), (st.max_slice_radius + 0.2) ** 2, True)
    band = _slice(P, arm, z0, z1, float(centre[0]), float(centre[1]), st.max_slice_radius ** 2, False)
    q = xy[band] - centre
    line = None
    if yaw_line is None:
        around = prior.yaw if prior is not None else None
        line = shoulder_line(q, st, around)
        if line is not None:
            yaw_line = line[0]
            conf *= float(np.clip(line[2] - 1.0, 0.2, 1.0))
        elif prior is not None:
            yaw_line = prior.yaw % math.pi
            conf *= 0.3
        else:
            return None
    diag.update(strip=line)
    yaw, _ = _choose_yaw(yaw_line, prior, centre, st)
    if prior is not None and abs(wrap_angle(yaw - prior.yaw)) > 0.5 * math.pi:
        diag["prior_overruled"] = True  # the front is not the prior's (the walking direction said so)
    f0 = np.array([math.cos(yaw), math.sin(yaw)])
    if ell is not None:
        centre = centre - st.section_bias * f0

    # --- lean: the head centre ahead of the chest's section ----------------------------------------
    if ell is not None:
        hxy_c = hxy + st.head_back_offset * f0
        lean = math.atan2(float((hxy_c - centre) @ f0), max(head_up - (b_mid - hip_z), 0.2))
        lean = float(np.clip(lean, *st.lean_limits))
    else:
        lean = lean0  # the centre came from the head: no lean to measure
    if n_head < 10:
        conf *= 0.5
    # the chest: on the torso's axis through the section's centre
    chest_z = hip_z + (CHEST_FRACTION - HIP_FRACTION) * H * math.cos(lean) + dz
    cxy = centre + (chest_z - b_mid) * math.tan(lean) * f0
    chest = np.array([cxy[0], cxy[1], chest_z])

    # --- shoulder width: the shoulder slice's ends along the shoulder line, less the flesh -------
    if frozen and np.isfinite(prior.shoulder_width):
        sw = float(prior.shoulder_width)
    else:
        c_sh = cxy + ((NECK_FRACTION - CHEST_FRACTION) * H - SHOULDER_BELOW_NECK) * math.sin(lean) * f0
        r_arm = prior.arm_radius if prior is not None and np.isfinite(prior.arm_radius) else ARM_RADIUS_PRIOR
        pad = st.shoulder_pad * r_arm  # the deltoid: a little thicker than the arm
        end = _shoulder_end(xy[band] - c_sh, xy[band_all] - c_sh, yaw, H, pad, st)
        diag["shoulder_end"] = end
        if end is not None:
            sw = 2.0 * (end - pad)
        else:
            sw = (prior.shoulder_width if prior is not None and np.isfinite(prior.shoulder_width)
                  else SHOULDER_WIDTH_FRACTION * H)
            conf *= 0.8
    if ell is not None:
        hw, hd = ell.semi
    else:
        hw, hd = (prior.half_width, prior.half_depth) if prior is not None else (float("nan"), float("nan"))
    if frozen:
        hw, hd = prior.half_width, prior.half_depth
    kw = {}
    if prior is not None:
        for key in ("upper_arm", "forearm", "arm_radius", "bones_frozen"):
            kw[key] = getattr(prior, key)
    return TorsoState.from_pose(chest, yaw, lean, H, sw, confidence=float(np.clip(conf, 0.0, 1.0)),
                                half_width=float(hw), half_depth=float(hd), dims_frozen=frozen, **kw)


def _depth_exceeds_width(pts: np.ndarray, yaw: float, factor: float = 1.0) -> bool:
    """Whether the section ``pts`` (M, 2) is deeper along ``yaw`` than ``factor`` times as wide
    across it (a torso is wider than deep: the yaw is 90 degrees off)."""
    c, s = math.cos(yaw), math.sin(yaw)
    fw = pts[:, 0] * c + pts[:, 1] * s
    lt = -pts[:, 0] * s + pts[:, 1] * c
    d = _quantile(fw, 0.95) - _quantile(fw, 0.05)
    w = _quantile(lt, 0.95) - _quantile(lt, 0.05)
    return bool(d > factor * w)


def _line_gap(a: float, b: float) -> float:
    """The angle between two lines of directions ``a`` and ``b`` (mod pi), 0..pi/2."""
    return abs(wrap_angle(2.0 * (a - b))) / 2.0


def _choose_yaw(yaw_line: float, prior: TorsoState | None, centre: np.ndarray,
                st: EstimatorSettings = DEFAULT_SETTINGS) -> tuple[float, bool]:
    """Of the two directions perpendicular to the shoulder line (``yaw_line`` mod pi): the way
    the person walks, faster than ``walking_speed`` (the prior's velocity); else the prior's
    side, if the line is within ``side_gap`` of the prior's (else the prior says nothing about
    the side: it is the one a track that turned away from the data ended on); else the side of the table
    (+X), unless the shoulder line runs within 20 degrees of X (walking along the table,
    action 6), when the side towards the station (the workcell's origin) is taken.
    Returns (yaw, whether it is ``yaw_line`` + pi)."""
    cands = (wrap_angle(yaw_line), wrap_angle(yaw_line + math.pi))
    v = np.asarray(prior.velocity[:2], float) if prior is not None else np.zeros(2)
    speed = float(np.linalg.norm(v))
    along = (math.cos(cands[0]) * v[0] + math.sin(cands[0]) * v[1]) / speed if speed > 0 else 0.0
    if speed > st.walking_speed and abs(along) > math.cos(math.radians(45.0)):
        # nobody walks backwards at that speed: the front is the way they go (whatever the
        # prior says: a first frame of somebody walking in may have put it behind)
        k = int(along < 0.0)
        return cands[k], bool(k)
    if prior is not None and _line_gap(yaw_line, prior.yaw) <= st.side_gap:
        k = int(abs(wrap_angle(cands[1] - prior.yaw)) < abs(wrap_angle(cands[0] - prior.yaw)))
        return cands[k], bool(k)
    c0, c1 = math.cos(cands[0]), math.cos(cands[1])
    to_station = -np.asarray(centre, float)
    if abs(c0) < math.sin(math.radians(20.0)) and np.linalg.norm(to_station) > 0.3:
        f0 = np.array([math.cos(cands[0]), math.sin(cands[0])])
        k = int(float(f0 @ to_station) < 0.0)
    else:
        k = int(c1 > c0)
    return cands[k], bool(k)


def _shoulder_end(q: np.ndarray, q_all: np.ndarray, yaw: float, H: float, pad: float,
                  st: EstimatorSettings) -> float | None:
    """How far the shoulders reach out from the centre between them (m, half the width across
    the shoulders' flesh), from the shoulder slice's torso points ``q`` (M, 2, relative to that
    centre; ``q_all`` the slice with the arms' points too): per side, the far end (96th
    percentile) of the strip's points along the shoulder line; both sides' mean, or the longer
    where they differ by more than 3 cm. A side whose arm leaves sideways at shoulder height
    (points run on past the end, in the strip or out of it, the arm's or not) gives nothing;
    None when no side does, or the width it makes (less ``pad`` a side) is implausible."""
    c, s = math.cos(yaw), math.sin(yaw)
    fw = q[:, 0] * c + q[:, 1] * s
    lt = (-q[:, 0] * s + q[:, 1] * c)[np.abs(fw) < st.strip_half]
    lt_all = -q_all[:, 0] * s + q_all[:, 1] * c
    max_end = 0.5 * 0.30 * H + 0.10  # broader than anybody's shoulders, plus flesh
    ends = []
    for sign in (1.0, -1.0):
        e = sign * lt
        e = e[(e > 0.05) & (e < max_end + 0.15)]
        if len(e) < 10:
            continue
        end = _quantile(e, 0.96)
        if end > max_end:
            continue  # the arm goes on sideways: no end of the shoulder here
        # an arm leaving sideways and forward leaves the strip but not the slice
        beyond = np.count_nonzero((sign * lt_all > end + 0.02) & (sign * lt_all < end + 0.25))
        if beyond > 0.1 * len(e):
            continue
        ends.append(end)
    if not ends:
        return None
    # a much shorter end is one the cameras see only edge-on (or not at all): take the longer
    half = max(ends) if len(ends) == 2 and abs(ends[0] - ends[1]) > 0.03 else float(np.mean(ends))
    if not 0.16 * H / 2.0 <= half - pad <= 0.30 * H / 2.0:
        return None
    return half


# ------------------------------------------------------------------------------------------------
# Bone lengths and limb radius


@dataclass(frozen=True)
class ArmMeasurement:
    """One arm in one frame, in the torso frame (x forward, y left, z up, origin the chest).

    ``point``/``direction``: the upper arm's axis (a line fitted to its points next to the
    shoulder); ``elbow`` where the forearm's axis meets it (None unless the elbow is bent);
    ``forearm`` elbow to the far end of the forearm's points less the hand (NaN without an
    elbow); ``reach`` shoulder to the far end of a straight arm less the hand (NaN when bent);
    ``radius`` the upper arm's points' median distance from its axis; ``bend`` the angle
    between the two axes (rad, NaN without a forearm axis)."""

    side: str
    point: np.ndarray
    direction: np.ndarray
    elbow: np.ndarray | None
    forearm: float
    reach: float
    radius: float
    bend: float


def _pca_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centroid, unit principal direction and the spread ratio sqrt(l2 / l1) of points (M, 3)."""
    m = pts.mean(axis=0)
    d = pts - m
    ev, V = np.linalg.eigh(d.T @ d)
    return m, V[:, 2], float(math.sqrt(max(ev[1], 0.0) / max(ev[2], 1e-12)))


def _closest_points(p1, d1, p2, d2) -> tuple[np.ndarray, np.ndarray] | None:
    """The closest points of two lines (point, unit direction), or None when parallel."""
    w = p1 - p2
    b = float(d1 @ d2)
    den = 1.0 - b * b
    if den < 1e-6:
        return None
    d, e = float(d1 @ w), float(d2 @ w)
    s = (b * e - d) / den
    t = (e - b * d) / den
    return p1 + s * d1, p2 + t * d2


def torso_local(points: np.ndarray, torso: TorsoState) -> np.ndarray:
    """Workcell points (M, 3) -> the torso frame (x forward, y left, z up, origin the chest)."""
    return (np.asarray(points, dtype=np.float64) - torso.chest) @ torso.rotation().T


def _not_torso(L: np.ndarray, torso: TorsoState, sh_up: float) -> np.ndarray:
    """Bool (M,): torso-frame points that are neither torso, neck, head nor legs (the arms)."""
    hw = torso.half_width if np.isfinite(torso.half_width) else 0.16
    hd = torso.half_depth if np.isfinite(torso.half_depth) else 0.12
    x, y, z = L[:, 0], L[:, 1], L[:, 2]
    trunk = ((x / (hd + 0.035)) ** 2 + (y / (hw + 0.035)) ** 2 < 1.0) & (z < sh_up + 0.02)
    neck = (x * x + y * y < 0.13 ** 2) & (z >= sh_up - 0.02)
    girdle = (np.abs(y) < 0.5 * torso.shoulder_width - 0.02) & (np.abs(x) < 0.10) & (np.abs(z - sh_up) < 0.09)
    legs = z < _hips_local(torso)
    return ~(trunk | neck | girdle | legs)


def _hips_local(torso: TorsoState) -> float:
    """Torso-frame height below which points are taken for the legs (a little above the hips)."""
    H = torso.height if np.isfinite(torso.height) else 1.75
    return (HIP_FRACTION - CHEST_FRACTION) * H + 0.03


def _run_end(t: np.ndarray, cell: float = 0.01, gap: int = 6) -> float:
    """Where a run of positions ``t`` (along a limb's axis, from the shoulder) ends: the last
    occupied ``cell`` before the first ``gap`` empty cells past 0.1 m (the cloud has small holes;
    the space past a bent elbow is a big one)."""
    n = int(1.0 / cell)
    idx = np.nonzero(np.bincount(np.clip((t / cell).astype(np.int64), 0, n - 1), minlength=n))[0]
    if len(idx) == 0:
        return 0.0
    jumps = np.nonzero((np.diff(idx) > gap) & (idx[:-1] >= int(0.1 / cell)))[0]
    last = idx[jumps[0]] if len(jumps) else idx[-1]
    return float((last + 1) * cell)


def measure_arm(A: np.ndarray, S: np.ndarray, other_S: np.ndarray, side: str, hand: float,
                z_floor: float = -np.inf) -> ArmMeasurement | None:
    """Measure one arm from the torso-frame points ``A`` (M, 3) that are not torso (see
    :func:`_not_torso`), ``S`` this shoulder and ``other_S`` the other (torso frame), ``hand``
    the hand's length (m), ``z_floor`` the torso-frame height the points were cut at (the legs;
    a run that ends there is not a straight arm's reach). None when the upper arm's axis is not
    clear in this frame.

    The upper arm's axis: the densest bundle of directions from the shoulder to the arm's points
    7-24 cm from it, then twice the line through the shoulder that best fits the run of
    points along it, short of the elbow (the run's end, ``t_end``, is the far side of a bent
    elbow). The forearm's axis: a line through the arm's points more
    than 12 cm off the upper arm's axis and within 30 cm of the run's end. A bend of 65-140
    degrees puts the elbow one arm radius short of the run's end; 40-65 degrees, where the axes
    meet. A straight arm's run ends at the finger tips (``reach``)."""
    d_s = np.sqrt(np.sum((A - S) ** 2, axis=1))
    d_o = np.sqrt(np.sum((A - other_S) ** 2, axis=1))
    keep = (d_s < d_o + 0.05) & (d_s < 0.95)
    L, d_s = A[keep], d_s[keep]
    shell = (d_s > 0.07) & (d_s < 0.24)
    if shell.sum() < 25:
        return None
    # the upper arm's direction: the densest bundle of directions from the shoulder (the
    # torso's flanks just below the shoulder lie in the shell too)
    dirs = L[shell] - S
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    d = dirs.mean(axis=0)
    for cos_max in (0.7, 0.8, 0.9, 0.9):
        n = np.linalg.norm(d)
        if n < 1e-9:
            return None
        d = d / n
        sel = dirs @ d > cos_max
        if sel.sum() < 15:
            return None
        d = dirs[sel].mean(axis=0)
    d = d / np.linalg.norm(d)
    m = S + 0.15 * d
    v = L - S
    for _ in range(2):
        t = v @ d
        radial = np.sqrt(np.maximum(np.sum(v * v, axis=1) - t * t, 0.0))
        # how far along the line the arm runs: the contiguous run of points on its axis
        near = (radial < 0.08) & (t > 0.03) & (t < 0.9)
        if near.sum() < 25:
            return None
        t_end = _run_end(t[near])
        if t_end < 0.14:
            return None
        # short of the elbow: a bent forearm's near side starts two radii before the run's end
        fit = near & (t > 0.06) & (t < max(t_end - 0.11, 0.12))
        if fit.sum() < 20:
            return None
        # the axis through the shoulder (a short upper arm's points alone fix no direction)
        w = v[fit]
        ev, V = np.linalg.eigh(w.T @ w)
        d2 = V[:, 2]
        if float(d2 @ d) < 0:
            d2 = -d2
        m, d = S + float(np.median(w @ d2)) * d2, d2
    t = v @ d
    radial = np.sqrt(np.maximum(np.sum(v * v, axis=1) - t * t, 0.0))
    w = L[fit] - m
    radius = float(np.median(np.sqrt(np.maximum(np.sum(w * w, axis=1) - (w @ d) ** 2, 0.0))))
    # the forearm: the arm's points around the end of the run that leave the upper arm's axis
    e0 = S + t_end * d
    d_e0 = np.sum((L - e0) ** 2, axis=1)
    off_axis = radial > 0.12
    around = off_axis & (d_e0 < 0.30 ** 2)
    elbow, fore, bend, reach = None, float("nan"), float("nan"), float("nan")
    if around.sum() >= 25:
        mf, df, spread_f = _pca_line(L[around])
        if float(df @ (mf - e0)) < 0:
            df = -df
        bend = math.acos(float(np.clip(df @ d, -1.0, 1.0)))
        if spread_f < 0.7 and math.radians(65.0) <= bend <= math.radians(140.0):
            # the visible surface's radius is short of the elbow's (seen from one side, sleeved)
            elbow = S + (t_end - ELBOW_RADII * radius) * d
        elif spread_f < 0.7 and math.radians(40.0) <= bend:
            cp = _closest_points(m, d, mf, df)
            if cp is not None and np.linalg.norm(cp[0] - cp[1]) < 0.06:
                e = 0.5 * (cp[0] + cp[1])
                if abs(float((e - S) @ d) - t_end) < 0.10:
                    elbow = S + float((e - S) @ d) * d
        if elbow is not None:
            far = (radial > 0.08) & (d_e0 < 0.75 ** 2)
            w = L[far] - mf
            s_f = w @ df
            r_f = np.sqrt(np.maximum(np.sum(w * w, axis=1) - s_f * s_f, 0.0))
            s_f = (L[far][r_f < 0.09] - elbow) @ df
            s_f = s_f[s_f > 0.0]
            if len(s_f) >= 20:
                fore = _quantile(s_f, 0.98) + HAND_TIP_UNSEEN - hand
    elif around.sum() < 10 and e0[2] > z_floor + 0.08:
        reach = t_end - hand  # a straight arm: the run goes on to the finger tips
    return ArmMeasurement(side, m, d, elbow, fore, reach, radius, bend)


class BoneLengthEstimator:
    """Upper arm and forearm lengths and the limb radius, measured online from the cloud during
    the first seconds, then frozen.

    Per frame and arm (:func:`measure_arm`): the upper arm's axis from the arm's points next to
    the shoulder; where the elbow is bent 40-140 degrees (the 5six start pose, the stacked
    forearms, most moves) the elbow on it, and the forearm's far end. Over frames, pooled over
    both arms (one body, one length each):

    * ``upper_arm`` = median distance of the elbows (kept in the torso frame) from the current
      shoulders (so a shoulder width that settles later still counts);
    * ``forearm`` = median elbow to the forearm's far end, less the hand (0.108 H); where no
      bent elbow was seen, a straight arm's reach less the upper arm;
    * ``arm_radius`` = median distance of the upper arm's points from its axis (the surface
      seen: a little less than the sleeve's radius where the cameras see one side).

    Frames are used while the torso is confident and not walking (``max_speed``); an elbow is
    kept if it makes an upper arm of 0.10-0.27 H. Frozen once the torso's dimensions are
    (``TorsoState.dims_frozen``) and at least ``min_elbows`` elbows agree within
    ``max_spread`` (MAD), or ``max_s`` after the first frame whatever was measured (the
    height's ratios for the rest). One arm's elbows are enough.
    """

    def __init__(self, min_elbows: int = 6, max_spread: float = 0.015, max_s: float = 6.0, window: int = 60,
                 max_speed: float = 0.3, min_confidence: float = 0.5, max_points: int = 4000,
                 min_interval_s: float = 0.09) -> None:
        self.min_elbows = int(min_elbows)
        self.max_spread = float(max_spread)
        self.max_s = float(max_s)
        self.window = int(window)
        self.max_speed = float(max_speed)
        self.min_confidence = float(min_confidence)
        self.max_points = int(max_points)
        self.min_interval_s = float(min_interval_s)  # measure at most ~10 times a second
        self.reset()

    def reset(self) -> None:
        self._elbows: dict[str, deque] = {"right": deque(maxlen=self.window), "left": deque(maxlen=self.window)}
        self._fore: deque = deque(maxlen=self.window)
        self._reach: deque = deque(maxlen=self.window)
        self._radius: deque = deque(maxlen=self.window)
        self._t0: int | None = None
        self._height = float("nan")
        self._shoulders: dict[str, np.ndarray] = {}
        self.frozen = False
        self._frozen_value: dict | None = None
        self._cache: dict | None = None
        self._last_ns: int | None = None
        self.last: dict[str, ArmMeasurement | None] = {"right": None, "left": None}

    def update(self, cloud: np.ndarray, torso: TorsoState, stamp_ns: int | None = None) -> dict:
        """Measure both arms in ``cloud`` (N, 3, the person's points, workcell frame) around the
        torso ``torso``; returns :meth:`estimate`. Nothing changes once frozen."""
        if self.frozen:
            return self.estimate()
        if stamp_ns is not None and self._t0 is None:
            self._t0 = int(stamp_ns)
        H = float(torso.height)
        if np.isfinite(H):
            self._height = H
        sh = {s: torso_local(torso.shoulder(s)[None], torso)[0] for s in ("right", "left")}
        self._shoulders = sh
        self._cache = None
        self.last = {"right": None, "left": None}
        speed = float(np.linalg.norm(torso.velocity[:2])) if torso.velocity is not None else 0.0
        due = stamp_ns is None or self._last_ns is None or (stamp_ns - self._last_ns) * 1e-9 >= self.min_interval_s
        if due and torso.confidence >= self.min_confidence and speed <= self.max_speed:
            self._last_ns = stamp_ns
            P = np.asarray(cloud)
            if len(P) > self.max_points:  # an even subsample: plenty of points on each limb still
                P = P[:: int(math.ceil(len(P) / self.max_points))]
            L = torso_local(P, torso)
            sh_up = float(0.5 * (sh["right"][2] + sh["left"][2]))
            A = L[_not_torso(L, torso, sh_up)]
            hand = HAND_FRACTION * (H if np.isfinite(H) else 1.75)
            lo, hi = 0.10 * H, 0.27 * H
            for s, o in (("right", "left"), ("left", "right")):
                m = measure_arm(A, sh[s], sh[o], s, hand, _hips_local(torso))
                self.last[s] = m
                if m is None:
                    continue
                if np.isfinite(m.radius):
                    self._radius.append(m.radius)
                if m.elbow is not None and lo <= float(np.linalg.norm(m.elbow - sh[s])) <= hi:
                    self._elbows[s].append(m.elbow)
                    if np.isfinite(m.forearm):
                        self._fore.append(m.forearm)
                if np.isfinite(m.reach):
                    self._reach.append(m.reach)
            self._cache = None
        est = self.estimate()
        timeout = stamp_ns is not None and self._t0 is not None and (stamp_ns - self._t0) * 1e-9 >= self.max_s
        if timeout or (torso.dims_frozen and est["n_elbows"] >= self.min_elbows
                       and est["upper_arm_spread"] <= self.max_spread and len(self._radius) >= 4):
            self._frozen_value = est
            self.frozen = True
            est = self.estimate()
        return est

    def estimate(self) -> dict:
        """``upper_arm``, ``forearm``, ``arm_radius`` (m), ``upper_arm_spread`` (MAD of the
        upper arm's samples; inf with fewer than 3), ``n_elbows``, ``frozen`` and ``measured``
        (which of the three were measured; the others are the height's ratios)."""
        if self._frozen_value is not None:
            v = dict(self._frozen_value)
            v["frozen"] = True
            return v
        if self._cache is None:
            self._cache = self._estimate()
        return dict(self._cache)

    def _estimate(self) -> dict:
        H = self._height if np.isfinite(self._height) else 1.75
        ua_s = []
        for s in ("right", "left"):
            S = self._shoulders.get(s)
            if S is not None:
                ua_s += [float(np.linalg.norm(e - S)) for e in self._elbows[s]]
        measured = {"upper_arm": bool(ua_s), "forearm": False, "arm_radius": len(self._radius) >= 4}
        ua, spread = UPPER_ARM_FRACTION * H, float("inf")
        if ua_s:
            ua = float(np.median(ua_s))
            if len(ua_s) >= 3:
                spread = float(1.4826 * np.median(np.abs(np.array(ua_s) - ua)))
        fa = FOREARM_FRACTION * H
        if self._fore:
            fa = float(np.median(self._fore))
            measured["forearm"] = True
        elif self._reach and measured["upper_arm"]:
            fa = float(np.median(self._reach)) - ua
            measured["forearm"] = True
        if not 0.10 * H <= fa <= 0.20 * H:
            fa, measured["forearm"] = FOREARM_FRACTION * H, False
        r = float(np.median(self._radius)) if self._radius else ARM_RADIUS_PRIOR
        return {"upper_arm": ua, "forearm": fa, "arm_radius": r, "upper_arm_spread": spread,
                "n_elbows": len(ua_s), "frozen": self.frozen, "measured": measured}


# ------------------------------------------------------------------------------------------------
# Over time


class TorsoTracker:
    """Follows the torso over frames: :func:`estimate_torso` per cloud, with the last state's
    prediction as its prior, smoothed by alpha-beta filters (chest position and yaw: position
    and velocity, so a walk at a steady 1 m/s is followed without lag; the gains are the steady
    state of a constant-velocity Kalman filter with ``accel`` m/s^2 (``yaw_accel`` rad/s^2) of
    manoeuvre and ``position_noise`` m (``yaw_noise`` rad) of measurement noise, divided by the
    frame's confidence, so 5 Hz and 30 Hz behave alike), the lean and the height smoothed with
    time constants ``tau_lean``, ``tau_height``; the height, shoulder width and torso size
    from running medians until they are stable for ``freeze_s``, then frozen; the bones and
    radius from a :class:`BoneLengthEstimator` fed with the frames (from ``bones_after_s`` on,
    when the speed is known) until it freezes. A yaw more than ``max_yaw_jump`` from the
    prediction is taken for an outlier (for up to 2 frames); a chest more than ``max_jump`` from
    it starts the track again (somebody else, or the person lost).

    ``update(cloud, stamp_ns, arm_points=None)`` returns the frame's :class:`TorsoState`, or
    None when there is no person (a state is kept for ``hold_s`` seconds of misses, then
    forgotten). ``arm_points``: see :func:`estimate_torso`.
    """

    def __init__(self, settings: EstimatorSettings = DEFAULT_SETTINGS, *, accel: float = 2.0,
                 position_noise: float = 0.01, yaw_accel: float = 3.0, yaw_noise: float = 0.1,
                 tau_lean: float = 0.2, tau_height: float = 0.1, freeze_s: float = 1.5, window_s: float = 3.0,
                 max_height_spread: float = 0.015, max_width_spread: float = 0.02, hold_s: float = 1.0,
                 max_jump: float = 0.6, max_yaw_jump: float = math.radians(50.0), max_freeze_s: float = 6.0,
                 bones: BoneLengthEstimator | None | bool = None) -> None:
        self.settings = settings
        self.accel, self.position_noise = float(accel), float(position_noise)
        self.yaw_accel, self.yaw_noise = float(yaw_accel), float(yaw_noise)
        self.tau_lean, self.tau_height = float(tau_lean), float(tau_height)
        self.freeze_s = float(freeze_s)
        self.window_s = float(window_s)
        self.max_height_spread = float(max_height_spread)
        self.max_width_spread = float(max_width_spread)
        self.hold_s = float(hold_s)
        self.max_jump = float(max_jump)
        self.max_yaw_jump = float(max_yaw_jump)
        self.max_freeze_s = float(max_freeze_s)
        self.bones_after_s = 0.5  # before the bones are measured (the speed must be known first)
        self.walk_window_s = 1.0  # the walking direction: the mean velocity over this long ...
        self.walk_min_s = 0.6  # ... and at least this long
        if bones is None or bones is True:
            bones = BoneLengthEstimator()
        self.bones: BoneLengthEstimator | None = bones or None
        self.reset()

    def reset(self) -> None:
        """Forget the person (pose, dimensions, bones)."""
        self.state: TorsoState | None = None
        self._xy = np.zeros(2)
        self._v = np.zeros(2)
        self._z = 0.0
        self._yaw = 0.0
        self._w = 0.0
        self._lean = 0.0
        self._yaw_outliers = 0
        self._trail: deque = deque()  # (stamp, filtered chest xy) of the last walk_window_s
        self._counts: deque = deque(maxlen=30)
        self._last_ns: int | None = None
        self._last_seen_ns: int | None = None
        self._dims: deque = deque()
        self._frozen: dict | None = None
        self._first_ns: int | None = None
        if self.bones is not None:
            self.bones.reset()

    @property
    def dims_frozen(self) -> bool:
        return self._frozen is not None

    # ----------------------------------------------------------------------------------------
    def predict(self, stamp_ns: int) -> TorsoState | None:
        """The state extrapolated to ``stamp_ns`` (None before the first estimate)."""
        if self.state is None or self._last_ns is None:
            return None
        dt = float(np.clip((int(stamp_ns) - self._last_ns) * 1e-9, 0.0, 1.0))
        xy = self._xy + self._v * dt
        return self.state.moved(chest=np.array([xy[0], xy[1], self._z]), yaw=wrap_angle(self._yaw + self._w * dt))

    def update(self, cloud: np.ndarray, stamp_ns: int, arm_points: np.ndarray | None = None) -> TorsoState | None:
        """The torso in ``cloud`` (N, 3, workcell frame) at ``stamp_ns``, or None (no person)."""
        stamp_ns = int(stamp_ns)
        prior = self.predict(stamp_ns)
        if prior is not None:
            prior = self._with_dims(prior).moved(velocity=self._walk_velocity(prior, stamp_ns))
        diag: dict = {}
        est = estimate_torso(cloud, prior, arm_points, self.settings, diag)
        if est is not None and prior is not None and \
                np.linalg.norm(est.chest[:2] - prior.chest[:2]) > self.max_jump:
            # far from where the person was: a new person (or the old one lost); start again
            self.reset()
            prior = None
            diag = {}
            est = estimate_torso(cloud, None, arm_points, self.settings, diag)
        if est is None:
            if self._last_seen_ns is not None and (stamp_ns - self._last_seen_ns) * 1e-9 > self.hold_s:
                self.reset()
            if self._last_ns is not None and self.state is not None:
                # coast: keep the prediction for the next frame, report nothing for this one
                p = self.predict(stamp_ns)
                self._xy, self._yaw, self._last_ns = p.chest[:2].copy(), p.yaw, stamp_ns
                self.state = p
            return None
        # a cloud much smaller than usual (a set with one or two cameras, at 30 Hz) sees the torso
        # from one side: it counts for less
        n_pts = len(diag.get("points", ()))
        self._counts.append(n_pts)
        typical = float(np.median(self._counts))
        weight = float(np.clip(n_pts / max(0.7 * typical, 1.0), 0.25, 1.0))
        self._filter(est, stamp_ns, first=prior is None, weight=weight, turned=bool(diag.get("prior_overruled")))
        self._collect_dims(est, stamp_ns, diag.get("shoulder_end"))
        state = self._compose(est, stamp_ns)
        if self._first_ns is None:
            self._first_ns = stamp_ns
        settling = (stamp_ns - self._first_ns) * 1e-9 < self.bones_after_s
        if self.bones is not None and not self.bones.frozen and settling:
            b = self.bones.estimate()  # the first frames: the velocity is not known yet
            state = replace(state, upper_arm=b["upper_arm"], forearm=b["forearm"], arm_radius=b["arm_radius"])
        elif self.bones is not None and not self.bones.frozen:
            b = self.bones.update(diag["points"], state, stamp_ns)
            state = replace(state, upper_arm=b["upper_arm"], forearm=b["forearm"], arm_radius=b["arm_radius"],
                            bones_frozen=b["frozen"])
        elif self.bones is not None:
            b = self.bones.estimate()
            state = replace(state, upper_arm=b["upper_arm"], forearm=b["forearm"], arm_radius=b["arm_radius"],
                            bones_frozen=True)
        self.state = state
        self._last_ns = stamp_ns
        self._last_seen_ns = stamp_ns
        self._trail.append((stamp_ns, self._xy.copy()))
        return state

    def _walk_velocity(self, prior: TorsoState, stamp_ns: int) -> np.ndarray:
        """(3,) the mean chest velocity from the oldest position of the last ``walk_window_s``
        (at least ``walk_min_s`` old) to the prediction at ``stamp_ns``; zero without one that old or
        when the filter's velocity is slower than walking or not the same way."""
        while self._trail and (stamp_ns - self._trail[0][0]) * 1e-9 > self.walk_window_s:
            self._trail.popleft()
        if not self._trail or (stamp_ns - self._trail[0][0]) * 1e-9 < self.walk_min_s:
            return np.zeros(3)
        t0, xy0 = self._trail[0]
        v = (prior.chest[:2] - xy0) / ((stamp_ns - t0) * 1e-9)
        # and the filter's velocity agrees (a chest that jumped where the section was lost
        # moves the mean, but its filtered velocity has settled again)
        n, m = float(np.linalg.norm(v)), float(np.linalg.norm(self._v))
        if m < self.settings.walking_speed or float(v @ self._v) < 0.7 * n * m:
            return np.zeros(3)
        return np.array([v[0], v[1], 0.0])

    # ----------------------------------------------------------------------------------------
    @staticmethod
    def _gains(dt: float, tau: float) -> float:
        """The gain of a first-order smoother with time constant ``tau`` for a step ``dt``."""
        return 1.0 - math.exp(-dt / max(tau, 1e-6))

    def _filter(self, est: TorsoState, stamp_ns: int, first: bool, weight: float = 1.0, turned: bool = False) -> None:
        """One step of the filters; ``turned``: the section overruled the prediction's yaw (the
        track had turned away from the data): the yaw starts again from the measurement.
        (Waiting for a second overruling frame, against one frame's corrupt section, was
        measured worse: 0.919 -> 0.900 without camera 1, 0.9866 -> 0.9871 with all four.)"""
        if turned and not first and self._last_ns is not None:
            self._yaw, self._w, self._yaw_outliers = est.yaw, 0.0, 0
        if first or self._last_ns is None:
            self._xy, self._v = est.chest[:2].copy(), np.zeros(2)
            self._z, self._yaw, self._w, self._lean = float(est.chest[2]), est.yaw, 0.0, est.lean
            return
        dt = float(np.clip((stamp_ns - self._last_ns) * 1e-9, 1e-3, 1.0))
        conf = float(np.clip(est.confidence, 0.2, 1.0)) * weight
        a, b = alpha_beta_gains(dt, self.accel, self.position_noise / conf)
        pred = self._xy + self._v * dt
        r = est.chest[:2] - pred
        self._xy = pred + a * r
        self._v = self._v + (b / dt) * r
        n = np.linalg.norm(self._v)
        if n > 2.5:
            self._v *= 2.5 / n
        a, b = alpha_beta_gains(dt, self.yaw_accel, self.yaw_noise / conf)
        pred_y = self._yaw + self._w * dt
        ry = wrap_angle(est.yaw - pred_y)
        if abs(ry) > self.max_yaw_jump:
            # nobody turns that fast: an outlier (the section seen edge-on, an arm across it)
            self._yaw_outliers += 1
            if self._yaw_outliers < 3:
                a = b = 0.0
        else:
            self._yaw_outliers = 0
        self._yaw = wrap_angle(pred_y + a * ry)
        self._w = float(np.clip(self._w + (b / dt) * ry, -3.0, 3.0))
        self._lean += self._gains(dt, self.tau_lean) * conf * (est.lean - self._lean)
        self._z += self._gains(dt, self.tau_height) * (float(est.chest[2]) - self._z)

    def _collect_dims(self, est: TorsoState, stamp_ns: int, shoulder_end: float | None) -> None:
        """Keep the frame's height and (measured) shoulders' reach; freeze their medians once the
        last ``freeze_s`` held at least 5 of each with a small spread (MAD) and the arm radius
        (which the width depends on) is measured, or ``max_freeze_s`` after the first frame
        whatever they are (the width's ratio where never measured)."""
        if self._frozen is not None:
            return
        end = float(shoulder_end) if shoulder_end is not None else float("nan")
        self._dims.append((stamp_ns, est.height, end, est.half_width, est.half_depth, est.confidence))
        if self._first_ns is None:
            self._first_ns = stamp_ns
        while self._dims and (stamp_ns - self._dims[0][0]) * 1e-9 > self.window_s:
            self._dims.popleft()
        if (stamp_ns - self._first_ns) * 1e-9 >= self.max_freeze_s:
            self._frozen = self._median_dims()
            return
        recent = [d for d in self._dims if (stamp_ns - d[0]) * 1e-9 <= self.freeze_s]
        span = (stamp_ns - self._dims[0][0]) * 1e-9
        if span + 1e-9 < self.freeze_s:
            return
        if self.bones is not None and not self.bones.estimate()["measured"]["arm_radius"]:
            return
        h = np.array([d[1] for d in recent])
        w = np.array([d[2] for d in recent])
        w = w[np.isfinite(w)]
        if len(h) < 5 or len(w) < 5:
            return
        mad = lambda x: float(1.4826 * np.median(np.abs(x - np.median(x))))  # noqa: E731
        if mad(h) <= self.max_height_spread and mad(w) <= 0.5 * self.max_width_spread:
            self._frozen = self._median_dims()

    def _arm_radius(self) -> float:
        if self.bones is not None:
            return float(self.bones.estimate()["arm_radius"])
        return ARM_RADIUS_PRIOR

    def _median_dims(self) -> dict:
        arr = np.array([d[1:5] for d in self._dims], dtype=float)
        med = np.full(4, np.nan)
        for k in range(4):
            col = arr[:, k][np.isfinite(arr[:, k])]
            if len(col):
                med[k] = float(np.median(col))
        if np.isfinite(med[1]):
            med[1] = 2.0 * (med[1] - self.settings.shoulder_pad * self._arm_radius())
        elif np.isfinite(med[0]):
            med[1] = SHOULDER_WIDTH_FRACTION * med[0]
        return {"height": float(med[0]), "shoulder_width": float(med[1]), "half_width": float(med[2]),
                "half_depth": float(med[3])}

    def _with_dims(self, s: TorsoState) -> TorsoState:
        """``s`` with the dimensions as they stand (frozen or the running medians)."""
        d = self._frozen if self._frozen is not None else (self._median_dims() if self._dims else None)
        if d is None:
            return s
        return s.moved(height=d["height"], shoulder_width=d["shoulder_width"], half_width=d["half_width"],
                       half_depth=d["half_depth"], dims_frozen=self._frozen is not None)

    def _compose(self, est: TorsoState, stamp_ns: int) -> TorsoState:
        s = est.moved(chest=np.array([self._xy[0], self._xy[1], self._z]), yaw=self._yaw, lean=self._lean,
                      velocity=np.array([self._v[0], self._v[1], 0.0]), stamp_ns=stamp_ns)
        return self._with_dims(s)
