"""numpy float64 all-pairs N-body: softened accelerations and per-body potential.

The twin of kernels/nbody/nbody_accelerate.cl and kernels/nbody/nbody_potential.cl, and the
numpy side of bench/nbody.py. Softened Newtonian gravity (Plummer softening)::

    a_i   = G  sum_j      m_j (x_j - x_i) / (|x_j - x_i|^2 + eps^2)^(3/2)      (1)
    phi_i = -G sum_{j!=i} m_i m_j        / (|x_j - x_i|^2 + eps^2)^(1/2)      (2)

so that the total potential energy is ``0.5 * phi.sum()``. In (1) the self term
vanishes because x_j - x_i = 0; with eps = 0 a pair at distance 0 (the self
term, or two coincident bodies) contributes nothing, as in the kernel.

Written for speed as well as truth. The (i, j) plane is cut into square
blocks of BLOCK x BLOCK pairs, and each block pair I < J is evaluated once,
Newton's third law giving both sides: the terms w_ij (x_j - x_i) computed for
the bodies of I are, weighted by m_i instead of m_j, minus those of J, so each
distance, square root and division serves two interactions. Every operation
is a whole-block numpy call (no Python loop over particles), the per-block
sums are BLAS matrix-vector products, and the row blocks are shared out to a
thread pool (numpy releases the GIL inside its loops), each thread adding
into its own accumulator; the accumulators are added in a fixed order, so the
result does not depend on timing. 3-vectors are handled as (3, bi, bj) arrays
and blocks are as large as they are (256 x 256: 8 temporaries of 0.5 MiB) so
that each call runs long enough for the threads to overlap (measured on the
2-core machine at N = 16384: 0.40 G interactions/s with 2 threads, 0.22 with
one; 128 x 128 blocks, or one call per component, serialize on the GIL). Differences
x_j - x_i are formed exactly as the kernel forms them (no |x|^2 expansion,
which cancels for close pairs); only the order of the sums differs.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

BLOCK = 256


def _masses(mass, n: int) -> np.ndarray:
    m = np.asarray(mass, dtype=np.float64)
    if m.ndim == 0:
        return np.full(n, float(m))
    if m.shape != (n,):
        raise ValueError(f"mass must be a scalar or shape ({n},), got {m.shape}")
    return m


def _row_block(kind: str, xt: np.ndarray, m: np.ndarray, eps2: float, i0: int, block: int,
               acc: np.ndarray) -> None:
    """Add to ``acc`` every term between bodies I = i0:i0+block and J >= I (block pairs
    I, J with J from I to the end), for both sides. kind "a": acc (3, n) gets
    sum_j m_j w_ij (x_j - x_i) with w = r^-3; kind "phi": acc (n,) gets sum_j m_j / r.
    Few, large numpy calls per block (3-vectors as one (3, bi, bj) array), so that
    threads spend little time holding the GIL."""
    n = xt.shape[1]
    i1 = min(n, i0 + block)
    bi = i1 - i0
    # x_i repeated along rows: subtracting two full arrays is faster (1.4x here)
    # than subtracting a broadcast column
    xi = np.ascontiguousarray(np.broadcast_to(xt[:, i0:i1, None], (3, bi, block)))
    bufs = np.empty((5, bi * block))                         # dx, dy, dz, r2, w
    mi = m[i0:i1]
    for j0 in range(i0, n, block):
        j1 = min(n, j0 + block)
        bj = j1 - j0
        views = bufs[:, :bi * bj].reshape(5, bi, bj)
        d, r2, w = views[:3], views[3], views[4]
        np.subtract(xt[:, None, j0:j1], xi[:, :, :bj], out=d)   # x_j - x_i
        np.einsum("kij,kij->ij", d, d, out=r2)
        r2 += eps2
        np.sqrt(r2, out=w)
        if kind == "a":
            w *= r2                                          # r^3
        if eps2 > 0:
            np.divide(1.0, w, out=w)                         # r^-3 or r^-1
        else:                                                # r = 0 (i == j, coincident): 0
            np.divide(1.0, w, out=w, where=w > 0)
        mj = m[j0:j1]
        diagonal = j0 == i0
        if kind == "a":
            np.multiply(d, w, out=d)                         # w_ij (x_j - x_i)
            acc[:, i0:i1] += d @ mj
            if not diagonal:                                 # the pair seen from j
                acc[:, j0:j1] -= mi @ d
        else:
            if diagonal:
                np.fill_diagonal(w, 0.0)                     # no j == i term
            acc[i0:i1] += w @ mj
            if not diagonal:
                acc[j0:j1] += mi @ w


def _blocked(kind: str, position, mass, eps: float, block: int,
             threads: int | None) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(position, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"position must have shape (n, 3), got {x.shape}")
    n = x.shape[0]
    m = _masses(mass, n)
    xt = np.ascontiguousarray(x.T)                           # (3, n): rows for broadcasting
    eps2 = float(eps) ** 2
    starts = list(range(0, n, block))
    threads = max(1, min(threads or os.cpu_count() or 1, 8, len(starts)))
    shape = (3, n) if kind == "a" else (n,)
    accs = [np.zeros(shape) for _ in range(threads)]

    def work(t):                           # thread t: row blocks t, t + threads, ...
        for i0 in starts[t::threads]:      # (row block b has len(starts) - b block pairs:
            _row_block(kind, xt, m, eps2, i0, block, accs[t])   # interleaving balances)

    if threads > 1:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(work, range(threads)))
    else:
        work(0)
    out = accs[0]
    for a in accs[1:]:
        out += a
    return (out.T if kind == "a" else out), m


def accelerations(position, G: float, eps: float, mass, *, block: int = BLOCK,
                  threads: int | None = None) -> np.ndarray:
    """Equation (1) for every body: (n, 3) float64. ``mass`` is a scalar or (n,);
    ``threads`` defaults to the CPU count (at most 8)."""
    a, _ = _blocked("a", position, mass, eps, block, threads)
    return float(G) * a


def potential(position, G: float, eps: float, mass, *, block: int = BLOCK,
              threads: int | None = None) -> np.ndarray:
    """Equation (2) for every body: (n,) float64; total potential energy = 0.5 * sum."""
    s, m = _blocked("phi", position, mass, eps, block, threads)
    return -float(G) * m * s


def diagnostics(position, velocity, G: float, eps: float, mass) -> dict:
    """The twin of streamsim.families.nbody.passes.nbody_diagnostics, in float64, with the same keys."""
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
