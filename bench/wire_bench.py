"""The message path per message, rclpy objects against raw CDR (issue 14). Prints JSON.

    .venv/bin/python bench/wire_bench.py [--repeat 200]

Per message kind of the graph's hot path, the CPU time (``time.thread_time``, so robust to the
machine's other load) of what a node does with it on each path:

* in: rclpy's ``deserialize_message`` (what a typed subscription does before the callback) and
  the ``msgs`` conversion, against ``wire.parse_*`` of the raw bytes and the same conversion
  (a depth image 512x424 16UC1, a colour image bgr8, a camera_info, a person cloud of 3000
  points, a fused cloud of 12000);
* out: building the rclpy message and ``serialize_message`` (what ``publish(msg)`` does), against
  building the bytes (the person cloud, the mask mono8, the joints, one marker array).

Each figure is the median over ``--repeat`` runs, in microseconds, with the ratio rclpy / raw.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STAMP = 1_767_225_600_123_456_789


def _median_us(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.thread_time_ns()
        fn()
        times.append(time.thread_time_ns() - t0)
    return round(float(np.median(times)) / 1000.0, 1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=200)
    a = ap.parse_args(argv)
    from geometry_msgs.msg import PoseArray  # noqa: F401
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import CameraInfo, Image, PointCloud2

    from fivesix_tracking import wire
    from fivesix_tracking.camera import Intrinsics
    from fivesix_tracking.nodes import msgs, raw
    from fivesix_tracking.nodes.envelope_markers import EnvelopeMarkers
    from fivesix_tracking.nodes.markers import result_markers
    from fivesix_tracking.tracker.envelope import Capsule
    from fivesix_tracking.tracker.shapes import Box, Cylinder

    rng = np.random.default_rng(0)
    depth = rng.integers(500, 4500, (424, 512)).astype(np.uint16)
    colour = rng.integers(0, 256, (424, 512, 3), dtype=np.uint8)
    intr = Intrinsics(fx=365.0, fy=365.0, cx=256.0, cy=212.0, width=512, height=424)
    person = rng.normal(size=(3000, 3)).astype(np.float32)
    fused = rng.normal(size=(12000, 3)).astype(np.float32)
    mask = (rng.random((424, 512)) < 0.1).astype(np.uint8) * 255
    joints = rng.normal(size=(9, 3))
    present = np.ones(9, bool)
    caps = [Capsule(n, rng.normal(size=3), rng.normal(size=3), 0.15) for n in
            ("right_upper_arm", "right_forearm", "left_upper_arm", "left_forearm")]
    torso = Box("torso", np.zeros(3), np.eye(3), np.array([0.1, 0.2, 0.3]))
    head = Cylinder("head", np.array([0, 0, 1.5]), np.array([0, 0, 1.7]), 0.1)

    ins = {
        "depth_16UC1": (serialize_message(msgs.array_to_image(depth, "16UC1", STAMP, "k")), Image,
                        lambda m: msgs.image_to_array(m, encodings=("16UC1",)), raw.image),
        "colour_bgr8": (serialize_message(msgs.array_to_image(colour, "bgr8", STAMP, "k")), Image,
                        lambda m: msgs.image_to_array(m, encodings=("bgr8",)), raw.image),
        "camera_info": (serialize_message(msgs.intrinsics_to_camera_info(intr, STAMP, "k")), CameraInfo,
                        msgs.camera_info_to_intrinsics, raw.camera_info),
        "person_cloud_3000": (serialize_message(msgs.xyz_to_cloud(person, STAMP, "k")), PointCloud2,
                              lambda m: msgs.cloud_to_points(m, frame_id="k"), raw.point_cloud),
        "fused_cloud_12000": (serialize_message(msgs.xyz_to_cloud(fused, STAMP, "w")), PointCloud2,
                              lambda m: msgs.cloud_to_points(m, frame_id="w"), raw.point_cloud),
    }
    out: dict = {"benchmark": "wire", "repeat": a.repeat, "loadavg": [round(x, 2) for x in os.getloadavg()],
                 "unit": "us (thread CPU, median)", "in": {}, "out": {}}
    for name, (data, cls, convert, parse) in ins.items():
        r = _median_us(lambda: convert(deserialize_message(data, cls)), a.repeat)
        w = _median_us(lambda: convert(parse(data, "/t")), a.repeat)
        out["in"][name] = {"rclpy": r, "raw": w, "ratio": round(r / max(w, 0.1), 1)}

    fast = EnvelopeMarkers("workcell", 0.04)
    outs = {
        "person_cloud_3000": (lambda: serialize_message(msgs.xyz_to_cloud(person, STAMP, "k")),
                              lambda: raw.cloud_xyz(person, STAMP, "k")),
        "fused_cloud_12000": (lambda: serialize_message(msgs.xyz_to_cloud(fused, STAMP, "w")),
                              lambda: raw.cloud_xyz(fused, STAMP, "w")),
        "mask_mono8": (lambda: serialize_message(msgs.array_to_image(mask, "mono8", STAMP, "k")),
                       lambda: raw.image_bytes(mask, "mono8", STAMP, "k")),
        "joints": (lambda: serialize_message(msgs.joints_to_pose_array(joints, STAMP, "w")),
                   lambda: raw.pose_array(joints, STAMP, "w")),
        "marker_array": (lambda: serialize_message(result_markers(caps, joints, present, torso, head, True, STAMP,
                                                                  "w", joint_radius=0.04)),
                         lambda: fast.serialize(caps, joints, present, torso, head, True, STAMP)),
    }
    for name, (old, new) in outs.items():
        r, w = _median_us(old, a.repeat), _median_us(new, a.repeat)
        out["out"][name] = {"rclpy": r, "raw": w, "ratio": round(r / max(w, 0.1), 1)}
    del wire
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
