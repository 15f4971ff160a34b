"""The synthetic workcell end to end: determinism, labels, observed flags, calibration, output."""

import csv
import os

import numpy as np
import pytest
import yaml

from fivesix_tracking.config import load_cameras
from fivesix_tracking.joints import JOINT_NAMES
from fivesix_tracking.synth import labels as L
from fivesix_tracking.synth.dataset import DatasetError, dataset, sequence
from fivesix_tracking.synth.output import GT_COLUMNS, read_groundtruth, write_sequence
from fivesix_tracking.synth.rig import perturbed_extrinsics
from fivesix_tracking.synth.workcell import Workcell
from fivesix_tracking.transforms import invert


@pytest.fixture(scope="module")
def frames_a1():
    return list(Workcell(sequence(1, 1, n_frames=3)).frames())


def test_frames_are_deterministic_and_independent_of_start(frames_a1):
    again = list(Workcell(sequence(1, 1, n_frames=3)).frames(start=2))
    assert len(again) == 1
    a, b = frames_a1[2], again[0]
    for ca, cb in zip(a.cameras, b.cameras):
        np.testing.assert_array_equal(ca.depth, cb.depth)
        np.testing.assert_array_equal(ca.color, cb.color)
        assert ca.depth_time == cb.depth_time
    other = next(Workcell(sequence(1, 1, n_frames=3, seed=99)).frames())
    assert not np.array_equal(other.cameras[0].depth, frames_a1[0].cameras[0].depth)


def test_every_camera_sees_the_person_and_the_scene(frames_a1):
    f = frames_a1[0]
    assert len(f.cameras) == 4
    for cam in f.cameras:
        person = L.is_person(cam.labels) & (cam.depth > 0)
        assert person.sum() > 1500, cam.camera  # thousands of person pixels even in far cameras
        present = set(np.unique(cam.labels))
        assert {L.TABLE, L.FLOOR}.issubset(present)
        assert cam.depth.shape == (424, 512) and cam.depth.dtype == np.uint16
        assert cam.color.shape == (424, 512, 3) and cam.color.dtype == np.uint8
    assert f.observed[[4, 5, 7, 8]].all()


def test_near_cameras_are_nearer():
    wc = Workcell(sequence(1, 1, n_frames=1))
    chest = wc.joints_at(0.0)[0]
    dist = {c.name: np.linalg.norm(c.T_world_cam[:3, 3] - chest) for c in wc.rig}
    assert 1.0 < dist["kinect2_1"] < 1.6 and 1.0 < dist["kinect2_2"] < 1.6
    assert 2.1 < dist["kinect2_3"] < 2.8 and 2.1 < dist["kinect2_4"] < 2.8


def test_gown_and_gloves_are_blue_and_pink(frames_a1):
    import cv2

    cam = frames_a1[0].cameras[0]
    hsv = cv2.cvtColor(cam.color, cv2.COLOR_BGR2HSV)
    torso = (cam.labels == L.TORSO) & (cam.color.sum(axis=2) > 0)
    hand = np.isin(cam.labels, (L.R_HAND, L.L_HAND)) & (cam.color.sum(axis=2) > 0)
    assert 95 < np.median(hsv[..., 0][torso]) < 125  # blue (OpenCV hue 0-180)
    h = np.median(hsv[..., 0][hand])
    assert h > 140 or h < 10  # pink/magenta


def test_street_clothes_have_no_gown():
    seq = sequence(2, 6, n_frames=1)
    assert seq.street_clothes
    wc = Workcell(seq)
    assert not wc.clothing.gown


def test_extrinsics_perturbation_is_about_5mm_and_a_third_of_a_degree():
    wc = Workcell(sequence(1, 1, n_frames=1))
    ext = perturbed_extrinsics(wc.rig, seed=3)
    dt, da = [], []
    for cam in wc.rig:
        D = invert(cam.T_world_cam) @ ext[cam.name]
        dt.append(np.linalg.norm(ext[cam.name][:3, 3] - cam.T_world_cam[:3, 3]))
        da.append(np.degrees(np.arccos(np.clip((np.trace(D[:3, :3]) - 1) / 2, -1, 1))))
    assert 0.0005 < np.mean(dt) < 0.012
    assert 0.15 < np.mean(da) < 0.45


def test_dataset_has_the_thesis_frame_counts():
    seqs = dataset()
    assert len(seqs) == 30
    assert sum(s.n_frames for s in seqs) == 2398
    assert sum(s.n_frames for s in dataset(fps=30.0, subjects=[1], actions=[1])) == 118 * 6


def test_bad_sequence_requests_fail_clearly():
    with pytest.raises(DatasetError, match="unknown action"):
        sequence(1, 9)
    with pytest.raises(DatasetError, match="subject"):
        sequence(7, 1)
    with pytest.raises(DatasetError):
        sequence(1, None)


def test_write_sequence(tmp_path):
    wc = Workcell(sequence(3, 4, n_frames=2))
    s = write_sequence(wc, tmp_path / "seq", points=False)
    assert s["frames"] == 2
    t, j, obs = read_groundtruth(tmp_path / "seq" / "groundtruth.csv")
    assert j.shape == (2, 9, 3) and obs.shape == (2, 9) and np.all(np.diff(t) > 0.15)
    with open(tmp_path / "seq" / "groundtruth.csv") as fh:
        assert next(csv.reader(fh)) == GT_COLUMNS
    cams = load_cameras(tmp_path / "seq" / "workcell.yaml")
    assert [c.name for c in cams] == ["kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"]
    assert all(c.segmentation == "colour" for c in cams)
    body = yaml.safe_load((tmp_path / "seq" / "body.yaml").read_text())
    assert set(body["joints"]) == {"chest", "neck", "head", "right_shoulder", "left_shoulder"}
    assert len(JOINT_NAMES) == 9


def test_observed_flags_need_enough_limb_pixels_with_depth():
    from fivesix_tracking.camera import Intrinsics
    from fivesix_tracking.frames import CameraFrame, StreamTime
    from fivesix_tracking.synth.workcell import OBSERVED_MIN_PIXELS, observed_flags

    intr = Intrinsics(365.0, 365.0, 256.0, 212.0)
    lab = np.zeros((424, 512), np.uint8)
    lab[:100, :100] = L.TORSO
    lab[200:210, 0:10] = L.R_FOREARM  # 100 px of right forearm ...
    depth = np.full((424, 512), 1500, np.uint16)
    depth[205:210, 0:10] = 0  # ... of which 50 have depth
    t = StreamTime(1, 2)
    f = CameraFrame("kinect2_1", intr, depth, np.zeros((424, 512, 3), np.uint8), lab, t, t, t)
    obs = observed_flags([f], min_pixels=60)
    assert obs[0] and not obs[5] and not obs[4]  # chest seen; wrist has 50 < 60 valid pixels
    assert observed_flags([f], min_pixels=40)[5]
    dropped = CameraFrame("kinect2_1", intr, depth, f.color, lab, None, t, t)
    assert not observed_flags([dropped]).any()  # a dropped depth frame shows nothing
    assert OBSERVED_MIN_PIXELS > 0


def test_motion_csv_drives_the_body_with_its_bone_lengths(tmp_path):
    from fivesix_tracking.cli import main
    from fivesix_tracking.synth.actions import action_motion
    from fivesix_tracking.synth.motion_csv import write_motion_csv
    from fivesix_tracking.synth.subjects import make_subject

    long_arms = make_subject(200, 1.80, upper_arm=0.36, forearm=0.27)
    m = action_motion(long_arms, 1, n_frames=10)
    t = np.linspace(0, m.duration, 21)
    write_motion_csv(tmp_path / "m.csv", t, m.joints(t))
    seq = sequence(motion_csv=tmp_path / "m.csv")
    assert seq.subject.upper_arm == pytest.approx(0.36, abs=1e-4)
    assert seq.subject.forearm == pytest.approx(0.27, abs=1e-4)
    assert seq.n_frames == int(m.duration * 5) + 1
    out = tmp_path / "out"
    assert main(["synth", "--motion", str(tmp_path / "m.csv"), "--frames", "2", "--no-points", "--out", str(out)]) == 0
    _, j, _ = read_groundtruth(out / "groundtruth.csv")
    # the ground truth follows the file (interpolated at the frames' capture times)
    np.testing.assert_allclose(j[0], m.joints(0.0), atol=0.03)


def test_dataset_command_writes_one_directory_per_sequence(tmp_path):
    from fivesix_tracking.cli import main

    out = tmp_path / "5six"
    assert main(["synth", "--dataset", "5six", "--subjects", "2", "--actions", "5-6", "--frames", "1",
                 "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["s2_a5", "s2_a6"]
    from fivesix_tracking.bag import topics

    names = topics(out / "s2_a5" / "bag")
    assert "/kinect2_1/sd/image_depth_rect" in names
    assert not any(t.endswith("sd/points") for t in names)  # a dataset leaves the clouds out
    cams = load_cameras(out / "s2_a6" / "workcell.yaml")
    assert all(c.segmentation == "background" for c in cams)
