"""refsync design: the remedies' mechanisms, targets, the recommendation rule, the CLI's JSON and
output files, and --store on a real Dask cluster (resumable)."""
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import refsync
from refsync.analysis import design as D
from refsync.analysis.prevalence import estimate_prevalence
from refsync.errors import InputError
from refsync.noise.thickening import NoiseSpec


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "refsync.cli.main", *args], capture_output=True,
                          text=True, timeout=timeout)


class _Run:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def cli_in_process(capsys, *args):
    """refsync's main() in this process (as the console script runs it), for fast checks."""
    from refsync.cli.main import main
    capsys.readouterr()
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return _Run(code or 0, out.out, out.err)


def one_line_error(p, *words):
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("refsync: error: "), p.stderr
    for w in words:
        assert w in p.stderr, p.stderr


# -- stagger ---------------------------------------------------------------------------------
@pytest.mark.parametrize("n_cases,level", [(2, 1.0), (4, 0.9), (5, -0.4), (3, 0.0)])
def test_stagger_shifts_each_band_exactly(paper, n_cases, level):
    base = paper.with_cases(n_cases)
    st = D.stagger_plant(base, level)
    for i, (c0, c1) in enumerate(zip(base.cases, st.cases), start=1):
        shift = -level * (i - 1) / (n_cases - 1)
        assert c1.T_l == pytest.approx(c0.T_l + shift, abs=1e-15)
        assert c1.T_u == pytest.approx(c0.T_u + shift, abs=1e-15)
        # nothing else changes
        assert (c1.a, c1.b, c1.c, c1.d, c1.e, c1.m) == (c0.a, c0.b, c0.c, c0.d, c0.e, c0.m)
    assert (st.alpha, st.beta) == (base.alpha, base.beta)


def test_stagger_one_case_is_no_shift(paper):
    one = paper.with_cases(1)
    assert D.stagger_plant(one, 3.0).cases == one.cases
    assert D.stagger_offsets(1, 3.0).tolist() == [0.0]


def test_stagger_infeasible_level_is_one_line_error(paper):
    lo, hi = D.stagger_range(paper)
    with pytest.raises(InputError) as e:
        D.stagger_plant(paper, lo - 0.5, "--strategy stagger")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("--strategy stagger:") and "infeasible" in msg
    assert f"{lo:g}" in msg
    D.stagger_plant(paper, lo + 0.5)  # just inside: accepted


def test_stagger_row_switches_at_the_shifted_thresholds(paper):
    """The simulated mechanism: without noise, case 2 opens at T_u - level and closes at
    T_l - level; case 1 keeps [T_l, T_u]."""
    ctx = D.design_context(paper)
    from refsync.simulation import simulate
    plant, noise = D.STRATEGIES["stagger"].apply(paper, 1.5, NoiseSpec(), "test")
    run = simulate(plant, 2e4, D._row_start(ctx, plant), noise=noise)
    ev = run.events
    for case, shift in ((1, 0.0), (2, -1.5)):
        e = ev[ev["case"] == case]
        opened = e[e["valve"] == 1][f"T_{case}"].to_numpy()
        closed = e[e["valve"] == 0][f"T_{case}"].to_numpy()
        assert len(opened) > 3 and len(closed) > 3
        np.testing.assert_allclose(opened, 5.0 + shift, atol=1e-9)
        np.testing.assert_allclose(closed, 0.0 + shift, atol=1e-9)


# -- noise -------------------------------------------------------------------------------------
def test_noise_remedy_is_a_noisespec_distance_clock_by_default(paper):
    _, noise = D.STRATEGIES["noise"].apply(paper, 0.15, NoiseSpec(), "test")
    assert noise == NoiseSpec(epsilon=0.15, clock="distance")
    _, noise = D.STRATEGIES["noise"].apply(paper, 0.1, NoiseSpec(clock="arclength"), "test")
    assert noise.clock == "arclength" and noise.epsilon == 0.1
    with pytest.raises(InputError, match="half-width"):
        D.STRATEGIES["noise"].check_level(paper, 2.6, "--strategy noise")


def test_noise_row_equals_todays_prevalence(paper):
    """A noise row is the same simulation as refsync prevalence at eps = level: the same
    per-trajectory f, bit for bit."""
    ctx = D.design_context(paper)
    row = D.evaluate_row(ctx, "noise", 0.1, NoiseSpec(), n=3, t_end=2e4, seed=4)
    ref = estimate_prevalence(paper, 0.1, n=3, t_end=2e4, seed=4)
    np.testing.assert_array_equal(row["objectives"]["f"], ref.per_trajectory)


# -- dither and lockout (kernel remedies, docs/remedies.md) ----------------------------------
def test_dither_row_is_the_kernels_dither(paper):
    """A dither row runs refsync.simulate with Remedy('dither', level) on the untreated plant:
    its costs equal those of that simulation, and its switchings show per-cycle offsets."""
    from refsync.simulation import simulate
    assert D.parse_strategy("dither=0:1:3") == ("dither", [0.0, 0.5, 1.0])
    ctx = D.design_context(paper)
    row = D.evaluate_row(ctx, "dither", 0.5, NoiseSpec(), n=2, t_end=2e4, seed=4)
    assert row["plant"] == ctx.plant
    run = simulate(paper, 2e4, row["init"], n=2, seed=4, remedy=refsync.Remedy("dither", 0.5))
    ev = run.events
    off = ev.loc[(ev["case"] == 1) & (ev["valve"] == 1), "T_1"].to_numpy() - 5.0
    assert np.all(np.abs(off) <= 0.5 + 1e-9) and off.std() > 0.1  # a fresh offset per cycle
    ref = D.cost_objectives(run, ctx.plant, 2e4, 0.0)
    for k in ("share_above_t_u", "temperature_mean_c", "valve_cycles_per_hour"):
        np.testing.assert_array_equal(row["objectives"][k], ref[k])


def test_lockout_row_is_the_kernels_lockout():
    """A lockout row on the store plant: no two openings closer than the level unless forced
    by the overshoot, and the row's valve cycles are those of that simulation."""
    from refsync.simulation import simulate
    store = refsync.preset("store")
    assert D.parse_strategy("lockout=0:60:3") == ("lockout", [0.0, 30.0, 60.0])
    ctx = D.design_context(store)
    row = D.evaluate_row(ctx, "lockout", 60.0, NoiseSpec(), n=1, t_end=5e3, seed=2)
    run = simulate(store, 5e3, row["init"], n=1, seed=2, remedy=refsync.Remedy("lockout", 60.0))
    ev = run.events
    op = ev[(ev["case"] >= 1) & (ev["valve"] == 1)]
    T = np.array([r[f"T_{c}"] for c, (_, r) in zip(op["case"], op.iterrows())])
    close = np.diff(op["t"].to_numpy()) < 60.0 - 1e-9
    np.testing.assert_allclose(T[1:][close], 5.0 + 1.0, atol=1e-9)
    res = D.run_design(store, ["lockout=0:60:2"], n=1, t_end=5e3, seed=2)
    assert res.rows["valve_cycles_per_hour"].iloc[1] == pytest.approx(
        row["objectives"]["valve_cycles_per_hour"][0], rel=1e-12)


def test_kernel_remedy_levels_are_checked(paper):
    with pytest.raises(InputError, match=r"--strategy dither level: 2.6 is too large"):
        D.design_rows(["dither=0:2.6:2"], paper)
    with pytest.raises(InputError, match=r"--strategy lockout: -1"):
        D.design_rows(["lockout=-1:0:2"], paper)


# -- grid and targets --------------------------------------------------------------------------
def test_parse_strategy_levels_evenly_spaced():
    assert D.parse_strategy("noise=0:0.3:16")[1] == pytest.approx(np.linspace(0, 0.3, 16))
    assert D.parse_strategy("stagger=0.5:0.5:1") == ("stagger", [0.5])
    assert D.parse_strategy(" noise = 0 : 0.2 : 3 ")[1] == [0.0, 0.1, 0.2]


@pytest.mark.parametrize("text,words", [
    ("noise", ["malformed", "NAME=LO:HI:COUNT"]),
    ("noise=0:1", ["three numbers"]),
    ("noise=0:1:0", ["COUNT", "0"]),
    ("noise=1:0:3", ["HI", "not above LO"]),
    ("noise=0:1:1", ["LO == HI"]),
    ("calm=0:1:3", ["calm", "noise"]),
    ("noise=a:1:3", ["LO", "not a number"]),
])
def test_parse_strategy_errors(text, words):
    with pytest.raises(InputError) as e:
        D.parse_strategy(text)
    for w in words:
        assert w in str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("text,expected", [
    ("f<=0.5", ("f", "<=", 0.5)), ("chi < 0.4", ("chi", "<", 0.4)),
    ("starts_per_day>=1e2", ("starts_per_day", ">=", 100.0)), ("f>0", ("f", ">", 0.0)),
])
def test_parse_target(text, expected):
    t = D.parse_target(text, ["f", "chi", "starts_per_day"])
    assert (t.objective, t.op, t.value) == expected


def test_target_semantics():
    t = D.Target("f", "<=", 0.5)
    assert t.met(0.5) and not t.met(0.5000001) and not t.met(float("nan")) and not t.met(None)
    assert D.Target("f", "<", 0.5).met(0.49) and not D.Target("f", "<", 0.5).met(0.5)
    assert D.Target("f", ">", 0.5).met(0.6) and D.Target("f", ">=", 0.5).met(0.5)


def test_target_errors_list_the_allowed_names():
    with pytest.raises(InputError) as e:
        D.parse_target("starts<=120", ["f", "chi", "temperature_mean_c"], "--target")
    assert "'starts'" in str(e.value) and "f, chi, temperature_mean_c" in str(e.value)
    for bad in ("f=0.5", "f<=", "<=0.5", "f<=abc"):
        with pytest.raises(InputError):
            D.parse_target(bad, ["f"])


def test_metric_name_is_an_alias_of_f():
    t = D.parse_target("peak<=0.5", ["f", "chi"], aliases={"peak": "f"})
    assert t.objective == "f"


# -- the recommendation rule -----------------------------------------------------------------
def _rows(*items):
    return pd.DataFrame([dict(strategy=s, level=lv, f=f, share_above_t_u=c, temperature_mean_c=m)
                         for s, lv, f, c, m in items])


def test_recommendation_least_cost_among_rows_meeting_targets():
    rows = _rows(("noise", 0.0, 0.9, 0.01, 2.0), ("noise", 0.1, 0.4, 0.05, 2.1),
                 ("noise", 0.2, 0.2, 0.08, 2.2), ("stagger", 1.0, 0.3, 0.03, 1.9))
    rec = D.recommend(rows, [D.Target("f", "<=", 0.5)])
    assert (rec["strategy"], rec["level"], rec["cost"]) == ("stagger", 1.0, "share_above_t_u")
    assert rec["cost_value"] == 0.03 and rec["targets_met"][0]["target"] == "f<=0.5"


def test_recommendation_tie_breaker_then_smallest_level():
    rows = _rows(("noise", 0.3, 0.4, 0.05, 2.0), ("stagger", 1.0, 0.4, 0.05, 1.5),
                 ("stagger", 0.5, 0.4, 0.05, 1.5), ("noise", 0.2, 0.4, 0.05, 1.5))
    rec = D.recommend(rows, [D.Target("f", "<=", 0.5)])
    # same cost: mean temperature 1.5 beats 2.0; then the smallest level, 0.2
    assert (rec["strategy"], rec["level"]) == ("noise", 0.2)
    # with another cost there is no temperature tie-breaker: smallest |level| among equal costs
    rows["f2"] = 1.0
    rec = D.recommend(rows.assign(level=[0.3, -0.1, 0.5, 0.2]), [D.Target("f", "<=", 0.5)],
                      cost="f2")
    assert rec["level"] == -0.1 and "tie_breaker" not in rec


def test_recommendation_none_when_no_row_meets_every_target():
    rows = _rows(("noise", 0.0, 0.9, 0.01, 2.0), ("noise", 0.1, float("nan"), 0.0, 2.0))
    assert D.recommend(rows, [D.Target("f", "<=", 0.5)]) is None
    assert D.recommend(rows, [D.Target("f", "<=", 0.95), D.Target("temperature_mean_c", "<", 1)]) \
        is None


def test_mean_interval():
    m, lo, hi = D.mean_interval([1.0, 2.0, 3.0, np.nan])
    assert m == 2.0 and lo == pytest.approx(2 - 4.302652729911275 / np.sqrt(3))
    assert D.mean_interval([0.2, 0.2]) == (0.2, 0.2, 0.2)
    assert np.isnan(D.mean_interval([0.2])[1])
    assert D.mean_interval([0.0, 1.0], 0.0, 1.0)[1:] == (0.0, 1.0)
    assert D.mean_interval([-3.0, -1.0])[1] < -3  # no clipping by default (temperatures)


# -- the API and the CLI -----------------------------------------------------------------------
GRID = ["noise=0:0.2:3", "stagger=0:1:2"]


def test_one_simulation_per_row(paper, monkeypatch):
    import refsync.simulation as S
    calls = []
    real = S.simulate

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)
    monkeypatch.setattr(S, "simulate", counting)
    res = D.run_design(paper, GRID, targets=["f<=0.5"], cost="peak_mean", n=2,
                       t_end=1e4, seed=1)
    assert len(calls) == 5 and len(res.rows) == 5


def test_design_api_rows_and_files(paper, tmp_path):
    from refsync.analysis.design_report import write_design
    res = D.run_design(paper, GRID, targets=["f<=0.5"], cost="peak_mean", n=2,
                       t_end=1e4, seed=1)
    assert list(zip(res.rows["strategy"], res.rows["level"])) == [
        ("noise", 0.0), ("noise", 0.1), ("noise", 0.2), ("stagger", 0.0), ("stagger", 1.0)]
    # the untreated rows (level 0) of both remedies are the same simulation
    a, b = res.rows.iloc[0], res.rows.iloc[3]
    assert a["f"] == b["f"] == 1.0 and a["chi"] == pytest.approx(1.0, abs=1e-9)
    ds = res.to_xarray()
    assert ds["f_per_trajectory"].shape == (5, 2)
    written = write_design(res, tmp_path / "o")
    assert set(written) == {"design.nc", "design.json", "objectives.png", "tradeoff.png",
                            "report.md"}
    import xarray as xr
    with xr.open_dataset(written["design.nc"]) as back:
        np.testing.assert_array_equal(back["f"].values, res.rows["f"].to_numpy())
    report = written["report.md"].read_text()
    assert "Set **stagger = 1 degC**" in report and "| noise | 0.1 |" in report
    with pytest.raises(InputError, match="exists"):
        write_design(res, tmp_path / "o")


def test_cli_json_shape_and_overwrite(tmp_path):
    args = ["design", "--preset", "paper", "--strategy", GRID[0], "--strategy", GRID[1],
            "--target", "f<=0.5", "--target", "chi<=0.95", "--cost", "peak_mean",
            "--n", "2", "--t-end", "1e4", "--seed", "1", "--threads", "1",
            "--out", str(tmp_path / "o"), "--json"]
    p = cli(*args)
    assert p.returncode == 0, p.stderr
    o = json.loads(p.stdout)
    assert set(o) >= {"rows", "recommendation"} and len(o["rows"]) == 5
    names = list(o["objectives"])
    assert names[:2] == ["f", "chi"]
    for r in o["rows"]:
        assert r["strategy"] in ("noise", "stagger") and isinstance(r["level"], float)
        for k in names:
            assert k in r and f"{k}_ci_low" in r and f"{k}_ci_high" in r
    rec = o["recommendation"]
    assert rec["strategy"] == "stagger" and rec["level"] == 1.0
    assert [t["target"] for t in rec["targets_met"]] == ["f<=0.5", "chi<=0.95"]
    assert rec["cost"] == "peak_mean" and rec["cost_value"] is not None
    assert json.loads((tmp_path / "o" / "design.json").read_text())["rows"] == o["rows"]
    one_line_error(cli(*args), "exists", "--overwrite")


@pytest.mark.parametrize("extra,words", [
    (["--strategy", "dither=0:2.6:3"], ["dither", "too large", "[0, 2.5)"]),
    (["--strategy", "lockout=-5:60:3"], ["lockout", "-5"]),
    (["--strategy", "noise=0:0.2:3", "--target", "speed<=1"], ["speed", "allowed", "f, chi"]),
    (["--strategy", "noise=0:0.2:3", "--cost", "comfort"], ["--cost", "comfort"]),
    (["--strategy", "stagger=-9:0:2"], ["stagger", "infeasible"]),
    (["--strategy", "noise=0:3:2"], ["--strategy noise", "half-width"]),
    (["--strategy", "noise=0:0.2:3", "--metric", "nope"], ["--metric", "nope"]),
    ([], ["--strategy", "missing"]),
    (["--strategy", "noise=0:0.2:3", "--scheduler", "tcp://x:1"], ["--scheduler", "--store"]),
])
def test_cli_errors_are_one_line(capsys, extra, words):
    one_line_error(cli_in_process(capsys, "design", "--preset", "paper", "--cost", "f", *extra),
                   *words)


def test_cli_overwrite_in_process(capsys, tmp_path):
    args = ["design", "--preset", "paper", "--strategy", "noise=0:0.1:2", "--cost", "f",
            "--n", "1", "--t-end", "5e3", "--out", str(tmp_path)]
    first = cli_in_process(capsys, *args)
    assert first.returncode == 0 and "wrote" in first.stdout and "report.md" in first.stdout
    one_line_error(cli_in_process(capsys, *args), "exists", "--overwrite")
    before = (tmp_path / "design.json").stat().st_mtime_ns
    assert cli_in_process(capsys, *args, "--overwrite").returncode == 0
    assert (tmp_path / "design.json").stat().st_mtime_ns > before


# -- the sweep engine --------------------------------------------------------------------------
def test_store_on_a_dask_cluster_is_resumable(paper, tmp_path):
    from test_sweep_dask import Cluster
    from refsync.sweeps import read_log
    kw = dict(targets=["f<=0.5"], cost="peak_mean", n=3, t_end=1e4, seed=2)
    local = D.run_design(paper, GRID, **kw)
    cluster = Cluster(tmp_path)
    try:
        store = tmp_path / "store"
        first = D.run_design(paper, GRID, store=store, scheduler=cluster.address, chunk=2, **kw)
        assert first.store_counts == {"computed": 10, "reused": 0}
        pd.testing.assert_frame_equal(first.rows, local.rows)
        assert first.recommendation == local.recommendation
        used = {e["worker"] for e in read_log(store) if e["event"] == "chunk"}
        assert used and all(w and w.startswith("tcp://") for w in used)
        # lose two chunks (their completion markers): a rerun computes only those
        markers = sorted((store / "chunks").glob("*.done"))
        for m in markers[:2]:
            m.unlink()
        again = D.run_design(paper, GRID, store=store, scheduler=cluster.address, chunk=2, **kw)
        assert again.store_counts == {"computed": 2, "reused": 8}
        pd.testing.assert_frame_equal(again.rows, local.rows)
    finally:
        cluster.close()
    # a store of another design is refused, naming the flag
    with pytest.raises(InputError, match="other parameters"):
        D.run_design(paper, GRID, store=store, workers=1, chunk=2,
                     **{**kw, "n": 4})
    from refsync.sweeps import run_sweep
    with pytest.raises(InputError, match="holds a design store, not a sweep store"):
        run_sweep(store=store, workers=1, plants=["paper"], epsilon=[0.0], n=3, t_end=1e4)


# -- costs and the rack -------------------------------------------------------------------------
def test_row_costs_are_those_of_refsync_costs(paper):
    """The costs of a row come from refsync.analysis.costs on the same simulation as f: they
    equal estimate_costs at the same noise, seed and start, trajectory by trajectory."""
    from refsync.analysis.costs import estimate_costs
    ctx = D.design_context(paper)
    row = D.evaluate_row(ctx, "noise", 0.1, NoiseSpec(), n=3, t_end=2e4, seed=4)
    ref = estimate_costs(paper, 0.1, n=3, t_end=2e4, seed=4, init=list(ctx.init))
    for k in ("share_above_t_u", "temperature_mean_c", "valve_cycles_per_hour"):
        np.testing.assert_array_equal(row["objectives"][k], ref.per_trajectory[k].to_numpy())


def test_store_rows_carry_the_rack_costs():
    store = refsync.preset("store")
    res = D.run_design(store, ["noise=0:0.1:2", "stagger=1:1:1"],
                       targets=["starts_per_day<=1e5", "f<=1"], n=2, t_end=5e3, seed=1)
    cols = set(res.rows.columns)
    assert {"starts_per_day", "starts_per_day_ci_low", "pressure_p99_bar", "share_above_t_u",
            "temperature_mean_c", "valve_cycles_per_hour", "chi"} <= cols
    assert not any(c.startswith("peak_") for c in cols)  # the rack's pressure costs instead
    assert (res.rows["starts_per_day"] > 0).all()
    assert res.recommendation is not None  # every row meets these loose targets
    with pytest.raises(InputError, match="peak_mean"):
        D.run_design(store, ["noise=0:0.1:2"], targets=["peak_mean<=1"], n=1, t_end=1e3)


# -- the example, reduced ----------------------------------------------------------------
def test_noise_brings_f_below_half_near_0_14(paper):
    """The done-when example on a coarser grid and a shorter horizon (the full run is in
    docs/design.md): the recommended remedy is noise at a level in [0.12, 0.18], the least
    noise that brings f <= 0.5 (its cost, the time above T_u, grows with the level)."""
    res = D.run_design(paper, ["noise=0.1:0.2:6"], targets=["f<=0.5"], n=10, t_end=1e5, seed=1)
    rec = res.recommendation
    assert rec["strategy"] == "noise" and 0.12 <= rec["level"] <= 0.18
    below = res.rows[res.rows["level"] < rec["level"]]
    assert (below["f"] > 0.5).all()
    assert res.rows["share_above_t_u"].is_monotonic_increasing


def test_costs_count_time_above_the_untreated_cut_in(paper):
    """A stagger that raises case 2's band (level < 0) keeps it above the design T_u = 5 for
    part of every cycle: that counts as time above T_u; lowering the band (level > 0) does
    not."""
    ctx = D.design_context(paper)
    up = D.evaluate_row(ctx, "stagger", -0.5, NoiseSpec(), n=1, t_end=2e4)["objectives"]
    down = D.evaluate_row(ctx, "stagger", 0.5, NoiseSpec(), n=1, t_end=2e4)["objectives"]
    assert up["share_above_t_u"][0] > 0.01
    assert abs(down["share_above_t_u"][0]) < 1e-12
    assert up["temperature_max_c"][0] == pytest.approx(5.5, abs=1e-9)
