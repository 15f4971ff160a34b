"""The trunk's geometry for the ``default`` tracker: the torso's rotation from a body config
(:func:`body_rotation`), the trunk box turned with it (:func:`tilted_torso_box`) and the trunk's
extent measured in the cloud (:func:`torso_extent`)."""

from __future__ import annotations

import numpy as np

from .body_config import BodyConfig
from .shapes import Box

UP = np.array([0.0, 0.0, 1.0])


def body_rotation(body: BodyConfig) -> np.ndarray:
    """Rows forward, left, up of the torso: left along the shoulders, up from the chest to the
    neck made perpendicular to it (so a lean forward tilts the arm frames too), forward = left x up."""
    left = np.asarray(body.left_shoulder, float) - np.asarray(body.right_shoulder, float)
    n = np.linalg.norm(left)
    left = left / n if n > 1e-6 else np.array([0.0, 1.0, 0.0])
    up = np.asarray(body.neck, float) - np.asarray(body.chest, float)
    up = up - left * float(up @ left)
    n = np.linalg.norm(up)
    up = up / n if n > 1e-6 and up[2] > 0.3 * n else UP - left * left[2]
    up = up / np.linalg.norm(up)
    return np.stack([np.cross(left, up), left, up])


def tilted_torso_box(body: BodyConfig, R: np.ndarray, depth: float, height: float, margin: float,
                     width: float | None = None, forward: float = 0.0, top: float = 0.05) -> Box:
    """:func:`.shapes.torso_box` turned with the torso's rotation ``R`` (rows forward, left, up):
    ``width`` (default the shoulders') plus ``margin`` a side, ``depth`` (plus ``margin`` front
    and back) centred ``forward`` of the chest, its top ``top`` above the shoulders."""
    w = (body.shoulder_width if width is None else width) + 2.0 * margin
    sh = 0.5 * (np.asarray(body.right_shoulder) + np.asarray(body.left_shoulder))
    centre = sh + (top - 0.5 * height) * R[2]
    c = np.asarray(body.chest, float)
    centre = centre + R[0] * (float((c - centre) @ R[0]) + forward) + R[1] * float((c - centre) @ R[1])
    return Box("torso", centre, R.copy(), np.array([depth / 2.0 + margin, w / 2.0, height / 2.0]))


def torso_extent(points: np.ndarray, body: BodyConfig, R: np.ndarray) -> tuple[float, float, float] | None:
    """The trunk's half width and its front and back (m from the chest, body frame) from the
    cloud points in a band 8-30 cm below the shoulders (where only the trunk is, unless an arm
    hangs there: the caller takes a median over frames and clamps); None with too few points."""
    c = np.asarray(body.chest, float)
    loc = (np.asarray(points, float) - c) @ R.T
    sh = 0.5 * (np.asarray(body.right_shoulder) + np.asarray(body.left_shoulder))
    z_sh = float((sh - c) @ R[2])
    half_sw = 0.5 * body.shoulder_width
    band = ((loc[:, 2] > z_sh - 0.30) & (loc[:, 2] < z_sh - 0.08) & (np.abs(loc[:, 1]) < half_sw + 0.03)
            & (np.abs(loc[:, 0]) < 0.3))
    if band.sum() < 100:
        return None
    b = loc[band]
    half_w = 0.5 * (np.percentile(b[:, 1], 97) - np.percentile(b[:, 1], 3))
    return float(half_w), float(np.percentile(b[:, 0], 97)), float(-np.percentile(b[:, 0], 3))
