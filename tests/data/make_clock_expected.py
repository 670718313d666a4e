"""Generate tests/data/clock_expected.npz: the longer time/arclength scenarios of
tests/norack_scenarios.py (``LONG_SCENARIOS``) run with the code BEFORE issue 12 (adaptive
Gauss-Kronrod quadrature of the integrated hazard), for the tolerance test of
tests/test_norack_bitwise.py. Run once from a checkout of main at commit e3f2e00:

    git worktree add --detach /tmp/old main     # main at e3f2e00
    PYTHONPATH=/tmp/old/src python tests/data/make_clock_expected.py
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/
from norack_scenarios import LONG_SCENARIOS, run_scenario  # noqa: E402

out = {}
for name in LONG_SCENARIOS:
    ev, final = run_scenario(name)
    for col, arr in ev.items():
        out[f"{name}/{col}"] = arr
    out[f"{name}/final"] = final
    print(name, len(ev["t"]), "events")
np.savez_compressed(Path(__file__).parent / "clock_expected.npz", **out)
