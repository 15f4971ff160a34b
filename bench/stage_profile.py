"""Per-stage profile of the node graph's own glue, in one thread, robust to the machine's load.
Prints JSON.

    .venv/bin/python bench/stage_profile.py [--frames 60] [--profile default] [--seq DIR] [--cprofile N]

The real node classes (four segmenters, fusion, the tracker) are built in this process on one
rclpy context, but nothing goes through DDS or an executor: the bag's raw CDR messages (a 30 Hz
``fivesix synth`` directory, the graph bench's cache by default) are handed to the nodes'
subscription callbacks directly, each node's worker runs synchronously, and what a node
publishes (CDR bytes) is handed on to the next node's callbacks. Per node, ``time.thread_time``
gives the CPU of everything the node does per output (parse, sync, the core call, building and
publishing) and the node's own core-CPU counter (``segment_cpu_ms``, ``fuse_cpu_ms``, the
tracker step) the core's part: ``glue_over_core`` is the ratio the issue's "<= 1.3x" target is
about, without the process's fixed costs (DDS threads, the executor, ``/clock``), which the
graph bench's ``node_over_core`` includes. ``--cprofile N`` prints the N costliest functions of
the glue (the core calls' own functions included) to stderr.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import sys
import time
from pathlib import Path
from types import SimpleNamespace

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

CAMERAS = ["kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"]


class SyncWorker:
    """Stands in for LatestWorker: runs the call at once, in this thread."""

    replaced = 0

    def __init__(self, fn) -> None:
        self.fn = fn

    def submit(self, item) -> None:
        self.fn(item)

    def stop(self, timeout: float = 0.0) -> None:
        pass


class Capture:
    """Stands in for a publisher: keeps what is published."""

    def __init__(self, real) -> None:
        self.real, self.sent = real, []

    def publish(self, msg) -> None:
        self.sent.append(msg)
        self.real.publish(msg)  # nobody listens: rmw's cost of a publish without subscribers


def default_seq() -> Path:
    found = sorted((REPO / ".cache" / "bench").glob("graph_s1_a2_30hz_*f"))
    return found[-1] if found else Path("/nonexistent")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=60, help="bag frames to push through (after 10 of warm-up; at most 85)")
    ap.add_argument("--profile", default="default", choices=["seed", "default"])
    ap.add_argument("--seq", default=None, help="a 30 Hz fivesix synth directory (default: graph_bench's cache)")
    ap.add_argument("--cprofile", type=int, default=0, help="print the N costliest functions to stderr")
    ap.add_argument("--typed", action="store_true",
                    help="the rclpy-object path (nodes that subscribe typed): each callback is given "
                         "deserialize_message of the bytes, timed as the node's (what a typed subscription costs)")
    ap.add_argument("--sort", default="tottime", help="pstats sort key (tottime, cumulative)")
    ap.add_argument("--cprofile-stages", nargs="*", default=[], help="profile only these nodes (e.g. fusion tracker)")
    a = ap.parse_args(argv)
    seq = Path(a.seq) if a.seq else default_seq()
    if not (seq / "bag").is_dir():
        raise SystemExit(f"stage_profile: no sequence at {seq} (run bench/graph_bench.py once, or give --seq)")

    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import CameraInfo, Image, PointCloud2

    from fivesix_tracking.bag.reader import SynthBagReader
    from fivesix_tracking.nodes.fusion_node import FusionNode
    from fivesix_tracking.nodes.runtime import configure_process
    from fivesix_tracking.nodes.segmenter_node import SegmenterNode
    from fivesix_tracking.nodes.tracker_node import TrackerNode

    configure_process()
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=1 + os.getpid() % 101)
    pf = str(seq / "workcell.yaml")
    common = ["--ros-args", "--params-file", pf, "-p", "use_sim_time:=false"]
    try:
        segs = {c: SegmenterNode(context=ctx, cli_args=[*common, "-r", f"__node:=segmenter_{c}", "-p", f"camera:={c}",
                                                         "-p", "segmenter.inter_message_lower_bound:=0.015"])
                for c in CAMERAS}
        fusion = FusionNode(context=ctx, cli_args=[*common, "-p", "slop:=0.03", "-p", "timeout:=0.033",
                                                   "-p", "camera_timeout:=1000.0"])
        tracker = TrackerNode(context=ctx, cli_args=[*common, "-p", f"profile:={a.profile}", "-p",
                                                     f"body_config:={seq / 'body.yaml'}",
                                                     # the bag's stamps are not on this clock: no clamp warning a frame
                                                     "-p", "max_latency:=1e9"])
        nodes = {**{f"segmenter_{c}": n for c, n in segs.items()}, "fusion": fusion, "tracker": tracker}
        for n in nodes.values():
            n.worker.stop()
        for n in segs.values():
            n.worker = SyncWorker(n._segment)
            n.pub_points = Capture(n.pub_points)
        fusion.worker = SyncWorker(fusion._fuse)
        fusion.pub = Capture(fusion.pub)
        tracker.worker = SyncWorker(tracker._track)
        cpu = {k: 0.0 for k in nodes}
        seg_cb = {c: {cb.__name__: cb for cb in n._callbacks} for c, n in segs.items()}
        fusion_cb = dict(zip(CAMERAS, fusion._callbacks))
        prof = cProfile.Profile(time.thread_time) if a.cprofile else None  # CPU, not wall: robust to load

        def timed(name, fn, data, cls):
            t = time.thread_time()
            on = prof is not None and measuring and (not a.cprofile_stages or name in a.cprofile_stages)
            if on:
                prof.enable()
            fn(deserialize_message(data, cls) if a.typed else data)
            if on:
                prof.disable()
            if measuring:
                cpu[name] += time.thread_time() - t

        topics = {}
        for c in CAMERAS:
            topics[f"/{c}/sd/camera_info"] = (c, "on_info", CameraInfo)
            topics[f"/{c}/sd/image_depth_rect"] = (c, "on_depth", Image)
            topics[f"/{c}/sd/image_color_rect"] = (c, "on_colour", Image)
        warm, n_frames, measuring = 10, a.frames, False
        counts0: dict = {}
        depth_seen = 0
        with SynthBagReader(seq / "bag") as reader:
            for rec in reader.raw_messages(list(topics)):
                c, cb, cls = topics[rec.topic]
                if cb == "on_depth" and c == CAMERAS[0]:
                    depth_seen += 1
                    if depth_seen == warm + 1:
                        measuring = True
                        counts0 = {"seg": {k: len(n.segment_cpu_ms) for k, n in segs.items()},
                                   "seg_cpu": {k: sum(n.segment_cpu_ms) for k, n in segs.items()},
                                   "fused": fusion.sets.count, "fuse_cpu": sum(fusion.fuse_cpu_ms),
                                   "fuse_n": len(fusion.fuse_cpu_ms), "tracked": tracker.rate.count}
                    if depth_seen > warm + n_frames:
                        break
                timed(f"segmenter_{c}", seg_cb[c][cb], rec.data, cls)
                # what a segmenter published goes to fusion at once (as bytes: the transport)
                wire = (lambda m: m if isinstance(m, bytes) else serialize_message(m))  # noqa: E731
                for c2, n in segs.items():
                    for data in n.pub_points.sent:
                        timed("fusion", fusion_cb[c2], wire(data), PointCloud2)
                    n.pub_points.sent.clear()
                for data in fusion.pub.sent:
                    timed("tracker", tracker.callback, wire(data), PointCloud2)
                fusion.pub.sent.clear()
        # per node: outputs in the measured part, CPU per output, the core's part
        out: dict = {"benchmark": "stage_profile", "sequence": seq.name, "profile": a.profile, "frames": n_frames,
                     "loadavg": [round(x, 2) for x in os.getloadavg()], "unit": "ms of thread CPU per output",
                     "stages": {}}
        for c, n in segs.items():
            k = f"segmenter_{c}"
            outs = len(n.segment_cpu_ms) - counts0["seg"][c]  # (the deque holds 100: more than warm + frames)
            core = (sum(n.segment_cpu_ms) - counts0["seg_cpu"][c]) / max(outs, 1)
            out["stages"][k] = _stage(cpu[k], outs, core)
        fused = fusion.sets.count - counts0["fused"]
        fl = list(fusion.fuse_cpu_ms)[-fused:] if fused else []
        out["stages"]["fusion"] = _stage(cpu["fusion"], fused, sum(fl) / max(len(fl), 1))
        tracked = tracker.rate.count - counts0["tracked"]
        tl = tracker.window_step_cpu[-tracked:] if tracked else []
        out["stages"]["tracker"] = st = _stage(cpu["tracker"], tracked, sum(tl) / max(len(tl), 1))
        el = getattr(tracker, "window_envelope_cpu", [])[-tracked:] if tracked else []
        if el:  # the envelope geometry is core code too (tracker/envelope.py): the ratio with it
            st["envelope_cpu_ms"] = round(sum(el) / len(el), 2)
            st["node_over_step_and_envelope"] = round(st["cpu_ms_per_output"] / (st["core_cpu_ms"] + st["envelope_cpu_ms"]), 2)
        print(json.dumps(out, indent=1))
        if prof is not None:
            s = io.StringIO()
            pstats.Stats(prof, stream=s).sort_stats(a.sort).print_stats(a.cprofile)
            print(s.getvalue(), file=sys.stderr)
    finally:
        rclpy.try_shutdown(context=ctx)
    return 0


def _stage(cpu_s: float, outputs: int, core_ms: float) -> dict:
    per = 1000.0 * cpu_s / max(outputs, 1)
    return {"outputs": outputs, "cpu_ms_per_output": round(per, 2), "core_cpu_ms": round(core_ms, 2),
            "glue_ms": round(per - core_ms, 2), "glue_over_core": round(per / core_ms, 2) if core_ms > 0 else None}


if __name__ == "__main__":
    sys.exit(main())
