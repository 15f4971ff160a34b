"""The workcell params file (``config/workcell.yaml``): a ROS 2 params file shared by all nodes.

Layout (DESIGN, "Configuration")::

    /**:
      ros__parameters:
        workcell_frame: workcell
        cameras: [kinect2_1, kinect2_2, kinect2_3, kinect2_4]
        kinect2_1:
          base_name: kinect2_1
          translation: [x, y, z]            # camera (IR optical) -> workcell, metres
          rotation: [qx, qy, qz, qw]
          near: true                        # near cameras use the 100 mm background threshold
          segmentation: colour              # or background (street clothes)

``/**`` applies the block to every node, so ``--ros-args --params-file`` gives each node the
same camera table; node-specific blocks (``fusion:``, ``tracker:``) sit beside it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .transforms import from_translation_quat, matrix_to_quat

WILDCARD = "/**"


class ConfigError(ValueError):
    """A params file is missing, malformed, or lacks a key; the message names the key."""


@dataclass(frozen=True)
class CameraConfig:
    name: str
    base_name: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]  # x, y, z, w
    near: bool
    segmentation: str  # "colour" | "background"

    @property
    def T_world_cam(self) -> np.ndarray:
        """The 4x4 camera -> workcell transform of ``translation`` and ``rotation``."""
        return from_translation_quat(self.translation, self.rotation)

    @property
    def frame_id(self) -> str:
        """The frame of the camera's depth images and clouds, ``<base_name>_ir_optical_frame``."""
        return f"{self.base_name}_ir_optical_frame"


SEGMENTATION_MODES = ("colour", "background")


def camera_entry(T_world_cam: np.ndarray, *, base_name: str, near: bool, segmentation: str) -> dict:
    """One camera's entry of the camera table (workcell.yaml): ``T_world_cam`` as translation and quaternion
    (x, y, z, w), with its base name, near flag and segmentation mode."""
    q = matrix_to_quat(T_world_cam[:3, :3])
    return {
        "base_name": base_name,
        "translation": [round(float(x), 6) for x in T_world_cam[:3, 3]],
        "rotation": [round(float(x), 9) for x in q],
        "near": bool(near),
        "segmentation": segmentation,
    }


def write_workcell_yaml(path: str | Path, cameras: dict[str, dict], extra: dict | None = None,
                        header: str = "") -> None:
    """Write a params file with the camera table under ``/**`` and ``extra`` node blocks."""
    params = {"workcell_frame": "workcell", "cameras": list(cameras)}
    params.update(cameras)
    doc = {WILDCARD: {"ros__parameters": params}}
    if extra:
        doc.update(extra)
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    Path(path).write_text(header + text)


def _get(d: dict, key: str, where: str):
    if not isinstance(d, dict) or key not in d:
        raise ConfigError(f"{where}: missing key '{key}'")
    return d[key]


def _floats(v, n: int, key: str) -> tuple[float, ...]:
    try:
        a = np.asarray(v, dtype=np.float64).reshape(n)
    except (TypeError, ValueError):
        raise ConfigError(f"{key}: expected a list of {n} numbers, got {v!r}") from None
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{key}: expected finite numbers, got {v!r}")
    return tuple(float(x) for x in a)


def load_params(path: str | Path) -> dict:
    """The ``/**`` ros__parameters of a params file. Raises ConfigError naming the problem."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"params file {path} does not exist") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"params file {path} is not valid YAML: {e}") from None
    block = _get(doc, WILDCARD, str(path))
    return _get(block, "ros__parameters", f"{path}: {WILDCARD}")


def load_cameras(path: str | Path) -> list[CameraConfig]:
    """The camera table of a params file, validated (key names in every error)."""
    params = load_params(path)
    names = _get(params, "cameras", f"{path}: {WILDCARD}.ros__parameters")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{path}: 'cameras' must be a non-empty list of camera names, got {names!r}")
    out = []
    for n in names:
        c = _get(params, n, f"{path}: {WILDCARD}.ros__parameters")
        key = f"{path}: {n}"
        seg = str(c.get("segmentation", "colour"))
        if seg not in SEGMENTATION_MODES:
            raise ConfigError(f"{key}.segmentation: expected one of {SEGMENTATION_MODES}, got {seg!r}")
        rot = _floats(_get(c, "rotation", key), 4, f"{key}.rotation")
        if abs(np.linalg.norm(rot) - 1.0) > 1e-3:
            raise ConfigError(f"{key}.rotation: expected a unit quaternion [x, y, z, w], norm is {np.linalg.norm(rot):.4f}")
        out.append(CameraConfig(
            name=n,
            base_name=str(c.get("base_name", n)),
            translation=_floats(_get(c, "translation", key), 3, f"{key}.translation"),
            rotation=rot,
            near=bool(c.get("near", True)),
            segmentation=seg,
        ))
    return out
