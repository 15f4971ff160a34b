"""Finding the person in a fused cloud: the largest blob of a coarse XY occupancy grid
(:func:`person_mask`), and the points the tracked arms explain (:func:`arm_mask_from`)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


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
