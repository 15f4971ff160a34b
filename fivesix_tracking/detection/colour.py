"""Colour seeds (thesis 3.2.1.1.1-2): blue gown, pink gloves, green drape.

One pass over the registered bgr8 image converts to HSV exactly as OpenCV's 8-bit
``COLOR_BGR2HSV`` does (hue 0..179) and thresholds the three colours at once; it also notes
which rows carry any colour (the registration leaves the top and bottom strips black). Then, per
colour, the thesis's morphology: remove groups of fewer than 10 pixels, close, remove groups of
fewer than 50, keep the largest blob (gown) or the two largest (gloves). The table only loses
its specks (an opening).

Two additions, used when the segmenter gives the depth (and the extrinsics): blobs are split
where the depth jumps (the gown seen in front of the blue cupboard would otherwise be one blob
with it; pieces of the gown cut off by an arm in front are kept with the largest), and only
blobs whose 3D centroid lies in the clinician's zone compete for "largest" (the cupboard can
look bigger than the gown from some cameras, against the thesis's assumption).

Black pixels (no colour: no depth, outside the colour view, occluded) are never any colour.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from .config import ColourConfig, DetectionError, HSVRange
from .masks import _paint_kept, bounding_rect, ellipse, grown_box, keep_components, on_roi, open_, union_box


# -- OpenCV's 8-bit BGR -> HSV, fused with the thresholds -----------------------------------------

_SHIFT = 12


def _div_tables() -> tuple[np.ndarray, np.ndarray]:
    i = np.arange(256, dtype=np.float64)
    with np.errstate(divide="ignore"):
        sdiv = np.where(i > 0, np.round((255 << _SHIFT) / np.maximum(i, 1)), 0).astype(np.int64)
        hdiv = np.where(i > 0, np.round((180 << _SHIFT) / (6.0 * np.maximum(i, 1))), 0).astype(np.int64)
    return sdiv, hdiv


_SDIV, _HDIV = _div_tables()


@njit(cache=True)
def _hsv_threshold_kernel(bgr, ranges, sdiv, hdiv, out, row_has_colour, bbox):
    """``ranges`` (K, 6) int64: h_lo, h_hi, s_lo, s_hi, v_lo, v_hi; ``out`` (K, H, W) uint8;
    ``bbox`` (K, 4) int64 gets each mask's x0, y0, x1, y1 (x1 < x0: empty).
    Most pixels (grey walls and floor) leave early, at the value or saturation test."""
    H, W, _ = bgr.shape
    K = ranges.shape[0]
    half = 1 << (_SHIFT - 1)
    smin = 255
    vmin_all = 255
    for k in range(K):
        smin = min(smin, ranges[k, 2])
        vmin_all = min(vmin_all, ranges[k, 4])
        bbox[k, 0] = W
        bbox[k, 1] = H
        bbox[k, 2] = -1
        bbox[k, 3] = -1
    first = np.full(K, -1, dtype=np.int64)  # per range the first and last x matched in the row
    last = np.full(K, -1, dtype=np.int64)
    for y in range(H):
        any_c = False
        for x in range(W):
            b = np.int64(bgr[y, x, 0])
            g = np.int64(bgr[y, x, 1])
            r = np.int64(bgr[y, x, 2])
            v = max(b, max(g, r))
            if v == 0:
                continue
            any_c = True
            if v < vmin_all:
                continue
            diff = v - min(b, min(g, r))
            s = (diff * sdiv[v] + half) >> _SHIFT
            if s < smin:
                continue
            if v == r:
                hh = g - b
            elif v == g:
                hh = b - r + 2 * diff
            else:
                hh = r - g + 4 * diff
            h = (hh * hdiv[diff] + half) >> _SHIFT
            if h < 0:
                h += 180
            for k in range(K):
                hlo = ranges[k, 0]
                hhi = ranges[k, 1]
                if hlo <= hhi:
                    okh = hlo <= h and h <= hhi
                else:
                    okh = h >= hlo or h <= hhi
                if okh and ranges[k, 2] <= s and s <= ranges[k, 3] and ranges[k, 4] <= v and v <= ranges[k, 5]:
                    out[k, y, x] = 255
                    if first[k] < 0:
                        first[k] = x
                    last[k] = x
        row_has_colour[y] = any_c
        for k in range(K):  # the row's matches into the boxes (min/max per pixel: a store-to-load chain)
            if first[k] >= 0:
                bbox[k, 0] = min(bbox[k, 0], first[k])
                bbox[k, 1] = min(bbox[k, 1], y)
                bbox[k, 2] = max(bbox[k, 2], last[k])
                bbox[k, 3] = max(bbox[k, 3], y)
                first[k] = -1


def hsv_masks(bgr: np.ndarray, ranges: list[HSVRange], with_bbox: bool = False):
    """(K, H, W) uint8 masks (255 inside) of the HSV boxes, and (H,) bool rows with any colour;
    with ``with_bbox`` also each mask's bounding box as cv2.boundingRect gives it (x, y, w, h)."""
    bgr = check_colour(bgr)
    H, W, _ = bgr.shape
    r = np.array([[x.h[0], x.h[1], x.s[0], x.s[1], x.v[0], x.v[1]] for x in ranges], dtype=np.int64).reshape(-1, 6)
    out = np.zeros((len(r), H, W), dtype=np.uint8)
    rows = np.zeros(H, dtype=np.bool_)
    bb = np.empty((len(r), 4), dtype=np.int64)
    _hsv_threshold_kernel(bgr, r, _SDIV, _HDIV, out, rows, bb)
    if not with_bbox:
        return out, rows
    boxes = [(0, 0, 0, 0) if b[2] < b[0] else (int(b[0]), int(b[1]), int(b[2] - b[0] + 1), int(b[3] - b[1] + 1))
             for b in bb]
    return out, rows, boxes


@njit(cache=True)
def _component_centroids(labels, n, depth, ox, oy, ru, rv):
    """Per component of ``labels`` (a sub-image whose pixel (0, 0) is (ox, oy) of ``depth``):
    area, and the sum of the camera-frame xyz (m) and count of its pixels with depth."""
    h, w = labels.shape
    H, W = depth.shape
    area = np.zeros(n, dtype=np.int64)
    cnt = np.zeros(n, dtype=np.int64)
    sums = np.zeros((n, 3), dtype=np.float64)
    for y in range(h):
        Y = y + oy
        # a run of one label along the row is summed in registers (from and back into its
        # entries: the same additions in the same order), not through memory pixel by pixel
        cur = 0
        a = 0
        c = 0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for x in range(w):
            lab = labels[y, x]
            if lab != cur:
                area[cur] = a
                cnt[cur] = c
                sums[cur, 0] = sx
                sums[cur, 1] = sy
                sums[cur, 2] = sz
                cur = lab
                a = area[cur]
                c = cnt[cur]
                sx = sums[cur, 0]
                sy = sums[cur, 1]
                sz = sums[cur, 2]
            if lab == 0:
                continue
            a += 1
            X = x + ox
            if Y < 0 or Y >= H or X < 0 or X >= W:
                continue
            d = depth[Y, X]
            if d == 0:
                continue
            z = d * 0.001
            sx += ru[X] * z
            sy += rv[Y] * z
            sz += z
            c += 1
        area[cur] = a
        cnt[cur] = c
        sums[cur, 0] = sx
        sums[cur, 1] = sy
        sums[cur, 2] = sz
    area[0] = 0  # (the background's entries were only carried along)
    cnt[0] = 0
    sums[0] = 0.0
    return area, cnt, sums


@dataclass
class SeedGate:
    """Accepts a colour blob only if the centroid of its 3D points lies in a workcell-frame box
    (not in the thesis: the blue cupboard can look bigger than the gown from some cameras)."""

    T_world_cam: np.ndarray  # 4x4
    zone: tuple  # ((x0, x1), (y0, y1), (z0, z1)) metres, workcell frame

    def accepts(self, centroid_cam: np.ndarray) -> bool:
        """Whether a blob's centroid (3,), camera frame in metres, lies in the clinician's zone of the
        workcell frame."""
        c = self.T_world_cam[:3, :3] @ centroid_cam + self.T_world_cam[:3, 3]
        (x0, x1), (y0, y1), (z0, z1) = self.zone
        return bool(x0 <= c[0] <= x1 and y0 <= c[1] <= y1 and z0 <= c[2] <= z1)


def select_blobs(labels: np.ndarray, n: int, depth: np.ndarray, origin: tuple[int, int], ru: np.ndarray,
                 rv: np.ndarray, min_area: int, n_largest: int, gate: SeedGate | None = None,
                 join_m: float = 0.0) -> np.ndarray:
    """Which components to keep: the ``n_largest`` largest with at least ``min_area`` pixels
    (that the gate accepts), plus, with ``join_m`` > 0, every other one of at least ``min_area``
    whose 3D centroid is within ``join_m`` of the largest's (a piece of the same gown cut off by
    an arm in front of it)."""
    area, cnt, sums = _component_centroids(labels, n, depth, origin[0], origin[1], ru, rv)
    keep = np.zeros(n, dtype=np.bool_)
    order = np.argsort(-area[1:], kind="stable") + 1  # largest first (ties: lower label first)
    cand = order[area[order] >= min_area].tolist()  # most components are specks below min_area
    cents = {i: sums[i] / cnt[i] for i in cand if cnt[i] > 0}
    ok = [i for i in cand if i in cents and (gate is None or gate.accepts(cents[i]))]
    if not ok:
        return keep
    chosen = ok[:n_largest] if n_largest >= 0 else ok
    keep[chosen] = True
    if join_m > 0:
        main = cents[chosen[0]]
        for i in ok:
            if not keep[i] and np.linalg.norm(cents[i] - main) <= join_m:
                keep[i] = True
    return keep


@njit(cache=True)
def _depth_cut(mask, depth, ox, oy, step):
    """The sub-image's depth (int32, one pixel of zero border; 0 off the image and outside the
    mask), the mask without its pixels that have no depth or a neighbour across a depth jump of
    ``step`` or more, and those left-out mask pixels (flat indices, raster order). A pixel's
    test is on the largest and the smallest nonzero depth of its 3x3 window (itself included),
    from separable row and column passes; the loops are branch-free (vectorised) but for the
    rare left-out pixels."""
    h, w = mask.shape
    H, W = depth.shape
    d = np.zeros((h + 2, w + 2), dtype=np.int32)
    ya, yb = max(0, -oy), min(h, H - oy)
    xa, xb = max(0, -ox), min(w, W - ox)
    for y in range(ya, yb):
        # row views indexed from 0 (offset indices keep numba's negative-index checks in the
        # loop, and the loop scalar)
        drow = d[y + 1, xa + 1:xb + 1]
        mrow = mask[y, xa:xb]
        dep = depth[y + oy, xa + ox:xb + ox]
        for j in range(xb - xa):
            drow[j] = np.int32(dep[j]) if mrow[j] != 0 else np.int32(0)
    cut = np.zeros((h, w), dtype=np.uint8)
    istep = np.int32(step)
    todo = np.empty(h * w, dtype=np.int32)  # mask pixels left out (few): reattached afterwards
    nt = 0
    rmax = np.empty((3, w), dtype=np.int32)  # per row of d (a ring of three) the max / nonzero min of x-1..x+1
    rmin = np.empty((3, w), dtype=np.int32)
    left = np.empty(w, dtype=np.uint8)
    for r in range(2):
        _row_max_min(d[r], rmax[r], rmin[r])
    for y in range(h):
        _row_max_min(d[y + 2], rmax[(y + 2) % 3], rmin[(y + 2) % 3])
        dy = d[y + 1]
        my = mask[y]
        cy = cut[y]
        for x in range(w):
            dv = dy[x + 1]
            hi = max(rmax[0, x], max(rmax[1, x], rmax[2, x]))
            lo = min(rmin[0, x], min(rmin[1, x], rmin[2, x]))
            bad = (dv == 0) | (hi - dv >= istep) | (dv - lo >= istep)
            inside = my[x] != 0
            cy[x] = np.uint8(255) if inside & ~bad else np.uint8(0)
            left[x] = np.uint8(1) if inside & bad else np.uint8(0)
        for x in range(w):
            if left[x] != 0:
                todo[nt] = y * w + x
                nt += 1
    return d, cut, todo[:nt]


_NO_DEPTH_MIN = np.int32(1 << 30)  # stands for "no depth" in a minimum


@njit(cache=True)
def _row_max_min(row, out_max, out_min):
    """Per x the max and the smallest nonzero value (``_NO_DEPTH_MIN`` if none) of
    row[x:x + 3] (``row`` has one more element on each side than the outputs)."""
    for x in range(out_max.shape[0]):
        a = row[x]
        b = row[x + 1]
        c = row[x + 2]
        out_max[x] = max(a, max(b, c))
        a = a if a != 0 else _NO_DEPTH_MIN
        b = b if b != 0 else _NO_DEPTH_MIN
        c = c if c != 0 else _NO_DEPTH_MIN
        out_min[x] = min(a, min(b, c))


@njit(cache=True)
def _reattach(todo, d, labels, step):
    """Mask pixels left out of the labelling (``todo``, flat indices) take a labelled
    neighbour's label: pixels with depth only across less than ``step``, pixels without depth
    from any neighbour (two sweeps)."""
    h, w = labels.shape
    istep = np.int32(step)
    for sweep in range(2):
        for t in range(todo.shape[0]):
            y = todo[t] // w
            x = todo[t] - y * w
            if labels[y, x] == 0:
                dv = d[y + 1, x + 1]  # d has a one-pixel border
                for ny in range(max(0, y - 1), min(h, y + 2)):
                    for nx in range(max(0, x - 1), min(w, x + 2)):
                        lab = labels[ny, nx]
                        if lab != 0 and labels[y, x] == 0:
                            dn = d[ny + 1, nx + 1]
                            if dv == 0 or (dn != 0 and abs(dn - dv) < istep):
                                labels[y, x] = lab


def depth_components(mask: np.ndarray, depth: np.ndarray, origin: tuple[int, int], step: float):
    """8-connected components of ``mask`` (a sub-image whose pixel (0, 0) is ``origin`` of
    ``depth``) that do not cross depth jumps of ``step`` mm or more. Returns (labels int32, n)
    as cv2.connectedComponents (0 = background). Pixels along a jump, and pixels without
    depth, join a neighbouring component afterwards (never joining two)."""
    d, cut, todo = _depth_cut(mask, depth, origin[0], origin[1], float(step))
    n, labels = cv2.connectedComponents(cut, connectivity=8, ltype=cv2.CV_32S)
    _reattach(todo, d, labels, float(step))
    return labels, n


def clean(mask: np.ndarray, min_group: int, close_size: int, min_blob: int, n_largest: int,
          depth: np.ndarray | None = None, split_mm: float = 0.0, rays: tuple | None = None,
          gate: SeedGate | None = None, join_m: float = 0.0,
          bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """The thesis's cleaning: drop groups < min_group, close, drop < min_blob, keep n_largest.

    With ``depth`` (and the intrinsics' ``rays``) the blobs of the last two steps are split where
    the depth jumps by ``split_mm`` or more (the gown seen in front of the blue cupboard is not one
    blob with it), pieces within ``join_m`` of the largest are kept with it, and with a ``gate``
    only the blobs it accepts compete. Without depth: the thesis's steps exactly."""
    if n_largest == 0:
        return np.zeros_like(mask)
    use_depth = depth is not None and rays is not None

    def fn(m, origin):
        if min_group > 1:
            m = keep_components(m, min_group)
        if close_size > 1:
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, ellipse(close_size))
        if not use_depth:
            return keep_components(m, min_blob, n_largest)
        out = np.zeros(m.shape, dtype=np.uint8)
        # the blobs' steps on their own bounding box: without the specks the colour's box held,
        # often a third smaller (the same labels: raster order is kept, and outside it there is
        # neither mask nor label)
        x, y, w, h = cv2.boundingRect(m)
        if w == 0:
            return out
        blobs = np.ascontiguousarray(m[y:y + h, x:x + w])
        at = (origin[0] + x, origin[1] + y)
        if split_mm > 0:
            labels, n = depth_components(blobs, depth, at, split_mm)
        else:
            n, labels = cv2.connectedComponents(blobs, connectivity=8, ltype=cv2.CV_32S)
        if n > 1:
            keep = select_blobs(labels, n, depth, at, rays[0], rays[1], min_blob, n_largest, gate, join_m)
            kept = np.zeros((h, w), dtype=np.uint8)
            _paint_kept(labels, keep, kept)
            out[y:y + h, x:x + w] = kept
        return out

    return on_roi(mask, close_size // 2 + 1, fn, bbox, with_origin=True)


# -- the colour step -----------------------------------------------------------------------------

@dataclass
class ColourSeeds:
    seed: np.ndarray  # (H, W) uint8 0/255: gown blob | glove blobs
    table: np.ndarray  # (H, W) uint8 0/255: the green drape (not dilated)
    gown: np.ndarray
    gloves: np.ndarray
    coloured_rows: tuple[int, int]  # first and one-past-last row with any colour (0, 0 = none)
    # the bounding boxes (x, y, w, h) of ``seed`` and ``table``, as cv2.boundingRect (None: unknown)
    seed_window: tuple[int, int, int, int] | None = None
    table_window: tuple[int, int, int, int] | None = None

    @property
    def has_colour(self) -> bool:
        """Whether any row of the colour image carries colour (an all-black image has none)."""
        return self.coloured_rows[1] > self.coloured_rows[0]


def check_colour(colour: np.ndarray, shape: tuple[int, int] | None = None) -> np.ndarray:
    """The colour image as a contiguous (H, W, 3) uint8 bgr8 array.

    Raises:
        DetectionError: not (H, W, 3), not uint8, or not of ``shape`` (H, W) when given.
    """
    if not isinstance(colour, np.ndarray) or colour.ndim != 3 or colour.shape[2] != 3:
        raise DetectionError(f"colour must be an (H, W, 3) bgr8 array, got "
                             f"{getattr(colour, 'shape', type(colour).__name__)}")
    if colour.dtype != np.uint8:
        raise DetectionError(f"colour must be uint8 (bgr8), got {colour.dtype}")
    if shape is not None and colour.shape[:2] != tuple(shape):
        raise DetectionError(f"colour is {colour.shape[1]}x{colour.shape[0]}, expected {shape[1]}x{shape[0]} "
                             "(registered to the depth grid)")
    return np.ascontiguousarray(colour)


@njit(cache=True)
def _first_last_coloured(bgr):
    """The first and one-past-last row of ``bgr`` with a pixel that is not black (0, 0: none),
    scanning from the top and from the bottom (the black strips are a few rows)."""
    H, W, _ = bgr.shape
    r0 = -1
    for y in range(H):
        for x in range(W):
            if bgr[y, x, 0] != 0 or bgr[y, x, 1] != 0 or bgr[y, x, 2] != 0:
                r0 = y
                break
        if r0 >= 0:
            break
    if r0 < 0:
        return 0, 0
    for y in range(H - 1, r0 - 1, -1):
        for x in range(W):
            if bgr[y, x, 0] != 0 or bgr[y, x, 1] != 0 or bgr[y, x, 2] != 0:
                return r0, y + 1
    return r0, r0 + 1


def image_coloured_span(bgr: np.ndarray) -> tuple[int, int]:
    """The rows [first, last + 1) of a bgr8 image with any colour, (0, 0) for none: what
    :func:`hsv_masks`'s rows give to :func:`coloured_row_span`, without the pass over the image."""
    r0, r1 = _first_last_coloured(check_colour(bgr))
    return int(r0), int(r1)


def coloured_row_span(rows: np.ndarray) -> tuple[int, int]:
    """The rows [first, last + 1) flagged in ``rows`` (bool per image row), (0, 0) for none."""
    idx = np.flatnonzero(rows)
    if idx.size == 0:
        return (0, 0)
    return (int(idx[0]), int(idx[-1]) + 1)


def colour_seeds(colour: np.ndarray, cfg: ColourConfig = ColourConfig(), depth: np.ndarray | None = None,
                 rays: tuple | None = None, gate: SeedGate | None = None,
                 span: tuple[int, int] | None = None) -> ColourSeeds:
    """Seed mask (gown blob + glove blobs) and table mask of one registered bgr8 image.

    With ``depth`` and ``rays`` (points._rays of the intrinsics), blobs are split at depth jumps
    of ``cfg.split_depth_mm`` and gown pieces within ``cfg.gown_join_m`` of the largest kept; with
    a ``gate`` (extrinsics + ``cfg.seed_zone``) only blobs whose 3D centroid is inside the zone
    compete for "largest". ``span``: the rows with colour, if the caller knows them (a window of
    the image: the whole image's span in the window's rows)."""
    masks, rows, boxes = hsv_masks(colour, [cfg.gown, cfg.glove, cfg.table], with_bbox=True)
    span = coloured_row_span(rows) if span is None else span
    if span[1] <= span[0]:
        z = np.zeros(masks.shape[1:], dtype=np.uint8)
        return ColourSeeds(z, z.copy(), z.copy(), z.copy(), span)
    sp = cfg.split_depth_mm
    gown = clean(masks[0], cfg.min_group_px, cfg.close_px, cfg.min_blob_px, cfg.gown_blobs, depth, sp, rays, gate,
                 cfg.gown_join_m, bbox=boxes[0])
    gloves = clean(masks[1], cfg.min_group_px, cfg.close_px, cfg.min_blob_px, cfg.glove_blobs, depth, sp, rays, gate,
                   bbox=boxes[1])
    table = masks[2]
    if cfg.table_open_px > 1:
        table = open_(table, cfg.table_open_px, boxes[2])
    if cfg.table_min_group_px > 1:
        table = keep_components(table, cfg.table_min_group_px)
    # the exact boxes, looked for where they can be: clean's output lies in its ROI (the colour's
    # box grown by the closing's pad), the table inside its colour's box (a box larger than the
    # exact one would only make the steps on it slower)
    pad = cfg.close_px // 2 + 1
    seed = cv2.bitwise_or(gown, gloves)
    rois = union_box(grown_box(boxes[0], pad, seed.shape), grown_box(boxes[1], pad, seed.shape))
    seed_window = bounding_rect(seed, rois)
    return ColourSeeds(seed, table, gown, gloves, span, seed_window, bounding_rect(table, boxes[2]))
