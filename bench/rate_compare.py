"""30 Hz against 5 Hz for one tracker profile, on fused clouds already in the cache (issue 14).

    .venv/bin/python bench/rate_compare.py [--cache .cache/fused] [--profile default] [--seqs s1_a1,s1_a5]

Run ``fivesix eval --dataset 5six --subjects 1 --actions 1,5 --fps 5 --cache C`` and the same
with ``--fps 30`` first (this script does not render): it takes every cached sequence of the
names given at both rates (the newest file of each name and rate), tracks it and prints JSON:
per sequence and rate A@10cm, mean error, miss rate and what the misses are made of (ground-truth
frames without a fused set within half a period, joints the tracker reported missing), the share
of sets with all four cameras, the mean per-frame torso error (chest and shoulders) and the
30 Hz run scored only at the 5 Hz frames' times (does the rate change the tracking, or only
which frames are scored?), and the error over time in 1 s bins. Outputs are paired with the
ground-truth frame their set was captured at (``fivesix eval``'s pairing when the cache knows
the capture times); ``paired_by_stamp`` is the same run paired by the sets' stamps, as before
issue 14 (the stamps carry the hidden host latency, 10-60 ms at realism thesis).
"""

import argparse
import glob
import json
import os

import numpy as np

from fivesix_tracking.evaluation import FusedCache, _pair_window_ns, score, track_sequence
from fivesix_tracking.joints import CHEST, L_SHOULDER, R_SHOULDER, TRACKED_JOINTS


def load(cache: str, name: str, fps: float):
    """The newest cached SequenceData of ``name`` at ``fps`` (None: none)."""
    fc = FusedCache(cache)
    best = None
    for p in sorted(glob.glob(os.path.join(cache, f"{name}-*.npz")), key=os.path.getmtime, reverse=True):
        if p.endswith(".tmp.npz"):
            continue
        d = fc.load(os.path.basename(p)[:-4])
        if d is not None and abs(d.fps - fps) < 1e-6:
            best = d
            break
    return best


def per_frame(d, o, by_capture=True):
    """Per ground-truth frame (T,): the tracked joints' errors (T, 4) m (NaN: not both), missed
    (T, 4), whether a fused set was within the pairing's window (by its capture time or its
    stamp), the torso error (T,) m."""
    js = list(TRACKED_JOINTS)
    err = np.linalg.norm(o.est[:, js] - d.gt_joints[:, js], axis=2)
    both = o.present[:, js] & d.gt_observed[:, js] & np.isfinite(err)
    missed = d.gt_observed[:, js] & ~(o.present[:, js] & np.isfinite(err))
    by_capture = by_capture and d.set_capture_ns is not None
    st = np.asarray(d.set_capture_ns if by_capture else d.set_stamps)
    if len(st):
        i = np.clip(np.searchsorted(st, d.gt_stamp), 1, len(st) - 1) if len(st) > 1 else np.zeros(len(d.gt_stamp), int)
        near = np.minimum(np.abs(st[i] - d.gt_stamp), np.abs(st[np.maximum(i - 1, 0)] - d.gt_stamp))
        has_set = near <= _pair_window_ns(d.fps, by_capture)
    else:
        has_set = np.zeros(len(d.gt_stamp), bool)
    tj = [CHEST, R_SHOULDER, L_SHOULDER]
    torso = np.nanmean(np.linalg.norm(o.est[:, tj] - d.gt_joints[:, tj], axis=2), axis=1)
    return np.where(both, err, np.nan), missed, has_set, torso


def summary(d, o, keep, by_capture=True):
    """A@10cm, E (mm) and miss over the scored frames in ``keep`` (from 1 s in, as the metrics)."""
    err, missed, has_set, torso = per_frame(d, o, by_capture)
    k = keep & o.scored & (d.gt_t - d.gt_t[0] >= 1.0 - 1e-9)
    e = err[k]
    n_pairs = int(k.sum()) * err.shape[1]
    both = np.isfinite(e)
    return {
        "frames": int(k.sum()),
        "accuracy_10cm": round(float((e[both] < 0.10).mean()), 4) if both.any() else None,
        "mean_error_mm": round(1000 * float(e[both].mean()), 1) if both.any() else None,
        "miss_rate": round(float(missed[k].sum()) / max(n_pairs, 1), 4),
        "missed_no_set": round(float(missed[k & ~has_set].sum()) / max(n_pairs, 1), 4),
        "missed_by_tracker": round(float(missed[k & has_set].sum()) / max(n_pairs, 1), 4),
        "frames_without_set": int((k & ~has_set).sum()),
        "torso_error_mm": round(1000 * float(np.nanmean(torso[k])), 1),
        "p90_error_mm": round(1000 * float(np.nanpercentile(e, 90)), 1) if both.any() else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--seqs", default="s1_a1,s1_a5")
    a = ap.parse_args()
    out = {"profile": a.profile, "sequences": {}}
    pooled = {5: [], 30: []}
    for name in a.seqs.split(","):
        row = {}
        ds = {fps: load(a.cache, name, fps) for fps in (5.0, 30.0)}
        outs = {}
        for fps, d in ds.items():
            if d is None:
                row[f"{fps:g}hz"] = "not in the cache"
                continue
            o = track_sequence(d, a.profile)
            outs[fps] = o
            pooled[int(fps)].append((d, o))
            s = summary(d, o, np.ones(len(d.gt_t), bool))
            s["paired_by"] = "capture" if d.set_capture_ns is not None else "stamp"
            if d.set_capture_ns is not None:
                s["stamp_minus_capture_ms"] = round(float(np.mean(d.set_stamps - d.set_capture_ns)) / 1e6, 1)
                s["paired_by_stamp"] = summary(d, track_sequence(d, a.profile, pair="stamp"),
                                               np.ones(len(d.gt_t), bool), by_capture=False)
            s["sets_all_cameras"] = round(float(np.mean([len(c) == 4 for c in d.cameras_in_set])), 4)
            s["sets"] = len(d.set_stamps)
            s["gt_frames"] = len(d.gt_t)
            s["ms_per_frame"] = round(o.ms_per_frame, 2)
            err, _, _, torso = per_frame(d, o)
            t = d.gt_t - d.gt_t[0]
            bins = np.floor(t).astype(int)
            s["error_mm_per_s"] = [round(1000 * float(np.nanmean(err[bins == b])), 0) if np.isfinite(err[bins == b]).any()
                                   else None for b in range(bins.max() + 1)]
            s["torso_mm_per_s"] = [round(1000 * float(np.nanmean(torso[bins == b])), 0)
                                   if np.isfinite(torso[bins == b]).any() else None for b in range(bins.max() + 1)]
            row[f"{fps:g}hz"] = s
        if 30.0 in outs and 5.0 in ds and ds[5.0] is not None:
            d30, d5 = ds[30.0], ds[5.0]
            # the 30 Hz ground-truth frames nearest the 5 Hz ones' times
            idx = np.clip(np.searchsorted(d30.gt_t, d5.gt_t), 0, len(d30.gt_t) - 1)
            keep = np.zeros(len(d30.gt_t), bool)
            keep[idx[np.abs(d30.gt_t[idx] - d5.gt_t) < 0.5 / 30]] = True
            row["30hz_at_5hz_times"] = summary(d30, outs[30.0], keep)
        out["sequences"][name] = row
    for fps, lst in pooled.items():
        if lst:
            r = score([d for d, _ in lst], [o for _, o in lst])
            out[f"pooled_{fps}hz"] = {k: r[k] for k in ("accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate",
                                                        "containment", "envelope_radius_mm",
                                                        "containment_predicted", "envelope_radius_predicted_mm")
                                     if k in r}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
