"""Render a sequence to disk: a rosbag2 (mcap) directory, ``groundtruth.csv``, ``workcell.yaml``.

Layout of ``--out DIR`` for one sequence::

    DIR/bag/                 rosbag2 directory (metadata.yaml + .mcap)
    DIR/groundtruth.csv      t, nine joints' xyz, nine observed flags (one row per frame)
    DIR/workcell.yaml        the params file: perturbed extrinsics, segmentation mode
    DIR/body.yaml            the subject's measured body (for the seed profile; ~2 cm error)
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
import yaml

from ..bag.writer import SynthBagWriter
from ..config import camera_entry, write_workcell_yaml
from ..joints import JOINT_NAMES, xyz_columns
from .workcell import Workcell, WorkcellFrame, perturbed_extrinsics

GT_COLUMNS = ["t"] + xyz_columns() + [f"{n}_observed" for n in JOINT_NAMES]


def workcell_config(wc: Workcell) -> dict[str, dict]:
    """The camera table a calibrated workcell would have: perturbed extrinsics, modes."""
    ext = perturbed_extrinsics(wc.rig, wc.seq.seed)
    mode = "background" if wc.seq.street_clothes else "colour"
    return {c.name: camera_entry(ext[c.name], base_name=c.name, near=c.near, segmentation=mode)
            for c in wc.rig}


def gt_row(f: WorkcellFrame) -> list:
    """One row of ``groundtruth.csv`` (:data:`GT_COLUMNS`): the stamp (s), the joints (mm precision) and the
    observed flags."""
    return [f"{f.stamp_ns * 1e-9:.6f}"] + [f"{x:.5f}" for x in f.joints.reshape(-1)] + [int(o) for o in f.observed]


def start_pose_time(motion) -> float:
    """When the sequence first holds the thesis start pose (0 unless the person walks in first)."""
    labels = getattr(motion, "key_labels", None)
    if labels:
        for lab, t in zip(labels, motion.key_times):
            if lab == "start":
                return float(t)
    return 0.0


def measured_body(wc: Workcell, error_m: float = 0.02) -> dict:
    """What a person measuring the subject by hand would write (thesis 3.3.4): chest, neck, head
    and shoulders, about 2 cm off each, in the first frame of the start pose (for action 6,
    where the person walks in first, at the position reached at the table, as the thesis did).
    ``start_t`` is that time: the thesis's manual start frame."""
    r = np.random.default_rng([wc.seq.seed, 104729])
    t0 = start_pose_time(wc.seq.motion)
    j = wc.joints_at(t0)
    names = JOINT_NAMES
    body = {n: [round(float(x), 4) for x in j[i] + r.normal(0, error_m / np.sqrt(3), 3)]
            for i, n in enumerate(names) if n in ("chest", "neck", "head", "right_shoulder", "left_shoulder")}
    return {"subject": wc.seq.meta.get("subject"), "joints": body, "error_m": error_m, "start_t": round(t0, 3)}


def write_sequence(wc: Workcell, out: str | Path, *, points: bool = True, progress=None) -> dict:
    """Render every frame of ``wc`` into ``out``; returns a summary (counts, sizes, timing)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    header = (f"# fivesix_tracking workcell parameters for the synthetic sequence {wc.seq.name}\n"
              "# Extrinsics are the calibrated ones (about 5 mm / 0.3 deg off the rendering truth).\n")
    write_workcell_yaml(out / "workcell.yaml", workcell_config(wc), header=header)
    (out / "body.yaml").write_text(yaml.safe_dump(measured_body(wc), sort_keys=False))
    t0 = time.perf_counter()
    render0 = wc.render_s
    n = 0
    with SynthBagWriter(out / "bag", points=points, custom_data={"fivesix.sequence": wc.seq.name}) as bag, \
            open(out / "groundtruth.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(GT_COLUMNS)
        for f in wc.frames():
            for cam in f.cameras:
                bag.write_frame(cam)
            w.writerow(gt_row(f))
            n += 1
            if progress:
                progress(n, wc.seq.n_frames)
        counts = dict(bag.counts)
    wall = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in (out / "bag").rglob("*") if p.is_file())
    return {"sequence": wc.seq.name, "frames": n, "messages": counts, "bag_bytes": size,
            "render_ms_per_frame": 1000.0 * (wc.render_s - render0) / max(n, 1), "wall_s": wall, "out": str(out)}


def read_groundtruth(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (N,), joints (N, 9, 3), observed (N, 9) bool) from a groundtruth.csv."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or rows[0] != GT_COLUMNS:
        raise ValueError(f"{path}: not a groundtruth.csv (header differs from {GT_COLUMNS[:4]}...)")
    a = np.array(rows[1:], dtype=np.float64).reshape(-1, len(GT_COLUMNS))
    return a[:, 0], a[:, 1:28].reshape(-1, 9, 3), a[:, 28:].astype(bool)
