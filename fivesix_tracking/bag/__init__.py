"""rosbag2 I/O of the synthetic workcell, ROS-free (rosbags only).

:class:`SynthBagWriter` writes :class:`~fivesix_tracking.frames.CameraFrame` s as the iai_kinect2
SD topics plus ground-truth labels; :class:`SynthBagReader` / :func:`open_bag` read any rosbag2
back as numpy payloads; :func:`topics` lists a bag's topics.
"""

from .reader import (
    BagReadError,
    BagRecord,
    RawRecord,
    SynthBagReader,
    camera_info_intrinsics,
    cloud_xyz,
    decode,
    image_array,
    open_bag,
    topics,
)
from .writer import GROUNDTRUTH_QOS, SENSOR_QOS, BagWriteError, CameraTopics, SynthBagWriter

__all__ = [
    "BagReadError",
    "BagRecord",
    "BagWriteError",
    "CameraTopics",
    "GROUNDTRUTH_QOS",
    "RawRecord",
    "SENSOR_QOS",
    "SynthBagReader",
    "SynthBagWriter",
    "camera_info_intrinsics",
    "cloud_xyz",
    "decode",
    "image_array",
    "open_bag",
    "topics",
]
