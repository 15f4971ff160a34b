"""The package built with colcon, as a ROS 2 workspace builds it, and run from the install space.

Once per module: the source (what a clone holds: no .venv, out/, caches) is copied to
``<tmp>/src/fivesix_tracking`` and ``colcon build`` runs with its build, install and log bases
in ``<tmp>``, with this interpreter's colcon. Then:

* the ament layout: the resource-index marker, ``share/fivesix_tracking/package.xml``, every
  ``config/*`` file (workcell.yaml, fastdds_shm.xml, fivesix.rviz) and ``launch/*.py``, one
  executable per console script in ``lib/fivesix_tracking`` (where ``ros2 run`` looks), the
  package data; found through the ament index the way ``ros2 run`` / ``ros2 pkg prefix`` do;
* ``fusion_node`` started as ``ros2 run`` starts it, ``install/fivesix_tracking/lib/
  fivesix_tracking/fusion_node``, in a shell that sourced ``install/local_setup.bash``, with
  the installed params file, on this run's own ROS domain: its publisher is matched, it found
  the installed Fast DDS profile through the ament index (its shared-memory segment is the 64
  MB one), and SIGINT ends it with 0;
* the install ran ``fivesix warm-up`` on the installed copy (setup.py's install command; here
  ``FIVESIX_WARM_UP=fusion``, the part the node below needs, to keep the build short): numba's
  cache files are beside the installed modules, and the installed fusion node loads them
  rather than compiling (it writes no cache file of its own).

Skipped when colcon (colcon-common-extensions: colcon-core and colcon-ros) is not importable;
``make venv`` installs it from requirements.txt.
"""

from __future__ import annotations

import configparser
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = "fivesix_tracking"

_MISSING = [m for m in ("colcon_core", "colcon_ros", "colcon_python_setup_py") if importlib.util.find_spec(m) is None]
pytestmark = [
    pytest.mark.skipif(bool(_MISSING), reason=f"colcon is not installed in this interpreter (no {', '.join(_MISSING)}): "
                       "pip install colcon-common-extensions (make venv installs it from requirements.txt)"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*"),
]

from fivesix_tracking.launcher import NODES  # noqa: E402
from graph_util import _ros_env, _shm  # noqa: E402,F401  (autouse fixtures)
from graph_util import DEADLINE_S, DOMAIN_ID, NodeProcess, Probe, graph_env  # noqa: E402

BUILD_TIMEOUT_S = 400.0  # the build compiles fusion's numba kernels (FIVESIX_WARM_UP=fusion)
COLD_START_S = 600.0
#: top-level entries of the work tree that a clone does not have (.gitignore) or colcon must not see
NOT_SOURCE = {".git", ".venv", "build", "install", "log", "out", ".cache", ".hypothesis", ".pytest_cache"}
SHM_SEGMENT_BYTES = 64 << 20  # config/fastdds_shm.xml's segment_size
COLCON = "import sys; from colcon_core.command import main; sys.exit(main())"
#: run a command in a shell that sourced the workspace, as a user does before ``ros2 run``
SOURCED = 'source "$1/local_setup.bash" && shift && exec "$@"'


def _ignore(directory: str, names: list[str]) -> set[str]:
    skip = {n for n in names if n == "__pycache__" or n.endswith((".pyc", ".egg-info"))}
    if Path(directory) == REPO:
        skip |= NOT_SOURCE & set(names)
    return skip


class Workspace:
    def __init__(self, root: Path):
        self.root = root
        self.src = root / "src" / PKG
        self.install = root / "install"
        self.prefix = self.install / PKG
        self.share = self.prefix / "share" / PKG
        self.lib = self.prefix / "lib" / PKG
        self.stdout = ""
        self.pkg_stderr = ""
        self.pkg_output = ""

    def site_packages(self) -> Path:
        hits = sorted(self.prefix.glob(f"lib/python3*/*-packages/{PKG}/__init__.py")) + sorted(
            self.prefix.glob(f"local/lib/python3*/*-packages/{PKG}/__init__.py"))
        assert len(hits) == 1, f"expected one installed {PKG} package under {self.prefix}, found {hits}"
        return hits[0].parent.parent

    def sourced(self, *cmd: str) -> list[str]:
        return ["bash", "-c", SOURCED, "bash", str(self.install), *cmd]


@pytest.fixture(scope="module")
def ws(tmp_path_factory) -> Workspace:
    w = Workspace(tmp_path_factory.mktemp("colcon_ws"))
    shutil.copytree(REPO, w.src, ignore=_ignore, symlinks=True)
    env = dict(os.environ)
    env["COLCON_HOME"] = str(w.root / "colcon_home")  # no user defaults.yaml / mixins
    env["FIVESIX_WARM_UP"] = "fusion"  # setup.py's install warms up this part only (all by default)
    cmd = [sys.executable, "-c", COLCON, "--log-base", str(w.root / "log"), "build",
           "--base-paths", str(w.root / "src"), "--build-base", str(w.root / "build"),
           "--install-base", str(w.install), "--executor", "sequential"]
    proc = subprocess.run(cmd, cwd=w.root, env=env, stdin=subprocess.DEVNULL, capture_output=True,
                          text=True, timeout=BUILD_TIMEOUT_S)
    w.stdout = proc.stdout + proc.stderr
    err_log = w.root / "log" / "latest_build" / PKG / "stderr.log"
    w.pkg_stderr = err_log.read_text(errors="replace") if err_log.is_file() else ""
    out_log = w.root / "log" / "latest_build" / PKG / "stdout_stderr.log"
    w.pkg_output = out_log.read_text(errors="replace") if out_log.is_file() else ""
    assert proc.returncode == 0, f"colcon build failed ({proc.returncode}):\n{w.stdout}\n{w.pkg_stderr}"
    return w


def _console_scripts(w: Workspace) -> set[str]:
    eps = sorted(w.site_packages().glob(f"{PKG}-*.egg-info/entry_points.txt")) + sorted(
        w.site_packages().glob(f"{PKG}-*.dist-info/entry_points.txt"))
    assert len(eps) == 1, eps
    cp = configparser.ConfigParser()
    cp.read(eps[0])
    return set(cp["console_scripts"])


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def test_colcon_build_installs_the_ament_layout(ws):
    assert re.search(r"Summary: 1 package finished", ws.stdout), ws.stdout
    # setup.py lists fivesix_tracking.data as a package: no setuptools "would be ignored" fallback
    assert "would be ignored" not in ws.pkg_stderr and f"{PKG}.data" not in ws.pkg_stderr, ws.pkg_stderr

    marker = ws.prefix / "share" / "ament_index" / "resource_index" / "packages" / PKG
    assert marker.is_file(), "no ament resource-index marker: ros2 run / ros2 pkg cannot find the package"
    assert (ws.share / "package.xml").read_bytes() == (REPO / "package.xml").read_bytes()

    config = _files(ws.share / "config")
    assert config == _files(REPO / "config")  # every config file, byte for byte
    assert {"workcell.yaml", "fastdds_shm.xml", "fivesix.rviz"} <= set(config)
    launch = _files(ws.share / "launch")
    assert launch == {p.name: p.read_bytes() for p in sorted((REPO / "launch").glob("*.py"))}
    assert "workcell.launch.py" in launch

    scripts = _console_scripts(ws)
    assert scripts == {"fivesix"} | {spec.module for spec in NODES}  # DESIGN: one per node + the CLI
    for name in scripts:
        exe = ws.lib / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} is not an executable"
    site = ws.site_packages()
    assert (site / PKG / "data" / "kinect2_calib.yaml").is_file()  # package data (synth.calib)
    assert (site / PKG / "nodes" / "fusion_node.py").is_file()


def test_ament_index_finds_the_install_like_ros2_run(ws, monkeypatch):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join(
        p for p in (str(ws.prefix), os.environ.get("AMENT_PREFIX_PATH", "")) if p))
    assert Path(get_package_prefix(PKG)) == ws.prefix
    assert Path(get_package_share_directory(PKG)) == ws.share  # ros2 launch / ros2 pkg prefix --share
    # ros2 run <pkg> <exe> runs <prefix>/lib/<pkg>/<exe>
    found = sorted(p.name for p in (Path(get_package_prefix(PKG)) / "lib" / PKG).iterdir() if os.access(p, os.X_OK))
    assert {spec.module for spec in NODES} <= set(found), found


def test_sourced_install_imports_the_installed_copy(ws, tmp_path):
    """In a shell that sourced install/local_setup.bash, fivesix_tracking and every console
    script's entry point come from the install space, not from the source tree (the venv's
    editable install comes after PYTHONPATH). Run outside the work tree: ``python -c`` puts the
    working directory first on sys.path (an installed script puts its own directory there)."""
    code = ("import importlib.metadata as md, fivesix_tracking\n"
            "d = md.distribution('fivesix_tracking')\n"
            "[ep.load() for ep in d.entry_points if ep.group == 'console_scripts']\n"
            "print(fivesix_tracking.__file__); print(d.locate_file(''))\n")
    env = graph_env(tmp_path / "ros_log")
    proc = subprocess.run(ws.sourced(sys.executable, "-c", code), env=env, capture_output=True, text=True,
                          timeout=DEADLINE_S, stdin=subprocess.DEVNULL, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    module_file, dist_root = (Path(line) for line in proc.stdout.split())
    assert module_file.is_relative_to(ws.prefix), module_file
    assert dist_root.resolve() == ws.site_packages().resolve()


def _shm_segments(pid: int) -> dict[str, int]:
    """The Fast DDS shared-memory files mapped by ``pid``, with their mapped size (bytes)."""
    sizes: dict[str, int] = {}
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return sizes
    for line in maps.splitlines():
        parts = line.split()
        if len(parts) >= 6 and parts[5].startswith("/dev/shm/fastrtps_"):
            lo, hi = (int(x, 16) for x in parts[0].split("-"))
            sizes[parts[5]] = sizes.get(parts[5], 0) + hi - lo
    return sizes


def _numba_cache(site: Path) -> dict[str, float]:
    """numba's cache files under the installed package, with their modification times."""
    return {str(p.relative_to(site)): p.stat().st_mtime for p in (site / PKG).rglob("__pycache__/*.nb[ic]")}


def test_the_install_warmed_up_the_numba_kernels(ws):
    assert "compiling the numba kernels into" in ws.pkg_output, ws.pkg_output[-3000:]
    assert re.search(r"warm-up fusion: [\d.]+ s", ws.pkg_output), ws.pkg_output[-3000:]
    assert "WARNING: fivesix warm-up failed" not in ws.pkg_output
    cache = _numba_cache(ws.site_packages())
    assert any(Path(f).name.startswith("fusion.") and f.endswith(".nbi") for f in cache), sorted(cache)


def test_installed_fusion_node_comes_up_and_stops_on_sigint(ws, tmp_path):
    from sensor_msgs.msg import PointCloud2

    env = graph_env(tmp_path / "ros_log")
    for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        env.pop(k, None)  # the node must find the installed profile itself
    params = ws.share / "config" / "workcell.yaml"
    cache_before = _numba_cache(ws.site_packages())
    cmd = ws.sourced(str(ws.lib / "fusion_node"), "--ros-args", "--params-file", str(params))
    with Probe(DOMAIN_ID) as probe:
        probe.subscribe("/fivesix/person/points", PointCloud2)
        node = NodeProcess(cmd, tmp_path, "fusion_node", env)
        try:
            alive = lambda: node.poll() is None or pytest.fail(f"fusion_node exited {node.poll()}:\n{node.stderr}")  # noqa: E731
            sub = probe.subs["/fivesix/person/points"]
            # a fresh install's numba cache is cold: the node compiles its kernels before it
            # publishes (minutes on a loaded machine; `fivesix warm-up` would do it once)
            probe.spin_until(lambda: sub.get_publisher_count() > 0, timeout=COLD_START_S,
                             what="fusion_node's publisher", also=alive)
            probe.spin_until(lambda: any(s >= SHM_SEGMENT_BYTES for s in _shm_segments(node.proc.pid).values()),
                             timeout=10, what="the node's 64 MB Fast DDS segment (config/fastdds_shm.xml "
                             f"found through the ament index); mapped: {_shm_segments(node.proc.pid)}", also=alive)
            alive()
            code = node.interrupt()
        finally:
            node.close()
    err = node.stderr
    assert code == 0, err
    assert "Traceback" not in err
    assert "fusing kinect2_1, kinect2_2, kinect2_3, kinect2_4 into /fivesix/person/points (frame workcell" in err, err
    # its kernels came from the install's cache: it compiled (and so wrote) nothing
    after = _numba_cache(ws.site_packages())
    assert after == cache_before, sorted(set(after.items()) ^ set(cache_before.items()))


def test_installed_launcher_finds_the_installed_config(ws, tmp_path):
    code = ("from fivesix_tracking import launcher\n"
            "print(launcher.default_params_file()); print(launcher._shipped_profile())\n")
    proc = subprocess.run(ws.sourced(sys.executable, "-c", code), env=graph_env(tmp_path / "ros_log"),
                          capture_output=True, text=True, timeout=DEADLINE_S, stdin=subprocess.DEVNULL, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    params, profile = proc.stdout.split()
    assert Path(params) == ws.share / "config" / "workcell.yaml"
    assert Path(profile) == ws.share / "config" / "fastdds_shm.xml"
