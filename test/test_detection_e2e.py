"""End to end on rendered frames of the synthetic workcell: masks against the label images,
the fused cloud against the true body surface (gown: colour path; street clothes: background)."""

from __future__ import annotations

import numpy as np
import pytest

from fivesix_tracking.detection import DetectionConfig, PersonSegmenter
from fivesix_tracking.detection_scoring import mask_scores, score_frame, true_surface_points
from fivesix_tracking.fusion import CloudFusion
from fivesix_tracking.synth import labels as L
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.rig import perturbed_extrinsics
from fivesix_tracking.synth.workcell import Workcell


def _run(subject, action, indices, mode):
    seq = sequence(subject, action)
    w = Workcell(seq)
    ext = perturbed_extrinsics(w.rig, seq.seed)  # what a real config would hold
    true = {c.name: c.T_world_cam for c in w.rig}
    segs = {c.name: PersonSegmenter(DetectionConfig.for_camera(c.name, mode), c.intrinsics, T_world_cam=ext[c.name])
            for c in w.rig}
    fusion = CloudFusion(ext)
    out = []
    for i in indices:
        f = next(w.frames(i, i + 1))  # frame i is the same whatever the start
        res = {c.camera: segs[c.camera].segment(c.depth, c.color) for c in f.cameras}
        if mode == "background" and f.index == indices[0]:
            assert all(r.status == "learning_background" for r in res.values())
            continue
        fused = fusion.fuse({k: r.points_cam for k, r in res.items()})
        out.append((f, res, score_frame(f.cameras, {k: r.mask for k, r in res.items()}, fused.points, true)))
    return out


@pytest.fixture(scope="module")
def gown():
    return _run(1, 1, [0, 10], "colour")


@pytest.fixture(scope="module")
def street():
    return _run(2, 6, [0, 30], "background")


def test_colour_path_masks_and_fused_cloud(gown):
    for f, res, sc in gown:
        for name, s in sc["cameras"].items():
            assert s["iou"] >= 0.85, (f.index, name, s)
            assert s["precision"] >= 0.95, (f.index, name, s)
        assert sc["fused_within_3cm"] >= 0.97, sc
        assert sc["arm_surface_coverage"] >= 0.9, sc
        for cam in f.cameras:
            r = res[cam.camera]
            assert r.status == "ok" and not r.saturated
            # the robot is segmented on its own and kept out of the person
            rs = mask_scores(r.robot_mask, cam.labels, cam.depth, which=[L.ROBOT])
            assert rs["iou"] >= 0.8, (cam.camera, rs)


def test_background_path_masks_and_fused_cloud(street):
    (f, res, sc), = street
    for name, s in sc["cameras"].items():
        assert s["iou"] >= 0.8, (name, s)
    assert sc["fused_within_3cm"] >= 0.95, sc


def test_true_surface_points_are_on_the_labels(gown):
    f, _, _ = gown[0]
    cam = f.cameras[0]
    T = np.eye(4)
    pts = true_surface_points(cam.labels, cam.depth, cam.intrinsics, T)
    n_person = int((L.is_person(cam.labels) & (cam.depth > 0)).sum())
    assert 0.5 * n_person < len(pts) < n_person  # label-boundary pixels are left out
