"""The ``default`` tracker (issue 6): the thesis's arm model without the thesis's limits.

Same interface as :class:`.partitioned_tracker.ArmTracker` (``step(cloud, stamp) -> TrackResult``,
``reset()``, ``.frame``), and the same model underneath: cylinders on a kinematic tree whose arm
bones are directions of fixed length, scored by the cloud points inside (thesis 3.3). What is
different, one item per limit the thesis names:

* No body config and no start pose (thesis 3.3.4, 5.2): the torso (chest, neck, head,
  shoulders, yaw, lean) comes from :class:`.torso.TorsoTracker` every frame, so the
  shoulders move with the person (the walk-in of action 6) and the arm frames turn with the
  torso. The trunk (a box measured from the cloud in the first frames) and the head claim their
  points before any arm counts (an upper arm must not "explain" the gown's front or the neck).
  The arms are found from the data: every frame adds *proposals*, bones pointing at cloud points
  one bone length from the parent joint (:func:`.arm_search.shell_pick`), and while an arm is
  not held (the start, or after it was lost) a global search over all directions within the
  limits (every ``global_step_deg``).
* Bone lengths from the torso state (:class:`.torso.BoneLengthEstimator`: the median
  of its estimates, within 15% of the height's ratios), limb radii from circles fitted to the
  limbs' cross-sections (the surface seen, so a thick or thin arm gets a cylinder that holds
  it); both frozen once measured.
* A bad elbow is not passed on to the wrist (thesis 3.3.2, 4.5.2): the best few elbows each root
  a wrist search, and elbow and wrist are chosen *together* (upper-arm plus forearm inner points),
  then refined jointly by perturbing both.
* The two arms do not share points (thesis 3.3.3, Figs. 3.34, 4.33-4.35): the arm held with more
  confidence goes first and claims the points inside its cylinders; the other arm counts only
  unclaimed points and pays for a forearm that interpenetrates the first arm's
  (:mod:`.exclusive_count`). When the forearms are close the other order is weighed too. A
  forearm never counts its own upper arm's points either.
* Recovery (thesis 4.5.1, Fig. 4.16): a bone whose best cylinder holds too few points is
  reported missing; the proposals and, after ``lost_frames`` frames, the global search find it
  again when it comes back.
* Motion: an angular velocity per bone (half the hypotheses follow it, half stay: the 5six moves
  stop and turn back), noise scaled to the frame interval, so 5 Hz and 30 Hz both work; a soft
  prior (``prior_floor``) prefers, between hypotheses the cloud explains about equally well, the
  one nearer the track.

The optional TrackResult fields: ``sigma`` (the spread of the good hypotheses, at least
``min_joint_sigma``), ``predicted``/``predicted_sigma`` ``horizon_s`` ahead from
:class:`.prediction.JointPredictor` (a Kalman filter per joint).

Its accuracy and speed are measured by ``bench/default_vs_seed.py`` and ``bench/torso_bench.py``
(README, "The default profile against the seed").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..joints import CHEST, HEAD, L_SHOULDER, N_JOINTS, NECK, R_SHOULDER
from .arm_search import DirectionLimits, distinct_top, normalise_rows, perturb, place_bones, shell_pick, sphere_directions
from .body_config import BodyConfig
from .config import TrackerConfig
from .exclusive_count import ExclusiveGrid, cross_section, fit_circle, outside_claims, segment_distance
from .kinematics import ARM_JOINTS, SIDES, arm_frame, angles_of
from .likelihood import _finite_points
from .particle_filter import survival_diagnostic
from .prediction import JointPredictor
from .result import FILTERS, TrackResult
from .shapes import BodyShapes, Box, Cylinder, arm_cylinders, head_cylinder, torso_box
from .torso_source import TorsoSource

NOMINAL_DT = 0.2  # s: the thesis's 5 Hz; the motion noise is given per frame at this rate
# bone lengths as shares of the standing height (:mod:`.torso.state`'s anthropometry): the bounds
# the measured lengths are held within
UPPER_ARM_RATIO, FOREARM_RATIO = 0.172, 0.146
UP = np.array([0.0, 0.0, 1.0])


def body_rotation(body: BodyConfig) -> np.ndarray:
    """Rows forward, left, up of the torso: left along the shoulders, up from the chest to the
    neck made perpendicular to it (so a lean forward tilts the arm frames too), forward = left x up."""
    left = np.asarray(body.left_shoulder, float) - np.asarray(body.right_shoulder, float)
    n = np.linalg.norm(left)
    left = left / n if n > 1e-6 else np.array([0.0, 1.0, 0.0])
    up = np.asarray(body.neck, float) - np.asarray(body.chest, float)
    up = up - left * float(up @ left)
    n = np.linalg.norm(up)
    up = up / n if n > 1e-6 and up[2] > 0.3 * n else UP - left * left[2]
    up = up / np.linalg.norm(up)
    return np.stack([np.cross(left, up), left, up])


def tilted_torso_box(body: BodyConfig, R: np.ndarray, depth: float, height: float, margin: float,
                     width: float | None = None, forward: float = 0.0, top: float = 0.05) -> Box:
    """:func:`.shapes.torso_box` turned with the torso's rotation ``R`` (rows forward, left, up):
    ``width`` (default the shoulders') plus ``margin`` a side, ``depth`` (plus ``margin`` front
    and back) centred ``forward`` of the chest, its top ``top`` above the shoulders."""
    w = (body.shoulder_width if width is None else width) + 2.0 * margin
    sh = 0.5 * (np.asarray(body.right_shoulder) + np.asarray(body.left_shoulder))
    centre = sh + (top - 0.5 * height) * R[2]
    c = np.asarray(body.chest, float)
    centre = centre + R[0] * (float((c - centre) @ R[0]) + forward) + R[1] * float((c - centre) @ R[1])
    return Box("torso", centre, R.copy(), np.array([depth / 2.0 + margin, w / 2.0, height / 2.0]))


def torso_extent(points: np.ndarray, body: BodyConfig, R: np.ndarray) -> tuple[float, float, float] | None:
    """The trunk's half width and its front and back (m from the chest, body frame) from the
    cloud points in a band 8-30 cm below the shoulders (where only the trunk is, unless an arm
    hangs there: the caller takes a median over frames and clamps); None with too few points."""
    c = np.asarray(body.chest, float)
    loc = (np.asarray(points, float) - c) @ R.T
    sh = 0.5 * (np.asarray(body.right_shoulder) + np.asarray(body.left_shoulder))
    z_sh = float((sh - c) @ R[2])
    half_sw = 0.5 * body.shoulder_width
    band = ((loc[:, 2] > z_sh - 0.30) & (loc[:, 2] < z_sh - 0.08) & (np.abs(loc[:, 1]) < half_sw + 0.03)
            & (np.abs(loc[:, 0]) < 0.3))
    if band.sum() < 100:
        return None
    b = loc[band]
    half_w = 0.5 * (np.percentile(b[:, 1], 97) - np.percentile(b[:, 1], 3))
    return float(half_w), float(np.percentile(b[:, 0], 97)), float(-np.percentile(b[:, 0], 3))


@dataclass
class _Arm:
    """One arm's tracking state; directions are unit vectors in the arm frame."""

    side: str
    rng: np.random.Generator
    u_particles: np.ndarray | None = None  # (M, 3) upper-arm directions
    u_weights: np.ndarray | None = None
    f_particles: np.ndarray | None = None  # (M, 3) forearm directions
    f_weights: np.ndarray | None = None
    u: np.ndarray | None = None  # best directions
    f: np.ndarray | None = None
    u_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad/s, tangent vectors
    f_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lost: int = 10 ** 6  # frames since the arm was last held (elbow present)
    score: float = 0.0  # last frame's elbow + wrist inner points
    survival: tuple[float, float] = (float("nan"), float("nan"))
    sigma: tuple[float, float] = (0.05, 0.05)


@dataclass
class _Frame:
    """Per-frame quantities shared by both arms."""

    grid: ExclusiveGrid
    body: BodyConfig
    R: np.ndarray
    frames: dict[str, np.ndarray]
    upper_arm: float
    forearm: float
    r_u: float  # upper-arm cylinders' radius
    r_f: float  # forearms'
    dt: float
    box: Box  # no bone may pass through it (the trunk, a little narrower)
    trunk: Box


class DefaultTracker:
    """The ``default`` profile's tracker (see the module docstring).

    ``config`` is a :class:`.config.TrackerConfig` (profile ``default``); ``torso`` a
    :class:`.torso_source.TorsoSource` (:class:`.torso.TorsoTracker`, or a
    :class:`.torso_source.FixedTorso` for ``body_prior``); ``predictor`` a factory for the
    :class:`.prediction.JointPredictor` (None: no prediction, the optional TrackResult fields
    stay None). :func:`.profiles.build_tracker` assembles it.
    """

    def __init__(self, config: TrackerConfig, torso: TorsoSource,
                 predictor: Callable[[], JointPredictor] | None = None) -> None:
        self.config = config
        self.torso = torso
        self._predictor_factory = predictor
        c = config
        self.elbow_limits = DirectionLimits(*c.elbow_limits)
        self.wrist_limits = DirectionLimits(*c.wrist_limits)
        self._bins = c.bins if c.empty_penalty > 0 else 1  # one bin: the fast kernel
        self._global_u = self._global_dirs(self.elbow_limits, c.global_step_deg)
        self._global_f = self._global_dirs(self.wrist_limits, 1.5 * c.global_step_deg)
        self.reset()

    @staticmethod
    def _global_dirs(limits: DirectionLimits, step_deg: float) -> np.ndarray:
        n = max(8, int(round(4.0 * math.pi / math.radians(step_deg) ** 2)))
        d = sphere_directions(n)
        return d[limits.contains(d)]

    # -----------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the person: torso, arms, bone lengths, prediction; the seed's randomness again."""
        seeds = np.random.SeedSequence(self.config.seed).spawn(len(SIDES))
        self.arms = {s: _Arm(s, np.random.default_rng(ss)) for s, ss in zip(SIDES, seeds)}
        self.torso.reset()
        self.predictor = self._predictor_factory() if self._predictor_factory else None
        self.frame = 0
        self._last_stamp: int | None = None
        self._first_stamp: int | None = None
        self._bones: tuple[float, float, float, float] | None = None  # frozen (upper, fore, r_u, r_f)
        self._arm_points = np.zeros((0, 3))
        self._last_body: BodyConfig | None = None
        self._first_side = 0
        self._lengths: list[tuple[float, float]] = []  # the torso state's bone lengths (calibration)
        self._dist_u: np.ndarray = np.zeros(0)  # limb radii fitted to cross-sections (calibration)
        self._dist_f: np.ndarray = np.zeros(0)
        self._extents: list[tuple[float, float, float]] = []  # torso_extent of the calibration frames
        self._extent: tuple[float, float, float] | None = None  # frozen
        self._widths: list[float] = []  # shoulder widths of the calibration frames

    # -----------------------------------------------------------------------------------------
    def _stamp_ns(self, stamp: Any) -> int:
        if stamp is None:
            return (self._last_stamp + int(NOMINAL_DT * 1e9)) if self._last_stamp is not None else 0
        return int(stamp)

    def _bone_lengths(self, state: Any, t_s: float) -> tuple[float, float, float, float]:
        """Upper arm, forearm and the two cylinder radii, followed while they are measured and
        frozen once the torso state says its bones are (``bones_frozen``) and enough radii were
        fitted (``radius_fits``), or ``bone_calibration_s`` after the first frame whatever they
        are. Lengths: the torso state's estimate (else the config's). A radius: the median of the
        limb's cross-section circles (:meth:`_measure_radii`), else the state's
        ``upper_radius``/``forearm_radius``/``arm_radius``, plus ``radius_pad``; else ``radius``."""
        if self._bones is not None:
            return self._bones
        c = self.config

        def get(key: str) -> float | None:
            v = getattr(state, key, None)
            return float(v) if v is not None and np.isfinite(v) and v > 0 else None

        # lengths: the median of the torso state's estimates so far (one frame's outlier does not
        # move the arms), within 15% of the height's ratios when the height is known
        upper, fore = get("upper_arm"), get("forearm")
        if upper is not None and fore is not None:
            self._lengths.append((upper, fore))
        if self._lengths:
            upper, fore = (float(x) for x in np.median(np.array(self._lengths[-50:]), axis=0))
        else:
            upper, fore = c.upper_arm, c.forearm
        height = get("height")
        if height is not None:
            upper = float(np.clip(upper, 0.85 * UPPER_ARM_RATIO * height, 1.15 * UPPER_ARM_RATIO * height))
            fore = float(np.clip(fore, 0.85 * FOREARM_RATIO * height, 1.15 * FOREARM_RATIO * height))
        ru, rf = get("upper_radius"), get("forearm_radius")
        n_fits = min(len(self._dist_u), len(self._dist_f))
        if c.measure_radius and n_fits >= 3:
            ru, rf = float(np.median(self._dist_u)), float(np.median(self._dist_f))
        arm_r = get("arm_radius")
        ru, rf = ru or arm_r, rf or arm_r
        r_u = ru + c.radius_pad if ru is not None else c.radius
        r_f = rf + c.radius_pad if rf is not None else c.radius
        out = (upper, fore, r_u, r_f)
        bones_done = bool(getattr(state, "bones_frozen", True))
        radii_done = not c.measure_radius or n_fits >= c.radius_fits
        if (bones_done and radii_done and t_s > 0.0) or t_s >= c.bone_calibration_s:
            self._bones = out
        return out

    def step(self, cloud: np.ndarray, stamp: Any = None) -> TrackResult:
        """Track one cloud (N, 3) (workcell frame, metres; non-finite rows ignored). A cloud
        with no points (or no torso found) reports every arm joint missing.
        Raises ``ValueError`` for a cloud that is not (N, 3)."""
        c = self.config
        stamp_ns = self._stamp_ns(stamp)
        dt = NOMINAL_DT if self._last_stamp is None else (stamp_ns - self._last_stamp) * 1e-9
        if not dt > 0:
            dt = 1e-3 if dt == 0 else NOMINAL_DT  # a repeated or backwards stamp: no motion assumed
        dt = min(dt, 1.0)
        if self._first_stamp is None:
            self._first_stamp = stamp_ns
        self._last_stamp = stamp_ns
        pts = finite_points(cloud)
        state = self.torso.update(pts, stamp_ns, self._arm_points) if len(pts) else None
        if state is None:
            return self._empty_result(stamp, stamp_ns)
        body = state.body_config()
        self._last_body = body
        t_s = (stamp_ns - self._first_stamp) * 1e-9
        upper, fore, r_u, r_f = self._bone_lengths(state, t_s)
        R = body_rotation(body)
        half_w, front, back = self._torso_shape(pts, body, R, t_s)
        depth, fwd = front + back, 0.5 * (front - back)
        # The trunk and the head claim their points before the arms count any (the arms' grid
        # holds only the rest, which also makes every count cheaper).
        trunk = tilted_torso_box(body, R, depth, c.torso_height, c.torso_margin, 2 * half_w, fwd, top=c.trunk_top)
        head = self._head_claim(body, R, trunk)
        arm_pts = pts[outside_claims(pts, trunk, head)] if c.torso_claim else pts
        grid = ExclusiveGrid.build(arm_pts, c.grid_cell)
        box = tilted_torso_box(body, R, depth, c.torso_height, -0.02, 2 * half_w, fwd, top=0.02)
        fr = _Frame(grid, body, R, {s: arm_frame(s, R) for s in SIDES}, upper, fore, r_u, r_f, dt, box,
                    trunk)

        # The arm held with more confidence goes first and claims its points (ties alternate).
        a0, a1 = (self.arms[s] for s in SIDES)
        if a0.lost != a1.lost:
            first = 0 if a0.lost < a1.lost else 1
        elif abs(a0.score - a1.score) > 0.05 * max(a0.score, a1.score, 1.0):
            first = 0 if a0.score > a1.score else 1
        else:
            first = self._first_side
            self._first_side ^= 1
        order = (SIDES[first], SIDES[1 - first])
        results = self._solve_in_order(fr, order)
        if c.exclusion and c.resolve_order and self._arms_close(fr, results):
            # close together, the order may decide which arm gets the points both could explain:
            # try the other order too and keep the pair that explains more
            grid.clear()
            other = self._solve_in_order(fr, order[::-1], results)
            if sum(r["total"] for r in other.values()) > (1.0 + c.resolve_margin) * sum(r["total"] for r in
                                                                                         results.values()):
                results = other
        for side in SIDES:
            self._commit(self.arms[side], results[side], dt)
        if self._bones is None and c.measure_radius:
            self._measure_radii(fr, results)
        return self._result(stamp, stamp_ns, fr, results, state)

    def _solve_in_order(self, fr: _Frame, order: tuple[str, str], again: dict[str, dict] | None = None
                        ) -> dict[str, dict]:
        """Both arms, the first claiming the points inside its bones before the second counts.
        ``again``: results of the other order, whose hypotheses are only weighed anew."""
        c = self.config
        results: dict[str, dict] = {}
        other = None
        for side in order:
            arm = self.arms[side]
            res = self._solve_arm(arm, fr, other) if again is None else self._rescore_arm(arm, again[side], fr, other)
            results[side] = res
            if c.exclusion and len(fr.grid):
                fr.grid.mark(np.stack([res["S"], res["E"]]), np.stack([res["E"], res["W"]]),
                             np.array([fr.r_u, fr.r_f]) * c.claim_radius)
            other = res
        return results

    def _arms_close(self, fr: _Frame, results: dict[str, dict]) -> bool:
        """Whether the forearms come within two radii (and a centimetre) of each other, or a
        forearm that close to the other arm's elbow (stacked, crossed: where the order matters)."""
        a, b = (results[s] for s in SIDES)
        d = segment_distance(np.stack([a["E"], a["E"], b["E"]]), np.stack([a["W"], a["W"], b["W"]]),
                             np.stack([b["E"], b["E"], a["E"]]), np.stack([b["W"], b["E"], a["E"]]))
        return bool(d.min() < 2.0 * fr.r_f + 0.01)

    def _measure_radii(self, fr: _Frame, results: dict[str, dict]) -> None:
        """Per present bone, a circle fitted to the cross-section of the points beside its
        middle (the trunk, the head and the other arm left out) gives the limb's radius; the
        calibration keeps them all, :meth:`_bone_lengths` takes the median."""
        g = fr.grid
        if len(g) == 0:
            return
        du, df = [self._dist_u], [self._dist_f]
        for side, r in results.items():
            if not r["present_w"]:
                continue
            mask = np.zeros(len(g), dtype=np.uint8)
            own = ExclusiveGrid(g.grid)
            own.mask = mask
            for o in (res for s2, res in results.items() if s2 != side):
                own.mark(np.stack([o["S"], o["E"]]), np.stack([o["E"], o["W"]]), np.array([fr.r_u, fr.r_f]))
            for a, b, out in ((r["S"], r["E"], du), (r["E"], r["W"], df)):
                fit = fit_circle(cross_section(g.points, mask, a, b, 0.3, 0.7)[0])
                if fit is not None and fit[2] < 0.012 and 0.015 < fit[1] < 0.1:
                    out.append(np.array([fit[1]]))
        self._dist_u, self._dist_f = np.concatenate(du)[-500:], np.concatenate(df)[-500:]

    def _torso_shape(self, points: np.ndarray, body: BodyConfig, R: np.ndarray, t_s: float) -> tuple[float, float, float]:
        """Half width, front and back of the trunk: the median of :func:`torso_extent` over the
        calibration frames (then frozen), clamped to human sizes (the half width to 0.35-0.46 of
        the median shoulder width seen so far: one frame's torso estimate may be off)."""
        c = self.config
        if self._extent is None:
            self._widths.append(body.shoulder_width)
        sw = float(np.median(self._widths[-50:])) if self._widths else body.shoulder_width
        if self._extent is None:
            e = torso_extent(points, body, R) if len(self._extents) < 15 else None  # enough for a median
            if e is not None:
                self._extents.append(e)
            if self._extents:
                med = np.median(np.array(self._extents), axis=0)
            else:
                med = np.array([0.42 * sw, 0.5 * c.torso_depth, 0.5 * c.torso_depth])
            hw, f, b = float(med[0]), float(np.clip(med[1], 0.08, 0.18)), float(np.clip(med[2], 0.08, 0.18))
            if t_s >= c.bone_calibration_s and self._extents:
                self._extent = (hw, f, b)
        else:
            hw, f, b = self._extent
        return float(np.clip(hw, 0.35 * sw, 0.46 * sw)), f, b

    def _head_claim(self, body: BodyConfig, R: np.ndarray, trunk: Box) -> Cylinder:
        """Neck and head as one cylinder from the trunk's top to a head radius above the head."""
        c = self.config
        top = trunk.centre + trunk.half_extents[2] * R[2]
        return Cylinder("head", top, np.asarray(body.head, float) + c.head_radius * R[2], c.head_radius)

    # -----------------------------------------------------------------------------------------
    def _score(self, counts: np.ndarray) -> np.ndarray:
        """Inner points; with ``empty_penalty`` e, less the share e of them per empty share of
        the bins along the bone (a cylinder that only grazes the cloud at one end)."""
        tot = counts.sum(axis=1).astype(np.float64)
        e = self.config.empty_penalty
        if e > 0 and counts.shape[1] > 1:
            empty = (counts < 2).sum(axis=1)
            tot *= 1.0 - e * empty / counts.shape[1]
        return tot

    @staticmethod
    def _prior(particles: np.ndarray | None, weights: np.ndarray | None, best: np.ndarray | None, vel: np.ndarray,
               dt: float, n: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
        """``n`` hypotheses from last frame's particles (systematic resampling by weight); half
        carried on by the angular velocity, all diffused by ``sigma``; plus last frame's best,
        as it was and carried on."""
        if particles is None or best is None or len(particles) == 0 or n <= 0:
            return np.zeros((0, 3))
        cum = np.cumsum(weights)
        idx = np.searchsorted(cum / cum[-1], (rng.random() + np.arange(n)) / n, side="right")
        d = particles[np.minimum(idx, len(particles) - 1)]
        step = vel * dt
        moved = perturb(d[0::2], sigma, rng, step)
        still = perturb(d[1::2], sigma, rng)
        keep = normalise_rows(np.stack([best, best + step]))
        return np.concatenate([keep, moved, still])

    def _motion_prior(self, best: np.ndarray | None, vel: np.ndarray, arm: _Arm, dt: float) -> Callable:
        """A soft motion prior on bone directions: a factor in [``prior_floor``, 1] that falls
        with the angle from where the bone was or where its velocity takes it (a Gaussian of
        ``prior_sigma`` per 0.2 s, scaled like the noise), so that between two hypotheses the
        cloud explains about equally well the one nearer the track wins, while a clear
        observation far away still does (a fast move, a re-acquisition). None while lost."""
        c = self.config
        if best is None or arm.lost > 0 or c.prior_floor >= 1.0:
            return lambda d: 1.0
        refs = normalise_rows(np.stack([best, best + vel * dt]))
        sig = max(c.prior_sigma * math.sqrt(dt / NOMINAL_DT), 0.05)
        floor = c.prior_floor

        def factor(d: np.ndarray) -> np.ndarray:
            cos = np.clip((np.atleast_2d(d) @ refs.T).max(axis=1), -1.0, 1.0)
            return floor + (1.0 - floor) * np.exp(-0.5 * (np.arccos(cos) / sig) ** 2)

        return factor

    def _solve_arm(self, arm: _Arm, fr: _Frame, other: dict | None) -> dict:
        """One arm: elbow hypotheses, the best few each with wrist hypotheses, the best pair
        refined jointly. Reads the arm's state (draws from its generator) but does not change
        it: :meth:`_commit` does, with the result chosen."""
        c = self.config
        S = np.asarray(fr.body.shoulder(arm.side), dtype=float)
        F = fr.frames[arm.side]
        rng = arm.rng
        sigma = float(np.clip(c.sigma_el * math.sqrt(fr.dt / NOMINAL_DT), 0.02, 0.6))
        use_global = arm.lost >= c.lost_frames or arm.u is None
        grid = fr.grid
        pts, mask = grid.points, grid.mask
        Lu, Lf, r = fr.upper_arm, fr.forearm, fr.r_u
        box = fr.box
        el_lim, wr_lim, flex = self.elbow_limits, self.wrist_limits, math.radians(c.max_flexion_deg)

        # -- elbows: the motion model's, the cloud's (proposals) and, when lost, everywhere
        parts = [self._prior(arm.u_particles, arm.u_weights, arm.u, arm.u_vel, fr.dt, c.particles, sigma, rng)]
        if c.proposals:
            prop = shell_pick(pts, mask, S, Lu, rng.random((1, c.proposals)))
            parts.append(prop[np.isfinite(prop[:, 0])] @ F)  # workcell -> arm frame
        if use_global:
            parts.append(self._global_u)
        U = np.concatenate(parts)
        ok, E = place_bones(U, S, F, Lu, el_lim, box)
        if not ok.any():
            U = np.array([[0.0, 0.0, -1.0]])
            E = S + Lu * (U @ F.T)
        else:
            U, E = U[ok], E[ok]
        prior_u = self._motion_prior(arm.u, arm.u_vel, arm, fr.dt)
        prior_fw = self._motion_prior(arm.f, arm.f_vel, arm, fr.dt)
        su = self._score(grid.count(S, E, r, n_seg=self._bins, use_mask=c.exclusion)) * prior_u(U)
        picks = distinct_top(U, su, c.top_elbows, c.distinct_rad)

        # -- wrists for all picked elbows at once
        K = len(picks)
        Up, Ep = U[picks], E[picks]
        fparts, kparts = [], []
        prior_f = self._prior(arm.f_particles, arm.f_weights, arm.f, arm.f_vel, fr.dt, c.wrist_particles, sigma, rng)
        if len(prior_f):
            fparts.append(np.tile(prior_f, (K, 1)))
            kparts.append(np.repeat(np.arange(K), len(prior_f)))
        if c.proposals:
            prop = shell_pick(pts, mask, Ep, Lf, rng.random((K, c.proposals)))
            okp = np.isfinite(prop[:, 0])
            fparts.append(prop[okp] @ F)
            kparts.append(np.repeat(np.arange(K), c.proposals)[okp])
        if use_global:
            fparts.append(np.tile(self._global_f, (K, 1)))
            kparts.append(np.repeat(np.arange(K), len(self._global_f)))
        if not fparts:  # nothing to go on: the forearm hangs
            fparts.append(np.tile([[0.0, 0.0, -1.0]], (K, 1)))
            kparts.append(np.arange(K))
        Fd, kk = np.concatenate(fparts), np.concatenate(kparts)
        ok, W = place_bones(Fd, Ep[kk], F, Lf, wr_lim, box, Up[kk], flex)
        if ok.any():
            Fd, kk, W = Fd[ok], kk[ok], W[ok]
        sf = self._forearm_scores(fr, S, Ep[kk], W, other) * prior_fw(Fd)
        tot = su[picks][kk] + c.wrist_weight * sf
        j = int(np.argmax(tot))
        best_k = int(kk[j])
        u, f, total = Up[best_k].copy(), Fd[j].copy(), float(tot[j])

        # -- joint refinement: shrinking perturbations of both bones (half the elbow alone)
        n = c.refine_samples
        for r_sigma in c.refine_sigmas[: c.refine_rounds]:
            Uc = perturb(np.broadcast_to(u, (n, 3)), r_sigma, rng)
            Fc = perturb(np.broadcast_to(f, (n, 3)), r_sigma, rng)
            Fc[: n // 2] = f
            oke, Ec = place_bones(Uc, S, F, Lu, el_lim, box)
            okw, Wc = place_bones(Fc, Ec, F, Lf, wr_lim, box, Uc, flex)
            ok = oke & okw
            if not ok.any():
                continue
            Uc, Fc, Ec, Wc = Uc[ok], Fc[ok], Ec[ok], Wc[ok]
            t = self._score(grid.count(S, Ec, r, n_seg=self._bins, use_mask=c.exclusion)) * prior_u(Uc) + \
                c.wrist_weight * self._forearm_scores(fr, S, Ec, Wc, other) * prior_fw(Fc)
            i = int(np.argmax(t))
            if t[i] > total:
                total, u, f = float(t[i]), Uc[i].copy(), Fc[i].copy()
        E_best = S + Lu * (F @ u)
        W_best = E_best + Lf * (F @ f)
        # inner points of the chosen bones, as the missing test reads them
        n_u = int(grid.count(S, E_best, r, use_mask=c.exclusion)[0, 0])
        n_f = int(grid.count(E_best, W_best, fr.r_f, S, E_best, r * c.own_exclusion, use_mask=c.exclusion)[0, 0])
        present_e = n_u >= c.min_inner_points
        present_w = present_e and n_f >= c.min_wrist_points

        # particles for the next frame (see _commit): elbows weighted by their sharpened scores,
        # the wrists of the chosen elbow by theirs
        sel = kk == best_k
        return {"S": S, "E": E_best, "W": W_best, "u": u, "f": f, "n_u": n_u, "n_f": n_f, "total": total,
                "present_e": present_e, "present_w": present_w, "U": U, "Eh": E, "su": su, "Fd": Fd[sel],
                "Wh": W[sel], "sf": sf[sel],
                # the (elbow, wrist) pairs weighed, the chosen one last (for _rescore_arm)
                "pairs": (np.concatenate([Up[kk], u[None]]), np.concatenate([Fd, f[None]]),
                          np.concatenate([Ep[kk], E_best[None]]), np.concatenate([W, W_best[None]]))}

    def _rescore_arm(self, arm: _Arm, res: dict, fr: _Frame, other: dict | None) -> dict:
        """``res`` (of :meth:`_solve_arm`) with its (elbow, wrist) pairs weighed again against the
        grid's claims as they are now (the other order of the two arms: cheap, no new hypotheses)."""
        c = self.config
        S = res["S"]
        U, Fd, E, W = res["pairs"]
        prior_u = self._motion_prior(arm.u, arm.u_vel, arm, fr.dt)
        prior_fw = self._motion_prior(arm.f, arm.f_vel, arm, fr.dt)
        su = self._score(fr.grid.count(S, E, fr.r_u, n_seg=self._bins, use_mask=c.exclusion)) * prior_u(U)
        sf = self._forearm_scores(fr, S, E, W, other) * prior_fw(Fd)
        tot = su + c.wrist_weight * sf
        j = int(np.argmax(tot))
        n_u = int(fr.grid.count(S, E[j], fr.r_u, use_mask=c.exclusion)[0, 0])
        n_f = int(fr.grid.count(E[j], W[j], fr.r_f, S, E[j], fr.r_u * c.own_exclusion, use_mask=c.exclusion)[0, 0])
        present_e = n_u >= c.min_inner_points
        out = dict(res)
        out.update(E=E[j].copy(), W=W[j].copy(), u=U[j].copy(), f=Fd[j].copy(), n_u=n_u, n_f=n_f,
                   total=float(tot[j]), present_e=present_e, present_w=present_e and n_f >= c.min_wrist_points)
        return out

    def _commit(self, arm: _Arm, res: dict, dt: float) -> None:
        """Make ``res`` (of :meth:`_solve_arm`) the arm's state: its hypotheses become the
        particles of the next frame, its bones the best, their change the angular velocity."""
        c = self.config
        su, sf = res["su"], res["sf"]
        wu = (np.maximum(su, 0.0) / max(float(su.max()), 1.0)) ** c.sharpness + 1e-6
        wf = (np.maximum(sf, 0.0) / max(float(sf.max()), 1.0)) ** c.sharpness + 1e-6
        arm.u_particles, arm.u_weights = res["U"], wu
        arm.f_particles, arm.f_weights = res["Fd"], wf
        arm.survival = (survival_diagnostic(wu), survival_diagnostic(wf))
        arm.sigma = (_spread(res["Eh"], wu, res["E"]), _spread(res["Wh"], wf, res["W"]))
        u, f, present_e = res["u"], res["f"], res["present_e"]
        # angular velocity (tangent vectors, rad/s), smoothed; none across a loss
        if arm.u is not None and arm.lost == 0 and present_e:
            for name, new in (("u", u), ("f", f)):
                v = (new - getattr(arm, name)) / dt
                v = v - new * float(v @ new)
                setattr(arm, name + "_vel", _clip_norm(0.5 * getattr(arm, name + "_vel") + 0.5 * v, c.max_angular_speed))
        else:
            arm.u_vel = np.zeros(3)
            arm.f_vel = np.zeros(3)
        arm.u, arm.f = u, f
        arm.lost = 0 if present_e else arm.lost + 1
        arm.score = float(res["n_u"] + res["n_f"]) if present_e else 0.0

    def _forearm_scores(self, fr: _Frame, S: np.ndarray, E: np.ndarray, W: np.ndarray, other: dict | None) -> np.ndarray:
        """Scores of forearms E[i] -> W[i]: their points not inside their own upper arm S -> E[i],
        less up to ``overlap_penalty`` of them when they interpenetrate the other arm's forearm."""
        c = self.config
        cnt = fr.grid.count(E, W, fr.r_f, S, E, fr.r_u * c.own_exclusion, n_seg=self._bins, use_mask=c.exclusion)
        sc = self._score(cnt)
        if other is not None and c.overlap_penalty > 0 and other["present_w"]:
            d = segment_distance(E, W, other["E"], other["W"])
            sc *= 1.0 - c.overlap_penalty * np.clip(1.0 - d / (2.0 * fr.r_f), 0.0, 1.0)
        return sc

    # -----------------------------------------------------------------------------------------
    def _result(self, stamp: Any, stamp_ns: int, fr: _Frame, res: dict[str, dict], state: Any) -> TrackResult:
        c = self.config
        b = fr.body
        hyp = np.full((N_JOINTS, 3), np.nan)
        hyp[CHEST], hyp[NECK], hyp[HEAD] = b.chest, b.neck, b.head
        present = np.zeros(N_JOINTS, dtype=bool)
        present[[CHEST, NECK, HEAD, R_SHOULDER, L_SHOULDER]] = True
        sigma = np.zeros(N_JOINTS)
        sigma[[CHEST, NECK, HEAD, R_SHOULDER, L_SHOULDER]] = c.torso_sigma
        angles = np.zeros((len(FILTERS), 2))
        inner = np.zeros(len(FILTERS), dtype=np.int64)
        survival = np.zeros(len(FILTERS))
        arm_pts = []
        for side in SIDES:
            s, e, w = ARM_JOINTS[side]
            r = res[side]
            arm = self.arms[side]
            hyp[s], hyp[e], hyp[w] = r["S"], r["E"], r["W"]
            present[e], present[w] = r["present_e"], r["present_w"]
            ie, iw = FILTERS.index((side, "elbow")), FILTERS.index((side, "wrist"))
            angles[ie], angles[iw] = angles_of(r["u"]), angles_of(r["f"])
            inner[ie], inner[iw] = r["n_u"], r["n_f"]
            survival[ie], survival[iw] = arm.survival
            sigma[e] = max(arm.sigma[0], c.min_joint_sigma)
            sigma[w] = max(arm.sigma[1], c.min_joint_sigma)
            if r["present_e"]:
                arm_pts.append(np.stack([r["S"], r["E"]]))
            if r["present_w"]:
                arm_pts.append(np.stack([r["E"], r["W"]]))
        self._arm_points = self._claimed_points(fr, arm_pts)
        joints = np.where(present[:, None], hyp, np.nan)
        shapes = BodyShapes(arm_cylinders(hyp, present, max(fr.r_u, fr.r_f)), fr.trunk, head_cylinder(b, c.head_radius))
        pred = pred_sigma = None
        if self.predictor is not None:
            self.predictor.update(stamp_ns, joints, present, sigma)
            pred, pred_sigma = self.predictor.predict(c.horizon_s)
        result = TrackResult(stamp, self.frame, joints, present, hyp, shapes.cylinders, shapes, survival, inner,
                             angles, sigma=np.where(present, sigma, np.nan), predicted=pred,
                             predicted_sigma=pred_sigma, horizon_s=float(c.horizon_s) if pred is not None else 0.0)
        self.frame += 1
        return result

    def _claimed_points(self, fr: _Frame, segs: list[np.ndarray]) -> np.ndarray:
        """The cloud points inside the arms' cylinders (for the torso estimator to leave out)."""
        if not segs:
            return np.zeros((0, 3))
        g = ExclusiveGrid(fr.grid.grid)
        seg = np.stack(segs)
        g.mark(seg[:, 0], seg[:, 1], max(fr.r_u, fr.r_f) * 1.2)
        return g.points[g.claimed]

    def _empty_result(self, stamp: Any, stamp_ns: int) -> TrackResult:
        """No points or no torso: every arm joint missing (the torso too when never seen)."""
        c = self.config
        for arm in self.arms.values():
            arm.lost += 1
            arm.score = 0.0
            arm.u_vel = np.zeros(3)
            arm.f_vel = np.zeros(3)
        self._arm_points = np.zeros((0, 3))
        hyp = np.full((N_JOINTS, 3), np.nan)
        present = np.zeros(N_JOINTS, dtype=bool)
        b = self._last_body
        if b is not None:
            shapes = BodyShapes(arm_cylinders(hyp, present, c.radius),
                                tilted_torso_box(b, body_rotation(b), c.torso_depth, c.torso_height, 0.0),
                                head_cylinder(b, c.head_radius))
        else:
            nan3 = np.full(3, np.nan)
            shapes = BodyShapes(arm_cylinders(hyp, present, c.radius),
                                Box("torso", nan3, np.eye(3), np.zeros(3)),
                                Cylinder("head", nan3, nan3.copy(), c.head_radius, False))
        pred = pred_sigma = None
        if self.predictor is not None:
            self.predictor.update(stamp_ns, hyp, present, None)
            pred, pred_sigma = self.predictor.predict(c.horizon_s)
        n = len(FILTERS)
        result = TrackResult(stamp, self.frame, hyp.copy(), present, hyp, shapes.cylinders, shapes,
                             np.full(n, np.nan), np.zeros(n, dtype=np.int64), np.zeros((n, 2)),
                             sigma=np.full(N_JOINTS, np.nan), predicted=pred, predicted_sigma=pred_sigma,
                             horizon_s=float(c.horizon_s) if pred is not None else 0.0)
        self.frame += 1
        return result


def finite_points(cloud: np.ndarray) -> np.ndarray:
    """The finite rows of a cloud (N, 3) as float64; ``ValueError`` for another shape."""
    return _finite_points(cloud)[0]


def _spread(X: np.ndarray, w: np.ndarray, centre: np.ndarray) -> float:
    """Weighted RMS distance (per axis) of hypotheses X (P, 3) around ``centre``."""
    w = np.asarray(w, float)
    if len(X) == 0 or not w.sum() > 0:
        return 0.05
    d2 = np.sum((X - centre) ** 2, axis=1)
    return float(np.sqrt(np.dot(w, d2) / w.sum() / 3.0))


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


__all__ = ["DefaultTracker", "body_rotation", "tilted_torso_box"]
