"""Render a sequence to disk: a rosbag2 (mcap) directory, ``groundtruth.csv``, ``workcell.yaml``.

Layout of ``--out DIR`` for one sequence::

    DIR/bag/                 rosbag2 directory (metadata.yaml + .mcap)
    DIR/groundtruth.csv      t, nine joints' xyz, nine observed flags (one row per frame)
    DIR/workcell.yaml        the params file: perturbed extrinsics, segmentation mode
    DIR/truth.yaml           the rendering (true) extrinsics of every camera, for detection scoring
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
from .rig import perturbed_extrinsics
from .workcell import Workcell, WorkcellFrame

GT_COLUMNS = ["t"] + xyz_columns() + [f"{n}_observed" for n in JOINT_NAMES]


def workcell_config(wc: Workcell) -> dict[str, dict]:
    """The camera table a calibrated workcell would have: perturbed extrinsics, modes."""
    ext = perturbed_extrinsics(wc.rig, wc.seq.seed)
    mode = "background" if wc.seq.street_clothes else "colour"
    return {c.name: camera_entry(ext[c.name], base_name=c.name, near=c.near, segmentation=mode)
            for c in wc.rig}


TRUTH_KEY = "rendering_extrinsics"


def write_truth_yaml(path: str | Path, rig) -> None:
    """Write the rig's rendering (true) extrinsics, camera (IR optical) -> workcell, as
    ``rendering_extrinsics: {name: {translation: [x, y, z], rotation: [qx, qy, qz, qw]}}``."""
    from ..transforms import matrix_to_quat

    cams = {}
    for c in rig:
        q = matrix_to_quat(c.T_world_cam[:3, :3])
        cams[c.name] = {"translation": [round(float(x), 9) for x in c.T_world_cam[:3, 3]],
                        "rotation": [round(float(x), 12) for x in q], "serial": c.serial, "near": bool(c.near)}
    text = ("# Ground truth of a synthetic sequence: the poses the cameras were rendered from (camera ->\n"
            "# workcell). workcell.yaml beside it holds the calibrated ones (about 5 mm / 0.3 deg off).\n")
    Path(path).write_text(text + yaml.safe_dump({TRUTH_KEY: cams}, sort_keys=False, default_flow_style=None))


def read_truth_yaml(path: str | Path) -> dict[str, np.ndarray]:
    """{camera: 4x4 T_world_cam} from a truth.yaml. Raises ValueError naming the path and the
    problem for a missing file or a malformed entry."""
    from ..transforms import from_translation_quat

    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"{p}: cannot read the rendering extrinsics: {e}") from None
    cams = doc.get(TRUTH_KEY) if isinstance(doc, dict) else None
    if not isinstance(cams, dict) or not cams:
        raise ValueError(f"{p}: expected a non-empty '{TRUTH_KEY}' mapping")
    out = {}
    for name, e in cams.items():
        try:
            t = np.asarray(e["translation"], dtype=float).reshape(3)
            q = np.asarray(e["rotation"], dtype=float).reshape(4)
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{p}: {TRUTH_KEY}.{name}: expected translation [3] and rotation [4]") from None
        if not (np.isfinite(t).all() and np.isfinite(q).all()) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
            raise ValueError(f"{p}: {TRUTH_KEY}.{name}: non-finite values or not a unit quaternion")
        out[str(name)] = from_translation_quat(t, q)
    return out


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


def write_sequence(wc: Workcell, out: str | Path, *, points: bool = True, progress=None,
                   compressed: bool = False, jpeg_quality: int | None = None) -> dict:
    """Render every frame of ``wc`` into ``out``; returns a summary (counts, sizes, timing).

    ``compressed``: depth and colour in image_transport's compressed layout, as workcell bags are
    usually recorded (:class:`~fivesix_tracking.bag.writer.SynthBagWriter`; ``jpeg_quality``
    of the colour, default kinect2_bridge's 90). The summary's ``camera_bytes`` are the CDR
    bytes of the camera topics (``/<camera>/sd/*``) before the storage's zstd."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    header = (f"# fivesix_tracking workcell parameters for the synthetic sequence {wc.seq.name}\n"
              "# Extrinsics are the calibrated ones (about 5 mm / 0.3 deg off the rendering truth).\n")
    write_workcell_yaml(out / "workcell.yaml", workcell_config(wc), header=header)
    write_truth_yaml(out / "truth.yaml", wc.rig)
    (out / "body.yaml").write_text(yaml.safe_dump(measured_body(wc), sort_keys=False))
    t0 = time.perf_counter()
    render0 = wc.render_s
    n = 0
    extra = {"jpeg_quality": jpeg_quality} if jpeg_quality is not None else {}
    with SynthBagWriter(out / "bag", points=points, custom_data={"fivesix.sequence": wc.seq.name},
                        compressed=compressed, **extra) as bag, \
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
        camera_bytes = sum(n for t, n in bag.bytes_by_topic.items() if "/sd/" in t)
    wall = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in (out / "bag").rglob("*") if p.is_file())
    return {"sequence": wc.seq.name, "frames": n, "messages": counts, "bag_bytes": size, "camera_bytes": camera_bytes,
            "layout": "compressed" if compressed else "raw",
            "render_ms_per_frame": 1000.0 * (wc.render_s - render0) / max(n, 1), "wall_s": wall, "out": str(out)}


def read_groundtruth(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (N,), joints (N, 9, 3), observed (N, 9) bool) from a groundtruth.csv."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or rows[0] != GT_COLUMNS:
        raise ValueError(f"{path}: not a groundtruth.csv (header differs from {GT_COLUMNS[:4]}...)")
    a = np.array(rows[1:], dtype=np.float64).reshape(-1, len(GT_COLUMNS))
    return a[:, 0], a[:, 1:28].reshape(-1, 9, 3), a[:, 28:].astype(bool)
