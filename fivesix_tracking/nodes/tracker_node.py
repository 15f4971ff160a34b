"""``tracker``: the arm tracker (thesis 3.3) on each fused cloud, and what a robot needs of it.

The node holds no tracking: :func:`~fivesix_tracking.tracker.build_tracker` builds the
:class:`~fivesix_tracking.tracker.ArmTracker` of the configured profile, and each fused cloud is
one :meth:`~fivesix_tracking.tracker.ArmTracker.step`. What is here turns its
:class:`~fivesix_tracking.tracker.TrackResult` into messages.

==========================================  ==================================  ===========  ========
topic                                       type                                stamp        QoS
==========================================  ==================================  ===========  ========
in  ``/fivesix/person/points``              PointCloud2 xyz, workcell frame     -            reliable
out ``/fivesix/joints``                     geometry_msgs/PoseArray             the cloud's  reliable
out ``/fivesix/arm_cylinders``              MarkerArray, the current envelope   the cloud's  reliable
out ``/fivesix/arm_cylinders_predicted``    MarkerArray, the predicted envelope the cloud's  reliable
out ``/fivesix/status``                     std_msgs/String, JSON               the cloud's  reliable
out ``/diagnostics``                        DiagnosticArray                     the cloud's  reliable
out ``/collision_object``                   moveit_msgs/CollisionObject (when   the cloud's  reliable
                                            ``moveit_msgs`` imports)
==========================================  ==================================  ===========  ========

Every output carries the stamp of the fused cloud it was computed from (never ``now()``), so
``now - stamp`` downstream is the latency from the cameras' capture.

Joints: ``/fivesix/joints`` is a ``PoseArray`` of the nine joints in DESIGN's order (chest,
neck, head, right shoulder/elbow/wrist, left shoulder/elbow/wrist; :data:`~fivesix_tracking.
joints.JOINT_NAMES`), the same type and layout as ``/groundtruth/joints``, so the two compare
index by index. A missing joint is *explicit*: its position is NaN (x = y = z = NaN, identity
orientation); it is never dropped (the array always has nine poses) nor frozen at its last value.
``/fivesix/status`` (one JSON object per cloud) repeats it by name::

    {"node": "tracker", "stamp_ns": .., "frame": k, "person": true,
     "missing_joints": ["left_wrist"], "present": {"chest": true, ...},
     "latency_ms": .., "processing_ms": .., "points": N, "profile": "seed",
     "prediction_margin_m": .., "envelope_radius_m": .., "envelope_radius_predicted_m": ..,
     "envelope_fallback": true, "envelope_horizon_s": 0.3, "rate_hz": 29.8, "skipped_busy": 0,
     "unsure_joints": ["right_elbow", ..], "torso_confidence": 0.8, "unsure_reasons": ["torso_jump"]}

(``rate_hz``: frames tracked per second over the last 5 s, the effective rate; ``skipped_busy``:
clouds dropped so far because a newer one was waiting: load shedding, see below;
``missing_cameras``: the cameras fusion's set of this stamp lacked, from fusion's statuses on
``/fivesix/status``, ``cameras_known`` false when that set's was not heard and the newest one's
before it is given; a camera down, blind or spoofed shows here)

(the envelope keys: below; the last three only from a tracker that says how sure it is, the
``default``: :func:`~fivesix_tracking.tracker.result.unsure_status`; an unsure joint's envelope
is already widened by the tracker's sigma).

(``JointState`` was not used: its positions are joint angles, not points; a ``MarkerArray`` alone
cannot say "missing" except by a DELETE, which is an instruction to a viewer, not data.)
With fewer than ``min_person_points`` points in a fresh fused cloud nobody is there: all nine
joints are missing (the fixed torso is not seen either), ``person`` is false, and the markers and
collision objects are removed. Only that clears the envelope: "no input" is not "nobody there".

The fail-safe contract (issue 15; :mod:`~fivesix_tracking.failsafe` holds the state machine):
every status carries ``seq`` (counting), ``state`` (``starting``, ``tracking``, ``unsure``,
``no_person``, ``stale``, ``input_lost``), ``level`` (ok / warn / error), ``envelope_valid``,
``data_age_s`` (the newest output's data on this node's clock) and ``input_silent_s``. The status
goes out at least ``status_rate`` times a second, also while no cloud arrives (``"heartbeat":
true``, stamped with the newest data's stamp). A cloud older than ``max_latency`` on arrival (a
link replaying queued data, a bag on another clock) or more than ``max_future`` ahead is dropped
and counted (``dropped_too_old``, ``dropped_from_future``), never tracked as current, and a stamp
going back with such data is no restart. The newest output older than ``stale_after``: ``stale``,
the last envelope republished (``/fivesix/arm_cylinders``, ``_predicted``, collision objects)
grown by ``max_speed`` x its age; no usable cloud for ``input_timeout`` s, or the newest data older
than ``max_latency``: ``input_lost`` (one ERROR line, the joints published as missing once, the
envelope kept and growing, ``envelope_valid`` false). A tracker result with ``unsure`` joints
(tracked but not trusted; their sigma, so their envelope, is widened) is ``unsure``. Any node but
``expected_input_publishers`` publishing the fused cloud, or another node publishing this node's
outputs (the ROS graph API, checked every second), is an error: named in the log, the status
(``unexpected_publishers``) and diagnostics, the envelope invalid while it lasts. A consumer
treats a missing status or ``envelope_valid: false`` as "keep away everywhere".

The protective envelope (issue 6, :mod:`~fivesix_tracking.tracker.envelope`, where all its
geometry is): capsules around the arms that the real arm stays inside, built once a frame by
:func:`~fivesix_tracking.tracker.envelope.envelopes` with the latency measured for that very
frame (``now - stamp`` just before publishing; beyond ``max_latency`` the geometry stops at it and
the envelope is marked invalid, with a warning). *current*: per tracked bone a capsule of
radius ``r_bone + envelope_body_margin + envelope_k_sigma * sigma + max_speed * latency`` (sigma
the tracker's joint uncertainty, 0 for a tracker that gives none: the seed), the forearm continued
``envelope_hand_length`` past the wrist; *predicted*: from the tracker's own motion estimate
(``TrackResult.predicted``) when it gives one, else (the seed; ``"envelope_fallback": true``) the
current envelope grown by ``max_speed * prediction_horizon``. A joint the tracker reports missing:
with ``envelope_missing: reach`` a sphere around its parent joint that holds every place the limb
can reach, with ``drop`` nothing.

``/fivesix/arm_cylinders`` *is* the current envelope (what the collision layer uses), not the bare
tracked cylinders: issue 6 has "the published cylinders inflated", and a viewer or planner that
reads this topic as DESIGN's arm cylinders then keeps away from the envelope, never from the
thinner bones alone. The bare tracked bones stay visible as the joint spheres (ns ``joints``, at
the tracked joints) and as ``/fivesix/joints``. Markers, DESIGN's conventions, a fixed set of
``(ns, id)`` every frame, each an ADD or a ``DELETE`` (a limb, joint or reach sphere not there this
frame; everything when nobody is there), as :func:`~.markers.result_markers` builds them (published from
a serialized template, :mod:`.envelope_markers`, equal to it field by field):

* ns ``arm_cylinders``, id = the index of the bone's child joint (4 right upper arm, 5 right
  forearm, 7 left upper arm, 8 left forearm): the capsule's ``CYLINDER`` from ``a`` to ``b``
  (scale.x = scale.y = 2 r, scale.z = the length, the pose at the midpoint, its z along the bone;
  ``b`` of a forearm is the hand's tip);
* ns ``arm_cylinder_ends``, ids ``2 * child`` (at ``a``) and ``2 * child + 1`` (at ``b``): a
  ``SPHERE`` of radius r at each end, so RViz shows the capsule;
* ns ``arm_reach``, id = the missing joint's index (4 / 7: the elbow is missing, a sphere around
  the shoulder for the whole arm; 5 / 8: the wrist, around the elbow for the forearm): one
  ``SPHERE`` (fainter);
* ns ``joints``, id = joint index: a ``SPHERE`` of ``joint_radius`` per joint present;
* ns ``body``: the torso ``CUBE`` (id 0) and the head ``CYLINDER`` (id 2).

``/fivesix/arm_cylinders_predicted``: the same, namespaces suffixed ``_predicted``, from the
predicted envelope; its joint spheres at the tracker's predicted joints (at the tracked ones
without a prediction), the torso and head grown by
:func:`~fivesix_tracking.tracker.envelope.prediction_margin` ``max_speed * (horizon + latency)``
(:func:`~fivesix_tracking.tracker.envelope.inflate_cylinder`). The status gives ``prediction_margin_m`` (that
growth), the mean capsule radius of each envelope (m, reach spheres included; null with nobody
there), ``envelope_fallback`` and ``envelope_horizon_s`` (what the predicted envelope is for).

MoveIt (``/collision_object``, when ``collision_objects`` is true and ``moveit_msgs`` imports;
without it the node runs the same and logs once; the shapes and operations are
:mod:`fivesix_tracking.collision_scene`'s): one object per shape of the *current envelope*
(each capsule as the flat cylinder that holds it,
:meth:`~fivesix_tracking.tracker.envelope.Capsule.as_cylinder`: the caps pushed out by the
radius; a reach sphere a cylinder 2 r high) and the bare torso box and head cylinder, ids
``<collision_prefix><shape>`` (``right_upper_arm`` ... ``left_forearm``, ``right_arm_reach``,
``right_forearm_reach``, ``left_...``, ``torso``, ``head``), each one ``SolidPrimitive``
(cylinders [height, radius], the torso a box [x, y, z]) at the object pose: ``ADD`` on first
sight or when its size changes (a MOVE cannot reshape an object; the envelope's radius follows
the latency, so an arm is mostly re-added: an ADD of a known id replaces it), ``MOVE`` after,
``REMOVE`` when the limb goes missing (or its reach sphere comes back to a bone) or the person
is lost; a per-shape object keeps an articulated arm exact.

The cloud comes in raw (:mod:`.raw`) and the joints and marker arrays go out pre-serialized
(:mod:`.envelope_markers`: the arrays' layout serialized once, a frame writes its numbers into it);
``step_cpu_ms_mean`` in ``/diagnostics`` is the tracker step's own CPU (thread time),
``envelope_cpu_ms_mean`` the envelope geometry's.

Bad input never ends the node: bytes that do not decode as a PointCloud2, a cloud with a bad field layout (no float32 x/y/z, a field beyond
point_step), truncated data, in a frame other than ``workcell_frame`` (an empty frame_id is taken
as it) or stamped not after the previous one is dropped with one throttled warning and counted
(``dropped_bad_messages``, ``out_of_order`` in ``/diagnostics``). NaN or inf points are left out
of the cloud, which is tracked without them (``dropped_nonfinite_points``, a throttled warning).
An empty cloud is valid: nobody there, every joint missing.

Each cloud is tracked in a worker thread (:class:`~.workers.LatestWorker`): a cloud that
arrives while the previous one is still being tracked replaces the one waiting
(``skipped_busy``): the filters then take a longer step, rather than the outputs falling behind.
``processing_ms`` is from the cloud's arrival to the status (queueing included).

``/diagnostics`` every ``diagnostics_period``: ``tracker`` (frames, rate, latency from input
stamp to publish and processing time, mean and max over the period) and one status per filter
(``tracker: right_elbow`` ...: survival diagnostic D, inner-point count, present).

Parameters (read-only): ``body_config`` (path of a ``body.yaml``, as ``fivesix synth`` writes)
or, when it is empty, ``body.chest`` ... ``body.left_shoulder`` ([x, y, z] m, workcell frame)
in the params file: required (both profiles build on the subject's fixed torso); ``profile``
(``seed`` | ``default``) and every other field of :class:`~fivesix_tracking.tracker.TrackerConfig`
under its own name (defaults: the profile's); ``prediction_horizon`` (s), ``max_speed`` (m/s), ``max_latency`` (s),
``envelope_k_sigma``, ``envelope_body_margin`` (m), ``envelope_hand_length`` (m), ``envelope_missing``
(``reach`` | ``drop``), ``joint_radius`` (m), ``min_person_points``, ``max_future``, ``stale_after``,
``input_timeout`` (s), ``status_rate`` (Hz), ``expected_input_publishers``, ``collision_objects``,
``collision_prefix``, ``diagnostics_period`` (s), ``log_throttle`` (s); ``workcell_frame`` from
the ``/**`` block. With the params file, a command-line value must name the node to beat the
file's ``tracker:`` block: ``--ros-args --params-file config/workcell.yaml -p
tracker:body_config:=DIR/body.yaml``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
import threading
import time
from collections import deque
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from ..collision_scene import CollisionScene, Shape, collision_shapes
from ..failsafe import LEVEL, Admission, FailSafe, FailSafeConfig, FailSafeConfigError, State, grown
from ..topic_guard import TopicGuard
from ..joints import JOINT_NAMES, N_JOINTS, TRACKED_JOINTS
from ..tracker.envelope import MISSING, EnvelopeConfig, envelopes, mean_radius, prediction_margin
from ..tracker.result import unsure_status
from . import msgs, raw
from .envelope_markers import EnvelopeMarkers
from .markers import RGBA_PREDICTED
from .qos import RELIABLE_QOS
from ..warm_up import warm_up_tracker
from ..stamp_restart import RESTART_NS, StampRestart
from .runtime import (FivesixNode, Param, ParameterError, drop_bad_messages, reject_unknown_parameters, run_node,
                      warm_up_kernels)
from .workers import LatestWorker, RateWindow

NODE_NAME = "tracker"
IN_TOPIC = "/fivesix/person/points"
JOINTS_TOPIC = "/fivesix/joints"
CYLINDERS_TOPIC = "/fivesix/arm_cylinders"
PREDICTED_TOPIC = "/fivesix/arm_cylinders_predicted"
STATUS_TOPIC = "/fivesix/status"
COLLISION_TOPIC = "/collision_object"
BODY_JOINTS = ("chest", "neck", "head", "right_shoulder", "left_shoulder")

PARAMS = (
    Param("workcell_frame", "workcell", "frame of the fused cloud and of every output",
          check=bool, expected="a frame name"),
    Param("body_config", "", "the subject's body.yaml (fixed chest, neck, head, shoulders); "
          "empty: the body.* parameters"),
    *(Param(f"body.{j}", [], f"{j} [x, y, z] in the workcell frame (m), when body_config is empty",
            type=Parameter.Type.DOUBLE_ARRAY) for j in BODY_JOINTS),
    Param("profile", "seed", "tracker profile: seed (the thesis) or default (our best)"),
    Param("prediction_horizon", 0.3, "the predicted envelope is for this long after publishing, when the tracker "
          "does not predict (s)",
          check=lambda v: 0 <= v <= 10, expected="seconds in [0, 10]"),
    Param("max_speed", 1.6, "hand speed the envelope grows by over the latency and, without a prediction, the "
          "horizon (m/s; ISO 13855)",
          check=lambda v: 0 < v <= 20, expected="m/s in (0, 20] (zero leaves no margin for the latency)"),
    Param("envelope_k_sigma", 3.0, "the envelope holds this many of the tracker's joint sigmas (per axis)",
          check=lambda v: 0 <= v <= 10, expected="a number in [0, 10]"),
    Param("envelope_body_margin", 0.04, "the envelope's margin beyond the tracked bone's radius: sleeve, glove (m)",
          check=lambda v: 0 <= v <= 1, expected="metres in [0, 1]"),
    Param("envelope_hand_length", 0.12, "the forearm's envelope goes on this far past the wrist: the hand (m)",
          check=lambda v: 0 <= v <= 1, expected="metres in [0, 1]"),
    Param("envelope_missing", "reach", "a missing elbow or wrist: reach (a sphere of what the limb can reach "
          "around its parent joint) or drop (the limb left out)", check=lambda v: v in MISSING,
          expected=" or ".join(MISSING)),
    Param("max_latency", 2.0, "data older than this (s) is dropped on arrival (counted, never tracked as "
          "current), and an output this old is published with the envelope marked invalid",
          check=lambda v: v > 0, expected="seconds > 0"),
    Param("max_future", 0.5, "a cloud stamped more than this (s) ahead of the node's clock is dropped",
          check=lambda v: v >= 0, expected="seconds >= 0"),
    Param("stale_after", 0.5, "the newest output older than this (s): stale, the last envelope republished grown "
          "by max_speed x its age", check=lambda v: v > 0, expected="seconds > 0"),
    Param("status_rate", 10.0, "heartbeat: /fivesix/status at least this often (Hz), also while no data arrive",
          check=lambda v: 0 < v <= 100, expected="Hz in (0, 100]"),
    Param("expected_input_publishers", ["fusion"], "the only nodes that may publish the fused cloud (any other "
          "is reported as an error and the envelope marked invalid; empty: not checked)",
          type=Parameter.Type.STRING_ARRAY),
    Param("joint_radius", 0.04, "radius of the joint SPHERE markers (m)",
          check=lambda v: v > 0, expected="metres > 0"),
    Param("min_person_points", 50, "fewer fused points: nobody there, every joint missing",
          check=lambda v: v >= 0, expected="an integer >= 0"),
    Param("input_timeout", 1.0, "no fused cloud for this long (wall s): input lost (the last envelope kept, "
          "growing, marked invalid; never cleared)", check=lambda v: v > 0, expected="seconds > 0"),
    Param("collision_objects", True, "publish moveit_msgs/CollisionObject on /collision_object "
          "(when moveit_msgs imports)"),
    Param("collision_prefix", "fivesix_person_", "id prefix of the collision objects",
          check=bool, expected="a non-empty string"),
    Param("diagnostics_period", 1.0, "seconds between /diagnostics messages",
          check=lambda v: v > 0, expected="seconds > 0"),
    Param("log_throttle", 5.0, "at most one warning per this many seconds per kind",
          check=lambda v: v >= 0, expected="seconds >= 0"),
)

TRACKER_DESCRIPTIONS = {
    "particles": "particles per filter",
    "sigma_el": "motion noise of the elevation (rad)",
    "sigma_az": "motion noise of the azimuth (rad)",
    "upper_arm": "upper-arm bone length (m)",
    "forearm": "forearm bone length (m)",
    "radius": "arm cylinder radius (m)",
    "min_inner_points": "fewer inner points at the best particle: the joint is missing",
    "elbow_limits": "elbow [el_min, el_max, az_min, az_max] (rad, arm frame)",
    "wrist_limits": "wrist [el_min, el_max, az_min, az_max] (rad, arm frame)",
    "start_elbow": "start pose of the elbow [el, az] (rad)",
    "start_wrist": "start pose of the wrist [el, az] (rad)",
    "init_spread": "half-width of the uniform start box (rad)",
    "resampling": "resampling scheme",
    "boundary": "how a particle leaving the limits comes back",
    "grid_cell": "the observation model's point grid cell (m)",
    "torso_exclusion": "bones may not cross the torso box",
    "torso_depth": "torso box depth (m)",
    "torso_height": "torso box height (m)",
    "head_radius": "head cylinder radius (m)",
    "seed": "random seed of the filters",
}


# ------------------------------------------------------------------------------ pure helpers
def tracker_params(profile: str) -> tuple[Param, ...]:
    """One parameter per :class:`TrackerConfig` field but ``profile``, its default the profile's."""
    from ..tracker import TrackerConfigError, make_config

    try:
        base = make_config(profile)
    except TrackerConfigError as exc:
        raise ParameterError(f"parameter 'profile': {_tracker_error_text(exc)}") from None
    out = []
    for f in dataclasses.fields(base):
        if f.name == "profile":
            continue
        v = getattr(base, f.name)
        if isinstance(v, tuple):
            v = [float(x) for x in v]
        out.append(Param(f.name, v, TRACKER_DESCRIPTIONS.get(f.name, f"TrackerConfig.{f.name}")))
    return tuple(out)


def _tracker_error_text(exc: Exception) -> str:
    m = re.search(r"key '(\w+)' (.*)", str(exc))
    return m.group(2) if m else str(exc)


def tracker_config(values: dict[str, Any]) -> Any:
    """:meth:`TrackerConfig.from_params` of the parameter values.

    Raises:
        ParameterError: naming the parameter the config rejects.
    """
    from ..tracker import TrackerConfig, TrackerConfigError

    try:
        return TrackerConfig.from_params(values)
    except TrackerConfigError as exc:
        m = re.search(r"key '(\w+)' (.*)", str(exc))
        if m:
            raise ParameterError(f"parameter '{m.group(1)}': {m.group(2)}") from None
        raise ParameterError(str(exc)) from None


def body_from_params(path: str, inline: dict[str, list[float]]) -> Any:
    """The subject's :class:`BodyConfig`: from ``path`` when given, else the inline ``body.*``.

    Raises:
        ParameterError: neither given, a partial inline body, or a body config the core rejects
            (the message names the file or parameter and the key).
    """
    from ..tracker.body_config import BodyConfigError, body_config_from_dict, load_body_config

    given = {k: v for k, v in inline.items() if v}
    try:
        if path:
            return load_body_config(path)
        if not given:
            raise ParameterError(
                "parameter 'body_config' is not set: the tracker needs the subject's body (fixed chest, neck, "
                "head, shoulders): a body.yaml as `fivesix synth` writes it, or body.chest ... body.left_shoulder "
                "([x, y, z] m) in the params file")
        missing = [j for j in BODY_JOINTS if j not in given]
        if missing:
            raise ParameterError(f"parameter 'body.{missing[0]}': expected [x, y, z] in metres "
                                 f"(the body.* parameters go together), got []")
        return body_config_from_dict({"joints": given}, "parameters body.*")
    except BodyConfigError as exc:
        raise ParameterError(f"parameter 'body_config': {exc}") from None


# ------------------------------------------------------------------------------ the node
class TrackerNode(FivesixNode):
    """The tracker on each fused cloud (see the module docstring)."""

    NODE_NAME = NODE_NAME

    def __init__(self, *, context: Context | None = None, cli_args: list[str] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(NODE_NAME, context=context, cli_args=cli_args, **kwargs)
        from ..tracker import FILTERS, build_tracker, needs_body

        self.p = p = self.declare_params(PARAMS)
        values = vars(self.declare_params(tracker_params(p.profile)))
        reject_unknown_parameters(self)
        self.config = tracker_config({"profile": p.profile, **values})
        inline = {j: vars(p)[f"body.{j}"] for j in BODY_JOINTS}
        # the seed (and a default with body_prior) needs the subject's body; the default finds it
        # itself, but a body given to it is still checked, so a broken file fails at start-up
        given = bool(p.body_config) or any(inline.values())
        body = body_from_params(p.body_config, inline) if needs_body(self.config) or given else None
        self.body = body if needs_body(self.config) else None
        self.tracker = build_tracker(self.body, self.config)
        warm_up_kernels(self, lambda: warm_up_tracker(self.tracker))
        self.filters = [f"{side}_{joint}" for side, joint in FILTERS]
        self.frame = p.workcell_frame
        self.envelope = EnvelopeConfig(max_speed=p.max_speed, k_sigma=p.envelope_k_sigma,
                                       body_margin=p.envelope_body_margin, hand_length=p.envelope_hand_length,
                                       missing=p.envelope_missing)

        # the marker arrays serialized from templates (envelope_markers.py): no Marker objects a frame
        self.markers = EnvelopeMarkers(self.frame, p.joint_radius)
        self.markers_predicted = EnvelopeMarkers(self.frame, p.joint_radius, suffix="_predicted",
                                                 rgba=RGBA_PREDICTED)
        self.pub_joints = self.create_publisher(PoseArray, JOINTS_TOPIC, RELIABLE_QOS)
        self.pub_cyl = self.create_publisher(MarkerArray, CYLINDERS_TOPIC, RELIABLE_QOS)
        self.pub_pred = self.create_publisher(MarkerArray, PREDICTED_TOPIC, RELIABLE_QOS)
        self.pub_status = self.create_publisher(String, STATUS_TOPIC, RELIABLE_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        self.scene = CollisionScene(p.collision_prefix)
        self.pub_collision = None
        if p.collision_objects:
            if msgs.moveit_available():
                from moveit_msgs.msg import CollisionObject  # type: ignore[import-not-found]

                self.pub_collision = self.create_publisher(CollisionObject, COLLISION_TOPIC, RELIABLE_QOS)
            else:
                self.get_logger().info("moveit_msgs does not import: no /collision_object")
        try:
            self.failsafe = FailSafe(FailSafeConfig(
                max_age=p.max_latency, max_future=p.max_future, stale_after=min(p.stale_after, p.max_latency),
                input_timeout=p.input_timeout, restart_s=RESTART_NS / 1e9, max_speed=p.max_speed))
        except FailSafeConfigError as exc:
            raise ParameterError(f"fail-safe settings: {exc}") from None
        self.topic_guards = [TopicGuard(IN_TOPIC, p.expected_input_publishers)] if p.expected_input_publishers else []
        # the safety outputs are this node's alone (/fivesix/status is shared: fusion reports there too)
        self.topic_guards += [TopicGuard(t, [self.get_name()]) for t in (JOINTS_TOPIC, CYLINDERS_TOPIC, PREDICTED_TOPIC)]
        self.spoofed: list[str] = []  # the guards' complaints, newest check
        self.last_envelope: tuple | None = None  # what the heartbeat grows: (current, torso, head, stamp, latency)
        self.lost_announced = False
        self.last_stamp_ns: int | None = None
        self.last_cloud_at: float | None = None  # monotonic
        self.last_output_at: float | None = None  # monotonic, the last frame published
        self.last_result: Any = None  # the last TrackResult
        self.person = False
        self.last: dict[str, Any] = {}  # the last status
        self.rate = RateWindow()
        self.window_latency: list[float] = []  # since the last diagnostics
        self.window_processing: list[float] = []
        self.window_step_cpu: list[float] = []  # the tracker step's own CPU (thread time), ms
        self.window_envelope_cpu: list[float] = []  # the envelope geometry's (tracker/envelope.py), ms
        self.out_of_order = 0
        self.track_errors = 0
        self.nonfinite_points = 0  # points left out of the clouds: NaN or inf
        self.lock = threading.Lock()  # one frame's outputs, or the person-lost ones, at a time
        self.worker = LatestWorker(self._track, "track", self._track_failed)

        self.fusion_sets: deque[tuple[int, list, list]] = deque(maxlen=32)  # fusion's sets: stamp, missing, spoofed
        self.create_subscription(String, STATUS_TOPIC, self.on_status, RELIABLE_QOS)
        self.callback = drop_bad_messages(self, IN_TOPIC, self.on_cloud, p.log_throttle)
        self.create_subscription(PointCloud2, IN_TOPIC, self.callback, RELIABLE_QOS, raw=True)  # CDR: nodes/raw.py
        self.create_timer(1.0 / p.status_rate, self.heartbeat)
        self.create_timer(p.diagnostics_period, self.publish_diagnostics)
        self.create_timer(1.0, self.check_publishers)
        self.get_logger().info(
            f"profile {self.config.profile}, {self.config.particles} particles a filter, body "
            f"{(p.body_config or 'from the body.* parameters') if self.body is not None else 'estimated from the cloud'}"
            f"; {IN_TOPIC} -> {JOINTS_TOPIC}, {CYLINDERS_TOPIC}, "
            f"{PREDICTED_TOPIC} (horizon {p.prediction_horizon:g} s)")

    def now_ns(self) -> int:
        """The node's clock now, in ns."""
        return self.get_clock().now().nanoseconds


    # ------------------------------------------------------------------ per cloud
    def on_status(self, msg: String) -> None:
        """Fusion's set statuses on ``/fivesix/status``: which cameras each fused cloud lacks, for
        this node's own status (``missing_cameras``; informative: the fail-safe does not rest on
        it)."""
        if '"fusion"' not in msg.data or '"set"' not in msg.data:
            return
        try:
            d = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(d, dict) and d.get("node") == "fusion" and d.get("event") == "set":
            self.fusion_sets.append((d.get("stamp_ns"), list(d.get("missing_cameras") or []),
                                     list(d.get("spoofed_cameras") or [])))

    def _cameras_status(self, stamp: int) -> dict[str, Any]:
        """``missing_cameras`` (and ``spoofed_cameras``) of the fused set of ``stamp`` (else of the
        newest set fusion reported before it) and ``cameras_known`` (whether it was that set's)."""
        sets = list(self.fusion_sets)
        exact = [x for x in sets if x[0] == stamp]
        before = [x for x in sets if isinstance(x[0], int) and x[0] < stamp]
        pick = exact[-1] if exact else (before[-1] if before else None)
        if pick is None:
            return {}
        out: dict[str, Any] = {"missing_cameras": pick[1], "cameras_known": bool(exact)}
        if pick[2]:
            out["spoofed_cameras"] = pick[2]
        return out

    def on_cloud(self, data: bytes) -> None:
        """A fused cloud's CDR bytes (a raw subscription): checked (decodes, frame, finite points, stamp after
        the previous) and handed to the tracking worker; a restart of the input (stamps going back) resets
        the tracker first.

        A cloud older than ``max_latency`` (or from the future) is dropped and counted here
        (:class:`~fivesix_tracking.failsafe.FailSafe`), never tracked as current.

        Raises:
            MessageError: bytes that do not decode, a cloud that cannot be read, in another frame, or not
                after the previous one (dropped by the caller).
        """
        msg = raw.point_cloud(data, IN_TOPIC)
        cloud, nonfinite = msgs.cloud_to_points(msg, IN_TOPIC, frame_id=self.frame)
        stamp = msgs.header_ns(msg)
        if nonfinite:
            self.nonfinite_points += nonfinite
            self.get_logger().warning(
                f"{IN_TOPIC}: {nonfinite} of {nonfinite + len(cloud)} points NaN or inf, left out "
                f"({self.nonfinite_points} so far)", throttle_duration_sec=self.p.log_throttle)
        now = self.now_ns()
        last = self.last_stamp_ns
        admission = self.failsafe.admit(stamp, now, time.monotonic())
        if admission is Admission.REPLAYED:
            self.get_logger().warning(
                f"{IN_TOPIC}: a cloud {(last - stamp) / 1e9:.2f} s behind the previous one and "
                f"{(now - stamp) / 1e9:.2f} s old: replayed data (a link that came back), dropped, not a restart "
                f"({self.failsafe.counters.replayed} so far)", throttle_duration_sec=self.p.log_throttle or None)
            return
        if admission in (Admission.TOO_OLD, Admission.FROM_FUTURE):
            c = self.failsafe.counters
            self.get_logger().warning(
                f"{IN_TOPIC}: a cloud {(now - stamp) / 1e9:.3f} s old on this node's clock, outside "
                f"[-{self.p.max_future:g}, {self.p.max_latency:g} s]: dropped, never tracked as current "
                f"({c.too_old} too old, {c.from_future} from the future so far; replayed data, or stamps not on this "
                "clock: a bag without use_sim_time?)", throttle_duration_sec=self.p.log_throttle or None)
            return
        if admission is Admission.OUT_OF_ORDER:
            self.out_of_order += 1
            raise msgs.MessageError(f"{IN_TOPIC}: stamp {stamp} ns is not after the previous {last} ns")
        reset = admission is Admission.RESTART
        if reset:
            self.get_logger().info(f"{IN_TOPIC}: {StampRestart.text(last - stamp)}: tracker reset")
        self.last_stamp_ns = stamp
        self.last_cloud_at = time.monotonic()
        self.worker.submit((stamp, cloud, reset, time.perf_counter()))

    def _track(self, job: tuple[int, np.ndarray, bool, float]) -> None:
        """The core call and the outputs of one cloud (worker thread)."""
        stamp, cloud, reset, t0 = job
        with self.lock:
            if reset:
                self.tracker.reset()
            self._track_locked(stamp, cloud, t0)

    def _track_failed(self, exc: Exception) -> None:
        self.track_errors += 1
        self.get_logger().error(f"tracking failed on a cloud ({self.track_errors} so far): {type(exc).__name__}: {exc}",
                                throttle_duration_sec=self.p.log_throttle or None)

    def _track_locked(self, stamp: int, cloud: np.ndarray, t0: float) -> None:
        c0 = time.thread_time()
        r = self.tracker.step(cloud, stamp)
        step_cpu_ms = 1000.0 * (time.thread_time() - c0)
        person = len(cloud) >= self.p.min_person_points
        joints = r.joints if person else np.full((N_JOINTS, 3), np.nan)
        present = r.present if person else np.zeros(N_JOINTS, dtype=bool)
        self.person = person
        frame = self.frame

        self.pub_joints.publish(raw.pose_array(joints, stamp, frame, JOINTS_TOPIC))
        latency_s = (self.now_ns() - stamp) / 1e9
        if latency_s > self.p.max_latency:
            # the data aged beyond the cap while being tracked: the geometry stops at the cap, and
            # the status says the envelope is not valid (never a shrunk envelope passed as current)
            self.get_logger().warning(
                f"{IN_TOPIC}: output {latency_s:.3f} s after its cloud's stamp, beyond max_latency = "
                f"{self.p.max_latency:g} s: published with the envelope marked invalid",
                throttle_duration_sec=self.p.log_throttle or None)
        latency_s = min(max(latency_s, 0.0), self.p.max_latency)
        c1 = time.thread_time()
        env = envelopes(r, latency_s, self.p.prediction_horizon, self.envelope)
        envelope_cpu_ms = 1000.0 * (time.thread_time() - c1)
        current, predicted = (env.current, env.predicted) if person else ((), ())
        margin = prediction_margin(self.p.max_speed, env.horizon_s, latency_s)
        pred_joints = joints if r.predicted is None or not person else np.asarray(r.predicted, dtype=float)
        self.pub_cyl.publish(self.markers.serialize(current, joints, present, r.shapes.torso, r.shapes.head, person,
                                                    stamp))
        self.pub_pred.publish(self.markers_predicted.serialize(predicted, pred_joints, present, r.shapes.torso,
                                                               r.shapes.head, person, stamp, body_margin=margin))
        if self.pub_collision is not None:
            self._publish_collision(collision_shapes(current, r.shapes.torso, r.shapes.head) if person else [], stamp)
        processing_ms = 1000.0 * (time.perf_counter() - t0)
        now_ns = self.now_ns()
        latency_ms = (now_ns - stamp) / 1e6
        unsure = getattr(r, "unsure", None)  # joints the tracker reports but does not trust
        self.failsafe.output(stamp, person, trusted=unsure is None or not bool(np.any(np.asarray(unsure) & present)))
        self.last_envelope = ((tuple(current), tuple(predicted), r.shapes.torso, r.shapes.head, stamp, latency_s, margin)
                              if person else None)
        self.lost_announced = False
        self.last = {
            "node": NODE_NAME, "stamp_ns": stamp, "frame": int(r.frame), "person": person,
            "missing_joints": [n for n, ok in zip(JOINT_NAMES, present) if not ok],
            "present": {n: bool(ok) for n, ok in zip(JOINT_NAMES, present)},
            "latency_ms": round(latency_ms, 2), "processing_ms": round(processing_ms, 2),
            "prediction_margin_m": round(margin, 4), "points": len(cloud), "profile": self.config.profile,
            "envelope_radius_m": round(mean_radius(current), 4),
            "envelope_radius_predicted_m": round(mean_radius(predicted), 4),
            "envelope_fallback": bool(env.fallback), "envelope_horizon_s": round(float(env.horizon_s), 4),
            "rate_hz": round(self.rate.rate(), 2), "skipped_busy": self.worker.replaced,
            **unsure_status(r),
            **self._cameras_status(stamp),
            **self._failsafe_status(now_ns),
        }
        self.pub_status.publish(msgs.json_string(self.last))
        self.last_result = r
        self.last_output_at = time.monotonic()
        self.rate.add()
        self.window_latency.append(latency_ms)
        self.window_processing.append(processing_ms)
        self.window_step_cpu.append(step_cpu_ms)
        self.window_envelope_cpu.append(envelope_cpu_ms)

    def _publish_collision(self, shapes: list[Shape], stamp: int) -> None:
        assert self.pub_collision is not None
        for op, oid, s in self.scene.update(shapes):
            if s is None:
                obj = msgs.collision_object(oid, op, stamp, self.frame, topic=COLLISION_TOPIC)
            else:
                obj = msgs.collision_object(oid, op, stamp, self.frame, shape=s.kind, dimensions=s.dimensions,
                                            position=s.position, orientation=s.orientation, topic=COLLISION_TOPIC)
            self.pub_collision.publish(obj)

    # ------------------------------------------------------------------ fail-safe
    def _failsafe_status(self, now_ns: int) -> dict[str, Any]:
        """The fail-safe keys of a status (``failsafe.FailSafe.status``), made invalid while a
        guarded topic has a publisher it should not have."""
        st = self.failsafe.status(now_ns, time.monotonic())
        if self.spoofed:
            st.update(level="error", envelope_valid=False, unexpected_publishers=list(self.spoofed))
        return st

    def heartbeat(self) -> None:
        """``/fivesix/status`` at ``status_rate`` also while no output goes out (timer): stale or
        lost input keeps the last envelope, republished grown by ``max_speed`` x its age, and
        announced (``input_lost``: once at ERROR, the envelope invalid); nothing is cleared."""
        period = 1.0 / self.p.status_rate
        with self.lock:  # not between a frame's outputs
            now_s = time.monotonic()
            if self.last_output_at is not None and now_s - self.last_output_at < period:
                return  # that output's own status is the heartbeat
            now_ns = self.now_ns()
            state = self.failsafe.state(now_ns, now_s)
            lost_stamp = None
            if state is State.INPUT_LOST and not self.lost_announced:
                self.lost_announced = True
                silent = now_s - (self.failsafe.last_arrival_s or now_s)
                self.get_logger().error(
                    f"no usable fused cloud for {silent:.1f} s (newest data "
                    f"{self.failsafe.age_s(now_ns) or 0.0:.1f} s old): input lost; the last envelope is kept, "
                    "growing, and marked invalid")
                if self.failsafe.out_stamp_ns is not None:
                    # the joints are not known now: missing, on the input's clock at the newest data's
                    # stamp plus the silence (a stamp of its own: not mistaken for that data's output)
                    lost_stamp = self.failsafe.out_stamp_ns + int(silent * 1e9)
                    nan = np.full((N_JOINTS, 3), np.nan)
                    self.pub_joints.publish(raw.pose_array(nan, lost_stamp, self.frame, JOINTS_TOPIC))
            radius = None
            if state in (State.STALE, State.INPUT_LOST) and self.last_envelope is not None:
                current, predicted, torso, head, stamp, latency_s, margin = self.last_envelope
                more = self.failsafe.growth_m(now_ns, latency_s)
                caps = grown(current, more)
                radius = round(mean_radius(caps), 4)
                nan = np.full((N_JOINTS, 3), np.nan)
                none = np.zeros(N_JOINTS, dtype=bool)
                self.pub_cyl.publish(self.markers.serialize(caps, nan, none, torso, head, True, stamp))
                self.pub_pred.publish(self.markers_predicted.serialize(grown(predicted, more), nan, none, torso, head,
                                                                       True, stamp, body_margin=margin + more))
                if self.pub_collision is not None:
                    self._publish_collision(collision_shapes(caps, torso, head), stamp)
            status = {"node": NODE_NAME, "heartbeat": True, "stamp_ns": self.failsafe.out_stamp_ns,
                      "person": self.person, "profile": self.config.profile, **self._failsafe_status(now_ns)}
            if lost_stamp is not None:
                status.update(event="input_lost", stamp_ns=lost_stamp)
            if radius is not None:
                status["envelope_radius_m"] = radius
            self.pub_status.publish(msgs.json_string(status))

    def check_publishers(self) -> None:
        """Compare the publishers of the guarded topics with the expected ones (timer); an
        unexpected one is an ERROR (logged, in status and diagnostics) until it is gone."""
        complaints = []
        for g in self.topic_guards:
            infos = self.get_publishers_info_by_topic(g.topic)
            report = g.check((i.node_namespace, i.node_name) for i in infos)
            if not report.ok:
                complaints.append(report.text())
        if complaints and complaints != self.spoofed:
            for c in complaints:
                self.get_logger().error(c)
        elif self.spoofed and not complaints:
            self.get_logger().info("the guarded topics have their expected publishers again")
        self.spoofed = complaints

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self) -> None:
        """Publish the tracker's status and one per filter on ``/diagnostics`` (timer)."""
        with self.lock:
            lat, proc, step, env = (self.window_latency, self.window_processing, self.window_step_cpu,
                                    self.window_envelope_cpu)
            self.window_latency, self.window_processing, self.window_step_cpu, self.window_envelope_cpu = [], [], [], []
        r = self.last_result
        stamp = self.last_stamp_ns or 0
        values = {
            "profile": self.config.profile, "particles": self.config.particles, "frames": self.rate.count,
            "rate_hz": self.rate.rate(), "person": self.person,
            "latency_ms_mean": float(np.mean(lat)) if lat else math.nan,
            "latency_ms_max": float(np.max(lat)) if lat else math.nan,
            "processing_ms_mean": float(np.mean(proc)) if proc else math.nan,
            "processing_ms_max": float(np.max(proc)) if proc else math.nan,
            "step_cpu_ms_mean": float(np.mean(step)) if step else math.nan,
            "envelope_cpu_ms_mean": float(np.mean(env)) if env else math.nan,
            "missing_joints": self.last.get("missing_joints", []),
            "dropped_bad_messages": self.callback.dropped[0], "out_of_order": self.out_of_order,
            "dropped_nonfinite_points": self.nonfinite_points,
            "skipped_busy": self.worker.replaced, "errors": self.track_errors,
        }
        now_ns, now_s = self.now_ns(), time.monotonic()
        state = self.failsafe.state(now_ns, now_s)
        fs = self._failsafe_status(now_ns)
        values.update({k: fs[k] for k in ("state", "envelope_valid", "data_age_s", "dropped_too_old",
                                          "dropped_from_future", "restarts")})
        age = self.failsafe.age_s(now_ns)
        level = LEVEL[state]
        text = {State.STARTING: "no fused cloud yet", State.NO_PERSON: "no person",
                State.TRACKING: f"tracking at {values['rate_hz']:.1f} Hz",
                State.UNSURE: f"tracking at {values['rate_hz']:.1f} Hz, unsure: envelope widened",
                State.STALE: f"stale: newest data {age or 0.0:.2f} s old, envelope growing",
                State.INPUT_LOST: "input lost: envelope invalid (kept, growing)"}[state]
        if self.spoofed:
            level, text = "error", "; ".join(self.spoofed)
        statuses = [msgs.diagnostic_status(NODE_NAME, level, text, values)]
        if r is not None:
            person = bool(self.last.get("person"))
            for k, name in enumerate(self.filters):
                joint = TRACKED_JOINTS[k]
                ok = person and bool(r.present[joint])
                statuses.append(msgs.diagnostic_status(
                    f"{NODE_NAME}: {name}", "ok" if ok else "warn", "present" if ok else "missing",
                    {"survival": float(r.survival[k]), "inner_points": int(r.inner_counts[k]), "present": ok,
                     "joint": JOINT_NAMES[joint]}))
        self.pub_diag.publish(msgs.diagnostic_array(statuses, stamp))

    def stop(self) -> None:
        """Stop the tracking worker thread."""
        self.worker.stop()


make_node = TrackerNode


def main(argv: list[str] | None = None) -> int:
    """Run the tracker node (``argv``: the command line, ``--ros-args`` included); returns the exit code."""
    return run_node(TrackerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
