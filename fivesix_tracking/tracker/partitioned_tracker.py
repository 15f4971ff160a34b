"""The arm tracker (thesis 3.3): four chained 2-D particle filters over a fixed torso.

Per frame, for each arm (partitioned sampling, thesis 3.3.2): the elbow filter steps with
cylinders shoulder -> elbow particle; its best particle (highest weight) roots the wrist filter,
whose cylinders run best elbow -> wrist particle. A joint whose best particle's cylinder holds
fewer than ``min_inner_points`` cloud points is reported missing (thesis 3.3.2.2).

Initialisation (thesis 3.3.4): the particles are spread around the start pose with uniform
weights on the first frame, whose cloud is not used; the filters act from the second frame.

The parts (kinematics, observation model, motion models, resampler, initialiser) come in a
:class:`TrackerParts`; :mod:`.profiles` chooses them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..joints import CHEST, HEAD, N_JOINTS, NECK, TRACKED_JOINTS
from .body_config import BodyConfig
from .config import TrackerConfig
from .kinematics import ARM_JOINTS, SIDES, Constraint, JointLimits, KinematicTree
from .likelihood import ObservationModel
from .motion import MotionModel
from .particle_filter import ParticleFilter, Resampler
from .result import ELBOW, FILTERS, WRIST, TrackResult
from .shapes import BodyShapes, arm_cylinders, head_cylinder, torso_box

class StartPoseInit:
    """Particles uniform in a box of +-``spread`` rad around the start pose's angles (the same
    arm-frame angles for both arms, the left one mirrored by the arm frame), then into the
    limits. Thesis start pose: upper arms horizontal and sideways, elbows bent 90 degrees,
    forearms pointing forward."""

    def __init__(self, elbow: tuple[float, float], wrist: tuple[float, float], spread: float) -> None:
        self.centre = {ELBOW: np.asarray(elbow, dtype=float), WRIST: np.asarray(wrist, dtype=float)}
        self.spread = float(spread)

    def nominal(self, side: str, joint: str) -> np.ndarray:
        """The start pose's (el, az) of ``joint`` (the same for both sides)."""
        return self.centre[joint].copy()

    def sample(self, side: str, joint: str, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` particles (n, 2) uniform within +-spread of the start pose."""
        return self.centre[joint] + rng.uniform(-self.spread, self.spread, size=(n, 2))


@dataclass(frozen=True)
class TrackerParts:
    """What a profile chooses."""

    kinematics: KinematicTree
    observation: ObservationModel
    elbow_motion: MotionModel
    wrist_motion: MotionModel
    resampler: Resampler
    elbow_limits: JointLimits
    wrist_limits: JointLimits
    initialiser: StartPoseInit
    constraint: Constraint = Constraint()


class ArmTracker:
    """Composes the parts. ``step(cloud, stamp)`` once per fused cloud, in time order."""

    def __init__(self, body: BodyConfig, config: TrackerConfig, parts: TrackerParts) -> None:
        self.body = body
        self.config = config
        self.parts = parts
        self.reset()

    def reset(self) -> None:
        """Back to the first frame: particles around the start pose, uniform weights."""
        p = self.parts
        seeds = np.random.SeedSequence(self.config.seed).spawn(len(FILTERS))
        self.filters: dict[tuple[str, str], ParticleFilter] = {}
        for key, ss in zip(FILTERS, seeds):
            side, joint = key
            rng = np.random.default_rng(ss)
            limits = p.elbow_limits if joint == ELBOW else p.wrist_limits
            motion = p.elbow_motion if joint == ELBOW else p.wrist_motion
            init = p.initialiser.sample(side, joint, self.config.particles, rng)
            self.filters[key] = ParticleFilter(init, limits, motion, rng, p.resampler)
        self.frame = 0
        c = self.config
        # the torso and head shapes only depend on the (fixed) body: made once
        self._torso = torso_box(self.body, c.torso_depth, c.torso_height)
        self._head = head_cylinder(self.body, c.head_radius)

    def _weigh(self, pf: ParticleFilter, frame: object, parent: np.ndarray, children: np.ndarray) -> np.ndarray:
        """Observation update of one filter; returns the inner counts (0 for infeasible bones)."""
        sc = self.parts.observation.score(frame, parent, children)
        ok = self.parts.constraint.feasible(parent, children)
        pf.update(np.where(ok, sc.likelihood, 0.0))
        return np.where(ok, sc.inner, 0)

    def step(self, cloud: np.ndarray, stamp: Any = None) -> TrackResult:
        """Track one cloud (N, 3) (workcell frame, metres; non-finite rows ignored)."""
        p = self.parts
        kin, obs = p.kinematics, p.observation
        frame = obs.prepare(cloud)
        hyp = np.full((N_JOINTS, 3), np.nan)
        b = self.body
        hyp[CHEST], hyp[NECK], hyp[HEAD] = b.chest, b.neck, b.head
        angles = np.zeros((len(FILTERS), 2))
        inner = np.zeros(len(FILTERS), dtype=np.int64)
        for side in SIDES:
            s, e, w = ARM_JOINTS[side]
            hyp[s] = b.shoulder(side)
            ef, wf = self.filters[(side, ELBOW)], self.filters[(side, WRIST)]
            ie, iw = FILTERS.index((side, ELBOW)), FILTERS.index((side, WRIST))
            if self.frame == 0:
                # The filters start acting on the second frame; report the start pose.
                angles[ie] = p.initialiser.nominal(side, ELBOW)
                angles[iw] = p.initialiser.nominal(side, WRIST)
                hyp[e] = kin.elbows(side, angles[ie])
                hyp[w] = kin.wrists(side, hyp[e], angles[iw])
                inner[ie] = obs.score(frame, hyp[s], hyp[e][None]).inner[0]
                inner[iw] = obs.score(frame, hyp[e], hyp[w][None]).inner[0]
                continue
            ef.predict()
            elbows = kin.elbows(side, ef.particles)
            counts = self._weigh(ef, frame, hyp[s], elbows)
            k = ef.best_index
            hyp[e], angles[ie], inner[ie] = elbows[k], ef.particles[k], counts[k]
            wf.predict()
            wrists = kin.wrists(side, hyp[e], wf.particles)
            counts = self._weigh(wf, frame, hyp[e], wrists)
            k = wf.best_index
            hyp[w], angles[iw], inner[iw] = wrists[k], wf.particles[k], counts[k]
        present = np.ones(N_JOINTS, dtype=bool)
        present[list(TRACKED_JOINTS)] = inner >= self.config.min_inner_points
        joints = np.where(present[:, None], hyp, np.nan)
        c = self.config
        shapes = BodyShapes(arm_cylinders(hyp, present, c.radius), self._torso, self._head)
        survival = np.array([self.filters[k].survival for k in FILTERS])
        result = TrackResult(stamp, self.frame, joints, present, hyp, shapes.cylinders, shapes, survival, inner, angles)
        self.frame += 1
        return result
