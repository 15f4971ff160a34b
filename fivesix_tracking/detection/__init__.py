"""Person detection (thesis 3.1-3.2), ROS-free.

- :mod:`.config`: every threshold (dataclasses, ``DetectionConfig.from_dict`` validation,
  per-camera defaults ``for_camera``, the thesis-only preset ``thesis``);
- :mod:`.masks`: mask morphology every mode uses (components, boxes, windowed closing, erosion,
  dilation);
- :mod:`.colour`: HSV seeds of the blue gown and pink gloves, the green drape, the thesis's
  morphology and blob selection;
- :mod:`.region_growing`: thesis Algorithm 1 (numba) and the person step around it;
- :mod:`.background`: depth background subtraction for street clothes;
- :mod:`.robot`: the robot arm grown from its fixed seed box (appendix A);
- :mod:`.points`: masks to camera-frame clouds, points far from the person removed;
- :mod:`.segmenter`: :class:`PersonSegmenter`, the one per-frame call of a segmenter node;
- :mod:`.camera_stage`: :class:`CameraStage`, one camera's stage (camera_info -> segmenter, the
  depth/colour pairing) that the segmenter node and the offline pipeline share.

Scoring against the synthetic workcell's ground truth is beside the evaluation, in
:mod:`fivesix_tracking.detection_scoring` (the only detection code that needs ``synth``).
"""

from .config import (BackgroundConfig, ColourConfig, DetectionConfig, DetectionConfigError, DetectionError,
                     GrowingConfig, HSVRange, PointsConfig, RobotConfig, RoiConfig)
from .segmenter import PersonSegmenter, SegmentationResult

__all__ = [
    "BackgroundConfig", "ColourConfig", "DetectionConfig", "DetectionConfigError", "DetectionError",
    "GrowingConfig", "HSVRange", "PointsConfig", "RobotConfig", "RoiConfig", "PersonSegmenter", "SegmentationResult",
]
