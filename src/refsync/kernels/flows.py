"""Closed-form flows of the refrigeration modes and exact level crossings.

In a mode with open-valve set delta the pressure relaxes exponentially,
``P(s) = Pinf + dP exp(-alpha s)`` with ``Pinf = (beta + sum_i m_i delta_i) / alpha``, and each
temperature obeys a scalar linear ODE driven by P:

* closed valve: ``T(s) = T0 exp(-a s) + b phi(a, s)``
* open valve:   ``T(s) = T0 exp(-k s) + (g Pinf + f) phi(k, s) + g dP psi(k, alpha, s)``

with ``phi(r, s) = (1 - exp(-r s)) / r`` and ``psi(k, alpha, s) = int_0^s exp(-k (s - r) - alpha r) dr``,
both written so that they neither overflow nor lose digits as r -> 0 or k -> alpha.

The open-valve temperature has at most one critical point (its derivative is
``exp(-k s) (T'(0) - g alpha dP phi(alpha - k, s))`` and phi is monotone), so it crosses a level
at most twice; crossings are bracketed on the monotone pieces and refined by safeguarded
Newton steps to full double precision.
"""
import math

from numba import njit

INF = math.inf


@njit(cache=True)
def phi(r, s):
    """(1 - exp(-r s)) / r, equal to s at r = 0."""
    x = r * s
    if abs(x) < 1e-9:
        return s * (1.0 - 0.5 * x)
    return -math.expm1(-x) / r


@njit(cache=True)
def psi(k, alpha, s):
    """int_0^s exp(-k (s - r)) exp(-alpha r) dr = (exp(-alpha s) - exp(-k s)) / (k - alpha)."""
    if k >= alpha:
        return math.exp(-alpha * s) * phi(k - alpha, s)
    return math.exp(-k * s) * phi(alpha - k, s)


@njit(cache=True)
def pressure(Pinf, dP, alpha, s):
    return Pinf + dP * math.exp(-alpha * s)


@njit(cache=True)
def temp_closed(T0, a, b, s):
    return T0 * math.exp(-a * s) + b * phi(a, s)


@njit(cache=True)
def temp_open(T0, k, g, f, Pinf, dP, alpha, s):
    return T0 * math.exp(-k * s) + (g * Pinf + f) * phi(k, s) + g * dP * psi(k, alpha, s)


@njit(cache=True)
def temp(T0, valve, a, b, k, g, f, Pinf, dP, alpha, s):
    if valve:
        return temp_open(T0, k, g, f, Pinf, dP, alpha, s)
    return temp_closed(T0, a, b, s)


@njit(cache=True)
def rate(T, valve, a, b, k, g, f, P):
    """dT/dt in degrees C per second at temperature T and pressure P."""
    if valve:
        return -k * T + g * P + f
    return -a * T + b


@njit(cache=True)
def closed_cross_up(T0, a, b, L):
    """First s >= 0 with T(s) >= L for the closed flow (monotone towards b/a); inf if never."""
    if T0 >= L:
        return 0.0
    Ts = b / a
    if Ts <= L:
        return INF
    return math.log1p((L - T0) / (Ts - L)) / a


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def open_cross(T0, k, g, f, Pinf, dP, alpha, L, direction, s_lo):
    """First s >= s_lo with direction*(T(s) - L) >= 0 for the open-valve flow; inf if never.

    direction = -1 asks for T <= L (cooling to a level), +1 for T >= L.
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
    # Monotone on [start, inf): a crossing exists iff the limit lies strictly past the level.
    T_inf = (g * Pinf + f) / k
    if not direction * (T_inf - L) > 0.0:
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


@njit(cache=True)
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
