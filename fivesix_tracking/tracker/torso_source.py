"""Where the ``default`` tracker gets its torso from: the :class:`TorsoSource` protocol (what it
needs of a torso estimator, e.g. :class:`.torso.TorsoTracker`) and :class:`FixedTorso`, a
source that always answers one body config (the ``body_prior`` option: the thesis's
hand-measured torso)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .body_config import BodyConfig


class TorsoSource(Protocol):
    """What the tracker needs of a torso estimator (:class:`.torso.TorsoTracker`)."""

    def update(self, cloud: np.ndarray, stamp_ns: int, arm_points: np.ndarray | None = None) -> Any:
        """The torso state of this cloud (with ``body_config()``), or None when there is none."""

    def reset(self) -> None:
        """Forget the person."""


@dataclass
class FixedTorsoState:
    """A torso state from a fixed body config (``body_prior``: the thesis's hand-measured torso)."""

    body: BodyConfig
    upper_arm: float | None = None
    forearm: float | None = None
    arm_radius: float | None = None

    def body_config(self) -> BodyConfig:
        """The fixed body config."""
        return self.body


class FixedTorso:
    """A :class:`TorsoSource` that always answers the same body (the ``body_prior`` option)."""

    def __init__(self, body: BodyConfig) -> None:
        self.state = FixedTorsoState(body)

    def update(self, cloud: np.ndarray, stamp_ns: int, arm_points: np.ndarray | None = None) -> FixedTorsoState:
        """The fixed state, whatever the cloud."""
        return self.state

    def reset(self) -> None:
        """Nothing to forget."""


__all__ = ["FixedTorso", "FixedTorsoState", "TorsoSource"]
