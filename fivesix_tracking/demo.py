"""``fivesix demo``: the live node graph on the synthetic workcell, watched and scored as it runs.

1. A params file for the chosen sequence (``OUT/workcell.yaml``): the shipped
   ``config/workcell.yaml`` with the sequence's calibrated camera table (as ``fivesix synth``
   writes it: the segmentation mode follows the clothes), its measured ``body.yaml`` for the
   tracker, and a ``synthetic_workcell`` block (subject, action, fps); at 30 Hz the segmenter's
   and fusion's 30 Hz timing values.
2. The graph of :mod:`fivesix_tracking.launcher` (the nodes of ``fivesix launch --synthetic``,
   each its own process, Fast DDS profile and malloc settings of :func:`~fivesix_tracking.
   launcher.graph_env`, the ROS domain from ``--domain``, else ``ROS_DOMAIN_ID``, else one of
   its own). The algorithm nodes start first; the synthetic workcell starts once every one of
   them has subscribed to its inputs, so no frame goes out before the whole graph listens.
   Every child writes to ``OUT/logs/<node>.log``.
   Before that, when the package's numba kernels changed since the last run (or were never
   compiled), they are compiled here once (:func:`warm_kernels`), rather than by every node on
   its first frame.
3. In this process, :class:`~fivesix_tracking.nodes.monitor.DemoMonitor` hears the outputs and
   the ground truth; :class:`~fivesix_tracking.live_score.LiveScore` matches and scores them.
   The run starts with the tracker's first output (the graph is up; frames from 1 s after it
   are scored); then one line a second, and after ``--seconds`` (or ``--frames`` frame periods)
   the graph answers the frames it has (at most ``DRAIN_S``), is stopped with SIGINT (SIGKILL
   after 10 s), and the summary (also ``OUT/summary.json``) and ``OUT/snapshot.png`` are written.

Ctrl-C (or SIGTERM) ends the run the same way (a second one stops the children at once). A
child that exits, or a graph that does not come up within ``--startup-timeout``, ends it with
a message naming the node and its last log lines. Exit code: 0; 1 when the graph failed or a
node did not stop cleanly; 2 for bad arguments; 130 / 143 after SIGINT / SIGTERM.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

from .supervision import exit_text

ACTION_TEXT = {
    1: "waving both extended arms left and right",
    2: "crossing the arms horizontally, one behind the back",
    3: "crossing the arms vertically",
    4: "high five, then a hand on the table",
    5: "forearms stacked, each hand grabbing the other elbow",
    6: "crossing the arms horizontally, in street clothes",
}
STARTUP_TIMEOUT_S = 90.0
DRAIN_S = 3.0  # at the end, how long the graph may take to answer the last frames
TAIL_LINES = 12


def say(text: str = "") -> None:
    """Print one line of the demo's narration to stdout, flushed at once."""
    print(text, flush=True)


def warn(text: str) -> None:
    """Print one line to stderr, flushed at once."""
    print(text, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ set-up
class _Cell:
    """What :func:`~fivesix_tracking.synth.output.workcell_config` and :func:`~fivesix_tracking.
    synth.output.measured_body` read of a :class:`~fivesix_tracking.synth.workcell.Workcell`
    (sequence, rig, true joints), without building its scene (seconds; the node builds its own)."""

    def __init__(self, seq: Any, rig: Any) -> None:
        self.seq, self.rig = seq, rig

    def joints_at(self, t: float) -> Any:
        from .synth.workcell import Workcell

        return Workcell.joints_at(self, t)  # type: ignore[arg-type]


def write_params(out: Path, subject: int, action: int, fps: float, profile: str | None = None) -> tuple[Path, Any]:
    """``out/workcell.yaml`` and ``out/body.yaml`` for the sequence (``profile``: the tracker's,
    else the shipped file's); returns (params path, seq)."""
    import yaml

    from .config import WILDCARD
    from .launcher import default_params_file
    from .synth.dataset import sequence
    from .synth.output import measured_body, workcell_config
    from .synth.rig import default_rig

    seq = sequence(subject, action, fps=fps)
    wc = _Cell(seq, default_rig())
    base = default_params_file()
    doc = yaml.safe_load(base.read_text()) if base is not None else {}
    common = doc.setdefault(WILDCARD, {}).setdefault("ros__parameters", {})
    table = workcell_config(wc)
    for name in common.get("cameras", []):
        common.pop(name, None)
    common["cameras"] = list(table)
    common.update(table)
    body = out / "body.yaml"
    body.write_text(yaml.safe_dump(measured_body(wc), sort_keys=False))
    tracker = doc.setdefault("tracker", {}).setdefault("ros__parameters", {})
    tracker["body_config"] = str(body.resolve())
    if profile is not None:
        tracker["profile"] = profile
    doc["synthetic_workcell"] = {"ros__parameters": {
        "subject": int(subject), "action": int(action), "fps": float(fps), "loop": True,
        "wait_for_subscribers": 1}}
    if fps > 5.0:  # config/workcell.yaml's notes for 30 Hz
        common.setdefault("segmenter", {})["inter_message_lower_bound"] = round(0.45 / fps, 4)
        fusion = doc.setdefault("fusion", {}).setdefault("ros__parameters", {})
        from .pipeline import set_slop_ns  # the offline pipeline's slop: half a period split one instant's cameras

        fusion["slop"] = round(set_slop_ns(fps) / 1e9, 4)
        fusion["timeout"] = 0.0
    path = out / "workcell.yaml"
    path.write_text(f"# fivesix demo: {seq.name} at {fps:g} Hz (written by `fivesix demo`; the shipped "
                    "config/workcell.yaml with this sequence's camera table and body)\n"
                    + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return path, seq


def kernel_key() -> str:
    """What the numba caches of the graph's kernels depend on: the Python and numba versions,
    ``NUMBA_CACHE_DIR``, and size and mtime of every module of the package with ``njit``."""
    import hashlib

    import numba

    root = Path(__file__).resolve().parent
    h = hashlib.sha256(f"{sys.version} {numba.__version__} {os.environ.get('NUMBA_CACHE_DIR', '')}".encode())
    for path in sorted(root.rglob("*.py")):
        try:
            if "njit" not in path.read_text(errors="replace"):
                continue
            st = path.stat()
        except OSError:
            continue
        h.update(f"{path.relative_to(root)} {st.st_size} {st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _key_file() -> Path:
    return Path(__file__).resolve().parent / "__pycache__" / "fivesix_demo_kernels.key"


def warm_kernels(subject: int, action: int, fps: float) -> float | None:
    """Compile the graph's numba kernels here, once, when the package's sources (or numba)
    changed since the last time: a cold node compiles them itself on its first frame (a minute,
    and each of the four segmenters at once), which the live graph would spend dropping frames.
    Renders three frames of the sequence and runs the offline detection and tracker on them (the
    same core calls the nodes make); returns the seconds taken, or None when nothing was due."""
    key = kernel_key()
    marker = _key_file()
    try:
        if marker.read_text().strip() == key:
            return None
    except OSError:
        pass
    say("compiling the numba kernels of the renderer, detection, fusion and tracker (after an install or a "
        "code change; about a minute on 2 cores) ...")
    t0 = time.monotonic()
    from .evaluation import detect_sequence, track_sequence
    from .synth.dataset import sequence

    data = detect_sequence(sequence(subject, action, fps=fps, n_frames=3))
    track_sequence(data, "seed")
    track_sequence(data, "default")
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(key + "\n")
    except OSError:
        pass
    return time.monotonic() - t0


def graph_inputs(instances, cameras) -> dict[str, list[str]]:
    """Per algorithm node of the plan: the topics it subscribes (it is ready when all are)."""
    by_name = {c.name: c for c in cameras}
    out: dict[str, list[str]] = {}
    for inst in instances:
        mod = inst.spec.module
        if mod == "segmenter_node":
            cam = dict(inst.params).get("camera")
            b = by_name[cam].base_name if cam in by_name else cam
            out[inst.name] = [f"/{b}/sd/image_depth_rect", f"/{b}/sd/image_color_rect", f"/{b}/sd/camera_info"]
        elif mod == "fusion_node":
            out[inst.name] = [f"/{c.base_name}/person/points" for c in cameras]
        elif mod == "tracker_node":
            out[inst.name] = ["/fivesix/person/points"]
    return out


def pick_domain(requested: int | None) -> tuple[int, str]:
    """The ROS domain of the run and where it came from."""
    if requested is not None:
        return requested, "--domain"
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if env:
        return int(env), "ROS_DOMAIN_ID"
    return 1 + os.getpid() % 101, "isolated"


# ------------------------------------------------------------------------------ the run
class _Run:
    def __init__(self, args: Any) -> None:
        self.args = args
        self.out = Path(args.out)
        self.fps = float(args.fps)
        self.frames = args.frames
        self.seconds = float(args.seconds) if self.frames is None else self.frames / self.fps
        self.startup_timeout = float(args.startup_timeout)
        self.failure: list[str] = []
        self.outcome = "done"

    def fail(self, head: str, graph: Any = None, names=()) -> None:
        self.outcome = "failed"
        self.failure = [f"fivesix demo: {head}"]
        for name in names:
            lines = graph.tail(name, TAIL_LINES) if graph is not None else []
            path = graph.log_paths.get(name) if graph is not None else None
            self.failure.append(f"  last lines of {name} ({path}):" if lines else f"  {name}: no output ({path})")
            self.failure += [f"    {ln}" for ln in lines]


def run(args: Any) -> int:
    """``fivesix demo`` (the module docstring); returns the exit code."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from .config import ConfigError, load_cameras
    from .launcher import PROFILE_ENV, LaunchError, ProcessGraph, clean_stale_shm, graph_env, plan
    from .live_score import LiveScore, live_line, summary_lines
    from .nodes.monitor import DemoMonitor
    from .nodes.runtime import configure_process, teardown

    r = _Run(args)
    t_begin = time.monotonic()
    out = r.out
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    try:
        domain, domain_from = pick_domain(args.domain)
        if not 0 <= domain <= 232:
            raise LaunchError(f"ROS domain {domain} ({domain_from}): a ROS domain is 0-232")
        params, seq = write_params(out, args.subject, args.action, r.fps, getattr(args, "profile", None))
        cameras = load_cameras(params)
        instances = plan("synthetic", cameras=[c.name for c in cameras], quiet=True)
    except (LaunchError, ConfigError, ValueError, OSError) as exc:
        warn(f"fivesix demo: {exc}")
        return 2
    sources = [i for i in instances if i.spec.source is not None]
    algos = [i for i in instances if i.spec.source is None]
    inputs = graph_inputs(algos, cameras)
    configure_process()  # ROS_LOG_DIR, the Fast DDS profile: for this process and the children
    env = graph_env(domain=domain)
    launch_log = open(logs / "launch.log", "w")

    def log(text: str) -> None:
        launch_log.write(f"[launch] {text}\n")
        launch_log.flush()

    log(f"domain {domain} ({domain_from}), Fast DDS profile {env.get(PROFILE_ENV, 'default')}, params {params}")
    what = f"{seq.name}, {ACTION_TEXT.get(args.action, '')}"
    length = f"{r.frames} frames ({r.seconds:g} s)" if r.frames is not None else f"{r.seconds:g} s"
    say(f"fivesix demo: the live graph on the synthetic workcell ({what}) at {r.fps:g} Hz for {length}")
    say(f"  {len(instances)} processes ({', '.join(i.name for i in instances)}), ROS domain {domain} "
        f"({domain_from}); logs in {logs}/")
    if args.warm_up:
        try:
            took = warm_kernels(args.subject, args.action, r.fps)
        except KeyboardInterrupt:  # nothing started yet
            launch_log.close()
            say("interrupted")
            return 128 + int(signal.SIGINT)
        if took is not None:
            say(f"  compiled in {took:.0f} s")

    score = LiveScore(fps=r.fps)
    graph = ProcessGraph(instances, params, env, stop_timeout=10.0, log_dir=logs, log=log)
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    stop_failed = False
    stop_s = 0.0
    t0 = time.monotonic()
    t_ready = t_truth = t_first = t_end = None
    try:
        node = DemoMonitor(score, context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        with graph.signals():
            graph.start(algos)
            t0 = time.monotonic()
            state = "starting"
            next_note = t0 + 10.0
            next_check = t0
            next_line = None
            while True:
                executor.spin_once(timeout_sec=0.05)
                now = time.monotonic()
                if graph.signalled is not None:
                    r.outcome = "interrupted"
                    say(f"{signal.Signals(graph.signalled).name}: stopping")
                    break
                ended = graph.exited()
                if ended is not None:
                    inst, code = ended
                    r.fail(f"{inst.name} {exit_text(code)} "
                           f"({'while running' if state in ('running', 'draining') else 'while starting'})",
                           graph, [inst.name])
                    break
                if state == "starting":
                    if now < next_check:
                        continue
                    next_check = now + 0.2
                    waiting = node.graph_waiting(inputs)
                    if not waiting:
                        t_ready = now
                        say(f"graph ready after {now - t0:.1f} s; starting {', '.join(i.name for i in sources)}")
                        graph.start(sources)
                        state = "source"
                    elif now - t0 > r.startup_timeout:
                        r.fail(f"the graph did not come up within {r.startup_timeout:g} s: "
                               f"{', '.join(waiting)} not subscribed to {'its' if len(waiting) == 1 else 'their'} "
                               "inputs", graph, waiting)
                        break
                    elif now >= next_note:
                        say(f"  ... starting ({now - t0:.0f} s): waiting for {', '.join(waiting)}")
                        next_note = now + 10.0
                elif state == "source":
                    if score.first_truth_recv_ns is not None:
                        t_truth = now
                        say(f"first frames out after {now - t_ready:.1f} s; waiting for the first tracker output")
                        state = "warming"
                    elif now - t_ready > r.startup_timeout:
                        r.fail(f"no ground truth from {', '.join(i.name for i in sources)} within "
                               f"{r.startup_timeout:g} s", graph, [i.name for i in sources])
                        break
                else:
                    score.settle(node.now_ns())
                    if state == "warming":
                        if score.start_ns is not None:
                            t_first = now
                            next_line = now + 1.0
                            state = "running"
                            say(f"first tracker output {now - t_truth:.1f} s after the first frame; scoring frames "
                                f"from 1 s after it, for {length}")
                        elif now - t_truth > r.startup_timeout:
                            r.fail(f"no tracker output within {r.startup_timeout:g} s of the first frame",
                                   graph, [n for n in ("fusion", "tracker") if n in inputs])
                            break
                    elif state == "running":
                        if now >= next_line:
                            say(live_line(now - t_first, score.window(node.now_ns()), score.summary(),
                                          node.last_set_cameras))
                            next_line += 1.0
                        if now - t_first >= r.seconds:
                            score.close_truth()
                            t_end = now
                            state = "draining"
                    elif score.unanswered() == 0 or now - t_end > DRAIN_S:
                        break
            score.settle(node.now_ns() if node is not None else 0, final=True)
            t_stop = time.monotonic()
            stop_failed = graph.stop()
            stop_s = time.monotonic() - t_stop
    finally:
        if graph.procs and any(p.poll() is None for _, p in graph.procs):
            graph.stop()  # an exception above: still no process left behind
        clean_stale_shm()  # a child that died (SIGKILL, crash) leaves its Fast DDS segment
        snap = None
        if node is not None:
            try:
                snap = node.snapshot()
            except Exception as exc:  # noqa: BLE001 - the summary matters more than the picture
                warn(f"fivesix demo: no snapshot: {type(exc).__name__}: {exc}")
        teardown(executor, [node] if node is not None else [], ctx)
        launch_log.close()

    # ------------------------------------------------------------------ the end
    if r.failure:
        for ln in r.failure:
            warn(ln)
    ran_s = (t_end or time.monotonic()) - t_first if t_first is not None else None
    totals = score.totals()
    summary = score.summary()
    say(f"stopped the graph in {stop_s:.1f} s; whole run {time.monotonic() - t_begin:.1f} s"
        + (f" (graph up after {t_ready - t0:.1f} s)" if t_ready is not None else ""))
    if stop_failed and r.outcome != "failed":
        for inst, p in graph.procs:
            if p.returncode:
                warn(f"fivesix demo: {inst.name} did not end cleanly on SIGINT: {exit_text(p.returncode)}; "
                     f"its last lines ({graph.log_paths.get(inst.name)}):")
                for ln in graph.tail(inst.name, TAIL_LINES):
                    warn(f"    {ln}")
    if totals["truth_frames"]:
        for ln in summary_lines(totals, summary, seconds=ran_s, fps=r.fps, envelope=score.envelope()):
            say(ln)
    else:
        say("no ground-truth frame was heard: nothing to score")
    if node is not None and node.bad_messages:
        say(f"  {node.bad_messages} messages did not parse (dropped)")
    result = {"sequence": seq.name, "fps": r.fps, "seconds": ran_s, "outcome": r.outcome, **totals, **score.envelope(),
              **{k: summary.get(k) for k in ("frames", "frames_without_output", "accuracy_10cm", "mean_error_mm",
                                             "miss_rate", "false_rate", "n_pairs", "n_missed", "n_false")},
              "per_joint": summary.get("per_joint"), "dropped_tail": score.dropped_tail,
              "graph_up_s": None if t_ready is None else round(t_ready - t0, 2)}
    (out / "summary.json").write_text(json.dumps(result, indent=1))
    if snap is not None and args.snapshot:
        try:
            from .plots import write_snapshot

            stamp = (snap["stamp_ns"] - (score.t0_ns or snap["stamp_ns"])) / 1e9
            p = write_snapshot(out / "snapshot.png", snap["cloud"], cylinders=snap["cylinders"],
                               estimate=snap["estimate"], truth=snap["truth"],
                               title=f"{seq.name}, the frame stamped {stamp:.1f} s after the first: fused cloud "
                                     f"({len(snap['cloud'])} points), the arm envelope (/fivesix/arm_cylinders), "
                                     "ground truth")
            say(f"snapshot (fused cloud, the arm envelope, ground-truth skeleton; three views): {p}")
        except RuntimeError as exc:  # matplotlib missing
            warn(f"fivesix demo: no snapshot: {exc}")
    elif args.snapshot and r.outcome != "failed":
        warn("fivesix demo: no snapshot: no fused cloud was heard")
    if r.outcome == "interrupted":
        return 128 + int(graph.signalled or signal.SIGINT)
    return 1 if (r.failure or stop_failed) else 0
