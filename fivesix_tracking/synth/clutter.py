"""Clutter of the realism levels (synth.realism): a second person walking through behind the
table, an instrument trolley, drapes hanging in folds from the table.

None of it is the clinician: its surfaces carry their own labels (:data:`OTHER_PERSON`,
:data:`TROLLEY`; the drapes are table), so detection scores count it as background, and the
tracker must keep to the clinician. Layout as synth.scene: the clinician at the origin facing
+X, the table from x = 0.19 to 0.79, the far wall at x = 2.35, the +Y side open.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import labels as L
from .materials import INDEX
from .primitives import Primitive, box, capsule, ellipsoid, sphere
from .scene import TABLE_TOP, TABLE_X, TABLE_Y

OTHER_PERSON = 8  # label of the second person (not 10-17: not the clinician)
TROLLEY = 9


@dataclass(frozen=True)
class Nurse:
    """A second person crossing the room behind the table along Y (either way)."""

    t_start: float  # s from the sequence start when she enters at y0
    speed: float  # m/s along Y (signed)
    x: float  # the line she walks along
    y0: float
    height: float
    material: int

    def position(self, t: float) -> np.ndarray | None:
        """(x, y) of her body axis at time t, or None when she is out of the room."""
        y = self.y0 + self.speed * (t - self.t_start)
        if t < self.t_start or not (-1.35 <= y <= 2.2):
            return None
        return np.array([self.x, y])


def make_nurse(rng: np.random.Generator, duration: float, fraction: float) -> Nurse | None:
    """A :class:`Nurse` for a sequence of ``duration`` s in ``fraction`` of the sequences (the
    draw is the sequence's), crossing during the sequence; None otherwise."""
    if fraction <= 0 or rng.random() >= fraction:
        return None
    speed = float(rng.uniform(0.8, 1.3)) * (1 if rng.random() < 0.5 else -1)
    cross = 3.55 / abs(speed)  # -1.35 .. 2.2
    t0 = float(rng.uniform(0.0, max(duration - 0.5 * cross, 0.1)))
    mat = INDEX["scrubs"] if rng.random() < 0.7 else INDEX["gown"]  # sometimes in a blue gown too
    return Nurse(t0, speed, float(rng.uniform(1.25, 1.55)), -1.35 if speed > 0 else 2.2,
                 float(rng.uniform(1.58, 1.82)), mat)


def nurse_primitives(n: Nurse | None, t: float) -> list[Primitive]:
    """Her body at time t (capsules and ellipsoids; walking gait, swinging arms), [] if absent."""
    if n is None:
        return []
    p = n.position(t)
    if p is None:
        return []
    h = n.height
    x, y = p
    d = np.sign(n.speed)
    phase = 2 * np.pi * 0.9 * abs(n.speed) / 0.75 * (t - n.t_start)  # ~0.75 m steps
    hip = 0.52 * h
    sw = 0.25 * np.sin(phase)
    mat, skin, hair = n.material, INDEX["skin"], INDEX["hair"]
    out: list[Primitive] = []
    for side, s in ((-1, 1.0), (1, -1.0)):
        foot = np.array([x + side * 0.10, y + d * s * sw * 0.9, 0.06])
        out.append(capsule((x + side * 0.10, y, hip), foot, 0.075, OTHER_PERSON, INDEX["trousers"]))
        sh = np.array([x + side * 0.20, y, 0.81 * h])
        hand = sh + np.array([side * 0.03, -d * s * sw * 0.8, -0.42 * h * 0.98])
        out.append(capsule(sh, hand, 0.05, OTHER_PERSON, mat))
        out.append(sphere(hand, 0.05, OTHER_PERSON, skin))
    out.append(ellipsoid((x, y, 0.66 * h), (0.19, 0.14, 0.17 * h), OTHER_PERSON, mat))
    out.append(capsule((x, y, 0.83 * h), (x, y, 0.88 * h), 0.06, OTHER_PERSON, skin))
    out.append(sphere((x, y, 0.935 * h), 0.095, OTHER_PERSON, skin))
    out.append(sphere((x, y - d * 0.02, 0.955 * h), 0.09, OTHER_PERSON, hair))
    return out


def trolley_primitives(rng: np.random.Generator) -> list[Primitive]:
    """An instrument trolley (two steel shelves on four legs) at a random place along the far
    wall or the open +Y side, static over the sequence."""
    if rng.random() < 0.5:
        cx, cy = float(rng.uniform(1.85, 2.05)), float(rng.uniform(-1.05, 0.45))
    else:
        cx, cy = float(rng.uniform(0.2, 0.9)), float(rng.uniform(1.3, 1.6))
    hx, hy = 0.30, 0.22
    m = INDEX["trolley"]
    out = [box((cx, cy, 0.88), (hx, hy, 0.012), TROLLEY, m), box((cx, cy, 0.30), (hx, hy, 0.012), TROLLEY, m)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            a = (cx + sx * (hx - 0.02), cy + sy * (hy - 0.02), 0.05)
            out.append(capsule(a, (a[0], a[1], 0.88), 0.012, TROLLEY, m))
    # instruments and a tray on top
    out.append(box((cx - 0.08, cy, 0.91), (0.16, 0.10, 0.015), TROLLEY, INDEX["tool"]))
    return out


def drape_primitives(rng: np.random.Generator) -> list[Primitive]:
    """Folds of the green drape hanging from the table's edges: flattened vertical ellipsoids
    along the near and far sides (bulging 2-5 cm out) and flaps past the table's ends."""
    out: list[Primitive] = []
    m = INDEX["table_cloth"]
    zc = 0.5 * (TABLE_TOP + 0.12)
    hz = 0.5 * (TABLE_TOP - 0.12)
    for x_edge, sgn in ((TABLE_X[0] - 0.02, -1.0), (TABLE_X[1] + 0.02, 1.0)):
        y = TABLE_Y[0] + float(rng.uniform(0.0, 0.15))
        while y < TABLE_Y[1]:
            w = float(rng.uniform(0.06, 0.14))
            bulge = float(rng.uniform(0.02, 0.05))
            out.append(ellipsoid((x_edge + sgn * 0.5 * bulge, y, zc), (bulge, w, hz), L.TABLE, m))
            y += 2 * w + float(rng.uniform(0.05, 0.20))
    for y_end, sgn in ((TABLE_Y[0] - 0.05, -1.0), (TABLE_Y[1] + 0.05, 1.0)):
        out.append(ellipsoid((0.5 * sum(TABLE_X), y_end + sgn * 0.02, zc + 0.05), (0.33, 0.04, hz - 0.05), L.TABLE, m))
    return out
