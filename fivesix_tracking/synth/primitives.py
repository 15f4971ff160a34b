"""Scene primitives as flat arrays the numba ray caster can read.

A scene is a list of :class:`Primitive`; :func:`pack` turns it into a :class:`PackedScene`
(structure of arrays) in the workcell frame, and :func:`to_camera` moves a packed scene into
one camera's optical frame (so the caster's rays start at the origin with z = 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SPHERE, CAPSULE, BOX, ELLIPSOID, PLANE = 0, 1, 2, 3, 4
KIND_NAMES = {SPHERE: "sphere", CAPSULE: "capsule", BOX: "box", ELLIPSOID: "ellipsoid", PLANE: "plane"}

# geom layout (16 float64 per primitive):
#   sphere    : c(0:3), r(6)
#   capsule   : a(0:3), b(3:6), r(6)
#   box       : c(0:3), R(3:12) world->local rows, half extents(12:15)
#   ellipsoid : c(0:3), R(3:12) world->local rows, radii(12:15)
#   plane     : point(0:3), normal(3:6)
GEOM_SIZE = 16


@dataclass
class Primitive:
    kind: int
    geom: np.ndarray  # (16,)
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
    geom: np.ndarray  # (n, 16) float64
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
    return bs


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
    g = scene.geom.copy()
    k = scene.kind
    # points: every kind stores a point at 0:3
    g[:, 0:3] = scene.geom[:, 0:3] @ R.T + t
    cap = k == CAPSULE
    g[cap, 3:6] = scene.geom[cap, 3:6] @ R.T + t
    pl = k == PLANE
    g[pl, 3:6] = scene.geom[pl, 3:6] @ R.T
    ori = (k == BOX) | (k == ELLIPSOID)
    if np.any(ori):
        # local = Rl (x_w - c_w) = Rl R^T (x_c - c_c): the new world->local rotation is Rl R^T.
        Rl = scene.geom[ori, 3:12].reshape(-1, 3, 3)
        g[ori, 3:12] = (Rl @ R.T).reshape(-1, 9)
    bs = scene.bsphere.copy()
    bs[:, 0:3] = scene.bsphere[:, 0:3] @ R.T + t
    return PackedScene(k, g, bs, scene.label, scene.material)
