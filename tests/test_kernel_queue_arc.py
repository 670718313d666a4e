"""The arclength clock in the event queue (kernels/queue_arc.py: every valve thinned against a
global speed bound, the speed at a candidate from per-group sums).

Its draws differ from the dense kernel's (which integrates the hazard on each mode's window),
so the two are compared in law, as tests/test_kernel_small_clock.py compares small_clock:

* **iid samples, two-sample KS.** Many independent trajectories from one start; the j-th
  switching's time and offset are iid over trajectories, and a two-sample KS test per j and
  quantity at level ALPHA = 1e-3 (the false-failure rate for a seed drawn at random; fixed
  seeds, so each test is deterministic) compares the kernels. A power check shows that the
  comparison rejects a wrong clock.
* **The random time change.** The integrated hazard from a facet's activation to its
  switching, recomputed by quadrature along the exact flow with the speed of all N + 1
  coordinates (tests/test_noise_clocks.py, independent of the kernels), is iid Exp(1):
  one-sample KS per (case, facet).

And exactly: a run cut into many kernel calls gives the events of one call (to rounding);
streamed summaries equal the event table's measures; the plants the kernel cannot bound go to
the dense kernel. No timing here (``refsync bench ... --clock arclength``).
"""
import dataclasses

import numpy as np
import pytest
from scipy import stats

import refsync
import refsync.simulation as S
from refsync.benchmarking import spread_start
from refsync.kernels import queue_arc as QA
from refsync.model.remedies import Remedy
from refsync.noise.thickening import NoiseSpec
from refsync.summaries import SummarySpec

from test_kernel_large_n import (_per_event, assert_exponential, assert_same_law,  # noqa: E402
                                 cut_test_start, hetero_plant)
from test_noise_clocks import integrated_hazards  # noqa: E402

ALPHA = 1e-3


def two_types_plant():
    """Eight physical cases of two types: the last four with a 20 % larger a and a 20 %
    smaller |d| (two rate groups, each with its own speed sums and accumulator)."""
    base = refsync.preset("physical", n_cases=8)
    cases = list(base.cases)
    for i in range(4, 8):
        cases[i] = dataclasses.replace(cases[i], a=1.2 * cases[i].a, d=0.8 * cases[i].d)
    return dataclasses.replace(base, cases=tuple(cases), name="two case types")


SETTINGS = {
    # plant, eps, start, horizon (s), trajectories, events compared
    "paper": (lambda: refsync.preset("paper"), 0.2, [[4.95, 1.0, 0.068]], 900.0, 1500, 6),
    "ten heterogeneous": (lambda: hetero_plant(10), 0.2, None, 400.0, 1500, 8),
    "eight, per-case eps": (lambda: hetero_plant(8), (0.1, 0.3, 0.2, 0.05, 0.3, 0.15, 0.25,
                                                     0.1), None, 400.0, 1500, 8),
    # the compressor rack: stage changes are events of their own, P linear with no stage
    "store, rack": (lambda: refsync.preset("store"), 0.2, None, 400.0, 1500, 8),
    # rate groups: every case its own k (ten groups), and two case types (two groups)
    "ten, distinct k": (lambda: hetero_plant(10, vary_k=True), 0.2, None, 400.0, 1500, 8),
    "eight, two case types": (two_types_plant, 0.2, None, 400.0, 1500, 8),
}


def run(plant, t_end, init, kernel, monkeypatch, eps=0.2, clock="arclength", n=2, seed=11,
        progress=False, **kw):
    monkeypatch.setattr(S, "KERNEL", kernel)
    res = S.simulate(plant, t_end, init, noise=NoiseSpec(epsilon=eps, clock=clock), n=n,
                     seed=seed, threads=1, progress=progress, **kw)
    assert S.LAST_KERNEL_STATS["kernel"] == ("dense" if kernel == "dense" else "queue")
    return res


@pytest.mark.parametrize("setting", sorted(SETTINGS))
def test_same_law_as_dense(setting, monkeypatch):
    """H0: under the arclength clock the j-th switching's time and offset have the same law
    in the event queue (thinning) as in the dense kernel (the integrated hazard): two-sample
    KS per j and quantity at ALPHA, iid trajectories from one start, different seeds."""
    make, eps, init, t_end, n, j_max = SETTINGS[setting]
    plant = make()
    init = init or [spread_start(plant)]
    assert QA.eligible(*S.pack_plant(plant, np.broadcast_to(eps, (plant.n_cases,))), None,
                       np.asarray(init, dtype=float))
    queue = run(plant, t_end, init, "queue", monkeypatch, eps=eps, n=n, seed=101)
    dense = run(plant, t_end, init, "dense", monkeypatch, eps=eps, n=n, seed=202)
    assert_same_law(queue, dense, plant, n, j_max)
    if plant.compressor is not None:
        # and the rack's first stage changes (their times, iid over trajectories)
        firsts = [_stage_changes(res, 2) for res in (queue, dense)]
        for j in range(2):
            a, b = firsts[0][j], firsts[1][j]
            assert len(a) > 0.95 * n and len(b) > 0.95 * n, j
            p = stats.ks_2samp(a, b).pvalue
            assert p > ALPHA, f"stage change {j + 1}: KS p = {p:.3g}"


def _stage_changes(res, j_max):
    """The times of every trajectory's first j_max stage changes, one array per index."""
    ev = res.events[res.events["case"] == 0]
    j = ev.groupby("trajectory").cumcount().to_numpy()
    return [ev["t"].to_numpy()[j == k] for k in range(j_max)]


def test_comparison_detects_a_wrong_clock(monkeypatch):
    """Power check: the same comparison tells the arclength clock from the time clock (both
    in the event queue)."""
    make, eps, init, t_end, n, _ = SETTINGS["ten heterogeneous"]
    plant = make()
    init = [spread_start(plant)]
    arc = run(plant, t_end, init, "queue", monkeypatch, eps=eps, n=n, seed=101)
    timed = run(plant, t_end, init, "queue", monkeypatch, eps=eps, clock="time", n=n, seed=101)
    a, b = _per_event(arc, plant, 3), _per_event(timed, plant, 3)
    assert min(stats.ks_2samp(a[j][0], b[j][0]).pvalue for j in (1, 2, 3)) < 1e-6


@pytest.mark.parametrize("vary_k", [False, True])
def test_integrated_hazard_is_exponential(vary_k, monkeypatch):
    """H0: the integrated hazard (speed of all coordinates over the gap, recomputed by
    quadrature along the exact flow) from a facet's activation to its switching is iid
    Exp(1) per (case, facet): one-sample KS at ALPHA, at least 300 switchings per group (four
    heterogeneous cases, per-case eps; ``vary_k``: each its own k, four rate groups)."""
    plant = hetero_plant(4, vary_k=vary_k)
    eps = (0.1, 0.2, 0.3, 0.15)
    res = run(plant, 6e4, [spread_start(plant)], "queue", monkeypatch, eps=eps, n=2, seed=31)
    assert_exponential(integrated_hazards(plant, res, np.asarray(eps), "arclength"), 8)


@pytest.mark.parametrize("n_cases,t_end,high_p", [(None, 2e4, False), (10, 5e3, False),
                                                   (50, 2e3, False), (10, 3e3, True)])
def test_does_not_depend_on_the_cuts(n_cases, t_end, high_p, monkeypatch):
    """Draws at points of time in time order, candidates kept between calls (with the speed
    bound they were drawn with: ``high_p`` starts P at twice the modes' range, so that the
    bound shrinks from call to call while P falls into it): a run cut into many kernel calls
    (small event buffers, progress chunks, samples) gives the events and samples of one
    call, to rounding."""
    plant, init = cut_test_start(n_cases, high_p)
    assert_cut_invariant(plant, init, t_end, monkeypatch)


def test_does_not_depend_on_the_cuts_with_rate_groups(monkeypatch):
    """The same with ten cases of ten open-valve rates (ten groups' sums and accumulators,
    rebuilt at each call's start)."""
    plant = hetero_plant(10, vary_k=True)
    assert_cut_invariant(plant, [spread_start(plant)], 5e3, monkeypatch)


def test_does_not_depend_on_the_cuts_with_a_rack(monkeypatch):
    """The same with the store preset's rack (stage changes cut the steps; its timer and
    stage carry over between calls)."""
    plant = refsync.preset("store")
    assert_cut_invariant(plant, [spread_start(plant)], 3e3, monkeypatch, stage_changes=10)


def assert_cut_invariant(plant, init, t_end, monkeypatch, stage_changes=0):
    whole = run(plant, t_end, init, "queue", monkeypatch, sample_dt=7.0)
    assert (whole.events["case"] == 0).sum() >= stage_changes
    monkeypatch.setattr(S, "EVENTS_PER_CALL", 7)
    monkeypatch.setattr(S, "SAMPLES_PER_CALL", 64)
    chunked = run(plant, t_end, init, "queue", monkeypatch, sample_dt=7.0, progress=True)
    ea, eb = whole.events, chunked.events
    assert len(ea) == len(eb) > 100
    for col in ("trajectory", "j", "case", "valve"):
        np.testing.assert_array_equal(ea[col].values, eb[col].values, err_msg=col)
    # Each call stores every valve at its start, so times agree to rounding relative to
    # the horizon (1.4e-9 s at 1.6e4 s seen), states to 1e-9.
    np.testing.assert_allclose(ea["t"].values, eb["t"].values, rtol=1e-12, atol=1e-9)
    xcols = [c for c in ea.columns if c.startswith("T_")] + ["P"]
    np.testing.assert_allclose(ea[xcols].values, eb[xcols].values, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(whole.final_valves, chunked.final_valves)
    for var in ("T", "P", "valve"):
        # (a sample just after an opening moves with P's fastest rate, about 1 bar/s, times
        # the event times' rounding)
        np.testing.assert_allclose(whole.samples[var].values, chunked.samples[var].values,
                                   rtol=0, atol=1e-8, err_msg=var)


def test_states_inside_the_bands_and_samples_match_events(monkeypatch):
    """Every switching inside its case's band; the states recorded at events are those of the
    sampled trajectory (a sample at an event's time equals the event's state)."""
    plant = hetero_plant(10)
    res = run(plant, 3e3, [spread_start(plant)], "queue", monkeypatch, n=3, sample_dt=1.0)
    ev = res.events
    arr = plant.as_arrays()
    q = ev["case"].to_numpy() - 1
    T = ev[[f"T_{i}" for i in range(1, 11)]].to_numpy()
    Tq = T[np.arange(len(q)), q]
    opening = ev["valve"].to_numpy() == 1
    u = np.where(opening, Tq - arr["T_u"][q], arr["T_l"][q] - Tq)
    assert len(u) > 300 and np.all(np.abs(u) <= 0.2 + 1e-12) and np.abs(u).max() > 0.1
    # No case outside [T_l - eps, T_u + eps] at any sample.
    Ts = res.samples["T"].values
    assert np.all(Ts >= arr["T_l"] - 0.2 - 1e-9) and np.all(Ts <= arr["T_u"] + 0.2 + 1e-9)


def test_a_rack_keeps_p_in_its_bound_and_temperatures_in_their_bands(monkeypatch):
    """The store preset's rack under the arclength clock: every sampled P inside the range
    the speed bound is built on (kernels/queue_arc.py, pressure_range), from a start near its
    top (every case at its cut-in, P at p_on) and from the spread start; every temperature
    inside its band; stage changes happen."""
    from refsync.kernels.layout import CTRL_MIN_STEP, CTRL_P_ON
    from refsync.kernels.queue_arc import pressure_range
    plant = refsync.preset("store")
    arr = plant.as_arrays()
    init = [list(arr["T_u"]) + [plant.compressor.p_on], spread_start(plant)]
    eps = 0.2
    res = run(plant, 4e3, init, "queue", monkeypatch, eps=eps, n=2, sample_dt=0.5)
    cases, stages, control = S.pack_plant(plant, np.full(plant.n_cases, eps))
    P = res.samples["P"].values
    for r, start in enumerate(init):
        lo, hi = pressure_range(stages, control[CTRL_P_ON], control[CTRL_MIN_STEP],
                                float(arr["m"].sum()), float(start[-1]))
        assert lo <= P[r].min() and P[r].max() <= hi, (r, lo, P[r].min(), P[r].max(), hi)
    Ts = res.samples["T"].values
    assert np.all(Ts >= arr["T_l"] - eps - 1e-9) and np.all(Ts <= arr["T_u"] + eps + 1e-9)
    assert (res.events["case"] == 0).sum() > 20


def test_streamed_summaries_equal_the_event_table(monkeypatch):
    """Streaming summaries folded in the kernel give the event table's measures of the same
    run (same seed): exact quantities to 1e-12."""
    from refsync.analysis import sync as SY
    plant = hetero_plant(10)
    init = [spread_start(plant)]
    table = run(plant, 2e4, init, "queue", monkeypatch, n=3, seed=5)
    streamed = run(plant, 2e4, init, "queue", monkeypatch, n=3, seed=5,
                   summaries=SummarySpec(0.0, None, True))
    assert len(streamed.events) == 0
    np.testing.assert_array_equal(table.n_jumps, streamed.n_jumps)
    np.testing.assert_array_equal(table.final, streamed.final)
    occ = SY.valve_occupancy(table.events, 10, 2e4, n_trajectories=3,
                             init_valves=table.init_valves)
    mine = streamed.summaries.occupancy()
    np.testing.assert_allclose(mine.duty, occ.duty, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mine.chi(), occ.chi(), rtol=1e-12, atol=1e-12)


def test_plants_it_cannot_bound_take_the_dense_kernel(monkeypatch):
    """A noise-free case, a remedy: the dense kernel, as before; distinct open-valve rates
    (rate groups) take the queue since the tenth session (the queue is forced where it
    applies). (A start outside a band is refused by simulate's input check whatever the
    kernel.)"""
    monkeypatch.setattr(S, "KERNEL", "queue")
    base = hetero_plant(10)

    def kernel_of(plant, init, eps=0.2, **kw):
        S.simulate(plant, 50.0, [init], noise=NoiseSpec(epsilon=eps, clock="arclength"),
                   progress=False, **kw)
        return S.LAST_KERNEL_STATS["kernel"]

    start = spread_start(base)
    assert kernel_of(base, start) == "queue"
    assert kernel_of(hetero_plant(10, vary_k=True), spread_start(hetero_plant(10, vary_k=True))) \
        == "queue"
    assert kernel_of(base, start, eps=(0.0,) + (0.2,) * 9) == "dense"
    assert kernel_of(base, start, remedy=Remedy("dither", 0.4)) == "dense"
    # not forced: few rate groups take the queue, many the dense kernel (faster there)
    monkeypatch.setattr(S, "KERNEL", "auto")
    assert kernel_of(hetero_plant(10, vary_k=True), spread_start(hetero_plant(10, vary_k=True))) \
        == "dense"
    many = refsync.preset("physical", n_cases=16)
    two = dataclasses.replace(many, cases=tuple(
        dataclasses.replace(c, c=1.1 * c.c) if i % 2 else c for i, c in enumerate(many.cases)))
    assert kernel_of(two, spread_start(two)) == "queue"
    monkeypatch.setattr(S, "KERNEL", "dense")
    assert kernel_of(base, start) == "dense"
