"""``fivesix_demo_monitor``: the node in the ``fivesix demo`` process that hears the graph.

It feeds a :class:`~fivesix_tracking.live_score.LiveScore` (all the arithmetic is there) with
what it receives, stamped with the time of receipt on this node's clock:

==================================  ==================================  ==================================
topic                               type                                kept
==================================  ==================================  ==================================
``/fivesix/joints``                 geometry_msgs/PoseArray             every one -> the score (estimate)
``/groundtruth/joints``             geometry_msgs/PoseArray             every one -> the score (truth)
``/groundtruth/observed``           sensor_msgs/JointState              every one -> the score (flags)
``/fivesix/status``                 std_msgs/String (JSON)              fusion's last set's cameras; the
                                                                        tracker's envelope radii -> the score
``/fivesix/person/points``          sensor_msgs/PointCloud2             the newest few (the snapshot)
``/fivesix/arm_cylinders``          visualization_msgs/MarkerArray      the newest few, by stamp
==================================  ==================================  ==================================

A message that does not parse is counted (``bad_messages``) and dropped. :meth:`graph_waiting`
tells which of the graph's nodes have not subscribed to their inputs yet, so the demo can start
the source once the whole graph listens.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Sequence

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from ..live_score import LiveScore
from . import markers, msgs
from .qos import reliable_qos

NODE_NAME = "fivesix_demo_monitor"
JOINTS_TOPIC = "/fivesix/joints"
TRUTH_TOPIC = "/groundtruth/joints"
OBSERVED_TOPIC = "/groundtruth/observed"
STATUS_TOPIC = "/fivesix/status"
CLOUD_TOPIC = "/fivesix/person/points"
CYLINDERS_TOPIC = "/fivesix/arm_cylinders"
ARM_NS = "arm_cylinders"


class DemoMonitor(Node):
    """See the module docstring. ``keep`` is how many of the newest clouds and marker arrays
    are kept for the snapshot."""

    def __init__(self, score: LiveScore, *, context: Context | None = None, keep: int = 8) -> None:
        super().__init__(NODE_NAME, context=context)
        self.score = score
        self.clouds: deque[tuple[int, PointCloud2]] = deque(maxlen=keep)
        self.cylinders: deque[tuple[int, MarkerArray]] = deque(maxlen=keep)
        self.last_set_cameras: list[str] | None = None
        self.n_clouds = 0
        self.bad_messages = 0
        self.create_subscription(PoseArray, JOINTS_TOPIC, self._guard(self.on_joints), reliable_qos(50))
        self.create_subscription(PoseArray, TRUTH_TOPIC, self._guard(self.on_truth), reliable_qos(50))
        self.create_subscription(JointState, OBSERVED_TOPIC, self._guard(self.on_observed), reliable_qos(50))
        self.create_subscription(String, STATUS_TOPIC, self._guard(self.on_status), reliable_qos(50))
        self.create_subscription(PointCloud2, CLOUD_TOPIC, self._guard(self.on_cloud), reliable_qos(2))
        self.create_subscription(MarkerArray, CYLINDERS_TOPIC, self._guard(self.on_cylinders), reliable_qos(5))

    def now_ns(self) -> int:
        """The node's clock now, in ns."""
        return self.get_clock().now().nanoseconds

    def _guard(self, fn: Any) -> Any:
        def cb(msg: Any) -> None:
            try:
                fn(msg)
            except (msgs.MessageError, ValueError, KeyError, TypeError):
                self.bad_messages += 1
        return cb

    # ------------------------------------------------------------------ callbacks
    def on_joints(self, msg: PoseArray) -> None:
        """Add the tracker's joints to the live score."""
        now = self.now_ns()
        self.score.add_estimate(msgs.header_ns(msg), msgs.pose_array_to_joints(msg, JOINTS_TOPIC), now)

    def on_truth(self, msg: PoseArray) -> None:
        """Add the ground-truth joints to the live score."""
        now = self.now_ns()
        self.score.add_truth(msgs.header_ns(msg), msgs.pose_array_to_joints(msg, TRUTH_TOPIC), now)

    def on_observed(self, msg: JointState) -> None:
        """Add the ground truth's observed flags to the live score."""
        now = self.now_ns()
        self.score.add_observed(msgs.header_ns(msg), msgs.joint_state_to_observed(msg, OBSERVED_TOPIC), now)

    def on_status(self, msg: String) -> None:
        """Note the cameras of fusion's last set, and the tracker's envelope radii, from ``/fivesix/status``."""
        d = msgs.string_json(msg, STATUS_TOPIC)
        if d.get("node") == "fusion" and d.get("event") == "set":
            self.last_set_cameras = [str(c) for c in d.get("cameras", [])]
        elif d.get("node") == "tracker" and "envelope_radius_m" in d and not d.get("heartbeat"):
            try:
                stamp = int(d.get("stamp_ns"))
            except (TypeError, ValueError):
                return
            self.score.add_envelope(stamp, d.get("envelope_radius_m"), d.get("envelope_radius_predicted_m"))

    def on_cloud(self, msg: PointCloud2) -> None:
        """Keep the fused cloud (for the containment score) and count it."""
        self.n_clouds += 1
        self.clouds.append((msgs.header_ns(msg), msg))

    def on_cylinders(self, msg: MarkerArray) -> None:
        """Keep the envelope's marker array, by its stamp (for the containment score)."""
        if msg.markers:
            self.cylinders.append((msgs.header_ns(msg.markers[0]), msg))

    # ------------------------------------------------------------------ the graph
    def subscribers(self, topic: str) -> list[str]:
        """Names of the other nodes subscribed to ``topic``."""
        me = self.get_name()
        return [i.node_name for i in self.get_subscriptions_info_by_topic(topic) if i.node_name != me]

    def graph_waiting(self, inputs: dict[str, Sequence[str]]) -> list[str]:
        """The nodes of ``inputs`` (name -> topics it subscribes) not yet subscribed to all."""
        return [name for name, topics in inputs.items()
                if not all(name in self.subscribers(t) for t in topics)]

    # ------------------------------------------------------------------ the snapshot
    def snapshot(self) -> dict | None:
        """The newest fused cloud that has its arm cylinders (else the newest cloud): ``stamp_ns``,
        ``cloud`` (N, 3), ``cylinders`` [(a, b, radius)], ``estimate`` and ``truth`` (9, 3) or
        None. None when no cloud was heard."""
        if not self.clouds:
            return None
        by_stamp = {s: m for s, m in self.cylinders}
        pick = next(((s, m) for s, m in reversed(self.clouds) if s in by_stamp), self.clouds[-1])
        stamp, cloud_msg = pick
        cyl = []
        for m in by_stamp[stamp].markers if stamp in by_stamp else []:
            if m.ns == ARM_NS and m.type == Marker.CYLINDER and m.action == Marker.ADD:
                a, b, r = markers.marker_cylinder(m)
                cyl.append((a, b, r))
        return {
            "stamp_ns": stamp,
            "cloud": np.asarray(msgs.cloud_to_xyz(cloud_msg, CLOUD_TOPIC)).reshape(-1, 3),
            "cylinders": cyl,
            "estimate": self.score.nearest_estimate(stamp),
            "truth": self.score.truth_near(stamp),
        }
