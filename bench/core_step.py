"""One 2^20-particle gravity + linear drag + ground-plane step on OpenCL (float32)
and on the numpy reference backend (float32, the same plan's numpy twins), interleaved
in one process, warm-up excluded; medians of the repeats.

    python bench/core_step.py [--n 1048576] [--repeats 7]

(The competent hand-written numpy baseline and the triad are in
`streamsim bench throughput`; this is the engine-against-its-own-reference figure.)
"""
import argparse
import statistics
import time

from streamsim.core.scene import scene_from_dict
from streamsim.core.simulation import Simulation


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=2 ** 20)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    scene = scene_from_dict({
        "description": "gravity + drag + plane", "integrator": "symplectic_euler",
        "particles": {"count": args.n, "layout": "random_box", "min": [-1, 0, -1], "max": [1, 2, 1],
                      "velocity_spread": 1.0},
        "time": {"dt": 1e-3}, "forces": [{"type": "gravity"}, {"type": "linear_drag", "k": 0.1}],
        "boundaries": [{"type": "plane", "restitution": 0.5, "friction": 0.1}]})
    ocl = Simulation(scene)
    ref = Simulation(scene, backend="numpy", precision="float32")
    ocl.step(5)
    ocl.finish()
    ref.step(1)
    t_ocl, t_ref = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        ocl.step(20)
        ocl.finish()
        t_ocl.append((time.perf_counter() - t) / 20)
        t = time.perf_counter()
        ref.step(2)
        t_ref.append((time.perf_counter() - t) / 2)
    bpp = ocl.describe_plan()["bytes_per_particle_step"]
    mo, mr = statistics.median(t_ocl), statistics.median(t_ref)
    print("| backend | particle-steps/s | steps/s | GB/s (plan bytes) |\n|---|---|---|---|")
    print(f"| OpenCL float32 | {args.n / mo / 1e6:.1f} M | {1 / mo:.0f} | {bpp * args.n / mo / 1e9:.1f} |")
    print(f"| numpy reference float32 | {args.n / mr / 1e6:.1f} M | {1 / mr:.1f} | {bpp * args.n / mr / 1e9:.1f} |")
    print(f"ratio (median step time): {mr / mo:.1f}x")


if __name__ == "__main__":
    main()
