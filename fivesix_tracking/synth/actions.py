"""The six 5six actions (thesis section 4.2) as smooth joint trajectories in the station frame.

Station frame (metres): origin on the floor under the clinician's chest at the station, +X
towards the operating table, +Y to the person's left, +Z up.

How a sequence is built:
- The upper body (chest, neck, head, shoulders) is one rigid piece that turns about a hip pivot
  (``Subject.hip_height``): yaw (+ turns left), pitch (+ leans forward), roll (+ leans right).
- Each arm is two directions in that torso frame, the upper arm's and the forearm's, as azimuth
  (from +X towards +Y) and elevation (up from horizontal), in degrees; the elbow is shoulder +
  upper_arm * direction and the wrist elbow + forearm * direction, so bone lengths are exact.
- An action is a script of key poses (11 channels: yaw, pitch, roll and the 4 angles of each
  arm). Between keys the channels follow quintic Hermite curves with zero acceleration at the
  keys (minimum-jerk between two stops, C2 overall); "via" keys pass through with a monotone
  (Fritsch-Butland) velocity instead of stopping.
- Segment durations come from the wrist paths so the peak wrist speed is about ``V_TARGET``, then
  are stretched (tempo varies per repetition) and holds are added to fill the thesis's duration.
- On top: breathing and weight-shift sway (1-2 cm, fractions of a degree), and for action 6 the
  walk-in (smooth trapezoidal speed profile, arm swing, vertical bob).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..transforms import yaw_pitch_roll
from .scene import TABLE_TOP, TABLE_X, TABLE_Y
from ..joints import (
    BONES,
    CHEST,
    HEAD,
    L_ELBOW,
    L_SHOULDER,
    L_WRIST,
    N_JOINTS,
    NECK,
    R_ELBOW,
    R_SHOULDER,
    R_WRIST,
)
from .subjects import START_POSE_FORWARD_DEG, Subject

# Thesis Table 4.1: frames recorded at 5 Hz per (subject, action).
FRAME_COUNTS: dict[tuple[int, int], int] = {
    (s, a + 1): n
    for s, row in {
        1: (118, 136, 94, 92, 78, 115),
        2: (80, 58, 80, 70, 51, 62),
        3: (66, 84, 80, 70, 51, 62),
        4: (76, 123, 87, 78, 80, 88),
        5: (61, 69, 82, 69, 47, 91),
    }.items()
    for a, n in enumerate(row)
}
THESIS_FPS = 5.0
ACTIONS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)

# the operating table, as the scene renders it
TABLE_TOP_Z = TABLE_TOP  # table top (m)
TABLE_NEAR_X = TABLE_X[0]  # its near edge: the clinician's belly touches it
TABLE_HALF_Y = TABLE_Y[1]  # it spans y in [-1, 1]
TOUCH_WRIST_Z = 0.95  # wrist centre with the hand flat on the table (action 4)

V_TARGET = 1.15  # nominal peak wrist speed of a movement (m/s)
MIN_SEGMENT = 0.35  # shortest movement between two key poses (s)
STRETCH_RANGE = (0.92, 2.0)  # allowed slow-down of the nominal timing before holds absorb the rest

# Channels of a key pose.
YAW, PITCH, ROLL = 0, 1, 2
R_ARM = slice(3, 7)  # upper arm az, el, forearm az, el
L_ARM = slice(7, 11)
N_CHANNELS = 11


class Motion(ABC):
    """A joint trajectory: ``joints(t)`` gives (9, 3) for a scalar t or (N, 9, 3) for an array.

    Positions are in the station (= person) frame in metres; t is in seconds from 0 and is
    clamped to ``[0, duration]``.
    """

    duration: float

    @abstractmethod
    def joints(self, t: float | np.ndarray) -> np.ndarray:
        """The nine joints (9, 3) at time ``t`` (s), or (T, 9, 3) for an array of times; station frame, m."""

    def bone_lengths(self) -> np.ndarray:
        """Median length of each bone of ``joints.BONES`` (m), over 101 samples."""
        j = self.joints(np.linspace(0.0, self.duration, 101))
        return np.median(bone_lengths_of(j), axis=0)

    def sample(self, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """Times ``k / fps`` covering ``[0, duration)`` and the joints at them."""
        n = max(1, int(np.floor(self.duration * fps + 1e-9)))
        t = np.arange(n) / float(fps)
        return t, self.joints(t)


def bone_lengths_of(j: np.ndarray) -> np.ndarray:
    """(..., 9, 3) joints -> (..., len(BONES)) bone lengths."""
    p = np.array([b[0] for b in BONES])
    c = np.array([b[1] for b in BONES])
    return np.linalg.norm(j[..., c, :] - j[..., p, :], axis=-1)


# --------------------------------------------------------------------------------------------
# Geometry


def _dirs(az: np.ndarray, el: np.ndarray) -> np.ndarray:
    """Unit vectors from azimuth/elevation in degrees, (..., 3)."""
    a, e = np.radians(az), np.radians(el)
    ce = np.cos(e)
    return np.stack([ce * np.cos(a), ce * np.sin(a), np.sin(e)], axis=-1)


def _angles(d: np.ndarray, ref_az: float) -> tuple[float, float]:
    """Azimuth (on the branch nearest ``ref_az``) and elevation in degrees of direction ``d``."""
    d = d / np.linalg.norm(d)
    az = np.degrees(np.arctan2(d[1], d[0]))
    az = ref_az + ((az - ref_az + 180.0) % 360.0 - 180.0)
    return float(az), float(np.degrees(np.arcsin(np.clip(d[2], -1.0, 1.0))))


def _swing(d: np.ndarray, deg: np.ndarray) -> np.ndarray:
    """Rotate directions (N, 3) about the torso's y axis so a hanging arm moves forward by ``deg``."""
    b = np.radians(deg)
    c, s = np.cos(b), np.sin(b)
    x, z = d[..., 0], d[..., 2]
    return np.stack([c * x - s * z, d[..., 1], s * x + c * z], axis=-1)


@dataclass(frozen=True)
class _Body:
    """A subject's rigid upper body in the torso frame, relative to the hip pivot."""

    subject: Subject

    @property
    def hip(self) -> float:
        return self.subject.hip_height()

    def offsets(self) -> np.ndarray:
        """(5, 3) chest, neck, head, right shoulder, left shoulder relative to the hip pivot."""
        s = self.subject
        h = self.hip
        half = s.shoulder_width / 2.0
        return np.array(
            [
                [0.0, 0.0, s.chest_height() - h],
                [0.0, 0.0, s.neck_height() - h],
                [0.0, 0.0, s.head_height() - h],
                [0.0, -half, s.shoulder_height() - h],
                [0.0, half, s.shoulder_height() - h],
            ]
        )

    def shoulder(self, side: str) -> np.ndarray:
        return self.offsets()[3 if side == "R" else 4]

    def fk(
        self,
        pose: np.ndarray,
        hip_xyz: np.ndarray,
        swing: np.ndarray | None = None,
        extra_angles: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joints (N, 9, 3) from poses (N, 11), hip pivot positions (N, 3), optional arm swing (N,)
        in degrees (right arm forward, left backward) and extra yaw/pitch/roll (N, 3)."""
        pose = np.atleast_2d(pose)
        n = pose.shape[0]
        ang = pose[:, :3] if extra_angles is None else pose[:, :3] + extra_angles
        R = yaw_pitch_roll(ang[:, 0], ang[:, 1], ang[:, 2])
        s = self.subject
        off = self.offsets()
        local = np.empty((n, N_JOINTS, 3))
        local[:, CHEST] = off[0]
        local[:, NECK] = off[1]
        local[:, HEAD] = off[2]
        local[:, R_SHOULDER] = off[3]
        local[:, L_SHOULDER] = off[4]
        arms = ((R_ARM, R_SHOULDER, R_ELBOW, R_WRIST, 1.0), (L_ARM, L_SHOULDER, L_ELBOW, L_WRIST, -1.0))
        for arm, sh, el, wr, sign in arms:
            a = pose[:, arm]
            u = _dirs(a[:, 0], a[:, 1])
            f = _dirs(a[:, 2], a[:, 3])
            if swing is not None:
                u = _swing(u, sign * swing)
                f = _swing(f, sign * swing * 1.3)
            local[:, el] = local[:, sh] + s.upper_arm * u
            local[:, wr] = local[:, el] + s.forearm * f
        return np.einsum("nij,nkj->nki", R, local) + hip_xyz[:, None, :]


def _ik(
    shoulder: np.ndarray, target: np.ndarray, a: float, b: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Two-bone IK: unit upper-arm and forearm directions putting the wrist at ``target`` (or as
    near as the arm reaches), the elbow bent towards ``pole``."""
    v = target - shoulder
    d = float(np.linalg.norm(v))
    n = v / d
    d = float(np.clip(d, abs(a - b) + 1e-3, (a + b) * 0.999))
    cos_al = (a * a + d * d - b * b) / (2.0 * a * d)
    al = np.arccos(np.clip(cos_al, -1.0, 1.0))
    m = pole - np.dot(pole, n) * n
    m = m / np.linalg.norm(m)
    elbow = shoulder + a * (np.cos(al) * n + np.sin(al) * m)
    wrist = shoulder + d * n
    return (elbow - shoulder) / a, (wrist - elbow) / b


def _arm_from_dirs(u: np.ndarray, f: np.ndarray, ref_u: float, ref_f: float) -> tuple[float, ...]:
    return (*_angles(u, ref_u), *_angles(f, ref_f))


def arm_clearance(subject: Subject, j: np.ndarray) -> np.ndarray:
    """Smallest surface gap (m) between the right and the left arm (upper arms and forearms as
    capsules) for joints (..., 9, 3); negative means the limbs interpenetrate."""
    j = np.asarray(j)
    s = np.linspace(0.0, 1.0, 12)[:, None]
    parts = []
    for sh, el, wr in ((R_SHOULDER, R_ELBOW, R_WRIST), (L_SHOULDER, L_ELBOW, L_WRIST)):
        ua = j[..., sh, None, :] + s * (j[..., el, None, :] - j[..., sh, None, :])
        fa = j[..., el, None, :] + s * (j[..., wr, None, :] - j[..., el, None, :])
        parts.append((ua[..., 3:, :], fa))  # skip the bit of upper arm inside the shoulder
    r_ua, r_fa = subject.upper_arm_radius, subject.forearm_radius
    best = None
    for pa, ra in ((parts[0][0], r_ua), (parts[0][1], r_fa)):
        for pb, rb in ((parts[1][0], r_ua), (parts[1][1], r_fa)):
            d = np.linalg.norm(pa[..., :, None, :] - pb[..., None, :, :], axis=-1)
            gap = d.min(axis=(-1, -2)) - ra - rb
            best = gap if best is None else np.minimum(best, gap)
    return best


# --------------------------------------------------------------------------------------------
# Key-frame interpolation


def _hermite(p0, p1, v0, v1, h, tau):
    """Quintic Hermite with zero end accelerations; tau in [0, 1], velocities per second."""
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t3 * tau
    t5 = t4 * tau
    h0 = 1 - 10 * t3 + 15 * t4 - 6 * t5
    h1 = tau - 6 * t3 + 8 * t4 - 3 * t5
    h3 = 10 * t3 - 15 * t4 + 6 * t5
    h4 = -4 * t3 + 7 * t4 - 3 * t5
    return h0 * p0 + h1 * h * v0 + h3 * p1 + h4 * h * v1


@dataclass
class _Spline:
    times: np.ndarray  # (K,)
    values: np.ndarray  # (K, C)
    via: np.ndarray  # (K,) bool

    def __post_init__(self) -> None:
        self.vel = self._velocities()

    def _velocities(self) -> np.ndarray:
        t, p = self.times, self.values
        v = np.zeros_like(p)
        for k in range(1, len(t) - 1):
            if not self.via[k]:
                continue
            h0, h1 = t[k] - t[k - 1], t[k + 1] - t[k]
            s0 = (p[k] - p[k - 1]) / h0
            s1 = (p[k + 1] - p[k]) / h1
            w1, w2 = 2 * h1 + h0, h1 + 2 * h0
            same = s0 * s1 > 0
            with np.errstate(divide="ignore", invalid="ignore"):
                fb = (w1 + w2) / (w1 / s0 + w2 / s1)
            v[k] = np.where(same, fb, 0.0)
        return v

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        h = self.times[k + 1] - self.times[k]
        tau = np.where(h > 0, (t - self.times[k]) / np.where(h > 0, h, 1.0), 0.0)[:, None]
        return _hermite(self.values[k], self.values[k + 1], self.vel[k], self.vel[k + 1], h[:, None], tau)


@dataclass
class _Key:
    pose: np.ndarray  # (11,) degrees
    dur: float | None = None  # duration of the move arriving here; None = from the wrist path
    hold: float = 0.0  # pause after arriving
    via: bool = False  # pass through without stopping
    rep: int = -1  # repetition index, for the tempo variation
    label: str = ""


def _pose(
    right: tuple[float, ...], left: tuple[float, ...], yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0
) -> np.ndarray:
    return np.array([yaw, pitch, roll, *right, *left], dtype=float)


def _mirror_arm(arm: tuple[float, ...]) -> tuple[float, ...]:
    return (-arm[0], arm[1], -arm[2], arm[3])


def _mirror_pose(p: np.ndarray) -> np.ndarray:
    """The same pose with left and right exchanged (reflection in the torso's xz plane)."""
    q = p.copy()
    q[YAW], q[ROLL] = -p[YAW], -p[ROLL]
    q[R_ARM] = _mirror_arm(tuple(p[L_ARM]))
    q[L_ARM] = _mirror_arm(tuple(p[R_ARM]))
    return q


def _sided(pose_right: np.ndarray, side: str) -> np.ndarray:
    """A pose designed for the right side (right arm on top, touching, ...) made for ``side``."""
    return pose_right if side == "R" else _mirror_pose(pose_right)


# --------------------------------------------------------------------------------------------
# Walk-in (action 6) and sway


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _minimum_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def _smoothstep_integral(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 - 0.5 * x**4


@dataclass(frozen=True)
class _Walk:
    """Straight walk from ``start`` to ``end`` (xy): speed ramps up, cruises, ramps down."""

    start: tuple[float, float]
    end: tuple[float, float]
    speed: float
    t_up: float
    t_down: float
    swing_deg: float  # arm swing amplitude at cruise speed
    stride: float = 1.25  # m per gait cycle (two steps)
    bob: float = 0.012  # vertical bob peak-to-peak (m)
    lateral: float = 0.010  # side-to-side sway amplitude (m)
    side_time: float = 0.9  # duration of the final sideways step (s)

    @property
    def distance(self) -> float:
        """Length of the walk along y (the small x offset is stepped at the end)."""
        return abs(self.end[1] - self.start[1])

    @property
    def t_cruise(self) -> float:
        return self.distance / self.speed - 0.5 * (self.t_up + self.t_down)

    @property
    def duration(self) -> float:
        return self.t_up + self.t_cruise + self.t_down

    @property
    def heading_deg(self) -> float:
        """The way the person faces while walking (along y; the x offset is a final step)."""
        return -90.0 if self.end[1] < self.start[1] else 90.0

    def travelled(self, t: np.ndarray) -> np.ndarray:
        v, tu, tc, td = self.speed, self.t_up, self.t_cruise, self.t_down
        t = np.asarray(t, dtype=float)
        up = v * tu * _smoothstep_integral(t / tu)
        cruise = v * np.clip(t - tu, 0.0, tc)
        y = np.clip((t - tu - tc) / td, 0.0, 1.0)
        down = np.where(y > 0, v * td * (0.5 - _smoothstep_integral(1.0 - y)), 0.0)
        return up + cruise + down

    def gait(self, t: np.ndarray) -> np.ndarray:
        """Speed as a fraction of cruise speed (0 at rest)."""
        tu, tc, td = self.t_up, self.t_cruise, self.t_down
        return np.where(t < tu, _smoothstep(t / tu), _smoothstep((tu + tc + td - t) / td))

    def offset(self, t: np.ndarray) -> np.ndarray:
        """(N, 2) position relative to ``end``.

        The sideways (x) part of the approach is left to a short step at the end: walking along
        the table edge facing -y, the left hand is towards the table, so the person keeps clear
        of it and closes in only once turned to it.
        """
        frac = np.clip(self.travelled(t) / self.distance, 0.0, 1.0)
        d = np.array(self.start) - np.array(self.end)
        side = 1.0 - _minimum_jerk((np.asarray(t) - self.side_start) / self.side_time)
        return np.stack([side * d[0], (1.0 - frac) * d[1]], axis=-1)

    @property
    def side_start(self) -> float:
        """When the sideways step towards the table begins (the trunk has mostly turned)."""
        return self.duration - 0.5

    def phase(self, t: np.ndarray) -> np.ndarray:
        return 2.0 * np.pi * self.travelled(t) / self.stride


@dataclass(frozen=True)
class _Sway:
    """Weight shift (lateral, slow), a little fore-aft drift and breathing; zero at t = 0."""

    amp_y: float
    period_y: float
    phase_y: float
    amp_x: float
    period_x: float
    phase_x: float
    breath_deg: float
    period_b: float
    phase_b: float

    @staticmethod
    def _wave(t: np.ndarray, amp: float, period: float, phase: float) -> np.ndarray:
        return amp * (np.sin(2 * np.pi * t / period + phase) - np.sin(phase))

    def offsets(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) hip translation and (N, 3) extra yaw/pitch/roll in degrees."""
        y = self._wave(t, self.amp_y, self.period_y, self.phase_y)
        x = self._wave(t, self.amp_x, self.period_x, self.phase_x)
        b = self._wave(t, 1.0, self.period_b, self.phase_b)
        trans = np.stack([x, y, 0.002 * b], axis=-1)
        # Shifting the weight sideways tilts the trunk a little (0.6 deg per cm).
        roll = -60.0 * y
        ang = np.stack([np.zeros_like(t), self.breath_deg * b, roll], axis=-1)
        return trans, ang


# --------------------------------------------------------------------------------------------
# The action motion


class ActionMotion(Motion):
    """One synthetic 5six sequence (see ``action_motion``)."""

    def __init__(
        self,
        subject: Subject,
        action: int,
        duration: float,
        n_frames: int,
        fps: float,
        seed: int,
        n_reps: int,
        spline: _Spline,
        labels: list[str],
        sway: _Sway,
        walk: _Walk | None,
    ) -> None:
        self.subject = subject
        self.action = action
        self.duration = float(duration)
        self.n_frames = int(n_frames)
        self.fps = float(fps)
        self.seed = seed
        self.n_reps = n_reps
        self._spline = spline
        self._labels = labels
        self._sway = sway
        self._walk = walk
        self._body = _Body(subject)

    @property
    def key_times(self) -> np.ndarray:
        """Times of the key poses (including the ends of holds)."""
        return self._spline.times.copy()

    @property
    def key_labels(self) -> list[str]:
        """The names of the key poses, one per entry of :attr:`key_times`."""
        return list(self._labels)

    def frame_times(self) -> np.ndarray:
        """``n_frames`` times ``k / fps``."""
        return np.arange(self.n_frames) / self.fps

    def joints(self, t: float | np.ndarray) -> np.ndarray:
        """The nine joints (9, 3) at time ``t`` (s, clamped to the duration), or (T, 9, 3) for an array: the
        key poses' spline, the sway and, when walking, the gait; station frame, m."""
        scalar = np.ndim(t) == 0
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        pose = self._spline(tt)
        sx, sy = self.subject.station
        hip = np.empty((tt.size, 3))
        hip[:, 0], hip[:, 1], hip[:, 2] = sx, sy, self._body.hip
        trans, ang = self._sway.offsets(tt)
        hip += trans
        swing = None
        if self._walk is not None:
            w = self._walk
            hip[:, :2] += w.offset(tt)
            g = w.gait(tt)
            ph = w.phase(tt)
            yaw = np.radians(pose[:, YAW] + ang[:, YAW])
            lat = w.lateral * g * np.sin(ph)
            hip[:, 0] += -np.sin(yaw) * lat
            hip[:, 1] += np.cos(yaw) * lat
            hip[:, 2] -= w.bob * g * 0.5 * (1.0 - np.cos(2.0 * ph))
            swing = w.swing_deg * g * np.sin(ph)
        j = self._body.fk(pose, hip, swing=swing, extra_angles=ang)
        return j[0] if scalar else j

    def bone_lengths(self) -> np.ndarray:
        """Exact bone lengths of ``joints.BONES`` (constant over the sequence)."""
        s = self.subject
        off = self._body.offsets()
        chest_neck = off[1, 2] - off[0, 2]
        neck_head = off[2, 2] - off[1, 2]
        chest_sh = float(np.linalg.norm(off[3] - off[0]))
        ua, fa = s.upper_arm, s.forearm
        return np.array([chest_neck, neck_head, chest_sh, ua, fa, chest_sh, ua, fa])


# --------------------------------------------------------------------------------------------
# Scheduling: durations from wrist paths, then stretched to the thesis's duration


def _knots(
    keys: list[_Key], durs: np.ndarray, holds: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str], list[int]]:
    """Knot times/values/via flags; ``seg_start[i]`` is the knot index where move i (into key i+1) starts."""
    times, values, via, labels, seg_start = [0.0], [keys[0].pose], [False], [keys[0].label], []
    if holds[0] > 0:
        times.append(holds[0])
        values.append(keys[0].pose)
        via.append(False)
        labels.append(keys[0].label + ":hold")
    for i, k in enumerate(keys[1:]):
        seg_start.append(len(times) - 1)
        times.append(times[-1] + durs[i])
        values.append(k.pose)
        via.append(k.via and holds[i + 1] == 0)
        labels.append(k.label)
        if holds[i + 1] > 0:
            times.append(times[-1] + holds[i + 1])
            values.append(k.pose)
            via.append(False)
            labels.append(k.label + ":hold")
    return np.array(times), np.array(values), np.array(via), labels, seg_start


def _segment_peaks(body: _Body, keys: list[_Key], durs: np.ndarray, holds: np.ndarray) -> np.ndarray:
    """Peak wrist speed (m/s) of each move with these durations (no sway, no walk)."""
    t, v, via, _, seg_start = _knots(keys, durs, holds)
    spline = _Spline(t, v, via)
    m = 33
    tau = np.linspace(0.0, 1.0, m)
    ts = np.concatenate([t[k] + tau * (t[k + 1] - t[k]) for k in seg_start])
    hip = np.tile([0.0, 0.0, body.hip], (ts.size, 1))
    j = body.fk(spline(ts), hip).reshape(len(seg_start), m, N_JOINTS, 3)
    w = j[:, :, [R_WRIST, L_WRIST], :]
    dt = (durs / (m - 1))[:, None, None]
    speed = np.linalg.norm(np.diff(w, axis=1), axis=-1) / dt
    return speed.max(axis=(1, 2))


def _schedule(
    body: _Body, keys: list[_Key], duration: float, tempo: np.ndarray
) -> tuple[_Spline, list[str], float]:
    """Times the script to last exactly ``duration``; returns the spline, labels and the stretch
    factor applied to the nominal timing (< 1: faster than ``V_TARGET`` to fit)."""
    n_moves = len(keys) - 1
    auto = np.array([k.dur is None for k in keys[1:]])
    durs = np.array([1.0 if k.dur is None else k.dur for k in keys[1:]])
    holds = np.array([k.hold for k in keys])
    for _ in range(3):
        peaks = _segment_peaks(body, keys, durs, holds)
        durs = np.where(auto, np.maximum(MIN_SEGMENT, durs * peaks / V_TARGET), durs)
    reps = np.array([k.rep for k in keys[1:]])
    factor = np.where(reps >= 0, tempo[np.clip(reps, 0, None)], 1.0)
    nominal = durs * factor
    fixed = durs[~auto].sum()
    movable = nominal[auto].sum()
    free = duration - fixed - holds.sum()
    stretch = free / movable if movable > 0 else 1.0
    lo, hi = STRETCH_RANGE
    if stretch < lo:
        # Too little time at nominal speed: shorten the pauses first (to no less than half).
        short = min(holds.sum() * 0.5, (lo - stretch) * movable)
        holds = holds * (1.0 - short / max(holds.sum(), 1e-9))
        stretch = (duration - fixed - holds.sum()) / movable
    spare = 0.0
    if stretch > hi:
        spare = (stretch - hi) * movable
        stretch = hi
    durs = np.where(auto, nominal * stretch, durs)
    if spare > 0:
        # Longer pauses: a third at the start, a third at the end, a third spread over the holds.
        inner = holds[1:-1]
        holds = holds.copy()
        holds[0] += spare / 3.0
        holds[-1] += spare / 3.0
        if inner.sum() > 0:
            holds[1:-1] += spare / 3.0 * inner / inner.sum()
        else:
            holds[-1] += spare / 3.0
    # The last key holds until the end exactly.
    holds[-1] = max(0.0, duration - durs.sum() - holds[:-1].sum())
    t, v, via, labels, _ = _knots(keys, durs, holds)
    if n_moves and t[-1] > duration + 1e-9:
        t = t * (duration / t[-1])  # only if the fixed parts alone overflow
    return _Spline(t, v, via), labels, stretch


# --------------------------------------------------------------------------------------------
# Key poses


class _Poses:
    """Key poses of one subject; arms are (upper az, upper el, forearm az, forearm el), deg."""

    def __init__(self, subject: Subject, rng: np.random.Generator) -> None:
        self.s = subject
        self.body = _Body(subject)
        a = -(90.0 - START_POSE_FORWARD_DEG) + rng.uniform(-4, 4)
        e, fe = rng.uniform(-3, 3), rng.uniform(-3, 3)
        a2 = -(90.0 - START_POSE_FORWARD_DEG) + rng.uniform(-4, 4)
        e2, fe2 = rng.uniform(-3, 3), rng.uniform(-3, 3)
        self.start = _pose((a, e, a + 90.0, fe), _mirror_arm((a2, e2, a2 + 90.0, fe2)))
        ext = (-12.0 + rng.uniform(-3, 3), -4.0 + rng.uniform(-3, 2), -9.0 + rng.uniform(-3, 3), -2.0)
        ext_l = (-12.0 + rng.uniform(-3, 3), -4.0 + rng.uniform(-3, 2), -9.0 + rng.uniform(-3, 3), -2.0)
        self.extended = _pose(ext, _mirror_arm(ext_l))
        # Arms hanging by the sides, just clear of the trunk (more so for a broader one), the
        # forearms nearly vertical (the table edge is right in front).
        tilt = 8.0 + 10.0 * (subject.girth - 1.0)
        hang = (-85.0, -(90.0 - tilt), 0.0, -86.0)
        self.hanging = _pose(hang, _mirror_arm(hang))

    def fk(self, pose: np.ndarray) -> np.ndarray:
        return self.body.fk(pose[None], np.array([[0.0, 0.0, self.body.hip]]))[0]

    def clearance(self, pose: np.ndarray) -> float:
        return float(arm_clearance(self.s, self.fk(pose)))

    # action 1
    def wave(self, amp: float) -> np.ndarray:
        """Both extended arms turned ``amp`` degrees towards the left (negative: right)."""
        p = self.extended.copy()
        p[[3, 5, 7, 9]] += amp
        p[YAW] = 4.0 * amp / 35.0
        return p

    # actions 2 and 6
    def crossed(self, cu: float, past: float, progress: float = 1.0) -> np.ndarray:
        """Arms crossed horizontally in front, right arm on top, upper arms turned in by ``cu``
        degrees and each wrist ``past`` metres beyond the midline; lowers the left arm until the
        forearms clear each other. ``progress`` < 1 gives the approach: the same heights, the
        arms not yet turned in (so the upper arm gets above the lower one before they meet)."""
        s = self.s
        reach_y = (s.shoulder_width / 2.0 + past - s.upper_arm * np.sin(np.radians(cu))) / s.forearm
        cf = float(np.degrees(np.arcsin(np.clip(reach_y, 0.2, np.sin(np.radians(70.0))))))
        for drop in np.arange(3.0, 30.0, 1.0):
            p = _pose((cu, -2.0, cf, 0.0), (-cu, -2.0 - drop, -cf, -drop))
            if self.clearance(p) >= 0.008:
                break
        if progress < 1.0:
            ext = self.extended
            for arm in (R_ARM, L_ARM):
                az = p[arm][[0, 2]]
                p[arm.start + np.array([0, 2])] = ext[arm][[0, 2]] + progress * (az - ext[arm][[0, 2]])
        return p

    def side_open(self) -> np.ndarray:
        """Right arm out to the side and down (on its way to the back), left arm extended."""
        return _pose((-100.0, -35.0, -125.0, -40.0), tuple(self.extended[L_ARM]), yaw=-2.0)

    def behind_back(self) -> np.ndarray:
        """Right hand on the lower back, left arm extended in front."""
        s, b = self.s, self.body
        target = np.array(
            [-(s.torso_depth / 2.0 + s.forearm_radius + 0.06), -0.04, 0.11 * s.height]
        )
        u, f = _ik(b.shoulder("R"), target, s.upper_arm, s.forearm, np.array([-0.6, -1.0, 0.0]))
        return _pose(_arm_from_dirs(u, f, -140.0, -250.0), tuple(self.extended[L_ARM]), yaw=-4.0)

    def opened(self, amp: float) -> np.ndarray:
        """Arms straight-ish, spread forward-sideways (uncrossed, action 6)."""
        return _pose((-amp, -6.0, -amp + 5.0, -4.0), _mirror_arm((-amp, -6.0, -amp + 5.0, -4.0)))

    # action 3
    def vertical_cross(self, reach_frac: float, wrist_y: float = 0.03) -> np.ndarray:
        """Forearms raised and crossed at the wrists in front of the face, right arm in front,
        its wrist ``reach_frac`` of the arm's reach from the shoulder (``wrist_y`` > 0: the right
        wrist is that far left of the midline; < 0: not yet crossed)."""
        s, b = self.s, self.body
        sh_z = b.shoulder("R")[2]
        rise = 0.13
        dy = s.shoulder_width / 2.0 + wrist_y
        x_front = np.sqrt(max((reach_frac * s.reach()) ** 2 - dy * dy - rise * rise, 0.04))
        for depth in np.arange(0.08, 0.3, 0.01):
            tr = np.array([x_front, wrist_y, sh_z + rise])
            tl = np.array([x_front - depth, -wrist_y, sh_z + rise])
            ur, fr = _ik(b.shoulder("R"), tr, s.upper_arm, s.forearm, np.array([0.3, -0.2, -1.0]))
            ul, fl = _ik(b.shoulder("L"), tl, s.upper_arm, s.forearm, np.array([0.3, 0.2, -1.0]))
            # The trunk turns a little with the arm that reaches further forward.
            p = _pose(_arm_from_dirs(ur, fr, -30.0, 40.0), _arm_from_dirs(ul, fl, 30.0, -40.0), yaw=2.0)
            if self.clearance(p) >= 0.008:
                return p
        return p

    # action 4
    def high_five(self) -> np.ndarray:
        s, b = self.s, self.body
        sh = b.shoulder("R")
        # Palms together: the wrists are about a wrist's thickness apart.
        dy, dz = s.shoulder_width / 2.0 - max(0.04, s.forearm_radius + 0.008), 0.14
        x = np.sqrt(max((0.9 * s.reach()) ** 2 - dy * dy - dz * dz, 0.01))
        ur, fr = _ik(sh, sh + np.array([x, dy, dz]), s.upper_arm, s.forearm, np.array([-0.2, -1.0, -0.6]))
        arm = _arm_from_dirs(ur, fr, -20.0, 0.0)
        return _pose(arm, _mirror_arm(arm))

    def touch_table(self, x_world: float, y_off: float, hf: np.ndarray) -> np.ndarray:
        """Right hand flat on the table at (x_world, station y - y_off), the trunk leaning as
        far forward as needed; the left arm keeps its high-five pose."""
        s, b = self.s, self.body
        sx, sy = s.station
        hip = np.array([sx, sy, b.hip])
        target_w = np.array([x_world, sy - y_off, TOUCH_WRIST_Z])
        yaw, roll = 4.0, 4.0
        pitch = 45.0
        for p in np.arange(0.0, 45.0, 0.5):
            R = yaw_pitch_roll(np.array(yaw), np.array(p), np.array(roll))
            local = R.T @ (target_w - hip)
            if np.linalg.norm(local - b.shoulder("R")) <= 0.92 * s.reach():
                pitch = min(45.0, p + 2.0)
                break
        R = yaw_pitch_roll(np.array(yaw), np.array(pitch), np.array(roll))
        local = R.T @ (target_w - hip)
        u, f = _ik(b.shoulder("R"), local, s.upper_arm, s.forearm, np.array([-0.3, -1.0, 0.4]))
        return _pose(_arm_from_dirs(u, f, -30.0, -10.0), tuple(hf[L_ARM]), yaw=yaw, pitch=pitch, roll=roll)

    # action 5
    def stacked(self) -> np.ndarray:
        """Forearms horizontal, right on top, each hand at the other arm's elbow."""
        s, b = self.s, self.body
        grip = 0.045  # the wrist stops this short of the other elbow (the hand wraps it)
        sep = float(np.clip(2.0 * s.forearm_radius + 0.006, 0.07, 0.088))
        sh_r, sh_l = b.shoulder("R"), b.shoulder("L")
        z_top = sh_r[2] - 0.09
        elbows = []
        for sh, y, z in ((sh_r, -(s.forearm + grip) / 2.0, z_top), (sh_l, (s.forearm + grip) / 2.0, z_top - sep)):
            dy, dz = y - sh[1], z - sh[2]
            dx = np.sqrt(max(s.upper_arm**2 - dy * dy - dz * dz, (0.3 * s.upper_arm) ** 2))
            u = np.array([dx, dy, dz])
            u /= np.linalg.norm(u)
            elbows.append(sh + s.upper_arm * u)
        er, el = elbows
        fr = np.array([el[0] - er[0], el[1] - er[1], 0.0])
        fl = -fr
        ur, ul = (er - sh_r) / s.upper_arm, (el - sh_l) / s.upper_arm
        return _pose(_arm_from_dirs(ur, fr, -10.0, 80.0), _arm_from_dirs(ul, fl, 10.0, -80.0), yaw=1.5)


# --------------------------------------------------------------------------------------------
# Scripts


@dataclass
class _RepParams:
    tempo: np.ndarray  # per repetition
    amp: np.ndarray  # action-specific amplitude per repetition
    amp2: np.ndarray
    first_side: str
    hold_jitter: np.ndarray  # multiplicative, per key


def _build_keys(
    action: int, P: _Poses, n_reps: int, rp: _RepParams, start_hold: float, walk: _Walk | None
) -> list[_Key]:
    """The script of key poses for ``n_reps`` repetitions of ``action`` (thesis section 4.2)."""
    sides = ["R", "L"] if rp.first_side == "R" else ["L", "R"]
    keys: list[_Key] = []
    jit = iter(rp.hold_jitter)

    def add(pose: np.ndarray, hold: float = 0.0, label: str = "", **kw) -> None:
        keys.append(_Key(pose=pose, hold=hold * next(jit) if hold else 0.0, label=label, **kw))

    if walk is not None:
        # Walk in facing the way we go, turn to the table while slowing down, then raise the arms.
        turn_start = max(0.0, walk.duration - 1.0)
        facing = P.hanging.copy()
        facing[YAW] = walk.heading_deg
        keys.append(_Key(pose=facing, label="walk"))
        keys.append(_Key(pose=facing, dur=max(turn_start, 1e-3), label="walk"))
        keys.append(_Key(pose=P.hanging, dur=walk.duration + 0.2 - turn_start, label="arrive"))
        # Raise the arms sideways first, so the hands come up clear of the table edge.
        lift = P.hanging.copy()
        lift[R_ARM] = (-85.0, -30.0, -60.0, -50.0)
        lift[L_ARM] = _mirror_arm((-85.0, -30.0, -60.0, -50.0))
        add(lift, label="lift", via=True)
        add(P.start, hold=start_hold, label="start")
    else:
        keys.append(_Key(pose=P.start, hold=start_hold, label="start"))

    def side_of(r: int) -> str:
        return sides[r % 2]

    if action == 1:
        add(P.extended, 0.15, "extend")
        for r in range(n_reps):
            a = rp.amp[r]
            first = 1.0 if rp.first_side == "L" else -1.0
            add(P.wave(first * a), 0.12, "wave", rep=r)
            add(P.wave(-first * a), 0.12, "wave", rep=r)
        add(P.extended, 0.15, "extend")
    elif action == 2:
        add(P.extended, 0.15, "extend")
        for r in range(n_reps):
            side = side_of(r)
            # The arm that goes to the back is the lower one of the cross, so it drops out freely.
            top = side_of(r + 1)
            add(_sided(P.crossed(rp.amp[r], rp.amp2[r], 0.3), top), 0.0, "approach", via=True, rep=r)
            add(_sided(P.crossed(rp.amp[r], rp.amp2[r]), top), 0.25, "cross", rep=r)
            add(_sided(P.side_open(), side), 0.0, "uncross", via=True, rep=r)
            add(_sided(P.behind_back(), side), 0.35, "back", rep=r)
            add(_sided(P.side_open(), side), 0.0, "return", via=True, rep=r)
    elif action == 3:
        add(P.extended, 0.15, "extend")
        for r in range(n_reps):
            # Via a pose with the wrists up but not yet crossed, so the rear arm stays behind.
            add(_sided(P.vertical_cross(rp.amp[r], -0.09), side_of(r)), 0.0, "raise", via=True, rep=r)
            add(_sided(P.vertical_cross(rp.amp[r]), side_of(r)), 0.3, "cross", rep=r)
            add(_sided(P.vertical_cross(rp.amp[r], -0.09), side_of(r)), 0.0, "uncross", via=True, rep=r)
            add(P.extended, 0.15, "extend", rep=r)
    elif action == 4:
        hf = P.high_five()
        add(hf, 0.3, "high_five")
        for r in range(n_reps):
            add(_sided(P.touch_table(rp.amp[r], rp.amp2[r], hf), side_of(r)), 0.5, "touch", rep=r)
            add(hf, 0.3, "high_five", rep=r)
    elif action == 5:
        add(P.extended, 0.15, "extend")
        for r in range(n_reps):
            add(_sided(P.stacked(), side_of(r)), 0.8, "stack", rep=r)
            add(P.extended, 0.2, "separate", rep=r)
    elif action == 6:
        add(P.extended, 0.15, "extend")
        for r in range(n_reps):
            add(_sided(P.crossed(rp.amp[r], rp.amp2[r], 0.3), side_of(r)), 0.0, "approach", via=True, rep=r)
            add(_sided(P.crossed(rp.amp[r], rp.amp2[r]), side_of(r)), 0.25, "cross", rep=r)
            add(P.opened(rp.amp[r] + 35.0), 0.15, "open", rep=r)
    else:
        raise ValueError(f"action must be 1..6, got {action}")
    add(P.start, 0.5, "start")
    return keys


def _rep_params(action: int, rng: np.random.Generator, n_max: int = 4) -> _RepParams:
    tempo = rng.uniform(0.87, 1.15, n_max)
    if action == 1:
        amp, amp2 = rng.uniform(28.0, 40.0, n_max), np.zeros(n_max)
    elif action in (2, 6):
        amp, amp2 = rng.uniform(10.0, 16.0, n_max), rng.uniform(0.05, 0.09, n_max)
    elif action == 3:
        amp, amp2 = rng.uniform(0.77, 0.84, n_max), np.zeros(n_max)
    elif action == 4:
        amp, amp2 = rng.uniform(0.47, 0.53, n_max), rng.uniform(0.17, 0.24, n_max)
    else:
        amp, amp2 = np.zeros(n_max), np.zeros(n_max)
    side = "R" if rng.random() < 0.5 else "L"
    jitter = rng.uniform(0.8, 1.25, 64)
    return _RepParams(tempo=tempo, amp=amp, amp2=amp2, first_side=side, hold_jitter=jitter)


def action_motion(
    subject: Subject,
    action: int,
    *,
    fps: float = THESIS_FPS,
    n_frames: int | None = None,
    seed: int = 0,
) -> ActionMotion:
    """The 5six ``action`` (1-6) performed by ``subject``.

    The duration is ``n_frames / fps``; without ``n_frames`` it is the thesis's Table 4.1 count
    at 5 Hz whatever ``fps`` (so 30 Hz gives the same motion with 6x the frames) and ``n_frames``
    becomes that duration times ``fps``. The action is repeated 2-4 times (seeded, as many as fit
    at human speed); the same (subject, action, seed, duration) gives the same motion.
    A subject id not in Table 4.1 (e.g. from ``make_subject``) gets the action's average count.
    Raises ``ValueError`` for an unknown action, a non-positive fps or fewer than 2 frames.
    """
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {ACTIONS}, got {action}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if n_frames is None:
        count = FRAME_COUNTS.get((subject.id, action))
        if count is None:  # a body of our own: the action's average length
            count = round(np.mean([n for (_, a), n in FRAME_COUNTS.items() if a == action]))
        duration = count / THESIS_FPS
        n_frames = int(round(duration * fps))
    else:
        duration = n_frames / fps
    if n_frames < 2:
        raise ValueError(f"need at least 2 frames, got {n_frames}")

    ss = np.random.SeedSequence([int(seed) % 2**32, int(subject.id) % 2**32, action])
    rng = np.random.default_rng(ss)
    P = _Poses(subject, rng)
    rp = _rep_params(action, rng)
    start_hold = rng.uniform(0.8, 1.3) if action != 6 else rng.uniform(0.5, 0.9)
    sway = _Sway(
        amp_y=rng.uniform(0.005, 0.009),
        period_y=rng.uniform(5.0, 8.0),
        phase_y=rng.uniform(0, 2 * np.pi),
        amp_x=rng.uniform(0.002, 0.005),
        period_x=rng.uniform(6.0, 10.0),
        phase_x=rng.uniform(0, 2 * np.pi),
        breath_deg=rng.uniform(0.3, 0.6),
        period_b=rng.uniform(3.5, 5.0),
        phase_b=rng.uniform(0, 2 * np.pi),
    )
    walk = None
    if action == 6:
        sx, sy = subject.station
        walk = _Walk(
            start=(-0.22 + rng.uniform(-0.03, 0.03), 1.5 + rng.uniform(-0.05, 0.1)),
            end=(sx, sy),
            speed=rng.uniform(0.85, 1.0),
            t_up=0.7,
            t_down=0.9,
            swing_deg=rng.uniform(7.0, 10.0),
        )
    preferred = int(rng.integers(2, 5))

    body = _Body(subject)
    options = {}
    for n in (2, 3, 4):
        keys = _build_keys(action, P, n, rp, start_hold, walk)
        spline, labels, stretch = _schedule(body, keys, duration, rp.tempo)
        options[n] = (spline, labels, stretch)
    fits = [n for n in (2, 3, 4) if STRETCH_RANGE[0] <= options[n][2] < STRETCH_RANGE[1]]
    if fits:
        n_reps = preferred if preferred in fits else fits[int(rng.integers(len(fits)))]
    elif options[4][2] >= STRETCH_RANGE[1]:
        n_reps = 4
    else:
        n_reps = 2
    spline, labels, _ = options[n_reps]
    return ActionMotion(subject, action, duration, n_frames, fps, seed, n_reps, spline, labels, sway, walk)
