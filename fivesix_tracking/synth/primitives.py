"""Scene primitives as flat arrays the numba ray caster can read.

A scene is a list of :class:`Primitive`; :func:`pack` turns it into a :class:`PackedScene`
(structure of arrays) in the workcell frame, and :func:`to_camera` moves a packed scene into
one camera's optical frame (so the caster's rays start at the origin with z = 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

SPHERE, CAPSULE, BOX, ELLIPSOID, PLANE, TRIANGLE = 0, 1, 2, 3, 4, 5
KIND_NAMES = {SPHERE: "sphere", CAPSULE: "capsule", BOX: "box", ELLIPSOID: "ellipsoid", PLANE: "plane",
              TRIANGLE: "triangle"}

# geom layout (GEOM_SIZE float64 per primitive):
#   sphere    : c(0:3), r(6)
#   capsule   : a(0:3), b(3:6), r(6)
#   box       : c(0:3), R(3:12) world->local rows, half extents(12:15)
#   ellipsoid : c(0:3), R(3:12) world->local rows, radii(12:15)
#   plane     : point(0:3), normal(3:6)
#   triangle  : vertices a(0:3), b(3:6), c(6:9), their unit normals (9:12, 12:15, 15:18)
GEOM_SIZE = 18


@dataclass
class Primitive:
    kind: int
    geom: np.ndarray  # (GEOM_SIZE,)
    label: int
    material: int


def sphere(c, r, label, material) -> Primitive:
    """A sphere of radius ``r`` around ``c``."""
    g = np.zeros(GEOM_SIZE)
    g[0:3] = c
    g[6] = r
    return Primitive(SPHERE, g, label, material)


def capsule(a, b, r, label, material) -> Primitive:
    """A capsule of radius ``r`` from ``a`` to ``b``."""
    g = np.zeros(GEOM_SIZE)
    g[0:3] = a
    g[3:6] = b
    g[6] = r
    return Primitive(CAPSULE, g, label, material)


def _oriented(kind, c, R, ext, label, material) -> Primitive:
    g = np.zeros(GEOM_SIZE)
    g[0:3] = c
    g[3:12] = np.asarray(R, dtype=np.float64).reshape(9)
    g[12:15] = ext
    return Primitive(kind, g, label, material)


def box(c, half, label, material, R=None) -> Primitive:
    """Box with centre ``c`` and half extents ``half``; ``R`` maps world to local (rows = axes)."""
    return _oriented(BOX, c, np.eye(3) if R is None else R, half, label, material)


def ellipsoid(c, radii, label, material, R=None) -> Primitive:
    """An ellipsoid of semi-axes ``radii`` around ``c``, rotated by ``R`` (default: axis-aligned)."""
    return _oriented(ELLIPSOID, c, np.eye(3) if R is None else R, radii, label, material)


def plane(point, normal, label, material) -> Primitive:
    """The infinite plane through ``point`` with ``normal`` (normalised here)."""
    g = np.zeros(GEOM_SIZE)
    g[0:3] = point
    n = np.asarray(normal, dtype=np.float64)
    g[3:6] = n / np.linalg.norm(n)
    return Primitive(PLANE, g, label, material)


@dataclass
class PackedScene:
    kind: np.ndarray  # (n,) int32
    geom: np.ndarray  # (n, GEOM_SIZE) float64
    bsphere: np.ndarray  # (n, 4) float64 bounding sphere centre + radius (inf for planes)
    label: np.ndarray  # (n,) uint8
    material: np.ndarray  # (n,) int32

    def __len__(self) -> int:
        return len(self.kind)

    @staticmethod
    def concat(a: "PackedScene", b: "PackedScene") -> "PackedScene":
        """The primitives of ``a`` followed by those of ``b``."""
        return PackedScene(
            np.concatenate([a.kind, b.kind]),
            np.concatenate([a.geom, b.geom]),
            np.concatenate([a.bsphere, b.bsphere]),
            np.concatenate([a.label, b.label]),
            np.concatenate([a.material, b.material]),
        )


def _bounding_spheres(kind: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(n, 4) centre and radius enclosing each primitive (radius inf for planes)."""
    bs = np.empty((len(kind), 4))
    bs[:, 0:3] = g[:, 0:3]
    bs[:, 3] = np.inf
    sp = kind == SPHERE
    bs[sp, 3] = g[sp, 6]
    cap = kind == CAPSULE
    bs[cap, 0:3] = 0.5 * (g[cap, 0:3] + g[cap, 3:6])
    bs[cap, 3] = 0.5 * np.linalg.norm(g[cap, 3:6] - g[cap, 0:3], axis=1) + g[cap, 6]
    bx = kind == BOX
    bs[bx, 3] = np.linalg.norm(g[bx, 12:15], axis=1)
    el = kind == ELLIPSOID
    bs[el, 3] = np.max(g[el, 12:15], axis=1)
    tri = kind == TRIANGLE
    if np.any(tri):
        bs[tri] = _triangle_spheres(g[tri])
    return bs


def _triangle_spheres(g: np.ndarray) -> np.ndarray:
    """(m, 4) centroid and radius of the triangles in geom rows ``g``."""
    a, b, c = g[:, 0:3], g[:, 3:6], g[:, 6:9]
    out = np.empty((len(g), 4))
    ctr = out[:, 0:3]
    np.add(a, b, out=ctr)
    ctr += c
    ctr *= 1.0 / 3.0
    r2 = np.maximum(np.maximum(_sq(a - ctr), _sq(b - ctr)), _sq(c - ctr))
    np.sqrt(r2, out=out[:, 3])
    return out


def _sq(d: np.ndarray) -> np.ndarray:
    return d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]


def pack_triangles(vertices: np.ndarray, normals: np.ndarray, triangles: np.ndarray, label: np.ndarray,
                   material: np.ndarray) -> PackedScene:
    """A packed scene of triangles, vectorised (no Primitive objects): ``vertices`` and unit
    vertex ``normals`` (n, 3), ``triangles`` (m, 3) vertex indices, per-triangle ``label`` and
    ``material`` (m,). Raises ``ValueError`` on mismatched shapes or out-of-range indices."""
    V = np.asarray(vertices, dtype=np.float64)
    N = np.asarray(normals, dtype=np.float64)
    F = np.asarray(triangles, dtype=np.int64)
    m = len(F)
    if V.shape != N.shape or V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"pack_triangles: vertices {V.shape}, normals {N.shape}, triangles {F.shape}")
    if m and (F.min() < 0 or F.max() >= len(V)):
        raise ValueError(f"pack_triangles: triangle indices outside 0..{len(V) - 1}")
    if np.shape(label) != (m,) or np.shape(material) != (m,):
        raise ValueError(f"pack_triangles: {m} triangles but labels {np.shape(label)}, materials {np.shape(material)}")
    g, bs = _gather_triangles(V, N, F)
    kind = np.full(m, TRIANGLE, dtype=np.int32)
    return PackedScene(kind, g, bs, np.asarray(label, np.uint8), np.asarray(material, np.int32))


@njit(cache=True, nogil=True)
def _move_triangles(src, rows, R, t, dst):
    """Rows ``rows`` of ``dst``: the triangles of ``src`` rotated by R and moved by t (normals
    rotated only)."""
    for q in range(rows.shape[0]):
        i = rows[q]
        for k in range(6):
            o = 3 * k
            x, y, z = src[i, o], src[i, o + 1], src[i, o + 2]
            for a in range(3):
                dst[i, o + a] = R[a, 0] * x + R[a, 1] * y + R[a, 2] * z + (t[a] if k < 3 else 0.0)


@njit(cache=True, nogil=True)
def _gather_triangles(V, N, F):
    """Geom rows (m, GEOM_SIZE) and bounding spheres (m, 4) of triangles ``F`` (one pass)."""
    m = F.shape[0]
    g = np.zeros((m, GEOM_SIZE))
    bs = np.empty((m, 4))
    for i in range(m):
        for k in range(3):
            for a in range(3):
                g[i, 3 * k + a] = V[F[i, k], a]
                g[i, 9 + 3 * k + a] = N[F[i, k], a]
        r2 = 0.0
        for a in range(3):
            bs[i, a] = (g[i, a] + g[i, 3 + a] + g[i, 6 + a]) / 3.0
        for k in range(3):
            d = 0.0
            for a in range(3):
                e = g[i, 3 * k + a] - bs[i, a]
                d += e * e
            r2 = max(r2, d)
        bs[i, 3] = np.sqrt(r2)
    return g, bs


def pack(prims: list[Primitive]) -> PackedScene:
    """The primitives as the arrays the raycaster reads, with their bounding spheres."""
    n = len(prims)
    kind = np.fromiter((p.kind for p in prims), dtype=np.int32, count=n)
    geom = np.array([p.geom for p in prims], dtype=np.float64).reshape(n, GEOM_SIZE)
    label = np.fromiter((p.label for p in prims), dtype=np.uint8, count=n)
    material = np.fromiter((p.material for p in prims), dtype=np.int32, count=n)
    return PackedScene(kind, geom, _bounding_spheres(kind, geom), label, material)


def to_camera(scene: PackedScene, T_cam_world: np.ndarray) -> PackedScene:
    """Express a packed scene in a camera frame. ``T_cam_world`` maps world points to camera."""
    R = T_cam_world[:3, :3]
    t = T_cam_world[:3, 3]
    k = scene.kind
    is_tri = k == TRIANGLE
    tri = np.flatnonzero(is_tri)
    if len(tri) == 0:
        return _to_camera_analytic(scene, R, t)
    # the triangles (the skinned body: nearly all rows) in one numba pass, the few analytic
    # primitives as before on their own rows
    g = np.empty_like(scene.geom)
    bs = np.empty_like(scene.bsphere)
    _move_triangles_bs(scene.geom, scene.bsphere, tri, np.ascontiguousarray(R), np.ascontiguousarray(t), g, bs)
    other = np.flatnonzero(~is_tri)
    if len(other):
        sub = _to_camera_analytic(PackedScene(k[other], scene.geom[other], scene.bsphere[other], scene.label[other],
                                              scene.material[other]), R, t)
        g[other] = sub.geom
        bs[other] = sub.bsphere
    return PackedScene(k, g, bs, scene.label, scene.material)


@njit(cache=True, nogil=True)
def _move_triangles_bs(src, src_bs, rows, R, t, dst, dst_bs):
    """:func:`_move_triangles` into ``dst``, and the rows' bounding spheres into ``dst_bs``."""
    for q in range(rows.shape[0]):
        i = rows[q]
        for k in range(6):  # as _move_triangles
            o = 3 * k
            x, y, z = src[i, o], src[i, o + 1], src[i, o + 2]
            for a in range(3):
                dst[i, o + a] = R[a, 0] * x + R[a, 1] * y + R[a, 2] * z + (t[a] if k < 3 else 0.0)
        x, y, z = src_bs[i, 0], src_bs[i, 1], src_bs[i, 2]
        for a in range(3):
            dst_bs[i, a] = R[a, 0] * x + R[a, 1] * y + R[a, 2] * z + t[a]
        dst_bs[i, 3] = src_bs[i, 3]


def _to_camera_analytic(scene: PackedScene, R: np.ndarray, t: np.ndarray) -> PackedScene:
    """:func:`to_camera` of a scene (any kinds; triangles moved by :func:`_move_triangles`)."""
    g = scene.geom.copy()
    k = scene.kind
    # points: every kind stores a point at 0:3
    g[:, 0:3] = scene.geom[:, 0:3] @ R.T + t
    cap = k == CAPSULE
    g[cap, 3:6] = scene.geom[cap, 3:6] @ R.T + t
    pl = k == PLANE
    g[pl, 3:6] = scene.geom[pl, 3:6] @ R.T
    tri = np.flatnonzero(k == TRIANGLE)
    if len(tri):
        _move_triangles(scene.geom, tri, np.ascontiguousarray(R), np.ascontiguousarray(t), g)
    ori = (k == BOX) | (k == ELLIPSOID)
    if np.any(ori):
        # local = Rl (x_w - c_w) = Rl R^T (x_c - c_c): the new world->local rotation is Rl R^T.
        Rl = scene.geom[ori, 3:12].reshape(-1, 3, 3)
        g[ori, 3:12] = (Rl @ R.T).reshape(-1, 9)
    bs = scene.bsphere.copy()
    bs[:, 0:3] = scene.bsphere[:, 0:3] @ R.T + t
    return PackedScene(k, g, bs, scene.label, scene.material)


def to_camera_reference(scene: PackedScene, T_cam_world: np.ndarray) -> PackedScene:
    """The former :func:`to_camera` (every row through numpy first): the reference it is
    tested against."""
    return _to_camera_analytic(scene, T_cam_world[:3, :3], T_cam_world[:3, 3])
