"""JointPredictor (tracker/prediction.py): exact on constant velocity, better than holding still on
the 5six motions, calibrated sigma, and robust to missing joints, irregular and bad stamps."""

from __future__ import annotations


import numpy as np
import pytest

from fivesix_tracking.joints import N_JOINTS, TRACKED_JOINTS
from fivesix_tracking.tracker.prediction import JointPredictor, PredictorConfig, motion_model

NS = 1_000_000_000
P0 = np.linspace([0.0, 0.0, 1.0], [0.8, 0.4, 1.6], N_JOINTS)  # nine distinct start points
V = np.linspace([1.0, -0.5, 0.2], [-0.3, 0.9, -0.6], N_JOINTS)  # their velocities (m/s)


def feed_line(p: JointPredictor, times: np.ndarray, noise: float = 0.0, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for t in times:
        p.update(int(round(t * NS)), P0 + V * t + rng.normal(0.0, noise, (N_JOINTS, 3)) if noise else P0 + V * t)


def test_constant_velocity_is_exact():
    p = JointPredictor(velocity_tau=None, meas_sigma=0.001)
    times = np.arange(20) / 30.0
    feed_line(p, times)
    for h in (0.0, 0.1, 0.3, 1.0):
        pos, sig = p.predict(h)
        np.testing.assert_allclose(pos, P0 + V * (times[-1] + h), atol=1e-6)
        assert np.all(np.isfinite(sig)) and np.all(sig > 0)
    np.testing.assert_allclose(p.velocity, V, atol=1e-6)


def test_constant_velocity_exact_with_irregular_stamps():
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.01, 0.25, 40))  # 10 ms .. 250 ms apart
    p = JointPredictor(velocity_tau=None, meas_sigma=0.001)
    feed_line(p, times)
    pos, _ = p.predict(0.3)
    np.testing.assert_allclose(pos, P0 + V * (times[-1] + 0.3), atol=1e-5)


def test_damped_default_trusts_velocity_for_about_tau():
    """The default model expects a velocity to fade within tau: on a constant velocity it
    extrapolates less than v h, but most of tau (1 - exp(-h / tau))."""
    p = JointPredictor()  # velocity_tau 0.5 s
    times = np.arange(60) / 30.0
    feed_line(p, times)
    now = P0 + V * times[-1]
    step = p.predict(0.3)[0] - now
    tau = p.config.velocity_tau
    damped = V * tau * (1 - np.exp(-0.3 / tau))
    frac = np.einsum("ij,ij->i", step, V) / np.einsum("ij,ij->i", damped, V)
    assert np.all((frac > 0.8) & (frac <= 1.0 + 1e-9))
    assert np.all(np.linalg.norm(step, axis=1) < np.linalg.norm(V * 0.3, axis=1))


def test_sigma_grows_with_horizon_and_noise():
    lo, hi = JointPredictor(meas_sigma=0.005), JointPredictor(meas_sigma=0.05)
    times = np.arange(30) / 30.0
    feed_line(lo, times, 0.005)
    feed_line(hi, times, 0.05)
    s = [lo.predict(h)[1] for h in (0.0, 0.1, 0.3, 0.6)]
    assert all(np.all(a < b) for a, b in zip(s, s[1:]))
    assert np.all(lo.predict(0.3)[1] < hi.predict(0.3)[1])
    # filtered sigma is below the measurement sigma after a few frames
    assert np.all(lo.predict(0.0)[1] < 0.005)
    # the per-joint meas_sigma argument overrides the configured one
    p = JointPredictor(meas_sigma=0.005)
    rng = np.random.default_rng(0)
    for t in times:
        p.update(int(t * NS), P0 + V * t + rng.normal(0, 0.01, (N_JOINTS, 3)),
                 meas_sigma=np.r_[np.full(4, 0.005), np.full(5, 0.05)])
    s0 = p.predict(0.0)[1]
    assert np.all(s0[:4] < s0[4:].min())


def test_motion_model_limits():
    f01, f11, q00, q01, q11 = motion_model(0.3, 2.0, None)
    assert (f01, f11) == (0.3, 1.0)
    np.testing.assert_allclose((q00, q01, q11), (2.0 * 0.027 / 3, 2.0 * 0.09 / 2, 0.6))
    # a very long tau is constant velocity
    np.testing.assert_allclose(motion_model(0.3, 2.0, 1e4), (f01, f11, q00, q01, q11), rtol=1e-3)
    assert motion_model(0.0, 2.0, 0.5)[2] == 0.0


@pytest.fixture(scope="module")
def motions():
    from fivesix_tracking.synth.dataset import sequence

    return [sequence(s, a).motion for s, a in ((1, 1), (2, 2), (4, 4), (3, 5))]


@pytest.mark.parametrize("fps,noise", [(5.0, 0.01), (5.0, 0.03), (30.0, 0.01), (30.0, 0.03)])
def test_noisy_minimum_jerk_better_than_holding(motions, fps, noise):
    """On the 5six motions (minimum-jerk moves, wrists to 1.6 m/s) with white noise: the error at
    0.3 s is smaller than holding the last measured position (97th percentile, what an envelope
    must cover, always; the mean too except at 5 Hz with 3 cm noise, where 5 velocity samples a
    second that noisy are worth about nothing on average), and the sigma is calibrated:
    >= 95% of the 3-D errors within 3 sigma, not absurdly wide."""
    H = 0.3
    T = list(TRACKED_JOINTS)
    err, hold, z = [], [], []
    for k, m in enumerate(motions):
        t = np.arange(int(m.duration * fps)) / fps
        J, Jh = m.joints(t), m.joints(t + H)
        Z = J + np.random.default_rng(k).normal(0.0, noise, J.shape)
        p = JointPredictor(meas_sigma=noise)
        for i in range(len(t)):
            p.update(int(round(t[i] * NS)), Z[i])
            if t[i] < 1.0 or t[i] > m.duration - H:
                continue
            pos, sig = p.predict(H)
            e = np.linalg.norm(pos[T] - Jh[i][T], axis=1)
            err.append(e)
            hold.append(np.linalg.norm(Z[i][T] - Jh[i][T], axis=1))
            z.append(e / sig[T])
    e, h, z = (np.concatenate(x) for x in (err, hold, z))
    if not (fps == 5.0 and noise >= 0.03):
        assert e.mean() < h.mean()
    assert np.percentile(e, 97) < 0.95 * np.percentile(h, 97)
    assert np.mean(z <= 3.0) >= 0.95
    assert np.percentile(z, 97) > 1.5  # sigma not several times too wide


def test_missing_joint_coasts_then_is_dropped_then_restarts():
    p = JointPredictor(velocity_tau=None, meas_sigma=0.001, coast_s=0.5)
    times = np.arange(30) / 30.0
    feed_line(p, times)
    present = np.ones(N_JOINTS, bool)
    present[5] = False
    t_last = times[-1]
    sig_before = p.predict(0.0)[1][5]
    t = t_last
    for _ in range(6):  # 0.2 s of a missing wrist (and NaN rows are missing too)
        t += 1 / 30
        j = P0 + V * t
        j[5] = np.nan
        p.update(int(round(t * NS)), j, present)
    pos, sig = p.predict(0.0)
    np.testing.assert_allclose(pos[5], P0[5] + V[5] * t, atol=1e-4)  # coasted on its velocity
    assert sig[5] > 5 * sig_before
    assert p.coasting[5] and not p.coasting[4]
    for _ in range(12):  # past coast_s: dropped
        t += 1 / 30
        p.update(int(round(t * NS)), P0 + V * t, present)
    pos, sig = p.predict(0.3)
    assert np.all(np.isnan(pos[5])) and np.isnan(sig[5])
    assert np.all(np.isfinite(pos[np.arange(N_JOINTS) != 5]))
    # seen again: starts at the measurement with no velocity
    t += 1 / 30
    p.update(int(round(t * NS)), P0 + V * t)
    np.testing.assert_allclose(p.predict(0.3)[0][5], P0[5] + V[5] * t, atol=1e-9)
    np.testing.assert_allclose(p.velocity[5], 0.0)


def test_stamp_going_back_resets_and_never_raises():
    p = JointPredictor()
    feed_line(p, np.arange(30) / 30.0)
    p.update(int(0.2 * NS), P0 + 5.0)  # 0.8 s back in time: a restarted bag
    assert p.resets == 1
    np.testing.assert_allclose(p.predict(0.3)[0], P0 + 5.0)  # started again, no velocity
    np.testing.assert_allclose(p.velocity, 0.0)
    p.update(int(0.2 * NS), P0 + 5.0)  # the same stamp again: a second measurement, fine
    assert p.resets == 1
    p.update(int(5.0 * NS), P0)  # a gap longer than max_gap_s: reset
    assert p.resets == 2
    p.update(None, P0)  # not a stamp: reset, no exception
    p.update(int(5.1 * NS), np.full((N_JOINTS, 3), np.nan))  # nothing finite: everything missing
    p.update(int(5.2 * NS), P0, np.zeros(N_JOINTS, bool))
    pos, sig = p.predict(0.3)
    assert pos.shape == (N_JOINTS, 3) and sig.shape == (N_JOINTS,)
    assert np.all(np.isnan(pos))  # never measured since the last reset
    p.update(int(5.3 * NS), P0, meas_sigma=np.array([np.nan, -1.0, 0, 0.01, np.inf, 0.02, 0.03, 0.04, 0.05]))
    assert np.all(np.isfinite(p.predict(0.3)[0]))
    p.reset()
    assert not p.valid.any() and p.stamp_ns is None


def test_jump_restarts_only_that_joint():
    p = JointPredictor(velocity_tau=None, meas_sigma=0.005)
    times = np.arange(30) / 30.0
    feed_line(p, times)
    t = times[-1] + 1 / 30
    j = P0 + V * t
    j[8] += np.array([0.5, 0.0, 0.0])  # the tracker found the wrist 50 cm away
    p.update(int(round(t * NS)), j)
    assert p.restarts == 1
    np.testing.assert_allclose(p.velocity[8], 0.0)
    np.testing.assert_allclose(p.velocity[:8], V[:8], atol=1e-3)
    np.testing.assert_allclose(p.predict(0.0)[0][8], j[8])


def test_speed_is_clipped():
    p = JointPredictor(velocity_tau=None, meas_sigma=0.001, max_speed=1.0, gate=None)
    for i, t in enumerate(np.arange(20) / 30.0):
        p.update(int(round(t * NS)), np.tile([3.0 * t, 0.0, 1.0], (N_JOINTS, 1)))  # 3 m/s
    assert np.all(np.linalg.norm(p.velocity, axis=1) <= 1.0 + 1e-9)


def test_config_is_checked():
    with pytest.raises(ValueError, match="meas_sigma"):
        PredictorConfig(meas_sigma=0.0)
    with pytest.raises(ValueError, match="velocity_tau"):
        PredictorConfig(velocity_tau=-1.0)
    with pytest.raises(ValueError, match="q"):
        JointPredictor(q=float("nan"))
    assert JointPredictor(PredictorConfig(q=2.0), coast_s=0.2).config.coast_s == 0.2

