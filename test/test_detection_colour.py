"""Colour seeds (thesis 3.2.1.1.1-2): HSV thresholds, the morphology steps, blob selection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.detection.colour import SeedGate, clean, colour_seeds, coloured_row_span, hsv_masks
from fivesix_tracking.detection.masks import close, keep_components
from fivesix_tracking.detection.config import ColourConfig, DetectionError, HSVRange
from fivesix_tracking.detection.points import _rays

BLUE = (200, 120, 50)  # bgr: the gown's hue (~105)
PINK = (160, 115, 235)  # the gloves' (~165)
GREEN = (80, 140, 50)  # the drape's (~70)
GREY = (150, 150, 150)


def test_hsv_kernel_matches_opencv_exactly():
    r = np.random.default_rng(3)
    img = r.integers(0, 256, (60, 70, 3), dtype=np.uint8)
    img[:5] = 0  # a black strip
    ranges = [HSVRange((93, 126), (60, 255), (40, 255)), HSVRange((170, 10), (30, 255), (20, 255)),
              HSVRange((0, 179), (0, 255), (0, 255))]
    masks, rows = hsv_masks(img, ranges)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    for m, rg in zip(masks, ranges):
        lo, hi = rg.h
        if lo <= hi:
            ref = cv2.inRange(hsv, (lo, rg.s[0], rg.v[0]), (hi, rg.s[1], rg.v[1]))
        else:  # wraps through red
            ref = cv2.inRange(hsv, (lo, rg.s[0], rg.v[0]), (179, rg.s[1], rg.v[1])) | \
                cv2.inRange(hsv, (0, rg.s[0], rg.v[0]), (hi, rg.s[1], rg.v[1]))
        ref[(img == 0).all(axis=2)] = 0  # black is no colour at all
        np.testing.assert_array_equal(m, ref)
    assert not rows[:5].any() and rows[5:].all()
    _, _, boxes = hsv_masks(img, ranges + [HSVRange((0, 0), (255, 255), (255, 255))], with_bbox=True)
    assert boxes == [cv2.boundingRect(m) for m in masks] + [(0, 0, 0, 0)]  # the kernel's boxes, and an empty one
    assert coloured_row_span(rows) == (5, 60)
    assert coloured_row_span(np.zeros(4, bool)) == (0, 0)


def test_thesis_morphology_steps():
    m = np.zeros((60, 80), np.uint8)
    m[5:8, 5:8] = 255  # 9 px: dropped by "remove < 10"
    m[20:40, 10:30] = 255  # 400 px body ...
    m[20:40, 31:40] = 255  # ... and its other half across a 1 px gap: the closing joins them
    m[50:56, 60:66] = 255  # 36 px: survives "< 10", dropped by "< 50"
    m[2:12, 60:72] = 255  # 120 px: second largest
    assert keep_components(m, 10)[5:8, 5:8].sum() == 0
    one = clean(m, 10, 5, 50, 1)
    assert one[20:40, 10:30].all() and one[22:38, 30].all()  # joined (not at the corners), the largest
    assert not one[2:12, 60:72].any() and not one[50:56].any() and not one[5:8, 5:8].any()
    two = clean(m, 10, 5, 50, 2)
    assert two[2:12, 60:72].all() and not two[50:56].any()
    assert not clean(m, 10, 5, 50, 0).any()
    # closing fills a hole and never erodes at the image border
    h = np.zeros((20, 20), np.uint8)
    h[0:10, 0:10] = 255
    h[4, 4] = 0
    c = close(h, 5)
    assert c[0:10, 0:10].all() and c.sum() == h.sum() + 255


def _scene():
    H, W = 80, 100
    img = np.zeros((H, W, 3), np.uint8)
    img[6:74] = GREY  # rows 0-5 and 74-79: the uncovered strips
    img[40:74, 50:100] = GREEN  # the table
    img[15:60, 20:45] = BLUE  # the gown
    img[50:58, 45:52] = PINK  # a glove
    img[30:38, 6:14] = PINK  # another
    img[10:14, 80:83] = PINK  # a 12 px speck: not one of "the two largest" after "< 50"
    img[60:70, 5:15] = BLUE  # 100 px of blue elsewhere (the cupboard): smaller, not kept
    return img


def test_colour_seeds_on_a_constructed_image():
    img = _scene()
    s = colour_seeds(img, ColourConfig())
    assert s.coloured_rows == (6, 74) and s.has_colour
    assert s.gown[15:60, 20:45].all() and not s.gown[60:70, 5:15].any()
    assert s.gloves[50:58, 45:52].all() and s.gloves[30:38, 6:14].all() and not s.gloves[10:14, 80:83].any()
    assert (s.seed > 0).sum() == (s.gown > 0).sum() + (s.gloves > 0).sum()
    assert s.table[45:74, 55:100].all() and not s.table[:40].any()
    black = colour_seeds(np.zeros_like(img))
    assert not black.has_colour and not black.seed.any()
    with pytest.raises(DetectionError, match="uint8"):
        colour_seeds(img.astype(np.float32))
    with pytest.raises(DetectionError, match=r"\(H, W, 3\)"):
        colour_seeds(img[..., 0])


def test_depth_split_and_zone_gate():
    # the gown (near) overlaps the cupboard (far) in the image: one colour blob, two surfaces;
    # the cupboard's part is bigger
    H, W = 60, 80
    intr = Intrinsics(60.0, 60.0, W / 2, H / 2, W, H)
    img = np.zeros((H, W, 3), np.uint8)
    img[:] = GREY
    img[10:50, 10:40] = BLUE
    img[5:55, 40:75] = BLUE
    depth = np.full((H, W), 3000, np.uint16)
    depth[10:50, 10:40] = 1400
    depth[5:55, 40:75] = 2900
    cfg = ColourConfig()
    plain = colour_seeds(img, cfg)  # the thesis: one blob, gown and cupboard together
    assert plain.gown[10:50, 10:75].all()
    split = colour_seeds(img, cfg, depth, _rays(intr))  # split by depth: the largest is the cupboard
    assert split.gown[5:55, 40:75].all() and not split.gown[10:50, 10:40].any()
    # the zone gate (camera = workcell frame here) keeps only blobs whose centroid is nearer
    # than 2 m: the gown
    gate = SeedGate(np.eye(4), ((-5, 5), (-5, 5), (0, 2.0)))
    gated = colour_seeds(img, cfg, depth, _rays(intr), gate)
    assert gated.gown[10:50, 10:40].all() and not gated.gown[:, 41:].any()
    # a gown piece cut off by an arm in front of it (same depth, within gown_join_m) is kept
    intr = Intrinsics(150.0, 150.0, W / 2, H / 2, W, H)
    depth2 = depth.copy()
    depth2[5:55, 40:75] = 1450
    depth2[10:50, 38:42] = 900  # the arm, a depth edge between the two pieces
    img2 = img.copy()
    img2[10:50, 38:42] = GREY
    joined = colour_seeds(img2, cfg, depth2, _rays(intr))
    assert joined.gown[10:50, 10:37].all() and joined.gown[5:55, 43:75].all()


def _reference_depth_cut(mask, depth, ox, oy, step):
    """The depth split's cut, literally: a mask pixel stays if it has depth and no 8-neighbour
    (inside the mask, with depth) across a jump of ``step`` or more."""
    h, w = mask.shape
    H, W = depth.shape
    d = np.zeros((h + 2, w + 2), np.int64)
    for y in range(h):
        for x in range(w):
            if mask[y, x] and 0 <= y + oy < H and 0 <= x + ox < W:
                d[y + 1, x + 1] = depth[y + oy, x + ox]
    cut = np.zeros((h, w), np.uint8)
    for y in range(h):
        for x in range(w):
            dv = d[y + 1, x + 1]
            nb = d[y:y + 3, x:x + 3]
            if mask[y, x] and dv != 0 and not ((nb != 0) & (np.abs(nb - dv) >= step)).any():
                cut[y, x] = 255
    todo = np.flatnonzero((mask != 0) & (cut == 0)).astype(np.int32)
    return d, cut, todo


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2 ** 32 - 1), st.integers(-4, 4), st.integers(-4, 4))
def test_depth_cut_matches_the_reference(seed, ox, oy):
    from fivesix_tracking.detection.colour import _depth_cut

    rng = np.random.default_rng(seed)
    depth = rng.choice([0, 900, 950, 1000, 1200, 2000], size=(14, 17)).astype(np.uint16)
    mask = (rng.random((9, 11)) < 0.6).astype(np.uint8) * 255
    got = _depth_cut(mask, depth, ox, oy, 100.0)
    want = _reference_depth_cut(mask, depth, ox, oy, 100)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2])


# -- the kernels against slow references ---------------------------------------------------------

def test_hsv_kernel_matches_opencv_on_every_colour():
    """All 2^24 bgr values, with the default boxes and a hue range that wraps through red: the
    masks, the coloured rows and the boxes (the kernel's per-row box bookkeeping)."""
    c = np.arange(1 << 24, dtype=np.uint32)
    img = np.stack([(c >> 16) & 255, (c >> 8) & 255, c & 255], -1).astype(np.uint8).reshape(4096, 4096, 3)
    img[:3] = 0
    img[:, 4000:] = 0
    cfg = ColourConfig()
    ranges = [cfg.gown, cfg.glove, cfg.table, HSVRange((170, 10), (30, 255), (0, 255))]
    masks, rows, boxes = hsv_masks(img, ranges, with_bbox=True)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    black = (img == 0).all(axis=2)
    for m, rg in zip(masks, ranges):
        lo, hi = rg.h
        if lo <= hi:
            ref = cv2.inRange(hsv, (lo, rg.s[0], rg.v[0]), (hi, rg.s[1], rg.v[1]))
        else:
            ref = cv2.inRange(hsv, (lo, rg.s[0], rg.v[0]), (179, rg.s[1], rg.v[1])) | \
                cv2.inRange(hsv, (0, rg.s[0], rg.v[0]), (hi, rg.s[1], rg.v[1]))
        ref[black] = 0
        assert np.array_equal(m, ref)
    assert boxes == [cv2.boundingRect(m) for m in masks]
    assert np.array_equal(rows, ~black.all(axis=1))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_row_max_min_and_paint_kept(seed):
    from fivesix_tracking.detection.colour import _NO_DEPTH_MIN, _row_max_min
    from fivesix_tracking.detection.masks import _paint_kept

    r = np.random.default_rng(seed)
    row = r.choice([0, 0, 700, 900, 3000], size=int(r.integers(3, 40))).astype(np.int32)
    mx = np.empty(len(row) - 2, np.int32)
    mn = np.empty(len(row) - 2, np.int32)
    _row_max_min(row, mx, mn)
    win = np.lib.stride_tricks.sliding_window_view(row, 3)
    assert np.array_equal(mx, win.max(axis=1))
    assert np.array_equal(mn, np.where(win == 0, _NO_DEPTH_MIN, win).min(axis=1))
    labels = r.integers(0, 6, (7, 9)).astype(np.int32)
    keep = r.random(6) < 0.5
    keep[0] = False
    out = np.zeros(labels.shape, np.uint8)
    _paint_kept(labels, keep, out)
    assert np.array_equal(out, np.where(keep[labels], 255, 0))


def _reference_keep_components(mask, min_area, n_largest, min_ratio=0.0):
    n, labels = cv2.connectedComponents(np.ascontiguousarray(mask, np.uint8), connectivity=8, ltype=cv2.CV_32S)
    area = np.bincount(labels.ravel(), minlength=n)
    area[0] = 0
    ok = [i for i in range(1, n) if area[i] >= max(min_area, np.ceil(min_ratio * area.max()))]
    if n_largest >= 0:
        ok = sorted(ok, key=lambda i: (-area[i], i))[:n_largest]
    return np.where(np.isin(labels, ok), 255, 0).astype(np.uint8)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([0, 3, 10]), st.sampled_from([-1, 1, 2]),
       st.sampled_from([0.0, 0.3]))
def test_keep_components_matches_the_reference(seed, min_area, n_largest, min_ratio):
    r = np.random.default_rng(seed)
    m = (r.random((int(r.integers(1, 30)), int(r.integers(1, 30)))) < r.uniform(0.1, 0.6)).astype(np.uint8) * 255
    assert np.array_equal(keep_components(m, min_area, n_largest, min_ratio=min_ratio),
                          _reference_keep_components(m, min_area, n_largest, min_ratio))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(-5, 5), st.integers(-5, 5))
def test_component_centroids_match_the_reference(seed, ox, oy):
    """Per label the area, and the sums (in pixel order: the same float64 additions) and count
    of the camera-frame points of its pixels that have depth."""
    from fivesix_tracking.detection.colour import _component_centroids

    r = np.random.default_rng(seed)
    labels = r.choice([0, 0, 1, 1, 1, 2, 3], size=(9, 12)).astype(np.int32)
    depth = r.choice([0, 800, 1500, 2500], size=(11, 13)).astype(np.uint16)
    ru = r.normal(0, 0.5, 13).astype(np.float32)
    rv = r.normal(0, 0.5, 11).astype(np.float32)
    area, cnt, sums = _component_centroids(labels, 4, depth, ox, oy, ru, rv)
    want_area, want_cnt, want_sums = np.zeros(4, np.int64), np.zeros(4, np.int64), np.zeros((4, 3))
    for y in range(9):
        for x in range(12):
            lab, Y, X = labels[y, x], y + oy, x + ox
            if lab == 0:
                continue
            want_area[lab] += 1
            if 0 <= Y < 11 and 0 <= X < 13 and depth[Y, X] != 0:
                z = float(depth[Y, X]) * 0.001
                want_sums[lab] += [float(ru[X]) * z, float(rv[Y]) * z, z]
                want_cnt[lab] += 1
    assert np.array_equal(area, want_area) and np.array_equal(cnt, want_cnt) and np.array_equal(sums, want_sums)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_known_boxes_give_the_same_masks(seed):
    """A box holding all of a mask's pixels (not its bounding box) changes nothing in the ROI
    operations, the windowed opening, or the bounding box looked for in it."""
    from fivesix_tracking.detection.masks import bounding_rect, dilate, erode, grown_box, open_, union_box

    r = np.random.default_rng(seed)
    H, W = 30, 40
    m = np.zeros((H, W), np.uint8)
    y0, x0 = int(r.integers(0, H - 3)), int(r.integers(0, W - 3))
    y1, x1 = int(r.integers(y0 + 1, H + 1)), int(r.integers(x0 + 1, W + 1))
    m[y0:y1, x0:x1] = (r.random((y1 - y0, x1 - x0)) < 0.6) * 255
    exact = cv2.boundingRect(m)
    big = grown_box(exact, int(r.integers(0, 8)), (H, W))
    assert bounding_rect(m, big) == exact == bounding_rect(m)
    assert union_box(exact, (0, 0, 0, 0)) == exact and union_box((0, 0, 0, 0), big) == big
    assert union_box((2, 3, 4, 5), (10, 1, 2, 2)) == (2, 1, 10, 7)
    for size in (3, 5):
        assert np.array_equal(close(m, size, big), close(m, size))
        assert np.array_equal(erode(m, size, big), erode(m, size))
        assert np.array_equal(dilate(m, size, bbox=big), dilate(m, size))
        assert np.array_equal(open_(m, size, big), open_(m, size))
    assert np.array_equal(clean(m, 3, 5, 10, 1, bbox=big), clean(m, 3, 5, 10, 1))
