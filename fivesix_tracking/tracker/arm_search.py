"""Bone directions for the ``default`` profile's arm search: sampling, limits, proposals.

The ``default`` tracker keeps each bone as a unit vector in its arm frame (forward, inwards, up:
:func:`.kinematics.arm_frame`, turned with the torso) instead of an (elevation, azimuth) pair, so
nothing wraps or degenerates at the poles (a hanging arm's azimuth is meaningless); the limits are
still read as elevation and azimuth (:class:`DirectionLimits`).

Where hypotheses come from (thesis 5.2 asks for a data-driven start and recovery):

* :func:`sphere_directions`: a near-uniform set on the sphere (the coarse global search);
* :func:`perturb`: Gaussian noise on the sphere (the motion model's diffusion);
* :func:`shell_pick`: towards cloud points at one bone length from the parent joint, where the
  child joint's limb must have surface (data-driven proposals: they follow any motion, however
  fast, and find an arm again after it was lost);
* :func:`place_bones`: the bones' child joints and whether the limits, the flexion and the trunk
  allow them; :func:`distinct_top`: the best few hypotheses that differ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .kinematics import bone_crosses_box

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))


def sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors (n, 3) spread evenly over the sphere (a Fibonacci lattice: neighbours
    about ``sqrt(4 pi / n)`` rad apart, e.g. 10 deg for n = 412)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    th = GOLDEN_ANGLE * k
    return np.stack([rho * np.cos(th), rho * np.sin(th), z], axis=1)


def normalise_rows(v: np.ndarray) -> np.ndarray:
    """Rows (M, 3) scaled to unit length (zero rows become +x)."""
    v = np.ascontiguousarray(np.atleast_2d(v), dtype=np.float64)
    return _unit_rows(v, np.zeros(3), 0.0, v)


def normalise_rows_reference(v: np.ndarray) -> np.ndarray:
    """:func:`normalise_rows` in numpy."""
    v = np.atleast_2d(np.asarray(v, dtype=float))
    n = np.linalg.norm(v, axis=1, keepdims=True)
    out = v / np.where(n > 1e-12, n, 1.0)
    out[n[:, 0] <= 1e-12] = (1.0, 0.0, 0.0)
    return out


@njit(cache=True)
def _unit_rows(d, shift, scale, z):
    """Rows of ``d + shift + scale * z`` (z: (M, 3) or anything when scale is 0) at unit length."""
    n = d.shape[0]
    out = np.empty((n, 3), dtype=np.float64)
    for i in range(n):
        x = d[i, 0] + shift[0]
        y = d[i, 1] + shift[1]
        w = d[i, 2] + shift[2]
        if scale != 0.0:
            x += scale * z[i, 0]
            y += scale * z[i, 1]
            w += scale * z[i, 2]
        m = np.sqrt(x * x + y * y + w * w)
        if m > 1e-12:
            out[i, 0], out[i, 1], out[i, 2] = x / m, y / m, w / m
        else:
            out[i, 0], out[i, 1], out[i, 2] = 1.0, 0.0, 0.0
    return out


def perturb(d: np.ndarray, sigma: float, rng: np.random.Generator, shift: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors (M, 3) moved by ``shift`` (3,) (e.g. velocity x dt) and isotropic noise of
    about ``sigma`` rad in the tangent plane, renormalised."""
    d = np.ascontiguousarray(np.atleast_2d(d), dtype=np.float64)
    z = rng.standard_normal(d.shape)
    sh = np.zeros(3) if shift is None else np.asarray(shift, dtype=np.float64)
    return _unit_rows(d, sh, float(sigma), z)


@dataclass(frozen=True)
class DirectionLimits:
    """Limits on a bone direction in its arm frame (radians): elevation in [el_min, el_max];
    azimuth (from forward, positive inwards) in [az_min, az_max] unless the bone points within
    ``pole`` of straight down (or up), where azimuth means nothing."""

    el_min: float
    el_max: float
    az_min: float
    az_max: float
    pole: float = np.radians(12.0)

    @staticmethod
    def from_degrees(el: tuple[float, float], az: tuple[float, float], pole: float = 12.0) -> "DirectionLimits":
        """The limits given in degrees (elevation, azimuth ranges and the pole's cap)."""
        return DirectionLimits(*np.radians([el[0], el[1], az[0], az[1], pole]).tolist())

    def contains(self, d: np.ndarray) -> np.ndarray:
        """Bool (M,) for unit vectors (M, 3)."""
        return _limits_kernel(np.ascontiguousarray(np.atleast_2d(d), dtype=np.float64), self.el_min, self.el_max,
                              self.az_min, self.az_max, self.pole)

    def contains_reference(self, d: np.ndarray) -> np.ndarray:
        """:meth:`contains` in numpy (the reference for the kernel's test)."""
        d = np.atleast_2d(np.asarray(d, dtype=float))
        el = np.arcsin(np.clip(d[:, 2], -1.0, 1.0))
        az = np.arctan2(d[:, 1], d[:, 0])
        polar = np.abs(el) >= np.pi / 2 - self.pole
        ok_az = polar | ((az >= self.az_min) & (az <= self.az_max))
        return (el >= self.el_min) & (el <= self.el_max) & ok_az


@njit(cache=True)
def _limits_kernel(d, el_min, el_max, az_min, az_max, pole):
    n = d.shape[0]
    out = np.empty(n, dtype=np.bool_)
    half_pi = np.pi / 2
    for i in range(n):
        el = np.arcsin(min(max(d[i, 2], -1.0), 1.0))
        if el < el_min or el > el_max:
            out[i] = False
            continue
        if abs(el) >= half_pi - pole:
            out[i] = True
            continue
        az = np.arctan2(d[i, 1], d[i, 0])
        out[i] = az >= az_min and az <= az_max
    return out


@njit(cache=True)
def _place_bones(d, parents, frame, length, lim, ref, cos_flex, centre, axes, half, fractions):
    """Children (n, 3) = parent + length * frame @ d, and whether each bone is allowed: its
    direction within the limits ``lim`` (el_min, el_max, az_min, az_max, pole), at most
    acos(cos_flex) from ``ref`` (rows or one row; none when ``ref`` has no rows), and no point at
    ``fractions`` of it inside the box (centre, axes rows, half extents; half[0] <= 0: no box).
    ``parents`` has n rows or one."""
    n = d.shape[0]
    ok = np.ones(n, dtype=np.bool_)
    child = np.empty((n, 3), dtype=np.float64)
    one_p = parents.shape[0] != n
    n_ref = ref.shape[0]
    half_pi = np.pi / 2
    for i in range(n):
        dx, dy, dz = d[i, 0], d[i, 1], d[i, 2]
        kp = 0 if one_p else i
        for a in range(3):
            child[i, a] = parents[kp, a] + length * (frame[a, 0] * dx + frame[a, 1] * dy + frame[a, 2] * dz)
        el = np.arcsin(min(max(dz, -1.0), 1.0))
        if el < lim[0] or el > lim[1]:
            ok[i] = False
            continue
        if abs(el) < half_pi - lim[4]:
            az = np.arctan2(dy, dx)
            if az < lim[2] or az > lim[3]:
                ok[i] = False
                continue
        if n_ref > 0:
            kr = 0 if n_ref != n else i
            if dx * ref[kr, 0] + dy * ref[kr, 1] + dz * ref[kr, 2] < cos_flex:
                ok[i] = False
                continue
        if half[0] > 0.0 and bone_crosses_box(parents, kp, child, i, fractions, centre, axes, half):
            ok[i] = False
    return ok, child


NO_REF = np.zeros((0, 3))
BONE_FRACTIONS = np.array([0.5, 0.75, 1.0])


def place_bones(d: np.ndarray, parents: np.ndarray, frame: np.ndarray, length: float, limits: "DirectionLimits",
                box=None, ref: np.ndarray | None = None, max_flexion: float = np.pi,
                fractions: np.ndarray = BONE_FRACTIONS) -> tuple[np.ndarray, np.ndarray]:
    """Bones of ``length`` from ``parents`` ((n, 3) or (3,)) along the arm-frame directions ``d``
    (n, 3) (``frame``: arm frame -> workcell): (allowed (n,), children (n, 3)). Allowed: within
    ``limits``, at most ``max_flexion`` from ``ref`` (the parent bone's directions, (n, 3) or
    (3,); None: no test) and not through ``box`` (a :class:`.shapes.Box`; the parent end is not
    tested, the points at ``fractions`` of the bone are)."""
    d = np.ascontiguousarray(np.atleast_2d(d), dtype=np.float64)
    par = np.ascontiguousarray(np.atleast_2d(parents), dtype=np.float64)
    r = NO_REF if ref is None else np.ascontiguousarray(np.atleast_2d(ref), dtype=np.float64)
    lim = np.array([limits.el_min, limits.el_max, limits.az_min, limits.az_max, limits.pole])
    if box is None:
        c, ax, h = np.zeros(3), np.eye(3), np.zeros(3)
    else:
        c, ax, h = (np.asarray(box.centre, np.float64), np.ascontiguousarray(box.axes, np.float64),
                    np.asarray(box.half_extents, np.float64))
    return _place_bones(d, par, np.ascontiguousarray(frame, dtype=np.float64), float(length), lim, r,
                        float(np.cos(max_flexion)), c, ax, h, np.asarray(fractions, np.float64))


def place_bones_reference(d, parents, frame, length, limits, box=None, ref=None, max_flexion=np.pi,
                          fractions=BONE_FRACTIONS):
    """:func:`place_bones` in numpy."""
    d = np.atleast_2d(np.asarray(d, float))
    par = np.broadcast_to(np.atleast_2d(np.asarray(parents, float)), d.shape)
    child = par + length * (d @ np.asarray(frame, float).T)
    ok = limits.contains_reference(d)
    if ref is not None:
        rr = np.broadcast_to(np.atleast_2d(np.asarray(ref, float)), d.shape)
        ok &= np.sum(d * rr, axis=1) >= np.cos(max_flexion)
    if box is not None:
        pts = par[:, None, :] + np.asarray(fractions)[None, :, None] * (child - par)[:, None, :]
        ok &= ~box.contains(pts).any(axis=1)
    return ok, child


def shell_points(points: np.ndarray, centre: np.ndarray, radius: float, inner: float, outer: float,
                 mask: np.ndarray | None = None) -> np.ndarray:
    """Indices of ``points`` (N, 3) whose distance from ``centre`` is within
    [radius - inner, radius + outer] (and not ``mask``ed)."""
    p = np.asarray(points)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    return _shell_kernel(p, np.asarray(centre, dtype=np.float64), float(radius - inner), float(radius + outer),
                         np.zeros(len(p), np.bool_) if mask is None else mask)


def shell_points_reference(points, centre, radius, inner, outer, mask=None):
    """:func:`shell_points` in numpy."""
    d = np.linalg.norm(np.asarray(points, float) - np.asarray(centre, float), axis=1)
    ok = (d >= radius - inner) & (d <= radius + outer)
    if mask is not None:
        ok &= np.asarray(mask) == 0
    return np.nonzero(ok)[0]


@njit(cache=True)
def _shell_kernel(p, c, lo, hi, mask):
    n = p.shape[0]
    out = np.empty(n, dtype=np.int64)
    m = 0
    lo2, hi2 = lo * lo if lo > 0 else 0.0, hi * hi
    for i in range(n):
        if mask[i]:
            continue
        dx, dy, dz = p[i, 0] - c[0], p[i, 1] - c[1], p[i, 2] - c[2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= lo2 and d2 <= hi2:
            out[m] = i
            m += 1
    return out[:m]


@njit(cache=True)
def _shell_pick(p, mask, centres, lo, hi, u):
    """For each centre k, ``u.shape[1]`` unit vectors towards unmasked points whose distance is in
    [lo, hi], picked by the uniforms u[k] (with replacement); rows of a centre without such
    points are NaN. Returns (K * n, 3) in centre-major order."""
    k_n, n = u.shape
    m = p.shape[0]
    lo2 = lo * lo if lo > 0 else 0.0
    hi2 = hi * hi
    idx = np.empty(m, dtype=np.int64)
    out = np.full((k_n * n, 3), np.nan)
    for k in range(k_n):
        cx, cy, cz = centres[k, 0], centres[k, 1], centres[k, 2]
        c = 0
        for i in range(m):
            if mask[i]:
                continue
            dx, dy, dz = p[i, 0] - cx, p[i, 1] - cy, p[i, 2] - cz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= lo2 and d2 <= hi2:
                idx[c] = i
                c += 1
        if c == 0:
            continue
        for j in range(n):
            i = idx[min(int(u[k, j] * c), c - 1)]
            dx, dy, dz = p[i, 0] - cx, p[i, 1] - cy, p[i, 2] - cz
            r = np.sqrt(dx * dx + dy * dy + dz * dz)
            if r > 0:
                out[k * n + j, 0], out[k * n + j, 1], out[k * n + j, 2] = dx / r, dy / r, dz / r
    return out


def shell_pick(points: np.ndarray, mask: np.ndarray, centres: np.ndarray, radius: float, u: np.ndarray,
               inner: float = 0.06, outer: float = 0.03) -> np.ndarray:
    """Data-driven proposals: for each centre (K, 3), ``u.shape[1]`` unit vectors (workcell frame)
    towards unmasked cloud points in the shell [radius - inner, radius + outer], chosen by the
    uniforms ``u`` (K, n) in [0, 1) (with replacement). Returns (K * n, 3), NaN rows for a centre
    whose shell is empty."""
    c = np.ascontiguousarray(np.atleast_2d(centres), dtype=np.float64)
    u = np.ascontiguousarray(np.atleast_2d(u), dtype=np.float64)
    if len(points) == 0:
        return np.full((u.size, 3), np.nan)
    return _shell_pick(points, mask, c, float(radius - inner), float(radius + outer), u)


def shell_pick_reference(points, mask, centres, radius, u, inner=0.06, outer=0.03):
    """:func:`shell_pick` in numpy."""
    c = np.atleast_2d(np.asarray(centres, float))
    u = np.atleast_2d(u)
    out = np.full((u.size, 3), np.nan)
    n = u.shape[1]
    for k in range(len(c)):
        idx = shell_points_reference(points, c[k], radius, inner, outer, mask)
        if len(idx) == 0:
            continue
        pick = idx[np.minimum((u[k] * len(idx)).astype(int), len(idx) - 1)]
        v = np.asarray(points[pick], float) - c[k]
        out[k * n:(k + 1) * n] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return out


@njit(cache=True)
def _distinct_top(d, score, k, min_cos):
    """Indices of up to ``k`` rows of ``d`` by decreasing ``score``, each at least acos(min_cos)
    from those taken before."""
    order = np.argsort(-score, kind="mergesort")
    out = np.empty(k, dtype=np.int64)
    m = 0
    for i in order:
        ok = True
        for j in range(m):
            q = out[j]
            if d[i, 0] * d[q, 0] + d[i, 1] * d[q, 1] + d[i, 2] * d[q, 2] > min_cos:
                ok = False
                break
        if ok:
            out[m] = i
            m += 1
            if m == k:
                break
    return out[:m]


def distinct_top(d: np.ndarray, score: np.ndarray, k: int, min_angle: float) -> np.ndarray:
    """Indices of the ``k`` best-scoring unit vectors (M, 3) at least ``min_angle`` rad apart
    (greedy, best first; ties keep the earlier row)."""
    return _distinct_top(np.ascontiguousarray(d, dtype=np.float64), np.ascontiguousarray(score, dtype=np.float64),
                         int(k), float(np.cos(min_angle)))


def distinct_top_reference(d, score, k, min_angle):
    """:func:`distinct_top` in numpy."""
    out: list[int] = []
    for i in np.argsort(-np.asarray(score, float), kind="stable"):
        if all(float(np.dot(d[i], d[j])) <= np.cos(min_angle) for j in out):
            out.append(int(i))
        if len(out) == k:
            break
    return np.array(out, dtype=np.int64)


__all__ = ["DirectionLimits", "distinct_top", "normalise_rows", "perturb", "place_bones", "shell_pick", "shell_points",
           "sphere_directions"]
