"""What limits a compute-bound per-particle kernel: its hot loop in PoCL's binary.

``analyse_fused_step(scene)`` builds and launches the scene's ``advance`` pass
(several steps per launch) in a fresh process whose PoCL cache is a new
temporary folder, so the one shared object PoCL compiles for the launch is the
only one there; disassembles its work-group function (``objdump -d``); and
takes as the hot loop the loop (a backward jump and its target) with no call in
it that has the most vector instructions: the inner step loop of
kernels/particles/advance.cl, whose common path (no rebirth due) is straight
code. It reports the loop's instructions per particle-step (the loop advances
LANES x ITEM_BLOCKS particles one step) and, where ``llvm-mca`` is installed,
LLVM's model of the loop on this CPU: cycles per iteration in a steady state,
the throughput bound of the busiest resources, and which resources those are.
``streamsim bench throughput`` sets the modelled cycles per particle-step
against the measured rate (the clock the measurement implies: near the core's
clock, the kernel runs as fast as its instructions issue).

The heuristic reads x86-64 objdump output. Anything else (no objdump, another
ISA, a GPU device, no loop found) gives ``{"available": False, "why": ...}``,
never an exception: the benchmark reports it and goes on.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, sys
from streamsim.core.scene import scene_from_dict
from streamsim.core.simulation import Simulation
spec = json.loads(sys.argv[1])
sim = Simulation(scene_from_dict(spec["scene"]), precision=spec["precision"],
                 device=spec.get("device"))
sim.step(2 * sim.steps_per_launch)
sim.finish()
p = sim.plan.passes[0]
print(json.dumps({"pass": p.name, "lanes": p.lanes, "item_blocks": p.item_blocks,
                  "steps_per_launch": sim.steps_per_launch,
                  "device_type": int(sim.device.cl_device.type)}))
"""

_LINE = re.compile(r"^\s*([0-9a-f]+):\s+(\S.*?)\s*$")
_TARGET = re.compile(r"^j\w*\s+([0-9a-f]+)\b")
_VECTOR = re.compile(r"%[yz]mm\d+")     # full-width vectors (xmm: mostly scalar SSE)


def _functions(disassembly: str) -> dict[str, list[tuple[int, str]]]:
    """{function name: [(address, instruction text)]} from ``objdump -d`` output."""
    out, name = {}, None
    for line in disassembly.splitlines():
        head = re.match(r"^[0-9a-f]+ <(.+)>:$", line)
        if head:
            name = head.group(1)
            out[name] = []
            continue
        m = _LINE.match(line)
        if name and m:
            out[name].append((int(m.group(1), 16), m.group(2)))
    return out


def hot_loop(instructions: list[tuple[int, str]]) -> list[str]:
    """The call-free loop with the most vector instructions, or the innermost loop inside
    it that has at least 80% of them (a loop's header around the step loop); empty if
    there is none."""
    loops = []
    for address, text in instructions:
        m = _TARGET.match(text)
        if not m or int(m.group(1), 16) >= address:
            continue
        start = int(m.group(1), 16)
        body = [t for a, t in instructions if start <= a <= address]
        if not any(t.startswith("call") for t in body):
            loops.append((start, address, sum(1 for t in body if _VECTOR.search(t)), body))
    if not loops or max(v for _, _, v, _ in loops) == 0:
        return []
    start, end, vectors, body = max(loops, key=lambda loop: loop[2])
    inner = [loop for loop in loops if start <= loop[0] and loop[1] <= end
             and loop[2] >= 0.8 * vectors]
    body = min(inner, key=lambda loop: loop[1] - loop[0])[3]
    return [t for t in body if not t.startswith(("nop", "data16", "cs nop"))]


def _mca(body: list[str]) -> dict | None:
    """llvm-mca's steady-state model of the loop body (None without llvm-mca)."""
    tool = shutil.which("llvm-mca")
    if tool is None:
        return None
    # branches become comments: llvm-mca models the straight-line body, repeated
    text = "\n".join("# " + t if re.match(r"^j\w*\s", t) else re.sub(r"#.*$", "", t)
                     for t in body) + "\n"
    iterations = 400
    done = subprocess.run([tool, f"-iterations={iterations}", "-bottleneck-analysis"],
                          input=text, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1:]}
    out = done.stdout
    cycles = re.search(r"Total Cycles:\s+(\d+)", out)
    bound = re.search(r"Block RThroughput:\s+([\d.]+)", out)
    pressure = re.findall(r"^\s+-\s+(\S+)\s+\[\s*([\d.]+)%\s*\]", out, re.MULTILINE)
    return {"cycles_per_iteration": int(cycles.group(1)) / iterations if cycles else None,
            "throughput_bound_cycles": float(bound.group(1)) if bound else None,
            "busiest": [name for name, share in sorted(pressure, key=lambda p: -float(p[1]))
                        if float(share) >= 50.0][:3]}


def analyse_fused_step(scene: dict, precision: str = "float32", device: str | None = None,
                       steps_per_launch: int | None = None) -> dict:
    """The hot loop of ``scene``'s fused advance pass (a scene dict; ``steps_per_launch``
    overrides its fuse_steps): instructions and modelled cycles per particle-step."""
    objdump = shutil.which("objdump")
    if objdump is None:
        return {"available": False, "why": "objdump is not installed"}
    scene = dict(scene, particles=dict(scene["particles"], count=4096))
    if steps_per_launch is not None:
        scene["fuse_steps"] = steps_per_launch
    with tempfile.TemporaryDirectory(prefix="streamsim-asm-") as cache:
        env = dict(os.environ, POCL_CACHE_DIR=cache)
        spec = {"scene": scene, "precision": precision, "device": device}
        child = subprocess.run([sys.executable, "-c", CHILD, json.dumps(spec)],
                               capture_output=True, text=True, env=env, check=False)
        if child.returncode != 0:
            return {"available": False, "why": f"the child run failed: {child.stderr[-300:]}"}
        info = json.loads(child.stdout.strip().splitlines()[-1])
        if info["steps_per_launch"] < 2:
            return {"available": False, "why": "the plan runs one step per launch", **info}
        objects = sorted(Path(cache).rglob(f"{info['pass']}.so"))
        if len(objects) != 1:
            return {"available": False, "why": f"{len(objects)} compiled objects in PoCL's "
                    "cache, expected 1 (not PoCL on a CPU?)", **info}
        dis = subprocess.run([objdump, "-d", "--no-show-raw-insn", str(objects[0])],
                             capture_output=True, text=True, check=False).stdout
    functions = _functions(dis)
    name = next((f for f in (f"_pocl_kernel_{info['pass']}_workgroup_fast",
                             f"_pocl_kernel_{info['pass']}_workgroup") if f in functions), None)
    body = hot_loop(functions[name]) if name else []
    if not body:
        return {"available": False, "why": "no call-free vector loop found", **info}
    particles = info["lanes"] * info["item_blocks"]
    vectors = sum(1 for t in body if _VECTOR.search(t))
    result = {"available": True, **info, "function": name, "particles_per_iteration": particles,
              "instructions_per_iteration": len(body), "vector_instructions": vectors,
              "instructions_per_particle_step": len(body) / particles,
              "vector_instructions_per_particle_step": vectors / particles}
    mca = _mca(body)
    if mca is not None and mca.get("cycles_per_iteration"):
        result["llvm_mca"] = dict(mca, cycles_per_particle_step=mca["cycles_per_iteration"]
                                  / particles,
                                  bound_cycles_per_particle_step=(
                                      mca["throughput_bound_cycles"] / particles
                                      if mca["throughput_bound_cycles"] else None))
    elif mca is not None:
        result["llvm_mca"] = mca
    return result
