"""The kinematic tree of thesis 3.3.1.1: fixed torso, two 2-DoF joints per arm in spherical angles.

Chest, neck, head and shoulders are fixed per subject (from the body config, thesis 3.3.4). Each
arm has two free joints, both given as (elevation, azimuth) of a bone of fixed length::

    elbow = shoulder + upper_arm * dir(el_e, az_e)
    wrist = elbow    + forearm   * dir(el_w, az_w)

in a local *arm frame* that is the body frame translated to the parent joint (it does not turn
with the upper arm, so the wrist's angles are those of the forearm's direction in the body frame).

Arm frame (the convention that makes the thesis's right-elbow limits of Fig. 3.25 read
elevation [-90, 90] deg, azimuth [-90, 60] deg):

* local x = the body's forward (+X of the workcell for the seed, the person faces the table);
* local y = *inwards*, towards the body's midline: +Y (the person's left) for the right arm,
  -Y for the left arm, so the left arm is the mirror image of the right and uses the same limits;
* local z = up (+Z).

``dir(el, az) = (cos el cos az, cos el sin az, sin el)``: elevation is up from the horizontal
plane; azimuth is measured in the horizontal plane from straight ahead, positive inwards. So
``az = -90 deg`` is the arm pointing sideways-out, ``0`` straight ahead, ``+60`` across the chest,
and ``az < -90`` would be behind the back (which the limits exclude, as the thesis says: "all
the relevant movements ... happen in front of the person").

(Measuring azimuth from the sideways-out arm, positive forward, would need [0, 150] deg for the
same range: with [-90, 60] in that reading the arm could never point ahead, which every 5six
action does; hence this choice.)

Angles are radians; arrays are vectorised over particles, ``angles[..., 0]`` = elevation,
``angles[..., 1]`` = azimuth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .body_config import BodyConfig
from ..joints import (
    CHEST,
    HEAD,
    L_ELBOW,
    L_SHOULDER,
    L_WRIST,
    N_JOINTS,
    NECK,
    R_ELBOW,
    R_SHOULDER,
    R_WRIST,
)

EL, AZ = 0, 1
RIGHT, LEFT = "right", "left"
SIDES: tuple[str, ...] = (RIGHT, LEFT)

#: (shoulder, elbow, wrist) joint indices per side.
ARM_JOINTS: dict[str, tuple[int, int, int]] = {
    RIGHT: (R_SHOULDER, R_ELBOW, R_WRIST),
    LEFT: (L_SHOULDER, L_ELBOW, L_WRIST),
}
FIXED_JOINTS: tuple[int, ...] = (CHEST, NECK, HEAD, R_SHOULDER, L_SHOULDER)


def arm_frame(side: str, body_rotation: np.ndarray | None = None) -> np.ndarray:
    """3x3 matrix whose columns are the arm frame's x (forward), y (inwards), z (up) axes in the
    workcell frame. ``body_rotation`` (rows: body forward, left, up in the workcell) defaults to
    the workcell axes (the thesis: the person faces +X). Raises ``ValueError`` for a bad side."""
    R = np.eye(3) if body_rotation is None else np.asarray(body_rotation, dtype=float)
    if side == RIGHT:
        inward = 1.0
    elif side == LEFT:
        inward = -1.0
    else:
        raise ValueError(f"side must be {RIGHT!r} or {LEFT!r}, got {side!r}")
    return np.stack([R[0], inward * R[1], R[2]], axis=1)


def direction(angles: np.ndarray) -> np.ndarray:
    """Unit vectors (..., 3) in the arm frame from angles (..., 2) = (elevation, azimuth)."""
    a = np.asarray(angles, dtype=float)
    el, az = a[..., EL], a[..., AZ]
    ce = np.cos(el)
    out = np.empty(a.shape[:-1] + (3,))
    np.multiply(ce, np.cos(az), out=out[..., 0])
    np.multiply(ce, np.sin(az), out=out[..., 1])
    np.sin(el, out=out[..., 2])
    return out


def angles_of(vectors: np.ndarray) -> np.ndarray:
    """(elevation, azimuth) (..., 2) of arm-frame vectors (..., 3) (any non-zero length);
    azimuth in (-pi, pi], elevation in [-pi/2, pi/2]."""
    v = np.asarray(vectors, dtype=float)
    h = np.hypot(v[..., 0], v[..., 1])
    return np.stack([np.arctan2(v[..., 2], h), np.arctan2(v[..., 1], v[..., 0])], axis=-1)


@dataclass(frozen=True)
class JointLimits:
    """Box limits on (elevation, azimuth), radians, inclusive."""

    el_min: float
    el_max: float
    az_min: float
    az_max: float

    @staticmethod
    def from_degrees(el: tuple[float, float], az: tuple[float, float]) -> "JointLimits":
        """The limits given in degrees: ``el`` (min, max), ``az`` (min, max)."""
        return JointLimits(*np.radians([el[0], el[1], az[0], az[1]]).tolist())

    @property
    def low(self) -> np.ndarray:
        """(el_min, az_min) (2,)."""
        return np.array([self.el_min, self.az_min])

    @property
    def high(self) -> np.ndarray:
        """(el_max, az_max) (2,)."""
        return np.array([self.el_max, self.az_max])

    def contains(self, angles: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Bool (...,): each angle pair within the limits (to ``tol`` rad)."""
        a = np.asarray(angles, dtype=float)
        return np.all((a >= self.low - tol) & (a <= self.high + tol), axis=-1)

    def clip(self, angles: np.ndarray) -> np.ndarray:
        """Angles (..., 2) clipped into the limits."""
        return np.clip(np.asarray(angles, dtype=float), self.low, self.high)


#: Thesis Fig. 3.25: the right elbow w.r.t. the right shoulder (the left mirrored).
ELBOW_LIMITS = JointLimits.from_degrees((-90.0, 90.0), (-90.0, 60.0))
#: The thesis only says the wrist's limits are "analogous". Ours: any elevation, the forearm
#: from sideways-out to 120 deg inwards (the stacked forearms of action 5 point ~100 deg in).
WRIST_LIMITS = JointLimits.from_degrees((-90.0, 90.0), (-90.0, 120.0))


class KinematicTree:
    """Fixed torso + per-arm spherical joints. ``body_rotation`` (rows forward, left, up)
    defaults to the workcell axes, as the thesis assumes the person faces the table."""

    def __init__(self, body: BodyConfig, upper_arm: float, forearm: float,
                 body_rotation: np.ndarray | None = None) -> None:
        if not (upper_arm > 0 and forearm > 0):
            raise ValueError(f"bone lengths must be positive, got {upper_arm}, {forearm}")
        self.body = body
        self.upper_arm = float(upper_arm)
        self.forearm = float(forearm)
        self.frames = {s: arm_frame(s, body_rotation) for s in SIDES}

    def to_world(self, side: str, local: np.ndarray) -> np.ndarray:
        """Arm-frame vectors (..., 3) -> workcell vectors."""
        return np.asarray(local, dtype=float) @ self.frames[side].T

    def to_local(self, side: str, world: np.ndarray) -> np.ndarray:
        """Workcell vectors (..., 3) into ``side``'s arm frame."""
        return np.asarray(world, dtype=float) @ self.frames[side]

    def elbows(self, side: str, angles: np.ndarray) -> np.ndarray:
        """Elbow positions (..., 3) for elbow angles (..., 2)."""
        return self.body.shoulder(side) + self.upper_arm * self.to_world(side, direction(angles))

    def wrists(self, side: str, elbow: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Wrist positions (..., 3) from elbow position(s) (3,) or (..., 3) and wrist angles."""
        return np.asarray(elbow, dtype=float) + self.forearm * self.to_world(side, direction(angles))

    def elbow_angles(self, side: str, elbow: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`elbows` (the direction only; the length is ignored)."""
        return angles_of(self.to_local(side, np.asarray(elbow, dtype=float) - self.body.shoulder(side)))

    def wrist_angles(self, side: str, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
        """The wrist's (el, az) (..., 2) from elbow and wrist positions (..., 3)."""
        return angles_of(self.to_local(side, np.asarray(wrist, dtype=float) - np.asarray(elbow, dtype=float)))

    def pose(self, angles: dict[str, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """The nine joints (9, 3) from ``{side: (elbow_angles (2,), wrist_angles (2,))}``."""
        j = np.full((N_JOINTS, 3), np.nan)
        b = self.body
        j[CHEST], j[NECK], j[HEAD] = b.chest, b.neck, b.head
        for side in SIDES:
            s, e, w = ARM_JOINTS[side]
            j[s] = b.shoulder(side)
            if side in angles:
                ea, wa = angles[side]
                j[e] = self.elbows(side, ea)
                j[w] = self.wrists(side, j[e], wa)
        return j


class Constraint:
    """A kinematic restriction beyond the angle limits: which bone hypotheses are feasible.
    The base class allows everything (the seed: the angle limits alone)."""

    def feasible(self, parent: np.ndarray, child: np.ndarray) -> np.ndarray:
        """Bool (P,) for bones from ``parent`` (3,)|(P, 3) to ``child`` (P, 3)."""
        return np.ones(len(np.atleast_2d(child)), dtype=bool)


class TorsoExclusion(Constraint):
    """Bones may not pass through the torso box (thesis 3.3.3: restrictions "that prevent the arm
    cylinders to end up inside of the torso"): infeasible when a point at ``fractions`` of the
    bone lies inside the box. ``box`` is a ``shapes.Box``; the parent end is not tested, the
    shoulders sit on the box's sides."""

    def __init__(self, box, fractions: tuple[float, ...] = (0.5, 0.75, 1.0)) -> None:
        self.box = box
        self.fractions = np.asarray(fractions, dtype=float)

    def feasible(self, parent: np.ndarray, child: np.ndarray) -> np.ndarray:
        """Bool (M,): the bones ``parent`` -> ``child`` (M, 3) that do not cross the torso box."""
        child = np.ascontiguousarray(np.atleast_2d(np.asarray(child, dtype=np.float64)))
        parent = np.ascontiguousarray(np.broadcast_to(np.asarray(parent, dtype=np.float64), child.shape))
        b = self.box
        return _outside_box(parent, child, self.fractions, np.asarray(b.centre, dtype=np.float64),
                            np.ascontiguousarray(b.axes, dtype=np.float64), np.asarray(b.half_extents, dtype=np.float64))

    def feasible_reference(self, parent: np.ndarray, child: np.ndarray) -> np.ndarray:
        """:meth:`feasible` in numpy (the reference for the kernel's test)."""
        child = np.atleast_2d(np.asarray(child, dtype=float))
        parent = np.broadcast_to(np.asarray(parent, dtype=float), child.shape)
        pts = parent[:, None, :] + self.fractions[None, :, None] * (child - parent)[:, None, :]
        return ~self.box.contains(pts).any(axis=1)


@njit(cache=True)
def bone_crosses_box(parents, kp, child, i, fractions, centre, axes, half):
    """Whether a point at one of ``fractions`` of the bone ``parents[kp]`` -> ``child[i]`` lies in
    the oriented box (``centre``, rows of ``axes``, ``half`` extents)."""
    for f in fractions:
        inside = True
        for a in range(3):
            loc = 0.0
            for d in range(3):
                p = parents[kp, d] + f * (child[i, d] - parents[kp, d])
                loc += (p - centre[d]) * axes[a, d]
            if abs(loc) > half[a]:
                inside = False
                break
        if inside:
            return True
    return False


@njit(cache=True)
def _outside_box(parent, child, fractions, centre, axes, half):
    """Bool (P,): no point at ``fractions`` of the bone parent -> child inside the oriented box."""
    n = child.shape[0]
    out = np.ones(n, dtype=np.bool_)
    for i in range(n):
        if bone_crosses_box(parent, i, child, i, fractions, centre, axes, half):
            out[i] = False
    return out
