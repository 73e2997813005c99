"""SPH scenes through `streamsim run`: outputs, the surge-front files, bitwise resume."""
import json

import numpy as np

from streamsim.cli import main
from streamsim.resources import SCENE_DIR
from streamsim.run.outputs import read_csv, read_npz


def scene_copy(tmp_path, every=40):
    path = tmp_path / "dambreak.toml"
    path.write_text((SCENE_DIR / "dambreak.toml").read_text() + f"\n[output]\nevery = {every}\n")
    return path


def test_dambreak_run_writes_everything(tmp_path):
    out = tmp_path / "db"
    assert main(["run", str(scene_copy(tmp_path)), "--steps", "90", "--out", str(out), "--quiet"]) == 0
    for name in ("final.npz", "diagnostics.csv", "run.json", "surge_front.csv", "surge_front.png"):
        assert (out / name).exists(), name
    assert (out / "surge_front.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "finished" and info["steps_done"] == 90
    rows = read_csv(out / "diagnostics.csv")
    assert int(rows[-1]["step"]) == 90 and int(rows[-1]["left_tank"]) == 0
    assert sorted(p.name for p in (out / "snapshots").iterdir()) == [
        "snap_00000000.npz", "snap_00000040.npz", "snap_00000080.npz",
        "snap_00000090.npz"]   # every 40 steps and at the end


def test_sph_resume_is_bitwise_identical(tmp_path):
    scene = scene_copy(tmp_path)
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["run", str(scene), "--steps", "130", "--out", str(full), "--quiet"]) == 0
    assert main(["run", str(scene), "--steps", "100", "--out", str(part), "--quiet"]) == 0
    assert main(["run", "--resume", str(part), "--steps", "130", "--quiet"]) == 0   # from step 80
    a, b = read_npz(full / "final.npz"), read_npz(part / "final.npz")
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_sph_refuses_dt_and_numpy_backend(tmp_path, capsys):
    assert main(["run", "dambreak", "--dt", "1e-4", "--out", str(tmp_path)]) == 2
    assert "SPH chooses its own time step" in capsys.readouterr().err
    assert main(["run", "dambreak", "--backend", "numpy", "--out", str(tmp_path)]) == 2


def test_broken_sph_table_is_rejected_at_load(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text((SCENE_DIR / "dambreak.toml").read_text().replace("cfl = 0.2", "cfl = -0.2"))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: sph.cfl" in err and len(err.strip().splitlines()) == 1
