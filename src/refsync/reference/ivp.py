"""A straightforward reference: the refrigeration model integrated by scipy ``solve_ivp`` with
terminal events on the active facets, restarted after every switching.

It shares nothing with the closed-form kernel but the parameters: the right-hand side is the
paper's dT_i/dt = -a_i T_i + b_i - delta_i (c_i T_i - d_i P - e_i),
dP/dt = -alpha P + beta + sum_i m_i delta_i, written from :class:`CaseParameters` directly.

Simultaneous switchings follow the kernel's semantics: at a switching time every case whose
facet is reached (signed distance u >= -``U_TOL``) switches at that same instant, in increasing
case order, one jump each.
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
                 t0: float = 0.0) -> pd.DataFrame:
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

    Returns
    -------
    DataFrame with the columns of ``refsync.simulate(...).events``: trajectory (0), t, j,
    case (1-based), valve (the case's new delta), T_1 ... T_N, P. ``attrs["final"]`` holds
    the state at the end and ``attrs["final_valves"]`` the valves.
    """
    plant = plant.validated()
    t0 = v.as_float(t0, "argument t0")
    t_end = v.in_range(t_end, "t_end", t0, None, lo_open=True)
    x0, d0 = validate_init(plant, init if isinstance(init, str) else [np.ravel(init).tolist()],
                           valves)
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
