"""Tracker speed: ms per frame (four filters) for 10, 50 and 200 particles a filter, on fused
clouds of the synthetic dataset. Prints JSON.

    .venv/bin/python bench/tracker_bench.py [--subject S --action A] [--frames N]

The fused clouds are computed first (not timed); each configuration then tracks the same
clouds; median and p90 per frame after the first (numba warm-up), as wall time and as the
process's CPU time (``cpu_ms_per_frame``: on a shared machine the wall time also counts the waits
for a core). Target (issue 4): under 2 ms a frame for four filters of 50 particles.
"""

import argparse
import json
import os
import time

import numpy as np

from fivesix_tracking.evaluation import detect_sequence
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.tracker import build_tracker, make_config


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subject", type=int, default=1)
    ap.add_argument("--action", type=int, default=2)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--profile", default="seed")
    a = ap.parse_args()
    data = detect_sequence(sequence(a.subject, a.action, n_frames=a.frames))
    out = {"benchmark": "tracker", "profile": a.profile, "sequence": data.name, "frames": len(data.clouds),
           "cloud_points_median": int(np.median([len(c) for c in data.clouds])), "ms_per_frame": {},
           "cpu_ms_per_frame": {}, "target_ms_50_particles": 2.0}
    for n in (10, 50, 200):
        tr = build_tracker(data.body, make_config(a.profile, particles=n))
        ms, cpu = [], []
        for i, (stamp, cloud) in enumerate(zip(data.set_stamps, data.clouds)):
            t0, c0 = time.perf_counter(), time.process_time()
            tr.step(cloud, int(stamp))
            if i > 0:
                ms.append(1000 * (time.perf_counter() - t0))
                cpu.append(1000 * (time.process_time() - c0))
        for key, v in (("ms_per_frame", ms), ("cpu_ms_per_frame", cpu)):
            out[key][str(n)] = {"median": round(float(np.median(v)), 2), "p90": round(float(np.percentile(v, 90)), 2)}
    # the default profile's joint predictor alone (its Kalman filters): one update + one 0.3 s prediction
    from fivesix_tracking.joints import N_JOINTS
    from fivesix_tracking.tracker.prediction import JointPredictor

    pred = JointPredictor()
    z = data.gt_joints[:, :N_JOINTS]
    t0 = time.perf_counter()
    for i in range(2000):
        pred.update(i * 33_333_333, z[i % len(z)], np.ones(N_JOINTS, bool))
        pred.predict(0.3)
    out["predictor_us_per_update"] = round(1e6 * (time.perf_counter() - t0) / 2000, 1)
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
