"""Helpers the benchmarks share: statistics, Markdown, progress, PNG bytes, environment.

Statistics are medians and interquartile ranges (IQR) of per-repeat samples: the
benchmark machine has 2 cores shared with other jobs, so means and single runs
mislead, and ratios are taken per repeat (both sides measured back to back)
before the median is taken.
"""
from __future__ import annotations

import io
import math
import platform
import sys
import time

import numpy as np

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def stats(samples) -> dict:
    """Median, quartiles, IQR, min, max and the samples themselves."""
    a = np.asarray(list(samples), dtype=np.float64)
    p25, med, p75 = np.percentile(a, [25, 50, 75])
    return {"median": float(med), "p25": float(p25), "p75": float(p75),
            "iqr": float(p75 - p25), "min": float(a.min()), "max": float(a.max()),
            "samples": [float(x) for x in a]}


def md_table(headers: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def sig(x, digits: int = 3) -> str:
    """A number in ``digits`` significant digits (scientific outside 1e-3..1e5)."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def irregular_steps(total: int, count: int) -> list[int]:
    """About ``count`` sample steps in 1..total at the golden-ratio sequence frac(j phi)
    (never periodic, so samples do not alias with an orbit or oscillation), plus total."""
    picks = {max(1, min(total, round(total * ((j * GOLDEN) % 1.0)))) for j in range(1, count + 1)}
    picks.add(total)
    return sorted(picks)


def png_bytes(fig) -> bytes:
    """A matplotlib figure as PNG bytes (for outputs.atomic_write_bytes); closes it."""
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Progress:
    """A tqdm bar on a terminal; otherwise a line to stderr every ~10% of the work."""

    def __init__(self, total: int, desc: str, quiet: bool = False):
        self.total, self.desc, self.done, self.quiet = max(total, 1), desc, 0, quiet
        self.bar = None
        self.next_line = max(1, self.total // 10)
        self.t0 = time.perf_counter()
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=self.total, desc=desc, file=sys.stderr, dynamic_ncols=True)

    def update(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            if note:
                self.bar.set_postfix_str(note, refresh=False)
        elif not self.quiet and (self.done >= self.next_line or self.done >= self.total):
            log(f"{self.desc}: {self.done}/{self.total} ({time.perf_counter() - self.t0:.0f} s)"
                + (f" {note}" if note else ""))
            self.next_line = self.done + max(1, self.total // 10)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def environment(device=None) -> dict:
    from streamsim.run.runner import library_versions
    env = {"host": platform.node(), "machine": platform.machine(),
           "processor": platform.processor(), "python": platform.python_version(),
           "versions": library_versions(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    try:
        import os
        env["cpus"] = os.cpu_count()
        env["load_average"] = os.getloadavg()
    except OSError:
        pass
    if device is not None:
        env["device"] = device.info.describe()
    return env
