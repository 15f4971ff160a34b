"""nodes/envelope_markers.py and wire/templates.py: the templated marker arrays and pose arrays,
deserialized by rclpy, equal what the rclpy-object path (``markers.result_markers``,
``msgs.joints_to_pose_array``) builds, marker by marker and field by field."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from geometry_msgs.msg import PoseArray
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import MarkerArray

from fivesix_tracking.joints import N_JOINTS
from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.envelope_markers import BONE_IDS, REACH_IDS, EnvelopeMarkers, axis_quaternions
from fivesix_tracking.nodes.markers import RGBA_PREDICTED, result_markers
from fivesix_tracking.tracker.envelope import Capsule
from fivesix_tracking.tracker.shapes import Box, Cylinder
from fivesix_tracking.transforms import axis_quaternion, quat_to_matrix
from fivesix_tracking.wire.templates import build_pose_array

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")
STAMP = 1_767_225_600_123_456_789


def _scene(seed: int, names: set[str], bad: int):
    rng = np.random.default_rng(seed)
    caps = []
    for name in sorted(names):
        a = rng.normal(size=3)
        b = a if name in REACH_IDS else a + rng.normal(size=3) * 0.3
        r = float(rng.uniform(0.05, 0.4))
        caps.append(Capsule(name, a, b, r))
    if bad == 1 and caps:  # a degenerate capsule: a DELETE
        c = caps[0]
        caps[0] = Capsule(c.name, c.a, c.a.copy(), c.radius) if c.name in BONE_IDS else Capsule(c.name, c.a, c.b, 0.0)
    if bad == 2 and caps:
        c = caps[-1]
        caps[-1] = Capsule(c.name, np.array([np.nan, 0, 0]), c.b, c.radius)
    joints = rng.normal(size=(N_JOINTS, 3))
    joints[rng.random(N_JOINTS) < 0.2] = np.nan
    present = rng.random(N_JOINTS) < 0.7
    axes = quat_to_matrix(rng.normal(size=4) / 1.0)
    torso = Box("torso", rng.normal(size=3), axes, rng.uniform(0.05, 0.3, 3))
    head = Cylinder("head", rng.normal(size=3), rng.normal(size=3), 0.1)
    return caps, joints, present, torso, head


def _assert_same(got: MarkerArray, want: MarkerArray) -> None:
    want = deserialize_message(serialize_message(want), MarkerArray)  # colours as float32, as a subscriber sees them
    assert len(got.markers) == len(want.markers)
    for g, w in zip(got.markers, want.markers):
        key = f"{w.ns}/{w.id}"
        assert (g.header.stamp.sec, g.header.stamp.nanosec, g.header.frame_id) == (
            w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id), key
        assert (g.ns, g.id, g.type, g.action) == (w.ns, w.id, w.type, w.action), key
        gp, wp = g.pose, w.pose
        np.testing.assert_allclose(
            [gp.position.x, gp.position.y, gp.position.z, gp.orientation.x, gp.orientation.y, gp.orientation.z,
             gp.orientation.w, g.scale.x, g.scale.y, g.scale.z],
            [wp.position.x, wp.position.y, wp.position.z, wp.orientation.x, wp.orientation.y, wp.orientation.z,
             wp.orientation.w, w.scale.x, w.scale.y, w.scale.z], rtol=1e-12, atol=1e-15, err_msg=key)
        assert (g.color.r, g.color.g, g.color.b, g.color.a) == (w.color.r, w.color.g, w.color.b, w.color.a), key
        assert (g.lifetime.sec, g.lifetime.nanosec, g.frame_locked, list(g.points), list(g.colors), g.text,
                g.mesh_resource, g.texture_resource, g.mesh_use_embedded_materials) == (
            w.lifetime.sec, w.lifetime.nanosec, w.frame_locked, list(w.points), list(w.colors), w.text,
            w.mesh_resource, w.texture_resource, w.mesh_use_embedded_materials), key


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), names=st.sets(st.sampled_from(sorted({*BONE_IDS, *REACH_IDS}))),
       person=st.booleans(), predicted=st.booleans(), bad=st.integers(0, 2),
       frame=st.sampled_from(["workcell", "w", "", "a_frame_of_odd_length"]), margin=st.floats(0, 0.5))
def test_templated_markers_equal_result_markers(seed, names, person, predicted, bad, frame, margin):
    caps, joints, present, torso, head = _scene(seed, names, bad)
    kw = dict(suffix="_predicted", rgba=RGBA_PREDICTED) if predicted else {}
    want = result_markers(caps, joints, present, torso, head, person, STAMP, frame, joint_radius=0.04,
                          body_margin=margin, **kw)
    fast = EnvelopeMarkers(frame, 0.04, **kw)
    got = deserialize_message(fast.serialize(caps, joints, present, torso, head, person, STAMP, body_margin=margin),
                              MarkerArray)
    _assert_same(got, want)


def test_templated_markers_without_torso_and_unknown_capsules():
    caps, joints, present, _, _ = _scene(1, {"right_forearm"}, 0)
    fast = EnvelopeMarkers("workcell", 0.04)
    got = deserialize_message(fast.serialize(caps, joints, present, None, None, True, STAMP), MarkerArray)
    _assert_same(got, result_markers(caps, joints, present, None, None, True, STAMP, "workcell", joint_radius=0.04))
    with pytest.raises(KeyError, match="no marker id"):
        fast.serialize([Capsule("tail", np.zeros(3), np.ones(3), 0.1)], joints, present, None, None, True, STAMP)


def test_axis_quaternions_match_the_scalar_one():
    rng = np.random.default_rng(3)
    axes = np.vstack([rng.normal(size=(50, 3)), [[0, 0, 1], [0, 0, -1], [0, 0, 0], [np.nan, 0, 1], [0, 0, -2]]])
    want = np.array([axis_quaternion(a) for a in axes])
    np.testing.assert_allclose(axis_quaternions(axes), want, rtol=1e-12, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), frame=st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=13))
def test_pose_array_equals_joints_to_pose_array(seed, frame):
    j = np.random.default_rng(seed).normal(size=(N_JOINTS, 3))
    j[seed % N_JOINTS] = np.nan
    got = deserialize_message(build_pose_array(j, STAMP, frame), PoseArray)
    want = msgs.joints_to_pose_array(j, STAMP, frame)
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (
        want.header.stamp.sec, want.header.stamp.nanosec, want.header.frame_id)
    flat = lambda m: np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,  # noqa: E731
                                p.orientation.z, p.orientation.w] for p in m.poses])
    np.testing.assert_array_equal(flat(got), flat(want))
