"""``synthetic_workcell``: the four cameras' topics, live from the renderer, at 5 or 30 Hz.

What it publishes, per camera ``B`` of the rig (the topics of :mod:`fivesix_tracking.bag.writer`,
the same as a bag of the same sequence):

==============================  ========================  ============  ===========
topic                           type                      stamp         QoS
==============================  ========================  ============  ===========
``/B/sd/image_depth_rect``      Image 16UC1 (mm)          depth time    sensor data
``/B/sd/camera_info``           CameraInfo                depth time    sensor data
``/B/sd/image_color_rect``      Image bgr8                colour time   sensor data
``/B/sd/points`` (``points``)   PointCloud2, organised    points time   sensor data
``/groundtruth/B/labels``       Image mono8 (synth.labels) depth time   reliable
``/groundtruth/B/depth``        Image 16UC1, noise-free   depth time    reliable
``/groundtruth/joints``         geometry_msgs/PoseArray   true time     reliable
``/groundtruth/observed``       sensor_msgs/JointState    true time     reliable
``/diagnostics``                DiagnosticArray, 1 Hz     now           reliable
==============================  ========================  ============  ===========

Ground truth: ``/groundtruth/joints`` holds the nine true joint centres in DESIGN's joint order
(chest, neck, head, right shoulder/elbow/wrist, left shoulder/elbow/wrist), frame ``workcell``,
positions in metres, identity orientations; its stamp is the frame's true time (mean of the
cameras' depth captures). ``/groundtruth/observed`` has the same stamp, ``name`` = the joint
names and ``position`` = 1.0 where the joint is observed (enough of its limb seen), else 0.0.

Timing: every stream keeps its simulated stamp (per-camera clock offsets, colour 10-60 ms away
from depth, jitter) and its simulated drops (a dropped stream is not published), and goes out at
its simulated receive time on a wall-clock schedule. With ``stamps: live`` (default) stamps are
moved onto this machine's clock (simulated offset from the start of the sequence + the node's
time at the start of playback, + the sequence duration per loop), so ``now - stamp`` downstream
is a real latency; with ``stamps: sequence`` they are the sequence's own (as in its bag, on
2026-01-01), repeated on each loop.

Rendering a four-camera frame takes longer than a 30 Hz period on a 2-core machine (the README
has ``bench/render_bench.py``'s figures): at 30 Hz it cannot keep up. It runs ahead in a background thread into a bounded queue; a publishing thread sends each
frame when it is due. When the renderer falls behind it skips ahead to the first frame it can
still finish on time, and a frame that is ready too late (more than one period) is dropped: both
count as ``frames_dropped_late``. ``/diagnostics`` reports the asked and achieved frame rates,
the drops and the render time, as measured.

Parameters (read-only): ``subject`` (1-5), ``action`` (1-6), ``fps`` (5.0 or 30.0), ``seed``
(-1: the sequence's own), ``points`` (bool, false: the organised clouds quadruple a frame's bytes,
README), ``loop`` (bool, true), ``frames`` (0: the whole sequence), ``rig`` (YAML rig file, empty:
the default four Kinects), ``body`` (mesh | capsules, empty: the skinned mesh), ``realism``
(thesis | clean, empty: thesis; synth.realism), ``stamps`` (live | sequence), ``queue_size`` (frames rendered ahead),
``prefill`` (frames rendered before the first is published, default 2),
``wait_for_subscribers`` / ``delay`` (as the player's).
"""

from __future__ import annotations

import heapq
import math
import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rclpy.context import Context
from rclpy.duration import Duration
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2

from ..bag.writer import CameraTopics
from ..camera import deproject
from ..joints import JOINT_NAMES
from ..synth.timing import EPOCH_NS
from . import msgs
from .qos import RELIABLE_QOS, is_sensor_topic, qos_for_topic
from .runtime import (
    EXIT_FAILED,
    EXIT_OK,
    FivesixNode,
    NodeError,
    Param,
    run_node,
    wait_for_subscribers,
)

NODE_NAME = "synthetic_workcell"
NS = 1_000_000_000
LEAD_S = 0.1  # the schedule starts this long after playback starts: colour can precede a tick
EARLIEST_S = -0.07  # earliest receive time of a frame's streams relative to its tick
PULL_AHEAD_S = 0.2  # frames are taken from the queue this long before their first message is due
JOINTS_TOPIC = "/groundtruth/joints"
OBSERVED_TOPIC = "/groundtruth/observed"
DIAGNOSTICS_TOPIC = "/diagnostics"
WORKCELL_FRAME = "workcell"

PARAMS = (
    Param("subject", 1, "subject 1-5 (height, bone lengths, girth)"),
    Param("action", 1, "action 1-6 (thesis section 4.2; 6 is street clothes)"),
    Param("fps", 5.0, "frame rate: 5 (the thesis protocol) or 30 (live)",
          check=lambda v: v in (5.0, 30.0), expected="5.0 or 30.0"),
    Param("seed", -1, "random seed (-1: the sequence's own)"),
    Param("points", False, "also publish /kinect2_k/sd/points (organised, ~7 MB a camera)"),
    Param("loop", True, "start the sequence again at its end (else exit 0)"),
    Param("frames", 0, "render at most this many frames (0: the whole sequence)",
          check=lambda v: v >= 0, expected="an integer >= 0"),
    Param("rig", "", "YAML rig file replacing the default four cameras (empty: default)"),
    Param("body", "", "the person: mesh (skinned) or capsules (empty: synth.workcell.DEFAULT_BODY, mesh)",
          check=lambda v: v in ("", "mesh", "capsules"), expected="'', 'mesh' or 'capsules'"),
    Param("realism", "", "Kinect v2 effects: thesis or clean (empty: synth.realism.DEFAULT_REALISM, thesis)",
          check=lambda v: v in ("", "thesis", "clean"), expected="'', 'thesis' or 'clean'"),
    Param("stamps", "live", "live: stamps on this machine's clock; sequence: the sequence's own",
          check=lambda v: v in ("live", "sequence"), expected="'live' or 'sequence'"),
    Param("queue_size", 8, "frames rendered ahead at most",
          check=lambda v: v >= 1, expected="an integer >= 1"),
    Param("prefill", 2, "frames rendered before publishing starts (at most queue_size)",
          check=lambda v: v >= 0, expected="an integer >= 0"),
    Param("wait_for_subscribers", 0,
          "before publishing, wait until each camera topic has this many matched subscriptions",
          check=lambda v: v >= 0, expected="an integer >= 0"),
    Param("delay", 0.0, "seconds to wait before publishing (after wait_for_subscribers)",
          check=lambda v: v >= 0, expected="seconds >= 0"),
)


@dataclass(order=True)
class _Item:
    """One message of a frame: when it is due (s after the sequence start) and its stamp."""

    rel_s: float
    seq: int
    topic: str = field(compare=False)
    msg: Any = field(compare=False)
    stamp_ns: int = field(compare=False)  # on the sequence's epoch
    loop: int = field(default=0, compare=False)


@dataclass
class _Bundle:
    """A rendered frame, ready to publish."""

    index: int  # global: loop * n_frames + frame
    loop: int
    items: list[_Item]
    render_s: float


class _Stats:
    """Counters shared by the threads, read by the diagnostics timer."""

    def __init__(self, window_s: float = 5.0) -> None:
        self.lock = threading.Lock()
        self.window_s = window_s
        self.published_at: deque[float] = deque()
        self.frames_published = 0
        self.skipped = 0  # never rendered: the renderer skipped ahead
        self.late = 0  # rendered, but ready more than a period too late
        self.stream_drops = 0  # simulated drops (the sensor model), not our lateness
        self.render_ms: deque[float] = deque(maxlen=50)
        self.publish_delay_ms: deque[float] = deque(maxlen=500)  # sent - due, per message
        self.loops = 0
        self.started_at: float | None = None
        self.first_publish_at: float | None = None

    def published(self, t: float) -> None:
        with self.lock:
            self.frames_published += 1
            self.published_at.append(t)
            if self.first_publish_at is None:
                self.first_publish_at = t
            while self.published_at and self.published_at[0] < t - self.window_s:
                self.published_at.popleft()

    def achieved_hz(self, now: float) -> float:
        with self.lock:
            if self.started_at is None:
                return 0.0
            while self.published_at and self.published_at[0] < now - self.window_s:
                self.published_at.popleft()
            span = min(self.window_s, now - self.started_at)
            return len(self.published_at) / span if span > 0.5 else 0.0


class SyntheticWorkcellNode(FivesixNode):
    """Publishes a rendered sequence live (see the module docstring)."""

    NODE_NAME = NODE_NAME

    def __init__(self, *, context: Context | None = None, cli_args: list[str] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(NODE_NAME, context=context, cli_args=cli_args, **kwargs)
        self._created = time.monotonic()
        self.params = p = self.declare_params(PARAMS)
        self._wc = self._make_workcell(p)
        seq = self._wc.seq
        self._n = seq.n_frames
        self._fps = float(p.fps)
        self._pubs: dict[str, Any] = {}
        self._cam_topics: dict[str, CameraTopics] = {}
        for cam in self._wc.rig:
            t = CameraTopics.for_camera(cam.name)
            self._cam_topics[cam.name] = t
            self._pub(t.depth, Image)
            self._pub(t.camera_info, CameraInfo)
            self._pub(t.color, Image)
            if p.points:
                self._pub(t.points, PointCloud2)
            self._pub(t.labels, Image)
            if getattr(t, "true_depth", ""):
                self._pub(t.true_depth, Image)
        self._pub(JOINTS_TOPIC, PoseArray)
        self._pub(OBSERVED_TOPIC, JointState)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE_QOS)
        self._stats = _Stats()
        self._queue: queue.Queue[_Bundle | None] = queue.Queue(maxsize=p.queue_size)
        self._stop = threading.Event()
        self._render_done = threading.Event()
        self._wall0: float | None = None  # monotonic time of sequence t = 0 (set at start)
        self._stamp0_ns = 0
        self._render_est_s = 0.15
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"sequence {seq.name}: {self._n} frames at {self._fps:g} Hz, {len(self._wc.rig)} cameras"
            f"{', with points' if p.points else ''}{', looping' if p.loop else ''}, stamps {p.stamps}"
        )
        self._threads = [
            threading.Thread(target=self._guard(self._render_loop), name="render", daemon=True),
            threading.Thread(target=self._guard(self._publish_loop), name="publish", daemon=True),
        ]
        for th in self._threads:
            th.start()

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _make_workcell(p: Any) -> Any:
        from ..synth.dataset import DatasetError, sequence
        from ..synth.rig import RigError, default_rig, load_rig
        from ..synth.workcell import Workcell

        try:
            seq = sequence(p.subject, p.action, fps=p.fps, seed=None if p.seed < 0 else p.seed,
                           n_frames=p.frames or None)
            rig = load_rig(p.rig) if p.rig else default_rig()
        except (DatasetError, RigError, FileNotFoundError) as exc:
            raise NodeError(str(exc)) from None
        if p.frames:
            seq.n_frames = min(seq.n_frames, p.frames)
        if p.body:  # else the Sequence's default (the skinned mesh)
            seq.body = p.body
        seq.realism = p.realism or None  # None: synth.realism.DEFAULT_REALISM
        return Workcell(seq, rig)

    def _pub(self, topic: str, cls: Any) -> None:
        self._pubs[topic] = self.create_publisher(cls, topic, qos_for_topic(topic))

    def _guard(self, fn: Any) -> Any:
        def run() -> None:
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - one line, end the process
                if not self._stop.is_set():
                    self.request_exit(EXIT_FAILED, f"{fn.__name__} failed: {type(exc).__name__}: {exc}")
        run.__name__ = fn.__name__
        return run

    # ------------------------------------------------------------------ rendering thread
    def _next_index(self, wanted: int) -> int:
        """The frame to render next: ``wanted``, or later if it could not be ready in time."""
        wall0 = self._wall0
        if wall0 is None:
            return wanted
        finish = time.monotonic() + 1.2 * self._render_est_s
        # earliest frame whose first message is due after we can finish it
        g = math.ceil((finish - wall0 - LEAD_S - EARLIEST_S) * self._fps)
        return max(wanted, g)

    def _render_loop(self) -> None:
        wc, n, loop = self._wc, self._n, bool(self.params.loop)
        it, it_next = None, -1  # a frames() generator and the frame it yields next
        wanted = 0
        while not self._stop.is_set():
            g = self._next_index(wanted)
            if not loop and g >= n:
                skipped = max(0, n - wanted)
                with self._stats.lock:
                    self._stats.skipped += skipped
                break
            with self._stats.lock:
                self._stats.skipped += g - wanted
                self._stats.loops = g // n
            i = g % n
            t0 = time.perf_counter()
            if it is None or it_next != i:
                # Workcell has no random access: frames(start=i) replays the tools from frame 0
                # (about 0.3 ms a frame), which the render-time estimate includes.
                it = wc.frames(start=i)
            frame = next(it, None)
            it_next = i + 1
            if frame is None:  # pragma: no cover - n_frames and frames() disagree
                raise NodeError(f"renderer ended at frame {i} of {n}")
            bundle = self._bundle(frame, g)
            dt = time.perf_counter() - t0
            bundle.render_s = dt
            self._render_est_s = dt if self._stats.frames_published == 0 else 0.7 * self._render_est_s + 0.3 * dt
            with self._stats.lock:
                self._stats.render_ms.append(1000 * dt)
            while not self._stop.is_set():
                try:
                    self._queue.put(bundle, timeout=0.1)
                    break
                except queue.Full:
                    continue
            wanted = g + 1
        self._render_done.set()
        if not self._stop.is_set():
            self._put_end()

    def _put_end(self) -> None:
        while not self._stop.is_set():
            try:
                self._queue.put(None, timeout=0.1)
                return
            except queue.Full:
                continue

    def _bundle(self, f: Any, g: int) -> _Bundle:
        """Every message of one rendered frame, with its due time and stamp (not yet set)."""
        items: list[_Item] = []
        epoch = EPOCH_NS

        def add(recv_ns: int, topic: str, msg: Any, stamp_ns: int) -> None:
            items.append(_Item((recv_ns - epoch) / NS, len(items), topic, msg, stamp_ns))

        drops = 0
        depth_recv: list[int] = []
        for cam in f.cameras:
            t = self._cam_topics[cam.camera]
            fid = cam.frame_id
            if cam.depth_time is not None:
                st = cam.depth_time
                depth_recv.append(st.recv_ns)
                add(st.recv_ns, t.depth, msgs.array_to_image(cam.depth, "16UC1", st.stamp_ns, fid, t.depth),
                    st.stamp_ns)
                add(st.recv_ns, t.camera_info,
                    msgs.intrinsics_to_camera_info(cam.intrinsics, st.stamp_ns, fid, t.camera_info), st.stamp_ns)
                add(st.recv_ns, t.labels, msgs.array_to_image(cam.labels, "mono8", st.stamp_ns, fid, t.labels),
                    st.stamp_ns)
                true_depth = getattr(cam, "true_depth", None)
                if true_depth is not None and t.true_depth in self._pubs:
                    add(st.recv_ns, t.true_depth,
                        msgs.array_to_image(true_depth, "16UC1", st.stamp_ns, fid, t.true_depth), st.stamp_ns)
            else:
                drops += 1
            if cam.color_time is not None:
                st = cam.color_time
                add(st.recv_ns, t.color, msgs.array_to_image(cam.color, "bgr8", st.stamp_ns, fid, t.color),
                    st.stamp_ns)
            else:
                drops += 1
            if self.params.points:
                if cam.points_time is not None:
                    st = cam.points_time
                    cloud = msgs.xyz_to_cloud(deproject(cam.depth, cam.intrinsics), st.stamp_ns, fid, t.points,
                                              bgr=cam.color)
                    add(st.recv_ns, t.points, cloud, st.stamp_ns)
                else:
                    drops += 1
        # ground truth goes out with the frame's last depth image
        gt_recv = max(depth_recv) if depth_recv else f.stamp_ns
        add(gt_recv, JOINTS_TOPIC, msgs.joints_to_pose_array(f.joints, f.stamp_ns, WORKCELL_FRAME, JOINTS_TOPIC),
            f.stamp_ns)
        add(gt_recv, OBSERVED_TOPIC, msgs.observed_to_joint_state(f.observed, f.stamp_ns, JOINT_NAMES,
                                                                   OBSERVED_TOPIC), f.stamp_ns)
        with self._stats.lock:
            self._stats.stream_drops += drops
        items.sort()
        return _Bundle(g, g // self._n, items, 0.0)

    # ------------------------------------------------------------------ publishing thread
    def _publish_loop(self) -> None:
        p = self.params
        camera_pubs = [pub for t, pub in self._pubs.items() if is_sensor_topic(t)]
        if not wait_for_subscribers(camera_pubs, p.wait_for_subscribers, self._stop,
                                    self.get_logger().info):
            return
        while (not self._stop.is_set() and self._queue.qsize() < min(p.prefill, p.queue_size, self._n)
               and not self._render_done.is_set()):
            self._stop.wait(0.02)
        if p.delay > 0 and self._stop.wait(p.delay):
            return
        self._stamp0_ns = self.get_clock().now().nanoseconds + int(LEAD_S * NS)
        self._wall0 = time.monotonic()
        with self._stats.lock:
            self._stats.started_at = self._wall0
        if not self._publish_scheduled():
            return
        # reliable subscribers acknowledge at once unless a sample needs repair; best-effort
        # samples get a moment to leave the writer's queue
        deadline = time.monotonic() + 1.0
        for t, pub in self._pubs.items():
            left = deadline - time.monotonic()
            if not is_sensor_topic(t) and left > 0:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * NS)))
        self._stop.wait(0.2)
        s = self._stats
        self.request_exit(EXIT_OK, f"published {s.frames_published} frames; {s.skipped + s.late} dropped "
                                   f"because rendering was late")

    def _publish_scheduled(self) -> bool:
        """Publish every queued frame's messages at their due times, until the end of the
        sequence (True) or a stop (False).

        A frame's messages spread over about 130 ms (colour up to 60 ms before depth, transport
        up to 30 ms), more than a 30 Hz period: frames are taken from the queue a little ahead
        (``PULL_AHEAD_S``) and their messages merged in due-time order. A frame whose first
        message is more than a period overdue when it is taken is dropped (rendering was late).
        """
        assert self._wall0 is not None
        period = 1.0 / self._fps
        loop_s = self._n / self._fps
        heap: list[tuple[float, int, int, _Item]] = []  # (due, order, frame, item)
        left: dict[int, int] = {}  # frame -> messages not yet published
        newest_due = -math.inf  # first due time of the newest frame taken
        order = 0
        ended = False
        delays: list[float] = []
        while not self._stop.is_set():
            now = time.monotonic()
            while not ended and (not heap or newest_due < now + PULL_AHEAD_S):
                try:
                    b = self._queue.get(block=not heap, timeout=0.1)
                except queue.Empty:
                    break
                if b is None:
                    ended = True
                    break
                base = self._wall0 + LEAD_S + b.loop * loop_s
                first_due = base + b.items[0].rel_s
                if time.monotonic() > first_due + period:
                    with self._stats.lock:
                        self._stats.late += 1
                    continue
                newest_due = first_due
                left[b.index] = len(b.items)
                for item in b.items:
                    heapq.heappush(heap, (base + item.rel_s, order, b.index, item))
                    order += 1
                    item.loop = b.loop
            if not heap:
                if ended:
                    return True
                continue
            due, _, index, item = heap[0]
            wait = due - time.monotonic()
            if wait > 0:
                self._stop.wait(min(wait, 0.05))
                continue
            heapq.heappop(heap)
            self._set_stamp(item, item.loop)
            self._pubs[item.topic].publish(item.msg)
            delays.append(1000 * (time.monotonic() - due))
            left[index] -= 1
            if left[index] == 0:
                del left[index]
                with self._stats.lock:
                    self._stats.publish_delay_ms.extend(delays)
                delays.clear()
                self._stats.published(time.monotonic())
        return False

    def _set_stamp(self, item: _Item, loop: int) -> None:
        if self.params.stamps == "live":
            ns = self._stamp0_ns + (item.stamp_ns - EPOCH_NS) + int(round(loop * self._n * NS / self._fps))
        else:
            ns = item.stamp_ns
        item.msg.header.stamp = msgs.ns_to_stamp(ns, item.topic)

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self) -> DiagnosticStatus:
        """The renderer's health as one DiagnosticStatus (also what ``/diagnostics`` carries)."""
        s = self._stats
        now = time.monotonic()
        achieved = s.achieved_hz(now)
        with s.lock:
            render = list(s.render_ms)
            delay = list(s.publish_delay_ms)
            values = {
                "target_hz": f"{self._fps:g}",
                "achieved_hz": f"{achieved:.2f}",
                "frames_published": str(s.frames_published),
                "frames_dropped_late": str(s.skipped + s.late),
                "frames_skipped_by_renderer": str(s.skipped),
                "frames_ready_too_late": str(s.late),
                "render_ms_mean": f"{np.mean(render):.1f}" if render else "nan",
                "render_ms_max": f"{np.max(render):.1f}" if render else "nan",
                "publish_delay_ms_p95": f"{np.percentile(delay, 95):.1f}" if delay else "nan",
                "publish_delay_ms_max": f"{np.max(delay):.1f}" if delay else "nan",
                "first_frame_after_s": (f"{s.first_publish_at - self._created:.2f}"
                                        if s.first_publish_at is not None else "nan"),
                "queue": f"{self._queue.qsize()}/{self.params.queue_size}",
                "loops": str(s.loops),
                "simulated_stream_drops": str(s.stream_drops),
                "sequence": self._wc.seq.name,
                "frames_in_sequence": str(self._n),
                "points": str(bool(self.params.points)).lower(),
            }
            started = s.started_at is not None
        st = DiagnosticStatus()
        st.name = f"{self.get_name()}: live rendering"
        st.hardware_id = "synthetic_workcell"
        if not started:
            st.level, st.message = DiagnosticStatus.OK, "starting: rendering ahead"
        elif achieved < 0.9 * self._fps and now - (s.started_at or now) > 2.0:
            st.level = DiagnosticStatus.WARN
            st.message = (f"{achieved:.1f} of {self._fps:g} Hz: rendering takes "
                          f"{values['render_ms_mean']} ms a frame")
        else:
            st.level, st.message = DiagnosticStatus.OK, f"{achieved:.1f} of {self._fps:g} Hz"
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        return st

    def _publish_diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [self.diagnostics()]
        self._diag_pub.publish(arr)

    def stop(self) -> None:
        """Stop the rendering threads (waiting up to 5 s each)."""
        self._stop.set()
        for th in getattr(self, "_threads", []):
            if th is not threading.current_thread():
                th.join(timeout=5.0)


make_node = SyntheticWorkcellNode


def main(argv: list[str] | None = None) -> int:
    """``synthetic_workcell_node [--ros-args -p fps:=30.0 ...]``; returns the exit code."""
    return run_node(SyntheticWorkcellNode, argv)


if __name__ == "__main__":
    sys.exit(main())
