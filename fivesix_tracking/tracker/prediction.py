"""Where the joints will be: a Kalman filter per joint with a velocity (issue 6).

:class:`JointPredictor` runs one linear Kalman filter per joint on the tracker's joint
positions, state = position and velocity. The three axes of a joint share the motion model and
its (isotropic) noise, so one 2x2 covariance per joint serves all three, in closed form and
element-wise on (J, 3) arrays (no matrix calls, no broadcasting in the common path).

Motion model: the velocity is an Ornstein-Uhlenbeck process, ``v' = -v / tau + w`` with ``w``
a white acceleration of spectral density ``q`` (``tau`` None: plain constant velocity,
``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``). A prediction ``h`` ahead moves a joint by
``v tau (1 - exp(-h / tau))`` rather than ``v h``: on the 5six motions (minimum-jerk moves of
0.35-1 s between key poses, wrists up to about 1.6 m/s) a velocity measured now has often
dropped or turned 0.3 s later. Measured on all 30 sequences' ground-truth motions with white
noise added (issue-6 experiment; wrists and elbows, 0.3 s ahead, from 1 s in):

==================  ===================  ===================  ===================
5 Hz, noise 1 cm    mean error           97th percentile      z97 (error / sigma)
==================  ===================  ===================  ===================
hold last position  82 mm                267 mm               -
constant velocity   83 mm (q 0.3)        210 mm               2.9
damped, tau 0.5 s   70 mm (q 0.5)        191 mm               2.7
constant accel.     108 mm (q 2)         283 mm               4.3
==================  ===================  ===================  ===================

(at 3 cm noise: hold 99 / 272, damped 102 / 235; at 30 Hz and 1 cm: 81 / 265 against 69 /
182). Constant acceleration is worse than holding still: an acceleration measured in a
0.35-1 s move has changed sign 0.3 s later, so it is not offered.

Measurements: ``update(stamp_ns, joints (J, 3), present (J,), meas_sigma (J,) | None)``,
``meas_sigma`` each joint's measurement standard deviation per axis (m; the configured one
where not given). ``predict(horizon_s)`` gives the positions ``horizon_s`` after the last
update's stamp and their standard deviation per axis (m) from ``F P F' + Q``: the position's
own uncertainty plus the velocity's, grown over the horizon. ``sigma`` is per axis: the 3-D
error of a calibrated joint is within ``3 sigma`` 97% of the time.

Robustness, per joint: a joint not present coasts on its velocity for ``coast_s`` (its sigma
growing), then is dropped (NaN) until seen again; a measurement whose normalised innovation
exceeds ``gate`` (a jump: the tracker lost the arm and found it elsewhere) restarts that
joint's filter at the measurement instead of yanking the velocity. For all joints: a stamp
going backwards (a restarted bag or clock) or a gap longer than ``max_gap_s`` resets the
filter (the measurement then starts it again); a stamp that is not an integer resets it too;
non-finite rows count as missing. Nothing raises. A repeated stamp (dt = 0) is a second
measurement of the same instant. Its cost is in the README.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..joints import N_JOINTS


@dataclass(frozen=True)
class PredictorConfig:
    """Tuning of :class:`JointPredictor` (SI units).

    ``q``: spectral density of the white acceleration noise (m^2/s^3). ``velocity_tau``: the
    velocity's correlation time (s): the velocity is an Ornstein-Uhlenbeck process
    (``v' = -v / tau + w``), so a prediction trusts the present velocity for about ``tau`` and
    not for ever; None: plain constant velocity. The defaults (q 0.5, tau 0.5 s) are tuned on
    the 5six motions with 1-3 cm of white measurement noise, at 5 and 30 Hz: they give the
    smallest 97th-percentile error at 0.3 s among q in 0.1-3 and tau in {0.3, 0.4, 0.5, 0.6,
    none}, and a calibrated sigma (97% / 99% of the 3-D errors within 2.7 / 3.3 sigma; a 3-D
    Gaussian has 3.0 / 3.4).
    ``meas_sigma``: measurement std per axis when ``update`` is given none (m).
    ``init_speed_sigma``: velocity std per axis of a newly started joint (m/s).
    ``coast_s``: how long a missing joint is predicted on; ``max_gap_s``: a longer silence
    resets everything. ``gate``: normalised innovation squared (3 degrees of freedom) beyond
    which a measurement restarts its joint (16.27 = chi-squared 99.9%; None: never).
    ``max_speed``: velocities are clipped to this (m/s; None: not clipped).
    """

    q: float = 0.5
    velocity_tau: float | None = 0.5
    meas_sigma: float = 0.01
    init_speed_sigma: float = 0.8
    coast_s: float = 0.5
    max_gap_s: float = 1.0
    gate: float | None = 16.27
    max_speed: float | None = 2.5

    def __post_init__(self) -> None:
        for k in ("q", "meas_sigma", "init_speed_sigma", "coast_s", "max_gap_s"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"PredictorConfig.{k} must be a finite number >= 0, got {v!r}")
        if self.meas_sigma <= 0:
            raise ValueError(f"PredictorConfig.meas_sigma must be > 0, got {self.meas_sigma!r}")
        for k in ("velocity_tau", "gate", "max_speed"):
            v = getattr(self, k)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PredictorConfig.{k} must be None or a number > 0, got {v!r}")


def motion_model(dt: float, q: float, tau: float | None) -> tuple[float, float, float, float, float]:
    """The model over ``dt`` s: (f01, f11, q00, q01, q11) with ``F = [[1, f01], [0, f11]]`` and
    ``Q = [[q00, q01], [q01, q11]]`` (constant velocity for ``tau`` None, else the integrated
    Ornstein-Uhlenbeck velocity)."""
    if tau is None or dt <= 0.0:
        return dt, 1.0, q * dt ** 3 / 3.0, q * dt ** 2 / 2.0, q * dt
    a = 1.0 / tau
    x = a * dt
    one_e = -math.expm1(-x)  # 1 - exp(-x)
    one_e2 = -math.expm1(-2.0 * x)
    if x < 0.05:  # the closed forms cancel to O(x^3): their series
        q00 = q * dt ** 3 * (1.0 / 3.0 - x / 4.0 + 7.0 * x * x / 60.0 - x ** 3 / 24.0)
        q01 = q * dt ** 2 * (0.5 - x / 2.0 + 7.0 * x * x / 24.0)
    else:
        q00 = q * (dt - 2.0 * one_e / a + 0.5 * one_e2 / a) / (a * a)
        q01 = q * (one_e - 0.5 * one_e2) / (a * a)
    return tau * one_e, 1.0 - one_e, q00, q01, q * one_e2 / (2.0 * a)


class JointPredictor:
    """Per-joint Kalman filters with a velocity (see the module docstring).

    State, all (J, 3): ``pos``, ``vel``, and the covariance shared by a joint's three axes
    (position variance ``p00``, position-velocity ``p01``, velocity variance ``p11``), kept
    per axis so that every step is an element-wise operation on equal shapes (the fastest
    numpy has for arrays this small)."""

    def __init__(self, config: PredictorConfig | None = None, n_joints: int = N_JOINTS, **overrides) -> None:
        if config is None:
            config = PredictorConfig(**overrides)
        elif overrides:
            config = replace(config, **overrides)
        self.config = config
        self.n_joints = int(n_joints)
        self.resets = 0  # whole-filter resets (stamp backwards, long gap, bad stamp)
        self.restarts = 0  # single joints restarted by the gate
        self._r_default = np.full((self.n_joints, 3), config.meas_sigma ** 2)
        self._coast_ns = int(round(config.coast_s * 1e9))
        self._model: dict[int, tuple[float, float, float, float, float]] = {}
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything: no joint has a state until it is measured again."""
        shape = (self.n_joints, 3)
        self.pos, self.vel = np.zeros(shape), np.zeros(shape)
        self.p00, self.p01, self.p11 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.valid = np.zeros(self.n_joints, dtype=bool)  # has a state
        self.last_seen_ns = np.zeros(self.n_joints, dtype=np.int64)  # stamp of each joint's last measurement
        self.stamp_ns: int | None = None  # the stamp the state is at

    @property
    def coasting(self) -> np.ndarray:
        """(J,) bool: joints with a state that were not measured at the last update."""
        return self.valid & (self.last_seen_ns != (self.stamp_ns if self.stamp_ns is not None else -1))

    @property
    def velocity(self) -> np.ndarray:
        """(J, 3) estimated velocities (m/s), NaN without a state."""
        return np.where(self.valid[:, None], self.vel, np.nan)

    def _coefficients(self, dt_ns: int) -> tuple[float, float, float, float, float]:
        m = self._model.get(dt_ns)
        if m is None:
            m = motion_model(dt_ns * 1e-9, self.config.q, self.config.velocity_tau)
            if len(self._model) > 256:
                self._model.clear()
            self._model[dt_ns] = m
        return m

    # ------------------------------------------------------------------ filtering
    def update(self, stamp_ns: int, joints: np.ndarray, present: np.ndarray | None = None,
               meas_sigma: np.ndarray | float | None = None) -> None:
        """Feed one frame: ``joints`` (J, 3) at ``stamp_ns`` (int ns), ``present`` (J,) bool
        (default: the finite rows), ``meas_sigma`` (J,) or a scalar: measurement std per axis
        (m; non-finite or <= 0 entries take the configured one). Never raises on bad values:
        non-finite rows count as missing, a stamp that is not an integer or goes back resets."""
        c = self.config
        J = self.n_joints
        z = np.asarray(joints, dtype=float).reshape(J, 3)
        seen = np.isfinite(z).all(axis=1)
        if present is not None:
            seen &= np.asarray(present, dtype=bool).reshape(J)
        if meas_sigma is None:
            r = self._r_default
        else:
            sg = np.broadcast_to(np.asarray(meas_sigma, dtype=float), (J,))
            r = np.repeat(np.where(np.isfinite(sg) & (sg > 0), sg, c.meas_sigma) ** 2, 3).reshape(J, 3)
        try:
            stamp_ns = int(stamp_ns)
        except (TypeError, ValueError, OverflowError):
            self.resets += 1
            self.reset()
            return
        if self.stamp_ns is not None:
            dt_ns = stamp_ns - self.stamp_ns
            if dt_ns < 0 or dt_ns > c.max_gap_s * 1e9:
                self.resets += 1
                self.reset()
            elif dt_ns > 0:
                f01, f11, q00, q01, q11 = self._coefficients(dt_ns)
                p00, p01, p11 = self.p00, self.p01, self.p11
                self.pos = self.pos + f01 * self.vel
                self.vel = f11 * self.vel
                self.p00 = p00 + (2.0 * f01) * p01 + (f01 * f01) * p11 + q00
                self.p01 = f11 * p01 + (f11 * f01) * p11 + q01
                self.p11 = (f11 * f11) * p11 + q11
        self.stamp_ns = stamp_ns
        # a joint missing for longer than coast_s is dropped
        valid = self.valid & (seen | (self.last_seen_ns >= stamp_ns - self._coast_ns))
        nu = z - self.pos
        all_seen = np.count_nonzero(seen) == J
        if not all_seen:
            nu[~seen] = 0.0
        S = self.p00 + r
        upd = seen & valid
        if c.gate is not None:
            nu2 = nu * nu
            jump = upd & (nu2.sum(axis=1) > c.gate * S[:, 0])
            n_jump = np.count_nonzero(jump)
            if n_jump:
                self.restarts += n_jump
                upd &= ~jump
        if np.count_nonzero(upd) == J:
            k = 1.0 / S
        else:
            k = np.repeat(upd, 3).reshape(J, 3) / S
        p00, p01 = self.p00, self.p01
        k0, k1 = p00 * k, p01 * k  # gains of position and velocity
        pos = self.pos + k0 * nu
        vel = self.vel + k1 * nu
        self.p11 = self.p11 - k1 * p01
        self.p00 = p00 - k0 * p00
        self.p01 = p01 - k0 * p01
        start = seen & ~upd  # new joints and jumps start at their measurement
        if np.count_nonzero(start):
            pos[start] = z[start]
            vel[start] = 0.0
            self.p00[start] = r[start]
            self.p01[start] = 0.0
            self.p11[start] = c.init_speed_sigma ** 2
        if c.max_speed is not None:
            sp2 = (vel * vel).sum(axis=1)
            fast = sp2 > c.max_speed ** 2
            if np.count_nonzero(fast):
                vel[fast] *= (c.max_speed / np.sqrt(sp2[fast]))[:, None]
        self.pos, self.vel = pos, vel
        self.valid = valid | start
        if all_seen:
            self.last_seen_ns.fill(stamp_ns)
        else:
            self.last_seen_ns[seen] = stamp_ns

    def predict(self, horizon_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Positions (J, 3) ``horizon_s`` after the last update and their std per axis (J,) (m),
        the position's and the velocity's uncertainty over the horizon; NaN for joints without
        a state. ``predict(0)`` is the filtered estimate."""
        h = float(horizon_s) if math.isfinite(horizon_s) and horizon_s > 0 else 0.0
        f01, _, q00, _, _ = self._coefficients(int(round(h * 1e9)))
        var = self.p00[:, 0] + (2.0 * f01) * self.p01[:, 0] + (f01 * f01) * self.p11[:, 0] + q00
        out = self.pos + f01 * self.vel
        sig = np.sqrt(np.maximum(var, 0.0))
        if np.count_nonzero(self.valid) < self.n_joints:
            out[~self.valid] = np.nan
            sig[~self.valid] = np.nan
        return out, sig


__all__ = ["JointPredictor", "PredictorConfig", "motion_model"]
