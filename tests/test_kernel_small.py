"""The small-N kernel (kernels/small.py) against the event-queue and dense kernels.

All three simulate the same hybrid system exactly; the small kernel scans the N cases at
every event instead of keeping heaps and lower bounds, so with the same seed it must give the
same events: the same sequence of (trajectory, j, case, valve), and times and states equal up
to rounding (1e-9 s, 1e-9 degrees C / bar), samples and final states included. Which kernel
runs is read from refsync.simulation.LAST_KERNEL_STATS; KERNEL = "small" forces the small
kernel (where it applies, whatever N), "queue" the event queue and "dense" the dense kernel.
No timing here (benchmarks/bench_plain_loop.py).
"""
import math

import numba
import numpy as np
import pytest

import refsync
import refsync.simulation as S
from refsync.benchmarking import spread_start
from refsync.kernels import ensemble as K
from refsync.kernels import layout as LY
from refsync.kernels import small as SM
from refsync.summaries import empty_fold
from refsync.noise.streams import seed_states
from refsync.model.config import plant_from_dict
from refsync.model.remedies import Remedy
from refsync.noise.thickening import NoiseSpec

# The event-by-event comparison of the event-queue and dense kernels, with its tolerances
# (1e-9 s and 1e-9 degrees C / bar).
from test_kernel_large_n import ATOL_T, ATOL_X, assert_same_events  # noqa: E402


def run(plant, t_end, init, kernel, monkeypatch, eps=0.0, n=2, seed=11, threads=1, **kw):
    monkeypatch.setattr(S, "KERNEL", kernel)
    res = S.simulate(plant, t_end, init, noise=NoiseSpec(epsilon=eps), n=n, seed=seed,
                     threads=threads, progress=kw.pop("progress", False), **kw)
    want = {"auto": "small", "small": "small", "queue": "queue", "dense": "dense"}[kernel]
    assert S.LAST_KERNEL_STATS["kernel"] == want
    return res


def three_kernels(plant, t_end, init, monkeypatch, **kw):
    """Run small (forced: N may exceed SMALL_MAX_CASES), queue and dense with the same
    arguments; check they agree; return the small kernel's run."""
    small = run(plant, t_end, init, "small", monkeypatch, **kw)
    for other in ("queue", "dense"):
        assert_same_events(small, run(plant, t_end, init, other, monkeypatch, **kw))
    return small


def hetero_plant(n_cases, seed=1):
    """Physical preset grown to n_cases with per-case bands, loads and pressure steps drawn
    from the config's [distribution] table."""
    dist = {"seed": seed, "T_l": {"uniform": [-0.5, 0.5]}, "T_u": {"uniform": [4.5, 5.5]},
            "b": {"uniform": [0.022, 0.027]}, "m": {"uniform": [0.004, 0.013]}}
    return plant_from_dict({"preset": "physical", "n_cases": n_cases, "distribution": dist},
                           "test config")


@pytest.mark.parametrize("eps", [0.0, 0.1])
def test_paper_n2(eps, monkeypatch):
    """N = 2 from the synchronized point (at eps = 0 both cases switch at the same instants,
    case 1 first, for the whole run) and from a desynchronized start."""
    plant = refsync.preset("paper")
    init = [[0.0, 0.0, 15.23], [0.0, 2.5, 0.068]]
    small = three_kernels(plant, 1e5, init, monkeypatch, eps=eps)
    if eps == 0.0:
        e = small.events[small.events.trajectory == 0]
        assert len(e) > 100
        assert (e.t.values[0::2] == e.t.values[1::2]).all()
        assert (e.case.values[0::2] == 1).all() and (e.case.values[1::2] == 2).all()


@pytest.mark.parametrize("eps", [0.0, 0.1])
def test_physical_n2_spread_start(eps, monkeypatch):
    plant = refsync.preset("physical")
    three_kernels(plant, 5e4, [spread_start(plant)], monkeypatch, eps=eps, n=3, seed=5)


@pytest.mark.parametrize("n_cases", [3, 5, 8])
@pytest.mark.parametrize("eps", [0.0, 0.2])
def test_heterogeneous_bands(n_cases, eps, monkeypatch):
    plant = hetero_plant(n_cases, seed=n_cases)
    assert len({c.T_u for c in plant.cases}) == n_cases
    three_kernels(plant, 4e4, [spread_start(plant)], monkeypatch, eps=eps)


def test_identical_cases_switch_together(monkeypatch):
    """Eight identical cases started together: eight switchings per instant, in case order."""
    plant = refsync.preset("physical", n_cases=8)
    init = [[0.0] * 8 + [plant.beta / plant.alpha]]
    small = three_kernels(plant, 5e3, init, monkeypatch, n=1)
    e = small.events
    assert len(e) >= 80
    assert (np.diff(e.t.values.reshape(-1, 8), axis=1) == 0).all()
    assert (e.case.values.reshape(-1, 8) == np.arange(1, 9)).all()


def test_per_case_eps_open_start_and_threshold_start(monkeypatch):
    """Per-case eps (some 0), valves open at the start, and cases starting on a facet (they
    switch at t = 0, one jump each, in case order)."""
    plant = hetero_plant(8)
    eps = (0.0, 0.1, 0.2, 0.0, 0.3, 0.05, 0.0, 0.15)
    init = spread_start(plant)
    init[0] = plant.cases[0].T_u      # closed on its opening facet
    init[3] = plant.cases[3].T_u
    valves = [0, 1, 0, 0, 1, 1, 0, 0]
    small = three_kernels(plant, 2e4, [init], monkeypatch, eps=eps, valves=valves)
    first = small.events[small.events.trajectory == 0].iloc[:2]
    assert list(first.t) == [0.0, 0.0] and list(first.case) == [1, 4]


def test_samples_tiny_buffers_and_chunks(monkeypatch):
    """Samples, tiny event and sample buffers (many kernel calls, each resuming where the last
    stopped) and progress chunks against unchunked runs of the other kernels."""
    plant = hetero_plant(5)
    init = [spread_start(plant)]
    kw = dict(eps=0.1, sample_dt=7.0)
    queue = run(plant, 2e4, init, "queue", monkeypatch, **kw)
    dense = run(plant, 2e4, init, "dense", monkeypatch, **kw)
    monkeypatch.setattr(S, "EVENTS_PER_CALL", 7)    # the driver keeps at least N + 2
    monkeypatch.setattr(S, "SAMPLES_PER_CALL", 64)
    small = run(plant, 2e4, init, "auto", monkeypatch, progress=True, **kw)
    for other in (queue, dense):
        assert_same_events(small, other)
        for var in ("T", "P", "valve"):
            np.testing.assert_allclose(small.samples[var].values, other.samples[var].values,
                                       rtol=0, atol=ATOL_X, err_msg=var)
    assert small.samples.sizes["time"] == math.floor(2e4 / 7.0) + 1


def test_counting_only_and_states_off(monkeypatch):
    """Events counted but not recorded (as ``refsync bench`` runs), events without states,
    and events folded into the streaming summaries (as a sweep chunk runs): the same
    trajectories as the recorded run, to the bit. A case switching at its own crossing is
    at its level by construction in every path (before issue 12's eighth session the
    recording and folding paths evaluated the flow there instead: the same to ~1e-15, not
    bitwise, and a flow evaluation more per event for the fold)."""
    from refsync.summaries import SummarySpec
    plant = refsync.preset("paper")
    init = [spread_start(plant)]
    full = run(plant, 5e4, init, "auto", monkeypatch, eps=0.1, n=3)
    counted = run(plant, 5e4, init, "auto", monkeypatch, eps=0.1, n=3, record_events=False)
    bare = run(plant, 5e4, init, "auto", monkeypatch, eps=0.1, n=3, record_states=False)
    folded = run(plant, 5e4, init, "auto", monkeypatch, eps=0.1, n=3,
                 summaries=SummarySpec(0.0, None, True))
    for res in (counted, bare, folded):
        np.testing.assert_array_equal(res.n_jumps, full.n_jumps)
        np.testing.assert_array_equal(res.final_valves, full.final_valves)
        np.testing.assert_array_equal(res.final, full.final)
    assert len(counted.events) == 0 and len(folded.events) == 0
    for col in ("trajectory", "j", "case", "valve", "t"):
        np.testing.assert_array_equal(bare.events[col].values, full.events[col].values)


def test_threads_give_identical_events(monkeypatch):
    plant = hetero_plant(4)
    init = [spread_start(plant)]
    one = run(plant, 2e4, init, "auto", monkeypatch, eps=0.1, n=6, seed=3, threads=1)
    two = run(plant, 2e4, init, "auto", monkeypatch, eps=0.1, n=6, seed=3,
              threads=min(2, numba.config.NUMBA_NUM_THREADS))
    assert one.events.equals(two.events)
    np.testing.assert_array_equal(one.final, two.final)


def test_dispatch(monkeypatch):
    """The small kernel runs the exact method for N <= SMALL_MAX_CASES with the distance clock
    (or eps = 0 under any clock), without rack or remedy; the rest keep their kernels."""
    monkeypatch.setattr(S, "KERNEL", "auto")
    paper = refsync.preset("paper")
    init = [[0.0, 2.5, 0.068]]

    def kernel_of(plant, init, **kw):
        noise = kw.pop("noise", NoiseSpec(0.1))
        S.simulate(plant, 2e3, init, noise=noise, progress=False, **kw)
        return S.LAST_KERNEL_STATS["kernel"]

    assert kernel_of(paper, init) == "small"
    for clock in ("time", "arclength"):
        assert kernel_of(paper, init, noise=NoiseSpec(0.0, clock=clock)) == "small"
    # (with noise the time and arclength clocks take kernels/small_clock.py:
    # tests/test_kernel_small_clock.py)
    assert kernel_of(paper, init, noise=NoiseSpec(0.1, clock="time")) == "small_clock"
    assert kernel_of(paper, init, noise=NoiseSpec(0.1, clock="arclength")) == "small_clock"
    assert kernel_of(paper, init, noise=NoiseSpec(0.2, clock="time", method="sampled",
                                                  dt=1.0)) == "dense"
    assert kernel_of(paper, init, remedy=Remedy("dither", 0.4)) == "queue"
    big = refsync.preset("physical", n_cases=S.SMALL_MAX_CASES + 1)
    assert kernel_of(big, [spread_start(big)]) == "queue"
    edge = refsync.preset("physical", n_cases=S.SMALL_MAX_CASES)
    assert kernel_of(edge, [spread_start(edge)]) == "small"
    store = refsync.preset("store")
    assert store.compressor is not None
    assert kernel_of(store, [spread_start(store)]) == "queue"
    monkeypatch.setattr(S, "KERNEL", "queue")
    assert kernel_of(paper, init) == "queue"
    monkeypatch.setattr(S, "KERNEL", "small")  # forced: any N, still no rack
    assert kernel_of(big, [spread_start(big)]) == "small"
    assert kernel_of(store, [spread_start(store)]) == "queue"


def _packed(plant, init, t_end, cap):
    """The kernels' packed arrays for one trajectory of ``plant`` from ``init`` (valves
    closed, eps = 0, events and states recorded), as refsync.simulate builds them."""
    N = plant.n_cases
    cases, stages, control = S.pack_plant(plant, np.zeros(N))
    x = np.array([init], dtype=np.float64)
    valve = np.zeros((1, N), dtype=np.int8)
    clock = np.zeros((1, LY.CLK_COLS))
    clock[:, LY.CLK_TIMER] = math.inf
    counts = np.zeros((1, LY.CNT_COLS), dtype=np.int64)
    noise = np.zeros((1, LY.NOISE_ROWS, N))
    rng = seed_states(0, 1)
    times = np.array([0.0, t_end, 0.0, 0.0])
    options = np.zeros(LY.OPT_COLS, dtype=np.int64)
    options[[LY.OPT_METHOD, LY.OPT_CLOCK, LY.OPT_RECORD_EVENTS, LY.OPT_RECORD_STATES]] = \
        K.METHOD_EXACT, K.CLOCK_DISTANCE, 1, 1
    return (t_end, times, options, cases, stages, control, x, valve, clock, counts, noise, rng,
            np.zeros((1, cap, 2 + N)), np.zeros((1, cap, LY.EVI_COLS), dtype=np.int64),
            np.zeros(1, dtype=np.int64), np.zeros((1, 0, N + 1)), np.zeros((1, 0, N), np.int8),
            np.zeros(1, dtype=np.int64))


def test_zeno_and_full_buffer_status():
    """A zero-width band (which the plant's validation rejects, so the arrays are built here)
    switches forever at one instant: the kernel stops with ZENO, as the dense kernel does,
    having recorded no event of the last instant; a normal band fills the small event buffer
    and stops with BUFFER_FULL before an instant that does not fit."""
    plant = refsync.preset("paper")
    args = _packed(plant, [5.0, 5.0, 0.068], 1e4, 64)
    args[3][:, LY.CASE_TL] = args[3][:, LY.CASE_TU]
    dense_args = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)
    args = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)
    SM.run_ensemble_small(*args, empty_fold(plant.n_cases))
    K.run_ensemble(*dense_args)
    counts, ev_count = args[9], args[14]
    assert counts[0, LY.CNT_STATUS] == K.ZENO == dense_args[9][0, LY.CNT_STATUS]
    assert counts[0, LY.CNT_J] == dense_args[9][0, LY.CNT_J] > 0
    assert args[8][0, LY.CLK_T] == 0.0
    args = _packed(plant, [0.0, 2.5, 0.068], 1e5, 15)
    SM.run_ensemble_small(*args, empty_fold(plant.n_cases))
    counts, ev_count, cap = args[9], args[14], args[12].shape[1]
    assert counts[0, LY.CNT_STATUS] == K.BUFFER_FULL
    assert cap - plant.n_cases < ev_count[0] <= cap
    assert counts[0, LY.CNT_J] == ev_count[0]
    assert 0.0 < args[8][0, LY.CLK_T] < 1e5


@pytest.mark.parametrize("name", ["paper_det_queue", "paper_dist_queue", "physical_dist_queue"])
def test_stored_events_of_before_issue_10(name, monkeypatch):
    """The N = 2 scenarios of tests/test_norack_bitwise.py (expectations stored with the
    event-queue kernel of commit 80f2c95, which that test checks bit for bit on the event
    queue): the small kernel gives the same events, times and states to rounding."""
    import norack_scenarios as NS
    from test_norack_bitwise import DATA
    sc = list(NS.SCENARIOS[name])
    assert sc[6] == "queue"
    sc[6] = "auto"
    monkeypatch.setitem(NS.SCENARIOS, name, tuple(sc))
    ev, final = NS.run_scenario(name)
    assert S.LAST_KERNEL_STATS["kernel"] == "small"
    assert len(ev["t"]) > 10
    for c in ("trajectory", "j", "case", "valve"):
        np.testing.assert_array_equal(ev[c], DATA[f"{name}/{c}"], err_msg=c)
    for c in [c for c in ev if c.startswith("T_")] + ["t", "P"]:
        np.testing.assert_allclose(ev[c], DATA[f"{name}/{c}"], rtol=0, atol=ATOL_X, err_msg=c)
    np.testing.assert_allclose(final, DATA[f"{name}/final"], rtol=0, atol=ATOL_X)
