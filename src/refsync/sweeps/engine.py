"""Running a sweep: tasks on threads of this process or on Dask distributed (a local cluster
or an existing scheduler), results into a resumable store, combined into a
:class:`SweepResult`.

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
* by default (``workers`` not given): threads of this process, without Dask
  (:class:`ChunkThreads`): cores // ``threads`` of them (default one per core, each chunk on
  one kernel thread; the last chunk on all cores, so that the thread that finds no chunk
  left lends its core), each running the next chunk not yet taken, while this thread writes
  the results (and computes each chunk's confidence interval, :func:`chunk_interval`). They
  share this process's imports and loaded numba kernels (a worker process pays about 2 s of
  them again, docs/performance.md), nothing is imported for Dask, and one
  chunk's Python (setting up, reducing) overlaps the other chunks' kernels; on Ctrl-C their
  running chunks are abandoned, not waited for;
* ``workers`` > 1: a ``distributed.LocalCluster`` of that many single-threaded worker
  processes on 127.0.0.1, each chunk on ``threads`` kernel threads (default cores // workers);
* ``workers=1``, or a single chunk left to run: in this process without Dask, on ``threads``
  kernel threads (default all cores).

Dask reruns the chunks of a worker that dies (up to ``distributed.scheduler.allowed-failures``
times); chunks are pure functions of their inputs, so a rerun gives the same numbers.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import contextlib
import dataclasses
import functools
import json
import logging
import math
import os
import queue
import socket
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__, interrupt
from ..errors import InputError, RefsyncError, SimulationError
from .grid import Chunk, SweepSpec, chunk_ranges, sweep_spec
from .store import SweepStore, read_log

if TYPE_CHECKING:  # pandas takes 0.35 to 0.5 s to import: loaded where a table is built
    import pandas as pd

DWELL_ARRAYS = ("sync_s", "desync_s", "sync_peaks", "desync_peaks", "censored_sync_s",
                "censored_desync_s")
CONFIDENCE = 0.95
CI_METHOD = "t"
DEFAULT_CONNECT_TIMEOUT_S = 5.0
WORKER_LOG = "workers.log"  # in the store: what local worker processes print on stderr


class SweepError(SimulationError):
    """A sweep failed at run time (a chunk raised, or the cluster lost it repeatedly)."""


# -- the work of one chunk (runs on a worker) --------------------------------------------------
_REFERENCES_LOCK = threading.Lock()


def _references(plant, metric: str):
    """Orbit, peak levels and overlap reference of a plant (None where it has none, for the
    orbit-free metrics): computed once per worker process (they cost ~0.1 s, far more than a
    small chunk's simulation); under a lock, so that chunk threads starting together compute
    them once."""
    with _REFERENCES_LOCK:
        return _cached_references(plant, metric)


@functools.lru_cache(maxsize=64)
def _cached_references(plant, metric: str):
    from ..analysis.prevalence import reference_context
    return reference_context(plant, metric)


def _dask_worker() -> str | None:
    """The address of the Dask worker running this chunk, None outside one (distributed is
    not imported for the question: the in-process chunk threads never load it)."""
    if "distributed" not in sys.modules:
        return None
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return None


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
    started, started_at = time.perf_counter(), time.time()
    plant, metric = job["plant"], job["metric"]
    if _is_cost_metric(metric):
        return _run_cost_chunk(job, started)
    orbit, levels, ref = _references(plant, metric)
    res = estimate_prevalence(plant, job["noise"], n=job["stop"] - job["start"],
                              t_end=job["t_end"], seed=job["seed"], burn_in=job["burn_in"],
                              metric=metric, threads=_kernel_threads(job["threads"]),
                              seed_offset=job["start"], ci_method=CI_METHOD,
                              confidence=CONFIDENCE, orbit=orbit, levels=levels,
                              overlap_reference=ref, interval=False)
    dw = res.dwell_times
    worker = _dask_worker()
    return {
        "name": job["name"], "task_id": job["task_id"], "coords": job["coords"],
        "start": job["start"], "stop": job["stop"], "seed": job["seed"],
        "per_trajectory": {"value": np.asarray(res.per_trajectory, dtype=float)},
        "arrays": {k: np.asarray(getattr(dw, k)) for k in DWELL_ARRAYS},
        # the interval: chunk_interval, where the result is written
        "f": res.f, "ci_low": None, "ci_high": None, "dwell": res.dwell,
        "meta": {"plant": plant.to_dict(), "noise": dataclasses.asdict(job["noise"]),
                 "t_end": job["t_end"], "burn_in": job["burn_in"], "metric": metric,
                 "seed_offset": job["start"],
                 "n_sync_peaks": int(dw.n_sync_peaks), "n_desync_peaks": int(dw.n_desync_peaks),
                 "levels": res.levels, "overlap_reference": res.overlap_reference,
                 "init": res.init, "init_source": res.init_source, "base": res.base,
                 "kernel_seconds": res.kernel_seconds, "started_at": started_at,
                 "seconds": time.perf_counter() - started, "host": socket.gethostname(),
                 "pid": os.getpid(), "worker": worker, "refsync": __version__,
                 "ci_method": CI_METHOD, "confidence": CONFIDENCE},
    }


def chunk_interval(result: dict) -> dict:
    """Fill in a prevalence chunk's own confidence interval (``ci_low``, ``ci_high``, None
    from :func:`run_chunk`) from its per-trajectory values, as estimate_prevalence would.

    Why here and not in the chunk: the run's first interval imports scipy.special (0.15 s on
    2 cores); in a chunk thread both chunk threads wait for it (Python's import lock) with
    their cores idle, in the thread that writes the results (:func:`run_tasks`) it runs
    beside the kernels."""
    if result.get("ci_low", 0.0) is not None:
        return result  # a cost chunk, or complete already
    from ..analysis.prevalence import confidence_interval
    from ..analysis.sync import METRIC_UPPER
    f, lo, hi = confidence_interval(result["per_trajectory"]["value"], CI_METHOD, CONFIDENCE,
                                    METRIC_UPPER[result["meta"]["metric"]], result["seed"])
    return {**result, "f": f, "ci_low": lo, "ci_high": hi}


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
    n_sync = sum(int(p["meta"]["n_sync_peaks"]) for p in parts)
    n_desync = sum(int(p["meta"]["n_desync_peaks"]) for p in parts)
    dwell = DwellTimes.concatenate([p["arrays"] for p in parts], n_sync, n_desync)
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
    import pandas as pd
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
        the dwell-time summaries (s) as ``dwell_<name>`` columns. Built from ``rows`` when
        first read: a sweep that only writes its store and prints its summary never imports
        pandas (0.35 to 0.5 s).
    rows : the same, one dict per task.
    values : ``task_id -> per-trajectory values`` (the sample f and its CI come from).
    dwell_times : ``task_id -> DwellTimes`` (the dwell-time samples, s).
    manifest : the store's fingerprint (fixed parameters, grid, plant parameters).
    store : the store folder.
    computed, reused : chunks computed by this run, and chunks found complete in the store.
    """

    rows: list
    values: dict
    dwell_times: dict
    manifest: dict
    store: Path
    computed: int = 0
    reused: int = 0
    seconds: float = 0.0
    dwell: dict = field(default_factory=dict)
    _tasks: object = field(default=None, init=False, repr=False, compare=False)

    @property
    def tasks(self) -> pd.DataFrame:
        if self._tasks is None:
            import pandas as pd
            df = pd.DataFrame(self.rows)
            for col in [c for c in df.columns if c.startswith("dwell_")]:
                df[col] = df[col].astype(float)
            self._tasks = df
        return self._tasks

    def columns(self) -> dict:
        """The columns of :attr:`tasks` as numpy arrays (the same names, order and dtypes),
        built from ``rows`` without pandas."""
        names = list(dict.fromkeys(k for r in self.rows for k in r))
        out = {}
        for name in names:
            vals = [r.get(name, np.nan) for r in self.rows]
            if name.startswith("dwell_"):
                out[name] = np.array([np.nan if x is None else x for x in vals], dtype=float)
            elif all(isinstance(x, str) for x in vals):
                out[name] = np.array(vals, dtype=object)
            else:
                out[name] = np.array(vals)
        return out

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
        for r in self.rows:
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

    def summary_layout(self):
        """What :meth:`summary_dataset` holds, as the (attributes, dimensions, variables) of
        :func:`refsync.sweeps.store.netcdf_layout`, built without xarray (None where a column
        has a dtype that path does not cover): ``SweepStore.write_summary`` writes it as
        ``summary_dataset().to_netcdf`` does, byte for byte, without importing xarray (and
        through it dask's scheduler lookup, which imports distributed: 0.6 s at the end of
        a run, docs/performance.md)."""
        from .store import netcdf_layout
        columns = self.columns()
        n = int(self.manifest["fixed"]["n"])
        variables = []
        for name, col in columns.items():
            if name in ("plant", "clock", "task_id"):
                arr = col.astype(str)
            elif name == "complete":
                arr = col.astype(np.int8)
            else:
                arr = col
            variables.append((name, ("task",), arr))
        variables.append(("task", ("task",), np.arange(len(self.rows))))
        vals = np.full((len(self.rows), n), np.nan)
        for i, tid in enumerate(columns["task_id"]):
            if tid in self.values:
                vals[i] = self.values[tid]
        variables.append(("value", ("task", "trajectory"), vals))
        return netcdf_layout(_attrs(self.manifest), variables)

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
    return SweepResult(rows=rows, values=values, dwell_times=dwells, manifest=manifest,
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


def _local_cluster(n_workers: int, log_path: Path):
    """A local cluster of ``n_workers`` single-threaded worker processes, which write their
    stderr to ``log_path``.

    A Ctrl-C at a terminal reaches the whole process group, worker processes included: they
    ignore SIGINT once started (:mod:`refsync.sweeps._worker_setup`), and one that gets it
    while it starts writes its traceback to the log (they inherit the file descriptor 2
    they are started with), while this process keeps the terminal, handles the Ctrl-C and
    stops them. A Ctrl-C while the cluster starts is
    held back until it is up (an interrupted start leaves atexit errors behind).
    """
    from distributed import Client, LocalCluster
    with interrupt.sigint_deferred(raise_after=True), _stderr_to(log_path):
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               silence_logs=logging.CRITICAL,
                               preload=["refsync.sweeps._worker_setup"])
        try:
            client = Client(cluster, set_as_default=False)
        except BaseException:
            cluster.close()
            raise
    return cluster, client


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


class _NoBar:
    """The bar where none is shown (tqdm is not imported for it: 10 to 25 ms a command)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def update(self, n: int = 1) -> None:
        pass


def _progress_bar(total: int, done: int, enabled: bool, unit: str):
    """tqdm bar on stderr; chunks already in the store count as done but not in the rate (ETA)."""
    if not enabled:
        return _NoBar()
    from tqdm import tqdm
    return tqdm(total=total, initial=done, unit=unit, desc="sweep",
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
    workers : local Dask worker processes (default: chunk threads of this process, one per
        core, without Dask; 1 runs the chunks one by one in this process).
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
        if {t["task_id"] for t in st.manifest["tasks"]} == {r["task_id"] for r in result.rows}:
            st.write_summary(result.summary_layout() or result.summary_dataset())
        return result
    return run_tasks(spec, store=store, runner=run_chunk, job=_job, finish=finish,
                     complete=chunk_interval, scheduler=scheduler, workers=workers,
                     threads=threads, progress=progress, extend=extend,
                     connect_timeout=connect_timeout, src=src)


def run_tasks(spec, *, store, runner, job, finish, complete=None, scheduler=None, workers=None,
              threads=None, progress=False, extend=False,
              connect_timeout=DEFAULT_CONNECT_TIMEOUT_S, src=None):
    """The engine under every kind of task (prevalence sweeps, design rows): open (or resume)
    the store for ``spec``, run the chunks that are not complete there as
    ``runner(job(spec, chunk, kernel_threads))`` (locally or on the Dask scheduler), write each
    result as it arrives, and return ``finish(store, computed, n_chunks, n_todo, started)``,
    called while the store is still locked. ``complete(result)``, where given, finishes each
    result in this process before it is written (:func:`chunk_interval`).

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
    threads_here = None   # the default: ChunkThreads of this process
    results = None
    try:
        chunks = [c for t in spec.tasks() for c in spec.chunks(t)]
        todo = [c for c in chunks if not st.is_complete(c.name)]
        st.log("run-start", run=run_id, chunks=len(chunks), todo=len(todo),
               scheduler=scheduler, workers=workers, threads=threads)
        unit = "chunk" if getattr(spec, "chunk", 0) else "task"
        if todo:
            if client is None and workers is None and len(todo) > 1:
                # The default: chunk threads in this process, one per core unless each
                # chunk has more kernel threads.
                n_threads = min(len(todo), max(1, _cores() // (threads or 1)))
                kthreads = threads or max(1, _cores() // n_threads)
                threads_here = ChunkThreads(runner, n_threads)
            elif client is None:
                n_workers = min(workers or _cores(), len(todo))
                if n_workers > 1:
                    cluster, client = _local_cluster(n_workers, st.path / WORKER_LOG)
                    kthreads = threads or max(1, _cores() // n_workers)
                else:
                    kthreads = threads
            else:
                kthreads = threads or 1
            jobs = [job(spec, c, kthreads) for c in todo]
            if threads_here is not None and threads is None and len(jobs) > n_threads:
                # The last chunk on all cores: a chunk thread that finds no job left would
                # idle while the others finish theirs (the trajectories' results do not
                # depend on the number of kernel threads).
                jobs[-1] = {**jobs[-1], "threads": _cores()}
            results = threads_here.results(jobs) if threads_here is not None else \
                _execute(client, jobs, run_id, runner)
            with _progress_bar(len(chunks), len(chunks) - len(todo), progress, unit) as bar:
                for result in results:
                    # A KeyboardInterrupt inside netCDF4/xarray can leave their lock held
                    # (the next write then hangs): the write finishes first.
                    if complete is not None:
                        result = complete(result)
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
            if threads_here is not None:
                # A thread cannot be stopped: the chunks they run are left to the process's
                # exit (they are daemons), none is started any more.
                threads_here.stop()
            if cluster is not None:
                # Stopping workers under a live scheduler makes Dask log closed comms:
                # the run is over, and its one line says so.
                logging.disable(logging.CRITICAL)
                _stop_local_workers(cluster)
            done = sum(st.is_complete(c.name) for c in chunks)
            st.log("run-interrupted", run=run_id, computed=computed, complete=done)
        raise interrupt.Interrupted(
            f"aborted; {done} of {len(chunks)} chunks are in the store {st.path}, rerun the "
            "same command to resume") from None
    finally:
        with interrupt.sigint_deferred():
            if threads_here is not None:
                threads_here.stop()
            if results is not None:
                # Now, while the client is up: ChunkThreads.results restores the GIL switch
                # interval, _execute cancels the futures not done (left to the garbage
                # collector, it ran after client.close() and printed a traceback).
                results.close()
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
            st.close()


# While chunk threads run: a thread that wants the GIL (a kernel thread between two
# trajectories) waits at most this long for a thread running Python (the writes, another
# chunk's set-up) to hand it over, not Python's default 5 ms: a trajectory of the paper
# preset over 1e6 s is 3 to 5 ms of kernel, and with another thread busy in Python a kernel
# thread ran at a quarter of its speed at 5 ms (benchmarks/sweep_throughput.py --gil).
GIL_SWITCH_S = 1e-4


class ChunkThreads:
    """Chunks run on ``n`` daemon threads of this process, each taking the next job not yet
    taken and calling ``runner(job)``; :meth:`results` yields the results as they come, to
    the calling thread (which writes them to the store). A chunk's kernel releases the GIL,
    so the threads' kernels run in parallel with each other and with the caller's writes.

    :meth:`stop`: no chunk is started any more; those running are abandoned (a thread
    cannot be stopped): the process's exit ends them, or they finish unobserved. (Not a
    ``concurrent.futures.ThreadPoolExecutor``: its threads are joined at the interpreter's
    exit, so a Ctrl-C would wait for the running chunks.)"""

    def __init__(self, runner, n: int):
        self.runner, self.n = runner, max(1, int(n))
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._jobs = iter(())
        self._out: queue.SimpleQueue = queue.SimpleQueue()

    def stop(self) -> None:
        self._stop.set()

    def _take(self):
        with self._lock:
            return None if self._stop.is_set() else next(self._jobs, None)

    def _work(self) -> None:
        try:
            while (job := self._take()) is not None:
                try:
                    self._out.put((job, self.runner(job), None))
                except BaseException as exc:  # reported by results(), in the caller
                    self._stop.set()
                    self._out.put((job, None, exc))
                    return
        finally:
            self._out.put(None)  # this thread is done

    def results(self, jobs: list[dict]):
        """Yield ``runner(job)`` for every job, in the order they complete. A chunk that
        raises stops the run: a RefsyncError as it is, anything else as SweepError."""
        self._jobs = iter(jobs)
        switch = sys.getswitchinterval()
        sys.setswitchinterval(min(switch, GIL_SWITCH_S))
        try:
            workers = [threading.Thread(target=self._work, daemon=True,
                                        name=f"refsync-chunk-{k}") for k in range(self.n)]
            for w in workers:
                w.start()
            running = len(workers)
            while running:
                item = self._out.get()
                if item is None:
                    running -= 1
                    continue
                job, result, exc = item
                if exc is not None:
                    if isinstance(exc, RefsyncError):
                        raise exc
                    raise SweepError(f"chunk {job['name']} failed: {type(exc).__name__}: "
                                     f"{exc}") from exc
                yield result
        finally:
            self.stop()
            sys.setswitchinterval(switch)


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
        # The client may be closing already (a Ctrl-C): the run is over either way.
        with contextlib.suppress(Exception):
            client.cancel([f for f in futures if not f.done()])


__all__ = ["run_sweep", "run_tasks", "load_sweep", "SweepResult", "SweepError", "run_chunk",
           "combine_chunks", "chunk_interval", "read_log"]
