"""Property-based fuzzing (Hypothesis) of every bundled scene's keys, the run options
and a run folder's files. The property is the README's exit-code promise: exit 0 with
finite outputs, or exit 2 (bad input) / 3 (numerical failure) with one line naming
what is wrong and no traceback. The default run draws a few dozen cases; the slow
variant (``pytest -m slow``) a few hundred."""
import json
import math
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from streamsim.cli import main
from streamsim.resources import bundled_scenes
from streamsim.run.outputs import read_npz


# --- the bundled scenes, shrunk to seconds -------------------------------------------------
def shrunk(path) -> dict:
    d = tomllib.loads(path.read_text())
    d.pop("render", None)
    if "particles" in d and "count" in d["particles"]:
        d["particles"]["count"] = {"kinematic": 256}.get(
            "kinematic" if "kinematic" in d else "", 2 if d["particles"]["count"] == 2 else 200)
    if "sph" in d:
        d["sph"]["dx"] = d["sph"]["fluid_size"][0] / 8
        d["sph"]["t_end"] = 0.01
    return d


BASES = {p.stem: shrunk(p) for p in bundled_scenes()}


def leaves(d, prefix=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from leaves(v, prefix + (k,))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, x in enumerate(v):
                yield from leaves(x, prefix + (k, i))
        else:
            yield prefix + (k,)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(d: dict) -> str:
    """A small TOML writer for the fuzzed dicts (scalars, arrays, tables, arrays of tables)."""
    out = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in d.items()
           if not isinstance(v, (dict, list)) or (isinstance(v, list) and not
                                                   (v and all(isinstance(x, dict) for x in v)))]
    for k, v in d.items():
        if isinstance(v, dict):
            out.append(f"[{json.dumps(k)}]")
            out += [f"{json.dumps(a)} = {toml_value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                out.append(f"[[{json.dumps(k)}]]")
                out += [f"{json.dumps(a)} = {toml_value(b)}" for a, b in x.items()]
    return "\n".join(out) + "\n"


NASTY_NUMBERS = st.sampled_from([0, -1, 1, 2, 3, 7, 2**31, 2**63, 2**64, 10**400, 0.0, -0.0,
                                 1e-200, 1e-45, 5e-324, 1e-30, 1e30, 1e38, 1e39, 1e308,
                                 -1e308, math.inf, -math.inf, math.nan, 0.5, -0.5, 1e9])
VALUES = st.one_of(
    NASTY_NUMBERS, st.integers(-5, 50), st.floats(width=64), st.booleans(),
    st.text(max_size=8), st.lists(NASTY_NUMBERS, max_size=4), st.just({}),
    st.lists(st.floats(-10, 10), min_size=3, max_size=3), st.just([[1.0]]),
    st.dictionaries(st.text(max_size=4), NASTY_NUMBERS, max_size=2))


@st.composite
def mutated_scene(draw):
    name = draw(st.sampled_from(sorted(BASES)))
    d = json.loads(json.dumps(BASES[name]))
    path = draw(st.sampled_from(list(leaves(d))))
    node = d
    for key in path[:-1]:
        node = node[key]
    action = draw(st.sampled_from(["replace", "replace", "replace", "delete", "unknown"]))
    if action == "replace":
        node[path[-1]] = draw(VALUES)
    elif action == "delete":
        del node[path[-1]]
    else:
        node[draw(st.text(min_size=1, max_size=6))] = draw(VALUES)
    return name, path, d


def check_promise(code, err, out):
    """exit 0 with finite outputs, or exit 2/3 with one line and no traceback."""
    assert "Traceback" not in err, err
    if code == 0:
        final = read_npz(out / "final.npz")
        for k, a in final.items():
            if a.dtype.kind == "f":
                assert np.isfinite(a).all(), k
        return
    assert code in (2, 3), (code, err)
    lines = [line for line in err.strip().splitlines() if line.startswith("streamsim: error:")]
    assert len(lines) == 1, err


FUZZ = settings(max_examples=30, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def run_mutated(tmp_path_factory, capsys, case):
    name, path, d = case
    tmp = tmp_path_factory.mktemp("fuzz")
    scene = tmp / "fuzz.toml"
    try:
        scene.write_text(to_toml(d))
    except (TypeError, UnicodeEncodeError):
        return
    try:
        code = main(["run", str(scene), "--steps", "3", "--out", str(tmp / "o"), "--quiet"])
    except SystemExit as exc:            # argparse usage errors are exit 2 too
        code = exc.code
    check_promise(code, capsys.readouterr().err, tmp / "o")


@FUZZ
@given(case=mutated_scene())
def test_mutated_bundled_scenes_keep_the_exit_code_promise(tmp_path_factory, capsys, case):
    run_mutated(tmp_path_factory, capsys, case)


@pytest.mark.slow
@settings(FUZZ, max_examples=400)
@given(case=mutated_scene())
def test_mutated_bundled_scenes_long(tmp_path_factory, capsys, case):
    run_mutated(tmp_path_factory, capsys, case)


OPTION_VALUES = st.one_of(st.sampled_from(["0", "-1", "1e-300", "1e300", "inf", "nan", "abc",
                                           "3:2", "1:-1", "2:999999", "", "1e9", "0.001"]),
                          st.integers(-3, 10).map(str))


@FUZZ
@given(name=st.sampled_from(["box", "kepler", "dambreak", "morph"]),
       options=st.lists(st.tuples(st.sampled_from(["--dt", "--steps", "--seed", "--precision",
                                                   "--backend", "--inject-nan", "--device",
                                                   "--width"]), OPTION_VALUES), max_size=3))
def test_fuzzed_options_keep_the_exit_code_promise(tmp_path_factory, capsys, name, options):
    tmp = tmp_path_factory.mktemp("opts")
    scene = tmp / "s.toml"
    scene.write_text(to_toml(BASES[name]))
    args = ["run", str(scene), "--steps", "3", "--out", str(tmp / "o"), "--quiet"]
    for flag, value in options:
        args += [flag, value]
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    check_promise(code, capsys.readouterr().err, tmp / "o")


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("done")
    scene = tmp / "s.toml"
    scene.write_text(to_toml(dict(BASES["box"], output={"every": 1})))
    assert main(["run", str(scene), "--steps", "3", "--out", str(tmp / "run"), "--quiet"]) == 0
    return tmp / "run"


@FUZZ
@given(target=st.sampled_from(["run.json", "diagnostics.csv", "scene.toml",
                               "snapshots/snap_00000003.npz", "snapshots/snap_00000002.npz"]),
       damage=st.sampled_from(["truncate", "flip", "empty", "garbage"]),
       where=st.floats(0, 1))
def test_damaged_run_folder_keeps_the_exit_code_promise(tmp_path_factory, capsys, finished_run,
                                                        target, damage, where):
    import shutil
    run = tmp_path_factory.mktemp("damaged") / "run"
    shutil.copytree(finished_run, run, ignore=shutil.ignore_patterns(".lock"))
    path = run / target
    data = bytearray(path.read_bytes())
    at = int(where * max(len(data) - 1, 0))
    if damage == "truncate":
        data = data[:at]
    elif damage == "flip" and data:
        data[at] ^= 0xFF
    elif damage == "empty":
        data = bytearray()
    else:
        data = bytearray(b"\x00\xff garbage \x93NUMPY")
    path.write_bytes(bytes(data))
    code = main(["run", "--resume", str(run), "--steps", "5", "--quiet"])
    check_promise(code, capsys.readouterr().err, run)
