"""The pre-run dt check (streamsim/core/stability.py: check_scene_dt) wired into `streamsim run`:
an unstable step is refused with exit 2 and the dt to use, --allow-unstable runs it, a
stable scene passes silently; the scene terms the check reads."""
import re

import pytest

from streamsim.cli import main
from streamsim.core.scene import scene_from_dict
from streamsim.core.stability import check_scene_dt, oscillator_limit
from streamsim.errors import SceneError
from streamsim.run.outputs import read_npz

SPRING = """description = "spring"
integrator = "{integrator}"

[particles]
count = 4
layout = "lattice"
min = [1.0, 0.0, 0.0]
max = [1.0, 0.5, 0.0]

[time]
dt = {dt}
steps = {steps}

[[forces]]
type = "spring"
k = 100.0

[output]
every = 10
"""


def write_spring(tmp_path, integrator="leapfrog", dt=0.25, steps=40):
    path = tmp_path / "spring.toml"
    path.write_text(SPRING.format(integrator=integrator, dt=dt, steps=steps))
    return path


def test_unstable_scene_is_refused_with_exit_2_and_the_suggested_dt(tmp_path, capsys):
    scene = write_spring(tmp_path, dt=0.25)             # w = 10: w dt = 2.5 > 2
    out = tmp_path / "out"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "time.dt = 0.25" in err and "leapfrog" in err and "--allow-unstable" in err
    suggested = float(re.search(r"use time\.dt <= ([0-9.e+-]+)", err).group(1))
    assert suggested == pytest.approx(0.5 * oscillator_limit("leapfrog") / 10.0)
    assert not out.exists()                             # refused before anything is written
    # the suggested dt passes the check and runs
    assert main(["run", str(scene), "--out", str(out), "--quiet", "--dt", str(suggested)]) == 0


def test_allow_unstable_runs_it_with_a_warning(tmp_path, capsys):
    scene = write_spring(tmp_path, dt=0.25, steps=40)
    out = tmp_path / "out"
    code = main(["run", str(scene), "--out", str(out), "--quiet", "--allow-unstable"])
    err = capsys.readouterr().err
    assert "warning: unstable, running anyway" in err
    # |lambda| = 4 per step: float32 overflows within ~64 steps; 40 stay finite
    assert code == 0
    assert int(read_npz(out / "final.npz")["step"]) == 40


def test_stable_scene_passes_silently(tmp_path, capsys):
    scene = write_spring(tmp_path, dt=0.01, steps=20)   # w dt = 0.1
    assert main(["run", str(scene), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def scene(**parts):
    d = {"description": "t", "particles": {"count": 4}, "time": {"dt": 0.01, "steps": 100}}
    d.update(parts)
    return scene_from_dict(d, "t.toml")


def test_what_the_check_reads():
    # a softened attractor's core frequency sqrt(GM / eps^3) = 1000
    with pytest.raises(SceneError, match=r"time\.dt = 0\.01.*use time\.dt <= 0\.001"):
        check_scene_dt(scene(integrator="leapfrog", forces=[
            {"type": "attractor", "position": [0, 0, 0], "strength": 1.0, "softening": 0.01}]))
    # an unsoftened one only warns
    warnings = check_scene_dt(scene(forces=[
        {"type": "attractor", "position": [0, 0, 0], "strength": 1.0, "softening": 0.0}]))
    assert len(warnings) == 1 and "softening 0" in warnings[0]
    # linear drag past explicit Euler's limit k dt < 2
    with pytest.raises(SceneError, match="linear drag"):
        check_scene_dt(scene(integrator="euler", time={"dt": 1.0, "steps": 5},
                             forces=[{"type": "linear_drag", "k": 3.0}]))
    # N-body: a pair through each other's softened core, w0 = sqrt(G (m_i + m_j) / eps^3)
    nb = dict(integrator="leapfrog", nbody={"softening": 0.01},
              particles={"count": 64, "layout": "random_sphere", "mass": 0.5})
    with pytest.raises(SceneError, match="softened core"):
        check_scene_dt(scene(time={"dt": 0.01, "steps": 10}, **nb))
    assert not any("unstable" in w for w in check_scene_dt(scene(time={"dt": 1e-4}, **nb)))
    # SPH: the Courant factor of the first step (the SPH driver picks dt itself)
    with pytest.raises(SceneError, match=r"sph\.cfl"):
        check_scene_dt(scene_from_dict({"description": "t", "sph": {"cfl": 0.9}}, "t.toml"))
    assert check_scene_dt(scene_from_dict({"description": "t", "sph": {"cfl": 0.2}},
                                          "t.toml")) == []
    # explicit Euler's growth over the run: --steps matters
    euler = dict(integrator="euler", forces=[{"type": "spring", "k": 1.0}])
    assert check_scene_dt(scene(time={"dt": 0.01, "steps": 100}, **euler)) == []
    with pytest.raises(SceneError, match="grows"):
        check_scene_dt(scene(time={"dt": 0.01, "steps": 100000}, **euler))
    # not strict (--allow-unstable): the refusal becomes the first warning
    w = check_scene_dt(scene(time={"dt": 0.01, "steps": 100000}, **euler), strict=False)
    assert w[0].startswith("unstable, running anyway")


def test_every_bundled_scene_passes_the_check():
    from streamsim.core.scene import load_scene
    from streamsim.resources import SCENE_DIR
    for path in sorted(SCENE_DIR.glob("*.toml")):
        try:
            s = load_scene(path)
        except SceneError:
            continue                      # scenes the loader does not take yet (SPH)
        check_scene_dt(s)                 # raises if refused
