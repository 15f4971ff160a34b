"""``visualization_msgs/Marker`` s: the tracker's envelope, joints and body for RViz.

The conventions (DESIGN, and the tracker node's docstring, which lists every ``(ns, id)``): a
cylinder has scale.x = scale.y = its diameter, scale.z = its length, its pose at the midpoint with
z along the bone; each frame sends the same set of ``(ns, id)``, each an ADD or a DELETE (a limb,
joint or reach sphere not there this frame; everything when nobody is there), so a viewer never
keeps a stale shape. :func:`result_markers` is one frame's array; the ``*_marker`` builders one
shape each; :func:`marker_cylinder` reads a cylinder back (tests, the monitor).
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from ..joints import JOINT_INDEX, N_JOINTS
from ..tracker.envelope import ARMS, Capsule, inflate_cylinder
from ..tracker.shapes import ARM_BONES
from ..transforms import axis_quaternion, matrix_quaternion, quat_to_matrix
from .msgs import MessageError, make_header

#: RGBA colours of the tracker's markers.
RGBA_CURRENT = (0.1, 0.8, 0.2, 0.6)
RGBA_PREDICTED = (1.0, 0.55, 0.0, 0.3)
RGBA_JOINT = (0.9, 0.9, 0.1, 0.9)
RGBA_BODY = (0.2, 0.4, 0.9, 0.4)


def _marker(kind: int, marker_id: int, ns: str, stamp_ns: int, frame_id: str, topic: str,
            rgba: Sequence[float]) -> Marker:
    m = Marker()
    m.header = make_header(stamp_ns, frame_id, topic)
    m.ns = ns
    m.id = int(marker_id)
    m.type = kind
    m.action = Marker.ADD
    m.color.r, m.color.g, m.color.b, m.color.a = (float(x) for x in rgba)
    return m


def delete_marker(marker_id: int, ns: str, stamp_ns: int, frame_id: str, topic: str = "?") -> Marker:
    """A ``Marker.DELETE`` for ``(ns, marker_id)``."""
    m = Marker()
    m.header = make_header(stamp_ns, frame_id, topic)
    m.ns = ns
    m.id = int(marker_id)
    m.action = Marker.DELETE
    return m


def cylinder_marker(a: Sequence[float], b: Sequence[float], radius: float, *, marker_id: int, ns: str,
                    stamp_ns: int, frame_id: str, topic: str = "?",
                    rgba: Sequence[float] = RGBA_CURRENT) -> Marker:
    """A ``Marker.CYLINDER`` from cap centre ``a`` to ``b`` (DESIGN): pose at the midpoint, its z
    along ``b - a``, scale.x = scale.y = 2 * radius, scale.z = |b - a|. Caps that are not finite
    (a missing joint), a zero length or a radius <= 0 give a DELETE of the same id instead."""
    pa = np.asarray(a, dtype=np.float64).reshape(3)
    pb = np.asarray(b, dtype=np.float64).reshape(3)
    length = float(np.linalg.norm(pb - pa))
    if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb)) and length > 0 and radius > 0
            and np.isfinite(radius)):
        return delete_marker(marker_id, ns, stamp_ns, frame_id, topic)
    m = _marker(Marker.CYLINDER, marker_id, ns, stamp_ns, frame_id, topic, rgba)
    c = 0.5 * (pa + pb)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in c)
    q = axis_quaternion(pb - pa)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = q
    m.scale.x = m.scale.y = 2.0 * float(radius)
    m.scale.z = length
    return m


def sphere_marker(centre: Sequence[float], radius: float, *, marker_id: int, ns: str, stamp_ns: int,
                  frame_id: str, topic: str = "?", rgba: Sequence[float] = RGBA_JOINT) -> Marker:
    """A ``Marker.SPHERE`` of ``radius`` at ``centre``; a non-finite centre gives a DELETE."""
    p = np.asarray(centre, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(p)) and radius > 0):
        return delete_marker(marker_id, ns, stamp_ns, frame_id, topic)
    m = _marker(Marker.SPHERE, marker_id, ns, stamp_ns, frame_id, topic, rgba)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in p)
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 2.0 * float(radius)
    return m


def box_marker(centre: Sequence[float], axes: np.ndarray, half_extents: Sequence[float], *, marker_id: int,
               ns: str, stamp_ns: int, frame_id: str, topic: str = "?",
               rgba: Sequence[float] = RGBA_BODY) -> Marker:
    """A ``Marker.CUBE``: ``axes`` (3, 3) rows are the box's x, y, z unit axes in ``frame_id``,
    scale = 2 * half_extents."""
    p = np.asarray(centre, dtype=np.float64).reshape(3)
    m = _marker(Marker.CUBE, marker_id, ns, stamp_ns, frame_id, topic, rgba)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in p)
    q = matrix_quaternion(np.asarray(axes, dtype=np.float64).T)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = q
    m.scale.x, m.scale.y, m.scale.z = (2.0 * float(h) for h in half_extents)
    return m


def marker_array(markers: Iterable[Marker]) -> MarkerArray:
    """A ``visualization_msgs/MarkerArray`` of ``markers``."""
    out = MarkerArray()
    out.markers = list(markers)
    return out


def marker_cylinder(m: Marker) -> tuple[np.ndarray, np.ndarray, float]:
    """Cap centres ``a``, ``b`` and radius of a CYLINDER marker (the inverse of
    :func:`cylinder_marker`).

    Raises:
        MessageError: not an ADD of a CYLINDER, or scale.x != scale.y.
    """
    if m.type != Marker.CYLINDER or m.action != Marker.ADD:
        raise MessageError(f"marker {m.ns}/{m.id} is not an added CYLINDER")
    if abs(m.scale.x - m.scale.y) > 1e-9:
        raise MessageError(f"marker {m.ns}/{m.id}: scale.x {m.scale.x} != scale.y {m.scale.y}")
    o = m.pose.orientation
    z = quat_to_matrix([o.x, o.y, o.z, o.w])[:, 2]
    c = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
    half = 0.5 * m.scale.z * z
    return c - half, c + half, 0.5 * m.scale.x


# -------------------------------------------------------------------------------- one frame
NS_CYLINDERS, NS_ENDS, NS_REACH = "arm_cylinders", "arm_cylinder_ends", "arm_reach"
NS_JOINTS, NS_BODY = "joints", "body"
TORSO_ID, HEAD_ID = JOINT_INDEX["chest"], JOINT_INDEX["head"]
#: marker id of each envelope capsule (module docstring): a bone's, the index of its child joint
#: (its end spheres 2 id and 2 id + 1); a reach sphere's, the index of the missing joint
BONE_IDS = {name: child for name, _, child in ARM_BONES}
REACH_IDS = {**{f"{side}_arm_reach": e for side, _, e, _, _, _ in ARMS},
             **{f"{side}_forearm_reach": w for side, _, _, w, _, _ in ARMS}}


def result_markers(capsules: Sequence[Capsule], joints: np.ndarray, present: np.ndarray, torso: Any, head: Any,
                   person: bool, stamp_ns: int, frame_id: str, *, joint_radius: float, body_margin: float = 0.0,
                   suffix: str = "", rgba: Sequence[float] = RGBA_CURRENT, topic: str = "?") -> MarkerArray:
    """The marker array of one frame (module docstring): the envelope ``capsules``, a sphere per
    joint present, the torso and head grown by ``body_margin``; every ``(ns, id)`` each time, a
    DELETE for what is not there (everything when not ``person``).

    Raises:
        KeyError: a capsule name that is neither a bone nor a reach sphere of ``tracker.envelope``.
    """
    markers = []
    caps = {c.name: c for c in capsules} if person else {}
    unknown = set(caps) - set(BONE_IDS) - set(REACH_IDS)
    if unknown:
        raise KeyError(f"no marker id for envelope capsule(s) {sorted(unknown)}")
    faint = (*rgba[:3], 0.5 * rgba[3])
    kw = dict(stamp_ns=stamp_ns, frame_id=frame_id, topic=topic)
    for name, i in BONE_IDS.items():
        c = caps.get(name)
        ids = (2 * i, 2 * i + 1)
        if c is None:
            markers.append(delete_marker(i, NS_CYLINDERS + suffix, stamp_ns, frame_id, topic))
            markers += [delete_marker(k, NS_ENDS + suffix, stamp_ns, frame_id, topic) for k in ids]
            continue
        markers.append(cylinder_marker(c.a, c.b, c.radius, marker_id=i, ns=NS_CYLINDERS + suffix, rgba=rgba, **kw))
        markers += [sphere_marker(p, c.radius, marker_id=k, ns=NS_ENDS + suffix, rgba=rgba, **kw)
                    for p, k in zip((c.a, c.b), ids)]
    for name, i in REACH_IDS.items():
        c = caps.get(name)
        markers.append(sphere_marker(c.a, c.radius, marker_id=i, ns=NS_REACH + suffix, rgba=faint, **kw)
                       if c is not None else delete_marker(i, NS_REACH + suffix, stamp_ns, frame_id, topic))
    for i in range(N_JOINTS):
        ns = NS_JOINTS + suffix
        if person and present[i] and np.all(np.isfinite(joints[i])):
            markers.append(sphere_marker(joints[i], joint_radius, marker_id=i, ns=ns, **kw))
        else:
            markers.append(delete_marker(i, ns, stamp_ns, frame_id, topic))
    ns = NS_BODY + suffix
    if person and torso is not None:
        markers.append(box_marker(torso.centre, torso.axes, np.asarray(torso.half_extents) + body_margin,
                                       marker_id=TORSO_ID, ns=ns, **kw))
        a, b, r = inflate_cylinder(head.a, head.b, head.radius, body_margin)
        markers.append(cylinder_marker(a, b, r, marker_id=HEAD_ID, ns=ns, rgba=RGBA_BODY, **kw))
    else:
        markers += [delete_marker(TORSO_ID, ns, stamp_ns, frame_id, topic),
                    delete_marker(HEAD_ID, ns, stamp_ns, frame_id, topic)]
    return marker_array(markers)
