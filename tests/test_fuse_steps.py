"""Several time steps per launch (Plan.steps_per_launch, kernels/particles/advance.cl)
change the launches, not the numbers.

A launch of K steps keeps each particle's state in registers from one inner step to
the next; every inner step is the one-step launch's arithmetic in its order, so a run
in launches of K steps must give the bits of the run in launches of one step, for
every feature the planner compiles in, every integrator, both precisions, a particle
count with a tail (n % LANES != 0), an odd number of blocks (one work-item with a
single block), and a step count that is not a multiple of K (a short last launch).
The reference is the unfused plan (``fuse = false``: emit.cl, integrate.cl and
collide.cl, one step per launch each), not ``advance`` itself at K = 1, so that a
fault in the fused kernel's own code (its two-block path, say) cannot hide by being
on both sides; K = 1 is checked against it too. No tolerance anywhere: the
comparisons are of bytes. Each fused run also checks that it really was fused (its
launch count), so a planner that silently stopped fusing would fail here rather than
pass by default.
"""
import json
import math
import os

import numpy as np
import pytest
from scenes_for_tests import FEATURES, SHAPES, scene_dict

from streamsim.cli import main
from streamsim.core.passes.base import StepUniforms
from streamsim.core.plan import MAX_STEPS_PER_LAUNCH, build_plan
from streamsim.core.scene import load_scene, scene_from_dict
from streamsim.core.simulation import Simulation
from streamsim.errors import StreamsimError
from streamsim.resources import SCENE_DIR
from streamsim.run.outputs import read_npz

N_WITH_TAIL = 1000 + 13     # 63 blocks of 16 (31 work-items of two, one of one) + a tail of 5
STEPS = 75                  # a multiple of none of the K: every run ends on a short launch
KS = (2, 7, 64)


def run(d, k, precision="float32", steps=STEPS, **kw):
    """``steps`` steps at ``fuse_steps = k``; checks the launches the run was split into."""
    sim = Simulation(scene_from_dict(dict(d, fuse_steps=k)), precision=precision, **kw)
    assert sim.steps_per_launch == k
    sim.step(steps)
    assert sim.steps_done == steps and sim.launches == math.ceil(steps / k)
    return sim.state()


def one_step_per_launch(d, precision="float32", steps=STEPS, **kw):
    """The reference: the unfused plan, each of its passes launched once per step."""
    sim = Simulation(scene_from_dict(dict(d, fuse=False)), precision=precision, **kw)
    assert sim.steps_per_launch == 1 and "advance" not in [p.name for p in sim.plan.passes]
    sim.step(steps)
    assert sim.launches == steps
    return sim.state()


def assert_same_bits(got, want, label):
    assert sorted(got) == sorted(want), label
    for name in want:
        assert got[name].tobytes() == want[name].tobytes(), f"{label}: {name}"


CASES = [(f,) for f in FEATURES] + [("emitter", "drag"), ("spring", "boundaries")]


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("features", CASES, ids=lambda f: "+".join(f))
def test_k_steps_per_launch_give_the_bits_of_one_step_per_launch(device, features, precision):
    d = scene_dict(features)
    d["particles"]["count"] = N_WITH_TAIL
    want = one_step_per_launch(d, precision, device=device)
    if "emitter" in features:       # lifetimes 0.02-0.04 s at dt 5 ms: rebirths inside launches
        assert want["births"].max() >= 5
    for k in (1,) + KS:
        assert_same_bits(run(d, k, precision, device=device), want, f"K={k}")


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("integrator",
                         ["euler", "symplectic_euler", "leapfrog", "yoshida4", "rk4"])
def test_every_integrator(device, integrator, precision):
    d = scene_dict(("drag", "attractors", "boundaries"), integrator)
    d["particles"]["count"] = N_WITH_TAIL
    want = one_step_per_launch(d, precision, device=device)
    for k in (1, 7, 64):
        assert_same_bits(run(d, k, precision, device=device), want, f"{integrator} K={k}")


@pytest.mark.parametrize("shape", SHAPES)
def test_every_emitter_shape_with_kahan(device, shape):
    d = scene_dict(("emitter",), compensated=True)
    d["emitter"]["shape"] = shape
    d["particles"]["count"] = N_WITH_TAIL
    want = one_step_per_launch(d, device=device)
    assert want["births"].max() >= 5 and np.any(want["carry"] != 0)
    assert_same_bits(run(d, 7, device=device), want, shape)


@pytest.mark.parametrize("n", [1, 5, 16, 17, 32, 37, 48])
def test_counts_around_one_and_two_blocks(device, n):
    """Only a tail; one block; a block and a tail; one work-item of two blocks (with a
    tail); three blocks (a work-item of two, one of one)."""
    d = scene_dict(("emitter", "boundaries"))
    d["particles"]["count"] = n
    want = one_step_per_launch(d, device=device)
    for k in (1, 7):
        assert_same_bits(run(d, k, device=device), want, f"n={n} K={k}")


def test_lanes_blocks_and_work_groups_give_the_same_bits(device):
    """The GPU-style build (one particle per work-item), one block per work-item and odd
    work-group sizes, all fused, against one step per launch."""
    d = scene_dict(("emitter", "drag"))
    d["particles"]["count"] = N_WITH_TAIL
    want = one_step_per_launch(d, device=device)
    assert_same_bits(run(d, 64, device=device, lanes=1), want, "lanes=1")
    assert_same_bits(run(d, 64, device=device, item_blocks=1), want, "item_blocks=1")
    for local_size in (1, 7, 64):
        assert_same_bits(run(d, 7, device=device, local_size=local_size), want,
                         f"local_size={local_size}")


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_a_k_step_launch_follows_the_stream_rule(device, precision):
    """Outputs pre-filled with a sentinel are all written, inputs untouched
    (tests/test_stream_rule.py's check), for one launch of 7 steps."""
    from test_stream_rule import _check_one
    d = scene_dict(("emitter", "boundaries"), "leapfrog", compensated=True)
    d["particles"]["count"] = N_WITH_TAIL
    sim = Simulation(scene_from_dict(d), precision=precision, device=device)
    sim.step(3)
    (p,) = sim.plan.passes
    assert p.multi_step
    _check_one(p, sim.device_state, device.queue, sim._uniforms(7))


def test_the_numpy_twin_of_a_k_step_launch_is_k_one_step_launches():
    """LocalPass.reference runs ``count`` steps; the numpy backend itself steps one at a
    time, whatever the plan's cap."""
    d = scene_dict(("emitter", "boundaries"))
    sim = Simulation(scene_from_dict(d), backend="numpy")
    assert sim.steps_per_launch == 1 and sim.plan.steps_per_launch == MAX_STEPS_PER_LAUNCH
    p, arrays = sim.plan.passes[0], sim.state()
    arrays = {k: v for k, v in arrays.items() if k in sim.plan_attribute_names()}
    once = p.reference(arrays, {}, StepUniforms(sim.dt, 0.0, 0, count=9))
    sim.step(9)
    assert sim.launches == 9
    assert_same_bits(once, {k: v for k, v in sim.state().items() if k in once}, "numpy")


# --- which plans fuse ---------------------------------------------------------------------
def test_plans_that_must_not_fuse_run_one_step_per_launch(device):
    unfused = scene_from_dict(scene_dict(("emitter",), fuse=False))
    why = {"unfused": (unfused, "fuse = false"),
           "one": (scene_from_dict(scene_dict(fuse_steps=1)), "fuse_steps = 1"),
           "kepler": (load_scene("kepler"), "gather"),
           "dambreak": (load_scene("dambreak"), "chosen on the device"),
           "morph": (load_scene("morph"), "advances one step per launch")}
    for name, (scene, reason) in why.items():
        k, text = build_plan(scene).step_fusion()
        assert k == 1 and reason in text, (name, text)
    sim = Simulation(unfused, device=device)
    sim.step(10)
    assert sim.launches == 10
    with pytest.raises(StreamsimError, match="one step per launch"):
        sim.steps_per_launch = 5          # the passes refuse a count they cannot run
        sim.step(5)


def test_plan_shows_the_cap_and_the_bytes_it_leaves(capsys):
    assert main(["plan", "fountain", "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["steps_per_launch"] == MAX_STEPS_PER_LAUNCH == 64
    assert plan["bytes_per_particle_step_at_cap"] == 72 / 64
    ev = plan["between_events"]       # output every 100 steps: launches of 64 + 36
    assert (ev["steps"], ev["launches"], ev["bytes_per_particle_step"]) == (100, 2, 72 * 2 / 100)
    assert main(["plan", "fountain"]) == 0
    assert "steps per launch: up to 64" in capsys.readouterr().out
    d = scene_dict()
    d["output"] = {"every": 7, "diagnostics_every": 3}
    ev = build_plan(scene_from_dict(d)).describe()["between_events"]
    assert (ev["steps"], ev["launches"]) == (21, 9)    # stops 3 6 7 9 12 14 15 18 21
    # the scene documentation names the planner's cap
    from streamsim.core.scene import _Top
    assert f"cap ({MAX_STEPS_PER_LAUNCH})" in _Top.__dataclass_fields__["fuse_steps"].metadata["doc"]


# --- through the runner: events at odd steps, resume in the middle, NaN -------------------
def small_fountain(tmp_path, name, output, fuse_steps):
    text = (SCENE_DIR / "fountain.toml").read_text()
    text = text.replace("count = 262144", "count = 3001").replace("every = 100", output)
    text = text.replace("lifetime = [1.5, 2.5]", "lifetime = [0.01, 0.03]")
    text = f"fuse_steps = {fuse_steps}\n" + text
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def assert_same_run(a, b):
    """final.npz, every snapshot and diagnostics.csv, byte for byte."""
    x, y = read_npz(a / "final.npz"), read_npz(b / "final.npz")
    assert_same_bits(x, y, "final.npz")
    snaps = sorted(os.listdir(a / "snapshots"))
    assert snaps == sorted(os.listdir(b / "snapshots"))
    for s in snaps:
        assert_same_bits(read_npz(a / "snapshots" / s), read_npz(b / "snapshots" / s), s)
    assert (a / "diagnostics.csv").read_bytes() == (b / "diagnostics.csv").read_bytes()


@pytest.mark.parametrize("output,steps,launches", [
    ("every = 45", 101, 3),                          # launches of 45, 45 and 11 steps
    ("every = 7\ndiagnostics_every = 3", 50, 22),    # stops at 3 6 7 9 12 14 15 ... 49 50
])
def test_runs_with_events_at_odd_steps_are_bitwise_those_of_one_step_per_launch(
        tmp_path, output, steps, launches):
    runs = {}
    for k in (1, 64):
        scene = small_fountain(tmp_path, f"k{k}", output, k)
        out = tmp_path / f"out{k}"
        assert main(["run", str(scene), "--steps", str(steps), "--out", str(out), "--quiet"]) == 0
        runs[k] = out
    info = {k: json.loads((out / "run.json").read_text()) for k, out in runs.items()}
    assert info[1]["launches"] == steps and info[64]["launches"] == launches
    assert read_npz(runs[1] / "final.npz")["births"].max() >= 3
    assert_same_run(runs[64], runs[1])


def test_resume_in_the_middle_of_a_fused_interval_is_bitwise(tmp_path):
    """The interrupted run stops at step 70, inside the first output interval (every 100):
    its launches are 64 + 6, then 30 + 64 + 36 + 30 on resuming, against 64 + 36 + 64 +
    36 + 30 uninterrupted and 230 launches of one step."""
    full, part, one = tmp_path / "full", tmp_path / "part", tmp_path / "one"
    scene = small_fountain(tmp_path, "s", "every = 100", 0)
    assert main(["run", str(scene), "--steps", "230", "--out", str(full), "--quiet"]) == 0
    assert main(["run", str(scene), "--steps", "70", "--out", str(part), "--quiet"]) == 0
    assert main(["run", "--resume", str(part), "--steps", "230", "--quiet"]) == 0
    ones = small_fountain(tmp_path, "one", "every = 100", 1)
    assert main(["run", str(ones), "--steps", "230", "--out", str(one), "--quiet"]) == 0
    assert json.loads((part / "run.json").read_text())["launches"] == 4
    assert json.loads((full / "run.json").read_text())["launches"] == 5
    for key, want in read_npz(full / "final.npz").items():
        assert np.array_equal(read_npz(part / "final.npz")[key], want), key
    assert (full / "diagnostics.csv").read_bytes() == (part / "diagnostics.csv").read_bytes()
    for snap in sorted(os.listdir(full / "snapshots")):       # 0, 100, 200, 230
        assert_same_bits(read_npz(part / "snapshots" / snap), read_npz(full / "snapshots" / snap),
                         snap)
    assert_same_run(full, one)


def test_nan_in_a_fused_run_exits_3_with_the_last_good_snapshot_intact(tmp_path, capsys):
    """A NaN injected at step 250 is found at the next check (step 400: output every 200;
    the launches between, 64 steps each, never cross a check); the snapshot at step 200
    is the one of a run in launches of one step, bit for bit."""
    out, ref = tmp_path / "nan", tmp_path / "ref"
    code = main(["run", "box", "--steps", "1000", "--out", str(out), "--quiet",
                 "--inject-nan", "250:17"])
    assert code == 3
    err = capsys.readouterr().err
    assert "particle 17" in err and "position" in err and "step 400" in err
    info = json.loads((out / "run.json").read_text())
    assert info["status"].startswith("failed") and info["steps_per_launch"] == 64
    assert info["launches"] == 4 + 1 + 3       # 0-200: 64 64 64 8; 200-250: 50; 250-400: 64 64 22
    assert max(os.listdir(out / "snapshots")) == "snap_00000200.npz"
    assert not (out / "final.npz").exists()
    scene = tmp_path / "box1.toml"
    scene.write_text("fuse_steps = 1\n" + (SCENE_DIR / "box.toml").read_text())
    assert main(["run", str(scene), "--steps", "200", "--out", str(ref), "--quiet"]) == 0
    good = read_npz(out / "snapshots" / "snap_00000200.npz")
    assert np.isfinite(good["position"]).all()
    assert_same_bits(good, read_npz(ref / "snapshots" / "snap_00000200.npz"), "snapshot 200")
