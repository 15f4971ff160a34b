"""A bag in image_transport's compressed layout (``fivesix synth --compressed``) read by the offline
pipeline: the layout found from the bag's topics, depth identical to the raw bag's (compressedDepth
PNG is lossless), colour within JPEG's loss, and so the same detection within what that loss can
change: the same fused sets, each camera's mask nearly the same, the detection scores of
``fivesix eval --stage detection`` nearly equal. (The tracker is not compared: the seed profile's
particle filter follows any change of its input cloud into another sample path.)

Both bags are rendered from the same seeded sequence (the renderer is deterministic), one raw
with :func:`write_sequence`, one through the command line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fivesix_tracking.bag import open_bag
from fivesix_tracking.bag.layout import COLOUR, DEPTH, camera_streams
from fivesix_tracking.cli import main as cli_main

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

FRAMES = 6


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.output import write_sequence
    from fivesix_tracking.synth.workcell import Workcell

    root = tmp_path_factory.mktemp("compressed_bag")
    write_sequence(Workcell(sequence(1, 1, fps=5.0, n_frames=FRAMES)), root / "raw", points=False)
    assert cli_main(["synth", "--subject", "1", "--action", "1", "--frames", str(FRAMES), "--no-points",
                     "--compressed", "--out", str(root / "compressed")]) == 0
    return {"raw": root / "raw", "compressed": root / "compressed"}


def images(seq_dir: Path) -> dict[tuple[str, str, int], np.ndarray]:
    """(camera, stream, stamp) -> the decoded depth / colour of a sequence's bag."""
    out = {}
    with open_bag(seq_dir / "bag") as r:
        streams = {t: c for t, c in camera_streams(r.topics).items() if c.stream in (DEPTH, COLOUR)}
        for rec in r.messages(sorted(streams)):
            out[(streams[rec.topic].camera, streams[rec.topic].stream, rec.stamp_ns)] = rec.payload
    return out


def test_the_layout_and_sizes(bags):
    from fivesix_tracking.bag import topics

    t = topics(bags["compressed"] / "bag")
    raw = topics(bags["raw"] / "bag")
    for k in (1, 2, 3, 4):
        base = f"/kinect2_{k}/sd/"
        # the same frames (about 2% of each stream dropped, as a Kinect's are), other types
        assert t[base + "image_depth_rect/compressedDepth"] == ("sensor_msgs/msg/CompressedImage",
                                                                raw[base + "image_depth_rect"][1])
        assert t[base + "image_color_rect/compressed"] == ("sensor_msgs/msg/CompressedImage",
                                                           raw[base + "image_color_rect"][1])
        assert t[base + "camera_info"] == raw[base + "camera_info"]
        assert base + "image_depth_rect" not in t and base + "points" not in t
    assert {n.replace("/compressedDepth", "").replace("/compressed", "") for n in t} == set(raw)


def test_depth_identical_colour_within_jpeg_loss(bags):
    raw, comp = images(bags["raw"]), images(bags["compressed"])
    assert set(raw) == set(comp) and len(raw) >= 4 * 2 * (FRAMES - 1)
    worst = 0.0
    for key, a in raw.items():
        b = comp[key]
        assert a.shape == b.shape and a.dtype == b.dtype, key
        if key[1] == DEPTH:
            np.testing.assert_array_equal(b, a, err_msg=str(key))
        else:
            worst = max(worst, float(np.abs(a.astype(int) - b).mean()))
    assert 0.0 < worst < 3.0  # JPEG at quality 90: lossy, by a few grey levels


def detect(seq_dir: Path):
    from fivesix_tracking.config import load_cameras
    from fivesix_tracking.pipeline import DetectionPipeline, events_from_bag

    pipe = DetectionPipeline(load_cameras(seq_dir / "workcell.yaml"), fps=5.0, keep_segmentation=True)
    sets = []
    for ev in events_from_bag(seq_dir / "bag"):
        sets += pipe.feed(ev)
    return sets + pipe.flush()


def test_same_detection_within_jpeg_loss(bags):
    """Measured on 25 frames of this sequence: mask IoU raw vs compressed 0.995-1.0 per camera
    and frame, fused point counts within 0.3%. The bounds leave room, not doubt."""
    raw, comp = detect(bags["raw"]), detect(bags["compressed"])
    assert len(raw) >= FRAMES - 1
    assert [(s.stamp_ns, s.cameras) for s in comp] == [(s.stamp_ns, s.cameras) for s in raw]
    for a, b in zip(raw, comp):
        for cam in a.cameras:
            m1, m2 = a.per_camera[cam].mask > 0, b.per_camera[cam].mask > 0
            assert m1.sum() > 500, (cam, a.stamp_ns)  # the clinician is in view
            iou = (m1 & m2).sum() / (m1 | m2).sum()
            assert iou >= 0.98, (cam, a.stamp_ns, iou)
        assert abs(len(b.points) - len(a.points)) <= 0.02 * len(a.points), a.stamp_ns


def test_fivesix_eval_detection_scores_agree(bags, capsys):
    import json

    scores = {}
    for name, d in bags.items():
        assert cli_main(["eval", str(d), "--stage", "detection", "--json"]) == 0
        scores[name] = json.loads(capsys.readouterr().out)
    raw, comp = scores["raw"], scores["compressed"]
    assert comp["frames"] == raw["frames"] > 0
    assert abs(comp["fused_within_3cm"] - raw["fused_within_3cm"]) <= 0.005
    assert abs(comp["arm_surface_coverage"] - raw["arm_surface_coverage"]) <= 0.01
    for cam, v in raw["cameras"].items():
        for k in ("iou", "precision", "recall"):
            assert abs(comp["cameras"][cam][k] - v[k]) <= 0.01, (cam, k)


def test_launch_plans_read_the_layout_from_the_bag(bags):
    """``fivesix launch --bag`` and ``workcell.launch.py source:=bag`` (one plan, graph_plan):
    each segmenter takes the bag's transport; an explicit transport the bag does not hold is a
    clear error before any node starts."""
    from fivesix_tracking.launcher import LaunchError, graph_plan

    def transports(gp):
        return {i.name: dict(i.params).get("segmenter.transport") for i in gp.instances
                if i.spec.name == "segmenter"}

    cams = [f"segmenter_kinect2_{k}" for k in (1, 2, 3, 4)]
    assert transports(graph_plan("bag", bag=bags["compressed"], base_env={})) == dict.fromkeys(cams, "compressed")
    assert transports(graph_plan("bag", bag=bags["raw"], base_env={})) == dict.fromkeys(cams, "raw")
    assert transports(graph_plan("bag", bag=bags["compressed"], base_env={}, transport="compressed")) == \
        dict.fromkeys(cams, "compressed")
    seg = next(i for i in graph_plan("bag", bag=bags["compressed"], base_env={}).instances
               if i.name == "segmenter_kinect2_2")
    assert "segmenter_kinect2_2:segmenter.transport:='compressed'" in seg.ros_args(None)
    with pytest.raises(LaunchError, match=r"transport raw: the bag .* holds kinect2_1's images compressed"):
        graph_plan("bag", bag=bags["compressed"], base_env={}, transport="raw")
    with pytest.raises(LaunchError, match=r"unknown transport 'jpeg' \(one of auto, raw, compressed\)"):
        graph_plan("bag", bag=bags["compressed"], base_env={}, transport="jpeg")
    with pytest.raises(LaunchError, match="the synthetic workcell publishes raw images"):
        graph_plan("synthetic", base_env={}, transport="compressed")
    # live: the params file decides unless asked
    assert set(transports(graph_plan("live", base_env={})).values()) == {None}
    assert set(transports(graph_plan("live", base_env={}, transport="compressed")).values()) == {"compressed"}
