"""The demo's live scoring core (fivesix_tracking/live_score.py), on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from fivesix_tracking.joints import L_ELBOW, L_WRIST, N_JOINTS, R_ELBOW, R_WRIST
from fivesix_tracking.live_score import LiveScore, cameras_text, live_line, summary_lines

MS = 1_000_000
S = 1_000_000_000
T0 = 100 * S  # the first ground-truth stamp


def truth(k: int = 0) -> np.ndarray:
    j = np.zeros((N_JOINTS, 3))
    j[:, 2] = 1.0 + 0.01 * k
    return j


def estimate_of(t: np.ndarray) -> np.ndarray:
    """Right elbow 5 cm off, right wrist 20 cm off, left elbow missing, left wrist exact."""
    e = t.copy()
    e[R_ELBOW, 0] += 0.05
    e[R_WRIST, 1] += 0.20
    e[L_ELBOW] = np.nan
    return e


def feed_truth(s: LiveScore, k: int, observed=None, recv_delay_ms: int = 5) -> int:
    stamp = T0 + k * 200 * MS
    s.add_truth(stamp, truth(k), stamp + recv_delay_ms * MS)
    s.add_observed(stamp, np.ones(N_JOINTS, bool) if observed is None else observed, stamp + recv_delay_ms * MS)
    return stamp


def test_scores_elbows_and_wrists_from_one_second_after_the_first_output():
    s = LiveScore(fps=5.0)
    for k in range(10):  # 0.0 .. 1.8 s: the first output is at 0 s, frames 5..9 are scored
        stamp = feed_truth(s, k)
        s.add_estimate(stamp + (20 * MS if k else 0), estimate_of(truth(k)), stamp + (120 * MS if k else 0))
    s.add_estimate(T0 + 2000 * MS, truth(10), T0 + 2100 * MS)  # decides frame 9 (stamped > 9 + 100 ms)
    assert s.settle(T0 + 2100 * MS) == 10
    r = s.summary()
    assert r["frames"] == 5 and r["n_pairs"] == 20 and r["frames_without_output"] == 0
    # per frame: 5 cm and 20 cm and 0 cm estimated and observed, the left elbow missed
    assert r["accuracy_10cm"] == pytest.approx(2 / 3)
    assert r["mean_error_mm"] == pytest.approx((50 + 200 + 0) / 3)
    assert r["miss_rate"] == pytest.approx(0.25) and r["false_rate"] == 0.0
    assert r["per_joint"]["left_elbow"]["miss_rate"] == 1.0
    assert r["per_joint"]["right_wrist"]["mean_error_mm"] == pytest.approx(200.0)


def test_a_frame_without_an_output_near_it_is_not_estimated():
    s = LiveScore(fps=5.0, skip_s=0.0)
    a = feed_truth(s, 0)
    b = feed_truth(s, 1)
    s.add_estimate(a - 150 * MS, truth(0), a - 150 * MS)  # 150 ms before frame 0: more than half a period
    s.add_estimate(b + 100 * MS, truth(1), b + 200 * MS)  # exactly half a period after frame 1: matched
    s.add_estimate(b + 500 * MS, truth(1), b + 600 * MS)
    assert s.settle(b + 600 * MS) == 2
    r = s.summary()
    assert r["frames"] == 2 and r["frames_without_output"] == 1
    assert r["miss_rate"] == pytest.approx(0.5) and r["accuracy_10cm"] == 1.0 and r["mean_error_mm"] == 0.0


def test_nearest_output_wins_and_a_tie_takes_the_earlier():
    s = LiveScore(fps=5.0)
    stamp = T0
    early, late = truth(0), truth(0)
    early[R_ELBOW, 0] = 1.0
    late[R_ELBOW, 0] = 2.0
    s.add_estimate(stamp + 40 * MS, late, stamp)
    s.add_estimate(stamp - 40 * MS, early, stamp)  # out of order: kept sorted
    assert s.nearest_estimate(stamp)[R_ELBOW, 0] == 1.0
    s.add_estimate(stamp + 10 * MS, truth(0), stamp)
    assert s.nearest_estimate(stamp)[R_ELBOW, 0] == 0.0
    assert s.nearest_estimate(stamp + 300 * MS) is None


def test_unobserved_estimated_joint_is_a_false_detection():
    s = LiveScore(fps=5.0, skip_s=0.0)
    obs = np.ones(N_JOINTS, bool)
    obs[L_WRIST] = False
    stamp = feed_truth(s, 0, observed=obs)
    s.add_estimate(stamp, truth(0), stamp)
    s.settle(stamp + 10 * S)  # decided by the timeout (no later output)
    r = s.summary()
    assert r["false_rate"] == pytest.approx(0.25) and r["miss_rate"] == 0.0
    assert r["n_both"] == 3 and r["accuracy_10cm"] == 1.0


def test_observed_flags_may_come_first_and_a_frame_waits_for_its_answer():
    s = LiveScore(fps=5.0, skip_s=0.0, settle_s=2.0)
    stamp = T0
    s.add_observed(stamp, np.ones(N_JOINTS, bool), stamp + 1 * MS)
    s.add_truth(stamp, truth(0), stamp + 2 * MS)
    s.add_estimate(stamp, estimate_of(truth(0)), stamp)  # received at once: the start is at its stamp
    assert s.settle(stamp + 200 * MS) == 0  # a closer output could still come
    assert s.unanswered() == 0  # ... but it has one
    s.add_truth(stamp + 200 * MS, truth(1), stamp + 205 * MS)
    s.add_observed(stamp + 200 * MS, np.ones(N_JOINTS, bool), stamp + 205 * MS)
    assert s.unanswered() == 1
    s.add_estimate(stamp + 200 * MS, estimate_of(truth(1)), stamp + 300 * MS)
    assert s.settle(stamp + 300 * MS) == 1  # frame 0: an output stamped after it by > 100 ms
    assert s.settle(stamp + 2100 * MS) == 0  # frame 1 arrived at 205 ms: undecided until 2.205 s
    assert s.settle(stamp + 2300 * MS) == 1
    assert s.summary()["frames"] == 2


def test_graph_silence_decides_as_missed_and_the_end_drops_the_unanswered_tail():
    s = LiveScore(fps=5.0, skip_s=0.0, settle_s=2.0)
    a = feed_truth(s, 0)
    s.add_estimate(a, truth(0), a)
    b = feed_truth(s, 1)  # answered by nothing yet ...
    c = feed_truth(s, 2)
    s.add_estimate(b + 50 * MS, truth(1), b + 150 * MS)
    s.close_truth()
    feed_truth(s, 3)  # after the end: ignored
    assert s.n_truth == 3
    assert s.settle(c + 200 * MS, final=True) == 2  # frame 2 (c > newest + 100 ms) is the tail
    assert s.dropped_tail == 1 and s.summary()["frames"] == 2

    t = LiveScore(fps=5.0, skip_s=0.0, settle_s=2.0)
    a = feed_truth(t, 0)
    t.add_estimate(a, np.full((N_JOINTS, 3), np.nan), a)  # nobody seen (all missing)
    b = feed_truth(t, 1)  # no output after: both decided by the timeout
    assert t.settle(a + 1 * S) == 0 and t.settle(b + 3 * S) == 2
    r = t.summary()
    assert r["miss_rate"] == 1.0 and r["accuracy_10cm"] is None and r["mean_error_mm"] is None
    assert r["frames"] == 2 and r["frames_without_output"] == 1


def test_incomplete_truth_is_not_scored():
    s = LiveScore(fps=5.0, skip_s=0.0)
    s.add_truth(T0, truth(0), T0)  # no observed flags ever
    s.settle(T0 + 3 * S)
    assert s.dropped_incomplete == 1 and s.summary()["frames"] == 0


def test_window_rate_and_latency():
    s = LiveScore(fps=5.0, window_s=1.0)
    feed_truth(s, 0)
    now = T0 + 10 * S
    for recv, lat in ((now - 1500 * MS, 100), (now - 800 * MS, 120), (now - 300 * MS, 300)):
        s.add_estimate(recv - lat * MS, truth(0), recv)
    w = s.window(now)
    assert w.n == 2 and w.rate_hz == 2.0 and w.latency_p50_ms == pytest.approx(210.0)
    w = s.window(now + 2 * S)
    assert w.n == 0 and w.rate_hz == 0.0 and w.latency_p50_ms is None


def test_totals_from_one_second_on():
    s = LiveScore(fps=5.0)
    s.add_estimate(T0, truth(0), T0)  # received at T0: the start; before 1 s after it: not in the totals
    for k in range(16):  # 0 .. 3.0 s
        stamp = feed_truth(s, k)
        if k >= 5 and k % 2 == 1:  # outputs for the frames at 1.0, 1.4, ... 3.0 s
            s.add_estimate(stamp, truth(k), stamp + (100 * (k // 2 - 1)) * MS)  # latencies 100 .. 600 ms
    s.settle(T0 + 10 * S)
    tot = s.totals()
    assert tot["outputs"] == 6 and tot["outputs_all"] == 7 and tot["truth_frames"] == 16
    assert tot["latency_p50_ms"] == pytest.approx(350.0)
    assert tot["latency_p99_ms"] == pytest.approx(595.0)  # 500 + 0.95 * 100 (linear)
    # 6 outputs over the frames 1.0 .. 3.0 s: 2.0 s + one period
    assert tot["rate_hz"] == pytest.approx(6 / 2.2)
    assert tot["truth_hz"] == pytest.approx(15 / 3.0)


def test_text():
    assert cameras_text(["kinect2_1", "kinect2_2", "kinect2_4"]) == "3 (1,2,4)"
    assert cameras_text(None) == "-"
    s = LiveScore(fps=5.0)
    line = live_line(3.0, s.window(T0), s.summary(), None)
    assert line.startswith("  3.0 s   0.0 Hz  latency p50 - ms  A@10cm -") and line.endswith("cameras -")
    for k in range(10):
        stamp = feed_truth(s, k)
        s.add_estimate(stamp, estimate_of(truth(k)), stamp + (100 * MS if k else 0))
    s.settle(T0 + 10 * S)
    line = live_line(2.0, s.window(T0 + 1850 * MS), s.summary(), ["kinect2_1"])
    assert "5.0 Hz  latency p50  100 ms  A@10cm 0.667  E   83 mm  missed 0.250  frames   5  cameras 1 (1)" in line
    text = "\n".join(summary_lines(s.totals(), s.summary(), seconds=2.0, fps=5.0))
    assert "2.0 s from the first tracker output; the source published 10 frames at 5.0 Hz (of 5), the tracker " \
           "10 outputs" in text
    assert "from 1 s after the first output): 5 frames, 0 without an output" in text
    assert "latency p50 100 ms, p99 100 ms" in text and "accuracy@10cm 0.667, mean error 83.3 mm" in text


def test_the_start_is_the_first_output_received():
    s = LiveScore(fps=5.0)
    for k in range(20):  # 0 .. 3.8 s; the graph is up at 1.5 s, its first output is for frame 0
        feed_truth(s, k)
    s.add_estimate(T0, truth(0), T0 + 1500 * MS)
    for k in range(8, 20):
        s.add_estimate(T0 + k * 200 * MS, truth(k), T0 + k * 200 * MS + 100 * MS)
    s.settle(T0 + 10 * S)
    r = s.summary()
    assert s.start_ns == T0 + 1500 * MS
    assert r["frames"] == 7 and r["frames_without_output"] == 0  # 2.6 .. 3.8 s: from 1 s after the start
    assert s.totals()["outputs"] == 7 and s.totals()["latency_p50_ms"] == pytest.approx(100.0)


def test_bad_fps():
    with pytest.raises(ValueError, match="fps"):
        LiveScore(fps=0.0)
    assert LiveScore(fps=30.0).tol_ns == 16_666_667  # half a period


def test_envelope_radius_from_one_second_on_and_bad_values_ignored():
    """The demo's envelope line (issue 14): the mean over outputs of the tracker's published mean
    capsule radius, from the scored start on, as the other totals are."""
    s = LiveScore(fps=5.0)
    s.add_estimate(T0, truth(0), T0)  # the start
    s.add_envelope(T0, 0.9, 1.2)  # before 1 s: not counted
    for k in range(5, 10):
        stamp = feed_truth(s, k)
        s.add_estimate(stamp, truth(k), stamp + 50 * MS)
        s.add_envelope(stamp, 0.10 + 0.01 * k, None if k == 9 else 0.30)
    s.add_envelope(T0 + 2 * S + 1, "nan", 0.3)  # not a number / not finite: ignored
    s.add_envelope(T0 + 2 * S + 2, None)
    s.settle(T0 + 10 * S)
    env = s.envelope()
    assert env["envelope_outputs"] == 5
    assert env["envelope_radius_mm_mean"] == pytest.approx(170.0)  # 150 .. 190 mm
    assert env["envelope_radius_predicted_mm_mean"] == pytest.approx(300.0)  # the 4 with a value
    text = "\n".join(summary_lines(s.totals(), s.summary(), envelope=env))
    assert "envelope mean radius 170 mm, predicted 300 mm (over 5 outputs" in text
    assert "envelope" not in "\n".join(summary_lines(s.totals(), s.summary()))
    assert LiveScore(fps=5.0).envelope() == {"envelope_radius_mm_mean": None,
                                              "envelope_radius_predicted_mm_mean": None, "envelope_outputs": 0}
