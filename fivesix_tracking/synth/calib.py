"""Real Kinect v2 calibrations (iai_kinect2 format) for the simulated sensors.

The package ships the values it needs in ``fivesix_tracking/data/kinect2_calib.yaml``, extracted
from the iai_kinect2 per-serial OpenCV YAML files (Apache-2.0) by :func:`extract`, so a fresh
clone renders without the original folder. Each entry holds the IR (depth) camera matrix and
distortion, the colour camera matrix (1920x1080), the colour<-IR pose and ``depthShift`` (mm).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

SHIPPED = "kinect2_calib.yaml"


class CalibError(ValueError):
    """A calibration file or entry is missing or malformed."""


@dataclass(frozen=True)
class KinectCalib:
    serial: str
    ir_K: np.ndarray  # (3, 3), 512x424
    ir_dist: np.ndarray  # (5,)
    color_K: np.ndarray  # (3, 3), 1920x1080
    color_R: np.ndarray  # (3, 3): p_color = R p_ir + t
    color_t: np.ndarray  # (3,) metres
    depth_shift_mm: float


def _read_opencv(path: Path) -> dict:
    import cv2  # only needed for extraction from the original files

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise CalibError(f"cannot open calibration file {path}")
    out = {}
    for key in ("cameraMatrix", "distortionCoefficients", "rotation", "translation", "depthShift"):
        node = fs.getNode(key)
        if node.empty():
            continue
        out[key] = node.real() if node.isReal() else node.mat()
    fs.release()
    return out


def extract(src: Path, dst: Path) -> list[str]:
    """Write the shipped YAML from an iai_kinect2 data folder; returns the serials written."""
    entries = {}
    for d in sorted(Path(src).iterdir()):
        need = [d / f"calib_{n}.yaml" for n in ("ir", "color", "pose", "depth")]
        if not all(p.exists() for p in need):
            continue
        ir, col, pose, dep = (_read_opencv(p) for p in need)
        entries[d.name] = {
            "ir_K": ir["cameraMatrix"].reshape(9).tolist(),
            "ir_dist": ir["distortionCoefficients"].reshape(-1)[:5].tolist(),
            "color_K": col["cameraMatrix"].reshape(9).tolist(),
            "color_R": pose["rotation"].reshape(9).tolist(),
            "color_t": pose["translation"].reshape(3).tolist(),
            "depth_shift_mm": float(dep["depthShift"]),
        }
    header = ("# Kinect v2 calibrations from code-iai/iai_kinect2 kinect2_bridge/data/<serial>/\n"
              "# (Apache-2.0), extracted by fivesix_tracking.synth.calib.extract.\n")
    Path(dst).write_text(header + yaml.safe_dump(entries, sort_keys=True))
    return list(entries)


def load(serial: str | None = None) -> dict[str, KinectCalib] | KinectCalib:
    """All shipped calibrations by serial, or the one for ``serial`` (raises CalibError)."""
    text = resources.files("fivesix_tracking").joinpath("data", SHIPPED).read_text()
    raw = yaml.safe_load(text)
    out = {}
    for s, e in raw.items():
        out[str(s)] = KinectCalib(
            serial=str(s),
            ir_K=np.array(e["ir_K"]).reshape(3, 3),
            ir_dist=np.array(e["ir_dist"]),
            color_K=np.array(e["color_K"]).reshape(3, 3),
            color_R=np.array(e["color_R"]).reshape(3, 3),
            color_t=np.array(e["color_t"]),
            depth_shift_mm=float(e["depth_shift_mm"]),
        )
    if serial is None:
        return out
    if serial not in out:
        raise CalibError(f"no shipped calibration for serial {serial!r}; have {sorted(out)}")
    return out[serial]
