"""Metrics of a sweep point, read from its ordinary run folder.

A metric is one number per point, one column of summary.csv:

* a **diagnostics column** (any column of the family's diagnostics.csv) at the
  end of the run (``at = "end"``), or its max or min over the run's rows;
* **energy_error** (N-body): the series |E(t) - E(0)| / |E(0)| of the
  ``total_energy`` column, reduced the same way;
* with ``samples = n`` a max/min is taken only over the rows at the ~n
  golden-ratio sample steps that ``streamsim bench accuracy`` samples
  (streamsim/bench/common.py: ``irregular_steps``; never periodic, so the samples
  do not alias with an orbit), which needs a diagnostics row at every step;
  the Kepler sweep reproduces the bench's energy errors this way;
* one number per run: **position_error** (an N-body Kepler pair: max over the
  bodies of |x - x_exact(t)| / a at the end, Murray & Dermott's solution in
  streamsim/core/analytic.py; the bench's position error), **surge_front_error**
  (a dam break: max over Martin & Moyce's points inside the run and short of
  the far wall of |Z - Z_MM|, Z = front / a; streamsim/families/sph/surge.py),
  **wall_time** (run.json's ``wall_s``: the stepping loop, build excluded) and
  **steps_done**.

Metrics are computed when the summary is written, from the files of each point
(so a changed ``[[metrics]]`` list applies to points finished earlier too).
"""
from __future__ import annotations

import math

import numpy as np

from streamsim.errors import SceneError
from streamsim.run.outputs import read_csv, read_json, read_npz

PER_RUN = {
    "position_error": "nbody scenes with a [generator] of type kepler",
    "surge_front_error": "SPH dam breaks (sph.kind = \"dambreak\")",
    "wall_time": "any scene",
    "steps_done": "any scene",
}
SERIES = {"energy_error": "N-body scenes (from total_energy)"}


class Unavailable(Exception):
    """A metric that has no value for this point (said in the summary's message)."""


def check_metrics(metrics, scene) -> None:
    """Every metric exists for the base scene's family (SceneError naming the key)."""
    from streamsim.core.plan import build_plan
    columns = build_plan(scene, scene.precision).diagnostic_columns
    for i, m in enumerate(metrics):
        where = f"metrics[{i}]"
        if m.of in PER_RUN:
            if m.at != "end":
                raise SceneError(f"{where}.at: {m.of} is one number per run; at must be "
                                 f"\"end\", got {m.at!r}")
            if m.samples:
                raise SceneError(f"{where}.samples: {m.of} is one number per run")
            refusal = _family_refusal(m.of, scene)
            if refusal:
                raise SceneError(f"{where}.of: {m.of} is defined for {PER_RUN[m.of]}; "
                                 f"{refusal}")
        elif m.of in SERIES:
            if scene.family != "nbody":
                raise SceneError(f"{where}.of: {m.of} is defined for {SERIES[m.of]}; this "
                                 f"is a {scene.family} scene")
        elif m.of not in columns:
            known = ", ".join(columns + list(SERIES) + list(PER_RUN))
            raise SceneError(f"{where}.of: no such column or metric {m.of!r} for a "
                             f"{scene.family} scene (known: {known})")
        if m.samples and m.at == "end":
            raise SceneError(f"{where}.samples: only with at = \"max\" or \"min\"")


def _family_refusal(name: str, scene) -> str | None:
    if name == "position_error":
        g = scene.tables.get("generator") if scene.family == "nbody" else None
        if getattr(g, "type", None) != "kepler":
            return "this scene has no kepler generator"
    if name == "surge_front_error":
        cfg = scene.tables.get("sph") if scene.family == "sph" else None
        if getattr(cfg, "kind", None) != "dambreak":
            return "this scene is not a dam break"
    return None


def check_point(sweep, point) -> None:
    """Sampled metrics need a diagnostics row at every step of every point."""
    from streamsim.families.registry import family_of
    for i, m in enumerate(sweep.metrics):
        if not m.samples:
            continue
        cadence = family_of(point.scene).cadence(point.scene)
        if cadence.diagnostics_every != 1:
            have = (f"diagnostics every {cadence.diagnostics_every} steps"
                    if cadence.diagnostics_every else "diagnostics at simulated times")
            raise SceneError(f"{sweep.path}: metrics[{i}].samples: needs a diagnostics row "
                             f"at every step (output.diagnostics_every = 1 under [set]); "
                             f"point {point.id} has {have}")


def compute(metrics, scene, run_dir) -> tuple[dict, list[str]]:
    """{column: value} for a finished point's folder, and a note per metric that has no
    value (value None)."""
    rows = read_csv(run_dir / "diagnostics.csv")
    info = read_json(run_dir / "run.json")
    values, notes = {}, []
    for m in metrics:
        try:
            values[m.column] = one(m, scene, rows, info, run_dir)
        except Unavailable as exc:
            values[m.column] = None
            notes.append(f"{m.column}: {exc}")
    return values, notes


def one(m, scene, rows, info, run_dir) -> float:
    if m.of == "wall_time":
        return float(info["wall_s"])
    if m.of == "steps_done":
        return int(info["steps_done"])
    if m.of == "position_error":
        return kepler_position_error(scene, read_npz(run_dir / "final.npz"))
    if m.of == "surge_front_error":
        return surge_front_error(scene, [float(r["time"]) for r in rows],
                                 [float(r["surge_front"]) for r in rows])
    steps = [int(r["step"]) for r in rows]
    if m.of == "energy_error":
        series = energy_error([float(r["total_energy"]) for r in rows])
    else:
        series = [_number(r[m.of]) for r in rows]
    if m.samples:
        series = sampled(steps, series, m.samples)
    if not len(series):
        raise Unavailable("no diagnostics rows")
    if m.at == "end":
        return series[-1]
    finite = [v for v in series if math.isfinite(v)]   # e.g. a bounding box with none alive
    if not finite:
        raise Unavailable(f"{m.of} is never finite")
    return max(finite) if m.at == "max" else min(finite)


def _number(text: str):
    """A diagnostics cell: an int where it was written as one (counts), else a float."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def energy_error(total_energy) -> list[float]:
    """|E - E0| / |E0| with E0 the first row's energy."""
    e = np.asarray(total_energy, dtype=np.float64)
    if not len(e) or e[0] == 0 or not math.isfinite(e[0]):
        raise Unavailable("the initial total energy is 0 or not finite")
    return [float(x) for x in np.abs(e - e[0]) / abs(e[0])]


def sampled(steps, series, samples: int) -> list:
    """The values at bench accuracy's golden-ratio sample steps of a run of steps[-1]."""
    from streamsim.bench.common import irregular_steps
    at = {s: v for s, v in zip(steps, series)}
    want = irregular_steps(steps[-1], samples) if steps and steps[-1] > 0 else []
    missing = [s for s in want if s not in at]
    if missing:
        raise Unavailable(f"no diagnostics row at step {missing[0]} (sampled metrics need "
                          "a row every step)")
    return [at[s] for s in want]


def kepler_position_error(scene, final: dict) -> float:
    """max over the two bodies of |x - x_exact(t)| / a at the final time (as bench
    accuracy's kepler problem)."""
    from streamsim.core.analytic import kepler_orbit
    g, nb = scene.tables["generator"], scene.tables["nbody"]
    t = float(final["time"])
    k = kepler_orbit(t, g.m1, g.m2, g.a, g.e, G=nb.G)
    exact = np.stack([k.x1, k.x2])
    err = np.linalg.norm(final["position"].astype(np.float64) - exact, axis=1)
    return float(np.max(err / g.a))


def surge_front_error(scene, times, fronts) -> float:
    """max |Z(T_i) - Z_i| over Martin & Moyce's (T_i, Z_i) within the run and short of the
    far wall (where the simulated front stops and the experiment's, in a longer tank, goes
    on); Z(T) interpolated linearly between the samples, in units of the column width a."""
    from streamsim.families.sph.setup import tank_box
    from streamsim.families.sph.surge import MARTIN_MOYCE, dimensionless
    cfg = scene.tables["sph"]
    a = cfg.fluid_size[0]
    T, Z = dimensionless(times, fronts, a, abs(cfg.gravity[1]) or 9.81)
    wall = float(tank_box(cfg)[1][0]) / a
    mm = MARTIN_MOYCE[(MARTIN_MOYCE[:, 0] <= T[-1]) & (MARTIN_MOYCE[:, 1] < wall)] \
        if len(T) else MARTIN_MOYCE[:0]
    if not len(mm):
        raise Unavailable(f"no Martin & Moyce point before T = {T[-1] if len(T) else 0:.3g} "
                          "(first at T = 0.832)")
    return float(np.max(np.abs(np.interp(mm[:, 0], T, Z) - mm[:, 1])))
