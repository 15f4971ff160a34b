"""``segmenter`` (one per camera, ``segmenter_<camera>``): one Kinect's person cloud.

The node holds no detection: it syncs the camera's streams with
:class:`~fivesix_tracking.sync.ApproximateTimeSynchronizer` (thesis 3.1, within a Kinect) and
calls :meth:`~fivesix_tracking.detection.segmenter.PersonSegmenter.segment` (thesis 3.2.1-3.2.2)
on each synced set, as :mod:`fivesix_tracking.pipeline` does offline.

==================================  =================================  ===========  ===========
topic                               type                               stamp        QoS
==================================  =================================  ===========  ===========
in  ``/B/sd/image_depth_rect``      Image 16UC1 (mm)                   -            sensor data
    (``.../compressedDepth``)       (transport compressed:
                                    CompressedImage 16UC1 PNG)
in  ``/B/sd/image_color_rect``      Image bgr8 (colour mode only)      -            sensor data
    (``.../compressed``)            (transport compressed:
                                    CompressedImage JPEG/PNG)
in  ``/B/sd/camera_info``           CameraInfo                         -            sensor data
in  ``/B/sd/points`` (use_points)   PointCloud2 organised              -            sensor data
out ``/B/person/points``            PointCloud2 xyz float32, (N, 3),   the depth    reliable
                                    frame ``B_ir_optical_frame``       image's
out ``/B/person/mask``              Image mono8 0/255 (publish_mask)   the depth's  reliable
out ``/diagnostics``                DiagnosticArray, every             the last     reliable
                                    ``diagnostics_period``             depth's
==================================  =================================  ===========  ===========

``B`` is the camera's ``base_name`` in the camera table. Colour mode syncs depth + colour
(+ points); background mode (street clothes) segments depth alone (+ points). A frame without a
person still publishes an empty cloud, so fusion knows the camera is alive.

Parameters: ``camera`` (the camera's name in the table; the launcher passes it), the camera table
(``/**`` block of the params file), and ``segmenter.*`` (in the ``/**`` block too, since every
``segmenter_<camera>`` node reads it; a ``segmenter_<camera>:`` block after it overrides values
for one camera): ``segmenter.transport``, ``segmenter.use_points``, ``segmenter.publish_mask``,
``segmenter.queue_size``,
``segmenter.max_interval`` (s), ``segmenter.inter_message_lower_bound`` (s: without it, the
ApproximateTime policy can only prove a set best when the next frame arrives, one frame period
of latency), ``segmenter.diagnostics_period`` (s), ``segmenter.log_throttle``
(s) and ``segmenter.detection.<group>.<key>``, every field of
:class:`~fivesix_tracking.detection.config.DetectionConfig` (defaults: the camera's tuned ones,
:meth:`~fivesix_tracking.detection.config.DetectionConfig.for_camera`). ROS parameters are flat,
so a workcell box is 6 numbers ``[xmin, xmax, ymin, ymax, zmin, zmax]`` and ``.nan`` (or
``[.nan]``) switches an optional value off. A wrong value, or a key no node knows, ends the node
at start-up with the key's name and what was expected.

``segmenter.transport`` is image_transport's transport of the two images: ``raw`` (the default,
Images) or ``compressed``, as workcell bags are usually recorded (iai_kinect2 and image_transport
names: depth on ``/B/sd/image_depth_rect/compressedDepth``, 16UC1 PNG after the 12-byte
compressedDepth header, 32FC1 converted to mm; colour on ``/B/sd/image_color_rect/compressed``,
JPEG or PNG; :mod:`fivesix_tracking.compressed_image`). kinect2_bridge's own compressed depth
topic is ``.../image_depth_rect/compressed``: remap it onto ``.../compressedDepth``. A payload
that does not decode is dropped as any bad message is (below); ``decode_ms_mean`` in
``/diagnostics`` is the decoding's time per image.

Segmentation runs in a worker thread on the newest synced set (:class:`LatestWorker`): a set
that arrives while the previous one is still being segmented replaces the one waiting
(``skipped_busy`` in ``/diagnostics``), so an overloaded machine drops frames instead of
publishing ever staler ones.

The inputs are raw subscriptions (:mod:`.raw`: the CDR bytes read through numpy views, no
per-message conversion of the pixels) and the outputs pre-serialized bytes.
``segment_cpu_ms_mean`` in ``/diagnostics`` is the segmentation call's own CPU (thread time).

Bad input never ends the node: bytes that do not decode as the message (truncated, a length
beyond the buffer), a wrong encoding or size, truncated image data, a camera_info
with an invalid K (zero, negative or NaN focal lengths) or size, no camera_info yet, a cloud with a
bad field layout (no float32 x/y/z, a field beyond point_step), truncated or of the wrong size,
a compressed image that does not decode (truncated, a format string of another transport or
codec, a wrong compressedDepth header, the wrong size or channels),
or a segmentation error drops that message with one throttled warning (the count is in the line
and in ``/diagnostics``: ``dropped_bad_messages``). NaN points of the organised cloud are the
Kinect's pixels without depth: no point there, not an error.

Empty depth (issue 15): a depth image (or, with ``use_points``, an organised cloud) with less
than ``segmenter.min_valid_depth`` (2%) of its pixels with depth (all zero; all NaN) is a
blind camera, not one that sees nobody: it is not segmented, no person cloud goes out for it
(fusion then fuses the other cameras and reports this one missing), it is counted
(``dropped_empty_depth``) with a throttled warning, and ``/diagnostics`` says ``depth empty``
at ERROR (WARN for a few such frames between good ones) with ``valid_depth_share`` and
``empty_depth_streak``.

The per-camera stage (camera_info -> segmenter, the stream pairing) is
:class:`~fivesix_tracking.detection.camera_stage.CameraStage`, the offline pipeline's too; the
shared node plumbing is in :mod:`.runtime` and :mod:`.workers`.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter, deque
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2

from . import msgs, raw
from .msgs import MessageError
from .qos import RELIABLE_QOS, SENSOR_QOS
from ..bag.layout import TRANSPORTS
from ..stamp_restart import StampRestart
from .runtime import (FivesixNode, Param, ParameterError, drop_bad_messages, reject_unknown_parameters, run_node,
                      warm_up_kernels)
from .workers import LatestWorker, RateWindow

if TYPE_CHECKING:
    from ..detection.camera_stage import SyncedFrame

NODE_NAME = "segmenter"


def _warm_up_segmentation(config: Any) -> None:
    from ..warm_up import warm_up_segmentation

    warm_up_segmentation(config)
PREFIX = "segmenter."
DETECTION_PREFIX = PREFIX + "detection."
NS_PER_S = 1_000_000_000

PARAMS = (
    Param(PREFIX + "transport", "raw",
          "image_transport of depth and colour: raw (Image) or compressed (.../compressedDepth and .../compressed)",
          check=lambda v: v in TRANSPORTS, expected="raw or compressed"),
    Param(PREFIX + "use_points", False,
          "also sync /B/sd/points and take the person's points from the organised cloud"),
    Param(PREFIX + "publish_mask", True, "publish /B/person/mask (mono8) beside the cloud"),
    Param(PREFIX + "queue_size", 5, "ApproximateTime queue per stream (messages)",
          check=lambda v: v >= 1, expected="an integer >= 1"),
    Param(PREFIX + "max_interval", 0.1, "largest stamp spread of a synced depth/colour set (s)",
          check=lambda v: 0 < v <= 10, expected="seconds in (0, 10]"),
    Param(PREFIX + "inter_message_lower_bound", 0.0,
          "ApproximateTime's inter_message_lower_bound: no two frames of a stream closer than this (s); "
          "lets a set go as soon as it is complete instead of at the next frame (0 = not known)",
          check=lambda v: 0 <= v <= 10, expected="seconds in [0, 10]"),
    Param(PREFIX + "diagnostics_period", 1.0, "seconds between /diagnostics messages",
          check=lambda v: v > 0, expected="seconds > 0"),
    Param(PREFIX + "log_throttle", 5.0, "at most one warning per this many seconds per kind",
          check=lambda v: v >= 0, expected="seconds >= 0"),
    Param(PREFIX + "min_valid_depth", 0.02, "a depth image (or organised cloud) with a smaller share of pixels "
          "with depth is empty: the camera is blind, the frame is not segmented (no person cloud)",
          check=lambda v: 0 <= v < 1, expected="a share in [0, 1)"),
)

#: Optional DetectionConfig fields (None = off) and their flat size: 0 a number, n a list.
OPTIONAL_DETECTION: dict[str, int] = {
    "colour.seed_zone": 6,
    "growing.table_max_height_m": 0,
    "robot.seed_box": 4,
    "robot.base_m": 3,
    "robot.zone": 6,
    "points.workcell_box": 6,
}
#: Workcell boxes ((xmin, xmax), (ymin, ymax), (zmin, zmax)), flat as 6 numbers.
BOX_FIELDS = frozenset(k for k, n in OPTIONAL_DETECTION.items() if n == 6)
DETECTION_SKIP = frozenset({"mode"})  # the camera table's ``segmentation`` decides


# ------------------------------------------------------------------------------ parameter tree
def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def detection_parameters(defaults: Mapping[str, Any]) -> dict[str, Any]:
    """The flat ROS parameters (``group.key`` -> value) of a nested detection config dict
    (:meth:`DetectionConfig.to_dict`): boxes as 6 numbers, an optional value that is off
    (``None``) as NaN (``[nan]`` for a list), integer lists of optional values as doubles (so
    NaN fits). Keys in :data:`DETECTION_SKIP` and ``None`` values of unknown fields are left
    out (no type to declare them with)."""
    out: dict[str, Any] = {}
    for key, v in _flatten(defaults).items():
        if key in DETECTION_SKIP:
            continue
        if key in OPTIONAL_DETECTION:
            n = OPTIONAL_DETECTION[key]
            if v is None:
                v = math.nan if n == 0 else [math.nan]
            elif n == 0:
                v = float(v)
            else:
                v = [float(x) for x in np.asarray(v, dtype=np.float64).reshape(-1)]
        elif v is None:
            continue
        elif isinstance(v, (list, tuple)):
            flat = np.asarray(v).reshape(-1).tolist()
            v = flat if all(isinstance(x, int) and not isinstance(x, bool) for x in flat) else [float(x) for x in flat]
        out[key] = v
    return out


def detection_mapping(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The nested mapping :meth:`DetectionConfig.from_dict` reads, from flat parameter values
    (the inverse of :func:`detection_parameters`): NaN -> ``None``, 6 numbers -> a box.

    Raises:
        ParameterError: a box or an optional list of the wrong length (naming ``prefix + key``).
    """
    nested: dict[str, Any] = {}
    for key, v in values.items():
        if key in OPTIONAL_DETECTION:
            n = OPTIONAL_DETECTION[key]
            if n == 0:
                v = None if isinstance(v, float) and math.isnan(v) else v
            else:
                seq = list(v)
                if len(seq) == 1 and isinstance(seq[0], float) and math.isnan(seq[0]):
                    v = None
                elif len(seq) != n or any(isinstance(x, float) and math.isnan(x) for x in seq):
                    what = ("6 numbers [xmin, xmax, ymin, ymax, zmin, zmax] in metres" if key in BOX_FIELDS
                            else f"{n} numbers")
                    raise ParameterError(f"parameter '{prefix}{key}': expected {what}, or [.nan] for off, got {seq!r}")
                elif key in BOX_FIELDS:
                    v = [seq[0:2], seq[2:4], seq[4:6]]
                else:
                    v = [int(x) if float(x).is_integer() else x for x in seq]
        node = nested
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = v
    return nested


def declare_detection(node: FivesixNode, base: Any, prefix: str = DETECTION_PREFIX) -> Any:
    """Declare ``prefix + group.key`` for every field of the DetectionConfig ``base`` (its values
    are the defaults) and build the config the parameters give.

    Raises:
        ParameterError: a wrong type or value, naming the parameter and what was expected.
    """
    from ..detection.config import DetectionConfig, DetectionError

    flat = detection_parameters(base.to_dict())
    params = [Param(prefix + k, v, f"detection: {k} (see fivesix_tracking.detection.config)")
              for k, v in flat.items()]
    values = vars(node.declare_params(params))
    given = {k[len(prefix):]: v for k, v in values.items()}
    try:
        return DetectionConfig.from_dict(detection_mapping(given, prefix), base, key=prefix.rstrip("."))
    except DetectionError as exc:
        key, _, what = str(exc).partition(": ")
        raise ParameterError(f"parameter '{key}': {what}" if what else str(exc)) from None


# ------------------------------------------------------------------------------ dropped inputs
class Drops:
    """Dropped inputs counted by reason, with one throttled warning per reason."""

    def __init__(self, node: FivesixNode, throttle_s: float) -> None:
        self.node = node
        self.throttle_s = float(throttle_s)
        self.counts: Counter[str] = Counter()
        self._last: dict[str, float] = {}

    def drop(self, reason: str, text: str) -> None:
        """Count one input dropped for ``reason`` and warn with ``text``, at most once per ``throttle_s`` per
        reason."""
        self.counts[reason] += 1
        now = time.monotonic()
        last = self._last.get(reason)
        if last is None or now - last >= self.throttle_s:
            self._last[reason] = now
            self.node.get_logger().warning(f"dropped ({reason}, {self.counts[reason]} so far): {text}")


# ------------------------------------------------------------------------------ the node
class SegmenterNode(FivesixNode):
    """One camera's person segmentation (see the module docstring)."""

    NODE_NAME = NODE_NAME

    def __init__(self, *, context: Context | None = None, cli_args: list[str] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(NODE_NAME, context=context, cli_args=cli_args, **kwargs)
        from ..bag.writer import CameraTopics
        from ..detection.camera_stage import CameraStage
        from ..detection.config import DetectionConfig

        camera = self.declare_params([Param("camera", "", "this segmenter's camera (a name of the table)")]).camera
        self.cameras = self.declare_camera_table()
        names = [c.name for c in self.cameras]
        matches = [c for c in self.cameras if camera in (c.name, c.base_name)] if camera else []
        if not matches:
            raise ParameterError(f"parameter 'camera': expected one of the camera table ({', '.join(names)}), "
                                 f"got {camera!r}")
        self.cam = cam = matches[0]
        p = vars(self.declare_params(PARAMS))
        self.p = SimpleNamespace(**{k[len(PREFIX):]: v for k, v in p.items()})
        base = DetectionConfig.for_camera(cam.name, cam.segmentation, near=cam.near, T_world_cam=cam.T_world_cam)
        self.config = declare_detection(self, base)
        reject_unknown_parameters(self, own_prefixes=(PREFIX,))

        self.colour_mode = cam.segmentation == "colour"
        self.transport = self.p.transport
        self.topics = t = CameraTopics.for_camera(cam.base_name, self.transport)
        self.out_points = f"/{cam.base_name}/person/points"
        self.out_mask = f"/{cam.base_name}/person/mask"
        self.stage = CameraStage(cam, self.config, use_points=self.p.use_points, queue_size=self.p.queue_size,
                                 max_interval_ns=int(self.p.max_interval * NS_PER_S),
                                 inter_message_lower_bound_ns=int(self.p.inter_message_lower_bound * NS_PER_S))
        self.streams = list(self.stage.streams)  # the synced streams, in synchroniser topic order
        self.drops = Drops(self, self.p.log_throttle)
        self.rate = RateWindow()
        self.segment_ms: deque[float] = deque(maxlen=100)
        self.segment_cpu_ms: deque[float] = deque(maxlen=100)  # the core call's own CPU (thread time)
        self.decode_ms: deque[float] = deque(maxlen=100)  # decoding a compressed image
        self.last_status = "waiting"
        self.last_points = 0
        self.last_stamp_ns = 0
        self.restart = StampRestart()  # per stream
        self.empty_streak = 0  # depth images (or clouds) in a row without depth
        self.valid_share = math.nan  # of the newest depth image
        self.last_valid_depth_at: float | None = None  # monotonic

        self.pub_points = self.create_publisher(PointCloud2, self.out_points, RELIABLE_QOS)
        self.pub_mask = self.create_publisher(Image, self.out_mask, RELIABLE_QOS) if self.p.publish_mask else None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        compressed = self.transport == "compressed"
        image_cls = CompressedImage if compressed else Image
        subs = [(CameraInfo, t.camera_info, self.on_info),
                (image_cls, t.depth, self.on_compressed_depth if compressed else self.on_depth)]
        if self.colour_mode:
            subs.append((image_cls, t.color, self.on_compressed_colour if compressed else self.on_colour))
        if self.p.use_points:
            subs.append((PointCloud2, t.points, self.on_points))
        self.worker = LatestWorker(self._segment, f"segment_{cam.name}",
                                   lambda exc: self.drops.drop("error", f"{type(exc).__name__}: {exc}"))
        self._callbacks = [drop_bad_messages(self, topic, cb, self.p.log_throttle) for _, topic, cb in subs]
        warm_up_kernels(self, lambda: _warm_up_segmentation(self.config))  # before the first frame can come
        # raw: the callbacks get the CDR bytes and read them through numpy views (nodes/raw.py)
        self._subs = [self.create_subscription(cls, topic, cb, SENSOR_QOS, raw=True)
                      for (cls, topic, _), cb in zip(subs, self._callbacks)]
        self.create_timer(self.p.diagnostics_period, self.publish_diagnostics)
        self.get_logger().info(
            f"{cam.name}: {cam.segmentation} mode, syncing {' + '.join(self.streams)} "
            f"from /{cam.base_name}/sd/* ({self.transport}: {t.depth}"
            f"{', ' + t.color if self.colour_mode else ''}), publishing {self.out_points}"
            f"{' and ' + self.out_mask if self.pub_mask else ''}")

    # ------------------------------------------------------------------ inputs
    def on_info(self, data: bytes) -> None:
        """A camera_info's CDR bytes (a raw subscription): (re)build the segmenter when the intrinsics are new.

        Raises:
            MessageError: bytes that do not decode, a camera_info that cannot be read or that the
                segmenter rejects (dropped by the caller).
        """
        from ..detection.config import DetectionError

        msg = raw.camera_info(data, self.topics.camera_info)
        intr = msgs.camera_info_to_intrinsics(msg, self.topics.camera_info)
        had = self.stage.intrinsics is not None
        try:
            rebuilt = self.stage.set_info(intr)
        except DetectionError as exc:
            raise MessageError(f"{self.topics.camera_info}: {exc}") from None
        if rebuilt and had:
            self.get_logger().info(f"{self.cam.name}: camera_info changed; segmenter rebuilt")

    def _shape(self, topic: str) -> tuple[int, int]:
        intr = self.stage.intrinsics
        if intr is None:
            raise MessageError(f"{topic}: no camera_info yet on {self.topics.camera_info}")
        return (intr.height, intr.width)

    def _restarted(self, stream: str, stamp: int) -> None:
        back = self.restart.check(stream, stamp)
        if back and self.stage.sync is not None:
            self.get_logger().info(f"{self.cam.name}: {stream} {StampRestart.text(back)}: synchroniser reset")
            self.stage.reset()

    def on_depth(self, data: bytes) -> None:
        """A depth image's CDR bytes (a raw subscription): to the stage (synced, or a frame of its own
        in background mode).

        Raises:
            MessageError: bytes that do not decode, a wrong encoding or size, or no camera_info yet
                (dropped by the caller).
        """
        topic = self.topics.depth
        msg = raw.image(data, topic)
        depth = msgs.image_to_array(msg, topic, encodings=("16UC1", "mono16"), shape=self._shape(topic))
        stamp = msgs.header_ns(msg)
        if not self._has_depth(topic, np.count_nonzero(depth), depth.size):
            return
        self._restarted("depth", stamp)
        self._feed("depth", stamp, depth, msg.header.frame_id or self.cam.frame_id)

    def on_colour(self, data: bytes) -> None:
        """A colour image's CDR bytes (colour mode, a raw subscription): to the stage, to be paired with
        a depth image.

        Raises:
            MessageError: bytes that do not decode, a wrong encoding or size, or no camera_info yet
                (dropped by the caller).
        """
        topic = self.topics.color
        msg = raw.image(data, topic)
        colour = msgs.image_to_array(msg, topic, encodings=("bgr8", "rgb8", "8UC3"), shape=self._shape(topic))
        stamp = msgs.header_ns(msg)
        self._restarted("colour", stamp)
        self._feed("colour", stamp, colour)

    def _decompress(self, data: bytes, topic: str, depth: bool) -> tuple[Any, np.ndarray]:
        """A CompressedImage's CDR bytes -> (the message, its decoded pixels: uint16 mm or bgr8).

        Raises:
            MessageError: bytes that do not decode as the message, a payload that does not decode
                as the transport's image, the wrong size for the camera_info, or no camera_info yet.
        """
        from ..compressed_image import CompressedImageError, decode_colour, decode_depth, depth_millimetres

        msg = raw.compressed_image(data, topic)
        shape = self._shape(topic)
        t0 = time.perf_counter()
        try:
            if depth:
                arr = depth_millimetres(*decode_depth(msg.format, msg.data, shape))
            else:
                arr = decode_colour(msg.format, msg.data, shape)
        except CompressedImageError as exc:
            raise MessageError(f"{topic}: {exc}") from None
        self.decode_ms.append(1000.0 * (time.perf_counter() - t0))
        return msg, arr

    def on_compressed_depth(self, data: bytes) -> None:
        """A compressedDepth image's CDR bytes (transport compressed, a raw subscription): decoded,
        then as :meth:`on_depth`.

        Raises:
            MessageError: see :meth:`_decompress` (dropped by the caller).
        """
        msg, depth = self._decompress(data, self.topics.depth, True)
        stamp = msgs.header_ns(msg)
        self._restarted("depth", stamp)
        self._feed("depth", stamp, depth, msg.header.frame_id or self.cam.frame_id)

    def on_compressed_colour(self, data: bytes) -> None:
        """A compressed colour image's CDR bytes (transport compressed, colour mode): decoded, then
        as :meth:`on_colour`.

        Raises:
            MessageError: see :meth:`_decompress` (dropped by the caller).
        """
        msg, colour = self._decompress(data, self.topics.color, False)
        stamp = msgs.header_ns(msg)
        self._restarted("colour", stamp)
        self._feed("colour", stamp, colour)

    def on_points(self, data: bytes) -> None:
        """An organised cloud's CDR bytes (``use_points``, a raw subscription): to the stage, to be paired
        with a depth image.

        Raises:
            MessageError: bytes that do not decode, a bad layout or size, or no camera_info yet (dropped by the caller).
        """
        topic = self.topics.points
        msg = raw.point_cloud(data, topic)
        xyz = msgs.cloud_to_xyz(msg, topic, shape=self._shape(topic))  # NaN pixels: no point, kept
        stamp = msgs.header_ns(msg)
        z = xyz[..., 2]
        if not self._has_depth(topic, np.count_nonzero(np.isfinite(z) & (z > 0)), z.size):
            return
        self._restarted("points", stamp)
        self._feed("points", stamp, xyz)

    def _has_depth(self, topic: str, valid: int, pixels: int) -> bool:
        """Whether a depth image (or organised cloud) has depth; one without (all zero or NaN, or
        less than ``min_valid_depth`` of it: a covered, blinded or failing camera) is counted
        (``dropped_empty_depth``), warned about and not segmented: its camera is not "seeing
        nobody" but blind, so no (empty) person cloud goes out and fusion reports the camera
        missing; ``/diagnostics`` says so at ERROR."""
        share = valid / pixels if pixels else 0.0
        self.valid_share = share
        if share >= self.p.min_valid_depth and valid > 0:
            self.empty_streak = 0
            self.last_valid_depth_at = time.monotonic()
            return True
        self.empty_streak += 1
        self.drops.drop("empty_depth", f"{topic}: {100.0 * share:.1f}% of the pixels have depth (all zero or NaN; "
                                       f"at least {100.0 * self.p.min_valid_depth:g}% expected): the camera is blind "
                                       "or covered; not segmented, no person cloud published")
        return False

    def _feed(self, stream: str, stamp: int, item: Any, frame_id: str = "") -> None:
        for frame in self.stage.add(stream, stamp, item, frame_id):
            self.worker.submit(frame)

    # ------------------------------------------------------------------ the core call (worker thread)
    def _segment(self, job: SyncedFrame) -> None:
        stamp, frame = job.stamp_ns, job.frame_id
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            r = job.segment()
        except Exception as exc:  # noqa: BLE001 - a frame the core cannot handle is dropped, not fatal
            self.drops.drop("segmentation_error", f"{self.cam.name}: frame stamped {stamp} ns: "
                                                  f"{type(exc).__name__}: {exc}")
            return
        self.segment_ms.append(1000.0 * (time.perf_counter() - t0))
        self.segment_cpu_ms.append(1000.0 * (time.thread_time() - c0))
        self.pub_points.publish(raw.cloud_xyz(r.points_cam, stamp, frame, self.out_points))
        if self.pub_mask is not None:
            self.pub_mask.publish(raw.image_bytes(r.mask, "mono8", stamp, frame, self.out_mask))
        self.rate.add()
        self.last_status, self.last_points, self.last_stamp_ns = r.status, len(r.points_cam), stamp

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self) -> None:
        """Publish the camera's status on ``/diagnostics`` (timer): rate, segmentation times, drops."""
        now = time.monotonic()
        rate = self.rate.rate(now)
        last = self.rate.last
        silent = last is None or now - last > max(2.0, 3 * self.p.diagnostics_period)
        ms = list(self.segment_ms)
        dropped = {f"dropped_{k}": v for k, v in sorted(self.drops.counts.items())}
        bad = sum(cb.dropped[0] for cb in self._callbacks)
        values = {
            "camera": self.cam.name, "mode": self.cam.segmentation, "streams": "+".join(self.streams),
            "transport": self.transport,
            "decode_ms_mean": float(np.mean(self.decode_ms)) if self.decode_ms else math.nan,
            "frames_segmented": self.rate.count, "rate_hz": rate,
            "segment_ms_median": float(np.median(ms)) if ms else math.nan,  # of the last 100 frames
            "segment_ms_mean": float(np.mean(ms)) if ms else math.nan,
            "segment_ms_max": float(np.max(ms)) if ms else math.nan,
            "segment_cpu_ms_mean": float(np.mean(self.segment_cpu_ms)) if self.segment_cpu_ms else math.nan,
            "last_status": self.last_status, "last_points": self.last_points,
            "dropped_bad_messages": bad, "skipped_busy": self.worker.replaced, **dropped,
            "camera_info": self.stage.intrinsics is not None, "valid_depth_share": self.valid_share,
            "empty_depth_streak": self.empty_streak,
        }
        seg = self.stage.segmenter
        if seg is not None:  # frames segmented in the region of interest / whole / whole again (issue 14)
            values.update({f"roi_{k}_frames": v for k, v in seg.roi_counts.items()})
        blind = self.empty_streak > 0 and (self.last_valid_depth_at is None
                                           or now - self.last_valid_depth_at > max(2.0, 3 * self.p.diagnostics_period))
        if blind:
            level, text = "error", (f"depth empty: the last {self.empty_streak} depth images have no depth (all zero or "
                                    "NaN): camera blind or covered, no person cloud published")
        elif self.empty_streak > 0:
            level, text = "warn", f"{self.empty_streak} depth image(s) without depth just now (all zero or NaN)"
        else:
            level, text = ("warn", "no frames segmented recently") if silent else ("ok", f"segmenting at {rate:.1f} Hz")
        st = msgs.diagnostic_status(f"{self.get_name()}: {self.cam.name}", level, text, values,
                                    hardware_id=self.cam.base_name)
        self.pub_diag.publish(msgs.diagnostic_array([st], self.last_stamp_ns))

    def stop(self) -> None:
        """Stop the segmentation worker thread."""
        self.worker.stop()


make_node = SegmenterNode


def main(argv: list[str] | None = None) -> int:
    """Run one segmenter node (``argv``: the command line, ``--ros-args`` included); returns the exit code."""
    return run_node(SegmenterNode, argv)


if __name__ == "__main__":
    sys.exit(main())
