"""The robot arm by region growing from a fixed seed box (thesis appendix A).

The robot is ceiling-mounted, so the image region its base (or, for a camera that does not see
the base, the part just below it) occupies is fixed: a pixel box per camera in the config. Its
pixels whose depth is inside ``seed_depth_mm`` (in front of the walls behind) are the seeds of
the same region growing as the person's; the grown region, closed, is the robot mask. The
segmenter removes it (dilated a little) from the person mask and returns its own cloud.

Not in the thesis: with the extrinsics, the grow stays inside the robot's reach (a workcell
box), so a hand touching the tool does not hand the clinician's body over to the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .masks import bounding_rect, close, grown_box
from .config import DetectionError, RobotConfig
from .region_growing import GrowResult, Zone, check_depth, grow_region


@dataclass
class RobotSegmentation:
    mask: np.ndarray  # (H, W) uint8 0/255
    seeds: np.ndarray  # the seed pixels used
    result: GrowResult | None
    window: tuple[int, int, int, int] = (0, 0, 0, 0)  # a box (x, y, w, h) holding all of mask's pixels


def _box_window(seed_box, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """The seed box (u0, v0, u1, v1) clipped to the image, as x, y, w, h (0, 0, 0, 0: none)."""
    if seed_box is None:
        return 0, 0, 0, 0
    H, W = shape
    u0, v0, u1, v1 = seed_box
    u0, u1 = max(0, min(W, u0)), max(0, min(W, u1))
    v0, v1 = max(0, min(H, v0)), max(0, min(H, v1))
    if u1 <= u0 or v1 <= v0:
        return 0, 0, 0, 0
    return u0, v0, u1 - u0, v1 - v0


def robot_seeds(depth: np.ndarray, cfg: RobotConfig) -> np.ndarray:
    """uint8 0/255: the seed box's pixels with depth inside ``seed_depth_mm``."""
    depth = check_depth(depth)
    seeds = np.zeros(depth.shape, dtype=np.uint8)
    u0, v0, w, h = _box_window(cfg.seed_box, depth.shape)
    if w == 0 or h == 0:
        return seeds
    v1, u1 = v0 + h, u0 + w
    box = depth[v0:v1, u0:u1]
    lo, hi = cfg.seed_depth_mm
    seeds[v0:v1, u0:u1] = np.where((box >= lo) & (box <= hi), np.uint8(255), np.uint8(0))
    return seeds


def segment_robot(depth: np.ndarray, cfg: RobotConfig, exclude: np.ndarray | None = None,
                  zone: Zone | None = None) -> RobotSegmentation:
    """Robot mask of one frame (empty if the box is unset or holds no robot-depth pixels).

    ``exclude``: pixels the grow may not enter (the dilated table, the person's colour seeds);
    ``zone``: the robot's reach (region_growing.Zone of ``cfg.zone``), needs the extrinsics."""
    depth = check_depth(depth)
    seeds = robot_seeds(depth, cfg)
    box = _box_window(cfg.seed_box, seeds.shape)  # seeds are only inside the box
    bx, by, bw, bh = box
    if exclude is not None:
        exclude = np.asarray(exclude)
        if exclude.shape != seeds.shape:
            raise DetectionError(f"exclude is {exclude.shape}, expected the depth image's {seeds.shape}")
        win = seeds[by:by + bh, bx:bx + bw]
        win[exclude[by:by + bh, bx:bx + bw] != 0] = 0
    if zone is not None and seeds[by:by + bh, bx:bx + bw].any():  # a raised hand in the seed box is not the robot
        x, y, w, h = bounding_rect(seeds, box)
        win = seeds[y:y + h, x:x + w]
        win[~zone.contains(depth, slice(y, y + h), slice(x, x + w))] = 0
    if not seeds[by:by + bh, bx:bx + bw].any():
        return RobotSegmentation(np.zeros_like(seeds), seeds, None)
    res = grow_region(depth, seeds, exclude, step_mm=cfg.depth_step_mm, neighbourhood=cfg.neighbourhood,
                      adjacency=cfg.adjacency, max_iterations=cfg.max_iterations, zone=zone,
                      seed_bbox=bounding_rect(seeds, box))
    mask = close(cv2.bitwise_or(seeds, res.grown), cfg.close_px, res.bbox)
    # the closing's output lies in its ROI: the seeds' and grown pixels' box grown by its pad
    return RobotSegmentation(mask, seeds, res, grown_box(res.bbox, cfg.close_px // 2 + 1, seeds.shape))
