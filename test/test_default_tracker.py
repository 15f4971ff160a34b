"""The ``default`` tracker (issue 6) on synthetic clouds built here: a person of surfaces (an
elliptic trunk, a neck and head, two arms of cylinders with hands) sampled with points, posed by
known joint trajectories. The tracker gets no body config and no start pose; the torso comes from
:class:`~fivesix_tracking.tracker.torso.TorsoTracker`.

Each behaviour test fails without its capability (checked when they were written, by turning the
capability off: noted in each docstring)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fivesix_tracking.joints import (CHEST, HEAD, JOINT_NAMES, L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, NECK, R_ELBOW,
                                     R_SHOULDER, R_WRIST, TRACKED_JOINTS)
from fivesix_tracking.tracker import BodyConfig, build_tracker, make_config
from fivesix_tracking.tracker.default_tracker import DefaultTracker

FPS = 5.0
H = 1.75  # standing height of the synthetic person (m)
UA, FA = 0.30, 0.255  # bone lengths
R_UA, R_FA = 0.045, 0.036  # limb radii
HALF_W, HALF_D = 0.16, 0.11  # the trunk's semi-axes
SH_HALF = 0.19  # half the shoulder width (joint centres)
CHEST_Z, NECK_Z, HEAD_Z = 0.74 * H, 0.82 * H, 0.93 * H
SH_Z = NECK_Z - 0.05


# -- a synthetic person ---------------------------------------------------------------------------

def axes(yaw: float) -> np.ndarray:
    """Rows forward, left, up of a person facing ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def arm_dir(el_deg: float, az_deg: float, side: str) -> np.ndarray:
    """A bone direction in the body frame: elevation up, azimuth from forward, positive inwards."""
    el, az = math.radians(el_deg), math.radians(az_deg)
    inward = 1.0 if side == "right" else -1.0
    return np.array([math.cos(el) * math.cos(az), inward * math.cos(el) * math.sin(az), math.sin(el)])


def pose(xy=(0.0, 0.0), yaw=0.0, right=((0.0, -70.0), (0.0, 20.0)), left=((0.0, -70.0), (0.0, 20.0)),
         joints=None) -> np.ndarray:
    """The nine joints (9, 3): the torso at ``xy`` facing ``yaw``; each arm ((el, az) of the upper
    arm, (el, az) of the forearm) in degrees, body frame (the start pose by default). ``joints``
    (optional {index: body-frame position}) overrides elbows or wrists."""
    R = axes(yaw)
    o = np.array([xy[0], xy[1], 0.0])
    j = np.zeros((N_JOINTS, 3))
    body = {CHEST: (0, 0, CHEST_Z), NECK: (0, 0, NECK_Z), HEAD: (0.0, 0, HEAD_Z),
            R_SHOULDER: (0, -SH_HALF, SH_Z), L_SHOULDER: (0, SH_HALF, SH_Z)}
    for k, p in body.items():
        j[k] = o + np.asarray(p, float) @ R
    for side, (ua, fa), (s, e, w) in (("right", right, (R_SHOULDER, R_ELBOW, R_WRIST)),
                                       ("left", left, (L_SHOULDER, L_ELBOW, L_WRIST))):
        j[e] = j[s] + UA * (arm_dir(*ua, side) @ R)
        j[w] = j[e] + FA * (arm_dir(*fa, side) @ R)
    for k, p in (joints or {}).items():
        j[k] = o + np.asarray(p, float) @ R
    return j


def _tube(rng, a, b, r, density):
    ax = b - a
    length = float(np.linalg.norm(ax))
    n = max(int(density * 2 * math.pi * r * length), 1)
    u = ax / length
    h = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(u, h)
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    t, th = rng.uniform(0, 1, n), rng.uniform(0, 2 * math.pi, n)
    return a + t[:, None] * ax + r * (np.cos(th)[:, None] * v + np.sin(th)[:, None] * w)


def person_cloud(rng, j: np.ndarray, *, hide=(), noise=0.004, density=2500.0) -> np.ndarray:
    """Points on the person of joints ``j``: an elliptic trunk from hip to shoulders (seen from the
    front, the back and the sides), shoulders, neck, a head sphere, the arm cylinders and a hand
    beyond each wrist; ``hide`` names limbs to leave out (``"right_forearm"``, ``"right_arm"``...)
    or, as ``("left_forearm", 0.2)``, thins one to that share of its points (half hidden under the
    other arm)."""
    thin = {h[0]: h[1] for h in hide if isinstance(h, tuple)}
    hide = tuple(h for h in hide if not isinstance(h, tuple))
    chest, neck, head = j[CHEST], j[NECK], j[HEAD]
    left = j[L_SHOULDER] - j[R_SHOULDER]
    left[2] = 0.0
    left /= np.linalg.norm(left)
    up = np.array([0.0, 0.0, 1.0])
    fwd = np.cross(left, up)
    parts = []
    # trunk: an elliptic tube from the table's height (0.95 m) to the shoulders
    z0, z1 = 0.95, SH_Z + 0.02
    n = int(density * 2 * math.pi * 0.135 * (z1 - z0))
    th, z = rng.uniform(0, 2 * math.pi, n), rng.uniform(z0, z1, n)
    base = np.array([chest[0], chest[1], 0.0])
    parts.append(base + (HALF_D * np.cos(th))[:, None] * fwd + (HALF_W * np.sin(th))[:, None] * left + z[:, None] * up)
    # shoulder tops: a flat cap between the shoulders
    n = int(density * 2 * SH_HALF * 2 * HALF_D * 0.6)
    a, b = rng.uniform(-SH_HALF - 0.03, SH_HALF + 0.03, n), rng.uniform(-HALF_D, HALF_D, n)
    parts.append(base + a[:, None] * left + b[:, None] * fwd + (SH_Z + 0.03) * up)
    parts.append(_tube(rng, neck - 0.05 * up, head - 0.05 * up, 0.06, density))
    d = rng.normal(size=(int(density * 4 * math.pi * 0.1 ** 2), 3))
    parts.append(head + 0.1 * d / np.linalg.norm(d, axis=1, keepdims=True))
    for side, (s, e, w) in (("right", (R_SHOULDER, R_ELBOW, R_WRIST)), ("left", (L_SHOULDER, L_ELBOW, L_WRIST))):
        if f"{side}_arm" in hide:
            continue
        if f"{side}_upper_arm" not in hide:
            parts.append(_tube(rng, j[s], j[e], R_UA, density))
        if f"{side}_forearm" not in hide:
            k = thin.get(f"{side}_forearm", 1.0)
            parts.append(_tube(rng, j[e], j[w], R_FA, density * k))
            u = (j[w] - j[e]) / np.linalg.norm(j[w] - j[e])
            parts.append(_tube(rng, j[w], j[w] + 0.09 * u, 0.03, density * k))
    p = np.concatenate(parts)
    return (p + rng.normal(0.0, noise, p.shape)).astype(np.float32)


def blend(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Joints between two poses, linearly (the bones shorten on the way: only for small moves)."""
    return a + (b - a) * float(np.clip(s, 0.0, 1.0))


def between(a: dict, b: dict, s: float) -> np.ndarray:
    """The joints of the pose whose arm angles (``pose`` keyword arguments ``right``/``left``,
    and ``xy``/``yaw``) are a share ``s`` of the way from ``a`` to ``b`` (rigid bones)."""
    s = float(np.clip(s, 0.0, 1.0))
    out = {}
    for k in set(a) | set(b):
        va, vb = np.asarray(a.get(k, b.get(k)), float), np.asarray(b.get(k, a.get(k)), float)
        out[k] = va + s * (vb - va)
    kw = {k: (tuple(map(tuple, v)) if k in ("right", "left") else (tuple(v) if k == "xy" else float(v)))
          for k, v in out.items()}
    return pose(**kw)


def run(tracker, frames, seed=0, fps=FPS, **cloud_kw):
    """Track ``frames`` (a list of (joints, hide)) at ``fps``; returns the TrackResults."""
    rng = np.random.default_rng(seed)
    out = []
    for i, (j, hide) in enumerate(frames):
        out.append(tracker.step(person_cloud(rng, j, hide=hide, **cloud_kw), int(round(i * 1e9 / fps))))
    return out


def errors(results, frames) -> np.ndarray:
    """(T, 4) distances (m) of the tracked joints' hypotheses from the truth."""
    return np.array([[np.linalg.norm(r.hypothesis[k] - j[k]) for k in TRACKED_JOINTS] for r, (j, _) in
                     zip(results, frames)])


def default(**kw) -> DefaultTracker:
    """The default tracker as it runs: no body config, the torso estimated."""
    return build_tracker(None, make_config("default", **kw))


def default_true_torso(**kw) -> DefaultTracker:
    """The default tracker given the true torso (``body_prior``): for tests of the arms alone."""
    return build_tracker(BodyConfig.from_joints(pose()), make_config("default", body_prior=True, **kw))


# -- behaviour ------------------------------------------------------------------------------------

def test_builds_without_body_and_fills_optional_fields():
    t = default()
    assert isinstance(t, DefaultTracker)
    frames = [(pose(), ())] * 4
    res = run(t, frames)
    r = res[-1]
    assert r.joints.shape == (N_JOINTS, 3) and r.present[list(TRACKED_JOINTS)].all()
    assert r.sigma is not None and r.predicted is not None and r.predicted_sigma is not None
    assert r.horizon_s == pytest.approx(t.config.horizon_s)
    assert np.all(np.isfinite(r.sigma[list(TRACKED_JOINTS)])) and np.all(r.sigma[list(TRACKED_JOINTS)] > 0)
    assert t.frame == 4
    t.reset()
    assert t.frame == 0


def stacked(right_on_top: bool = True) -> np.ndarray:
    """Thesis action 5: forearms horizontal and stacked in front of the chest, each hand at the
    other arm's elbow (joints in the body frame, as synth/actions.py builds them)."""
    grip, sep = 0.045, 0.08
    z_top = SH_Z - 0.09
    out = {}
    ys = {"right": -(FA + grip) / 2.0, "left": (FA + grip) / 2.0}
    zs = {"right": z_top, "left": z_top - sep} if right_on_top else {"right": z_top - sep, "left": z_top}
    sh = {"right": np.array([0.0, -SH_HALF, SH_Z]), "left": np.array([0.0, SH_HALF, SH_Z])}
    elb = {}
    for side in ("right", "left"):
        dy, dz = ys[side] - sh[side][1], zs[side] - sh[side][2]
        dx = math.sqrt(UA ** 2 - dy * dy - dz * dz)
        elb[side] = sh[side] + np.array([dx, dy, dz])
    f = elb["left"] - elb["right"]
    f[2] = 0.0
    f /= np.linalg.norm(f)
    out[R_ELBOW], out[L_ELBOW] = elb["right"], elb["left"]
    out[R_WRIST], out[L_WRIST] = elb["right"] + FA * f, elb["left"] - FA * f
    return pose(joints=out)


def crossed() -> np.ndarray:
    """Thesis actions 2 and 6: forearms crossed horizontally in front, right arm above."""
    return pose(right=((-2.0, 12.0), (0.0, 62.0)), left=((-14.0, 12.0), (-12.0, 62.0)))


def test_stacked_and_crossed_forearms_keep_left_and_right():
    """Without the exclusion (``exclusion=False, overlap_penalty=0``), the overlap penalty or the
    second order (``resolve_order=False``), a forearm settles on the denser one while stacked: its
    wrist is off by more than 10 cm. (The true torso is given, so that this tests the arms alone.)"""
    start, ext = pose(), pose(right=((-4.0, -12.0), (-2.0, -9.0)), left=((-4.0, -12.0), (-2.0, -9.0)))
    frames, hold = [], []
    # the lower forearm is mostly hidden under the upper one (the cameras look down)
    for target, under in ((stacked(True), "left_forearm"), (stacked(False), "right_forearm"),
                          (crossed(), "left_forearm")):
        frames += [(blend(start, ext, k / 3), ()) for k in range(1, 4)] + \
            [(blend(ext, target, k / 4), ()) for k in range(1, 4)]
        hold += [False] * 6
        frames += [(target, ((under, 0.25),))] * 6
        hold += [True] * 6
        frames += [(blend(target, start, k / 4), ()) for k in range(1, 5)]
        hold += [False] * 4
    res = run(default_true_torso(), frames)
    err = errors(res, frames)
    hold = np.array(hold)
    assert np.all(err[hold] < 0.10), err[hold].round(3)
    assert np.percentile(err[5:], 90) < 0.08
    assert all(r.present[list(TRACKED_JOINTS)].all() for r in res[1:])


def test_starts_by_itself_from_any_pose():
    """No start pose: each sequence starts in another pose (arms hanging, raised forward, one
    across the chest and one hanging forward) and moves slowly; every joint is within 10 cm from
    the second frame on. Without the data-driven search (``proposals=0``, a 90-degree global
    grid) that takes 4-6 frames; the seed, started around its start pose (given the true body
    config), does not get there in some."""
    starts = [
        (dict(right=((-85.0, -80.0), (-85.0, 0.0)), left=((-85.0, -80.0), (-85.0, 0.0))),
         dict(right=((-60.0, -60.0), (-20.0, 0.0)), left=((-60.0, -60.0), (-20.0, 0.0)))),
        (dict(right=((20.0, 0.0), (30.0, 10.0)), left=((20.0, 0.0), (30.0, 10.0))),
         dict(right=((0.0, -20.0), (10.0, 10.0)), left=((0.0, -20.0), (10.0, 10.0)))),
        (dict(right=((-30.0, 20.0), (0.0, 80.0)), left=((-70.0, -20.0), (-40.0, 10.0))),
         dict(right=((-20.0, 0.0), (10.0, 60.0)), left=((-50.0, -40.0), (-20.0, 0.0)))),
    ]
    seed_worse = 0
    for a, b in starts:
        frames = [(between(a, b, k / 10), ()) for k in range(11)]
        err = errors(run(default(), frames), frames)
        assert np.all(err[1:] < 0.10), err.round(3)  # from the second frame on (required: 1 s)
        seed = build_tracker(BodyConfig.from_joints(frames[0][0]), "seed")
        seed_worse += int(np.any(errors(run(seed, frames), frames)[5:] > 0.10))
    assert seed_worse >= 1


def test_missing_joint_is_reported_and_found_again():
    """The right forearm leaves the cloud for 1.6 s while the arm moves on: the wrist is reported
    missing (not a false detection) and, within 1 s of coming back elsewhere, found again; the
    elbow stays tracked throughout. With ``min_wrist_points=0`` nothing is ever missing."""
    a, b = {}, dict(right=((-30.0, -60.0), (-80.0, 0.0)))  # the start pose; the forearm then hangs down
    frames = [(pose(), ())] * 6 + [(between(a, b, k / 8), ("right_forearm",)) for k in range(1, 9)] + \
        [(pose(**b), ())] * 8
    res = run(default(), frames)
    err = errors(res, frames)
    gone = slice(7, 14)  # a frame to notice
    assert not any(r.present[R_WRIST] for r in res[gone])
    assert all(np.isnan(r.joints[R_WRIST]).all() for r in res[gone])
    assert all(r.present[R_ELBOW] for r in res[6:])
    back = [i for i in range(14, len(frames)) if res[i].present[R_WRIST] and err[i, 1] < 0.10]
    assert back and back[0] <= 14 + 5
    assert np.all(err[back[0]:, 1] < 0.10) and all(r.present[R_WRIST] for r in res[back[0]:])
    assert np.all(err[:, 2:] < 0.10)  # the other arm is not disturbed
    # the whole arm away, back elsewhere (hanging, the forearm forward): elbow and wrist missing
    # meanwhile, found again within 1 s (without the global search, ``proposals=0`` and
    # ``lost_frames`` never reached, it is not)
    far = dict(right=((-85.0, -80.0), (-10.0, 0.0)))
    frames = [(pose(), ())] * 6 + [(pose(), ("right_arm",))] * 3 + [(pose(**far), ())] * 8
    res = run(default(), frames)
    err = errors(res, frames)
    assert not any(r.present[R_ELBOW] or r.present[R_WRIST] for r in res[6:9])
    assert all(r.present[R_ELBOW] and r.present[R_WRIST] for r in res[11:])
    assert np.all(err[11:, :2] < 0.10), err.round(3)  # 0.4 s after it is back (without: 1.2 s)


def test_torso_walking_in_is_followed():
    """The person walks in sideways from 1.5 m away at about 1 m/s facing the way they go, turns
    to the table and raises the arms; the shoulders follow (a fixed torso, the seed's, would be
    metres off) and the arms are tracked in the turning arm frames."""
    frames = []
    hang = dict(right=((-85.0, -80.0), (-80.0, 0.0)), left=((-85.0, -80.0), (-80.0, 0.0)))
    for k in range(9):  # 1.6 s walking along +Y, facing +Y
        frames.append((pose(xy=(0.0, -1.5 + 1.5 * k / 8), yaw=math.pi / 2, **hang), ()))
    for k in range(1, 9):  # turning to face +X, 1.6 s
        frames.append((pose(yaw=math.pi / 2 * (1 - k / 8), **hang), ()))
    start = dict(right=((0.0, -70.0), (0.0, 20.0)), left=((0.0, -70.0), (0.0, 20.0)))
    frames += [(between(hang, start, k / 5), ()) for k in range(1, 6)] + [(pose(), ())] * 4
    res = run(default(), frames)
    sh = np.array([[np.linalg.norm(r.joints[s] - j[s]) for s in (R_SHOULDER, L_SHOULDER)] for r, (j, _) in
                   zip(res, frames)])
    assert np.median(sh) < 0.05 and np.all(sh[2:] < 0.12), sh.round(3)  # (the torso estimate lags the stop)
    err = errors(res, frames)
    assert np.all(err[5:] < 0.10), err.round(3)


def test_deterministic_for_a_seed():
    frames = [(blend(pose(), stacked(True), k / 6), ()) for k in range(7)]
    a = run(default(seed=3), frames)
    b = run(default(seed=3), frames)
    assert all(np.array_equal(x.hypothesis, y.hypothesis) and np.array_equal(x.present, y.present)
               for x, y in zip(a, b))
    t = default(seed=3)
    c1 = run(t, frames)
    t.reset()
    c2 = run(t, frames)
    assert all(np.array_equal(x.hypothesis, y.hypothesis) for x, y in zip(c1, c2))
    d = run(default(seed=4), frames)
    assert not all(np.array_equal(x.hypothesis, y.hypothesis) for x, y in zip(a, d))


def test_empty_and_nan_clouds_report_every_arm_joint_missing():
    t = default()
    rng = np.random.default_rng(0)
    arm = list(TRACKED_JOINTS)
    for cloud in (np.zeros((0, 3)), np.full((500, 3), np.nan), np.full((3, 3), np.inf)):
        r = t.step(cloud, int(t.frame * 2e8))
        assert not r.present[arm].any() and np.isnan(r.joints[arm]).all()
    good = [t.step(person_cloud(rng, pose()), int(t.frame * 2e8)) for _ in range(4)]
    assert good[-1].present[arm].all()
    nan_mixed = person_cloud(rng, pose())
    nan_mixed[::3] = np.nan
    assert t.step(nan_mixed, int(t.frame * 2e8)).present[arm].all()
    r = t.step(np.zeros((0, 3), np.float32), int(t.frame * 2e8))
    assert not r.present[arm].any()
    with pytest.raises(ValueError, match="cloud"):
        t.step(np.zeros((5, 2)), int(t.frame * 2e8))


def test_5_and_30_hz():
    """The same wave (the arms swung 70 degrees in 0.6 s, 30 cm a frame at 5 Hz) at 5 and 30 Hz:
    the motion noise follows the frame interval, both are tracked."""
    def wave(t):
        a = 35.0 * math.sin(2 * math.pi * t / 1.2)
        arm = ((-4.0, -12.0 + a), (-2.0, -9.0 + a))
        arm_l = ((-4.0, -12.0 - a), (-2.0, -9.0 - a))
        return pose(right=arm, left=arm_l, yaw=math.radians(4.0 * a / 35.0))
    for fps in (5.0, 30.0):
        ts = np.arange(int(2.4 * fps)) / fps
        frames = [(pose(right=((-4.0, -12.0), (-2.0, -9.0)), left=((-4.0, -12.0), (-2.0, -9.0))), ())] * int(fps) + \
            [(wave(t), ()) for t in ts]
        err = errors(run(default(), frames, fps=fps), frames)
        assert np.percentile(err[int(fps):], 95) < 0.08, (fps, err.max())


class _ShakyTorso:
    """A torso source answering the true torso with a given fit confidence and jump."""

    def __init__(self, confidence: float = 1.0, residual: float = 0.0) -> None:
        self.body = BodyConfig.from_joints(pose())
        self.confidence, self.residual = confidence, residual

    def update(self, cloud, stamp_ns, arm_points=None):
        from types import SimpleNamespace

        return SimpleNamespace(body_config=lambda: self.body, confidence=self.confidence, residual=self.residual,
                               yaw_residual=0.0, upper_arm=UA, forearm=FA, arm_radius=R_UA, bones_frozen=True)

    def reset(self) -> None:
        pass


def test_unsure_torso_widens_the_envelope():
    """Issue 11: a torso that does not fit (confidence below ``unsure_confidence``) or jumped off
    its track makes every joint unsure: said in the result (``unsure``, ``reasons``, the status
    fields) and its sigma at least ``unsure_sigma``, so the envelope (current and predicted) is
    wider than the same frames' with a sure torso. Nothing is reported missing for it."""
    from fivesix_tracking.tracker.envelope import envelopes, mean_radius
    from fivesix_tracking.tracker.prediction import JointPredictor
    from fivesix_tracking.tracker.result import AssessedResult, unsure_status

    frames = [(pose(), ())] * 6
    cfg = make_config("default")
    sure = run(DefaultTracker(cfg, _ShakyTorso(1.0), JointPredictor), frames)
    shaky = run(DefaultTracker(cfg, _ShakyTorso(0.2), JointPredictor), frames)
    jumpy = run(DefaultTracker(cfg, _ShakyTorso(1.0, residual=0.3), JointPredictor), frames)
    s, u, jmp = sure[-1], shaky[-1], jumpy[-1]
    assert isinstance(s, AssessedResult)
    assert not s.unsure.any() and s.reasons == () and unsure_status(s)["unsure_joints"] == []
    assert u.unsure.all() and "torso_fit" in u.reasons and "torso_jump" in jmp.reasons and jmp.unsure.all()
    st = unsure_status(u)
    assert set(st["unsure_joints"]) == set(JOINT_NAMES) and st["torso_confidence"] == pytest.approx(0.2)
    assert np.array_equal(u.present, s.present) and u.present[list(TRACKED_JOINTS)].all()
    assert np.all(u.sigma >= cfg.unsure_sigma) and np.all(s.sigma[list(TRACKED_JOINTS)] < cfg.unsure_sigma)
    for latency in (0.0, 0.1):
        es, eu = envelopes(s, latency), envelopes(u, latency)
        assert mean_radius(eu.current) > mean_radius(es.current) + 2.0 * cfg.unsure_sigma
        assert mean_radius(eu.predicted) >= mean_radius(es.predicted)
    # the first frames after a (re-)acquisition are unsure too, whatever the torso
    assert any("right_arm_acquired" in r.reasons for r in sure[:2])


def test_seed_results_say_nothing_about_sureness():
    """The seed's TrackResult is the plain one: no ``unsure`` field, no status fields."""
    from fivesix_tracking.tracker.result import AssessedResult, unsure_status

    r = build_tracker(BodyConfig.from_joints(pose()), "seed").step(person_cloud(np.random.default_rng(0), pose()), 0)
    assert not isinstance(r, AssessedResult) and unsure_status(r) == {}
