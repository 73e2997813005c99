"""The pass plan: which passes one step runs, with which defines, over which buffers.

``build_plan(scene, precision)`` is the only place that decides what a scene
gets: attributes are allocated only when used (no age buffer without an
emitter, no mass buffer for equal masses), force terms and boundaries are
compiled in only when present, and per-particle passes are fused into one
kernel unless the scene says ``fuse = false``. Physics families that need
their own passes (N-body, SPH, kinematic motion) register a builder in
``PLAN_BUILDERS``; the first that claims a scene builds its plan.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from streamsim.core.integrators import get_integrator
from streamsim.core.params import local_physics
from streamsim.core.passes.base import Pass
from streamsim.core.passes.local import make_local_passes
from streamsim.core.scene import Scene
from streamsim.core.state import AttributeSpec


@dataclass
class Plan:
    scene: Scene
    precision: str
    attributes: list[AttributeSpec]
    passes: list[Pass]
    notes: list[str] = field(default_factory=list)
    # passes run once after the state is loaded (and after a restore), e.g. the first
    # gather of a leapfrog whose acceleration is then carried from step to step
    prologue: list[Pass] = field(default_factory=list)
    # how to compute diagnostics beyond the generic ones (set by physics families)
    extra_diagnostics: Callable | None = None
    # a family that builds its own initial state (N-body generators, SPH setups)
    initial_state: Callable[[], dict] | None = None
    # every particle's mass when masses are equal and not the scene's particles.mass
    # (an N-body generator's M / N); per-body masses are the constant attribute "mass"
    mass_each: float | None = None

    def bytes_per_particle_step(self, state_like) -> int:
        return sum(p.bytes_per_particle(state_like) for p in self.passes)

    def describe(self, n: int) -> dict:
        shape = _SpecView(self.attributes, self.precision, n)
        buffers = []
        for s in self.attributes:
            copies = 2 if s.pingpong else 1
            buffers.append({"name": s.name, "components": s.components,
                            "dtype": str(s.dtype(self.precision).__name__),
                            "role": "ping-pong" if s.pingpong else "constant",
                            "bytes": copies * s.nbytes(n, self.precision)})
        return {
            "scene": self.scene.path, "precision": self.precision, "particles": n,
            "integrator": self.scene.integrator,
            "passes": [dict(p.describe(), bytes_per_particle=p.bytes_per_particle(shape))
                       for p in self.passes],
            "prologue": [p.name for p in self.prologue],
            "buffers": buffers,
            "bytes_per_particle_step": self.bytes_per_particle_step(shape),
            "notes": list(self.notes),
        }


class _SpecView:
    """What Pass.bytes_per_particle needs of a state, without allocating one."""

    def __init__(self, specs, precision, n):
        self.specs = {s.name: s for s in specs}
        self.precision, self.n = precision, n


def local_attributes(scene: Scene) -> list[AttributeSpec]:
    specs = [AttributeSpec("position", 3), AttributeSpec("velocity", 3)]
    if scene.compensated:
        specs.append(AttributeSpec("carry", 3))
    if scene.emitter is not None:
        specs += [AttributeSpec("age"), AttributeSpec("lifetime"),
                  AttributeSpec("births", kind="uint32")]
    return specs


def local_plan(scene: Scene, precision: str) -> Plan:
    """Independent particles: emit -> integrate (local forces) -> collide."""
    integrator = get_integrator(scene.integrator)
    lp = local_physics(scene, integrator)
    defines = dict(lp.defines, **integrator.defines())
    if scene.compensated:
        defines["COMPENSATED"] = None
    attributes = local_attributes(scene)
    passes = make_local_passes([a.name for a in attributes], defines, lp.array("float64"),
                               scene.seed, scene.fuse, scene.emitter is not None,
                               lp.has_boundaries, integrator)
    notes = []
    if scene.fuse and len(passes) == 1:
        notes.append("emit, integrate and collide fused into one pass (advance)")
    notes.append("per-particle passes run LANES particles per work-item: 16 (float32) or 8 "
                 "(float64) on a CPU device, 1 on a GPU (kernels/lanes.h); same results")
    return Plan(scene, precision, attributes, passes, notes)


# Builders for physics families with passes of their own; each returns a Plan or None.
PLAN_BUILDERS: list[Callable[[Scene, str], Plan | None]] = []


def build_plan(scene: Scene, precision: str | None = None) -> Plan:
    from streamsim.families.kinematic import (
        family as kinematic_plan,
    )  # noqa: F401  (registers the [kinematic] builder)
    precision = precision or scene.precision
    from streamsim.families.nbody import (
        family as nbody_plan,
    )  # noqa: F401  (registers the N-body family)
    for builder in PLAN_BUILDERS:
        plan = builder(scene, precision)
        if plan is not None:
            return plan
    return local_plan(scene, precision)
