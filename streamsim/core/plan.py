"""The pass plan: which passes one step runs, when, with which defines, over which buffers.

A family (streamsim/families/) builds the plan of a scene; ``Simulation`` runs
it on a backend. Building a plan is pure: no device, no compile, no sampling,
no step, so ``streamsim plan`` shows exactly what a run will do without
running anything. What a plan can say:

* ``attributes``: the state (ping-pong pairs and constants), only what the
  scene uses;
* ``passes``: the step, in order; a pass with a ``when`` schedule runs only on
  the steps it names (SPH's Shepard re-initialisation every k steps);
  ``prologue``: passes run once after loading or restoring a state;
* ``dt``: the fixed time step, or ``dt_scratch``: the scratch buffer the step
  leaves the next dt in (read back after every step: SPH's CFL condition on
  the device); the clock is then the sum of the steps taken;
* ``resources``: device objects the passes share (a parameter table, the
  neighbour grid), made when the backend is built, not when the plan is;
* ``initial_state``: the callable that makes the initial arrays;
* ``present``: the host view of a downloaded state (SPH: id order, pressure);
* ``diagnostics`` and ``diagnostic_columns``: the rows of diagnostics.csv.

``describe()`` returns a ``PlanDescription``: a dict (run.json, ``--json``)
whose ``str()`` is the readable plan ``streamsim plan`` prints.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from streamsim.core.diagnostics import BASE_COLUMNS, base_diagnostics
from streamsim.core.passes.base import Pass
from streamsim.core.state import AttributeSpec

BACKENDS = ("opencl", "numpy")


@dataclass(frozen=True)
class Every:
    """A pass schedule: the steps s >= ``start`` with s % ``k`` == 0 (s counts the steps
    done before this one), or, ``negate``d, every other step."""
    k: int
    start: int = 0
    negate: bool = False

    def runs(self, step: int) -> bool:
        return (step >= self.start and step % self.k == 0) != self.negate

    def __invert__(self) -> Every:
        return Every(self.k, self.start, not self.negate)

    def __str__(self) -> str:
        first = f" from step {self.start}" if self.start else ""
        return (f"except every {self.k} steps{first}" if self.negate
                else f"every {self.k} steps{first}")


def base_rows(sim, arrays) -> dict:
    return base_diagnostics(arrays, sim.particle_mass, sim.steps_done, sim.time)


@dataclass
class Plan:
    scene: object
    precision: str
    n: int                                   # particles
    attributes: list[AttributeSpec]
    passes: list[Pass]
    notes: list[str] = field(default_factory=list)
    prologue: list[Pass] = field(default_factory=list)
    family: str = "particles"
    integrator: str = ""
    dt: float | None = None                  # the fixed step; None with dt_scratch
    dt_scratch: str | None = None            # scratch buffer holding the next dt (adaptive)
    resources: list = field(default_factory=list)
    initial_state: Callable[[], dict] | None = None
    present: Callable[[dict], dict] | None = None
    diagnostics: Callable = base_rows
    diagnostic_columns: list[str] = field(default_factory=lambda: list(BASE_COLUMNS))
    backends: tuple[str, ...] = BACKENDS
    backend_note: str = ""                   # why a backend is missing
    scratch_bytes: int = 0                   # device scratch beside the state (estimate)
    size_key: str = "particles.count"        # the scene key that sets n (memory refusals)
    # every particle's mass when masses are equal and not the scene's particles.mass
    # (an N-body generator's M / N); per-body masses are the constant attribute "mass"
    mass_each: float | None = None

    @property
    def adaptive(self) -> bool:
        return self.dt_scratch is not None

    def all_passes(self) -> list[Pass]:
        return self.prologue + self.passes

    def bytes_per_particle_step(self, state_like=None) -> int:
        shape = state_like or _SpecView(self.attributes, self.precision, self.n)
        return sum(p.bytes_per_particle(shape) for p in self.passes if p.when is None)

    def describe(self) -> PlanDescription:
        shape = _SpecView(self.attributes, self.precision, self.n)
        buffers = []
        for s in self.attributes:
            copies = 2 if s.pingpong else 1
            buffers.append({"name": s.name, "components": s.components,
                            "dtype": str(s.dtype(self.precision).__name__),
                            "role": "ping-pong" if s.pingpong else "constant",
                            "bytes": copies * s.nbytes(self.n, self.precision)})
        passes = []
        for p in self.passes:
            for d in p.describe_all():
                passes.append(dict(d, bytes_per_particle=p.bytes_per_particle(shape))
                              if "bytes_per_particle" not in d and d.get("reads") is not None
                              else d)
        return PlanDescription({
            "scene": self.scene.path, "family": self.family, "precision": self.precision,
            "particles": self.n, "integrator": self.integrator,
            "dt": self.dt if self.dt is not None else f"adaptive (scratch {self.dt_scratch})",
            "passes": passes,
            "prologue": [d["pass"] for p in self.prologue for d in p.describe_all()],
            "buffers": buffers,
            "bytes_per_particle_step": self.bytes_per_particle_step(shape),
            "backends": list(self.backends),
            "notes": list(self.notes),
        })


class _SpecView:
    """What Pass.bytes_per_particle needs of a state, without allocating one."""

    def __init__(self, specs, precision, n):
        self.specs = {s.name: s for s in specs}
        self.precision, self.n = precision, n


class PlanDescription(dict):
    """The plan as data (a dict: run.json, ``streamsim plan --json``); ``str()`` reads it."""

    def __str__(self) -> str:
        return format_plan(self)


def format_plan(plan: dict) -> str:
    from streamsim.core.build import format_define
    lines = [f"{plan['scene']}: {plan['particles']} particles, {plan['precision']}, "
             f"family {plan['family']}, integrator {plan['integrator']}, dt {plan['dt']}"]
    if plan.get("prologue"):
        lines.append(f"once after loading: {', '.join(plan['prologue'])}")
    lines.append("passes per step:")
    for p in plan["passes"]:
        if "reads" not in p:                   # the render pass: not a stream pass over state
            lines.append(f"  {p['pass']}: every {p['every']} steps")
            continue
        defines = " ".join(format_define(k, v) for k, v in p.get("defines", {}).items()
                           if v is not False)
        reads = p.get("reads", []) + p.get("reads_constant", []) + p.get("reads_scratch", [])
        writes = p.get("writes", []) + p.get("writes_scratch", [])
        extra = f", {p['bytes_per_particle']} B/particle" if p.get("bytes_per_particle") else ""
        when = f" [{p['when']}]" if p.get("when") else ""
        lines.append(f"  {p['pass']}{when}: reads {','.join(reads) or '-'}; "
                     f"writes {','.join(writes) or '-'}{extra}")
        if defines:
            lines.append(f"      {defines}")
    lines.append("buffers:")
    for b in plan["buffers"]:
        lines.append(f"  {b['name']}: {b['components']} x {b['dtype']}, {b['role']}, "
                     f"{b['bytes'] / 2**20:.2f} MiB")
    lines.append(f"bytes moved per particle per step: {plan['bytes_per_particle_step']}")
    lines.append(f"backends: {', '.join(plan['backends'])}")
    lines += [f"note: {note}" for note in plan["notes"]]
    return "\n".join(lines)


def build_plan(scene, precision: str | None = None) -> Plan:
    """The plan of ``scene`` from its family (pure: nothing is compiled or run), after
    checking that every number of the scene fits the run's precision."""
    from streamsim.core.scene import check_representable
    from streamsim.families.registry import family_of
    precision = precision or scene.precision
    check_representable(scene, precision)
    return family_of(scene).plan(scene, precision)
