"""config/fivesix.rviz: an RViz2 config of the node graph's outputs, in the workcell frame.

Every topic it names is one our nodes publish, found in the node sources
(``create_publisher(<Type>, <topic>, ...)`` in ``fivesix_tracking/nodes/*_node.py``, topic
constants resolved in the module) or, for the camera streams the synthetic workcell and the
player publish under dynamic names, from the camera table of ``config/workcell.yaml``; the
display's type matches the message type and its reliability matches the publisher's QoS (a
reliable subscription never matches a best-effort camera stream). Installation with ``config/``
is checked by test/test_colcon_build.py.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest
import yaml

from fivesix_tracking.bag.writer import CameraTopics
from fivesix_tracking.config import load_cameras
from fivesix_tracking.nodes import markers
from fivesix_tracking.nodes.qos import is_sensor_topic

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

REPO = Path(__file__).resolve().parents[1]
RVIZ = REPO / "config" / "fivesix.rviz"
PARAMS = REPO / "config" / "workcell.yaml"
PUBLISHER = re.compile(r"create_publisher\(\s*(\w+)\s*,\s*(\"[^\"]+\"|[A-Z_][A-Z0-9_]*)\s*,")
#: the message type each RViz display subscribes to
DISPLAY_TYPES = {
    "rviz_default_plugins/PointCloud2": "PointCloud2",
    "rviz_default_plugins/MarkerArray": "MarkerArray",
    "rviz_default_plugins/PoseArray": "PoseArray",
}
#: DESIGN's camera streams (iai_kinect2 SD names), published by synthetic_workcell and player
CAMERA_STREAM_TYPES = {"depth": "Image", "color": "Image", "camera_info": "CameraInfo", "points": "PointCloud2"}


def published_topics() -> dict[str, set[str]]:
    """topic -> message type names, as the node sources create their publishers."""
    out: dict[str, set[str]] = {}
    for path in sorted((REPO / "fivesix_tracking" / "nodes").glob("*_node.py")):
        module = importlib.import_module(f"fivesix_tracking.nodes.{path.stem}")
        for type_name, ref in PUBLISHER.findall(path.read_text()):
            topic = ref.strip('"') if ref.startswith('"') else getattr(module, ref)
            out.setdefault(topic, set()).add(type_name)
    for cam in load_cameras(PARAMS):
        topics = CameraTopics.for_camera(cam.base_name)
        for field, type_name in CAMERA_STREAM_TYPES.items():
            out.setdefault(getattr(topics, field), set()).add(type_name)
    return out


def displays(items: list[dict]) -> list[dict]:
    """Every display, groups flattened."""
    out = []
    for d in items:
        out.append(d)
        out += displays(d.get("Displays", []))
    return out


@pytest.fixture(scope="module")
def config() -> dict:
    return yaml.safe_load(RVIZ.read_text())


def topic_of(display: dict) -> str | None:
    t = display.get("Topic")
    return t.get("Value") if isinstance(t, dict) else t


def test_fixed_frame_is_the_workcell_frame(config):
    params = yaml.safe_load(PARAMS.read_text())
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == "workcell"
    assert params["/**"]["ros__parameters"]["workcell_frame"] == "workcell"


def test_every_topic_is_published_by_our_nodes_with_that_type_and_qos(config):
    published = published_topics()
    assert {"/fivesix/person/points", "/fivesix/joints", "/fivesix/arm_cylinders",
            "/fivesix/arm_cylinders_predicted"} <= set(published)  # the parse found the tracker and fusion
    named = [d for d in displays(config["Visualization Manager"]["Displays"]) if topic_of(d)]
    assert named
    for d in named:
        topic = topic_of(d)
        assert topic in published, f"display {d['Name']!r}: no node publishes {topic}"
        assert DISPLAY_TYPES[d["Class"]] in published[topic], (d["Name"], topic, published[topic])
        want = "Best Effort" if is_sensor_topic(topic) else "Reliable"
        assert d["Topic"]["Reliability Policy"] == want, (d["Name"], topic)


def test_shows_the_graph_outputs_and_one_raw_camera_cloud_off(config):
    by_topic = {topic_of(d): d for d in displays(config["Visualization Manager"]["Displays"]) if topic_of(d)}
    for topic, cls in [("/fivesix/person/points", "PointCloud2"), ("/fivesix/arm_cylinders", "MarkerArray"),
                       ("/fivesix/arm_cylinders_predicted", "MarkerArray"), ("/fivesix/joints", "PoseArray")]:
        assert by_topic[topic]["Class"] == f"rviz_default_plugins/{cls}" and by_topic[topic]["Enabled"] is True
    raw = [t for t in by_topic if t.endswith("/sd/points")]
    assert raw == ["/kinect2_1/sd/points"] and by_topic[raw[0]]["Enabled"] is False
    # RViz's MarkerArray display has no alpha of its own: the predicted envelope is see-through
    # because the tracker colours it so
    assert markers.RGBA_PREDICTED[3] < markers.RGBA_CURRENT[3] < 1.0
