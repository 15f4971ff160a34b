"""The protective envelope (tracker/envelope.py) and the containment metric (containment.py) on
hand-made cases: capsule geometry, the envelope's sizes, the true arm surface, moving it in
time, and the scores through evaluation.score."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.containment import (
    ArmSurface,
    JointTrack,
    bone_frames,
    containment_rows,
    containment_scores,
    frame_arm_surface,
    transport,
    with_predictions,
)
from fivesix_tracking.joints import L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, R_ELBOW, R_SHOULDER, R_WRIST
from fivesix_tracking.synth import labels as L
from fivesix_tracking.tracker.envelope import (
    Capsule,
    EnvelopeConfig,
    arm_envelope,
    contains,
    envelopes,
    inflate_cylinder,
    mean_radius,
    segment_distance,
)
from fivesix_tracking.tracker.shapes import Cylinder, arm_cylinders

EPOCH = 1_767_225_600_000_000_000
BARE = EnvelopeConfig(k_sigma=0.0, max_speed=0.25, body_margin=0.0, hand_length=0.0)  # just the 5 cm cylinders


def pose() -> np.ndarray:
    """Arms straight out sideways at shoulder height: right along -y, left along +y."""
    j = np.zeros((N_JOINTS, 3))
    j[:3] = [[0, 0, 1.3], [0, 0, 1.5], [0, 0, 1.68]]
    for s, e, w, y in ((R_SHOULDER, R_ELBOW, R_WRIST, -1.0), (L_SHOULDER, L_ELBOW, L_WRIST, 1.0)):
        j[s] = [0, 0.2 * y, 1.45]
        j[e] = [0, 0.5 * y, 1.45]
        j[w] = [0, 0.75 * y, 1.45]
    return j


def result(j, stamp_ns=0, present=None, radius=0.05, **kw):
    present = np.ones(N_JOINTS, bool) if present is None else present
    return SimpleNamespace(stamp=stamp_ns, joints=np.where(present[:, None], j, np.nan), present=present,
                           cylinders=arm_cylinders(j, present, radius), sigma=kw.get("sigma"),
                           predicted=kw.get("predicted"), predicted_sigma=kw.get("predicted_sigma"),
                           horizon_s=kw.get("horizon_s", 0.0))


# ----------------------------------------------------------------------------- geometry
def test_capsule_inside_iff_distance_within_radius():
    a, b, r = np.array([0.1, 0.2, 1.0]), np.array([0.4, -0.1, 1.3]), 0.07
    cap = Capsule("c", a, b, r)
    ax = cap.axis
    perp = np.cross(ax, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    for u in (0.0, 0.3, 1.0):
        for d in (0.0, 0.05, r - 1e-9, r + 1e-9, 0.2):
            p = a + u * (b - a) + d * perp
            np.testing.assert_allclose(cap.distance(p[None])[0], d, atol=1e-12)
            assert cap.contains(p[None])[0] == (d <= r)
    # beyond the caps the capsule is a half ball
    for d in (0.05, r + 1e-9):
        assert cap.contains((b + d * ax)[None])[0] == (d <= r)
        assert cap.contains((a - d * ax)[None])[0] == (d <= r)
    # a sphere
    s = Capsule("s", a, a.copy(), 0.1)
    np.testing.assert_allclose(segment_distance(np.array([a + [0.1, 0, 0]]), a, a), [0.1])
    assert s.contains(np.array([a + [0.0999, 0, 0]]))[0] and not s.contains(np.array([a + [0.1001, 0, 0]]))[0]
    assert cap.grown(0.03).radius == pytest.approx(0.10)


def test_union_and_mean_radius():
    caps = (Capsule("a", np.zeros(3), np.array([1.0, 0, 0]), 0.1),
            Capsule("b", np.zeros(3), np.array([0, 1.0, 0]), 0.3))
    pts = np.array([[0.5, 0.05, 0], [0.05, 0.5, 0.29], [0.5, 0.5, 0]])
    np.testing.assert_array_equal(contains(caps, pts), [True, True, False])
    assert mean_radius(caps) == pytest.approx(0.2)
    assert np.isnan(mean_radius(()))
    assert contains((), pts).sum() == 0


def test_inflate_cylinder_holds_every_point_within_margin():
    rng = np.random.default_rng(0)
    a, b, r, m = np.array([0.0, 0, 1]), np.array([0.3, 0.1, 1.2]), 0.05, 0.04
    a2, b2, r2 = inflate_cylinder(a, b, r, m)
    grown = Cylinder("g", a2, b2, r2)
    base = Cylinder("c", a, b, r)
    # points inside the original, pushed by up to m in any direction
    u = rng.uniform(0, 1, 4000)
    ax = (b - a) / np.linalg.norm(b - a)
    e1 = np.cross(ax, [0, 0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(ax, e1)
    ang = rng.uniform(0, 2 * np.pi, 4000)
    rad = r * np.sqrt(rng.uniform(0, 1, 4000))
    p = a + u[:, None] * (b - a) + rad[:, None] * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
    assert base.contains(p).all()
    push = rng.normal(size=(4000, 3))
    push *= (m * rng.uniform(0, 1, 4000) ** (1 / 3) / np.linalg.norm(push, axis=1))[:, None]
    assert grown.contains(p + push).all()
    # and the capsule's flat cylinder holds the capsule
    cap = Capsule("c", a, b, r)
    q = a + u[:, None] * (b - a) + push / m * r  # within r of the segment
    ca, cb, cr = cap.as_cylinder()
    assert Cylinder("f", ca, cb, cr).contains(q[cap.contains(q)]).all()


# ----------------------------------------------------------------------------- envelope sizes
def test_arm_envelope_radius_and_hand():
    j = pose()
    sigma = np.zeros(N_JOINTS)
    sigma[R_ELBOW], sigma[R_WRIST] = 0.01, 0.02
    cfg = EnvelopeConfig(k_sigma=3.0, body_margin=0.04, hand_length=0.12)
    caps = {c.name: c for c in arm_envelope(j, np.ones(N_JOINTS, bool), 0.05, sigma, 0.016, cfg)}
    assert set(caps) == {"right_upper_arm", "right_forearm", "left_upper_arm", "left_forearm"}
    assert caps["right_upper_arm"].radius == pytest.approx(0.05 + 0.04 + 3 * 0.01 + 0.016)
    assert caps["right_forearm"].radius == pytest.approx(0.05 + 0.04 + 3 * 0.02 + 0.016)
    assert caps["left_forearm"].radius == pytest.approx(0.05 + 0.04 + 0.016)
    np.testing.assert_allclose(caps["right_forearm"].b, j[R_WRIST] + [0, -0.12, 0])  # the hand
    np.testing.assert_allclose(caps["right_upper_arm"].b, j[R_ELBOW])
    # a point on the hand, 10 cm past the wrist, 8 cm off the axis, is inside; 14 cm past it is not
    assert contains(caps.values(), np.array([j[R_WRIST] + [0, -0.10, 0.08]]))[0]
    assert not contains(caps.values(), np.array([j[R_WRIST] + [0, -0.12 - 0.2, 0]]))[0]
    # each bone its own radius (arm_cylinders takes one per bone too)
    cyl = arm_cylinders(j, np.ones(N_JOINTS, bool), (0.08, 0.06, 0.075, 0.055))
    assert [c.radius for c in cyl] == [0.08, 0.06, 0.075, 0.055]
    caps = {c.name: c for c in envelopes(result(j, radius=(0.08, 0.06, 0.075, 0.055)), config=cfg).current}
    assert caps["right_upper_arm"].radius == pytest.approx(0.08 + 0.04)
    assert caps["right_forearm"].radius == pytest.approx(0.06 + 0.04)
    assert caps["left_upper_arm"].radius == pytest.approx(0.075 + 0.04)
    assert caps["left_forearm"].radius == pytest.approx(0.055 + 0.04)


def test_missing_joints_reach_or_drop():
    j = pose()
    present = np.ones(N_JOINTS, bool)
    present[R_WRIST] = False  # right wrist missing
    present[L_ELBOW] = False  # left elbow missing (the left wrist's position then means nothing)
    cfg = EnvelopeConfig(k_sigma=0.0, body_margin=0.0, hand_length=0.1, upper_arm_max=0.3, forearm_max=0.25)
    caps = {c.name: c for c in arm_envelope(j, present, 0.05, None, 0.0, cfg)}
    assert set(caps) == {"right_upper_arm", "right_forearm_reach", "left_arm_reach"}
    f = caps["right_forearm_reach"]
    np.testing.assert_allclose(f.a, j[R_ELBOW]) and np.testing.assert_allclose(f.b, j[R_ELBOW])
    assert f.radius == pytest.approx(0.25 + 0.1 + 0.05)
    arm = caps["left_arm_reach"]
    np.testing.assert_allclose(arm.a, j[L_SHOULDER])
    assert arm.radius == pytest.approx(0.3 + 0.25 + 0.1 + 0.05)
    drop = arm_envelope(j, present, 0.05, None, 0.0, EnvelopeConfig(missing="drop"))
    assert [c.name for c in drop] == ["right_upper_arm"]
    with pytest.raises(ValueError, match="missing"):
        EnvelopeConfig(missing="guess")


def test_envelopes_fallback_and_prediction():
    j = pose()
    r = result(j)
    env = envelopes(r, latency_s=0.1, horizon_s=0.3, config=BARE)
    assert env.fallback and env.horizon_s == 0.3
    assert [c.radius for c in env.current] == pytest.approx([0.05 + 0.25 * 0.1] * 4)
    assert [c.radius for c in env.predicted] == pytest.approx([0.05 + 0.25 * 0.4] * 4)  # v_max (latency + h)
    # a tracker that predicts: capsules between its predicted joints, its sigma, never thinner
    pred = j + [0.1, 0.0, 0.0]
    psig = np.full(N_JOINTS, 0.01)
    cfg = EnvelopeConfig(k_sigma=3.0, max_speed=1.6, body_margin=0.0, hand_length=0.0)
    r = result(j, sigma=np.full(N_JOINTS, 0.02), predicted=pred, predicted_sigma=psig, horizon_s=0.25)
    env = envelopes(r, latency_s=0.0, horizon_s=0.3, config=cfg)
    assert not env.fallback and env.horizon_s == 0.25
    fore = {c.name: c for c in env.predicted}["right_forearm"]
    np.testing.assert_allclose(fore.a, pred[R_ELBOW])
    assert fore.radius == pytest.approx(0.05 + 3 * 0.02)  # floored at the current radius (sigma 0.02 > 0.01)
    psig[:] = 0.05
    env = envelopes(r, 0.0, 0.3, cfg)
    assert {c.name: c for c in env.predicted}["right_forearm"].radius == pytest.approx(0.05 + 3 * 0.05)
    # a joint the prediction lost (NaN) is a reach sphere around its predicted parent
    pred2 = pred.copy()
    pred2[R_WRIST] = np.nan
    env = envelopes(result(j, predicted=pred2, horizon_s=0.3), 0.0, 0.3, cfg)
    assert "right_forearm_reach" in {c.name for c in env.predicted}


# ----------------------------------------------------------------------------- the true surface
def test_frame_arm_surface_from_labels_and_true_depth():
    H, W = 6, 8
    intr = Intrinsics(10.0, 10.0, W / 2, H / 2, W, H)
    labels = np.zeros((H, W), np.uint8)
    labels[1:3, 2:5] = L.R_FOREARM  # 6 arm pixels
    labels[4, 6] = L.L_HAND
    labels[0, 0] = L.TORSO  # not an arm
    depth = np.full((H, W), 2000, np.uint16)
    depth[4, 6] = 1000
    depth[1, 2] = 0  # nothing there: no point
    cam = SimpleNamespace(camera="k1", intrinsics=intr, labels=labels, true_depth=depth)
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    frame = SimpleNamespace(cameras=[cam, cam], index=0, t=0.0)
    rig = [SimpleNamespace(T_world_cam=T), SimpleNamespace(T_world_cam=np.eye(4))]
    pts, labs, dt = frame_arm_surface(frame, rig, [0.01, -0.02])
    assert len(pts) == 12 and pts.dtype == np.float32
    assert sorted(set(labs.tolist())) == [L.R_FOREARM, L.L_HAND]
    np.testing.assert_allclose(sorted(set(np.round(dt, 3).tolist())), [-0.02, 0.01])
    hand = pts[(labs == L.L_HAND) & (dt > 0)][0]
    np.testing.assert_allclose(hand, [(6 - W / 2) / 10 * 1.0 + 1, (4 - H / 2) / 10 * 1.0 + 2, 1.0 + 3], atol=1e-5)
    pts, labs, dt = frame_arm_surface(frame, rig, [0.0, 0.0], max_points=5)
    assert len(pts) == len(labs) == len(dt) == 5


def test_arm_surface_arrays_roundtrip(tmp_path):
    frames = [(np.ones((3, 3)), np.full(3, L.R_HAND), np.zeros(3)), (np.zeros((0, 3)), np.zeros(0), np.zeros(0)),
              (2 * np.ones((2, 3)), np.full(2, L.L_FOREARM), np.full(2, 0.01))]
    s = ArmSurface.from_frames(frames)
    assert len(s) == 3 and len(s.frame(1)[0]) == 0
    np.savez(tmp_path / "x.npz", **s.arrays())
    z = np.load(tmp_path / "x.npz")
    s2 = ArmSurface.from_arrays(z)
    for a, b in zip(s.arrays().values(), s2.arrays().values()):
        np.testing.assert_array_equal(a, b)
    assert ArmSurface.from_arrays({"points": 1}) is None


def test_transport_moves_each_limb_with_its_bone():
    t = np.arange(6) * 0.2
    j0 = pose()
    v = np.array([1.0, 0.0, 0.0])
    track = JointTrack(t, j0[None] + t[:, None, None] * v)  # everyone walks at 1 m/s along +x
    pts = np.array([[0.0, -0.35, 1.47], [0.0, -0.8, 1.45], [0.01, 0.3, 1.4]])
    labs = np.array([L.R_UPPER_ARM, L.R_HAND, L.L_UPPER_ARM], np.uint8)
    out = transport(pts, labs, np.array([0.2, 0.2, 0.25]), 0.5, track)
    np.testing.assert_allclose(out, pts + np.array([0.3, 0.3, 0.25])[:, None] * v, atol=1e-9)
    # the right forearm turns 90 degrees about the elbow (from -y to +x) between frames 2 and 3
    js = np.repeat(j0[None], 6, axis=0)
    js[3:, R_WRIST] = j0[R_ELBOW] + [0.25, 0.0, 0.0]
    track = JointTrack(t, js)
    hand = np.array([j0[R_WRIST] + [0.0, -0.05, 0.02]])  # 30 cm from the elbow along the bone, 2 cm up
    out = transport(hand, np.array([L.R_HAND]), np.array([t[2]]), t[3], track)
    np.testing.assert_allclose(out[0], j0[R_ELBOW] + [0.30, 0.0, 0.02], atol=1e-9)
    # static joints: nothing moves
    assert np.allclose(transport(pts, labs, np.zeros(3), 0.7, JointTrack(t, np.repeat(j0[None], 6, 0))), pts)
    R = bone_frames(np.zeros(3), np.array([0.0, 0.0, 1.0]))  # vertical: helper +X
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


# ----------------------------------------------------------------------------- the metric
def hand_made_sequence():
    """A still person at 5 Hz, 8 frames; the truth of frame 5 (t = 1.0) has 10 points around the
    right forearm (axis along -y at z 1.45), 7 within 5 cm; frame 6 (t = 1.2) has 4 points at
    2, 8, 12, 20 cm: the fallback predicted envelope 0.2 s ahead at 0.25 m/s is 10 cm thick."""
    t = np.arange(8) * 0.2
    j = pose()
    mid = 0.5 * (j[R_ELBOW] + j[R_WRIST])
    up = np.array([0.0, 0.0, 1.0])
    frames = []
    for i in range(8):
        if i == 5:
            d = np.array([0.0, 0.01, 0.02, 0.03, 0.04, 0.045, 0.0499, 0.051, 0.07, 0.3])
        elif i == 6:
            d = np.array([0.02, 0.08, 0.12, 0.2])
        else:
            d = np.array([0.0])
        pts = mid + d[:, None] * up
        frames.append((pts, np.full(len(d), L.R_FOREARM), np.zeros(len(d))))
    data = SimpleNamespace(gt_t=t, gt_stamp=EPOCH + np.round(t * 1e9).astype(np.int64),
                           gt_joints=np.repeat(j[None], 8, 0), fps=5.0, groups={"action": 3},
                           arm_surface=ArmSurface.from_frames(frames))
    return data, j


def test_containment_hand_computed():
    data, j = hand_made_sequence()
    out = SimpleNamespace(scored=np.ones(8, bool))
    res = [result(j, stamp_ns=EPOCH + int(1.0e9))]
    rows = containment_rows(data, out, latency_s=0.0, horizon_s=0.2, config=BARE, skip_s=0.0, results=res)
    assert len(rows) == 1
    r = rows[0]
    assert r.inside == pytest.approx(0.7) and r.n_points == 10
    assert r.inside_predicted == pytest.approx(0.5) and r.n_points_predicted == 4
    assert r.radius == pytest.approx(0.05) and r.radius_predicted == pytest.approx(0.10)
    # the latency shifts both test times by a frame (and thickens both by v_max * latency = 5 cm)
    rows = containment_rows(data, out, latency_s=0.2, horizon_s=0.2, config=BARE, skip_s=0.0,
                            results=[result(j, stamp_ns=EPOCH + int(0.8e9))])
    assert rows[0].inside == pytest.approx(0.9)  # frame 5 with a 10 cm envelope: 9 of 10
    assert rows[0].inside_predicted == pytest.approx(0.75)  # frame 6 with 15 cm: 3 of 4
    # outputs before skip_s are not scored; beyond the sequence, nothing to compare with
    assert containment_rows(data, out, config=BARE, skip_s=1.5, results=res) == []
    late = containment_rows(data, out, horizon_s=0.6, config=BARE, skip_s=0.0,
                            results=[result(j, stamp_ns=EPOCH + int(1.4e9))])
    assert np.isnan(late[0].inside_predicted)


def test_containment_scores_through_evaluation_score():
    from fivesix_tracking.evaluation import SequenceData, TrackOutput, score
    from fivesix_tracking.tracker.body_config import BodyConfig

    data, j = hand_made_sequence()
    body = BodyConfig.from_joints(j)
    d = SequenceData("hand", {"action": 3}, 5.0, EPOCH, np.array([EPOCH + int(1.0e9)]), [np.zeros((0, 3), np.float32)],
                     [("k1",)], data.gt_t, data.gt_stamp, data.gt_joints, np.ones((8, N_JOINTS), bool), body,
                     arm_surface=data.arm_surface)
    est = np.repeat(j[None], 8, 0)
    o = TrackOutput(est, np.ones((8, N_JOINTS), bool), np.ones(8, bool), 0, 1.0,
                    [result(j, stamp_ns=EPOCH + int(1.0e9))])
    s = score([d], [o], {"latency_s": 0.0, "horizon_s": 0.2, "config": BARE})
    assert s["containment"] == pytest.approx(0.7) and s["containment_predicted"] == pytest.approx(0.5)
    assert s["envelope_radius_mm"] == pytest.approx(50.0) and s["envelope_radius_predicted_mm"] == pytest.approx(100.0)
    det = s["containment_detail"]
    assert det["fallback"] and det["frames"] == 1 and det["per_action"]["3"]["containment"] == pytest.approx(0.7)
    # no truth (a bag, an old cache entry): the keys are there, None
    d.arm_surface = None
    s = score([d], [o])
    assert s["containment"] is None and s["containment_predicted"] is None
    assert containment_scores([], [])["envelope_radius_mm"] is None


def test_fused_cache_keeps_the_arm_surface(tmp_path):
    from fivesix_tracking.evaluation import FusedCache, SequenceData
    from fivesix_tracking.tracker.body_config import BodyConfig

    data, j = hand_made_sequence()
    d = SequenceData("hand", {"action": 3}, 5.0, EPOCH, np.array([EPOCH]), [np.zeros((2, 3), np.float32)], [("k1",)],
                     data.gt_t, data.gt_stamp, data.gt_joints, np.ones((8, N_JOINTS), bool), BodyConfig.from_joints(j),
                     arm_surface=data.arm_surface)
    c = FusedCache(tmp_path)
    c.save("k", d)
    back = c.load("k")
    np.testing.assert_array_equal(back.arm_surface.points, data.arm_surface.points)
    np.testing.assert_array_equal(back.arm_surface.offsets, data.arm_surface.offsets)
    d.arm_surface = None
    c.save("k2", d)
    assert c.load("k2").arm_surface is None


def test_with_predictions_fills_the_optional_fields():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class R:  # the TrackResult fields with_predictions touches
        stamp: int
        joints: np.ndarray
        present: np.ndarray
        sigma: object = None
        predicted: object = None
        predicted_sigma: object = None
        horizon_s: float = 0.0

    j = pose()
    res = [R(EPOCH + int(k * 0.2e9), j + [0.02 * k, 0, 0], np.ones(N_JOINTS, bool)) for k in range(10)]
    out = with_predictions(res, horizon_s=0.3)
    last = out[-1]
    assert last.horizon_s == 0.3 and last.predicted.shape == (N_JOINTS, 3)
    assert np.all(last.predicted_sigma > last.sigma)
    assert np.all(last.predicted[:, 0] > res[-1].joints[:, 0])  # moving on along +x


def test_fivesix_eval_reports_containment_on_the_rendered_dataset(capsys):
    """End to end: detect_sequence keeps the true arm surface (<= 1000 points a frame) and
    ``fivesix eval --json`` reports both containments and the envelope sizes (the seed: the
    fallback envelopes)."""
    import json

    from fivesix_tracking.cli import main

    assert main(["eval", "--dataset", "5six", "--subjects", "2", "--actions", "1", "--frames", "9", "--cache", "",
                 "--json", "--latency", "0.05"]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("containment", "containment_predicted", "envelope_radius_mm", "envelope_radius_predicted_mm"):
        assert r[key] is not None, key
    assert 0.0 <= r["containment"] <= 1.0 and r["containment_predicted"] >= r["containment"]
    d = r["containment_detail"]
    assert d["fallback"] and d["latency_s"] == 0.05 and d["horizon_s"] == 0.3 and d["frames"] >= 1
    assert r["envelope_radius_predicted_mm"] == pytest.approx(r["envelope_radius_mm"] + 1600 * 0.3, abs=1e-6)


def measured_radius(frames, surface) -> float:
    """The cylinder radius the default tracker gives the arm bones (``BodyCalibration``): the
    median over frames of a circle fitted to each limb's cross-section beside the bone's middle
    (30-70%), fits with an RMS residual over 12 mm or a radius outside 15-100 mm left out, plus
    ``radius_pad``, the larger of the upper arms' and the forearms'; here on the true arm
    surface of each limb (the calibration: the fused cloud, the trunk, the head and the other
    arm left out)."""
    from fivesix_tracking.tracker.config import TrackerConfig
    from fivesix_tracking.tracker.exclusive_count import cross_section, fit_circle
    from fivesix_tracking.tracker.shapes import ARM_BONES

    limbs = ((L.R_UPPER_ARM,), (L.R_FOREARM, L.R_HAND), (L.L_UPPER_ARM,), (L.L_FOREARM, L.L_HAND))
    fits: tuple[list, list] = ([], [])
    for i, f in enumerate(frames):
        pts, labs, _ = surface.frame(i)
        for k, (_, a, b) in enumerate(ARM_BONES):
            m = np.isin(labs, limbs[k])
            q = cross_section(pts[m].astype(float), np.zeros(int(m.sum()), np.uint8), f.joints[a], f.joints[b],
                              0.3, 0.7)[0]
            fit = fit_circle(q)
            if fit is not None and fit[2] < 0.012 and 0.015 < fit[1] < 0.1:
                fits[k % 2].append(fit[1])
    assert len(fits[0]) >= 3 and len(fits[1]) >= 3
    return max(float(np.median(fits[0])), float(np.median(fits[1]))) + TrackerConfig().radius_pad


@pytest.mark.parametrize("body, realism", [("capsules", "clean"), ("mesh", "thesis")])
def test_default_envelope_on_true_joints_holds_the_rendered_arm(body, realism):
    """The envelope sizes (body_margin, hand_length) against the renderer: on the true joints,
    with the cylinder radius the default tracker measures from the cloud
    (:func:`measured_radius`), the default envelope holds >= 98.5% of the true arm surface; the
    bare cylinders far less (hands, sleeves, folds). The thesis's fixed 5 cm cylinders (the
    seed's) are too thin for the skinned body's gowned arm (the upper arm 6-8 cm from the bone,
    the sleeve hanging under it): with them the same margin holds 97.5% there."""
    from fivesix_tracking.containment import ArmSurfaceCollector
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.workcell import Workcell

    seq = sequence(4, 4)
    seq.body, seq.realism = body, realism
    wc = Workcell(seq)  # the broadest subject, touching the table
    col = ArmSurfaceCollector(wc)
    frames = []
    for f in wc.frames(40, 46):
        col.add(f)
        frames.append(f)
    t = np.array([f.t for f in frames])
    data = SimpleNamespace(gt_t=t, gt_stamp=np.array([f.stamp_ns for f in frames]),
                           gt_joints=np.stack([f.joints for f in frames]), fps=5.0, groups={},
                           arm_surface=col.result())
    radius = measured_radius(frames, data.arm_surface)
    assert 0.05 < radius < 0.1
    out = SimpleNamespace(scored=np.ones(len(t), bool))

    def held(r, config=None) -> float:
        res = [result(f.joints, stamp_ns=f.stamp_ns, radius=r) for f in frames]
        rows = containment_rows(data, out, skip_s=0.0, results=res, config=config)
        assert len(rows) == len(frames) and all(x.n_points == 1000 for x in rows)
        return float(np.mean([x.inside for x in rows]))

    inside = held(radius)
    assert inside >= 0.985
    assert held(radius, EnvelopeConfig(body_margin=0, hand_length=0)) < inside - 0.05  # the margin and the hand matter
    if body == "mesh":
        assert held(0.05) < 0.985


def test_arm_surface_takes_the_true_capture_times_at_thesis():
    """At ``thesis`` the stamps are host time (the capture hidden 10-60 ms before them), so the
    clean timing grid does not give the capture offsets: the collector takes each camera's true
    capture time from the renderer (it used to fall back to zeros, moving the truth by up to
    45 ms of arm motion when it was transported to a tracker output's time)."""
    from fivesix_tracking.containment import ArmSurfaceCollector, camera_capture_offsets
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.workcell import Workcell

    seq = sequence(1, 5, n_frames=3)
    seq.realism = "thesis"
    wc = Workcell(seq)
    col = ArmSurfaceCollector(wc)
    f = next(wc.frames(2, 3))
    col.add(f)
    want = np.array([c.capture_t for c in f.cameras]) - f.t
    _, labs, dt = col.result().frame(0)
    assert len(dt) and np.abs(want).max() > 0.003
    assert set(np.round(dt, 5)) <= set(np.round(want.astype(np.float32), 5))
    assert not np.allclose(camera_capture_offsets(wc, f.index, f.t), want, atol=0.002)
