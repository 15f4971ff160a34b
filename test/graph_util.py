"""Helpers for graph tests: real node processes, and a subscriber in the test process.

* every test run gets its own ROS domain (from the pid, in 1..101) and localhost discovery, so
  parallel runs on one machine do not hear each other;
* node processes start with ``python -m ...`` in a clean environment (``ROS_LOG_DIR`` in tmp,
  ``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` removed so the child sets its own library path), write
  their output to files, and end with SIGINT (SIGKILL only if they hang: then the test fails);
* :class:`Probe` subscribes with an explicit rclpy context and waits on conditions with
  deadlines, never a fixed sleep;
* Fast DDS shared-memory files of dead processes are removed at the start and end of the run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from fivesix_tracking.launcher import clean_stale_shm
from fivesix_tracking.nodes.qos import sensor_qos, reliable_qos, is_sensor_topic
from fivesix_tracking.nodes.runtime import FASTDDS_PROFILE, FASTDDS_PROFILE_ENV, shipped_file

DEADLINE_S = 60.0  # generous: a loaded 2-core machine, first discovery can take seconds
DOMAIN_ID = 1 + os.getpid() % 101


def use_node_shm_profile() -> None:
    """Give this test process the nodes' 64 MB shared-memory Fast DDS profile (ROS_NOTES, "Large
    messages": a probe that publishes or hears images or clouds loses most of them in the default
    segment). Fast DDS reads the profile at the process's first participant, so a module calls
    this when it is collected; a profile the user set (``FASTDDS_DEFAULT_PROFILES_FILE``) wins.
    test_multihost clears it for its own nodes (an inherited profile was its receive-buffer
    errors)."""
    profile = shipped_file(FASTDDS_PROFILE)
    if profile is not None and "FASTDDS_DEFAULT_PROFILES_FILE" not in os.environ:
        os.environ.setdefault(FASTDDS_PROFILE_ENV, str(profile))


# Fixtures every graph test module imports: no stale Fast DDS segments, localhost discovery,
# a writable log folder.
@pytest.fixture(scope="module", autouse=True)
def _shm():
    clean_stale_shm()
    yield
    clean_stale_shm()


@pytest.fixture(autouse=True)
def _ros_env(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))


def graph_env(log_dir: Path, domain_id: int = DOMAIN_ID) -> dict[str, str]:
    """The environment of a node process started by a test."""
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.update({
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_LOG_DIR": str(log_dir),
        "PYTHONUNBUFFERED": "1",
    })
    return env


class NodeProcess:
    """A node (or the launcher) in its own process, its output in ``<dir>/<name>.out|.err``."""

    def __init__(self, cmd: list[str], workdir: Path, name: str, env: dict[str, str] | None = None):
        self.name = name
        self.out_path = workdir / f"{name}.out"
        self.err_path = workdir / f"{name}.err"
        self._out = open(self.out_path, "wb")
        self._err = open(self.err_path, "wb")
        self.proc = subprocess.Popen(
            cmd, env=env if env is not None else graph_env(workdir / "ros_log"),
            stdout=self._out, stderr=self._err, stdin=subprocess.DEVNULL,
        )

    @classmethod
    def module(cls, module: str, ros_args: list[str], workdir: Path, name: str | None = None,
               env: dict[str, str] | None = None) -> "NodeProcess":
        """``python -m <module> --ros-args <ros_args>``."""
        cmd = [sys.executable, "-m", module]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        return cls(cmd, workdir, name or module.rsplit(".", 1)[-1], env)

    @property
    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return self.err_path.read_text(errors="replace")

    @property
    def stdout(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.out_path.read_text(errors="replace")

    def poll(self) -> int | None:
        return self.proc.poll()

    def wait(self, timeout: float = DEADLINE_S) -> int:
        """Wait for the process to end on its own; fails the test (after killing it) on timeout."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"{self.name} did not exit within {timeout} s; stderr:\n{self.stderr}")

    def interrupt(self, timeout: float = DEADLINE_S) -> int:
        """SIGINT, then wait; SIGKILL and fail if it does not end in time."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.wait(timeout)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        clean_stale_shm(min_age_s=0.0)

    def close(self) -> None:
        """End it (SIGINT, escalating) if still running, close the output files."""
        try:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGINT)
                try:
                    self.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.kill()
        finally:
            self._out.close()
            self._err.close()


class Probe:
    """A subscriber node in the test process, on its own context."""

    def __init__(self, domain_id: int = DOMAIN_ID, name: str = "graph_probe"):
        self.ctx = Context()
        # args=[]: not this process's command line (pytest's), which rcl would parse
        rclpy.init(args=[], context=self.ctx, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(name, context=self.ctx)
            self.executor = SingleThreadedExecutor(context=self.ctx)
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.ctx)
            raise
        self.received: dict[str, list[Any]] = defaultdict(list)
        self.subs: dict[str, Any] = {}

    def subscribe(self, topic: str, msg_type: Any, depth: int = 200) -> list[Any]:
        """Keep every message of ``topic`` (best effort for camera topics, else reliable)."""
        qos = sensor_qos(depth) if is_sensor_topic(topic) else reliable_qos(depth)
        store = self.received[topic]
        self.subs[topic] = self.node.create_subscription(msg_type, topic, store.append, qos)
        return store

    def spin_until(self, condition: Callable[[], bool], timeout: float = DEADLINE_S,
                   what: str = "condition", also: Callable[[], None] | None = None) -> None:
        """Spin until ``condition()``; AssertionError naming ``what`` at the deadline."""
        deadline = time.monotonic() + timeout
        while not condition():
            if also is not None:
                also()
            if time.monotonic() > deadline:
                counts = {t: len(v) for t, v in self.received.items()}
                raise AssertionError(f"timed out after {timeout} s waiting for {what}; received {counts}")
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for_publishers(self, topics: list[str] | None = None, timeout: float = DEADLINE_S) -> None:
        """Until every subscription (or those of ``topics``) matched at least one publisher."""
        subs = [self.subs[t] for t in (topics or list(self.subs))]
        self.spin_until(lambda: all(s.get_publisher_count() > 0 for s in subs), timeout,
                        "publishers to match")

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.ctx)

    def __enter__(self) -> "Probe":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def status_values(arrays: list[Any], name_prefix: str) -> list[dict[str, str]]:
    """The key/values of every /diagnostics status whose name starts with ``name_prefix``, in
    arrival order. /diagnostics has a publisher per node: never read "the last message" as if
    it came from the node a test is about."""
    return [{kv.key: kv.value for kv in st.values} for arr in arrays for st in arr.status
            if st.name.startswith(name_prefix)]


def error_lines(text: str) -> list[str]:
    """Non-empty lines of a process's stderr."""
    return [ln for ln in text.splitlines() if ln.strip()]


def stop_all(procs: "dict[str, NodeProcess]") -> dict[str, int]:
    """SIGINT every running process at once (one each: a second SIGINT makes a node exit at
    once), wait for each to end, close them all; their exit codes by name."""
    codes: dict[str, int] = {}
    try:
        for proc in procs.values():
            if proc.poll() is None:
                proc.proc.send_signal(signal.SIGINT)
        for name, proc in procs.items():
            codes[name] = proc.wait()
    finally:
        for proc in procs.values():
            proc.close()
    return codes
