"""The torso over time (:class:`TorsoTracker`): alpha-beta filters on the chest position and
the yaw (a 1 m/s walk-in at 5 Hz is followed without lag, standing still does not jitter; the
gains come from time constants, so 5 and 30 Hz behave alike), a yaw that jumps more than a
person turns rejected; height, shoulder width and torso size frozen once stable (~1.5 s); the
bones from a :class:`.bones.BoneLengthEstimator`."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np

from .bones import BoneLengthEstimator
from .estimate import DEFAULT_SETTINGS, EstimatorSettings, estimate_torso
from .state import ARM_RADIUS_PRIOR, SHOULDER_WIDTH_FRACTION, TorsoState, alpha_beta_gains, wrap_angle


class TorsoTracker:
    """Follows the torso over frames: :func:`estimate_torso` per cloud, with the last state's
    prediction as its prior, smoothed by alpha-beta filters (chest position and yaw: position
    and velocity, so a walk at a steady 1 m/s is followed without lag; the gains are the steady
    state of a constant-velocity Kalman filter with ``accel`` m/s^2 (``yaw_accel`` rad/s^2) of
    manoeuvre and ``position_noise`` m (``yaw_noise`` rad) of measurement noise, divided by the
    frame's confidence, so 5 Hz and 30 Hz behave alike), the lean and the height smoothed with
    time constants ``tau_lean`` (the sideways bend, ``roll``, too), ``tau_height``; the height,
    shoulder width and torso size from running medians until they are stable for ``freeze_s``, then frozen; the bones and
    radius from a :class:`BoneLengthEstimator` fed with the frames (from ``bones_after_s`` on,
    when the speed is known) until it freezes. A yaw more than ``max_yaw_jump`` from the
    prediction is taken for an outlier (for up to 2 frames); a chest more than ``max_jump`` from
    it starts the track again (somebody else, or the person lost).

    ``update(cloud, stamp_ns, arm_points=None)`` returns the frame's :class:`TorsoState`, or
    None when there is no person (a state is kept for ``hold_s`` seconds of misses, then
    forgotten). ``arm_points``: see :func:`estimate_torso`.
    """

    def __init__(self, settings: EstimatorSettings = DEFAULT_SETTINGS, *, accel: float = 2.0,
                 position_noise: float = 0.01, yaw_accel: float = 3.0, yaw_noise: float = 0.1,
                 tau_lean: float = 0.2, tau_height: float = 0.1, freeze_s: float = 1.5, window_s: float = 3.0,
                 max_height_spread: float = 0.015, max_width_spread: float = 0.02, hold_s: float = 1.0,
                 max_jump: float = 0.6, max_yaw_jump: float = math.radians(50.0), max_freeze_s: float = 6.0,
                 bones: BoneLengthEstimator | None | bool = None) -> None:
        self.settings = settings
        self.accel, self.position_noise = float(accel), float(position_noise)
        self.yaw_accel, self.yaw_noise = float(yaw_accel), float(yaw_noise)
        self.tau_lean, self.tau_height = float(tau_lean), float(tau_height)
        self.freeze_s = float(freeze_s)
        self.window_s = float(window_s)
        self.max_height_spread = float(max_height_spread)
        self.max_width_spread = float(max_width_spread)
        self.hold_s = float(hold_s)
        self.max_jump = float(max_jump)
        self.max_yaw_jump = float(max_yaw_jump)
        self.max_freeze_s = float(max_freeze_s)
        self.bones_after_s = 0.5  # before the bones are measured (the speed must be known first)
        self.walk_window_s = 1.0  # the walking direction: the mean velocity over this long ...
        self.walk_min_s = 0.6  # ... and at least this long
        if bones is None or bones is True:
            bones = BoneLengthEstimator()
        self.bones: BoneLengthEstimator | None = bones or None
        self.reset()

    def reset(self) -> None:
        """Forget the person (pose, dimensions, bones)."""
        self.state: TorsoState | None = None
        self._xy = np.zeros(2)
        self._v = np.zeros(2)
        self._z = 0.0
        self._yaw = 0.0
        self._w = 0.0
        self._lean = 0.0
        self._roll = 0.0
        self._yaw_outliers = 0
        self._residual = (0.0, 0.0)
        self._trail: deque = deque()  # (stamp, filtered chest xy) of the last walk_window_s
        self._counts: deque = deque(maxlen=30)
        self._last_ns: int | None = None
        self._last_seen_ns: int | None = None
        self._dims: deque = deque()
        self._frozen: dict | None = None
        self._first_ns: int | None = None
        if self.bones is not None:
            self.bones.reset()

    @property
    def dims_frozen(self) -> bool:
        """Whether height, shoulder width and torso size are frozen."""
        return self._frozen is not None

    # ----------------------------------------------------------------------------------------
    def predict(self, stamp_ns: int) -> TorsoState | None:
        """The state extrapolated to ``stamp_ns`` (None before the first estimate)."""
        if self.state is None or self._last_ns is None:
            return None
        dt = float(np.clip((int(stamp_ns) - self._last_ns) * 1e-9, 0.0, 1.0))
        xy = self._xy + self._v * dt
        return self.state.moved(chest=np.array([xy[0], xy[1], self._z]), yaw=wrap_angle(self._yaw + self._w * dt))

    def update(self, cloud: np.ndarray, stamp_ns: int, arm_points: np.ndarray | None = None) -> TorsoState | None:
        """The torso in ``cloud`` (N, 3, workcell frame) at ``stamp_ns``, or None (no person)."""
        stamp_ns = int(stamp_ns)
        prior = self.predict(stamp_ns)
        if prior is not None:
            prior = self._with_dims(prior).moved(velocity=self._walk_velocity(prior, stamp_ns))
        diag: dict = {}
        est = estimate_torso(cloud, prior, arm_points, self.settings, diag)
        if est is not None and prior is not None and \
                np.linalg.norm(est.chest[:2] - prior.chest[:2]) > self.max_jump:
            # far from where the person was: a new person (or the old one lost); start again
            self.reset()
            prior = None
            diag = {}
            est = estimate_torso(cloud, None, arm_points, self.settings, diag)
        if est is None:
            if self._last_seen_ns is not None and (stamp_ns - self._last_seen_ns) * 1e-9 > self.hold_s:
                self.reset()
            if self._last_ns is not None and self.state is not None:
                # coast: keep the prediction for the next frame, report nothing for this one
                p = self.predict(stamp_ns)
                self._xy, self._yaw, self._last_ns = p.chest[:2].copy(), p.yaw, stamp_ns
                self.state = p
            return None
        # a cloud much smaller than usual (a set with one or two cameras, at 30 Hz) sees the torso
        # from one side: it counts for less
        n_pts = len(diag.get("points", ()))
        self._counts.append(n_pts)
        typical = float(np.median(self._counts))
        weight = float(np.clip(n_pts / max(0.7 * typical, 1.0), 0.25, 1.0))
        self._filter(est, stamp_ns, first=prior is None, weight=weight, turned=bool(diag.get("prior_overruled")))
        self._collect_dims(est, stamp_ns, diag.get("shoulder_end"), diag.get("shoulder_drop"))
        state = replace(self._compose(est, stamp_ns), residual=self._residual[0], yaw_residual=self._residual[1])
        if self._first_ns is None:
            self._first_ns = stamp_ns
        settling = (stamp_ns - self._first_ns) * 1e-9 < self.bones_after_s
        if self.bones is not None and not self.bones.frozen and settling:
            b = self.bones.estimate()  # the first frames: the velocity is not known yet
            state = replace(state, upper_arm=b["upper_arm"], forearm=b["forearm"], arm_radius=b["arm_radius"])
        elif self.bones is not None and not self.bones.frozen:
            b = self.bones.update(diag["points"], state, stamp_ns)
            state = replace(state, upper_arm=b["upper_arm"], forearm=b["forearm"], arm_radius=b["arm_radius"],
                            bones_frozen=b["frozen"])
        elif self.bones is not None:
            b = self.bones.estimate()
            state = replace(state, upper_arm=b["upper_arm"], forearm=b["forearm"], arm_radius=b["arm_radius"],
                            bones_frozen=True)
        self.state = state
        self._last_ns = stamp_ns
        self._last_seen_ns = stamp_ns
        self._trail.append((stamp_ns, self._xy.copy()))
        return state

    def _walk_velocity(self, prior: TorsoState, stamp_ns: int) -> np.ndarray:
        """(3,) the mean chest velocity from the oldest position of the last ``walk_window_s``
        (at least ``walk_min_s`` old) to the prediction at ``stamp_ns``; zero without one that old or
        when the filter's velocity is slower than walking or not the same way."""
        while self._trail and (stamp_ns - self._trail[0][0]) * 1e-9 > self.walk_window_s:
            self._trail.popleft()
        if not self._trail or (stamp_ns - self._trail[0][0]) * 1e-9 < self.walk_min_s:
            return np.zeros(3)
        t0, xy0 = self._trail[0]
        v = (prior.chest[:2] - xy0) / ((stamp_ns - t0) * 1e-9)
        # and the filter's velocity agrees (a chest that jumped where the section was lost
        # moves the mean, but its filtered velocity has settled again)
        n, m = float(np.linalg.norm(v)), float(np.linalg.norm(self._v))
        if m < self.settings.walking_speed or float(v @ self._v) < 0.7 * n * m:
            return np.zeros(3)
        return np.array([v[0], v[1], 0.0])

    # ----------------------------------------------------------------------------------------
    @staticmethod
    def _gains(dt: float, tau: float) -> float:
        """The gain of a first-order smoother with time constant ``tau`` for a step ``dt``."""
        return 1.0 - math.exp(-dt / max(tau, 1e-6))

    def _filter(self, est: TorsoState, stamp_ns: int, first: bool, weight: float = 1.0, turned: bool = False) -> None:
        """One step of the filters; ``turned``: the section overruled the prediction's yaw (the
        track had turned away from the data): the yaw starts again from the measurement.
        (Waiting for a second overruling frame, against one frame's corrupt section, was
        measured worse: 0.919 -> 0.900 without camera 1, 0.9866 -> 0.9871 with all four.)"""
        self._residual = (0.0, 0.0)
        if turned and not first and self._last_ns is not None:
            self._yaw, self._w, self._yaw_outliers = est.yaw, 0.0, 0
        if first or self._last_ns is None:
            self._xy, self._v = est.chest[:2].copy(), np.zeros(2)
            self._z, self._yaw, self._w, self._lean = float(est.chest[2]), est.yaw, 0.0, est.lean
            self._roll = est.roll
            return
        dt = float(np.clip((stamp_ns - self._last_ns) * 1e-9, 1e-3, 1.0))
        conf = float(np.clip(est.confidence, 0.2, 1.0)) * weight
        a, b = alpha_beta_gains(dt, self.accel, self.position_noise / conf)
        pred = self._xy + self._v * dt
        r = est.chest[:2] - pred
        self._residual = (float(np.linalg.norm(r)), 0.0)
        self._xy = pred + a * r
        self._v = self._v + (b / dt) * r
        n = np.linalg.norm(self._v)
        if n > 2.5:
            self._v *= 2.5 / n
        a, b = alpha_beta_gains(dt, self.yaw_accel, self.yaw_noise / conf)
        if est.yaw_confidence < 1.0:  # a round section's yaw: its turn rate weighed less
            b = alpha_beta_gains(dt, self.yaw_accel, self.yaw_noise / (conf * max(est.yaw_confidence, 0.2)))[1]
        pred_y = self._yaw + self._w * dt
        ry = wrap_angle(est.yaw - pred_y)
        self._residual = (self._residual[0], abs(float(ry)))
        if abs(ry) > self.max_yaw_jump:
            # nobody turns that fast: an outlier (the section seen edge-on, an arm across it)
            self._yaw_outliers += 1
            if self._yaw_outliers < 3:
                a = b = 0.0
        else:
            self._yaw_outliers = 0
        self._yaw = wrap_angle(pred_y + a * ry)
        self._w = float(np.clip(self._w + (b / dt) * ry, -3.0, 3.0))
        self._lean += self._gains(dt, self.tau_lean) * conf * (est.lean - self._lean)
        self._roll += self._gains(dt, self.tau_lean) * conf * (est.roll - self._roll)
        self._z += self._gains(dt, self.tau_height) * (float(est.chest[2]) - self._z)

    def _collect_dims(self, est: TorsoState, stamp_ns: int, shoulder_end: float | None,
                      shoulder_drop: float | None = None) -> None:
        """Keep the frame's height and (measured) shoulders' reach; freeze their medians once the
        last ``freeze_s`` held at least 5 of each with a small spread (MAD) and the arm radius
        (which the width depends on) is measured, or ``max_freeze_s`` after the first frame
        whatever they are (the width's ratio where never measured)."""
        if self._frozen is not None:
            return
        end = float(shoulder_end) if shoulder_end is not None else float("nan")
        drop = float(shoulder_drop) if shoulder_drop is not None else float("nan")
        self._dims.append((stamp_ns, est.height, end, est.half_width, est.half_depth, est.confidence, drop))
        if self._first_ns is None:
            self._first_ns = stamp_ns
        while self._dims and (stamp_ns - self._dims[0][0]) * 1e-9 > self.window_s:
            self._dims.popleft()
        if (stamp_ns - self._first_ns) * 1e-9 >= self.max_freeze_s:
            self._frozen = self._median_dims()
            return
        recent = [d for d in self._dims if (stamp_ns - d[0]) * 1e-9 <= self.freeze_s]
        span = (stamp_ns - self._dims[0][0]) * 1e-9
        if span + 1e-9 < self.freeze_s:
            return
        if self.bones is not None and not self.bones.estimate()["measured"]["arm_radius"]:
            return
        h = np.array([d[1] for d in recent])
        w = np.array([d[2] for d in recent])
        w = w[np.isfinite(w)]
        if len(h) < 5 or len(w) < 5:
            return
        mad = lambda x: float(1.4826 * np.median(np.abs(x - np.median(x))))  # noqa: E731
        if mad(h) <= self.max_height_spread and mad(w) <= 0.5 * self.max_width_spread:
            self._frozen = self._median_dims()

    def _arm_radius(self) -> float:
        if self.bones is not None:
            return float(self.bones.estimate()["arm_radius"])
        return ARM_RADIUS_PRIOR

    def _median_dims(self) -> dict:
        arr = np.array([d[1:5] + d[6:7] for d in self._dims], dtype=float)
        med = np.full(5, np.nan)
        for k in range(5):
            col = arr[:, k][np.isfinite(arr[:, k])]
            if len(col):
                med[k] = float(np.median(col))
        if np.isfinite(med[1]):
            med[1] = 2.0 * (med[1] - self.settings.shoulder_pad * self._arm_radius())
        elif np.isfinite(med[0]):
            med[1] = SHOULDER_WIDTH_FRACTION * med[0]
        return {"height": float(med[0]), "shoulder_width": float(med[1]), "half_width": float(med[2]),
                "half_depth": float(med[3]), "shoulder_drop": float(med[4])}

    def _with_dims(self, s: TorsoState) -> TorsoState:
        """``s`` with the dimensions as they stand (frozen or the running medians)."""
        d = self._frozen if self._frozen is not None else (self._median_dims() if self._dims else None)
        if d is None:
            return s
        return s.moved(height=d["height"], shoulder_width=d["shoulder_width"], half_width=d["half_width"],
                       half_depth=d["half_depth"], dims_frozen=self._frozen is not None,
                       shoulder_drop=d["shoulder_drop"])

    def _compose(self, est: TorsoState, stamp_ns: int) -> TorsoState:
        s = est.moved(chest=np.array([self._xy[0], self._xy[1], self._z]), yaw=self._yaw, lean=self._lean, roll=self._roll,
                      velocity=np.array([self._v[0], self._v[1], 0.0]), stamp_ns=stamp_ns)
        return self._with_dims(s)
