"""Warm-ups: each core's numba kernels run once on made-up input, so they are compiled (or
loaded from numba's cache) when a node starts and not on its first real frame. A node calls
these before it subscribes; nothing they touch is kept."""

from __future__ import annotations

import numpy as np

from .camera import SD_HEIGHT, SD_WIDTH, Intrinsics


def warm_up_segmentation(config=None) -> None:
    """A made-up Kinect frame (a blue-gowned block with a pink hand in front of a wall, a green
    table below) through throwaway segmenters, in colour and in background mode."""
    from .detection.config import DetectionConfig
    from .detection.segmenter import PersonSegmenter

    intr = Intrinsics(365.0, 365.0, SD_WIDTH / 2, SD_HEIGHT / 2)
    H, W = SD_HEIGHT, SD_WIDTH
    depth = np.full((H, W), 2500, np.uint16)
    colour = np.full((H, W, 3), 120, np.uint8)
    colour[:20] = 0
    colour[-20:] = 0
    depth[300:, :] = 1900
    colour[300:] = (80, 140, 50)  # the green drape
    depth[100:300, 200:320] = 1500
    colour[100:300, 200:320] = (200, 120, 50)  # the gown
    colour[250:270, 180:200] = (160, 115, 235)  # a glove
    depth[250:270, 180:200] = 1450
    base = config or DetectionConfig()
    PersonSegmenter(base, intr, "colour").segment(depth, colour)
    bg = PersonSegmenter(base, intr, "background")
    empty = depth.copy()
    empty[100:300, 180:320] = 2500
    bg.set_background(empty)
    bg.segment(depth)


def warm_up_fusion(fusion) -> None:
    """Made-up clouds of every camera through ``fusion`` (a CloudFusion; it keeps nothing)."""
    rng = np.random.default_rng(0)
    fusion.fuse({k: (rng.random((3000, 3)) + [0.0, 0.0, 1.0]).astype(np.float32) for k in fusion.transforms})


def warm_up_tracker(tracker) -> None:
    """Two steps on a person-sized box of points (the first frame only initialises the
    filters), then ``tracker.reset()``: back to its seeded start."""
    rng = np.random.default_rng(0)
    cloud = (rng.random((4000, 3)) * [0.6, 0.8, 1.0] + [0.0, -0.4, 0.8]).astype(np.float32)
    for k in range(2):
        tracker.step(cloud, k)
    tracker.reset()
