"""The launch_testing test of the graph (test/launch_testing_files/graph_synthetic_launch_test.py)
run as ROS users run one, ``python -m launch_testing.launch_test FILE`` (launch_testing's
pytest plugin is not needed; it is not registered here: the framework is on PYTHONPATH only),
against an install prefix of this checkout. Also: launch_testing's pytest plugin loads under
the pytest that requirements.txt pins (it fails under pytest 9, ros2/launch issue 979).
Skipped when the framework is not beside the repository (../shared/vendor/ros2_launch)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from ros2_launch_util import SKIP, add_to_sys_path, launch_env, make_prefix

pytestmark = [SKIP, pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")]

from graph_util import _ros_env, _shm  # noqa: E402,F401  (autouse fixtures)
from graph_util import graph_env  # noqa: E402

TEST_FILE = Path(__file__).resolve().parent / "launch_testing_files" / "graph_synthetic_launch_test.py"


def test_launch_testing_plugin_loads_under_the_pinned_pytest():
    add_to_sys_path()
    import importlib

    hooks = importlib.import_module("launch_testing.pytest.hooks")
    assert pytest.version_tuple[0] == 8, pytest.__version__
    assert hasattr(hooks, "pytest_pycollect_makemodule")


def test_graph_with_launch_testing(tmp_path):
    prefix = make_prefix(tmp_path / "install" / "fivesix_tracking")
    env = launch_env(graph_env(tmp_path / "ros_log"), prefix)
    proc = subprocess.run([sys.executable, "-m", "launch_testing.launch_test", str(TEST_FILE)], env=env,
                          capture_output=True, text=True, timeout=900, stdin=subprocess.DEVNULL, cwd=tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-8000:]
    assert re.search(r"Ran 1 test .*\n\s*\nOK", out), out[-4000:]  # the active test
    assert re.search(r"Ran 2 tests .*\n\s*\nOK", out), out[-4000:]  # the post-shutdown checks
    assert "process has died" not in out and "escalating to" not in out, out[-4000:]
