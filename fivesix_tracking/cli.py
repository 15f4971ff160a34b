"""``fivesix``: the command line (DESIGN, "Command line").

Subcommands are added as the pieces behind them exist; each one composes the core.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _parse_ids(text: str, valid: tuple[int, ...], what: str) -> list[int]:
    """'1-3,5' -> [1, 2, 3, 5], each checked against ``valid``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad {what} list {text!r}: use e.g. 1-3,5") from None
    bad = [x for x in out if x not in valid]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown {what} {bad}; valid: {list(valid)}")
    return out


def _progress(label: str):
    def cb(i, n):
        if sys.stderr.isatty() or i == n or i % 20 == 0:
            print(f"\r{label}: frame {i}/{n}", end="\n" if i == n else "", file=sys.stderr, flush=True)
    return cb


def cmd_synth(args: argparse.Namespace) -> int:
    from .synth.dataset import ACTIONS, DatasetError, dataset, sequence
    from .synth.output import write_sequence
    from .synth.rig import RigError, default_rig, load_rig
    from .synth.workcell import Workcell

    try:
        rig = load_rig(args.rig) if args.rig else default_rig()
        if args.dataset:
            if args.dataset != "5six":
                print(f"fivesix synth: unknown dataset {args.dataset!r} (only '5six')", file=sys.stderr)
                return 2
            seqs = dataset(fps=args.fps, subjects=args.subjects, actions=args.actions, seed=args.seed or 0)
        else:
            seqs = [sequence(args.subject, args.action, fps=args.fps, seed=args.seed, motion_csv=args.motion,
                             n_frames=args.frames)]
    except (DatasetError, RigError, ValueError, FileNotFoundError) as e:
        print(f"fivesix synth: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    summaries = []
    for seq in seqs:
        if args.frames is not None:
            seq.n_frames = min(seq.n_frames, args.frames)
        target = out / seq.name if args.dataset else out
        if (target / "bag").exists():
            print(f"fivesix synth: {target / 'bag'} exists; choose another --out or remove it", file=sys.stderr)
            return 2
        wc = Workcell(seq, rig)
        s = write_sequence(wc, target, points=not args.no_points and not (args.dataset and not args.points),
                           progress=_progress(seq.name))
        summaries.append(s)
        if not args.json:
            mb = s["bag_bytes"] / 1e6
            print(f"{seq.name}: {s['frames']} frames -> {target} ({mb:.1f} MB, "
                  f"render {s['render_ms_per_frame']:.0f} ms/frame)")
    if args.json:
        print(json.dumps(summaries if args.dataset else summaries[0], indent=1))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The most complete real thing the project does today: render a short sequence and show it."""
    from .bag.reader import topics
    from .synth.dataset import sequence
    from .synth.output import write_sequence
    from .synth.workcell import Workcell

    out = Path(args.out)
    if (out / "bag").exists():
        import shutil

        shutil.rmtree(out)
    seq = sequence(1, 5, fps=5.0, n_frames=args.frames)
    print(f"fivesix demo: rendering subject 1, action 5 (forearms stacked), {seq.n_frames} frames at 5 Hz, "
          f"four Kinect v2 -> {out}")
    s = write_sequence(Workcell(seq), out, points=True, progress=_progress(seq.name))
    print(f"wrote {s['frames']} frames, {s['bag_bytes'] / 1e6:.1f} MB, render {s['render_ms_per_frame']:.0f} ms "
          "per four-camera frame")
    for t, (typ, n) in sorted(topics(out / "bag").items()):
        print(f"  {t:42s} {typ:32s} {n:4d}")
    print(f"  {out / 'groundtruth.csv'}  {out / 'workcell.yaml'}")
    if args.preview:
        from .synth.preview import write_preview

        p = write_preview(out / "bag", out / "preview.png", frame=seq.n_frames // 2)
        print(f"preview (depth | colour | labels of each camera): {p}")
    print("Not yet: detection, tracking and the node graph (issues 3-5).")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .synth.dataset import ACTIONS
    from .synth.subjects import SUBJECTS

    p = argparse.ArgumentParser(prog="fivesix", description="fivesix_tracking: multi-Kinect arm tracking.")
    sub = p.add_subparsers(dest="cmd", required=True)

    s = sub.add_parser("synth", help="render synthetic workcell sequences to rosbag2 (mcap)")
    s.add_argument("--subject", type=int, choices=sorted(SUBJECTS))
    s.add_argument("--action", type=int, choices=ACTIONS)
    s.add_argument("--dataset", help="render a whole dataset ('5six') into OUT/<sequence>/")
    s.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"),
                   help="with --dataset: e.g. 1-3")
    s.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"), help="with --dataset: e.g. 1,5")
    s.add_argument("--fps", type=float, default=5.0, choices=(5.0, 30.0))
    s.add_argument("--motion", help="CSV of joint positions (DESIGN header) instead of a built-in action")
    s.add_argument("--rig", help="YAML rig file replacing the four default cameras")
    s.add_argument("--seed", type=int)
    s.add_argument("--frames", type=int, help="render at most this many frames")
    s.add_argument("--no-points", action="store_true", help="leave out sd/points (7 MB a camera frame)")
    s.add_argument("--points", action="store_true", help="with --dataset: include sd/points")
    s.add_argument("--json", action="store_true")
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_synth)

    d = sub.add_parser("demo", help="render a short sequence and show what was written")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--frames", type=int, default=10)
    d.add_argument("--no-preview", dest="preview", action="store_false")
    d.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "synth" and not args.dataset and args.motion is None and (args.subject is None or args.action is None):
        print("fivesix synth: give --subject and --action, or --motion CSV, or --dataset 5six", file=sys.stderr)
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
