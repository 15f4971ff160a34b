"""An exclusion-aware inner-point count (the ``default`` profile's observation model).

The thesis's likelihood (3.3.2.2) counts the cloud points inside a bone's cylinder, and every
filter counts on its own, so two arms close together both "explain" the same points (3.3.3,
Fig. 3.34: the left wrist ends up in the right hand). Here a count can skip

* points already claimed (``mask``: e.g. inside the other arm's chosen cylinders), and
* points inside one *exclusion cylinder* per query (e.g. a forearm hypothesis does not count
  the points of its own upper arm, so a forearm folded back onto the upper arm gains nothing),

and it splits the count into ``n_seg`` bins along the bone, so the caller can tell a cylinder
that is full along its length from one that only grazes the cloud at one end.

Also here: :func:`outside_claims` (the points the trunk box and the head leave to the arms),
:func:`segment_distance` (the forearms' interpenetration), :func:`cross_section` and
:func:`fit_circle` (a limb's radius from the circle through its cross-section).

The kernels visit only the grid cells near each cylinder (:class:`.likelihood.PointGrid`) and
use the same inside test as :func:`.likelihood.inside_cylinder_reference`; each kernel has a
plain-numpy reference here for its test.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .likelihood import PointGrid, _inside, _near_cells, inside_cylinder_reference


# ---------------------------------------------------------------------------------------------
# kernels


@nb.njit(cache=True)
def _count_exclusive_grid(pts, starts, origin, h, nx, ny, nz, mask, a, b, r, ea, eb, er, n_seg):
    """Counts (P, n_seg): points inside cylinder a[k]-b[k] (radius r), not ``mask``ed and not
    inside the exclusion cylinder ea[k]-eb[k] (radius er; er <= 0: none), binned by where along
    the axis they project (bin 0 at ``a``). ``a``, ``ea``, ``eb`` may have one row for all."""
    n_p = b.shape[0]
    out = np.zeros((n_p, n_seg), dtype=np.int64)
    r2 = r * r
    er2 = er * er
    cull = r + 0.8660254037844387 * h + 1e-7
    cull2 = cull * cull
    one_a, one_ea, one_eb = a.shape[0] != n_p, ea.shape[0] != n_p, eb.shape[0] != n_p
    ranges = np.empty((64, 2), dtype=np.int64)
    for k in range(n_p):
        ka, kea, keb = 0 if one_a else k, 0 if one_ea else k, 0 if one_eb else k
        ax, ay, az = a[ka, 0], a[ka, 1], a[ka, 2]
        bx, by, bz = b[k, 0], b[k, 1], b[k, 2]
        abx, aby, abz = bx - ax, by - ay, bz - az
        l2 = abx * abx + aby * aby + abz * abz
        if not l2 > 0.0:
            continue
        ex0, ey0, ez0 = ea[kea, 0], ea[kea, 1], ea[kea, 2]
        ebx, eby, ebz = eb[keb, 0] - ex0, eb[keb, 1] - ey0, eb[keb, 2] - ez0
        el2 = ebx * ebx + eby * eby + ebz * ebz
        use_ex = er > 0.0 and el2 > 0.0
        c0 = 0
        ranges, m = _near_cells(starts, origin, h, nx, ny, nz, ax, ay, az, bx, by, bz, r, cull2, ranges)
        for q in range(m):
            for i in range(ranges[q, 0], ranges[q, 1]):
                px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
                # the inside test of likelihood._inside, keeping the projection
                dx, dy, dz = px - ax, py - ay, pz - az
                t = dx * abx + dy * aby + dz * abz
                if t < 0.0 or t > l2:
                    continue
                s = t / l2
                qx, qy, qz = dx - s * abx, dy - s * aby, dz - s * abz
                if qx * qx + qy * qy + qz * qz > r2 or mask[i] != 0:
                    continue
                if use_ex and _inside(px, py, pz, ex0, ey0, ez0, ebx, eby, ebz, el2, er2):
                    continue
                if n_seg == 1:
                    c0 += 1
                else:
                    j = int(s * n_seg)
                    if j >= n_seg:
                        j = n_seg - 1
                    out[k, j] += 1
        if n_seg == 1:
            out[k, 0] = c0
    return out


@nb.njit(cache=True)
def _count_free_grid(pts, starts, origin, h, nx, ny, nz, claimed, a, b, r, ea, eb, er):
    """Counts (P,): the one-bin case of :func:`_count_exclusive_grid`, written without branches in
    the point loop (``claimed`` uint8, 1 = claimed) so that LLVM vectorises it (about twice as fast)."""
    n_p = b.shape[0]
    out = np.zeros(n_p, dtype=np.int64)
    r2 = r * r
    er2 = er * er
    cull = r + 0.8660254037844387 * h + 1e-7
    cull2 = cull * cull
    one_a, one_ea, one_eb = a.shape[0] != n_p, ea.shape[0] != n_p, eb.shape[0] != n_p
    ranges = np.empty((64, 2), dtype=np.int64)
    for k in range(n_p):
        ka, kea, keb = 0 if one_a else k, 0 if one_ea else k, 0 if one_eb else k
        ax, ay, az = a[ka, 0], a[ka, 1], a[ka, 2]
        bx, by, bz = b[k, 0], b[k, 1], b[k, 2]
        abx, aby, abz = bx - ax, by - ay, bz - az
        l2 = abx * abx + aby * aby + abz * abz
        if not l2 > 0.0:
            continue
        ex0, ey0, ez0 = ea[kea, 0], ea[kea, 1], ea[kea, 2]
        ebx, eby, ebz = eb[keb, 0] - ex0, eb[keb, 1] - ey0, eb[keb, 2] - ez0
        el2 = ebx * ebx + eby * eby + ebz * ebz
        use_ex = er > 0.0 and el2 > 0.0
        ranges, m = _near_cells(starts, origin, h, nx, ny, nz, ax, ay, az, bx, by, bz, r, cull2, ranges)
        c = 0
        for q in range(m):
            i0, i1 = ranges[q, 0], ranges[q, 1]
            if use_ex:
                for i in range(i0, i1):
                    px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
                    c += (_inside(px, py, pz, ax, ay, az, abx, aby, abz, l2, r2)
                          * (1 - _inside(px, py, pz, ex0, ey0, ez0, ebx, eby, ebz, el2, er2))
                          * (1 - claimed[i]))
            else:
                for i in range(i0, i1):
                    c += _inside(pts[i, 0], pts[i, 1], pts[i, 2], ax, ay, az, abx, aby, abz, l2, r2) * (
                        1 - claimed[i])
        out[k] = c
    return out


@nb.njit(cache=True)
def _mark_inside_grid(pts, starts, origin, h, nx, ny, nz, a, b, r, mask):
    """Sets ``mask[i]`` for every point inside any cylinder a[k]-b[k] of radius r[k]."""
    cull_h = 0.8660254037844387 * h + 1e-7
    ranges = np.empty((64, 2), dtype=np.int64)
    for k in range(b.shape[0]):
        ax, ay, az = a[k, 0], a[k, 1], a[k, 2]
        bx, by, bz = b[k, 0], b[k, 1], b[k, 2]
        abx, aby, abz = bx - ax, by - ay, bz - az
        l2 = abx * abx + aby * aby + abz * abz
        rk = r[k]
        if not (l2 > 0.0 and rk > 0.0):
            continue
        r2 = rk * rk
        cull2 = (rk + cull_h) * (rk + cull_h)
        ranges, m = _near_cells(starts, origin, h, nx, ny, nz, ax, ay, az, bx, by, bz, rk, cull2, ranges)
        for q in range(m):
            for i in range(ranges[q, 0], ranges[q, 1]):
                if mask[i] == 0 and _inside(pts[i, 0], pts[i, 1], pts[i, 2], ax, ay, az, abx, aby, abz, l2, r2):
                    mask[i] = 1


@nb.njit(cache=True)
def _mark_box(pts, centre, axes, half, mask):
    """Sets ``mask[i]`` for every point inside the oriented box (axes: rows)."""
    for i in range(pts.shape[0]):
        if mask[i] != 0:
            continue
        dx, dy, dz = pts[i, 0] - centre[0], pts[i, 1] - centre[1], pts[i, 2] - centre[2]
        inside = True
        for a in range(3):
            if abs(dx * axes[a, 0] + dy * axes[a, 1] + dz * axes[a, 2]) > half[a]:
                inside = False
                break
        if inside:
            mask[i] = 1


@nb.njit(cache=True)
def _outside_claims(pts, centre, axes, half, ha, hb, hr):
    """Bool (N,): the point is neither in the oriented box nor in the cylinder ha-hb (radius hr)."""
    n = pts.shape[0]
    out = np.ones(n, dtype=np.bool_)
    abx, aby, abz = hb[0] - ha[0], hb[1] - ha[1], hb[2] - ha[2]
    l2 = abx * abx + aby * aby + abz * abz
    r2 = hr * hr
    for i in range(n):
        dx, dy, dz = pts[i, 0] - centre[0], pts[i, 1] - centre[1], pts[i, 2] - centre[2]
        inside = True
        for a in range(3):
            if abs(dx * axes[a, 0] + dy * axes[a, 1] + dz * axes[a, 2]) > half[a]:
                inside = False
                break
        if inside:
            out[i] = False
        elif l2 > 0.0 and hr > 0.0 and _inside(pts[i, 0], pts[i, 1], pts[i, 2], ha[0], ha[1], ha[2], abx, aby, abz,
                                              l2, r2):
            out[i] = False
    return out


def outside_claims(points: np.ndarray, box, head) -> np.ndarray:
    """Bool (N,): points (N, 3) outside the trunk ``box`` (:class:`.shapes.Box`) and the ``head``
    cylinder (:class:`.shapes.Cylinder`): the ones an arm may explain."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    return _outside_claims(p, np.asarray(box.centre, np.float64), np.ascontiguousarray(box.axes, np.float64),
                           np.asarray(box.half_extents, np.float64), np.asarray(head.a, np.float64),
                           np.asarray(head.b, np.float64), float(head.radius))


def outside_claims_reference(points: np.ndarray, box, head) -> np.ndarray:
    """:func:`outside_claims` in numpy."""
    return ~(mark_box_reference(points, box.centre, box.axes, box.half_extents)
             | inside_cylinder_reference(points, head.a, head.b, head.radius))


@nb.njit(cache=True)
def _cross_section(pts, claimed, a, b, v, w, t0, t1, max_d):
    """(M, 2): the unclaimed points projecting within [t0, t1] (fractions) of the axis a-b and
    within ``max_d`` of it, in the plane across it (coordinates along the unit vectors v, w)."""
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    l2 = abx * abx + aby * aby + abz * abz
    out = np.empty((pts.shape[0], 2))
    m = 0
    if not l2 > 0.0:
        return out[:0]
    md2 = max_d * max_d
    for i in range(pts.shape[0]):
        if claimed[i] != 0:
            continue
        dx, dy, dz = pts[i, 0] - a[0], pts[i, 1] - a[1], pts[i, 2] - a[2]
        s = (dx * abx + dy * aby + dz * abz) / l2
        if s < t0 or s > t1:
            continue
        qx, qy, qz = dx - s * abx, dy - s * aby, dz - s * abz
        if qx * qx + qy * qy + qz * qz <= md2:
            out[m, 0] = qx * v[0] + qy * v[1] + qz * v[2]
            out[m, 1] = qx * w[0] + qy * w[1] + qz * w[2]
            m += 1
    return out[:m]


def across(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane across the unit vector ``u``."""
    h = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(u, h)
    v /= np.linalg.norm(v)
    return v, np.cross(u, v)


def cross_section(points: np.ndarray, claimed: np.ndarray, a: np.ndarray, b: np.ndarray, t0: float = 0.25,
                  t1: float = 0.75, max_d: float = 0.12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unclaimed ``points`` beside the middle of the segment a-b (projection within [t0, t1]
    of its length, within ``max_d`` of its line) in the plane across it: (M, 2) coordinates
    along the returned unit vectors v, w (origin on the line)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    u = b - a
    n = np.linalg.norm(u)
    v, w = across(u / n if n > 0 else np.array([0.0, 0.0, 1.0]))
    q = _cross_section(np.ascontiguousarray(points, dtype=np.float64), claimed, a, b, v, w, float(t0), float(t1),
                       float(max_d))
    return q, v, w


def cross_section_reference(points, claimed, a, b, t0=0.25, t1=0.75, max_d=0.12):
    """:func:`cross_section` in numpy."""
    p = np.asarray(points, float)
    ab = np.asarray(b, float) - a
    v, w = across(ab / np.linalg.norm(ab))
    s = ((p - a) @ ab) / (ab @ ab)
    q = (p - a) - s[:, None] * ab
    d = np.sqrt((q * q).sum(1))
    ok = (np.asarray(claimed) == 0) & (s >= t0) & (s <= t1) & (d <= max_d)
    return np.stack([q[ok] @ v, q[ok] @ w], axis=1), v, w


def fit_circle(q: np.ndarray, inlier: float = 0.02) -> tuple[np.ndarray, float, float] | None:
    """Centre (2,), radius and RMS residual of the circle through 2-D points (M, 2) (algebraic
    least squares, Kasa; refitted once on the points within ``inlier`` of the first circle).
    None with fewer than 12 points or a degenerate fit."""
    def kasa(x):
        A = np.c_[x, np.ones(len(x))]
        sol, *_ = np.linalg.lstsq(A, (x * x).sum(1), rcond=None)
        c = 0.5 * sol[:2]
        r2 = sol[2] + c @ c
        return (c, float(np.sqrt(r2))) if r2 > 0 else None

    if len(q) < 12:
        return None
    f = kasa(q)
    if f is None:
        return None
    res = np.abs(np.linalg.norm(q - f[0], axis=1) - f[1])
    keep = res < inlier
    if keep.sum() >= 12 and keep.sum() < len(q):
        g = kasa(q[keep])
        if g is not None:
            f = g
            res = np.abs(np.linalg.norm(q[keep] - f[0], axis=1) - f[1])
    return f[0], f[1], float(np.sqrt(np.mean(res * res)))


@nb.njit(cache=True)
def _segment_distance(p0, p1, q0, q1):
    """Distances (P,) between segments p0[k]-p1[k] and q0[k]-q1[k] (closest points, Ericson,
    Real-Time Collision Detection 5.1.9, with the degenerate cases)."""
    n = p0.shape[0]
    out = np.empty(n, dtype=np.float64)
    eps = 1e-12
    for k in range(n):
        d1x, d1y, d1z = p1[k, 0] - p0[k, 0], p1[k, 1] - p0[k, 1], p1[k, 2] - p0[k, 2]
        d2x, d2y, d2z = q1[k, 0] - q0[k, 0], q1[k, 1] - q0[k, 1], q1[k, 2] - q0[k, 2]
        rx, ry, rz = p0[k, 0] - q0[k, 0], p0[k, 1] - q0[k, 1], p0[k, 2] - q0[k, 2]
        a = d1x * d1x + d1y * d1y + d1z * d1z
        e = d2x * d2x + d2y * d2y + d2z * d2z
        f = d2x * rx + d2y * ry + d2z * rz
        if a <= eps and e <= eps:
            s = 0.0
            t = 0.0
        elif a <= eps:
            s = 0.0
            t = min(max(f / e, 0.0), 1.0)
        else:
            c = d1x * rx + d1y * ry + d1z * rz
            if e <= eps:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            else:
                bb = d1x * d2x + d1y * d2y + d1z * d2z
                den = a * e - bb * bb
                s = min(max((bb * f - c * e) / den, 0.0), 1.0) if den > eps else 0.0
                t = (bb * s + f) / e
                if t < 0.0:
                    t = 0.0
                    s = min(max(-c / a, 0.0), 1.0)
                elif t > 1.0:
                    t = 1.0
                    s = min(max((bb - c) / a, 0.0), 1.0)
        dx = (p0[k, 0] + s * d1x) - (q0[k, 0] + t * d2x)
        dy = (p0[k, 1] + s * d1y) - (q0[k, 1] + t * d2y)
        dz = (p0[k, 2] + s * d1z) - (q0[k, 2] + t * d2z)
        out[k] = np.sqrt(dx * dx + dy * dy + dz * dz)
    return out


# ---------------------------------------------------------------------------------------------
# references (plain numpy, slow)


def count_exclusive_reference(points: np.ndarray, mask: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float,
                              ex_a: np.ndarray | None = None, ex_b: np.ndarray | None = None,
                              ex_radius: float = 0.0, n_seg: int = 1) -> np.ndarray:
    """Reference for :meth:`ExclusiveGrid.count` on the same (grid-sorted) points and mask."""
    p = np.asarray(points, dtype=np.float64)
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), b.shape)
    out = np.zeros((len(b), n_seg), dtype=np.int64)
    for k in range(len(b)):
        ins = inside_cylinder_reference(p, a[k], b[k], radius) & ~np.asarray(mask, dtype=bool)
        if ex_a is not None and ex_radius > 0:
            ea = np.broadcast_to(np.asarray(ex_a, dtype=np.float64), b.shape)[k]
            eb = np.broadcast_to(np.asarray(ex_b, dtype=np.float64), b.shape)[k]
            ins &= ~inside_cylinder_reference(p, ea, eb, ex_radius)
        ab = b[k] - a[k]
        l2 = float(ab @ ab)
        if not l2 > 0 or not ins.any():
            continue
        dx, dy, dz = p[ins, 0] - a[k, 0], p[ins, 1] - a[k, 1], p[ins, 2] - a[k, 2]
        t = (dx * ab[0] + dy * ab[1] + dz * ab[2]) / l2
        j = np.minimum((t * n_seg).astype(np.int64), n_seg - 1)
        out[k] = np.bincount(j, minlength=n_seg)
    return out


def mark_inside_reference(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Reference for :meth:`ExclusiveGrid.mark`: bool (N,), inside any of the cylinders."""
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), b.shape)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(b),))
    m = np.zeros(len(points), dtype=bool)
    for k in range(len(b)):
        if r[k] > 0:
            m |= inside_cylinder_reference(points, a[k], b[k], r[k])
    return m


def mark_box_reference(points: np.ndarray, centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Reference for :meth:`ExclusiveGrid.mark_box`: bool (N,), inside the oriented box."""
    local = (np.asarray(points, float) - centre) @ np.asarray(axes, float).T
    return np.all(np.abs(local) <= half, axis=1)


def segment_distance_reference(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray,
                               samples: int = 2001) -> np.ndarray:
    """Reference for :func:`segment_distance` by dense sampling of both segments (accurate to
    about length / samples)."""
    p0, p1, q0, q1 = np.broadcast_arrays(*(np.atleast_2d(np.asarray(x, dtype=float)) for x in (p0, p1, q0, q1)))
    s = np.linspace(0.0, 1.0, samples)
    out = np.empty(len(p0))
    for k in range(len(p0)):
        p = p0[k] + s[:, None] * (p1[k] - p0[k])
        q = q0[k] + s[:, None] * (q1[k] - q0[k])
        d2 = ((p[::8, None, :] - q[None, ::8, :]) ** 2).sum(-1)  # coarse pass, then refine near it
        i, j = np.unravel_index(np.argmin(d2), d2.shape)
        ii = slice(max(8 * i - 8, 0), min(8 * i + 9, samples))
        jj = slice(max(8 * j - 8, 0), min(8 * j + 9, samples))
        out[k] = np.sqrt(((p[ii, None, :] - q[None, jj, :]) ** 2).sum(-1).min())
    return out


# ---------------------------------------------------------------------------------------------
# wrappers


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Closest distances (P,) between the segments ``p0``-``p1`` and ``q0``-``q1`` (each (3,) or
    (P, 3), broadcast)."""
    arrs = np.broadcast_arrays(*(np.atleast_2d(np.asarray(x, dtype=np.float64)) for x in (p0, p1, q0, q1)))
    return _segment_distance(*(np.ascontiguousarray(x) for x in arrs))


def _rows(x: np.ndarray) -> np.ndarray:
    """(P, 3) or (1, 3) C-contiguous float64 (the kernels broadcast one row)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[None]
    return x if x.flags.c_contiguous else np.ascontiguousarray(x)


class ExclusiveGrid:
    """A :class:`PointGrid` plus a per-point ``mask`` of claimed points (grid order; uint8,
    1 = claimed: the counting kernel multiplies by it rather than branching)."""

    def __init__(self, grid: PointGrid) -> None:
        self.grid = grid
        self.mask = np.zeros(len(grid.points), dtype=np.uint8)
        self._free = np.zeros(len(grid.points), dtype=np.uint8)  # all-unclaimed, for use_mask=False

    @staticmethod
    def build(cloud: np.ndarray, cell: float = 0.1) -> "ExclusiveGrid":
        """A grid of ``cloud`` (N, 3) in ``cell`` cubes, nothing claimed yet."""
        return ExclusiveGrid(PointGrid.build(cloud, cell))

    @property
    def points(self) -> np.ndarray:
        """The grid's points (cell-sorted, finite), the order of :attr:`mask`."""
        return self.grid.points

    @property
    def claimed(self) -> np.ndarray:
        """Bool (N,): the claimed points."""
        return self.mask.astype(bool)

    def __len__(self) -> int:
        return len(self.grid.points)

    def count(self, a: np.ndarray, b: np.ndarray, radius: float, ex_a: np.ndarray | None = None,
              ex_b: np.ndarray | None = None, ex_radius: float = 0.0, n_seg: int = 1,
              use_mask: bool = True) -> np.ndarray:
        """Counts (P, n_seg) of the cylinders ``a`` (3,)|(P, 3) -> ``b`` (P, 3) of ``radius``,
        skipping claimed points (``use_mask``) and points inside the exclusion cylinders
        ``ex_a``-``ex_b`` ((3,)|(P, 3), radius ``ex_radius``; None: no exclusion), binned in
        ``n_seg`` bins along each cylinder (bin 0 at ``a``)."""
        b = _rows(b)
        a = _rows(a)
        if ex_a is None or ex_b is None or not ex_radius > 0:
            ea = eb = a
            ex_radius = 0.0
        else:
            ea, eb = _rows(ex_a), _rows(ex_b)
        if len(self) == 0 or len(b) == 0:
            return np.zeros((len(b), int(n_seg)), dtype=np.int64)
        g = self.grid
        mask = self.mask if use_mask else self._free
        if int(n_seg) == 1:
            return _count_free_grid(g.points, g.starts, g.origin, g.cell, *g.dims, mask, a, b, float(radius),
                                    ea, eb, float(ex_radius))[:, None]
        return _count_exclusive_grid(g.points, g.starts, g.origin, g.cell, *g.dims, mask, a, b, float(radius),
                                     ea, eb, float(ex_radius), int(n_seg))

    def mark(self, a: np.ndarray, b: np.ndarray, radius: float | np.ndarray) -> None:
        """Claim the points inside the cylinders ``a``-``b`` ((C, 3) each)."""
        b = np.ascontiguousarray(np.atleast_2d(np.asarray(b, dtype=np.float64)))
        a = np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), b.shape))
        r = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(b),)))
        ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
        if len(self) == 0 or not ok.any():
            return
        g = self.grid
        _mark_inside_grid(g.points, g.starts, g.origin, g.cell, *g.dims, np.ascontiguousarray(a[ok]),
                          np.ascontiguousarray(b[ok]), np.ascontiguousarray(r[ok]), self.mask)

    def mark_box(self, box) -> None:
        """Claim the points inside a :class:`.shapes.Box`."""
        if len(self) == 0:
            return
        _mark_box(self.grid.points, np.asarray(box.centre, dtype=np.float64),
                  np.ascontiguousarray(box.axes, dtype=np.float64), np.asarray(box.half_extents, dtype=np.float64),
                  self.mask)

    def clear(self) -> None:
        """Unclaim every point."""
        self.mask[:] = 0
