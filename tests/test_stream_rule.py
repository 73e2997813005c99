"""The stream rule, checked for every pass the planner can build.

Each pass runs with every output pre-filled with a sentinel (all bits set:
a NaN pattern no arithmetic produces, and 0xFFFFFFFF for counters); afterwards
every output element must have been overwritten and every input buffer must
be bit-identical to before.
"""
import numpy as np
import pyopencl as cl
import pytest
from scenes_for_tests import scene_dict

from streamsim.core.passes.base import StepUniforms
from streamsim.core.scene import scene_from_dict
from streamsim.core.simulation import Simulation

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


def _check_passes(device, scene, precision=None):
    sim = Simulation(scene, precision=precision, device=device)
    sim.step(3)                                  # a state with live and dead particles
    state, queue = sim.backend.state, device.queue
    for p in sim.plan.passes:
        outputs = [state.dst(n) for n in p.writes] + [state.scratch[n] for n in p.writes_scratch]
        inputs = ([state.src(n) for n in p.reads] + [state.constants[n] for n in p.reads_constant]
                  + [state.scratch[n] for n in p.reads_scratch])
        for buf in outputs:
            cl.enqueue_fill_buffer(queue, buf, np.uint8(0xFF), 0, buf.size)
        before = [_bytes(queue, b) for b in inputs]
        p.enqueue(queue, state, StepUniforms(scene.time.dt, sim.time, sim.steps_done))
        queue.finish()
        for b, old in zip(inputs, before):
            assert np.array_equal(_bytes(queue, b), old), f"{p.name} modified an input buffer"
        for name, buf in zip(list(p.writes) + list(p.writes_scratch), outputs):
            words = _bytes(queue, buf).view(np.uint32)
            assert not np.any(words == 0xFFFFFFFF), f"{p.name} left {name} elements unwritten"
        state.swap(p.writes)
