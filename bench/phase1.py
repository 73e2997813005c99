"""Phase-1 benchmark: the numpy fountain baseline and the STREAM triads, side by side.

    /tmp/venv/bin/python bench/phase1.py [--n 1048576] [--repeats 15] [--json out.json]

Per repeat, interleaved: a few steps of each numpy fountain scenario (each repeat
restarts from the same snapshot, so the regime does not drift), one repeat of the
OpenCL triad and one of the numpy triad, at the size of one (N, 3) float32 array.
Prints a Markdown table of medians and interquartile ranges; ratios are medians
of per-repeat ratios. Until ``streamsim bench throughput`` exists, this is how the
numpy side of that comparison is measured.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from streamsim.bench.bandwidth import NumpyTriad, OpenCLTriad, summarize
from streamsim.bench.fountain_numpy import FountainEmitter, NumpyFountain
from streamsim.core.device import get_device

COMMON = {"k_linear": 0.1, "restitution": 0.5, "friction": 0.1, "dt": 1e-3}
YARDSTICK = "yardstick: whole-array loop, falling"


class WholeArrayLoop:
    """The yardstick the issue quotes (~250 steps/s at 2^20 on this machine when it is
    quiet): a careful in-place numpy loop of gravity + linear drag + ground bounce on
    whole arrays, without chunking; the bounce handles y = 0 only and skips the
    approaching test. Same scene and snapshot as the "falling" scenario."""

    emitter = None

    def __init__(self, like: NumpyFountain):
        self.position, self.velocity = like.position.copy(), like.velocity.copy()
        h, k = like.dt, like.k_linear
        self.c = np.float32(np.exp(-k * h))
        self.gdt = np.float32(-9.81 * h * np.exp(-k * h / 2))
        self.h, self.e = np.float32(h), np.float32(like.restitution)
        self.keep = np.float32(1 - like.friction)
        self.tmp = np.empty_like(self.velocity)
        self.below = np.empty(len(self.position), bool)
        self.bytes_per_step = like.bytes_per_step

    def step(self, steps: int = 1) -> None:
        x, v = self.position, self.velocity
        for _ in range(steps):
            np.multiply(v, self.c, out=v)
            np.add(v[:, 1], self.gdt, out=v[:, 1])
            np.multiply(v, self.h, out=self.tmp)
            np.add(x, self.tmp, out=x)
            np.less(x[:, 1], 0, out=self.below)
            idx = np.flatnonzero(self.below)
            if idx.size:
                x[idx, 1] = 0
                v[idx, 1] *= -self.e
                v[idx, 0] *= self.keep
                v[idx, 2] *= self.keep


def scenarios(n: int) -> dict:
    """name -> (fountain, snapshot): the state each timed repeat starts from."""
    out = {}
    falling = NumpyFountain(n, **COMMON)         # box above the ground, first contacts
    out["gravity+drag+ground, falling"] = falling
    out[YARDSTICK] = WholeArrayLoop(falling)
    resting = NumpyFountain(n, **COMMON)
    resting.step(300)                            # ~2% of the particles touch every step
    out["gravity+drag+ground, ~2% resting"] = resting
    fountain = NumpyFountain(n, emitter=FountainEmitter(), **COMMON)
    fountain.step(50)
    out["fountain (emitter+gravity+drag+ground)"] = fountain
    snap = {}
    for name, sim in out.items():
        snap[name] = [a.copy() for a in _state(sim)]
    return {name: (sim, snap[name]) for name, sim in out.items()}


def _state(sim):
    arrays = [sim.position, sim.velocity]
    if sim.emitter is not None:
        arrays += [sim.age, sim.lifetime]
    return arrays


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1 << 20)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--steps", type=int, default=5, help="fountain steps per timed repeat")
    ap.add_argument("--json", default="")
    args = ap.parse_args()

    device = get_device()
    sims = scenarios(args.n)
    nbytes = 12 * args.n                         # one (N, 3) float32 attribute
    ocl, npy = OpenCLTriad(device, nbytes), NumpyTriad(nbytes)
    ocl.calibrate()
    npy.calibrate()
    rates = {name: [] for name in sims}
    tri_ocl, tri_npy = [], []
    for name, (sim, snap) in sims.items():       # warm-up, not timed
        sim.step(2)
    for _ in range(args.repeats):
        for name, (sim, snap) in sims.items():
            for dst, src in zip(_state(sim), snap):
                dst[...] = src
            t0 = time.perf_counter()
            sim.step(args.steps)
            rates[name].append(args.steps / (time.perf_counter() - t0))
        tri_ocl.append(ocl.repeat())
        tri_npy.append(npy.repeat())
    ocl.check()
    npy.check()

    print(f"N = {args.n}, {args.repeats} repeats x {args.steps} steps, "
          f"triad arrays {nbytes / 2**20:.1f} MiB; {device.info.describe()}\n")
    print("| measurement | median | IQR | GB/s (model) | x numpy triad | x yardstick |")
    print("|---|---|---|---|---|---|")
    report = {"n": args.n, "repeats": args.repeats, "steps": args.steps, "fountain": {}}
    tri_npy_a = np.asarray(tri_npy)
    yard = np.asarray(rates[YARDSTICK])
    for name, (sim, _) in sims.items():
        r = np.asarray(rates[name])
        p25, med, p75 = np.percentile(r, [25, 50, 75])
        gbps = r * sim.bytes_per_step() / 1e9
        frac = np.median(gbps / tri_npy_a)
        print(f"| numpy {name} | {med:.0f} steps/s | {p25:.0f}-{p75:.0f} | "
              f"{np.median(gbps):.1f} | {frac:.2f} | {np.median(r / yard):.2f} |")
        report["fountain"][name] = {"steps_per_s": summarize(list(r)),
                                    "bytes_per_step": sim.bytes_per_step(),
                                    "gbps_median": float(np.median(gbps)),
                                    "ratio_to_yardstick": float(np.median(r / yard))}
    for label, s in (("OpenCL triad", tri_ocl), ("numpy triad", tri_npy)):
        sm = summarize(s)
        print(f"| {label} | {sm['gbps_median']:.1f} GB/s | {sm['gbps_p25']:.1f}-"
              f"{sm['gbps_p75']:.1f} | | {np.median(np.asarray(s) / tri_npy_a):.2f} | |")
    report["triad_opencl"] = summarize(tri_ocl)
    report["triad_numpy"] = summarize(tri_npy)
    report["triad_ratio_median"] = float(np.median(np.asarray(tri_ocl) / tri_npy_a))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
