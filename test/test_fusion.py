"""Merging camera clouds in the workcell frame (thesis 3.2.3): transforms, outlier filter, voxels."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from fivesix_tracking.fusion import (_OFFSETS27, CloudFusion, FusionConfig, FusionError, VoxelTable, _cell_coords,
                                     _knn_mean, _knn_mean_dense, _sort_by_dense_cell, extrinsics_matrix,
                                     knn_mean_distance, merge_clouds, merge_voxel, statistical_outlier_filter,
                                     transform_points, voxel_grid)
from fivesix_tracking.transforms import axis_angle, homogeneous, invert, matrix_to_quat


def _T(seed):
    r = np.random.default_rng(seed)
    return homogeneous(axis_angle(r.normal(size=3), r.uniform(0, np.pi)), r.uniform(-2, 2, 3))


def test_extrinsics_matrix():
    T = _T(1)
    q = matrix_to_quat(T[:3, :3])
    np.testing.assert_allclose(extrinsics_matrix(T[:3, 3], q), T, atol=1e-12)
    np.testing.assert_allclose(extrinsics_matrix([0, 0, 0], [0, 0, 0, 1]), np.eye(4))
    for t, q, msg in [([0, 0], [0, 0, 0, 1], "translation"), ([0, 0, 0], [0, 0, 0], "quaternion"),
                      ([0, 0, 0], [0, 0, 0, 0], "zero norm"), ([0, 0, 0], [0, 0, 0, 2], "unit"),
                      ([0, np.nan, 0], [0, 0, 0, 1], "finite"), ("abc", [0, 0, 0, 1], "translation")]:
        with pytest.raises(FusionError, match=msg):
            extrinsics_matrix(t, q)


def test_merge_known_clouds_through_known_transforms():
    r = np.random.default_rng(0)
    world = r.uniform(-1, 1, (300, 3))
    Ts = {f"kinect2_{k}": _T(k) for k in range(1, 5)}
    parts = np.array_split(np.arange(300), 4)
    clouds = {name: (world[idx] @ invert(T)[:3, :3].T + invert(T)[:3, 3]).astype(np.float32)
              for (name, T), idx in zip(Ts.items(), parts)}
    m, counts = merge_clouds(clouds, Ts, return_counts=True)
    assert m.dtype == np.float32 and counts == {n: len(i) for n, i in zip(Ts, parts)}
    np.testing.assert_allclose(m, world, atol=2e-5)
    # a camera missing from the set, or present with None / empty: fine
    sub = {"kinect2_2": clouds["kinect2_2"], "kinect2_4": None, "kinect2_3": np.zeros((0, 3), np.float32)}
    np.testing.assert_allclose(merge_clouds(sub, Ts), world[parts[1]], atol=2e-5)
    assert merge_clouds({}, Ts).shape == (0, 3)
    # NaN rows dropped
    c = clouds["kinect2_1"].copy()
    c[3] = np.nan
    assert len(merge_clouds({"kinect2_1": c}, Ts)) == len(c) - 1
    np.testing.assert_allclose(transform_points(c, Ts["kinect2_1"]), np.delete(world[parts[0]], 3, 0), atol=2e-5)
    # one to eight cameras
    eight = {f"c{i}": world[:10] for i in range(8)}
    assert len(merge_clouds(eight, {k: np.eye(4) for k in eight})) == 80
    with pytest.raises(FusionError, match="at most 8"):
        merge_clouds({f"c{i}": world[:10] for i in range(9)}, {f"c{i}": np.eye(4) for i in range(9)})
    with pytest.raises(FusionError, match="kinect2_9: no extrinsics"):
        merge_clouds({"kinect2_9": world[:5]}, Ts)
    with pytest.raises(FusionError, match=r"\(N, 3\)"):
        merge_clouds({"kinect2_1": world[:, :2]}, Ts)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(FusionError, match="rigid"):
        merge_clouds({"kinect2_1": world}, {"kinect2_1": bad})


def _surface(n, seed=0, noise=0.002):
    """Points on a 1 x 0.6 m bent sheet, like a torso seen from two sides."""
    r = np.random.default_rng(seed)
    u, v = r.uniform(0, 1, n), r.uniform(0, 0.6, n)
    return np.column_stack([u, v, 0.1 * np.sin(3 * u)]) + r.normal(0, noise, (n, 3))


def test_knn_mean_distance_is_exact():
    r = np.random.default_rng(1)
    pts = np.vstack([_surface(3000), r.uniform(-1, 2, (40, 3)), _surface(50, 2) + [0, 0, 0.5]])
    for k, cell in [(4, 0.02), (1, 0.01), (8, 0.05)]:
        d = knn_mean_distance(pts, k, cell, max_search_m=10.0)
        ref, _ = cKDTree(pts).query(pts, k=k + 1)
        np.testing.assert_allclose(d, ref[:, 1:].mean(axis=1), rtol=1e-5, atol=1e-6)  # float32 distances
    capped = knn_mean_distance(pts, 4, 0.02, max_search_m=0.1)
    ref, _ = cKDTree(pts).query(pts, k=5)
    np.testing.assert_allclose(capped, np.minimum(ref[:, 1:], 0.1).mean(axis=1), rtol=1e-5, atol=1e-6)  # float32 distances
    with pytest.raises(FusionError, match="NaN"):
        knn_mean_distance(np.array([[0, 0, np.nan], [0, 0, 0]]))


def test_outlier_filter_removes_planted_outliers():
    r = np.random.default_rng(2)
    inliers = _surface(5000, 3)
    outliers = inliers[r.choice(5000, 60)] + r.normal(0, 1, (60, 3)) * [0.1, 0.1, 0.1] + [0, 0, 0.15]
    pts = np.vstack([inliers, outliers, [[5.0, 5.0, 5.0]]])
    kept, keep = statistical_outlier_filter(pts, k=4, std_ratio=1.0)
    assert keep[5000:].sum() <= 3  # the planted ones are gone (a few may land on the sheet)
    assert keep[:5000].mean() > 0.8  # pcdenoise at 1 sd also trims the sparsest inliers
    assert kept.dtype == np.float32 and len(kept) == keep.sum()
    few = statistical_outlier_filter(pts[:3], k=4)
    assert len(few[0]) == 3 and few[1].all()
    empty = statistical_outlier_filter(np.zeros((0, 3)), k=4)
    assert empty[0].shape == (0, 3)


def test_voxel_grid_centroids():
    pts = np.array([[0.001, 0.001, 0.001], [0.009, 0.009, 0.009], [0.015, 0.0, 0.0], [-0.001, 0, 0],
                    [np.nan, 0, 0]])
    v = voxel_grid(pts, 0.01)
    ref = {(0.005, 0.005, 0.005), (0.015, 0.0, 0.0), (-0.001, 0.0, 0.0)}
    assert {tuple(np.round(p, 6)) for p in v.astype(np.float64)} == ref
    assert 1500 < len(voxel_grid(_surface(20000), 0.02)) < 3000  # a 0.6 m2 sheet at 2 cm
    line = np.column_stack([np.arange(3000) * 0.02 + 0.005, np.zeros(3000), np.zeros(3000)])
    np.testing.assert_allclose(np.sort(voxel_grid(line, 0.01)[:, 0]), line[:, 0], atol=1e-5)  # all apart: the table grows
    T = _T(4)
    cl = {"a": _surface(500).astype(np.float32), "b": _surface(500, 9).astype(np.float32)}
    mv, counts = merge_voxel(cl, {"a": T, "b": np.eye(4)}, 0.02)
    ref = voxel_grid(merge_clouds(cl, {"a": T, "b": np.eye(4)}), 0.02)
    np.testing.assert_allclose(np.sort(mv, axis=0), np.sort(ref, axis=0), atol=1e-5)
    assert counts == {"a": 500, "b": 500}


def test_cloud_fusion_and_config():
    Ts = {"kinect2_1": _T(5), "kinect2_2": _T(6)}
    world = _surface(4000)
    clouds = {n: (world @ invert(T)[:3, :3].T + invert(T)[:3, 3]).astype(np.float32) for n, T in Ts.items()}
    clouds["kinect2_2"] = np.vstack([clouds["kinect2_2"], [[9.0, 9.0, 9.0]]]).astype(np.float32)
    f = CloudFusion(Ts, FusionConfig(voxel_size_m=0.0))
    out = f.fuse(clouds)
    assert out.n_merged == 8001 and out.per_camera == {"kinect2_1": 4000, "kinect2_2": 4001}
    assert np.abs(out.points).max() < 2.0 and len(out.points) > 6000
    fv = CloudFusion(Ts).fuse(clouds)  # default: 1.5 cm voxels first
    assert len(fv.points) < 0.6 * len(out.points) and np.abs(fv.points).max() < 2.0
    assert len(CloudFusion(Ts).fuse({"kinect2_1": None}).points) == 0
    with pytest.raises(FusionError, match="kinect2_3"):
        f.fuse({"kinect2_3": world})
    with pytest.raises(FusionError):
        CloudFusion({})
    c = FusionConfig.from_dict({"voxel_size_m": 0.02, "outlier_k": 6})
    assert c.voxel_size_m == 0.02 and c.outlier_k == 6 and c.knn_cell == 0.05
    for d, key in [({"outlier_k": 0}, "fusion.outlier_k"), ({"voxel_size_m": -1}, "fusion.voxel_size_m"),
                   ({"outlier_filter": "yes"}, "fusion.outlier_filter"), ({"voxel": 1}, "fusion.voxel"),
                   ({"knn_max_search_m": 0}, "fusion.knn_max_search_m")]:
        with pytest.raises(FusionError) as e:
            FusionConfig.from_dict(d)
        assert str(e.value).startswith(key)


# -- the kernels against slow references ---------------------------------------------------------

@st.composite
def clouds(draw):
    """Person-like clouds: clusters of surface points, stray points, duplicates, a few to a few
    thousand points, in float32 (the merged clouds are)."""
    r = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    n = draw(st.integers(1, 1500))
    spread = draw(st.sampled_from([0.05, 0.3, 1.0]))
    pts = r.normal(0, spread, (n, 3)) + r.uniform(-2, 2, 3)
    if draw(st.booleans()):  # a few far away (sparse outliers)
        m = min(n, 5)
        pts[:m] += r.uniform(-3, 3, (m, 3))
    if n > 2 and draw(st.booleans()):  # exact duplicates (zero distances, ties)
        pts[n // 2:] = pts[: n - n // 2]
    if draw(st.booleans()):  # on a grid: many points exactly on cell boundaries
        pts = np.round(pts / 0.01) * 0.01
    return pts.astype(np.float32).astype(np.float64)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(clouds(), st.integers(1, 4), st.sampled_from([0.01, 0.0375, 0.1]), st.sampled_from([0.05, 0.1, 0.5]))
def test_dense_knn_kernel_equals_the_hashed_one(pts, k, cell, max_search):
    """The dense-grid k-NN gives the hashed grid's numbers bit for bit, and both the brute-force
    mean distances up to float32 rounding (capped at the search's reach)."""
    shells = max(1, int(np.ceil(max_search / cell)))
    hashed = _knn_mean(pts, cell, k, shells, 1, _OFFSETS27)
    coords, lo, hi = _cell_coords(pts, cell)
    assert np.array_equal(coords, np.floor(pts * (1.0 / cell)).astype(np.int64))
    dims = np.array([h - l + 1 + 2 * shells for l, h in zip(lo, hi)], dtype=np.int64)
    if dims.prod() > 3_000_000:  # far-flung: knn_mean_distance takes the hash
        return
    dense = _knn_mean_dense(pts, coords, lo, dims, shells, cell, k, shells)
    assert np.array_equal(dense, hashed)
    if len(pts) > 1:
        d = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1))
        np.fill_diagonal(d, np.inf)
        # fewer than k other points: the kernel counts each missing neighbour at the search's cap
        d = np.hstack([d, np.full((len(pts), k), np.inf)])
        ref = np.minimum(np.sort(d, axis=1)[:, :k], shells * cell).mean(axis=1)
        np.testing.assert_allclose(dense, ref, rtol=1e-5, atol=1e-7)


def test_sort_by_dense_cell_is_a_stable_counting_sort():
    r = np.random.default_rng(5)
    pts = r.uniform(-0.3, 0.3, (500, 3))
    coords, lo, hi = _cell_coords(pts, 0.05)
    dims = np.array([h - l + 1 + 4 for l, h in zip(lo, hi)], dtype=np.int64)
    start, order, lin = _sort_by_dense_cell(pts, coords, lo, dims, 2)
    c = coords - lo + 2
    want_lin = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
    assert np.array_equal(order, np.argsort(want_lin, kind="stable")) and np.array_equal(lin, want_lin[order])
    assert np.array_equal(np.diff(start), np.bincount(want_lin, minlength=dims.prod())) and start[0] == 0


def test_knn_mean_distance_takes_the_hash_for_far_flung_clouds_and_k_above_4():
    r = np.random.default_rng(6)
    pts = np.vstack([r.normal(0, 0.05, (300, 3)), [[40.0, -30.0, 20.0]]])  # one point far away
    for k in (2, 6):
        got = knn_mean_distance(pts, k, 0.02, 0.1)
        want = _knn_mean(np.ascontiguousarray(pts), 0.02, k, 5, 1, _OFFSETS27)
        assert np.array_equal(got, want)


def _reference_voxelise(items, voxel_m):
    """Literally: transform each finite point (left to right, in float64), sum per voxel in
    first-seen order, centroids in float32."""
    inv = 1.0 / voxel_m
    sums: dict = {}
    for p, R, t in items:
        for x0, y0, z0 in np.asarray(p, dtype=np.float64).tolist():
            if not (np.isfinite(x0) and np.isfinite(y0) and np.isfinite(z0)):
                continue
            x = R[0][0] * x0 + R[0][1] * y0 + R[0][2] * z0 + t[0]
            y = R[1][0] * x0 + R[1][1] * y0 + R[1][2] * z0 + t[1]
            z = R[2][0] * x0 + R[2][1] * y0 + R[2][2] * z0 + t[2]
            key = (int(np.floor(x * inv)), int(np.floor(y * inv)), int(np.floor(z * inv)))
            s = sums.setdefault(key, [0.0, 0.0, 0.0, 0.0])
            s[0] += x
            s[1] += y
            s[2] += z
            s[3] += 1.0
    return np.array([[s[0] / s[3], s[1] / s[3], s[2] / s[3]] for s in sums.values()], dtype=np.float32).reshape(-1, 3)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([0.005, 0.015, 0.05]), st.booleans())
def test_voxel_accumulation_matches_the_reference(seed, voxel, sorted_runs):
    """Centroids (same values, same first-seen order) of two transformed clouds; raster-like
    runs of points in one voxel (``sorted_runs``) take the kernel's register path."""
    r = np.random.default_rng(seed)
    a = r.normal(0, 0.1, (int(r.integers(1, 800)), 3)).astype(np.float32)
    b = r.normal(0.05, 0.1, (int(r.integers(0, 300)), 3)).astype(np.float32)
    if sorted_runs:
        a = a[np.lexsort(np.floor(a.T / voxel))]
    if len(b):
        b[r.random(len(b)) < 0.05] = np.nan
    T = _T(seed % 1000)
    got, counts = merge_voxel({"a": a, "b": b}, {"a": T, "b": np.eye(4)}, voxel, VoxelTable(16))
    want = _reference_voxelise([(a, T[:3, :3].tolist(), T[:3, 3].tolist()),
                                (b, np.eye(3).tolist(), [0.0, 0.0, 0.0])], voxel)
    assert np.array_equal(got, want)
    assert counts["a"] == len(a) and counts.get("b", 0) == int(np.isfinite(b).all(axis=1).sum())
