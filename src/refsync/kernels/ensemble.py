"""The ensemble simulation kernel: exact event-driven simulation of the refrigeration hybrid
system with (optional) switching noise, in parallel over trajectories.

Everything here works on plain arrays. One call advances every trajectory from its state in
the state arrays to ``t_stop`` (or until its event or sample buffer is full), so the driver
in :mod:`refsync.simulation` can run long horizons in chunks, show progress and bound memory.

Per-trajectory state (row r of each array)::

    t[r], j[r]          hybrid time (seconds, jump count)
    T[r, i], P[r]       temperatures (degrees C), suction pressure (bar)
    valve[r, i]         delta_i in {0, 1}
    lev[r, i]           distance clock: the switching offset U of the active facet;
                        time/arclength clocks: the exponential target E of the active facet
    lam[r, i]           integrated hazard so far on the active facet (time/arclength/sampled)
    aux[r, i]           sampled method, distance clock: running maximum of u
    rng[r, :]           xoshiro256** state
    ksample[r]          index of the next sample time t0 + k * sample_dt
    status[r]           0 running, 1 reached t_end, 2 buffer full, 3 Zeno

Simultaneous switchings: cases whose switching times agree to ``TIE_RTOL`` (relative, and
at least ``TIE_ATOL`` seconds) switch at the same instant, one jump each, in increasing case
order, so j grows by one per switching and no event is lost or duplicated.

This dense kernel recomputes every case's next crossing at every event (cost O(N) per event).
For the exact method with the distance clock, and without noise, :func:`refsync.simulate`
runs the event-queue kernel of :mod:`refsync.kernels.queue` instead, which follows the same
rules and gives the same events at a cost per event independent of N (docs/performance.md).
"""
import math

import numpy as np
from numba import njit, prange

from .flows import cross, open_critical, pressure, rate, temp
from .quadrature import WG, WGK, XGK
from .rng import exponential, uniform01

INF = math.inf
CLOCK_DISTANCE, CLOCK_ARCLENGTH, CLOCK_TIME = 0, 1, 2
METHOD_EXACT, METHOD_SAMPLED = 0, 1
RUNNING, FINISHED, BUFFER_FULL, ZENO = 0, 1, 2, 3
TIE_RTOL = 1e-13
TIE_ATOL = 1e-12
MAX_ZERO_STEPS_PER_CASE = 4


@njit(cache=True)
def _new_level(clock, method, eps, rng):
    """Draw the noise of a newly active facet: U for the exact distance clock, else E.

    One draw from the stream either way. For the distance clock the switching offset solves
    int_{-eps}^U h = E, i.e. U = eps - 2 eps exp(-E) with E = -log1p(-V), V uniform on
    [0, 1); since exp(-E) = 1 - V this is U = eps (2 V - 1), computed directly from the same
    V (equal to the exponential form up to rounding, and two transcendental calls cheaper).
    """
    if clock == CLOCK_DISTANCE and method == METHOD_EXACT:
        return eps * (2.0 * uniform01(rng) - 1.0)
    return exponential(rng)


@njit(cache=True)
def _speed(s, Tr, Vr, a, b, k, g, f, Pinf, dP, alpha):
    """|dx/dt| at relative time s (arc length per second in (T_1, ..., T_N, P) space)."""
    P = pressure(Pinf, dP, alpha, s)
    acc = (-alpha * (P - Pinf)) ** 2
    for q in range(Tr.shape[0]):
        Tq = temp(Tr[q], Vr[q], a[q], b[q], k[q], g[q], f[q], Pinf, dP, alpha, s)
        acc += rate(Tq, Vr[q], a[q], b[q], k[q], g[q], f[q], P) ** 2
    return math.sqrt(acc)


@njit(cache=True)
def _intensity_rounding(i, s, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf, dP, alpha):
    """(h(u_i) d(clock)/ds, its rounding error). Near the forced point u = eps the gap eps - u
    is a difference of nearly equal numbers, so the integrand carries a relative error of about
    2.2e-16 (|T| + |thr| + eps) / gap: no quadrature can resolve it below that."""
    Ti = temp(Tr[i], Vr[i], a[i], b[i], k[i], g[i], f[i], Pinf, dP, alpha, s)
    u = direction * (Ti - thr)
    if u < -eps:
        return 0.0, 0.0
    gap = eps - u
    if gap <= 0.0:
        return INF, INF
    w = 1.0 / gap
    if clock == CLOCK_ARCLENGTH:
        w *= _speed(s, Tr, Vr, a, b, k, g, f, Pinf, dP, alpha)
    return w, w * 2.2e-16 * (abs(Ti) + abs(thr) + eps) / gap


@njit(cache=True)
def _intensity(i, s, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf, dP, alpha):
    """h(u_i(x(s))) times d(clock)/ds for case i, at relative time s."""
    return _intensity_rounding(i, s, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf,
                               dP, alpha)[0]


@njit(cache=True)
def _gk15(i, lo, hi, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf, dP, alpha):
    """(integral, error estimate, rounding floor) of the intensity on [lo, hi], Kronrod 15."""
    c = 0.5 * (lo + hi)
    hw = 0.5 * (hi - lo)
    fc, rc = _intensity_rounding(i, c, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf,
                                 dP, alpha)
    rk = fc * WGK[7]
    rg = fc * WG[3]
    rr = rc * WGK[7]
    for q in range(7):
        x = hw * XGK[q]
        f1, r1 = _intensity_rounding(i, c - x, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps,
                                     Pinf, dP, alpha)
        f2, r2 = _intensity_rounding(i, c + x, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps,
                                     Pinf, dP, alpha)
        rk += WGK[q] * (f1 + f2)
        rr += WGK[q] * (r1 + r2)
        if q % 2 == 1:
            rg += WG[q // 2] * (f1 + f2)
    return rk * hw, abs((rk - rg) * hw), rr * hw


@njit(cache=True)
def integrate_intensity(i, lo, hi, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps,
                        Pinf, dP, alpha):
    """int_lo^hi h(u_i) d(clock), adaptive GK15 to about 1e-13 relative."""
    if not hi > lo:
        return 0.0
    stack_lo = np.empty(200)
    stack_hi = np.empty(200)
    n = 1
    stack_lo[0] = lo
    stack_hi[0] = hi
    total = 0.0
    while n > 0:
        n -= 1
        x0 = stack_lo[n]
        x1 = stack_hi[n]
        val, err, floor = _gk15(i, x0, x1, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps,
                                Pinf, dP, alpha)
        # Accept at the requested accuracy, or once the error estimate is at the integrand's
        # own rounding level (refining further only chases rounding noise near u = eps).
        if (err <= 1e-14 + 1e-13 * abs(val) or err <= 50.0 * floor or n >= 198
                or (x1 - x0) <= 1e-14 * (1.0 + abs(x1))):
            total += val
        else:
            m = 0.5 * (x0 + x1)
            stack_lo[n] = x0
            stack_hi[n] = m
            stack_lo[n + 1] = m
            stack_hi[n + 1] = x1
            n += 2
    return total


@njit(cache=True)
def _clock_window(i, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf, dP, alpha):
    """Relative window [s_in, s_out] of the current mode during which case i's trajectory lies
    in the eps-neighbourhood of its active facet, and whether it ends by the forced switch
    (u = eps) rather than by leaving the neighbourhood. s_in = inf if it never enters."""
    L_in = thr - direction * eps
    L_force = thr + direction * eps
    s_in = cross(Tr[i], Vr[i], a[i], b[i], k[i], g[i], f[i], Pinf, dP, alpha, L_in, direction, 0.0)
    if s_in == INF:
        return INF, INF, False
    s_force = cross(Tr[i], Vr[i], a[i], b[i], k[i], g[i], f[i], Pinf, dP, alpha, L_force,
                    direction, s_in)
    s_exit = INF
    if Vr[i]:
        # Only the open flow can turn back (it has at most one critical point).
        s_star = open_critical(Tr[i], k[i], g[i], f[i], Pinf, dP, alpha)
        T_in = temp(Tr[i], Vr[i], a[i], b[i], k[i], g[i], f[i], Pinf, dP, alpha, s_in)
        P_in = pressure(Pinf, dP, alpha, s_in)
        u_rate = direction * rate(T_in, Vr[i], a[i], b[i], k[i], g[i], f[i], P_in)
        if s_star > s_in and u_rate >= 0.0:
            s_exit = cross(Tr[i], Vr[i], a[i], b[i], k[i], g[i], f[i], Pinf, dP, alpha, L_in,
                           -direction, s_star)
        elif u_rate < 0.0:
            s_exit = cross(Tr[i], Vr[i], a[i], b[i], k[i], g[i], f[i], Pinf, dP, alpha, L_in,
                           -direction, s_in)
    if s_exit < s_force:
        return s_in, s_exit, False
    return s_in, s_force, True


@njit(cache=True)
def _clock_candidate(i, lam_i, E_i, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps,
                     Pinf, dP, alpha):
    """Relative time at which lam_i + int h d(clock) reaches E_i in this mode (inf if not),
    with the window (s_in, s_out) of the neighbourhood."""
    s_in, s_out, forced = _clock_window(i, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf, dP, alpha)
    if s_in == INF:
        return INF, s_in, s_out, INF
    need = E_i - lam_i
    if need <= 0.0:
        return s_in, s_in, s_out, INF
    if not forced:
        total = integrate_intensity(i, s_in, s_out, clock, Tr, Vr, a, b, k, g, f, thr, direction,
                                    eps, Pinf, dP, alpha)
        if total < need:
            # The trajectory may re-enter the neighbourhood later in this mode: stop there.
            s_re = cross(Tr[i], Vr[i], a[i], b[i], k[i], g[i], f[i], Pinf, dP, alpha,
                         thr - direction * eps, direction, s_out)
            return INF, s_in, s_out, s_re
    # Root of F(s) = int_{s_in}^s w - need on [s_in, s_out); F increases, F(s_out) > 0
    # (infinite at a forced end). Safeguarded Newton, F' = w, F evaluated from the last point
    # below the root.
    lo = s_in
    F_lo = -need
    hi = s_out
    x = lo
    for _ in range(200):
        w = _intensity(i, x, clock, Tr, Vr, a, b, k, g, f, thr, direction, eps, Pinf, dP, alpha)
        F_x = F_lo + integrate_intensity(i, lo, x, clock, Tr, Vr, a, b, k, g, f, thr,
                                         direction, eps, Pinf, dP, alpha) if x > lo else F_lo
        if abs(F_x) <= 1e-13 * (1.0 + need):
            return x, s_in, s_out, INF
        if F_x < 0.0:
            lo = x
            F_lo = F_x
        else:
            hi = x
        if hi - lo <= 4e-16 * hi:
            return hi, s_in, s_out, INF
        xn = x - F_x / w if (w > 0.0 and w < INF) else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        x = xn
    return hi, s_in, s_out, INF


@njit(cache=True)
def record_event(r, t_ev, j_ev, q, valve_q, X, P_ev, record_states, ev_t, ev_j, ev_case,
                 ev_valve, ev_x, ev_count):
    """Append one switching (time, jump, 0-based case, new valve, state X[0..N-1], P) to
    trajectory r's event buffer (the caller checked there is room)."""
    c = ev_count[r]
    ev_t[r, c] = t_ev
    ev_j[r, c] = j_ev
    ev_case[r, c] = q
    ev_valve[r, c] = valve_q
    if record_states:
        N = X.shape[0]
        for p in range(N):
            ev_x[r, c, p] = X[p]
        ev_x[r, c, N] = P_ev
    ev_count[r] = c + 1


@njit(cache=True)
def _record_samples(r, t_from, t_to, inclusive, Tr, Vr, Pinf, dP, alpha, a, b, k, g, f,
                    t0, sample_dt, ksample, sm_x, sm_v, sm_count):
    """Write the samples with t_from <= t0 + k dt < t_to (<= t_to if inclusive). Returns False
    (and writes nothing more) if the sample buffer fills."""
    if sample_dt <= 0.0:
        return True
    N = Tr.shape[0]
    cap = sm_x.shape[1]
    while True:
        tau = t0 + ksample[r] * sample_dt
        if tau > t_to or (tau == t_to and not inclusive):
            return True
        if sm_count[r] >= cap:
            return False
        s = tau - t_from
        c = sm_count[r]
        for q in range(N):
            sm_x[r, c, q] = temp(Tr[q], Vr[q], a[q], b[q], k[q], g[q], f[q], Pinf, dP, alpha, s)
            sm_v[r, c, q] = Vr[q]
        sm_x[r, c, N] = pressure(Pinf, dP, alpha, s)
        sm_count[r] = c + 1
        ksample[r] += 1


@njit(cache=True)
def _samples_before(r, t_to, t0, sample_dt, ksample):
    """Number of sample times before t_to still to be written."""
    if sample_dt <= 0.0:
        return 0
    n_end = math.floor((t_to - t0) / sample_dt) + 1
    return max(0, n_end - ksample[r])


@njit(cache=True)
def run_one_exact(r, t_stop, t_end, t0, a, b, k, g, f, m, Tl, Tu, eps, alpha, beta, clock,
                  t, j, T, P, valve, lev, lam, rng, ksample, status,
                  record_events, record_states, ev_t, ev_j, ev_case, ev_valve, ev_x, ev_count,
                  sample_dt, sm_x, sm_v, sm_count):
    N = T.shape[1]
    Tr = T[r]
    Vr = valve[r]
    cand = np.empty(N)
    win_in = np.empty(N)
    win_out = np.empty(N)
    ev_cap = ev_t.shape[1]
    zero_steps = 0
    msum = 0.0
    for q in range(N):
        if Vr[q]:
            msum += m[q]
    while t[r] < t_stop:
        if record_events and ev_count[r] + N > ev_cap:
            status[r] = BUFFER_FULL
            return
        Pinf = (beta + msum) / alpha
        dP = P[r] - Pinf
        s_min = INF
        s_brk = INF  # earliest re-entry into a neighbourhood (a stop without switching)
        for q in range(N):
            direction = -1.0 if Vr[q] else 1.0
            thr = Tl[q] if Vr[q] else Tu[q]
            if eps[q] == 0.0 or clock == CLOCK_DISTANCE:
                L = thr + direction * lev[r, q] if eps[q] > 0.0 else thr
                cand[q] = cross(Tr[q], Vr[q], a[q], b[q], k[q], g[q], f[q], Pinf, dP, alpha, L,
                                direction, 0.0)
                win_in[q] = INF
            else:
                cand[q], win_in[q], win_out[q], s_re = _clock_candidate(
                    q, lam[r, q], lev[r, q], clock, Tr, Vr, a, b, k, g, f, thr, direction,
                    eps[q], Pinf, dP, alpha)
                if s_re < s_brk:
                    s_brk = s_re
            if cand[q] < s_min:
                s_min = cand[q]
        t_now = t[r]
        step = s_min
        switching = True
        if s_brk < s_min:
            step = s_brk
            switching = False
        if t_now + step > t_stop:
            step = t_stop - t_now
            switching = False
        if sample_dt > 0.0:
            # Stop short of the step if the samples it spans do not fit.
            room = sm_x.shape[1] - sm_count[r]
            if _samples_before(r, t_now + step, t0, sample_dt, ksample) > room:
                step = t0 + (ksample[r] + room) * sample_dt - t_now
                switching = False
                status[r] = BUFFER_FULL
        inclusive = (not switching) and t_now + step >= t_end
        if not _record_samples(r, t_now, t_now + step, inclusive, Tr, Vr, Pinf, dP, alpha,
                               a, b, k, g, f, t0, sample_dt, ksample, sm_x, sm_v, sm_count):
            status[r] = BUFFER_FULL
        # Accumulate the integrated hazard over the part of each window this step covers.
        if clock != CLOCK_DISTANCE:
            for q in range(N):
                if eps[q] > 0.0 and win_in[q] < step:
                    direction = -1.0 if Vr[q] else 1.0
                    thr = Tl[q] if Vr[q] else Tu[q]
                    lam[r, q] += integrate_intensity(q, win_in[q], min(win_out[q], step), clock,
                                                     Tr, Vr, a, b, k, g, f, thr, direction,
                                                     eps[q], Pinf, dP, alpha)
        # Advance the continuous state in closed form.
        for q in range(N):
            Tr[q] = temp(Tr[q], Vr[q], a[q], b[q], k[q], g[q], f[q], Pinf, dP, alpha, step)
        P[r] = pressure(Pinf, dP, alpha, step)
        if switching:
            t[r] = t_now + step
        else:
            t[r] = t_stop if step == t_stop - t_now else t_now + step
            if status[r] == BUFFER_FULL:
                return
            continue
        if step == 0.0:
            zero_steps += 1
            if zero_steps > MAX_ZERO_STEPS_PER_CASE * N + 4:
                status[r] = ZENO
                return
        else:
            zero_steps = 0
        tol = max(TIE_ATOL, TIE_RTOL * s_min)
        for q in range(N):
            if cand[q] - s_min <= tol:
                Vr[q] = 1 - Vr[q]
                msum += m[q] if Vr[q] else -m[q]
                j[r] += 1
                lam[r, q] = 0.0
                lev[r, q] = _new_level(clock, METHOD_EXACT, eps[q], rng[r])
                if record_events:
                    record_event(r, t[r], j[r], q, Vr[q], Tr, P[r], record_states, ev_t, ev_j,
                                 ev_case, ev_valve, ev_x, ev_count)
        if msum < 0.0:  # rounding of the running sum when all valves close
            msum = 0.0
    if t[r] >= t_end:
        status[r] = FINISHED


@njit(cache=True)
def run_one_sampled(r, t_stop, t_end, t0, dt, a, b, k, g, f, m, Tl, Tu, eps, alpha, beta, clock,
                    t, j, T, P, valve, lev, lam, aux, rng, ksample, status,
                    record_events, record_states, ev_t, ev_j, ev_case, ev_valve, ev_x, ev_count,
                    sample_dt, sm_x, sm_v, sm_count):
    """The paper's sampled implementation: the exact flow is sampled every dt seconds, the
    intensity is integrated sample by sample (right-point rule) and a valve switches at the
    first sample where the integral exceeds its exponential target."""
    N = T.shape[1]
    Tr = T[r]
    Vr = valve[r]
    Tprev = np.empty(N)
    ev_cap = ev_t.shape[1]
    msum = 0.0
    for q in range(N):
        if Vr[q]:
            msum += m[q]
    while t[r] < t_stop:
        if record_events and ev_count[r] + N > ev_cap:
            status[r] = BUFFER_FULL
            return
        t_now = t[r]
        # Steps lie on the grid t0 + n dt so that chunked runs match unchunked ones. A t_now on
        # the grid is t0 + n dt rounded, off by up to ulp(t) / 2, which is more than 1e-9 dt
        # far from t0 (1e-10 s at 1e6 s): snap within that too, and never step by 0.
        snap = max(1e-9, 8e-16 * (abs(t_now) + abs(t0)) / dt)
        n_next = math.floor((t_now - t0) / dt + snap) + 1
        t_next = t0 + n_next * dt
        if not t_next > t_now:
            n_next += 1
            t_next = t0 + n_next * dt
        step = min(t_next, t_stop) - t_now
        Pinf = (beta + msum) / alpha
        dP = P[r] - Pinf
        if sample_dt > 0.0:
            room = sm_x.shape[1] - sm_count[r]
            if _samples_before(r, t_now + step, t0, sample_dt, ksample) > room:
                status[r] = BUFFER_FULL
                return
        inclusive = t_now + step >= t_end
        _record_samples(r, t_now, t_now + step, inclusive, Tr, Vr, Pinf, dP, alpha,
                        a, b, k, g, f, t0, sample_dt, ksample, sm_x, sm_v, sm_count)
        P_old = P[r]
        for q in range(N):
            Tprev[q] = Tr[q]
            Tr[q] = temp(Tr[q], Vr[q], a[q], b[q], k[q], g[q], f[q], Pinf, dP, alpha, step)
        P[r] = pressure(Pinf, dP, alpha, step)
        t[r] = t_now + step
        if t[r] < t_next and t[r] < t_end:
            continue  # a chunk boundary inside a step: no sample point here
        dist = 0.0
        if clock == CLOCK_ARCLENGTH:
            dist = (P[r] - P_old) ** 2
            for q in range(N):
                dist += (Tr[q] - Tprev[q]) ** 2
            dist = math.sqrt(dist)
        for q in range(N):
            direction = -1.0 if Vr[q] else 1.0
            thr = Tl[q] if Vr[q] else Tu[q]
            u = direction * (Tr[q] - thr)
            e = eps[q]
            fire = False
            if e == 0.0:
                fire = u >= 0.0
            elif u >= e:
                fire = True
            elif u >= -e:
                h = 1.0 / (e - u)
                if clock == CLOCK_TIME:
                    lam[r, q] += h * step
                elif clock == CLOCK_ARCLENGTH:
                    lam[r, q] += h * dist
                else:
                    if u > aux[r, q]:
                        lam[r, q] += h * (u - max(aux[r, q], -e))
                        aux[r, q] = u
                fire = lam[r, q] >= lev[r, q]
            if fire:
                Vr[q] = 1 - Vr[q]
                msum += m[q] if Vr[q] else -m[q]
                j[r] += 1
                lam[r, q] = 0.0
                aux[r, q] = -INF
                lev[r, q] = _new_level(clock, METHOD_SAMPLED, e, rng[r])
                if record_events:
                    record_event(r, t[r], j[r], q, Vr[q], Tr, P[r], record_states, ev_t, ev_j,
                                 ev_case, ev_valve, ev_x, ev_count)
        if msum < 0.0:
            msum = 0.0
    if t[r] >= t_end:
        status[r] = FINISHED


@njit(cache=True, parallel=True)
def run_ensemble(t_stop, t_end, t0, method, dt, a, b, k, g, f, m, Tl, Tu, eps, alpha, beta, clock,
                 t, j, T, P, valve, lev, lam, aux, rng, ksample, status,
                 record_events, record_states, ev_t, ev_j, ev_case, ev_valve, ev_x, ev_count,
                 sample_dt, sm_x, sm_v, sm_count):
    """Advance every running trajectory to t_stop (see the module docstring for the arrays)."""
    n = T.shape[0]
    for r in prange(n):
        if status[r] == FINISHED or status[r] == ZENO:
            continue
        status[r] = RUNNING
        if method == METHOD_EXACT:
            run_one_exact(r, t_stop, t_end, t0, a, b, k, g, f, m, Tl, Tu, eps, alpha, beta, clock,
                          t, j, T, P, valve, lev, lam, rng, ksample, status,
                          record_events, record_states, ev_t, ev_j, ev_case, ev_valve, ev_x,
                          ev_count, sample_dt, sm_x, sm_v, sm_count)
        else:
            run_one_sampled(r, t_stop, t_end, t0, dt, a, b, k, g, f, m, Tl, Tu, eps, alpha, beta,
                            clock, t, j, T, P, valve, lev, lam, aux, rng, ksample, status,
                            record_events, record_states, ev_t, ev_j, ev_case, ev_valve, ev_x,
                            ev_count, sample_dt, sm_x, sm_v, sm_count)


@njit(cache=True)
def init_levels(method, clock, eps, lev, aux, rng, T, valve, Tl, Tu):
    """Draw the noise of each trajectory's initially active facets, in case order. A start
    inside a neighbourhood (u0 > -eps) has survived to u0: the integral of h starts there, so
    the distance clock's offset is uniform on [u0, eps] (one draw either way)."""
    n, N = lev.shape
    for r in range(n):
        for q in range(N):
            direction = -1.0 if valve[r, q] else 1.0
            thr = Tl[q] if valve[r, q] else Tu[q]
            lo = max(direction * (T[r, q] - thr), -eps[q])
            if clock == CLOCK_DISTANCE and method == METHOD_EXACT:
                lev[r, q] = lo + (eps[q] - lo) * uniform01(rng[r])
            else:
                lev[r, q] = exponential(rng[r])
            aux[r, q] = lo if eps[q] > 0.0 else -INF
