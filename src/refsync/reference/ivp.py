"""A straightforward reference: the refrigeration model integrated by scipy ``solve_ivp`` with
terminal events on the active facets, restarted after every switching.

It shares nothing with the closed-form kernel but the parameters: the right-hand side is the
paper's dT_i/dt = -a_i T_i + b_i - delta_i (c_i T_i - d_i P - e_i),
dP/dt = -alpha P + beta + sum_i m_i delta_i, written from :class:`CaseParameters` directly.

Simultaneous switchings follow the kernel's semantics: at a switching time every case whose
facet is reached (signed distance u >= -``U_TOL``) switches at that same instant, in increasing
case order, one jump each.

With a compressor rack (``plant.compressor``) the manifold equation is
dP/dt = -alpha(s) P + beta(s) + sum_i m_i delta_i with s stages running, and the neutral-zone
controller of ``docs/compressor.md`` is followed literally: a start is due when P >= p_on and
s < K, a stop when P <= p_off and s >= 1; a due change happens at once if at least
``min_step_s`` has passed since the last change (none before t0), else at the timer's expiry if
still due then. Integration stops at the crossings P = p_on (upwards) and P = p_off
(downwards) only while the timer has run out, and at the timer's expiry otherwise. At one
instant the rack acts first (a row with ``case = 0``, ``valve`` 1 for a start and 0 for a
stop), then the valves in case order; every row carries ``stages``, the stages running after it.

Remedies (``remedy``, :mod:`refsync.model.remedies`), followed literally:

* ``dither``: case i switches at T_u,i + o and T_l,i + o, with o the case's current band
  offset, taken in turn from ``band_offsets[i]`` (the first at t0, the next after each
  cut-out). The reference draws nothing: tests feed it the offsets of a kernel run.
* ``lockout``: a closed valve that reaches T_u at t with t < (last opening of another valve)
  + level waits (no row); a waiting valve's event is T = T_u + max_overshoot instead, and the
  integration also stops at its free time. At an instant valves are taken in case order and
  each opening locks the valves after it, so free valves open one at a time, level apart.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from .. import validation as v
from ..errors import SimulationError, ZenoError
from ..model.parameters import Plant
from ..simulation import validate_init

U_TOL = 1e-10  # degrees C: facets this close at a switching instant switch with it


def simulate_ivp(plant: Plant, t_end: float, init, valves=None, rtol: float = 1e-12,
                 atol: float = 1e-12, max_events: int | None = None, method: str = "DOP853",
                 t0: float = 0.0, stages: int | None = None, remedy=None,
                 band_offsets=None) -> pd.DataFrame:
    """Simulate one deterministic trajectory with ``solve_ivp`` and events.

    Parameters
    ----------
    plant : the plant.
    t_end : s, end of the horizon.
    init : T_1, ..., T_N (degrees C), P (bar).
    valves : initial valves (0/1 per case), default all closed.
    rtol, atol : tolerances of ``solve_ivp``.
    max_events : stop after this many switchings.
    method : ``solve_ivp`` method (default DOP853, the most accurate explicit one).
    t0 : s, initial time.
    stages : stages running at t0 with a rack (default ``plant.compressor.start_stages``).
    remedy : a :class:`refsync.model.remedies.Remedy` (dither or lockout), default none.
    band_offsets : dither only: per case, the sequence of band offsets (degrees C) of its
        cycles (module docstring).

    Returns
    -------
    DataFrame with the columns of ``refsync.simulate(...).events``: trajectory (0), t, j,
    case (1-based), valve (the case's new delta), T_1 ... T_N, P, and with a rack ``stages``.
    ``attrs["final"]`` holds the state at the end, ``attrs["final_valves"]`` the valves and,
    with a rack, ``attrs["final_stages"]`` the stages.
    """
    plant = plant.validated()
    t0 = v.as_float(t0, "argument t0")
    t_end = v.in_range(t_end, "t_end", t0, None, lo_open=True)
    x0, d0 = validate_init(plant, init if isinstance(init, str) else [np.ravel(init).tolist()],
                           valves)
    if remedy is not None:
        remedy = remedy.validated(plant)
        if remedy.kind == "dither" and (band_offsets is None or len(band_offsets) != plant.n_cases):
            v.fail("argument band_offsets", band_offsets, f"{plant.n_cases} sequences of "
                   "offsets (degrees C), one per case", "needed for dither")
    if plant.compressor is not None or remedy is not None:
        rack = plant.compressor
        s0 = 0 if rack is None else (rack.start_stages if stages is None else v.as_int(
            stages, "argument stages", 0, rack.stages))
        return _simulate_rack(plant, t0, t_end, x0[0], d0[0], s0, rtol, atol, max_events, method,
                              remedy, band_offsets)
    N = plant.n_cases
    get = lambda name: np.array([getattr(c, name) for c in plant.cases])  # noqa: E731
    a, b, c, d, e, m, T_l, T_u = (get(k) for k in ("a", "b", "c", "d", "e", "m", "T_l", "T_u"))
    alpha, beta = plant.alpha, plant.beta

    def rhs(t, y, delta):
        T, P = y[:N], y[N]
        dT = -a * T + b - delta * (c * T - d * P - e)
        return np.append(dT, -alpha * P + beta + m @ delta)

    def distance(i, y, delta):
        return T_l[i] - y[i] if delta[i] else y[i] - T_u[i]

    def event(i):
        f = lambda t, y, delta: distance(i, y, delta)  # noqa: E731
        f.terminal, f.direction = True, 1.0
        return f

    events = [event(i) for i in range(N)]
    t, y, delta = t0, x0[0].copy(), d0[0].astype(float)
    rows = []
    forced = None  # the case whose terminal event ended the last integration
    while True:
        # Switch every case whose facet is reached now, in case order (repeated for resets
        # that land on a facet; more than 2N + 2 jumps at one instant is a Zeno execution).
        at_instant = 0
        while max_events is None or len(rows) < max_events:
            reached = [i for i in range(N) if distance(i, y, delta) >= -U_TOL or i == forced]
            forced = None
            if not reached:
                break
            for i in reached:
                if max_events is not None and len(rows) >= max_events:
                    break
                delta[i] = 1.0 - delta[i]
                rows.append((t, len(rows) + 1, i + 1, int(delta[i]), *y))
            at_instant += len(reached)
            if at_instant > 2 * N + 2:
                raise ZenoError(f"solve_ivp reference: {at_instant} switchings at t = {t:.12g} s "
                                "(a Zeno execution); allowed: bands of positive width")
        if (max_events is not None and len(rows) >= max_events) or t >= t_end:
            break
        sol = solve_ivp(rhs, (t, t_end), y, method=method, rtol=rtol, atol=atol, args=(delta,),
                        events=events)
        if sol.status == -1:
            raise SimulationError(f"solve_ivp failed at t = {sol.t[-1]:.9g} s: {sol.message}")
        if sol.status == 0:  # reached t_end without a switching
            t, y = float(sol.t[-1]), sol.y[:, -1].copy()
            break
        hits = [(float(te[0]), i) for i, te in enumerate(sol.t_events) if len(te)]
        t, forced = min(hits)
        y = sol.y_events[forced][0].copy()
    cols = ["trajectory", "t", "j", "case", "valve"] + [f"T_{i}" for i in range(1, N + 1)] + ["P"]
    df = pd.DataFrame([(0, *r) for r in rows], columns=cols) if rows else pd.DataFrame(
        {col: pd.Series(dtype="float64") for col in cols})
    df = df.astype({"trajectory": "int64", "t": "float64", "j": "int64", "case": "int32",
                    "valve": "int8"})
    df.attrs["final"] = [float(x) for x in y]
    df.attrs["final_valves"] = [int(x) for x in delta]
    df.attrs["t_final"] = float(t)
    return df


def _simulate_rack(plant, t0, t_end, x0, d0, s0, rtol, atol, max_events, method, remedy=None,
                   band_offsets=None):
    """:func:`simulate_ivp` for a plant with a compressor rack or a remedy (see the module
    docstring); without a rack the manifold has the plant's fixed (alpha, beta)."""
    N = plant.n_cases
    rack = plant.compressor
    if rack is None:  # no controller: its thresholds are never live
        K, p_on, p_off, min_step = 0, np.inf, -np.inf, np.inf
        rack_alpha, rack_beta = (lambda s: plant.alpha), (lambda s: plant.beta)
    else:
        K, p_on, p_off, min_step = rack.stages, rack.p_on, rack.p_off, rack.min_step_s
        rack_alpha, rack_beta = rack.alpha, rack.beta
    get = lambda name: np.array([getattr(c, name) for c in plant.cases])  # noqa: E731
    a, b, c, d, e, m, T_l, T_u = (get(k) for k in ("a", "b", "c", "d", "e", "m", "T_l", "T_u"))
    kind = remedy.kind if remedy is not None else None
    offsets = [list(band_offsets[i]) for i in range(N)] if kind == "dither" else None
    cycle = [0] * N                       # dither: index of the current offset per case
    waiting = [False] * N                 # lockout: reached its cut-in, waits
    t_open = np.full(N, -np.inf)          # lockout: last opening per case
    over = T_u + (remedy.max_overshoot if kind == "lockout" else 0.0)

    def band(i):
        if offsets is None:
            return 0.0
        if cycle[i] >= len(offsets[i]):
            raise SimulationError(f"solve_ivp reference: band_offsets of case {i + 1} used up")
        return offsets[i][cycle[i]]

    def free_time(i):
        return max([t_open[j] for j in range(N) if j != i], default=-np.inf) + remedy.level

    def rhs(t, y, delta, al, be):
        T, P = y[:N], y[N]
        dT = -a * T + b - delta * (c * T - d * P - e)
        return np.append(dT, -al * P + be + m @ delta)

    def distance(i, y, delta):
        if delta[i]:
            return T_l[i] + band(i) - y[i]
        return y[i] - (over[i] if waiting[i] else T_u[i] + band(i))

    def valve_event(i):
        f = lambda t, y, delta, al, be: distance(i, y, delta)  # noqa: E731
        f.terminal, f.direction = True, 1.0
        return f

    def start_event(t, y, delta, al, be):  # P rises through p_on
        return y[N] - p_on

    def stop_event(t, y, delta, al, be):  # P falls through p_off
        return p_off - y[N]

    for f in (start_event, stop_event):
        f.terminal, f.direction = True, 1.0
    valve_events = [valve_event(i) for i in range(N)]

    t, y, delta, s = t0, np.array(x0, dtype=float), d0.astype(float), int(s0)
    t_last = -np.inf          # time of the last stage change (none before t0)
    rows = []
    forced, forced_rack = None, None
    full = lambda: max_events is not None and len(rows) >= max_events  # noqa: E731
    while True:
        # The rack first: one change at most per instant (the timer restarts with it).
        timer_out = t >= t_last + min_step
        P = y[N]
        if timer_out and not full():
            if s < K and (P >= p_on or forced_rack == "start"):
                s += 1
                t_last = t
                rows.append((t, len(rows) + 1, 0, 1, *y, s))
            elif s >= 1 and (P <= p_off or forced_rack == "stop"):
                s -= 1
                t_last = t
                rows.append((t, len(rows) + 1, 0, 0, *y, s))
        forced_rack = None
        at_instant = 0
        while not full():
            reached = [i for i in range(N) if distance(i, y, delta) >= -U_TOL or i == forced
                       or (waiting[i] and t >= free_time(i) - 1e-9)]
            at_forced = forced
            forced = None
            if not reached:
                break
            opened = 0
            for i in reached:
                if full():
                    break
                if kind == "lockout" and not delta[i]:
                    by_overshoot = waiting[i] and (y[i] >= over[i] - U_TOL or i == at_forced)
                    if not by_overshoot and t < free_time(i) - 1e-9:
                        waiting[i] = True  # locked out: it waits (no row)
                        continue
                    waiting[i] = False
                    t_open[i] = t
                delta[i] = 1.0 - delta[i]
                opened += 1
                if kind == "dither" and not delta[i]:
                    cycle[i] += 1
                rows.append((t, len(rows) + 1, i + 1, int(delta[i]), *y, s))
            if not opened:
                break
            at_instant += len(reached)
            if at_instant > 2 * N + 2:
                raise ZenoError(f"solve_ivp reference: {at_instant} switchings at t = {t:.12g} s "
                                "(a Zeno execution); allowed: bands of positive width")
        if full() or t >= t_end:
            break
        t_expire = t_last + min_step
        events = list(valve_events)
        if t >= t_expire:  # the timer has run out: the thresholds are live
            if s < K:
                events.append(start_event)
            if s >= 1:
                events.append(stop_event)
            t_stop = t_end
        else:
            t_stop = min(t_end, t_expire)
        t_free = min([free_time(i) for i in range(N) if waiting[i]], default=np.inf)
        t_stop = min(t_stop, t_free)
        sol = solve_ivp(rhs, (t, t_stop), y, method=method, rtol=rtol, atol=atol,
                        args=(delta, rack_alpha(s), rack_beta(s)), events=events)
        if sol.status == -1:
            raise SimulationError(f"solve_ivp failed at t = {sol.t[-1]:.9g} s: {sol.message}")
        if sol.status == 0:  # reached t_stop: the end, the timer's expiry or a free time
            t, y = t_stop, sol.y[:, -1].copy()
            if t >= t_end:
                break
            continue
        hits = [(float(te[0]), q) for q, te in enumerate(sol.t_events) if len(te)]
        t, q = min(hits)
        y = sol.y_events[q][0].copy()
        if q < N:
            forced = q
        else:
            forced_rack = "start" if events[q] is start_event else "stop"
    cols = (["trajectory", "t", "j", "case", "valve"] + [f"T_{i}" for i in range(1, N + 1)]
            + ["P", "stages"])
    df = pd.DataFrame([(0, *r) for r in rows], columns=cols) if rows else pd.DataFrame(
        {col: pd.Series(dtype="float64") for col in cols})
    df = df.astype({"trajectory": "int64", "t": "float64", "j": "int64", "case": "int32",
                    "valve": "int8", "stages": "int64"})
    if rack is None:
        df = df.drop(columns="stages")
    df.attrs["final"] = [float(x) for x in y]
    df.attrs["final_valves"] = [int(x) for x in delta]
    df.attrs["final_stages"] = int(s)
    df.attrs["t_final"] = float(t)
    return df
