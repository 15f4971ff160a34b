"""The default tracker's protective envelope on the procedural motions (issue 11, containment):
its containment of the true arm surface and its mean capsule radius, on the tracker's own
outputs (its joints and sigmas, latency 0) and on the true joints with the cylinder radii the
tracker measured (sigma 0: what the body margin and the radii alone hold), with the share of
all true points each limb leaves outside.

    PYTHONPATH=$PWD .venv/bin/python bench/envelope_bench.py --clips 1-13 --frames 25
    PYTHONPATH=$PWD .venv/bin/python bench/envelope_bench.py --mocap tune --frames 25

``--radius R``: the true-joint envelope on cylinders of R (0.05: the thesis's) instead of the
tracker's measured radius. ``--mocap tune|report``: the ``_wide`` motion-capture clips of that half instead
(bench/motions_track.py's split and subjects; skipped with a message when absent).

Reads the fused clouds that
bench/generalisation.py caches (.cache/fused), detects what is missing. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from arm_geometry import place_and_distance  # noqa: E402
from generalisation import cached  # noqa: E402

from fivesix_tracking.cli import _parse_ids  # noqa: E402
from fivesix_tracking.containment import containment_rows  # noqa: E402
from fivesix_tracking.evaluation import track_sequence  # noqa: E402
from fivesix_tracking.joints import N_JOINTS  # noqa: E402
from fivesix_tracking.synth.dataset import MOTION_CLIPS, motions_dataset  # noqa: E402
from fivesix_tracking.tracker.envelope import contains, current_envelope, mean_radius  # noqa: E402
from fivesix_tracking.tracker.shapes import arm_cylinders  # noqa: E402


def clip_rows(d, out, radius: float | None = None) -> dict:
    """One clip: containment and mean radius on the tracker's outputs and on the true joints
    (with the tracker's last cylinder radii, or ``radius`` for all bones)."""
    results = list(out.results)
    rows = containment_rows(d, out, skip_s=1.0, results=results)
    radii = [c.radius for c in results[-1].cylinders[:4]] if radius is None else [radius] * 4
    ins, rad, names, inside_all = [], [], [], []
    for k in range(len(d.gt_t)):
        if d.gt_t[k] < d.gt_t[0] + 1.0:
            continue
        pts, labs, _ = d.arm_surface.frame(k)
        if not len(pts):
            continue
        j = d.gt_joints[k]
        ok = np.ones(N_JOINTS, bool)
        r = SimpleNamespace(joints=j, present=ok, cylinders=arm_cylinders(j, ok, radii), sigma=None)
        env = current_envelope(r)
        inside = contains(env, pts)
        ins.append(float(inside.mean()))
        rad.append(mean_radius(env))
        names.append(place_and_distance(pts.astype(float), labs, j)[0])
        inside_all.append(inside)
    nm, inside = np.concatenate(names), np.concatenate(inside_all)
    return {"containment": float(np.mean([x.inside for x in rows])), "radius_mm": 1000 * float(np.nanmean([x.radius for x in rows])),
            "true_containment": float(np.mean(ins)), "true_radius_mm": 1000 * float(np.mean(rad)),
            "radii_mm": [round(1000 * x, 1) for x in radii],
            "outside": {limb: int((~inside[nm == limb]).sum()) for limb in ("upper", "forearm", "hand")},
            "points": int(len(inside))}


def main(argv: list[str] | None = None) -> int:
    """Command line (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=lambda t: _parse_ids(t, tuple(range(1, MOTION_CLIPS + 1)), "clip"),
                    default=tuple(range(1, 14)))
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--cache", default=".cache/fused")
    ap.add_argument("--mocap", choices=("tune", "report", "all"))
    ap.add_argument("--radius", type=float, help="the true-joint envelope on cylinders of this radius (m; 0.05: the "
                                                 "thesis's, the seed's) instead of the tracker's measured ones")
    a = ap.parse_args(argv)
    if a.mocap:
        from cached import cached_variants
        from motions_track import MOTIONS, clips as mocap_clips

        from fivesix_tracking.synth.dataset import sequence
        if not MOTIONS.is_dir():
            print(f"envelope_bench: {MOTIONS} is absent: nothing to measure", file=sys.stderr)
            return 0
        seqs = []
        for i, p in mocap_clips(a.mocap):
            s = sequence(motion_csv=p, subject=1 + i % 5, n_frames=None)
            s.n_frames = min(s.n_frames, a.frames) if a.frames else s.n_frames
            s.name = f"{p.stem}_s{1 + i % 5}"
            seqs.append(s)
        datas = [v[0] for v in cached_variants(seqs, [None], a.cache)]
    else:
        datas = cached(motions_dataset(clips=a.clips), None, a.cache, a.frames)
    clips = {d.name: clip_rows(d, track_sequence(d, "default"), a.radius) for d in datas}
    r4 = lambda v: round(float(v), 4)  # noqa: E731
    pts = sum(c["points"] for c in clips.values())
    out = {"benchmark": "envelope_bench", "set": f"mocap {a.mocap}" if a.mocap else "procedural", "clips": len(clips), "frames_max": a.frames, "true_joint_radius": a.radius,
           "containment": r4(np.mean([c["containment"] for c in clips.values()])),
           "worst_containment": r4(min(c["containment"] for c in clips.values())),
           "envelope_radius_mm": round(float(np.nanmean([c["radius_mm"] for c in clips.values()])), 1),
           "true_joints": {"containment": r4(np.mean([c["true_containment"] for c in clips.values()])),
                           "worst": r4(min(c["true_containment"] for c in clips.values())),
                           "envelope_radius_mm": round(float(np.mean([c["true_radius_mm"] for c in clips.values()])), 1),
                           "outside_share": {k: r4(sum(c["outside"][k] for c in clips.values()) / max(pts, 1))
                                             for k in ("upper", "forearm", "hand")}},
           "per_clip": {n: {k: (round(v, 4) if isinstance(v, float) else v) for k, v in c.items()}
                        for n, c in clips.items()}}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
