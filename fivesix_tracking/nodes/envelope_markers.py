"""The tracker's marker arrays serialized straight from numbers (issue 14: no per-marker Python
objects on the hot path).

:class:`EnvelopeMarkers` gives exactly what :func:`.markers.result_markers` builds (the same
``(ns, id)`` slots in the same order, each an ADD or a DELETE, DESIGN's cylinder convention),
but as CDR bytes for ``Publisher.publish``: the layout is serialized once
(:class:`~fivesix_tracking.wire.templates.MarkerArrayTemplate`) and a frame computes its
27 markers' poses, scales and colours as arrays. ``test/test_envelope_markers.py`` checks it
against ``result_markers`` through rclpy's deserializer.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from numba import njit

from ..joints import N_JOINTS
from ..tracker.envelope import Capsule, inflate_cylinder
from ..transforms import matrix_to_quat
from ..wire.templates import ADD, CUBE, CYLINDER, DELETE, SPHERE, MarkerArrayTemplate
from .markers import (BONE_IDS, HEAD_ID, NS_BODY, NS_CYLINDERS, NS_ENDS, NS_JOINTS, NS_REACH, REACH_IDS, RGBA_BODY,
                      RGBA_CURRENT, RGBA_JOINT, TORSO_ID)

# the namespaces, ids and colours are markers.py's (result_markers), so the two cannot drift apart
_IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def marker_slots(suffix: str = "") -> list[tuple[str, int]]:
    """The ``(ns, id)`` of every marker of one array, in publishing order: per bone its cylinder
    and its two end spheres, the reach spheres, the nine joints, the torso and the head."""
    slots: list[tuple[str, int]] = []
    for i in BONE_IDS.values():
        slots += [(NS_CYLINDERS + suffix, i), (NS_ENDS + suffix, 2 * i), (NS_ENDS + suffix, 2 * i + 1)]
    slots += [(NS_REACH + suffix, i) for i in REACH_IDS.values()]
    slots += [(NS_JOINTS + suffix, i) for i in range(N_JOINTS)]
    return slots + [(NS_BODY + suffix, TORSO_ID), (NS_BODY + suffix, HEAD_ID)]


def axis_quaternions(axes: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions x y z w of the shortest rotations taking +Z onto each row of ``axes``
    (N, 3); a zero or non-finite axis gives the identity, one opposite to +Z half a turn about X
    (``transforms.axis_quaternion``, vectorised)."""
    a = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    n = np.sqrt(np.einsum("ij,ij->i", a, a))
    ok = np.isfinite(n) & (n >= 1e-12)
    u = np.divide(a, n[:, None], out=np.zeros_like(a), where=ok[:, None])
    q = np.stack([-u[:, 1], u[:, 0], np.zeros(len(u)), 1.0 + u[:, 2]], axis=1)
    qn = np.sqrt(np.einsum("ij,ij->i", q, q))
    q = np.divide(q, qn[:, None], out=np.zeros_like(q), where=(qn > 0)[:, None])
    q[~ok] = (0.0, 0.0, 0.0, 1.0)
    q[ok & (u[:, 2] < -1.0 + 1e-12)] = (1.0, 0.0, 0.0, 0.0)
    return q


class EnvelopeMarkers:
    """One of the tracker's marker arrays (current or predicted), serialized per frame.

    Args:
        frame_id: the markers' frame.
        joint_radius: the joint spheres' radius (m).
        suffix: appended to every namespace (``"_predicted"``).
        rgba: the envelope's colour (the reach spheres at half its alpha).
    """

    def __init__(self, frame_id: str, joint_radius: float, *, suffix: str = "",
                 rgba: Sequence[float] = RGBA_CURRENT) -> None:
        self.template = MarkerArrayTemplate(marker_slots(suffix), frame_id)
        self.joint_radius = float(joint_radius)
        self.rgba = np.asarray(rgba, dtype=np.float64)
        self.faint = np.array([*self.rgba[:3], 0.5 * self.rgba[3]])
        m = len(self.template)
        self._rows = {"bones": np.arange(12).reshape(4, 3), "reach": 12 + np.arange(4),
                      "joints": 16 + np.arange(N_JOINTS), "torso": m - 2, "head": m - 1}
        self._bone_order = list(BONE_IDS)
        self._reach_order = list(REACH_IDS)
        self._known = set(self._bone_order) | set(self._reach_order)
        self._bone_rows = self._rows["bones"]
        self._reach_rows = self._rows["reach"]
        self._joint_rows = self._rows["joints"]
        self._torso_row, self._head_row = self._rows["torso"], self._rows["head"]
        # per frame: copies of the all-DELETE arrays, and scratch rows for the shapes shown
        self._kind0 = np.zeros(m, np.int32)
        self._action0 = np.full(m, DELETE, np.int32)
        self._pose0 = np.tile(_IDENTITY_POSE, (m, 1))
        self._zero3, self._zero4 = np.zeros((m, 3)), np.zeros((m, 4))
        self._rows_ = np.zeros(m, np.intp)
        self._kinds_ = np.zeros(m, np.int32)
        self._ends_ = np.zeros((m, 2, 3))
        self._radii_ = np.zeros(m)
        self._colours_ = np.zeros((m, 4))
        # compile (or load from numba's cache) the kernel now, not on the first frame
        self.serialize((), np.zeros((N_JOINTS, 3)), np.ones(N_JOINTS, bool), None, None, True, 0)

    def serialize(self, capsules: Sequence[Capsule], joints: np.ndarray, present: np.ndarray, torso: Any, head: Any,
                  person: bool, stamp_ns: int, *, body_margin: float = 0.0) -> bytes:
        """The serialized ``MarkerArray`` of one frame; arguments as ``result_markers``'s.

        Raises:
            KeyError: a capsule name that is neither a bone nor a reach sphere.
            ValueError: a stamp out of range.
        """
        caps = {c.name: c for c in capsules} if person else {}
        if len(caps) > len(self._bone_order) + len(self._reach_order) or not caps.keys() <= self._known:
            unknown = set(caps) - self._known
            raise KeyError(f"no marker id for envelope capsule(s) {sorted(unknown)}")
        # one row per shape that may be shown: (slot, kind, a, b, radius, colour); the kernel
        # turns each into a marker or leaves the slot a DELETE (not finite, zero length or radius)
        rows, kinds, ends, radii, colours = self._rows_, self._kinds_, self._ends_, self._radii_, self._colours_
        n = 0
        for k, name in enumerate(self._bone_order):
            c = caps.get(name)
            if c is not None:
                r3 = self._bone_rows[k]
                for slot, kind, p, q in ((r3[0], CYLINDER, c.a, c.b), (r3[1], SPHERE, c.a, c.a), (r3[2], SPHERE, c.b, c.b)):
                    rows[n], kinds[n], radii[n] = slot, kind, c.radius
                    ends[n, 0], ends[n, 1] = p, q
                    colours[n] = self.rgba
                    n += 1
        for k, name in enumerate(self._reach_order):
            c = caps.get(name)
            if c is not None:
                rows[n], kinds[n], radii[n] = self._reach_rows[k], SPHERE, c.radius
                ends[n, 0] = ends[n, 1] = c.a
                colours[n] = self.faint
                n += 1
        if person:
            j = np.asarray(joints, dtype=np.float64).reshape(N_JOINTS, 3)
            shown = np.flatnonzero(np.asarray(present, dtype=bool))
            m = len(shown)
            rows[n:n + m] = self._joint_rows[shown]
            kinds[n:n + m] = SPHERE
            radii[n:n + m] = self.joint_radius
            ends[n:n + m, 0] = ends[n:n + m, 1] = j[shown]
            colours[n:n + m] = RGBA_JOINT
            n += m
        pose, scale, color = self._pose0.copy(), self._zero3.copy(), self._zero4.copy()
        kind, action = self._kind0.copy(), self._action0.copy()
        if person and torso is not None:
            t = self._torso_row
            kind[t], action[t] = CUBE, ADD
            pose[t, :3] = torso.centre
            pose[t, 3:] = matrix_to_quat(np.asarray(torso.axes, dtype=np.float64).T)
            scale[t] = 2.0 * (np.asarray(torso.half_extents, dtype=np.float64) + body_margin)
            color[t] = RGBA_BODY
            a, b, r = inflate_cylinder(head.a, head.b, head.radius, body_margin)
            rows[n], kinds[n], radii[n] = self._head_row, CYLINDER, r
            ends[n, 0], ends[n, 1] = a, b
            colours[n] = RGBA_BODY
            n += 1
        _fill_markers(kind, action, pose, scale, color, rows[:n], kinds[:n], ends[:n], radii[:n], colours[:n])
        return self.template.fill(stamp_ns, kind, action, pose, scale, color)


@njit(cache=True)
def _fill_markers(kind, action, pose, scale, color, rows, kinds, ends, radii, colours):  # pragma: no cover - numba
    """The numbers of each CYLINDER (DESIGN: pose at the midpoint, z along b - a, scale.x =
    scale.y = 2 r, scale.z = |b - a|) and SPHERE (at a, scale 2 r) row; a row with a non-finite
    end or radius, a zero length or a radius <= 0 leaves its slot a DELETE."""
    for i in range(len(rows)):
        s = rows[i]
        r = radii[i]
        a0, a1, a2 = ends[i, 0, 0], ends[i, 0, 1], ends[i, 0, 2]
        if not (np.isfinite(a0) and np.isfinite(a1) and np.isfinite(a2) and r > 0):
            continue
        if kinds[i] == SPHERE:
            kind[s], action[s] = SPHERE, ADD
            pose[s, 0], pose[s, 1], pose[s, 2] = a0, a1, a2
            scale[s, 0] = scale[s, 1] = scale[s, 2] = 2.0 * r
        else:
            b0, b1, b2 = ends[i, 1, 0], ends[i, 1, 1], ends[i, 1, 2]
            d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
            length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if not (np.isfinite(length) and length > 0 and np.isfinite(r)):
                continue
            kind[s], action[s] = CYLINDER, ADD
            pose[s, 0], pose[s, 1], pose[s, 2] = 0.5 * (a0 + b0), 0.5 * (a1 + b1), 0.5 * (a2 + b2)
            # transforms.axis_quaternion: the shortest rotation taking +Z onto d
            if length >= 1e-12:
                ux, uy, uz = d0 / length, d1 / length, d2 / length
                if uz < -1.0 + 1e-12:
                    pose[s, 3], pose[s, 4], pose[s, 5], pose[s, 6] = 1.0, 0.0, 0.0, 0.0
                else:
                    qx, qy, qw = -uy, ux, 1.0 + uz
                    qn = np.sqrt(qx * qx + qy * qy + qw * qw)
                    pose[s, 3], pose[s, 4], pose[s, 5], pose[s, 6] = qx / qn, qy / qn, 0.0, qw / qn
            scale[s, 0] = scale[s, 1] = 2.0 * r
            scale[s, 2] = length
        for k in range(4):
            color[s, k] = colours[i, k]
