"""Pinhole camera model of a rectified Kinect v2 SD stream (512x424) and deprojection."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

SD_WIDTH = 512
SD_HEIGHT = 424


@dataclass(frozen=True)
class Intrinsics:
    """Rectified pinhole intrinsics of one depth (IR) camera.

    ``distortion`` is the raw sensor's (k1 k2 p1 p2 k3); the published ``*_rect`` images are
    already undistorted, so their camera_info carries zeros.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = SD_WIDTH
    height: int = SD_HEIGHT
    distortion: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def ray_directions(self) -> np.ndarray:
        """(H, W, 3) float64 ray directions in the optical frame with z = 1 (pixel centres).

        Cached per intrinsics and read-only: copy before writing into it.
        """
        return _ray_directions(self)


def intrinsics_from_camera_info(msg) -> "Intrinsics":
    """Intrinsics from a sensor_msgs/CameraInfo (rclpy's or rosbags'): K, width, height, and D
    when it is 5 long. Raises ValueError for a K that is not 9 finite numbers with positive
    fx/fy, or an empty image size."""
    k = np.asarray(msg.k, dtype=np.float64).reshape(-1)
    if k.size != 9 or not np.all(np.isfinite(k)) or not (k[0] > 0 and k[4] > 0):
        raise ValueError(f"camera_info has invalid K {k.tolist()}")
    if int(msg.width) <= 0 or int(msg.height) <= 0:
        raise ValueError(f"camera_info has empty size {msg.width}x{msg.height}")
    d = tuple(float(x) for x in np.asarray(msg.d, dtype=np.float64).reshape(-1))
    extra = {"distortion": d} if len(d) == 5 else {}
    return Intrinsics(fx=float(k[0]), fy=float(k[4]), cx=float(k[2]), cy=float(k[5]),
                      width=int(msg.width), height=int(msg.height), **extra)


@lru_cache(maxsize=32)
def _ray_directions(intr: Intrinsics) -> np.ndarray:
    uu, vv = np.meshgrid(np.arange(intr.width, dtype=np.float64), np.arange(intr.height, dtype=np.float64))
    d = np.empty((intr.height, intr.width, 3))
    d[..., 0] = (uu - intr.cx) / intr.fx
    d[..., 1] = (vv - intr.cy) / intr.fy
    d[..., 2] = 1.0
    d.flags.writeable = False
    return d


@lru_cache(maxsize=32)
def _ray_directions32(intr: Intrinsics) -> np.ndarray:
    d = intr.ray_directions().astype(np.float32)
    d.flags.writeable = False
    return d


def deproject(depth_mm: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Organised (H, W, 3) float32 xyz in metres, optical frame; NaN where depth is 0."""
    z = depth_mm.astype(np.float32) * np.float32(0.001)
    xyz = _ray_directions32(intr) * z[..., None]
    xyz[depth_mm == 0] = np.nan
    return xyz
