"""Building OpenCL passes: one helper, one cache.

``build_pass(ctx, "integrate", {"N_PLANES": 1}, "float32")`` compiles
``kernels/integrate.cl`` with ``-I kernels/`` and the defines, and returns the
kernel named like the file. Within a process, results are memoized on
(context, pass, defines, precision). Across processes, pyopencl's binary
cache (keyed on source, options, device and every included header) makes a
second process skip the compile.
"""
from __future__ import annotations

import time
from collections.abc import Mapping

import pyopencl as cl

from .errors import StreamsimError
from .paths import KERNEL_DIR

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


def build_options(defines: Mapping[str, object] | None, precision: str) -> list[str]:
    if precision not in PRECISIONS:
        raise StreamsimError(f"precision must be float32 or float64, got {precision!r}")
    # Correctly rounded float32 division and sqrt on every device: results then depend
    # only on the operation order, which the numpy reference repeats.
    opts = [f"-I{KERNEL_DIR}", f"-DREAL={PRECISIONS[precision]}",
            "-cl-fp32-correctly-rounded-divide-sqrt"]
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
        path = KERNEL_DIR / f"{name}.cl"
        source = path.read_text()
        t0 = time.perf_counter()
        try:
            prg = cl.Program(ctx, source).build(options=options)
        except cl.RuntimeError as exc:  # a kernel bug, not a user error: keep the log
            raise StreamsimError(f"kernels/{name}.cl failed to build with {options}: {exc}") from exc
        build_log.append((name, time.perf_counter() - t0))
        _memo[key] = prg
    return prg


def build_pass(ctx: cl.Context, name: str, defines: Mapping[str, object] | None = None,
               precision: str = "float32") -> cl.Kernel:
    """The kernel ``name`` from ``kernels/name.cl`` (kernel named like its file)."""
    return cl.Kernel(build_program(ctx, name, defines, precision), name)
