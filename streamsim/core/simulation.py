"""The Python API: a Simulation built from a scene, stepped, read as numpy arrays.

    import streamsim
    sim = streamsim.Simulation(streamsim.load_scene("scenes/fountain.toml"))
    sim.run(100)
    state = sim.state()          # {"position": (N, 3) array, "velocity": ..., ...}

Two backends run the same plan: ``opencl`` (the kernels) and ``numpy`` (each
pass's numpy twin, float64 by default).
"""
from __future__ import annotations

import numpy as np
import pyopencl as cl

from streamsim.core.device import Device, get_device
from streamsim.core.initial import initial_state
from streamsim.core.passes.base import StepUniforms
from streamsim.core.passes.local import LocalPass
from streamsim.core.plan import Plan, build_plan
from streamsim.core.scene import Scene
from streamsim.core.state import DeviceState
from streamsim.errors import DeviceError, NumericalError, SceneError

BACKENDS = ("opencl", "numpy")


class OpenCLBackend:
    def __init__(self, plan: Plan, n: int, device: Device, local_size: int | None,
                 lanes: int | None = None):
        self.plan, self.device, self.local_size = plan, device, local_size
        device.check_precision(plan.precision)
        total, largest = DeviceState.nbytes(n, plan.attributes, plan.precision)
        device.check_memory(total, largest)
        if local_size is not None:
            if local_size < 1 or local_size > device.cl_device.max_work_group_size:
                raise DeviceError(f"local size {local_size} is outside 1..."
                                  f"{device.cl_device.max_work_group_size} for {device.info.name!r}")
        try:
            self.state = DeviceState(device.context, device.queue, n, plan.attributes,
                                     plan.precision)
        except cl.MemoryError as exc:
            raise DeviceError(f"device out of memory allocating {total / 2**20:.1f} MiB: {exc}") from None
        for p in plan.prologue + plan.passes:
            if lanes is not None and isinstance(p, LocalPass):
                p.lanes = lanes
            p.build(device.context, plan.precision)

    def load(self, arrays: dict[str, np.ndarray], uniforms: StepUniforms) -> None:
        for name in self.state.specs:
            self.state.upload(name, arrays[name])
        self._run(self.plan.prologue, uniforms)

    def _run(self, passes, uniforms) -> None:
        queue = self.device.queue
        for p in passes:
            p.enqueue(queue, self.state, uniforms, self.local_size)
            self.state.swap(p.writes)

    def step(self, uniforms: StepUniforms) -> None:
        self._run(self.plan.passes, uniforms)

    def read(self) -> dict[str, np.ndarray]:
        return self.state.download_all()

    def finish(self) -> None:
        self.device.queue.finish()


class NumpyBackend:
    def __init__(self, plan: Plan, n: int):
        self.plan, self.n = plan, n
        self.arrays: dict[str, np.ndarray] = {}
        self.scratch: dict[str, np.ndarray] = {}
        for p in plan.prologue + plan.passes:
            p.build_reference(plan.precision)

    def load(self, arrays, uniforms):
        for spec in self.plan.attributes:
            self.arrays[spec.name] = np.ascontiguousarray(
                arrays[spec.name], dtype=spec.dtype(self.plan.precision)).reshape(spec.shape(self.n))
        self._run(self.plan.prologue, uniforms)

    def _run(self, passes, uniforms):
        for p in passes:
            out = p.reference(self.arrays, self.scratch, uniforms)
            for name, value in out.items():
                (self.arrays if name in self.arrays else self.scratch)[name] = value

    def step(self, uniforms):
        self._run(self.plan.passes, uniforms)

    def read(self):
        return {k: v.copy() for k, v in self.arrays.items()}

    def finish(self):
        pass


class Simulation:
    """One scene, one backend, one state; ``step`` advances it, ``state`` reads it."""

    def __init__(self, scene: Scene, backend: str = "opencl", precision: str | None = None,
                 device: Device | str | None = None, local_size: int | None = None,
                 lanes: int | None = None):
        if backend not in BACKENDS:
            raise SceneError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
        if precision is not None and precision not in ("float32", "float64"):
            raise SceneError(f"precision must be float32 or float64; got {precision!r}")
        if precision is None:
            precision = "float64" if backend == "numpy" else scene.precision
        self.scene, self.backend_name, self.precision = scene, backend, precision
        self.plan = build_plan(scene, precision)
        if backend == "opencl":
            # Device checks (fp64, memory for the count the scene asks for) come before
            # any allocation, host or device.
            self.device = device if isinstance(device, Device) else get_device(device)
            self.device.check_precision(precision)
            if scene.particles.layout != "file" and scene.particles.count:
                self.device.check_memory(*DeviceState.nbytes(scene.particles.count,
                                                             self.plan.attributes, precision))
        else:
            self.device = None
        initial = self.plan.initial_state() if self.plan.initial_state else initial_state(scene)
        self.n = initial["position"].shape[0]
        self.mass = initial.get("mass")
        if backend == "opencl":
            # lanes: particles per work-item of the per-particle passes (kernels/lanes.h);
            # None picks the device's (build.default_lanes). Results are the same bits.
            self.backend = OpenCLBackend(self.plan, self.n, self.device, local_size, lanes)
        else:
            self.backend = NumpyBackend(self.plan, self.n)
        self.steps_done = 0
        self.dt = scene.time.dt
        self.backend.load(initial, self._uniforms())

    # --- stepping -------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.steps_done * self.dt     # t = k dt exactly: no drift from summing dt

    def _uniforms(self) -> StepUniforms:
        return StepUniforms(self.dt, self.time, self.steps_done)

    def step(self, count: int = 1) -> None:
        for _ in range(count):
            self.backend.step(self._uniforms())
            self.steps_done += 1

    run = step

    def finish(self) -> None:
        self.backend.finish()

    # --- state --------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """The current state as numpy arrays (a copy), plus ``alive`` with an emitter."""
        arrays = self.backend.read()
        if "births" in arrays:
            arrays["alive"] = (arrays["births"] > 0) & (arrays["age"] < arrays["lifetime"])
        if self.mass is not None:
            arrays["mass"] = self.mass
        return arrays

    @property
    def particle_mass(self):
        """Each particle's mass: the per-body array, or one number for all."""
        if self.mass is not None:
            return self.mass
        return self.plan.mass_each if self.plan.mass_each is not None else \
            self.scene.particles.mass

    def restore(self, arrays: dict[str, np.ndarray], steps_done: int) -> None:
        """Load a saved state (a snapshot) and the step it was taken at."""
        missing = [s.name for s in self.plan.attributes if s.name not in arrays]
        if missing:
            raise SceneError(f"snapshot lacks {', '.join(missing)}")
        self.steps_done = int(steps_done)
        self.backend.load(arrays, self._uniforms())

    def check_finite(self, arrays: dict[str, np.ndarray] | None = None) -> None:
        """Raise NumericalError naming the step, particle and attribute of the first NaN/Inf."""
        arrays = self.state() if arrays is None else arrays
        for name, a in arrays.items():
            if a.dtype.kind != "f":
                continue
            flat = a.reshape(a.shape[0], -1)
            bad = ~np.isfinite(flat).all(axis=1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                value = flat[i][~np.isfinite(flat[i])][0]
                raise NumericalError(f"non-finite {name} ({value}) at particle {i} by step "
                                     f"{self.steps_done}", step=self.steps_done, index=i,
                                     attribute=name)

    def plan_attribute_names(self) -> set[str]:
        return {s.name for s in self.plan.attributes}

    def describe_plan(self) -> dict:
        return self.plan.describe(self.n)
