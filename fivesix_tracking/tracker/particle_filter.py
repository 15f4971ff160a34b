"""A generic particle filter over 2-D states (thesis 3.3.2, Algorithm 2).

One step, as the thesis runs it from the second frame on: resample by the previous weights
(every frame), move the particles with the motion model, weigh them with the observation model,
normalise. Resampling is *systematic* by default (one uniform draw, M evenly spaced pointers: the
lowest-variance unbiased scheme); multinomial is available for comparison.

The survival diagnostic of thesis eq. 3.3 (MacCormick and Isard's D) is ``1 / sum(w_i^2)``: the
number of particles that would survive resampling, between 1 (one particle holds all the weight)
and M (uniform weights); ``D / M`` is the survival rate alpha.

All randomness comes from the numpy Generator the filter is given, so a seed fixes the run.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numba import njit

from .kinematics import JointLimits
from .motion import MotionModel

Resampler = Callable[[np.ndarray, np.random.Generator], np.ndarray]


@njit(cache=True)
def _systematic_kernel(w, u):
    m = w.shape[0]
    c = np.cumsum(w)
    c /= c[-1]
    out = np.empty(m, dtype=np.int64)
    j = 0
    for k in range(m):  # the pointers increase: one sweep (searchsorted, side='right')
        p = (u + k) / m
        while j < m and c[j] <= p:
            j += 1
        out[k] = min(j, m - 1)
    return out


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices (M,) drawn systematically: pointers (u + k) / M, u ~ U[0, 1), into the cumulative
    weights. Each particle i is copied floor(M w_i) or ceil(M w_i) times."""
    w = np.ascontiguousarray(weights, dtype=np.float64)
    return _systematic_kernel(w, rng.random())


def systematic_resample_reference(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """:func:`systematic_resample` in numpy (the reference for the kernel's test)."""
    w = np.asarray(weights, dtype=float)
    m = len(w)
    c = np.cumsum(w)
    c /= c[-1]
    pointers = (rng.random() + np.arange(m)) / m
    return np.minimum(np.searchsorted(c, pointers, side="right"), m - 1)


def multinomial_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices (M,) drawn independently with probabilities ``weights``."""
    w = np.asarray(weights, dtype=float)
    m = len(w)
    c = np.cumsum(w)
    c /= c[-1]
    return np.minimum(np.searchsorted(c, rng.random(m), side="right"), m - 1)


RESAMPLERS: dict[str, Resampler] = {"systematic": systematic_resample, "multinomial": multinomial_resample}


def survival_diagnostic(weights: np.ndarray) -> float:
    """Thesis eq. 3.3: D = 1 / sum(w_i^2) of normalised weights (normalises them first)."""
    w = np.asarray(weights, dtype=float)
    s = w.sum()
    if not s > 0:
        return float("nan")
    w = w / s
    return float(1.0 / np.dot(w, w))


def normalise(likelihood: np.ndarray) -> np.ndarray:
    """Weights summing to one from non-negative likelihoods; all zero (nothing fits) -> uniform."""
    lik = np.asarray(likelihood, dtype=float)
    if lik.ndim != 1 or len(lik) == 0:
        raise ValueError(f"likelihood must be a non-empty vector, got shape {lik.shape}")
    if not np.all(np.isfinite(lik)) or np.any(lik < 0):
        raise ValueError("likelihood must be finite and non-negative")
    s = lik.sum()
    if s > 0:
        return lik / s
    return np.full(len(lik), 1.0 / len(lik))


class ParticleFilter:
    """Particles (M, 2) with weights, kept inside ``limits``, moved by ``motion``.

    ``initial`` particles get uniform weights (thesis: the first frame); each :meth:`step` then
    resamples, propagates and reweighs.
    """

    def __init__(self, initial: np.ndarray, limits: JointLimits, motion: MotionModel,
                 rng: np.random.Generator, resampler: Resampler = systematic_resample) -> None:
        p = np.array(initial, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
            raise ValueError(f"initial particles must be (M, 2) with M >= 1, got shape {p.shape}")
        self.limits = limits
        self.motion = motion
        self.rng = rng
        self.resampler = resampler
        self.particles = limits.clip(p)
        self.weights = np.full(len(p), 1.0 / len(p))
        self.steps = 0

    @property
    def n(self) -> int:
        """The number of particles."""
        return len(self.particles)

    def resample(self) -> None:
        """Draw M particles by the weights; the weights become uniform."""
        idx = self.resampler(self.weights, self.rng)
        self.particles = self.particles[idx]
        self.weights = np.full(self.n, 1.0 / self.n)

    def predict(self) -> None:
        """Resample (every frame, as the thesis), then move by the motion model."""
        self.resample()
        self.particles = self.motion.propagate(self.particles, self.limits, self.rng)

    def update(self, likelihood: np.ndarray) -> None:
        """Weights from the particles' likelihoods (M,), normalised (thesis: NORMALIZE)."""
        lik = np.asarray(likelihood, dtype=float)
        if lik.shape != (self.n,):
            raise ValueError(f"likelihood must have shape ({self.n},), got {lik.shape}")
        self.weights = normalise(lik)

    def step(self, likelihood: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """One filter iteration: predict, then weigh with ``likelihood(particles) -> (M,)``.
        Returns what ``likelihood`` returned."""
        self.predict()
        lik = likelihood(self.particles)
        self.update(lik)
        self.steps += 1
        return lik

    @property
    def best_index(self) -> int:
        """The particle of highest weight (the first of ties)."""
        return int(np.argmax(self.weights))

    def best(self) -> np.ndarray:
        """A copy of the highest-weighted particle (2,)."""
        return self.particles[self.best_index].copy()

    def mean(self) -> np.ndarray:
        """The weighted mean of the particles (2,)."""
        return self.weights @ self.particles

    @property
    def survival(self) -> float:
        """The survival diagnostic D of the current weights (:func:`survival_diagnostic`)."""
        return survival_diagnostic(self.weights)
