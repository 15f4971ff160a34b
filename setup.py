import os
from glob import glob

from setuptools import find_packages, setup

package_name = "fivesix_tracking"

setup(
    name=package_name,
    version="0.1.0",
    # fivesix_tracking/data holds no Python (kinect2_calib.yaml only): listed as a package of its
    # own, or setuptools installs it only through a deprecated fallback (a warning on every
    # colcon build, and "likely to change in future versions").
    packages=find_packages(exclude=["test", "test.*"]) + [package_name + ".data"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", [f for f in glob("config/*") if os.path.isfile(f)]),
        ("share/" + package_name + "/config/rigs", glob("config/rigs/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
    ],
    package_data={package_name + ".data": ["*.yaml", "*.npz", "*.md"]},
    include_package_data=True,
    install_requires=["setuptools", "numpy", "scipy", "numba", "pyyaml", "rosbags"],
    extras_require={"plots": ["matplotlib"]},
    zip_safe=True,
    maintainer="fivesix_tracking developers",
    maintainer_email="fivesix@example.org",
    description="Multi-Kinect v2 upper-body tracking for a robot-surgery workcell (ROS 2 Jazzy).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "fivesix = fivesix_tracking.cli:main",
            "player_node = fivesix_tracking.nodes.player_node:main",
            "synthetic_workcell_node = fivesix_tracking.nodes.synthetic_workcell_node:main",
            "segmenter_node = fivesix_tracking.nodes.segmenter_node:main",
            "fusion_node = fivesix_tracking.nodes.fusion_node:main",
            "tracker_node = fivesix_tracking.nodes.tracker_node:main",
        ],
    },
)
