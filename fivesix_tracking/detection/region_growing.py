"""Region growing on depth from colour seeds (thesis 3.2.1.1.3, Algorithm 1).

:func:`grow_region` is Algorithm 1 as a numba kernel: the seeds are the perimeter pixels of the
seed mask (4-connected: a mask pixel with a 4-neighbour outside the mask or off the image), in
row-major order; every mask pixel starts visited; a FIFO of seeds is processed, each one
comparing its depth with its unvisited neighbours (4- or 8-neighbourhood at distance
``adjacency``, thesis Fig. 3.17) and taking those with ``|d(seed) - d(neighbour)| < step`` as new
seeds. Pixels with no depth (0), excluded pixels (the dilated table, the uncoloured strips) and
pixels at or beyond ``limit`` (the floor, optional) are as the thesis's zeroed depth map: never
grown into, and as seeds they grow nothing. At most ``max_iterations`` seeds are processed.

Not in the thesis, all optional: ``bridge_holes`` > 0 lets a seed look through that many
neighbours without depth along each direction (dark hair returns depth only here and there);
a :class:`Zone` (workcell box) excludes pixels whose 3D point lies outside it (the robot's
reach); ``flying_mm`` > 0: a grown pixel whose depth lies more than that inside the range of its
8 neighbours' depths (some nearer, some farther: a mixed "flying" pixel on a depth edge, which a
ToF camera returns between a limb and the wall behind it) grows nothing, so a chain of them
(steps under ``step`` from the arm to a wall 0.3 m behind it) is not a bridge onto the wall.
With all three off, this is Algorithm 1 exactly.

:func:`reference_grow_region` is the same algorithm in plain Python, for the tests.

:func:`grow_from_colour` is the whole person step: erode the colour mask (so every seed is on the
person despite the colour/depth lag), dilate the table mask (:func:`table_exclusion`: not onto
what is in front of the table, and not green pixels above the table's top), remove the strips
without colour, grow, add the grown pixels to the eroded colour mask, close. The points come from
the mask before the closing (the closing fills gaps between limbs with the background behind).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from .colour import ColourSeeds
from .config import DetectionError, GrowingConfig
from .masks import bounding_rect, close, dilate, erode, grown_box


def neighbour_offsets(neighbourhood: int = 8, adjacency: int = 1) -> np.ndarray:
    """(K, 2) int64 (dv, du) offsets of the 4- or 8-neighbourhood at distance ``adjacency``."""
    if neighbourhood == 4:
        base = [(-1, 0), (0, -1), (0, 1), (1, 0)]
    elif neighbourhood == 8:
        base = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
    else:
        raise DetectionError(f"neighbourhood must be 4 or 8, got {neighbourhood!r}")
    if int(adjacency) < 1:
        raise DetectionError(f"adjacency must be >= 1, got {adjacency!r}")
    return np.array(base, dtype=np.int64) * int(adjacency)


@njit(cache=True)
def _in_zone(zrays, zorg, zbox, y, x, d):
    f = d * 0.001
    px = zorg[0] + f * zrays[y, x, 0]
    py = zorg[1] + f * zrays[y, x, 1]
    pz = zorg[2] + f * zrays[y, x, 2]
    return zbox[0] <= px <= zbox[1] and zbox[2] <= py <= zbox[3] and zbox[4] <= pz <= zbox[5]


@njit(cache=True)
def _is_flying(depth, y, x, d, margin):
    """Whether pixel (y, x) of depth ``d`` has a valid 8-neighbour nearer than ``d - margin``
    and one farther than ``d + margin``."""
    H, W = depth.shape
    lo = False
    hi = False
    for yy in range(max(y - 1, 0), min(y + 2, H)):
        for xx in range(max(x - 1, 0), min(x + 2, W)):
            v = np.int64(depth[yy, xx])
            if v == 0:
                continue
            if v < d - margin:
                lo = True
            elif v > d + margin:
                hi = True
    return lo and hi


@njit(cache=True)
def _grow_kernel(depth, seed, exclude, limit, use_limit, step, offs, max_iter, bridge, y0, y1, x0, x1, grown,
                 zrays, zorg, zbox, use_zone, flying):
    """Algorithm 1. Seeds are looked for in rows y0:y1, columns x0:x1 (their bounding box).
    ``bridge``: a neighbour without depth is looked through, up to this many more steps along
    its direction (0 = the thesis). Returns (iterations, saturated, bounding box of the grown
    pixels as y0, y1, x0, x1)."""
    H, W = depth.shape
    # visited or excluded: a neighbour that is either ends the look the same way, so one array
    # (one load per look) holds both
    closed = exclude.copy()
    queue = np.empty(H * W, dtype=np.int32)
    tail = 0
    for y in range(y0, y1):
        for x in range(x0, x1):
            if seed[y, x] == 0:
                continue
            closed[y, x] = 1
            if (y == 0 or x == 0 or y == H - 1 or x == W - 1 or seed[y - 1, x] == 0 or seed[y + 1, x] == 0
                    or seed[y, x - 1] == 0 or seed[y, x + 1] == 0):
                queue[tail] = y * W + x
                tail += 1
    n_seeds = tail  # the pixels queued later passed the tests below when they were grown into
    head = 0
    it = 0
    K = offs.shape[0]
    gy0, gy1, gx0, gx1 = H, 0, W, 0
    saturated = False
    while head < tail:
        if it >= max_iter:
            saturated = True
            break
        p = queue[head]
        head += 1
        it += 1
        y = p // W
        x = p - y * W
        ds = np.int64(depth[y, x])
        if head <= n_seeds and (ds == 0 or exclude[y, x] != 0 or (use_limit and ds >= limit[y, x])
                                or (use_zone and not _in_zone(zrays, zorg, zbox, y, x, ds))):
            continue
        if flying > 0 and head > n_seeds and _is_flying(depth, y, x, ds, flying):
            continue  # a grown mixed pixel on a depth edge: it stays, but grows nothing
        for k in range(K):
            ny = y
            nx = x
            dn = 0
            for _ in range(bridge + 1):  # through holes (no depth), up to ``bridge`` of them
                ny += offs[k, 0]
                nx += offs[k, 1]
                if ny < 0 or ny >= H or nx < 0 or nx >= W or closed[ny, nx] != 0:
                    dn = -1
                    break
                dn = np.int64(depth[ny, nx])
                if dn != 0:
                    break
            if dn <= 0 or (use_limit and dn >= limit[ny, nx]):
                continue
            if use_zone and not _in_zone(zrays, zorg, zbox, ny, nx, dn):
                continue
            if abs(ds - dn) < step:
                closed[ny, nx] = 1
                grown[ny, nx] = 255
                queue[tail] = ny * W + nx
                tail += 1
                gy0 = min(gy0, ny)
                gy1 = max(gy1, ny + 1)
                gx0 = min(gx0, nx)
                gx1 = max(gx1, nx + 1)
    return it, saturated, gy0, gy1, gx0, gx1


_NO_RAYS = np.zeros((1, 1, 3), np.float32)


@dataclass(frozen=True)
class Zone:
    """A workcell-frame box for the grow: per pixel the ray (workcell frame, z = 1 in the camera
    frame) and the camera position, so a pixel's point is ``origin + depth_m * rays[v, u]``."""

    rays: np.ndarray  # (H, W, 3) float32
    origin: np.ndarray  # (3,) float64
    bounds: np.ndarray  # (6,) float64: x0, x1, y0, y1, z0, z1

    @staticmethod
    def make(intr, T_world_cam: np.ndarray, box) -> "Zone":
        """The zone ``box`` ((xmin, xmax), (ymin, ymax), (zmin, zmax), workcell frame, m) as seen by one
        camera: each pixel's ray in the workcell frame and the camera's origin, so a pixel's depth tells
        whether its point is inside."""
        T = np.asarray(T_world_cam, dtype=np.float64)
        d = intr.ray_directions()  # (H, W, 3) camera frame, z = 1
        rays = np.ascontiguousarray((d @ T[:3, :3].T).astype(np.float32))
        (x0, x1), (y0, y1), (z0, z1) = box
        return Zone(rays, np.ascontiguousarray(T[:3, 3]), np.array([x0, x1, y0, y1, z0, z1], dtype=np.float64))

    def contains(self, depth: np.ndarray, rows: slice = slice(None), cols: slice = slice(None)) -> np.ndarray:
        """Boolean (H, W) (or of the ``rows``/``cols`` window): pixels with depth whose point is
        inside the box."""
        depth = depth[rows, cols]
        p = self.origin + (depth.astype(np.float64) * 0.001)[..., None] * self.rays[rows, cols]
        b = self.bounds
        return ((depth > 0) & (p[..., 0] >= b[0]) & (p[..., 0] <= b[1]) & (p[..., 1] >= b[2]) & (p[..., 1] <= b[3])
                & (p[..., 2] >= b[4]) & (p[..., 2] <= b[5]))


@dataclass
class GrowResult:
    grown: np.ndarray  # (H, W) uint8 0/255: the pixels added (not the seed mask itself)
    iterations: int  # seeds processed
    saturated: bool  # stopped by max_iterations with seeds left
    bbox: tuple[int, int, int, int] = (0, 0, 0, 0)  # x, y, w, h of seeds + grown pixels (cv2 order)


def check_depth(depth: np.ndarray, shape: tuple[int, int] | None = None) -> np.ndarray:
    """The depth image as a contiguous (H, W) uint16 array (mm).

    Raises:
        DetectionError: not 2-D, not uint16, or not of ``shape`` (H, W) when given.
    """
    if not isinstance(depth, np.ndarray) or depth.ndim != 2:
        raise DetectionError(f"depth must be an (H, W) uint16 array (mm), got "
                             f"{getattr(depth, 'shape', type(depth).__name__)}")
    if depth.dtype != np.uint16:
        raise DetectionError(f"depth must be uint16 millimetres (16UC1), got {depth.dtype}")
    if shape is not None and depth.shape != tuple(shape):
        raise DetectionError(f"depth is {depth.shape[1]}x{depth.shape[0]}, expected {shape[1]}x{shape[0]}")
    return np.ascontiguousarray(depth)


def _mask_u8(name: str, m: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if m is None:
        return np.zeros(shape, dtype=np.uint8)
    m = np.asarray(m)
    if m.shape != shape:
        raise DetectionError(f"{name} is {m.shape}, expected the depth image's {shape}")
    if m.dtype != np.uint8:
        m = m.astype(bool).astype(np.uint8)
    return np.ascontiguousarray(m)


def grow_region(depth: np.ndarray, seed_mask: np.ndarray, exclude: np.ndarray | None = None, *,
                step_mm: float = 100.0, neighbourhood: int = 8, adjacency: int = 1,
                max_iterations: int = 1_000_000, limit_mm: np.ndarray | None = None,
                bridge_holes: int = 0, zone: "Zone | None" = None,
                seed_bbox: tuple[int, int, int, int] | None = None, flying_mm: float = 0.0) -> GrowResult:
    """Algorithm 1 (see the module docstring). ``seed_mask``/``exclude``: (H, W) nonzero = set;
    ``limit_mm``: (H, W) uint16, pixels with depth >= limit are excluded (0 there = excluded);
    ``bridge_holes``: look through up to this many pixels without depth (0 = the thesis);
    ``zone``: pixels whose 3D point is outside this workcell box are excluded;
    ``seed_bbox``: the seed mask's exact bounding box (x, y, w, h), if the caller knows it;
    ``flying_mm``: grown flying pixels grow nothing (0 = the thesis; see the module docstring)."""
    depth = check_depth(depth)
    shape = depth.shape
    seed = _mask_u8("seed_mask", seed_mask, shape)
    excl = _mask_u8("exclude", exclude, shape)
    offs = neighbour_offsets(neighbourhood, adjacency)
    if limit_mm is None:
        lim, use = np.zeros((1, 1), dtype=np.uint16), False
    else:
        lim = np.asarray(limit_mm)
        if lim.shape != shape or lim.dtype != np.uint16:
            raise DetectionError(f"limit_mm must be uint16 {shape}, got {lim.dtype} {lim.shape}")
        lim, use = np.ascontiguousarray(lim), True
    if not np.isfinite(step_mm) or step_mm <= 0:
        raise DetectionError(f"step_mm must be a positive number, got {step_mm!r}")
    if not np.isfinite(flying_mm) or flying_mm < 0:
        raise DetectionError(f"flying_mm must be a number >= 0, got {flying_mm!r}")
    grown = np.zeros(shape, dtype=np.uint8)
    sx, sy, sw, sh = cv2.boundingRect(seed) if seed_bbox is None else seed_bbox
    if max_iterations < 1 or sw == 0:
        return GrowResult(grown, 0, bool(sw > 0 and max_iterations < 1), (sx, sy, sw, sh))
    if int(bridge_holes) < 0:
        raise DetectionError(f"bridge_holes must be >= 0, got {bridge_holes!r}")
    if zone is None:
        zr, zo, zb, use_zone = _NO_RAYS, np.zeros(3), np.zeros(6), False
    else:
        if zone.rays.shape[:2] != shape:
            raise DetectionError(f"zone rays are {zone.rays.shape[:2]}, depth is {shape}")
        zr, zo, zb, use_zone = zone.rays, zone.origin, zone.bounds, True
    it, sat, gy0, gy1, gx0, gx1 = _grow_kernel(depth, seed, excl, lim, use, float(step_mm), offs, int(max_iterations),
                                               int(bridge_holes), sy, sy + sh, sx, sx + sw, grown, zr, zo, zb, use_zone,
                                               float(flying_mm))
    x0, y0 = min(sx, gx0), min(sy, gy0)
    x1, y1 = max(sx + sw, gx1), max(sy + sh, gy1)
    return GrowResult(grown, int(it), bool(sat), (x0, y0, x1 - x0, y1 - y0))


def reference_grow_region(depth, seed_mask, exclude=None, *, step_mm=100.0, neighbourhood=8, adjacency=1,
                          max_iterations=1_000_000, limit_mm=None, bridge_holes=0, zone=None,
                          flying_mm=0.0) -> GrowResult:
    """Algorithm 1 literally, in Python (slow; for the tests). Same semantics as grow_region."""
    depth = np.asarray(depth)
    H, W = depth.shape
    seed = np.asarray(seed_mask).astype(bool)
    excl = np.zeros((H, W), bool) if exclude is None else np.asarray(exclude).astype(bool)
    dm = depth.astype(np.int64).copy()  # the thesis's depth map with the undesired points removed
    blocked = excl.copy()  # removed points: not looked through by the hole bridging
    blocked_lim = np.zeros((H, W), bool)  # removed points that have depth: they end a look
    if limit_mm is not None:
        blocked_lim |= (depth >= np.asarray(limit_mm)) & (depth > 0)
    if zone is not None:
        blocked_lim |= (depth > 0) & ~zone.contains(depth)
    dm[blocked_lim] = 0
    dm[excl] = 0
    pad = np.pad(seed, 1, constant_values=False)
    interior = pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    perimeter = seed & ~interior
    seeds = deque((int(y), int(x)) for y, x in zip(*np.nonzero(perimeter)))
    visited = {(int(y), int(x)) for y, x in zip(*np.nonzero(seed))}
    new_mask = np.zeros((H, W), np.uint8)
    offs = [tuple(int(a) for a in o) for o in neighbour_offsets(neighbourhood, adjacency)]
    it = 0
    while seeds:
        if it >= max_iterations:
            return GrowResult(new_mask, it, True)
        cy, cx = seeds.popleft()
        it += 1
        ds = dm[cy, cx]
        if ds == 0:
            continue
        if flying_mm > 0 and new_mask[cy, cx]:  # a grown pixel between nearer and farther neighbours
            nb = depth[max(cy - 1, 0):cy + 2, max(cx - 1, 0):cx + 2].astype(np.int64)
            nb = nb[nb != 0]
            if np.any(nb < int(depth[cy, cx]) - flying_mm) and np.any(nb > int(depth[cy, cx]) + flying_mm):
                continue
        neighbours = []
        for dy, dx in offs:
            n = (cy, cx)
            for _ in range(bridge_holes + 1):
                n = (n[0] + dy, n[1] + dx)
                if not (0 <= n[0] < H and 0 <= n[1] < W) or n in visited or blocked[n]:
                    n = None
                    break
                if depth[n] != 0:  # a pixel with depth (kept or beyond the limit) ends the look
                    break
            if n is not None and depth[n] != 0 and not blocked_lim[n]:
                neighbours.append(n)
        for n in neighbours:
            if n in visited:
                continue
            dn = dm[n]
            if dn != 0 and abs(ds - dn) < step_mm:
                new_mask[n] = 255
                visited.add(n)
                seeds.append(n)
    return GrowResult(new_mask, it, False)


# -- the person step -----------------------------------------------------------------------------

@dataclass
class PersonGrow:
    mask: np.ndarray  # (H, W) uint8 0/255 final person mask (closed, thesis Fig. 3.15)
    points_mask: np.ndarray  # the pixels the points come from: seeds + grown, before the closing
    seed: np.ndarray  # the eroded colour seed mask the grow started from
    exclude: np.ndarray  # what the grow could not enter (dilated table, strips)
    result: GrowResult


def strip_exclusion(shape: tuple[int, int], coloured_rows: tuple[int, int]) -> np.ndarray:
    """uint8 mask of the rows above the first and below the last row with colour."""
    m = np.zeros(shape, dtype=np.uint8)
    r0, r1 = coloured_rows
    if r1 <= r0:
        m[:] = 1
        return m
    m[:r0] = 1
    m[r1:] = 1
    return m


def table_exclusion(table: np.ndarray, depth: np.ndarray, dilate_px: int, front_mm: float = 0.0,
                    above_mm: np.ndarray | None = None,
                    bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """The table mask dilated by ``dilate_px`` (thesis: against trailing table pixels of the
    colour/depth lag). Not in the thesis: with ``front_mm`` > 0 the dilation does not cover
    pixels more than ``front_mm`` in front of the nearest table pixel around them (an arm
    reaching over the table keeps its rim); with ``above_mm`` (per pixel the depth nearer than
    which the point is above the table's top, points.floor_limit_mm) green pixels above the
    table are not table (an arm that moved between the colour and the depth capture shows the
    drape's colour). ``bbox``: the table's bounding box if known (ColourSeeds.table_window), or
    any box holding all its pixels (the same result, slower the larger it is)."""
    H, W = table.shape
    x, y, w, h = cv2.boundingRect(table) if bbox is None else bbox
    out = np.zeros((H, W), dtype=np.uint8)
    if w == 0:
        return out
    # everything happens in the table's bounding box grown by the dilation: nothing reaches further
    pad = max(int(dilate_px), 1)
    x0, y0, x1, y1 = max(0, x - pad), max(0, y - pad), min(W, x + w + pad), min(H, y + h + pad)
    above = above_mm[y0:y1, x0:x1] if above_mm is not None else None
    out[y0:y1, x0:x1] = _table_exclusion_window(table[y0:y1, x0:x1], depth[y0:y1, x0:x1], dilate_px, front_mm,
                                                above)
    return out


def _table_exclusion_window(table, depth, dilate_px, front_mm, above_mm):
    """:func:`table_exclusion` on a window (also its reference on the whole image)."""
    table = np.ascontiguousarray(table).copy()
    depth = np.ascontiguousarray(depth)
    above = np.ascontiguousarray(above_mm) if above_mm is not None else _NO_LIMIT
    tdepth = _table_depth(table, depth, above, above_mm is not None)
    ex = dilate(table, dilate_px, square=True)
    if front_mm <= 0 or dilate_px <= 1:
        return ex
    nearest_table = cv2.erode(tdepth, np.ones((dilate_px, dilate_px), np.uint8))  # local min depth
    _release_in_front(ex, table, depth, nearest_table, int(front_mm))
    return ex


_NO_LIMIT = np.zeros((1, 1), np.uint16)


@njit(cache=True)
def _table_depth(table, depth, above, use_above):
    """Drops (in place) the table pixels above the table's top (depth < above), and returns
    the depth of the remaining table pixels (65535 elsewhere)."""
    H, W = table.shape
    out = np.full((H, W), 65535, dtype=np.uint16)
    for y in range(H):
        for x in range(W):
            if table[y, x] != 0:
                d = depth[y, x]
                if d != 0:
                    if use_above and d < above[y, x]:
                        table[y, x] = 0
                    else:
                        out[y, x] = d
    return out


@njit(cache=True)
def _release_in_front(ex, table, depth, nearest, front):
    H, W = ex.shape
    for y in range(H):
        for x in range(W):
            if ex[y, x] != 0 and table[y, x] == 0:
                d = np.int64(depth[y, x])
                if d != 0 and d < np.int64(nearest[y, x]) - front:
                    ex[y, x] = 0


@njit(cache=True)
def _clear_where(ex, a, b, window):
    """a[ex != 0] = 0 and b[ex != 0] = 0 (uint8 images) inside ``window`` (x, y, w, h), which
    holds all of their nonzero pixels: two cv2.bitwise_and with the inverted ``ex`` in one pass
    over the window instead of three over the image."""
    x0, y0, w, h = window
    for y in range(y0, y0 + h):
        for x in range(x0, x0 + w):
            if ex[y, x] != 0:
                a[y, x] = 0
                b[y, x] = 0


def grow_from_colour(depth: np.ndarray, seeds: ColourSeeds, cfg: GrowingConfig = GrowingConfig(),
                     limit_mm: np.ndarray | None = None, exclude: np.ndarray | None = None,
                     table_excl: np.ndarray | None = None) -> PersonGrow:
    """The person mask of one frame from its colour seeds (thesis 3.2.1.1.3).

    ``limit_mm``: the floor exclusion (points.floor_limit_mm); ``exclude``: more pixels the grow
    may not enter (the robot); ``table_excl``: the dilated table mask (table_exclusion), if made."""
    depth = check_depth(depth)
    shape = depth.shape
    if seeds.seed.shape != shape:
        raise DetectionError(f"colour seeds are {seeds.seed.shape}, depth is {shape}")
    win = seeds.seed_window  # the colour seeds' bounding box; the eroded seeds lie inside it
    seed = erode(seeds.seed, cfg.seed_erode_px, win)
    excl = (table_exclusion(seeds.table, depth, cfg.table_dilate_px, cfg.table_front_mm) if table_excl is None
            else table_excl)
    ex = None
    if exclude is not None:
        ex = np.asarray(exclude)
        if ex.shape != shape:
            raise DetectionError(f"exclude is {ex.shape}, expected the depth image's {shape}")
        ex = cv2.compare(ex if ex.dtype == np.uint8 else (ex != 0).astype(np.uint8), 0, cv2.CMP_NE)
        excl = cv2.bitwise_or(excl, ex)
    if cfg.remove_uncoloured_rows:
        r0, r1 = seeds.coloured_rows
        excl = excl.copy() if excl is table_excl else excl
        excl[:r0] = 255
        excl[max(r1, r0):] = 255
    res = grow_region(depth, seed, excl, step_mm=cfg.depth_step_mm, neighbourhood=cfg.neighbourhood,
                      adjacency=cfg.adjacency, max_iterations=cfg.max_iterations, limit_mm=limit_mm,
                      bridge_holes=cfg.bridge_holes, seed_bbox=None if win is None else bounding_rect(seed, win),
                      flying_mm=cfg.flying_margin_mm)
    pre = cv2.bitwise_or(seed, res.grown)
    mask = close(pre, cfg.close_px, res.bbox)
    if ex is not None:  # both are fresh arrays, zero outside the closing's ROI
        _clear_where(ex, mask, pre, grown_box(res.bbox, cfg.close_px // 2 + 1, shape))
    # the closing fills gaps between body parts for the 2D mask; the pixels it adds that have
    # depth mostly see the background through the gap, so the points come from before it
    return PersonGrow(mask, pre if cfg.points_before_close else mask, seed, excl, res)

