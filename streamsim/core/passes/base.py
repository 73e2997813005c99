"""The pass interface: one kernel, declared reads and writes.

A pass reads state attributes at ``src`` (``reads``), may read constants and
scratch buffers, and writes attributes at ``dst`` (``writes``) and scratch
buffers (``writes_scratch``), each work-item at its own index only. After a
pass the engine swaps the pairs in ``writes``. The stream-rule test runs every
pass with its outputs pre-filled with a sentinel and checks that every output
element was written and every input is bit-identical afterwards.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyopencl as cl

from streamsim.core.build import build_pass, default_local_size


@dataclass
class StepUniforms:
    """Per-launch uniform values every pass may take: the step size, the clock and the
    step count at the start of the launch, and how many steps the launch advances
    (``count`` > 1 only for a plan whose passes are all ``multi_step``: plan.py,
    ``Plan.steps_per_launch``)."""
    dt: float
    time: float
    step: int
    count: int = 1

    def inner(self, s: int) -> StepUniforms:
        """The uniforms of inner step ``s`` of a multi-step launch: those a launch of one
        step after ``step + s`` steps gets (multi-step plans have a fixed dt, and the clock
        is then (step + s) dt, as Simulation.time computes it)."""
        if s == 0:
            return StepUniforms(self.dt, self.time, self.step)
        return StepUniforms(self.dt, (self.step + s) * self.dt, self.step + s)


def set_kernel_args(kernel: cl.Kernel, args) -> None:
    """``kernel.set_args(*args)``, with the scalar argument types declared on first use.

    Untyped, pyopencl converts each numpy scalar on every call (~8 us each here: 40 us
    per launch of a fountain ``advance`` with four scalars, more than the kernel at
    2^12 particles); typed, it packs them with one generated function (~1 us in all).
    The types come from the arguments themselves (numpy scalars; None for buffers).
    """
    if not getattr(kernel, "_streamsim_typed", False):
        kernel.set_scalar_arg_dtypes([a.dtype if isinstance(a, np.generic) else None
                                      for a in args])
        kernel._streamsim_typed = True
    kernel.set_args(*args)


def global_size(n: int, local_size: int | None) -> tuple[int]:
    if local_size is None:
        return (n,)
    return (((n + local_size - 1) // local_size) * local_size,)


@dataclass
class Pass:
    """Base class. Subclasses set name/reads/writes/defines and implement ``arguments``."""
    name: str
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()
    reads_constant: tuple[str, ...] = ()
    reads_scratch: tuple[str, ...] = ()
    writes_scratch: tuple[str, ...] = ()
    defines: dict = field(default_factory=dict)
    gather: bool = False           # reads other particles' data (N-body, SPH)
    when: object = None            # a schedule (plan.Every): None runs every step
    # The kernel advances ``uniforms.count`` steps per launch with each work-item's state
    # in registers, each inner step exactly as a launch of one step would compute it
    # (anything that depends on the step index recomputed per inner step). Only a pass
    # that reads and writes nothing but its own particles' state can say so.
    multi_step: bool = False
    kernel: cl.Kernel | None = field(default=None, repr=False)

    def build(self, context: cl.Context, precision: str) -> None:
        self.precision = precision
        self.real = np.float32 if precision == "float32" else np.float64
        self.kernel = build_pass(context, self.name, self.defines, precision)

    def build_reference(self, precision: str) -> None:
        """Prepare the numpy twin of this pass (the numpy backend calls this, not build)."""
        self.precision = precision
        self.real = np.float32 if precision == "float32" else np.float64

    def reference(self, arrays: dict, scratch: dict, uniforms: StepUniforms) -> dict:
        """The numpy twin: read ``arrays`` (and ``scratch``), return the written attributes
        (and scratch arrays) as new arrays, never modifying the inputs."""
        raise NotImplementedError(f"pass {self.name!r} has no numpy reference")

    def arguments(self, state, uniforms: StepUniforms) -> list:
        """Kernel arguments in the order the .cl file declares them."""
        raise NotImplementedError

    def work_items(self, state) -> int:
        return state.n

    def enqueue(self, queue, state, uniforms: StepUniforms, local_size: int | None = None):
        n = self.work_items(state)
        if local_size is None:   # the CPU policy (build.default_local_size), None on GPUs
            local_size = default_local_size(queue.device, n)
        args = self.arguments(state, uniforms)
        set_kernel_args(self.kernel, args)
        return cl.enqueue_nd_range_kernel(queue, self.kernel, global_size(n, local_size),
                                          None if local_size is None else (local_size,))

    def bytes_per_particle(self, state) -> int:
        """Bytes read and written per particle (the plan's memory-traffic model)."""
        total = 0
        for name in self.reads + self.writes + self.reads_constant:
            spec = state.specs[name]
            total += spec.nbytes(1, state.precision)
        return total

    def runs(self, step: int) -> bool:
        """Whether this pass runs in the step that starts after ``step`` steps."""
        return self.when is None or self.when.runs(step)

    def written_bytes(self, state, scratch: str) -> int:
        """How much of scratch buffer ``scratch`` one launch writes (the stream-rule test
        checks every byte of it); the whole buffer unless a pass says less."""
        return state.scratch[scratch].size

    def describe(self) -> dict:
        d = {"pass": self.name, "defines": dict(self.defines), "reads": list(self.reads),
             "writes": list(self.writes), "reads_constant": list(self.reads_constant),
             "reads_scratch": list(self.reads_scratch),
             "writes_scratch": list(self.writes_scratch), "gather": self.gather}
        if self.when is not None:
            d["when"] = str(self.when)
        return d

    def describe_all(self) -> list[dict]:
        """The kernels this entry of a plan launches (a composite, the grid sort, has several)."""
        return [self.describe()]
