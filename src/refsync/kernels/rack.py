"""Closed forms and crossings for the compressor rack (issue 10), and its controller.

With s stages running the manifold follows ``dP/dt = -alpha(s) P + c`` with
``c = beta(s) + sum_i m_i delta_i`` (bar/s). A *mode* is described by three numbers
``(A, B, alpha)``:

* ``alpha > 0``: ``P(s) = A + B exp(-alpha s)`` with ``A = Pinf = c / alpha`` and
  ``B = P(0) - Pinf`` -- the paper's form, evaluated by exactly the functions of
  :mod:`refsync.kernels.flows` (so that a plant without a rack gives bit-identical results);
  with a rack alpha is a multiple of alpha_stage > 0, far from 0, so Pinf is well conditioned.
* ``alpha = 0`` (no stage running): ``P(s) = B + A s`` with ``A = c`` and ``B = P(0)``, and the
  open-valve temperature ``T(s) = T0 exp(-k s) + (g P0 + f) phi(k, s) + g c chi(k, s)`` with
  ``chi(k, s) = int_0^s exp(-k (s - r)) r dr`` (:func:`lin_int`), the alpha -> 0 limit of the
  general closed form.

The ``m_*`` functions dispatch on alpha. The controller (:func:`rack_next`) finds the next
stage change of the current mode in closed form: P is monotone in a mode, so the first instant
at which a change is due and the timer has run out is either the timer's expiry (if the
condition holds then) or the crossing of p_on (upwards) or p_off (downwards) after it.
"""
import math


from .callee import callee
from .flows import INF, cross, frozen_cross, open_critical, phi, pressure, temp
from .layout import STAGE_ALPHA, STAGE_BETA


@callee(cache=True)
def mode_coeffs(P0, alpha, forcing):
    """(A, B) of the mode with pressure P0 now, rate alpha (1/s) and forcing c (bar/s)."""
    if alpha == 0.0:
        return forcing, P0
    Pinf = forcing / alpha
    return Pinf, P0 - Pinf


@callee(cache=True)
def lin_int(k, s):
    """int_0^s exp(-k (s - r)) r dr = (s - phi(k, s)) / k (s^2 / 2 at k = 0), without
    cancellation for small k s (series)."""
    x = k * s
    if abs(x) < 0.1:
        term = 0.5
        acc = 0.5
        for n in range(3, 15):
            term *= -x / n
            acc += term
        return s * s * acc
    return (s - phi(k, s)) / k


@callee(cache=True)
def m_pressure(A, B, alpha, s):
    """P(s) in the mode (A, B, alpha), bar."""
    if alpha == 0.0:
        return B + A * s
    return pressure(A, B, alpha, s)


@callee(cache=True)
def m_pressure_rate(A, B, alpha, s):
    """dP/ds in the mode (A, B, alpha), bar/s."""
    if alpha == 0.0:
        return A
    return -alpha * (pressure(A, B, alpha, s) - A)


@callee(cache=True)
def temp_open_lin(T0, k, g, f, P0, c, s):
    """Open-valve temperature with P(s) = P0 + c s (no stage running)."""
    return T0 * math.exp(-k * s) + (g * P0 + f) * phi(k, s) + g * c * lin_int(k, s)


@callee(cache=True)
def m_temp(T0, valve, a, b, k, g, f, A, B, alpha, s):
    """Temperature of a case s seconds into the mode (A, B, alpha)."""
    if valve and alpha == 0.0:
        return temp_open_lin(T0, k, g, f, B, A, s)
    return temp(T0, valve, a, b, k, g, f, A, B, alpha, s)


@callee(cache=True)
def m_open_critical(T0, k, g, f, A, B, alpha):
    """The critical point s* > 0 of the open-valve temperature in the mode, or -1 if none.
    For alpha = 0, T'(s) = T'(0) exp(-k s) + g c phi(k, s) vanishes at
    s* = log1p(k q) / k with q = -T'(0) / (g c) > 0."""
    if alpha != 0.0:
        return open_critical(T0, k, g, f, A, B, alpha)
    gc = g * A
    if gc == 0.0:
        return -1.0
    q = -(-k * T0 + g * B + f) / gc
    if not q > 0.0:
        return -1.0
    x = k * q
    if abs(x) < 1e-12:
        return q * (1.0 - 0.5 * x)
    return math.log1p(x) / k


@callee(cache=True)
def _refine_lin(T0, k, g, f, P0, c, L, direction, lo, hi):
    """Root of direction*(T(s) - L) on [lo, hi] (from < 0 to >= 0, monotone) for the
    alpha = 0 open flow: safeguarded Newton (bisection when a step leaves the bracket)."""
    x = 0.5 * (lo + hi)
    for _ in range(300):
        Tx = temp_open_lin(T0, k, g, f, P0, c, x)
        D = direction * (Tx - L)
        if abs(D) <= 4e-16 * (abs(Tx) + abs(L)):
            return x
        if D > 0.0:
            hi = x
        else:
            lo = x
        if hi - lo <= 4e-16 * hi:
            return hi
        d = direction * (-k * Tx + g * (P0 + c * x) + f)
        xn = x - D / d if d > 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        x = xn
    return hi


@callee(cache=True)
def open_cross_lin(T0, k, g, f, P0, c, L, direction, s_lo):
    """First s >= s_lo with direction*(T(s) - L) >= 0 for the open flow with P = P0 + c s;
    inf if never. T has at most one critical point (T'' = -k T' + g c), so it is monotone on
    [s_lo, s*] and on [s*, inf): bracket on the piece that gets there, then refine."""
    T_lo = temp_open_lin(T0, k, g, f, P0, c, s_lo)
    if direction * (T_lo - L) >= 0.0:
        return s_lo
    s_star = m_open_critical(T0, k, g, f, c, P0, 0.0)
    start = s_lo
    if s_star > s_lo:
        if direction * (temp_open_lin(T0, k, g, f, P0, c, s_star) - L) >= 0.0:
            return _refine_lin(T0, k, g, f, P0, c, L, direction, s_lo, s_star)
        start = s_star
    gc = g * c
    if gc == 0.0:
        Ts = temp_open_lin(T0, k, g, f, P0, c, start)
        return start + frozen_cross(Ts, k, g * P0 + f, L, direction)
    if not direction * gc > 0.0:
        return INF  # monotone on [start, inf) and eventually moving away from the level
    step = 1e-3 / k
    lo = start
    hi = start + step
    for _ in range(2000):
        if direction * (temp_open_lin(T0, k, g, f, P0, c, hi) - L) >= 0.0:
            return _refine_lin(T0, k, g, f, P0, c, L, direction, lo, hi)
        lo = hi
        step *= 2.0
        hi = start + step
        if hi > 1e300:
            break
    return INF


@callee(cache=True)
def m_cross(T0, valve, a, b, k, g, f, A, B, alpha, L, direction, s_lo):
    """First s >= s_lo at which the case's temperature reaches L in ``direction``."""
    if valve and alpha == 0.0:
        return open_cross_lin(T0, k, g, f, B, A, L, direction, s_lo)
    return cross(T0, valve, a, b, k, g, f, A, B, alpha, L, direction, s_lo)


@callee(cache=True)
def pressure_reach(A, B, alpha, L, direction, s_from):
    """First s >= s_from with direction*(P(s) - L) >= 0 in the mode; inf if never. P is
    monotone in a mode, so this is s_from or the closed-form crossing after it."""
    Ps = m_pressure(A, B, alpha, s_from)
    if direction * (Ps - L) >= 0.0:
        return s_from
    if alpha == 0.0:
        if not direction * A > 0.0:
            return INF
        return max((L - B) / A, s_from)
    if not direction * (A - L) > 0.0:
        return INF  # Pinf does not lie strictly past the level
    return max(math.log(B / (L - A)) / alpha, s_from)


@callee(cache=True)
def rack_next(stages, K, timer, A, B, alpha, p_on, p_off, min_step):
    """(s, direction) of the next stage change in the mode: direction +1 a start, -1 a stop;
    s = inf if none. ``timer`` is the time since the last change (inf before the first)."""
    wait = 0.0 if timer >= min_step else min_step - timer
    s_up = INF
    s_dn = INF
    if stages < K:
        s_up = pressure_reach(A, B, alpha, p_on, 1.0, wait)
    if stages >= 1:
        s_dn = pressure_reach(A, B, alpha, p_off, -1.0, wait)
    if s_up <= s_dn:
        return s_up, 1
    return s_dn, -1


@callee(cache=True, forceinline=True)
def stage_mode(stages, stage, K, timer, Pn, msum, p_on, p_off, min_step):
    """The mode with ``stage`` stages running, P = Pn now and the open valves' sum of m
    ``msum`` (bar/s): (alpha, A, B, s, direction, lin), with (A, B) of :func:`mode_coeffs`
    (P(s) = A + B exp(-alpha s), or B + A s where ``lin``: alpha = 0) and (s, direction) the
    next stage change (:func:`rack_next`). The event-queue kernels' step over the rack."""
    alpha = stages[stage, STAGE_ALPHA]
    A, B = mode_coeffs(Pn, alpha, stages[stage, STAGE_BETA] + msum)
    s, direction = rack_next(stage, K, timer, A, B, alpha, p_on, p_off, min_step)
    return alpha, A, B, s, direction, alpha == 0.0
