"""Merging the cameras' person clouds in the workcell frame (thesis 3.2.3).

- :func:`extrinsics_matrix`: a camera's calibration (translation + quaternion x y z w, camera ->
  workcell, as the config holds it) as a 4x4 matrix.
- :func:`merge_clouds`: 1 to 8 camera-frame clouds transformed and concatenated; a camera may be
  missing from a set (``None``, empty, or absent), NaN/inf rows are dropped.
- :func:`statistical_outlier_filter`: Matlab ``pcdenoise``: per point the mean distance to its
  ``k`` nearest neighbours; points whose mean is beyond ``mean + std_ratio * sd`` of those means
  are removed. The neighbours come from a grid searched cell by cell, then shell by shell
  where needed (a numba kernel; float32 distances, exact otherwise up to ``max_search_m``: a
  neighbour further than that counts as ``max_search_m``, which only ever marks an outlier).
  The grid is a dense array over the cloud's box of cells (k <= 4, the usual case: a person
  cloud), else a hash; both give the same numbers bit for bit. scipy's cKDTree gives the same
  numbers, slower (``bench/kernel_notes.py``; the README has the figures).
- :func:`voxel_grid` / :func:`merge_voxel`: down-sampling, one centroid per occupied voxel
  (by default 1.5 cm, before the filter; see :class:`FusionConfig`).
- :class:`CloudFusion`: the fusion node's per-frame call, with a :class:`FusionConfig`.

All kernels are single-threaded on purpose: on the shared 2-core machine numba's worker threads
lost more to contention than they gained.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np
from numba import njit

from .transforms import from_translation_quat

MAX_CAMERAS = 8


class FusionError(ValueError):
    """Bad extrinsics, clouds or fusion config. The message names the camera or key."""


# -- extrinsics ---------------------------------------------------------------------------------

def extrinsics_matrix(translation: Iterable[float], quaternion: Iterable[float]) -> np.ndarray:
    """4x4 camera -> workcell transform from a translation (m) and a quaternion (x, y, z, w)."""
    try:
        t = np.asarray(list(translation), dtype=np.float64)
        q = np.asarray(list(quaternion), dtype=np.float64)
    except (TypeError, ValueError):
        raise FusionError(f"extrinsics need 3 translation and 4 quaternion numbers, got {translation!r}, "
                          f"{quaternion!r}") from None
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise FusionError(f"translation must be 3 finite numbers, got {translation!r}")
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise FusionError(f"quaternion must be 4 finite numbers (x, y, z, w), got {quaternion!r}")
    n = float(np.linalg.norm(q))
    if n < 1e-6:
        raise FusionError(f"quaternion {list(q)} has zero norm")
    if abs(n - 1.0) > 1e-3:
        raise FusionError(f"quaternion {list(q)} is not unit length (norm {n:.6f})")
    return from_translation_quat(t, q)


def check_transform(T: Any, name: str = "transform") -> np.ndarray:
    """``T`` as a float64 4x4 rigid transform.

    Raises:
        FusionError: not a finite 4x4, a rotation that is not orthonormal (or a reflection), or a
            bottom row other than 0 0 0 1 (naming ``name``).
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise FusionError(f"{name}: expected a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0 or not np.allclose(T[3], [0, 0, 0, 1]):
        raise FusionError(f"{name}: not a rigid transform (rotation not orthonormal or bottom row not 0 0 0 1)")
    return T


# -- merging ------------------------------------------------------------------------------------

def _as_cloud(pts: Any, name: str) -> np.ndarray:
    if pts is None:
        return np.zeros((0, 3), np.float32)
    p = np.asarray(pts)
    if p.size == 0:
        return np.zeros((0, 3), np.float32)
    if p.ndim != 2 or p.shape[1] != 3:
        raise FusionError(f"{name}: cloud must be (N, 3), got {p.shape}")
    if not np.issubdtype(p.dtype, np.floating):
        raise FusionError(f"{name}: cloud must be floating point, got {p.dtype}")
    return p


@njit(cache=True)
def _transform_into(p, R, t, out, start):
    n = p.shape[0]
    j = start
    for i in range(n):
        x = p[i, 0]
        y = p[i, 1]
        z = p[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        out[j, 0] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0]
        out[j, 1] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1]
        out[j, 2] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2]
        j += 1
    return j


def transform_points(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(N, 3) float32 points through a 4x4 transform; NaN/inf rows dropped."""
    p = _as_cloud(points, "points")
    out = np.empty((len(p), 3), np.float32)
    T = np.asarray(T, dtype=np.float64)
    n = _transform_into(np.ascontiguousarray(p, dtype=np.float32), T[:3, :3].astype(np.float32),
                        T[:3, 3].astype(np.float32), out, 0)
    return out[:n]


def merge_clouds(clouds: Mapping[str, Any] | list, transforms: Mapping[str, np.ndarray] | list,
                 return_counts: bool = False):
    """Concatenate camera-frame clouds in the workcell frame.

    ``clouds``: {camera: (N, 3) array or None} (or a list, matched to a list of transforms);
    ``transforms``: {camera: 4x4 camera -> workcell}. Missing/None/empty clouds are skipped.
    Returns (M, 3) float32 (and {camera: points kept} with ``return_counts``).
    """
    if isinstance(clouds, (list, tuple)):
        if not isinstance(transforms, (list, tuple)) or len(transforms) != len(clouds):
            raise FusionError("a list of clouds needs a list of as many transforms")
        clouds = {str(i): c for i, c in enumerate(clouds)}
        transforms = {str(i): T for i, T in enumerate(transforms)}
    if not isinstance(clouds, Mapping):
        raise FusionError(f"clouds must be a mapping camera -> (N, 3), got {type(clouds).__name__}")
    if len(clouds) > MAX_CAMERAS:
        raise FusionError(f"at most {MAX_CAMERAS} cameras can be merged, got {len(clouds)}")
    items = []
    for name, pts in clouds.items():
        p = _as_cloud(pts, str(name))
        if len(p) == 0:
            continue
        if name not in transforms:
            raise FusionError(f"{name}: no extrinsics for this camera")
        items.append((name, np.ascontiguousarray(p, dtype=np.float32), check_transform(transforms[name], str(name))))
    total = sum(len(p) for _, p, _ in items)
    out = np.empty((total, 3), np.float32)
    j = 0
    counts = {}
    for name, p, T in items:
        j2 = _transform_into(p, T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32), out, j)
        counts[name] = j2 - j
        j = j2
    out = out[:j]
    return (out, counts) if return_counts else out


# -- the hashed voxel grid -----------------------------------------------------------------------

_EMPTY = np.int64(-(2 ** 62))


@njit(cache=True)
def _hash(key, mask):
    # Fibonacci hashing: the high bits of key * 2^64/phi (every key bit reaches them)
    h = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)
    return np.int64((h >> np.uint64(40)) & np.uint64(mask))


@njit(cache=True)
def _cell_key(ix, iy, iz):
    # 21 bits per axis (cells within +-1e6 of the origin cell)
    return ((ix + 1048576) << 42) | ((iy + 1048576) << 21) | (iz + 1048576)


@njit(cache=True)
def _build_grid(points, cell):
    """Hash grid: returns (cell coords (N,3), table keys, table start, table count, order)."""
    n = points.shape[0]
    size = 1
    while size < 2 * n + 2:
        size *= 2
    mask = size - 1
    tkeys = np.full(size, _EMPTY, dtype=np.int64)
    tcount = np.zeros(size, dtype=np.int64)
    slot_of = np.empty(n, dtype=np.int64)
    coords = np.empty((n, 3), dtype=np.int64)
    inv = 1.0 / cell
    for i in range(n):
        ix = int(math.floor(points[i, 0] * inv))
        iy = int(math.floor(points[i, 1] * inv))
        iz = int(math.floor(points[i, 2] * inv))
        coords[i, 0] = ix
        coords[i, 1] = iy
        coords[i, 2] = iz
        k = _cell_key(ix, iy, iz)
        s = _hash(k, mask)
        while tkeys[s] != _EMPTY and tkeys[s] != k:
            s = (s + 1) & mask
        tkeys[s] = k
        tcount[s] += 1
        slot_of[i] = s
    tstart = np.zeros(size, dtype=np.int64)
    acc = 0
    for s in range(size):
        tstart[s] = acc
        acc += tcount[s]
    fill = tstart.copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        s = slot_of[i]
        order[fill[s]] = i
        fill[s] += 1
    return coords, tkeys, tstart, tcount, order


@njit(cache=True)
def _find(tkeys, k, mask):
    s = _hash(k, mask)
    while True:
        tk = tkeys[s]
        if tk == k:
            return s
        if tk == _EMPTY:
            return -1
        s = (s + 1) & mask


@njit(cache=True)
def _insert(best, d):
    k = best.shape[0]
    if d < best[k - 1]:
        q = k - 1
        while q > 0 and best[q - 1] > d:
            best[q] = best[q - 1]
            q -= 1
        best[q] = d


@njit(cache=True)
def _shell_search(points, i, cx, cy, cz, cell, margin, best, tkeys, tstart, tcount, order, mask, s0, max_shell):
    """Continue a k-NN search of point i from shell s0 until the k-th distance is guaranteed."""
    k = best.shape[0]
    px = points[i, 0]
    py = points[i, 1]
    pz = points[i, 2]
    s = s0
    while s <= max_shell:
        for dx in range(-s, s + 1):
            for dy in range(-s, s + 1):
                edge = abs(dx) == s or abs(dy) == s
                step = 1 if edge else 2 * s
                dz = -s
                while dz <= s:
                    slot = _find(tkeys, _cell_key(cx + dx, cy + dy, cz + dz), mask)
                    if slot >= 0:
                        for m in range(tstart[slot], tstart[slot] + tcount[slot]):
                            j = order[m]
                            if j != i:
                                ex = points[j, 0] - px
                                ey = points[j, 1] - py
                                ez = points[j, 2] - pz
                                _insert(best, math.sqrt(ex * ex + ey * ey + ez * ez))
                    dz += step
        if best[k - 1] <= s * cell + margin:
            return
        s += 1


# the 27 cells around a cell, nearest first (itself, 6 faces, 12 edges, 8 corners): the k-th
# distance shrinks early, so most far cells are skipped by their box distance
_OFFSETS27 = np.array(sorted(((a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)),
                             key=lambda o: (abs(o[0]) + abs(o[1]) + abs(o[2]), o)), dtype=np.int64)


_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}  # fastmath without assuming no inf/NaN
_BIG32 = np.float32(1e30)


@njit(cache=True, fastmath=_FAST)
def _knn_cells(X, Y, Z, C, cell, k, max_shell, cstart, ccount, c0, c1, tkeys, tstart, tcount, offs, P, ident,
               out_sorted):
    """k-NN mean distances of the points of cells c0:c1 (one worker's share). ``X, Y, Z`` (float32)
    and ``C`` are the points and their cell coords sorted by cell; cell j holds
    [cstart[j], +ccount[j]). Per cell, the points of the 27 cells around it (itself first) are
    gathered once; each of its points scans them (a vectorised float32 loop) for its k nearest
    (float32 distances: relative error ~1e-7; ``P`` is float64 for the shell search)."""
    mask = tkeys.shape[0] - 1
    cap_d = max_shell * cell
    cap = 512
    bx = np.empty(cap, dtype=np.float32)
    by = np.empty(cap, dtype=np.float32)
    bz = np.empty(cap, dtype=np.float32)
    d2 = np.empty(cap, dtype=np.float32)
    best = np.empty(k, dtype=np.float32)
    dist = np.empty(k, dtype=np.float64)
    rs = np.empty(27, dtype=np.int64)
    re = np.empty(27, dtype=np.int64)
    for c in range(c0, c1):
        a0 = cstart[c]
        nc = ccount[c]
        cx = C[a0, 0]
        cy = C[a0, 1]
        cz = C[a0, 2]
        ns = 0
        q = 0
        for o in range(27):
            sl = _find(tkeys, _cell_key(cx + offs[o, 0], cy + offs[o, 1], cz + offs[o, 2]), mask)
            if sl >= 0:
                rs[ns] = tstart[sl]
                re[ns] = tstart[sl] + tcount[sl]
                q += tcount[sl]
                ns += 1
        if q > cap:
            while cap < q:
                cap *= 2
            bx = np.empty(cap, dtype=np.float32)
            by = np.empty(cap, dtype=np.float32)
            bz = np.empty(cap, dtype=np.float32)
            d2 = np.empty(cap, dtype=np.float32)
        q = 0
        for r in range(ns):  # offs[0] is (0, 0, 0): the cell's own points come first, at 0..nc
            for j in range(rs[r], re[r]):
                bx[q] = X[j]
                by[q] = Y[j]
                bz[q] = Z[j]
                q += 1
        for ii in range(nc):
            px = bx[ii]
            py = by[ii]
            pz = bz[ii]
            for t in range(q):
                ex = bx[t] - px
                ey = by[t] - py
                ez = bz[t] - pz
                d2[t] = ex * ex + ey * ey + ez * ez
            d2[ii] = _BIG32  # not itself
            for t in range(k):
                best[t] = _BIG32
            thr = _BIG32
            for t in range(q):
                x = d2[t]
                if x < thr:
                    m = k - 1
                    while m > 0 and best[m - 1] > x:
                        best[m] = best[m - 1]
                        m -= 1
                    best[m] = x
                    thr = best[k - 1]
            i = a0 + ii
            for t in range(k):
                dist[t] = math.sqrt(best[t]) if best[t] < _BIG32 else np.inf
            fx = P[i, 0] - cx * cell
            fy = P[i, 1] - cy * cell
            fz = P[i, 2] - cz * cell
            margin = max(0.0, min(min(fx, cell - fx), min(min(fy, cell - fy), min(fz, cell - fz))))
            if not dist[k - 1] <= cell + margin and max_shell >= 2:
                _shell_search(P, i, cx, cy, cz, cell, margin, dist, tkeys, tstart, tcount, ident, mask,
                              2, max_shell)
            tot = 0.0
            for t in range(k):
                tot += min(dist[t], cap_d)
            out_sorted[i] = tot / k


@njit(cache=True)
def _gather_sorted(points, coords, order):
    """The points and their cells in ``order`` (the cell-sorted order the k-NN kernels scan):
    (n, 3) float64 rows, the three float32 coordinate columns, (n, 3) int64 cells."""
    n = points.shape[0]
    P = np.empty((n, 3), dtype=np.float64)
    X = np.empty(n, dtype=np.float32)
    Y = np.empty(n, dtype=np.float32)
    Z = np.empty(n, dtype=np.float32)
    C = np.empty((n, 3), dtype=np.int64)
    for m in range(n):
        i = order[m]
        P[m, 0] = points[i, 0]
        P[m, 1] = points[i, 1]
        P[m, 2] = points[i, 2]
        X[m] = points[i, 0]
        Y[m] = points[i, 1]
        Z[m] = points[i, 2]
        C[m, 0] = coords[i, 0]
        C[m, 1] = coords[i, 1]
        C[m, 2] = coords[i, 2]
    return P, X, Y, Z, C


@njit(cache=True)
def _knn_mean(points, cell, k, max_shell, n_chunks, offs):
    """Mean distance to the k nearest other points, cell by cell: the points are sorted by cell,
    the 27 cells around a cell looked up once for all its points; a point whose k-th distance is
    not yet certain (beyond its cell's margin + one cell) continues shell by shell."""
    n = points.shape[0]
    coords, tkeys, tstart, tcount, order = _build_grid(points, cell)
    size = tkeys.shape[0]
    P, X, Y, Z, C = _gather_sorted(points, coords, order)
    ident = np.arange(n)
    nocc = 0
    for s in range(size):
        if tcount[s] > 0:
            nocc += 1
    cstart = np.empty(nocc, dtype=np.int64)
    ccount = np.empty(nocc, dtype=np.int64)
    j = 0
    for s in range(size):
        if tcount[s] > 0:
            cstart[j] = tstart[s]
            ccount[j] = tcount[s]
            j += 1
    out_sorted = np.empty(n, dtype=np.float64)
    # (serial on purpose: numba's threads cost more than they give on a shared 2-core machine,
    # where the fusion node runs beside four segmenters and the tracker)
    for ch in range(n_chunks):
        c0 = nocc * ch // n_chunks
        c1 = nocc * (ch + 1) // n_chunks
        _knn_cells(X, Y, Z, C, cell, k, max_shell, cstart, ccount, c0, c1, tkeys, tstart, tcount, offs, P, ident,
                   out_sorted)
    out = np.empty(n, dtype=np.float64)
    for m in range(n):
        out[order[m]] = out_sorted[m]
    return out


# -- the dense cell grid (the usual case) -----------------------------------------------------------
# A person cloud spans a box of a few ten thousand 2-4 cm cells: an array over that box (padded
# by the search's shells, so no lookup leaves it) replaces the hash; a cell's neighbours are
# fixed offsets of its linear index (and along z, the fastest axis, a shell's rim is one run).
# The numbers are the hashed kernel's: the same cells, the same float32 / float64 distance
# expressions in the same fastmath context (so the same FMA contractions), and the k smallest
# of a set of distances do not depend on the order they are scanned in. The k smallest are kept
# by a branch-free min/max network (k <= 4): the hashed kernel's sorted insert mispredicts a
# branch on every insertion, which cost ~1/3 of its time.

_DENSE_CELLS_PER_POINT = 16  # above this (a sparse or far-flung cloud) the hash is used


@njit(cache=True)
def _cell_coords(points, cell):
    """Per point its cell (floor(p / cell), as the hash grid computes it), and the cells' lowest
    and highest coords per axis."""
    n = points.shape[0]
    inv = 1.0 / cell
    coords = np.empty((n, 3), dtype=np.int64)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        lo[a] = np.iinfo(np.int64).max
        hi[a] = np.iinfo(np.int64).min
    for i in range(n):
        for a in range(3):
            c = int(math.floor(points[i, a] * inv))
            coords[i, a] = c
            lo[a] = min(lo[a], c)
            hi[a] = max(hi[a], c)
    return coords, lo, hi


@njit(cache=True)
def _sort_by_dense_cell(points, coords, lo, dims, pad):
    """Counting sort of the points by linear cell index in the box ``lo - pad`` of ``dims``
    cells (x slowest, z fastest). Returns (start: cell j holds sorted points start[j]:start[j+1],
    order: sorted -> input index, lin: each sorted point's cell)."""
    n = points.shape[0]
    sy = dims[2]
    sx = dims[1] * dims[2]
    start = np.zeros(dims[0] * sx + 1, dtype=np.int64)
    lin_in = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = (coords[i, 0] - lo[0] + pad) * sx + (coords[i, 1] - lo[1] + pad) * sy + (coords[i, 2] - lo[2] + pad)
        lin_in[i] = c
        start[c + 1] += 1
    for j in range(1, start.shape[0]):
        start[j] += start[j - 1]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    lin = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = lin_in[i]
        order[fill[c]] = i
        lin[fill[c]] = c
        fill[c] += 1
    return start, order, lin


@njit(cache=True)
def _scan_run(P, i, a, b, best):
    """Insert the float64 distances from sorted point i to sorted points a:b (not i) into best."""
    px = P[i, 0]
    py = P[i, 1]
    pz = P[i, 2]
    for j in range(a, b):
        if j != i:
            ex = P[j, 0] - px
            ey = P[j, 1] - py
            ez = P[j, 2] - pz
            _insert(best, math.sqrt(ex * ex + ey * ey + ez * ez))


@njit(cache=True)
def _shell_search_dense(P, i, c, sx, sy, start, cell, margin, best, s0, max_shell):
    """:func:`_shell_search` on the dense grid: point i (in cell c) from shell s0 on. A shell's
    columns on its rim are one run along z, the others two cells (its top and bottom)."""
    k = best.shape[0]
    s = s0
    while s <= max_shell:
        for dx in range(-s, s + 1):
            for dy in range(-s, s + 1):
                b = c + dx * sx + dy * sy
                if abs(dx) == s or abs(dy) == s:
                    _scan_run(P, i, start[b - s], start[b + s + 1], best)
                else:
                    _scan_run(P, i, start[b - s], start[b - s + 1], best)
                    _scan_run(P, i, start[b + s], start[b + s + 1], best)
        if best[k - 1] <= s * cell + margin:
            return
        s += 1


@njit(cache=True, fastmath=_FAST)
def _knn_dense_cells(X, Y, Z, P, C, lin, start, sx, sy, cell, k, max_shell, out_sorted):
    """:func:`_knn_cells` on the dense grid, all cells, for k <= 4: per occupied cell the points of
    the 27 cells around it (9 runs of sorted points, a column of three cells along z each) are
    gathered once; each of its points computes its float32 squared distances to them (a
    vectorised loop) and keeps the 4 smallest in registers through a branch-free min/max network
    (a branchy sorted insert mispredicts on every insertion), and continues
    shell by shell where its k-th distance is not yet certain. ``sx``, ``sy``: the linear index
    strides of x and y (z: 1)."""
    n = X.shape[0]
    cap_d = max_shell * cell
    cap = 512
    bx = np.empty(cap, dtype=np.float32)
    by = np.empty(cap, dtype=np.float32)
    bz = np.empty(cap, dtype=np.float32)
    d2 = np.empty(cap, dtype=np.float32)
    best = np.empty(4, dtype=np.float32)
    dist = np.empty(k, dtype=np.float64)
    runs = np.empty(9, dtype=np.int64)  # the 9 columns (dx, dy) around a cell as linear offsets
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            runs[(dx + 1) * 3 + dy + 1] = dx * sx + dy * sy
    a0 = 0
    while a0 < n:
        c = lin[a0]
        nc = start[c + 1] - a0
        cx = C[a0, 0]
        cy = C[a0, 1]
        cz = C[a0, 2]
        q = 0
        for o in range(9):
            q += start[c + runs[o] + 2] - start[c + runs[o] - 1]
        if q > cap:
            while cap < q:
                cap *= 2
            bx = np.empty(cap, dtype=np.float32)
            by = np.empty(cap, dtype=np.float32)
            bz = np.empty(cap, dtype=np.float32)
            d2 = np.empty(cap, dtype=np.float32)
        q = 0
        own = 0  # where the cell's own points land in the buffer
        for o in range(9):  # a column of three cells along z is one run of sorted points
            if runs[o] == 0:
                own = q + a0 - start[c - 1]
            for j in range(start[c + runs[o] - 1], start[c + runs[o] + 2]):
                bx[q] = X[j]
                by[q] = Y[j]
                bz[q] = Z[j]
                q += 1
        for ii0 in range(nc):
            ii = own + ii0
            px = bx[ii]
            py = by[ii]
            pz = bz[ii]
            for t in range(q):
                ex = bx[t] - px
                ey = by[t] - py
                ez = bz[t] - pz
                d2[t] = ex * ex + ey * ey + ez * ez
            d2[ii] = _BIG32  # not itself
            b0 = _BIG32
            b1 = _BIG32
            b2 = _BIG32
            b3 = _BIG32
            for t in range(q):  # b0 <= b1 <= b2 <= b3: the 4 smallest so far
                x = d2[t]
                lo = min(b0, x)
                x = max(b0, x)
                b0 = lo
                lo = min(b1, x)
                x = max(b1, x)
                b1 = lo
                lo = min(b2, x)
                x = max(b2, x)
                b2 = lo
                b3 = min(b3, x)
            best[0] = b0
            best[1] = b1
            best[2] = b2
            best[3] = b3
            i = a0 + ii0
            for t in range(k):
                dist[t] = math.sqrt(best[t]) if best[t] < _BIG32 else np.inf
            fx = P[i, 0] - cx * cell
            fy = P[i, 1] - cy * cell
            fz = P[i, 2] - cz * cell
            margin = max(0.0, min(min(fx, cell - fx), min(min(fy, cell - fy), min(fz, cell - fz))))
            if not dist[k - 1] <= cell + margin and max_shell >= 2:
                _shell_search_dense(P, i, c, sx, sy, start, cell, margin, dist, 2, max_shell)
            tot = 0.0
            for t in range(k):
                tot += min(dist[t], cap_d)
            out_sorted[i] = tot / k
        a0 += nc


@njit(cache=True)
def _knn_mean_dense(points, coords, lo, dims, pad, cell, k, max_shell):
    """:func:`_knn_mean` on the dense grid (``coords``, ``lo`` from :func:`_cell_coords`;
    ``dims`` the box of cells padded by ``pad`` >= max_shell on every side)."""
    n = points.shape[0]
    start, order, lin = _sort_by_dense_cell(points, coords, lo, dims, pad)
    P, X, Y, Z, C = _gather_sorted(points, coords, order)
    out_sorted = np.empty(n, dtype=np.float64)
    _knn_dense_cells(X, Y, Z, P, C, lin, start, dims[1] * dims[2], dims[2], cell, k, max_shell, out_sorted)
    out = np.empty(n, dtype=np.float64)
    for m in range(n):
        out[order[m]] = out_sorted[m]
    return out


def knn_mean_distance(points: np.ndarray, k: int = 4, cell_m: float = 0.025, max_search_m: float = 0.1) -> np.ndarray:
    """Per point the mean distance to its k nearest other points (capped at ``max_search_m``).
    On the dense grid when k <= 4 and the cloud's box of cells (padded by the search's shells)
    has at most ``_DENSE_CELLS_PER_POINT`` cells a point (+ 4096), else on the hashed grid."""
    p = np.ascontiguousarray(_as_cloud(points, "points"), dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0)
    if not np.all(np.isfinite(p)):
        raise FusionError("points contain NaN or inf; merge_clouds drops them")
    if k < 1 or cell_m <= 0 or max_search_m <= 0:
        raise FusionError(f"need k >= 1, cell_m > 0 and max_search_m > 0, got {k}, {cell_m}, {max_search_m}")
    shells = max(1, int(math.ceil(max_search_m / cell_m)))
    coords, lo, hi = _cell_coords(p, float(cell_m))
    dims = [int(h) - int(l) + 1 + 2 * shells for l, h in zip(lo, hi)]
    if k <= 4 and dims[0] * dims[1] * dims[2] <= _DENSE_CELLS_PER_POINT * len(p) + 4096:
        return _knn_mean_dense(p, coords, lo, np.array(dims, dtype=np.int64), shells, float(cell_m), int(k), shells)
    return _knn_mean(p, float(cell_m), int(k), shells, 1, _OFFSETS27)


def statistical_outlier_filter(points: np.ndarray, k: int = 4, std_ratio: float = 1.0, cell_m: float = 0.025,
                               max_search_m: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Matlab pcdenoise: remove points whose mean k-NN distance is above mean + std_ratio * sd.

    Returns (kept points, boolean keep mask over the input)."""
    p = _as_cloud(points, "points")
    if len(p) <= k:
        return np.asarray(p, np.float32).reshape(-1, 3), np.ones(len(p), dtype=bool)
    d = knn_mean_distance(p, k, cell_m, max_search_m)
    thr = d.mean() + std_ratio * d.std()
    keep = d <= thr
    return np.ascontiguousarray(p[keep], dtype=np.float32), keep


@njit(cache=True)
def _voxel_accumulate(p, R, t, inv, tkeys, tidx, acc, slots, occupied):
    """Transform (R, t) the points of ``p`` and add them to the voxel hash: ``tkeys`` (open
    addressing, ``_EMPTY`` = free) maps a voxel key to its row ``tidx`` of ``acc`` (x, y, z sums
    and count, rows in first-seen order; ``slots[row]`` is its table slot). NaN/inf rows are
    skipped; consecutive points in one voxel (raster order) reuse the last row. Stops when
    ``acc`` is full. Returns (points added, rows in use, finished)."""
    mask = tkeys.shape[0] - 1
    limit = acc.shape[0]
    last_key = _EMPTY
    v = -1  # the row of the current run of points in one voxel: its sums are in sx..sc
    sx = 0.0
    sy = 0.0
    sz = 0.0
    sc = 0.0
    added = 0
    for i in range(p.shape[0]):
        x0 = p[i, 0]
        y0 = p[i, 1]
        z0 = p[i, 2]
        if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(z0)):
            continue
        x = R[0, 0] * x0 + R[0, 1] * y0 + R[0, 2] * z0 + t[0]
        y = R[1, 0] * x0 + R[1, 1] * y0 + R[1, 2] * z0 + t[1]
        z = R[2, 0] * x0 + R[2, 1] * y0 + R[2, 2] * z0 + t[2]
        k = _cell_key(int(math.floor(x * inv)), int(math.floor(y * inv)), int(math.floor(z * inv)))
        if k != last_key:
            if v >= 0:  # the run ends: its sums back into its row
                _store_sums(acc, v, sx, sy, sz, sc)
            s = _hash(k, mask)
            while tkeys[s] != _EMPTY and tkeys[s] != k:
                s = (s + 1) & mask
            if tkeys[s] == _EMPTY:
                if occupied >= limit:
                    return added, occupied, False
                tkeys[s] = k
                tidx[s] = occupied
                slots[occupied] = s
                v = occupied
                occupied += 1
            else:
                v = tidx[s]
            last_key = k
            sx = acc[v, 0]
            sy = acc[v, 1]
            sz = acc[v, 2]
            sc = acc[v, 3]
        # the same additions in the same order as into acc[v] directly, but in registers (a
        # store-to-load chain per point through memory otherwise)
        sx += x
        sy += y
        sz += z
        sc += 1.0
        added += 1
    if v >= 0:
        _store_sums(acc, v, sx, sy, sz, sc)
    return added, occupied, True


@njit(cache=True)
def _store_sums(acc, v, sx, sy, sz, sc):
    acc[v, 0] = sx
    acc[v, 1] = sy
    acc[v, 2] = sz
    acc[v, 3] = sc


@njit(cache=True)
def _voxel_extract(acc, slots, tkeys, n):
    """The centroids (n, 3) float32 of rows 0..n-1; the rows and their table slots are cleared
    for the next use."""
    out = np.empty((n, 3), dtype=np.float32)
    for v in range(n):
        c = acc[v, 3]
        out[v, 0] = acc[v, 0] / c
        out[v, 1] = acc[v, 1] / c
        out[v, 2] = acc[v, 2] / c
        acc[v, 0] = 0.0
        acc[v, 1] = 0.0
        acc[v, 2] = 0.0
        acc[v, 3] = 0.0
        tkeys[slots[v]] = _EMPTY
    return out


_I3 = np.eye(3, dtype=np.float64)
_Z3 = np.zeros(3, dtype=np.float64)


class VoxelTable:
    """The hash table and accumulators of the voxel grid, kept between frames (allocating and
    zeroing them per frame cost as much as the hashing) and cleared row by row after each use.
    Centroids come out in first-seen order (deterministic for a given input). Not thread-safe:
    one per fusion instance."""

    def __init__(self, rows: int = 1024) -> None:
        self._alloc(max(256, int(rows)))

    def _alloc(self, rows: int) -> None:
        size = 1
        while size < 2 * rows:  # load factor at most one half
            size *= 2
        self.tkeys = np.full(size, _EMPTY, dtype=np.int64)
        self.tidx = np.zeros(size, dtype=np.int64)
        self.acc = np.zeros((rows, 4), dtype=np.float64)
        self.slots = np.zeros(rows, dtype=np.int64)

    def voxelise(self, items, voxel_m: float):
        """items: [(name, (N, 3) points, R, t)] -> (centroids (M, 3) float32, per-item counts).
        A 1-1.5 cm grid holds a third to a sixth of a person cloud's points: the table grows
        (4x, and the frame is redone) only when a cloud has more voxels than it holds."""
        inv = 1.0 / float(voxel_m)
        while True:
            occupied, counts, ok = 0, {}, True
            for name, p, R, t in items:
                added, occupied, ok = _voxel_accumulate(p, R, t, inv, self.tkeys, self.tidx, self.acc, self.slots,
                                                        occupied)
                if not ok:
                    break
                counts[name] = int(added)
            if ok:
                return _voxel_extract(self.acc, self.slots, self.tkeys, occupied), counts
            self._alloc(4 * self.acc.shape[0])  # fresh, empty arrays: nothing to clear


def _voxelise(items, voxel_m: float, table: VoxelTable | None = None):
    if table is None:
        table = VoxelTable(sum(len(p) for _, p, _, _ in items) // 4)
    return table.voxelise(items, voxel_m)


def voxel_grid(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One centroid per occupied voxel of size ``voxel_m`` (deterministic order); NaN rows dropped."""
    p = _as_cloud(points, "points")
    if len(p) == 0 or voxel_m <= 0:
        return np.asarray(p, np.float32).reshape(-1, 3)
    return _voxelise([("", np.ascontiguousarray(p), _I3, _Z3)], voxel_m)[0]


def merge_voxel(clouds: Mapping[str, Any], transforms: Mapping[str, np.ndarray], voxel_m: float,
                table: VoxelTable | None = None):
    """merge_clouds and voxel_grid in one pass (no merged copy). Returns (centroids, per-camera
    counts of points added). ``table``: a VoxelTable to reuse (a fusion instance keeps one)."""
    rt = {}
    for name in clouds:
        if name not in transforms:
            raise FusionError(f"{name}: no extrinsics for this camera")
        T = check_transform(transforms[name], str(name))
        rt[name] = (np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))
    return _merge_voxel_rt(clouds, rt, voxel_m, table)


def _merge_voxel_rt(clouds: Mapping[str, Any], rt: Mapping[str, tuple], voxel_m: float, table: VoxelTable | None):
    """merge_voxel with the transforms already checked and split into contiguous (R, t)."""
    items = []
    for name, pts in clouds.items():
        p = _as_cloud(pts, str(name))
        if len(p):
            R, t = rt[name]
            items.append((name, p if p.flags.c_contiguous else np.ascontiguousarray(p), R, t))
    if not items:
        return np.zeros((0, 3), np.float32), {}
    return _voxelise(items, voxel_m, table)


# -- config and the per-frame call ---------------------------------------------------------------

@dataclass(frozen=True)
class FusionConfig:
    # A 1.5 cm voxel grid first. The thesis merged all points, but 50-70k of them (a tall
    # subject, four cameras) make the k-NN filter 3-5x slower; 1.5 cm is below the 2 cm surface
    # tolerance and a third of the tracker's 5 cm cylinder radius (0.01: ~1.6x the points and
    # the time, the same scores).
    voxel_size_m: float = 0.015  # 0 = no voxel grid
    voxel_first: bool = True  # voxel grid before the outlier filter (cheaper) or after
    outlier_filter: bool = True
    outlier_k: int = 4  # pcdenoise NumNeighbors
    outlier_std_ratio: float = 1.0  # pcdenoise Threshold
    knn_cell_m: float = 0.0  # k-NN grid cell; 0 = auto (2.5 voxels, or 1.5 cm without a voxel grid)
    knn_max_search_m: float = 0.1

    @property
    def knn_cell(self) -> float:
        """The k-NN grid cell (m): ``knn_cell_m`` when set, else 2.5 voxels after a voxel grid that comes
        first, else 15 mm."""
        if self.knn_cell_m > 0:
            return self.knn_cell_m
        return 2.5 * self.voxel_size_m if self.voxel_size_m > 0 and self.voxel_first else 0.015

    @staticmethod
    def from_dict(d: Mapping[str, Any] | None, key: str = "fusion") -> "FusionConfig":
        """A :class:`FusionConfig` of the mapping ``d`` over the defaults.

        Raises:
            FusionError: not a mapping, an unknown key, or a value of the wrong type or out of range
                (the message starts with ``key.<field>``).
        """
        if d is not None and not isinstance(d, Mapping):
            raise FusionError(f"{key}: expected a mapping, got {d!r}")
        d = dict(d or {})
        names = {f for f in FusionConfig.__dataclass_fields__}
        for k in d:
            if k not in names:
                raise FusionError(f"{key}.{k}: unknown key; expected one of {', '.join(sorted(names))}")
        b = FusionConfig()
        vals: dict[str, Any] = {}
        for name in names:
            v = d.get(name, getattr(b, name))
            default = getattr(b, name)
            if isinstance(default, bool):
                if not isinstance(v, bool):
                    raise FusionError(f"{key}.{name}: expected true or false, got {v!r}")
            elif isinstance(default, int):
                if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                        or float(v) != int(v) or v < 1):
                    raise FusionError(f"{key}.{name}: expected an integer >= 1, got {v!r}")
                v = int(v)
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                    raise FusionError(f"{key}.{name}: expected a finite number >= 0, got {v!r}")
                v = float(v)
            vals[name] = v
        for name in ("knn_max_search_m",):
            if vals[name] <= 0:
                raise FusionError(f"{key}.{name}: expected a number > 0, got {vals[name]!r}")
        return FusionConfig(**vals)


@dataclass
class FusedCloud:
    points: np.ndarray  # (N, 3) float32, workcell frame
    n_merged: int  # points before the filters
    per_camera: dict = field(default_factory=dict)  # camera -> points contributed (before filters)


class CloudFusion:
    """Merge, filter and (optionally) voxelise the person clouds of one synced set."""

    def __init__(self, transforms: Mapping[str, np.ndarray], config: FusionConfig = FusionConfig()):
        if not isinstance(transforms, Mapping) or not transforms:
            raise FusionError("transforms must be a non-empty mapping camera -> 4x4")
        if len(transforms) > MAX_CAMERAS:
            raise FusionError(f"at most {MAX_CAMERAS} cameras, got {len(transforms)}")
        self.transforms = {k: check_transform(T, str(k)) for k, T in transforms.items()}
        self.config = config
        self._voxels = VoxelTable()
        self._rt = {k: (np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])) for k, T in self.transforms.items()}

    def fuse(self, clouds: Mapping[str, Any]) -> FusedCloud:
        """Fuse one set's clouds (camera -> (N, 3) camera-frame points, merged in the mapping's order) into
        the workcell frame: merge, outlier filter and voxel grid as configured.

        Raises:
            FusionError: a camera not configured, or more cameras than the merge holds.
        """
        for name in clouds:
            if name not in self.transforms:
                raise FusionError(f"{name}: not a configured camera ({', '.join(self.transforms)})")
        c = self.config
        if c.voxel_size_m > 0 and c.voxel_first:
            if len(clouds) > MAX_CAMERAS:
                raise FusionError(f"at most {MAX_CAMERAS} cameras can be merged, got {len(clouds)}")
            pts, counts = _merge_voxel_rt(clouds, self._rt, c.voxel_size_m, self._voxels)
        else:
            pts, counts = merge_clouds(clouds, self.transforms, return_counts=True)
        n = sum(counts.values())
        if c.outlier_filter:
            pts, _ = statistical_outlier_filter(pts, c.outlier_k, c.outlier_std_ratio, c.knn_cell,
                                                c.knn_max_search_m)
        if c.voxel_size_m > 0 and not c.voxel_first:
            pts = voxel_grid(pts, c.voxel_size_m)
        return FusedCloud(np.ascontiguousarray(pts, dtype=np.float32), n, counts)
