"""Memory bandwidth on the device and in numpy: the STREAM triad.

A per-particle pass moves each attribute once in and once out and does a few
flops per byte, so its speed limit is memory bandwidth. ``streamsim bench
throughput`` reports each pipeline's effective GB/s as a fraction of the
triad a[i] = b[i] + s c[i] (``kernels/bench/triad.cl``) measured on the same device
in the same run (McCalpin, STREAM: Sustainable Memory Bandwidth in High
Performance Computers, https://www.cs.virginia.edu/stream/).

Counting follows STREAM: 3 arrays x bytes per array per triad (two read, one
written; write-allocate traffic uncounted). Timing: the kernel is built and
run ``warmup`` times first (not timed); each repeat enqueues
``launches_per_repeat`` triads back to back, calibrated so that a repeat lasts
at least ``min_seconds``, and stops the clock after ``queue.finish()``; the
wall clock therefore includes launch overhead, as the engine's steps do.

Cache: STREAM's rule is arrays of at least 4x the last-level cache so that the
figure is DRAM bandwidth. Here the question is "how fast could a pass over
this working set go", so the benchmark measures the triad at the pipeline's
own array size; on this machine arrays up to ~10 MiB (3 x 10 MiB working set)
are partly cache-resident and run faster than 64 MiB ones.

``measure_triads`` runs the OpenCL and numpy triads interleaved repeat by
repeat, so that both see the same machine load (the 2-core benchmark machine
is shared: compare medians and ratios measured side by side, not numbers
from separate runs).
"""
from __future__ import annotations

import math
import time

import numpy as np
import pyopencl as cl

from streamsim.core.build import build_pass, default_local_size
from streamsim.errors import StreamsimError

__all__ = [
    "NumpyTriad",
    "OpenCLTriad",
    "measure_numpy_triad",
    "measure_triad",
    "measure_triads",
    "summarize",
]

TRIAD_WIDTHS = (1, 2, 4, 8, 16)
DEFAULT_WIDTH = 8      # W >= 4 all ran at the same GB/s here (within noise); W = 1 was slower
_SCALAR = 3.0
_DTYPES = {"float32": np.float32, "float64": np.float64}


def summarize(gbps: list[float]) -> dict:
    """Median, interquartile range ("spread"), min and max of a list of GB/s samples."""
    g = np.asarray(gbps, dtype=np.float64)
    p25, med, p75 = np.percentile(g, [25, 50, 75])
    return {"gbps_median": float(med), "gbps_spread": float(p75 - p25),
            "gbps_p25": float(p25), "gbps_p75": float(p75),
            "gbps_min": float(g.min()), "gbps_max": float(g.max()),
            "gbps_samples": [float(x) for x in g]}


class Triad:
    """One triad implementation, for callers that interleave it with their own timed
    work (``streamsim bench throughput``): ``calibrate(warmup, min_seconds)`` once, then
    ``repeat()`` returns the GB/s of one timed repeat; ``check()`` verifies the values."""

    bytes_counted: int

    def once(self) -> None:
        raise NotImplementedError

    def sync(self) -> None:
        pass

    def calibrate(self, warmup: int = 3, min_seconds: float = 0.02) -> int:
        for _ in range(max(1, warmup)):
            self.once()
        self.sync()
        t0 = time.perf_counter()
        self.once()
        self.sync()
        t = max(time.perf_counter() - t0, 1e-7)
        self.launches = max(1, math.ceil(min_seconds / t))
        return self.launches

    def repeat(self) -> float:
        """GB/s of one timed repeat."""
        t0 = time.perf_counter()
        for _ in range(self.launches):
            self.once()
        self.sync()
        seconds = (time.perf_counter() - t0) / self.launches
        return self.bytes_counted / seconds / 1e9


class OpenCLTriad(Triad):
    def __init__(self, device, n_bytes_per_array: int, precision: str = "float32",
                 width: int = DEFAULT_WIDTH, local_size: int | None = None):
        if width not in TRIAD_WIDTHS:
            raise StreamsimError(f"triad width must be one of {TRIAD_WIDTHS}, got {width}")
        self.device, self.queue = device, device.queue
        self.dtype = np.dtype(_DTYPES[precision])
        self.width, self.local_size, self.precision = width, local_size, precision
        n = max(width, (int(n_bytes_per_array) // self.dtype.itemsize) // width * width)
        self.elements = n
        self.bytes_per_array = n * self.dtype.itemsize
        self.bytes_counted = 3 * self.bytes_per_array
        if hasattr(device, "check_memory"):
            device.check_memory(self.bytes_counted, self.bytes_per_array)
        t0 = time.perf_counter()
        self.kernel = build_pass(device.context, "triad", {"WIDTH": width}, precision)
        self.build_seconds = time.perf_counter() - t0
        mf = cl.mem_flags
        ctx = device.context
        self.a = cl.Buffer(ctx, mf.READ_WRITE, self.bytes_per_array)
        self.b = cl.Buffer(ctx, mf.READ_ONLY, self.bytes_per_array)
        self.c = cl.Buffer(ctx, mf.READ_ONLY, self.bytes_per_array)
        cl.enqueue_fill_buffer(self.queue, self.b, self.dtype.type(1.0), 0, self.bytes_per_array)
        cl.enqueue_fill_buffer(self.queue, self.c, self.dtype.type(2.0), 0, self.bytes_per_array)
        self.vectors = n // width
        if local_size is None:   # the policy of the passes it is the yardstick for
            local_size = default_local_size(self.queue.device, self.vectors)
        if local_size is None:
            self.global_size, self.local = (self.vectors,), None
        else:
            self.global_size = (-(-self.vectors // local_size) * local_size,)
            self.local = (local_size,)
        self.args = (np.uint32(self.vectors), self.a, self.b, self.c, self.dtype.type(_SCALAR))

    def once(self) -> None:
        self.kernel(self.queue, self.global_size, self.local, *self.args)

    def sync(self) -> None:
        self.queue.finish()

    def check(self) -> None:
        """The first and last elements equal 1 + 3 * 2 (exact in any precision)."""
        k = min(self.elements, 64)
        head = np.empty(k, self.dtype)
        tail = np.empty(k, self.dtype)
        cl.enqueue_copy(self.queue, head, self.a, src_offset=0)
        cl.enqueue_copy(self.queue, tail, self.a,
                        src_offset=self.bytes_per_array - k * self.dtype.itemsize)
        self.queue.finish()
        if not (np.all(head == 7.0) and np.all(tail == 7.0)):
            raise StreamsimError("triad kernel produced wrong values (expected a = 1 + 3 * 2)")


class NumpyTriad(Triad):
    """a = b + s c as a numpy user writes it without temporaries: c * s into a, then
    a + b into a (two passes; STREAM still counts 3 arrays, so numpy's figure is
    the bandwidth it delivers to the algorithm, not the traffic it causes)."""

    def __init__(self, n_bytes_per_array: int, dtype=np.float32):
        self.dtype = np.dtype(dtype)
        n = max(1, int(n_bytes_per_array) // self.dtype.itemsize)
        self.elements = n
        self.bytes_per_array = n * self.dtype.itemsize
        self.bytes_counted = 3 * self.bytes_per_array
        self.a = np.empty(n, self.dtype)
        self.b = np.full(n, 1.0, self.dtype)
        self.c = np.full(n, 2.0, self.dtype)
        self.s = self.dtype.type(_SCALAR)

    def once(self) -> None:
        np.multiply(self.c, self.s, out=self.a)
        np.add(self.a, self.b, out=self.a)

    def check(self) -> None:
        if not np.all(self.a == 7.0):
            raise StreamsimError("numpy triad produced wrong values")


def _result(impl: Triad, samples: list[float], repeats: int, warmup: int, **extra) -> dict:
    out = summarize(samples)
    out.update(bytes_per_array=impl.bytes_per_array, elements=impl.elements,
               bytes_counted=impl.bytes_counted, repeats=repeats, warmup=warmup,
               launches_per_repeat=impl.launches,
               seconds_median=impl.bytes_counted / (out["gbps_median"] * 1e9))
    out.update(extra)
    return out


def _opencl_extra(impl: OpenCLTriad) -> dict:
    info = getattr(impl.device, "info", None)
    return {"backend": "opencl", "precision": impl.precision, "width": impl.width,
            "local_size": impl.local_size, "build_seconds": impl.build_seconds,
            "device": info.describe() if info is not None else str(impl.device)}


def measure_triad(device, n_bytes_per_array: int, repeats: int = 11, *,
                  precision: str = "float32", width: int = DEFAULT_WIDTH,
                  local_size: int | None = None, warmup: int = 3,
                  min_seconds: float = 0.02) -> dict:
    """STREAM triad GB/s on ``device`` (a streamsim Device: ``.context``, ``.queue``).

    Returns ``gbps_median``, ``gbps_spread`` (interquartile range), ``gbps_p25``,
    ``gbps_p75``, ``gbps_min``, ``gbps_max``, ``gbps_samples``, ``seconds_median``
    (per triad), ``bytes_per_array``, ``elements``, ``bytes_counted`` (3 arrays),
    ``repeats``, ``warmup``, ``launches_per_repeat``, ``width``, ``local_size``,
    ``precision``, ``build_seconds`` (0 when the kernel was already built in this
    process) and ``device``.
    """
    if repeats < 1:
        raise StreamsimError("repeats must be >= 1")
    impl = OpenCLTriad(device, n_bytes_per_array, precision, width, local_size)
    impl.calibrate(warmup, min_seconds)
    samples = [impl.repeat() for _ in range(repeats)]
    impl.check()
    return _result(impl, samples, repeats, warmup, **_opencl_extra(impl))


def measure_numpy_triad(n_bytes_per_array: int, repeats: int = 11, *, dtype=np.float32,
                        warmup: int = 3, min_seconds: float = 0.02) -> dict:
    """The same triad in numpy, same keys as ``measure_triad`` (backend "numpy")."""
    if repeats < 1:
        raise StreamsimError("repeats must be >= 1")
    impl = NumpyTriad(n_bytes_per_array, dtype)
    impl.calibrate(warmup, min_seconds)
    samples = [impl.repeat() for _ in range(repeats)]
    impl.check()
    return _result(impl, samples, repeats, warmup, backend="numpy",
                   precision=np.dtype(dtype).name)


def measure_triads(device, n_bytes_per_array: int, repeats: int = 11, *,
                   precision: str = "float32", width: int = DEFAULT_WIDTH,
                   local_size: int | None = None, warmup: int = 3,
                   min_seconds: float = 0.02) -> dict:
    """Both triads, interleaved repeat by repeat: ``{"opencl": ..., "numpy": ...,
    "ratio_median": median over repeats of opencl GB/s / numpy GB/s}``."""
    if repeats < 1:
        raise StreamsimError("repeats must be >= 1")
    ocl = OpenCLTriad(device, n_bytes_per_array, precision, width, local_size)
    npy = NumpyTriad(n_bytes_per_array, _DTYPES[precision])
    ocl.calibrate(warmup, min_seconds)
    npy.calibrate(warmup, min_seconds)
    s_ocl, s_npy = [], []
    for _ in range(repeats):
        s_ocl.append(ocl.repeat())
        s_npy.append(npy.repeat())
    ocl.check()
    npy.check()
    return {"opencl": _result(ocl, s_ocl, repeats, warmup, **_opencl_extra(ocl)),
            "numpy": _result(npy, s_npy, repeats, warmup, backend="numpy", precision=precision),
            "ratio_median": float(np.median(np.asarray(s_ocl) / np.asarray(s_npy)))}
