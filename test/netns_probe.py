"""A listener for the multi-host test, run inside a test host's network namespace.

    python netns_probe.py SECONDS [--flap-file F]

Prints one JSON line per message heard on ``/fivesix/joints`` (``{"t": wall s, "joints":
stamp ns, "present": n}``) and ``/fivesix/status`` (``{"t": .., "state": .., "event": ..}``),
then ``{"done": true}`` after SECONDS. Wall time is this machine's clock, which the synthetic
workcell stamps with, in every namespace alike.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String


def main() -> int:
    seconds = float(sys.argv[1])
    rclpy.init(args=[])
    node = rclpy.create_node("netns_probe")
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)

    def on_joints(m: PoseArray) -> None:
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        xyz = np.array([[p.position.x, p.position.y, p.position.z] for p in m.poses])
        print(json.dumps({"t": time.time(), "joints": stamp, "present": int(np.isfinite(xyz).all(1).sum())}),
              flush=True)

    def on_status(m: String) -> None:
        d = json.loads(m.data)
        if d.get("node") == "tracker":
            print(json.dumps({"t": time.time(), "state": d.get("state"), "event": d.get("event"),
                              "valid": d.get("envelope_valid")}), flush=True)

    node.create_subscription(PoseArray, "/fivesix/joints", on_joints, qos)
    node.create_subscription(String, "/fivesix/status", on_status, qos)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"done": True}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
