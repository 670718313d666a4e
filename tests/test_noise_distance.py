"""The ``distance`` clock: switching points are uniform on [-eps, eps] around each threshold.

Integrated against the running maximum of the signed distance u, the hazard
h(u) = 1 / (eps - u) gives Lambda(u) = log(2 eps / (eps - u)), so the switching offset
U = eps - 2 eps exp(-E), E ~ Exp(1), is exactly uniform on [-eps, eps]. The offsets are
T_i - T_u,i at case i's openings and T_l,i - T_i at its closings, read from the recorded
events; eps differs per case.

Each offset is a fresh draw, so the offsets of one (case, facet) are iid under H0. Every test
uses a fixed seed and is deterministic; the significance level ALPHA = 1e-3 of each
Kolmogorov-Smirnov test is the chance that a correct implementation fails it for a random
seed.
"""
import numpy as np
import pytest
from scipy import stats

import refsync
from refsync import CaseParameters, NoiseSpec, Plant
from refsync.model.presets import PAPER_CASE

ALPHA = 1e-3  # per KS test: false-failure rate for a random seed


def _heterogeneous():
    """Three different cases (bands, loads, valve strengths) on one manifold."""
    c2 = CaseParameters(a=0.0025, b=0.03, c=-0.001, d=-0.045, e=-0.12, T_l=-1.0, T_u=3.0, m=0.6)
    c3 = CaseParameters(a=0.0015, b=0.02, c=0.0005, d=-0.06, e=-0.09, T_l=1.0, T_u=7.0, m=0.8)
    return Plant(cases=(PAPER_CASE, c2, c3), alpha=0.056, beta=0.0038, name="heterogeneous")


def offsets(plant, events):
    """Signed offsets from the thresholds, keyed by (case (1-based), "opening" | "closing")."""
    out = {}
    for i, c in enumerate(plant.cases, start=1):
        mine = events[events["case"] == i]
        T = mine[f"T_{i}"].to_numpy()
        opening = mine["valve"].to_numpy() == 1
        out[(i, "opening")] = T[opening] - c.T_u
        out[(i, "closing")] = c.T_l - T[~opening]
    return out


SETTINGS = {
    # plant, eps, init, t_end, n
    "paper": (lambda: refsync.preset("paper"), (0.05, 0.3), [0.0, 0.0, 15.23], 2e5, 8),
    "physical": (lambda: refsync.preset("physical"), (0.2, 0.1), [0.0, 2.5, 0.07], 2e5, 8),
    "heterogeneous": (_heterogeneous, (0.02, 0.4, 1.5), [0.0, 1.0, 4.0, 0.068], 2e5, 8),
}


@pytest.fixture(params=["auto", "dense"])
def kernel(request, monkeypatch):
    """Run under the default kernel dispatch and, where the simulation offers a choice, under
    the dense kernel (kernels/ensemble.py) too."""
    import refsync.simulation as sim
    if request.param != "auto":
        if not hasattr(sim, "KERNEL"):
            pytest.skip("one kernel only")
        monkeypatch.setattr(sim, "KERNEL", request.param)
    return request.param


@pytest.mark.parametrize("setting", sorted(SETTINGS))
def test_offsets_uniform(setting, kernel):
    """H0: for every case i and both facets, the offsets are iid uniform on [-eps_i, eps_i].

    Test: one-sample KS against U(-eps_i, eps_i) per (case, facet), level ALPHA = 1e-3 each
    (false-failure rate for a random seed 1e-3 per group, at most 0.6 % per setting). Several
    thousand offsets per group. Also the hard bounds |offset| <= eps_i (to rounding).
    """
    make, eps, init, t_end, n = SETTINGS[setting]
    plant = make()
    run = refsync.simulate(plant, t_end, init, noise=NoiseSpec(eps), n=n, seed=31, threads=1)
    groups = offsets(plant, run.events)
    for (i, facet), off in sorted(groups.items()):
        e = eps[i - 1]
        assert len(off) > 2000
        assert np.all(np.abs(off) <= e * (1 + 1e-12) + 1e-12), (i, facet)
        p = stats.kstest(off, "uniform", args=(-e, 2 * e)).pvalue
        assert p > ALPHA, f"case {i} {facet}: KS p = {p:.3g}"


def test_offsets_independent_of_the_previous_offset(paper):
    """H0: successive offsets of one case are independent (each switching draws afresh).

    Test: Spearman rank correlation of consecutive opening offsets of case 1 (pooled over
    trajectories, pairs within one trajectory), two-sided, level ALPHA = 1e-3 (false-failure
    rate 1e-3 for a random seed).
    """
    run = refsync.simulate(paper, 2e5, [0.0, 0.0, 15.23], noise=NoiseSpec(0.1), n=8, seed=5,
                           threads=1)
    x, y = [], []
    for _, ev in run.events.groupby("trajectory"):
        off = offsets(paper, ev)[(1, "opening")]
        x.append(off[:-1])
        y.append(off[1:])
    rho = stats.spearmanr(np.concatenate(x), np.concatenate(y))
    assert rho.pvalue > ALPHA


def test_uniform_law_does_not_depend_on_time_scale(paper):
    """The distance clock is invariant to the trajectory's speed: a plant whose rates are all
    ten times smaller (the same paths, run ten times slower) switches at the same points.

    With the same seed the offsets are the same draws, so they agree to rounding and the
    switching times scale by ten (deterministic; no false failures). Under the ``time`` clock
    this fails by construction (test_time_clock_depends_on_time_scale).
    """
    slow = _scaled(paper, 0.1)
    run = refsync.simulate(paper, 2e4, [0.0, 2.5, 0.068], noise=NoiseSpec(0.2), n=2, seed=1,
                           threads=1)
    slow_run = refsync.simulate(slow, 2e5, [0.0, 2.5, 0.068], noise=NoiseSpec(0.2), n=2, seed=1,
                                threads=1)
    ev, ev_slow = run.events, slow_run.events
    k = min(len(ev), len(ev_slow)) - 4
    assert k > 250
    assert np.array_equal(ev["case"][:k], ev_slow["case"][:k])
    for col in ("T_1", "T_2"):
        assert np.allclose(ev[col][:k], ev_slow[col][:k], rtol=0, atol=1e-8)
    assert np.allclose(ev["t"][:k] * 10.0, ev_slow["t"][:k], rtol=1e-9)


def test_time_clock_depends_on_time_scale(paper):
    """Contrast: under the ``time`` clock the opening offsets depend on the trajectory's speed.
    The same plant run ten times slower covers the path ten times slower while the hazard per
    second is unchanged, so it switches earlier on the path (closer to -eps).
    (A slower plant, not a faster one: a ten times faster plant drives the closing offsets
    towards the forced point +eps, where the ``time`` clock's root finding gets slow.)"""
    slow = _scaled(paper, 0.1)
    run = refsync.simulate(paper, 3e4, [0.0, 2.5, 0.068], noise=NoiseSpec(0.2, clock="time"),
                           n=2, seed=1, threads=1)
    slow_run = refsync.simulate(slow, 3e5, [0.0, 2.5, 0.068], noise=NoiseSpec(0.2, clock="time"),
                                n=2, seed=2, threads=1)
    a = offsets(paper, run.events)[(1, "opening")]
    b = offsets(slow, slow_run.events)[(1, "opening")]
    assert b.mean() < a.mean() - 0.003
    assert stats.ks_2samp(a, b).pvalue < 1e-6


def _scaled(plant, s):
    """The plant with every rate multiplied by s (time runs s times faster)."""
    import dataclasses
    cases = tuple(dataclasses.replace(c, a=c.a * s, b=c.b * s, c=c.c * s, d=c.d * s, e=c.e * s,
                                      m=c.m * s) for c in plant.cases)
    return dataclasses.replace(plant, cases=cases, alpha=plant.alpha * s, beta=plant.beta * s,
                               name=f"{plant.name} x{s:g}")


def test_start_inside_the_neighbourhood(paper):
    """A case that starts inside its neighbourhood at offset u0 = -0.05 (T_1 = 4.95 degrees C,
    eps = 0.1) has survived to u0: Algorithm 7.4.III integrates h from u0, so its first
    switching offset is uniform on [u0, eps], with no atom at t0 (the ``time`` and ``arclength``
    clocks do integrate from u0).

    H0: the first opening offsets of case 1 over 2,000 trajectories are uniform on [-0.05, 0.1].
    Test: one-sample KS, ALPHA = 1e-3 (false-failure rate 1e-3 for a random seed).
    """
    run = refsync.simulate(paper, 30.0, [4.95, 0.0, 0.068], noise=NoiseSpec(0.1), n=2000,
                           seed=17, threads=1, record_states=True)
    ev = run.events
    first = ev[(ev["case"] == 1)].groupby("trajectory").head(1)
    assert len(first) == 2000
    u = first["T_1"].to_numpy() - 5.0
    assert np.mean(first["t"].to_numpy() == 0.0) < 0.01, "an atom of switchings at t0"
    assert stats.kstest(u, "uniform", args=(-0.05, 0.15)).pvalue > ALPHA
