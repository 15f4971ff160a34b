"""Messages of a fixed layout, serialized once and refilled in place each frame.

The tracker publishes, per frame, two ``visualization_msgs/MarkerArray`` with the same fixed set
of ``(ns, id)`` markers (each an ADD or a DELETE) and a ``geometry_msgs/PoseArray`` of nine
joints. Built as rclpy objects that is some 60 Python objects a frame; here the byte layout is
written once (:class:`MarkerArrayTemplate`: every marker's strings and empty sequences in place)
and a frame writes only its numbers (stamp, type, action, pose, scale, colour) through numpy
index arrays into the buffer: no per-marker Python on the hot path.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .cdr import HEADER_LEN, CdrWriter
from .sensor import NS_PER_S, write_header

#: visualization_msgs/Marker constants used here
ARROW, CUBE, SPHERE, CYLINDER = 0, 1, 2, 3
ADD, DELETE = 0, 2


def build_pose_array(positions: np.ndarray, stamp_ns: int, frame_id: str,
                     orientations: np.ndarray | None = None) -> bytes:
    """A serialized ``geometry_msgs/PoseArray``.

    Args:
        positions: (N, 3) metres (NaN kept: a missing joint).
        stamp_ns, frame_id: the header.
        orientations: (N, 4) quaternions x, y, z, w; ``None``: the identity.

    Raises:
        ValueError: shapes not (N, 3) / (N, 4), or a stamp out of range.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"positions must be (N, 3), got {p.shape}")
    poses = np.zeros((len(p), 7))
    poses[:, :3] = p
    if orientations is None:
        poses[:, 6] = 1.0
    else:
        q = np.asarray(orientations, dtype=np.float64)
        if q.shape != (len(p), 4):
            raise ValueError(f"orientations must be ({len(p)}, 4), got {q.shape}")
        poses[:, 3:] = q
    w = CdrWriter()
    write_header(w, stamp_ns, frame_id)
    w.u32(len(p))
    w.array(poses, "f8")
    return w.bytes()


def _marker_layout(w: CdrWriter, frame_id: str, ns: str, marker_id: int) -> dict[str, int]:
    """Write one default Marker (stamp 0, ARROW, ADD, identity pose, zero scale and colour,
    empty sequences and strings); return the byte offsets of the fields a frame fills."""
    at: dict[str, int] = {}
    w.align(4)
    at["sec"] = w.pos
    write_header(w, 0, frame_id)
    w.string(ns)
    w.prim("i32", marker_id)
    at["type"] = w.pos
    w.prim("i32", ARROW)
    at["action"] = w.pos
    w.prim("i32", ADD)
    w.align(8)
    at["pose"] = w.pos
    w.array(np.array([0, 0, 0, 0, 0, 0, 1.0]), "f8")  # position, orientation x y z w
    at["scale"] = w.pos
    w.array(np.zeros(3), "f8")
    at["color"] = w.pos
    w.array(np.zeros(4), "f4")
    w.prim("i32", 0)  # lifetime
    w.u32(0)
    w.u8(0)  # frame_locked
    w.u32(0)  # points
    w.u32(0)  # colors
    w.string("")  # texture_resource
    write_header(w, 0, "")  # texture: sensor_msgs/CompressedImage
    w.string("")
    w.u32(0)
    w.u32(0)  # uv_coordinates
    w.string("")  # text
    w.string("")  # mesh_resource
    w.string("")  # mesh_file.filename
    w.u32(0)  # mesh_file.data
    w.u8(0)  # mesh_use_embedded_materials
    return at


class MarkerArrayTemplate:
    """A ``visualization_msgs/MarkerArray`` of a fixed list of ``(ns, id)`` markers in one frame.

    Args:
        slots: the markers' ``(ns, id)``, in the order they are published.
        frame_id: every marker's header frame.

    :meth:`fill` writes one frame's numbers and returns the serialized array.
    """

    def __init__(self, slots: Sequence[tuple[str, int]], frame_id: str) -> None:
        self.slots = [(str(ns), int(i)) for ns, i in slots]
        self.frame_id = frame_id
        w = CdrWriter()
        w.u32(len(self.slots))
        layout = [_marker_layout(w, frame_id, ns, i) for ns, i in self.slots]
        self.size = w.pos
        body = w.bytes()
        # the buffer padded to whole 8-byte words after the encapsulation header, so one
        # float64 / int32 / float32 view each covers it
        n8 = -(-(self.size - HEADER_LEN) // 8)
        self.buf = bytearray(HEADER_LEN + 8 * n8)
        self.buf[: self.size] = body
        self._f8 = np.frombuffer(self.buf, "<f8", count=n8, offset=HEADER_LEN)
        self._i4 = np.frombuffer(self.buf, "<i4", count=2 * n8, offset=HEADER_LEN)
        self._f4 = np.frombuffer(self.buf, "<f4", count=2 * n8, offset=HEADER_LEN)

        def words(key: str, size: int, n: int) -> np.ndarray:
            start = np.array([(m[key] - HEADER_LEN) // size for m in layout], dtype=np.intp)
            return start[:, None] + np.arange(n)

        self._sec = words("sec", 4, 2)  # sec, nanosec
        self._type = words("type", 4, 1)[:, 0]
        self._action = words("action", 4, 1)[:, 0]
        self._pose = words("pose", 8, 7)
        self._scale = words("scale", 8, 3)
        self._color = words("color", 4, 4)

    def __len__(self) -> int:
        return len(self.slots)

    def fill(self, stamp_ns: int, kind: np.ndarray, action: np.ndarray, pose: np.ndarray, scale: np.ndarray,
             color: np.ndarray) -> bytes:
        """The serialized array of one frame.

        Args:
            stamp_ns: every marker's stamp.
            kind, action: (M,) the markers' type and action (:data:`CYLINDER` ..., :data:`ADD` /
                :data:`DELETE`).
            pose: (M, 7) position and orientation x y z w; scale: (M, 3); color: (M, 4) r g b a.
                A DELETE's values are published as given (write the defaults for a DELETE
                identical to a fresh ``Marker``'s).

        Raises:
            ValueError: a stamp out of range or arrays of the wrong length.
        """
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        if stamp_ns < 0 or sec > 2**31 - 1:
            raise ValueError(f"stamp {stamp_ns} ns out of range (need 0 <= stamp < 2**31 s)")
        self._i4[self._sec[:, 0]] = sec
        self._i4.view("<u4")[self._sec[:, 1]] = nanosec
        self._i4[self._type] = kind
        self._i4[self._action] = action
        self._f8[self._pose] = pose
        self._f8[self._scale] = scale
        self._f4[self._color] = color
        return bytes(self.buf[: self.size])
