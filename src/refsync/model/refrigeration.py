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
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..hybrid import AffineMode, Facet, HybridSystem, HybridTrajectory, flip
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


def events_frame(traj: HybridTrajectory, trajectory: int = 0) -> pd.DataFrame:
    """The jumps of a refrigeration trajectory in the layout of ``refsync.simulate(...).events``:
    trajectory, t, j, case (1-based), valve (the case's new delta), T_1 ... T_N, P."""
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
