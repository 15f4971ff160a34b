"""Body and realism (synth.workcell.BODIES, synth.realism) side by side, in one run: detection
and tracking.

    .venv/bin/python bench/realism_bench.py [--sequences 1:5,2:4,3:6,4:2,5:1] [--frames 40]
        [--configs capsules:clean,mesh:clean,mesh:thesis] [--costs] [--json out.json] [--md out.md]

For each body:realism pair of ``--configs`` (default: before issue 12, the skinned body alone,
the new default), on the same subset of 5six sequences (subject:action, at most ``--frames``
frames each): detection (person-mask IoU per camera, fused_within_3cm; evaluation's
detection scorer) and tracking (A@10cm and E of the ``default`` and ``seed`` profiles on the
fused clouds), plus render ms per four-camera frame (the detection pass's renders, after a
warm-up frame; wall and process CPU time); ``--costs`` adds the CPU cost of each effect group.
Prints JSON (and writes it and a markdown table when asked).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fivesix_tracking.evaluation import (detection_scores_sequence, detect_sequence, score, summarise_detection,
                                         track_sequence)
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.realism import LEVELS
from fivesix_tracking.synth.workcell import BODIES, Workcell

DEFAULT_SUBSET = "1:5,2:4,3:6,4:2,5:1"  # one sequence of every subject; actions 1, 2, 4, 5, 6


def _render_ms(level, subject: int, action: int, frames: int, body: str | None = None) -> tuple[float, float]:
    """(wall, process CPU) ms per four-camera frame of ``level`` (a name or a Realism) with
    ``body`` (None: the default body)."""
    seq = sequence(subject, action, n_frames=frames + 1)
    seq.realism = level if isinstance(level, str) else None
    if body:
        seq.body = body
    wc = Workcell(seq, realism=None if isinstance(level, str) else level)
    it = wc.frames()
    next(it)  # numba compile / cache load
    t0, c0 = time.perf_counter(), time.process_time()
    n = max(sum(1 for _ in it), 1)
    return 1000.0 * (time.perf_counter() - t0) / n, 1000.0 * (time.process_time() - c0) / n


#: the effects grouped as they cost render time (bench --costs: thesis without each group)
COST_GROUPS = {"motion_blur": ("blur_window_s",), "multipath": ("multipath_mm",),
               "lateral": ("lateral_sd_px",), "bilateral": ("bilateral_gain",),
               "shadows_highlights": ("shadows", "highlights"), "mjpeg": ("jpeg_quality",),
               "clutter": ("nurse_fraction", "trolley", "drapes")}


def render_costs(frames: int = 10) -> dict:
    """CPU ms per frame (s1_a2) of clean, thesis, and thesis without each of COST_GROUPS."""
    from fivesix_tracking.synth.realism import THESIS

    out = {"clean": round(_render_ms("clean", 1, 2, frames)[1], 1), "thesis": round(_render_ms("thesis", 1, 2, frames)[1], 1)}
    for g, names in COST_GROUPS.items():
        out[f"thesis_without_{g}"] = round(_render_ms(THESIS.without(*names), 1, 2, frames)[1], 1)
    return out


#: the data compared by default: the renderer before issue 12 (capsules, clean), the skinned
#: body alone, and the new default (mesh, thesis)
DEFAULT_CONFIGS = "capsules:clean,mesh:clean,mesh:thesis"


def run(subset: list[tuple[int, int]], frames: int, configs: list[tuple[str, str]] | None = None) -> dict:
    """Detection and tracking scores of each (body, realism) of ``configs`` on ``subset``."""
    configs = configs or [("mesh", "clean"), ("mesh", "thesis")]
    out: dict = {"benchmark": "realism", "sequences": [f"s{s}_a{a}" for s, a in subset], "frames_max": frames,
                 "levels": {}}
    for body, level in configs:
        rows, datas = [], []
        for s, a in subset:
            seq = sequence(s, a)
            seq.n_frames = min(seq.n_frames, frames)
            seq.realism, seq.body = level, body
            rows += detection_scores_sequence(seq)
            datas.append(detect_sequence(seq))
        det = summarise_detection(rows)
        ious = [v.get("iou") for v in det["cameras"].values() if v.get("iou") is not None]
        res = {"body": body, "realism": level,
               "detection": {"iou_mean": float(np.mean(ious)) if ious else None,
                             "iou": {c: v.get("iou") for c, v in det["cameras"].items()},
                             "fused_within_3cm": det["fused_within_3cm"],
                             "arm_surface_coverage": det["arm_surface_coverage"], "frames": det["frames"]},
               "tracking": {}}
        for prof in ("default", "seed"):
            outs = [track_sequence(d, prof) for d in datas]
            sc = score(datas, outs, False)
            res["tracking"][prof] = {"accuracy_10cm": sc.get("accuracy_10cm"), "mean_error_mm": sc.get("mean_error_mm"),
                                     "per_sequence": {d.name: score([d], [o], False).get("accuracy_10cm")
                                                      for d, o in zip(datas, outs)}}
        res["sets"] = int(sum(len(d.clouds) for d in datas))
        wall, cpu = _render_ms(level, 1, 2, 10, body)
        res["render_ms_per_frame"], res["render_cpu_ms_per_frame"] = round(wall, 1), round(cpu, 1)
        out["levels"][f"{body}+{level}"] = res
    out["render_target_ms"] = 150
    return out


def markdown(r: dict) -> str:
    """The markdown table of a :func:`run` result: one column per (body, realism)."""
    names = list(r["levels"])
    L = [r["levels"][n] for n in names]
    f = lambda x, s=".3f": "-" if x is None else format(x, s)  # noqa: E731

    def row(label, get, fmt=".3f"):
        return f"| {label} | " + " | ".join(f(get(x), fmt) for x in L) + " |"
    lines = [f"Body and realism side by side on {', '.join(r['sequences'])} (at most {r['frames_max']} frames each)",
             "", "| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names),
             row("detection IoU (mean of cameras)", lambda x: x["detection"]["iou_mean"]),
             row("fused within 3 cm", lambda x: x["detection"]["fused_within_3cm"]),
             row("arm surface covered", lambda x: x["detection"]["arm_surface_coverage"])]
    for p in ("default", "seed"):
        lines.append(row(f"{p}: A@10cm", lambda x: x["tracking"][p]["accuracy_10cm"], ".4f"))
        lines.append(row(f"{p}: E (mm)", lambda x: x["tracking"][p]["mean_error_mm"], ".1f"))
    lines.append(row("fused sets", lambda x: x["sets"], "d"))
    lines.append(row("render ms / four-camera frame (s1_a2, wall)", lambda x: x["render_ms_per_frame"], ".1f"))
    lines.append(row("render CPU ms / frame (s1_a2)", lambda x: x["render_cpu_ms_per_frame"], ".1f"))
    if "render_costs" in r:
        lines += ["", "Render CPU ms per frame, thesis without each effect group:", ""]
        lines += [f"- {k}: {v}" for k, v in r["render_costs"].items()]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sequences", default=DEFAULT_SUBSET, help="subject:action pairs, comma separated")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--configs", default=DEFAULT_CONFIGS, help="body:realism pairs, comma separated")
    ap.add_argument("--costs", action="store_true", help="also the render cost of each effect group")
    ap.add_argument("--json")
    ap.add_argument("--md")
    a = ap.parse_args()
    subset = [tuple(int(x) for x in p.split(":")) for p in a.sequences.split(",")]
    assert set(LEVELS) >= {"clean", "thesis"}
    configs = [tuple(p.split(":")) for p in a.configs.split(",")]
    for body, level in configs:
        if level not in LEVELS or body not in BODIES:
            ap.error(f"bad config {body}:{level}: body one of {BODIES}, realism one of {sorted(LEVELS)}")
    r = run(subset, a.frames, configs)
    if a.costs:
        r["render_costs"] = render_costs()
    text = json.dumps(r, indent=1)
    print(text)
    if a.json:
        Path(a.json).write_text(text)
    if a.md:
        Path(a.md).write_text(markdown(r))


if __name__ == "__main__":
    main()
