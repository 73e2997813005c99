"""The colour map: viridis (matplotlib's, perceptually uniform, colour-blind safe).

The map is sampled from matplotlib into a 256-entry table of sRGB values,
uploaded as a 256 x 1 RGB32F texture (ModernGL has no 1D textures) and read
by the particle fragment shader with linear filtering at texel centres:

    t = clamp((c - lo) / (hi - lo), 0, 1),   u = (t * 255 + 0.5) / 256

so c <= lo is the first colour (dark purple), c >= hi the last (yellow).
``map_values`` is the same mapping in numpy (for tests and legends).

The range (lo, hi): ``colour_range`` when given; otherwise (0, 1) for
``colour_by = "age"`` (age / lifetime), and for anything else the min and max
of the live particles' values, widened (never narrowed) on every frame, so a
video's colours do not flicker. The widening is one numpy min/max reduction
per frame on the host; pass a fixed ``colour_range`` to skip it.
"""
from __future__ import annotations

import numpy as np

N_ENTRIES = 256


def table(name: str = "viridis", n: int = N_ENTRIES) -> np.ndarray:
    """(n, 3) float32 sRGB colours of a matplotlib colour map."""
    import matplotlib  # imported only when rendering

    cmap = matplotlib.colormaps[name].resampled(n)
    return np.asarray(cmap(np.arange(n))[:, :3], np.float32)


def normalise(values, lo: float, hi: float) -> np.ndarray:
    span = hi - lo if hi > lo else 1.0
    return np.clip((np.asarray(values, np.float64) - lo) / span, 0.0, 1.0)


def map_values(values, lo: float, hi: float, lut: np.ndarray | None = None) -> np.ndarray:
    """sRGB colours of ``values``, interpolated linearly in the table as the GPU does."""
    lut = table() if lut is None else lut
    x = normalise(values, lo, hi) * (len(lut) - 1)
    i = np.minimum(np.floor(x).astype(int), len(lut) - 2)
    f = (x - i)[..., None]
    return lut[i] * (1 - f) + lut[i + 1] * f
