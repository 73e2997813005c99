"""Benchmark: the N-body gather (kernels/nbody/nbody_accelerate.cl) against blocked numpy.

    python bench/nbody.py [--sizes 4096 16384 65536] [--repeats 5] [--out DIR]

One problem per N: a Plummer sphere (seed 0), equal masses 1/N, G = 1,
eps = 0.01. Each round times, interleaved, OpenCL float32, OpenCL float32
with Kahan summation, OpenCL float64 and the blocked numpy float64 reference
(streamsim/families/nbody/reference.py) once each, so that a noisy neighbour slows all
of them alike. One warm-up call of each (compilation, first touch) is not
timed; every OpenCL time ends with queue.finish(). Reported: medians and
min-max spread of pair interactions per second (N^2 per evaluation, self pairs
included, as they are computed) and GFLOP/s at the usual 20 flops per
interaction, the ratio to numpy, and the norm-relative error of each
accelerations array against OpenCL float64 (itself checked against numpy).

numpy computes all N^2 accelerations too, but with Newton's third law (each
pair's distance and r^-3 serve both bodies, see streamsim/families/nbody/reference.py),
which a gather cannot use; its rate is still counted as N^2 interactions per
evaluation. At large N it is slow (11-18 s at N = 65536 here), so it is timed
only in the rounds that fit in --numpy-seconds (at least one; the table gives
the count), and warmed up on the first 1024 bodies rather than the full set.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pyopencl as cl

from streamsim.core.device import get_device
from streamsim.core.passes.base import StepUniforms
from streamsim.core.state import AttributeSpec, DeviceState
from streamsim.families.nbody import reference as ref
from streamsim.families.nbody.passes import NBodyAccelerate

FLOPS_PER_PAIR = 20
G, EPS = 1.0, 0.01
UNIFORMS = StepUniforms(0.0, 0.0, 0)


class OpenCLCase:
    def __init__(self, device, x, precision, compensated=False, local_size=None):
        self.label = f"OpenCL {precision}" + (" Kahan" if compensated else "")
        self.precision, self.queue = precision, device.queue
        n = len(x)
        self.state = DeviceState(device.context, device.queue, n,
                                 [AttributeSpec("position", 3)], precision)
        self.state.upload("position", x)
        self.p = NBodyAccelerate(G=G, eps=EPS, mass=1.0 / n, compensated=compensated)
        self.p.build(device.context, precision)
        self.local_size = local_size
        self.pairs = n * n

    def run(self) -> float:
        t0 = time.perf_counter()
        self.p.enqueue(self.queue, self.state, UNIFORMS, self.local_size)
        self.queue.finish()
        return time.perf_counter() - t0

    def result(self) -> np.ndarray:
        out = np.empty((self.state.n, 3), dtype=self.p.real)
        cl.enqueue_copy(self.queue, out, self.state.scratch["acceleration"])
        return out.astype(np.float64)


class NumpyCase:
    label = "numpy float64"

    def __init__(self, x, budget_s):
        self.x, self.budget_s = x, budget_s
        self.pairs = len(x) ** 2
        self.out = None
        self.spent, self.runs = 0.0, 0

    def warm_up(self) -> None:
        ref.accelerations(self.x[:1024], G, EPS, 1.0 / len(self.x))

    def wanted(self) -> bool:
        """Time this round? Always the first; later ones while the budget lasts."""
        if self.spent == 0.0:
            return True
        per_run = self.spent / self.runs
        return self.spent + per_run <= self.budget_s

    def run(self) -> float:
        n = len(self.x)
        t0 = time.perf_counter()
        self.out = ref.accelerations(self.x, G, EPS, 1.0 / n)
        t = time.perf_counter() - t0
        self.spent += t
        self.runs += 1
        return t

    def result(self) -> np.ndarray:
        return self.out


def rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def bench_size(device, n, repeats, numpy_seconds, local_size, log):
    x, _ = ref.plummer(n, seed=0)
    x32 = x.astype(np.float32)
    numpy_case = NumpyCase(x32.astype(np.float64), numpy_seconds)
    cases = [OpenCLCase(device, x32, "float32", local_size=local_size),
             OpenCLCase(device, x32, "float32", compensated=True, local_size=local_size),
             OpenCLCase(device, x32.astype(np.float64), "float64", local_size=local_size),
             numpy_case]
    for c in cases[:3]:                              # warm-up: build, first touch
        c.run()
    numpy_case.warm_up()
    times = {c.label: [] for c in cases}
    for r in range(repeats):
        ran = [c for c in cases if c is not numpy_case or numpy_case.wanted()]
        for c in ran:
            times[c.label].append(c.run())
        log(f"  N={n} round {r + 1}/{repeats}: "
            + ", ".join(f"{c.label} {times[c.label][-1] * 1e3:.0f} ms" for c in ran))
    a64 = cases[2].result()
    a_numpy = numpy_case.result()
    rows = []
    numpy_rate = None
    for c in cases:
        ts = times[c.label]
        rates = [c.pairs / t / 1e9 for t in ts]
        med = c.pairs / statistics.median(ts) / 1e9
        if c is numpy_case:
            numpy_rate = med
            err = rel(a_numpy, a64)                  # numpy vs OpenCL float64
        elif c.precision == "float64":
            err = rel(a64, a_numpy)
        else:
            err = rel(c.result(), a64)
        rows.append({"n": n, "impl": c.label, "pairs": c.pairs, "times_s": ts,
                     "runs": len(ts), "median_gpairs": med, "min_gpairs": min(rates),
                     "max_gpairs": max(rates), "gflops": med * FLOPS_PER_PAIR,
                     "rel_err": err})
    for row in rows:
        row["vs_numpy"] = row["median_gpairs"] / numpy_rate
    return rows


def table(rows) -> str:
    head = ("| N | implementation | runs | G interactions/s (median) | min-max | GFLOP/s "
            "| vs numpy | rel. error |\n|---:|---|---:|---:|---:|---:|---:|---|\n")
    lines = []
    for r in rows:
        what = ("vs OpenCL float64" if not r["impl"].startswith(("numpy", "OpenCL float64"))
                else "float64 vs numpy")
        lines.append(f"| {r['n']} | {r['impl']} | {r['runs']} | {r['median_gpairs']:.3f} | "
                     f"{r['min_gpairs']:.2f}-{r['max_gpairs']:.2f} | {r['gflops']:.1f} | "
                     f"{r['vs_numpy']:.1f}x | {r['rel_err']:.1e} ({what}) |")
    return head + "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4096, 16384, 65536])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--numpy-seconds", type=float, default=40.0,
                    help="time numpy in as many rounds as fit in this many seconds per N "
                         "(at least one)")
    ap.add_argument("--local-size", type=int, default=None,
                    help="work-group size (default: the pass's own, streamsim.families.nbody.passes.LOCAL_SIZE)")
    ap.add_argument("--device", default=None, help="OpenCL device spec (default PoCL CPU)")
    ap.add_argument("--out", type=Path, default=None, help="folder for nbody.json")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    def log(msg):
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    device = get_device(args.device)
    info = {"device": device.info.describe(), "opencl": device.cl_device.version,
            "driver": device.cl_device.driver_version, "cpu": platform.processor(),
            "cpu_count": os.cpu_count(), "numpy": np.__version__, "G": G, "eps": EPS,
            "repeats": args.repeats, "flops_per_pair": FLOPS_PER_PAIR}
    log(f"device: {info['device']}")
    rows = []
    for n in args.sizes:
        rows += bench_size(device, n, args.repeats, args.numpy_seconds, args.local_size, log)
    print(f"N-body all-pairs accelerations, {device.info.name}; Plummer sphere, eps = {EPS}, "
          f"{args.repeats} interleaved rounds after one warm-up, medians.\n")
    print(table(rows))
    print("\nnumpy uses Newton's third law (half the pair evaluations) and is counted at N^2 "
          "interactions like the gather; runs < repeats where it was timed in fewer rounds "
          "(--numpy-seconds).")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "nbody.json").write_text(json.dumps({"info": info, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
