"""Every broken scene in tests/broken_scenes/ gives exit code 2 and a one-line
message naming the file and the key (its first line says which key), with no
traceback; good scenes load. Run through the real CLI entry point."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from streamsim.cli import main
from streamsim.core.scene import load_scene
from streamsim.errors import SceneError
from streamsim.resources import SCENE_DIR

BROKEN = sorted((Path(__file__).parent / "broken_scenes").glob("*.toml"))


def expected_key(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: ")
    return first.removeprefix("# expect: ").strip()


def test_corpus_is_large_enough():
    assert len(BROKEN) >= 30


@pytest.mark.parametrize("path", BROKEN, ids=[p.stem for p in BROKEN])
def test_broken_scene_is_rejected_with_its_key(path, tmp_path, capsys):
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert str(path) in err
    assert expected_key(path) in err, err
    assert "Traceback" not in err


def test_broken_scene_through_a_real_process(tmp_path):
    path = next(p for p in BROKEN if p.stem == "drag_negative")
    proc = subprocess.run([sys.executable, "-m", "streamsim.cli", "run", str(path), "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"streamsim: error: {path}: forces[1].k: must be >= 0.0, "
                                   "got -1.0")


@pytest.mark.parametrize("path", sorted(SCENE_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_bundled_scenes_load(path):
    scene = load_scene(path)
    assert scene.description


def write_npz(path, **arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("arrays,complaint", [
    ({"position": np.zeros((4, 2)), "velocity": np.zeros((4, 3))}, "position must be a float array"),
    ({"position": np.zeros((4, 3))}, "has no array 'velocity'"),
    ({"position": np.zeros((4, 3)), "velocity": np.full((4, 3), np.nan)}, "velocity[0] is not finite"),
    ({"position": np.zeros((4, 3)), "velocity": np.zeros((4, 3)), "mass": -np.ones(4)}, "mass must be > 0"),
    ({"position": np.array([["a", "b", "c"]] * 4), "velocity": np.zeros((4, 3))}, "must be a float array"),
])
def test_bad_initial_state_file(tmp_path, arrays, complaint):
    write_npz(tmp_path / "init.npz", **arrays)
    scene = tmp_path / "s.toml"
    scene.write_text('description = "file"\n[particles]\nlayout = "file"\nfile = "init.npz"\n'
                     '[time]\ndt = 0.01\n')
    from streamsim.core.simulation import Simulation
    with pytest.raises(SceneError, match=complaint.replace("[", r"\[")):
        Simulation(load_scene(scene), backend="numpy")


def test_initial_state_from_file(tmp_path):
    rng = np.random.default_rng(1)
    x, v = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    write_npz(tmp_path / "init.npz", position=x, velocity=v)
    scene = tmp_path / "s.toml"
    scene.write_text('description = "file"\n[particles]\nlayout = "file"\nfile = "init.npz"\n'
                     '[time]\ndt = 0.01\n')
    from streamsim.core.simulation import Simulation
    sim = Simulation(load_scene(scene), backend="numpy")
    assert np.array_equal(sim.state()["position"], x)


def test_pickled_npz_is_refused(tmp_path):
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object))
    np.savez(tmp_path / "init.npz", position=np.array([{"a": 1}], dtype=object),
             velocity=np.zeros((1, 3)))
    scene = tmp_path / "s.toml"
    scene.write_text('description = "file"\n[particles]\nlayout = "file"\nfile = "init.npz"\n'
                     '[time]\ndt = 0.01\n')
    from streamsim.core.simulation import Simulation
    with pytest.raises(SceneError, match="cannot read"):
        Simulation(load_scene(scene), backend="numpy")
