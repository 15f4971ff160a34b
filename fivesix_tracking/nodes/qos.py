"""Quality-of-service profiles of the node graph (DESIGN, "Node graph and topics").

* Sensor topics (``/kinect2_k/sd/*``, as iai_kinect2 publishes them) use rclpy's
  ``qos_profile_sensor_data``: best effort, keep last 5, volatile. A subscriber to them must be
  best effort too, or it does not match.
* The graph's own outputs (person clouds, joints, cylinders, ground truth, ``/clock``) are
  reliable, keep last 10, volatile: a reliable publisher also serves best-effort subscribers.
"""

from __future__ import annotations

from fnmatch import fnmatchcase

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

#: Topics that carry camera data, matched with :func:`fnmatch.fnmatchcase`.
SENSOR_TOPIC_PATTERNS: tuple[str, ...] = ("/kinect2_*/sd/*",)

#: rclpy's sensor-data profile: best effort, keep last 5, volatile.
SENSOR_QOS: QoSProfile = qos_profile_sensor_data



def sensor_qos(depth: int = 5) -> QoSProfile:
    """The sensor-data profile with another history depth (e.g. a deeper subscriber queue).

    Raises:
        ValueError: ``depth`` < 1.
    """
    return _keep_last(depth, ReliabilityPolicy.BEST_EFFORT)


def reliable_qos(depth: int = 10) -> QoSProfile:
    """The reliable output profile with another history depth.

    Raises:
        ValueError: ``depth`` < 1.
    """
    return _keep_last(depth, ReliabilityPolicy.RELIABLE)


def _keep_last(depth: int, reliability: ReliabilityPolicy) -> QoSProfile:
    if depth < 1:
        raise ValueError(f"QoS depth must be >= 1, got {depth}")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=DurabilityPolicy.VOLATILE)


def is_sensor_topic(topic: str) -> bool:
    """Whether ``topic`` is a camera topic (see :data:`SENSOR_TOPIC_PATTERNS`)."""
    return any(fnmatchcase(topic, p) for p in SENSOR_TOPIC_PATTERNS)


def qos_for_topic(topic: str) -> QoSProfile:
    """:data:`SENSOR_QOS` for camera topics, :data:`RELIABLE_QOS` for everything else."""
    return SENSOR_QOS if is_sensor_topic(topic) else RELIABLE_QOS


#: Our outputs: reliable, keep last 10, volatile.
RELIABLE_QOS: QoSProfile = reliable_qos(10)
