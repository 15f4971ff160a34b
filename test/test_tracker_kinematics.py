"""Kinematic tree (thesis 3.3.1.1): angles <-> positions, the arm-frame convention, the limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fivesix_tracking.tracker.body_config import BodyConfig
from fivesix_tracking.tracker.kinematics import (
    ELBOW_LIMITS,
    WRIST_LIMITS,
    JointLimits,
    KinematicTree,
    angles_of,
    arm_frame,
    direction,
)

BODY = BodyConfig(chest=np.array([0.1, 0.2, 1.3]), neck=np.array([0.1, 0.2, 1.5]), head=np.array([0.1, 0.2, 1.7]),
                  right_shoulder=np.array([0.1, 0.02, 1.45]), left_shoulder=np.array([0.1, 0.38, 1.45]))
KIN = KinematicTree(BODY, 0.27, 0.25)
D = np.radians


def test_right_elbow_limits_read_as_the_thesis():
    assert np.allclose(np.degrees(ELBOW_LIMITS.low), [-90, -90])
    assert np.allclose(np.degrees(ELBOW_LIMITS.high), [90, 60])


@pytest.mark.parametrize("side,out_y", [("right", -1.0), ("left", 1.0)])
def test_arm_frame_convention(side, out_y):
    sh = BODY.shoulder(side)
    # az = -90 deg: sideways out; az = 0: straight ahead (+X); az > 0: across the chest.
    assert np.allclose(KIN.elbows(side, [0.0, D(-90)]) - sh, [0, out_y * 0.27, 0], atol=1e-12)
    assert np.allclose(KIN.elbows(side, [0.0, 0.0]) - sh, [0.27, 0, 0], atol=1e-12)
    across = KIN.elbows(side, [0.0, D(60)]) - sh
    assert across[0] > 0 and np.sign(across[1]) == -out_y
    # elevation +90 is straight up, -90 straight down
    assert np.allclose(KIN.elbows(side, [D(90), 0.3]) - sh, [0, 0, 0.27], atol=1e-12)
    assert np.allclose(KIN.elbows(side, [D(-45), 0.0]) - sh, 0.27 * np.array([np.sqrt(0.5), 0, -np.sqrt(0.5)]))


def test_left_arm_mirrors_right():
    a = np.array([[D(20), D(-30)], [D(-60), D(45)]])
    r = KIN.elbows("right", a) - BODY.right_shoulder
    l_ = KIN.elbows("left", a) - BODY.left_shoulder
    assert np.allclose(r * [1, -1, 1], l_)


def test_behind_the_back_is_outside_the_elbow_limits():
    assert not ELBOW_LIMITS.contains([0.0, D(-120)])
    assert ELBOW_LIMITS.contains([0.0, D(-90)])  # inclusive
    assert ELBOW_LIMITS.contains([[0.0, D(0)], [D(10), D(60)]]).all()
    assert not ELBOW_LIMITS.contains([0.0, D(61)])
    assert WRIST_LIMITS.contains([0.0, D(100)])  # stacked forearms (action 5)


def test_arm_frames_are_orthonormal():
    for side in ("right", "left"):
        M = arm_frame(side)
        assert np.allclose(M.T @ M, np.eye(3))
    with pytest.raises(ValueError):
        arm_frame("middle")


angle = st.tuples(st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(angle, angle), min_size=1, max_size=20), st.sampled_from(["right", "left"]))
def test_round_trip(pairs, side):
    ea = np.array([p[0] for p in pairs])
    wa = np.array([p[1] for p in pairs])
    elbows = KIN.elbows(side, ea)
    wrists = KIN.wrists(side, elbows, wa)
    assert np.allclose(np.linalg.norm(elbows - BODY.shoulder(side), axis=1), 0.27)
    assert np.allclose(np.linalg.norm(wrists - elbows, axis=1), 0.25)
    assert np.allclose(KIN.elbow_angles(side, elbows), ea, atol=1e-9)
    assert np.allclose(KIN.wrist_angles(side, elbows, wrists), wa, atol=1e-9)


def test_direction_and_angles_are_inverse():
    a = np.array([[0.3, -2.0], [-1.2, 0.5], [0.0, 3.0]])
    assert np.allclose(angles_of(direction(a)), a)
    assert np.allclose(np.linalg.norm(direction(a), axis=1), 1.0)


def test_pose_puts_fixed_joints_from_the_body():
    j = KIN.pose({"right": (np.zeros(2), np.zeros(2)), "left": (np.zeros(2), np.zeros(2))})
    assert j.shape == (9, 3)
    assert np.allclose(j[0], BODY.chest) and np.allclose(j[3], BODY.right_shoulder)
    assert np.allclose(j[5], BODY.right_shoulder + [0.52, 0, 0])


def test_limits_clip_and_degrees():
    lim = JointLimits.from_degrees((-10, 10), (-20, 30))
    assert np.allclose(np.degrees(lim.clip([D(50), D(-50)])), [10, -20])


def test_bone_lengths_must_be_positive():
    with pytest.raises(ValueError):
        KinematicTree(BODY, 0.0, 0.27)
