"""Rigid transforms: quaternions (x, y, z, w, as ROS writes them) and 4x4 homogeneous matrices."""

from __future__ import annotations

from typing import Sequence

import numpy as np


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w); normalised first. Raises ValueError on zero."""
    x, y, z, w = np.asarray(q, dtype=np.float64)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion {list(q)} has no rotation (norm {n})")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) with w >= 0 of a rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def axis_quaternion(axis: Sequence[float]) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the shortest rotation taking +Z onto ``axis`` (any length > 0;
    a zero or non-finite axis gives the identity)."""
    a = np.asarray(axis, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(a))
    if not np.isfinite(n) or n < 1e-12:
        return (0.0, 0.0, 0.0, 1.0)
    ax, ay, az = a / n
    if az < -1.0 + 1e-12:  # opposite to +Z: half a turn about X
        return (1.0, 0.0, 0.0, 0.0)
    q = np.array([-ay, ax, 0.0, 1.0 + az])  # (z x a, 1 + z.a), normalised
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in q)  # type: ignore[return-value]


def matrix_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    return tuple(float(x) for x in matrix_to_quat(np.asarray(rotation, dtype=np.float64)))  # type: ignore[return-value]


def homogeneous(R: np.ndarray, t) -> np.ndarray:
    """The 4x4 transform of rotation ``R`` (3, 3) and translation ``t`` (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def from_translation_quat(t, q) -> np.ndarray:
    """4x4 transform from a translation and a quaternion (x, y, z, w)."""
    return homogeneous(quat_to_matrix(q), np.asarray(t, dtype=np.float64))


def invert(T: np.ndarray) -> np.ndarray:
    """The inverse of a rigid 4x4 transform."""
    R = T[:3, :3]
    return homogeneous(R.T, -R.T @ T[:3, 3])


def apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Transform (N, 3) points."""
    return pts @ T[:3, :3].T + T[:3, 3]


def axis_angle(axis, angle: float) -> np.ndarray:
    """The 3x3 rotation by ``angle`` (rad) about ``axis`` (any length > 0; Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera -> world transform of an optical frame (z forward, x right, y down) at ``eye``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return homogeneous(np.stack([x, y, z], axis=1), eye)


def yaw_pitch_roll(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations Rz(yaw) Ry(pitch) Rx(roll) from angles in degrees (arrays of one
    shape): + pitch leans forwards, + roll leans right (the person frame of the synthetic
    motions, synth.actions and synth.procedural)."""
    y, p, r = np.radians(yaw), np.radians(pitch), np.radians(roll)
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    R = np.empty(np.shape(y) + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R
