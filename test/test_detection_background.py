"""Depth background subtraction (thesis 3.2.1.2) on constructed scenes."""

from __future__ import annotations

import numpy as np
import pytest

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.detection import DetectionConfig, PersonSegmenter
from fivesix_tracking.detection.background import BackgroundModel, percentile_background, subtract
from fivesix_tracking.detection.config import BackgroundConfig, DetectionError

H, W = 60, 80
INTR = Intrinsics(70.0, 70.0, W / 2, H / 2, W, H)


def _empty(seed=0):
    r = np.random.default_rng(seed)
    d = np.full((H, W), 2500, np.int64)
    d[40:, :] = 1800  # a table in front of the wall
    d = d + r.integers(-8, 9, (H, W))
    d[:3, :10] = 0  # no depth there in the empty scene (too far)
    return d.astype(np.uint16)


def _with_person(seed=1):
    d = _empty(seed).astype(np.int64)
    d[10:40, 20:35] = 1500  # the body: 1000 mm in front of the wall
    d[22:26, 40:60] = 1550  # a forearm, not connected to the body in the image
    d[45:48, 50:53] = 1760  # a tool moved on the table: only 40 mm above it
    d[0:2, 2:6] = 1200  # something near where the empty scene had no depth
    d[50, 5] = 1000  # a lone noisy pixel
    return d.astype(np.uint16)


def test_percentile_background_ignores_missing_depth():
    st = np.zeros((5, 2, 2), np.uint16)
    st[:, 0, 0] = [1000, 0, 1010, 990, 0]
    st[:3, 0, 1] = [0, 2000, 0]
    bg = percentile_background(st, 50)
    assert bg[0, 0] == 1000 and bg[0, 1] == 2000 and bg[1, 0] == 0
    assert percentile_background(st, 100)[0, 0] == 1010
    with pytest.raises(DetectionError):
        percentile_background(st.astype(np.float32))


def test_subtraction_threshold_and_new_depth():
    bg, fr = _empty(), _with_person()
    raw = subtract(fr, bg, 100.0, 3500.0) > 0
    assert raw[10:40, 20:35].all() and raw[22:26, 40:60].all()
    assert not raw[45:48, 50:53].any()  # 40 mm is below the threshold
    assert raw[0:2, 2:6].all()  # background had no depth, frame has depth nearer than the max
    assert not subtract(fr, bg, 100.0, 1000.0)[0:2, 2:6].any()
    assert (subtract(fr, bg, 20.0, 3500.0)[45:48, 50:53] > 0).all()  # a far camera's lower threshold
    lim = np.full((H, W), 65535, np.uint16)
    lim[30:, :] = 1000  # the floor band
    assert not (subtract(fr, bg, 100.0, 3500.0, lim)[30:] > 0).any()


def test_model_learns_from_first_frames_and_keeps_largest_blobs():
    m = BackgroundModel(BackgroundConfig(n_frames=3, min_blob_px=20, max_blobs=2, min_blob_ratio=0.0))
    assert not m.add(_empty(1)) and not m.add(_empty(2))
    with pytest.raises(DetectionError, match="not ready"):
        m.foreground(_with_person())
    assert m.add(_empty(3)) and m.ready
    fg = m.foreground(_with_person()) > 0
    assert fg[12:38, 22:33].all()  # the body
    assert fg[22:26, 42:58].all()  # the forearm, a second blob
    assert not fg[50, 5] and not fg[0:2, 2:6].any()  # noise and the 8 px near blob: too small
    one = BackgroundModel(BackgroundConfig(min_blob_px=20, max_blobs=1))
    one.set(_empty())
    fg1 = one.foreground(_with_person()) > 0
    assert fg1[12:38, 22:33].all() and not fg1[22:26, 42:58].any()
    with pytest.raises(DetectionError, match="uint16"):
        one.set(_empty().astype(np.int32))
    with pytest.raises(DetectionError, match="expected"):
        one.foreground(np.zeros((H + 1, W), np.uint16))


def test_segmenter_background_mode():
    cfg = DetectionConfig.from_dict({"background": {"n_frames": 2, "min_blob_px": 20}, "robot": {"seed_box": None}})
    seg = PersonSegmenter(cfg, INTR, mode="background")
    assert seg.segment(_empty(1)).status == "learning_background"
    r = seg.segment(_empty(2))
    assert r.status == "learning_background" and r.empty
    r = seg.segment(_with_person())  # colour is not needed
    assert r.status == "ok"
    assert (r.mask > 0)[12:38, 22:33].all()
    z = r.points_cam[:, 2]
    assert len(r.points_cam) > 400 and np.all((z > 1.49) & (z < 1.56))
    seg.reset()
    assert seg.segment(_with_person()).status == "learning_background"
    seg.set_background(_empty())
    assert seg.segment(_empty(5)).status == "empty"


def test_reveal_update_forgets_what_has_left():
    first = _with_person(3)  # the person is in view when the model is learnt (walking in)
    m = BackgroundModel(BackgroundConfig(min_blob_px=20, reveal_mm=150.0))
    m.set(first)
    later = _empty(4).astype(np.int64)
    later[10:40, 50:65] = 1500  # the person has moved right
    later = later.astype(np.uint16)
    fg = m.foreground(later) > 0
    assert fg[12:38, 52:63].all() and not fg[10:40, 20:35].any()  # nothing where it stood
    assert m.revealed >= 30 * 15  # the wall behind the old position is now the model
    back = _with_person(5)  # it comes back to where it was at the start
    assert (m.foreground(back) > 0)[12:38, 22:33].all()
    frozen = BackgroundModel(BackgroundConfig(min_blob_px=20, reveal_mm=0.0))  # the thesis
    frozen.set(first)
    frozen.foreground(later)
    assert not (frozen.foreground(back) > 0)[12:38, 22:33].any()
