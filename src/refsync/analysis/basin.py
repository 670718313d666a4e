"""Basins of attraction of the synchronized orbit on a grid of initial temperatures.

A grid of initial states (T_1, T_2) over the bands, at a given pressure P (other cases, for
N > 2, start at T_1), all valves closed, is simulated deterministically over a horizon. At each
opening of case 1 the *lag* of every other case is the signed time to its nearest opening.
A start synchronizes when, at the end of the horizon, every lag is below ``tol`` seconds; it
takes k periods when the lags stay below ``tol`` from case 1's k-th opening on.
"""
from __future__ import annotations

from dataclasses import dataclass

import sys

import numpy as np

from .. import validation as v
from ..model.parameters import Plant
from ..simulation import simulate


def nearest_lags(t_ref: np.ndarray, t_other: np.ndarray) -> np.ndarray:
    """For each time in ``t_ref``, the signed offset (s) of the nearest time in ``t_other``."""
    if len(t_other) == 0:
        return np.full(len(t_ref), np.inf)
    idx = np.searchsorted(t_other, t_ref)
    lo = np.clip(idx - 1, 0, len(t_other) - 1)
    hi = np.clip(idx, 0, len(t_other) - 1)
    d_lo = t_other[lo] - t_ref
    d_hi = t_other[hi] - t_ref
    return np.where(np.abs(d_lo) <= np.abs(d_hi), d_lo, d_hi)


def sync_periods(events, n_cases: int, tol: float):
    """(synchronized at the end, periods until the lags stay below tol or nan, final max |lag|)."""
    opens = events[events["valve"] == 1]
    t1 = opens.loc[opens["case"] == 1, "t"].to_numpy()
    if len(t1) < 2:
        return False, np.nan, np.inf
    worst = np.zeros(len(t1))
    for c in range(2, n_cases + 1):
        tc = opens.loc[opens["case"] == c, "t"].to_numpy()
        worst = np.maximum(worst, np.abs(nearest_lags(t1, tc)))
    bad = np.nonzero(worst >= tol)[0]
    synced = worst[-1] < tol
    if not synced:
        return False, np.nan, float(worst[-1])
    k = 0 if len(bad) == 0 else int(bad[-1]) + 1
    return True, float(k), float(worst[-1])


@dataclass
class BasinResult:
    """Basin of the synchronized orbit: ``data`` is an xarray Dataset on (T_1, T_2) with
    ``synchronized`` (bool), ``periods_to_sync`` (periods, nan if not) and ``final_lag_s``."""

    data: object
    provenance: dict

    @property
    def share_synchronized(self) -> float:
        return float(self.data["synchronized"].mean())

    def to_dict(self) -> dict:
        p = self.data["periods_to_sync"].values
        return {**self.provenance, "share_synchronized": self.share_synchronized,
                "median_periods_to_sync": float(np.nanmedian(p)) if np.isfinite(p).any() else None,
                "max_periods_to_sync": float(np.nanmax(p)) if np.isfinite(p).any() else None}


def basin(plant: Plant, pressure: float, grid: int = 21, horizon: float = 1e5, tol: float = 1e-3,
          threads: int | None = None, progress: bool = False) -> BasinResult:
    """Which initial (T_1, T_2) at pressure ``pressure`` (bar) synchronize within ``horizon`` (s).

    Parameters
    ----------
    grid : number of grid points per axis (>= 2), spanning each band [T_l, T_u].
    tol : s, largest opening lag that counts as synchronized.
    threads : kernel threads (default all cores).
    progress : progress bars on stderr (the simulation, then the analysis of each start).
    """
    import xarray as xr
    plant = plant.validated()
    if plant.n_cases < 2:
        v.fail("number of cases", plant.n_cases, "at least 2 cases for a basin", "too few")
    grid = v.as_int(grid, "grid", 2, 1000)
    pressure = v.in_range(pressure, "pressure", 0.0, None)
    horizon = v.in_range(horizon, "horizon", 0.0, 1e12, lo_open=True)
    tol = v.in_range(tol, "tol", 0.0, None, lo_open=True)
    N = plant.n_cases
    c1, c2 = plant.cases[0], plant.cases[1]
    T1 = np.linspace(c1.T_l, c1.T_u, grid)
    T2 = np.linspace(c2.T_l, c2.T_u, grid)
    G1, G2 = np.meshgrid(T1, T2, indexing="ij")
    init = np.zeros((grid * grid, N + 1))
    init[:, 0] = G1.ravel()
    init[:, 1] = G2.ravel()
    for i in range(2, N):
        init[:, i] = np.clip(G1.ravel(), plant.cases[i].T_l, plant.cases[i].T_u)
    init[:, N] = pressure
    run = simulate(plant, horizon, init, n=grid * grid, threads=threads, progress=progress)
    synced = np.zeros(grid * grid, dtype=bool)
    periods = np.full(grid * grid, np.nan)
    lag = np.full(grid * grid, np.nan)
    from tqdm import tqdm
    for r, ev in tqdm(run.events.groupby("trajectory"), total=grid * grid, desc="basin",
                      unit="start", file=sys.stderr, disable=not progress, leave=False):
        synced[r], periods[r], lag[r] = sync_periods(ev, N, tol)
    shape = (grid, grid)
    data = xr.Dataset(
        {"synchronized": (("T_1", "T_2"), synced.reshape(shape)),
         "periods_to_sync": (("T_1", "T_2"), periods.reshape(shape), {"units": "periods"}),
         "final_lag_s": (("T_1", "T_2"), lag.reshape(shape), {"units": "s"})},
        coords={"T_1": ("T_1", T1, {"units": "degC"}), "T_2": ("T_2", T2, {"units": "degC"})})
    prov = {"preset": plant.name, "n_cases": N, "pressure": pressure, "grid": grid,
            "horizon_s": horizon, "tol_s": tol}
    data.attrs.update(prov)  # numbers stay numbers in basin.nc
    return BasinResult(data=data, provenance=prov)
