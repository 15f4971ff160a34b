"""The inner-point observation model (thesis 3.3.2.2): numba kernels vs a plain numpy reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fivesix_tracking.tracker.likelihood import (
    InnerPointCount,
    PointGrid,
    PointList,
    count_inner,
    count_inner_reference,
    inside_cylinder_reference,
)


def _perp_basis(u):
    h = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(u, h)
    v /= np.linalg.norm(v)
    return v, np.cross(u, v)


def boundary_points(a, b, r, rng, n):
    """Points at and around the caps and the mantle: t in {0, 1, just in, just out}, distance
    from the axis r or a hair either side, plus some clearly inside/outside."""
    ab = b - a
    L = np.linalg.norm(ab)
    u = ab / L
    v, w = _perp_basis(u)
    eps = 1e-9
    t = rng.choice([0.0, 1.0, -eps, 1 + eps, eps, 1 - eps, 0.5, -0.3, 1.3], n) * L
    t = np.where(rng.random(n) < 0.3, rng.uniform(-0.2, 1.2, n) * L, t)
    rho = rng.choice([0.0, r, r * (1 - 1e-9), r * (1 + 1e-9), 0.5 * r, 1.5 * r], n)
    th = rng.uniform(0, 2 * np.pi, n)
    return a + t[:, None] * u + rho[:, None] * (np.cos(th)[:, None] * v + np.sin(th)[:, None] * w)


vec = st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3)))


@settings(max_examples=60, deadline=None)
@given(a=vec, d=vec, r=st.floats(0.01, 0.2), seed=st.integers(0, 2**31 - 1), n=st.integers(0, 400),
       n_cyl=st.integers(1, 8))
def test_kernels_match_reference(a, d, r, seed, n, n_cyl):
    rng = np.random.default_rng(seed)
    a = np.array(a)
    d = np.array(d)
    if np.linalg.norm(d) < 1e-3:
        d = np.array([0.0, 0.0, 0.3])
    # several cylinders sharing the root a (like the particles of one filter)
    bs = a + d + rng.normal(0, 0.1, (n_cyl, 3))
    bs[0] = a + d
    pts = np.concatenate([boundary_points(a, a + d, r, rng, n),
                          rng.uniform(-1.5, 1.5, (n // 2, 3)),
                          a + rng.normal(0, 0.3, (n // 2, 3))])
    ref = count_inner_reference(pts, a, bs, r)
    for cell in (0.03, 0.1, 0.5):
        assert np.array_equal(PointGrid.build(pts, cell).count(a, bs, r), ref)
    assert np.array_equal(PointList.build(pts).count(a, bs, r), ref)


def test_boundary_is_inclusive_and_caps_are_flat():
    a, b, r = np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.1
    pts = np.array([
        [0.0, 0.0, 0.0],  # on the cap centre: in
        [0.1, 0.0, 0.0],  # cap rim: in
        [0.1, 0.0, 1.0],  # other rim: in
        [0.0, 0.0, -1e-9],  # just below the cap: out
        [0.0, 0.0, 1.0 + 1e-9],  # just above the other: out
        [0.1 + 1e-9, 0.0, 0.5],  # just outside the mantle: out
        [0.0, 0.1, 0.5],  # on the mantle: in
        [0.07, 0.07, 0.5],  # inside: in
        [0.08, 0.08, 0.5],  # 0.113 from the axis: out
    ])
    expect = [True, True, True, False, False, False, True, True, False]
    assert list(inside_cylinder_reference(pts, a, b, r)) == expect
    for index in (PointGrid.build(pts, 0.05), PointList.build(pts)):
        assert index.count(a, b[None], r)[0] == sum(expect)


def test_known_counts_from_construction():
    """Points placed at known (t, rho) clearly inside or outside: counts known without the reference."""
    rng = np.random.default_rng(3)
    a = np.array([0.2, -0.3, 1.4])
    b = a + 0.27 * np.array([0.6, 0.0, -0.8])
    u = (b - a) / 0.27
    v, w = _perp_basis(u)
    n_in, n_out = 700, 900
    t_in, rho_in = rng.uniform(0.001, 0.269, n_in), 0.0499 * np.sqrt(rng.random(n_in))
    t_out = np.concatenate([rng.uniform(-0.2, -0.001, 300), rng.uniform(0.271, 0.5, 300), rng.uniform(0, 0.27, 300)])
    rho_out = np.concatenate([rng.uniform(0, 0.2, 600), rng.uniform(0.0501, 0.3, 300)])
    t = np.concatenate([t_in, t_out])
    rho = np.concatenate([rho_in, rho_out])
    th = rng.uniform(0, 2 * np.pi, len(t))
    pts = a + t[:, None] * u + rho[:, None] * (np.cos(th)[:, None] * v + np.sin(th)[:, None] * w)
    pts = pts[rng.permutation(len(pts))].astype(np.float32)
    for grid in (True, False):
        assert count_inner(pts, a, b[None], 0.05, grid=grid)[0] == n_in


def test_non_finite_points_are_ignored_and_empty_clouds_count_zero():
    pts = np.array([[0.0, 0.0, 0.5], [np.nan, 0.0, 0.5], [0.0, np.inf, 0.2]], dtype=np.float32)
    a, b = np.zeros(3), np.array([[0.0, 0.0, 1.0]])
    assert count_inner(pts, a, b, 0.1)[0] == 1
    assert count_inner(pts, a, b, 0.1, grid=False)[0] == 1
    empty = np.zeros((0, 3), dtype=np.float32)
    assert count_inner(empty, a, b, 0.1)[0] == 0
    assert count_inner(empty, a, b, 0.1, grid=False)[0] == 0
    # a zero-length bone holds nothing
    assert count_inner(pts, a, np.zeros((1, 3)), 0.1)[0] == 0


def test_wide_clouds_get_coarser_cells():
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.normal(0, 0.1, (500, 3)), [[500.0, 500.0, 500.0]]])
    g = PointGrid.build(pts, 0.01)
    assert np.prod(g.dims) <= PointGrid.MAX_CELLS
    b = rng.normal(0, 0.2, (10, 3))
    assert np.array_equal(g.count(np.zeros(3), b, 0.05), count_inner_reference(pts, np.zeros(3), b, 0.05))


def test_inner_point_count_scores():
    pts = np.array([[0.0, 0.0, z] for z in np.linspace(0.05, 0.95, 10)], dtype=np.float32)
    m = InnerPointCount(radius=0.05)
    f = m.prepare(pts)
    s = m.score(f, np.zeros(3), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.5], [1.0, 0.0, 0.0]]))
    assert list(s.inner) == [10, 5, 0]
    assert np.allclose(s.likelihood, [10, 5, 0])
    with pytest.raises(ValueError):
        InnerPointCount(radius=0)
    with pytest.raises(ValueError):
        m.prepare(np.zeros((4, 2)))
