"""The event-driven kernel (``refsync.simulate``, no noise) against two independent
simulators of the same hybrid system: scipy ``solve_ivp`` with terminal events at
rtol = atol = 1e-12 (``refsync.reference.simulate_ivp``) and the generic expm + brentq core
(``refsync.hybrid.simulate`` on ``refrigeration_system``).

Switchings are compared case by case (the k-th switching of case i in one run against the
k-th in the other), so that two cases switching within rounding of each other may come in
either order without failing the comparison; times and states must agree to 1e-6 relative
(measured against solve_ivp: at most 1e-10 s and 3e-11 degC; 1e-8 s and 6e-9 degC where
two cases switch within nanoseconds of each other and the simulators' tie tolerances merge
them at different lags)."""
import dataclasses

import numpy as np
import pytest

import refsync
from refsync import hybrid
from refsync.model.refrigeration import events_frame, refrigeration_system
from refsync.reference import simulate_ivp

RTOL = 1e-6
BANDS = [(0.0, 5.0), (0.5, 4.5), (-0.5, 5.5), (1.0, 6.0), (0.0, 4.0)]


def five_cases(name):
    """Five cases of a preset with different hysteresis bands (manifold sized for N = 5)."""
    base = refsync.preset(name, n_cases=5)
    cases = [dataclasses.replace(c, T_l=lo, T_u=hi) for c, (lo, hi) in zip(base.cases, BANDS)]
    return base.replace(cases=tuple(cases), name=f"{name}-5-bands")


def cut_out(plant):
    return refsync.find_orbit(plant).cut_out_state


def assert_same_switchings(a, b, N, rtol=RTOL):
    """The same switchings per case: valve, time and state to rtol relative (scale >= 1)."""
    cols = ["t"] + [f"T_{i}" for i in range(1, N + 1)] + ["P"]
    for case in range(1, N + 1):
        x, y = a[a["case"] == case], b[b["case"] == case]
        assert len(x) == len(y), f"case {case}: {len(x)} vs {len(y)} switchings"
        assert (x["valve"].to_numpy() == y["valve"].to_numpy()).all()
        X, Y = x[cols].to_numpy(), y[cols].to_numpy()
        err = np.abs(X - Y) / np.maximum(1.0, np.abs(Y))
        assert err.max(initial=0.0) <= rtol, f"case {case}: max relative error {err.max():.2e}"


# (plant, init, t_end): synchronized starts (on the orbit's cut-out, where cases switch at one
# instant) and desynchronized ones, N = 2 and N = 5 with different bands.
CASES = {
    "paper-sync": ("paper", "orbit", 5000.0),
    "paper-desync": ("paper", [0.0, 2.5, 0.068], 5000.0),
    "paper-near-tie": ("paper", [1.0, 1.0001, 1.0], 5000.0),
    "physical-sync": ("physical", "orbit", 5000.0),
    "physical-desync": ("physical", [0.0, 4.9, 0.5], 5000.0),
    "paper5-sync": ("paper5", "orbit", 2000.0),
    "paper5-bands-sync": ("paper5-bands", [lo for lo, _ in BANDS] + [5.0], 2000.0),
    "paper5-bands-desync": ("paper5-bands", [0.0, 1.0, 2.0, 3.0, 3.5, 1.0], 2000.0),
    "physical5-bands-desync": ("physical5-bands", [0.0, 0.5, -0.5, 1.0, 0.0, 0.1], 2000.0),
}


def make(key):
    name, init, t_end = CASES[key]
    plant = {"paper": lambda: refsync.preset("paper"),
             "physical": lambda: refsync.preset("physical"),
             "paper5": lambda: refsync.preset("paper", n_cases=5),
             "paper5-bands": lambda: five_cases("paper"),
             "physical5-bands": lambda: five_cases("physical")}[name]()
    if init == "orbit":
        init = cut_out(plant)
    return plant, init, t_end


@pytest.mark.parametrize("key", list(CASES))
def test_kernel_against_solve_ivp(key):
    plant, init, t_end = make(key)
    kernel = refsync.simulate(plant, t_end, [init]).events
    ivp = simulate_ivp(plant, t_end, init)
    assert len(kernel) >= 50
    assert_same_switchings(kernel, ivp, plant.n_cases)
    if key.endswith("-sync") and "bands" not in key:
        # on the synchronized orbit all N cases switch at one instant, in case order
        first = kernel.iloc[: plant.n_cases]
        assert (first["t"] == first["t"].iloc[0]).all()
        assert list(first["case"]) == list(range(1, plant.n_cases + 1))
        assert list(ivp["case"].iloc[: plant.n_cases]) == list(range(1, plant.n_cases + 1))


@pytest.mark.parametrize("key", ["paper-sync", "paper-desync", "physical-desync", "paper5-sync",
                                 "paper5-bands-desync"])
def test_kernel_against_generic_hybrid_core(key):
    plant, init, t_end = make(key)
    kernel = refsync.simulate(plant, t_end, [init]).events
    generic = events_frame(hybrid.simulate(refrigeration_system(plant), init, t_end))
    assert len(kernel) >= 50
    assert_same_switchings(kernel, generic, plant.n_cases, rtol=1e-9)
    if key.endswith("-sync"):  # simultaneous switchings: same order, one jump per case
        assert (kernel[["j", "case", "valve"]].to_numpy() ==
                generic[["j", "case", "valve"]].to_numpy()).all()
        assert np.allclose(kernel["t"], generic["t"], rtol=1e-12, atol=0)


def test_ivp_events_have_the_kernel_layout(paper):
    kernel = refsync.simulate(paper, 1000.0, [[0.0, 2.5, 0.068]]).events
    ivp = simulate_ivp(paper, 1000.0, [0.0, 2.5, 0.068])
    assert list(ivp.columns) == list(kernel.columns)
    assert dict(ivp.dtypes) == dict(kernel.dtypes)
    assert list(ivp["j"]) == list(range(1, len(ivp) + 1))
    short = simulate_ivp(paper, 1e5, [0.0, 2.5, 0.068], max_events=5)
    assert len(short) == 5 and (short["t"] == ivp["t"].iloc[:5]).all()
    final = refsync.simulate(paper, 1000.0, [[0.0, 2.5, 0.068]]).final[0]
    assert np.allclose(ivp.attrs["final"], final, rtol=1e-8, atol=1e-9)


def test_ivp_rejects_bad_init(paper):
    with pytest.raises(refsync.InputError, match="outside the band"):
        simulate_ivp(paper, 100.0, [0.0, 7.0, 1.0])
    with pytest.raises(refsync.InputError, match="3 values"):
        simulate_ivp(paper, 100.0, [0.0, 1.0])
