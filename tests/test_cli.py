"""The streamsim command line: bundled scenes smoke-run, outputs, resume, NaN stop."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from streamsim.cli import main
from streamsim.resources import SCENE_DIR
from streamsim.run import outputs
from streamsim.run.outputs import read_csv, read_npz

LOCAL_SCENES = ["fountain", "box", "swirl"]


def run_cli(*args):
    return main([str(a) for a in args])


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENE_DIR.glob("*.toml")))
def test_every_bundled_scene_runs_a_few_steps(name, tmp_path):
    out = tmp_path / name
    assert run_cli("run", SCENE_DIR / f"{name}.toml", "--steps", 3, "--out", out, "--quiet") == 0
    final = read_npz(out / "final.npz")
    assert int(final["step"]) == 3
    assert final["position"].shape[1] == 3
    assert np.isfinite(final["position"]).all()
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "finished" and info["steps_done"] == 3


def test_real_process_run_and_outputs(tmp_path):
    out = tmp_path / "f"
    proc = subprocess.run([sys.executable, "-m", "streamsim.cli", "run", "fountain", "--steps", "20",
                           "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "done: 20 steps" in proc.stderr
    final = read_npz(out / "final.npz")
    for key in ("position", "velocity", "age", "alive", "lifetime", "births", "step", "time"):
        assert key in final
    rows = read_csv(out / "diagnostics.csv")
    assert [int(r["step"]) for r in rows] == [0, 20]
    assert int(rows[-1]["live"]) == int(final["alive"].sum())
    info = json.loads((out / "run.json").read_text())
    assert info["steps_per_s"] > 0 and info["device"]["name"]
    assert "numpy" in info["versions"] and info["scene"]["time"]["dt"] == 0.002
    assert sorted(os.listdir(out / "snapshots")) == ["snap_00000000.npz", "snap_00000020.npz"]


def test_resume_is_bitwise_identical_to_an_uninterrupted_run(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text((SCENE_DIR / "fountain.toml").read_text()
                     .replace("count = 262144", "count = 5000").replace("every = 100", "every = 40")
                     .replace("lifetime = [1.5, 2.5]", "lifetime = [0.1, 0.2]"))
    full, part = tmp_path / "full", tmp_path / "part"
    assert run_cli("run", scene, "--steps", 200, "--out", full, "--quiet") == 0
    assert run_cli("run", scene, "--steps", 120, "--out", part, "--quiet") == 0
    # the interrupted run's last snapshot is step 120; resume it to 200
    assert run_cli("run", "--resume", part, "--steps", 200, "--quiet") == 0
    a, b = read_npz(full / "final.npz"), read_npz(part / "final.npz")
    assert a["births"].max() > 1                      # rebirths (emitter draws) happened
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    assert read_csv(full / "diagnostics.csv") == read_csv(part / "diagnostics.csv")


def test_resume_without_snapshot_is_an_input_error(tmp_path, capsys):
    assert run_cli("run", "--resume", tmp_path) == 2
    assert "not a streamsim run folder" in capsys.readouterr().err


def test_nan_mid_run_stops_with_exit_3_and_keeps_last_good_snapshot(tmp_path, capsys):
    out = tmp_path / "nan"
    code = run_cli("run", "box", "--steps", 1000, "--out", out, "--quiet", "--inject-nan", "250:17")
    assert code == 3
    err = capsys.readouterr().err
    assert "particle 17" in err and "position" in err and "step 400" in err
    snaps = sorted(os.listdir(out / "snapshots"))
    assert snaps[-1] == "snap_00000200.npz"          # checks at 200 (good) and 400 (bad)
    good = read_npz(out / "snapshots" / snaps[-1])
    assert np.isfinite(good["position"]).all() and int(good["step"]) == 200
    assert not (out / "final.npz").exists()
    assert json.loads((out / "run.json").read_text())["status"].startswith("failed")


def test_atomic_write_leaves_old_file_when_interrupted(tmp_path, monkeypatch):
    target = tmp_path / "final.npz"
    outputs.write_npz(target, {"position": np.zeros((2, 3))})
    before = target.read_bytes()

    def boom(src, dst):
        raise KeyboardInterrupt            # interrupted between writing and renaming
    monkeypatch.setattr(outputs.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        outputs.write_npz(target, {"position": np.ones((2, 3))})
    assert target.read_bytes() == before
    assert os.listdir(tmp_path) == ["final.npz"]     # no temporary file left behind


def test_plan_lists_passes_defines_buffers(capsys):
    assert run_cli("plan", "fountain", "--json") == 0
    plan = json.loads(capsys.readouterr().out)
    assert [p["pass"] for p in plan["passes"]] == ["advance"]
    assert {b["name"] for b in plan["buffers"]} == {"position", "velocity", "age", "lifetime", "births"}
    assert "HAS_EMITTER" in plan["passes"][0]["defines"]
    assert plan["bytes_per_particle_step"] == 2 * (12 + 12 + 4 + 4 + 4)


def test_plan_of_a_gravity_only_scene_skips_everything_else(tmp_path, capsys):
    scene = tmp_path / "g.toml"
    scene.write_text('description = "g"\n[particles]\ncount = 10\n[time]\ndt = 0.01\n'
                     '[[forces]]\ntype = "gravity"\n')
    assert run_cli("plan", scene, "--json") == 0
    plan = json.loads(capsys.readouterr().out)
    defines = plan["passes"][0]["defines"]
    assert "HAS_EMITTER" not in defines and "HAS_LINEAR_DRAG" not in defines
    assert defines["N_PLANES"] == 0 and defines["N_SPHERES"] == 0
    assert {b["name"] for b in plan["buffers"]} == {"position", "velocity"}


def test_unfused_plan_has_three_passes(tmp_path, capsys):
    scene = tmp_path / "u.toml"
    scene.write_text((SCENE_DIR / "fountain.toml").read_text().replace(
        'integrator = "symplectic_euler"', 'integrator = "symplectic_euler"\nfuse = false'))
    assert run_cli("plan", scene, "--json") == 0
    assert [p["pass"] for p in json.loads(capsys.readouterr().out)["passes"]] == \
        ["emit", "integrate", "collide"]


def test_list_and_devices(capsys):
    assert run_cli("list") == 0
    out = capsys.readouterr().out
    for name in LOCAL_SCENES:
        assert name in out
    assert run_cli("devices") == 0
    assert "*" in capsys.readouterr().out


def test_unknown_device_is_exit_2_listing_devices(tmp_path, capsys):
    assert run_cli("run", "box", "--steps", 1, "--out", tmp_path, "--device", "no-such-gpu") == 2
    err = capsys.readouterr().err
    assert "no OpenCL device matches 'no-such-gpu'" in err and "devices: [0:0]" in err


def test_bad_option_values_are_exit_2(tmp_path, capsys):
    assert run_cli("run", "box", "--dt", -1, "--out", tmp_path) == 2
    assert "--dt: must be a finite number > 0" in capsys.readouterr().err
    assert run_cli("run", "no_such_scene.toml", "--out", tmp_path) == 2
    assert "no such scene file" in capsys.readouterr().err


def test_scene_docs_are_current():
    from streamsim.core.scenedocs import scene_docs
    assert (Path(__file__).parents[1] / "docs" / "SCENES.md").read_text() == scene_docs(), \
        "regenerate with: streamsim scene-docs --out docs/SCENES.md"
