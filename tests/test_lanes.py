"""LANES particles per work-item (kernels/lanes.h) changes the code, not the numbers.

Every per-particle pass runs the scalar arithmetic lane by lane, so a run with
lanes = 4, 8 or 16 must give the bits of the one-particle-per-work-item run
(lanes = 1, the stream model as GPUs run it), for every feature the planner
compiles in, with a particle count that leaves a tail (n % lanes != 0) for the
one-particle build. The shuffle masks of build.lane_defines are checked by
the same runs: a wrong mask moves a component to another particle.
"""
import pytest
from scenes_for_tests import FEATURES, SHAPES, scene_dict

from streamsim.core.build import default_lanes, lane_defines
from streamsim.core.scene import scene_from_dict
from streamsim.core.simulation import Simulation
from streamsim.errors import StreamsimError

N_WITH_TAIL = 1000 + 13           # 1013 = 63 blocks of 16 + a tail of 5
STEPS = 12


def run(d, lanes, precision, steps=STEPS, **kw):
    sim = Simulation(scene_from_dict(d), precision=precision, lanes=lanes, **kw)
    sim.step(steps)
    return sim.state()


def assert_same_bits(got, want, label):
    for name in want:
        assert got[name].tobytes() == want[name].tobytes(), f"{label}: {name}"


CASES = [(f,) for f in FEATURES] + [("emitter", "drag"), ("spring", "boundaries")]


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("features", CASES, ids=lambda f: "+".join(f))
def test_lanes_give_the_bits_of_one_particle_per_work_item(device, features, precision):
    d = scene_dict(features)
    d["particles"]["count"] = N_WITH_TAIL
    want = run(d, 1, precision, device=device)
    for lanes in (4, 8, 16):
        assert_same_bits(run(d, lanes, precision, device=device), want, f"lanes={lanes}")


@pytest.mark.parametrize("integrator", ["leapfrog", "yoshida4", "rk4"])
@pytest.mark.parametrize("fuse", [True, False])
def test_lanes_with_every_integrator_fused_and_not(device, integrator, fuse):
    d = scene_dict(("drag", "attractors"), integrator, fuse=fuse)
    d["particles"]["count"] = N_WITH_TAIL
    want = run(d, 1, "float32", device=device)
    assert_same_bits(run(d, 16, "float32", device=device), want, integrator)


@pytest.mark.parametrize("shape", SHAPES)
def test_lanes_with_every_emitter_shape_and_kahan(device, shape):
    d = scene_dict(("emitter",), compensated=True)
    d["emitter"]["shape"] = shape
    d["particles"]["count"] = N_WITH_TAIL
    want = run(d, 1, "float32", steps=30, device=device)   # lifetimes 0.02-0.04 s: several rebirths
    assert want["births"].max() >= 3
    assert_same_bits(run(d, 16, "float32", steps=30, device=device), want, shape)


def test_lanes_in_gather_plans_kick_drift_and_rk_stages(device):
    """N-body plans run their kick/drift (leapfrog) or rk_stage passes with lanes."""
    for integrator in ("leapfrog", "rk4"):
        d = {"description": "pairs", "seed": 3, "integrator": integrator,
             "particles": {"count": 203, "layout": "random_box", "min": [-1, -1, -1],
                           "max": [1, 1, 1]},
             "time": {"dt": 1e-3, "steps": 5},
             "forces": [{"type": "gravity"}, {"type": "linear_drag", "k": 0.2}],
             "nbody": {"G": 1.0, "softening": 0.1}}
        want = run(d, 1, "float64", steps=5, device=device)
        assert_same_bits(run(d, 8, "float64", steps=5, device=device), want, integrator)


@pytest.mark.parametrize("n", [1, 5, 16, 17])
def test_counts_below_and_around_one_block(device, n):
    d = scene_dict(("boundaries",))
    d["particles"]["count"] = n
    want = run(d, 1, "float32", device=device)
    assert_same_bits(run(d, 16, "float32", device=device), want, f"n={n}")


def test_any_work_group_size_gives_the_same_bits(device):
    d = scene_dict(("emitter", "drag"))
    d["particles"]["count"] = N_WITH_TAIL
    want = run(d, 16, "float32", device=device)
    for local_size in (1, 7, 64):
        assert_same_bits(run(d, 16, "float32", device=device, local_size=local_size), want,
                         f"local_size={local_size}")


def test_cpu_devices_get_one_avx512_register_of_lanes(device):
    if not device.cl_device.type & 2:          # CL_DEVICE_TYPE_CPU
        pytest.skip("not a CPU device")
    assert default_lanes(device.cl_device, "float32") == 16
    assert default_lanes(device.cl_device, "float64") == 8
    sim = Simulation(scene_from_dict(scene_dict()), device=device)
    assert sim.describe_plan()["passes"][0]["lanes"] == 16


def test_masks_are_permutations_and_bad_widths_are_refused():
    for lanes in (4, 8, 16):
        d = lane_defines(lanes)
        deint = [[int(k) for k in d[f"LANE_DEINT_{c}_C"].split(",")] for c in "XYZ"]
        ab = [[int(k) for k in d[f"LANE_DEINT_{c}_AB"].split(",")] for c in "XYZ"]
        # element gathered into lane j of component c: 3 j + c, from a|m then c
        for c in range(3):
            got = [ab[c][k] if k < lanes else 2 * lanes + (k - lanes) for k in deint[c]]
            assert got == [3 * j + c for j in range(lanes)]
    with pytest.raises(StreamsimError, match="lanes must be one of"):
        lane_defines(3)
