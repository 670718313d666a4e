"""Reproducibility of the noise: eps = 0 is the deterministic system, and a trajectory's events
depend only on the seed and its index (not on threads, on n, or on how the runs are split).

Trajectory r draws from child r of ``SeedSequence(seed)`` (xoshiro256**), so all of these are
exact (bit-for-bit) comparisons of event tables; none is statistical.
"""
import numba
import numpy as np
import pandas as pd
import pytest

import refsync
from refsync import CLOCKS, NoiseSpec

SPECS = [NoiseSpec(0.1, clock=c) for c in CLOCKS] + [
    NoiseSpec((0.05, 0.2), clock="time"),
    NoiseSpec(0.1, method="sampled", dt=0.5),
    NoiseSpec(0.1, clock="arclength", method="sampled", dt=0.5),
]
IDS = ["distance", "arclength", "time", "time, eps per case", "sampled", "sampled arclength"]
START = [0.0, 2.5, 0.068]


def _run(paper, noise, t_end=1e4, **kw):
    kw.setdefault("threads", 1)
    return refsync.simulate(paper, t_end, START, noise=noise, **kw)


def _same(a, b):
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True),
                                  check_exact=True)


@pytest.mark.parametrize("start", [START, [0.0, 0.0, 15.23]], ids=["apart", "synchronized"])
@pytest.mark.parametrize("clock", CLOCKS)
def test_eps_zero_is_deterministic(paper, clock, start):
    """eps = 0 under every clock gives exactly the events of the noise-free simulation, for
    any seed (the synchronized start exercises simultaneous switchings)."""
    ref = refsync.simulate(paper, 2e4, start, threads=1)
    assert len(ref.events) > 100
    for seed in (0, 12345):
        run = refsync.simulate(paper, 2e4, start, noise=NoiseSpec(0.0, clock=clock), seed=seed,
                               n=2, threads=1)
        for r in range(2):
            _same(run.trajectory_events(r).drop(columns="trajectory"),
                  ref.events.drop(columns="trajectory"))
        assert np.array_equal(run.final[0], ref.final[0])


def test_eps_zero_for_one_case_only(paper):
    """eps = (0, 0.1): case 1 switches exactly on its thresholds, case 2 does not."""
    run = _run(paper, NoiseSpec((0.0, 0.1)), t_end=2e4)
    ev = run.events
    one = ev[ev["case"] == 1]
    T1 = one["T_1"].to_numpy()
    opening = one["valve"].to_numpy() == 1
    assert np.allclose(T1[opening], 5.0, rtol=0, atol=1e-12)
    assert np.allclose(T1[~opening], 0.0, rtol=0, atol=1e-12)
    two = ev[ev["case"] == 2]
    assert np.abs(two["T_2"].to_numpy()[two["valve"].to_numpy() == 1] - 5.0).max() > 1e-3


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
@pytest.mark.parametrize("noise", SPECS, ids=IDS)
def test_threads_do_not_change_events(paper, noise):
    """The same seed gives identical events with 1 and 2 threads."""
    one = _run(paper, noise, n=6, seed=9, threads=1)
    two = _run(paper, noise, n=6, seed=9, threads=2)
    assert len(one.events) > 100
    _same(one.events, two.events)
    assert np.array_equal(one.final, two.final)


@pytest.mark.parametrize("noise", SPECS, ids=IDS)
def test_trajectory_depends_on_its_index_only(paper, noise):
    """Trajectory r is the same whether n = 4 or n = 8, and trajectories 4..7 of n = 8 are the
    runs of n = 4 with seed_offset = 4 (how work is split over workers)."""
    eight = _run(paper, noise, n=8, seed=3)
    four = _run(paper, noise, n=4, seed=3)
    rest = _run(paper, noise, n=4, seed=3, seed_offset=4)
    ev8 = eight.events
    _same(ev8[ev8["trajectory"] < 4], four.events)
    shifted = rest.events.assign(trajectory=rest.events["trajectory"] + 4)
    _same(ev8[ev8["trajectory"] >= 4], shifted)


@pytest.mark.parametrize("noise", SPECS, ids=IDS)
def test_seeds_and_trajectories_differ(paper, noise):
    """Different seeds give different events; so do different trajectories of one seed."""
    a = _run(paper, noise, n=2, seed=1, t_end=3000.0)
    b = _run(paper, noise, n=2, seed=2, t_end=3000.0)
    ta = a.trajectory_events(0)["t"].to_numpy()
    tb = b.trajectory_events(0)["t"].to_numpy()
    k = min(len(ta), len(tb))
    assert k > 10 and not np.array_equal(ta[:k], tb[:k])
    t1 = a.trajectory_events(1)["t"].to_numpy()
    k = min(len(ta), len(t1))
    assert not np.array_equal(ta[:k], t1[:k])


def test_same_seed_same_result_across_calls(paper):
    """Two calls with the same arguments give identical results (no hidden global state)."""
    noise = NoiseSpec(0.1, clock="arclength")
    _same(_run(paper, noise, n=3, seed=4).events, _run(paper, noise, n=3, seed=4).events)
