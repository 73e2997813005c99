"""Sweeps (streamsim/sweeps/): the sweep file and its errors, points and ids, metrics,
the summary and plots, and runs on Dask: a LocalCluster from the CLI (failures recorded,
resume, every point bitwise a plain `streamsim run`), the Kepler sweep against `bench
accuracy`, a dam-break point's surge-front error, and a scheduler and a worker started
as separate processes on 127.0.0.1 with the worker killed mid-point. Scenes are tiny;
every cluster and process a test starts is stopped in a finally block."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import rel

from streamsim.bench.sweep_scale import SCENE as SCALE_SCENE
from streamsim.cli import main
from streamsim.errors import SceneError
from streamsim.resources import SWEEP_DIR, bundled_scenes, bundled_sweeps
from streamsim.run.outputs import read_csv, read_json, read_npz
from streamsim.sweeps import metrics
from streamsim.sweeps.execute import usable_cores, worker_env, worker_layout
from streamsim.sweeps.spec import load_sweep, resolve_points, set_path, split_path
from streamsim.sweeps.summary import csv_text, plot_metrics

PNG = b"\x89PNG\r\n\x1a\n"

# 27 bodies on a 3x3x3 lattice whose centre body sits on a softened attractor: softening 0
# makes its acceleration 0/0 (a NaN at the first step: exit 3); a negative drag is refused.
LATTICE_SCENE = """\
description = "sweep test: 27 particles on a lattice around an attractor"
seed = 1
[particles]
count = 27
layout = "lattice"
min = [-1.5, -1.5, -1.5]
max = [1.5, 1.5, 1.5]
velocity_spread = 0.2
[time]
dt = 0.01
steps = 30
[[forces]]
type = "attractor"
position = [0.0, 0.0, 0.0]
strength = 1.0
softening = 0.3
[[forces]]
type = "linear_drag"
k = 0.1
[output]
every = 10
"""

LATTICE_SWEEP = """\
description = "softening x drag x seeds on the lattice scene"
scene = "lattice.toml"
steps = 40
seeds = [1, 2]

[parameters]
"forces[0].softening" = [0.3, 0.1, 0.0]
"forces[1].k" = [0.1, -1.0]

[[metrics]]
of = "kinetic_energy"

[[metrics]]
of = "kinetic_energy"
at = "max"

[[metrics]]
of = "live"
at = "min"

[[metrics]]
of = "wall_time"
"""


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def lattice_sweep(folder: Path, text: str = LATTICE_SWEEP) -> Path:
    write(folder, "lattice.toml", LATTICE_SCENE)
    return write(folder, "sweep.toml", text)


def sweep_cli(*args) -> int:
    return main(["sweep", *(str(a) for a in args)])


# --- key paths -------------------------------------------------------------------------------
def test_key_paths_reach_tables_and_array_items():
    assert split_path("forces[1].k") == ["forces", 1, "k"]
    assert split_path("integrator") == ["integrator"]
    data = {"forces": [{"type": "gravity"}, {"type": "linear_drag", "k": 0.1}]}
    set_path(data, "forces[1].k", 0.5)
    set_path(data, "output.every", 7)                  # a missing table is made
    set_path(data, "integrator", "leapfrog")
    assert data == {"forces": [{"type": "gravity"}, {"type": "linear_drag", "k": 0.5}],
                    "output": {"every": 7}, "integrator": "leapfrog"}
    with pytest.raises(ValueError, match=r"forces\[2\]: the base scene has 2"):
        set_path(data, "forces[2].k", 1.0)
    with pytest.raises(ValueError, match="boundaries: the base scene has no"):
        set_path(data, "boundaries[0].restitution", 1.0)
    with pytest.raises(ValueError, match="not a scene key path"):
        split_path("forces[x].k")


# --- the sweep file: one-line errors naming file and key -------------------------------------
BAD_SWEEPS = [
    ("combine = \"cross\"", None, "combine: must be one of grid, zip"),
    ("colour = 1", None, "colour: unknown key"),
    ("end_time = 1.0", None, "end_time: give steps or end_time, not both"),
    ("", ("\"forces[1].k\" = [0.1, -1.0]", "\"forces[1].k\" = 0.1"),
     "parameters.forces[1].k: must be a non-empty list of values"),
    ("", ("\"forces[1].k\" = [0.1, -1.0]", "\"forces[4].k\" = [0.1]"),
     "parameters.forces[4].k: forces[4]: the base scene has 2 such item(s)"),
    ("", ("\"forces[1].k\" = [0.1, -1.0]", "\"time.dtt\" = [0.1]"),
     "parameters.time.dtt: unknown key (known keys: dt, steps)"),
    ("combine = \"zip\"", None, "parameters: combine = \"zip\" needs value lists of one length"),
    ("", ("seeds = [1, 2]", "seeds = [1, -2]"), "seeds[1]: must be an integer >= 0"),
    ("", ("seeds = [1, 2]", "seeds = {start = 4, stop = 2}"), "seeds.stop: must exceed start"),
    ("", ("of = \"live\"", "of = \"pressure\""), ("metrics[2].of: no such column or metric "
     "'pressure' for a particles scene")),
    ("", ("of = \"live\"", "of = \"surge_front_error\""), ("metrics[2].at: surge_front_error is "
     "one number per run")),
    ("", ("of = \"wall_time\"", "of = \"energy_error\""), ("metrics[3].of: energy_error is "
     "defined for N-body scenes")),
    ("", ("scene = \"lattice.toml\"", "scene = \"nowhere.toml\""), "scene: no such scene"),
    ("log_axes = [\"dt\"]", None, "log_axes[0]: 'dt' is neither a parameter nor a metric"),
    ("[set]\n\"time.dt\" = -1.0", None, ("set: scene 'lattice.toml' with [set]: time.dt: must "
     "be > 0.0")),
]


@pytest.mark.parametrize("top,replace,message", BAD_SWEEPS)
def test_bad_sweep_files_name_the_file_and_key(tmp_path, capsys, top, replace, message):
    text = LATTICE_SWEEP
    if replace:
        text = text.replace(*replace)
    if top.startswith("["):
        text = text + "\n" + top + "\n"
    elif top:
        text = top + "\n" + text
    path = lattice_sweep(tmp_path, text)
    with pytest.raises(SceneError) as exc:
        resolve_points(load_sweep(path))
    assert str(exc.value).startswith(f"{path}: ")
    assert message in str(exc.value)
    assert sweep_cli(path, "--out", tmp_path / "out") == 2       # the CLI: exit 2, one line
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"streamsim: error: {exc.value}"]


def test_an_unknown_sweep_name_lists_the_bundled_ones(capsys):
    assert sweep_cli("no_such_sweep") == 2
    assert capsys.readouterr().err.strip() == (
        "streamsim: error: no_such_sweep: no such sweep file or bundled sweep (bundled: "
        "dambreak_convergence, fountain_scan, kepler_energy)")


def test_more_workers_than_cores_is_refused_and_the_default_is_one_thread_each():
    assert worker_layout(None, 2) == (2, 1)
    assert worker_layout(1, 2) == (1, 2)
    assert worker_layout(2, 8) == (2, 4)
    assert worker_layout(3, 8) == (3, 2)               # 3 x 2 <= 8: never oversubscribed
    with pytest.raises(SceneError, match="--workers: 3 workers would oversubscribe the 2"):
        worker_layout(3, 2)
    assert worker_env(2) == {"POCL_MAX_PTHREAD_COUNT": "2", "POCL_CPU_MAX_CU_COUNT": "2"}


# --- points and ids ---------------------------------------------------------------------------
def test_points_grid_zip_seeds_and_ids(tmp_path):
    sweep = load_sweep(lattice_sweep(tmp_path))
    points = resolve_points(sweep)
    assert len(points) == 3 * 2 * 2                    # softening x drag x seeds
    assert [(p.values["forces[0].softening"], p.values["forces[1].k"], p.seed)
            for p in points[:4]] == [(0.3, 0.1, 1), (0.3, 0.1, 2), (0.3, -1.0, 1),
                                     (0.3, -1.0, 2)]
    assert len({p.id for p in points}) == len(points)
    good = [p for p in points if not p.error]
    assert len(good) == 6 and all(p.scene.time.steps == 40 for p in good)
    bad = [p for p in points if p.error]
    assert all(p.values["forces[1].k"] == -1.0 for p in bad)
    assert all(f"{sweep.path}: point {p.id}: forces[1].k: must be >= 0.0, got -1.0" == p.error
               for p in bad)
    # the id depends on the resolved scene and options only: the same point from another
    # sweep file (zipped, other order, another folder) lands in the same place
    other = tmp_path / "other"
    other.mkdir()
    zipped = lattice_sweep(other, LATTICE_SWEEP.replace(
        "seeds = [1, 2]", "seeds = [2]\ncombine = \"zip\"").replace(
        "\"forces[0].softening\" = [0.3, 0.1, 0.0]\n\"forces[1].k\" = [0.1, -1.0]",
        "\"forces[1].k\" = [0.1]\n\"forces[0].softening\" = [0.3]"))
    (p2,) = resolve_points(load_sweep(zipped))
    assert p2.id == points[1].id
    again = resolve_points(load_sweep(sweep.path))
    assert [p.id for p in again] == [p.id for p in points]
    numpy = lattice_sweep(other, "backend = \"numpy\"\n" + LATTICE_SWEEP)
    assert resolve_points(load_sweep(numpy))[0].id != points[0].id      # options count


def test_end_time_sets_the_steps_of_each_dt():
    sweep = load_sweep(SWEEP_DIR / "kepler_energy.toml")
    points = resolve_points(sweep)
    assert {(p.values["time.dt"], p.scene.time.steps) for p in points} == {
        (8.6 / 128, 128), (8.6 / 256, 256), (8.6 / 512, 512)}
    assert all(p.scene.output.diagnostics_every == 1 for p in points)


def test_every_bundled_sweep_resolves_and_is_not_a_scene():
    sweeps = bundled_sweeps()
    assert [p.stem for p in sweeps] == ["dambreak_convergence", "fountain_scan",
                                        "kepler_energy"]
    assert not any(p.parent == SWEEP_DIR for p in bundled_scenes())
    for path in sweeps:
        sweep = load_sweep(path.stem)                  # by bundled name
        points = resolve_points(sweep)
        assert points and not [p.error for p in points if p.error], path
        assert sweep.metrics and sweep.description


def test_every_sweep_key_and_metric_is_documented():
    import dataclasses

    from streamsim.sweeps.spec import SPECIAL, MetricSpec, SeedRange, _SweepTop
    doc = (Path(__file__).parents[1] / "docs" / "SWEEPS.md").read_text()
    keys = [f.name for cls in (_SweepTop, MetricSpec, SeedRange) for f in dataclasses.fields(cls)]
    keys += list(SPECIAL) + list(metrics.PER_RUN) + list(metrics.SERIES)
    assert [k for k in keys if f"`{k}`" not in doc and f"[{k}]" not in doc] == []


# --- metrics ----------------------------------------------------------------------------------
def test_surge_front_error_against_martin_moyce():
    from streamsim.families.sph.surge import MARTIN_MOYCE
    from streamsim.sweeps.spec import resolve_points as rp
    scene = rp(load_sweep(SWEEP_DIR / "dambreak_convergence.toml"))[0].scene
    a, g = scene.tables["sph"].fluid_size[0], 9.81
    scale = np.sqrt(2 * g / a)
    # samples that include the experiment's times (where its piecewise-linear curve kinks)
    T = np.union1d(np.linspace(0.0, 2.8, 200), MARTIN_MOYCE[MARTIN_MOYCE[:, 0] < 2.8, 0])
    lead = 0.1 * np.sin(T)                              # a front 0.1 a sin T ahead
    Z = np.interp(T, MARTIN_MOYCE[:, 0], MARTIN_MOYCE[:, 1]) + lead
    got = metrics.surge_front_error(scene, T / scale, Z * a)
    mm = MARTIN_MOYCE[MARTIN_MOYCE[:, 0] <= 2.8]
    assert len(mm) == 4
    want = np.max(np.abs(0.1 * np.sin(mm[:, 0])))      # at the experiment's points only
    assert rel(got, want, 1e-9)
    with pytest.raises(metrics.Unavailable, match="no Martin & Moyce point"):
        metrics.surge_front_error(scene, T[:10] / scale, Z[:10] * a)


def test_energy_error_and_the_bench_samples():
    from streamsim.bench.common import irregular_steps
    e = metrics.energy_error([-2.0, -2.2, -1.9])
    assert np.allclose(e, [0.0, 0.1, 0.05])
    with pytest.raises(metrics.Unavailable):
        metrics.energy_error([0.0, 1.0])
    steps = list(range(65))
    values = [s * 1.5 for s in steps]
    picked = metrics.sampled(steps, values, 12)
    assert picked == [s * 1.5 for s in irregular_steps(64, 12)]
    with pytest.raises(metrics.Unavailable, match="no diagnostics row at step"):
        metrics.sampled(steps[::2], values[::2], 12)


def test_summary_csv_and_plots_for_one_and_two_parameters(tmp_path):
    sweep = load_sweep(SWEEP_DIR / "kepler_energy.toml")
    rows = []
    for i, p in enumerate(resolve_points(sweep)):
        dt = p.values["time.dt"]
        rows.append({"point": p.id, **p.values, "seed": p.seed, "status": "finished",
                     "exit_code": 0, "energy_error": dt ** (i % 5 + 1), "energy_error_max": 1.0,
                     "position_error": None, "wall_time": 0.5, "wall_s": 1.0, "message": ""})
    rows[0]["status"] = "failed"
    from streamsim.sweeps.execute import summary_columns
    columns = summary_columns(sweep)
    text = csv_text(columns, rows)
    assert text.splitlines()[0] == ("point,integrator,time.dt,seed,status,exit_code,"
                                    "energy_error,energy_error_max,position_error,wall_time,"
                                    "wall_s,message")
    assert text.splitlines()[1].split(",")[2] == repr(8.6 / 128)
    written = plot_metrics(sweep, rows, tmp_path / "plots")
    # position_error has no values: no plot for it
    assert sorted(p.name for p in written) == ["energy_error.png", "energy_error_max.png",
                                               "wall_time.png"]
    assert all(p.read_bytes()[:8] == PNG for p in written)
    one = load_sweep(SWEEP_DIR / "dambreak_convergence.toml")
    rows1 = [{"point": p.id, **p.values, "seed": 0, "status": "finished", "exit_code": 0,
              "surge_front_error": 0.1 * (k + 1), "wall_s": 1.0, "message": ""}
             for k, p in enumerate(resolve_points(one))]
    assert [p.name for p in plot_metrics(one, rows1, tmp_path / "p1")] == \
        ["surge_front_error.png"]


# --- runs on Dask -------------------------------------------------------------------------------
def same_outputs(a: Path, b: Path) -> None:
    """The files of two run folders hold the same results bit for bit (run.json aside:
    it holds paths and timings)."""
    for name in ("final.npz",) + tuple(f"snapshots/{s.name}" for s in
                                      sorted((a / "snapshots").iterdir())):
        x, y = read_npz(a / name), read_npz(b / name)
        assert x.keys() == y.keys(), name
        for k in x:
            assert x[k].dtype == y[k].dtype and x[k].shape == y[k].shape, (name, k)
            assert x[k].tobytes() == y[k].tobytes(), (name, k)
    assert sorted(p.name for p in (a / "snapshots").iterdir()) == \
        sorted(p.name for p in (b / "snapshots").iterdir())
    assert (a / "diagnostics.csv").read_bytes() == (b / "diagnostics.csv").read_bytes()
    if (a / "surge_front.csv").exists():
        assert (a / "surge_front.csv").read_bytes() == (b / "surge_front.csv").read_bytes()


def test_sweep_cli_records_failures_resumes_and_matches_plain_runs(tmp_path, capsys):
    path = lattice_sweep(tmp_path)
    out = tmp_path / "out"
    assert sweep_cli(path, "--out", out, "--workers", 2, "--quiet") == 0
    rows = read_csv(out / "summary.csv")
    assert len(rows) == 12
    status = {(float(r["forces[0].softening"]), float(r["forces[1].k"])): r["status"]
              for r in rows}
    assert status == {(0.3, 0.1): "finished", (0.1, 0.1): "finished", (0.0, 0.1): "failed",
                      (0.3, -1.0): "failed", (0.1, -1.0): "failed", (0.0, -1.0): "failed"}
    by_code = {}
    for r in rows:
        by_code.setdefault(r["exit_code"], []).append(r)
    assert sorted(by_code) == ["0", "2", "3"]
    assert all("forces[1].k: must be >= 0.0, got -1.0" in r["message"] and str(path) in
               r["message"] for r in by_code["2"])
    assert all("non-finite" in r["message"] and "particle 13" in r["message"]
               for r in by_code["3"])
    assert len(by_code["3"]) == 2 and len(by_code["0"]) == 4
    for r in by_code["0"]:
        assert not r["message"]
        assert float(r["kinetic_energy_max"]) >= float(r["kinetic_energy"]) > 0
        assert r["live_min"] == "27" and float(r["wall_time"]) > 0 and float(r["wall_s"]) > 0
        info = read_json(out / r["point"] / "run.json")
        assert info["status"] == "finished" and info["steps_done"] == 40
        # each worker's PoCL device has cores // workers compute units
        assert info["device"]["compute_units"] == max(1, usable_cores() // 2)
        record = read_json(out / "points" / f"{r['point']}.json")
        assert record["worker"]["pocl_threads"] == str(max(1, usable_cores() // 2))
    for r in by_code["3"]:                 # the NaN run keeps its last good snapshot
        assert (out / r["point"] / "snapshots" / "snap_00000000.npz").exists()
        assert read_json(out / r["point"] / "run.json")["status"].startswith("failed")
    plots = sorted(p.name for p in (out / "plots").iterdir())
    assert plots == ["kinetic_energy.png", "kinetic_energy_max.png", "live_min.png",
                     "wall_time.png"]

    # every finished point's results are bitwise those of a plain `streamsim run` of its
    # resolved scene (here in this process, with PoCL's default thread count)
    for r in by_code["0"][:2]:
        plain = tmp_path / f"plain_{r['point']}"
        assert main(["run", str(out / r["point"] / "scene.toml"), "--out", str(plain),
                     "--quiet"]) == 0
        same_outputs(out / r["point"], plain)

    # a rerun runs nothing and writes the same summary
    summary = (out / "summary.csv").read_bytes()
    finals = {r["point"]: (out / r["point"] / "final.npz").stat().st_mtime_ns
              for r in by_code["0"]}
    capsys.readouterr()
    assert sweep_cli(path, "--out", out, "--workers", 1) == 0
    assert "12 points, 12 already done, 0 to run" in capsys.readouterr().err
    assert (out / "summary.csv").read_bytes() == summary
    assert {p: (out / p / "final.npz").stat().st_mtime_ns for p in finals} == finals

    # a point without a finished record (here: one marked as an error) runs again, alone,
    # to the same results; deterministic failures are not rerun
    redo = by_code["0"][0]["point"]
    before = read_npz(out / redo / "final.npz")
    record = read_json(out / "points" / f"{redo}.json")
    (out / "points" / f"{redo}.json").write_text(json.dumps({**record, "status": "error"}))
    assert sweep_cli(path, "--out", out, "--workers", 1) == 0
    assert "12 points, 11 already done, 1 to run" in capsys.readouterr().err
    after = read_npz(out / redo / "final.npz")
    assert all(np.array_equal(before[k], after[k]) for k in before)
    assert (out / redo / "final.npz").stat().st_mtime_ns != finals[redo]
    assert {p: (out / p / "final.npz").stat().st_mtime_ns for p in finals if p != redo} == \
        {p: t for p, t in finals.items() if p != redo}


@pytest.fixture(scope="module")
def dask_client():
    """A LocalCluster on 127.0.0.1 (two workers, one PoCL thread each), closed after."""
    import logging

    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.ERROR, memory_limit=0,
                           env=worker_env(1))
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def test_kepler_sweep_reproduces_bench_accuracy(tmp_path, dask_client, device):
    """Two points of the bundled Kepler sweep (the file cut to them: same resolved scenes,
    so the same ids) against bench accuracy's own run of the same case."""
    import streamsim
    from streamsim.bench.accuracy import Kepler, run_case
    text = (SWEEP_DIR / "kepler_energy.toml").read_text()
    cut = text.replace('integrator = ["euler", "symplectic_euler", "leapfrog", "yoshida4", '
                       '"rk4"]', 'integrator = ["leapfrog", "yoshida4"]')
    cut = cut.replace('"time.dt" = [0.0671875, 0.03359375, 0.016796875]',
                      '"time.dt" = [0.03359375]')
    assert cut.count("\n") == text.count("\n") and cut != text
    path = write(tmp_path, "kepler_cut.toml", cut)
    rows = streamsim.sweep(path, tmp_path / "out", client=dask_client)
    bundled = {p.id: p for p in resolve_points(load_sweep("kepler_energy"))}
    assert len(rows) == 2 and all(r["point"] in bundled for r in rows)
    problem = Kepler()
    for r in rows:
        assert r["status"] == "finished", r["message"]
        want = run_case(problem, r["integrator"], "float64", "opencl", 256, device, samples=12)
        # E0: the bench's exact energy, the sweep's first row: they differ by round-off
        assert rel(r["energy_error"], want["energy_error"], 1e-8)
        assert r["position_error"] == want["position_error"]        # the same final state
        assert r["energy_error_max"] >= r["energy_error"]


def test_dambreak_point_surge_front_error(tmp_path, dask_client):
    """A coarse dam-break point (a / dx = 8): the metric from the run's diagnostics equals
    the maximum over Martin & Moyce's points of the run's own surge_front.csv."""
    from streamsim.families.sph.surge import MARTIN_MOYCE
    text = (SWEEP_DIR / "dambreak_convergence.toml").read_text()
    start = text.index('"sph.dx" = [')
    end = text.index("]", start) + 1
    path = write(tmp_path, "db.toml", text[:start] + '"sph.dx" = [0.00714375]' + text[end:])
    import streamsim
    (row,) = streamsim.sweep(path, tmp_path / "out", client=dask_client)
    assert row["status"] == "finished", row["message"]
    front = read_csv(tmp_path / "out" / row["point"] / "surge_front.csv")
    T = np.array([float(f["T"]) for f in front])
    Z = np.array([float(f["Z"]) for f in front])
    mm = MARTIN_MOYCE[(MARTIN_MOYCE[:, 0] <= T[-1]) & (MARTIN_MOYCE[:, 1] < 4.0)]
    assert len(mm) == 4 and T[-1] > 2.8
    want = np.max(np.abs(np.interp(mm[:, 0], T, Z) - mm[:, 1]))
    assert abs(row["surge_front_error"] - want) < 1e-4           # the CSV's 6 digits
    assert row["left_tank_max"] == 0 and row["steps_done"] > 100


# --- a scheduler and a worker as separate processes; the worker killed mid-point ---------------
# the scale benchmark's scene (gravity, drag, a ground plane), long enough to kill its worker
LONG_SCENE = SCALE_SCENE.format(particles=200000, steps=4000, every=2000)


@pytest.fixture
def dask_processes(tmp_path):
    """`dask scheduler` and `dask worker` (one process, one thread, PoCL on one thread),
    both on 127.0.0.1; stopped (terminate, then kill) whatever the test does."""
    dask = Path(sys.executable).parent / "dask"
    if not dask.exists():
        dask = shutil.which("dask")
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, **worker_env(1)}
    log = open(tmp_path / "dask.log", "w")  # noqa: SIM115 - closed in finally
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(scheduler_file), "--idle-timeout", "300"],
            stdout=log, stderr=subprocess.STDOUT, env=env))
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert scheduler_file.exists(), (tmp_path / "dask.log").read_text()
        assert json.loads(scheduler_file.read_text())["address"].startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [str(dask), "worker", "--scheduler-file", str(scheduler_file), "--host", "127.0.0.1",
             "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--memory-limit", "0",
             "--death-timeout", "60", "--local-directory", str(tmp_path / "worker")],
            stdout=log, stderr=subprocess.STDOUT, env=env))
        yield scheduler_file
    finally:
        for p in reversed(procs):          # the worker first, while its scheduler is there
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()


def test_external_scheduler_and_a_killed_worker(tmp_path, dask_processes):
    from distributed import Client
    write(tmp_path, "long.toml", LONG_SCENE)
    path = write(tmp_path, "sweep.toml", 'description = "one long point"\nscene = "long.toml"\n'
                 "seeds = [3]\n[[metrics]]\nof = \"kinetic_energy\"\n")
    (point,) = resolve_points(load_sweep(path))
    out = tmp_path / "out"
    with Client(scheduler_file=str(dask_processes), timeout="60s") as client:
        client.wait_for_workers(1, timeout=60)
        (first,) = client.run(os.getpid).values()
        units = client.run(lambda: __import__("streamsim.core.device", fromlist=["x"])
                           .get_device(None).info.compute_units)
        assert list(units.values()) == [1]             # POCL_MAX_PTHREAD_COUNT=1 holds
        sweep = subprocess.Popen([sys.executable, "-m", "streamsim.cli", "sweep", str(path),
                                  "--scheduler", str(dask_processes), "--out", str(out)],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            running = out / point.id / "run.json"
            deadline = time.monotonic() + 120
            while not running.exists() and time.monotonic() < deadline and sweep.poll() is None:
                time.sleep(0.01)
            assert running.exists() and sweep.poll() is None
            assert not (out / "points" / f"{point.id}.json").exists()   # mid-point
            os.kill(first, signal.SIGKILL)
            output, _ = sweep.communicate(timeout=240)
        finally:
            if sweep.poll() is None:
                sweep.kill()
                sweep.wait()
        assert sweep.returncode == 0, output
    record = read_json(out / "points" / f"{point.id}.json")
    assert record["status"] == "finished" and record["worker"]["pid"] != first
    (row,) = read_csv(out / "summary.csv")
    assert row["status"] == "finished" and float(row["kinetic_energy"]) > 0
    plain = tmp_path / "plain"
    assert main(["run", str(out / point.id / "scene.toml"), "--out", str(plain), "--quiet"]) == 0
    same_outputs(out / point.id, plain)


@pytest.mark.parametrize("args,message", [
    (["--scheduler", "nosuchprotocol://127.0.0.1:1"], "--scheduler: cannot connect to"),
    (["--scheduler", "tcp://127.0.0.1:1", "--workers", "1"], "--workers: the cluster at"),
    (["--workers", "0"], "--workers: must be >= 1"),
])
def test_bad_cluster_options_are_input_errors(tmp_path, capsys, args, message):
    path = lattice_sweep(tmp_path)
    assert sweep_cli(path, "--out", tmp_path / "o", "--quiet", *args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["dambreak_convergence", "fountain_scan", "kepler_energy"])
def test_bundled_sweeps_complete(tmp_path, name):
    assert sweep_cli(name, "--out", tmp_path / name, "--quiet") == 0
    rows = read_csv(tmp_path / name / "summary.csv")
    assert rows and all(r["status"] == "finished" for r in rows), rows
    assert list((tmp_path / name / "plots").glob("*.png"))
