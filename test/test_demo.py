"""``fivesix demo`` end to end: the live graph in its own processes, the live lines, the summary,
the snapshot, and no process left behind (also after Ctrl-C).

Each run is a subprocess on this test run's own ROS domain (graph_util); its end is waited on
with a deadline, never slept for.
"""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest

from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, graph_env

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

LIVE = re.compile(r"^\s*\d+\.\d s\s+\d+\.\d Hz  latency p50 +(\d+|-) ms  A@10cm (\d\.\d{3}|-)", re.M)
# A run of 8 s takes 20-30 s on a loaded 2-core machine; after an install or a code change the demo
# first compiles the numba kernels (up to a minute more): the deadline only catches a hang.
DEADLINE_S = 240.0


def demo_cmd(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("fivesix")
    head = [str(script)] if script.exists() else [sys.executable, "-m", "fivesix_tracking.cli"]
    return [*head, "demo", *args]


def child_pids(out: Path) -> list[int]:
    text = (out / "logs" / "launch.log").read_text()
    return [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", text)]


def assert_all_gone(pids: list[int]) -> None:
    assert len(pids) == 7, pids  # four segmenters, fusion, tracker, the synthetic workcell
    alive = []
    for pid in pids:
        try:
            os.kill(pid, 0)
            alive.append(pid)
        except ProcessLookupError:
            pass
    assert not alive, f"left behind: {alive}"


def test_demo_runs_the_live_graph_and_scores_it(tmp_path):
    out = tmp_path / "demo"
    t0 = time.monotonic()
    proc = NodeProcess(demo_cmd("--seconds", "8", "--out", str(out)), tmp_path, "demo",
                       graph_env(tmp_path / "ros_log"))
    try:
        code = proc.wait(DEADLINE_S)
    finally:
        proc.close()
    took = time.monotonic() - t0
    text = proc.stdout
    assert code == 0, f"exit {code}\nstdout:\n{text}\nstderr:\n{proc.stderr}"
    lines = LIVE.findall(text)
    assert len(lines) >= 5, text  # one a second
    assert any(lat != "-" for lat, _ in lines), text
    assert re.search(r"output rate \d+\.\d\d Hz mean, latency p50 \d+ ms, p99 \d+ ms", text), text
    assert re.search(r"accuracy@10cm \d\.\d{3}, mean error \d+\.\d mm, missed \d\.\d{3}", text), text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "done" and summary["frames"] > 10 and summary["outputs"] > 5, summary
    assert 0 < summary["latency_p50_ms"] < 5000 and summary["accuracy_10cm"] is not None
    # the envelope the robot avoids (issue 14): the tracker's published radii, heard on /fivesix/status
    assert summary["envelope_outputs"] > 0 and summary["envelope_radius_mm_mean"] > 0, summary
    assert re.search(r"envelope mean radius \d+ mm, predicted \d+ mm", text), text
    png = out / "snapshot.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert_all_gone(child_pids(out))
    assert "Traceback" not in proc.stderr, proc.stderr
    print(f"demo --seconds 8: {took:.1f} s wall; {summary}")


def test_demo_stops_cleanly_on_ctrl_c(tmp_path):
    out = tmp_path / "demo"
    proc = NodeProcess(demo_cmd("--seconds", "60", "--no-snapshot", "--no-warm-up", "--out", str(out)), tmp_path,
                       "demo", graph_env(tmp_path / "ros_log"))
    try:
        deadline = time.monotonic() + DEADLINE_S
        while not LIVE.search(proc.stdout):  # a condition with a deadline: the first live line
            assert proc.poll() is None, f"demo exited early:\n{proc.stdout}\n{proc.stderr}"
            assert time.monotonic() < deadline, f"no live line within {DEADLINE_S} s:\n{proc.stdout}"
            time.sleep(0.2)
        proc.proc.send_signal(signal.SIGINT)  # what Ctrl-C in a terminal does
        code = proc.wait(30.0)
    finally:
        proc.close()
    text = proc.stdout
    assert code == 128 + signal.SIGINT, f"exit {code}\n{text}\n{proc.stderr}"
    assert "SIGINT: stopping" in text and "stopped the graph in" in text, text
    assert json.loads((out / "summary.json").read_text())["outcome"] == "interrupted"
    assert_all_gone(child_pids(out))
    assert "Traceback" not in proc.stderr, proc.stderr


def test_demo_params_carry_the_profile(tmp_path):
    """`fivesix demo --profile seed`: the tracker of the written params file runs it; without
    --profile the shipped file's profile (default) stays."""
    import yaml

    from fivesix_tracking.demo import write_params

    path, _ = write_params(tmp_path, 1, 1, 5.0, "seed")
    assert yaml.safe_load(path.read_text())["tracker"]["ros__parameters"]["profile"] == "seed"
    path, _ = write_params(tmp_path, 1, 1, 5.0)  # the shipped file runs the default (DESIGN "Profiles")
    assert yaml.safe_load(path.read_text())["tracker"]["ros__parameters"]["profile"] == "default"
