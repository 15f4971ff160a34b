"""Kinect v2 sensor model: what the ToF depth camera and the registered colour look like.

Depth (per pixel, from the first-hit buffers of the ray caster):
- the returned signal falls with distance and incidence and rises with IR albedo
  (``albedo * cos / z^2``); the noise sigma grows as ``1 / sqrt(signal)`` (about 1.3 mm at 1 m
  head-on on cloth, 5-8 mm at 4 m), and a weak signal drops out (dark hair, black housings);
- holes at grazing incidence; flying pixels (mixed depths) along depth discontinuities;
- valid range 0.5-4.5 m, random speckle dropouts, 1 mm quantisation (16UC1);
- a constant per-sensor offset: the raw sensor reads ``-depthShift`` off (iai_kinect2's
  calibration measures it) and the bridge adds ``depthShift`` back, leaving a residual of a few mm.

Colour: the scene is rendered at the colour camera's own time and pose (the real colour camera
sits about 5 cm beside the IR one, calib_pose), shaded with per-camera lighting and white
balance, then registered onto the depth grid as libfreenect2 does: each measured depth point is
projected into the colour image; pixels outside it (the top and bottom strips, since the colour
camera sees less vertically), without depth, or occluded from the colour camera are black.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..camera import Intrinsics
from .noise import approx_normal, bits, u16


@dataclass(frozen=True)
class DepthModel:
    noise_k_mm: float = 1.0
    sigma_min_mm: float = 0.8
    sigma_max_mm: float = 40.0
    signal_min: float = 0.018
    grazing_cos: tuple[float, float] = (0.10, 0.30)
    flying_jump_m: float = 0.04
    flying_prob: float = 0.6
    min_range_m: float = 0.5
    max_range_m: float = 4.5
    speckle_drop: float = 0.002


def unit_rays(intr: Intrinsics) -> np.ndarray:
    """Each pixel's unit ray (H, W, 3) in the camera frame."""
    d = intr.ray_directions()
    return d / np.linalg.norm(d, axis=2, keepdims=True)


def noise_sigma_mm(signal, m: DepthModel = DepthModel()):
    """Depth noise sigma (mm) for a returned signal ``albedo * cos / z^2``."""
    return np.clip(m.noise_k_mm / np.sqrt(np.maximum(signal, 1e-9)), m.sigma_min_mm, m.sigma_max_mm)




@njit(cache=True, nogil=True, parallel=True)
def _depth_kernel(z_true, normals, albedo, rays, key, offset_mm, k_mm, smin_mm, smax_mm, sig_min,
                  graze_lo, graze_hi, jump_m, fly_p, rmin_mm, rmax_mm, speckle):
    H, W = z_true.shape
    out = np.zeros((H, W), dtype=np.uint16)
    for v in prange(H):
        for u in range(W):
            z = z_true[v, u]
            if not np.isfinite(z):
                continue
            i = v * W + u
            h1 = bits(key, i, 0)  # four uniforms: flying, mix, weak return, grazing
            h2 = bits(key, i, 1)  # the depth noise
            h3 = bits(key, i, 2)  # speckle
            # flying pixels: mix with the neighbour across the largest depth jump
            best = 0.0
            nbz = z
            for dv, du in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                vv = v + dv
                uu = u + du
                if vv < 0 or vv >= H or uu < 0 or uu >= W:
                    continue
                n = z_true[vv, uu]
                if np.isfinite(n):
                    d = abs(n - z)
                    if d > best:
                        best = d
                        nbz = n
            zm = z
            if best > max(jump_m, 0.03 * z) and u16(h1, 0) < fly_p:
                zm = z + (0.1 + 0.8 * u16(h1, 1)) * (nbz - z)
            c = abs(normals[v, u, 0] * rays[v, u, 0] + normals[v, u, 1] * rays[v, u, 1]
                    + normals[v, u, 2] * rays[v, u, 2])
            sig = albedo[v, u] * c / max(zm * zm, 1e-6)
            sigma = min(max(k_mm / math.sqrt(max(sig, 1e-9)), smin_mm), smax_mm)
            mm = zm * 1000.0 + approx_normal(h2) * sigma + offset_mm
            # weak return: soft threshold on the signal
            x = (sig - sig_min) / (0.25 * sig_min)
            if x < 12.0 and u16(h1, 2) < 1.0 / (1.0 + math.exp(x)):
                continue
            g = min(max((graze_hi - c) / (graze_hi - graze_lo), 0.0), 1.0)
            if u16(h1, 3) < g * g:
                continue
            if u16(h3, 0) < speckle:
                continue
            if mm < rmin_mm or mm > rmax_mm:
                continue
            out[v, u] = np.uint16(round(mm))
    return out


def measure_depth(z_true: np.ndarray, normals: np.ndarray, albedo: np.ndarray, rays: np.ndarray,
                  key: np.uint64, *, residual_bias_mm: float = 0.0, depth_shift_mm: float = 0.0,
                  bridge_applies_shift: bool = True, model: DepthModel = DepthModel()) -> np.ndarray:
    """The published 16UC1 depth image (mm, 0 = no data) of one frame.

    ``z_true``: (H, W) first-hit depth z in metres (inf = nothing hit); ``normals``: (H, W, 3)
    unit surface normals in the camera frame; ``albedo``: (H, W) IR albedo of the surface hit;
    ``rays``: (H, W, 3) unit ray directions; ``key``: the frame's random key (noise.make_key).
    The raw sensor reads ``-depth_shift_mm`` off; the bridge adds it back unless told not to.
    """
    offset = residual_bias_mm - depth_shift_mm + (depth_shift_mm if bridge_applies_shift else 0.0)
    m = model
    return _depth_kernel(np.ascontiguousarray(z_true, dtype=np.float64), normals, np.ascontiguousarray(albedo, dtype=np.float64),
                         rays, np.uint64(key), float(offset), m.noise_k_mm, m.sigma_min_mm, m.sigma_max_mm,
                         m.signal_min, m.grazing_cos[0], m.grazing_cos[1], m.flying_jump_m, m.flying_prob,
                         m.min_range_m * 1000.0, m.max_range_m * 1000.0, m.speckle_drop)


@dataclass(frozen=True)
class Lighting:
    """Per-camera colour response: ceiling light direction (workcell), white balance, exposure."""

    light_dir: tuple[float, float, float] = (0.2, 0.1, -1.0)
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # B, G, R gains
    exposure: float = 1.0
    ambient: float = 0.45
    noise: float = 0.015

    @staticmethod
    def random(rng: np.random.Generator) -> "Lighting":
        """A lighting drawn from ``rng``: light direction, white balance, exposure, ambient."""
        return Lighting(
            light_dir=(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)), -1.0),
            white_balance=tuple(float(x) for x in rng.uniform(0.9, 1.1, 3)),
            exposure=float(rng.uniform(0.85, 1.15)),
            ambient=float(rng.uniform(0.38, 0.52)),
        )


@njit(cache=True, nogil=True, parallel=True)
def _shade_kernel(prim, normals, colours_of_prim, R_wc, ldir, wb, exposure, ambient, noise_sd, key):
    H, W = prim.shape
    out = np.zeros((H, W, 3), dtype=np.uint8)
    for v in prange(H):
        for u in range(W):
            p = prim[v, u]
            if p < 0:
                continue
            i = v * W + u
            nx = R_wc[0, 0] * normals[v, u, 0] + R_wc[0, 1] * normals[v, u, 1] + R_wc[0, 2] * normals[v, u, 2]
            ny = R_wc[1, 0] * normals[v, u, 0] + R_wc[1, 1] * normals[v, u, 1] + R_wc[1, 2] * normals[v, u, 2]
            nz = R_wc[2, 0] * normals[v, u, 0] + R_wc[2, 1] * normals[v, u, 1] + R_wc[2, 2] * normals[v, u, 2]
            lam = min(max(nx * ldir[0] + ny * ldir[1] + nz * ldir[2], 0.0), 1.0)
            k = exposure * (ambient + (1.0 - ambient) * lam)
            h = bits(key, i, 0)
            lum = noise_sd * (u16(h, 3) - 0.5) * 2.0  # correlated luminance noise
            for ch in range(3):
                c = colours_of_prim[p, ch] * k * wb[ch] + lum + noise_sd * (u16(h, ch) - 0.5) * 2.4
                c = min(max(c, 0.0), 1.0)
                out[v, u, ch] = np.uint8(round(255.0 * math.sqrt(c)))
    return out


def shade(prim: np.ndarray, normals_cam: np.ndarray, colours_of_prim: np.ndarray, R_world_cam: np.ndarray,
          light: Lighting, key: np.uint64) -> np.ndarray:
    """bgr8 (H, W, 3) of the colour camera's view: Lambert under ``light`` with white balance
    and sensor noise; black where nothing was hit. ``colours_of_prim`` is (n_prims, 3) BGR 0-1."""
    ldir = -np.asarray(light.light_dir, dtype=np.float64)
    ldir /= np.linalg.norm(ldir)
    return _shade_kernel(prim, normals_cam, np.ascontiguousarray(colours_of_prim, dtype=np.float64),
                         np.ascontiguousarray(R_world_cam, dtype=np.float64), ldir,
                         np.asarray(light.white_balance, dtype=np.float64), light.exposure, light.ambient,
                         light.noise, np.uint64(key))


@njit(cache=True, nogil=True, parallel=True)
def _register_kernel(depth_mm, fx, fy, cx, cy, colour_img, colour_z, K, R, t, tol):
    H, W = depth_mm.shape
    h, w = colour_z.shape
    out = np.zeros((H, W, 3), dtype=np.uint8)
    for v in prange(H):
        for u in range(W):
            d = depth_mm[v, u]
            if d == 0:
                continue
            z = d * 1e-3
            x = (u - cx) / fx * z
            y = (v - cy) / fy * z
            px = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0]
            py = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1]
            pz = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2]
            if pz < 0.1:
                continue
            uc = int(math.floor(K[0, 0] * px / pz + K[0, 2]))
            vc = int(math.floor(K[1, 1] * py / pz + K[1, 2]))
            if uc < 0 or uc >= w or vc < 0 or vc >= h:
                continue  # outside the colour camera's view: the uncovered strips
            if colour_z[vc, uc] < pz - tol:
                continue  # occluded in the colour view (libfreenect2's filter)
            out[v, u, 0] = colour_img[vc, uc, 0]
            out[v, u, 1] = colour_img[vc, uc, 1]
            out[v, u, 2] = colour_img[vc, uc, 2]
    return out


def register_colour(depth_mm: np.ndarray, intr: Intrinsics, colour_img: np.ndarray, colour_z: np.ndarray,
                    color_K: np.ndarray, color_R: np.ndarray, color_t: np.ndarray,
                    occlusion_tol_m: float = 0.03) -> np.ndarray:
    """bgr8 on the depth grid: each depth pixel takes the colour camera's pixel it projects to.

    ``colour_img`` (h, w, 3) uint8 and ``colour_z`` (h, w) metres are the colour camera's render
    at its own time with intrinsics ``color_K``; ``p_color = color_R p_ir + color_t``. Black
    where there is no depth, outside the colour view, or occluded from the colour camera.
    """
    return _register_kernel(depth_mm, intr.fx, intr.fy, intr.cx, intr.cy, colour_img,
                            np.ascontiguousarray(colour_z, dtype=np.float64),
                            np.asarray(color_K, dtype=np.float64), np.asarray(color_R, dtype=np.float64),
                            np.asarray(color_t, dtype=np.float64), float(occlusion_tol_m))


# ---------------------------------------------------------------------------------------------
# Kinect v2 effects of the realism levels (synth.realism): off at ``clean``, where the code above
# runs alone and the output is the renderer's of before issue 12 bit for bit.
# ---------------------------------------------------------------------------------------------

#: mean ring-sample form factor on a wall 2-3 cm above its right-angle junction with a floor, both
#: albedo 0.6, 2 m from the camera (measured with :func:`multipath_bias_mm`, test_realism's
#: junction scene): the multipath amplitude of synth.realism is the bias there.
MULTIPATH_NORM = 0.0069
_RING_R = (3, 8, 16, 28)  # ring radii (pixels) of the multipath samples, 8 directions each


@njit(cache=True, inline="always")
def _smooth_field(key, stream, u, v, cell, W):
    """A smooth standard-normal-ish field: bilinear interpolation of per-cell normals,
    rescaled so its mean variance over a cell is 1."""
    gu = u / cell
    gv = v / cell
    iu = int(math.floor(gu))
    iv = int(math.floor(gv))
    fu = gu - iu
    fv = gv - iv
    nx = W // cell + 2
    a = approx_normal(bits(key, iv * nx + iu, stream))
    b = approx_normal(bits(key, iv * nx + iu + 1, stream))
    c = approx_normal(bits(key, (iv + 1) * nx + iu, stream))
    d = approx_normal(bits(key, (iv + 1) * nx + iu + 1, stream))
    x = (1 - fv) * ((1 - fu) * a + fu * b) + fv * ((1 - fu) * c + fu * d)
    return x * 1.5  # E[(bilinear weights)^2] = 4/9 over a cell


@njit(cache=True, nogil=True, parallel=True)
def _smooth_grid(key, stream, cell, H, W):
    """The per-cell normals of :func:`_smooth_field` (rows H // cell + 2, columns
    W // cell + 2), drawn once per frame instead of four times per pixel."""
    nx = W // cell + 2
    ny = H // cell + 2
    g = np.empty((ny, nx))
    for iv in prange(ny):
        for iu in range(nx):
            g[iv, iu] = approx_normal(bits(key, iv * nx + iu, stream))
    return g


@njit(cache=True, inline="always")
def _smooth_lookup(g, u, v, cell):
    """:func:`_smooth_field` at pixel (u, v) from its grid ``g`` (:func:`_smooth_grid`): the
    same arithmetic on the same cell values, so the same number bit for bit."""
    gu = u / cell
    gv = v / cell
    iu = int(math.floor(gu))
    iv = int(math.floor(gv))
    fu = gu - iu
    fv = gv - iv
    a = g[iv, iu]
    b = g[iv, iu + 1]
    c = g[iv + 1, iu]
    d = g[iv + 1, iu + 1]
    x = (1 - fv) * ((1 - fu) * a + fu * b) + fv * ((1 - fu) * c + fu * d)
    return x * 1.5


@njit(cache=True, nogil=True, parallel=True)
def _effects_kernel(z, normals, alb, z2, alb2, key, lateral_sd, jump_m, blur_on, blur_reject,
                    r4, corner_mm, wig_mm, wig_lut, interf_mm, band_phase, mp, mp_on,
                    out_z, out_n, out_a):
    """Lateral edge noise, ToF motion blur and the systematic errors (mm: wiggling, corners,
    interference bands, multipath map ``mp``) on the first-hit buffers."""
    H, W = z.shape
    # the lateral displacement's smooth fields (streams 5 and 6), their cells drawn once
    g5 = _smooth_grid(key, 5, 4, H, W) if lateral_sd > 0.0 else np.zeros((1, 1))
    g6 = _smooth_grid(key, 6, 4, H, W) if lateral_sd > 0.0 else np.zeros((1, 1))
    for v in prange(H):
        for u in range(W):
            i = v * W + u
            vs = np.int64(v)
            us = np.int64(u)
            if lateral_sd > 0.0 and v >= 3 and v < H - 3 and u >= 3 and u < W - 3:
                # silhouette pixels only: an edge within 3 px (the displacement's reach); an
                # infinite depth against a finite one is an edge, two infinite ones are not
                z0 = z[v, u]
                edge = False
                for r in range(1, 4):
                    if (abs(z[v - r, u] - z0) > jump_m or abs(z[v + r, u] - z0) > jump_m
                            or abs(z[v, u - r] - z0) > jump_m or abs(z[v, u + r] - z0) > jump_m):
                        edge = True
                        break
                if edge:
                    fu = lateral_sd * _smooth_lookup(g5, u, v, 4)
                    fv = lateral_sd * _smooth_lookup(g6, u, v, 4)
                    us = np.int64(min(max(math.floor(u + fu + 0.5), 0), W - 1))
                    vs = np.int64(min(max(math.floor(v + fv + 0.5), 0), H - 1))
            za = z[vs, us]
            a = alb[vs, us]
            if blur_on:
                zb = z2[vs, us]
                if np.isfinite(za) and np.isfinite(zb) and abs(za - zb) < jump_m:
                    za = 0.5 * (za + zb)  # one surface moving: the window's mean
                    a = 0.5 * (a + alb2[vs, us])
                elif np.isfinite(za) or np.isfinite(zb):
                    # an edge swept the pixel during the window: inconsistent phases
                    h = bits(key, i, 7)
                    if u16(h, 0) < blur_reject:
                        za = np.inf  # rejected by the driver's consistency check
                    elif np.isfinite(za) and np.isfinite(zb):
                        za = za + u16(h, 1) * (zb - za)  # mixed phases: a smeared depth
                    elif not np.isfinite(za):
                        za = zb
                        a = alb2[vs, us]
            if np.isfinite(za):
                b = corner_mm * r4[vs, us]
                if wig_mm != 0.0:
                    b += wig_mm * wig_lut[min(int(za * 1000.0), wig_lut.shape[0] - 1)]
                if interf_mm != 0.0:
                    b += interf_mm * (0.5 + 0.5 * math.cos(2.0 * math.pi * (0.8 * us / W + 0.6 * vs / H) + band_phase))
                if mp_on:
                    b += mp[vs, us]
                za = za + 1e-3 * b
            out_z[v, u] = za
            out_n[v, u, 0] = normals[vs, us, 0]
            out_n[v, u, 1] = normals[vs, us, 1]
            out_n[v, u, 2] = normals[vs, us, 2]
            out_a[v, u] = a


def _ring_offsets() -> np.ndarray:
    """(n, 2) integer (du, dv) pixel offsets of the multipath ring samples."""
    a = np.arange(8) * (np.pi / 4)
    return np.array([(int(r * np.cos(x)), int(r * np.sin(x))) for r in _RING_R for x in a], dtype=np.int64)


_RING = _ring_offsets()


@njit(cache=True, nogil=True, parallel=True)
def _multipath_kernel(z, normals, alb, rays, range_m, step, ring, v0, v1, u0, u1, out):
    """Mean one-bounce form factor at every ``step``-th pixel of the region [v0, v1) x [u0, u1)
    from ring samples (see :func:`multipath_bias_mm`), written to the step x step block around it."""
    H, W = z.shape
    n_ring = ring.shape[0]
    h = step // 2
    for js in prange((v0 + h) // step, (v1 + h + step - 1) // step):
        v = min(js * step, H - 1)
        for ks in range((u0 + h) // step, (u1 + h + step - 1) // step):
            u = min(ks * step, W - 1)
            acc = 0.0
            zp = z[v, u]
            if np.isfinite(zp):
                s = zp / rays[v, u, 2]
                px = rays[v, u, 0] * s
                py = rays[v, u, 1] * s
                pz = rays[v, u, 2] * s
                nx = normals[v, u, 0]
                ny = normals[v, u, 1]
                nz = normals[v, u, 2]
                for j in range(n_ring):
                    vv = v + ring[j, 1]
                    uu = u + ring[j, 0]
                    if vv < 0 or vv >= H or uu < 0 or uu >= W:
                        continue
                    zq = z[vv, uu]
                    if not np.isfinite(zq):
                        continue
                    sq = zq / rays[vv, uu, 2]
                    dx = rays[vv, uu, 0] * sq - px
                    dy = rays[vv, uu, 1] * sq - py
                    dz = rays[vv, uu, 2] * sq - pz
                    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
                    if dist < 1e-3 or dist > 4.0 * range_m:
                        continue
                    c1 = (nx * dx + ny * dy + nz * dz) / dist  # Q in front of P's surface
                    c2 = -(normals[vv, uu, 0] * dx + normals[vv, uu, 1] * dy + normals[vv, uu, 2] * dz) / dist
                    if c1 <= 0.0 or c2 <= 0.0:
                        continue
                    x = dist / range_m
                    acc += alb[vv, uu] * c1 * c2 / (1.0 + x + 0.5 * x * x)  # ~exp(-x), cheaper
                acc /= n_ring
            for a in range(max(v - h, v0), min(v - h + step, v1)):
                for b in range(max(u - h, u0), min(u - h + step, u1)):
                    out[a, b] = acc


MULTIPATH_REACH = max(_RING_R)  # pixels: how far a surface's multipath reaches in the image


def multipath_bias_mm(z: np.ndarray, normals: np.ndarray, albedo: np.ndarray, rays: np.ndarray,
                      amplitude_mm: float, range_m: float, step: int = 6,
                      region: tuple[int, int, int, int] | None = None, base: np.ndarray | None = None) -> np.ndarray:
    """(H, W) depth bias (mm, >= 0: too far) from light bounced once off nearby surfaces.

    A pixel's point P (normal n) collects light that went sensor -> Q -> P for ring samples Q
    (normal m) of the first-hit buffers when each faces the other (a concave junction: the
    hand on the table, the body against the table edge); the longer path reads too far
    (libfreenect2 issue 319). Flat and convex neighbourhoods give 0. The mean form factor
    ``albedo_Q (n.d)(-m.d) f(|d| / range)`` (f(x) = 1 / (1 + x + x^2 / 2), close to exp(-x)) at every ``step``-th pixel (multipath is smooth)
    is scaled by ``amplitude_mm / MULTIPATH_NORM`` and capped at twice the amplitude.
    ``region`` (v0, v1, u0, u1): compute only there, the rest from ``base`` (an earlier result,
    e.g. of the static scene; zeros if None).
    """
    H, W = z.shape
    v0, v1, u0, u1 = (0, H, 0, W) if region is None else region
    f = np.zeros((H, W))
    _multipath_kernel(np.ascontiguousarray(z, dtype=np.float64), normals, np.ascontiguousarray(albedo, dtype=np.float64), rays,
                      float(range_m), int(step), _RING, int(v0), int(v1), int(u0), int(u1), f)
    if region is not None:  # the scaling only where computed (elementwise: the same numbers)
        full = np.zeros((H, W)) if base is None else base.copy()
        full[v0:v1, u0:u1] = np.minimum(f[v0:v1, u0:u1] * (amplitude_mm / MULTIPATH_NORM), 2.0 * amplitude_mm)
        return full
    return np.minimum(f * (amplitude_mm / MULTIPATH_NORM), 2.0 * amplitude_mm)


def corner_r4(intr: Intrinsics) -> np.ndarray:
    """(H, W) r^4 with r the pixel's radius from the principal point, 1 at the farthest corner."""
    H, W = intr.height, intr.width
    vv, uu = np.mgrid[0:H, 0:W]
    r2 = ((uu - intr.cx) ** 2 + (vv - intr.cy) ** 2) / (max(intr.cx, W - intr.cx) ** 2 + max(intr.cy, H - intr.cy) ** 2)
    return r2 * r2


def systematic_bias_mm(intr: Intrinsics, z: np.ndarray, wiggle_mm: float, wiggle_period_m: float,
                       wiggle_phase: float, corner_mm: float) -> np.ndarray:
    """(H, W) per-camera systematic depth error (mm): the distance-dependent wiggling
    ``wiggle_mm sin(2 pi z / period + phase)`` (inf depths give 0) and the error growing towards
    the image corners ``corner_mm r^4`` (r = 1 at the corners; iai_kinect2 issue 198)."""
    zf = np.where(np.isfinite(z), z, 0.0)
    return wiggle_mm * np.sin(2 * np.pi * zf / wiggle_period_m + wiggle_phase) + corner_mm * corner_r4(intr)


def interference_bias_mm(shape: tuple[int, int], t: float, strength: float, beat_hz: float, phase: float,
                         amplitude_mm: float) -> np.ndarray:
    """(H, W) depth pulled away by another camera's projector (libfreenect2 issue 424): a slow
    periodic beat in time (``beat_hz``) over broad bands across the image, scaled by the
    episode's ``strength`` (0-1)."""
    H, W = shape
    vv, uu = np.mgrid[0:H, 0:W]
    band = 0.5 + 0.5 * np.cos(2 * np.pi * (0.8 * uu / W + 0.6 * vv / H) + phase)
    return interference_amplitude_mm(t, strength, beat_hz, phase, amplitude_mm) * band


def interference_amplitude_mm(t: float, strength: float, beat_hz: float, phase: float, amplitude_mm: float) -> float:
    """The peak pull (mm) of :func:`interference_bias_mm` at time ``t``: the slow beat."""
    return amplitude_mm * strength * (0.5 + 0.5 * np.sin(2 * np.pi * beat_hz * t + phase))


@njit(cache=True, inline="always")
def _bil_w(n, di, lut, nl, w_s):
    """Weight of one neighbour of the bilateral filter (0 for no data or a jump)."""
    diff = abs(np.int64(n) - di)
    if n == 0 or diff >= nl:
        return 0.0
    return lut[diff] * w_s


@njit(cache=True, nogil=True, parallel=True)
def _bilateral_kernel(depth, lut, key, holes, out):
    """libfreenect2-style 3x3 bilateral filter on a 16UC1 image (zeros ignored, kept zero; spatial
    weights exp(-r^2 / 2), range weights ``lut`` by integer mm difference), then clumped
    interference holes: 6x6 cells drop with 2 * ``holes``, half their pixels each."""
    H, W = depth.shape
    nl = lut.shape[0]
    nx = W // 6 + 1
    e1 = 0.6065306597126334
    e2 = 0.36787944117144233
    for v in prange(H):
        for u in range(W):
            d = depth[v, u]
            if d == 0:
                continue
            if holes > 0.0:
                if u16(bits(key, (v // 6) * nx + u // 6, 9), 0) < 2.0 * holes and u16(bits(key, v * W + u, 10), 0) < 0.5:
                    continue
            if nl == 0 or v == 0 or v == H - 1 or u == 0 or u == W - 1:
                out[v, u] = d
                continue
            di = np.int64(d)
            n1 = depth[v, u - 1]
            n2 = depth[v, u + 1]
            n3 = depth[v - 1, u]
            n4 = depth[v + 1, u]
            n5 = depth[v - 1, u - 1]
            n6 = depth[v - 1, u + 1]
            n7 = depth[v + 1, u - 1]
            n8 = depth[v + 1, u + 1]
            w1 = _bil_w(n1, di, lut, nl, e1)
            w2 = _bil_w(n2, di, lut, nl, e1)
            w3 = _bil_w(n3, di, lut, nl, e1)
            w4 = _bil_w(n4, di, lut, nl, e1)
            w5 = _bil_w(n5, di, lut, nl, e2)
            w6 = _bil_w(n6, di, lut, nl, e2)
            w7 = _bil_w(n7, di, lut, nl, e2)
            w8 = _bil_w(n8, di, lut, nl, e2)
            acc = (di + w1 * n1 + w2 * n2 + w3 * n3 + w4 * n4 + w5 * n5 + w6 * n6 + w7 * n7 + w8 * n8)
            out[v, u] = np.uint16(acc / (1.0 + w1 + w2 + w3 + w4 + w5 + w6 + w7 + w8) + 0.5)


def wiggle_lut(period_m: float, phase: float, max_mm: int = 8000) -> np.ndarray:
    """sin(2 pi z / period + phase) at every mm of depth 0..max_mm (the wiggling's shape)."""
    return np.sin(2 * np.pi * np.arange(max_mm + 1) * 1e-3 / period_m + phase)


def _range_lut(range_mm: float) -> np.ndarray:
    """Range weights exp(-d^2 / 2 s^2) of integer mm differences up to 4 s (then 0)."""
    d = np.arange(int(np.ceil(4 * range_mm)) + 1, dtype=np.float64)
    return np.exp(-0.5 * (d / range_mm) ** 2)


def measure_depth_realistic(z: np.ndarray, normals: np.ndarray, albedo: np.ndarray, rays: np.ndarray,
                            key: np.uint64, effects_key: np.uint64, *, r4: np.ndarray | None = None,
                            corner_mm: float = 0.0, wiggle_mm: float = 0.0, wiggle_period_m: float = 1.2,
                            wiggle_phase: float = 0.0, interference_mm: float = 0.0, band_phase: float = 0.0,
                            multipath_mm: np.ndarray | None = None, z_late: np.ndarray | None = None, albedo_late: np.ndarray | None = None,
                            lateral_sd_px: float = 0.0, blur_reject: float = 0.5,
                            bilateral_gain: float = 0.0, bilateral_range_mm: float = 12.0,
                            holes: float = 0.0, residual_bias_mm: float = 0.0, depth_shift_mm: float = 0.0,
                            bridge_applies_shift: bool = True, model: DepthModel = DepthModel()) -> np.ndarray:
    """:func:`measure_depth` with the Kinect v2 effects of a realism level (synth.realism).

    ``z_late`` / ``albedo_late``: the first-hit buffers at the end of the ToF capture window
    (None: no motion blur); the systematic errors, looked up at the displaced source pixel:
    ``corner_mm r4`` (:func:`corner_r4`), the wiggling ``wiggle_mm sin(2 pi z / period + phase)``,
    the interference pull ``interference_mm`` in bands (:func:`interference_bias_mm`) and the
    ``multipath_mm`` map (:func:`multipath_bias_mm`). The raw noise is
    ``bilateral_gain`` times the model's and then bilateral-filtered (0: white noise, no
    filter); ``holes``: the fraction of pixels lost to interference clumps. ``effects_key``
    draws the lateral displacement, blur mixing and holes (independent of ``key``'s noise).
    """
    H, W = z.shape
    zi = np.ascontiguousarray(z, dtype=np.float64)
    a = np.ascontiguousarray(albedo, dtype=np.float64)
    blur = z_late is not None
    z2 = np.ascontiguousarray(z_late, dtype=np.float64) if blur else np.zeros((1, 1))
    a2 = np.ascontiguousarray(albedo_late, dtype=np.float64) if blur else np.zeros((1, 1))
    oz = np.empty((H, W))
    on = np.empty((H, W, 3), dtype=normals.dtype)
    oa = np.empty((H, W))
    r4 = np.zeros((H, W)) if r4 is None else r4
    mp_on = multipath_mm is not None
    mp = np.ascontiguousarray(multipath_mm, dtype=np.float64) if mp_on else np.zeros((1, 1))
    _effects_kernel(zi, normals, a, z2, a2, np.uint64(effects_key), float(lateral_sd_px), model.flying_jump_m,
                    blur, float(blur_reject), r4, float(corner_mm), float(wiggle_mm),
                    wiggle_lut(wiggle_period_m, wiggle_phase) if wiggle_mm else np.zeros(1),
                    float(interference_mm), float(band_phase), mp, mp_on, oz, on, oa)
    m = model
    if bilateral_gain > 0:
        g = float(bilateral_gain)
        m = DepthModel(**{**m.__dict__, "noise_k_mm": m.noise_k_mm * g, "sigma_min_mm": m.sigma_min_mm * g,
                          "sigma_max_mm": m.sigma_max_mm * g})
    raw = measure_depth(oz, on, oa, rays, key, residual_bias_mm=residual_bias_mm, depth_shift_mm=depth_shift_mm,
                        bridge_applies_shift=bridge_applies_shift, model=m)
    if bilateral_gain <= 0 and holes <= 0:
        return raw
    out = np.zeros_like(raw)
    lut = _range_lut(bilateral_range_mm) if bilateral_gain > 0 else np.zeros(0)
    _bilateral_kernel(raw, lut, np.uint64(effects_key), float(holes), out)
    return out


LAMP_SIZE = 128  # shadow map of the ceiling lamp (pixels a side)
LAMP_F = 47.0  # its focal length (pixels): +-54 deg, the whole station from 1.9 m above the table


def lamp_camera(lamp_world) -> np.ndarray:
    """T_lamp_world (4x4): a pinhole at the ceiling lamp looking straight down (x = world X)."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ np.asarray(lamp_world, dtype=np.float64)
    return T


@njit(cache=True, nogil=True, parallel=True)
def _shade_lamp_kernel(prim, depth, normals, colours_of_prim, spec_of_prim, K, T_wc, lamp, shadow_z, T_lw,
                       lamp_f, shadow_ambient, shadows_on, wb, exposure, ambient, noise_sd, key):
    H, W = prim.shape
    S = shadow_z.shape[0]
    out = np.zeros((H, W, 3), dtype=np.uint8)
    for v in prange(H):
        for u in range(W):
            p = prim[v, u]
            if p < 0:
                continue
            i = v * W + u
            z = depth[v, u]
            xc = (u - K[0, 2]) / K[0, 0] * z
            yc = (v - K[1, 2]) / K[1, 1] * z
            # world point and normal
            px = T_wc[0, 0] * xc + T_wc[0, 1] * yc + T_wc[0, 2] * z + T_wc[0, 3]
            py = T_wc[1, 0] * xc + T_wc[1, 1] * yc + T_wc[1, 2] * z + T_wc[1, 3]
            pz = T_wc[2, 0] * xc + T_wc[2, 1] * yc + T_wc[2, 2] * z + T_wc[2, 3]
            nx = T_wc[0, 0] * normals[v, u, 0] + T_wc[0, 1] * normals[v, u, 1] + T_wc[0, 2] * normals[v, u, 2]
            ny = T_wc[1, 0] * normals[v, u, 0] + T_wc[1, 1] * normals[v, u, 1] + T_wc[1, 2] * normals[v, u, 2]
            nz = T_wc[2, 0] * normals[v, u, 0] + T_wc[2, 1] * normals[v, u, 1] + T_wc[2, 2] * normals[v, u, 2]
            lx, ly, lz = lamp[0] - px, lamp[1] - py, lamp[2] - pz
            ln = math.sqrt(lx * lx + ly * ly + lz * lz)
            lx, ly, lz = lx / ln, ly / ln, lz / ln
            lam = min(max(nx * lx + ny * ly + nz * lz, 0.0), 1.0)
            direct = 1.0
            if shadows_on and lam > 0.0:
                # shadow map: something of the moving scene between the lamp and this point
                qx = T_lw[0, 0] * px + T_lw[0, 1] * py + T_lw[0, 2] * pz + T_lw[0, 3]
                qy = T_lw[1, 0] * px + T_lw[1, 1] * py + T_lw[1, 2] * pz + T_lw[1, 3]
                qz = T_lw[2, 0] * px + T_lw[2, 1] * py + T_lw[2, 2] * pz + T_lw[2, 3]
                if qz > 0.1:
                    su = int(lamp_f * qx / qz + 0.5 * S)
                    sv = int(lamp_f * qy / qz + 0.5 * S)
                    if su >= 0 and su < S and sv >= 0 and sv < S and shadow_z[sv, su] < qz - 0.03:
                        direct = shadow_ambient
            k = exposure * (ambient + (1.0 - ambient) * lam * direct)
            spec = 0.0
            ks = spec_of_prim[p, 0]
            if ks > 0.0 and lam > 0.0 and direct == 1.0:
                # Blinn-Phong highlight: half vector of the light and the view (towards the camera)
                vx, vy, vz = T_wc[0, 3] - px, T_wc[1, 3] - py, T_wc[2, 3] - pz
                vn = math.sqrt(vx * vx + vy * vy + vz * vz)
                hx, hy, hz = lx + vx / vn, ly + vy / vn, lz + vz / vn
                hn = math.sqrt(hx * hx + hy * hy + hz * hz)
                c = max((nx * hx + ny * hy + nz * hz) / hn, 0.0)
                spec = exposure * ks * c ** spec_of_prim[p, 1]
            h = bits(key, i, 0)
            lum = noise_sd * (u16(h, 3) - 0.5) * 2.0
            for ch in range(3):
                c = colours_of_prim[p, ch] * k * wb[ch] + spec + lum + noise_sd * (u16(h, ch) - 0.5) * 2.4
                c = min(max(c, 0.0), 1.0)
                out[v, u, ch] = np.uint8(round(255.0 * math.sqrt(c)))
    return out


def shade_lamp(prim: np.ndarray, depth: np.ndarray, normals_cam: np.ndarray, colours_of_prim: np.ndarray,
               spec_of_prim: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, light: Lighting,
               key: np.uint64, lamp_world, shadow_z: np.ndarray | None, shadow_ambient: float) -> np.ndarray:
    """bgr8 (H, W, 3) of the colour camera's view lit by a ceiling lamp at ``lamp_world``:
    Lambert, Blinn-Phong highlights (``spec_of_prim`` (n, 2): strength, exponent; gloves and
    steel shine), and cast shadows where ``shadow_z`` (the lamp's depth map of the moving scene,
    from :func:`lamp_camera`; None = no shadows) is nearer the lamp than the point: there only
    ``shadow_ambient`` of the direct light is left. White balance, exposure and noise as
    :func:`shade`."""
    T_lw = lamp_camera(lamp_world)
    sz = shadow_z if shadow_z is not None else np.full((1, 1), np.inf)
    return _shade_lamp_kernel(prim, np.ascontiguousarray(depth, dtype=np.float64), normals_cam,
                              np.ascontiguousarray(colours_of_prim, dtype=np.float64),
                              np.ascontiguousarray(spec_of_prim, dtype=np.float64),
                              np.asarray(K, dtype=np.float64), np.ascontiguousarray(T_world_cam, dtype=np.float64),
                              np.asarray(lamp_world, dtype=np.float64), np.ascontiguousarray(sz, dtype=np.float64),
                              T_lw, LAMP_F, float(shadow_ambient), shadow_z is not None,
                              np.asarray(light.white_balance, dtype=np.float64), light.exposure, light.ambient,
                              light.noise, np.uint64(key))


def mjpeg(img: np.ndarray, quality: int) -> np.ndarray:
    """``img`` (bgr8) through a JPEG encode/decode at ``quality`` (the Kinect v2 sends colour as
    MJPEG; libfreenect2 decodes it): 8x8 blocks, ringing and chroma bleeding at colour edges."""
    import cv2

    ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), int(quality)])
    if not ok:
        raise RuntimeError("JPEG encode failed")
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)
