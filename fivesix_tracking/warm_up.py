"""Warm-ups: each core's numba kernels run once on made-up input, so they are compiled (or
loaded from numba's cache) when a node starts and not on its first real frame. A node calls
these before it subscribes; nothing they touch is kept.

The inputs are read-only, as the nodes' raw subscriptions give them (numpy views of the received
bytes, :mod:`fivesix_tracking.nodes.raw`): numba compiles a kernel separately for a read-only
array, which on the first real frame took 8.7 s (segmentation, measured here under load); a cloud
with NaN points is filtered into a writable copy, so fusion and the tracker see both kinds."""

from __future__ import annotations

import numpy as np

from .camera import SD_HEIGHT, SD_WIDTH, Intrinsics


def read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a``: what a node's raw subscription hands the core."""
    v = a.view()
    v.flags.writeable = False
    return v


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
    PersonSegmenter(base, intr, "colour").segment(read_only(depth), read_only(colour))
    bg = PersonSegmenter(base, intr, "background")
    empty = depth.copy()
    empty[100:300, 180:320] = 2500
    bg.set_background(empty)
    bg.segment(read_only(depth))


def warm_up_fusion(fusion) -> None:
    """Made-up clouds of every camera through ``fusion`` (a CloudFusion; it keeps nothing)."""
    rng = np.random.default_rng(0)
    clouds = {k: (rng.random((3000, 3)) + [0.0, 0.0, 1.0]).astype(np.float32) for k in fusion.transforms}
    fusion.fuse({k: read_only(c) if i % 2 == 0 else c for i, (k, c) in enumerate(clouds.items())})
    fusion.fuse({k: read_only(c) for k, c in clouds.items()})


def warm_up_tracker(tracker) -> None:
    """Two steps on a person-sized box of points (the first frame only initialises the
    filters), then ``tracker.reset()``: back to its seeded start."""
    rng = np.random.default_rng(0)
    cloud = (rng.random((4000, 3)) * [0.6, 0.8, 1.0] + [0.0, -0.4, 0.8]).astype(np.float32)
    for k in range(3):
        tracker.step(read_only(cloud) if k != 1 else cloud, k)
    tracker.reset()
