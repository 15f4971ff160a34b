"""Region growing (thesis Algorithm 1): the numba kernel against the slow reference, and its rules."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fivesix_tracking.detection.colour import ColourSeeds
from fivesix_tracking.detection.config import DetectionError, GrowingConfig
from fivesix_tracking.detection.region_growing import (Zone, grow_from_colour, grow_region, neighbour_offsets,
                                                       reference_grow_region, strip_exclusion)


@st.composite
def scenes(draw):
    h = draw(st.integers(3, 14))
    w = draw(st.integers(3, 14))
    seed = draw(st.integers(0, 2**31 - 1))
    r = np.random.default_rng(seed)
    # smooth-ish depth with steps and holes, so grows stop somewhere
    base = r.integers(500, 3000)
    depth = (base + np.cumsum(r.integers(-30, 31, (h, w)), axis=1)
             + r.choice([0] * 12 + [150, 400], size=(h, w))).clip(1, 65535).astype(np.uint16)
    depth[r.random((h, w)) < draw(st.floats(0, 0.2))] = 0
    seed_mask = (r.random((h, w)) < draw(st.floats(0.02, 0.3))).astype(np.uint8)
    exclude = (r.random((h, w)) < draw(st.floats(0, 0.2))).astype(np.uint8)
    zone = None
    if draw(st.booleans()):
        from fivesix_tracking.camera import Intrinsics
        from fivesix_tracking.transforms import look_at
        intr = Intrinsics(10.0, 10.0, w / 2, h / 2, w, h)
        T = look_at((0.0, 0.0, 2.0), (r.uniform(-1, 1), r.uniform(-1, 1), 0.0))
        zone = Zone.make(intr, T, ((-0.8, 0.8), (-0.9, 0.9), (r.uniform(-0.5, 1.5), 3.0)))
    limit = None
    if draw(st.booleans()):
        limit = (depth.astype(np.int64) + r.integers(-200, 400, (h, w))).clip(0, 65535).astype(np.uint16)
    return dict(depth=depth, seed_mask=seed_mask, exclude=exclude, limit_mm=limit, zone=zone,
                step_mm=draw(st.sampled_from([30.0, 100.0, 250.0])),
                neighbourhood=draw(st.sampled_from([4, 8])),
                adjacency=draw(st.integers(1, 3)),
                max_iterations=draw(st.sampled_from([1, 5, 40, 1_000_000, 1_000_000])),
                bridge_holes=draw(st.sampled_from([0, 0, 1, 3])),
                flying_mm=draw(st.sampled_from([0.0, 0.0, 20.0, 50.0])))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_kernel_matches_reference(sc):
    kw = {k: sc[k] for k in ("step_mm", "neighbourhood", "adjacency", "max_iterations", "limit_mm", "bridge_holes", "zone",
                             "flying_mm")}
    fast = grow_region(sc["depth"], sc["seed_mask"], sc["exclude"], **kw)
    slow = reference_grow_region(sc["depth"], sc["seed_mask"], sc["exclude"], **kw)
    np.testing.assert_array_equal(fast.grown, slow.grown)
    assert fast.iterations == slow.iterations
    assert fast.saturated == slow.saturated
    # never grows into the seed mask, excluded pixels, holes, or beyond the limit
    g = fast.grown > 0
    assert not (g & (sc["seed_mask"] > 0)).any()
    assert not (g & (sc["exclude"] > 0)).any()
    assert not (g & (sc["depth"] == 0)).any()
    if sc["limit_mm"] is not None:
        assert not (g & (sc["depth"] >= sc["limit_mm"])).any()
    if sc["zone"] is not None:
        assert not (g & ~sc["zone"].contains(sc["depth"])).any()


def _plateau():
    d = np.full((9, 12), 2000, np.uint16)
    d[:, 6:] = 1500  # a 500 mm step: the far half is another surface
    return d


def test_grows_over_a_surface_but_not_across_a_step():
    d = _plateau()
    seed = np.zeros_like(d, np.uint8)
    seed[4, 1] = 1
    r = grow_region(d, seed)
    np.testing.assert_array_equal(r.grown > 0, (d == 2000) & (seed == 0))
    assert not r.saturated


def test_chains_along_a_ramp():
    # each neighbour is 60 mm further: the thesis compares a seed with its neighbour, not with
    # the first seed, so the whole ramp is grown although its ends are 660 mm apart
    d = np.tile((1000 + 60 * np.arange(12)).astype(np.uint16), (3, 1))
    seed = np.zeros_like(d, np.uint8)
    seed[:, 0] = 1
    r = grow_region(d, seed, step_mm=100)
    assert (r.grown[:, 1:] > 0).all()
    r = grow_region(d, seed, step_mm=50)
    assert not r.grown.any()


def test_flying_pixels_between_an_arm_and_the_wall_are_no_bridge():
    # procedural clip m09 (turning), kinect2_4: an arm at 2.88 m, the wall 0.28 m behind it and
    # the mixed pixels of its silhouette in between (2949, 3048, ...) each under the 100 mm step
    # from the next: the thesis's grow walks onto the wall (116k pixels instead of 3.8k)
    d = np.zeros((5, 9), np.uint16)
    d[:, :3] = 2880  # the arm
    d[:, 3], d[:, 4], d[:, 5] = 2949, 3030, 3100  # flying pixels, 60-80 mm apart
    d[:, 6:] = 3170  # the wall
    seed = np.zeros_like(d, np.uint8)
    seed[:, 0] = 1
    thesis = grow_region(d, seed, step_mm=100)
    assert (thesis.grown[:, 6:] > 0).all()  # the wall is taken
    r = grow_region(d, seed, step_mm=100, flying_mm=50)
    assert (r.grown[:, 1:4] > 0).all()  # the arm and its first mixed pixel (it grows nothing)
    assert not r.grown[:, 4:].any()
    slow = reference_grow_region(d, seed, step_mm=100, flying_mm=50)
    np.testing.assert_array_equal(r.grown, slow.grown)
    # a surface that only slopes (nearer on one side, not farther on the other) is grown whole
    ramp = np.tile((1000 + 40 * np.arange(9)).astype(np.uint16), (5, 1))
    assert (grow_region(ramp, seed, step_mm=100, flying_mm=50).grown[:, 1:] > 0).all()
    with pytest.raises(DetectionError, match="flying_mm"):
        grow_region(d, seed, flying_mm=-1.0)


def test_four_and_eight_neighbourhoods_and_adjacency():
    d = np.zeros((5, 5), np.uint16)
    d[2, 2] = 1000
    d[1, 1] = 1000  # diagonal neighbour
    d[2, 4] = 1000  # two to the right, a hole between
    seed = np.zeros_like(d, np.uint8)
    seed[2, 2] = 1
    assert grow_region(d, seed, neighbourhood=4).grown.sum() == 0
    assert (grow_region(d, seed, neighbourhood=8).grown > 0).sum() == 1
    g2 = grow_region(d, seed, neighbourhood=4, adjacency=2).grown > 0
    assert g2[2, 4] and not g2[1, 1]
    assert neighbour_offsets(8, 3).tolist()[0] == [-3, -3]
    # not in the thesis: looking through one hole reaches the pixel two to the right
    gb = grow_region(d, seed, neighbourhood=4, bridge_holes=1).grown > 0
    assert gb[2, 4] and gb.sum() == 1
    with pytest.raises(DetectionError):
        neighbour_offsets(6)
    with pytest.raises(DetectionError):
        neighbour_offsets(4, 0)


def test_seeds_are_the_perimeter_and_max_iterations_stops_a_runaway():
    d = np.full((20, 20), 1000, np.uint16)
    seed = np.zeros_like(d, np.uint8)
    seed[5:10, 5:10] = 1  # 25 pixels, 16 on the perimeter
    r = grow_region(d, seed, max_iterations=16)
    assert r.iterations == 16 and r.saturated  # the 16 perimeter seeds, new seeds left over
    full = grow_region(d, seed)
    assert not full.saturated
    assert (full.grown > 0).sum() == 400 - 25
    assert full.iterations == 16 + 375  # every grown pixel is processed once as a seed


def test_exclusion_and_limit_block_the_grow():
    d = np.full((6, 10), 1000, np.uint16)
    seed = np.zeros_like(d, np.uint8)
    seed[:, 0] = 1
    excl = np.zeros_like(seed)
    excl[:, 5] = 1  # a wall of excluded pixels (the dilated table)
    g = grow_region(d, seed, excl).grown > 0
    assert g[:, 1:5].all() and not g[:, 5:].any()
    lim = np.full(d.shape, 65535, np.uint16)
    lim[:, 3] = 900  # the floor: depth 1000 >= 900 is excluded
    g = grow_region(d, seed, limit_mm=lim).grown > 0
    assert g[:, 1:3].all() and not g[:, 3:].any()


def test_bad_input_raises_detection_error():
    d = np.full((4, 4), 1000, np.uint16)
    with pytest.raises(DetectionError, match="uint16"):
        grow_region(d.astype(np.float32), np.ones((4, 4)))
    with pytest.raises(DetectionError, match="seed_mask"):
        grow_region(d, np.ones((3, 4)))
    with pytest.raises(DetectionError):
        grow_region(d, np.ones((4, 4)), step_mm=float("nan"))
    with pytest.raises(DetectionError, match="limit_mm"):
        grow_region(d, np.ones((4, 4)), limit_mm=np.ones((4, 4), np.float32))
    empty = grow_region(d, np.zeros((4, 4)))
    assert not empty.grown.any() and empty.iterations == 0


def test_grow_from_colour_erodes_seeds_excludes_table_and_strips():
    H, W = 40, 50
    d = np.full((H, W), 3000, np.uint16)  # the background, far
    d[10:34, 10:30] = 1500  # the person
    d[10:34, 30:45] = 1520  # the table, touching the person at the same depth
    seed = np.zeros((H, W), np.uint8)
    seed[12:30, 8:22] = 255  # the colour mask, lagging 2 px left onto the background
    table = np.zeros_like(seed)
    table[10:34, 32:45] = 255  # the green drape (dilation covers the trailing columns 30-31)
    seeds = ColourSeeds(seed, table, seed, np.zeros_like(seed), (5, 36))
    cfg = GrowingConfig(seed_erode_px=5, table_dilate_px=5, close_px=3)
    out = grow_from_colour(d, seeds, cfg)
    m = out.mask > 0
    person = d == 1500
    assert m[person][:].mean() > 0.9  # most of the person, rows 10-33 minus strips
    assert not m[:, 31:].any()  # not the table
    assert not m[:5].any() and not m[36:].any()  # not the rows without colour
    assert not (m & (d == 3000)).sum() > 4  # the lagging seed did not start a background grow
    np.testing.assert_array_equal(strip_exclusion((4, 3), (1, 3))[:, 0], [1, 0, 0, 1])
    assert strip_exclusion((2, 2), (0, 0)).all()


def test_table_exclusion_spares_what_is_in_front_or_above():
    from fivesix_tracking.detection.region_growing import table_exclusion
    H, W = 30, 40
    depth = np.full((H, W), 2000, np.uint16)  # the drape, 2 m away
    table = np.zeros((H, W), np.uint8)
    table[:, 20:] = 255
    depth[10:20, 10:30] = 1700  # an arm reaching over it, 300 mm in front
    table[10:20, 20:30] = 0  # (the arm is not green)
    ex = table_exclusion(table, depth, 9) > 0  # the thesis: dilate by 4 px on every side
    import cv2
    np.testing.assert_array_equal(ex, cv2.dilate(table, np.ones((9, 9), np.uint8)) > 0)
    assert ex[10:14, 20:30].all()  # over the arm's rim too
    ex = table_exclusion(table, depth, 9, front_mm=30) > 0  # not onto what is in front of the table
    assert not ex[10:20, 10:30].any() and ex[:10, 16:].all() and ex[20:, 16:].all()
    # the arm seen with the drape's colour (colour/depth lag), above the table's top
    lagged = table.copy()
    lagged[10:20, 20:30] = 255
    above = np.full((H, W), 1800, np.uint16)  # nearer than 1.8 m: above the top
    ex = table_exclusion(lagged, depth, 9, front_mm=30, above_mm=above) > 0
    assert not ex[10:20, 10:30].any() and ex[:10, 20:].all()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([0, 1, 5, 9]), st.sampled_from([0.0, 30.0]), st.booleans())
def test_table_exclusion_in_its_window_equals_the_whole_image(seed, dilate_px, front_mm, use_above):
    from fivesix_tracking.detection.region_growing import _table_exclusion_window, table_exclusion
    rng = np.random.default_rng(seed)
    H, W = 40, 50
    depth = rng.choice([0, 1500, 1700, 1710, 2000], size=(H, W)).astype(np.uint16)
    table = np.zeros((H, W), np.uint8)
    y0, x0 = rng.integers(0, H), rng.integers(0, W)
    table[y0:y0 + rng.integers(0, 25), x0:x0 + rng.integers(0, 30)] = 255
    table[rng.random((H, W)) < 0.3] = 0
    above = rng.choice([1600, 1800, 65535], size=(H, W)).astype(np.uint16) if use_above else None
    want = _table_exclusion_window(table, depth, dilate_px, front_mm, above)
    got = table_exclusion(table, depth, dilate_px, front_mm, above)
    assert np.array_equal(got > 0, want > 0)
    # a box holding all table pixels (ColourSeeds.table_window) in place of the bounding box
    x, y, w, h = cv2.boundingRect(table)
    if w:
        a, b = int(rng.integers(0, 6)), int(rng.integers(0, 6))
        box = (max(0, x - a), max(0, y - b), min(W, x + w + b) - max(0, x - a), min(H, y + h + a) - max(0, y - b))
        assert np.array_equal(table_exclusion(table, depth, dilate_px, front_mm, above, bbox=box), got)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_clear_where_and_the_seed_box(seed):
    from fivesix_tracking.detection.region_growing import _clear_where

    r = np.random.default_rng(seed)
    H, W = 12, 15
    ex = ((r.random((H, W)) < 0.3) * 255).astype(np.uint8)
    a = np.zeros((H, W), np.uint8)
    b = np.zeros((H, W), np.uint8)
    a[2:9, 3:12] = (r.random((7, 9)) < 0.7) * 255
    b[2:9, 3:12] = (r.random((7, 9)) < 0.7) * 255
    want_a, want_b = cv2.bitwise_and(a, cv2.bitwise_not(ex)), cv2.bitwise_and(b, cv2.bitwise_not(ex))
    _clear_where(ex, a, b, (3, 2, 9, 7))
    assert np.array_equal(a, want_a) and np.array_equal(b, want_b)
    # grow_region with the seed mask's bounding box given: the same grow
    depth = (1000 + r.integers(0, 60, (H, W))).astype(np.uint16)
    seed_mask = want_a
    g = grow_region(depth, seed_mask, ex, step_mm=40.0)
    g2 = grow_region(depth, seed_mask, ex, step_mm=40.0, seed_bbox=cv2.boundingRect(seed_mask))
    assert np.array_equal(g.grown, g2.grown) and g.iterations == g2.iterations and g.bbox == g2.bbox
