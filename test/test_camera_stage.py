"""The per-camera stage live and offline share (detection/camera_stage.py), the fused-set step
(set_fusion.py) and the input-restart rule (stamp_restart.py)."""

from __future__ import annotations

import numpy as np
import pytest

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.config import CameraConfig
from fivesix_tracking.detection.camera_stage import CameraStage
from fivesix_tracking.detection.config import DetectionError
from fivesix_tracking.fusion import CloudFusion
from fivesix_tracking.pipeline import DEPTH, INFO, DetectionPipeline, Event
from fivesix_tracking.set_assembler import CameraSet
from fivesix_tracking.set_fusion import SetFusion
from fivesix_tracking.stamp_restart import RESTART_NS, StampRestart

W, H = 16, 12
INTR = Intrinsics(fx=20.0, fy=21.0, cx=7.5, cy=5.5, width=W, height=H)
MS = 1_000_000


def camera(name: str, near: bool, mode: str = "colour") -> CameraConfig:
    return CameraConfig(name, name, (0.0, 0.0, 2.0), (1.0, 0.0, 0.0, 0.0), near, mode)


@pytest.mark.parametrize("name, near, threshold", [("custom_near", True, 100.0), ("custom_far", False, 50.0),
                                                   ("kinect2_1", False, 50.0), ("kinect2_3", True, 100.0)])
def test_the_table_near_flag_picks_the_background_threshold(name, near, threshold):
    """The camera table's ``near`` decides (not the camera's name), for the stage and so for the
    offline pipeline, as the segmenter node always did."""
    stage = CameraStage(camera(name, near, "background"))
    assert not stage.ready
    assert stage.set_info(INTR) and stage.ready
    assert stage.segmenter.config.background.threshold_mm == threshold
    assert not stage.set_info(INTR)  # the same camera_info: the segmenter is kept
    pipe = DetectionPipeline([camera(name, near, "background")])
    pipe.feed(Event(0, name, INFO, 0, INTR))
    assert pipe.cameras[name].segmenter.config.background.threshold_mm == threshold


def test_background_mode_makes_a_frame_of_each_depth_image():
    stage = CameraStage(camera("c", True, "background"))
    stage.set_info(INTR)
    assert stage.sync is None and stage.streams == ("depth",)
    depth = np.zeros((H, W), np.uint16)
    (f,) = stage.add("depth", 5, depth, "c_ir_optical_frame")
    assert (f.stamp_ns, f.frame_id, f.colour, f.points) == (5, "c_ir_optical_frame", None, None)
    assert f.depth is depth and f.segmenter is stage.segmenter
    assert stage.add("colour", 5, np.zeros((H, W, 3), np.uint8)) == []  # not synced in this mode
    assert stage.flush() == []


def test_colour_mode_pairs_depth_and_colour_and_flushes_at_the_end():
    stage = CameraStage(camera("c", True), queue_size=5, max_interval_ns=20 * MS)
    stage.set_info(INTR)
    assert stage.streams == ("depth", "colour")
    frames = []
    for k in range(3):
        t = k * 200 * MS
        frames += stage.add("depth", t, np.full((H, W), k, np.uint16), "f")
        frames += stage.add("colour", t + 3 * MS, np.full((H, W, 3), k, np.uint8))
    frames += stage.flush()
    assert [f.stamp_ns for f in frames] == [0, 200 * MS, 400 * MS]
    assert all(int(f.depth[0, 0]) == int(f.colour[0, 0, 0]) for f in frames)
    assert all(f.frame_id == "f" for f in frames)
    assert stage.add("points", 0, np.zeros((H, W, 3), np.float32)) == []  # not synced without use_points


def test_points_are_synced_when_asked_and_reset_forgets_the_waiting():
    stage = CameraStage(camera("c", True), use_points=True, max_interval_ns=20 * MS)
    stage.set_info(INTR)
    assert stage.streams == ("depth", "colour", "points")
    stage.add("depth", 0, np.zeros((H, W), np.uint16))
    stage.add("colour", 0, np.zeros((H, W, 3), np.uint8))
    stage.reset()
    stage.add("points", 0, np.zeros((H, W, 3), np.float32))
    assert stage.flush() == []  # the depth and colour went with the reset


def test_a_camera_info_the_segmenter_rejects_keeps_the_stage_as_it_was():
    stage = CameraStage(camera("c", True))
    with pytest.raises(DetectionError):
        stage.set_info(Intrinsics(fx=0.0, fy=21.0, cx=7.5, cy=5.5, width=W, height=H))
    assert not stage.ready and stage.intrinsics is None


def test_depth_before_camera_info_is_dropped_offline():
    pipe = DetectionPipeline([camera("c", True, "background")])
    assert pipe.feed(Event(0, "c", DEPTH, 0, np.zeros((H, W), np.uint16))) == []
    assert pipe.dropped["no_camera_info"] == 1


def test_set_fusion_orders_the_members_by_the_camera_table():
    T = np.eye(4)
    sf = SetFusion(CloudFusion({"a": T, "b": T}), ["a", "b"])
    s = CameraSet(0, {"b": (1, np.ones((2, 3), np.float32)), "a": (2, np.zeros((1, 3), np.float32)),
                      "x": (3, None)})
    members = sf.members(s)
    assert list(members) == ["a", "b"]
    fused, seconds = sf.fuse(members)
    assert seconds >= 0 and fused.n_merged == 3


def test_stamp_restart_tells_a_restart_from_a_late_message():
    r = StampRestart()
    assert r.went_back(None, 0) == 0
    assert r.went_back(10 * RESTART_NS, 9 * RESTART_NS) == 0  # exactly the bound: late, not a restart
    assert r.went_back(10 * RESTART_NS, 9 * RESTART_NS - 1) == RESTART_NS + 1
    assert r.check("depth", 10 * RESTART_NS) == 0
    assert r.check("colour", 10 * RESTART_NS) == 0
    assert r.check("depth", 10 * RESTART_NS - 5) == 0  # out of order, within a second
    assert r.check("depth", 2 * RESTART_NS) == 8 * RESTART_NS - 5
    assert r.last == {"depth": 2 * RESTART_NS}  # the other streams restart with it
    assert r.check("colour", 2 * RESTART_NS) == 0
    assert StampRestart.text(int(2.5e9)) == "stamps went back 2.5 s (the input restarted)"
