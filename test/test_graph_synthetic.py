"""The synthetic workcell node and ``fivesix launch --synthetic`` in their own processes, heard
from this one: four cameras' depth, colour and camera_info with valid encodings, each stream at
its own stamp, the ground truth, the diagnostics; a clean stop on SIGINT. And the ROS 2 launch
file compiles."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import CameraInfo, Image, JointState

from fivesix_tracking.bag.writer import CameraTopics
from fivesix_tracking.joints import JOINT_NAMES
from fivesix_tracking.launcher import NODES, clean_stale_shm
from fivesix_tracking.nodes import msgs
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.timing import EPOCH_NS
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import DOMAIN_ID, NodeProcess, Probe, error_lines, graph_env, status_values

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

NODE = "fivesix_tracking.nodes.synthetic_workcell_node"
CAMERAS = [f"kinect2_{k}" for k in (1, 2, 3, 4)]
FRAMES = 3
REPO = Path(__file__).resolve().parents[1]




def diag_values(arr: DiagnosticArray) -> dict[str, str]:
    return {kv.key: kv.value for st in arr.status for kv in st.values}


@pytest.mark.parametrize("fps", [5.0, 30.0])
def test_publishes_four_cameras_and_ground_truth(tmp_path, fps):
    """All frames rendered ahead (prefill), so none may be late: at 30 Hz a frame's messages
    (spread over ~130 ms) interleave with the next frames' and must all go out in time."""
    topics = {c: CameraTopics.for_camera(c) for c in CAMERAS}
    with Probe() as probe:
        for t in topics.values():
            probe.subscribe(t.depth, Image)
            probe.subscribe(t.color, Image)
            probe.subscribe(t.camera_info, CameraInfo)
            probe.subscribe(t.labels, Image)
            if getattr(t, "true_depth", ""):
                probe.subscribe(t.true_depth, Image)
        joints = probe.subscribe("/groundtruth/joints", PoseArray)
        observed = probe.subscribe("/groundtruth/observed", JointState)
        node = NodeProcess.module(NODE, [
            "-p", f"fps:={fps}", "-p", f"frames:={FRAMES}", "-p", "loop:=false", "-p", "stamps:=sequence",
            "-p", f"prefill:={FRAMES}", "-p", "wait_for_subscribers:=1", "-p", "delay:=0.3",
                # clean: the assertions below are of the clean timing model (colour has its own
                # stamp); at thesis the registered colour carries the depth's stamp by design
                # (test_realism), and bursty drops would make the counts a matter of luck
                "-p", "realism:=clean"], tmp_path)
        try:
            probe.spin_until(lambda: node.poll() is not None, what="the node to publish its frames and exit")
            assert node.poll() == 0, node.stderr
            # reliable topics (labels, ground truth) all arrive; depth and camera_info go with labels
            probe.spin_until(
                lambda: len(joints) == FRAMES and len(observed) == FRAMES and all(
                    len(probe.received[t.labels]) == len(probe.received[t.depth])
                    == len(probe.received[t.camera_info]) for t in topics.values()),
                timeout=10, what="ground truth and every camera's depth/camera_info/labels")
        finally:
            node.close()
        assert f"published {FRAMES} frames; 0 dropped because rendering was late" in node.stderr
        assert "Traceback" not in node.stderr

        for cam, t in topics.items():
            depth, colour = probe.received[t.depth], probe.received[t.color]
            info, labels = probe.received[t.camera_info], probe.received[t.labels]
            assert 1 <= len(depth) <= FRAMES and 1 <= len(colour) <= FRAMES, cam
            d_stamps = [msgs.header_ns(m) for m in depth]
            for m in depth:
                img = msgs.image_to_array(m, t.depth, encodings=("16UC1",), shape=(424, 512))
                assert img.dtype == np.uint16 and (img > 0).mean() > 0.3 and img.max() < 6000
                assert m.header.frame_id == f"{cam}_ir_optical_frame"
            for m in colour:
                img = msgs.image_to_array(m, t.color, encodings=("bgr8",), shape=(424, 512))
                assert img.shape == (424, 512, 3) and img.any()
                # colour is grabbed 10-60 ms away from depth: its own stamp (at 5 Hz, far from
                # every depth stamp; at 30 Hz the neighbouring frames' depth can be close)
                assert msgs.header_ns(m) not in d_stamps, cam
                if fps == 5.0:
                    assert min(abs(msgs.header_ns(m) - s) for s in d_stamps) > 5_000_000, cam
            for m in labels:
                assert msgs.image_to_array(m, t.labels, encodings=("mono8",), shape=(424, 512)).any()
            intr = [msgs.camera_info_to_intrinsics(m, t.camera_info) for m in info]
            assert all(i.width == 512 and i.height == 424 and 300 < i.fx < 400 for i in intr)
            assert [msgs.header_ns(m) for m in info] == d_stamps == [msgs.header_ns(m) for m in labels]
            true_depth = probe.received.get(getattr(t, "true_depth", ""), [])
            for m in true_depth:  # noise-free depth, when the renderer provides it
                msgs.image_to_array(m, t.true_depth, encodings=("16UC1",), shape=(424, 512))
            assert set(msgs.header_ns(m) for m in true_depth) <= set(d_stamps)
            for s in d_stamps + [msgs.header_ns(m) for m in colour]:
                assert EPOCH_NS - 100_000_000 < s < EPOCH_NS + int(FRAMES / fps * 1e9) + 100_000_000

        # ground truth: the true joints of the sequence at the frame's true time, DESIGN order
        motion = sequence(1, 1, fps=fps).motion
        for pa, js in zip(joints, observed):
            stamp = msgs.header_ns(pa)
            assert msgs.header_ns(js) == stamp and pa.header.frame_id == "workcell"
            got = msgs.pose_array_to_joints(pa, "/groundtruth/joints")
            np.testing.assert_allclose(got, motion.joints((stamp - EPOCH_NS) / 1e9), atol=1e-6)
            assert list(js.name) == list(JOINT_NAMES)
            assert msgs.joint_state_to_observed(js).sum() >= 3  # head and chest are always seen
        assert [msgs.header_ns(pa) for pa in joints] == sorted(msgs.header_ns(pa) for pa in joints)


def test_bad_parameter_is_one_line(tmp_path):
    node = NodeProcess.module(NODE, ["-p", "fps:=10.0"], tmp_path)
    try:
        code = node.wait()
    finally:
        node.close()
    lines = error_lines(node.stderr)
    assert code == 2 and lines == ["[synthetic_workcell] error: parameter 'fps': expected 5.0 or 30.0, got 10.0"]


def mine(diag: list[DiagnosticArray]) -> list[dict[str, str]]:
    return status_values(diag, "synthetic_workcell: live rendering")


@pytest.mark.parametrize("mode", ["--processes", "--single-process"])
def test_launch_synthetic_publishes_and_stops_on_sigint(tmp_path, mode):
    cmd = [sys.executable, "-m", "fivesix_tracking.cli", "launch", "--synthetic", mode, "--domain", str(DOMAIN_ID)]
    env = graph_env(tmp_path / "ros_log")
    del env["ROS_DOMAIN_ID"]  # the launcher sets it from --domain
    with Probe() as probe:
        depth = probe.subscribe("/kinect2_1/sd/image_depth_rect", Image)
        diag = probe.subscribe("/diagnostics", DiagnosticArray)
        launcher = NodeProcess(cmd, tmp_path, "launch", env)
        try:
            probe.spin_until(
                lambda: len(depth) >= 2 and any(int(v.get("frames_published", 0)) > 0 for v in mine(diag)),
                what="depth images and diagnostics from the launched graph",
                also=lambda: launcher.poll() is None or pytest.fail(f"launcher exited:\n{launcher.stderr}"))
            code = launcher.interrupt()
        finally:
            launcher.close()
    err = launcher.stderr
    assert code == 0, err
    assert "Traceback" not in err
    values = mine(diag)[-1]  # the synthetic workcell's latest (the other nodes publish /diagnostics too)
    assert values["target_hz"] == "5" and {"achieved_hz", "frames_dropped_late", "render_ms_mean"} <= set(values)
    for spec in NODES:
        if spec.source is None and not spec.available():
            assert f"[launch] {spec.name}: module {spec.module_path} does not exist yet; not started" in err
    if mode == "--processes":
        pids = [int(p) for p in re.findall(r"started synthetic_workcell \(pid (\d+)\)", err)]
        assert len(pids) == 1
        with pytest.raises(ProcessLookupError):
            os.kill(pids[0], 0)  # the child ended with the launcher


def test_launch_file_compiles():
    """Syntax only: loading it needs the launch framework (test_ros2_launch.py runs it)."""
    path = REPO / "launch" / "workcell.launch.py"
    compile(path.read_text(), str(path), "exec")


def test_clean_stale_shm_removes_only_dead_owners(tmp_path):
    import fcntl
    import time

    for name in ("fastrtps_dead", "fastrtps_dead_el", "sem.fastrtps_dead_mutex", "fastrtps_live", "fastrtps_live_el",
                 "fastrtps_port7411", "fastrtps_new", "fastrtps_new_el", "other"):
        (tmp_path / name).write_bytes(b"x")
    old = time.time() - 60
    for name in ("fastrtps_dead_el", "fastrtps_live_el", "fastrtps_port7411"):
        os.utime(tmp_path / name, (old, old))
    fd = os.open(tmp_path / "fastrtps_live_el", os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # a live owner holds its lock file
        removed = clean_stale_shm(min_age_s=5.0, shm_dir=tmp_path)
    finally:
        os.close(fd)
    assert sorted(removed) == ["fastrtps_dead", "fastrtps_dead_el", "fastrtps_port7411", "sem.fastrtps_dead_mutex"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fastrtps_live", "fastrtps_live_el", "fastrtps_new", "fastrtps_new_el", "other"]


def test_launch_exits_non_zero_when_a_child_fails(tmp_path):
    cmd = [sys.executable, "-m", "fivesix_tracking.cli", "launch", "--bag", str(tmp_path / "no_bag"),
           "--domain", str(DOMAIN_ID)]
    launcher = NodeProcess(cmd, tmp_path, "launch", graph_env(tmp_path / "ros_log"))
    try:
        code = launcher.wait()
    finally:
        launcher.close()
    err = launcher.stderr
    assert code == 1, err
    assert f"[player] error: {tmp_path / 'no_bag'}: no such bag" in err
    assert "[launch] player exited with code 2; a source is not restarted: stopping the graph" in err
    assert "Traceback" not in err


PARAMS_FILE = Path(__file__).resolve().parents[1] / "config" / "workcell.yaml"


def test_bag_launch_plan_uses_the_bag_clock_and_body(tmp_path):
    from fivesix_tracking.launcher import bag_params, plan

    (tmp_path / "bag").mkdir()
    (tmp_path / "workcell.yaml").write_text(PARAMS_FILE.read_text())
    (tmp_path / "body.yaml").write_text("subject: 1\n")
    extra = bag_params(tmp_path / "bag", tmp_path / "workcell.yaml")
    inst = {i.name: dict(i.params) for i in plan("bag", bag=tmp_path / "bag", extra=extra, quiet=True)}
    assert all(p["use_sim_time"] is True for p in inst.values())
    assert inst["player"]["publish_clock"] is True and inst["player"]["wait_for_subscribers"] == 1
    assert inst["player"]["wait_topics"] == [f"/kinect2_{k}/sd/camera_info" for k in (1, 2, 3, 4)]
    # ... and for fusion's and the tracker's inputs (a tracker still starting missed a short bag)
    assert inst["player"]["wait_downstream"] == [f"/kinect2_{k}/person/points" for k in (1, 2, 3, 4)] + [
        "/fivesix/person/points"]
    assert "wait_downstream" not in dict(bag_params(tmp_path / "bag", tmp_path / "workcell.yaml", "cameras")["player"])
    assert inst["tracker"]["body_config"] == str(tmp_path / "body.yaml")
    # another params file that gives a body (the shipped one: body.*): not overridden
    other = bag_params(tmp_path / "bag", PARAMS_FILE)
    assert "tracker" not in other
    # ... one that gives none: the body.yaml beside the bag
    (tmp_path / "mine.yaml").write_text("/**:\n  ros__parameters:\n    cameras: [kinect2_1]\n"
                                        "tracker:\n  ros__parameters:\n    body_config: ''\n")
    assert bag_params(tmp_path / "bag", tmp_path / "mine.yaml")["tracker"] == [("body_config", str(tmp_path / "body.yaml"))]
    # the -p of a node names it: a value in the params file's block of that node would beat a bare -p
    tracker = next(i for i in plan("bag", bag=tmp_path / "bag", extra=extra, quiet=True) if i.name == "tracker")
    assert f"tracker:body_config:='{tmp_path / 'body.yaml'}'" in tracker.ros_args(None)
    assert "tracker:use_sim_time:=true" in tracker.ros_args(None)


def test_graph_plan_is_one_for_both_launchers(tmp_path):
    from fivesix_tracking.launcher import LaunchError, graph_plan

    with pytest.raises(LaunchError, match="unknown source 'synth' \\(one of synthetic, bag, live\\)"):
        graph_plan("synth")
    with pytest.raises(LaunchError, match="the bag source needs a bag directory"):
        graph_plan("bag", bag="")
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text("")
    doc = yaml.safe_load(PARAMS_FILE.read_text())
    del doc["tracker"]["ros__parameters"]["body"]  # no inline body: the body.yaml beside the bag
    (tmp_path / "workcell.yaml").write_text(yaml.safe_dump(doc))
    (tmp_path / "body.yaml").write_text("subject: 1\n")
    for bag in (tmp_path, tmp_path / "bag"):  # a synth directory, or its rosbag2 directory
        gp = graph_plan("bag", bag=bag, base_env={})
        assert gp.bag == tmp_path / "bag" and gp.params_file == tmp_path / "workcell.yaml"
        assert {i.name for i in gp.instances} == {"player", "fusion", "tracker"} | {f"segmenter_kinect2_{k}" for k in (1, 2, 3, 4)}
        assert dict(next(i for i in gp.instances if i.name == "tracker").params)["body_config"] == str(tmp_path / "body.yaml")
    assert gp.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and gp.env["MALLOC_MMAP_THRESHOLD_"] == "16777216"
    assert graph_plan("live", base_env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}).env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") is None
