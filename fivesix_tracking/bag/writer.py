"""Write synthetic-workcell camera frames into a rosbag2 (mcap) directory, ROS-free.

Uses rosbags only. Per camera with base name ``B`` (e.g. ``kinect2_1``):

===========================  =========================  ============  =====================
topic                        type                       stream time   QoS offered
===========================  =========================  ============  =====================
``/B/sd/image_depth_rect``   sensor_msgs/Image 16UC1    depth_time    sensor data
``/B/sd/camera_info``        sensor_msgs/CameraInfo     depth_time    sensor data
``/B/sd/image_color_rect``   sensor_msgs/Image bgr8     color_time    sensor data
``/B/sd/points``             sensor_msgs/PointCloud2    points_time   sensor data
``/groundtruth/B/labels``    sensor_msgs/Image mono8    depth_time    reliable, keep last 10
``/groundtruth/B/depth``     sensor_msgs/Image 16UC1    depth_time    reliable, keep last 10
===========================  =========================  ============  =====================

With ``compressed=True`` the two camera images go as people record them, through
image_transport (:mod:`fivesix_tracking.compressed_image`; :mod:`.layout`): depth as
``sensor_msgs/CompressedImage`` ``16UC1; compressedDepth png`` on ``/B/sd/image_depth_rect/compressedDepth``
(lossless), colour as ``bgr8; jpeg compressed bgr8`` on ``/B/sd/image_color_rect/compressed``; the
other topics as above (ground truth stays raw: it is not what a recording holds).

Header stamps are ``StreamTime.stamp_ns``; bag log times are ``StreamTime.recv_ns``; a stream
whose time is ``None`` is not written. "Sensor data" is rclpy's ``qos_profile_sensor_data``
(best effort, keep last 5, volatile), stored as rosbag2 metadata version 9 expects.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Iterable, Mapping, NamedTuple

import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_typestore

from ..camera import Intrinsics, deproject
from ..compressed_image import JPEG_QUALITY, CompressedImageError, encode_colour, encode_depth
from ..pointcloud import organised_fields, pack_organised
from .layout import COLOUR, COMPRESSED, DEPTH, RAW, camera_topic

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

    from ..frames import CameraFrame, StreamTime

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"

_ZERO = QosTime(0, 0)

#: rclpy's ``qos_profile_sensor_data``: best effort, keep last 5, volatile, defaults otherwise.
SENSOR_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=5,
    reliability=QosReliability.BEST_EFFORT,
    durability=QosDurability.VOLATILE,
    deadline=_ZERO,
    lifespan=_ZERO,
    liveliness=QosLiveliness.SYSTEM_DEFAULT,
    liveliness_lease_duration=_ZERO,
    avoid_ros_namespace_conventions=False,
)

#: rclpy's default profile (reliable, keep last 10, volatile) for ground-truth topics.
GROUNDTRUTH_QOS = SENSOR_QOS._replace(depth=10, reliability=QosReliability.RELIABLE)


class BagWriteError(RuntimeError):
    """The bag cannot be created or a frame cannot be written; the message names the path."""


class CameraTopics(NamedTuple):
    """The topic names of one camera (iai_kinect2 SD names plus the ground-truth labels)."""

    depth: str
    color: str
    camera_info: str
    points: str
    labels: str
    true_depth: str = ""

    @classmethod
    def for_camera(cls, base: str, transport: str = RAW) -> "CameraTopics":
        """Topics of the camera with base name ``base`` (e.g. ``kinect2_1``); ``transport``
        ``compressed``: depth and colour are image_transport's compressed topics (:mod:`.layout`).

        Raises:
            ValueError: ``base`` is empty or contains a slash, or an unknown transport.
        """
        if not base or "/" in base:
            raise ValueError(f"camera base name must be a plain name, got {base!r}")
        return cls(
            depth=camera_topic(base, DEPTH, transport),
            color=camera_topic(base, COLOUR, transport),
            camera_info=f"/{base}/sd/camera_info",
            points=f"/{base}/sd/points",
            labels=f"/groundtruth/{base}/labels",
            true_depth=f"/groundtruth/{base}/depth",
        )


def _check_target(path: Path) -> None:
    """Refuse an existing non-empty path; remove an existing empty directory for rosbags."""
    if not path.exists() and not path.is_symlink():
        return
    if path.is_dir() and not path.is_symlink():
        if any(path.iterdir()):
            raise BagWriteError(f"{path}: output directory exists and is not empty")
        path.rmdir()  # rosbags refuses any existing path, even an empty directory
        return
    raise BagWriteError(f"{path}: output path exists and is not a directory")


class SynthBagWriter:
    """A rosbag2 (storage mcap, metadata version 9) of synthetic camera frames.

    Use as a context manager::

        with SynthBagWriter(out_dir) as bag:
            for frame in frames:
                bag.write_frame(frame)

    On a clean exit the bag is closed (index, summary and metadata.yaml written); when the
    block raises, the bag is aborted (no metadata.yaml: the partial bag does not open).

    Args:
        path: the bag directory to create; it must not exist, or be an empty directory.
        compress: zstd-compress the mcap chunks (rosbags' ``CompressionMode.STORAGE``; chunks are
            about 1 MB; rosbag2's mcap plugin reads them natively, metadata.yaml shows no
            compression because it is inside the storage file).
        points: write ``/B/sd/points``; ``False`` leaves that topic out entirely.
        custom_data: string pairs stored in metadata.yaml's ``custom_data`` (e.g. scenario, seed).
        typestore: rosbags typestore; default ROS 2 Jazzy.
        compressed: write depth and colour in image_transport's compressed layout (see the
            module docstring) instead of raw Images.
        jpeg_quality: the colour JPEG's quality (1-100; default kinect2_bridge's 90; depth PNG at
            its level 1).

    Raises:
        BagWriteError: the path exists and is not an empty directory, or cannot be created.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compress: bool = True,
        points: bool = True,
        custom_data: Mapping[str, str] | None = None,
        typestore: Typestore | None = None,
        compressed: bool = False,
        jpeg_quality: int = JPEG_QUALITY,
    ) -> None:
        self.path = Path(path)
        self.compress = compress
        self.points = points
        self.transport = COMPRESSED if compressed else RAW
        if not 1 <= int(jpeg_quality) <= 100:
            raise BagWriteError(f"{self.path}: jpeg_quality must be 1-100, got {jpeg_quality}")
        self.jpeg_quality = int(jpeg_quality)
        self._topic_bytes: dict[str, int] = {}
        self._custom = dict(custom_data or {})
        self._ts = typestore if typestore is not None else get_typestore(Stores.ROS2_JAZZY)
        self._writer: Writer | None = None
        self._closed = False
        self._conns: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._bytes = 0
        self._topics: dict[str, CameraTopics] = {}
        t = self._ts.types
        self._Image = t[IMAGE]
        self._CompressedImage = t[COMPRESSED_IMAGE]
        self._CameraInfo = t[CAMERA_INFO]
        self._PointCloud2 = t[POINT_CLOUD2]
        self._PointField = t["sensor_msgs/msg/PointField"]
        self._Header = t["std_msgs/msg/Header"]
        self._Time = t["builtin_interfaces/msg/Time"]
        self._Roi = t["sensor_msgs/msg/RegionOfInterest"]
        self._cloud_fields = organised_fields().to_msgs(self._PointField)

    # ---------------------------------------------------------------- lifecycle
    def open(self) -> "SynthBagWriter":
        """Create the bag directory and its mcap file.

        Raises:
            BagWriteError: already opened, the path exists and is not an empty directory, or
                rosbags cannot create it.
        """
        if self._writer is not None or self._closed:
            raise BagWriteError(f"{self.path}: bag writer already opened")
        _check_target(self.path)
        try:
            writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            if self.compress:
                writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            for key, value in self._custom.items():
                writer.set_custom_data(str(key), value)
            writer.open()
        except (WriterError, OSError) as exc:
            raise BagWriteError(f"{self.path}: cannot create bag: {exc}") from exc
        self._writer = writer
        return self

    def close(self) -> None:
        """Finish the bag: write the mcap summary and metadata.yaml. Idempotent.

        Raises:
            BagWriteError: rosbags fails to finish the bag.
        """
        writer, self._writer = self._writer, None
        self._closed = True
        if writer is None:
            return
        try:
            writer.close()
        except (WriterError, OSError) as exc:
            raise BagWriteError(f"{self.path}: cannot finish bag: {exc}") from exc

    def abort(self) -> None:
        """Stop writing without metadata.yaml (the directory is left, unreadable). Idempotent."""
        writer, self._writer = self._writer, None
        self._closed = True
        if writer is not None:
            try:
                writer.abort()
            except Exception:  # noqa: BLE001 - abort is best effort
                pass

    def __enter__(self) -> "SynthBagWriter":
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # ---------------------------------------------------------------- introspection
    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    @property
    def bytes_written(self) -> int:
        """Serialised (CDR, before compression) bytes written so far."""
        return self._bytes

    @property
    def bytes_by_topic(self) -> dict[str, int]:
        """Serialised (CDR, before the storage's zstd) bytes written so far, per topic."""
        return dict(self._topic_bytes)

    # ---------------------------------------------------------------- writing
    def write_frame(self, frame: CameraFrame) -> int:
        """Write every stream of ``frame`` whose time is not ``None``.

        Depth, camera_info and labels go with ``depth_time``, colour with ``color_time``, the
        organised cloud (from ``deproject(depth)`` and the colour) with ``points_time``.

        Args:
            frame: one camera's output for one depth frame.

        Returns:
            The number of messages written.

        Raises:
            BagWriteError: the bag is not open, an array has the wrong dtype or shape for the
                intrinsics, or a stamp is negative or beyond int32 seconds.
        """
        if self._writer is None:
            raise BagWriteError(f"{self.path}: bag is not open")
        topics = self._topics.get(frame.camera)
        if topics is None:
            try:
                topics = CameraTopics.for_camera(frame.camera, self.transport)
            except ValueError as exc:
                raise BagWriteError(f"{self.path}: {exc}") from exc
            self._topics[frame.camera] = topics
        intr = frame.intrinsics
        h, w = intr.height, intr.width
        depth = self._checked(frame.depth, (h, w), np.uint16, topics.depth)
        n = 0
        if frame.depth_time is not None:
            t = frame.depth_time
            header = self._header(t, frame.frame_id, topics.depth)
            if self.transport == COMPRESSED:
                self._write(topics.depth, COMPRESSED_IMAGE, self._compressed(header, depth, topics.depth), t,
                            SENSOR_QOS)
            else:
                self._write(topics.depth, IMAGE, self._image(header, depth, "16UC1"), t, SENSOR_QOS)
            self._write(
                topics.camera_info, CAMERA_INFO, self._camera_info(header, intr), t, SENSOR_QOS
            )
            labels = self._checked(frame.labels, (h, w), np.uint8, topics.labels)
            self._write(
                topics.labels, IMAGE, self._image(header, labels, "mono8"), t, GROUNDTRUTH_QOS
            )
            n += 3
            if frame.true_depth is not None:
                true = self._checked(frame.true_depth, (h, w), np.uint16, topics.true_depth)
                self._write(topics.true_depth, IMAGE, self._image(header, true, "16UC1"), t, GROUNDTRUTH_QOS)
                n += 1
        if frame.color_time is not None or (self.points and frame.points_time is not None):
            color = self._checked(frame.color, (h, w, 3), np.uint8, topics.color)
            if frame.color_time is not None:
                t = frame.color_time
                header = self._header(t, frame.frame_id, topics.color)
                if self.transport == COMPRESSED:
                    self._write(topics.color, COMPRESSED_IMAGE, self._compressed(header, color, topics.color), t,
                                SENSOR_QOS)
                else:
                    self._write(topics.color, IMAGE, self._image(header, color, "bgr8"), t, SENSOR_QOS)
                n += 1
            if self.points and frame.points_time is not None:
                t = frame.points_time
                header = self._header(t, frame.frame_id, topics.points)
                cloud = self._cloud(header, deproject(depth, intr), color)
                self._write(topics.points, POINT_CLOUD2, cloud, t, SENSOR_QOS)
                n += 1
        return n

    def write_frames(self, frames: Iterable[CameraFrame]) -> int:
        """Write each frame in turn; returns the number of messages written.

        Raises:
            BagWriteError: as :meth:`write_frame`.
        """
        return sum(self.write_frame(f) for f in frames)

    # ---------------------------------------------------------------- helpers
    def _checked(
        self, arr: np.ndarray, shape: tuple[int, ...], dtype: type, topic: str
    ) -> np.ndarray:
        a = np.asarray(arr)
        if a.shape != shape or a.dtype != dtype:
            raise BagWriteError(
                f"{self.path}: {topic}: expected {np.dtype(dtype).name} array of shape {shape}, "
                f"got {a.dtype.name} {a.shape}"
            )
        return np.ascontiguousarray(a)

    def _header(self, t: StreamTime, frame_id: str, topic: str) -> Any:
        ns = int(t.stamp_ns)
        sec, nsec = divmod(ns, 1_000_000_000)
        if ns < 0 or sec >= 2**31 or int(t.recv_ns) < 0:
            raise BagWriteError(
                f"{self.path}: {topic}: stamp {t.stamp_ns} / receive time {t.recv_ns} ns out of "
                "range (need 0 <= stamp < 2**31 s, receive time >= 0)"
            )
        return self._Header(stamp=self._Time(sec=sec, nanosec=nsec), frame_id=frame_id)

    def _image(self, header: Any, arr: np.ndarray, encoding: str) -> Any:
        h, w = arr.shape[:2]
        return self._Image(
            header=header,
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=arr.strides[0],
            data=arr.astype(arr.dtype.newbyteorder("<"), copy=False).reshape(-1).view(np.uint8),
        )

    def _compressed(self, header: Any, arr: np.ndarray, topic: str) -> Any:
        """image_transport's CompressedImage of a depth (uint16) or colour (bgr8) image."""
        try:
            fmt, data = (encode_depth(arr) if arr.ndim == 2 else
                         encode_colour(arr, "jpeg", quality=self.jpeg_quality))
        except CompressedImageError as exc:
            raise BagWriteError(f"{self.path}: {topic}: {exc}") from exc
        return self._CompressedImage(header=header, format=fmt, data=np.frombuffer(data, np.uint8))

    def _camera_info(self, header: Any, intr: Intrinsics) -> Any:
        k = np.array([intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0])
        p = np.array([intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        return self._CameraInfo(
            header=header,
            height=intr.height,
            width=intr.width,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=k,
            r=np.eye(3).reshape(-1),
            p=p,
            binning_x=0,
            binning_y=0,
            roi=self._Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
        )

    def _cloud(self, header: Any, xyz: np.ndarray, color: np.ndarray) -> Any:
        h, w = xyz.shape[:2]
        spec = organised_fields()
        return self._PointCloud2(
            header=header,
            height=h,
            width=w,
            fields=self._cloud_fields,
            is_bigendian=False,
            point_step=spec.point_step,
            row_step=spec.row_step(w),
            data=np.frombuffer(pack_organised(xyz, color), dtype=np.uint8),
            is_dense=False,
        )

    def _write(self, topic: str, msgtype: str, msg: Any, t: StreamTime, qos: Qos) -> None:
        assert self._writer is not None
        conn = self._conns.get(topic)
        try:
            if conn is None:
                conn = self._writer.add_connection(
                    topic, msgtype, typestore=self._ts, offered_qos_profiles=[qos]
                )
                self._conns[topic] = conn
                self._counts[topic] = 0
            raw = self._ts.serialize_cdr(msg, msgtype)
            self._writer.write(conn, int(t.recv_ns), raw)
        except (WriterError, OSError) as exc:
            raise BagWriteError(f"{self.path}: {topic}: cannot write: {exc}") from exc
        self._counts[topic] += 1
        self._bytes += len(raw)
        self._topic_bytes[topic] = self._topic_bytes.get(topic, 0) + len(raw)
