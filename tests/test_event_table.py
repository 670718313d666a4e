"""The event table without pandas: ``simulate(..., table="numpy")`` gives the DataFrame's
columns as arrays, the episode and orbit helpers accept either, and a prevalence sweep never
imports pandas (docs/performance.md: 0.35 to 0.5 s of every sweep's start)."""
import json
import subprocess
import sys

import numpy as np
import pytest

import refsync
from refsync.analysis.orbit import opening_lags
from refsync.analysis.sync import cooling_episodes, episode_columns
from refsync.errors import InputError
from refsync.noise.thickening import NoiseSpec
from refsync.simulation import simulate


def _same_table(frame, columns):
    assert list(frame.columns) == list(columns)
    for name in frame.columns:
        got = columns[name]
        assert got.dtype == frame[name].dtype, name
        np.testing.assert_array_equal(got, frame[name].to_numpy(), err_msg=name)


@pytest.mark.parametrize("kw", [
    dict(preset="paper", n_cases=2, record_states=True),
    dict(preset="paper", n_cases=3, record_states=False),
    dict(preset="store", n_cases=4, record_states=True),  # a rack: stage rows (case 0)
])
def test_numpy_table_is_the_frame(kw):
    plant = refsync.preset(kw["preset"], kw["n_cases"])
    init = refsync.analysis.sync.spread_start(plant)
    args = dict(noise=NoiseSpec(epsilon=0.1), n=3, seed=4, record_states=kw["record_states"],
                progress=False)
    frame = simulate(plant, 3000.0, [init], **args).events
    columns = simulate(plant, 3000.0, [init], table="numpy", **args).events
    assert len(frame) > 20
    _same_table(frame, columns)


def test_empty_and_narrow_tables():
    plant = refsync.preset("paper")
    init = refsync.analysis.sync.spread_start(plant)
    kw = dict(noise=NoiseSpec(epsilon=0.1), n=2, progress=False)
    _same_table(simulate(plant, 1e-3, [init], **kw).events,
                simulate(plant, 1e-3, [init], table="numpy", **kw).events)
    _same_table(simulate(plant, 3000.0, [init], layout="narrow", **kw).events,
                simulate(plant, 3000.0, [init], layout="narrow", table="numpy", **kw).events)


def test_bad_table_is_a_clear_error():
    plant = refsync.preset("paper")
    with pytest.raises(InputError, match="argument table.*'arrow'.*numpy"):
        simulate(plant, 10.0, [[1.0, 2.0, 1.0]], table="arrow")


@pytest.mark.parametrize("preset,n_cases,init_valves", [("paper", 2, True), ("paper", 3, False),
                                                          ("store", 3, True)])
def test_episodes_and_lags_from_either_table(preset, n_cases, init_valves):
    plant = refsync.preset(preset, n_cases)
    init = refsync.analysis.sync.spread_start(plant)
    kw = dict(noise=NoiseSpec(epsilon=0.2), n=3, seed=9, progress=False)
    run = simulate(plant, 5000.0, [init], **kw)
    columns = simulate(plant, 5000.0, [init], table="numpy", **kw).events
    given = dict(init_valves=run.init_valves) if init_valves else {}
    frame_ep = cooling_episodes(run.events, n_cases, **given)
    array_ep = episode_columns(columns, n_cases, **given)
    assert len(frame_ep) > 5
    for name in frame_ep.columns:
        np.testing.assert_array_equal(array_ep[name], frame_ep[name].to_numpy(), err_msg=name)
    # A shuffled table is sorted by (trajectory, j) first: the same episodes.
    order = np.random.default_rng(1).permutation(len(run.events))
    shuffled = {k: x[order] for k, x in columns.items()}
    for name, x in episode_columns(shuffled, n_cases, **given).items():
        np.testing.assert_array_equal(x, array_ep[name], err_msg=name)
    valves = run.events[run.events["case"] >= 1]
    np.testing.assert_array_equal(
        opening_lags(valves, n_cases), opening_lags({k: x[columns["case"] >= 1]
                                                     for k, x in columns.items()}, n_cases))


def test_a_sweep_never_imports_pandas(tmp_path):
    """The whole prevalence sweep (references, chunk threads, store, summary.nc, the printed
    table) in a fresh interpreter: pandas stays unloaded, and the result is the one a process
    with pandas loaded gets."""
    code = f"""
import json, sys
from click.testing import CliRunner
from refsync.cli.main import cli
out = CliRunner().invoke(cli, ["sweep", "--preset", "paper", "--epsilon", "0.1,0.2", "--n", "8",
                              "--t-end", "2e4", "--chunk", "4", "--store", sys.argv[1], "--json"])
assert out.exit_code == 0, out.output
print(json.dumps({{"pandas": "pandas" in sys.modules, "result": json.loads(out.output)}}))
"""
    got = json.loads(subprocess.run([sys.executable, "-c", code, str(tmp_path / "a")],
                                    capture_output=True, text=True, check=True).stdout)
    assert got["pandas"] is False
    with_pandas = json.loads(subprocess.run(
        [sys.executable, "-c", "import pandas\n" + code, str(tmp_path / "b")],
        capture_output=True, text=True, check=True).stdout)
    assert with_pandas["pandas"] is True
    strip = lambda rows: [{k: x for k, x in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert strip(got["result"]) == strip(with_pandas["result"])
    assert all(r["f"] is not None for r in got["result"])


def test_result_methods_take_either_table(tmp_path):
    import pandas as pd
    plant = refsync.preset("paper")
    init = refsync.analysis.sync.spread_start(plant)
    kw = dict(noise=NoiseSpec(epsilon=0.1), n=2, seed=3, progress=False)
    frame = simulate(plant, 3000.0, [init], **kw)
    arrays = simulate(plant, 3000.0, [init], table="numpy", **kw)
    assert isinstance(arrays.events, dict)
    pd.testing.assert_frame_equal(arrays.events_frame(), frame.events)
    pd.testing.assert_frame_equal(arrays.trajectory_events(1), frame.trajectory_events(1))
    assert arrays.summary() == frame.summary()
    np.testing.assert_array_equal(arrays.state_at(1, 1234.5)[0], frame.state_at(1, 1234.5)[0])
    a, b = arrays.to_parquet(tmp_path / "a.parquet"), frame.to_parquet(tmp_path / "b.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(a), pd.read_parquet(b))


def test_sweep_columns_are_the_task_table():
    """SweepResult.columns() (what summary.nc is written from, without pandas) holds the
    columns of SweepResult.tasks: names, order, dtypes and values, with an incomplete task
    (NaN, no dwell keys) among complete ones."""
    from pathlib import Path
    from refsync.sweeps.engine import SweepResult
    done = {"task_id": "a", "plant": "paper", "cases": 2, "epsilon": 0.1, "clock": "time",
            "task_seed": 7, "n": 4, "f": 0.5, "ci_low": 0.25, "ci_high": 0.75, "n_valid": 4,
            "n_peaks": 9, "complete": True, "seconds": 1.5, "dwell_sync_mean_s": 3.0,
            "dwell_n_sync_episodes": 2}
    todo = {"task_id": "b", "plant": "paper", "cases": 2, "epsilon": 0.2, "clock": "time",
            "task_seed": 7, "n": 4, "f": np.nan, "ci_low": np.nan, "ci_high": np.nan,
            "n_valid": 0, "n_peaks": 0, "complete": False, "seconds": np.nan}
    res = SweepResult(rows=[done, todo, dict(done, task_id="c", epsilon=0.3)], values={},
                      dwell_times={}, manifest={}, store=Path("."))
    columns, table = res.columns(), res.tasks
    assert list(columns) == list(table.columns)
    for name, col in columns.items():
        assert col.dtype == table[name].to_numpy().dtype, name
        np.testing.assert_array_equal(col, table[name].to_numpy(), err_msg=name)
