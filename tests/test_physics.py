"""Per-particle physics against exact solutions and invariants.

* circular orbit about a fixed attractor (eps = 0): x(t) = R (cos wt, sin wt, 0),
  w = sqrt(GM / R^3); observed order of each integrator when dt halves;
* projectile with linear drag: v(t) = g/k + (v0 - g/k) e^{-kt} (exact), which the
  splitting methods' exact drag flow reproduces to round-off over a step;
* boundaries: nothing ends up on the wrong side of a plane, a sphere or a box.
"""
import dataclasses
import math

import numpy as np
import pytest
from helpers import rel

from streamsim.core.integrators import INTEGRATORS
from streamsim.core.scene import scene_from_dict
from streamsim.core.simulation import Simulation


def orbit_scene(integrator, dt, steps):
    return scene_from_dict({
        "description": "circular orbit", "integrator": integrator,
        "particles": {"count": 1, "layout": "lattice", "min": [1, 0, 0], "max": [1, 0, 0],
                      "velocity": [0, 1, 0]},
        "forces": [{"type": "attractor", "position": [0, 0, 0], "strength": 1.0, "softening": 0.0}],
        "time": {"dt": dt, "steps": steps}})


def orbit_error(integrator, dt, t_end, device):
    steps = round(t_end / dt)
    sim = Simulation(orbit_scene(integrator, dt, steps), precision="float64", device=device)
    sim.step(steps)
    x = sim.state()["position"][0]
    t = steps * dt
    return np.linalg.norm(x - np.array([math.cos(t), math.sin(t), 0.0]))   # GM = R = 1: w = 1


@pytest.mark.parametrize("name", list(INTEGRATORS))
def test_observed_order_of_convergence(device, name):
    integrator = INTEGRATORS[name]
    # dt chosen so the error stays far above float64 round-off (~1e-13) at the finest dt
    dt = {1: 0.002, 2: 0.02, 4: 0.1}[integrator.order]
    e1 = orbit_error(name, dt, 2.0, device)
    e2 = orbit_error(name, dt / 2, 2.0, device)
    observed = math.log2(e1 / e2)
    assert abs(observed - integrator.order) < 0.2, f"{name}: order {observed:.2f}"


@pytest.mark.parametrize("name", ["symplectic_euler", "leapfrog", "yoshida4", "rk4"])
def test_projectile_with_linear_drag(device, name):
    k, g, v0, dt, steps = 0.7, np.array([0, -9.81, 0]), np.array([3.0, 4.0, 0.0]), 0.01, 100
    scene = scene_from_dict({
        "description": "drag", "integrator": name,
        "particles": {"count": 1, "layout": "lattice", "min": [0, 0, 0], "max": [0, 0, 0],
                      "velocity": list(v0)},
        "forces": [{"type": "gravity", "g": list(g)}, {"type": "linear_drag", "k": k}],
        "time": {"dt": dt, "steps": steps}})
    sim = Simulation(scene, precision="float64", device=device)
    sim.step(steps)
    t = steps * dt
    v_exact = g / k + (v0 - g / k) * math.exp(-k * t)
    x_exact = g * t / k + (v0 - g / k) * (1 - math.exp(-k * t)) / k
    s = sim.state()
    # global error of an order-p method with dt = 0.01: C dt^p with C ~ |g| ~ 10 (order 1 gives 0.1)
    order = INTEGRATORS[name].order
    assert np.linalg.norm(s["velocity"][0] - v_exact) < 10 * dt ** order
    assert np.linalg.norm(s["position"][0] - x_exact) < 10 * dt ** order


def point_scene(integrator, forces, v0, dt, steps):
    return scene_from_dict({
        "description": "one particle", "integrator": integrator,
        "particles": {"count": 1, "layout": "lattice", "min": [0.5, 2, -1], "max": [0.5, 2, -1],
                      "velocity": list(v0)},
        "forces": forces, "time": {"dt": dt, "steps": steps}})


@pytest.mark.parametrize("backend", ["opencl", "numpy"])
def test_leapfrog_is_exact_for_constant_gravity(device, backend):
    # Kick-drift-kick integrates x'' = g exactly: x_n = x0 + v0 t + g t^2 / 2 with t = n dt.
    # What is left is float64 rounding of 1000 steps (~1000 x 2^-53 relative), not the
    # O(dt^2) error of a general force, which at dt = 0.01 would be ~1e-4.
    g, v0, dt, steps = np.array([0.3, -9.81, 0.2]), np.array([3.0, 4.0, -1.0]), 0.01, 1000
    sim = Simulation(point_scene("leapfrog", [{"type": "gravity", "g": list(g)}], v0, dt, steps),
                     backend=backend, precision="float64",
                     device=device if backend == "opencl" else None)
    sim.step(steps)
    t = steps * dt
    s = sim.state()
    assert rel(s["position"][0], np.array([0.5, 2, -1]) + v0 * t + 0.5 * g * t * t, 1e-12)
    assert rel(s["velocity"][0], v0 + g * t, 1e-12)


@pytest.mark.parametrize("name", ["symplectic_euler", "leapfrog", "yoshida4"])
def test_splitting_methods_apply_linear_drag_by_its_exact_flow(device, name):
    # With drag alone each kick multiplies v by exp(-k c dt) (the exact flow, Strang
    # halves), so v_n = v0 exp(-k t) to float64 rounding for any dt: here k dt = 0.5,
    # where any Taylor-type update would be off by percents.
    k, v0, dt, steps = 5.0, np.array([3.0, -4.0, 1.0]), 0.1, 40
    sim = Simulation(point_scene(name, [{"type": "linear_drag", "k": k}], v0, dt, steps),
                     precision="float64", device=device)
    sim.step(steps)
    assert rel(sim.state()["velocity"][0], v0 * math.exp(-k * steps * dt), 1e-12)


def test_leapfrog_orbit_energy_stays_bounded(device):
    # e = 0.5 orbit (pericentre 1, speed sqrt(1.5): a = 2, period 2 pi 2^1.5 = 17.8).
    # Symplectic: the energy error oscillates within O(dt^2) and does not grow.
    # Sampled at irregular (random) intervals so the samples do not alias with the period.
    scene = orbit_scene("leapfrog", 0.02, 0)
    scene = scene.replace(particles=dataclasses.replace(scene.particles,
                                                        velocity=(0.0, math.sqrt(1.5), 0.0)))
    sim = Simulation(scene, precision="float64", device=device)
    rng = np.random.default_rng(0)
    e0 = -0.25                                     # E = -GM / (2a)
    errors = []
    while sim.time < 20 * 17.8:
        sim.step(int(rng.integers(20, 200)))
        s = sim.state()
        x, v = s["position"][0], s["velocity"][0]
        errors.append(abs((0.5 * v @ v - 1 / np.linalg.norm(x)) - e0) / abs(e0))
    quarter = len(errors) // 4
    assert max(errors) < 1e-2                      # O(dt^2 / r_p^2)-sized oscillation
    assert max(errors[-quarter:]) < 1.5 * max(errors[:quarter])   # bounded: no drift


BOUNDARY_SCENE = {
    "description": "walls", "seed": 2, "integrator": "symplectic_euler",
    "particles": {"count": 4000, "layout": "random_box", "min": [-0.9, 0.5, -0.9],
                  "max": [0.9, 1.9, 0.9], "velocity_spread": 5.0},
    "forces": [{"type": "gravity"}],
    "time": {"dt": 0.004, "steps": 300},
}


@pytest.mark.parametrize("boundary,inside", [
    ({"type": "box", "min": [-1, 0, -1], "max": [1, 2, 1], "restitution": 0.9},
     lambda x: np.all((x >= [-1, 0, -1]) & (x <= [1, 2, 1]), axis=1)),
    ({"type": "sphere", "center": [0, 1, 0], "radius": 1.8, "inside": True, "restitution": 0.9},
     lambda x: np.linalg.norm(x - [0, 1, 0], axis=1) <= 1.8 * (1 + 1e-6)),
])
def test_particles_stay_inside_containers(device, boundary, inside):
    scene = scene_from_dict(dict(BOUNDARY_SCENE, boundaries=[boundary]))
    sim = Simulation(scene, device=device)
    for _ in range(6):
        sim.step(50)
        assert inside(sim.state()["position"].astype(np.float64)).all()


def test_sphere_obstacle_and_ground_keep_particles_out(device):
    scene = scene_from_dict(dict(BOUNDARY_SCENE, boundaries=[
        {"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "restitution": 0.3},
        {"type": "sphere", "center": [0, 0.6, 0], "radius": 0.5}]))
    sim = Simulation(scene, device=device)
    sim.step(300)
    x = sim.state()["position"].astype(np.float64)
    assert np.all(x[:, 1] >= -1e-6)
    # after the sphere's projection a later plane can move a particle by < its penetration:
    # allow float32 rounding of the radius only
    assert np.all(np.linalg.norm(x - [0, 0.6, 0], axis=1) >= 0.5 * (1 - 1e-5))


def test_bounce_height_follows_restitution(device):
    # a ball dropped from h returns to e^2 h (energy loss at impact, ballistic flight otherwise)
    e, h = 0.6, 1.0
    scene = scene_from_dict({
        "description": "bounce", "integrator": "leapfrog",
        "particles": {"count": 1, "layout": "lattice", "min": [0, h, 0], "max": [0, h, 0]},
        "forces": [{"type": "gravity"}],
        "boundaries": [{"type": "plane", "restitution": e}],
        "time": {"dt": 1e-4, "steps": 0}})
    sim = Simulation(scene, precision="float64", device=device)
    peak, falling = 0.0, True
    for _ in range(120):
        sim.step(100)
        y = sim.state()["position"][0, 1]
        if falling and y < 0.05:
            falling = False
        if not falling:
            peak = max(peak, y)
    # dt = 1e-4 at impact speed 4.4 m/s: the bounce instant is off by < dt, height by ~ v dt
    assert abs(peak - e * e * h) < 2e-3
