"""Synthetic subjects and the six 5six actions: timing, human speed, constant bones, the poses
the thesis describes (section 4.2) and physical plausibility."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from fivesix_tracking.joints import (
    BONES,
    CHEST,
    HEAD,
    L_ELBOW,
    L_SHOULDER,
    L_WRIST,
    NECK,
    R_ELBOW,
    R_SHOULDER,
    R_WRIST,
)
from fivesix_tracking.synth.actions import (
    FRAME_COUNTS,
    TABLE_NEAR_X,
    TABLE_TOP_Z,
    ActionMotion,
    Motion,
    action_motion,
    arm_clearance,
    bone_lengths_of,
)
from fivesix_tracking.synth.subjects import SUBJECTS, Subject, make_subject

DT = 0.01  # 100 Hz
CASES = [(s, a) for s in sorted(SUBJECTS) for a in range(1, 7)]
ARMS = ((R_SHOULDER, R_ELBOW, R_WRIST), (L_SHOULDER, L_ELBOW, L_WRIST))


@lru_cache(maxsize=None)
def sampled(s: int, a: int) -> tuple[ActionMotion, np.ndarray, np.ndarray]:
    m = action_motion(SUBJECTS[s], a)
    t = np.arange(0.0, m.duration + 1e-9, DT)
    return m, t, m.joints(t)


def angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    c = (u * v).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def elevation_deg(v: np.ndarray) -> np.ndarray:
    return np.degrees(np.arcsin(v[..., 2] / np.linalg.norm(v, axis=-1)))


def torso_axes(j: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rows x (forward), y (left), z (up) of the trunk from chest, neck, shoulders."""
    z = j[..., NECK, :] - j[..., CHEST, :]
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    y = j[..., L_SHOULDER, :] - j[..., R_SHOULDER, :]
    y -= (y * z).sum(-1, keepdims=True) * z
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    return np.stack([np.cross(y, z), y, z], axis=-2)


def assert_start_pose(j: np.ndarray) -> None:
    for sh, el, wr in ARMS:
        upper, fore = j[el] - j[sh], j[wr] - j[el]
        assert abs(elevation_deg(upper)) <= 15.0
        assert abs(elevation_deg(fore)) <= 10.0
        assert abs(angle_deg(-upper, fore) - 90.0) <= 10.0
        # Upper arm sideways and a little forward, forearm forward.
        side = np.sign(j[sh, 1] - j[CHEST, 1])
        assert upper[0] > 0 and side * upper[1] > 2.0 * upper[0]
        assert fore[0] > 2.0 * abs(fore[1])


# ---------------------------------------------------------------------------------- subjects


def test_subject_table_spread() -> None:
    subs = list(SUBJECTS.values())
    assert sorted(SUBJECTS) == [1, 2, 3, 4, 5]
    for name, lo, hi in (
        ("height", 1.58, 1.92),
        ("shoulder_width", 0.33, 0.44),
        ("upper_arm", 0.26, 0.33),
        ("forearm", 0.23, 0.29),
        ("girth", 0.85, 1.25),
    ):
        values = [getattr(s, name) for s in subs]
        assert min(values) == pytest.approx(lo) and max(values) == pytest.approx(hi), name
    # The extremes are not all one person.
    for pick in (max, min):
        assert len({pick(subs, key=lambda s: getattr(s, f)).id for f in ("height", "shoulder_width", "girth")}) >= 2
    # Taller people have longer bones.
    by_height = sorted(subs, key=lambda s: s.height)
    assert all(np.diff([s.upper_arm for s in by_height]) > 0)
    assert all(np.diff([s.forearm for s in by_height]) > 0)
    assert len({s.station for s in subs}) == 5
    assert all(max(abs(c) for c in s.station) <= 0.06 for s in subs)


@pytest.mark.parametrize("s", sorted(SUBJECTS))
def test_rest_joints(s: int) -> None:
    sub = SUBJECTS[s]
    j = sub.rest_joints()
    assert j.shape == (9, 3)
    h = sub.height
    assert j[CHEST, :2] == pytest.approx(sub.station)
    assert j[CHEST, 2] == pytest.approx(sub.chest_height()) == pytest.approx(0.74 * h)
    assert j[NECK, 2] == pytest.approx(0.82 * h)
    assert j[HEAD, 2] == pytest.approx(0.93 * h, abs=0.01)
    for sh, side in ((R_SHOULDER, -1), (L_SHOULDER, 1)):
        assert j[sh, 2] == pytest.approx(j[NECK, 2] - 0.05)
        assert j[sh, 1] - j[CHEST, 1] == pytest.approx(side * sub.shoulder_width / 2)
    assert_start_pose(j)
    assert np.linalg.norm(j[R_ELBOW] - j[R_SHOULDER]) == pytest.approx(sub.upper_arm)
    assert np.linalg.norm(j[L_WRIST] - j[L_ELBOW]) == pytest.approx(sub.forearm)


def test_make_subject() -> None:
    short = make_subject(7, 1.6, upper_arm=0.24)
    long = make_subject(8, 1.9, upper_arm=0.36, girth=1.2)
    assert isinstance(short, Subject) and short.upper_arm == 0.24 and long.upper_arm == 0.36
    assert long.forearm > short.forearm and long.upper_arm_radius > short.upper_arm_radius
    assert make_subject(9, torso_depth=0.3).torso_depth == 0.3
    with pytest.raises(ValueError):
        make_subject(10, -1.0)
    with pytest.raises(ValueError):
        make_subject(10, nonsense=1.0)


# ---------------------------------------------------------------------------------- timing


def test_frame_counts_are_table_4_1() -> None:
    assert len(FRAME_COUNTS) == 30
    assert sum(FRAME_COUNTS.values()) == 2398
    per_subject = [sum(FRAME_COUNTS[s, a] for a in range(1, 7)) for s in range(1, 6)]
    # (The thesis's per-action totals row, 401 470 423 370 313 421, does not match its own
    # cells for actions 4-6; the per-subject totals do.)
    assert per_subject == [633, 401, 413, 532, 419]


@pytest.mark.parametrize("s,a", CASES)
def test_duration_and_repetitions(s: int, a: int) -> None:
    m, _, _ = sampled(s, a)
    assert isinstance(m, Motion)
    assert m.duration == pytest.approx(FRAME_COUNTS[s, a] / 5.0)
    assert m.n_frames == FRAME_COUNTS[s, a]
    assert 2 <= m.n_reps <= 4


def test_fps_keeps_the_motion() -> None:
    m5 = action_motion(SUBJECTS[2], 3)
    m30 = action_motion(SUBJECTS[2], 3, fps=30.0)
    assert m30.duration == m5.duration and m30.n_frames == 6 * m5.n_frames
    t = m5.frame_times()
    assert np.array_equal(m30.frame_times()[::6], t)
    assert np.allclose(m30.joints(t), m5.joints(t), atol=0.0)
    m = action_motion(SUBJECTS[2], 3, fps=30.0, n_frames=90)
    assert m.duration == pytest.approx(3.0) and m.n_frames == 90


def test_scalar_and_array_times() -> None:
    m = action_motion(SUBJECTS[1], 1)
    assert m.joints(1.0).shape == (9, 3)
    assert m.joints(np.array([0.0, 1.0])).shape == (2, 9, 3)
    assert np.array_equal(m.joints(-5.0), m.joints(0.0))
    assert np.array_equal(m.joints(m.duration + 5.0), m.joints(m.duration))


def test_deterministic_per_seed() -> None:
    t = np.linspace(0.0, 12.0, 200)
    a = action_motion(SUBJECTS[4], 2, seed=7).joints(t)
    b = action_motion(SUBJECTS[4], 2, seed=7).joints(t)
    c = action_motion(SUBJECTS[4], 2, seed=8).joints(t)
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 0.01


def test_unknown_action() -> None:
    with pytest.raises(ValueError):
        action_motion(SUBJECTS[1], 7)


# ---------------------------------------------------------------------------------- human motion


@pytest.mark.parametrize("s,a", CASES)
def test_wrist_speed_is_human(s: int, a: int) -> None:
    _, _, j = sampled(s, a)
    w = j[:, [R_WRIST, L_WRIST]]
    speed = np.linalg.norm(np.diff(w, axis=0), axis=-1) / DT
    assert speed.max() <= 1.8
    assert np.percentile(speed, 95) <= 1.5


@pytest.mark.parametrize("s,a", CASES)
def test_smooth(s: int, a: int) -> None:
    """C1: no velocity jumps (a jump of even 0.2 m/s between two 10 ms steps is 20 m/s^2)."""
    _, _, j = sampled(s, a)
    v = np.diff(j, axis=0) / DT
    acc = np.linalg.norm(np.diff(v, axis=0), axis=-1) / DT
    assert acc.max() < 20.0


@pytest.mark.parametrize("s,a", CASES)
def test_bone_lengths_constant(s: int, a: int) -> None:
    m, _, j = sampled(s, a)
    sub = SUBJECTS[s]
    lengths = bone_lengths_of(j)
    assert np.abs(lengths - m.bone_lengths()).max() < 1e-9
    named = dict(zip(BONES, m.bone_lengths()))
    assert named[R_SHOULDER, R_ELBOW] == pytest.approx(sub.upper_arm, abs=1e-12)
    assert named[L_ELBOW, L_WRIST] == pytest.approx(sub.forearm, abs=1e-12)


@pytest.mark.parametrize("s,a", CASES)
def test_starts_in_start_pose(s: int, a: int) -> None:
    m, _, _ = sampled(s, a)
    if a == 6:
        t_start = m.key_times[m.key_labels.index("start")]
        assert_start_pose(m.joints(t_start))
    else:
        j0 = m.joints(0.0)
        assert_start_pose(j0)
        # Standing upright at the station.
        rest = SUBJECTS[s].rest_joints()
        torso = [CHEST, NECK, HEAD, R_SHOULDER, L_SHOULDER]
        assert np.abs(j0[torso] - rest[torso]).max() < 1e-9


@pytest.mark.parametrize("s,a", CASES)
def test_joint_limits_and_no_limb_in_the_trunk(s: int, a: int) -> None:
    """Elbows flex at most 150 deg, and no point of a forearm (elbow to wrist) is inside the
    trunk: an elliptic cylinder of the chest's width and depth, from hip to shoulder height,
    grown by the forearm radius."""
    _, _, j = sampled(s, a)
    sub = SUBJECTS[s]
    R = torso_axes(j)
    for sh, el, wr in ARMS:
        flexion = 180.0 - angle_deg(j[:, sh] - j[:, el], j[:, wr] - j[:, el])
        assert flexion.max() <= 150.0
        for f in np.linspace(0.0, 1.0, 6):
            p = j[:, el] + f * (j[:, wr] - j[:, el])
            local = np.einsum("nij,nj->ni", R, p - j[:, CHEST])
            beside = (local[:, 2] > (sub.hip_height() - sub.chest_height())) & (
                local[:, 2] < sub.shoulder_height() - sub.chest_height() + 0.02
            )
            a_ = sub.torso_depth / 2 + sub.forearm_radius
            b_ = sub.torso_width / 2 + sub.forearm_radius
            q = (local[:, 0] / a_) ** 2 + (local[:, 1] / b_) ** 2
            assert q[beside].min(initial=9.0) >= 1.0


@pytest.mark.parametrize("s,a", CASES)
def test_hands_keep_off_the_neck_and_head(s: int, a: int) -> None:
    _, _, j = sampled(s, a)
    sub = SUBJECTS[s]
    base, top = j[:, CHEST], j[:, NECK]
    axis = top - base
    for joint in (R_WRIST, L_WRIST, R_ELBOW, L_ELBOW):
        p = j[:, joint]
        f = np.clip(((p - base) * axis).sum(-1) / (axis * axis).sum(-1), 0.0, 1.0)[:, None]
        assert np.linalg.norm(p - (base + f * axis), axis=1).min() >= 0.08
        head_gap = np.linalg.norm(p - j[:, HEAD], axis=1) - sub.head_radius - sub.forearm_radius
        assert head_gap.min() >= 0.02


@pytest.mark.parametrize("s,a", [c for c in CASES if c[1] != 5])
def test_arms_do_not_pass_through_each_other(s: int, a: int) -> None:
    # (In action 5 the forearms rest on each other and the hands hold the elbows.)
    _, _, j = sampled(s, a)
    assert arm_clearance(SUBJECTS[s], j[::2]).min() >= 0.0


@pytest.mark.parametrize("s,a", CASES)
def test_hands_stay_above_the_table(s: int, a: int) -> None:
    _, _, j = sampled(s, a)
    sub = SUBJECTS[s]
    for joint in (R_WRIST, L_WRIST, R_ELBOW, L_ELBOW):
        p = j[:, joint]
        over = (p[:, 0] > TABLE_NEAR_X - sub.forearm_radius) & (np.abs(p[:, 1]) < 1.0 + sub.forearm_radius)
        floor = 0.93 if a == 4 else TABLE_TOP_Z + sub.forearm_radius  # action 4 rests a hand on it
        assert p[over, 2].min(initial=9.0) >= floor


@pytest.mark.parametrize("s,a", [c for c in CASES if c[1] != 6])
def test_torso_sways_a_little(s: int, a: int) -> None:
    _, _, j = sampled(s, a)
    station = np.array(SUBJECTS[s].station)
    R = torso_axes(j)
    yaw = np.degrees(np.arctan2(R[:, 0, 1], R[:, 0, 0]))
    assert np.abs(yaw).max() <= 6.0
    neck_shift = np.linalg.norm(j[:, NECK, :2] - j[0, NECK, :2], axis=1)
    assert neck_shift.max() >= 0.005  # it moves ...
    if a != 4:  # (action 4 leans over the table)
        chest = np.linalg.norm(j[:, CHEST, :2] - station, axis=1)
        assert 0.005 <= chest.max() <= 0.03  # ... by a few cm
        assert np.ptp(j[:, NECK, 2]) <= 0.02


# ---------------------------------------------------------------------------------- the actions


@pytest.mark.parametrize("s", sorted(SUBJECTS))
def test_action1_waves_left_and_right(s: int) -> None:
    _, _, j = sampled(s, 1)
    mid_y = (j[:, R_WRIST, 1] + j[:, L_WRIST, 1]) / 2 - SUBJECTS[s].station[1]
    assert mid_y.max() > 0.15 and mid_y.min() < -0.15
    # Arms extended in front while waving.
    reach = np.linalg.norm(j[:, R_WRIST] - j[:, R_SHOULDER], axis=1)
    assert reach.max() > 0.97 * SUBJECTS[s].reach()


@pytest.mark.parametrize("s", sorted(SUBJECTS))
def test_action2_a_hand_goes_behind_the_back_each_side(s: int) -> None:
    _, _, j = sampled(s, 2)
    chest_x = j[:, CHEST, 0]
    for wr in (R_WRIST, L_WRIST):
        assert (j[:, wr, 0] < chest_x - 0.1).any()
    # ... and the arms cross: each wrist reaches the other side of the body.
    y0 = j[:, CHEST, 1]
    assert (j[:, R_WRIST, 1] > y0 + 0.03).any() and (j[:, L_WRIST, 1] < y0 - 0.03).any()


@pytest.mark.parametrize("s", sorted(SUBJECTS))
def test_action3_crosses_vertically(s: int) -> None:
    _, _, j = sampled(s, 3)
    y0 = j[:, CHEST, 1]
    crossed = (j[:, R_WRIST, 1] > y0 + 0.01) & (j[:, L_WRIST, 1] < y0 - 0.01)
    assert crossed.any()
    fore = j[crossed][:, [R_WRIST, L_WRIST]] - j[crossed][:, [R_ELBOW, L_ELBOW]]
    assert elevation_deg(fore).min() > 30.0  # forearms raised
    assert (j[crossed][:, [R_WRIST, L_WRIST], 2] > j[crossed][:, [R_SHOULDER], 2]).all()


@pytest.mark.parametrize("s", sorted(SUBJECTS))
def test_action4_touches_the_table_with_each_hand(s: int) -> None:
    m, _, j = sampled(s, 4)
    for wr in (R_WRIST, L_WRIST):
        on = (j[:, wr, 2] >= 0.93) & (j[:, wr, 2] <= 0.97) & (j[:, wr, 0] >= 0.45) & (j[:, wr, 0] <= 0.7)
        assert on.sum() >= 20  # held for a while (0.2 s at 100 Hz)
    # High five: the hands meet in front.
    gap = np.linalg.norm(j[:, R_WRIST] - j[:, L_WRIST], axis=1)
    assert gap.min() < 0.13


@pytest.mark.parametrize("s", sorted(SUBJECTS))
def test_action5_forearms_stacked_hands_on_elbows(s: int) -> None:
    _, _, j = sampled(s, 5)
    for wr, el in ((R_WRIST, L_ELBOW), (L_WRIST, R_ELBOW)):
        d = np.linalg.norm(j[:, wr] - j[:, el], axis=1)
        assert d.min() < 0.12
    grab = (np.linalg.norm(j[:, R_WRIST] - j[:, L_ELBOW], axis=1) < 0.12) & (
        np.linalg.norm(j[:, L_WRIST] - j[:, R_ELBOW], axis=1) < 0.12
    )
    g = j[grab]
    fore = g[:, [R_WRIST, L_WRIST]] - g[:, [R_ELBOW, L_ELBOW]]
    assert np.abs(elevation_deg(fore)).max() < 10.0
    gap = np.abs((g[:, R_WRIST, 2] + g[:, R_ELBOW, 2]) - (g[:, L_WRIST, 2] + g[:, L_ELBOW, 2])) / 2
    assert 0.06 <= np.median(gap) <= 0.09  # the top forearm 6-9 cm above the other
    assert gap.min() > 0.045 and gap.max() < 0.095
    # Each arm is on top at some point.
    top_r = (g[:, R_ELBOW, 2] > g[:, L_ELBOW, 2]).mean()
    assert 0.0 < top_r < 1.0


@pytest.mark.parametrize("s", sorted(SUBJECTS))
def test_action6_walks_in_then_crosses(s: int) -> None:
    m, t, j = sampled(s, 6)
    station = np.array(SUBJECTS[s].station)
    d = np.linalg.norm(j[:, CHEST, :2] - station, axis=1)
    assert d[0] >= 1.2
    assert j[0, CHEST, 1] > station[1] + 1.2  # from +y
    there = t >= 0.4 * m.duration
    assert d[there].max() <= 0.05
    speed = np.linalg.norm(np.diff(j[:, CHEST, :2], axis=0), axis=1) / DT
    assert 0.8 <= speed.max() <= 1.2
    y0 = j[:, CHEST, 1]
    after = t >= 0.4 * m.duration
    assert ((j[:, R_WRIST, 1] > y0 + 0.03) & after).any() and ((j[:, L_WRIST, 1] < y0 - 0.03) & after).any()


@pytest.mark.parametrize("upper_arm", [0.24, 0.36])
def test_other_bodies(upper_arm: float) -> None:
    sub = make_subject(50, 1.6 if upper_arm < 0.3 else 1.95, upper_arm=upper_arm)
    for a in (2, 4, 5):
        m = action_motion(sub, a, n_frames=60)
        j = m.joints(np.arange(0.0, m.duration, DT))
        assert np.abs(bone_lengths_of(j)[:, 3] - upper_arm).max() < 1e-9
        speed = np.linalg.norm(np.diff(j[:, [R_WRIST, L_WRIST]], axis=0), axis=-1) / DT
        assert speed.max() <= 1.8
