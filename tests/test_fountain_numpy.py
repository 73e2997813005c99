"""The benchmark's numpy fountain (streamsim/bench/fountain_numpy.py): its step against
a per-particle loop written from the documented equations, closed forms, and invariance
under chunk size and response path."""
import math

import numpy as np
import pytest

import streamsim.bench.fountain_numpy as fountain
from streamsim.bench.fountain_numpy import FountainEmitter, NumpyFountain

G = np.array([0.0, -9.81, 0.0])


def loop_step(x, v, h, g, k1, k2, planes, e, f):
    """One step for one particle, straight from the module docstring (float64)."""
    def drag(v, tau):
        s = math.sqrt(float(v @ v))
        z = k1 * tau
        phi1 = 1.0 if z == 0 else -math.expm1(-z) / z
        return v * math.exp(-z) / (1 + k2 * s * tau * phi1)
    v = drag(v, h / 2)
    v = v + g * h
    v = drag(v, h / 2)
    x = x + h * v
    for p, n in planes:
        d = (x - p) @ n
        if d < 0:
            x = x - d * n
            vn = v @ n
            if vn < 0:
                v = (1 - f) * (v - vn * n) - e * vn * n
    return x, v


def test_step_matches_the_per_particle_loop():
    n, h, k1, k2, e, f = 64, 2e-3, 0.3, 0.05, 0.8, 0.2
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    normals = np.array([[0.0, 1.0, 0.0], [-1.0, 0.3, 0.0]])
    sim = NumpyFountain(n, g=G, k_linear=k1, k_quadratic=k2, plane_point=points,
                        plane_normal=normals, restitution=e, friction=f, dt=h,
                        dtype=np.float64, chunk=16)
    rng = np.random.default_rng(5)
    x0 = rng.uniform([-0.5, 0.05, -0.5], [0.5, 0.5, 0.5], (n, 3))
    v0 = rng.uniform(-2.0, 2.0, (n, 3))
    sim.set_state(x0, v0)
    unit = [(p, nn / np.linalg.norm(nn)) for p, nn in zip(points, normals)]
    xs, vs = x0.copy(), v0.copy()
    bounced = 0
    for _ in range(300):
        sim.step()
        for i in range(n):
            vy = vs[i, 1]
            xs[i], vs[i] = loop_step(xs[i], vs[i], h, G, k1, k2, unit, e, f)
            bounced += vy < 0 < vs[i, 1]
    assert bounced > n                      # the run exercises the plane response
    # Same equations in a different operation order: float64 roundoff, growing over 300
    # steps and through the bounces (each rounding of d is amplified by 1 + e): 1e-11
    # relative to the O(1) state leaves room above the ~1e-13 observed.
    np.testing.assert_allclose(sim.position, xs, rtol=0, atol=1e-11)
    np.testing.assert_allclose(sim.velocity, vs, rtol=0, atol=1e-11)


def test_ballistic_steps_have_the_symplectic_euler_closed_form():
    n, h, steps = 10, 1e-2, 50
    sim = NumpyFountain(n, g=G, plane_point=(0.0, -1e6, 0.0), dt=h, dtype=np.float64)
    rng = np.random.default_rng(6)
    x0, v0 = rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3))
    sim.set_state(x0, v0)                   # far above the plane: no bounce
    sim.step(steps)
    # v_n = v0 + n g h, x_n = x0 + n h v0 + h^2 g n (n + 1) / 2 (kick, then drift).
    np.testing.assert_allclose(sim.velocity, v0 + steps * h * G, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.position, x0 + steps * h * v0 + h * h * G * steps * (steps + 1) / 2,
                               rtol=0, atol=1e-12)


def test_linear_drag_reaches_the_discrete_terminal_velocity():
    k, h = 2.0, 1e-2
    sim = NumpyFountain(4, g=G, k_linear=k, plane_point=(0.0, -1e9, 0.0), dt=h, dtype=np.float64)
    sim.set_state(np.zeros((4, 3)), np.eye(4, 3))   # falls < 150 m: never reaches the plane
    sim.step(3000)                          # 60 e-folding times: v0 is forgotten to 1e-26
    # Fixed point of v <- exp(-k h) v + h g exp(-k h / 2): g/k * (k h / 2) / sinh(k h / 2).
    terminal = G / k * (k * h / 2) / math.sinh(k * h / 2)
    np.testing.assert_allclose(sim.velocity, np.tile(terminal, (4, 1)), rtol=0, atol=1e-12)


def test_single_bounce_restitution_and_friction():
    sim = NumpyFountain(1, g=(0.0, 0.0, 0.0), restitution=0.6, friction=0.25, dt=0.1,
                        dtype=np.float64)
    sim.set_state([[0.0, 0.05, 0.0]], [[2.0, -1.0, 0.5]])
    sim.step()                              # y = 0.05 - 0.1 = -0.05 < 0: bounce
    np.testing.assert_allclose(sim.position, [[0.2, 0.0, 0.05]], atol=1e-15)
    np.testing.assert_allclose(sim.velocity, [[1.5, 0.6, 0.375]], atol=1e-15)


@pytest.mark.parametrize("chunk,dense", [(7, 0.25), (1000, 2.0), (333, 0.0)])
def test_result_does_not_depend_on_chunk_or_path(monkeypatch, chunk, dense):
    def run(chunk, dense):
        monkeypatch.setattr(fountain, "_DENSE_FRACTION", dense)
        sim = NumpyFountain(800, k_linear=0.3, k_quadratic=0.05, restitution=0.5,
                            friction=0.2, dt=2e-3, chunk=chunk,
                            plane_point=[(0, 0, 0), (1, 0, 0)],
                            plane_normal=[(0, 1, 0), (-1, 0.2, 0)])
        sim.step(400)
        return sim.position, sim.velocity

    ref = run(800, 0.25)
    got = run(chunk, dense)
    # Elementwise ufuncs only, same expression in both response paths: bit-identical.
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])


def test_float32_state_stays_finite_and_above_the_plane():
    sim = NumpyFountain(5000, k_linear=0.1, restitution=0.5, friction=0.1, dt=1e-3)
    sim.step(400)
    assert sim.position.dtype == np.float32 and np.isfinite(sim.position).all()
    assert np.isfinite(sim.velocity).all()
    # Every hit is put back on the plane; the next drift moves it down by at most
    # |v| dt (|v| < 10 m/s here), so nothing is further below than 1e-2 m.
    assert sim.position[:, 1].min() > -1e-2


def test_emitter_births():
    em = FountainEmitter(center=(0.0, 0.1, 0.0), speed_min=3.0, speed_max=4.0,
                         lifetime_min=0.05, lifetime_max=0.1, cone_angle=20.0)
    sim = NumpyFountain(2000, emitter=em, dt=1e-2, dtype=np.float64)
    assert np.all((sim.age >= 0) & (sim.age < sim.lifetime))
    sim.step(30)                            # 0.3 s: every particle was reborn at least twice
    assert np.all((sim.lifetime >= 0.05) & (sim.lifetime <= 0.1))
    assert np.all(sim.age < sim.lifetime)
    sim.step()
    born = sim.age == 0
    assert born.sum() > 0
    # Births close the step: a particle born in it sits at the centre with its emitter
    # velocity and age 0 (age is the time since birth at the end of every step).
    np.testing.assert_array_equal(sim.position[born], np.tile([0.0, 0.1, 0.0], (born.sum(), 1)))
    speed = np.linalg.norm(sim.velocity[born], axis=1)
    assert np.all((speed >= 3.0 - 1e-12) & (speed <= 4.0 + 1e-12))
    cos = sim.velocity[born, 1] / speed
    assert np.all(cos >= math.cos(math.radians(20.0)) - 1e-12)


def test_bytes_per_step_model():
    # position and velocity, read and written: 4 x 3 values per particle.
    assert NumpyFountain(1000).bytes_per_step() == 1000 * 48
    assert NumpyFountain(1000, dtype=np.float64).bytes_per_step() == 1000 * 96
    # plus age read and written, lifetime read.
    assert NumpyFountain(1000, emitter=FountainEmitter()).bytes_per_step() == 1000 * 60
