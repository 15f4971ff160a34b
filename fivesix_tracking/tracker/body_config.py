"""The per-subject body config (thesis 3.3.4): the fixed chest, neck, head and shoulders.

The synthetic benchmark writes one beside every sequence as ``body.yaml``::

    subject: 1
    joints:
      chest: [x, y, z]            # workcell frame, metres
      neck: [x, y, z]
      head: [x, y, z]
      right_shoulder: [x, y, z]
      left_shoulder: [x, y, z]
    error_m: 0.02                 # how far off the hand measurement may be (informative)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

BODY_JOINTS: tuple[str, ...] = ("chest", "neck", "head", "right_shoulder", "left_shoulder")


class BodyConfigError(ValueError):
    """A body config is missing, malformed or lacks a key; the message names the path and key."""


def shoulder_of(body: Any, side: str) -> np.ndarray:
    """``body.right_shoulder`` or ``body.left_shoulder`` by ``side`` (a BodyConfig, a TorsoState)."""
    if side == "right":
        return body.right_shoulder
    if side == "left":
        return body.left_shoulder
    raise ValueError(f"side must be 'right' or 'left', got {side!r}")


@dataclass(frozen=True)
class BodyConfig:
    """The fixed joints of one subject (workcell frame, metres)."""

    chest: np.ndarray
    neck: np.ndarray
    head: np.ndarray
    right_shoulder: np.ndarray
    left_shoulder: np.ndarray
    subject: Any = None
    error_m: float | None = None
    start_t: float = 0.0  # seconds from the sequence start when these were measured (the manual start frame)

    def shoulder(self, side: str) -> np.ndarray:
        """The shoulder of ``side`` (``"right"`` or ``"left"``)."""
        return shoulder_of(self, side)

    @property
    def shoulder_width(self) -> float:
        """Distance between the shoulder joints (m)."""
        return float(np.linalg.norm(self.left_shoulder - self.right_shoulder))

    @staticmethod
    def from_joints(joints: np.ndarray, subject: Any = None, error_m: float | None = None) -> "BodyConfig":
        """From nine joints (9, 3) in ``joints.JOINT_NAMES`` order (e.g. a ground-truth frame)."""
        from ..joints import JOINT_INDEX

        j = np.asarray(joints, dtype=float)
        return BodyConfig(**{n: j[JOINT_INDEX[n]].copy() for n in BODY_JOINTS}, subject=subject, error_m=error_m)

    def to_dict(self) -> dict:
        """The config as plain data (subject, joints as lists, error_m, start_t): ``body.yaml``'s layout."""
        return {"subject": self.subject,
                "joints": {n: [float(x) for x in getattr(self, n)] for n in BODY_JOINTS},
                "error_m": self.error_m, "start_t": self.start_t}


def body_config_from_dict(doc: Any, source: str = "<body config>") -> BodyConfig:
    """Validate a parsed body config. Raises :class:`BodyConfigError` naming ``source`` and the key."""
    if not isinstance(doc, Mapping):
        raise BodyConfigError(f"{source}: expected a mapping with a 'joints' key, got {type(doc).__name__}")
    joints = doc.get("joints")
    if not isinstance(joints, Mapping):
        raise BodyConfigError(f"{source}: key 'joints' missing or not a mapping")
    vals = {}
    for name in BODY_JOINTS:
        if name not in joints:
            raise BodyConfigError(f"{source}: key 'joints.{name}' missing (expected [x, y, z] in metres)")
        try:
            v = np.asarray(joints[name], dtype=float)
        except (TypeError, ValueError):
            raise BodyConfigError(f"{source}: key 'joints.{name}' must be three numbers, got {joints[name]!r}") from None
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise BodyConfigError(f"{source}: key 'joints.{name}' must be three finite numbers, got {joints[name]!r}")
        vals[name] = v
    err = doc.get("error_m")
    if err is not None:
        try:
            err = float(err)
        except (TypeError, ValueError):
            raise BodyConfigError(f"{source}: key 'error_m' must be a number, got {err!r}") from None
        if not (np.isfinite(err) and err >= 0):
            raise BodyConfigError(f"{source}: key 'error_m' must be a non-negative number, got {err!r}")
    start_t = doc.get("start_t", 0.0)
    if isinstance(start_t, bool) or not isinstance(start_t, (int, float)) or not (np.isfinite(start_t) and start_t >= 0):
        raise BodyConfigError(f"{source}: key 'start_t' must be a non-negative number of seconds, got {start_t!r}")
    if np.linalg.norm(vals["left_shoulder"] - vals["right_shoulder"]) < 1e-3:
        raise BodyConfigError(f"{source}: keys 'joints.right_shoulder' and 'joints.left_shoulder' coincide")
    return BodyConfig(**vals, subject=doc.get("subject"), error_m=err, start_t=float(start_t))


def load_body_config(path: str | Path) -> BodyConfig:
    """Read a ``body.yaml``. Raises :class:`BodyConfigError` (naming the path and the key) when
    the file is missing, is not YAML, or lacks/garbles a joint."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise BodyConfigError(f"{p}: cannot read body config ({e.strerror or e})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise BodyConfigError(f"{p}: not valid YAML ({e})") from None
    return body_config_from_dict(doc, str(p))
