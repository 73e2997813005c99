"""Diagnostics of a state: the columns of diagnostics.csv.

Generic columns for every scene (live count, kinetic energy, momentum,
bounding box of live particles); physics families add theirs through
``Plan.extra_diagnostics`` (N-body energies and angular momentum, SPH
density error, ...). Sums are taken in float64 whatever the run's precision.
"""
from __future__ import annotations

import numpy as np

BASE_COLUMNS = ["step", "time", "live", "kinetic_energy", "momentum_x", "momentum_y",
                "momentum_z", "bbox_min_x", "bbox_min_y", "bbox_min_z", "bbox_max_x",
                "bbox_max_y", "bbox_max_z"]


def base_diagnostics(arrays: dict, mass: float | np.ndarray, step: int, time: float) -> dict:
    x = arrays["position"].astype(np.float64)
    v = arrays["velocity"].astype(np.float64)
    live = arrays.get("alive", np.ones(x.shape[0], dtype=bool))
    m = np.broadcast_to(np.asarray(mass, dtype=np.float64), (x.shape[0],))[live]
    xl, vl = x[live], v[live]
    row = {"step": step, "time": time, "live": int(live.sum()),
           "kinetic_energy": float(0.5 * np.sum(m * np.einsum("ij,ij->i", vl, vl)))}
    p = (m[:, None] * vl).sum(axis=0) if len(m) else np.zeros(3)
    row.update(momentum_x=p[0], momentum_y=p[1], momentum_z=p[2])
    lo = xl.min(axis=0) if len(xl) else np.full(3, np.nan)
    hi = xl.max(axis=0) if len(xl) else np.full(3, np.nan)
    row.update(bbox_min_x=lo[0], bbox_min_y=lo[1], bbox_min_z=lo[2],
               bbox_max_x=hi[0], bbox_max_y=hi[1], bbox_max_z=hi[2])
    return row
