"""Segmentation that uses the previous frame (issue 14): a window around the last masks gives
the whole frame's result while the person stays inside it, and finds the person again when they
leave it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.detection import DetectionConfig, DetectionConfigError, PersonSegmenter
from fivesix_tracking.detection.config import RoiConfig
from fivesix_tracking.detection.roi import RoiTracker

H, W = 200, 260
INTR = Intrinsics(150.0, 150.0, W / 2, H / 2, W, H)
BLUE, PINK, GREEN, GREY = (200, 120, 50), (160, 115, 235), (80, 140, 50), (150, 150, 150)
PERIOD_NS = int(1e9 / 30)


def _scene(dx: int = 0, dy: int = 0, robot_x: int = 200):
    """A person (gown, head, a gloved hand) shifted by (dx, dy), a table, and a robot hanging
    from the top edge at column ``robot_x``."""
    depth = np.full((H, W), 3000, np.uint16)
    colour = np.zeros((H, W, 3), np.uint8)
    colour[6:194] = GREY  # the top and bottom rows carry no colour
    depth[150:194, 120:260] = 1520  # the table
    colour[150:194, 120:260] = GREEN
    y, x = 60 + dy, 60 + dx
    depth[y:y + 90, x:x + 40] = 1500  # body (gown)
    colour[y + 4:y + 86, x + 4:x + 36] = BLUE
    depth[y - 20:y, x + 12:x + 28] = 1450  # head: no colour seed, found by the grow
    colour[y - 20:y, x + 12:x + 28] = (120, 160, 210)
    depth[y + 30:y + 40, x + 40:x + 70] = 1480  # forearm
    colour[y + 30:y + 40, x + 40:x + 60] = BLUE
    depth[y + 28:y + 42, x + 70:x + 82] = 1460  # the gloved hand
    colour[y + 28:y + 42, x + 70:x + 82] = PINK
    depth[0:50, robot_x:robot_x + 8] = 1200  # the robot arm from the top edge
    return depth, colour


def _segmenters(**roi):
    cfg = DetectionConfig.from_dict({"robot": {"seed_box": [150, 0, 250, 4], "seed_depth_mm": [500, 2000]},
                                     "roi": roi})
    off = dataclasses.replace(cfg, roi=dataclasses.replace(cfg.roi, enabled=False))
    return PersonSegmenter(cfg, INTR), PersonSegmenter(off, INTR)


def _same(a, b) -> None:
    assert a.status == b.status
    np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_array_equal(a.robot_mask, b.robot_mask)
    np.testing.assert_array_equal(a.points_cam, b.points_cam)
    np.testing.assert_array_equal(a.robot_points, b.robot_points)


def test_window_result_equals_the_whole_frame_while_the_person_stays_inside():
    roi, full = _segmenters(pad_px=8, max_fraction=0.9)
    hows = []
    for i in range(12):
        depth, colour = _scene(dx=2 * i, dy=i % 3, robot_x=200 - i)
        a = roi.segment(depth, colour, stamp_ns=i * PERIOD_NS)
        b = full.segment(depth, colour, stamp_ns=i * PERIOD_NS)
        _same(a, b)
        assert a.status == "ok" and a.mask[100, 80 + 2 * i] and a.robot_mask[20, 203 - i]
        hows.append(a.info["roi"])
    assert hows[0] == "full" and hows[1:].count("window") >= 10, hows
    assert full.roi_counts == {"window": 0, "full": 12, "fallback": 0}


def test_a_person_leaving_the_window_is_found_again():
    roi, full = _segmenters(pad_px=8, max_fraction=0.9)
    for i in range(3):
        roi.segment(*_scene(dx=100, robot_x=244), stamp_ns=i * PERIOD_NS)
    assert roi.segment(*_scene(dx=100, robot_x=244), stamp_ns=3 * PERIOD_NS).info["roi"] == "window"
    # the person jumps 150 px left in one frame (faster than the window allows): the window
    # holds none of them, and the whole frame is segmented again
    depth, colour = _scene(dx=-50, dy=10, robot_x=244)
    a = roi.segment(depth, colour, stamp_ns=4 * PERIOD_NS)
    _same(a, full.segment(depth, colour))
    assert a.info["roi"] == "fallback" and a.status == "ok" and a.mask[110, 30] and not a.mask[110, 180]
    # and the next frame's window is around the new place
    b = roi.segment(depth, colour, stamp_ns=5 * PERIOD_NS)
    assert b.info["roi"] == "window"
    _same(b, a)
    # the person gone: no person, and the next frame is a full pass
    empty_d, empty_c = _scene(dx=0)
    empty_c[empty_c[..., 0] == BLUE[0]] = GREY
    empty_c[(empty_c == PINK).all(axis=2)] = GREY
    r = roi.segment(empty_d, empty_c, stamp_ns=6 * PERIOD_NS)
    assert r.status == "no_seeds" and r.info["roi"] == "fallback"
    assert roi.segment(*_scene(), stamp_ns=7 * PERIOD_NS).info["roi"] == "full"


def test_full_frame_passes_every_n_frames_and_after_gaps():
    roi, _ = _segmenters(pad_px=8, max_fraction=0.9, full_every=4)
    hows = [roi.segment(*_scene(), stamp_ns=i * PERIOD_NS).info["roi"] for i in range(9)]
    assert hows == ["full", "window", "window", "window", "full", "window", "window", "window", "full"]
    # a gap longer than max_dt_s, a stamp going back, no stamp (default_dt_s): handled
    assert roi.segment(*_scene(), stamp_ns=9 * PERIOD_NS).info["roi"] == "window"
    assert roi.segment(*_scene(), stamp_ns=9 * PERIOD_NS + int(2e9)).info["roi"] == "full"
    assert roi.segment(*_scene(), stamp_ns=0).info["roi"] == "full"
    assert roi.segment(*_scene()).info["roi"] in ("window", "full")
    roi.reset()
    assert roi.segment(*_scene(), stamp_ns=0).info["roi"] == "full"


def test_window_grows_with_the_frame_interval_and_nearness():
    t = RoiTracker(RoiConfig(pad_px=10), (424, 512), Intrinsics(365.0, 365.0, 256.0, 212.0))
    assert t.reach_px(1 / 30, 1.5) == int(np.ceil(365 * 2.5 / 30 / 1.5)) + 10
    assert t.reach_px(0.2, 1.5) > t.reach_px(1 / 30, 1.5) > t.reach_px(1 / 30, 3.0)
    assert t.reach_px(1 / 30, 0.0) == t.reach_px(1 / 30, RoiTracker.MIN_Z_M)  # no depth: the nearest
    assert t.window(0) is None  # nothing remembered yet


def test_disabled_and_background_mode_always_use_the_whole_frame():
    roi, full = _segmenters(enabled=False)
    for i in range(3):
        assert roi.segment(*_scene(), stamp_ns=i * PERIOD_NS).info.get("roi") is None
    bg = PersonSegmenter({"robot": {"seed_box": None}, "background": {"n_frames": 1, "min_blob_px": 20}}, INTR,
                         mode="background")
    bg.set_background(np.full((H, W), 3000, np.uint16))
    for i in range(3):
        r = bg.segment(_scene()[0], stamp_ns=i * PERIOD_NS)
        assert r.status == "ok" and bg.roi_counts["window"] == 0


@pytest.mark.parametrize("d, key", [({"roi": {"enabled": 1}}, "detection.roi.enabled"),
                                    ({"roi": {"full_every": 0}}, "detection.roi.full_every"),
                                    ({"roi": {"max_fraction": 0}}, "detection.roi.max_fraction"),
                                    ({"roi": {"size": 3}}, "detection.roi.size")])
def test_roi_config_errors_name_the_key(d, key):
    with pytest.raises(DetectionConfigError, match=key.replace(".", r"\.")):
        DetectionConfig.from_dict(d)


def test_rendered_frames_window_equals_whole_frame():
    """Eight rendered 30 Hz frames of the default data (mesh body, realism thesis): every
    camera's window result is the whole frame's, and most frames take the window."""
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.rig import perturbed_extrinsics
    from fivesix_tracking.synth.workcell import Workcell

    seq = sequence(1, 5, fps=30.0, n_frames=8)
    wc = Workcell(seq)
    ext = perturbed_extrinsics(wc.rig, seq.seed)
    segs = {}
    for c in wc.rig:
        on = DetectionConfig.for_camera(c.name, T_world_cam=ext[c.name])
        off = dataclasses.replace(on, roi=dataclasses.replace(on.roi, enabled=False))
        segs[c.name] = [PersonSegmenter(cfg, c.intrinsics, "colour", T_world_cam=ext[c.name], camera=c.name)
                        for cfg in (on, off)]
    windows = 0
    for f in wc.frames():
        for cam in f.cameras:
            if cam.depth_time is None:
                continue
            a, b = (s.segment(cam.depth, cam.color, stamp_ns=cam.depth_time.stamp_ns) for s in segs[cam.camera])
            _same(a, b)
            windows += a.info["roi"] == "window"
    assert windows >= 6  # the far cameras' (a near camera's window is most of its image: the whole frame)


def test_a_person_half_out_of_the_window_is_segmented_on_the_whole_frame():
    roi, full = _segmenters(pad_px=8, max_fraction=0.9)
    for i in range(3):
        assert roi.segment(*_scene(robot_x=244), stamp_ns=i * PERIOD_NS).status == "ok"
    # 30 px down in one frame: the window holds the person's upper part, whose mask runs into
    # its edge
    depth, colour = _scene(dy=30, robot_x=244)
    a = roi.segment(depth, colour, stamp_ns=3 * PERIOD_NS)
    assert a.info["roi"] == "fallback"
    _same(a, full.segment(depth, colour))
