"""Thesis Table 4.2 and Figs. 4.22-4.24 on the synthetic 5six dataset, seed profile.

    .venv/bin/python bench/table_4_2.py [--subjects 1-5] [--actions 1-6] [--frames N] [--markdown]

Detection runs once per sequence (rendered in memory, cached in .cache/fused with every
camera's own cloud as well); the twelve tracker configurations (particles 10/30/50 x motion
noise 0.01/0.1/0.2/0.3 rad) run on the merged clouds, and the best thesis model (50, 0.2) on each
camera's cloud alone. Prints one JSON object (and Markdown tables with --markdown).
"""

import argparse
import json
import sys
import time

from fivesix_tracking.cli import _parse_ids
from cached import cached_dataset
from fivesix_tracking.evaluation import score, track_sequence
from fivesix_tracking.synth.dataset import ACTIONS
from fivesix_tracking.synth.subjects import SUBJECTS

THESIS = {  # thesis Table 4.2: (error mm, accuracy) for particles 10/30/50
    0.01: ((164.84, 0.3191), (146.22, 0.3780), (147.55, 0.3849)),
    0.1: ((78.68, 0.7682), (76.03, 0.8271), (65.82, 0.8617)),
    0.2: ((80.04, 0.7969), (79.03, 0.8481), (56.99, 0.9116)),
    0.3: ((66.39, 0.8747), (96.74, 0.7018), (71.15, 0.8557)),
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"))
    ap.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"))
    ap.add_argument("--frames", type=int)
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--profile", default="seed")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    t0 = time.perf_counter()
    datas = cached_dataset(a.subjects, a.actions, a.cache, frames=a.frames)
    detect_s = time.perf_counter() - t0
    grid = []
    for noise in (0.01, 0.1, 0.2, 0.3):
        for i, n in enumerate((10, 30, 50)):
            r = score(datas, [track_sequence(d, a.profile, particles=n, sigma_el=noise, sigma_az=noise) for d in datas])
            grid.append({"particles": n, "noise": noise, "mean_error_mm": r["mean_error_mm"],
                         "accuracy_10cm": r["accuracy_10cm"], "miss_rate": r["miss_rate"],
                         "false_rate": r["false_rate"], "thesis_error_mm": THESIS[noise][i][0],
                         "thesis_accuracy": THESIS[noise][i][1]})
            print(f"grid {n} {noise}: A {r['accuracy_10cm']:.4f}", file=sys.stderr, flush=True)
    best = score(datas, [track_sequence(d, a.profile) for d in datas])
    cams = {"merged": {k: best[k] for k in ("accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate")}}
    for cam in sorted(datas[0].singles):
        singles = [d.single_camera(cam) for d in datas]
        r = score(singles, [track_sequence(d, a.profile) for d in singles])
        cams[cam] = {k: r[k] for k in ("accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate")}
    out = {"benchmark": "table_4_2", "profile": a.profile, "sequences": len(datas), "frames": best["frames"],
           "detect_s": round(detect_s, 1), "grid": grid, "cameras": cams,
           "per_action": {k: v["accuracy_10cm"] for k, v in best["per_action"].items()},
           "per_joint": {k: v["accuracy_10cm"] for k, v in best["per_joint"].items()},
           "frames_without_output": best["frames_without_output"], "tracker_ms_per_frame": best["ms_per_frame"],
           "stage_ms": best["stage_ms"]}
    print(json.dumps(out, indent=1))
    if a.markdown:
        print("\n| noise (rad) | 10 particles E / A | 30 particles E / A | 50 particles E / A |\n|---|---|---|---|")
        for noise in (0.01, 0.1, 0.2, 0.3):
            row = [g for g in grid if g["noise"] == noise]
            cells = [f"{g['mean_error_mm']:.1f} mm / {g['accuracy_10cm']:.4f} (thesis {g['thesis_error_mm']:.1f} / "
                     f"{g['thesis_accuracy']:.4f})" for g in row]
            print(f"| {noise} | " + " | ".join(cells) + " |")
        print("\n| input cloud | A@10cm | E (mm) | miss rate |\n|---|---|---|---|")
        for k, v in cams.items():
            print(f"| {k} | {v['accuracy_10cm']:.4f} | {v['mean_error_mm']:.1f} | {v['miss_rate']:.4f} |")


if __name__ == "__main__":
    main()
