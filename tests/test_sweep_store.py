"""The sweep store: resume, crash safety, refusal of other parameters, chunking invariance.

These run the chunks in this process (workers=1); tests/test_sweep_dask.py runs them on real
Dask clusters."""
import hashlib
import json
import os
import numpy as np
import pytest

import refsync
from refsync.analysis.prevalence import estimate_prevalence
from refsync.sweeps import load_sweep, read_log, run_sweep

GRID = dict(plants=["paper"], epsilon=[0.0, 0.1, 0.2], n=4, t_end=1e4, seed=7)


class Done:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def cli(capfd):
    """The refsync command run in this process (its real entry point, exit code and stderr);
    tests/test_sweep_dask.py runs it as separate processes."""
    from refsync.cli.main import main

    def run(*args):
        capfd.readouterr()
        try:
            code = main(list(args))
        except SystemExit as exc:
            code = exc.code
        out, err = capfd.readouterr()
        return Done(code, out, err)
    return run


def snapshot(path):
    """Every file under path: size, mtime (ns) and content hash."""
    out = {}
    for root, dirs, files in os.walk(path):
        for f in files:
            p = os.path.join(root, f)
            st = os.stat(p)
            out[os.path.relpath(p, path)] = (st.st_size, st.st_mtime_ns,
                                             hashlib.sha256(open(p, "rb").read()).hexdigest())
    return out


def same_results(a, b):
    cols = [c for c in a.tasks.columns if c != "seconds"]
    assert a.tasks[cols].equals(b.tasks[cols])
    for tid, x in a.values.items():
        np.testing.assert_array_equal(x, b.values[tid])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return run_sweep(store=tmp_path_factory.mktemp("ref") / "s", workers=1, progress=False, **GRID)


def test_store_layout_and_provenance(reference):
    store = reference.store
    assert (store / "manifest.json").exists() and (store / "summary.nc").exists()
    names = sorted(p.name for p in (store / "chunks").iterdir())
    assert len([n for n in names if n.endswith(".nc")]) == 3
    assert len([n for n in names if n.endswith(".done")]) == 3
    m = json.loads((store / "manifest.json").read_text())
    assert m["fixed"]["n"] == 4 and m["fixed"]["seed"] == 7
    assert m["plants"]["paper/2"]["alpha"] == 0.056
    ds = reference.to_xarray()
    assert ds["f"].dims == ("plant", "cases", "epsilon", "clock")
    assert ds["value"].shape == (1, 1, 3, 1, 4)
    assert float(ds["f"].sel(epsilon=0.0).squeeze()) == 1.0   # deterministic, synchronized start


def test_a_task_equals_estimate_prevalence(reference):
    """One chunk per task: the sweep's numbers are those of estimate_prevalence itself."""
    row = reference.tasks.iloc[1]
    res = estimate_prevalence(refsync.preset("paper"), refsync.NoiseSpec(epsilon=0.1), n=4,
                              t_end=1e4, seed=int(row["task_seed"]), threads=1)
    assert (row["f"], row["ci_low"], row["ci_high"]) == (res.f, res.ci_low, res.ci_high)
    np.testing.assert_array_equal(reference.values[row["task_id"]], res.per_trajectory)
    assert reference.dwell[row["task_id"]] == pytest.approx(res.dwell, nan_ok=True)


def test_chunking_does_not_change_the_results(reference, tmp_path):
    for k in (1, 3):
        other = run_sweep(store=tmp_path / f"k{k}", workers=1, progress=False, chunk=k, **GRID)
        same_results(reference, other)
        assert other.computed == 3 * len(range(0, 4, k))


def test_rerun_reuses_everything_and_resume_recomputes_only_broken_chunks(reference, tmp_path):
    import shutil
    store = tmp_path / "s"
    shutil.copytree(reference.store, store)
    again = run_sweep(store=store, workers=1, progress=False, **GRID)
    assert (again.computed, again.reused) == (0, 3)
    same_results(reference, again)
    chunks = sorted((store / "chunks").glob("*.nc"))
    # A file cut short (its marker no longer matches) and a file without its marker: both are
    # incomplete and recomputed; a leftover temporary file is removed.
    with open(chunks[0], "r+b") as fh:
        fh.truncate(100)
    chunks[1].with_suffix(".done").unlink()
    (store / "chunks" / f".{chunks[2].name}.123.part").write_bytes(b"half")
    untouched = snapshot(store)[os.path.join("chunks", chunks[2].name)]
    log_before = len(read_log(store))
    res = run_sweep(store=store, workers=1, progress=False, **GRID)
    assert (res.computed, res.reused) == (2, 1)
    same_results(reference, res)
    assert snapshot(store)[os.path.join("chunks", chunks[2].name)] == untouched
    assert not list((store / "chunks").glob(".*.part"))
    new = [e for e in read_log(store)[log_before:] if e["event"] == "chunk"]
    assert sorted(e["name"] for e in new) == sorted(c.stem for c in chunks[:2])
    same_results(reference, load_sweep(store))


@pytest.mark.parametrize("flags, needle", [
    (["--n", "3"], "n: 3 here, 4 in the store"),
    (["--t-end", "2e4"], "t_end"),
    (["--seed", "8"], "seed"),
    (["--clock", "time"], "grid"),
    (["--preset", "paper,physical"], "plants"),
    (["--epsilon", "0,0.1"], "epsilon"),
    (["--chunk", "2"], "chunk"),
])
def test_store_made_with_other_parameters_is_refused_untouched(cli, reference, flags, needle):
    base = {"--preset": "paper", "--epsilon": "0,0.1,0.2", "--n": "4", "--t-end": "1e4",
            "--seed": "7", "--clock": "distance"}
    for k, v in zip(flags[::2], flags[1::2]):
        base[k] = v
    before = snapshot(reference.store)
    args = [x for kv in base.items() for x in kv]
    p = cli("sweep", *args, "--store", str(reference.store), "--workers", "1")
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "other parameters" in p.stderr and needle in p.stderr
    assert snapshot(reference.store) == before


def test_not_a_store_is_refused(cli, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    before = snapshot(tmp_path)
    p = cli("sweep", "--epsilon", "0", "--n", "2", "--t-end", "1e4", "--store", str(tmp_path))
    assert p.returncode == 2 and "without manifest.json" in p.stderr
    assert snapshot(tmp_path) == before


def test_extend_adds_grid_points(reference, tmp_path):
    import shutil
    store = tmp_path / "s"
    shutil.copytree(reference.store, store)
    grid = dict(GRID, epsilon=[0.0, 0.1, 0.2, 0.15])
    res = run_sweep(store=store, workers=1, progress=False, extend=True, **grid)
    assert (res.computed, res.reused) == (1, 3)
    assert list(res.tasks["epsilon"]) == [0.0, 0.1, 0.2, 0.15]
    same = res.tasks[res.tasks["epsilon"] != 0.15].reset_index(drop=True)
    cols = ["task_id", "f", "ci_low", "ci_high"]
    assert same[cols].equals(reference.tasks[cols])
    assert len(load_sweep(store).tasks) == 4


@pytest.mark.parametrize("args, needle", [
    (["--epsilon", ""], "--epsilon"),
    (["--epsilon", "0,2.5"], "--epsilon"),
    (["--epsilon", "0,0.1", "--cases", "1"], "--cases"),
    (["--epsilon", "0.1", "--clock", "sundial"], "--clock"),
    (["--epsilon", "0.1", "--workers", "0"], "--workers"),
])
def test_bad_flags_exit_2_without_creating_the_store(cli, tmp_path, args, needle):
    p = cli("sweep", *args, "--n", "2", "--t-end", "1e4", "--store", str(tmp_path / "s"))
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and needle in p.stderr
    assert not (tmp_path / "s").exists()


def test_bad_sweep_toml_exit_2(cli, tmp_path):
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('presets = ["paper"]\nepsilon = [0, 0.1]\nn = 2\nt_end = 1e4\nthreads = 2\n')
    p = cli("sweep", "--config", str(cfg), "--store", str(tmp_path / "s"))
    assert p.returncode == 2 and "unknown key 'threads'" in p.stderr
    assert p.stderr.count("\n") == 1 and not (tmp_path / "s").exists()


def test_sweep_plot(cli, reference, tmp_path):
    out = tmp_path / "f.png"
    p = cli("sweep-plot", "--store", str(reference.store), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = cli("sweep-plot", "--store", str(tmp_path / "none"), "--out", str(tmp_path / "g.png"))
    assert p.returncode == 2 and p.stderr.count("\n") == 1


def test_sweep_toml_with_a_plant_file_and_flag_overrides(cli, tmp_path):
    (tmp_path / "warm.toml").write_text('preset = "paper"\nname = "warm"\n[case]\nT_u = 4.5\n')
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('presets = ["paper"]\nconfigs = ["warm.toml"]\nepsilon = [0.1]\nn = 3\n'
                   't_end = 1e4\nseed = 5\n')
    p = cli("sweep", "--config", str(cfg), "--n", "2", "--store", str(tmp_path / "s"),
            "--workers", "1", "--json")
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)
    assert [(r["plant"], r["n"], r["seed"]) for r in rows] == [("paper", 2, 5), ("warm", 2, 5)]
    assert json.loads((tmp_path / "s" / "manifest.json").read_text())["plants"]["warm/2"][
        "cases"][0]["T_u"] == 4.5


def test_two_sweeps_cannot_write_one_store(reference, tmp_path):
    import shutil
    from refsync.errors import InputError
    from refsync.sweeps import SweepStore, sweep_spec
    store = tmp_path / "s"
    shutil.copytree(reference.store, store)
    spec = sweep_spec(**GRID)
    with SweepStore.open(store, spec):
        with pytest.raises(InputError, match="in use by another running sweep"):
            run_sweep(spec, store=store, workers=1, progress=False)
    assert run_sweep(spec, store=store, workers=1, progress=False).reused == 3
