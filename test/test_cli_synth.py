"""`fivesix synth` and `fivesix demo` as a user runs them: a real rendered bag, read back by
rosbags, by our reader and by rclpy's own deserialiser."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from fivesix_tracking.bag import open_bag
from fivesix_tracking.cli import main
from fivesix_tracking.pointcloud import organised_fields

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "s2_a3"
    assert main(["synth", "--subject", "2", "--action", "3", "--frames", "3", "--seed", "5", "--out", str(out)]) == 0
    return out


def test_topics_types_and_layout(bag: Path):
    expected = {"sd/image_depth_rect": (np.uint16, 1), "sd/image_color_rect": (np.uint8, 3),
                "labels": (np.uint8, 1), "groundtruth/kinect2_1/depth": (np.uint16, 1)}
    last_stamp: dict[str, int] = {}
    with Reader(bag / "bag") as r:
        seen = {c.topic for c in r.connections}
    assert len(seen) == 4 * 6 and all(t.startswith(("/kinect2_", "/groundtruth/kinect2_")) for t in seen)
    with open_bag(bag / "bag") as r:
        for rec in r.messages():
            stamp = rec.stamp_ns
            assert stamp >= last_stamp.get(rec.topic, 0), rec.topic
            last_stamp[rec.topic] = stamp
            for suffix, (dtype, ch) in expected.items():
                if rec.topic.endswith(suffix):
                    assert rec.payload.shape[:2] == (424, 512) and rec.payload.dtype == dtype
                    assert (rec.payload.shape + (1,))[2] == ch
            if rec.topic.endswith("sd/points"):
                assert rec.payload.shape == (424, 512, 3)


def test_rclpy_deserialises_the_rendered_bag(bag: Path, tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CameraInfo, Image, PointCloud2

    classes = {"sensor_msgs/msg/Image": Image, "sensor_msgs/msg/CameraInfo": CameraInfo,
               "sensor_msgs/msg/PointCloud2": PointCloud2}
    fields = organised_fields()
    n = 0
    with Reader(bag / "bag") as r:
        for conn, _, raw in r.messages():
            msg = deserialize_message(bytes(raw), classes[conn.msgtype])
            assert msg.header.frame_id == conn.topic.split("/")[-3 if "groundtruth" not in conn.topic else 2] + "_ir_optical_frame"
            if isinstance(msg, Image):
                assert (msg.width, msg.height) == (512, 424)
                assert msg.encoding in ("16UC1", "bgr8", "mono8")
                assert len(msg.data) == msg.step * msg.height
            elif isinstance(msg, PointCloud2):
                assert [f.name for f in msg.fields][:3] == ["x", "y", "z"]
                assert [f.offset for f in msg.fields] == [f.offset for f in fields.fields]
                assert msg.point_step == 32 and msg.row_step == 32 * 512 and not msg.is_dense
                assert len(msg.data) == 32 * 512 * 424
            else:
                assert msg.k[0] > 300 and msg.width == 512
            n += 1
    assert n > 50


def test_groundtruth_and_config(bag: Path):
    gt = (bag / "groundtruth.csv").read_text().splitlines()
    assert len(gt) == 1 + 3
    assert gt[0].startswith("t,chest_x,chest_y,chest_z,neck_x")
    assert gt[0].endswith("left_wrist_observed")
    doc = yaml.safe_load((bag / "workcell.yaml").read_text())
    params = doc["/**"]["ros__parameters"]
    assert params["cameras"] == ["kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"]
    q = np.array(params["kinect2_1"]["rotation"])
    assert abs(np.linalg.norm(q) - 1) < 1e-6


def test_rig_file_changes_the_cameras(tmp_path: Path):
    rig = tmp_path / "rig.yaml"
    rig.write_text(yaml.safe_dump({"cameras": [
        {"name": "kinect2_1", "serial": "196605135147", "position": [-0.3, -1.0, 2.2], "look_at": [0.2, 0, 1.1]},
        {"name": "kinect2_9", "serial": "307004735147", "position": [1.2, 0.0, 2.4], "look_at": [0.0, 0.0, 1.2],
         "intrinsics": {"fx": 300.0}},
    ]}))
    out = tmp_path / "rigged"
    assert main(["synth", "--subject", "1", "--action", "1", "--frames", "1", "--no-points", "--rig", str(rig),
                 "--out", str(out)]) == 0
    with open_bag(out / "bag") as r:
        names = {t.split("/")[1] for t in r.topics if not t.startswith("/groundtruth")}
        infos = [rec.payload for rec in r.messages() if rec.topic == "/kinect2_9/sd/camera_info"]
    assert names == {"kinect2_1", "kinect2_9"}
    assert infos and infos[0].fx == 300.0


def test_bad_requests_exit_2_with_a_message(tmp_path: Path, capsys):
    assert main(["synth", "--subject", "1", "--out", str(tmp_path / "x")]) == 2
    assert "--action" in capsys.readouterr().err
    bad_rig = tmp_path / "bad.yaml"
    bad_rig.write_text("cameras: [{name: a, position: [1, 2]}]")
    assert main(["synth", "--subject", "1", "--action", "1", "--rig", str(bad_rig), "--out", str(tmp_path / "y")]) == 2
    assert "position" in capsys.readouterr().err
    assert main(["synth", "--motion", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "z")]) == 2
    assert "missing.csv" in capsys.readouterr().err


def test_demo_renders_detects_tracks_and_draws(tmp_path: Path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--offline", "--out", str(out), "--frames", "8"]) == 0
    text = capsys.readouterr().out
    assert "accuracy@10cm" in text and "fused clouds" in text
    for name in ("preview.png", "eval_frame.png", "eval_curve.png", "groundtruth.csv", "workcell.yaml"):
        assert (out / name).stat().st_size > 0
