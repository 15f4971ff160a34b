"""One camera's person segmentation: the one call a segmenter node makes per synced frame.

``PersonSegmenter(config, intrinsics, mode='colour')`` runs the thesis's colour seeds + region
growing (3.2.1.1); ``mode='background'`` the depth background subtraction (3.2.1.2), whose model
is learnt from the first ``background.n_frames`` frames it is given (those frames return an empty
result with status ``learning_background``) or set with :meth:`PersonSegmenter.set_background`.
Both segment the robot from its seed box (appendix A) and keep it out of the person (in colour
mode the robot is grown first, off the table and the person's colours, and the person's grow may
not enter it), and turn the masks into camera-frame clouds (3.2.2).

Given the camera's extrinsics (``T_world_cam``, camera -> workcell), the additions that need
the workcell frame switch on: the floor band, the clinician's zone for the colour blobs, the
table's top height, the robot's reach box and the workcell box of the point filter.

Input that cannot be a Kinect frame (wrong size or dtype) raises :class:`DetectionError`; a frame
without any colour (colour mode), without seeds or with nothing in the foreground gives an empty
result whose ``status`` says why.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

import cv2
import numpy as np

from ..camera import Intrinsics
from .background import BackgroundModel
from .colour import SeedGate, check_colour, colour_seeds, image_coloured_span
from .config import MODES, DetectionConfig, DetectionError, derived_robot_seed
from .masks import dilate
from .points import _rays, check_intrinsics, filter_points, floor_limit_mm, mask_to_points, organised_to_points
from .region_growing import Zone, check_depth, grow_from_colour, table_exclusion
from .robot import segment_robot
from .roi import RoiTracker, _Geometry, _paste

STATUS_OK = "ok"
STATUS_NO_COLOUR = "no_colour"  # colour mode, the colour image is all black
STATUS_NO_SEEDS = "no_seeds"  # colour mode, no gown or glove pixels
STATUS_LEARNING = "learning_background"  # background mode, frame used to learn the model
STATUS_EMPTY = "empty"  # nothing segmented


@dataclass
class SegmentationResult:
    mask: np.ndarray  # (H, W) uint8 0/255 person mask
    points_cam: np.ndarray  # (N, 3) float32 person points, camera optical frame, metres
    robot_mask: np.ndarray  # (H, W) uint8 0/255
    robot_points: np.ndarray  # (M, 3) float32
    status: str = STATUS_OK
    saturated: bool = False  # the region growing hit max_iterations (a runaway grow)
    info: dict = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        """Whether no person point was found."""
        return len(self.points_cam) == 0


def _empty_result(shape: tuple[int, int], status: str, robot_mask=None, robot_points=None) -> SegmentationResult:
    z = np.zeros(shape, dtype=np.uint8)
    return SegmentationResult(z, np.zeros((0, 3), np.float32), z.copy() if robot_mask is None else robot_mask,
                              np.zeros((0, 3), np.float32) if robot_points is None else robot_points, status)


class PersonSegmenter:
    """Person (and robot) segmentation of one camera.

    Args:
        config: a :class:`DetectionConfig`, or a mapping for :meth:`DetectionConfig.from_dict`
            (over :meth:`DetectionConfig.for_camera` defaults when ``camera`` is given).
        intrinsics: the camera_info of the depth stream (its size is the frames' size).
        mode: ``'colour'`` or ``'background'``; overrides ``config.mode`` when given.
        T_world_cam: optional 4x4 camera -> workcell transform; enables the floor exclusion and
            the workcell box of the point filter.
        camera: optional camera name, for the per-camera defaults when ``config`` is a mapping.
        near: whether the camera is a near one (background threshold), default from ``camera``.
    """

    def __init__(self, config: DetectionConfig | Mapping[str, Any] | None, intrinsics: Intrinsics,
                 mode: str | None = None, *, T_world_cam: np.ndarray | None = None, camera: str | None = None,
                 near: bool | None = None):
        if config is None or isinstance(config, Mapping):
            base = (DetectionConfig.for_camera(camera or "", near=near, T_world_cam=T_world_cam)
                    if camera or near is not None else DetectionConfig())
            config = DetectionConfig.from_dict(config or {}, base)
        if not isinstance(config, DetectionConfig):
            raise DetectionError(f"config must be a DetectionConfig or a mapping, got {type(config).__name__}")
        mode = config.mode if mode is None else mode
        if mode not in MODES:
            raise DetectionError(f"mode must be 'colour' or 'background', got {mode!r}")
        if not isinstance(intrinsics, Intrinsics):
            raise DetectionError(f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
        self.config = config
        self.mode = mode
        self.intrinsics = intrinsics
        self.shape = (intrinsics.height, intrinsics.width)
        check_intrinsics(intrinsics, self.shape)
        if T_world_cam is not None and config.robot.seed_box is None and config.robot.base_m is not None:
            # no pixel window given: the robot's seeds from the workcell geometry (issue 11)
            seed = derived_robot_seed(T_world_cam, intrinsics, config.robot.base_m, config.robot.seed_radius_m)
            if seed is not None:
                self.config = config = dataclasses.replace(config, robot=dataclasses.replace(
                    config.robot, seed_box=seed[0], seed_depth_mm=seed[1]))
        self.T_world_cam = None if T_world_cam is None else np.asarray(T_world_cam, dtype=np.float64)
        self._floor: np.ndarray | None = None
        self._robot_zone: Zone | None = None
        self._table_top: np.ndarray | None = None
        if self.T_world_cam is not None:
            if config.growing.table_max_height_m is not None:
                self._table_top = floor_limit_mm(intrinsics, self.T_world_cam, config.growing.table_max_height_m)
            self._floor = floor_limit_mm(intrinsics, self.T_world_cam, config.growing.floor_margin_m)
            if config.robot.zone is not None:
                self._robot_zone = Zone.make(intrinsics, self.T_world_cam, config.robot.zone)
        self.background = BackgroundModel(config.background, self.shape)
        self._geometry = _Geometry(self.shape, intrinsics, _rays(intrinsics), self._floor, self._table_top,
                                   self._robot_zone, self.config.robot, True)
        self.roi = RoiTracker(self.config.roi, self.shape, intrinsics, self.config.robot.seed_box)
        #: how many frames were segmented in a window, on the whole image, and again on the whole
        #: image after the window's result came to its edge
        self.roi_counts = {"window": 0, "full": 0, "fallback": 0}

    # -- background mode ---------------------------------------------------------------------
    def set_background(self, empty_depth: np.ndarray) -> None:
        """Use a depth image of the empty scene as the background model."""
        self.background.set(empty_depth)

    def reset(self) -> None:
        """Forget the background model (it is learnt again from the next frames) and the last
        frame's masks (the next frame is a full-frame pass)."""
        self.background.reset()
        self.roi.reset()

    # -- the per-frame call --------------------------------------------------------------------
    def segment(self, depth: np.ndarray, colour: np.ndarray | None = None,
                organised_points: np.ndarray | None = None, stamp_ns: int | None = None) -> SegmentationResult:
        """Segment one synced frame: depth (H, W) uint16 mm, colour (H, W, 3) bgr8 registered to
        depth (colour mode only), optionally the organised (H, W, 3) cloud to take points from.
        ``stamp_ns``: the frame's stamp, for the region of interest around the last frame's
        masks (:class:`~.config.RoiConfig`; without stamps the frames are taken
        ``roi.default_dt_s`` apart). ``info['roi']`` says how the frame was segmented:
        ``full``, ``window`` or ``fallback`` (the window's result came to its edge or had no
        person: the whole frame again)."""
        depth = check_depth(depth, self.shape)
        if organised_points is not None:
            op = np.asarray(organised_points)
            if op.ndim != 3 or op.shape[:2] != self.shape or op.shape[2] < 3:
                raise DetectionError(f"organised points must be {self.shape + (3,)}, got {op.shape}")
        if self.mode != "colour" or not self.config.roi.enabled:
            self.roi_counts["full"] += 1
            return self._segment(depth, colour, organised_points, self._geometry)
        if colour is None:
            raise DetectionError("colour mode needs the registered colour image")
        colour = check_colour(colour, self.shape)
        span = image_coloured_span(colour)
        win = self.roi.window(stamp_ns) if span[1] > span[0] else None
        how = "full"
        if win is not None:
            res = self._segment(depth, colour, organised_points, self._geometry.crop(win), span, win)
            if self.roi.holds(res, win, res.status == STATUS_OK):
                self.roi.remember(res, stamp_ns, False, True, win)
                res.info["roi"] = "window"
                self.roi_counts["window"] += 1
                return res
            how = "fallback"
        res = self._segment(depth, colour, organised_points, self._geometry, span)
        self.roi.remember(res, stamp_ns, True, res.status == STATUS_OK)
        res.info["roi"] = how
        self.roi_counts[how] += 1
        return res

    def _segment(self, depth, colour, organised_points, g: "_Geometry", span=None,
                 win: tuple[int, int, int, int] | None = None) -> SegmentationResult:
        """One frame on the geometry ``g``: the whole image's, or a window's (``win``, x, y, w,
        h: the images are cut to it here and the masks put back into whole-image ones)."""
        if win is not None:
            x, y, w, h = win
            full_shape = self.shape
            depth = np.ascontiguousarray(depth[y:y + h, x:x + w])
            colour = None if colour is None else np.ascontiguousarray(colour[y:y + h, x:x + w])
            if organised_points is not None:
                organised_points = np.asarray(organised_points)[y:y + h, x:x + w]
            if span is not None:  # the whole image's rows with colour, in the window's rows
                span = (min(max(span[0] - y, 0), h), min(max(span[1] - y, 0), h))
                span = span if span[1] > span[0] else (0, 0)
            res = self._segment_core(depth, colour, organised_points, g, span)
            return _paste(res, win, full_shape)
        return self._segment_core(depth, colour, organised_points, g, span)

    def _segment_core(self, depth, colour, organised_points, g: "_Geometry", span) -> SegmentationResult:
        cfg = self.config
        info: dict[str, Any] = {}
        saturated = False
        robot = None
        window = None  # a box holding all of the points mask's pixels, if known
        if self.mode == "colour":
            if colour is None:
                raise DetectionError("colour mode needs the registered colour image")
            colour = check_colour(colour, g.shape)
            gate = None
            if self.T_world_cam is not None and cfg.colour.seed_zone is not None:
                gate = SeedGate(self.T_world_cam, cfg.colour.seed_zone)
            seeds = colour_seeds(colour, cfg.colour, depth, g.rays, gate, span)
            if not seeds.has_colour:  # (a window without colour: no seeds, the whole frame again)
                return _empty_result(g.shape, STATUS_NO_COLOUR if g.full else STATUS_NO_SEEDS)
            # the robot first, kept off the table and the person's colour
            table_ex = table_exclusion(seeds.table, depth, cfg.growing.table_dilate_px, cfg.growing.table_front_mm,
                                       g.table_top, bbox=seeds.table_window)
            robot = segment_robot(depth, g.robot, cv2.bitwise_or(table_ex, seeds.seed), g.robot_zone)
            robot_excl = (dilate(robot.mask, cfg.robot.remove_dilate_px, bbox=robot.window)
                          if robot.result is not None else None)
            if not seeds.seed.any():
                z = np.zeros(g.shape, np.uint8)
                return self._finish(z, z, robot, depth, organised_points, STATUS_NO_SEEDS, False, info, g=g)
            floor = g.floor if cfg.growing.use_floor else None
            grow = grow_from_colour(depth, seeds, cfg.growing, floor, robot_excl, table_ex)
            mask, pmask = grow.mask, grow.points_mask
            window = grow.result.bbox  # the seeds' and grown pixels' box: the points mask is inside it
            saturated = grow.result.saturated
            info["iterations"] = grow.result.iterations
        else:
            if not self.background.ready:
                self.background.add(depth)
                return _empty_result(g.shape, STATUS_LEARNING)
            robot = segment_robot(depth, g.robot, None, g.robot_zone)
            floor = g.floor if cfg.background.use_floor else None
            mask, raw = self.background.foreground(depth, limit_mm=floor, min_depth_mm=cfg.points.min_depth_mm,
                                                   with_raw=True)  # raw: the pixels for the points
            if robot.result is not None:
                keep_out = cv2.bitwise_not(dilate(robot.mask, cfg.robot.remove_dilate_px, bbox=robot.window))
                mask = cv2.bitwise_and(mask, keep_out)
                raw = cv2.bitwise_and(raw, keep_out)
            pmask = raw if cfg.background.points_before_close else mask
        return self._finish(mask, pmask, robot, depth, organised_points, None, saturated, info, window, g)

    def _finish(self, mask, pmask, robot, depth, organised_points, status, saturated, info,
                window=None, g: "_Geometry | None" = None) -> SegmentationResult:
        g = self._geometry if g is None else g
        points = self._points(pmask, depth, organised_points, window=window, g=g)
        robot_points = (self._points(robot.mask, depth, organised_points, filter_far=False, window=robot.window, g=g)
                        if robot.result is not None else np.zeros((0, 3), np.float32))
        if status is None:
            status = STATUS_OK if len(points) else STATUS_EMPTY
        return SegmentationResult(mask, points, robot.mask, robot_points, status, saturated, info)

    def _points(self, mask: np.ndarray, depth: np.ndarray, organised: np.ndarray | None,
                filter_far: bool = True, window: tuple[int, int, int, int] | None = None,
                g: "_Geometry | None" = None) -> np.ndarray:
        pc = self.config.points
        g = self._geometry if g is None else g
        if organised is not None:
            pts = organised_to_points(mask, organised, pc.min_depth_mm * 1e-3, pc.max_depth_mm * 1e-3)
            if filter_far:
                pts = filter_points(pts, pc, self.T_world_cam)
            return pts
        box = pc.workcell_box if filter_far else None  # the box test inside the deprojection
        pts = mask_to_points(mask, depth, g.intrinsics, pc.min_depth_mm, pc.max_depth_mm, self.T_world_cam, box,
                             window, rays=g.rays)
        if filter_far:
            pts = filter_points(pts, pc, None)  # the distance from the centre (the box is done)
        return pts
