"""Counter-based random numbers for numba kernels: deterministic per (key, pixel, stream),
independent of thread scheduling, so parallel sensor kernels stay reproducible for a seed."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)


@njit(cache=True, inline="always")
def mix64(x):
    """splitmix64 finaliser (a bijection of uint64 with good avalanche)."""
    x = (x ^ (x >> _S30)) * _M1
    x = (x ^ (x >> _S27)) * _M2
    return x ^ (x >> _S31)


@njit(cache=True, inline="always")
def uniform(key, i, stream):
    """U[0, 1) for pixel ``i`` and ``stream`` (small int) under ``key`` (uint64)."""
    h = mix64(key ^ mix64(np.uint64(i) * _GOLD + np.uint64(stream)))
    return float(h >> _S11) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def normal(key, i, stream):
    """Standard normal (Box-Muller) from two uniforms of streams ``stream`` and ``stream + 1``."""
    u1 = uniform(key, i, stream)
    u2 = uniform(key, i, stream + 1)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


def make_key(*parts: int) -> np.uint64:
    """A uint64 key from integers (seed, frame, camera, purpose...)."""
    return np.uint64(np.random.default_rng(list(parts)).integers(0, 2**63, dtype=np.int64))


_S16 = np.uint64(16)
_S32 = np.uint64(32)
_S48 = np.uint64(48)
_MASK16 = np.uint64(0xFFFF)


@njit(cache=True, inline="always")
def bits(key, i, stream):
    """64 random bits for pixel ``i`` and ``stream``; cut into 16-bit uniforms with :func:`u16`."""
    return mix64(key ^ mix64(np.uint64(i) * _GOLD + np.uint64(stream)))


@njit(cache=True, inline="always")
def u16(h, k):
    """The k-th (0-3) 16-bit uniform in [0, 1) of a 64-bit word."""
    return float((h >> (_S16 * np.uint64(k))) & _MASK16) * (1.0 / 65536.0)


@njit(cache=True, inline="always")
def approx_normal(h):
    """Approximately standard normal from the four 16-bit uniforms of ``h`` (Irwin-Hall, |x| < 3.5)."""
    s = u16(h, 0) + u16(h, 1) + u16(h, 2) + u16(h, 3)
    return (s - 2.0) * 1.7320508075688772
