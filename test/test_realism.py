"""Each Kinect v2 effect of the realism levels (synth.realism), shown to act: every test compares
the effect on against the same thing without it (the clean level, or ``Realism.without``)."""

import numpy as np
import pytest

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.synth import labels as L
from fivesix_tracking.synth import primitives as P
from fivesix_tracking.synth.clutter import OTHER_PERSON, TROLLEY, make_nurse
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.noise import make_key
from fivesix_tracking.synth.raycast import raycast
from fivesix_tracking.synth.realism import CLEAN, THESIS, Realism, RealismError, realism_level
from fivesix_tracking.synth.sensor import (corner_r4, measure_depth, measure_depth_realistic, mjpeg, multipath_bias_mm,
                                           systematic_bias_mm, unit_rays)
from fivesix_tracking.synth.timing import (CameraTimeline, frame_times, frame_times_realistic, in_spell,
                                           make_clocks, make_timelines, spells)
from fivesix_tracking.synth.workcell import Workcell

INTR = Intrinsics(365.0, 365.0, 256.0, 212.0)
RAYS = unit_rays(INTR)
H, W = INTR.height, INTR.width
FACING = np.zeros((H, W, 3), np.float32)
FACING[..., 2] = -1.0


def render(prims):
    return raycast(P.pack(prims), INTR.fx, INTR.fy, INTR.cx, INTR.cy, INTR.width, INTR.height)


def realistic(z, seed=0, albedo=0.6, normals=FACING, **kw):
    alb = np.where(np.isfinite(z), albedo, 0.0)
    return measure_depth_realistic(z, normals, alb, RAYS, make_key(seed), make_key(seed, 99), **kw)


def step_edge(z_near=1.0, z_far=2.0, col=256):
    z = np.full((H, W), z_far)
    z[:, :col] = z_near
    return z


# -- the level table ------------------------------------------------------------------------------
def test_levels_and_errors():
    assert realism_level("clean") is CLEAN and realism_level("thesis") is THESIS
    assert realism_level(THESIS) is THESIS
    assert not (CLEAN.any_depth_effect or CLEAN.any_colour_effect or CLEAN.any_timing_effect)
    assert THESIS.any_depth_effect and THESIS.any_colour_effect and THESIS.any_timing_effect
    with pytest.raises(RealismError, match="unknown realism level"):
        realism_level("kinect")
    with pytest.raises(RealismError, match="no realism field"):
        THESIS.without("nope")
    assert THESIS.without("lateral_sd_px").lateral_sd_px == 0.0


def test_cli_rejects_unknown_level(capsys):
    from fivesix_tracking.cli import main

    with pytest.raises(SystemExit) as e:
        main(["synth", "--subject", "1", "--action", "1", "--realism", "kinect", "--out", "/tmp/none"])
    assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


# -- depth ------------------------------------------------------------------------------------------
def _edge_columns(d, thr=1500):
    rows = np.arange(100, 300)
    return np.array([np.argmax(d[r] > thr) for r in rows], dtype=float)


def test_lateral_noise_moves_silhouettes_by_about_1_6_px():
    z = step_edge()
    sd = {}
    for lat in (0.0, 1.6):
        cols = np.stack([_edge_columns(realistic(z, seed=s, lateral_sd_px=lat)) for s in range(12)])
        sd[lat] = float(cols.std())
    assert sd[0.0] < 0.9  # flying pixels only
    assert 1.2 < sd[1.6] < 2.3  # Fankhauser et al. 2015: about 1.6 px
    # interior pixels are not moved
    d0, d1 = realistic(z, seed=3), realistic(z, seed=3, lateral_sd_px=1.6)
    assert np.array_equal(d0[:, :240], d1[:, :240])


def test_bilateral_filter_correlates_the_noise_at_the_same_sigma():
    z = np.full((H, W), 1.5)
    out = {}
    for g in (0.0, 2.5):
        d = realistic(z, seed=1, bilateral_gain=g).astype(float)
        ok = (d[:, 1:] > 0) & (d[:, :-1] > 0)
        e = d - 1500.0
        a, b = e[:, 1:][ok], e[:, :-1][ok]
        out[g] = (float(np.corrcoef(a, b)[0, 1]), float(e[d > 0].std()))
    assert abs(out[0.0][0]) < 0.1
    assert out[2.5][0] > 0.3  # neighbours share noise, as after kinect2_bridge's filter
    assert 0.7 < out[2.5][1] / out[0.0][1] < 1.4  # the published sigma is kept


def test_wiggling_error_depends_on_distance():
    zs = {1.5: None, 2.1: None}
    for z0 in zs:
        z = np.full((H, W), z0)
        d = realistic(z, seed=2, wiggle_mm=3.0, wiggle_period_m=1.2, wiggle_phase=0.0).astype(float)
        ref = systematic_bias_mm(INTR, z, 3.0, 1.2, 0.0, 0.0)  # the numpy reference
        assert ref.mean() == pytest.approx(3.0 * np.sin(2 * np.pi * z0 / 1.2), abs=1e-9)
        zs[z0] = float((d[d > 0] - 1000 * z0).mean())
    # sin(2 pi 1.5 / 1.2) = +1, sin(2 pi 2.1 / 1.2) = -1
    assert zs[1.5] == pytest.approx(3.0, abs=0.6) and zs[2.1] == pytest.approx(-3.0, abs=0.6)
    z = np.full((H, W), 1.5)
    d = realistic(z, seed=2).astype(float)
    assert abs((d[d > 0] - 1500).mean()) < 0.5  # none without


def test_corner_error_grows_towards_the_corners():
    z = np.full((H, W), 2.0)
    d = realistic(z, seed=4, r4=corner_r4(INTR), corner_mm=15.0).astype(float) - 2000.0
    ref = systematic_bias_mm(INTR, z, 0.0, 1.2, 0.0, 15.0)
    assert ref[0, 0] == pytest.approx(15.0, rel=0.01) and ref[212, 256] < 1e-6
    centre = d[190:234, 230:280].mean()
    corner = d[:30, :30][d[:30, :30] > -1000].mean()
    assert abs(centre) < 1.0 and corner > 8.0
    d0 = realistic(z, seed=4).astype(float) - 2000.0
    c0 = d0[:30, :30]
    assert abs(c0[c0 > -1000].mean()) < 1.0


def _junction():
    # the camera looks at a wall 2 m away with a floor 0.4 m below it: a concave right angle
    return render([P.plane((0, 0, 2.0), (0, 0, -1), 2, 0), P.plane((0, 0.4, 0), (0, -1, 0), 1, 0)])


def test_multipath_reads_concave_junctions_too_far():
    h = _junction()
    alb = np.where(np.isfinite(h.depth), 0.6, 0.0)
    b = multipath_bias_mm(h.depth, h.normal, alb, RAYS, 40.0, 0.12)
    v_corner = int(round(INTR.cy + INTR.fy * 0.4 / 2.0))  # the junction's image row
    near = b[v_corner - 6:v_corner - 3, 100:400].mean()  # wall 2-3 cm above the floor
    far = b[20:60, 100:400].mean()  # wall 1 m above the floor
    assert near == pytest.approx(40.0, rel=0.15)  # the calibration (sensor.MULTIPATH_NORM)
    assert 10.0 < near < 80.0  # libfreenect2 issue 319: 1-5 cm too far
    assert far < 1.0
    flat = render([P.plane((0, 0, 2.0), (0, 0, -1), 2, 0)])
    bf = multipath_bias_mm(flat.depth, flat.normal, np.full((H, W), 0.6), RAYS, 40.0, 0.12)
    assert bf.max() < 0.5
    # convex: a box's edge towards the camera
    box = render([P.box((0, 0, 2.0), (0.3, 0.3, 0.3), 2, 0, np.array(
        [[np.cos(0.7), 0, np.sin(0.7)], [0, 1, 0], [-np.sin(0.7), 0, np.cos(0.7)]]))])
    bb = multipath_bias_mm(box.depth, box.normal, np.where(np.isfinite(box.depth), 0.6, 0.0), RAYS, 40.0, 0.12)
    assert bb.max() < 1.0


def test_motion_blur_smears_and_rejects_a_moving_edge():
    z, z_late = step_edge(col=250), step_edge(col=256)
    alb = np.where(np.isfinite(z_late), 0.6, 0.0)
    with_blur = realistic(z, seed=5, z_late=z_late, albedo_late=alb, blur_reject=0.5)
    without = realistic(z, seed=5)
    band = slice(252, 255)  # swept by the edge, away from its flying pixels at either end
    mid = lambda d: ((d[:, band] > 1050) & (d[:, band] < 1950)).mean()  # noqa: E731
    holes = lambda d: (d[:, band] == 0).mean()  # noqa: E731
    assert mid(without) < 0.02 and holes(without) < 0.02
    assert holes(with_blur) > 0.3 and mid(with_blur) > 0.2
    # a surface moving along the ray is averaged over the window
    zp = np.full((H, W), 1.0)
    d = realistic(zp, seed=6, z_late=zp + 0.010, albedo_late=np.full((H, W), 0.6)).astype(float)
    assert (d[d > 0] - 1000).mean() == pytest.approx(5.0, abs=0.6)


def test_interference_holes_and_bias():
    z = np.full((H, W), 1.8)
    d0 = realistic(z, seed=7)
    d1 = realistic(z, seed=7, holes=0.06)
    lost = (d0 > 0).mean() - (d1 > 0).mean()
    assert 0.03 < lost < 0.10
    from fivesix_tracking.synth.sensor import interference_bias_mm

    b = interference_bias_mm((H, W), 0.3, 1.0, 1.0, 0.5, 15.0)
    assert b.min() >= 0 and 3.0 < b.max() <= 15.0  # pulled away, never nearer
    assert b.std() > 1.0  # in bands


def test_interference_episodes_per_camera():
    wc = Workcell(sequence(1, 1, n_frames=400), realism=THESIS)  # 80 s
    eps = [v.effects.interference for v in wc._views]
    assert all(len(e) for e in eps)
    on = np.mean([np.mean([in_spell(t, e) for t in np.arange(0, 80, 0.2)]) for e in eps])
    assert 0.05 < on < 0.40
    assert not any(len(v.effects.interference) for v in Workcell(sequence(1, 1, n_frames=400), realism=CLEAN)._views)


# -- timing ---------------------------------------------------------------------------------------
def _simulate(realism, n=3000, fps=5.0, seed=3):
    r = np.random.default_rng(seed)
    clocks = make_clocks(4, r)
    tls = make_timelines(4, seed, n / fps, realism)
    out = []
    for i in range(n):
        rr = np.random.default_rng([seed, i])
        if realism.any_timing_effect:
            out.append([frame_times_realistic(i, fps, c, tl, rr, seed, k, realism) for k, (c, tl) in
                        enumerate(zip(clocks, tls))])
        else:
            out.append([frame_times(i, fps, c, rr) for c in clocks])
    return out, tls


def test_bursty_drops_lose_about_ten_percent_in_gaps():
    R = CLEAN.__class__(burst_good_mean_s=THESIS.burst_good_mean_s)
    sim, _ = _simulate(R)
    lost = np.array([[f.depth is None for f in fr] for fr in sim])
    clean, _ = _simulate(CLEAN)
    lost0 = np.array([[f.depth is None for f in fr] for fr in clean])
    assert 0.06 < lost.mean() < 0.16 and lost0.mean() < 0.03
    # bursty: a lost frame is mostly followed by another
    p_next = (lost[1:] & lost[:-1]).sum() / max(lost[:-1].sum(), 1)
    p_next0 = (lost0[1:] & lost0[:-1]).sum() / max(lost0[:-1].sum(), 1)
    assert p_next > 0.5 and p_next0 < 0.1
    sp = spells(np.random.default_rng(0), 10000.0, 12.5, (0.5, 2.0))
    assert 0.5 <= (sp[:, 1] - sp[:, 0]).min() and (sp[:, 1] - sp[:, 0]).max() <= 2.0


def test_rate_halving_loses_every_other_frame_at_30_hz():
    R = CLEAN.__class__(halving_good_mean_s=20.0)
    sim, tls = _simulate(R, n=6000, fps=30.0)
    lost = np.array([[f.depth is None for f in fr] for fr in sim])
    t = np.arange(len(sim)) / 30.0
    for k, tl in enumerate(tls):
        inside = np.array([in_spell(x, tl.halvings) for x in t])
        assert inside.mean() > 0.03
        assert lost[inside, k].mean() == pytest.approx(0.5, abs=0.12)
        assert lost[~inside, k].mean() < 0.05


def test_colour_carries_the_depths_stamp_and_the_lag_is_hidden():
    R = CLEAN.__class__(colour_depth_stamp=True)
    sim, _ = _simulate(R, n=200)
    pairs = [f for fr in sim for f in fr if f.depth is not None and f.colour is not None]
    assert pairs and all(f.colour.stamp_ns == f.depth.stamp_ns for f in pairs)
    assert np.mean([abs(f.t_colour - f.t_depth) for f in pairs]) > 0.01  # the true lag is still there
    clean, _ = _simulate(CLEAN, n=200)
    assert not all(f.colour.stamp_ns == f.depth.stamp_ns for fr in clean for f in fr
                   if f.depth is not None and f.colour is not None)


def test_host_latency_skews_the_cameras_of_a_set():
    R = CLEAN.__class__(host_latency_s=THESIS.host_latency_s)
    sim, _ = _simulate(R, n=500)
    skew = np.array([np.ptp([f.t_depth for f in fr]) for fr in sim])
    clean, _ = _simulate(CLEAN, n=500)
    skew0 = np.array([np.ptp([f.t_depth for f in fr]) for fr in clean])
    assert skew0.max() < 0.040 and skew.max() > 0.060
    # stamps are host time: they lag the true capture by the hidden latency
    lag = np.array([(f.depth.stamp_ns - 1_767_225_600_000_000_000) * 1e-9 - f.t_depth
                    for fr in sim for f in fr if f.depth is not None])
    assert lag.mean() > 0.01


# -- colour ---------------------------------------------------------------------------------------
def test_mjpeg_blocks_colour_edges():
    img = np.zeros((64, 64, 3), np.uint8)
    img[:, 29:] = (200, 80, 40)
    j = mjpeg(img, 80)
    assert not np.array_equal(j, img)
    assert np.abs(j.astype(int) - img).max() > 10


@pytest.fixture(scope="module")
def frames():
    seq = sequence(1, 4, n_frames=3)
    out = {}
    for name, R in (("clean", CLEAN), ("thesis", THESIS),
                    ("no_shadows", THESIS.without("shadows")), ("no_highlights", THESIS.without("highlights")),
                    ("registration", Realism(registration_px=(2.0, 2.0)))):
        out[name] = list(Workcell(seq, realism=R).frames(2, 3))[0]
    return out


def test_shadows_darken_what_the_arms_hide_from_the_lamp(frames):
    darker = 0
    for a, b in zip(frames["thesis"].cameras, frames["no_shadows"].cameras):
        both = (a.color.sum(axis=2) > 0) & (b.color.sum(axis=2) > 0)
        diff = b.color.astype(int).sum(axis=2) - a.color.astype(int).sum(axis=2)
        darker += int(((diff > 40) & both).sum())
    assert darker > 200


def test_highlights_on_gloves(frames):
    gain = []
    for a, b in zip(frames["thesis"].cameras, frames["no_highlights"].cameras):
        hand = np.isin(a.labels, (L.R_HAND, L.L_HAND)) & (a.color.sum(axis=2) > 0) & (b.color.sum(axis=2) > 0)
        if hand.sum() > 30:
            gain.append(np.percentile(a.color[hand].min(axis=1), 98) - np.percentile(b.color[hand].min(axis=1), 98))
    assert gain and max(gain) > 15  # a whitish highlight somewhere on a glove


def test_registration_error_shifts_colour_not_depth(frames):
    for a, b in zip(frames["registration"].cameras, frames["clean"].cameras):
        assert np.array_equal(a.depth, b.depth)
    assert any(not np.array_equal(a.color, b.color)
               for a, b in zip(frames["registration"].cameras, frames["clean"].cameras))


def test_level_from_the_sequence_or_the_default(frames, monkeypatch):
    import fivesix_tracking.synth.realism as rm

    seq = sequence(1, 4, n_frames=3)
    seq.realism = "clean"
    f = list(Workcell(seq).frames(2, 3))[0]
    for a, b in zip(f.cameras, frames["clean"].cameras):
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color)
    seq.realism = None
    monkeypatch.setattr(rm, "DEFAULT_REALISM", "thesis")
    assert Workcell(seq).realism is THESIS
    assert Workcell(seq, realism="clean").realism is CLEAN  # the argument wins


def test_thesis_frame_differs_and_keeps_truth(frames):
    for a, b in zip(frames["thesis"].cameras, frames["clean"].cameras):
        assert not np.array_equal(a.depth, b.depth)
        assert a.labels.shape == b.labels.shape


# -- clutter --------------------------------------------------------------------------------------
def test_nurse_in_some_sequences_only():
    have = [make_nurse(np.random.default_rng([s, 4283]), 16.0, 0.4) is not None for s in range(200)]
    assert 0.3 < np.mean(have) < 0.5
    assert make_nurse(np.random.default_rng(0), 16.0, 0.0) is None


def test_trolley_drapes_and_nurse_are_rendered_as_clutter():
    seq = sequence(1, 1, n_frames=60)
    R = THESIS.without(*[f for f in ("lateral_sd_px", "bilateral_gain", "multipath_mm", "blur_window_s")])
    wc = Workcell(seq, realism=R)
    assert len(wc.static) > len(Workcell(seq, realism=CLEAN).static) + 10  # trolley and drape folds
    # force a nurse crossing in the middle of the sequence
    from fivesix_tracking.synth.clutter import Nurse
    from fivesix_tracking.synth.materials import INDEX

    wc.nurse = Nurse(4.0, 1.0, 1.4, -1.35, 1.7, INDEX["scrubs"])
    seen = {OTHER_PERSON: 0, TROLLEY: 0}
    for f in wc.frames(27, 29):
        for c in f.cameras:
            for k in seen:
                seen[k] += int((c.labels == k).sum())
    assert seen[OTHER_PERSON] > 500 and seen[TROLLEY] > 200


@pytest.mark.parametrize("material", ["scrubs", "gown"])
def test_detection_and_tracking_keep_to_the_clinician(monkeypatch, material):
    """A nurse crossing behind the table (in a blue gown too) is not detected as the clinician,
    and the tracker's accuracy holds."""
    import fivesix_tracking.synth.workcell as wcm
    from fivesix_tracking.evaluation import detect_sequence, score, track_sequence
    from fivesix_tracking.synth.clutter import Nurse
    from fivesix_tracking.synth.materials import INDEX
    from fivesix_tracking.synth.timing import EPOCH_NS

    nurse = Nurse(0.6, 1.1, 1.35, -1.35, 1.72, INDEX[material])
    res = {}
    for with_nurse in (False, True):
        monkeypatch.setattr(wcm, "make_nurse", lambda r, d, f: nurse if with_nurse else None)
        seq = sequence(1, 1, n_frames=20)
        seq.realism = Realism(name="nurse", nurse_fraction=1.0)
        data = detect_sequence(seq)
        near = total = 0
        for stamp, cloud in zip(data.set_stamps, data.clouds):
            p = nurse.position((stamp - EPOCH_NS) * 1e-9)
            if p is None or not len(cloud):
                continue
            total += len(cloud)
            near += int((np.hypot(cloud[:, 0] - p[0], cloud[:, 1] - p[1]) < 0.35).sum())
        o = track_sequence(data, "default")
        res[with_nurse] = (near / max(total, 1), score([data], [o], False)["accuracy_10cm"])
    assert res[True][0] < 0.01  # under 1% of the fused points on her
    assert res[True][1] >= res[False][1] - 0.05
