"""Render-time benchmark of the synthetic workcell: prints JSON.

    .venv/bin/python bench/render_bench.py [--frames N] [--subject S --action A] [--body B] [--size] [--realism L]
                                           [--camera-workers K]

Reports ms per four-camera frame (total and per stage) after a warm-up frame (numba compile),
and with --size the bag bytes per frame with and without points (one short sequence written to
a temporary directory) and the projected size of the whole 5six dataset (2398 frames).
``cpu_ms_per_frame`` is the process CPU time per frame (all threads): on a shared machine it
moves less with the load than the wall time does.
"""

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

import numba

from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.output import write_sequence
from fivesix_tracking.synth.workcell import Workcell


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--subject", type=int, default=1)
    ap.add_argument("--action", type=int, default=2)
    ap.add_argument("--size", action="store_true")
    ap.add_argument("--body", choices=("capsules", "mesh"), default=None, help="default: the dataset's")
    ap.add_argument("--realism", help="synth.realism level (default: realism.DEFAULT_REALISM)")
    ap.add_argument("--camera-workers", type=int, default=None,
                    help="cameras rendered at once (Workcell.camera_workers; default: one per numba thread)")
    a = ap.parse_args()

    def seq(n):
        s = sequence(a.subject, a.action, n_frames=n)
        s.realism = a.realism
        return s if a.body is None else dataclasses.replace(s, body=a.body)

    wc = Workcell(seq(a.frames + 1), camera_workers=a.camera_workers)
    it = wc.frames()
    next(it)  # warm-up: numba compile / cache load
    wc.stage_s.clear()
    wc.substage_s.clear()
    t0 = time.perf_counter()
    c0 = time.process_time()
    n = sum(1 for _ in it)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    out = {
        "benchmark": "render",
        "sequence": wc.seq.name,
        "body": wc.seq.body,
        "cameras": len(wc.rig),
        "frames": n,
        "realism": wc.realism.name,
        "ms_per_frame": round(1000 * wall / n, 1),
        "cpu_ms_per_frame": round(1000 * cpu / n, 1),
        "stage_ms_per_frame": {k: round(1000 * v / n, 1) for k, v in sorted(wc.stage_s.items())},
        "substage_ms_per_frame": {k: round(1000 * v / n, 1) for k, v in sorted(wc.substage_s.items())},
        "numba_threads": numba.get_num_threads(),
        "camera_workers": wc.camera_workers,
        "target_ms_per_frame": 150,
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
    if a.size:
        with tempfile.TemporaryDirectory() as d:
            k = min(a.frames, 10)
            s_np = write_sequence(Workcell(seq(k)), Path(d) / "np", points=False)
            s_p = write_sequence(Workcell(seq(k)), Path(d) / "p", points=True)
        out["bag_mb_per_frame_no_points"] = round(s_np["bag_bytes"] / k / 1e6, 2)
        out["bag_mb_per_frame_with_points"] = round(s_p["bag_bytes"] / k / 1e6, 2)
        out["dataset_5six_gb_no_points"] = round(s_np["bag_bytes"] / k * 2398 / 1e9, 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
