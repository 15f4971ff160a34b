import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

package_name = "fivesix_tracking"


class InstallWithWarmUp(install):
    """setuptools' install (what ``colcon build`` runs), then ``fivesix warm-up`` on the installed
    copy: every numba kernel a node reaches compiled into numba's cache beside the installed
    modules, once per install instead of in every node's first start (minutes cold on a loaded
    machine). ``FIVESIX_WARM_UP`` chooses: unset or ``all``, every part; ``0``, none; or parts
    such as ``fusion,tracker`` (``fivesix warm-up --parts``). A warm-up that fails does not fail
    the install: the nodes then compile on their first start (one warning line says so). Not run
    for a wheel (``pip install .``) nor by ``colcon build --symlink-install`` (``develop``: the
    source tree's modules, which ``make venv`` warms up)."""

    def run(self):
        super().run()
        choice = os.environ.get("FIVESIX_WARM_UP", "all").strip()
        if any(c.startswith("bdist") for c in self.distribution.commands):
            return  # a wheel's staging copy (pip install .): its cache would not survive the unpacking
        if choice in ("0", "no", "none", "false"):
            print("fivesix_tracking: FIVESIX_WARM_UP=%s: no warm-up (the nodes compile on their first start)" % choice)
            return
        lib = os.path.abspath(self.install_lib)
        params = os.path.join(self.install_data, "share", package_name, "config", "workcell.yaml")
        cmd = [sys.executable, "-m", package_name + ".cli", "warm-up", "--params-file", params]
        if choice != "all":
            cmd += ["--parts", choice]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (lib, os.environ.get("PYTHONPATH")) if p))
        print("fivesix_tracking: compiling the numba kernels into %s (fivesix warm-up; FIVESIX_WARM_UP=0 skips "
              "it)" % lib, flush=True)
        # cwd: the installed package first on sys.path, never the source tree's copy
        rc = subprocess.call(cmd, cwd=lib, env=env, stdin=subprocess.DEVNULL)
        if rc != 0:
            print("fivesix_tracking: WARNING: fivesix warm-up failed (exit %d); the nodes compile their kernels "
                  "on their first start" % rc, flush=True)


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
    cmdclass={"install": InstallWithWarmUp},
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
