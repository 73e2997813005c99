"""Cold and warm kernel build times of a scene's plan.

Cold: a fresh process with empty pyopencl and PoCL caches (``XDG_CACHE_HOME``
and ``POCL_CACHE_DIR`` pointed at a new temporary folder) builds every pass of
the plan; warm: a second fresh process with the same caches, where pyopencl's
binary cache (keyed on source, options, device and every included header)
skips the compile. Only the builds are timed, inside the child, not the
process start or the imports. ``bench/build_times.py`` is the command-line
wrapper; ``streamsim bench throughput`` reports these for its fountain scene.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile

from streamsim.resources import SCENE_DIR

CHILD = r"""
import json, sys, time
from streamsim.core.build import build_log
from streamsim.core.device import get_device
from streamsim.core.plan import build_plan
from streamsim.core.scene import load_scene, scene_from_dict
spec = json.loads(sys.argv[1])
scene = scene_from_dict(spec["scene"]) if spec.get("scene") else load_scene(spec["path"])
dev = get_device(spec.get("device"))
plan = build_plan(scene, spec["precision"])
t = time.perf_counter()
for p in plan.prologue + plan.passes:
    p.build(dev.context, spec["precision"])
print(json.dumps({"seconds": time.perf_counter() - t, "builds": build_log}))
"""


def build_once(spec: dict, cache: str) -> dict:
    env = dict(os.environ, XDG_CACHE_HOME=cache, POCL_CACHE_DIR=os.path.join(cache, "pocl"))
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(spec)], capture_output=True,
                         text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(repeats: int = 3, scene: dict | None = None, path=None, precision: str = "float32",
            device: str | None = None) -> dict:
    """Cold and warm build times (seconds) of every pass of a scene's plan: ``scene`` (a
    scene dict) or ``path`` (default scenes/fountain.toml); ``repeats`` cold/warm pairs."""
    spec = {"scene": scene, "path": str(path or SCENE_DIR / "fountain.toml"),
            "precision": precision, "device": device}
    cold, warm, passes = [], [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="streamsim-build-") as cache:
            first = build_once(spec, cache)
            cold.append(first["seconds"])
            warm.append(build_once(spec, cache)["seconds"])
            passes = [name for name, _ in first["builds"]]
    return {"cold_s_median": statistics.median(cold), "warm_s_median": statistics.median(warm),
            "cold_s": cold, "warm_s": warm, "passes": passes, "precision": precision}


def table(r: dict, label: str = "build of the plan") -> str:
    return (f"| {label} ({', '.join(r['passes'])}) | median | all |\n|---|---|---|\n"
            f"| cold (empty cache) | {r['cold_s_median']:.3f} s | "
            f"{', '.join(f'{x:.3f}' for x in r['cold_s'])} |\n"
            f"| warm (second process) | {r['warm_s_median']:.3f} s | "
            f"{', '.join(f'{x:.3f}' for x in r['warm_s'])} |")


def main(argv=None) -> None:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scene", default=None, help="scene file (default scenes/fountain.toml)")
    ap.add_argument("--precision", default="float32", choices=("float32", "float64"))
    args = ap.parse_args(argv)
    print(table(measure(args.repeats, path=args.scene, precision=args.precision)))


if __name__ == "__main__":
    main()
