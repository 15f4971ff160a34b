"""A bag in image_transport's compressed layout (``fivesix synth --compressed``) played by the
``player`` into four ``segmenter`` nodes with ``segmenter.transport: compressed``, one process
each, heard by a probe; then malformed compressed images sent to one of them.

1. The player publishes the bag's CompressedImage topics as recorded; every segmenter decodes
   them and publishes, for each frame it segmented, exactly the person cloud the offline
   pipeline computes from the same bag (same decoder, same segmenter): the same stamps, the
   same points. The first frame is left out of the comparison: offline it is never segmented
   (its depth image is logged just before the camera's first camera_info), live it is when the
   segmenter's executor takes that camera_info first.
2. A truncated compressedDepth payload, a colour format string on the depth topic, a wrong
   compressedDepth header and a truncated JPEG each give one warning line naming the topic and
   what is wrong, are counted in ``/diagnostics`` (``dropped_bad_messages``), and the node goes
   on: a good compressed frame after them is segmented.

Deadlines, never fixed sleeps; the probe's best-effort messages are resent until they are seen.
"""

from __future__ import annotations

import re
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CameraInfo, CompressedImage, PointCloud2

from fivesix_tracking import graph_measure as gm
from fivesix_tracking.bag.layout import camera_topic
from fivesix_tracking.cli import main as cli_main
from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.qos import sensor_qos
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, Probe, graph_env, status_values, stop_all, use_node_shm_profile

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

use_node_shm_profile()  # set when collected: before this process's first participant

NODES = "fivesix_tracking.nodes."
CAMERAS = [f"kinect2_{k}" for k in (1, 2, 3, 4)]
FRAMES = 5
RATE = 0.5  # 5 Hz frames 0.4 s apart: four segmenters keep up on a shared machine
DEADLINE = 60.0
NS = 1_000_000_000
DEPTH_C = camera_topic("kinect2_1", "depth", "compressed")
COLOUR_C = camera_topic("kinect2_1", "colour", "compressed")
INFO = "/kinect2_1/sd/camera_info"


def camera_topics() -> list[str]:
    return [camera_topic(c, s, "compressed") for c in CAMERAS for s in ("info", "depth", "colour")]


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("graph_compressed") / "s1_a1"
    # realism clean: a test of the compressed path (live equals offline per frame), which the thesis
    # level's bursty drops made short of frames for a camera (3 of 4 in one fresh-clone run)
    assert cli_main(["synth", "--subject", "1", "--action", "1", "--frames", str(FRAMES), "--no-points",
                     "--realism", "clean", "--compressed", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def offline(seq_dir: Path) -> dict[str, dict[int, np.ndarray]]:
    """Per camera and depth stamp, the person cloud the offline pipeline segments from the bag."""
    from fivesix_tracking.config import load_cameras
    from fivesix_tracking.pipeline import DetectionPipeline, events_from_bag

    pipe = DetectionPipeline(load_cameras(seq_dir / "workcell.yaml"), fps=5.0, keep_segmentation=True)
    sets = []
    for ev in events_from_bag(seq_dir / "bag"):
        sets += pipe.feed(ev)
    sets += pipe.flush()
    out: dict[str, dict[int, np.ndarray]] = {c: {} for c in CAMERAS}
    for s in sets:
        for cam, seg in s.per_camera.items():
            out[cam][s.member_stamps[cam]] = np.asarray(seg.points_cam, np.float32)
    assert all(len(v) >= FRAMES - 1 for v in out.values()), {c: len(v) for c, v in out.items()}
    return out


class Graph:
    """Four compressed-transport segmenters and a player waiting for them; a probe hearing the
    person clouds and /diagnostics, and publishing to kinect2_1's compressed topics."""

    def __init__(self, seq_dir: Path, workdir: Path) -> None:
        self.params = gm.bag_params_file(seq_dir, workdir / "params.yaml", overrides={"/**": {"segmenter": {
            "transport": "compressed", "log_throttle": 0.0, "diagnostics_period": 0.3, "publish_mask": False}}})
        self.env = graph_env(workdir / "ros_log")
        self.workdir = workdir
        self.procs: dict[str, NodeProcess] = {}
        self.probe = p = Probe(name="compressed_probe")
        self.clouds = {c: p.subscribe(f"/{c}/person/points", PointCloud2) for c in CAMERAS}
        self.diag = p.subscribe("/diagnostics", DiagnosticArray, depth=500)
        for c in CAMERAS:
            self.procs[f"segmenter_{c}"] = NodeProcess.module(
                NODES + "segmenter_node", ["--params-file", str(self.params), "-r", f"__node:=segmenter_{c}",
                                           "-p", f"camera:={c}"], workdir, f"segmenter_{c}", self.env)
        topics = "[" + ",".join(camera_topics()) + "]"
        self.procs["player"] = NodeProcess.module(
            NODES + "player_node", ["-p", f"bag:={seq_dir / 'bag'}", "-p", f"rate:={RATE}", "-p", f"topics:={topics}",
                                    "-p", "wait_for_subscribers:=1", "-p", f"wait_topics:={topics}"],
            workdir, "player", self.env)

    def alive(self) -> None:
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None and not (name == "player" and code == 0):
                pytest.fail(f"{name} exited with {code}:\n{proc.stderr[-3000:]}")

    def spin_until(self, cond, what: str, timeout: float = DEADLINE) -> None:
        self.probe.spin_until(cond, timeout, what, also=self.alive)

    def values(self, cam: str) -> list[dict[str, str]]:
        return status_values(self.diag, f"segmenter_{cam}: {cam}")

    def count(self, cam: str, key: str) -> int:
        v = self.values(cam)
        return int(float(v[-1].get(key, 0))) if v else 0

    def close(self) -> dict[str, int]:
        try:
            return stop_all(self.procs)
        finally:
            self.probe.close()


@pytest.fixture(scope="module")
def graph(seq_dir: Path, tmp_path_factory):
    g = Graph(seq_dir, tmp_path_factory.mktemp("graph_compressed_run"))
    try:
        yield g
    finally:
        codes = g.close()
        for name, proc in g.procs.items():
            assert codes[name] == 0, (name, proc.stderr[-3000:])
            assert "Traceback" not in proc.stderr, (name, proc.stderr[-3000:])


def test_the_player_and_segmenters_replay_a_compressed_bag(graph, offline):
    g = graph
    g.spin_until(lambda: g.procs["player"].poll() is not None, "the player to play the bag",
                 timeout=DEADLINE + FRAMES / 5.0 / RATE)
    assert g.procs["player"].poll() == 0, g.procs["player"].stderr
    n_diag = len(g.diag)
    # every segmenter's next /diagnostics after the bag: the last frames are segmented by then
    g.spin_until(lambda: all(status_values(g.diag[n_diag:], f"segmenter_{c}: {c}") for c in CAMERAS),
                 "a /diagnostics round from every segmenter after the bag", 15)
    g.spin_until(lambda: all(sum(1 for m in g.clouds[c] if msgs.header_ns(m) in offline[c])
                             >= len(offline[c]) - g.count(c, "skipped_busy") for c in CAMERAS),
                 "each segmenter's person clouds of the bag's frames")
    for cam in CAMERAS:
        v = g.values(cam)[-1]
        assert v["transport"] == "compressed" and float(v["decode_ms_mean"]) > 0, v
        live = {msgs.header_ns(m): msgs.cloud_to_xyz(m).reshape(-1, 3) for m in g.clouds[cam]}
        # the first frame: offline never (its depth image is logged just before the camera's first
        # camera_info); live when the segmenter's executor takes the camera_info first
        first = min(msgs.header_ns(m) for m in g.clouds[cam])
        extra = set(live) - set(offline[cam])
        assert extra <= {first} and first < min(offline[cam]) or not extra, (cam, sorted(extra))
        live = {st: pts for st, pts in live.items() if st in offline[cam]}
        assert len(live) >= max(2, len(offline[cam]) - g.count(cam, "skipped_busy")), (cam, len(live), v)
        for stamp, pts in live.items():
            want = offline[cam][stamp]
            assert len(want) > 500 and pts.shape == want.shape, (cam, stamp, pts.shape, want.shape)
            np.testing.assert_allclose(pts, want, rtol=0, atol=1e-6, err_msg=f"{cam} frame {stamp}")
        # at most the bag's first depth and colour images, which can come before the camera's
        # first camera_info (colour leads depth by up to 60 ms on some cameras)
        assert g.count(cam, "dropped_bad_messages") <= 2, (v, g.procs[f"segmenter_{cam}"].stderr[-3000:])


def logged(proc: NodeProcess, text: str) -> bool:
    pattern = re.compile(r"dropped a message \(\d+ so far\): " + re.escape(text) + "$", re.M)
    return pattern.search(proc.stderr) is not None


def test_bad_compressed_images_are_logged_counted_and_survived(graph, seq_dir, offline):
    from fivesix_tracking.bag import open_bag

    g = graph
    seg = g.procs["segmenter_kinect2_1"]
    node = g.probe.node
    pubs = {t: node.create_publisher(cls, t, sensor_qos(5))
            for t, cls in ((DEPTH_C, CompressedImage), (COLOUR_C, CompressedImage), (INFO, CameraInfo))}
    g.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), "kinect2_1's subscriptions")
    # one good frame of the bag (its compressed messages as recorded), and its intrinsics
    from rclpy.serialization import deserialize_message

    with open_bag(seq_dir / "bag") as r:
        recorded = {t: [deserialize_message(rec.data, CompressedImage) for rec in r.raw_messages(t)]
                    for t in (DEPTH_C, COLOUR_C)}
        intr = next(rec.payload for rec in r.messages([INFO]))
    # a frame the offline pipeline segmented, with the colour image it was paired with (the nearest)
    depth0 = next(m for m in recorded[DEPTH_C] if msgs.header_ns(m) in offline["kinect2_1"])
    colour0 = min(recorded[COLOUR_C], key=lambda m: abs(msgs.header_ns(m) - msgs.header_ns(depth0)))
    dt_colour = msgs.header_ns(colour0) - msgs.header_ns(depth0)
    assert abs(dt_colour) < NS // 10
    next_ns = [max(max(offline["kinect2_1"]) + 100 * NS, time.time_ns())]

    def stamp() -> int:
        next_ns[0] += NS // 5
        return next_ns[0]

    def compressed(proto: CompressedImage, s: int, fmt: str | None = None, data: bytes | None = None):
        m = CompressedImage()
        m.header.stamp = msgs.ns_to_stamp(s, "t")
        m.header.frame_id = proto.header.frame_id
        m.format = proto.format if fmt is None else fmt
        m.data = bytes(proto.data) if data is None else data
        return m

    def info(s: int) -> CameraInfo:
        return msgs.intrinsics_to_camera_info(intr, s, depth0.header.frame_id)

    d_bytes, c_bytes = bytes(depth0.data), bytes(colour0.data)
    cases = [  # (topic, bad message of a fresh stamp, the line it logs)
        (DEPTH_C, lambda s: compressed(depth0, s, data=d_bytes[:len(d_bytes) // 2]),
         f"{DEPTH_C}: format '16UC1; compressedDepth png': truncated PNG (no IEND chunk; {len(d_bytes) // 2 - 12} bytes)"),
        (DEPTH_C, lambda s: compressed(depth0, s, fmt="bgr8; jpeg compressed bgr8"),
         f"{DEPTH_C}: format 'bgr8; jpeg compressed bgr8' is not a compressedDepth payload (expected e.g. '16UC1; "
         "compressedDepth png')"),
        (DEPTH_C, lambda s: compressed(depth0, s, data=struct.pack("<iff", -1, 0, 0) + d_bytes[12:]),
         f"{DEPTH_C}: format '16UC1; compressedDepth png': config header format -1, expected 0 (INV_DEPTH): "
         "not a compressedDepth header"),
        (COLOUR_C, lambda s: compressed(colour0, s + dt_colour, data=c_bytes[:len(c_bytes) // 3]),
         f"{COLOUR_C}: format 'bgr8; jpeg compressed bgr8': truncated JPEG (no end-of-image marker; "
         f"{len(c_bytes) // 3} bytes)"),
    ]
    before = g.count("kinect2_1", "dropped_bad_messages")
    for topic, make, text in cases:
        deadline = time.monotonic() + DEADLINE
        while not logged(seg, text):  # best effort: resent until the segmenter has logged it
            assert time.monotonic() < deadline, f"the segmenter did not log: {text}\n{seg.stderr[-2000:]}"
            s = stamp()
            pubs[INFO].publish(info(s))
            pubs[topic].publish(make(s))
            t_end = time.monotonic() + 1.0
            g.spin_until(lambda: logged(seg, text) or time.monotonic() > t_end, "a drop line")
    g.spin_until(lambda: g.count("kinect2_1", "dropped_bad_messages") >= before + len(cases),
                 "the drop count on /diagnostics")
    # still segmenting: a good compressed frame after the bad ones gives its person cloud
    deadline = time.monotonic() + DEADLINE
    while True:
        s = stamp()
        pubs[INFO].publish(info(s))
        pubs[DEPTH_C].publish(compressed(depth0, s))
        pubs[COLOUR_C].publish(compressed(colour0, s + dt_colour))
        t_end = time.monotonic() + 2.0
        g.spin_until(lambda: any(msgs.header_ns(m) == s for m in g.clouds["kinect2_1"]) or time.monotonic() > t_end,
                     "a person cloud")
        got = [m for m in g.clouds["kinect2_1"] if msgs.header_ns(m) == s]
        if got:
            break
        assert time.monotonic() < deadline, "no person cloud from the segmenter after the bad messages"
    want = offline["kinect2_1"][msgs.header_ns(depth0)]
    np.testing.assert_allclose(msgs.cloud_to_xyz(got[0]).reshape(-1, 3), want, rtol=0, atol=1e-6)
    assert seg.poll() is None
