"""The arm tracker of thesis 3.3, ROS-free: a kinematic tree with a fixed torso, cylinders on
the arm bones, and four chained 2-D particle filters (right/left elbow -> wrist).

Pieces, one concept a module: :mod:`.kinematics` (angles <-> joint positions), :mod:`.shapes`
(cylinders, box), :mod:`.likelihood` (observation models), :mod:`.motion` (motion models),
:mod:`.particle_filter` (the generic filter), :mod:`.tracker` (composition), :mod:`.profiles`
(``seed``/``default`` as a choice of parts), :mod:`.body_config` (``body.yaml``); the
``default`` profile's :mod:`.default_tracker` with :mod:`.exclusive_count` (its likelihood),
:mod:`.arm_search` (its hypotheses), :mod:`.body_estimation` (torso, bones) and
:mod:`.prediction` (the joints' Kalman filters).

Typical use::

    body = load_body_config("seq/body.yaml")
    tracker = build_tracker(body, "seed")          # the thesis's; needs the body config
    tracker = build_tracker(None, "default")       # issue 6: finds the torso and the arms by itself
    for cloud, stamp in clouds:
        r = tracker.step(cloud, stamp)            # r.joints (9, 3) NaN where missing, r.present (9,)
"""

from .body_config import BodyConfig, BodyConfigError, load_body_config
from .default_tracker import DefaultTracker
from .likelihood import InnerPointCount, ObservationModel, Score
from .motion import GaussianNoise, MotionModel
from .particle_filter import ParticleFilter, survival_diagnostic
from .profiles import TrackerConfig, TrackerConfigError, build_tracker, make_config
from .shapes import Box, Cylinder
from .tracker import FILTERS, ArmTracker, TrackResult

__all__ = [
    "FILTERS", "ArmTracker", "BodyConfig", "BodyConfigError", "Box", "Cylinder", "DefaultTracker", "GaussianNoise",
    "InnerPointCount", "MotionModel", "ObservationModel", "ParticleFilter", "Score", "TrackResult",
    "TrackerConfig", "TrackerConfigError", "build_tracker", "load_body_config", "make_config",
    "survival_diagnostic",
]
