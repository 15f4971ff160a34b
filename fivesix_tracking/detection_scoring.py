"""Scoring the detection stage against the synthetic workcell's ground truth.

- :func:`mask_scores`: IoU, precision and recall of a mask against the label image's person
  pixels (labels 10..17), by default over the pixels with depth only (a pixel without depth
  gives no point whatever the mask says; ``valid_only=False`` scores every pixel).
- :func:`true_surface_points`: the visible true surface of one camera, from the label image and
  the *published* depth through the *true* extrinsics. CameraFrame carries no noise-free depth,
  so these points carry the sensor's noise (about 1-2 mm near, 3-8 mm far) but no calibration
  or segmentation error; pixels on a label boundary (where flying pixels live) are left out.
- :func:`fused_within`: share of fused points within ``tol`` (3 cm) of the true body surface.
- :func:`surface_coverage`: share of the true (arm) surface with a fused point within ``tol``
  (2 cm).
- :func:`score_frame`: all of it for one WorkcellFrame, as ``fivesix eval --stage detection``
  reports it.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from scipy.spatial import cKDTree

from .detection.config import DetectionError
from .detection.points import mask_to_points
from .synth import labels as L
from .transforms import apply

ARM_LABELS = tuple(L.ARM_LABELS)
PERSON_LABELS = tuple(range(L.PERSON_MIN, L.PERSON_MAX + 1))


def label_mask(labels: np.ndarray, which: Sequence[int] | None = None) -> np.ndarray:
    """Boolean mask of the given labels (default: the person, 10..17)."""
    labels = np.asarray(labels)
    if which is None:
        return (labels >= L.PERSON_MIN) & (labels <= L.PERSON_MAX)
    return np.isin(labels, np.asarray(which))


def mask_scores(mask: np.ndarray, labels: np.ndarray, depth: np.ndarray | None = None, *,
                which: Sequence[int] | None = None, valid_only: bool = True) -> dict:
    """IoU / precision / recall of ``mask`` (nonzero = predicted) against the labels."""
    mask = np.asarray(mask).astype(bool)
    labels = np.asarray(labels)
    if mask.shape != labels.shape:
        raise DetectionError(f"mask is {mask.shape}, labels are {labels.shape}")
    gt = label_mask(labels, which)
    if valid_only and depth is not None:
        valid = np.asarray(depth) > 0
        gt = gt & valid
        mask = mask & valid
    tp = int(np.count_nonzero(gt & mask))
    n_pred = int(np.count_nonzero(mask))
    n_true = int(np.count_nonzero(gt))
    union = n_pred + n_true - tp
    return {
        "iou": tp / union if union else 1.0,
        "precision": tp / n_pred if n_pred else (1.0 if n_true == 0 else 0.0),
        "recall": tp / n_true if n_true else 1.0,
        "n_true": n_true,
        "n_pred": n_pred,
    }


def _interior(labels: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Pixels of ``m`` whose 8 neighbours all carry the same label (no depth edge, no flying)."""
    lab = np.asarray(labels)
    H, W = lab.shape
    ok = m.copy()
    pad = np.pad(lab, 1, mode="edge")
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                ok &= pad[1 + dy:1 + dy + H, 1 + dx:1 + dx + W] == lab
    return ok


def true_surface_points(labels: np.ndarray, depth: np.ndarray, intrinsics, T_world_cam_true: np.ndarray, *,
                        which: Sequence[int] | None = None, interior_only: bool = True) -> np.ndarray:
    """(N, 3) float32 workcell-frame points of the visible true surface of the labels ``which``
    (default the person) seen by one camera; see the module docstring for what "true" means."""
    m = label_mask(labels, which) & (np.asarray(depth) > 0)
    if interior_only:
        m = _interior(labels, m)
    pts = mask_to_points(m.astype(np.uint8), depth, intrinsics)
    return apply(np.asarray(T_world_cam_true, dtype=np.float64), pts.astype(np.float64)).astype(np.float32)


def _share_near(points: np.ndarray, reference: np.ndarray, tol: float) -> float:
    """Share of ``points`` with a ``reference`` point within ``tol`` metres (nan if no points,
    0 if no reference)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    reference = np.asarray(reference, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return float("nan")
    if len(reference) == 0:
        return 0.0
    d, _ = cKDTree(reference).query(points, k=1, distance_upper_bound=tol * 1.0001)
    return float(np.mean(d <= tol))


def fused_within(fused: np.ndarray, truth: np.ndarray, tol: float = 0.03) -> float:
    """Share of ``fused`` points with a ``truth`` point within ``tol`` metres (nan if no fused)."""
    return _share_near(fused, truth, tol)


def surface_coverage(truth: np.ndarray, fused: np.ndarray, tol: float = 0.02) -> float:
    """Share of ``truth`` points with a ``fused`` point within ``tol`` metres (nan if no truth)."""
    return _share_near(truth, fused, tol)


def score_frame(cameras: Sequence, masks: Mapping[str, np.ndarray], fused: np.ndarray,
                T_true: Mapping[str, np.ndarray], *, body_tol: float = 0.03, arm_tol: float = 0.02) -> dict:
    """Detection scores of one synchronised set.

    ``cameras``: the CameraFrame of each camera (labels, published depth, intrinsics); ``masks``:
    {camera: person mask}; ``fused``: the fused cloud (workcell frame, from the *configured*
    extrinsics); ``T_true``: {camera: true camera -> workcell}. Returns
    ``{"cameras": {name: {iou, precision, recall}}, "fused_within_3cm", "arm_surface_coverage"}``.
    """
    out: dict = {"cameras": {}}
    body, arms = [], []
    for cam in cameras:
        name = cam.camera
        if name in masks:
            s = mask_scores(masks[name], cam.labels, cam.depth)
            out["cameras"][name] = {k: s[k] for k in ("iou", "precision", "recall")}
        if name in T_true:
            body.append(true_surface_points(cam.labels, cam.depth, cam.intrinsics, T_true[name]))
            arms.append(true_surface_points(cam.labels, cam.depth, cam.intrinsics, T_true[name], which=ARM_LABELS))
    body_pts = np.concatenate(body) if body else np.zeros((0, 3), np.float32)
    arm_pts = np.concatenate(arms) if arms else np.zeros((0, 3), np.float32)
    out["fused_within_3cm"] = fused_within(fused, body_pts, body_tol)
    out["arm_surface_coverage"] = surface_coverage(arm_pts, fused, arm_tol)
    out["n_fused"] = int(len(fused))
    return out
