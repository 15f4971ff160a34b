"""PointCloud2 payloads as numpy, ROS-free.

Two layouts:

* the iai_kinect2 organised cloud (DESIGN "Node graph and topics"): one 32-byte point per depth
  pixel, x, y, z float32 at offsets 0, 4, 8, 4 bytes padding, packed ``rgb`` float32 at 16, then
  12 bytes padding (PCL's ``PointXYZRGB`` memory layout); ``width`` x ``height`` = 512 x 424,
  ``row_step`` = 32 * width, ``is_dense`` false, NaN xyz where the depth was 0;
* an unorganised xyz-only cloud (point_step 12, height 1), used for person clouds.

``rgb`` follows PCL's packing: the uint32 ``0x00RRGGBB`` reinterpreted as float32, little-endian,
so the bytes at offsets 16, 17, 18, 19 are B, G, R, 0. (Readers here ignore the top byte:
iai_kinect2 sets PCL's alpha to 255, so real Kinect clouds carry ``0xFFRRGGBB``.)

:class:`PointFields` describes a layout; ``fields.to_msgs(PointField)`` turns it into the
``fields`` list of a message for any message class taking ``name, offset, datatype, count``
keywords (rosbags' typestore classes and rclpy's ``sensor_msgs.msg.PointField`` both do).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np

#: sensor_msgs/PointField datatype constants used here.
FLOAT32 = 7
UINT32 = 6

ORGANISED_POINT_STEP = 32
XYZ_POINT_STEP = 12
RGB_OFFSET = 16

_F32 = np.dtype("<f4")
_U32 = np.dtype("<u4")


class PointCloudError(ValueError):
    """A cloud payload or array does not fit the layout asked for."""


class FieldSpec(NamedTuple):
    """One sensor_msgs/PointField: name, byte offset, datatype constant, element count."""

    name: str
    offset: int
    datatype: int = FLOAT32
    count: int = 1


@dataclass(frozen=True)
class PointFields:
    """A point layout: its fields and its point_step (bytes per point)."""

    fields: tuple[FieldSpec, ...]
    point_step: int

    @property
    def names(self) -> tuple[str, ...]:
        """The field names, in layout order."""
        return tuple(f.name for f in self.fields)

    def offset(self, name: str) -> int:
        """Byte offset of field ``name``.

        Raises:
            KeyError: no field of that name.
        """
        for f in self.fields:
            if f.name == name:
                return f.offset
        raise KeyError(name)

    def row_step(self, width: int) -> int:
        """Bytes per row of a cloud ``width`` points wide (no row padding)."""
        return self.point_step * int(width)

    def to_msgs(self, factory: Callable[..., Any]) -> list[Any]:
        """Build message objects, ``factory(name=, offset=, datatype=, count=)`` per field.

        Args:
            factory: a PointField message class (rosbags typestore or rclpy) or any callable
                taking those four keywords.
        """
        return [
            factory(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
            for f in self.fields
        ]


_ORGANISED = PointFields(
    (FieldSpec("x", 0), FieldSpec("y", 4), FieldSpec("z", 8), FieldSpec("rgb", RGB_OFFSET)),
    ORGANISED_POINT_STEP,
)
_XYZ = PointFields((FieldSpec("x", 0), FieldSpec("y", 4), FieldSpec("z", 8)), XYZ_POINT_STEP)


def organised_fields() -> PointFields:
    """The iai_kinect2 organised layout: x y z at 0 4 8, rgb at 16, point_step 32."""
    return _ORGANISED


def xyz_fields() -> PointFields:
    """The xyz-only layout: x y z float32 at 0 4 8, point_step 12."""
    return _XYZ


def pack_rgb(bgr: np.ndarray) -> np.ndarray:
    """PCL-packed colours: uint32 ``0x00RRGGBB`` per pixel, same leading shape as ``bgr``.

    Args:
        bgr: (..., 3) uint8, channel order blue, green, red.

    Raises:
        PointCloudError: wrong dtype or last dimension.
    """
    bgr = np.asarray(bgr)
    if bgr.dtype != np.uint8 or bgr.shape[-1:] != (3,):
        raise PointCloudError(f"bgr must be (..., 3) uint8, got {bgr.shape} {bgr.dtype}")
    b = bgr[..., 0].astype(np.uint32)
    g = bgr[..., 1].astype(np.uint32)
    r = bgr[..., 2].astype(np.uint32)
    return (r << 16) | (g << 8) | b


def pack_organised(xyz: np.ndarray, bgr: np.ndarray) -> bytes:
    """Serialise an organised cloud in the iai_kinect2 layout (see :func:`organised_fields`).

    Args:
        xyz: (H, W, 3) float32 metres, NaN where there is no point.
        bgr: (H, W, 3) uint8 colour registered to the same grid.

    Returns:
        ``H * W * 32`` bytes, row-major (row_step = 32 * W), little-endian, padding zeroed.

    Raises:
        PointCloudError: shapes disagree or are not (H, W, 3), or bgr is not uint8.
    """
    xyz = np.asarray(xyz)
    bgr = np.asarray(bgr)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise PointCloudError(f"xyz must be (H, W, 3), got {xyz.shape}")
    if bgr.shape != xyz.shape:
        raise PointCloudError(f"bgr shape {bgr.shape} differs from xyz shape {xyz.shape}")
    n = xyz.shape[0] * xyz.shape[1]
    words = np.zeros((n, ORGANISED_POINT_STEP // 4), dtype=_U32)
    words.view(_F32)[:, 0:3] = xyz.reshape(n, 3)
    words[:, RGB_OFFSET // 4] = pack_rgb(bgr).reshape(n)
    return words.tobytes()


def pack_xyz(points: np.ndarray) -> bytes:
    """Serialise an unorganised xyz cloud (see :func:`xyz_fields`).

    Args:
        points: (N, 3) coordinates (cast to little-endian float32).

    Returns:
        ``N * 12`` bytes.

    Raises:
        PointCloudError: not (N, 3).
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise PointCloudError(f"points must be (N, 3), got {points.shape}")
    return np.ascontiguousarray(points, dtype=_F32).tobytes()


def _rows(
    data: bytes | bytearray | memoryview | np.ndarray,
    width: int,
    height: int,
    point_step: int,
    row_step: int | None,
) -> np.ndarray:
    """(height, width, point_step) uint8 view of the payload, honouring row padding."""
    width, height, point_step = int(width), int(height), int(point_step)
    row_step = point_step * width if row_step is None else int(row_step)
    if width < 0 or height < 0 or point_step <= 0 or row_step < point_step * width:
        raise PointCloudError(
            f"bad cloud geometry: width {width}, height {height}, point_step {point_step}, "
            f"row_step {row_step}"
        )
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    buf = buf.reshape(-1)
    need = row_step * height
    if buf.size < need:
        raise PointCloudError(
            f"cloud payload has {buf.size} bytes, {need} needed for {height} rows of {row_step}"
        )
    return buf[:need].reshape(height, row_step)[:, : point_step * width].reshape(
        height, width, point_step
    )


def unpack_xyz(
    data: bytes | bytearray | memoryview | np.ndarray,
    width: int,
    height: int,
    point_step: int = ORGANISED_POINT_STEP,
    offsets: tuple[int, int, int] = (0, 4, 8),
    *,
    row_step: int | None = None,
) -> np.ndarray:
    """xyz of a cloud payload as (height, width, 3) float32.

    A zero-copy (read-only, if ``data`` is bytes) view when x, y, z are consecutive and 4-byte
    aligned (both layouts here); a copy otherwise.

    Args:
        data: the message's ``data`` bytes.
        width, height: the message's width and height (height 1 for unorganised clouds).
        point_step: bytes per point.
        offsets: byte offsets of x, y, z (little-endian float32 each).
        row_step: bytes per row; ``None`` means ``point_step * width``.

    Raises:
        PointCloudError: the payload is shorter than the geometry says, or a field does not fit
            in point_step.
    """
    ox, oy, oz = (int(o) for o in offsets)
    if min(ox, oy, oz) < 0 or max(ox, oy, oz) + 4 > int(point_step):
        raise PointCloudError(f"xyz offsets {offsets} do not fit point_step {point_step}")
    rows = _rows(data, width, height, point_step, row_step)
    if oy == ox + 4 and oz == ox + 8:
        block = rows[:, :, ox : ox + 12]
        aligned = (
            ox % 4 == 0
            and int(point_step) % 4 == 0
            and block.strides[0] % 4 == 0
            and block.__array_interface__["data"][0] % 4 == 0
        )
        if aligned:
            return block.view(_F32)  # (H, W, 3), strides (row_step, point_step, 4)
        return np.ascontiguousarray(block).view(_F32)
    out = np.empty((rows.shape[0], rows.shape[1], 3), dtype=np.float32)
    for i, o in enumerate((ox, oy, oz)):
        out[..., i] = np.ascontiguousarray(rows[:, :, o : o + 4]).view(_F32)[..., 0]
    return out


def unpack_rgb(
    data: bytes | bytearray | memoryview | np.ndarray,
    width: int,
    height: int,
    point_step: int = ORGANISED_POINT_STEP,
    offset: int = RGB_OFFSET,
    *,
    row_step: int | None = None,
) -> np.ndarray:
    """Colours of a PCL-packed ``rgb`` field as (height, width, 3) uint8, **bgr** order.

    A zero-copy (read-only, if ``data`` is bytes) view: the little-endian bytes of ``0x??RRGGBB``
    are B, G, R, ?; the top (alpha) byte is ignored.

    Args:
        data: the message's ``data`` bytes.
        width, height: the message's width and height.
        point_step: bytes per point.
        offset: byte offset of the rgb field.
        row_step: bytes per row; ``None`` means ``point_step * width``.

    Raises:
        PointCloudError: the payload is shorter than the geometry says, or the field does not fit.
    """
    offset = int(offset)
    if offset < 0 or offset + 4 > int(point_step):
        raise PointCloudError(f"rgb offset {offset} does not fit point_step {point_step}")
    rows = _rows(data, width, height, point_step, row_step)
    return rows[:, :, offset : offset + 3]
