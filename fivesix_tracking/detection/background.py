"""Depth background subtraction for street clothes (thesis 3.2.1.2).

The model is a depth image of the empty scene: given, or learnt from the first ``n_frames``
frames as the per-pixel percentile (default the median) of the valid depths (0 where a pixel
never had depth). A pixel is foreground where ``background - frame > threshold`` (100 mm for the
near cameras, 50 mm for the far ones), or where the background has no depth but the frame has
depth nearer than ``new_depth_max_mm``. Then small groups are removed, the mask closed, and the
largest blobs kept (several: the person need not appear connected, thesis Fig. 3.20).

Not in the thesis: the model is updated where a frame sees further than it by ``reveal_mm``
(something in front when it was learnt has gone: the person walking in, the robot moving
away), and where it had no depth and the frame sees beyond ``new_depth_max_mm``; the thesis
assumed the first frame was empty, but the street-clothes sequences start with the person in
view of some cameras.
"""

from __future__ import annotations

import cv2
import numpy as np
from numba import njit

from .masks import close, erode, keep_components, open_
from .config import BackgroundConfig, DetectionError
from .region_growing import check_depth, grow_region


@njit(cache=True)
def _percentile_kernel(stack, q):
    n, H, W = stack.shape
    out = np.zeros((H, W), dtype=np.uint16)
    buf = np.empty(n, dtype=np.uint16)
    for y in range(H):
        for x in range(W):
            m = 0
            for i in range(n):
                d = stack[i, y, x]
                if d != 0:
                    buf[m] = d
                    m += 1
            if m == 0:
                continue
            s = np.sort(buf[:m])
            pos = q * (m - 1)
            lo = int(np.floor(pos))
            hi = min(lo + 1, m - 1)
            f = pos - lo
            out[y, x] = np.uint16(round(s[lo] * (1.0 - f) + s[hi] * f))
    return out


def percentile_background(frames: np.ndarray, percentile: float = 50.0) -> np.ndarray:
    """(H, W) uint16 per-pixel percentile of the nonzero depths of (N, H, W) uint16 frames."""
    st = np.asarray(frames)
    if st.ndim == 2:
        st = st[None]
    if st.ndim != 3 or st.dtype != np.uint16 or st.shape[0] == 0:
        raise DetectionError(f"background frames must be (N, H, W) uint16, got {st.dtype} {st.shape}")
    return _percentile_kernel(np.ascontiguousarray(st), float(percentile) / 100.0)


@njit(cache=True)
def _subtract_kernel(depth, bg, thr, new_max, limit, use_limit, dmin, out):
    H, W = depth.shape
    for y in range(H):
        for x in range(W):
            d = depth[y, x]
            if d == 0 or d < dmin:
                continue
            if use_limit and d >= limit[y, x]:
                continue
            b = bg[y, x]
            if b == 0:
                if d < new_max:
                    out[y, x] = 255
            elif np.float64(b) - np.float64(d) > thr:
                out[y, x] = 255


@njit(cache=True)
def _reveal_kernel(depth, bg, reveal, new_max):
    """Where a frame sees further than the model by ``reveal`` mm, something that stood in front
    when the model was made has gone: the model takes the frame's depth. Returns pixels updated."""
    H, W = depth.shape
    n = 0
    for y in range(H):
        for x in range(W):
            d = depth[y, x]
            if d == 0:
                continue
            b = bg[y, x]
            if (b != 0 and np.float64(d) - np.float64(b) > reveal) or (b == 0 and d >= new_max):
                bg[y, x] = d
                n += 1
    return n


def subtract(depth: np.ndarray, background: np.ndarray, threshold_mm: float, new_depth_max_mm: float,
             limit_mm: np.ndarray | None = None, min_depth_mm: int = 1) -> np.ndarray:
    """Raw foreground (uint8 0/255) of one frame against a background depth image."""
    depth = check_depth(depth)
    if background.shape != depth.shape or background.dtype != np.uint16:
        raise DetectionError(f"background is {background.dtype} {background.shape}, depth is uint16 {depth.shape}")
    out = np.zeros(depth.shape, dtype=np.uint8)
    if limit_mm is None:
        lim, use = np.zeros((1, 1), np.uint16), False
    else:
        lim, use = np.ascontiguousarray(limit_mm, dtype=np.uint16), True
    _subtract_kernel(depth, np.ascontiguousarray(background), float(threshold_mm), float(new_depth_max_mm),
                     lim, use, int(min_depth_mm), out)
    return out


def fill_holes(bg: np.ndarray, size: int, passes: int = 3) -> np.ndarray:
    """The background model with its small holes (no depth: dropouts on dark or grazing
    surfaces) filled by the farthest depth around them, so a frame's sparse returns there are
    not taken for something new in front. Large holes (out of range) stay empty."""
    if size <= 1:
        return bg.copy()
    out = bg.copy()
    k = np.ones((size, size), np.uint8)
    for _ in range(passes):
        holes = out == 0
        if not holes.any():
            break
        far = cv2.dilate(out, k)  # max filter
        out[holes] = far[holes]
    return out


def largest_blobs(mask: np.ndarray, cfg: BackgroundConfig) -> np.ndarray:
    """Keep up to ``max_blobs`` largest blobs of at least ``min_blob_px`` pixels and at least
    ``min_blob_ratio`` of the largest one."""
    return keep_components(mask, cfg.min_blob_px, cfg.max_blobs, min_ratio=cfg.min_blob_ratio)


class BackgroundModel:
    """The empty scene of one camera: learnt from the first frames, or given."""

    def __init__(self, cfg: BackgroundConfig = BackgroundConfig(), shape: tuple[int, int] | None = None):
        self.cfg = cfg
        self.shape = shape
        self._frames: list[np.ndarray] = []
        self.background: np.ndarray | None = None
        self.revealed = 0  # pixels the reveal update has changed so far

    @property
    def ready(self) -> bool:
        """Whether the background model is learnt (or set) and frames can be segmented."""
        return self.background is not None

    def set(self, empty_depth: np.ndarray) -> None:
        """Use a given depth image of the empty scene as the model."""
        d = check_depth(empty_depth, self.shape)
        self.shape = d.shape
        self.background = fill_holes(d, self.cfg.fill_holes_px)
        self._frames = []

    def add(self, depth: np.ndarray) -> bool:
        """Learn from one more frame (until ``n_frames``); returns whether the model is ready."""
        if self.ready:
            return True
        d = check_depth(depth, self.shape)
        self.shape = d.shape
        self._frames.append(d.copy())
        if len(self._frames) >= self.cfg.n_frames:
            bg = percentile_background(np.stack(self._frames), self.cfg.percentile)
            self.background = fill_holes(bg, self.cfg.fill_holes_px)
            self._frames = []
        return self.ready

    def reset(self) -> None:
        """Forget the model and the frames it was being learnt from."""
        self._frames = []
        self.background = None

    def foreground(self, depth: np.ndarray, threshold_mm: float | None = None, limit_mm: np.ndarray | None = None,
                   min_depth_mm: int = 1, with_raw: bool = False):
        """The cleaned foreground mask (uint8 0/255) of one frame; with ``with_raw`` also the
        pixels to take points from (foreground, connected in depth to the blobs' interiors)."""
        if not self.ready:
            raise DetectionError("background model is not ready: add() more frames or set() an empty scene")
        c = self.cfg
        depth = check_depth(depth, self.shape)
        thr = c.threshold_mm if threshold_mm is None else threshold_mm
        if c.reveal_mm > 0:
            self.revealed += int(_reveal_kernel(depth, self.background, float(c.reveal_mm), float(c.new_depth_max_mm)))
        raw = subtract(depth, self.background, thr, c.new_depth_max_mm, limit_mm, min_depth_mm)
        m = open_(raw, c.open_px)
        m = keep_components(m, c.min_group_px) if c.min_group_px > 1 else m
        m = close(m, c.close_px)
        m = largest_blobs(m, c)
        pts = cv2.bitwise_and(m, raw)
        if c.grow_bridge >= 0 and m.any():
            # not in the thesis: the blobs' interiors (eroded) grow over the raw foreground with
            # the thesis's depth step, so (1) dark hair's sparse returns, each "a small group",
            # are taken back (looking through up to grow_bridge pixels without depth) and (2) the
            # flying pixels along the silhouette, in front of the background but off the body,
            # are left out of the points
            seed = erode(pts, c.seed_erode_px)
            behind = cv2.bitwise_and(cv2.bitwise_not(raw), cv2.compare(depth, 0, cv2.CMP_GT))  # holes: bridged
            g = grow_region(depth, seed, behind, step_mm=c.grow_step_mm, neighbourhood=8,
                            bridge_holes=c.grow_bridge, max_iterations=depth.size)
            pts = cv2.bitwise_or(seed, g.grown)
            m = close(cv2.bitwise_or(m, g.grown), c.close_px)
        return (m, pts) if with_raw else m

