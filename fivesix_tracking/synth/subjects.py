"""The people of the synthetic 5six benchmark: body dimensions and their rest pose.

Thesis section 4.2: five subjects "with different heights and constitutions". Positions are in
the station frame (metres): origin on the floor under the clinician's chest at the station, +X
towards the operating table, +Y to the person's left, +Z up.

Anthropometric rules (fractions of the standing height ``h``): chest joint (torso centroid)
0.74 h, neck 0.82 h, shoulders 5 cm below the neck, head centre ``neck_length`` above the neck
(0.11 h by default, so about 0.93 h), and the hip pivot the torso leans about at 0.52 h.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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

CHEST_FRACTION = 0.74
NECK_FRACTION = 0.82
HIP_FRACTION = 0.52
SHOULDER_BELOW_NECK = 0.05  # m

# Start pose (thesis section 3.3.4): upper arms horizontal, pointing sideways and a little forward
# (this many degrees from straight sideways), elbows bent 90 deg so the forearms point forward.
START_POSE_FORWARD_DEG = 20.0


@dataclass(frozen=True)
class Subject:
    """One synthetic person.

    ``shoulder_width`` is the distance between the two shoulder joint centres; ``torso_width`` and
    ``torso_depth`` are the chest's full width and front-to-back depth; ``girth`` (1.0 = average)
    is the factor the torso and limb radii were scaled with; ``neck_length`` is the neck-to-head
    centre distance; ``station`` is the standing xy offset from the station origin.
    """

    id: int
    height: float
    shoulder_width: float
    upper_arm: float
    forearm: float
    girth: float
    torso_width: float
    torso_depth: float
    upper_arm_radius: float
    forearm_radius: float
    hand_length: float
    head_radius: float
    neck_length: float
    station: tuple[float, float]

    # --- derived heights (m above the floor, standing upright) ---
    def chest_height(self) -> float:
        """Height of the chest joint (torso centroid)."""
        return CHEST_FRACTION * self.height

    def neck_height(self) -> float:
        """Height of the neck joint."""
        return NECK_FRACTION * self.height

    def head_height(self) -> float:
        """Height of the head centre."""
        return self.neck_height() + self.neck_length

    def shoulder_height(self) -> float:
        """Height of the shoulder joints."""
        return self.neck_height() - SHOULDER_BELOW_NECK

    def hip_height(self) -> float:
        """Height of the pivot the upper body leans about (roughly the hip joints)."""
        return HIP_FRACTION * self.height

    def reach(self) -> float:
        """Shoulder-to-wrist distance with the elbow straight."""
        return self.upper_arm + self.forearm

    def rest_joints(self) -> np.ndarray:
        """(9, 3) joints standing upright at the station, the arms in the thesis start pose."""
        sx, sy = self.station
        j = np.zeros((N_JOINTS, 3))
        j[CHEST] = (sx, sy, self.chest_height())
        j[NECK] = (sx, sy, self.neck_height())
        j[HEAD] = (sx, sy, self.head_height())
        a = np.radians(90.0 - START_POSE_FORWARD_DEG)  # upper arm azimuth from +X, magnitude
        for side, (sh, el, wr) in ((-1.0, (R_SHOULDER, R_ELBOW, R_WRIST)), (1.0, (L_SHOULDER, L_ELBOW, L_WRIST))):
            j[sh] = (sx, sy + side * self.shoulder_width / 2.0, self.shoulder_height())
            upper = np.array([np.cos(a), side * np.sin(a), 0.0])
            fore = np.array([np.sin(a), -side * np.cos(a), 0.0])  # upper arm turned 90 deg inwards
            j[el] = j[sh] + self.upper_arm * upper
            j[wr] = j[el] + self.forearm * fore
        return j


def make_subject(
    id: int = 100,
    height: float = 1.75,
    *,
    upper_arm: float | None = None,
    forearm: float | None = None,
    shoulder_width: float | None = None,
    girth: float = 1.0,
    station: tuple[float, float] = (0.0, 0.0),
    **overrides: float,
) -> Subject:
    """Build a body from a height, optional bone lengths and a girth.

    Unset bone lengths follow the height (upper arm 0.172 h, forearm 0.149 h, shoulders 0.22 h
    apart); radii, torso size, hand, head and neck follow height and girth. ``overrides`` sets any
    other ``Subject`` field directly (e.g. ``torso_depth=0.3``). Raises ``ValueError`` for a
    non-positive dimension or an unknown field.
    """
    h = float(height)
    if h <= 0 or girth <= 0:
        raise ValueError(f"height and girth must be positive, got {height}, {girth}")
    ua = 0.172 * h if upper_arm is None else float(upper_arm)
    fa = 0.149 * h if forearm is None else float(forearm)
    sw = 0.22 * h if shoulder_width is None else float(shoulder_width)
    scale = h / 1.75
    fields = dict(
        id=int(id),
        height=h,
        shoulder_width=sw,
        upper_arm=ua,
        forearm=fa,
        girth=float(girth),
        torso_width=0.80 * sw * girth**0.5,
        torso_depth=0.22 * girth**0.8 * scale**0.5,
        upper_arm_radius=0.045 * girth * scale**0.5,
        forearm_radius=0.036 * girth * scale**0.5,
        hand_length=0.108 * h,
        head_radius=0.10 * scale**0.5,
        neck_length=0.11 * h,
        station=(float(station[0]), float(station[1])),
    )
    for key, value in overrides.items():
        if key not in fields or key in ("id", "station"):
            raise ValueError(f"make_subject: unknown or positional field {key!r}")
        fields[key] = float(value)
    for key, value in fields.items():
        if key not in ("id", "station") and not value > 0:
            raise ValueError(f"make_subject: {key} must be positive, got {value}")
    return Subject(**fields)  # type: ignore[arg-type]


# The five subjects. Extremes are spread: 2 is the smallest and narrowest, 3 the tallest with
# the longest bones, 4 the broadest and heaviest, 5 tall and slim. Taller people have longer bones.
SUBJECTS: dict[int, Subject] = {
    1: make_subject(1, 1.74, upper_arm=0.29, forearm=0.26, shoulder_width=0.39, girth=1.10, station=(0.02, -0.03)),
    2: make_subject(2, 1.58, upper_arm=0.26, forearm=0.23, shoulder_width=0.33, girth=0.95, station=(-0.03, 0.02)),
    3: make_subject(3, 1.92, upper_arm=0.33, forearm=0.29, shoulder_width=0.42, girth=1.00, station=(0.01, 0.04)),
    4: make_subject(4, 1.70, upper_arm=0.28, forearm=0.25, shoulder_width=0.44, girth=1.25, station=(0.04, 0.01)),
    5: make_subject(5, 1.84, upper_arm=0.31, forearm=0.28, shoulder_width=0.36, girth=0.85, station=(-0.02, -0.04)),
}
