"""``streamsim bench sweep``: sweep throughput and the overhead per point against a plain run.

The problem: one small particles scene (gravity, linear drag, a ground plane, a box
of ``--particles`` random particles, ``--steps`` steps), one point per seed
(``--points`` seeds), so every point does the same work.

* **Throughput**: for each worker count (default 1 and 2) a fresh output folder and
  ``run_sweep`` with a LocalCluster of that many workers (PoCL threads per worker =
  cores // workers, as `streamsim sweep` sizes them). Points per hour over the whole
  command (cluster start and close, resolution, points, summary, plots) and over the
  points phase alone; the median of the points' own wall times (``run_scene`` in
  the worker).
* **Plain runs** of the same resolved scenes (``--baseline`` of them): `streamsim run`
  as a new process per point, what a shell loop pays (interpreter, imports, device,
  kernels from the cache, the run, its files), with PoCL's default thread count; and
  ``run_scene`` in this process with the device and kernels warm (the first, cold run
  untimed): the run itself.
* **Overhead per point** of a sweep: with one worker, the points phase per point minus
  the point's own wall time is what Dask (submit, schedule, return) and the point
  record cost; resolution and the summary (metrics read back from each point's files)
  per point; the cluster's start and close once per command.

Wall-clock medians only; nothing is asserted on them. On a shared machine run it idle:
the numbers are only as quiet as the machine. Writes sweep_scale.json and
sweep_scale.md into ``--out``.
"""
from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from streamsim.bench.common import environment, log, md_table, sig
from streamsim.run.outputs import atomic_write_text, write_json

SCENE = """\
description = "bench sweep: {particles} particles under gravity and drag over a ground plane"
seed = 0
[particles]
count = {particles}
layout = "random_box"
min = [-1.0, 0.1, -1.0]
max = [1.0, 2.0, 1.0]
velocity_spread = 1.0
[time]
dt = 0.002
steps = {steps}
[[forces]]
type = "gravity"
[[forces]]
type = "linear_drag"
k = 0.1
[[boundaries]]
type = "plane"
restitution = 0.5
[output]
every = {every}
"""

SWEEP = """\
description = "bench sweep: {points} seeds of one scene"
scene = "scene.toml"
seeds = {{start = 0, stop = {points}}}

[[metrics]]
of = "kinetic_energy"

[[metrics]]
of = "wall_time"
"""


LABELS = {
    "plain_process_s": "plain `streamsim run`, a new process per point",
    "plain_in_process_s": "run_scene in one process (warm device): the run itself",
    "sweep_points_phase_per_point_s": "sweep: points phase / points",
    "sweep_point_own_s": "sweep: median point inside its worker (run_scene)",
    "dask_and_record_per_point_s": "sweep: Dask + point record, per point",
    "resolution_per_point_s": "sweep: scene resolution, per point",
    "summary_and_plots_per_point_s": "sweep: summary.csv (metrics) + plots, per point",
    "cluster_start_s": "sweep: LocalCluster start (once)",
    "cluster_close_s": "sweep: LocalCluster close (once)",
    "whole_sweep_per_point_s": "sweep: the whole command / points",
}


def _median(xs):
    return statistics.median(xs) if xs else None


def run(out, quick: bool = False, points: int | None = None, workers=None,
        particles: int | None = None, steps: int | None = None,
        baseline: int | None = None) -> dict:
    from streamsim.run.runner import RunOptions, run_scene
    from streamsim.sweeps.execute import run_sweep, usable_cores
    from streamsim.sweeps.spec import load_sweep, resolve_points, scene_toml

    points = points or (4 if quick else 48)
    particles = particles or (4096 if quick else 65536)
    steps = steps or (20 if quick else 500)
    baseline = min(baseline or (2 if quick else 5), points)
    cores = usable_cores()
    counts = [w for w in (workers or [1, 2]) if w <= cores]
    skipped = [w for w in (workers or [1, 2]) if w > cores]
    out = Path(out)
    work = out / "sweep_scale"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    atomic_write_text(work / "scene.toml", SCENE.format(particles=particles, steps=steps,
                                                        every=max(steps // 2, 1)))
    sweep_file = work / "sweep.toml"
    atomic_write_text(sweep_file, SWEEP.format(points=points))
    log(f"bench sweep: {points} points of {particles} particles x {steps} steps; workers "
        f"{counts} on {cores} cores; {baseline} plain runs")

    throughput = []
    for w in counts:
        folder = work / f"workers_{w}"
        clock = {}
        t0 = time.perf_counter()
        rows = run_sweep(sweep_file, folder, workers=w, quiet=True, plots=True, timings=clock)
        wall = time.perf_counter() - t0
        bad = [r for r in rows if r["status"] != "finished"]
        if bad:
            from streamsim.errors import StreamsimError
            raise StreamsimError(f"bench sweep: point {bad[0]['point']} {bad[0]['status']}: "
                                 f"{bad[0]['message']}")
        own = [float(r["wall_s"]) for r in rows]
        throughput.append({
            "workers": w, "pocl_threads": max(1, cores // w), "points": len(rows),
            "wall_s": wall, "points_s": clock["points_s"],
            "points_per_hour": 3600.0 * len(rows) / wall,
            "points_per_hour_points_phase": 3600.0 * len(rows) / clock["points_s"],
            "point_wall_s_median": _median(own), "phases": clock})
        log(f"bench sweep: {w} worker(s): {len(rows)} points in {wall:.2f} s")

    # plain runs of the same resolved scenes
    scenes = []
    for p in resolve_points(load_sweep(sweep_file))[:baseline]:
        path = work / "plain" / f"{p.id}.toml"
        atomic_write_text(path, scene_toml(p.data))
        scenes.append(path)
    process_s = []
    env = {k: v for k, v in os.environ.items()
           if k not in ("POCL_MAX_PTHREAD_COUNT", "POCL_CPU_MAX_CU_COUNT")}
    for path in scenes:
        with tempfile.TemporaryDirectory(dir=work) as tmp:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "streamsim.cli", "run", str(path), "--out",
                            str(Path(tmp) / "run"), "--quiet"], check=True, env=env)
            process_s.append(time.perf_counter() - t0)
    inproc_s = []
    for i, path in enumerate([scenes[0], *scenes]):
        with tempfile.TemporaryDirectory(dir=work) as tmp:
            t0 = time.perf_counter()
            run_scene(path, Path(tmp) / "run", RunOptions(), quiet=True, log=lambda m: None)
            if i:                                  # the first run (cold device) untimed
                inproc_s.append(time.perf_counter() - t0)

    one = next((t for t in throughput if t["workers"] == 1), None)
    overhead = {"plain_process_s": _median(process_s), "plain_in_process_s": _median(inproc_s)}
    if one is not None:
        n = one["points"]
        per = one["points_s"] / n
        overhead.update(
            sweep_points_phase_per_point_s=per,
            sweep_point_own_s=one["point_wall_s_median"],
            dask_and_record_per_point_s=per - one["point_wall_s_median"],
            resolution_per_point_s=one["phases"]["resolve_s"] / n,
            summary_and_plots_per_point_s=(one["phases"]["summary_s"]
                                           + one["phases"].get("plots_s", 0.0)) / n,
            cluster_start_s=one["phases"]["cluster_start_s"],
            cluster_close_s=one["phases"]["cluster_close_s"],
            whole_sweep_per_point_s=one["wall_s"] / n)

    t_rows = [[t["workers"], t["pocl_threads"], t["points"], sig(t["wall_s"]),
               f"{t['points_per_hour']:,.0f}", f"{t['points_per_hour_points_phase']:,.0f}",
               sig(t["point_wall_s_median"]), sig(t["phases"]["cluster_start_s"])]
              for t in throughput]
    o_rows = [[LABELS[k], sig(v)] for k, v in overhead.items()]
    skip = f"; skipped (more workers than cores): {skipped}" if skipped else ""
    lines = ["## streamsim bench sweep", "",
             (f"{points} points (seeds) of {particles} particles x {steps} steps, {cores} "
             f"cores{skip}."), "",
             md_table(["workers", "PoCL threads each", "points", "wall s",
                       "points/hour (whole command)", "points/hour (points phase)",
                       "median point s (in its worker)", "cluster start s"], t_rows), "",
             f"Seconds (plain runs: median of {len(process_s)}; the sweep's: with 1 worker):",
             "", md_table(["what", "s"], o_rows)]
    text = "\n".join(lines)
    result = {"benchmark": "sweep", "quick": quick, "points": points, "particles": particles,
              "steps": steps, "cores": cores, "skipped_workers": skipped,
              "throughput": throughput, "overhead": overhead,
              "plain_process_samples_s": process_s, "plain_in_process_samples_s": inproc_s,
              "environment": environment(), "table": text}
    write_json(out / "sweep_scale.json", result)
    atomic_write_text(out / "sweep_scale.md", text + "\n")
    print(text)
    return result

