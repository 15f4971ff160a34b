"""The default tracker against the seed on the real motion clips of ``../shared/motions`` (issue 11,
the tracker's development tool; the full issue-11 bench over motions, procedural set and rigs is
another). Per ``_wide`` clip on the default rig: accuracy at 10 cm, mean error, miss rate, the
torso's chest and shoulder errors (median over the scored frames), default beside seed. JSON on
stdout, Markdown tables with ``--markdown``.

    .venv/bin/python bench/motions_track.py [--half tune|report|all] [--frames N] [--markdown]

The split (never tune a constant to one clip, or to the clips it is reported on): the ``_wide``
clips sorted by name, the even positions (0, 2, 4, ...) are the *tune* half, the odd ones the
*report* half. Each clip is rendered with subject ``1 + position % 5`` (girth and clothes; the
bones are the clip's). Detection is cached in ``.cache/fused`` like the 5six benches
(``cached.py``). Skips with a message (exit 0) when ``/work/shared/motions`` (or
``$FIVESIX_MOTIONS``) is absent.
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from cached import cached_variants
from fivesix_tracking.evaluation import score, track_sequence
from fivesix_tracking.joints import CHEST, L_SHOULDER, R_SHOULDER
from fivesix_tracking.synth.dataset import sequence

MOTIONS = Path(os.environ.get("FIVESIX_MOTIONS", "/work/shared/motions"))
PROFILES = ("seed", "default")


def clips(half: str) -> list[tuple[int, Path]]:
    """(position, path) of the ``_wide`` clips of ``half`` (tune: even positions, report: odd)."""
    all_ = sorted(MOTIONS.glob("*_wide.csv"))
    return [(i, p) for i, p in enumerate(all_)
            if half == "all" or (half == "tune") == (i % 2 == 0)]


def torso_errors(data, out) -> dict:
    """Median chest and shoulder (both sides pooled) errors (mm) over the scored frames from 1 s
    on where the tracker reported the torso."""
    k = out.scored & (data.gt_t - data.gt_t[0] >= 1.0)
    e = out.est[k]
    g = data.gt_joints[k]
    chest = np.linalg.norm(e[:, CHEST] - g[:, CHEST], axis=1)
    sh = np.linalg.norm(e[:, [R_SHOULDER, L_SHOULDER]] - g[:, [R_SHOULDER, L_SHOULDER]], axis=2).ravel()
    med = lambda x: round(1000.0 * float(np.nanmedian(x)), 1) if np.isfinite(x).any() else None  # noqa: E731
    return {"chest_mm": med(chest), "shoulder_mm": med(sh)}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--half", choices=("tune", "report", "all"), default="tune")
    ap.add_argument("--frames", type=int, default=None, help="at most this many frames a clip (5 Hz)")
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--only", default=None, help="clips whose name contains this (development)")
    ap.add_argument("--profiles", default=",".join(PROFILES))
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    if not MOTIONS.is_dir():
        print(f"bench/motions_track.py: {MOTIONS} is absent: nothing to measure (the clips are not "
              "part of the repository)", file=sys.stderr)
        return 0
    chosen = [(i, p) for i, p in clips(a.half) if a.only is None or a.only in p.name]
    seqs = []
    for i, p in chosen:
        s = sequence(motion_csv=p, subject=1 + i % 5, n_frames=None)
        if a.frames:
            s.n_frames = min(s.n_frames, a.frames)
        s.name = f"{p.stem}_s{1 + i % 5}"  # the cache key holds the name, not the subject
        seqs.append(s)
    datas = [v[0] for v in cached_variants(seqs, [None], a.cache)]
    profiles = a.profiles.split(",")
    rows, totals = [], {pr: [] for pr in profiles}
    for d in datas:
        row = {"clip": d.name}
        for pr in profiles:
            o = track_sequence(d, pr)
            r = score([d], [o], envelope=False)
            row[pr] = {"accuracy_10cm": r["accuracy_10cm"], "mean_error_mm": r["mean_error_mm"],
                       "miss_rate": r["miss_rate"], **torso_errors(d, o)}
            totals[pr].append(o)
        rows.append(row)
        print(d.name, json.dumps({pr: row[pr] for pr in profiles}), file=sys.stderr, flush=True)
    summary = {}
    for pr in profiles:
        acc = [r[pr]["accuracy_10cm"] for r in rows]
        r = score(datas, totals[pr], envelope=False) if rows else {}
        summary[pr] = {"accuracy_10cm": r.get("accuracy_10cm"), "mean_error_mm": r.get("mean_error_mm"),
                       "miss_rate": r.get("miss_rate"), "median_clip_accuracy": float(np.median(acc)) if acc else None,
                       "worst_clip_accuracy": float(min(acc)) if acc else None,
                       "median_chest_mm": float(np.median([x[pr]["chest_mm"] for x in rows if x[pr]["chest_mm"] is not None]))
                       if rows else None,
                       "median_shoulder_mm": float(np.median([x[pr]["shoulder_mm"] for x in rows
                                                              if x[pr]["shoulder_mm"] is not None])) if rows else None}
    out = {"benchmark": "motions_track", "half": a.half, "clips": len(rows), "frames": a.frames,
           "rows": rows, "summary": summary}
    print(json.dumps(out, indent=1))
    if a.markdown:
        print()
        head = " | ".join(f"{pr} A@10cm | {pr} E mm | {pr} miss | {pr} chest/shoulder mm" for pr in profiles)
        print(f"| clip | {head} |")
        print("|---" * (1 + 4 * len(profiles)) + "|")
        for r in rows:
            cells = " | ".join(f"{r[pr]['accuracy_10cm']:.3f} | {r[pr]['mean_error_mm']:.0f} | {r[pr]['miss_rate']:.3f} | "
                               f"{r[pr]['chest_mm']} / {r[pr]['shoulder_mm']}" for pr in profiles)
            print(f"| {r['clip']} | {cells} |")
        print()
        print("| profile | overall A@10cm | E mm | miss | median clip | worst clip | median chest / shoulder mm |")
        print("|---|---|---|---|---|---|---|")
        for pr, s in summary.items():
            print(f"| {pr} | {s['accuracy_10cm']:.4f} | {s['mean_error_mm']:.1f} | {s['miss_rate']:.4f} | "
                  f"{s['median_clip_accuracy']:.3f} | {s['worst_clip_accuracy']:.3f} | "
                  f"{s['median_chest_mm']:.0f} / {s['median_shoulder_mm']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
