"""Cold and warm kernel build times: the fountain's fused pass built in a fresh
process with an empty cache (cold), then again in a second process (warm:
pyopencl's binary cache skips the compile).

    python bench/build_times.py [--repeats 3]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import json, time
import streamsim
from streamsim.build import build_pass
from streamsim.device import get_device
from streamsim.plan import build_plan
dev = get_device()
plan = build_plan(streamsim.load_scene("scenes/fountain.toml"))
p = plan.passes[0]
t = time.perf_counter()
build_pass(dev.context, p.name, p.defines, "float32")
print(json.dumps({"seconds": time.perf_counter() - t}))
"""


def build_once(cache: str) -> float:
    env = dict(os.environ, XDG_CACHE_HOME=cache, POCL_CACHE_DIR=os.path.join(cache, "pocl"))
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env,
                         check=True, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return json.loads(out.stdout.strip().splitlines()[-1])["seconds"]


def measure(repeats: int) -> dict:
    cold, warm = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(build_once(cache))
            warm.append(build_once(cache))
    return {"cold_s_median": statistics.median(cold), "warm_s_median": statistics.median(warm),
            "cold_s": cold, "warm_s": warm}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    r = measure(ap.parse_args().repeats)
    print(f"| build of `advance` (fountain) | median | all |\n|---|---|---|\n"
          f"| cold (empty cache) | {r['cold_s_median']:.3f} s | {', '.join(f'{x:.3f}' for x in r['cold_s'])} |\n"
          f"| warm (second process) | {r['warm_s_median']:.3f} s | {', '.join(f'{x:.3f}' for x in r['warm_s'])} |")
