"""Progress of a run: a tqdm bar on a terminal, plain lines (every ~10%) in a log.

Counted in steps, or in simulated seconds where a run ends at a simulated time
(SPH: the step is chosen on the device, so the step count is not known ahead).
"""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total, initial, quiet: bool, log, unit: str = "step",
                 integer: bool = True):
        self.total, self.done, self.log, self.bar = total, initial, log, None
        self.unit, self.integer, self.quiet = unit, integer, quiet
        self.next_line = initial + total / 10
        self.t0 = time.perf_counter()
        self.start = initial
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=initial, unit=unit, file=sys.stderr,
                            dynamic_ncols=True,
                            bar_format=None if integer else
                            "{l_bar}{bar}| {n:.4g}/{total:.4g} s [{elapsed}<{remaining}]")

    def update(self, n, **info) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            if info:
                self.bar.set_postfix(info, refresh=False)
        elif not self.quiet and (self.done >= self.next_line or self.done >= self.total):
            rate = (self.done - self.start) / max(time.perf_counter() - self.t0, 1e-9)
            share = f"({100 * self.done / (self.total or 1):.0f}%)"
            if self.integer:
                self.log(f"{self.unit} {self.done}/{self.total} {share}, "
                         f"{rate:.1f} {self.unit}s/s")
            else:
                self.log(f"t = {self.done:.4g}/{self.total:.4g} {self.unit} {share}, "
                         f"{rate:.3g} simulated {self.unit} per wall second")
            self.next_line = self.done + max(self.total / 10, 1e-300)

    def close(self):
        if self.bar is not None:
            self.bar.close()
