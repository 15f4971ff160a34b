"""The fivesix node graph for a full ROS 2 install: ``ros2 launch fivesix_tracking workcell.launch.py``.

Arguments:
    params_file: the ROS 2 params file of every node (default: the installed
        ``config/workcell.yaml``).
    source: ``synthetic`` (the live synthetic workcell), ``bag`` (play ``bag``) or ``live``
        (real Kinects publish the camera topics; only the algorithm nodes start).
    bag: the rosbag2 directory for ``source:=bag``.

The nodes are those of ``fivesix_tracking.launcher.NODES`` (the same list ``fivesix launch``
starts), each its own process, with the shared-memory Fast DDS profile and the malloc settings
of shared/ROS_NOTES.md. Nodes whose module is not written yet are left out.
"""

from __future__ import annotations

import os

try:  # only a full ROS 2 install has launch / launch_ros (not on PyPI)
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, LogInfo, SetEnvironmentVariable
    from launch.conditions import LaunchConfigurationEquals
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node
except ImportError:  # pragma: no cover - pip-only environment: `fivesix launch` instead
    LaunchDescription = None

from fivesix_tracking.launcher import DEFAULT_CAMERAS, MALLOC_ENV, NODES, cameras_of


def _share_dir() -> str:
    try:
        from ament_index_python.packages import get_package_share_directory

        return get_package_share_directory("fivesix_tracking")
    except Exception:  # noqa: BLE001 - not installed in an ament index: the source tree
        return os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def generate_launch_description():
    if LaunchDescription is None:
        raise RuntimeError("launch and launch_ros are not installed: use `fivesix launch`")
    share = _share_dir()
    default_params = os.path.join(share, "config", "workcell.yaml")
    params_file = LaunchConfiguration("params_file")
    actions = [
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS 2 params file of every node"),
        DeclareLaunchArgument("source", default_value="synthetic",
                              description="synthetic | bag | live"),
        DeclareLaunchArgument("bag", default_value="", description="rosbag2 directory for source:=bag"),
        SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE",
                               os.path.join(share, "config", "fastdds_shm.xml")),
    ]
    actions += [SetEnvironmentVariable(k, v) for k, v in MALLOC_ENV.items()]
    cameras = cameras_of(default_params) if os.path.isfile(default_params) else list(DEFAULT_CAMERAS)
    for spec in NODES:
        if not spec.available():
            actions.append(LogInfo(msg=f"{spec.name}: {spec.module_path} not written yet; not started"))
            continue
        condition = LaunchConfigurationEquals("source", spec.source) if spec.source else None
        extra = dict(spec.params)
        if spec.source == "bag":
            extra["bag"] = LaunchConfiguration("bag")
        instances = ([(f"{spec.name}_{c}", {**extra, "camera": c}) for c in cameras]
                     if spec.per_camera else [(spec.name, extra)])
        for name, params in instances:
            actions.append(Node(
                package="fivesix_tracking", executable=spec.module, name=name, output="screen",
                parameters=[params_file, params] if params else [params_file],
                condition=condition,
            ))
    return LaunchDescription(actions)
