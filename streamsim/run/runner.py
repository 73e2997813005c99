"""A batch run: the loop behind ``streamsim run``.

Steps the simulation in chunks between events (diagnostics, snapshots,
frames); at each snapshot the state is checked for NaN/Inf before it is
written, so the last snapshot on disk is always a good one. Every file is
written atomically (outputs.py). ``--resume`` reloads the run's own copy of
the scene and options from the output folder and the last snapshot, and
continues bit for bit as the uninterrupted run would have.
"""
from __future__ import annotations

import dataclasses
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from streamsim import __version__
from streamsim.core.diagnostics import BASE_COLUMNS, base_diagnostics
from streamsim.core.scene import Scene, load_scene, scene_from_dict
from streamsim.core.simulation import Simulation
from streamsim.core.stability import check_scene_dt
from streamsim.errors import NumericalError, SceneError
from streamsim.run.outputs import read_csv, read_json, read_npz, write_csv, write_json, write_npz

SNAPSHOT_DIR = "snapshots"


@dataclass
class RunOptions:
    steps: int | None = None
    dt: float | None = None
    backend: str = "opencl"
    precision: str | None = None
    device: str | None = None
    seed: int | None = None
    render: bool = False
    video: str | None = None
    width: int | None = None
    height: int | None = None
    inject_nan: tuple[int, int] | None = None   # (step, particle): a test aid, see docs/SCENES.md
    allow_unstable: bool = False                # the pre-run dt check warns instead of refusing


def apply_overrides(scene: Scene, opts: RunOptions) -> Scene:
    changes = {}
    if opts.dt is not None and scene.time is not None:
        if not opts.dt > 0:
            raise SceneError(f"--dt: must be > 0, got {opts.dt}")
        changes["time"] = dataclasses.replace(scene.time, dt=opts.dt)
    if opts.steps is not None and opts.steps < 0:
        raise SceneError(f"--steps: must be >= 0, got {opts.steps}")
    if opts.steps is not None and scene.time is not None:
        t = changes.get("time", scene.time)
        changes["time"] = dataclasses.replace(t, steps=opts.steps)
    if opts.seed is not None:
        if opts.seed < 0:
            raise SceneError(f"--seed: must be >= 0, got {opts.seed}")
        changes["seed"] = opts.seed
    if opts.precision is not None:
        changes["precision"] = opts.precision
    return scene.replace(**changes) if changes else scene


def snapshot_name(step: int) -> str:
    return f"snap_{step:08d}.npz"


def last_snapshot(out: Path) -> Path | None:
    snaps = sorted((out / SNAPSHOT_DIR).glob("snap_*.npz"))
    return snaps[-1] if snaps else None


def library_versions() -> dict:
    import pyopencl
    versions = {"streamsim": __version__, "python": platform.python_version(),
                "numpy": np.__version__, "pyopencl": pyopencl.VERSION_TEXT}
    try:
        from importlib.metadata import version
        versions["pocl-binary-distribution"] = version("pocl-binary-distribution")
    except Exception:  # noqa: BLE001 - optional package
        pass
    return versions


class Progress:
    """A tqdm bar on a terminal; plain lines (every ~10%) in a log."""

    def __init__(self, total: int, initial: int, quiet: bool, log, unit: str = "step"):
        self.total, self.done, self.log, self.bar = total, initial, log, None
        self.unit = unit
        self.quiet = quiet
        self.next_line = initial + max(1, total // 10)
        self.t0 = time.perf_counter()
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=initial, unit=unit, file=sys.stderr,
                            dynamic_ncols=True)

    def update(self, n: int, **info) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            if info:
                self.bar.set_postfix(info, refresh=False)
        elif not self.quiet and (self.done >= self.next_line or self.done == self.total):
            rate = self.done / max(time.perf_counter() - self.t0, 1e-9)
            self.log(f"{self.unit} {self.done}/{self.total} "
                     f"({100 * self.done / max(self.total, 1):.0f}%), {rate:.1f} {self.unit}s/s")
            self.next_line = self.done + max(1, self.total // 10)

    def close(self):
        if self.bar is not None:
            self.bar.close()


@dataclass
class Run:
    scene: Scene
    out: Path
    opts: RunOptions
    quiet: bool = False
    log: object = print
    rows: list = field(default_factory=list)

    def _columns(self) -> list[str]:
        extra = self.sim.plan.extra_diagnostics
        return BASE_COLUMNS + (list(extra.columns) if extra is not None else [])

    def diagnostics_row(self, arrays) -> dict:
        sim = self.sim
        row = base_diagnostics(arrays, sim.particle_mass, sim.steps_done, sim.time)
        extra = sim.plan.extra_diagnostics
        if extra is not None:
            row.update(extra(sim, arrays))
        return row

    def build(self) -> None:
        """Make the simulation (device checks, compile); nothing is written yet."""
        self.sim = Simulation(self.scene, backend=self.opts.backend, precision=self.opts.precision,
                              device=self.opts.device)

    def start(self, resume: bool) -> None:
        self.snapshots = self.out / SNAPSHOT_DIR
        if resume:
            snap = last_snapshot(self.out)
            if snap is None:
                raise SceneError(f"{self.out}: nothing to resume (no snapshot in {SNAPSHOT_DIR}/)")
            data = read_npz(snap)
            self.sim.restore(data, int(data["step"]))
            self.rows = [r for r in read_csv(self.out / "diagnostics.csv")
                         if int(r["step"]) <= self.sim.steps_done] \
                if (self.out / "diagnostics.csv").exists() else []
            self.log(f"resuming from {snap.name} (step {self.sim.steps_done})")
        else:
            self.snapshots.mkdir(parents=True, exist_ok=True)
            arrays = self.sim.state()
            self.sim.check_finite(arrays)
            self.write_snapshot(arrays)
            self.rows = [self.diagnostics_row(arrays)]
            self.write_diagnostics()

    def write_snapshot(self, arrays) -> None:
        saved = {k: v for k, v in arrays.items() if k in self.sim.plan_attribute_names()}
        write_npz(self.snapshots / snapshot_name(self.sim.steps_done), saved,
                  step=self.sim.steps_done, time=self.sim.time)

    def write_diagnostics(self) -> None:
        write_csv(self.out / "diagnostics.csv", self._columns(), self.rows)

    def execute(self, renderer=None) -> dict:
        sim, scene = self.sim, self.scene
        total = scene.time.steps
        every = scene.output.every
        diag_every = scene.output.diagnostics_every or every
        render_every = renderer.every if renderer is not None else 0
        progress = Progress(total, sim.steps_done, self.quiet, self.log)
        t_sim = 0.0
        t0 = time.perf_counter()
        try:
            if renderer is not None and sim.steps_done % render_every == 0:
                renderer.frame(sim)
            while sim.steps_done < total:
                k = sim.steps_done
                nxt = min(total, (k // every + 1) * every, (k // diag_every + 1) * diag_every)
                if render_every:
                    nxt = min(nxt, (k // render_every + 1) * render_every)
                if self.opts.inject_nan and k < self.opts.inject_nan[0] <= nxt:
                    nxt = self.opts.inject_nan[0]
                ts = time.perf_counter()
                sim.step(nxt - k)
                sim.finish()
                t_sim += time.perf_counter() - ts
                if self.opts.inject_nan and sim.steps_done == self.opts.inject_nan[0]:
                    self._inject_nan(self.opts.inject_nan[1])
                progress.update(nxt - k)
                at_snapshot = sim.steps_done % every == 0 or sim.steps_done == total
                at_diag = sim.steps_done % diag_every == 0 or sim.steps_done == total
                if at_snapshot or at_diag:
                    arrays = sim.state()
                    if at_snapshot:
                        sim.check_finite(arrays)          # before writing: keep the last good one
                        self.write_snapshot(arrays)
                    if at_diag:
                        self.rows.append(self.diagnostics_row(arrays))
                        self.write_diagnostics()
                if renderer is not None and sim.steps_done % render_every == 0:
                    renderer.frame(sim)
        finally:
            progress.close()
        wall = time.perf_counter() - t0
        arrays = sim.state()
        sim.check_finite(arrays)
        write_npz(self.out / "final.npz", arrays, step=sim.steps_done, time=sim.time)
        return {"wall_s": wall, "simulate_s": t_sim}

    def _inject_nan(self, index: int) -> None:
        arrays = self.sim.state()
        pos = arrays["position"]
        pos[index % len(pos), 0] = np.nan
        self.sim.restore({k: v for k, v in arrays.items()}, self.sim.steps_done)


def run_json(run: Run, status: str, timings: dict | None, renderer=None) -> dict:
    sim = run.sim
    info = {"status": status, "scene_file": run.scene.path, "scene": run.scene.to_dict(),
            "options": dataclasses.asdict(run.opts),
            "backend": sim.backend_name, "precision": sim.precision, "particles": sim.n,
            "steps_done": sim.steps_done, "time": sim.time,
            "device": dataclasses.asdict(sim.device.info) if sim.device else None,
            "versions": library_versions(), "plan": sim.describe_plan()}
    if timings:
        done = max(sim.steps_done - timings.get("first_step", 0), 0)
        info.update(wall_s=timings["wall_s"], simulate_s=timings["simulate_s"],
                    steps_per_s=done / timings["simulate_s"] if timings["simulate_s"] > 0 else None)
    if renderer is not None:
        info["render"] = renderer.summary()
    return info


def run_scene(scene_path, out, opts: RunOptions, resume: bool = False, quiet: bool = False,
              log=print) -> dict:
    """Run (or resume) a scene into ``out``; returns run.json's content."""
    out = Path(out)
    if resume:
        meta = read_json(out / "run.json") if (out / "run.json").exists() else None
        if meta is None or not (out / "scene.toml").exists():
            raise SceneError(f"{out}: not a streamsim output folder (no run.json / scene.toml)")
        saved = RunOptions(**{k: (tuple(v) if isinstance(v, list) else v)
                              for k, v in meta["options"].items()})
        if opts.steps is not None:
            saved.steps = opts.steps
        opts = saved
        scene = apply_overrides(load_scene(out / "scene.toml"), opts)
        scene = scene.replace(path=meta["scene_file"])
    else:
        src = Path(scene_path)
        scene = apply_overrides(load_scene(src), opts)
    # The pre-run dt check (streamsim/core/stability.py): an unstable step is refused (exit 2)
    # with the dt to use, before anything is built or written; --allow-unstable warns instead.
    for warning in check_scene_dt(scene, strict=not opts.allow_unstable):
        log(f"warning: {warning}")
    if not resume:
        out.mkdir(parents=True, exist_ok=True)
        from streamsim.run.outputs import atomic_write_text
        atomic_write_text(out / "scene.toml", src.read_text())
    run = Run(scene, out, opts, quiet=quiet, log=log)
    if scene.sph is not None:
        from streamsim.families.sph.job import run_sph
        if opts.render or opts.video:
            raise SceneError(f"{scene.path}: --render: SPH scenes are not rendered yet")
        return run_sph(run, resume, library_versions())
    run.build()
    renderer = None
    if opts.render or opts.video:     # before anything is written: a missing EGL leaves no debris
        from streamsim.render.job import RenderJob
        renderer = RenderJob.for_run(run)
    run.start(resume)
    first_step = run.sim.steps_done
    write_json(out / "run.json", run_json(run, "running", None))
    try:
        timings = run.execute(renderer)
    except NumericalError as exc:
        write_json(out / "run.json", run_json(run, f"failed: {exc}", None))
        raise
    timings["first_step"] = first_step
    if renderer is not None:
        renderer.finish()
    info = run_json(run, "finished", timings, renderer)
    write_json(out / "run.json", info)
    return info
