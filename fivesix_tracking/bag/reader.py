"""Read a rosbag2 directory back as numpy payloads, ROS-free (rosbags only).

Records come in log-time order as :class:`BagRecord` ``(topic, log_ns, stamp_ns, msgtype,
payload)``:

* ``sensor_msgs/msg/Image``: a numpy array, 16UC1/mono16 -> (H, W) uint16, mono8/8UC1 -> (H, W)
  uint8, bgr8/8UC3 -> (H, W, 3) uint8 (rgb8 is returned in bgr order too);
* ``sensor_msgs/msg/CompressedImage`` (image_transport's ``compressed`` / ``compressedDepth``,
  :mod:`fivesix_tracking.compressed_image`): the decoded pixels, compressedDepth -> (H, W) uint16
  millimetres (32FC1 metres converted), compressed colour -> (H, W, 3) uint8 bgr;
* ``sensor_msgs/msg/CameraInfo``: an :class:`~fivesix_tracking.camera.Intrinsics` (from K);
* ``sensor_msgs/msg/PointCloud2``: xyz float32, (H, W, 3) when organised (height > 1), else
  (N, 3);
* anything else: the rosbags message object.

Arrays are read-only views into the message buffer where possible: copy before modifying.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any, Iterable, Iterator, NamedTuple

import numpy as np
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_typestore

from ..camera import Intrinsics, intrinsics_from_camera_info
from ..compressed_image import CompressedImageError, decode_compressed, depth_millimetres
from ..pointcloud import FLOAT32, PointCloudError, unpack_xyz

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"

# encoding -> (numpy base dtype, channels, reverse channels to get bgr)
_ENCODINGS: dict[str, tuple[str, int, bool]] = {
    "16UC1": ("u2", 1, False),
    "mono16": ("u2", 1, False),
    "mono8": ("u1", 1, False),
    "8UC1": ("u1", 1, False),
    "bgr8": ("u1", 3, False),
    "8UC3": ("u1", 3, False),
    "rgb8": ("u1", 3, True),
}


class BagReadError(RuntimeError):
    """A bag is missing or unreadable (message names the path), or a message cannot be decoded
    (message names the topic)."""


class BagRecord(NamedTuple):
    """One decoded message. ``stamp_ns`` is the header stamp, ``None`` for header-less types."""

    topic: str
    log_ns: int
    stamp_ns: int | None
    msgtype: str
    payload: Any


class RawRecord(NamedTuple):
    """One undecoded message: its CDR bytes, e.g. to publish with a raw rclpy publisher."""

    topic: str
    log_ns: int
    msgtype: str
    data: bytes


def image_array(msg: Any, topic: str = "?") -> np.ndarray:
    """The pixels of a (rosbags or rclpy) sensor_msgs/Image as numpy, honouring step padding.

    Args:
        msg: the message (needs height, width, encoding, is_bigendian, step, data).
        topic: named in errors.

    Returns:
        (H, W) or (H, W, 3) array, see the module docstring; a view where possible.

    Raises:
        BagReadError: unsupported encoding, or step/data too small for the geometry.
    """
    spec = _ENCODINGS.get(msg.encoding)
    if spec is None:
        raise BagReadError(
            f"{topic}: unsupported image encoding {msg.encoding!r} "
            f"(supported: {', '.join(sorted(_ENCODINGS))})"
        )
    base, channels, reverse = spec
    dtype = np.dtype(("<" if not msg.is_bigendian else ">") + base)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * dtype.itemsize
    buf = msg.data if isinstance(msg.data, np.ndarray) else np.frombuffer(msg.data, np.uint8)
    if step < row or buf.size < step * h:
        raise BagReadError(
            f"{topic}: image {w}x{h} {msg.encoding} needs step >= {row} and {step * h} bytes, "
            f"got step {step} and {buf.size} bytes"
        )
    arr = buf[: step * h].reshape(h, step)[:, :row].view(dtype)
    arr = arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)
    if dtype.byteorder == ">":
        arr = arr.astype(dtype.newbyteorder("="))
    if reverse:
        arr = arr[..., ::-1]
    return arr


def compressed_array(msg: Any, topic: str = "?") -> np.ndarray:
    """The pixels of a (rosbags or rclpy) sensor_msgs/CompressedImage: compressedDepth ->
    (H, W) uint16 mm, compressed colour -> (H, W, 3) uint8 bgr.

    Raises:
        BagReadError: the payload does not decode (naming the topic and what is wrong).
    """
    try:
        arr, encoding = decode_compressed(msg.format, msg.data)
    except CompressedImageError as exc:
        raise BagReadError(f"{topic}: {exc}") from None
    return depth_millimetres(arr, encoding)


def camera_info_intrinsics(msg: Any) -> Intrinsics:
    """Intrinsics from a sensor_msgs/CameraInfo's K, width, height and D (if 5 long).

    Raises:
        BagReadError: K is not 9 finite numbers with positive fx/fy, or the size is empty.
    """
    try:
        return intrinsics_from_camera_info(msg)
    except ValueError as e:
        raise BagReadError(str(e)) from None


def cloud_xyz(msg: Any, topic: str = "?") -> np.ndarray:
    """xyz of a sensor_msgs/PointCloud2: (H, W, 3) float32 if height > 1, else (N, 3).

    Raises:
        BagReadError: no float32 x, y, z fields, big-endian data, or a payload that does not fit.
    """
    fields = {f.name: f for f in msg.fields}
    try:
        offsets = tuple(int(fields[n].offset) for n in ("x", "y", "z"))
    except KeyError as exc:
        raise BagReadError(f"{topic}: cloud has no field {exc.args[0]!r}") from None
    bad = [n for n in "xyz" if fields[n].datatype != FLOAT32 or fields[n].count != 1]
    if bad or msg.is_bigendian:
        raise BagReadError(
            f"{topic}: unsupported cloud layout (need little-endian float32 x y z, count 1)"
        )
    try:
        xyz = unpack_xyz(
            msg.data, msg.width, msg.height, msg.point_step, offsets, row_step=msg.row_step
        )
    except PointCloudError as exc:
        raise BagReadError(f"{topic}: {exc}") from exc
    return xyz if msg.height > 1 else xyz.reshape(-1, 3)


def decode(msgtype: str, msg: Any, topic: str = "?") -> Any:
    """The payload of a deserialised message (see the module docstring).

    Raises:
        BagReadError: as :func:`image_array`, :func:`compressed_array`, :func:`camera_info_intrinsics`,
            :func:`cloud_xyz`.
    """
    if msgtype == IMAGE:
        return image_array(msg, topic)
    if msgtype == COMPRESSED_IMAGE:
        return compressed_array(msg, topic)
    if msgtype == CAMERA_INFO:
        try:
            return camera_info_intrinsics(msg)
        except BagReadError as exc:
            raise BagReadError(f"{topic}: {exc}") from None
    if msgtype == POINT_CLOUD2:
        return cloud_xyz(msg, topic)
    return msg


class SynthBagReader:
    """Reads a rosbag2 directory (mcap or sqlite3) as :class:`BagRecord` s.

    Use as a context manager (or :func:`open_bag`)::

        with SynthBagReader(path) as bag:
            for rec in bag.messages(["/kinect2_1/sd/image_depth_rect"]):
                ...

    Args:
        path: the bag directory.

    Raises:
        BagReadError: (on open) the path is missing or not a readable rosbag2.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._reader: Reader | None = None
        self._ts = get_typestore(Stores.ROS2_JAZZY)

    def open(self) -> "SynthBagReader":
        """Open the bag.

        Raises:
            BagReadError: the path is missing or not a readable rosbag2.
        """
        if self._reader is not None:
            return self
        if not self.path.exists():
            raise BagReadError(f"{self.path}: no such bag")
        try:
            reader = Reader(self.path)
            reader.open()
        except (ReaderError, OSError, ValueError, KeyError) as exc:
            raise BagReadError(f"{self.path}: not a readable rosbag2: {exc}") from exc
        self._reader = reader
        return self

    def close(self) -> None:
        """Close the bag. Idempotent."""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def __enter__(self) -> "SynthBagReader":
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _open_reader(self) -> Reader:
        if self._reader is None:
            raise BagReadError(f"{self.path}: bag is not open")
        return self._reader

    @property
    def topics(self) -> dict[str, tuple[str, int]]:
        """``{topic: (msgtype, message count)}``.

        Raises:
            BagReadError: the bag is not open.
        """
        reader = self._open_reader()
        return {name: (info.msgtype or "", info.msgcount) for name, info in reader.topics.items()}

    @property
    def message_count(self) -> int:
        """Total number of messages (from the metadata)."""
        return self._open_reader().message_count

    @property
    def start_ns(self) -> int:
        """Earliest log time (ns)."""
        return self._open_reader().start_time

    @property
    def end_ns(self) -> int:
        """Latest log time + 1 (ns)."""
        return self._open_reader().end_time

    def _connections(self, topics: Iterable[str] | None) -> list[Any]:
        reader = self._open_reader()
        if topics is None:
            return list(reader.connections)
        wanted = [topics] if isinstance(topics, str) else list(topics)
        known = {c.topic for c in reader.connections}
        missing = sorted(set(wanted) - known)
        if missing:
            raise BagReadError(
                f"{self.path}: no topic {', '.join(missing)} in bag "
                f"(it has {', '.join(sorted(known))})"
            )
        return [c for c in reader.connections if c.topic in set(wanted)]

    def raw_messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[RawRecord]:
        """Undecoded messages in log-time order.

        Args:
            topics: only these topics (``None``: all).
            start_ns, stop_ns: only log times in ``[start_ns, stop_ns)``.

        Raises:
            BagReadError: not open, a filter topic is not in the bag, or the storage is corrupt.
        """
        conns = self._connections(topics)
        if not conns:
            return
        reader = self._open_reader()
        try:
            for conn, log_ns, raw in reader.messages(conns, start=start_ns, stop=stop_ns):
                yield RawRecord(conn.topic, log_ns, conn.msgtype, raw)
        except ReaderError as exc:
            raise BagReadError(f"{self.path}: unreadable storage: {exc}") from exc

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[BagRecord]:
        """Decoded messages in log-time order (payloads as in the module docstring).

        Args:
            topics: only these topics (``None``: all).
            start_ns, stop_ns: only log times in ``[start_ns, stop_ns)``.

        Raises:
            BagReadError: as :meth:`raw_messages`; a message that does not deserialise or has an
                unsupported encoding or layout (naming the topic).
        """
        for rec in self.raw_messages(topics, start_ns, stop_ns):
            try:
                msg = self._ts.deserialize_cdr(rec.data, rec.msgtype)
            except KeyError as exc:
                raise BagReadError(f"{rec.topic}: unknown message type {rec.msgtype!r}") from exc
            except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors
                raise BagReadError(
                    f"{rec.topic}: cannot deserialise {rec.msgtype}: {exc}"
                ) from exc
            header = getattr(msg, "header", None)
            stamp = (
                int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
                if header is not None
                else None
            )
            payload = decode(rec.msgtype, msg, rec.topic)
            yield BagRecord(rec.topic, rec.log_ns, stamp, rec.msgtype, payload)


@contextmanager
def open_bag(path: str | Path) -> Iterator[SynthBagReader]:
    """Context manager yielding an open :class:`SynthBagReader`.

    Raises:
        BagReadError: the path is missing or not a readable rosbag2.
    """
    reader = SynthBagReader(path).open()
    try:
        yield reader
    finally:
        reader.close()


def topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """``{topic: (msgtype, message count)}`` of the bag at ``path``.

    Raises:
        BagReadError: the path is missing or not a readable rosbag2.
    """
    with open_bag(path) as bag:
        return bag.topics
