"""The arm tracker of thesis 3.3, ROS-free: a kinematic tree with a fixed torso, cylinders on
the arm bones, and four chained 2-D particle filters (right/left elbow -> wrist).

Pieces, one concept a module, each importing only those below it in this list: :mod:`.kinematics`
(angles <-> joint positions), :mod:`.shapes` (cylinders, box), :mod:`.likelihood` (observation
models), :mod:`.motion` (motion models), :mod:`.particle_filter` (the generic filter),
:mod:`.body_config` (``body.yaml``), :mod:`.config` (:class:`TrackerConfig` and the profiles'
values), :mod:`.result` (:class:`TrackResult`, the filter names), :mod:`.partitioned_tracker`
(the seed's composition, :class:`ArmTracker`); the ``default`` profile's
:mod:`.default_tracker` with :mod:`.exclusive_count` (its likelihood), :mod:`.arm_search` (its
hypotheses), :mod:`.torso` (torso, bones; behind :mod:`.torso_source`) and :mod:`.prediction`
(the joints' Kalman filters); :mod:`.profiles` assembles a profile's tracker from those.

Typical use::

    body = load_body_config("seq/body.yaml")
    tracker = build_tracker(body, "seed")          # the thesis's; needs the body config
    tracker = build_tracker(None, "default")       # issue 6: finds the torso and the arms by itself
    for cloud, stamp in clouds:
        r = tracker.step(cloud, stamp)            # r.joints (9, 3) NaN where missing, r.present (9,)
"""

from .body_config import BodyConfig, BodyConfigError, load_body_config
from .config import TrackerConfig, TrackerConfigError, make_config, needs_body
from .default_tracker import DefaultTracker
from .likelihood import InnerPointCount, ObservationModel, Score
from .motion import GaussianNoise, MotionModel
from .particle_filter import ParticleFilter, survival_diagnostic
from .partitioned_tracker import ArmTracker
from .profiles import build_tracker
from .result import FILTERS, TrackResult
from .shapes import Box, Cylinder

__all__ = [
    "FILTERS", "ArmTracker", "BodyConfig", "BodyConfigError", "Box", "Cylinder", "DefaultTracker", "GaussianNoise",
    "InnerPointCount", "MotionModel", "ObservationModel", "ParticleFilter", "Score", "TrackResult",
    "TrackerConfig", "TrackerConfigError", "build_tracker", "load_body_config", "make_config", "needs_body",
    "survival_diagnostic",
]
