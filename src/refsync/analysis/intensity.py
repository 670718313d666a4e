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
"""
from __future__ import annotations

import json
import math

import numpy as np
from numba import njit, prange

from .. import __version__
from .. import validation as v
from ..errors import InputError
from ..kernels.flows import open_critical, pressure, rate, temp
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

# Gauss-Kronrod (3, 7): Kronrod nodes on [-1, 1] (the Gauss-3 nodes are 0 and +-XGK7[1]).
_XK7 = np.array([-0.9604912687080202, -0.7745966692414834, -0.4342437493468026, 0.0,
                 0.4342437493468026, 0.7745966692414834, 0.9604912687080202])
_WK7 = np.array([0.1046562260264672, 0.2684880898683334, 0.4013974147759622,
                 0.4509165386584741, 0.4013974147759622, 0.2684880898683334,
                 0.1046562260264672])
_WG3 = np.array([0.5555555555555556, 0.8888888888888888, 0.5555555555555556])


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
# Compiled kernel of the exact estimator (plain arrays only)
# ---------------------------------------------------------------------------------------------

@njit(cache=True)
def _coord(c, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha):
    """Coordinate c (0..N-1: T_c, N: P) at relative time s of the segment."""
    if c == N:
        return pressure(Pinf, dP, alpha, s)
    return temp(X0[c], V[c], a[c], b[c], k[c], g[c], f[c], Pinf, dP, alpha, s)


@njit(cache=True)
def _dcoord(c, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha):
    """Time derivative of coordinate c at relative time s (per second)."""
    P = pressure(Pinf, dP, alpha, s)
    if c == N:
        return -alpha * (P - Pinf)
    Tc = temp(X0[c], V[c], a[c], b[c], k[c], g[c], f[c], Pinf, dP, alpha, s)
    return rate(Tc, V[c], a[c], b[c], k[c], g[c], f[c], P)


@njit(cache=True)
def _speed2(cx, cy, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha):
    """Speed of the projected curve (x, y) at relative time s."""
    dx = _dcoord(cx, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha)
    dy = _dcoord(cy, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha)
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _gk7(cx, cy, N, lo, hi, X0, V, a, b, k, g, f, Pinf, dP, alpha, XK, WK, WG):
    """Kronrod-7 value of the projected arc length on [lo, hi] and |Kronrod - Gauss-3|."""
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    K = 0.0
    G = 0.0
    for q in range(7):
        y = _speed2(cx, cy, N, c + h * XK[q], X0, V, a, b, k, g, f, Pinf, dP, alpha)
        K += WK[q] * y
        if q == 1:
            G += WG[0] * y
        elif q == 3:
            G += WG[1] * y
        elif q == 5:
            G += WG[2] * y
    return K * h, abs(K - G) * h


@njit(cache=True)
def _arclength(cx, cy, N, lo, hi, X0, V, a, b, k, g, f, Pinf, dP, alpha, XK, WK, WG, rtol, atol):
    """Projected arc length on [lo, hi]: GK(3, 7) on 2^m equal pieces, m raised until the
    summed error estimate is below tolerance. Returns (length, error estimate)."""
    m = 1
    while True:
        tot = 0.0
        err = 0.0
        w = (hi - lo) / m
        for q in range(m):
            L, e = _gk7(cx, cy, N, lo + q * w, lo + (q + 1) * w, X0, V, a, b, k, g, f, Pinf,
                        dP, alpha, XK, WK, WG)
            tot += L
            err += e
        if err <= rtol * tot + atol or m >= 1024:
            return tot, err
        m *= 2


@njit(cache=True)
def _vd(c, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha):
    """(value, time derivative) of coordinate c at relative time s."""
    P = pressure(Pinf, dP, alpha, s)
    if c == N:
        return P, -alpha * (P - Pinf)
    Tc = temp(X0[c], V[c], a[c], b[c], k[c], g[c], f[c], Pinf, dP, alpha, s)
    return Tc, rate(Tc, V[c], a[c], b[c], k[c], g[c], f[c], P)


@njit(cache=True)
def _root(c, N, level, lo, hi, v_lo, d_lo, step_tol, X0, V, a, b, k, g, f, Pinf, dP, alpha):
    """Time in [lo, hi] at which coordinate c, monotone there, equals ``level``, and the
    derivative there (approximate for Newton roots). ``v_lo``, ``d_lo``: value and derivative
    at lo (the previous crossing, close by)."""
    if c == N:
        # P = Pinf + dP exp(-alpha s): closed-form inverse.
        if dP != 0.0:
            r = (level - Pinf) / dP
            if r > 0.0:
                s = min(max(-math.log(r) / alpha, lo), hi)
                return s, -alpha * (level - Pinf)
    elif V[c] == 0:
        # Closed case: T = b/a + (T0 - b/a) exp(-a s).
        Ts = b[c] / a[c]
        r = (level - Ts) / (X0[c] - Ts)
        if r > 0.0:
            s = min(max(-math.log(r) / a[c], lo), hi)
            return s, -a[c] * level + b[c]
    # Open case: Newton from lo, safeguarded by bisection of the bracket [lo, hi]. Newton
    # converges quadratically, so once a step is below step_tol the error of the stepped
    # iterate is of order step_tol^2 / (time scale of the flow): stop there.
    up = v_lo < level
    x = lo
    fx = v_lo - level
    d = d_lo
    for _ in range(100):
        xn = x - fx / d if d != 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        elif abs(xn - x) <= step_tol:
            return xn, d
        x = xn
        val, d = _vd(c, N, x, X0, V, a, b, k, g, f, Pinf, dP, alpha)
        fx = val - level
        if fx == 0.0:
            return x, d
        if (fx < 0.0) == up:
            lo = x
        else:
            hi = x
        if hi - lo <= step_tol:
            return 0.5 * (lo + hi), d
    return x, d


@njit(cache=True)
def _crossings(c, N, s0, s1, edges, X0, V, a, b, k, g, f, Pinf, dP, alpha, buf, bufc):
    """Times in (s0, s1) at which coordinate c crosses a cell edge, ascending, into buf, and
    the index of the cell entered (-1 or n_cells: outside the grid) into bufc. Returns their
    number."""
    # Monotone pieces: an open case's temperature has at most one critical point.
    c1 = s1
    c2 = s1
    if c < N and V[c] == 1:
        sc = open_critical(X0[c], k[c], g[c], f[c], Pinf, dP, alpha)
        if s0 < sc < s1:
            c1 = sc
    n = 0
    ne = edges.shape[0]
    lo = s0
    for p in range(2):
        hi = c1 if p == 0 else c2
        if hi <= lo:
            continue
        v0, d0 = _vd(c, N, lo, X0, V, a, b, k, g, f, Pinf, dP, alpha)
        v1 = _coord(c, N, hi, X0, V, a, b, k, g, f, Pinf, dP, alpha)
        tol = 1e-9 * (hi - lo)
        prev = lo
        if v1 > v0:
            i0 = np.searchsorted(edges, v0, side="right")
            i1 = min(np.searchsorted(edges, v1, side="left"), ne)
            for q in range(i0, i1):
                prev, d0 = _root(c, N, edges[q], prev, hi, v0, d0, tol, X0, V, a, b, k, g, f,
                                 Pinf, dP, alpha)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q
                n += 1
        elif v1 < v0:
            i0 = np.searchsorted(edges, v1, side="right")
            i1 = min(np.searchsorted(edges, v0, side="left"), ne)
            for q in range(i1 - 1, i0 - 1, -1):
                prev, d0 = _root(c, N, edges[q], prev, hi, v0, d0, tol, X0, V, a, b, k, g, f,
                                 Pinf, dP, alpha)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q - 1
                n += 1
        lo = hi
    return n


@njit(cache=True)
def _cell(x, edges):
    """Index of the cell holding x ([lo, hi) cells, the last closed), or -1 outside. The
    edges are uniform: the index is computed, then corrected against the stored edges."""
    n = edges.shape[0] - 1
    if not (edges[0] <= x <= edges[n]):
        return -1
    i = int((x - edges[0]) / (edges[n] - edges[0]) * n)
    if i > n - 1:
        i = n - 1
    while i > 0 and x < edges[i]:
        i -= 1
    while i < n - 1 and x >= edges[i + 1]:
        i += 1
    return i


@njit(cache=True)
def _xyv(cx, cy, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha):
    """(x, y, projected speed) at relative time s, sharing P between the coordinates."""
    P = pressure(Pinf, dP, alpha, s)
    if cx == N:
        x = P
        dx = -alpha * (P - Pinf)
    else:
        x = temp(X0[cx], V[cx], a[cx], b[cx], k[cx], g[cx], f[cx], Pinf, dP, alpha, s)
        dx = rate(x, V[cx], a[cx], b[cx], k[cx], g[cx], f[cx], P)
    if cy == N:
        y = P
        dy = -alpha * (P - Pinf)
    else:
        y = temp(X0[cy], V[cy], a[cy], b[cy], k[cy], g[cy], f[cy], Pinf, dP, alpha, s)
        dy = rate(y, V[cy], a[cy], b[cy], k[cy], g[cy], f[cy], P)
    return x, y, math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _segment(cx, cy, N, s0, s1, X0, V, a, b, k, g, f, Pinf, dP, alpha, ex, ey, want_len,
             out_len, out_time, bx, by, bxc, byc, XK, WK, WG, rtol, atol):
    """Add one segment's time (s) per cell into out_time and, if want_len, its projected arc
    length into out_len. Returns (length outside, time outside, quadrature error estimate).

    Arc length of a piece [u0, u1] inside one cell: Simpson's rule on the halves (5 points,
    the end points shared with the neighbouring pieces) extrapolated with the whole-piece
    Simpson value (Richardson, sixth order); |S_halves - S_whole| / 15 estimates the error of
    S_halves and bounds the extrapolated value's. A piece whose estimate exceeds the
    tolerance is integrated by the adaptive Gauss-Kronrod rule instead.
    """
    nx = _crossings(cx, N, s0, s1, ex, X0, V, a, b, k, g, f, Pinf, dP, alpha, bx, bxc)
    ny = _crossings(cy, N, s0, s1, ey, X0, V, a, b, k, g, f, Pinf, dP, alpha, by, byc)
    ncx = ex.shape[0] - 1
    ncy = ey.shape[0] - 1
    o_len = 0.0
    o_time = 0.0
    err = 0.0
    ix = 0
    iy = 0
    u0 = s0
    f0 = 0.0
    if want_len:
        f0 = _xyv(cx, cy, N, s0, X0, V, a, b, k, g, f, Pinf, dP, alpha)[2]
    # The cell of the first piece, from its midpoint; later cells follow from the crossings
    # (each shifts one index by one), so no point has to be located again.
    u_first = s1
    if nx > 0:
        u_first = bx[0]
    if ny > 0 and by[0] < u_first:
        u_first = by[0]
    xm, ym, fm = _xyv(cx, cy, N, 0.5 * (s0 + u_first), X0, V, a, b, k, g, f, Pinf, dP, alpha)
    i = _cell(xm, ex)
    if i < 0 and xm > ex[ncx]:
        i = ncx
    j = _cell(ym, ey)
    if j < 0 and ym > ey[ncy]:
        j = ncy
    while True:
        # Next boundary: the earlier of the two crossing lists, or the segment's end.
        ni = i
        nj = j
        if ix < nx and (iy >= ny or bx[ix] <= by[iy]):
            u1 = bx[ix]
            ni = bxc[ix]
            ix += 1
        elif iy < ny:
            u1 = by[iy]
            nj = byc[iy]
            iy += 1
        else:
            u1 = s1
        if u1 > u0:
            h = u1 - u0
            val = 0.0
            if want_len:
                fm = _xyv(cx, cy, N, u0 + 0.5 * h, X0, V, a, b, k, g, f, Pinf, dP, alpha)[2]
                f1 = _xyv(cx, cy, N, u1, X0, V, a, b, k, g, f, Pinf, dP, alpha)[2]
                fa = _xyv(cx, cy, N, u0 + 0.25 * h, X0, V, a, b, k, g, f, Pinf, dP, alpha)[2]
                fb = _xyv(cx, cy, N, u0 + 0.75 * h, X0, V, a, b, k, g, f, Pinf, dP, alpha)[2]
                S1 = h / 6.0 * (f0 + 4.0 * fm + f1)
                S2 = h / 12.0 * (f0 + 4.0 * fa + 2.0 * fm + 4.0 * fb + f1)
                e = abs(S2 - S1) / 15.0
                val = S2 + (S2 - S1) / 15.0
                if e > rtol * abs(val) + atol:
                    val, e = _arclength(cx, cy, N, u0, u1, X0, V, a, b, k, g, f, Pinf, dP,
                                        alpha, XK, WK, WG, rtol, atol)
                err += e
                f0 = f1
            if 0 <= i < ncx and 0 <= j < ncy:
                out_len[i, j] += val
                out_time[i, j] += h
            else:
                o_len += val
                o_time += h
            u0 = u1
        i = ni
        j = nj
        if u1 >= s1 and ix >= nx and iy >= ny:
            break
    return o_len, o_time, err


# Fast path. On a segment each coordinate is a sum of exponentials,
#     c(s) = A + B exp(-r s) + C exp(-alpha s):
# P: A = Pinf, B = 0, C = dP; a closed case: A = b/a, B = T0 - b/a, r = a, C = 0; an open case:
# A = (g Pinf + f) / k, C = g dP / (k - alpha), B = T0 - A - C, r = k. With it a point costs
# one exponential per rate, and the points inside a piece are reached by multiplying the
# exponentials at its start by exp(-rate h / 4) (the piece's end is recomputed exactly). The
# open form loses digits as k -> 0 or k -> alpha (A, C large); there, or when
# |A| + |B| + |C| > FORM_COND (1 + |T0|) (an absolute error above ~1e-10 of the state), the
# segment goes through the generic path built on the guarded closed forms of
# refsync.kernels.flows.
FORM_COND = 1e6


@njit(cache=True)
def _form(c, N, X0, V, a, b, k, g, f, Pinf, dP, alpha):
    """(A, B, r, C, ok) of coordinate c on the segment (see above)."""
    if c == N:
        return Pinf, 0.0, 0.0, dP, True
    if V[c] == 0:
        Ts = b[c] / a[c]
        return Ts, X0[c] - Ts, a[c], 0.0, True
    kc = k[c]
    if abs(kc) < 1e-12 or abs(kc - alpha) < 1e-6 * alpha:
        return 0.0, 0.0, 0.0, 0.0, False
    A = (g[c] * Pinf + f[c]) / kc
    C = g[c] * dP / (kc - alpha)
    B = X0[c] - A - C
    return A, B, kc, C, abs(A) + abs(B) + abs(C) <= FORM_COND * (1.0 + abs(X0[c]))


@njit(cache=True)
def _fval(A, B, r, C, alpha, s):
    v = A
    if B != 0.0:
        v += B * math.exp(-r * s)
    if C != 0.0:
        v += C * math.exp(-alpha * s)
    return v


@njit(cache=True)
def _fder(A, B, r, C, alpha, s):
    d = 0.0
    if B != 0.0:
        d -= r * B * math.exp(-r * s)
    if C != 0.0:
        d -= alpha * C * math.exp(-alpha * s)
    return d


@njit(cache=True)
def _froot(A, B, r, C, alpha, level, lo, hi, v_lo, d_lo, step_tol):
    """Time in [lo, hi] where the monotone form equals ``level``, and the derivative there."""
    if B == 0.0 and C != 0.0:
        q = (level - A) / C
        if q > 0.0:
            return min(max(-math.log(q) / alpha, lo), hi), -alpha * (level - A)
    elif C == 0.0 and B != 0.0:
        q = (level - A) / B
        if q > 0.0:
            return min(max(-math.log(q) / r, lo), hi), -r * (level - A)
    up = v_lo < level
    x = lo
    fx = v_lo - level
    d = d_lo
    for _ in range(100):
        xn = x - fx / d if d != 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        elif abs(xn - x) <= step_tol:
            return xn, d
        x = xn
        eB = math.exp(-r * x)
        eA = math.exp(-alpha * x)
        fx = A + B * eB + C * eA - level
        d = -r * B * eB - alpha * C * eA
        if fx == 0.0:
            return x, d
        if (fx < 0.0) == up:
            lo = x
        else:
            hi = x
        if hi - lo <= step_tol:
            return 0.5 * (lo + hi), d
    return x, d


@njit(cache=True)
def _fcrossings(A, B, r, C, alpha, s0, s1, edges, buf, bufc):
    """As :func:`_crossings`, for a coordinate in exponential form."""
    c1 = s1
    if B != 0.0 and C != 0.0 and r != alpha:
        q = -alpha * C / (r * B)
        if q > 0.0:
            sc = math.log(q) / (alpha - r)
            if s0 < sc < s1:
                c1 = sc
    n = 0
    ne = edges.shape[0]
    lo = s0
    for p in range(2):
        hi = c1 if p == 0 else s1
        if hi <= lo:
            continue
        v0 = _fval(A, B, r, C, alpha, lo)
        d0 = _fder(A, B, r, C, alpha, lo)
        v1 = _fval(A, B, r, C, alpha, hi)
        tol = 1e-9 * (hi - lo)
        prev = lo
        if v1 > v0:
            i0 = np.searchsorted(edges, v0, side="right")
            i1 = min(np.searchsorted(edges, v1, side="left"), ne)
            for q in range(i0, i1):
                prev, d0 = _froot(A, B, r, C, alpha, edges[q], prev, hi, v0, d0, tol)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q
                n += 1
        elif v1 < v0:
            i0 = np.searchsorted(edges, v1, side="right")
            i1 = min(np.searchsorted(edges, v0, side="left"), ne)
            for q in range(i1 - 1, i0 - 1, -1):
                prev, d0 = _froot(A, B, r, C, alpha, edges[q], prev, hi, v0, d0, tol)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q - 1
                n += 1
        lo = hi
    return n


@njit(cache=True)
def _segment_fast(Ax, Bx, rx, Cx, Ay, By, ry, Cy, alpha, s0, s1, ex, ey, want_len, out_len,
                  out_time, bx, by, bxc, byc, rtol, atol):
    """:func:`_segment` for coordinates in exponential form. Returns (length outside, time
    outside, error estimate, number of pieces whose estimate exceeded the tolerance)."""
    nx = _fcrossings(Ax, Bx, rx, Cx, alpha, s0, s1, ex, bx, bxc)
    ny = _fcrossings(Ay, By, ry, Cy, alpha, s0, s1, ey, by, byc)
    ncx = ex.shape[0] - 1
    ncy = ey.shape[0] - 1
    u_first = s1
    if nx > 0:
        u_first = bx[0]
    if ny > 0 and by[0] < u_first:
        u_first = by[0]
    um = 0.5 * (s0 + u_first)
    xm = _fval(Ax, Bx, rx, Cx, alpha, um)
    ym = _fval(Ay, By, ry, Cy, alpha, um)
    i = _cell(xm, ex)
    if i < 0 and xm > ex[ncx]:
        i = ncx
    j = _cell(ym, ey)
    if j < 0 and ym > ey[ncy]:
        j = ncy
    # Exponentials at the start of the current piece, and speed there.
    ea = math.exp(-alpha * s0)
    eX = math.exp(-rx * s0)
    eY = math.exp(-ry * s0)
    kx = -rx * Bx
    cx_ = -alpha * Cx
    ky = -ry * By
    cy_ = -alpha * Cy
    f0 = math.sqrt((kx * eX + cx_ * ea) ** 2 + (ky * eY + cy_ * ea) ** 2)
    o_len = 0.0
    o_time = 0.0
    err = 0.0
    n_bad = 0
    ix = 0
    iy = 0
    u0 = s0
    while True:
        ni = i
        nj = j
        if ix < nx and (iy >= ny or bx[ix] <= by[iy]):
            u1 = bx[ix]
            ni = bxc[ix]
            ix += 1
        elif iy < ny:
            u1 = by[iy]
            nj = byc[iy]
            iy += 1
        else:
            u1 = s1
        if u1 > u0:
            h = u1 - u0
            val = 0.0
            if want_len:
                qa = math.exp(-alpha * 0.25 * h)
                qX = math.exp(-rx * 0.25 * h)
                qY = math.exp(-ry * 0.25 * h)
                fs0 = f0
                a1 = ea * qa
                X1 = eX * qX
                Y1 = eY * qY
                fa = math.sqrt((kx * X1 + cx_ * a1) ** 2 + (ky * Y1 + cy_ * a1) ** 2)
                a1 *= qa
                X1 *= qX
                Y1 *= qY
                fm = math.sqrt((kx * X1 + cx_ * a1) ** 2 + (ky * Y1 + cy_ * a1) ** 2)
                a1 *= qa
                X1 *= qX
                Y1 *= qY
                fb = math.sqrt((kx * X1 + cx_ * a1) ** 2 + (ky * Y1 + cy_ * a1) ** 2)
                ea = math.exp(-alpha * u1)
                eX = math.exp(-rx * u1)
                eY = math.exp(-ry * u1)
                f1 = math.sqrt((kx * eX + cx_ * ea) ** 2 + (ky * eY + cy_ * ea) ** 2)
                S1 = h / 6.0 * (fs0 + 4.0 * fm + f1)
                S2 = h / 12.0 * (fs0 + 4.0 * fa + 2.0 * fm + 4.0 * fb + f1)
                e = abs(S2 - S1) / 15.0
                val = S2 + (S2 - S1) / 15.0
                if e > rtol * abs(val) + atol:
                    n_bad += 1
                    val, e = _farc(kx, rx, cx_, ky, ry, cy_, alpha, u0, u1, rtol, atol)
                err += e
                f0 = f1
            if 0 <= i < ncx and 0 <= j < ncy:
                out_len[i, j] += val
                out_time[i, j] += h
            else:
                o_len += val
                o_time += h
            u0 = u1
        i = ni
        j = nj
        if u1 >= s1 and ix >= nx and iy >= ny:
            break
    return o_len, o_time, err, n_bad


@njit(cache=True)
def _farc(kx, rx, cx_, ky, ry, cy_, alpha, lo, hi, rtol, atol):
    """Adaptive composite Simpson-Richardson on [lo, hi] for a piece whose single-step
    estimate was too large: 2^m pieces, m raised until the summed estimate is below tolerance."""
    m = 2
    while True:
        w = (hi - lo) / m
        tot = 0.0
        err = 0.0
        for q in range(m):
            u0 = lo + q * w
            fv = np.empty(5)
            for p in range(5):
                u = u0 + 0.25 * w * p
                ea = math.exp(-alpha * u)
                fv[p] = math.sqrt((kx * math.exp(-rx * u) + cx_ * ea) ** 2 +
                                  (ky * math.exp(-ry * u) + cy_ * ea) ** 2)
            S1 = w / 6.0 * (fv[0] + 4.0 * fv[2] + fv[4])
            S2 = w / 12.0 * (fv[0] + 4.0 * fv[1] + 2.0 * fv[2] + 4.0 * fv[3] + fv[4])
            tot += S2 + (S2 - S1) / 15.0
            err += abs(S2 - S1) / 15.0
        if err <= rtol * abs(tot) + atol or m >= 4096:
            return tot, err
        m *= 2


@njit(cache=True)
def _segment_bounds(r, q, off, ev_t, ev_case, ev_valve, ev_x, X0, V, t0, t_end):
    """Start and end time (s) of segment q of trajectory r; sets X0 and V to its initial
    state and valves (segment 0: the caller's initial state)."""
    n_ev = off[r + 1] - off[r]
    ta = t0
    if q > 0:
        e = off[r] + q - 1
        ta = ev_t[e]
        for c in range(X0.shape[0]):
            X0[c] = ev_x[e, c]
        V[ev_case[e]] = ev_valve[e]
    tb = ev_t[off[r] + q] if q < n_ev else t_end
    return ta, tb


@njit(cache=True)
def _pinf(V, m, alpha, beta):
    p = beta
    for c in range(V.shape[0]):
        p += m[c] * V[c]
    return p / alpha


@njit(parallel=True, cache=True)
def exact_intensity_kernel(r0, r1, off, ev_t, ev_case, ev_valve, ev_x, init_x, init_v, t0,
                           t_end, t_lo, t_hi, cx, cy, ex, ey, a, b, k, g, f, m, alpha, beta,
                           want_len, rtol, atol, out, outside, err, n_generic):
    """Per-trajectory grids out[r - r0, 0] (projected arc length, if want_len) and
    out[r - r0, 1] (time, s) for trajectories r0 <= r < r1; outside[r, :] the same outside.

    Segment q of trajectory r starts at t0 in init_x[r] with valves init_v[r] (q = 0), or at
    event off[r] + q - 1 in its recorded state with the valves after it, and ends at the next
    event (t_end after the last). Only the part inside [t_lo, t_hi] (s) counts. ev_case is
    0-based. Segments whose exponential form is ill-conditioned are skipped and counted in
    n_generic[r], for :func:`exact_generic_kernel`.
    """
    N = init_x.shape[1] - 1
    for rr in prange(r1 - r0):
        r = r0 + rr
        V = init_v[r].copy()
        X0 = init_x[r].copy()
        bx = np.empty(2 * ex.shape[0] + 4)
        by = np.empty(2 * ey.shape[0] + 4)
        bxc = np.empty(2 * ex.shape[0] + 4, dtype=np.int64)
        byc = np.empty(2 * ey.shape[0] + 4, dtype=np.int64)
        grid = out[rr]
        for q in range(off[r + 1] - off[r] + 1):
            ta, tb = _segment_bounds(r, q, off, ev_t, ev_case, ev_valve, ev_x, X0, V, t0, t_end)
            lo = max(ta, t_lo)
            hi = min(tb, t_hi)
            if hi <= lo:
                if ta >= t_hi:
                    break
                continue
            Pinf = _pinf(V, m, alpha, beta)
            dP = X0[N] - Pinf
            Ax, Bx, rx, Cx, okx = _form(cx, N, X0, V, a, b, k, g, f, Pinf, dP, alpha)
            Ay, By, ry, Cy, oky = _form(cy, N, X0, V, a, b, k, g, f, Pinf, dP, alpha)
            if not (okx and oky):
                n_generic[r] += 1
                continue
            o1, o2, e2, nb = _segment_fast(Ax, Bx, rx, Cx, Ay, By, ry, Cy, alpha, lo - ta,
                                           hi - ta, ex, ey, want_len, grid[0], grid[1], bx,
                                           by, bxc, byc, rtol, atol)
            outside[r, 0] += o1
            outside[r, 1] += o2
            err[r] += e2


@njit(cache=True)
def exact_generic_kernel(r0, r1, off, ev_t, ev_case, ev_valve, ev_x, init_x, init_v, t0,
                         t_end, t_lo, t_hi, cx, cy, ex, ey, a, b, k, g, f, m, alpha, beta,
                         want_len, XK, WK, WG, rtol, atol, out, outside, err):
    """The segments :func:`exact_intensity_kernel` skipped, through the generic path (the
    guarded closed forms of refsync.kernels.flows, Newton on every crossing, adaptive
    quadrature). Compiled only when a plant needs it."""
    N = init_x.shape[1] - 1
    for rr in range(r1 - r0):
        r = r0 + rr
        V = init_v[r].copy()
        X0 = init_x[r].copy()
        bx = np.empty(2 * ex.shape[0] + 4)
        by = np.empty(2 * ey.shape[0] + 4)
        bxc = np.empty(2 * ex.shape[0] + 4, dtype=np.int64)
        byc = np.empty(2 * ey.shape[0] + 4, dtype=np.int64)
        grid = out[rr]
        for q in range(off[r + 1] - off[r] + 1):
            ta, tb = _segment_bounds(r, q, off, ev_t, ev_case, ev_valve, ev_x, X0, V, t0, t_end)
            lo = max(ta, t_lo)
            hi = min(tb, t_hi)
            if hi <= lo:
                if ta >= t_hi:
                    break
                continue
            Pinf = _pinf(V, m, alpha, beta)
            dP = X0[N] - Pinf
            okx = _form(cx, N, X0, V, a, b, k, g, f, Pinf, dP, alpha)[4]
            oky = _form(cy, N, X0, V, a, b, k, g, f, Pinf, dP, alpha)[4]
            if okx and oky:
                continue
            o1, o2, e2 = _segment(cx, cy, N, lo - ta, hi - ta, X0, V, a, b, k, g, f, Pinf, dP,
                                  alpha, ex, ey, want_len, grid[0], grid[1], bx, by, bxc, byc,
                                  XK, WK, WG, rtol, atol)
            outside[r, 0] += o1
            outside[r, 1] += o2
            err[r] += e2


@njit(cache=True)
def samples_intensity_kernel(T, P, valve, k0, k1, sdt, cx, cy, ex, ey, a, b, k, g, f, m, alpha,
                             beta, out, outside):
    """The paper's estimator: samples k0 <= k < k1 of each trajectory counted in their cells,
    out[r, 1] with weight sdt (time, s), out[r, 0] with sdt times the projected speed of the
    vector field at the sample with its valves (arc length); outside[r, :] the rest."""
    n = T.shape[0]
    N = T.shape[2]
    ncx = ex.shape[0] - 1
    ncy = ey.shape[0] - 1
    for r in range(n):
        for q in range(k0, k1):
            Pq = P[r, q]
            x = Pq if cx == N else T[r, q, cx]
            y = Pq if cy == N else T[r, q, cy]
            # Vector field at the sample.
            if cx == N or cy == N:
                dPq = beta - alpha * Pq
                for c in range(N):
                    dPq += m[c] * valve[r, q, c]
            if cx == N:
                dx = dPq
            else:
                dx = rate(x, valve[r, q, cx], a[cx], b[cx], k[cx], g[cx], f[cx], Pq)
            if cy == N:
                dy = dPq
            else:
                dy = rate(y, valve[r, q, cy], a[cy], b[cy], k[cy], g[cy], f[cy], Pq)
            w = sdt * math.sqrt(dx * dx + dy * dy)
            i = _cell(x, ex)
            j = _cell(y, ey)
            if i >= 0 and j >= 0:
                out[r, 0, i, j] += w
                out[r, 1, i, j] += sdt
            else:
                outside[r, 0] += w
                outside[r, 1] += sdt


@njit(cache=True)
def dense_kernel(ta, tb, X0, V, a, b, k, g, f, m, alpha, beta, times, out):
    """States at ``times`` (s, inside [ta, tb]) of one segment from state X0 at ta."""
    N = X0.shape[0] - 1
    Pinf = beta
    for c in range(N):
        Pinf += m[c] * V[c]
    Pinf /= alpha
    dP = X0[N] - Pinf
    for q in range(times.shape[0]):
        s = times[q] - ta
        for c in range(N + 1):
            out[q, c] = _coord(c, N, s, X0, V, a, b, k, g, f, Pinf, dP, alpha)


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
    arr = plant.as_arrays()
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
                ey, arr["a"], arr["b"], arr["k"], arr["g"], arr["f"], arr["m"],
                float(plant.alpha), float(plant.beta), bool(want_len))
        exact_intensity_kernel(*args, rtol, QUAD_ATOL, out, outside, err, n_generic)
        if n_generic[r0:r1].any():
            exact_generic_kernel(*args, _XK7, _WK7, _WG3, rtol, QUAD_ATOL, out, outside, err)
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
    arr = plant.as_arrays()
    n = result.n_trajectories
    nx, ny = ex.size - 1, ey.size - 1
    out = np.zeros((n, 2, nx, ny))
    outside = np.zeros((n, 2))
    # Views into the samples (no copies: they are hundreds of MB at the paper's setting).
    samples_intensity_kernel(np.asarray(s["T"].values, dtype=np.float64),
                             np.asarray(s["P"].values, dtype=np.float64),
                             np.asarray(s["valve"].values, dtype=np.int8), k0, k1, sdt,
                             cx, cy, ex, ey, arr["a"], arr["b"], arr["k"], arr["g"], arr["f"],
                             arr["m"], float(plant.alpha), float(plant.beta), out, outside)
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
    arr = plant.as_arrays()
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
        dense_kernel(starts[q], ends[q], X0, V, arr["a"], arr["b"], arr["k"], arr["g"], arr["f"],
                     arr["m"], float(plant.alpha), float(plant.beta), times, out)
        ts.append(times)
        xs.append(out)
    if not ts:
        return np.zeros(0), np.zeros((0, N + 1))
    return np.concatenate(ts), np.concatenate(xs)
