"""A generic, slow, pure-Python reference simulator for affine hybrid systems.

Event-driven and exact up to root finding: on each interval the flow is the closed form
``expm(s M) [x; 1]`` of :class:`~refsync.hybrid.modes.AffineMode`; each active facet's
signed distance u(x(s)) is scanned on a grid of step ``scan_fraction / rho(A)`` (rho the
spectral radius, so the grid resolves the fastest rate) until it changes sign, and the
crossing is then refined by :func:`scipy.optimize.brentq` to about 1e-13 relative.

Semantics of simultaneous switchings: every facet reached within ``tie_tol`` of the first
crossing switches at that same instant t, in increasing facet order (the order of
``system.facets(delta)``), one jump each; a facet that the earlier jumps of the instant
make inactive does not switch. A facet already reached at the start of an interval
(u >= 0) switches at once. More than ``2 * len(facets) + 2`` jumps at one instant is a Zeno
execution and raises :class:`refsync.errors.ZenoError`.

Limitation (of the scan): a facet touched and left again within one grid step is missed;
the flows of the refrigeration model cross each level at most twice, far apart on this grid.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..errors import ZenoError
from .system import HybridSystem, HybridTrajectory

WINDOW = 64  # grid steps scanned per matrix exponential (re-anchored to bound rounding)


def simulate(system: HybridSystem, x0, t_end: float, mode0=None, t0: float = 0.0, *,
             max_jumps: int | None = None, scan_fraction: float = 0.05,
             max_step: float = math.inf, rtol: float = 1e-13, tie_tol: float = 1e-11
             ) -> HybridTrajectory:
    """Simulate one trajectory of ``system`` on [t0, t_end] seconds.

    Parameters
    ----------
    system : the hybrid system.
    x0 : initial state, shape (n,).
    t_end : s, end of the horizon.
    mode0 : initial mode (default ``system.initial_mode(x0)``).
    t0 : s, initial time.
    max_jumps : stop after this many jumps (the trajectory then ends at the last jump).
    scan_fraction : grid step of the sign scan, in units of the mode's fastest time scale.
    max_step : s, upper bound of the grid step (for modes with slow or nilpotent A).
    rtol : relative accuracy of the switching times (brentq).
    tie_tol : relative tolerance (of the time since the interval start, and at least
        ``tie_tol`` seconds) within which crossings count as simultaneous.

    Returns
    -------
    HybridTrajectory
    """
    x = np.array(x0, dtype=float)
    if x.shape != (system.dim,):
        raise ValueError(f"x0 has shape {x.shape}; allowed: ({system.dim},)")
    delta = system.initial_mode(x) if mode0 is None else mode0
    traj = HybridTrajectory(system=system, times=[float(t0)], states=[x.copy()], modes=[delta],
                            facets=[], t_end=float(t_end))
    t = float(t0)
    at_instant = 0  # jumps so far at time t (to detect Zeno executions)
    while t < t_end:
        if max_jumps is not None and traj.n_jumps >= max_jumps:
            traj.t_end = t
            break
        mode = system.mode(delta)
        facets = system.facets(delta)
        s_hit, hits = _first_crossing(mode, facets, x, t_end - t, scan_fraction, max_step, rtol,
                                      tie_tol)
        if not hits:
            break
        x = mode.flow(x, s_hit)
        at_instant = at_instant if s_hit == 0.0 else 0
        t = t + s_hit
        if at_instant > 2 * len(facets) + 2:
            raise ZenoError(f"{system.name}: {at_instant} jumps at t = {t:.12g} s (a Zeno "
                            "execution); allowed: guards that a reset mode does not meet at once")
        for q in hits:  # increasing facet order, each facet once
            facet = facets[q]
            if facet not in system.facets(delta):
                continue  # an earlier jump of this instant made it inactive
            x, delta = system.reset(delta, facet)(x)
            traj.times.append(t)
            traj.states.append(x.copy())
            traj.modes.append(delta)
            traj.facets.append(facet)
            at_instant += 1
            if max_jumps is not None and traj.n_jumps >= max_jumps:
                break
    return traj


def _first_crossing(mode, facets, x, horizon, scan_fraction, max_step, rtol, tie_tol):
    """(s, facet indices): the first time s in [0, horizon] some facet is reached, and every
    facet reached within the tie tolerance of it, in facet order; (horizon, []) if none."""
    if not facets:
        return horizon, []
    u0 = np.array([f.distance(x) for f in facets])
    if (u0 >= 0).any():
        return 0.0, [q for q in range(len(facets)) if u0[q] >= 0]
    h = min(scan_fraction / mode.rate_scale, max_step, horizon)
    idx = np.array([f.index for f in facets])
    lev = np.array([f.level for f in facets])
    sgn = np.array([f.direction for f in facets], dtype=float)
    s_a = 0.0
    while s_a < horizon:
        steps = min(WINDOW, max(1, math.ceil((horizon - s_a) / h - 1e-9)))
        s_b = min(s_a + steps * h, horizon)
        hh = (s_b - s_a) / steps
        xa = x if s_a == 0.0 else mode.flow(x, s_a)
        grid = mode.flow_grid(xa, hh, steps)
        u = sgn * (grid[:, idx] - lev)
        crossed = np.nonzero((u[1:] >= 0).any(axis=0))[0]
        if len(crossed):
            roots = {}
            for q in crossed:
                k = int(np.argmax(u[1:, q] >= 0)) + 1
                roots[q] = _root(mode, facets[q], x, s_a + (k - 1) * hh, s_a + k * hh, rtol)
            s_min = min(roots.values())
            tol = max(tie_tol, tie_tol * s_min)
            # A facet whose crossing lies just past the window still ties.
            x_tol = mode.flow(x, s_min + tol)
            hits = [q for q in range(len(facets))
                    if (q in roots and roots[q] <= s_min + tol) or
                    (q not in roots and facets[q].distance(x_tol) >= 0)]
            return s_min, hits
        s_a = s_b
    return horizon, []


def _root(mode, facet, x, lo, hi, rtol):
    """First s in (lo, hi] with u(x(s)) = 0, where the grid saw u(lo) < 0 <= u(hi)."""
    u = lambda s: facet.distance(mode.flow(x, s))  # noqa: E731
    ulo, uhi = u(lo), u(hi)
    if uhi < 0:  # grid rounding put a grazing crossing a hair too early: accept hi
        return hi
    if ulo >= 0:
        return lo
    return brentq(u, lo, hi, xtol=1e-14, rtol=rtol, maxiter=200)
