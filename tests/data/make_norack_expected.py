"""Generate tests/data/norack_expected.npz with the code BEFORE the packed-array kernels.

Run once from a checkout of main at commit 80f2c95 (before issue 10's kernel changes):

    PYTHONPATH=/path/to/main/src python tests/data/make_norack_expected.py

It stores, for each scenario of SCENARIOS in tests/test_norack_bitwise.py, the event table
(t, j, case, valve, T_1..T_N, P) and the final states. The test re-runs the scenarios with the
current code and asserts bit-identical arrays.
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/
from norack_scenarios import SCENARIOS, run_scenario  # noqa: E402

out = {}
for name in SCENARIOS:
    ev, final = run_scenario(name)
    for col, arr in ev.items():
        out[f"{name}/{col}"] = arr
    out[f"{name}/final"] = final
    print(name, len(ev["t"]), "events")
np.savez_compressed(Path(__file__).parent / "norack_expected.npz", **out)
