"""Particle state on the device: structure of arrays, each attribute a ping-pong pair.

A pass reads an attribute at ``src`` and writes it at ``dst``; the engine then
swaps the pair (a tuple swap, never a copy). Read-only per-particle data
(mass, rest coordinates) is a *constant* (one buffer). Buffers that are not
particle state but are written by one pass and read by a later one in the
same step (accelerations, grid tables) are *scratch*.

Vector attributes are packed (N, 3) arrays of REAL; scalars are (N,).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

REAL_DTYPES = {"float32": np.float32, "float64": np.float64}


@dataclass(frozen=True)
class AttributeSpec:
    name: str
    components: int = 1          # 1 (scalar) or 3 (vector)
    kind: str = "real"           # "real" (float32/float64 per precision) or "uint32"
    pingpong: bool = True        # False: a read-only constant, one buffer

    def dtype(self, precision: str):
        return REAL_DTYPES[precision] if self.kind == "real" else np.uint32

    def shape(self, n: int) -> tuple[int, ...]:
        return (n, 3) if self.components == 3 else (n,)

    def nbytes(self, n: int, precision: str) -> int:
        return n * self.components * np.dtype(self.dtype(precision)).itemsize


class PingPong:
    """Two buffers of one attribute: read ``src``, write ``dst``, then ``swap()``."""

    def __init__(self, a: cl.Buffer, b: cl.Buffer):
        self.src, self.dst = a, b

    def swap(self) -> None:
        self.src, self.dst = self.dst, self.src


def grown_buffer(context: cl.Context, cache: dict, name: str, nbytes: int) -> cl.Buffer:
    """cache[name], a device buffer of at least ``nbytes``: made on first use, replaced by
    a larger one when a call asks for more, otherwise reused (no allocation per step)."""
    buf = cache.get(name)
    if buf is None or buf.size < nbytes:
        buf = cl.Buffer(context, cl.mem_flags.READ_WRITE, max(nbytes, 4))
        cache[name] = buf
    return buf


class DeviceState:
    """The buffers of one simulation; only the attributes a scene uses exist."""

    def __init__(self, context: cl.Context, queue: cl.CommandQueue, n: int,
                 specs: list[AttributeSpec], precision: str):
        self.context, self.queue, self.n, self.precision = context, queue, n, precision
        self.specs = {s.name: s for s in specs}
        self.pairs: dict[str, PingPong] = {}
        self.constants: dict[str, cl.Buffer] = {}
        self.scratch: dict[str, cl.Buffer] = {}
        mf = cl.mem_flags
        for s in specs:
            size = max(s.nbytes(n, precision), 1)
            if s.pingpong:
                self.pairs[s.name] = PingPong(cl.Buffer(context, mf.READ_WRITE, size),
                                              cl.Buffer(context, mf.READ_WRITE, size))
            else:
                self.constants[s.name] = cl.Buffer(context, mf.READ_ONLY, size)

    @staticmethod
    def nbytes(n: int, specs: list[AttributeSpec], precision: str) -> tuple[int, int]:
        """(total bytes, largest buffer) that ``specs`` would allocate: checked before allocating."""
        sizes = []
        for s in specs:
            sizes += [s.nbytes(n, precision)] * (2 if s.pingpong else 1)
        return sum(sizes), max(sizes, default=0)

    # --- buffers -----------------------------------------------------------
    def src(self, name: str) -> cl.Buffer:
        return self.pairs[name].src

    def dst(self, name: str) -> cl.Buffer:
        return self.pairs[name].dst

    def buffer(self, name: str) -> cl.Buffer:
        """The current value of an attribute: src of a pair, or the constant."""
        return self.pairs[name].src if name in self.pairs else self.constants[name]

    def swap(self, names) -> None:
        for name in names:
            self.pairs[name].swap()

    def scratch_buffer(self, name: str, nbytes: int) -> cl.Buffer:
        """A named scratch buffer, made once and reused every step."""
        return grown_buffer(self.context, self.scratch, name, nbytes)

    # --- host transfer ---------------------------------------------------------
    def upload(self, name: str, array: np.ndarray) -> None:
        spec = self.specs[name]
        host = np.ascontiguousarray(array, dtype=spec.dtype(self.precision)).reshape(spec.shape(self.n))
        cl.enqueue_copy(self.queue, self.buffer(name), host)

    def download(self, name: str) -> np.ndarray:
        spec = self.specs[name]
        host = np.empty(spec.shape(self.n), dtype=spec.dtype(self.precision))
        cl.enqueue_copy(self.queue, host, self.buffer(name))
        return host

    def download_all(self) -> dict[str, np.ndarray]:
        return {name: self.download(name) for name in self.specs}
