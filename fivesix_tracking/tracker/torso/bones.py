"""Bone lengths and limb radius measured from the cloud during the first seconds.

Per arm and frame (:func:`measure_arm`), the upper arm's axis through the shoulder and the run
of arm points along it; a bent elbow (the start pose of every 5six action, most moves) ends the
run one arm radius past the elbow; the forearm runs from the elbow to the far end of its points
less the hand; the radius is the upper arm's points' median distance from its axis. Medians over
frames and both arms, frozen once converged (:class:`BoneLengthEstimator`)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .state import (
    ARM_RADIUS_PRIOR, CHEST_FRACTION, ELBOW_RADII, FOREARM_FRACTION, HAND_FRACTION, HAND_TIP_UNSEEN, HIP_FRACTION,
    UPPER_ARM_FRACTION, TorsoState, _quantile)


@dataclass(frozen=True)
class ArmMeasurement:
    """One arm in one frame, in the torso frame (x forward, y left, z up, origin the chest).

    ``point``/``direction``: the upper arm's axis (a line fitted to its points next to the
    shoulder); ``elbow`` where the forearm's axis meets it (None unless the elbow is bent);
    ``forearm`` elbow to the far end of the forearm's points less the hand (NaN without an
    elbow); ``reach`` shoulder to the far end of a straight arm less the hand (NaN when bent);
    ``radius`` the upper arm's points' median distance from its axis; ``bend`` the angle
    between the two axes (rad, NaN without a forearm axis)."""

    side: str
    point: np.ndarray
    direction: np.ndarray
    elbow: np.ndarray | None
    forearm: float
    reach: float
    radius: float
    bend: float


def _pca_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centroid, unit principal direction and the spread ratio sqrt(l2 / l1) of points (M, 3)."""
    m = pts.mean(axis=0)
    d = pts - m
    ev, V = np.linalg.eigh(d.T @ d)
    return m, V[:, 2], float(math.sqrt(max(ev[1], 0.0) / max(ev[2], 1e-12)))


def _closest_points(p1, d1, p2, d2) -> tuple[np.ndarray, np.ndarray] | None:
    """The closest points of two lines (point, unit direction), or None when parallel."""
    w = p1 - p2
    b = float(d1 @ d2)
    den = 1.0 - b * b
    if den < 1e-6:
        return None
    d, e = float(d1 @ w), float(d2 @ w)
    s = (b * e - d) / den
    t = (e - b * d) / den
    return p1 + s * d1, p2 + t * d2


def torso_local(points: np.ndarray, torso: TorsoState) -> np.ndarray:
    """Workcell points (M, 3) -> the torso frame (x forward, y left, z up, origin the chest)."""
    return (np.asarray(points, dtype=np.float64) - torso.chest) @ torso.rotation().T


def _not_torso(L: np.ndarray, torso: TorsoState, sh_up: float) -> np.ndarray:
    """Bool (M,): torso-frame points that are neither torso, neck, head nor legs (the arms)."""
    hw = torso.half_width if np.isfinite(torso.half_width) else 0.16
    hd = torso.half_depth if np.isfinite(torso.half_depth) else 0.12
    x, y, z = L[:, 0], L[:, 1], L[:, 2]
    trunk = ((x / (hd + 0.035)) ** 2 + (y / (hw + 0.035)) ** 2 < 1.0) & (z < sh_up + 0.02)
    neck = (x * x + y * y < 0.13 ** 2) & (z >= sh_up - 0.02)
    girdle = (np.abs(y) < 0.5 * torso.shoulder_width - 0.02) & (np.abs(x) < 0.10) & (np.abs(z - sh_up) < 0.09)
    legs = z < _hips_local(torso)
    return ~(trunk | neck | girdle | legs)


def _hips_local(torso: TorsoState) -> float:
    """Torso-frame height below which points are taken for the legs (a little above the hips)."""
    H = torso.height if np.isfinite(torso.height) else 1.75
    return (HIP_FRACTION - CHEST_FRACTION) * H + 0.03


def _run_end(t: np.ndarray, cell: float = 0.01, gap: int = 6) -> float:
    """Where a run of positions ``t`` (along a limb's axis, from the shoulder) ends: the last
    occupied ``cell`` before the first ``gap`` empty cells past 0.1 m (the cloud has small holes;
    the space past a bent elbow is a big one)."""
    n = int(1.0 / cell)
    idx = np.nonzero(np.bincount(np.clip((t / cell).astype(np.int64), 0, n - 1), minlength=n))[0]
    if len(idx) == 0:
        return 0.0
    jumps = np.nonzero((np.diff(idx) > gap) & (idx[:-1] >= int(0.1 / cell)))[0]
    last = idx[jumps[0]] if len(jumps) else idx[-1]
    return float((last + 1) * cell)


def measure_arm(A: np.ndarray, S: np.ndarray, other_S: np.ndarray, side: str, hand: float,
                z_floor: float = -np.inf) -> ArmMeasurement | None:
    """Measure one arm from the torso-frame points ``A`` (M, 3) that are not torso (see
    :func:`_not_torso`), ``S`` this shoulder and ``other_S`` the other (torso frame), ``hand``
    the hand's length (m), ``z_floor`` the torso-frame height the points were cut at (the legs;
    a run that ends there is not a straight arm's reach). None when the upper arm's axis is not
    clear in this frame.

    The upper arm's axis: the densest bundle of directions from the shoulder to the arm's points
    7-24 cm from it, then twice the line through the shoulder that best fits the run of
    points along it, short of the elbow (the run's end, ``t_end``, is the far side of a bent
    elbow). The forearm's axis: a line through the arm's points more
    than 12 cm off the upper arm's axis and within 30 cm of the run's end. A bend of 65-140
    degrees puts the elbow one arm radius short of the run's end; 40-65 degrees, where the axes
    meet. A straight arm's run ends at the finger tips (``reach``)."""
    d_s = np.sqrt(np.sum((A - S) ** 2, axis=1))
    d_o = np.sqrt(np.sum((A - other_S) ** 2, axis=1))
    keep = (d_s < d_o + 0.05) & (d_s < 0.95)
    L, d_s = A[keep], d_s[keep]
    shell = (d_s > 0.07) & (d_s < 0.24)
    if shell.sum() < 25:
        return None
    # the upper arm's direction: the densest bundle of directions from the shoulder (the
    # torso's flanks just below the shoulder lie in the shell too)
    dirs = L[shell] - S
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    d = dirs.mean(axis=0)
    for cos_max in (0.7, 0.8, 0.9, 0.9):
        n = np.linalg.norm(d)
        if n < 1e-9:
            return None
        d = d / n
        sel = dirs @ d > cos_max
        if sel.sum() < 15:
            return None
        d = dirs[sel].mean(axis=0)
    d = d / np.linalg.norm(d)
    m = S + 0.15 * d
    v = L - S
    for _ in range(2):
        t = v @ d
        radial = np.sqrt(np.maximum(np.sum(v * v, axis=1) - t * t, 0.0))
        # how far along the line the arm runs: the contiguous run of points on its axis
        near = (radial < 0.08) & (t > 0.03) & (t < 0.9)
        if near.sum() < 25:
            return None
        t_end = _run_end(t[near])
        if t_end < 0.14:
            return None
        # short of the elbow: a bent forearm's near side starts two radii before the run's end
        fit = near & (t > 0.06) & (t < max(t_end - 0.11, 0.12))
        if fit.sum() < 20:
            return None
        # the axis through the shoulder (a short upper arm's points alone fix no direction)
        w = v[fit]
        ev, V = np.linalg.eigh(w.T @ w)
        d2 = V[:, 2]
        if float(d2 @ d) < 0:
            d2 = -d2
        m, d = S + float(np.median(w @ d2)) * d2, d2
    t = v @ d
    radial = np.sqrt(np.maximum(np.sum(v * v, axis=1) - t * t, 0.0))
    w = L[fit] - m
    radius = float(np.median(np.sqrt(np.maximum(np.sum(w * w, axis=1) - (w @ d) ** 2, 0.0))))
    # the forearm: the arm's points around the end of the run that leave the upper arm's axis
    e0 = S + t_end * d
    d_e0 = np.sum((L - e0) ** 2, axis=1)
    off_axis = radial > 0.12
    around = off_axis & (d_e0 < 0.30 ** 2)
    elbow, fore, bend, reach = None, float("nan"), float("nan"), float("nan")
    if around.sum() >= 25:
        mf, df, spread_f = _pca_line(L[around])
        if float(df @ (mf - e0)) < 0:
            df = -df
        bend = math.acos(float(np.clip(df @ d, -1.0, 1.0)))
        if spread_f < 0.7 and math.radians(65.0) <= bend <= math.radians(140.0):
            # the visible surface's radius is short of the elbow's (seen from one side, sleeved)
            elbow = S + (t_end - ELBOW_RADII * radius) * d
        elif spread_f < 0.7 and math.radians(40.0) <= bend:
            cp = _closest_points(m, d, mf, df)
            if cp is not None and np.linalg.norm(cp[0] - cp[1]) < 0.06:
                e = 0.5 * (cp[0] + cp[1])
                if abs(float((e - S) @ d) - t_end) < 0.10:
                    elbow = S + float((e - S) @ d) * d
        if elbow is not None:
            far = (radial > 0.08) & (d_e0 < 0.75 ** 2)
            w = L[far] - mf
            s_f = w @ df
            r_f = np.sqrt(np.maximum(np.sum(w * w, axis=1) - s_f * s_f, 0.0))
            s_f = (L[far][r_f < 0.09] - elbow) @ df
            s_f = s_f[s_f > 0.0]
            if len(s_f) >= 20:
                fore = _quantile(s_f, 0.98) + HAND_TIP_UNSEEN - hand
    elif around.sum() < 10 and e0[2] > z_floor + 0.08:
        reach = t_end - hand  # a straight arm: the run goes on to the finger tips
    return ArmMeasurement(side, m, d, elbow, fore, reach, radius, bend)


class BoneLengthEstimator:
    """Upper arm and forearm lengths and the limb radius, measured online from the cloud during
    the first seconds, then frozen.

    Per frame and arm (:func:`measure_arm`): the upper arm's axis from the arm's points next to
    the shoulder; where the elbow is bent 40-140 degrees (the 5six start pose, the stacked
    forearms, most moves) the elbow on it, and the forearm's far end. Over frames, pooled over
    both arms (one body, one length each):

    * ``upper_arm`` = median distance of the elbows (kept in the torso frame) from the current
      shoulders (so a shoulder width that settles later still counts);
    * ``forearm`` = median elbow to the forearm's far end, less the hand (0.108 H); where no
      bent elbow was seen, a straight arm's reach less the upper arm;
    * ``arm_radius`` = median distance of the upper arm's points from its axis (the surface
      seen: a little less than the sleeve's radius where the cameras see one side).

    Frames are used while the torso is confident and not walking (``max_speed``); an elbow is
    kept if it makes an upper arm of 0.10-0.27 H. Frozen once the torso's dimensions are
    (``TorsoState.dims_frozen``) and at least ``min_elbows`` elbows agree within
    ``max_spread`` (MAD), or ``max_s`` after the first frame whatever was measured (the
    height's ratios for the rest). One arm's elbows are enough.
    """

    def __init__(self, min_elbows: int = 6, max_spread: float = 0.015, max_s: float = 6.0, window: int = 60,
                 max_speed: float = 0.3, min_confidence: float = 0.5, max_points: int = 4000,
                 min_interval_s: float = 0.09) -> None:
        self.min_elbows = int(min_elbows)
        self.max_spread = float(max_spread)
        self.max_s = float(max_s)
        self.window = int(window)
        self.max_speed = float(max_speed)
        self.min_confidence = float(min_confidence)
        self.max_points = int(max_points)
        self.min_interval_s = float(min_interval_s)  # measure at most ~10 times a second
        self.reset()

    def reset(self) -> None:
        """Forget every measurement (not frozen any more)."""
        self._elbows: dict[str, deque] = {"right": deque(maxlen=self.window), "left": deque(maxlen=self.window)}
        self._fore: deque = deque(maxlen=self.window)
        self._reach: deque = deque(maxlen=self.window)
        self._radius: deque = deque(maxlen=self.window)
        self._t0: int | None = None
        self._height = float("nan")
        self._shoulders: dict[str, np.ndarray] = {}
        self.frozen = False
        self._frozen_value: dict | None = None
        self._cache: dict | None = None
        self._last_ns: int | None = None
        self.last: dict[str, ArmMeasurement | None] = {"right": None, "left": None}

    def update(self, cloud: np.ndarray, torso: TorsoState, stamp_ns: int | None = None) -> dict:
        """Measure both arms in ``cloud`` (N, 3, the person's points, workcell frame) around the
        torso ``torso``; returns :meth:`estimate`. Nothing changes once frozen."""
        if self.frozen:
            return self.estimate()
        if stamp_ns is not None and self._t0 is None:
            self._t0 = int(stamp_ns)
        H = float(torso.height)
        if np.isfinite(H):
            self._height = H
        sh = {s: torso_local(torso.shoulder(s)[None], torso)[0] for s in ("right", "left")}
        self._shoulders = sh
        self._cache = None
        self.last = {"right": None, "left": None}
        speed = float(np.linalg.norm(torso.velocity[:2])) if torso.velocity is not None else 0.0
        due = stamp_ns is None or self._last_ns is None or (stamp_ns - self._last_ns) * 1e-9 >= self.min_interval_s
        if due and torso.confidence >= self.min_confidence and speed <= self.max_speed:
            self._last_ns = stamp_ns
            P = np.asarray(cloud)
            if len(P) > self.max_points:  # an even subsample: plenty of points on each limb still
                P = P[:: int(math.ceil(len(P) / self.max_points))]
            L = torso_local(P, torso)
            sh_up = float(0.5 * (sh["right"][2] + sh["left"][2]))
            A = L[_not_torso(L, torso, sh_up)]
            hand = HAND_FRACTION * (H if np.isfinite(H) else 1.75)
            lo, hi = 0.10 * H, 0.27 * H
            for s, o in (("right", "left"), ("left", "right")):
                m = measure_arm(A, sh[s], sh[o], s, hand, _hips_local(torso))
                self.last[s] = m
                if m is None:
                    continue
                if np.isfinite(m.radius):
                    self._radius.append(m.radius)
                if m.elbow is not None and lo <= float(np.linalg.norm(m.elbow - sh[s])) <= hi:
                    self._elbows[s].append(m.elbow)
                    if np.isfinite(m.forearm):
                        self._fore.append(m.forearm)
                if np.isfinite(m.reach):
                    self._reach.append(m.reach)
            self._cache = None
        est = self.estimate()
        timeout = stamp_ns is not None and self._t0 is not None and (stamp_ns - self._t0) * 1e-9 >= self.max_s
        if timeout or (torso.dims_frozen and est["n_elbows"] >= self.min_elbows
                       and est["upper_arm_spread"] <= self.max_spread and len(self._radius) >= 4):
            self._frozen_value = est
            self.frozen = True
            est = self.estimate()
        return est

    def estimate(self) -> dict:
        """``upper_arm``, ``forearm``, ``arm_radius`` (m), ``upper_arm_spread`` (MAD of the
        upper arm's samples; inf with fewer than 3), ``n_elbows``, ``frozen`` and ``measured``
        (which of the three were measured; the others are the height's ratios)."""
        if self._frozen_value is not None:
            v = dict(self._frozen_value)
            v["frozen"] = True
            return v
        if self._cache is None:
            self._cache = self._estimate()
        return dict(self._cache)

    def _estimate(self) -> dict:
        H = self._height if np.isfinite(self._height) else 1.75
        ua_s = []
        for s in ("right", "left"):
            S = self._shoulders.get(s)
            if S is not None:
                ua_s += [float(np.linalg.norm(e - S)) for e in self._elbows[s]]
        measured = {"upper_arm": bool(ua_s), "forearm": False, "arm_radius": len(self._radius) >= 4}
        ua, spread = UPPER_ARM_FRACTION * H, float("inf")
        if ua_s:
            ua = float(np.median(ua_s))
            if len(ua_s) >= 3:
                spread = float(1.4826 * np.median(np.abs(np.array(ua_s) - ua)))
        fa = FOREARM_FRACTION * H
        if self._fore:
            fa = float(np.median(self._fore))
            measured["forearm"] = True
        elif self._reach and measured["upper_arm"]:
            fa = float(np.median(self._reach)) - ua
            measured["forearm"] = True
        if not 0.10 * H <= fa <= 0.20 * H:
            fa, measured["forearm"] = FOREARM_FRACTION * H, False
        r = float(np.median(self._radius)) if self._radius else ARM_RADIUS_PRIOR
        return {"upper_arm": ua, "forearm": fa, "arm_radius": r, "upper_arm_spread": spread,
                "n_elbows": len(ua_s), "frozen": self.frozen, "measured": measured}
