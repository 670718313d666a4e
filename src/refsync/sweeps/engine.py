"""Running a sweep: tasks on Dask distributed (a local cluster or an existing scheduler),
results into a resumable store, combined into a :class:`SweepResult`.

Each chunk runs :func:`run_chunk` on a worker: one call of
:func:`refsync.analysis.prevalence.estimate_prevalence` for its trajectories (the task's seed,
``seed_offset`` = the chunk's first trajectory). The worker returns the per-trajectory values
and the dwell-time samples; the process that runs the sweep (the Dask client) writes them to
the store as they arrive, so workers need no access to the store's file system. A task's f and
confidence interval are computed from the per-trajectory values of all its chunks, with the
same function :func:`estimate_prevalence` uses, so they do not depend on the chunking.

Where the chunks run:

* ``scheduler="tcp://HOST:PORT"``: an existing Dask scheduler (``dask scheduler`` and
  ``dask worker``); every chunk runs the kernel on ``threads`` threads (default 1: the
  workers' threads are the parallelism).
* by default (``workers`` not given): a ``distributed.LocalCluster(processes=False)`` with one
  single-threaded worker inside this process, each chunk on ``threads`` kernel threads
  (default all cores). The worker shares this process's imports and loaded numba kernels
  (a worker process pays about 2 s of them again, docs/performance.md); on Ctrl-C its running
  chunk is abandoned, not waited for;
* ``workers`` > 1: a ``distributed.LocalCluster`` of that many single-threaded worker
  processes on 127.0.0.1, each chunk on ``threads`` kernel threads (default cores // workers);
* ``workers=1``, or a single chunk left to run: in this process without Dask, on ``threads``
  kernel threads (default all cores).

Dask reruns the chunks of a worker that dies (up to ``distributed.scheduler.allowed-failures``
times); chunks are pure functions of their inputs, so a rerun gives the same numbers.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import logging
import math
import os
import socket
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__, interrupt
from ..errors import InputError, RefsyncError, SimulationError
from .grid import Chunk, SweepSpec, chunk_ranges, sweep_spec
from .store import SweepStore, read_log

DWELL_ARRAYS = ("sync_s", "desync_s", "sync_peaks", "desync_peaks", "censored_sync_s",
                "censored_desync_s")
CONFIDENCE = 0.95
CI_METHOD = "t"
DEFAULT_CONNECT_TIMEOUT_S = 5.0
WORKER_LOG = "workers.log"  # in the store: what local worker processes print on stderr


class SweepError(SimulationError):
    """A sweep failed at run time (a chunk raised, or the cluster lost it repeatedly)."""


# -- the work of one chunk (runs on a worker) --------------------------------------------------
@functools.lru_cache(maxsize=64)
def _references(plant, metric: str):
    """Orbit, peak levels and overlap reference of a plant (None where it has none, for the
    orbit-free metrics): computed once per worker process (they cost ~0.1 s, far more than a
    small chunk's simulation)."""
    from ..analysis.prevalence import reference_context
    return reference_context(plant, metric)


def _kernel_threads(threads):
    import numba
    if threads is None:
        return None
    return max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))


def run_chunk(job: dict) -> dict:
    """Estimate the prevalence on one chunk of trajectories; a plain dict for the store.

    ``job`` holds ``plant``, ``noise``, ``n`` (ignored: ``stop - start`` trajectories run),
    ``t_end`` (s), ``burn_in`` (s), ``metric``, ``seed`` (the task's), ``start``, ``stop``,
    ``threads``, ``name``, ``task_id`` and ``coords``.
    """
    from ..analysis.prevalence import estimate_prevalence
    started = time.perf_counter()
    plant, metric = job["plant"], job["metric"]
    if _is_cost_metric(metric):
        return _run_cost_chunk(job, started)
    orbit, levels, ref = _references(plant, metric)
    res = estimate_prevalence(plant, job["noise"], n=job["stop"] - job["start"],
                              t_end=job["t_end"], seed=job["seed"], burn_in=job["burn_in"],
                              metric=metric, threads=_kernel_threads(job["threads"]),
                              seed_offset=job["start"], ci_method=CI_METHOD,
                              confidence=CONFIDENCE, orbit=orbit, levels=levels,
                              overlap_reference=ref)
    dw = res.dwell_times
    worker = None
    try:
        from distributed import get_worker
        worker = get_worker().address
    except (ImportError, ValueError):
        pass
    return {
        "name": job["name"], "task_id": job["task_id"], "coords": job["coords"],
        "start": job["start"], "stop": job["stop"], "seed": job["seed"],
        "per_trajectory": {"value": np.asarray(res.per_trajectory, dtype=float)},
        "arrays": {k: np.asarray(getattr(dw, k)) for k in DWELL_ARRAYS},
        "f": res.f, "ci_low": res.ci_low, "ci_high": res.ci_high, "dwell": res.dwell,
        "meta": {"plant": plant.to_dict(), "noise": dataclasses.asdict(job["noise"]),
                 "t_end": job["t_end"], "burn_in": job["burn_in"], "metric": metric,
                 "seed_offset": job["start"],
                 "n_sync_peaks": int(dw.n_sync_peaks), "n_desync_peaks": int(dw.n_desync_peaks),
                 "levels": res.levels, "overlap_reference": res.overlap_reference,
                 "init": res.init, "init_source": res.init_source, "base": res.base,
                 "kernel_seconds": res.kernel_seconds,
                 "seconds": time.perf_counter() - started, "host": socket.gethostname(),
                 "pid": os.getpid(), "worker": worker, "refsync": __version__,
                 "ci_method": CI_METHOD, "confidence": CONFIDENCE},
    }


def _is_cost_metric(metric: str) -> bool:
    """A cost of refsync.analysis.costs that is not also a synchronization measure of
    refsync.analysis.sync (``chi`` is both: the prevalence path computes it)."""
    from ..analysis.costs import SWEEP_METRICS
    from ..analysis.sync import METRICS
    return metric in SWEEP_METRICS and metric not in METRICS


def _run_cost_chunk(job: dict, started: float) -> dict:
    """A chunk of a sweep whose metric is a cost (refsync.analysis.costs): the per-trajectory
    values of that cost; no peaks, so the dwell-time samples are empty."""
    from ..analysis.costs import estimate_costs
    plant, metric = job["plant"], job["metric"]
    res = estimate_costs(plant, job["noise"], n=job["stop"] - job["start"], t_end=job["t_end"],
                         seed=job["seed"], burn_in=job["burn_in"],
                         threads=_kernel_threads(job["threads"]), seed_offset=job["start"],
                         ci_method=CI_METHOD, confidence=CONFIDENCE)
    values = res.per_trajectory[metric].to_numpy(float)
    return {
        "name": job["name"], "task_id": job["task_id"], "coords": job["coords"],
        "start": job["start"], "stop": job["stop"], "seed": job["seed"],
        "per_trajectory": {"value": values},
        "arrays": {k: np.zeros(0, dtype=np.int64 if k.endswith("peaks") else float)
                   for k in DWELL_ARRAYS},
        "f": res.summary[metric], "ci_low": res.summary[f"{metric}_ci_low"],
        "ci_high": res.summary[f"{metric}_ci_high"], "dwell": {},
        "meta": {"plant": plant.to_dict(), "noise": dataclasses.asdict(job["noise"]),
                 "t_end": job["t_end"], "burn_in": job["burn_in"], "metric": metric,
                 "seed_offset": job["start"], "n_sync_peaks": 0, "n_desync_peaks": 0,
                 "levels": None, "overlap_reference": None, "init": res.init,
                 "kernel_seconds": 0.0, "seconds": time.perf_counter() - started,
                 "host": socket.gethostname(), "pid": os.getpid(), "worker": None,
                 "refsync": __version__, "ci_method": CI_METHOD, "confidence": CONFIDENCE},
    }


# -- combining the chunks of a task --------------------------------------------------------------
def combine_chunks(parts: list[dict], metric: str, ci: str = CI_METHOD) -> dict:
    """A task's results from its chunks (ordered by ``start``): f and the confidence interval
    from all per-trajectory values, the dwell summaries from all dwell-time samples."""
    if _is_cost_metric(metric):
        return _combine_cost_chunks(parts, metric, ci)
    from ..analysis.prevalence import confidence_interval
    from ..analysis.sync import DwellTimes
    parts = sorted(parts, key=lambda p: p["start"])
    values = np.concatenate([np.asarray(p["per_trajectory"]["value"], dtype=float)
                             for p in parts])
    from ..analysis.sync import METRIC_UPPER
    f, lo, hi = confidence_interval(values, ci, CONFIDENCE, METRIC_UPPER.get(metric, 1.0),
                                    parts[0]["seed"])
    cat = {k: np.concatenate([np.asarray(p["arrays"][k]) for p in parts]) for k in DWELL_ARRAYS}
    n_sync = sum(int(p["meta"]["n_sync_peaks"]) for p in parts)
    n_desync = sum(int(p["meta"]["n_desync_peaks"]) for p in parts)
    dwell = DwellTimes(sync_s=cat["sync_s"].astype(float), desync_s=cat["desync_s"].astype(float),
                       sync_peaks=cat["sync_peaks"].astype(np.int64),
                       desync_peaks=cat["desync_peaks"].astype(np.int64),
                       censored_sync_s=cat["censored_sync_s"].astype(float),
                       censored_desync_s=cat["censored_desync_s"].astype(float),
                       n_sync_peaks=n_sync, n_desync_peaks=n_desync)
    return {"f": f, "ci_low": lo, "ci_high": hi, "values": values,
            "n_valid": int(np.isfinite(values).sum()), "n_peaks": n_sync + n_desync,
            "dwell": dwell.summary(), "dwell_times": dwell,
            "seconds": float(sum(p["meta"].get("seconds", 0.0) for p in parts)),
            "levels": parts[0]["meta"].get("levels"),
            "overlap_reference": parts[0]["meta"].get("overlap_reference")}


def _combine_cost_chunks(parts: list[dict], metric: str, ci: str) -> dict:
    """:func:`combine_chunks` for a cost metric: its mean and the interval ``refsync costs``
    gives (:func:`refsync.analysis.costs.summarize`); no peaks, empty dwell times."""
    from ..analysis.costs import summarize
    from ..analysis.sync import DwellTimes
    parts = sorted(parts, key=lambda p: p["start"])
    values = np.concatenate([np.asarray(p["per_trajectory"]["value"], dtype=float)
                             for p in parts])
    s = summarize(pd.DataFrame({metric: values}), ci, CONFIDENCE, parts[0]["seed"])
    none, count = np.zeros(0), np.zeros(0, dtype=np.int64)
    dwell = DwellTimes(sync_s=none, desync_s=none, sync_peaks=count, desync_peaks=count,
                       censored_sync_s=none, censored_desync_s=none, n_sync_peaks=0,
                       n_desync_peaks=0)
    return {"f": s[metric], "ci_low": s[f"{metric}_ci_low"], "ci_high": s[f"{metric}_ci_high"],
            "values": values, "n_valid": int(np.isfinite(values).sum()), "n_peaks": 0,
            "dwell": dwell.summary(), "dwell_times": dwell,
            "seconds": float(sum(p["meta"].get("seconds", 0.0) for p in parts)),
            "levels": None, "overlap_reference": None}


# -- the result ---------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """The results of a sweep, one row per task.

    Attributes
    ----------
    tasks : DataFrame, one row per task: ``task_id``, the coordinates ``plant``, ``cases``,
        ``epsilon`` (degrees C), ``clock``; ``f``, ``ci_low``, ``ci_high`` (95 % across
        trajectories, by the sweep's ``ci`` method), ``n``, ``n_valid``, ``n_peaks``,
        ``task_seed``, ``complete`` and
        the dwell-time summaries (s) as ``dwell_<name>`` columns.
    values : ``task_id -> per-trajectory values`` (the sample f and its CI come from).
    dwell_times : ``task_id -> DwellTimes`` (the dwell-time samples, s).
    manifest : the store's fingerprint (fixed parameters, grid, plant parameters).
    store : the store folder.
    computed, reused : chunks computed by this run, and chunks found complete in the store.
    """

    tasks: pd.DataFrame
    values: dict
    dwell_times: dict
    manifest: dict
    store: Path
    computed: int = 0
    reused: int = 0
    seconds: float = 0.0
    dwell: dict = field(default_factory=dict)

    def to_pandas(self) -> pd.DataFrame:
        return self.tasks.copy()

    def to_xarray(self):
        """An ``xarray.Dataset`` with dimensions ``plant``, ``cases``, ``epsilon``, ``clock``
        (and ``trajectory`` for the per-trajectory ``value``); absent grid points are NaN."""
        import xarray as xr
        dims = ["plant", "cases", "epsilon", "clock"]
        df = self.tasks.drop(columns=["task_id", "complete"]).set_index(dims)
        ds = xr.Dataset.from_dataframe(df)
        n = int(self.manifest["fixed"]["n"])
        vals = np.full(tuple(ds.sizes[d] for d in dims) + (n,), np.nan)
        index = {d: {x: i for i, x in enumerate(ds[d].values.tolist())} for d in dims}
        for _, row in self.tasks.iterrows():
            if row["task_id"] in self.values:
                at = tuple(index[d][row[d]] for d in dims)
                vals[at] = self.values[row["task_id"]]
        ds["value"] = (dims + ["trajectory"], vals)
        ds.attrs.update(_attrs(self.manifest))
        return ds

    def to_list(self) -> list[dict]:
        """One JSON-ready dict per task: coordinates, f, ci_low, ci_high, dwell summaries."""
        fixed = self.manifest["fixed"]
        out = []
        for _, r in self.tasks.iterrows():
            out.append({
                "task_id": r["task_id"], "plant": r["plant"], "cases": int(r["cases"]),
                "epsilon": float(r["epsilon"]), "clock": r["clock"], "metric": fixed["metric"],
                "f": _num(r["f"]), "ci_low": _num(r["ci_low"]), "ci_high": _num(r["ci_high"]),
                "ci": fixed.get("ci", CI_METHOD), "confidence": CONFIDENCE,
                "n": int(fixed["n"]), "n_valid": int(r["n_valid"]), "n_peaks": int(r["n_peaks"]),
                "t_end": fixed["t_end"], "burn_in": fixed["burn_in"], "seed": fixed["seed"],
                "task_seed": int(r["task_seed"]), "complete": bool(r["complete"]),
                "dwell": {k: (_num(x) if isinstance(x, float) else x)
                          for k, x in self.dwell.get(r["task_id"], {}).items()},
            })
        return out

    def plot(self, **kwargs):
        """f against eps with the CI bands (see :func:`refsync.plots.sweep.plot_sweep`)."""
        from ..plots.sweep import plot_sweep
        return plot_sweep(self, **kwargs)

    def summary_dataset(self):
        """The per-task table as an ``xarray.Dataset`` along ``task`` (what summary.nc holds)."""
        import xarray as xr
        df = self.tasks.copy()
        ds = xr.Dataset.from_dataframe(df.reset_index(drop=True).rename_axis("task"))
        n = int(self.manifest["fixed"]["n"])
        vals = np.full((len(df), n), np.nan)
        for i, tid in enumerate(df["task_id"]):
            if tid in self.values:
                vals[i] = self.values[tid]
        ds["value"] = (("task", "trajectory"), vals)
        ds["complete"] = ds["complete"].astype(np.int8)
        for name in ("plant", "clock", "task_id"):
            ds[name] = ds[name].astype(str)
        ds.attrs.update(_attrs(self.manifest))
        return ds


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _attrs(manifest: dict) -> dict:
    return {"refsync_version": __version__,
            "fixed": json.dumps(manifest["fixed"]),
            "plants": json.dumps(manifest["plants"]),
            "ci": f"{CONFIDENCE:.0%} {manifest['fixed'].get('ci', CI_METHOD)} across trajectories"}


def _result_from_store(store_path: Path, manifest: dict, tasks: list[dict], read) -> SweepResult:
    fixed = manifest["fixed"]
    rows, values, dwells, dwell_dicts = [], {}, {}, {}
    for t in tasks:
        names = [f"{t['task_id']}__{a:08d}-{b:08d}" for a, b in
                 chunk_ranges(int(fixed["n"]), fixed["chunk"])]
        parts = read(names)
        row = {"task_id": t["task_id"], "plant": t["plant"], "cases": int(t["cases"]),
               "epsilon": float(t["epsilon"]), "clock": t["clock"], "task_seed": int(t["seed"]),
               "n": int(fixed["n"])}
        if parts is None:
            row.update(f=np.nan, ci_low=np.nan, ci_high=np.nan, n_valid=0, n_peaks=0,
                       complete=False, seconds=np.nan)
        else:
            c = combine_chunks(parts, fixed["metric"], fixed.get("ci", CI_METHOD))
            row.update(f=c["f"], ci_low=c["ci_low"], ci_high=c["ci_high"], n_valid=c["n_valid"],
                       n_peaks=c["n_peaks"], complete=True, seconds=c["seconds"])
            row.update({f"dwell_{k}": x for k, x in c["dwell"].items()})
            values[t["task_id"]] = c["values"]
            dwells[t["task_id"]] = c["dwell_times"]
            dwell_dicts[t["task_id"]] = c["dwell"]
        rows.append(row)
    df = pd.DataFrame(rows)
    for col in [c for c in df.columns if c.startswith("dwell_")]:
        df[col] = df[col].astype(float)
    return SweepResult(tasks=df, values=values, dwell_times=dwells, manifest=manifest,
                       store=Path(store_path), dwell=dwell_dicts)


def load_sweep(store) -> SweepResult:
    """The results in a store folder (read-only; tasks not yet complete have NaN and
    ``complete`` False)."""
    path = Path(store)
    mpath = path / "manifest.json"
    if not mpath.exists():
        raise InputError(f"--store: {str(path)!r} has no manifest.json; allowed: a sweep store "
                         "made by refsync sweep")
    manifest = SweepStore._read_manifest(mpath, "--store")
    store = SweepStore(path, manifest, None)

    def read(names):
        if not all(store.is_complete(n) for n in names):
            return None
        return [store.read_chunk(n) for n in names]
    return _result_from_store(path, manifest, manifest["tasks"], read)


# -- running ------------------------------------------------------------------------------------
def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _job(spec: SweepSpec, chunk: Chunk, threads) -> dict:
    t = chunk.task
    return {"plant": spec.plant(t.plant, t.cases), "noise": spec.noise(t), "t_end": spec.t_end,
            "burn_in": spec.burn_in, "metric": spec.metric, "seed": t.seed, "start": chunk.start,
            "stop": chunk.stop, "threads": threads, "name": chunk.name, "task_id": t.task_id,
            "coords": t.coords()}


def _connect(address: str, timeout: float, source: str):
    """A ``distributed.Client`` of the scheduler at ``address``, or InputError if it does not
    answer within ``timeout`` seconds."""
    import dask
    from distributed import Client
    if not isinstance(address, str) or not address.strip():
        raise InputError(f"{source}: {address!r} is empty; allowed: a Dask scheduler address "
                         "such as tcp://127.0.0.1:8786")
    address = address.strip()
    if "://" not in address:
        address = "tcp://" + address
    allowed = "the address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786"
    try:
        with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
            return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"{source}: {address!r} does not answer within {timeout:g} s "
                         f"({type(exc).__name__}); allowed: {allowed}") from None
    except (ValueError, TypeError) as exc:
        raise InputError(f"{source}: {address!r} is malformed ({exc}); allowed: {allowed}") \
            from None


def _local_cluster(n_workers: int, log_path: Path, processes: bool = True):
    """A local cluster whose worker processes write their stderr to ``log_path``; with
    ``processes=False`` one worker inside this process (one thread: each chunk runs the
    kernel on all cores), which pays no second round of imports and numba cache loads.

    A Ctrl-C at a terminal reaches the whole process group, worker processes included: they
    ignore SIGINT once started (:mod:`refsync.sweeps._worker_setup`), and one that gets it
    while it starts writes its traceback to the log (they inherit the file descriptor 2
    they are started with), while this process keeps the terminal, handles the Ctrl-C and
    stops them. A Ctrl-C while the cluster starts is
    held back until it is up (an interrupted start leaves atexit errors behind).
    """
    from distributed import Client, LocalCluster
    with interrupt.sigint_deferred(raise_after=True), _stderr_to(log_path):
        if processes:
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None,
                                   silence_logs=logging.CRITICAL,
                                   preload=["refsync.sweeps._worker_setup"])
        else:
            cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                   dashboard_address=None, silence_logs=logging.CRITICAL)
        try:
            client = Client(cluster, set_as_default=False)
        except BaseException:
            cluster.close()
            raise
    return cluster, client


def _abandon_in_process(cluster, client) -> None:
    """Ctrl-C with an in-process worker busy: the process is about to exit with the
    interrupt's one line; close the cluster without waiting for the chunk its thread runs
    (the thread is a daemon: the process's exit ends it)."""
    with contextlib.suppress(Exception):
        client.close(timeout=1)
    with contextlib.suppress(Exception):
        for worker in list(cluster.workers.values()):
            cluster.sync(worker.close, executor_wait=False, timeout=1)
        cluster.close(timeout=1)


def _stop_local_workers(cluster) -> None:
    """SIGTERM the local worker processes: on Ctrl-C the chunks they run are given up, and a
    graceful close would wait for them (minutes for a long chunk)."""
    import signal
    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(getattr(getattr(nanny, "process", None), "process", None), "pid", None)
        if pid:
            try:
                os.kill(pid, signal.SIGTERM)
            except OSError:
                pass


@contextlib.contextmanager
def _stderr_to(path: Path):
    """Point file descriptor 2 at ``path`` (appending) while the body runs."""
    sys.stderr.flush()
    saved = os.dup(2)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.dup2(fd, 2)
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        os.close(fd)


def _progress_bar(total: int, done: int, enabled: bool, unit: str):
    """tqdm bar on stderr; chunks already in the store count as done but not in the rate (ETA)."""
    from tqdm import tqdm
    return tqdm(total=total, initial=done, disable=not enabled, unit=unit, desc="sweep",
                file=sys.stderr, dynamic_ncols=True, smoothing=0.1, leave=False)


def run_sweep(spec: SweepSpec | None = None, *, store, scheduler: str | None = None,
              workers: int | None = None, threads: int | None = None, progress: bool | None = None,
              extend: bool = False, connect_timeout: float = DEFAULT_CONNECT_TIMEOUT_S,
              sources: dict | None = None, **grid) -> SweepResult:
    """Run (or resume) a sweep into the store folder ``store``.

    Parameters
    ----------
    spec : a :class:`~refsync.sweeps.grid.SweepSpec`; or pass the keyword arguments of
        :func:`~refsync.sweeps.grid.sweep_spec` (``plants``, ``epsilon``, ``cases``,
        ``clocks``, ``n``, ``t_end``, ``seed``, ``burn_in``, ``metric``, ``method``, ``dt``,
        ``chunk``) as ``**grid``.
    store : folder of the result store; created if absent; an existing store is resumed (its
        complete chunks are not recomputed) when it was made with the same sweep, and refused
        (:class:`InputError`, the folder left untouched) otherwise.
    scheduler : address of a running Dask scheduler (``tcp://HOST:PORT``); default: run locally.
    workers : local worker processes (default: one Dask worker inside this process, each
        chunk on all cores; 1 runs in this process without Dask).
    threads : kernel threads per chunk (default: see the module docstring).
    progress : progress bar with an ETA on stderr (default: when stderr is a terminal).
    extend : accept a store made with the same fixed parameters and another grid, adding the
        new grid points to it.
    connect_timeout : s, how long to wait for the scheduler to answer.
    sources : names for error messages (``"store"``, ``"scheduler"``, ``"workers"``,
        ``"threads"``, and those of :func:`sweep_spec`).

    Returns
    -------
    SweepResult (the tasks of this sweep's grid).
    """
    from .. import validation as v
    src = {"store": "argument store", "scheduler": "argument scheduler",
           "workers": "argument workers", "threads": "argument threads"}
    src.update(sources or {})
    if spec is None:
        spec = sweep_spec(sources=sources, **grid)
    elif grid:
        raise TypeError("pass either spec or the grid keywords, not both")
    if workers is not None:
        workers = v.as_int(workers, src["workers"], 1, 4096)
    if threads is not None:
        threads = v.as_int(threads, src["threads"], 1, 4096)
    connect_timeout = v.in_range(connect_timeout, "argument connect_timeout", 0.0, 3600.0,
                                 lo_open=True)
    progress = sys.stderr.isatty() if progress is None else bool(progress)

    def finish(st, computed, n_chunks, n_todo, started):
        task_rows = [{"task_id": t.task_id, **t.coords(), "seed": t.seed} for t in spec.tasks()]

        def read(names):
            return [st.read_chunk(n) for n in names]
        result = _result_from_store(st.path, st.manifest, task_rows, read)
        result.computed, result.reused = computed, n_chunks - n_todo
        result.seconds = time.perf_counter() - started
        if {t["task_id"] for t in st.manifest["tasks"]} == set(result.tasks["task_id"]):
            st.write_summary(result.summary_dataset())
        return result
    return run_tasks(spec, store=store, runner=run_chunk, job=_job, finish=finish,
                     scheduler=scheduler, workers=workers, threads=threads, progress=progress,
                     extend=extend, connect_timeout=connect_timeout, src=src)


def run_tasks(spec, *, store, runner, job, finish, scheduler=None, workers=None, threads=None,
              progress=False, extend=False, connect_timeout=DEFAULT_CONNECT_TIMEOUT_S,
              src=None):
    """The engine under every kind of task (prevalence sweeps, design rows): open (or resume)
    the store for ``spec``, run the chunks that are not complete there as
    ``runner(job(spec, chunk, kernel_threads))`` (locally or on the Dask scheduler), write each
    result as it arrives, and return ``finish(store, computed, n_chunks, n_todo, started)``,
    called while the store is still locked.

    ``spec`` provides ``tasks()`` (each with ``task_id``, ``coords()`` and ``seed``),
    ``chunks(task)`` (each with ``name``) and the fingerprint methods the store checks
    (``fixed()``, ``grid()``, ``plant_parameters()``); ``runner`` must be importable on the
    workers (a module-level function)."""
    src = {"store": "argument store", "scheduler": "argument scheduler", **(src or {})}
    client = cluster = None
    if scheduler is not None:
        # Connect before touching the store: a dead address leaves it as it was.
        client = _connect(scheduler, connect_timeout, src["scheduler"])
    started = time.perf_counter()
    try:
        st = SweepStore.open(store, spec, extend=extend, source=src["store"])
    except BaseException:
        if client is not None:
            client.close()
        raise
    run_id = uuid.uuid4().hex[:12]
    computed = 0
    chunks: list = []
    in_process = False    # the local cluster's worker is a thread of this process
    abandoned = False     # Ctrl-C with such a worker: its running chunk is not waited for
    try:
        chunks = [c for t in spec.tasks() for c in spec.chunks(t)]
        todo = [c for c in chunks if not st.is_complete(c.name)]
        st.log("run-start", run=run_id, chunks=len(chunks), todo=len(todo),
               scheduler=scheduler, workers=workers, threads=threads)
        unit = "chunk" if getattr(spec, "chunk", 0) else "task"
        if todo:
            if client is None and workers is None and len(todo) > 1:
                # The default: one Dask worker in this process, each chunk on all cores.
                cluster, client = _local_cluster(1, st.path / WORKER_LOG, processes=False)
                in_process = True
                kthreads = threads or _cores()
            elif client is None:
                n_workers = min(workers or _cores(), len(todo))
                if n_workers > 1:
                    cluster, client = _local_cluster(n_workers, st.path / WORKER_LOG)
                    kthreads = threads or max(1, _cores() // n_workers)
                else:
                    kthreads = threads
            else:
                kthreads = threads or 1
            with _progress_bar(len(chunks), len(chunks) - len(todo), progress, unit) as bar:
                for result in _execute(client, [job(spec, c, kthreads) for c in todo], run_id,
                                       runner):
                    # A KeyboardInterrupt inside netCDF4/xarray can leave their lock held
                    # (the next write then hangs): the write finishes first.
                    with interrupt.sigint_deferred(raise_after=True):
                        st.write_chunk(result)
                        st.log("chunk", run=run_id, name=result["name"],
                               worker=result["meta"].get("worker"),
                               seconds=result["meta"].get("seconds"))
                    computed += 1
                    bar.update(1)
                    if interrupt.requested():  # a library swallowed the KeyboardInterrupt
                        raise KeyboardInterrupt
            if interrupt.requested():
                raise KeyboardInterrupt
        out = finish(st, computed, len(chunks), len(todo), started)
        st.log("run-end", run=run_id, computed=computed,
               seconds=time.perf_counter() - started)
        return out
    except KeyboardInterrupt:
        with interrupt.sigint_deferred():
            if cluster is not None:
                # Stopping workers under a live scheduler makes Dask log closed comms:
                # the run is over, and its one line says so.
                logging.disable(logging.CRITICAL)
                _stop_local_workers(cluster)
                abandoned = in_process
            done = sum(st.is_complete(c.name) for c in chunks)
            st.log("run-interrupted", run=run_id, computed=computed, complete=done)
        raise interrupt.Interrupted(
            f"aborted; {done} of {len(chunks)} chunks are in the store {st.path}, rerun the "
            "same command to resume") from None
    finally:
        with interrupt.sigint_deferred():
            if abandoned:
                # A thread cannot be stopped, and closing the cluster would wait for the chunk
                # it runs (minutes for a long one): leave it to the process's exit.
                _abandon_in_process(cluster, client)
            else:
                if client is not None:
                    client.close()
                if cluster is not None:
                    cluster.close()
            st.close()


def _execute(client, jobs: list[dict], run_id: str, runner=None):
    """Yield each job's result (``runner(job)``, default :func:`run_chunk`) as it completes
    (in this process when ``client`` is None)."""
    runner = runner or run_chunk
    if client is None:
        for job in jobs:
            try:
                yield runner(job)
            except RefsyncError:
                raise
            except Exception as exc:
                raise SweepError(f"chunk {job['name']} failed: {type(exc).__name__}: {exc}") \
                    from exc
        return
    from distributed import as_completed
    futures = [client.submit(runner, job, key=f"refsync-sweep-{run_id}-{job['name']}",
                             pure=False) for job in jobs]
    names = {f.key: job["name"] for f, job in zip(futures, jobs)}
    try:
        for fut in as_completed(futures, loop=client.loop):
            if fut.status == "error":
                exc = fut.exception()
                if isinstance(exc, RefsyncError):
                    raise exc
                raise SweepError(f"chunk {names[fut.key]} failed: {type(exc).__name__}: "
                                 f"{str(exc).splitlines()[0] if str(exc) else ''}")
            if fut.status == "cancelled":
                raise SweepError(f"chunk {names[fut.key]} was cancelled by the scheduler")
            yield fut.result()
            fut.release()
    finally:
        client.cancel([f for f in futures if not f.done()])


__all__ = ["run_sweep", "run_tasks", "load_sweep", "SweepResult", "SweepError", "run_chunk",
           "combine_chunks", "read_log"]
