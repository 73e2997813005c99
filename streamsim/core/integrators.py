"""Time integrators, a registry keyed by name.

Two families, each defined by a coefficient table that both the OpenCL
kernels (as -D initialiser lists) and the numpy reference loop over:

* ``splitting``: a sequence of kicks and drifts, stage s = kick(K[s]*dt) then
  drift(D[s]*dt) (a zero drift is skipped). A kick applies the position-dependent acceleration; drag
  (the only velocity-dependent force) is applied inside each kick by its exact
  flow, half before and half after (Strang splitting), so a symmetric table
  keeps its order with drag present.
* ``rk``: explicit Runge-Kutta whose Butcher matrix has only its subdiagonal
  (a[s+1][s] = c[s+1]), with nodes C and weights B; the acceleration includes drag.

For orbits: splitting methods are symplectic (bounded energy error), RK and
explicit Euler are not (secular drift).
"""
from __future__ import annotations

from dataclasses import dataclass

_CBRT2 = 2.0 ** (1.0 / 3.0)
_W1 = 1.0 / (2.0 - _CBRT2)        # Yoshida (1990), Phys. Lett. A 150, 262, eq. (5.19)
_W0 = -_CBRT2 / (2.0 - _CBRT2)


@dataclass(frozen=True)
class Integrator:
    name: str
    family: str                    # "splitting" or "rk"
    order: int
    symplectic: bool
    time_reversible: bool
    doc: str
    kicks: tuple[float, ...] = ()  # splitting: K[s]
    drifts: tuple[float, ...] = ()  # splitting: D[s]
    nodes: tuple[float, ...] = ()  # rk: C[s]
    weights: tuple[float, ...] = ()  # rk: B[s]

    @property
    def stages(self) -> int:
        return len(self.kicks) if self.family == "splitting" else len(self.weights)

    @property
    def force_evaluations(self) -> int:
        """Acceleration evaluations per step (a gather pass each, for N-body).

        For a splitting method, one per non-zero drift: each drift makes a new
        position, whose acceleration serves every kick until the next drift
        (the last one carried into the next step's first kick)."""
        if self.family == "rk":
            return len(self.weights)
        return sum(1 for d in self.drifts if d != 0.0)

    def defines(self) -> dict:
        """-D defines selecting this integrator in kernels/particles/integrate.h."""
        if self.family == "splitting":
            return {"INTEGRATOR_SPLITTING": None, "N_STAGES": self.stages,
                    "KICK_COEFS": self.kicks, "DRIFT_COEFS": self.drifts}
        return {"INTEGRATOR_RK": None, "N_STAGES": self.stages,
                "RK_NODES": self.nodes, "RK_WEIGHTS": self.weights}


INTEGRATORS: dict[str, Integrator] = {}


def register(integrator: Integrator) -> Integrator:
    INTEGRATORS[integrator.name] = integrator
    return integrator


register(Integrator(
    "euler", "rk", order=1, symplectic=False, time_reversible=False,
    doc="Explicit (forward) Euler: x += dt v(t), v += dt a(t). First order; energy of an "
        "oscillator grows by (1 + w^2 dt^2) per step.",
    nodes=(0.0,), weights=(1.0,)))
register(Integrator(
    "symplectic_euler", "splitting", order=1, symplectic=True, time_reversible=False,
    doc="Semi-implicit (symplectic) Euler, kick then drift: v += dt a(x); x += dt v. "
        "First order, symplectic, stable for w dt < 2.",
    kicks=(1.0,), drifts=(1.0,)))
register(Integrator(
    "leapfrog", "splitting", order=2, symplectic=True, time_reversible=True,
    doc="Velocity Verlet / leapfrog kick-drift-kick: v += dt/2 a; x += dt v; v += dt/2 a. "
        "Second order, symplectic, time-reversible; one force evaluation per step when the "
        "acceleration is carried between steps (N-body).",
    kicks=(0.5, 0.5), drifts=(1.0, 0.0)))
register(Integrator(
    "yoshida4", "splitting", order=4, symplectic=True, time_reversible=True,
    doc="Yoshida (1990) fourth-order symplectic: leapfrog composed with steps w1, w0, w1 "
        "(w1 = 1/(2 - 2^(1/3)), w0 = -2^(1/3) w1). Three force evaluations per step.",
    # Three leapfrog substeps, written out: the adjacent half-kicks K(w1/2) K(w0/2) are
    # not merged, because with drag inside a kick (Strang) K(a) K(b) != K(a + b), and
    # merging them would break the symmetric composition (it measured second order).
    kicks=(_W1 / 2, _W1 / 2, _W0 / 2, _W0 / 2, _W1 / 2, _W1 / 2),
    drifts=(_W1, 0.0, _W0, 0.0, _W1, 0.0)))
register(Integrator(
    "rk4", "rk", order=4, symplectic=False, time_reversible=False,
    doc="Classical fourth-order Runge-Kutta (nodes 0, 1/2, 1/2, 1; weights 1/6, 1/3, 1/3, "
        "1/6). Fourth order, not symplectic: orbit energy drifts secularly.",
    nodes=(0.0, 0.5, 0.5, 1.0), weights=(1 / 6, 1 / 3, 1 / 3, 1 / 6)))


def get_integrator(name: str) -> Integrator:
    return INTEGRATORS[name]
