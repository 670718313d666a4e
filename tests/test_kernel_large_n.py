"""The event-queue kernel (kernels/queue.py) against the dense kernel (kernels/ensemble.py).

Both simulate the same hybrid system exactly; for the distance clock the queue kernel only
changes the bookkeeping (lazy states, heaps, pressure-band bounds), so with the same seed
they must give the same events: the same sequence of (trajectory, j, case, valve), and times
and states equal up to rounding. Under the time clock the queue thins the open valves'
hazard where the dense kernel integrates it: their draws differ, and they are compared in
law (KS tests with fixed seeds), by the random time change, and the queue against itself
cut into many calls. The last test checks the open-valve crossing solver they share against an
independent search. No timing here (benchmarks/ measures speed).
"""
import numba
import numpy as np
import pytest
from scipy import stats

import refsync
import refsync.simulation as S
from refsync.benchmarking import spread_start
from refsync.model.config import plant_from_dict
from refsync.noise.thickening import NoiseSpec

ATOL_T = 1e-9   # s, event times
ATOL_X = 1e-9   # degrees C / bar, states at events


def run(plant, t_end, init, kernel, monkeypatch, eps=0.0, n=2, seed=11, progress=False,
        clock="distance", **kw):
    monkeypatch.setattr(S, "KERNEL", kernel)
    res = S.simulate(plant, t_end, init, noise=NoiseSpec(epsilon=eps, clock=clock), n=n,
                     seed=seed, threads=1, progress=progress, **kw)
    assert S.LAST_KERNEL_STATS["kernel"] == ("dense" if kernel == "dense" else "queue")
    return res


def assert_same_events(a, b):
    ea, eb = a.events, b.events
    assert len(ea) == len(eb) > 0
    for col in ("trajectory", "j", "case", "valve"):
        np.testing.assert_array_equal(ea[col].values, eb[col].values, err_msg=col)
    np.testing.assert_allclose(ea["t"].values, eb["t"].values, rtol=0, atol=ATOL_T)
    xcols = [c for c in ea.columns if c.startswith("T_")] + ["P"]
    np.testing.assert_allclose(ea[xcols].values, eb[xcols].values, rtol=0, atol=ATOL_X)
    np.testing.assert_array_equal(a.final_valves, b.final_valves)
    np.testing.assert_allclose(a.final, b.final, rtol=0, atol=ATOL_X)
    np.testing.assert_array_equal(a.n_jumps, b.n_jumps)


def hetero_plant(n_cases, vary_k=False, seed=1):
    """Physical preset grown to n_cases with per-case bands, loads and pressure steps drawn
    from the config's [distribution] table (and, with vary_k, the open-valve rate too)."""
    dist = {"seed": seed, "T_l": {"uniform": [-0.5, 0.5]}, "T_u": {"uniform": [4.5, 5.5]},
            "b": {"uniform": [0.022, 0.027]}, "m": {"uniform": [0.004, 0.013]}}
    if vary_k:
        dist["c"] = {"uniform": [0.004, 0.006]}
    return plant_from_dict({"preset": "physical", "n_cases": n_cases, "distribution": dist},
                           "test config")


@pytest.mark.parametrize("n_cases", [10, 50])
@pytest.mark.parametrize("eps", [0.0, 0.2])
def test_same_events_heterogeneous_bands(n_cases, eps, monkeypatch):
    plant = hetero_plant(n_cases)
    assert len({c.T_u for c in plant.cases}) == n_cases
    init = [spread_start(plant)]
    t_end = 4e5 / n_cases
    dense = run(plant, t_end, init, "dense", monkeypatch, eps=eps)
    queue = run(plant, t_end, init, "auto", monkeypatch, eps=eps)
    assert_same_events(dense, queue)


@pytest.mark.parametrize("eps", [0.0, 0.15])
def test_same_events_distinct_open_rates(eps, monkeypatch):
    """Cases with different k = a + c use one pressure accumulator each."""
    plant = hetero_plant(10, vary_k=True)
    assert len({c.c for c in plant.cases}) == 10
    init = [spread_start(plant)]
    dense = run(plant, 3e4, init, "dense", monkeypatch, eps=eps)
    queue = run(plant, 3e4, init, "auto", monkeypatch, eps=eps)
    assert_same_events(dense, queue)


@pytest.mark.parametrize("eps", [0.0, 0.1])
def test_same_events_paper_n2(eps, monkeypatch):
    """N = 2 from the synchronized point: at eps = 0 both cases switch at the same instants
    (ties, resolved in case order) for the whole run."""
    plant = refsync.preset("paper")
    init = [[0.0, 0.0, 15.23], [0.0, 2.5, 0.068]]
    dense = run(plant, 1e5, init, "dense", monkeypatch, eps=eps)
    queue = run(plant, 1e5, init, "queue", monkeypatch, eps=eps)  # "auto": kernels/small.py
    assert_same_events(dense, queue)
    if eps == 0.0:
        e = queue.events[queue.events.trajectory == 0]
        # simultaneous switchings come in pairs at one t, case 1 first
        assert (e.t.values[0::2] == e.t.values[1::2]).all()
        assert (e.case.values[0::2] == 1).all()


def test_ties_of_identical_cases(monkeypatch):
    """Ten identical cases started together switch together: ten switchings per instant, in
    case order, identical in both kernels."""
    plant = refsync.preset("physical", n_cases=10)
    init = [[0.0] * 10 + [plant.beta / plant.alpha]]
    dense = run(plant, 5e3, init, "dense", monkeypatch, n=1)
    queue = run(plant, 5e3, init, "auto", monkeypatch, n=1)
    assert_same_events(dense, queue)
    e = queue.events
    assert (np.diff(e.t.values.reshape(-1, 10), axis=1) == 0).all()
    assert (e.case.values.reshape(-1, 10) == np.arange(1, 11)).all()


def test_samples_small_buffers_and_chunks(monkeypatch):
    """Samples, small event and sample buffers (many kernel calls) and progress chunks (the
    queue kernel rebuilds its heaps at every call)."""
    plant = hetero_plant(12)
    init = [spread_start(plant)]
    kw = dict(eps=0.1, sample_dt=7.0)
    dense = run(plant, 2e4, init, "dense", monkeypatch, **kw)
    monkeypatch.setattr(S, "EVENTS_PER_CALL", 64)
    monkeypatch.setattr(S, "SAMPLES_PER_CALL", 100)
    queue = run(plant, 2e4, init, "auto", monkeypatch, progress=True, **kw)
    assert_same_events(dense, queue)
    for var in ("T", "P", "valve"):
        np.testing.assert_allclose(dense.samples[var].values, queue.samples[var].values,
                                   rtol=0, atol=ATOL_X, err_msg=var)


def test_threads_give_identical_events(monkeypatch):
    plant = hetero_plant(20)
    init = [spread_start(plant)]
    monkeypatch.setattr(S, "KERNEL", "auto")
    one = S.simulate(plant, 1e4, init, noise=NoiseSpec(epsilon=0.1), n=4, seed=3, threads=1,
                     progress=False)
    two = S.simulate(plant, 1e4, init, noise=NoiseSpec(epsilon=0.1), n=4, seed=3,
                     threads=min(2, numba.config.NUMBA_NUM_THREADS),
                     progress=False)
    assert one.events.equals(two.events)


def test_the_clocks_kernels(monkeypatch):
    """Beyond SMALL_MAX_CASES every clock takes the event queue (arclength: kernels/
    queue_arc.py, the store preset's rack too) where the cases share their rates; a rack
    plant of fewer than ARC_RACK_MIN_CASES cases runs arclength on the dense kernel (faster);
    at N = 2 without a rack the small-N kernels (kernels/small.py, kernels/small_clock.py)."""
    monkeypatch.setattr(S, "KERNEL", "auto")
    for plant, kernels in ((refsync.preset("physical", n_cases=S.SMALL_MAX_CASES + 1),
                            {"arclength": "queue", "time": "queue", "distance": "queue"}),
                           (refsync.preset("store"),
                            {"arclength": "queue", "time": "queue", "distance": "queue"}),
                           (refsync.preset("store", n_cases=S.ARC_RACK_MIN_CASES - 1),
                            {"arclength": "dense", "time": "queue", "distance": "queue"}),
                           (refsync.preset("store", n_cases=S.ARC_RACK_MIN_CASES),
                            {"arclength": "queue", "time": "queue", "distance": "queue"}),
                           (refsync.preset("paper"), {"arclength": "small_clock",
                                                      "time": "small_clock",
                                                      "distance": "small"})):
        for clock, kernel in kernels.items():
            S.simulate(plant, 2e3, [spread_start(plant)],
                       noise=NoiseSpec(epsilon=0.1, clock=clock), progress=False)
            assert S.LAST_KERNEL_STATS["kernel"] == kernel


# The time clock: the event queue thins its open valves' hazard (kernels/queue.py,
# _thin_start), the dense kernel integrates it (kernels/hazard.py), and their draws differ, so
# the two are compared in law (as tests/test_kernel_small_clock.py compares small_clock):
# for each event index j the j-th switching's time and offset are iid over trajectories from
# one start, and a two-sample KS test per j and quantity at level ALPHA (the false-failure
# rate for a seed drawn at random; each test uses fixed seeds, so it is deterministic).
ALPHA = 1e-3
TIME_LAW_SETTINGS = {
    # plant, eps, start, horizon (s), trajectories, events compared
    "paper": (lambda: refsync.preset("paper"), 0.2, [[4.95, 1.0, 0.068]], 900.0, 1500, 6),
    "ten heterogeneous": (lambda: hetero_plant(10, vary_k=True), 0.2, None, 400.0, 1500, 8),
    # noise-free cases beside thinned ones: their crossings use the pressure band's bounds,
    # which a thinned candidate must respect (it is decided only while P stays in the band)
    "eight, some noise-free": (lambda: hetero_plant(8), (0.0, 0.1, 0.2, 0.0, 0.3, 0.05, 0.0,
                                                        0.15), None, 400.0, 1500, 8),
}


def _offsets(ev, plant):
    """u at each switching: T_q - T_u at an opening, T_l - T_q at a closing (degrees C)."""
    arr = plant.as_arrays()
    q = ev["case"].to_numpy() - 1
    T = ev[[f"T_{i}" for i in range(1, plant.n_cases + 1)]].to_numpy()[np.arange(len(q)), q]
    return np.where(ev["valve"].to_numpy() == 1, T - arr["T_u"][q], arr["T_l"][q] - T)


def _per_event(res, plant, j_max, eps=None):
    """{j: (times, offsets)} of every trajectory's j-th switching of a noisy case (eps > 0:
    a noise-free case can switch at the same time in every trajectory, which a KS test of
    two kernels would tell apart by their rounding)."""
    ev = res.events
    ev = ev[ev["case"].to_numpy() > 0]  # a rack's stage changes (case 0) are not switchings
    u = _offsets(ev, plant)
    if eps is not None:
        e = np.broadcast_to(np.asarray(eps, dtype=float), (plant.n_cases,))
        noisy = e[ev["case"].to_numpy() - 1] > 0.0
        ev, u = ev[noisy], u[noisy]
    j = ev.groupby("trajectory").cumcount().to_numpy() + 1
    return {k: (ev["t"].to_numpy()[j == k], u[j == k]) for k in range(1, j_max + 1)}


def assert_same_law(a_run, b_run, plant, n, j_max, eps=None):
    """Two-sample KS at ALPHA of the j-th noisy switching's time and offset, j <= j_max, of
    two runs of n iid trajectories (see above)."""
    a, b = _per_event(a_run, plant, j_max, eps), _per_event(b_run, plant, j_max, eps)
    for j in range(1, j_max + 1):
        assert len(a[j][0]) > 0.95 * n and len(b[j][0]) > 0.95 * n, j
        for what, x, y in (("time", a[j][0], b[j][0]), ("offset", a[j][1], b[j][1])):
            p = stats.ks_2samp(x, y).pvalue
            assert p > ALPHA, f"event {j}, {what}: KS p = {p:.3g}"


@pytest.mark.parametrize("setting", sorted(TIME_LAW_SETTINGS))
def test_time_clock_same_law_as_dense(setting, monkeypatch):
    """H0: under the time clock the j-th switching's time and offset have the same law in
    the event queue (thinning) as in the dense kernel (the integrated hazard). Two-sample KS
    per j and quantity at ALPHA, on iid trajectories from one start (different seeds)."""
    make, eps, init, t_end, n, j_max = TIME_LAW_SETTINGS[setting]
    plant = make()
    init = init or [spread_start(plant)]
    queue = run(plant, t_end, init, "queue", monkeypatch, eps=eps, clock="time", n=n, seed=101)
    dense = run(plant, t_end, init, "dense", monkeypatch, eps=eps, clock="time", n=n, seed=202)
    assert_same_law(queue, dense, plant, n, j_max, eps)
    u = _offsets(queue.events, plant)
    e = np.broadcast_to(np.asarray(eps, dtype=float), (plant.n_cases,))[
        queue.events["case"].to_numpy() - 1]
    assert np.all(np.abs(u) <= e + 1e-12) and np.abs(u).max() > 0.5 * e.max()
    np.testing.assert_allclose(u[e == 0.0], 0.0, rtol=0, atol=1e-9)  # on their thresholds


def test_time_clock_comparison_detects_a_wrong_law(monkeypatch):
    """Power check: the same comparison tells the time clock from the distance clock (whose
    switching offsets are uniform on the band) in the queue."""
    make, eps, init, t_end, n, _ = TIME_LAW_SETTINGS["paper"]
    plant = make()
    timed = run(plant, t_end, init, "queue", monkeypatch, eps=eps, clock="time", n=n, seed=101)
    dist = run(plant, t_end, init, "queue", monkeypatch, eps=eps, clock="distance", n=n,
               seed=101)
    a, b = _per_event(timed, plant, 2), _per_event(dist, plant, 2)
    assert stats.ks_2samp(a[2][1], b[2][1]).pvalue < 1e-6


def cut_test_start(n_cases, high_p=False):
    """The plant and start of the runs cut into calls: the paper preset from (1, 3, 0.5), or
    n_cases heterogeneous cases spread over their bands, with P (``high_p``) at twice the top
    of the modes' pressure range (beta + sum m) / alpha, from which it falls into the range
    over the first calls of a run."""
    if n_cases is None:
        return refsync.preset("paper"), [[1.0, 3.0, 0.5]]
    plant = hetero_plant(n_cases)
    init = [spread_start(plant)]
    if high_p:
        init[0][-1] = 2.0 * (plant.beta + plant.as_arrays()["m"].sum()) / plant.alpha
    return plant, init


@pytest.mark.parametrize("n_cases,eps,t_end,high_p", [(None, 0.1, 2e4, False),
                                                       (10, 0.2, 5e3, False),
                                                       (50, 0.1, 2e3, False),
                                                       (10, 0.2, 3e3, True)])
def test_time_clock_does_not_depend_on_the_cuts(n_cases, eps, t_end, high_p, monkeypatch):
    """The queue's time clock draws at points of time taken in time order (a candidate, its
    uniform, the next target), with bounds on the pressure range of the run's first call
    (``high_p``: P starts at twice the modes' range and falls into it), so a run cut into
    many kernel calls (small event buffers, progress chunks) gives the events of one call,
    to rounding, as the dense kernel does."""
    plant, init = cut_test_start(n_cases, high_p)
    whole = run(plant, t_end, init, "queue", monkeypatch, eps=eps, clock="time")
    monkeypatch.setattr(S, "EVENTS_PER_CALL", 7)
    chunked = run(plant, t_end, init, "queue", monkeypatch, eps=eps, clock="time", progress=True)
    assert_same_events(whole, chunked)
    assert S.LAST_KERNEL_STATS["kernel"] == "queue"


def test_time_clock_integrated_hazard_is_exponential(monkeypatch):
    """H0: in the queue's time clock the integrated hazard from a facet's activation to its
    switching, recomputed independently by quadrature along the exact flow
    (tests/test_noise_clocks.py), is iid Exp(1) per (case, facet): one-sample KS at ALPHA,
    at least 300 switchings per group (four heterogeneous cases, per-case eps)."""
    from test_noise_clocks import integrated_hazards
    plant = hetero_plant(4, vary_k=True)
    eps = (0.1, 0.2, 0.3, 0.15)
    res = run(plant, 6e4, [spread_start(plant)], "queue", monkeypatch, eps=eps, clock="time",
              n=2, seed=31)
    assert_exponential(integrated_hazards(plant, res, np.asarray(eps), "time"), 8)


def assert_exponential(lams, groups, at_least=300):
    """One-sample KS against Exp(1) at ALPHA of each (case, facet)'s integrated hazards."""
    assert len(lams) == groups
    for (case, valve), lam in sorted(lams.items()):
        assert len(lam) >= at_least, (case, valve, len(lam))
        p = stats.kstest(lam, "expon").pvalue
        assert p > ALPHA, f"case {case}, {'opening' if valve else 'closing'}: KS p = {p:.3g}"


def test_thousand_cases_open_share(monkeypatch):
    """N = 1000 physical cases from the spread start: the kernel runs, refines about one open
    valve per event, and about one valve in seven is open (time average over the run)."""
    plant = refsync.preset("physical", n_cases=1000)
    monkeypatch.setattr(S, "KERNEL", "auto")
    res = S.simulate(plant, 3e3, [spread_start(plant)], noise=NoiseSpec(epsilon=0.1),
                     sample_dt=10.0, record_events=False, progress=False)
    stats = S.LAST_KERNEL_STATS
    assert stats["switchings"] == res.n_events > 10_000
    assert stats["refinements"] < 3 * stats["switchings"]
    share = res.samples.valve.values[0, 150:].mean()  # after the first cycle
    assert 0.1 < share < 0.2


def test_per_case_eps_open_start_and_threshold_start(monkeypatch):
    """Per-case eps (some 0), valves open at the start, and cases starting on a facet (they
    switch at t = 0, one jump each, in case order)."""
    plant = hetero_plant(8)
    eps = (0.0, 0.1, 0.2, 0.0, 0.3, 0.05, 0.0, 0.15)
    init = spread_start(plant)
    init[0] = plant.cases[0].T_u      # closed on its opening facet
    init[3] = plant.cases[3].T_u
    valves = [0, 1, 0, 0, 1, 1, 0, 0]
    kw = dict(eps=eps, valves=valves)
    dense = run(plant, 2e4, [init], "dense", monkeypatch, **kw)
    queue = run(plant, 2e4, [init], "queue", monkeypatch, **kw)  # "auto": kernels/small.py
    assert_same_events(dense, queue)
    first = queue.events[queue.events.trajectory == 0].iloc[:2]
    assert list(first.t) == [0.0, 0.0] and list(first.case) == [1, 4]


def test_open_cross_against_a_scan():
    """flows.open_cross (frozen-pressure bracket + Halley) against an independent search: the
    open-valve temperature in closed form on a fine grid, the first sign change refined by
    brentq. Random modes, both directions, s_lo > 0, k < 0, 0 < k << alpha and k ~ alpha."""
    from scipy.optimize import brentq

    from refsync.kernels.flows import open_cross

    def temp(T0, k, g, f, Pinf, dP, alpha, s):
        # T = T0 + (g Pinf + f - k T0) phi(k, s) + g dP psi(k, alpha, s), plain numpy
        phi = s if k == 0 else -np.expm1(-k * s) / k
        r = alpha - k
        psi = np.exp(-k * s) * (s if r == 0 else -np.expm1(-r * s) / r)
        return T0 + (g * Pinf + f - k * T0) * phi + g * dP * psi

    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(300):
        k = rng.choice([rng.uniform(-0.003, 0.0), rng.uniform(1e-4, 0.01), 0.056 * (1 + 1e-9),
                        rng.uniform(0.01, 0.08)])
        g, f = rng.uniform(-0.08, 0.08), rng.uniform(-0.2, 0.1)
        Pinf, dP, alpha = rng.uniform(0, 30), rng.uniform(-30, 30), 0.056
        T0, L = rng.uniform(-2, 7), rng.uniform(-1, 6)
        direction = rng.choice([-1.0, 1.0])
        s_lo = rng.choice([0.0, rng.uniform(0, 50)])
        got = open_cross(T0, k, g, f, Pinf, dP, alpha, L, direction, s_lo)
        grid = s_lo + np.linspace(0.0, 3000.0, 300_001)
        D = direction * (temp(T0, k, g, f, Pinf, dP, alpha, grid) - L)
        hit = np.nonzero(D >= 0)[0]
        if not len(hit):
            assert got == np.inf or got > grid[-1], (T0, k, g, f, Pinf, dP, L, direction, s_lo)
            continue
        i = hit[0]
        want = s_lo if i == 0 else brentq(
            lambda s: direction * (temp(T0, k, g, f, Pinf, dP, alpha, s) - L), grid[i - 1],
            grid[i], xtol=1e-14, rtol=1e-15)
        assert abs(got - want) <= 1e-9 * (1 + want), (T0, k, g, f, Pinf, dP, L, direction, s_lo)
        checked += 1
    assert checked > 100
