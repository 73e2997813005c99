"""SPHSimulation: the standalone driver of the weakly compressible SPH fluid.

One step (docs/SPH.md):
  1. NeighbourGrid.update: sort by (cell, id) -- keys and permutation only; every
     ``shepard_every`` steps the state is also reordered and Shepard density
     re-initialisation (a gather) runs on it
  2. sph_pack: the sorted structure-of-arrays copy (p/rho^2, ids), read through the
     permutation; then sph_forces: a, drho/dt and dt limits at time n (gather)
  3. sph_timestep x2: dt = min(limits, viscous limit, dt_max), on the device
  4. sph_integrate: Verlet with that dt (forward Euler on the first step and every
     ``verlet_euler_every`` steps), a stream pass reading through the permutation and
     writing every attribute in sorted order; swap the pairs
  5. read dt back (4 bytes), advance the clock; dt == 0 means a NaN/Inf appeared.

``state()`` returns numpy arrays in particle-id order (fluid first), whatever
order the device holds them in.
"""
from __future__ import annotations

import math

import numpy as np
import pyopencl as cl

from streamsim.core.device import Device, get_device
from streamsim.core.grid import NeighbourGrid, max_digit_bits_for
from streamsim.core.passes.base import StepUniforms
from streamsim.core.state import AttributeSpec, DeviceState
from streamsim.errors import NumericalError
from streamsim.families.sph.config import SPHConfig, SPHParameters
from streamsim.families.sph.passes import SPHDensity, SPHForces, SPHIntegrate, SPHPack, SPHTimestep
from streamsim.families.sph.setup import SceneParticles, build_particles, grid_box

SPECS = [AttributeSpec("position", 3), AttributeSpec("velocity", 3),
         AttributeSpec("density", 1), AttributeSpec("id", 1, kind="uint32"),
         AttributeSpec("velocity_prev", 3), AttributeSpec("density_prev", 1)]


# A step sorts by cell but reorders nothing: sph_pack and sph_integrate read the
# state through the grid's permutation (kernels/sph_integrate.cl). Only on Shepard
# steps, whose density gather reads the state itself, are these reordered first.
SHEPARD_SORTED = ("position", "velocity", "density", "id")


class SPHSimulation:
    """A dam break or a tank (``config.kind``) on one OpenCL device."""

    def __init__(self, config: SPHConfig, device: Device | None = None,
                 precision: str = "float32", local_size: int | None = None,
                 scene: SceneParticles | None = None):
        self.config = config
        self.device = device or get_device()
        self.device.check_precision(precision)
        self.precision = precision
        self.real = np.float32 if precision == "float32" else np.float64
        self.local_size = local_size
        self.params = SPHParameters.from_config(config)
        self.scene = scene or build_particles(config, self.params)
        n = self.n = self.scene.n
        self.n_fluid = self.scene.n_fluid
        ctx, queue = self.device.context, self.device.queue
        total, largest = DeviceState.nbytes(n, SPECS, precision)
        self.device.check_memory(total * 2, largest)   # scratch + grid: about as much again

        self.state_ = DeviceState(ctx, queue, n, SPECS, precision)
        self.state_.upload("position", self.scene.position)
        self.state_.upload("velocity", np.zeros((n, 3)))
        self.state_.upload("density", self.scene.density)
        self.state_.upload("id", np.arange(n, dtype=np.uint32))
        self.state_.upload("velocity_prev", np.zeros((n, 3)))
        self.state_.upload("density_prev", self.scene.density)
        lo, hi = grid_box(config, self.scene)
        self.grid = NeighbourGrid.for_box(ctx, queue, lo, hi, self.params.support,
                                          dim=config.dim, precision=precision,
                                          local_size=local_size,
                                          max_digit_bits=max_digit_bits_for(n))
        mf = cl.mem_flags
        self.table = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                               hostbuf=self.params.table(self.real))
        common = dict(table=self.table, n_fluid=self.n_fluid, grid=self.grid)
        defines = {**self.params.defines(), **self.grid.defines()}
        self.pack = SPHPack(defines=self.params.defines(), dim=config.dim, **common)
        self.forces = SPHForces(defines=defines, dim=config.dim, **common)
        self.shepard = SPHDensity(defines={**defines, "SHEPARD": True}, **common)
        self.reduce = [SPHTimestep(defines={}, cap=self.params.dt_cap, stage=s, **common)
                       for s in (0, 1)]
        self.integrate = SPHIntegrate(defines=self.params.defines(), **common)
        # the permutation of a state already in sorted order (after a full reorder)
        self._identity = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                                   hostbuf=np.arange(n, dtype=np.uint32))
        self.pack.perm = self.integrate.perm = self._identity
        for p in (self.pack, self.forces, self.shepard, *self.reduce, self.integrate):
            p.build(ctx, precision)
        self._dt_host = np.zeros(1, dtype=self.real)
        self._summation = {}
        self.time = 0.0
        self.steps = 0
        self.dt = 0.0

    @classmethod
    def from_dict(cls, d: dict, path: str, device: Device | None = None,
                  precision: str = "float32", **kw) -> SPHSimulation:
        """From the ``[sph]`` table of scene file ``path`` (SceneError on bad keys/values)."""
        return cls(SPHConfig.from_table(d, path), device=device, precision=precision, **kw)

    # --- stepping -----------------------------------------------------------------
    def _enqueue(self, p, uniforms):
        return p.enqueue(self.device.queue, self.state_, uniforms, self.local_size)

    def step(self, nsteps: int = 1) -> None:
        st, q = self.state_, self.device.queue
        for _ in range(nsteps):
            u = StepUniforms(dt=self.dt, time=self.time, step=self.steps)
            every = self.config.shepard_every
            if every and self.steps and self.steps % every == 0:
                self.grid.update(st, SHEPARD_SORTED)
                self.pack.perm = self.integrate.perm = self._identity
                self._enqueue(self.shepard, u)
                st.swap(self.shepard.writes)
            else:
                self.grid.update(st, ())
                self.pack.perm = self.integrate.perm = self.grid.permutation
            self._enqueue(self.pack, u)
            self._enqueue(self.forces, u)
            for r in self.reduce:
                self._enqueue(r, u)
            self.integrate.euler = self.steps % self.config.verlet_euler_every == 0
            self.integrate.dt_prev = self.dt
            self._enqueue(self.integrate, u)
            st.swap(self.integrate.writes)
            cl.enqueue_copy(q, self._dt_host, st.scratch["dt"])   # blocking: waits for the step
            dt = float(self._dt_host[0])
            if not (dt > 0 and math.isfinite(dt)):
                self._raise_nonfinite()
            self.dt = dt
            self.time += dt
            self.steps += 1

    def run(self, t_end: float | None = None, interval: float | None = None, callback=None):
        """Step until ``t_end``; every ``interval`` call ``callback(self)`` (also at the
        start). Returns the sample times and surge-front positions."""
        t_end = self.config.t_end if t_end is None else t_end
        interval = self.config.output_interval if interval is None else interval
        times, fronts = [], []

        def sample():
            diag = self.diagnostics()
            times.append(self.time)
            fronts.append(diag["surge_front"])
            if callback:
                callback(self, diag)

        sample()
        next_sample = interval
        while self.time < t_end - 1e-12:
            self.step()
            if self.time >= next_sample - 1e-12:
                sample()
                while next_sample <= self.time + 1e-12:
                    next_sample += interval
        return np.array(times), np.array(fronts)

    # --- reading back ---------------------------------------------------------------
    def summation_density(self, shepard: bool = False) -> np.ndarray:
        """sum_j m W_ij for every particle (id order), from the current positions;
        with ``shepard`` the Shepard-normalised value for fluid particles. Leaves the
        state unchanged (the pass writes the density pair's dst, which is not swapped)."""
        if shepard not in self._summation:
            p = SPHDensity(defines={**self.params.defines(), **self.grid.defines(),
                                    "SHEPARD": shepard}, table=self.table,
                           n_fluid=self.n_fluid, grid=self.grid)
            p.build(self.device.context, self.precision)
            self._summation[shepard] = p
        st = self.state_
        self.grid.update(st)
        self._enqueue(self._summation[shepard], StepUniforms(self.dt, self.time, self.steps))
        out = np.empty(self.n, dtype=self.real)
        cl.enqueue_copy(self.device.queue, out, st.dst("density"))
        return out[np.argsort(st.download("id"), kind="stable")]

    def state(self) -> dict[str, np.ndarray]:
        """position, velocity, velocity_prev (n,3), density, density_prev, pressure (n,),
        fluid (n, bool), in id order (fluid first)."""
        raw = self.state_.download_all()
        order = np.argsort(raw["id"], kind="stable")
        out = {k: raw[k][order] for k in ("position", "velocity", "density", "velocity_prev",
                                           "density_prev")}
        out["pressure"] = self.params.pressure(out["density"])
        out["fluid"] = np.arange(self.n) < self.n_fluid
        return out

    def diagnostics(self, state: dict | None = None) -> dict:
        """live, kinetic energy [J (2D: J/m)], surge front x [m], max |rho/rho0 - 1|,
        fluid particles outside the grid box (clamped) and outside the tank walls."""
        s = state or self.state()
        self.check_finite(s)
        f = s["fluid"]
        x, v, rho = s["position"][f], s["velocity"][f], s["density"][f]
        p = self.params
        lo, hi = self.scene.tank_lo, self.scene.tank_hi
        d = self.config.dim
        in_tank = np.all((x[:, :d] > lo[:d]) & ((x[:, :d] < hi[:d]) | (np.arange(d) == 1)), axis=1)
        return {
            "time": self.time, "step": self.steps, "dt": self.dt,
            "live": int(np.count_nonzero(np.all(np.isfinite(x), axis=1))),
            "kinetic_energy": float(0.5 * p.mass * np.sum(v.astype(np.float64) ** 2)),
            "surge_front": float(np.max(x[:, 0])) if len(x) else 0.0,
            "max_density_error": float(np.max(np.abs(rho / p.rho0 - 1.0))) if len(x) else 0.0,
            "outside": self.grid.outside(x),
            "left_tank": int(np.count_nonzero(~in_tank)),
        }

    def check_finite(self, s: dict) -> None:
        for name in ("position", "velocity", "density"):
            a = s[name].reshape(self.n, -1)
            bad = ~np.all(np.isfinite(a), axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                raise NumericalError(f"SPH step {self.steps}: non-finite {name} of particle {i}",
                                     step=self.steps, index=i, attribute=name)

    def _raise_nonfinite(self):
        self.check_finite(self.state())
        raise NumericalError(f"SPH step {self.steps}: time step {self._dt_host[0]!r} "
                             "(non-finite acceleration or density rate)", step=self.steps)


def run_scene(table: dict, path: str, out_dir: str, device: Device | None = None,
              precision: str = "float32", callback=None) -> dict:
    """Run the ``[sph]`` table of scene ``path`` to its t_end; for a dam break write
    ``surge_front.csv`` and ``surge_front.png`` into ``out_dir``. ``callback(sim, diag)``
    is called every output interval. Returns the final diagnostics and file paths."""
    import os

    from streamsim.families.sph.surge import write_surge_front

    sim = SPHSimulation.from_dict(table, path, device=device, precision=precision)
    times, fronts = sim.run(callback=callback)
    out = {"diagnostics": sim.diagnostics(), "files": []}
    if sim.config.kind == "dambreak":
        csv = os.path.join(out_dir, "surge_front.csv")
        png = os.path.join(out_dir, "surge_front.png")
        write_surge_front(csv, png, times, fronts, a=sim.config.fluid_size[0],
                          g=abs(sim.config.gravity[1]) or 9.81,
                          tank_length=sim.scene.tank_hi[0])
        out["files"] = [csv, png]
    return out
