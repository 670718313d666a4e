"""The refrigeration plant as an instance of the generic hybrid core (paper, Sec. 3).

State x = (T_1, ..., T_N, P) in degrees C and bar; modes delta in {0, 1}^N (tuples of valve
positions). In mode delta

    A_delta[i, i] = -(a_i + delta_i c_i),   A_delta[i, N] = delta_i d_i,   A_delta[N, N] = -alpha
    B_delta[i]    = b_i + delta_i e_i,       B_delta[N]    = beta + sum_i m_i delta_i

which is dT_i/dt = -a_i T_i + b_i - delta_i (c_i T_i - d_i P - e_i) and
dP/dt = -alpha P + beta + sum_i m_i delta_i. Case i has one active facet: T_i = T_u,i
(direction +1) while its valve is closed, T_i = T_l,i (direction -1) while it is open; the
reset flips delta_i (the paper's l(i, delta)) and keeps x. Facets are ordered by case, so
cases switching at the same instant do so in increasing case order, as in the kernel.

With a compressor rack (:func:`rack_system`) the state gains the controller's timer
tau (s since the last stage change, dtau/dt = 1) and the mode becomes (delta, s, armed): the
valves, the running stages and whether the timer has run out (tau >= min_step_s). In mode
(delta, s, armed) ``A[N, N] = -alpha(s)``, ``B[N] = beta(s) + sum_i m_i delta_i``. Facets, in
switching order (the rack before the valves at one instant):

* not armed: tau = min_step_s (direction +1), reset to armed (no event in the record);
* armed and s < K: P = p_on (direction +1), reset to (delta, s + 1, not armed), tau := 0;
* armed and s >= 1: P = p_off (direction -1), reset to (delta, s - 1, not armed), tau := 0;
* the valves' facets as above.

A facet already reached when a mode begins switches at once, so a change that came due while
the timer ran happens at its expiry if its condition still holds. At t0 no change has happened:
the initial mode is armed (tau = min_step_s). Known limitation: when the timer runs out at the
very instant of a valve switching, that valve switches before the rack's change of the same
instant (the kernels and the reference put the rack first); this needs the two events to
coincide exactly.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..hybrid import AffineMode, Facet, HybridSystem, HybridTrajectory, Reset, flip
from .parameters import Plant


def refrigeration_system(plant: Plant, validate: bool = True) -> HybridSystem:
    """The hybrid system (P, S, R) of ``plant``.

    Parameters
    ----------
    plant : the plant; its modes are built on demand, so N may be large.
    validate : check the plant first (set False to study degenerate plants, e.g. a band of
        zero width).

    Returns
    -------
    HybridSystem with modes indexed by tuples delta of 0/1, one per case; its
    ``initial_mode`` is all valves closed (the paper's convention for starts in the band).
    """
    if validate:
        plant = plant.validated()
    if plant.compressor is not None:
        return rack_system(plant, validate=False)
    arr = plant.as_arrays()
    N = plant.n_cases
    a, b, c, d, e, m = (arr[k] for k in ("a", "b", "c", "d", "e", "m"))
    T_l, T_u = arr["T_l"], arr["T_u"]

    def mode(delta) -> AffineMode:
        dl = np.asarray(delta, dtype=float)
        A = np.zeros((N + 1, N + 1))
        A[np.arange(N), np.arange(N)] = -(a + dl * c)
        A[:N, N] = dl * d
        A[N, N] = -plant.alpha
        B = np.append(b + dl * e, plant.beta + float(np.dot(m, dl)))
        return AffineMode(A, B)

    def facets(delta):
        return tuple(Facet(index=i, level=float(T_l[i]), direction=-1, key=i + 1) if delta[i]
                     else Facet(index=i, level=float(T_u[i]), direction=1, key=i + 1)
                     for i in range(N))

    def reset(delta, facet):
        return flip(delta, facet.index)

    return HybridSystem(dim=N + 1, mode=mode, facets=facets, reset=reset,
                        initial_mode=lambda x: (0,) * N,
                        state_names=[f"T_{i}" for i in range(1, N + 1)] + ["P"],
                        name=f"refrigeration {plant.name} (N={N})")


TIMER, START, STOP = "timer", "start", "stop"  # keys of the rack's facets


def rack_system(plant: Plant, validate: bool = True, stages: int | None = None) -> HybridSystem:
    """The hybrid system of a plant with a compressor rack (see the module docstring).

    State x = (T_1, ..., T_N, P, tau) (degrees C, bar, s); modes (delta, s, armed).
    ``initial_mode`` is all valves closed, ``stages`` (default ``start_stages``) running, armed;
    start from x with tau = min_step_s (:func:`rack_initial_state`).
    """
    if validate:
        plant = plant.validated()
    rack = plant.compressor
    K, min_step = rack.stages, rack.min_step_s
    s0 = rack.start_stages if stages is None else int(stages)
    arr = plant.as_arrays()
    N = plant.n_cases
    a, b, c, d, e, m = (arr[k] for k in ("a", "b", "c", "d", "e", "m"))
    T_l, T_u = arr["T_l"], arr["T_u"]

    def mode(key) -> AffineMode:
        delta, s, _ = key
        dl = np.asarray(delta, dtype=float)
        A = np.zeros((N + 2, N + 2))
        A[np.arange(N), np.arange(N)] = -(a + dl * c)
        A[:N, N] = dl * d
        A[N, N] = -rack.alpha(s)
        B = np.concatenate([b + dl * e, [rack.beta(s) + float(np.dot(m, dl)), 1.0]])
        return AffineMode(A, B)

    def facets(key):
        delta, s, armed = key
        out = []
        if not armed:
            out.append(Facet(index=N + 1, level=float(min_step), direction=1, key=TIMER))
        else:
            if s < K:
                out.append(Facet(index=N, level=float(rack.p_on), direction=1, key=START))
            if s >= 1:
                out.append(Facet(index=N, level=float(rack.p_off), direction=-1, key=STOP))
        out.extend(Facet(index=i, level=float(T_l[i]), direction=-1, key=i + 1) if delta[i]
                   else Facet(index=i, level=float(T_u[i]), direction=1, key=i + 1)
                   for i in range(N))
        return tuple(out)

    def restart_timer(x):
        x = np.array(x, dtype=float)
        x[N + 1] = 0.0
        return x

    def reset(key, facet):
        delta, s, armed = key
        if facet.key == TIMER:
            return Reset(target=(delta, s, True))
        if facet.key == START:
            return Reset(target=(delta, s + 1, False), map=restart_timer)
        if facet.key == STOP:
            return Reset(target=(delta, s - 1, False), map=restart_timer)
        return Reset(target=(flip(delta, facet.index).target, s, armed))

    return HybridSystem(dim=N + 2, mode=mode, facets=facets, reset=reset,
                        initial_mode=lambda x: ((0,) * N, s0, True),
                        state_names=[f"T_{i}" for i in range(1, N + 1)] + ["P", "tau"],
                        name=f"refrigeration {plant.name} (N={N}, rack of {K})")


def rack_initial_state(plant: Plant, init) -> np.ndarray:
    """(T_1, ..., T_N, P) extended by the timer tau = min_step_s (no change yet at t0)."""
    return np.append(np.asarray(init, dtype=float), plant.compressor.min_step_s)


def events_frame(traj: HybridTrajectory, trajectory: int = 0) -> pd.DataFrame:
    """The jumps of a refrigeration trajectory in the layout of ``refsync.simulate(...).events``:
    trajectory, t, j, case (1-based), valve (the case's new delta), T_1 ... T_N, P; with a
    rack, stage changes are rows with case 0 (valve 1: start, 0: stop), every row has
    ``stages``, and the timer's silent expiries are left out (j counts the recorded rows)."""
    if traj.system.state_names[-1] == "tau":  # a rack_system
        return _rack_events_frame(traj, trajectory)
    N = traj.system.dim - 1
    rows = {"trajectory": np.full(traj.n_jumps, trajectory, dtype=np.int64),
            "t": np.array(traj.times[1:], dtype=float),
            "j": np.arange(1, traj.n_jumps + 1, dtype=np.int64),
            "case": np.array([f.key for f in traj.facets], dtype=np.int32),
            "valve": np.array([traj.modes[j][f.index] for j, f in enumerate(traj.facets, 1)],
                              dtype=np.int8)}
    X = np.array(traj.states[1:]).reshape(-1, N + 1)
    for i in range(N):
        rows[f"T_{i + 1}"] = X[:, i]
    rows["P"] = X[:, N]
    return pd.DataFrame(rows)


def _rack_events_frame(traj: HybridTrajectory, trajectory: int) -> pd.DataFrame:
    N = traj.system.dim - 2
    rows = []
    for j, f in enumerate(traj.facets, 1):
        if f.key == TIMER:
            continue
        delta, s, _ = traj.modes[j]
        if f.key in (START, STOP):
            case, valve = 0, int(f.key == START)
        else:
            case, valve = int(f.key), int(delta[f.index])
        rows.append((trajectory, traj.times[j], len(rows) + 1, case, valve,
                     *traj.states[j][:N + 1], s))
    cols = (["trajectory", "t", "j", "case", "valve"] + [f"T_{i}" for i in range(1, N + 1)]
            + ["P", "stages"])
    df = pd.DataFrame(rows, columns=cols) if rows else pd.DataFrame(
        {col: pd.Series(dtype="float64") for col in cols})
    return df.astype({"trajectory": "int64", "t": "float64", "j": "int64", "case": "int32",
                      "valve": "int8", "stages": "int64"})
