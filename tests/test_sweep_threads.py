"""The default local sweep (chunk threads of this process, no Dask) and the store's direct
NetCDF writer: the same numbers as the in-process run without threads, the same files as
xarray wrote, nothing of xarray or distributed imported by a sweep."""
import hashlib
import json
import subprocess
import sys
import threading

import numpy as np
import pytest
import xarray as xr

from refsync.errors import InputError
from refsync.sweeps import load_sweep, run_sweep
from refsync.sweeps import store as S
from refsync.sweeps.engine import ChunkThreads, SweepError, _job, chunk_interval, run_chunk
from refsync.sweeps.grid import sweep_spec

GRID = dict(plants=["paper"], epsilon=[0.0, 0.1, 0.2], n=6, t_end=2e4, seed=11, chunk=2)


def digest(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def same(a, b):
    cols = [c for c in a.tasks.columns if c != "seconds"]
    assert a.tasks[cols].equals(b.tasks[cols])
    assert a.values.keys() == b.values.keys()
    for tid, x in a.values.items():
        np.testing.assert_array_equal(x, b.values[tid])
    for tid, d in a.dwell_times.items():
        for k in ("sync_s", "desync_s", "sync_peaks", "desync_peaks", "censored_sync_s",
                  "censored_desync_s"):
            np.testing.assert_array_equal(getattr(d, k), getattr(b.dwell_times[tid], k))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The grid run three ways: in this thread without Dask (workers=1), on the default chunk
    threads (one per core, one kernel thread each), and on one chunk thread with two kernel
    threads."""
    d = tmp_path_factory.mktemp("threads")
    return {"plain": run_sweep(store=d / "plain", workers=1, progress=False, **GRID),
            "threads": run_sweep(store=d / "threads", progress=False, **GRID),
            "one thread, 2 kernel threads": run_sweep(store=d / "wide", threads=64,
                                                      progress=False, **GRID)}


def test_chunk_threads_give_the_numbers_of_the_plain_run(runs):
    for name in ("threads", "one thread, 2 kernel threads"):
        same(runs["plain"], runs[name])
        assert runs[name].computed == 9
    # the per-chunk files hold the same values (their provenance differs: pid, seconds)
    for name in ("threads", "one thread, 2 kernel threads"):
        for path in sorted((runs["plain"].store / "chunks").glob("*.nc")):
            other = runs[name].store / "chunks" / path.name
            with xr.open_dataset(path) as a, xr.open_dataset(other) as b:
                xr.testing.assert_identical(a.drop_attrs(), b.drop_attrs())


def test_summary_nc_is_the_file_xarray_writes(runs, tmp_path):
    for res in runs.values():
        assert res.summary_layout() is not None
        res.summary_dataset().to_netcdf(tmp_path / "xr.nc", engine="netcdf4")
        assert digest(res.store / "summary.nc") == digest(tmp_path / "xr.nc")
        # and the one read back from the store (its manifest with sorted keys)
        loaded = load_sweep(res.store)
        loaded.summary_dataset().to_netcdf(tmp_path / "xr2.nc", engine="netcdf4")
        S._write_netcdf(tmp_path / "direct.nc", *loaded.summary_layout())
        assert digest(tmp_path / "direct.nc") == digest(tmp_path / "xr2.nc")


def test_summary_nc_of_a_cost_sweep_is_the_file_xarray_writes(tmp_path):
    res = run_sweep(store=tmp_path / "s", plants=["paper"], epsilon=[0.0, 0.1], n=3,
                    t_end=1e4, seed=2, chunk=2, metric="starts_per_day", progress=False)
    assert res.computed == 4
    res.summary_dataset().to_netcdf(tmp_path / "xr.nc", engine="netcdf4")
    assert digest(res.store / "summary.nc") == digest(tmp_path / "xr.nc")


@pytest.fixture(scope="module")
def chunk_result():
    spec = sweep_spec(plants=["paper"], epsilon=[0.15], n=40, t_end=5e4, seed=3, chunk=20)
    chunk = spec.chunks(spec.tasks()[0])[1]
    res = chunk_interval(run_chunk(_job(spec, chunk, 1)))
    assert len(res["arrays"]["sync_s"]) > 0 and res["start"] == 20
    return res


def test_chunk_interval_is_estimate_prevalences():
    """A chunk leaves its interval to the writing thread (chunk_interval): the same f and
    interval as estimate_prevalence over the same trajectories, to the bit."""
    from refsync.analysis.prevalence import estimate_prevalence
    spec = sweep_spec(plants=["paper"], epsilon=[0.15], n=40, t_end=5e4, seed=3, chunk=20)
    task = spec.tasks()[0]
    chunk = spec.chunks(task)[1]
    raw = run_chunk(_job(spec, chunk, 1))
    assert raw["ci_low"] is None and raw["ci_high"] is None
    done = chunk_interval(raw)
    direct = estimate_prevalence(spec.plant(task.plant, task.cases), spec.noise(task), n=20,
                                 t_end=5e4, seed=task.seed, seed_offset=20, threads=1)
    assert (done["f"], done["ci_low"], done["ci_high"]) == (direct.f, direct.ci_low,
                                                            direct.ci_high)
    assert done["ci_low"] < done["f"] < done["ci_high"]
    assert chunk_interval(done) is done  # complete already


def variants(res):
    """A real chunk, one without dwell samples and interval, one with NaN values."""
    empty = dict(res, f=None, ci_low=None, ci_high=None,
                 arrays={k: np.zeros(0, dtype=v.dtype) for k, v in res["arrays"].items()})
    nan = dict(res, f=float("nan"),
               per_trajectory={"value": np.where(np.arange(20) % 3 == 0, np.nan, 0.5)})
    return {"real": res, "empty": empty, "nan": nan}


@pytest.mark.parametrize("variant", ["real", "empty", "nan"])
def test_chunk_file_is_the_file_xarray_writes(chunk_result, variant, tmp_path):
    res = variants(chunk_result)[variant]
    S.chunk_dataset(res).to_netcdf(tmp_path / "xr.nc", engine="netcdf4")
    S._write_netcdf(tmp_path / "direct.nc", *S._chunk_layout(res))
    assert digest(tmp_path / "direct.nc") == digest(tmp_path / "xr.nc")


def _equal_chunks(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        if k in ("per_trajectory", "arrays"):
            assert list(a[k]) == list(b[k])
            for name in a[k]:
                x, y = a[k][name], b[k][name]
                assert x.dtype == y.dtype and x.shape == y.shape, (k, name)
                np.testing.assert_array_equal(x, y)
        elif k in ("meta", "dwell", "coords"):
            assert json.dumps(a[k], sort_keys=True) == json.dumps(b[k], sort_keys=True)
        else:
            assert a[k] == b[k] and type(a[k]) is type(b[k]), k


@pytest.mark.parametrize("variant", ["real", "empty", "nan"])
def test_what_the_store_keeps_in_memory_is_what_it_reads_back(chunk_result, variant, tmp_path):
    spec = sweep_spec(plants=["paper"], epsilon=[0.15], n=40, t_end=5e4, seed=3, chunk=20)
    res = dict(variants(chunk_result)[variant], name=spec.chunks(spec.tasks()[0])[1].name)
    with S.SweepStore.open(tmp_path / "s", spec) as st:
        st.write_chunk(res)
        kept = st._written[res["name"]]
        assert st.is_complete(res["name"])
    reader = S.SweepStore(tmp_path / "s", st.manifest, None)
    _equal_chunks(kept, reader.read_chunk(res["name"]))


def test_dtypes_outside_the_direct_writer_go_through_xarray(chunk_result, tmp_path):
    res = dict(chunk_result, arrays={**chunk_result["arrays"],
                                     "flags": np.array([True, False, True])})
    assert S._chunk_layout(res) is None
    spec = sweep_spec(plants=["paper"], epsilon=[0.15], n=40, t_end=5e4, seed=3, chunk=20)
    res["name"] = spec.chunks(spec.tasks()[0])[1].name
    with S.SweepStore.open(tmp_path / "s", spec) as st:
        st.write_chunk(res)
        kept = st._written[res["name"]]
    back = S.SweepStore(tmp_path / "s", st.manifest, None).read_chunk(res["name"])
    _equal_chunks(kept, back)
    np.testing.assert_array_equal(back["arrays"]["flags"], [True, False, True])


def test_a_sweep_imports_neither_xarray_nor_distributed(tmp_path):
    """The default run and the summary: their imports cost about 1 s (docs/performance.md);
    the GIL switch interval is Python's again afterwards."""
    code = ("import sys\n"
            "from refsync.sweeps import run_sweep\n"
            "before = sys.getswitchinterval()\n"
            f"r = run_sweep(store={str(tmp_path / 's')!r}, plants=['paper'], epsilon=[0.1],"
            " n=4, t_end=1e4, chunk=1, progress=False)\n"
            "assert r.computed == 4 and (r.store / 'summary.nc').exists()\n"
            "print(sorted(m for m in ('xarray', 'distributed', 'dask') if m in sys.modules),"
            " sys.getswitchinterval() == before)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[] True"


def _square(job):
    if job.get("fail") == "input":
        raise InputError("argument x: 3; allowed: less")
    if job.get("fail") == "bug":
        raise ZeroDivisionError("division by zero")
    return {"name": job["name"], "value": job["x"] ** 2,
            "thread": threading.current_thread().name}


def test_chunk_threads_run_every_job_once_on_every_thread():
    jobs = [{"name": f"c{k}", "x": k} for k in range(40)]
    out = list(ChunkThreads(_square, 3).results(jobs))
    assert sorted(r["value"] for r in out) == [k * k for k in range(40)]
    assert {r["thread"] for r in out} <= {f"refsync-chunk-{k}" for k in range(3)}


@pytest.mark.parametrize("fail, error, needle", [
    ("input", InputError, "argument x: 3"),
    ("bug", SweepError, "chunk c3 failed: ZeroDivisionError: division by zero"),
])
def test_a_failing_chunk_stops_the_threads(fail, error, needle):
    jobs = [{"name": f"c{k}", "x": k, **({"fail": fail} if k == 3 else {})} for k in range(8)]
    runner = ChunkThreads(_square, 1)
    before = sys.getswitchinterval()
    seen = []
    with pytest.raises(error, match=needle):
        for r in runner.results(jobs):
            seen.append(r["name"])
    assert seen == ["c0", "c1", "c2"]  # one thread: in order, and nothing after the failure
    assert sys.getswitchinterval() == before
