"""Building OpenCL passes: one helper, one cache.

``build_pass(ctx, "integrate", {"N_PLANES": 1}, "float32")`` compiles
``kernels/particles/integrate.cl`` with every kernel folder on the include path
(``-I kernels/core -I kernels/particles ...``) and the defines, and returns the
kernel named like the file. Within a process, results are memoized on
(context, pass, defines, precision). Across processes, pyopencl's binary
cache (keyed on source, options, device and every included header) makes a
second process skip the compile.
"""
from __future__ import annotations

import time
from collections.abc import Mapping

import pyopencl as cl

from streamsim.errors import DeviceError, StreamsimError
from streamsim.resources import KERNEL_DIR, KERNEL_FOLDERS, kernel_source

PRECISIONS = {"float32": "float", "float64": "double"}

_memo: dict[tuple, cl.Program] = {}
build_log: list[tuple[str, float]] = []  # (pass name, seconds) for each real build in this process


def format_define(key: str, value) -> str:
    if value is None or value is True:
        return f"-D{key}"
    if isinstance(value, float):
        return f"-D{key}={value!r}"
    if isinstance(value, (list, tuple)):
        # An initializer list of REAL literals (R() from common.h), e.g. {R(0.5),R(1.0)}
        return f"-D{key}={{{','.join(f'R({float(v)!r})' for v in value)}}}"
    return f"-D{key}={value}"


LANE_WIDTHS = (1, 4, 8, 16)


def default_lanes(cl_device: cl.Device, precision: str) -> int:
    """Particles per work-item of the per-particle passes (kernels/core/lanes.h): one vector
    register of AVX-512 (16 floats, 8 doubles) on a CPU device, where explicit vectors
    are how the kernel gets SIMD code; 1 on GPUs, whose SIMD is across work-items."""
    if cl_device.type & cl.device_type.CPU:
        return 16 if precision == "float32" else 8
    return 1


def default_item_blocks(cl_device: cl.Device, lanes: int) -> int:
    """Blocks of ``lanes`` particles each work-item of the multi-step ``advance`` steps
    side by side (kernels/particles/advance.cl: ITEM_BLOCKS): 2 on a CPU device with
    lanes, where a work-item's steps run back to back on one core and one block's chain
    of dependent operations leaves half of the core's issue slots idle (llvm-mca: ~55
    cycles per block-step against ~30 of issue for the fountain); 1 elsewhere (a GPU
    hides that latency with other work-items)."""
    if cl_device.type & cl.device_type.CPU and lanes > 1:
        return 2
    return 1


def default_local_size(cl_device: cl.Device, work_items: int) -> int | None:
    """Work-group size for a streaming kernel when the user sets none: on a CPU device,
    256 work-items (at most, keeping two work-groups per compute unit), None (the
    driver's pick) elsewhere. PoCL's own pick for 2^16 work-items is 4096, and the
    lane-16 fountain step ran at ~0.65x and the triad at ~0.8x of their speed with
    256 (2^20 particles, medians of 9 interleaved repeats on the 2-core machine); an
    SPH step at 2^18 at ~0.88x. Every pass without a user-given size uses it."""
    if not cl_device.type & cl.device_type.CPU:
        return None
    return max(1, min(256, work_items // (2 * cl_device.max_compute_units)))


def lane_defines(lanes: int) -> dict[str, object]:
    """LANES and the shuffle masks of kernels/core/lanes.h for a packed (N, 3) array.

    A block of L particles is 3 L consecutive elements, loaded as vectors a, m, c.
    Component k of particle j is element 3 j + k; LANE_DEINT_*_AB gathers those
    in a|m (elements < 2 L) into the first lanes, LANE_DEINT_*_C appends those in c.
    Storing inverts it: vector q holds elements 16 q ..., each taken from x|y, then z.
    """
    if lanes not in LANE_WIDTHS:
        raise StreamsimError(f"lanes must be one of {LANE_WIDTHS}, got {lanes}")
    if lanes == 1:
        return {"LANES": 1}
    L = lanes
    out: dict[str, object] = {"LANES": L, "LANE_IOTA": ",".join(map(str, range(L)))}
    for k, name in enumerate("XYZ"):
        elements = [3 * j + k for j in range(L)]
        in_am = [e for e in elements if e < 2 * L]
        out[f"LANE_DEINT_{name}_AB"] = ",".join(map(str, in_am + [0] * (L - len(in_am))))
        out[f"LANE_DEINT_{name}_C"] = ",".join(
            map(str, list(range(len(in_am))) + [L + e - 2 * L for e in elements if e >= 2 * L]))
    for q in range(3):
        wanted = [(e % 3, e // 3) for e in range(q * L, q * L + L)]   # (component, particle)
        from_xy = [w for w in wanted if w[0] < 2]
        out[f"LANE_INT_{q}_XY"] = ",".join(
            map(str, [k * L + j for k, j in from_xy] + [0] * (L - len(from_xy))))
        out[f"LANE_INT_{q}_Z"] = ",".join(
            str(from_xy.index(w) if w[0] < 2 else L + w[1]) for w in wanted)
    return out


def build_options(defines: Mapping[str, object] | None, precision: str) -> list[str]:
    if precision not in PRECISIONS:
        raise StreamsimError(f"precision must be float32 or float64, got {precision!r}")
    # Correctly rounded float32 division and sqrt on every device: results then depend
    # only on the operation order, which the numpy reference repeats.
    opts = [f"-I{folder}" for folder in KERNEL_FOLDERS]
    opts += [f"-DREAL={PRECISIONS[precision]}", "-cl-fp32-correctly-rounded-divide-sqrt"]
    if precision == "float64":
        opts.append("-DREAL_IS_DOUBLE")
    for key, value in sorted((defines or {}).items()):
        if value is False:
            continue
        opts.append(format_define(key, value))
    return opts


def build_program(ctx: cl.Context, name: str, defines: Mapping[str, object] | None = None,
                  precision: str = "float32") -> cl.Program:
    options = build_options(defines, precision)
    key = (ctx.int_ptr, name, tuple(options))
    prg = _memo.get(key)
    if prg is None:
        path = kernel_source(name)
        source = path.read_text()
        t0 = time.perf_counter()
        try:
            prg = cl.Program(ctx, source).build(options=options)
        except cl.RuntimeError as exc:  # a kernel bug, not a user error: keep the log
            raise StreamsimError(f"kernels/{path.relative_to(KERNEL_DIR)} failed to build with {options}: {exc}") from exc
        build_log.append((name, time.perf_counter() - t0))
        _memo[key] = prg
    return prg


def build_pass(ctx: cl.Context, name: str, defines: Mapping[str, object] | None = None,
               precision: str = "float32") -> cl.Kernel:
    """The kernel ``name`` from ``kernels/<family>/name.cl`` (kernel named like its file)."""
    import sqlite3
    try:
        return cl.Kernel(build_program(ctx, name, defines, precision), name)
    except sqlite3.DatabaseError as exc:
        # pyopencl keeps its kernel caches in SQLite files (pytools.persistent_dict); a
        # damaged one (a disk error, a killed writer) fails every build the same way
        raise DeviceError(f"pyopencl's kernel cache is damaged ({exc}); delete the "
                          f"pdict-*pyopencl* files in {_pytools_cache_dir()} and run again") \
            from None


def _pytools_cache_dir() -> str:
    try:
        import platformdirs
        return platformdirs.user_cache_dir("pytools", "pytools")
    except ImportError:
        return "~/.cache/pytools"
