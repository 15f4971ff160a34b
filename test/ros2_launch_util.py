"""The real ROS 2 Jazzy launch framework for tests (``../shared/vendor/ros2_launch``; SOURCE.md).

* :func:`vendor_dir`: the framework's ``python/`` folder beside the repository (a clone's
  ``../shared``, or for a git worktree the main checkout's ``../shared``); None when absent,
  and :data:`SKIP` skips the tests that need it, saying why;
* ``test/launch_stubs``: a stand-in ``composition_interfaces.srv`` (``launch_ros.actions``
  imports it for composable nodes, which we do not use; the message package is not on the
  registry);
* :func:`make_prefix`: an install prefix as colcon makes it (ament index marker,
  ``share/fivesix_tracking/{package.xml,launch,config}``, one executable a console script in
  ``lib/fivesix_tracking``) whose executables run this checkout's code, so that
  ``ros2 launch fivesix_tracking workcell.launch.py`` finds everything as in a workspace;
* :func:`ros2_launch_cmd`: ``ros2 launch`` as ros2cli runs it:
  ``ros2launch.api.get_share_file_path_from_package`` then ``launch_a_launch_file``.
"""

from __future__ import annotations

import configparser
import importlib.util
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = "fivesix_tracking"
STUBS = Path(__file__).resolve().parent / "launch_stubs"
VENDOR_REL = Path("shared") / "vendor" / "ros2_launch" / "python"


def _main_checkout(repo: Path) -> Path | None:
    """For a git worktree (``.git`` is a file ``gitdir: <main>/.git/worktrees/<name>``), the
    main checkout; else None."""
    git = repo / ".git"
    if not git.is_file():
        return None
    text = git.read_text().strip()
    if not text.startswith("gitdir:"):
        return None
    gitdir = Path(text.split(":", 1)[1].strip())
    if not gitdir.is_absolute():
        gitdir = (repo / gitdir).resolve()
    if gitdir.parent.name == "worktrees":
        return gitdir.parent.parent.parent
    return None


def vendor_dir(repo: Path = REPO) -> Path | None:
    """The launch framework's ``python/`` folder: ``<repo>/../shared/vendor/ros2_launch/python``
    (a clone with ``shared/`` beside it, as CI has), else the same beside a worktree's main
    checkout; None when neither exists."""
    for base in (repo, _main_checkout(repo)):
        if base is not None:
            d = base.parent / VENDOR_REL
            if (d / "launch" / "__init__.py").is_file():
                return d
    return None


VENDOR = vendor_dir()
_MISSING_DEPS = [m for m in ("osrf_pycommon", "lark") if importlib.util.find_spec(m) is None]
SKIP = pytest.mark.skipif(
    VENDOR is None or bool(_MISSING_DEPS),
    reason=("the ROS 2 launch framework is not beside the repository (../shared/vendor/ros2_launch)"
            if VENDOR is None else
            f"the launch framework needs {', '.join(_MISSING_DEPS)} (pip install -r requirements.txt)"))


def pythonpath() -> str:
    """PYTHONPATH for a process that runs the framework: the vendored packages, the stand-in
    ``composition_interfaces``, then whatever was there."""
    parts = [str(VENDOR), str(STUBS)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return os.pathsep.join(parts)


def add_to_sys_path() -> None:
    """The same for this process (launch_testing in-process); the vendored ``launch`` must beat
    the repository's ``launch/`` folder, which Python would take as a namespace package."""
    for p in (str(STUBS), str(VENDOR)):
        if p in sys.path:
            sys.path.remove(p)
        sys.path.insert(0, p)
    mod = sys.modules.get("launch")
    if mod is not None and getattr(mod, "__file__", None) is None:  # the namespace package
        for name in [n for n in sys.modules if n == "launch" or n.startswith("launch.")]:
            del sys.modules[name]


def console_scripts() -> dict[str, str]:
    """setup.py's console scripts: name -> ``module:function``."""
    import ast

    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == "console_scripts":
                    return dict(e.split(" = ", 1) for e in ast.literal_eval(v))
    raise AssertionError("no console_scripts in setup.py")


def make_prefix(root: Path) -> Path:
    """An install prefix at ``root`` (see the module docstring); returns it."""
    share = root / "share" / PKG
    (root / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True, exist_ok=True)
    (root / "share" / "ament_index" / "resource_index" / "packages" / PKG).write_text("")
    for sub in ("launch", "config"):
        (share / sub).mkdir(parents=True, exist_ok=True)
        for f in sorted((REPO / sub).iterdir()):
            if f.is_file() and (sub != "launch" or f.suffix == ".py"):
                (share / sub / f.name).write_bytes(f.read_bytes())
    (share / "package.xml").write_bytes((REPO / "package.xml").read_bytes())
    lib = root / "lib" / PKG
    lib.mkdir(parents=True, exist_ok=True)
    for name, target in console_scripts().items():
        module, func = target.split(":")
        exe = lib / name
        exe.write_text(f"#!{sys.executable}\nimport sys\nfrom {module} import {func}\n"
                       f"if __name__ == '__main__':\n    sys.exit({func}())\n")
        exe.chmod(0o755)
    return root


ROS2_LAUNCH = """\
import sys
from ros2launch.api import get_share_file_path_from_package, launch_a_launch_file
package, file_name, *arguments = sys.argv[1:]
path = get_share_file_path_from_package(package_name=package, file_name=file_name)
sys.exit(launch_a_launch_file(launch_file_path=path, launch_file_arguments=arguments))
"""


def ros2_launch_cmd(*arguments: str) -> list[str]:
    """``ros2 launch fivesix_tracking workcell.launch.py ARG:=VALUE ...`` (see the module docstring)."""
    return [sys.executable, "-c", ROS2_LAUNCH, PKG, "workcell.launch.py", *arguments]


def launch_env(base: dict[str, str], prefix: Path) -> dict[str, str]:
    """``base`` plus the framework on PYTHONPATH and ``prefix`` first on AMENT_PREFIX_PATH."""
    env = dict(base)
    env["PYTHONPATH"] = pythonpath()
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(p for p in (str(prefix), base.get("AMENT_PREFIX_PATH", "")) if p)
    return env
