"""A rig of config/rigs/ in the live node graph (issue 11): ``fivesix launch --synthetic`` with the
rig's params file, unchanged, renders that rig, segments each of its cameras and fuses them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2

from fivesix_tracking.nodes import msgs
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import DOMAIN_ID, NodeProcess, Probe, graph_env

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")
REPO = Path(__file__).resolve().parents[1]


def test_three_camera_rig_params_file_runs_the_graph(tmp_path):
    params = REPO / "config" / "rigs" / "three_cameras.workcell.yaml"
    cmd = [sys.executable, "-m", "fivesix_tracking.cli", "launch", "--synthetic", "--params-file", str(params),
           "--domain", str(DOMAIN_ID)]
    env = graph_env(tmp_path / "ros_log")
    del env["ROS_DOMAIN_ID"]  # the launcher sets it from --domain
    with Probe() as probe:
        fused = probe.subscribe("/fivesix/person/points", PointCloud2)
        per_cam = {c: probe.subscribe(f"/{c}/person/points", PointCloud2) for c in ("kinect2_5", "kinect2_6", "kinect2_7")}
        launcher = NodeProcess(cmd, tmp_path, "launch", env)
        try:
            probe.spin_until(
                lambda: all(per_cam.values()) and any(m.width > 1000 for m in fused), timeout=300.0,
                what="person clouds of the three cameras and a fused cloud",
                also=lambda: launcher.poll() is None or pytest.fail(f"launcher exited:\n{launcher.stderr}"))
            code = launcher.interrupt()
        finally:
            launcher.close()
    err = launcher.stderr
    assert code == 0, err[-3000:]
    assert "Traceback" not in err
    m = next(m for m in fused if m.width > 1000)
    assert m.header.frame_id == "workcell"
    pts = np.asarray(msgs.cloud_to_xyz(m)).reshape(-1, 3)  # on the person at the station
    assert np.nanmedian(pts[:, 2]) > 0.6 and abs(np.nanmedian(pts[:, 0])) < 0.6
