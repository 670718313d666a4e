"""The narrow event layout and the recovery of every case's state from it (issue 12, item 5)."""
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

import refsync
from refsync.cli.main import cli, main
from refsync.errors import InputError
from refsync.results import events as EV

TOL = 1e-9


def _init(plant):
    # Temperatures spread over the band (some cases start open), P at its closed equilibrium.
    N = plant.n_cases
    T = [c.T_l + (c.T_u - c.T_l) * ((7 * i) % N) / N for i, c in enumerate(plant.cases)]
    return T + [plant.beta / plant.alpha], [1 if (i % 3 == 0) else 0 for i in range(N)]


@pytest.fixture(scope="module")
def pair():
    """The same trajectories recorded wide (kernel states, with samples) and narrow."""
    plant = refsync.preset("physical", 20)
    x0, d0 = _init(plant)
    kw = dict(noise=refsync.NoiseSpec(0.1), n=2, seed=3, valves=d0, threads=1, progress=False)
    wide = refsync.simulate(plant, 4e3, [x0], layout="wide", sample_dt=23.0, **kw)
    narrow = refsync.simulate(plant, 4e3, [x0], layout="narrow", **kw)
    return plant, wide, narrow


def test_narrow_record_matches_the_kernel_states(pair):
    plant, wide, narrow = pair
    assert list(narrow.events.columns) == EV.BASE_COLUMNS + ["T", "P"]
    assert narrow.provenance["layout"] == "narrow" and wide.provenance["layout"] == "wide"
    assert len(wide.events) > 500
    from_wide = EV.narrow_from_wide(wide.events, plant.n_cases)
    for col in ("trajectory", "j", "case", "valve"):
        assert (from_wide[col].to_numpy() == narrow.events[col].to_numpy()).all(), col
    # Recording states re-anchors the kernel's lazy states, so times agree up to rounding.
    assert np.abs(from_wide["t"] - narrow.events["t"]).max() < TOL
    assert np.abs(from_wide["T"] - narrow.events["T"]).max() < TOL
    assert np.abs(from_wide["P"] - narrow.events["P"]).max() < TOL


def test_state_at_recovers_the_wide_record(pair):
    plant, wide, narrow = pair
    cols = [f"T_{i}" for i in range(1, plant.n_cases + 1)] + ["P"]
    ev = wide.events
    rng = np.random.default_rng(0)
    for row in ev.iloc[rng.choice(len(ev), 40, replace=False)].itertuples():
        # Simultaneous switchings: compare with the last row at that time.
        same = ev[(ev["trajectory"] == row.trajectory) & (ev["t"] == row.t)]
        x, valves = narrow.state_at(row.trajectory, row.t)
        assert np.abs(x - same.iloc[-1][cols].to_numpy(float)).max() < TOL
    # Between switchings: the kernel's samples (states and valves).
    S = wide.samples
    for r in range(2):
        for k in range(0, S.sizes["time"], 7):
            x, valves = EV.state_at(narrow, r, float(S["time"][k]))
            ref = np.append(S["T"].values[r, k], S["P"].values[r, k])
            assert np.abs(x - ref).max() < TOL
            assert (valves == S["valve"].values[r, k]).all()
    # The wide record works as well, and t0 gives the initial state.
    x, valves = EV.state_at(wide, 1, 1234.5)
    assert np.abs(x - EV.state_at(narrow, 1, 1234.5)[0]).max() < TOL
    x, valves = narrow.state_at(0, 0.0)
    assert np.allclose(x, narrow.init[0]) and (valves == narrow.init_valves[0]).all()


def test_narrow_for_the_paper_pair_and_auto_layout():
    plant = refsync.preset("paper")
    kw = dict(noise=refsync.NoiseSpec(0.2), n=3, seed=5, threads=1, progress=False)
    wide = refsync.simulate(plant, 3e4, [[0.0, 2.5, 0.068]], **kw)
    narrow = refsync.simulate(plant, 3e4, [[0.0, 2.5, 0.068]], layout="narrow", **kw)
    nw = EV.narrow_from_wide(wide.events, 2)
    assert np.abs(nw["T"] - narrow.events["T"]).max() < TOL
    assert np.abs(nw["P"] - narrow.events["P"]).max() < TOL
    assert EV.resolve_layout("auto", EV.WIDE_MAX_CASES) == "wide"
    assert EV.resolve_layout("auto", EV.WIDE_MAX_CASES + 1) == "narrow"
    with pytest.raises(InputError, match="argument layout"):
        refsync.simulate(plant, 10.0, [[0.0, 2.5, 0.068]], layout="tall")
    # A compressor rack: both layouts, auto by N as without one.
    assert EV.resolve_layout("auto", 100, rack=True) == "narrow"
    assert EV.resolve_layout("auto", 8, rack=True) == "wide"
    assert EV.resolve_layout("narrow", 8, "--layout", rack=True) == "narrow"


@pytest.fixture(scope="module")
def rack_pair():
    """The store preset (8 cases on a 4-stage rack) recorded wide (with samples) and narrow,
    from a spread start: the stages go through every count, 0 (P rising linearly) included."""
    plant = refsync.preset("store")
    N = plant.n_cases
    x0 = [c.T_l + (c.T_u - c.T_l) * ((3 * i) % N) / N for i, c in enumerate(plant.cases)] + [1.0]
    kw = dict(noise=refsync.NoiseSpec(0.1), n=2, seed=3, threads=1, progress=False)
    wide = refsync.simulate(plant, 2e4, [x0], layout="wide", sample_dt=37.0, **kw)
    narrow = refsync.simulate(plant, 2e4, [x0], layout="narrow", **kw)
    return plant, wide, narrow


def test_narrow_record_with_a_compressor_rack(rack_pair):
    plant, wide, narrow = rack_pair
    stages = wide.events["stages"].to_numpy()
    assert set(range(plant.compressor.stages)) <= set(stages.tolist())  # 0 stages included
    assert narrow.provenance["layout"] == "narrow"
    from_wide = EV.narrow_from_wide(wide.events, plant.n_cases)
    assert list(from_wide.columns) == list(narrow.events.columns)
    for col in ("trajectory", "j", "case", "valve", "stages"):
        assert (from_wide[col].to_numpy() == narrow.events[col].to_numpy()).all(), col
    assert np.abs(from_wide["t"] - narrow.events["t"]).max() < TOL
    rows = narrow.events["case"].to_numpy() > 0
    assert np.isnan(narrow.events["T"].to_numpy()[~rows]).all()
    assert np.abs(from_wide["T"][rows] - narrow.events["T"][rows]).max() < TOL
    assert np.abs(from_wide["P"] - narrow.events["P"]).max() < TOL


def test_state_at_with_a_compressor_rack(rack_pair):
    plant, wide, narrow = rack_pair
    S = wide.samples
    zero_stage = 0
    for r in range(2):
        ev = narrow.events[narrow.events["trajectory"] == r]
        for k in range(0, S.sizes["time"], 7):
            t = float(S["time"][k])
            x, valves = narrow.state_at(r, t)
            ref = np.r_[S["T"].values[r, k], S["P"].values[r, k]]
            assert np.abs(x - ref).max() < TOL, (r, t)
            assert (valves == S["valve"].values[r, k]).all()
            before = ev[ev["t"] <= t]
            zero_stage += int(len(before) and before["stages"].iloc[-1] == 0)
    assert zero_stage > 0  # some sample times fall in a mode with no stage running
    x, _ = wide.state_at(1, 1.5e4)  # the wide record gives the same
    assert np.abs(x - narrow.state_at(1, 1.5e4)[0]).max() < TOL


def test_extra_columns_are_carried_and_stage_rows_have_no_temperature():
    wide = pd.DataFrame({"trajectory": [0, 0, 0], "t": [1.0, 2.0, 3.0], "j": [1, 2, 3],
                         "case": [1, 0, 2], "valve": [1, 1, 0], "T_1": [5.0, 4.0, 3.0],
                         "T_2": [1.0, 2.0, 0.0], "P": [0.1, 0.2, 0.3], "stages": [2, 3, 3]})
    nar = EV.narrow_from_wide(wide, 2)
    assert list(nar.columns) == ["trajectory", "t", "j", "case", "valve", "stages", "T", "P"]
    assert nar["stages"].tolist() == [2, 3, 3] and nar["stages"].dtype == wide["stages"].dtype
    assert nar["T"].iloc[0] == 5.0 and np.isnan(nar["T"].iloc[1]) and nar["T"].iloc[2] == 0.0


def test_cli_layout_and_short_summary(tmp_path, capsys):
    runner = CliRunner()
    res = runner.invoke(cli, ["simulate", "--preset", "physical", "--cases", "40", "--t-end",
                              "2000", "--epsilon", "0.1", "--out", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "a" / "events.parquet")
    assert "T" in table.column_names and "T_1" not in table.column_names
    assert len(res.output.splitlines()) <= 6 and max(map(len, res.output.splitlines())) < 200
    assert "over 40 cases" in res.output
    res = runner.invoke(cli, ["simulate", "--preset", "physical", "--cases", "40", "--t-end",
                              "500", "--layout", "wide", "--out", str(tmp_path / "b")])
    assert res.exit_code == 0, res.output
    assert "T_40" in pq.read_table(tmp_path / "b" / "events.parquet").column_names
    with pytest.raises(SystemExit) as stop:
        main(["simulate", "--preset", "paper", "--t-end", "500", "--layout", "tall", "--out",
              str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.startswith("refsync: error: --layout: 'tall'")
    assert len(err.splitlines()) == 1 and not (tmp_path / "c").exists()


def test_cases_with_different_open_rates():
    """Several distinct k = a + c: one convolution accumulator per k (the vector path)."""
    import dataclasses
    base = refsync.preset("physical", 6)
    cases = tuple(dataclasses.replace(c, c=c.c * (1.0 + 0.1 * (i % 3)))
                  for i, c in enumerate(base.cases))
    plant = dataclasses.replace(base, cases=cases, name="three k").validated()
    assert len(set(plant.as_arrays()["k"])) == 3
    x0, d0 = _init(plant)
    kw = dict(noise=refsync.NoiseSpec(0.1), n=2, seed=9, valves=d0, threads=1, progress=False)
    wide = refsync.simulate(plant, 3e3, [x0], layout="wide", sample_dt=41.0, **kw)
    narrow = refsync.simulate(plant, 3e3, [x0], layout="narrow", **kw)
    nw = EV.narrow_from_wide(wide.events, plant.n_cases)
    assert len(nw) > 100
    assert np.abs(nw["T"] - narrow.events["T"]).max() < TOL
    assert np.abs(nw["P"] - narrow.events["P"]).max() < TOL
    S = wide.samples
    for k in range(0, S.sizes["time"], 5):
        x, valves = narrow.state_at(1, float(S["time"][k]))
        assert np.abs(x - np.append(S["T"].values[1, k], S["P"].values[1, k])).max() < TOL
        assert (valves == S["valve"].values[1, k]).all()
