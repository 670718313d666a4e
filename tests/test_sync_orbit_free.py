"""Orbit-free synchronization measures (chi, the open-valve distribution and its coincidence
ratio, the episode peak statistics) with known answers, and prevalence / sweep on plants
without a synchronized orbit."""
import dataclasses
import itertools
import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import refsync
from refsync.analysis.prevalence import estimate_prevalence, prevalence_curve
from refsync.analysis.sync import (METRICS, ORBIT_FREE_METRICS, cooling_episodes,
                                   episode_peak_stats, open_valve_distribution, poisson_binomial,
                                   spread_start, synchrony_index, valve_occupancy)
from refsync.errors import InputError
from refsync.model.config import plant_from_dict


def table(rows, N=2):
    """Event table from rows (trajectory, t, case, valve, P); j counts per trajectory."""
    df = pd.DataFrame(rows, columns=["trajectory", "t", "case", "valve", "P"])
    df["j"] = df.groupby("trajectory").cumcount() + 1
    for i in range(1, N + 1):
        df[f"T_{i}"] = 0.0
    return df[["trajectory", "t", "j", "case", "valve"] + [f"T_{i}" for i in range(1, N + 1)]
              + ["P"]]


# Case 1 open on [10, 30) and [80, 100); case 2 open on [20, 50). On [0, 100] s:
# duties 0.4 and 0.3; n = 0, 1, 2 open for 40, 50 and 10 s.
HAND = table([(0, 10, 1, 1, 0.1), (0, 20, 2, 1, 5.0), (0, 30, 1, 0, 12.0), (0, 50, 2, 0, 11.0),
              (0, 80, 1, 1, 0.2)])


def test_occupancy_of_hand_built_table():
    occ = valve_occupancy(HAND, 2, 100.0)
    np.testing.assert_allclose(occ.duty, [[0.4, 0.3]])
    np.testing.assert_allclose(occ.open_share, [[0.4, 0.5, 0.1]])
    # Var[n] = 0.9 - 0.7^2 = 0.41, N sum p(1-p) = 2 (0.24 + 0.21) = 0.9.
    np.testing.assert_allclose(occ.chi(), [math.sqrt(0.41 / 0.9)])
    # Both open 0.1 of the time; chance p1 p2 = 0.12.
    np.testing.assert_allclose(occ.coincidence(), [0.1 / 0.12])
    np.testing.assert_allclose(occ.baseline(), [[0.6 * 0.7, 0.4 * 0.7 + 0.6 * 0.3, 0.12]])
    np.testing.assert_allclose(occ.total_variation(), [0.5 * (0.02 + 0.04 + 0.02)])
    # From 25 s: duties 25/75 and 25/75; n = 0, 1, 2 for 30, 40, 5 s.
    late = valve_occupancy(HAND, 2, 100.0, burn_in=25.0)
    np.testing.assert_allclose(late.duty, [[1 / 3, 1 / 3]])
    np.testing.assert_allclose(late.open_share, [[30 / 75, 40 / 75, 5 / 75]])
    d = open_valve_distribution(HAND, 2, 100.0)
    assert list(d.columns) == ["trajectory", "k", "share", "baseline"] and len(d) == 3


def test_valves_open_at_the_start_and_empty_trajectories():
    # Case 1 open from t0 until 30 s; trajectory 1 has no event (valves closed throughout).
    ev = table([(0, 30, 1, 0, 9.0), (0, 60, 2, 1, 0.1)])
    occ = valve_occupancy(ev, 2, 100.0, n_trajectories=2)
    np.testing.assert_allclose(occ.duty, [[0.3, 0.4], [0.0, 0.0]])
    np.testing.assert_allclose(occ.open_share, [[0.3, 0.7, 0.0], [1.0, 0.0, 0.0]])
    assert np.isnan(occ.chi()[1]) and np.isnan(occ.coincidence()[1])


def test_stage_change_rows_are_ignored():
    """Rows with case 0 (compressor stage changes) change no valve; their P still counts in
    an episode's peak."""
    rack = pd.concat([HAND, table([(0, 40, 0, 0, 13.0), (0, 90, 0, 1, 0.5)])])
    rack = rack.sort_values("t", kind="stable").reset_index(drop=True)
    rack["j"] = np.arange(1, len(rack) + 1)
    a, b = valve_occupancy(HAND, 2, 100.0), valve_occupancy(rack, 2, 100.0)
    np.testing.assert_array_equal(a.duty, b.duty)
    np.testing.assert_array_equal(a.open_share, b.open_share)
    ep = cooling_episodes(rack, 2)
    assert list(ep["start_s"]) == [10, 80] and list(ep["peak_P"]) == [13.0, 0.5]


def test_poisson_binomial_by_enumeration():
    p = np.array([0.1, 0.5, 0.25, 0.9])
    want = np.zeros(5)
    for bits in itertools.product((0, 1), repeat=4):
        want[sum(bits)] += np.prod(np.where(bits, p, 1 - p))
    np.testing.assert_allclose(poisson_binomial(p), want, atol=1e-15)
    np.testing.assert_allclose(poisson_binomial(np.vstack([p, p]))[1], want, atol=1e-15)


def test_episode_peak_statistics():
    ev = table([(0, 10, 1, 1, 0.1), (0, 20, 1, 0, 10.0), (0, 50, 2, 1, 0.1), (0, 60, 2, 0, 14.0),
                (1, 10, 1, 1, 0.1)])
    st = episode_peak_stats(cooling_episodes(ev, 2), 2)
    assert st["mean"][0] == 12.0 and st["max"][0] == 14.0 and st["count"].tolist() == [2, 0]
    assert st["p99"][0] == pytest.approx(10.0 + 0.99 * 4.0)
    assert np.isnan(st["mean"][1])  # no complete episode


def test_chi_from_events_equals_chi_from_sampled_valves(paper):
    """The exact time integrals against the same integrals over valve states sampled every
    0.05 s: each switching misplaces at most 0.05 s, ~300 switchings in 2e4 s, so the shares
    agree to ~1e-3."""
    t_end = 2e4
    run = refsync.simulate(paper, t_end, [[0.0, 0.0, 15.23]], noise=refsync.NoiseSpec(0.2), n=3,
                           seed=4, sample_dt=0.05, progress=False)
    chi = synchrony_index(run.events, 2, t_end, n_trajectories=3, init_valves=run.init_valves)
    valves = run.samples["valve"].transpose("trajectory", "time", "case").values.astype(float)
    s = valves.mean(axis=2)
    sampled = np.sqrt(s.var(axis=1) / valves.var(axis=1).mean(axis=1))
    assert np.all((chi > 0.3) & (chi < 0.99))  # noise has desynchronized part of each run
    np.testing.assert_allclose(chi, sampled, atol=1e-3)


def test_paper_orbit_gives_chi_one(paper):
    r = estimate_prevalence(paper, 0.0, n=2, t_end=2e4, metric="chi")
    assert r.f >= 0.95 and r.f == pytest.approx(1.0, abs=1e-9) and r.init_source == "orbit"
    c = estimate_prevalence(paper, 0.0, n=1, t_end=2e4, metric="coincidence")
    # Both valves open together, each open for the orbit's open phase once per whole period
    # (the horizon ends in a closed phase): the ratio is 1 / duty.
    o = refsync.find_orbit(paper)
    duty = math.floor(2e4 / o.period_s) * o.open_duration_s / 2e4
    assert c.f == pytest.approx(1 / duty, rel=1e-9)
    pk = estimate_prevalence(paper, 0.0, n=1, t_end=2e4, metric="peak_max")
    assert pk.f == pytest.approx(15.2331, abs=1e-4)


def uncoupled(n_cases=10):
    """The paper's case with d = 0: the pressure does not act on the temperatures, so the
    cases are independent oscillators."""
    p = refsync.preset("paper", n_cases)
    return p.replace(cases=tuple(dataclasses.replace(c, d=0.0) for c in p.cases), name="d0")


def test_uncoupled_cases_are_independent():
    """Independent noisy oscillators started spread over the band: chi near 1/sqrt(N) and
    the open-valve distribution near the Poisson-binomial law of the measured duties. The
    bounds (0.2 for chi, 0.03 per k) are the issue's and about 3x the deviations measured at
    these seeds (chi 0.308, largest share deviation 0.011)."""
    plant = uncoupled(10)
    r = estimate_prevalence(plant, 0.2, n=10, t_end=2e5, metric="chi", seed=3)
    assert r.init_source == "spread" and r.init == spread_start(plant)
    assert abs(r.f - 1 / math.sqrt(10)) < 0.2
    run = refsync.simulate(plant, 2e5, [spread_start(plant)], noise=refsync.NoiseSpec(0.2),
                           n=10, seed=3, progress=False)
    occ = valve_occupancy(run.events, 10, 2e5, n_trajectories=10, init_valves=run.init_valves)
    np.testing.assert_allclose(occ.chi(), r.per_trajectory)
    assert np.max(np.abs(occ.open_share.mean(0) - occ.baseline().mean(0))) < 0.03
    assert abs(np.mean(occ.coincidence()) - 1.0) < 0.1
    # Deterministic and spread, the same cases keep their spread: chi below 1/sqrt(N) (0.214).
    r0 = estimate_prevalence(plant, 0.0, n=1, t_end=2e5, metric="chi")
    assert r0.f < 1 / math.sqrt(10) - 0.05


HETERO = {"preset": "physical", "n_cases": 10, "name": "hetero",
          "distribution": {"seed": 2, "T_u": {"uniform": [4.6, 5.4]},
                           "b": {"uniform": [0.022, 0.027]}}}


def test_heterogeneous_plant_all_orbit_free_metrics():
    plant = plant_from_dict(HETERO)
    for metric in ORBIT_FREE_METRICS:
        r = estimate_prevalence(plant, 0.1, n=2, t_end=1e4, metric=metric)
        assert r.metric == metric and r.init_source == "spread" and math.isfinite(r.f)
        assert r.base == "physical" and r.levels == {} and r.n_peaks > 0
        json.dumps(r.to_dict(), allow_nan=False)
    given = spread_start(plant)
    given[0] = 1.0
    r = estimate_prevalence(plant, 0.1, n=2, t_end=1e4, metric="chi", init=given)
    assert r.init_source == "given" and r.init == given


def test_orbit_metrics_without_orbit_name_the_orbit_free_ones():
    plant = plant_from_dict(HETERO)
    with pytest.raises(InputError) as exc:
        prevalence_curve(plant, [0.1], n=2, t_end=1e4, metric="peak", metric_source="--metric")
    msg = str(exc.value)
    assert "\n" not in msg and "--metric" in msg and "'peak'" in msg
    assert all(m in msg for m in ORBIT_FREE_METRICS)


def test_metric_names():
    assert set(METRICS) == {"peak", "overlap"} | set(ORBIT_FREE_METRICS)


# --- the commands ------------------------------------------------------------------------

def cli(*args):
    return subprocess.run([sys.executable, "-m", "refsync.cli.main", *args], capture_output=True,
                          text=True, timeout=600)


def hetero_file(tmp_path):
    path = tmp_path / "hetero.toml"
    path.write_text('preset = "physical"\nname = "hetero"\nn_cases = 10\n[distribution]\nseed = 2\n'
                    'T_u = { uniform = [4.6, 5.4] }\nb = { uniform = [0.022, 0.027] }\n')
    return path


def test_cli_chi_on_a_distribution_plant(tmp_path):
    cfg = hetero_file(tmp_path)
    common = ["prevalence", "--config", str(cfg), "--metric", "chi", "--epsilon", "0,0.1",
              "--n", "2", "--t-end", "1e4", "--json"]
    p = cli(*common)
    assert p.returncode == 0, p.stderr
    o = json.loads(p.stdout)
    assert [r["metric"] for r in o] == ["chi", "chi"]
    assert all(k in o[0] for k in ("f", "ci_low", "ci_high", "init", "init_source", "base"))
    assert o[0]["init_source"] == "spread" and o[0]["base"] == "physical"
    init = ",".join(["2.5"] * 10 + ["1.0"])
    p = cli(*common, "--init", init)
    assert p.returncode == 0, p.stderr
    o = json.loads(p.stdout)
    assert o[0]["init_source"] == "given" and o[0]["init"] == [2.5] * 10 + [1.0]
    p = cli("prevalence", "--config", str(cfg), "--epsilon", "0.1", "--n", "2", "--t-end", "1e4")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "chi" in p.stderr


def test_cli_sweep_chi_on_a_distribution_plant(tmp_path):
    cfg = hetero_file(tmp_path)
    p = cli("sweep", "--preset", f"{cfg},paper", "--epsilon", "0,0.1", "--n", "2", "--t-end",
            "5e3", "--metric", "chi", "--workers", "1", "--store", str(tmp_path / "s"), "--json")
    assert p.returncode == 0, p.stderr
    o = json.loads(p.stdout)
    assert len(o) == 4 and all(r["metric"] == "chi" for r in o)
    paper0 = [r for r in o if r["plant"] == "paper" and r["epsilon"] == 0.0][0]
    assert paper0["f"] == pytest.approx(1.0)
    assert all(0.0 < r["f"] <= 1.0 for r in o)
