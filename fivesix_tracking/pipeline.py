"""The offline pipeline: sync -> segment -> fuse -> track, fed message by message.

The same composition the node graph runs, without ROS: a bag (or the in-memory renderer)
yields :class:`Event` s in receive order; per camera, depth and colour are paired by the
ApproximateTime policy (thesis 3.1, within a Kinect) and segmented (thesis 3.2.1-3.2.2); the
person clouds of all cameras are assembled into sets that tolerate a missing camera, fused in
the workcell frame (3.2.3) and handed to the tracker (3.3).
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Iterable, Iterator

import numpy as np

from .config import CameraConfig
from .detection.camera_stage import CameraStage, SyncedFrame
from .detection.segmenter import SegmentationResult
from .fusion import CloudFusion, FusionConfig
from .set_assembler import SetAssembler
from .set_fusion import SetFusion

DEPTH, COLOUR, INFO, POINTS = "depth", "colour", "info", "points"


@dataclass(frozen=True)
class Event:
    recv_ns: int
    camera: str
    stream: str  # depth | colour | info | points
    stamp_ns: int
    payload: Any


@dataclass
class FusedSet:
    stamp_ns: int
    points: np.ndarray  # (N, 3) float32, workcell frame
    cameras: tuple[str, ...]
    per_camera: dict[str, SegmentationResult] = field(default_factory=dict)
    singles: dict[str, np.ndarray] = field(default_factory=dict)  # each camera's cloud fused alone
    member_stamps: dict[str, int] = field(default_factory=dict)  # camera -> its depth stamp


@dataclass
class StageTimes:
    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))

    def add(self, stage: str, dt: float) -> None:
        """Add ``dt`` seconds spent in ``stage``."""
        self.seconds[stage] += dt
        self.counts[stage] += 1

    def ms(self) -> dict[str, float]:
        """The mean milliseconds per call of each stage, by stage name."""
        return {k: round(1000.0 * v / max(self.counts[k], 1), 2) for k, v in sorted(self.seconds.items())}


#: how far apart the four Kinects' stamps of one instant can lie (s): host stamps carry each
#: bridge's latency, 10-60 ms at realism ``thesis`` (synth.realism), plus its jitter
STAMP_SPREAD_S = 0.05


def set_slop_ns(fps: float) -> int:
    """The set assembler's slop at ``fps``: half a period, but at least the stamps' spread
    (:data:`STAMP_SPREAD_S`), and at most a period (one frame a camera a set). 5 Hz: 100 ms;
    30 Hz: 33 ms, where half a period (16.7 ms) split the cameras of one instant into sets of
    one or two (issue 14: 8% of s1_a1's sets had all four cameras)."""
    period = 1.0 / fps
    return int(round(1e9 * min(period, max(0.5 * period, STAMP_SPREAD_S))))


class DetectionPipeline:
    """Events in, fused person clouds out (``on_set`` is called for each fused set)."""

    def __init__(self, cameras: list[CameraConfig], *, fps: float = 5.0, detection: dict | None = None,
                 fusion: FusionConfig = FusionConfig(), use: Iterable[str] | None = None,
                 keep_segmentation: bool = False, singles: bool = False):
        use = set(c.name for c in cameras) if use is None else set(use)
        self.cameras = {c.name: CameraStage(c, detection, queue_size=5, max_interval_ns=int(0.5e9 / fps))
                        for c in cameras if c.name in use}
        if not self.cameras:
            raise ValueError(f"no cameras selected from {[c.name for c in cameras]}")
        self.fusion = CloudFusion({n: c.camera.T_world_cam for n, c in self.cameras.items()}, fusion)
        self.set_fusion = SetFusion(self.fusion, list(self.cameras))
        period = int(1e9 / fps)
        self.assembler = SetAssembler(list(self.cameras), slop_ns=set_slop_ns(fps), timeout_ns=period)
        self.keep_segmentation = keep_segmentation
        self.singles = singles  # also fuse each camera on its own (thesis Fig. 4.22-4.24)
        self.times = StageTimes()
        self.dropped = defaultdict(int)

    def feed(self, ev: Event) -> list[FusedSet]:
        """One event in receive order; returns the fused sets it completes.

        Raises:
            DetectionError: a camera_info the segmenter rejects, a frame that cannot be a Kinect's.
        """
        stage = self.cameras.get(ev.camera)
        if stage is None:
            return []
        if ev.stream == INFO:
            stage.set_info(ev.payload)
            return []
        if not stage.ready:
            self.dropped["no_camera_info"] += 1
            return []
        return self._segment_frames(ev.camera, stage.add(ev.stream, ev.stamp_ns, ev.payload))

    def _segment_frames(self, name: str, frames: list[SyncedFrame]) -> list[FusedSet]:
        out: list[FusedSet] = []
        for f in frames:
            t0 = time.perf_counter()
            seg = f.segment()
            self.times.add("segment", time.perf_counter() - t0)
            for s in self.assembler.add(name, f.stamp_ns, seg):
                out.append(self._fuse(s))
        return out

    def flush(self) -> list[FusedSet]:
        """The end of the input: each camera's depth/colour synchroniser gives up the pairs it was
        holding for a next frame that will not come (as if one came on every stream after all
        others), then the cross-camera sets still open are fused."""
        out: list[FusedSet] = []
        for name, stage in self.cameras.items():
            out.extend(self._segment_frames(name, stage.flush()))
        return out + [self._fuse(s) for s in self.assembler.flush()]

    def _fuse(self, s) -> FusedSet:
        msgs = self.set_fusion.members(s)
        fused, dt = self.set_fusion.fuse({k: m.points_cam for k, m in msgs.items()})
        self.times.add("fuse", dt)
        singles = {k: self.fusion.fuse({k: m.points_cam}).points for k, m in msgs.items()} if self.singles else {}
        return FusedSet(s.stamp_ns, fused.points, tuple(sorted(msgs)), msgs if self.keep_segmentation else {},
                        singles, {k: st for k, (st, _) in s.members.items()})


def events_from_frames(frames: Iterable, *, points: bool = False) -> Iterator[Event]:
    """Events of rendered :class:`~.synth.workcell.WorkcellFrame` s in receive order (camera_info
    with each depth image, as the bridge publishes it). At 30 Hz one frame's messages can arrive
    after the next frame's first ones, so events wait in a heap until no later frame can precede
    them."""
    import heapq

    heap: list[tuple[int, int, int, Event]] = []
    seq = 0
    for f in frames:
        evs = []
        for c in f.cameras:
            if c.depth_time is not None:
                evs.append(Event(c.depth_time.recv_ns, c.camera, INFO, c.depth_time.stamp_ns, c.intrinsics))
                evs.append(Event(c.depth_time.recv_ns, c.camera, DEPTH, c.depth_time.stamp_ns, c.depth))
            if c.color_time is not None:
                evs.append(Event(c.color_time.recv_ns, c.camera, COLOUR, c.color_time.stamp_ns, c.color))
        for e in evs:
            heapq.heappush(heap, (e.recv_ns, e.stream != INFO, seq, e))
            seq += 1
        # messages of later frames are captured later than this frame's earliest capture
        horizon = min((e.stamp_ns for e in evs), default=None)
        while heap and horizon is not None and heap[0][0] <= horizon:
            yield heapq.heappop(heap)[3]
    while heap:
        yield heapq.heappop(heap)[3]


def events_from_bag(path) -> Iterator[Event]:
    """Events of a rosbag2 directory written by ``fivesix synth`` or recorded from the drivers,
    raw or in image_transport's compressed layout (the layout read from the bag's topics:
    :func:`~fivesix_tracking.bag.layout.camera_streams`; compressed images decoded by the reader)."""
    from .bag.layout import camera_streams
    from .bag.reader import open_bag

    with open_bag(path) as r:
        streams = {t: ct for t, ct in camera_streams(r.topics).items() if ct.stream in (DEPTH, COLOUR, INFO)}
        if not streams:
            return
        for rec in r.messages(sorted(streams)):
            ct = streams[rec.topic]
            yield Event(rec.log_ns, ct.camera, ct.stream, rec.stamp_ns, rec.payload)
