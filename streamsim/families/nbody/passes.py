"""N-body self-gravity on the device: the all-pairs gather and its diagnostics.

    NBodyAccelerate   kernels/nbody/nbody_accelerate.cl   position -> scratch "acceleration" (n, 3)
    NBodyPotential    kernels/nbody/nbody_potential.cl    position -> scratch "potential" (n,)
    nbody_diagnostics(state, G, eps, mass)          energies, momenta, centre of mass

Both passes are gathers (every work-item reads every body) that follow the
stream rule: work-item i writes row i of its scratch buffer and nothing else.
Masses are equal (``mass``, no mass buffer) or per body (``per_body_mass=True``:
the state's constant "mass", with ``mass`` as a factor on it). The numpy twins
are streamsim/families/nbody/reference.py.

Local size: the kernels are correct for any local size, but PoCL would pick a
divisor of n (1 for a prime n), so the passes use ``local_size`` (default
LOCAL_SIZE, capped by what the device allows) unless the engine passes one.
On a GPU the kernels are built with scalar lanes (VW = 1) instead of the
512-bit vectors a CPU wants.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from streamsim.core.build import build_pass
from streamsim.core.passes.base import Pass, StepUniforms
from streamsim.errors import SceneError
from streamsim.families.nbody import reference

LOCAL_SIZE = 128        # 64-256 measure alike on PoCL (2-core AVX-512); any size is correct
MOMENT_ROWS = 256       # partial-sum rows of nbody_moments (summed on the host)
NMOMENTS = 12

u32 = np.uint32


def _check_softening(eps: float, precision: str) -> None:
    """eps = 0 (compiled as UNSOFTENED), or large enough that eps^-3 is a finite real."""
    if not math.isfinite(eps) or eps < 0:
        raise SceneError(f"nbody softening must be finite and >= 0, got {eps!r}")
    if eps > 0:
        big = float(np.finfo(np.float32 if precision == "float32" else np.float64).max)
        if eps <= big ** (-1.0 / 3.0):
            raise SceneError(f"nbody softening {eps!r} is too small for {precision} "
                             f"(eps^-3 overflows); use 0 or a larger value")


@dataclass
class _NBodyPass(Pass):
    """The fields both N-body passes share; see the module docstring."""
    G: float = 1.0
    eps: float = 0.0
    mass: float = 1.0
    per_body_mass: bool = False
    compensated: bool = False
    fast_math: bool = False
    local_size: int = LOCAL_SIZE
    tile: int | None = None            # bodies per local-memory tile (default: nbody.h)

    def __post_init__(self):
        if not (math.isfinite(self.G) and math.isfinite(self.mass)):
            raise SceneError(f"nbody G and mass must be finite, got {self.G!r}, {self.mass!r}")
        if not math.isfinite(self.eps) or self.eps < 0:
            raise SceneError(f"nbody softening must be finite and >= 0, got {self.eps!r}")
        if self.per_body_mass:
            self.reads_constant = ("mass",)
        self.defines = {**self.defines, "PER_BODY_MASS": self.per_body_mass,
                        "UNSOFTENED": self.eps == 0, "COMPENSATED": self.compensated,
                        "FAST_MATH": self.fast_math}
        if self.tile is not None:
            self.defines["TILE"] = int(self.tile)

    def build(self, context: cl.Context, precision: str) -> None:
        _check_softening(self.eps, precision)
        if context.devices[0].type & cl.device_type.GPU and "VW" not in self.defines:
            # SIMT hardware vectorizes across work-items: one lane each (VW = 1), as
            # tested on PoCL by tests/test_nbody_accel.py::test_kernel_variants.
            self.defines = {**self.defines, "VW": 1}
        super().build(context, precision)

    def build_reference(self, precision: str) -> None:
        _check_softening(self.eps, precision)
        super().build_reference(precision)

    def _mass_args(self, state) -> tuple[list, list]:
        """(the scalar mass argument, the mass buffer argument if any)."""
        buffers = [state.constants["mass"]] if self.per_body_mass else []
        return [self.real(self.mass)], buffers

    def _reference_mass(self, arrays):
        if self.per_body_mass:
            return self.mass * arrays["mass"].astype(np.float64)
        return self.mass

    def enqueue(self, queue, state, uniforms: StepUniforms, local_size: int | None = None):
        if local_size is None:
            limit = self.kernel.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE,
                                                    queue.device)
            local_size = max(1, min(self.local_size, limit))
        return super().enqueue(queue, state, uniforms, local_size)


@dataclass
class NBodyAccelerate(_NBodyPass):
    """a_i = G sum_j m_j (x_j - x_i) / (|x_j - x_i|^2 + eps^2)^(3/2) into scratch "acceleration".

    Arguments (kernels/nbody/nbody_accelerate.cl): n, G, eps^2, mass, position, [mass_of],
    acceleration. float32 accelerations are within 1-3e-7 (norm-relative) of float64
    for Plummer spheres of N = 1000 to 65536 (tests/test_nbody_accel.py, bench/nbody.py).
    """
    name: str = "nbody_accelerate"
    reads: tuple = ("position",)
    writes_scratch: tuple = ("acceleration",)
    gather: bool = True

    def arguments(self, state, uniforms: StepUniforms) -> list:
        scalar, buffers = self._mass_args(state)
        out = state.scratch_buffer("acceleration", 3 * state.n * np.dtype(self.real).itemsize)
        return ([u32(state.n), self.real(self.G), self.real(self.eps ** 2)] + scalar
                + [state.src("position")] + buffers + [out])

    def reference(self, arrays, scratch, uniforms):
        a = reference.accelerations(arrays["position"], self.G, self.eps,
                                    self._reference_mass(arrays))
        return {"acceleration": a.astype(self.real)}


@dataclass
class NBodyPotential(_NBodyPass):
    """phi_i = -G m_i sum_{j != i} m_j / (|x_j - x_i|^2 + eps^2)^(1/2) into scratch "potential".

    The total potential energy is 0.5 * sum(phi). Arguments
    (kernels/nbody/nbody_potential.cl): n, G, eps^2, mass, position, [mass_of], potential.
    """
    name: str = "nbody_potential"
    reads: tuple = ("position",)
    writes_scratch: tuple = ("potential",)
    gather: bool = True

    def arguments(self, state, uniforms: StepUniforms) -> list:
        scalar, buffers = self._mass_args(state)
        out = state.scratch_buffer("potential", state.n * np.dtype(self.real).itemsize)
        return ([u32(state.n), self.real(self.G), self.real(self.eps ** 2)] + scalar
                + [state.src("position")] + buffers + [out])

    def reference(self, arrays, scratch, uniforms):
        phi = reference.potential(arrays["position"], self.G, self.eps,
                                  self._reference_mass(arrays))
        return {"potential": phi.astype(self.real)}


def _device_has_fp64(device: cl.Device) -> bool:
    return bool(device.double_fp_config)


_potentials: dict[tuple, NBodyPotential] = {}


def nbody_diagnostics(state, G: float, eps: float, mass: float | None = None, *,
                      compensated: bool = False) -> dict:
    """Energies, momenta and centre of mass of ``state``, computed on the device.

    ``mass`` is every body's mass, or None for the per-body constant "mass". The
    per-body potential comes from nbody_potential, then nbody_moments sums m|v|^2,
    phi, m v, m x cross v, m x and m over fixed chunks (in double where the device
    has fp64) and the host adds the MOMENT_ROWS partial rows in float64. Returns
    kinetic_energy, potential_energy, total_energy, momentum_{x,y,z},
    angular_momentum_{x,y,z} (about the origin), centre_of_mass_{x,y,z}.
    """
    ctx, queue, n, precision = state.context, state.queue, state.n, state.precision
    per_body = mass is None
    key = (ctx.int_ptr, precision, float(G), float(eps), per_body, compensated)
    pot = _potentials.get(key)
    if pot is None:
        pot = NBodyPotential(G=G, eps=eps, mass=1.0, per_body_mass=per_body,
                             compensated=compensated)
        pot.build(ctx, precision)
        _potentials[key] = pot
    pot.mass = 1.0 if per_body else float(mass)
    pot.enqueue(queue, state, StepUniforms(0.0, 0.0, 0))

    fp64 = _device_has_fp64(queue.device)
    acc = np.float64 if fp64 else np.float32
    kernel = build_pass(ctx, "nbody_moments", {"PER_BODY_MASS": per_body, "ACC_DOUBLE": fp64},
                        precision)
    chunk = max(1, -(-n // MOMENT_ROWS))
    rows = max(1, -(-n // chunk))
    out = state.scratch_buffer("nbody_moments", rows * NMOMENTS * np.dtype(acc).itemsize)
    real = np.float32 if precision == "float32" else np.float64
    args = [u32(n), u32(chunk), real(1.0 if per_body else mass), state.src("position"),
            state.src("velocity"), state.scratch["potential"]]
    if per_body:
        args.append(state.constants["mass"])
    kernel.set_args(*args, out)
    cl.enqueue_nd_range_kernel(queue, kernel, (rows,), None)
    partial = np.empty((rows, NMOMENTS), dtype=acc)
    cl.enqueue_copy(queue, partial, out)           # blocking
    s = partial.astype(np.float64).sum(axis=0)

    kinetic, potential = 0.5 * s[0], 0.5 * s[1]
    total_mass = s[11]
    com = s[8:11] / total_mass if total_mass != 0 else np.full(3, np.nan)
    row = {"kinetic_energy": kinetic, "potential_energy": potential,
           "total_energy": kinetic + potential}
    for k, axis in enumerate("xyz"):
        row[f"momentum_{axis}"] = s[2 + k]
        row[f"angular_momentum_{axis}"] = s[5 + k]
        row[f"centre_of_mass_{axis}"] = com[k]
    return {key: float(value) for key, value in row.items()}
