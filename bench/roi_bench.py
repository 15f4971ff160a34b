"""The segmentation core with and without the region of interest (issue 14). Prints JSON.

    .venv/bin/python bench/roi_bench.py [--subject 1 --action 1] [--fps 30] [--frames 60] [--repeat 3]

Renders the frames first (the default data: mesh body, realism ``thesis``; not timed), then per
camera runs two segmenters over them, one with ``roi.enabled`` and one without, frame by frame
in alternating order (so both see the same load), ``--repeat`` times; reports per camera the
median thread-CPU ms per frame of each (frame 0 left out), their ratio, how the ROI segmenter
took its frames (``window``, ``full``, ``fallback``), the windows' mean share of the image, and
how many frames' results differ between the two (masks, points, status: must be 0). The load
average is printed with it: on a shared machine compare the ratio, not the milliseconds.
"""

import argparse
import dataclasses
import json
import os
import time

import cv2
import numpy as np

from fivesix_tracking.detection.config import DetectionConfig
from fivesix_tracking.detection.segmenter import PersonSegmenter
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.rig import perturbed_extrinsics
from fivesix_tracking.synth.workcell import Workcell


def same(a, b) -> bool:
    """Whether two SegmentationResults are equal (masks, points, status)."""
    return (a.status == b.status and np.array_equal(a.mask, b.mask) and np.array_equal(a.robot_mask, b.robot_mask)
            and np.array_equal(a.points_cam, b.points_cam) and np.array_equal(a.robot_points, b.robot_points))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subject", type=int, default=1)
    ap.add_argument("--action", type=int, default=1)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    cv2.setNumThreads(1)
    seq = sequence(a.subject, a.action, fps=a.fps, n_frames=a.frames)
    wc = Workcell(seq)
    frames = [[(c.camera, c.depth, c.color, c.depth_time.stamp_ns if c.depth_time is not None else None)
               for c in f.cameras] for f in wc.frames()]
    ext = perturbed_extrinsics(wc.rig, seq.seed)
    mode = "background" if seq.street_clothes else "colour"
    out = {"sequence": seq.name, "fps": a.fps, "frames": len(frames), "mode": mode, "load_avg_start": os.getloadavg()[0],
           "cameras": {}}
    for cam in wc.rig:
        n = cam.name
        base = DetectionConfig.for_camera(n, T_world_cam=ext[n])
        cfgs = {on: dataclasses.replace(base, roi=dataclasses.replace(base.roi, enabled=on)) for on in (True, False)}
        ms = {True: [], False: []}
        diffs, area, counts = 0, [], None
        for rep in range(a.repeat):
            segs = {on: PersonSegmenter(cfgs[on], cam.intrinsics, mode, T_world_cam=ext[n], camera=n) for on in cfgs}
            for i, f in enumerate(frames):
                item = next((x for x in f if x[0] == n), None)
                if item is None or item[3] is None:  # the camera dropped this frame
                    continue
                _, depth, colour, stamp = item
                res = {}
                for on in ((True, False) if i % 2 == 0 else (False, True)):
                    if on:
                        win = segs[on].roi.window(stamp)
                        area.append(1.0 if win is None else win[2] * win[3] / depth.size)
                    c0 = time.thread_time()
                    res[on] = segs[on].segment(depth, colour, stamp_ns=stamp)
                    if i > 0:
                        ms[on].append(1000.0 * (time.thread_time() - c0))
                if rep == 0 and not same(res[True], res[False]):
                    diffs += 1
            counts = segs[True].roi_counts
        med = {on: float(np.median(v)) for on, v in ms.items()}
        out["cameras"][n] = {"roi_ms": round(med[True], 2), "full_ms": round(med[False], 2),
                             "ratio": round(med[True] / med[False], 3), "roi_counts": counts,
                             "window_share_of_image": round(float(np.mean(area)), 3), "frames_differing": diffs}
    out["load_avg_end"] = os.getloadavg()[0]
    r = [c["ratio"] for c in out["cameras"].values()]
    out["mean_ratio"] = round(float(np.mean(r)), 3)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
