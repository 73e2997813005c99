"""The N-body physics family: scenes with an ``[nbody]`` table.

The plan: the all-pairs gather ``nbody_accelerate`` (streamsim/families/nbody/passes.py)
feeds the integrator's kick/drift or Runge-Kutta stage passes
(streamsim/core/passes/gather.py); local force terms and boundaries of the scene
still apply. Initial states come from a ``[generator]`` table (kepler,
plummer, galaxies) or from the usual particle layouts. Diagnostics (energies,
linear and angular momentum, centre of mass) are computed on the device.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from streamsim.core.integrators import get_integrator
from streamsim.core.params import local_physics
from streamsim.core.passes.gather import RK_ATTRIBUTES, gather_passes
from streamsim.core.passes.local import LocalPass
from streamsim.core.plan import PLAN_BUILDERS, Plan, local_attributes
from streamsim.core.scene import Scene
from streamsim.core.schema import between, ge, gt, meta, parse
from streamsim.core.state import AttributeSpec
from streamsim.errors import SceneError
from streamsim.families.nbody import reference
from streamsim.families.nbody.passes import NBodyAccelerate, nbody_diagnostics

HENON_PLUMMER_SCALE = 3 * math.pi / 16    # Plummer scale radius in Henon units (G = M = 1, E = -1/4)


@dataclass(frozen=True, kw_only=True)
class Kepler:
    """Two bodies on a Kepler orbit, starting at pericentre, centre of mass at rest at the origin."""
    type: str = meta("kepler", doc="generator type")
    m1: float = meta(0.6, doc="mass of body 1", unit="kg", check=gt(0.0))
    m2: float = meta(0.4, doc="mass of body 2", unit="kg", check=gt(0.0))
    a: float = meta(1.0, doc="semi-major axis", unit="m", check=gt(0.0))
    e: float = meta(0.5, doc="eccentricity", check=between(0.0, 0.99))


@dataclass(frozen=True, kw_only=True)
class Plummer:
    """A Plummer sphere in virial equilibrium (Aarseth, Henon & Wielen 1974), Henon units by default."""
    type: str = meta("plummer", doc="generator type")
    scale: float = meta(HENON_PLUMMER_SCALE, doc="Plummer radius a (3 pi / 16 = Henon units)",
                        unit="m", check=gt(0.0))
    total_mass: float = meta(1.0, doc="total mass M", unit="kg", check=gt(0.0))


@dataclass(frozen=True, kw_only=True)
class Galaxies:
    """Two equal Plummer spheres on a collision course along x."""
    type: str = meta("galaxies", doc="generator type")
    scale: float = meta(HENON_PLUMMER_SCALE, doc="Plummer radius of each", unit="m", check=gt(0.0))
    total_mass: float = meta(1.0, doc="mass of both together", unit="kg", check=gt(0.0))
    separation: float = meta(6.0, doc="initial centre distance", unit="m", check=gt(0.0))
    impact: float = meta(1.0, doc="impact parameter (offset along y)", unit="m", check=ge(0.0))
    speed: float = meta(0.5, doc="initial approach speed of each sphere", unit="m/s", check=ge(0.0))


GENERATORS = {"kepler": Kepler, "plummer": Plummer, "galaxies": Galaxies}


def kepler_state(g: Kepler, G: float) -> dict:
    """Pericentre r_p = a (1 - e), relative speed v_p = sqrt(G M (1 + e) / (a (1 - e)))."""
    M = g.m1 + g.m2
    rp = g.a * (1 - g.e)
    vp = math.sqrt(G * M * (1 + g.e) / (g.a * (1 - g.e)))
    x = np.array([[-g.m2 / M * rp, 0, 0], [g.m1 / M * rp, 0, 0]])
    v = np.array([[0, -g.m2 / M * vp, 0], [0, g.m1 / M * vp, 0]])
    return {"position": x, "velocity": v, "mass": np.array([g.m1, g.m2])}


def generate(scene: Scene) -> tuple[dict, bool]:
    """(initial arrays, per-body masses?) for an N-body scene."""
    raw = dict(scene.generator)
    kind = raw.get("type")
    if kind not in GENERATORS:
        raise SceneError(f"{scene.path}: generator.type: must be one of "
                         f"{', '.join(GENERATORS)}; got {kind!r}")
    try:
        g = parse(GENERATORS[kind], raw, "generator")
    except SceneError as exc:
        raise SceneError(f"{scene.path}: {exc}") from None
    G = scene.nbody.G
    if kind == "kepler":
        return kepler_state(g, G), True
    n = scene.particles.count
    if n < 2:
        raise SceneError(f"{scene.path}: particles.count: an N-body {kind} needs >= 2 bodies")
    if kind == "plummer":
        x, v = reference.plummer(n, seed=scene.seed, scale=g.scale, G=G, total_mass=g.total_mass)
    else:
        half = n // 2
        xa, va = reference.plummer(half, seed=scene.seed, scale=g.scale, G=G,
                                   total_mass=g.total_mass / 2)
        xb, vb = reference.plummer(n - half, seed=scene.seed + 1, scale=g.scale, G=G,
                                   total_mass=g.total_mass / 2)
        offset = np.array([g.separation / 2, g.impact / 2, 0.0])
        push = np.array([g.speed, 0.0, 0.0])
        x = np.concatenate([xa - offset, xb + offset])
        v = np.concatenate([va + push, vb - push])
    total = g.total_mass
    return {"position": x, "velocity": v, "mass_each": total / n}, False


def nbody_plan(scene: Scene, precision: str) -> Plan | None:
    if scene.nbody is None:
        return None
    if scene.emitter is not None:
        raise SceneError(f"{scene.path}: emitter: an N-body scene cannot have an emitter")
    integrator = get_integrator(scene.integrator)
    if scene.generator is not None:
        initial, per_body = generate(scene)
    else:
        from streamsim.core.initial import initial_state
        initial = initial_state(scene)
        per_body = "mass" in initial
        if not per_body:
            initial["mass_each"] = scene.particles.mass
    mass_each = initial.pop("mass_each", 1.0)
    if scene.compensated:
        initial["carry"] = np.zeros_like(initial["position"])
    n = initial["position"].shape[0]

    lp = local_physics(scene, integrator)
    defines = dict(lp.defines, **integrator.defines())
    if scene.compensated:
        defines["COMPENSATED"] = None
    params = lp.array("float64")
    attributes = local_attributes(scene)
    if per_body:
        attributes.append(AttributeSpec("mass", pingpong=False))
    if integrator.family == "rk":
        attributes += [AttributeSpec(a, 3) for a in RK_ATTRIBUTES]
        for a in RK_ATTRIBUTES:
            initial[a] = np.zeros((n, 3))
    nb = scene.nbody
    common = dict(G=nb.G, eps=nb.softening, mass=1.0 if per_body else mass_each,
                  per_body_mass=per_body, compensated=nb.compensated)
    gather = NBodyAccelerate(**common)
    gather_at_stage = _StageGather(**common)
    collide = None
    if lp.has_boundaries:
        collide = LocalPass("collide", reads=("position", "velocity"),
                            writes=("position", "velocity"), defines=dict(defines), params=params,
                            integrator=integrator)
    prologue, passes = gather_passes(integrator, gather, gather_at_stage, defines, params,
                                     scene.compensated, collide)

    def diagnostics(sim, arrays):
        mass = None if per_body else mass_each
        if sim.backend_name == "opencl":
            return nbody_diagnostics(sim.backend.state, nb.G, nb.softening, mass)
        m = arrays["mass"] if per_body else mass_each
        return reference.diagnostics(arrays["position"], arrays["velocity"], nb.G, nb.softening, m)
    diagnostics.columns = ("potential_energy", "total_energy", "angular_momentum_x",
                           "angular_momentum_y", "angular_momentum_z", "centre_of_mass_x",
                           "centre_of_mass_y", "centre_of_mass_z")

    plan = Plan(scene, precision, attributes, passes, prologue=prologue,
                notes=[f"all-pairs gather: {integrator.force_evaluations} per step "
                       f"({n * n} pair interactions each)"],
                extra_diagnostics=diagnostics, initial_state=lambda: dict(initial),
                mass_each=None if per_body else mass_each)
    return plan


class _StageGather(NBodyAccelerate):
    """The gather at a Runge-Kutta stage point: reads stage_position instead of position."""

    def __post_init__(self):
        super().__post_init__()
        self.reads = ("stage_position",)

    def arguments(self, state, uniforms):
        args = super().arguments(state, uniforms)
        return [state.src("stage_position") if a is state.src("position") else a for a in args]

    def reference(self, arrays, scratch, uniforms):
        return super().reference(dict(arrays, position=arrays["stage_position"]), scratch, uniforms)


PLAN_BUILDERS.append(nbody_plan)
