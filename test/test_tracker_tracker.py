"""ArmTracker end to end on synthetic clouds built here from a known arm trajectory, plus the
profiles, the config validation, the body config and the shape model."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from fivesix_tracking.joints import L_ELBOW, L_WRIST, R_ELBOW, R_SHOULDER, R_WRIST, TRACKED_JOINTS
from fivesix_tracking.tracker import (
    FILTERS,
    BodyConfig,
    BodyConfigError,
    TrackerConfig,
    TrackerConfigError,
    build_tracker,
    load_body_config,
    make_config,
)
from fivesix_tracking.tracker.kinematics import KinematicTree, TorsoExclusion
from fivesix_tracking.tracker.profiles import PARTS, torso_constraint
from fivesix_tracking.tracker.shapes import ARM_BONES, torso_box

BODY = BodyConfig(chest=np.array([0.0, 0.0, 1.30]), neck=np.array([0.0, 0.0, 1.50]), head=np.array([0.0, 0.0, 1.68]),
                  right_shoulder=np.array([0.0, -0.19, 1.45]), left_shoulder=np.array([0.0, 0.19, 1.45]), subject="t")
ARM_PARTS = (("right_upper_arm", R_SHOULDER, R_ELBOW, 0.045), ("right_forearm", R_ELBOW, R_WRIST, 0.038),
             ("left_upper_arm", 6, L_ELBOW, 0.045), ("left_forearm", L_ELBOW, L_WRIST, 0.038))
FPS = 5.0


# -- a synthetic person ----------------------------------------------------------------------

def tube(rng, a, b, r, n, noise):
    """Points on the surface of the cylinder a-b of radius r, plus Gaussian noise."""
    ax = b - a
    u = ax / np.linalg.norm(ax)
    h = np.array([0, 0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0, 0])
    v = np.cross(u, h)
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    t, th = rng.uniform(0, 1, n), rng.uniform(0, 2 * np.pi, n)
    p = a + t[:, None] * ax + r * (np.cos(th)[:, None] * v + np.sin(th)[:, None] * w)
    return p + rng.normal(0, noise, p.shape)


def torso_and_head(rng, n, noise):
    """A box torso's front, back and sides (narrower than the shoulders, below them) and a head."""
    f, u, z = rng.integers(0, 4, n), rng.uniform(-1, 1, n), rng.uniform(1.0, 1.38, n)
    x = np.where(f == 0, 0.10, np.where(f == 1, -0.10, u * 0.10))
    y = np.where(f == 2, 0.12, np.where(f == 3, -0.12, u * 0.12))
    d = rng.normal(size=(n // 4, 3))
    head = BODY.head + 0.1 * d / np.linalg.norm(d, axis=1, keepdims=True)
    p = np.concatenate([np.stack([x, y, z], 1), head])
    return p + rng.normal(0, noise, p.shape)


def trajectory(n_frames):
    """Arm angles (T, 4, 2) in FILTERS order: 1 s in the start pose, then smooth swings."""
    t = np.arange(n_frames) / FPS
    s = np.clip((t - 1.0) / max(t[-1] - 1.0, 1e-9), 0, 1)
    ph = 2 * np.pi * 1.5 * s
    a = np.zeros((n_frames, 4, 2))
    a[:, 0] = np.stack([-25 * np.sin(ph / 2) ** 2, -70 + 32 * (1 - np.cos(ph))], 1)
    a[:, 1] = np.stack([30 * np.sin(ph), 20 + 20 * (1 - np.cos(ph))], 1)
    a[:, 2] = np.stack([20 * np.sin(0.8 * ph), -70 + 30 * (1 - np.cos(0.8 * ph))], 1)
    a[:, 3] = np.stack([-35 * np.sin(0.5 * ph) ** 2, 20 + 30 * np.sin(0.8 * ph)], 1)
    return t, np.radians(a)


def true_joints(ang, upper=0.28, fore=0.26):
    """Nine joints of the person (bones a little off the tracker's 27 cm)."""
    kin = KinematicTree(BODY, upper, fore)
    return kin.pose({"right": (ang[0], ang[1]), "left": (ang[2], ang[3])})


def cloud(rng, j, *, hide=(), torso=True, noise=0.008, clutter=1500):
    parts = [torso_and_head(rng, 9000, noise)] if torso else []
    for name, p, c, r in ARM_PARTS:
        if name not in hide:
            parts.append(tube(rng, j[p], j[c], r, 1400 if "upper" in name else 1100, noise))
    parts.append(rng.uniform([-1, -1.2, 0.5], [1.2, 1.2, 2.2], (clutter, 3)))
    return np.concatenate(parts).astype(np.float32)


def track(tracker, n_frames, rng, **cloud_kw):
    t, ang = trajectory(n_frames)
    out = []
    for k in range(n_frames):
        j = true_joints(ang[k])
        hide = cloud_kw.get("hide_from", {}).get(k, ())
        kw = {key: v for key, v in cloud_kw.items() if key != "hide_from"}
        r = tracker.step(cloud(rng, j, hide=hide, **kw), stamp=int(t[k] * 1e9))
        out.append((j, r))
    return out


# -- end to end -------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 3])
def test_seed_tracker_follows_moving_arms(seed):
    tracker = build_tracker(BODY, "seed", seed=seed)
    out = track(tracker, 50, np.random.default_rng(seed + 1))
    js = list(TRACKED_JOINTS)
    err = np.array([np.linalg.norm(r.joints[js] - j[js], axis=1) for j, r in out[int(FPS):]])
    assert np.isfinite(err).all()  # all four present throughout
    assert np.all(np.mean(err, axis=0) < 0.05), np.mean(err, axis=0)
    assert np.all(np.mean(err < 0.10, axis=0) >= 0.9), np.mean(err < 0.10, axis=0)
    r = out[-1][1]
    assert r.stamp == int(49 / FPS * 1e9) and r.frame == 49
    assert r.survival.shape == (4,) and np.all((r.survival >= 1) & (r.survival <= 50))
    assert np.all(r.inner_counts >= tracker.config.min_inner_points)


def test_first_frame_reports_the_start_pose_with_uniform_weights():
    tracker = build_tracker(BODY, "seed")
    rng = np.random.default_rng(0)
    _, ang = trajectory(2)
    r = tracker.step(cloud(rng, true_joints(ang[0])), stamp=0.0)
    assert np.allclose(r.survival, 50.0)
    c = tracker.config
    assert np.allclose(r.angles, [c.start_elbow, c.start_wrist] * 2)
    # the start pose: upper arms horizontal and out, forearms forward-ish at 90 deg
    up = r.joints[R_ELBOW] - r.joints[R_SHOULDER]
    fore = r.joints[R_WRIST] - r.joints[R_ELBOW]
    assert abs(up[2]) < 1e-9 and up[1] < 0 and abs(np.dot(up, fore)) < 1e-9 and fore[0] > 0
    assert r.present.all()


def test_deterministic_for_a_seed():
    a = track(build_tracker(BODY, "seed", seed=5), 8, np.random.default_rng(0))
    b = track(build_tracker(BODY, "seed", seed=5), 8, np.random.default_rng(0))
    for (_, ra), (_, rb) in zip(a, b):
        assert np.array_equal(ra.hypothesis, rb.hypothesis)
        assert np.array_equal(ra.inner_counts, rb.inner_counts)


def test_missing_arm_is_reported_and_recovered():
    """The right arm leaves the cloud for frames 10-24 (thesis Fig. 3.32): both its joints go
    missing (NaN, flagged), the left arm stays; after it returns the filter finds it again."""
    tracker = build_tracker(BODY, "seed", seed=2)
    hidden = range(10, 25)
    out = track(tracker, 40, np.random.default_rng(4), torso=False,
                hide_from={k: ("right_upper_arm", "right_forearm") for k in hidden})
    gone = np.array([[r.present[R_ELBOW], r.present[R_WRIST], r.present[L_ELBOW], r.present[L_WRIST]]
                     for _, r in out[11:25]])
    assert not gone[:, :2].any()
    assert gone[:, 2:].all()
    r = out[15][1]
    assert np.isnan(r.joints[[R_ELBOW, R_WRIST]]).all() and np.isfinite(r.hypothesis[R_ELBOW]).all()
    assert [c.present for c in r.cylinders] == [False, False, True, True]
    assert np.all(r.inner_counts[:2] < tracker.config.min_inner_points)
    back = [np.linalg.norm(r.joints[R_ELBOW] - j[R_ELBOW]) for j, r in out[32:]]
    assert np.nanmax(back) < 0.08


def test_profiles_pick_parts():
    """The seed is the thesis's values and parts; the default (issue 6) its own tracker, built
    without a body config (test_default_tracker.py tests it)."""
    from fivesix_tracking.tracker.default_tracker import DefaultTracker

    seed, default = make_config("seed"), make_config("default")
    assert (seed.particles, seed.sigma_el, seed.sigma_az, seed.upper_arm, seed.forearm, seed.radius) == \
        (50, 0.2, 0.2, 0.27, 0.27, 0.05)
    assert np.allclose(np.degrees(seed.elbow_limits), [-90, 90, -90, 60])
    assert isinstance(build_tracker(BODY, "seed"), type(build_tracker(BODY, seed)))
    assert isinstance(build_tracker(None, "default"), DefaultTracker)
    assert isinstance(build_tracker(BODY, default), DefaultTracker)  # the body is ignored...
    assert isinstance(build_tracker(BODY, "default", body_prior=True), DefaultTracker)  # ...unless asked for
    with pytest.raises(TrackerConfigError, match="body"):
        build_tracker(None, "seed")
    with pytest.raises(TrackerConfigError, match="body_prior"):
        build_tracker(None, "default", body_prior=True)
    assert set(PARTS) == {"seed", "default"}


def test_overrides_and_params():
    c = TrackerConfig.from_params({"profile": "seed", "particles": 30, "motion_noise": 0.1})
    assert (c.profile, c.particles, c.sigma_el, c.sigma_az) == ("seed", 30, 0.1, 0.1)
    t = build_tracker(BODY, c)
    assert len(t.filters[FILTERS[0]].particles) == 30
    d = TrackerConfig.from_params({"profile": "default", "particles": 30, "motion_noise": 0.1})
    assert (d.profile, d.particles, d.sigma_el, d.min_inner_points) == ("default", 30, 0.1, 20)
    assert build_tracker(BODY, "seed", particles=10).config.particles == 10


@pytest.mark.parametrize("key,value", [
    ("particles", 0), ("particles", 2.5), ("sigma_el", -0.1), ("radius", 0.0), ("upper_arm", float("nan")),
    ("min_inner_points", -1), ("elbow_limits", (0.1, -0.1, 0, 1)), ("elbow_limits", (0, 1)),
    ("wrist_limits", (-2.0, 1.0, 0, 1)), ("start_elbow", (0.0, 2.0)), ("resampling", "stratified"),
    ("boundary", "wrap"), ("grid_cell", 0), ("seed", -1), ("profile", "best"), ("torso_exclusion", "yes"),
])
def test_config_errors_name_the_key(key, value):
    with pytest.raises(TrackerConfigError, match=repr(key)):
        if key == "profile":
            make_config(value)
        else:
            make_config("seed", **{key: value})


def test_unknown_config_key():
    with pytest.raises(TrackerConfigError, match="'particle'"):
        TrackerConfig.from_params({"particle": 10})
    with pytest.raises(TrackerConfigError, match="'nois'"):
        make_config("seed").replace(nois=1)


# -- body config -------------------------------------------------------------------------------

def write_body(tmp_path, doc):
    p = tmp_path / "body.yaml"
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return p


def test_body_config_round_trip(tmp_path):
    p = write_body(tmp_path, BODY.to_dict() | {"error_m": 0.02})
    b = load_body_config(p)
    assert np.allclose(b.right_shoulder, BODY.right_shoulder) and b.error_m == 0.02 and b.subject == "t"
    assert b.shoulder_width == pytest.approx(0.38)


@pytest.mark.parametrize("doc,key", [
    ({"joints": {"chest": [0, 0, 1], "neck": [0, 0, 1.2], "head": [0, 0, 1.4], "right_shoulder": [0, -0.2, 1.3]}},
     "joints.left_shoulder"),
    ({"subject": 1}, "joints"),
    ({"joints": {"chest": [0, 0], "neck": [0, 0, 1], "head": [0, 0, 1], "right_shoulder": [0, -1, 1],
                 "left_shoulder": [0, 1, 1]}}, "joints.chest"),
    ({"joints": {"chest": "x", "neck": [0, 0, 1], "head": [0, 0, 1], "right_shoulder": [0, -1, 1],
                 "left_shoulder": [0, 1, 1]}}, "joints.chest"),
    ({"joints": {n: [0, 0, 1] for n in ("chest", "neck", "head")} | {"right_shoulder": [0, -1, 1],
                                                                     "left_shoulder": [0, 1, 1]}, "error_m": "a"},
     "error_m"),
    ("[1, 2", ""),
    ("- a list", ""),
])
def test_body_config_errors_name_path_and_key(tmp_path, doc, key):
    p = write_body(tmp_path, doc)
    with pytest.raises(BodyConfigError) as e:
        load_body_config(p)
    assert str(p) in str(e.value) and key in str(e.value)


def test_missing_body_file(tmp_path):
    with pytest.raises(BodyConfigError, match="nope.yaml"):
        load_body_config(tmp_path / "nope.yaml")


# -- shapes -------------------------------------------------------------------------------------

def test_result_shapes_are_on_the_bones():
    tracker = build_tracker(BODY, "seed")
    (j, r), = track(tracker, 1, np.random.default_rng(0))
    assert [c.name for c in r.cylinders] == [b[0] for b in ARM_BONES]
    for c, (_, p, ch) in zip(r.cylinders, ARM_BONES):
        assert np.allclose(c.a, r.joints[p]) and np.allclose(c.b, r.joints[ch])
        assert c.radius == 0.05 and c.length == pytest.approx(0.27)
        assert np.allclose(c.centre, (c.a + c.b) / 2) and np.linalg.norm(c.axis) == pytest.approx(1)
    box = r.shapes.torso
    assert box.contains(BODY.chest[None])[0] and np.allclose(box.axes, np.eye(3))
    assert box.half_extents[1] == pytest.approx(0.19)
    assert r.shapes.head.contains(BODY.head[None])[0]
    assert len(r.shapes.all()) == 6


def test_torso_exclusion_rejects_bones_through_the_torso():
    c = make_config("seed", torso_exclusion=True)
    ex = torso_constraint(c, BODY)
    assert isinstance(ex, TorsoExclusion)
    sh = BODY.right_shoulder
    into = sh + np.array([[0.0, 0.25, -0.1]])  # across into the chest
    out = sh + np.array([[0.27, 0.0, 0.0]])  # straight ahead
    down = sh + np.array([[0.0, 0.0, -0.27]])  # hanging by the side
    assert list(ex.feasible(sh, np.concatenate([into, out, down]))) == [False, True, True]
    bones = sh + np.random.default_rng(3).normal(0, 0.25, (500, 3))  # the kernel against numpy
    assert np.array_equal(ex.feasible(sh, bones), ex.feasible_reference(sh, bones))
    assert 50 < (~ex.feasible(sh, bones)).sum() < 450
    assert np.allclose(torso_box(BODY, margin=-0.05).half_extents[1], 0.14)
    # the tracker with the constraint still follows the arms
    out_ = track(build_tracker(BODY, c), 20, np.random.default_rng(0))
    js = list(TRACKED_JOINTS)
    err = np.array([np.linalg.norm(r.joints[js] - j[js], axis=1) for j, r in out_[5:]])
    assert np.mean(err < 0.1) > 0.9


def test_empty_and_nan_clouds_report_all_arm_joints_missing():
    tracker = build_tracker(BODY, "seed")
    for cloud_ in (np.zeros((0, 3), np.float32), np.full((100, 3), np.nan, np.float32)):
        r = tracker.step(cloud_, stamp=None)
        assert not r.present[list(TRACKED_JOINTS)].any() and r.present[[0, 1, 2, 3, 6]].all()
        assert np.isnan(r.joints[list(TRACKED_JOINTS)]).all()
