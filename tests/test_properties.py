"""Property-based tests (Hypothesis) of the simulation's invariants.

Over random parameter sets, plant sizes, initial states, eps, clocks and seeds:

* each case's temperature stays within [T_l - eps, T_u + eps];
* a valve changes only on its own facet (opens within eps of T_u, closes within eps of T_l);
* hybrid time never decreases and j grows by one per switching;
* the pressure stays within the bounds its modes allow;
* the recorded events replay, through an independent matrix-exponential flow, to the
  recorded samples.

CI runs the ``ci`` profile (a small example budget, derandomized so that every CI run checks
the same examples); ``HYPOTHESIS_PROFILE=thorough pytest tests/test_properties.py`` runs many
more, random, examples by hand.
"""
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.linalg import expm

import refsync
from refsync import CaseParameters, NoiseSpec, Plant

settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=500, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@st.composite
def plants(draw, max_cases=6):
    n = draw(st.integers(1, max_cases))
    cases = []
    for _ in range(n):
        T_l = draw(st.floats(-5.0, 2.0))
        width = draw(st.floats(0.5, 8.0))
        T_u = T_l + width
        a = draw(st.floats(5e-4, 1e-2))
        # closed equilibrium b/a at least 20 % of the band above T_u
        b = a * (T_u + width * draw(st.floats(0.2, 3.0)))
        c = draw(st.floats(-0.8, 5.0)) * a          # keeps k = a + c > 0
        d = -draw(st.floats(0.0, 0.1))
        # the open valve cools at T_u for every pressure: b + e < (a + c) T_u
        e = (a + c) * T_u - b - draw(st.floats(0.001, 0.3))
        m = draw(st.floats(0.05, 2.0))
        cases.append(CaseParameters(a=a, b=b, c=c, d=d, e=e, T_l=T_l, T_u=T_u, m=m))
    alpha = draw(st.floats(0.01, 0.2))
    beta = draw(st.floats(0.0, 0.01))
    return Plant(cases=tuple(cases), alpha=alpha, beta=beta, name="hypothesis")


@st.composite
def scenarios(draw):
    plant = draw(plants())
    N = plant.n_cases
    frac = draw(st.lists(st.floats(0.0, 1.0), min_size=N, max_size=N))
    T0 = [c.T_l + f * (c.T_u - c.T_l) for c, f in zip(plant.cases, frac)]
    P0 = draw(st.floats(0.0, 30.0))
    eps_frac = draw(st.sampled_from([0.0, 1e-6, 0.05, 0.2, 0.45]))
    eps = [eps_frac * (c.T_u - c.T_l) for c in plant.cases]
    # eps must keep T_u + eps below the closed equilibrium b/a
    eps = [min(e, 0.9 * (c.b / c.a - c.T_u)) for e, c in zip(eps, plant.cases)]
    clock = draw(st.sampled_from(["distance", "distance", "time", "arclength"]))
    seed = draw(st.integers(0, 2**32 - 1))
    return plant, T0 + [P0], eps, clock, seed


def _check_invariants(plant, run, eps):
    N = plant.n_cases
    ev = run.events
    Tl = np.array([c.T_l for c in plant.cases])
    Tu = np.array([c.T_u for c in plant.cases])
    eps = np.asarray(eps)
    slack = 1e-9 * (1 + np.abs(Tu) + np.abs(Tl))
    T = ev[[f"T_{i}" for i in range(1, N + 1)]].to_numpy()
    assert np.all(T >= Tl - eps - slack) and np.all(T <= Tu + eps + slack)
    if run.samples is not None:
        Ts = run.samples["T"].values[0]
        assert np.all(Ts >= Tl - eps - slack) and np.all(Ts <= Tu + eps + slack)
    # a valve changes only on its own facet
    case = ev["case"].to_numpy() - 1
    Ti = T[np.arange(len(ev)), case]
    opens = ev["valve"].to_numpy() == 1
    assert np.all(np.abs(Ti[opens] - Tu[case[opens]]) <= eps[case[opens]] + slack[case[opens]])
    assert np.all(np.abs(Ti[~opens] - Tl[case[~opens]]) <= eps[case[~opens]] + slack[case[~opens]])
    # hybrid time
    assert np.all(np.diff(ev["t"].to_numpy()) >= 0)
    assert np.array_equal(ev["j"].to_numpy(), np.arange(1, len(ev) + 1))
    # valves alternate per case
    for q in range(N):
        vq = ev.loc[ev["case"] == q + 1, "valve"].to_numpy()
        start = run.init_valves[0, q]
        expected = (start + 1 + np.arange(len(vq))) % 2
        assert np.array_equal(vq, expected)
    # pressure bounds: between beta/alpha and (beta + sum m)/alpha, or the start
    P_lo = min(run.init[0, N], plant.beta / plant.alpha)
    P_hi = max(run.init[0, N], (plant.beta + sum(c.m for c in plant.cases)) / plant.alpha)
    P = ev["P"].to_numpy()
    assert np.all(P >= P_lo - 1e-9 * (1 + P_hi)) and np.all(P <= P_hi * (1 + 1e-12) + 1e-12)


def _flow_matrix(plant, valves):
    """Augmented matrix [[A, B], [0, 0]] of the mode ``valves`` (independent of the kernel)."""
    N = plant.n_cases
    M = np.zeros((N + 2, N + 2))
    for i, c in enumerate(plant.cases):
        d = valves[i]
        M[i, i] = -c.a - d * c.c
        M[i, N] = d * c.d
        M[i, N + 1] = c.b + d * c.e
    M[N, N] = -plant.alpha
    M[N, N + 1] = plant.beta + sum(c.m * valves[i] for i, c in enumerate(plant.cases))
    return M


def _replay(plant, run, times):
    """States at ``times`` from the events through the matrix exponential of each mode."""
    N = plant.n_cases
    ev = run.events
    t_ev = np.concatenate([[run.provenance["t0"]], ev["t"].to_numpy()])
    x_ev = np.vstack([run.init[0], ev[[f"T_{i}" for i in range(1, N + 1)] + ["P"]].to_numpy()])
    valves = [run.init_valves[0].copy()]
    for q, val in zip(ev["case"].to_numpy() - 1, ev["valve"].to_numpy()):
        nxt = valves[-1].copy()
        nxt[q] = val
        valves.append(nxt)
    out = np.empty((len(times), N + 1))
    for n_, tau in enumerate(times):
        k = np.searchsorted(t_ev, tau, side="right") - 1
        M = _flow_matrix(plant, valves[k])
        y = expm(M * (tau - t_ev[k])) @ np.append(x_ev[k], 1.0)
        out[n_] = y[: N + 1]
    return out


@given(scenarios())
def test_invariants_hold(scenario):
    plant, init, eps, clock, seed = scenario
    t_end = 3000.0 if clock == "distance" else 1500.0
    run = refsync.simulate(plant, t_end, [init], noise=NoiseSpec(epsilon=tuple(eps), clock=clock),
                           seed=seed, sample_dt=7.0)
    _check_invariants(plant, run, eps)
    times = run.samples["time"].values[::5]
    replay = _replay(plant, run, times)
    rec = np.column_stack([run.samples["T"].values[0][::5], run.samples["P"].values[0][::5]])
    assert np.allclose(replay, rec, rtol=1e-7, atol=1e-7)


@given(scenarios())
def test_sampled_method_invariants(scenario):
    plant, init, eps, clock, seed = scenario
    run = refsync.simulate(plant, 1500.0, [init],
                           noise=NoiseSpec(epsilon=tuple(eps), clock=clock, method="sampled", dt=0.5),
                           seed=seed)
    ev = run.events
    # the sampled method may overshoot a facet by one step; j and t still behave
    assert np.all(np.diff(ev["t"].to_numpy()) >= 0)
    assert np.array_equal(ev["j"].to_numpy(), np.arange(1, len(ev) + 1))
    assert np.allclose(np.round(ev["t"].to_numpy() / 0.5), ev["t"].to_numpy() / 0.5)


@pytest.mark.parametrize("eps", [1e-9, 2.5 - 1e-9])
def test_eps_at_the_edges(paper, eps):
    """eps tiny and eps just under half the band: invariants hold, no hang."""
    run = refsync.simulate(paper, 2e4, [[0, 2.5, 0.068]], noise=NoiseSpec(epsilon=eps), seed=3)
    assert run.n_events > 10
    _check_invariants(paper, run, [eps, eps])


def test_start_on_facet_and_corner(paper):
    """A closed case starting on its upper facet opens at t0; two at once open together."""
    run = refsync.simulate(paper, 100.0, [[5.0, 5.0, 0.068]])
    ev = run.events
    assert list(ev["t"][:2]) == [0.0, 0.0] and list(ev["case"][:2]) == [1, 2]
    assert list(ev["j"][:2]) == [1, 2]
    run = refsync.simulate(paper, 100.0, [[0.0, 0.0, 15.0]], valves=[1, 1])
    assert list(run.events["valve"][:2]) == [0, 0] and run.events["t"][0] == 0.0


def test_very_different_bands_and_stiff_rates():
    """Bands of widths 0.05 and 20 degrees C in one plant; rates over six orders of magnitude."""
    fast = CaseParameters(a=1.0, b=30.0, c=5.0, d=-0.05, e=-35.0, T_l=0.0, T_u=0.05, m=0.5)
    slow = CaseParameters(a=1e-6, b=1e-4, c=1e-5, d=-1e-6, e=-5e-4, T_l=-10.0, T_u=10.0, m=0.5)
    plant = Plant(cases=(fast, slow), alpha=0.05, beta=0.001, name="stiff")
    run = refsync.simulate(plant, 2e4, [[0.0, 0.0, 1.0]], noise=NoiseSpec(epsilon=(0.01, 1.0)),
                           seed=5, sample_dt=50.0)
    assert run.n_events > 100
    _check_invariants(plant, run, [0.01, 1.0])


def test_horizon_1e9_seconds(paper):
    """A 1e9 s horizon (about 1.5e7 switchings) finishes; times stay accurate at large t."""
    run = refsync.simulate(paper, 1e9, [[0.0, 0.0, 15.23]], record_events=False, threads=1)
    orbit = refsync.find_orbit(paper)
    expected = 4 * 1e9 / orbit.period_s
    assert abs(run.n_events - expected) <= 4
