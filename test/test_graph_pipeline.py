"""The algorithm nodes in their own processes, heard from this one (issue 5).

* start-up: a broken params file, a missing camera entry, a bad quaternion, a bad detection
  value, a typo'd key, no body config: one error line naming the key, exit code 2;
* the tracker alone, fed clouds from here: joints in order with the input's stamp, a missing
  joint NaN and listed in /fivesix/status, the protective envelope as DESIGN's cylinder markers
  (capsules: a cylinder and two end spheres per bone, a reach sphere for a missing joint), DELETE
  for missing limbs, the predicted envelope grown by the hand speed over the horizon;
* the whole graph: synthetic_workcell (5 Hz, a short looping sequence) + four segmenters +
  fusion + tracker: person clouds per camera, the fused cloud in the workcell frame around the
  true person, joints and cylinders; one segmenter stopped (fusion goes on with three cameras and
  says so on /diagnostics and /fivesix/status) and started again (taken back); a malformed
  message to a segmenter (dropped, the node goes on); a clean SIGINT stop of everything.

Deadlines are tens of seconds (a loaded 2-core machine); conditions are waited on, never slept.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from fivesix_tracking.joints import JOINT_INDEX, JOINT_NAMES, TRACKED_JOINTS
from fivesix_tracking.nodes import markers, msgs
from fivesix_tracking.nodes.qos import sensor_qos
from fivesix_tracking.tracker import build_tracker, make_config
from fivesix_tracking.tracker.body_config import body_config_from_dict
from fivesix_tracking.tracker.envelope import ARMS
from fivesix_tracking.tracker.shapes import ARM_BONES
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, Probe, error_lines, graph_env, stop_all, use_node_shm_profile

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

use_node_shm_profile()  # set when collected: before this process's first participant

REPO = Path(__file__).resolve().parents[1]
PARAMS_FILE = REPO / "config" / "workcell.yaml"
NODES = "fivesix_tracking.nodes."
CAMERAS = [f"kinect2_{k}" for k in (1, 2, 3, 4)]
DEADLINE = 45.0
# The shipped params file runs the default profile; the tests of the tracker's exact geometry (fixed
# torso, 27 cm bones, no sigma, the fallback prediction) ask for the seed, which has it (DESIGN "Profiles").
SEED = ["-p", "tracker:profile:=seed"]
BONE = 0.27  # the seed profile's bone lengths
RADIUS = 0.05  # the seed's cylinder radius
# the envelope (config/workcell.yaml, tracker/envelope.py's EnvelopeConfig): margin, hand, hand speed,
# horizon, and the bone lengths a reach sphere assumes
BODY_MARGIN, HAND, SPEED, HORIZON, UPPER_MAX, FOREARM_MAX = 0.04, 0.12, 1.6, 0.3, 0.34, 0.30




def params_doc() -> dict:
    return yaml.safe_load(PARAMS_FILE.read_text())


def write_params(path: Path, doc: dict) -> Path:
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def statuses(arr: DiagnosticArray) -> dict[str, dict[str, str]]:
    return {st.name: {**msgs.diagnostic_values(st), "_level": int.from_bytes(st.level, "little")
                      if isinstance(st.level, bytes) else int(st.level), "_message": st.message}
            for st in arr.status}


def status_json(store: list, node: str, heartbeats: bool = False) -> list[dict]:
    """The JSON statuses of ``node``: one per output; the tracker's heartbeats (sent while no
    output goes out) only with ``heartbeats`` or when they announce an event."""
    return [d for d in (json.loads(m.data) for m in store)
            if d.get("node") == node and (heartbeats or not d.get("heartbeat") or d.get("event"))]


# ------------------------------------------------------------------------------ start-up errors
def test_startup_errors_name_the_key(tmp_path):
    good = params_doc()
    cases = {}

    broken = tmp_path / "broken.yaml"
    broken.write_text("/**:\n  ros__parameters:\n    cameras: [kinect2_1\n")
    cases["broken"] = ("fusion_node", broken, [], "[fusion] error: ")

    doc = params_doc()
    del doc["/**"]["ros__parameters"]["kinect2_3"]
    cases["missing_camera"] = ("fusion_node", write_params(tmp_path / "missing.yaml", doc), [],
                               "[fusion] error: parameter 'kinect2_3.translation': expected [x, y, z] in metres, got []")

    doc = params_doc()
    doc["/**"]["ros__parameters"]["kinect2_2"]["rotation"] = [0.1, 0.2, 0.3, 0.4]
    cases["quaternion"] = ("segmenter_node", write_params(tmp_path / "quat.yaml", doc), ["-p", "camera:=kinect2_1"],
                           "[segmenter] error: parameter 'kinect2_2.rotation': expected a unit quaternion [x, y, z, w], "
                           "got [0.1, 0.2, 0.3, 0.4]")

    doc = params_doc()
    doc["/**"]["ros__parameters"]["segmenter"]["detection"]["growing"]["depth_step_mm"] = -5.0
    cases["detection"] = ("segmenter_node", write_params(tmp_path / "det.yaml", doc), ["-p", "camera:=kinect2_1"],
                          "[segmenter] error: parameter 'segmenter.detection.growing.depth_step_mm': expected a finite "
                          "number in (0.0, 10000.0], got -5.0")

    doc = params_doc()
    doc["fusion"]["ros__parameters"]["voxel_sise_m"] = 0.02
    cases["typo"] = ("fusion_node", write_params(tmp_path / "typo.yaml", doc), [],
                     "[fusion] error: parameter 'voxel_sise_m' is not a parameter of fusion; did you mean 'voxel_size_m'?")

    doc = params_doc()
    del doc["tracker"]["ros__parameters"]["body"]
    cases["no_body"] = ("tracker_node", write_params(tmp_path / "nobody.yaml", doc), SEED,  # the default needs none
                        "[tracker] error: parameter 'body_config' is not set: the tracker needs the subject's body")

    cases["bad_value"] = ("tracker_node", PARAMS_FILE, ["-p", "tracker:particles:=0"],
                          "[tracker] error: parameter 'particles': must be an integer >= 1, got 0")
    cases["no_camera"] = ("segmenter_node", PARAMS_FILE, ["-p", "camera:=kinect2_9"],
                          "[segmenter] error: parameter 'camera': expected one of the camera table (kinect2_1, "
                          "kinect2_2, kinect2_3, kinect2_4), got 'kinect2_9'")
    cases["transport"] = ("segmenter_node", PARAMS_FILE, ["-p", "camera:=kinect2_1", "-p", "segmenter.transport:=jpeg"],
                          "[segmenter] error: parameter 'segmenter.transport': expected raw or compressed, got 'jpeg'")
    assert good  # the shipped file itself starts every node: see the graph tests

    procs = {name: NodeProcess.module(NODES + mod, ["--params-file", str(pf), *extra], tmp_path, name)
             for name, (mod, pf, extra, _) in cases.items()}
    try:
        codes = {name: p.wait(DEADLINE) for name, p in procs.items()}
    finally:
        for p in procs.values():
            p.close()
    for name, (_, _, _, expected) in cases.items():
        lines = error_lines(procs[name].stderr)
        assert codes[name] == 2, (name, procs[name].stderr)
        if name == "broken":  # rcl logs its own line first
            lines = [ln for ln in lines if "[rcl]" not in ln]
        assert len(lines) == 1 and lines[0].startswith(expected), (name, lines)
        assert "Traceback" not in procs[name].stderr
    line = [ln for ln in error_lines(procs["broken"].stderr) if ln.startswith("[fusion] error:")][0]
    assert "broken.yaml" in line and "line 3" in line, line


# ------------------------------------------------------------------------------ the tracker alone
def arm_cloud(joints: np.ndarray, bones, per_bone: int = 1500, seed: int = 0) -> np.ndarray:
    """Points filling the arm cylinders (radius 4 cm) of ``bones`` at ``joints``."""
    rng = np.random.default_rng(seed)
    pts = []
    for _, p, c in bones:
        a, b = joints[p], joints[c]
        t = rng.uniform(0.05, 0.95, per_bone)[:, None]
        pts.append(a + t * (b - a) + rng.normal(0, 0.015, (per_bone, 3)))
    return np.concatenate(pts).astype(np.float32)


def n_stamps(arrays: list) -> int:
    """Marker arrays of distinct stamps: a frame's own (a stale envelope is republished grown,
    with the stamp of its data)."""
    return len({msgs.header_ns(a.markers[0]) for a in arrays if a.markers})


def first_per_stamp(arrays: list) -> list:
    """Each stamp's first marker array, in order (the frame's own, not a republished one)."""
    out: dict[int, object] = {}
    for a in arrays:
        if a.markers:
            out.setdefault(msgs.header_ns(a.markers[0]), a)
    return list(out.values())


def test_tracker_node_marks_missing_joints(tmp_path):
    tr = params_doc()["tracker"]["ros__parameters"]
    body = body_config_from_dict({"joints": tr["body"]})
    start = build_tracker(body, make_config("seed")).step(np.zeros((0, 3), np.float32)).hypothesis  # start pose
    right = [b for b in ARM_BONES if b[0].startswith("right")]
    frames = [arm_cloud(start, ARM_BONES, seed=k) for k in range(3)] + [arm_cloud(start, right, seed=9),
                                                                      np.zeros((0, 3), np.float32)]
    with Probe() as probe:
        joints = probe.subscribe("/fivesix/joints", PoseArray)
        cyl = probe.subscribe("/fivesix/arm_cylinders", MarkerArray)
        pred = probe.subscribe("/fivesix/arm_cylinders_predicted", MarkerArray)
        status = probe.subscribe("/fivesix/status", String)
        pub = probe.node.create_publisher(PointCloud2, "/fivesix/person/points", 10)
        node = NodeProcess.module(NODES + "tracker_node", ["--params-file", str(PARAMS_FILE), *SEED], tmp_path,
                                  "tracker")
        try:
            probe.spin_until(lambda: pub.get_subscription_count() > 0 and all(
                s.get_publisher_count() > 0 for s in probe.subs.values()), DEADLINE, "the tracker to match",
                also=lambda: node.poll() is None or pytest.fail(node.stderr))
            sent = []  # each cloud stamped as it goes out, on this clock (older or future clouds are dropped)
            for k, cloud in enumerate(frames):
                sent.append(time.time_ns())
                pub.publish(msgs.xyz_to_cloud(cloud, sent[-1], "workcell"))
                probe.spin_until(lambda: len(joints) == k + 1 and n_stamps(cyl) == k + 1 and n_stamps(pred) == k + 1
                                 and len(status_json(status, "tracker")) == k + 1, DEADLINE, f"output of cloud {k}")
            # a cloud in another frame is dropped with one line, the node goes on
            pub.publish(msgs.xyz_to_cloud(frames[0], time.time_ns(), "kinect2_1_ir_optical_frame"))
            sent.append(time.time_ns())
            pub.publish(msgs.xyz_to_cloud(frames[0], sent[-1], "workcell"))
            probe.spin_until(lambda: len(joints) == len(frames) + 1, DEADLINE, "output after a bad cloud")
            assert node.poll() is None
        finally:
            code = node.interrupt()
    assert code == 0 and "Traceback" not in node.stderr, node.stderr
    assert "dropped a message" in node.stderr and "expected 'workcell'" in node.stderr

    st = status_json(status, "tracker")
    cyl, pred = first_per_stamp(cyl), first_per_stamp(pred)
    for k, (pa, ma, pm, s) in enumerate(zip(joints, cyl, pred, st)):
        stamp = sent[k]
        assert msgs.header_ns(pa) == stamp == s["stamp_ns"] and pa.header.frame_id == "workcell"
        assert all(msgs.header_ns(m) == stamp for m in ma.markers + pm.markers)
        j = msgs.pose_array_to_joints(pa)
        missing = [n for n, row in zip(JOINT_NAMES, j) if np.isnan(row).any()]
        assert missing == s["missing_joints"], k  # NaN exactly where the status says missing
        check_markers(ma, j, s)
    # start pose filled: everything present; right arm only: the left elbow and wrist missing
    assert [s["missing_joints"] for s in st[:3]] == [[], [], []]
    assert st[3]["missing_joints"] == ["left_elbow", "left_wrist"] and st[3]["person"]
    assert st[4]["missing_joints"] == list(JOINT_NAMES) and not st[4]["person"]  # nobody
    np.testing.assert_allclose(msgs.pose_array_to_joints(joints[0])[[0, 1, 2, 3, 6]],
                               np.array([tr["body"][n] for n in ("chest", "neck", "head", "right_shoulder",
                                                                  "left_shoulder")]), atol=1e-9)
    # the left limbs of frame 3 are DELETEd, the left arm's reach sphere added; nothing is added for
    # nobody (frame 4)
    acts = {(m.ns, m.id): m.action for m in cyl[3].markers}
    assert acts[("arm_cylinders", 7)] == acts[("arm_cylinders", 8)] == Marker.DELETE
    assert acts[("arm_cylinders", 4)] == acts[("arm_cylinders", 5)] == Marker.ADD
    assert acts[("arm_reach", 7)] == Marker.ADD and acts[("arm_reach", 8)] == Marker.DELETE
    assert all(m.action == Marker.DELETE for m in cyl[4].markers)
    assert st[4]["envelope_radius_m"] is None  # nobody: no capsule
    # the predicted envelope (the seed does not predict: the fallback): the same capsules grown by
    # 1.6 m/s x 0.3 s, on top of the current envelope's 1.6 m/s x latency
    for ma, pm, s in zip(cyl[:4], pred[:4], st[:4]):
        assert s["envelope_fallback"] is True and s["envelope_horizon_s"] == HORIZON
        assert s["envelope_radius_predicted_m"] == pytest.approx(s["envelope_radius_m"] + SPEED * HORIZON, abs=2e-4)
        margin = s["prediction_margin_m"]
        assert SPEED * HORIZON <= margin < SPEED * (HORIZON + 5.0)
        for ns in ("arm_cylinders", "arm_cylinder_ends", "arm_reach"):
            cur = {m.id: m for m in ma.markers if m.ns == ns and m.action == Marker.ADD}
            grown = {m.id: m for m in pm.markers if m.ns == ns + "_predicted" and m.action == Marker.ADD}
            assert set(cur) == set(grown), ns
            for i, m in cur.items():
                g = grown[i]
                assert g.type == m.type and g.scale.x == pytest.approx(m.scale.x + 2 * SPEED * HORIZON, abs=1e-6)
                np.testing.assert_allclose([g.pose.position.x, g.pose.position.y, g.pose.position.z],
                                           [m.pose.position.x, m.pose.position.y, m.pose.position.z], atol=1e-9)
                if m.type == Marker.CYLINDER:  # a capsule grows around the same segment
                    assert g.scale.z == pytest.approx(m.scale.z, abs=1e-9)
        cur = {m.id: m for m in ma.markers if m.ns == "arm_cylinders" and m.action == Marker.ADD}
        assert cur
        # the torso and head grown by 1.6 m/s x (0.3 s + latency)
        body = {(m.ns, m.id): m for m in ma.markers + pm.markers if m.ns.startswith("body")}
        assert body[("body_predicted", 0)].scale.x == pytest.approx(body[("body", 0)].scale.x + 2 * margin, abs=1e-3)


def sphere_of(m: Marker) -> tuple[np.ndarray, float]:
    assert m.type == Marker.SPHERE and m.action == Marker.ADD and m.scale.x == m.scale.y == m.scale.z
    return np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]), m.scale.x / 2


def check_markers(ma: MarkerArray, joints: np.ndarray, status: dict, bare: float = RADIUS) -> None:
    """DESIGN's marker conventions for the current envelope (tracker_node) against the joints
    and the status of the same stamp: per bone a capsule (a CYLINDER a -> b, the forearm's going on
    past the wrist by the hand, and a SPHERE at each end) of radius bare + body margin + 1.6 m/s x
    the latency (the seed gives no sigma), a reach sphere for a missing elbow or wrist."""
    latency = status["prediction_margin_m"] / SPEED - HORIZON  # what the envelope was made for
    radius = bare + BODY_MARGIN + SPEED * latency
    assert radius > bare  # the published cylinders are the inflated envelope
    by = {(m.ns, m.id): m for m in ma.markers}
    for name, p, c in ARM_BONES:
        m = by[("arm_cylinders", c)]  # stable id: the child joint's index
        ends = [by[("arm_cylinder_ends", 2 * c + k)] for k in (0, 1)]
        if np.isnan(joints[[p, c]]).any():
            assert m.action == Marker.DELETE and all(e.action == Marker.DELETE for e in ends)
            continue
        assert m.type == Marker.CYLINDER and m.action == Marker.ADD and m.header.frame_id == "workcell"
        assert m.scale.x == m.scale.y == pytest.approx(2 * radius, abs=1e-3)
        a, b, r = markers.marker_cylinder(m)  # z along the bone, pose at the midpoint
        bone = joints[c] - joints[p]
        hand = 0.0 if name.endswith("upper_arm") else HAND
        np.testing.assert_allclose(a, joints[p], atol=1e-6)
        np.testing.assert_allclose(b, joints[c] + hand * bone / np.linalg.norm(bone), atol=1e-6)
        assert m.scale.z == pytest.approx(BONE + hand, abs=1e-6)
        for e, at in zip(ends, (a, b)):
            centre, er = sphere_of(e)
            np.testing.assert_allclose(centre, at, atol=1e-6)
            assert er == pytest.approx(r)
    for _, s, e, w, _, _ in ARMS:
        arm, forearm = by[("arm_reach", e)], by[("arm_reach", w)]
        if np.isnan(joints[s]).any():  # nobody: no shoulder to hang the arm on
            assert arm.action == forearm.action == Marker.DELETE
        elif np.isnan(joints[e]).any():  # around the shoulder, all the arm can reach
            centre, rr = sphere_of(arm)
            np.testing.assert_allclose(centre, joints[s], atol=1e-6)
            assert rr == pytest.approx(UPPER_MAX + FOREARM_MAX + HAND + radius, abs=1e-3)
            assert forearm.action == Marker.DELETE
        elif np.isnan(joints[w]).any():  # around the elbow, the forearm's reach
            centre, rr = sphere_of(forearm)
            np.testing.assert_allclose(centre, joints[e], atol=1e-6)
            assert rr == pytest.approx(FOREARM_MAX + HAND + radius, abs=1e-3)
            assert arm.action == Marker.DELETE
        else:
            assert arm.action == forearm.action == Marker.DELETE
    for i in range(len(JOINT_NAMES)):  # the bare tracked joints
        m = by[("joints", i)]
        if np.isnan(joints[i]).any():
            assert m.action == Marker.DELETE
        else:
            assert m.type == Marker.SPHERE and m.action == Marker.ADD
            np.testing.assert_allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z], joints[i])

def test_tracker_node_default_profile_needs_no_body(tmp_path):
    doc = params_doc()
    tr = doc["tracker"]["ros__parameters"]
    body = body_config_from_dict({"joints": tr.pop("body")})
    tr.pop("body_config", None)
    tr["profile"] = "default"
    params = tmp_path / "no_body.yaml"
    params.write_text(yaml.safe_dump(doc))
    start = build_tracker(body, make_config("seed")).step(np.zeros((0, 3), np.float32)).hypothesis
    with Probe() as probe:
        joints = probe.subscribe("/fivesix/joints", PoseArray)
        status = probe.subscribe("/fivesix/status", String)
        pub = probe.node.create_publisher(PointCloud2, "/fivesix/person/points", 10)
        node = NodeProcess.module(NODES + "tracker_node", ["--params-file", str(params)], tmp_path, "tracker")
        try:
            probe.spin_until(lambda: pub.get_subscription_count() > 0 and all(
                s.get_publisher_count() > 0 for s in probe.subs.values()), DEADLINE, "the tracker to match",
                also=lambda: node.poll() is None or pytest.fail(node.stderr))
            sent = []  # each cloud stamped as it goes out, on this clock (older or future clouds are dropped)
            for k in range(4):
                sent.append(time.time_ns())
                pub.publish(msgs.xyz_to_cloud(arm_cloud(start, ARM_BONES, seed=k), sent[-1], "workcell"))
                probe.spin_until(lambda: len(joints) == k + 1 and len(status_json(status, "tracker")) == k + 1,
                                 DEADLINE, f"output of cloud {k}")
        finally:
            code = node.interrupt()
    assert code == 0 and "Traceback" not in node.stderr, node.stderr
    assert "body estimated from the cloud" in node.stderr
    st = status_json(status, "tracker")
    assert [s["stamp_ns"] for s in st] == sent
    assert all(s["profile"] == "default" for s in st)


# ------------------------------------------------------------------------------ a segmenter alone
def test_segmenter_nodes_are_the_core_call(tmp_path):
    """Three segmenters fed rendered frames from here publish exactly what PersonSegmenter gives:
    kinect2_1 colour mode, kinect2_2 colour mode from the organised points (use_points),
    kinect2_3 background mode (the model learnt from the first frame it gets)."""
    from fivesix_tracking.bag.writer import CameraTopics
    from fivesix_tracking.camera import deproject
    from fivesix_tracking.config import load_cameras
    from fivesix_tracking.detection.config import DetectionConfig
    from fivesix_tracking.detection.segmenter import PersonSegmenter
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.workcell import Workcell

    doc = params_doc()
    doc["/**"]["ros__parameters"]["kinect2_3"]["segmentation"] = "background"
    pf = write_params(tmp_path / "workcell.yaml", doc)
    cams = {c.name: c for c in load_cameras(pf)}
    use = {"kinect2_1": [], "kinect2_2": ["-p", "segmenter.use_points:=true"], "kinect2_3": []}
    seq = sequence(1, 1, fps=5.0, n_frames=3)
    frames = [{c.camera: c for c in f.cameras} for f in Workcell(seq).frames(stop=3)]
    loop_ns = 10 * 10**9
    t0 = time.time_ns() - frames[0]["kinect2_1"].depth_time.stamp_ns  # stamps on this clock

    with Probe() as probe:
        clouds = {c: probe.subscribe(f"/{c}/person/points", PointCloud2) for c in use}
        pubs = {}
        for c in use:
            t = CameraTopics.for_camera(c)
            pubs[c] = {k: probe.node.create_publisher(cls, topic, sensor_qos(5)) for k, cls, topic in (
                ("info", CameraInfo, t.camera_info), ("depth", Image, t.depth), ("colour", Image, t.color),
                ("points", PointCloud2, t.points))}
        procs = {c: NodeProcess.module(NODES + "segmenter_node", ["--params-file", str(pf), "-r",
                                       f"__node:=segmenter_{c}", "-p", f"camera:={c}", *extra], tmp_path,
                                       f"segmenter_{c}") for c, extra in use.items()}
        sent: dict[int, tuple[int, str]] = {}  # depth stamp -> (frame index, camera)
        try:
            probe.spin_until(lambda: all(pubs[c]["depth"].get_subscription_count() > 0 and (
                cams[c].segmentation != "colour" or pubs[c]["colour"].get_subscription_count() > 0) for c in use)
                             and all(pubs["kinect2_2"][k].get_subscription_count() > 0 for k in pubs["kinect2_2"]),
                             DEADLINE, "the segmenters to subscribe",
                             also=lambda: all(p.poll() is None for p in procs.values()) or pytest.fail(
                                 "\n".join(p.stderr for p in procs.values())))
            k = 0
            while min(len(clouds[c]) for c in use) < 3:
                assert k < 30, {c: len(v) for c, v in clouds.items()}
                i, shift = k % len(frames), t0 + (k // len(frames)) * loop_ns
                for c in use:
                    f = frames[i][c]
                    if f.depth_time is None:
                        continue
                    stamp = f.depth_time.stamp_ns + shift
                    sent[stamp] = (i, c)
                    pubs[c]["info"].publish(msgs.intrinsics_to_camera_info(f.intrinsics, stamp, f.frame_id))
                    pubs[c]["depth"].publish(msgs.array_to_image(f.depth, "16UC1", stamp, f.frame_id))
                    if f.color_time is not None:
                        pubs[c]["colour"].publish(msgs.array_to_image(f.color, "bgr8", f.color_time.stamp_ns + shift,
                                                                      f.frame_id))
                    if f.points_time is not None and c == "kinect2_2":
                        pubs[c]["points"].publish(msgs.xyz_to_cloud(deproject(f.depth, f.intrinsics),
                                                                    f.points_time.stamp_ns + shift, f.frame_id,
                                                                    bgr=f.color))
                n = {c: len(clouds[c]) for c in use}
                deadline = time.monotonic() + 2.0  # a frame the sync cannot pair gives nothing: go on
                while time.monotonic() < deadline and any(len(clouds[c]) == n[c] for c in use):
                    probe.executor.spin_once(timeout_sec=0.05)
                k += 1
        finally:
            codes = {c: p.interrupt() for c, p in procs.items()}
    for c, p in procs.items():
        assert codes[c] == 0 and "Traceback" not in p.stderr, p.stderr

    for c in use:
        cam = cams[c]
        core = PersonSegmenter(DetectionConfig.for_camera(c, cam.segmentation, near=cam.near),
                               frames[0][c].intrinsics, cam.segmentation, T_world_cam=cam.T_world_cam, camera=c,
                               near=cam.near)
        for m in clouds[c]:
            stamp = msgs.header_ns(m)
            i, cc = sent[stamp]  # the depth image's stamp
            assert cc == c and m.header.frame_id == f"{c}_ir_optical_frame"
            f = frames[i][c]
            want = core.segment(f.depth, f.color if cam.segmentation == "colour" else None,
                                deproject(f.depth, f.intrinsics) if c == "kinect2_2" else None).points_cam
            got = msgs.cloud_to_xyz(m)
            assert got.shape == want.shape and np.array_equal(got, want), (c, i, got.shape, want.shape)
        if cam.segmentation == "background":  # the first frame is learnt (the person in it too: the
            assert len(msgs.cloud_to_xyz(clouds[c][0])) == 0  # core finds little to segment after)
        else:
            assert max(len(msgs.cloud_to_xyz(m)) for m in clouds[c]) > 500


# ------------------------------------------------------------------------------ the whole graph
class Graph:
    """The seven node processes and a probe hearing all outputs (the tracker on the seed profile)."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.env = graph_env(workdir / "ros_log")
        self.procs: dict[str, NodeProcess] = {}
        self.stopped: list[NodeProcess] = []
        self.probe = Probe(name="pipeline_probe")
        p = self.probe
        self.clouds = {c: p.subscribe(f"/{c}/person/points", PointCloud2) for c in CAMERAS}
        self.masks = {c: p.subscribe(f"/{c}/person/mask", Image) for c in CAMERAS}
        self.depth = {c: p.subscribe(f"/{c}/sd/image_depth_rect", Image, depth=50) for c in CAMERAS}
        self.fused = p.subscribe("/fivesix/person/points", PointCloud2)
        self.joints = p.subscribe("/fivesix/joints", PoseArray)
        self.cyl = p.subscribe("/fivesix/arm_cylinders", MarkerArray)
        self.pred = p.subscribe("/fivesix/arm_cylinders_predicted", MarkerArray)
        self.status = p.subscribe("/fivesix/status", String)
        self.diag = p.subscribe("/diagnostics", DiagnosticArray)
        self.truth = p.subscribe("/groundtruth/joints", PoseArray)
        for c in CAMERAS:
            self.start_segmenter(c)
        self.start("fusion", "fusion_node", [])
        self.start("tracker", "tracker_node", SEED)  # test_joints_and_cylinders checks the seed's geometry
        # realism clean (the skinned body, the default): these tests are of the graph's plumbing
        # (every node up, sets of all four cameras, latency, drop-out, bad messages), which the
        # thesis level's bursty drops, 15 Hz spells and host stamps would make a matter of luck
        # on a loaded machine (with thesis the fixture timed out: no set of all four in 90 s);
        # those effects have their own tests (test_realism) and benches (bench/realism_bench.py)
        self.start("synthetic_workcell", "synthetic_workcell_node",
                   ["-p", "fps:=5.0", "-p", "frames:=15", "-p", "loop:=true", "-p", "wait_for_subscribers:=1",
                    "-p", "realism:=clean"])

    def start(self, name: str, module: str, extra: list[str]) -> NodeProcess:
        proc = NodeProcess.module(NODES + module, ["--params-file", str(PARAMS_FILE), *extra], self.workdir, name,
                                  self.env)
        self.procs[name] = proc
        return proc

    def start_segmenter(self, camera: str, suffix: str = "") -> NodeProcess:
        return self.start(f"segmenter_{camera}{suffix}", "segmenter_node",
                          ["-r", f"__node:=segmenter_{camera}", "-p", f"camera:={camera}"])

    def alive(self) -> None:
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                pytest.fail(f"{name} exited with {proc.poll()}:\n{proc.stderr[-3000:]}")

    def spin_until(self, cond, what: str, timeout: float = DEADLINE) -> None:
        self.probe.spin_until(cond, timeout, what, also=self.alive)

    def diag_status(self, name: str) -> list[dict[str, str]]:
        return [s[name] for arr in self.diag for s in [statuses(arr)] if name in s]

    def close(self) -> dict[str, int]:
        try:
            return stop_all(self.procs)
        finally:
            for proc in self.stopped:
                proc.close()
            self.probe.close()


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp("pipeline"))
    try:
        g.spin_until(lambda: len(g.joints) >= 5 and all(len(g.clouds[c]) >= 3 for c in CAMERAS) and sum(
            1 for s in status_json(g.status, "fusion") if s["event"] == "set" and s["cameras"] == CAMERAS) >= 3,
            "joints from the whole graph, and sets of all four cameras", timeout=90)
        yield g
    finally:
        codes = g.close()
        for name, proc in g.procs.items():
            assert codes[name] == 0, (name, proc.stderr[-3000:])
            assert "Traceback" not in proc.stderr, (name, proc.stderr[-3000:])


def test_person_clouds_per_camera(graph):
    g = graph
    for c in CAMERAS:
        clouds = list(g.clouds[c])
        depth_stamps = {msgs.header_ns(m) for m in g.depth[c]}
        assert clouds, c
        sizes = []
        for m in clouds:
            assert m.header.frame_id == f"{c}_ir_optical_frame" and m.height == 1 and m.point_step == 12
            xyz = msgs.cloud_to_xyz(m)
            assert xyz.dtype == np.float32 and np.isfinite(xyz).all()
            if len(xyz):
                assert 0.4 < np.median(xyz[:, 2]) < 4.6  # camera optical frame: z forward, metres
            sizes.append(len(xyz))
        assert max(sizes) > 500, (c, sizes)  # the clinician is seen by every camera of the rig
        # stamp = the depth image's (the probe may have missed a best-effort image or two)
        seen = [msgs.header_ns(m) for m in clouds if msgs.header_ns(m) <= max(depth_stamps)]
        assert sum(s in depth_stamps for s in seen) >= 0.7 * len(seen), c
        masks = {msgs.header_ns(m): m for m in g.masks[c]}
        for m in clouds:
            if msgs.header_ns(m) in masks:
                mask = msgs.image_to_array(masks[msgs.header_ns(m)], encodings=("mono8",), shape=(424, 512))
                assert set(np.unique(mask)) <= {0, 255}


def nearest_truth(g: Graph, stamp: int, within_ns: int = 60_000_000) -> np.ndarray | None:
    best = min(g.truth, key=lambda m: abs(msgs.header_ns(m) - stamp), default=None)
    if best is None or abs(msgs.header_ns(best) - stamp) > within_ns:
        return None
    return msgs.pose_array_to_joints(best)


def test_fused_cloud_around_the_true_person(graph):
    g = graph
    checked = 0
    for m in list(g.fused):
        assert m.header.frame_id == "workcell"
        truth = nearest_truth(g, msgs.header_ns(m))
        xyz = msgs.cloud_to_xyz(m)
        if truth is None or len(xyz) < 200:
            continue
        chest, head = truth[JOINT_INDEX["chest"]], truth[JOINT_INDEX["head"]]
        near = ((np.abs(xyz[:, 0] - chest[0]) < 0.9) & (np.abs(xyz[:, 1] - chest[1]) < 0.9)
                & (xyz[:, 2] > 0.0) & (xyz[:, 2] < head[2] + 0.35))  # legs under the table too
        assert near.mean() > 0.97, near.mean()
        assert np.linalg.norm(np.median(xyz[:, :2], axis=0) - chest[:2]) < 0.35
        checked += 1
    assert checked >= 3


def test_joints_and_cylinders(graph):
    g = graph
    fused = {msgs.header_ns(m) for m in g.fused}
    status = {s["stamp_ns"]: s for s in status_json(g.status, "tracker")}
    cyl = {}
    for m in g.cyl:  # the frame's own array (a stale envelope is republished grown, with its stamp)
        cyl.setdefault(msgs.header_ns(m.markers[0]), m)
    body = params_doc()["tracker"]["ros__parameters"]["body"]
    errors = []
    joints = list(g.joints)
    for k, pa in enumerate(joints):
        stamp = msgs.header_ns(pa)
        j = msgs.pose_array_to_joints(pa)  # nine poses, DESIGN order
        if stamp not in status:  # the status goes out last: not here yet
            assert k >= len(joints) - 2
            continue
        s = status[stamp]
        if s.get("event") == "input_lost":  # no cloud for input_timeout (e.g. while starting): no markers of its own
            assert np.isnan(j).all() and stamp > max(st for st in fused if st < stamp)
            continue
        if stamp not in cyl:  # not here yet
            assert k >= len(joints) - 2
            continue
        assert stamp in fused and pa.header.frame_id == "workcell"  # the input's stamp, never now()
        assert s["missing_joints"] == [n for n, row in zip(JOINT_NAMES, j) if np.isnan(row).any()]
        if not s["person"]:
            continue
        for n in ("chest", "neck", "head", "right_shoulder", "left_shoulder"):
            np.testing.assert_allclose(j[JOINT_INDEX[n]], body[n])
        for _, p, c in ARM_BONES:  # each tracked joint a bone away from its parent
            if not np.isnan(j[[p, c]]).any():
                assert np.linalg.norm(j[c] - j[p]) == pytest.approx(BONE, abs=1e-6)
        check_markers(cyl[stamp], j, s)
        truth = nearest_truth(g, stamp)
        if truth is not None and s["frame"] > 0:
            errors += [np.linalg.norm(j[i] - truth[i]) for i in TRACKED_JOINTS if not np.isnan(j[i]).any()]
    assert len(errors) >= 4
    # a sanity check of frames and order (left/right swapped or another frame: > 0.5 m)
    assert np.median(errors) < 0.25, np.round(errors, 3)


def test_latency_and_rates(graph, record_property):
    g = graph
    n0 = len(g.joints)
    t0 = time.monotonic()
    g.spin_until(lambda: len(g.joints) >= n0 + 10, "ten more tracker outputs")
    dt = time.monotonic() - t0
    st = [s for s in status_json(g.status, "tracker") if "latency_ms" in s][-10:]
    lat = np.array([s["latency_ms"] for s in st])
    proc = np.array([s["processing_ms"] for s in st])
    diag = g.diag_status("synthetic_workcell: live rendering")
    fusion = g.diag_status("fusion")
    rates = {"tracker_hz": round(10 / dt, 2), "latency_ms_median": float(np.median(lat)),
             "latency_ms_max": float(lat.max()), "tracker_processing_ms_median": float(np.median(proc)),
             "fused_hz_diag": fusion[-1].get("rate_hz") if fusion else None,
             "synthetic_achieved_hz": diag[-1].get("achieved_hz") if diag else None,
             "fuse_ms_median": fusion[-1].get("fuse_ms_median") if fusion else None}
    for c in CAMERAS:
        seg = g.diag_status(f"segmenter_{c}: {c}")
        if seg:
            rates[f"{c}_hz"] = seg[-1].get("rate_hz")
            rates[f"{c}_segment_ms_median"] = seg[-1].get("segment_ms_median")
    record_property("pipeline_rates", rates)
    print("pipeline rates:", json.dumps(rates))
    assert (lat > 0).all() and np.median(lat) < 5000  # stamped at capture, published later


def test_camera_dropout_and_return(graph):
    g = graph
    seg = g.procs["segmenter_kinect2_3"]
    assert seg.interrupt() == 0, seg.stderr  # SIGINT: a clean stop
    g.stopped.append(seg)
    del g.procs["segmenter_kinect2_3"]
    n_sets = len(status_json(g.status, "fusion"))

    def three_camera_sets() -> list[dict]:
        return [s for s in status_json(g.status, "fusion")[n_sets:]
                if s["event"] == "set" and s["cameras"] == ["kinect2_1", "kinect2_2", "kinect2_4"]]

    g.spin_until(lambda: any(s.get("event") == "camera_stale" and s["camera"] == "kinect2_3"
                             for s in status_json(g.status, "fusion")[n_sets:]), "fusion to report kinect2_3 stale")
    n_fused = len(g.fused)
    g.spin_until(lambda: len(three_camera_sets()) >= 3 and len(g.fused) >= n_fused + 3,
                 "fused clouds from the three other cameras")
    s = three_camera_sets()[-1]
    assert s["stale_cameras"] == ["kinect2_3"] and s["missing_cameras"] == ["kinect2_3"]
    g.spin_until(lambda: any(d.get("state") == "stale" for d in g.diag_status("fusion: kinect2_3")),
                 "/diagnostics to report kinect2_3 stale")
    d = [d for d in g.diag_status("fusion: kinect2_3") if d.get("state") == "stale"][-1]
    assert d["_level"] == 1 and float(d["silent_s"]) > 1.0 and d["rate_hz"] is not None
    assert "kinect2_3" in [d for d in g.diag_status("fusion")][-1]["stale_cameras"]
    ok = [d for d in g.diag_status("fusion: kinect2_1")][-1]
    assert ok["state"] == "ok" and float(ok["rate_hz"]) > 0.5
    n_tracked = len(g.joints)
    g.spin_until(lambda: len(g.joints) >= n_tracked + 2, "the tracker to go on with three cameras")

    # started again: taken back
    n_back = len(status_json(g.status, "fusion"))
    g.start_segmenter("kinect2_3", "_restarted")
    g.spin_until(lambda: any(s.get("event") == "camera_back" and s["camera"] == "kinect2_3"
                             for s in status_json(g.status, "fusion")[n_back:]), "kinect2_3 to be taken back")
    g.spin_until(lambda: sum(1 for s in status_json(g.status, "fusion")[n_back:]
                             if s["event"] == "set" and s["cameras"] == CAMERAS) >= 2, "four-camera sets again")
    n_diag = len(g.diag)
    g.spin_until(lambda: any("fusion: kinect2_3" in statuses(a) and statuses(a)["fusion: kinect2_3"]["state"] == "ok"
                             for a in g.diag[n_diag:]), "/diagnostics to report kinect2_3 ok")


def test_malformed_message_is_dropped(graph):
    g = graph
    p = g.probe
    pub = p.node.create_publisher(Image, "/kinect2_1/sd/image_depth_rect", sensor_qos(5))
    g.spin_until(lambda: pub.get_subscription_count() >= 1, "the segmenter to hear the probe")
    wrong_encoding = msgs.array_to_image(np.zeros((424, 512, 3), np.uint8), "bgr8", time.time_ns(),
                                         "kinect2_1_ir_optical_frame")
    wrong_size = msgs.array_to_image(np.zeros((10, 10), np.uint16), "16UC1", time.time_ns(),
                                     "kinect2_1_ir_optical_frame")
    name = "segmenter_kinect2_1: kinect2_1"

    def dropped() -> int:
        return max((int(d.get("dropped_bad_messages", 0)) for d in g.diag_status(name)), default=0)

    for bad in (wrong_encoding, wrong_size):
        before = dropped()
        deadline = time.monotonic() + DEADLINE
        while dropped() < before + 1:  # best effort: send again until the node has counted it
            assert time.monotonic() < deadline, "the segmenter did not count the bad message"
            pub.publish(bad)
            t = time.monotonic() + 1.5  # its diagnostics come once a second
            while time.monotonic() < t and dropped() < before + 1:
                p.executor.spin_once(timeout_sec=0.05)
            g.alive()
    n = len(g.clouds["kinect2_1"])
    g.spin_until(lambda: len(g.clouds["kinect2_1"]) >= n + 3, "person clouds after the bad messages")
    err = g.procs["segmenter_kinect2_1"].stderr  # one line (throttled), for whichever came first
    assert re.search(r"dropped a message \(\d+ so far\): /kinect2_1/sd/image_depth_rect: (image encoding 'bgr8' "
                     r"not accepted \(expected 16UC1, mono16\)|16UC1 image is 10x10, expected 512x424)", err), err
    p.node.destroy_publisher(pub)
