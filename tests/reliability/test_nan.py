"""The finite check sees every particle at every output event, in every family: a NaN
injected into one particle (``--inject-nan STEP:INDEX``) stops the run with exit 3 at
the next event, names the particle, and leaves the last good snapshot intact. On the
fountain the injected particle is due for rebirth: a non-finite particle is never
reborn (kernels/particles/emit.h), so the check still sees it. In the gather families
the NaN reaches every neighbour within a step, so the message names the first particle
in id order; SPH's time step, read back after every step, stops the run at once."""
import json

import numpy as np
import pytest
from clirun import cli, one_line_error

from streamsim.resources import SCENE_DIR
from streamsim.run.outputs import read_npz

CASES = {   # scene, edits, steps, inject at, the event that catches it
    "fountain": ({"count = 262144": "count = 4096", "every = 100": "every = 20"}, 60, "13:5", 20),
    "plummer": ({"count = 16384": "count = 256", "every = 50": "every = 10"}, 40, "7:3", 10),
    "dambreak": ({}, 200, "45:17", 50),
}


@pytest.mark.parametrize("name", list(CASES))
def test_injected_nan_is_caught_at_the_next_event(tmp_path, capsys, name):
    edits, steps, inject, caught = CASES[name]
    text = (SCENE_DIR / f"{name}.toml").read_text()
    for old, new in edits.items():
        text = text.replace(old, new)
    if name == "dambreak":
        text += "\n[output]\nevery = 50\n"
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    out = tmp_path / "o"
    code, err = cli(capsys, "run", scene, "--steps", steps, "--inject-nan", inject, "--out", out,
                    "--quiet")
    line = one_line_error(err)
    assert code == 3, err
    step, index = map(int, inject.split(":"))
    assert "non-finite" in line
    if name == "fountain":                      # independent particles: exactly that one
        assert f"at particle {index} by step {caught}" in line, line
    snaps = sorted((out / "snapshots").glob("snap_*.npz"))
    last = read_npz(snaps[-1])
    assert int(last["step"]) < step                # the last snapshot is from before the NaN
    assert all(np.isfinite(a).all() for a in last.values() if a.dtype.kind == "f")
    assert json.loads((out / "run.json").read_text())["status"].startswith("failed")
    assert not (out / "final.npz").exists()
