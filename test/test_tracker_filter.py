"""The generic 2-D particle filter, its resamplers, the survival diagnostic and the motion model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from fivesix_tracking.tracker.kinematics import JointLimits
from fivesix_tracking.tracker.motion import GaussianNoise, reflect_into
from fivesix_tracking.tracker.particle_filter import (
    ParticleFilter,
    multinomial_resample,
    normalise,
    survival_diagnostic,
    systematic_resample,
)

LIMITS = JointLimits.from_degrees((-90, 90), (-90, 60))
W = np.array([0.02, 0.3, 0.05, 0.0, 0.13, 0.2, 0.01, 0.09, 0.15, 0.05])


def bump(particles):
    """A likelihood peaked at (0.2, -0.5)."""
    return np.exp(-np.sum((particles - [0.2, -0.5]) ** 2, axis=1) / 0.05)


def run_filter(seed, steps=10):
    rng = np.random.default_rng(seed)
    init = rng.uniform(-0.5, 0.5, (50, 2))
    pf = ParticleFilter(init, LIMITS, GaussianNoise(0.2, 0.2), rng)
    out = []
    for _ in range(steps):
        pf.step(bump)
        out.append((pf.particles.copy(), pf.weights.copy(), pf.survival))
    return pf, out


def test_deterministic_for_a_seed():
    _, a = run_filter(7)
    _, b = run_filter(7)
    _, c = run_filter(8)
    for (pa, wa, da), (pb, wb, db) in zip(a, b):
        assert np.array_equal(pa, pb) and np.array_equal(wa, wb) and da == db
    assert not np.array_equal(a[-1][0], c[-1][0])


def test_filter_concentrates_on_the_likelihood_peak():
    pf, _ = run_filter(1, steps=15)
    assert np.allclose(pf.mean(), [0.2, -0.5], atol=0.1)
    assert np.allclose(pf.best(), [0.2, -0.5], atol=0.15)
    assert LIMITS.contains(pf.particles).all()
    assert pf.steps == 15


def test_first_frame_weights_uniform():
    pf = ParticleFilter(np.zeros((20, 2)), LIMITS, GaussianNoise(), np.random.default_rng(0))
    assert np.allclose(pf.weights, 1 / 20)
    assert pf.survival == pytest.approx(20.0)


def test_systematic_resampling_copies_floor_or_ceil_and_is_unbiased():
    rng = np.random.default_rng(0)
    m = len(W)
    copies = np.array([np.bincount(systematic_resample(W, rng), minlength=m) for _ in range(4000)])
    assert np.all(copies >= np.floor(m * W) - 1e-9) and np.all(copies <= np.ceil(m * W) + 1e-9)
    assert np.all(copies.sum(axis=1) == m)
    # the expected copies are M w_i: 4000 draws, per-draw sd <= 0.5 -> generous 5-sigma band
    assert np.allclose(copies.mean(axis=0), m * W, atol=5 * 0.5 / np.sqrt(4000))
    assert copies[:, 3].sum() == 0  # a zero weight never survives


def test_multinomial_resampling_keeps_the_distribution():
    rng = np.random.default_rng(1)
    idx = np.concatenate([multinomial_resample(W, rng) for _ in range(3000)])
    counts = np.bincount(idx, minlength=len(W))
    keep = W > 0
    chi = stats.chisquare(counts[keep], W[keep] / W[keep].sum() * counts.sum())
    assert chi.pvalue > 1e-3
    assert counts[3] == 0


def test_resampling_makes_weights_uniform_and_copies_particles():
    p = np.arange(20.0).reshape(10, 2) / 20
    pf = ParticleFilter(p, LIMITS, GaussianNoise(), np.random.default_rng(0))
    pf.weights = W.copy()
    pf.resample()
    assert np.allclose(pf.weights, 0.1)
    assert all(any(np.array_equal(q, r) for r in p) for q in pf.particles)


def test_survival_diagnostic_on_known_weights():
    assert survival_diagnostic(np.full(50, 0.02)) == pytest.approx(50.0)
    assert survival_diagnostic([1.0, 0.0, 0.0]) == pytest.approx(1.0)
    assert survival_diagnostic([0.5, 0.5, 0, 0]) == pytest.approx(2.0)
    assert survival_diagnostic([2.0, 1.0, 1.0]) == pytest.approx(1 / 0.375)  # normalised first
    assert survival_diagnostic(W) == pytest.approx(1 / np.sum(W**2))
    assert np.isnan(survival_diagnostic([0.0, 0.0]))


def test_normalise_counts_and_all_zero():
    assert np.allclose(normalise([20, 30, 50]), [0.2, 0.3, 0.5])  # the thesis's example
    assert np.allclose(normalise([0, 0, 0, 0]), 0.25)
    with pytest.raises(ValueError):
        normalise([1.0, -1.0])
    with pytest.raises(ValueError):
        normalise([])


def test_update_checks_shape():
    pf = ParticleFilter(np.zeros((5, 2)), LIMITS, GaussianNoise(), np.random.default_rng(0))
    with pytest.raises(ValueError):
        pf.update(np.ones(4))
    with pytest.raises(ValueError):
        ParticleFilter(np.zeros((5, 3)), LIMITS, GaussianNoise(), np.random.default_rng(0))


@pytest.mark.parametrize("boundary", ["reflect", "clamp"])
def test_motion_noise_stays_in_limits(boundary):
    rng = np.random.default_rng(0)
    m = GaussianNoise(0.5, 0.5, boundary=boundary)
    p = np.tile([[np.radians(85), np.radians(-88)]], (5000, 1))
    q = m.propagate(p, LIMITS, rng)
    assert LIMITS.contains(q).all()
    at_bound = np.mean(np.isclose(q[:, 1], LIMITS.az_min))
    if boundary == "clamp":
        assert at_bound > 0.3  # about half piles onto the bound
    else:
        assert at_bound < 0.01


def test_motion_noise_has_the_given_spread():
    rng = np.random.default_rng(0)
    m = GaussianNoise(0.2, 0.05)
    p = np.zeros((20000, 2))
    d = m.propagate(p, LIMITS, rng) - p
    assert np.std(d[:, 0]) == pytest.approx(0.2, rel=0.03)
    assert np.std(d[:, 1]) == pytest.approx(0.05, rel=0.03)
    assert np.allclose(d.mean(axis=0), 0, atol=0.01)
    with pytest.raises(ValueError):
        GaussianNoise(-0.1, 0.1)
    with pytest.raises(ValueError):
        GaussianNoise(0.1, 0.1, boundary="wrap")


def test_reflect_into():
    lo, hi = np.array([0.0, -1.0]), np.array([1.0, 1.0])
    x = np.array([[1.2, -1.5], [-0.3, 3.5], [0.5, 0.0], [2.5, 5.0]])
    assert np.allclose(reflect_into(x, lo, hi), [[0.8, -0.5], [0.3, -0.5], [0.5, 0.0], [0.5, 1.0]])


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 300))
def test_kernels_match_their_numpy_references(seed, m):
    from fivesix_tracking.tracker.motion import reflect_into_reference
    from fivesix_tracking.tracker.particle_filter import systematic_resample_reference

    rng = np.random.default_rng(seed)
    w = rng.random(m) * (rng.random(m) < 0.7)
    w[rng.integers(m)] += 1e-3  # not all zero
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    assert np.array_equal(systematic_resample(w, a), systematic_resample_reference(w, b))
    lo = rng.uniform(-2, 0, 2)
    hi = lo + rng.uniform(0, 3, 2) * (rng.random(2) < 0.9)  # sometimes a zero-width range
    x = rng.normal(0, 4, (m, 2))
    assert np.array_equal(reflect_into(x, lo, hi), reflect_into_reference(x, lo, hi))
