"""N-body through the engine: Kepler orbit, convergence orders, conservation.

The e = 0.5 Kepler orbit (a = 1, G M = 1) has period T = 2 pi; after one
period both bodies are back at their starting points (the analytic orbit),
so the position error after T measures the integrator's global error.
"""
import dataclasses
import math

import numpy as np
import pytest

from streamsim.core.integrators import INTEGRATORS
from streamsim.core.scene import load_scene
from streamsim.core.simulation import Simulation
from streamsim.resources import SCENE_DIR

KEPLER = load_scene(SCENE_DIR / "kepler.toml")
T = 2 * math.pi


def kepler(integrator, dt, precision="float64", **changes):
    scene = KEPLER.replace(integrator=integrator, time=dataclasses.replace(KEPLER.time, dt=dt),
                           **changes)
    return scene


def error_after_period(device, integrator, dt):
    steps = round(T / dt)
    sim = Simulation(kepler(integrator, T / steps), precision="float64", device=device)
    x0 = sim.state()["position"].copy()
    sim.step(steps)
    return np.linalg.norm(sim.state()["position"] - x0)


ORDER_DT = {"leapfrog": 2 * math.pi / 800, "yoshida4": 2 * math.pi / 200, "rk4": 2 * math.pi / 400,
            "symplectic_euler": 2 * math.pi / 4000, "euler": 2 * math.pi / 20000}


# (symplectic Euler is left out: it is conjugate to leapfrog, so its error at whole
# periods of this orbit converges faster than its order 1; tests/test_physics.py checks it)
@pytest.mark.parametrize("name", ["leapfrog", "yoshida4", "rk4"])
def test_kepler_order_of_convergence(device, name):
    dt = ORDER_DT[name]
    e1 = error_after_period(device, name, dt)
    e2 = error_after_period(device, name, dt / 2)
    observed = math.log2(e1 / e2)
    assert abs(observed - INTEGRATORS[name].order) < 0.2, f"{name}: observed order {observed:.2f}"


def test_kepler_returns_after_one_period(device):
    # Yoshida-4 with T/6283 steps: error ~ C dt^4 with C of order 10 at e = 0.5 -> < 1e-8
    assert error_after_period(device, "yoshida4", T / 6283) < 1e-8


@pytest.mark.parametrize("integrator", ["leapfrog", "rk4"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_plummer_conserves_momentum_and_matches_reference(device, integrator, precision):
    scene = load_scene(SCENE_DIR / "plummer.toml")
    scene = scene.replace(integrator=integrator,
                          particles=dataclasses.replace(scene.particles, count=300))
    sim = Simulation(scene, precision=precision, device=device)
    ref = Simulation(scene, backend="numpy")
    sim.step(10)
    ref.step(10)
    got, want = sim.state(), ref.state()
    # float64: same arithmetic up to summation order in the gather: 1e-12 relative;
    # float32: ~sqrt(N) 2^-24 per force sum, 10 steps: 1e-5
    tol = 1e-12 if precision == "float64" else 1e-5
    for name in ("position", "velocity"):
        assert np.linalg.norm(got[name] - want[name]) / np.linalg.norm(want[name]) < tol
    row = sim.plan.diagnostics(sim, got)
    # momentum: each pair force cancels to round-off; |p| / (M * v_typ ~ 0.7) below
    # N ulps of the precision
    ulp = 2.0 ** -23 if precision == "float32" else 2.0 ** -52
    p = np.array([row[f"momentum_{a}"] for a in "xyz"])
    assert np.linalg.norm(p) < 300 * ulp


def test_energy_error_shrinks_with_order(device):
    # Largest relative energy error over ~2 periods, sampled at golden-ratio spaced
    # steps: never at whole periods, where time-symmetric methods return to their
    # starting energy and read rounding noise. Leapfrog's error is O(dt^2) (~1e-3 at
    # pericentre of e = 0.5 with T/400), Yoshida-4's O(dt^4): yoshida4 << leapfrog.
    golden = (math.sqrt(5) - 1) / 2
    samples = sorted({int(800 * ((k * golden) % 1.0)) + 1 for k in range(1, 25)})
    errors = {}
    for name in ("leapfrog", "yoshida4"):
        sim = Simulation(kepler(name, T / 400), device=device)
        worst = 0.0
        for step in samples:
            sim.step(step - sim.steps_done)
            row = sim.plan.diagnostics(sim, sim.state())
            worst = max(worst, abs(row["total_energy"] + 0.12) / 0.12)   # E = -G m1 m2 / (2a)
        errors[name] = worst
    assert all(s % 400 for s in samples)            # no sample at a whole period
    assert 1e-5 < errors["leapfrog"] < 1e-2
    assert 0 < errors["yoshida4"] < errors["leapfrog"] / 50


@pytest.mark.slow
def test_leapfrog_energy_bounded_over_ten_thousand_orbits(device):
    dt = T / 200
    sim = Simulation(kepler("leapfrog", dt), device=device)
    rng = np.random.default_rng(3)
    errors = []
    while sim.steps_done < 200 * 10_000:
        sim.step(int(rng.integers(5000, 15000)))       # irregular sampling: no aliasing
        row = sim.plan.diagnostics(sim, sim.state())
        errors.append(abs(row["total_energy"] + 0.12) / 0.12)
    early, late = max(errors[:20]), max(errors[-20:])
    assert late < 2 * early, (early, late)             # bounded: no secular growth
