"""Serialized ROS 2 messages as numpy, ROS-free: the graph's hot message path (issue 14).

* :mod:`.cdr` - the plain CDR reader (views of the buffer) and writer, :class:`CdrError`;
* :mod:`.sensor` - sensor_msgs/Image, CompressedImage, CameraInfo, PointCloud2 and std_msgs/String parsed from
  and built into CDR bytes (for rclpy's ``raw=True`` subscriptions and
  ``Publisher.publish(bytes)``);
* :mod:`.templates` - messages of a fixed layout (PoseArray, MarkerArray) serialized once and
  refilled each frame in place.
"""

from .cdr import CdrError, CdrReader, CdrWriter
from .sensor import (CameraInfo, CompressedImage, Header, Image, PointCloud2, PointField, RegionOfInterest, Time,
                     build_compressed_image, build_image, build_point_cloud2_xyz, build_string, parse_camera_info,
                     parse_compressed_image, parse_image, parse_point_cloud2, parse_string, stamp_ns)

__all__ = [
    "CdrError", "CdrReader", "CdrWriter", "CameraInfo", "CompressedImage", "Header", "Image", "PointCloud2",
    "PointField", "RegionOfInterest", "Time", "build_compressed_image", "build_image", "build_point_cloud2_xyz",
    "build_string", "parse_camera_info", "parse_compressed_image", "parse_image", "parse_point_cloud2",
    "parse_string", "stamp_ns",
]
