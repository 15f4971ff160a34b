"""Why the seed profile scores below the thesis on the synthetic 5six dataset: the seed tracker
(50 particles, 0.2 rad) with one of its inputs made ideal at a time. Prints JSON.

    .venv/bin/python bench/seed_ablation.py [--subjects 1-5] [--actions 1-6] [--markdown]

Reads the fused clouds bench/table_4_2.py caches in .cache/fused (and detects what is missing).
Rows:
  seed                      the thesis configuration (hand-measured torso, 27 cm bones)
  true torso                chest, neck, head and shoulders from the ground truth at the start frame
  true bones                each subject's own upper arm and forearm length instead of 27 cm
  true torso + bones        both
  every 10th frame          seed, scored on one frame in ten (the thesis's labelled frames)
  slow motion (1 of 2 sets) seed on every other fused set, i.e. twice the motion between frames
                            (the opposite direction: how much inter-frame motion costs)
Each is a diagnosis, not a tracker: none of them is available to a real tracker.
"""

import argparse
import json
import sys
from dataclasses import replace

import numpy as np

from fivesix_tracking.cli import _parse_ids
from cached import cached_dataset
from fivesix_tracking.evaluation import SequenceData, score, track_sequence
from fivesix_tracking.synth.dataset import ACTIONS
from fivesix_tracking.synth.subjects import SUBJECTS
from fivesix_tracking.tracker.body_config import BodyConfig


def true_body(d: SequenceData) -> BodyConfig:
    i = int(np.argmin(np.abs(d.gt_t - d.body.start_t)))
    b = BodyConfig.from_joints(d.gt_joints[i], subject=d.body.subject, error_m=0.0)
    return replace(b, start_t=d.body.start_t)


def every_other_set(d: SequenceData) -> SequenceData:
    keep = np.arange(0, len(d.clouds), 2)
    return replace(d, set_stamps=d.set_stamps[keep], clouds=[d.clouds[i] for i in keep],
                   cameras_in_set=[d.cameras_in_set[i] for i in keep], fps=d.fps / 2)


def every_tenth_frame(d: SequenceData) -> SequenceData:
    keep = np.arange(0, len(d.gt_t), 10)
    return replace(d, gt_t=d.gt_t[keep], gt_stamp=d.gt_stamp[keep], gt_joints=d.gt_joints[keep],
                   gt_observed=d.gt_observed[keep], arm_surface=None)


def bones(d: SequenceData) -> dict:
    s = SUBJECTS[int(d.groups["subject"])]
    return {"upper_arm": float(s.upper_arm), "forearm": float(s.forearm)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"))
    ap.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"))
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    datas = cached_dataset(a.subjects, a.actions, a.cache)

    rows = {}

    def run(name, ds, per_seq_overrides=None):
        outs = [track_sequence(d, "seed", **(per_seq_overrides(d) if per_seq_overrides else {})) for d in ds]
        r = score(ds, outs)
        rows[name] = {"accuracy_10cm": r["accuracy_10cm"], "mean_error_mm": r["mean_error_mm"],
                      "miss_rate": r["miss_rate"], "frames": r["frames"],
                      "per_action": {k: v["accuracy_10cm"] for k, v in r["per_action"].items()}}
        print(f"{name}: A {r['accuracy_10cm']:.4f}", file=sys.stderr, flush=True)

    run("seed", datas)
    torso = [replace(d, body=true_body(d)) for d in datas]
    run("true torso", torso)
    run("true bones", datas, bones)
    run("true torso + bones", torso, bones)
    run("every 10th frame", [every_tenth_frame(d) for d in datas])
    run("every other set (2x motion per step)", [every_other_set(d) for d in datas])
    print(json.dumps({"benchmark": "seed_ablation", "sequences": len(datas), "rows": rows}, indent=1))
    if a.markdown:
        acts = sorted(next(iter(rows.values()))["per_action"])
        print("\n| seed with | A@10cm | E (mm) | miss | " + " | ".join(f"action {k}" for k in acts) + " |")
        print("|---|---|---|---|" + "---|" * len(acts))
        for k, v in rows.items():
            print(f"| {k} | {v['accuracy_10cm']:.4f} | {v['mean_error_mm']:.1f} | {v['miss_rate']:.4f} | "
                  + " | ".join(f"{v['per_action'][x]:.2f}" for x in acts) + " |")


if __name__ == "__main__":
    main()
