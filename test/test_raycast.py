"""The numba ray caster against a slow numpy reference written independently per shape."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fivesix_tracking.synth import primitives as P
from fivesix_tracking.synth.raycast import raycast
from fivesix_tracking.transforms import axis_angle

FX, FY, CX, CY, W, H = 80.0, 80.0, 32.0, 24.0, 64, 48


def _rays():
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    return np.stack([(u - CX) / FX, (v - CY) / FY, np.ones_like(u)], axis=-1)


def _roots(a, b, c):
    """Smallest root > 0.05 of a t^2 + b t + c = 0, elementwise; inf if none."""
    disc = b * b - 4 * a * c
    ok = disc >= 0
    s = np.sqrt(np.where(ok, disc, 0.0))
    t1 = (-b - s) / (2 * a)
    t2 = (-b + s) / (2 * a)
    t = np.where(t1 > 0.05, t1, np.where(t2 > 0.05, t2, np.inf))
    return np.where(ok, t, np.inf)


def ref_t(p: P.Primitive, d: np.ndarray) -> np.ndarray:
    g = p.geom
    if p.kind == P.SPHERE:
        c, r = g[0:3], g[6]
        return _roots((d * d).sum(-1), -2 * (d @ c), c @ c - r * r)
    if p.kind == P.ELLIPSOID:
        # quadric form (x - c)^T M (x - c) = 1 with M = R^T diag(1/e^2) R
        c, R, e = g[0:3], g[3:12].reshape(3, 3), g[12:15]
        M = R.T @ np.diag(1 / e**2) @ R
        dM = d @ M
        return _roots((dM * d).sum(-1), -2 * (dM @ c), c @ M @ c - 1)
    if p.kind == P.CAPSULE:
        # union of two spheres and the finite cylinder between them
        a, b, r = g[0:3], g[3:6], g[6]
        ts = [ref_t(P.sphere(a, r, 0, 0), d), ref_t(P.sphere(b, r, 0, 0), d)]
        ax = (b - a) / np.linalg.norm(b - a)
        dp = d - (d @ ax)[..., None] * ax
        ap = -a - (-a @ ax) * ax  # origin relative to a, perpendicular part
        t = _roots((dp * dp).sum(-1), 2 * (dp @ ap), ap @ ap - r * r)
        with np.errstate(invalid="ignore"):
            y = (np.where(np.isfinite(t), t, 0.0)[..., None] * d - a) @ ax
        ok = np.isfinite(t) & (y >= 0) & (y <= np.linalg.norm(b - a))
        ts.append(np.where(ok, t, np.inf))
        return np.minimum.reduce(ts)
    if p.kind == P.BOX:
        c, R, e = g[0:3], g[3:12].reshape(3, 3), g[12:15]
        o = R @ (-c)
        dl = d @ R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-e - o) / dl
            t2 = (e - o) / dl
        lo = np.nanmax(np.minimum(t1, t2), axis=-1)
        hi = np.nanmin(np.maximum(t1, t2), axis=-1)
        t = np.where(lo > 0.05, lo, hi)
        return np.where((lo <= hi) & (t > 0.05), t, np.inf)
    if p.kind == P.PLANE:
        pt, n = g[0:3], g[3:6]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (pt @ n) / (d @ n)
        return np.where(t > 0.05, t, np.inf)
    raise AssertionError(p.kind)


def random_prim(r: np.random.Generator, kind: int) -> P.Primitive:
    c = np.array([r.uniform(-0.8, 0.8), r.uniform(-0.6, 0.6), r.uniform(1.0, 3.0)])
    R = axis_angle(r.normal(size=3), r.uniform(0, np.pi))
    if kind == P.SPHERE:
        return P.sphere(c, r.uniform(0.05, 0.4), 1, 0)
    if kind == P.CAPSULE:
        return P.capsule(c, c + r.normal(0, 0.4, 3), r.uniform(0.03, 0.2), 1, 0)
    if kind == P.BOX:
        return P.box(c, r.uniform(0.05, 0.4, 3), 1, 0, R)
    if kind == P.ELLIPSOID:
        return P.ellipsoid(c, r.uniform(0.05, 0.4, 3), 1, 0, R)
    return P.plane(c + [0, 0, 2], r.normal(size=3), 1, 0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 8))
def test_random_scenes_match_reference(seed, n):
    r = np.random.default_rng(seed)
    prims = [random_prim(r, int(r.integers(0, 5))) for _ in range(n)]
    scene = P.pack(prims)
    hits = raycast(scene, FX, FY, CX, CY, W, H)
    d = _rays()
    ts = np.stack([ref_t(p, d) for p in prims])
    ref = ts.min(axis=0)
    both = np.isfinite(ref) & np.isfinite(hits.depth)
    assert np.array_equal(np.isfinite(ref), np.isfinite(hits.depth))
    np.testing.assert_allclose(hits.depth[both], ref[both], rtol=1e-7, atol=1e-9)
    # the primitive index is the reference's argmin where the nearest hit is unambiguous
    order = np.sort(ts, axis=0)
    if n > 1:
        with np.errstate(invalid="ignore"):
            clear = both & ((order[1] - order[0]) > 1e-6)
    else:
        clear = both
    assert np.array_equal(hits.prim[clear], ts.argmin(axis=0)[clear])


@pytest.mark.parametrize("kind", [P.SPHERE, P.CAPSULE, P.BOX, P.ELLIPSOID, P.PLANE])
def test_normals_are_unit_and_face_the_camera(kind):
    r = np.random.default_rng(kind)
    for _ in range(50):  # a primitive that is in view
        hits = raycast(P.pack([random_prim(r, kind)]), FX, FY, CX, CY, W, H)
        m = np.isfinite(hits.depth)
        if m.sum() > 20:
            break
    assert m.sum() > 20
    n = hits.normal[m].astype(float)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    # outside surfaces face the viewer: normal . ray < 0
    assert (np.einsum("ij,ij->i", n, _rays()[m]) < 1e-6).all()


def test_camera_inside_a_box_sees_its_walls():
    room = P.box((0, 0, 0), (3, 3, 3), 2, 0)
    hits = raycast(P.pack([room]), FX, FY, CX, CY, W, H)
    assert np.isfinite(hits.depth).all()
    np.testing.assert_allclose(hits.depth[H // 2, W // 2], 3.0)


def test_to_camera_preserves_the_image():
    """Rendering in world coordinates through T equals rendering the transformed scene."""
    r = np.random.default_rng(3)
    prims = [random_prim(r, k) for k in (0, 1, 2, 3)]
    T = np.eye(4)
    T[:3, :3] = axis_angle([0.2, 1, 0.1], 0.3)
    T[:3, 3] = [0.1, -0.2, 0.3]
    Tinv = np.linalg.inv(T)
    world = P.to_camera(P.pack(prims), Tinv)  # the scene as seen from a camera at T
    back = P.to_camera(world, T)
    a = raycast(P.pack(prims), FX, FY, CX, CY, W, H)
    b = raycast(back, FX, FY, CX, CY, W, H)
    np.testing.assert_allclose(a.depth, b.depth, rtol=1e-9)
