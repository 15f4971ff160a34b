"""fivesix_tracking: multi-Kinect v2 upper-body tracking for a robot-surgery workcell.

The core (this package, minus ``nodes``) never imports rclpy; the node wrappers do.
"""

__version__ = "0.1.0"
