"""Parameter sweeps and ensembles: many ordinary runs on Dask distributed (docs/SWEEPS.md).

``spec.py`` reads a sweep file and resolves its points to scenes, ``execute.py``
runs them as Dask tasks (a LocalCluster on this machine, or an existing
scheduler), ``metrics.py`` reads each point's metrics from its run folder,
``summary.py`` writes summary.csv and the plots. Dask is imported only when a
sweep runs.
"""
from __future__ import annotations


def sweep(sweep_file, out=None, *, workers: int | None = None, scheduler: str | None = None,
          client=None, quiet: bool = True, log=None, plots: bool = True) -> list[dict]:
    """Run (or resume) a sweep file, or a bundled sweep by name; returns summary.csv's rows
    as a list of dicts (point, parameters, seed, status, exit_code, metrics, wall_s,
    message).

    ``out``: the output folder (default out/<sweep name>); ``workers``: local worker
    processes (default: one per core, each PoCL thread-limited so workers x threads <=
    cores); ``scheduler``: a Dask scheduler address or scheduler file instead; ``client``:
    an existing ``dask.distributed.Client``. ``log``: where progress lines go (default:
    nowhere when ``quiet``, else stderr)."""
    import sys

    from streamsim.sweeps.execute import run_sweep
    if log is None:
        def log(msg):
            if not quiet:
                print(msg, file=sys.stderr, flush=True)
    return run_sweep(sweep_file, out, workers=workers, scheduler=scheduler, client=client,
                     quiet=quiet, log=log, plots=plots)


__all__ = ["sweep"]
