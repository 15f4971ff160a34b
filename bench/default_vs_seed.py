"""The default profile against the seed on the synthetic 5six dataset, side by side in one run
(issue 6's table). Prints JSON (and Markdown tables with --markdown).

    .venv/bin/python bench/default_vs_seed.py [--subjects 1-5] [--actions 1-6] [--latency S] [--markdown]
                                              [--body mesh|capsules] [--realism thesis|clean] [--frames N]

``--body`` / ``--realism``: the data (default: the defaults, the skinned mesh and ``thesis``;
``--body capsules --realism clean`` is the renderer before issue 12). ``--frames``: at most N
frames of each sequence.

Reads the fused clouds cached by bench/table_4_2.py (.cache/fused; detects what is missing). The
seed starts at each sequence's hand-measured start frame with its body config; the default gets
no body config and starts with the sequence. Both are scored from 1 s after their start, with
the containment of their envelopes at ``--latency`` (default 0) and a 0.3 s horizon.
"""

import argparse
import json

from cached import cached_dataset
from fivesix_tracking.cli import _parse_ids
from fivesix_tracking.evaluation import score, track_sequence
from fivesix_tracking.synth.dataset import ACTIONS
from fivesix_tracking.synth.realism import DEFAULT_REALISM, LEVELS
from fivesix_tracking.synth.workcell import BODIES, DEFAULT_BODY
from fivesix_tracking.synth.subjects import SUBJECTS

KEYS = ("frames", "accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate", "containment",
        "containment_predicted", "envelope_radius_mm", "envelope_radius_predicted_mm", "ms_per_frame")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"))
    ap.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"))
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--latency", type=float, default=0.0)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--body", choices=BODIES, help=f"the person (default {DEFAULT_BODY})")
    ap.add_argument("--realism", choices=sorted(LEVELS), help=f"sensor effects (default {DEFAULT_REALISM})")
    ap.add_argument("--frames", type=int, help="at most this many frames of each sequence")
    a = ap.parse_args()
    datas = cached_dataset(a.subjects, a.actions, a.cache, frames=a.frames, body=a.body, realism=a.realism)
    out = {"benchmark": "default_vs_seed", "sequences": len(datas), "latency_s": a.latency,
           "body": a.body or DEFAULT_BODY, "realism": a.realism or DEFAULT_REALISM,
           "subjects": a.subjects, "actions": a.actions, "frames_max": a.frames, "profiles": {}}
    for profile in ("seed", "default"):
        r = score(datas, [track_sequence(d, profile) for d in datas], envelope={"latency_s": a.latency})
        out["profiles"][profile] = {**{k: r.get(k) for k in KEYS},
                                    "per_action": {k: v["accuracy_10cm"] for k, v in r["per_action"].items()},
                                    "per_joint": {k: v["accuracy_10cm"] for k, v in r["per_joint"].items()}}
    print(json.dumps(out, indent=1))
    if a.markdown:
        p = out["profiles"]

        def f(v, fmt):
            return "-" if v is None else format(v, fmt)
        print("\n| profile | A@10cm | E (mm) | miss | false | containment (R mm) | predicted 0.3 s (R mm) | ms/frame |")
        print("|---|---|---|---|---|---|---|---|")
        for k, v in p.items():
            print(f"| {k} | {f(v['accuracy_10cm'], '.4f')} | {f(v['mean_error_mm'], '.1f')} | "
                  f"{f(v['miss_rate'], '.4f')} | {f(v['false_rate'], '.4f')} | {f(v['containment'], '.4f')} "
                  f"({f(v['envelope_radius_mm'], '.0f')}) | {f(v['containment_predicted'], '.4f')} "
                  f"({f(v['envelope_radius_predicted_mm'], '.0f')}) | {f(v['ms_per_frame'], '.1f')} |")
        acts = sorted(p["seed"]["per_action"])
        print("\n| profile | " + " | ".join(f"action {x}" for x in acts) + " | "
              + " | ".join(sorted(p["seed"]["per_joint"])) + " |")
        print("|---|" + "---|" * (len(acts) + len(p["seed"]["per_joint"])))
        for k, v in p.items():
            print(f"| {k} | " + " | ".join(f"{v['per_action'][x]:.3f}" for x in acts) + " | "
                  + " | ".join(f"{v['per_joint'][j]:.3f}" for j in sorted(v["per_joint"])) + " |")


if __name__ == "__main__":
    main()
