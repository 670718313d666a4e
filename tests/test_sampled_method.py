"""The paper's sampled implementation (``NoiseSpec(method="sampled", dt=DT)``) converges to the
exact method as DT -> 0, and drifts visibly at large DT.

The sampled method draws the same random numbers as the exact one, one per activated facet
in the same order (the exact ``distance`` clock turns the draw V into U = eps (2 V - 1), the
sampled one into E = -log(1 - V), and eps - 2 eps exp(-E) = U). So with the same seed the
k-th switching of a trajectory uses the same noise under both methods, as long as the order
of the switchings is the same, and the two can be compared event by event: a deterministic
check of first-order convergence. The distributional checks use independent seeds.
"""
import numpy as np
import pytest
from scipy import stats

import refsync
from refsync import CLOCKS, NoiseSpec

ALPHA = 1e-3
START = [0.0, 2.5, 0.068]
# degrees C / s: bound on |dT/dt| of the paper preset in the band (the open valve cools at
# 0.0506 P + 0.08 degrees C / s, and P stays below the 15.3 bar of the synchronized peak)
MAX_RATE = 1.0


def _offsets(events, T_u=5.0, T_l=0.0):
    """Offsets of the switching case from its threshold, by facet."""
    case = events["case"].to_numpy()
    Ti = np.where(case == 1, events["T_1"].to_numpy(), events["T_2"].to_numpy())
    opening = events["valve"].to_numpy() == 1
    return {"opening": Ti[opening] - T_u, "closing": T_l - Ti[~opening]}


def _paired(exact, sampled, j_max):
    """|offset_sampled - offset_exact| for the events (trajectory, j <= j_max) that switch the
    same case under both methods, and the share of events so matched."""
    e = exact.events[exact.events["j"] <= j_max]
    s = sampled.events[sampled.events["j"] <= j_max]
    both = e.merge(s, on=["trajectory", "j"], how="inner", suffixes=("_e", "_s"))
    both = both[both["case_e"] == both["case_s"]]
    Te = np.where(both["case_e"] == 1, both["T_1_e"], both["T_2_e"])
    Ts = np.where(both["case_s"] == 1, both["T_1_s"], both["T_2_s"])
    return np.abs(Ts - Te), len(both) / len(e)


@pytest.mark.parametrize("clock", CLOCKS)
def test_first_order_convergence_event_by_event(paper, clock, monkeypatch):
    """Same seed, the first four switchings of 300 trajectories: the sampled switching point
    lies within a couple of steps' travel of the exact one (|dT/dt| <= MAX_RATE), and the
    median error shrinks about tenfold from DT = 0.1 s to DT = 0.01 s (first order). The exact
    run takes the dense kernel, which draws as the sampled method does (one draw per
    switching; kernels/small_clock.py thins the hazard, with other draws)."""
    kw = dict(n=300, seed=8, threads=1)
    import refsync.simulation as S
    monkeypatch.setattr(S, "KERNEL", "dense")
    exact = refsync.simulate(paper, 400.0, START, noise=NoiseSpec(0.1, clock=clock), **kw)
    monkeypatch.setattr(S, "KERNEL", "auto")
    medians = []
    for dt in (0.1, 0.01):
        sampled = refsync.simulate(paper, 400.0, START,
                                   noise=NoiseSpec(0.1, clock=clock, method="sampled", dt=dt),
                                   **kw)
        d, matched = _paired(exact, sampled, j_max=4)
        assert matched > 0.95
        assert d.max() <= 2 * MAX_RATE * dt, (dt, d.max())
        medians.append(np.median(d))
    assert 5.0 < medians[0] / medians[1] < 20.0, medians


def test_distance_offsets_match_exact_at_small_dt(paper):
    """H0: at DT = 0.01 s the ``distance`` clock's offsets at openings and at closings have the
    same distribution as under the exact method (independent seeds; the offsets are iid draws
    under both). Strictly the sampled method is biased by O(DT), here about 0.002 degrees C at
    the closings, far below what a KS test resolves with ~1,700 offsets (critical distance
    ~0.07 of probability mass at ALPHA).

    Test: two-sample KS per facet, level ALPHA = 1e-3 each: the false-failure rate for a random
    seed is about 1e-3 per facet (slightly more, by the O(DT) bias).
    """
    exact = refsync.simulate(paper, 1.2e5, START, noise=NoiseSpec(0.1), n=2, seed=1, threads=1)
    sampled = refsync.simulate(paper, 1.2e5, START,
                               noise=NoiseSpec(0.1, method="sampled", dt=0.01), n=2, seed=2,
                               threads=1)
    oe, os_ = _offsets(exact.events), _offsets(sampled.events)
    for facet in ("opening", "closing"):
        assert len(os_[facet]) > 1500
        p = stats.ks_2samp(oe[facet], os_[facet]).pvalue
        assert p > ALPHA, f"{facet}: KS p = {p:.3g}"


@pytest.mark.parametrize("clock", ["time", "arclength"])
def test_integrated_hazard_law_at_small_dt(paper, clock):
    """Under ``time`` and ``arclength`` the offsets are not identically distributed (their law
    depends on the pressure, i.e. on whether the cases are synchronized at the time), so pooled
    offsets of two runs are not comparable by a two-sample test. Instead, as for the exact
    method (tests/test_noise_clocks.py), the hazard integrated along the exact flow up to each
    recorded switching of the sampled run is compared with Exp(1).

    H0 (true as DT -> 0; at DT = 0.01 s the O(DT) bias of the mean, a few per cent, is below
    what ~450 values resolve): Lambda ~ Exp(1) iid, per (case, facet). Test: one-sample KS,
    level ALPHA = 1e-3 per group (false-failure rate ~1e-3 per group for a random seed). At
    DT = 0.1 s the same test rejects the closings (p < 1e-3), at DT = 1 s everything.
    """
    from test_noise_clocks import integrated_hazards
    run = refsync.simulate(paper, 6e4, START,
                           noise=NoiseSpec(0.1, clock=clock, method="sampled", dt=0.01), n=2,
                           seed=3, threads=1)
    lams = integrated_hazards(paper, run, 0.1, clock)
    assert len(lams) == 4
    for (case, valve), lam in sorted(lams.items()):
        assert len(lam) > 400
        p = stats.kstest(lam, "expon").pvalue
        assert p > ALPHA, f"case {case}, {'opening' if valve else 'closing'}: KS p = {p:.3g}"
    coarse = refsync.simulate(paper, 6e4, START,
                              noise=NoiseSpec(0.1, clock=clock, method="sampled", dt=1.0), n=2,
                              seed=3, threads=1)
    lams = integrated_hazards(paper, coarse, 0.1, clock)
    for case in (1, 2):
        assert stats.kstest(lams[(case, 0)], "expon").pvalue < 1e-10


@pytest.mark.parametrize("clock", CLOCKS)
def test_clear_drift_at_large_dt(paper, clock):
    """At DT = 1 s a sample step of the open valve covers ~0.8 degrees C, four times the
    eps-band: the closing offsets leave [-eps, eps] and the two-sample KS rejects
    overwhelmingly (p < 1e-10)."""
    exact = refsync.simulate(paper, 3e4, START, noise=NoiseSpec(0.1, clock=clock), n=2,
                             seed=1, threads=1)
    sampled = refsync.simulate(paper, 3e4, START,
                               noise=NoiseSpec(0.1, clock=clock, method="sampled", dt=1.0),
                               n=2, seed=2, threads=1)
    closing = _offsets(sampled.events)["closing"]
    assert closing.max() > 0.1 + 0.1
    assert np.mean(closing > 0.1) > 0.2
    assert stats.ks_2samp(_offsets(exact.events)["closing"], closing).pvalue < 1e-10


_FAR_GRID = """
import sys, refsync
from refsync import NoiseSpec
p = refsync.preset("paper")
noise = NoiseSpec(0.1, method="sampled", dt=0.01)
refsync.simulate(p, 1.0, [0.0, 2.5, 0.068], noise=noise, threads=1)   # compile / load the cache
print("ready", flush=True)
run = refsync.simulate(p, 1e6 + 100.0, [0.0, 2.5, 0.068], t0=1e6, noise=noise, threads=1)
print("done", len(run.events), flush=True)
"""


def test_sampled_grid_far_from_zero_does_not_hang():
    """Regression: the sampled method steps on the grid t0 + n DT. Far from t0 (here 1e6 s, the
    start of the paper's window [1e6, 1.1e6] s; equally t > ~1.3e5 s from t0 = 0 at
    DT = 0.01 s, i.e. any Fig. 4 length run) the rounding of t_now made
    ``floor((t_now - t0) / dt + 1e-9)`` return the current grid index, a step of 0, and the
    kernel looped forever (kernels/ensemble.py, run_one_sampled). Run in a child process so
    that a hang fails the test after 20 s instead of hanging the suite."""
    import select
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, "-c", _FAR_GRID], stdout=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 600)
        assert ready and proc.stdout.readline().startswith("ready"), "child did not start"
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            pytest.fail("the sampled method hangs 1e6 s from t0 (DT = 0.01 s)")
        assert proc.returncode == 0
        assert proc.stdout.readline().startswith("done")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
