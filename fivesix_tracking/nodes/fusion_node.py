"""``fusion``: the cameras' person clouds as one cloud in the workcell frame (thesis 3.2.3).

The node holds no fusion: clouds are assembled into cross-camera sets by
:class:`~fivesix_tracking.set_assembler.SetAssembler` and fused by
:class:`~fivesix_tracking.fusion.CloudFusion` with the camera table's extrinsics, as
:mod:`fivesix_tracking.pipeline` does offline.

==================================  ==============================  ===================  ========
topic                               type                            stamp                QoS
==================================  ==============================  ===================  ========
in  ``/B/person/points`` per camera PointCloud2 xyz, camera frame   -                    reliable
out ``/fivesix/person/points``      PointCloud2 xyz float32 (N, 3), the set's (mean of   reliable
                                    frame ``workcell_frame``        its clouds' stamps)
out ``/fivesix/status``             std_msgs/String, JSON           the set's / the      reliable
                                                                    latest input's
out ``/diagnostics``                DiagnosticArray                 the latest input's   reliable
==================================  ==============================  ===================  ========

Cameras that go silent. A camera with no cloud for ``camera_timeout`` seconds (wall clock; for
one never heard, from the first cloud of any camera) is *stale*: the sets are assembled from the
other cameras only, so they do not wait for it (a set still short of a live camera is emitted
once a cloud arrives more than ``slop + timeout`` after its first stamp,
:mod:`~fivesix_tracking.set_assembler`).
Its first cloud after that takes it back. Either change is logged, and reported at once on
``/fivesix/status``; ``/diagnostics`` has one status per camera (``fusion: <camera>``: state
``ok`` / ``waiting`` / ``stale``, rate, seconds since its last cloud) and a summary
(``fusion``). Sets come out in stamp order; a cloud of a frame already published is dropped.

``/fivesix/status`` JSON, per published set::

    {"node": "fusion", "event": "set", "stamp_ns": .., "cameras": [fused cameras],
     "missing_cameras": [configured, not in this set], "stale_cameras": [..],
     "points": N, "points_merged": M, "fuse_ms": .., "rate_hz": .., "skipped_busy": ..}

(``rate_hz``: sets fused per second over the last 5 s, the effective rate; ``skipped_busy``:
sets dropped so far because a newer one was waiting, see below)

and on a change ``{"node": "fusion", "event": "camera_stale" | "camera_back", "camera": ..,
"stamp_ns": .., "active_cameras": [..], "stale_cameras": [..]}``.

The clouds come in raw (:mod:`.raw`: CDR bytes read through numpy views) and the fused cloud
goes out pre-serialized; ``fuse_cpu_ms_mean`` in ``/diagnostics`` is the fusion call's own CPU.

Bad input never ends the node. Bytes that do not decode as a PointCloud2, a cloud with a bad field
layout (no float32 x/y/z, a field beyond point_step), truncated data, or in a frame other than its
camera's ``<base_name>_ir_optical_frame`` (fused with that camera's extrinsics its points would
land in the wrong place; an empty frame_id is taken as the camera's) is dropped with one throttled
warning and counted (``dropped_bad_messages`` in ``/diagnostics``, per camera and in the summary);
its camera counts as not heard. NaN or inf points are left out of their cloud, which is fused
without them (``nonfinite_points`` per camera, ``dropped_nonfinite_points`` in the summary, a
throttled warning). An empty cloud is valid: that camera sees nobody, and it is fused as zero
points (the set names it among its ``cameras``).

Spoofing (issue 15; the wheels' Fast DDS has no security plugins): each camera's topic may be
published only by ``expected_input_publishers`` (``segmenter_{camera}``), looked up in the ROS
graph on its clouds (at most every 0.1 s) and every second. While another node publishes there,
no cloud of that topic is fused (which publisher sent a message cannot be told, so none is
trusted; ``dropped_spoofed``): the rogue can neither inject points nor starve the other
cameras (its stamps never reach the sets), the camera goes stale and is fused without, and it
is an ERROR in the log, on ``/fivesix/status`` (``unexpected_publisher`` with the names, then
``publishers_ok``; ``spoofed_cameras`` in every set) and in ``/diagnostics``. A rogue that takes
the segmenter's own node name is not caught by this: that takes SROS2 (README).

Sets are fused in a worker thread, in stamp order: a set emitted while the previous one is
still being fused replaces the one waiting (``skipped_busy``), so an overloaded machine skips
sets instead of queueing stale ones.

Parameters (read-only): ``slop``, ``timeout``, ``max_future``, ``camera_timeout`` (s), ``min_cameras``,
``diagnostics_period``, ``log_throttle`` (s), ``expected_input_publishers``, and every field of
:class:`~fivesix_tracking.fusion.FusionConfig` under its own name (``voxel_size_m``,
``outlier_filter``, ...); ``workcell_frame`` and the camera table come from the ``/**`` block.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections import deque
from functools import partial
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from ..fusion import CloudFusion, FusionConfig, FusionError
from ..set_assembler import SetAssembler
from ..set_fusion import SetFusion
from ..stamp_restart import StampRestart
from ..topic_guard import TopicGuard
from . import msgs, raw
from .qos import RELIABLE_QOS
from ..warm_up import warm_up_fusion
from .runtime import (FivesixNode, Param, ParameterError, drop_bad_messages, reject_unknown_parameters, run_node,
                      warm_up_kernels)
from .workers import LatestWorker, RateWindow

NODE_NAME = "fusion"
NS_PER_S = 1_000_000_000
OUT_TOPIC = "/fivesix/person/points"
STATUS_TOPIC = "/fivesix/status"
CHECK_PERIOD_S = 0.1  # how often camera silence is checked

PARAMS = (
    Param("workcell_frame", "workcell", "frame of the fused cloud (the camera table's target)",
          check=bool, expected="a frame name"),
    Param("slop", 0.1, "clouds whose stamps lie within this of a set's first stamp join it (s)",
          check=lambda v: 0 < v <= 10, expected="seconds in (0, 10]"),
    Param("timeout", 0.05, "a set short of a live camera is emitted once a cloud arrives this long "
          "after slop (s)", check=lambda v: 0 <= v <= 10, expected="seconds in [0, 10]"),
    Param("max_future", 0.5, "a cloud stamped more than this (s) ahead of the node's clock is dropped and "
          "counted (a rogue or a wrong clock must not open sets in the future)", check=lambda v: v > 0,
          expected="seconds > 0"),
    Param("camera_timeout", 1.0, "a camera silent this long (wall s) is fused without and reported stale",
          check=lambda v: v > 0, expected="seconds > 0"),
    Param("min_cameras", 1, "sets with fewer cameras are dropped", check=lambda v: v >= 1,
          expected="an integer >= 1"),
    Param("diagnostics_period", 1.0, "seconds between /diagnostics messages",
          check=lambda v: v > 0, expected="seconds > 0"),
    Param("log_throttle", 5.0, "at most one warning per this many seconds per kind",
          check=lambda v: v >= 0, expected="seconds >= 0"),
    Param("expected_input_publishers", ["segmenter_{camera}"], "the only nodes that may publish a camera's "
          "person cloud ({camera}: the camera's name); while another one does, that camera is not fused and it is "
          "reported as an error (empty: not checked)", type=Parameter.Type.STRING_ARRAY),
)
GUARD_RECHECK_S = 0.1  # a camera's publishers are looked up again at most this often (on its clouds)
GUARD_PERIOD_S = 1.0  # ... and at least this often (timer)

FUSION_DESCRIPTIONS = {
    "voxel_size_m": "voxel-grid edge before/after the outlier filter (m; 0 = no voxel grid)",
    "voxel_first": "voxel grid before the outlier filter (cheaper) instead of after",
    "outlier_filter": "statistical outlier filter (Matlab pcdenoise)",
    "outlier_k": "neighbours of the outlier filter (pcdenoise NumNeighbors)",
    "outlier_std_ratio": "outlier threshold in standard deviations (pcdenoise Threshold)",
    "knn_cell_m": "k-NN grid cell (m; 0 = automatic)",
    "knn_max_search_m": "k-NN search radius (m); fewer neighbours that close mark an outlier",
}


def fusion_params() -> tuple[Param, ...]:
    """One parameter per :class:`FusionConfig` field, its default the core's."""
    base = FusionConfig()
    return tuple(Param(f.name, getattr(base, f.name), FUSION_DESCRIPTIONS.get(f.name, f"FusionConfig.{f.name}"))
                 for f in dataclasses.fields(FusionConfig))


class FusionNode(FivesixNode):
    """Cross-camera sets, fused (see the module docstring)."""

    NODE_NAME = NODE_NAME

    def __init__(self, *, context: Context | None = None, cli_args: list[str] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(NODE_NAME, context=context, cli_args=cli_args, **kwargs)
        self.p = p = self.declare_params(PARAMS)
        fparams = self.declare_params(fusion_params())
        self.cameras = self.declare_camera_table()
        reject_unknown_parameters(self)
        if p.min_cameras > len(self.cameras):
            raise ParameterError(f"parameter 'min_cameras': expected at most the {len(self.cameras)} cameras "
                                 f"of the table, got {p.min_cameras}")
        try:
            config = FusionConfig.from_dict(vars(fparams))
            self.fusion = CloudFusion({c.name: c.T_world_cam for c in self.cameras}, config)
        except FusionError as exc:
            key, _, what = str(exc).partition(": ")
            raise ParameterError(f"parameter '{key.removeprefix('fusion.')}': {what}" if what else str(exc)) from None
        self.order = [c.name for c in self.cameras]
        self.set_fusion = SetFusion(self.fusion, self.order)
        self.restart = StampRestart()
        self.by_name = {c.name: c for c in self.cameras}
        warm_up_kernels(self, lambda: warm_up_fusion(self.fusion))
        self.slop_ns = int(p.slop * NS_PER_S)
        self.timeout_ns = int(p.timeout * NS_PER_S)
        started = time.monotonic()
        self.last_seen: dict[str, float | None] = {c: None for c in self.order}
        self.rates = {c: RateWindow() for c in self.order}
        self.active: set[str] = set(self.order)
        self.started = started
        self.first_cloud_at: float | None = None  # the silence of a camera never heard counts from here
        self.assembler: SetAssembler | None = None
        self.last_members_ns: int | None = None  # latest cloud stamp of the last published set
        self.last_in_ns = 0
        self.sets = RateWindow()
        self.fuse_ms: deque[float] = deque(maxlen=100)
        self.fuse_cpu_ms: deque[float] = deque(maxlen=100)  # the core call's own CPU (thread time)
        self.last_set: dict[str, Any] = {}
        self.dropped_late = 0
        self.dropped_future = 0
        self.dropped_incomplete = 0
        self.nonfinite = {c: 0 for c in self.order}  # points left out of the clouds: NaN or inf
        self.fuse_errors = 0
        self.worker = LatestWorker(self._fuse, "fuse", self._fuse_failed)
        self._rebuild()
        # spoofing (issue 15): who publishes each camera's cloud (the ROS graph API)
        patterns = [w for w in p.expected_input_publishers if w]
        try:
            self.input_guards = {c.name: TopicGuard(f"/{c.base_name}/person/points",
                                                    [w.format(camera=c.name) for w in patterns])
                                 for c in self.cameras} if patterns else {}
        except (KeyError, IndexError, ValueError) as exc:
            raise ParameterError(f"parameter 'expected_input_publishers': node names with at most {{camera}} in them, "
                                 f"got {list(p.expected_input_publishers)!r} ({type(exc).__name__}: {exc})") from None
        self.spoofed: dict[str, str] = {}  # camera -> the guard's complaint, while it lasts
        self.guard_checked: dict[str, float] = {}  # camera -> monotonic s of its last look-up
        self.dropped_spoofed = {c: 0 for c in self.order}

        self.pub = self.create_publisher(PointCloud2, OUT_TOPIC, RELIABLE_QOS)
        self.pub_status = self.create_publisher(String, STATUS_TOPIC, RELIABLE_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        self._callbacks = []
        for cam in self.cameras:
            topic = f"/{cam.base_name}/person/points"
            cb = drop_bad_messages(self, topic, partial(self.on_cloud, cam.name, topic), p.log_throttle)
            self._callbacks.append(cb)
            self.create_subscription(PointCloud2, topic, cb, RELIABLE_QOS, raw=True)  # CDR bytes: nodes/raw.py
        self.create_timer(CHECK_PERIOD_S, self.check_cameras)
        self.create_timer(p.diagnostics_period, self.publish_diagnostics)
        if self.input_guards:
            self.create_timer(GUARD_PERIOD_S, self.check_publishers)
        self.get_logger().info(
            f"fusing {', '.join(self.order)} into {OUT_TOPIC} (frame {p.workcell_frame}; slop {p.slop:g} s, "
            f"timeout {p.timeout:g} s, camera timeout {p.camera_timeout:g} s)")

    # ------------------------------------------------------------------ sets
    def _rebuild(self) -> None:
        """Publish what the current assembler holds, then assemble over the active cameras."""
        if self.assembler is not None:
            for s in self.assembler.flush():
                self._publish_set(s)
            self._count_drops()
        cams = [c for c in self.order if c in self.active]
        self.assembler = (SetAssembler(cams, self.slop_ns, self.timeout_ns, min(self.p.min_cameras, len(cams)))
                          if cams else None)

    def _count_drops(self) -> None:
        a = self.assembler
        if a is not None:
            self.dropped_late += a.dropped_late
            self.dropped_incomplete += a.dropped_incomplete
            a.dropped_late = a.dropped_incomplete = 0

    def on_cloud(self, camera: str, topic: str, data: bytes) -> None:
        """One camera's person cloud, its CDR bytes (a raw subscription): checked (decodes, frame, finite
        points), noted for the camera's health and added to the open sets; the sets it completes are handed
        to the fusion worker. A restart of the input (stamps going back) resets the sets.

        Raises:
            MessageError: bytes that do not decode, a cloud that cannot be read or is in another frame
                (dropped by the caller).
        """
        if self.input_guards and not self._guard_ok(camera):
            self.dropped_spoofed[camera] += 1  # whose it is cannot be told: none of the topic's clouds is fused
            return
        msg = raw.point_cloud(data, topic)
        xyz, nonfinite = msgs.cloud_to_points(msg, topic, frame_id=self.by_name[camera].frame_id)
        stamp = msgs.header_ns(msg)
        now_ns = self.get_clock().now().nanoseconds
        if now_ns > 0 and stamp > now_ns + int(self.p.max_future * NS_PER_S):  # (sim time before /clock: 0)
            self.dropped_future += 1
            self.get_logger().warning(
                f"{topic}: cloud stamped {(stamp - now_ns) / NS_PER_S:.3f} s ahead of this node's clock "
                f"(> max_future {self.p.max_future:g} s): dropped ({self.dropped_future} so far)",
                throttle_duration_sec=self.p.log_throttle)
            return
        if nonfinite:
            self.nonfinite[camera] += nonfinite
            self.get_logger().warning(
                f"{topic}: {nonfinite} of {nonfinite + len(xyz)} points NaN or inf, left out "
                f"({sum(self.nonfinite.values())} so far)", throttle_duration_sec=self.p.log_throttle)
        now = time.monotonic()
        if self.first_cloud_at is None:
            self.first_cloud_at = now
        self.last_seen[camera] = now
        self.rates[camera].add(now)
        back = self.restart.went_back(self.last_members_ns, stamp)
        if back:
            self.get_logger().info(f"{topic}: {StampRestart.text(back)}: sets reset")
            self.last_members_ns = None
            self.assembler = None
            self._rebuild()
        self.last_in_ns = max(self.last_in_ns, stamp)
        if camera not in self.active:
            self.active.add(camera)
            self.get_logger().info(f"{camera} is back: fused again")
            self._rebuild()
            self._publish_change("camera_back", camera)
        if self.last_members_ns is not None and stamp <= self.last_members_ns + self.slop_ns // 2:
            self.dropped_late += 1  # its frame is already published
            return
        assert self.assembler is not None
        for s in self.assembler.add(camera, stamp, xyz):
            self._publish_set(s)

    def _publish_set(self, s: Any) -> None:
        """Hand an emitted set to the fusion worker (sets go out in stamp order, once)."""
        members = self.set_fusion.members(s)  # the table's order: the offline pipeline's
        newest = max(st for st, _ in s.members.values())
        if self.last_members_ns is not None and newest <= self.last_members_ns:
            self.dropped_late += 1
            return
        self.last_members_ns = newest
        self.worker.submit((s.stamp_ns, members, self.stale()))

    def _fuse(self, job: tuple[int, dict[str, np.ndarray], list[str]]) -> None:
        """The core call and the outputs (worker thread)."""
        stamp, members, stale = job
        c0 = time.thread_time()
        fused, seconds = self.set_fusion.fuse(members)
        self.fuse_cpu_ms.append(1000.0 * (time.thread_time() - c0))
        self.fuse_ms.append(1000.0 * seconds)
        self.pub.publish(raw.cloud_xyz(fused.points, stamp, self.p.workcell_frame, OUT_TOPIC))
        self.sets.add()
        cams = [c for c in self.order if c in members]
        self.last_set = {"node": NODE_NAME, "event": "set", "stamp_ns": stamp, "cameras": cams,
                         "missing_cameras": [c for c in self.order if c not in members],
                         "stale_cameras": stale, "spoofed_cameras": [c for c in self.order if c in self.spoofed],
                         "points": len(fused.points),
                         "points_merged": int(fused.n_merged), "fuse_ms": round(self.fuse_ms[-1], 2),
                         "rate_hz": round(self.sets.rate(), 2), "skipped_busy": self.worker.replaced}
        self.pub_status.publish(msgs.json_string(self.last_set))

    def _fuse_failed(self, exc: Exception) -> None:
        self.fuse_errors += 1
        self.get_logger().error(f"fusion failed on a set ({self.fuse_errors} so far): {type(exc).__name__}: {exc}",
                                throttle_duration_sec=self.p.log_throttle or None)

    # ------------------------------------------------------------------ spoofing
    def _guard_ok(self, camera: str, now: float | None = None) -> bool:
        """Whether ``camera``'s person-cloud topic has no publisher but the expected one (looked up
        at most every :data:`GUARD_RECHECK_S`); a change is logged and reported on
        ``/fivesix/status`` (``unexpected_publisher`` / ``publishers_ok``)."""
        now = time.monotonic() if now is None else now
        if now - self.guard_checked.get(camera, -math.inf) < GUARD_RECHECK_S:
            return camera not in self.spoofed
        self.guard_checked[camera] = now
        guard = self.input_guards[camera]
        report = guard.check((i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(guard.topic))
        was = self.spoofed.get(camera)
        if report.ok:
            if was is not None:
                del self.spoofed[camera]
                self.get_logger().info(f"{guard.topic}: only the expected publisher again; {camera} fused again")
                self._publish_change("publishers_ok", camera)
            return True
        text = report.text()
        if text != was:
            self.spoofed[camera] = text
            self.get_logger().error(f"{text}; {camera} is not fused while it lasts (its clouds cannot be told "
                                    "from the other publisher's)")
            self._publish_change("unexpected_publisher", camera, unexpected_publishers=list(report.unexpected))
        return False

    def check_publishers(self) -> None:
        """Look every camera's publishers up (timer: also for a camera whose clouds stopped)."""
        now = time.monotonic()
        for camera in self.input_guards:
            self._guard_ok(camera, now)

    # ------------------------------------------------------------------ camera health
    def stale(self) -> list[str]:
        """The cameras fused without at the moment (silent for ``camera_timeout``), in table order."""
        return [c for c in self.order if c not in self.active]

    def state(self, camera: str) -> str:
        """``camera``'s state: ``stale``, ``waiting`` (never heard) or ``ok``."""
        if camera not in self.active:
            return "stale"
        return "waiting" if self.last_seen[camera] is None else "ok"

    def check_cameras(self) -> None:
        """Mark the cameras silent for more than ``camera_timeout`` stale (timer): they are fused without,
        logged and reported on ``/fivesix/status``."""
        now = time.monotonic()
        if self.first_cloud_at is None:
            return  # nothing heard yet: every camera is waiting (the rig may still be starting)
        gone = [c for c in self.order if c in self.active
                and now - (self.last_seen[c] or self.first_cloud_at) > self.p.camera_timeout]
        if not gone:
            return
        for c in gone:
            self.active.discard(c)
        never = [c for c in gone if self.last_seen[c] is None]
        silent = [c for c in gone if self.last_seen[c] is not None]
        for cams, what in ((silent, "no person cloud"), (never, "no person cloud yet")):
            if cams:
                self.get_logger().warning(f"{', '.join(cams)}: {what} for more than {self.p.camera_timeout:g} s; "
                                          f"fusing without {'it' if len(cams) == 1 else 'them'}")
        self._rebuild()
        for c in gone:
            self._publish_change("camera_stale", c)

    def _publish_change(self, event: str, camera: str, **more: Any) -> None:
        self.pub_status.publish(msgs.json_string({
            "node": NODE_NAME, "event": event, "camera": camera, "stamp_ns": self.last_in_ns,
            "active_cameras": [c for c in self.order if c in self.active], "stale_cameras": self.stale(),
            "spoofed_cameras": [c for c in self.order if c in self.spoofed], **more}))

    def publish_diagnostics(self) -> None:
        """Publish one status per camera and the summary on ``/diagnostics`` (timer)."""
        now = time.monotonic()
        self._count_drops()
        statuses = []
        bad = {c: cb.dropped[0] for c, cb in zip(self.order, self._callbacks)}
        for c in self.order:
            state = self.state(c)
            seen = self.last_seen[c]
            silent = now - (seen if seen is not None else (self.first_cloud_at or self.started))
            level = {"ok": "ok", "waiting": "warn", "stale": "warn"}[state]
            text = {"ok": "fused", "waiting": "no cloud yet",
                    "stale": f"silent for {silent:.1f} s: fused without it"}[state]
            if c in self.spoofed:
                level, text = "error", f"{self.spoofed[c]}: not fused"
            statuses.append(msgs.diagnostic_status(
                f"fusion: {c}", level, text,
                {"state": state, "rate_hz": self.rates[c].rate(now), "silent_s": silent,
                 "clouds": self.rates[c].count, "topic": f"/{self.by_name[c].base_name}/person/points",
                 "dropped_bad_messages": bad[c], "nonfinite_points": self.nonfinite[c],
                 "dropped_spoofed": self.dropped_spoofed[c]},
                hardware_id=self.by_name[c].base_name))
        ms = list(self.fuse_ms)
        stale = self.stale()
        level = "ok" if not stale else ("error" if len(stale) == len(self.order) else "warn")
        text = "all cameras fused" if not stale else f"fusing without {', '.join(stale)}"
        spoofed = [c for c in self.order if c in self.spoofed]
        if spoofed:
            level, text = "error", f"unexpected publisher(s) of {', '.join(spoofed)}: not fused; {text}"
        statuses.append(msgs.diagnostic_status(NODE_NAME, level, text, {
            "sets_published": self.sets.count, "rate_hz": self.sets.rate(now),
            "active_cameras": [c for c in self.order if c in self.active], "stale_cameras": stale,
            "cameras_last_set": self.last_set.get("cameras", []), "points_last_set": self.last_set.get("points", 0),
            "fuse_ms_median": float(np.median(ms)) if ms else math.nan,  # of the last 100 sets
            "fuse_ms_mean": float(np.mean(ms)) if ms else math.nan, "fuse_ms_max": float(np.max(ms)) if ms else math.nan,
            "fuse_cpu_ms_mean": float(np.mean(self.fuse_cpu_ms)) if self.fuse_cpu_ms else math.nan,
            "dropped_late": self.dropped_late, "dropped_incomplete": self.dropped_incomplete,
            "dropped_future": self.dropped_future, "skipped_busy": self.worker.replaced, "fuse_errors": self.fuse_errors,
            "dropped_bad_messages": sum(bad.values()), "dropped_nonfinite_points": sum(self.nonfinite.values()),
            "spoofed_cameras": spoofed, "dropped_spoofed": sum(self.dropped_spoofed.values())}))
        self.pub_diag.publish(msgs.diagnostic_array(statuses, self.last_in_ns))

    def stop(self) -> None:
        """Stop the fusion worker thread."""
        self.worker.stop()


make_node = FusionNode


def main(argv: list[str] | None = None) -> int:
    """Run the fusion node (``argv``: the command line, ``--ros-args`` included); returns the exit code."""
    return run_node(FusionNode, argv)


if __name__ == "__main__":
    sys.exit(main())
