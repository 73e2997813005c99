"""The stream rule, checked for every pass of every bundled scene's plan, every pass
the particle planner can build, and the render pack.

Each pass runs, inside a real step and in the step's order, with every output
pre-filled with a sentinel (all bits set: a NaN pattern no arithmetic produces,
and 0xFFFFFFFF for counters); afterwards every output element must have been
overwritten and every input buffer (the src of every pair, every constant, the
scratch it reads) must be bit-identical to before. The one documented exception
is the neighbour grid's sort (``GridSort``: its radix passes scatter by sorted
slot); tests/test_grid.py checks it exactly against a brute force instead.
"""
import dataclasses

import numpy as np
import pyopencl as cl
import pytest
from scenes_for_tests import scene_dict

from streamsim.core.grid import GridSort
from streamsim.core.scene import load_scene, scene_from_dict
from streamsim.core.simulation import Simulation
from streamsim.families.kinematic.family import colour_by as kinematic_colour
from streamsim.families.sph.family import sph_config
from streamsim.render.pack import PackRender
from streamsim.resources import bundled_scenes

VARIANTS = [
    (("gravity",), "symplectic_euler", {}),
    (("drag",), "leapfrog", {}),
    (("attractors",), "rk4", {}),
    (("boundaries",), "yoshida4", {}),
    (("emitter",), "euler", {}),
    (("emitter", "drag"), "leapfrog", {"compensated": True}),
]


def _bytes(queue, buf):
    host = np.empty(buf.size, dtype=np.uint8)
    cl.enqueue_copy(queue, host, buf)
    return host


@pytest.mark.parametrize("fuse", [True, False], ids=["fused", "unfused"])
@pytest.mark.parametrize("features,integrator,top", VARIANTS,
                         ids=[f"{'+'.join(f)}-{i}" for f, i, _ in VARIANTS])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_every_pass_writes_only_its_outputs(device, features, integrator, top, fuse, precision):
    scene = scene_from_dict(scene_dict(features, integrator, fuse=fuse, **top))
    _check_passes(device, scene, precision)


@pytest.mark.parametrize("integrator", ["leapfrog", "yoshida4", "rk4", "euler"])
def test_gather_plans_follow_the_stream_rule(device, integrator):
    import dataclasses

    from streamsim.core.scene import load_scene
    from streamsim.resources import SCENE_DIR
    scene = load_scene(SCENE_DIR / "kepler.toml").replace(integrator=integrator)
    if integrator == "rk4":     # with a boundary and a local force too
        scene = scene_from_dict(dict(scene_dict(("boundaries",), "rk4"),
                                     nbody={"G": 1.0, "softening": 0.05}))
        scene = scene.replace(particles=dataclasses.replace(scene.particles, count=300))
    _check_passes(device, scene)


def small(scene):
    """A bundled scene at a size the byte-by-byte check can afford (same plan)."""
    if scene.family == "sph":
        cfg = sph_config(scene)
        return scene.replace(tables={"sph": cfg.replace(dx=cfg.fluid_size[0] / 8)})
    count = {"particles": 1000, "kinematic": 1024}.get(scene.family, 256)
    if scene.particles.count <= 2:
        return scene
    return scene.replace(particles=dataclasses.replace(scene.particles, count=count))


SHEPARD_EVERY = 3


@pytest.mark.parametrize("path", bundled_scenes() + ["dambreak+shepard"],
                         ids=lambda p: getattr(p, "stem", p))
def test_every_pass_of_every_bundled_scene(device, path):
    if path == "dambreak+shepard":            # the every-k-steps passes of SPH
        scene = small(load_scene("dambreak"))
        cfg = sph_config(scene).replace(shepard_every=SHEPARD_EVERY)
        scene = scene.replace(tables={"sph": cfg})
        checked = _check_passes(device, scene, steps=SHEPARD_EVERY)
        assert "sph_density" in checked
    else:
        _check_passes(device, small(load_scene(path)))


def _check_passes(device, scene, precision=None, steps=3):
    """Run ``steps`` steps (a state with live and dead particles, scratch buffers made),
    then one step pass by pass with each pass checked; then the render pack. Returns
    the names of the passes checked."""
    sim = Simulation(scene, precision=precision, device=device)
    sim.step(steps)
    state, queue = sim.device_state, device.queue
    uniforms = sim._uniforms()
    checked = []
    for p in sim.plan.passes:
        if not p.runs(uniforms.step):
            continue
        if isinstance(p, GridSort):            # the documented exception: run it, unchecked
            p.enqueue(queue, state, uniforms)
            continue
        _check_one(p, state, queue, uniforms)
        state.swap(p.writes)
        checked.append(p.name)
    colour = kinematic_colour(scene) if scene.family == "kinematic" else "speed"
    pack = PackRender.for_specs(sim.plan.attributes, colour_by=colour)
    pack.build(device.context, sim.precision)
    pack.arguments(state, uniforms)           # makes its scratch buffers
    _check_one(pack, state, queue, uniforms)
    return checked + [pack.name]


def _check_one(p, state, queue, uniforms):
    outputs = [(n, state.dst(n), state.dst(n).size) for n in p.writes]
    outputs += [(n, state.scratch[n], p.written_bytes(state, n)) for n in p.writes_scratch]
    out_ptrs = {b.int_ptr for _, b, _ in outputs}
    inputs = ([state.src(n) for n in state.pairs] + list(state.constants.values())
              + [state.scratch[n] for n in p.reads_scratch])
    inputs = [b for b in inputs if b.int_ptr not in out_ptrs]
    for _, buf, _ in outputs:
        cl.enqueue_fill_buffer(queue, buf, np.uint8(0xFF), 0, buf.size)
    before = [_bytes(queue, b) for b in inputs]
    p.enqueue(queue, state, uniforms)
    queue.finish()
    for b, old in zip(inputs, before):
        assert np.array_equal(_bytes(queue, b), old), f"{p.name} modified an input buffer"
    for name, buf, used in outputs:
        words = _bytes(queue, buf)[:used].view(np.uint32)
        assert not np.any(words == 0xFFFFFFFF), f"{p.name} left {name} elements unwritten"
