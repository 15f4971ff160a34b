"""The shape model of thesis 3.3.1.2: cylinders on the arm bones, a box torso, a head cylinder.

Everything is in the workcell frame so a node can publish it as is: a :class:`Cylinder` is its two
cap centres ``a``, ``b`` and a radius (a Marker.CYLINDER has its pose at :attr:`Cylinder.centre`,
z along :attr:`Cylinder.axis`, scale.z = :attr:`Cylinder.length`); a :class:`Box` is its centre,
its axes (rows, unit vectors) and half extents along them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..joints import L_ELBOW, L_SHOULDER, L_WRIST, R_ELBOW, R_SHOULDER, R_WRIST
from .body_config import BodyConfig
from .likelihood import inside_cylinder_reference

#: The arm bones the tracker fits, as (name, parent joint, child joint), in the tracker's order.
ARM_BONES: tuple[tuple[str, int, int], ...] = (
    ("right_upper_arm", R_SHOULDER, R_ELBOW),
    ("right_forearm", R_ELBOW, R_WRIST),
    ("left_upper_arm", L_SHOULDER, L_ELBOW),
    ("left_forearm", L_ELBOW, L_WRIST),
)

ARM_RADIUS = 0.05  # thesis 3.3.1.2 and 4.5.1: 10 cm wide cylinders


class SegmentShape:
    """What a shape around a segment ``a``-``b`` (3,) knows of it: length, centre, axis (the
    cylinders of the shape model and the capsules of the protective envelope)."""

    a: np.ndarray
    b: np.ndarray

    @property
    def length(self) -> float:
        """Distance from ``a`` to ``b`` (m)."""
        return float(np.linalg.norm(self.b - self.a))

    @property
    def centre(self) -> np.ndarray:
        """Midpoint of ``a`` and ``b`` (3,)."""
        return 0.5 * (self.a + self.b)

    @property
    def axis(self) -> np.ndarray:
        """Unit vector from ``a`` to ``b`` (+Z when they coincide)."""
        d = self.b - self.a
        n = np.linalg.norm(d)
        return d / n if n > 0 else np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Cylinder(SegmentShape):
    """A finite cylinder: cap centres ``a``, ``b`` (3,) and ``radius`` (m); ``present`` False
    when the tracker reports the bone's child joint missing."""

    name: str
    a: np.ndarray
    b: np.ndarray
    radius: float
    present: bool = True

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Bool (N,): points inside (boundary included)."""
        return inside_cylinder_reference(points, self.a, self.b, self.radius)


@dataclass(frozen=True)
class Box:
    """An oriented box: ``centre`` (3,), ``axes`` (3, 3) rows = its x, y, z unit axes in the
    workcell frame, ``half_extents`` (3,) along them (m)."""

    name: str
    centre: np.ndarray
    axes: np.ndarray
    half_extents: np.ndarray

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Bool (...,): points (..., 3) inside the box (faces included)."""
        local = (np.asarray(points, dtype=float) - self.centre) @ self.axes.T
        return np.all(np.abs(local) <= self.half_extents, axis=-1)


@dataclass(frozen=True)
class BodyShapes:
    """The full shape model of one frame."""

    cylinders: tuple[Cylinder, ...]  # the four arm bones, ARM_BONES order
    torso: Box
    head: Cylinder

    def all(self) -> tuple:
        """The arm cylinders, the torso box and the head cylinder, in that order."""
        return (*self.cylinders, self.torso, self.head)


def body_axes(body: BodyConfig) -> np.ndarray:
    """Rows forward, left, up of the body: left from the right to the left shoulder (levelled),
    up = +Z, forward = left x up."""
    left = body.left_shoulder - body.right_shoulder
    left = np.array([left[0], left[1], 0.0])
    n = np.linalg.norm(left)
    left = left / n if n > 1e-9 else np.array([0.0, 1.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([np.cross(left, up), left, up])


def arm_cylinders(joints: np.ndarray, present: np.ndarray,
                  radius: float | Sequence[float] = ARM_RADIUS) -> tuple[Cylinder, ...]:
    """The four arm cylinders from the nine joints (9, 3) and their presence flags (9,), of
    ``radius``: one for all, or one per bone (4, ``ARM_BONES`` order). A bone is present when its
    child joint is; a missing bone keeps NaN caps if its joint has no position."""
    rad = np.broadcast_to(np.asarray(radius, dtype=float), (len(ARM_BONES),))
    return tuple(Cylinder(name, np.asarray(joints[p], float).copy(), np.asarray(joints[c], float).copy(),
                          float(rad[i]), bool(present[c]))
                 for i, (name, p, c) in enumerate(ARM_BONES))


def torso_box(body: BodyConfig, depth: float = 0.24, height: float = 0.55, margin: float = 0.0) -> Box:
    """The torso as a box centred on the chest: as wide as the shoulders (plus ``margin`` a side),
    ``depth`` front to back, ``height`` tall, its top a little above the shoulders."""
    axes = body_axes(body)
    width = body.shoulder_width + 2.0 * margin
    top = max(body.right_shoulder[2], body.left_shoulder[2]) + 0.05
    centre = np.array([body.chest[0], body.chest[1], top - height / 2.0])
    return Box("torso", centre, axes, np.array([depth / 2.0, width / 2.0, height / 2.0]))


def head_cylinder(body: BodyConfig, radius: float = 0.11) -> Cylinder:
    """Neck and head as one cylinder from the neck to one radius above the head centre."""
    up = body.head - body.neck
    n = np.linalg.norm(up)
    up = up / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])
    return Cylinder("head", body.neck.copy(), body.head + radius * up, float(radius))


def body_shapes(body: BodyConfig, joints: np.ndarray, present: np.ndarray, arm_radius: float = ARM_RADIUS,
                torso_depth: float = 0.24, torso_height: float = 0.55, head_radius: float = 0.11) -> BodyShapes:
    """The shape model for one frame's joints (9, 3) and presence (9,)."""
    return BodyShapes(arm_cylinders(joints, present, arm_radius), torso_box(body, torso_depth, torso_height),
                      head_cylinder(body, head_radius))


__all__ = ["ARM_BONES", "ARM_RADIUS", "BodyShapes", "Box", "Cylinder", "arm_cylinders", "body_axes",
           "body_shapes", "head_cylinder", "torso_box"]
