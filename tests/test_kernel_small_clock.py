"""The small-N kernel of the time and arclength clocks (kernels/small_clock.py: thinning of the
hazard, the closed form for closed valves under the time clock, a Chebyshev fallback).

Its draws differ from those of the event-queue kernel (time clock) and the dense kernel
(arclength), so the events differ one by one and the kernels are compared in law:

* **iid samples, two-sample KS.** Many independent trajectories from one start; for each
  event index j the j-th switching's time and offset (u = T - T_u at an opening, T_l - T at a
  closing) are iid over the trajectories, so the two-sample Kolmogorov-Smirnov test of
  small_clock against the reference kernel is exact in its assumptions. Level ALPHA = 1e-3 per
  test (the false-failure rate for a seed drawn at random); each test uses a fixed seed, so
  it is deterministic. A power check shows the same test rejects a wrong clock.
* **The random time change.** The integrated hazard from a facet's activation to its
  switching, recomputed along the exact flow by quadrature (tests/test_noise_clocks.py's
  independent reference), is iid Exp(1): one-sample KS per (case, facet) at ALPHA.

And exactly: the noise-free cases (eps = 0) switch on their thresholds, and with eps = 0 for
every case the kernel gives kernels/small.py's events; streaming summaries folded in the kernel
equal the event-table path; a run cut into many kernel calls (tiny event and sample buffers,
progress chunks) gives the events of one call, to rounding. No timing here
(``refsync bench ... --clock time``).
"""
import math

import numba
import numpy as np
import pytest
from scipy import stats

import refsync
import refsync.simulation as S
from refsync import CaseParameters, Plant
from refsync.benchmarking import spread_start
from refsync.kernels import ensemble as K
from refsync.kernels import layout as LY
from refsync.kernels import small as SM
from refsync.kernels import small_clock as SC
from refsync.noise.streams import seed_states
from refsync.model.presets import PAPER_CASE
from refsync.model.remedies import Remedy
from refsync.noise.thickening import NoiseSpec
from refsync.summaries import SummarySpec, empty_fold

from test_kernel_large_n import ATOL_T, ATOL_X, assert_same_events  # noqa: E402
from test_kernel_small import _packed, hetero_plant  # noqa: E402
from test_noise_clocks import _heterogeneous, _turning_plant, integrated_hazards  # noqa: E402

ALPHA = 1e-3  # per KS test: the false-failure rate for a random seed
# The kernel that runs each clock beyond SMALL_MAX_CASES (and when the event queue is forced)
# on a plant whose cases share their rates (the physical preset grown, the paper preset, the
# store preset with its rack); arclength takes the dense kernel where they differ
# (kernels/queue_arc.py, eligible).
LARGE_N_KERNEL = {"time": "queue", "arclength": "queue"}
# The reference of the comparisons in law: the dense kernel, which integrates the hazard
# (Chebyshev product integration) instead of thinning it, as this kernel and, under the time
# clock, the event queue do.
REFERENCE = {"time": "dense", "arclength": "dense"}


def run(plant, t_end, init, kernel, monkeypatch, eps=0.1, clock="time", n=2, seed=11,
        threads=1, **kw):
    monkeypatch.setattr(S, "KERNEL", kernel)
    res = S.simulate(plant, t_end, init, noise=NoiseSpec(epsilon=eps, clock=clock), n=n,
                     seed=seed, threads=threads, progress=kw.pop("progress", False), **kw)
    if kernel in ("auto", "small"):
        assert S.LAST_KERNEL_STATS["kernel"] == "small_clock"
    return res


def offsets(events, plant):
    """u at each switching: T_q - T_u at an opening, T_l - T_q at a closing (degrees C)."""
    arr = plant.as_arrays()
    q = events["case"].to_numpy() - 1
    T = events[[f"T_{i}" for i in range(1, plant.n_cases + 1)]].to_numpy()[np.arange(len(q)), q]
    opening = events["valve"].to_numpy() == 1
    return np.where(opening, T - arr["T_u"][q], arr["T_l"][q] - T)


def per_event_index(res, plant, j_max):
    """{j: (times, offsets)} of the j-th switching of every trajectory that has one."""
    ev = res.events
    u = offsets(ev, plant)
    out = {}
    for j in range(1, j_max + 1):
        sel = (ev["j"] == j).to_numpy()
        out[j] = (ev["t"].to_numpy()[sel], u[sel])
    return out


def test_dispatch(monkeypatch):
    """Time and arclength with noise, N <= SMALL_MAX_CASES, exact method, no rack, no remedy:
    small_clock; eps = 0 and the distance clock: kernels/small.py; the rest keep theirs."""
    monkeypatch.setattr(S, "KERNEL", "auto")
    paper = refsync.preset("paper")
    init = [[0.0, 2.5, 0.068]]

    def kernel_of(plant, init, noise, **kw):
        S.simulate(plant, 2e3, init, noise=noise, progress=False, **kw)
        return S.LAST_KERNEL_STATS["kernel"]

    for clock in ("time", "arclength"):
        assert kernel_of(paper, init, NoiseSpec(0.1, clock=clock)) == "small_clock"
        assert kernel_of(paper, init, NoiseSpec((0.0, 0.1), clock=clock)) == "small_clock"
        assert kernel_of(paper, init, NoiseSpec(0.0, clock=clock)) == "small"
        assert kernel_of(paper, init, NoiseSpec(0.1, clock=clock),
                         remedy=Remedy("dither", 0.4)) == "dense"
        big = refsync.preset("physical", n_cases=S.SMALL_MAX_CASES + 1)
        assert kernel_of(big, [spread_start(big)], NoiseSpec(0.1, clock=clock)) == \
            LARGE_N_KERNEL[clock]
        # a rack: the event queue (arclength: kernels/queue_arc.py from ARC_RACK_MIN_CASES
        # cases, the dense kernel below)
        store = refsync.preset("store")
        assert kernel_of(store, [spread_start(store)], NoiseSpec(0.1, clock=clock)) == "queue"
        small_store = refsync.preset("store", n_cases=S.ARC_RACK_MIN_CASES - 1)
        expected = "queue" if clock == "time" else "dense"
        assert kernel_of(small_store, [spread_start(small_store)],
                         NoiseSpec(0.1, clock=clock)) == expected
        assert kernel_of(paper, init, NoiseSpec(0.2, clock=clock, method="sampled",
                                                dt=1.0)) == "dense"
        monkeypatch.setattr(S, "KERNEL", "small")  # forced: any N
        assert kernel_of(big, [spread_start(big)], NoiseSpec(0.1, clock=clock)) == "small_clock"
        monkeypatch.setattr(S, "KERNEL", "queue")
        assert kernel_of(paper, init, NoiseSpec(0.1, clock=clock)) == LARGE_N_KERNEL[clock]
        monkeypatch.setattr(S, "KERNEL", "auto")
    assert kernel_of(paper, init, NoiseSpec(0.1)) == "small"


IID_SETTINGS = {
    # plant, eps, start (inside a band: case 1 starts within its opening band), horizon (s)
    "paper": (lambda: refsync.preset("paper"), (0.1, 0.3), [4.95, 1.0, 0.068], 700.0),
    "heterogeneous": (_heterogeneous, (0.1, 0.3, 0.5), [0.0, 2.9, 4.0, 0.068], 400.0),
}
N_IID = 1500
J_MAX = 6


@pytest.mark.parametrize("clock", ["time", "arclength"])
@pytest.mark.parametrize("setting", sorted(IID_SETTINGS))
def test_same_law_as_the_reference_kernel(setting, clock, monkeypatch):
    """H0: for each j <= 6, the j-th switching's time and offset have the same law under
    small_clock as under the reference kernel (the dense kernel, for both clocks).

    Test: two-sample KS per j and quantity, level ALPHA = 1e-3 each, on N_IID = 1500
    independent trajectories per kernel (iid per j; different seeds for the two kernels)."""
    make, eps, init, t_end = IID_SETTINGS[setting]
    plant = make()
    mine = run(plant, t_end, [init], "auto", monkeypatch, eps=eps, clock=clock, n=N_IID,
               seed=101)
    ref = run(plant, t_end, [init], REFERENCE[clock], monkeypatch, eps=eps, clock=clock,
              n=N_IID, seed=202)
    assert S.LAST_KERNEL_STATS["kernel"] == REFERENCE[clock]
    a = per_event_index(mine, plant, J_MAX)
    b = per_event_index(ref, plant, J_MAX)
    for j in range(1, J_MAX + 1):
        assert len(a[j][0]) > 0.95 * N_IID and len(b[j][0]) > 0.95 * N_IID, j
        for what, x, y in (("time", a[j][0], b[j][0]), ("offset", a[j][1], b[j][1])):
            p = stats.ks_2samp(x, y).pvalue
            assert p > ALPHA, f"event {j}, {what}: KS p = {p:.3g}"
    # Offsets inside the bands.
    e = np.asarray(eps)[mine.events["case"].to_numpy() - 1]
    u = offsets(mine.events, plant)
    assert np.all(np.abs(u) <= e + 1e-12)


def test_the_comparison_detects_a_wrong_clock(monkeypatch):
    """Power check: the same comparison between the time clock (small_clock) and the distance
    clock rejects (the offsets' laws differ: uniform against piled up near -eps)."""
    make, eps, init, t_end = IID_SETTINGS["paper"]
    plant = make()
    mine = run(plant, t_end, [init], "auto", monkeypatch, eps=eps, clock="time", n=N_IID)
    monkeypatch.setattr(S, "KERNEL", "auto")
    dist = S.simulate(plant, t_end, [init], noise=NoiseSpec(eps), n=N_IID, seed=3, threads=1,
                      progress=False)
    a = per_event_index(mine, plant, 2)
    b = per_event_index(dist, plant, 2)
    assert stats.ks_2samp(a[2][1], b[2][1]).pvalue < 1e-6


@pytest.mark.parametrize("clock", ["time", "arclength"])
@pytest.mark.parametrize("setting", ["paper", "one case", "turning", "mixed eps"])
def test_integrated_hazard_is_exponential(setting, clock, monkeypatch):
    """H0: the integrated hazard from a facet's activation to its switching (recomputed
    independently by quadrature along the exact flow) is iid Exp(1) for every (case, facet) of
    the kernel's events. 'turning': an open valve that leaves its band and comes back (T'
    changes sign on the window: the Chebyshev fallback); 'mixed eps': case 1 noise-free.

    Test: one-sample KS per (case, facet) with eps > 0, ALPHA = 1e-3 each; at least 300
    switchings per group."""
    one = Plant(cases=(PAPER_CASE,), alpha=0.056, beta=0.0038, name="paper, one case")
    paper = refsync.preset("paper")
    plant, eps, init, t_end, n, valves = {
        "paper": (paper, (0.1, 0.3), [0.0, 2.5, 0.068], 4e4, 4, None),
        "one case": (one, (0.2,), [2.0, 0.068], 8e4, 2, None),
        "turning": (_turning_plant(), (0.1,), [0.09, 0.0], 300.0, 400, [1]),
        "mixed eps": (paper, (0.0, 0.25), [0.0, 2.5, 0.068], 4e4, 4, None),
    }[setting]
    res = run(plant, t_end, [init], "auto", monkeypatch, eps=eps, clock=clock, n=n, seed=31,
              valves=valves)
    ref_eps = np.where(np.asarray(eps) > 0, eps, 1.0)  # (the noise-free case is not tested)
    lams = integrated_hazards(plant, res, ref_eps, clock)
    groups = [(c, v) for (c, v) in sorted(lams) if eps[c - 1] > 0]
    if setting == "turning":
        groups = [(1, 0)]  # the first closings (one per trajectory)
    assert groups
    for case, valve in groups:
        lam = lams[(case, valve)]
        assert len(lam) >= 300, (case, valve, len(lam))
        p = stats.kstest(lam, "expon").pvalue
        assert p > ALPHA, f"case {case}, {'opening' if valve else 'closing'}: KS p = {p:.3g}"


@pytest.mark.parametrize("clock", ["time", "arclength"])
def test_noise_free_cases_switch_on_their_thresholds(clock, monkeypatch):
    """Per-case eps with some 0 (five cases, valves partly open at the start): the noise-free
    cases switch exactly on T_l and T_u, the others inside their bands."""
    plant = hetero_plant(5)
    eps = (0.0, 0.1, 0.2, 0.0, 0.3)
    res = run(plant, 2e4, [spread_start(plant)], "auto", monkeypatch, eps=eps, clock=clock,
              valves=[0, 1, 0, 1, 0])
    ev = res.events
    u = offsets(ev, plant)
    e = np.asarray(eps)[ev["case"].to_numpy() - 1]
    assert (e == 0).sum() > 50 and (e > 0).sum() > 50
    np.testing.assert_allclose(u[e == 0], 0.0, rtol=0, atol=1e-12)
    assert np.all(np.abs(u[e > 0]) <= e[e > 0] + 1e-12)
    assert np.abs(u[e > 0]).max() > 1e-3


@pytest.mark.parametrize("init", [[0.0, 2.5, 0.068], [0.0, 0.0, 15.23]],
                         ids=["apart", "synchronized"])
def test_without_noise_the_events_of_small(init):
    """eps = 0 for every case (the dispatch sends such runs to kernels/small.py; called here
    directly under the time clock): the threshold crossings of kernels/small.py, no draw."""
    plant = refsync.preset("paper")
    args = _packed(plant, init, 2e4, 4096)
    mine = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)
    mine[2][LY.OPT_CLOCK] = K.CLOCK_TIME
    SM.run_ensemble_small(*args, empty_fold(plant.n_cases))
    SC.run_ensemble_small_clock(*mine, empty_fold(plant.n_cases))
    count = args[14][0]
    assert count > 100 and mine[14][0] == count
    np.testing.assert_array_equal(mine[13][0, :count], args[13][0, :count])
    np.testing.assert_allclose(mine[12][0, :count], args[12][0, :count], rtol=0, atol=ATOL_X)
    np.testing.assert_allclose(mine[6], args[6], rtol=0, atol=ATOL_X)
    np.testing.assert_array_equal(mine[11], seed_states(0, 1))  # no draw


def test_zeno_status():
    """A zero-width band (rejected by the plant's validation, so the arrays are built here) on
    the noise-free case 1, noise on case 2: case 1 switches forever at t = 0 and the kernel
    stops with ZENO, as kernels/small.py does."""
    plant = refsync.preset("paper")
    args = _packed(plant, [5.0, 2.0, 0.068], 1e4, 64)
    args[3][0, LY.CASE_TL] = args[3][0, LY.CASE_TU]
    args[3][1, LY.CASE_EPS] = 0.1
    args[2][LY.OPT_CLOCK] = K.CLOCK_TIME
    SC.run_ensemble_small_clock(*args, empty_fold(plant.n_cases))
    assert args[9][0, LY.CNT_STATUS] == K.ZENO
    assert args[9][0, LY.CNT_J] > 0 and args[8][0, LY.CLK_T] == 0.0


@pytest.mark.parametrize("clock", ["time", "arclength"])
@pytest.mark.parametrize("setting", ["paper", "hetero5", "turning"])
def test_chunked_calls_give_the_events_of_one_call(setting, clock, monkeypatch):
    """Tiny event and sample buffers and progress chunks (hundreds of kernel calls, each
    resuming where the last stopped, with candidates pending across the stops) give the
    events, samples and final states of one call, to rounding (1e-9 s, 1e-9 degrees C)."""
    plant, eps, init, t_end, n, valves = {
        "paper": (refsync.preset("paper"), (0.1, 0.3), [0.0, 2.5, 0.068], 2e4, 2, None),
        "hetero5": (hetero_plant(5), (0.0, 0.1, 0.2, 0.15, 0.3), None, 1e4, 2, None),
        "turning": (_turning_plant(), (0.1,), [0.09, 0.0], 300.0, 40, [1]),
    }[setting]
    init = [spread_start(plant)] if init is None else [init]
    kw = dict(eps=eps, clock=clock, n=n, valves=valves, sample_dt=7.0)
    whole = run(plant, t_end, init, "auto", monkeypatch, **kw)
    monkeypatch.setattr(S, "EVENTS_PER_CALL", 3)    # the driver keeps at least N + 2
    monkeypatch.setattr(S, "SAMPLES_PER_CALL", 64)
    cut = run(plant, t_end, init, "auto", monkeypatch, progress=True, **kw)
    assert_same_events(whole, cut)
    for var in ("T", "P", "valve"):
        np.testing.assert_allclose(cut.samples[var].values, whole.samples[var].values, rtol=0,
                                   atol=ATOL_X, err_msg=var)
    assert cut.samples.sizes["time"] == math.floor(t_end / 7.0) + 1


@pytest.mark.parametrize("clock", ["time", "arclength"])
def test_threads_and_recording_options(clock, monkeypatch):
    """Two threads give one thread's events; counting only, and events without states, give the
    recorded run's jumps and final states."""
    plant = refsync.preset("paper")
    init = [spread_start(plant)]
    full = run(plant, 3e4, init, "auto", monkeypatch, clock=clock, n=4, seed=3)
    two = run(plant, 3e4, init, "auto", monkeypatch, clock=clock, n=4, seed=3,
              threads=min(2, numba.config.NUMBA_NUM_THREADS))
    assert full.events.equals(two.events)
    counted = run(plant, 3e4, init, "auto", monkeypatch, clock=clock, n=4, seed=3,
                  record_events=False)
    bare = run(plant, 3e4, init, "auto", monkeypatch, clock=clock, n=4, seed=3,
               record_states=False)
    for res in (counted, bare):
        np.testing.assert_array_equal(res.n_jumps, full.n_jumps)
        np.testing.assert_array_equal(res.final_valves, full.final_valves)
        np.testing.assert_allclose(res.final, full.final, rtol=0, atol=ATOL_X)
    np.testing.assert_allclose(bare.events.t.values, full.events.t.values, rtol=0, atol=ATOL_T)


@pytest.mark.parametrize("clock", ["time", "arclength"])
@pytest.mark.parametrize("states", [True, False])
def test_folded_summaries_equal_the_event_table(clock, states, monkeypatch):
    """Streaming summaries folded in the kernel's event loop, and folded from its buffers after
    each call, equal the event table's measures (tests/test_summaries.py's checks)."""
    import test_summaries as TS
    monkeypatch.setattr(S, "KERNEL", "auto")
    plant = refsync.preset("paper")
    init = spread_start(plant)
    noise = NoiseSpec(0.1, clock=clock)
    table, sm = TS._both(plant, 2e4, init, eps=0.1, burn_in=3e3, levels=None, states=states,
                         noise=noise, n=3)
    assert S.LAST_KERNEL_STATS["kernel"] == "small_clock"
    assert TS._check(table, sm, 2e4, 3e3, None, states=states) > 20
    spec = SummarySpec(3e3, None, states)
    monkeypatch.setattr(S, "FUSED_SUMMARIES", False)
    buffered = S.simulate(plant, 2e4, init, noise=noise, n=3, seed=5, summaries=spec,
                          progress=False)
    TS._same_summaries(sm, buffered.summaries, True, 2e4)


def test_pending_candidates_are_kept_between_calls():
    """A call that stops inside a band leaves the case's thinning in the noise rows (state,
    forced point, sigma, rho), and the next call continues it: a run cut at many t_stop gives
    the events of one call (the driver's chunks do the same through refsync.simulate)."""
    plant = refsync.preset("paper")

    def arrays(t_end):
        args = list(_packed(plant, [4.95, 2.0, 0.068], t_end, 4096))
        args[3][:, LY.CASE_EPS] = 0.1
        args[2][LY.OPT_CLOCK] = K.CLOCK_ARCLENGTH
        K.init_levels(K.METHOD_EXACT, K.CLOCK_ARCLENGTH, args[3], args[6], args[7], args[10],
                      args[11])
        return args

    one = arrays(3000.0)
    SC.run_ensemble_small_clock(*one, empty_fold(plant.n_cases))
    cut = arrays(3000.0)
    pending = 0
    for t_stop in np.linspace(0.37, 3000.0, 2000):
        cut[0] = float(t_stop)
        SC.run_ensemble_small_clock(*cut, empty_fold(plant.n_cases))
        pending += int((cut[10][0, LY.NOISE_THIN] == SC.TH_PENDING).sum())
    assert pending > 10
    count = one[14][0]
    assert count > 20 and cut[14][0] == count
    np.testing.assert_array_equal(cut[13][0, :count], one[13][0, :count])
    np.testing.assert_allclose(cut[12][0, :count], one[12][0, :count], rtol=0, atol=ATOL_X)
