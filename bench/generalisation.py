"""The default tracker beyond the six scripted actions (issue 11): real motion capture, the
procedural motions, other rigs; the seed beside it in the same run. Prints JSON (and Markdown
tables with --markdown; --out DIR writes both to DIR/generalisation.{json,md}).

    .venv/bin/python bench/generalisation.py [--clips 1-52] [--rig-clips 1-52] [--shared N] [--rigs NAME,...] \\
        [--no-shared] [--no-procedural] [--frames N] [--markdown] [--out DIR]

Sets, each scored per clip and over all its clips (``fivesix eval``'s metrics from 1 s after
each profile's start: A@10cm, E, miss, containment of the true arm surface by the current
envelope at latency 0), with the median over clips and the worst clip:
- ``shared_wide``: every ``*_wide.csv`` of ../shared/motions (real motion capture, non-commercial:
  read in place, never copied; the set is skipped with a message when the folder is absent, as on
  a fresh clone; ``--shared N``: the first N), default rig;
- ``procedural``: the procedural motions dataset (``--clips``), default rig;
- ``procedural@<rig>``: the same clips on each rig of config/rigs/ (``--rigs``: a subset by name,
  ``none`` for none).
The default's torso: the median chest and shoulder errors (mm) over the scored frames.
Fused clouds are detected once and cached in .cache/fused (keyed by sequence, rig and code).
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from fivesix_tracking.cli import _parse_ids
from fivesix_tracking.evaluation import FusedCache, detect_sequence_variants, score, track_sequence
from fivesix_tracking.joints import CHEST, L_SHOULDER, R_SHOULDER
from fivesix_tracking.synth.dataset import MOTION_CLIPS, motions_dataset, sequence
from fivesix_tracking.synth.rig import load_rig

ROOT = Path(__file__).resolve().parents[1]
# ../shared/motions beside the clone (or beside the folder of a git worktree), or FIVESIX_SHARED_MOTIONS
_CANDIDATES = [Path(os.environ["FIVESIX_SHARED_MOTIONS"])] if os.environ.get("FIVESIX_SHARED_MOTIONS") else [
    ROOT.parent / "shared" / "motions", ROOT.parent.parent / "shared" / "motions"]
SHARED = next((p for p in _CANDIDATES if p.is_dir()), _CANDIDATES[0])
PROFILES = ("seed", "default")
KEYS = ("frames", "accuracy_10cm", "mean_error_mm", "miss_rate", "containment")


def shared_sequences(limit: int | None = None) -> list:
    """Sequences of the ``_wide`` motion-capture clips (5 Hz, default rig), or [] with a message
    when ../shared/motions is absent."""
    files = sorted(SHARED.glob("*_wide.csv")) if SHARED.is_dir() else []
    if not files:
        print(f"generalisation: {SHARED} has no *_wide.csv clips (absent on a fresh clone): shared_wide skipped",
              file=sys.stderr)
        return []
    return [sequence(motion_csv=f, fps=5.0) for f in files[:limit]]


def cached(seqs, rig, cache_dir: str, frames: int | None) -> list:
    """Each sequence's SequenceData from the cache, else detected with ``rig`` and cached."""
    cache = FusedCache(cache_dir)
    out = []
    for seq in seqs:
        if frames:
            seq.n_frames = min(seq.n_frames, frames)
        key = cache.key(seq, None, None, rig=rig)
        d = cache.load(key)
        if d is None:
            d = detect_sequence_variants(seq, [None], rig)[0]
            cache.save(key, d)
        print(f"{seq.name}: {len(d.clouds)} fused sets", file=sys.stderr, flush=True)
        out.append(d)
    return out


def _torso_errors(datas, outs) -> dict:
    """Median chest and shoulder errors (mm) over the scored frames where they were estimated."""
    chest, shoulders = [], []
    for d, o in zip(datas, outs):
        k = o.scored & (d.gt_t >= d.gt_t[0] + 1.0)
        for j, into in ((CHEST, chest), (R_SHOULDER, shoulders), (L_SHOULDER, shoulders)):
            e = np.linalg.norm(o.est[k, j] - d.gt_joints[k, j], axis=-1)
            into.extend(e[np.isfinite(e)].tolist())
    med = lambda x: round(1000.0 * float(np.median(x)), 1) if x else None  # noqa: E731
    return {"chest_median_mm": med(chest), "shoulders_median_mm": med(shoulders)}


def evaluate(datas) -> dict:
    """Per profile: the score over all clips, per clip, the median over clips and the worst."""
    res = {}
    for profile in PROFILES:
        outs = [track_sequence(d, profile) for d in datas]
        total = score(datas, outs, envelope={})
        clips = {}
        for d, o in zip(datas, outs):
            r = score([d], [o], envelope={})
            clips[d.name] = {k: r.get(k) for k in KEYS}
        acc = {n: c["accuracy_10cm"] for n, c in clips.items() if c["accuracy_10cm"] is not None}
        worst = min(acc, key=acc.get) if acc else None

        def median(k):
            v = [c[k] for c in clips.values() if c[k] is not None]
            return round(float(np.median(v)), 4) if v else None
        res[profile] = {**{k: total.get(k) for k in KEYS},
                        "median": {k: median(k) for k in KEYS[1:]},
                        "worst_clip": {"name": worst, **(clips[worst] if worst else {})},
                        "per_category": {k: v["accuracy_10cm"] for k, v in total.get("per_category", {}).items()},
                        "clips": clips}
        if profile == "default":
            res[profile].update(_torso_errors(datas, outs))
    return res


def markdown(out: dict) -> str:
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)
    lines = ["| set | clips | profile | A@10cm | E (mm) | miss | containment | median A | median E | median miss "
             "| median containment | worst clip (A) | chest / shoulders (mm) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in out["sets"].items():
        for p in PROFILES:
            r = s["profiles"][p]
            m, w = r["median"], r["worst_clip"]
            torso = (f"{f(r.get('chest_median_mm'), '.0f')} / {f(r.get('shoulders_median_mm'), '.0f')}"
                     if p == "default" else "")
            lines.append(f"| {name} | {s['clips']} | {p} | {f(r['accuracy_10cm'], '.4f')} | {f(r['mean_error_mm'], '.1f')} "
                         f"| {f(r['miss_rate'], '.4f')} | {f(r['containment'], '.4f')} | {f(m['accuracy_10cm'], '.3f')} "
                         f"| {f(m['mean_error_mm'], '.1f')} | {f(m['miss_rate'], '.3f')} | {f(m['containment'], '.4f')} "
                         f"| {w.get('name')} ({f(w.get('accuracy_10cm'), '.3f')}) | {torso} |")
    cats = sorted({c for s in out["sets"].values() for c in s["profiles"]["default"]["per_category"]})
    if cats:
        lines += ["", "| set | profile | " + " | ".join(cats) + " |", "|---|---|" + "---|" * len(cats)]
        for name, s in out["sets"].items():
            for p in PROFILES:
                pc = s["profiles"][p]["per_category"]
                if pc:
                    lines.append(f"| {name} | {p} | " + " | ".join(f(pc.get(c), ".3f") for c in cats) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clips", type=lambda t: _parse_ids(t, tuple(range(1, MOTION_CLIPS + 1)), "clip"),
                    help="procedural clips (default: all)")
    ap.add_argument("--rig-clips", type=lambda t: _parse_ids(t, tuple(range(1, MOTION_CLIPS + 1)), "clip"),
                    help="procedural clips on the rigs (default: --clips)")
    ap.add_argument("--shared", type=int, help="only the first N shared _wide clips")
    ap.add_argument("--no-shared", action="store_true")
    ap.add_argument("--no-procedural", action="store_true")
    ap.add_argument("--rigs", help="comma-separated names of config/rigs/*.yaml (default: all; 'none': none)")
    ap.add_argument("--frames", type=int, help="at most this many frames a clip (quick looks)")
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--out", help="write generalisation.json and generalisation.md into this folder")
    a = ap.parse_args()
    rig_files = sorted(p for p in (ROOT / "config" / "rigs").glob("*.yaml") if not p.name.endswith(".workcell.yaml"))
    if a.rigs == "none":
        rig_files = []
    elif a.rigs:
        names = a.rigs.split(",")
        rig_files = [p for p in rig_files if p.stem in names]
    sets: dict[str, tuple] = {}
    if not a.no_shared:
        seqs = shared_sequences(a.shared)
        if seqs:
            sets["shared_wide"] = (seqs, None)
    if not a.no_procedural:
        sets["procedural"] = (motions_dataset(clips=a.clips), None)
    for p in rig_files:
        sets[f"procedural@{p.stem}"] = (motions_dataset(clips=a.rig_clips or a.clips), load_rig(p))
    out = {"benchmark": "generalisation", "frames_cap": a.frames, "clips_selected": a.clips,
           "rig_clips_selected": a.rig_clips or a.clips, "sets": {}}
    for name, (seqs, rig) in sets.items():
        datas = cached(seqs, rig, a.cache, a.frames)
        out["sets"][name] = {"clips": len(datas), "profiles": evaluate(datas)}
        print(f"{name}: done", file=sys.stderr, flush=True)
    text = json.dumps(out, indent=1)
    print(text)
    md = markdown(out)
    if a.markdown:
        print("\n" + md)
    if a.out:
        d = Path(a.out)
        d.mkdir(parents=True, exist_ok=True)
        (d / "generalisation.json").write_text(text + "\n")
        (d / "generalisation.md").write_text(md + "\n")


if __name__ == "__main__":
    main()
