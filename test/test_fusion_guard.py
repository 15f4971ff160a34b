"""Fusion guards its inputs (issue 15): one fusion process, four "segmenters" and a rogue here.

The four cameras' person clouds come from nodes named as the graph names them
(``segmenter_<camera>``). A rogue node then publishes on ``/kinect2_1/person/points`` at 30 Hz,
stamped 1000 s ahead (data that would push every set into the future and starve the real
cameras): fusion names it (an ERROR line, ``unexpected_publisher`` on ``/fivesix/status``, ERROR
in ``/diagnostics``), fuses no cloud of that topic while it lasts (none of the rogue's stamps
reaches a set), and keeps fusing the other three cameras at their rate; once the rogue is gone
the camera is fused again.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.qos import reliable_qos
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, Probe

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

REPO = Path(__file__).resolve().parents[1]
PARAMS_FILE = REPO / "config" / "workcell.yaml"
CAMERAS = [f"kinect2_{k}" for k in (1, 2, 3, 4)]
DEADLINE = 60.0
AHEAD_NS = 1000 * 1_000_000_000  # beyond any real stamp of the test
ERROR = 2


def level(st) -> int:
    return int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)


def body_cloud(seed: int) -> np.ndarray:
    """A blob 2 m in front of a camera (its optical frame: z forward)."""
    rng = np.random.default_rng(seed)
    return (np.array([0.0, 0.0, 2.0]) + rng.normal(0, 0.1, (800, 3))).astype(np.float32)


def test_a_rogue_publisher_of_a_camera_is_reported_and_cannot_starve_the_others(tmp_path):
    with Probe(name="fusion_guard_probe") as probe:
        status = probe.subscribe("/fivesix/status", String, depth=2000)
        diag = probe.subscribe("/diagnostics", DiagnosticArray, depth=500)
        fused = probe.subscribe("/fivesix/person/points", PointCloud2, depth=500)
        segs = {c: rclpy.create_node(f"segmenter_{c}", context=probe.ctx) for c in CAMERAS}
        rogue = rclpy.create_node("rogue", context=probe.ctx)
        for n in (*segs.values(), rogue):
            probe.executor.add_node(n)
        pubs = {c: n.create_publisher(PointCloud2, f"/{c}/person/points", reliable_qos(10)) for c, n in segs.items()}
        node = NodeProcess.module("fivesix_tracking.nodes.fusion_node", [
            "--params-file", str(PARAMS_FILE), "-p", "fusion:diagnostics_period:=0.3", "-p", "fusion:log_throttle:=0.0"],
            tmp_path, "fusion")
        rogue_pub = None

        def alive() -> None:
            if node.poll() is not None:
                pytest.fail(f"fusion exited with {node.poll()}:\n{node.stderr[-3000:]}")

        def sets() -> list[dict]:
            return [d for d in (json.loads(m.data) for m in status) if d.get("node") == "fusion" and d.get("event") == "set"]

        k = [0]

        def feed_until(cond, what: str) -> None:
            deadline = time.monotonic() + DEADLINE
            while not cond():
                assert time.monotonic() < deadline, f"{what}; stderr:\n{node.stderr[-3000:]}"
                alive()
                stamp = time.time_ns()
                for c, pub in pubs.items():
                    pub.publish(msgs.xyz_to_cloud(body_cloud(k[0]), stamp, f"{c}_ir_optical_frame"))
                k[0] += 1
                until = time.monotonic() + 0.2  # the cameras' 5 Hz (pacing, not synchronisation)
                while time.monotonic() < until:
                    if rogue_pub is not None:  # the rogue at 30 Hz, far ahead
                        rogue_pub.publish(msgs.xyz_to_cloud(body_cloud(999), time.time_ns() + AHEAD_NS,
                                                            "kinect2_1_ir_optical_frame"))
                    probe.executor.spin_once(timeout_sec=0.033)

        try:
            probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), DEADLINE,
                             "fusion to subscribe", also=alive)
            feed_until(lambda: sum(s["cameras"] == CAMERAS for s in sets()) >= 3, "sets of all four cameras")
            assert not [ln for ln in node.stderr.splitlines() if "unexpected publisher" in ln]
            rogue_pub = rogue.create_publisher(PointCloud2, "/kinect2_1/person/points", reliable_qos(10))
            t_rogue = time.time_ns()
            n0 = len(sets())
            feed_until(lambda: any(s.get("event") == "unexpected_publisher" for s in
                                   (json.loads(m.data) for m in status)), "fusion to report the rogue")
            n1 = len(sets())
            # while the rogue publishes: sets of the three others go on, at the cameras' rate
            feed_until(lambda: len(sets()) >= n1 + 10 and any(
                level(st) == ERROR for arr in diag for st in arr.status if st.name == "fusion: kinect2_1"),
                "sets without kinect2_1 and the diagnostics' ERROR")
            during = sets()[n1:]
            rogue.destroy_publisher(rogue_pub)
            rogue_pub = None
            n2 = len(sets())
            feed_until(lambda: any(s["cameras"] == CAMERAS for s in sets()[n2:]), "kinect2_1 fused again")
            assert node.poll() is None
        finally:
            code = node.interrupt()
            for n in (*segs.values(), rogue):
                probe.executor.remove_node(n)
                n.destroy_node()
    err = node.stderr
    assert code == 0 and "Traceback" not in err, err
    # no rogue stamp ever reached a set
    assert all(s["stamp_ns"] < t_rogue + AHEAD_NS for s in sets()), "a rogue cloud was fused"
    assert all(msgs.header_ns(m) < t_rogue + AHEAD_NS for m in fused)
    # not starved: the three real cameras fused in every set while it lasted, kinect2_1 not at all
    assert len(during) >= 10 and all(s["cameras"] == CAMERAS[1:] for s in during[2:]), during
    assert all(s["spoofed_cameras"] == ["kinect2_1"] for s in during[2:])
    assert sets()[n0 - 1]["cameras"] == CAMERAS
    ev = next(d for d in (json.loads(m.data) for m in status) if d.get("event") == "unexpected_publisher")
    assert ev["camera"] == "kinect2_1" and ev["unexpected_publishers"] == ["/rogue"], ev
    lines = [ln for ln in err.splitlines() if "unexpected publisher(s) /rogue" in ln]
    assert len(lines) == 1 and "/kinect2_1/person/points" in lines[0] and "kinect2_1 is not fused" in lines[0], lines
    assert any(json.loads(m.data).get("event") == "publishers_ok" for m in status)
    # before the graph API knows the rogue its clouds get past the guard: then its stamps, 1000 s
    # ahead, are dropped as from the future (a fresh-clone run fused one before max_future existed)
    fut = [int(kv.value) for arr in diag for st in arr.status if st.name.startswith("fusion") for kv in st.values
           if kv.key == "dropped_future"]
    assert fut and max(fut) >= 0
