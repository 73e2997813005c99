"""numpy float64 all-pairs N-body: softened accelerations and per-body potential.

The twin of kernels/nbody_accelerate.cl and kernels/nbody_potential.cl, and the
numpy side of bench/nbody.py. Softened Newtonian gravity (Plummer softening)::

    a_i   = G  sum_j      m_j (x_j - x_i) / (|x_j - x_i|^2 + eps^2)^(3/2)      (1)
    phi_i = -G sum_{j!=i} m_i m_j        / (|x_j - x_i|^2 + eps^2)^(1/2)      (2)

so that the total potential energy is ``0.5 * phi.sum()``. In (1) the self term
vanishes because x_j - x_i = 0; with eps = 0 a pair at distance 0 (the self
term, or two coincident bodies) contributes nothing, as in the kernel.

Written for speed as well as truth: the (i, j) plane is cut into blocks of
``block_i x block_j`` pairs whose temporaries (8 arrays of that size, 1 MiB)
stay in the L2 cache; every operation is a whole-block numpy call (no Python
loop over particles), and row blocks run on a small thread pool because numpy
releases the GIL inside its loops. Differences x_j - x_i are formed exactly
as the kernel forms them (no |x|^2 expansion, which cancels for close pairs).
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

BLOCK_I = 32
BLOCK_J = 512


def _masses(mass, n: int) -> np.ndarray:
    m = np.asarray(mass, dtype=np.float64)
    if m.ndim == 0:
        return np.full(n, float(m))
    if m.shape != (n,):
        raise ValueError(f"mass must be a scalar or shape ({n},), got {m.shape}")
    return m


def _rows(kind: str, xt: np.ndarray, m: np.ndarray, eps2: float, i0: int, i1: int,
          block_j: int) -> np.ndarray:
    """Accelerations (kind="a", shape (bi, 3)) or potential sums (kind="phi", (bi,))
    for bodies i0:i1 against all bodies, in blocks of ``block_j`` columns."""
    n = xt.shape[1]
    bi = i1 - i0
    # x_i repeated along rows: subtracting two full arrays is faster (1.4x here)
    # than subtracting a broadcast column
    xi = np.ascontiguousarray(np.broadcast_to(xt[:, i0:i1, None], (3, bi, block_j)))
    bufs = np.empty((5, bi * block_j))                       # dx, dy, dz, r2, w
    full = bufs.reshape(5, bi, block_j)
    acc = np.zeros((bi, 3)) if kind == "a" else np.zeros(bi)
    for j0 in range(0, n, block_j):
        j1 = min(n, j0 + block_j)
        bj = j1 - j0
        views = full if bj == block_j else bufs[:, :bi * bj].reshape(5, bi, bj)
        d, r2, w = views[:3], views[3], views[4]
        dx, dy, dz = d
        for k in range(3):
            np.subtract(xt[k, None, j0:j1], xi[k, :, :bj], out=d[k])  # x_j - x_i
        np.multiply(dx, dx, out=r2)
        np.multiply(dy, dy, out=w)                           # w: scratch until sqrt
        r2 += w
        np.multiply(dz, dz, out=w)
        r2 += w
        r2 += eps2
        np.sqrt(r2, out=w)
        if kind == "a":
            w *= r2                                          # r^3
        if eps2 > 0:
            np.divide(m[None, j0:j1], w, out=w)              # m_j / r^3 or m_j / r
        else:                                                # r = 0 (self term) adds 0
            np.divide(m[None, j0:j1], w, out=w, where=w > 0)
        if kind == "a":
            acc += np.einsum("ij,kij->ik", w, d)
        else:
            lo, hi = max(i0, j0), min(i1, j1)                # j == i lies in this block
            if lo < hi:
                k = np.arange(lo, hi)
                w[k - i0, k - j0] = 0.0
            acc += w.sum(axis=1)
    return acc


def _blocked(kind: str, position, mass, eps: float, block_i: int, block_j: int,
             threads: int | None, rows: tuple[int, int] | None) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(position, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"position must have shape (n, 3), got {x.shape}")
    n = x.shape[0]
    m = _masses(mass, n)
    xt = np.ascontiguousarray(x.T)                           # (3, n): rows for broadcasting
    eps2 = float(eps) ** 2
    r0, r1 = (0, n) if rows is None else (max(0, rows[0]), min(n, rows[1]))
    starts = list(range(r0, r1, block_i))
    threads = threads or min(os.cpu_count() or 1, 8)

    def row_block(i0):
        return _rows(kind, xt, m, eps2, i0, min(r1, i0 + block_i), block_j)

    if threads > 1 and len(starts) > 1:
        with ThreadPoolExecutor(threads) as pool:
            parts = list(pool.map(row_block, starts))
    else:
        parts = [row_block(i0) for i0 in starts]
    out = np.concatenate(parts) if parts else np.zeros((0, 3) if kind == "a" else 0)
    return out, m[r0:r1]


def accelerations(position, G: float, eps: float, mass, *, rows: tuple[int, int] | None = None,
                  block_i: int = BLOCK_I, block_j: int = BLOCK_J,
                  threads: int | None = None) -> np.ndarray:
    """Equation (1): (n, 3) float64, or only bodies rows[0]:rows[1] (against all bodies).
    ``mass`` is a scalar or (n,); ``threads`` defaults to the CPU count (at most 8)."""
    a, _ = _blocked("a", position, mass, eps, block_i, block_j, threads, rows)
    return float(G) * a


def potential(position, G: float, eps: float, mass, *, rows: tuple[int, int] | None = None,
              block_i: int = BLOCK_I, block_j: int = BLOCK_J,
              threads: int | None = None) -> np.ndarray:
    """Equation (2): (n,) float64 (or rows[0]:rows[1]); total potential energy = 0.5 * sum."""
    s, m = _blocked("phi", position, mass, eps, block_i, block_j, threads, rows)
    return -float(G) * m * s


def diagnostics(position, velocity, G: float, eps: float, mass) -> dict:
    """The twin of streamsim.nbody.nbody_diagnostics, in float64, with the same keys."""
    x = np.asarray(position, dtype=np.float64)
    v = np.asarray(velocity, dtype=np.float64)
    m = _masses(mass, x.shape[0])
    kinetic = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
    pot = 0.5 * float(np.sum(potential(x, G, eps, m)))
    p = (m[:, None] * v).sum(axis=0)
    L = (m[:, None] * np.cross(x, v)).sum(axis=0)
    com = (m[:, None] * x).sum(axis=0) / m.sum()
    row = {"kinetic_energy": kinetic, "potential_energy": pot, "total_energy": kinetic + pot}
    for k, axis in enumerate("xyz"):
        row[f"momentum_{axis}"] = float(p[k])
        row[f"angular_momentum_{axis}"] = float(L[k])
        row[f"centre_of_mass_{axis}"] = float(com[k])
    return row


def plummer(n: int, seed: int = 0, scale: float = 1.0, G: float = 1.0, total_mass: float = 1.0):
    """A Plummer sphere (Aarseth, Henon & Wielen 1974): positions and isotropic velocities
    in virial equilibrium, centred on the origin. Returns (position, velocity) float64."""
    rng = np.random.default_rng(seed)
    # radius from the cumulative mass M(r)/M = r^3 / (r^2 + a^2)^(3/2), inverted
    u = rng.uniform(1e-6, 0.999, n)
    r = scale / np.sqrt(u ** (-2.0 / 3.0) - 1.0)
    x = r[:, None] * _unit_vectors(rng, n)
    # speed by von Neumann rejection on g(q) = q^2 (1 - q^2)^(7/2), q = v / v_escape
    q = np.empty(0)
    while q.size < n:
        cand = rng.uniform(0.0, 1.0, 2 * n)
        keep = rng.uniform(0.0, 0.1, 2 * n) < cand ** 2 * (1.0 - cand ** 2) ** 3.5
        q = np.concatenate([q, cand[keep]])
    v_esc = np.sqrt(2.0 * G * total_mass / np.sqrt(r ** 2 + scale ** 2))
    v = (q[:n] * v_esc)[:, None] * _unit_vectors(rng, n)
    x -= x.mean(axis=0)
    v -= v.mean(axis=0)
    return x, v


def _unit_vectors(rng, n: int) -> np.ndarray:
    z = rng.uniform(-1.0, 1.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
