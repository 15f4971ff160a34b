"""The algorithm nodes' pure helpers, without a graph: marker, status, diagnostics and collision
conversions (nodes/msgs.py), the tracker node's envelope and collision-scene bookkeeping, the
segmenter's flat detection parameters, the unknown-parameter check, and config/workcell.yaml
holding every parameter of the three nodes."""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message
from shape_msgs.msg import SolidPrimitive
from visualization_msgs.msg import Marker

from fivesix_tracking import collision_scene
from fivesix_tracking.config import load_cameras
from fivesix_tracking.detection.config import DetectionConfig
from fivesix_tracking.joints import JOINT_NAMES, N_JOINTS
from fivesix_tracking.nodes import fusion_node, markers, msgs, runtime, segmenter_node, tracker_node
from fivesix_tracking.nodes.msgs import MessageError
from fivesix_tracking.nodes.runtime import ParameterError
from fivesix_tracking.transforms import axis_quaternion, quat_to_matrix
from fivesix_tracking.tracker import build_tracker, envelope, make_config
from fivesix_tracking.tracker.body_config import body_config_from_dict

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

PARAMS_FILE = Path(__file__).resolve().parents[1] / "config" / "workcell.yaml"
STAMP = 1_767_225_600_123_456_789


def wire(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def doc() -> dict:
    return yaml.safe_load(PARAMS_FILE.read_text())


def body():
    return body_config_from_dict({"joints": doc()["tracker"]["ros__parameters"]["body"]})


# ------------------------------------------------------------------------------ markers
@pytest.mark.parametrize("axis", [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0.3, -0.5, 0.2), (-1e-3, 0, -1)])
def test_axis_quaternion_takes_z_onto_the_axis(axis):
    q = axis_quaternion(axis)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    a = np.asarray(axis, float)
    np.testing.assert_allclose(quat_to_matrix(q)[:, 2], a / np.linalg.norm(a), atol=1e-9)


def test_cylinder_marker_follows_design():
    a, b = np.array([0.1, -0.2, 1.3]), np.array([0.3, -0.1, 1.1])
    m = wire(markers.cylinder_marker(a, b, 0.05, marker_id=4, ns="arm_cylinders", stamp_ns=STAMP, frame_id="workcell"))
    assert (m.type, m.action, m.id, m.ns, m.header.frame_id) == (Marker.CYLINDER, Marker.ADD, 4, "arm_cylinders",
                                                                "workcell")
    assert msgs.header_ns(m) == STAMP
    assert m.scale.x == m.scale.y == pytest.approx(0.1)  # the diameter
    assert m.scale.z == pytest.approx(np.linalg.norm(b - a))  # the length
    np.testing.assert_allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z], (a + b) / 2)  # midpoint
    o = m.pose.orientation
    np.testing.assert_allclose(quat_to_matrix([o.x, o.y, o.z, o.w])[:, 2], (b - a) / np.linalg.norm(b - a), atol=1e-9)
    ga, gb, r = markers.marker_cylinder(m)
    np.testing.assert_allclose(ga, a, atol=1e-9)
    np.testing.assert_allclose(gb, b, atol=1e-9)
    assert r == pytest.approx(0.05)
    # a missing cap, zero length: a DELETE of the same id
    for bad in ((a, np.full(3, np.nan)), (a, a)):
        d = markers.cylinder_marker(*bad, 0.05, marker_id=4, ns="arm_cylinders", stamp_ns=STAMP, frame_id="workcell")
        assert (d.action, d.id, d.ns) == (Marker.DELETE, 4, "arm_cylinders")
    with pytest.raises(MessageError, match="not an added CYLINDER"):
        markers.marker_cylinder(markers.delete_marker(1, "x", STAMP, "workcell"))


def test_sphere_and_box_markers():
    s = markers.sphere_marker([1, 2, 3], 0.04, marker_id=2, ns="joints", stamp_ns=STAMP, frame_id="workcell")
    assert s.type == Marker.SPHERE and s.scale.x == s.scale.y == s.scale.z == pytest.approx(0.08)
    assert markers.sphere_marker([np.nan] * 3, 0.04, marker_id=2, ns="joints", stamp_ns=STAMP,
                              frame_id="workcell").action == Marker.DELETE
    axes = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # rows: the box's x, y, z
    b = markers.box_marker([0, 0, 1], axes, [0.1, 0.2, 0.3], marker_id=0, ns="body", stamp_ns=STAMP, frame_id="workcell")
    o = b.pose.orientation
    np.testing.assert_allclose(quat_to_matrix([o.x, o.y, o.z, o.w]), axes.T, atol=1e-9)
    assert (b.type, b.scale.x, b.scale.y, b.scale.z) == (Marker.CUBE, pytest.approx(0.2), pytest.approx(0.4),
                                                         pytest.approx(0.6))


def tracked(cloud: np.ndarray | None = None):
    tr = build_tracker(body(), make_config("seed"))
    return tr.step(np.zeros((0, 3), np.float32) if cloud is None else cloud)


def with_joints(r, present, predicted=None, **kw):
    """The TrackResult ``r`` with only ``present`` joints (the others NaN), optionally a prediction."""
    joints = np.where(present[:, None], r.hypothesis, np.nan)
    return dataclasses.replace(r, joints=joints, present=present, predicted=predicted, **kw)


#: every (ns, id) a marker array holds, each frame (tracker_node's docstring)
ALL_IDS = ({("arm_cylinders", i) for i in (4, 5, 7, 8)} | {("arm_cylinder_ends", k) for i in (4, 5, 7, 8)
                                                             for k in (2 * i, 2 * i + 1)}
           | {("arm_reach", i) for i in (4, 5, 7, 8)} | {("joints", i) for i in range(N_JOINTS)}
           | {("body", 0), ("body", 2)})


def sphere_of(m):
    assert m.type == Marker.SPHERE and m.action == Marker.ADD and m.scale.x == m.scale.y == m.scale.z
    return np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]), m.scale.x / 2


def test_result_markers_show_the_envelope_with_stable_ids_and_deletes():
    r = tracked()
    present = np.ones(N_JOINTS, dtype=bool)
    present[[5, 7, 8]] = False  # the right wrist, the left elbow and wrist missing
    rr = with_joints(r, present)
    lat = 0.1
    env = envelope.envelopes(rr, lat, 0.3, envelope.EnvelopeConfig())
    assert env.fallback and {c.name for c in env.current} == {"right_upper_arm", "right_forearm_reach",
                                                              "left_arm_reach"}
    ma = markers.result_markers(env.current, rr.joints, present, r.shapes.torso, r.shapes.head, True, STAMP,
                                     "workcell", joint_radius=0.04)
    by = {(m.ns, m.id): m for m in ma.markers}
    assert len(by) == len(ma.markers) and set(by) == ALL_IDS
    added = {k for k, m in by.items() if m.action == Marker.ADD}
    assert added == ({("arm_cylinders", 4), ("arm_cylinder_ends", 8), ("arm_cylinder_ends", 9), ("arm_reach", 5),
                      ("arm_reach", 7), ("body", 0), ("body", 2)} | {("joints", i) for i in np.flatnonzero(present)})
    assert all(m.action == Marker.DELETE for k, m in by.items() if k not in added)
    # the right upper arm: the capsule shoulder -> elbow, bare 5 cm + 4 cm + 1.6 m/s x 0.1 s, and its end spheres
    radius = 0.05 + 0.04 + 1.6 * lat
    a, b, rad = markers.marker_cylinder(by[("arm_cylinders", 4)])
    np.testing.assert_allclose(a, rr.joints[3], atol=1e-9)
    np.testing.assert_allclose(b, rr.joints[4], atol=1e-9)
    assert rad == pytest.approx(radius) and rad > 0.05
    for k, end in ((8, a), (9, b)):
        c, sr = sphere_of(by[("arm_cylinder_ends", k)])
        np.testing.assert_allclose(c, end, atol=1e-9)
        assert sr == pytest.approx(radius)
    # the reach spheres: the right forearm's around the elbow, the whole left arm's around the shoulder
    c, sr = sphere_of(by[("arm_reach", 5)])
    np.testing.assert_allclose(c, rr.joints[4], atol=1e-9)
    assert sr == pytest.approx(0.30 + 0.12 + radius)
    c, sr = sphere_of(by[("arm_reach", 7)])
    np.testing.assert_allclose(c, rr.joints[6], atol=1e-9)
    assert sr == pytest.approx(0.34 + 0.30 + 0.12 + radius)
    assert by[("arm_reach", 7)].color.a < by[("arm_cylinders", 4)].color.a  # fainter
    # the bare tracked joints stay visible as the joint spheres
    c, sr = sphere_of(by[("joints", 4)])
    np.testing.assert_allclose(c, rr.joints[4])
    assert sr == pytest.approx(0.04)
    assert by[("body", 0)].type == Marker.CUBE and by[("body", 2)].type == Marker.CYLINDER

    # the prediction (the seed's fallback): the same capsules grown by 1.6 m/s x 0.3 s, own namespaces,
    # the torso and head grown by the margin
    margin = tracker_node.prediction_margin(1.6, env.horizon_s, lat)
    pm = markers.result_markers(env.predicted, rr.joints, present, r.shapes.torso, r.shapes.head, True, STAMP,
                                     "workcell", joint_radius=0.04, body_margin=margin, suffix="_predicted",
                                     rgba=markers.RGBA_PREDICTED)
    grown = {(m.ns, m.id): m for m in pm.markers}
    assert set(grown) == {(ns + "_predicted", i) for ns, i in ALL_IDS}
    ga, gb, gr = markers.marker_cylinder(grown[("arm_cylinders_predicted", 4)])
    np.testing.assert_allclose(ga, a, atol=1e-9)
    np.testing.assert_allclose(gb, b, atol=1e-9)
    assert gr == pytest.approx(radius + 1.6 * 0.3)
    assert sphere_of(grown[("arm_reach_predicted", 7)])[1] == pytest.approx(0.34 + 0.30 + 0.12 + radius + 0.48)
    assert grown[("body_predicted", 0)].scale.x == pytest.approx(by[("body", 0)].scale.x + 2 * margin)
    assert grown[("joints_predicted", 0)].scale.x == pytest.approx(2 * 0.04)
    # nobody: everything deleted, the same (ns, id)s
    gone = markers.result_markers(env.current, rr.joints, present, None, None, False, STAMP, "workcell",
                                       joint_radius=0.04)
    assert all(m.action == Marker.DELETE for m in gone.markers) and {(m.ns, m.id) for m in gone.markers} == ALL_IDS
    with pytest.raises(KeyError, match="right_hand"):
        markers.result_markers((envelope.Capsule("right_hand", a, b, 0.1),), rr.joints, present, None, None,
                                    True, STAMP, "workcell", joint_radius=0.04)


def test_result_markers_whole_arms_drop_and_prediction():
    r = tracked()
    present = np.ones(N_JOINTS, dtype=bool)
    rr = with_joints(r, present)
    env = envelope.envelopes(rr, 0.0, 0.3, envelope.EnvelopeConfig())
    by = {(m.ns, m.id): m for m in markers.result_markers(
        env.current, rr.joints, present, r.shapes.torso, r.shapes.head, True, STAMP, "workcell",
        joint_radius=0.04).markers}
    assert all(by[("arm_cylinders", i)].action == Marker.ADD for i in (4, 5, 7, 8))
    assert all(by[("arm_reach", i)].action == Marker.DELETE for i in (4, 5, 7, 8))
    a, b, rad = markers.marker_cylinder(by[("arm_cylinders", 5)])  # the right forearm goes on past the wrist: the hand
    np.testing.assert_allclose(a, rr.joints[4], atol=1e-9)
    forearm = rr.joints[5] - rr.joints[4]
    np.testing.assert_allclose(b, rr.joints[5] + 0.12 * forearm / np.linalg.norm(forearm), atol=1e-9)
    assert by[("arm_cylinders", 5)].scale.z == pytest.approx(np.linalg.norm(forearm) + 0.12)
    np.testing.assert_allclose(sphere_of(by[("arm_cylinder_ends", 11)])[0], b, atol=1e-9)
    assert rad == pytest.approx(0.09)
    # missing: drop leaves the limb out, no reach sphere
    present[[7, 8]] = False
    rr = with_joints(r, present)
    env = envelope.envelopes(rr, 0.0, 0.3, envelope.EnvelopeConfig(missing="drop"))
    ma = markers.result_markers(env.current, rr.joints, present, r.shapes.torso, r.shapes.head, True, STAMP,
                                     "workcell", joint_radius=0.04)
    assert not [m for m in ma.markers if m.ns in ("arm_reach", "arm_cylinder_ends") and m.action == Marker.ADD
                and m.id >= 14]
    assert all(m.action == Marker.DELETE for m in ma.markers if m.ns == "arm_reach")
    # a tracker that predicts: the predicted capsules between the predicted joints
    shift = np.array([0.2, 0.0, 0.0])
    rp = with_joints(r, np.ones(N_JOINTS, dtype=bool), predicted=r.hypothesis + shift,
                     predicted_sigma=np.zeros(N_JOINTS), horizon_s=0.5)
    env = envelope.envelopes(rp, 0.0, 0.3, envelope.EnvelopeConfig())
    assert not env.fallback and env.horizon_s == 0.5
    pm = markers.result_markers(env.predicted, rp.predicted, rp.present, r.shapes.torso, r.shapes.head, True,
                                     STAMP, "workcell", joint_radius=0.04, suffix="_predicted")
    byp = {(m.ns, m.id): m for m in pm.markers}
    pa, pb, _ = markers.marker_cylinder(byp[("arm_cylinders_predicted", 7)])
    np.testing.assert_allclose(pa, rp.joints[6] + shift, atol=1e-9)
    np.testing.assert_allclose(pb, rp.joints[7] + shift, atol=1e-9)
    np.testing.assert_allclose(sphere_of(byp[("joints_predicted", 8)])[0], rp.joints[8] + shift, atol=1e-9)


def test_inflate_cylinder_holds_everything_within_the_margin():
    rng = np.random.default_rng(3)
    a, b, r, margin = np.array([0.0, 0, 1]), np.array([0.2, 0.1, 1.2]), 0.05, 0.3
    ia, ib, ir = envelope.inflate_cylinder(a, b, r, margin)
    from fivesix_tracking.tracker.shapes import Cylinder

    inner, outer = Cylinder("x", a, b, r), Cylinder("x", ia, ib, ir)
    pts = rng.uniform(-1, 1.5, (20000, 3)) + [0, 0, 0.6]
    # points within `margin` of the solid cylinder are all inside the grown one, farther ones are not
    length = np.linalg.norm(b - a)
    s = (pts - a) @ (b - a) / length
    radial = np.linalg.norm(pts - a - s[:, None] * (b - a) / length, axis=1)
    dist = np.hypot(np.maximum(radial - r, 0), np.maximum(np.maximum(-s, s - length), 0))
    assert outer.contains(pts[dist <= margin * 0.999]).all() and (dist <= margin).sum() > 100
    assert inner.contains(pts).sum() < outer.contains(pts).sum()
    assert ir == pytest.approx(r + margin) and np.linalg.norm(ib - ia) == pytest.approx(length + 2 * margin)
    assert envelope.inflate_cylinder is envelope.inflate_cylinder  # one implementation, in tracker/envelope.py
    assert tracker_node.prediction_margin is envelope.prediction_margin
    assert tracker_node.prediction_margin(1.6, 0.3, 0.1) == pytest.approx(0.64)
    assert tracker_node.prediction_margin(1.6, 0.3, -0.5) == pytest.approx(0.48)  # a negative latency is 0


# ------------------------------------------------------------------------------ collision objects
def test_collision_scene_add_move_remove():
    scene = collision_scene.CollisionScene("p_")
    cyl = collision_scene.cylinder_shape("right_forearm", np.zeros(3), np.array([0, 0, 0.27]), 0.05)
    box = collision_scene.box_shape("torso", np.zeros(3), np.eye(3), np.array([0.1, 0.2, 0.3]))
    assert cyl.dimensions == (0.27, 0.05) and box.dimensions == (0.2, 0.4, 0.6)  # [height, radius], [x, y, z]
    assert [(op, oid) for op, oid, _ in scene.update([cyl, box])] == [("add", "p_right_forearm"), ("add", "p_torso")]
    assert [op for op, _, _ in scene.update([cyl, box])] == ["move", "move"]
    longer = collision_scene.cylinder_shape("right_forearm", np.zeros(3), np.array([0, 0, 0.3]), 0.05)
    assert [(op, oid) for op, oid, _ in scene.update([box, longer])] == [("move", "p_torso"), ("add", "p_right_forearm")]
    assert [(op, oid) for op, oid, _ in scene.update([box])] == [("move", "p_torso"), ("remove", "p_right_forearm")]
    assert [(op, oid) for op, oid, _ in scene.clear()] == [("remove", "p_torso")] and not scene.objects


def test_solid_primitive_dimensions():
    p = msgs.solid_primitive("cylinder", [0.27, 0.05])
    assert p.type == SolidPrimitive.CYLINDER
    assert p.dimensions[SolidPrimitive.CYLINDER_HEIGHT] == 0.27 and p.dimensions[SolidPrimitive.CYLINDER_RADIUS] == 0.05
    assert list(msgs.solid_primitive("box", [1, 2, 3]).dimensions) == [1, 2, 3]
    with pytest.raises(MessageError, match="a cylinder needs 2 dimensions"):
        msgs.solid_primitive("cylinder", [1, 2, 3])


class FakeCollisionObject:  # the fields of moveit_msgs/CollisionObject that we set
    ADD, REMOVE, APPEND, MOVE = 0, 1, 2, 3

    def __init__(self):
        self.header = self.pose = None
        self.id, self.operation, self.primitives, self.primitive_poses = "", 0, [], []


def install_fake_moveit(monkeypatch):
    fake = types.ModuleType("moveit_msgs.msg")
    fake.CollisionObject = FakeCollisionObject
    monkeypatch.setitem(sys.modules, "moveit_msgs", types.ModuleType("moveit_msgs"))
    monkeypatch.setitem(sys.modules, "moveit_msgs.msg", fake)
    monkeypatch.setattr(msgs, "_MOVEIT", [])
    assert msgs.moveit_available()
    return FakeCollisionObject


@pytest.fixture
def fake_moveit(monkeypatch):
    return install_fake_moveit(monkeypatch)


def test_collision_object_with_and_without_moveit(monkeypatch):
    if not msgs.moveit_available():
        with pytest.raises(MessageError, match="moveit_msgs is not installed"):
            msgs.collision_object("x", "add", STAMP, "workcell", shape="box", dimensions=[1, 1, 1])
    install_fake_moveit(monkeypatch)
    s = collision_scene.cylinder_shape("head", np.array([0, 0, 1.4]), np.array([0, 0, 1.7]), 0.11)
    add = msgs.collision_object("p_head", "add", STAMP, "workcell", shape=s.kind, dimensions=s.dimensions,
                                position=s.position, orientation=s.orientation)
    assert add.operation == FakeCollisionObject.ADD and add.id == "p_head" and add.header.frame_id == "workcell"
    assert msgs.header_ns(add) == STAMP
    assert add.primitives[0].type == SolidPrimitive.CYLINDER and list(add.primitives[0].dimensions) == [0.3, 0.11]
    assert add.pose.position.z == pytest.approx(1.55) and add.primitive_poses[0].orientation.w == 1.0
    move = msgs.collision_object("p_head", "move", STAMP, "workcell", position=(1, 2, 3))
    assert move.operation == FakeCollisionObject.MOVE and move.pose.position.x == 1 and not move.primitives
    assert msgs.collision_object("p_head", "remove", STAMP, "workcell").operation == FakeCollisionObject.REMOVE


def test_collision_objects_are_the_current_envelope(fake_moveit):
    r = tracked()
    present = np.ones(N_JOINTS, dtype=bool)
    present[8] = False  # the left wrist missing
    rr = with_joints(r, present)
    env = envelope.envelopes(rr, 0.05, 0.3, envelope.EnvelopeConfig())
    shapes = collision_scene.collision_shapes(env.current, r.shapes.torso, r.shapes.head)
    assert [s.name for s in shapes] == ["right_upper_arm", "right_forearm", "left_upper_arm", "left_forearm_reach",
                                        "torso", "head"]
    radius = 0.05 + 0.04 + 1.6 * 0.05
    for s, cap in zip(shapes, env.current):
        assert s.kind == "cylinder" and s.dimensions == (pytest.approx(cap.length + 2 * cap.radius, abs=1e-6),
                                                         pytest.approx(cap.radius, abs=1e-6))
        np.testing.assert_allclose(s.position, cap.centre, atol=1e-9)
        axis = quat_to_matrix(s.orientation)[:, 2]
        if cap.length > 0:  # a reach sphere: any axis
            np.testing.assert_allclose(axis, cap.axis, atol=1e-9)
    assert shapes[0].dimensions[1] == pytest.approx(radius) and radius > 0.05  # not the bare 5 cm cylinder
    assert shapes[3].dimensions == (pytest.approx(2 * (0.42 + radius), abs=1e-6), pytest.approx(0.42 + radius, abs=1e-6))
    assert shapes[4].kind == "box" and shapes[5].dimensions[1] == pytest.approx(r.shapes.head.radius)
    # ... through the scene to moveit_msgs: the cylinders' [height, radius]
    scene = collision_scene.CollisionScene("p_")
    ops = scene.update(shapes)
    assert [op for op, _, _ in ops] == ["add"] * 6
    op, oid, s = ops[0]
    obj = msgs.collision_object(oid, op, STAMP, "workcell", shape=s.kind, dimensions=s.dimensions, position=s.position,
                                orientation=s.orientation)
    assert obj.id == "p_right_upper_arm" and obj.operation == fake_moveit.ADD
    assert list(obj.primitives[0].dimensions) == pytest.approx([env.current[0].length + 2 * radius, radius])
    # the wrist back: the reach sphere's object removed, the forearm's added
    env2 = envelope.envelopes(with_joints(r, np.ones(N_JOINTS, dtype=bool)), 0.05, 0.3, envelope.EnvelopeConfig())
    ops = scene.update(collision_scene.collision_shapes(env2.current, r.shapes.torso, r.shapes.head))
    assert ("add", "p_left_forearm") in [(op, oid) for op, oid, _ in ops]
    assert ("remove", "p_left_forearm_reach") in [(op, oid) for op, oid, _ in ops]
    assert [op for op, oid, _ in ops if oid == "p_right_upper_arm"] == ["move"]  # same latency: same size


# ------------------------------------------------------------------------------ status, diagnostics
def test_status_json_is_strict():
    m = msgs.json_string({"a": np.float32(1.5), "b": np.nan, "c": np.array([1, 2]), "d": np.bool_(True)})
    assert m.data == '{"a":1.5,"b":null,"c":[1,2],"d":true}'
    assert msgs.string_json(wire(m)) == {"a": 1.5, "b": None, "c": [1, 2], "d": True}
    from std_msgs.msg import String

    with pytest.raises(MessageError, match="/s: not JSON"):
        msgs.string_json(String(data="{"), "/s")
    with pytest.raises(MessageError, match="expected a JSON object"):
        msgs.string_json(String(data="[1]"), "/s")


def test_diagnostics():
    st = msgs.diagnostic_status("fusion: kinect2_3", "warn", "stale", {"rate_hz": 4.99999, "stale": True,
                                                                         "cams": ["a", "b"], "n": 3,
                                                                         "nan": math.nan})
    arr = wire(msgs.diagnostic_array([st], STAMP))
    assert msgs.header_ns(arr) == STAMP and arr.status[0].level == msgs.DIAG_LEVELS["warn"]
    assert msgs.diagnostic_values(arr.status[0]) == {"rate_hz": "5", "stale": "true", "cams": "a,b", "n": "3",
                                                     "nan": "nan"}


# ------------------------------------------------------------------------------ parameters
@pytest.mark.parametrize("camera", ["kinect2_1", "kinect2_3", "kinect2_9"])
def test_detection_parameters_round_trip(camera):
    base = DetectionConfig.for_camera(camera, "colour")
    flat = segmenter_node.detection_parameters(base.to_dict())
    assert "mode" not in flat and len(flat["colour.seed_zone"]) == 6
    if camera == "kinect2_9":  # no robot seed box for an unknown camera: off, as NaN
        assert len(flat["robot.seed_box"]) == 1 and math.isnan(flat["robot.seed_box"][0])
    mapping = segmenter_node.detection_mapping(flat)
    assert DetectionConfig.from_dict(mapping, base) == base


def test_detection_mapping_switches_off_and_checks_lengths():
    m = segmenter_node.detection_mapping({"growing.table_max_height_m": math.nan, "points.workcell_box": [math.nan],
                                          "robot.seed_box": [1.0, 0.0, 5.0, 4.0]})
    assert m == {"growing": {"table_max_height_m": None}, "points": {"workcell_box": None},
                 "robot": {"seed_box": [1, 0, 5, 4]}}
    with pytest.raises(ParameterError, match=r"parameter 'segmenter.detection.robot.zone': expected 6 numbers "
                                             r"\[xmin, xmax, ymin, ymax, zmin, zmax\] in metres, or \[.nan\] for off"):
        segmenter_node.detection_mapping({"robot.zone": [0.0, 1.0]}, "segmenter.detection.")


class FakeNode:
    def __init__(self, overrides, declared):
        self._parameter_overrides = dict.fromkeys(overrides)
        self._parameters = dict.fromkeys(declared)

    def get_name(self):
        return "fusion"


def test_reject_unknown_parameters():
    shared = ["workcell_frame", "cameras", "kinect2_1.translation", "kinect2_1.rotation", "segmenter.use_points",
              "use_sim_time", "qos_overrides./x.reliability"]
    runtime.reject_unknown_parameters(FakeNode(shared + ["slop"], ["slop"]))
    with pytest.raises(ParameterError, match=r"parameter 'slp' is not a parameter of fusion; did you mean 'slop'\?"):
        runtime.reject_unknown_parameters(FakeNode(shared + ["slp"], ["slop"]))
    with pytest.raises(ParameterError, match="parameter 'segmenter.use_points' is not a parameter"):
        runtime.reject_unknown_parameters(FakeNode(shared, []), own_prefixes=("segmenter.",))


def test_tracker_parameter_errors_name_the_key(tmp_path):
    with pytest.raises(ParameterError, match=r"^parameter 'radius': must be > 0.0, got -0.1$"):
        tracker_node.tracker_config({"profile": "seed", "radius": -0.1})
    with pytest.raises(ParameterError, match=r"^parameter 'profile': must be one of \['default', 'seed'\]"):
        tracker_node.tracker_params("thesis")
    with pytest.raises(ParameterError, match="parameter 'body_config' is not set"):
        tracker_node.body_from_params("", {j: [] for j in tracker_node.BODY_JOINTS})
    with pytest.raises(ParameterError, match=r"parameter 'body.head': expected \[x, y, z\]"):
        tracker_node.body_from_params("", {"chest": [0, 0, 1], "neck": [0, 0, 1.2]})
    with pytest.raises(ParameterError, match=r"parameter 'body_config': .*nope.yaml: cannot read body config"):
        tracker_node.body_from_params(str(tmp_path / "nope.yaml"), {})
    (tmp_path / "body.yaml").write_text(yaml.safe_dump({"joints": doc()["tracker"]["ros__parameters"]["body"]}))
    b = tracker_node.body_from_params(str(tmp_path / "body.yaml"), {})
    np.testing.assert_allclose(b.chest, body().chest)


def test_envelope_parameters_are_the_envelope_config():
    params = {p.name: p for p in tracker_node.PARAMS}
    core = envelope.EnvelopeConfig()
    for name, field in (("envelope_k_sigma", "k_sigma"), ("envelope_body_margin", "body_margin"),
                        ("envelope_hand_length", "hand_length"), ("envelope_missing", "missing"),
                        ("max_speed", "max_speed")):
        assert params[name].default == getattr(core, field), name  # the node's defaults are the core's
        assert params[name].description and params[name].check(params[name].default)
    assert params["envelope_k_sigma"].param_type == params["envelope_hand_length"].param_type
    for name, bad in (("envelope_k_sigma", -1.0), ("envelope_body_margin", 2.0), ("envelope_hand_length", -0.1),
                      ("envelope_missing", "grow")):
        assert not params[name].check(bad), name
    assert params["envelope_missing"].expected == "reach or drop"


# ------------------------------------------------------------------------------ config/workcell.yaml
def test_params_file_holds_every_parameter():
    d = doc()
    shared = d["/**"]["ros__parameters"]
    assert [c.name for c in load_cameras(PARAMS_FILE)] == ["kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"]
    flat_shared = segmenter_node._flatten(shared["segmenter"], "segmenter.")

    # the segmenter: its own parameters and every detection field, shared or per camera
    per_camera = {}
    for cam in load_cameras(PARAMS_FILE):
        block = d[f"segmenter_{cam.name}"]["ros__parameters"]
        per_camera[cam.name] = segmenter_node._flatten(block)
        got = {**flat_shared, **per_camera[cam.name]}
        want = {p.name for p in segmenter_node.PARAMS} | {
            segmenter_node.DETECTION_PREFIX + k for k in segmenter_node.detection_parameters(
                DetectionConfig.for_camera(cam.name, cam.segmentation, near=cam.near).to_dict())}
        assert set(got) == want, (cam.name, sorted(set(got) ^ want))
        # ... with the tuned defaults
        cfg = DetectionConfig.from_dict(
            segmenter_node.detection_mapping({k[len(segmenter_node.DETECTION_PREFIX):]: v for k, v in got.items()
                                              if k.startswith(segmenter_node.DETECTION_PREFIX)}),
            DetectionConfig.for_camera(cam.name, cam.segmentation, near=cam.near))
        assert cfg == DetectionConfig.for_camera(cam.name, cam.segmentation, near=cam.near), cam.name
        assert got["segmenter.publish_mask"] is True

    fusion = d["fusion"]["ros__parameters"]
    assert set(fusion) == {p.name for p in fusion_node.PARAMS + fusion_node.fusion_params()} - {"workcell_frame"}
    stale = {p.name: (fusion[p.name], p.default) for p in fusion_node.fusion_params() if fusion[p.name] != p.default}
    assert not stale, f"config/workcell.yaml differs from FusionConfig's defaults (file, core): {stale}"

    # the tracker: its own parameters set, the profile's listed (commented out: set, they would hold
    # whatever the profile) with the seed's values
    tracker = segmenter_node._flatten(d["tracker"]["ros__parameters"])
    profile_params = {p.name: p.default for p in tracker_node.tracker_params("seed")}
    assert set(tracker) == {p.name for p in tracker_node.PARAMS} - {"workcell_frame"}, sorted(tracker)
    text = PARAMS_FILE.read_text().split("\ntracker:", 1)[1]
    listed = {m.group(1): yaml.safe_load(m.group(2)) for m in re.finditer(r"^ {4}# (\w+): (.+?)(?:[ \t]{2,}#.*)?$", text,
                                                                           re.M) if m.group(1) in profile_params}
    assert set(listed) == set(profile_params), sorted(set(listed) ^ set(profile_params))
    for name, value in profile_params.items():
        assert listed[name] == pytest.approx(value), f"config/workcell.yaml lists {name}: {listed[name]}, the seed has {value}"
    assert len(JOINT_NAMES) == 9
