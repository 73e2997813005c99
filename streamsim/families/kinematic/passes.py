"""Kinematic stream passes for the seed scenes ``morph`` and ``wave``.

Neither integrates anything: each computes the state at the end of the step,
t = time + dt, from the read-only constant ``rest`` (packed (n,3) REAL, the
particle's rest position: on the square [-1, 1]^2 for ``morph``, on the sheet
for ``wave``) and writes ``position`` and ``normal`` (both (n,3), ping-pong)
at dst. The renderer lights the particles by ``normal``. The math is in the
banners of ``kernels/kinematic/morph.cl`` and ``kernels/kinematic/wave.cl``; the numpy references
are ``streamsim.families.kinematic.reference.morph`` / ``.wave``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streamsim.core.passes.base import Pass, StepUniforms
from streamsim.core.state import AttributeSpec

# The attributes a kinematic scene's state needs.
ATTRIBUTES = (AttributeSpec("position", 3), AttributeSpec("normal", 3),
              AttributeSpec("rest", 3, pingpong=False))


@dataclass
class Morph(Pass):
    """Geo-morph square <-> unit sphere with blend = |mod(t, 2) - 1| (t = 0 flat, t = 1 sphere)."""
    name: str = "morph"

    def __post_init__(self):
        self.reads_constant = ("rest",)
        self.writes = ("position", "normal")

    def arguments(self, state, uniforms: StepUniforms) -> list:
        return [np.uint32(state.n), state.constants["rest"],
                self.real(uniforms.time + uniforms.dt),
                state.dst("position"), state.dst("normal")]


@dataclass
class Wave(Pass):
    """A damped circular sine wave from a source point through a sheet, displacing along +z."""
    name: str = "wave"
    amplitude: float = 0.05
    wavelength: float = 0.25
    speed: float = 0.5
    damping: float = 1.0
    source: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        self.reads_constant = ("rest",)
        self.writes = ("position", "normal")

    def arguments(self, state, uniforms: StepUniforms) -> list:
        r = self.real
        return [np.uint32(state.n), state.constants["rest"], r(uniforms.time + uniforms.dt),
                r(self.amplitude), r(self.wavelength), r(self.speed), r(self.damping),
                r(self.source[0]), r(self.source[1]),
                state.dst("position"), state.dst("normal")]
