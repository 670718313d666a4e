"""The curve-intensity code against stored grids made by the code before its kernels moved
to refsync.kernels (tests/data/make_intensity_reference.py says how the file was made).

The stored file holds the runs' inputs (events with states, samples, initial and final states),
so only the intensity code is compared. Three runs: the paper preset with noise (fast path),
a plant with k = alpha (generic path), the physical preset with noise; each on three planes,
both estimators and both quantities, one per-trajectory grid and one dense trajectory. The
comparison allows 4 units in the last place: side by side on one machine the two codes give
identical bits; the allowance is for another CPU's libm rounding an exponential differently.
"""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from refsync.analysis.intensity import curve_intensity, dense_trajectory, intensity_planes
from refsync.model.parameters import CaseParameters, Plant
from refsync.results.simulation_result import SimulationResult

DATA = Path(__file__).parent / "data" / "intensity_reference.npz"
PLANES = (("T_1", "T_2"), ("T_1", "P"), ("P", "T_2"))
RTOL = 4 * np.finfo(float).eps


@pytest.fixture(scope="module")
def stored():
    with np.load(DATA) as d:
        return {k: d[k] for k in d.files}


def _case(stored, name):
    p = f"{name}/"
    cols = [str(c) for c in stored[p + "ev_columns"]]
    events = pd.DataFrame({c: stored[p + "ev_" + c] for c in cols})
    samples = xr.Dataset(
        {"T": (("trajectory", "time", "case"), stored[p + "s_T"]),
         "P": (("trajectory", "time"), stored[p + "s_P"]),
         "valve": (("trajectory", "time", "case"), stored[p + "s_valve"])},
        coords={"time": stored[p + "s_time"]})
    run = SimulationResult(events=events, samples=samples, init=stored[p + "init"],
                           init_valves=stored[p + "init_valves"], final=stored[p + "final"],
                           final_valves=stored[p + "final_valves"],
                           n_jumps=stored[p + "n_jumps"],
                           provenance=json.loads(str(stored[p + "provenance"])))
    d = json.loads(str(stored[p + "plant"]))
    plant = Plant(cases=tuple(CaseParameters(**c) for c in d["cases"]), alpha=d["alpha"],
                  beta=d["beta"], name=d["name"])
    interval = stored[p + "interval"]
    interval = None if np.isnan(interval).any() else tuple(interval)
    return run, plant, tuple(int(b) for b in stored[p + "bins"]), interval


def _close(got, want):
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=1e-300)


@pytest.mark.parametrize("name", ["paper_noisy", "generic", "physical_noisy"])
def test_grids_equal_the_stored_ones(stored, name):
    run, plant, bins, interval = _case(stored, name)
    p = f"{name}/"
    n_vars = 0
    for plane in PLANES:
        ds = intensity_planes(run, [plane], bins, estimators=("exact", "samples"),
                              quantities=("arclength", "time"), interval=interval, plant=plant)
        for var in ds.data_vars:
            da = ds[var]
            _close(da.values, stored[p + "grid_" + var])
            _close(da.attrs["outside"], stored[p + "outside_" + var])
            if var.startswith("exact"):
                _close(da.attrs["error_bound"], stored[p + "error_bound_" + var])
                assert da.attrs["generic_segments"] == stored[p + "generic_segments_" + var]
            n_vars += 1
    assert n_vars == 12
    # The generic path was exercised where it should be, and the grids are not empty.
    generic = stored[p + "generic_segments_exact_arclength_T_1_P"]
    assert (generic > 0) == (name == "generic")
    assert stored[p + "grid_exact_time_T_1_P"].sum() > 0
    per = curve_intensity(run, ("T_2", "P"), bins, interval=interval, plant=plant,
                          per_trajectory=True)
    _close(per.values, stored[p + "grid_per_trajectory_exact_arclength_T_2_P"])
    t, x = dense_trajectory(run, run.n_trajectories - 1, max_step=5.0, plant=plant)
    _close(t, stored[p + "dense_t"])
    _close(x, stored[p + "dense_x"])


def test_kernels_read_the_case_table_by_its_column_constants(stored):
    """The packed plant: columns named by the constants hold Plant.as_arrays(); a table with
    a further column (as the simulation kernels' may have) gives the same states."""
    from refsync.kernels import layout as pa
    from refsync.kernels.intensity import dense_kernel
    run, plant, _, _ = _case(stored, "physical_noisy")
    cases, manifold = pa.case_table(plant), pa.manifold_array(plant)
    arr = plant.as_arrays()
    assert cases.shape == (plant.n_cases, pa.CASE_COLS) and cases.flags.c_contiguous
    for name, col in zip(pa.CASE_COLUMNS, (pa.CASE_A, pa.CASE_B, pa.CASE_K, pa.CASE_G,
                                           pa.CASE_F, pa.CASE_M, pa.CASE_TL, pa.CASE_TU)):
        np.testing.assert_array_equal(cases[:, col], arr[name])
    assert manifold[pa.MANIFOLD_ALPHA] == plant.alpha and manifold[pa.MANIFOLD_BETA] == plant.beta
    wide = np.ascontiguousarray(np.hstack([cases, np.full((plant.n_cases, 1), np.nan)]))
    X0 = run.init[0].astype(np.float64)
    V = np.array([1, 0], dtype=np.int8)
    times = np.linspace(0.0, 40.0, 9)
    out, out_wide = np.empty((9, 3)), np.empty((9, 3))
    dense_kernel(0.0, 40.0, X0, V, cases, manifold, times, out)
    dense_kernel(0.0, 40.0, X0, V, wide, manifold, times, out_wide)
    np.testing.assert_array_equal(out, out_wide)
    assert np.all(np.isfinite(out)) and out[-1, 2] != out[0, 2]
