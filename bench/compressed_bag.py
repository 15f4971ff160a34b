"""Raw vs image_transport-compressed bags of one sequence, in one run: sizes, codec cost, detection.

    .venv/bin/python bench/compressed_bag.py [--subject 1] [--action 1] [--frames 25] [--points]
                                             [--out out/compressed_bench] [--json out.json]

Renders the sequence twice (the renderer is seeded: the same frames) with ``fivesix synth``'s
writer, raw and ``--compressed``, and reports:

* ``bag_bytes``: each bag directory on disk (mcap, zstd chunks; ground truth raw in both);
* ``camera_cdr_bytes``: the camera topics' (``/<camera>/sd/*``) serialized bytes, what goes over
  DDS and what ``ros2 bag record`` stores before its storage compression;
* ``camera_disk_bytes``: the camera topics alone rewritten into a zstd mcap bag, as a recording
  of only the drivers' topics holds them;
* ``codec_ms``: median encode / decode ms of one 512x424 depth (PNG) and colour (JPEG) image
  (this machine, under whatever load it has);
* ``detection``: ``fivesix eval --stage detection`` of both bags (per-camera IoU,
  fused_within_3cm), and the seed tracker's A@10cm and E on both.

Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def _dir_bytes(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def camera_only(src: Path, dst: Path) -> tuple[int, int]:
    """Copy ``src``'s camera topics into a new zstd mcap bag ``dst``: (CDR bytes, bytes on disk)."""
    from rosbags.rosbag2 import Reader, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    cdr = 0
    with Reader(src) as r:
        w = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with w:
            keep = [c for c in r.connections if "/sd/" in c.topic]
            conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts,
                                            offered_qos_profiles=c.ext.offered_qos_profiles) for c in keep}
            for c, t, raw in r.messages(keep):
                w.write(conns[c.id], t, raw)
                cdr += len(raw)
    return cdr, _dir_bytes(dst)


def codec_ms(seq_dir: Path, repeat: int = 5) -> dict:
    """Median ms to encode / decode one depth (PNG) and one colour (JPEG) image of the raw bag."""
    from fivesix_tracking import compressed_image as ci
    from fivesix_tracking.bag import open_bag

    with open_bag(seq_dir / "bag") as r:
        depth = next(rec.payload for rec in r.messages(["/kinect2_1/sd/image_depth_rect"])).copy()
        colour = next(rec.payload for rec in r.messages(["/kinect2_1/sd/image_color_rect"])).copy()
    out = {}
    for name, enc, dec in (("depth_png", lambda: ci.encode_depth(depth), ci.decode_depth),
                           ("colour_jpeg", lambda: ci.encode_colour(colour), ci.decode_colour)):
        te, td = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fmt, data = enc()
            te.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dec(fmt, data)
            td.append(time.perf_counter() - t0)
        out[name] = {"encode_ms": round(1000 * float(np.median(te)), 2),
                     "decode_ms": round(1000 * float(np.median(td)), 2), "bytes": len(data),
                     "raw_bytes": int(depth.nbytes if name == "depth_png" else colour.nbytes)}
    return out


def detection(seq_dir: Path) -> dict:
    """Detection scores and the seed tracker's accuracy on one sequence directory."""
    from fivesix_tracking.evaluation import detect_bag, detection_scores, score, track_sequence

    args = SimpleNamespace(bags=[str(seq_dir)], cameras=None)
    d = detection_scores(args)
    data = detect_bag(seq_dir)
    t = score([data], [track_sequence(data, "seed")])
    return {"fused_within_3cm": d["fused_within_3cm"], "arm_surface_coverage": d["arm_surface_coverage"],
            "iou": {c: round(v["iou"], 4) for c, v in d["cameras"].items()},
            "seed_accuracy_10cm": t["accuracy_10cm"], "seed_mean_error_mm": t["mean_error_mm"],
            "scored_frames": t["frames"]}


def main() -> None:
    """Run the comparison (see the module docstring) and print its JSON."""
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.output import write_sequence
    from fivesix_tracking.synth.workcell import Workcell

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--subject", type=int, default=1)
    ap.add_argument("--action", type=int, default=1)
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--points", action="store_true", help="include sd/points (7 MB a camera frame, raw in both)")
    ap.add_argument("--out", default="out/compressed_bench")
    ap.add_argument("--json", help="also write the JSON here")
    a = ap.parse_args()
    out = Path(a.out)
    shutil.rmtree(out, ignore_errors=True)
    res: dict = {"sequence": f"s{a.subject}_a{a.action}", "frames": a.frames, "points": a.points}
    for layout in ("raw", "compressed"):
        d = out / layout
        t0 = time.perf_counter()
        s = write_sequence(Workcell(sequence(a.subject, a.action, fps=5.0, n_frames=a.frames)), d, points=a.points,
                           compressed=layout == "compressed")
        cdr, disk = camera_only(d / "bag", out / f"{layout}_camera_only")
        res[layout] = {"bag_bytes": s["bag_bytes"], "camera_cdr_bytes": cdr, "camera_disk_bytes": disk,
                       "write_s": round(time.perf_counter() - t0, 1), "detection": detection(d)}
    for k in ("bag_bytes", "camera_cdr_bytes", "camera_disk_bytes"):
        res[f"ratio_{k}"] = round(res["raw"][k] / res["compressed"][k], 2)
    res["codec_ms"] = codec_ms(out / "raw")
    text = json.dumps(res, indent=1)
    print(text)
    if a.json:
        Path(a.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
