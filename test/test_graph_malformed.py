"""Malformed input to the algorithm nodes, each in its own process, fed from here (issue 5).

One segmenter (kinect2_1, colour mode, ``use_points``), fusion and the tracker run side by side,
each on topics only this probe publishes (the segmenter's and fusion's outputs are remapped, so
no node feeds another). Each gets good messages and every kind of bad one, and must log the bad
one in one line naming the topic and what is wrong, count it in ``/diagnostics``, stay alive and
go on producing output:

* segmenter: truncated depth and colour images, camera_info with a zero or NaN K, organised
  clouds with no z, float64 x, a field beyond point_step, truncated data, the wrong size; NaN
  points (pixels without depth) are normal, not an error;
* fusion (``/<cam>/person/points``): an empty cloud (fused as a camera that sees nobody), NaN/inf
  points (left out, counted), bad layouts, truncated data, a camera's cloud in another camera's
  frame (dropped);
* tracker (``/fivesix/person/points``): the same, an empty cloud giving every joint missing.

``log_throttle`` is 0 here so every drop is logged and each line can be checked; deadlines, never
fixed sleeps.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import String

from fivesix_tracking.camera import deproject
from fivesix_tracking.joints import JOINT_NAMES
from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.qos import reliable_qos, sensor_qos
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, Probe, stop_all, use_node_shm_profile

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

use_node_shm_profile()  # set when collected: before this process's first participant

PARAMS_FILE = Path(__file__).resolve().parents[1] / "config" / "workcell.yaml"
NODES = "fivesix_tracking.nodes."
CAMERAS = [f"kinect2_{k}" for k in (1, 2, 3, 4)]
DEADLINE = 45.0
SEG_OUT = "/malformed/segmenter/points"
FUSION_OUT = "/malformed/fusion/points"
DEPTH, COLOUR, INFO, POINTS = (f"/kinect2_1/sd/{t}" for t in ("image_depth_rect", "image_color_rect", "camera_info",
                                                             "points"))
PERSON = "/kinect2_1/person/points"
FUSED = "/fivesix/person/points"
SEG_DIAG = "segmenter_kinect2_1: kinect2_1"
FRAME_NS = 200_000_000


def statuses(arr: DiagnosticArray) -> dict[str, dict[str, str]]:
    return {st.name: msgs.diagnostic_values(st) for st in arr.status}


def status_json(store: list, node: str, heartbeats: bool = False) -> list[dict]:
    """The JSON statuses of ``node``: one per output; the tracker's heartbeats (sent while no
    output goes out) only with ``heartbeats`` or when they announce an event."""
    return [d for d in (json.loads(m.data) for m in store)
            if d.get("node") == node and (heartbeats or not d.get("heartbeat") or d.get("event"))]


def with_fields(msg: PointCloud2, **changes) -> PointCloud2:
    """``msg`` with fields changed (``x={"datatype": 8}``) or removed (``z=None``)."""
    fields = []
    for f in msg.fields:
        if f.name in changes and changes[f.name] is None:
            continue
        kw = {"name": f.name, "offset": f.offset, "datatype": f.datatype, "count": f.count,
              **(changes.get(f.name) or {})}
        fields.append(PointField(**kw))
    msg.fields = fields
    return msg


def truncated(msg, keep: float = 0.5):
    """``msg`` with only the first share ``keep`` of its data."""
    msg.data = bytes(msg.data)[: int(len(msg.data) * keep)]
    return msg


class Rig:
    """The three nodes and the probe that feeds and hears them."""

    def __init__(self, workdir: Path) -> None:
        from fivesix_tracking.synth.dataset import sequence
        from fivesix_tracking.synth.workcell import Workcell

        self.probe = p = Probe(name="malformed_probe")
        self.procs: dict[str, NodeProcess] = {}
        try:
            self._start(workdir)
            # one rendered kinect2_1 frame (while the nodes start), sent again under new stamps
            f = next(iter(Workcell(sequence(1, 1, fps=5.0, n_frames=1)).frames(stop=1)))
        except BaseException:
            self.close()
            raise
        self.frame = {c.camera: c for c in f.cameras}["kinect2_1"]
        self.next_ns = time.time_ns()

    def _start(self, workdir: Path) -> None:
        p = self.probe
        self.seg_out = p.subscribe(SEG_OUT, PointCloud2)
        self.fused = p.subscribe(FUSION_OUT, PointCloud2)
        self.joints = p.subscribe("/fivesix/joints", PoseArray)
        self.status = p.subscribe("/fivesix/status", String, depth=500)
        self.diag = p.subscribe("/diagnostics", DiagnosticArray, depth=500)
        node = p.node
        self.seg_pub = {t: node.create_publisher(cls, t, sensor_qos(5))
                        for t, cls in ((DEPTH, Image), (COLOUR, Image), (INFO, CameraInfo), (POINTS, PointCloud2))}
        self.cloud_pub = {c: node.create_publisher(PointCloud2, f"/{c}/person/points", reliable_qos(20))
                          for c in CAMERAS}
        self.tracker_pub = node.create_publisher(PointCloud2, FUSED, reliable_qos(20))
        common = ["--params-file", str(PARAMS_FILE)]
        self.procs.update({
            "segmenter": NodeProcess.module(NODES + "segmenter_node", [
                *common, "-r", "__node:=segmenter_kinect2_1", "-r", f"{PERSON}:={SEG_OUT}", "-p", "camera:=kinect2_1",
                "-p", "segmenter_kinect2_1:segmenter.use_points:=true",
                "-p", "segmenter_kinect2_1:segmenter.publish_mask:=false",
                "-p", "segmenter_kinect2_1:segmenter.log_throttle:=0.0",
                "-p", "segmenter_kinect2_1:segmenter.diagnostics_period:=0.2"], workdir, "segmenter"),
            "fusion": NodeProcess.module(NODES + "fusion_node", [
                *common, "-r", f"{FUSED}:={FUSION_OUT}", "-p", "fusion:camera_timeout:=60.0",
                # the probe publishes the person clouds here (fusion's guard expects segmenter_<camera>)
                "-p", "fusion:expected_input_publishers:=[malformed_probe]",
                # the rig's stamps run ahead of the clock a frame a message (as for the tracker below)
                "-p", "fusion:max_future:=1000.0",
                "-p", "fusion:log_throttle:=0.0", "-p", "fusion:diagnostics_period:=0.2"], workdir, "fusion"),
            "tracker": NodeProcess.module(NODES + "tracker_node", [
                *common, "-p", "tracker:input_timeout:=60.0", "-p", "tracker:log_throttle:=0.0",
                # the rig's stamps run ahead of the clock a frame a message: no fail-safe age limit here
                "-p", "tracker:max_future:=1000.0",
                "-p", "tracker:diagnostics_period:=0.2"], workdir, "tracker"),
        })

    def alive(self) -> None:
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                pytest.fail(f"{name} exited with {proc.poll()}:\n{proc.stderr[-3000:]}")

    def spin_until(self, cond, what: str, timeout: float = DEADLINE) -> None:
        self.probe.spin_until(cond, timeout, what, also=self.alive)

    def stamp(self) -> int:
        """A fresh stamp, a frame after the last one."""
        self.next_ns = max(self.next_ns + FRAME_NS, time.time_ns())  # on this clock: real latencies
        return self.next_ns

    def diag_values(self, name: str) -> dict[str, str]:
        """The latest /diagnostics values of status ``name`` ({} before the first)."""
        for arr in reversed(self.diag):
            s = statuses(arr)
            if name in s:
                return s[name]
        return {}

    def count(self, name: str, key: str) -> int:
        return int(self.diag_values(name).get(key, 0))

    def close(self) -> dict[str, int]:
        try:
            return stop_all(self.procs)
        finally:
            self.probe.close()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    r = Rig(tmp_path_factory.mktemp("malformed"))
    try:
        pubs = [*r.seg_pub.values(), *r.cloud_pub.values(), r.tracker_pub]
        r.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs) and all(
            s.get_publisher_count() > 0 for s in r.probe.subs.values()), "the three nodes to match the probe")
        yield r
    finally:
        codes = r.close()
        for name, proc in r.procs.items():
            assert codes[name] == 0, (name, proc.stderr[-3000:])
            assert "Traceback" not in proc.stderr, (name, proc.stderr[-3000:])


def logged(proc: NodeProcess, text: str) -> bool:
    """Whether ``proc`` logged the one-line drop of ``text``: ``... dropped a message (N so far): <text>``."""
    pattern = re.compile(r"dropped a message \(\d+ so far\): " + re.escape(text) + "$", re.M)
    return pattern.search(proc.stderr) is not None


def assert_logged(proc: NodeProcess, texts: list[str]) -> None:
    for text in texts:
        assert logged(proc, text), (text, proc.stderr.splitlines()[-20:])


# ------------------------------------------------------------------------------ segmenter
def test_segmenter_drops_bad_images_camera_info_and_clouds(rig):
    r = rig
    f = r.frame
    intr = f.intrinsics
    organised = deproject(f.depth, intr)  # NaN where the depth is 0, as a Kinect cloud is
    dt_colour = f.color_time.stamp_ns - f.depth_time.stamp_ns
    dt_points = f.points_time.stamp_ns - f.depth_time.stamp_ns
    fid = f.frame_id

    def depth(stamp):
        return msgs.array_to_image(f.depth, "16UC1", stamp, fid)

    def colour(stamp):
        return msgs.array_to_image(f.color, "bgr8", stamp + dt_colour, fid)

    def info(stamp, k=None):
        m = msgs.intrinsics_to_camera_info(intr, stamp, fid)
        if k is not None:
            m.k = [float(x) for x in k]
        return m

    def points(stamp, xyz=organised):
        return msgs.xyz_to_cloud(xyz, stamp + dt_points, fid, bgr=f.color)

    def good_frame(xyz=organised) -> PointCloud2:
        """Send a whole frame until the segmenter publishes its cloud (best effort: resent under a
        new stamp if it does not come); returns that cloud."""
        deadline = time.monotonic() + DEADLINE
        while True:
            stamp = r.stamp()
            for t, m in ((INFO, info(stamp)), (DEPTH, depth(stamp)), (COLOUR, colour(stamp)),
                         (POINTS, points(stamp, xyz))):
                r.seg_pub[t].publish(m)
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end:
                got = [m for m in r.seg_out if msgs.header_ns(m) == stamp]
                if got:
                    return got[0]
                r.probe.executor.spin_once(timeout_sec=0.05)
                r.alive()
            assert time.monotonic() < deadline, "no person cloud from the segmenter"

    first = good_frame()
    n_good = len(msgs.cloud_to_xyz(first))
    assert n_good > 500  # the clinician is in the frame

    zero_k, nan_k = [0.0] * 9, [np.nan, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1]
    wide = np.ones((1, 10, 3), np.float32)
    cases = [  # (topic, bad message of a fresh stamp, the line it logs)
        (DEPTH, lambda s: truncated(depth(s), 200 / 424),
         f"{DEPTH}: 16UC1 image 512x424 needs step >= 1024 and 434176 bytes, got step 1024 and 204800 bytes"),
        (COLOUR, lambda s: truncated(colour(s), 0.25),
         f"{COLOUR}: bgr8 image 512x424 needs step >= 1536 and 651264 bytes, got step 1536 and 162816 bytes"),
        (INFO, lambda s: info(s, zero_k), f"{INFO}: camera_info has invalid K {zero_k}"),
        (INFO, lambda s: info(s, nan_k), f"{INFO}: camera_info has invalid K {[float(x) for x in nan_k]}"),
        (POINTS, lambda s: with_fields(points(s), z=None),
         f"{POINTS}: cloud has no field 'z' (fields: 'x', 'y', 'rgb')"),
        (POINTS, lambda s: with_fields(points(s), x={"datatype": PointField.FLOAT64}),
         f"{POINTS}: cloud field 'x' is FLOAT64 with count 1, need FLOAT32 with count 1"),
        (POINTS, lambda s: with_fields(points(s), z={"offset": 40}),
         f"{POINTS}: cloud field 'z' at offset 40 does not fit point_step 32"),
        (POINTS, lambda s: truncated(points(s), 0.5),
         f"{POINTS}: cloud payload has 3473408 bytes, 6946816 needed for 424 rows of 16384"),
        (POINTS, lambda s: msgs.xyz_to_cloud(wide, s, fid, bgr=np.zeros((1, 10, 3), np.uint8)),
         f"{POINTS}: expected an organised 512x424 cloud, got 10x1"),
    ]
    seg = r.procs["segmenter"]
    before = r.count(SEG_DIAG, "dropped_bad_messages")
    for topic, make, text in cases:
        deadline = time.monotonic() + DEADLINE
        while not logged(seg, text):  # best effort: resent until the segmenter has logged it
            assert time.monotonic() < deadline, f"the segmenter did not log: {text}"
            r.seg_pub[topic].publish(make(r.stamp()))
            _spin_for(r, lambda: logged(seg, text), 1.0)
    r.spin_until(lambda: r.count(SEG_DIAG, "dropped_bad_messages") >= before + len(cases),
                 "the segmenter's drop count on /diagnostics")

    # the camera_info kept is the last good one: the next frame segments as the first did
    again = good_frame()
    assert len(msgs.cloud_to_xyz(again)) == n_good
    # NaN points are pixels without depth: no point there, not an error (the top half here)
    holes = organised.copy()
    holes[:212] = np.nan
    half = good_frame(holes)
    pts = msgs.cloud_to_xyz(half)  # (it came: the sync had the cloud, so it was not dropped)
    assert np.isfinite(pts).all() and 0 < len(pts) < n_good
    assert r.diag_values(SEG_DIAG)["camera_info"] == "true"
    assert r.procs["segmenter"].poll() is None


def _spin_for(r: Rig, cond, seconds: float) -> None:
    """Spin until ``cond()`` or ``seconds`` passed (not an assertion: a best-effort wait)."""
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end and not cond():
        r.probe.executor.spin_once(timeout_sec=0.05)
        r.alive()


# ------------------------------------------------------------------------------ fusion
def blob(seed: int, n: int = 300) -> np.ndarray:
    """A person-sized blob 2 m in front of a camera (its optical frame)."""
    rng = np.random.default_rng(seed)
    return (rng.normal(0.0, 0.08, (n, 3)) + [0.0, 0.0, 2.0]).astype(np.float32)


def test_fusion_fuses_empty_clouds_leaves_out_nan_and_drops_bad_ones(rig):
    r = rig
    fid = {c: f"{c}_ir_optical_frame" for c in CAMERAS}
    with_nan = blob(1)
    with_nan[:10] = np.nan
    with_nan[10:15, 1] = np.inf
    with_nan[15, 2] = -np.inf

    def good(c, s):
        return msgs.xyz_to_cloud(blob(s % 1000 + CAMERAS.index(c)), s, fid[c])

    empty = lambda s: msgs.xyz_to_cloud(np.zeros((0, 3)), s, fid["kinect2_1"])  # noqa: E731
    bad = [  # kinect2_1's cloud of a frame, and the line it logs
        (lambda s: with_fields(good("kinect2_1", s), z=None), f"{PERSON}: cloud has no field 'z' (fields: 'x', 'y')"),
        (lambda s: with_fields(good("kinect2_1", s), x={"datatype": PointField.FLOAT64}),
         f"{PERSON}: cloud field 'x' is FLOAT64 with count 1, need FLOAT32 with count 1"),
        (lambda s: with_fields(good("kinect2_1", s), y={"offset": 12}),
         f"{PERSON}: cloud field 'y' at offset 12 does not fit point_step 12"),
        (lambda s: truncated(good("kinect2_1", s), 0.5), f"{PERSON}: cloud payload has 1800 bytes, 3600 needed for "
                                                         "1 rows of 3600"),
        (lambda s: msgs.xyz_to_cloud(blob(2), s, fid["kinect2_2"]),
         f"{PERSON}: frame 'kinect2_2_ir_optical_frame', expected 'kinect2_1_ir_optical_frame'"),
    ]
    frames = ([("good", lambda s: good("kinect2_1", s), None), ("empty", empty, None),
               ("nan", lambda s: msgs.xyz_to_cloud(with_nan, s, fid["kinect2_1"]), None)]
              + [("bad", make, text) for make, text in bad]
              + [("all_empty", empty, None), ("good", lambda s: good("kinect2_1", s), None)])
    stamps = []

    def sets() -> dict[int, dict]:
        """Published sets by the frame they are of (a set's stamp, the mean of its clouds', is a few
        ns off theirs: float division in SetAssembler)."""
        return {frame_of(s["stamp_ns"]): s for s in status_json(r.status, "fusion") if s["event"] == "set"}

    def frame_of(stamp: int) -> int | None:
        return min(stamps, key=lambda st: abs(st - stamp)) if stamps and min(
            abs(st - stamp) for st in stamps) < 1000 else None

    previous = None
    n_bad = 0
    for k, (kind, make, _) in enumerate(frames):
        s = r.stamp()
        stamps.append(s)
        others = {c: msgs.xyz_to_cloud(np.zeros((0, 3)), s, fid[c]) if kind == "all_empty" else good(c, s)
                  for c in CAMERAS[1:]}
        # A set without kinect2_1 goes out at the next frame's first cloud: sent here alone, so that
        # no two sets wait for the fusion worker at once (the newer would replace the older).
        r.cloud_pub["kinect2_2"].publish(others.pop("kinect2_2"))
        if previous == "bad":
            r.spin_until(lambda: stamps[-2] in sets(), "fusion's set of the frame without kinect2_1")
        r.cloud_pub["kinect2_1"].publish(make(s))
        for c, m in others.items():
            r.cloud_pub[c].publish(m)
        if kind != "bad":  # complete: it goes out at once
            r.spin_until(lambda: s in sets(), f"fusion's set of the {kind} frame")
        else:  # all of this frame heard before the next one (on other topics, it could overtake)
            n_bad += 1
            r.spin_until(lambda: r.count("fusion: kinect2_1", "dropped_bad_messages") == n_bad and all(
                r.count(f"fusion: {c}", "clouds") == k + 1 for c in CAMERAS[2:]), "fusion to hear the bad frame")
        previous = kind
    r.spin_until(lambda: {frame_of(msgs.header_ns(m)) for m in r.fused} >= set(stamps), "every fused cloud")
    fused = {frame_of(msgs.header_ns(m)): m for m in r.fused}
    got = sets()
    for (kind, _, text), st in zip(frames, stamps):
        s = got[st]
        xyz = msgs.cloud_to_xyz(fused[st])
        assert np.isfinite(xyz).all() and fused[st].header.frame_id == "workcell"
        if kind == "bad":  # dropped: the set is the three other cameras
            assert s["cameras"] == CAMERAS[1:] and s["missing_cameras"] == ["kinect2_1"], (text, s)
        else:  # an empty cloud is a camera that sees nobody: fused, as zero points
            assert s["cameras"] == CAMERAS and s["missing_cameras"] == [], (kind, s)
        if kind == "all_empty":
            assert s["points"] == 0 and len(xyz) == 0
        else:
            assert s["points"] == len(xyz) > 100
        assert s["stale_cameras"] == []
    r.spin_until(lambda: r.count("fusion: kinect2_1", "dropped_bad_messages") == len(bad)
                 and r.count("fusion: kinect2_1", "nonfinite_points") == 16, "fusion's counts on /diagnostics")
    summary = r.diag_values("fusion")
    assert int(summary["dropped_bad_messages"]) == len(bad) and int(summary["dropped_nonfinite_points"]) == 16
    assert summary["skipped_busy"] == summary["dropped_late"] == summary["fuse_errors"] == "0", summary
    assert all(r.count(f"fusion: {c}", "dropped_bad_messages") == 0 for c in CAMERAS[1:])
    assert_logged(r.procs["fusion"], [text for _, _, text in frames if text])
    err = r.procs["fusion"].stderr
    assert f"{PERSON}: 16 of 300 points NaN or inf, left out (16 so far)" in err, err[-2000:]
    assert r.procs["fusion"].poll() is None


# ------------------------------------------------------------------------------ tracker
def test_tracker_drops_bad_clouds_and_reports_nobody_for_an_empty_one(rig):
    r = rig
    rng = np.random.default_rng(5)

    def person(n: int = 600) -> np.ndarray:  # points around the clinician's station, workcell frame
        return (rng.normal(0.0, 0.15, (n, 3)) + [0.0, 0.0, 1.3]).astype(np.float32)

    def tracked() -> dict[int, dict]:
        return {s["stamp_ns"]: s for s in status_json(r.status, "tracker") if "event" not in s}

    def send(msg) -> int:
        r.tracker_pub.publish(msg)
        return msgs.header_ns(msg)

    def good() -> dict:
        st = send(msgs.xyz_to_cloud(person(), r.stamp(), "workcell"))
        r.spin_until(lambda: st in tracked(), "the tracker's output")
        return tracked()[st]

    assert good()["person"]
    cloud = lambda: msgs.xyz_to_cloud(person(), r.stamp(), "workcell")  # noqa: E731
    bad = [
        (with_fields(cloud(), z=None), f"{FUSED}: cloud has no field 'z' (fields: 'x', 'y')"),
        (with_fields(cloud(), y={"datatype": PointField.UINT16}),
         f"{FUSED}: cloud field 'y' is UINT16 with count 1, need FLOAT32 with count 1"),
        (with_fields(cloud(), z={"offset": 100}), f"{FUSED}: cloud field 'z' at offset 100 does not fit point_step 12"),
        (truncated(cloud(), 0.9), f"{FUSED}: cloud payload has 6480 bytes, 7200 needed for 1 rows of 7200"),
        (msgs.xyz_to_cloud(person(), r.stamp(), "kinect2_1_ir_optical_frame"),
         f"{FUSED}: frame 'kinect2_1_ir_optical_frame', expected 'workcell'"),
    ]
    bad_stamps = [send(m) for m, _ in bad]
    assert good()["person"]  # after them (reliable: they arrived first, in order)
    assert not set(bad_stamps) & set(tracked())
    r.spin_until(lambda: r.count("tracker", "dropped_bad_messages") == len(bad), "the tracker's drop count")

    with_nan = person()
    with_nan[:20, 0] = np.nan
    with_nan[20:25] = np.inf
    st = send(msgs.xyz_to_cloud(with_nan, r.stamp(), "workcell"))
    r.spin_until(lambda: st in tracked(), "output of the cloud with NaN")
    assert tracked()[st]["points"] == 575 and tracked()[st]["person"]
    r.spin_until(lambda: r.count("tracker", "dropped_nonfinite_points") == 25, "the tracker's NaN count")

    # empty: nobody there, every joint missing (ours, and one with no fields at all)
    ours = msgs.xyz_to_cloud(np.zeros((0, 3)), r.stamp(), "workcell")
    bare = PointCloud2(height=1, width=0)
    bare.header = msgs.make_header(r.stamp(), "workcell")
    for m in (ours, bare):
        st = send(m)
        r.spin_until(lambda: st in tracked() and any(msgs.header_ns(j) == st for j in r.joints), "output of nobody")
        s = tracked()[st]
        assert not s["person"] and s["missing_joints"] == list(JOINT_NAMES) and s["points"] == 0
        j = msgs.pose_array_to_joints([j for j in r.joints if msgs.header_ns(j) == st][0])
        assert np.isnan(j).all()
    assert good()["person"]  # and back
    assert r.count("tracker", "dropped_bad_messages") == len(bad)
    assert_logged(r.procs["tracker"], [text for _, text in bad])
    assert f"{FUSED}: 25 of 600 points NaN or inf, left out (25 so far)" in r.procs["tracker"].stderr
    assert r.procs["tracker"].poll() is None


# ------------------------------------------------------------------------------ undecodable bytes
def test_nodes_drop_bytes_that_do_not_decode_and_go_on(rig):
    """The nodes subscribe raw (nodes/raw.py): bytes that end early or carry a length beyond the
    buffer are one line naming the topic and what is wrong, counted, and the node goes on."""
    from rclpy.serialization import serialize_message

    from fivesix_tracking import wire

    r = rig
    rng = np.random.default_rng(11)

    def why(parse, data: bytes, topic: str) -> str:
        try:
            parse(data)
        except wire.CdrError as exc:
            return f"{topic}: {exc}"
        raise AssertionError("decodes")

    cloud = lambda fid: msgs.xyz_to_cloud(  # noqa: E731
        (rng.normal(0.0, 0.15, (600, 3)) + [0.0, 0.0, 1.3]).astype(np.float32), r.stamp(), fid)
    short = serialize_message(cloud("workcell"))[:-9]
    long_frame = bytearray(serialize_message(cloud("workcell")))
    long_frame[12:16] = (1 << 30).to_bytes(4, "little")  # the frame_id's length
    long_frame += bytes(-len(long_frame) % 4)  # what the subscriber gets: Fast DDS pads the payload to 4 bytes
    f = r.frame
    depth = serialize_message(msgs.array_to_image(f.depth, "16UC1", r.stamp(), f.frame_id))[:5000]
    cases = [
        ("tracker", r.tracker_pub, short, why(wire.parse_point_cloud2, short, FUSED)),
        ("tracker", r.tracker_pub, bytes(long_frame), why(wire.parse_point_cloud2, bytes(long_frame), FUSED)),
        ("fusion", r.cloud_pub["kinect2_1"], short, why(wire.parse_point_cloud2, short, PERSON)),
        ("segmenter", r.seg_pub[DEPTH], depth, why(wire.parse_image, depth, DEPTH)),
    ]
    assert "truncated at 'data'" in cases[0][3] and "truncated at 'header.frame_id'" in cases[1][3]
    for name, pub, data, text in cases:
        deadline = time.monotonic() + DEADLINE
        while not logged(r.procs[name], text):  # the depth topic is best effort: resent until logged
            assert time.monotonic() < deadline, f"{name} did not log: {text}"
            pub.publish(data)
            _spin_for(r, lambda: logged(r.procs[name], text), 1.0)
    # alive and still working
    st = msgs.header_ns(m := cloud("workcell"))
    r.tracker_pub.publish(m)
    r.spin_until(lambda: any(s["stamp_ns"] == st for s in status_json(r.status, "tracker")), "the tracker's output")
    r.alive()
