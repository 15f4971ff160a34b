"""Tracking metrics (thesis 4.4, DESIGN "Metrics"), ROS-free.

Scored: the four tracked joints (``joints.TRACKED_JOINTS``: both elbows and wrists) on frames
from ``skip_s`` (1 s) after each sequence's first frame. Every (frame, joint) pair falls in one
of four classes:

* *both*: estimated (tracker present) and observed (ground truth flag) -> a distance d;
* *missed*: observed, not estimated;
* *false*: estimated, not observed;
* *neither*.

Then, with ``n_pairs`` = all scored (frame, joint) pairs:

* ``mean_error_mm`` E: mean of d over the *both* pairs (thesis eq. 4.1-4.2, pooled over
  pairs: equal to the thesis's mean of per-frame means when all four joints are scored);
* ``accuracy@gamma`` A: share of the *both* pairs with d < gamma (eq. 4.3, strict);
* ``miss_rate`` = missed / n_pairs and ``false_rate`` = false / n_pairs: the share of scored
  joint-frames with that error (the thesis's "percentage of frames in which these two errors
  happen"); the counts are reported too (``n_missed``, ``n_observed``, ...) for other
  normalisations, e.g. missed / observed.

A rate whose denominator is zero is ``None`` (JSON ``null``). A joint observed and "estimated"
with a non-finite position counts as missed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .joints import JOINT_NAMES, N_JOINTS, TRACKED_JOINTS

HEADLINE_M = 0.10
CURVE_M: tuple[float, ...] = tuple(round(0.01 * k, 2) for k in range(31))  # 0 .. 30 cm


class MetricsError(ValueError):
    """Inconsistent shapes or values handed to the metrics; the message names the argument."""


@dataclass
class _Pairs:
    """Scored (frame, joint) pairs of one or many sequences, flattened."""

    joint: np.ndarray  # joint index (joints order)
    frame: np.ndarray  # global frame id (unique over sequences)
    est: np.ndarray  # bool
    obs: np.ndarray  # bool
    dist: np.ndarray  # m, NaN unless both
    groups: dict[str, np.ndarray] = field(default_factory=dict)  # key -> str label per pair


def _summary(p: _Pairs, mask: np.ndarray | None = None, curve: bool = False) -> dict:
    if mask is not None:
        p = _Pairs(p.joint[mask], p.frame[mask], p.est[mask], p.obs[mask], p.dist[mask])
    n = len(p.joint)
    both = p.est & p.obs
    d = p.dist[both]
    n_missed = int(np.sum(p.obs & ~p.est))
    n_false = int(np.sum(p.est & ~p.obs))

    def share(k: int, den: int) -> float | None:
        return float(k) / den if den else None

    out = {
        "frames": int(len(np.unique(p.frame))),
        "n_pairs": n,
        "n_both": int(both.sum()),
        "n_observed": int(p.obs.sum()),
        "n_estimated": int(p.est.sum()),
        "n_missed": n_missed,
        "n_false": n_false,
        "accuracy_10cm": share(int(np.sum(d < HEADLINE_M)), len(d)),
        "mean_error_mm": float(np.mean(d) * 1000.0) if len(d) else None,
        "miss_rate": share(n_missed, n),
        "false_rate": share(n_false, n),
    }
    if curve:
        out["curve"] = accuracy_curve(d)
    return out


def accuracy_curve(distances: np.ndarray, thresholds: Sequence[float] = CURVE_M) -> dict:
    """``{"threshold_m": [...], "accuracy": [...]}``: share of ``distances`` below each threshold
    (None for no distances)."""
    d = np.asarray(distances, dtype=float)
    acc = [float(np.mean(d < g)) if len(d) else None for g in thresholds]
    return {"threshold_m": [float(g) for g in thresholds], "accuracy": acc}


class TrackingMetrics:
    """Accumulates sequences, then :meth:`summary` gives the JSON-able dict.

    ``add`` one sequence at a time: per frame ``t`` (s), estimated joints (T, 9, 3) with
    ``present`` (T, 9), true joints (T, 9, 3) with ``observed`` (T, 9), and ``groups`` labels
    for the whole sequence (e.g. ``{"action": 2, "subject": 1}``) that become ``per_action``,
    ``per_subject`` in the summary.
    """

    def __init__(self, skip_s: float = 1.0, joints: Sequence[int] = TRACKED_JOINTS) -> None:
        if not skip_s >= 0:
            raise MetricsError(f"skip_s must be >= 0, got {skip_s}")
        self.skip_s = float(skip_s)
        self.joints = tuple(int(j) for j in joints)
        self._parts: list[_Pairs] = []
        self._group_keys: list[str] = []
        self._n_frames = 0

    def add(self, t: np.ndarray, estimated: np.ndarray, present: np.ndarray, truth: np.ndarray,
            observed: np.ndarray, groups: Mapping[str, Any] | None = None) -> None:
        """Add one sequence. Raises :class:`MetricsError` naming a badly shaped argument."""
        t = np.asarray(t, dtype=float).reshape(-1)
        T = len(t)
        est = _arr("estimated", estimated, (T, N_JOINTS, 3), float)
        pres = _arr("present", present, (T, N_JOINTS), bool)
        tru = _arr("truth", truth, (T, N_JOINTS, 3), float)
        obs = _arr("observed", observed, (T, N_JOINTS), bool)
        groups = dict(groups or {})
        if T == 0:
            return
        keep = np.nonzero(t - t[0] >= self.skip_s - 1e-9)[0]
        js = np.array(self.joints)
        fr = np.repeat(keep, len(js)) + self._n_frames
        jj = np.tile(js, len(keep))
        e = est[keep][:, js].reshape(-1, 3)
        r = tru[keep][:, js].reshape(-1, 3)
        ok_obs = obs[keep][:, js].reshape(-1) & np.all(np.isfinite(r), axis=1)
        ok_est = pres[keep][:, js].reshape(-1) & np.all(np.isfinite(e), axis=1)
        dist = np.where(ok_est & ok_obs, np.linalg.norm(np.nan_to_num(e - r), axis=1), np.nan)
        g = {}
        for k, v in groups.items():
            if k not in self._group_keys:
                self._group_keys.append(str(k))
            g[str(k)] = np.full(len(jj), str(v), dtype=object)
        self._parts.append(_Pairs(jj, fr, ok_est, ok_obs, dist, g))
        self._n_frames += T

    def _pairs(self) -> _Pairs:
        if not self._parts:
            return _Pairs(*(np.zeros(0, dtype=x) for x in (int, int, bool, bool, float)))
        cat = lambda name: np.concatenate([getattr(p, name) for p in self._parts])  # noqa: E731
        groups = {k: np.concatenate([p.groups.get(k, np.full(len(p.joint), None, dtype=object)) for p in self._parts])
                  for k in self._group_keys}
        return _Pairs(cat("joint"), cat("frame"), cat("est"), cat("obs"), cat("dist"), groups)

    def summary(self) -> dict:
        """The JSON-able result: ``frames``, ``accuracy_10cm``, ``mean_error_mm``, ``miss_rate``,
        ``false_rate`` (and the counts), ``per_joint`` {name: same keys}, ``per_<group>``
        {label: same keys} for every group key given to :meth:`add`, and ``curve``
        (accuracy vs threshold, 0-30 cm)."""
        p = self._pairs()
        out = _summary(p, curve=True)
        out["per_joint"] = {JOINT_NAMES[j]: _summary(p, p.joint == j) for j in self.joints}
        for key in self._group_keys:
            labels = p.groups[key]
            present_labels = sorted({x for x in labels if x is not None}, key=_natural)
            out[f"per_{key}"] = {lab: _summary(p, labels == lab) for lab in present_labels}
        return out


def _natural(s: str) -> tuple:
    try:
        return (0, float(s), s)
    except ValueError:
        return (1, 0.0, s)


def _arr(name: str, x: Any, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    a = np.asarray(x, dtype=dtype)
    if a.shape != shape:
        raise MetricsError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def evaluate(sequences: Iterable[Mapping[str, Any]], skip_s: float = 1.0) -> dict:
    """Score many sequences at once: each a mapping with ``t``, ``estimated``, ``present``,
    ``truth``, ``observed`` and optionally ``groups`` (see :meth:`TrackingMetrics.add`)."""
    m = TrackingMetrics(skip_s)
    for s in sequences:
        m.add(s["t"], s["estimated"], s["present"], s["truth"], s["observed"], s.get("groups"))
    return m.summary()
