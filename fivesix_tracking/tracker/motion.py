"""Motion models p(x_t | x_{t-1}) for the 2-D (elevation, azimuth) particles (thesis 3.3.2.1).

A :class:`MotionModel` moves every particle of one filter at once, drawing from a numpy Generator
it is handed (so the filter owns the randomness and stays deterministic for a seed), and keeps
the result inside the joint's limits.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numba import njit

from .kinematics import JointLimits

BOUNDARIES = ("reflect", "clamp")


def reflect_into_reference(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """:func:`reflect_into` in numpy (the reference for the kernel's test)."""
    x = np.asarray(x, dtype=float)
    width = high - low
    safe = np.where(width > 0, width, 1.0)
    u = np.mod(x - low, 2.0 * safe)
    u = np.where(u > safe, 2.0 * safe - u, u)
    return np.where(width > 0, low + u, low)


@njit(cache=True)
def _reflect_kernel(x, low, high):
    n, d = x.shape
    out = np.empty((n, d), dtype=np.float64)
    for j in range(d):
        lo = low[j]
        w = high[j] - lo
        for i in range(n):
            if not w > 0:
                out[i, j] = lo
                continue
            p = 2.0 * w
            u = (x[i, j] - lo) % p  # Python's (and numpy's) float mod: the divisor's sign
            if u > w:
                u = p - u
            out[i, j] = lo + u
    return out


def reflect_into(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Fold values (M, D) into [low, high] (D,) by mirroring at the bounds (any overshoot, also
    several widths), per column; a zero-width range collapses to its bound."""
    x = np.asarray(x, dtype=np.float64)
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    if x.ndim != 2 or low.shape != (x.shape[1],) or high.shape != low.shape:
        return reflect_into_reference(x, low, high)
    return _reflect_kernel(np.ascontiguousarray(x), low, high)


class MotionModel(ABC):
    """Propagates particles (M, 2) = (elevation, azimuth) in radians."""

    @abstractmethod
    def propagate(self, particles: np.ndarray, limits: JointLimits, rng: np.random.Generator) -> np.ndarray:
        """New particles (M, 2) from ``particles``, inside ``limits``."""


class GaussianNoise(MotionModel):
    """Thesis eq. 3.4-3.6: ``el += N(0, sigma_el)``, ``az += N(0, sigma_az)`` (no prediction, a
    random walk), then back into the joint limits by reflection at the bounds (``"reflect"``,
    which keeps the noise's spread at a bound) or by clamping onto them (``"clamp"``)."""

    def __init__(self, sigma_el: float = 0.2, sigma_az: float = 0.2, boundary: str = "reflect") -> None:
        if not (sigma_el >= 0 and sigma_az >= 0):
            raise ValueError(f"noise must be non-negative, got sigma_el={sigma_el}, sigma_az={sigma_az}")
        if boundary not in BOUNDARIES:
            raise ValueError(f"boundary must be one of {BOUNDARIES}, got {boundary!r}")
        self.sigma = np.array([float(sigma_el), float(sigma_az)])
        self.boundary = boundary

    def propagate(self, particles: np.ndarray, limits: JointLimits, rng: np.random.Generator) -> np.ndarray:
        """Particles (M, 2) plus Gaussian noise, brought back into ``limits`` (reflected or clamped)."""
        x = np.asarray(particles, dtype=float)
        x = x + rng.standard_normal(x.shape) * self.sigma
        if self.boundary == "clamp":
            return limits.clip(x)
        return reflect_into(x, limits.low, limits.high)

    def __repr__(self) -> str:
        return f"GaussianNoise(sigma_el={self.sigma[0]}, sigma_az={self.sigma[1]}, boundary={self.boundary!r})"
