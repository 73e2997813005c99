"""The summary of a sweep: summary.csv (one row per point) and a PNG per metric.

Rows, in the sweep's order (parameter combinations, then seeds): the point id,
every parameter's value, the seed, the status (``finished``; ``failed`` with the
exit code 2 or 3 of `streamsim run` and its one-line message; ``error`` where the
point could not be run, e.g. its worker died more often than Dask allows), each
metric, the point's wall time and the message. Written atomically
(streamsim/run/outputs.py).

Plots, for sweeps of one or two parameters: each metric against a parameter (a
number, else the values in order as categories), one line per value of the
other parameter; with several seeds, every seed's point and a line through
their mean. An axis is logarithmic where its values are positive and span a
factor of 10 or more, or where the sweep's ``log_axes`` names it. matplotlib's
Agg canvas: no display is needed.
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from streamsim.run.outputs import atomic_write_bytes, atomic_write_text

LOG_SPAN = 10.0


def csv_text(columns: list[str], rows: list[dict]) -> str:
    import csv
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for row in rows:
        w.writerow({k: _cell(v) for k, v in row.items()})
    return buf.getvalue()


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


def write_summary(path: Path, columns: list[str], rows: list[dict]) -> None:
    atomic_write_text(path, csv_text(columns, rows))


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _log(values, forced: bool) -> bool:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals or min(vals) <= 0:
        return False
    return forced or max(vals) / min(vals) >= LOG_SPAN


def _key(v):
    return json.dumps(v, sort_keys=True)


def plot_metrics(sweep, rows: list[dict], folder: Path) -> list[Path]:
    """One PNG per metric for a 1- or 2-parameter sweep (``folder/<metric>.png``)."""
    params = list(sweep.parameters)
    if not params or not sweep.metrics:
        return []
    if sweep.combine == "zip" or len(params) == 1:
        x_key, line_key = params[0], None
    elif len(params) == 2:
        a, b = params
        na, nb = (len({_key(v) for v in sweep.parameters[k]}) for k in (a, b))
        # a number on the x axis if either is one; then the parameter with more values
        score = {k: (_numeric(sweep.parameters[k]), n) for k, n in ((a, na), (b, nb))}
        x_key = a if score[a] >= score[b] else b
        line_key = b if x_key == a else a
    else:
        return []
    finished = [r for r in rows if r["status"] == "finished"]
    written = []
    for m in sweep.metrics:
        col = m.column
        pts = [r for r in finished if r.get(col) is not None
               and math.isfinite(float(r[col]))]
        if not pts:
            continue
        written.append(_plot_one(sweep, pts, col, x_key, line_key, folder))
    return written


def _plot_one(sweep, pts, col, x_key, line_key, folder: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    xs_all = list(sweep.parameters[x_key])
    numeric_x = _numeric(xs_all)
    categories = list(dict.fromkeys(_key(v) for v in xs_all))

    def xpos(v):
        return float(v) if numeric_x else float(categories.index(_key(v)))

    groups = [None] if line_key is None else \
        list(dict.fromkeys(_key(v) for v in sweep.parameters[line_key]))
    fig = Figure(figsize=(6.4, 4.4), dpi=110)
    ax = fig.add_subplot()
    colours = matplotlib.colormaps["tab10"]
    several_seeds = len({r["seed"] for r in pts}) > 1
    for gi, g in enumerate(groups):
        mine = [r for r in pts if g is None or _key(r[line_key]) == g]
        if not mine:
            continue
        colour = colours(gi % 10)
        label = None if g is None else f"{line_key} = {json.loads(g)}"
        by_x = {}
        for r in mine:
            by_x.setdefault(xpos(r[x_key]), []).append(float(r[col]))
        xs = sorted(by_x)
        means = [float(np.mean(by_x[x])) for x in xs]
        ax.plot(xs, means, "-o", color=colour, ms=4, lw=1.4, label=label)
        if several_seeds:
            sx = [x for x in xs for _ in by_x[x]]
            sy = [y for x in xs for y in by_x[x]]
            ax.plot(sx, sy, ".", color=colour, alpha=0.45, ms=5)
    forced = set(sweep.log_axes)
    if numeric_x and _log(xs_all, x_key in forced):
        ax.set_xscale("log")
    if not numeric_x:
        ax.set_xticks(range(len(categories)), [str(json.loads(c)) for c in categories],
                      rotation=20 if len(categories) > 4 else 0)
    if _log([r[col] for r in pts], col in forced):
        ax.set_yscale("log")
    ax.set_xlabel(x_key)
    ax.set_ylabel(col)
    title = f"{sweep.name}: {col}"
    if several_seeds:
        title += " (dots: seeds; line: mean)"
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="major", alpha=0.3)
    if line_key is not None:
        ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    path = folder / f"{_safe(col)}.png"
    atomic_write_bytes(path, buf.getvalue())
    return path


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
