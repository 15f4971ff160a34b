"""Procedural upper-body motion over the human range of motion (issue 11), our own and licence-free.

A clip is a person (1.50-2.00 m, Winter's proportions) and a script of key poses joined by
minimum-jerk moves (Flash & Hogan 1985: every channel goes from one key to the next with
``10 s^3 - 15 s^4 + 6 s^5``, so each move starts and ends at rest with a bell-shaped velocity),
with holds between them. The channels of a key pose: the whole body's yaw (turning on the feet,
+ to the left), the trunk's pitch (leaning forwards about the hips) and roll, the root position
on the floor (stepping, walking), and per arm four angles (right arm convention; the left arm is
its mirror image in the torso's sagittal plane):

- ``plane`` (deg): the plane of elevation of the upper arm, about the vertical (ISB globe
  convention, Wu et al. 2005): 0 = the frontal plane (abduction, sideways), 90 = forwards
  (flexion), above 90 across the body (horizontal adduction), below 0 behind the frontal plane
  (horizontal abduction; -90 = extension straight back);
- ``elev`` (deg): elevation of the upper arm in that plane, 0 hanging, 90 horizontal, 180 up;
- ``rot`` (deg): axial rotation of the humerus, + internal, - external; 0 = a forearm bent
  90 deg at the elbow points forwards (arm hanging) or forwards (arm abducted 90 deg);
- ``flex`` (deg): elbow flexion, 0 straight.

Range of motion the generator keeps to (degrees; AAOS, Greene & Heckman 1994, as tabulated by
Norkin & White, *Measurement of Joint Motion*, 5th ed., 2016, Table A.1; Soucie et al. 2011,
Haemophilia 17:500-507, measured 674 healthy people aged 2-69 and found adult means mostly a
little below these, so the values below are the upper end of normal, not a typical person):

=============================  ==========  =================================================
movement                       AAOS / N&W  used here
=============================  ==========  =================================================
shoulder flexion               0-180       elevation in the forward plane up to 180
shoulder abduction             0-180       elevation in the frontal plane up to 180
shoulder extension             0-60        plane -90 (straight back): elevation up to 60
horizontal abduction           0-45        plane down to -45 at 90 deg elevation
horizontal adduction           0-135       plane up to 135 (45 deg past straight forwards)
internal (medial) rotation     0-70        rot up to +70
external (lateral) rotation    0-90        rot down to -90
elbow flexion                  0-150       flex 0-150
thoracolumbar flexion          0-80        trunk pitch 0-45 (issue 11: leaning forwards)
thoracolumbar lateral flexion  0-35        trunk roll within +-8
turning                        (feet)      whole-body yaw within +-90 of facing the table
=============================  ==========  =================================================

Behind the frontal plane the elevation limit falls linearly from 180 (plane 0) to 90 (plane
-45, horizontal abduction 45) and to 60 (plane -90, extension 60): :func:`max_elevation`.

Body proportions (Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., 2009,
Fig. 4.1, fractions of the standing height H): upper arm 0.186 H, forearm 0.146 H, hand 0.108 H,
shoulder (acromion) height 0.818 H, biacromial width 0.259 H; the shoulder joint centres sit
about 0.02 H inside the acromia, so 0.22 H apart. Each clip scales these by a person's own
factors (+-5%) and a girth of 0.85-1.25. The trunk, neck and head are placed as
:mod:`.subjects` does (chest 0.74 H, neck 0.82 H, hip pivot 0.52 H).

Speeds: every move is timed so its peak wrist speed (both arms, trunk turning and stepping
included) is the move's target speed, at most ``V_WRIST_MAX`` (2.5 m/s; fast reaching and
waving peak at 1.5-3 m/s, e.g. Flash & Hogan's point-to-point reaches at about 1 m/s, so 2.5 is
the quick end of what a clinician does at a table). Walking peaks at 1.3 m/s, turning at
180 deg/s. Poses are sampled from families (hands above the head, reaching forwards, sideways,
across, behind the back, at the face, at the chest, onto the table, waving), every sample along
a move is checked (the arms clear the trunk, the head and each other, the hands stay out of the
table and above the knees, the range of motion holds) and a key that fails is drawn again.

Output: :class:`ProceduralMotion`, a :class:`~.actions.Motion` in the person frame of DESIGN's
Motion CSV (origin on the floor under the chest at t = 0, +X facing the table, +Y left, +Z up;
nine joints in DESIGN's order), so a :class:`~.workcell.Sequence` takes it directly and
:meth:`ProceduralMotion.write_csv` writes it as a motion CSV.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..transforms import yaw_pitch_roll
from ..joints import (CHEST, HEAD, L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, NECK, R_ELBOW, R_SHOULDER,
                      R_WRIST)
from .actions import Motion, arm_clearance
from .scene import TABLE_TOP, TABLE_X, TABLE_Y
from .subjects import Subject, make_subject

# -- limits (see the module docstring) ----------------------------------------------------------
ELEV_MAX = 180.0
EXTENSION_MAX = 60.0  # elevation limit straight back (plane -90)
HORIZONTAL_ABDUCTION_MAX = 45.0  # plane limit at 90 deg elevation
PLANE_RANGE = (-90.0, 135.0)  # horizontal adduction 135 from abduction
ROT_RANGE = (-90.0, 70.0)  # external 90, internal 70
FLEX_RANGE = (0.0, 150.0)
PITCH_RANGE = (-3.0, 45.0)
ROLL_RANGE = (-8.0, 8.0)
YAW_RANGE = (-90.0, 90.0)
V_WRIST_MAX = 2.5  # m/s
V_WALK_MAX = 1.3  # m/s
YAW_RATE_MAX = 180.0  # deg/s
HEIGHT_RANGE = (1.50, 2.00)
# Winter 2009, Fig. 4.1 (fractions of height)
WINTER_UPPER_ARM = 0.186
WINTER_FOREARM = 0.146
SHOULDER_CENTRES = 0.22  # biacromial 0.259 H less the acromion-to-joint-centre offsets

# channels of a key pose
YAW, PITCH, ROLL, RX, RY = range(5)
R_ARM = slice(5, 9)
L_ARM = slice(9, 13)
N_CHANNELS = 13
PLANE, ELEV, ROT, FLEX = range(4)  # within an arm's four

CATEGORIES: tuple[str, ...] = ("overhead", "reach_forward", "reach_side", "reach_across", "behind_back",
                               "face", "bimanual", "lean", "turn", "step", "walk", "still", "fast")

# Arm pose families, right-arm convention: (plane, elev, rot, flex) ranges in degrees.
FAMILIES: dict[str, tuple[tuple[float, float], ...]] = {
    "rest": ((-15.0, 5.0), (10.0, 25.0), (-10.0, 30.0), (5.0, 20.0)),
    # scrubbed clinicians keep their hands in front of the chest, above the waist
    "sterile": ((25.0, 70.0), (10.0, 35.0), (10.0, 50.0), (95.0, 130.0)),
    "overhead": ((0.0, 120.0), (140.0, 180.0), (-60.0, 20.0), (5.0, 70.0)),
    "forward": ((70.0, 110.0), (50.0, 110.0), (-20.0, 40.0), (0.0, 45.0)),
    "side": ((-20.0, 25.0), (60.0, 120.0), (-45.0, 30.0), (0.0, 45.0)),
    "across": ((100.0, 135.0), (70.0, 110.0), (0.0, 60.0), (0.0, 50.0)),
    "behind": ((-90.0, -40.0), (15.0, 55.0), (35.0, 70.0), (50.0, 120.0)),
    "face": ((60.0, 120.0), (30.0, 80.0), (-90.0, -30.0), (120.0, 150.0)),
    "chest": ((70.0, 120.0), (15.0, 50.0), (0.0, 60.0), (70.0, 130.0)),
    "table": ((60.0, 110.0), (25.0, 75.0), (-10.0, 40.0), (0.0, 45.0)),
    "wave": ((-10.0, 40.0), (90.0, 150.0), (-80.0, -30.0), (30.0, 110.0)),
}


class ProceduralError(ValueError):
    """A bad clip specification (unknown category, height outside the range, bad duration)."""


def max_elevation(plane: np.ndarray) -> np.ndarray:
    """Largest humeral elevation (deg) in a plane of elevation (deg): 180 in front of the frontal
    plane, falling to 90 at -45 (horizontal abduction 45) and to 60 at -90 (extension 60)."""
    p = np.asarray(plane, dtype=float)
    mid = ELEV_MAX + (90.0 - ELEV_MAX) * (-p / HORIZONTAL_ABDUCTION_MAX)
    back = 90.0 + (EXTENSION_MAX - 90.0) * ((-p - 45.0) / 45.0)
    return np.where(p >= 0.0, ELEV_MAX, np.where(p >= -45.0, mid, back))


def rom_ok(arm: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Whether arm angles (..., 4) (plane, elev, rot, flex) are inside the range of motion."""
    a = np.asarray(arm, dtype=float)
    p, e, r, f = a[..., PLANE], a[..., ELEV], a[..., ROT], a[..., FLEX]
    return ((p >= PLANE_RANGE[0] - tol) & (p <= PLANE_RANGE[1] + tol) & (e >= -tol)
            & (e <= max_elevation(p) + tol) & (r >= ROT_RANGE[0] - tol) & (r <= ROT_RANGE[1] + tol)
            & (f >= FLEX_RANGE[0] - tol) & (f <= FLEX_RANGE[1] + tol))


def arm_directions(arm: np.ndarray, left: bool) -> tuple[np.ndarray, np.ndarray]:
    """Unit upper-arm and forearm directions (N, 3) in the torso frame (x forwards, y left, z up)
    of arm angles (N, 4): R = Rz(plane) Rx(-elev) Rz(rot) turns the hanging arm (0, 0, -1) with
    its flexion direction (1, 0, 0); the forearm is the upper arm bent by ``flex`` towards it.
    The left arm is the mirror image (y negated)."""
    a = np.radians(np.atleast_2d(arm))
    p, e, r, f = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
    sp, cp, se, ce, sr, cr = np.sin(p), np.cos(p), np.sin(e), np.cos(e), np.sin(r), np.cos(r)
    up = np.stack([se * sp, -se * cp, -ce], axis=-1)
    # Rz(rot) (1,0,0) = (cr, sr, 0); Rx(-e): (x, y ce, -y se); Rz(p)
    x, y, z = cr, sr * ce, -sr * se
    n = np.stack([x * cp - y * sp, x * sp + y * cp, z], axis=-1)
    fore = np.cos(f)[:, None] * up + np.sin(f)[:, None] * n
    if left:
        up = up * np.array([1.0, -1.0, 1.0])
        fore = fore * np.array([1.0, -1.0, 1.0])
    return up, fore


def _minimum_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _minimum_jerk_rate(s: np.ndarray) -> np.ndarray:
    """d/ds of the minimum-jerk profile divided by its peak (1.875): 0 at the ends, 1 midway."""
    s = np.clip(s, 0.0, 1.0)
    return 30.0 * s * s * (1.0 - s) ** 2 / 1.875


def person(height: float, rng: np.random.Generator, id: int = 200) -> Subject:
    """A body of ``height`` (m) with Winter's proportions, each scaled by its own +-5%, and a
    girth of 0.85-1.25. Raises ProceduralError for a height outside 1.50-2.00 m."""
    if not HEIGHT_RANGE[0] - 1e-9 <= height <= HEIGHT_RANGE[1] + 1e-9:
        raise ProceduralError(f"height {height} m outside {HEIGHT_RANGE[0]}-{HEIGHT_RANGE[1]} m")
    k = rng.uniform(0.95, 1.05, 3)
    return make_subject(id, height, upper_arm=WINTER_UPPER_ARM * height * k[0], forearm=WINTER_FOREARM * height * k[1],
                        shoulder_width=SHOULDER_CENTRES * height * k[2], girth=float(rng.uniform(0.85, 1.25)))


@dataclass(frozen=True)
class _Geometry:
    """What the joints of a pose need of the body (torso frame, relative to the hip pivot)."""

    subject: Subject

    @property
    def hip(self) -> float:
        return self.subject.hip_height()

    def trunk(self) -> np.ndarray:
        s, h = self.subject, self.subject.hip_height()
        half = s.shoulder_width / 2.0
        return np.array([[0.0, 0.0, s.chest_height() - h], [0.0, 0.0, s.neck_height() - h],
                         [0.0, 0.0, s.head_height() - h], [0.0, -half, s.shoulder_height() - h],
                         [0.0, half, s.shoulder_height() - h]])


@dataclass
class _Segment:
    t0: float
    dur: float
    q0: np.ndarray
    q1: np.ndarray
    walk: bool = False  # swing the arms with the stride
    phase0: float = 0.0  # gait phase at the start (rad)


@dataclass
class ProceduralMotion(Motion):
    """One procedural clip: ``joints(t)`` (9, 3) or (N, 9, 3) in the person frame (m)."""

    subject: Subject
    category: str
    name: str
    segments: list[_Segment]
    duration: float
    seed: int
    sway: np.ndarray = field(default_factory=lambda: np.zeros(6))  # amp x, y (m), periods (s), phases
    stride: float = 1.3  # m per gait cycle
    swing_deg: float = 18.0
    bob: float = 0.02  # m, peak of the vertical bob at full stepping speed

    # -- channels ---------------------------------------------------------------------------
    def channels(self, t: float | np.ndarray) -> np.ndarray:
        """Key-pose channels (N, 13) at times t (s): yaw, pitch, roll, root x, y, right arm's
        plane, elev, rot, flex, left arm's (degrees and metres)."""
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        return self._eval(tt)[0]

    def _eval(self, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        starts = np.array([s.t0 for s in self.segments])
        k = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(self.segments) - 1)
        q = np.empty((tt.size, N_CHANNELS))
        swing = np.zeros(tt.size)
        bob = np.zeros(tt.size)
        for i in np.unique(k):
            seg = self.segments[i]
            m = k == i
            s = np.clip((tt[m] - seg.t0) / seg.dur, 0.0, 1.0) if seg.dur > 0 else np.ones(m.sum())
            w = _minimum_jerk(s)[:, None]
            q[m] = seg.q0 + w * (seg.q1 - seg.q0)
            dist = float(np.hypot(*(seg.q1[RX:RY + 1] - seg.q0[RX:RY + 1])))
            if dist > 0.05:
                rate = _minimum_jerk_rate(s)
                ph = seg.phase0 + 2.0 * np.pi * dist * w[:, 0] / self.stride
                bob[m] = self.bob * min(1.0, dist / 0.6) * rate * 0.5 * (1.0 - np.cos(2.0 * ph))
                if seg.walk:
                    swing[m] = self.swing_deg * rate * np.sin(ph)
        return q, swing, bob

    # -- joints -----------------------------------------------------------------------------
    def joints(self, t: float | np.ndarray) -> np.ndarray:
        """The nine joints at ``t`` (s; a scalar: (9, 3), an array: (T, 9, 3)), person frame, m;
        ``t`` is clipped to the clip's duration."""
        scalar = np.ndim(t) == 0
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        q, swing, bob = self._eval(tt)
        j = pose_joints(self.subject, q, swing)
        sx = self.sway
        drift = np.stack([sx[0] * (np.sin(2 * np.pi * tt / sx[2] + sx[4]) - np.sin(sx[4])),
                          sx[1] * (np.sin(2 * np.pi * tt / sx[3] + sx[5]) - np.sin(sx[5])),
                          -bob], axis=-1)
        j = j + drift[:, None, :]
        return j[0] if scalar else j

    def bone_lengths(self) -> np.ndarray:
        """Exact bone lengths of ``joints.BONES`` (constant over the clip)."""
        g = _Geometry(self.subject).trunk()
        cn, nh = g[1, 2] - g[0, 2], g[2, 2] - g[1, 2]
        cs = float(np.linalg.norm(g[3] - g[0]))
        s = self.subject
        return np.array([cn, nh, cs, s.upper_arm, s.forearm, cs, s.upper_arm, s.forearm])

    def write_csv(self, path: str | Path, fps: float = 30.0) -> None:
        """Write the clip as a motion CSV sampled at ``fps`` (DESIGN's Motion CSV)."""
        from .motion_csv import write_motion_csv

        n = int(np.floor(self.duration * fps + 1e-9)) + 1
        t = np.arange(n) / float(fps)
        write_motion_csv(path, t, self.joints(t))


def pose_joints(subject: Subject, q: np.ndarray, swing: np.ndarray | None = None) -> np.ndarray:
    """Joints (N, 9, 3) of channel vectors (N, 13) (no sway or bob); ``swing`` (N,) in degrees
    swings the right arm forwards and the left backwards about the shoulder line (walking)."""
    q = np.atleast_2d(q)
    n = q.shape[0]
    geo = _Geometry(subject)
    off = geo.trunk()
    local = np.empty((n, N_JOINTS, 3))
    for idx, row in zip((CHEST, NECK, HEAD, R_SHOULDER, L_SHOULDER), off):
        local[:, idx] = row
    for arm, sh, el, wr, left, sign in ((R_ARM, R_SHOULDER, R_ELBOW, R_WRIST, False, 1.0),
                                        (L_ARM, L_SHOULDER, L_ELBOW, L_WRIST, True, -1.0)):
        u, f = arm_directions(q[:, arm], left)
        if swing is not None:
            b = np.radians(sign * np.asarray(swing))[:, None]
            c, s = np.cos(b), np.sin(b)
            u = np.concatenate([c * u[:, :1] - s * u[:, 2:], u[:, 1:2], s * u[:, :1] + c * u[:, 2:]], axis=1)
            f = np.concatenate([c * f[:, :1] - s * f[:, 2:], f[:, 1:2], s * f[:, :1] + c * f[:, 2:]], axis=1)
        local[:, el] = local[:, sh] + subject.upper_arm * u
        local[:, wr] = local[:, el] + subject.forearm * f
    R = yaw_pitch_roll(q[:, YAW], q[:, PITCH], q[:, ROLL])
    hip = np.stack([q[:, RX], q[:, RY], np.full(n, geo.hip)], axis=-1)
    return np.einsum("nij,nkj->nki", R, local) + hip[:, None, :]


# -- validity of poses ----------------------------------------------------------------------------

def pose_problems(subject: Subject, q: np.ndarray, j: np.ndarray | None = None) -> np.ndarray:
    """Per pose (N,): True where it is not valid: range of motion, an arm inside the trunk or the
    head or the other arm, a hand in the table or below the knees."""
    q = np.atleast_2d(q)
    j = pose_joints(subject, q) if j is None else j
    bad = ~(rom_ok(q[:, R_ARM]) & rom_ok(q[:, L_ARM]))
    bad |= arm_clearance(subject, j) < 0.005
    s = subject
    R = yaw_pitch_roll(q[:, YAW], q[:, PITCH], q[:, ROLL])
    # the trunk as the renderer's chest ellipsoid (gown included), in the torso frame
    centre = j[:, CHEST] - 0.03 * R[:, :, 2]
    semi = np.array([0.5 * s.torso_depth * 1.12, 0.5 * s.torso_width * 1.12, 0.135 * s.height * 1.12])
    head_r = s.head_radius * 1.2
    for sh, el, wr in ((R_SHOULDER, R_ELBOW, R_WRIST), (L_SHOULDER, L_ELBOW, L_WRIST)):
        a, b, c = j[:, sh], j[:, el], j[:, wr]
        hand = c + (c - b) / np.maximum(np.linalg.norm(c - b, axis=-1, keepdims=True), 1e-9) * (0.5 * s.hand_length)
        # from the elbow on (the upper arm meets the trunk at the shoulder whatever the pose) to
        # the middle of the hand (the renderer's hand ellipsoid's centre)
        pts = [b, 0.5 * (b + c), c, hand]
        rads = [s.upper_arm_radius, s.forearm_radius, s.forearm_radius, 0.03]
        for p, r in zip(pts, rads):
            loc = np.einsum("nji,nj->ni", R, p - centre)  # world -> torso frame
            bad |= np.sum((loc / (semi + r)) ** 2, axis=-1) < 1.0
            bad |= np.linalg.norm(p - j[:, HEAD], axis=-1) < head_r + r
            over = (p[:, 0] > TABLE_X[0] - 0.01) & (p[:, 0] < TABLE_X[1]) & (np.abs(p[:, 1]) < TABLE_Y[1])
            bad |= over & (p[:, 2] < TABLE_TOP + r + 0.015)
            bad |= p[:, 2] < 0.3 * s.height
    return bad


# -- the script ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class ClipSpec:
    """What to generate: a category of :data:`CATEGORIES`, a seed, a height (m), seconds."""

    category: str
    seed: int
    height: float
    duration: float = 8.0
    name: str = ""


def _sample_arm(rng: np.random.Generator, family: str) -> np.ndarray:
    lo_hi = FAMILIES[family]
    a = np.array([rng.uniform(lo, hi) for lo, hi in lo_hi])
    a[ELEV] = min(a[ELEV], float(max_elevation(a[PLANE])))
    return a


def _family_ok(subject: Subject, q: np.ndarray, j: np.ndarray, fam: tuple[str, str]) -> bool:
    """The pose does what its family says (a hand above the head, behind the back, ...)."""
    R = yaw_pitch_roll(q[YAW:YAW + 1], q[PITCH:PITCH + 1], q[ROLL:ROLL + 1])[0]
    for f, (wr, side) in zip(fam, ((R_WRIST, -1.0), (L_WRIST, 1.0))):
        loc = R.T @ (j[wr] - j[CHEST])
        if f == "overhead" and j[wr, 2] < j[HEAD, 2] + 0.02:
            return False
        if f == "behind" and loc[0] > -0.5 * subject.torso_depth:
            return False
        if f == "across" and loc[1] * side > -0.02:
            return False
        if f == "face" and np.linalg.norm(j[wr] - (j[HEAD] + 0.08 * R[:, 0])) > 0.25:
            return False
    return True


class _Script:
    """Builds the segments of one clip."""

    def __init__(self, spec: ClipSpec, subject: Subject, rng: np.random.Generator):
        self.spec = spec
        self.s = subject
        self.rng = rng
        self.segments: list[_Segment] = []
        self.t = 0.0
        self.phase = 0.0
        # the rest pose: hands in front of the chest (a scrubbed clinician), or, in a third of
        # the clips, arms hanging just clear of the trunk (more so for a broader one)
        sterile = rng.random() < 0.67
        for _ in range(50):
            rest = np.zeros(N_CHANNELS)
            rest[R_ARM] = _sample_arm(rng, "sterile" if sterile else "rest")
            rest[L_ARM] = _sample_arm(rng, "sterile" if sterile else "rest")
            if not sterile:
                rest[R_ARM][ELEV] = rest[L_ARM][ELEV] = 12.0 + 12.0 * (subject.girth - 1.0) + rng.uniform(0, 8)
            if not pose_problems(subject, rest[None])[0]:
                break
        self.q = rest
        self.rest = rest.copy()

    def _timing(self, q0: np.ndarray, q1: np.ndarray, v: float, walk: bool) -> float | None:
        """Duration putting the move's peak wrist speed at ``v`` (and walking and turning under
        their limits); None if a sample along it is not a valid pose."""
        m = 41
        s = np.linspace(0.0, 1.0, m)
        w = _minimum_jerk(s)[:, None]
        q = q0 + w * (q1 - q0)
        dist = float(np.hypot(*(q1[RX:RY + 1] - q0[RX:RY + 1])))
        swing = None
        if walk and dist > 0.05:
            ph = self.phase + 2.0 * np.pi * dist * w[:, 0] / 1.3
            swing = 18.0 * _minimum_jerk_rate(s) * np.sin(ph)
        j = pose_joints(self.s, q, swing)
        if pose_problems(self.s, q, j).any():
            return None
        wrists = j[:, [R_WRIST, L_WRIST]]
        peak = float(np.max(np.linalg.norm(np.diff(wrists, axis=0), axis=-1))) * (m - 1)  # per unit duration
        dur = max(0.3, peak / v)
        dur = max(dur, 1.875 * dist / V_WALK_MAX, 1.875 * abs(q1[YAW] - q0[YAW]) / YAW_RATE_MAX)
        return dur

    def move(self, q1: np.ndarray, v: float, hold: float = 0.0, walk: bool = False) -> bool:
        dur = self._timing(self.q, q1, v, walk)
        if dur is None:
            return False
        seg = _Segment(self.t, dur, self.q.copy(), q1.copy(), walk, self.phase)
        self.segments.append(seg)
        dist = float(np.hypot(*(q1[RX:RY + 1] - self.q[RX:RY + 1])))
        self.phase += 2.0 * np.pi * dist / 1.3
        self.t += dur
        self.q = q1.copy()
        if hold > 0:
            self.hold(hold)
        return True

    def reach(self, q1: np.ndarray, v: float, hold: float = 0.0) -> bool:
        """:meth:`move` to ``q1``, or, when the direct path is blocked (a hanging hand would
        sweep through the table edge), by way of the arms lifted with the elbows bent: in the
        target's plane, or else in their own plane (the forearms raised beside the trunk, as a
        short person at the table lifts the hands before reaching across it: without it clip
        m30, 1.60 m, never left its rest pose)."""
        if self.move(q1, v, hold):
            return True
        for own in (False, True):
            mid = q1.copy()
            for arm in (R_ARM, L_ARM):
                if np.any(q1[arm] != self.q[arm]):
                    if own:
                        mid[arm][PLANE] = self.q[arm][PLANE]
                    mid[arm][ELEV] = min(max(self.q[arm][ELEV], q1[arm][ELEV], 35.0),
                                         float(max_elevation(mid[arm][PLANE])))
                    mid[arm][FLEX] = 110.0
                    mid[arm][ROT] = float(np.clip(q1[arm][ROT], 0.0, ROT_RANGE[1]))
            if pose_problems(self.s, mid[None])[0]:
                continue
            n = len(self.segments)
            t, q, ph = self.t, self.q.copy(), self.phase
            if self.move(mid, v) and self.move(q1, v, hold):
                return True
            del self.segments[n:]  # undo the half-made path
            self.t, self.q, self.phase = t, q, ph
        return False

    def hold(self, dur: float) -> None:
        self.segments.append(_Segment(self.t, dur, self.q.copy(), self.q.copy()))
        self.t += dur

    def key(self, fam: tuple[str, str], torso: dict | None = None, tries: int = 60) -> np.ndarray | None:
        """A valid key pose with the right arm from family fam[0], the left from fam[1]
        (None: the arm keeps its pose), the torso channels from ``torso`` (name -> value)."""
        for _ in range(tries):
            q = self.q.copy()
            for arm, f in ((R_ARM, fam[0]), (L_ARM, fam[1])):
                if f is not None:
                    q[arm] = _sample_arm(self.rng, f)
            for k, v in (torso or {}).items():
                q[k] = v
            j = pose_joints(self.s, q[None])[0]
            if pose_problems(self.s, q[None], j[None])[0]:
                continue
            if _family_ok(self.s, q, j, (fam[0] or "", fam[1] or "")):
                return q
        return None

    def speed(self) -> float:
        c = self.spec.category
        r = self.rng
        if c == "fast":
            return float(r.uniform(1.8, V_WRIST_MAX - 0.05))
        if c == "still":
            return float(r.uniform(0.3, 0.8))
        return float(r.uniform(2.0, V_WRIST_MAX - 0.05)) if r.random() < 0.15 else float(r.uniform(0.6, 1.8))


def _families_for(category: str, rng: np.random.Generator) -> tuple[str | None, str | None]:
    """The arms' families of the next key in a clip of ``category``."""
    main = {"overhead": ["overhead", "overhead", "side", "wave"], "reach_forward": ["forward", "forward", "table"],
            "reach_side": ["side", "side", "wave"], "reach_across": ["across", "across", "chest"],
            "behind_back": ["behind", "behind", "rest", "sterile"], "face": ["face", "face", "chest"],
            "lean": ["table", "forward", "rest"], "turn": ["forward", "side", "rest", "chest"],
            "step": ["rest", "forward", "chest", "sterile"], "walk": ["rest"], "still": ["rest", "chest", "sterile"],
            "fast": ["wave", "side", "forward", "across", "overhead"]}
    if category == "bimanual":
        fams = ["overhead", "forward", "side", "across", "chest", "face", "behind"]
        a = str(rng.choice(fams))
        if rng.random() < 0.5:
            return a, a  # together (mirror-symmetric families)
        return a, str(rng.choice(fams))  # apart
    pool = main[category]
    r = rng.random()
    if r < 0.4:
        return str(rng.choice(pool)), None if rng.random() < 0.5 else "rest"
    if r < 0.7:
        return None if rng.random() < 0.5 else "rest", str(rng.choice(pool))
    return str(rng.choice(pool)), str(rng.choice(pool))


def _torso_for(category: str, rng: np.random.Generator, q: np.ndarray) -> dict:
    """Torso and root channels of the next key in a clip of ``category``."""
    small = {YAW: float(rng.uniform(-15, 15)), PITCH: float(rng.uniform(0, 10)), ROLL: float(rng.uniform(-3, 3))}
    if category == "lean":
        p = float(rng.uniform(15, 45))
        # leaning far, people step back from the table edge
        return {**small, PITCH: p, RX: float(-0.35 * np.sin(np.radians(p)) + rng.uniform(-0.03, 0.03))}
    if category == "turn":
        yaw = float(rng.choice([-1, 1]) * rng.uniform(30, 90))
        # turning far, people step back from the table first (the arms would sweep over it)
        return {**small, YAW: yaw, RX: float(-0.35 * abs(yaw) / 90.0 + rng.uniform(-0.05, 0.02))}
    if category == "step":
        return {**small, RX: float(rng.uniform(-0.25, 0.0)), RY: float(np.clip(q[RY] + rng.choice([-1, 1])
                                                                              * rng.uniform(0.2, 0.5), -0.8, 0.8))}
    if category == "still":
        return {YAW: float(rng.uniform(-5, 5)), PITCH: float(rng.uniform(0, 5)), ROLL: 0.0}
    return small


def procedural_motion(spec: ClipSpec) -> ProceduralMotion:
    """One clip. Deterministic for ``spec``. Raises ProceduralError for an unknown category, a
    height outside 1.50-2.00 m or a duration under 2 s."""
    if spec.category not in CATEGORIES:
        raise ProceduralError(f"unknown category {spec.category!r}; expected one of {', '.join(CATEGORIES)}")
    if not spec.duration >= 2.0:
        raise ProceduralError(f"duration {spec.duration} s: need at least 2 s")
    rng = np.random.default_rng([spec.seed, 8111])
    subject = person(spec.height, rng, id=200 + spec.seed % 800)
    sc = _Script(spec, subject, rng)
    sc.hold(float(rng.uniform(0.4, 1.0)))
    c = spec.category
    end = spec.duration - 0.3
    guard = 0
    while sc.t < end and guard < 60:
        guard += 1
        if c == "walk" and guard % 3 == 1:
            _walk(sc)
            continue
        hold = float(rng.uniform(1.5, 3.0)) if c == "still" else float(rng.choice([0.0, rng.uniform(0.1, 0.8)]))
        done = False
        for _ in range(6):  # a key pose whose path from here is clear too
            q = sc.key(_families_for(c, rng), _torso_for(c, rng, sc.q))
            if q is not None and sc.reach(q, sc.speed(), hold):
                done = True
                break
        if not done:
            back = sc.rest.copy()
            back[:RY + 1] = sc.q[:RY + 1]
            back[PITCH] = min(back[PITCH], 10.0)
            if not sc.reach(back, sc.speed(), 0.2):
                sc.hold(0.3)
    sc.hold(max(0.1, spec.duration - sc.t + 0.1))
    sway = np.array([rng.uniform(0.004, 0.01), rng.uniform(0.006, 0.015), rng.uniform(3.5, 6.0), rng.uniform(2.5, 5.0),
                     rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi)])
    return ProceduralMotion(subject, c, spec.name or f"{c}_{spec.seed}", sc.segments, float(spec.duration), spec.seed,
                            sway)


def _walk(sc: _Script) -> None:
    """Turn to face along the table (+-y), walk 0.6-1.4 m (arms swinging), turn back to it."""
    rng = sc.rng
    q = sc.q.copy()
    side = 1.0 if q[RY] < 0.0 else -1.0
    if rng.random() < 0.35:
        side = -side
    target_y = float(np.clip(q[RY] + side * rng.uniform(0.6, 1.4), -1.1, 1.4))
    turned = sc.rest.copy()
    turned[RX], turned[RY] = float(rng.uniform(-0.45, -0.3)), q[RY]  # a step back from the table
    turned[YAW] = 90.0 * np.sign(target_y - q[RY])
    if not sc.move(turned, 1.0):
        sc.hold(0.3)
        return
    walked = turned.copy()
    walked[RY] = target_y
    sc.move(walked, 1.0, walk=True)
    back = sc.q.copy()
    back[YAW] = float(rng.uniform(-10, 10))
    sc.move(back, 1.0)
    closer = sc.q.copy()  # and a step back to the table
    closer[RX] = float(rng.uniform(-0.15, 0.0))
    sc.move(closer, 1.0, float(rng.uniform(0.0, 0.5)))


def clip_specs(n: int = 52, seed: int = 0, duration: float | None = None) -> list[ClipSpec]:
    """``n`` clips cycling through :data:`CATEGORIES`, heights spread evenly over 1.50-2.00 m
    (shuffled by ``seed``), 7-10 s each unless ``duration`` is given."""
    rng = np.random.default_rng([seed, 4242])
    heights = HEIGHT_RANGE[0] + (HEIGHT_RANGE[1] - HEIGHT_RANGE[0]) * (np.arange(n) + 0.5) / max(n, 1)
    heights = heights[rng.permutation(n)]
    out = []
    for i in range(n):
        cat = CATEGORIES[i % len(CATEGORIES)]
        d = float(rng.uniform(7.0, 10.0)) if duration is None else float(duration)
        out.append(ClipSpec(cat, 1000 * seed + i, float(round(heights[i], 3)), d, f"m{i + 1:02d}_{cat}"))
    return out
