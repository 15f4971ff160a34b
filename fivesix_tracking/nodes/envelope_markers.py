"""The tracker's marker arrays serialized straight from numbers (issue 14: no per-marker Python
objects on the hot path).

:class:`EnvelopeMarkers` gives exactly what ``tracker_node.result_markers`` builds (the same
``(ns, id)`` slots in the same order, each an ADD or a DELETE, DESIGN's cylinder convention),
but as CDR bytes for ``Publisher.publish``: the layout is serialized once
(:class:`~fivesix_tracking.wire.templates.MarkerArrayTemplate`) and a frame computes its
27 markers' poses, scales and colours as arrays. ``test/test_envelope_markers.py`` checks it
against ``result_markers`` through rclpy's deserializer. No rclpy import here.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..joints import JOINT_INDEX, N_JOINTS
from ..tracker.envelope import ARMS, Capsule, inflate_cylinder
from ..tracker.shapes import ARM_BONES
from ..transforms import matrix_to_quat
from ..wire.templates import ADD, CUBE, CYLINDER, DELETE, SPHERE, MarkerArrayTemplate

#: the namespaces and ids of ``tracker_node`` (its module docstring)
NS_CYLINDERS, NS_ENDS, NS_REACH, NS_JOINTS, NS_BODY = "arm_cylinders", "arm_cylinder_ends", "arm_reach", "joints", "body"
TORSO_ID, HEAD_ID = JOINT_INDEX["chest"], JOINT_INDEX["head"]
BONE_IDS = {name: child for name, _, child in ARM_BONES}
REACH_IDS = {**{f"{side}_arm_reach": e for side, _, e, _, _, _ in ARMS},
             **{f"{side}_forearm_reach": w for side, _, _, w, _, _ in ARMS}}
RGBA_CURRENT = (0.1, 0.8, 0.2, 0.6)
RGBA_JOINT = (0.9, 0.9, 0.1, 0.9)
RGBA_BODY = (0.2, 0.4, 0.9, 0.4)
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
    (``msgs.axis_quaternion``, vectorised)."""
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

    def serialize(self, capsules: Sequence[Capsule], joints: np.ndarray, present: np.ndarray, torso: Any, head: Any,
                  person: bool, stamp_ns: int, *, body_margin: float = 0.0) -> bytes:
        """The serialized ``MarkerArray`` of one frame; arguments as ``result_markers``'s.

        Raises:
            KeyError: a capsule name that is neither a bone nor a reach sphere.
            ValueError: a stamp out of range.
        """
        m = len(self.template)
        kind = np.zeros(m, np.int32)
        action = np.full(m, DELETE, np.int32)
        pose = np.tile(_IDENTITY_POSE, (m, 1))
        scale = np.zeros((m, 3))
        color = np.zeros((m, 4))
        caps = {c.name: c for c in capsules} if person else {}
        unknown = set(caps) - set(BONE_IDS) - set(REACH_IDS)
        if unknown:
            raise KeyError(f"no marker id for envelope capsule(s) {sorted(unknown)}")

        cyl_rows, cyl_a, cyl_b, cyl_r = [], [], [], []
        sph_rows, sph_c, sph_r, sph_rgba = [], [], [], []
        rows = self._rows
        for k, name in enumerate(self._bone_order):
            c = caps.get(name)
            if c is not None:
                r3 = rows["bones"][k]
                cyl_rows.append(r3[0])
                cyl_a.append(c.a)
                cyl_b.append(c.b)
                cyl_r.append(c.radius)
                sph_rows += [r3[1], r3[2]]
                sph_c += [c.a, c.b]
                sph_r += [c.radius, c.radius]
                sph_rgba += [self.rgba, self.rgba]
        for k, name in enumerate(self._reach_order):
            c = caps.get(name)
            if c is not None:
                sph_rows.append(rows["reach"][k])
                sph_c.append(c.a)
                sph_r.append(c.radius)
                sph_rgba.append(self.faint)
        if person:
            j = np.asarray(joints, dtype=np.float64).reshape(N_JOINTS, 3)
            shown = np.asarray(present, dtype=bool) & np.isfinite(j).all(axis=1)
            idx = np.flatnonzero(shown)
            sph_rows += rows["joints"][idx].tolist()
            sph_c += list(j[idx])
            sph_r += [self.joint_radius] * len(idx)
            sph_rgba += [np.asarray(RGBA_JOINT)] * len(idx)
        if person and torso is not None:
            t = rows["torso"]
            kind[t], action[t] = CUBE, ADD
            pose[t, :3] = np.asarray(torso.centre, dtype=np.float64)
            pose[t, 3:] = matrix_to_quat(np.asarray(torso.axes, dtype=np.float64).T)
            scale[t] = 2.0 * (np.asarray(torso.half_extents, dtype=np.float64) + body_margin)
            color[t] = RGBA_BODY
            a, b, r = inflate_cylinder(head.a, head.b, head.radius, body_margin)
            cyl_rows.append(rows["head"])
            cyl_a.append(a)
            cyl_b.append(b)
            cyl_r.append(r)
        self._cylinders(kind, action, pose, scale, color, cyl_rows, cyl_a, cyl_b, cyl_r)
        if sph_rows:
            sr = np.asarray(sph_rows, dtype=np.intp)
            c = np.asarray(sph_c, dtype=np.float64).reshape(-1, 3)
            r = np.asarray(sph_r, dtype=np.float64)
            ok = np.isfinite(c).all(axis=1) & (r > 0)
            sr, c, r = sr[ok], c[ok], r[ok]
            kind[sr], action[sr] = SPHERE, ADD
            pose[sr, :3] = c
            scale[sr] = (2.0 * r)[:, None]
            color[sr] = np.asarray(sph_rgba, dtype=np.float64)[ok]
        return self.template.fill(stamp_ns, kind, action, pose, scale, color)

    def _cylinders(self, kind, action, pose, scale, color, rows, a, b, r) -> None:
        """Fill the CYLINDER rows (DESIGN: pose at the midpoint, z along b - a, scale.x = scale.y =
        2 r, scale.z = |b - a|); one with a non-finite cap, zero length or a radius <= 0 stays a
        DELETE."""
        if not rows:
            return
        rows = np.asarray(rows, dtype=np.intp)
        a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
        r = np.asarray(r, dtype=np.float64)
        d = b - a
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1) & (length > 0) & (r > 0) & np.isfinite(r)
        rows, a, b, r, d, length = rows[ok], a[ok], b[ok], r[ok], d[ok], length[ok]
        kind[rows], action[rows] = CYLINDER, ADD
        pose[rows, :3] = 0.5 * (a + b)
        pose[rows, 3:] = axis_quaternions(d)
        scale[rows, 0] = scale[rows, 1] = 2.0 * r
        scale[rows, 2] = length
        head = rows == self._rows["head"]
        color[rows] = np.where(head[:, None], np.asarray(RGBA_BODY), self.rgba)
