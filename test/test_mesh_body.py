"""Triangles in the ray caster (against a slow reference and against brute force), linear-blend
skinning, and the skinned body in the workcell."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fivesix_tracking.joints import L_ELBOW, L_WRIST, N_JOINTS, R_ELBOW, R_SHOULDER, R_WRIST
from fivesix_tracking.synth import labels as L
from fivesix_tracking.synth import primitives as P
from fivesix_tracking.synth import skinning as S
from fivesix_tracking.synth.body import Clothing
from fivesix_tracking.synth.mesh_body import MeshBody, load_mesh, shape_of, vertex_normals
from fivesix_tracking.synth.raycast import Hits, cast_triangles_brute, raycast, raycast_into
from fivesix_tracking.synth.subjects import SUBJECTS
from fivesix_tracking.transforms import axis_angle

FX, FY, CX, CY, W, H = 80.0, 80.0, 32.0, 24.0, 64, 48


def _rays():
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    return np.stack([(u - CX) / FX, (v - CY) / FY, np.ones_like(u)], axis=-1)


def ref_triangle(a, b, c, d):
    """Slow reference: intersect the ray with the triangle's plane, then inside-test the hit
    point with barycentric coordinates from areas (not the caster's edge-plane form)."""
    n = np.cross(b - a, c - a)
    den = d @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (a @ n) / den
    p = t[..., None] * d
    area = n @ n
    wa = np.cross(c - b, p - b) @ n / area
    wb = np.cross(a - c, p - c) @ n / area
    wc = 1.0 - wa - wb
    inside = (wa >= 0) & (wb >= 0) & (wc >= 0) & (t > 0.05) & np.isfinite(t)
    return np.where(inside, t, np.inf), np.minimum(np.minimum(wa, wb), wc)


def random_soup(r, n):
    c = np.column_stack([r.uniform(-0.6, 0.6, n), r.uniform(-0.4, 0.4, n), r.uniform(0.8, 3.0, n)])
    V = (c[:, None, :] + r.normal(0, r.uniform(0.02, 0.5), (n, 3, 3))).reshape(-1, 3)
    N = r.normal(size=V.shape)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    F = np.arange(3 * n).reshape(n, 3)
    return V, N, F


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_ray_triangle_matches_the_slow_reference(seed):
    r = np.random.default_rng(seed)
    V, N, F = random_soup(r, 1)
    hits = raycast(P.pack_triangles(V, N, F, np.ones(1), np.zeros(1)), FX, FY, CX, CY, W, H)
    ref, margin = ref_triangle(V[0], V[1], V[2], _rays())
    clear = np.abs(margin) > 1e-7  # not on an edge, where either answer is right
    assert np.array_equal(np.isfinite(ref)[clear], np.isfinite(hits.depth)[clear])
    both = np.isfinite(ref) & np.isfinite(hits.depth)
    np.testing.assert_allclose(hits.depth[both], ref[both], rtol=1e-8)
    # the normal is a unit vector facing the camera
    n = hits.normal[both].astype(float)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    assert (np.einsum("ij,ij->i", n, _rays()[both]) <= 1e-6).all()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 300), crossing=st.booleans())
def test_tile_grid_equals_brute_force(seed, n, crossing):
    """The per-frame tile grid gives exactly the first hits of testing every triangle on every
    ray, the triangles mixed with analytic primitives, some crossing the near plane."""
    r = np.random.default_rng(seed)
    V, N, F = random_soup(r, n)
    if crossing:
        V[: 3 * max(1, n // 10), 2] -= r.uniform(0.0, 1.5, 3 * max(1, n // 10))
    tris = P.pack_triangles(V, N, F, np.ones(n), np.zeros(n))
    other = P.pack([P.sphere((0.1, 0.0, 1.5), 0.2, 2, 1), P.plane((0, 0, 3.5), (0, 0.2, -1), 1, 1)])
    scene = P.PackedScene.concat(other, tris)
    grid = raycast(scene, FX, FY, CX, CY, W, H)
    brute = raycast(other, FX, FY, CX, CY, W, H)
    shifted = P.PackedScene(scene.kind, scene.geom, scene.bsphere, scene.label, scene.material)
    cast_triangles_brute(brute, shifted, FX, FY, CX, CY)
    assert np.array_equal(grid.depth, brute.depth)
    assert np.array_equal(grid.prim, brute.prim)
    assert np.array_equal(grid.normal, brute.normal)


def test_pack_triangles_rejects_bad_input():
    V, N, F = random_soup(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="indices"):
        P.pack_triangles(V, N, F + 100, np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match="labels"):
        P.pack_triangles(V, N, F, np.ones(3), np.ones(2))
    with pytest.raises(ValueError):
        P.pack_triangles(V[:, :2], N, F, np.ones(2), np.ones(2))


def test_to_camera_moves_triangles_with_the_scene():
    r = np.random.default_rng(5)
    V, N, F = random_soup(r, 40)
    scene = P.pack_triangles(V, N, F, np.ones(40), np.zeros(40))
    T = np.eye(4)
    T[:3, :3] = axis_angle([0.2, 1, 0.1], 0.3)
    T[:3, 3] = [0.1, -0.2, 0.3]
    back = P.to_camera(P.to_camera(scene, np.linalg.inv(T)), T)
    a = raycast(scene, FX, FY, CX, CY, W, H)
    b = raycast(back, FX, FY, CX, CY, W, H)
    np.testing.assert_allclose(a.depth, b.depth, rtol=1e-9)
    assert np.array_equal(a.prim, b.prim)


# ----------------------------------------------------------------------------- skinning
def _rest_body(subject=1, gown=False):
    cl = Clothing(gown=gown, long_sleeves=True, looseness=1.0)
    return MeshBody(SUBJECTS[subject], cl)


def test_rest_pose_reproduces_the_mesh():
    mb = _rest_body()
    frames = S.bone_frames(mb.rest_joints, mb.hip_drop)
    mats = S.skin_matrices(frames, mb.rest_frames)
    np.testing.assert_allclose(S.skin(mb.dressed, mb.W, mats), mb.dressed, atol=1e-12)
    V, _ = mb.posed(mb.rest_joints, 0.0)
    np.testing.assert_allclose(V, mb.dressed, atol=1e-12)


def test_rigid_motion_of_all_joints_moves_the_body_rigidly():
    """Turn and move the whole person (about the vertical: the pelvis stays upright)."""
    mb = _rest_body()
    R = axis_angle([0, 0, 1], 0.7)
    t = np.array([0.3, -0.2, 0.0])
    j = mb.rest_joints @ R.T + t
    V, N = mb.posed(j, 0.0)
    np.testing.assert_allclose(V, mb.dressed @ R.T + t, atol=1e-9)
    np.testing.assert_allclose(N, mb.dressed_normals @ R.T, atol=1e-9)


def test_a_bones_own_vertices_move_rigidly_with_it():
    """Bend the right elbow: the vertices skinned to the forearm alone turn about the elbow with
    it, those of the upper arm and torso alone stay."""
    mb = _rest_body()
    j = mb.rest_joints.copy()
    u = j[R_ELBOW] - j[R_SHOULDER]
    f = j[R_WRIST] - j[R_ELBOW]
    R = axis_angle(np.cross(u, f), 0.6)  # in the bend plane: the roll of the forearm is kept
    j[R_WRIST] = j[R_ELBOW] + R @ f
    V = S.skin(mb.dressed, mb.W, S.skin_matrices(S.bone_frames(j, mb.hip_drop), mb.rest_frames))
    moved = mb.W[:, S.R_FORE] + mb.W[:, S.R_HAND]  # the hand rides the forearm off the table
    fore = moved > 1.0 - 1e-12
    still = moved == 0.0
    assert fore.sum() > 100 and still.sum() > 2000
    np.testing.assert_allclose(V[fore], (mb.dressed[fore] - j[R_ELBOW]) @ R.T + j[R_ELBOW], atol=1e-9)
    np.testing.assert_allclose(V[still], mb.dressed[still], atol=1e-12)
    assert np.abs(V[~fore & ~still] - mb.dressed[~fore & ~still]).max() > 1e-3  # the blend at the elbow


def test_skin_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="do not match"):
        S.skin(np.zeros((4, 3)), np.ones((4, 2)), np.zeros((3, 3, 4)))


# ----------------------------------------------------------------------------- the body
def test_shipped_mesh_is_small_and_its_weights_sum_to_one():
    d = load_mesh()
    assert 2000 < len(d.vertices) < 6000 and 4000 < len(d.triangles) < 12000
    np.testing.assert_allclose(d.weights.sum(axis=1), 1.0, atol=5e-3)
    n = vertex_normals(d.vertices, d.triangles)
    # outward: on the torso the normals point away from the body's vertical axis
    torso = d.region == 1
    c = d.vertices[torso] - np.array([0.0, 0.0, 0.0])
    assert np.mean(np.sum(n[torso, :2] * c[:, :2], axis=1) > 0) > 0.95


@pytest.mark.parametrize("sid", sorted(SUBJECTS))
def test_fitted_body_has_the_subjects_proportions(sid):
    s = SUBJECTS[sid]
    mb = _rest_body(sid)
    V = mb.rest
    assert abs(V[:, 2].max() - s.height) < 0.06 * s.height
    assert V[:, 2].min() > -0.02
    # the arms' vertices lie around their bones at about the subject's radius
    for lab, (a, b), r in ((L.R_UPPER_ARM, (3, 4), s.upper_arm_radius), (L.L_FOREARM, (7, 8), s.forearm_radius)):
        m = mb._labels() == lab
        p0, p1 = mb.rest_joints[a], mb.rest_joints[b]
        ax = (p1 - p0) / np.linalg.norm(p1 - p0)
        x = (V[m] - p0) @ ax / np.linalg.norm(p1 - p0)
        mid = (x > 0.3) & (x < 0.7)
        d = np.linalg.norm(V[m][mid] - p0 - np.outer((V[m][mid] - p0) @ ax, ax), axis=1)
        assert 0.7 * r < np.median(d) < 1.3 * r


def test_shapes_differ_by_sex_and_weight():
    assert shape_of(SUBJECTS[2]).sex < 0.5 < shape_of(SUBJECTS[1]).sex
    assert shape_of(SUBJECTS[4]).weight > 0.5 > shape_of(SUBJECTS[5]).weight


def test_labels_and_materials_of_the_gown():
    from fivesix_tracking.synth.materials import INDEX

    mb = MeshBody(SUBJECTS[1], Clothing.surgical(np.random.default_rng(0)))
    labs = set(np.unique(mb.tri_label))
    assert {L.TORSO, L.HEAD, *L.ARM_LABELS} <= labs
    hand = mb.tri_label == L.R_HAND
    assert np.mean(mb.tri_mat[hand] == INDEX["glove"]) > 0.95
    assert np.mean(mb.tri_mat[mb.tri_label == L.R_UPPER_ARM] == INDEX["gown"]) > 0.95
    assert (mb.tri_mat == INDEX["hair"]).sum() > 50
    # the sleeve hangs below a level arm
    j = mb.rest_joints.copy()
    for sh, el, wr, side in ((3, 4, 5, -1.0), (6, 7, 8, 1.0)):
        j[el] = j[sh] + np.array([0.0, side * SUBJECTS[1].upper_arm, 0.0])
        j[wr] = j[el] + np.array([SUBJECTS[1].forearm, 0.0, 0.0])
    hung, _ = mb.posed(j, 0.0)
    frames = S.bone_frames(j, mb.hip_drop)
    plain = S.skin(mb.dressed, mb.W, S.skin_matrices(frames, mb.rest_frames))
    drop = plain[:, 2] - hung[:, 2]
    m = mb.sleeve & (mb.region == 8)
    assert drop[m].max() > 0.02 and drop[~mb.sleeve].max() < 1e-9


def test_workcell_renders_the_mesh_body():
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.workcell import Workcell

    seq = dataclasses.replace(sequence(1, 1, n_frames=1), body="mesh")
    f = next(Workcell(seq).frames())
    assert f.observed.all()
    for cam in f.cameras:
        counts = np.bincount(cam.labels.ravel(), minlength=18)
        assert counts[L.TORSO] > 1000 and counts[L.HEAD] > 200
    with pytest.raises(ValueError, match="body must be one of"):
        Workcell(dataclasses.replace(seq, body="statue"))


def test_hits_on_the_mesh_are_the_bodys_labels():
    """Every person pixel of a rendered mesh body carries the label of the triangle hit."""
    mb = MeshBody(SUBJECTS[2], Clothing.surgical(np.random.default_rng(1)))
    j = mb.rest_joints.copy()
    scene = mb.packed(j, 0.3)
    T = np.eye(4)  # camera 3 m in front of the person, looking back at it (optical z = -X)
    T[:3, :3] = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    T[:3, 3] = T[:3, :3] @ -np.array([3.0, 0.0, 1.2])
    cam = P.to_camera(scene, T)
    hits = raycast_into(Hits(424, 512), cam, 365.0, 365.0, 256.0, 212.0)
    hit = hits.prim >= 0
    assert hit.sum() > 5000
    labs = scene.label[hits.prim[hit]]
    assert set(np.unique(labs)) >= {L.TORSO, L.HEAD, L.R_HAND, L.L_HAND}
    assert N_JOINTS == 9 and L_ELBOW == 7 and L_WRIST == 8


def test_body_switch_on_the_command_line(tmp_path, capsys):
    from fivesix_tracking.cli import build_parser, main

    p = build_parser()
    assert p.parse_args(["synth", "--subject", "1", "--action", "1", "--body", "mesh", "--out", "x"]).body == "mesh"
    assert p.parse_args(["eval", "--dataset", "5six", "--body", "capsules"]).body == "capsules"
    with pytest.raises(SystemExit):
        p.parse_args(["synth", "--subject", "1", "--action", "1", "--body", "statue", "--out", "x"])
    assert "invalid choice" in capsys.readouterr().err
    out = tmp_path / "s"
    assert main(["synth", "--subject", "2", "--action", "6", "--frames", "1", "--no-points", "--body", "mesh",
                 "--out", str(out)]) == 0
    assert (out / "groundtruth.csv").exists()
