"""A camera that sends empty depth (issue 15): one segmenter process fed from here.

All-zero depth images (a covered, blinded or failing Kinect) are not "nobody there": the
segmenter publishes no person cloud for them (fusion then reports the camera missing instead of
fusing a blind camera as an empty one), counts them (``dropped_empty_depth``) with a warning,
and ``/diagnostics`` says ``depth empty`` at ERROR, never "segmenting at 5 Hz" OK; with depth
back, clouds come again and the status is OK. An organised cloud of NaN (``use_points``) is the
same, checked by the same function.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.qos import sensor_qos
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, Probe

from pathlib import Path

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

REPO = Path(__file__).resolve().parents[1]
PARAMS_FILE = REPO / "config" / "workcell.yaml"
CAM = "kinect2_1"
NAME = f"segmenter_{CAM}"
DEADLINE = 60.0
ERROR, OK = 2, 0


def level(st) -> int:
    return int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)


def mine(diag: list) -> list:
    return [st for arr in diag for st in arr.status if st.name == f"{NAME}: {CAM}"]


def test_all_zero_depth_is_reported_and_not_segmented(tmp_path):
    from fivesix_tracking.bag.writer import CameraTopics
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.workcell import Workcell

    f = {c.camera: c for c in next(iter(Workcell(sequence(1, 1, fps=5.0, n_frames=1)).frames(stop=1))).cameras}[CAM]
    t = CameraTopics.for_camera(CAM)
    with Probe() as probe:
        clouds = probe.subscribe(f"/{CAM}/person/points", PointCloud2)
        diag = probe.subscribe("/diagnostics", DiagnosticArray, depth=500)
        pubs = {k: probe.node.create_publisher(cls, topic, sensor_qos(5)) for k, cls, topic in (
            ("info", CameraInfo, t.camera_info), ("depth", Image, t.depth), ("colour", Image, t.color))}
        node = NodeProcess.module("fivesix_tracking.nodes.segmenter_node", [
            "--params-file", str(PARAMS_FILE), "-r", f"__node:={NAME}", "-p", f"camera:={CAM}",
            "-p", f"{NAME}:segmenter.diagnostics_period:=0.3", "-p", f"{NAME}:segmenter.log_throttle:=0.0"],
            tmp_path, NAME)

        def alive() -> None:
            if node.poll() is not None:
                pytest.fail(f"the segmenter exited with {node.poll()}:\n{node.stderr[-3000:]}")

        def send(depth: np.ndarray) -> int:
            stamp = time.time_ns()
            pubs["info"].publish(msgs.intrinsics_to_camera_info(f.intrinsics, stamp, f.frame_id))
            pubs["depth"].publish(msgs.array_to_image(depth, "16UC1", stamp, f.frame_id))
            pubs["colour"].publish(msgs.array_to_image(f.color, "bgr8", stamp + 20_000_000, f.frame_id))
            return stamp

        def feed_until(depth: np.ndarray, cond, what: str) -> list[int]:
            sent = []
            deadline = time.monotonic() + DEADLINE
            while not cond():
                assert time.monotonic() < deadline, f"{what}; stderr:\n{node.stderr[-3000:]}"
                alive()
                sent.append(send(depth))
                until = time.monotonic() + 0.2  # the camera's 5 Hz: pacing, not synchronisation
                while time.monotonic() < until:
                    probe.executor.spin_once(timeout_sec=0.05)
            return sent

        try:
            probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), DEADLINE,
                             "the segmenter to subscribe", also=alive)
            blank = np.zeros_like(f.depth)
            feed_until(blank, lambda: any(level(st) == ERROR for st in mine(diag)), "an ERROR for empty depth")
            n_blank_clouds = len(clouds)
            err = next(st for st in mine(diag) if level(st) == ERROR)
            values = msgs.diagnostic_values(err)
            n_diag = len(mine(diag))
            # depth back: clouds again, and OK
            feed_until(f.depth, lambda: len(clouds) > n_blank_clouds and any(
                level(st) == OK for st in mine(diag)[n_diag:]), "clouds and OK with depth back")
            assert node.poll() is None
        finally:
            code = node.interrupt()
    assert code == 0 and "Traceback" not in node.stderr, node.stderr
    assert n_blank_clouds == 0  # a blind camera publishes no (empty) person cloud
    assert err.message.startswith("depth empty: the last ") and "no depth (all zero or NaN)" in err.message, err.message
    assert int(values["dropped_empty_depth"]) >= 1 and float(values["valid_depth_share"]) == 0.0, values
    assert "segmenting at" not in err.message
    assert "dropped (empty_depth, 1 so far): /kinect2_1/sd/image_depth_rect: 0.0% of the pixels have depth" in node.stderr
