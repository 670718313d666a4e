"""The integrated hazard of the ``time`` and ``arclength`` clocks along the closed-form flows,
at a fixed cost per window (issue 12).

For case i in the current mode, the trajectory spends a window [s_in, s_out] of the mode in
the eps-neighbourhood of its active facet (:func:`clock_window`), and there the clock's
intensity is

    w(s) = c(s) / gap(s),   gap(s) = eps - u_i(s),   c = 1 (time) or |dx/ds| (arclength).

The window ends either by leaving the neighbourhood or at the forced point s_f (gap = 0),
where w has a simple pole. :func:`hazard_represent` represents the cumulative hazard
Lambda(s) = int_{s_in}^s w on the window, from s_in and only as far as it is needed (up to
the switching, or just past a cap: an earlier switching known already), and
:func:`hazard_cum` / :func:`hazard_solve` evaluate and invert it (the root finder works on
this explicit function: no quadrature is run at its steps); :func:`hazard_build` represents
a whole window. The arclength speed is evaluated from the mode's rates at its start
(:func:`speed_rates`, :func:`clock_speed`: one or two exponentials per coordinate):

* **Closed valve, time clock: closed form.** T(s) = b/a + (T(s_in) - b/a) e^{-a (s - s_in)},
  so with C = b/a - T_u - eps > 0 and g0 = gap(s_in),
  ``Lambda(s) = -log1p(-C expm1(a (s - s_in)) / g0) / (a C)`` and the switching time solves
  it in closed form: ``s - s_in = log1p(g0 (-expm1(-a C need)) / C) / a``.
* **Otherwise: product integration on Chebyshev pieces.** On a piece [s_a, s_b] that does not
  end at the pole, w is smooth and is interpolated at NCH Chebyshev points (first kind); on
  the piece ending at s_f the pole is split off analytically:
  H(s) = w(s) (s_f - s) is smooth with H(s_f) = c(s_f) / u'(s_f), and

      int_{s_a}^{s} w = H(s_f) log((s_f - s_a) / (s_f - s)) + int_{s_a}^{s} D,
      D(r) = (H(r) - H(s_f)) / (s_f - r)   (smooth: a divided difference of H),

  with D interpolated instead. The interpolant's antiderivative is a Chebyshev series
  (exact integration of the polynomial), so Lambda is a log plus a Chebyshev sum, evaluated
  by Clenshaw's recurrence. **Error bound:** for a function analytic in the Bernstein
  ellipse E_rho of the piece, the interpolation error is at most 4 M rho^-n / (rho - 1), and
  the coefficients a_k decay like rho^-k. A piece is accepted when its last two coefficients
  |a_{n-2}| + |a_{n-1}| are at most TAIL_TOL (2e-14) times the function's scale on the piece
  (first with 8 points, then 16); since the tail is then bounded by a geometric series of
  ratio rho^-1 <= (|a_{n-1}| / |a_{n-2}|)-ish, the uniform error of the smooth factor is a
  few times TAIL_TOL relative, and so the relative error of Lambda (whose integrand is that
  factor times a positive singular weight) is of the same order. Pieces run from s_in to
  the right: the first about twice the switching time guessed from the pole's residue,
  each next twice the last, one that ends within POLE_REACH of its lengths of the pole
  running to the pole; a piece that fails with 8 and 16 points is halved (accepted failing
  only below 1e-6 of the span); after MAX_PIECES pieces the kernel stops there and starts
  over (exact: nothing is extrapolated).
  ``tests/test_hazard.py`` compares Lambda with mpmath at 30 digits on random windows and
  asserts a relative error below 1e-12.

Cost per piece: 8 or 16 evaluations of the closed-form flow (times N for the arclength
speed; the nodes of a piece are evaluated together, so their exponentials overlap in the
CPU) and an n x n cosine transform; then each evaluation of Lambda is O(n), and a root
takes about two (Halley, with Lambda's first two derivatives from the same Clenshaw pass).
"""
import math

import numpy as np

from .callee import callee
from .flows import rate
from .layout import CASE_A, CASE_B, CASE_F, CASE_G, CASE_K
from .flows import closed_cross_up, phi, psi
from .rack import lin_int, m_cross, m_open_critical, m_pressure, m_temp

INF = math.inf
CLOCK_ARCLENGTH, CLOCK_TIME = 1, 2
TAIL_TOL = 2e-14
MAX_PIECES = 8
POLE_REACH = 20.0
NCH = 16  # the largest number of Chebyshev points per piece
# Row layout of one case's hazard workspace (float64 [HZ_COLS]).
HZ_KIND, HZ_S_IN, HZ_S_OUT, HZ_FORCED, HZ_NP, HZ_G0, HZ_C, HZ_RATE, HZ_CUT = range(9)
HZ_HEAD = 9
PIECE_SA, PIECE_SB, PIECE_SING, PIECE_HF, PIECE_CUM0, PIECE_N = range(6)
PIECE_COEF = 6
PIECE_COLS = PIECE_COEF + NCH + 1
# Scratch space at the end of the row (no allocation per window: allocating inside the
# kernel's parallel loop costs far more than the arithmetic).
SCR_VALS = HZ_HEAD + MAX_PIECES * PIECE_COLS
SCR_A = SCR_VALS + NCH
SCR_INT = SCR_A + NCH + 2
SCR_S = SCR_INT + NCH + 1   # the piece's nodes (relative s)
SCR_ACC = SCR_S + NCH       # their squared speed, without case i's own term
SCR_EA = SCR_ACC + NCH      # exp(-alpha s) at them
HZ_COLS = SCR_EA + NCH
KIND_NONE, KIND_CLOSED_TIME, KIND_CHEB = 0, 1, 2


def _node_table(n):
    """Chebyshev points of the first kind x_j = cos(theta_j) and 1 - x_j = 2 sin^2(theta_j/2)
    (accurate near x = 1)."""
    theta = np.pi * (np.arange(n) + 0.5) / n
    return np.cos(theta), 2.0 * np.sin(0.5 * theta) ** 2


def _cosine_matrix(n):
    """M[k, j] = (2 - [k = 0]) / n T_k(x_j): the Chebyshev coefficients of the interpolant at
    the n points of the first kind are M @ values."""
    theta = np.pi * (np.arange(n) + 0.5) / n
    m = np.cos(np.outer(np.arange(n), theta)) * (2.0 / n)
    m[0] *= 0.5
    return m


NODES8, OMX8 = _node_table(8)
NODES16, OMX16 = _node_table(NCH)
CHEB8 = _cosine_matrix(8)
CHEB16 = _cosine_matrix(NCH)


@callee(cache=True)
def _case_temp(cs, q, T0, valve, A, B, alpha, s):
    return m_temp(T0, valve, cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_K], cs[q, CASE_G],
                  cs[q, CASE_F], A, B, alpha, s)


@callee(cache=True)
def _case_rate(cs, q, T, valve, P):
    return rate(T, valve, cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_K], cs[q, CASE_G],
                cs[q, CASE_F], P)


@callee(cache=True)
def _case_cross(cs, q, T0, valve, A, B, alpha, L, direction, s_lo):
    return m_cross(T0, valve, cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_K], cs[q, CASE_G],
                   cs[q, CASE_F], A, B, alpha, L, direction, s_lo)


@callee(cache=True)
def speed_rates(r0, Tr, Vr, cs, A, B, alpha):
    """r0[q] = dT_q/ds at the start of the mode (degrees C / s): the coefficients from which
    :func:`clock_speed` evaluates the speed anywhere in the mode (O(N), once per mode)."""
    P0 = m_pressure(A, B, alpha, 0.0)
    for q in range(Tr.shape[0]):
        r0[q] = _case_rate(cs, q, Tr[q], Vr[q], P0)


@callee(cache=True)
def _open_rate(s, r0q, k, g, A, B, alpha, Ea):
    """An open valve's dT/ds at s from its rate r0q at the mode's start (Ea = exp(-alpha s)):
    r0 e^{-k s} - g alpha B psi(k, alpha, s), or r0 e^{-k s} + g A phi(k, s) if alpha = 0."""
    Ek = math.exp(-k * s)
    if alpha == 0.0:
        return r0q * Ek + g * A * phi(k, s)
    if k >= alpha:
        return r0q * Ek - g * alpha * B * Ea * phi(k - alpha, s)
    return r0q * Ek - g * alpha * B * Ek * phi(alpha - k, s)


@callee(cache=True)
def clock_speed(s, r0, Vr, cs, A, B, alpha):
    """|dx/dt| at relative time s (arc length per second in (T_1, ..., T_N, P) space), from
    the rates r0 at the mode's start (:func:`speed_rates`).

    The derivatives themselves are closed forms of the mode: dP/ds = -alpha B e^{-alpha s}
    (A if alpha = 0); a closed valve's dT/ds = r0 e^{-a s}; an open valve's
    dT/ds = r0 e^{-k s} + g int_0^s e^{-k (s - r)} P'(r) dr = r0 e^{-k s} - g alpha B psi(k,
    alpha, s) (+ g A phi(k, s) if alpha = 0), since (dT/ds)' = -k dT/ds + g P'. One or two
    transcendental calls per coordinate (a temperature and then -k T + g P + f would take up
    to four, and cancel)."""
    if alpha == 0.0:
        acc = A * A
        Ea = 1.0
        aB = 0.0
    else:
        Ea = math.exp(-alpha * s)
        aB = alpha * B
        acc = (aB * Ea) ** 2
    for q in range(Vr.shape[0]):
        if Vr[q]:
            d = _open_rate(s, r0[q], cs[q, CASE_K], cs[q, CASE_G], A, B, alpha, Ea)
        else:
            d = r0[q] * math.exp(-cs[q, CASE_A] * s)
        acc += d * d
    return math.sqrt(acc)


@callee(cache=True)
def window_entry(i, Tr, Vr, cs, thr, direction, eps, A, B, alpha):
    """Relative time at which case i's trajectory enters the eps-neighbourhood of its active
    facet in the current mode (inf if never): the start of :func:`clock_window`."""
    return _case_cross(cs, i, Tr[i], Vr[i], A, B, alpha, thr - direction * eps, direction, 0.0)


@callee(cache=True)
def window_end(i, s_in, Tr, Vr, cs, thr, direction, eps, A, B, alpha):
    """(s_out, forced): the end of the window that starts at s_in (< inf), and whether it
    ends by the forced switch (u = eps) rather than by leaving the neighbourhood."""
    L_in = thr - direction * eps
    s_force = _case_cross(cs, i, Tr[i], Vr[i], A, B, alpha, thr + direction * eps, direction,
                          s_in)
    s_exit = INF
    if Vr[i]:
        # Only the open flow can turn back (it has at most one critical point).
        s_star = m_open_critical(Tr[i], cs[i, CASE_K], cs[i, CASE_G], cs[i, CASE_F], A, B,
                                 alpha)
        T_in = _case_temp(cs, i, Tr[i], Vr[i], A, B, alpha, s_in)
        P_in = m_pressure(A, B, alpha, s_in)
        u_rate = direction * _case_rate(cs, i, T_in, Vr[i], P_in)
        if s_star > s_in and u_rate >= 0.0:
            s_exit = _case_cross(cs, i, Tr[i], Vr[i], A, B, alpha, L_in, -direction, s_star)
        elif u_rate < 0.0:
            s_exit = _case_cross(cs, i, Tr[i], Vr[i], A, B, alpha, L_in, -direction, s_in)
    if s_exit < s_force:
        return s_exit, False
    return s_force, True


@callee(cache=True)
def clock_window(i, Tr, Vr, cs, thr, direction, eps, A, B, alpha):
    """Relative window [s_in, s_out] of the current mode during which case i's trajectory lies
    in the eps-neighbourhood of its active facet, and whether it ends by the forced switch
    (u = eps) rather than by leaving the neighbourhood. s_in = inf if it never enters."""
    s_in = window_entry(i, Tr, Vr, cs, thr, direction, eps, A, B, alpha)
    if s_in == INF:
        return INF, INF, False
    s_out, forced = window_end(i, s_in, Tr, Vr, cs, thr, direction, eps, A, B, alpha)
    return s_in, s_out, forced


@callee(cache=True)
def intensity(i, s, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B, alpha):
    """w(s) = h(u_i(x(s))) times d(clock)/ds for case i at relative time s (1/s)."""
    Ti = _case_temp(cs, i, Tr[i], Vr[i], A, B, alpha, s)
    u = direction * (Ti - thr)
    if u < -eps:
        return 0.0
    gap = eps - u
    if gap <= 0.0:
        return INF
    w = 1.0 / gap
    if clock == CLOCK_ARCLENGTH:
        w *= clock_speed(s, r0, Vr, cs, A, B, alpha)
    return w


@callee(cache=True)
def _smooth_factor(i, sigma, s_f, P_f, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B,
                   alpha):
    """H = w (s_f - s) at s = s_f - sigma on a piece ending at the pole s_f.

    The gap is the flow's displacement from the forced state (T_f = thr + direction eps,
    P_f at s_f) run backwards by sigma, written without a difference of nearly equal numbers:
    dT = phi(r, -sigma) T'(s_f) (+ the pressure transient's term for an open valve), so it
    keeps full relative accuracy as sigma -> 0 (evaluated from the mode's start instead, the
    gap would carry an absolute error of ulp(T), far above itself near the pole)."""
    T_f = thr + direction * eps
    tau = -sigma
    if Vr[i]:
        k = cs[i, CASE_K]
        g = cs[i, CASE_G]
        f = cs[i, CASE_F]
        if alpha == 0.0:
            dT = phi(k, tau) * (g * P_f + f - k * T_f) + g * A * lin_int(k, tau)
        else:
            dT = phi(k, tau) * (g * A + f - k * T_f) + g * (P_f - A) * psi(k, alpha, tau)
    else:
        a = cs[i, CASE_A]
        dT = phi(a, tau) * (cs[i, CASE_B] - a * T_f)
    gap = -direction * dT
    c = 1.0
    if clock == CLOCK_ARCLENGTH:
        c = clock_speed(s_f - sigma, r0, Vr, cs, A, B, alpha)
    if not gap > 0.0:
        return INF
    return c * sigma / gap


@callee(cache=True)
def _pole_residue(i, s_f, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B, alpha):
    """c(s_f) / u'(s_f): the limit of w (s_f - s) at the forced point (inf if u' = 0)."""
    T_f = thr + direction * eps
    P_f = m_pressure(A, B, alpha, s_f)
    du = direction * _case_rate(cs, i, T_f, Vr[i], P_f)
    c = 1.0
    if clock == CLOCK_ARCLENGTH:
        c = clock_speed(s_f, r0, Vr, cs, A, B, alpha)
    if not du > 0.0:
        return INF
    return c / du


@callee(cache=True)
def _others_speed_sq(row, n, i, r0, Vr, cs, A, B, alpha):
    """At the n nodes row[SCR_S:]: row[SCR_EA + j] = exp(-alpha s_j) and row[SCR_ACC + j] =
    (dP/ds)^2 + sum over q != i of (dT_q/ds)^2 (the closed forms of :func:`clock_speed`).
    Loops over the nodes innermost: their exponentials are independent, so they overlap in
    the CPU (one after the other, each would wait for the last)."""
    if alpha == 0.0:
        for j in range(n):
            row[SCR_EA + j] = 1.0
            row[SCR_ACC + j] = A * A
    else:
        aB = alpha * B
        for j in range(n):
            Ea = math.exp(-alpha * row[SCR_S + j])
            row[SCR_EA + j] = Ea
            row[SCR_ACC + j] = (aB * Ea) ** 2
    for q in range(Vr.shape[0]):
        if q == i:
            continue
        rq = r0[q]
        if Vr[q]:
            k = cs[q, CASE_K]
            gq = cs[q, CASE_G]
            for j in range(n):
                d = _open_rate(row[SCR_S + j], rq, k, gq, A, B, alpha, row[SCR_EA + j])
                row[SCR_ACC + j] += d * d
        else:
            aq = cs[q, CASE_A]
            for j in range(n):
                d = rq * math.exp(-aq * row[SCR_S + j])
                row[SCR_ACC + j] += d * d


@callee(cache=True)
def _fit(row, base, n, i, s_a, s_b, sing, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B,
         alpha):
    """Interpolate the piece's smooth function at n Chebyshev points: w itself, or on the
    piece ending at the pole H = w (s_b - s) = p(t), t in [-1, 1]. Stores in
    row[base + PIECE_COEF:] the coefficients of what is integrated as a polynomial (w, or
    -q with q(t) = (p(1) - p(t)) / (1 - t), an exact division in the Chebyshev basis:
    (1 - T_k) / (1 - t) = k + 2 sum_{0<j<k} (k - j) T_j), so that the integral over the piece
    up to t is p(1) log(2 / (1 - t)) - int_{-1}^t q. Returns (tail, scale, p(1)): the last
    two coefficients of the interpolant and its largest value (inf, 0, 0 if a value is not
    finite).

    The values are :func:`intensity` (regular piece) and :func:`_smooth_factor` (piece ending
    at the pole), computed for all nodes together: case i's own rate comes with its gap
    (the same exponential), the other coordinates from :func:`_others_speed_sq`."""
    c = 0.5 * (s_a + s_b)
    h = 0.5 * (s_b - s_a)
    o = base + PIECE_COEF
    nodes = NODES8 if n == 8 else NODES16
    omx = OMX8 if n == 8 else OMX16
    mat = CHEB8 if n == 8 else CHEB16
    arc = clock == CLOCK_ARCLENGTH
    for j in range(n):
        row[SCR_S + j] = s_b - h * omx[j] if sing else c + h * nodes[j]
    if arc:
        _others_speed_sq(row, n, i, r0, Vr, cs, A, B, alpha)
    if sing:
        # Displacement from the forced state T_f (P_f) run back by sigma (see _smooth_factor)
        # and case i's rate there, from the same phi (and psi).
        T_f = thr + direction * eps
        P_f = m_pressure(A, B, alpha, s_b)
        if Vr[i]:
            k = cs[i, CASE_K]
            g = cs[i, CASE_G]
            f = cs[i, CASE_F]
            for j in range(n):
                tau = -h * omx[j]
                ph = phi(k, tau)
                if alpha == 0.0:
                    c0 = g * P_f + f - k * T_f
                    dT = ph * c0 + g * A * lin_int(k, tau)
                    d = c0 * (1.0 - k * ph) + g * A * ph
                else:
                    c0 = g * A + f - k * T_f
                    ps = psi(k, alpha, tau)
                    dT = ph * c0 + g * (P_f - A) * ps
                    if arc:
                        d = c0 * (1.0 - k * ph) + g * (B * row[SCR_EA + j] - (P_f - A) * k * ps)
                row[SCR_VALS + j] = -direction * dT
                if arc:
                    row[SCR_ACC + j] += d * d
        else:
            a = cs[i, CASE_A]
            rf = cs[i, CASE_B] - a * T_f
            for j in range(n):
                ph = phi(a, -h * omx[j])
                row[SCR_VALS + j] = -direction * ph * rf
                if arc:
                    d = rf * (1.0 - a * ph)
                    row[SCR_ACC + j] += d * d
        for j in range(n):
            gap = row[SCR_VALS + j]
            if not gap > 0.0:
                return INF, 0.0, 0.0
            cj = math.sqrt(row[SCR_ACC + j]) if arc else 1.0
            row[SCR_VALS + j] = cj * (h * omx[j]) / gap
    else:
        if Vr[i]:
            for j in range(n):
                sj = row[SCR_S + j]
                row[SCR_VALS + j] = _case_temp(cs, i, Tr[i], Vr[i], A, B, alpha, sj)
                if arc:
                    d = _open_rate(sj, r0[i], cs[i, CASE_K], cs[i, CASE_G], A, B, alpha,
                                   row[SCR_EA + j])
                    row[SCR_ACC + j] += d * d
        else:
            # T = T0 + T'(0) phi(a, s) and T' = T'(0) e^{-a s} = T'(0) (1 - a phi(a, s)).
            a = cs[i, CASE_A]
            ri = cs[i, CASE_B] - a * Tr[i]
            for j in range(n):
                ph = phi(a, row[SCR_S + j])
                row[SCR_VALS + j] = Tr[i] + ri * ph
                if arc:
                    d = ri * (1.0 - a * ph)
                    row[SCR_ACC + j] += d * d
        for j in range(n):
            u = direction * (row[SCR_VALS + j] - thr)
            if u < -eps:
                row[SCR_VALS + j] = 0.0
                continue
            gap = eps - u
            if gap <= 0.0:
                return INF, 0.0, 0.0
            cj = math.sqrt(row[SCR_ACC + j]) if arc else 1.0
            row[SCR_VALS + j] = cj / gap
    scale = 0.0
    for j in range(n):
        v = row[SCR_VALS + j]
        if not (abs(v) < INF):
            return INF, 0.0, 0.0
        scale = max(scale, abs(v))
    # a_k = sum_j mat[k, j] v_j: the discrete cosine transform as a fixed matrix product.
    for k in range(n):
        acc = 0.0
        for j in range(n):
            acc += mat[k, j] * row[SCR_VALS + j]
        row[o + k] = acc
    tail = abs(row[o + n - 1]) + abs(row[o + n - 2])
    p1 = 0.0
    if sing:
        for k in range(n):
            p1 += row[o + k]
        # q_j = 2 (sum_{k>j} k a_k - j sum_{k>j} a_k) (j >= 1), q_0 = sum_k k a_k; store -q.
        s1 = 0.0
        s2 = 0.0
        for j in range(n - 1, -1, -1):
            a_j = row[o + j]
            qj = (s2 if j == 0 else 2.0 * (s2 - j * s1))
            s1 += a_j
            s2 += j * a_j
            row[o + j] = -qj
    return tail, scale, p1


@callee(cache=True)
def _integrate_coeffs(row, base, n, h):
    """Replace the n coefficients a_k by the n + 1 coefficients of the antiderivative (times
    the half-width h), zero at the piece's left end."""
    o = base + PIECE_COEF
    # Loops, not array expressions: callees of the kernel's parallel loop are compiled with
    # its flags, and an array expression there would become a parallel region of its own.
    a = row[SCR_A:SCR_A + NCH + 2]
    Acoef = row[SCR_INT:SCR_INT + NCH + 1]
    for k in range(NCH + 2):
        a[k] = row[o + k] if k < n else 0.0
    for k in range(NCH + 1):
        Acoef[k] = 0.0
    Acoef[1] = a[0] - 0.5 * a[2]
    for k in range(2, n + 1):
        Acoef[k] = (a[k - 1] - a[k + 1]) / (2.0 * k)
    s0 = 0.0
    sign = -1.0
    for k in range(1, n + 1):
        s0 += sign * Acoef[k]
        sign = -sign
    Acoef[0] = -s0
    for k in range(n + 1):
        row[o + k] = h * Acoef[k]


@callee(cache=True)
def _clenshaw(row, o, m, t):
    """sum_{k < m} row[o + k] T_k(t)."""
    b1 = 0.0
    b2 = 0.0
    for k in range(m - 1, 0, -1):
        b0 = 2.0 * t * b1 - b2 + row[o + k]
        b2 = b1
        b1 = b0
    return t * b1 - b2 + row[o]


@callee(cache=True)
def _piece_value(row, base, s):
    """int_{s_a}^{s} w over the piece (s in [s_a, s_b])."""
    s_a = row[base + PIECE_SA]
    s_b = row[base + PIECE_SB]
    n = int(row[base + PIECE_N])
    t = (2.0 * s - (s_a + s_b)) / (s_b - s_a)
    t = min(max(t, -1.0), 1.0)
    v = _clenshaw(row, base + PIECE_COEF, n + 1, t)
    if row[base + PIECE_SING] != 0.0:
        if s >= s_b:
            return INF
        v += row[base + PIECE_HF] * math.log((s_b - s_a) / (s_b - s))
    return v


@callee(cache=True)
def _piece_eval(row, base, s):
    """(Lambda, w, w') of the piece at s (its integral from s_a, and the first two
    derivatives): one Clenshaw recurrence and its two derivatives in t, run together (three
    independent chains, so they overlap in the CPU)."""
    s_a = row[base + PIECE_SA]
    s_b = row[base + PIECE_SB]
    n = int(row[base + PIECE_N])
    h = 0.5 * (s_b - s_a)
    t = min(max((2.0 * s - (s_a + s_b)) / (s_b - s_a), -1.0), 1.0)
    o = base + PIECE_COEF
    b1 = 0.0
    b2 = 0.0
    d1 = 0.0
    d2 = 0.0
    e1 = 0.0
    e2 = 0.0
    tt = 2.0 * t
    for k in range(n, 0, -1):
        e0 = 4.0 * d1 + tt * e1 - e2
        d0 = 2.0 * b1 + tt * d1 - d2
        b0 = tt * b1 - b2 + row[o + k]
        e2 = e1
        e1 = e0
        d2 = d1
        d1 = d0
        b2 = b1
        b1 = b0
    v = t * b1 - b2 + row[o]
    w = (b1 + t * d1 - d2) / h
    dw = (2.0 * d1 + t * e1 - e2) / (h * h)
    if row[base + PIECE_SING] != 0.0:
        if s >= s_b:
            return INF, INF, INF
        r = s_b - s
        hf = row[base + PIECE_HF]
        v += hf * math.log((s_b - s_a) / r)
        w += hf / r
        dw += hf / (r * r)
    return v, w, dw


@callee(cache=True)
def _solve_piece(row, base, rem, need):
    """The s in piece ``base`` at which its integral reaches rem (> 0; the piece's total is at
    least rem): safeguarded Halley iteration on the piece's explicit Lambda (bisection when a
    step leaves the bracket), from the log term alone (singular piece) or the piece's left
    end. It stops when |Lambda - rem| <= 1e-14 (1 + need), or when the last step is predicted
    to get there: Newton's error after a step dx is about |Lambda''| dx^2 / 2, and Halley's
    is of third order, smaller still."""
    s_a = row[base + PIECE_SA]
    s_b = row[base + PIECE_SB]
    tol = 1e-14 * (1.0 + need)
    lo = s_a
    hi = s_b
    x = s_a
    if row[base + PIECE_SING] != 0.0 and row[base + PIECE_HF] > 0.0:
        xg = s_b - (s_b - s_a) * math.exp(-rem / row[base + PIECE_HF])
        if lo < xg < hi:
            x = xg
    for _ in range(100):
        v, w, dw = _piece_eval(row, base, x)
        F_x = v - rem if x > s_a else -rem
        if abs(F_x) <= tol:
            return x
        if F_x < 0.0:
            lo = x
        else:
            hi = x
        if hi - lo <= 4e-16 * abs(hi):
            return hi
        if w > 0.0 and w < INF:
            dx = -F_x / w
            den = 1.0 + 0.5 * dx * dw / w
            if den > 0.5:
                dx /= den  # Halley
            xn = x + dx
            done = 0.5 * abs(dw) * dx * dx <= tol
        else:
            xn = 0.5 * (lo + hi)
            done = False
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
            done = False
        if done:
            return xn
        x = xn
    return hi


@callee(cache=True)
def _rates_for(clock, Tr, Vr, cs, A, B, alpha):
    """The speed coefficients for the entry points that are not handed them (an allocation:
    not for the kernels' inner loops; the time clock needs none and gets Tr as a stand-in)."""
    if clock != CLOCK_ARCLENGTH:
        return Tr
    r0 = np.empty(Tr.shape[0])
    speed_rates(r0, Tr, Vr, cs, A, B, alpha)
    return r0


@callee(cache=True)
def hazard_build(row, i, clock, Tr, Vr, cs, thr, direction, eps, A, B, alpha):
    """Find case i's window in the mode and represent Lambda on the whole of it in ``row``
    (float64 [HZ_COLS]). Returns (s_in, s_end, forced): the window's start, the end of the
    representation (the window's end, or the end of its last piece if they ran out, or the
    cut of an unbounded window at a finite end) and whether it ends at the pole; s_in = inf
    if the window is empty."""
    s_in, s_out, forced = clock_window(i, Tr, Vr, cs, thr, direction, eps, A, B, alpha)
    r0 = _rates_for(clock, Tr, Vr, cs, A, B, alpha)
    hazard_represent(row, i, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B, alpha, s_in,
                     s_out, forced, INF, INF)
    return s_in, row[HZ_S_OUT], row[HZ_FORCED] != 0.0


@callee(cache=True)
def hazard_represent(row, i, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B, alpha, s_in,
                     s_out, forced, need, s_cap):
    """Represent Lambda on case i's window (s_in, s_out, forced) from s_in on, piece by piece
    from left to right, only as far as it is needed: until it reaches ``need`` (> 0; the
    switching), or the end of the window, or just past ``s_cap`` (a relative time the step
    cannot pass: an earlier switching or stop already known). Returns (s_switch, s_stop):
    the switching time (inf if not in the represented part) and a relative time at which the
    kernel must stop without switching (inf if none): the re-entry into the neighbourhood
    after a window that ends without switching, the cut of an unbounded window, or the end
    of the last piece when MAX_PIECES ran out. ``row`` then holds Lambda on
    [s_in, row[HZ_S_OUT]] for :func:`hazard_cum`; r0: :func:`speed_rates` (arclength).

    Pieces: the first one is as long as twice the switching time guessed from the pole's
    residue (the whole window without a need); each next one twice the last; a piece whose
    end comes closer to the pole than its own length runs to the pole (the pole split off).
    A piece whose smooth factor fails the tail test with 8 and then 16 points is halved and
    fitted again (accepted as it is only below 1e-6 of the represented span or 1e-12 s: then
    its share of Lambda, hence its error, is negligible)."""
    row[HZ_KIND] = KIND_NONE
    row[HZ_S_IN] = s_in
    row[HZ_S_OUT] = s_out
    row[HZ_FORCED] = 1.0 if forced else 0.0
    row[HZ_CUT] = 0.0
    row[HZ_NP] = 0
    if s_in == INF:
        return INF, INF
    if clock == CLOCK_TIME and not Vr[i] and s_out < INF:
        a = cs[i, CASE_A]
        Cc = cs[i, CASE_B] / a - thr - eps
        if s_in > 0.0:
            g0 = 2.0 * eps
        else:
            g0 = eps - (Tr[i] - thr)
        if a > 0.0 and Cc > 0.0 and g0 > 0.0:
            row[HZ_KIND] = KIND_CLOSED_TIME
            row[HZ_G0] = g0
            row[HZ_C] = Cc
            row[HZ_RATE] = a
            if need == INF:
                return INF, INF
            if need <= 0.0:
                return s_in, INF
            return hazard_solve(row, need), INF
    row[HZ_KIND] = KIND_CHEB
    stop_at_end = False  # the end of the window is a stop without switching
    if s_out == INF:
        # The flow settles inside the neighbourhood: cut the window at a finite end and stop
        # there (the next step starts over).
        rmin = alpha if alpha > 0.0 else 1.0
        kq = cs[i, CASE_K] if Vr[i] else cs[i, CASE_A]
        if kq > 0.0:
            rmin = min(rmin, kq)
        s_out = s_in + 10.0 / rmin
        forced = False
        row[HZ_S_OUT] = s_out
        row[HZ_FORCED] = 0.0
        row[HZ_CUT] = 1.0
        stop_at_end = True
    if need <= 0.0:
        row[HZ_S_OUT] = s_in
        row[HZ_FORCED] = 0.0
        return s_in, INF
    if not s_out > s_in:
        return (s_out if forced else INF), INF
    # A forced end is a simple pole of w unless the forced level is only touched (u' = 0).
    H_f = INF
    if forced:
        H_f = _pole_residue(i, s_out, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B, alpha)
    split_pole = H_f < INF
    e = s_out
    if s_cap < INF:
        e = min(s_out, s_cap + 2.0 * max(1e-12, 1e-13 * s_cap))
    if e < s_out:
        stop_at_end = False  # the step ends before the window does
    L = e - s_in
    if split_pole and need < INF and H_f > 0.0:
        # Lambda ~ H_f log((s_f - s_in) / (s_f - s)) if H were constant on the window.
        guess = (s_out - s_in) * (-math.expm1(-need / H_f))
        if 2.0 * guess < L:
            L = 2.0 * guess
    min_len = 1e-6 * (e - s_in)
    # A piece ending closer to the pole than POLE_REACH times its length runs to the pole:
    # interpolating w itself there would need pieces graded towards the pole (8 points need
    # the pole some 20 lengths away). Once such a long piece fails, only a piece that comes
    # within its own length of the pole does.
    reach = POLE_REACH
    blocked = False  # the piece from sa to the pole failed: only shorter ones from sa
    # The point counts as int64 values, not constants: numba compiles a callee once per
    # literal argument (_fit and _others_speed_sq twice over, 5 CPU s of the cold compile).
    n_few = np.int64(8)
    n_many = np.int64(NCH)
    npc = 0
    cum = 0.0
    sa = s_in
    while True:
        sb = min(sa + L, e)
        sing = False
        if split_pole and not blocked and (sb >= s_out or s_out - sb < reach * (sb - sa)):
            sb = s_out
            sing = True
        base = HZ_HEAD + npc * PIECE_COLS
        n_used = n_few
        tail, scale, p1 = _fit(row, base, n_few, i, sa, sb, sing, clock, Tr, Vr, cs, r0, thr,
                               direction, eps, A, B, alpha)
        if not tail <= TAIL_TOL * scale:
            n_used = n_many
            tail, scale, p1 = _fit(row, base, n_many, i, sa, sb, sing, clock, Tr, Vr, cs, r0,
                                   thr, direction, eps, A, B, alpha)
            if not tail <= TAIL_TOL * scale and sb - sa > max(min_len, 1e-12 * (1.0 + sb)):
                L = 0.5 * (sb - sa)
                if sing:
                    blocked = True
                    reach = 1.0
                continue
        blocked = False
        _integrate_coeffs(row, base, n_used, 1.0 if sing else 0.5 * (sb - sa))
        row[base + PIECE_SA] = sa
        row[base + PIECE_SB] = sb
        row[base + PIECE_SING] = 1.0 if sing else 0.0
        row[base + PIECE_HF] = p1
        row[base + PIECE_CUM0] = cum
        row[base + PIECE_N] = n_used
        npc += 1
        row[HZ_NP] = npc
        if sing:
            row[HZ_S_OUT] = s_out
            row[HZ_FORCED] = 1.0
            if need == INF:
                return INF, INF
            return _solve_piece(row, base, need - cum, need), INF
        total = _clenshaw(row, base + PIECE_COEF, n_used + 1, 1.0)
        row[HZ_S_OUT] = sb
        row[HZ_FORCED] = 0.0
        if cum + total >= need:
            return _solve_piece(row, base, need - cum, need), INF
        cum += total
        if sb >= e:
            if e < s_out:
                return INF, INF  # cut by s_cap
            if forced:
                # The forced level only touched (no pole to split): it switches there.
                row[HZ_FORCED] = 1.0
                return s_out, INF
            if stop_at_end:
                return INF, s_out
            # The trajectory may re-enter the neighbourhood later in this mode: stop there.
            return INF, _case_cross(cs, i, Tr[i], Vr[i], A, B, alpha, thr - direction * eps,
                                    direction, s_out)
        if npc == MAX_PIECES:
            return INF, sb  # out of pieces: stop here and start over
        L = 2.0 * (sb - sa)
        sa = sb


@callee(cache=True)
def hazard_pole(row):
    """Where this representation puts the pole of w (the forced point; inf if none): s_out,
    or for the closed form its own s_in + log1p(g0 / C) / a (equal to rounding)."""
    if row[HZ_FORCED] == 0.0:
        return INF
    if row[HZ_KIND] == KIND_CLOSED_TIME:
        return row[HZ_S_IN] + math.log1p(row[HZ_G0] / row[HZ_C]) / row[HZ_RATE]
    return row[HZ_S_OUT]


@callee(cache=True)
def hazard_cum(row, s):
    """Lambda(s) = int_{s_in}^{min(s, s_out)} w (0 before the window); inf at the pole."""
    s_in = row[HZ_S_IN]
    if not s > s_in:
        return 0.0
    s_out = row[HZ_S_OUT]
    if s >= s_out:
        if row[HZ_FORCED] != 0.0:
            return INF
        s = s_out
    if row[HZ_KIND] == KIND_CLOSED_TIME:
        a = row[HZ_RATE]
        Cc = row[HZ_C]
        g0 = row[HZ_G0]
        x = Cc * math.expm1(a * (s - s_in)) / g0
        if x <= 0.5:
            return -math.log1p(-x) / (a * Cc)
        # Near the pole s_p: 1 - x = -(C + g0) expm1(-a (s_p - s)) / g0, without the
        # cancellation of 1 - x.
        d = hazard_pole(row) - s
        if not d > 0.0:
            return INF
        return -math.log(-(Cc + g0) * math.expm1(-a * d) / g0) / (a * Cc)
    npc = int(row[HZ_NP])
    for p in range(npc):
        base = HZ_HEAD + p * PIECE_COLS
        if s <= row[base + PIECE_SB] or p == npc - 1:
            return row[base + PIECE_CUM0] + _piece_value(row, base, s)
    return 0.0


@callee(cache=True)
def hazard_total(row):
    """Lambda over the whole window (inf for a forced window)."""
    if row[HZ_FORCED] != 0.0:
        return INF
    return hazard_cum(row, row[HZ_S_OUT])


@callee(cache=True)
def hazard_solve(row, need):
    """The s in the represented window with Lambda(s) = need > 0 (inf if its total is less).
    Closed form for the closed-valve time clock; else safeguarded Newton on the piece's
    explicit Lambda (:func:`_solve_piece`)."""
    s_in = row[HZ_S_IN]
    s_out = row[HZ_S_OUT]
    forced = row[HZ_FORCED] != 0.0
    if row[HZ_KIND] == KIND_CLOSED_TIME:
        a = row[HZ_RATE]
        Cc = row[HZ_C]
        ds = math.log1p(row[HZ_G0] * (-math.expm1(-a * Cc * need)) / Cc) / a
        return min(s_in + ds, s_out)
    npc = int(row[HZ_NP])
    if npc == 0:
        return s_out if forced else INF
    for p in range(npc):
        base = HZ_HEAD + p * PIECE_COLS
        if row[base + PIECE_SING] == 0.0:
            end = row[base + PIECE_CUM0] + _clenshaw(row, base + PIECE_COEF,
                                                     int(row[base + PIECE_N]) + 1, 1.0)
            if end < need:
                if p < npc - 1:
                    continue
                return INF
        return _solve_piece(row, base, need - row[base + PIECE_CUM0], need)
    return INF


@callee(cache=True)
def clock_candidate(row, i, lam_i, E_i, clock, Tr, Vr, cs, thr, direction, eps, A, B, alpha,
                    s_cap):
    """Relative time at which lam_i + Lambda reaches E_i in this mode (inf if not), the window
    (s_in, end of its representation), and the relative time at which to stop without
    switching (:func:`hazard_represent`; inf if none). Fills ``row`` for :func:`hazard_cum`.

    ``s_cap``: an earlier switching is already known (relative s). A window that opens
    after it (beyond the tie tolerance) cannot hold this step's switching nor any of its
    hazard, so it is not represented (returns inf; the next step looks again); one that opens
    before is represented only as far as needed. (The dense kernel calls
    :func:`hazard_represent` directly, with the speed's coefficients computed once per mode.)"""
    s_in, s_out, forced = clock_window(i, Tr, Vr, cs, thr, direction, eps, A, B, alpha)
    if s_cap < INF and s_in < INF and s_in > s_cap + 2.0 * max(1e-12, 1e-13 * s_cap):
        row[HZ_KIND] = KIND_NONE
        row[HZ_S_IN] = s_in
        row[HZ_S_OUT] = s_out
        row[HZ_FORCED] = 0.0
        return INF, s_in, s_out, INF
    r0 = _rates_for(clock, Tr, Vr, cs, A, B, alpha)
    s_sw, s_stop = hazard_represent(row, i, clock, Tr, Vr, cs, r0, thr, direction, eps, A, B,
                                    alpha, s_in, s_out, forced, E_i - lam_i, s_cap)
    return s_sw, s_in, row[HZ_S_OUT], s_stop


@callee(cache=True)
def closed_time_switch(T0, a, b, T_u, eps, need):
    """Seconds from a closed valve's state T0 (degrees C) to its switching under the time
    clock, with ``need`` = E - lam of its exponential target still to integrate: the entry
    into the neighbourhood (closed form) plus the closed-form root. The closed flow does not
    involve P, so this holds whatever the modes in between (the event-queue kernel computes
    it once, when the valve closes)."""
    C = b / a - T_u - eps
    if T0 >= T_u - eps:
        s_in = 0.0
        g0 = eps - (T0 - T_u)
    else:
        s_in = closed_cross_up(T0, a, b, T_u - eps)
        g0 = 2.0 * eps
    if not g0 > 0.0:
        return s_in
    if need <= 0.0:
        return s_in
    return s_in + math.log1p(g0 * (-math.expm1(-a * C * need)) / C) / a


@callee(cache=True)
def closed_time_lam(T0, a, b, T_u, eps, d):
    """Lambda of the time clock accumulated by a closed valve over the d seconds from its
    state T0 (0 before the neighbourhood)."""
    C = b / a - T_u - eps
    if T0 >= T_u - eps:
        s_in = 0.0
        g0 = eps - (T0 - T_u)
    else:
        s_in = closed_cross_up(T0, a, b, T_u - eps)
        g0 = 2.0 * eps
    if not d > s_in or not g0 > 0.0:
        return 0.0
    x = C * math.expm1(a * (d - s_in)) / g0
    if x >= 1.0:
        return INF
    return -math.log1p(-x) / (a * C)
