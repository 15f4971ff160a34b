"""The torso state of one frame and the anthropometry it is built by (issue 6, thesis 3.3.4).

Frames and conventions: the workcell frame (DESIGN: +Z up, the clinician faces +X, towards the
table). ``yaw`` is the facing direction in the XY plane, 0 = +X, counter-clockwise positive;
``lean`` tilts the upper body forward about the hips (positive = forward), as the synthetic
motions' pitch does; ``roll`` then bends it sideways about its (leaned) forward axis (positive:
towards the right, the left shoulder up; issue 11: people raising one hand bend the trunk
12-18 degrees away from it, the shoulders tilting with it; thoracolumbar lateral flexion reaches
35 degrees, AAOS / Norkin & White). The rotation rows are (forward, left, up) of the upper body.

Anthropometry (fractions of the standing height H). Segment data of Winter, *Biomechanics and
Motor Control of Human Movement* (4th ed., 2009, Fig. 4.1, after Drillis & Contini 1966):
acromion 0.818 H, eye 0.936 H, greater trochanter (hip) 0.530 H, upper arm 0.186 H, forearm
0.146 H, hand 0.108 H, biacromial breadth 0.259 H. Those are surface landmarks; we need joint
centres, which lie inside (our assumption: the shoulder joint's centre a few cm below and
inside the acromion), so shoulders at 0.82 H - 5 cm, 0.22 H apart, and an upper arm (joint
centre to elbow) of about 0.172 H. The chest joint is the thesis's torso centroid (0.74 H), the head joint
the head's centre (0.93 H, near the eyes). The five synthetic subjects (``synth/subjects.py``)
were built with the same rules: upper arm / H = 0.165-0.172 (Winter's 0.186 H would
overestimate them by 2.7-3.4 cm), forearm / H = 0.146-0.152, shoulder width / H = 0.196-0.259.
These ratios are only priors; the estimators replace the widths and bones by measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...joints import CHEST, HEAD, L_SHOULDER, N_JOINTS, NECK, R_SHOULDER
from ..body_config import BodyConfig, shoulder_of


# -- anthropometric ratios (see the module docstring) -------------------------------------------
HIP_FRACTION = 0.52  # the pivot the upper body leans about (Winter: trochanter 0.530 H)
CHEST_FRACTION = 0.74  # torso centroid
NECK_FRACTION = 0.82  # (Winter: acromion 0.818 H)
HEAD_FRACTION = 0.93  # head centre (Winter: eye 0.936 H)
SHOULDER_BELOW_NECK = 0.05  # m, glenohumeral centre below the neck's level
SHOULDER_WIDTH_FRACTION = 0.22  # joint centres (Winter: biacromial 0.259 H)
UPPER_ARM_FRACTION = 0.172  # joint centre to elbow (Winter: acromion to elbow 0.186 H)
FOREARM_FRACTION = 0.146  # Winter
HAND_FRACTION = 0.108  # Winter: wrist to finger tip
ARM_RADIUS_PRIOR = 0.045  # m, a sleeved upper arm / forearm average
# Measured on the synthetic renderer (not anatomy): the far side of a bent elbow lies this many
# of the upper arm's seen radii beyond the elbow joint, and the 98th percentile of a hand's
# points this far short of the finger tips.
ELBOW_RADII = 1.3
HAND_TIP_UNSEEN = 0.035  # m: the visible forearm and hand end this far short of the finger tips (measured: bench/torso_bench.py)

MIN_HEIGHT, MAX_HEIGHT = 1.2, 2.2  # what counts as a standing person (m)
MIN_PERSON_POINTS = 300

UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class TorsoState:
    """The torso of one frame, workcell frame (m, rad).

    ``chest`` ... ``left_shoulder`` (3,) the five torso joints (the seed's body config);
    ``yaw`` the facing direction (0 = +X); ``lean`` the forward tilt of the upper body;
    ``height`` the standing height (top of the head above the floor, upright);
    ``upper_arm``, ``forearm`` bone lengths and ``arm_radius`` the limb radius (estimates: priors
    from the height until measured); ``confidence`` 0..1 (how much of the torso was seen and fitted);
    ``shoulder_width`` between the shoulder joints; ``half_width``/``half_depth`` the chest slice's
    semi-axes (across / front to back, the torso's size for a shape model); ``dims_frozen``
    (height and shoulder width no longer change) and ``bones_frozen`` (bones and radius no longer
    change); ``velocity`` (3,) of the chest (m/s, 0 from a single frame); ``stamp_ns``;
    ``residual``/``yaw_residual`` how far this frame's estimate was from the track's prediction
    (0 without a track; a torso that jumps is one to be unsure of)."""

    chest: np.ndarray
    neck: np.ndarray
    head: np.ndarray
    right_shoulder: np.ndarray
    left_shoulder: np.ndarray
    yaw: float
    lean: float = 0.0
    height: float = float("nan")
    upper_arm: float = float("nan")
    forearm: float = float("nan")
    arm_radius: float = ARM_RADIUS_PRIOR
    confidence: float = 0.0
    shoulder_width: float = float("nan")
    half_width: float = float("nan")
    half_depth: float = float("nan")
    dims_frozen: bool = False
    bones_frozen: bool = False
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    stamp_ns: int | None = None
    shoulder_drop: float = float("nan")  # the shoulder joints below the head top (m, along the axis); nan: the ratios
    residual: float = 0.0  # this frame's chest estimate off the filter's prediction (m, horizontal)
    yaw_residual: float = 0.0  # ... and its yaw (rad)
    roll: float = 0.0  # the sideways bend (rad, positive: towards the right), after the lean
    # 0..1: how well this frame's section pins its shoulder line (a nearly round one mirrors
    # about any line: its turn rate is weighed less in the track, see EstimatorSettings.yaw_aspect)
    yaw_confidence: float = 1.0

    # -- construction ------------------------------------------------------------------------
    @staticmethod
    def from_pose(chest: np.ndarray, yaw: float, lean: float, height: float, shoulder_width: float,
                  **kw) -> "TorsoState":
        """The rigid upper-body model: neck, head and shoulders from the chest, the rotation
        (yaw, lean) and the dimensions, by the ratios of the module docstring (the upper body
        turns and leans as one piece). ``kw``: the other fields."""
        c = np.asarray(chest, dtype=float).copy()
        _, l, u = _axes(yaw, lean, float(kw.get("roll", 0.0)))
        H = float(height)
        dn = (NECK_FRACTION - CHEST_FRACTION) * H
        drop = float(kw.get("shoulder_drop", math.nan))
        sh = c + ((1.0 - CHEST_FRACTION) * H - drop if math.isfinite(drop) else dn - SHOULDER_BELOW_NECK) * u
        half = 0.5 * float(shoulder_width)
        kw.setdefault("upper_arm", UPPER_ARM_FRACTION * H)
        kw.setdefault("forearm", FOREARM_FRACTION * H)
        return TorsoState(chest=c, neck=c + dn * u, head=c + (HEAD_FRACTION - CHEST_FRACTION) * H * u,
                          right_shoulder=sh - half * l, left_shoulder=sh + half * l,
                          yaw=float(yaw), lean=float(lean), height=H, shoulder_width=float(shoulder_width), **kw)

    def moved(self, chest: np.ndarray | None = None, yaw: float | None = None, lean: float | None = None,
              **kw) -> "TorsoState":
        """The same body at another pose (the joints rebuilt by :meth:`from_pose`)."""
        fields_ = {k: getattr(self, k) for k in ("upper_arm", "forearm", "arm_radius", "confidence", "half_width",
                                                 "half_depth", "dims_frozen", "bones_frozen", "velocity",
                                                 "stamp_ns", "shoulder_drop", "roll")}
        fields_.update(kw)
        h = fields_.pop("height", self.height)
        sw = fields_.pop("shoulder_width", self.shoulder_width)
        return TorsoState.from_pose(self.chest if chest is None else chest, self.yaw if yaw is None else yaw,
                                    self.lean if lean is None else lean, h, sw, **fields_)

    # -- views -------------------------------------------------------------------------------
    def rotation(self) -> np.ndarray:
        """3x3, rows forward, left, up of the upper body in the workcell frame (the lean tilts
        forward and up; the roll tilts left and up about forward). With ``lean`` and ``roll`` 0
        it is :func:`.shapes.body_axes`."""
        return np.stack(_axes(self.yaw, self.lean, self.roll))

    def heading(self) -> np.ndarray:
        """3x3, rows forward, left, up with the lean left out (up = +Z)."""
        return np.stack(_axes(self.yaw, 0.0))

    def joints(self) -> np.ndarray:
        """(9, 3) in ``joints.JOINT_NAMES`` order: the five torso joints, NaN for the arms."""
        j = np.full((N_JOINTS, 3), np.nan)
        j[CHEST], j[NECK], j[HEAD] = self.chest, self.neck, self.head
        j[R_SHOULDER], j[L_SHOULDER] = self.right_shoulder, self.left_shoulder
        return j

    def shoulder(self, side: str) -> np.ndarray:
        """The ``side`` (``right``/``left``) shoulder joint (3,)."""
        return shoulder_of(self, side)

    def body_config(self) -> BodyConfig:
        """The five torso joints as a :class:`.body_config.BodyConfig` (for the KinematicTree and
        the shape model)."""
        return BodyConfig(chest=self.chest.copy(), neck=self.neck.copy(), head=self.head.copy(),
                          right_shoulder=self.right_shoulder.copy(), left_shoulder=self.left_shoulder.copy(),
                          subject="estimated", error_m=None)


def _axes(yaw: float, lean: float, roll: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cy, sy = math.cos(yaw), math.sin(yaw)
    cl, sl = math.cos(lean), math.sin(lean)
    f0 = np.array([cy, sy, 0.0])
    left = np.array([-sy, cy, 0.0])
    up = cl * UP + sl * f0
    fwd = cl * f0 - sl * UP
    if roll != 0.0:
        cr, sr = math.cos(roll), math.sin(roll)
        left, up = cr * left + sr * up, cr * up - sr * left
    return fwd, left, up


def _quantile(x: np.ndarray, q: float) -> float:
    """The ``q`` (0..1) order statistic of ``x`` (no interpolation; cheaper than np.percentile)."""
    k = int(round(q * (len(x) - 1)))
    return float(np.partition(x, k)[k])


def alpha_beta_gains(dt: float, accel: float, noise: float) -> tuple[float, float]:
    """Steady-state alpha-beta gains (Kalata 1984) for a frame interval ``dt`` (s), a random
    acceleration of ``accel`` (units/s^2) and a measurement noise of ``noise`` (units, one sd):
    tracking index L = accel dt^2 / noise, r = (4 + L - sqrt(8 L + L^2)) / 4, alpha = 1 - r^2,
    beta = 2 (2 - alpha) - 4 r. A higher frame rate gives smaller gains per frame but about the
    same response in time."""
    lam = accel * dt * dt / max(noise, 1e-9)
    r = (4.0 + lam - math.sqrt(8.0 * lam + lam * lam)) / 4.0
    alpha = 1.0 - r * r
    return alpha, 2.0 * (2.0 - alpha) - 4.0 * r


def wrap_angle(a: float) -> float:
    """``a`` into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def height_priors(height: float) -> dict[str, float]:
    """Bone lengths and shoulder width from the standing height (the module docstring's ratios)."""
    h = float(height)
    return {"upper_arm": UPPER_ARM_FRACTION * h, "forearm": FOREARM_FRACTION * h,
            "shoulder_width": SHOULDER_WIDTH_FRACTION * h, "hand": HAND_FRACTION * h}
