"""Plants without a compressor rack give the events of the code before issue 10.

The expectations in tests/data/norack_expected.npz were computed once with the code of main
at commit 80f2c95 (before the packed-array kernels and the rack) by
``PYTHONPATH=<main>/src python tests/data/make_norack_expected.py``; the scenarios (both
kernels, every clock, the sampled method, noise, N = 2 and 10) are in norack_scenarios.py.

Bit for bit for every scenario but the ``time`` and ``arclength`` clocks with noise: since
issue 12 their integrated hazard is a closed form or a Chebyshev product integration
(kernels/hazard.py) instead of adaptive Gauss-Kronrod, which agrees with the old quadrature to
about 1e-13 relative but rounds differently, so those runs are compared within a tolerance:
the same events (jump counter, case, new valve: exactly) at times and states within 1e-9
relative (the two methods' integrated hazards differ by ~1e-13, which moves a switching time
by about that relative amount; 1e-9 leaves room for the growth of such differences over a
few hundred events while still catching any wrong switching, which would move it by far more
or change the event sequence).
"""
from pathlib import Path

import numpy as np
import pytest

from norack_scenarios import LONG_SCENARIOS, SCENARIOS, run_scenario

_HERE = Path(__file__).parent / "data"
# norack_expected.npz: main at 80f2c95 (make_norack_expected.py); clock_expected.npz: the
# longer time/arclength runs with main at e3f2e00, before issue 12 (make_clock_expected.py).
DATA = {**dict(np.load(_HERE / "norack_expected.npz")),
        **dict(np.load(_HERE / "clock_expected.npz"))}
# Scenarios whose integrated hazard is computed by the issue-12 method (see the docstring).
TOLERANCE_SCENARIOS = {name for name, sc in SCENARIOS.items()
                       if sc[3] in ("time", "arclength") and sc[4] == "exact" and sc[2] > 0}
INT_COLUMNS = ("j", "case", "valve", "trajectory")
RTOL = 1e-9


def _load(name):
    ev, final = run_scenario(name)
    assert "stages" not in ev  # no rack, no stages column
    cols = sorted(k.split("/", 1)[1] for k in DATA if k.startswith(name + "/")
                  and not k.endswith("/final"))
    assert sorted(ev) == cols
    assert len(ev["t"]) > 10
    return ev, final, cols


@pytest.mark.parametrize("name", sorted(set(SCENARIOS) - TOLERANCE_SCENARIOS))
def test_events_bit_identical_to_before(name):
    ev, final, cols = _load(name)
    for c in cols:
        np.testing.assert_array_equal(ev[c], DATA[f"{name}/{c}"], err_msg=f"{name}: {c}")
    np.testing.assert_array_equal(final, DATA[f"{name}/final"])


def test_tolerance_scenarios_are_the_noisy_time_and_arclength_runs():
    assert TOLERANCE_SCENARIOS == {"paper_time_dense", "paper_arc_dense", *LONG_SCENARIOS}


@pytest.mark.parametrize("name", sorted(TOLERANCE_SCENARIOS))
def test_events_match_before_within_tolerance(name):
    ev, final, cols = _load(name)
    if name in LONG_SCENARIOS:
        assert len(ev["t"]) >= 300  # a run of a few hundred events
    for c in cols:
        old = DATA[f"{name}/{c}"]
        assert ev[c].shape == old.shape, f"{name}: {c}: {ev[c].shape} events, {old.shape} before"
        if c in INT_COLUMNS or ev[c].dtype.kind in "iub":
            np.testing.assert_array_equal(ev[c], old, err_msg=f"{name}: {c}")
        else:
            np.testing.assert_allclose(ev[c], old, rtol=RTOL, atol=RTOL, err_msg=f"{name}: {c}")
    # The state at the end of the horizon: valves exactly, temperatures and P within RTOL.
    old_final = DATA[f"{name}/final"]
    np.testing.assert_allclose(final, old_final, rtol=RTOL, atol=RTOL)
