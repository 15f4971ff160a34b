"""Surface materials: colour (BGR, linear 0-1) and near-infrared albedo of the ToF sensor.

The IR albedo drives the depth model: dark surfaces return little signal, so they are noisier
and drop out (thesis Fig. 3.19: black hair and dark clothes have no depth).
"""

from __future__ import annotations

import numpy as np

# name: (B, G, R) in 0-1, IR albedo, specular-ish gain for the colour camera
_BASE: list[tuple[str, tuple[float, float, float], float]] = [
    ("floor", (0.42, 0.44, 0.46), 0.45),
    ("wall", (0.80, 0.82, 0.83), 0.70),
    ("table_cloth", (0.30, 0.55, 0.18), 0.55),  # surgical green drape
    ("mannequin_cloth", (0.28, 0.52, 0.16), 0.55),
    ("cupboard", (0.70, 0.38, 0.12), 0.50),  # blue, close to the gown's hue
    ("tool", (0.62, 0.62, 0.60), 0.85),  # steel
    ("robot", (0.55, 0.56, 0.57), 0.60),  # grey
    ("robot_dark", (0.12, 0.12, 0.13), 0.10),  # black joint housings
    ("gown", (0.78, 0.48, 0.20), 0.60),  # surgical blue
    ("glove", (0.62, 0.45, 0.92), 0.65),  # pink
    ("skin", (0.45, 0.58, 0.80), 0.55),
    ("hair", (0.05, 0.06, 0.08), 0.025),
    ("trousers", (0.18, 0.16, 0.14), 0.20),
    ("scrubs", (0.50, 0.52, 0.22), 0.55),  # a nurse's teal scrubs (clutter.py)
    ("trolley", (0.70, 0.70, 0.68), 0.80),  # brushed steel
]
NAMES = [n for n, _, _ in _BASE]
INDEX = {n: i for i, n in enumerate(NAMES)}
FIRST_CLOTHES = len(_BASE)  # street-clothes materials are appended per sequence

BASE_COLOUR = np.array([c for _, c, _ in _BASE], dtype=np.float64)
BASE_ALBEDO = np.array([a for _, _, a in _BASE], dtype=np.float64)


# Blinn-Phong highlights of the realism levels' lamp shading (sensor.shade_lamp): strength
# (0-1 of full white) and exponent. Latex gloves and steel shine; cloth, skin and walls are matte.
SPECULAR = {"glove": (0.30, 25.0), "tool": (0.45, 40.0), "trolley": (0.40, 30.0), "robot": (0.20, 20.0),
            "skin": (0.06, 10.0)}


def specular(n_materials: int) -> np.ndarray:
    """(n_materials, 2) strength and exponent per material index (street clothes: matte)."""
    out = np.zeros((n_materials, 2))
    out[:, 1] = 1.0
    for name, (ks, e) in SPECULAR.items():
        out[INDEX[name]] = (ks, e)
    return out


def palette(street_colours: np.ndarray | None = None):
    """(colours (M,3) BGR 0-1, IR albedo (M,)) with optional street-clothes materials appended.

    ``street_colours`` is (k, 3) BGR; their IR albedo follows their brightness (dark cloth is
    dark in IR too), which is what makes black clothes drop out.
    """
    if street_colours is None or len(street_colours) == 0:
        return BASE_COLOUR.copy(), BASE_ALBEDO.copy()
    sc = np.asarray(street_colours, dtype=np.float64).reshape(-1, 3)
    alb = 0.08 + 0.7 * sc.mean(axis=1)
    return np.vstack([BASE_COLOUR, sc]), np.concatenate([BASE_ALBEDO, alb])
