"""Plants without a compressor rack give bit-identical events to the code before issue 10.

The expectations in tests/data/norack_expected.npz were computed once with the code of main
at commit 80f2c95 (before the packed-array kernels and the rack) by
``PYTHONPATH=<main>/src python tests/data/make_norack_expected.py``; the scenarios (both
kernels, every clock, the sampled method, noise, N = 2 and 10) are in norack_scenarios.py.
"""
from pathlib import Path

import numpy as np
import pytest

from norack_scenarios import SCENARIOS, run_scenario

DATA = np.load(Path(__file__).parent / "data" / "norack_expected.npz")


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_events_bit_identical_to_before(name):
    ev, final = run_scenario(name)
    assert "stages" not in ev  # no rack, no stages column
    cols = sorted(k.split("/", 1)[1] for k in DATA.files if k.startswith(name + "/")
                  and not k.endswith("/final"))
    assert sorted(ev) == cols
    assert len(ev["t"]) > 10
    for c in cols:
        np.testing.assert_array_equal(ev[c], DATA[f"{name}/{c}"], err_msg=f"{name}: {c}")
    np.testing.assert_array_equal(final, DATA[f"{name}/final"])
