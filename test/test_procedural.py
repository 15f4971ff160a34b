"""The procedural motions (synth/procedural.py) and their dataset: range of motion, speed, bone
lengths, reproducibility, the motion CSV."""

import numpy as np
import pytest

from fivesix_tracking.joints import L_ELBOW, L_SHOULDER, L_WRIST, R_ELBOW, R_SHOULDER, R_WRIST
from fivesix_tracking.synth import procedural as P
from fivesix_tracking.synth.actions import bone_lengths_of
from fivesix_tracking.synth.dataset import DatasetError, MOTION_CLIPS, motions_dataset, named_dataset
from fivesix_tracking.synth.motion_csv import read_motion_csv

SPECS = P.clip_specs()
ONE_PER_CATEGORY = SPECS[: len(P.CATEGORIES)]


@pytest.fixture(scope="module")
def clips():
    return [P.procedural_motion(s) for s in ONE_PER_CATEGORY]


def _sampled(m, hz=100.0):
    t = np.arange(0.0, m.duration, 1.0 / hz)
    return t, m.joints(t), m.channels(t)


def test_specs_cover_categories_and_heights():
    assert len(SPECS) == MOTION_CLIPS >= 40
    cats = [s.category for s in SPECS]
    assert all(cats.count(c) == 4 for c in P.CATEGORIES)
    h = np.array([s.height for s in SPECS])
    assert h.min() >= 1.50 and h.max() <= 2.00 and h.min() < 1.52 and h.max() > 1.98


def test_arm_directions_conventions():
    up, fore = P.arm_directions(np.array([[0.0, 90.0, 0.0, 90.0]]), left=False)  # abducted, elbow 90
    np.testing.assert_allclose(up[0], [0, -1, 0], atol=1e-12)  # sideways right
    np.testing.assert_allclose(fore[0], [1, 0, 0], atol=1e-12)  # forearm forwards (the start pose)
    _, fore = P.arm_directions(np.array([[0.0, 90.0, -90.0, 90.0]]), left=False)  # external rotation 90
    np.testing.assert_allclose(fore[0], [0, 0, 1], atol=1e-12)  # forearm up
    up, _ = P.arm_directions(np.array([[90.0, 180.0, 0.0, 0.0]]), left=True)  # flexion 180
    np.testing.assert_allclose(up[0], [0, 0, 1], atol=1e-12)
    up, _ = P.arm_directions(np.array([[0.0, 90.0, 0.0, 0.0]]), left=True)
    np.testing.assert_allclose(up[0], [0, 1, 0], atol=1e-12)  # the left arm is the mirror image


def test_max_elevation_limits():
    assert P.max_elevation(0.0) == 180.0 and P.max_elevation(90.0) == 180.0
    assert P.max_elevation(-45.0) == pytest.approx(90.0)  # horizontal abduction 45
    assert P.max_elevation(-90.0) == pytest.approx(60.0)  # extension 60
    assert not P.rom_ok(np.array([0.0, 90.0, 0.0, 151.0]))  # elbow past 150
    assert not P.rom_ok(np.array([0.0, 90.0, 75.0, 90.0]))  # internal rotation past 70
    assert not P.rom_ok(np.array([-90.0, 70.0, 0.0, 0.0]))  # extension past 60


def test_within_range_of_motion(clips):
    for m in clips:
        _, j, q = _sampled(m)
        for arm in (P.R_ARM, P.L_ARM):
            assert P.rom_ok(q[:, arm], tol=0.5).all(), m.name
        assert (q[:, P.PITCH] >= P.PITCH_RANGE[0] - 1e-9).all() and (q[:, P.PITCH] <= P.PITCH_RANGE[1] + 1e-9).all()
        assert (np.abs(q[:, P.YAW]) <= 90.0 + 1e-9).all() and (np.abs(q[:, P.ROLL]) <= 8.0 + 1e-9).all()
        for sh, el, wr in ((R_SHOULDER, R_ELBOW, R_WRIST), (L_SHOULDER, L_ELBOW, L_WRIST)):
            u, f = j[:, el] - j[:, sh], j[:, wr] - j[:, el]
            cos = np.sum(u * f, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(f, axis=1)
            flex = np.degrees(np.arccos(np.clip(cos, -1, 1)))  # elbow flexion from the joints
            assert flex.max() <= 150.0 + 1e-6, m.name


def test_wrist_speed_limit_and_bell_profiles(clips):
    fastest = 0.0
    for m in clips:
        t, j, _ = _sampled(m, hz=200.0)
        v = np.linalg.norm(np.diff(j[:, [R_WRIST, L_WRIST]], axis=0), axis=-1) * 200.0
        assert v.max() <= P.V_WRIST_MAX, m.name
        fastest = max(fastest, v.max())
        # every move starts and ends at rest (minimum jerk): the channels' rates vanish at the keys
        for seg in m.segments[1:]:
            q = m.channels(np.array([seg.t0 - 1e-4, seg.t0 + 1e-4]))
            assert np.abs(np.diff(q, axis=0)).max() < 1e-3
    assert fastest > 2.0  # the fast category reaches the quick end


def test_bone_lengths_constant_and_heights(clips):
    for m, spec in zip(clips, ONE_PER_CATEGORY):
        _, j, _ = _sampled(m, hz=20.0)
        b = bone_lengths_of(j)
        assert b.std(axis=0).max() < 1e-9
        np.testing.assert_allclose(np.median(b, axis=0), m.bone_lengths(), atol=1e-9)
        assert m.subject.height == spec.height
        assert m.subject.upper_arm == pytest.approx(P.WINTER_UPPER_ARM * spec.height, rel=0.06)


def test_poses_clear_of_trunk_table_and_each_other(clips):
    for m in clips:
        t, j, q = _sampled(m, hz=20.0)
        # checked along every move on 41 samples; between them a grazing contact may slip through
        assert P.pose_problems(m.subject, q).mean() < 0.02, m.name


def test_categories_do_what_they_say(clips):
    by = {m.category: m for m in clips}
    _, j, q = _sampled(by["overhead"], 20.0)
    assert (j[:, [R_WRIST, L_WRIST], 2].max(axis=1) > j[:, 2, 2]).any()  # a hand above the head
    _, _, q = _sampled(by["lean"], 20.0)
    assert q[:, P.PITCH].max() > 15.0
    _, _, q = _sampled(by["turn"], 20.0)
    assert np.abs(q[:, P.YAW]).max() > 30.0
    _, _, q = _sampled(by["walk"], 20.0)
    assert np.abs(np.diff(q[:, P.RY])).sum() > 0.5


def test_every_clip_of_the_dataset_moves():
    # m30_reach_across (1.60 m, broad) once never left its rest pose: every path from hanging
    # hands to across the body swept through the table top
    for spec in SPECS:
        m = P.procedural_motion(spec)
        _, j, _ = _sampled(m, 10.0)
        path = np.linalg.norm(np.diff(j[:, [R_WRIST, L_WRIST]], axis=0), axis=-1).sum(axis=0)
        assert path.max() > 0.25, (spec.name, path)  # "still" clips: 0.4 m and more


def test_seeded_reproducibility():
    a = P.procedural_motion(SPECS[3])
    b = P.procedural_motion(SPECS[3])
    t = np.linspace(0, a.duration, 50)
    np.testing.assert_array_equal(a.joints(t), b.joints(t))
    other = P.clip_specs(seed=1)[3]
    assert not np.allclose(P.procedural_motion(other).joints(t[:10]), a.joints(t[:10]))


def test_motion_csv_roundtrip(tmp_path):
    m = P.procedural_motion(SPECS[0])
    m.write_csv(tmp_path / "m.csv", fps=30.0)
    r = read_motion_csv(tmp_path / "m.csv")
    t = np.arange(0, m.duration, 1 / 30.0)[:60]
    np.testing.assert_allclose(r.joints(t), m.joints(t), atol=2e-6)
    start = m.joints(0.0)
    assert np.allclose(start[0, :2], 0.0, atol=1e-9)  # the person frame: under the chest at t = 0


def test_dataset_sequences_and_errors():
    seqs = motions_dataset(fps=30.0, clips=[1, 2])
    assert [s.name for s in seqs] == [SPECS[0].name, SPECS[1].name]
    assert seqs[0].n_frames == int(np.floor(seqs[0].motion.duration * 30 + 1e-9)) + 1
    assert seqs[0].meta["category"] == SPECS[0].category and seqs[0].subject is seqs[0].motion.subject
    with pytest.raises(DatasetError, match="clip"):
        motions_dataset(clips=[MOTION_CLIPS + 1])
    with pytest.raises(DatasetError, match="unknown dataset"):
        named_dataset("nope")
    with pytest.raises(P.ProceduralError, match="category"):
        P.procedural_motion(P.ClipSpec("juggling", 0, 1.7))
    with pytest.raises(P.ProceduralError, match="height"):
        P.procedural_motion(P.ClipSpec("still", 0, 2.3))
