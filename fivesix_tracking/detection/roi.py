"""Segmentation that uses the previous frame (issue 14): the region of interest and the
per-camera geometry cut to it.

At 30 Hz a person moves a few pixels between frames, yet every step of the colour mode
(the HSV pass, the table's opening and dilation, the masks' allocations and combinations)
covered the whole 512x424 image. :class:`RoiTracker` keeps the last frame's person and robot
boxes and gives the window the next frame needs: each box grown by the most a point can move in
the frame interval (:class:`~.config.RoiConfig`: ``max_speed_mps`` x dt, projected at the
nearest depth the mask had, plus ``pad_px`` for the morphology's reach), with the robot's seed
box. :class:`_Geometry` is what a segmentation depends on besides the images (the rays, the
floor band, the table's top, the robot's reach box and seed box): computed once per camera (a
:class:`~.segmenter.PersonSegmenter` is rebuilt only when the camera_info changes) and cut to a
window by slicing, so a window's points are those of the whole image bit for bit.

The result of a window is the whole image's while the person and the robot stay inside it:
every step is either local (the morphology, the region growing: a grow that stays inside the
window never sees its edge) or global over blobs that lie inside it. :meth:`RoiTracker.holds`
checks that the result stays ``edge_px`` away from the window's edges (a mask at an edge may
continue beyond it); if not, or no person was found, the segmenter runs the whole frame again.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..camera import Intrinsics
from .config import RobotConfig, RoiConfig
from .masks import bounding_rect, grown_box, union_box
from .region_growing import Zone

Box = tuple[int, int, int, int]  # x, y, w, h (cv2 order)


def _crop(a: np.ndarray | None, win: Box) -> np.ndarray | None:
    """A view of the window of ``a`` (no copy: the steps that need a contiguous array copy
    the part they use, and the zone's rays are read only at the pixels the robot grows into)."""
    if a is None:
        return None
    x, y, w, h = win
    return a[y:y + h, x:x + w]


@dataclass(frozen=True)
class _Geometry:
    """What one camera's segmentation needs besides the images, for the whole image (``full``)
    or a window of it: its shape, intrinsics and (W,), (H,) ray factors, the floor band's and
    the table top's depth limits, the robot's reach box and the robot config (seed box)."""

    shape: tuple[int, int]
    intrinsics: Intrinsics
    rays: tuple[np.ndarray, np.ndarray]
    floor: np.ndarray | None
    table_top: np.ndarray | None
    robot_zone: Zone | None
    robot: RobotConfig
    full: bool

    def crop(self, win: Box) -> "_Geometry":
        """The geometry of the window ``win`` (x, y, w, h) of the whole image's."""
        x, y, w, h = win
        intr = dataclasses.replace(self.intrinsics, cx=self.intrinsics.cx - x, cy=self.intrinsics.cy - y,
                                   width=w, height=h)
        ru, rv = self.rays
        zone = None
        if self.robot_zone is not None:
            zone = Zone(_crop(self.robot_zone.rays, win), self.robot_zone.origin, self.robot_zone.bounds)
        robot = self.robot
        if robot.seed_box is not None:
            u0, v0, u1, v1 = robot.seed_box
            robot = dataclasses.replace(robot, seed_box=(u0 - x, v0 - y, u1 - x, v1 - y))
        return _Geometry((h, w), intr, (ru[x:x + w], rv[y:y + h]), _crop(self.floor, win), _crop(self.table_top, win),
                         zone, robot, False)


def _paste(res, win: Box, shape: tuple[int, int]):
    """A window's :class:`~.segmenter.SegmentationResult` with its masks put into whole-image
    ones (the points are the same)."""
    x, y, w, h = win
    mask = np.zeros(shape, dtype=np.uint8)
    mask[y:y + h, x:x + w] = res.mask
    robot = np.zeros(shape, dtype=np.uint8)
    robot[y:y + h, x:x + w] = res.robot_mask
    return dataclasses.replace(res, mask=mask, robot_mask=robot)


def seed_window(seed_box, shape: tuple[int, int]) -> Box:
    """The robot's seed box (u0, v0, u1, v1) clipped to the image as x, y, w, h ((0, 0, 0, 0): none)."""
    if seed_box is None:
        return (0, 0, 0, 0)
    H, W = shape
    u0, v0, u1, v1 = seed_box
    u0, u1 = max(0, min(W, u0)), max(0, min(W, u1))
    v0, v1 = max(0, min(H, v0)), max(0, min(H, v1))
    return (u0, v0, u1 - u0, v1 - v0) if u1 > u0 and v1 > v0 else (0, 0, 0, 0)


@dataclass
class _Last:
    stamp_ns: int | None
    person: Box
    robot: Box
    person_z: float  # the nearest depth of the person's points (m)
    robot_z: float


def _nearest_z(points: np.ndarray, default: float = 0.5) -> float:
    return float(points[:, 2].min()) if len(points) else default


class RoiTracker:
    """The window of the next frame from the last frame's masks (see the module docstring).

    Args:
        cfg: the :class:`~.config.RoiConfig`.
        shape: the image's (H, W).
        intrinsics: the camera's (the larger focal length turns metres into pixels).
        seed_box: the robot's seed box (u0, v0, u1, v1), always inside the window; None: none.
    """

    MIN_Z_M = 0.3  # nearer than the Kinect v2 sees: the projection's bound

    def __init__(self, cfg: RoiConfig, shape: tuple[int, int], intrinsics: Intrinsics, seed_box=None) -> None:
        self.cfg = cfg
        self.shape = tuple(shape)
        self.f = float(max(intrinsics.fx, intrinsics.fy))
        self.seed = seed_window(seed_box, self.shape)
        self.reset()

    def reset(self) -> None:
        """Forget the last frame: the next one is a full-frame pass."""
        self._last: _Last | None = None
        self._since_full = 0

    def reach_px(self, dt_s: float, z_m: float) -> int:
        """How far (pixels) a point at depth ``z_m`` can move in ``dt_s``, plus the pad."""
        c = self.cfg
        return int(math.ceil(self.f * c.max_speed_mps * dt_s / max(z_m, self.MIN_Z_M))) + c.pad_px

    def window(self, stamp_ns: int | None) -> Box | None:
        """The window (x, y, w, h) to segment the frame stamped ``stamp_ns`` in, or None: a
        full-frame pass (no last frame, ``full_every`` reached, a gap, a window too large)."""
        c, last = self.cfg, self._last
        if last is None or self._since_full + 1 >= c.full_every:
            return None
        if stamp_ns is None or last.stamp_ns is None:
            dt = c.default_dt_s
        else:
            dt = (int(stamp_ns) - last.stamp_ns) * 1e-9
            if not 0.0 <= dt <= c.max_dt_s:
                return None
        box = grown_box(last.person, self.reach_px(dt, last.person_z), self.shape)
        if last.robot[2] > 0:
            box = union_box(box, grown_box(last.robot, self.reach_px(dt, last.robot_z), self.shape))
        box = union_box(box, grown_box(self.seed, c.pad_px, self.shape))
        H, W = self.shape
        if box[2] * box[3] > c.max_fraction * H * W:
            return None
        return box

    def holds(self, res, win: Box, found: bool) -> bool:
        """Whether a window's result is the whole frame's: a person ``found`` (status ok), and
        neither mask within ``edge_px`` of a window edge that is not the image's."""
        if not found:
            return False
        H, W = self.shape
        x, y, w, h = win
        e = self.cfg.edge_px
        for m in (res.mask, res.robot_mask):
            bx, by, bw, bh = bounding_rect(m, win)
            if bw == 0:
                continue
            if ((x > 0 and bx - x < e) or (y > 0 and by - y < e) or (x + w < W and x + w - (bx + bw) < e)
                    or (y + h < H and y + h - (by + bh) < e)):
                return False
        return True

    def remember(self, res, stamp_ns: int | None, full: bool, found: bool, win: Box | None = None) -> None:
        """Keep the boxes of the frame just segmented (``full``: on the whole image); a frame
        without a person (not ``found``) forgets them (the next frame is a full-frame pass)."""
        if not found:
            self.reset()
            return
        self._since_full = 0 if full else self._since_full + 1
        self._last = _Last(None if stamp_ns is None else int(stamp_ns), bounding_rect(res.mask, win),
                           bounding_rect(res.robot_mask, win), _nearest_z(res.points_cam),
                           _nearest_z(res.robot_points))
