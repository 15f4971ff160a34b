"""Mask -> 3D points (thesis 3.2.2), and the points far from the person removed.

Points come either from the depth image through the camera intrinsics (camera_info), or from an
organised (H, W, 3) cloud (``/kinect2_k/sd/points``). Pixels without depth (0, NaN) are dropped.
Then, optionally, points outside a workcell-frame box (needs the camera's extrinsics) and points
further than a distance from the cloud's robust centre (the per-axis median) are removed.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numba import njit

from ..camera import Intrinsics
from .config import DetectionError, PointsConfig


@lru_cache(maxsize=16)
def _rays(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(W,) x/z factors and (H,) y/z factors of the pixel centres, float32."""
    u = ((np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx).astype(np.float32)
    v = ((np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy).astype(np.float32)
    u.setflags(write=False)
    v.setflags(write=False)
    return u, v


@njit(cache=True)
def _deproject_mask(mask, depth, ru, rv, dmin, dmax, y0, y1, x0, x1, R, t, b, use_box):
    """The mask's pixels with depth in [dmin, dmax] as camera-frame points; with ``use_box``
    only those whose workcell point (R, t: camera -> workcell) is inside the box ``b``
    (x0, x1, y0, y1, z0, z1). One pass into a buffer of the bounding box's size."""
    out = np.empty(((y1 - y0) * (x1 - x0), 3), dtype=np.float32)
    i = 0
    ru_w = ru[x0:x1]
    for y in range(y0, y1):
        mrow = mask[y, x0:x1]  # row views indexed from 0: no negative-index checks in the loop
        drow = depth[y, x0:x1]
        for j in range(x1 - x0):
            d = drow[j]
            if mrow[j] != 0 and d >= dmin and d <= dmax and d != 0:
                z = np.float32(d) * np.float32(0.001)
                px = ru_w[j] * z
                py = rv[y] * z
                if use_box:
                    wx = R[0, 0] * px + R[0, 1] * py + R[0, 2] * z + t[0]
                    wy = R[1, 0] * px + R[1, 1] * py + R[1, 2] * z + t[1]
                    wz = R[2, 0] * px + R[2, 1] * py + R[2, 2] * z + t[2]
                    if not (b[0] <= wx <= b[1] and b[2] <= wy <= b[3] and b[4] <= wz <= b[5]):
                        continue
                out[i, 0] = px
                out[i, 1] = py
                out[i, 2] = z
                i += 1
    return out[:i].copy()


def check_intrinsics(intr: Intrinsics, shape: tuple[int, int]) -> None:
    """Check that ``intr`` describes images of ``shape`` (H, W) and has finite, positive focal lengths.

    Raises:
        DetectionError: the size differs, or fx, fy, cx, cy are not usable.
    """
    if (intr.height, intr.width) != tuple(shape):
        raise DetectionError(f"image is {shape[1]}x{shape[0]} but camera_info says {intr.width}x{intr.height}")
    if not all(np.isfinite([intr.fx, intr.fy, intr.cx, intr.cy])) or intr.fx <= 0 or intr.fy <= 0:
        raise DetectionError(f"camera intrinsics are not usable: fx={intr.fx} fy={intr.fy} cx={intr.cx} cy={intr.cy}")


def mask_to_points(mask: np.ndarray, depth: np.ndarray, intr: Intrinsics, min_depth_mm: int = 1,
                   max_depth_mm: int = 65535, T_world_cam: np.ndarray | None = None, box=None,
                   window: tuple[int, int, int, int] | None = None, rays: tuple | None = None) -> np.ndarray:
    """(N, 3) float32 camera-frame points (m) of the mask's pixels with depth in range; with
    ``T_world_cam`` and a workcell-frame ``box`` ((x0,x1),(y0,y1),(z0,z1)) only those inside it
    (in the same pass: what :func:`filter_points` does first). ``window``: a pixel box
    (x, y, w, h) holding all of the mask's pixels, if known (scanned instead of the mask's
    bounding box: the same points in the same raster order). ``rays``: the (W,), (H,) ray
    factors to use instead of ``intr``'s (a window of the image: its slices of the whole
    image's, so the points are bit for bit the whole image's)."""
    if not isinstance(depth, np.ndarray) or depth.ndim != 2 or depth.dtype != np.uint16:
        raise DetectionError(f"depth must be an (H, W) uint16 array, got {getattr(depth, 'dtype', type(depth))} "
                             f"{getattr(depth, 'shape', '')}")
    mask = np.asarray(mask)
    if mask.shape != depth.shape:
        raise DetectionError(f"mask is {mask.shape}, depth is {depth.shape}")
    check_intrinsics(intr, depth.shape)
    if mask.dtype != np.uint8:
        mask = mask.astype(bool).astype(np.uint8)
    mask = np.ascontiguousarray(mask)
    ru, rv = _rays(intr) if rays is None else rays
    x, y, w, h = cv2.boundingRect(mask) if window is None else window
    R, t, b, use = _box_args(T_world_cam, box)
    return _deproject_mask(mask, np.ascontiguousarray(depth), ru, rv, int(min_depth_mm), int(max_depth_mm),
                           y, y + h, x, x + w, R, t, b, use)


_NO_BOX = (np.eye(3), np.zeros(3), np.zeros(6), False)


def _box_args(T_world_cam, box):
    if box is None or T_world_cam is None:
        return _NO_BOX
    T = np.asarray(T_world_cam, dtype=np.float64)
    b = np.array([v for pair in box for v in pair], dtype=np.float64)
    return np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]), b, True


def organised_to_points(mask: np.ndarray, cloud: np.ndarray, min_z_m: float = 1e-6,
                        max_z_m: float = np.inf) -> np.ndarray:
    """(N, 3) float32 points of an organised (H, W, 3) cloud under the mask; NaN/zero dropped."""
    cloud = np.asarray(cloud)
    if cloud.ndim != 3 or cloud.shape[2] < 3:
        raise DetectionError(f"organised cloud must be (H, W, 3), got {cloud.shape}")
    mask = np.asarray(mask)
    if mask.shape != cloud.shape[:2]:
        raise DetectionError(f"mask is {mask.shape}, organised cloud is {cloud.shape[:2]}")
    pts = cloud[mask.astype(bool), :3].astype(np.float32, copy=False)
    ok = np.isfinite(pts).all(axis=1) & (pts[:, 2] >= min_z_m) & (pts[:, 2] <= max_z_m)
    return np.ascontiguousarray(pts[ok])


def clean_points(points: np.ndarray) -> np.ndarray:
    """Drop rows with NaN/inf or all zero; always (N, 3) float32."""
    p = np.asarray(points, dtype=np.float32)
    if p.size == 0:
        return np.zeros((0, 3), np.float32)
    if p.ndim != 2 or p.shape[1] != 3:
        raise DetectionError(f"points must be (N, 3), got {p.shape}")
    ok = np.isfinite(p).all(axis=1) & (p != 0).any(axis=1)
    return np.ascontiguousarray(p[ok]) if not ok.all() else np.ascontiguousarray(p)


@njit(cache=True)
def _within(points, c, r2):
    n = points.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    for i in range(n):
        dx = points[i, 0] - c[0]
        dy = points[i, 1] - c[1]
        dz = points[i, 2] - c[2]
        keep[i] = dx * dx + dy * dy + dz * dz <= r2
    return keep


@njit(cache=True)
def _subsample_median(points, step):
    """Per axis the median of points[::step] (float32), as np.median gives it: the middle
    value, or the float32 mean of the two middle ones, NaN if the axis has any (one numba call
    instead of numpy's partition/mean machinery, several times its cost on 2000 points)."""
    m = (points.shape[0] + step - 1) // step
    col = np.empty(m, dtype=np.float32)
    out = np.empty(3, dtype=np.float32)
    for a in range(3):
        for j in range(m):
            col[j] = points[j * step, a]
        if np.isnan(col).any():
            out[a] = np.nan  # as np.median
        elif m % 2 == 1:
            out[a] = np.partition(col, m // 2)[m // 2]
        else:
            s = np.partition(col, (m // 2 - 1, m // 2))
            out[a] = (s[m // 2 - 1] + s[m // 2]) / np.float32(2.0)
    return out


@njit(cache=True)
def _compact_within(points, c, r2):
    """_compact(points, _within(points, c, r2)) in one pass (the same test, in float32)."""
    n = points.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    j = 0
    for i in range(n):
        dx = points[i, 0] - c[0]
        dy = points[i, 1] - c[1]
        dz = points[i, 2] - c[2]
        if dx * dx + dy * dy + dz * dz <= r2:
            out[j, 0] = points[i, 0]
            out[j, 1] = points[i, 1]
            out[j, 2] = points[i, 2]
            j += 1
    return out[:j].copy()


def near_centre(points: np.ndarray, max_distance_m: float) -> np.ndarray:
    """Boolean keep-mask: within ``max_distance_m`` of the robust centre (per-axis median)."""
    n = len(points)
    if n == 0 or max_distance_m <= 0:
        return np.ones(n, dtype=bool)
    p = np.ascontiguousarray(points, dtype=np.float32)
    c = _subsample_median(p, max(1, n // 2000))  # a subsample is plenty
    return _within(p, c, np.float32(max_distance_m) ** 2)


def in_box(points_cam: np.ndarray, T_world_cam: np.ndarray, box) -> np.ndarray:
    """Boolean keep-mask: camera-frame points inside the workcell-frame box ((x0,x1),(y0,y1),(z0,z1))."""
    if len(points_cam) == 0:
        return np.ones(0, dtype=bool)
    T = np.asarray(T_world_cam, dtype=np.float32)
    w = points_cam @ T[:3, :3].T + T[:3, 3]
    (x0, x1), (y0, y1), (z0, z1) = box
    return ((w[:, 0] >= x0) & (w[:, 0] <= x1) & (w[:, 1] >= y0) & (w[:, 1] <= y1)
            & (w[:, 2] >= z0) & (w[:, 2] <= z1))


@njit(cache=True)
def _box_keep(points, R, t, b):
    n = points.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    for i in range(n):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        wx = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0]
        wy = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1]
        wz = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2]
        keep[i] = b[0] <= wx <= b[1] and b[2] <= wy <= b[3] and b[4] <= wz <= b[5]
    return keep


@njit(cache=True)
def _compact(points, keep):
    n = 0
    for i in range(keep.shape[0]):
        if keep[i]:
            n += 1
    out = np.empty((n, 3), dtype=np.float32)
    j = 0
    for i in range(keep.shape[0]):
        if keep[i]:
            out[j, 0] = points[i, 0]
            out[j, 1] = points[i, 1]
            out[j, 2] = points[i, 2]
            j += 1
    return out


def filter_points(points_cam: np.ndarray, cfg: PointsConfig, T_world_cam: np.ndarray | None = None) -> np.ndarray:
    """The removal of points far from the person: workcell box (if extrinsics), then the
    distance from the robust centre."""
    p = np.ascontiguousarray(points_cam, dtype=np.float32)
    if cfg.workcell_box is not None and T_world_cam is not None and len(p):
        R, t, b, _ = _box_args(T_world_cam, cfg.workcell_box)
        p = _compact(p, _box_keep(p, R, t, b))
    if cfg.max_distance_from_centre_m > 0 and len(p):
        c = _subsample_median(p, max(1, len(p) // 2000))  # near_centre's centre, kept in one pass
        p = _compact_within(p, c, np.float32(cfg.max_distance_from_centre_m) ** 2)
    return p


def floor_limit_mm(intr: Intrinsics, T_world_cam: np.ndarray, margin_m: float) -> np.ndarray:
    """(H, W) uint16: per pixel the depth (mm) from which its ray is within ``margin_m`` of the
    workcell floor (z = 0) or below it; 65535 where the ray never comes that low."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DetectionError(f"T_world_cam must be a finite 4x4 matrix, got {T.shape}")
    ru, rv = _rays(intr)
    R, t = T[:3, :3], T[:3, 3]
    a = R[2, 0] * ru[None, :].astype(np.float64) + R[2, 1] * rv[:, None].astype(np.float64) + R[2, 2]
    h = t[2] - margin_m  # camera height above the band's top
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(a < -1e-9, h / -a * 1000.0, np.inf)
    if h <= 0:
        d[:] = 0.0  # the camera itself is in the band: everything is "floor"
    return np.clip(np.nan_to_num(d, posinf=65535.0), 0, 65535).astype(np.uint16)
