"""``find_orbit`` against direct long simulations.

* Period: a long deterministic run from the orbit's cut-out state returns to it; the spacing
  of its cut-outs is the period and the pressure at each cut-out is the orbit's.
* Multiplier: from a small offset between the cases the lag between their openings, and the
  temperature difference at case 1's openings, shrink by the multiplier per period (checked
  on the kernel and, for the physical preset, on the independent solve_ivp reference).
"""
import dataclasses

import numpy as np
import pytest

import refsync
from refsync.analysis.orbit import opening_lags
from refsync.reference import simulate_ivp

PLANTS = {
    "paper": lambda: refsync.preset("paper"),
    "physical": lambda: refsync.preset("physical"),
    "paper-5": lambda: refsync.preset("paper", n_cases=5),
    "physical-5": lambda: refsync.preset("physical", n_cases=5),
}
# Offsets (degC) small enough for the linear regime, large enough to follow for the periods
# used; paper's multiplier 0.10 shrinks the offset tenfold per period.
OFFSET = {"paper": 1e-3, "physical": 1e-4, "paper-5": 1e-3, "physical-5": 1e-4}
PERIODS = {"paper": (2, 6), "physical": (4, 12), "paper-5": (2, 6), "physical-5": (4, 12)}


@pytest.fixture(scope="module")
def orbits():
    return {k: refsync.find_orbit(f()) for k, f in PLANTS.items()}


def test_paper_orbit_figures(orbits):
    """The figures docs/model.md reports (period 269.46 s, P 15.2331 bar at the cut-out)."""
    o = orbits["paper"]
    assert o.period_s == pytest.approx(269.4608, abs=1e-3)
    assert o.cut_out_state[:2] == [0.0, 0.0]
    assert o.cut_out_state[2] == pytest.approx(15.2331, abs=1e-4)
    assert o.jumps_per_period == 4 and o.transitions_per_period == 2
    assert o.multiplier == pytest.approx(0.10367, abs=1e-4) and o.stable


@pytest.mark.parametrize("key", list(PLANTS))
def test_period_is_the_spacing_of_cut_outs(key, orbits):
    plant, o = PLANTS[key](), orbits[key]
    N = plant.n_cases
    run = refsync.simulate(plant, 40.5 * o.period_s, [o.cut_out_state])
    ev = run.events
    assert o.jumps_per_period == 2 * N
    cut_outs = ev[(ev["valve"] == 0) & (ev["case"] == N)]  # the last case of each instant
    assert len(cut_outs) == 40
    assert np.allclose(np.diff(cut_outs["t"]), o.period_s, rtol=1e-10, atol=0)
    assert np.allclose(cut_outs["t"].iloc[-1], 40 * o.period_s, rtol=1e-10)
    assert np.allclose(cut_outs["P"], o.cut_out_state[-1], rtol=1e-10)
    # 2N jumps per period, at 2 instants
    assert len(ev) == 40 * 2 * N
    assert ev["t"].round(6).nunique() == 40 * 2


@pytest.mark.parametrize("key", list(PLANTS))
def test_offset_shrinks_by_the_multiplier(key, orbits):
    plant, o = PLANTS[key](), orbits[key]
    N = plant.n_cases
    first, last = PERIODS[key]
    state = list(o.cut_out_state)
    state[1] += OFFSET[key]  # case 2 a little warmer than the others
    ev = refsync.simulate(plant, (last + 2) * o.period_s, [state]).events
    lags = opening_lags(ev, N, case=2)[first:last + 1]
    assert (lags < 0).all()  # case 2 opens first ...
    ratios = lags[1:] / lags[:-1]
    assert np.allclose(ratios, o.multiplier, rtol=2e-4), ratios
    opens = ev[(ev["case"] == 1) & (ev["valve"] == 1)]
    dT = (opens["T_2"] - opens["T_1"]).to_numpy()[first:last + 1]
    assert np.allclose(dT[1:] / dT[:-1], o.multiplier, rtol=2e-4)
    # ... and the lag after k periods is the first lag times multiplier^k
    k = np.arange(len(lags))
    assert np.allclose(lags, lags[0] * o.multiplier ** k, rtol=1e-3)


def test_multiplier_on_the_solve_ivp_reference(orbits):
    """The physical preset's multiplier 0.622 measured with solve_ivp instead of the kernel."""
    plant, o = refsync.preset("physical"), orbits["physical"]
    state = list(o.cut_out_state)
    state[1] += 1e-4
    ev = simulate_ivp(plant, 14 * o.period_s, state)
    lags = opening_lags(ev, 2, case=2)[4:13]
    assert len(lags) == 9
    assert np.allclose(lags[1:] / lags[:-1], o.multiplier, rtol=2e-4)


def test_heterogeneous_orbit_repeats(paper):
    """Five cases with slightly different bands lock into a (T, 10)-periodic orbit (section
    method); continued with solve_ivp from a state on it, it repeats with the period."""
    base = refsync.preset("paper", n_cases=5)
    bands = [(0, 5), (0, 5.05), (0, 4.95), (0.05, 5), (-0.05, 5)]
    plant = base.replace(cases=tuple(dataclasses.replace(c, T_l=lo, T_u=hi)
                                     for c, (lo, hi) in zip(base.cases, bands)))
    o = refsync.find_orbit(plant)
    assert o.method == "section" and o.stable and o.jumps_per_period == 10
    # a state on the orbit after a long run, with the valves as they are there
    run = refsync.simulate(plant, 2000 * o.period_s, [[lo for lo, _ in bands] + [0.07]])
    ivp = simulate_ivp(plant, 3.2 * o.period_s, run.final[0].tolist(),
                       valves=run.final_valves[0].tolist())
    t1 = ivp[(ivp["case"] == 1) & (ivp["valve"] == 1)]["t"].to_numpy()
    assert np.allclose(np.diff(t1), o.period_s, rtol=1e-8)
