"""Tracker profiles: per profile a function that composes its tracker from a
:class:`.config.TrackerConfig` (the values, :mod:`.config`) and an optional body config
(DESIGN "Profiles"). Only assembly: the parts are built here and passed in.

* ``seed``: the thesis's :class:`.partitioned_tracker.ArmTracker` over the subject's body config.
* ``default``: :class:`.default_tracker.DefaultTracker` with a :class:`.torso.TorsoTracker`
  (or, with ``body_prior``, a :class:`.torso_source.FixedTorso` of the given body) and a
  :class:`.prediction.JointPredictor`.
"""

from __future__ import annotations

from typing import Any, Callable

from .body_config import BodyConfig
from .config import TrackerConfig, TrackerConfigError, make_config
from .default_tracker import DefaultTracker
from .kinematics import Constraint, KinematicTree, TorsoExclusion
from .likelihood import InnerPointCount
from .motion import GaussianNoise
from .partitioned_tracker import ArmTracker, StartPoseInit, TrackerParts
from .particle_filter import RESAMPLERS
from .prediction import JointPredictor
from .shapes import torso_box
from .torso import TorsoTracker
from .torso_source import FixedTorso


# -- profiles: the parts ----------------------------------------------------------------------

def seed_parts(config: TrackerConfig, body: BodyConfig) -> TrackerParts:
    """Thesis 3.3: the body frame is the workcell's (the person faces +X), inner-point counts,
    Gaussian random-walk motion, start-pose initialisation."""
    motion = GaussianNoise(config.sigma_el, config.sigma_az, boundary=config.boundary)
    return TrackerParts(
        kinematics=KinematicTree(body, config.upper_arm, config.forearm),
        observation=InnerPointCount(config.radius, grid=True, cell=config.grid_cell),
        elbow_motion=motion,
        wrist_motion=motion,
        resampler=RESAMPLERS[config.resampling],
        elbow_limits=config.elbow,
        wrist_limits=config.wrist,
        initialiser=StartPoseInit(config.start_elbow, config.start_wrist, config.init_spread),
        constraint=torso_constraint(config, body) if config.torso_exclusion else Constraint(),
    )


def torso_constraint(config: TrackerConfig, body: BodyConfig) -> TorsoExclusion:
    """The torso box of the shape model, one arm radius narrower a side (the shoulder joints sit
    about that far inside the body's outline, so arms hanging by the sides stay feasible)."""
    return TorsoExclusion(torso_box(body, config.torso_depth, config.torso_height, margin=-config.radius))


def seed_tracker(config: TrackerConfig, body: BodyConfig | None) -> ArmTracker:
    """The thesis's tracker: needs the subject's body config."""
    if body is None:
        raise TrackerConfigError(f"tracker config: profile {config.profile!r} needs a body config "
                                 "(the fixed chest, neck, head and shoulders of thesis 3.3.4)")
    return ArmTracker(body, config, seed_parts(config, body))


def default_tracker(config: TrackerConfig, body: BodyConfig | None) -> DefaultTracker:
    """Our best tracker (:class:`.default_tracker.DefaultTracker`): no body config needed; a
    given one is only used with ``body_prior`` (then it is the fixed torso, as in the seed).
    Raises :class:`TrackerConfigError` for ``body_prior`` without a body."""
    if config.body_prior and body is None:
        raise TrackerConfigError("tracker config: key 'body_prior' is true but no body config was given")
    torso = FixedTorso(body) if config.body_prior else TorsoTracker()
    return DefaultTracker(config, torso, JointPredictor)


#: profile -> the function that composes its tracker from a config and an optional body config.
PARTS: dict[str, Callable[[TrackerConfig, BodyConfig | None], Any]] = {"seed": seed_tracker,
                                                                         "default": default_tracker}


def build_tracker(body: BodyConfig | None, config: TrackerConfig | str = "seed",
                  **overrides: Any) -> ArmTracker | DefaultTracker:
    """The tracker of a config's profile (or a profile name plus overrides): an
    :class:`ArmTracker` for ``seed`` (``body`` required), a ``DefaultTracker`` for ``default``
    (``body`` may be None). Raises :class:`TrackerConfigError`."""
    if isinstance(config, str):
        config = make_config(config, **overrides)
    elif overrides:
        config = config.replace(**overrides)
    return PARTS[config.profile](config, body)
