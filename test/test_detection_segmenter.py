"""The segmenter's contract: config validation, points, the robot, bad input; constructed scenes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fivesix_tracking.camera import Intrinsics, deproject
from fivesix_tracking.detection import DetectionConfig, DetectionConfigError, DetectionError, PersonSegmenter
from fivesix_tracking.detection.points import (clean_points, filter_points, floor_limit_mm, in_box, mask_to_points,
                                               near_centre, organised_to_points)
from fivesix_tracking.detection.config import PointsConfig
from fivesix_tracking.detection.robot import robot_seeds, segment_robot
from fivesix_tracking.detection.config import RobotConfig
from fivesix_tracking.transforms import look_at

H, W = 60, 80
INTR = Intrinsics(70.0, 70.0, W / 2, H / 2, W, H)
BLUE, PINK, GREEN, GREY = (200, 120, 50), (160, 115, 235), (80, 140, 50), (150, 150, 150)


# -- config -------------------------------------------------------------------------------------

def test_config_defaults_round_trip_and_dotted_keys():
    d = DetectionConfig.for_camera("kinect2_3").to_dict()
    assert DetectionConfig.from_dict(d) == DetectionConfig.for_camera("kinect2_3")
    assert DetectionConfig.for_camera("kinect2_1").background.threshold_mm == 100.0
    assert DetectionConfig.for_camera("kinect2_4").background.threshold_mm == 50.0
    c = DetectionConfig.from_dict({"growing.depth_step_mm": 80, "colour": {"gown": {"h": [90, 130]}},
                                   "robot.seed_box": [1, 2, 30, 40], "mode": "background"})
    assert c.growing.depth_step_mm == 80.0 and c.colour.gown.h == (90, 130) and c.colour.gown.s == (60, 255)
    assert c.robot.seed_box == (1, 2, 30, 40) and c.mode == "background"
    base = DetectionConfig.for_camera("kinect2_4")
    assert DetectionConfig.from_dict({"growing": {"adjacency": 2}}, base).background.threshold_mm == 50.0


@pytest.mark.parametrize("d, key", [
    ({"growing": {"neighbourhood": 6}}, "detection.growing.neighbourhood"),
    ({"growing": {"depth_step_mm": "100"}}, "detection.growing.depth_step_mm"),
    ({"growing": {"depth_step_mm": -1}}, "detection.growing.depth_step_mm"),
    ({"growing": {"seed_erode_px": 4}}, "detection.growing.seed_erode_px"),
    ({"growing": {"max_iterations": 1.5}}, "detection.growing.max_iterations"),
    ({"growing": {"use_floor": 1}}, "detection.growing.use_floor"),
    ({"colour": {"gown": {"h": [10]}}}, "detection.colour.gown.h"),
    ({"colour": {"glove": {"s": [200, 100]}}}, "detection.colour.glove.s"),
    ({"colour": {"table": {"v": [0, 300]}}}, "detection.colour.table.v"),
    ({"colour": {"sede_zone": None}}, "detection.colour.sede_zone"),
    ({"background": {"threshold_mm": float("nan")}}, "detection.background.threshold_mm"),
    ({"robot": {"seed_box": [5, 5, 5, 9]}}, "detection.robot.seed_box"),
    ({"robot": {"seed_depth_mm": [900, 100]}}, "detection.robot.seed_depth_mm"),
    ({"points": {"workcell_box": [[0, 1], [0, 1], [2, 1]]}}, "detection.points.workcell_box.z"),
    ({"points": {"min_depth_mm": 5000}}, "detection.points.max_depth_mm"),
    ({"mode": "colourful"}, "detection.mode"),
    ({"bogus": 1}, "detection.bogus"),
    ({"growing": 5}, "detection.growing"),
])
def test_config_errors_name_the_key(d, key):
    with pytest.raises(DetectionConfigError) as e:
        DetectionConfig.from_dict(d)
    assert str(e.value).startswith(key), str(e.value)


# -- points -------------------------------------------------------------------------------------

def test_mask_to_points_matches_deproject_and_filters():
    r = np.random.default_rng(0)
    depth = r.integers(400, 5000, (H, W)).astype(np.uint16)
    depth[r.random((H, W)) < 0.2] = 0
    mask = r.random((H, W)) < 0.5
    pts = mask_to_points(mask, depth, INTR, 500, 4500)
    ref = deproject(depth, INTR)[mask & (depth >= 500) & (depth <= 4500)]
    np.testing.assert_allclose(pts, ref, rtol=1e-6, atol=1e-6)
    org = deproject(depth, INTR)
    np.testing.assert_allclose(organised_to_points(mask, org, 0.5, 4.5), ref, rtol=1e-6)
    assert clean_points(np.array([[np.nan, 0, 1], [0, 0, 0], [1, 2, 3]])).tolist() == [[1, 2, 3]]
    cloud = np.vstack([r.normal(0, 0.1, (200, 3)), [[5.0, 5.0, 5.0]]]).astype(np.float32)
    keep = near_centre(cloud, 1.0)
    assert keep[:200].all() and not keep[200]
    T = np.eye(4)
    T[:3, 3] = [1.0, 0.0, 0.0]
    assert in_box(np.array([[0.0, 0, 0], [1.5, 0, 0]], np.float32), T, ((0.5, 2), (-1, 1), (-1, 1))).tolist() == [True, False]
    out = filter_points(cloud, PointsConfig(max_distance_from_centre_m=1.0, workcell_box=None))
    assert len(out) == 200
    # the workcell box inside the deprojection keeps exactly what filter_points' box keeps
    Tc = look_at((0.3, -0.2, 2.0), (0.0, 0.1, 0.0))
    box = ((-0.5, 0.8), (-1.0, 0.6), (0.3, 1.2))
    boxed = mask_to_points(mask, depth, INTR, 500, 4500, Tc, box)
    want = filter_points(pts, PointsConfig(max_distance_from_centre_m=0.0, workcell_box=box), Tc)
    assert 0 < len(boxed) < len(pts)
    np.testing.assert_array_equal(boxed, want)
    with pytest.raises(DetectionError, match="camera_info"):
        mask_to_points(mask, depth, Intrinsics(70, 70, 40, 30, 81, 60))


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 5000), st.booleans(), st.booleans())
def test_centre_filter_matches_np_median(seed, n, ties, bad):
    """The subsample median is np.median's (middle value or float32 mean of the two middle
    ones, NaN propagates), and filter_points keeps what near_centre keeps."""
    from fivesix_tracking.detection.points import _compact, _compact_within, _subsample_median, _within

    r = np.random.default_rng(seed)
    p = r.normal(0, r.choice([1e-3, 1.0, 50.0]), (n, 3)).astype(np.float32)
    if ties:
        p = np.round(p, 1)
    if bad:
        p[r.integers(0, n, 2), r.integers(0, 3, 2)] = r.choice([np.nan, np.inf, -np.inf], 2)
    step = max(1, n // 2000)
    c = _subsample_median(p, step)
    assert np.array_equal(c, np.median(p[::step], axis=0).astype(np.float32), equal_nan=True)
    if not bad:
        r2 = np.float32(r.uniform(0.1, 3.0)) ** 2
        assert np.array_equal(_compact_within(p, c, r2), _compact(p, _within(p, c, r2)))
        out = filter_points(p, PointsConfig(max_distance_from_centre_m=float(np.sqrt(r2)), workcell_box=None))
        assert np.array_equal(out, p[near_centre(p, float(np.sqrt(r2)))])


def test_mask_to_points_in_a_known_window():
    r = np.random.default_rng(3)
    depth = r.integers(400, 5000, (H, W)).astype(np.uint16)
    mask = np.zeros((H, W), np.uint8)
    mask[10:40, 20:50] = (r.random((30, 30)) < 0.5) * 255
    want = mask_to_points(mask, depth, INTR, 500, 4500)
    for window in [(20, 10, 30, 30), (15, 5, 50, 50), (0, 0, W, H)]:
        assert np.array_equal(mask_to_points(mask, depth, INTR, 500, 4500, window=window), want)


def test_floor_limit_geometry():
    # a camera 2 m up looking straight down: the floor is 2 m away along the central ray
    T = look_at((0, 0, 2.0), (0, 0, 0), up=(1, 0, 0))
    lim = floor_limit_mm(INTR, T, 0.05)
    assert abs(int(lim[H // 2, W // 2]) - 1950) <= 1
    up = look_at((0, 0, 1.0), (1, 0, 1.5))  # looking upwards: the rays never reach the floor
    assert (floor_limit_mm(INTR, up, 0.05)[: H // 2] == 65535).all()


# -- the robot (appendix A) ----------------------------------------------------------------------

def test_robot_grows_from_its_seed_box():
    depth = np.full((H, W), 3000, np.uint16)
    depth[0:30, 50:56] = 1200  # the arm hanging from the top edge
    depth[28:34, 50:70] = 1250  # its elbow and forearm
    depth[40:60, 0:30] = 1300  # the person, elsewhere
    cfg = RobotConfig(seed_box=(45, 0, 60, 4), seed_depth_mm=(500.0, 2000.0))
    s = robot_seeds(depth, cfg)
    assert (s > 0).sum() == 4 * 6
    r = segment_robot(depth, cfg)
    m = r.mask > 0
    assert m[0:30, 50:56].all() and m[28:34, 56:70].all() and not m[40:].any()
    excl = np.zeros((H, W), np.uint8)
    excl[20, :] = 1
    assert not (segment_robot(depth, cfg, excl).mask[21:] > 0).any()
    assert not segment_robot(depth, RobotConfig()).mask.any()  # no box configured


# -- the segmenter on a constructed scene and bad input ---------------------------------------------

def _scene():
    depth = np.full((H, W), 3000, np.uint16)
    colour = np.zeros((H, W, 3), np.uint8)
    colour[4:56] = GREY  # rows 0-3, 56-59: no colour
    depth[10:50, 20:40] = 1500  # body (gown)
    colour[12:48, 22:38] = BLUE
    depth[5:12, 26:34] = 1450  # head: no colour seed, found by the grow
    colour[5:12, 26:34] = (120, 160, 210)
    depth[40:56, 40:80] = 1520  # the table, touching the body at its depth
    colour[40:56, 40:80] = GREEN
    depth[30:38, 40:52] = 1400  # a gloved hand
    colour[30:38, 40:52] = PINK
    depth[0:2, :] = 1400  # something near in the uncovered strip
    return depth, colour


def test_segmenter_colour_mode_on_a_constructed_scene():
    seg = PersonSegmenter({"robot": {"seed_box": None}}, INTR)
    depth, colour = _scene()
    r = seg.segment(depth, colour)
    assert r.status == "ok" and not r.saturated
    m = r.mask > 0
    assert m[10:50, 20:36].mean() > 0.97 and m[10:36, 36:40].all() and m[5:12, 26:34].mean() > 0.9 and m[30:36, 40:52].mean() > 0.9
    assert not m[42:, 44:].any() and not m[0:4].any() and not m[:, 60:].any()
    assert r.points_cam.dtype == np.float32 and r.points_cam.shape[1] == 3
    n = int((m & (depth > 0)).sum())
    assert np.isfinite(r.points_cam).all() and n - 20 <= len(r.points_cam) <= n
    # the points come from before the closing: none of the background it fills in
    assert r.points_cam[:, 2].max() < 1.6
    # the same from the organised cloud
    r2 = seg.segment(depth, colour, deproject(depth, INTR))
    np.testing.assert_allclose(np.sort(r2.points_cam, axis=0), np.sort(r.points_cam, axis=0), atol=1e-6)


def test_segmenter_bad_input():
    seg = PersonSegmenter(None, INTR)
    depth, colour = _scene()
    with pytest.raises(DetectionError, match="uint16"):
        seg.segment(depth.astype(np.float32), colour)
    with pytest.raises(DetectionError, match="expected 80x60"):
        seg.segment(np.zeros((424, 512), np.uint16), colour)
    with pytest.raises(DetectionError, match="bgr8"):
        seg.segment(depth, colour[..., 0])
    with pytest.raises(DetectionError, match="uint8"):
        seg.segment(depth, colour.astype(np.float64))
    with pytest.raises(DetectionError, match="registered"):
        seg.segment(depth, np.zeros((H, W + 1, 3), np.uint8))
    with pytest.raises(DetectionError, match="colour image"):
        seg.segment(depth)
    with pytest.raises(DetectionError, match="organised"):
        seg.segment(depth, colour, np.zeros((H, W), np.float32))
    with pytest.raises(DetectionError):
        PersonSegmenter(None, INTR, mode="rgb")
    with pytest.raises(DetectionConfigError):
        PersonSegmenter({"growing": {"adjacency": 0}}, INTR)
    # no colour at all (a dead colour stream): an empty result, not an exception
    r = seg.segment(depth, np.zeros_like(colour))
    assert r.status == "no_colour" and r.empty and not r.mask.any()
    # colour but no seeds
    r = seg.segment(depth, np.full_like(colour, 150))
    assert r.status == "no_seeds" and r.empty
    # no depth anywhere
    r = seg.segment(np.zeros_like(depth), colour)
    assert r.empty
    # NaN points in the organised cloud are dropped
    org = deproject(depth, INTR)
    org[20:30] = np.nan
    r = seg.segment(depth, colour, org)
    assert np.isfinite(r.points_cam).all() and len(r.points_cam) > 100


def test_robot_zone_keeps_the_grow_off_the_person():
    # camera frame = workcell frame here; the robot's reach is x >= 0 (the right half)
    depth = np.full((H, W), 3000, np.uint16)
    depth[0:30, 50:56] = 1200  # the arm from the top edge, right half
    depth[26:32, 20:56] = 1210  # a forearm of the person touching its tip, reaching from the left
    depth[0:6, 34:38] = 1190  # a raised hand in the seed box, left of the reach
    from fivesix_tracking.detection.region_growing import Zone
    zone = Zone.make(INTR, np.eye(4), ((0.0, 5.0), (-5.0, 5.0), (0.5, 2.5)))
    cfg = RobotConfig(seed_box=(30, 0, 60, 4), seed_depth_mm=(500.0, 2000.0))
    free = segment_robot(depth, cfg).mask > 0
    assert free[26:32, 20:40].all() and free[0:4, 34:38].all()  # without the zone: the person too
    r = segment_robot(depth, cfg, zone=zone)
    m = r.mask > 0
    assert m[0:26, 50:56].all()
    assert not m[26:32, 20:38].any() and not m[0:4, 34:38].any()
    # through the segmenter (with extrinsics the zone applies; here a tiny box config)
    up = np.eye(4)
    up[2, 3] = 3.0  # lifted off the floor (z = 0), looking up: no floor in view
    seg = PersonSegmenter({"robot": {"seed_box": [30, 0, 60, 4], "zone": [[0.0, 5.0], [-5.0, 5.0], [3.5, 5.5]]},
                           "background": {"min_blob_px": 20}, "points": {"workcell_box": None}},
                          INTR, mode="background", T_world_cam=up)
    seg.set_background(np.full((H, W), 3000, np.uint16))
    res = seg.segment(depth)
    assert (res.robot_mask > 0)[0:26, 50:56].all() and len(res.robot_points) > 100
    assert (res.mask > 0)[26:32, 22:38].all()  # the forearm stays the person's


def test_thesis_preset_switches_the_additions_off():
    t = DetectionConfig.thesis("kinect2_3")
    assert t.background.threshold_mm == 50.0 and t.robot.seed_box is not None
    assert t.colour.seed_zone is None and t.colour.split_depth_mm == 0 and t.growing.bridge_holes == 0
    assert t.growing.table_front_mm == 0 and t.robot.zone is None and t.background.reveal_mm == 0
    assert DetectionConfig.from_dict(t.to_dict()) == t
    seg = PersonSegmenter(DetectionConfig.thesis(), INTR)
    depth, colour = _scene()
    assert seg.segment(depth, colour).status == "ok"
