"""Stability limits (streamsim/core/stability.py) against textbook integrators written out here,
closed forms, and brute-force runs just below and just above each limit."""
import math
import re

import numpy as np
import pytest
from scipy.optimize import brentq

from streamsim.core.integrators import INTEGRATORS
from streamsim.core.stability import (
    check_dt,
    drag_limit,
    euler_growth_dt,
    growth_per_step,
    nbody_dt_limit,
    oscillator_limit,
    softening_omega,
    sph_dt_limit,
    sph_dt_terms,
    step_matrix,
)
from streamsim.errors import SceneError

CBRT2 = 2 ** (1 / 3)
W1, W0 = 1 / (2 - CBRT2), -CBRT2 / (2 - CBRT2)       # Yoshida (1990) triple jump


# --- textbook steps for x'' = -w^2 x - k x' (drag by its exact flow inside kicks) --------
def _kick(x, v, w, k, tau):
    damp = math.exp(-k * tau / 2)
    return (v * damp - tau * w * w * x) * damp


def euler(x, v, w, k, h):
    return x + h * v, v + h * (-w * w * x - k * v)


def symplectic_euler(x, v, w, k, h):
    v = _kick(x, v, w, k, h)
    return x + h * v, v


def leapfrog(x, v, w, k, h):
    v = _kick(x, v, w, k, h / 2)
    x = x + h * v
    return x, _kick(x, v, w, k, h / 2)


def yoshida4(x, v, w, k, h):
    for c in (W1, W0, W1):
        x, v = leapfrog(x, v, w, k, c * h)
    return x, v


def rk4(x, v, w, k, h):
    def f(x, v):
        return v, -w * w * x - k * v
    k1 = f(x, v)
    k2 = f(x + h / 2 * k1[0], v + h / 2 * k1[1])
    k3 = f(x + h / 2 * k2[0], v + h / 2 * k2[1])
    k4 = f(x + h * k3[0], v + h * k3[1])
    return (x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


TEXTBOOK = {"euler": euler, "symplectic_euler": symplectic_euler, "leapfrog": leapfrog,
            "yoshida4": yoshida4, "rk4": rk4}
BOUNDED = [name for name in TEXTBOOK if name != "euler"]    # a positive oscillator limit


def test_every_registered_integrator_has_a_textbook_twin():
    assert set(INTEGRATORS) == set(TEXTBOOK)


@pytest.mark.parametrize("name", sorted(TEXTBOOK))
@pytest.mark.parametrize("w,k", [(1.3, 0.0), (1.3, 0.4), (0.0, 2.0)])
def test_step_matrix_is_the_textbook_step(name, w, k):
    rng = np.random.default_rng(3)
    x, v = rng.normal(size=2)
    h = 0.07
    want = TEXTBOOK[name](x, v, w, k, h)
    got = step_matrix(name, w, h, k) @ np.array([x, v])
    # Same operations in a different association (matrix columns vs. one state): a few
    # roundings of O(1) values.
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)


def test_limits_against_closed_forms():
    # Kick-drift methods: trace of M is 2 - (w dt)^2, stable for |trace| < 2.
    assert oscillator_limit("symplectic_euler") == pytest.approx(2.0, abs=1e-10)
    assert oscillator_limit("leapfrog") == pytest.approx(2.0, abs=1e-10)
    # RK4 on the imaginary axis: |R(iy)|^2 = 1 - y^6/72 + y^8/576 = 1 at y^2 = 8.
    assert oscillator_limit("rk4") == pytest.approx(2 * math.sqrt(2), abs=1e-10)
    assert oscillator_limit("euler") == 0.0
    # Drag: RK4's R(-z) (the degree-4 Taylor polynomial of exp) stays positive on the
    # negative real axis and leaves the unit interval at R(-z) = +1, a root of
    # z^3/24 - z^2/6 + z/2 - 1.
    roots = np.roots([1 / 24, -1 / 6, 1 / 2, -1])
    real = min(r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0)
    assert drag_limit("rk4") == pytest.approx(real, abs=1e-10)
    assert real == pytest.approx(2.785293563, abs=1e-9)
    assert drag_limit("euler") == pytest.approx(2.0, abs=1e-10)
    for name in ("symplectic_euler", "leapfrog", "yoshida4"):
        assert drag_limit(name) == math.inf          # drag's exact flow never amplifies


def test_yoshida_limit_from_the_leapfrog_product():
    # Independent route: the trace of L(W1 y) L(W0 y) L(W1 y), L the KDK leapfrog matrix
    # of a unit oscillator; the first |trace| = 2 is the limit.
    def lf(t):
        return np.array([[1 - t * t / 2, t], [-t * (1 - t * t / 4), 1 - t * t / 2]])

    def excess(y):
        return abs(np.trace(lf(W1 * y) @ lf(W0 * y) @ lf(W1 * y))) - 2

    ys = np.linspace(1e-3, 3, 3000)
    first = next(i for i, y in enumerate(ys) if excess(y) > 0)
    limit = brentq(excess, ys[first - 1], ys[first], xtol=1e-14)
    assert oscillator_limit("yoshida4") == pytest.approx(limit, abs=1e-9)
    assert limit == pytest.approx(1.5734, abs=1e-4)


@pytest.mark.parametrize("name", BOUNDED)
def test_eigenvalues_change_sides_at_the_limit(name):
    lim = oscillator_limit(name)
    # Just inside: symplectic eigenvalues sit on the unit circle (computed to ~1e-14 at
    # 0.1% from the double root), RK4's inside it; just outside one leaves by > 1e-6.
    assert growth_per_step(name, 1.0, 0.999 * lim) <= 1 + 1e-9
    assert growth_per_step(name, 1.0, 1.001 * lim) > 1 + 1e-6


def test_euler_growth_is_sqrt_one_plus_w2dt2():
    for w, dt in [(3.0, 0.1), (1.0, 1e-3), (50.0, 0.02)]:
        assert growth_per_step("euler", w, dt) == pytest.approx(math.sqrt(1 + (w * dt) ** 2),
                                                                rel=1e-14)


def _run(step, h, steps, w=1.0, k=0.0, x=1.0, v=0.0):
    """(largest |x| or |v| seen, final |(x, v)|); inf once it passes 1e100 (no overflow)."""
    peak = 0.0
    for _ in range(steps):
        x, v = step(x, v, w, k, h)
        peak = max(peak, abs(x), abs(v))
        if peak > 1e100:
            return math.inf, math.inf
    return peak, math.hypot(x, v)


@pytest.mark.parametrize("name", BOUNDED)
def test_brute_force_oscillator_bounded_below_growing_above(name):
    lim = oscillator_limit(name)
    peak, _ = _run(TEXTBOOK[name], 0.98 * lim, 4000)
    # Below: the amplitude stays within the modified-energy ellipse (a few times the
    # initial 1) or decays (RK4). Above: |lambda| >= 1.01 per step, so 4000 steps give
    # > 1e17 (the run stops at 1e100); 1e6 separates the two by orders of magnitude.
    assert peak < 10
    _, final = _run(TEXTBOOK[name], 1.02 * lim, 4000)
    assert final > 1e6


@pytest.mark.parametrize("name", ["euler", "rk4"])
def test_brute_force_drag_bounded_below_growing_above(name):
    lim = drag_limit(name)
    # v' = -v: below the limit |R(-k dt)| < 1 and v decays; above, |R| > 1.01 per step.
    _, below = _run(TEXTBOOK[name], 0.98 * lim, 2000, w=0.0, k=1.0, x=0.0, v=1.0)
    _, above = _run(TEXTBOOK[name], 1.02 * lim, 2000, w=0.0, k=1.0, x=0.0, v=1.0)
    assert below < 1e3                      # x integrates v: bounded by sum |v| dt
    assert above > 1e6


def _suggested(message):
    return float(re.search(r"<= ([0-9.e+-]+)", message).group(1))


def test_check_dt_refuses_with_a_dt_that_passes():
    with pytest.raises(SceneError, match=r"leapfrog is unstable.*use time.dt <=") as info:
        check_dt(0.01, "leapfrog", omega=250.0)
    dt = _suggested(str(info.value))
    assert 0 < dt * 250.0 < 2.0
    assert check_dt(dt, "leapfrog", omega=250.0) == []
    warnings = check_dt(0.01, "leapfrog", omega=250.0, strict=False)
    assert len(warnings) == 1 and "unstable" in warnings[0]


def test_check_dt_warns_near_the_limit():
    (warning,) = check_dt(0.8, "rk4", omega=2.5)              # w dt = 2.0, 71% of 2.83
    assert "stability limit" in warning
    assert check_dt(0.1, "rk4", omega=2.5) == []


def test_check_dt_euler_growth_over_the_run():
    with pytest.raises(SceneError, match="euler grows") as info:
        check_dt(0.1, "euler", omega=1.0, steps=1000)         # growth 1.01^500 = 145
    dt = _suggested(str(info.value))
    steps = round(100.0 / dt)                                 # the same duration, 100 s
    _, final = _run(euler, dt, steps)
    assert final <= 2.0                                       # amplitude growth <= max_growth
    assert euler_growth_dt(1.0, 100.0, 2.0) == pytest.approx(2 * math.log(2) / 100, rel=1e-2)
    (warning,) = check_dt(0.1, "euler", omega=1.0)            # no run length: a warning only
    assert "doubles in" in warning


def test_check_dt_drag_and_bad_input():
    with pytest.raises(SceneError, match="linear drag"):
        check_dt(0.5, "euler", drag=5.0)
    assert check_dt(0.5, "leapfrog", drag=5.0) == []          # exact drag flow
    with pytest.raises(SceneError, match="unknown"):
        check_dt(0.1, "verlet9", omega=1.0)
    with pytest.raises(SceneError, match="> 0"):
        check_dt(0.0, "leapfrog")


def test_softened_core_limit_by_brute_force():
    eps, G, m = 0.05, 1.0, 2.0
    w0 = softening_omega(eps, G, m)
    assert w0 == pytest.approx(math.sqrt(G * m / eps ** 3))

    def core_run(h, steps=400):
        """A test particle in the field of a fixed Plummer-softened mass, leapfrog."""
        def acc(x):
            return -G * m * x / (x * x + eps * eps) ** 1.5
        x, v, peak = 1e-3 * eps, 0.0, 0.0
        a = acc(x)
        for _ in range(steps):
            v += h / 2 * a
            x += h * v
            a = acc(x)
            v += h / 2 * a
            peak = max(peak, abs(x))
        return peak

    # Small amplitude: the core is a harmonic well of w0, so leapfrog's w dt < 2 applies.
    # Below it stays at its 1e-3 eps amplitude; above it grows by |lambda| = 1.9 per step
    # until it leaves the harmonic core (where the force weakens and the growth stops):
    # a hundredfold growth separates the two.
    assert core_run(1.9 / w0) < 2e-3 * eps
    assert core_run(2.1 / w0) > 0.1 * eps
    with pytest.raises(SceneError, match="softened core"):
        check_dt(2.1 / w0, "leapfrog", nbody={"eps": eps, "G": G, "mass": m})
    (warning,) = check_dt(1.0 / w0, "leapfrog", nbody={"eps": eps, "G": G, "mass": m})
    assert "crossing-time" in warning                         # stable, but eta = 1 > 0.2
    assert check_dt(0.1 / w0, "leapfrog", nbody={"eps": eps, "G": G, "mass": m}) == []
    assert nbody_dt_limit(eps, G, m, eta=0.2) == pytest.approx(0.2 / w0)
    assert nbody_dt_limit(eps, G, m, eta=0.2, v_max=100.0) == pytest.approx(0.2 * eps / 100.0)
    (warning,) = check_dt(1e-3, "leapfrog", nbody={"eps": 0.0, "G": G, "mass": m})
    assert "no softening" in warning


def test_sph_limits():
    terms = sph_dt_terms(h=0.02, c_sound=20.0, nu=1e-2, max_accel=50.0)
    assert terms == pytest.approx({"cfl": 0.25 * 0.02 / 20.0, "viscous": 0.125 * 4e-4 / 1e-2,
                                   "force": 0.25 * math.sqrt(0.02 / 50.0)})
    lim = sph_dt_limit(h=0.02, c_sound=20.0, nu=1e-2, max_accel=50.0)
    assert lim == terms["cfl"]
    sph = {"h": 0.02, "c_sound": 20.0, "nu": 1e-2, "max_accel": 50.0}
    assert check_dt(0.9 * lim, "symplectic_euler", sph=sph) == []
    (warning,) = check_dt(1.5 * lim, "symplectic_euler", sph=sph)
    assert "cfl" in warning
    with pytest.raises(SceneError, match="SPH cfl"):
        check_dt(3 * lim, "symplectic_euler", sph=sph)
