"""Prevalence of synchronization f(eps): the paper's claims, the confidence intervals'
coverage on synthetic data, the API contract and the command's errors."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import refsync
from refsync.analysis import prevalence as prev
from refsync.analysis.prevalence import (PrevalenceResult, confidence_interval,
                                         estimate_prevalence, non_increasing_within_ci,
                                         prevalence_curve)
from refsync.errors import InputError


@pytest.fixture(scope="module")
def curve(paper):
    # A modest grid, n and horizon: the claims must hold already here (about 1 s).
    return prevalence_curve(paper, [0.0, 0.01, 0.05, 0.1, 0.2, 0.3], n=8, t_end=4e4, seed=3)


def test_f0_is_one_from_synchronized_start(curve):
    r0 = curve[0]
    assert r0.epsilon == 0.0 and r0.f == 1.0 and (r0.ci_low, r0.ci_high) == (1.0, 1.0)
    assert np.all(r0.per_trajectory == 1.0)
    assert r0.init == pytest.approx([0.0, 0.0, 15.2331], abs=1e-4)
    # No synchronized dwell episode ends: each trajectory's one run is censored at t_end.
    assert r0.dwell["n_sync_episodes"] == 0 and r0.dwell["n_sync_censored"] == 8
    assert r0.dwell["sync_censored_max_s"] > 0.99 * r0.t_end


def test_f_non_increasing_within_ci(curve):
    assert non_increasing_within_ci(curve)
    assert curve[-1].f < 0.5 < curve[0].f  # and it does decrease over the grid


def test_eps_001_indistinguishable_from_deterministic(curve):
    """At the reported precision (3 decimals) f(0.01) equals f(0) = 1, with its interval."""
    r = curve[1]
    assert r.epsilon == 0.01
    assert round(r.f, 3) == round(curve[0].f, 3) == 1.0
    assert round(r.ci_low, 3) == 1.0
    assert r.n_peaks == curve[0].n_peaks


def test_result_contract(curve):
    r = curve[3]
    assert isinstance(r, PrevalenceResult)
    assert (r.n, r.t_end, r.clock, r.metric) == (8, 4e4, "distance", "peak")
    assert r.per_trajectory.shape == (8,)
    assert r.f == pytest.approx(np.mean(r.per_trajectory))
    assert 0.0 <= r.ci_low <= r.f <= r.ci_high <= 1.0
    for k in ("sync_mean_s", "sync_median_s", "sync_p90_s", "desync_mean_s", "desync_median_s",
              "n_sync_episodes", "n_desync_episodes"):
        assert k in r.dwell
    d = r.to_dict()
    for k in ("epsilon", "f", "ci_low", "ci_high", "n", "t_end", "clock", "metric", "dwell", "seed"):
        assert k in d
    json.dumps(d, allow_nan=False)
    # Dwell times tile each trajectory from its first counted episode to t_end.
    dt = r.dwell_times
    total = dt.sync_s.sum() + dt.desync_s.sum() + dt.censored_sync_s.sum() + dt.censored_desync_s.sum()
    assert 8 * (r.t_end - 400.0) < total <= 8 * r.t_end


def test_common_random_numbers_and_batches(paper, monkeypatch):
    """The same seed gives the same per-trajectory values whatever the batch size (trajectory
    r always uses stream seed_offset + r)."""
    noise = refsync.NoiseSpec(0.15)
    a = estimate_prevalence(paper, noise, n=5, t_end=2e4, seed=11)
    monkeypatch.setattr(prev, "BATCH", 2)
    b = estimate_prevalence(paper, noise, n=5, t_end=2e4, seed=11)
    np.testing.assert_array_equal(a.per_trajectory, b.per_trajectory)
    c = estimate_prevalence(paper, noise, n=3, t_end=2e4, seed=11, seed_offset=2)
    np.testing.assert_array_equal(a.per_trajectory[2:], c.per_trajectory)


def test_other_metrics_and_burn_in(paper):
    for metric in ("overlap", "phase"):
        r0 = estimate_prevalence(paper, 0.0, n=2, t_end=2e4, metric=metric)
        # 1 on the orbit over whole periods; the horizon ends 0.22 of a period after its last
        # open interval, which lowers the overlap's time average by 0.22 * 269 s / 2e4 s.
        assert r0.metric == metric and r0.f == pytest.approx(1.0, abs=2 * 269.46 / 2e4)
        r2 = estimate_prevalence(paper, 0.25, n=4, t_end=2e4, metric=metric, seed=2)
        assert r2.f < r0.f
    r = estimate_prevalence(paper, 0.0, n=2, t_end=2e4, burn_in=1e4)
    assert r.f == 1.0 and r.burn_in == 1e4
    assert r.n_peaks == pytest.approx(2 * 1e4 / 269.46, abs=4)


@pytest.mark.parametrize("kwargs", [
    {"n": 0}, {"t_end": 0.0}, {"t_end": math.inf}, {"t_end": math.nan},
    {"burn_in": 2e4}, {"burn_in": -1.0}, {"metric": "nope"}, {"ci_method": "nope"},
])
def test_api_bad_input(paper, kwargs):
    args = {"n": 2, "t_end": 2e4} | kwargs
    with pytest.raises(InputError):
        estimate_prevalence(paper, 0.1, **args)


@pytest.mark.parametrize("eps", [[], [0.1, 0.05], [0.1, 0.1], [-0.1], [2.5], [0, 3.0]])
def test_curve_bad_eps(paper, eps):
    with pytest.raises(InputError):
        prevalence_curve(paper, eps, n=2, t_end=1e4)


def coverage(draw, mean, replicates, method="t", seed=0):
    rng = np.random.default_rng(seed)
    hits = 0
    for k in range(replicates):
        _, lo, hi = confidence_interval(draw(rng), method, seed=k)
        hits += lo <= mean <= hi
    return hits / replicates


def test_t_interval_coverage_synthetic():
    """Hypothesis: the 95 % Student-t interval on 20 i.i.d. per-trajectory values covers their
    mean with probability 0.95. Over 2000 replicates the hit count is Binomial(2000, 0.95), sd
    0.0049 in coverage; the test accepts [0.93, 0.97] (4 sd: false-failure rate about 1e-4 if
    the coverage were exactly 0.95; the t approximation itself is off by < 0.005 for these
    distributions). Values: Beta(2, 5) (a share with mean 2/7) and Bernoulli(1/2) (a
    trajectory entirely synchronized or not). Fixed seeds make the test deterministic."""
    assert 0.93 <= coverage(lambda r: r.beta(2, 5, 20), 2 / 7, 2000, seed=1) <= 0.97
    assert 0.93 <= coverage(lambda r: r.binomial(1, 0.5, 20).astype(float), 0.5, 2000,
                            seed=2) <= 0.97


def test_bca_interval_coverage_synthetic():
    """Hypothesis: the BCa bootstrap interval's coverage is near 0.95 (BCa undercovers a little
    at n = 20, about 0.93-0.94). 300 replicates: sd 0.013; accepted [0.90, 0.99] (about 3 sd
    below 0.94 and beyond 0.95 + 3 sd). Fixed seed."""
    assert 0.90 <= coverage(lambda r: r.beta(2, 5, 20), 2 / 7, 300, "bca", seed=7) <= 0.99


def test_degenerate_intervals():
    assert confidence_interval([1.0] * 5) == (1.0, 1.0, 1.0)
    assert confidence_interval([0.0, 0.0]) == (0.0, 0.0, 0.0)
    f, lo, hi = confidence_interval([0.3])
    assert f == 0.3 and math.isnan(lo) and math.isnan(hi)
    f, lo, hi = confidence_interval([1.0, 1.0, 0.2])
    assert hi == 1.0 and lo < f  # clipped to [0, 1]
    f, lo, hi = confidence_interval([1.0, 1.2, 0.9], upper=None)
    assert hi > 1.0
    assert confidence_interval([np.nan, 0.5, 0.5]) == (0.5, 0.5, 0.5)


# --- the command -------------------------------------------------------------------------

def cli(*args):
    return subprocess.run([sys.executable, "-m", "refsync.cli.main", *args], capture_output=True,
                          text=True, timeout=600)


def test_cli_json_and_plot(tmp_path):
    png = tmp_path / "f.png"
    p = cli("prevalence", "--preset", "paper", "--clock", "distance", "--epsilon", "0,0.2",
            "--n", "3", "--t-end", "2e4", "--seed", "1", "--json", "--plot", str(png))
    assert p.returncode == 0, p.stderr
    o = json.loads(p.stdout)
    assert [r["epsilon"] for r in o] == [0.0, 0.2]
    for r in o:
        for k in ("epsilon", "f", "ci_low", "ci_high", "n", "t_end", "clock", "metric", "dwell"):
            assert k in r
    assert o[0]["f"] == 1.0 and o[1]["f"] < 1.0
    assert png.stat().st_size > 10_000
    p = cli("prevalence", "--epsilon", "0,0.2", "--n", "2", "--t-end", "1e4", "--plot", str(png))
    assert p.returncode == 2 and "--overwrite" in p.stderr


@pytest.mark.parametrize("args, word", [
    (["--epsilon", ""], "--epsilon"),
    (["--epsilon", "0.1,0.05"], "sorted"),
    (["--epsilon", "0,0.1,0.1"], "duplicated"),
    (["--epsilon", "-0.1"], "--epsilon"),
    (["--epsilon", "2.5"], "--epsilon"),
    (["--epsilon", "0,abc"], "--epsilon"),
    (["--n", "0"], "--n"),
    (["--t-end", "0"], "--t-end"),
    (["--t-end", "inf"], "--t-end"),
    (["--t-end", "nan"], "--t-end"),
    (["--burn-in", "1e4", "--t-end", "1e4"], "--burn-in"),
    (["--metric", "kuramoto"], "--metric"),
    (["--clock", "wall"], "--clock"),
    (["--cases", "1"], "--cases"),
    (["--plot", "f.txt"], "--plot"),
    (["--plot", "/nonexistent/dir/f.png"], "--plot"),
])
def test_cli_bad_input_one_line_exit_2(args, word, capsys):
    from refsync.cli.main import main
    with pytest.raises(SystemExit) as e:
        main(["prevalence", "--n", "2", "--t-end", "1e4", *args])
    err = capsys.readouterr().err
    assert e.value.code == 2
    assert err.count("\n") == 1 and word in err and "Traceback" not in err


def test_cli_prints_the_peak_levels_notes(tmp_path):
    """A rack plant whose lone-case peaks reach the threshold: the table says so under the
    peak levels (analysis/levels.py), so the user knows to prefer chi."""
    from click.testing import CliRunner
    from refsync.cli.main import cli
    config = tmp_path / "rack-pair.toml"
    config.write_text('preset = "physical"\n[compressor]\nstages = 4\nalpha_stage = 0.014\n'
                      'beta_0 = 0.008695652173913044\nbeta_stage = -0.0012173913043478262\n'
                      'p_on = 1.0\np_off = 0.6\nmin_step_s = 30\n')
    res = CliRunner().invoke(cli, ["prevalence", "--config", str(config), "--epsilon", "0",
                                   "--n", "2", "--t-end", "5e3"])
    assert res.exit_code == 0, res.output
    notes = [line for line in res.output.splitlines() if line.startswith("  note: ")]
    assert any("above the threshold" in line and "chi" in line for line in notes)
    res = CliRunner().invoke(cli, ["prevalence", "--epsilon", "0", "--n", "2", "--t-end", "5e3"])
    assert res.exit_code == 0 and "note:" not in res.output  # the paper preset has none
