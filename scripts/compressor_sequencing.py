"""Starts per compressor of the store's rack: with fixed sequencing (stage k is always
compressor k, the model's stages in order) and with ideal rotation (starts / K).

Run from the repository root:  PYTHONPATH=src python scripts/compressor_sequencing.py
"""
import numpy as np

import refsync
from refsync.analysis.costs import default_init
from refsync.noise.thickening import NoiseSpec

T_END, BURN_IN, N_TRAJ, SEED = 1e5, 1e4, 10, 1


def main():
    store = refsync.preset("store")
    variants = {"store": store,
                "store, min_step 120 s": store.with_compressor(store.compressor.replace(min_step_s=120.0)),
                "store, band 0.3-1.4 bar": store.with_compressor(
                    store.compressor.replace(p_off=0.3, p_on=1.4))}
    print("| plant | eps | starts/day (rack) | per compressor, rotation | "
          "per compressor, fixed sequence (1..4) |\n|---|---|---|---|---|")
    for name, plant in variants.items():
        K = plant.compressor.stages
        for eps in (0.0, 0.3):
            run = refsync.simulate(plant, T_END, [default_init(plant)],
                                   noise=NoiseSpec(epsilon=eps), n=N_TRAJ, seed=SEED)
            ev = run.events
            st = ev[(ev["case"] == 0) & (ev["valve"] == 1) & (ev["t"] >= BURN_IN)]
            days = (T_END - BURN_IN) / 86400.0 * N_TRAJ
            # A start that leaves k stages running started compressor k (fixed sequence).
            per = np.array([(st["stages"] == k).sum() for k in range(1, K + 1)]) / days
            print(f"| {name} | {eps:g} | {len(st) / days:.0f} | {len(st) / days / K:.0f} | "
                  + ", ".join(f"{x:.0f}" for x in per) + " |")


if __name__ == "__main__":
    main()
