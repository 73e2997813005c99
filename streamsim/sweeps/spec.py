"""Sweep files: TOML in, a validated ``Sweep`` out, and its points resolved to scenes.

A sweep names a base scene (a bundled name or a path relative to the sweep
file), parameters given as scene key paths (``time.dt``, ``forces[1].k``,
``integrator``, ``sph.dx``) with a list of values each, combined as a grid
(product) or zipped, an optional list or range of seeds, the run length
(``steps`` or ``end_time``) and the metrics collected into summary.csv
(streamsim/sweeps/metrics.py). The file is read with the scene schema
(streamsim/core/schema.py), so every error is one line naming the file and
the key.

A point is resolved by applying its key paths to the base scene's TOML dict
(``[set]`` first, then the parameters, the seed and the run length) and
validating the result with ``scene_from_dict``; a value the scene refuses
makes that point a recorded exit-2 failure, not an error of the sweep. The
point id is a short hash of the resolved scene dict and the run options, so
the same point always lands in the same folder (``DIR/<id>/``), whatever
order or sweep file it came from.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from streamsim.core.schema import between, ge, gt, meta, parse
from streamsim.errors import SceneError

ID_LENGTH = 12          # hex digits of sha256: 48 bits, collisions out of reach for sweeps

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


# --- the schema of a sweep file ---------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class SeedRange:
    """Seeds start, start + step, ... below stop (Python's range)."""
    start: int = meta(0, doc="first seed", check=ge(0))
    stop: int = meta(doc="one past the last seed", check=ge(1))
    step: int = meta(1, doc="seed increment", check=ge(1))

    def __post_init__(self):
        if self.stop <= self.start:
            raise ValueError(f"stop: must exceed start = {self.start}, got {self.stop}")


@dataclass(frozen=True, kw_only=True)
class MetricSpec:
    """One summary column: a diagnostics column or a family metric, reduced over the run."""
    of: str = meta(doc="a diagnostics column, or one of the metrics in docs/SWEEPS.md "
                   "(energy_error, position_error, surge_front_error, wall_time, steps_done)")
    at: str = meta("end", doc="end: the last row; max, min: over the run's rows",
                   allowed=("end", "max", "min"))
    samples: int = meta(0, doc="0: every diagnostics row; n: only the rows at the ~n "
                        "golden-ratio sample steps of bench accuracy (needs a row every step)",
                        check=between(0, 100000))
    name: str = meta("", doc="the summary column; default: of, or of_at for max/min")

    @property
    def column(self) -> str:
        return self.name or (self.of if self.at == "end" else f"{self.of}_{self.at}")


@dataclass(frozen=True, kw_only=True)
class _SweepTop:
    description: str = meta("", doc="one line: what the sweep studies")
    scene: str = meta(doc="base scene: a bundled name, or a .toml path relative to this file")
    combine: str = meta("grid", doc="grid: every combination of the parameter values; "
                        "zip: the i-th value of every parameter together",
                        allowed=("grid", "zip"))
    steps: int | None = meta(None, doc="steps of every point (fixed-dt scenes: time.steps; "
                             "SPH: a cap, as `streamsim run --steps`)", check=ge(0))
    end_time: float | None = meta(None, doc="simulated time of every point (fixed dt: "
                                  "time.steps = ceil(end_time / dt); SPH: sph.t_end)",
                                  unit="s", check=gt(0.0))
    backend: str = meta("opencl", doc="backend of every point", allowed=("opencl", "numpy"))
    device: str = meta("", doc="OpenCL device of every point (default: the workers' default)")
    allow_unstable: bool = meta(False, doc="run points the pre-run dt check finds unstable")
    log_axes: tuple[str, ...] = meta((), doc="parameters or metric columns drawn on log axes "
                                     "(also automatic where values span a factor >= 10)")


SPECIAL = ("parameters", "set", "seeds", "metrics")


@dataclass(frozen=True)
class Sweep:
    path: str
    description: str
    scene: str                       # as written
    scene_path: Path                 # resolved
    base: dict                       # the base scene's TOML dict
    combine: str
    parameters: dict                 # key path -> tuple of values, in file order
    fixed: dict                      # [set]: key path -> value
    seeds: tuple | None
    steps: int | None
    end_time: float | None
    backend: str
    device: str
    allow_unstable: bool
    metrics: tuple = ()
    log_axes: tuple = ()

    @property
    def name(self) -> str:
        return Path(self.path).stem

    def run_options(self, family) -> dict:
        """The RunOptions of every point (what `streamsim run` would be given)."""
        opts = {"backend": self.backend, "device": self.device or None,
                "allow_unstable": self.allow_unstable}
        if self.steps is not None and not family.fixed_dt:
            opts["steps"] = self.steps          # SPH: a cap on the steps, as --steps
        return opts


@dataclass
class Point:
    """One resolved point: its parameter values, seed, scene dict and id; ``scene`` is the
    validated Scene, or None with ``error`` the one-line SceneError message."""
    index: int
    values: dict
    seed: int | None
    data: dict
    options: dict
    id: str
    scene: object = None
    error: str = ""
    extra: dict = field(default_factory=dict)


# --- key paths ----------------------------------------------------------------------------
def split_path(path: str) -> list:
    """``forces[1].k`` -> ["forces", 1, "k"]; ValueError on anything else."""
    parts = []
    for seg in path.split("."):
        m = _SEGMENT.match(seg)
        if not m:
            raise ValueError(f"not a scene key path (like time.dt, forces[1].k): {path!r}")
        parts.append(m.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return parts


def set_path(data: dict, path: str, value) -> None:
    """Set ``path`` in a scene's TOML dict. Missing tables are made; array items must
    exist (``forces[3]`` of a scene with two forces is an error). Every refusal is a
    ValueError whose text starts with the key path."""
    parts = split_path(path)
    node = data
    for i, (key, nxt) in enumerate(itertools.pairwise(parts)):
        where = _render(parts[: i + 1])
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                have = len(node) if isinstance(node, list) else 0
                raise ValueError(f"{where}: the base scene has {have} such item(s)")
            child = node[key]
        else:
            if not isinstance(node, dict):
                raise ValueError(f"{where}: {_render(parts[:i])} is not a table")  # noqa: TRY004
            if key not in node:
                if isinstance(nxt, int):
                    raise ValueError(f"{where}: the base scene has no [[{key}]] array")
                node[key] = {}
            child = node[key]
        if isinstance(nxt, int) and not isinstance(child, list):
            raise ValueError(f"{where}: is not an array of tables")  # noqa: TRY004
        if isinstance(nxt, str) and not isinstance(child, dict):
            raise ValueError(f"{where}: is not a table")  # noqa: TRY004
        node = child
    last = parts[-1]
    if isinstance(last, int) and (not isinstance(node, list) or last >= len(node)):
        raise ValueError(f"{path}: the base scene has no such item")
    node[last] = copy.deepcopy(value)


def _render(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _flatten(table: dict, where: str, prefix: str = "") -> dict:
    """TOML tables under [parameters]/[set] -> {key path: value}: ``time.dt = [...]``
    (a dotted key) and ``"forces[1].k" = [...]`` (a quoted one) both give a path."""
    flat = {}
    for key, value in table.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            flat.update(_flatten(value, where, path))
        else:
            try:
                split_path(path)
            except ValueError as exc:
                raise SceneError(f"{where}.{path}: {exc}") from None
            flat[path] = value
    return flat


# --- loading ------------------------------------------------------------------------------
def resolve_sweep(name_or_path) -> Path:
    """A path, or the name of a bundled sweep (``kepler_energy`` -> scenes/sweeps/...)."""
    from streamsim.resources import SWEEP_DIR
    p = Path(name_or_path)
    if p.is_file() or p.suffix == ".toml" or len(p.parts) > 1:
        return p
    candidate = SWEEP_DIR / f"{name_or_path}.toml"
    return candidate if candidate.exists() else p


def _read_toml(path: Path, what: str) -> dict:
    from streamsim.core.scene import read_toml
    return read_toml(path, what)


def base_scene_path(scene: str, sweep_path: Path) -> Path:
    """A bundled scene name, or a path relative to the sweep file's folder."""
    from streamsim.resources import SCENE_DIR
    if scene.endswith(".toml") or "/" in scene:
        p = Path(scene)
        return p if p.is_absolute() else sweep_path.parent / p
    return SCENE_DIR / f"{scene}.toml"


def load_sweep(name_or_path) -> Sweep:
    """Read and validate a sweep file (or a bundled sweep by name); every error is one
    line naming the file and the key."""
    path = resolve_sweep(name_or_path)
    if not path.is_file() and path.suffix != ".toml" and len(path.parts) == 1:
        from streamsim.resources import bundled_sweeps
        names = ", ".join(p.stem for p in bundled_sweeps())
        raise SceneError(f"{path}: no such sweep file or bundled sweep (bundled: {names})")
    data = _read_toml(path, "sweep")
    try:
        return _sweep_from_dict(data, path)
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None


def _sweep_from_dict(data: dict, path: Path) -> Sweep:
    top = parse(_SweepTop, {k: v for k, v in data.items() if k not in SPECIAL}, "")
    if top.steps is not None and top.end_time is not None:
        raise SceneError("end_time: give steps or end_time, not both")
    scene_path = base_scene_path(top.scene, path)
    if not scene_path.is_file():
        raise SceneError(f"scene: no such scene {top.scene!r} ({scene_path}; bundled "
                         "scenes: `streamsim list`)")
    try:
        base = _read_toml(scene_path, "scene")
    except SceneError as exc:
        raise SceneError(f"scene: {exc}") from None
    _absolute_particle_file(base, scene_path)

    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise SceneError(f"parameters: must be a table of key path = [values], got "
                         f"{type(params).__name__}")
    parameters = {}
    for key, values in _flatten(params, "parameters").items():
        if not isinstance(values, list) or not values:
            raise SceneError(f"parameters.{key}: must be a non-empty list of values, got "
                             f"{values!r}")
        parameters[key] = tuple(values)
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise SceneError(f"set: must be a table of key path = value, got "
                         f"{type(fixed).__name__}")
    fixed = _flatten(fixed, "set")
    both = sorted(set(fixed) & set(parameters))
    if both:
        raise SceneError(f"set.{both[0]}: is also a parameter")
    if top.combine == "zip" and len({len(v) for v in parameters.values()}) > 1:
        lengths = ", ".join(f"{k}: {len(v)}" for k, v in parameters.items())
        raise SceneError(f"parameters: combine = \"zip\" needs value lists of one length, "
                         f"got {lengths}")

    seeds = data.get("seeds")
    if seeds is not None:
        if isinstance(seeds, dict):
            r = parse(SeedRange, seeds, "seeds")
            seeds = tuple(range(r.start, r.stop, r.step))
        elif isinstance(seeds, list) and seeds:
            for i, s in enumerate(seeds):
                if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                    raise SceneError(f"seeds[{i}]: must be an integer >= 0, got {s!r}")
            if len(set(seeds)) != len(seeds):
                raise SceneError(f"seeds: repeats a seed: {seeds!r}")
            seeds = tuple(seeds)
        else:
            raise SceneError(f"seeds: must be a non-empty list of integers or a table "
                             f"{{start, stop, step}}, got {seeds!r}")
        if "seed" in parameters or "seed" in fixed:
            raise SceneError("seeds: the seed is also set under [parameters] or [set]")
    if not parameters and seeds is None:
        raise SceneError("parameters: a sweep needs [parameters] or seeds")

    metrics = data.get("metrics", [])
    if not isinstance(metrics, list):
        raise SceneError(f"metrics: must be an array of tables ([[metrics]]), got "
                         f"{type(metrics).__name__}")
    metrics = tuple(parse(MetricSpec, m, f"metrics[{i}]") for i, m in enumerate(metrics))

    sweep = Sweep(path=str(path), description=top.description, scene=top.scene,
                  scene_path=scene_path, base=base, combine=top.combine,
                  parameters=parameters, fixed=fixed, seeds=seeds, steps=top.steps,
                  end_time=top.end_time, backend=top.backend, device=top.device,
                  allow_unstable=top.allow_unstable, metrics=metrics, log_axes=top.log_axes)
    _check_base(sweep)
    columns = set(parameters) | {m.column for m in metrics}
    for i, name in enumerate(top.log_axes):
        if name not in columns:
            raise SceneError(f"log_axes[{i}]: {name!r} is neither a parameter nor a metric "
                             "column")
    return sweep


def _absolute_particle_file(base: dict, scene_path: Path) -> None:
    """``particles.file`` is relative to the scene file; resolved points live elsewhere."""
    p = base.get("particles")
    if isinstance(p, dict) and isinstance(p.get("file"), str) and p["file"]:
        f = Path(p["file"])
        if not f.is_absolute():
            p["file"] = str((scene_path.parent / f).resolve())


def _check_base(sweep: Sweep) -> None:
    """The base scene with [set] applied must be a valid scene, every key path must reach
    into it, and every metric must exist for its family."""
    from streamsim.core.scene import scene_from_dict
    from streamsim.sweeps.metrics import check_metrics
    data = copy.deepcopy(sweep.base)
    for key, value in sweep.fixed.items():
        try:
            set_path(data, key, value)
        except ValueError as exc:
            raise SceneError(f"set.{key}: {exc}") from None
    probe = copy.deepcopy(data)
    for key, values in sweep.parameters.items():
        try:
            set_path(probe, key, values[0])
        except ValueError as exc:
            raise SceneError(f"parameters.{key}: {exc}") from None
    try:
        scene = scene_from_dict(data, f"scene {sweep.scene!r} with [set]")
    except SceneError as exc:
        raise SceneError(f"set: {exc}") from None
    names = [m.column for m in sweep.metrics]
    clash = {n for n in names if names.count(n) > 1} | (set(names) & set(reserved_columns(sweep)))
    if clash:
        i = next(i for i, n in enumerate(names) if n in clash)
        raise SceneError(f"metrics[{i}].name: the summary column {names[i]!r} is taken; "
                         "give the metric another name")
    check_metrics(sweep.metrics, scene)


def reserved_columns(sweep: Sweep) -> list[str]:
    return ["point", *sweep.parameters, "seed", "status", "exit_code", "wall_s", "message"]


# --- points -------------------------------------------------------------------------------
def combinations(sweep: Sweep) -> list[dict]:
    keys = list(sweep.parameters)
    if not keys:
        return [{}]
    if sweep.combine == "zip":
        rows = zip(*sweep.parameters.values())
    else:
        rows = itertools.product(*sweep.parameters.values())
    return [dict(zip(keys, row)) for row in rows]


def point_id(data: dict, options: dict) -> str:
    """A short hash of the resolved scene dict and the run options (canonical JSON)."""
    text = json.dumps({"scene": data, "options": options}, sort_keys=True,
                      separators=(",", ":"), allow_nan=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:ID_LENGTH]


def resolve_points(sweep: Sweep) -> list[Point]:
    """Every point of the sweep, in order: parameter combinations (outer) x seeds (inner)."""
    from streamsim.core.scene import scene_from_dict
    from streamsim.families.registry import family_for_tables
    family = family_for_tables(sweep.base)
    options = sweep.run_options(family)
    points = []
    seeds = sweep.seeds if sweep.seeds is not None else (None,)
    for values in combinations(sweep):
        for seed in seeds:
            data = copy.deepcopy(sweep.base)
            for key, value in {**sweep.fixed, **values}.items():
                set_path(data, key, value)          # checked to reach in by load_sweep
            if seed is not None:
                data["seed"] = seed
            _run_length(sweep, data, family)
            pid = point_id(data, options)
            point = Point(index=len(points), values=values, seed=seed, data=data,
                          options=options, id=pid)
            try:
                point.scene = scene_from_dict(copy.deepcopy(data), f"{sweep.path}: point {pid}")
            except SceneError as exc:
                point.error = str(exc)
            if point.scene is not None:
                from streamsim.sweeps.metrics import check_point
                check_point(sweep, point)
            if seed is None and point.scene is not None:
                point.seed = point.scene.seed
            elif seed is None and isinstance(data.get("seed"), int):
                point.seed = data["seed"]
            points.append(point)
    _check_unknown_keys(sweep, points)
    return points


def _run_length(sweep: Sweep, data: dict, family) -> None:
    if sweep.steps is not None and family.fixed_dt:
        data.setdefault("time", {})
        if isinstance(data["time"], dict):
            data["time"]["steps"] = sweep.steps
    if sweep.end_time is not None:
        if family.fixed_dt:
            t = data.get("time")
            dt = t.get("dt") if isinstance(t, dict) else None
            if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0 \
                    and math.isfinite(dt):
                t["steps"] = max(1, math.ceil(sweep.end_time / dt - 1e-9))
            # else: scene_from_dict names time.dt for this point
        elif family.name == "sph" and isinstance(data.get("sph"), dict):
            data["sph"]["t_end"] = sweep.end_time
        else:
            raise SceneError(f"{sweep.path}: end_time: a {family.name} scene has no end "
                             "time; give steps")


def _check_unknown_keys(sweep: Sweep, points: list[Point]) -> None:
    """A parameter whose key the scene schema does not know is the sweep's error, not a
    failure of every point."""
    for key in sweep.parameters:
        for p in points:
            if p.error and f": {key}: unknown key" in p.error:
                detail = p.error.split(f": {key}: ", 1)[1]
                raise SceneError(f"{sweep.path}: parameters.{key}: {detail}")


def describe_values(values: dict) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values.items())


def scene_toml(data: dict) -> str:
    """The resolved scene as TOML text (tomli-w; floats round-trip exactly)."""
    import tomli_w
    return tomli_w.dumps(data)


__all__ = [
    "MetricSpec",
    "Point",
    "Sweep",
    "combinations",
    "load_sweep",
    "point_id",
    "resolve_points",
    "resolve_sweep",
    "scene_toml",
    "set_path",
    "split_path",
]
