"""`fivesix synth|eval --dataset motions`, `--clips`, `--rig` (issue 11): few frames each."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fivesix_tracking.cli import main
from fivesix_tracking.synth.motion_csv import read_motion_csv
from fivesix_tracking.synth.output import read_truth_yaml
from fivesix_tracking.synth.procedural import clip_specs

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")
ROOT = Path(__file__).resolve().parents[1]
RIG3 = str(ROOT / "config" / "rigs" / "three_cameras.yaml")


def test_synth_motions_writes_clips_with_truth_and_csv(tmp_path):
    out = tmp_path / "motions"
    assert main(["synth", "--dataset", "motions", "--clips", "2", "--frames", "2", "--no-points", "--out", str(out)]) == 0
    name = clip_specs()[1].name
    d = out / name
    assert (d / "bag").is_dir() and (d / "workcell.yaml").exists()
    assert sorted(read_truth_yaml(d / "truth.yaml")) == ["kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"]
    assert read_motion_csv(d / "motion.csv").duration > 5.0
    assert len((d / "groundtruth.csv").read_text().splitlines()) == 1 + 2


def test_eval_motions_scores_per_category_and_clip(capsys):
    assert main(["eval", "--dataset", "motions", "--clips", "12", "--frames", "8", "--profile", "default", "--json",
                 "--cache", ""]) == 0
    r = json.loads(capsys.readouterr().out)
    spec = clip_specs()[11]
    assert list(r["per_category"]) == [spec.category]
    assert list(r["per_sequence"]) == [spec.name]
    assert r["frames"] > 0 and r["accuracy_10cm"] is not None


def test_eval_detection_with_a_rig(capsys):
    assert main(["eval", "--dataset", "motions", "--clips", "1", "--frames", "3", "--rig", RIG3,
                 "--stage", "detection", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert set(r["cameras"]) == {"kinect2_5", "kinect2_6", "kinect2_7"}
    assert list(r["per_category"]) == [clip_specs()[0].category]
    assert r["fused_within_3cm"] > 0.9


def test_bad_requests_exit_2(tmp_path, capsys):
    assert main(["eval", "--dataset", "nope"]) == 2
    assert "motions" in capsys.readouterr().err
    assert main(["eval", "--dataset", "motions", "--rig", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    assert main(["eval", str(tmp_path), "--rig", RIG3]) == 2
    assert "--rig" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["synth", "--dataset", "motions", "--clips", "99", "--out", str(tmp_path / "x")])
    assert "clip" in capsys.readouterr().err
    assert main(["synth", "--dataset", "other", "--out", str(tmp_path / "y")]) == 2
    assert "unknown dataset" in capsys.readouterr().err
