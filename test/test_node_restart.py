"""A node of the graph that dies (issue 15): the launcher names it and says what it does.

* the policy (fivesix_tracking.supervision, ROS-free): a segmenter, fusion or the tracker is
  restarted after a doubling backoff, at most 5 times in 60 s; a segmenter out of restarts is
  left down (the graph goes on), fusion or the tracker out of restarts stop the graph; a source
  is never restarted (exit 0: the normal end);
* the graph: ``fivesix launch --synthetic``, one segmenter SIGKILLed: the launcher logs it and
  restarts it, fusion's sets go on without that camera (named missing, in the tracker's status
  too) while it is down, the camera rejoins the fused sets, the tracker keeps publishing, and a SIGINT ends everything with
  exit code 0.
"""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import time

import pytest
from std_msgs.msg import String

from fivesix_tracking.supervision import POLICY, RestartPolicy, Supervisor, exit_text, node_role
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import DOMAIN_ID, NodeProcess, Probe, graph_env

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

CAMERAS = [f"kinect2_{k}" for k in (1, 2, 3, 4)]
VICTIM = "segmenter_kinect2_2"
START_DEADLINE = 240.0  # seven processes loading numba caches on a loaded 2-core machine
DEADLINE = 90.0


# ------------------------------------------------------------------------------ the policy
def test_backoff_doubles_up_to_its_cap():
    p = RestartPolicy(max_restarts=9, first_delay_s=1.0, max_delay_s=8.0)
    assert [p.delay(k) for k in range(6)] == [1.0, 2.0, 4.0, 8.0, 8.0, 8.0]


def test_a_segmenter_is_restarted_then_left_down():
    s = Supervisor(RestartPolicy(max_restarts=3, window_s=60.0))
    ds = [s.on_exit(VICTIM, "segmenter", -9, t) for t in (0.0, 2.0, 5.0)]
    assert [d.action for d in ds] == ["restart"] * 3 and [d.delay_s for d in ds] == [1.0, 2.0, 4.0]
    assert ds[0].text.startswith(f"{VICTIM} was killed by SIGKILL; restarting it in 1 s (restart 1 of at most 3")
    assert "without that camera" in ds[0].text
    d = s.on_exit(VICTIM, "segmenter", 1, 12.0)
    assert d.action == "give_up" and "not restarted again, the graph goes on without it" in d.text
    assert s.restarts == {VICTIM: 3}
    # another camera has its own budget; once the window has passed, restarts are allowed again
    assert s.on_exit("segmenter_kinect2_1", "segmenter", 1, 13.0).action == "restart"
    assert s.on_exit(VICTIM, "segmenter", 1, 200.0).action == "restart"


@pytest.mark.parametrize("spec", ["fusion", "tracker"])
def test_fusion_and_the_tracker_restart_and_stop_the_graph_in_a_crash_loop(spec):
    s = Supervisor(RestartPolicy(max_restarts=2))
    first = s.on_exit(spec, spec, 1, 0.0)
    assert first.action == "restart"
    assert ("input_lost" if spec == "fusion" else "no /fivesix/status") in first.text
    assert s.on_exit(spec, spec, 1, 3.0).action == "restart"
    d = s.on_exit(spec, spec, 1, 8.0)
    assert d.action == "stop" and d.failed and "stopping the graph" in d.text


def test_a_start_up_error_is_not_restarted():
    from fivesix_tracking.nodes.runtime import EXIT_START_ERROR
    from fivesix_tracking.supervision import STARTUP_ERROR

    assert STARTUP_ERROR == EXIT_START_ERROR
    d = Supervisor().on_exit(VICTIM, "segmenter", 2, 0.0)
    assert d.action == "stop" and d.failed and "a start-up error, which a restart would repeat" in d.text


def test_a_source_is_not_restarted():
    s = Supervisor()
    d = s.on_exit("player", "player", 0, 0.0)
    assert d.action == "stop" and not d.failed and d.text == "player finished; stopping the graph"
    d = s.on_exit("synthetic_workcell", "synthetic_workcell", 2, 0.0)
    assert d.action == "stop" and d.failed and "a source is not restarted" in d.text
    assert node_role("something_new") == "essential" and exit_text(-15) == "was killed by SIGTERM"


# ------------------------------------------------------------------------------ the graph
def sets(store: list) -> list[dict]:
    return [d for d in (json.loads(m.data) for m in store) if d.get("node") == "fusion" and d.get("event") == "set"]


def tracker_statuses(store: list) -> list[dict]:
    return [d for d in (json.loads(m.data) for m in store) if d.get("node") == "tracker"]


def started_pid(err: str, name: str) -> int | None:
    pids = re.findall(rf"\[launch\] (?:started|restarted) {name} \(pid (\d+)", err)
    return int(pids[-1]) if pids else None


def test_a_killed_segmenter_is_restarted_and_rejoins(tmp_path):
    cmd = [sys.executable, "-m", "fivesix_tracking.cli", "launch", "--synthetic", "--domain", str(DOMAIN_ID)]
    env = graph_env(tmp_path / "ros_log")
    del env["ROS_DOMAIN_ID"]  # the launcher sets it from --domain
    with Probe() as probe:
        status = probe.subscribe("/fivesix/status", String, depth=2000)
        launcher = NodeProcess(cmd, tmp_path, "launch", env)

        def running() -> None:
            if launcher.poll() is not None:
                pytest.fail(f"the launcher exited with {launcher.poll()}:\n{launcher.stderr[-4000:]}")

        try:
            probe.spin_until(lambda: sum(s["cameras"] == CAMERAS for s in sets(status)) >= 3,
                             START_DEADLINE, "fused sets of all four cameras", also=running)
            pid = started_pid(launcher.stderr, VICTIM)
            assert pid is not None, launcher.stderr
            n_sets, n_tracker = len(sets(status)), len(tracker_statuses(status))
            os.kill(pid, signal.SIGKILL)
            t_kill = time.monotonic()
            probe.spin_until(lambda: f"{VICTIM} was killed by SIGKILL; restarting it in" in launcher.stderr,
                             DEADLINE, "the launcher to say it restarts the segmenter", also=running)
            probe.spin_until(lambda: (started_pid(launcher.stderr, VICTIM) or pid) != pid, DEADLINE,
                             "the segmenter restarted", also=running)
            # degraded while it is down: sets without that camera, naming it missing
            probe.spin_until(lambda: any("kinect2_2" in s["missing_cameras"] for s in sets(status)[n_sets:]),
                             DEADLINE, "sets without kinect2_2", also=running)
            k = next(i for i, s in enumerate(sets(status)) if i >= n_sets and "kinect2_2" in s["missing_cameras"])
            # ... which the tracker's status says too
            probe.spin_until(lambda: any("kinect2_2" in s.get("missing_cameras", [])
                                         for s in tracker_statuses(status)[n_tracker:]),
                             DEADLINE, "the tracker's status naming kinect2_2 missing", also=running)
            # ... and it rejoins
            probe.spin_until(lambda: any(s["cameras"] == CAMERAS for s in sets(status)[k:]), DEADLINE,
                             "kinect2_2 back in the fused sets", also=running)
            t_back = time.monotonic()
            assert len(tracker_statuses(status)) > n_tracker  # the tracker kept publishing
            assert launcher.poll() is None
            code = launcher.interrupt()
        finally:
            launcher.close()
    err = launcher.stderr
    print(json.dumps({"rejoined_after_s": round(t_back - t_kill, 2)}))  # under load: not asserted
    print("\n".join(ln for ln in err.splitlines() if ln.startswith("[launch]") and VICTIM in ln))
    assert code == 0, err[-4000:]  # every node's last run ended with 0
    assert "Traceback" not in err
    line = next(ln for ln in err.splitlines() if f"{VICTIM} was killed by SIGKILL" in ln)
    assert f"restart 1 of at most {POLICY.max_restarts}" in line and "without that camera" in line, line
    assert not re.search(r"\[launch\] (fusion|tracker|synthetic_workcell|segmenter_kinect2_[134]) "
                         r"(was killed|exited)", err), err[-4000:]
