"""The fused-set step, the same live and offline: one cross-camera set (``set_assembler``) -> one
cloud in the workcell frame (thesis 3.2.3, :class:`~fivesix_tracking.fusion.CloudFusion`).

The fusion node (:mod:`fivesix_tracking.nodes.fusion_node`) and the offline pipeline
(:mod:`fivesix_tracking.pipeline`) both take a set's clouds in the camera table's order, whatever
arrived first (the merge's order is the fused cloud's order, so the two paths give the same
points), and fuse them timed.
"""

from __future__ import annotations

import time
from typing import Any, Mapping, Sequence

import numpy as np

from .fusion import CloudFusion, FusedCloud
from .set_assembler import CameraSet


class SetFusion:
    """Fuse assembled sets with ``fusion``, their clouds in the camera order ``order``."""

    def __init__(self, fusion: CloudFusion, order: Sequence[str]) -> None:
        self.fusion = fusion
        self.order = tuple(order)

    def members(self, s: CameraSet) -> dict[str, Any]:
        """The set's messages (camera -> message) in the camera order; cameras not in the order
        are left out."""
        got = s.messages()
        return {k: got[k] for k in self.order if k in got}

    def fuse(self, clouds: Mapping[str, np.ndarray]) -> tuple[FusedCloud, float]:
        """:meth:`CloudFusion.fuse` of ``clouds`` (camera -> (N, 3) camera-frame points, as
        :meth:`members` orders them) and the seconds it took.

        Raises:
            FusionError: a camera the fusion does not know, a malformed cloud.
        """
        t0 = time.perf_counter()
        fused = self.fusion.fuse(clouds)
        return fused, time.perf_counter() - t0
