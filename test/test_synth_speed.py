"""The renderer's faster kernels (issue 12, render speed) against the slower code they replace:
each gives the same numbers bit for bit, and a Workcell rendering cameras in parallel threads
gives the same frames as one rendering them one after the other."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fivesix_tracking.synth import labels as L
from fivesix_tracking.synth import primitives as P
from fivesix_tracking.synth import skinning as S
from fivesix_tracking.synth import raycast as RC
from fivesix_tracking.synth import sensor as SE
from fivesix_tracking.synth.body import Clothing
from fivesix_tracking.synth.clutter import OTHER_PERSON
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.mesh_body import MeshBody
from fivesix_tracking.synth.noise import make_key
from fivesix_tracking.synth.subjects import SUBJECTS
from fivesix_tracking.synth.workcell import Workcell
from fivesix_tracking.transforms import axis_angle

FX, FY, CX, CY, W, H = 80.0, 80.0, 32.0, 24.0, 64, 48


def _soup(r, n):
    c = np.column_stack([r.uniform(-0.6, 0.6, n), r.uniform(-0.4, 0.4, n), r.uniform(0.8, 3.0, n)])
    V = (c[:, None, :] + r.normal(0, r.uniform(0.02, 0.5), (n, 3, 3))).reshape(-1, 3)
    N = r.normal(size=V.shape)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return V, N, np.arange(3 * n).reshape(n, 3)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_smooth_grid_gives_the_per_pixel_field(seed):
    """The lateral noise's field looked up on its per-frame cell grid equals the per-pixel draw."""
    key = make_key(seed, 3)
    Hh, Ww = 424, 512
    for stream in (5, 6):
        g = SE._smooth_grid(key, stream, 4, Hh, Ww)
        r = np.random.default_rng(seed)
        for u, v in zip(r.integers(3, Ww - 3, 200), r.integers(3, Hh - 3, 200)):
            assert SE._smooth_lookup(g, int(u), int(v), 4) == SE._smooth_field(key, stream, int(u), int(v), 4, Ww)


def test_skin_with_normals_is_skin_and_skin_normals():
    mb = MeshBody(SUBJECTS[2], Clothing(gown=True, long_sleeves=True, looseness=1.0))
    j = mb.rest_joints + np.random.default_rng(1).normal(0, 0.05, mb.rest_joints.shape)
    mats = S.skin_matrices(S.bone_frames(j, mb.hip_drop), mb.rest_frames)
    V, N = S.skin_with_normals(mb.dressed, mb.dressed_normals, mb.W, mats)
    assert np.array_equal(V, S.skin(mb.dressed, mb.W, mats))
    assert np.array_equal(N, S.skin_normals(mb.dressed_normals, mb.W, mats))
    with pytest.raises(ValueError):
        S.skin_with_normals(mb.dressed, mb.dressed_normals[:-1], mb.W, mats)


def test_packed_body_shares_the_bone_frames():
    """One set of bone frames per pose: the same triangles as posing body and skirt apart."""
    mb = MeshBody(SUBJECTS[1], Clothing(gown=True, long_sleeves=True, looseness=1.0))
    j = mb.rest_joints + np.random.default_rng(2).normal(0, 0.04, mb.rest_joints.shape)
    V, N = mb.posed(j, 0.7)
    sk = mb.skirt_posed(j, 0.7)
    ref = P.pack_triangles(np.vstack([V, sk[0]]), np.vstack([N, sk[1]]), np.vstack([mb.F, mb.skirt_F + len(V)]),
                           np.zeros(len(mb.F) + len(mb.skirt_F)), np.zeros(len(mb.F) + len(mb.skirt_F)))
    assert np.array_equal(mb.packed(j, 0.7).geom, ref.geom)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_to_camera_equals_the_reference(seed):
    r = np.random.default_rng(seed)
    V, N, F = _soup(r, 50)
    tris = P.pack_triangles(V, N, F, np.ones(50), np.zeros(50))
    other = P.pack([P.sphere((0.1, 0.0, 1.5), 0.2, 2, 1), P.capsule((0, 0, 1), (0.2, 0.1, 1.4), 0.05, 1, 1),
                    P.box((0.3, 0.1, 2.0), (0.1, 0.2, 0.05), 1, 1, axis_angle([1, 0.2, 0], 0.4)),
                    P.ellipsoid((0, 0.2, 2.2), (0.1, 0.2, 0.3), 1, 1), P.plane((0, 0, 3.5), (0, 0.2, -1), 1, 1)])
    scene = P.PackedScene.concat(P.PackedScene.concat(other, tris), other)  # triangles between
    T = np.eye(4)
    T[:3, :3] = axis_angle(r.normal(size=3), r.uniform(0, 3))
    T[:3, 3] = r.normal(size=3)
    a, b = P.to_camera(scene, T), P.to_camera_reference(scene, T)
    assert np.array_equal(a.geom, b.geom)
    tri = scene.kind == P.TRIANGLE
    assert np.array_equal(a.bsphere[~tri], b.bsphere[~tri])
    np.testing.assert_allclose(a.bsphere[tri], b.bsphere[tri], rtol=0, atol=1e-12)  # unused by the caster
    assert len(P.to_camera(other, T)) == len(other)


def _tile_inputs(scene):
    rects = RC._rects(scene.kind, scene.geom, scene.bsphere, FX, FY, CX, CY, W, H)
    tris = np.flatnonzero(scene.kind == P.TRIANGLE)
    starts, items = RC._bin_tiles(rects, tris, W, H, RC.TILE)
    return (scene.geom, tris, RC._tri_setup(scene.geom, tris), rects, starts, items, RC._balanced_tiles(starts),
            RC.TILE, FX, FY, CX, CY)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 400), thin=st.booleans())
def test_tight_spans_equal_the_wide_ones(seed, n, thin):
    """Triangle rows tested only over the rounding-bounded span: the same first hits as the
    former one-pixel-wider span (slivers and near-horizontal edges included)."""
    r = np.random.default_rng(seed)
    V, N, F = _soup(r, n)
    if thin:  # slivers: one vertex almost on the opposite edge
        V[2::3] = V[0::3] + (V[1::3] - V[0::3]) * r.uniform(0, 1, (n, 1)) + r.normal(0, 1e-7, (n, 3))
    scene = P.pack_triangles(V, N, F, np.ones(n), np.zeros(n))
    args = _tile_inputs(scene)
    out = []
    for kernel in (RC._cast_tiles, RC._cast_tiles_wide):
        h = RC.Hits(H, W)
        h.depth[:] = 2.5  # a background in the middle of the soup's depths
        kernel(*args, h.depth, h.prim, h.normal, 0)
        out.append(h)
    assert np.array_equal(out[0].depth, out[1].depth)
    assert np.array_equal(out[0].prim, out[1].prim)
    assert np.array_equal(out[0].normal, out[1].normal)


def test_hit_attributes_and_label_box_equal_numpy():
    r = np.random.default_rng(4)
    h = RC.Hits(H, W)
    h.prim[:] = r.integers(-1, 30, (H, W))
    h.depth[:] = np.where(h.prim >= 0, r.uniform(0.3, 70.0, (H, W)), np.inf)
    labs = r.integers(0, 25, 31).astype(np.uint8)
    albedo = r.uniform(0, 1, 31)
    lab, alb, true_mm = RC.hit_attributes(h, labs, albedo)
    assert np.array_equal(lab, labs[h.prim]) and lab.dtype == np.uint8
    assert np.array_equal(alb, albedo[h.prim])
    ref = np.rint(np.where(np.isfinite(h.depth), np.minimum(h.depth * 1000.0, 65535.0), 0.0)).astype(np.uint16)
    assert np.array_equal(true_mm, ref) and true_mm.dtype == np.uint16
    assert RC.hit_attributes(h, labs, albedo, want_true=False)[2] is None
    for want in (labs[h.prim], np.zeros((H, W), np.uint8), np.full((H, W), OTHER_PERSON, np.uint8)):
        m = (want >= L.PERSON_MIN) & (want <= L.PERSON_MAX) | (want == OTHER_PERSON)
        box = RC.label_box(want, L.PERSON_MIN, L.PERSON_MAX, OTHER_PERSON)
        if not m.any():
            assert box is None
            continue
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        assert box == (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1)


@pytest.mark.parametrize("body,level", [("mesh", "thesis"), ("capsules", "clean")])
def test_cameras_in_parallel_render_the_same_frames(body, level):
    """Two camera workers (each camera's kernels on its own thread) or one: the same output."""
    s = dataclasses.replace(sequence(3, 6, n_frames=2), body=body)
    s.realism = level
    a = list(Workcell(s, camera_workers=1).frames())
    wc = Workcell(s, camera_workers=2)
    assert wc.camera_workers == 2
    b = list(wc.frames())
    for fa, fb in zip(a, b):
        assert fa.t == fb.t and np.array_equal(fa.observed, fb.observed)
        for ca, cb in zip(fa.cameras, fb.cameras):
            for name in ("depth", "color", "labels", "true_depth"):
                assert np.array_equal(getattr(ca, name), getattr(cb, name)), name
            assert ca.depth_time == cb.depth_time and ca.color_time == cb.color_time
