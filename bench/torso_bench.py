"""The default tracker's torso estimate against the ground truth, sequence by sequence, beside the
arm accuracy it gives (issue 6: the torso is where the default loses most). Prints JSON (one row
per sequence and the totals; a table with --markdown).

    .venv/bin/python bench/torso_bench.py [--subjects 1-5] [--actions 1-6] [--frames N] [--true-torso]

Per sequence: the median and 90th percentile of the chest and shoulder errors (mm) and of the
yaw error (deg), the share of frames with a shoulder more than 5 cm off, the height, shoulder
width and bone lengths the tracker settled on against the subject's, and the arm accuracy at
10 cm and mean error of the same run (scored as ``fivesix eval`` scores: from 1 s on).
``--true-torso``: the tracker is given the ground-truth chest, neck, head and shoulders of every
frame and the subject's bone lengths (what the arm stage reaches with a perfect torso).
Reads the fused clouds cached by bench/table_4_2.py (.cache/fused; detects what is missing).
"""

import argparse
import json
import math
from dataclasses import replace

import numpy as np

from cached import cached_dataset
from fivesix_tracking.cli import _parse_ids
from fivesix_tracking.evaluation import SequenceData, score, track_sequence
from fivesix_tracking.joints import CHEST, L_SHOULDER, NECK, R_SHOULDER
from fivesix_tracking.synth.dataset import ACTIONS
from fivesix_tracking.synth.subjects import SUBJECTS
from fivesix_tracking.tracker import default_tracker as dt
from fivesix_tracking.tracker.body_config import BodyConfig
from fivesix_tracking.tracker.config import make_config
from fivesix_tracking.tracker.prediction import JointPredictor
from fivesix_tracking.tracker.torso import TorsoTracker
from fivesix_tracking.tracker.torso_source import FixedTorsoState


def true_yaw(j: np.ndarray) -> float:
    """The heading of the shoulder line's normal (the convention of TorsoState.yaw)."""
    left = j[L_SHOULDER] - j[R_SHOULDER]
    return math.atan2(-left[0], left[1])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class Recording:
    """A torso source that passes a TorsoTracker's states through and keeps them."""

    def __init__(self) -> None:
        self.inner = TorsoTracker()
        self.states: list = []

    def update(self, cloud, stamp_ns, arm_points=None):
        s = self.inner.update(cloud, stamp_ns, arm_points)
        self.states.append((int(stamp_ns), s))
        return s

    def reset(self) -> None:
        self.inner.reset()
        self.states = []


class TrueTorso:
    """A torso source answering the ground truth of the frame nearest each stamp."""

    def __init__(self, d: SequenceData) -> None:
        self.d = d
        s = SUBJECTS[int(d.groups["subject"])]
        self.bones = dict(upper_arm=float(s.upper_arm), forearm=float(s.forearm),
                          arm_radius=float(s.upper_arm_radius))

    def update(self, cloud, stamp_ns, arm_points=None):
        i = int(np.argmin(np.abs(self.d.gt_stamp - int(stamp_ns))))
        return FixedTorsoState(BodyConfig.from_joints(self.d.gt_joints[i]), **self.bones)

    def reset(self) -> None:
        pass


def torso_rows(d: SequenceData, states: list) -> dict:
    """Errors of the recorded states against the nearest ground-truth frame."""
    rows = []
    last = None
    for stamp, s in states:
        if s is None:
            continue
        last = s
        i = int(np.argmin(np.abs(d.gt_stamp - stamp)))
        if d.gt_t[i] < 1.0:
            continue  # scored as the arms are: from 1 s on
        j = d.gt_joints[i]
        rows.append((1000 * np.linalg.norm(s.chest - j[CHEST]),
                     1000 * np.linalg.norm(s.right_shoulder - j[R_SHOULDER]),
                     1000 * np.linalg.norm(s.left_shoulder - j[L_SHOULDER]),
                     1000 * np.linalg.norm(s.neck - j[NECK]),
                     math.degrees(abs(float(wrap(s.yaw - true_yaw(j)))))))
    if not rows:
        return {"frames": 0}
    r = np.array(rows)
    sh = np.concatenate([r[:, 1], r[:, 2]])
    subj = SUBJECTS[int(d.groups["subject"])]
    return {"frames": len(r), "chest_mm": round(float(np.median(r[:, 0])), 1),
            "shoulder_mm": round(float(np.median(sh)), 1), "shoulder_p90_mm": round(float(np.percentile(sh, 90)), 1),
            "shoulder_over_5cm": round(float(np.mean(sh > 50)), 3),
            "neck_mm": round(float(np.median(r[:, 3])), 1),
            "yaw_deg": round(float(np.median(r[:, 4])), 1), "yaw_p90_deg": round(float(np.percentile(r[:, 4], 90)), 1),
            "d_height_mm": round(1000 * (last.height - subj.height)),
            "d_shoulder_width_mm": round(1000 * (last.shoulder_width - subj.shoulder_width)),
            "d_upper_arm_mm": round(1000 * (last.upper_arm - subj.upper_arm)) if last.upper_arm else None,
            "d_forearm_mm": round(1000 * (last.forearm - subj.forearm)) if last.forearm else None}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"))
    ap.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"))
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--frames", type=int, help="the first N sets of each sequence only")
    ap.add_argument("--true-torso", action="store_true")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    run(cached_dataset(a.subjects, a.actions, a.cache), a.frames, a.true_torso, a.markdown)


def first_sets(d: SequenceData, n: int) -> SequenceData:
    """``d`` cut to its first ``n`` fused sets and the ground truth up to the last of them."""
    gt = d.gt_stamp <= d.set_stamps[:n][-1]
    return replace(d, set_stamps=d.set_stamps[:n], clouds=d.clouds[:n], cameras_in_set=d.cameras_in_set[:n],
                   gt_t=d.gt_t[gt], gt_stamp=d.gt_stamp[gt], gt_joints=d.gt_joints[gt], gt_observed=d.gt_observed[gt],
                   arm_surface=None)


def run(datas: list, frames: int | None = None, true_torso: bool = False, markdown: bool = False) -> dict:
    """Track ``datas`` with the default tracker and print (and return) the rows and summary."""
    if frames:
        datas = [first_sets(d, frames) for d in datas]
    seqs, outs = [], []
    for d in datas:
        source = TrueTorso(d) if true_torso else Recording()
        o = track_sequence(d, "default", tracker=dt.DefaultTracker(make_config("default"), source, JointPredictor))
        outs.append(o)
        arms = score([d], [o], envelope=False)
        row = {"sequence": d.name, "accuracy_10cm": arms["accuracy_10cm"], "mean_error_mm": arms["mean_error_mm"],
               "ms_per_frame": o.ms_per_frame}
        if not true_torso:
            row.update(torso_rows(d, source.states))
        seqs.append(row)
        print(json.dumps(row), flush=True)
    total = score(datas, outs, envelope=False)
    summary = {k: total[k] for k in ("accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate", "ms_per_frame")}
    summary["per_action"] = {k: v["accuracy_10cm"] for k, v in total["per_action"].items()}
    if not true_torso:
        for k in ("chest_mm", "shoulder_mm", "shoulder_p90_mm", "shoulder_over_5cm", "yaw_deg", "yaw_p90_deg"):
            summary[k] = round(float(np.mean([r[k] for r in seqs if k in r])), 3)
    out = {"benchmark": "torso", "true_torso": true_torso, "frames": frames, "summary": summary, "sequences": seqs}
    print(json.dumps({k: v for k, v in out.items() if k != "sequences"}, indent=1))
    if markdown:
        keys = [k for k in seqs[0] if k != "sequence"]
        print("\n| sequence | " + " | ".join(keys) + " |\n|---|" + "---|" * len(keys))
        for r in seqs:
            print(f"| {r['sequence']} | " + " | ".join(str(r.get(k)) for k in keys) + " |")
    return out


if __name__ == "__main__":
    main()
