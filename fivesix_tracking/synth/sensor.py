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




@njit(cache=True, parallel=True)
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
    return _depth_kernel(np.ascontiguousarray(z_true, dtype=np.float64), normals, albedo.astype(np.float64),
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


@njit(cache=True, parallel=True)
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


@njit(cache=True, parallel=True)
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
