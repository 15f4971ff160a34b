"""The collision objects a motion planner needs of a tracked person (issue 6), without ROS.

One frame's shapes (:func:`collision_shapes`): each capsule of the current protective envelope
(:mod:`~fivesix_tracking.tracker.envelope`) as the flat cylinder that holds it, the torso box and
the head cylinder. :class:`CollisionScene` keeps a planning scene equal to them with the fewest
operations: ``add`` on first sight or a new size (a MoveIt MOVE cannot reshape an object),
``move`` after, ``remove`` when a shape is no longer seen. The tracker node turns the operations
into ``moveit_msgs/CollisionObject`` s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from .tracker.envelope import Capsule
from .transforms import axis_quaternion, matrix_quaternion


@dataclass(frozen=True)
class Shape:
    """One collision shape: a cylinder (``dimensions`` [height, radius]) or a box ([x, y, z]) at
    ``position`` with ``orientation`` (x, y, z, w)."""

    name: str
    kind: str
    dimensions: tuple[float, ...]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


def cylinder_shape(name: str, a: np.ndarray, b: np.ndarray, radius: float) -> Shape:
    """The collision cylinder from cap centre ``a`` to ``b`` (m, workcell frame) of ``radius``: dimensions
    [height, radius] (rounded to the micrometre, so a shape that did not change keeps its size), pose at
    the midpoint with z along ``b - a``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return Shape(name, "cylinder", (round(float(np.linalg.norm(b - a)), 6), round(float(radius), 6)),
                 tuple(float(x) for x in 0.5 * (a + b)), axis_quaternion(b - a))  # type: ignore[arg-type]


def box_shape(name: str, centre: np.ndarray, axes: np.ndarray, half_extents: np.ndarray) -> Shape:
    """The collision box at ``centre`` whose rows of ``axes`` (3, 3) are its x, y, z unit axes: dimensions the
    full extents (2 * ``half_extents``, rounded to the micrometre)."""
    return Shape(name, "box", tuple(round(2.0 * float(h), 6) for h in half_extents),
                 tuple(float(x) for x in centre), matrix_quaternion(np.asarray(axes).T))  # type: ignore[arg-type]


def collision_shapes(capsules: Sequence[Capsule], torso: Any, head: Any) -> list[Shape]:
    """The collision shapes of one frame: each envelope capsule as the flat cylinder that holds it
    (:meth:`Capsule.as_cylinder`), then the torso box and the head cylinder (when given)."""
    out = []
    for c in capsules:
        a, b, r = c.as_cylinder()
        out.append(cylinder_shape(c.name, a, b, r))
    if torso is not None:
        out.append(box_shape("torso", torso.centre, torso.axes, torso.half_extents))
    if head is not None:
        out.append(cylinder_shape("head", head.a, head.b, head.radius))
    return out


class CollisionScene:
    """Which collision objects the planning scene holds, and the operations that keep it equal
    to the shapes seen: ``add`` on first sight or a new size, ``move`` after, ``remove`` when a
    shape is no longer seen."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.objects: dict[str, tuple[str, tuple[float, ...]]] = {}  # id -> (kind, dimensions)

    def update(self, shapes: Iterable[Shape]) -> list[tuple[str, str, Shape | None]]:
        """Operations ``(operation, object id, shape or None)`` for this frame's shapes."""
        ops: list[tuple[str, str, Shape | None]] = []
        seen = set()
        for s in shapes:
            oid = self.prefix + s.name
            seen.add(oid)
            known = self.objects.get(oid)
            op = "move" if known == (s.kind, s.dimensions) else "add"
            self.objects[oid] = (s.kind, s.dimensions)
            ops.append((op, oid, s))
        for oid in [o for o in self.objects if o not in seen]:
            del self.objects[oid]
            ops.append(("remove", oid, None))
        return ops

    def clear(self) -> list[tuple[str, str, Shape | None]]:
        """Remove everything."""
        return self.update(())
