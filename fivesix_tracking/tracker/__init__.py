"""The arm tracker of thesis 3.3, ROS-free: a kinematic tree with a fixed torso, cylinders on
the arm bones, and four chained 2-D particle filters (right/left elbow -> wrist).

Pieces, one concept a module: :mod:`.kinematics` (angles <-> joint positions), :mod:`.shapes`
(cylinders, box), :mod:`.likelihood` (observation models), :mod:`.motion` (motion models),
:mod:`.particle_filter` (the generic filter), :mod:`.tracker` (composition), :mod:`.profiles`
(``seed``/``default`` as a choice of parts), :mod:`.body_config` (``body.yaml``).

Typical use::

    body = load_body_config("seq/body.yaml")
    tracker = build_tracker(body, "seed")          # or build_tracker(body, make_config("default", particles=30))
    for cloud, stamp in clouds:
        r = tracker.step(cloud, stamp)            # r.joints (9, 3) NaN where missing, r.present (9,)
"""

from .body_config import BodyConfig, BodyConfigError, load_body_config
from .likelihood import InnerPointCount, ObservationModel, Score
from .motion import GaussianNoise, MotionModel
from .particle_filter import ParticleFilter, survival_diagnostic
from .profiles import TrackerConfig, TrackerConfigError, build_tracker, make_config
from .shapes import Box, Cylinder
from .tracker import FILTERS, ArmTracker, TrackResult

__all__ = [
    "FILTERS", "ArmTracker", "BodyConfig", "BodyConfigError", "Box", "Cylinder", "GaussianNoise",
    "InnerPointCount", "MotionModel", "ObservationModel", "ParticleFilter", "Score", "TrackResult",
    "TrackerConfig", "TrackerConfigError", "build_tracker", "load_body_config", "make_config",
    "survival_diagnostic",
]
