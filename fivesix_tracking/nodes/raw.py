"""Raw (serialized) subscriptions and pre-serialized publishing: the graph's hot message path.

A subscription created with ``raw=True`` hands its callback the CDR bytes; :func:`parse` turns
them into :mod:`fivesix_tracking.wire`'s light messages (large fields are numpy views of the
bytes: no per-message Python conversion of a payload), which the converters of :mod:`.msgs`
(``image_to_array``, ``cloud_to_points``, ``camera_info_to_intrinsics``, ``header_ns``) read as
they read rclpy's messages. A buffer that does not decode is a :class:`~.msgs.MessageError`
naming the topic, so :func:`~.runtime.drop_bad_messages` drops it with one throttled line and
the node goes on, as for any other bad message.

The builders' bytes (:func:`cloud_xyz`, :func:`image`, :func:`pose_array`) go to
``Publisher.publish`` as they are; a value they cannot write is a :class:`~.msgs.MessageError`
too.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from .. import wire
from ..wire.templates import build_pose_array
from .msgs import MessageError


def parse(parser: Callable[[bytes], Any], data: bytes, topic: str) -> Any:
    """``parser(data)`` (one of ``wire.parse_*``), a decoding error as :class:`MessageError`.

    Raises:
        MessageError: ``data`` does not decode (truncated, a length out of range, not CDR).
    """
    try:
        return parser(data)
    except wire.CdrError as exc:
        raise MessageError(f"{topic}: {exc}") from None


def image(data: bytes, topic: str) -> wire.Image:
    """A serialized sensor_msgs/Image (:func:`parse`)."""
    return parse(wire.parse_image, data, topic)


def compressed_image(data: bytes, topic: str) -> wire.CompressedImage:
    """A serialized sensor_msgs/CompressedImage (:func:`parse`)."""
    return parse(wire.parse_compressed_image, data, topic)


def camera_info(data: bytes, topic: str) -> wire.CameraInfo:
    """A serialized sensor_msgs/CameraInfo (:func:`parse`)."""
    return parse(wire.parse_camera_info, data, topic)


def point_cloud(data: bytes, topic: str) -> wire.PointCloud2:
    """A serialized sensor_msgs/PointCloud2 (:func:`parse`)."""
    return parse(wire.parse_point_cloud2, data, topic)


def _build(fn: Callable[..., bytes], topic: str, *args: Any) -> bytes:
    try:
        return fn(*args)
    except ValueError as exc:
        raise MessageError(f"{topic}: {exc}") from None


def cloud_xyz(xyz: np.ndarray, stamp_ns: int, frame_id: str, topic: str = "?") -> bytes:
    """Serialized unorganised xyz PointCloud2 (``msgs.xyz_to_cloud`` of an (N, 3) array).

    Raises:
        MessageError: not (N, 3), or a stamp out of range.
    """
    return _build(wire.build_point_cloud2_xyz, topic, xyz, stamp_ns, frame_id)


def image_bytes(arr: np.ndarray, encoding: str, stamp_ns: int, frame_id: str, topic: str = "?") -> bytes:
    """Serialized sensor_msgs/Image (``msgs.array_to_image``).

    Raises:
        MessageError: an encoding, dtype or shape it cannot write, or a stamp out of range.
    """
    return _build(wire.build_image, topic, arr, encoding, stamp_ns, frame_id)


def pose_array(joints: np.ndarray, stamp_ns: int, frame_id: str, topic: str = "?") -> bytes:
    """Serialized geometry_msgs/PoseArray, identity orientations (``msgs.joints_to_pose_array``).

    Raises:
        MessageError: not (N, 3), or a stamp out of range.
    """
    return _build(build_pose_array, topic, joints, stamp_ns, frame_id)
