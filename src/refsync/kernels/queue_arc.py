"""The arclength clock in the event queue: exact simulation of plants with many display cases
under switching noise integrated against arc length, at a cost per switching that does not
grow with the number of cases N (issue 12).

Under the ``arclength`` clock case i switches at the rate ``w_i = c / gap_i`` in its band
(0 above it), with ``c = |dx/dt|`` the speed of the whole state (T_1, ..., T_N, P) and gap_i
the distance to its forced point (``eps - u_i``): every case's rate depends on every other
case at every instant. The dense kernel integrates it per case and mode. Here every case is
**thinned** (Lewis and Shedler) against a dominating rate with a closed-form inverse, and the
speed is evaluated only at a candidate, in O(1):

* **A speed bound for all later times.** On the plants this kernel runs (see
  :func:`eligible`) every temperature stays in its band [T_l - eps, T_u + eps] and P in a
  range [P_lo, P_hi] that holds whatever the valves do (:func:`pressure_range`: without a
  rack the modes' [beta, beta + sum m] / alpha and P at the run's start; with a rack the
  stages' attractors and the rise an excursion above p_on can make before the stages that
  start each min_step catch it); the rates are affine in T and P, so |T_i'| is at most its
  largest value at the corners and ``C^2 = sum_i max |T_i'|^2 + max |P'|^2`` (P' at the
  corners of the range, the stages and the open valves' sum of m; alpha (P_hi - P_lo)
  without a rack) bounds c^2 whatever happens (widened by 1e-9 relative). ``c <= C``.
* **The rack** (issue 12, tenth session): its stage changes are events of their own
  (``rack_next``, as in :mod:`refsync.kernels.queue`); a candidate is decided only in the
  mode it falls in (a stage change before it is stepped to first), and P and the open
  valves' accumulator follow the stage's mode (linear in time with no stage running).
* **Closed valve:** its temperature does not involve P, so its gap is exact and C / gap
  dominates w; its integral inverts in closed form (the time clock's
  :func:`refsync.kernels.hazard.closed_time_switch` with the target E / C). A candidate is
  kept with probability c / C.
* **Open valve:** the frozen flow at the pressure of the range that cools fastest bounds its
  temperature from below (:func:`refsync.kernels.queue._thin_start`, with the target E / C):
  C / gap_low dominates w, and a candidate is kept with probability (c / C) (gap_low / gap).
* **The speed in O(groups).** Cases that share a, k = a + c and g form a rate group
  (:func:`rate_groups`; their bands, loads, f and pressure steps may differ), with sums and
  an accumulator of their own; the speed is the sum over the groups of the terms below
  (one group on the presets, so O(1) there). A closed valve stored at t_i has
  ``T_i' = D_i exp(-a (t - t_i))`` (D_i = b_i - a T_i(t_i)); an open one
  ``T_i' = h - k E_i Z_i``, with ``h = g (P - P_c - k Y)`` common to its group (Y the
  group's open-valve accumulator around P_c, :mod:`refsync.kernels.queue`), ``E_i = exp(-k (t - t_i))`` and
  ``Z_i = T_i(t_i) - (f_i + g P_c) / k - g Y(t_i)``. So
  ``sum T_i'^2 = e_a^2 V + n h^2 - 2 h k e_k W_1 + k^2 e_k^2 W_2`` with
  ``e_x = exp(-x (t - t_b))`` and the sums V = sum D_i^2 exp(2 a (t_i - t_b)), W_1 =
  sum Z_i exp(k (t_i - t_b)), W_2 = sum of its squares, updated as a valve switches (each
  valve's own terms are kept, so that it takes out exactly what it put in). Every valve is
  stored at t_b again (and the accumulator restarted) when a or k times (t - t_b) passes
  REBASE (O(N), about every 150 s on the physical preset), so that the terms differ by at
  most a factor e^REBASE and the sums lose no accuracy to cancellation.

The valves wait in one heap keyed by their candidates (exact times). The earliest is decided
there, from the state and the speed at that time (the mode holds until then: every other
switching comes later): kept, it is the next switching; rejected, its process restarts from
that state with a new Exp(1) target (exact by memorylessness, as in the small-N kernel
:mod:`refsync.kernels.small_clock`), and no time passes. Every draw is made at a point of
time, in time order, and the candidates are kept between calls in NOISE_THIN*
(:mod:`refsync.kernels.layout`), so a run cut into calls gives the events of one call (to
rounding). The draws differ from the dense kernel's: the two agree in law
(``tests/test_kernel_queue_arc.py``).
"""
import math

import numpy as np
from numba import njit

from .callee import callee
from .ensemble import (BUFFER_FULL, CLOCK_ARCLENGTH, FINISHED, MAX_ZERO_STEPS_PER_CASE,
                       METHOD_EXACT, RUNNING, ZENO, _new_level, record_event,
                       step_within_sample_room)
from .flows import temp_closed
from .hazard import closed_time_switch
from .heap import heap_pop, heap_push
from .layout import (CASE_A, CASE_B, CASE_EPS, CASE_F, CASE_G, CASE_K, CASE_M, CASE_TL,
                     CASE_TU, CLK_P_HI, CLK_P_LO, CLK_T, CLK_TIMER, CNT_J, CNT_KSAMPLE,
                     CNT_STAGES, CNT_STATUS, CTRL_MIN_STEP, CTRL_P_OFF, CTRL_P_ON, NOISE_LEV,
                     RACK_CASE,
                     NOISE_THIN, NOISE_THIN_SF, NOISE_THIN_SIG, OPT_FOLD, OPT_RECORD_EVENTS,
                     OPT_RECORD_STATES, RUN_SAMPLE_DT, RUN_T0, RUN_T_END, STAGE_ALPHA,
                     STAGE_BETA)
from .queue import TH_ACCEPTED, TH_NONE, TH_PENDING, _acc_advance, _open_temp, _thin_start
from .rack import stage_mode
from .rng import exponential, uniform01
from .summaries import fold_event, fold_room, fold_stage_change
from .threads import for_each_trajectory

INF = math.inf
REBASE = 1.0      # store every valve again when max(a, k) (t - t_b) passes this
C_SLACK = 1e-9    # the speed bound is widened by this (relative) against rounding


@njit(cache=True, no_cfunc_wrapper=True)
def pressure_range(stages, p_on, min_step, m_all, P0):
    """(P_lo, P_hi), bar: P stays in this range at all later times from P0, whatever the
    valves do (``m_all``: the sum of every case's m, bar/s); (-inf, inf) where no bound holds.

    Without a rack (one stage row) each mode's P heads for its Pinf in
    [beta, beta + m_all] / alpha. With a rack (rows 0..K, neutral zone p_off < p_on, at least
    ``min_step`` s between changes):

    * below: every stage s >= 1 heads for at least beta(s) / alpha(s); with no stage running
      P moves at beta(0) + (open m) >= beta(0) (alpha(0) = 0) or heads for beta(0) / alpha(0).
      So P >= min(P0, beta(s) / alpha(s)), if beta(0) >= 0 where alpha(0) = 0.
    * above: P exceeds max(P0, p_on) only in an excursion above p_on, in which a stage starts
      within min_step (the wait since the last change) and again each min_step, and none
      stops (that needs P <= p_off). P is at most the flow with every valve open, which moves
      monotonically in each stage's mode; so from max(P0, p_on) at no stage, each stage
      s < K for min_step (P kept where the flow would fall: a stage may come sooner), then
      stage K's Pinf bound it. (Starting at a later stage, or lower, gives less: each step
      is monotone in P and never lowers it.)"""
    K = stages.shape[0] - 1
    if K == 0:
        alpha = stages[0, STAGE_ALPHA]
        beta = stages[0, STAGE_BETA]
        return min(P0, beta / alpha), max(P0, (beta + m_all) / alpha)
    lo = P0
    for st in range(K + 1):
        alpha = stages[st, STAGE_ALPHA]
        beta = stages[st, STAGE_BETA]
        if alpha > 0.0:
            lo = min(lo, beta / alpha)
        elif st >= 1 or beta < 0.0:
            return -INF, INF
    hi = max(P0, p_on)
    for st in range(K):
        alpha = stages[st, STAGE_ALPHA]
        beta = stages[st, STAGE_BETA]
        if alpha > 0.0:
            p_inf = (beta + m_all) / alpha
            end = p_inf + (hi - p_inf) * math.exp(-alpha * min_step)
        else:
            end = hi + (beta + m_all) * min_step
        hi = max(hi, end)
    return lo, max(hi, (stages[K, STAGE_BETA] + m_all) / stages[K, STAGE_ALPHA])


def eligible(cases: np.ndarray, stages: np.ndarray, control: np.ndarray, remedy,
             x: np.ndarray) -> bool:
    """Whether a run can take this kernel: eps > 0 for every case and no remedy; a > 0 and
    k > 0 (cases that share a, k and g share their speed sums: :func:`rate_groups`); a
    pressure range that holds at all later times (:func:`pressure_range`; with a rack too);
    every case's closed flow heading above T_u + eps (b / a) and its open flow below
    T_l - eps at every pressure of that range (so that the temperatures stay in their bands);
    and every start inside its band."""
    if remedy is not None:
        return False
    a, b, k = cases[:, CASE_A], cases[:, CASE_B], cases[:, CASE_K]
    g, f, m, eps = cases[:, CASE_G], cases[:, CASE_F], cases[:, CASE_M], cases[:, CASE_EPS]
    Tl, Tu = cases[:, CASE_TL], cases[:, CASE_TU]
    if not (np.all(eps > 0.0) and np.all(a > 0.0) and np.all(k > 0.0)):
        return False
    N = cases.shape[0]
    T, P = x[:, :N], x[:, N]
    p_lo, p_hi = math.inf, -math.inf
    for P0 in (float(P.min()), float(P.max())):  # (the range is monotone in P0)
        lo, hi = pressure_range(np.ascontiguousarray(stages), float(control[CTRL_P_ON]),
                                float(control[CTRL_MIN_STEP]), float(m.sum()), P0)
        p_lo, p_hi = min(p_lo, lo), max(p_hi, hi)
    if not (math.isfinite(p_lo) and math.isfinite(p_hi)):
        return False
    t_inf_hi = np.maximum(g * p_lo + f, g * p_hi + f) / k
    return bool(np.all(b / a > Tu + eps) and np.all(t_inf_hi < Tl - eps)
                and np.all(T >= Tl - eps) and np.all(T <= Tu + eps))


@callee(cache=True)
def _candidate(valve_q, T, a, b, k, g, f, Pstar, Tl, Tu, eps, E, C):
    """A valve's next candidate from its state T (degrees C) with the target E and the speed
    bound C: (s after the state, the acceptance's factor). An open valve's is the gap bound
    there divided by C (a candidate is kept with probability c factor / gap), a closed
    one's -1 / C (kept with probability -c factor: its gap is exact). C travels with the
    candidate: a later call's bound may be smaller (P started outside the modes' range)."""
    if valve_q:
        s, gap_low = _thin_start(T, k, g, f, Pstar, Tl, eps, E / C)
        return s, gap_low / C
    return closed_time_switch(T, a, b, Tu, eps, E / C), -1.0 / C


@callee(cache=True)
def _temp(valve_q, Tref, d, Yref, Y, a, b, k, g, f, Pc):
    """A valve's temperature (degrees C) d seconds after its stored state (Tref, and Yref,
    the open valves' accumulator then), with the accumulator Y (around Pc) at that time."""
    if valve_q:
        return _open_temp(Tref, d, Yref, Y, k, g, f, Pc)
    return temp_closed(Tref, a, b, d)


@callee(cache=True)
def _speed_sums(Vr, Tref, b, f, group, gt, Pc, t1, t2, V, W1, W2, nop):
    """The speed sums V, W_1, W_2 of each rate group (rows of ``gt``: a, k, g) from every
    valve stored at the sums' base time (so each term's exponential is 1), the open valves
    per group ``nop``, and each valve's own terms in t1, t2 (see the module docstring): a
    closed valve's squared rate D^2, an open one's Z and Z^2."""
    V[:] = 0.0
    W1[:] = 0.0
    W2[:] = 0.0
    nop[:] = 0
    for q in range(Vr.shape[0]):
        p = group[q]
        if Vr[q]:
            t1[q] = Tref[q] - (f[q] + gt[p, 2] * Pc) / gt[p, 1]
            t2[q] = t1[q] * t1[q]
            W1[p] += t1[q]
            W2[p] += t2[q]
            nop[p] += 1
        else:
            d = b[q] - gt[p, 0] * Tref[q]
            t1[q] = 0.0
            t2[q] = d * d
            V[p] += t2[q]


def rate_groups(cases: np.ndarray):
    """Each case's rate group (int64 [N]) and the groups' (a, k, g) (float64 [G, 3]): the
    cases that share a, k = a + c and g share their speed sums and their open valves'
    accumulator."""
    rates = np.ascontiguousarray(cases[:, [CASE_A, CASE_K, CASE_G]])
    table, group = np.unique(rates, axis=0, return_inverse=True)
    return group.reshape(-1).astype(np.int64), np.ascontiguousarray(table, dtype=np.float64)


@njit(cache=True, nogil=True, no_cfunc_wrapper=True)
def run_one_queue_arc(r, t_stop, times, options, cs, stages, control, group, kg, x, valve,
                      clock_state, counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v,
                      sm_count, qstats, fold):
    """Advance trajectory r to t_stop under the arclength clock (arguments as
    :func:`refsync.kernels.queue.run_one_queue`, but ``group`` and ``kg`` from
    :func:`rate_groups`: each case's group and the groups' (a, k, g); ``control``: the
    rack's p_on, p_off and min_step).
    ``qstats[r]``: candidates decided, rebases, switchings, and the sum of open valves over
    switchings."""
    t0 = times[RUN_T0]
    t_end = times[RUN_T_END]
    sample_dt = times[RUN_SAMPLE_DT]
    record_events = options[OPT_RECORD_EVENTS] != 0
    record_states = options[OPT_RECORD_STATES] != 0
    fold_events = options[OPT_FOLD] != 0
    b = np.ascontiguousarray(cs[:, CASE_B])
    f = np.ascontiguousarray(cs[:, CASE_F])
    m = np.ascontiguousarray(cs[:, CASE_M])
    Tl = np.ascontiguousarray(cs[:, CASE_TL])
    Tu = np.ascontiguousarray(cs[:, CASE_TU])
    eps = np.ascontiguousarray(cs[:, CASE_EPS])
    a = np.ascontiguousarray(cs[:, CASE_A])
    k = np.ascontiguousarray(cs[:, CASE_K])
    g = np.ascontiguousarray(cs[:, CASE_G])
    gt = kg                    # the rate groups' (a, k, g), rows of rate_groups
    NG = gt.shape[0]
    K = stages.shape[0] - 1
    has_rack = K >= 1
    p_on = control[CTRL_P_ON]
    p_off = control[CTRL_P_OFF]
    min_step = control[CTRL_MIN_STEP]
    stage = counts[r, CNT_STAGES]
    timer = clock_state[r, CLK_TIMER]
    alpha = stages[stage, STAGE_ALPHA]
    beta = stages[stage, STAGE_BETA]
    N = valve.shape[1]
    xr = x[r]
    Tr = xr[:N]
    Vr = valve[r]
    lev = noise[r, NOISE_LEV]
    rs = rng[r]
    ev_cap = ev_real.shape[1]
    t_now = clock_state[r, CLK_T]
    tc = 0.0                   # compensation: the clock is t_now + tc
    Pn = xr[N]

    tref = np.empty(N)         # time of the stored state, s (and cref: its compensation)
    cref = np.zeros(N)
    Tref = np.empty(N)         # stored temperature, degrees C
    Yref = np.zeros(N)         # open: the accumulator at tref
    th_st = np.zeros(N, dtype=np.int64)
    th_at = np.full(N, INF)    # candidate (absolute s)
    th_gl = np.zeros(N)        # the acceptance's factor (_candidate)
    hk = np.empty(N)           # the heap of candidates
    hi = np.empty(N, dtype=np.int64)
    t1 = np.zeros(N)           # each valve's terms in the speed sums
    t2 = np.zeros(N)
    xs = np.empty(N)

    msum = 0.0
    msum_all = 0.0
    n_open = 0
    for q in range(N):
        msum_all += m[q]
        if Vr[q]:
            msum += m[q]
            n_open += 1
    # The range of the run's first call (P moves into the modes' range and stays): the
    # bounds, hence the draws, do not depend on how a run is cut into calls.
    if not clock_state[r, CLK_P_HI] > clock_state[r, CLK_P_LO]:
        clock_state[r, CLK_P_LO], clock_state[r, CLK_P_HI] = pressure_range(
            stages, p_on, min_step, msum_all, Pn)
    P_lo = clock_state[r, CLK_P_LO]
    P_hi = clock_state[r, CLK_P_HI]
    span = 1e-12 * (abs(P_lo) + abs(P_hi) + 1.0)
    pstar = np.empty(N)        # bar, the end of the range where each open valve cools fastest
    for q in range(N):
        pstar[q] = P_hi + span if g[q] < 0.0 else P_lo - span
    if has_rack:
        # |P'| = |-alpha(s) P + beta(s) + sum of open m|: affine, at most at a corner
        C2 = 0.0
        for st in range(K + 1):
            for P in (P_lo, P_hi):
                for ms in (0.0, msum_all):
                    C2 = max(C2, (-stages[st, STAGE_ALPHA] * P + stages[st, STAGE_BETA]
                                  + ms) ** 2)
    else:
        C2 = (alpha * (P_hi - P_lo)) ** 2
    for q in range(N):
        lo = Tl[q] - eps[q]
        up = Tu[q] + eps[q]
        mq = max(abs(b[q] - a[q] * lo), abs(b[q] - a[q] * up))
        for P in (P_lo, P_hi):
            mq = max(mq, abs(g[q] * P + f[q] - k[q] * lo), abs(g[q] * P + f[q] - k[q] * up))
        C2 += mq * mq
    C = math.sqrt(C2) * (1.0 + C_SLACK) + 1e-300

    # Every valve stored now; the candidates restored (from the previous call) or started.
    Y = np.zeros(NG)           # each group's open-valve accumulator (around Pc)
    Ys = np.zeros(NG)          # ... at a candidate or a sample
    V = np.zeros(NG)           # each group's speed sums and open valves
    W1 = np.zeros(NG)
    W2 = np.zeros(NG)
    nop = np.zeros(NG, dtype=np.int64)
    Pc = Pn
    tb = t_now
    nh = np.int64(0)
    for q in range(N):
        tref[q] = t_now
        Tref[q] = Tr[q]
        st = int(noise[r, NOISE_THIN, q])
        if st == TH_PENDING or st == TH_ACCEPTED:
            th_st[q] = st
            th_at[q] = noise[r, NOISE_THIN_SF, q]
            th_gl[q] = noise[r, NOISE_THIN_SIG, q]
        else:
            s_new, th_gl[q] = _candidate(Vr[q], Tr[q], a[q], b[q], k[q], g[q], f[q], pstar[q],
                                         Tl[q], Tu[q], eps[q], lev[q], C)
            th_at[q] = t_now + s_new
            th_st[q] = TH_PENDING
        nh = heap_push(hk, hi, nh, th_at[q], q)
    _speed_sums(Vr, Tref, b, f, group, gt, Pc, t1, t2, V, W1, W2, nop)
    rmax = 0.0
    for q in range(N):
        rmax = max(rmax, a[q], k[q])

    zero_steps = 0
    while t_now < t_stop:
        if (record_events and ev_count[r] + 1 > ev_cap) or (fold_events and fold_room(r, fold) < 1):
            counts[r, CNT_STATUS] = BUFFER_FULL
            break
        if rmax * ((t_now - tb) + tc) > REBASE:
            # Store every valve now (the accumulator restarted around P now) and rebuild the
            # sums from the stored states: their terms all start at 1 again.
            for q in range(N):
                d = (t_now - tref[q]) + (tc - cref[q])
                Tref[q] = _temp(Vr[q], Tref[q], d, Yref[q], Y[group[q]], a[q], b[q], k[q], g[q],
                                f[q], Pc)
                tref[q] = t_now
                cref[q] = tc
                Yref[q] = 0.0
            Y[:] = 0.0
            Pc = Pn
            tb = t_now + tc
            _speed_sums(Vr, Tref, b, f, group, gt, Pc, t1, t2, V, W1, W2, nop)
            qstats[r, 1] += 1
        # The mode: P(s) = Pinf + dP exp(-alpha s), or Pn + Pinf s where alpha = 0 (no stage
        # running; kernels/rack.py), up to the rack's next stage change s_rack.
        s_rack = INF
        rack_dir = 0
        lin = False
        if has_rack:
            alpha, Pinf, dP, s_rack, rack_dir, lin = stage_mode(stages, stage, K, timer, Pn,
                                                                msum, p_on, p_off, min_step)
        else:
            Pinf = (beta + msum) / alpha
            dP = Pn - Pinf
        q = hi[0]
        s_q = (th_at[q] - t_now) - tc
        step = s_q
        switching = True
        rack_fires = False
        if s_rack <= step:
            # A stage change first: a step to it alone (the candidate waits in its heap; the
            # mode it is decided in holds from then on).
            step = s_rack
            switching = False
            rack_fires = True
        if t_now + step > t_stop:
            step = t_stop - t_now
            switching = False
            rack_fires = False
        if sample_dt > 0.0:
            step, cut = step_within_sample_room(r, t_now, step, t0, sample_dt, counts, sm_x,
                                                sm_count)
            if cut:
                switching = False
                rack_fires = False
        if switching and th_st[q] == TH_PENDING:
            # Decide the candidate from the state and the speed at it (no time passes).
            if lin:
                Ps = Pn + Pinf * s_q
                dPs = Pinf
            else:
                e_p = math.exp(-alpha * s_q)
                Ps = Pinf + dP * e_p
                dPs = alpha * dP * e_p
            el = (t_now - tb) + (tc + s_q)
            S = 0.0
            for p in range(NG):
                ag, kk, gg = gt[p, 0], gt[p, 1], gt[p, 2]
                Ys[p] = _acc_advance(Y[p], kk, Pc, Pinf, dP, alpha, s_q, lin)
                h = gg * (Ps - Pc - kk * Ys[p])
                ek = math.exp(-kk * el)
                ea = math.exp(-ag * el)
                S += (ea * ea * V[p] + nop[p] * h * h - 2.0 * h * kk * ek * W1[p]
                      + kk * kk * ek * ek * W2[p])
            S += dPs * dPs
            c = math.sqrt(S) if S > 0.0 else 0.0
            d = (t_now - tref[q]) + (tc - cref[q]) + s_q
            qstats[r, 0] += 1
            if Vr[q]:
                Tq = _open_temp(Tref[q], d, Yref[q], Ys[group[q]], k[q], g[q], f[q], Pc)
                gap = Tq - (Tl[q] - eps[q])
                if gap <= 0.0 or th_gl[q] <= 0.0:
                    keep = True  # at the forced point (rounding)
                elif gap > 2.0 * eps[q]:
                    keep = False  # above the band: no rate
                else:
                    keep = uniform01(rs) * gap < c * th_gl[q]
            else:
                Tq = temp_closed(Tref[q], a[q], b[q], d)
                # at its forced point (rounding) it switches; else with probability c / C
                keep = Tq >= Tu[q] + eps[q] or uniform01(rs) < -c * th_gl[q]
            if not keep:
                s_new, th_gl[q] = _candidate(Vr[q], Tq, a[q], b[q], k[q], g[q], f[q], pstar[q],
                                             Tl[q], Tu[q], eps[q], exponential(rs), C)
                th_at[q] = th_at[q] + s_new
                q, nh = heap_pop(hk, hi, nh)
                nh = heap_push(hk, hi, nh, th_at[q], q)
                continue
            th_st[q] = TH_ACCEPTED

        if sample_dt > 0.0:
            inclusive = (not switching) and t_now + step >= t_end
            while True:
                tau = t0 + counts[r, CNT_KSAMPLE] * sample_dt
                if tau > t_now + step or (tau == t_now + step and not inclusive):
                    break
                if sm_count[r] >= sm_x.shape[1]:
                    counts[r, CNT_STATUS] = BUFFER_FULL
                    break
                s = tau - t_now
                for p in range(NG):
                    Ys[p] = _acc_advance(Y[p], gt[p, 1], Pc, Pinf, dP, alpha, s, lin)
                k_s = sm_count[r]
                for p in range(N):
                    d = (t_now - tref[p]) + (tc - cref[p]) + s
                    sm_x[r, k_s, p] = _temp(Vr[p], Tref[p], d, Yref[p], Ys[group[p]], a[p], b[p],
                                            k[p], g[p], f[p], Pc)
                    sm_v[r, k_s, p] = Vr[p]
                sm_x[r, k_s, N] = Pn + Pinf * s if lin else Pinf + dP * math.exp(-alpha * s)
                sm_count[r] = k_s + 1
                counts[r, CNT_KSAMPLE] += 1

        # Advance the accumulator, P and the clock over the step.
        if step > 0.0:
            for p in range(NG):
                Y[p] = _acc_advance(Y[p], gt[p, 1], Pc, Pinf, dP, alpha, step, lin)
            Pn = Pn + Pinf * step if lin else Pinf + dP * math.exp(-alpha * step)
        if has_rack:
            timer += step
        if not switching:
            t_new = t_stop if step == t_stop - t_now else t_now + step
            tc += step - (t_new - t_now)
            t_now = t_new
            if rack_fires:
                # A stage change: x is continuous, the mode (alpha, beta) changes.
                stage += rack_dir
                timer = 0.0
                counts[r, CNT_J] += 1
                if record_events:
                    if record_states:
                        for p in range(N):
                            dp = (t_now - tref[p]) + (tc - cref[p])
                            xs[p] = _temp(Vr[p], Tref[p], dp, Yref[p], Y[group[p]], a[p], b[p],
                                          k[p], g[p], f[p], Pc)
                    record_event(r, t_now, counts[r, CNT_J], np.int64(RACK_CASE),
                                 np.int8(1 if rack_dir > 0 else 0), stage, xs, Pn,
                                 record_states, ev_real, ev_int, ev_count)
                elif fold_events:
                    fold_stage_change(r, t_now, Pn if record_states else t_now, fold)
            if counts[r, CNT_STATUS] == BUFFER_FULL:
                break
            continue
        if step == 0.0:
            zero_steps += 1
            if zero_steps > MAX_ZERO_STEPS_PER_CASE * N + 4:
                counts[r, CNT_STATUS] = ZENO
                break
        else:
            zero_steps = 0
        t_new = t_now + step
        bb = t_new - t_now
        tc += (t_now - (t_new - bb)) + (step - bb)  # TwoSum: the rounding error of t_new
        t_now = t_new

        # The switching of q at t_now.
        q, nh = heap_pop(hk, hi, nh)
        d = (t_now - tref[q]) + (tc - cref[q])
        gq = group[q]
        Tq = _temp(Vr[q], Tref[q], d, Yref[q], Y[gq], a[q], b[q], k[q], g[q], f[q], Pc)
        v = 1 - Vr[q]
        Vr[q] = v
        msum += m[q] if v else -m[q]
        if msum < 0.0:
            msum = 0.0
        counts[r, CNT_J] += 1
        U = _new_level(CLOCK_ARCLENGTH, METHOD_EXACT, eps[q], rs)
        lev[q] = U
        tref[q] = t_now
        cref[q] = tc
        Tref[q] = Tq
        Yref[q] = Y[gq]
        w = (t_now - tb) + tc
        if v:
            V[gq] -= t2[q]
            n_open += 1
            nop[gq] += 1
            t1[q] = (Tq - (f[q] + g[q] * Pc) / k[q] - g[q] * Y[gq]) * math.exp(k[q] * w)
            t2[q] = t1[q] * t1[q]
            W1[gq] += t1[q]
            W2[gq] += t2[q]
        else:
            W1[gq] -= t1[q]
            W2[gq] -= t2[q]
            n_open -= 1
            nop[gq] -= 1
            t1[q] = 0.0
            dq = (b[q] - a[q] * Tq) * math.exp(a[q] * w)
            t2[q] = dq * dq
            V[gq] += t2[q]
        if nop[gq] == 0:
            W1[gq] = 0.0
            W2[gq] = 0.0
        s_new, th_gl[q] = _candidate(v, Tq, a[q], b[q], k[q], g[q], f[q], pstar[q], Tl[q], Tu[q],
                                     eps[q], U, C)
        th_at[q] = t_now + (tc + s_new)
        th_st[q] = TH_PENDING
        nh = heap_push(hk, hi, nh, th_at[q], q)
        qstats[r, 2] += 1
        qstats[r, 3] += n_open
        if record_events:
            if record_states:
                for p in range(N):
                    if p == q:
                        xs[p] = Tq
                        continue
                    dp = (t_now - tref[p]) + (tc - cref[p])
                    xs[p] = _temp(Vr[p], Tref[p], dp, Yref[p], Y[group[p]], a[p], b[p], k[p],
                                  g[p], f[p], Pc)
            record_event(r, t_now, counts[r, CNT_J], np.int64(q), Vr[q], stage, xs, Pn,
                         record_states, ev_real, ev_int, ev_count)
        elif fold_events:
            fold_event(r, t_now, np.int64(q), Vr[q], Pn if record_states else t_now, fold)

    # Write the lazily held states and the candidates back.
    for q in range(N):
        d = (t_now - tref[q]) + (tc - cref[q])
        Tr[q] = _temp(Vr[q], Tref[q], d, Yref[q], Y[group[q]], a[q], b[q], k[q], g[q], f[q],
                      Pc)
        noise[r, NOISE_THIN, q] = float(th_st[q])
        noise[r, NOISE_THIN_SF, q] = th_at[q]
        noise[r, NOISE_THIN_SIG, q] = th_gl[q]
    xr[N] = Pn
    clock_state[r, CLK_T] = t_now
    clock_state[r, CLK_TIMER] = timer
    counts[r, CNT_STAGES] = stage
    if t_now >= t_end:
        counts[r, CNT_STATUS] = FINISHED


def run_ensemble_queue_arc(t_stop, times, options, cs, stages, control, group, kg, x, valve,
                           clock_state, counts, noise, rng, ev_real, ev_int, ev_count, sm_x,
                           sm_v, sm_count, qstats, fold, threads=None):
    """Advance every running trajectory to t_stop (s) with :func:`run_one_queue_arc`, on
    ``threads`` threads (:mod:`refsync.kernels.threads`)."""
    status = counts[:, CNT_STATUS]
    rows = np.nonzero((status != FINISHED) & (status != ZENO))[0]
    status[rows] = RUNNING
    t_stop = float(t_stop)
    group, kg = rate_groups(cs)  # (the arguments group and kg: the queue's k groups)
    args = (t_stop, times, options, cs, stages, control, group, kg, x, valve, clock_state,
            counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count, qstats, fold)
    for_each_trajectory(lambda r: run_one_queue_arc(r, *args), rows, threads)
