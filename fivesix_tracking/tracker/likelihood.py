"""Observation models (thesis 3.3.2.2): how well one bone hypothesis per particle fits a cloud.

An :class:`ObservationModel` has two steps, so per-frame work is done once for all filters:
``prepare(cloud)`` -> a frame object (e.g. points binned into a grid), then
``score(frame, a, b)`` for the bone from ``a`` to ``b`` of every particle at once ->
:class:`Score` (a non-negative likelihood per particle, which the filter normalises, and the
inner-point count per particle, which the tracker uses to report a joint missing).

:class:`InnerPointCount` is the thesis's model: the likelihood of a particle is the number of
cloud points inside its bone's cylinder (finite, capped at the two joint centres, radius r),
normalised over the particles. Points on the boundary count as inside.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class Score:
    """Per particle: ``likelihood`` (P,) float, non-negative, unnormalised; ``inner`` (P,) int."""

    likelihood: np.ndarray
    inner: np.ndarray


class ObservationModel(ABC):
    """The likelihood p(z | x) of bone hypotheses given a point cloud."""

    @abstractmethod
    def prepare(self, cloud: np.ndarray) -> object:
        """Per-frame preprocessing of a cloud (N, 3); the result is passed to :meth:`score`."""

    @abstractmethod
    def score(self, frame: object, a: np.ndarray, b: np.ndarray) -> Score:
        """Score bones from ``a`` (3,) or (P, 3) to ``b`` (P, 3) against a prepared frame."""


# ---------------------------------------------------------------------------------------------
# The inside test. The numpy reference and the numba kernels do the same float64 operations in
# the same order, so they agree exactly, also for points on the boundary.


def inside_cylinder_reference(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Slow, plain-numpy reference: bool (N,), points inside the finite cylinder a-b of ``radius``
    (0 <= projection <= |ab|, distance to the axis <= radius; a zero-length bone holds nothing)."""
    p = np.asarray(points, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    l2 = abx * abx + aby * aby + abz * abz
    if not l2 > 0.0:
        return np.zeros(len(p), dtype=bool)
    dx, dy, dz = p[:, 0] - a[0], p[:, 1] - a[1], p[:, 2] - a[2]
    t = dx * abx + dy * aby + dz * abz
    s = t / l2
    qx, qy, qz = dx - s * abx, dy - s * aby, dz - s * abz
    d2 = qx * qx + qy * qy + qz * qz
    r = float(radius)
    return (t >= 0.0) & (t <= l2) & (d2 <= r * r)


def count_inner_reference(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Reference inner-point counts (P,) for bones ``a`` (3,)|(P, 3) -> ``b`` (P, 3)."""
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), b.shape)
    return np.array([int(inside_cylinder_reference(points, a[i], b[i], radius).sum()) for i in range(len(b))],
                    dtype=np.int64)


@nb.njit(cache=True, inline="always")
def _inside(px, py, pz, ax, ay, az, abx, aby, abz, l2, r2):
    dx = px - ax
    dy = py - ay
    dz = pz - az
    t = dx * abx + dy * aby + dz * abz
    if t < 0.0 or t > l2:
        return False
    s = t / l2
    qx = dx - s * abx
    qy = dy - s * aby
    qz = dz - s * abz
    return qx * qx + qy * qy + qz * qz <= r2


@nb.njit(cache=True)
def _count_brute(pts, a, b, r):
    n_p = b.shape[0]
    out = np.zeros(n_p, dtype=np.int64)
    r2 = r * r
    for k in range(n_p):
        ax, ay, az = a[k, 0], a[k, 1], a[k, 2]
        abx, aby, abz = b[k, 0] - ax, b[k, 1] - ay, b[k, 2] - az
        l2 = abx * abx + aby * aby + abz * abz
        if not l2 > 0.0:
            continue
        c = 0
        for i in range(pts.shape[0]):
            if _inside(pts[i, 0], pts[i, 1], pts[i, 2], ax, ay, az, abx, aby, abz, l2, r2):
                c += 1
        out[k] = c
    return out


@nb.njit(cache=True)
def _build_grid(pts, origin, h, nx, ny, nz):
    """Counting sort of the points by cell (x-major, z fastest): sorted points, cell starts."""
    n = pts.shape[0]
    n_cells = nx * ny * nz
    cell = np.empty(n, dtype=np.int64)
    starts = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(n):
        ix = min(max(int((pts[i, 0] - origin[0]) / h), 0), nx - 1)
        iy = min(max(int((pts[i, 1] - origin[1]) / h), 0), ny - 1)
        iz = min(max(int((pts[i, 2] - origin[2]) / h), 0), nz - 1)
        c = (ix * ny + iy) * nz + iz
        cell[i] = c
        starts[c + 1] += 1
    for c in range(n_cells):
        starts[c + 1] += starts[c]
    fill = starts[:-1].copy()
    out = np.empty((n, 3), dtype=np.float64)
    for i in range(n):
        j = fill[cell[i]]
        fill[cell[i]] = j + 1
        out[j, 0] = pts[i, 0]
        out[j, 1] = pts[i, 1]
        out[j, 2] = pts[i, 2]
    return out, starts


@nb.njit(cache=True)
def _cell_range(lo, hi, o, h, n):
    """Cells [i0, i1] overlapping [lo, hi] on one axis (i0 > i1: none)."""
    i0 = int(np.floor((lo - o) / h))
    i1 = int(np.floor((hi - o) / h))
    if i0 < 0:
        i0 = 0
    if i1 > n - 1:
        i1 = n - 1
    return i0, i1


@nb.njit(cache=True)
def _near_cells(starts, origin, h, nx, ny, nz, ax, ay, az, bx, by, bz, r, cull2, out):
    """The cells a capsule query must visit: of the grid cells overlapping the bounding box of the
    segment a-b grown by ``r``, those whose centre is within sqrt(``cull2``) of the segment (x, y,
    z order), as point ranges ``out[m] = (start, end)`` of the sorted points; ``out`` grows when
    too small. Returns (out, number of ranges). Points outside the grid were clamped into its
    border cells, so the clamped box still visits every point that can be inside."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    l2 = abx * abx + aby * aby + abz * abz
    x0, x1 = _cell_range(min(ax, bx) - r, max(ax, bx) + r, origin[0], h, nx)
    y0, y1 = _cell_range(min(ay, by) - r, max(ay, by) + r, origin[1], h, ny)
    z0, z1 = _cell_range(min(az, bz) - r, max(az, bz) + r, origin[2], h, nz)
    if x0 > x1 or y0 > y1 or z0 > z1 or not l2 > 0.0:
        return out, 0
    n_box = (x1 - x0 + 1) * (y1 - y0 + 1) * (z1 - z0 + 1)
    if out.shape[0] < n_box:
        out = np.empty((n_box, 2), dtype=np.int64)
    m = 0
    for ix in range(x0, x1 + 1):
        cx = origin[0] + (ix + 0.5) * h - ax
        for iy in range(y0, y1 + 1):
            cy = origin[1] + (iy + 0.5) * h - ay
            base = (ix * ny + iy) * nz
            for iz in range(z0, z1 + 1):
                # skip cells whose centre is farther from the segment than the radius plus the
                # cell's half diagonal (plus a hair for the binning's rounding): the caller's cull2
                cz = origin[2] + (iz + 0.5) * h - az
                s = (cx * abx + cy * aby + cz * abz) / l2
                s = min(max(s, 0.0), 1.0)
                ex, ey, ez = cx - s * abx, cy - s * aby, cz - s * abz
                if ex * ex + ey * ey + ez * ez > cull2:
                    continue
                i0, i1 = starts[base + iz], starts[base + iz + 1]
                if i1 > i0:
                    out[m, 0] = i0
                    out[m, 1] = i1
                    m += 1
    return out, m


@nb.njit(cache=True)
def _count_grid(pts, starts, origin, h, nx, ny, nz, a, b, r):
    n_p = b.shape[0]
    out = np.zeros(n_p, dtype=np.int64)
    r2 = r * r
    cull = r + 0.8660254037844387 * h + 1e-7
    cull2 = cull * cull
    ranges = np.empty((64, 2), dtype=np.int64)
    for k in range(n_p):
        ax, ay, az = a[k, 0], a[k, 1], a[k, 2]
        bx, by, bz = b[k, 0], b[k, 1], b[k, 2]
        abx, aby, abz = bx - ax, by - ay, bz - az
        l2 = abx * abx + aby * aby + abz * abz
        if not l2 > 0.0:
            continue
        ranges, m = _near_cells(starts, origin, h, nx, ny, nz, ax, ay, az, bx, by, bz, r, cull2, ranges)
        c = 0
        for q in range(m):
            for i in range(ranges[q, 0], ranges[q, 1]):
                if _inside(pts[i, 0], pts[i, 1], pts[i, 2], ax, ay, az, abx, aby, abz, l2, r2):
                    c += 1
        out[k] = c
    return out


@nb.njit(cache=True)
def _compact(p):
    """The finite rows of ``p`` (N, 3) as float64, and their bounds (lo, hi)."""
    n = p.shape[0]
    out = np.empty((n, 3), dtype=np.float64)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    m = 0
    for i in range(n):
        x, y, z = np.float64(p[i, 0]), np.float64(p[i, 1]), np.float64(p[i, 2])
        if np.isfinite(x) and np.isfinite(y) and np.isfinite(z):
            out[m, 0] = x
            out[m, 1] = y
            out[m, 2] = z
            lo[0] = min(lo[0], x)
            lo[1] = min(lo[1], y)
            lo[2] = min(lo[2], z)
            hi[0] = max(hi[0], x)
            hi[1] = max(hi[1], y)
            hi[2] = max(hi[2], z)
            m += 1
    return out[:m], lo, hi


def _finite_points(cloud: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finite points (M, 3) float64 of a cloud (N, 3) and their bounds; ``ValueError`` on a bad shape."""
    p = np.asarray(cloud)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"cloud must be (N, 3), got shape {p.shape}")
    if p.dtype not in (np.float32, np.float64):
        p = p.astype(np.float64)
    return _compact(np.ascontiguousarray(p))


def _bones(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    b = np.ascontiguousarray(np.atleast_2d(np.asarray(b, dtype=np.float64)))
    a = np.asarray(a, dtype=np.float64)
    if a.shape != b.shape:  # one parent for all bones (the usual case): repeat it
        a = np.ascontiguousarray(np.broadcast_to(a, b.shape))
    elif not a.flags.c_contiguous:
        a = np.ascontiguousarray(a)
    return a, b


@dataclass(frozen=True)
class PointGrid:
    """A cloud binned into a uniform grid of ``cell`` (m) cubes, points sorted by cell, so a
    cylinder query only visits the cells its bounding box overlaps."""

    points: np.ndarray  # (N, 3) float64, sorted by cell
    starts: np.ndarray  # (n_cells + 1,) int64
    origin: np.ndarray  # (3,)
    cell: float
    dims: tuple[int, int, int]

    MAX_CELLS = 2_000_000

    @staticmethod
    def build(cloud: np.ndarray, cell: float = 0.1) -> "PointGrid":
        """Bin ``cloud`` (N, 3); non-finite points are dropped. A cloud spread so wide that the
        grid would exceed ``MAX_CELLS`` gets larger cells."""
        p, lo, hi = _finite_points(cloud)
        if len(p) == 0:
            return PointGrid(p, np.zeros(2, dtype=np.int64), np.zeros(3), float(cell), (1, 1, 1))
        ext = np.maximum(hi - lo, 1e-6)
        h = float(cell)
        if np.prod(np.floor(ext / h) + 1) > PointGrid.MAX_CELLS:
            h = float(np.cbrt(np.prod(ext + h) / PointGrid.MAX_CELLS)) * 1.01
        dims = tuple(int(d) for d in np.floor(ext / h).astype(np.int64) + 1)
        pts, starts = _build_grid(p, lo, h, *dims)
        return PointGrid(pts, starts, lo, h, dims)

    def count(self, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
        """Inner-point counts (P,) of the cylinders ``a`` (3,)|(P, 3) -> ``b`` (P, 3)."""
        a, b = _bones(a, b)
        if len(self.points) == 0:
            return np.zeros(len(b), dtype=np.int64)
        return _count_grid(self.points, self.starts, self.origin, self.cell, *self.dims, a, b, float(radius))


@dataclass(frozen=True)
class PointList:
    """A cloud as a flat list: every query visits every point (the brute-force kernel)."""

    points: np.ndarray

    @staticmethod
    def build(cloud: np.ndarray) -> "PointList":
        """The finite points of ``cloud`` (N, 3); ``ValueError`` for another shape."""
        return PointList(_finite_points(cloud)[0])

    def count(self, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
        """Inner-point counts (P,) of the cylinders ``a`` -> ``b`` of ``radius`` (every point visited)."""
        a, b = _bones(a, b)
        return _count_brute(self.points, a, b, float(radius))


def count_inner(cloud: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, *, grid: bool = True,
                cell: float = 0.1) -> np.ndarray:
    """One-off inner-point counts (P,) (builds the grid each call; use :class:`PointGrid` to reuse)."""
    index = PointGrid.build(cloud, cell) if grid else PointList.build(cloud)
    return index.count(a, b, radius)


class InnerPointCount(ObservationModel):
    """Thesis 3.3.2.2: likelihood = number of cloud points inside the particle's cylinder
    (the filter normalises them to weights). ``grid`` bins the cloud once per frame into ``cell``
    cubes so each cylinder only visits nearby points (its speed: README, ``bench/tracker_bench.py``);
    ``grid=False`` visits every point."""

    def __init__(self, radius: float = 0.05, *, grid: bool = True, cell: float = 0.1) -> None:
        if not radius > 0:
            raise ValueError(f"radius must be positive, got {radius}")
        if not cell > 0:
            raise ValueError(f"cell must be positive, got {cell}")
        self.radius = float(radius)
        self.grid = bool(grid)
        self.cell = float(cell)

    def prepare(self, cloud: np.ndarray) -> PointGrid | PointList:
        """The cloud's index for this frame's scores (a :class:`PointGrid`; a :class:`PointList`
        without ``grid``)."""
        return PointGrid.build(cloud, self.cell) if self.grid else PointList.build(cloud)

    def score(self, frame: PointGrid | PointList, a: np.ndarray, b: np.ndarray) -> Score:
        """The inner points of the cylinders ``a`` -> ``b`` as likelihoods (the counts themselves)."""
        inner = frame.count(a, b, self.radius)
        return Score(inner.astype(np.float64), inner)
