"""The camera rig: where each simulated Kinect v2 is, and which real calibration it carries.

Default: four sensors at the top corners of the workcell looking down at the clinician's
station (thesis section 4.1), 1 and 2 near (about 1.2-1.4 m from the person), 3 and 4 far
(about 2.4 m). ``--rig FILE.yaml`` replaces it::

    cameras:
      - name: kinect2_1
        serial: "001530565347"      # a shipped calibration: intrinsics, depthShift, colour pose
        position: [-0.30, -1.00, 2.20]
        look_at: [0.20, 0.0, 1.15]   # or rotation: [qx, qy, qz, qw] (camera -> workcell)
        near: true                   # optional; background threshold class
        intrinsics: {fx: 365.0, fy: 365.0, cx: 256.0, cy: 212.0}   # optional override
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..camera import Intrinsics
from ..transforms import from_translation_quat, invert, look_at
from .calib import CalibError, KinectCalib, load


class RigError(ValueError):
    """A rig file is missing, malformed or names an unknown calibration."""


@dataclass(frozen=True)
class SimCamera:
    name: str
    serial: str
    T_world_cam: np.ndarray  # camera (optical) -> workcell, the rendering truth
    intrinsics: Intrinsics
    calib: KinectCalib
    near: bool

    @property
    def T_cam_world(self) -> np.ndarray:
        """The 4x4 workcell -> camera transform."""
        return invert(self.T_world_cam)


DEFAULT_RIG = [
    ("kinect2_1", "001530565347", (-0.30, -1.00, 2.20), (0.22, 0.05, 1.10), True),
    ("kinect2_2", "002061565347", (-0.30, 1.00, 2.20), (0.22, -0.05, 1.10), True),
    ("kinect2_3", "017436750747", (2.05, -1.05, 2.25), (0.10, 0.10, 1.05), False),
    ("kinect2_4", "155954635247", (2.05, 1.05, 2.25), (0.10, -0.10, 1.05), False),
]


def _intrinsics(calib: KinectCalib, override: dict | None = None) -> Intrinsics:
    K = calib.ir_K
    vals = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
    if override:
        for k in override:
            if k not in vals:
                raise RigError(f"unknown intrinsics key {k!r}; expected fx, fy, cx, cy")
            vals[k] = float(override[k])
    return Intrinsics(distortion=tuple(float(x) for x in calib.ir_dist), **{k: float(v) for k, v in vals.items()})


def default_rig() -> list[SimCamera]:
    """The thesis's four Kinects (:data:`DEFAULT_RIG`) with their calibration files."""
    return [
        SimCamera(name, serial, look_at(pos, tgt), _intrinsics(load(serial)), load(serial), near)
        for name, serial, pos, tgt, near in DEFAULT_RIG
    ]


def _vec(entry: dict, key: str, n: int, where: str) -> np.ndarray:
    v = entry.get(key)
    try:
        a = np.asarray(v, dtype=np.float64).reshape(n)
    except (TypeError, ValueError):
        raise RigError(f"{where}: {key!r} must be a list of {n} numbers, got {v!r}") from None
    if not np.all(np.isfinite(a)):
        raise RigError(f"{where}: {key!r} has non-finite values {v!r}")
    return a


def load_rig(path: str | Path) -> list[SimCamera]:
    """Read a rig YAML (format in the module docstring). Raises RigError naming the path."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise RigError(f"rig file {path} does not exist") from None
    except yaml.YAMLError as e:
        raise RigError(f"rig file {path} is not valid YAML: {e}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("cameras"), list) or not doc["cameras"]:
        raise RigError(f"rig file {path}: expected a non-empty 'cameras' list")
    cams: list[SimCamera] = []
    names = set()
    for i, e in enumerate(doc["cameras"]):
        where = f"rig file {path}, camera {i}"
        if not isinstance(e, dict):
            raise RigError(f"{where}: expected a mapping")
        name = str(e.get("name", f"kinect2_{i + 1}"))
        if name in names:
            raise RigError(f"{where}: duplicate camera name {name!r}")
        names.add(name)
        serial = str(e.get("serial", DEFAULT_RIG[i % len(DEFAULT_RIG)][1]))
        try:
            calib = load(serial)
        except CalibError as err:
            raise RigError(f"{where}: {err}") from None
        pos = _vec(e, "position", 3, where)
        if "rotation" in e:
            T = from_translation_quat(pos, _vec(e, "rotation", 4, where))
        elif "look_at" in e:
            T = look_at(pos, _vec(e, "look_at", 3, where))
        else:
            raise RigError(f"{where}: needs 'look_at' or 'rotation'")
        intr = e.get("intrinsics")
        if intr is not None and not isinstance(intr, dict):
            raise RigError(f"{where}: 'intrinsics' must be a mapping of fx, fy, cx, cy")
        cams.append(SimCamera(name, serial, T, _intrinsics(calib, intr), calib, bool(e.get("near", True))))
    return cams
