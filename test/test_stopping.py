"""nodes/stopping.py: which processes are node processes, which Fast DDS files a process owns,
and a node process stopped by SIGINT/SIGTERM while importing, starting and running, with a
duplicate signal (terminal + launcher): exit 0 within the watchdog's 2.5 s, no file of its own
left in /dev/shm. Each signal is sent once a condition holds (read from /proc), never after a
sleep."""

from __future__ import annotations

import fcntl
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from fivesix_tracking.nodes import stopping
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import DEADLINE_S, NodeProcess, graph_env

PARAMS = Path(__file__).resolve().parents[1] / "config" / "workcell.yaml"
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")


def test_is_node_process():
    f = stopping.is_node_process
    assert f(["x"], ["python", "-m", "fivesix_tracking.nodes.fusion_node", "--ros-args"])
    assert not f(["x"], ["python", "-m", "fivesix_tracking.cli", "launch"])
    assert not f(["x"], ["python", "-m", "pytest", "test"])
    assert f(["/ws/install/fivesix_tracking/lib/fivesix_tracking/tracker_node"], ["python", "tracker_node"])
    assert not f(["/usr/bin/other_node"], ["python", "other_node"])  # not one of ours


def test_own_shm_files_are_those_whose_lock_this_process_holds(tmp_path):
    for name in ("fastrtps_mine", "fastrtps_mine_el", "sem.fastrtps_mine_mutex", "fastrtps_theirs", "fastrtps_theirs_el"):
        (tmp_path / name).write_bytes(b"x")
    fd = os.open(tmp_path / "fastrtps_mine_el", os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        got = stopping.own_shm_files(os.getpid(), shm_dir=tmp_path)
    finally:
        os.close(fd)
    assert sorted(p.name for p in got) == ["fastrtps_mine", "fastrtps_mine_el", "sem.fastrtps_mine_mutex"]


def _maps(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return ""


def _sigcgt(pid: int) -> int:
    """The signals ``pid`` has handlers for (a bit mask, /proc/<pid>/status)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return int(line.split()[1], 16)
    except OSError:
        pass
    return 0


def _until(cond, what: str, node: NodeProcess, timeout: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if node.poll() is not None:
            pytest.fail(f"{node.name} exited {node.poll()} before {what}:\n{node.stderr}")
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}:\n{node.stderr}")
        time.sleep(0.005)


@pytest.mark.parametrize("phase", ["importing", "running"])
@pytest.mark.parametrize("signals", [(signal.SIGINT,), (signal.SIGTERM,), (signal.SIGINT, signal.SIGTERM)])
def test_node_stops_with_0_at_any_moment(tmp_path, phase, signals):
    node = NodeProcess.module("fivesix_tracking.nodes.fusion_node", ["--params-file", str(PARAMS)], tmp_path,
                              env=graph_env(tmp_path / "ros_log"))
    owned: set[Path] = set()
    try:
        if phase == "importing":  # our handlers are in (fivesix_tracking.nodes), rclpy not yet
            def importing() -> bool:
                caught = _sigcgt(node.proc.pid)
                return caught & 1 << (signal.SIGINT - 1) and caught & 1 << (signal.SIGTERM - 1) and \
                    "librcl.so" not in _maps(node.proc.pid)

            _until(importing, "the node importing", node)
        else:
            def up() -> bool:
                owned.update(stopping.own_shm_files(node.proc.pid))
                return "fusing kinect2_1" in node.stderr

            _until(up, "the node running", node)
            owned.update(stopping.own_shm_files(node.proc.pid))
            assert owned
        for s in signals:
            node.proc.send_signal(s)
        code = node.wait()
    finally:
        node.close()
    assert code == 0, (code, node.stderr)
    assert "Traceback" not in node.stderr and "took more than" not in node.stderr, node.stderr
    # its segments go; a port file (fastrtps_port*) stays while another participant of the
    # domain on this machine still uses it (Fast DDS unlinks it with its last user)
    assert not [p for p in owned if p.exists() and "fastrtps_port" not in p.name], owned


_LOCK_HELD = r"""
import os, signal, sys, time
from fivesix_tracking.nodes import stopping
stopping.install("importing")  # as a node process's early install: handlers and the listener
stopping.set_phase("starting")
with stopping.stop_event()._cond:  # the main thread inside a lock the stop takes (Event.wait's)
    os.kill(os.getpid(), signal.SIGINT)
    t = time.monotonic()
    while time.monotonic() - t < 0.5:  # bytecodes: where Python runs a handler
        pass
print("released", flush=True)
while True:  # a start-up that never reaches a safe point: the watchdog ends it
    time.sleep(0.01)
"""


def test_a_signal_while_the_main_thread_holds_the_stop_lock_still_stops():
    """A Python signal handler runs in the main thread wherever it is: one that took the stop
    event's lock while the main thread held it waited on itself for good (a segmenter under
    ``ros2 launch`` SIGKILLed 10 s after a group SIGINT). The listener thread acts instead."""
    import subprocess

    proc = subprocess.Popen([sys.executable, "-c", _LOCK_HELD], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=Path(__file__).resolve().parents[1])
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"deadlocked: still running after 30 s\n{out}\n{err}")
    assert proc.returncode == 0, (out, err)
    assert "released" in out and "stop requested during start-up" in err, (out, err)
