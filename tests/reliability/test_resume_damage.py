"""--resume at a damaged run folder: a damaged snapshot is skipped for the newest intact
one (and the run still ends bit for bit like the uninterrupted one); damaged run.json or
diagnostics.csv, and result options given on resume, are exit 2 with one line."""
import json

import numpy as np
import pytest
from clirun import TINY_BOX, cli, one_line_error, write

from streamsim.run.outputs import read_npz, write_npz


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted 60-step run, and a 40-step one to damage and resume."""
    from streamsim.cli import main
    tmp = tmp_path_factory.mktemp("resume")
    scene = write(tmp, "s.toml", TINY_BOX)
    assert main(["run", str(scene), "--out", str(tmp / "full"), "--quiet"]) == 0
    assert main(["run", str(scene), "--steps", "40", "--out", str(tmp / "part"),
                 "--quiet"]) == 0
    return tmp


def copy_part(reference, tmp_path):
    import shutil
    dst = tmp_path / "part"
    shutil.copytree(reference / "part", dst, ignore=shutil.ignore_patterns(".lock"))
    return dst


def assert_same_final(a, b):
    x, y = read_npz(a / "final.npz"), read_npz(b / "final.npz")
    assert all(np.array_equal(x[k], y[k]) for k in x)


def flip(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


DAMAGES = {
    "truncated": lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
    "zeroed": lambda p: p.write_bytes(bytes(p.stat().st_size)),
    "bytes flipped": flip,
    "no step": lambda p: write_npz(p, {k: v for k, v in read_npz(p).items()
                                       if k not in ("step",)}),
    "negative step": lambda p: write_npz(p, dict(read_npz(p), step=np.asarray(-50))),
    "fewer particles": lambda p: write_npz(p, {k: (v[:10] if v.ndim else v)
                                               for k, v in read_npz(p).items()}),
    "object array": lambda p: np.savez(open(p, "wb"), position=np.array([object()] * 3),
                                       step=np.asarray(40)),
    "from another scene": lambda p: write_npz(p, dict(read_npz(p), scene_hash=np.asarray("x"))),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_damaged_last_snapshot_falls_back_to_the_one_before(reference, tmp_path, capsys, damage):
    part = copy_part(reference, tmp_path)
    DAMAGES[damage](part / "snapshots" / "snap_00000040.npz")
    code, err = cli(capsys, "run", "--resume", part, "--steps", 60, "--quiet")
    assert code == 0, err
    assert "snap_00000040.npz" in err and "trying the one before" in err
    assert_same_final(reference / "full", part)


def test_every_snapshot_damaged_is_exit_2(reference, tmp_path, capsys):
    part = copy_part(reference, tmp_path)
    for snap in (part / "snapshots").iterdir():
        snap.write_bytes(b"")
    code, err = cli(capsys, "run", "--resume", part, "--quiet")
    assert code == 2 and "no intact snapshot" in one_line_error(err)


RUN_JSON = {"invalid JSON": "{", "empty": "", "a list": "[]", "no options": "{}",
            "wrong type": None, "unknown option": None}


@pytest.mark.parametrize("damage", list(RUN_JSON))
def test_damaged_run_json_is_exit_2(reference, tmp_path, capsys, damage):
    part = copy_part(reference, tmp_path)
    path = part / "run.json"
    if damage == "wrong type":
        meta = json.loads(path.read_text())
        meta["options"]["steps"] = "many"
        path.write_text(json.dumps(meta))
    elif damage == "unknown option":
        meta = json.loads(path.read_text())
        meta["options"]["colour"] = 1
        path.write_text(json.dumps(meta))
    else:
        path.write_text(RUN_JSON[damage])
    code, err = cli(capsys, "run", "--resume", part, "--quiet")
    line = one_line_error(err)
    assert code == 2 and "run.json" in line and "cannot resume" in line, line


@pytest.mark.parametrize("content", [b"\xff\xfe\xfa", b"step,time\nx,y\n", b"nonsense\n1\n"])
def test_damaged_diagnostics_is_exit_2(reference, tmp_path, capsys, content):
    part = copy_part(reference, tmp_path)
    (part / "diagnostics.csv").write_bytes(content)
    code, err = cli(capsys, "run", "--resume", part, "--quiet")
    assert code == 2 and "diagnostics.csv: damaged" in one_line_error(err)


def test_edited_scene_or_options_are_refused(reference, tmp_path, capsys):
    part = copy_part(reference, tmp_path)
    scene = part / "scene.toml"
    scene.write_text(scene.read_text().replace("dt = 0.002", "dt = 0.001"))
    code, err = cli(capsys, "run", "--resume", part, "--quiet")
    assert code == 2 and "changed since the run started" in one_line_error(err)
    part = copy_part(reference, tmp_path / "b")
    meta = json.loads((part / "run.json").read_text())
    meta["options"]["dt"] = 0.001                     # run.json edited instead
    (part / "run.json").write_text(json.dumps(meta))
    code, err = cli(capsys, "run", "--resume", part, "--quiet")
    assert code == 2 and "changed since the run started" in one_line_error(err)
    for option in (["--dt", "0.001"], ["--seed", "4"], ["--backend", "numpy"], ["--force"]):
        code, err = cli(capsys, "run", "--resume", part, *option)
        assert code == 2 and "cannot be given" in one_line_error(err)
