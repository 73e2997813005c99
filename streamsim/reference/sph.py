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
    """State in id order (fluid first): position/velocity (n,3), density (n,).

    ``skin`` (in units of h) pads the Verlet neighbour list; ``euler_every`` as
    SPHConfig.verlet_euler_every.
    """

    def __init__(self, params: SPHParameters, position, velocity, density, n_fluid: int,
                 euler_every: int = 40, skin: float = 0.25, velocity_prev=None,
                 density_prev=None, steps: int = 0, dt: float = 0.0, time: float = 0.0):
        self.p = params
        self.d = params.dim
        self.position = np.array(position, dtype=np.float64).reshape(-1, 3)
        self.velocity = np.array(velocity, dtype=np.float64).reshape(-1, 3)
        self.density = np.array(density, dtype=np.float64).reshape(-1)
        self.n = len(self.density)
        self.n_fluid = int(n_fluid)
        self.fluid = np.arange(self.n) < self.n_fluid
        self.velocity_prev = (self.velocity.copy() if velocity_prev is None else
                              np.array(velocity_prev, dtype=np.float64).reshape(-1, 3))
        self.density_prev = (self.density.copy() if density_prev is None else
                             np.array(density_prev, dtype=np.float64).reshape(-1))
        self.euler_every = int(euler_every)
        self.skin = skin * params.h
        self._list = None
        self._list_x = None
        self.rebuilds = 0
        self.steps = int(steps)
        self.time = float(time)
        self.dt = float(dt)     # the previous step's dt (the Verlet span needs it)

    # --- neighbours ----------------------------------------------------------------
    def pairs(self, radius: float | None = None) -> np.ndarray:
        """(P, 2) pairs i < j closer than ``radius`` (default: the support 2h)."""
        x = self.position[:, : self.d]
        tree = cKDTree(x, leafsize=16, balanced_tree=False, compact_nodes=False)
        return tree.query_pairs(self.p.support if radius is None else radius,
                                output_type="ndarray")

    def _pair_list(self):
        """A Verlet list: pairs within 2h + skin, rebuilt when some particle has moved
        more than skin/2 since the last build, so it always holds every pair within 2h
        (pairs beyond 2h get t = 0 below and contribute nothing)."""
        x = self.position[:, : self.d]
        if self._list is not None:
            moved = np.max(np.sum((x - self._list_x) ** 2, axis=1))
            if moved <= (0.5 * self.skin) ** 2:
                return self._list
        ij = self.pairs(self.p.support + self.skin)
        self._list = (np.ascontiguousarray(ij[:, 0]), np.ascontiguousarray(ij[:, 1]))
        self._list_x = x.copy()
        self.rebuilds += 1
        return self._list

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
        """(acceleration (n,3), drho/dt (n,), dt) at the current state.

        Per-component 1-D arrays and np.take (fancy-indexing (n, 2) rows is several
        times slower), in-place arithmetic on the pair arrays. Every pair is visited
        once; its terms go to both particles with bincount.
        """
        p, n, d = self.p, self.n, self.d
        i, j = self._pair_list()
        take = np.take
        rho = self.density
        comps = range(d)
        rij = [take(self.position[:, k], i) for k in comps]
        for k in comps:
            rij[k] -= take(self.position[:, k], j)
        r2 = rij[0] * rij[0]
        tmp = np.empty_like(r2)
        for k in range(1, d):
            r2 += np.multiply(rij[k], rij[k], out=tmp)
        t = np.sqrt(r2)
        t *= -0.5 / p.h
        t += 1.0
        np.maximum(t, 0.0, out=t)                              # 0 beyond the support
        f = t * t
        f *= t
        f *= p.gradf                                           # grad_i W_ij = f r_ij
        vs = [self.velocity[:, k] for k in comps]
        vr = take(vs[0], i)
        vr -= take(vs[0], j)
        vr *= rij[0]
        for k in range(1, d):
            dv = take(vs[k], i)
            dv -= take(vs[k], j)
            dv *= rij[k]
            vr += dv
        fvr = f * vr                                           # symmetric in (i, j)
        drho = np.bincount(i, fvr, n)
        drho += np.bincount(j, fvr, n)
        drho *= p.mass

        pterm = p.B * (tait_power(rho / p.rho0, p.gamma) - 1.0) / (rho * rho)
        coef = take(pterm, i)
        coef += take(pterm, j)
        # mu_ij = h v.r / (r^2 + eta^2), for approaching pairs within the support only
        mu = np.minimum(vr, 0.0)
        mu *= p.h
        r2 += p.eta2
        mu /= r2
        mu *= (t > 0.0)
        isr = 1.0 / np.sqrt(rho)            # 1/rhobar = 1/sqrt(rho_i rho_j) (sph_forces.cl)
        av = mu * (p.alpha * p.c0)
        av *= take(isr, i)
        av *= take(isr, j)
        coef -= av
        coef *= f                                              # w = coef f
        acc = np.zeros((n, 3))
        for k in comps:
            wk = np.multiply(coef, rij[k], out=tmp)
            acc[:, k] = np.bincount(j, wk, n)
            acc[:, k] -= np.bincount(i, wk, n)
            acc[:, k] *= p.mass
        nf = self.n_fluid
        acc[:nf, :d] += np.asarray(p.gravity[:d])
        acc[nf:] = 0.0

        mu_max = float(-mu.min()) if len(mu) else 0.0
        a_max = float(np.sqrt(np.max(np.einsum("ij,ij->i", acc[:nf], acc[:nf])))) if nf else 0.0
        dt = min(p.cfl * p.h / (p.c0 + mu_max), p.dt_cap)
        if a_max > 0:
            dt = min(dt, p.cforce * math.sqrt(p.h / a_max))
        return acc, drho, dt

    def step(self, nsteps: int = 1) -> float:
        """Verlet, forward Euler on the first step and every ``euler_every`` steps
        (kernels/sph_integrate.cl)."""
        for _ in range(nsteps):
            acc, drho, dt = self.rates()
            euler = self.steps % self.euler_every == 0
            span = dt if euler else self.dt + dt
            v_old = self.velocity if euler else self.velocity_prev
            rho_old = self.density if euler else self.density_prev
            nf = self.n_fluid                   # fluid particles come first (ids)
            x_new = self.position.copy()
            x_new[:nf] += dt * self.velocity[:nf] + (0.5 * dt * dt) * acc[:nf]
            v_new = self.velocity.copy()
            v_new[:nf] = v_old[:nf] + span * acc[:nf]
            rho_new = rho_old + span * drho
            np.maximum(rho_new[nf:], self.p.rho0, out=rho_new[nf:])
            self.velocity_prev, self.density_prev = self.velocity, self.density
            self.position, self.velocity, self.density = x_new, v_new, rho_new
            self.dt = dt
            self.time += dt
            self.steps += 1
        return self.dt
