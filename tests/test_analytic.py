"""The exact solutions in streamsim/core/analytic.py, checked independently of their formulas:
ODE residuals by central differences, conservation laws, periods, limits, and an
adaptive high-order ODE solver (scipy's DOP853) at tight tolerance."""
import numpy as np
import pytest
from helpers import rel
from scipy.integrate import solve_ivp

from streamsim.core.analytic import (
    harmonic_energy,
    harmonic_oscillator,
    kepler_angular_momentum,
    kepler_energy,
    kepler_orbit,
    kepler_period,
    projectile,
    projectile_energy,
    projectile_linear_drag,
    solve_kepler,
)

EPS = np.finfo(np.float64).eps




# --- harmonic oscillator --------------------------------------------------------
OMEGA = 2.7
X0 = np.array([[1.0, -0.5, 0.25], [0.0, 2.0, -1.0]])      # (N, 3) initial data
V0 = np.array([[0.3, 0.0, -2.0], [1.5, -0.7, 0.0]])


def test_oscillator_initial_conditions_and_shape():
    x, v = harmonic_oscillator(np.array([0.0, 1.0, 2.0]), OMEGA, X0, V0)
    assert x.shape == v.shape == (3, 2, 3)
    # cos(0) = 1 and sin(0) = 0 exactly, so t = 0 reproduces the data exactly.
    np.testing.assert_array_equal(x[0], X0)
    np.testing.assert_array_equal(v[0], V0)


def test_oscillator_ode_residual():
    t = np.linspace(0.0, 10.0, 201)
    h = 1e-3 / OMEGA
    xm, _ = harmonic_oscillator(t - h, OMEGA, X0, V0)
    x, v = harmonic_oscillator(t, OMEGA, X0, V0)
    xp, _ = harmonic_oscillator(t + h, OMEGA, X0, V0)
    amplitude = np.sqrt(X0 ** 2 + (V0 / OMEGA) ** 2).max()
    # Second difference: truncation (w h)^2 / 12 = 8e-8 and roundoff 4 eps / (w h)^2 = 9e-10
    # relative to w^2 A; 1e-6 is ten times their sum.
    acc = (xp - 2 * x + xm) / h ** 2
    assert np.abs(acc + OMEGA ** 2 * x).max() < 1e-6 * OMEGA ** 2 * amplitude
    # First difference: truncation (w h)^2 / 6 = 2e-7 relative to w A, roundoff eps/(w h).
    assert np.abs((xp - xm) / (2 * h) - v).max() < 1e-6 * OMEGA * amplitude


def test_oscillator_energy_is_constant_over_many_periods():
    t = np.sort(np.random.default_rng(1).uniform(0, 1000 * 2 * np.pi / OMEGA, 500))
    x, v = harmonic_oscillator(t, OMEGA, X0, V0)
    e = harmonic_energy(x, v, OMEGA, mass=2.0)
    e0 = harmonic_energy(X0, V0, OMEGA, mass=2.0)
    assert e.shape == (500, 2) and np.all(e0 > 0)
    # Each term is a few roundings of O(E) values; sin/cos of arguments up to 6e3 are
    # accurate to an ulp of the argument (~1e-12 absolute phase), which leaves E unchanged
    # to first order (cos^2 + sin^2 = 1). 16 eps covers the ~6 roundings (2 eps observed).
    assert np.abs(e / e0 - 1).max() < 16 * EPS


def test_oscillator_scalar_data():
    x, v = harmonic_oscillator(np.pi / (2 * OMEGA), OMEGA, 1.0, 0.0)
    # A quarter period: x = cos(pi/2) ~ 6e-17, v = -w; a few ulps of w.
    assert abs(x) < 1e-15 and abs(v + OMEGA) < 4 * EPS * OMEGA


# --- Kepler ---------------------------------------------------------------------
@pytest.mark.parametrize("e", [0.0, 0.1, 0.5, 0.9, 0.99, 0.999])
def test_kepler_equation_residual(e):
    m = np.linspace(-30.0, 30.0, 20001)
    E = solve_kepler(m, e)
    # The residual E - e sin E - M is itself evaluated with roundoff of a few ulps of
    # max(|M|, |E|) <= 31: 8 ulps bounds it.
    assert np.abs(E - e * np.sin(E) - m).max() <= 8 * EPS * 31
    assert np.all(np.diff(E) > 0)                       # E(M) is increasing


def test_kepler_equation_rejects_unbound():
    with pytest.raises(ValueError):
        solve_kepler(1.0, 1.0)


M1, M2, A, ECC, G = 1.0, 0.5, 1.3, 0.5, 0.8
PERIOD = kepler_period(A, M1 + M2, G)


def test_kepler_pericentre_apocentre_and_period():
    s = kepler_orbit(np.array([0.0, PERIOD / 2]), M1, M2, A, ECC, G)
    r = np.linalg.norm(s.r, axis=-1)
    # Pericentre a(1 - e) on +x at t = 0 and apocentre a(1 + e) half a period later; E = 0
    # and E = pi up to the solver's few-ulp precision.
    assert abs(r[0] - A * (1 - ECC)) < 4 * EPS * A and abs(s.r[0, 1]) < 4 * EPS * A
    assert abs(r[1] - A * (1 + ECC)) < 16 * EPS * A
    t = np.linspace(0, PERIOD, 50)
    later = kepler_orbit(t + 7 * PERIOD, M1, M2, A, ECC, G)
    now = kepler_orbit(t, M1, M2, A, ECC, G)
    # Mean anomalies up to 16 pi carry ~1e-14 absolute error; positions scale with it,
    # amplified at most by dE/dM = 1/(1 - e) = 2.
    assert rel(later.r, now.r, 1e-12)
    assert rel(later.v, now.v, 1e-12)


@pytest.mark.parametrize("e", [0.0, 0.5, 0.9])
def test_kepler_conservation(e):
    t = np.sort(np.random.default_rng(2).uniform(0, 20 * PERIOD, 400))
    s = kepler_orbit(t, M1, M2, A, e, G, mean_anomaly0=0.3)
    kinetic = 0.5 * M1 * np.sum(s.v1 ** 2, -1) + 0.5 * M2 * np.sum(s.v2 ** 2, -1)
    potential = -G * M1 * M2 / np.linalg.norm(s.x2 - s.x1, axis=-1)
    e_exact = kepler_energy(M1, M2, A, G)
    # Kinetic and potential are each up to (1 + e)/(1 - e) = 19 times |E| at e = 0.9, and
    # each carries a few ulps: 1e-13 relative bounds the cancellation with margin.
    assert np.abs((kinetic + potential) / e_exact - 1).max() < 1e-13
    lz = M1 * np.cross(s.x1, s.v1)[:, 2] + M2 * np.cross(s.x2, s.v2)[:, 2]
    assert np.abs(lz / kepler_angular_momentum(M1, M2, A, e, G) - 1).max() < 1e-13
    # Centre of mass at rest at the origin: exact up to the rounding of m2/M and m1/M.
    assert np.abs(M1 * s.x1 + M2 * s.x2).max() < 4 * EPS * A
    assert np.abs(M1 * s.v1 + M2 * s.v2).max() < 4 * EPS * np.abs(s.v).max()
    np.testing.assert_array_equal(s.r[:, 2], 0.0)


def test_kepler_ode_residual():
    t = np.linspace(0, PERIOD, 97)
    h = 1e-4 * PERIOD
    rm, r0, rp = (kepler_orbit(t + d, M1, M2, A, ECC, G).r for d in (-h, 0.0, h))
    s = kepler_orbit(t, M1, M2, A, ECC, G)
    rn = np.linalg.norm(r0, axis=-1, keepdims=True)
    want = -G * (M1 + M2) * r0 / rn ** 3
    err = np.linalg.norm((rp - 2 * r0 + rm) / h ** 2 - want, axis=-1) / np.linalg.norm(want, axis=-1)
    # Truncation (w_p h)^2 / 12 ~ 4e-7 with the pericentre rate w_p = n (1+e)^2/(1-e^2)^1.5,
    # roundoff 4 eps / (n h)^2 ~ 2e-9: 5e-6 leaves a factor ~10 for higher derivatives.
    assert err.max() < 5e-6
    verr = np.linalg.norm((rp - rm) / (2 * h) - s.v, axis=-1) / np.linalg.norm(s.v, axis=-1)
    assert verr.max() < 5e-6                            # (w_p h)^2 / 6, same reasoning


def test_kepler_against_adaptive_solver():
    s0 = kepler_orbit(0.0, M1, M2, A, ECC, G, mean_anomaly0=1.0)
    mu = G * (M1 + M2)

    def rhs(_, y):
        r = y[:3]
        return np.concatenate([y[3:], -mu * r / np.linalg.norm(r) ** 3])

    t = np.linspace(0, 3 * PERIOD, 31)
    sol = solve_ivp(rhs, (0, t[-1]), np.concatenate([s0.r, s0.v]), method="DOP853",
                    t_eval=t, rtol=1e-13, atol=1e-13)
    s = kepler_orbit(t, M1, M2, A, ECC, G, mean_anomaly0=1.0)
    # DOP853 at rtol 1e-13 over three orbits: global error ~1e-11 (phase error grows
    # linearly); 1e-9 is the solver's accuracy with a margin of 100.
    assert rel(sol.y[:3].T, s.r, 1e-9)
    assert rel(sol.y[3:].T, s.v, 1e-9)


def test_kepler_circular_orbit():
    t = np.linspace(0, 2 * PERIOD, 40)
    s = kepler_orbit(t, M1, M2, A, 0.0, G)
    # e = 0: uniform circular motion, |r| = a and |v| = sqrt(G M / a), to a few ulps.
    assert np.abs(np.linalg.norm(s.r, axis=-1) / A - 1).max() < 8 * EPS
    speed = np.sqrt(G * (M1 + M2) / A)
    assert np.abs(np.linalg.norm(s.v, axis=-1) / speed - 1).max() < 8 * EPS


# --- projectiles ----------------------------------------------------------------
GRAV = np.array([0.0, -9.81, 0.0])
PX0 = np.array([0.5, 2.0, -1.0])
PV0 = np.array([3.0, 8.0, 1.0])


def test_projectile_uniform_gravity():
    t = np.linspace(0, 3, 61)
    x, v = projectile(t, PX0, PV0, GRAV)
    e = projectile_energy(x, v, GRAV, mass=1.5)
    # Without drag the mechanical energy is constant; terms are O(100), roundoff a few ulps.
    assert np.abs(e / e[0] - 1).max() < 1e-14
    h = 1e-3
    xp, _ = projectile(t + h, PX0, PV0, GRAV)
    xm, _ = projectile(t - h, PX0, PV0, GRAV)
    # x is quadratic in t, so the central differences are exact up to roundoff
    # (eps |x| / h^2 ~ 1e-9 for |x| ~ 30).
    assert np.abs((xp - 2 * x + xm) / h ** 2 - GRAV).max() < 1e-7
    assert np.abs((xp - xm) / (2 * h) - v).max() < 1e-9


@pytest.mark.parametrize("k", [0.05, 0.7, 4.0])
def test_linear_drag_ode_residual(k):
    t = np.linspace(0, 5, 101)
    h = 1e-4
    xm, vm = projectile_linear_drag(t - h, PX0, PV0, GRAV, k)
    _, v = projectile_linear_drag(t, PX0, PV0, GRAV, k)
    xp, vp = projectile_linear_drag(t + h, PX0, PV0, GRAV, k)
    scale = np.abs(PV0).max() * max(k, 1.0) + 9.81
    # Central first differences: truncation h^2 |v'''| / 6 <= h^2 k^2 scale / 6 ~ 3e-8 at
    # k = 4, roundoff eps |v| / h ~ 4e-11: 1e-6 relative to the acceleration scale.
    assert np.abs((vp - vm) / (2 * h) - (GRAV - k * v)).max() < 1e-6 * scale
    assert np.abs((xp - xm) / (2 * h) - v).max() < 1e-6 * scale
    x0, v0 = projectile_linear_drag(0.0, PX0, PV0, GRAV, k)
    np.testing.assert_allclose(x0, PX0, rtol=0, atol=0)  # t = 0: phi1 = 1, phi2 series = 1/2
    np.testing.assert_allclose(v0, PV0, rtol=0, atol=0)


def test_linear_drag_limits():
    t = np.linspace(0, 4, 41)
    # k = 0: phi1 = 1, phi2 = 1/2 exactly, and (g t t) / 2 equals g t^2 / 2 bit for bit.
    x0, v0 = projectile_linear_drag(t, PX0, PV0, GRAV, 0.0)
    xg, vg = projectile(t, PX0, PV0, GRAV)
    np.testing.assert_array_equal(x0, xg)
    np.testing.assert_array_equal(v0, vg)
    # Small k: the correction to the drag-free path is O(k t) relative; 2 k t bounds it.
    k = 1e-7
    xk, _ = projectile_linear_drag(t, PX0, PV0, GRAV, k)
    assert np.all(np.abs(xk - xg).max(axis=-1) <= 2 * k * t * np.abs(xg - PX0).max(axis=-1) + 1e-15)
    # Terminal velocity g/k after 60 e-folding times: exp(-60) ~ 1e-26, so only roundoff.
    _, v_late = projectile_linear_drag(60.0 / 2.0, PX0, PV0, GRAV, 2.0)
    assert np.abs(v_late - GRAV / 2.0).max() < 4 * EPS * 9.81


def test_linear_drag_series_and_closed_form_agree_at_the_switch():
    # phi2 switches from its Taylor series to the closed form at |k t| = 0.5. The closed
    # form loses ~4 eps / z to cancellation (3e-15 at z = 0.3), the series is exact to
    # 1e-18: their difference near the switch must stay within that.
    from streamsim.core.analytic import _PHI2_SERIES, _phi2
    z = np.linspace(0.3, 0.7, 401)
    series = np.polynomial.polynomial.polyval(z, _PHI2_SERIES)
    closed = (z + np.expm1(-z)) / z ** 2
    assert np.abs(series - closed).max() < 4 * EPS / 0.3
    # Across the switch phi2 moves by |phi2'| 2 delta (|phi2'| < 1/6) plus that roundoff.
    delta = 1e-12
    jump = _phi2(np.array([0.5 + delta])) - _phi2(np.array([0.5 - delta]))
    assert abs(jump[0]) < 2 * delta / 6 + 4 * EPS / 0.5


def test_linear_drag_against_adaptive_solver_and_energy_loss():
    k = 0.8
    t = np.linspace(0, 5, 26)
    sol = solve_ivp(lambda _, y: np.concatenate([y[3:], GRAV - k * y[3:]]), (0, 5),
                    np.concatenate([PX0, PV0]), method="DOP853", t_eval=t, rtol=1e-13, atol=1e-13)
    x, v = projectile_linear_drag(t, PX0, PV0, GRAV, k)
    # A smooth, contracting problem: DOP853 at 1e-13 is good to ~1e-12 here.
    assert rel(sol.y[:3].T, x, 1e-10) and rel(sol.y[3:].T, v, 1e-10)
    # dE/dt = -k m |v|^2 (the drag power), by central differences (truncation ~h^2).
    h = 1e-4
    ep = projectile_energy(*projectile_linear_drag(t + h, PX0, PV0, GRAV, k), GRAV)
    em = projectile_energy(*projectile_linear_drag(t - h, PX0, PV0, GRAV, k), GRAV)
    power = -k * np.sum(v * v, axis=-1)
    assert np.abs((ep - em) / (2 * h) - power).max() < 1e-6 * np.abs(power).max()
