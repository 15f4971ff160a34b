"""image_transport's compressed images (sensor_msgs/CompressedImage payloads), ROS-free.

Workcell bags are usually recorded through image_transport (four Kinects' raw SD streams are
about 40 MB/s). A ``CompressedImage`` is a header, a ``format`` string and ``data`` bytes; what
the two mean is the convention of the publishing plugin, which this module follows (read from
image_transport_plugins' sources, ROS 2 Jazzy):

* ``compressed`` (topic ``<image>/compressed``, compressed_image_transport): ``data`` is a whole
  JPEG or PNG file; ``format`` is ``"<encoding>; <jpeg|png> compressed <target>"``, e.g.
  ``"bgr8; jpeg compressed bgr8"``: the raw image's encoding, the codec, and the channel order
  the file holds (colour is always stored as ``bgr8``). Older publishers wrote just ``"jpeg"``
  or ``"png"``.
* ``compressedDepth`` (topic ``<image>/compressedDepth``, compressed_depth_image_transport):
  ``data`` is a 12-byte configuration header, then a PNG file. The header is the C struct
  ``{int32 format; float depthParam[2];}`` in the host's (little-endian) byte order: ``format``
  is 0 (``INV_DEPTH``); ``depthParam`` are the inverse-depth quantisation ``a, b`` of a 32FC1
  image (metres ``= a / (v - b)`` for a stored value ``v > 0``, 0 = no depth) and are not used
  for 16UC1 (the PNG holds the millimetres themselves; iai_kinect2's bridge leaves them
  uninitialised). ``format`` is ``"16UC1; compressedDepth png"`` (``"16UC1; compressedDepth"``
  from older publishers and from kinect2_bridge). The publisher zeroes 16UC1 depth beyond
  ``depth_max`` (10 m by default); below that, PNG is lossless. The ``rvl`` codec of newer
  publishers is not read here (a clear error says so).

:func:`encode_colour` / :func:`decode_colour` and :func:`encode_depth` / :func:`decode_depth`
turn numpy images into ``(format, data)`` and back with OpenCV (``cv2.imencode`` /
``cv2.imdecode``); :func:`decode_compressed` picks by the format string. Anything that is not such a
payload (truncated data, a format string of another transport or codec, a wrong header, a size
or channel count other than expected) raises :class:`CompressedImageError` saying what.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import cv2
import numpy as np

#: image_transport's transport names, also the last topic component (``<image>/<transport>``)
COLOUR_TRANSPORT = "compressed"
DEPTH_TRANSPORT = "compressedDepth"

#: compressed_depth_image_transport's ConfigHeader: int32 format, float depthParam[2]
DEPTH_HEADER = struct.Struct("<iff")
#: its ``compressionFormat`` values: UNDEFINED = -1, INV_DEPTH = 0
INV_DEPTH = 0

#: kinect2_bridge's defaults (jpeg_quality 90, png_level 1: what a Kinect v2 workcell records;
#: image_transport's own are jpeg_quality 95, png_level 3 for colour and 9 for depth, which costs
#: about 260 ms a 512x424 depth image here for 7% fewer bytes than level 1) and
#: compressed_depth_image_transport's depth_max (10 m)
JPEG_QUALITY = 90
COLOUR_PNG_LEVEL = 1
DEPTH_PNG_LEVEL = 1
DEPTH_MAX_M = 10.0

_JPEG_MAGIC = b"\xff\xd8\xff"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_PNG_END = b"IEND\xaeB`\x82"


class CompressedImageError(ValueError):
    """A CompressedImage payload cannot be decoded (or an image cannot be encoded); the text
    says what is wrong."""


class Compressed(NamedTuple):
    """A CompressedImage's ``format`` string and ``data`` bytes."""

    format: str
    data: bytes


def _split(fmt: str) -> tuple[str, str]:
    """``"bgr8; jpeg compressed bgr8"`` -> ``("bgr8", "jpeg compressed bgr8")``; no ``;``: ``("", fmt)``."""
    head, sep, tail = fmt.partition(";")
    return (head.strip(), tail.strip()) if sep else ("", fmt.strip())


def is_depth_format(fmt: str) -> bool:
    """Whether a format string is compressed_depth_image_transport's (``... compressedDepth ...``)."""
    return DEPTH_TRANSPORT in fmt


def _as_bytes(data) -> np.ndarray:
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8)
    return np.frombuffer(data, np.uint8)


def _check_shape(arr: np.ndarray, shape: tuple[int, int] | None, what: str) -> None:
    if shape is not None and arr.shape[:2] != tuple(shape):
        raise CompressedImageError(f"{what} is {arr.shape[1]}x{arr.shape[0]}, expected {shape[1]}x{shape[0]}")


def _file_codec(buf: np.ndarray) -> str | None:
    head = buf[:8].tobytes()
    if head.startswith(_JPEG_MAGIC):
        return "jpeg"
    if head == _PNG_MAGIC:
        return "png"
    return None


def _check_complete(buf: np.ndarray, codec: str, what: str) -> None:
    """libjpeg decodes a truncated JPEG into a grey-filled image without failing: a file must
    end with its end marker (JPEG EOI, PNG IEND)."""
    tail = buf[-16:].tobytes()
    if codec == "jpeg" and b"\xff\xd9" not in tail:
        raise CompressedImageError(f"{what}: truncated JPEG (no end-of-image marker; {buf.size} bytes)")
    if codec == "png" and _PNG_END not in tail:
        raise CompressedImageError(f"{what}: truncated PNG (no IEND chunk; {buf.size} bytes)")


def _imdecode(buf: np.ndarray, codec: str, what: str) -> np.ndarray:
    _check_complete(buf, codec, what)
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise CompressedImageError(f"{what}: {codec.upper()} data does not decode: {str(exc).strip()}") from None
    if img is None or img.size == 0:
        raise CompressedImageError(f"{what}: {codec.upper()} data does not decode ({buf.size} bytes, corrupt)")
    return img


# ------------------------------------------------------------------------------ colour
def encode_colour(bgr: np.ndarray, codec: str = "jpeg", *, quality: int = JPEG_QUALITY,
                  png_level: int = COLOUR_PNG_LEVEL) -> Compressed:
    """A colour image as image_transport's ``compressed`` transport publishes it.

    Args:
        bgr: (H, W, 3) uint8, blue-green-red (the ``bgr8`` encoding).
        codec: ``"jpeg"`` (lossy, ``quality`` 1-100) or ``"png"`` (lossless, ``png_level`` 0-9).

    Returns:
        ``("bgr8; <codec> compressed bgr8", file bytes)``.

    Raises:
        CompressedImageError: not (H, W, 3) uint8, an unknown codec or a setting out of range.
    """
    a = np.asarray(bgr)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or a.size == 0:
        raise CompressedImageError(f"colour must be a non-empty (H, W, 3) uint8 array, got {a.dtype.name} {a.shape}")
    if codec == "jpeg":
        if not 1 <= quality <= 100:
            raise CompressedImageError(f"JPEG quality must be 1-100, got {quality}")
        params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    elif codec == "png":
        if not 0 <= png_level <= 9:
            raise CompressedImageError(f"PNG level must be 0-9, got {png_level}")
        params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)]
    else:
        raise CompressedImageError(f"unknown colour codec {codec!r} (jpeg or png)")
    ok, buf = cv2.imencode("." + ("jpg" if codec == "jpeg" else "png"), np.ascontiguousarray(a), params)
    if not ok:
        raise CompressedImageError(f"OpenCV could not encode a {a.shape[1]}x{a.shape[0]} image as {codec}")
    return Compressed(f"bgr8; {codec} compressed bgr8", buf.tobytes())


def decode_colour(fmt: str, data, shape: tuple[int, int] | None = None) -> np.ndarray:
    """The (H, W, 3) uint8 bgr pixels of a ``compressed`` colour payload.

    Args:
        fmt: the message's ``format`` (``"bgr8; jpeg compressed bgr8"``, ``"rgb8; png compressed
            bgr8"``, legacy ``"jpeg"`` / ``"png"`` ...).
        data: the message's ``data`` (bytes or a uint8 array).
        shape: (H, W) the image must have (e.g. from camera_info), or None.

    Raises:
        CompressedImageError: a compressedDepth or unknown format string, a codec other than the
            file's, truncated or corrupt data, not three channels, or another size than ``shape``.
    """
    if is_depth_format(fmt):
        raise CompressedImageError(f"format {fmt!r} is a compressedDepth (depth) payload, not a colour image")
    encoding, comp = _split(fmt)
    words = comp.split()
    declared = words[0].lower() if words else ""
    if declared not in ("jpeg", "png") or (encoding and (len(words) < 2 or words[1] != "compressed")):
        raise CompressedImageError(f"unsupported compressed format {fmt!r} (expected e.g. 'bgr8; jpeg compressed "
                                   "bgr8' or 'bgr8; png compressed bgr8')")
    buf = _as_bytes(data)
    found = _file_codec(buf)
    if found is None:
        raise CompressedImageError(f"format {fmt!r} but the data is not a {declared.upper()} file "
                                   f"({buf.size} bytes starting {buf[:4].tobytes().hex() or 'with nothing'})")
    if found != declared:
        raise CompressedImageError(f"format {fmt!r} but the data is a {found.upper()} file")
    img = _imdecode(buf, found, f"format {fmt!r}")
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        ch = 1 if img.ndim == 2 else img.shape[2]
        raise CompressedImageError(f"format {fmt!r}: decoded {ch} channel(s) of {img.dtype.name}, expected 3 of "
                                   "uint8 (a colour image)")
    target = words[2] if len(words) > 2 else "bgr8"
    if encoding and not target.startswith("bgr"):
        img = img[..., ::-1]  # stored in rgb order: back to bgr
    _check_shape(img, shape, f"format {fmt!r}: image")
    return np.ascontiguousarray(img)


# ------------------------------------------------------------------------------ depth
def encode_depth(depth_mm: np.ndarray, *, png_level: int = DEPTH_PNG_LEVEL,
                 depth_max_m: float = DEPTH_MAX_M) -> Compressed:
    """A 16UC1 depth image (millimetres, 0 = no depth) as image_transport's ``compressedDepth``
    publishes it: depth beyond ``depth_max_m`` zeroed, the 12-byte header (``INV_DEPTH``,
    depthParam 0, 0), the 16-bit PNG.

    Returns:
        ``("16UC1; compressedDepth png", header + PNG bytes)``.

    Raises:
        CompressedImageError: not a non-empty (H, W) uint16 array, or a setting out of range.
    """
    a = np.asarray(depth_mm)
    if a.dtype != np.uint16 or a.ndim != 2 or a.size == 0:
        raise CompressedImageError(f"depth must be a non-empty (H, W) uint16 array (mm), got {a.dtype.name} {a.shape}")
    if not 0 <= png_level <= 9:
        raise CompressedImageError(f"PNG level must be 0-9, got {png_level}")
    if not depth_max_m > 0:
        raise CompressedImageError(f"depth_max must be > 0 m, got {depth_max_m}")
    limit = int(depth_max_m * 1000.0)
    a = np.where(a > limit, np.uint16(0), a) if limit < 65535 and (a > limit).any() else np.ascontiguousarray(a)
    ok, buf = cv2.imencode(".png", a, [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)])
    if not ok:
        raise CompressedImageError(f"OpenCV could not encode a {a.shape[1]}x{a.shape[0]} depth image as PNG")
    return Compressed(f"16UC1; {DEPTH_TRANSPORT} png", DEPTH_HEADER.pack(INV_DEPTH, 0.0, 0.0) + buf.tobytes())


def decode_depth(fmt: str, data, shape: tuple[int, int] | None = None) -> tuple[np.ndarray, str]:
    """The pixels of a ``compressedDepth`` payload and their encoding.

    Args:
        fmt: the message's ``format`` (``"16UC1; compressedDepth png"``, ``"16UC1;
            compressedDepth"``, ``"32FC1; compressedDepth png"``).
        data: the message's ``data``: the 12-byte header, then the PNG.
        shape: (H, W) the image must have, or None.

    Returns:
        ``(depth, "16UC1")`` with (H, W) uint16 millimetres, or ``(depth, "32FC1")`` with (H, W)
        float32 metres (NaN = no depth), undoing the header's inverse-depth quantisation.

    Raises:
        CompressedImageError: not a compressedDepth format (or an ``rvl`` one), data no longer
            than the header, a header whose format is not ``INV_DEPTH`` (or, for 32FC1, unusable
            quantisation), no PNG after it, truncated or corrupt PNG data, not one 16-bit
            channel, or another size than ``shape``.
    """
    if not is_depth_format(fmt):
        raise CompressedImageError(f"format {fmt!r} is not a compressedDepth payload (expected e.g. '16UC1; "
                                   "compressedDepth png')")
    encoding, comp = _split(fmt)
    words = comp.split()
    codec = words[1].lower() if len(words) > 1 else "png"
    if words[:1] != [DEPTH_TRANSPORT] or codec != "png":
        raise CompressedImageError(f"unsupported compressedDepth format {fmt!r} (only png is read; record with "
                                   "the compressedDepth png codec)")
    if encoding not in ("16UC1", "mono16", "32FC1"):
        raise CompressedImageError(f"format {fmt!r}: depth encoding {encoding or '(none)'!r}, expected 16UC1 or 32FC1")
    buf = _as_bytes(data)
    n = DEPTH_HEADER.size
    if buf[:8].tobytes() == _PNG_MAGIC:
        raise CompressedImageError(f"format {fmt!r}: the data starts with a PNG signature, without the "
                                   f"{n}-byte compressedDepth config header")
    if buf.size <= n:
        raise CompressedImageError(f"format {fmt!r}: truncated: {buf.size} bytes, not more than the {n}-byte "
                                   "config header")
    kind, qa, qb = DEPTH_HEADER.unpack(buf[:n].tobytes())
    if kind != INV_DEPTH:
        raise CompressedImageError(f"format {fmt!r}: config header format {kind}, expected {INV_DEPTH} (INV_DEPTH): "
                                   "not a compressedDepth header")
    png = buf[n:]
    if png[:8].tobytes() != _PNG_MAGIC:
        raise CompressedImageError(f"format {fmt!r}: no PNG after the {n}-byte config header (bytes "
                                   f"{png[:4].tobytes().hex()}...)")
    img = _imdecode(png, "png", f"format {fmt!r}")
    if img.ndim != 2 or img.dtype != np.uint16:
        ch = 1 if img.ndim == 2 else img.shape[2]
        raise CompressedImageError(f"format {fmt!r}: PNG has {ch} channel(s) of {img.dtype.name}, expected one "
                                   "16-bit channel")
    _check_shape(img, shape, f"format {fmt!r}: depth image")
    if encoding != "32FC1":
        return img, "16UC1"
    if not (np.isfinite(qa) and np.isfinite(qb)) or qa == 0.0:
        raise CompressedImageError(f"format {fmt!r}: config header quantisation ({qa}, {qb}) is unusable")
    v = img.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        metres = np.where(img > 0, np.float32(qa) / (v - np.float32(qb)), np.float32(np.nan)).astype(np.float32)
    return metres, "32FC1"


def depth_millimetres(depth: np.ndarray, encoding: str) -> np.ndarray:
    """(H, W) uint16 millimetres (0 = no depth) of a decoded depth image: 16UC1 as it is, 32FC1
    metres rounded (NaN, non-positive or beyond 65.535 m: 0)."""
    if encoding != "32FC1":
        return depth
    mm = np.rint(np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0) * 1000.0)
    return np.where((mm > 0) & (mm <= 65535), mm, 0).astype(np.uint16)


def decode_compressed(fmt: str, data, shape: tuple[int, int] | None = None) -> tuple[np.ndarray, str]:
    """Any CompressedImage payload by its format string: ``(depth, "16UC1" | "32FC1")`` for
    compressedDepth (:func:`decode_depth`), else ``(bgr, "bgr8")`` (:func:`decode_colour`).

    Raises:
        CompressedImageError: as the two decoders.
    """
    if is_depth_format(fmt):
        return decode_depth(fmt, data, shape)
    return decode_colour(fmt, data, shape), "bgr8"
