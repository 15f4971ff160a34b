"""``fivesix``: the command line (DESIGN, "Command line").

Subcommands are added as the pieces behind them exist; each one composes the core.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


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
    tty = sys.stderr.isatty()

    def cb(i, n):
        if tty:
            print(f"\r{label}: frame {i}/{n}", end="\n" if i == n else "", file=sys.stderr, flush=True)
        elif i == n:
            print(f"{label}: {n} frames", file=sys.stderr, flush=True)
    return cb


def cmd_synth(args: argparse.Namespace) -> int:
    """``fivesix synth``: render sequences (one, or a dataset) to rosbag2 directories with their ground truth;
    returns the exit code (2 on a bad argument)."""
    from .synth.dataset import DatasetError, named_dataset, sequence
    from .synth.output import write_sequence
    from .synth.rig import RigError, default_rig, load_rig
    from .synth.workcell import Workcell

    try:
        rig = load_rig(args.rig) if args.rig else default_rig()
        if args.dataset:
            # --dataset 5six | motions (issue 11: the procedural motions, --clips a subset)
            seqs = named_dataset(args.dataset, fps=args.fps, subjects=args.subjects, actions=args.actions,
                                 clips=args.clips, seed=args.seed or 0)
        else:
            seqs = [sequence(args.subject, args.action, fps=args.fps, seed=args.seed, motion_csv=args.motion,
                             n_frames=args.frames)]
    except (DatasetError, RigError, ValueError, FileNotFoundError) as e:
        print(f"fivesix synth: {e}", file=sys.stderr)
        return 2
    if args.jpeg_quality is not None and (not args.compressed or not 1 <= args.jpeg_quality <= 100):
        print("fivesix synth: --jpeg-quality takes 1-100, with --compressed", file=sys.stderr)
        return 2
    for seq in seqs:  # --realism (synth.realism)
        seq.realism = args.realism
    out = Path(args.out)
    summaries = []
    for seq in seqs:
        if args.frames is not None:
            seq.n_frames = min(seq.n_frames, args.frames)
        if args.body:
            seq.body = args.body
        target = out / seq.name if args.dataset else out
        if (target / "bag").exists():
            print(f"fivesix synth: {target / 'bag'} exists; choose another --out or remove it", file=sys.stderr)
            return 2
        wc = Workcell(seq, rig)
        s = write_sequence(wc, target, points=not args.no_points and not (args.dataset and not args.points),
                           progress=_progress(seq.name), compressed=args.compressed, jpeg_quality=args.jpeg_quality)
        if hasattr(seq.motion, "write_csv"):  # a procedural clip: its motion as a motion CSV too
            seq.motion.write_csv(target / "motion.csv")
        summaries.append(s)
        if not args.json:
            mb = s["bag_bytes"] / 1e6
            print(f"{seq.name}: {s['frames']} frames -> {target} ({mb:.1f} MB, {s['layout']} camera topics "
                  f"{s['camera_bytes'] / 1e6:.1f} MB before zstd, render {s['render_ms_per_frame']:.0f} ms/frame)")
    if args.json:
        print(json.dumps(summaries if args.dataset else summaries[0], indent=1))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The live node graph on the synthetic workcell, scored as it runs (fivesix_tracking.demo);
    ``--offline``: render a short bag and run the offline pipeline on it."""
    if args.action is None:
        args.action = 5 if args.offline else 1
    if args.offline:
        return cmd_demo_offline(args)
    if args.seconds is not None and args.seconds <= 0 or args.frames is not None and args.frames < 1:
        print("fivesix demo: --seconds must be > 0 and --frames >= 1", file=sys.stderr)
        return 2
    if args.seconds is None:
        args.seconds = 20.0
    from .demo import run

    return run(args)


def cmd_demo_offline(args: argparse.Namespace) -> int:
    """The offline demo: render a short sequence to a bag, then sync, detect, track and score it."""
    from .bag.reader import topics
    from .synth.dataset import sequence
    from .synth.output import write_sequence
    from .synth.workcell import Workcell

    out = Path(args.out)
    if (out / "bag").exists():
        import shutil

        shutil.rmtree(out)
    subject, action = args.subject, args.action
    seq = sequence(subject, action, fps=args.fps, n_frames=args.frames or 25)
    # action 5 (forearms stacked) is the thesis's hardest; the first seconds hold the start pose
    print(f"fivesix demo --offline: rendering subject {subject}, action {action}, {seq.n_frames} frames at "
          f"{args.fps:g} Hz, four Kinect v2 -> {out}")
    s = write_sequence(Workcell(seq), out, points=False, progress=_progress(seq.name))
    print(f"wrote {s['frames']} frames, {s['bag_bytes'] / 1e6:.1f} MB, render {s['render_ms_per_frame']:.0f} ms "
          "per four-camera frame")
    for t, (typ, n) in sorted(topics(out / "bag").items()):
        print(f"  {t:42s} {typ:32s} {n:4d}")
    print(f"  {out / 'groundtruth.csv'}  {out / 'workcell.yaml'}")
    if args.preview:
        from .synth.preview import write_preview

        p = write_preview(out / "bag", out / "preview.png", frame=seq.n_frames // 2)
        print(f"preview (depth | colour | labels of each camera): {p}")
    # the offline pipeline on the bag just written: sync, segmentation, fusion, seed tracker
    from .evaluation import detect_bag, score, track_sequence

    data = detect_bag(out)
    res = track_sequence(data, args.profile or "seed")
    r = score([data], [res])
    print(f"detection + seed tracker on {out / 'bag'}: {len(data.clouds)} fused clouds "
          f"(median {int(np.median([len(c) for c in data.clouds]))} points), "
          f"segment {data.stage_ms.get('segment', 0):.1f} ms/camera, fuse {data.stage_ms.get('fuse', 0):.1f} ms, "
          f"track {res.ms_per_frame:.1f} ms per frame")
    print(f"elbows and wrists from 1 s on ({r['frames']} frames): accuracy@10cm {_fmt(r['accuracy_10cm'], '.3f')}, "
          f"mean error {_fmt(r['mean_error_mm'], '.0f')} mm, missed {_fmt(r['miss_rate'], '.3f')}")
    if args.preview:
        from .plots import write_eval_plots

        r["profile"] = args.profile or "seed"
        paths = write_eval_plots(r, [data], [res], out / "eval")
        print(f"figures: {', '.join(paths)}")
    print("The live node graph: `fivesix demo` without --offline.")
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    """Play a bag with the player node in this process (the node's exit code)."""
    from .launcher import resolve_bag, yaml_str
    from .nodes.player_node import main as player_main

    ros = ["-p", f"bag:={yaml_str(str(resolve_bag(args.bag)))}", "-p", f"rate:={float(args.rate)!r}",
           "-p", f"loop:={str(args.loop).lower()}", "-p", f"start_offset:={float(args.start)!r}",
           "-p", f"publish_clock:={str(args.clock).lower()}"]
    return player_main(["fivesix-play", "--ros-args", *ros, *args.ros_args])


def cmd_warm_up(args: argparse.Namespace) -> int:
    """Compile every numba kernel a node can reach into numba's cache (once per install)."""
    import json
    import time

    from .config import ConfigError
    from .warm_up import warm_up_all

    from .warm_up import PARTS

    t0 = time.perf_counter()
    try:
        which = [p.strip() for p in args.parts.split(",") if p.strip()] if args.parts else PARTS
        parts = warm_up_all(args.params_file, log=lambda line: print(line, file=sys.stderr, flush=True), parts=which)
    except (ConfigError, ValueError) as e:
        print(f"fivesix warm-up: {e}", file=sys.stderr)
        return 2
    total = round(time.perf_counter() - t0, 2)
    if args.json:
        print(json.dumps({"parts_s": parts, "total_s": total}))
    else:
        print(f"numba kernels cached in {total:.1f} s")
    return 0


def cmd_launch(args: argparse.Namespace) -> int:
    """Start the node graph (fivesix_tracking.launcher)."""
    from .launcher import LaunchError, launch

    from .hosts import HostsError, parse_peers

    source = "synthetic" if args.synthetic else "bag" if args.bag else "live"
    try:
        return launch(source, bag=args.bag, params_file=args.params_file,
                      single_process=args.single_process, domain=args.domain, role=args.role,
                      peers=parse_peers(args.peers), transport=args.transport)
    except (LaunchError, HostsError) as e:
        print(f"fivesix launch: {e}", file=sys.stderr)
        return 2


def _eval_datas(args, progress_label=True):
    """The detected sequences an eval asks for: bags, or the synthetic dataset (cached)."""
    from .evaluation import FusedCache, detect_bag, detect_sequence
    from .synth.dataset import named_dataset
    from .synth.rig import load_rig

    cams = [f"kinect2_{k}" for k in args.cameras] if args.cameras else None
    if args.bags:
        return [detect_bag(b, cams) for b in args.bags]
    rig = load_rig(args.rig) if args.rig else None  # --rig: render the dataset with these cameras
    seqs = named_dataset(args.dataset, fps=args.fps, subjects=args.subjects, actions=args.actions, clips=args.clips)
    for s in seqs:
        s.realism = getattr(args, "realism", None)  # --realism (synth.realism)
        if args.frames:
            s.n_frames = min(s.n_frames, args.frames)
        if args.body:
            s.body = args.body
    cache = FusedCache(args.cache) if args.cache else None
    out = []
    for seq in seqs:
        key = cache.key(seq, cams, None, rig=rig) if cache else None
        d = cache.load(key) if cache else None
        if d is not None and d.arm_surface is None:  # cached before containment: render the truth only
            from .containment import arm_surface_sequence

            d.arm_surface = arm_surface_sequence(seq, rig)
            cache.save(key, d)
        if d is None:
            d = detect_sequence(seq, rig, cameras=cams, progress=_progress(seq.name) if progress_label else None)
            if cache:
                cache.save(key, d)
        out.append(d)
    return out


def cmd_eval(args: argparse.Namespace) -> int:
    """``fivesix eval``: score the tracker (or ``--stage detection``) on bags or the 5six dataset and print
    the table or JSON; returns the exit code (2 on a bad argument)."""
    from .evaluation import score, track_sequence
    from .tracker.config import TrackerConfigError

    from .synth.dataset import DATASETS, DatasetError
    from .synth.rig import RigError, load_rig

    if not args.bags and not args.dataset:
        print("fivesix eval: give bag directories or --dataset 5six|motions", file=sys.stderr)
        return 2
    if args.dataset and args.dataset not in DATASETS:
        print(f"fivesix eval: unknown dataset {args.dataset!r} (one of {', '.join(DATASETS)})", file=sys.stderr)
        return 2
    if args.rig and args.bags:
        print("fivesix eval: --rig renders a --dataset; a bag directory brings its own rig", file=sys.stderr)
        return 2
    try:
        if args.rig:
            load_rig(args.rig)  # a bad rig fails before any rendering
        if args.stage == "detection":
            from .evaluation import detection_scores

            print(json.dumps(detection_scores(args), indent=1) if args.json else detection_scores(args, text=True))
            return 0
    except (RigError, DatasetError) as e:
        print(f"fivesix eval: {e}", file=sys.stderr)
        return 2
    overrides = {}
    if args.particles is not None:
        overrides["particles"] = args.particles
    if args.noise is not None:
        overrides["sigma_el"] = overrides["sigma_az"] = args.noise
    try:
        from .tracker.config import make_config

        make_config(args.profile, **overrides)  # a bad value fails before any rendering
        datas = _eval_datas(args, progress_label=not args.json)
        if args.grid:
            return _grid(args, datas)
        outs = [track_sequence(d, args.profile, **overrides) for d in datas]
    except (TrackerConfigError, DatasetError) as e:
        print(f"fivesix eval: {e}", file=sys.stderr)
        return 2
    result = score(datas, outs, {"latency_s": args.latency, "horizon_s": args.horizon})
    result["profile"] = args.profile
    result["config"] = {"particles": args.particles or 50, "noise": args.noise if args.noise is not None else 0.2,
                        "cameras": args.cameras or [1, 2, 3, 4]}
    if args.plot:
        from .plots import write_eval_plots

        result["plots"] = write_eval_plots(result, datas, outs, args.plot)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        _print_eval(result)
    return 0


def _grid(args, datas) -> int:
    """Thesis Table 4.2: particles x motion noise on the same fused clouds."""
    from .evaluation import score, track_sequence

    rows = []
    for n in (10, 30, 50):
        for noise in (0.01, 0.1, 0.2, 0.3):
            r = score(datas, [track_sequence(d, args.profile, particles=n, sigma_el=noise, sigma_az=noise)
                              for d in datas], envelope=False)
            rows.append({"particles": n, "noise": noise, "mean_error_mm": r["mean_error_mm"],
                         "accuracy_10cm": r["accuracy_10cm"], "miss_rate": r["miss_rate"],
                         "false_rate": r["false_rate"], "frames": r["frames"]})
            if not args.json:
                print(f"particles {n:2d}  noise {noise:4.2f}  E {r['mean_error_mm']:6.1f} mm  "
                      f"A@10cm {r['accuracy_10cm']:.4f}  miss {r['miss_rate']:.4f}", flush=True)
    if args.json:
        print(json.dumps({"profile": args.profile, "grid": rows}, indent=1))
    return 0


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def _print_eval(r: dict) -> None:
    print(f"profile {r['profile']}: {r['frames']} frames, accuracy@10cm {_fmt(r['accuracy_10cm'], '.4f')}, "
          f"mean error {_fmt(r['mean_error_mm'], '.1f')} mm, miss {_fmt(r['miss_rate'], '.4f')}, "
          f"false {_fmt(r['false_rate'], '.4f')}, tracker {_fmt(r['ms_per_frame'], '.1f')} ms/frame")
    if r.get("containment") is not None:
        d = r["containment_detail"]
        print(f"  containment {_fmt(r['containment'], '.4f')} "
              f"(envelope radius {_fmt(r['envelope_radius_mm'], '.0f')} mm), "
              f"predicted {_fmt(r['containment_predicted'], '.4f')} at {d['horizon_s']:g} s (radius "
              f"{_fmt(r['envelope_radius_predicted_mm'], '.0f')} mm{', fallback' if d['fallback'] else ''}), "
              f"latency {d['latency_s']:g} s")
    keys = ["per_joint", "per_action", "per_subject", "per_category"]
    if r.get("per_category"):
        keys.append("per_sequence")  # the procedural motions: each clip
    for key in keys:
        for name, v in r.get(key, {}).items():
            print(f"  {key[4:]:8s} {name:18s} A@10cm {_fmt(v['accuracy_10cm'], '.4f')}  "
                  f"E {_fmt(v['mean_error_mm'], '6.1f')} mm  miss {_fmt(v['miss_rate'], '.4f')}")


def build_parser() -> argparse.ArgumentParser:
    """The ``fivesix`` argument parser with one sub-command per ``cmd_*`` function."""
    from .synth.dataset import ACTIONS, MOTION_CLIPS
    from .synth.realism import DEFAULT_REALISM, LEVELS
    from .synth.subjects import SUBJECTS
    from .synth.workcell import BODIES

    p = argparse.ArgumentParser(prog="fivesix", description="fivesix_tracking: multi-Kinect arm tracking.")
    sub = p.add_subparsers(dest="cmd", required=True)

    s = sub.add_parser("synth", help="render synthetic workcell sequences to rosbag2 (mcap)")
    s.add_argument("--subject", type=int, choices=sorted(SUBJECTS))
    s.add_argument("--action", type=int, choices=ACTIONS)
    s.add_argument("--dataset", help="render a whole dataset ('5six', or 'motions': the procedural motions) into "
                                     "OUT/<sequence>/")
    s.add_argument("--clips", type=lambda t: _parse_ids(t, tuple(range(1, MOTION_CLIPS + 1)), "clip"),
                   help="with --dataset motions: e.g. 1-13")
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
    s.add_argument("--compressed", action="store_true",
                   help="depth and colour as image_transport records them: sd/image_depth_rect/compressedDepth "
                        "(16-bit PNG, lossless) and sd/image_color_rect/compressed (JPEG)")
    s.add_argument("--jpeg-quality", type=int, metavar="Q", help="with --compressed: colour JPEG quality 1-100 "
                   "(default 90, kinect2_bridge's; depth PNG at its level 1)")
    s.add_argument("--body", choices=BODIES, help="the person: skinned mesh or capsules (default: the dataset's)")
    s.add_argument("--json", action="store_true")
    s.add_argument("--realism", choices=sorted(LEVELS),
                   help=f"Kinect v2 effects rendered (synth.realism; default {DEFAULT_REALISM})")
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_synth)

    e = sub.add_parser("eval", help="run detection and tracking on bags or the synthetic dataset and score it")
    e.add_argument("bags", nargs="*", help="sequence directories written by fivesix synth (bag/ + groundtruth.csv)")
    e.add_argument("--dataset", help="'5six' or 'motions' (the procedural motions): render the dataset in memory "
                                     "(no bag written)")
    e.add_argument("--clips", type=lambda t: _parse_ids(t, tuple(range(1, MOTION_CLIPS + 1)), "clip"),
                   help="with --dataset motions: e.g. 1-13")
    e.add_argument("--rig", help="with --dataset: render it with this rig file (e.g. config/rigs/three_cameras.yaml)")
    e.add_argument("--subjects", type=lambda t: _parse_ids(t, tuple(SUBJECTS), "subject"))
    e.add_argument("--actions", type=lambda t: _parse_ids(t, ACTIONS, "action"))
    e.add_argument("--profile", default="seed", choices=("seed", "default"))
    e.add_argument("--particles", type=int)
    e.add_argument("--noise", type=float, help="motion noise (rad) on both angles")
    e.add_argument("--cameras", type=lambda t: _parse_ids(t, tuple(range(1, 9)), "camera"), help="e.g. 1,2,4")
    e.add_argument("--stage", choices=("tracking", "detection"), default="tracking")
    e.add_argument("--body", choices=BODIES, help="with --dataset: the person, skinned mesh or capsules")
    e.add_argument("--grid", action="store_true", help="thesis Table 4.2: particles 10/30/50 x noise 0.01-0.3")
    e.add_argument("--fps", type=float, default=5.0, choices=(5.0, 30.0))
    e.add_argument("--frames", type=int, help="at most this many frames a sequence (quick looks)")
    e.add_argument("--cache", default=".cache/fused", help="fused-cloud cache folder ('' for none)")
    e.add_argument("--latency", type=float, default=0.0, metavar="S",
                   help="containment: the envelope is published S s after its stamp (default 0)")
    e.add_argument("--horizon", type=float, default=0.3, metavar="S",
                   help="containment: horizon of the predicted envelope when the tracker has none of its own (s)")
    e.add_argument("--json", action="store_true")
    e.add_argument("--realism", choices=sorted(LEVELS),
                   help=f"with --dataset: Kinect v2 effects rendered (synth.realism; default {DEFAULT_REALISM})")
    e.add_argument("--plot", help="write PNG figures with this path prefix")
    e.set_defaults(func=cmd_eval)

    d = sub.add_parser("demo", help="the live node graph on the synthetic workcell, scored as it runs "
                                    "(--offline: render a bag and run the offline pipeline on it)")
    d.add_argument("--seconds", type=float, help="run this long from the tracker's first output (default 20)")
    d.add_argument("--frames", type=int, help="run for this many frame periods instead (--offline: frames to "
                                              "render, default 25)")
    d.add_argument("--fps", type=float, default=5.0, choices=(5.0, 30.0),
                   help="frame rate of the synthetic workcell (default 5; the renderer reaches 6-9 Hz here)")
    d.add_argument("--subject", type=int, default=1, choices=sorted(SUBJECTS))
    d.add_argument("--action", type=int, choices=ACTIONS,
                   help="default 1 (waving both extended arms); --offline: 5")
    d.add_argument("--domain", type=int, help="ROS_DOMAIN_ID of the graph (default: ROS_DOMAIN_ID, else one "
                                              "of its own)")
    d.add_argument("--startup-timeout", type=float, default=90.0, metavar="S",
                   help="fail when the graph is not up and publishing within S seconds (default 90)")
    d.add_argument("--no-snapshot", dest="snapshot", action="store_false", help="no OUT/snapshot.png")
    d.add_argument("--no-warm-up", dest="warm_up", action="store_false",
                   help="do not compile the numba kernels before the graph starts (they are compiled here, once, "
                        "after an install or a code change)")
    d.add_argument("--offline", action="store_true", help="the offline demo: render a short bag, then detect, "
                                                          "track and score it")
    d.add_argument("--no-preview", dest="preview", action="store_false", help="--offline: no preview and figures")
    d.add_argument("--profile", choices=("seed", "default"), default="default",
                   help="the tracker's profile (default: default, our best, as the shipped params file has it; seed: the "
                        "thesis's, for comparison)")
    d.add_argument("--out", default="out/demo")
    d.set_defaults(func=cmd_demo)

    pl = sub.add_parser("play", help="play a rosbag2 directory with its recorded timing (player node)")
    pl.add_argument("bag", help="rosbag2 directory (or a `fivesix synth` output directory)")
    pl.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    pl.add_argument("--loop", action="store_true", help="start again at the end")
    pl.add_argument("--start", type=float, default=0.0, metavar="S", help="start S seconds into the bag")
    pl.add_argument("--clock", action="store_true", help="publish /clock with the bag's time")
    pl.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                    help="last: more ROS arguments for the node, e.g. --ros-args -p topics:=[/a]")
    pl.set_defaults(func=cmd_play)

    w = sub.add_parser("warm-up", help="compile every numba kernel the nodes use into numba's cache "
                       "(once per install; make venv runs it)")
    w.add_argument("--params-file", help="camera table and body to warm up with (default: config/workcell.yaml)")
    w.add_argument("--parts", metavar="P,...", help="only these: synthetic, segmentation, fusion, tracker "
                   "(default: all)")
    w.add_argument("--json", action="store_true")
    w.set_defaults(func=cmd_warm_up)

    la = sub.add_parser("launch", help="start the node graph (each node in its own process)")
    la.add_argument("--params-file", help="ROS 2 params file for every node (default: config/workcell.yaml)")
    src = la.add_mutually_exclusive_group()
    src.add_argument("--synthetic", action="store_true", help="source: the live synthetic workcell")
    src.add_argument("--bag", metavar="DIR", help="source: play this rosbag2 directory")
    mode = la.add_mutually_exclusive_group()
    mode.add_argument("--processes", dest="single_process", action="store_false",
                      help="one process per node (default)")
    mode.add_argument("--single-process", dest="single_process", action="store_true",
                      help="all nodes in this process, one executor")
    la.add_argument("--domain", type=int, help="ROS_DOMAIN_ID for the graph")
    la.add_argument("--role", choices=("all", "cameras", "robot"), default="all",
                    help="the nodes of this host: cameras (source + segmenters), robot (fusion + tracker), all")
    la.add_argument("--transport", choices=("auto", "raw", "compressed"), default="auto",
                    help="the segmenters' image transport: raw Images or image_transport's compressed topics "
                         "(.../compressedDepth, .../compressed); auto (default): a bag's own layout, else the "
                         "params file's")
    la.add_argument("--peers", metavar="IP,...", help="the other hosts (ROS_STATIC_PEERS; also SUBNET discovery "
                    "and config/fastdds_hosts.xml unless set)")
    la.set_defaults(func=cmd_launch, single_process=False)
    return p


def main(argv: list[str] | None = None) -> int:
    """The ``fivesix`` entry point: parse ``argv`` (default: the command line) and run the sub-command;
    returns its exit code."""
    args = build_parser().parse_args(argv)
    if args.cmd == "synth" and not args.dataset and args.motion is None and (args.subject is None or args.action is None):
        print("fivesix synth: give --subject and --action, or --motion CSV, or --dataset 5six|motions", file=sys.stderr)
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
