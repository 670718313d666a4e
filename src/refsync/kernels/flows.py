"""Closed-form flows of the refrigeration modes and exact level crossings.

In a mode with open-valve set delta the pressure relaxes exponentially,
``P(s) = Pinf + dP exp(-alpha s)`` with ``Pinf = (beta + sum_i m_i delta_i) / alpha``, and each
temperature obeys a scalar linear ODE driven by P:

* closed valve: ``T(s) = T0 exp(-a s) + b phi(a, s)``
* open valve:   ``T(s) = T0 exp(-k s) + (g Pinf + f) phi(k, s) + g dP psi(k, alpha, s)``

with ``phi(r, s) = (1 - exp(-r s)) / r`` and
``psi(k, alpha, s) = int_0^s exp(-k (s - r) - alpha r) dr``, both written so that they
neither overflow nor lose digits as r -> 0 or k -> alpha.

The open-valve temperature has at most one critical point (its derivative is
``exp(-k s) (T'(0) - g alpha dP phi(alpha - k, s))`` and phi is monotone), so it crosses a level
at most twice. Its first crossing (:func:`open_cross`) is bracketed by the crossings of the two
flows with the pressure frozen at P(0) and at Pinf (closed form, :func:`frozen_cross`; P moves
monotonically between them, so by comparison T lies between those flows) and refined by
safeguarded Halley steps to full double precision; where the slower frozen flow never gets
there, the general search (:func:`_open_cross_search`: monotone pieces, doubling steps,
Newton) decides.
"""
import math

from .callee import callee

INF = math.inf


@callee(cache=True)
def phi(r, s):
    """(1 - exp(-r s)) / r, equal to s at r = 0."""
    x = r * s
    if abs(x) < 1e-9:
        return s * (1.0 - 0.5 * x)
    return -math.expm1(-x) / r


@callee(cache=True)
def psi(k, alpha, s):
    """int_0^s exp(-k (s - r)) exp(-alpha r) dr = (exp(-alpha s) - exp(-k s)) / (k - alpha)."""
    if k >= alpha:
        return math.exp(-alpha * s) * phi(k - alpha, s)
    return math.exp(-k * s) * phi(alpha - k, s)


@callee(cache=True)
def pressure(Pinf, dP, alpha, s):
    return Pinf + dP * math.exp(-alpha * s)


@callee(cache=True)
def temp_closed(T0, a, b, s):
    return T0 * math.exp(-a * s) + b * phi(a, s)


@callee(cache=True)
def temp_open(T0, k, g, f, Pinf, dP, alpha, s):
    return T0 * math.exp(-k * s) + (g * Pinf + f) * phi(k, s) + g * dP * psi(k, alpha, s)


@callee(cache=True)
def temp(T0, valve, a, b, k, g, f, Pinf, dP, alpha, s):
    if valve:
        return temp_open(T0, k, g, f, Pinf, dP, alpha, s)
    return temp_closed(T0, a, b, s)


@callee(cache=True)
def rate(T, valve, a, b, k, g, f, P):
    """dT/dt in degrees C per second at temperature T and pressure P."""
    if valve:
        return -k * T + g * P + f
    return -a * T + b


@callee(cache=True)
def closed_cross_up(T0, a, b, L):
    """First s >= 0 with T(s) >= L for the closed flow (monotone towards b/a); inf if never."""
    if T0 >= L:
        return 0.0
    Ts = b / a
    if Ts <= L:
        return INF
    return math.log1p((L - T0) / (Ts - L)) / a


@callee(cache=True)
def open_critical(T0, k, g, f, Pinf, dP, alpha):
    """The critical point s* > 0 of the open-valve temperature, or -1 if it has none."""
    c = g * alpha * dP
    if c == 0.0:
        return -1.0
    d0 = -k * T0 + g * (Pinf + dP) + f
    q = d0 / c
    if not q > 0.0:
        return -1.0
    beta = alpha - k
    x = beta * q
    if x >= 1.0:
        return -1.0
    if abs(x) < 1e-12:
        return q * (1.0 + 0.5 * x)
    return -math.log1p(-x) / beta


@callee(cache=True)
def _refine(T0, k, g, f, Pinf, dP, alpha, L, direction, lo, hi):
    """Root of direction*(T(s) - L) on [lo, hi], where it rises monotonically from < 0 to >= 0.

    Safeguarded Newton: a Newton step that leaves the bracket is replaced by bisection. Stops
    when the residual is at rounding level of the temperatures (about 1e-16 K).
    """
    x = 0.5 * (lo + hi)
    T_lo = temp_open(T0, k, g, f, Pinf, dP, alpha, lo)
    d_lo = direction * (-k * T_lo + g * pressure(Pinf, dP, alpha, lo) + f)
    if d_lo > 0.0:
        xn = lo - direction * (T_lo - L) / d_lo
        if lo < xn < hi:
            x = xn
    for _ in range(200):
        Tx = temp_open(T0, k, g, f, Pinf, dP, alpha, x)
        D = direction * (Tx - L)
        if abs(D) <= 4e-16 * (abs(Tx) + abs(L)):
            return x
        if D > 0.0:
            hi = x
        else:
            lo = x
        if hi - lo <= 4e-16 * hi:
            return hi
        d = direction * (-k * Tx + g * pressure(Pinf, dP, alpha, x) + f)
        xn = x - D / d if d > 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        x = xn
    return hi


@callee(cache=True)
def open_state(T0, k, g, f, Pinf, dP, alpha, s):
    """(T(s), P(s)) of the open-valve flow with two transcendental calls.

    The same closed form as :func:`temp_open` and :func:`pressure` (to rounding), for the inner
    loops of the root finders: with E_k = expm1(-k s) and E_a = expm1(-alpha s) (independent,
    so they overlap in the CPU), phi(k, s) = -E_k / k and, where alpha and k are well apart
    (|alpha - k| >= max(alpha, |k|) / 2, as in every preset), psi = (E_k - E_a) / (alpha - k)
    to within four ulps; elsewhere psi as in :func:`psi`.
    """
    x = k * s
    if abs(x) < 1e-9:
        em1 = -x * (1.0 - 0.5 * x)
        phik = s * (1.0 - 0.5 * x)
    else:
        em1 = math.expm1(-x)
        phik = -em1 / k
    ea = math.expm1(-alpha * s)
    r = alpha - k
    if abs(r) >= 0.5 * max(alpha, abs(k)):
        ps = (em1 - ea) / r
    else:
        e1 = 1.0 + em1
        e2 = 1.0 + ea
        y = r * s
        if y >= 0.7:
            ps = (e1 - e2) / r
        elif y <= -0.7:
            ps = (e2 - e1) / (-r)
        elif y >= 0.0:
            ps = e1 * phi(r, s)
        else:
            ps = e2 * phi(-r, s)
    T = T0 * (1.0 + em1) + (g * Pinf + f) * phik + g * dP * ps
    return T, Pinf + dP * (1.0 + ea)


@callee(cache=True)
def frozen_cross(T0, k, forcing, L, direction):
    """First s >= 0 with direction*(T(s) - L) >= 0 for dT/ds = -k T + forcing (constant
    forcing, degrees C / s); inf if never. ``T(s) = T0 + (forcing - k T0) phi(k, s)``."""
    gap = L - T0
    if not direction * gap > 0.0:
        return 0.0
    c = forcing - k * T0
    if not direction * c > 0.0:
        return INF
    y = gap / c  # phi(k, s) must reach y > 0; phi increases to 1/k (k > 0) or without bound
    ky = k * y
    if ky >= 1.0:
        return INF
    if ky == 0.0:
        return y
    return -math.log1p(-ky) / k


# forceinline=False said outright: numba passes a caller's forceinline on to callees that do
# not set it, so the small-N kernel's inlined helpers would inline this general (and rarely
# taken) search and its callees too, or not, depending on which process compiled it first
# (analysis/cold_start.py compiles it apart).
@callee(cache=True, forceinline=False)
def open_cross(T0, k, g, f, Pinf, dP, alpha, L, direction, s_lo):
    """First s >= s_lo with direction*(T(s) - L) >= 0 for the open-valve flow; inf if never.

    direction = -1 asks for T <= L (cooling to a level), +1 for T >= L.

    In a mode the pressure moves monotonically from P(s_lo) to Pinf, so by comparison the
    temperature lies between the two flows with the pressure frozen at either end. Their
    crossing times (closed form) bracket the first crossing, and on that bracket the crossing
    is unique (T has at most one critical point). Safeguarded Halley iteration from the
    crossing of the flow's slow exponential part (the pressure transient dropped) converges
    in two or three evaluations. Where the slow frozen flow never crosses, the general
    search decides.
    """
    if s_lo > 0.0:
        Ts, Ps = open_state(T0, k, g, f, Pinf, dP, alpha, s_lo)
        s = open_cross_guess(Ts, k, g, f, Pinf, Ps - Pinf, alpha, L, direction, -1.0)
        if s == -1.0:
            return _open_cross_search(T0, k, g, f, Pinf, dP, alpha, L, direction, s_lo)
        return s_lo + s
    s = open_cross_guess(T0, k, g, f, Pinf, dP, alpha, L, direction, -1.0)
    if s == -1.0:
        return _open_cross_search(T0, k, g, f, Pinf, dP, alpha, L, direction, 0.0)
    return s


@callee(cache=True)
def open_cross_guess(Ts, k, g, f, Pinf, dP_lo, alpha, L, direction, guess):
    """:func:`open_cross` from s = 0, started from ``guess`` (s) where it lies inside the
    frozen-pressure bracket (for instance the crossing found in the previous mode); returns
    -1 where the bracket is not finite, for the general search to decide."""
    if direction * (Ts - L) >= 0.0:
        return 0.0
    P0 = Pinf + dP_lo
    if direction * g * P0 >= direction * g * Pinf:
        s_fast = frozen_cross(Ts, k, g * P0 + f, L, direction)
        s_slow = frozen_cross(Ts, k, g * Pinf + f, L, direction)
    else:
        s_fast = frozen_cross(Ts, k, g * Pinf + f, L, direction)
        s_slow = frozen_cross(Ts, k, g * P0 + f, L, direction)
    if s_fast == INF:
        return INF  # even the fastest frozen flow never gets there
    if s_slow == INF:
        return -1.0
    return _newton_bracketed(Ts, k, g, f, Pinf, dP_lo, alpha, L, direction, s_fast, s_slow,
                             guess)


@callee(cache=True)
def _newton_bracketed(T0, k, g, f, Pinf, dP, alpha, L, direction, lo, hi, guess):
    """The root of D(s) = direction*(T(s) - L) on [lo, hi], where D < 0 before the root and
    D >= 0 after.

    Safeguarded Halley iteration (bisection when a step leaves the bracket); the derivatives
    come cheaply from the ODE: T1 = -k T + g P + f, P1 = -alpha (P - Pinf), T2 = -k T1 + g P1,
    T3 = -k T2 - alpha g P1. It stops when the predicted error of the new iterate,
    |T2^2 / (4 T1^2) - T3 / (6 T1)| |step|^3, is below 1e-16 (1 + s).
    """
    if not hi > lo:
        return hi
    x = guess
    if not (lo < x < hi) and k > 0.0 and k != alpha:
        # T(s) = Tinf + A exp(-k s) + B exp(-alpha s): the crossing with B exp(-alpha s) dropped.
        Tinf = (g * Pinf + f) / k
        A = T0 - Tinf - g * dP / (k - alpha)
        q = A / (L - Tinf)
        if q > 1.0:
            x = math.log(q) / k
    if not (lo < x < hi):
        x = 0.5 * (lo + hi)
    for _ in range(100):
        T, P = open_state(T0, k, g, f, Pinf, dP, alpha, x)
        D = direction * (T - L)
        if D < 0.0:
            lo = x
        elif D > 0.0:
            hi = x
        else:
            return x
        if hi - lo <= 4e-16 * hi:
            return hi
        T1 = -k * T + g * P + f
        D1 = direction * T1
        xn = 0.5 * (lo + hi)
        if D1 > 0.0:
            P1 = -alpha * (P - Pinf)
            T2 = -k * T1 + g * P1
            T3 = -k * T2 - alpha * g * P1
            nr = D / D1
            den = 1.0 - 0.5 * nr * direction * T2 / D1
            step = nr / den if den > 0.5 else nr
            a_step = abs(step)
            C = abs(0.25 * (T2 / T1) ** 2 - T3 / (6.0 * T1))
            if a_step <= 1e-3 * (1.0 + x) and C * a_step ** 3 <= 1e-16 * (1.0 + x):
                return min(max(x - step, lo), hi)
            if lo < x - step < hi:
                xn = x - step
        x = xn
    return hi


@callee(cache=True)
def _open_cross_search(T0, k, g, f, Pinf, dP, alpha, L, direction, s_lo):
    """The general search of :func:`open_cross`: bracket by doubling steps, then refine.

    Used where the frozen-pressure bounds give no finite bracket (see :func:`open_cross`).
    """
    D_lo = direction * (temp_open(T0, k, g, f, Pinf, dP, alpha, s_lo) - L)
    if D_lo >= 0.0:
        return s_lo
    s_star = open_critical(T0, k, g, f, Pinf, dP, alpha)
    start = s_lo
    if s_star > s_lo:
        Ds = direction * (temp_open(T0, k, g, f, Pinf, dP, alpha, s_star) - L)
        if Ds >= 0.0:
            return _refine(T0, k, g, f, Pinf, dP, alpha, L, direction, s_lo, s_star)
        start = s_star
    # Monotone on [start, inf). For k > 0 T tends to (g Pinf + f) / k: a crossing exists iff
    # that limit lies strictly past the level. For k <= 0 T grows without bound (linearly or
    # exponentially) in the direction of its slope on this piece: a crossing exists iff that
    # slope points at the level.
    if k > 0.0:
        T_inf = (g * Pinf + f) / k
        if not direction * (T_inf - L) > 0.0:
            return INF
    else:
        s_probe = start + 1.0 / alpha
        T_probe = temp_open(T0, k, g, f, Pinf, dP, alpha, s_probe)
        slope = -k * T_probe + g * pressure(Pinf, dP, alpha, s_probe) + f
        if not direction * slope > 0.0:
            return INF
    step = max(1.0 / k, 1.0 / alpha) * 1e-3
    lo = start
    hi = start + step
    for _ in range(2000):
        if direction * (temp_open(T0, k, g, f, Pinf, dP, alpha, hi) - L) >= 0.0:
            return _refine(T0, k, g, f, Pinf, dP, alpha, L, direction, lo, hi)
        lo = hi
        step *= 2.0
        hi = start + step
        if hi > 1e300:
            break
    return INF


@callee(cache=True)
def cross(T0, valve, a, b, k, g, f, Pinf, dP, alpha, L, direction, s_lo):
    """First s >= s_lo at which the case's temperature reaches level L in ``direction``."""
    if valve:
        return open_cross(T0, k, g, f, Pinf, dP, alpha, L, direction, s_lo)
    if direction > 0:
        Ts = temp_closed(T0, a, b, s_lo)
        return s_lo + closed_cross_up(Ts, a, b, L)
    # The closed flow rises monotonically towards b/a > T_u: it falls to L only if it starts there.
    Ts = temp_closed(T0, a, b, s_lo)
    if Ts <= L:
        return s_lo
    if b / a < L:
        return s_lo + math.log1p((L - Ts) / (b / a - L)) / a
    return INF
