"""Each Kinect v2 sensor effect of the synthetic workcell, shown on a constructed scene."""

import numpy as np
import pytest

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.synth import primitives as P
from fivesix_tracking.synth.calib import load
from fivesix_tracking.synth.noise import make_key
from fivesix_tracking.synth.raycast import raycast
from fivesix_tracking.synth.rig import default_rig
from fivesix_tracking.synth.sensor import (DepthModel, Lighting, measure_depth, register_colour, shade,
                                           unit_rays)
from fivesix_tracking.transforms import axis_angle

INTR = Intrinsics(365.0, 365.0, 256.0, 212.0)
RAYS = unit_rays(INTR)


def render(prims):
    return raycast(P.pack(prims), INTR.fx, INTR.fy, INTR.cx, INTR.cy, INTR.width, INTR.height)


def depth_of(prims, albedo=0.6, seed=0, **kw):
    h = render(prims)
    alb = np.where(np.isfinite(h.depth), albedo, 0.0)
    return measure_depth(h.depth, h.normal, alb, RAYS, make_key(seed), **kw), h


def wall(z, tilt_deg=0.0):
    n = axis_angle([0, 1, 0], np.deg2rad(tilt_deg)) @ np.array([0, 0, -1.0])
    return P.plane((0, 0, z), n, 2, 0)


def test_noise_grows_with_distance():
    sd = {}
    for z in (1.0, 4.0):
        d, h = depth_of([wall(z)])
        ok = d > 0
        err = d[ok].astype(float) - h.depth[ok] * 1000.0
        sd[z] = err.std()
    assert 0.5 < sd[1.0] < 3.0
    assert sd[4.0] > 3.0 * sd[1.0]


def test_flying_pixels_at_depth_edges():
    d, h = depth_of([wall(3.0), P.box((0, 0, 1.5), (0.3, 0.3, 0.05), 3, 0)])
    fg, bg = 1450.0, 3000.0
    z = d.astype(float)
    mixed = (z > fg + 60) & (z < bg - 100)
    assert mixed.sum() > 50  # mixed depths exist ...
    # ... and only next to the silhouette of the box
    edge = np.zeros_like(mixed)
    lab = h.prim
    e = (lab[1:, :] != lab[:-1, :])
    edge[1:, :] |= e
    edge[:-1, :] |= e
    e = (lab[:, 1:] != lab[:, :-1])
    edge[:, 1:] |= e
    edge[:, :-1] |= e
    assert (mixed & ~edge).sum() == 0


def test_holes_at_grazing_incidence():
    d0, _ = depth_of([wall(2.0, 0.0)])
    d1, h1 = depth_of([wall(2.0, 84.0)])
    hit = np.isfinite(h1.depth) & (h1.depth < 4.0)
    assert (d0 == 0).mean() < 0.01
    assert (d1[hit] == 0).mean() > 0.5


def test_holes_on_dark_surfaces():
    bright, _ = depth_of([wall(2.0)], albedo=0.6)
    dark, _ = depth_of([wall(2.0)], albedo=0.02)
    assert (bright == 0).mean() < 0.01
    assert (dark == 0).mean() > 0.5


@pytest.mark.parametrize("z,valid", [(0.4, False), (1.0, True), (4.3, True), (4.7, False)])
def test_range_limits(z, valid):
    d, _ = depth_of([wall(z)], albedo=0.9)
    centre = d[180:240, 230:280]
    if valid:
        assert (centre > 0).mean() > 0.9
    else:
        assert (centre == 0).all()


def test_millimetre_quantisation_without_noise():
    clean = DepthModel(noise_k_mm=0.0, sigma_min_mm=0.0, flying_prob=0.0, speckle_drop=0.0)
    d, h = depth_of([wall(1.2345)], model=clean)
    assert d.dtype == np.uint16
    ok = d > 0
    np.testing.assert_array_equal(d[ok], np.rint(h.depth[ok] * 1000.0).astype(np.uint16))


def test_depth_shift_is_the_raw_sensor_offset():
    clean = DepthModel(noise_k_mm=0.0, sigma_min_mm=0.0, flying_prob=0.0, speckle_drop=0.0)
    shift = load("001530565347").depth_shift_mm  # -23.75 mm
    corrected, h = depth_of([wall(2.0)], model=clean, depth_shift_mm=shift)
    raw, _ = depth_of([wall(2.0)], model=clean, depth_shift_mm=shift, bridge_applies_shift=False)
    ok = (corrected > 0) & (raw > 0)
    off = raw[ok].astype(float) - corrected[ok].astype(float)
    assert abs(off.mean() - (-shift)) < 1.0


def test_each_camera_has_its_own_real_calibration():
    rig = default_rig()
    fx = {c.name: c.intrinsics.fx for c in rig}
    assert len(set(fx.values())) == len(rig)
    for c in rig:
        assert c.intrinsics.fx == pytest.approx(load(c.serial).ir_K[0, 0])
        assert c.intrinsics.width == 512 and c.intrinsics.height == 424


def _colour_view(prims, K, size, light, key=1):
    w, h = size
    hits = raycast(P.pack(prims), K[0, 0], K[1, 1], K[0, 2], K[1, 2], w, h)
    colours = np.tile([[0.2, 0.5, 0.8]], (len(prims), 1))
    return shade(hits.prim, hits.normal, colours, np.eye(3), light, make_key(key)), hits


def test_registered_colour_has_uncovered_top_and_bottom_strips():
    cal = load("001530565347")
    K = cal.color_K.copy()
    K[:2] /= 3.0
    img, hc = _colour_view([wall(2.0)], K, (640, 360), Lighting())
    d, _ = depth_of([wall(2.0)])
    reg = register_colour(d, INTR, img, hc.depth, K, cal.color_R, cal.color_t)
    covered = (reg.sum(axis=2) > 0).mean(axis=1)
    assert covered[:10].max() == 0 and covered[-10:].max() == 0  # strips without colour
    assert covered[150:270].min() > 0.95  # the middle is coloured


def test_per_camera_lighting_changes_the_colours():
    K = np.array([[120.0, 0, 320], [0, 120.0, 180], [0, 0, 1]])
    r = np.random.default_rng(0)
    a, _ = _colour_view([wall(2.0)], K, (640, 360), Lighting.random(r))
    b, _ = _colour_view([wall(2.0)], K, (640, 360), Lighting.random(r))
    assert np.abs(a.reshape(-1, 3).mean(0) - b.reshape(-1, 3).mean(0)).max() > 3.0


def test_colour_taken_at_another_time_lags_the_depth():
    """An object that moved between the depth and the colour capture: its depth pixels take the
    colour of what the colour camera saw there later (libfreenect2 registration)."""
    K = INTR.K.copy()
    ball_d = P.sphere((0.0, 0.0, 1.5), 0.2, 3, 0)
    ball_c = P.sphere((0.15, 0.0, 1.5), 0.2, 3, 0)  # moved by 15 cm
    d, hd = depth_of([wall(3.0), ball_d])
    img, hc = _colour_view([wall(3.0), ball_c], K, (512, 424), Lighting(noise=0.0))
    # paint the ball red and the wall blue in the colour camera's view
    img[:] = 0
    img[hc.prim == 1] = (0, 0, 255)
    img[hc.prim == 0] = (255, 0, 0)
    reg = register_colour(d, INTR, img, hc.depth, K, np.eye(3), np.zeros(3))
    ball_px = (hd.prim == 1) & (d > 0)
    red = (reg[..., 2] == 255) & ball_px
    assert 0.2 < red.sum() / ball_px.sum() < 0.95  # part of the ball's depth pixels lost their colour
