"""Shared by the reliability tests: run the real CLI in-process and read what it said."""
from pathlib import Path

from streamsim.cli import main

TINY_BOX = """description = "reliability: a small box"
seed = 3
integrator = "leapfrog"
[particles]
count = 300
layout = "random_box"
min = [-0.9, 0.2, -0.9]
max = [0.9, 1.8, 0.9]
velocity_spread = 2.0
[time]
dt = 0.002
steps = 60
[[forces]]
type = "gravity"
[[boundaries]]
type = "box"
min = [-1.0, 0.0, -1.0]
max = [1.0, 2.0, 1.0]
restitution = 0.8
[output]
every = 10
"""


def cli(capsys, *args) -> tuple[int, str]:
    """(exit code, stderr) of ``streamsim ARGS`` run in this process."""
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def one_line_error(err: str) -> str:
    """The single error line of a refused command (no traceback, nothing else)."""
    lines = [line for line in err.strip().splitlines() if line.startswith("streamsim: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def write(tmp: Path, name: str, text: str) -> Path:
    path = tmp / name
    path.write_text(text)
    return path
