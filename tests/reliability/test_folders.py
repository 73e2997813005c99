"""Run folders are owned by one run: a second run is refused while the first holds the
lock, a new run never mixes with an earlier one (--force clears it, and only a run
folder), and run.json says how a run ended."""
import json
import signal
import subprocess
import sys
import time

from clirun import TINY_BOX, cli, one_line_error, write

LONG_BOX = TINY_BOX.replace("count = 300", "count = 20000").replace("steps = 60",
                                                                    "steps = 200000")


def start_run(scene, out):
    proc = subprocess.Popen([sys.executable, "-m", "streamsim.cli", "run", str(scene), "--out",
                             str(out), "--quiet"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "run.json").exists():       # stepping has started
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    return proc


def test_a_second_run_into_a_busy_folder_is_refused(tmp_path, capsys):
    scene = write(tmp_path, "long.toml", LONG_BOX)
    out = tmp_path / "o"
    proc = start_run(scene, out)
    try:
        for args in (["run", scene, "--out", out, "--force"], ["run", "--resume", out]):
            code, err = cli(capsys, *args)
            assert code == 2 and "another streamsim run" in one_line_error(err)
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 143
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "interrupted: SIGTERM"
    assert "interrupted" in proc.stderr.read()


def test_sigint_is_recorded_as_interrupted(tmp_path):
    scene = write(tmp_path, "long.toml", LONG_BOX)
    proc = start_run(scene, tmp_path / "o")
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    assert json.loads((tmp_path / "o" / "run.json").read_text())["status"] == \
        "interrupted: SIGINT"


def test_a_new_run_never_mixes_with_an_earlier_one(tmp_path, capsys):
    scene = write(tmp_path, "s.toml", TINY_BOX)
    out = tmp_path / "o"
    assert cli(capsys, "run", scene, "--out", out, "--quiet")[0] == 0
    first = sorted(p.name for p in (out / "snapshots").iterdir())
    code, err = cli(capsys, "run", scene, "--out", out, "--seed", 9, "--steps", 20, "--quiet")
    assert code == 2 and "holds an earlier run" in one_line_error(err)
    assert sorted(p.name for p in (out / "snapshots").iterdir()) == first   # untouched
    assert cli(capsys, "run", scene, "--out", out, "--seed", 9, "--steps", 20, "--force",
               "--quiet")[0] == 0
    assert sorted(p.name for p in (out / "snapshots").iterdir()) == [
        "snap_00000000.npz", "snap_00000010.npz", "snap_00000020.npz"]
    assert json.loads((out / "run.json").read_text())["options"]["seed"] == 9


def test_force_never_clears_a_folder_it_did_not_write(tmp_path, capsys):
    scene = write(tmp_path, "s.toml", TINY_BOX)
    precious = tmp_path / "mine"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    code, err = cli(capsys, "run", scene, "--out", precious, "--force", "--quiet")
    assert code == 2 and "thesis.tex were not written by a run" in one_line_error(err)
    assert (precious / "thesis.tex").read_text() == "years of work"
    # a scene.toml does not make a folder a run folder; nor does a run folder with the
    # user's own files added to it
    (precious / "scene.toml").write_text("x")
    code, err = cli(capsys, "run", scene, "--out", precious, "--force", "--quiet")
    assert code == 2 and (precious / "thesis.tex").exists()
    run = tmp_path / "run"
    assert cli(capsys, "run", scene, "--out", run, "--steps", 5, "--quiet")[0] == 0
    (run / "analysis").mkdir()
    (run / "analysis" / "notes.txt").write_text("mine")
    code, err = cli(capsys, "run", scene, "--out", run, "--force", "--quiet")
    assert code == 2 and "analysis/" in one_line_error(err)
    assert (run / "analysis" / "notes.txt").read_text() == "mine"


def test_a_failed_run_says_so_and_keeps_its_last_good_snapshot(tmp_path, capsys):
    scene = write(tmp_path, "s.toml", TINY_BOX)
    out = tmp_path / "o"
    code, err = cli(capsys, "run", scene, "--out", out, "--inject-nan", "25", "--quiet")
    assert code == 3 and "non-finite position" in one_line_error(err)
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"].startswith("failed: non-finite position")
    snaps = sorted(p.name for p in (out / "snapshots").iterdir())
    assert snaps[-1] == "snap_00000020.npz" and not (out / "final.npz").exists()


def test_sigterm_stops_a_run_inside_a_long_kernel_launch(tmp_path):
    """One N-body gather of 60000 bodies is a launch of seconds: Python cannot run the
    SIGTERM handler until it returns, so the signal watcher ends the process after the
    grace period instead (cli._watch_signals)."""
    import os
    scene = write(tmp_path, "nbody.toml", """description = "a long gather"
integrator = "leapfrog"
[particles]
count = 60000
[time]
dt = 1e-4
steps = 1000
[nbody]
[generator]
type = "plummer"
[output]
every = 1000
""")
    env = dict(os.environ, STREAMSIM_SIGNAL_GRACE_S="0.5")
    proc = subprocess.Popen([sys.executable, "-m", "streamsim.cli", "run", str(scene), "--out",
                             str(tmp_path / "o"), "--quiet"], stderr=subprocess.PIPE,
                            text=True, env=env)
    deadline = time.monotonic() + 120
    while not (tmp_path / "o" / "snapshots" / "snap_00000000.npz").exists():
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.3)                            # inside a gather now
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143        # 1000 steps of seconds each were left
    assert "stopped by SIGTERM inside a kernel launch" in proc.stderr.read()
    assert (tmp_path / "o" / "snapshots" / "snap_00000000.npz").exists()
