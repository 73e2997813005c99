"""OpenCL passes against their numpy twins, and the reproducibility guarantees.

Tolerances:
* float64 OpenCL vs float64 numpy: the same operations in the same order
  (FP contraction off, correctly rounded divide/sqrt), so they differ only
  where a transcendental (exp, expm1, sin, cos) differs by an ulp: 1e-14
  relative over 20 steps is ~50 ulps of 2^-52, far above what we see (< 1e-16)
  and far below any real bug.
* float32 OpenCL vs float64 numpy: each step adds a few float32 ulps
  (2^-24 ~ 6e-8) per operation, ~10 operations per step, so 20 steps may
  reach 20 * 10 * 6e-8 = 1.2e-5 relative.
* float32 OpenCL vs float32 numpy with no transcendental in the path:
  bit-identical, because the operation order is the same.
"""
import dataclasses

import numpy as np
import pytest
from helpers import rel
from scenes_for_tests import SHAPES, scene_dict

from streamsim.core.scene import scene_from_dict
from streamsim.core.simulation import Simulation

CASES = [
    (("gravity",), "symplectic_euler"),
    (("drag",), "leapfrog"),
    (("attractors",), "rk4"),
    (("attractors",), "yoshida4"),
    (("spring",), "leapfrog"),
    (("boundaries",), "leapfrog"),
    (("emitter",), "euler"),
    (("emitter", "drag"), "leapfrog"),
]
NO_TRANSCENDENTALS = {("gravity",), ("attractors",), ("boundaries",), ("spring",)}
STEPS = 20




def run(scene, steps=STEPS, **kw):
    sim = Simulation(scene, **kw)
    sim.step(steps)
    return sim.state()


@pytest.mark.parametrize("fuse", [True, False], ids=["fused", "unfused"])
@pytest.mark.parametrize("features,integrator", CASES, ids=[f"{'+'.join(f)}-{i}" for f, i in CASES])
def test_opencl_matches_numpy_reference(device, features, integrator, fuse):
    scene = scene_from_dict(scene_dict(features, integrator, fuse=fuse))
    want = run(scene, backend="numpy")                       # float64 reference
    got64 = run(scene, precision="float64", device=device)
    got32 = run(scene, precision="float32", device=device)
    for name in ("position", "velocity"):
        assert rel(got64[name], want[name], 1e-14), name
        assert rel(got32[name], want[name], 1.2e-5), name
    for name in ("births", "alive"):
        if name in want:
            assert np.array_equal(got64[name], want[name]), name
    if "lifetime" in want:
        assert rel(got64["lifetime"], want["lifetime"], 1e-14)
    if features in NO_TRANSCENDENTALS:
        want32 = run(scene, backend="numpy", precision="float32")
        for name in ("position", "velocity"):
            assert np.array_equal(got32[name], want32[name]), f"{name} not bit-identical"


@pytest.mark.parametrize("shape", SHAPES)
def test_each_emitter_shape_matches_reference(device, shape):
    d = scene_dict(("emitter",), "symplectic_euler")
    d["emitter"]["shape"] = shape
    d["emitter"]["size"] = [0.3, 0.1, 0.2]
    scene = scene_from_dict(d)
    want = run(scene, steps=12, backend="numpy")
    got = run(scene, steps=12, precision="float64", device=device)
    assert want["births"].sum() > scene.particles.count   # rebirths happened
    for name in ("position", "velocity", "lifetime"):
        assert rel(got[name], want[name], 1e-14), name
    assert np.array_equal(got["births"], want["births"])


@pytest.mark.parametrize("features,integrator", CASES[1:], ids=[f"{'+'.join(f)}-{i}" for f, i in CASES[1:]])
def test_fused_and_unfused_plans_are_bit_identical(device, features, integrator):
    fused = run(scene_from_dict(scene_dict(features, integrator, fuse=True)), device=device)
    split = run(scene_from_dict(scene_dict(features, integrator, fuse=False)), device=device)
    for name in fused:
        assert np.array_equal(fused[name], split[name]), name


def test_runs_are_bitwise_reproducible_across_work_group_sizes(device):
    scene = scene_from_dict(scene_dict(("emitter", "drag", "boundaries"), "leapfrog"))
    scene = scene.replace(particles=dataclasses.replace(scene.particles, count=1237))  # not a multiple
    results = [run(scene, device=device, local_size=ls) for ls in (None, None, 1, 7, 64)]
    for other in results[1:]:
        for name in results[0]:
            assert np.array_equal(results[0][name], other[name]), name


def test_different_seeds_give_different_emission(device):
    d = scene_dict(("emitter",), "euler")
    a = run(scene_from_dict(d), device=device)
    b = run(scene_from_dict(dict(d, seed=6)), device=device)
    assert not np.array_equal(a["position"], b["position"])
