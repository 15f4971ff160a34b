"""What one Kinect v2 produced for one depth frame, as the synthetic workcell emits it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Intrinsics


@dataclass(frozen=True)
class StreamTime:
    """When a message was stamped (camera clock) and when the host received it (bag log time)."""

    stamp_ns: int
    recv_ns: int


@dataclass
class CameraFrame:
    """One camera's output for one depth frame.

    A stream whose time is ``None`` was dropped for this frame (its array is still present,
    for ground truth, but must not be published). ``camera_info`` travels with the depth image.
    """

    camera: str  # base name, e.g. "kinect2_1"
    intrinsics: Intrinsics
    depth: np.ndarray  # (H, W) uint16, millimetres, 0 = no data
    color: np.ndarray  # (H, W, 3) uint8 bgr8, registered to depth; black where uncovered
    labels: np.ndarray  # (H, W) uint8 surface labels at depth time (synth.labels)
    depth_time: StreamTime | None
    color_time: StreamTime | None
    points_time: StreamTime | None
    # the noise-free depth of the first surface hit (mm, 0 = nothing; ground truth for scoring)
    true_depth: np.ndarray | None = None
    # the true time (s from the sequence start) the depth image shows (ground truth; hidden in
    # the stamps when the host stamps on arrival, synth.realism); None: not known
    capture_t: float | None = None

    @property
    def frame_id(self) -> str:
        """The frame of the camera's depth images, ``<camera>_ir_optical_frame``."""
        return f"{self.camera}_ir_optical_frame"
