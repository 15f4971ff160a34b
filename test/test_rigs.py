"""The rigs of config/rigs/ and their params files, truth.yaml, and detection scored with the
rendering extrinsics (issue 11)."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from fivesix_tracking.config import load_cameras, load_params
from fivesix_tracking.evaluation import FusedCache, detection_scores_bag, summarise_detection
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.output import read_truth_yaml, write_sequence
from fivesix_tracking.synth.rig import default_rig, load_rig, rig_params_text
from fivesix_tracking.synth.workcell import Workcell
from fivesix_tracking.transforms import invert

ROOT = Path(__file__).resolve().parents[1]
RIGS = sorted((ROOT / "config" / "rigs").glob("*.yaml"))
RIG_FILES = [p for p in RIGS if not p.name.endswith(".workcell.yaml")]


def test_at_least_two_rigs_one_with_three_cameras():
    assert len(RIG_FILES) >= 2
    sizes = {p.stem: len(load_rig(p)) for p in RIG_FILES}
    assert 3 in sizes.values()
    default_z = {round(float(c.T_world_cam[2, 3]), 2) for c in default_rig()}
    other = [p for p in RIG_FILES if len(load_rig(p)) != 3]
    assert any({round(float(c.T_world_cam[2, 3]), 2) for c in load_rig(p)} - default_z for p in other)


@pytest.mark.parametrize("rig_file", RIG_FILES, ids=lambda p: p.stem)
def test_params_file_matches_rig(rig_file):
    rig = load_rig(rig_file)
    params = rig_file.with_name(rig_file.stem + ".workcell.yaml")
    cams = load_cameras(params)  # the config loader the nodes use
    assert [c.name for c in cams] == [c.name for c in rig]
    for c, r in zip(cams, rig):
        assert c.near == r.near
        d = invert(r.T_world_cam) @ c.T_world_cam
        assert np.linalg.norm(d[:3, 3]) < 0.015  # calibrated: about 5 mm off the truth
        assert np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1))) < 0.6
    p = load_params(params)
    assert p["cameras"] == [c.name for c in rig]
    doc = yaml.safe_load(params.read_text())
    assert doc["synthetic_workcell"]["ros__parameters"]["rig"] == f"config/rigs/{rig_file.name}"
    for c in rig:
        assert f"segmenter_{c.name}" in doc
    # the params file is what rig_params_text makes of the shipped one (regenerated, not edited)
    text = rig_params_text(rig, f"config/rigs/{rig_file.name}", (ROOT / "config" / "workcell.yaml").read_text())
    assert yaml.safe_load(text)["/**"] == doc["/**"]


def test_rig_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert len(load_rig("config/rigs/three_cameras.yaml")) == 3


def test_cache_key_depends_on_rig():
    seq = sequence(1, 1, n_frames=2)
    c = FusedCache("/nonexistent")
    k0 = c.key(seq, None, None)
    assert c.key(seq, None, None, rig=load_rig(RIG_FILES[0])) != k0
    assert c.key(seq, None, None, rig=None) == k0


@pytest.fixture(scope="module")
def three_camera_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("rig3") / "s1_a1"
    rig = load_rig(ROOT / "config" / "rigs" / "three_cameras.yaml")
    write_sequence(Workcell(sequence(1, 1, n_frames=3), rig), out, points=False)
    return out, rig


def test_truth_yaml_written(three_camera_dir):
    out, rig = three_camera_dir
    truth = read_truth_yaml(out / "truth.yaml")
    assert sorted(truth) == sorted(c.name for c in rig)
    for c in rig:
        np.testing.assert_allclose(truth[c.name], c.T_world_cam, atol=1e-8)
    # the synthetic sequence's workcell.yaml is the rig's params file's camera table (seed 11)
    shipped = {c.name: c for c in load_cameras(ROOT / "config" / "rigs" / "three_cameras.workcell.yaml")}
    for c in load_cameras(out / "workcell.yaml"):
        np.testing.assert_allclose(c.T_world_cam, shipped[c.name].T_world_cam, atol=1e-6)


def test_three_camera_fused_cloud_on_the_body_scored_with_truth(three_camera_dir, tmp_path):
    out, _ = three_camera_dir
    rows = detection_scores_bag(out)
    s = summarise_detection(rows)
    assert s["frames"] >= 2
    assert s["fused_within_3cm"] >= 0.95  # the fused cloud of three cameras lies on the body
    assert set(s["cameras"]) == {"kinect2_5", "kinect2_6", "kinect2_7"}
    # truth.yaml is what scores it: poses 30 cm off make the same clouds miss the body
    doc = yaml.safe_load((out / "truth.yaml").read_text())
    moved = tmp_path / "moved"
    moved.mkdir()
    for f in ("workcell.yaml", "groundtruth.csv"):
        (moved / f).write_bytes((out / f).read_bytes())
    (moved / "bag").symlink_to(out / "bag")
    for e in doc["rendering_extrinsics"].values():
        e["translation"][2] += 0.30
    (moved / "truth.yaml").write_text(yaml.safe_dump(doc))
    assert summarise_detection(detection_scores_bag(moved))["fused_within_3cm"] < 0.5 * s["fused_within_3cm"]
    # without truth.yaml: the calibrated poses, with a warning
    (moved / "truth.yaml").unlink()
    said = []
    detection_scores_bag(moved, warn=said.append)
    assert said and "truth.yaml" in said[0]


def test_per_camera_detection_values_from_geometry():
    from fivesix_tracking.detection.config import (DEFAULT_ROBOT_SEED_BOXES, DetectionConfig, derived_robot_seed,
                                                   is_near)
    from fivesix_tracking.detection.segmenter import PersonSegmenter

    rig = {c.name: c for c in default_rig()}
    for name, c in rig.items():  # near / far from the distance to the station, as the default rig has it
        assert is_near(c.T_world_cam) == c.near
        assert DetectionConfig.for_camera(name, T_world_cam=c.T_world_cam) == DetectionConfig.for_camera(name)
    for p in RIG_FILES:
        for c in load_rig(p):
            assert is_near(c.T_world_cam) == c.near, (p.stem, c.name)
    # the robot's base projected: where the tuned pixel window of a far camera is
    box, depth = derived_robot_seed(rig["kinect2_3"].T_world_cam, rig["kinect2_3"].intrinsics)
    tuned = DEFAULT_ROBOT_SEED_BOXES["kinect2_3"]
    assert box[0] <= tuned[0] < tuned[2] <= box[2] and box[1] <= tuned[1] and 500 < depth[0] < depth[1] < 2100
    assert derived_robot_seed(rig["kinect2_1"].T_world_cam, rig["kinect2_1"].intrinsics) is None  # base above view
    # a default name away from its default pose gets no pixel window, but the derived one
    moved = rig["kinect2_4"].T_world_cam.copy()
    moved[:3, 3] = rig["kinect2_3"].T_world_cam[:3, 3]
    moved[:3, :3] = rig["kinect2_3"].T_world_cam[:3, :3]
    assert DetectionConfig.for_camera("kinect2_4", T_world_cam=moved).robot.seed_box is None
    seg = PersonSegmenter(None, rig["kinect2_3"].intrinsics, T_world_cam=moved, camera="kinect2_4")
    assert seg.config.robot.seed_box == box
    off = PersonSegmenter({"robot": {"base_m": None}}, rig["kinect2_3"].intrinsics, T_world_cam=moved, camera="kinect2_4")
    assert off.config.robot.seed_box is None
