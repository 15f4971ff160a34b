"""Scoring the tracker against the ground truth while the graph runs (``fivesix demo``), ROS-free.

The monitor node (:mod:`fivesix_tracking.nodes.monitor`) hands every message it hears to a
:class:`LiveScore` with the time it received it; everything else is here:

* **matching by stamp**, as :func:`fivesix_tracking.evaluation.track_sequence` does offline: a
  ground-truth frame (``/groundtruth/joints`` and ``/groundtruth/observed``, same stamp) takes
  the tracker output (``/fivesix/joints``) whose stamp is nearest, within half a frame period; a
  frame with none is scored as not estimated. Outputs arrive in stamp order, so a frame is
  *decided* once an output stamped after it by more than the tolerance arrived, or, when the
  graph dropped it, ``settle_s`` after the frame itself arrived;
* **the scores so far** with :mod:`fivesix_tracking.metrics` (DESIGN "Metrics": both elbows and
  wrists, frames from ``skip_s`` = 1 s after the start): accuracy@10cm, mean error, miss and
  false rates. The start is when the graph is up: the receipt of the tracker's first output (on
  the stamp clock; as offline, where ground-truth frames before the tracker's start frame are not
  scored, and so the backlog of a graph still loading its kernels is not), frames the graph
  drops after it count as not estimated. A missing joint is a NaN in the output (the tracker's
  contract);
* **rate and latency windows**: outputs received in the last ``window_s`` (their count per
  second, the median of receipt time - input stamp), and over the whole run from ``skip_s`` on
  (mean rate, latency p50 / p99).

All times are integer nanoseconds on one clock (the stamps of a live graph are on this machine's
clock, so receipt - stamp is the latency from the cameras' capture to the tracker's publish plus
the transport to the monitor).
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .joints import N_JOINTS, TRACKED_JOINTS
from .metrics import TrackingMetrics

NS = 1_000_000_000


@dataclass
class _Truth:
    stamp_ns: int
    recv_ns: int
    joints: np.ndarray | None = None  # (9, 3)
    observed: np.ndarray | None = None  # (9,) bool


@dataclass
class _Scored:
    """One decided ground-truth frame."""

    stamp_ns: int
    truth: np.ndarray  # (9, 3)
    observed: np.ndarray  # (9,) bool
    estimate: np.ndarray  # (9, 3), NaN where missing (all NaN: no output matched)
    matched: bool


@dataclass
class Window:
    """Outputs received in the last window: rate (Hz) and latency median (ms, None if none)."""

    rate_hz: float
    latency_p50_ms: float | None
    n: int


@dataclass
class LiveScore:
    """See the module docstring.

    Args:
        fps: the source's frame rate (the matching tolerance is half its period).
        skip_s: frames scored from this long after the first ground-truth frame (DESIGN: 1 s).
        window_s: the window of the live rate and latency.
        settle_s: a ground-truth frame with no later output is decided this long after it
            arrived (the graph dropped it, or the tracker stopped).
        joints: the scored joints (default: both elbows and wrists).
    """

    fps: float
    skip_s: float = 1.0
    window_s: float = 1.0
    settle_s: float = 2.0
    joints: Sequence[int] = TRACKED_JOINTS
    # state
    _pending: dict[int, _Truth] = field(default_factory=dict, init=False, repr=False)
    _scored: list[_Scored] = field(default_factory=list, init=False, repr=False)
    _est_stamps: list[int] = field(default_factory=list, init=False, repr=False)
    _est_joints: list[np.ndarray] = field(default_factory=list, init=False, repr=False)
    _recent: deque = field(default_factory=deque, init=False, repr=False)  # (recv_ns, latency_ms)
    _latency_ms: list[float] = field(default_factory=list, init=False, repr=False)  # from skip_s on
    _recv_ns: list[int] = field(default_factory=list, init=False, repr=False)  # from skip_s on
    _summary: dict | None = field(default=None, init=False, repr=False)
    _envelope: dict[int, tuple[float, float]] = field(default_factory=dict, init=False, repr=False)
    t0_ns: int | None = field(default=None, init=False)  # the first ground-truth frame's stamp
    start_ns: int | None = field(default=None, init=False)  # the first output's receipt: the start
    first_truth_recv_ns: int | None = field(default=None, init=False)
    newest_truth_ns: int | None = field(default=None, init=False)
    n_truth: int = field(default=0, init=False)
    n_outputs: int = field(default=0, init=False)
    truth_closed: bool = field(default=False, init=False)
    dropped_incomplete: int = field(default=0, init=False)  # frames without joints or flags
    dropped_tail: int = field(default=0, init=False)  # frames still undecided at the end

    def __post_init__(self) -> None:
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}")
        self.tol_ns = int(round(0.5 * NS / self.fps))

    # ------------------------------------------------------------------ input
    def _truth(self, stamp_ns: int, recv_ns: int) -> _Truth | None:
        if self.truth_closed:
            return None
        t = self._pending.get(stamp_ns)
        if t is None:
            if self._scored and stamp_ns <= self._scored[-1].stamp_ns:
                return None  # a frame already decided (a late duplicate)
            t = self._pending[stamp_ns] = _Truth(stamp_ns, recv_ns)
        return t

    def add_truth(self, stamp_ns: int, joints: np.ndarray, recv_ns: int) -> None:
        """A ``/groundtruth/joints`` frame: (9, 3) true joint centres."""
        j = np.asarray(joints, dtype=float).reshape(N_JOINTS, 3)
        t = self._truth(int(stamp_ns), int(recv_ns))
        if t is None or t.joints is not None:
            return
        t.joints = j
        self.n_truth += 1
        if self.t0_ns is None or stamp_ns < self.t0_ns:
            self.t0_ns = int(stamp_ns)
        if self.first_truth_recv_ns is None:
            self.first_truth_recv_ns = int(recv_ns)
        if self.newest_truth_ns is None or stamp_ns > self.newest_truth_ns:
            self.newest_truth_ns = int(stamp_ns)

    def add_observed(self, stamp_ns: int, observed: Sequence[bool], recv_ns: int) -> None:
        """A ``/groundtruth/observed`` frame: (9,) flags (the joint's limb was seen)."""
        t = self._truth(int(stamp_ns), int(recv_ns))
        if t is not None and t.observed is None:
            t.observed = np.asarray(observed, dtype=bool).reshape(N_JOINTS)

    def add_estimate(self, stamp_ns: int, joints: np.ndarray, recv_ns: int) -> None:
        """A ``/fivesix/joints`` output: (9, 3), NaN rows for missing joints; ``stamp_ns`` is its
        input's stamp, ``recv_ns`` when it was received."""
        stamp_ns, recv_ns = int(stamp_ns), int(recv_ns)
        j = np.asarray(joints, dtype=float).reshape(N_JOINTS, 3)
        k = bisect.bisect_left(self._est_stamps, stamp_ns)
        if k < len(self._est_stamps) and self._est_stamps[k] == stamp_ns:
            self._est_joints[k] = j  # the same input again (e.g. person-lost repeated): newest wins
        else:
            self._est_stamps.insert(k, stamp_ns)
            self._est_joints.insert(k, j)
        self.n_outputs += 1
        if self.start_ns is None:
            self.start_ns = recv_ns
        latency = (recv_ns - stamp_ns) / 1e6
        self._recent.append((recv_ns, latency))
        if stamp_ns >= self.scored_from_ns:
            self._latency_ms.append(latency)
            self._recv_ns.append(recv_ns)

    def add_envelope(self, stamp_ns: int, radius_m: Any, radius_predicted_m: Any = None) -> None:
        """The tracker's published envelope for the output of input stamp ``stamp_ns``
        (``/fivesix/status``: ``envelope_radius_m``, ``envelope_radius_predicted_m``, the mean
        capsule radius of the current and the predicted envelope, latency growth included). A
        value that is not a finite number is ignored (the tracker's status is JSON: anything may come)."""
        def num(x: Any) -> float:
            try:
                v = float(x)
            except (TypeError, ValueError):
                return float("nan")
            return v if np.isfinite(v) else float("nan")

        cur = num(radius_m)
        if np.isfinite(cur):
            self._envelope[int(stamp_ns)] = (cur, num(radius_predicted_m))

    def envelope(self) -> dict[str, Any]:
        """Over the outputs stamped from ``skip_s`` after the start on: ``envelope_radius_mm_mean``
        and ``envelope_radius_predicted_mm_mean`` (mean over outputs of the envelope's mean capsule
        radius; None without any), ``envelope_outputs`` (outputs with a radius)."""
        start = self.scored_from_ns
        rows = [v for s, v in self._envelope.items() if start is not None and s >= start]
        cur = np.array([r[0] for r in rows])
        pre = np.array([r[1] for r in rows if np.isfinite(r[1])])
        return {"envelope_radius_mm_mean": round(1000.0 * float(cur.mean()), 1) if len(cur) else None,
                "envelope_radius_predicted_mm_mean": round(1000.0 * float(pre.mean()), 1) if len(pre) else None,
                "envelope_outputs": len(cur)}

    def close_truth(self) -> None:
        """No more ground-truth frames are taken (the run's end: the graph may still be busy
        with the last ones)."""
        self.truth_closed = True

    def unanswered(self) -> int:
        """Ground-truth frames not decided yet and stamped after the newest output (+ the
        tolerance): what the graph still works on."""
        newest = self._est_stamps[-1] if self._est_stamps else None
        return sum(1 for s in self._pending if newest is None or s > newest + self.tol_ns)

    # ------------------------------------------------------------------ matching
    def nearest_estimate(self, stamp_ns: int) -> np.ndarray | None:
        """The output whose stamp is nearest ``stamp_ns``, within the tolerance, else None."""
        s = self._est_stamps
        if not s:
            return None
        k = bisect.bisect_left(s, stamp_ns)
        best = None
        for i in (k - 1, k):
            if 0 <= i < len(s) and abs(s[i] - stamp_ns) <= self.tol_ns:
                if best is None or abs(s[i] - stamp_ns) < abs(s[best] - stamp_ns):
                    best = i
        return None if best is None else self._est_joints[best]

    def truth_near(self, stamp_ns: int) -> np.ndarray | None:
        """The ground-truth joints nearest ``stamp_ns`` within the tolerance (decided or not)."""
        best, d = None, self.tol_ns + 1
        for s in self._scored[-50:]:
            if abs(s.stamp_ns - stamp_ns) < d:
                best, d = s.truth, abs(s.stamp_ns - stamp_ns)
        for t in self._pending.values():
            if t.joints is not None and abs(t.stamp_ns - stamp_ns) < d:
                best, d = t.joints, abs(t.stamp_ns - stamp_ns)
        return best

    def settle(self, now_ns: int, final: bool = False) -> int:
        """Decide the ground-truth frames whose match is known (module docstring); returns how
        many were decided. With ``final``, every frame up to the newest output (within the
        tolerance) is decided and later ones are dropped (``dropped_tail``: the run ended
        before the graph could answer them)."""
        newest = self._est_stamps[-1] if self._est_stamps else None
        decided = 0
        for stamp in sorted(self._pending):
            t = self._pending[stamp]
            after = newest is not None and newest > stamp + self.tol_ns
            if not (after or now_ns - t.recv_ns > self.settle_s * NS):
                if not final:
                    break  # in stamp order: later frames are not decided either
                if newest is None or stamp > newest + self.tol_ns:
                    self.dropped_tail += 1
                    del self._pending[stamp]
                    continue
            del self._pending[stamp]
            if t.joints is None or t.observed is None:
                self.dropped_incomplete += 1
                continue
            est = self.nearest_estimate(stamp)
            self._scored.append(_Scored(stamp, t.joints, t.observed,
                                        est if est is not None else np.full((N_JOINTS, 3), np.nan), est is not None))
            decided += 1
        if decided:
            self._summary = None
        return decided

    # ------------------------------------------------------------------ results
    @property
    def scored_from_ns(self) -> int | None:
        """Frames and outputs stamped from here on are scored: ``skip_s`` after the start."""
        return None if self.start_ns is None else self.start_ns + int(round(self.skip_s * NS)) - 1

    def _in_scope(self) -> list[_Scored]:
        start = self.scored_from_ns
        return [] if start is None else [s for s in self._scored if s.stamp_ns >= start]

    def summary(self) -> dict:
        """The metrics of the decided frames from ``skip_s`` after the start (:meth:`TrackingMetrics.summary`
        keys: ``frames``, ``accuracy_10cm``, ``mean_error_mm``, ``miss_rate``, ``false_rate``,
        ``per_joint``, ...) plus ``frames_without_output`` (frames no output matched)."""
        if self._summary is not None:
            return self._summary
        rows = self._in_scope()
        m = TrackingMetrics(skip_s=0.0, joints=self.joints)
        if rows:
            t = np.array([(s.stamp_ns - rows[0].stamp_ns) / NS for s in rows])
            est = np.stack([s.estimate for s in rows])
            m.add(t, est, np.all(np.isfinite(est), axis=2), np.stack([s.truth for s in rows]),
                  np.stack([s.observed for s in rows]))
        out = m.summary()
        out["frames_without_output"] = sum(1 for s in rows if not s.matched)
        self._summary = out
        return out

    def window(self, now_ns: int) -> Window:
        """Outputs received in ``(now - window_s, now]``."""
        lo = now_ns - int(round(self.window_s * NS))
        while self._recent and self._recent[0][0] <= lo:
            self._recent.popleft()
        lat = [x for r, x in self._recent if r <= now_ns]
        return Window(len(lat) / self.window_s, float(np.median(lat)) if lat else None, len(lat))

    def totals(self) -> dict[str, Any]:
        """Over the outputs stamped from ``skip_s`` after the start on: ``outputs``,
        ``latency_p50_ms``, ``latency_p99_ms``, ``rate_hz`` (the mean output rate: outputs stamped
        from then to the newest decided ground-truth frame, over that stamp span plus one period); and
        ``outputs_all`` (every output heard), ``truth_frames`` (every ground-truth frame heard),
        ``truth_hz`` (the source's mean rate)."""
        lat = np.array(self._latency_ms)
        rate = truth_hz = None
        start = self.scored_from_ns
        decided = max([s.stamp_ns for s in self._scored[-1:]] + list(self._pending), default=None)
        if start is not None and decided is not None and decided >= start:
            n = sum(1 for s in self._est_stamps if start <= s <= decided + self.tol_ns)
            rate = n / ((decided - start - 1) / NS + 1.0 / self.fps)
        if self.t0_ns is not None:
            newest = self.newest_truth_ns
            if newest is not None and newest > self.t0_ns:
                truth_hz = (self.n_truth - 1) / ((newest - self.t0_ns) / NS)
        return {
            "outputs": len(lat),
            "rate_hz": rate,
            "truth_hz": truth_hz,
            "latency_p50_ms": float(np.percentile(lat, 50)) if len(lat) else None,
            "latency_p99_ms": float(np.percentile(lat, 99)) if len(lat) else None,
            "outputs_all": self.n_outputs,
            "truth_frames": self.n_truth,
        }


# ------------------------------------------------------------------------------ text
def _f(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def cameras_text(cameras: Sequence[str] | None) -> str:
    """``['kinect2_1', 'kinect2_3']`` -> ``'2 (1,3)'``; None -> ``'-'``."""
    if cameras is None:
        return "-"
    short = [c.rsplit("_", 1)[-1] if c.startswith("kinect2_") else c for c in cameras]
    return f"{len(cameras)} ({','.join(short)})"


def live_line(elapsed_s: float, w: Window, summary: dict, cameras: Sequence[str] | None) -> str:
    """One line of the demo's live output."""
    return (f"{elapsed_s:5.1f} s  {w.rate_hz:4.1f} Hz  latency p50 {_f(w.latency_p50_ms, '4.0f')} ms  "
            f"A@10cm {_f(summary.get('accuracy_10cm'), '.3f')}  E {_f(summary.get('mean_error_mm'), '4.0f')} mm  "
            f"missed {_f(summary.get('miss_rate'), '.3f')}  frames {summary.get('frames', 0):3d}  "
            f"cameras {cameras_text(cameras)}")


def summary_lines(totals: dict, summary: dict, *, seconds: float | None = None, fps: float | None = None,
                  envelope: dict | None = None) -> list[str]:
    """The demo's closing summary (``envelope``: :meth:`LiveScore.envelope`, a line of its own)."""
    head = f"{seconds:.1f} s from the first tracker output; " if seconds is not None else ""
    rate = ""
    if totals.get("truth_hz") is not None:
        rate = f" at {totals['truth_hz']:.1f} Hz" + (f" (of {fps:g})" if fps else "")
    return [
        f"{head}the source published {totals['truth_frames']} frames{rate}, "
        f"the tracker {totals['outputs_all']} outputs",
        f"  scored (elbows and wrists, from 1 s after the first output): {summary.get('frames', 0)} frames, "
        f"{summary.get('frames_without_output', 0)} without an output",
        f"  output rate {_f(totals['rate_hz'], '.2f')} Hz mean, latency p50 {_f(totals['latency_p50_ms'], '.0f')} ms, "
        f"p99 {_f(totals['latency_p99_ms'], '.0f')} ms (input stamp -> received here)",
        f"  accuracy@10cm {_f(summary.get('accuracy_10cm'), '.3f')}, "
        f"mean error {_f(summary.get('mean_error_mm'), '.1f')} mm, missed {_f(summary.get('miss_rate'), '.3f')}, false {_f(summary.get('false_rate'), '.3f')}",
    ] + ([f"  envelope mean radius {_f(envelope.get('envelope_radius_mm_mean'), '.0f')} mm, predicted "
          f"{_f(envelope.get('envelope_radius_predicted_mm_mean'), '.0f')} mm (over {envelope.get('envelope_outputs', 0)} "
          "outputs; the arm capsules the robot avoids, latency growth included)"] if envelope else [])
