"""The torso and the body's dimensions from the fused cloud alone (issue 6, thesis 3.3.4 and 5.2).

The thesis fixes chest, neck, head and shoulders from a per-subject body config measured by hand
in a start frame, and uses 27 cm bones and 5 cm cylinders for everybody. The ``default`` profile
needs none of that: this package finds the person in each fused cloud, estimates the torso's pose
(position, yaw, forward lean) and dimensions (height, shoulder width), follows them over time,
and measures the arm bones and the limb radius during the first seconds.

One module a step, each importing only those before it:

* :mod:`.state`: :class:`TorsoState` (one frame's torso) and the anthropometric ratios.
* :mod:`.person`: the person is the largest blob of a coarse XY occupancy grid.
* :mod:`.section`: a horizontal slice of the chest below the arm pits gives the torso's
  cross-section: per angular bin around a guess of its centre the innermost surface (arms and
  hands are outside the torso, so they do not move it), and a robust ellipse through it.
* :mod:`.estimate`: :func:`estimate_torso`, one cloud -> :class:`TorsoState` (or None without a
  person). The head top (in the column where the head was) gives the height and the head's
  centre; the section's centre the torso's; the shoulder line (the yaw) is the line across which
  that section is most mirror-symmetric (the ellipse's axes are not reliable, the front bulges),
  searched near the ellipse's long axis or the prior's yaw; which way the person faces comes
  from the prior, else the table side. The head's offset ahead of the section gives the lean;
  the shoulder slice's ends along the shoulder line, less the shoulders' flesh, the shoulder
  width. Chest, neck, head and shoulders follow by a rigid upper-body model
  (:meth:`TorsoState.from_pose`).
* :mod:`.bones`: :class:`BoneLengthEstimator`, bone lengths and limb radius (:func:`measure_arm`).
* :mod:`.tracker`: :class:`TorsoTracker`, the torso over time.
"""

from .bones import ArmMeasurement, BoneLengthEstimator, measure_arm, torso_local
from .estimate import DEFAULT_SETTINGS, EstimatorSettings, estimate_torso, shoulder_line
from .person import arm_mask_from, person_mask
from .section import Ellipse, fit_ellipse, fit_ellipse_reference, sagittal_yaw, torso_section
from .state import TorsoState, alpha_beta_gains, height_priors, wrap_angle
from .tracker import TorsoTracker

__all__ = [
    "DEFAULT_SETTINGS", "ArmMeasurement", "BoneLengthEstimator", "Ellipse", "EstimatorSettings", "TorsoState",
    "TorsoTracker", "alpha_beta_gains", "arm_mask_from", "estimate_torso", "fit_ellipse", "fit_ellipse_reference",
    "height_priors", "measure_arm", "person_mask", "sagittal_yaw", "shoulder_line", "torso_local", "torso_section",
    "wrap_angle",
]
