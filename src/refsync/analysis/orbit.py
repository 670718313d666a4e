"""The synchronized periodic orbit and its stability.

For identical cases the synchronized orbit lies on the diagonal T_1 = ... = T_N: all valves
open together at T_u and close together at T_l. Its *cut-out state* (all T_i = T_l, valves
just closed, pressure p) is a fixed point of the one-dimensional return map p -> g(p), found
by bracketed root finding (Brent's method, :func:`refsync.analysis.roots.brentq`) on
g(p) - p. The period is the time between cut-outs.

Stability has two parts:

* ``pressure_multiplier`` g'(p*): the return map's derivative along the diagonal
  (central finite difference);
* ``offset_multiplier``: the per-period contraction factor of a small offset between the
  cases. One case is started a little warmer than the others, and the signed lag between its
  opening and case 1's opening is followed over the periods; the ratio of successive lags
  converges to the Floquet-type multiplier of the return map in the offset direction.

``multiplier`` is the one of larger modulus; the orbit is asymptotically stable when it is
below 1 in modulus.

Simultaneous switchings (the corner of the band where all cases switch at once) count one
jump per case (``jumps_per_period`` = 2N); ``transitions_per_period`` counts distinct
switching instants (2 for the synchronized orbit, the paper's l = 2).

For plants with different cases the synchronized orbit is not on the diagonal; it is then found
by following the trajectory from a synchronized start until its return to the section "case 1
opens" converges, and the multiplier is estimated from the geometric convergence.

With a compressor rack the cut-out map is no longer one-dimensional: the section state also
holds the running stages and the controller's timer, and the orbit may pass the section q > 1
times per period (the rack's stage pattern repeating every q valve cycles). The orbit is then
found by following the trajectory from the synchronized start (every case at T_l, P = p_off,
``start_stages``) until the section state "case 1 opens" -- (T, P, stages, timer clipped at
min_step_s) -- repeats after q sections (q <= 8) to 1e-9; ``jumps_per_period`` counts valve
switchings and stage changes. ``pressure_multiplier`` is the geometric convergence rate of
that sequence per period (0 when it lands on the orbit in finitely many steps, as the rack's
thresholds and timer can make it), ``offset_multiplier`` the per-period contraction of a
small offset of case 2 (identical cases) as without a rack.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import SimulationError
from ..model.parameters import Plant
from ..simulation import simulate
from .roots import brentq


@dataclass
class OrbitResult:
    """The synchronized (T, l)-periodic orbit.

    Attributes
    ----------
    preset : plant name.
    period_s : s, period T.
    cut_out_state : [T_1, ..., T_N, P] at the cut-out (degrees C, bar).
    peak_pressure : bar, largest pressure on the orbit (at the cut-out for the presets).
    open_duration_s : s, time the valves stay open per period.
    jumps_per_period : jumps (one per case switching) per period.
    transitions_per_period : distinct switching instants per period.
    multiplier : dominant per-period multiplier; ``stable`` if its modulus is below 1.
    offset_multiplier, pressure_multiplier : the two parts (see the module docstring).
    """

    preset: str
    n_cases: int
    period_s: float
    cut_out_state: list
    cut_in_state: list
    peak_pressure: float
    open_duration_s: float
    jumps_per_period: int
    transitions_per_period: int
    multiplier: float
    offset_multiplier: float
    pressure_multiplier: float
    multiplier_error: float
    stable: bool
    method: str
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        cs = ", ".join(f"{x:.6g}" for x in self.cut_out_state)
        ci = ", ".join(f"{x:.6g}" for x in self.cut_in_state)
        return (f"synchronized orbit of {self.preset} (N={self.n_cases}):\n"
                f"  period            {self.period_s:.6f} s  (valves open {self.open_duration_s:.4f} s)\n"
                f"  cut-out state     ({cs})  [T_1..T_N degC, P bar]\n"
                f"  cut-in state      ({ci})\n"
                f"  peak pressure     {self.peak_pressure:.6f} bar\n"
                f"  switchings        {self.transitions_per_period} instants per period: a "
                f"(T_p, {self.transitions_per_period})-periodic orbit in the paper's terms "
                f"({self.jumps_per_period} valve jumps, one per case and instant)\n"
                f"  multiplier        {self.multiplier:.6g} (offset {self.offset_multiplier:.6g}, "
                f"pressure {self.pressure_multiplier:.3g}, +- {self.multiplier_error:.1g})\n"
                f"  stable            {'yes' if self.stable else 'no'}")


def _periods(plant: Plant, state, valves=None, periods: int = 3):
    """Deterministic events over a number of periods from ``state``."""
    c = plant.cases[0]
    # An upper bound on one period: closed warming from T_l to T_u plus a generous open time.
    t_closed = max(np.log((cc.b / cc.a - cc.T_l) / (cc.b / cc.a - cc.T_u)) / cc.a for cc in plant.cases)
    horizon = periods * 4.0 * t_closed + 10.0 * (1.0 / plant.alpha + 1.0 / max(c.a + c.c, 1e-12))
    # Arrays, not a DataFrame: the orbit's ~20 runs then need no pandas (see simulate).
    return simulate(plant, horizon, [state], valves=valves, progress=False,
                    table="numpy").events


def _cut_out_map(plant: Plant, p: float):
    """From the synchronized cut-out state with pressure p: (next cut-out pressure, period,
    the cut-in state, the open duration, peak P, the times of the period's events)."""
    N = plant.n_cases
    Tl = plant.cases[0].T_l
    ev = _periods(plant, [Tl] * N + [p], periods=1.5)
    t, valve = ev["t"], ev["valve"]
    closes = np.nonzero(valve == 0)[0]
    if len(closes) < N:
        raise SimulationError("the synchronized start did not return to the cut-out: "
                              "the valves never close (open equilibrium above T_l)")
    last = closes[N - 1]
    if not np.allclose(t[closes[:N]], t[last], rtol=0, atol=1e-9):
        raise SimulationError("the cases did not stay synchronized from the diagonal")
    first_open = np.nonzero(valve == 1)[0][0]
    t_in = float(t[first_open])
    period = float(t[last])
    cut_in = np.array([ev[f"T_{i}"][first_open] for i in range(1, N + 1)]
                      + [ev["P"][first_open]], dtype=float)
    return float(ev["P"][last]), period, cut_in, period - t_in, t[: 2 * N]


def find_orbit(plant: Plant, offset: float = 1e-4) -> OrbitResult:
    """The synchronized periodic orbit of ``plant`` and its stability.

    Parameters
    ----------
    plant : a plant; for identical cases the diagonal method is used, else the section method.
    offset : degrees C, initial temperature offset used to measure the offset multiplier.
    """
    plant = plant.validated()
    if plant.compressor is not None:
        return _orbit_with_rack(plant, offset)
    if not plant.identical_cases():
        return _orbit_by_section(plant)
    N = plant.n_cases
    c = plant.cases[0]
    p_max = (plant.beta + sum(cc.m for cc in plant.cases)) / plant.alpha
    p_min = plant.beta / plant.alpha
    g = lambda p: _cut_out_map(plant, p)[0] - p  # noqa: E731
    lo, hi = max(p_min, 0.0), p_max
    p_star = brentq(g, lo, hi, xtol=1e-14, rtol=1e-15, maxiter=200)
    p_next, period, cut_in, open_dur, ev = _cut_out_map(plant, p_star)
    # Peak pressure: P rises while any valve is open and decays while all are closed, so the
    # orbit's maximum is at the cut-out.
    peak = p_star
    h = 1e-6 * max(1.0, p_star)
    pressure_mult = (_cut_out_map(plant, p_star + h)[0] - _cut_out_map(plant, p_star - h)[0]) / (2 * h)
    notes = []
    if N >= 2:
        m1 = _offset_multiplier(plant, p_star, period, offset)
        m2 = _offset_multiplier(plant, p_star, period, offset / 10)
        offset_mult = m2
        err = abs(m1 - m2)
    else:
        offset_mult, err = 0.0, 0.0
        notes.append("one case: no offset between cases")
    mult = offset_mult if abs(offset_mult) >= abs(pressure_mult) else pressure_mult
    jumps = 2 * N
    return OrbitResult(
        preset=plant.name, n_cases=N, period_s=period,
        cut_out_state=[float(c.T_l)] * N + [float(p_star)],
        cut_in_state=[float(x) for x in cut_in], peak_pressure=float(peak),
        open_duration_s=float(open_dur), jumps_per_period=jumps,
        transitions_per_period=int(np.unique(np.round(ev, 9)).size),
        multiplier=float(mult), offset_multiplier=float(offset_mult),
        pressure_multiplier=float(pressure_mult), multiplier_error=float(err),
        stable=bool(abs(mult) + err < 1.0), method="diagonal", notes=notes)


def opening_lags(events, n_cases: int, case: int = 2):
    """Signed lag (s) between case ``case``'s and case 1's openings, one per period
    (``events`` a DataFrame or a dict of column arrays)."""
    t, opens, which = np.asarray(events["t"]), np.asarray(events["valve"]) == 1, \
        np.asarray(events["case"])
    t1 = t[opens & (which == 1)]
    tc = t[opens & (which == case)]
    k = min(len(t1), len(tc))
    return tc[:k] - t1[:k]


def _offset_multiplier(plant: Plant, p_star: float, period: float, offset: float) -> float:
    N = plant.n_cases
    c = plant.cases[0]
    state = [c.T_l] * N + [p_star]
    state[1] = c.T_l + offset  # case 2 warmer: it cut out earlier and opens first
    ev = _periods(plant, state, periods=8)
    lags = opening_lags(ev, N, case=2)[:7]
    # The first period carries the pressure transient; lags merged into one instant (a
    # contraction below the tie tolerance) end the usable sequence.
    usable = np.nonzero(lags == 0.0)[0]
    lags = lags[: usable[0]] if len(usable) else lags
    if len(lags) < 4:
        raise SimulationError("could not follow the offset between the cases for 4 periods")
    ratios = lags[2:] / lags[1:-1]
    return float(np.median(ratios))


def _orbit_by_section(plant: Plant, max_periods: int = 4000) -> OrbitResult:
    """Heterogeneous cases: follow the trajectory from the synchronized start until the state
    at case 1's openings converges to a fixed point of the section map."""
    N = plant.n_cases
    Tl = max(cc.T_l for cc in plant.cases)
    start = [max(Tl, cc.T_l) for cc in plant.cases] + [plant.beta / plant.alpha]
    t_closed = max(np.log((cc.b / cc.a - cc.T_l) / (cc.b / cc.a - cc.T_u)) / cc.a for cc in plant.cases)
    run = simulate(plant, max_periods * 1.2 * t_closed, [start], progress=False)
    ev = run.events
    cols = [f"T_{i}" for i in range(1, N + 1)] + ["P"]
    sec = ev[(ev["case"] == 1) & (ev["valve"] == 1)]
    X = sec[cols].to_numpy()
    times = sec["t"].to_numpy()
    d = np.linalg.norm(np.diff(X, axis=0), axis=1)
    conv = np.nonzero(d < 1e-10 * (1 + np.linalg.norm(X[1:], axis=1)))[0]
    if len(conv) == 0:
        raise SimulationError(f"no periodic orbit found within {max_periods} periods "
                              "(the cases do not lock)")
    k = int(conv[0]) + 1
    period = float(times[k] - times[k - 1])
    between = ev[(ev["t"] >= times[k - 1]) & (ev["t"] < times[k])]
    ratios = d[1:k] / d[: k - 1]
    ratios = ratios[np.isfinite(ratios) & (d[: k - 1] > 1e-8)]
    mult = float(np.median(ratios[-5:])) if len(ratios) else 0.0
    closes = between[between["valve"] == 0]
    cut = closes.iloc[-1] if len(closes) else between.iloc[-1]
    # States read off switchings sit on a facet up to rounding (1e-17 K): clip into the bands
    # so that they are valid initial states.
    lo = np.array([cc.T_l for cc in plant.cases] + [0.0])
    hi = np.array([cc.T_u for cc in plant.cases] + [np.inf])
    cut_state = np.clip(cut[cols].to_numpy(float), lo, hi)
    return OrbitResult(
        preset=plant.name, n_cases=N, period_s=period,
        cut_out_state=[float(x) for x in cut_state],
        cut_in_state=[float(x) for x in np.clip(X[k], lo, hi)],
        peak_pressure=float(between["P"].max()), open_duration_s=float("nan"),
        jumps_per_period=int(len(between)), transitions_per_period=int(between["t"].round(9).nunique()),
        multiplier=mult, offset_multiplier=mult, pressure_multiplier=float("nan"),
        multiplier_error=float(np.std(ratios[-5:])) if len(ratios) else 0.0,
        stable=bool(abs(mult) < 1.0), method="section",
        notes=["heterogeneous cases: orbit found by convergence of the section map"])


def _orbit_with_rack(plant: Plant, offset: float = 1e-4, max_periods: int = 3000,
                     max_q: int = 8, tol: float = 1e-9) -> OrbitResult:
    """The synchronized orbit of a plant with a rack (see the module docstring)."""
    N = plant.n_cases
    rack = plant.compressor
    start = [cc.T_l for cc in plant.cases] + [rack.p_off]
    t_closed = max(np.log((cc.b / cc.a - cc.T_l) / (cc.b / cc.a - cc.T_u)) / cc.a
                   for cc in plant.cases)
    horizon = max_periods * 1.2 * t_closed
    ev = simulate(plant, horizon, [start], progress=False).events
    cols = [f"T_{i}" for i in range(1, N + 1)] + ["P"]
    sec = ev[(ev["case"] == 1) & (ev["valve"] == 1)]
    if len(sec) < 4 * max_q:
        raise SimulationError("the rack's trajectory opened case 1 too rarely to find an orbit")
    stage_t = ev.loc[ev["case"] == 0, "t"].to_numpy()
    times = sec["t"].to_numpy()
    last = np.searchsorted(stage_t, times, side="right") - 1
    tau = np.where(last >= 0, times - stage_t[np.maximum(last, 0)], np.inf)
    Z = np.column_stack([sec[cols].to_numpy(), np.minimum(tau, rack.min_step_s)])
    S = sec["stages"].to_numpy()
    scale = 1.0 + np.abs(Z).max(axis=1)
    best = None
    for q in range(1, max_q + 1):
        d = np.linalg.norm(Z[q:] - Z[:-q], axis=1)
        ok = np.nonzero((d < tol * scale[q:]) & (S[q:] == S[:-q]))[0]
        if len(ok) and (best is None or ok[0] + q < best[1] + best[0]):
            best = (q, int(ok[0]), d)
        if best is not None and best[0] == q:
            break
    if best is None:
        raise SimulationError(f"no periodic orbit of the rack found within {max_periods} "
                              f"periods and {max_q} valve cycles per period (the stages' "
                              "pattern does not repeat: quasi-periodic or longer)")
    q, k, d = best
    t0, t1 = times[k], times[k + q]
    between = ev[(ev["t"] >= t0) & (ev["t"] < t1)]
    # Convergence rate of the section sequence, per period (q sections).
    dd = d[: k + 1]
    ratios = dd[q:] / dd[:-q] if len(dd) > q else np.array([])
    ratios = ratios[np.isfinite(ratios) & (dd[:-q] > 1e-7)] if len(ratios) else ratios
    pressure_mult = float(np.median(ratios[-5:])) if len(ratios) else 0.0
    closes = between[between["valve"] == 0]
    closes = closes[closes["case"] >= 1]
    cut = closes.iloc[-1] if len(closes) else between.iloc[-1]
    lo = np.array([cc.T_l for cc in plant.cases] + [0.0])
    hi = np.array([cc.T_u for cc in plant.cases] + [np.inf])
    cut_state = np.clip(cut[cols].to_numpy(float), lo, hi)
    notes = [f"compressor rack: {q} valve cycle(s) per period, "
             f"{int(((between['case'] == 0) & (between['valve'] == 1)).sum())} stage start(s) "
             f"per period; stages {int(between['stages'].min())}..{int(between['stages'].max())}"]
    offset_mult, err = 0.0, 0.0
    if N >= 2 and plant.identical_cases():
        m1 = _rack_offset_multiplier(plant, cut_state, int(cut["stages"]), offset, q)
        m2 = _rack_offset_multiplier(plant, cut_state, int(cut["stages"]), offset / 10, q)
        offset_mult, err = m2, abs(m1 - m2)
    elif N >= 2:
        notes.append("heterogeneous cases: only the section's convergence rate is measured")
    mult = offset_mult if abs(offset_mult) >= abs(pressure_mult) else pressure_mult
    opens = between[(between["case"] >= 1) & (between["valve"] == 1)]
    return OrbitResult(
        preset=plant.name, n_cases=N, period_s=float(t1 - t0),
        cut_out_state=[float(x) for x in cut_state],
        cut_in_state=[float(x) for x in np.clip(Z[k, :N + 1], lo, hi)],
        peak_pressure=float(between["P"].max()),
        open_duration_s=float(cut["t"] - opens["t"].iloc[0]) if q == 1 else float("nan"),
        jumps_per_period=int(len(between)),
        transitions_per_period=int(between["t"].round(9).nunique()),
        multiplier=float(mult), offset_multiplier=float(offset_mult),
        pressure_multiplier=pressure_mult, multiplier_error=float(err),
        stable=bool(abs(mult) + err < 1.0), method="rack-section", notes=notes)


def _rack_offset_multiplier(plant: Plant, cut_state, stages: int, offset: float, q: int) -> float:
    """Per-period (q valve cycles) contraction of an offset of case 2 from the rack orbit's
    cut-out state (the timer starts expired, a transient that the later ratios forget)."""
    state = list(cut_state)
    state[1] = plant.cases[1].T_l + offset
    t_closed = max(np.log((cc.b / cc.a - cc.T_l) / (cc.b / cc.a - cc.T_u)) / cc.a
                   for cc in plant.cases)
    cycles = 6 * q + 2
    run = simulate(plant, cycles * 2.0 * t_closed, [state], progress=False, stages=stages)
    lags = opening_lags(run.events[run.events["case"] >= 1], plant.n_cases, case=2)
    zero = np.nonzero(lags == 0.0)[0]
    lags = lags[: zero[0]] if len(zero) else lags
    if len(lags) < 2 * q + 2:
        raise SimulationError("could not follow the offset between the cases on the rack's orbit")
    ratios = lags[2 * q:] / lags[q:-q]
    return float(np.median(ratios))
