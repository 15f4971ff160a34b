"""The params file checked once before any node starts (fivesix_tracking.params_check)."""

from pathlib import Path

import yaml

from fivesix_tracking.params_check import check_params_file

SHIPPED = Path(__file__).resolve().parents[1] / "config" / "workcell.yaml"


def _with(tmp_path, **tracker) -> Path:
    doc = yaml.safe_load(SHIPPED.read_text())
    doc["tracker"]["ros__parameters"].update(tracker)
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def test_the_shipped_file_is_clean():
    assert check_params_file(SHIPPED) == []


def test_values_that_defeat_the_envelope_are_named(tmp_path):
    got = check_params_file(_with(tmp_path, max_speed=0.0, envelope_body_margin=-0.02))
    text = "\n".join(got)
    assert "'max_speed' must be a positive number" in text and "envelope_body_margin" in text
    assert all(line.startswith(str(tmp_path)) for line in got)


def test_bad_fail_safe_and_tracker_values_are_named(tmp_path):
    got = "\n".join(check_params_file(_with(tmp_path, stale_after=5.0, max_latency=1.0, particles=0)))
    assert "stale_after" in got and "particles" in got


def test_broken_yaml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tracker: [unclosed\n")
    assert "is not valid YAML" in check_params_file(bad)[0]
    assert "No such file" in check_params_file(tmp_path / "none.yaml")[0]


def test_a_broken_camera_table_is_named(tmp_path):
    doc = yaml.safe_load(SHIPPED.read_text())
    doc["/**"]["ros__parameters"]["kinect2_1"]["segmentation"] = "colours"
    p = tmp_path / "cams.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert any("kinect2_1.segmentation" in line for line in check_params_file(p))


def test_a_bad_segmenter_transport_is_named(tmp_path):
    doc = yaml.safe_load(SHIPPED.read_text())
    doc["/**"]["ros__parameters"]["segmenter"]["transport"] = "jpeg"
    doc["segmenter_kinect2_2"]["ros__parameters"]["segmenter"]["transport"] = "compressed"  # fine
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert check_params_file(p) == [f"{p}: /**: parameter 'segmenter.transport': expected raw or compressed, "
                                    "got 'jpeg'"]
