"""The protective envelope (issue 6): capsules around the arms that the real arm stays inside.

A :class:`Capsule` is a segment ``a``-``b`` and a radius: every point within ``radius`` of the
segment (a sphere when ``a == b``). Capsules, not flat cylinders: growing a capsule by a margin
is again a capsule (radius + margin), so "every point within m of the envelope" stays exact.
A node publishes one as a ``Marker.CYLINDER`` between ``a`` and ``b`` plus a ``SPHERE`` of the
same radius at each end, or, for MoveIt's ``SolidPrimitive.CYLINDER``, the flat cylinder
:meth:`Capsule.as_cylinder` that holds it (caps pushed out by the radius).

The envelope of one tracker output (:func:`envelopes`), per arm bone (``shapes.ARM_BONES``):

* **current**: the capsule on the tracked bone, radius
  ``r_bone + body_margin + k_sigma * sigma + max_speed * latency`` with ``sigma`` the larger
  of its two joints' sigmas, the forearm continued ``hand_length`` past the wrist (the hand;
  the tracker's model has none);
* **predicted** (``horizon_s`` ahead): when the tracker predicts (``TrackResult.predicted``),
  the capsule between the predicted joints with ``k_sigma * predicted_sigma``, never thinner
  than the current one; when it does not (the seed), the current capsule grown by
  ``max_speed * horizon_s``, i.e. by ``max_speed * (latency + horizon)`` in all, what
  ``tracker_node`` publishes today.

A joint the tracker reports missing has no bone to put a capsule on; with ``missing="reach"``
(the default) the envelope then holds every place the limb can reach: a sphere around the
parent joint of radius bone(s) + hand + the same margins (elbow missing: around the shoulder
with the whole arm's reach; wrist missing: around the elbow with the forearm's). With
``missing="drop"`` the limb is left out (what the markers show).

Sizes: the defaults make the envelope hold 99% of the true arm surface when the joints are
exact (``k_sigma`` covers the rest, see :class:`EnvelopeConfig`); a tracker that reports no
sigma is taken at its word (sigma 0) and its containment shows how much that word is worth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from ..joints import L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, R_ELBOW, R_SHOULDER, R_WRIST
from .shapes import ARM_BONES, ARM_RADIUS, SegmentShape

MISSING = ("reach", "drop")
#: per arm: (name, shoulder, elbow, wrist, upper-arm bone index, forearm bone index) in ARM_BONES
ARMS: tuple[tuple[str, int, int, int, int, int], ...] = (
    ("right", R_SHOULDER, R_ELBOW, R_WRIST, 0, 1),
    ("left", L_SHOULDER, L_ELBOW, L_WRIST, 2, 3),
)


@dataclass(frozen=True)
class Capsule(SegmentShape):
    """Every point within ``radius`` of the segment ``a``-``b`` (3,) (m); a sphere if a == b."""

    name: str
    a: np.ndarray
    b: np.ndarray
    radius: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance of each point to the segment (m)."""
        return segment_distance(np.asarray(points, dtype=float).reshape(-1, 3), self.a, self.b)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: inside or on the surface."""
        return self.distance(points) <= self.radius

    def grown(self, margin: float) -> "Capsule":
        """The same capsule with ``margin`` (m) more radius."""
        return Capsule(self.name, self.a, self.b, self.radius + float(margin))

    def as_cylinder(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The flat-capped cylinder (a, b, radius) that holds this capsule: the caps pushed out
        by the radius (:func:`inflate_cylinder` of the bare segment)."""
        return inflate_cylinder(self.a, self.b, 0.0, self.radius)


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distances from ``points`` (N, 3) to the segment a-b."""
    a = np.asarray(a, dtype=float)
    d = np.asarray(b, dtype=float) - a
    rel = points - a
    dd = float(d @ d)
    if dd <= 0.0:
        return np.sqrt(np.einsum("ij,ij->i", rel, rel))
    u = np.clip(rel @ d / dd, 0.0, 1.0)
    off = rel - u[:, None] * d
    return np.sqrt(np.einsum("ij,ij->i", off, off))


def inflate_cylinder(a: np.ndarray, b: np.ndarray, radius: float,
                     margin: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A flat-capped cylinder grown by ``margin`` everywhere: each cap pushed ``margin`` out along
    the axis, the radius + ``margin`` (so it holds every point within ``margin`` of the
    original). (Moved here from ``nodes/tracker_node.py``.)"""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = b - a
    n = float(np.linalg.norm(d))
    axis = d / n if n > 0 else np.array([0.0, 0.0, 1.0])
    return a - margin * axis, b + margin * axis, float(radius) + float(margin)


def prediction_margin(max_speed: float, horizon_s: float, latency_s: float) -> float:
    """How far a hand can move from what was seen until the end of the horizon (m): the
    fallback growth of the predicted envelope. (Moved here from ``nodes/tracker_node.py``.)"""
    return float(max_speed) * (float(horizon_s) + max(0.0, float(latency_s)))


@dataclass(frozen=True)
class EnvelopeConfig:
    """How the envelope is sized (m, s, m/s).

    ``k_sigma`` 3.0: the tracker's sigma is per axis; for a calibrated Gaussian joint error the
    distance that matters to a capsule is the error across the bone (2-D), within 3.0 sigma
    99% of the time (chi-squared, 2 degrees of freedom: sqrt(9.21) = 3.03), and the full 3-D
    error within 3.0 sigma 97% of the time; the predictor's sigma is calibrated so
    (``prediction.PredictorConfig``).
    ``max_speed`` 1.6: the hand speed of ISO 13855 (the robot-safety figure), for the latency
    and, without a prediction, the horizon.
    ``body_margin`` and ``hand_length``: what the tracker's 5 cm cylinders from shoulder to wrist
    miss of a real arm when the joints are exact: the loose sleeve and the fold hanging under
    the upper arm (up to 12 cm from the bone), a glove wider than the forearm, the hand
    (0.17-0.21 m past the wrist on the 5six subjects). On the *true* joints (no latency), over
    six sequences (all actions, all subjects, 405 frames) of the capsule body, the envelope
    holds of the true arm surface: 61% with both 0 (the bare 5 cm cylinders), 75% with the hand
    alone, 98.3 / 99.3 / 99.7% with a margin of 2 / 3 / 4 cm: 4 cm and 12 cm leave the
    tracker's own error most of the 1% the 99% target allows.
    The radius under the margin is the tracker's cylinder radius (:func:`bone_radii`), which
    the default tracker measures from the cloud (``BodyCalibration``: ``max(r_u, r_f)`` on all
    four bones; the seed keeps the thesis's 5 cm). The skinned body's gowned arm is thicker than
    5 cm (``bench/arm_geometry.py``, 90 frames of the 30 5six sequences, true joints: the upper
    arm's surface 52-63 mm from the bone in the median, 76-105 mm at the 99th percentile, most
    of the far points under the arm, the sleeve hanging; the forearm 53 mm near the elbow to
    26 mm at the wrist in the median, 75 to 53 mm at the 99th), so with fixed 5 cm cylinders
    this margin holds 98.1% there, with the measured radius 99.8-99.9% (procedural and mocap
    tune halves, ``bench/envelope_bench.py``; 100% on the frames of
    ``test_default_envelope_on_true_joints_holds_the_rendered_arm``). What it misses then is
    mostly the hand bent off the forearm's line (12-24 cm from the wrist, 20-60 deg off the
    axis). Each bone on its own radius (the forearm's ``r_f``, 7-20 mm thinner) was tried: the
    mean radius 7 mm smaller on the true joints, but the forearm's capsule also holds the hand,
    which is no thinner than the upper arm, and the hand's misses doubled (true-joint
    containment 99.8 -> 99.5% procedural, 99.9 -> 99.8% mocap, one clip 99.2 -> 97.8%).
    ``k_sigma_predicted``: the same for the predicted envelope (None: ``k_sigma``).
    ``missing``: "reach" or "drop" (module docstring); ``upper_arm_max`` / ``forearm_max``: the
    bone lengths a reach sphere assumes (the 5six subjects have 0.26-0.33 / 0.23-0.29 m).
    """

    k_sigma: float = 3.0
    k_sigma_predicted: float | None = None
    max_speed: float = 1.6
    body_margin: float = 0.04
    hand_length: float = 0.12
    missing: str = "reach"
    upper_arm_max: float = 0.34
    forearm_max: float = 0.30

    def __post_init__(self) -> None:
        if self.missing not in MISSING:
            raise ValueError(f"EnvelopeConfig.missing must be one of {MISSING}, got {self.missing!r}")
        kp = self.k_sigma_predicted
        if kp is not None and not (isinstance(kp, (int, float)) and np.isfinite(kp) and kp >= 0):
            raise ValueError(f"EnvelopeConfig.k_sigma_predicted must be None or >= 0, got {self.k_sigma_predicted!r}")
        for k in ("k_sigma", "max_speed", "body_margin", "hand_length", "upper_arm_max", "forearm_max"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"EnvelopeConfig.{k} must be a finite number >= 0, got {v!r}")


def _finite(p: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(p)))


def arm_envelope(joints: np.ndarray, present: np.ndarray, radius: Sequence[float] | float,
                 sigma: np.ndarray | None, margin: float, config: EnvelopeConfig = EnvelopeConfig(),
                 floor: Sequence[float] | None = None) -> tuple[Capsule, ...]:
    """The capsules of both arms for joints (9, 3) with presence (9,): per bone radius
    ``radius[bone] + body_margin + k_sigma * max(sigma of its joints) + margin``, at least
    ``floor[bone]`` (when given); the forearm continued ``hand_length`` past the wrist; a missing
    joint as :class:`EnvelopeConfig` ``missing`` says. ``sigma`` None: 0."""
    c = config
    j = np.asarray(joints, dtype=float).reshape(N_JOINTS, 3)
    ok = np.asarray(present, dtype=bool).reshape(N_JOINTS) & np.all(np.isfinite(j), axis=1)
    sig = np.zeros(N_JOINTS) if sigma is None else np.nan_to_num(np.asarray(sigma, dtype=float).reshape(N_JOINTS),
                                                                  nan=0.0, posinf=0.0)
    rad = np.broadcast_to(np.asarray(radius, dtype=float), (len(ARM_BONES),))
    out: list[Capsule] = []

    def r_of(bone: int, joints_: tuple[int, ...]) -> float:
        r = float(rad[bone]) + c.body_margin + c.k_sigma * float(max(sig[i] for i in joints_)) + float(margin)
        return max(r, float(floor[bone])) if floor is not None else r

    for side, s, e, w, ub, fb in ARMS:
        if not ok[s]:
            continue  # no shoulder: nothing to hang the arm on (the seed's shoulders are fixed)
        if not ok[e]:
            if c.missing == "reach":
                reach = c.upper_arm_max + c.forearm_max + c.hand_length
                out.append(Capsule(f"{side}_arm_reach", j[s].copy(), j[s].copy(), reach + r_of(ub, (s,))))
            continue
        out.append(Capsule(ARM_BONES[ub][0], j[s].copy(), j[e].copy(), r_of(ub, (s, e))))
        if not ok[w]:
            if c.missing == "reach":
                out.append(Capsule(f"{side}_forearm_reach", j[e].copy(), j[e].copy(),
                                   c.forearm_max + c.hand_length + r_of(fb, (e,))))
            continue
        d = j[w] - j[e]
        n = float(np.linalg.norm(d))
        tip = j[w] + (c.hand_length / n) * d if n > 1e-9 else j[w].copy()
        out.append(Capsule(ARM_BONES[fb][0], j[e].copy(), tip, r_of(fb, (e, w))))
    return tuple(out)


def bone_radii(result: Any) -> np.ndarray:
    """(4,) the tracker's cylinder radius of each arm bone (``ARM_RADIUS`` where it has none)."""
    cyl = getattr(result, "cylinders", None) or ()
    r = np.full(len(ARM_BONES), ARM_RADIUS)
    for i, cy in enumerate(cyl[:len(ARM_BONES)]):
        r[i] = float(cy.radius)
    return r


@dataclass(frozen=True)
class Envelopes:
    """The two envelopes of one tracker output. ``horizon_s``: what ``predicted`` is for (after
    the stamp, plus the latency); ``fallback``: True when the tracker gave no prediction and the
    predicted envelope is the current one grown by ``max_speed * horizon_s``."""

    current: tuple[Capsule, ...]
    predicted: tuple[Capsule, ...]
    horizon_s: float
    fallback: bool


def current_envelope(result: Any, latency_s: float = 0.0,
                     config: EnvelopeConfig = EnvelopeConfig()) -> tuple[Capsule, ...]:
    """The current envelope of a :class:`~.tracker.TrackResult` (``joints``, ``present``,
    ``cylinders``, ``sigma``) published ``latency_s`` after its stamp."""
    margin = config.max_speed * max(0.0, float(latency_s))
    return arm_envelope(result.joints, result.present, bone_radii(result), getattr(result, "sigma", None), margin,
                        config)


def envelopes(result: Any, latency_s: float = 0.0, horizon_s: float = 0.3,
              config: EnvelopeConfig = EnvelopeConfig()) -> Envelopes:
    """Both envelopes of a TrackResult. With ``result.predicted`` (the tracker's own prediction,
    for ``result.horizon_s``), the predicted capsules run between the predicted joints, radius
    with ``k_sigma * predicted_sigma`` (sigma 0 if it gives none), floored at the current
    radius of the bone; ``horizon_s`` is then the tracker's. Without, the fallback: the current
    envelope grown by ``max_speed * horizon_s``."""
    c = config
    lat = max(0.0, float(latency_s))
    cur = current_envelope(result, lat, c)
    pred = getattr(result, "predicted", None)
    if pred is None:
        grow = c.max_speed * max(0.0, float(horizon_s))
        return Envelopes(cur, tuple(x.grown(grow) for x in cur), float(horizon_s), True)
    h = float(getattr(result, "horizon_s", horizon_s) or 0.0)
    radii = bone_radii(result)
    floor = _current_radii(result, lat, c)
    present = np.asarray(result.present, dtype=bool) & np.all(np.isfinite(pred), axis=1)
    kp = c.k_sigma if c.k_sigma_predicted is None else c.k_sigma_predicted
    p_env = arm_envelope(pred, present, radii, getattr(result, "predicted_sigma", None), c.max_speed * lat,
                         replace(c, k_sigma=kp), floor=floor)
    return Envelopes(cur, p_env, h, False)


def _current_radii(result: Any, latency_s: float, c: EnvelopeConfig) -> np.ndarray:
    """(4,) the current envelope's radius of each bone if it had both joints."""
    sig = getattr(result, "sigma", None)
    sig = np.zeros(N_JOINTS) if sig is None else np.nan_to_num(np.asarray(sig, dtype=float), nan=0.0, posinf=0.0)
    r = bone_radii(result)
    out = np.empty(len(ARM_BONES))
    for i, (_, p, ch) in enumerate(ARM_BONES):
        out[i] = r[i] + c.body_margin + c.k_sigma * max(sig[p], sig[ch]) + c.max_speed * latency_s
    return out


def contains(capsules: Sequence[Capsule], points: np.ndarray) -> np.ndarray:
    """(N,) bool: each point inside at least one capsule (the envelope is their union)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    inside = np.zeros(len(pts), dtype=bool)
    for cap in capsules:
        if not inside.all():
            inside |= segment_distance(pts, cap.a, cap.b) <= cap.radius
    return inside


def mean_radius(capsules: Sequence[Capsule]) -> float:
    """Mean radius of the capsules (m; NaN for none)."""
    return float(np.mean([c.radius for c in capsules])) if len(capsules) else float("nan")


__all__ = ["ARMS", "Capsule", "EnvelopeConfig", "Envelopes", "MISSING", "arm_envelope", "bone_radii", "contains",
           "current_envelope", "envelopes", "inflate_cylinder", "mean_radius", "prediction_margin",
           "segment_distance"]
