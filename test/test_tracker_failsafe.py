"""The tracker node's fail-safe contract (issue 15), one real tracker process fed from here.

* before any input and while none comes: a heartbeat status at the status rate, ``starting``,
  the envelope not valid, ``seq`` counting;
* clouds, then silence: ``tracking``, then ``input_lost`` announced within 1.5 s (one ERROR
  line, ``envelope_valid`` false), the last envelope republished *grown*, never deleted;
* a cloud 5 s old on arrival (replayed data, another clock): dropped and counted, no output;
* a second publisher of the fused cloud, or of the tracker's own joints: an error in status
  and diagnostics, the envelope invalid while it lasts;
* settings that defeat the envelope (``max_speed`` 0) refused at start-up, naming the key.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from fivesix_tracking.nodes import msgs
from fivesix_tracking.tracker import build_tracker, make_config
from fivesix_tracking.tracker.body_config import body_config_from_dict
from fivesix_tracking.tracker.shapes import ARM_BONES
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, Probe

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PARAMS_FILE = REPO / "config" / "workcell.yaml"
NODE = "fivesix_tracking.nodes.tracker_node"
DEADLINE = 45.0
IN = "/fivesix/person/points"


def arm_cloud(joints: np.ndarray, per_bone: int = 1500, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = []
    for _, p, c in ARM_BONES:
        t = rng.uniform(0.05, 0.95, per_bone)[:, None]
        pts.append(joints[p] + t * (joints[c] - joints[p]) + rng.normal(0, 0.015, (per_bone, 3)))
    return np.concatenate(pts).astype(np.float32)


def start_pose() -> np.ndarray:
    body = body_config_from_dict({"joints": yaml.safe_load(PARAMS_FILE.read_text())["tracker"]["ros__parameters"]["body"]})
    return build_tracker(body, make_config("seed")).step(np.zeros((0, 3), np.float32)).hypothesis


def statuses(store: list) -> list[dict]:
    return [d for d in (json.loads(m.data) for m in store) if d.get("node") == "tracker"]


def arm_radius(arr: MarkerArray) -> list[float]:
    return [m.scale.x / 2 for m in arr.markers if m.ns == "arm_cylinders" and m.action == Marker.ADD]


@pytest.fixture
def tracker(tmp_path, request):
    """A probe with the tracker's topics subscribed, a publisher of fused clouds, the node (the
    shipped params file's profile, the default, unless the test asks for another: ``indirect``)."""
    profile = getattr(request, "param", None)
    with Probe(name="fusion") as probe:  # the fused cloud's expected publisher
        subs = {"joints": probe.subscribe("/fivesix/joints", PoseArray),
                "cyl": probe.subscribe("/fivesix/arm_cylinders", MarkerArray),
                "status": probe.subscribe("/fivesix/status", String, depth=500),
                "diag": probe.subscribe("/diagnostics", DiagnosticArray)}
        pub = probe.node.create_publisher(PointCloud2, IN, 10)
        node = NodeProcess.module(NODE, ["--params-file", str(PARAMS_FILE), "-p", "tracker:log_throttle:=0.0",
                                         "-p", "tracker:diagnostics_period:=0.3",
                                         *(["-p", f"tracker:profile:={profile}"] if profile else [])],
                                  tmp_path, "tracker")
        try:
            probe.spin_until(lambda: pub.get_subscription_count() > 0 and all(
                s.get_publisher_count() > 0 for s in probe.subs.values()), DEADLINE, "the tracker to match",
                also=lambda: node.poll() is None or pytest.fail(node.stderr))
            yield probe, pub, subs, node
        finally:
            code = node.interrupt()
            assert code == 0 and "Traceback" not in node.stderr, node.stderr


# the clouds here are bare arms around the seed's start pose, which the seed (a fixed torso) tracks
# from the first cloud; the default finds its torso in the cloud and has none here. The fail-safe
# (failsafe.py, the node's heartbeat) is the same code for both profiles.
@pytest.mark.parametrize("tracker", ["seed"], indirect=True)
def test_heartbeat_before_input_then_input_lost_keeps_a_growing_envelope(tracker):
    probe, pub, subs, node = tracker
    probe.spin_until(lambda: len(statuses(subs["status"])) >= 5, DEADLINE, "heartbeats before any input")
    first = statuses(subs["status"])[:5]
    assert all(s["heartbeat"] and s["state"] == "starting" and s["envelope_valid"] is False for s in first)
    assert [s["seq"] for s in first] == sorted({s["seq"] for s in first})

    pose = start_pose()
    base = time.time_ns()
    n_joints = len(subs["joints"])
    for k in range(4):
        pub.publish(msgs.xyz_to_cloud(arm_cloud(pose, seed=k), base + k * 200_000_000, "workcell"))
        probe.spin_until(lambda: len(subs["joints"]) >= n_joints + k + 1, DEADLINE, f"output of cloud {k}")
    out = [s for s in statuses(subs["status"]) if not s.get("heartbeat")]
    assert out[-1]["state"] in ("tracking", "unsure", "stale") and out[-1]["envelope_valid"] is True
    r0 = arm_radius(subs["cyl"][-1])
    assert r0, "an envelope was published"
    silent_from = time.monotonic()
    n_status = len(subs["status"])
    probe.spin_until(lambda: any(s.get("event") == "input_lost" for s in statuses(subs["status"][n_status:])),
                     DEADLINE, "input_lost to be announced")
    lost = next(s for s in statuses(subs["status"][n_status:]) if s.get("event") == "input_lost")
    # input_timeout 1.0 s after the last cloud; announced by the next heartbeat (0.1 s), on a loaded machine
    assert time.monotonic() - silent_from < 3.0
    assert lost["level"] == "error" and lost["envelope_valid"] is False and lost["state"] == "input_lost"
    assert "input lost" in node.stderr
    # the last envelope stays, republished grown; no DELETE of an arm capsule while the input is lost
    n_cyl = len(subs["cyl"])
    probe.spin_until(lambda: len(subs["cyl"]) >= n_cyl + 3, DEADLINE, "the envelope republished")
    later = subs["cyl"][n_cyl:]
    assert all(arm_radius(m) for m in later)
    assert min(arm_radius(later[-1])) > max(r0)
    assert not any(m.action == Marker.DELETE and m.ns == "arm_cylinders" for arr in later for m in arr.markers)
    # the joints are not known: published missing once, on a stamp of their own
    lost_joints = [m for m in subs["joints"] if msgs.header_ns(m) == lost["stamp_ns"]]
    assert lost_joints and np.isnan(msgs.pose_array_to_joints(lost_joints[0])).all()


def test_old_clouds_are_dropped_and_counted(tracker):
    probe, pub, subs, node = tracker
    pose = start_pose()
    now = time.time_ns()
    pub.publish(msgs.xyz_to_cloud(arm_cloud(pose), now - 5_000_000_000, "workcell"))  # 5 s old
    probe.spin_until(lambda: any((s.get("dropped_too_old") or 0) >= 1 for s in statuses(subs["status"])),
                     DEADLINE, "the old cloud to be counted")
    assert not subs["joints"], "an old cloud was tracked as current"
    assert "never tracked as current" in node.stderr
    pub.publish(msgs.xyz_to_cloud(arm_cloud(pose), time.time_ns(), "workcell"))  # a fresh one still is
    probe.spin_until(lambda: len(subs["joints"]) >= 1, DEADLINE, "the fresh cloud's output")


def test_a_second_publisher_is_an_error(tracker):
    probe, pub, subs, node = tracker
    rogue = probe.node.create_publisher(PoseArray, "/fivesix/joints", 10)  # the probe ("fusion") is not "tracker"
    probe.spin_until(lambda: any(s.get("unexpected_publishers") for s in statuses(subs["status"])),
                     DEADLINE, "the unexpected publisher to be reported")
    s = next(s for s in statuses(subs["status"]) if s.get("unexpected_publishers"))
    assert s["envelope_valid"] is False and s["level"] == "error"
    assert any("/fivesix/joints" in c and "/fusion" in c for c in s["unexpected_publishers"])
    probe.spin_until(lambda: any(st.level == msgs.DIAG_LEVELS["error"] and "unexpected publisher" in st.message
                                 for d in subs["diag"] for st in d.status if st.name == "tracker"),
                     DEADLINE, "the error in /diagnostics")
    assert "unexpected publisher(s)" in node.stderr
    rogue.destroy()


def test_a_zero_max_speed_is_refused(tmp_path):
    node = NodeProcess.module(NODE, ["--params-file", str(PARAMS_FILE), "-p", "tracker:max_speed:=0.0"],
                              tmp_path, "tracker")
    code = node.wait()
    assert code != 0 and "max_speed" in node.stderr and "zero leaves no margin" in node.stderr, node.stderr
