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

The pieces: :class:`.arm_solver.ArmSolver` (the arm search, both arms in an order),
:class:`.body_calibration.BodyCalibration` (bone lengths, radii and trunk size until frozen),
:mod:`.trunk` (the trunk's box) and this module's :class:`DefaultTracker`, which runs a frame
(torso, trunk and head claims, both arms, the result) and keeps the state between frames.

Its accuracy and speed are measured by ``bench/default_vs_seed.py`` and ``bench/torso_bench.py``
(README, "The default profile against the seed").
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..joints import CHEST, HEAD, L_SHOULDER, N_JOINTS, NECK, R_SHOULDER
from .arm_solver import NOMINAL_DT, ArmFrame, ArmSolver, ArmState
from .body_calibration import BodyCalibration
from .body_config import BodyConfig
from .config import TrackerConfig
from .exclusive_count import ExclusiveGrid, outside_claims
from .kinematics import ARM_JOINTS, SIDES, angles_of, arm_frame
from .likelihood import _finite_points
from .prediction import JointPredictor
from .result import FILTERS, AssessedResult, TrackResult
from .shapes import BodyShapes, Box, Cylinder, arm_cylinders, head_cylinder
from .torso_source import TorsoSource
from .trunk import body_rotation, tilted_torso_box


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
        self.solver = ArmSolver(config)
        self.calibration = BodyCalibration(config)
        self.reset()

    def reset(self) -> None:
        """Forget the person: torso, arms, bone lengths, prediction; the seed's randomness again."""
        seeds = np.random.SeedSequence(self.config.seed).spawn(len(SIDES))
        self.arms = {s: ArmState(s, np.random.default_rng(ss)) for s, ss in zip(SIDES, seeds)}
        self.torso.reset()
        self.predictor = self._predictor_factory() if self._predictor_factory else None
        self.frame = 0
        self._last_stamp: int | None = None
        self._first_stamp: int | None = None
        self.calibration.reset()
        self._arm_points = np.zeros((0, 3))
        self._last_body: BodyConfig | None = None
        self._first_side = 0

    def _stamp_ns(self, stamp: Any) -> int:
        if stamp is None:
            return (self._last_stamp + int(NOMINAL_DT * 1e9)) if self._last_stamp is not None else 0
        return int(stamp)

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
        upper, fore, r_u, r_f = self.calibration.bone_lengths(state, t_s)
        R = body_rotation(body)
        half_w, front, back = self.calibration.torso_shape(pts, body, R, t_s)
        depth, fwd = front + back, 0.5 * (front - back)
        # The trunk and the head claim their points before the arms count any (the arms' grid
        # holds only the rest, which also makes every count cheaper).
        trunk = tilted_torso_box(body, R, depth, c.torso_height, c.torso_margin, 2 * half_w, fwd, top=c.trunk_top)
        head = self._head_claim(body, R, trunk)
        arm_pts = pts[outside_claims(pts, trunk, head)] if c.torso_claim else pts
        grid = ExclusiveGrid.build(arm_pts, c.grid_cell)
        box = tilted_torso_box(body, R, depth, c.torso_height, -0.02, 2 * half_w, fwd, top=0.02)
        fr = ArmFrame(grid, body, R, {s: arm_frame(s, R) for s in SIDES}, upper, fore, r_u, r_f, dt, box,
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
        results = self.solver.solve_in_order(self.arms, fr, order)
        if c.exclusion and c.resolve_order and self.solver.arms_close(fr, results):
            # close together, the order may decide which arm gets the points both could explain:
            # try the other order too and keep the pair that explains more
            grid.clear()
            other = self.solver.solve_in_order(self.arms, fr, order[::-1], results)
            if sum(r["total"] for r in other.values()) > (1.0 + c.resolve_margin) * sum(r["total"] for r in
                                                                                         results.values()):
                results = other
        for side in SIDES:
            self.solver.commit(self.arms[side], results[side], dt)
        if self.calibration.bones is None and c.measure_radius:
            self.calibration.measure_radii(fr, results)
        return self._result(stamp, stamp_ns, fr, results, state)

    def _head_claim(self, body: BodyConfig, R: np.ndarray, trunk: Box) -> Cylinder:
        """Neck and head as one cylinder from the trunk's top to a head radius above the head."""
        c = self.config
        top = trunk.centre + trunk.half_extents[2] * R[2]
        return Cylinder("head", top, np.asarray(body.head, float) + c.head_radius * R[2], c.head_radius)

    def _result(self, stamp: Any, stamp_ns: int, fr: ArmFrame, res: dict[str, dict], state: Any) -> TrackResult:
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
        unsure, conf, reasons = self._assess(res, state, present)
        # an unsure joint is never published as a confident one: its sigma (and so its envelope,
        # current and predicted) is at least unsure_sigma
        sigma = np.where(unsure, np.maximum(sigma, c.unsure_sigma), sigma)
        if pred_sigma is not None:
            pred_sigma = np.where(unsure & np.isfinite(pred_sigma), np.maximum(pred_sigma, c.unsure_sigma), pred_sigma)
        result = AssessedResult(stamp, self.frame, joints, present, hyp, shapes.cylinders, shapes, survival, inner,
                                angles, sigma=np.where(present, sigma, np.nan), predicted=pred,
                                predicted_sigma=pred_sigma, horizon_s=float(c.horizon_s) if pred is not None else 0.0,
                                unsure=unsure, torso_confidence=conf, reasons=reasons)
        self.frame += 1
        return result

    def _assess(self, res: dict[str, dict], state: Any, present: np.ndarray
                ) -> tuple[np.ndarray, float, tuple[str, ...]]:
        """Which present joints to be unsure of, the torso's confidence, and why (the config's
        ``unsure_*`` keys): every joint when the torso fit is poor or jumped off its track; an
        arm's joints in its first frame held (a (re-)acquisition) or with few inner points."""
        c = self.config
        conf = float(getattr(state, "confidence", 1.0))
        reasons = []
        if conf < c.unsure_confidence:
            reasons.append("torso_fit")
        if float(getattr(state, "residual", 0.0)) > c.unsure_jump:
            reasons.append("torso_jump")
        if float(getattr(state, "yaw_residual", 0.0)) > math.radians(c.unsure_turn_deg):
            reasons.append("torso_turn")
        unsure = np.zeros(N_JOINTS, dtype=bool)
        if reasons:
            unsure[:] = True
        for side in SIDES:
            _, e, w = ARM_JOINTS[side]
            r, arm = res[side], self.arms[side]
            if arm.held == 1:
                reasons.append(f"{side}_arm_acquired")
                unsure[[e, w]] = True
            if r["n_u"] < c.unsure_points * c.min_inner_points:
                reasons.append(f"{side}_elbow_few_points")
                unsure[[e, w]] = True
            elif r["n_f"] < c.unsure_points * c.min_wrist_points:
                reasons.append(f"{side}_wrist_few_points")
                unsure[w] = True
        return unsure & present, conf, tuple(reasons)

    def _claimed_points(self, fr: ArmFrame, segs: list[np.ndarray]) -> np.ndarray:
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


__all__ = ["DefaultTracker", "finite_points"]
