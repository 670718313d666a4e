"""Write tests/data/intensity_reference.npz: small fixed runs and their curve-intensity grids.

The file holds each run's inputs (events with states, initial and final states, samples,
provenance) and the outputs of the intensity code that produced it, so that
``tests/test_intensity_reference.py`` can feed the same inputs to the current code and compare:
the test does not depend on the simulation kernels staying bit-identical.

How the stored file was made (before the intensity kernels moved to refsync.kernels, commit
80f2c95)::

    git worktree add --detach /tmp/old 80f2c95
    PYTHONPATH=/tmp/old/src python tests/data/make_intensity_reference.py

Run with the current code, the script rewrites the file; do that only when a change of the
results is intended and explained.
"""
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

import refsync
from refsync.analysis.intensity import curve_intensity, dense_trajectory, intensity_planes

OUT = Path(__file__).with_name("intensity_reference.npz")
PLANES = (("T_1", "T_2"), ("T_1", "P"), ("P", "T_2"))


def runs():
    """(name, run, plant, bins, interval) of the fixed runs."""
    paper = refsync.preset("paper")
    noisy = refsync.simulate(paper, 5000.0, [[0.0, 0.0, 15.23]], noise=refsync.NoiseSpec(0.1),
                             n=3, seed=4, sample_dt=5.0, progress=False)
    yield "paper_noisy", noisy, paper, (30, 24), (300.0, 4700.0)
    # k = a + c equal to alpha: the exponential form is singular, the generic path runs.
    c0 = paper.cases[0]
    case = dataclasses.replace(c0, c=paper.alpha - c0.a)
    singular = paper.replace(cases=(case, case), name="k=alpha")
    run = refsync.simulate(singular, 700.0, [[0.0, 0.0, 5.0]], sample_dt=1.0, progress=False)
    yield "generic", run, singular, (13, 11), None
    physical = refsync.preset("physical")
    run = refsync.simulate(physical, 3000.0, [[0.0, 2.5, 0.8]], noise=refsync.NoiseSpec(0.05),
                           n=2, seed=7, sample_dt=4.0, progress=False)
    yield "physical_noisy", run, physical, (20, 20), None


def main():
    data = {"refsync_version": np.array(refsync.__version__), "names": []}
    for name, run, plant, bins, interval in runs():
        data["names"].append(name)
        p = f"{name}/"
        ev = run.events
        for col in ev.columns:
            data[p + "ev_" + col] = ev[col].to_numpy()
        data[p + "ev_columns"] = np.array(list(ev.columns))
        for key in ("init", "init_valves", "final", "final_valves", "n_jumps"):
            data[p + key] = getattr(run, key)
        data[p + "provenance"] = np.array(json.dumps(run.provenance, default=float))
        data[p + "plant"] = np.array(json.dumps(plant.to_dict()))
        s = run.samples
        data[p + "s_time"] = s["time"].values
        data[p + "s_T"] = s["T"].values
        data[p + "s_P"] = s["P"].values
        data[p + "s_valve"] = s["valve"].values
        data[p + "bins"] = np.array(bins)
        data[p + "interval"] = np.array(interval if interval else [np.nan, np.nan])
        arrays = {}
        for plane in PLANES:
            ds = intensity_planes(run, [plane], bins, estimators=("exact", "samples"),
                                  quantities=("arclength", "time"), interval=interval,
                                  plant=plant)
            arrays.update({var: ds[var] for var in ds.data_vars})
        per = curve_intensity(run, ("T_2", "P"), bins, interval=interval, plant=plant,
                              per_trajectory=True)
        arrays["per_trajectory_exact_arclength_T_2_P"] = per
        for var, da in arrays.items():
            data[p + "grid_" + var] = da.values
            data[p + "outside_" + var] = np.array(da.attrs["outside"])
            if "error_bound" in da.attrs:
                data[p + "error_bound_" + var] = np.array(da.attrs["error_bound"])
                data[p + "generic_segments_" + var] = np.array(da.attrs["generic_segments"])
        t, x = dense_trajectory(run, run.n_trajectories - 1, max_step=5.0, plant=plant)
        data[p + "dense_t"] = t
        data[p + "dense_x"] = x
    data["names"] = np.array(data["names"])
    np.savez_compressed(OUT, **data)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes) with refsync {refsync.__version__} from "
          f"{refsync.__file__}", file=sys.stderr)


if __name__ == "__main__":
    main()
