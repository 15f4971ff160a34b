"""The default tracker where the 5six recordings do not take it (issue 6): with one of the four
cameras removed, and on bodies whose bone lengths lie outside the five subjects'. Prints JSON
(a Markdown table with --markdown), the seed beside the default in the same run.

    .venv/bin/python bench/robustness.py [--removed] [--bodies] [--subjects 1-5] [--actions 1-6] [--markdown]

--removed: all 30 sequences (or the ones chosen) detected four more times, each time without one
camera (the fusion of the other three), scored as ``fivesix eval`` scores.
--bodies: two extra bodies doing the six actions: ``ua24`` (1.52 m, upper arm 0.24 m, forearm
0.21 m, otherwise subject 2's girth and station) and ``ua36`` (1.90 m, upper arm 0.36 m,
forearm 0.30 m, subject 3's); each scored with the bone lengths the default settled on.
Fused clouds are cached in .cache/fused (a first run renders and detects: about 15 minutes for
--removed, 5 for --bodies on the 2-core machine).
"""

import argparse
import json
import sys

import numpy as np

from cached import cached_variants
from fivesix_tracking.cli import _parse_ids
from fivesix_tracking.evaluation import score, track_sequence
from fivesix_tracking.synth.actions import action_motion
from fivesix_tracking.synth.dataset import ACTIONS, STREET_CLOTHES_ACTION, dataset
from fivesix_tracking.synth.subjects import SUBJECTS, make_subject
from fivesix_tracking.synth.workcell import Sequence

CAMERAS = ("kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4")
EXTRA_BODIES = {"ua24": dict(id=224, height=1.52, upper_arm=0.24, forearm=0.21, base=2),
                "ua36": dict(id=236, height=1.90, upper_arm=0.36, forearm=0.30, base=3)}
KEYS = ("frames", "accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate", "ms_per_frame")


def extra_sequences(name: str, actions) -> list[Sequence]:
    b = EXTRA_BODIES[name]
    base = SUBJECTS[b["base"]]
    subj = make_subject(b["id"], b["height"], upper_arm=b["upper_arm"], forearm=b["forearm"], girth=base.girth,
                        station=base.station)
    seqs = []
    for a in actions:
        seed = 7000 + 10 * b["id"] + a
        motion = action_motion(subj, a, fps=5.0, seed=seed)
        n = int(round(motion.duration * 5.0)) + 1
        seqs.append(Sequence(subj, motion, n, fps=5.0, street_clothes=a == STREET_CLOTHES_ACTION, seed=seed,
                             name=f"{name}_a{a}", meta={"subject": None, "action": a, "fps": 5.0, "body": name}))
    return seqs


def side_by_side(datas) -> dict:
    out = {}
    for profile in ("seed", "default"):
        tracks = [track_sequence(d, profile) for d in datas]
        r = score(datas, tracks, envelope={})
        out[profile] = {**{k: r.get(k) for k in KEYS + ("containment", "containment_predicted")},
                        "per_action": {k: v["accuracy_10cm"] for k, v in r["per_action"].items()}}
        if profile == "default":
            out[profile]["bones_mm"] = _bones(datas, tracks)
    return out


def _bones(datas, tracks) -> list:
    """The default's settled upper arm and forearm (median over the last half of each sequence's
    outputs, both sides) against the body's."""
    from fivesix_tracking.joints import L_ELBOW, L_SHOULDER, L_WRIST, R_ELBOW, R_SHOULDER, R_WRIST

    rows = []
    for d, t in zip(datas, tracks):
        J = np.array([r.joints for r in t.results[len(t.results) // 2:]])
        P = np.array([r.present for r in t.results[len(t.results) // 2:]])
        ua, fa = [], []
        for s, e, w in ((R_SHOULDER, R_ELBOW, R_WRIST), (L_SHOULDER, L_ELBOW, L_WRIST)):
            ok = P[:, e] & P[:, w]
            ua.extend(np.linalg.norm(J[ok, e] - J[ok, s], axis=1))
            fa.extend(np.linalg.norm(J[ok, w] - J[ok, e], axis=1))
        g = d.gt_joints[len(d.gt_joints) // 2]
        rows.append({"sequence": d.name, "upper_arm_mm": round(1000 * float(np.median(ua))) if ua else None,
                     "true_upper_arm_mm": round(1000 * float(np.linalg.norm(g[R_ELBOW] - g[R_SHOULDER]))),
                     "forearm_mm": round(1000 * float(np.median(fa))) if fa else None,
                     "true_forearm_mm": round(1000 * float(np.linalg.norm(g[R_WRIST] - g[R_ELBOW])))})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--removed", action="store_true")
    ap.add_argument("--bodies", action="store_true")
    ap.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"))
    ap.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"))
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    if not (a.removed or a.bodies):
        ap.error("choose --removed and/or --bodies")
    actions = a.actions or ACTIONS
    out = {"benchmark": "robustness", "runs": {}}
    if a.removed:
        sets = [[c for c in CAMERAS if c != gone] for gone in CAMERAS]
        per_seq = cached_variants(dataset(subjects=a.subjects, actions=actions), sets, a.cache)
        for k, gone in enumerate(CAMERAS):
            out["runs"][f"without {gone}"] = side_by_side([v[k] for v in per_seq])
            print(f"without {gone}: done", file=sys.stderr, flush=True)
    if a.bodies:
        for name in EXTRA_BODIES:
            datas = [v[0] for v in cached_variants(extra_sequences(name, actions), [None], a.cache)]
            out["runs"][f"body {name}"] = side_by_side(datas)
    print(json.dumps(out, indent=1))
    if a.markdown:
        print("\n| run | profile | A@10cm | E (mm) | miss | false | containment | predicted 0.3 s | "
              + " | ".join(f"action {x}" for x in actions) + " |")
        print("|---|---|---|---|---|---|---|---|" + "---|" * len(actions))
        for run, v in out["runs"].items():
            for p, r in v.items():
                print(f"| {run} | {p} | {r['accuracy_10cm']:.4f} | {r['mean_error_mm']:.1f} | {r['miss_rate']:.4f} | "
                      f"{r['false_rate']:.4f} | {r['containment']:.4f} | {r['containment_predicted']:.4f} | "
                      + " | ".join(f"{r['per_action'].get(str(x), float('nan')):.3f}" for x in actions) + " |")


if __name__ == "__main__":
    main()
