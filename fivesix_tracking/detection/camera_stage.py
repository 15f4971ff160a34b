"""One camera's stage of the data path, the same live and offline: camera_info -> segmenter,
the depth/colour(/points) pairing, and the synced frames to segment.

:class:`CameraStage` is what the segmenter node (:mod:`fivesix_tracking.nodes.segmenter_node`)
and the offline pipeline (:mod:`fivesix_tracking.pipeline`) both call, so the two cannot drift:

* :meth:`CameraStage.set_info`: a camera_info (as :class:`~fivesix_tracking.camera.Intrinsics`)
  builds the camera's :class:`~.segmenter.PersonSegmenter` (again when it changes), from the
  camera table's entry: its segmentation mode, extrinsics and near/far class;
* :meth:`CameraStage.add`: one message of a stream; in colour mode (or with the organised cloud)
  the streams are paired by the ApproximateTime policy (thesis 3.1, within a Kinect,
  :class:`~fivesix_tracking.sync.ApproximateTimeSynchronizer`), in background mode each depth
  image is a frame of its own; returns the :class:`SyncedFrame` s completed;
* :meth:`CameraStage.flush`: the end of the input (offline).

The stage does not segment: a :class:`SyncedFrame` carries the segmenter that was current when it
was completed, so the caller runs :meth:`SyncedFrame.segment` where it likes (the node in a worker
thread, the pipeline inline).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..camera import Intrinsics
from ..config import CameraConfig
from ..sync import ApproximateTimeSynchronizer
from .config import DetectionConfig
from .segmenter import PersonSegmenter, SegmentationResult

DEPTH, COLOUR, POINTS = "depth", "colour", "points"

_END = object()  # the end-of-input marker the synchroniser is flushed with
_END_NS = 2 ** 62


@dataclass(frozen=True)
class SyncedFrame:
    """One camera's synced input: the depth image (its stamp and frame) with the colour image and
    the organised cloud paired to it (``None`` when not synced), and the segmenter to run."""

    stamp_ns: int
    frame_id: str
    depth: np.ndarray
    colour: np.ndarray | None
    points: np.ndarray | None
    segmenter: PersonSegmenter

    def segment(self) -> SegmentationResult:
        """:meth:`PersonSegmenter.segment` of this frame (with its stamp: the segmenter's region
        of interest around the last frame's masks grows with the time since it).

        Raises:
            DetectionError: input that cannot be a Kinect frame (as the segmenter does).
        """
        return self.segmenter.segment(self.depth, self.colour, self.points, stamp_ns=self.stamp_ns)


class CameraStage:
    """camera_info -> :class:`PersonSegmenter`, and the camera's streams paired into frames.

    Args:
        camera: the camera's entry of the camera table (name, extrinsics, ``near``, mode).
        detection: a :class:`DetectionConfig`, or a mapping over the camera's defaults
            (:meth:`DetectionConfig.for_camera` with the table's ``near``), or ``None``: those
            defaults.
        use_points: also sync the organised cloud (the ``points`` stream).
        queue_size: the ApproximateTime queue per stream.
        max_interval_ns: the largest stamp spread of a synced set (``None``: no bound).
        inter_message_lower_bound_ns: ApproximateTime's bound, the same for every stream.

    Raises:
        SyncError: a queue size or interval out of range.
    """

    def __init__(self, camera: CameraConfig, detection: DetectionConfig | Mapping[str, Any] | None = None, *,
                 use_points: bool = False, queue_size: int = 5, max_interval_ns: int | None = None,
                 inter_message_lower_bound_ns: int = 0) -> None:
        self.camera = camera
        self.detection = detection
        self.colour_mode = camera.segmentation == "colour"
        #: the synced streams, in synchroniser topic order
        self.streams: tuple[str, ...] = ((DEPTH,) + ((COLOUR,) if self.colour_mode else ())
                                         + ((POINTS,) if use_points else ()))
        n = len(self.streams)
        self.sync = (ApproximateTimeSynchronizer(n, queue_size, max_interval_ns=max_interval_ns,
                                                 inter_message_lower_bounds_ns=[int(inter_message_lower_bound_ns)] * n)
                     if n > 1 else None)
        self.intrinsics: Intrinsics | None = None
        self.segmenter: PersonSegmenter | None = None

    @property
    def ready(self) -> bool:
        """Whether a camera_info has built the segmenter (frames can be made)."""
        return self.segmenter is not None

    def set_info(self, intrinsics: Intrinsics) -> bool:
        """Build the segmenter for ``intrinsics`` unless they are the current ones; returns whether
        it was (re)built.

        Raises:
            DetectionError: intrinsics the segmenter rejects (the current segmenter is kept).
        """
        if intrinsics == self.intrinsics:
            return False
        cam = self.camera
        seg = PersonSegmenter(self.detection, intrinsics, cam.segmentation, T_world_cam=cam.T_world_cam,
                              camera=cam.name, near=cam.near)
        self.intrinsics, self.segmenter = intrinsics, seg
        return True

    def add(self, stream: str, stamp_ns: int, item: Any, frame_id: str = "") -> list[SyncedFrame]:
        """One message of ``stream`` (``depth``: the (H, W) uint16 image and its ``frame_id``;
        ``colour``; ``points``); returns the frames it completes, oldest first. A stream this
        stage does not sync (colour in background mode, points without ``use_points``) gives
        none. Call only when :attr:`ready`."""
        if stream not in self.streams:
            return []
        if self.sync is None:
            return [SyncedFrame(stamp_ns, frame_id, item, None, None, self.segmenter)]
        if stream == DEPTH:
            item = (stamp_ns, frame_id, item)
        return self._frames(self.sync.add(self.streams.index(stream), stamp_ns, item))

    def flush(self) -> list[SyncedFrame]:
        """The end of the input: the synchroniser gives up the sets it was holding for a next
        frame that will not come (as if one came on every stream after all others)."""
        if self.sync is None or self.segmenter is None:
            return []
        sets = [s for i in range(len(self.streams)) for s in self.sync.add(i, _END_NS, _END)]
        return self._frames([s for s in sets if not any(m is _END for m in s)])

    def reset(self) -> None:
        """Forget the messages waiting to be paired (the input restarted)."""
        if self.sync is not None:
            self.sync.reset()

    def _frames(self, sets: list[tuple]) -> list[SyncedFrame]:
        out = []
        for s in sets:
            got = dict(zip(self.streams, s))
            stamp, frame_id, depth = got[DEPTH]
            out.append(SyncedFrame(stamp, frame_id, depth, got.get(COLOUR), got.get(POINTS), self.segmenter))
        return out
