"""``streamsim run`` for SPH scenes (an ``[sph]`` table): the same outputs and
guarantees as every other run, over the SPH driver's own adaptive time step.

* diagnostics.csv: a row every ``sph.output_interval`` of simulated time;
* snapshots/ every ``output.every`` steps (state in particle-id order, plus
  time, step and the previous dt the Verlet scheme needs), each checked for
  NaN/Inf before it is written;
* final.npz, run.json, and for a dam break surge_front.csv and surge_front.png;
* ``--resume``: the snapshot is uploaded in id order; the grid sort orders by
  (cell, id) whatever the previous order, so the continued run is bitwise the
  uninterrupted one (tested);
* ``--steps N`` caps the number of steps (the run otherwise ends at sph.t_end);
  ``--dt`` is refused: SPH chooses its own time step.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from streamsim.core.device import get_device
from streamsim.errors import NumericalError, SceneError
from streamsim.families.sph.simulation import SPHSimulation
from streamsim.families.sph.surge import write_surge_front
from streamsim.run.outputs import read_csv, read_npz, write_csv, write_json, write_npz

COLUMNS = ["step", "time", "dt", "live", "kinetic_energy", "surge_front", "max_density_error",
           "outside", "left_tank"]
SAVED = ("position", "velocity", "density", "velocity_prev", "density_prev")


def _snapshot(sim: SPHSimulation, path: Path) -> None:
    s = sim.state()
    sim.check_finite(s)                    # before writing: the last snapshot stays good
    write_npz(path, {k: s[k] for k in SAVED}, step=sim.steps, time=sim.time, dt=sim.dt)


def _restore(sim: SPHSimulation, data: dict) -> None:
    st = sim.state_
    for k in SAVED:
        st.upload(k, data[k])
    st.upload("id", np.arange(sim.n, dtype=np.uint32))
    sim.steps, sim.time, sim.dt = int(data["step"]), float(data["time"]), float(data["dt"])


def run_sph(run, resume: bool, versions: dict) -> dict:
    """Run ``run.scene`` (with an [sph] table) into ``run.out``; returns run.json's content."""
    scene, opts, out = run.scene, run.opts, run.out
    if opts.backend != "opencl":
        raise SceneError(f"{scene.path}: --backend {opts.backend}: SPH runs on OpenCL; its numpy "
                         "reference (streamsim/families/sph/reference.py) serves the tests")
    if opts.dt is not None:
        raise SceneError(f"{scene.path}: --dt: SPH chooses its own time step (sph.cfl)")
    device = get_device(opts.device)
    sim = SPHSimulation.from_dict(scene.sph, scene.path, device=device,
                                  precision=opts.precision or scene.precision)
    snaps = out / "snapshots"
    snaps.mkdir(parents=True, exist_ok=True)
    every = scene.output.every
    interval = sim.config.output_interval
    rows: list[dict] = []
    if resume:
        found = sorted(snaps.glob("snap_*.npz"))
        if not found:
            raise SceneError(f"{out}: nothing to resume (no snapshot in snapshots/)")
        _restore(sim, read_npz(found[-1]))
        rows = [r for r in read_csv(out / "diagnostics.csv") if int(r["step"]) <= sim.steps]
        run.log(f"resuming from {found[-1].name} (step {sim.steps}, t = {sim.time:.6g} s)")
    else:
        _snapshot(sim, snaps / f"snap_{0:08d}.npz")
    cap = opts.steps if opts.steps is not None else None
    t_end = sim.config.t_end
    next_sample = (int(sim.time / interval + 1e-9) + 1) * interval
    if not rows:
        rows.append(sim.diagnostics())
    first = sim.steps
    from streamsim.run.runner import Progress
    progress = Progress(cap if cap is not None else int(round(t_end / interval)), 0, run.quiet,
                        run.log, unit="step" if cap is not None else "sample")
    status = "finished"
    t0 = time.perf_counter()
    try:
        while sim.time < t_end - 1e-12 and (cap is None or sim.steps < cap):
            sim.step()
            if cap is not None:
                progress.update(1)
            if sim.time >= next_sample - 1e-12 or sim.time >= t_end - 1e-12:
                rows.append(sim.diagnostics())          # raises NumericalError on NaN/Inf
                write_csv(out / "diagnostics.csv", COLUMNS, rows)
                while next_sample <= sim.time + 1e-12:
                    next_sample += interval
                    if cap is None:
                        progress.update(1)
            if sim.steps % every == 0:
                _snapshot(sim, snaps / f"snap_{sim.steps:08d}.npz")
        if int(rows[-1]["step"]) != sim.steps:          # stopped by --steps between samples
            rows.append(sim.diagnostics())
    except NumericalError as exc:
        status = f"failed: {exc}"
        raise
    finally:
        progress.close()
        wall = time.perf_counter() - t0
        write_csv(out / "diagnostics.csv", COLUMNS, rows)
        info = {"status": status, "options": dataclasses.asdict(opts),
                "scene_file": scene.path, "scene": scene.to_dict(), "family": "sph",
                "backend": "opencl", "precision": sim.precision, "particles": sim.n,
                "fluid_particles": sim.n_fluid, "steps_done": sim.steps, "time": sim.time,
                "device": device.info.describe(), "versions": versions, "wall_s": wall,
                "steps_per_s": (sim.steps - first) / wall if wall > 0 else None,
                "grid_passes": sim.grid.passes()}
        write_json(out / "run.json", info)
    s = sim.state()
    sim.check_finite(s)
    write_npz(out / "final.npz", s, step=sim.steps, time=sim.time, dt=sim.dt)
    if sim.config.kind == "dambreak":
        times = np.array([float(r["time"]) for r in rows])
        fronts = np.array([float(r["surge_front"]) for r in rows])
        write_surge_front(out / "surge_front.csv", out / "surge_front.png", times, fronts,
                          a=sim.config.fluid_size[0], g=abs(sim.config.gravity[1]) or 9.81,
                          tank_length=sim.scene.tank_hi[0])
    return info


def describe_sph(scene, device_spec=None, precision=None) -> dict:
    """What ``streamsim plan`` shows for an SPH scene: the passes of one step (grid
    passes first, as SPHSimulation.step runs them), the buffers, the particle counts."""
    sim = SPHSimulation.from_dict(scene.sph, scene.path, device=get_device(device_spec),
                                  precision=precision or scene.precision)
    sim.step(1)                                  # builds the grid's passes
    passes = sim.grid.passes() + [p.describe() for p in (sim.pack, sim.forces, *sim.reduce,
                                                         sim.integrate)]
    buffers = [{"name": s.name, "components": s.components,
                "dtype": s.dtype(sim.precision).__name__,
                "role": "ping-pong" if s.pingpong else "constant",
                "bytes": (2 if s.pingpong else 1) * s.nbytes(sim.n, sim.precision)}
               for s in sim.state_.specs.values()]
    return {"scene": scene.path, "precision": sim.precision, "particles": sim.n,
            "integrator": "sph verlet (docs/SPH.md)", "passes": passes, "buffers": buffers,
            "bytes_per_particle_step": None, "notes": [
                f"{sim.n_fluid} fluid + {sim.n - sim.n_fluid} wall particles; "
                "time step from CFL, force and viscous limits, computed on the device"]}
