"""The ``default`` tracker's numba kernels against their plain-numpy references
(``tracker/exclusive_count.py``, ``tracker/arm_search.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from fivesix_tracking.tracker.arm_search import (DirectionLimits, distinct_top, distinct_top_reference,
                                                 normalise_rows, normalise_rows_reference, perturb, place_bones,
                                                 place_bones_reference, shell_pick, shell_pick_reference,
                                                 sphere_directions)
from fivesix_tracking.tracker.exclusive_count import (ExclusiveGrid, count_exclusive_reference, cross_section,
                                                      cross_section_reference, fit_circle, mark_box_reference,
                                                      mark_inside_reference, outside_claims,
                                                      outside_claims_reference, segment_distance,
                                                      segment_distance_reference)
from fivesix_tracking.tracker.likelihood import count_inner_reference
from fivesix_tracking.tracker.shapes import Box, Cylinder


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def cloud(rng, n=4000):
    """Points in a 1 m cube plus a dense tube (many points near cylinder walls)."""
    p = rng.uniform(-0.5, 0.5, (n, 3))
    t, th = rng.uniform(0, 1, n // 2), rng.uniform(0, 2 * np.pi, n // 2)
    tube = np.stack([0.4 * t - 0.2, 0.05 * np.cos(th), 0.05 * np.sin(th)], 1)
    return np.concatenate([p, tube])


@pytest.mark.parametrize("n_seg", [1, 3])
@pytest.mark.parametrize("exclusion", [False, True])
@pytest.mark.parametrize("one_root", [False, True])
def test_exclusive_count_matches_reference(rng, n_seg, exclusion, one_root):
    g = ExclusiveGrid.build(cloud(rng), cell=0.1)
    g.mask[rng.random(len(g)) < 0.25] = 1
    b = rng.uniform(-0.35, 0.35, (60, 3))
    a = rng.uniform(-0.35, 0.35, (1, 3)) if one_root else rng.uniform(-0.35, 0.35, (60, 3))
    ea, eb = rng.uniform(-0.3, 0.3, (60, 3)), rng.uniform(-0.3, 0.3, (60, 3))
    ex_r = 0.07 if exclusion else 0.0
    got = g.count(a, b, 0.08, ea, eb, ex_r, n_seg=n_seg)
    ref = count_exclusive_reference(g.points, g.claimed, a[0] if one_root else a, b, 0.08, ea, eb, ex_r, n_seg)
    assert got.shape == (60, n_seg) and got.sum() > 100
    np.testing.assert_array_equal(got, ref)


def test_unmasked_count_is_the_thesis_count(rng):
    g = ExclusiveGrid.build(cloud(rng))
    g.mask[:] = 1
    a, b = rng.uniform(-0.3, 0.3, (40, 3)), rng.uniform(-0.3, 0.3, (40, 3))
    np.testing.assert_array_equal(g.count(a, b, 0.06, use_mask=False)[:, 0],
                                  count_inner_reference(g.points, a, b, 0.06))
    assert g.count(a, b, 0.06).sum() == 0  # everything claimed


def test_mark_inside_and_box(rng):
    g = ExclusiveGrid.build(cloud(rng))
    a, b = rng.uniform(-0.3, 0.3, (5, 3)), rng.uniform(-0.3, 0.3, (5, 3))
    r = rng.uniform(0.03, 0.1, 5)
    g.mark(a, b, r)
    np.testing.assert_array_equal(g.claimed, mark_inside_reference(g.points, a, b, r))
    box = Box("t", np.array([0.1, 0.0, -0.1]), np.linalg.qr(rng.normal(size=(3, 3)))[0], np.array([0.1, 0.2, 0.15]))
    before = g.claimed
    g.mark_box(box)
    np.testing.assert_array_equal(g.claimed, before | mark_box_reference(g.points, box.centre, box.axes,
                                                                         box.half_extents))
    g.clear()
    assert not g.claimed.any()


def test_outside_claims(rng):
    p = cloud(rng)
    box = Box("t", np.array([0.0, 0.1, 0.0]), np.linalg.qr(rng.normal(size=(3, 3)))[0], np.array([0.15, 0.1, 0.2]))
    head = Cylinder("h", np.array([0.0, 0.0, 0.2]), np.array([0.05, 0.0, 0.45]), 0.1)
    got = outside_claims(p, box, head)
    np.testing.assert_array_equal(got, outside_claims_reference(p, box, head))
    assert 0 < got.sum() < len(p)


def test_segment_distance(rng):
    p0, p1, q0, q1 = (rng.normal(size=(200, 3)) for _ in range(4))
    np.testing.assert_allclose(segment_distance(p0, p1, q0, q1), segment_distance_reference(p0, p1, q0, q1),
                               atol=2e-3)
    np.testing.assert_allclose(segment_distance(p0, p1, q0[0], q1[0]),
                               segment_distance_reference(p0, p1, q0[0], q1[0]), atol=2e-3)
    # parallel, touching, crossing and degenerate segments
    assert segment_distance([0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0])[0] == pytest.approx(1.0)
    assert segment_distance([0, 0, 0], [1, 0, 0], [0.5, -1, 0], [0.5, 1, 0])[0] == pytest.approx(0.0)
    assert segment_distance([0, 0, 0], [0, 0, 0], [0, 1, 0], [1, 1, 0])[0] == pytest.approx(1.0)
    assert segment_distance([2, 0, 0], [3, 0, 0], [0, 0, 0], [1, 0, 0])[0] == pytest.approx(1.0)


def test_cross_section_and_circle_fit(rng):
    # a tube of radius 4 cm along a tilted axis, seen from one side only (half the surface)
    a, b = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.1, -0.1])
    u = (b - a) / np.linalg.norm(b - a)
    v = np.cross(u, [0, 0, 1.0])
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    t, th = rng.uniform(0, 1, 800), rng.uniform(0, np.pi, 800)
    pts = a + t[:, None] * (b - a) + 0.04 * (np.cos(th)[:, None] * v + np.sin(th)[:, None] * w)
    pts += rng.normal(0, 0.002, pts.shape)
    off = 0.02 * v  # the axis we cut along is 2 cm off
    claimed = (rng.random(len(pts)) < 0.2).astype(np.uint8)
    q, qv, qw = cross_section(pts, claimed, a + off, b + off, 0.3, 0.7, 0.12)
    qr, _, _ = cross_section_reference(pts, claimed, a + off, b + off, 0.3, 0.7, 0.12)
    np.testing.assert_allclose(q, qr, atol=1e-12)
    centre, radius, rms = fit_circle(q)
    assert radius == pytest.approx(0.04, abs=0.004) and rms < 0.004
    assert np.linalg.norm(centre - np.array([-0.02, 0.0])) < 0.005  # the true axis, in the cut's plane
    assert fit_circle(q[:5]) is None


def test_directions(rng):
    d = sphere_directions(400)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    assert abs(d.mean(axis=0)).max() < 0.01  # spread evenly
    v = rng.normal(size=(100, 3))
    v[5] = 0.0
    np.testing.assert_allclose(normalise_rows(v), normalise_rows_reference(v), atol=1e-15)
    p = perturb(np.repeat([[1.0, 0, 0]], 2000, 0), 0.1, rng)
    ang = np.arccos(np.clip(p[:, 0], -1, 1))
    assert np.sqrt(np.mean(ang ** 2) / 2) == pytest.approx(0.1, rel=0.1)  # ~0.1 rad per tangent axis
    lim = DirectionLimits.from_degrees((-60.0, 70.0), (-150.0, 60.0))
    np.testing.assert_array_equal(lim.contains(d), lim.contains_reference(d))
    down = normalise_rows(np.array([[0.0, 0.01, -1.0]]))  # azimuth 90 deg, outside; but at the pole
    low = DirectionLimits.from_degrees((-90.0, 70.0), (-150.0, 60.0))
    assert low.contains(down)[0] and low.contains_reference(down)[0] and not lim.contains(down)[0]


def test_place_bones(rng):
    d = normalise_rows(rng.normal(size=(500, 3)))
    parents = rng.normal(0, 0.1, (500, 3))
    frame = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    lim = DirectionLimits.from_degrees((-60.0, 70.0), (-150.0, 80.0))
    box = Box("t", np.array([0.05, 0.0, 0.0]), np.eye(3), np.array([0.1, 0.15, 0.3]))
    ref = normalise_rows(rng.normal(size=(500, 3)))
    for par in (parents, parents[0]):
        for r in (None, ref, ref[0]):
            ok, child = place_bones(d, par, frame, 0.3, lim, box, r, 2.0)
            ok_r, child_r = place_bones_reference(d, par, frame, 0.3, lim, box, r, 2.0)
            np.testing.assert_array_equal(ok, ok_r)
            np.testing.assert_allclose(child, child_r, atol=1e-12)
            assert 0 < ok.sum() < len(d)


def test_shell_pick_and_distinct_top(rng):
    p = rng.uniform(-1, 1, (3000, 3))
    mask = (rng.random(3000) < 0.3).astype(np.uint8)
    centres = rng.uniform(-0.3, 0.3, (3, 3))
    u = rng.random((3, 9))
    got = shell_pick(p, mask, centres, 0.5, u)
    np.testing.assert_allclose(got, shell_pick_reference(p, mask, centres, 0.5, u), atol=1e-12)
    assert np.isnan(shell_pick(p, mask, centres, 5.0, u)).all()  # nothing that far
    d = normalise_rows(rng.normal(size=(200, 3)))
    s = rng.integers(0, 30, 200).astype(float)
    for k, ang in ((5, 0.3), (12, 0.8), (1, 0.1)):
        np.testing.assert_array_equal(distinct_top(d, s, k, ang), distinct_top_reference(d, s, k, ang))
