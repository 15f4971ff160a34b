"""What every tracker returns per frame (:class:`TrackResult`) and the names of its four
filters (:data:`FILTERS`, the order of its per-filter arrays). Imports only the shapes and the
kinematics' side names, so every tracker and every consumer can import it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..joints import JOINT_NAMES
from .kinematics import SIDES
from .shapes import BodyShapes, Cylinder

ELBOW, WRIST = "elbow", "wrist"
#: The four filters, in the order of ``joints.TRACKED_JOINTS`` (right elbow, right wrist,
#: left elbow, left wrist): the order of TrackResult.survival, .inner_counts and .angles.
FILTERS: tuple[tuple[str, str], ...] = ((SIDES[0], ELBOW), (SIDES[0], WRIST), (SIDES[1], ELBOW), (SIDES[1], WRIST))


@dataclass(frozen=True)
class TrackResult:
    """One frame's output.

    ``joints`` (9, 3) in ``joints.JOINT_NAMES`` order, workcell frame, NaN where the joint is
    missing; ``present`` (9,) bool (the fixed torso joints are always present); ``hypothesis``
    (9, 3) the best particles' positions even for missing joints; ``cylinders`` the four arm
    cylinders (``shapes.ARM_BONES`` order, each flagged present with its child joint);
    ``shapes`` with the torso box and head cylinder too; ``survival`` (4,) the survival
    diagnostic D of each filter, ``inner_counts`` (4,) the inner points of each best particle
    and ``angles`` (4, 2) its (elevation, azimuth), in ``FILTERS`` order; ``frame`` counts from 0.

    Trackers that estimate more fill the optional fields (the seed leaves them None):
    ``sigma`` (9,) each joint's position uncertainty (m, one standard deviation; 0 for fixed
    joints), ``predicted`` (9, 3) the joints ``horizon_s`` seconds after ``stamp`` from the
    tracker's motion estimate (NaN where missing), ``predicted_sigma`` (9,) its uncertainty.
    """

    stamp: Any
    frame: int
    joints: np.ndarray
    present: np.ndarray
    hypothesis: np.ndarray
    cylinders: tuple[Cylinder, ...]
    shapes: BodyShapes
    survival: np.ndarray
    inner_counts: np.ndarray
    angles: np.ndarray
    sigma: np.ndarray | None = None
    predicted: np.ndarray | None = None
    predicted_sigma: np.ndarray | None = None
    horizon_s: float = 0.0


@dataclass(frozen=True)
class AssessedResult(TrackResult):
    """A :class:`TrackResult` that also says how sure the tracker is (the ``default``; issue 11).

    ``unsure`` (9,) bool: joints the tracker reports but does not trust (their ``sigma`` is
    widened, so the envelope around them is too: an unsure joint is never published as a
    confident one); ``torso_confidence`` 0..1 the torso fit's; ``reasons`` why, e.g.
    ``("torso_jump", "right_arm_reacquired")``.
    """

    unsure: np.ndarray | None = None
    torso_confidence: float | None = None
    reasons: tuple[str, ...] = ()


def unsure_status(result: TrackResult) -> dict:
    """The status fields of a result's confidence (``/fivesix/status``): ``unsure_joints`` (joint
    names), ``torso_confidence`` and ``unsure_reasons``; empty for a tracker that does not say."""
    unsure = getattr(result, "unsure", None)
    if unsure is None:
        return {}
    conf = getattr(result, "torso_confidence", None)
    return {"unsure_joints": [n for n, u in zip(JOINT_NAMES, unsure) if u],
            "torso_confidence": None if conf is None else round(float(conf), 3),
            "unsure_reasons": list(getattr(result, "reasons", ()))}

