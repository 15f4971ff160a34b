"""Detection speed: ms per camera frame for segmentation, per fused set for fusion. Prints JSON.

    .venv/bin/python bench/detection_bench.py [--subject S --action A] [--frames N]

Frames are rendered first (not timed), then each stage runs on them; medians and p90 over the
frames, per camera, after one warm-up frame (numba compile / cache load). Targets (issue 3):
segmentation under 8 ms a 512x424 frame, fusion of four clouds under 8 ms. Each figure is
given as wall time and as the process's CPU time (all its threads) (``*_cpu_ms``): on a shared machine the wall
time also counts the time the thread waited for a core.
"""

import argparse
import json
import os
import time

import cv2
import numpy as np

from fivesix_tracking.detection.segmenter import PersonSegmenter
from fivesix_tracking.fusion import CloudFusion, FusionConfig
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.rig import perturbed_extrinsics
from fivesix_tracking.synth.workcell import Workcell


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subject", type=int, default=3)
    ap.add_argument("--action", type=int, default=2)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--cv-threads", type=int, default=1,
                    help="OpenCV threads (default 1: a segmenter node is one of several processes on the cores)")
    a = ap.parse_args()
    cv2.setNumThreads(a.cv_threads)
    seq = sequence(a.subject, a.action, n_frames=a.frames + 1)
    wc = Workcell(seq)
    frames = list(wc.frames())
    ext = perturbed_extrinsics(wc.rig, seq.seed)
    mode = "background" if seq.street_clothes else "colour"
    segs = {c.name: PersonSegmenter(None, c.intrinsics, mode, T_world_cam=ext[c.name], camera=c.name) for c in wc.rig}
    fusion = CloudFusion(ext, FusionConfig())
    seg_ms = {c.name: [] for c in wc.rig}
    seg_cpu = {c.name: [] for c in wc.rig}
    fuse_ms, fuse_cpu, n_points = [], [], []
    for i, f in enumerate(frames):
        clouds = {}
        for cam in f.cameras:
            t0, c0 = time.perf_counter(), time.process_time()
            r = segs[cam.camera].segment(cam.depth, cam.color)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            if i > 0:
                seg_ms[cam.camera].append(1000 * dt)
                seg_cpu[cam.camera].append(1000 * dc)
            clouds[cam.camera] = r.points_cam
        t0, c0 = time.perf_counter(), time.process_time()
        fused = fusion.fuse(clouds)
        if i > 0:
            fuse_ms.append(1000 * (time.perf_counter() - t0))
            fuse_cpu.append(1000 * (time.process_time() - c0))
            n_points.append(sum(len(c) for c in clouds.values()))

    def stats(x):
        return {"median": round(float(np.median(x)), 2), "p90": round(float(np.percentile(x, 90)), 2)}

    print(json.dumps({
        "benchmark": "detection", "sequence": seq.name, "mode": mode, "frames": len(frames) - 1,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "segment_ms_per_camera_frame": {k: stats(v) for k, v in seg_ms.items()},
        "segment_cpu_ms_per_camera_frame": {k: stats(v) for k, v in seg_cpu.items()},
        "fuse_ms_per_set": stats(fuse_ms), "fuse_cpu_ms_per_set": stats(fuse_cpu), "points_into_fusion_median": int(np.median(n_points)),
        "points_out_of_fusion_last": int(len(fused.points)), "targets_ms": {"segment": 8, "fuse": 8},
    }, indent=1))


if __name__ == "__main__":
    main()
