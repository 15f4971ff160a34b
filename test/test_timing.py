"""Timing of the simulated sensors: clock offsets, colour lag, jitter, drops, unpaired points."""

import numpy as np

from fivesix_tracking.synth.timing import EPOCH_NS, TimingModel, frame_times, make_clocks


def _run(n=3000, fps=5.0, seed=0):
    r = np.random.default_rng(seed)
    clocks = make_clocks(4, r)
    return clocks, [[frame_times(i, fps, c, r) for i in range(n)] for c in clocks]


def test_clock_offsets_and_colour_lag_within_bounds():
    clocks, runs = _run(600)
    m = TimingModel()
    for c, frames in zip(clocks, runs):
        assert abs(c.offset) <= m.clock_offset_max
        lags = np.array([f.t_colour - f.t_depth for f in frames])
        assert np.all(np.abs(lags) >= 0.010 - 1e-9) and np.all(np.abs(lags) <= 0.060 + 1e-9)
        assert np.all(np.sign(lags) == np.sign(lags[0]))  # one side per camera


def test_depth_is_captured_on_the_sensor_grid_after_the_tick():
    clocks, runs = _run(300)
    for frames in runs:
        delay = np.array([f.t_depth - i / 5.0 for i, f in enumerate(frames)])
        assert delay.min() > -0.003 and delay.max() < 1 / 30 + 0.003


def test_stamps_carry_clock_offset_and_jitter():
    clocks, runs = _run(2000)
    for c, frames in zip(clocks, runs):
        res = np.array([(f.depth.stamp_ns - EPOCH_NS) * 1e-9 - f.t_depth for f in frames if f.depth])
        assert abs(res.mean() - c.offset) < 0.0005
        assert 0.001 < res.std() < 0.004  # a few ms of host jitter


def test_about_two_percent_dropped_and_depth_points_sometimes_unpaired():
    _, runs = _run(3000)
    frames = [f for fr in runs for f in fr]
    for stream in ("depth", "colour", "points"):
        rate = np.mean([getattr(f, stream) is None for f in frames])
        assert 0.012 < rate < 0.03, (stream, rate)
    unpaired = np.mean([(f.depth is None) != (f.points is None) for f in frames])
    assert unpaired > 0.02
    # points are stamped from the same depth frame a little later
    d = [(f.points.stamp_ns - f.depth.stamp_ns) * 1e-9 for f in frames if f.depth and f.points]
    assert -0.01 < np.median(d) < 0.01


def test_received_after_capture():
    _, runs = _run(500)
    for fr in runs:
        for f in fr:
            if f.depth:
                lat = (f.depth.recv_ns - EPOCH_NS) * 1e-9 - f.t_depth
                assert 0.003 < lat < 0.031
