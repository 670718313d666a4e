"""The measured answers of docs/compressor.md: costs against eps for the store and for two
cases on a rack, next to the same cases at fixed capacity; deterministic runs from a spread
start (does the rack pull the cases together?); the controller's settings.

Run from the repository root:  PYTHONPATH=src python scripts/compressor_measurements.py
It prints Markdown tables and writes docs/compressor_measurements.json.
"""
import json
import sys
import time
from pathlib import Path

import numpy as np

import refsync
from refsync.analysis.costs import estimate_costs
from refsync.analysis.orbit import find_orbit
from refsync.model.compressor import Compressor
from refsync.noise.thickening import NoiseSpec
from refsync.results.io import json_ready

EPS = (0.0, 0.05, 0.1, 0.2, 0.3)
N_TRAJ, T_END, BURN_IN, SEED = 10, 1e5, 1e4, 1
KEYS = ("starts_per_day", "stage_changes_per_day", "mean_stages", "pressure_mean_bar",
        "pressure_p99_bar", "pressure_max_bar", "chi", "share_all_open", "share_above_t_u",
        "valve_cycles_per_hour")


def plants():
    store = refsync.preset("store")
    rack2 = refsync.preset("physical").with_compressor(
        Compressor.from_stage_flow(4, 0.07, p_on=1.0, p_off=0.6, min_step_s=30.0))
    rack2 = rack2.replace(name="physical+rack")
    return {
        "store": store,
        "store fixed capacity": refsync.preset("physical", 8).replace(name="physical N=8"),
        "2 cases + rack": rack2,
        "2 cases fixed capacity": refsync.preset("physical"),
        "store, min_step 120 s": store.with_compressor(store.compressor.replace(min_step_s=120.0)),
        "store, band 0.3-1.4 bar": store.with_compressor(store.compressor.replace(p_off=0.3, p_on=1.4)),
    }


def fmt(x, ci_lo=None, ci_hi=None, digits=3):
    if x is None or x != x:
        return "-"
    s = f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:.0f}"
    if ci_lo is not None and ci_lo == ci_lo and ci_hi != ci_lo:
        s += f" [{ci_lo:.{digits}g}, {ci_hi:.{digits}g}]"
    return s


def main():
    out = {"settings": {"eps": EPS, "n": N_TRAJ, "t_end": T_END, "burn_in": BURN_IN,
                        "seed": SEED}, "costs": {}, "orbits": {}, "spread": {}}
    started = time.perf_counter()
    for name, plant in plants().items():
        eps_grid = EPS if "," not in name else (0.0, 0.1, 0.3)
        rows = []
        for e in eps_grid:
            r = estimate_costs(plant, NoiseSpec(epsilon=e), n=N_TRAJ, t_end=T_END, seed=SEED,
                               burn_in=BURN_IN)
            rows.append(r.to_dict())
        out["costs"][name] = rows
        print(f"\n### {name}: {plant.describe()}\n")
        print("| eps | " + " | ".join(KEYS) + " |")
        print("|" + "---|" * (len(KEYS) + 1))
        for d in rows:
            print(f"| {d['epsilon']:g} | " + " | ".join(
                fmt(d[k], d[f'{k}_ci_low'], d[f'{k}_ci_high']) for k in KEYS) + " |")
        sys.stdout.flush()
    # Orbits (deterministic, synchronized): period and multiplier with and without a rack.
    for name in ("store", "store fixed capacity", "2 cases + rack", "2 cases fixed capacity"):
        o = find_orbit(plants()[name])
        out["orbits"][name] = o.to_dict()
        print(f"\norbit {name}: period {o.period_s:.4f} s, multiplier {o.multiplier:.4f} "
              f"(offset {o.offset_multiplier:.4f}), stable {o.stable}, {o.notes}")
    # Deterministic runs from a spread start: temperatures evenly over the band.
    print("\n| plant | chi (eps = 0, spread start, window [5e4, 2e5] s) | share_all_open | "
          "starts_per_day |\n|---|---|---|---|")
    for name in ("store", "store fixed capacity", "2 cases + rack", "2 cases fixed capacity"):
        plant = plants()[name]
        N = plant.n_cases
        init = list(np.linspace(0.0, 5.0, N, endpoint=False)) + [0.6]
        r = estimate_costs(plant, None, n=1, t_end=2e5, init=init, burn_in=5e4)
        d = r.to_dict()
        out["spread"][name] = d
        print(f"| {name} | {fmt(d['chi'], digits=4)} | {fmt(d['share_all_open'], digits=4)} | "
              f"{fmt(d['starts_per_day'])} |")
    out["seconds"] = time.perf_counter() - started
    path = Path("docs/compressor_measurements.json")
    path.write_text(json.dumps(json_ready(out), indent=1))
    print(f"\nwrote {path} in {out['seconds']:.0f} s")


if __name__ == "__main__":
    main()
