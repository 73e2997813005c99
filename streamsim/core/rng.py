"""Philox4x32-10 in numpy: the same counter-based generator as kernels/core/rng.h.

Salmon et al. (2011), "Parallel random numbers: as easy as 1, 2, 3".
Vectorised over counters; uint64 products give the 32x32 -> 64 bit multiply.
"""
from __future__ import annotations

import numpy as np

M0, M1 = np.uint64(0xD2511F53), np.uint64(0xCD9E8D57)
W0, W1 = 0x9E3779B9, 0xBB67AE85
MASK = np.uint64(0xFFFFFFFF)


def philox4x32_10(counter: np.ndarray, key: tuple[int, int]) -> np.ndarray:
    """counter: (..., 4) uint32; key: two uint32. Returns (..., 4) uint32."""
    c = [np.asarray(counter[..., k], dtype=np.uint64) for k in range(4)]
    k0, k1 = np.uint64(key[0] & 0xFFFFFFFF), np.uint64(key[1] & 0xFFFFFFFF)
    for _ in range(10):
        p0 = M0 * c[0]
        p1 = M1 * c[2]
        hi0, lo0 = p0 >> np.uint64(32), p0 & MASK
        hi1, lo1 = p1 >> np.uint64(32), p1 & MASK
        c = [hi1 ^ c[1] ^ k0, lo1, hi0 ^ c[3] ^ k1, lo0]
        k0 = np.uint64((int(k0) + W0) & 0xFFFFFFFF)
        k1 = np.uint64((int(k1) + W1) & 0xFFFFFFFF)
    return np.stack(c, axis=-1).astype(np.uint32)


def uniform24(r: np.ndarray, dtype) -> np.ndarray:
    """Top 24 bits as a uniform in [0, 1), exactly as kernels/core/rng.h."""
    return (r >> np.uint32(8)).astype(dtype) * dtype(5.9604644775390625e-08)


def seed_key(seed: int) -> tuple[int, int]:
    return seed & 0xFFFFFFFF, (seed >> 32) & 0xFFFFFFFF


SINCOS_TERMS = 11


def sincos_turns(u: np.ndarray, dtype) -> tuple[np.ndarray, np.ndarray]:
    """cos(2 pi u), sin(2 pi u) by the arithmetic of kernels/core/rng.h's sincos_turns."""
    r = dtype
    q = u * r(4.0)
    k = np.floor(q)
    t = (q - k) * r(1.5707963267948966)
    t2 = t * t
    cs = np.ones_like(t)
    sn = np.ones_like(t)
    for j in range(SINCOS_TERMS, 0, -1):
        sn = r(1.0) - t2 * sn / r((2 * j) * (2 * j + 1))
        cs = r(1.0) - t2 * cs / r((2 * j - 1) * (2 * j))
    sn = t * sn
    c = np.select([k == 1, k == 2, k == 3], [-sn, -cs, sn], cs)
    s = np.select([k == 1, k == 2, k == 3], [cs, -sn, -cs], sn)
    return c.astype(dtype), s.astype(dtype)
