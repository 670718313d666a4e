"""Compiled kernels of the curve intensity (:mod:`refsync.analysis.intensity`).

The plant comes as the packed arrays of :mod:`refsync.kernels.layout`: ``cases``
(N, CASE_COLS), of which the columns CASE_A ... CASE_TU are read, and ``manifold`` (alpha,
beta). The event table comes in the
compressed-row form of ``analysis.intensity._events_arrays``: trajectory r's events are rows
off[r] <= e < off[r + 1] of ``ev_t`` (s), ``ev_case`` (0-based), ``ev_valve`` (the case's new
delta) and ``ev_x`` (state T_1 ... T_N, P after the event). A coordinate index c is 0..N-1 for
T_{c+1} (degrees C) and N for P (bar). Times inside a segment are relative to its start (s).

The estimators themselves (exact crossings, Simpson-Richardson pieces, the exponential form
and its generic fallback, the sample-counting estimator) are described in the docstring of
:mod:`refsync.analysis.intensity`.
"""
import math

import numpy as np
from numba import njit

from .flows import open_critical, pressure, rate, temp
from .layout import (CASE_A, CASE_B, CASE_F, CASE_G, CASE_K, CASE_M, MANIFOLD_ALPHA,
                     MANIFOLD_BETA)

# numba builds a CPython wrapper (unboxing the arguments) and a C-callable wrapper around every
# compiled function unless told not to. The helpers here are called from the kernels only and
# need neither (they cannot be called from Python); the kernels, called from Python, need no
# C-callable wrapper (used only where a function is passed as a first-class value).
helper = njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)

# Gauss-Kronrod (3, 7): Kronrod nodes on [-1, 1] (the Gauss-3 nodes are 0 and +-XK7[1]).
# Module globals: numba compiles them in as constants.
XK7 = np.array([-0.9604912687080202, -0.7745966692414834, -0.4342437493468026, 0.0,
                0.4342437493468026, 0.7745966692414834, 0.9604912687080202])
WK7 = np.array([0.1046562260264672, 0.2684880898683334, 0.4013974147759622,
                0.4509165386584741, 0.4013974147759622, 0.2684880898683334,
                0.1046562260264672])
WG3 = np.array([0.5555555555555556, 0.8888888888888888, 0.5555555555555556])


@helper
def _temp(cases, c, T0, valve, Pinf, dP, alpha, s):
    """Temperature of case c (row c of the table) at relative time s, from T0 (degrees C)."""
    return temp(T0, valve, cases[c, CASE_A], cases[c, CASE_B], cases[c, CASE_K],
                cases[c, CASE_G], cases[c, CASE_F], Pinf, dP, alpha, s)


@helper
def _rate(cases, c, T, valve, P):
    """dT/dt (degrees C / s) of case c at temperature T and pressure P (bar)."""
    return rate(T, valve, cases[c, CASE_A], cases[c, CASE_B], cases[c, CASE_K],
                cases[c, CASE_G], cases[c, CASE_F], P)


@helper
def _coord(c, N, s, X0, V, cases, Pinf, dP, alpha):
    """Coordinate c (0..N-1: T_c, N: P) at relative time s of the segment."""
    if c == N:
        return pressure(Pinf, dP, alpha, s)
    return _temp(cases, c, X0[c], V[c], Pinf, dP, alpha, s)


@helper
def _dcoord(c, N, s, X0, V, cases, Pinf, dP, alpha):
    """Time derivative of coordinate c at relative time s (per second)."""
    P = pressure(Pinf, dP, alpha, s)
    if c == N:
        return -alpha * (P - Pinf)
    Tc = _temp(cases, c, X0[c], V[c], Pinf, dP, alpha, s)
    return _rate(cases, c, Tc, V[c], P)


@helper
def _speed2(cx, cy, N, s, X0, V, cases, Pinf, dP, alpha):
    """Speed of the projected curve (x, y) at relative time s."""
    dx = _dcoord(cx, N, s, X0, V, cases, Pinf, dP, alpha)
    dy = _dcoord(cy, N, s, X0, V, cases, Pinf, dP, alpha)
    return math.sqrt(dx * dx + dy * dy)


@helper
def _gk7(cx, cy, N, lo, hi, X0, V, cases, Pinf, dP, alpha):
    """Kronrod-7 value of the projected arc length on [lo, hi] and |Kronrod - Gauss-3|."""
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    K = 0.0
    G = 0.0
    for q in range(7):
        y = _speed2(cx, cy, N, c + h * XK7[q], X0, V, cases, Pinf, dP, alpha)
        K += WK7[q] * y
        if q == 1:
            G += WG3[0] * y
        elif q == 3:
            G += WG3[1] * y
        elif q == 5:
            G += WG3[2] * y
    return K * h, abs(K - G) * h


@helper
def _arclength(cx, cy, N, lo, hi, X0, V, cases, Pinf, dP, alpha, rtol, atol):
    """Projected arc length on [lo, hi]: GK(3, 7) on 2^m equal pieces, m raised until the
    summed error estimate is below tolerance. Returns (length, error estimate)."""
    m = 1
    while True:
        tot = 0.0
        err = 0.0
        w = (hi - lo) / m
        for q in range(m):
            L, e = _gk7(cx, cy, N, lo + q * w, lo + (q + 1) * w, X0, V, cases, Pinf,
                        dP, alpha)
            tot += L
            err += e
        if err <= rtol * tot + atol or m >= 1024:
            return tot, err
        m *= 2


@helper
def _vd(c, N, s, X0, V, cases, Pinf, dP, alpha):
    """(value, time derivative) of coordinate c at relative time s."""
    P = pressure(Pinf, dP, alpha, s)
    if c == N:
        return P, -alpha * (P - Pinf)
    Tc = _temp(cases, c, X0[c], V[c], Pinf, dP, alpha, s)
    return Tc, _rate(cases, c, Tc, V[c], P)


@helper
def _root(c, N, level, lo, hi, v_lo, d_lo, step_tol, X0, V, cases, Pinf, dP, alpha):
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
        Ts = cases[c, CASE_B] / cases[c, CASE_A]
        r = (level - Ts) / (X0[c] - Ts)
        if r > 0.0:
            s = min(max(-math.log(r) / cases[c, CASE_A], lo), hi)
            return s, -cases[c, CASE_A] * level + cases[c, CASE_B]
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
        val, d = _vd(c, N, x, X0, V, cases, Pinf, dP, alpha)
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


# The edges crossed between two values: np.searchsorted's counts, written out. numba's
# np.searchsorted is generic over the dtype and compiles comparison helpers for complex
# numbers too: 1.4 s of the intensity kernels' cold compilation (benchmarks/cold_start.py
# --profile) for two binary searches.
@helper
def _count_le(edges, v):
    """The number of the (ascending) edges <= v: ``np.searchsorted(edges, v, side="right")``
    (NaN sorts above every edge, as in numpy)."""
    lo = 0
    hi = edges.shape[0]
    if v != v:
        return hi
    while lo < hi:
        m = (lo + hi) >> 1
        if edges[m] <= v:
            lo = m + 1
        else:
            hi = m
    return lo


@helper
def _count_lt(edges, v):
    """The number of the (ascending) edges < v: ``np.searchsorted(edges, v, side="left")``."""
    lo = 0
    hi = edges.shape[0]
    if v != v:
        return hi
    while lo < hi:
        m = (lo + hi) >> 1
        if edges[m] < v:
            lo = m + 1
        else:
            hi = m
    return lo


@helper
def _crossings(c, N, s0, s1, edges, X0, V, cases, Pinf, dP, alpha, buf, bufc):
    """Times in (s0, s1) at which coordinate c crosses a cell edge, ascending, into buf, and
    the index of the cell entered (-1 or n_cells: outside the grid) into bufc. Returns their
    number."""
    # Monotone pieces: an open case's temperature has at most one critical point.
    c1 = s1
    c2 = s1
    if c < N and V[c] == 1:
        sc = open_critical(X0[c], cases[c, CASE_K], cases[c, CASE_G], cases[c, CASE_F], Pinf, dP,
                           alpha)
        if s0 < sc < s1:
            c1 = sc
    n = 0
    ne = edges.shape[0]
    lo = s0
    for p in range(2):
        hi = c1 if p == 0 else c2
        if hi <= lo:
            continue
        v0, d0 = _vd(c, N, lo, X0, V, cases, Pinf, dP, alpha)
        v1 = _coord(c, N, hi, X0, V, cases, Pinf, dP, alpha)
        tol = 1e-9 * (hi - lo)
        prev = lo
        if v1 > v0:
            i0 = _count_le(edges, v0)
            i1 = min(_count_lt(edges, v1), ne)
            for q in range(i0, i1):
                prev, d0 = _root(c, N, edges[q], prev, hi, v0, d0, tol, X0, V, cases,
                                 Pinf, dP, alpha)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q
                n += 1
        elif v1 < v0:
            i0 = _count_le(edges, v1)
            i1 = min(_count_lt(edges, v0), ne)
            for q in range(i1 - 1, i0 - 1, -1):
                prev, d0 = _root(c, N, edges[q], prev, hi, v0, d0, tol, X0, V, cases,
                                 Pinf, dP, alpha)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q - 1
                n += 1
        lo = hi
    return n


@helper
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


@helper
def _xyv(cx, cy, N, s, X0, V, cases, Pinf, dP, alpha):
    """(x, y, projected speed) at relative time s, sharing P between the coordinates."""
    P = pressure(Pinf, dP, alpha, s)
    if cx == N:
        x = P
        dx = -alpha * (P - Pinf)
    else:
        x = _temp(cases, cx, X0[cx], V[cx], Pinf, dP, alpha, s)
        dx = _rate(cases, cx, x, V[cx], P)
    if cy == N:
        y = P
        dy = -alpha * (P - Pinf)
    else:
        y = _temp(cases, cy, X0[cy], V[cy], Pinf, dP, alpha, s)
        dy = _rate(cases, cy, y, V[cy], P)
    return x, y, math.sqrt(dx * dx + dy * dy)


@helper
def _segment(cx, cy, N, s0, s1, X0, V, cases, Pinf, dP, alpha, ex, ey, want_len,
             out_len, out_time, bx, by, bxc, byc, rtol, atol):
    """Add one segment's time (s) per cell into out_time and, if want_len, its projected arc
    length into out_len. Returns (length outside, time outside, quadrature error estimate).

    Arc length of a piece [u0, u1] inside one cell: Simpson's rule on the halves (5 points,
    the end points shared with the neighbouring pieces) extrapolated with the whole-piece
    Simpson value (Richardson, sixth order); |S_halves - S_whole| / 15 estimates the error of
    S_halves and bounds the extrapolated value's. A piece whose estimate exceeds the
    tolerance is integrated by the adaptive Gauss-Kronrod rule instead.
    """
    nx = _crossings(cx, N, s0, s1, ex, X0, V, cases, Pinf, dP, alpha, bx, bxc)
    ny = _crossings(cy, N, s0, s1, ey, X0, V, cases, Pinf, dP, alpha, by, byc)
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
        f0 = _xyv(cx, cy, N, s0, X0, V, cases, Pinf, dP, alpha)[2]
    # The cell of the first piece, from its midpoint; later cells follow from the crossings
    # (each shifts one index by one), so no point has to be located again.
    u_first = s1
    if nx > 0:
        u_first = bx[0]
    if ny > 0 and by[0] < u_first:
        u_first = by[0]
    xm, ym, fm = _xyv(cx, cy, N, 0.5 * (s0 + u_first), X0, V, cases, Pinf, dP, alpha)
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
                fm = _xyv(cx, cy, N, u0 + 0.5 * h, X0, V, cases, Pinf, dP, alpha)[2]
                f1 = _xyv(cx, cy, N, u1, X0, V, cases, Pinf, dP, alpha)[2]
                fa = _xyv(cx, cy, N, u0 + 0.25 * h, X0, V, cases, Pinf, dP, alpha)[2]
                fb = _xyv(cx, cy, N, u0 + 0.75 * h, X0, V, cases, Pinf, dP, alpha)[2]
                S1 = h / 6.0 * (f0 + 4.0 * fm + f1)
                S2 = h / 12.0 * (f0 + 4.0 * fa + 2.0 * fm + 4.0 * fb + f1)
                e = abs(S2 - S1) / 15.0
                val = S2 + (S2 - S1) / 15.0
                if e > rtol * abs(val) + atol:
                    val, e = _arclength(cx, cy, N, u0, u1, X0, V, cases, Pinf, dP,
                                        alpha, rtol, atol)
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


@helper
def _form(c, N, X0, V, cases, Pinf, dP, alpha):
    """(A, B, r, C, ok) of coordinate c on the segment (see above)."""
    if c == N:
        return Pinf, 0.0, 0.0, dP, True
    if V[c] == 0:
        Ts = cases[c, CASE_B] / cases[c, CASE_A]
        return Ts, X0[c] - Ts, cases[c, CASE_A], 0.0, True
    kc = cases[c, CASE_K]
    if abs(kc) < 1e-12 or abs(kc - alpha) < 1e-6 * alpha:
        return 0.0, 0.0, 0.0, 0.0, False
    A = (cases[c, CASE_G] * Pinf + cases[c, CASE_F]) / kc
    C = cases[c, CASE_G] * dP / (kc - alpha)
    B = X0[c] - A - C
    return A, B, kc, C, abs(A) + abs(B) + abs(C) <= FORM_COND * (1.0 + abs(X0[c]))


@helper
def _fval(A, B, r, C, alpha, s):
    v = A
    if B != 0.0:
        v += B * math.exp(-r * s)
    if C != 0.0:
        v += C * math.exp(-alpha * s)
    return v


@helper
def _fder(A, B, r, C, alpha, s):
    d = 0.0
    if B != 0.0:
        d -= r * B * math.exp(-r * s)
    if C != 0.0:
        d -= alpha * C * math.exp(-alpha * s)
    return d


@helper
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


@helper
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
            i0 = _count_le(edges, v0)
            i1 = min(_count_lt(edges, v1), ne)
            for q in range(i0, i1):
                prev, d0 = _froot(A, B, r, C, alpha, edges[q], prev, hi, v0, d0, tol)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q
                n += 1
        elif v1 < v0:
            i0 = _count_le(edges, v1)
            i1 = min(_count_lt(edges, v0), ne)
            for q in range(i1 - 1, i0 - 1, -1):
                prev, d0 = _froot(A, B, r, C, alpha, edges[q], prev, hi, v0, d0, tol)
                v0 = edges[q]
                buf[n] = prev
                bufc[n] = q - 1
                n += 1
        lo = hi
    return n


@helper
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


@njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, forceinline=True)
def _fspeed(kx, rx, cx_, ky, ry, cy_, alpha, u):
    """The projected speed at u of a segment in exponential form (see :func:`_farc`)."""
    ea = math.exp(-alpha * u)
    return math.sqrt((kx * math.exp(-rx * u) + cx_ * ea) ** 2 +
                     (ky * math.exp(-ry * u) + cy_ * ea) ** 2)


@helper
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
            # (five scalars, not an array: an allocation per step, and np.empty of a literal
            # size is one more compiled signature; u0 + 0.25 w p as the loop over p wrote it,
            # so the nodes round as before)
            f0 = _fspeed(kx, rx, cx_, ky, ry, cy_, alpha, u0 + 0.25 * w * 0)
            f1 = _fspeed(kx, rx, cx_, ky, ry, cy_, alpha, u0 + 0.25 * w * 1)
            f2 = _fspeed(kx, rx, cx_, ky, ry, cy_, alpha, u0 + 0.25 * w * 2)
            f3 = _fspeed(kx, rx, cx_, ky, ry, cy_, alpha, u0 + 0.25 * w * 3)
            f4 = _fspeed(kx, rx, cx_, ky, ry, cy_, alpha, u0 + 0.25 * w * 4)
            S1 = w / 6.0 * (f0 + 4.0 * f2 + f4)
            S2 = w / 12.0 * (f0 + 4.0 * f1 + 2.0 * f2 + 4.0 * f3 + f4)
            tot += S2 + (S2 - S1) / 15.0
            err += abs(S2 - S1) / 15.0
        if err <= rtol * abs(tot) + atol or m >= 4096:
            return tot, err
        m *= 2


@helper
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


@helper
def _pinf(V, cases, alpha, beta):
    p = beta
    for c in range(V.shape[0]):
        p += cases[c, CASE_M] * V[c]
    return p / alpha


@njit(cache=True, no_cfunc_wrapper=True, nogil=True)
def exact_intensity_kernel(r0, r1, off, ev_t, ev_case, ev_valve, ev_x, init_x, init_v, t0,
                           t_end, t_lo, t_hi, cx, cy, ex, ey, cases, manifold, want_len,
                           rtol, atol, out, outside, err, n_generic, work_f, work_i, work_v):
    """Per-trajectory grids out[r - r0, 0] (projected arc length, if want_len) and
    out[r - r0, 1] (time, s) for trajectories r0 <= r < r1; outside[r, :] the same outside.

    Segment q of trajectory r starts at t0 in init_x[r] with valves init_v[r] (q = 0), or at
    event off[r] + q - 1 in its recorded state with the valves after it, and ends at the next
    event (t_end after the last). Only the part inside [t_lo, t_hi] (s) counts. ev_case is
    0-based. cx, cy: the plane's coordinates; ex, ey: its cell edges; cases, manifold: the
    plant (:mod:`refsync.kernels.layout`). Segments whose exponential form is ill-conditioned
    are skipped and counted in n_generic[r], for :func:`exact_generic_kernel`. ``nogil``:
    the caller runs trajectories on several threads (:mod:`refsync.kernels.threads`; a
    ``prange`` loop here cost 2.6 s of cold compilation).

    Work space, from the caller (:func:`intensity_work`; one set per concurrent call):
    ``work_f`` float64 [2 (ex.size + ey.size) + 8 + N + 1], ``work_i`` int64
    [2 (ex.size + ey.size) + 8], ``work_v`` int8 [N]. (Allocating them here compiled numba's
    np.empty and array copy for three signatures: 0.4 CPU s of the first run.)
    """
    N = init_x.shape[1] - 1
    alpha = manifold[MANIFOLD_ALPHA]
    beta = manifold[MANIFOLD_BETA]
    nbx = 2 * ex.shape[0] + 4
    nby = 2 * ey.shape[0] + 4
    bx = work_f[:nbx]
    by = work_f[nbx:nbx + nby]
    X0 = work_f[nbx + nby:nbx + nby + N + 1]
    bxc = work_i[:nbx]
    byc = work_i[nbx:nbx + nby]
    V = work_v
    for rr in range(r1 - r0):
        r = r0 + rr
        for c in range(N):
            V[c] = init_v[r, c]
        for c in range(N + 1):
            X0[c] = init_x[r, c]
        grid = out[rr]
        for q in range(off[r + 1] - off[r] + 1):
            ta, tb = _segment_bounds(r, q, off, ev_t, ev_case, ev_valve, ev_x, X0, V, t0, t_end)
            lo = max(ta, t_lo)
            hi = min(tb, t_hi)
            if hi <= lo:
                if ta >= t_hi:
                    break
                continue
            Pinf = _pinf(V, cases, alpha, beta)
            dP = X0[N] - Pinf
            Ax, Bx, rx, Cx, okx = _form(cx, N, X0, V, cases, Pinf, dP, alpha)
            Ay, By, ry, Cy, oky = _form(cy, N, X0, V, cases, Pinf, dP, alpha)
            if not (okx and oky):
                n_generic[r] += 1
                continue
            o1, o2, e2, nb = _segment_fast(Ax, Bx, rx, Cx, Ay, By, ry, Cy, alpha, lo - ta,
                                           hi - ta, ex, ey, want_len, grid[0], grid[1], bx,
                                           by, bxc, byc, rtol, atol)
            outside[r, 0] += o1
            outside[r, 1] += o2
            err[r] += e2


def intensity_work(n_cases: int, ex, ey):
    """The work arrays of one :func:`exact_intensity_kernel` call (numpy, not compiled)."""
    nb = 2 * (ex.shape[0] + ey.shape[0]) + 8
    return (np.empty(nb + n_cases + 1), np.empty(nb, dtype=np.int64),
            np.empty(n_cases, dtype=np.int8))


@njit(cache=True, no_cfunc_wrapper=True)
def exact_generic_kernel(r0, r1, off, ev_t, ev_case, ev_valve, ev_x, init_x, init_v, t0,
                         t_end, t_lo, t_hi, cx, cy, ex, ey, cases, manifold, want_len,
                         rtol, atol, out, outside, err):
    """The segments :func:`exact_intensity_kernel` skipped, through the generic path (the
    guarded closed forms of refsync.kernels.flows, Newton on every crossing, adaptive
    quadrature). Compiled only when a plant needs it."""
    N = init_x.shape[1] - 1
    alpha = manifold[MANIFOLD_ALPHA]
    beta = manifold[MANIFOLD_BETA]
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
            Pinf = _pinf(V, cases, alpha, beta)
            dP = X0[N] - Pinf
            okx = _form(cx, N, X0, V, cases, Pinf, dP, alpha)[4]
            oky = _form(cy, N, X0, V, cases, Pinf, dP, alpha)[4]
            if okx and oky:
                continue
            o1, o2, e2 = _segment(cx, cy, N, lo - ta, hi - ta, X0, V, cases, Pinf, dP,
                                  alpha, ex, ey, want_len, grid[0], grid[1], bx, by, bxc, byc,
                                  rtol, atol)
            outside[r, 0] += o1
            outside[r, 1] += o2
            err[r] += e2


@njit(cache=True, no_cfunc_wrapper=True)
def samples_intensity_kernel(T, P, valve, k0, k1, sdt, cx, cy, ex, ey, cases, manifold, out,
                             outside):
    """The paper's estimator: samples k0 <= k < k1 of each trajectory counted in their cells,
    out[r, 1] with weight sdt (time, s), out[r, 0] with sdt times the projected speed of the
    vector field at the sample with its valves (arc length); outside[r, :] the rest."""
    alpha = manifold[MANIFOLD_ALPHA]
    beta = manifold[MANIFOLD_BETA]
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
                    dPq += cases[c, CASE_M] * valve[r, q, c]
            if cx == N:
                dx = dPq
            else:
                dx = _rate(cases, cx, x, valve[r, q, cx], Pq)
            if cy == N:
                dy = dPq
            else:
                dy = _rate(cases, cy, y, valve[r, q, cy], Pq)
            w = sdt * math.sqrt(dx * dx + dy * dy)
            i = _cell(x, ex)
            j = _cell(y, ey)
            if i >= 0 and j >= 0:
                out[r, 0, i, j] += w
                out[r, 1, i, j] += sdt
            else:
                outside[r, 0] += w
                outside[r, 1] += sdt


@njit(cache=True, no_cfunc_wrapper=True)
def dense_kernel(ta, tb, X0, V, cases, manifold, times, out):
    """States at ``times`` (s, inside [ta, tb]) of one segment from state X0 at ta."""
    N = X0.shape[0] - 1
    alpha = manifold[MANIFOLD_ALPHA]
    Pinf = manifold[MANIFOLD_BETA]
    for c in range(N):
        Pinf += cases[c, CASE_M] * V[c]
    Pinf /= alpha
    dP = X0[N] - Pinf
    for q in range(times.shape[0]):
        s = times[q] - ta
        for c in range(N + 1):
            out[q, c] = _coord(c, N, s, X0, V, cases, Pinf, dP, alpha)
