"""What synchronization costs: compressor starts, stage changes, suction pressure, valve cycles
and food temperatures, per trajectory and as ensemble means with 95 % intervals.

Everything is computed from the event record (``SimulationResult.events`` with the states, or
the same layout from the references), exactly: between two events the mode (valves, stages)
is fixed and the state follows the closed forms of the affine flow, so the time integrals are
closed forms too and the level crossings are bracketed roots. With s stages running
(alpha(s), beta(s); without a rack alpha, beta) and B = beta(s) + sum_i m_i delta_i::

    P(t)   = P0 e^{-alpha t} + B phi(alpha, t),        phi(r, t) = (1 - e^{-r t}) / r  (t at r = 0)
    int P  = (B t - (P(t) - P0)) / alpha                (P0 t + B t^2 / 2 at alpha = 0)
    int T  = (f t + g int P - (T(t) - T0)) / k          (closed: k = a, g = 0, f = b;
                                                          open: k = a + c, g = d, f = b + e)

* P is monotone between events (one exponential or a line), so its share of time above a
  level is a closed form per interval; the 99th percentile is the level where that share is
  1 %, found by brentq (the share is non-increasing in the level); the maximum is at an event.
* A closed case's T is monotone; an open case's rate y = dT/dt = -k T + g P + f satisfies
  y' = -k y + g dP/dt, and dP/dt keeps one sign on the interval, so y e^{kt} is monotone and y
  changes sign at most once: T has at most one interior extremum, found by brentq on y. On the
  monotone pieces the time above T_u is a closed form (closed valve) or a bracketed root (open).

Per trajectory, over the window [burn_in, t_end]:

* ``starts_per_day``, ``stops_per_day``, ``stage_changes_per_day``: stage starts (each stage is
  one compressor: every start is a compressor start), stops, and both, per 86 400 s;
* ``mean_stages``: time-mean of the running stages; ``share_stages_s``: share of time with s
  stages running (s = 0..K);
* ``pressure_mean_bar``, ``pressure_p99_bar``, ``pressure_max_bar``: the suction pressure's
  time mean, 99th percentile (time-weighted) and maximum;
* ``valve_cycles_per_hour``: valve openings per case per hour, mean over cases, and
  ``valve_cycles_per_hour_i`` per case;
* ``temperature_mean_c``: time-mean case temperature (mean over cases; ``temperature_mean_c_i``
  per case); ``share_above_t_u``: share of time a case is above its cut-in temperature T_u
  (mean over cases; ``share_above_t_u_i`` per case); ``temperature_max_c``: the largest case
  temperature;
* synchronization, exact from the valve modes: ``duty`` (mean share of time a valve is open),
  ``share_all_open`` (share of time every valve is open), ``chi`` (Golomb-Rinzel index,
  chi^2 = Var_t[n] / (N sum_i p_i (1 - p_i)), n the open valves, p_i the duties) and
  ``coincidence`` (E_t[n (n - 1)] over its value for independent valves with the same duties:
  1 independent, 1 / p all together), the definitions of the orbit-free measures of
  :mod:`refsync.analysis.sync`.

Plants without a rack: ``starts_per_day``, ``stops_per_day``, ``stage_changes_per_day`` and
``mean_stages`` are NaN (null in JSON) and there are no ``share_stages_s`` keys; everything else
is the same.

Ensemble: the mean over trajectories and the 95 % interval of
:func:`refsync.analysis.prevalence.confidence_interval` (Student-t by default, trajectories
independent), keys ``<name>``, ``<name>_ci_low``, ``<name>_ci_high``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import validation as v
from ..model.parameters import Plant
from ..noise.thickening import NoiseSpec
from ..results.io import json_ready
from .prevalence import CI_METHODS, confidence_interval
from .roots import brentq

if TYPE_CHECKING:  # pandas takes 0.35 to 0.5 s to import: loaded where a table is built
    import pandas as pd


BATCH = 256  # trajectories simulated at once (as refsync.analysis.prevalence)
DAY_S = 86400.0
HOUR_S = 3600.0
PERCENTILE = 0.99
COMPRESSOR_METRICS = ("starts_per_day", "stops_per_day", "stage_changes_per_day", "mean_stages")
SHARES = ("share_above_t_u",)
# The per-trajectory values a sweep can report (``refsync sweep --metric NAME``): the sweep's
# f, ci_low, ci_high are then that value's ensemble mean and 95 % interval.
SWEEP_METRICS = ("starts_per_day", "stage_changes_per_day", "mean_stages", "pressure_mean_bar",
                 "pressure_p99_bar", "pressure_max_bar", "valve_cycles_per_hour",
                 "temperature_mean_c", "share_above_t_u", "temperature_max_c", "chi",
                 "share_all_open")  # shares in [0, 1] (their intervals are clipped to it)


def _exprel(x):
    """scipy.special.exprel, imported when first needed: a sweep imports this module for
    its metric names (``SWEEP_METRICS``) before its chunks start, and scipy.special takes
    0.2 s to import there, with the second core idle; a prevalence chunk imports it at its
    end (the confidence interval), while the other chunk's kernel runs."""
    from scipy.special import exprel
    return exprel(x)


def _phi(r, t):
    """(1 - e^{-r t}) / r, t at r = 0 (elementwise, r >= 0)."""
    return t * _exprel(-r * t)


def _psi(k, r, t):
    """int_0^t e^{-k (t - u)} e^{-r u} du, stable for k ~ r."""
    lo = np.minimum(k, r)
    return np.exp(-lo * t) * t * _exprel(-np.abs(k - r) * t)


class _Intervals:
    """The intervals between events of one trajectory: start state, mode, length."""

    def __init__(self, arr, t_start, T0, P0, delta, alpha, beta_s, stages, length):
        self.arr = arr
        self.t = t_start                    # (M,) s
        self.T0 = T0                        # (M, N) degrees C
        self.P0 = P0                        # (M,) bar
        self.delta = delta                  # (M, N) 0/1
        self.alpha = alpha                  # (M,) 1/s
        self.B = beta_s + delta @ arr["m"]  # (M,) bar/s
        self.stages = stages                # (M,) or None
        self.length = length                # (M,) s
        self.k = np.where(delta == 1, arr["k"], arr["a"])
        self.g = np.where(delta == 1, arr["g"], 0.0)
        self.f = np.where(delta == 1, arr["f"], arr["b"])

    def pressure(self, rows, s):
        al = self.alpha[rows]
        return self.P0[rows] * np.exp(-al * s) + self.B[rows] * _phi(al, s)

    def temperature(self, rows, cases, s):
        """T of ``cases`` on ``rows`` after s seconds (arrays broadcast together)."""
        k, g, f = self.k[rows, cases], self.g[rows, cases], self.f[rows, cases]
        al, B, P0 = self.alpha[rows], self.B[rows], self.P0[rows]
        T0 = self.T0[rows, cases]
        with np.errstate(invalid="ignore", divide="ignore"):
            chi = np.where(al > 0, (_phi(k, s) - _psi(k, al, s)) / np.where(al > 0, al, 1.0),
                           (s - _phi(k, s)) / k)
        return T0 * np.exp(-k * s) + f * _phi(k, s) + g * (P0 * _psi(k, al, s) + B * chi)

    def rate(self, rows, cases, s):
        T = self.temperature(rows, cases, s)
        return -self.k[rows, cases] * T + self.g[rows, cases] * self.pressure(rows, s) + \
            self.f[rows, cases]


def trajectory_costs(plant: Plant, events: pd.DataFrame, init, t_end: float, *,
                     init_valves=None, init_stages: int | None = None, t0: float = 0.0,
                     burn_in: float = 0.0) -> dict:
    """The costs of one trajectory from its event record.

    Parameters
    ----------
    plant : the plant simulated.
    events : the trajectory's events (columns t, j, case, valve, T_1..T_N, P and, with a
        rack, stages), in the layout of ``SimulationResult.events``.
    init : initial state T_1..T_N (degrees C), P (bar) at t0.
    t_end : s, end of the horizon.
    init_valves : valves at t0 (default all closed); ``init_stages`` stages running at t0
        (default ``plant.compressor.start_stages``).
    burn_in : s, count only [burn_in, t_end].

    Returns
    -------
    dict of the per-trajectory values named in the module docstring.
    """
    N = plant.n_cases
    arr = plant.as_arrays()
    rack = plant.compressor
    ev = events.sort_values("j", kind="stable") if len(events) else events
    missing = [c for c in [f"T_{i}" for i in range(1, N + 1)] + ["P"] if c not in ev.columns]
    if missing:
        v.fail("argument events", missing, "events with the states (record_states=True)",
               "missing columns")
    M = len(ev) + 1
    t_ev = ev["t"].to_numpy(float)
    case = ev["case"].to_numpy(int)
    valve = ev["valve"].to_numpy(int)
    X = ev[[f"T_{i}" for i in range(1, N + 1)] + ["P"]].to_numpy(float)
    init = np.asarray(init, dtype=float).reshape(-1)
    d0 = np.zeros(N, dtype=int) if init_valves is None else np.asarray(init_valves, int).reshape(-1)
    # Valves after each event: the initial ones, then each valve row sets its case's valve.
    delta = np.empty((M, N), dtype=int)
    delta[0] = d0
    is_valve = case >= 1
    for r in range(1, M):
        delta[r] = delta[r - 1]
        if is_valve[r - 1]:
            delta[r, case[r - 1] - 1] = valve[r - 1]
    if rack is not None:
        s0 = rack.start_stages if init_stages is None else int(init_stages)
        stages = np.r_[s0, ev["stages"].to_numpy(int)] if "stages" in ev else None
        if stages is None:
            v.fail("argument events", "no 'stages' column", "the events of a plant with a rack")
        alpha = stages * rack.alpha_stage
        beta_s = rack.beta_0 + stages * rack.beta_stage
    else:
        stages = None
        alpha = np.full(M, plant.alpha)
        beta_s = np.full(M, plant.beta)
    t_start = np.r_[t0, t_ev]
    t_stop = np.r_[t_ev, t_end]
    start_x = np.vstack([init[None, :], X]) if len(ev) else init[None, :]
    iv = _Intervals(arr, t_start, start_x[:, :N], start_x[:, N], delta, alpha, beta_s, stages,
                    t_stop - t_start)
    # Clip to the window [burn_in, t_end]: drop whole intervals before it, move the start of
    # the one containing it by the closed form.
    keep = t_stop > burn_in
    first = int(np.argmax(keep))
    rows = np.arange(first, M)
    iv = _restrict(iv, rows)
    if iv.t[0] < burn_in:
        s = burn_in - iv.t[0]
        cases = np.arange(N)
        iv.T0[0] = iv.temperature(np.zeros(N, int), cases, s)
        iv.P0[0] = iv.pressure(np.array([0]), s)[0]
        iv.t[0] = burn_in
        iv.length[0] -= s
    window = t_end - burn_in
    # End states of every interval: the next interval's start, the closed form for the last.
    cases = np.arange(N)
    T1 = np.vstack([iv.T0[1:], iv.temperature(np.full(N, len(iv.t) - 1), cases, iv.length[-1])])
    P1 = np.r_[iv.P0[1:], iv.pressure(np.array([len(iv.t) - 1]), iv.length[-1])]

    out = {}
    in_window = t_ev >= burn_in
    if rack is not None:
        st = (case == 0) & in_window
        starts = int(np.sum(st & (valve == 1)))
        stops = int(np.sum(st & (valve == 0)))
        out["starts_per_day"] = starts * DAY_S / window
        out["stops_per_day"] = stops * DAY_S / window
        out["stage_changes_per_day"] = (starts + stops) * DAY_S / window
        out["mean_stages"] = float(np.sum(iv.stages * iv.length) / window)
        for s in range(rack.stages + 1):
            out[f"share_stages_{s}"] = float(np.sum(iv.length[iv.stages == s]) / window)
    else:
        for key in COMPRESSOR_METRICS:
            out[key] = math.nan

    # Pressure: exact mean, maximum at the ends, percentile from the closed-form share.
    al, B, L = iv.alpha, iv.B, iv.length
    with np.errstate(invalid="ignore", divide="ignore"):
        int_P = np.where(al > 0, (B * L - (P1 - iv.P0)) / np.where(al > 0, al, 1.0),
                         iv.P0 * L + 0.5 * B * L * L)
    out["pressure_mean_bar"] = float(np.sum(int_P) / window)
    p_hi = float(max(iv.P0.max(), P1.max()))
    p_lo = float(min(iv.P0.min(), P1.min()))
    out["pressure_max_bar"] = p_hi
    out["pressure_p99_bar"] = _pressure_percentile(iv, P1, PERCENTILE, p_lo, p_hi, window)

    # Temperatures.
    int_T = (iv.f * L[:, None] + iv.g * int_P[:, None] - (T1 - iv.T0)) / iv.k
    mean_T = np.sum(int_T, axis=0) / window
    above, t_max = _temperature_excursions(iv, T1, P1, arr["T_u"])
    openings = np.array([np.sum(is_valve & in_window & (case == i + 1) & (valve == 1))
                         for i in range(N)])
    cycles = openings * HOUR_S / window
    out["valve_cycles_per_hour"] = float(np.mean(cycles))
    out["temperature_mean_c"] = float(np.mean(mean_T))
    out["share_above_t_u"] = float(np.mean(above / window))
    out["temperature_max_c"] = float(np.max(t_max))
    # Synchronization, exactly from the valve modes of the intervals (the definitions of the
    # orbit-free measures of refsync.analysis.sync: chi, coincidence).
    n_open = iv.delta.sum(axis=1)
    duty = (iv.delta * L[:, None]).sum(axis=0) / window
    mean_n = float(np.sum(n_open * L) / window)
    second_n = float(np.sum(n_open * n_open * L) / window)
    var_n = max(second_n - mean_n * mean_n, 0.0)
    den = N * float(np.sum(duty * (1.0 - duty)))
    chance = float(np.sum(duty) ** 2 - np.sum(duty * duty))
    out["duty"] = float(np.mean(duty))
    out["share_all_open"] = float(np.sum(L[n_open == N]) / window)
    out["chi"] = math.sqrt(min(var_n / den, 1.0)) if den > 1e-12 else math.nan
    out["coincidence"] = (second_n - mean_n) / chance if chance > 1e-12 else math.nan
    for i in range(N):
        out[f"valve_cycles_per_hour_{i + 1}"] = float(cycles[i])
        out[f"temperature_mean_c_{i + 1}"] = float(mean_T[i])
        out[f"share_above_t_u_{i + 1}"] = float(above[i] / window)
    return out


def _restrict(iv: _Intervals, rows) -> _Intervals:
    new = object.__new__(_Intervals)
    new.arr = iv.arr
    for name in ("t", "T0", "P0", "delta", "alpha", "B", "length", "k", "g", "f"):
        setattr(new, name, np.array(getattr(iv, name)[rows], dtype=float))
    new.stages = None if iv.stages is None else iv.stages[rows]
    return new


def _time_above_pressure(iv: _Intervals, P1, level) -> float:
    """Total time (s) with P > level: P is monotone on each interval."""
    P0, al, B, L = iv.P0, iv.alpha, iv.B, iv.length
    a0, a1 = P0 > level, P1 > level
    total = float(np.sum(L[a0 & a1]))
    cross = a0 != a1
    if cross.any():
        p0, b, a, ln = P0[cross], B[cross], al[cross], L[cross]
        with np.errstate(invalid="ignore", divide="ignore"):
            pinf = np.where(a > 0, b / np.where(a > 0, a, 1.0), 0.0)
            tau = np.where(a > 0, -np.log((level - pinf) / (p0 - pinf)) / np.where(a > 0, a, 1.0),
                           (level - p0) / b)
        tau = np.clip(np.nan_to_num(tau, nan=0.0), 0.0, ln)
        total += float(np.sum(np.where(a0[cross], tau, ln - tau)))
    return total


def _pressure_percentile(iv, P1, q, p_lo, p_hi, window) -> float:
    """The level exceeded a share 1 - q of the time."""
    if p_hi <= p_lo:
        return p_hi
    share = lambda level: _time_above_pressure(iv, P1, level) / window - (1.0 - q)  # noqa: E731
    if share(p_lo) <= 0:
        return p_lo
    return float(brentq(share, p_lo, p_hi, xtol=1e-12, rtol=1e-12, maxiter=200))


def _temperature_excursions(iv: _Intervals, T1, P1, T_u):
    """Per case: time (s) above T_u and the maximum temperature, exactly."""
    M, N = iv.T0.shape
    above = np.zeros(N)
    t_max = np.maximum(iv.T0.max(axis=0), T1.max(axis=0))
    # Interior maxima: open valves whose rate goes from > 0 to < 0.
    y0 = -iv.k * iv.T0 + iv.g * iv.P0[:, None] + iv.f
    y1 = -iv.k * T1 + iv.g * P1[:, None] + iv.f
    peak_t = np.full((M, N), np.nan)
    rr, cc = np.nonzero((iv.delta == 1) & (y0 > 0) & (y1 < 0))
    for r, c in zip(rr, cc):
        s = brentq(lambda x: float(iv.rate(np.array([r]), np.array([c]), np.array(x))[0]),
                   0.0, iv.length[r], xtol=1e-13, rtol=1e-14, maxiter=200)
        peak_t[r, c] = s
        t_max[c] = max(t_max[c], float(iv.temperature(np.array([r]), np.array([c]),
                                                      np.array(s))[0]))
    hot0, hot1 = iv.T0 > T_u, T1 > T_u
    both = hot0 & hot1 & np.isnan(peak_t)
    above += np.sum(np.where(both, iv.length[:, None], 0.0), axis=0)
    rr, cc = np.nonzero(((hot0 != hot1) | ~np.isnan(peak_t)) & ~both)
    for r, c in zip(rr, cc):
        above[c] += _interval_time_above(iv, r, c, T_u[c], T1[r, c], peak_t[r, c])
    return above, t_max


def _interval_time_above(iv, r, c, level, T_end, s_peak) -> float:
    L = iv.length[r]
    T = lambda s: float(iv.temperature(np.array([r]), np.array([c]), np.array(s))[0])  # noqa: E731
    pieces = [(0.0, L)] if np.isnan(s_peak) else [(0.0, s_peak), (s_peak, L)]
    total = 0.0
    for a, b in pieces:
        Ta = iv.T0[r, c] if a == 0.0 else T(a)
        Tb = T_end if b == L else T(b)
        if Ta > level and Tb > level:
            total += b - a
        elif (Ta > level) != (Tb > level):
            if iv.delta[r, c] == 0:  # closed: T = b/a + (T0 - b/a) e^{-a s}, closed form
                k, f = iv.k[r, c], iv.f[r, c]
                tinf = f / k
                s = -math.log((level - tinf) / (iv.T0[r, c] - tinf)) / k
                s = min(max(s, a), b)
            else:
                s = brentq(lambda x: T(x) - level, a, b, xtol=1e-12, rtol=1e-14, maxiter=200)
            total += (b - s) if Tb > level else (s - a)
    return total


@dataclass
class CostsResult:
    """Costs at one noise level: per-trajectory values and ensemble means with intervals.

    Attributes
    ----------
    epsilon : degrees C, noise half-width (float, or one per case).
    per_trajectory : DataFrame, one row per trajectory, one column per value (see the module
        docstring for names and units).
    summary : dict: for every column ``name``, its mean and ``name_ci_low``, ``name_ci_high``.
    n, t_end, burn_in, seed, clock, method, ci_method, confidence, preset, init: the run.
    provenance : plant parameters (``plant.to_dict()``, with the rack), package version.
    """

    epsilon: float | list
    per_trajectory: pd.DataFrame
    summary: dict
    n: int
    t_end: float
    burn_in: float
    seed: int
    clock: str
    method: str
    ci_method: str
    confidence: float
    preset: str
    has_rack: bool
    init: list = field(default_factory=list)
    provenance: dict = field(default_factory=dict)
    wall_seconds: float = 0.0

    def to_dict(self, per_trajectory: bool = False) -> dict:
        """JSON-ready: the run, then every value's mean and interval (NaN as None)."""
        d = {"epsilon": self.epsilon, "n": self.n, "t_end": self.t_end, "burn_in": self.burn_in,
             "seed": self.seed, "clock": self.clock, "method": self.method,
             "ci_method": self.ci_method, "confidence": self.confidence, "preset": self.preset,
             "rack": self.has_rack, "init": list(self.init)}
        d.update(self.summary)
        d["wall_seconds"] = self.wall_seconds
        if per_trajectory:
            d["per_trajectory"] = self.per_trajectory.to_dict(orient="list")
        return json_ready(d)

    def to_pandas(self) -> pd.DataFrame:
        """The per-trajectory values (index ``trajectory``), provenance in ``attrs``."""
        df = self.per_trajectory.copy()
        df.attrs.update({"epsilon": self.epsilon, "provenance": self.provenance})
        return df

    def to_xarray(self):
        """Dataset over ``trajectory``: scalar values as variables; the per-case values as
        variables over ``case`` and the stage shares over ``stages``; the means and
        intervals in the attributes."""
        import xarray as xr

        from ..simulation import json_attr
        df = self.per_trajectory
        N = self.provenance.get("n_cases", 0)
        data = {}
        per_case = ("valve_cycles_per_hour", "temperature_mean_c", "share_above_t_u")
        for name in per_case:
            cols = [f"{name}_{i}" for i in range(1, N + 1)]
            data[f"{name}_case"] = (("trajectory", "case"), df[cols].to_numpy())
        coords = {"trajectory": df.index.to_numpy(), "case": np.arange(1, N + 1)}
        share_cols = [c for c in df.columns if c.startswith("share_stages_")]
        if share_cols:
            data["share_stages"] = (("trajectory", "stages"), df[share_cols].to_numpy())
            coords["stages"] = np.arange(len(share_cols))
        skip = set(share_cols) | {f"{n}_{i}" for n in per_case for i in range(1, N + 1)}
        for col in df.columns:
            if col not in skip:
                data[col] = (("trajectory",), df[col].to_numpy(float))
        ds = xr.Dataset(data, coords=coords)
        attrs = {k: json_attr(x) for k, x in self.to_dict().items() if x is not None}
        attrs["provenance"] = json_attr(self.provenance)
        ds.attrs.update(attrs)
        return ds


def summarize(values: pd.DataFrame, ci_method: str = "t", confidence: float = 0.95,
              seed: int = 0) -> dict:
    """Mean and interval of every column (NaN columns give None)."""
    out = {}
    for col in values.columns:
        x = values[col].to_numpy(float)
        if not np.isfinite(x).any():
            out[col] = out[f"{col}_ci_low"] = out[f"{col}_ci_high"] = math.nan
            continue
        upper = 1.0 if col.startswith(("share_", "duty", "chi")) else None
        # confidence_interval clips below at 0: shift signed values (temperatures) so the
        # clip cannot act (the t and BCa intervals are translation-equivariant).
        shift = 0.0
        if col.startswith("temperature"):
            fin = x[np.isfinite(x)]
            shift = float(fin.min()) - 10.0 * float(np.ptp(fin)) - 1.0
        mean, lo, hi = confidence_interval(x - shift, ci_method, confidence, upper, seed)
        out[col], out[f"{col}_ci_low"], out[f"{col}_ci_high"] = mean + shift, lo + shift, hi + shift
    return out


def default_init(plant: Plant) -> list[float]:
    """The start without ``init``: without a rack the one ``refsync prevalence`` uses
    (:func:`refsync.analysis.prevalence.default_start`: the synchronized orbit's cut-out state
    where a stable one exists, else temperatures spread over each band); with a rack every
    case at T_l, valves closed, P = p_off."""
    if plant.compressor is None:
        from .prevalence import default_start
        return default_start(plant)[0]
    return [float(c.T_l) for c in plant.cases] + [float(plant.compressor.p_off)]


def estimate_costs(plant: Plant, noise=None, n: int = 10, t_end: float = 1e5, seed: int = 1,
                   init=None, burn_in: float = 0.0, threads: int | None = None, *,
                   ci_method: str = "t", confidence: float = 0.95, seed_offset: int = 0
                   ) -> CostsResult:
    """Simulate ``n`` trajectories and compute their costs.

    Parameters
    ----------
    plant : the plant (with or without a rack).
    noise : a :class:`~refsync.noise.thickening.NoiseSpec` or eps (degrees C, distance clock);
        default none.
    n : trajectories; ``t_end`` s horizon; ``burn_in`` s start of the counted window.
    seed : seed of the random streams (trajectory r uses child seed_offset + r).
    init : initial state (default :func:`default_init`).
    threads : kernel threads.
    ci_method, confidence : the interval (see :func:`summarize`).
    """
    from ..simulation import simulate
    started = time.perf_counter()
    plant = plant.validated()
    if noise is None or isinstance(noise, (int, float)):
        noise = NoiseSpec(epsilon=float(noise or 0.0))
    noise = noise.validated(plant)
    n = v.as_int(n, "argument n", 1, 10_000_000)
    t_end = v.in_range(t_end, "argument t_end", 0.0, 1e15, lo_open=True)
    burn_in = v.in_range(burn_in, "argument burn_in", 0.0, t_end, hi_open=True)
    ci_method = v.choice(ci_method, "argument ci_method", CI_METHODS)
    init = default_init(plant) if init is None else list(np.asarray(init, float).reshape(-1))
    rows, prov = [], {}
    for lo in range(0, n, BATCH):  # bounded event tables; trajectory r keeps its stream
        m = min(BATCH, n - lo)
        run = simulate(plant, t_end, [init], noise=noise, n=m, seed=seed, threads=threads,
                       seed_offset=seed_offset + lo, progress=False)
        if plant.compressor is not None and "stages" not in run.events.columns:
            from ..errors import SimulationError
            raise SimulationError("the simulation kernels of this build ignore the compressor "
                                  "rack (no 'stages' in the events); costs of a rack need them")
        groups = dict(tuple(run.events.groupby("trajectory", sort=True)))
        empty = run.events.iloc[:0]
        init_stages = getattr(run, "init_stages", None)
        rows += [trajectory_costs(plant, groups.get(r, empty), run.init[r], t_end,
                                  init_valves=run.init_valves[r], burn_in=burn_in,
                                  init_stages=None if init_stages is None else int(init_stages[r]))
                 for r in range(m)]
        prov = prov or dict(run.provenance)
    prov["n"] = n
    import pandas as pd
    values = pd.DataFrame(rows, index=pd.RangeIndex(n, name="trajectory"))
    eps = noise.eps_array(plant)
    return CostsResult(
        epsilon=float(eps[0]) if np.all(eps == eps[0]) else eps.tolist(), per_trajectory=values,
        summary=summarize(values, ci_method, confidence, seed), n=n, t_end=t_end,
        burn_in=burn_in, seed=seed, clock=noise.clock, method=noise.method, ci_method=ci_method,
        confidence=confidence, preset=plant.name, has_rack=plant.compressor is not None,
        init=[float(x) for x in init], provenance=prov,
        wall_seconds=time.perf_counter() - started)


def costs_curve(plant: Plant, epsilons, clock: str = "distance", n: int = 10,
                t_end: float = 1e5, seed: int = 1, init=None, burn_in: float = 0.0,
                threads: int | None = None, *, method: str = "exact", dt: float | None = None,
                ci_method: str = "t", source: str = "argument epsilons") -> list[CostsResult]:
    """:func:`estimate_costs` on a grid of eps (degrees C, increasing) with the same seed at
    every eps (common random numbers, as :func:`refsync.analysis.prevalence.prevalence_curve`)."""
    from .prevalence import validate_epsilons
    plant = plant.validated()
    eps = validate_epsilons(epsilons, plant, source)
    if init is None:
        init = default_init(plant)
    return [estimate_costs(plant, NoiseSpec(epsilon=e, clock=clock, method=method, dt=dt), n=n,
                           t_end=t_end, seed=seed, init=init, burn_in=burn_in, threads=threads,
                           ci_method=ci_method) for e in eps]
