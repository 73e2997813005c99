"""Time-step stability: limits per integrator, and the pre-run check the engine calls.

Linear analysis. For the test problem x'' = -w^2 x - k x' (a spring of angular
frequency w with linear drag k), one step of any integrator in
streamsim/core/integrators.py is a linear map (x, v) -> M (x, v): the amplification
matrix. ``step_matrix`` builds M by running the integrator's own coefficient
table on the two basis vectors, with the same semantics as the kernels (for
splitting methods, stage s is kick(K[s] dt) then drift(D[s] dt), drag applied
inside each kick by its exact flow, half before and half after; for the
explicit Runge-Kutta family, stage s evaluates the force at y + C[s] dt k_{s-1}
and the step adds dt sum B[s] k_s). The step is stable when both eigenvalues
satisfy |lambda| <= 1; their modulus (``growth_per_step``) is the amplitude
factor per step.

Where the boundary lies is found with the Schur-Cohn (Jury) test on the
characteristic polynomial lambda^2 - t lambda + d (t = trace, d = det):
both roots lie in the closed unit disc iff |d| <= 1 and |t| <= 1 + d. It is
equivalent to the eigenvalue test for 2 x 2 matrices but well conditioned at
the boundary of a symplectic method, where M is nearly defective (the double
eigenvalue -1 at w dt = 2 for leapfrog) and computed eigenvalues carry errors
of order sqrt(machine epsilon).

Limits derived here (``oscillator_limit``, largest stable w dt; the tests
check them against the eigenvalues and against brute-force runs):

  euler             0       amplitude grows by sqrt(1 + (w dt)^2) per step
  symplectic_euler  2       trace 2 - (w dt)^2
  leapfrog          2       same trace as symplectic Euler
  rk4               2 sqrt(2) = 2.828  |R(i y)|^2 = 1 - y^6/72 + y^8/576, R the
                            degree-4 Taylor polynomial of exp; the often quoted
                            2.785 is R's limit on the negative real axis, which
                            applies to drag (``drag_limit``), not to oscillation
  yoshida4          1.573   (Yoshida's triple jump of leapfrog; its negative
                            middle substep shrinks the range)

Drag alone (v' = -k v, ``drag_limit``, largest stable k dt): splitting methods
apply its exact flow and are stable for any k dt; euler 2; rk4 2.785.

Problem-specific helpers: ``softening_omega``/``nbody_dt_limit`` (a particle
passing through the core of a Plummer-softened mass m oscillates with
w0 = sqrt(G m / eps^3), so the oscillator limit applies to w0, and the usual
accuracy criterion is dt <= eta sqrt(eps^3 / (G m)), the softening crossing
time), and ``sph_dt_limit`` (Monaghan's CFL, viscous and force criteria as in
Morris, Fox & Zhu 1997, J. Comput. Phys. 136, 214, section 2.5:
dt <= 0.25 h / c, 0.125 h^2 / nu, 0.25 sqrt(h / |a|)).

``check_dt`` combines them: a step that is certainly unstable raises
SceneError naming the suggested dt; one that is close to a limit or only
inaccurate yields warnings the engine prints.

``check_scene_dt(scene)`` is the pre-run check of ``streamsim run`` (before
anything is built): the scene family's ``check_dt``. For a fixed dt that is
``check_fixed_dt`` with the family's own terms: it derives the frequencies from
the scene and calls ``check_dt``. What it reads:

* springs: w^2 = sum k; attractors with softening eps > 0: the core frequency
  w0^2 = GM / eps^3 (the largest over attractors, added to the springs' w^2:
  the stiffness at the worst point); an attractor with eps = 0 only warns;
* linear drag: the summed rate k (quadratic drag and vortices are not checked);
* ``[nbody]`` (streamsim/families/nbody/family.py): stability of a bound pair through each other's softened core,
  w0 = sqrt(G (m_i + m_j) / eps^3) with the largest pair mass (``check_dt``'s
  nbody term, which also warns above 0.2 / w0); accuracy: a warning when dt
  exceeds the softening crossing time eps / sqrt(G M / R) with the total mass
  M (generator ``total_mass``, ``m1 + m2``, or count x mass) and the system
  radius R (Plummer scale, layout radius). The total mass does not enter the
  refusal: sqrt(G M / eps^3) assumes all of it within eps (a cold collapse),
  which refused every bundled N-body scene. A two-body ``kepler`` generator
  checks its pericentre frequency sqrt(G M / r_p^3) instead (its closest
  approach is known), without the no-softening warning;
* ``[sph]`` (streamsim/families/sph/family.py): the SPH plan picks its own step on the device
  every step (CFL, viscous and force limits), so ``time.dt`` does not apply;
  what is fixed before the run is the Courant factor: ``sph.cfl`` h / c0 (the
  first step) above twice the CFL limit 0.25 h / c0 of Morris et al. (1997)
  is refused, above it warned;
* explicit Euler: the growth over ``time.steps`` (so ``--steps`` matters).
"""
from __future__ import annotations

import math
from functools import cache

import numpy as np

from streamsim.core.integrators import INTEGRATORS, Integrator
from streamsim.core.scene import Attractor, LinearDrag, Spring
from streamsim.errors import SceneError

__all__ = [
    "check_dt",
    "check_fixed_dt",
    "check_scene_dt",
    "scene_omega",
    "drag_limit",
    "euler_growth_dt",
    "growth_per_step",
    "is_stable",
    "nbody_dt_limit",
    "oscillator_limit",
    "softening_omega",
    "sph_dt_limit",
    "sph_dt_terms",
    "step_matrix",
]

# Relative slack of the stability test: det and trace carry a few ulps of rounding,
# and a symplectic map has det = 1 exactly in exact arithmetic.
_TOL = 1e-12
# check_dt: warn above this fraction of a hard limit; suggest this fraction of it.
NEAR_LIMIT = 0.7
SUGGEST_FRACTION = 0.5


def _integrator(integrator: str | Integrator) -> Integrator:
    if isinstance(integrator, Integrator):
        return integrator
    try:
        return INTEGRATORS[integrator]
    except KeyError:
        raise SceneError(f"integrator: unknown {integrator!r}; known: "
                         f"{', '.join(sorted(INTEGRATORS))}") from None


def step_matrix(integrator: str | Integrator, omega: float, dt: float, k: float = 0.0) -> np.ndarray:
    """The 2 x 2 matrix M with (x, v)_{n+1} = M (x, v)_n for x'' = -omega^2 x - k x'."""
    it = _integrator(integrator)
    w2 = omega * omega
    y = np.eye(2)                        # columns: the two basis states, stepped together
    x, v = y[0].copy(), y[1].copy()
    if it.family == "splitting":
        for kick, drift in zip(it.kicks, it.drifts):
            tau = kick * dt
            if tau != 0.0:
                damp = math.exp(-k * tau / 2)         # exact drag flow, half before and after
                v = (v * damp - tau * w2 * x) * damp
            x = x + drift * dt * v
    else:
        kx, kv = np.zeros(2), np.zeros(2)             # k_{s-1}: the previous stage's slope
        sx, sv = np.zeros(2), np.zeros(2)             # sum of B[s] k_s
        for c, b in zip(it.nodes, it.weights):
            xs, vs = x + c * dt * kx, v + c * dt * kv
            kx, kv = vs, -w2 * xs - k * vs
            sx, sv = sx + b * kx, sv + b * kv
        x, v = x + dt * sx, v + dt * sv
    return np.array([x, v])


def growth_per_step(integrator: str | Integrator, omega: float, dt: float, k: float = 0.0) -> float:
    """Spectral radius of the step matrix: the amplitude factor per step (> 1 grows)."""
    return float(np.max(np.abs(np.linalg.eigvals(step_matrix(integrator, omega, dt, k)))))


def is_stable(integrator: str | Integrator, omega: float, dt: float, k: float = 0.0) -> bool:
    """Both eigenvalues in the unit disc (Schur-Cohn test, see the module docstring),
    with the boundary itself unstable when omega > 0 (at |t| = 1 + d the double root
    of a symplectic map gives linear growth)."""
    m = step_matrix(integrator, omega, dt, k)
    t, d = m[0, 0] + m[1, 1], m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    if omega == 0.0:
        # Drag alone: M is triangular; x is neutral (eigenvalue 1), v decays by M[1, 1].
        return abs(m[1, 1]) <= 1 + _TOL
    return abs(d) <= 1 + _TOL and abs(t) < 1 + d - _TOL


def _first_unstable(stable, upper: float, grid: int = 8000) -> float:
    """Smallest y in (0, upper] with stable(y) False, to ~1e-13; inf if none on the grid."""
    ys = np.linspace(0.0, upper, grid + 1)[1:]
    bad = next((i for i, y in enumerate(ys) if not stable(y)), None)
    if bad is None:
        return math.inf
    if bad == 0:
        lo = 0.0
        if not stable(ys[0] * 1e-6):
            return 0.0                    # unstable arbitrarily close to 0 (explicit Euler)
    else:
        lo = ys[bad - 1]
    hi = ys[bad]
    while hi - lo > 1e-13 * max(hi, 1.0):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


@cache
def _oscillator_limit(name: str) -> float:
    return _first_unstable(lambda y: is_stable(name, 1.0, y), upper=8.0)


@cache
def _drag_limit(name: str) -> float:
    return _first_unstable(lambda y: is_stable(name, 0.0, y, k=1.0), upper=8.0)


def oscillator_limit(integrator: str | Integrator) -> float:
    """Largest stable omega * dt for an undamped oscillator (0.0: unstable for every dt)."""
    return _oscillator_limit(_integrator(integrator).name)


def drag_limit(integrator: str | Integrator) -> float:
    """Largest stable k * dt for linear drag v' = -k v (inf: stable for every dt)."""
    return _drag_limit(_integrator(integrator).name)


def euler_growth_dt(omega: float, duration: float, max_growth: float) -> float:
    """Largest dt for which explicit Euler's oscillator amplitude grows by at most
    ``max_growth`` over ``duration``: (1 + omega^2 dt^2)^(duration / (2 dt)) is
    increasing in dt, so solve (duration / (2 dt)) ln(1 + omega^2 dt^2) = ln(max_growth)
    by bisection (for small dt, dt ~ 2 ln(max_growth) / (omega^2 duration))."""
    target = math.log(max_growth)

    def growth(dt):
        return duration / (2 * dt) * math.log1p((omega * dt) ** 2)

    lo, hi = 0.0, duration
    if growth(hi) <= target:
        return hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if growth(mid) <= target else (lo, mid)
    return lo


def softening_omega(eps: float, G: float, mass: float) -> float:
    """w0 = sqrt(G m / eps^3): near the centre of a Plummer-softened mass m the
    acceleration is a = -G m r / (r^2 + eps^2)^(3/2) ~ -(G m / eps^3) r."""
    if eps <= 0:
        return math.inf
    return math.sqrt(G * mass / eps ** 3)


def nbody_dt_limit(eps: float, G: float, mass: float, eta: float = 0.2,
                   v_max: float | None = None) -> float:
    """Accuracy limit of an N-body step: eta times the softening crossing time
    sqrt(eps^3 / (G m)) = 1 / w0, and, with a largest speed v_max, eta eps / v_max
    (the time to cross the softening length). ``mass``: the mass a particle can meet
    within eps, e.g. the pair mass m_i + m_j for close encounters, the total mass for a
    cold collapse. 0 when eps = 0 (no softening: no finite dt resolves an encounter)."""
    if eps <= 0:
        return 0.0
    limit = eta / softening_omega(eps, G, mass)
    if v_max:
        limit = min(limit, eta * eps / v_max)
    return limit


def sph_dt_terms(h: float, c_sound: float, nu: float = 0.0, max_accel: float = 0.0,
                 v_max: float = 0.0, cfl: float = 0.25, visc: float = 0.125,
                 force: float = 0.25) -> dict:
    """The three SPH step criteria (Morris, Fox & Zhu 1997, section 2.5; Monaghan 1992):
    ``cfl`` = cfl h / (c + v_max), ``viscous`` = visc h^2 / nu, ``force`` =
    force sqrt(h / |a|max); a term whose input is 0 is inf."""
    signal = c_sound + v_max
    return {"cfl": cfl * h / signal if signal > 0 else math.inf,
            "viscous": visc * h * h / nu if nu > 0 else math.inf,
            "force": force * math.sqrt(h / max_accel) if max_accel > 0 else math.inf}


def sph_dt_limit(h: float, c_sound: float, nu: float = 0.0, max_accel: float = 0.0,
                 **kwargs) -> float:
    """The smallest of ``sph_dt_terms``."""
    return min(sph_dt_terms(h, c_sound, nu, max_accel, **kwargs).values())


def _exp_text(log_value: float) -> str:
    """exp(log_value) as text, also beyond the float range (1e400 growth)."""
    if log_value < 700:
        return f"{math.exp(log_value):.3g}"
    return f"1e{log_value / math.log(10):.0f}"


def _round_down(x: float) -> float:
    """x rounded down to two significant digits (a dt a user can type)."""
    if not math.isfinite(x) or x <= 0:
        return x
    e = math.floor(math.log10(x)) - 1
    # 1e-9 slack: 0.004 / 1e-4 is 39.99999999... in binary, and 0.004 should stay 0.004.
    return math.floor(x / 10 ** e * (1 + 1e-9)) * 10 ** e


def check_dt(dt: float, integrator: str | Integrator, *, omega: float | None = None,
             drag: float | None = None, steps: int | None = None, nbody: dict | None = None,
             sph: dict | None = None, max_growth: float = 2.0, strict: bool = True,
             where: str = "time.dt") -> list[str]:
    """Check a step size before a run; return warnings, raise SceneError if unstable.

    omega: the largest angular frequency of a linear restoring force (a spring
      sqrt(k/m); a chain's highest mode 2 sqrt(k/m)); drag: the linear drag rate k;
    steps: the run length (for explicit Euler's growth over the run);
    nbody: keyword arguments of ``nbody_dt_limit`` (eps, G, mass, eta, v_max);
    sph: keyword arguments of ``sph_dt_limit`` (h, c_sound, nu, max_accel, ...).
    Unstable (raises, or with ``strict=False`` a warning): omega dt at or above the
    integrator's oscillator limit (also for the softening frequency of nbody), k dt at
    or above its drag limit, explicit Euler growing by more than ``max_growth`` over
    ``steps``, dt above twice the SPH limit. The message suggests a dt:
    ``SUGGEST_FRACTION`` of the binding limit, rounded down to two digits.
    """
    if not dt > 0:
        raise SceneError(f"{where}: must be > 0, got {dt!r}")
    it = _integrator(integrator)
    warnings: list[str] = []
    errors: list[str] = []
    suggest: list[float] = []

    def oscillation(w: float, what: str) -> None:
        lim = oscillator_limit(it)
        y = w * dt
        if lim > 0:
            if y >= lim:
                errors.append(f"{it.name} is unstable for {what}: w*dt = {y:.4g} >= {lim:.4g}")
                suggest.append(SUGGEST_FRACTION * lim / w)
            elif y >= NEAR_LIMIT * lim:
                warnings.append(f"{where} = {dt:g} is {y / lim:.0%} of {it.name}'s stability "
                                f"limit for {what} (w*dt = {y:.3g}, limit {lim:.4g})")
            if steps and it.family == "rk" and y > 0:
                log_decay = -steps * math.log(growth_per_step(it, w, dt))
                if log_decay > math.log(max_growth):
                    warnings.append(f"{it.name} damps {what} by a factor "
                                    f"{_exp_text(log_decay)} over {steps} steps "
                                    "(numerical dissipation)")
            return
        rho = growth_per_step(it, w, dt)
        if steps:
            log_growth = steps * math.log(rho)
            if log_growth > math.log(max_growth):
                errors.append(f"{it.name} grows {what} by a factor {_exp_text(log_growth)} over "
                              f"{steps} steps (sqrt(1 + (w*dt)^2) = {rho:.6g} per step)")
                suggest.append(euler_growth_dt(w, steps * dt, max_growth))
            return
        doubling = math.log(2) / math.log(rho) if rho > 1 else math.inf
        warnings.append(f"{it.name} is unstable for every dt on {what}: the amplitude grows "
                        f"by {rho:.6g} per step (doubles in {doubling:.3g} steps)")

    if omega:
        oscillation(omega, f"an oscillation of w = {omega:g} 1/s")
    if drag:
        lim = drag_limit(it)
        y = drag * dt
        if y >= lim:
            errors.append(f"{it.name} is unstable for linear drag: k*dt = {y:.4g} >= {lim:.4g}")
            suggest.append(SUGGEST_FRACTION * lim / drag)
        elif it.family == "rk" and y > 1:
            warnings.append(f"k*dt = {y:.3g} > 1: {it.name}'s drag step overshoots "
                            f"(velocity changes sign each step)")
    if nbody is not None:
        eps, G, mass = nbody["eps"], nbody["G"], nbody["mass"]
        if eps <= 0:
            warnings.append("nbody: no softening (eps = 0): close encounters are unresolved "
                            "for any dt, coincident particles give infinite forces")
        else:
            oscillation(softening_omega(eps, G, mass), "a pass through a softened core "
                        f"(w0 = sqrt(G m / eps^3) = {softening_omega(eps, G, mass):.4g} 1/s)")
            lim = nbody_dt_limit(**nbody)
            if dt > lim:
                warnings.append(f"{where} = {dt:g} exceeds the softening crossing-time limit "
                                f"{lim:.3g} (eta = {nbody.get('eta', 0.2)}): close encounters "
                                "are inaccurate")
    if sph is not None:
        terms = sph_dt_terms(**sph)
        name, lim = min(terms.items(), key=lambda kv: kv[1])
        if dt > 2 * lim:
            errors.append(f"SPH {name} limit is {lim:.3g}, dt is {dt / lim:.3g} times it")
            suggest.append(lim)                 # the criteria carry their own safety factors
        elif dt > lim:
            warnings.append(f"{where} = {dt:g} exceeds the SPH {name} limit {lim:.3g}")

    if errors:
        message = f"{where} = {dt:g}: " + "; ".join(errors)
        if suggest:
            message += f"; use {where} <= {_round_down(min(suggest)):g}"
        if strict:
            raise SceneError(message)
        warnings.insert(0, message)
    return warnings


def derived(compute, scene, key: str, what: str) -> float:
    """A quantity derived from scene values, which must be a finite positive float:
    SceneError naming ``key`` when it under- or overflows (a = 1e308 cubed)."""
    try:
        value = compute()
    except (OverflowError, ZeroDivisionError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        where = f"{scene.path}: " if scene.path else ""
        raise SceneError(f"{where}{key}: {what} is not a finite positive number with these "
                         "values (their magnitudes under- or overflow)")
    return value



# --- the pre-run check of a scene ------------------------------------------------------
def scene_omega(scene) -> tuple[float, list[str], list[str]]:
    """(w, sources, warnings): the largest angular frequency of the scene's linear
    restoring forces (springs, softened attractor cores), the terms it came from, and
    warnings for terms that have no finite frequency (unsoftened attractors)."""
    sources, warnings = [], []
    w2 = 0.0
    k_spring = sum(f.k for f in scene.forces if isinstance(f, Spring))
    if k_spring > 0:
        w2 += k_spring
        sources.append(f"springs k = {k_spring:g}")
    core = 0.0
    for i, f in enumerate(scene.forces):
        if not isinstance(f, Attractor) or f.strength <= 0:
            continue
        if f.softening == 0:
            warnings.append(f"forces[{i}] (attractor) has softening 0: near its centre the "
                            "force is unbounded and no dt resolves a close pass")
            continue
        w0 = derived(lambda f=f: softening_omega(f.softening, 1.0, f.strength), scene,
                     f"forces[{i}].softening", "the attractor's core frequency sqrt(GM / eps^3)")
        if w0 * w0 > core:
            core = w0 * w0
            label = f"forces[{i}] attractor core sqrt(GM/eps^3) = {w0:.4g}"
    if core > 0:
        w2 += core
        sources.append(label)
    return math.sqrt(w2), sources, warnings


def check_scene_dt(scene, strict: bool = True) -> list[str]:
    """The pre-run dt check of any scene: its family's ``check_dt``."""
    from streamsim.families.registry import family_of
    return family_of(scene).check_dt(scene, strict)


def check_fixed_dt(scene, strict: bool = True, *, omega_terms=(), nbody: dict | None = None,
                   warnings=()) -> list[str]:
    """The pre-run dt check of a scene with a fixed ``time.dt`` (see the module docstring
    for what it reads). A family adds its own terms: ``omega_terms`` (angular frequency,
    label) pairs, the ``nbody`` softened-pair term of ``check_dt`` and ``warnings``.

    Returns warnings (for the runner's log); an unstable configuration raises
    SceneError naming ``time.dt`` and the suggested dt, or with ``strict=False``
    (``streamsim run --allow-unstable``) becomes the first warning."""
    where = f"{scene.path}: " if scene.path else ""
    omega, sources, found_warnings = scene_omega(scene)
    for w, label in omega_terms:
        omega = math.sqrt(omega * omega + w * w)
        sources.append(label)
    found_warnings += list(warnings)
    drag = sum(f.k for f in scene.forces if isinstance(f, LinearDrag))
    try:
        found = check_dt(scene.time.dt, scene.integrator, omega=omega or None, drag=drag or None,
                         steps=scene.time.steps, nbody=nbody, strict=True)
    except SceneError as exc:
        message = f"{where}{exc}"
        if sources:
            message += f" [w from {', '.join(sources)}]"
        if strict:
            raise SceneError(f"{message} (--allow-unstable runs it anyway)") from None
        found = [f"unstable, running anyway (--allow-unstable): {message}"] + check_dt(
            scene.time.dt, scene.integrator, omega=omega or None, drag=drag or None,
            steps=scene.time.steps, nbody=nbody, strict=False)[1:]
    unstable = [w for w in found if w.startswith("unstable, running anyway")]
    return unstable + found_warnings + [w for w in found if w not in unstable]
