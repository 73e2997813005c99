"""How much of a fountain run goes to rendering: 2^18 particles, 200 steps, one 512 x 512
frame every 10 steps (21 frames with the one at the start), timed with and without
rendering in the same process, on the same Simulation (kernels built and a frame drawn
before the clock starts). Two phases: from step 0 (the emitter is still filling up:
~50k particles alive at step 200) and from the steady state at step 1000 (all alive).
Median of ``--repeats``; each repeat restores the same state.

    python bench/render.py [--repeats 3] [--steps 200] [--every 10] [--size 512]

What limits it, on a machine without a GPU (Mesa llvmpipe: GL on the CPU cores):

* **draw** (``FrameRenderer.render``): llvmpipe does the vertex shader and point setup
  of every one of the n points (dead ones are dropped in the vertex shader, after the
  fetch), so there is a per-point floor that the size of the image does not change (the
  "draw floor" rows: the same packed state drawn at 64 x 64 and at the run's size).
  Above it the cost grows with the sprites' pixel area: the impostor's ``discard`` and
  ``gl_FragDepth`` turn off early depth rejection, so every covered pixel of every
  sprite is shaded. Texture upload (4 MiB) and read-back are a few ms of it.
* **write**: PNG encoding (zlib, through imageio/Pillow) of each frame, single-threaded:
  tens of ms per 512 x 512 frame, comparable to the draw of a sparse frame.
* **pack** and **download** (the ``pack_render`` kernel and 4 MiB to the host) are ~1-3
  ms: the stream pass is not what costs.
* Rendering and simulating share the same 2 CPU cores here (PoCL and llvmpipe both use
  all of them), so they do not overlap. With a GPU driver the draw becomes negligible
  and PNG encoding is what remains.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from streamsim.core.scene import load_scene
from streamsim.core.simulation import Simulation
from streamsim.render.job import STAGES, RenderJob
from streamsim.run.runner import RunOptions


def make_job(sim, out: Path, size: int) -> RenderJob:
    run = SimpleNamespace(scene=sim.scene, sim=sim, out=out, quiet=True, log=print,
                          opts=RunOptions(render=True, width=size, height=size))
    return RenderJob.for_run(run)


def timed(sim, state, start: int, steps: int, every: int, job: RenderJob | None) -> dict:
    """One run of ``steps`` from ``state``: frames at every multiple of ``every``."""
    sim.restore(state, start)
    sim.finish()
    t_sim = 0.0
    t0 = time.perf_counter()
    if job is not None:
        job.frame(sim)
    for _ in range(steps // every):
        ts = time.perf_counter()
        sim.step(every)
        sim.finish()
        t_sim += time.perf_counter() - ts
        if job is not None:
            job.frame(sim)
    wall = time.perf_counter() - t0
    out = {"wall": wall, "simulate": t_sim}
    if job is not None:
        out.update({k: job.seconds[k] for k in STAGES})
        out["render"] = sum(job.seconds[k] for k in STAGES)
        out["frames"] = job.frames
    return out


def draw_floor(job: RenderJob, sim, sizes, repeats: int = 5) -> dict:
    """Median draw seconds of the current packed state at each image size."""
    from streamsim.render.renderer import FrameRenderer

    rgba, normals, _, _ = job._pack_opencl(sim)
    out = {}
    for size in sizes:
        r = FrameRenderer(size, size, camera=job.renderer.camera, light=job.renderer.light,
                          colour_by=job.renderer.colour_by,
                          colour_range=job.renderer.colour_range, radius=job.renderer.radius,
                          planes=job.renderer.planes,
                          spheres=[(c, rad, inside) for c, rad, inside in job.renderer.spheres],
                          ctx=job.renderer.ctx)
        r.render(rgba, normals)                                   # warm-up
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            r.render(rgba, normals)
            times.append(time.perf_counter() - t)
        r.release()
        out[size] = statistics.median(times)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--steady-from", type=int, default=1000,
                    help="step of the steady-state phase's start (0: skip that phase)")
    args = ap.parse_args()

    scene = load_scene("fountain")
    sim = Simulation(scene)
    phases = [("from step 0", 0, sim.state())]
    if args.steady_from:
        sim.step(args.steady_from)
        sim.finish()
        phases.append((f"from step {args.steady_from}", args.steady_from, sim.state()))
    rows, floors = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, start, state in phases:
            warm = make_job(sim, Path(tmp), args.size)               # warm-up: not timed
            timed(sim, state, start, args.every, args.every, warm)
            warm.finish()
            plain, rendered = [], []
            for k in range(args.repeats):
                plain.append(timed(sim, state, start, args.steps, args.every, None))
                job = make_job(sim, Path(tmp), args.size)
                rendered.append(timed(sim, state, start, args.steps, args.every, job))
                if k < args.repeats - 1:
                    job.finish()
            floors = draw_floor(job, sim, sorted({64, args.size}))   # the last phase's wins
            job.finish()
            live = int(sim.state()["alive"].sum())
            med = {k: statistics.median(r[k] for r in rendered) for k in rendered[0]}
            rows.append((label, live, statistics.median(r["wall"] for r in plain), med))

    dev = sim.device.info.name
    print(f"fountain, {sim.n} particles, {args.steps} steps, a {args.size}x{args.size} frame "
          f"every {args.every} steps ({rows[0][3]['frames']:.0f} frames); OpenCL: {dev}; "
          f"median of {args.repeats}\n")
    print("| phase | live at end | run without render (s) | run with render (s) | simulate (s) "
          "| render (s) | pack | download | draw | write | per frame (ms) | rendering share |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for label, live, plain, m in rows:
        print(f"| {label} | {live} | {plain:.2f} | {m['wall']:.2f} | {m['simulate']:.2f} "
              f"| {m['render']:.2f} | {m['pack']:.3f} | {m['download']:.3f} | {m['draw']:.2f} "
              f"| {m['write']:.2f} | {1e3 * m['render'] / m['frames']:.0f} "
              f"| {100 * m['render'] / m['wall']:.0f}% |")
    if floors:
        print(f"\ndraw only, the state at the end of the last phase ({rows[-1][1]} live), "
              f"median of 5: " + ", ".join(f"{s}x{s}: {1e3 * t:.0f} ms" for s, t in floors.items()))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
