"""The ``default`` tracker's body calibration (issue 6): bone lengths, limb radii and the trunk's
size followed while they are measured in the first seconds, then frozen."""

from __future__ import annotations

from typing import Any

import numpy as np

from .arm_solver import ArmFrame
from .body_config import BodyConfig
from .config import TrackerConfig
from .exclusive_count import ExclusiveGrid, cross_section, fit_circle
from .trunk import torso_extent

# bone lengths as shares of the standing height (:mod:`.torso.state`'s anthropometry): the bounds
# the measured lengths are held within
UPPER_ARM_RATIO, FOREARM_RATIO = 0.172, 0.146


class BodyCalibration:
    """Bone lengths, limb radii and trunk size for the arm search: :meth:`bone_lengths` and
    :meth:`torso_shape` per frame, :meth:`measure_radii` with the frame's arms while the bones
    are not frozen (``bones`` is None until they are)."""

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget every measurement."""
        self.bones: tuple[float, float, float, float] | None = None  # frozen (upper, fore, r_u, r_f)
        self._lengths: list[tuple[float, float]] = []  # the torso state's bone lengths (calibration)
        self._dist_u: np.ndarray = np.zeros(0)  # limb radii fitted to cross-sections (calibration)
        self._dist_f: np.ndarray = np.zeros(0)
        self._extents: list[tuple[float, float, float]] = []  # torso_extent of the calibration frames
        self._extent: tuple[float, float, float] | None = None  # frozen
        self._widths: list[float] = []  # shoulder widths of the calibration frames

    def bone_lengths(self, state: Any, t_s: float) -> tuple[float, float, float, float]:
        """Upper arm, forearm and the two cylinder radii, followed while they are measured and
        frozen once the torso state says its bones are (``bones_frozen``) and enough radii were
        fitted (``radius_fits``), or ``bone_calibration_s`` after the first frame whatever they
        are. Lengths: the torso state's estimate (else the config's). A radius: the median of the
        limb's cross-section circles (:meth:`measure_radii`), else the state's
        ``upper_radius``/``forearm_radius``/``arm_radius``, plus ``radius_pad``; else ``radius``."""
        if self.bones is not None:
            return self.bones
        c = self.config

        def get(key: str) -> float | None:
            v = getattr(state, key, None)
            return float(v) if v is not None and np.isfinite(v) and v > 0 else None

        # lengths: the median of the torso state's estimates so far (one frame's outlier does not
        # move the arms), within 15% of the height's ratios when the height is known
        upper, fore = get("upper_arm"), get("forearm")
        if upper is not None and fore is not None:
            self._lengths.append((upper, fore))
        if self._lengths:
            upper, fore = (float(x) for x in np.median(np.array(self._lengths[-50:]), axis=0))
        else:
            upper, fore = c.upper_arm, c.forearm
        height = get("height")
        if height is not None:
            upper = float(np.clip(upper, 0.85 * UPPER_ARM_RATIO * height, 1.15 * UPPER_ARM_RATIO * height))
            fore = float(np.clip(fore, 0.85 * FOREARM_RATIO * height, 1.15 * FOREARM_RATIO * height))
        ru, rf = get("upper_radius"), get("forearm_radius")
        n_fits = min(len(self._dist_u), len(self._dist_f))
        if c.measure_radius and n_fits >= 3:
            ru, rf = float(np.median(self._dist_u)), float(np.median(self._dist_f))
        arm_r = get("arm_radius")
        ru, rf = ru or arm_r, rf or arm_r
        r_u = ru + c.radius_pad if ru is not None else c.radius
        r_f = rf + c.radius_pad if rf is not None else c.radius
        out = (upper, fore, r_u, r_f)
        bones_done = bool(getattr(state, "bones_frozen", True))
        radii_done = not c.measure_radius or n_fits >= c.radius_fits
        if (bones_done and radii_done and t_s > 0.0) or t_s >= c.bone_calibration_s:
            self.bones = out
        return out

    def measure_radii(self, fr: ArmFrame, results: dict[str, dict]) -> None:
        """Per present bone, a circle fitted to the cross-section of the points beside its
        middle (the trunk, the head and the other arm left out) gives the limb's radius; the
        calibration keeps them all, :meth:`bone_lengths` takes the median."""
        g = fr.grid
        if len(g) == 0:
            return
        du, df = [self._dist_u], [self._dist_f]
        for side, r in results.items():
            if not r["present_w"]:
                continue
            mask = np.zeros(len(g), dtype=np.uint8)
            own = ExclusiveGrid(g.grid)
            own.mask = mask
            for o in (res for s2, res in results.items() if s2 != side):
                own.mark(np.stack([o["S"], o["E"]]), np.stack([o["E"], o["W"]]), np.array([fr.r_u, fr.r_f]))
            for a, b, out in ((r["S"], r["E"], du), (r["E"], r["W"], df)):
                fit = fit_circle(cross_section(g.points, mask, a, b, 0.3, 0.7)[0])
                if fit is not None and fit[2] < 0.012 and 0.015 < fit[1] < 0.1:
                    out.append(np.array([fit[1]]))
        self._dist_u, self._dist_f = np.concatenate(du)[-500:], np.concatenate(df)[-500:]

    def torso_shape(self, points: np.ndarray, body: BodyConfig, R: np.ndarray, t_s: float) -> tuple[float, float, float]:
        """Half width, front and back of the trunk: the median of :func:`torso_extent` over the
        calibration frames (then frozen), clamped to human sizes (the half width to 0.35-0.46 of
        the median shoulder width seen so far: one frame's torso estimate may be off)."""
        c = self.config
        if self._extent is None:
            self._widths.append(body.shoulder_width)
        sw = float(np.median(self._widths[-50:])) if self._widths else body.shoulder_width
        if self._extent is None:
            e = torso_extent(points, body, R) if len(self._extents) < 15 else None  # enough for a median
            if e is not None:
                self._extents.append(e)
            if self._extents:
                med = np.median(np.array(self._extents), axis=0)
            else:
                med = np.array([0.42 * sw, 0.5 * c.torso_depth, 0.5 * c.torso_depth])
            hw, f, b = float(med[0]), float(np.clip(med[1], 0.08, 0.18)), float(np.clip(med[2], 0.08, 0.18))
            if t_s >= c.bone_calibration_s and self._extents:
                self._extent = (hw, f, b)
        else:
            hw, f, b = self._extent
        return float(np.clip(hw, 0.35 * sw, 0.46 * sw)), f, b
