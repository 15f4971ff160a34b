"""The capsule body against the skinned mesh body (issue 12): the same sequences rendered with
each, detection and both trackers scored side by side. Prints JSON (and Markdown with --markdown).

    .venv/bin/python bench/body_compare.py [--subjects 1,2] [--actions 1-6] [--frames N]
        [--detection-frames N] [--markdown]

Fused clouds are cached per body (.cache/fused; the key holds the body). The detection scores
(``fivesix eval --stage detection``: segmentation IoU against the label images, fused points
within 3 cm of the true arm surface, arm surface coverage) render the sequences once more, so
``--detection-frames`` caps them separately.
"""

import argparse
import json
import sys

from cached import cached_variants
from fivesix_tracking.cli import _parse_ids
from fivesix_tracking.evaluation import detection_scores_sequence, score, summarise_detection, track_sequence
from fivesix_tracking.synth.dataset import ACTIONS, dataset
from fivesix_tracking.synth.subjects import SUBJECTS
from fivesix_tracking.synth.workcell import BODIES

KEYS = ("frames", "accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate", "containment")


def _seqs(body, subjects, actions, frames):
    seqs = dataset(subjects=subjects, actions=actions)
    for s in seqs:
        s.body = body
        if frames:
            s.n_frames = min(s.n_frames, frames)
    return seqs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"), default=(1, 2))
    ap.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"))
    ap.add_argument("--frames", type=int, help="at most this many frames a sequence (tracking)")
    ap.add_argument("--detection-frames", type=int, default=20, help="frames a sequence for detection scores (0: none)")
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    out = {"benchmark": "body_compare", "subjects": list(a.subjects), "bodies": {}}
    for body in BODIES:
        datas = [v[0] for v in cached_variants(_seqs(body, a.subjects, a.actions, a.frames), [None], a.cache)]
        res = {"render_ms_per_frame": round(sum(d.stage_ms.get("render", 0.0) for d in datas) / max(len(datas), 1), 1)}
        for profile in ("seed", "default"):
            r = score(datas, [track_sequence(d, profile) for d in datas])
            res[profile] = {**{k: r.get(k) for k in KEYS},
                            "per_action": {k: v["accuracy_10cm"] for k, v in r["per_action"].items()}}
        if a.detection_frames:
            rows = []
            for seq in _seqs(body, a.subjects, a.actions, a.detection_frames):
                rows += detection_scores_sequence(seq)
                print(f"{seq.name} ({body}): detection scored", file=sys.stderr, flush=True)
            d = summarise_detection(rows)
            res["detection"] = {k: d[k] for k in ("frames", "fused_within_3cm", "arm_surface_coverage")}
            res["detection"]["iou"] = {c: v.get("iou") for c, v in d["cameras"].items()}
        out["bodies"][body] = res
    print(json.dumps(out, indent=1))
    if a.markdown:
        def f(v, fmt=".4f"):
            return "-" if v is None else format(v, fmt)
        print("\n| body | profile | A@10cm | E (mm) | miss | false | containment |")
        print("|---|---|---|---|---|---|---|")
        for body, r in out["bodies"].items():
            for p in ("seed", "default"):
                v = r[p]
                print(f"| {body} | {p} | {f(v['accuracy_10cm'])} | {f(v['mean_error_mm'], '.1f')} | "
                      f"{f(v['miss_rate'])} | {f(v['false_rate'])} | {f(v['containment'])} |")
        if a.detection_frames:
            print("\n| body | fused within 3 cm | arm surface coverage | IoU per camera |")
            print("|---|---|---|---|")
            for body, r in out["bodies"].items():
                d = r["detection"]
                ious = " ".join(f"{c[-1]}:{f(v, '.3f')}" for c, v in d["iou"].items())
                print(f"| {body} | {f(d['fused_within_3cm'])} | {f(d['arm_surface_coverage'])} | {ious} |")


if __name__ == "__main__":
    main()
