"""Running a sweep on Dask distributed: one task per point, each an ordinary run.

Layout of the output folder DIR::

    DIR/sweep.toml              the sweep file as run
    DIR/points/<id>.toml        each point's resolved scene (what `streamsim run` reads)
    DIR/points/<id>.json        each point's record: status, exit code, message, wall time
    DIR/<id>/                   each point's run folder (run.json, final.npz, snapshots/, ...)
    DIR/summary.csv             one row per point; DIR/plots/<metric>.png

Workers. Without ``--scheduler`` the sweep starts a ``LocalCluster`` on 127.0.0.1
(worker processes, one thread each, no dashboard) and closes it at the end.
Each point runs PoCL's CPU device, which starts one thread per compute unit;
``N`` workers each running a point with every core would oversubscribe the
machine N-fold. So each worker process gets ``POCL_MAX_PTHREAD_COUNT`` (PoCL's
name up to 3.0, still read) and ``POCL_CPU_MAX_CU_COUNT`` (its name since) set
to ``cores // N``: N x threads <= cores. The default is N = cores (one PoCL
thread each): sweep points are small runs whose fixed costs (Python, building
or loading kernels, fsynced output files) are serial, so points in parallel
scale where one point's threads do not; a sweep of large scenes is better run
with ``--workers 1`` (every core for one point). More workers than cores is
refused. A task also holds a per-process lock, so a worker started with
several threads still runs one point at a time.

Faults. A point whose run raises a streamsim error (bad value: exit 2; NaN:
exit 3) is recorded ``failed`` with its message while the others go on. A
worker that dies mid-point (killed, out of memory) is replaced by its nanny
and Dask reschedules the task (up to ``distributed.scheduler.allowed-failures``
deaths, 3 by default); the task first clears the point's folder, so the rerun
is a fresh, complete run. An unexpected exception is retried once; a point
that still has no result is recorded ``error`` and is run again next time.

Resume. A rerun resolves the points again (same scene, same id) and skips every
point whose record says ``finished`` (with its final.npz) or ``failed``.
"""
from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import socket
import threading
import time
import uuid
from pathlib import Path

from streamsim.errors import DeviceError, SceneError, StreamsimError
from streamsim.run.outputs import atomic_write_text, read_json, write_json

POINTS = "points"
PLOTS = "plots"
DONE = ("finished", "failed")
TASK_RETRIES = 1
_ONE_POINT_AT_A_TIME = threading.Lock()


class SweepBusy(StreamsimError):
    """Another sweep holds the output folder."""
    exit_code = 2


# --- worker sizing ---------------------------------------------------------------------------
def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:            # not Linux
        return os.cpu_count() or 1


def worker_layout(workers: int | None, cores: int) -> tuple[int, int]:
    """(worker processes, PoCL threads each) with workers x threads <= cores."""
    n = cores if workers is None else workers
    if n < 1:
        raise SceneError(f"--workers: must be >= 1, got {n}")
    if n > cores:
        raise SceneError(f"--workers: {n} workers would oversubscribe the {cores} cores of "
                         f"this machine (each runs PoCL with at least one thread); use at "
                         f"most {cores}")
    return n, max(1, cores // n)


def worker_env(threads: int) -> dict:
    """The environment of each worker process: PoCL's thread count under both its names."""
    return {"POCL_MAX_PTHREAD_COUNT": str(threads), "POCL_CPU_MAX_CU_COUNT": str(threads)}


# --- the task --------------------------------------------------------------------------------
def plain_command(task: dict) -> str:
    """The `streamsim run` of this point's resolved scene, which gives the same results."""
    o = task["options"]
    words = ["streamsim", "run", task["scene_file"], "--out", "DIR"]
    if o.get("backend", "opencl") != "opencl":
        words += ["--backend", o["backend"]]
    if o.get("device"):
        words += ["--device", o["device"]]
    if o.get("steps") is not None:
        words += ["--steps", str(o["steps"])]
    if o.get("allow_unstable"):
        words.append("--allow-unstable")
    return " ".join(words)


def run_point(task: dict) -> dict:
    """Run one point into ``out/<id>/`` with the ordinary runner; write and return its
    record. A streamsim error is the point's recorded failure; anything else raises (Dask
    retries the task)."""
    from streamsim.run.runner import RunOptions, run_scene
    with _ONE_POINT_AT_A_TIME:
        out = Path(task["out"])
        run_dir = out / task["id"]
        messages = []
        started = time.time()
        t0 = time.perf_counter()
        try:
            # force: an interrupted earlier try of this point is cleared under the run
            # folder's lock (streamsim/run/folder.py), so the rerun is a clean run
            run_scene(task["scene_file"], run_dir, RunOptions(**task["options"], force=True),
                      quiet=True, log=messages.append)
            status, code, message = "finished", 0, ""
        except StreamsimError as exc:
            # the machine, not the point (a device or memory refusal, a held lock, a full
            # disk): "error", which a rerun tries again; the rest fail for good
            environmental = isinstance(exc, DeviceError) or any(
                s in str(exc) for s in ("another streamsim run", "GiB of host memory",
                                        "GiB free there"))
            status = "error" if environmental else "failed"
            code, message = exc.exit_code, str(exc)
        record = {"id": task["id"], "status": status, "exit_code": code, "message": message,
                  "wall_s": time.perf_counter() - t0, "started": started,
                  "values": task["values"], "seed": task["seed"],
                  "worker": {"host": socket.gethostname(), "pid": os.getpid(),
                             "pocl_threads": os.environ.get("POCL_MAX_PTHREAD_COUNT")
                             or os.environ.get("POCL_CPU_MAX_CU_COUNT")},
                  "log": messages, "plain_run": plain_command(task)}
        write_json(out / POINTS / f"{task['id']}.json", record)
        return record


# --- the client side -------------------------------------------------------------------------
@contextlib.contextmanager
def _lock(out: Path):
    """One sweep at a time per output folder (an OS file lock held while it runs)."""
    path = out / ".sweep.lock"
    with open(path, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepBusy(f"{out}: another sweep is running into this folder") from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@contextlib.contextmanager
def dask_client(workers=None, scheduler=None, client=None, log=print):
    """A dask.distributed Client: the one given; one connected to ``scheduler`` (an
    address, or a scheduler file as written by `dask scheduler --scheduler-file`); or a
    LocalCluster on 127.0.0.1 sized by ``worker_layout``, closed at the end."""
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster
    if scheduler is not None:
        if workers is not None:
            raise SceneError("--workers: the cluster at --scheduler has its own workers")
        kw = {"scheduler_file": scheduler} if Path(scheduler).is_file() else \
            {"address": scheduler}
        try:
            c = Client(timeout="20s", **kw)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SceneError(f"--scheduler: cannot connect to {scheduler}: "
                             f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                             ) from None
        with c:
            n = len(c.scheduler_info().get("workers", {}))
            log(f"sweep: scheduler {c.scheduler.address}, {n} worker(s) now")
            yield c
        return
    cores = usable_cores()
    n, threads = worker_layout(workers, cores)
    log(f"sweep: {n} local worker(s) x {threads} PoCL thread(s) on {cores} cores")
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.ERROR, memory_limit=0,
                      env=worker_env(threads)) as cluster, Client(cluster) as c:
        yield c


def _record_done(out: Path, pid: str) -> dict | None:
    """The stored record of a point that needs no rerun, else None."""
    path = out / POINTS / f"{pid}.json"
    try:
        rec = read_json(path)
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("id") != pid or rec.get("status") not in DONE:
        return None
    if rec["status"] == "finished" and not (out / pid / "final.npz").is_file():
        return None
    return rec


def _write_if_changed(path: Path, text: str) -> None:
    try:
        if path.read_text(encoding="utf-8") == text:
            return
    except OSError:
        pass
    atomic_write_text(path, text)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def run_sweep(sweep_file, out=None, workers=None, scheduler=None, client=None,
              quiet: bool = True, log=print, plots: bool = True,
              timings: dict | None = None) -> list[dict]:
    """Run (or resume) a sweep; returns the summary rows (a list of dicts). ``timings``,
    if given, receives the seconds of each phase (resolve, cluster start, points,
    summary, plots; the scale benchmark reads them)."""
    from streamsim.sweeps.spec import load_sweep, resolve_points, scene_toml
    from streamsim.sweeps.summary import plot_metrics, write_summary

    clock = {} if timings is None else timings
    t0 = time.perf_counter()
    if quiet:
        def log(msg):
            pass
    sweep = load_sweep(sweep_file)
    out = Path(out) if out is not None else Path("out") / sweep.name
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out: {out} is not a folder")
    try:
        (out / POINTS).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SceneError(f"--out: cannot make {out}: {exc.strerror}") from None
    with _lock(out):
        points = resolve_points(sweep)
        _write_if_changed(out / "sweep.toml", Path(sweep.path).read_text(encoding="utf-8"))
        records, todo = {}, {}
        for p in points:
            _write_if_changed(out / POINTS / f"{p.id}.toml", scene_toml(p.data))
            if p.error:
                rec = {"id": p.id, "status": "failed", "exit_code": 2, "message": p.error,
                       "wall_s": 0.0, "values": p.values, "seed": p.seed}
                write_json(out / POINTS / f"{p.id}.json", rec)
                records[p.id] = rec
            elif (rec := _record_done(out, p.id)) is not None:
                records[p.id] = rec
            else:
                todo.setdefault(p.id, p)
        done = len({p.id for p in points}) - len(todo)
        clock["resolve_s"] = time.perf_counter() - t0
        log(f"sweep {sweep.name}: {len(points)} points, {done} already done, {len(todo)} to "
            f"run -> {out}")
        if todo:
            t1 = time.perf_counter()
            with dask_client(workers, scheduler, client, log) as c:
                t2 = time.perf_counter()
                clock["cluster_start_s"] = t2 - t1
                records.update(_execute(c, out, list(todo.values()), done, quiet, log))
                clock["points_s"] = time.perf_counter() - t2
                t1 = time.perf_counter()
            clock["cluster_close_s"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        rows = summary_rows(sweep, points, records, out)
        columns = summary_columns(sweep)
        write_summary(out / "summary.csv", columns, rows)
        clock["summary_s"] = time.perf_counter() - t1
        if plots:
            t1 = time.perf_counter()
            plot_metrics(sweep, rows, out / PLOTS)
            clock["plots_s"] = time.perf_counter() - t1
        clock["ran"] = len(todo)
        clock["total_s"] = time.perf_counter() - t0
    counts = {s: sum(r["status"] == s for r in rows) for s in ("finished", "failed", "error")}
    log(f"sweep {sweep.name}: {counts['finished']} finished, {counts['failed']} failed, "
        f"{counts['error']} error -> {out / 'summary.csv'}")
    return rows


def _execute(c, out: Path, todo: list, done: int, quiet: bool, log) -> dict:
    from distributed import as_completed

    from streamsim.run.progress import Progress
    from streamsim.sweeps.spec import describe_values
    tag = uuid.uuid4().hex[:8]        # keys unique to this call, on a long-lived cluster too
    futures = {}
    for p in todo:
        task = {"id": p.id, "out": str(out.resolve()),
                "scene_file": str((out / POINTS / f"{p.id}.toml").resolve()),
                "options": p.options, "values": p.values, "seed": p.seed}
        fut = c.submit(run_point, task, key=f"streamsim-point-{p.id}-{tag}", pure=False,
                       retries=TASK_RETRIES)
        futures[fut] = p
    progress = Progress(done + len(todo), done, quiet, log, unit="point")
    records = {}
    try:
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a bug: the point's error
                rec = {"id": p.id, "status": "error", "exit_code": 1, "message": _one_line(exc),
                       "wall_s": None, "values": p.values, "seed": p.seed}
                write_json(out / POINTS / f"{p.id}.json", rec)
            records[p.id] = rec
            progress.update(1, last=f"{p.id} {rec['status']}")
            if rec["status"] != "finished" and not quiet:
                log(f"point {p.id} ({describe_values(p.values)}): {rec['status']}: "
                    f"{rec['message']}")
    finally:
        progress.close()
        for fut in futures:
            fut.release()
    return records


def summary_columns(sweep) -> list[str]:
    return (["point", *sweep.parameters, "seed", "status", "exit_code"]
            + [m.column for m in sweep.metrics] + ["wall_s", "message"])


def summary_rows(sweep, points, records, out: Path) -> list[dict]:
    from streamsim.sweeps.metrics import compute
    rows, cache = [], {}
    for p in points:
        rec = records.get(p.id) or {"status": "error", "exit_code": 1,
                                    "message": "no record", "wall_s": None}
        row = {"point": p.id, **p.values, "seed": p.seed, "status": rec["status"],
               "exit_code": rec.get("exit_code")}
        notes = [rec.get("message") or ""]
        metrics = {m.column: None for m in sweep.metrics}
        if rec["status"] == "finished" and sweep.metrics:
            if p.id not in cache:
                try:
                    cache[p.id] = compute(sweep.metrics, p.scene, out / p.id)
                except (OSError, KeyError, ValueError) as exc:
                    cache[p.id] = (metrics, [f"metrics: {_one_line(exc)}"])
            metrics, more = cache[p.id]
            notes += more
        row.update(metrics)
        row["wall_s"] = rec.get("wall_s")
        row["message"] = "; ".join(n for n in notes if n)
        rows.append(row)
    return rows
