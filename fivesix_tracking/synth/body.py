"""The person as primitives, built from the nine joint positions of one instant.

Loose surgical gown (actions 1-5): the torso and sleeves are inflated and bulge over time, a
sleeve fold hangs under each upper arm and swings, a skirt flaps below the waist; pink gloves
over the cuffs. Street clothes (action 6): tighter, random colours, short or long sleeves, bare
skin below, no gloves. Legs are rendered (the drape hides them from most views, not all).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..joints import CHEST, HEAD, L_ELBOW, L_SHOULDER, L_WRIST, NECK, R_ELBOW, R_SHOULDER, R_WRIST
from . import labels as L
from .materials import FIRST_CLOTHES, INDEX
from .primitives import Primitive, capsule, ellipsoid, sphere
from .scene import TABLE_TOP, TABLE_X, TABLE_Y


@dataclass(frozen=True)
class Clothing:
    """What the person wears. ``gown`` uses the surgical materials; otherwise street colours."""

    gown: bool = True
    long_sleeves: bool = True
    shirt_material: int = INDEX["gown"]
    trousers_material: int = INDEX["trousers"]
    # per-sequence random phases and amplitudes of the cloth motion
    phases: tuple[float, ...] = (0.0,) * 8
    looseness: float = 1.0

    @staticmethod
    def surgical(rng: np.random.Generator) -> "Clothing":
        """Gown and long sleeves, with random cloth phases and looseness drawn from ``rng``."""
        return Clothing(gown=True, long_sleeves=True, phases=tuple(rng.uniform(0, 2 * np.pi, 8)),
                        looseness=float(rng.uniform(0.85, 1.2)))

    @staticmethod
    def street(rng: np.random.Generator) -> tuple["Clothing", np.ndarray]:
        """Street clothes and their two colours (BGR 0-1): shirt, trousers."""
        colours = rng.uniform(0.03, 0.9, size=(2, 3))
        c = Clothing(gown=False, long_sleeves=bool(rng.random() < 0.4),
                     shirt_material=FIRST_CLOTHES, trousers_material=FIRST_CLOTHES + 1,
                     phases=tuple(rng.uniform(0, 2 * np.pi, 8)), looseness=float(rng.uniform(0.3, 0.6)))
        return c, colours


def _cross(a, b) -> np.ndarray:
    # np.cross is ~10x slower than this on single 3-vectors, and it runs ~20 times a primitive build
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def torso_frame(j: np.ndarray) -> np.ndarray:
    """World->torso rotation (rows: forward x, left y, up z) from the shoulders and the spine."""
    y = j[L_SHOULDER] - j[R_SHOULDER]
    y = y / np.linalg.norm(y)
    up = j[NECK] - j[CHEST]
    z = up - np.dot(up, y) * y
    z = z / np.linalg.norm(z)
    x = _cross(y, z)
    return np.stack([x, y, z])


def _bone_frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """World->local rotation whose local x runs along a->b."""
    x = b - a
    x = x / np.linalg.norm(x)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = _cross(helper, x)
    y /= np.linalg.norm(y)
    z = _cross(x, y)
    return np.stack([x, y, z])


def person_primitives(j: np.ndarray, subject, clothing: Clothing, t: float) -> list[Primitive]:
    """Primitives of the person whose joints (9, 3) are ``j`` at time ``t`` (s)."""
    s = subject
    g = s.girth
    R = torso_frame(j)
    fwd, left, up = R
    h = s.height
    ph = clothing.phases
    loose = clothing.looseness if clothing.gown else clothing.looseness * 0.4
    # slow cloth motion: bulges breathe at 0.3-0.7 Hz, folds swing with the arms
    w = [1.0 + 0.04 * loose * np.sin(2 * np.pi * f * t + p) for f, p in zip((0.31, 0.47, 0.66, 0.53), ph)]
    shirt = clothing.shirt_material
    skin = INDEX["skin"]
    glove = INDEX["glove"] if clothing.gown else skin
    infl = 1.0 + (0.10 if clothing.gown else 0.03) * loose  # cloth stands off the torso
    # a loose sleeve rests on top of the arm (gravity) and hangs below it: the round part is
    # barely wider than the arm, the slack is the fold added under the upper arm
    sleeve = 1.0 + (0.03 if clothing.gown else 0.01) * loose
    prims: list[Primitive] = []

    chest = j[CHEST]
    ground_z = 0.0
    waist_z = 0.58 * h
    # torso: chest ellipsoid (centred a little low) + shoulder girdle + belly/hips
    prims.append(ellipsoid(chest - 0.03 * up + 0.01 * w[0] * fwd,
                           (0.5 * s.torso_depth * infl * w[0], 0.5 * s.torso_width * infl, 0.135 * h * infl),
                           L.TORSO, shirt, R))
    prims.append(capsule(j[R_SHOULDER] - 0.02 * up, j[L_SHOULDER] - 0.02 * up,
                         0.062 * g * infl, L.TORSO, shirt))
    hips_c = np.array([chest[0], chest[1], waist_z - 0.03 * h]) - 0.01 * fwd
    prims.append(ellipsoid(hips_c, (0.5 * s.torso_depth * 1.05 * infl * w[1], 0.5 * s.torso_width * 0.92 * infl, 0.11 * h),
                           L.TORSO, shirt, R))
    # legs (trousers; under the gown's skirt down to the knees)
    for side in (-1.0, 1.0):
        hip = hips_c + side * 0.09 * g * left - 0.05 * h * up
        ankle = np.array([hip[0] - 0.02, hip[1], ground_z + 0.08])
        prims.append(capsule(hip, ankle, 0.075 * g, L.TORSO, clothing.trousers_material))
        prims.append(ellipsoid(np.array([ankle[0] + 0.06, ankle[1], 0.04]), (0.13, 0.05, 0.04), L.TORSO,
                               INDEX["trousers"], _bone_frame(ankle, ankle + fwd)))
    if clothing.gown:
        skirt_c = np.array([chest[0], chest[1], 0.40 * h]) + 0.03 * loose * np.sin(1.7 * t + ph[4]) * fwd
        prims.append(ellipsoid(skirt_c, (0.5 * s.torso_depth * 1.25 * w[2], 0.5 * s.torso_width * 1.05 * w[3], 0.13 * h),
                               L.TORSO, shirt, R))

    # neck and head; hair as a dark cap offset backwards and up
    head = j[HEAD]
    hr = s.head_radius
    prims.append(capsule(j[NECK] - 0.02 * up, head - 0.06 * up, 0.055 * g, L.HEAD, skin))
    prims.append(ellipsoid(head, (hr * 1.05, hr * 0.92, hr * 1.18), L.HEAD, skin, R))
    prims.append(ellipsoid(head - 0.022 * fwd + 0.03 * up, (hr * 1.02, hr * 0.97, hr * 1.02), L.HEAD, INDEX["hair"], R))

    # arms
    for sh, el, wr, lu, lf, lh in (
        (R_SHOULDER, R_ELBOW, R_WRIST, L.R_UPPER_ARM, L.R_FOREARM, L.R_HAND),
        (L_SHOULDER, L_ELBOW, L_WRIST, L.L_UPPER_ARM, L.L_FOREARM, L.L_HAND),
    ):
        a, b, c = j[sh], j[el], j[wr]
        ru = s.upper_arm_radius * sleeve
        rf = s.forearm_radius * (sleeve if clothing.long_sleeves else 1.0)
        sleeve_u = shirt
        # upper arm: shoulder ball + capsule; short sleeves end half way down
        prims.append(sphere(a, ru * 1.1, lu, shirt))
        if clothing.long_sleeves or clothing.gown:
            prims.append(capsule(a, b, ru, lu, sleeve_u))
        else:
            mid = a + 0.5 * (b - a)
            prims.append(capsule(a, mid, ru * 1.08, lu, sleeve_u))
            prims.append(capsule(mid, b, s.upper_arm_radius, lu, skin))
        if clothing.gown:
            # a loose fold hangs under the upper arm and swings with time
            ub = b - a
            hang = np.array([0.0, 0.0, -1.0])
            hang = hang - np.dot(hang, ub) / max(np.dot(ub, ub), 1e-9) * ub
            hn = np.linalg.norm(hang)
            if hn > 0.2:
                hang /= hn
                swing = 0.035 * loose * (1.0 + 0.5 * np.sin(2.1 * t + ph[5] + lu))
                p0 = a + 0.35 * ub + hang * (ru * 0.6)
                p1 = a + 0.95 * ub + hang * (ru * 0.5 + swing)
                prims.append(capsule(p0, p1, 0.032 * g, lu, shirt))
        # forearm: sleeve to the cuff, glove over the last part
        fb = c - b
        flen = np.linalg.norm(fb)
        cuff = b + fb * max(0.0, 1.0 - 0.09 / max(flen, 1e-6))
        prims.append(sphere(b, max(ru, rf) * 0.95, lf, shirt if (clothing.long_sleeves or clothing.gown) else skin))
        fore_mat = shirt if (clothing.long_sleeves or clothing.gown) else skin
        prims.append(capsule(b, cuff, rf, lf, fore_mat))
        prims.append(capsule(cuff, c, s.forearm_radius * (1.12 if clothing.gown else 0.92), lf, glove))
        # hand: a flat ellipsoid continuing the forearm, laid flat when it rests on the table
        d = fb / max(flen, 1e-6)
        hc = c + d * (0.5 * s.hand_length)
        if hc[2] < TABLE_TOP + 0.03 and TABLE_X[0] < hc[0] < TABLE_X[1] and abs(hc[1]) < TABLE_Y[1]:
            flat = np.array([d[0], d[1], 0.0])
            if np.linalg.norm(flat) > 1e-6:
                d = flat / np.linalg.norm(flat)
                hc = c + d * (0.5 * s.hand_length)
                hc[2] = max(hc[2], TABLE_TOP + 0.022 * g)
        prims.append(ellipsoid(hc, (0.5 * s.hand_length, 0.046 * g, 0.022 * g), lh, glove, _bone_frame(c, c + d)))
    return prims
