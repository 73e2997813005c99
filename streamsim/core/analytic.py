"""Exact solutions for the accuracy and stress benchmarks, in float64.

Each function is vectorized over the times ``t`` (any shape S); vector initial
data (shape P, e.g. (3,) or (N, 3)) give results of shape S + P. The
equations are written out in each docstring; references:

* harmonic oscillator and projectiles: any mechanics text, e.g. Goldstein,
  Poole & Safko, *Classical Mechanics*, 3rd ed. (2002), ch. 1 and 6;
  Taylor, *Classical Mechanics* (2005), ch. 2 (linear air resistance, §2.2-2.3).
* Kepler orbit: Murray & Dermott, *Solar System Dynamics* (1999), ch. 2
  (the two-body problem; Kepler's equation, orbital elements); Danby,
  *Fundamentals of Celestial Mechanics*, 2nd ed. (1988), ch. 6 (solving
  Kepler's equation by Newton's method).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "KeplerState",
    "harmonic_energy",
    "harmonic_oscillator",
    "kepler_angular_momentum",
    "kepler_energy",
    "kepler_orbit",
    "kepler_period",
    "projectile",
    "projectile_energy",
    "projectile_linear_drag",
    "solve_kepler",
]


def _times(t, p_ndim: int) -> np.ndarray:
    """t as float64 with p_ndim trailing axes of length 1 (broadcasts against data of shape P)."""
    t = np.asarray(t, dtype=np.float64)
    return t.reshape(t.shape + (1,) * p_ndim)


# --- harmonic oscillator -------------------------------------------------------
def harmonic_oscillator(t, omega: float, x0, v0):
    """x'' = -omega^2 x with x(0) = x0, x'(0) = v0:

        x(t) = x0 cos(omega t) + (v0 / omega) sin(omega t)
        v(t) = -x0 omega sin(omega t) + v0 cos(omega t)

    Returns (x, v), each of shape t.shape + x0.shape.
    """
    if not omega > 0:
        raise ValueError("omega must be > 0")
    x0, v0 = np.broadcast_arrays(np.asarray(x0, np.float64), np.asarray(v0, np.float64))
    wt = omega * _times(t, x0.ndim)
    c, s = np.cos(wt), np.sin(wt)
    return x0 * c + (v0 / omega) * s, -x0 * omega * s + v0 * c


def harmonic_energy(x, v, omega: float, mass: float = 1.0):
    """E = m v^2 / 2 + m omega^2 x^2 / 2, summed over a trailing axis of length 3 if any
    (pass scalars or (..., 3) vectors consistently)."""
    x, v = np.asarray(x, np.float64), np.asarray(v, np.float64)
    e = 0.5 * mass * (v * v + (omega * omega) * x * x)
    return e.sum(axis=-1) if e.ndim and e.shape[-1] == 3 else e


# --- Kepler two-body orbit -----------------------------------------------------
def solve_kepler(mean_anomaly, e: float, max_iter: int = 50):
    """The eccentric anomaly E solving Kepler's equation M = E - e sin E, 0 <= e < 1.

    Newton's method on f(E) = E - e sin E - M, f' = 1 - e cos E, from
    E0 = M + 0.85 e sign(sin M) (Danby 1988, ch. 6; robust for all M and e < 1),
    with M first reduced to [-pi, pi) and the multiple of 2 pi added back. Iterates
    until every step is below 4 ulps of pi (machine precision), at most ``max_iter``.
    """
    if not 0.0 <= e < 1.0:
        raise ValueError(f"eccentricity must be in [0, 1), got {e}")
    m = np.asarray(mean_anomaly, dtype=np.float64)
    turns = np.floor((m + np.pi) / (2 * np.pi))
    mr = m - turns * (2 * np.pi)                      # in [-pi, pi)
    E = mr + 0.85 * e * np.sign(np.sin(mr))
    tol = 4 * np.finfo(np.float64).eps * np.pi
    for _ in range(max_iter):
        step = (E - e * np.sin(E) - mr) / (1.0 - e * np.cos(E))
        E = E - step
        if np.all(np.abs(step) <= tol):
            break
    else:
        raise ArithmeticError("Kepler's equation did not converge")  # not reached for e < 1
    return E + turns * (2 * np.pi)


def kepler_period(a: float, total_mass: float, G: float = 1.0) -> float:
    """Kepler's third law: P = 2 pi sqrt(a^3 / (G (m1 + m2)))."""
    return 2 * np.pi * np.sqrt(a ** 3 / (G * total_mass))


@dataclass(frozen=True)
class KeplerState:
    """Positions and velocities of a two-body orbit, each of shape t.shape + (3,).

    ``r``, ``v``: body 2 relative to body 1; ``x1``, ``x2``, ``v1``, ``v2``: the
    bodies in the centre-of-mass frame (centre of mass at rest at the origin).
    """
    r: np.ndarray
    v: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    v1: np.ndarray
    v2: np.ndarray


def kepler_orbit(t, m1: float, m2: float, a: float, e: float, G: float = 1.0,
                 mean_anomaly0: float = 0.0) -> KeplerState:
    """The bound two-body orbit in the xy-plane, pericentre on +x, counter-clockwise.

    With mu = G (m1 + m2), mean motion n = sqrt(mu / a^3), mean anomaly
    M = M0 + n t (M0 = 0: the bodies are at pericentre at t = 0), E from Kepler's
    equation M = E - e sin E (``solve_kepler``), b = a sqrt(1 - e^2):

        r = (a (cos E - e), b sin E, 0),          |r| = a (1 - e cos E)
        v = (-a sin E, b cos E, 0) * dE/dt,       dE/dt = n / (1 - e cos E)

    (Murray & Dermott 1999, ch. 2), and x1 = -m2/(m1+m2) r, x2 = m1/(m1+m2) r (same
    for velocities).
    """
    if not (m1 > 0 and m2 > 0 and a > 0 and G > 0):
        raise ValueError("m1, m2, a and G must be > 0")
    total = m1 + m2
    n = np.sqrt(G * total / a ** 3)
    t = np.asarray(t, dtype=np.float64)
    E = solve_kepler(mean_anomaly0 + n * t, e)
    cos_e, sin_e = np.cos(E), np.sin(E)
    b = a * np.sqrt(1.0 - e * e)
    edot = n / (1.0 - e * cos_e)
    zero = np.zeros_like(E)
    r = np.stack([a * (cos_e - e), b * sin_e, zero], axis=-1)
    v = np.stack([-a * sin_e * edot, b * cos_e * edot, zero], axis=-1)
    f1, f2 = -m2 / total, m1 / total
    return KeplerState(r=r, v=v, x1=f1 * r, x2=f2 * r, v1=f1 * v, v2=f2 * v)


def kepler_energy(m1: float, m2: float, a: float, G: float = 1.0) -> float:
    """Total energy of the bound orbit, E = -G m1 m2 / (2 a) (vis-viva)."""
    return -G * m1 * m2 / (2.0 * a)


def kepler_angular_momentum(m1: float, m2: float, a: float, e: float, G: float = 1.0) -> float:
    """|L| = m_red sqrt(G (m1 + m2) a (1 - e^2)), m_red = m1 m2 / (m1 + m2); along +z."""
    total = m1 + m2
    return (m1 * m2 / total) * np.sqrt(G * total * a * (1.0 - e * e))


# --- projectiles ----------------------------------------------------------------
def projectile(t, x0, v0, g):
    """Uniform gravity, x'' = g: x = x0 + v0 t + g t^2 / 2, v = v0 + g t. Returns (x, v)."""
    x0, v0, g = np.broadcast_arrays(*(np.asarray(a, np.float64) for a in (x0, v0, g)))
    t = _times(t, x0.ndim)
    return x0 + v0 * t + 0.5 * g * t * t, v0 + g * t


# Taylor coefficients of phi2(z) = (z - 1 + exp(-z)) / z^2 = sum_j (-z)^j / (j + 2)!,
# used for |z| < 0.5, where the closed form cancels; 17 terms leave < 1e-18.
_PHI2_TERMS = 17
_PHI2_SERIES = np.array([(-1.0) ** j / float(np.prod(np.arange(1, j + 3, dtype=np.float64)))
                         for j in range(_PHI2_TERMS)])


def _phi1(z: np.ndarray) -> np.ndarray:
    """(1 - exp(-z)) / z, with phi1(0) = 1; expm1 keeps it accurate near 0."""
    z = np.asarray(z, np.float64)
    small = np.abs(z) < 1e-300
    safe = np.where(small, 1.0, z)
    return np.where(small, 1.0, -np.expm1(-safe) / safe)


def _phi2(z: np.ndarray) -> np.ndarray:
    """(z - 1 + exp(-z)) / z^2, with phi2(0) = 1/2: series for |z| < 0.5, closed form above."""
    z = np.asarray(z, np.float64)
    small = np.abs(z) < 0.5
    safe = np.where(small, 1.0, z)
    closed = (safe + np.expm1(-safe)) / (safe * safe)
    series = np.polynomial.polynomial.polyval(z, _PHI2_SERIES)
    return np.where(small, series, closed)


def projectile_linear_drag(t, x0, v0, g, k: float):
    """Linear drag, v' = g - k v (k >= 0), from x(0) = x0, v(0) = v0:

        v(t) = g/k + (v0 - g/k) exp(-k t)
        x(t) = x0 + (g/k) t + (v0 - g/k) (1 - exp(-k t)) / k

    (Taylor 2005, §2.2-2.3), evaluated in the form that stays exact as k -> 0,
        v = v0 exp(-k t) + g t phi1(k t),   x = x0 + v0 t phi1(k t) + g t^2 phi2(k t),
    phi1(z) = (1 - e^-z)/z, phi2(z) = (z - 1 + e^-z)/z^2, so k = 0 gives ``projectile``.
    Terminal velocity g/k. Returns (x, v).
    """
    if k < 0:
        raise ValueError("k must be >= 0")
    x0, v0, g = np.broadcast_arrays(*(np.asarray(a, np.float64) for a in (x0, v0, g)))
    t = _times(t, x0.ndim)
    z = k * t
    p1, p2 = _phi1(z), _phi2(z)
    return x0 + v0 * t * p1 + g * t * t * p2, v0 * np.exp(-z) + g * t * p1


def projectile_energy(x, v, g, mass: float = 1.0):
    """Mechanical energy in uniform gravity, m v.v / 2 - m g.x (potential -g.x, so that
    a = g = -grad(-g.x)); constant without drag, decreasing with drag. x, v: (..., 3)."""
    x, v, g = (np.asarray(a, np.float64) for a in (x, v, g))
    return mass * (0.5 * np.sum(v * v, axis=-1) - np.sum(g * x, axis=-1))
