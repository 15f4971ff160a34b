"""Numba ray caster: first hit of each pixel's ray against a packed scene, in camera frame.

Rays start at the optical centre with direction (x, y, 1), so the hit parameter t is the
depth z directly. Each primitive is only tested inside the pixel rectangle its bounding
sphere projects to, which is what makes a person-sized object cheap to add to a cached
static background (see :func:`raycast_into`).

Triangles (the skinned body, ``synth.mesh_body``) go through a per-frame uniform grid in image
space instead: each triangle is binned into the 16x16-pixel tiles its projected bounding box
touches, and each tile (one thread, so no two threads write a pixel) tests only its own
triangles, only inside their boxes. The result is the same first hit as testing every
triangle against every ray (``test_raycast.py`` checks it against that brute force).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .primitives import BOX, CAPSULE, ELLIPSOID, PLANE, SPHERE, TRIANGLE, PackedScene

NEAR = 0.05
INF = np.inf
TILE = 16  # pixels per side of a grid tile for triangles
#: relative rounding bound of an edge weight (its three terms' magnitudes; double precision
#: gives about 3e-16) and the extra pixels of a triangle row's span (:func:`_cast_tiles`)
SPAN_EPS = 1e-14
SPAN_PX = 1e-3


@njit(cache=True, inline="always")
def _sphere_t(dx, dy, dz, cx, cy, cz, r):
    a = dx * dx + dy * dy + dz * dz
    b = dx * cx + dy * cy + dz * cz
    c = cx * cx + cy * cy + cz * cz - r * r
    disc = b * b - a * c
    if disc < 0.0:
        return INF
    s = math.sqrt(disc)
    t = (b - s) / a
    if t > NEAR:
        return t
    t = (b + s) / a
    if t > NEAR:
        return t
    return INF


@njit(cache=True, nogil=True)
def _hit(kind, g, dx, dy, dz, out_n):
    """Ray parameter of the first hit (INF if none); writes the unit normal into out_n."""
    if kind == SPHERE:
        t = _sphere_t(dx, dy, dz, g[0], g[1], g[2], g[6])
        if t < INF:
            out_n[0] = (t * dx - g[0]) / g[6]
            out_n[1] = (t * dy - g[1]) / g[6]
            out_n[2] = (t * dz - g[2]) / g[6]
        return t
    if kind == CAPSULE:
        # Closest approach of the ray to the segment, then the sphere at that segment point,
        # refined: intersect the infinite cylinder, clamp to the segment, else the end caps.
        ax, ay, az = g[0], g[1], g[2]
        bax, bay, baz = g[3] - ax, g[4] - ay, g[5] - az
        r = g[6]
        oax, oay, oaz = -ax, -ay, -az
        baba = bax * bax + bay * bay + baz * baz
        bard = bax * dx + bay * dy + baz * dz
        baoa = bax * oax + bay * oay + baz * oaz
        rdoa = dx * oax + dy * oay + dz * oaz
        oaoa = oax * oax + oay * oay + oaz * oaz
        dd = dx * dx + dy * dy + dz * dz
        qa = baba * dd - bard * bard
        qb = baba * rdoa - baoa * bard
        qc = baba * oaoa - baoa * baoa - r * r * baba
        best = INF
        if qa > 1e-12:
            h = qb * qb - qa * qc
            if h >= 0.0:
                t = (-qb - math.sqrt(h)) / qa
                y = baoa + t * bard
                if t > NEAR and y > 0.0 and y < baba:
                    best = t
                    s = y / baba
                    px = t * dx - (ax + s * bax)
                    py = t * dy - (ay + s * bay)
                    pz = t * dz - (az + s * baz)
                    out_n[0] = px / r
                    out_n[1] = py / r
                    out_n[2] = pz / r
        if best == INF:
            ta = _sphere_t(dx, dy, dz, ax, ay, az, r)
            tb = _sphere_t(dx, dy, dz, g[3], g[4], g[5], r)
            if ta < tb:
                best = ta
                out_n[0] = (ta * dx - ax) / r
                out_n[1] = (ta * dy - ay) / r
                out_n[2] = (ta * dz - az) / r
            elif tb < INF:
                best = tb
                out_n[0] = (tb * dx - g[3]) / r
                out_n[1] = (tb * dy - g[4]) / r
                out_n[2] = (tb * dz - g[5]) / r
        return best
    if kind == BOX or kind == ELLIPSOID:
        # local frame: o' = R(0 - c), d' = R d
        ox = -(g[3] * g[0] + g[4] * g[1] + g[5] * g[2])
        oy = -(g[6] * g[0] + g[7] * g[1] + g[8] * g[2])
        oz = -(g[9] * g[0] + g[10] * g[1] + g[11] * g[2])
        lx = g[3] * dx + g[4] * dy + g[5] * dz
        ly = g[6] * dx + g[7] * dy + g[8] * dz
        lz = g[9] * dx + g[10] * dy + g[11] * dz
        ex, ey, ez = g[12], g[13], g[14]
        if kind == ELLIPSOID:
            # scale to the unit sphere; t is unchanged by the scaling
            t = _sphere_t(lx / ex, ly / ey, lz / ez, -ox / ex, -oy / ey, -oz / ez, 1.0)
            if t < INF:
                nx = (ox + t * lx) / (ex * ex)
                ny = (oy + t * ly) / (ey * ey)
                nz = (oz + t * lz) / (ez * ez)
                # back to camera frame: n = R^T n'
                wx = g[3] * nx + g[6] * ny + g[9] * nz
                wy = g[4] * nx + g[7] * ny + g[10] * nz
                wz = g[5] * nx + g[8] * ny + g[11] * nz
                nn = math.sqrt(wx * wx + wy * wy + wz * wz)
                out_n[0] = wx / nn
                out_n[1] = wy / nn
                out_n[2] = wz / nn
            return t
        # slabs
        tmin = -INF
        tmax = INF
        axis = -1
        sign = 1.0
        for k in range(3):
            if k == 0:
                o, d, e = ox, lx, ex
            elif k == 1:
                o, d, e = oy, ly, ey
            else:
                o, d, e = oz, lz, ez
            if abs(d) < 1e-15:
                if o < -e or o > e:
                    return INF
            else:
                t1 = (-e - o) / d
                t2 = (e - o) / d
                s = -1.0
                if t1 > t2:
                    t1, t2 = t2, t1
                    s = 1.0
                if t1 > tmin:
                    tmin = t1
                    axis = k
                    sign = s
                if t2 < tmax:
                    tmax = t2
        if tmin > tmax or tmax < NEAR:
            return INF
        t = tmin
        if t < NEAR:
            # inside the box: the exit face is what a camera inside would see (room walls)
            t = tmax
            return INF if t < NEAR else _box_exit_normal(g, ox, oy, oz, lx, ly, lz, t, out_n)
        out_n[0] = sign * g[3 + 3 * axis]
        out_n[1] = sign * g[4 + 3 * axis]
        out_n[2] = sign * g[5 + 3 * axis]
        return t
    if kind == PLANE:
        nx, ny, nz = g[3], g[4], g[5]
        den = nx * dx + ny * dy + nz * dz
        if abs(den) < 1e-15:
            return INF
        t = (nx * g[0] + ny * g[1] + nz * g[2]) / den
        if t <= NEAR:
            return INF
        s = -1.0 if den > 0 else 1.0
        out_n[0] = s * nx
        out_n[1] = s * ny
        out_n[2] = s * nz
        return t
    return INF


@njit(cache=True, nogil=True)
def _box_exit_normal(g, ox, oy, oz, lx, ly, lz, t, out_n):
    px = (ox + t * lx) / g[12]
    py = (oy + t * ly) / g[13]
    pz = (oz + t * lz) / g[14]
    ax = abs(px)
    ay = abs(py)
    az = abs(pz)
    if ax >= ay and ax >= az:
        k, s = 0, -1.0 if px > 0 else 1.0
    elif ay >= az:
        k, s = 1, -1.0 if py > 0 else 1.0
    else:
        k, s = 2, -1.0 if pz > 0 else 1.0
    out_n[0] = s * g[3 + 3 * k]
    out_n[1] = s * g[4 + 3 * k]
    out_n[2] = s * g[5 + 3 * k]
    return t


@njit(cache=True, nogil=True)
def _sphere_rect(x, y, z, r, fx, fy, cx, cy, W, H, out):
    """Union ``out`` (u0, u1, v0, v1) with the conservative pixel rectangle of a sphere."""
    if not np.isfinite(r) or z - r <= NEAR:
        if z + r > NEAR:  # straddles the camera plane: the whole image
            out[0] = 0
            out[1] = W
            out[2] = 0
            out[3] = H
        return
    zn = z - r
    zf = z + r
    umin = min((x - r) / zn, (x - r) / zf) * fx + cx
    umax = max((x + r) / zn, (x + r) / zf) * fx + cx
    vmin = min((y - r) / zn, (y - r) / zf) * fy + cy
    vmax = max((y + r) / zn, (y + r) / zf) * fy + cy
    out[0] = min(out[0], max(0, min(W, int(math.floor(umin)))))
    out[1] = max(out[1], max(0, min(W, int(math.ceil(umax)) + 1)))
    out[2] = min(out[2], max(0, min(H, int(math.floor(vmin)))))
    out[3] = max(out[3], max(0, min(H, int(math.ceil(vmax)) + 1)))


@njit(cache=True, nogil=True)
def _rects(kind, geom, bsphere, fx, fy, cx, cy, W, H):
    """Conservative pixel rectangle [u0, u1) x [v0, v1) of each primitive (empty: u0 >= u1).

    A capsule's image is the convex hull of its two end spheres' images, so the union of their
    rectangles bounds it much more tightly than its bounding sphere does.
    """
    n = bsphere.shape[0]
    out = np.zeros((n, 4), dtype=np.int64)
    for i in range(n):
        out[i, 0] = W
        out[i, 1] = 0
        out[i, 2] = H
        out[i, 3] = 0
        if kind[i] == CAPSULE:
            g = geom[i]
            _sphere_rect(g[0], g[1], g[2], g[6], fx, fy, cx, cy, W, H, out[i])
            _sphere_rect(g[3], g[4], g[5], g[6], fx, fy, cx, cy, W, H, out[i])
        elif kind[i] == TRIANGLE:
            _triangle_rect(geom[i], fx, fy, cx, cy, W, H, out[i])
        else:
            b = bsphere[i]
            _sphere_rect(b[0], b[1], b[2], b[3], fx, fy, cx, cy, W, H, out[i])
    return out


@njit(cache=True, nogil=True, parallel=True)
def _cast(kind, geom, rects, ids, fx, fy, cx, cy, depth, prim, normal, offset):
    """First hits of the analytic primitives ``ids`` (rows of ``kind``/``geom``/``rects``)."""
    H = depth.shape[0]
    n = ids.shape[0]
    for v in prange(H):
        nbuf = np.empty(3)
        dy = (v - cy) / fy
        for q in range(n):
            i = ids[q]
            if v < rects[i, 2] or v >= rects[i, 3]:
                continue
            g = geom[i]
            k = kind[i]
            for u in range(rects[i, 0], rects[i, 1]):  # empty when u0 >= u1
                dx = (u - cx) / fx
                t = _hit(k, g, dx, dy, 1.0, nbuf)
                if t < depth[v, u]:
                    depth[v, u] = t
                    prim[v, u] = i + offset
                    normal[v, u, 0] = nbuf[0]
                    normal[v, u, 1] = nbuf[1]
                    normal[v, u, 2] = nbuf[2]


@njit(cache=True, nogil=True)
def _triangle_rect(g, fx, fy, cx, cy, W, H, out):
    """Pixel rectangle [u0, u1) x [v0, v1) of a triangle's projection (one pixel of margin);
    the whole image when it crosses the near plane, empty when it lies behind it."""
    zmin = min(g[2], min(g[5], g[8]))
    if zmin <= NEAR:
        if max(g[2], max(g[5], g[8])) > NEAR:
            out[0] = 0
            out[1] = W
            out[2] = 0
            out[3] = H
        return
    umin = INF
    umax = -INF
    vmin = INF
    vmax = -INF
    for k in range(3):
        u = g[3 * k] / g[3 * k + 2] * fx + cx
        v = g[3 * k + 1] / g[3 * k + 2] * fy + cy
        umin = min(umin, u)
        umax = max(umax, u)
        vmin = min(vmin, v)
        vmax = max(vmax, v)
    out[0] = max(0, min(W, int(math.floor(umin))))
    out[1] = max(0, min(W, int(math.ceil(umax)) + 1))
    out[2] = max(0, min(H, int(math.floor(vmin))))
    out[3] = max(0, min(H, int(math.ceil(vmax)) + 1))


@njit(cache=True, nogil=True)
def _tri_setup(geom, ids):
    """Per triangle ``ids[q]``: the edge planes through the optical centre (b x c, c x a, a x b)
    and det[a, b, c]. For a ray d from the origin the barycentric weights are proportional to
    (d.(b x c), d.(c x a), d.(a x b)), their sum is d.n, and the hit is at t = det / (d.n)."""
    out = np.empty((ids.shape[0], 10))
    for q in range(ids.shape[0]):
        g = geom[ids[q]]
        ax, ay, az, bx, by, bz, cx, cy, cz = g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8]
        out[q, 0] = by * cz - bz * cy
        out[q, 1] = bz * cx - bx * cz
        out[q, 2] = bx * cy - by * cx
        out[q, 3] = cy * az - cz * ay
        out[q, 4] = cz * ax - cx * az
        out[q, 5] = cx * ay - cy * ax
        out[q, 6] = ay * bz - az * by
        out[q, 7] = az * bx - ax * bz
        out[q, 8] = ax * by - ay * bx
        out[q, 9] = ax * out[q, 0] + ay * out[q, 1] + az * out[q, 2]
    return out


@njit(cache=True, inline="always")
def _tri_t(s, dx, dy):
    """Hit parameter of the ray (dx, dy, 1) on a set-up triangle ``s`` (INF if none), and its
    barycentric weights of b and c."""
    wa = s[0] * dx + s[1] * dy + s[2]
    wb = s[3] * dx + s[4] * dy + s[5]
    wc = s[6] * dx + s[7] * dy + s[8]
    if not ((wa >= 0.0 and wb >= 0.0 and wc >= 0.0) or (wa <= 0.0 and wb <= 0.0 and wc <= 0.0)):
        return INF, 0.0, 0.0
    den = wa + wb + wc
    if den == 0.0:
        return INF, 0.0, 0.0
    t = s[9] / den
    if t <= NEAR:
        return INF, 0.0, 0.0
    return t, wb / den, wc / den


@njit(cache=True, inline="always")
def _tri_normal(g, bu, bv, dx, dy, normal, v, u):
    """Write the barycentric blend of the vertex normals, turned to face the ray, at (v, u)."""
    bw = 1.0 - bu - bv
    nx = bw * g[9] + bu * g[12] + bv * g[15]
    ny = bw * g[10] + bu * g[13] + bv * g[16]
    nz = bw * g[11] + bu * g[14] + bv * g[17]
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn < 1e-12:  # degenerate normals: the face normal
        e1x, e1y, e1z = g[3] - g[0], g[4] - g[1], g[5] - g[2]
        e2x, e2y, e2z = g[6] - g[0], g[7] - g[1], g[8] - g[2]
        nx = e1y * e2z - e1z * e2y
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        nn = max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-300)
    if nx * dx + ny * dy + nz > 0.0:
        nn = -nn
    normal[v, u, 0] = nx / nn
    normal[v, u, 1] = ny / nn
    normal[v, u, 2] = nz / nn


@njit(cache=True, nogil=True)
def _bin_tiles(rects, ids, W, H, tile):
    """CSR lists of the triangles per image tile: (starts (n_tiles + 1,), items), items being
    positions q in ``ids`` (ascending within a tile, as the brute force visits them)."""
    ntx = (W + tile - 1) // tile
    nty = (H + tile - 1) // tile
    counts = np.zeros(ntx * nty + 1, dtype=np.int64)
    for q in range(ids.shape[0]):
        r = rects[ids[q]]
        if r[0] >= r[1] or r[2] >= r[3]:
            continue
        for ty in range(r[2] // tile, (r[3] - 1) // tile + 1):
            for tx in range(r[0] // tile, (r[1] - 1) // tile + 1):
                counts[ty * ntx + tx + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    items = np.empty(starts[-1], dtype=np.int64)
    for q in range(ids.shape[0]):
        r = rects[ids[q]]
        if r[0] >= r[1] or r[2] >= r[3]:
            continue
        for ty in range(r[2] // tile, (r[3] - 1) // tile + 1):
            for tx in range(r[0] // tile, (r[1] - 1) // tile + 1):
                k = ty * ntx + tx
                items[fill[k]] = q
                fill[k] += 1
    return starts, items


@njit(cache=True, nogil=True, parallel=True)
def _cast_tiles(geom, ids, setup, rects, starts, items, tiles, tile, fx, fy, cx, cy, depth, prim, normal, offset):
    """First hits of the binned triangles, one tile of ``tiles`` per thread.

    Each row of a triangle is tested only over its span: the pixels where all three edge
    weights can have det's sign. The span is bounded twice: one pixel wider than the span's
    floating-point ends (:func:`_cast_tiles_wide`, the former kernel), and no wider than where
    a weight's rounding error (at most ``SPAN_EPS`` times the sum of its terms' magnitudes)
    could still flip its sign, plus ``SPAN_PX`` pixels; the pixels between the two fail the full
    test, so the first hits are the same and fewer pixels are tested."""
    H, W = depth.shape
    ntx = (W + tile - 1) // tile
    dxm = max(cx, W - cx) / fx + 1.0  # bound of |dx| over the image
    for j in prange(tiles.shape[0]):
        k = tiles[j]
        tu0 = (k % ntx) * tile
        tv0 = (k // ntx) * tile
        tu1 = min(W, tu0 + tile)
        tv1 = min(H, tv0 + tile)
        for p in range(starts[k], starts[k + 1]):
            q = items[p]
            i = ids[q]
            s = setup[q]
            sgn = 1.0 if s[9] >= 0.0 else -1.0  # in front of the camera the weights share det's sign
            for v in range(max(tv0, rects[i, 2]), min(tv1, rects[i, 3])):
                dy = (v - cy) / fy
                # the row's span where all three weights can have that sign (each is linear in
                # dx): [lo, hi] as computed, [los, his] with the rounding bound around it
                lo = -INF
                hi = INF
                los = -INF
                his = INF
                for e in range(3):
                    a = sgn * s[3 * e]
                    b = sgn * (s[3 * e + 1] * dy + s[3 * e + 2])
                    err = SPAN_EPS * (abs(s[3 * e]) * dxm + abs(s[3 * e + 1] * dy) + abs(s[3 * e + 2]))
                    if a > 0.0:
                        x = -b / a
                        lo = max(lo, x)
                        los = max(los, x - SPAN_EPS * abs(x) - err / a)
                    elif a < 0.0:
                        x = -b / a
                        hi = min(hi, x)
                        his = min(his, x + SPAN_EPS * abs(x) - err / a)
                    elif b < 0.0:
                        hi = -INF
                        his = -INF
                if lo > hi:
                    continue
                u0 = max(tu0, rects[i, 0])
                u1 = min(tu1, rects[i, 1])
                if lo > -INF:
                    u0 = max(u0, int(math.floor(lo * fx + cx)) - 1)
                if hi < INF:
                    u1 = min(u1, int(math.ceil(hi * fx + cx)) + 2)
                if los > -INF:
                    u0 = max(u0, int(math.ceil(los * fx + cx - SPAN_PX)))
                if his < INF:
                    u1 = min(u1, int(math.floor(his * fx + cx + SPAN_PX)) + 1)
                for u in range(u0, u1):
                    dx = (u - cx) / fx
                    t, bu, bv = _tri_t(s, dx, dy)
                    if t < depth[v, u]:
                        depth[v, u] = t
                        prim[v, u] = i + offset
                        _tri_normal(geom[i], bu, bv, dx, dy, normal, v, u)


@njit(cache=True, nogil=True, parallel=True)
def _cast_tiles_wide(geom, ids, setup, rects, starts, items, tiles, tile, fx, fy, cx, cy, depth, prim, normal,
                     offset):
    """The former :func:`_cast_tiles`: each row's span one pixel wider than its computed ends
    (tests only: the tight spans are tested against it)."""
    H, W = depth.shape
    ntx = (W + tile - 1) // tile
    for j in prange(tiles.shape[0]):
        k = tiles[j]
        tu0 = (k % ntx) * tile
        tv0 = (k // ntx) * tile
        tu1 = min(W, tu0 + tile)
        tv1 = min(H, tv0 + tile)
        for p in range(starts[k], starts[k + 1]):
            q = items[p]
            i = ids[q]
            s = setup[q]
            sgn = 1.0 if s[9] >= 0.0 else -1.0
            for v in range(max(tv0, rects[i, 2]), min(tv1, rects[i, 3])):
                dy = (v - cy) / fy
                lo = -INF
                hi = INF
                for e in range(3):
                    a = sgn * s[3 * e]
                    b = sgn * (s[3 * e + 1] * dy + s[3 * e + 2])
                    if a > 0.0:
                        lo = max(lo, -b / a)
                    elif a < 0.0:
                        hi = min(hi, -b / a)
                    elif b < 0.0:
                        hi = -INF
                if lo > hi:
                    continue
                u0 = max(tu0, rects[i, 0])
                u1 = min(tu1, rects[i, 1])
                if lo > -INF:
                    u0 = max(u0, int(math.floor(lo * fx + cx)) - 1)
                if hi < INF:
                    u1 = min(u1, int(math.ceil(hi * fx + cx)) + 2)
                for u in range(u0, u1):
                    dx = (u - cx) / fx
                    t, bu, bv = _tri_t(s, dx, dy)
                    if t < depth[v, u]:
                        depth[v, u] = t
                        prim[v, u] = i + offset
                        _tri_normal(geom[i], bu, bv, dx, dy, normal, v, u)


@njit(cache=True, nogil=True)
def _cast_brute(geom, ids, fx, fy, cx, cy, depth, prim, normal, offset):
    """Reference for the tile grid: every triangle ``ids`` against every pixel (tests only)."""
    H, W = depth.shape
    setup = _tri_setup(geom, ids)
    for v in range(H):
        dy = (v - cy) / fy
        for u in range(W):
            dx = (u - cx) / fx
            for q in range(ids.shape[0]):
                t, bu, bv = _tri_t(setup[q], dx, dy)
                if t < depth[v, u]:
                    depth[v, u] = t
                    prim[v, u] = ids[q] + offset
                    _tri_normal(geom[ids[q]], bu, bv, dx, dy, normal, v, u)


def cast_triangles_brute(hits: "Hits", scene_cam: PackedScene, fx: float, fy: float, cx: float, cy: float,
                         offset: int = 0) -> "Hits":
    """Every triangle of ``scene_cam`` against every pixel of ``hits`` (slow; the reference the
    tile grid of :func:`raycast_into` is tested against)."""
    tris = np.flatnonzero(scene_cam.kind == TRIANGLE)
    _cast_brute(scene_cam.geom, tris, fx, fy, cx, cy, hits.depth, hits.prim, hits.normal, offset)
    return hits


class Hits:
    """First-hit buffers of one view: depth z (m, inf = nothing), primitive index, normal."""

    def __init__(self, height: int, width: int):
        self.depth = np.full((height, width), np.inf)
        self.prim = np.full((height, width), -1, dtype=np.int32)
        self.normal = np.zeros((height, width, 3), dtype=np.float32)

    def copy(self) -> "Hits":
        """A deep copy of the buffers."""
        h = Hits.__new__(Hits)
        h.depth = self.depth.copy()
        h.prim = self.prim.copy()
        h.normal = self.normal.copy()
        return h


def _balanced_tiles(starts: np.ndarray) -> np.ndarray:
    """The non-empty tiles, busiest first and dealt alternately into the two halves of the list:
    numba's prange hands each thread a contiguous chunk, and the person fills only part of the
    image, so tiles in image order would leave one core idle."""
    counts = np.diff(starts)
    active = np.flatnonzero(counts)
    order = active[np.argsort(-counts[active], kind="stable")]
    return np.concatenate([order[0::2], order[1::2]])


def raycast_into(hits: Hits, scene_cam: PackedScene, fx: float, fy: float, cx: float, cy: float,
                 offset: int = 0) -> Hits:
    """Cast ``scene_cam`` (already in the camera frame) into ``hits`` with a z-test, in place.

    ``offset`` is added to the primitive indices written, so several scenes (a cached static
    background and the moving objects) can share one index space.
    """
    if len(scene_cam) == 0:
        return hits
    H, W = hits.depth.shape
    rects = _rects(scene_cam.kind, scene_cam.geom, scene_cam.bsphere, fx, fy, cx, cy, W, H)
    is_tri = scene_cam.kind == TRIANGLE
    other = np.flatnonzero(~is_tri)
    if len(other):
        _cast(scene_cam.kind, scene_cam.geom, rects, other, fx, fy, cx, cy, hits.depth, hits.prim,
              hits.normal, offset)
    tris = np.flatnonzero(is_tri)
    if len(tris):
        starts, items = _bin_tiles(rects, tris, W, H, TILE)
        setup = _tri_setup(scene_cam.geom, tris)
        _cast_tiles(scene_cam.geom, tris, setup, rects, starts, items, _balanced_tiles(starts), TILE, fx, fy, cx, cy,
                    hits.depth, hits.prim, hits.normal, offset)
    return hits


def raycast(scene_cam: PackedScene, fx, fy, cx, cy, width: int, height: int) -> Hits:
    """Cast ``scene_cam`` (in the camera frame) into fresh buffers of ``height`` x ``width``."""
    return raycast_into(Hits(height, width), scene_cam, fx, fy, cx, cy)


@njit(cache=True, nogil=True, parallel=True)
def _hit_attributes(prim, depth, labs, albedo, want_true):
    """Per pixel: ``labs[prim]``, ``albedo[prim]`` (index -1: the last entry, as numpy's
    indexing) and, if ``want_true``, the true depth in mm (16UC1, 0 = nothing hit)."""
    H, W = prim.shape
    n = labs.shape[0]
    lab = np.empty((H, W), dtype=labs.dtype)
    alb = np.empty((H, W), dtype=albedo.dtype)
    true_mm = np.empty((H, W) if want_true else (1, 1), dtype=np.uint16)
    for v in prange(H):
        for u in range(W):
            p = prim[v, u]
            if p < 0:
                p += n
            lab[v, u] = labs[p]
            alb[v, u] = albedo[p]
            if want_true:
                z = depth[v, u]
                true_mm[v, u] = np.uint16(np.rint(min(z * 1000.0, 65535.0))) if np.isfinite(z) else 0
    return lab, alb, true_mm


def hit_attributes(hits: Hits, labs: np.ndarray, albedo: np.ndarray, want_true: bool = True):
    """(labels, albedo, true depth mm) images of ``hits``: ``labs[hits.prim]`` and
    ``albedo[hits.prim]`` (per-primitive arrays with one trailing entry for "nothing hit",
    which index -1 picks), and ``rint(min(depth * 1000, 65535))`` as uint16, 0 where nothing was
    hit (None unless ``want_true``). One parallel pass for what numpy does in five."""
    lab, alb, true_mm = _hit_attributes(hits.prim, hits.depth, np.ascontiguousarray(labs),
                                        np.ascontiguousarray(albedo, dtype=np.float64), want_true)
    return lab, alb, (true_mm if want_true else None)


@njit(cache=True, nogil=True)
def _label_box(labels, lo, hi, other):
    """Bounding rows and columns (v0, v1, u0, u1; v0 = -1 when none) of labels in [lo, hi] or
    equal to ``other``."""
    H, W = labels.shape
    v0, v1, u0, u1 = -1, -1, W, -1
    for v in range(H):
        for u in range(W):
            x = labels[v, u]
            if (x >= lo and x <= hi) or x == other:
                if v0 < 0:
                    v0 = v
                v1 = v
                u0 = min(u0, u)
                u1 = max(u1, u)
    return v0, v1 + 1, u0, u1 + 1


def label_box(labels: np.ndarray, lo: int, hi: int, other: int) -> tuple[int, int, int, int] | None:
    """The pixel box [v0, v1) x [u0, u1) holding every label in [lo, hi] or equal to ``other``,
    None if there is none."""
    v0, v1, u0, u1 = _label_box(labels, int(lo), int(hi), int(other))
    return None if v0 < 0 else (int(v0), int(v1), int(u0), int(u1))
