"""Hostile input that a scene file cannot express: bytes that are not UTF-8, particle
files that are not what they claim, output paths that cannot be written, option
values of the wrong form. Each is exit 2 with one line naming the file, key or
option (the scene-file cases are the corpus in tests/broken_scenes/)."""
import io
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from clirun import TINY_BOX, cli, one_line_error, write

FILE_SCENE = TINY_BOX.replace('layout = "random_box"', 'layout = "file"\nfile = "p.npz"')


def npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


GOOD = {"position": np.zeros((300, 3)), "velocity": np.zeros((300, 3))}


def damaged_particle_files():
    good = npz_bytes(**GOOD)
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0xFF                      # a CRC error inside a member
    npy = io.BytesIO()
    np.save(npy, np.zeros((300, 3)))
    zip_of_text = io.BytesIO()
    with zipfile.ZipFile(zip_of_text, "w") as z:
        z.writestr("position.txt", "1 2 3")
    huge_header = io.BytesIO()                          # claims (10^12, 3) float64: 24 TB
    with zipfile.ZipFile(huge_header, "w") as z:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (10**12, 3)})
        z.writestr("position.npy", b"\x93NUMPY\x01\x00" + header.getvalue()[8:])
        z.writestr("velocity.npy", npz_bytes(x=np.zeros(1))[:0])
    return {"truncated": good[: len(good) // 3], "crc_corrupt": bytes(flipped),
            "npy_not_npz": npy.getvalue(), "zip_of_non_npy": zip_of_text.getvalue(),
            "text": b"position velocity\n", "empty": b"",
            "header_claims_24_TB": huge_header.getvalue()}


@pytest.mark.parametrize("kind", list(damaged_particle_files()))
def test_damaged_particle_file_is_exit_2(tmp_path, capsys, kind):
    scene = write(tmp_path, "s.toml", FILE_SCENE)
    (tmp_path / "p.npz").write_bytes(damaged_particle_files()[kind])
    code, err = cli(capsys, "run", scene, "--out", tmp_path / "o", "--quiet")
    line = one_line_error(err)
    assert code == 2 and "particles.file" in line, line
    assert "allow_pickle" not in line             # numpy's advice does not apply here
    assert not (tmp_path / "o").exists()           # refused before the folder was made


@pytest.mark.parametrize("special", ["fifo", "/dev/stdin", "folder"])
def test_particle_file_that_is_not_a_regular_file_is_refused(tmp_path, capsys, special):
    target = tmp_path / "p.npz"
    if special == "fifo":
        os.mkfifo(target)
        path = "p.npz"
    elif special == "folder":
        target.mkdir()
        path = "p.npz"
    else:
        path = special
    scene = write(tmp_path, "s.toml", FILE_SCENE.replace('"p.npz"', f'"{path}"'))
    code, err = cli(capsys, "run", scene, "--out", tmp_path / "o", "--quiet")
    assert code == 2 and "is not a regular file" in one_line_error(err)


@pytest.mark.parametrize("content", [b"\xff\xfe\x00binary\x00", "d\xe9scription = 1".encode("latin-1")])
def test_scene_that_is_not_utf8_is_exit_2(tmp_path, capsys, content):
    scene = tmp_path / "s.toml"
    scene.write_bytes(content)
    code, err = cli(capsys, "run", scene, "--out", tmp_path / "o")
    assert code == 2 and "not a UTF-8 text file" in one_line_error(err)


def out_targets(tmp_path):
    (tmp_path / "afile").write_text("x")
    return {"an existing file": tmp_path / "afile", "under a file": tmp_path / "afile" / "sub",
            "under /proc": "/proc/streamsim-test", "under /dev/null": "/dev/null/x"}


@pytest.mark.parametrize("what", ["an existing file", "under a file", "under /proc",
                                  "under /dev/null"])
def test_out_that_cannot_be_written_is_exit_2(tmp_path, capsys, what):
    scene = write(tmp_path, "s.toml", TINY_BOX)
    target = out_targets(tmp_path)[what]
    code, err = cli(capsys, "run", scene, "--steps", 2, "--out", target, "--quiet")
    assert code == 2 and "--out" in one_line_error(err)
    code, err = cli(capsys, "scene-docs", "--out", target if what != "an existing file"
                    else tmp_path / "afile" / "docs.md")
    assert code == 2 and "--out" in one_line_error(err)


@pytest.mark.parametrize("args,words", [
    (["run", "s.toml", "--inject-nan", "0"], "--inject-nan: STEP must be >= 1"),
    (["run", "s.toml", "--inject-nan", "5:300"], "--inject-nan: INDEX"),
    (["run", "s.toml", "--inject-nan", "500"], "after the run's last step"),
    (["run"], "give a SCENE"),
    (["list", "/nonexistent-folder"], "no such folder"),
    (["run", "nosuchscene"], "streamsim list"),
    (["run", "s.toml", "--dt", "inf"], "--dt"),
    (["run", "s.toml", "--resume", "o"], "cannot be given"),
])
def test_bad_command_lines_are_exit_2(tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "s.toml", TINY_BOX)
    code, err = cli(capsys, *args)
    assert code == 2 and words in one_line_error(err)


@pytest.mark.parametrize("args", [["run", "s.toml", "--inject-nan", "abc"],
                                  ["run", "s.toml", "--steps", "-3"]])
def test_malformed_options_are_argparse_usage_errors(tmp_path, capsys, args):
    with pytest.raises(SystemExit) as exc:
        cli(capsys, *args)
    assert exc.value.code == 2 and args[2] in capsys.readouterr().err


def test_kinematic_scene_refuses_inject_nan(tmp_path, capsys):
    code, err = cli(capsys, "run", "morph", "--steps", 4, "--inject-nan", "2",
                    "--out", tmp_path / "o")
    assert code == 2 and "kinematic" in one_line_error(err)


def test_scene_named_dots_does_not_write_into_the_working_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "...toml", TINY_BOX)
    code, _ = cli(capsys, "run", "...toml", "--steps", 2, "--quiet")
    assert code == 0 and (tmp_path / "out" / "scene" / "final.npz").exists()
    assert not (tmp_path / "final.npz").exists()


def test_plan_into_a_closed_pipe_is_quiet():
    proc = subprocess.run(f"{sys.executable} -m streamsim.cli plan fountain | head -1",
                          shell=True, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr and proc.stdout.strip()
