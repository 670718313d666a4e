"""Synchronization measures on hand-built event tables with known answers, and the two peak
levels against the orbit analysis and an independent integration."""
import math

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

import refsync
from refsync.analysis.levels import PeakLevels, peak_levels
from refsync.analysis.sync import (cooling_episodes, dwell_times, orbit_pair_open_share,
                                   pair_open_share, peak_share, phase_order)
from refsync.errors import InputError


def table(rows, N=2):
    """Event table from rows (trajectory, t, case, valve, P); j counts per trajectory."""
    df = pd.DataFrame(rows, columns=["trajectory", "t", "case", "valve", "P"])
    df["j"] = df.groupby("trajectory").cumcount() + 1
    for i in range(1, N + 1):
        df[f"T_{i}"] = 0.0
    return df[["trajectory", "t", "j", "case", "valve"] + [f"T_{i}" for i in range(1, N + 1)] + ["P"]]


LEVELS = PeakLevels(sync=15.23, single=9.69, threshold=12.46, p_in=0.08, p_in_method="test",
                    single_by_case=(9.69, 9.69), single_observed=9.69, by_count={1: 9.69, 2: 15.23},
                    period_s=270.0)

# Trajectory 0: a synchronized episode, two single ones, a synchronized one, an open one.
# Trajectory 1: a single, then a synchronized episode where case 2 closes last.
HAND = table([
    (0, 10, 1, 1, 0.10), (0, 12, 2, 1, 1.0), (0, 20, 1, 0, 14.0), (0, 22, 2, 0, 15.0),
    (0, 100, 1, 1, 0.10), (0, 110, 1, 0, 9.70),
    (0, 150, 2, 1, 0.20), (0, 160, 2, 0, 9.60),
    (0, 300, 1, 1, 0.10), (0, 301, 2, 1, 0.6), (0, 310, 1, 0, 15.0), (0, 311, 2, 0, 15.2),
    (0, 400, 1, 1, 0.10),
    (1, 50, 2, 1, 0.1), (1, 60, 2, 0, 9.7),
    (1, 200, 1, 1, 0.1), (1, 201, 2, 1, 0.7), (1, 212, 2, 0, 15.3), (1, 213, 1, 0, 15.25),
])


def test_episodes_of_hand_built_table():
    ep = cooling_episodes(HAND, 2)
    assert list(ep["trajectory"]) == [0, 0, 0, 0, 0, 1, 1]
    assert list(ep["start_s"]) == [10, 100, 150, 300, 400, 50, 200]
    np.testing.assert_array_equal(ep["end_s"].to_numpy()[:4], [22, 110, 160, 311])
    assert math.isnan(ep["end_s"].iloc[4]) and not ep["complete"].iloc[4]
    # The peak is the largest P over the episode's events, not necessarily the last closing.
    assert list(ep["peak_P"]) == [15.0, 9.7, 9.6, 15.2, 0.1, 9.7, 15.3]
    assert list(ep["peak_t"]) == [22, 110, 160, 311, 400, 60, 212]
    assert list(ep["n_opened"]) == [2, 1, 1, 2, 1, 1, 2]
    assert list(ep["n_open_max"]) == [2, 1, 1, 2, 1, 1, 2]


def test_peak_share_and_burn_in():
    ep = cooling_episodes(HAND, 2)
    np.testing.assert_allclose(peak_share(ep, LEVELS, 2), [2 / 4, 1 / 2])
    # burn_in 120 s: trajectory 0 keeps the single peak at 160 and the synchronized one at 311.
    np.testing.assert_allclose(peak_share(ep, LEVELS, 2, burn_in=120.0), [1 / 2, 1.0])
    # A trajectory with no complete episode has no value.
    assert np.isnan(peak_share(ep, LEVELS, 3)[2])


def test_classification_is_nearest_level():
    x = np.array([15.23, 12.465, 12.455, 9.0, 20.0, 0.0])
    assert LEVELS.is_synchronized(x).tolist() == [True, True, False, False, True, False]


def test_dwell_times_of_hand_built_table():
    ep = cooling_episodes(HAND, 2)
    d = dwell_times(ep, LEVELS, t_end=500.0)
    # Trajectory 0: S [10, 100) = 90 s, D [100, 300) = 200 s (2 peaks), S from 300 censored.
    # Trajectory 1: D [50, 200) = 150 s, S from 200 censored (300 s).
    np.testing.assert_allclose(np.sort(d.sync_s), [90.0])
    np.testing.assert_allclose(np.sort(d.desync_s), [150.0, 200.0])
    assert sorted(d.desync_peaks) == [1, 2]
    np.testing.assert_allclose(np.sort(d.censored_sync_s), [200.0, 300.0])
    s = d.summary()
    assert s["n_sync_episodes"] == 1 and s["n_desync_episodes"] == 2
    assert s["desync_mean_s"] == 175.0 and s["sync_median_s"] == 90.0
    assert s["n_sync_peaks"] == 3 and s["n_desync_peaks"] == 3
    assert s["sync_censored_max_s"] == 300.0


def test_pair_open_share_of_hand_built_table():
    share = pair_open_share(HAND, 2, 500.0)
    # Both open: trajectory 0 on [12, 20] and [301, 310]; trajectory 1 on [201, 212].
    np.testing.assert_allclose(share, [17 / 500, 11 / 500])
    np.testing.assert_allclose(pair_open_share(HAND, 2, 500.0, burn_in=300.0), [9 / 200, 0.0])
    with pytest.raises(InputError):
        pair_open_share(HAND, 1, 500.0)


def test_pair_share_three_cases():
    # Three cases: all three open on [5, 6] (3 pairs), two on [4, 5) and [6, 7): 1 pair each.
    ev = table([(0, 4, 1, 1, 0), (0, 5, 2, 1, 0), (0, 6, 3, 0, 0)], N=3)
    share = pair_open_share(ev, 3, 10.0, init_valves=[0, 0, 1])
    # t in [0,4): 1 open (0 pairs); [4,5): 2 open (1); [5,6): 3 open (3); [6,10): 2 open (1).
    np.testing.assert_allclose(share, [(1 + 3 + 4) / 3 / 10])
    # The same with the initial valves inferred from the first switching of each case.
    np.testing.assert_allclose(pair_open_share(ev, 3, 10.0), share)


def test_phase_order_known_lag():
    # Case 1 opens every 100 s from 0, case 2 lags by 25 s: R = |cos(pi 25/100)|.
    rows = [(0, 100.0 * k, 1, 1, 0.0) for k in range(11)] + \
           [(0, 100.0 * k + 25.0, 2, 1, 0.0) for k in range(11)]
    rows.sort(key=lambda r: r[1])
    ev = table(rows)
    R = phase_order(ev, 2, 2000.0)
    np.testing.assert_allclose(R, [math.cos(math.pi / 4)], rtol=1e-12)
    # In phase: R = 1.
    same = table(sorted([(0, 100.0 * k, c, 1, 0.0) for k in range(5) for c in (1, 2)],
                        key=lambda r: r[1]))
    np.testing.assert_allclose(phase_order(same, 2, 1000.0), [1.0])


def test_phase_order_detuned():
    # Periods 100 s and 50 s: theta_2 = 2 theta_1, R(t) = |cos(theta_1 / 2)| averaged over
    # whole turns of theta_1: 2 / pi.
    rows = [(0, 100.0 * k, 1, 1, 0.0) for k in range(21)] + \
           [(0, 50.0 * k, 2, 1, 0.0) for k in range(41)]
    ev = table(sorted(rows, key=lambda r: r[1]))
    np.testing.assert_allclose(phase_order(ev, 2, 2000.0), [2 / math.pi], rtol=1e-4)


def test_episode_in_progress_at_start():
    ev = table([(0, 3, 1, 0, 12.0), (0, 50, 2, 1, 0.1), (0, 60, 2, 0, 9.7)])
    ep = cooling_episodes(ev, 2, init_P=[11.0])
    assert list(ep["initial"]) == [True, False]
    assert list(ep["start_s"]) == [0.0, 50.0] and list(ep["peak_P"]) == [12.0, 9.7]


def test_episodes_on_the_orbit(paper):
    orbit = refsync.find_orbit(paper)
    run = refsync.simulate(paper, 20 * orbit.period_s, [orbit.cut_out_state], progress=False)
    ep = cooling_episodes(run.events, 2, init_valves=run.init_valves)
    ep = ep[ep["complete"]]
    assert len(ep) >= 19
    np.testing.assert_allclose(ep["peak_P"], orbit.peak_pressure, rtol=0, atol=1e-9)
    assert (ep["n_opened"] == 2).all()
    np.testing.assert_allclose(orbit_pair_open_share(paper, orbit),
                               orbit.open_duration_s / orbit.period_s, rtol=1e-9)


def test_peak_is_last_closing_for_the_presets(paper):
    """For the presets P rises while any valve is open, so the exact peak (max over the
    episode's switchings) is P at the episode's last closing."""
    run = refsync.simulate(paper, 3e4, [[0, 0, 15.23]], noise=refsync.NoiseSpec(0.2), n=3,
                           seed=5, progress=False)
    ev = run.events
    ep = cooling_episodes(ev, 2, n_trajectories=3, init_valves=run.init_valves)
    ep = ep[ep["complete"]]
    assert ep["n_opened"].max() == 2 and ep["n_opened"].min() == 1
    closes = ev[ev["valve"] == 0].set_index(["trajectory", "t"])["P"]
    last_close = closes.loc[list(zip(ep["trajectory"], ep["end_s"]))].to_numpy()
    np.testing.assert_array_equal(ep["peak_P"].to_numpy(), last_close)


def open_flow_peak(plant, p_in):
    """Independent check: integrate one case's open flow from (T_u, p_in) to T_l (solve_ivp)."""
    c = plant.cases[0]
    k, g, f = c.a + c.c, c.d, c.b + c.e

    def rhs(t, x):
        return [-k * x[0] + g * x[1] + f, -plant.alpha * x[1] + plant.beta + c.m]

    hit = lambda t, x: x[0] - c.T_l  # noqa: E731
    hit.terminal, hit.direction = True, -1
    sol = solve_ivp(rhs, (0, 1e4), [c.T_u, p_in], events=hit, rtol=1e-12, atol=1e-12)
    return sol.y_events[0][0][1]


def test_peak_levels_paper(paper):
    orbit = refsync.find_orbit(paper)
    lv = peak_levels(paper, orbit)
    assert lv.sync == orbit.peak_pressure
    assert abs(lv.sync - 15.23) < 0.01
    assert lv.p_in_method == "alternating run"
    # The deterministic desynchronized run from (0, 2.5, 0.068) shows steady peaks ~9.69 bar.
    run = refsync.simulate(paper, 20 * orbit.period_s, [[0, 2.5, 0.068]], progress=False)
    ep = cooling_episodes(run.events, 2, init_valves=run.init_valves)
    steady = ep[ep["complete"] & (ep["start_s"] > 2 * orbit.period_s)]
    assert (steady["n_opened"] == 1).all()
    assert abs(lv.single - steady["peak_P"].mean()) < 0.005
    assert 9.6 < lv.single < 9.8
    np.testing.assert_allclose(lv.single, open_flow_peak(paper, lv.p_in), rtol=1e-7)
    assert lv.threshold == pytest.approx(0.5 * (lv.sync + lv.single))
    # Two cases opening together from the alternating cut-in pressure: close to the orbit.
    assert abs(lv.by_count[2] - lv.sync) < 0.01


def test_peak_levels_more_cases_and_physical(physical):
    lv = peak_levels(physical)
    assert lv.sync == refsync.find_orbit(physical).peak_pressure and lv.sync > lv.single
    np.testing.assert_allclose(lv.single, open_flow_peak(physical, lv.p_in), rtol=1e-7)
    lv4 = peak_levels(refsync.preset("paper", 4))
    ladder = [lv4.by_count[k] for k in range(1, 5)]
    assert all(b > a for a, b in zip(ladder, ladder[1:]))
    assert lv4.single < lv4.threshold < lv4.sync
    with pytest.raises(InputError):
        peak_levels(refsync.preset("paper", 1))


def test_peak_levels_with_a_compressor_rack():
    """With a rack the stages follow P, so a lone case's peak is far above what the fixed
    full-capacity manifold gives: ``single`` is the alternating run's observed single peak.
    For the store preset (8 cases, 4 stages) the classification then tells the regimes apart;
    for the physical pair on a 4-stage rack lone peaks reach the threshold, and the levels
    say so."""
    from refsync.analysis.levels import _staggered_start
    from refsync.analysis.prevalence import default_start
    from refsync.model.compressor import Compressor
    store = refsync.preset("store")
    levels = peak_levels(store)
    assert levels.single == levels.single_observed and levels.sync > levels.single
    assert any("compressor rack" in note for note in levels.notes)
    assert not any("above the threshold" in note for note in levels.notes)
    # The deterministic staggered start: its lone-case episodes are desynchronized ...
    run = refsync.simulate(store, 12 * levels.period_s, [_staggered_start(store)],
                           progress=False)
    ep = cooling_episodes(run.events, store.n_cases, init_valves=run.init_valves)
    lone = ep[ep["complete"] & (ep["n_opened"] == 1) & (ep["start_s"] > 2 * levels.period_s)]
    assert len(lone) >= 5 and not levels.is_synchronized(lone["peak_P"]).any()
    # ... and the synchronized start's episodes synchronized.
    init, _ = default_start(store)
    run = refsync.simulate(store, 20 * levels.period_s, [init], progress=False)
    ep = cooling_episodes(run.events, store.n_cases, init_valves=run.init_valves)
    ep = ep[ep["complete"] & (ep["start_s"] > 2 * levels.period_s)]
    assert len(ep) >= 10 and levels.is_synchronized(ep["peak_P"]).all()

    rack = Compressor(stages=4, alpha_stage=0.07 * 4.6 / 23, beta_0=0.2 / 23,
                      beta_stage=-0.07 * 0.4 / 23, p_on=1.0, p_off=0.6, min_step_s=30,
                      start_stages=4)
    pair = peak_levels(refsync.preset("physical").replace(compressor=rack))
    assert pair.single > max(pair.single_by_case) + 0.5  # not the fixed manifold's 0.84 bar
    assert any("above the threshold" in note for note in pair.notes)


def test_dwell_concatenation_and_summary_on_two_threads_equal_one(monkeypatch):
    from refsync.analysis import sync as S
    rng = np.random.default_rng(7)
    parts = [{"sync_s": rng.exponential(900.0, m), "desync_s": rng.exponential(400.0, m + 3),
              "sync_peaks": rng.integers(1, 9, m), "desync_peaks": rng.integers(1, 9, m + 3),
              "censored_sync_s": rng.exponential(900.0, 2),
              "censored_desync_s": rng.exponential(400.0, 1)}
             for m in (70_000, 0, 90_001, 55_555)]
    both = S.DwellTimes.concatenate(parts, 11, 13, meta={"t_end": 1.0})
    threads = []
    real = S.both_ways

    def spy(fn, a, b, size):
        threads.append(size >= S.BOTH_WAYS_MIN)
        return real(fn, a, b, size)
    monkeypatch.setattr(S, "both_ways", spy)
    two = both.summary()
    monkeypatch.setattr(S, "BOTH_WAYS_MIN", 10**12)  # everything on one thread
    one_dt = S.DwellTimes.concatenate(parts, 11, 13)
    one = one_dt.summary()
    assert threads == [True, False, False]  # the summary on two, then all on one
    assert two == one  # bit for bit, key order included
    assert list(two) == list(one)
    for k in ("sync_s", "desync_s", "sync_peaks", "desync_peaks", "censored_sync_s",
              "censored_desync_s"):
        expect = np.concatenate([p[k] for p in parts])
        assert np.array_equal(getattr(both, k), expect) and np.array_equal(getattr(one_dt, k),
                                                                           expect)
        assert getattr(both, k).dtype == (np.int64 if k.endswith("peaks") else np.float64)
    assert two["sync_median_s"] == np.median(both.sync_s) or \
        math.isclose(two["sync_median_s"], np.median(both.sync_s), rel_tol=1e-15)
    assert two["n_sync_episodes"] == 215_556 and two["n_sync_peaks"] == 11
    assert both.meta == {"t_end": 1.0}
