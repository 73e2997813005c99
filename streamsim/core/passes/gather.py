"""Integrating particles whose acceleration comes from a gather pass (N-body, SPH).

A gather pass (e.g. ``NBodyAccelerate``) reads every particle's position and
writes the scratch buffer ``acceleration`` at its own index. The integrator
then runs as separate passes, each following the stream rule:

* splitting methods: ``kick`` (velocity) and ``drift`` (position) passes in the
  order of the integrator's table, with a gather wherever a kick needs the
  acceleration at a position it has not been computed at. The acceleration is
  carried from one step to the next (leapfrog: one gather per step), so the
  plan has a *prologue* — one gather at start and after a restore — unless the
  step ends with a boundary pass, which moves particles after the last gather;
* Runge-Kutta methods: one ``rk_stage`` pass per stage (the stage points and
  running sums are ping-pong attributes), each after a gather at the stage point.

Each pass has a numpy twin (``reference``) built on streamsim/core/passes/local_reference.py.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streamsim.core.passes.base import Pass, StepUniforms
from streamsim.core.passes.local import LocalPass

RK_ATTRIBUTES = ("stage_position", "stage_velocity", "sum_position", "sum_velocity")


@dataclass
class Kick(LocalPass):
    coef: float = 0.0
    stage: int = 0

    def arguments(self, state, uniforms: StepUniforms) -> list:
        return [np.uint32(state.n), self.real(uniforms.dt), self._p_buffer, self.real(self.coef),
                np.int32(self.stage), state.src("position"), state.src("velocity"),
                state.scratch["acceleration"], state.dst("velocity")]

    def reference(self, arrays, scratch, uniforms):
        ref, real = self._ref, self.real
        tau = real(self.coef) * real(uniforms.dt)
        v = arrays["velocity"]
        if ref.has_drag:
            v = ref.drag_flow(v, real(0.5) * tau, self.stage)
        v = v + tau * (scratch["acceleration"] + ref.accel_position(arrays["position"]))
        if ref.has_drag:
            v = ref.drag_flow(v, real(0.5) * tau, self.stage)
        return {"velocity": v}


@dataclass
class Drift(LocalPass):
    coef: float = 0.0

    def arguments(self, state, uniforms: StepUniforms) -> list:
        args = [np.uint32(state.n), self.real(uniforms.dt), self._p_buffer, self.real(self.coef),
                state.src("position"), state.src("velocity")]
        if "carry" in state.pairs:
            args.append(state.src("carry"))
        args.append(state.dst("position"))
        if "carry" in state.pairs:
            args.append(state.dst("carry"))
        return args

    def reference(self, arrays, scratch, uniforms):
        x, c = arrays["position"], arrays.get("carry", np.zeros_like(arrays["position"]))
        dx = (self.real(self.coef) * self.real(uniforms.dt)) * arrays["velocity"]
        x, c = self._ref.drift(x, c, dx)
        out = {"position": x}
        if "carry" in self.writes:
            out["carry"] = c
        return out


@dataclass
class RKStage(LocalPass):
    weight: float = 0.0
    next_node: float = 0.0
    first: bool = False
    last: bool = False

    def arguments(self, state, uniforms: StepUniforms) -> list:
        args = [np.uint32(state.n), self.real(uniforms.dt), self._p_buffer, self.real(self.weight),
                self.real(self.next_node), state.src("position"), state.src("velocity")]
        if "carry" in state.pairs:
            args.append(state.src("carry"))
        if not self.first:
            args += [state.src(a) for a in RK_ATTRIBUTES]
        args.append(state.scratch["acceleration"])
        args += [state.dst(a) for a in self.writes]
        return args

    def reference(self, arrays, scratch, uniforms):
        ref, real = self._ref, self.real
        dt = real(uniforms.dt)
        x0, v0 = arrays["position"], arrays["velocity"]
        if self.first:
            xs, vs, sx, sv = x0, v0, np.zeros_like(x0), np.zeros_like(v0)
        else:
            xs, vs, sx, sv = (arrays[a] for a in RK_ATTRIBUTES)
        a_s = scratch["acceleration"] + ref.accel_full(xs, vs)
        sx = sx + real(self.weight) * vs
        sv = sv + real(self.weight) * a_s
        if self.last:
            x, c = ref.drift(x0, arrays.get("carry", np.zeros_like(x0)), dt * sx)
            out = {"position": x, "velocity": v0 + dt * sv, "carry": c}
        else:
            c = real(self.next_node) * dt
            out = {"stage_position": x0 + c * vs, "stage_velocity": v0 + c * a_s,
                   "sum_position": sx, "sum_velocity": sv}
        return {k: out[k] for k in self.writes}


def gather_passes(integrator, gather: Pass, gather_at_stage, defines: dict, params: np.ndarray,
                  compensated: bool, collide: Pass | None) -> tuple[list[Pass], list[Pass]]:
    """(prologue, step) pass lists for a gather-force scene.

    ``gather`` reads "position"; ``gather_at_stage`` is the same gather reading
    "stage_position" (RK stage points)."""
    common = dict(params=params, defines=dict(defines), integrator=integrator)
    position_writes = ("position", "carry") if compensated else ("position",)
    passes: list[Pass] = []
    prologue: list[Pass] = []
    if integrator.family == "splitting":
        def sequence(valid_at_start):
            seq, valid = [], valid_at_start
            for stage, (k, d) in enumerate(zip(integrator.kicks, integrator.drifts)):
                if k != 0:
                    if not valid:
                        seq.append(gather)
                        valid = True
                    seq.append(Kick("kick", reads=("position", "velocity"), writes=("velocity",),
                                    reads_scratch=("acceleration",), coef=k, stage=stage, **common))
                if d != 0:
                    seq.append(Drift("drift", reads=("position", "velocity") + position_writes[1:],
                                     writes=position_writes, coef=d, **common))
                    valid = False
            if collide is not None:
                seq.append(collide)
                valid = False
            return seq, valid
        seq, valid_at_end = sequence(True)
        if valid_at_end:                  # the carried acceleration stays valid between steps
            passes, prologue = seq, [gather]
        else:
            passes, _ = sequence(False)
    else:
        B, C = integrator.weights, integrator.nodes
        for s in range(len(B)):
            first, last = s == 0, s == len(B) - 1
            passes.append(gather if first else gather_at_stage)
            reads = ("position", "velocity") + position_writes[1:] + (() if first else RK_ATTRIBUTES)
            writes = ("position", "velocity") + position_writes[1:] if last else RK_ATTRIBUTES
            stage_defines = dict(defines, RK_FIRST=first, RK_LAST=last)
            passes.append(RKStage("rk_stage", reads=reads, writes=writes,
                                  reads_scratch=("acceleration",), weight=B[s],
                                  next_node=0.0 if last else C[s + 1], first=first, last=last,
                                  params=params, defines=stage_defines, integrator=integrator))
        if collide is not None:
            passes.append(collide)
    return prologue, passes
