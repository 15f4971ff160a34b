"""sensor_msgs/Image, CompressedImage, CameraInfo, PointCloud2 and std_msgs/String straight from and to CDR bytes.

The parsed messages are small frozen dataclasses whose attribute names are the ROS fields'
(``msg.header.stamp.sec``, ``msg.height``, ``msg.encoding``, ``msg.data``, ``msg.fields[i].name``
...), so code written for rclpy's message objects reads them unchanged; the large fields
(``data``, CameraInfo's ``d``, ``k``, ``r``, ``p``) are read-only numpy views of the buffer, not
copies. Nothing here checks what the values mean (an encoding the node does not take, a payload
shorter than ``step * height``): that is the consumer's (:mod:`fivesix_tracking.nodes.msgs`);
only a buffer that does not decode raises :class:`~.cdr.CdrError`.

The builders write what our nodes publish: an xyz float32 cloud (unorganised, point_step 12),
an image of one of our encodings, a String. Their output goes to rclpy's
``Publisher.publish(bytes)`` as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cdr import CdrReader, CdrWriter

NS_PER_S = 1_000_000_000
_MAX_SEC = 2**31 - 1

IMAGE = "sensor_msgs/Image"
COMPRESSED_IMAGE = "sensor_msgs/CompressedImage"
CAMERA_INFO = "sensor_msgs/CameraInfo"
POINT_CLOUD2 = "sensor_msgs/PointCloud2"
STRING = "std_msgs/String"


@dataclass(frozen=True, slots=True)
class Time:
    """builtin_interfaces/Time."""

    sec: int
    nanosec: int

    @property
    def ns(self) -> int:
        """Nanoseconds since the epoch of the clock."""
        return self.sec * NS_PER_S + self.nanosec


@dataclass(frozen=True, slots=True)
class Header:
    """std_msgs/Header."""

    stamp: Time
    frame_id: str


@dataclass(frozen=True, slots=True)
class Image:
    """sensor_msgs/Image; ``data`` a read-only uint8 view."""

    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: np.ndarray


@dataclass(frozen=True, slots=True)
class CompressedImage:
    """sensor_msgs/CompressedImage; ``data`` a read-only uint8 view (the payload:
    :mod:`fivesix_tracking.compressed_image` decodes it)."""

    header: Header
    format: str
    data: np.ndarray


@dataclass(frozen=True, slots=True)
class RegionOfInterest:
    """sensor_msgs/RegionOfInterest."""

    x_offset: int
    y_offset: int
    height: int
    width: int
    do_rectify: bool


@dataclass(frozen=True, slots=True)
class CameraInfo:
    """sensor_msgs/CameraInfo; ``d``, ``k``, ``r``, ``p`` read-only float64 views."""

    header: Header
    height: int
    width: int
    distortion_model: str
    d: np.ndarray
    k: np.ndarray
    r: np.ndarray
    p: np.ndarray
    binning_x: int
    binning_y: int
    roi: RegionOfInterest


@dataclass(frozen=True, slots=True)
class PointField:
    """sensor_msgs/PointField."""

    name: str
    offset: int
    datatype: int
    count: int


@dataclass(frozen=True, slots=True)
class PointCloud2:
    """sensor_msgs/PointCloud2; ``data`` a read-only uint8 view."""

    header: Header
    height: int
    width: int
    fields: tuple[PointField, ...]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: np.ndarray
    is_dense: bool


# ------------------------------------------------------------------------------ reading
def read_header(r: CdrReader) -> Header:
    """A std_msgs/Header at the reader's position."""
    sec = r.prim("i32", "header.stamp.sec")
    nanosec = r.u32("header.stamp.nanosec")
    return Header(Time(sec, nanosec), r.string("header.frame_id"))


def parse_image(data: bytes) -> Image:
    """A serialized sensor_msgs/Image, its pixels a view of ``data``.

    Raises:
        CdrError: ``data`` does not decode as an Image (truncated, a length beyond the buffer).
    """
    r = CdrReader(data, IMAGE)
    header = read_header(r)
    height, width = r.u32("height"), r.u32("width")
    encoding = r.string("encoding")
    big = r.u8("is_bigendian")
    step = r.u32("step")
    pixels = r.sequence("u1", "data")
    return Image(header, height, width, encoding, big, step, pixels)


def parse_compressed_image(data: bytes) -> CompressedImage:
    """A serialized sensor_msgs/CompressedImage, its payload a view of ``data``.

    Raises:
        CdrError: ``data`` does not decode as a CompressedImage (truncated, a length beyond the buffer).
    """
    r = CdrReader(data, COMPRESSED_IMAGE)
    header = read_header(r)
    fmt = r.string("format")
    return CompressedImage(header, fmt, r.sequence("u1", "data"))


def build_compressed_image(fmt: str, payload: bytes, stamp_ns: int, frame_id: str) -> bytes:
    """A serialized sensor_msgs/CompressedImage.

    Raises:
        ValueError: a stamp out of range.
    """
    w = CdrWriter()
    write_header(w, stamp_ns, frame_id)
    w.string(fmt)
    data = bytes(payload)
    w.u32(len(data))
    w.payload(data, len(data))
    return w.bytes()


def parse_camera_info(data: bytes) -> CameraInfo:
    """A serialized sensor_msgs/CameraInfo.

    Raises:
        CdrError: ``data`` does not decode as a CameraInfo.
    """
    r = CdrReader(data, CAMERA_INFO)
    header = read_header(r)
    height, width = r.u32("height"), r.u32("width")
    model = r.string("distortion_model")
    d = r.sequence("f8", "d")
    k, rr, p = r.array("f8", 9, "k"), r.array("f8", 9, "r"), r.array("f8", 12, "p")
    bx, by = r.u32("binning_x"), r.u32("binning_y")
    roi = RegionOfInterest(r.u32("roi.x_offset"), r.u32("roi.y_offset"), r.u32("roi.height"), r.u32("roi.width"),
                           bool(r.u8("roi.do_rectify")))
    return CameraInfo(header, height, width, model, d, k, rr, p, bx, by, roi)


def parse_point_cloud2(data: bytes) -> PointCloud2:
    """A serialized sensor_msgs/PointCloud2, its payload a view of ``data``.

    Raises:
        CdrError: ``data`` does not decode as a PointCloud2.
    """
    r = CdrReader(data, POINT_CLOUD2)
    header = read_header(r)
    height, width = r.u32("height"), r.u32("width")
    n = r.count("fields", 13)  # a field: name (>= 4), offset, datatype, count
    fields = []
    for i in range(n):
        name = r.string(f"fields[{i}].name")
        offset = r.u32(f"fields[{i}].offset")
        datatype = r.u8(f"fields[{i}].datatype")
        fields.append(PointField(name, offset, datatype, r.u32(f"fields[{i}].count")))
    big = bool(r.u8("is_bigendian"))
    point_step, row_step = r.u32("point_step"), r.u32("row_step")
    payload = r.sequence("u1", "data")
    dense = bool(r.u8("is_dense"))
    return PointCloud2(header, height, width, tuple(fields), big, point_step, row_step, payload, dense)


def parse_string(data: bytes) -> str:
    """The text of a serialized std_msgs/String.

    Raises:
        CdrError: ``data`` does not decode as a String.
    """
    return CdrReader(data, STRING).string("data")


def stamp_ns(data: bytes) -> int:
    """The header stamp (ns) of any serialized message that starts with a std_msgs/Header.

    Raises:
        CdrError: shorter than a header stamp.
    """
    r = CdrReader(data, "message with a header")
    sec = r.prim("i32", "header.stamp.sec")
    return sec * NS_PER_S + r.u32("header.stamp.nanosec")


# ------------------------------------------------------------------------------ writing
def write_header(w: CdrWriter, stamp_ns: int, frame_id: str) -> None:
    """A std_msgs/Header of a nanosecond stamp.

    Raises:
        ValueError: a negative stamp, or one beyond int32 seconds.
    """
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if stamp_ns < 0 or sec > _MAX_SEC:
        raise ValueError(f"stamp {stamp_ns} ns out of range (need 0 <= stamp < 2**31 s)")
    w.prim("i32", sec)
    w.u32(nanosec)
    w.string(frame_id)


#: x, y, z float32 at 0, 4, 8 (sensor_msgs/PointField FLOAT32 = 7)
XYZ_FIELDS = (PointField("x", 0, 7, 1), PointField("y", 4, 7, 1), PointField("z", 8, 7, 1))


def build_point_cloud2_xyz(xyz: np.ndarray, stamp_ns: int, frame_id: str) -> bytes:
    """A serialized unorganised xyz cloud (height 1, point_step 12, little-endian float32);
    ``is_dense`` when every coordinate is finite.

    Args:
        xyz: (N, 3) coordinates (cast to float32).
        stamp_ns, frame_id: the header.

    Raises:
        ValueError: not (N, 3), or a stamp out of range.
    """
    a = np.asarray(xyz)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"cloud must be (N, 3), got {a.shape}")
    a = np.ascontiguousarray(a, dtype="<f4")
    n = len(a)
    w = CdrWriter()
    write_header(w, stamp_ns, frame_id)
    w.u32(1)
    w.u32(n)
    w.u32(len(XYZ_FIELDS))
    for f in XYZ_FIELDS:
        w.string(f.name)
        w.u32(f.offset)
        w.u8(f.datatype)
        w.u32(f.count)
    w.u8(0)  # little-endian
    w.u32(12)
    w.u32(12 * n)
    w.u32(12 * n)
    w.payload(a, 12 * n)
    w.u8(bool(np.isfinite(a).all()))
    return w.bytes()


#: encoding -> (dtype, channels) of the images we publish
PUBLISHED_ENCODINGS = {"mono8": ("u1", 1), "8UC1": ("u1", 1), "16UC1": ("<u2", 1), "mono16": ("<u2", 1),
                       "bgr8": ("u1", 3), "8UC3": ("u1", 3)}


def build_image(arr: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> bytes:
    """A serialized sensor_msgs/Image of ``arr`` (little-endian, no row padding).

    Args:
        arr: (H, W) for a one-channel encoding, (H, W, 3) for bgr8 / 8UC3, of the encoding's
            dtype (uint8, or uint16 for 16UC1 / mono16).
        encoding: one of :data:`PUBLISHED_ENCODINGS`.
        stamp_ns, frame_id: the header.

    Raises:
        ValueError: another encoding, a dtype or shape the encoding does not take, or a stamp
            out of range.
    """
    spec = PUBLISHED_ENCODINGS.get(encoding)
    if spec is None:
        raise ValueError(f"cannot publish image encoding {encoding!r} (supported: {', '.join(PUBLISHED_ENCODINGS)})")
    dtype, channels = np.dtype(spec[0]), spec[1]
    a = np.asarray(arr)
    want = 2 if channels == 1 else 3
    if a.dtype.kind != dtype.kind or a.dtype.itemsize != dtype.itemsize or a.ndim != want or (
            channels > 1 and a.shape[2] != channels):
        shape = "(H, W)" if channels == 1 else f"(H, W, {channels})"
        raise ValueError(f"{encoding} needs a {dtype.name} array of shape {shape}, got {a.dtype.name} {a.shape}")
    a = np.ascontiguousarray(a, dtype=dtype)
    h, wd = a.shape[:2]
    step = wd * channels * dtype.itemsize
    w = CdrWriter()
    write_header(w, stamp_ns, frame_id)
    w.u32(h)
    w.u32(wd)
    w.string(encoding)
    w.u8(0)
    w.u32(step)
    w.u32(step * h)
    w.payload(a, step * h)
    return w.bytes()


def build_string(text: str) -> bytes:
    """A serialized std_msgs/String."""
    w = CdrWriter()
    w.string(text)
    return w.bytes()
