"""Metrics of thesis 4.4 on hand-built cases with known E, A, miss and false rates."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fivesix_tracking.joints import L_ELBOW, L_WRIST, N_JOINTS, R_ELBOW, R_WRIST
from fivesix_tracking.metrics import MetricsError, TrackingMetrics, accuracy_curve, evaluate


def sequence(t0=0.0, n=10, fps=5.0):
    """Frames 0-4 are before 1 s and wildly wrong (must be ignored). From frame 5 on:
    right elbow 5 cm off, right wrist 15 cm, left elbow 2 cm, left wrist missed on frames 5-6,
    falsely detected on 7 (not observed), 9 cm off on 8-9."""
    rng = np.random.default_rng(0)
    t = t0 + np.arange(n) / fps
    truth = rng.uniform(-1, 1, (n, N_JOINTS, 3))
    est = truth + 5.0  # the first second: far off
    present = np.ones((n, N_JOINTS), dtype=bool)
    observed = np.ones((n, N_JOINTS), dtype=bool)
    x = np.array([1.0, 0.0, 0.0])
    for k in range(5, n):
        est[k] = truth[k]
        est[k, R_ELBOW] += 0.05 * x
        est[k, R_WRIST] += 0.15 * x
        est[k, L_ELBOW] += 0.02 * x
        est[k, L_WRIST] += 0.09 * x
    present[5:7, L_WRIST] = False
    est[5:7, L_WRIST] = np.nan
    observed[7, L_WRIST] = False
    return dict(t=t, estimated=est, present=present, truth=truth, observed=observed)


def test_known_values():
    s = evaluate([sequence()])
    assert s["frames"] == 5 and s["n_pairs"] == 20 and s["n_both"] == 17
    assert s["mean_error_mm"] == pytest.approx((5 * 50 + 5 * 150 + 5 * 20 + 2 * 90) / 17)
    assert s["accuracy_10cm"] == pytest.approx(12 / 17)
    assert s["miss_rate"] == pytest.approx(2 / 20) and s["n_missed"] == 2
    assert s["false_rate"] == pytest.approx(1 / 20) and s["n_false"] == 1
    lw = s["per_joint"]["left_wrist"]
    assert (lw["frames"], lw["n_pairs"], lw["n_both"]) == (5, 5, 2)
    assert lw["miss_rate"] == pytest.approx(0.4) and lw["false_rate"] == pytest.approx(0.2)
    assert lw["mean_error_mm"] == pytest.approx(90) and lw["accuracy_10cm"] == 1.0
    rw = s["per_joint"]["right_wrist"]
    assert rw["accuracy_10cm"] == 0.0 and rw["mean_error_mm"] == pytest.approx(150)
    assert set(s["per_joint"]) == {"right_elbow", "right_wrist", "left_elbow", "left_wrist"}


def test_curve():
    c = evaluate([sequence()])["curve"]
    th = np.array(c["threshold_m"])
    assert len(th) == 31 and th[0] == 0 and th[-1] == pytest.approx(0.30)
    acc = dict(zip(np.round(th, 2), c["accuracy"]))
    assert acc[0.0] == 0.0
    assert acc[0.03] == pytest.approx(5 / 17)
    assert acc[0.06] == pytest.approx(10 / 17)
    assert acc[0.1] == pytest.approx(12 / 17)
    assert acc[0.16] == 1.0
    assert np.all(np.diff(c["accuracy"]) >= 0)


def test_skip_is_relative_to_each_sequence_start_and_groups():
    a = sequence(t0=0.0) | {"groups": {"action": 1, "subject": 1}}
    b = sequence(t0=1234.5) | {"groups": {"action": 2, "subject": 1}}
    b["estimated"] = b["estimated"].copy()
    b["estimated"][5:, R_WRIST] -= 0.12 * np.array([1.0, 0, 0])  # right wrist now 3 cm off
    s = evaluate([a, b])
    assert s["frames"] == 10 and s["n_pairs"] == 40
    assert set(s["per_action"]) == {"1", "2"} and set(s["per_subject"]) == {"1"}
    assert s["per_action"]["1"]["accuracy_10cm"] == pytest.approx(12 / 17)
    assert s["per_action"]["2"]["accuracy_10cm"] == pytest.approx(17 / 17)
    assert s["per_subject"]["1"]["n_pairs"] == 40
    assert s["accuracy_10cm"] == pytest.approx(29 / 34)
    json.dumps(s)  # JSON-able


def test_required_keys_and_empty():
    m = TrackingMetrics()
    s = m.summary()
    for k in ("frames", "accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate", "per_joint", "curve"):
        assert k in s
    assert s["frames"] == 0 and s["accuracy_10cm"] is None and s["miss_rate"] is None
    json.dumps(s)


def test_present_but_not_finite_counts_as_missed():
    s = sequence()
    s["present"][:] = True  # frames 5-6 left wrist "present" with NaN positions
    r = evaluate([s])
    assert r["n_missed"] == 2 and r["n_both"] == 17


def test_all_frames_when_skip_is_zero():
    s = sequence()
    r = evaluate([s], skip_s=0.0)
    assert r["frames"] == 10 and r["accuracy_10cm"] < 12 / 17


def test_accuracy_curve_strict_threshold():
    c = accuracy_curve(np.array([0.05, 0.1, 0.2]), thresholds=(0.1,))
    assert c["accuracy"] == [pytest.approx(1 / 3)]
    assert accuracy_curve(np.zeros(0), thresholds=(0.1,))["accuracy"] == [None]


def test_shape_errors_name_the_argument():
    s = sequence()
    with pytest.raises(MetricsError, match="observed"):
        TrackingMetrics().add(s["t"], s["estimated"], s["present"], s["truth"], s["observed"][:, :4])
    with pytest.raises(MetricsError, match="estimated"):
        TrackingMetrics().add(s["t"][:3], s["estimated"], s["present"], s["truth"], s["observed"])
