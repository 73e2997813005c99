"""The uniform neighbour grid: cell keys, a deterministic sort, reorder, cell ranges.

``NeighbourGrid.update(state)`` runs, on the device and without atomics:

1. ``grid_assign``   cell key of every particle (floor, clamped to the grid),
                     written in particle-id order (a scatter by id);
2. a least-significant-digit radix sort of (key, current index), one
   ``sort_histogram`` / ``sort_scan`` / ``sort_scatter`` triple per digit:
   per-chunk histograms, prefix sums, stable scatter. Stable and started from id
   order, so the result is sorted by (cell key, particle id): the order is a
   function of positions and ids only, bitwise the same for any history,
   work-group size or device;
3. ``grid_ranges``   cell_start[c] = number of particles with key < c (after a
                     fill with n for the cells past the last key);
4. ``reorder``       every ping-pong attribute gathered into sorted order
                     (dst[i] = src[perm[i]], then swap).

Why a radix sort and not a sorting network: a bitonic network over N keys is
log2(N)(log2(N)+1)/2 full passes (210 at 2^20), each touching every key; the
radix sort needs ceil(bits/8) digit passes (2-3 for the grids used here) plus
one scatter, and its chunked counting is exact integer work, so determinism
comes for free. Measured cost: docs/SPH.md.

Particles outside the grid box are clamped into the edge cells (see
kernels/grid/grid.h for why the search stays exact); ``outside(positions)`` counts
them for diagnostics. Gather passes add ``defines()`` to their build defines and
``arguments()`` to their kernel arguments (matching ``GRID_ARGS`` in grid.h).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pyopencl as cl

from streamsim.core.build import default_local_size
from streamsim.core.passes.base import Pass, StepUniforms, global_size, set_kernel_args
from streamsim.core.state import grown_buffer
from streamsim.errors import SceneError

MAX_CELLS = 2**31  # keys are uint32 and cell_start has NCELLS + 1 entries


def max_digit_bits_for(n: int) -> int:
    """Radix digit width for sorting n keys on a CPU: 10 bits while the sort's arrays
    (keys and values in and out, 16 B per key) fit in a 2 MiB L2, n <= 2^17, else 8.
    Measured on the dam break's 17-bit keys at 65,790 particles: 2 passes of 10 bits
    1.18 ms against 3 of 6 bits 1.48 ms; at 262,718 (19 bits) 2 passes of 10 bits were
    slower than 3 of 7 (5.39 against 4.93 ms): the scatter over 1024 buckets then
    misses the cache."""
    return 10 if n <= 2**17 else 8


@dataclass
class _GridPass(Pass):
    """A grid/sort pass: arguments are set by NeighbourGrid, not taken from the state."""
    args: list | None = None
    items: int = 0

    def arguments(self, state, uniforms: StepUniforms) -> list:
        return self.args

    def work_items(self, state) -> int:
        return self.items


def box_dims(lo, hi, cell_size: float, dim: int = 3) -> tuple[list, tuple]:
    """(origin, dims) of the grid whose cells of ``cell_size`` cover [lo, hi] (z ignored
    in 2D)."""
    lo = [float(v) for v in lo] + [0.0] * (3 - len(lo))
    hi = [float(v) for v in hi] + [0.0] * (3 - len(hi))
    dims = [max(1, math.ceil((h - l) / cell_size)) for l, h in zip(lo, hi)]
    if dim == 2:
        dims[2] = 1
    return lo, tuple(dims)


class GridGeometry:
    """A uniform grid of cubic cells over the box ``origin + cell_size * dims``, and the
    radix sort's digits: everything about the grid that needs no device (a plan
    describes the grid's passes from it; diagnostics count particles outside it).

    ``dims`` is (nx, ny, nz); use nz = 1 for 2D (z is then ignored).
    """

    def __init__(self, origin, cell_size: float, dims, precision: str = "float32",
                 max_digit_bits: int = 8):
        dims = tuple(int(d) for d in dims)
        if len(dims) != 3 or min(dims) < 1:
            raise SceneError(f"grid dims must be three integers >= 1, got {dims!r}")
        if not (cell_size > 0 and math.isfinite(cell_size)):
            raise SceneError(f"grid cell size must be > 0, got {cell_size!r}")
        ncells = dims[0] * dims[1] * dims[2]
        if ncells + 1 > MAX_CELLS:
            raise SceneError(f"grid has {ncells} cells, more than {MAX_CELLS - 1}; "
                             "use larger cells")
        self.precision = precision
        self.origin = tuple(float(o) for o in origin) + (0.0,) * (3 - len(tuple(origin)))
        self.cell_size = float(cell_size)
        self.dims, self.ncells = dims, ncells
        self.dim = 2 if dims[2] == 1 else 3
        self.real = np.float32 if precision == "float32" else np.float64
        self.key_bits = max(1, (ncells - 1).bit_length())
        # Digit passes of at most max_digit_bits, split evenly (19 bits, 8 -> 3 passes
        # of 7 bits). Wider digits mean fewer passes but RADIX counters per chunk.
        self.max_digit_bits = max_digit_bits
        self.digit_passes = -(-self.key_bits // max_digit_bits)
        self.digit_bits = -(-self.key_bits // self.digit_passes)
        self.radix = 1 << self.digit_bits

    @classmethod
    def for_box(cls, lo, hi, cell_size: float, dim: int = 3, **kw) -> GridGeometry:
        """The grid whose cells of ``cell_size`` cover the box [lo, hi] (z ignored in 2D)."""
        origin, dims = box_dims(lo, hi, cell_size, dim)
        return cls(origin, cell_size, dims, **kw)

    def defines(self) -> dict:
        return {"GRID_DIM": self.dim}

    def kernels(self, reorder=()) -> list[tuple[str, dict]]:
        """The (kernel, defines) launches of one ``update`` that reorders ``reorder``."""
        rd = {"RADIX": self.radix}
        out = [("grid_assign", self.defines())]
        for _ in range(self.digit_passes):
            out += [("sort_histogram", rd), ("sort_scan", rd), ("sort_scatter", rd)]
        out.append(("grid_ranges", self.defines()))
        out += [("reorder", {"ATTRIBUTE": name}) for name in reorder]
        return out

    # --- host-side mirror (tests, diagnostics, reference) -------------------------
    def cells_of(self, positions: np.ndarray) -> np.ndarray:
        """(n, 3) int cell coordinates, floor then clamp, as the kernel computes them
        (in the grid's precision, so edge cases round the same way)."""
        p = np.asarray(positions, dtype=self.real).reshape(-1, 3)
        o = np.array(self.origin, dtype=self.real)
        inv = self.real(1.0 / self.cell_size)
        with np.errstate(invalid="ignore", over="ignore"):
            c = np.floor((p - o) * inv)
        c = np.nan_to_num(c, nan=0.0)
        c = np.clip(c, 0, np.array(self.dims) - 1).astype(np.int64)
        if self.dim == 2:
            c[:, 2] = 0
        return c

    def keys_of(self, positions: np.ndarray) -> np.ndarray:
        c = self.cells_of(positions)
        nx, ny, _ = self.dims
        return (c[:, 0] + nx * (c[:, 1] + ny * c[:, 2])).astype(np.uint32)

    def outside(self, positions: np.ndarray) -> int:
        """How many positions lie outside the grid box (they are clamped to edge cells)."""
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        lo = np.array(self.origin)
        hi = lo + self.cell_size * np.array(self.dims)
        axes = slice(0, self.dim)
        with np.errstate(invalid="ignore"):
            inside = np.all((p[:, axes] >= lo[axes]) & (p[:, axes] < hi[axes]), axis=1)
        return int(np.count_nonzero(~inside))


class NeighbourGrid(GridGeometry):
    """The grid on a device. It owns its scratch buffers; after ``update(state)`` these
    are valid until the next update: ``cell_start`` (ncells + 1 uint32), ``sorted_keys``
    and ``permutation`` (n uint32; sorted slot s holds the particle that was at index
    ``permutation[s]`` before the reorder).
    """

    def __init__(self, context: cl.Context, queue: cl.CommandQueue, origin, cell_size: float,
                 dims, precision: str = "float32", local_size: int | None = None,
                 chunk: int | None = None, max_digit_bits: int = 8):
        super().__init__(origin, cell_size, dims, precision, max_digit_bits)
        self.context, self.queue = context, queue
        self.local_size = local_size
        self.chunk = chunk
        self._built: dict[tuple, _GridPass] = {}
        self._buffers: dict[str, cl.Buffer] = {}
        self.n = None
        self.cell_start = self.sorted_keys = self.permutation = None

    @classmethod
    def for_box(cls, context, queue, lo, hi, cell_size: float, dim: int = 3, **kw) -> NeighbourGrid:
        """The grid whose cells of ``cell_size`` cover the box [lo, hi] (z ignored in 2D)."""
        origin, dims = box_dims(lo, hi, cell_size, dim)
        return cls(context, queue, origin, cell_size, dims, **kw)

    @classmethod
    def on_device(cls, context, queue, geometry: GridGeometry, **kw) -> NeighbourGrid:
        return cls(context, queue, geometry.origin, geometry.cell_size, geometry.dims,
                   precision=geometry.precision, max_digit_bits=geometry.max_digit_bits, **kw)

    # --- what gather passes need ------------------------------------------------
    def arguments(self) -> list:
        """Kernel arguments matching GRID_ARGS in kernels/grid/grid.h (valid after update)."""
        r = self.real
        i = np.int32
        return [r(self.origin[0]), r(self.origin[1]), r(self.origin[2]),
                r(1.0 / self.cell_size), i(self.dims[0]), i(self.dims[1]), i(self.dims[2]),
                self.cell_start]

    # --- the passes --------------------------------------------------------------
    def _pass(self, name: str, defines: dict, **fields) -> _GridPass:
        key = (name, tuple(sorted(defines.items())))
        p = self._built.get(key)
        if p is None:
            p = _GridPass(name=name, defines=dict(defines), **fields)
            p.build(self.context, self.precision)
            self._built[key] = p
        return p

    def _buffer(self, name: str, nbytes: int) -> cl.Buffer:
        return grown_buffer(self.context, self._buffers, name, nbytes)

    def _chunking(self, n: int) -> tuple[int, int]:
        """(chunk, nchunks) of the radix passes: independent of the work-group size."""
        chunk = self.chunk or max(256, 2 * self.radix, -(-n // 512))
        return chunk, max(1, -(-n // chunk))

    def _run(self, p: _GridPass, args: list, items: int):
        p.args, p.items = args, items
        ls = self.local_size if self.local_size is not None else default_local_size(
            self.queue.device, items)
        set_kernel_args(p.kernel, args)
        return cl.enqueue_nd_range_kernel(self.queue, p.kernel, global_size(items, ls),
                                          None if ls is None else (ls,))

    def update(self, state, attributes=None) -> None:
        """Sort ``state`` by cell and build the cell table.

        ``attributes``: the ping-pong attributes to reorder (default: all of them);
        ``position`` is required, and ``id`` (uint32, a permutation of 0..n-1), when
        present, breaks ties. Attributes not reordered are left in the old order:
        only do that for ones rewritten before they are read again.
        """
        n = state.n
        if n >= 2**32 - 1:
            raise SceneError(f"too many particles for the grid: {n}")
        has_id = "id" in state.pairs
        names = list(state.pairs) if attributes is None else list(attributes)
        u32 = np.uint32
        keys = [self._buffer("keys0", 4 * n), self._buffer("keys1", 4 * n)]
        vals = [self._buffer("vals0", 4 * n), self._buffer("vals1", 4 * n)]
        chunk, nchunks = self._chunking(n)
        counts = self._buffer("counts", 4 * self.radix * nchunks)
        offsets = self._buffer("offsets", 4 * self.radix * nchunks)
        totals = self._buffer("totals", 4 * self.radix)
        cell_start = self._buffer("cell_start", 4 * (self.ncells + 1))
        self.cell_start = cell_start

        gd = self.defines()
        assign = self._pass("grid_assign", {**gd, "HAS_ID": has_id})
        args = [u32(n)] + self.arguments() + [state.src("position")]
        if has_id:
            args.append(state.src("id"))
        self._run(assign, args + [keys[0], vals[0]], n)

        rd = {"RADIX": self.radix}
        hist = self._pass("sort_histogram", rd)
        scan = self._pass("sort_scan", rd)
        scatter = self._pass("sort_scatter", rd)
        cur = 0
        for d in range(self.digit_passes):
            shift = u32(d * self.digit_bits)
            self._run(hist, [u32(n), u32(chunk), u32(nchunks), shift, keys[cur], counts], nchunks)
            self._run(scan, [u32(nchunks), counts, offsets, totals], self.radix)
            self._run(scatter, [u32(n), u32(chunk), u32(nchunks), shift, keys[cur], vals[cur],
                                offsets, totals, keys[1 - cur], vals[1 - cur]], nchunks)
            cur = 1 - cur
        self.sorted_keys, self.permutation = keys[cur], vals[cur]

        ranges = self._pass("grid_ranges", gd)
        cl.enqueue_fill_buffer(self.queue, cell_start, u32(n), 0, 4 * (self.ncells + 1))
        if n:
            self._run(ranges, [u32(n), self.sorted_keys, cell_start], n)

        for name in names:
            spec = state.specs[name]
            word = "ulong" if (spec.kind == "real" and state.precision == "float64") else "uint"
            re = self._pass("reorder", {"WORD": word, "COMPONENTS": spec.components})
            pair = state.pairs[name]
            self._run(re, [u32(n), self.permutation, pair.src, pair.dst], n)
            pair.swap()
        self.n = n

    def neighbours(self, state, radius: float, max_neighbours: int = 64) -> list[np.ndarray]:
        """Per particle (current, sorted order): the indices j != i within ``radius``
        (< radius, compared in the state's precision), from the last ``update``.
        For tests and diagnostics; raises if a list overflows ``max_neighbours``."""
        if not 0 < radius <= self.cell_size:
            raise SceneError(f"neighbour radius must be in (0, cell size {self.cell_size}], "
                             f"got {radius!r}")
        n = state.n
        p = self._pass("grid_neighbours", {**self.defines(), "MAX_NEIGHBOURS": max_neighbours})
        count = self._buffer("nb_count", 4 * n)
        lists = self._buffer("nb_list", 4 * n * max_neighbours)
        r2 = self.real(self.real(radius) * self.real(radius))
        if n:
            self._run(p, [np.uint32(n)] + self.arguments() + [r2, state.src("position"),
                                                               count, lists], n)
        c = np.empty(n, np.uint32)
        flat = np.empty(n * max_neighbours, np.uint32)
        if n:
            cl.enqueue_copy(self.queue, c, count)
            cl.enqueue_copy(self.queue, flat, lists)
        if n and c.max() > max_neighbours:
            raise SceneError(f"a particle has {int(c.max())} neighbours, more than "
                             f"max_neighbours={max_neighbours}")
        flat = flat.reshape(n, max_neighbours)
        return [flat[i, : c[i]].copy() for i in range(n)]

    def download(self) -> dict[str, np.ndarray]:
        """The grid tables of the last update, as numpy arrays (tests, debugging)."""
        n = self.n
        out = {"sorted_keys": np.empty(n, np.uint32), "permutation": np.empty(n, np.uint32),
               "cell_start": np.empty(self.ncells + 1, np.uint32)}
        if n:
            cl.enqueue_copy(self.queue, out["sorted_keys"], self.sorted_keys)
            cl.enqueue_copy(self.queue, out["permutation"], self.permutation)
        cl.enqueue_copy(self.queue, out["cell_start"], self.cell_start)
        self.queue.finish()
        return out

    def passes(self) -> list[dict]:
        """The passes built so far (name, defines), for the plan/diagnostics."""
        return [p.describe() for p in self._built.values()]


@dataclass
class GridSort(Pass):
    """The plan entry of ``NeighbourGrid.update``: cell keys, the radix sort, the cell
    ranges and, for the attributes in ``reorder``, the gather into sorted order (which
    swaps those pairs itself). ``holder.grid`` is the device grid, made when the backend
    builds the plan's resources. The sort's scatter passes are the one documented
    exception to the stream rule (a scatter by sorted slot); tests/test_grid.py checks
    them exactly instead."""
    name: str = "grid_sort"
    reads: tuple = ("position", "id")
    geometry: GridGeometry | None = None
    reorder: tuple = ()
    holder: object = field(default=None, repr=False)

    def build(self, context, precision) -> None:
        self.precision = precision          # the grid compiles its kernels on first use

    def enqueue(self, queue, state, uniforms: StepUniforms, local_size: int | None = None):
        self.holder.grid.update(state, self.reorder)

    def bytes_per_particle(self, state) -> int:
        # keys and values (4 + 4 bytes, in and out) per digit pass, the position read,
        # and each reordered attribute read and written
        total = state.specs["position"].nbytes(1, state.precision) + 16 * self.geometry.digit_passes
        for name in self.reorder:
            total += 2 * state.specs[name].nbytes(1, state.precision)
        return total

    def describe_all(self) -> list[dict]:
        out = []
        for kernel, defines in self.geometry.kernels(self.reorder):
            d = {"pass": kernel, "group": self.name, "defines": dict(defines), "reads": [],
                 "writes": [], "reads_constant": [], "reads_scratch": [], "writes_scratch": [],
                 "gather": False, "bytes_per_particle": None}
            if kernel == "grid_assign":
                d["reads"] = list(self.reads)
                d["writes_scratch"] = ["keys", "values"]
            elif kernel == "grid_ranges":
                d["reads_scratch"], d["writes_scratch"] = ["keys"], ["cell_start"]
            elif kernel == "reorder":
                name = defines["ATTRIBUTE"]
                d["reads"], d["writes"], d["reads_scratch"] = [name], [name], ["permutation"]
            else:
                d["reads_scratch"], d["writes_scratch"] = ["keys", "values"], ["keys", "values"]
            if self.when is not None:
                d["when"] = str(self.when)
            out.append(d)
        return out
