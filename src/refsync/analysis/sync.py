"""Synchronization measures computed from a switching-event table.

The input is :attr:`refsync.results.simulation_result.SimulationResult.events` (one row per
switching: ``trajectory``, ``t`` s, ``j``, ``case`` 1-based, ``valve`` the new delta, and the
state ``T_1..T_N`` degrees C, ``P`` bar at the switching). Three measures:

(a) **Pressure peaks** (the default). A *cooling episode* is a maximal interval during which at
    least one valve is open: it starts at an opening while all valves are closed and ends at the
    closing that leaves all valves closed. Between switchings dP/dt = -alpha P + beta +
    sum_i m_i delta_i, so P relaxes monotonically towards a constant and the episode's maximum
    of P is attained at one of its switchings; the *peak* is therefore computed exactly as the
    largest P over the episode's events. (For the presets P stays below (beta + m) / alpha
    while any valve is open, so P rises throughout and the peak is P at the last closing;
    ``tests/test_sync.py`` checks that the two agree on simulated runs.) An episode is
    *synchronized* when its peak is closer to the synchronized orbit's peak than to the
    single-case peak (:mod:`refsync.analysis.levels`). Per trajectory, f = share of
    synchronized episodes among the complete episodes whose peak time lies in
    [burn_in, t_end].

(b) **Overlap.** The share of time during which valves are open together, relative to the
    synchronized orbit's: with n(t) the number of open valves,
    ``overlap = mean_t [C(n(t), 2) / C(N, 2)] / (t_open / T_p)`` on [burn_in, t_end], where
    t_open / T_p is the same time average on the synchronized orbit (for identical cases its
    open time per period over its period). C(n, 2) / C(N, 2) is the share of pairs of cases
    open together, so for N = 2 this is the time both valves are open. The reference is the
    average over 20 whole periods of the orbit from its cut-out state, so the measure is 1 on
    the synchronized orbit over whole periods (a horizon ending part-way through a period
    lowers it by at most one period over the horizon: 0.9997 for 2e5 s of the paper preset),
    0 when the cases never overlap, and it can exceed 1 slightly when noise lengthens the
    open intervals.

(c) **Phase order parameter.** Each case i gets a phase theta_i(t) that increases by 2 pi
    between its successive openings, linearly interpolated in time; the Kuramoto order
    parameter R(t) = |(1 / N) sum_i exp(i theta_i(t))| is averaged over the interval on which
    every phase is defined (from the latest first opening, and burn_in, to the earliest last
    opening, and t_end), exactly per piece with 4-point Gauss-Legendre quadrature between the
    merged opening times (the phases are linear there). R = 1 on the synchronized orbit;
    for N = 2 cases opening at a fixed lag L in a period T_p, R = |cos(pi L / T_p)|.

**Orbit-free measures** (for every plant, with or without a synchronized orbit; see
``docs/synchronization.md``). The valves are piecewise constant between switchings, so every
time average below is an exact sum of interval lengths (:func:`valve_occupancy`); rows with
``case == 0`` (stage changes of a compressor rack) are ignored by the valve measures.

(d) **chi**, the synchrony index of Golomb and Rinzel: with s(t) = (1/N) sum_i delta_i(t),
    chi^2 = Var_t[s] / ((1/N) sum_i Var_t[delta_i]) over the counted window, in [0, 1]:
    1 when all valves move together, about 1/sqrt(N) for independent cases.

(e) **The open-valve distribution**: the time share with k = 0..N valves open, beside the
    independent-phase baseline, the Poisson-binomial law of N independent valves open with
    their measured duty cycles p_i. Its scalar, **coincidence** = E_t[n (n - 1)] /
    E_PB[n (n - 1)]: how many times more often than chance two valves are open together (1 for
    independent cases, 1 / p for identical cases always open together, 0 when no two valves
    ever overlap). It is the pair co-opening time of (b) relative to chance instead of to the
    orbit.

(f) **Episode peak statistics**: the mean, 99th percentile and maximum (bar) of the episode
    peaks of (a), per trajectory, with no reference level (``peak_mean``, ``peak_p99``,
    ``peak_max``). They need cooling episodes that end: with many cases some valve is nearly
    always open, and a trajectory without a complete episode in the window has no value.

(c) above, the phase order parameter, needs no orbit either: its phases come from each
case's own openings.

**Dwell times.** The peak classification splits each trajectory's complete episodes into
runs of consecutive synchronized or desynchronized episodes (*dwell episodes*). A dwell
episode lasts from its first cooling episode's start to the start of the next dwell episode,
in seconds, so the dwell times of one trajectory tile its time from its first episode. The
last dwell episode of each trajectory is cut by t_end (right-censored): it is reported apart
and left out of the distributions.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:  # pandas takes 0.35 to 0.5 s to import: loaded where a table is built
    import pandas as pd

# 4-point Gauss-Legendre rule on [-1, 1]: exact for polynomials of degree 7, so the error of
# R averaged over a piece between openings is far below the reported precision.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)

EPISODE_COLUMNS = ["trajectory", "start_s", "end_s", "peak_P", "peak_t", "P_start",
                   "n_opened", "n_open_max", "complete", "initial"]


def _col(events, name: str) -> np.ndarray:
    """A column of an event table as a numpy array: of a DataFrame, or of a dict of arrays
    (``simulate(..., table="numpy")``, which the orbit and level searches use without pandas)."""
    return np.asarray(events[name])


def _names(events) -> list[str]:
    return list(events.columns) if hasattr(events, "columns") else list(events)


def _n_rows(events) -> int:
    if hasattr(events, "columns"):
        return len(events)
    return len(next(iter(events.values()))) if events else 0


def _take(events, rows):
    """The rows ``rows`` (a boolean mask or positions) of a DataFrame or a dict of arrays."""
    if hasattr(events, "columns"):
        return events.iloc[rows]
    return {k: x[rows] for k, x in events.items()}


def _valve_step(events) -> np.ndarray:
    """+1 for a valve opening, -1 for a closing, 0 for a compressor stage change (the rows
    with ``case = 0`` of a plant with a rack: they change no valve, but their P counts in
    the episode peaks, since P is monotone between any two events)."""
    step = np.where(_col(events, "valve") == 1, 1, -1).astype(np.int64)
    step[_col(events, "case") == 0] = 0
    return step


def valve_rows(events: pd.DataFrame) -> pd.DataFrame:
    """The rows of valve switchings: rows with ``case == 0`` (compressor stage changes of a
    plant with a rack) are not valve events and are left out of every valve measure."""
    if _n_rows(events) and "case" in _names(events) and (_col(events, "case") == 0).any():
        return _take(events, _col(events, "case") != 0)
    return events


def _n_cases(events: pd.DataFrame, n_cases) -> int:
    if n_cases is not None:
        return int(n_cases)
    cols = [c for c in _names(events) if c.startswith("T_")]
    if cols:
        return len(cols)
    return int(_col(events, "case").max()) if _n_rows(events) else 1


def _initial_valves(events: pd.DataFrame, n_traj: int, N: int, init_valves) -> np.ndarray:
    """(n_traj, N) valves at t0: given, or inferred from each case's first switching (a case
    whose first switching closes it was open)."""
    if init_valves is not None:
        d = np.atleast_2d(np.asarray(init_valves, dtype=np.int64))
        return np.broadcast_to(d, (n_traj, N)).copy()
    d = np.zeros((n_traj, N), dtype=np.int64)
    if _n_rows(events):
        rows = valve_rows(events)
        tr, case = _col(rows, "trajectory").astype(np.int64), _col(rows, "case").astype(np.int64)
        if not len(tr):
            return d
        # Each (trajectory, case)'s first row: np.unique gives the first position of each key.
        first = np.unique(tr * (int(case.max()) + 1) + case, return_index=True)[1]
        tr, case, valve = tr[first], case[first], _col(rows, "valve")[first]
        ok = tr < n_traj
        d[tr[ok], case[ok] - 1] = 1 - valve[ok]
    return d


def _trajectory_count(events, n_trajectories) -> int:
    if n_trajectories is not None:
        return int(n_trajectories)
    return int(_col(events, "trajectory").max()) + 1 if _n_rows(events) else 1


def _open_counts(events: pd.DataFrame, n_traj: int, N: int, init_valves):
    """Arrays of the sorted events and the number of open valves after each event."""
    ev = events
    if _n_rows(events):  # sorted by trajectory, then jump (np.lexsort is stable)
        order = np.lexsort((_col(events, "j"), _col(events, "trajectory")))
        if not (np.diff(order) == 1).all():
            ev = _take(events, order)
    tr = _col(ev, "trajectory").astype(np.int64)
    step = _valve_step(ev)
    d0 = _initial_valves(ev, n_traj, N, init_valves)
    n0 = d0.sum(axis=1)
    csum = np.cumsum(step)
    # Per-trajectory cumulative sum: subtract the running sum before each trajectory's start.
    first = np.ones(len(tr), dtype=bool)
    first[1:] = tr[1:] != tr[:-1]
    starts = np.nonzero(first)[0]
    before = np.zeros(len(tr), dtype=np.int64)
    if len(tr):
        seg = np.cumsum(first) - 1
        base = (csum - step)[starts]
        before = base[seg]
    n_open = n0[tr] + csum - before if len(tr) else np.zeros(0, np.int64)
    return ev, tr, n_open, n0, first


def cooling_episodes(events: pd.DataFrame, n_cases: int | None = None, *,
                     n_trajectories: int | None = None, init_valves=None, t0: float = 0.0,
                     init_P=None) -> pd.DataFrame:
    """The cooling episodes of each trajectory (see the module docstring).

    Parameters
    ----------
    events : the event table (needs ``P``: simulate with ``record_states=True``); a DataFrame
        or a dict of column arrays (``simulate(..., table="numpy")``).
    n_cases : number of cases N (default: from the ``T_i`` columns).
    n_trajectories : number of trajectories (default: from the table).
    init_valves : valves at t0, shape (N,) or (n, N); default inferred from the events.
    t0 : s, start of the horizon (start of an episode already in progress at t0).
    init_P : bar, pressure at t0 (scalar or per trajectory), counted in the peak of an episode
        in progress at t0.

    Returns
    -------
    DataFrame, one row per episode: ``trajectory``, ``start_s``, ``end_s`` (s; NaN if still in
    progress at the end), ``peak_P`` (bar), ``peak_t`` (s), ``P_start`` (bar at the first
    opening), ``n_opened`` (openings in the episode), ``n_open_max`` (most valves open at
    once), ``complete`` (ended before the horizon), ``initial`` (in progress at t0).
    :func:`episode_columns` gives the same columns as numpy arrays.
    """
    import pandas as pd
    columns = episode_columns(events, n_cases, n_trajectories=n_trajectories,
                              init_valves=init_valves, t0=t0, init_P=init_P)
    if not len(columns["trajectory"]):
        return pd.DataFrame({c: pd.Series(dtype=float) for c in EPISODE_COLUMNS})
    return pd.DataFrame(columns)


def episode_columns(events, n_cases: int | None = None, *, n_trajectories: int | None = None,
                    init_valves=None, t0: float = 0.0, init_P=None) -> dict:
    """:func:`cooling_episodes` as a dict of numpy arrays (the same columns; float64 and
    empty where there are no events), without pandas."""
    N = _n_cases(events, n_cases)
    n_traj = _trajectory_count(events, n_trajectories)
    if _n_rows(events) == 0:
        return {c: np.zeros(0) for c in EPISODE_COLUMNS}
    if "P" not in _names(events):
        raise InputError("events: the table has no column 'P'; allowed: an event table with "
                         "the states (simulate with record_states=True)")
    ev, tr, n_open, n0, first = _open_counts(events, n_traj, N, init_valves)
    vstep = _valve_step(ev)
    t = _col(ev, "t").astype(float)
    P = _col(ev, "P").astype(float)
    if (vstep == 0).any():
        # Stage changes while every valve is closed lie outside the episodes.
        keep = ~((vstep == 0) & (n_open == 0))
        t, P, tr, n_open, first, vstep = t[keep], P[keep], tr[keep], n_open[keep], \
            first[keep], vstep[keep]
    opening = vstep == 1
    n_before = n_open - vstep
    # An episode starts at an opening made while all valves were closed, or at a trajectory's
    # first event when valves were already open at t0.
    start = (opening & (n_before == 0)) | (first & (n0[tr] > 0))
    idx = np.nonzero(start)[0]
    last = np.append(idx[1:], len(t)) - 1
    peak = np.maximum.reduceat(P, idx)
    initial = first[idx] & (n0[tr[idx]] > 0)
    if init_P is not None and initial.any():
        ip = np.broadcast_to(np.asarray(init_P, dtype=float), (n_traj,))
        peak = np.where(initial, np.maximum(peak, ip[tr[idx]]), peak)
    seg = np.cumsum(start) - 1
    pos = np.arange(len(t))
    at_peak = np.where(P == peak[seg], pos, len(t))
    peak_i = np.minimum.reduceat(at_peak, idx)
    complete = n_open[last] == 0
    return {
        "trajectory": tr[idx],
        "start_s": np.where(initial, t0, t[idx]),
        "end_s": np.where(complete, t[last], np.nan),
        "peak_P": peak,
        "peak_t": np.where(peak_i < len(t), t[np.minimum(peak_i, len(t) - 1)], t0),
        "P_start": P[idx],
        "n_opened": np.add.reduceat(opening.astype(np.int64), idx),
        "n_open_max": np.maximum.reduceat(n_open, idx),
        "complete": complete,
        "initial": initial,
    }


def classify_episodes(episodes: pd.DataFrame, levels) -> np.ndarray:
    """Boolean array: each episode's peak is closer to ``levels.sync`` than ``levels.single``."""
    return levels.is_synchronized(episodes["peak_P"].to_numpy(float))


def _counted(episodes: pd.DataFrame, burn_in: float, t_end: float | None) -> pd.DataFrame:
    keep = episodes["complete"].to_numpy(bool) & (episodes["peak_t"].to_numpy(float) >= burn_in)
    if t_end is not None:
        keep &= episodes["peak_t"].to_numpy(float) <= t_end
    return episodes[keep]


def peak_share(episodes: pd.DataFrame, levels, n_trajectories: int, burn_in: float = 0.0,
               t_end: float | None = None) -> np.ndarray:
    """Measure (a): per trajectory, the share of synchronized peaks among the complete
    episodes peaking in [burn_in, t_end] s (NaN for a trajectory with none)."""
    ep = _counted(episodes, burn_in, t_end)
    tr = ep["trajectory"].to_numpy(np.int64)
    sync = classify_episodes(ep, levels)
    total = np.bincount(tr, minlength=n_trajectories).astype(float)
    hits = np.bincount(tr, weights=sync.astype(float), minlength=n_trajectories)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, hits / np.maximum(total, 1), np.nan)[:n_trajectories]


def pair_open_share(events: pd.DataFrame, n_cases: int, t_end: float, *, burn_in: float = 0.0,
                    t0: float = 0.0, n_trajectories: int | None = None,
                    init_valves=None) -> np.ndarray:
    """Per trajectory, the time average on [max(t0, burn_in), t_end] s of C(n(t), 2) / C(N, 2),
    the share of pairs of cases open together (unnormalized measure (b))."""
    N = int(n_cases)
    if N < 2:
        raise InputError(f"plant: {N!r} display case is too few for the overlap measure; "
                         "allowed: at least 2 cases")
    n_traj = _trajectory_count(events, n_trajectories)
    lo = max(t0, burn_in)
    if not t_end > lo:
        raise InputError(f"argument burn_in: {burn_in!r} is not below t_end; allowed: "
                         f"burn_in < t_end = {t_end:g} s")
    out = np.zeros(n_traj)
    n0 = _initial_valves(events, n_traj, N, init_valves).sum(axis=1)
    if len(events):
        ev, tr, n_open, _, _ = _open_counts(events, n_traj, N, init_valves)
        t = ev["t"].to_numpy(float)
        bounds = np.searchsorted(tr, np.arange(n_traj + 1))
    pairs = N * (N - 1) / 2.0
    for r in range(n_traj):
        if len(events):
            a, b = bounds[r], bounds[r + 1]
            times = np.concatenate([[t0], t[a:b], [t_end]])
            counts = np.concatenate([[n0[r]], n_open[a:b]])
        else:
            times, counts = np.array([t0, t_end]), np.array([n0[r]])
        dt = np.diff(np.clip(times, lo, t_end))
        out[r] = float(np.sum(counts * (counts - 1) / 2.0 * dt)) / pairs / (t_end - lo)
    return out


def orbit_start(plant, orbit) -> list[float]:
    """The synchronized orbit's cut-out state (degrees C, bar), each T_i clipped to its band
    (the orbit's root finding can leave T_i = T_l - 1e-17)."""
    x = [float(t) for t in orbit.cut_out_state]
    for i, c in enumerate(plant.cases):
        x[i] = min(max(x[i], c.T_l), c.T_u)
    return x


def spread_start(plant) -> list[float]:
    """The start of a plant without a synchronized orbit: temperatures spread evenly over each
    case's band (case i of N at T_l + (i - 1/2) / N (T_u - T_l), degrees C), valves closed, P
    at the all-closed equilibrium beta / alpha (bar)."""
    N = plant.n_cases
    frac = (np.arange(N) + 0.5) / N
    T = [c.T_l + f * (c.T_u - c.T_l) for c, f in zip(plant.cases, frac)]
    return [float(x) for x in T] + [float(plant.beta / plant.alpha)]


def orbit_pair_open_share(plant, orbit=None, periods: int = 20) -> float:
    """Measure (b)'s reference: the share of pairs open together, averaged over ``periods``
    whole periods of the synchronized orbit from its cut-out state (deterministic run)."""
    from ..simulation import simulate
    from .orbit import find_orbit
    orbit = orbit if orbit is not None else find_orbit(plant)
    horizon = periods * orbit.period_s
    run = simulate(plant, horizon, [orbit_start(plant, orbit)], progress=False)
    return float(pair_open_share(run.events, plant.n_cases, horizon, n_trajectories=1,
                                 init_valves=run.init_valves)[0])


def phase_order(events: pd.DataFrame, n_cases: int, t_end: float, *, burn_in: float = 0.0,
                n_trajectories: int | None = None, return_series: bool = False):
    """Measure (c): per trajectory, the time-averaged Kuramoto order parameter R (0..1) of the
    phases defined by each case's openings (NaN when a case opens fewer than twice in
    the window or the window is empty). With ``return_series`` also returns, per trajectory,
    the quadrature nodes (s) and R there."""
    N = int(n_cases)
    n_traj = _trajectory_count(events, n_trajectories)
    out = np.full(n_traj, np.nan)
    series = [(np.zeros(0), np.zeros(0)) for _ in range(n_traj)]
    if len(events) == 0:
        return (out, series) if return_series else out
    events = valve_rows(events)
    opens = events[events["valve"].to_numpy() == 1]
    by_traj = {r: g for r, g in opens.groupby("trajectory", sort=True)}
    for r in range(n_traj):
        g = by_traj.get(r)
        if g is None:
            continue
        tc = [np.sort(g["t"].to_numpy(float)[g["case"].to_numpy() == i + 1]) for i in range(N)]
        if any(len(x) < 2 for x in tc):
            continue
        lo = max(burn_in, max(x[0] for x in tc))
        hi = min(t_end, min(x[-1] for x in tc))
        if not hi > lo:
            continue
        br = np.unique(np.concatenate([[lo, hi]] + [x[(x > lo) & (x < hi)] for x in tc]))
        left, width = br[:-1], np.diff(br)
        nodes = (left[:, None] + 0.5 * width[:, None] * (_GL_X[None, :] + 1.0)).ravel()
        weights = (0.5 * width[:, None] * _GL_W[None, :]).ravel()
        z = np.zeros(nodes.size, dtype=complex)
        for x in tc:
            theta = np.interp(nodes, x, 2.0 * np.pi * np.arange(len(x)))
            z += np.exp(1j * theta)
        R = np.abs(z) / N
        out[r] = float(np.sum(R * weights) / (hi - lo))
        series[r] = (nodes, R)
    return (out, series) if return_series else out


@dataclass
class DwellTimes:
    """Dwell times (s) of synchronized and desynchronized runs of cooling episodes.

    Attributes
    ----------
    sync_s, desync_s : s, lengths of the complete synchronized / desynchronized dwell episodes
        of all trajectories (the distributions).
    sync_peaks, desync_peaks : number of cooling episodes in each of those dwell episodes.
    censored_sync_s, censored_desync_s : s, the last dwell episode of each trajectory, cut by
        t_end (lower bounds on their lengths).
    n_sync_peaks, n_desync_peaks : synchronized / desynchronized cooling episodes counted.
    """

    sync_s: np.ndarray
    desync_s: np.ndarray
    sync_peaks: np.ndarray
    desync_peaks: np.ndarray
    censored_sync_s: np.ndarray
    censored_desync_s: np.ndarray
    n_sync_peaks: int
    n_desync_peaks: int
    meta: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """Summaries in seconds: mean, median, 90th percentile and max of each distribution,
        the number of complete dwell episodes, the censored ones and the peak counts."""
        sync, desync = both_ways(
            _distribution_summary, ("sync", self.sync_s, self.censored_sync_s),
            ("desync", self.desync_s, self.censored_desync_s),
            len(self.sync_s) + len(self.desync_s))
        return {**sync, **desync, "n_sync_peaks": int(self.n_sync_peaks),
                "n_desync_peaks": int(self.n_desync_peaks)}

    @classmethod
    def concatenate(cls, parts: list[dict], n_sync_peaks: int, n_desync_peaks: int,
                    meta: dict | None = None) -> "DwellTimes":
        """The dwell times of several parts (each a dict of the six arrays, by attribute
        name), in the parts' order; the synchronized and desynchronized arrays on two threads
        where they are large (:func:`both_ways`)."""
        def group(names):
            return {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in names}
        size = sum(len(p["sync_s"]) + len(p["desync_s"]) for p in parts)
        sync, desync = both_ways(group, (("sync_s", "sync_peaks", "censored_sync_s"),),
                                 (("desync_s", "desync_peaks", "censored_desync_s"),), size)
        # (copy=False: the concatenations are new arrays of these types already; a copy of
        # the 3.5 million dwell times each of a 9000-trajectory sweep cost 0.17 s.)
        arrays = {k: x.astype(np.int64 if k.endswith("_peaks") else float, copy=False)
                  for k, x in {**sync, **desync}.items()}
        return cls(**arrays, n_sync_peaks=int(n_sync_peaks),
                   n_desync_peaks=int(n_desync_peaks), meta=dict(meta or {}))


# Dwell samples (both distributions together) from which the two distributions' work runs
# on two threads: numpy's concatenation and partition release the GIL, and the work of a
# sweep's summary is mostly first touches of new memory (page faults) and the partition.
# 30 chunks of 2 x 38,000 samples (as at n = 3000): concatenation and summary 101 to 121 ms
# on one thread, 67 to 83 ms on two (benchmarks/sweep_overheads.py --summary).
BOTH_WAYS_MIN = 200_000


def both_ways(fn, a: tuple, b: tuple, size: int):
    """``(fn(*a), fn(*b))``: ``fn(*b)`` on a second thread where ``size`` (samples) is at
    least :data:`BOTH_WAYS_MIN`, else both on this one."""
    if size < BOTH_WAYS_MIN:
        return fn(*a), fn(*b)
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(1, thread_name_prefix="refsync-both-ways") as pool:
        other = pool.submit(fn, *b)
        first = fn(*a)
        return first, other.result()


def _distribution_summary(name: str, x: np.ndarray, censored: np.ndarray) -> dict:
    have = len(x) > 0
    out = {f"{name}_mean_s": float(np.mean(x)) if have else float("nan")}
    # The median and the 90th percentile from one partition of one copy (numpy's linear
    # quantiles; the median is np.median's but for the last bit where the two middle values'
    # mean rounds otherwise, about 1 in 60,000 even-length samples): a sweep's summary orders
    # millions of dwell times, at its end (2 x 1.15 million at n = 3000: 37 against 46 to
    # 67 ms).
    if have:
        med, p90 = np.quantile(np.array(x, dtype=float), [0.5, 0.9], overwrite_input=True)
        out[f"{name}_median_s"], out[f"{name}_p90_s"] = float(med), float(p90)
    else:
        out[f"{name}_median_s"] = out[f"{name}_p90_s"] = float("nan")
    out[f"{name}_max_s"] = float(np.max(x)) if have else float("nan")
    out[f"n_{name}_episodes"] = int(len(x))
    out[f"n_{name}_censored"] = int(len(censored))
    out[f"{name}_censored_max_s"] = float(np.max(censored)) if len(censored) else float("nan")
    return out


def dwell_times(episodes: pd.DataFrame, levels, t_end: float, burn_in: float = 0.0) -> DwellTimes:
    """Dwell times of the peak classification (see the module docstring); ``t_end`` (s) ends
    the censored last dwell episode of each trajectory."""
    ep = _counted(episodes, burn_in, t_end)
    tr = ep["trajectory"].to_numpy(np.int64)
    start = ep["start_s"].to_numpy(float)
    sync = classify_episodes(ep, levels)
    parts = {k: [] for k in ("sync", "desync", "sync_n", "desync_n", "c_sync", "c_desync")}
    if len(ep):
        # A new dwell episode begins at each change of label or of trajectory.
        new = np.ones(len(ep), dtype=bool)
        new[1:] = (sync[1:] != sync[:-1]) | (tr[1:] != tr[:-1])
        idx = np.nonzero(new)[0]
        run_tr, run_sync, run_start = tr[idx], sync[idx], start[idx]
        counts = np.diff(np.append(idx, len(ep)))
        last = np.ones(len(idx), dtype=bool)
        last[:-1] = run_tr[1:] != run_tr[:-1]
        nxt = np.append(run_start[1:], t_end)
        length = np.where(last, t_end - run_start, nxt - run_start)
        for flag, name in ((True, "sync"), (False, "desync")):
            sel = run_sync == flag
            parts[name] = length[sel & ~last]
            parts[f"{name}_n"] = counts[sel & ~last]
            parts[f"c_{name}"] = length[sel & last]
    arr = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    return DwellTimes(sync_s=arr(parts["sync"]), desync_s=arr(parts["desync"]),
                      sync_peaks=np.asarray(parts["sync_n"], dtype=np.int64),
                      desync_peaks=np.asarray(parts["desync_n"], dtype=np.int64),
                      censored_sync_s=arr(parts["c_sync"]), censored_desync_s=arr(parts["c_desync"]),
                      n_sync_peaks=int(sync.sum()), n_desync_peaks=int((~sync).sum()),
                      meta={"burn_in": burn_in, "t_end": t_end})


# -- orbit-free measures: exact time shares of the valve states ---------------------------------

@dataclass
class ValveOccupancy:
    """Exact time shares of the valve states of each trajectory over one window.

    Attributes
    ----------
    duty : (n, N), share of the window each valve is open (p_i, its duty cycle).
    open_share : (n, N + 1), share of the window with exactly k valves open, k = 0..N.
    window : (lo, hi) s, the counted interval.
    """

    duty: np.ndarray
    open_share: np.ndarray
    window: tuple

    @property
    def n_cases(self) -> int:
        return self.duty.shape[1]

    def _moments(self):
        k = np.arange(self.n_cases + 1, dtype=float)
        return self.open_share @ k, self.open_share @ (k * k)

    def chi(self) -> np.ndarray:
        """Per trajectory, the Golomb-Rinzel synchrony index in [0, 1] (NaN when no valve
        switches in the window): chi^2 = Var_t[n] / (N sum_i p_i (1 - p_i)), which is
        Var_t[s] / ((1/N) sum_i Var_t[delta_i]) with s = n / N."""
        mean, second = self._moments()
        var_n = np.maximum(second - mean * mean, 0.0)
        p = self.duty
        den = self.n_cases * np.sum(p * (1.0 - p), axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            chi2 = np.where(den > _VAR_FLOOR, var_n / np.where(den > 0, den, 1.0), np.nan)
        # Var[n] <= N sum_i Var[delta_i] (Cauchy-Schwarz); clip the rounding above 1.
        return np.sqrt(np.minimum(chi2, 1.0))

    def baseline(self) -> np.ndarray:
        """(n, N + 1): the independent-phase law of the number of open valves, each valve open
        independently with its measured duty cycle (a Poisson-binomial law)."""
        return poisson_binomial(self.duty)

    def coincidence(self) -> np.ndarray:
        """Per trajectory, how many times more often than chance two valves are open together:
        E_t[n (n - 1)] / E_PB[n (n - 1)], the measured pair co-opening time over the
        Poisson-binomial baseline's (E_PB[n (n - 1)] = (sum p_i)^2 - sum p_i^2). 1 for
        independent cases, 1 / p for N identical cases open together with duty cycle p, 0 when
        no two valves are ever open at once. NaN when chance gives no pairs."""
        mean, second = self._moments()
        p = self.duty
        chance = np.sum(p, axis=1) ** 2 - np.sum(p * p, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = (second - mean) / np.where(chance > 0, chance, 1.0)
        return np.where(chance > _VAR_FLOOR, ratio, np.nan)

    def total_variation(self) -> np.ndarray:
        """Per trajectory, the total-variation distance (0..1) between the measured law of the
        number of open valves and the baseline."""
        return 0.5 * np.abs(self.open_share - self.baseline()).sum(axis=1)

    def to_pandas(self) -> pd.DataFrame:
        """Long table: ``trajectory``, ``k`` open valves, ``share`` measured, ``baseline``."""
        import pandas as pd
        n, K = self.open_share.shape
        return pd.DataFrame({"trajectory": np.repeat(np.arange(n), K),
                             "k": np.tile(np.arange(K), n),
                             "share": self.open_share.ravel(),
                             "baseline": self.baseline().ravel()})


_VAR_FLOOR = 1e-14  # below this the valves did not switch in the window: the ratio is undefined


def poisson_binomial(p) -> np.ndarray:
    """The law of the number of successes of independent Bernoulli(p_i) trials, row by row:
    ``p`` (n, N) or (N,) -> (n, N + 1) or (N + 1,) (exact recursion, O(N^2))."""
    p = np.asarray(p, dtype=float)
    flat = p.ndim == 1
    p = np.atleast_2d(p)
    n, N = p.shape
    pmf = np.zeros((n, N + 1))
    pmf[:, 0] = 1.0
    for i in range(N):
        q = p[:, i:i + 1]
        pmf[:, 1:i + 2] = pmf[:, 1:i + 2] * (1.0 - q) + pmf[:, 0:i + 1] * q
        pmf[:, 0] *= 1.0 - q[:, 0]
    return pmf[0] if flat else pmf


def valve_occupancy(events: pd.DataFrame, n_cases: int, t_end: float, *, burn_in: float = 0.0,
                    t0: float = 0.0, n_trajectories: int | None = None,
                    init_valves=None) -> ValveOccupancy:
    """The exact time shares of the valve states on [max(t0, burn_in), t_end] s.

    The valves are piecewise constant between switchings, so each share is a sum of interval
    lengths (no sampling). Rows with ``case == 0`` (compressor stage changes) are ignored.

    Parameters
    ----------
    events : the event table (``trajectory``, ``t``, ``j``, ``case``, ``valve``).
    n_cases : number of cases N.
    t_end : s, end of the window; ``burn_in`` s its start (with ``t0`` s, the horizon's start).
    n_trajectories : number of trajectories (default: from the table).
    init_valves : valves at t0, shape (N,) or (n, N); default inferred from the events.
    """
    N = int(n_cases)
    n_traj = _trajectory_count(events, n_trajectories)
    lo = max(t0, burn_in)
    if not t_end > lo:
        raise InputError(f"argument burn_in: {burn_in!r} is not below t_end; allowed: "
                         f"burn_in < t_end = {t_end:g} s")
    ev = valve_rows(events)
    d0 = _initial_valves(ev, n_traj, N, init_valves)
    clip = lambda x: np.clip(x, lo, t_end)  # noqa: E731
    open_time = np.zeros(n_traj * N)
    first_t = np.full(n_traj * N, float(t_end))
    hist = np.zeros(n_traj * (N + 1))
    n_first = np.full(n_traj, float(t_end))
    if len(ev):
        # Per valve: each switching sets the valve until the same valve's next switching.
        by_case = ev.sort_values(["trajectory", "case", "j"], kind="stable")
        key = by_case["trajectory"].to_numpy(np.int64) * N + by_case["case"].to_numpy(np.int64) - 1
        t = by_case["t"].to_numpy(float)
        nxt = np.append(t[1:], t_end)
        last = np.ones(len(t), dtype=bool)
        last[:-1] = key[1:] != key[:-1]
        nxt[last] = t_end
        open_time += np.bincount(key, weights=(by_case["valve"].to_numpy() == 1) *
                                 (clip(nxt) - clip(t)), minlength=n_traj * N)
        head = np.ones(len(t), dtype=bool)
        head[1:] = last[:-1]
        first_t[key[head]] = t[head]
        # The number of open valves: each switching sets it until the trajectory's next one.
        srt, tr, n_open, _, first = _open_counts(ev, n_traj, N, init_valves)
        t = srt["t"].to_numpy(float)
        nxt = np.append(t[1:], t_end)
        end_of_traj = np.append(tr[1:] != tr[:-1], True)
        nxt[end_of_traj] = t_end
        hist += np.bincount(tr * (N + 1) + n_open, weights=clip(nxt) - clip(t),
                            minlength=n_traj * (N + 1))
        n_first[tr[first]] = t[first]
    # Before the first switching: the initial valves.
    open_time += d0.ravel() * (clip(first_t) - clip(t0))
    n0 = d0.sum(axis=1)
    hist[np.arange(n_traj) * (N + 1) + n0] += clip(n_first) - clip(t0)
    width = t_end - lo
    return ValveOccupancy(duty=open_time.reshape(n_traj, N) / width,
                          open_share=hist.reshape(n_traj, N + 1) / width, window=(lo, t_end))


def synchrony_index(events: pd.DataFrame, n_cases: int, t_end: float, **kwargs) -> np.ndarray:
    """Per trajectory, the Golomb-Rinzel synchrony index chi (see :class:`ValveOccupancy`);
    keyword arguments as :func:`valve_occupancy`."""
    return valve_occupancy(events, n_cases, t_end, **kwargs).chi()


def open_valve_distribution(events: pd.DataFrame, n_cases: int, t_end: float,
                            **kwargs) -> pd.DataFrame:
    """The time share with k = 0..N valves open beside the independent-phase baseline, one
    row per trajectory and k (see :meth:`ValveOccupancy.to_pandas`)."""
    return valve_occupancy(events, n_cases, t_end, **kwargs).to_pandas()


PEAK_STATISTICS = {"peak_mean": "mean", "peak_p99": "p99", "peak_max": "max"}


def episode_peak_stats(episodes: pd.DataFrame, n_trajectories: int, burn_in: float = 0.0,
                       t_end: float | None = None) -> dict:
    """Per trajectory, the mean, 99th percentile and maximum (bar) of the episode peaks (the
    maximum of P over each complete cooling episode peaking in [burn_in, t_end] s); NaN for a
    trajectory with none. Returns ``{"mean": ..., "p99": ..., "max": ..., "count": ...}``."""
    ep = _counted(episodes, burn_in, t_end)
    out = {k: np.full(n_trajectories, np.nan) for k in ("mean", "p99", "max")}
    out["count"] = np.zeros(n_trajectories, dtype=np.int64)
    for r, g in ep.groupby("trajectory", sort=True):
        if r >= n_trajectories:
            continue
        x = g["peak_P"].to_numpy(float)
        out["mean"][r], out["p99"][r], out["max"][r] = x.mean(), np.percentile(x, 99), x.max()
        out["count"][r] = len(x)
    return out


METRICS = ("peak", "overlap", "phase", "chi", "coincidence", "peak_mean", "peak_p99",
           "peak_max")
# The measures relative to the synchronized orbit (they need one), and those that need none.
ORBIT_METRICS = ("peak", "overlap")
ORBIT_FREE_METRICS = ("chi", "coincidence", "phase", "peak_mean", "peak_p99", "peak_max")
# Upper bound of each measure's values (None: unbounded above); all are >= 0.
METRIC_UPPER = {"peak": 1.0, "overlap": None, "phase": 1.0, "chi": 1.0, "coincidence": None,
                "peak_mean": None, "peak_p99": None, "peak_max": None}
METRIC_UNITS = {"peak_mean": "bar", "peak_p99": "bar", "peak_max": "bar"}


def sync_measure(result, metric: str, t_end: float, *, levels=None, overlap_reference=None,
                 burn_in: float = 0.0, t0: float = 0.0):
    """Per-trajectory values of ``metric`` for a :class:`SimulationResult`, and the cooling
    episodes (used for the dwell times)."""
    N = result.n_cases
    n = result.n_trajectories
    events = result.events
    if "P" not in events.columns:
        # A run without states (the switching-time metrics): the episodes are still counted,
        # each placed at its last switching (where the presets' peaks lie) by standing the
        # time in for P; their peak_P is then no pressure and must not be classified.
        events = events.assign(P=events["t"].to_numpy(float))
    episodes = cooling_episodes(events, N, n_trajectories=n,
                                init_valves=result.init_valves, t0=t0, init_P=result.init[:, N])
    if metric == "peak":
        values = peak_share(episodes, levels, n, burn_in, t_end)
    elif metric == "overlap":
        values = pair_open_share(result.events, N, t_end, burn_in=burn_in, t0=t0,
                                 n_trajectories=n, init_valves=result.init_valves)
        values = values / overlap_reference
    elif metric == "phase":
        values = phase_order(result.events, N, t_end, burn_in=burn_in, n_trajectories=n)
    elif metric in ("chi", "coincidence"):
        occ = valve_occupancy(result.events, N, t_end, burn_in=burn_in, t0=t0,
                              n_trajectories=n, init_valves=result.init_valves)
        values = occ.chi() if metric == "chi" else occ.coincidence()
    elif metric in PEAK_STATISTICS:
        values = episode_peak_stats(episodes, n, burn_in, t_end)[PEAK_STATISTICS[metric]]
    else:
        raise InputError(f"metric: {metric!r} is unknown; allowed: one of {', '.join(METRICS)}")
    return values, episodes
