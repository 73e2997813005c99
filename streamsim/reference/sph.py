"""numpy + scipy reference of the WCSPH scheme (float64): same kernel, equations, dt.

The device scheme (kernels/sph_forces.cl, sph_integrate.cl, sph_timestep.cl) in
vectorised numpy: neighbour pairs from scipy's cKDTree (``query_pairs``, each
pair once, i < j), per-pair terms computed once and summed to both particles
with ``np.bincount`` (antisymmetric for the momentum, symmetric for continuity).
Sums run in a different order than on the device, so results agree to rounding
(about 1e-13 relative in float64), not bitwise.

Used by the tests (one step agrees with the device) and by bench/sph.py as the
baseline (about 1 M particle-steps/s at 2^14 particles in 2D on one core).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..sph.config import SPHParameters, tait_power


class SPHReference:
    """State in id order (fluid first): position/velocity (n,3), density (n,)."""

    def __init__(self, params: SPHParameters, position, velocity, density, n_fluid: int):
        self.p = params
        self.d = params.dim
        self.position = np.array(position, dtype=np.float64).reshape(-1, 3)
        self.velocity = np.array(velocity, dtype=np.float64).reshape(-1, 3)
        self.density = np.array(density, dtype=np.float64).reshape(-1)
        self.n = len(self.density)
        self.n_fluid = int(n_fluid)
        self.fluid = np.arange(self.n) < self.n_fluid
        self.time = 0.0
        self.dt = 0.0

    # --- neighbours ----------------------------------------------------------------
    def pairs(self) -> np.ndarray:
        """(P, 2) pairs i < j closer than the support 2h."""
        x = self.position[:, : self.d]
        tree = cKDTree(x, leafsize=16, balanced_tree=False, compact_nodes=False)
        ij = tree.query_pairs(self.p.support, output_type="ndarray")
        return ij

    def summation_density(self, shepard: bool = False) -> np.ndarray:
        """sum_j m W_ij (self included); with shepard, sum_j W_ij / sum_j W_ij/rho_j for
        fluid particles (boundary densities unchanged), as kernels/sph_density.cl."""
        p, n = self.p, self.n
        ij = self.pairs()
        i, j = ij[:, 0], ij[:, 1]
        r2 = np.sum((self.position[i, : self.d] - self.position[j, : self.d]) ** 2, axis=1)
        keep = r2 < p.support**2
        i, j, r2 = i[keep], j[keep], r2[keep]
        q = np.sqrt(r2) / p.h
        t = 1.0 - 0.5 * q
        w = p.w0 * t**4 * (1.0 + 2.0 * q)
        w_self = p.w0
        sum_w = np.bincount(i, w, n) + np.bincount(j, w, n) + w_self
        if not shepard:
            return p.mass * sum_w
        rho = self.density
        sum_v = np.bincount(i, w / rho[j], n) + np.bincount(j, w / rho[i], n) + w_self / rho
        return np.where(self.fluid, sum_w / sum_v, rho)

    # --- the scheme ------------------------------------------------------------------
    def rates(self):
        """(acceleration (n,3), drho/dt (n,), dt) at the current state."""
        p, n, d = self.p, self.n, self.d
        x = self.position[:, :d]
        v = self.velocity[:, :d]
        rho = self.density
        ij = self.pairs()
        i, j = ij[:, 0], ij[:, 1]
        rij = x[i] - x[j]
        r2 = np.einsum("ij,ij->i", rij, rij)
        keep = r2 < p.support**2
        if not keep.all():
            i, j, rij, r2 = i[keep], j[keep], rij[keep], r2[keep]
        t = 1.0 - (0.5 / p.h) * np.sqrt(r2)
        f = p.gradf * (t * t * t)                          # grad_i W_ij = f r_ij
        vr = np.einsum("ij,ij->i", v[i] - v[j], rij)
        fvr = f * vr                                       # symmetric in (i, j)
        drho = p.mass * (np.bincount(i, fvr, n) + np.bincount(j, fvr, n))

        pterm = p.B * (tait_power(rho / p.rho0, p.gamma) - 1.0) / (rho * rho)
        coef = pterm[i] + pterm[j]
        approach = vr < 0
        mu = np.zeros_like(vr)
        mu[approach] = p.h * vr[approach] / (r2[approach] + p.eta2)
        coef -= p.alpha * p.c0 * mu / (0.5 * (rho[i] + rho[j]))
        w = coef * f
        acc = np.zeros((n, 3))
        for k in range(d):
            wk = w * rij[:, k]
            acc[:, k] = p.mass * (np.bincount(j, wk, n) - np.bincount(i, wk, n))
        acc[:, :d] += np.asarray(p.gravity[:d])
        acc[~self.fluid] = 0.0

        mu_max = float(-mu.min()) if len(mu) else 0.0
        a_max = float(np.sqrt(np.max(np.sum(acc[self.fluid] ** 2, axis=1)))) if self.n_fluid else 0.0
        dt = min(p.cfl * p.h / (p.c0 + mu_max), p.dt_cap)
        if a_max > 0:
            dt = min(dt, p.cforce * math.sqrt(p.h / a_max))
        return acc, drho, dt

    def step(self, nsteps: int = 1) -> float:
        for _ in range(nsteps):
            acc, drho, dt = self.rates()
            f = self.fluid
            self.velocity[f] += dt * acc[f]
            self.position[f] += dt * self.velocity[f]
            rho = self.density + dt * drho
            rho[~f] = np.maximum(rho[~f], self.p.rho0)
            self.density = rho
            self.dt = dt
            self.time += dt
        return self.dt
