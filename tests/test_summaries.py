"""Streaming summaries (refsync.summaries) give the event-table path's numbers.

Each run is simulated three times with the same seed: once recording the event table (the
measures of refsync.analysis.sync computed from it), once with ``summaries=SummarySpec(...)``
(on the small-N or event-queue kernel: each event folded in the kernel's event loop, nothing
recorded), and once more with the same kernel recording into its buffers and the buffers
folded after each call (``simulation.FUSED_SUMMARIES = False``, the dense kernel's path). Exact quantities
must agree to 1e-12 (relative or absolute; only the order of floating-point sums differs),
and the two streamed paths agree with each other exactly."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import refsync
from refsync import simulation as SIM
from refsync import summaries as SM
from refsync.analysis import prevalence as PV
from refsync.analysis import sync as S
from refsync.analysis.prevalence import default_start, estimate_prevalence, reference_context
from refsync.noise.thickening import NoiseSpec
from refsync.simulation import simulate
from refsync.summaries import SUMMARY_METRICS, SummarySpec

PLANTS = Path(__file__).resolve().parents[1] / "docs" / "plants"
TOL = dict(rtol=1e-12, atol=1e-12)


class MidLevels:
    """Peak levels for a plant without a synchronized orbit: the classification only needs
    ``sync``, ``single`` and ``is_synchronized`` (as refsync.analysis.levels.PeakLevels)."""

    def __init__(self, sync, single):
        self.sync, self.single = sync, single

    def is_synchronized(self, peak):
        peak = np.asarray(peak, dtype=float)
        return np.abs(peak - self.sync) < np.abs(peak - self.single)


def _same_summaries(a, b, exact, t_end):
    """Two streamed paths fold the same events in the same order: identical numbers when the
    kernel calls stop at the same times (``exact``). Otherwise the same to rounding: a kernel
    call that stops stores every lazy state at its end, which moves later event times by
    rounding (1e-11 s over 2e4 s here), so time sums agree to 1e-12 of the horizon."""
    tol = dict(rtol=1e-12, atol=1e-12 * t_end)
    same = np.testing.assert_array_equal if exact else \
        (lambda x, y, err_msg: np.testing.assert_allclose(x, y, err_msg=err_msg, **tol))
    for name in ("open_time", "count_time", "peak_sum", "peak_max"):
        same(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("n_sync", "n_desync"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.runs.keys() == b.runs.keys()
    for name in a.runs:
        if a.runs[name].dtype.kind == "f":
            same(a.runs[name], b.runs[name], err_msg=name)
        else:
            np.testing.assert_array_equal(a.runs[name], b.runs[name], err_msg=name)


def _both(plant, t_end, init, *, eps, burn_in, levels, n=4, valves=None, seed=5, states=True,
          noise=None, progress=False, exact=True):
    """Table, fused and buffered runs; ``exact`` False: their kernel calls stop at different
    times (``progress`` cuts the horizon into 100 calls; a small run buffer stops the fused
    kernel whenever it fills), so they agree to rounding (see _same_summaries)."""
    noise = noise or NoiseSpec(eps)
    kw = dict(noise=noise, n=n, seed=seed, valves=valves)
    table = simulate(plant, t_end, init, record_states=True, progress=False, **kw)
    spec = SummarySpec(burn_in, levels if states else None, states)
    # progress=True: 100 kernel calls over the horizon, the accumulators carried across them
    streamed = simulate(plant, t_end, init, summaries=spec, progress=progress, **kw)
    kernel = SIM.LAST_KERNEL_STATS["kernel"]
    assert len(streamed.events) == 0
    np.testing.assert_array_equal(table.n_jumps, streamed.n_jumps)
    if states and exact:  # the same trajectories, to the bit
        np.testing.assert_array_equal(table.final, streamed.final)
    elif states:
        # A kernel call that stops (t_stop, a full buffer) stores every lazy state at its end:
        # the resumed trajectory is the same to rounding (1e-11 degrees C here), not bitwise.
        np.testing.assert_allclose(table.final, streamed.final, rtol=1e-9, atol=1e-9)
    if kernel in ("queue", "small"):  # the same kernel recording into buffers folded after each call
        SIM.FUSED_SUMMARIES = False
        try:
            buffered = simulate(plant, t_end, init, summaries=spec, progress=False, **kw)
        finally:
            SIM.FUSED_SUMMARIES = True
        _same_summaries(streamed.summaries, buffered.summaries, exact, t_end)
    return table, streamed.summaries


def _check(table, sm, t_end, burn_in, levels, states=True, exact=True):
    """The streamed summaries against the event table's measures; ``exact`` False: the two
    runs' kernel calls stopped at different times (see _same_summaries), so the peak maximum
    agrees to rounding rather than to the bit."""
    N, n = table.n_cases, table.n_trajectories
    occ = S.valve_occupancy(table.events, N, t_end, burn_in=burn_in, n_trajectories=n,
                            init_valves=table.init_valves)
    mine = sm.occupancy()
    np.testing.assert_allclose(mine.duty, occ.duty, **TOL)
    np.testing.assert_allclose(mine.open_share, occ.open_share, **TOL)
    np.testing.assert_allclose(mine.chi(), occ.chi(), **TOL)
    np.testing.assert_allclose(mine.coincidence(), occ.coincidence(), **TOL)
    np.testing.assert_allclose(sm.pair_open_share(),
                               S.pair_open_share(table.events, N, t_end, burn_in=burn_in,
                                                 n_trajectories=n,
                                                 init_valves=table.init_valves), **TOL)
    events = table.events if states else table.events.assign(P=table.events["t"])
    episodes = S.cooling_episodes(events, N, n_trajectories=n, init_valves=table.init_valves,
                                  init_P=table.init[:, N])
    stats = S.episode_peak_stats(episodes, n, burn_in, t_end)
    np.testing.assert_array_equal(sm.n_counted, stats["count"])
    if states:
        np.testing.assert_allclose(sm.metric("peak_mean"), stats["mean"], **TOL)
        if exact:
            np.testing.assert_array_equal(sm.metric("peak_max"), stats["max"])
        else:
            np.testing.assert_allclose(sm.metric("peak_max"), stats["max"], **TOL)
    if levels is not None and states:
        np.testing.assert_array_equal(sm.metric("peak"),
                                      S.peak_share(episodes, levels, n, burn_in, t_end))
        want = S.dwell_times(episodes, levels, t_end, burn_in)
        got = sm.dwell_times(t_end, burn_in)
        for name in ("sync_s", "desync_s", "censored_sync_s", "censored_desync_s"):
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), **TOL)
        for name in ("sync_peaks", "desync_peaks"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        assert (got.n_sync_peaks, got.n_desync_peaks) == (want.n_sync_peaks, want.n_desync_peaks)
    return stats["count"].sum()


@pytest.mark.parametrize("eps", [0.0, 0.15])
@pytest.mark.parametrize("burn_in", [0.0, 2.345e4])
def test_paper(eps, burn_in):
    plant = refsync.preset("paper")
    orbit, levels, _ = reference_context(plant, "peak")
    init, _ = default_start(plant, orbit)
    table, sm = _both(plant, 6e4, init, eps=eps, burn_in=burn_in, levels=levels)
    assert _check(table, sm, 6e4, burn_in, levels) > 100


@pytest.mark.parametrize("eps,burn_in", [(0.0, 0.0), (0.1, 1.11e4)])
def test_physical_from_spread_with_open_valves(eps, burn_in):
    """The physical preset from a spread start with valve 1 open: the first episode is in
    progress at t0 (its peak counts P at t0)."""
    plant = refsync.preset("physical")
    orbit, levels, _ = reference_context(plant, "peak")
    init = S.spread_start(plant)
    table, sm = _both(plant, 4e4, init, eps=eps, burn_in=burn_in, levels=levels,
                      valves=[1, 0])
    assert _check(table, sm, 4e4, burn_in, levels) > 20


@pytest.mark.parametrize("eps,burn_in", [(0.0, 5e3), (0.1, 0.0), (0.1, 7.5e3)])
def test_heterogeneous_ten_cases(eps, burn_in):
    plant = refsync.load_config(PLANTS / "store-10.toml")
    init = S.spread_start(plant)
    probe = simulate(plant, 2e4, init, n=1, progress=False)
    ep = S.cooling_episodes(probe.events, 10, init_P=probe.init[:, 10])
    peaks = ep["peak_P"].to_numpy(float)
    levels = MidLevels(float(np.percentile(peaks, 75)), float(np.percentile(peaks, 25)))
    table, sm = _both(plant, 3e4, init, eps=eps, burn_in=burn_in, levels=levels, n=3)
    assert _check(table, sm, 3e4, burn_in, levels) > 0


@pytest.mark.parametrize("burn_in", [0.0, 4.2e3])
def test_rack_plant(burn_in):
    """A compressor rack: stage changes move no valve (valve integrals) but their P counts in
    an episode's peak."""
    plant = refsync.preset("store")
    init = S.spread_start(plant)
    table, sm = _both(plant, 2e4, init, eps=0.1, burn_in=burn_in, levels=MidLevels(1.0, 0.8),
                      n=3)
    assert (table.events["case"] == 0).any()
    _check(table, sm, 2e4, burn_in, MidLevels(1.0, 0.8))


@pytest.mark.parametrize("kernel", ["small", "queue"])
@pytest.mark.parametrize("progress", [False, True])
def test_fused_run_buffer_flushed_between_kernel_calls(monkeypatch, progress, kernel):
    """A dwell-run buffer of N + 2 runs (RUNS_PER_CALL = 1): the fused kernel stops whenever
    it fills, the driver moves the runs out and the kernel resumes (with progress=True the
    horizon is cut into 100 kernel calls as well). Same numbers as the table."""
    monkeypatch.setattr(SM, "RUNS_PER_CALL", 1)
    monkeypatch.setattr(SIM, "KERNEL", kernel)
    plant = refsync.preset("paper")
    orbit, levels, _ = reference_context(plant, "peak")
    init, _ = default_start(plant, orbit)
    table, sm = _both(plant, 6e4, init, eps=0.15, burn_in=1.5e3, levels=levels,
                      progress=progress, exact=False)
    assert SIM.LAST_KERNEL_STATS["kernel"] == kernel
    # every trajectory completed many more runs than its buffer holds: it was flushed
    per_trajectory = np.bincount(sm.runs["trajectory"], minlength=4)
    assert per_trajectory.min() > 10 * (plant.n_cases + 2)
    assert _check(table, sm, 6e4, 1.5e3, levels, exact=False) > 100


def test_fused_rack_plant_small_run_buffer(monkeypatch):
    """The compressor rack with the fused fold and a run buffer flushed often: stage changes
    alone and with switchings at one instant both fold their P."""
    monkeypatch.setattr(SM, "RUNS_PER_CALL", 1)
    plant = refsync.preset("store")
    init = S.spread_start(plant)
    table, sm = _both(plant, 2e4, init, eps=0.1, burn_in=1e3, levels=MidLevels(1.0, 0.8),
                      n=3, progress=True, exact=False)
    assert SIM.LAST_KERNEL_STATS["kernel"] == "queue"
    assert (table.events["case"] == 0).any()
    _check(table, sm, 2e4, 1e3, MidLevels(1.0, 0.8), exact=False)


@pytest.mark.parametrize("kernel", ["small", "queue"])
def test_fused_without_states(monkeypatch, kernel):
    """Without states on the small-N and queue kernels (distance clock) the event time stands
    in for P, as the table path, folded in the kernel."""
    monkeypatch.setattr(SIM, "KERNEL", kernel)
    plant = refsync.preset("paper")
    init = S.spread_start(plant)
    table, sm = _both(plant, 2e4, init, eps=0.1, burn_in=3e3, levels=None, states=False, n=2)
    assert SIM.LAST_KERNEL_STATS["kernel"] == kernel
    assert _check(table, sm, 2e4, 3e3, None, states=False) > 20


def test_without_states_and_dense_kernel(monkeypatch):
    """Without states the time stands in for P (episode counts only), as the table path; the
    dense kernel feeds the same fold from its buffers."""
    monkeypatch.setattr(SIM, "KERNEL", "dense")
    plant = refsync.preset("paper")
    init = S.spread_start(plant)
    noise = NoiseSpec(0.1, clock="time")
    table, sm = _both(plant, 2e4, init, eps=0.1, burn_in=3e3, levels=None, states=False,
                      noise=noise, n=2)
    assert SIM.LAST_KERNEL_STATS["kernel"] == "dense"
    assert _check(table, sm, 2e4, 3e3, None, states=False) > 20


@pytest.mark.parametrize("metric", SUMMARY_METRICS)
def test_prevalence_same_numbers(metric, monkeypatch):
    plant = refsync.preset("paper")
    kw = dict(n=6, t_end=3e4, seed=2, burn_in=2e3, metric=metric, threads=1)
    new = estimate_prevalence(plant, 0.15, **kw)
    monkeypatch.setattr(PV, "STREAMING", False)
    old = estimate_prevalence(plant, 0.15, **kw)
    np.testing.assert_allclose(new.per_trajectory, old.per_trajectory, **TOL)
    np.testing.assert_allclose([new.f, new.ci_low, new.ci_high],
                               [old.f, old.ci_low, old.ci_high], **TOL)
    assert new.n_peaks == old.n_peaks and new.n_valid == old.n_valid
    for k, x in old.dwell.items():
        assert new.dwell[k] == pytest.approx(x, rel=1e-12, abs=1e-12, nan_ok=True), k


def test_bad_input_is_named():
    plant = refsync.preset("paper")
    with pytest.raises(refsync.errors.InputError, match="burn_in"):
        simulate(plant, 1e3, S.spread_start(plant), progress=False,
                 summaries=SummarySpec(burn_in=2e3))
    run = simulate(plant, 1e3, S.spread_start(plant), progress=False, summaries=SummarySpec())
    with pytest.raises(refsync.errors.InputError, match="metric"):
        run.summaries.metric("phase")


def test_window_close_is_the_kernel_loop():
    """refsync.summaries.finish_window (numpy) closes the integrals as the compiled loop it
    replaced did, float for float: per trajectory, the open-valve count's last interval and
    each open valve's, clipped to the window."""
    from refsync.kernels import summaries as KS
    from refsync.summaries import finish_window
    rng = np.random.default_rng(5)
    n, N = 7, 3
    lo, t_end = 2.5, 40.0
    par = np.zeros(KS.FP_COLS)
    par[KS.FP_LO], par[KS.FP_T_END] = lo, t_end
    acc_f = rng.uniform(0.0, 39.0, (n, KS.AF_COLS + 3 * N + 1))
    acc_i = np.zeros((n, KS.AI_COLS + N), dtype=np.int64)
    acc_i[:, KS.AI_COLS:] = rng.integers(0, 2, (n, N))
    acc_i[:, KS.AI_N_OPEN] = acc_i[:, KS.AI_COLS:].sum(axis=1)
    expect, before = acc_f.copy(), acc_f.copy()
    for r in range(n):  # the compiled loop, in Python
        clip = lambda x: min(max(x, lo), t_end)  # noqa: E731
        expect[r, KS.AF_COLS + 2 * N + acc_i[r, KS.AI_N_OPEN]] += t_end - clip(expect[r, KS.AF_LAST_T])
        expect[r, KS.AF_LAST_T] = t_end
        for i in range(N):
            if acc_i[r, KS.AI_COLS + i] == 1:
                expect[r, KS.AF_COLS + N + i] += t_end - clip(expect[r, KS.AF_COLS + i])
                expect[r, KS.AF_COLS + i] = t_end
    finish_window((par, acc_f, acc_i, np.zeros((n, 1)), np.zeros((n, 1, KS.RI_COLS), np.int64)))
    assert (acc_f == expect).all()
    assert (acc_f != before).sum() >= n + 1  # every count interval and some valve's closed
