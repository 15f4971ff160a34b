"""``launch/workcell.launch.py`` through the real ROS 2 Jazzy launch framework, as
``ros2 launch fivesix_tracking workcell.launch.py ARG:=VALUE`` runs it (ros2launch.api, an
install prefix with the package's share directory and executables; ros2_launch_util.py).

Each run checks the nodes (every node of the plan in the ROS graph), topics and rates (joints
at the camera rate, by their stamps: the data's rate, not the machine's speed), and a clean
stop: every node process ends with exit code 0 (so within its 2.5 s stop watchdog, no SIGTERM
or SIGKILL from launch) and none of the Fast DDS shared-memory files our processes owned is
left in /dev/shm. A SIGINT is sent to the launch process alone (as a supervisor does; a
terminal's Ctrl-C reaches the whole process group, a case of its own below), and a SIGTERM too.

Skipped when the framework is not beside the repository (../shared/vendor/ros2_launch).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ros2_launch_util import SKIP, launch_env, make_prefix, ros2_launch_cmd

pytestmark = [SKIP, pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")]

from fivesix_tracking.launcher import NODES, cameras_of  # noqa: E402
from fivesix_tracking.nodes.stopping import own_shm_files  # noqa: E402
from graph_util import _ros_env, _shm  # noqa: E402,F401  (autouse fixtures)
from graph_util import DOMAIN_ID, Probe, graph_env  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "config" / "workcell.yaml"
FRAMES = 12
#: cold numba caches on a loaded 2-core machine: seven processes compiling at once
START_DEADLINE_S = 400.0
STOP_DEADLINE_S = 30.0  # the nodes stop in 2.5 s; launch itself and the loaded machine, the rest


@pytest.fixture(scope="module")
def prefix(tmp_path_factory) -> Path:
    return make_prefix(tmp_path_factory.mktemp("install") / "fivesix_tracking")


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory) -> Path:
    """A ``fivesix synth`` output directory (bag/, workcell.yaml, body.yaml), 12 frames at 5 Hz;
    realism clean: these tests are of the launch path (the bag's first frames tracked: the
    thesis level's drops and rate halving can take a camera's first frames by design)."""
    out = tmp_path_factory.mktemp("synth") / "s1_a5"
    proc = subprocess.run([sys.executable, "-m", "fivesix_tracking.cli", "synth", "--subject", "1", "--action", "5",
                           "--frames", str(FRAMES), "--no-points", "--realism", "clean", "--out", str(out)],
                          capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    return out


class Launch:
    """``ros2 launch fivesix_tracking workcell.launch.py ARGS`` in its own process group; its
    output (launch's own lines and every node's, prefixed) in ``<dir>/launch.log``."""

    def __init__(self, prefix: Path, workdir: Path, *args: str):
        self.log_path = workdir / "launch.log"
        self._log = open(self.log_path, "wb")
        env = launch_env(graph_env(workdir / "ros_log"), prefix)
        self.proc = subprocess.Popen(ros2_launch_cmd(*args), env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.owned: dict[int, set[Path]] = {}

    @property
    def text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def pids(self) -> dict[str, int]:
        """Node executable instance (``segmenter_node-2``) -> pid, from launch's lines."""
        return {m[0]: int(m[1]) for m in re.findall(r"\[INFO\] \[(\S+)\]: process started with pid \[(\d+)\]", self.text)}

    def note_shm(self) -> None:
        """Remember which Fast DDS files each node process owns now."""
        for pid in self.pids().values():
            self.owned.setdefault(pid, set()).update(own_shm_files(pid))

    def alive(self) -> None:
        if self.proc.poll() is not None:
            pytest.fail(f"ros2 launch exited with {self.proc.returncode}:\n{self.text[-6000:]}")

    def wait(self, timeout: float = STOP_DEADLINE_S) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"ros2 launch did not end within {timeout} s:\n{self.text[-6000:]}")

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGINT)
                try:
                    self.proc.wait(timeout=STOP_DEADLINE_S)
                except subprocess.TimeoutExpired:
                    self.kill()
        finally:
            self._log.close()


def expected_nodes(source: str, params: Path = PARAMS) -> set[str]:
    names = set()
    for spec in NODES:
        if spec.source not in (None, source):
            continue
        names |= {f"{spec.name}_{c}" for c in cameras_of(params)} if spec.per_camera else {spec.name}
    return names


def _stale(files: set[Path]) -> list[str]:
    """Those of ``files`` still in /dev/shm that nobody owns now: a segment or port whose lock
    file is not held (a port number is shared: another live process of this domain or machine
    may own it again, and that is not ours to have left)."""
    import fcntl

    out = []
    for lock in sorted(p for p in files if p.name.endswith("_el")):
        base = lock.with_name(lock.name[:-3])
        try:
            fd = os.open(lock, os.O_RDONLY)
        except FileNotFoundError:
            out += [str(p) for p in (base, base.with_name(f"sem.{base.name}_mutex")) if p.exists()]
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # held: a live owner
        else:
            out += [str(p) for p in (base, lock) if p.exists()]
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)
    return out


def assert_no_shm_left(run: Launch) -> None:
    """No segment of our processes left (the 64 MB ``fastrtps_<id>`` files and their locks).
    Port files (``fastrtps_port<N>``, about 50 KB) are shared by every participant on the
    port and Fast DDS itself can leave one behind without its lock after a clean exit while
    another participant maps it (launcher.clean_stale_shm removes those): not checked."""
    files = {p for fs in run.owned.values() for p in fs if not p.name.startswith(("fastrtps_port", "sem.fastrtps_port"))}
    left = _stale(files)
    assert not left, f"Fast DDS segments of our processes left in /dev/shm: {left}"


def assert_clean_stop(run: Launch, code: int, n_nodes: int) -> None:
    """launch exited 0, every node process 'finished cleanly', nothing escalated, no file of
    ours left in /dev/shm."""
    text = run.text
    assert code == 0, text[-6000:]
    assert len(run.pids()) == n_nodes, run.pids()
    finished = re.findall(r"process has finished cleanly \[pid (\d+)\]", text)
    died = re.findall(r"process has died \[pid \d+, exit code -?\d+.*", text)
    assert not died, died
    assert sorted(map(int, finished)) == sorted(run.pids().values()), text[-6000:]
    for bad in ("escalating to", "Traceback", "took more than", "DeprecationWarning", "deprecated"):
        assert bad not in text, f"{bad!r} in the launch output:\n{text[-6000:]}"
    assert_no_shm_left(run)


def stamps_s(msgs_: list) -> np.ndarray:
    return np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs_])


def assert_one_output_a_frame(t: np.ndarray, period: float = 0.2) -> None:
    """One message a camera frame (5 Hz), by the data's stamps: never two closer than half a
    frame period (stamps carry tens of ms of jitter; a loaded machine drops late frames, so
    the gaps are not a fixed multiple and nothing here is about the machine's speed)."""
    gaps = np.diff(np.sort(t))
    assert len(gaps) and np.all(gaps > 0.5 * period), gaps


def wait_for_graph(probe: Probe, run: Launch, names: set[str], joints: list, n_joints: int) -> None:
    def up() -> bool:
        run.note_shm()
        return names <= set(probe.node.get_node_names()) and len(joints) >= n_joints

    probe.spin_until(up, timeout=START_DEADLINE_S, what=f"the nodes {sorted(names)} and {n_joints} joint arrays",
                     also=run.alive)
    run.note_shm()


def test_bad_source_is_one_clear_error(prefix, tmp_path):
    run = Launch(prefix, tmp_path, "source:=synth")
    try:
        code = run.wait()
    finally:
        run.close()
    assert code == 1
    assert ("Argument \"source\" provided value \"synth\" is not valid. Valid options are: "
            "['synthetic', 'bag', 'live']") in run.text
    assert not run.pids() and "Traceback" not in run.text


def test_bag_source_without_bag_is_one_clear_error(prefix, tmp_path):
    run = Launch(prefix, tmp_path, "source:=bag")
    try:
        code = run.wait()
    finally:
        run.close()
    assert code == 1 and not run.pids()
    assert "workcell.launch.py: the bag source needs a bag directory" in run.text


def test_synthetic_graph_runs_and_stops_on_sigint_to_launch_alone(prefix, tmp_path):
    from geometry_msgs.msg import PoseArray
    from sensor_msgs.msg import Image, PointCloud2

    names = expected_nodes("synthetic")
    with Probe(DOMAIN_ID) as probe:
        joints = probe.subscribe("/fivesix/joints", PoseArray)
        depth = probe.subscribe("/kinect2_1/sd/image_depth_rect", Image)
        fused = probe.subscribe("/fivesix/person/points", PointCloud2)
        run = Launch(prefix, tmp_path, "source:=synthetic")
        try:
            wait_for_graph(probe, run, names, joints, 6)
            assert depth and fused
            run.proc.send_signal(signal.SIGINT)  # the launch process only
            code = run.wait()
        finally:
            run.close()
    assert_clean_stop(run, code, len(names))
    assert "user interrupted with ctrl-c (SIGINT)" in run.text
    assert_one_output_a_frame(stamps_s(depth))
    assert_one_output_a_frame(stamps_s(joints))


def _bag_run(prefix, tmp_path, args, synth_dir, start_within: float | None = 0.5):
    from geometry_msgs.msg import PoseArray
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    import json

    names = expected_nodes("bag", synth_dir / "workcell.yaml")
    with Probe(DOMAIN_ID) as probe:
        joints = probe.subscribe("/fivesix/joints", PoseArray)
        status = probe.subscribe("/fivesix/status", String)
        clock = probe.subscribe("/clock", Clock)
        run = Launch(prefix, tmp_path, "source:=bag", *args)
        try:
            probe.spin_until(lambda: run.note_shm() or run.proc.poll() is not None or
                             names <= set(probe.node.get_node_names()),
                             timeout=START_DEADLINE_S, what=f"the nodes {sorted(names)}")
            # the graph ends with the bag, on its own
            probe.spin_until(lambda: run.note_shm() or run.proc.poll() is not None, timeout=START_DEADLINE_S,
                             what="the graph to end with the bag")
            code = run.wait()
            probe.spin_until(lambda: True, timeout=1)
        finally:
            run.close()
    assert_clean_stop(run, code, len(names))
    text = run.text
    assert "player finished; stopping the graph" in text, text[-4000:]
    assert clock, "no /clock from the player"
    t = stamps_s(joints)
    t0 = min(c.clock.sec + c.clock.nanosec * 1e-9 for c in clock)  # the bag's first message
    # the player waited for every segmenter: the bag's first frames are tracked, not lost to
    # discovery (a loaded machine may drop a late frame, never shift one)
    last = [m.data for m in status if '"heartbeat": true' not in m.data][-2:]  # what the tracker said last
    if start_within is None:  # only that the bag is tracked, from wherever discovery let it start
        assert len(t) >= FRAMES // 3, (t - t0, last, text[-4000:])
    else:
        assert len(t) >= FRAMES // 2 and t.min() - t0 < start_within, (t - t0, last, text[-4000:])
    assert_one_output_a_frame(t)
    # on the bag's clock: the latency is the graph's, not months (the bag's stamps against
    # today's wall clock, clamped to max_latency, made the envelope metres wide)
    # (the envelope's size follows the latency, which on a loaded machine reaches the 2 s
    # clamp by itself: not checked here)
    st = [json.loads(m.data) for m in status]
    lat = [s["latency_ms"] for s in st if s.get("latency_ms") is not None]
    assert lat and max(lat) < 60_000.0, lat  # against the wall clock a bag's stamps are months old
    return text


def test_bag_source_with_a_synth_directory(prefix, tmp_path, synth_dir):
    text = _bag_run(prefix, tmp_path, [f"bag:={synth_dir}"], synth_dir)
    assert f"params file {synth_dir / 'workcell.yaml'}" in text  # the rig that rendered it
    assert "body_config" not in re.sub(r"--params-file \S+", "", text) or "error" not in text


def test_bag_source_with_the_rosbag2_directory_as_the_readme_says(prefix, tmp_path, synth_dir):
    _bag_run(prefix, tmp_path, [f"bag:={synth_dir / 'bag'}", f"params_file:={synth_dir / 'workcell.yaml'}"],
             synth_dir)


@pytest.fixture(scope="module")
def compressed_dir(tmp_path_factory) -> Path:
    """The same sequence as ``synth_dir`` in image_transport's compressed layout (issue 16)."""
    out = tmp_path_factory.mktemp("synth_compressed") / "s1_a5"
    proc = subprocess.run([sys.executable, "-m", "fivesix_tracking.cli", "synth", "--subject", "1", "--action", "5",
                           "--frames", str(FRAMES), "--no-points", "--compressed", "--out", str(out)],
                          capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    return out


def test_bag_source_with_a_compressed_bag(prefix, tmp_path, compressed_dir):
    """A bag recorded through image_transport (compressedDepth + compressed): the plan reads the
    layout from the bag's topics and every segmenter decodes it; the graph tracks it. How soon
    the first frame is tracked is the raw bag tests' subject (the player waits for every node's
    subscriptions, but fusion's publisher can still be seconds from matching the tracker's on a
    loaded machine: one run here tracked from 1.05 s on): not checked here."""
    text = _bag_run(prefix, tmp_path, [f"bag:={compressed_dir}"], compressed_dir, start_within=None)
    for k in (1, 2, 3, 4):
        assert f"/kinect2_{k}/sd/image_depth_rect/compressedDepth" in text, text[-4000:]  # the segmenters' start lines
    assert "dropped a message" not in text or "no camera_info yet" in text


def test_bad_transport_is_one_clear_error(prefix, tmp_path):
    run = Launch(prefix, tmp_path, "transport:=jpeg")
    try:
        code = run.wait()
    finally:
        run.close()
    assert code == 1 and not run.pids()
    assert ("Argument \"transport\" provided value \"jpeg\" is not valid. Valid options are: "
            "['auto', 'raw', 'compressed']") in run.text


def test_live_source_starts_the_algorithm_nodes_only(prefix, tmp_path):
    from sensor_msgs.msg import Image

    names = expected_nodes("live")
    with Probe(DOMAIN_ID) as probe:
        pub = probe.node.create_publisher(Image, "/kinect2_1/sd/image_depth_rect", 1)
        run = Launch(prefix, tmp_path, "source:=live")
        try:
            def up() -> bool:
                run.note_shm()
                return names <= set(probe.node.get_node_names()) and pub.get_subscription_count() >= 1

            probe.spin_until(up, timeout=START_DEADLINE_S, what=f"the nodes {sorted(names)} listening", also=run.alive)
            # what launch started (the ROS graph may still list a node of the previous test for a
            # while: a participant's name outlives its process until discovery forgets it)
            started = [ln for ln in run.text.splitlines() if "process started with pid" in ln]
            assert not [ln for ln in started if "synthetic_workcell_node-" in ln or "player_node-" in ln], started
            # the kernels are warm before a node subscribes
            probe.spin_until(lambda: run.text.count("kernels ready") >= 5, timeout=START_DEADLINE_S,
                             what="every warm-up", also=run.alive)
            run.note_shm()
            run.proc.send_signal(signal.SIGINT)
            code = run.wait()
        finally:
            run.close()
    assert_clean_stop(run, code, len(names))


# ------------------------------------------------------------------------------ a node that dies
def _pid_of_node(run: Launch, node: str) -> int | None:
    """The pid of the process launch runs node ``node`` in (``__node:=<node>`` on its command line)."""
    for pid in run.pids().values():
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"__node:={node}".encode() in argv:
            return pid
    return None


def test_a_killed_segmenter_is_respawned_and_rejoins(prefix, tmp_path):
    """launch_ros respawns a SIGKILLed segmenter (``respawn``, ``respawn_delay``; the policy of
    fivesix_tracking.supervision): launch names it and says it restarts it, fusion's sets lack
    the camera meanwhile, the camera rejoins, the graph goes on; the dead process's Fast DDS
    segments are removed; a SIGINT then stops everything cleanly."""
    import json

    from geometry_msgs.msg import PoseArray
    from std_msgs.msg import String

    names = expected_nodes("synthetic")
    cams = cameras_of(PARAMS)

    def sets() -> list[dict]:
        return [d for d in (json.loads(m.data) for m in status) if d.get("node") == "fusion" and d.get("event") == "set"]

    with Probe(DOMAIN_ID) as probe:
        joints = probe.subscribe("/fivesix/joints", PoseArray)
        status = probe.subscribe("/fivesix/status", String, depth=2000)
        run = Launch(prefix, tmp_path, "source:=synthetic")
        try:
            wait_for_graph(probe, run, names, joints, 3)
            probe.spin_until(lambda: any(s["cameras"] == cams for s in sets()), timeout=START_DEADLINE_S,
                             what="a set of every camera", also=run.alive)
            victim = _pid_of_node(run, "segmenter_kinect2_2")
            assert victim is not None, run.pids()
            run.note_shm()
            n = len(sets())
            os.kill(victim, signal.SIGKILL)
            probe.spin_until(lambda: "segmenter_kinect2_2 was killed by SIGKILL; restarting it in" in run.text,
                             timeout=60, what="launch to say it restarts the segmenter", also=run.alive)
            probe.spin_until(lambda: _pid_of_node(run, "segmenter_kinect2_2") not in (None, victim), timeout=60,
                             what="the segmenter respawned", also=run.alive)
            probe.spin_until(lambda: any("kinect2_2" in s["missing_cameras"] for s in sets()[n:]), timeout=60,
                             what="sets without kinect2_2", also=run.alive)
            k = next(i for i, s in enumerate(sets()) if i >= n and "kinect2_2" in s["missing_cameras"])
            probe.spin_until(lambda: run.note_shm() or any(s["cameras"] == cams for s in sets()[k:]),
                             timeout=START_DEADLINE_S, what="kinect2_2 back in the fused sets", also=run.alive)
            n_joints = len(joints)
            probe.spin_until(lambda: len(joints) > n_joints, timeout=60, what="joints after the rejoin",
                             also=run.alive)
            for pid in run.pids().values():  # DEBUG
                print(pid, [ln for ln in Path(f"/proc/{pid}/status").read_text().splitlines() if ln.startswith("Sig")])
            run.note_shm()
            run.proc.send_signal(signal.SIGINT)
            code = run.wait()
        finally:
            run.close()
    text = run.text
    assert code == 0, text[-6000:]
    died = re.findall(r"process has died \[pid (\d+), exit code (-?\d+)", text)
    assert died == [(str(victim), "-9")], died  # only the victim, and only once
    for bad in ("escalating to", "Traceback", "stopping the graph"):
        assert bad not in text, f"{bad!r} in the launch output:\n{text[-6000:]}"
    assert_no_shm_left(run)


# ------------------------------------------------------------------------------ stops
def _handles_stop(pid: int) -> bool:
    """Whether ``pid`` has handlers for SIGINT and SIGTERM (/proc/<pid>/status SigCgt). Before
    that, in the first few hundred ms of the interpreter (before ``fivesix_tracking.nodes`` is
    imported), a SIGINT is Python's KeyboardInterrupt: the limit of what a node can handle."""
    try:
        line = next(ln for ln in Path(f"/proc/{pid}/status").read_text().splitlines() if ln.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return False
    caught = int(line.split()[1], 16)
    return bool(caught & 1 << (signal.SIGINT - 1) and caught & 1 << (signal.SIGTERM - 1))


def _stop_case(prefix, tmp_path, when: str, how: str):
    """Start the synthetic graph, signal at ``when`` (``imports``: as soon as every process was
    started; ``warm-up``: every process has its DDS participant, some still warming up;
    ``running``: joints flow) with ``how`` (``sigint-launch``, ``sigterm-launch``,
    ``sigint-group``: a terminal's Ctrl-C)."""
    from geometry_msgs.msg import PoseArray

    names = expected_nodes("synthetic")
    with Probe(DOMAIN_ID) as probe:
        joints = probe.subscribe("/fivesix/joints", PoseArray)
        run = Launch(prefix, tmp_path, "source:=synthetic")
        try:
            if when == "imports":  # every node has its stop handlers (fivesix_tracking.nodes), most still import
                probe.spin_until(lambda: len(run.pids()) == len(names) and all(
                    _handles_stop(p) for p in run.pids().values()), timeout=START_DEADLINE_S,
                    what="every process handling SIGINT/SIGTERM", also=run.alive)
            elif when == "warm-up":
                def participants() -> bool:
                    run.note_shm()
                    return len(run.pids()) == len(names) and all(run.owned.get(p) for p in run.pids().values())

                probe.spin_until(participants, timeout=START_DEADLINE_S, what="every node's participant",
                                 also=run.alive)
            else:
                wait_for_graph(probe, run, names, joints, 2)
            run.note_shm()
            if how == "sigint-group":
                os.killpg(run.proc.pid, signal.SIGINT)
            else:
                run.proc.send_signal(signal.SIGINT if how == "sigint-launch" else signal.SIGTERM)
            code = run.wait()
        finally:
            run.close()
    return run, code, len(names)


@pytest.mark.parametrize("when", ["imports", "warm-up", "running"])
@pytest.mark.parametrize("how", ["sigint-launch", "sigint-group"])
def test_stop_at_any_moment(prefix, tmp_path, when, how):
    run, code, n = _stop_case(prefix, tmp_path, when, how)
    assert_clean_stop(run, code, n)


@pytest.mark.parametrize("when", ["warm-up", "running"])
def test_sigterm_to_launch_stops_every_node(prefix, tmp_path, when):
    """launch answers SIGTERM by cancelling its run (its code is 1, and it says processes may
    be orphaned): each node's parent-death signal (PR_SET_PDEATHSIG) then stops it cleanly."""
    run, code, n = _stop_case(prefix, tmp_path, when, "sigterm-launch")
    pids = list(run.pids().values())
    deadline = time.monotonic() + STOP_DEADLINE_S
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in pids):
        time.sleep(0.1)
    alive = [p for p in pids if Path(f"/proc/{p}").exists()]
    assert not alive, f"nodes still running after launch's SIGTERM: {alive}"
    assert_no_shm_left(run)
