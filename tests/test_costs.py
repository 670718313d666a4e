"""Costs from the event record: exact integrals against dense quadrature, identities, windows,
intervals, the CLI."""
import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

import refsync
from refsync.analysis.costs import estimate_costs, summarize, trajectory_costs
from refsync.cli.main import main
from refsync.model.compressor import Compressor
from refsync.noise.thickening import NoiseSpec
from refsync.reference.ivp import simulate_ivp

INIT = [0.0, 2.5, 0.8]
T_END = 3000.0


@pytest.fixture(scope="module")
def rack_plant():
    return refsync.preset("physical").with_compressor(
        Compressor.from_stage_flow(4, 0.07, p_on=1.0, p_off=0.6, min_step_s=30.0))


@pytest.fixture(scope="module")
def rack_events(rack_plant):
    return simulate_ivp(rack_plant, T_END, INIT)


def dense_path(plant, events, init, t_end, per_second=20):
    """The trajectory on a fine grid, integrated numerically between the recorded events."""
    arr = plant.as_arrays()
    rack = plant.compressor
    N = plant.n_cases
    d, s = np.zeros(N), rack.start_stages if rack else None
    x = np.asarray(init, float)
    bounds = np.r_[0.0, events["t"].to_numpy(), t_end]
    rows = events.to_dict("records")
    ts, xs = [], []
    for k in range(len(bounds) - 1):
        al, be = (rack.alpha(s), rack.beta(s)) if rack else (plant.alpha, plant.beta)

        def rhs(t, y, d=d.copy(), al=al, be=be):
            T, P = y[:N], y[N]
            return np.r_[-arr["a"] * T + arr["b"] - d * (arr["c"] * T - arr["d"] * P - arr["e"]),
                         -al * P + be + arr["m"] @ d]
        grid = np.linspace(bounds[k], bounds[k + 1], max(3, int((bounds[k + 1] - bounds[k]) * per_second)))
        if bounds[k + 1] > bounds[k]:
            sol = solve_ivp(rhs, (bounds[k], bounds[k + 1]), x, t_eval=grid, rtol=1e-11, atol=1e-12)
            ts.append(sol.t)
            xs.append(sol.y.T)
        if k < len(rows):
            r = rows[k]
            x = np.array([r[f"T_{i}"] for i in range(1, N + 1)] + [r["P"]])
            if r["case"] == 0:
                s = r["stages"]
            else:
                d[r["case"] - 1] = r["valve"]
    return np.concatenate(ts), np.concatenate(xs)


def time_mean(t, y, lo):
    m = t > lo
    t, y = np.r_[lo, t[m]], np.r_[np.interp(lo, t, y), y[m]]
    return np.sum((y[1:] + y[:-1]) / 2 * np.diff(t)) / (t[-1] - t[0])


def test_rack_costs_match_dense_quadrature(rack_plant, rack_events):
    burn = 250.0
    c = trajectory_costs(rack_plant, rack_events, INIT, T_END, burn_in=burn)
    t, X = dense_path(rack_plant, rack_events, INIT, T_END)
    assert c["pressure_mean_bar"] == pytest.approx(time_mean(t, X[:, 2], burn), abs=1e-5)
    for i in (1, 2):
        assert c[f"temperature_mean_c_{i}"] == pytest.approx(time_mean(t, X[:, i - 1], burn), abs=1e-5)
    assert c["pressure_max_bar"] == pytest.approx(X[t >= burn, 2].max(), abs=1e-9)
    # 99th percentile of P on the grid (time-weighted by the uniform grid within intervals).
    assert c["pressure_p99_bar"] == pytest.approx(np.quantile(X[t >= burn, 2], 0.99), abs=5e-3)


def test_rack_identities(rack_plant, rack_events):
    c = trajectory_costs(rack_plant, rack_events, INIT, T_END)
    shares = [c[f"share_stages_{s}"] for s in range(5)]
    assert sum(shares) == pytest.approx(1.0, abs=1e-12)
    assert c["mean_stages"] == pytest.approx(sum(s * x for s, x in enumerate(shares)), abs=1e-12)
    stage = rack_events[rack_events["case"] == 0]
    day = 86400.0 / T_END
    assert c["starts_per_day"] == pytest.approx((stage["valve"] == 1).sum() * day)
    assert c["stage_changes_per_day"] == pytest.approx(len(stage) * day)
    opens = rack_events[(rack_events["case"] == 1) & (rack_events["valve"] == 1)]
    assert c["valve_cycles_per_hour_1"] == pytest.approx(len(opens) * 3600.0 / T_END)
    # Deterministic: the valves switch at the band's edges, so no time above T_u.
    assert c["share_above_t_u"] < 1e-12 and c["temperature_max_c"] == pytest.approx(5.0)


def test_windows_add_up(rack_plant, rack_events):
    """Integrals are additive: [0, b] and [b, T] make [0, T] (checks the burn-in clip)."""
    b = 1234.5
    whole = trajectory_costs(rack_plant, rack_events, INIT, T_END)
    tail = trajectory_costs(rack_plant, rack_events, INIT, T_END, burn_in=b)
    head = trajectory_costs(rack_plant, rack_events[rack_events["t"] <= b], INIT, b)
    for key in ("pressure_mean_bar", "temperature_mean_c", "mean_stages", "share_stages_1"):
        assert whole[key] * T_END == pytest.approx(head[key] * b + tail[key] * (T_END - b), rel=1e-10)


def test_fixed_capacity_costs_against_samples():
    plant = refsync.preset("physical", 3)
    noise = NoiseSpec(epsilon=0.2)
    res = estimate_costs(plant, noise, n=3, t_end=1e4, seed=5)
    run = refsync.simulate(plant, 1e4, [res.init], noise=noise, n=3, seed=5, sample_dt=0.05)
    per = res.per_trajectory
    P, T = run.samples["P"].values, run.samples["T"].values
    np.testing.assert_allclose(per["pressure_mean_bar"], P.mean(axis=1), atol=2e-4)
    np.testing.assert_allclose(per["share_above_t_u"], (T > 5.0).mean(axis=(1, 2)), atol=2e-4)
    np.testing.assert_allclose(per["temperature_max_c"], T.max(axis=(1, 2)), atol=2e-3)
    assert (per["temperature_max_c"] >= T.max(axis=(1, 2)) - 1e-12).all()
    # No rack: the compressor values are undefined, no stage shares.
    assert per["starts_per_day"].isna().all()
    assert not any(c.startswith("share_stages") for c in per.columns)
    d = res.to_dict()
    assert d["starts_per_day"] is None and d["rack"] is False
    ds = res.to_xarray()
    assert ds["share_above_t_u_case"].shape == (3, 3)
    assert "provenance" in ds.attrs and res.to_pandas().attrs["provenance"]["n_cases"] == 3


def test_summary_intervals_do_not_clip_negative_temperatures():
    values = pd.DataFrame({"temperature_mean_c": [-2.0, -1.0, -1.5, -1.2],
                           "share_above_t_u": [0.0, 0.01, 0.02, 0.0]})
    s = summarize(values)
    assert s["temperature_mean_c"] == pytest.approx(-1.425)
    assert s["temperature_mean_c_ci_low"] < -1.425 < s["temperature_mean_c_ci_high"] < 0
    assert s["share_above_t_u_ci_low"] == 0.0  # a share's interval is clipped to [0, 1]


def test_costs_cli_json(capsys):
    assert main(["costs", "--preset", "paper", "--epsilon", "0,0.1", "--n", "2", "--t-end", "5e3",
                 "--seed", "1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["epsilon"] for r in rows] == [0.0, 0.1]
    for key in ("pressure_p99_bar", "valve_cycles_per_hour", "share_above_t_u"):
        assert all(f"{key}_ci_low" in r and f"{key}_ci_high" in r for r in rows)
    assert rows[0]["starts_per_day"] is None


def test_costs_cli_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["costs", "--preset", "paper", "--epsilon", "0.1,0", "--n", "2"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("refsync: error: --epsilon") and err.count("\n") == 1


def test_sweep_reports_a_cost(tmp_path, capsys):
    """refsync sweep --metric <cost>: f is that cost's ensemble mean, as estimate_costs gives
    it with the task's seed."""
    code = main(["sweep", "--preset", "paper", "--epsilon", "0.1", "--n", "3", "--t-end", "5e3",
                 "--seed", "1", "--metric", "pressure_p99_bar", "--store", str(tmp_path / "s"),
                 "--workers", "1", "--json"])
    assert code == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["metric"] == "pressure_p99_bar"
    direct = estimate_costs(refsync.preset("paper"), NoiseSpec(epsilon=0.1), n=3, t_end=5e3,
                            seed=row["task_seed"])
    assert row["f"] == pytest.approx(direct.summary["pressure_p99_bar"], rel=1e-12)
    assert row["ci_low"] == pytest.approx(direct.summary["pressure_p99_bar_ci_low"], rel=1e-12)
