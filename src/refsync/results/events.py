"""Layouts of the event record, and every case's state recovered from the narrow one.

Two layouts of :attr:`SimulationResult.events` (one row per switching):

``wide``
    ``trajectory, t, j, case, valve, T_1 ... T_N, P``: every case's temperature (degrees C)
    and P (bar) at every switching, as the kernel records them. Its size grows as N x events.
``narrow``
    ``trajectory, t, j, case, valve, T, P``: ``T`` is the temperature (degrees C) of the
    switching case only, ``P`` the suction pressure (bar). Its size grows as the events only.
    Any further integer column (such as a compressor rack's ``stages``) is carried through
    unchanged; rows with ``case = 0`` (not a display case's switching) have ``T = NaN``.

``auto`` picks ``wide`` for at most :data:`WIDE_MAX_CASES` cases and ``narrow`` above. The
narrow record loses nothing: :func:`state_at` recovers every case's temperature, P and valves
(and, with a compressor rack, the running stages) at any time from it, the initial state and
the plant, by the closed-form flows of each mode.

How the narrow columns are computed: the kernel runs without recording states (its buffers
then hold t, j, case and valve only, O(events) memory), and :func:`add_switching_state`
replays each trajectory's switchings in order with the closed forms. Between switchings
(valves fixed, n open valves with rates m_i)::

    P(s)  = Pinf + (P0 - Pinf) exp(-alpha s),            Pinf = (beta + sum_i m_i delta_i) / alpha
    closed case: T(s) = b/a + (T0 - b/a) exp(-a s)
    open case:   T(s) = exp(-k s) T0 + f (1 - exp(-k s)) / k + g Z_k(s),
                 Z_k(s) = int_0^s exp(-k (s - u)) P(u) du          (k = a + c, g = d, f = b + e)

so one running scalar Z per distinct open-valve rate k (one for identical cases) is updated at
each switching, and a case's temperature is needed only at its own switching: the replay
costs O(events x distinct k), not O(N x events). Its values agree with the kernel's own
recorded states to about 1e-12 (``tests/test_events_layout.py`` checks 1e-9).

With a compressor rack (issue 10) the manifold's (alpha, beta) are those of the stages
running, which the record's ``stages`` column gives after every row (a stage change is a row
with ``case = 0``), starting from the run's initial stages. With no stage running alpha = 0
and P rises linearly, P(s) = P0 + c s with c = beta(0) + sum_i m_i delta_i, so that
``Z_k(s) = exp(-k s) Z_k(0) + P0 (1 - exp(-k s)) / k + c chi(k, s)`` with
``chi(k, s) = int_0^s exp(-k (s - u)) u du`` (the alpha -> 0 limit of the general form, the
same as ``kernels/rack.py``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import math

import numpy as np

from .. import validation as v

if TYPE_CHECKING:  # pandas takes 0.35 to 0.5 s to import: loaded where a table is built
    import pandas as pd

LAYOUTS = ("auto", "wide", "narrow")
WIDE_MAX_CASES = 16  # "auto" writes the wide layout up to this many cases
BASE_COLUMNS = ["trajectory", "t", "j", "case", "valve"]


def resolve_layout(layout: str, n_cases: int, source: str = "argument layout",
                   rack: bool = False) -> str:
    """``wide`` or ``narrow`` for ``layout`` in :data:`LAYOUTS` and a plant of ``n_cases``
    (``rack``: whether it has a compressor rack; both layouts support it)."""
    layout = v.choice(layout, source, LAYOUTS)
    if layout == "auto":
        return "wide" if n_cases <= WIDE_MAX_CASES else "narrow"
    return layout


def layout_of(events: pd.DataFrame) -> str:
    """``narrow`` when the table has a ``T`` column, else ``wide``."""
    return "narrow" if "T" in events.columns else "wide"


class _Coefficients:
    """Per-case plain arrays of a plant (from a Plant or a provenance dict), and the manifold's
    (alpha 1/s, beta bar/s) per number of running stages (one row without a rack)."""

    def __init__(self, plant):
        from ..model.compressor import Compressor
        if isinstance(plant, dict):
            cases = plant["cases"]
            get = lambda key: np.array([float(c[key]) for c in cases])  # noqa: E731
            self.alpha, self.beta = float(plant["alpha"]), float(plant["beta"])
            rack = plant.get("compressor")
            rack = Compressor(**rack) if rack is not None else None
        else:
            cases = plant.cases
            get = lambda key: np.array([float(getattr(c, key)) for c in cases])  # noqa: E731
            self.alpha, self.beta = float(plant.alpha), float(plant.beta)
            rack = plant.compressor
        self.rack = rack
        if rack is None:
            self.stage_alpha, self.stage_beta = [self.alpha], [self.beta]
        else:
            self.stage_alpha = [float(rack.alpha(i)) for i in range(rack.stages + 1)]
            self.stage_beta = [float(rack.beta(i)) for i in range(rack.stages + 1)]
        self.a, self.b, self.m = get("a"), get("b"), get("m")
        self.k = self.a + get("c")
        self.g = get("d")
        self.f = self.b + get("e")
        self.N = len(self.a)
        self.k_values, self.group = np.unique(self.k, return_inverse=True)
        self.group = self.group.astype(np.int64)


def _lin_int(k: float, s: float) -> float:
    """chi(k, s) = int_0^s exp(-k (s - u)) u du = (s - (1 - exp(-k s)) / k) / k, by its series
    for small k s (no cancellation; as ``kernels/rack.lin_int``)."""
    x = k * s
    if abs(x) < 0.1:
        term = acc = 0.5
        for n in range(3, 15):
            term *= -x / n
            acc += term
        return s * s * acc
    return (s - (-math.expm1(-x)) / k) / k


def _segment_linear(c: float, P0: float, k, s: float):
    """No stage running (alpha = 0): P(s) = P0 + c s and the weights of Z as in
    :func:`_segment` (k a float or an array)."""
    ks = np.atleast_1d(np.asarray(k, dtype=float))
    ek = np.exp(-ks * s)
    w = np.array([P0 * (-math.expm1(-kk * s)) / kk + c * _lin_int(kk, s) for kk in ks])
    if np.ndim(k) == 0:
        return P0 + c * s, float(ek[0]), float(w[0])
    return P0 + c * s, ek, w


def _segment(alpha: float, Pinf: float, P0: float, k: np.ndarray, s: float):
    """P(s) and the increment weights of Z over one segment of length s (seconds):
    Z(s) = exp(-k s) Z(0) + w, with w = int_0^s exp(-k (s - u)) P(u) du."""
    ek = np.exp(-k * s)
    ea = math.exp(-alpha * s)
    one_minus_ek = -np.expm1(-k * s)
    # (exp(-alpha s) - exp(-k s)) / (k - alpha), with its limit s exp(-k s) when k = alpha.
    dk = k - alpha
    with np.errstate(invalid="ignore", divide="ignore"):
        mixed = np.where(np.abs(dk * s) > 1e-8,
                         (ea - ek) / np.where(dk == 0, 1.0, dk),
                         s * ek * (1.0 + 0.5 * dk * s))
    w = Pinf * one_minus_ek / k + (P0 - Pinf) * mixed
    return Pinf + (P0 - Pinf) * ea, ek, w


def _segment_scalar(alpha: float, Pinf: float, P0: float, k: float, s: float):
    """:func:`_segment` for one k, in plain floats (the common case: identical k)."""
    ek = math.exp(-k * s)
    ea = math.exp(-alpha * s)
    dk = k - alpha
    mixed = (ea - ek) / dk if abs(dk * s) > 1e-8 else s * ek * (1.0 + 0.5 * dk * s)
    w = Pinf * (-math.expm1(-k * s)) / k + (P0 - Pinf) * mixed
    return Pinf + (P0 - Pinf) * ea, ek, w


class _Replay:
    """The state of one trajectory advanced switching by switching (see the module docstring)."""

    def __init__(self, coef: _Coefficients, x0, d0, t0: float, stages: int | None = None):
        self.c = coef
        N = coef.N
        self.t = float(t0)
        # running stages (the row of coef.stage_alpha; 0 without a rack)
        self.stage = 0 if coef.rack is None else int(
            coef.rack.start_stages if stages is None else stages)
        self.P = float(x0[N])
        self.valve = np.asarray(d0, dtype=np.int64).copy()
        self.msum = float(np.dot(coef.m, self.valve))
        self.Z = np.zeros(len(coef.k_values))
        self.k_single = float(coef.k_values[0]) if len(coef.k_values) == 1 else None
        # Each case: its temperature at its anchor time, and Z of its group there.
        self.T_ref = np.asarray(x0[:N], dtype=float).copy()
        self.t_ref = np.full(N, float(t0))
        self.Z_ref = np.zeros(N)

    def advance(self, t: float) -> None:
        s = t - self.t
        if s <= 0.0:
            return
        c = self.c
        alpha = c.stage_alpha[self.stage]
        forcing = c.stage_beta[self.stage] + self.msum
        if alpha == 0.0:  # no stage running: P rises linearly
            k = self.k_single if self.k_single is not None else c.k_values
            self.P, ek, w = _segment_linear(forcing, self.P, k, s)
            if self.k_single is not None:
                self.Z[0] = ek * self.Z[0] + w
            else:
                self.Z = ek * self.Z + w
            self.t = t
            return
        Pinf = forcing / alpha
        if self.k_single is not None:
            self.P, ek, w = _segment_scalar(alpha, Pinf, self.P, self.k_single, s)
            self.Z[0] = ek * self.Z[0] + w
        else:
            self.P, ek, w = _segment(alpha, Pinf, self.P, c.k_values, s)
            self.Z = ek * self.Z + w
        self.t = t

    def temperature(self, q: int) -> float:
        """Case q's temperature (degrees C) at the current time."""
        c = self.c
        s = self.t - self.t_ref[q]
        if not self.valve[q]:
            T_inf = c.b[q] / c.a[q]
            return T_inf + (self.T_ref[q] - T_inf) * math.exp(-c.a[q] * s)
        kq = c.k[q]
        ek = math.exp(-kq * s)
        gi = c.group[q]
        conv = self.Z[gi] - ek * self.Z_ref[q]
        return ek * self.T_ref[q] + c.f[q] * (-math.expm1(-kq * s)) / kq + c.g[q] * conv

    def switch(self, q: int, valve: int, T_q: float | None = None) -> float:
        """Case q switches to ``valve`` now; its temperature there (given, or computed)."""
        T_q = self.temperature(q) if T_q is None else float(T_q)
        self.msum += self.c.m[q] * (valve - self.valve[q])
        self.valve[q] = valve
        if not self.valve.any() or self.msum < 0.0:
            self.msum = 0.0  # rounding of the running sum when all valves close
        self.T_ref[q] = T_q
        self.t_ref[q] = self.t
        self.Z_ref[q] = self.Z[self.c.group[q]]
        return T_q

    def state(self) -> np.ndarray:
        return np.array([self.temperature(q) for q in range(self.c.N)] + [self.P])


def _initial_stage(coef: _Coefficients, init_stages, r: int):
    if coef.rack is None or init_stages is None:
        return None
    return int(np.ravel(init_stages)[r] if np.size(init_stages) > 1 else np.ravel(init_stages)[0])


def add_switching_state(events: pd.DataFrame, plant, init, init_valves, t0: float = 0.0,
                        init_stages=None) -> pd.DataFrame:
    """The narrow layout from a record without states: adds ``T`` (the switching case's
    temperature, degrees C) and ``P`` (bar) by replaying each trajectory with the closed forms.

    Parameters
    ----------
    events : ``trajectory, t, j, case, valve`` (and optional integer columns), sorted by
        trajectory and j.
    plant : the :class:`~refsync.model.parameters.Plant`, or its ``to_dict()``.
    init, init_valves : initial states (n, N + 1) and valves (n, N) of the trajectories.
    t0 : s, start of the horizon.
    init_stages : with a compressor rack, the stages running at t0 per trajectory (n,) (default
        the rack's ``start_stages``); the ``stages`` column gives them after every row.
    """
    coef = _Coefficients(plant)
    n_rows = len(events)
    T_col = np.full(n_rows, np.nan)
    P_col = np.empty(n_rows)
    tr = events["trajectory"].to_numpy(np.int64)
    t = events["t"].to_numpy(float)
    case = events["case"].to_numpy(np.int64)
    valve = events["valve"].to_numpy(np.int64)
    stages = events["stages"].to_numpy(np.int64) if "stages" in events.columns else None
    bounds = np.searchsorted(tr, np.arange(len(init) + 1)) if n_rows else []
    for r in range(len(init) if n_rows else 0):
        lo, hi = bounds[r], bounds[r + 1]
        if lo == hi:
            continue
        rep = _Replay(coef, init[r], init_valves[r], t0, _initial_stage(coef, init_stages, r))
        for e in range(lo, hi):
            rep.advance(t[e])
            if case[e] > 0:
                T_col[e] = rep.switch(case[e] - 1, valve[e])
            if stages is not None:
                rep.stage = int(stages[e])
            P_col[e] = rep.P
    out = events.drop(columns=[c for c in events.columns if c.startswith("T_") or c == "P"])
    out["T"] = T_col
    out["P"] = P_col
    return out


def narrow_from_wide(events: pd.DataFrame, n_cases: int) -> pd.DataFrame:
    """The narrow table of a wide one: ``T`` is the switching case's ``T_i`` (NaN where
    ``case`` = 0); every column other than ``T_1 .. T_N`` is kept."""
    T_cols = [f"T_{i}" for i in range(1, n_cases + 1)]
    case = events["case"].to_numpy(np.int64)
    X = events[T_cols].to_numpy(float) if len(events) else np.zeros((0, n_cases))
    T = np.full(len(events), np.nan)
    ok = case > 0
    T[ok] = X[np.nonzero(ok)[0], case[ok] - 1]
    keep = [c for c in events.columns if c not in T_cols and c != "P"]
    out = events[keep].copy()
    out["T"] = T
    out["P"] = events["P"].to_numpy(float)
    return out


def state_at(result, trajectory: int, t: float, plant=None):
    """Every case's state at time ``t`` (s) on one trajectory, from the event record.

    Works with either layout (the wide one is read for T and P at the switchings too). At a
    switching time the state is the one just after the switchings at that time.

    Parameters
    ----------
    result : a :class:`~refsync.results.simulation_result.SimulationResult` with events.
    trajectory : 0-based trajectory index.
    t : s, in [t0, t_end].
    plant : the plant (default: rebuilt from ``result.provenance["plant"]``).

    Returns
    -------
    (x, valves): x the array T_1 ... T_N (degrees C), P (bar); valves the 0/1 array (N,).
    """
    n = result.n_trajectories
    trajectory = v.as_int(trajectory, "argument trajectory", 0, n - 1)
    p = result.provenance
    t0, t_end = float(p.get("t0", 0.0)), float(p.get("t_end", math.inf))
    t = v.in_range(t, "argument t", t0, t_end)
    coef = _Coefficients(plant if plant is not None else p["plant"])
    ev = result.events_frame()
    ev = ev[ev["trajectory"].to_numpy() == trajectory]
    ev = ev[ev["t"].to_numpy(float) <= t]
    narrow = layout_of(ev) == "narrow"
    rep = _Replay(coef, result.init[trajectory], result.init_valves[trajectory], t0,
                  _initial_stage(coef, result.init_stages, trajectory))
    stages = ev["stages"].to_numpy(np.int64) if "stages" in ev.columns else None
    times = ev["t"].to_numpy(float)
    cases = ev["case"].to_numpy(np.int64)
    valves = ev["valve"].to_numpy(np.int64)
    P = ev["P"].to_numpy(float) if "P" in ev.columns else None
    if narrow:
        T_sw = ev["T"].to_numpy(float)
    elif len(ev):
        X = ev[[f"T_{i}" for i in range(1, coef.N + 1)]].to_numpy(float)
        T_sw = np.where(cases > 0, X[np.arange(len(ev)), np.maximum(cases, 1) - 1], np.nan)
    for e in range(len(ev)):
        rep.advance(times[e])
        if P is not None:
            rep.P = float(P[e])  # re-anchor on the recorded pressure
        if cases[e] > 0:
            rep.switch(cases[e] - 1, valves[e], T_sw[e] if P is not None else None)
        if stages is not None:
            rep.stage = int(stages[e])
    rep.advance(t)
    return rep.state(), rep.valve.astype(np.int8)


def to_layout(events: pd.DataFrame, layout: str, n_cases: int) -> pd.DataFrame:
    """Convert a wide table to ``layout`` (``wide`` returns it unchanged)."""
    if layout == "narrow" and layout_of(events) == "wide":
        return narrow_from_wide(events, n_cases)
    return events
