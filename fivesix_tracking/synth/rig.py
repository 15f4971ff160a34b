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
from ..transforms import axis_angle, from_translation_quat, invert, look_at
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
    """Read a rig YAML (format in the module docstring); a relative path that does not exist is
    also looked for among the package's shipped files (``config/rigs/NAME.yaml`` works from any
    directory). Raises RigError naming the path."""
    path = Path(path)
    if not path.exists() and not path.is_absolute():
        from ..shipped import shipped_file

        shipped = shipped_file(str(path))
        path = shipped if shipped is not None else path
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


def rig_params_text(rig: list[SimCamera], rig_file: str, base_text: str, seed: int = 11) -> str:
    """The params file of a rig for the node graph: ``base_text`` (the shipped
    ``config/workcell.yaml``) with its camera table replaced by the rig's cameras (calibrated
    extrinsics: the rendering poses perturbed as ``fivesix synth`` does for sequence seed
    ``seed``; 11 is subject 1, action 1), its per-camera segmenter blocks replaced by ones for
    the rig's cameras (no pixel seed box: the robot segmentation is off where no seed region is
    known; the background threshold by near / far), and a ``synthetic_workcell`` block naming
    ``rig_file`` so ``fivesix launch --synthetic`` renders the same rig. Raises RigError when
    ``base_text`` lacks the sections it replaces."""
    from ..config import camera_entry

    lines = base_text.splitlines()
    try:
        a = next(i for i, ln in enumerate(lines) if ln.strip().startswith("cameras: ["))
        b = next(i for i, ln in enumerate(lines) if i > a and ln.strip().startswith("# ---- segmenter"))
        c = next(i for i, ln in enumerate(lines) if ln.startswith("# ---- per-camera segmenter values"))
        d = next(i for i, ln in enumerate(lines) if i > c and ln.startswith("# ---- fusion"))
    except StopIteration:
        raise RigError("base params file lacks the camera table or the per-camera segmenter section") from None
    ext = perturbed_extrinsics(rig, seed)
    table = [f"    cameras: [{', '.join(c.name for c in rig)}]"]
    for cam in rig:
        e = camera_entry(ext[cam.name], base_name=cam.name, near=cam.near, segmentation="colour")
        table += [f"    {cam.name}:", f"      base_name: {cam.name}",
                  f"      translation: {e['translation']}   # camera -> workcell (m), calibrated",
                  f"      rotation: {e['rotation']}   # unit quaternion x y z w",
                  f"      near: {'true' if cam.near else 'false'}",
                  "      segmentation: colour", ""]
    per = ["# ---- per-camera segmenter values -----------------------------------------------------------",
           "# background.threshold_mm: 100 for the near cameras, 50 for the far ones (thesis 3.2.1.2).", ]
    for cam in rig:
        per += [f"segmenter_{cam.name}:", "  ros__parameters:", "    segmenter:", "      detection:",
                f"        background: {{threshold_mm: {100.0 if cam.near else 50.0}}}"]
    per += ["", "# ---- the synthetic workcell renders this rig (fivesix launch --synthetic) ----------------",
            "synthetic_workcell:", "  ros__parameters:", f"    rig: {rig_file}", ""]
    out = lines[:a] + table + lines[b:c] + per + lines[d:]
    return "\n".join(out) + "\n"


def write_rig_params(rig_file: str | Path, base_params: str | Path | None = None) -> Path:
    """Write ``<rig>.workcell.yaml`` beside ``rig_file`` (config/rigs/NAME.yaml) from the shipped
    ``config/workcell.yaml`` (or ``base_params``) by :func:`rig_params_text`; returns its path.
    Rerun after a change of config/workcell.yaml: ``python -m fivesix_tracking.synth.rig
    config/rigs/*.yaml`` (test_rigs.py checks the files are what this makes)."""
    from ..shipped import shipped_file

    rig_file = Path(rig_file)
    base = Path(base_params) if base_params is not None else shipped_file("config/workcell.yaml")
    if base is None or not base.is_file():
        raise RigError("config/workcell.yaml not found (give base_params)")
    name = rig_file.stem
    text = rig_params_text(load_rig(rig_file), f"config/rigs/{rig_file.name}", base.read_text())
    text = text.replace(
        '# fivesix_tracking: the ROS 2 params file of the default synthetic rig (DESIGN, "Configuration").',
        f"# fivesix_tracking: the ROS 2 params file of the rig config/rigs/{name}.yaml (issue 11), made from\n"
        f"# config/workcell.yaml by synth.rig.rig_params_text: the camera table and per-camera blocks are this rig's.",
        1).replace("writes for the default rig:", "writes with --rig for this rig:")
    out = rig_file.with_name(f"{name}.workcell.yaml")
    out.write_text(text)
    return out



def perturbed_extrinsics(rig: list[SimCamera], seed: int, trans_sd_m: float = 0.005 / np.sqrt(3),
                         rot_deg: float = 0.3) -> dict[str, np.ndarray]:
    """The calibration a workcell would have: truth perturbed by ~5 mm and ~0.3 deg."""
    r = np.random.default_rng([seed, 7919])
    out = {}
    for cam in rig:
        T = cam.T_world_cam.copy()
        axis = r.normal(size=3)
        ang = np.deg2rad(rot_deg) * r.uniform(0.7, 1.3)
        T[:3, :3] = axis_angle(axis, ang) @ T[:3, :3]
        T[:3, 3] = T[:3, 3] + r.normal(0.0, trans_sd_m, 3)
        out[cam.name] = T
    return out


if __name__ == "__main__":
    import sys

    for arg in sys.argv[1:]:
        if not arg.endswith(".workcell.yaml"):
            print(write_rig_params(arg))

