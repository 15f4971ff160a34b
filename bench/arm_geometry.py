"""Where the rendered arm lies around its true bones (issue 11, containment): for each true arm
surface point (``containment.ArmSurfaceCollector``: every arm-labelled pixel, noise-free depth,
true extrinsics) its limb label, its place along its bone (upper arm: shoulder -> elbow; forearm
and hand: elbow -> wrist; 0 at the proximal joint, 1 at the distal one) and its distance to the
bone's line; then per limb and per place along the bone the distance quantiles, and the share
the default envelope holds on the true joints (``tracker.envelope``, the tracker's cylinder
radius ``--radius``).

    PYTHONPATH=$PWD .venv/bin/python bench/arm_geometry.py --body mesh --realism thesis \
        --subjects 1-5 --actions 1-6 --frames 4

prints JSON (``--markdown``: tables too). It renders every frame it scores (slow: use few).
"""

from __future__ import annotations

import argparse
import json
import sys
from types import SimpleNamespace

import numpy as np

from fivesix_tracking.containment import ArmSurfaceCollector
from fivesix_tracking.joints import L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, R_ELBOW, R_SHOULDER, R_WRIST
from fivesix_tracking.synth import labels as L
from fivesix_tracking.tracker.envelope import EnvelopeConfig, contains, current_envelope, mean_radius
from fivesix_tracking.tracker.shapes import arm_cylinders

#: limb label -> (name, bone from, bone to)
LIMB = {L.R_UPPER_ARM: ("upper", R_SHOULDER, R_ELBOW), L.L_UPPER_ARM: ("upper", L_SHOULDER, L_ELBOW),
        L.R_FOREARM: ("forearm", R_ELBOW, R_WRIST), L.L_FOREARM: ("forearm", L_ELBOW, L_WRIST),
        L.R_HAND: ("hand", R_ELBOW, R_WRIST), L.L_HAND: ("hand", L_ELBOW, L_WRIST)}
BINS = (-0.5, 0.0, 0.15, 0.5, 0.85, 1.0, 1.25, 1.5, 2.0)


def _range(s: str) -> list[int]:
    out: list[int] = []
    for part in s.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def place_and_distance(pts: np.ndarray, labs: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, ...]:
    """(N,) limb name, place along the bone (unclipped), distance to the bone's line (m) and the
    share of that offset pointing down (the offset's unit vector . the downward direction across
    the bone; NaN for a vertical bone)."""
    name = np.array([LIMB[int(x)][0] if int(x) in LIMB else "" for x in labs])
    u = np.full(len(pts), np.nan)
    d = np.full(len(pts), np.nan)
    down = np.full(len(pts), np.nan)
    for lab, (_, a, b) in LIMB.items():
        m = labs == lab
        if not m.any():
            continue
        ab = j[b] - j[a]
        rel = pts[m] - j[a]
        uu = rel @ ab / float(ab @ ab)
        off = rel - uu[:, None] * ab
        dn = np.array([0.0, 0.0, -1.0])
        dn = dn - (dn @ ab) / float(ab @ ab) * ab
        nn = float(np.linalg.norm(dn))
        dist = np.linalg.norm(off, axis=1)
        u[m], d[m] = uu, dist
        if nn > 0.3:
            down[m] = off @ (dn / nn) / np.maximum(dist, 1e-9)
    return name, u, d, down


def run(args: argparse.Namespace) -> dict:
    """Render the frames, measure, summarise (see the module docstring)."""
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.workcell import Workcell

    cfg = EnvelopeConfig(body_margin=args.body_margin, hand_length=args.hand_length)
    names, us, ds, ins, dns = [], [], [], [], []
    radii, per_seq = [], {}
    for s in _range(args.subjects):
        for a in _range(args.actions):
            seq = sequence(s, a)
            seq.body, seq.realism = args.body, args.realism
            wc = Workcell(seq)
            idx = np.unique(np.linspace(seq.n_frames * 0.15, seq.n_frames * 0.85, args.frames).astype(int))
            col = ArmSurfaceCollector(wc)
            shares = []
            for i in idx:
                f = next(wc.frames(int(i), int(i) + 1))
                col.add(f)
                pts, labs, _ = col.frames[-1]
                j = np.asarray(f.joints, float)
                present = np.ones(N_JOINTS, bool)
                r = SimpleNamespace(joints=j, present=present, cylinders=arm_cylinders(j, present, args.radius),
                                    sigma=None)
                env = current_envelope(r, 0.0, cfg)
                inside = contains(env, pts)
                nm, u, d, dn = place_and_distance(pts.astype(float), labs, j)
                names.append(nm), us.append(u), ds.append(d), ins.append(inside), dns.append(dn)
                radii.append(mean_radius(env))
                shares.append(float(inside.mean()))
            per_seq[f"s{s}_a{a}"] = round(float(np.mean(shares)), 4) if shares else None
            print(f"s{s}_a{a}: {per_seq[f's{s}_a{a}']}", file=sys.stderr, flush=True)
    nm, u, d, inside, dn = (np.concatenate(x) for x in (names, us, ds, ins, dns))
    out: dict = {"body": args.body, "realism": args.realism, "radius": args.radius,
                 "body_margin": args.body_margin, "hand_length": args.hand_length, "points": int(len(d)),
                 "containment_points": round(float(inside.mean()), 4),
                 "containment_frames": round(float(np.mean([v for v in per_seq.values() if v is not None])), 4),
                 "envelope_radius_mm": round(1000 * float(np.mean(radii)), 1), "per_sequence": per_seq,
                 "limbs": {}}
    for limb in ("upper", "forearm", "hand"):
        m = nm == limb
        rows = []
        for lo, hi in zip(BINS[:-1], BINS[1:]):
            mm = m & (u >= lo) & (u < hi)
            if mm.sum() < 20:
                continue
            q = np.quantile(d[mm], [0.5, 0.9, 0.99, 0.999])
            rows.append({"u": f"{lo:+.2f}..{hi:+.2f}", "n": int(mm.sum()), "share_of_all": round(float(mm.sum() / len(d)), 4),
                         "d50": round(1000 * q[0], 1), "d90": round(1000 * q[1], 1), "d99": round(1000 * q[2], 1),
                         "d999": round(1000 * q[3], 1), "outside": round(float(1 - inside[mm].mean()), 4),
                         "outside_down": round(float(np.nanmean(dn[mm & ~inside] > 0.7)), 3) if (mm & ~inside).any() else None,
                         "outside_of_all": round(float((~inside[mm]).sum() / len(d)), 4)})
        out["limbs"][limb] = {"n": int(m.sum()), "outside": round(float(1 - inside[m].mean()), 4) if m.any() else None,
                              "bins": rows}
    return out


def markdown(r: dict) -> str:
    """The per-limb tables."""
    lines = [f"{r['body']}/{r['realism']}: {r['points']} points, inside {r['containment_points']}, "
             f"mean radius {r['envelope_radius_mm']} mm"]
    for limb, v in r["limbs"].items():
        lines += [f"\n{limb} (outside {v['outside']})", "| u | n | share | d50 | d90 | d99 | d99.9 | outside | of all | outside, below |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        lines += [f"| {b['u']} | {b['n']} | {b['share_of_all']} | {b['d50']} | {b['d90']} | {b['d99']} | {b['d999']} "
                  f"| {b['outside']} | {b['outside_of_all']} | {b['outside_down']} |" for b in v["bins"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--body", default="mesh")
    p.add_argument("--realism", default="thesis")
    p.add_argument("--subjects", default="1-5")
    p.add_argument("--actions", default="1-6")
    p.add_argument("--frames", type=int, default=4, help="frames per sequence, spread over its middle 70%%")
    p.add_argument("--radius", type=float, default=0.05, help="the tracker's cylinder radius (m)")
    p.add_argument("--body-margin", type=float, default=EnvelopeConfig().body_margin)
    p.add_argument("--hand-length", type=float, default=EnvelopeConfig().hand_length)
    p.add_argument("--markdown", action="store_true")
    p.add_argument("--out", default="")
    args = p.parse_args(argv)
    r = run(args)
    text = json.dumps(r, indent=1)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text)
    print(markdown(r) if args.markdown else text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
