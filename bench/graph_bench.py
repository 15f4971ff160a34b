"""The live node graph end to end: four cameras at 30 Hz from a pre-rendered bag. Prints JSON.

    .venv/bin/python bench/graph_bench.py [--seconds 20] [--rate 1.0] [--warmup 3] [--json]
                                          [--subject 1 --action 2] [--slop 0.03 --timeout 0.033]
                                          [--profile seed|default|both|shipped] [--single-process]
                                          [--player-max-lag S]

``--profile both`` (the default) runs the graph twice, the tracker's ``seed`` then ``default``
profile, and prints ``{"profiles": {"seed": {...}, "default": {...}}}``; one profile prints its
run's object. ``--single-process`` launches with ``fivesix launch --single-process`` (the whole
graph's CPU is then the launcher's: ``graph_cpu_cores``, per node only the nodes' own counters).
``end_to_end`` gives the player's own lag apart from the graph's: ``player_lag_ms`` is how late
the probed camera's depth images arrive against their schedule (a starved player falls behind
and every later stage inherits it), ``graph_latency_ms`` the joints' receipt minus the receipt
of the depth image of the same frame (the graph's own latency); ``latency_ms`` is both.
Per stage, ``core_cpu_ms`` is the node's core call's own CPU (``/diagnostics``:
``segment_cpu_ms_mean``, ``fuse_cpu_ms_mean``, ``step_cpu_ms_mean``, thread time) and
``node_over_core`` the node's CPU per output over it (the process's fixed costs, DDS threads and
the executor, included: at a starved rate they weigh more per output).

A 30 Hz sequence is rendered once without points (the segmenters' default, ``use_points``
false, reads depth + colour only) and cached under ``.cache/bench/`` (``fivesix synth --fps 30
--no-points``: 25 s of s1_a2 is 750 frames, 1.9 GB, about 3 min to render), so the renderer's
cost is not counted. The graph is started with our launcher (``fivesix launch --bag SEQ
--params-file F``: player, four segmenters, fusion, tracker, one process each) on a params file
made by :func:`fivesix_tracking.graph_measure.bag_params_file`: ``config/workcell.yaml`` with
the sequence's camera table and ``body.yaml``, the 30 Hz synchroniser bound
(``segmenter.inter_message_lower_bound`` 0.015 s), fusion ``slop`` / ``timeout`` (default 0.03 /
0.033 s: the same tick's stamps spread over 25-40 ms across the four cameras, clock offsets
+-30 ms; with the 0.016 / 0 the shipped file suggests for 30 Hz, most sets hold two cameras),
and a player that plays only the camera topics, once they are subscribed, and publishes
``/clock``.

A probe in this process hears, raw (never deserialised) and best effort (a probe that falls
behind loses samples instead of holding up the graph's reliable writers): ``/clock`` (20 Hz),
kinect2_1's depth images and person cloud (all four with ``--probe-all``), the fused cloud, the
joints, ``/diagnostics`` and ``/fivesix/status``. The measured window is ``--seconds`` of wall
time after ``--warmup`` s of playback (the first frames load numba kernels); in bag time
``[start + warmup * rate, start + (warmup + seconds) * rate)``. Per stage:

* ``rate_hz`` and ``outputs``: the node's own output counter over the window (``/diagnostics``:
  ``frames_segmented``, ``sets_published``, ``frames``), ``inputs`` what the stage was given
  (the bag's depth frames of that camera, the bag's frames for fusion), ``dropped`` the rest with
  the node's reasons (``skipped_busy``: its worker was still busy, the newest item replaced the
  waiting one; fusion's ``dropped_late`` / ``dropped_incomplete``; ``unaccounted``: lost before
  the node counted it: best-effort transport, or a depth image the synchroniser never paired);
* ``latency_ms`` p50 / p99: probe receipt minus the wall time the output's stamp stands for,
  ``wall0 + (stamp - bag start) / rate``, ``wall0`` being the player's start (from ``/clock``:
  tick k goes out at ``wall0 + k / 20`` carrying ``start + k * rate / 20``); it includes the
  bag's own capture-to-delivery delay (``player.bag_stamp_to_log_ms``, 4-30 ms by the timing
  model) and, for the player, ``due_to_receipt_ms`` is how late the images come against their
  schedule;
* ``cpu_cores``: utime + stime of the node's process (``/proc/<pid>/stat``, with children)
  over the window / its wall length (1.0 = one core all the time); ``cpu_ms_per_output`` that
  per output, and ``cores_needed_at_input_rate`` what it would take to output every input at
  this cost (summed: ``graph_cores_needed_at_input_rate``; the machine has 2). Per output, a
  node's cost includes receiving the inputs it then skipped, so it is an upper bound.

``bottleneck`` names the first stage in graph order (player, the slowest segmenter, fusion,
tracker) whose rate is below 28/30 of the input rate (28 Hz at rate 1), its deficit in Hz and
what its counters say; ``null`` when the graph keeps up. The machine is shared: ``machine``
gives the load average and the share of both cores busy over the window (all processes).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fivesix_tracking import graph_measure as gm  # noqa: E402

FPS = 30.0
CAMERAS = ["kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"]
NS = 1_000_000_000
KEEP_UP = 28.0 / 30.0  # a stage below this share of the input rate does not keep up
TAIL_S = 2.0  # bag seconds rendered after the window (the last sets drain, diagnostics arrive)
STARTED = re.compile(r"\[launch\] started (\S+) \(pid (\d+)\)")


def _die_with_parent() -> None:  # pragma: no cover - in the child between fork and exec
    """SIGTERM to the launcher if this process dies (it then stops the graph)."""
    import ctypes

    try:
        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def log(text: str, quiet: bool) -> None:
    if not quiet:
        print(f"[graph_bench] {text}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ the bag
def ensure_bag(subject: int, action: int, bag_s: float, cache: Path, quiet: bool) -> Path:
    """A cached 30 Hz sequence directory with at least ``bag_s`` seconds, rendered if needed."""
    from fivesix_tracking.synth.dataset import sequence

    need = int(math.ceil(bag_s * FPS))
    total = sequence(subject, action, fps=FPS).n_frames
    if need > total:
        raise SystemExit(f"graph_bench: s{subject}_a{action} lasts {total / FPS:.1f} s at 30 Hz, {bag_s:.1f} s "
                         "needed: fewer --seconds or --warmup, or a longer sequence (e.g. --subject 1 --action 2)")
    for d in sorted(cache.glob(f"graph_s{subject}_a{action}_30hz_*f")):
        if (d / "bag" / "metadata.yaml").is_file() and (d / "groundtruth.csv").is_file() and \
                int(d.name.rsplit("_", 1)[1][:-1]) >= need:
            return d
    frames = min(total, int(math.ceil(need / 150.0)) * 150)  # in 5 s steps, so a cache serves many runs
    out = cache / f"graph_s{subject}_a{action}_30hz_{frames}f"
    log(f"rendering {frames} frames of s{subject}_a{action} at 30 Hz (no points) into {out} (once)", quiet)
    cmd = [sys.executable, "-m", "fivesix_tracking.cli", "synth", "--subject", str(subject), "--action", str(action),
           "--fps", "30", "--no-points", "--frames", str(frames), "--out", str(out)]
    if subprocess.run(cmd, stdout=subprocess.DEVNULL if quiet else None).returncode != 0:
        raise SystemExit("graph_bench: rendering failed")
    return out


def bag_index(bag: Path) -> dict:
    """Per camera the depth images' (stamp, log time); the bag start; the frames' stamps."""
    from fivesix_tracking.bag.reader import SynthBagReader
    from fivesix_tracking.synth.output import read_groundtruth

    depth: dict[str, dict[int, int]] = {}
    with SynthBagReader(bag / "bag") as r:
        start = r.start_ns
        topics = [f"/{c}/sd/image_depth_rect" for c in CAMERAS]
        for rec in r.raw_messages(topics):
            depth.setdefault(rec.topic.split("/")[1], {})[gm.cdr_stamp_ns(rec.data)] = rec.log_ns
    t, _, _ = read_groundtruth(bag / "groundtruth.csv")
    return {"start_ns": start, "depth": depth, "frames_ns": np.round(t * 1e9).astype(np.int64)}


# ------------------------------------------------------------------------------ the probe
class Probe:
    """Raw subscriptions to every stage's output, /diagnostics and /fivesix/status."""

    def __init__(self, domain: int, all_cameras: bool = False) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Image, PointCloud2
        from std_msgs.msg import String

        from fivesix_tracking.nodes.qos import reliable_qos, sensor_qos

        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(args=[], context=self.ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("graph_bench_probe", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.arrivals: dict[str, list[tuple[int, int]]] = defaultdict(list)  # topic -> (receipt ns, stamp ns)
        self.diag: list[tuple[int, dict[str, dict[str, str]]]] = []
        self.status: list[tuple[int, dict]] = []
        self.subs = []
        self.clock: list[tuple[int, int]] = []  # (receipt ns, /clock ns)
        # best effort: a probe that falls behind loses samples instead of holding up the graph's
        # reliable writers; the nodes' own counters (/diagnostics) give the exact counts
        topics = [(f"/{c}/sd/image_depth_rect", Image) for c in CAMERAS[:1]]
        topics += [(f"/{c}/person/points", PointCloud2) for c in (CAMERAS if all_cameras else CAMERAS[:1])]
        topics += [("/fivesix/person/points", PointCloud2), ("/fivesix/joints", PoseArray)]
        for topic, cls in topics:
            self.subs.append(self.node.create_subscription(cls, topic, self._raw(topic), sensor_qos(10), raw=True))
        self.subs.append(self.node.create_subscription(Clock, "/clock", self._on_clock, reliable_qos(100)))
        self.subs.append(self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                                       reliable_qos(100)))
        self.subs.append(self.node.create_subscription(String, "/fivesix/status", self._on_status, reliable_qos(200)))

    def _raw(self, topic: str):
        store = self.arrivals[topic]

        def cb(raw: bytes) -> None:
            store.append((time.monotonic_ns(), gm.cdr_stamp_ns(raw)))
        return cb

    def _on_clock(self, msg) -> None:
        self.clock.append((time.monotonic_ns(), msg.clock.sec * NS + msg.clock.nanosec))

    def _on_diag(self, msg) -> None:
        now = time.monotonic_ns()
        self.diag.append((now, {st.name: {kv.key: kv.value for kv in st.values} for st in msg.status}))

    def _on_status(self, msg) -> None:
        try:
            self.status.append((time.monotonic_ns(), json.loads(msg.data)))
        except ValueError:
            pass

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(end - time.monotonic(), 0.0)))

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown(context=self.ctx)


# ------------------------------------------------------------------------------ CPU sampling
class CpuSampler:
    """CPU seconds of each node process and of the machine, sampled over time."""

    def __init__(self) -> None:
        self.pids: dict[str, int] = {}
        self.samples: dict[str, list[tuple[float, float]]] = defaultdict(list)  # name -> (mono s, cpu s)
        self.machine: list[tuple[float, float, float]] = []  # (mono s, busy s, total s)
        self._last = 0.0

    def sample(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < 0.25:
            return
        self._last = now
        for name, pid in self.pids.items():
            # a node with its children (none today); the launcher and this probe alone
            cpu = gm.proc_cpu_s(pid) if name in ("launcher", "probe") else gm.tree_cpu_s(pid)
            if cpu is not None:
                self.samples[name].append((now, cpu))
        busy, total = gm.machine_cpu()
        self.machine.append((now, busy, total))

    @staticmethod
    def _at(series: list[tuple], t: float, col: int = 1) -> float | None:
        if not series or t < series[0][0] - 0.5 or t > series[-1][0] + 0.5:
            return None
        return float(np.interp(t, [s[0] for s in series], [s[col] for s in series]))

    def cores(self, name: str, t0: float, t1: float) -> float | None:
        a, b = self._at(self.samples[name], t0), self._at(self.samples[name], t1)
        return None if a is None or b is None else round((b - a) / (t1 - t0), 3)

    def machine_busy(self, t0: float, t1: float) -> dict:
        vals = [self._at(self.machine, t, c) for t in (t0, t1) for c in (1, 2)]
        if any(v is None for v in vals):
            return {}
        b0, n0, b1, n1 = vals
        return {"busy_share": round((b1 - b0) / max(n1 - n0, 1e-9), 3), "busy_cores": round((b1 - b0) / (t1 - t0), 2)}


# ------------------------------------------------------------------------------ /diagnostics
class Diag:
    """The nodes' own counters: the /diagnostics samples of one status name over time."""

    def __init__(self, probe: Probe, status: str) -> None:
        self.samples = [(r, sts[status]) for r, sts in probe.diag if status in sts]

    def around(self, t0: int, t1: int) -> tuple[tuple[int, dict] | None, tuple[int, dict] | None]:
        """The last sample at or before ``t0`` (else the first after it) and the last before ``t1``."""
        before = [s for s in self.samples if s[0] <= t0]
        first = before[-1] if before else next((s for s in self.samples if s[0] > t0), None)
        last = [s for s in self.samples if s[0] <= t1]
        return first, (last[-1] if last else None)

    def delta(self, keys: list[str], t0: int, t1: int) -> tuple[dict, float | None]:
        """Counter increases between the samples around [t0, t1] and the seconds between them."""
        a, b = self.around(t0, t1)
        if a is None or b is None or b[0] <= a[0]:
            return {}, None
        out = {}
        for k in keys:
            va, vb = _num(a[1].get(k)), _num(b[1].get(k))
            if vb is not None:
                out[k] = int(round(vb - (va or 0.0)))
        return out, (b[0] - a[0]) / NS

    def last(self, key: str, t: int) -> float | None:
        _, b = self.around(t, t)
        v = _num(b[1].get(key)) if b else None
        return None if v is None or math.isnan(v) else round(v, 2)


def _num(v) -> float | None:
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


# ------------------------------------------------------------------------------ the run
def params_for(seq: Path, out: Path, rate: float, slop: float, timeout: float, profile: str | None = None,
               max_lag: float = 0.0) -> Path:
    return gm.bag_params_file(seq, out, overrides={
        "/**": {"segmenter": {"inter_message_lower_bound": 0.015}},
        "fusion": {"slop": slop, "timeout": timeout},
        **({"tracker": {"profile": profile}} if profile else {}),
        "player": {"rate": rate, "topics": gm.camera_topics(CAMERAS), "wait_for_subscribers": 1, "delay": 1.0,
                   "publish_clock": True, "clock_rate": 20.0, "max_lag": max_lag},
    })


def run(a: argparse.Namespace) -> dict:
    quiet = a.json
    from fivesix_tracking.nodes.runtime import configure_process

    window_bag_s = a.seconds * a.rate
    seq = ensure_bag(a.subject, a.action, (a.warmup + a.seconds) * a.rate + TAIL_S, Path(a.cache), quiet)
    idx = bag_index(seq)
    run_dir = Path(a.out) / f"graph_{time.strftime('%Y%m%d_%H%M%S')}_{a.profile or 'shipped'}"
    run_dir.mkdir(parents=True, exist_ok=True)
    os.environ["ROS_LOG_DIR"] = str(run_dir / "ros_log")
    configure_process()  # this process's probe: the 64 MB shared-memory profile, mallopt
    pf = params_for(seq, run_dir / "params.yaml", a.rate, a.slop, a.timeout, a.profile, a.player_max_lag)
    domain = a.domain if a.domain is not None else 1 + os.getpid() % 101

    load_start = gm.loadavg()
    probe = Probe(domain, a.probe_all)
    cpu = CpuSampler()
    cpu.pids["probe"] = os.getpid()
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    err_path = run_dir / "launch.err"
    cmd = [sys.executable, "-m", "fivesix_tracking.cli", "launch", "--bag", str(seq), "--params-file", str(pf),
           "--domain", str(domain), "--single-process" if a.single_process else "--processes"]
    log(f"{' '.join(cmd[1:])} (log {err_path})", quiet)
    with open(err_path, "wb") as err, open(run_dir / "launch.out", "wb") as out:
        launcher = subprocess.Popen(cmd, env=env, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                    start_new_session=True, preexec_fn=_die_with_parent)
    cpu.pids["launcher"] = launcher.pid
    bag_s = (idx["frames_ns"][-1] - idx["start_ns"]) / NS
    deadline = time.monotonic() + 90.0 + bag_s / a.rate
    first = None
    try:
        while launcher.poll() is None and time.monotonic() < deadline:
            probe.spin(0.1)
            if len(cpu.pids) < 9:  # probe, launcher, player, 4 segmenters, fusion, tracker
                for name, pid in STARTED.findall(err_path.read_text(errors="replace")):
                    cpu.pids.setdefault(name, int(pid))
            cpu.sample()
            if first is None and probe.clock:
                first = time.monotonic()
                log("the player started; measuring", quiet)
            if first is not None and time.monotonic() > first + a.warmup + a.seconds + TAIL_S / a.rate:
                break  # the window and its tail are over (the player is about to finish anyway)
        cpu.sample(force=True)
        probe.spin(0.5)
    finally:
        if launcher.poll() is None:
            launcher.send_signal(signal.SIGINT)
        try:
            code = launcher.wait(timeout=30)
        except subprocess.TimeoutExpired:
            launcher.kill()
            code = launcher.wait()
        probe.spin(0.2)
        probe.close()
    load_end = gm.loadavg()
    text = err_path.read_text(errors="replace")
    if first is None:
        raise SystemExit(f"graph_bench: the player never started (launcher exit {code}); see {err_path}:\n"
                         + "\n".join(text.splitlines()[-15:]))
    return summarise(a, seq, idx, probe, cpu, run_dir, pf, code, text, (load_start, load_end), window_bag_s)


def summarise(a, seq, idx, probe, cpu, run_dir, pf, code, text, loads, window_bag_s) -> dict:
    start_ns, rate = idx["start_ns"], a.rate
    # the player's start on this machine's monotonic clock: its /clock tick k goes out at
    # wall0 + k / clock_rate carrying start + k * rate / clock_rate (late ticks keep their value)
    wall0 = float(min(recv - (c - start_ns) / rate for recv, c in probe.clock))
    w0 = start_ns + int(a.warmup * rate * NS)
    w1 = w0 + int(window_bag_s * NS)

    def wall_of(stamp: int) -> float:
        return wall0 + (stamp - start_ns) / rate

    def bag_of(wall_ns: float) -> float:
        return start_ns + (wall_ns - wall0) * rate

    t0_ns, t1_ns = int(wall_of(w0)), int(wall_of(w1))
    t0_s, t1_s = t0_ns / NS, t1_ns / NS
    wall_s = window_bag_s / rate
    input_hz = FPS * rate

    def probed(topic: str) -> dict:
        got = [(r, s) for r, s in probe.arrivals[topic] if w0 <= s < w1]
        lat = [(r - wall_of(s)) / 1e6 for r, s in got]
        return {"received": len({s for _, s in got}), "latency_ms": gm.stats_ms(lat)}

    def frames_between(times_ns: np.ndarray, dt: tuple[int, int]) -> int:
        b0, b1 = bag_of(dt[0]), bag_of(dt[1])
        return int(np.sum((times_ns >= b0) & (times_ns < b1)))

    res: dict = {"benchmark": "graph", "sequence": seq.name, "bag": str(seq / "bag"), "cameras": len(CAMERAS),
                 "fps": FPS, "rate": rate, "input_hz": input_hz, "warmup_s": a.warmup, "window_s": a.seconds,
                 "fusion_slop_s": a.slop, "fusion_timeout_s": a.timeout, "params_file": str(pf),
                 "run_dir": str(run_dir), "launcher_exit": code, "profile": a.profile or "shipped",
                 "single_process": bool(a.single_process)}
    stages: dict = {}
    # player: the probe hears one camera's depth images (best effort, as the segmenters do)
    d0 = CAMERAS[0]
    depth_log = {c: np.array(sorted(idx["depth"].get(c, {}).values()), dtype=np.int64) for c in CAMERAS}
    pl = probed(f"/{d0}/sd/image_depth_rect")
    sent = int(np.sum((depth_log[d0] >= w0) & (depth_log[d0] < w1)))  # by log time: when it is due
    pl_lat = [(r - wall_of(idx["depth"][d0][s])) / 1e6 for r, s in probe.arrivals[f"/{d0}/sd/image_depth_rect"]
              if s in idx["depth"][d0] and w0 <= s < w1]
    stages["player"] = {"depth_in_bag": {c: int(np.sum((v >= w0) & (v < w1))) for c, v in depth_log.items()},
                        "probe_camera": d0, "rate_hz": round(pl["received"] / wall_s, 2),
                        "probe_received": pl["received"], "probe_lost": sent - pl["received"],
                        "due_to_receipt_ms": gm.stats_ms(pl_lat), "cpu_cores": cpu.cores("player", t0_s, t1_s)}
    skipped = re.findall(r"skipped (\d+) overdue by more than max_lag", text)
    stages["player"]["max_lag_s"] = a.player_max_lag
    stages["player"]["skipped_late_whole_run"] = int(skipped[-1]) if skipped else 0
    stamp_to_log = [(lg - s) / 1e6 for c in CAMERAS for s, lg in idx["depth"].get(c, {}).items() if w0 <= s < w1]
    stages["player"]["bag_stamp_to_log_ms"] = gm.stats_ms(stamp_to_log)
    for c in CAMERAS:
        name = f"segmenter_{c}"
        d = Diag(probe, f"{name}: {c}")
        counts, dt = d.delta(["frames_segmented", "skipped_busy", "dropped_bad_messages", "dropped_error",
                              "dropped_segmentation_error"], t0_ns, t1_ns)
        a_, b_ = d.around(t0_ns, t1_ns)
        inputs = frames_between(depth_log[c], (a_[0], b_[0])) if dt else None
        out = counts.pop("frames_segmented", None)
        st = {"rate_hz": round(out / dt, 2) if dt and out is not None else None, "outputs": out, "inputs": inputs,
              "dropped": {"frames": inputs - out if dt and out is not None else None, **counts,
                          "unaccounted": (inputs - out - sum(counts.values())) if dt and out is not None else None},
              "latency_ms": probed(f"/{c}/person/points")["latency_ms"] if probe.arrivals.get(f"/{c}/person/points")
              else None,
              "segment_ms_mean": d.last("segment_ms_mean", t1_ns),
              "core_cpu_ms": d.last("segment_cpu_ms_mean", t1_ns), "cpu_cores": cpu.cores(name, t0_s, t1_s)}
        stages[name] = st
    d = Diag(probe, "fusion")
    counts, dt = d.delta(["sets_published", "dropped_late", "dropped_incomplete", "skipped_busy", "fuse_errors",
                          "dropped_bad_messages"], t0_ns, t1_ns)
    a_, b_ = d.around(t0_ns, t1_ns)
    inputs = frames_between(idx["frames_ns"], (a_[0], b_[0])) if dt else None
    out = counts.pop("sets_published", None)
    sets = [s for r, s in probe.status if s.get("node") == "fusion" and s.get("event") == "set"
            and t0_ns <= r < t1_ns]
    by_cams: dict[str, int] = defaultdict(int)
    for s in sets:
        by_cams[str(len(s.get("cameras", [])))] += 1
    stages["fusion"] = {
        "rate_hz": round(out / dt, 2) if dt and out is not None else None, "outputs": out, "input_frames": inputs,
        "dropped": {"frames": inputs - out if dt and out is not None else None, **counts},
        "sets_by_cameras": dict(sorted(by_cams.items())),
        "latency_ms": probed("/fivesix/person/points")["latency_ms"], "fuse_ms_mean": d.last("fuse_ms_mean", t1_ns),
        "core_cpu_ms": d.last("fuse_cpu_ms_mean", t1_ns),
        "camera_events": [{"event": s["event"], "camera": s.get("camera")} for r, s in probe.status
                          if s.get("node") == "fusion" and s.get("event") in ("camera_stale", "camera_back")
                          and t0_ns <= r < t1_ns],
        "cpu_cores": cpu.cores("fusion", t0_s, t1_s)}
    d = Diag(probe, "tracker")
    counts, dt = d.delta(["frames", "skipped_busy", "out_of_order", "errors", "dropped_bad_messages"], t0_ns, t1_ns)
    out = counts.pop("frames", None)
    fused_in = stages["fusion"]["outputs"]
    tstat = [s for r, s in probe.status if s.get("node") == "tracker" and "processing_ms" in s and t0_ns <= r < t1_ns]
    proc = [s["processing_ms"] for s in tstat]
    radius = [s["envelope_radius_m"] for s in tstat if s.get("envelope_radius_m") is not None]
    stages["tracker"] = {
        "rate_hz": round(out / dt, 2) if dt and out is not None else None, "outputs": out,
        "dropped": {"sets": fused_in - out if fused_in is not None and out is not None else None, **counts},
        "latency_ms": probed("/fivesix/joints")["latency_ms"], "processing_ms": gm.stats_ms(proc),
        "core_cpu_ms": d.last("step_cpu_ms_mean", t1_ns), "cpu_cores": cpu.cores("tracker", t0_s, t1_s)}
    for name, st in stages.items():  # CPU a processed frame costs, and what the input rate would take
        hz, cores = st.get("rate_hz"), st.get("cpu_cores")
        if hz and cores is not None:
            st["cpu_ms_per_output"] = round(1000.0 * cores / hz, 1)
            st["cores_needed_at_input_rate"] = round(cores / hz * input_hz, 2)
            core = st.get("core_cpu_ms")
            if core:  # the node's CPU per output against its core call's own CPU (thread time)
                st["node_over_core"] = round(st["cpu_ms_per_output"] / core, 2)
    res["stages"] = stages
    nodes = ["player", *(f"segmenter_{c}" for c in CAMERAS), "fusion", "tracker"]
    need = [stages[n].get("cores_needed_at_input_rate") for n in nodes]
    res["graph_cores_needed_at_input_rate"] = round(sum(need), 2) if all(x is not None for x in need) else None
    res["graph_cpu_cores"] = round(sum(stages[n]["cpu_cores"] or 0.0 for n in nodes), 2)
    res["probe_cpu_cores"] = cpu.cores("probe", t0_s, t1_s)
    res["launcher_cpu_cores"] = cpu.cores("launcher", t0_s, t1_s)
    if a.single_process:  # one process: the launcher's CPU is the whole graph's, the player's included
        res["graph_cpu_cores"] = res["launcher_cpu_cores"]
        res["graph_cores_needed_at_input_rate"] = None
    frames_in = int(np.sum((idx["frames_ns"] >= w0) & (idx["frames_ns"] < w1)))
    tr = stages["tracker"]
    # the player's own lag (its images' receipt against their schedule) apart from the graph's:
    # per joints message, its receipt minus the receipt of the probed camera's depth image whose
    # stamp is nearest (within half a frame period + the 30 ms clock offsets)
    depth = sorted((st_, r) for r, st_ in probe.arrivals[f"/{d0}/sd/image_depth_rect"])
    d_st = np.array([x[0] for x in depth], dtype=np.int64)
    d_rc = np.array([x[1] for x in depth], dtype=np.float64)
    graph_lat = []
    if len(d_st):
        for r, st_ in probe.arrivals["/fivesix/joints"]:
            if not w0 <= st_ < w1:
                continue
            k = int(np.clip(np.searchsorted(d_st, st_), 1, len(d_st) - 1))
            k = k - 1 if abs(d_st[k - 1] - st_) <= abs(d_st[k] - st_) else k
            if abs(d_st[k] - st_) <= 0.5 * NS / FPS + 0.03 * NS:
                graph_lat.append((r - d_rc[k]) / 1e6)
    res["end_to_end"] = {
        "input_sets": frames_in, "rate_hz": tr["rate_hz"], "latency_ms": tr["latency_ms"],
        "player_lag_ms": stages["player"]["due_to_receipt_ms"], "graph_latency_ms": gm.stats_ms(graph_lat),
        "tracked": round(tr["rate_hz"] * wall_s) if tr["rate_hz"] is not None else None,
        "dropped_sets": frames_in - round(tr["rate_hz"] * wall_s) if tr["rate_hz"] is not None else None,
        "envelope_radius_mm_mean": round(1000 * float(np.mean(radius)), 1) if radius else None,
        "fused_with_all_cameras_share": round(by_cams.get(str(len(CAMERAS)), 0) / max(len(sets), 1), 3)}
    res["machine"] = {"cores": os.cpu_count(), "loadavg_start": loads[0], "loadavg_end": loads[1],
                      **cpu.machine_busy(t0_s, t1_s)}
    res["bottleneck"] = bottleneck(res, input_hz)
    res["keeps_up"] = res["bottleneck"] is None
    errors = [ln.strip() for ln in text.splitlines() if "Traceback" in ln or "] error" in ln or "[ERROR]" in ln]
    if errors:
        res["log_errors"] = errors[:10]
    return res


def bottleneck(res: dict, input_hz: float) -> dict | None:
    """The first stage (graph order) below KEEP_UP of the input rate, and why."""
    need = KEEP_UP * input_hz
    st = res["stages"]
    segs = sorted((f"segmenter_{c}" for c in CAMERAS), key=lambda k: st[k]["rate_hz"] or 0.0)
    order = ["player", segs[0], "fusion", "tracker"]
    upstream = input_hz
    for name in order:
        s = st[name]
        r = s["rate_hz"] or 0.0
        if r < need:
            out = {"stage": name, "rate_hz": r, "target_hz": input_hz, "deficit_hz": round(input_hz - r, 2),
                   "deficit_share": round(1 - r / input_hz, 3), "upstream_hz": round(upstream, 2),
                   "lost_here_hz": round(upstream - r, 2)}
            for k in ("dropped", "cpu_cores", "cpu_ms_per_output", "cores_needed_at_input_rate", "segment_ms_mean", "fuse_ms_mean", "processing_ms", "latency_ms",
                      "due_to_receipt_ms"):
                if k in s:
                    out[k] = s[k]
            if name.startswith("segmenter"):
                out["all_segmenters_hz"] = {k: st[k]["rate_hz"] for k in segs}
                ms = s.get("segment_ms_mean")
                if ms:  # the work one camera's frames need at the input rate, in cores
                    out["segment_work_cores_at_input_rate"] = round(ms * input_hz / 1000.0, 2)
            if name == "fusion":
                out["sets_by_cameras"] = s.get("sets_by_cameras")
            out["graph_cpu_cores"] = res["graph_cpu_cores"]
            out["graph_cores_needed_at_input_rate"] = res["graph_cores_needed_at_input_rate"]
            out["machine_busy_share"] = res["machine"].get("busy_share")
            return out
        upstream = r
    return None


def text_summary(r: dict) -> str:
    m = r["machine"]
    e = r["end_to_end"]
    lines = [f"graph at {r['input_hz']:g} Hz input, {r['window_s']:g} s window ({r['sequence']}, profile "
             f"{r['profile']}, {'one process' if r['single_process'] else 'a process a node'}); machine: "
             f"{m.get('busy_share')} of {m['cores']} cores busy, load {m['loadavg_start']}; graph "
             f"{r['graph_cpu_cores']} cores (would need {r['graph_cores_needed_at_input_rate']}), "
             f"probe {r['probe_cpu_cores']}"]
    for name, s in r["stages"].items():
        lat = s.get("latency_ms") or s.get("due_to_receipt_ms") or {}
        lines.append(f"  {name:22s} {s.get('rate_hz')!s:>6} Hz  latency p50 {lat.get('p50')} p99 {lat.get('p99')} ms  "
                     f"cpu {s.get('cpu_cores')}  dropped {s.get('dropped', s.get('probe_lost'))}")
    lines.append(f"  end to end {e['rate_hz']} Hz, latency p50 {e['latency_ms'].get('p50')} p99 "
                 f"{e['latency_ms'].get('p99')} ms; the player's lag p50 {(e['player_lag_ms'] or {}).get('p50')} ms, "
                 f"the graph's (depth receipt to joints) p50 {e['graph_latency_ms'].get('p50')} p99 "
                 f"{e['graph_latency_ms'].get('p99')} ms; all cameras {e['fused_with_all_cameras_share']}")
    b = r["bottleneck"]
    lines.append("keeps up" if b is None else f"bottleneck: {b['stage']} at {b['rate_hz']} Hz "
                 f"({b['deficit_hz']} Hz short of {b['target_hz']:g})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measured wall seconds (after the warm-up)")
    ap.add_argument("--rate", type=float, default=1.0, help="player rate factor (input = 30 x rate Hz)")
    ap.add_argument("--warmup", type=float, default=3.0, help="wall seconds of playback not measured")
    ap.add_argument("--subject", type=int, default=1)
    ap.add_argument("--action", type=int, default=2)
    ap.add_argument("--slop", type=float, default=0.03, help="fusion slop (s; see the module docstring)")
    ap.add_argument("--timeout", type=float, default=0.033, help="fusion timeout (s)")
    ap.add_argument("--probe-all", action="store_true",
                    help="hear all four cameras' person clouds (default: kinect2_1's: the probe's own load)")
    ap.add_argument("--domain", type=int, help="ROS_DOMAIN_ID (default: from the pid, 1-101)")
    ap.add_argument("--cache", default=str(REPO / ".cache" / "bench"), help="where the 30 Hz bag is kept")
    ap.add_argument("--out", default=str(REPO / "out" / "bench"), help="run folders (params, logs)")
    ap.add_argument("--json", action="store_true", help="only the JSON on stdout (no progress, no summary)")
    ap.add_argument("--profile", choices=["seed", "default", "both", "shipped"], default="both",
                    help="tracker profile (both: one run each, seed then default; shipped: the params file's)")
    ap.add_argument("--player-max-lag", type=float, default=0.0,
                    help="the player skips camera messages overdue by more than this (s; 0: never), as a camera "
                         "drops frames its host cannot take")
    ap.add_argument("--single-process", action="store_true",
                    help="fivesix launch --single-process (all nodes in one process) instead of one process a node")
    a = ap.parse_args(argv)
    if not (a.seconds > 0 and a.rate > 0 and a.warmup >= 0):
        ap.error("--seconds and --rate must be > 0, --warmup >= 0")
    profiles = ["seed", "default"] if a.profile == "both" else [None if a.profile == "shipped" else a.profile]
    runs = {}
    for prof in profiles:
        a.profile = prof
        runs[prof or "shipped"] = r = run(a)
        if not a.json:
            print(text_summary(r), file=sys.stderr)
    out = next(iter(runs.values())) if len(runs) == 1 else {"benchmark": "graph", "profiles": runs}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
