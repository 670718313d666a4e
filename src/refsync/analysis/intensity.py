"""Curve intensity E[Z(A_i, I)] on a grid of cells of a 2-D projection of the state space.

The paper (Sec. 4) defines, for a trajectory gamma, a region A and a time interval
I = [t', t''], ``Z_gamma(A, I)`` as the arc length of gamma inside A during I, and the curve
intensity as its mean over trajectories, ``E[Z(A_i, I)] ~ (1/n) sum_j Z_gamma_j(A_i, I)`` on
small cells A_i. Its Fig. 4 shows it on the T_1 T_2 and T_1 P planes of the *quotient* space:
the copies of Q (one per valve mode) are identified, so the mode is ignored and a point is
just its coordinates (T_1, ..., T_N, P).

What is measured (``quantity``)
-------------------------------
``arclength`` (default)
    Length of the **projected 2-D curve** (x(t), y(t)) inside each cell,
    ``int sqrt(x'(t)^2 + y'(t)^2) dt`` over the times the curve is in the cell. The paper's
    "arc length of gamma" could also mean the length in the full (N + 1)-dimensional space;
    refsync takes the projected curve, the only reading under which the heat map of a plane
    is the length one sees drawn in that plane. In the T_1 P plane degrees C and bar are
    added as plain numbers (1 degC counts as 1 bar); the unit is recorded in the attributes.
``time``
    Occupation time (s) of each cell. This is what counting sampling points measures.

Estimators (``estimator``)
--------------------------
``exact``
    From the event table and the initial state: between two switchings the flow is the
    closed form of :mod:`refsync.kernels.flows`. On each such segment every crossing of a
    cell edge by either coordinate is found to rounding precision (closed-form inverses for
    the pressure and for a closed case's temperature; safeguarded Newton for an open case's
    temperature, which is monotone on each side of its single critical point). Between two
    consecutive crossings the curve stays in one cell: that piece's duration is added
    exactly (``time``), and its projected arc length (``arclength``) is integrated by
    Simpson's rule on the piece's halves extrapolated with the whole-piece Simpson value
    (Richardson, sixth order), ``|S_halves - S_whole| / 15`` estimating the error; a piece
    whose estimate exceeds ``rtol`` is integrated adaptively instead. The summed estimates are
    returned as the attribute ``error_bound`` (an upper estimate: the extrapolated value that
    is used is more accurate than S_halves, whose error the estimate measures). Segments are
    evaluated in the exponential form ``A + B exp(-r s) + C exp(-alpha s)`` of the flow;
    where that form is ill-conditioned (an open case with k -> 0 or k -> alpha) a generic
    path built on the guarded closed forms takes over (attribute ``generic_segments``).
    ``tests/test_intensity.py`` checks both paths against an independent integration
    (scipy DOP853 with its own event detection) to 5e-7 per cell.
``samples`` (the paper's)
    From ``SimulationResult.samples`` (the state every ``sample_dt`` seconds): each sample
    point in I is counted in its cell with weight ``sample_dt`` (``time``: the paper's counts,
    normalized to seconds), or ``sample_dt`` times the projected speed |(x', y')| of the vector
    field at the sample, with the sample's valves (``arclength``: a Riemann sum of the arc
    length). For ``time`` the error in a cell is below ``sample_dt`` times the number of the
    curve's sojourns in the cell (a sojourn of length L holds L / sample_dt +- 1 sample
    times); for ``arclength`` it is of order ``sample_dt`` times the speed per sojourn. Both
    converge to the exact estimator as ``sample_dt`` -> 0.

Both return the mean over trajectories (the paper's (1/n) sum_j). Cells are half-open
[lo, hi) except the last in each axis, which is closed; length outside the grid is not
counted but reported as the attribute ``outside``.

The compiled estimators are in :mod:`refsync.kernels.intensity`; this module checks the input,
packs the plant (:mod:`refsync.kernels.layout`) and the event table into arrays, and wraps the
kernels' grids in xarray objects.
"""
from __future__ import annotations

import json
import math

import numpy as np

from .. import __version__
from .. import validation as v
from ..errors import InputError
from ..kernels.intensity import (dense_kernel, exact_generic_kernel, exact_intensity_kernel,
                                 intensity_work, samples_intensity_kernel)
from ..kernels.layout import case_table, manifold_array
from ..kernels.threads import for_each_trajectory
from ..model.parameters import CaseParameters, Plant

QUANTITIES = ("arclength", "time")
ESTIMATORS = ("exact", "samples")
DEFAULT_PLANES = (("T_1", "T_2"), ("T_1", "P"))
DEFAULT_BINS = 100
MAX_BINS = 4096
# Relative (to the piece's length) and absolute tolerances of the adaptive quadrature.
QUAD_RTOL = 1e-10
QUAD_ATOL = 1e-13
# Per-trajectory grids are accumulated in blocks of at most this many cells in all, so
# memory stays bounded for large ensembles.
BLOCK_CELLS = 20_000_000


# ---------------------------------------------------------------------------------------------
# Axes and grids
# ---------------------------------------------------------------------------------------------

def axis_names(n_cases: int) -> list[str]:
    """The projection axes of an N-case plant: T_1 ... T_N (degrees C) and P (bar)."""
    return [f"T_{i}" for i in range(1, n_cases + 1)] + ["P"]


def axis_index(name, n_cases: int, source: str = "axes") -> int:
    """Column of axis ``name`` in (T_1, ..., T_N, P): 0..N-1 for T_i, N for P."""
    names = axis_names(n_cases)
    if not isinstance(name, str) or name.strip() not in names:
        shown = names if n_cases <= 4 else names[:2] + ["...", names[-2], "P"]
        v.fail(source, name, "one of " + ", ".join(shown), "an unknown projection axis")
    return names.index(name.strip())


def axis_units(name: str) -> str:
    return "bar" if name == "P" else "degC"


def axis_label(name: str) -> str:
    """Axis label with units for plots, e.g. '$T_1$ [°C]'."""
    if name == "P":
        return "suction pressure $P$ [bar]"
    return f"$T_{{{name[2:]}}}$ [°C]"


def parse_plane(axes, n_cases: int, source: str = "axes") -> tuple[str, str]:
    """Two distinct axis names from a pair or a string like 'T_1,P'."""
    if isinstance(axes, str):
        parts = [p.strip() for p in axes.split(",")]
    else:
        try:
            parts = [str(p).strip() if isinstance(p, str) else p for p in axes]
        except TypeError:
            parts = [axes]
    if len(parts) != 2:
        v.fail(source, axes, "two axis names, e.g. T_1,T_2 or T_1,P", f"of length {len(parts)}")
    for p in parts:
        axis_index(p, n_cases, source)
    if parts[0] == parts[1]:
        v.fail(source, axes, "two different axes", "the same axis twice")
    return parts[0], parts[1]


def _bins_pair(bins, source: str) -> tuple[int, int]:
    if isinstance(bins, str):
        parts = [p.strip() for p in bins.split(",")]
    elif np.ndim(bins) == 0:
        parts = [bins]
    else:
        parts = list(bins)
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2:
        v.fail(source, bins, "one number of cells or two (x, y)", f"of length {len(parts)}")
    return tuple(v.as_int(p, source, 1, MAX_BINS) for p in parts)


def _eps_of(result, n_cases: int) -> np.ndarray:
    eps = result.provenance.get("epsilon", 0.0) if hasattr(result, "provenance") else 0.0
    eps = np.atleast_1d(np.asarray(eps, dtype=float))
    return np.broadcast_to(eps, (n_cases,)) if eps.size == 1 else eps


def plant_of(result) -> Plant:
    """The plant a simulation result was made with (from its provenance)."""
    d = result.provenance.get("plant")
    if not d:
        raise InputError("argument result: has no plant in its provenance; allowed: a "
                         "SimulationResult from refsync.simulate, or pass plant=")
    return Plant(cases=tuple(CaseParameters(**c) for c in d["cases"]), alpha=d["alpha"],
                 beta=d["beta"], name=d.get("name", "custom"))


def pressure_range(result) -> tuple[float, float]:
    """(0, P_max) bar with P_max 2 % above the largest pressure of the run.

    P is monotone between switchings, so its extremes lie at the initial state, a switching
    or the final state; without events the samples are used.
    """
    vals = [np.max(result.init[:, -1]), np.max(result.final[:, -1])]
    if result.events is not None and len(result.events) and "P" in result.events:
        vals.append(float(result.events["P"].max()))
    elif getattr(result, "samples", None) is not None:
        vals.append(float(result.samples["P"].max()))
    hi = float(max(vals))
    return 0.0, hi * 1.02 if hi > 0 else 1.0


def default_bounds(result, name: str, plant: Plant | None = None) -> tuple[float, float]:
    """Grid bounds of an axis: the band [T_l - eps, T_u + eps] of case i for T_i, the run's
    pressure range (:func:`pressure_range`) for P."""
    if name == "P":
        return pressure_range(result)
    plant = plant or plant_of(result)
    i = int(name[2:]) - 1
    eps = _eps_of(result, plant.n_cases)[i]
    c = plant.cases[i]
    return float(c.T_l - eps), float(c.T_u + eps)


def cell_edges(lo, hi, n: int, source: str) -> np.ndarray:
    lo = v.as_float(lo, source)
    hi = v.as_float(hi, source)
    if not lo < hi:
        v.fail(source, [lo, hi], "lo < hi (a grid of positive width)", "an empty range")
    return np.linspace(lo, hi, n + 1)


def make_edges(result, axes, bins=DEFAULT_BINS, bounds=None, plant=None,
               source: str = "argument") -> tuple[np.ndarray, np.ndarray]:
    """Cell edges of the two axes.

    Parameters
    ----------
    axes : two axis names (see :func:`parse_plane`).
    bins : cells per axis, one int or (nx, ny), each in [1, 4096].
    bounds : {axis name: (lo, hi)} overriding :func:`default_bounds` (degrees C or bar).
    """
    plant = plant or plant_of(result)
    axes = parse_plane(axes, plant.n_cases, f"{source} axes")
    nb = _bins_pair(bins, f"{source} bins")
    bounds = {} if bounds is None else dict(bounds)
    for key in bounds:
        axis_index(key, plant.n_cases, f"{source} bounds")
    out = []
    for name, n in zip(axes, nb):
        lo_hi = bounds.get(name)
        if lo_hi is None:
            lo_hi = default_bounds(result, name, plant)
        if np.ndim(lo_hi) != 1 or len(lo_hi) != 2:
            v.fail(f"{source} bounds[{name}]", lo_hi, "a pair (lo, hi)", "malformed")
        out.append(cell_edges(lo_hi[0], lo_hi[1], n, f"{source} bounds[{name}]"))
    return out[0], out[1]


# ---------------------------------------------------------------------------------------------
# The API
# ---------------------------------------------------------------------------------------------

def _interval(result, interval, source="argument interval") -> tuple[float, float]:
    t0 = float(result.provenance.get("t0", 0.0))
    t_end = float(result.provenance["t_end"])
    if interval is None:
        return t0, t_end
    if isinstance(interval, str):
        interval = v.float_list(interval, source, 2)
    if np.ndim(interval) != 1 or len(interval) != 2:
        v.fail(source, interval, "a pair (t', t'') of times in s", "malformed")
    lo = v.as_float(interval[0], source)
    hi = v.as_float(interval[1], source)
    if not (t0 <= lo < hi <= t_end * (1 + 1e-12)):
        v.fail(source, [lo, hi], f"t0 = {t0:g} <= t' < t'' <= t_end = {t_end:g} s (the "
               "simulated horizon)", "outside the horizon")
    return lo, min(hi, t_end)


def _events_arrays(result):
    ev = result.events
    N = result.n_cases
    n = result.n_trajectories
    cols = [f"T_{i}" for i in range(1, N + 1)] + ["P"]
    if result.n_events > 0 and (ev is None or len(ev) != result.n_events):
        raise InputError("argument result: its event table is missing or incomplete; allowed: "
                         "a result simulated with record_events=True (the default)")
    if len(ev) and not all(c in ev for c in cols):
        raise InputError("argument result: its events have no states; allowed: a result "
                         "simulated with record_states=True (the default)")
    traj = ev["trajectory"].to_numpy(np.int64) if len(ev) else np.zeros(0, np.int64)
    order = np.lexsort((ev["j"].to_numpy(), traj)) if len(ev) else np.zeros(0, np.int64)
    traj = traj[order]
    off = np.searchsorted(traj, np.arange(n + 1)).astype(np.int64)
    if len(ev):
        t = ev["t"].to_numpy(np.float64)[order]
        case = ev["case"].to_numpy(np.int64)[order] - 1
        valve = ev["valve"].to_numpy(np.int8)[order]
        x = np.ascontiguousarray(ev[cols].to_numpy(np.float64)[order])
    else:
        t = np.zeros(0)
        case = np.zeros(0, np.int64)
        valve = np.zeros(0, np.int8)
        x = np.zeros((0, N + 1))
    return off, t, case, valve, x


def _coords_attrs(name):
    return {"units": axis_units(name),
            "long_name": "suction pressure" if name == "P" else f"air temperature of case {name[2:]}"}


def _quantity_units(quantity, axes):
    if quantity == "time":
        return "s"
    if all(a != "P" for a in axes):
        return "degC"
    if all(a == "P" for a in axes):
        return "bar"
    return "1 (projected arc length with degC and bar added as plain numbers)"


def _data_array(grid, ex, ey, axes, quantity, estimator, interval, n, outside, extra,
                provenance):
    import xarray as xr
    cxs = 0.5 * (ex[1:] + ex[:-1])
    cys = 0.5 * (ey[1:] + ey[:-1])
    what = ("mean projected arc length per trajectory" if quantity == "arclength"
            else "mean occupation time per trajectory")
    attrs = {
        "long_name": f"curve intensity E[Z(A_i, I)] ({what})",
        "units": _quantity_units(quantity, axes),
        "quantity": quantity, "estimator": estimator, "axes": ",".join(axes),
        "interval_s": np.array(interval, dtype=float), "n_trajectories": int(n),
        f"{axes[0]}_edges": ex, f"{axes[1]}_edges": ey,
        "outside": float(outside), "total": float(grid.sum() + outside),
        "package": "refsync", "version": __version__,
        "provenance": json.dumps(provenance, default=_json_default),
    }
    attrs.update(extra)
    return xr.DataArray(grid, dims=axes, name=f"intensity_{axes[0]}_{axes[1]}",
                        coords={axes[0]: (axes[0], cxs, _coords_attrs(axes[0])),
                                axes[1]: (axes[1], cys, _coords_attrs(axes[1]))},
                        attrs=attrs)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def curve_intensity(result, axes=("T_1", "T_2"), bins=DEFAULT_BINS, bounds=None, *,
                    interval=None, estimator: str = "exact", quantity: str = "arclength",
                    plant: Plant | None = None, per_trajectory: bool = False,
                    rtol: float = QUAD_RTOL):
    """Curve intensity E[Z(A_i, I)] of a simulation on a grid of cells of one plane.

    Parameters
    ----------
    result : a :class:`~refsync.results.simulation_result.SimulationResult`. ``exact`` needs
        its events with states (the defaults of :func:`refsync.simulate`); ``samples`` needs
        ``result.samples`` (pass ``sample_dt`` to simulate).
    axes : the plane, two of ``T_1`` ... ``T_N`` (degrees C) and ``P`` (bar), as a pair or a
        string ``"T_1,P"``. The mode is ignored (the copies of Q identified).
    bins : cells per axis, an int or (nx, ny), each in [1, 4096].
    bounds : {axis: (lo, hi)}; default T_i: [T_l - eps, T_u + eps] degrees C, P: from 0 bar to
        2 % above the run's largest pressure.
    interval : (t', t'') s, the interval I; default the whole simulated horizon.
    estimator : ``exact`` (closed-form segments clipped to the cells) or ``samples`` (the
        paper's: sampling points per cell); see the module docstring.
    quantity : ``arclength`` (projected 2-D curve length) or ``time`` (occupation time, s).
    per_trajectory : return Z per trajectory (dims trajectory, x, y) instead of the mean.
    rtol : relative tolerance of the exact estimator's arc-length quadrature.

    Returns
    -------
    xarray.DataArray with dims (x axis, y axis), coordinates at the cell centres (with units),
    and attributes: units, quantity, estimator, the cell edges, the interval, ``outside``
    (mean amount outside the grid), ``error_bound`` (exact arc length: the quadrature error
    estimate of the whole grid, in the value's units; 0 for time, which is exact to rounding),
    ``generic_segments`` (exact: segments that needed the generic path),
    ``sample_dt`` (samples) and the run's provenance.
    """
    v.choice(quantity, "argument quantity", QUANTITIES)
    return _intensities(result, axes, bins, bounds, interval, estimator, (quantity,), plant,
                        per_trajectory, rtol)[quantity]


def _intensities(result, axes, bins, bounds, interval, estimator, quantities, plant,
                 per_trajectory, rtol):
    """{quantity: DataArray} for one plane, computed in one pass."""
    plant = (plant or plant_of(result)).validated()
    v.choice(estimator, "argument estimator", ESTIMATORS)
    for q in quantities:
        v.choice(q, "argument quantity", QUANTITIES)
    rtol = v.in_range(rtol, "argument rtol", 1e-15, 1e-2)
    axes = parse_plane(axes, plant.n_cases, "argument axes")
    ex, ey = make_edges(result, axes, bins, bounds, plant, "argument")
    lo, hi = _interval(result, interval)
    N = plant.n_cases
    cx, cy = axis_index(axes[0], N), axis_index(axes[1], N)
    n = result.n_trajectories
    prov = dict(result.provenance)
    if estimator == "exact":
        parts = _exact(result, plant, cx, cy, ex, ey, lo, hi, "arclength" in quantities, rtol,
                       per_trajectory)
    else:
        parts = _from_samples(result, plant, cx, cy, ex, ey, lo, hi, per_trajectory)
    out = {}
    for q in quantities:
        grid, outside, extra = parts[q]
        if per_trajectory:
            import xarray as xr
            da = _data_array(grid.mean(axis=0), ex, ey, axes, q, estimator, (lo, hi), n,
                             outside.mean(), extra, prov)
            out[q] = xr.DataArray(grid, dims=("trajectory",) + tuple(axes),
                                  coords={"trajectory": np.arange(n), **{a: da[a] for a in axes}},
                                  attrs=da.attrs, name=da.name)
        else:
            out[q] = _data_array(grid, ex, ey, axes, q, estimator, (lo, hi), n, outside, extra,
                                 prov)
    return out


def _exact(result, plant, cx, cy, ex, ey, lo, hi, want_len, rtol, per_trajectory):
    cases, manifold = case_table(plant), manifold_array(plant)
    off, t, case, valve, x = _events_arrays(result)
    n = result.n_trajectories
    nx, ny = ex.size - 1, ey.size - 1
    block = max(1, BLOCK_CELLS // (2 * nx * ny))
    total = np.zeros((n, 2, nx, ny)) if per_trajectory else np.zeros((2, nx, ny))
    outside = np.zeros((n, 2))
    err = np.zeros(n)
    n_generic = np.zeros(n, dtype=np.int64)
    init_x = np.ascontiguousarray(result.init, dtype=np.float64)
    init_v = np.ascontiguousarray(result.init_valves, dtype=np.int8)
    t0 = float(result.provenance.get("t0", 0.0))
    t_end = float(result.provenance["t_end"])
    for r0 in range(0, n, block):
        r1 = min(n, r0 + block)
        out = np.zeros((r1 - r0, 2, nx, ny))
        args = (r0, r1, off, t, case, valve, x, init_x, init_v, t0, t_end, lo, hi, cx, cy, ex,
                ey, cases, manifold, bool(want_len), rtol, QUAD_ATOL, out, outside, err)
        common = args[2:-3]  # off ... atol: the same for every trajectory

        def one_trajectory(r, out=out, r0=r0):
            exact_intensity_kernel(r, r + 1, *common, out[r - r0:r - r0 + 1], outside, err,
                                   n_generic, *intensity_work(init_v.shape[1], ex, ey))

        # One trajectory per call, on the kernel threads (kernels/threads.py); each call
        # writes only its trajectory's rows, so the grids do not depend on the threads.
        for_each_trajectory(one_trajectory, range(r0, r1))
        if n_generic[r0:r1].any():
            exact_generic_kernel(*args)
        if per_trajectory:
            total[r0:r1] = out
        else:
            total += out.sum(axis=0)
    parts = {}
    for qi, q in enumerate(QUANTITIES):
        extra = {"error_bound": float(err.sum() / n) if q == "arclength" else 0.0,
                 "generic_segments": int(n_generic.sum())}
        if per_trajectory:
            parts[q] = (total[:, qi], outside[:, qi], extra)
        else:
            parts[q] = (total[qi] / n, outside[:, qi].sum() / n, extra)
    return parts


def _from_samples(result, plant, cx, cy, ex, ey, lo, hi, per_trajectory):
    s = getattr(result, "samples", None)
    if s is None:
        raise InputError("argument result: has no samples; allowed: a result simulated with "
                         "sample_dt (or use estimator='exact')")
    times = s["time"].values
    sdt = result.provenance.get("sample_dt")
    if sdt is None:
        sdt = float(times[1] - times[0]) if times.size > 1 else float("nan")
    sdt = float(sdt)
    # Sample k stands for [t_k, t_k + sample_dt): those with t' <= t_k < t'' lie in I.
    k0 = int(np.searchsorted(times, lo, side="left"))
    k1 = int(np.searchsorted(times, hi, side="left"))
    n = result.n_trajectories
    nx, ny = ex.size - 1, ey.size - 1
    out = np.zeros((n, 2, nx, ny))
    outside = np.zeros((n, 2))
    # Views into the samples (no copies: they are hundreds of MB at the paper's setting).
    samples_intensity_kernel(np.asarray(s["T"].values, dtype=np.float64),
                             np.asarray(s["P"].values, dtype=np.float64),
                             np.asarray(s["valve"].values, dtype=np.int8), k0, k1, sdt,
                             cx, cy, ex, ey, case_table(plant), manifold_array(plant), out,
                             outside)
    extra = {"sample_dt": sdt, "n_samples": int(max(k1 - k0, 0))}
    parts = {}
    for qi, q in enumerate(QUANTITIES):
        if per_trajectory:
            parts[q] = (out[:, qi], outside[:, qi], dict(extra))
        else:
            parts[q] = (out[:, qi].mean(axis=0), outside[:, qi].mean(), dict(extra))
    return parts


def intensity_planes(result, planes=DEFAULT_PLANES, bins=DEFAULT_BINS, bounds=None, *,
                     estimators=("exact",), quantities=("arclength",), interval=None,
                     plant: Plant | None = None, rtol: float = QUAD_RTOL):
    """Curve intensity on several planes, estimators and quantities as one xarray Dataset.

    Variables are named ``<estimator>_<quantity>_<x>_<y>``, e.g. ``exact_arclength_T_1_P``;
    an axis shared by two planes gets the same cells in both. Other arguments as for
    :func:`curve_intensity`; each plane costs one pass per estimator.
    """
    import xarray as xr
    plant = (plant or plant_of(result)).validated()
    if isinstance(planes, str):
        planes = [planes]
    planes = [parse_plane(p, plant.n_cases, "argument planes") for p in planes]
    if not planes:
        v.fail("argument planes", planes, "at least one plane, e.g. T_1,T_2", "empty")
    nb = _bins_pair(bins, "argument bins")
    bounds = dict(bounds or {})
    for key in bounds:
        axis_index(key, plant.n_cases, "argument bounds")
    for name in {a for p in planes for a in p}:
        bounds.setdefault(name, default_bounds(result, name, plant))
    arrays = {}
    for est in estimators:
        for p in planes:
            for q, da in _intensities(result, p, nb, bounds, interval, est, tuple(quantities),
                                      plant, False, rtol).items():
                arrays[f"{est}_{q}_{p[0]}_{p[1]}"] = da.rename(f"{est}_{q}_{p[0]}_{p[1]}")
    ds = xr.Dataset(arrays)
    ds.attrs.update({"package": "refsync", "version": __version__,
                     "provenance": json.dumps(result.provenance, default=_json_default)})
    return ds


def dense_trajectory(result, trajectory: int = 0, interval=None, max_step: float = 1.0,
                     plant: Plant | None = None):
    """One trajectory evaluated densely from its closed-form segments.

    Parameters
    ----------
    trajectory : 0-based run index.
    interval : (t', t'') s; default the whole horizon.
    max_step : s, largest time step between points inside a segment; each switching is a
        point, so corners are exact.

    Returns
    -------
    (times, states): times (s) shape (m,), states shape (m, N + 1) = T_1..T_N (degrees C), P (bar).
    """
    plant = (plant or plant_of(result)).validated()
    r = v.as_int(trajectory, "argument trajectory", 0, result.n_trajectories - 1)
    max_step = v.in_range(max_step, "argument max_step", 0.0, None, lo_open=True)
    lo, hi = _interval(result, interval)
    off, t, case, valve, x = _events_arrays(result)
    cases, manifold = case_table(plant), manifold_array(plant)
    N = plant.n_cases
    X0 = result.init[r].astype(np.float64).copy()
    V = result.init_valves[r].astype(np.int8).copy()
    t0 = float(result.provenance.get("t0", 0.0))
    t_end = float(result.provenance["t_end"])
    e0, e1 = off[r], off[r + 1]
    starts = np.concatenate([[t0], t[e0:e1]])
    ends = np.concatenate([t[e0:e1], [t_end]])
    ts, xs = [], []
    for q in range(len(starts)):
        if q > 0:
            X0 = x[e0 + q - 1].copy()
            V[case[e0 + q - 1]] = valve[e0 + q - 1]
        a_, b_ = max(starts[q], lo), min(ends[q], hi)
        if b_ < a_:
            if starts[q] >= hi:
                break
            continue
        m_pts = max(2, int(math.ceil((b_ - a_) / max_step)) + 1)
        times = np.linspace(a_, b_, m_pts)
        out = np.empty((m_pts, N + 1))
        dense_kernel(starts[q], ends[q], X0, V, cases, manifold, times, out)
        ts.append(times)
        xs.append(out)
    if not ts:
        return np.zeros(0), np.zeros((0, N + 1))
    return np.concatenate(ts), np.concatenate(xs)
