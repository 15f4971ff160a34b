"""numpy <-> rclpy messages: the one place the node graph converts between them.

Everything here is validated: a message that does not fit raises :class:`MessageError`, whose
text names the topic and what is wrong (encoding, size, layout), so a node can log one line and
drop the message::

    try:
        depth = msgs.image_to_array(msg, topic, encodings=("16UC1",))
    except msgs.MessageError as exc:
        self.get_logger().warning(str(exc), throttle_duration_sec=5.0)
        return

Conversions (DESIGN, "Frames and units" and "Node graph and topics"):

* stamps: ``int`` nanoseconds <-> ``builtin_interfaces/Time``;
* ``sensor_msgs/Image``: 16UC1 / mono16 <-> (H, W) uint16, mono8 / 8UC1 <-> (H, W) uint8,
  bgr8 / 8UC3 <-> (H, W, 3) uint8 (rgb8 is read in bgr order too);
* ``sensor_msgs/CameraInfo`` <-> :class:`~fivesix_tracking.camera.Intrinsics` (rectified:
  plumb_bob with zero distortion, R = I, P = [K | 0]);
* ``sensor_msgs/PointCloud2`` <-> xyz float32, (N, 3) unorganised or (H, W, 3) organised, in the
  layouts of :mod:`fivesix_tracking.pointcloud`; read in any layout with little-endian float32
  x, y, z; an empty cloud is valid (a camera that sees nobody); :func:`cloud_to_points` gives the
  finite points and counts the NaN/inf ones it leaves out (invalid pixels of a Kinect cloud are
  NaN: not an error), :func:`check_frame` checks the header's frame;
* ground truth: (9, 3) joints <-> ``geometry_msgs/PoseArray``, (9,) observed flags <->
  ``sensor_msgs/JointState``; the tracker's joints use the same PoseArray (NaN = missing);
* ``visualization_msgs/Marker``: cylinders (DESIGN: scale.x = scale.y = diameter, scale.z =
  length, pose at the midpoint, z along the bone), spheres, boxes, DELETE markers;
* ``std_msgs/String`` holding one JSON object (``/fivesix/status``);
* ``diagnostic_msgs/DiagnosticArray`` from plain dicts of values;
* ``moveit_msgs/CollisionObject`` (only when ``moveit_msgs`` imports:
  :func:`moveit_available`) with ``shape_msgs/SolidPrimitive`` cylinders [height, radius] and
  boxes [x, y, z].

Speed (shared/ROS_NOTES.md): message ``data`` is always assigned ``bytes`` (``arr.tobytes()``),
never an ndarray (element by element, far slower: measured there); decoding returns read-only zero-copy
views into the message buffer where the layout allows: copy before modifying.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseArray
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from shape_msgs.msg import SolidPrimitive
from std_msgs.msg import Header, String

from ..camera import Intrinsics, intrinsics_from_camera_info
from ..joints import JOINT_NAMES
from ..pointcloud import (
    FLOAT32,
    PointCloudError,
    organised_fields,
    pack_organised,
    pack_xyz,
    unpack_rgb,
    unpack_xyz,
    xyz_fields,
)

NS_PER_S = 1_000_000_000
_MAX_SEC = 2**31 - 1

#: encoding -> (little-endian dtype, channels, stored in rgb order)
IMAGE_ENCODINGS: dict[str, tuple[np.dtype, int, bool]] = {
    "16UC1": (np.dtype("<u2"), 1, False),
    "mono16": (np.dtype("<u2"), 1, False),
    "mono8": (np.dtype("u1"), 1, False),
    "8UC1": (np.dtype("u1"), 1, False),
    "bgr8": (np.dtype("u1"), 3, False),
    "8UC3": (np.dtype("u1"), 3, False),
    "rgb8": (np.dtype("u1"), 3, True),
}


class MessageError(ValueError):
    """A message or array does not fit the conversion; the text names the topic and the problem."""


# ------------------------------------------------------------------------------------- stamps
def ns_to_stamp(ns: int, topic: str = "?") -> Time:
    """``builtin_interfaces/Time`` of a nanosecond count.

    Raises:
        MessageError: negative, or beyond int32 seconds.
    """
    ns = int(ns)
    sec, nanosec = divmod(ns, NS_PER_S)
    if ns < 0 or sec > _MAX_SEC:
        raise MessageError(f"{topic}: stamp {ns} ns out of range (need 0 <= stamp < 2**31 s)")
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def make_header(stamp_ns: int, frame_id: str, topic: str = "?") -> Header:
    """``std_msgs/Header`` with the stamp and frame.

    Raises:
        MessageError: as :func:`ns_to_stamp`.
    """
    return Header(stamp=ns_to_stamp(stamp_ns, topic), frame_id=frame_id)


def header_ns(msg) -> int:
    """Nanoseconds of ``msg.header.stamp``."""
    return stamp_to_ns(msg.header.stamp)


# ------------------------------------------------------------------------------------- images
def array_to_image(
    arr: np.ndarray, encoding: str, stamp_ns: int, frame_id: str, topic: str = "?"
) -> Image:
    """A ``sensor_msgs/Image`` of an array (little-endian, no row padding).

    Args:
        arr: (H, W) uint16 for 16UC1/mono16, (H, W) uint8 for mono8/8UC1, (H, W, 3) uint8 for
            bgr8/8UC3 (channels as given: pass bgr for bgr8).
        encoding: one of :data:`IMAGE_ENCODINGS` except rgb8 (we publish bgr8).
        stamp_ns, frame_id: the header.
        topic: named in errors.

    Raises:
        MessageError: unsupported encoding, or dtype/shape not what the encoding needs.
    """
    spec = IMAGE_ENCODINGS.get(encoding)
    if spec is None or spec[2]:
        raise MessageError(
            f"{topic}: cannot publish image encoding {encoding!r} "
            f"(supported: {', '.join(e for e, s in IMAGE_ENCODINGS.items() if not s[2])})"
        )
    dtype, channels, _ = spec
    a = np.asarray(arr)
    want_ndim = 2 if channels == 1 else 3
    if a.dtype.kind != dtype.kind or a.dtype.itemsize != dtype.itemsize or a.ndim != want_ndim or (
        channels > 1 and a.shape[2] != channels
    ):
        shape = "(H, W)" if channels == 1 else f"(H, W, {channels})"
        raise MessageError(
            f"{topic}: {encoding} needs a {dtype.name} array of shape {shape}, "
            f"got {a.dtype.name} {a.shape}"
        )
    h, w = a.shape[:2]
    msg = Image()
    msg.header = make_header(stamp_ns, frame_id, topic)
    msg.height = h
    msg.width = w
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = w * channels * dtype.itemsize
    msg.data = np.ascontiguousarray(a, dtype=dtype).tobytes()
    return msg


def image_to_array(
    msg: Image,
    topic: str = "?",
    *,
    encodings: Iterable[str] | None = None,
    shape: tuple[int, int] | None = None,
) -> np.ndarray:
    """The pixels of a ``sensor_msgs/Image``, honouring row padding and byte order.

    Args:
        msg: the message.
        topic: named in errors.
        encodings: accepted encodings (default: all of :data:`IMAGE_ENCODINGS`).
        shape: expected (height, width), e.g. the depth grid a colour image must match.

    Returns:
        (H, W) or (H, W, 3) array (rgb8 reordered to bgr); a read-only view where possible.

    Raises:
        MessageError: encoding not accepted, size not the expected one, empty image, or
            step/data too short for the geometry (truncated data).
    """
    accepted = tuple(IMAGE_ENCODINGS) if encodings is None else tuple(encodings)
    enc = msg.encoding
    spec = IMAGE_ENCODINGS.get(enc)
    if spec is None or enc not in accepted:
        raise MessageError(
            f"{topic}: image encoding {enc!r} not accepted (expected {', '.join(accepted)})"
        )
    dtype, channels, rgb = spec
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0:
        raise MessageError(f"{topic}: empty {enc} image ({w}x{h})")
    if shape is not None and (h, w) != tuple(shape):
        raise MessageError(
            f"{topic}: {enc} image is {w}x{h}, expected {shape[1]}x{shape[0]}"
        )
    row = w * channels * dtype.itemsize
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if step < row or buf.size < step * h:
        raise MessageError(
            f"{topic}: {enc} image {w}x{h} needs step >= {row} and {row + step * (h - 1)} bytes, "
            f"got step {step} and {buf.size} bytes"
        )
    if dtype.itemsize > 1 and msg.is_bigendian:
        dtype = dtype.newbyteorder(">")
    arr = buf[: step * h].reshape(h, step)[:, :row]
    if dtype.itemsize > 1 and step % dtype.itemsize:
        arr = np.ascontiguousarray(arr)  # a view cannot be reinterpreted across odd row steps
    arr = arr.view(dtype)
    arr = arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)
    if dtype.byteorder == ">":
        arr = arr.astype(dtype.newbyteorder("="))
    if rgb:
        arr = arr[..., ::-1]
    return arr


# -------------------------------------------------------------------------------- camera info
def intrinsics_to_camera_info(
    intr: Intrinsics, stamp_ns: int, frame_id: str, topic: str = "?"
) -> CameraInfo:
    """``sensor_msgs/CameraInfo`` of rectified intrinsics (zero distortion, R = I, P = [K | 0]).

    Raises:
        MessageError: as :func:`ns_to_stamp`.
    """
    msg = CameraInfo()
    msg.header = make_header(stamp_ns, frame_id, topic)
    msg.height = int(intr.height)
    msg.width = int(intr.width)
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def camera_info_to_intrinsics(msg: CameraInfo, topic: str = "?") -> Intrinsics:
    """Intrinsics from K, width and height (and D when it is 5 long).

    Raises:
        MessageError: K not 9 long, fx/fy not positive, or an empty image size.
    """
    try:
        return intrinsics_from_camera_info(msg)
    except ValueError as e:
        raise MessageError(f"{topic}: {e}") from None


# -------------------------------------------------------------------------------- point clouds
def xyz_to_cloud(
    xyz: np.ndarray,
    stamp_ns: int,
    frame_id: str,
    topic: str = "?",
    *,
    bgr: np.ndarray | None = None,
) -> PointCloud2:
    """``sensor_msgs/PointCloud2`` of xyz coordinates (metres).

    Args:
        xyz: (N, 3) -> unorganised xyz cloud (height 1, point_step 12); (H, W, 3) -> organised,
            in the iai_kinect2 layout (point_step 32, packed rgb at 16) when ``bgr`` is given,
            else xyz-only (point_step 12). NaN marks no point.
        stamp_ns, frame_id: the header.
        topic: named in errors.
        bgr: (H, W, 3) uint8 colours for an organised cloud.

    Raises:
        MessageError: wrong shapes, or ``bgr`` with an unorganised cloud.
    """
    a = np.asarray(xyz)
    try:
        if a.ndim == 2 and a.shape[1] == 3:
            if bgr is not None:
                raise MessageError(f"{topic}: colour needs an organised (H, W, 3) cloud")
            spec, h, w, data = xyz_fields(), 1, a.shape[0], pack_xyz(a)
        elif a.ndim == 3 and a.shape[2] == 3:
            h, w = a.shape[:2]
            if bgr is not None:
                spec, data = organised_fields(), pack_organised(a.astype(np.float32, copy=False), bgr)
            else:
                spec, data = xyz_fields(), pack_xyz(a.reshape(-1, 3))
        else:
            raise MessageError(f"{topic}: cloud must be (N, 3) or (H, W, 3), got {a.shape}")
    except PointCloudError as exc:
        raise MessageError(f"{topic}: {exc}") from None
    msg = PointCloud2()
    msg.header = make_header(stamp_ns, frame_id, topic)
    msg.height = h
    msg.width = w
    msg.fields = spec.to_msgs(PointField)
    msg.is_bigendian = False
    msg.point_step = spec.point_step
    msg.row_step = spec.row_step(w)
    msg.data = data
    msg.is_dense = bool(bgr is None and np.isfinite(a).all())
    return msg


#: sensor_msgs/PointField datatype names, for error messages.
POINTFIELD_TYPES = {1: "INT8", 2: "UINT8", 3: "INT16", 4: "UINT16", 5: "INT32", 6: "UINT32", 7: "FLOAT32",
                    8: "FLOAT64"}


def _n_points(msg: PointCloud2) -> int:
    return int(msg.width) * int(msg.height)


def _xyz_offsets(msg: PointCloud2, topic: str) -> tuple[int, int, int]:
    """Byte offsets of x, y, z, checked: little-endian float32 of count 1, within point_step."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        have = ", ".join(repr(f.name) for f in msg.fields) or "none"
        raise MessageError(f"{topic}: cloud has no field {missing[0]!r} (fields: {have})")
    for n in "xyz":
        f = fields[n]
        if f.datatype != FLOAT32 or f.count != 1:
            kind = POINTFIELD_TYPES.get(int(f.datatype), f"datatype {int(f.datatype)}")
            raise MessageError(f"{topic}: cloud field {n!r} is {kind} with count {int(f.count)}, "
                               f"need FLOAT32 with count 1")
    if msg.is_bigendian:
        raise MessageError(f"{topic}: big-endian cloud, need little-endian float32 x y z")
    step = int(msg.point_step)
    for n in "xyz":
        off = int(fields[n].offset)
        if off + 4 > step:
            raise MessageError(f"{topic}: cloud field {n!r} at offset {off} does not fit point_step {step}")
    return tuple(int(fields[n].offset) for n in "xyz")  # type: ignore[return-value]


def cloud_to_xyz(
    msg: PointCloud2, topic: str = "?", *, shape: tuple[int, int] | None = None
) -> np.ndarray:
    """xyz of a ``sensor_msgs/PointCloud2``: (H, W, 3) float32 when organised (height > 1), else
    (N, 3); a read-only zero-copy view for both of our layouts. NaN coordinates are kept as
    they are (an organised Kinect cloud marks the pixels without depth so): see
    :func:`cloud_to_points` for the finite points only.

    An empty cloud (width x height = 0: a camera that sees nobody) is valid whatever its fields
    and point_step, and gives (0, 3) (or (H, 0, 3) / (0, W, 3) when organised).

    Args:
        msg: the message.
        topic: named in errors.
        shape: expected organised (height, width), e.g. the depth grid a Kinect cloud must match.

    Raises:
        MessageError: size not ``shape``; no x/y/z field, one not float32 of count 1 or not
            within point_step, or big-endian data (a bad field layout); a row_step shorter than
            width x point_step, or a payload shorter than height x row_step (truncated data).
    """
    h, w = int(msg.height), int(msg.width)
    if shape is not None and (h, w) != tuple(shape):
        raise MessageError(f"{topic}: expected an organised {shape[1]}x{shape[0]} cloud, got {w}x{h}")
    if h * w == 0:
        return np.zeros((h, w, 3) if h > 1 else (0, 3), np.float32)
    offsets = _xyz_offsets(msg, topic)
    try:
        xyz = unpack_xyz(msg.data, w, h, msg.point_step, offsets, row_step=msg.row_step)
    except PointCloudError as exc:
        raise MessageError(f"{topic}: {exc}") from None
    return xyz if h > 1 else xyz.reshape(-1, 3)


def finite_points(xyz: np.ndarray) -> tuple[np.ndarray, int]:
    """The points of ``xyz`` ((N, 3) or (H, W, 3)) whose three coordinates are finite, as (M, 3),
    and how many were left out (NaN or inf in any coordinate). Without any such point, the
    input itself (reshaped, no copy)."""
    p = np.asarray(xyz).reshape(-1, 3)
    if np.isfinite(p).all():  # the common case, ~20x cheaper than the per-row test below
        return p, 0
    ok = np.isfinite(p).all(axis=1)
    bad = int(len(ok) - np.count_nonzero(ok))
    return np.ascontiguousarray(p[ok]), bad


def check_frame(msg: Any, expected: str, topic: str = "?") -> None:
    """Raise unless ``msg.header.frame_id`` is ``expected`` (an empty frame_id is taken as it).

    Raises:
        MessageError: another frame.
    """
    frame = msg.header.frame_id
    if frame and frame != expected:
        raise MessageError(f"{topic}: frame {frame!r}, expected {expected!r}")


def cloud_to_points(
    msg: PointCloud2, topic: str = "?", *, frame_id: str | None = None
) -> tuple[np.ndarray, int]:
    """The finite points of a cloud (organised or not) as (N, 3) float32, and the number of
    points left out because a coordinate is NaN or inf (:func:`finite_points`). An empty cloud is
    valid: (0, 3) and 0.

    Args:
        msg: the message.
        topic: named in errors.
        frame_id: when given, the frame the cloud must be in (:func:`check_frame`).

    Raises:
        MessageError: as :func:`cloud_to_xyz` and :func:`check_frame`.
    """
    if frame_id is not None:
        check_frame(msg, frame_id, topic)
    return finite_points(cloud_to_xyz(msg, topic))


def cloud_to_bgr(msg: PointCloud2, topic: str = "?") -> np.ndarray:
    """Colours of a cloud's PCL-packed ``rgb`` field, (H, W, 3) uint8 in bgr order.

    Raises:
        MessageError: no ``rgb`` field, or a truncated payload.
    """
    fields = {f.name: f for f in msg.fields}
    if "rgb" not in fields:
        raise MessageError(f"{topic}: cloud has no field 'rgb'")
    try:
        return unpack_rgb(
            msg.data, msg.width, msg.height, msg.point_step, int(fields["rgb"].offset),
            row_step=msg.row_step,
        )
    except PointCloudError as exc:
        raise MessageError(f"{topic}: {exc}") from None


# -------------------------------------------------------------------------------- ground truth
def joints_to_pose_array(
    joints: np.ndarray, stamp_ns: int, frame_id: str = "workcell", topic: str = "?"
) -> PoseArray:
    """``geometry_msgs/PoseArray``, one pose per joint in the order given (DESIGN's joint order
    for the nine), identity orientation; a NaN position is kept as NaN (a missing joint).

    Raises:
        MessageError: not (N, 3).
    """
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 2 or j.shape[1] != 3:
        raise MessageError(f"{topic}: joints must be (N, 3), got {j.shape}")
    msg = PoseArray()
    msg.header = make_header(stamp_ns, frame_id, topic)
    poses = []
    for x, y, z in j.tolist():
        p = Pose()
        p.position.x, p.position.y, p.position.z = x, y, z
        p.orientation.w = 1.0
        poses.append(p)
    msg.poses = poses
    return msg


def pose_array_to_joints(msg: PoseArray, topic: str = "?", n: int | None = len(JOINT_NAMES)) -> np.ndarray:
    """(N, 3) float64 positions of a PoseArray.

    Args:
        n: expected number of poses (``None``: any).

    Raises:
        MessageError: not ``n`` poses.
    """
    if n is not None and len(msg.poses) != n:
        raise MessageError(f"{topic}: expected {n} poses, got {len(msg.poses)}")
    return np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses],
                    dtype=np.float64).reshape(-1, 3)


def observed_to_joint_state(
    observed: Sequence[bool], stamp_ns: int, names: Sequence[str] = JOINT_NAMES, topic: str = "?"
) -> JointState:
    """``sensor_msgs/JointState`` carrying per-joint observed flags: ``name`` = the joint names,
    ``position`` = 1.0 (observed) or 0.0; velocity and effort empty.

    Raises:
        MessageError: flags and names differ in length.
    """
    obs = [bool(x) for x in np.asarray(observed).reshape(-1)]
    if len(obs) != len(names):
        raise MessageError(f"{topic}: {len(obs)} observed flags for {len(names)} joints")
    msg = JointState()
    msg.header = make_header(stamp_ns, "", topic)
    msg.name = list(names)
    msg.position = [1.0 if o else 0.0 for o in obs]
    return msg


def joint_state_to_observed(
    msg: JointState, topic: str = "?", names: Sequence[str] = JOINT_NAMES
) -> np.ndarray:
    """(len(names),) bool observed flags, by joint name.

    Raises:
        MessageError: a name is missing, or names and positions differ in length.
    """
    if len(msg.name) != len(msg.position):
        raise MessageError(f"{topic}: {len(msg.name)} names but {len(msg.position)} positions")
    by_name = dict(zip(msg.name, msg.position))
    missing = [n for n in names if n not in by_name]
    if missing:
        raise MessageError(f"{topic}: no joint {missing[0]!r} in {list(msg.name)}")
    return np.array([by_name[n] > 0.5 for n in names], dtype=bool)


# -------------------------------------------------------------------------------- status (JSON)
def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    return x


def json_string(obj: dict) -> String:
    """``std_msgs/String`` holding ``obj`` as one line of strict JSON (NaN and inf become null,
    numpy scalars and arrays plain numbers and lists)."""
    return String(data=json_text(obj))


def json_text(obj: dict) -> str:
    """``obj`` as one line of strict JSON, as :func:`json_string` publishes it (its keys strings)."""
    import json

    try:  # plain Python values (the status of every frame): no walk over the object first
        return json.dumps(obj, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError):  # numpy values, NaN or inf: converted
        return json.dumps(_jsonable(obj), allow_nan=False, separators=(",", ":"))


def string_json(msg: String, topic: str = "?") -> dict:
    """The JSON object of a ``std_msgs/String``.

    Raises:
        MessageError: not JSON, or not an object.
    """
    import json

    try:
        obj = json.loads(msg.data)
    except ValueError as exc:
        raise MessageError(f"{topic}: not JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise MessageError(f"{topic}: expected a JSON object, got {type(obj).__name__}")
    return obj


# -------------------------------------------------------------------------------- diagnostics
DIAG_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR,
               "stale": DiagnosticStatus.STALE}


def diagnostic_status(name: str, level: str, message: str, values: dict, hardware_id: str = "") -> DiagnosticStatus:
    """One ``DiagnosticStatus``; ``level`` is ok, warn, error or stale; ``values`` become
    key/value strings (floats with up to 4 significant decimals, bools as true/false)."""
    st = DiagnosticStatus()
    st.level = DIAG_LEVELS[level]
    st.name = name
    st.message = message
    st.hardware_id = hardware_id
    kvs = []
    for k, v in values.items():
        if isinstance(v, (bool, np.bool_)):
            text = "true" if v else "false"
        elif isinstance(v, (float, np.floating)):
            text = f"{float(v):.4g}" if np.isfinite(v) else "nan"
        elif isinstance(v, (list, tuple)):
            text = ",".join(str(x) for x in v)
        else:
            text = str(v)
        kvs.append(KeyValue(key=str(k), value=text))
    st.values = kvs
    return st


def diagnostic_array(statuses: Iterable[DiagnosticStatus], stamp_ns: int, topic: str = "/diagnostics") -> DiagnosticArray:
    """A ``DiagnosticArray`` of ``statuses`` stamped ``stamp_ns``."""
    arr = DiagnosticArray()
    arr.header = make_header(stamp_ns, "", topic)
    arr.status = list(statuses)
    return arr


def diagnostic_values(status: DiagnosticStatus) -> dict[str, str]:
    """The key/value pairs of a ``DiagnosticStatus``."""
    return {kv.key: kv.value for kv in status.values}


# -------------------------------------------------------------------------------- MoveIt
_MOVEIT: list = []  # [CollisionObject class or None], resolved once


def moveit_available() -> bool:
    """Whether ``moveit_msgs`` imports (it is not on PyPI: a full ROS 2 install only)."""
    if not _MOVEIT:
        try:
            from moveit_msgs.msg import CollisionObject  # type: ignore[import-not-found]
        except ImportError:
            CollisionObject = None  # noqa: N806
        _MOVEIT.append(CollisionObject)
    return _MOVEIT[0] is not None


def solid_primitive(shape: str, dimensions: Sequence[float]) -> SolidPrimitive:
    """``shape_msgs/SolidPrimitive``: ``cylinder`` with dimensions [height, radius], ``box`` with
    [x, y, z] (metres).

    Raises:
        MessageError: another shape, or the wrong number of dimensions.
    """
    kinds = {"cylinder": (SolidPrimitive.CYLINDER, 2), "box": (SolidPrimitive.BOX, 3)}
    if shape not in kinds:
        raise MessageError(f"unsupported primitive {shape!r} (cylinder or box)")
    kind, n = kinds[shape]
    dims = [float(d) for d in dimensions]
    if len(dims) != n:
        raise MessageError(f"a {shape} needs {n} dimensions, got {dims}")
    p = SolidPrimitive()
    p.type = kind
    p.dimensions = dims
    return p


COLLISION_OPERATIONS = ("add", "move", "remove")


def collision_object(object_id: str, operation: str, stamp_ns: int, frame_id: str, *,
                     shape: str | None = None, dimensions: Sequence[float] = (),
                     position: Sequence[float] = (0.0, 0.0, 0.0),
                     orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0), topic: str = "/collision_object"):
    """A ``moveit_msgs/CollisionObject``: ``add`` one primitive (``shape``, ``dimensions`` as
    :func:`solid_primitive`) at the object pose (``position``, ``orientation`` x y z w; the
    primitive sits at the object's origin), ``move`` the object pose, or ``remove`` it.

    Raises:
        MessageError: moveit_msgs does not import, an unknown operation, or bad dimensions.
    """
    if not moveit_available():
        raise MessageError(f"{topic}: moveit_msgs is not installed")
    if operation not in COLLISION_OPERATIONS:
        raise MessageError(f"{topic}: unknown operation {operation!r} ({', '.join(COLLISION_OPERATIONS)})")
    cls = _MOVEIT[0]
    obj = cls()
    obj.header = make_header(stamp_ns, frame_id, topic)
    obj.id = object_id
    obj.operation = {"add": cls.ADD, "move": cls.MOVE, "remove": cls.REMOVE}[operation]
    if operation == "remove":
        return obj
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(x) for x in position)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(x) for x in orientation)
    obj.pose = pose
    if operation == "add":
        if shape is None:
            raise MessageError(f"{topic}: adding {object_id!r} needs a shape")
        obj.primitives = [solid_primitive(shape, dimensions)]
        identity = Pose()
        identity.orientation.w = 1.0
        obj.primitive_poses = [identity]
    return obj
