"""The event-queue kernel: exact simulation of plants with many display cases at a cost per
switching event that does not grow with the number of cases N.

It runs the same hybrid system, noise and event rules as
:func:`refsync.kernels.ensemble.run_one_exact` for the exact method with the distance clock
or the time clock (any eps, including 0 and per-case values). With the distance clock it
gives the same events up to rounding; only the bookkeeping differs (``docs/performance.md``).
The time clock (issue 12) is described below; its events agree with the dense kernel's in
law (``tests/test_kernel_large_n.py``).

* **Lazy states.** A case's temperature is stored at its own last update time t_ref and
  evaluated in closed form only when needed: at its own switching, when it is a candidate,
  when the state is recorded. Closed-valve flows do not involve P. An open valve's does,
  through ``int exp(-k (t - r)) P(r) dr``; one accumulator per distinct k = a + c,
  ``Y_G(t) = int exp(-k_G (t - r)) (P(r) - P_c,G) dr`` advanced at each event, gives it in
  O(1): ``T(t) = E T_ref + (f + g P_c) phi(k, t - t_ref) + g (Y_G(t) - E Y_G(t_ref))`` with
  ``E = exp(-k (t - t_ref))``. Cases that differ in band, load, pressure step or eps share
  k, so the presets and their grown plants need one accumulator; a plant with n distinct k
  pays O(number of them with an open valve) per event. An accumulator restarts at 0 around
  the current pressure whenever all its open valves are stored at the current time (and at
  band resets), which keeps it small and its differences exact to rounding.
* **Closed valves** (switching time independent of P): the switching time is computed once,
  when the valve closes, and waits in a binary heap (:mod:`refsync.kernels.heap`).
* **Open valves** (switching time depends on P): a pressure band [P_a, P_b] is kept around
  the current pressure and the current mode's Pinf. While P stays in it, an open valve's
  temperature is bounded below by the flow with P frozen at the band edge that cools fastest
  (comparison principle); that flow's crossing time (closed form) is a lower bound on the
  valve's switching time. Open valves wait in a second heap keyed by these bounds. At each
  event only the open valves whose bound can come before the earliest known switching are
  refined: their exact crossing in the current mode is found
  (:func:`refsync.kernels.flows.open_cross_guess`, started from the crossing found in the
  previous mode) and their bound is tightened from their current state. When P would leave
  the band before the next event, the band is recentred and every open valve re-bounded
  (O(open valves), rare; the band widens or narrows with the reset rate).
* **Time.** Switching times are compared as exact relative times (``(t_ref - t) + s``), and
  the clock is kept as a compensated sum (``t + tc``) so that a state's age is the sum of the
  steps since it was stored, as in the dense kernel, not a difference of rounded absolute
  times.

**Time clock.** A closed valve's switching time is the closed form of
:func:`refsync.kernels.hazard.closed_time_switch`, computed when it closes (its temperature
does not involve P). An open valve (eps > 0, k > 0, no rack, no remedy) is **thinned**
(Lewis and Shedler; :func:`_thin_start`): with P frozen at the pressure of the plant's whole
range [beta, beta + sum m] / alpha (and P at the run's start) that cools fastest, the frozen flow bounds its
temperature from below for all later times, whatever the other valves do, so 1 / gap_low
(gap to the forced point T_l - eps) dominates its rate 1 / gap in the band and 0 above it,
with a closed-form inverse of its integral. The valve waits in the open heap keyed by its
candidate, an exact time: when the candidate comes before the earliest known switching (every
switching not yet known comes later: the heap's order), the valve's state there (O(1), from
its group's accumulator) decides it: kept with probability gap_low / gap (one uniform draw),
it is the step's switching; rejected, its process restarts there from the true state with a
new Exp(1) target (exact by memorylessness). So an open valve costs nothing at events that
are not its candidates: 1.9 candidates per switching on the physical preset with 1000 cases
over 1e5 s (3.0 over 1e4 s; ``docs/performance.md``), where every open valve inside its band
was refined at every event before (23.5 refinements per event over 1e5 s). Every draw is made at a point of time (a candidate's uniform and the next target; the
first target is the opening's draw), in time order, and a pending candidate is kept between
calls in NOISE_THIN* (:mod:`refsync.kernels.layout`), so a run cut into calls gives the
events of one call (to rounding). Valves that are not thinned (a rack, a remedy) keep the
window of :func:`refsync.kernels.hazard.clock_candidate`: their lower bound aims at the entry
into the neighbourhood, and a refined one represents its integrated hazard on the mode's
window and accumulates it over the step.

Simultaneous switchings (times within the dense kernel's tie tolerance switch at one instant,
in case order), the draw order (one draw per case at the start, then one per switching in
case order within a tie), sample recording, buffer limits and Zeno detection follow the
dense kernel. The dither remedy shifts a case's levels by its band offset (drawn at each
cut-out, before the noise draw, as in the dense kernel). Lockout: a closed valve locked out at
its cut-in goes back into the closed heap keyed by the earlier of its free time and its
overshoot time (both independent of P: closed forms); a free time that has moved on (another
valve opened meanwhile) is met by deferring again when it comes.
"""
import math
import types

import numpy as np
from numba import njit

from .callee import callee
from .ensemble import (BUFFER_FULL, CLOCK_ARCLENGTH, CLOCK_DISTANCE, CLOCK_TIME, FINISHED, MAX_ZERO_STEPS_PER_CASE,
                       METHOD_EXACT, RUNNING, TIE_ATOL, TIE_RTOL, ZENO, _new_level,
                       lock_free_time, lock_is_free, lock_record_opening, record_event,
                       samples_before, step_within_sample_room)
from .layout import (CASE_A, CASE_B, CASE_EPS, CASE_F, CASE_G, CASE_K, CASE_M, CASE_TL,
                     CASE_TU, CLK_P_HI, CLK_P_LO, CLK_T, CLK_TIMER, CNT_J, CNT_KSAMPLE,
                     CNT_STAGES, CNT_STATUS,
                     CTRL_MIN_STEP, CTRL_P_OFF, CTRL_P_ON, CTRL_REM_LEVEL, CTRL_REM_OVER,
                     CTRL_REMEDY, NOISE_BAND, NOISE_LAM, NOISE_LEV, NOISE_THIN,
                     NOISE_THIN_SF, NOISE_THIN_SIG, NOISE_WAIT, OPT_CLOCK,
                     RACK_CASE, REM_DITHER, REM_LOCKOUT, OPT_RECORD_EVENTS,
                     OPT_FOLD, OPT_RECORD_STATES, RUN_SAMPLE_DT, RUN_T0, RUN_T_END, STAGE_ALPHA,
                     STAGE_BETA)
from .flows import (closed_cross_up, frozen_cross, open_cross, open_cross_guess, open_state,
                    temp_closed)
from .rack import open_cross_lin, stage_mode, temp_open_lin
from .hazard import HZ_COLS, clock_candidate, closed_time_lam, closed_time_switch, hazard_cum
from .heap import heap_pop, heap_push, heapify
from .rng import exponential, uniform01
from .summaries import fold_event, fold_room, fold_stage_change
from .threads import for_each_trajectory
from .layout import QSTATS, k_groups  # noqa: F401 (the counters and groups, re-exported)

INF = math.inf
# Lower bounds are lowered by this much (absolute s, and relative to s and |t|) so that
# rounding in the bound never hides a switching.
LB_ABS = 1e-9
LB_REL = 1e-12
# Heap keys are rounded absolute times; candidates are taken this far (relative to |t|)
# past the earliest key before comparing exact relative times.
KEY_SLACK = 4e-15
# Band half-width in units of the largest per-valve pressure step m_i / alpha (bar), and the
# adaptation: widen when resets come more often than every MIN_EVENTS_PER_RESET events,
# narrow when rarer than every MAX_EVENTS_PER_RESET.
BAND_STEPS = 16.0
MIN_EVENTS_PER_RESET = 64
MAX_EVENTS_PER_RESET = 4096
# Counters in qstats[r, :]: open-valve refinements, band resets, switchings, and the sum over
# switchings of the number of open valves (for the mean share of open valves at events).


@callee(cache=True)
def _open_temp(Tref, d, Yref, Yg, k, g, f, Pc):
    """Temperature (degrees C) of an open valve d seconds after it was stored as
    (Tref, Yref), with its group's accumulator Yg (around P_c = Pc) at that time."""
    x = k * d
    if abs(x) < 1e-9:
        em1 = -x * (1.0 - 0.5 * x)
        ph = d * (1.0 - 0.5 * x)
    else:
        em1 = math.expm1(-x)
        ph = -em1 / k
    E = 1.0 + em1
    return E * Tref + (f + g * Pc) * ph + g * (Yg - E * Yref)


@callee(cache=True)
def _open_lb(T, tq, k, g, f, L, Pa, Pb):
    """Lower bound (absolute s) on the time at which an open valve at temperature T at time
    tq cools to L, valid while P stays in [Pa, Pb]; inf if it cannot get there in the band."""
    Pstar = Pb if g < 0.0 else Pa  # the band edge that cools fastest
    s = frozen_cross(T, k, g * Pstar + f, L, -1.0)
    if s == INF:
        return INF
    return tq + s - (LB_ABS + LB_REL * (s + abs(tq)))


@callee(cache=True)
def _acc_advance(Y, k, Pc, A, B, alpha, s, lin):
    """The accumulator Y_G (dY/dt = -k Y + P - P_c) s seconds on in the mode (A, B, alpha);
    ``lin``: alpha = 0 (kernels/rack.py)."""
    if lin:
        return temp_open_lin(Y, k, 1.0, -Pc, B, A, s)
    return open_state(Y, k, 1.0, -Pc, A, B, alpha, s)[0]


# Thinning of an open valve under the time clock (see _thin_start): its state per case.
TH_NONE, TH_PENDING, TH_ACCEPTED = 0, 1, 2
# The bound's gap is lowered by this (degrees C, relative to the temperatures' scale) against
# rounding, so that it stays below the true gap.
THIN_MARGIN = 1e-10


@callee(cache=True)
def _thin_start(T, k, g, f, Pstar, Tl, eps, E):
    """The next candidate of an open valve's switching under the time clock, by thinning
    against a dominating intensity with a closed-form inverse (issue 12): (s, gap_bound),
    s seconds after the state T (degrees C; inf: none, the valve can never enter its band),
    and the lower bound on the gap at the candidate, which keeps it with probability
    gap_bound / gap (see the module docstring, "Time clock").

    With P frozen at Pstar, the pressure of the plant's whole range that cools fastest, the
    frozen flow T_low(s) = Tinf + (T - Tinf) exp(-k s) bounds the valve's temperature from
    below for every later time (comparison principle; P never leaves that range), so the gap
    to the forced point, gap = T - (T_l - eps), is at least gap_low(s) = A exp(-k s) + B
    (A = T - Tinf, B = Tinf - (T_l - eps)). The rate w = 1 / gap in the band (gap <= 2 eps)
    and 0 above it is then at most w_bar = 1 / gap_low where gap_low <= 2 eps and 0 before
    (the bound's entry s_e), whose integral from s_e, log1p(B expm1(k sigma) / g0) / (k B), is
    inverted in closed form at the target E; where the bound settles above the forced point
    (B > 0) or rises (A <= 0), the constant rate 1 / min gap_low dominates instead."""
    Tinf = (g * Pstar + f) / k
    Tf = Tl - eps
    two = 2.0 * eps
    A = T - Tinf
    B = (Tinf - Tf) - THIN_MARGIN * (1.0 + abs(Tinf) + abs(Tf))
    if A > 0.0 and B < two:
        if A + B <= two:
            se = 0.0
            g0 = A + B
        else:
            # The bound's entry, moved earlier against rounding: the bound from there (g0 =
            # 2 eps) is the frozen flow shifted earlier, so still below it.
            se = math.log(A / (two - B)) / k
            se = max(0.0, se - (LB_ABS + LB_REL * se))
            g0 = two
        if g0 <= 0.0:
            return 0.0, 0.0  # at the forced point already (rounding): switch now
        if B <= 0.0:
            kBE = k * B * E
            if abs(kBE) < 1e-8:
                ratio = k * E * (1.0 + 0.5 * kBE)  # expm1(kBE) / B
            else:
                ratio = math.expm1(kBE) / B
            sig = math.log1p(g0 * ratio) / k
            return se + sig, g0 * math.exp(kBE - k * sig)
        return se + B * E, B
    if A <= 0.0 and A + B <= two:
        gmin = A + B
        if gmin <= 0.0:
            return 0.0, 0.0
        return gmin * E, gmin
    return INF, 0.0


@callee(cache=True)
def _level(q, valve_q, Tl, Tu, eps, U):
    """Temperature level (degrees C) at which case q switches on its active facet."""
    if valve_q:
        return Tl[q] - U if eps[q] > 0.0 else Tl[q]
    return Tu[q] + U if eps[q] > 0.0 else Tu[q]


@callee(cache=True)
def _age(q, t_now, tc, s, tref, cref):
    """Seconds from case q's stored state to t_now + s: the clock is t_now + tc, with tc the
    rounding error of the running sum of steps (compensated summation), so that ages are the
    sums of the steps as in the dense kernel, not differences of rounded absolute times."""
    return ((t_now - tref[q]) + (tc - cref[q])) + s


@callee(cache=True)
def _case_temp(q, t_now, tc, s, Vr, tref, cref, Tref, Yref, Ynow, group, Pc, a, b, k, g, f):
    """Temperature of case q at time t_now + s, with Ynow the accumulators then."""
    d = _age(q, t_now, tc, s, tref, cref)
    if Vr[q]:
        gq = group[q]
        return _open_temp(Tref[q], d, Yref[q], Ynow[gq], k[q], g[q], f[q], Pc[gq])
    return temp_closed(Tref[q], a[q], b[q], d)


@callee(cache=True)
def _lock_defer(q, T, t_now, tc, free, over, a, b, Tu, wait):
    """Lockout: case q (closed, at temperature T now) waits; its relative opening time: the
    free time or the closed-flow crossing of T_u + over, whichever comes first (NOISE_WAIT 2
    when the overshoot comes first: that opening is forced, 1 otherwise)."""
    s_over = closed_cross_up(T, a[q], b[q], Tu[q] + over)
    s_free = (free - t_now) - tc
    wait[q] = 2.0 if s_over <= s_free else 1.0
    return min(s_over, s_free)


@njit(cache=True, nogil=True, no_cfunc_wrapper=True)
def run_one_queue(r, t_stop, times, options, cs, stages, control, group, kg, x, valve,
                  clock_state, counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v,
                  sm_count, qstats, fold):
    """Advance trajectory r to t_stop (arrays: :mod:`refsync.kernels.layout`; ``group[q]``
    indexes the distinct open-valve rates ``kg``). ``qstats[r]`` accumulates counters (see
    ``QSTATS``). ``fold``: the streaming summaries' accumulators
    (:mod:`refsync.kernels.summaries`), into which each event is folded instead of recorded
    when ``options[OPT_FOLD]`` is set (P at the event, or its time without states)."""
    t0 = times[RUN_T0]
    t_end = times[RUN_T_END]
    sample_dt = times[RUN_SAMPLE_DT]
    record_events = options[OPT_RECORD_EVENTS] != 0
    record_states = options[OPT_RECORD_STATES] != 0
    fold_events = options[OPT_FOLD] != 0
    # Contiguous per-case columns for the inner loops (O(N) once per call).
    a = np.ascontiguousarray(cs[:, CASE_A])
    b = np.ascontiguousarray(cs[:, CASE_B])
    k = np.ascontiguousarray(cs[:, CASE_K])
    g = np.ascontiguousarray(cs[:, CASE_G])
    f = np.ascontiguousarray(cs[:, CASE_F])
    m = np.ascontiguousarray(cs[:, CASE_M])
    Tl = np.ascontiguousarray(cs[:, CASE_TL])
    Tu = np.ascontiguousarray(cs[:, CASE_TU])
    eps = np.ascontiguousarray(cs[:, CASE_EPS])
    K = stages.shape[0] - 1
    has_rack = K >= 1
    p_on = control[CTRL_P_ON]
    p_off = control[CTRL_P_OFF]
    min_step = control[CTRL_MIN_STEP]
    stage = counts[r, CNT_STAGES]
    timer = clock_state[r, CLK_TIMER]
    alpha = stages[stage, STAGE_ALPHA]
    beta = stages[stage, STAGE_BETA]
    alpha_max = stages[K, STAGE_ALPHA]
    lev = noise[r, NOISE_LEV]
    band = noise[r, NOISE_BAND]  # dither's band offsets (0 without the remedy)
    dither = control[CTRL_REMEDY] == REM_DITHER
    lockout = control[CTRL_REMEDY] == REM_LOCKOUT
    rem_level = control[CTRL_REM_LEVEL]
    wait = noise[r, NOISE_WAIT]  # lockout: 0 not waiting, 1 until free, 2 until the overshoot
    lam = noise[r, NOISE_LAM]
    # The time clock (issue 12): closed valves switch at a closed-form time computed when
    # they close; open valves are bounded by their entry into the neighbourhood and, once
    # refined, represent their hazard on the mode's window (kernels/hazard.py).
    timec = options[OPT_CLOCK] == CLOCK_TIME
    # Open valves of the time clock are thinned (_thin_start) where the bound holds: no rack
    # (P stays in the range of its modes) and no remedy; others keep the hazard's window.
    thin = timec and not has_rack and not dither and not lockout
    N = valve.shape[1]
    G = kg.shape[0]
    xr = x[r]
    Tr = xr[:N]
    Vr = valve[r]
    ev_cap = ev_real.shape[1]
    t_now = clock_state[r, CLK_T]
    tc = 0.0                   # compensation: the clock is t_now + tc
    Pn = xr[N]

    Lv = np.empty(N)           # level of the active facet, degrees C
    tref = np.empty(N)         # time of the stored state, s (and cref: its compensation)
    cref = np.zeros(N)
    Tref = np.empty(N)         # stored temperature, degrees C
    Yref = np.zeros(N)         # open: group accumulator at tref
    scr = np.empty(N)          # closed: crossing time relative to tref
    lbv = np.empty(N)          # open: lower bound on the switching time (absolute)
    sx = np.empty(N)           # candidates: exact switching time relative to t_now
    tx = np.full(N, -INF)      # open: the last exact switching time found (absolute), a guess
    ck = np.empty(N)           # closed heap (keys: absolute switching times)
    ci = np.empty(N, dtype=np.int64)
    okk = np.empty(N)          # open heap (keys: lower bounds)
    oi = np.empty(N, dtype=np.int64)
    refl = np.empty(N, dtype=np.int64)
    cand = np.empty(N, dtype=np.int64)
    hold = np.empty(N, dtype=np.int64)
    holdk = np.empty(N)
    xs = np.empty(N)
    ntc = N if timec else 1
    hz = np.empty((ntc, HZ_COLS))          # time clock: refined open valves' hazard
    win_in = np.full(ntc, INF)
    win_out = np.full(ntc, INF)
    lamref = np.zeros(ntc)                 # time clock, closed valves: lam at tref
    Tcur = np.empty(ntc)
    th_ok = np.zeros(ntc, dtype=np.bool_)   # thinned: time clock, eps > 0, k > 0
    th_st = np.zeros(ntc, dtype=np.int64)   # TH_NONE, TH_PENDING, TH_ACCEPTED
    th_at = np.full(ntc, INF)               # the pending candidate (absolute s)
    th_gl = np.zeros(ntc)                   # the bound's gap there (degrees C)
    pstar = np.zeros(ntc)                   # bar, the pressure of the range that cools fastest
    Y = np.zeros(G)                        # accumulators at t_now
    Pcg = np.zeros(G)                      # their reference pressures P_c, bar
    Yt = np.zeros(G)
    nog = np.zeros(G, dtype=np.int64)      # open valves per group
    nrg = np.zeros(G, dtype=np.int64)      # of which refined at this event
    act = np.empty(G, dtype=np.int64)      # groups with open valves
    actpos = np.full(G, -1, dtype=np.int64)
    nact = 0

    msum = 0.0
    msum_all = 0.0
    mmax = 0.0
    for q in range(N):
        msum_all += m[q]
        mmax = max(mmax, m[q])
        if Vr[q]:
            msum += m[q]
    # P stays in [Pg_lo, Pg_hi]: every mode's Pinf lies in [beta, beta + sum m] / alpha. With a
    # rack these only cap the band's margin (the band always holds the step's pressures).
    if has_rack:
        Pg_lo = min(Pn, p_off)
        Pg_hi = max(Pn, p_on)
        for st in range(1, K + 1):
            Pg_lo = min(Pg_lo, stages[st, STAGE_BETA] / stages[st, STAGE_ALPHA])
            Pg_hi = max(Pg_hi, (stages[st, STAGE_BETA] + msum_all) / stages[st, STAGE_ALPHA])
    else:
        Pg_lo = min(Pn, beta / alpha)
        Pg_hi = max(Pn, (beta + msum_all) / alpha)
    w = BAND_STEPS * mmax / alpha_max
    if not w > 0.0:
        w = 1e-3 * (Pg_hi - Pg_lo) + 1e-12
    if thin:
        # The thinning's range: the first call's (P moves into the modes' range and stays),
        # so that the bounds, hence the draws, do not depend on how a run is cut into calls.
        if not clock_state[r, CLK_P_HI] > clock_state[r, CLK_P_LO]:
            clock_state[r, CLK_P_LO] = Pg_lo
            clock_state[r, CLK_P_HI] = Pg_hi
        th_lo = clock_state[r, CLK_P_LO]
        th_hi = clock_state[r, CLK_P_HI]
        span = 1e-12 * (abs(th_lo) + abs(th_hi) + 1.0)
        for q in range(N):
            th_ok[q] = eps[q] > 0.0 and k[q] > 0.0
            pstar[q] = th_hi + span if g[q] < 0.0 else th_lo - span

    # Closed valves into their heap; open valves counted per group (bounded at the reset).
    # The heap sizes are int64 from the start, not the constant 0, and the rack's events below
    # pass its case as int64 and its direction as int8 (a valve's type): numba would compile
    # each heap function and record_event once more for a literal or another integer type
    # (kernels/__init__.py, "Compilation options").
    nc = np.int64(0)
    no = np.int64(0)
    for q in range(N):
        Lv[q] = _level(q, Vr[q], Tl, Tu, eps, lev[q]) + band[q]
        if timec and eps[q] > 0.0:
            Lv[q] = Tl[q] + eps[q]  # open: bounds aim at the entry into the neighbourhood
            lamref[q] = lam[q]
        tref[q] = t_now
        Tref[q] = Tr[q]
        if Vr[q]:
            gq = group[q]
            if nog[gq] == 0:
                act[nact] = gq
                actpos[gq] = nact
                nact += 1
            nog[gq] += 1
            if thin and th_ok[q]:
                st = int(noise[r, NOISE_THIN, q])
                if st == TH_PENDING or st == TH_ACCEPTED:  # from the previous call
                    th_st[q] = st
                    th_at[q] = noise[r, NOISE_THIN_SF, q]
                    th_gl[q] = noise[r, NOISE_THIN_SIG, q]
                else:  # the run's start: the process starts here, its target drawn then
                    s_new, th_gl[q] = _thin_start(Tr[q], k[q], g[q], f[q], pstar[q], Tl[q],
                                                  eps[q], lev[q] - lam[q])
                    th_at[q] = t_now + s_new
                    th_st[q] = TH_PENDING
        elif lockout and wait[q] != 0.0:
            scr[q] = _lock_defer(q, Tr[q], t_now, 0.0,
                                 lock_free_time(q, clock_state[r], counts[r], rem_level),
                                 control[CTRL_REM_OVER], a, b, Tu, wait)
            nc = heap_push(ck, ci, nc, t_now + scr[q], q)
        else:
            if timec and eps[q] > 0.0:
                scr[q] = closed_time_switch(Tr[q], a[q], b[q], Tu[q], eps[q], lev[q] - lam[q])
            else:
                scr[q] = closed_cross_up(Tr[q], a[q], b[q], Lv[q])
            nc = heap_push(ck, ci, nc, t_now + scr[q], q)

    Pa = Pn
    Pb = Pn
    need_reset = True
    ev_since_reset = MIN_EVENTS_PER_RESET  # no widening at the first reset
    zero_steps = 0
    nref = 0
    s_brk = INF
    while t_now < t_stop:
        # The mode: P(s) = Pinf + dP exp(-alpha s), or Pn + Pinf s where alpha = 0 (no stage
        # running; kernels/rack.py).
        s_rack = INF
        rack_dir = 0
        if has_rack:
            alpha, Pinf, dP, s_rack, rack_dir, lin = stage_mode(stages, stage, K, timer, Pn,
                                                                msum, p_on, p_off, min_step)
        else:
            Pinf = (beta + msum) / alpha
            dP = Pn - Pinf
            lin = False
        # The pressure the mode heads for within this step (the band must hold the way there).
        P_target = Pinf
        if lin:
            P_target = Pn + Pinf * min(s_rack, t_stop - t_now)
        band_checked = False
        if need_reset:
            # Recentre the band on [P now, Pinf] and re-bound every open valve from its
            # state now; the accumulators restart at 0 around P_c = P now.
            if ev_since_reset < MIN_EVENTS_PER_RESET:
                w = min(2.0 * w, Pg_hi - Pg_lo + 1e-12)
            elif ev_since_reset > MAX_EVENTS_PER_RESET:
                w = 0.5 * w
            ev_since_reset = 0
            qstats[r, 1] += 1
            for q in range(N):
                if Vr[q]:
                    xs[q] = _case_temp(q, t_now, tc, 0.0, Vr, tref, cref, Tref, Yref, Y, group,
                                       Pcg, a, b, k, g, f)
            lo = min(Pn, P_target)
            hi = max(Pn, P_target)
            Pa = min(max(lo - w, Pg_lo), lo)
            Pb = max(min(hi + w, Pg_hi), hi)
            for p in range(nact):
                Y[act[p]] = 0.0
                Pcg[act[p]] = Pn
            no = np.int64(0)
            for q in range(N):
                if Vr[q]:
                    tref[q] = t_now
                    cref[q] = tc
                    Tref[q] = xs[q]
                    Yref[q] = 0.0
                    if thin and th_ok[q]:
                        lbv[q] = th_at[q]  # (the bound holds whatever the band)
                    else:
                        lbv[q] = _open_lb(xs[q], t_now + tc, k[q], g[q], f[q], Lv[q], Pa, Pb)
                    okk[no] = lbv[q]
                    oi[no] = q
                    no += 1
            heapify(okk, oi, no)
            nref = 0
            need_reset = False
            band_checked = True

        # Earliest closed switching (exact), then refine the open valves that can precede it.
        s_best = INF
        s_brk = INF
        if nc > 0:
            q = ci[0]
            s_best = ((tref[q] - t_now) + (cref[q] - tc)) + scr[q]
        s_thr = min(s_best, s_rack)  # no valve after this needs refining now
        while no > 0:
            tol_b = max(TIE_ATOL, TIE_RTOL * s_thr) if s_thr < INF else 0.0
            if okk[0] > t_now + (tc + s_thr + tol_b) + KEY_SLACK * (abs(t_now) + 1.0):
                break
            q, no = heap_pop(okk, oi, no)
            gq = group[q]
            if thin and th_ok[q]:
                # A thinned valve: its key is its candidate. Every switching not known yet
                # comes at or after it (the heap's order), so one before the earliest known
                # switching (and within the call and the band) is decided now: kept, it is
                # this step's switching; rejected, its process restarts there.
                s_q = (th_at[q] - t_now) - tc
                if th_st[q] == TH_PENDING and s_q < s_best and s_q <= t_stop - t_now:
                    Pq = Pinf + dP * math.exp(-alpha * s_q)
                    tolP = 1e-12 * (abs(Pa) + abs(Pb))
                    if Pq >= Pa - tolP and Pq <= Pb + tolP:
                        Yq = _acc_advance(Y[gq], kg[gq], Pcg[gq], Pinf, dP, alpha, s_q, lin)
                        Tq = _open_temp(Tref[q], _age(q, t_now, tc, s_q, tref, cref), Yref[q],
                                        Yq, k[q], g[q], f[q], Pcg[gq])
                        gap = Tq - (Tl[q] - eps[q])
                        qstats[r, 0] += 1
                        keep = gap <= 0.0 or th_gl[q] <= 0.0
                        if not keep and gap <= 2.0 * eps[q]:
                            keep = uniform01(rng[r]) * gap < th_gl[q]
                        if keep:
                            th_st[q] = TH_ACCEPTED
                        else:
                            s_new, th_gl[q] = _thin_start(Tq, k[q], g[q], f[q], pstar[q], Tl[q],
                                                          eps[q], exponential(rng[r]))
                            th_at[q] = th_at[q] + s_new
                            lbv[q] = th_at[q]
                            no = heap_push(okk, oi, no, lbv[q], q)
                            continue
                sx[q] = s_q if th_st[q] == TH_ACCEPTED else INF
                win_in[q] = INF
                lbv[q] = th_at[q]
                refl[nref] = q
                nref += 1
                if sx[q] < s_best:
                    s_best = sx[q]
                    if s_best < s_thr:
                        s_thr = s_best
                continue
            Tq = _case_temp(q, t_now, tc, 0.0, Vr, tref, cref, Tref, Yref, Y, group, Pcg,
                            a, b, k, g, f)
            tref[q] = t_now
            cref[q] = tc
            Tref[q] = Tq
            Yref[q] = Y[gq]
            # The crossing found in an earlier mode is an excellent first guess in this one.
            if timec and eps[q] > 0.0:
                Tcur[q] = Tq
                # Represented only as far as this step can reach (s_thr and its tie
                # tolerance: s_thr only decreases while valves are refined), not up to its own
                # switching: at N = 1000 an event comes every 0.1 s and a valve stays seconds
                # in its band, refined at every event (benchmarks/bench_cases.py).
                sg, win_in[q], win_out[q], s_re = clock_candidate(
                    hz[q], q, lam[q], lev[q], CLOCK_TIME, Tcur, Vr, cs, Tl[q], -1.0, eps[q],
                    Pinf, dP, alpha, s_thr + tol_b if s_thr < INF else INF)
                s_brk = min(s_brk, s_re)
            elif lin:
                sg = open_cross_lin(Tq, k[q], g[q], f[q], Pn, Pinf, Lv[q], -1.0, 0.0)
            else:
                sg = open_cross_guess(Tq, k[q], g[q], f[q], Pinf, dP, alpha, Lv[q], -1.0,
                                      tx[q] - (t_now + tc))
                if sg == -1.0:
                    sg = open_cross(Tq, k[q], g[q], f[q], Pinf, dP, alpha, Lv[q], -1.0, 0.0)
            sx[q] = sg
            tx[q] = t_now + (tc + sg)
            lbv[q] = _open_lb(Tq, t_now + tc, k[q], g[q], f[q], Lv[q], Pa, Pb)
            refl[nref] = q
            nref += 1
            nrg[gq] += 1
            qstats[r, 0] += 1
            if sx[q] < s_best:
                s_best = sx[q]
                if s_best < s_thr:
                    s_thr = s_best
        for p in range(nref):
            q = refl[p]
            gq = group[q]
            if nrg[gq] == nog[gq]:
                # Every open valve of the group is stored at t_now: restart its accumulator
                # around the pressure now, which keeps it small (and its differences exact).
                Y[gq] = 0.0
                Pcg[gq] = Pn
                Yref[q] = 0.0
        for p in range(nref):
            nrg[group[refl[p]]] = 0

        step = s_best
        switching = True
        rack_fires = False
        if s_brk < step and s_brk < s_rack:
            # Time clock: an open valve re-enters its neighbourhood later in this mode (or
            # its window was cut): stop there without switching and look again.
            step = s_brk
            switching = False
            s_rack = INF
        if has_rack and s_rack < INF:
            tol_r = max(TIE_ATOL, TIE_RTOL * min(s_rack, s_best))
            if s_rack + tol_r < s_best:
                # A stage change before any switching: a step to it alone.
                step = s_rack
                switching = False
                rack_fires = True
            elif s_rack - s_best <= tol_r:
                rack_fires = True  # at the same instant as the switchings, and first
        if t_now + step > t_stop:
            step = t_stop - t_now
            switching = False
            rack_fires = False
        if not band_checked and (lin or not (Pa <= Pinf <= Pb)):
            # P moves monotonically to Pinf: it stays in the band over the step iff its end does.
            if lin:
                Pe = Pn + Pinf * step
            else:
                Pe = Pinf if step == INF else Pinf + dP * math.exp(-alpha * step)
            tolP = 1e-12 * (abs(Pa) + abs(Pb))
            if Pe < Pa - tolP or Pe > Pb + tolP:
                need_reset = True
                continue
        if sample_dt > 0.0:
            step, cut = step_within_sample_room(r, t_now, step, t0, sample_dt, counts, sm_x,
                                                sm_count)
            if cut:
                switching = False
                rack_fires = False
        if rack_fires and not switching and (
                (record_events and ev_count[r] + 1 > ev_cap)
                or (fold_events and fold_room(r, fold) < 1)):
            for p in range(nref):
                no = heap_push(okk, oi, no, lbv[refl[p]], refl[p])
            nref = 0
            counts[r, CNT_STATUS] = BUFFER_FULL
            break

        ncand = 0
        if switching:
            # The switchings at this instant: exact relative times within the tie tolerance.
            tol = max(TIE_ATOL, TIE_RTOL * s_best)
            key_max = t_now + (tc + s_best + tol) + KEY_SLACK * (abs(t_now) + s_best + 1.0)
            nhold = 0
            while nc > 0 and (nhold == 0 or ck[0] <= key_max):
                key = ck[0]
                q, nc = heap_pop(ck, ci, nc)
                hold[nhold] = q
                holdk[nhold] = key
                nhold += 1
                sx[q] = ((tref[q] - t_now) + (cref[q] - tc)) + scr[q]
                if sx[q] < s_best:
                    s_best = sx[q]
            step = s_best
            tol = max(TIE_ATOL, TIE_RTOL * s_best)
            p2 = 0
            for p in range(nhold):
                q = hold[p]
                if sx[q] - s_best <= tol:
                    cand[ncand] = q
                    ncand += 1
                else:
                    hold[p2] = q
                    holdk[p2] = holdk[p]
                    p2 += 1
            nhold = p2
            for p in range(nref):
                q = refl[p]
                if sx[q] - s_best <= tol:
                    cand[ncand] = q
                    ncand += 1
            # Case order within the tie (insertion sort: ties are short).
            for p in range(1, ncand):
                q = cand[p]
                p2 = p - 1
                while p2 >= 0 and cand[p2] > q:
                    cand[p2 + 1] = cand[p2]
                    p2 -= 1
                cand[p2 + 1] = q
            for p in range(nhold):
                nc = heap_push(ck, ci, nc, holdk[p], hold[p])
            n_ev = ncand + (1 if rack_fires else 0)
            full = ((record_events and ev_count[r] + n_ev > ev_cap)
                    or (fold_events and fold_room(r, fold) < n_ev))
            if step == 0.0 and zero_steps + 1 > MAX_ZERO_STEPS_PER_CASE * N + 4:
                counts[r, CNT_STATUS] = ZENO
                full = True
            if full:
                # Stop before this instant; put the candidates back.
                for p in range(ncand):
                    q = cand[p]
                    if not Vr[q]:
                        nc = heap_push(ck, ci, nc, tref[q] + (cref[q] + scr[q]), q)
                for p in range(nref):
                    no = heap_push(okk, oi, no, lbv[refl[p]], refl[p])
                nref = 0
                if counts[r, CNT_STATUS] != ZENO:
                    counts[r, CNT_STATUS] = BUFFER_FULL
                break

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
                for p in range(nact):
                    gq = act[p]
                    Yt[gq] = _acc_advance(Y[gq], kg[gq], Pcg[gq], Pinf, dP, alpha, s, lin)
                c = sm_count[r]
                for q in range(N):
                    sm_x[r, c, q] = _case_temp(q, t_now, tc, s, Vr, tref, cref, Tref, Yref, Yt,
                                               group, Pcg, a, b, k, g, f)
                    sm_v[r, c, q] = Vr[q]
                sm_x[r, c, N] = Pn + Pinf * s if lin else Pinf + dP * math.exp(-alpha * s)
                sm_count[r] = c + 1
                counts[r, CNT_KSAMPLE] += 1

        if timec:
            # The refined open valves' hazard over the step (the others' windows open later).
            for p in range(nref):
                q = refl[p]
                if eps[q] > 0.0 and win_in[q] < step:
                    lam[q] += hazard_cum(hz[q], min(win_out[q], step))
        # Advance the pressure and the accumulators over the step.
        if step > 0.0:
            for p in range(nact):
                gq = act[p]
                Y[gq] = _acc_advance(Y[gq], kg[gq], Pcg[gq], Pinf, dP, alpha, step, lin)
            Pn = Pn + Pinf * step if lin else Pinf + dP * math.exp(-alpha * step)
        if has_rack:
            timer += step
        if not switching:
            # Stored states keep their own times; only the clock moves.
            for p in range(nref):
                no = heap_push(okk, oi, no, lbv[refl[p]], refl[p])
            nref = 0
            t_new = t_stop if step == t_stop - t_now else t_now + step
            tc += step - (t_new - t_now)  # exact: t_new and t_now are close
            t_now = t_new
            if rack_fires:
                # A stage change alone: x is continuous, the mode (alpha, beta) changes; the
                # valves' lower bounds hold while P stays in the band (checked each step).
                stage += rack_dir
                timer = 0.0
                counts[r, CNT_J] += 1
                if record_events:
                    if record_states:
                        for q in range(N):
                            xs[q] = _case_temp(q, t_now, tc, 0.0, Vr, tref, cref, Tref, Yref, Y,
                                               group, Pcg, a, b, k, g, f)
                    record_event(r, t_now, counts[r, CNT_J], np.int64(RACK_CASE),
                                 np.int8(1 if rack_dir > 0 else 0), stage, xs, Pn, record_states,
                                 ev_real, ev_int, ev_count)
                elif fold_events:
                    fold_stage_change(r, t_now, Pn if record_states else t_now, fold)
            if counts[r, CNT_STATUS] == BUFFER_FULL:
                break
            continue
        if step == 0.0:
            zero_steps += 1
        else:
            zero_steps = 0

        # States at the switching instant t_now + step.
        if record_events and record_states:
            for q in range(N):
                xs[q] = _case_temp(q, t_now, tc, step, Vr, tref, cref, Tref, Yref, Y, group, Pcg,
                                   a, b, k, g, f)
        else:
            for p in range(ncand):
                q = cand[p]
                # (folding with states: exactly the states the recording path computes)
                if (sx[q] == step and step > 0.0 and not timec and not (lockout and wait[q] != 0.0)
                        and not (fold_events and record_states)):
                    xs[q] = Lv[q]  # it switches at its own exact level crossing
                else:
                    xs[q] = _case_temp(q, t_now, tc, step, Vr, tref, cref, Tref, Yref, Y, group,
                                       Pcg, a, b, k, g, f)
        t_new = t_now + step
        bb = t_new - t_now
        tc += (t_now - (t_new - bb)) + (step - bb)  # TwoSum: the rounding error of t_new
        t_now = t_new
        if rack_fires:
            # The rack first at this instant, then the valves in case order.
            stage += rack_dir
            timer = 0.0
            counts[r, CNT_J] += 1
            if record_events:
                record_event(r, t_now, counts[r, CNT_J], np.int64(RACK_CASE),
                             np.int8(1 if rack_dir > 0 else 0), stage, xs, Pn, record_states,
                             ev_real, ev_int, ev_count)
            elif fold_events:
                fold_stage_change(r, t_now, Pn if record_states else t_now, fold)
        nsw = 0
        for p in range(ncand):
            q = cand[p]
            gq = group[q]
            if lockout and not Vr[q]:
                free = lock_free_time(q, clock_state[r], counts[r], rem_level)
                if wait[q] != 2.0 and not lock_is_free(t_now + tc, free):
                    # Locked out at its cut-in (no jump): back into the heap until it may open.
                    tref[q] = t_now
                    cref[q] = tc
                    Tref[q] = xs[q]
                    scr[q] = _lock_defer(q, xs[q], t_now, tc, free, control[CTRL_REM_OVER], a,
                                         b, Tu, wait)
                    nc = heap_push(ck, ci, nc, t_now + (tc + scr[q]), q)
                    continue
                wait[q] = 0.0
                lock_record_opening(q, t_now + tc, clock_state[r], counts[r])  # the clock
            nsw += 1
            Vr[q] = 1 - Vr[q]
            msum += m[q] if Vr[q] else -m[q]
            counts[r, CNT_J] += 1
            if dither and not Vr[q]:  # a cut-out: the next cycle's band offset
                band[q] = control[CTRL_REM_LEVEL] * (2.0 * uniform01(rng[r]) - 1.0)
            U = _new_level(CLOCK_TIME if timec else CLOCK_DISTANCE, METHOD_EXACT, eps[q],
                           rng[r])
            lev[q] = U
            Lv[q] = _level(q, Vr[q], Tl, Tu, eps, U)
            if dither:
                Lv[q] += band[q]
            if timec and eps[q] > 0.0:
                lam[q] = 0.0
                lamref[q] = 0.0
                Lv[q] = Tl[q] + eps[q]
            tref[q] = t_now
            cref[q] = tc
            Tref[q] = xs[q]
            if Vr[q]:
                if nog[gq] == 0:
                    Y[gq] = 0.0
                    Pcg[gq] = Pn
                    act[nact] = gq
                    actpos[gq] = nact
                    nact += 1
                nog[gq] += 1
                Yref[q] = Y[gq]
                lbv[q] = _open_lb(xs[q], t_now + tc, k[q], g[q], f[q], Lv[q], Pa, Pb)
                if thin and th_ok[q]:  # its process starts at the opening, with the draw U
                    s_new, th_gl[q] = _thin_start(xs[q], k[q], g[q], f[q], pstar[q], Tl[q],
                                                  eps[q], U)
                    th_at[q] = t_now + (tc + s_new)
                    th_st[q] = TH_PENDING
                    lbv[q] = th_at[q]
                tx[q] = -INF
                no = heap_push(okk, oi, no, lbv[q], q)
            else:
                if thin and th_ok[q]:
                    th_st[q] = TH_NONE
                nog[gq] -= 1
                if nog[gq] == 0:
                    # Drop the group from the active list (swap with the last).
                    pos = actpos[gq]
                    last = act[nact - 1]
                    act[pos] = last
                    actpos[last] = pos
                    actpos[gq] = -1
                    nact -= 1
                if timec and eps[q] > 0.0:
                    scr[q] = closed_time_switch(xs[q], a[q], b[q], Tu[q], eps[q], U)
                else:
                    scr[q] = closed_cross_up(xs[q], a[q], b[q], Lv[q])
                nc = heap_push(ck, ci, nc, t_now + (tc + scr[q]), q)
            if record_events:
                record_event(r, t_now, counts[r, CNT_J], q, Vr[q], stage, xs, Pn, record_states,
                             ev_real, ev_int, ev_count)
            elif fold_events:
                fold_event(r, t_now, q, Vr[q], Pn if record_states else t_now, fold)
        if msum < 0.0:  # rounding of the running sum when all valves close
            msum = 0.0
        # Refined open valves that did not switch go back with their tightened bounds.
        for p in range(nref):
            q = refl[p]
            if Vr[q]:
                no = heap_push(okk, oi, no, lbv[q], q)
        nref = 0
        ev_since_reset += nsw
        qstats[r, 2] += nsw
        qstats[r, 3] += no

    # Write the lazily held states back at t_now (and, time clock, the closed valves' lam).
    for q in range(N):
        Tr[q] = _case_temp(q, t_now, tc, 0.0, Vr, tref, cref, Tref, Yref, Y, group, Pcg,
                           a, b, k, g, f)
        if timec and eps[q] > 0.0 and not Vr[q]:
            lam[q] = lamref[q] + closed_time_lam(Tref[q], a[q], b[q], Tu[q], eps[q],
                                                 _age(q, t_now, tc, 0.0, tref, cref))
        if thin and th_ok[q]:  # the pending candidate, for the next call
            noise[r, NOISE_THIN, q] = float(th_st[q] if Vr[q] else TH_NONE)
            noise[r, NOISE_THIN_SF, q] = th_at[q]
            noise[r, NOISE_THIN_SIG, q] = th_gl[q]
    xr[N] = Pn
    clock_state[r, CLK_T] = t_now
    clock_state[r, CLK_TIMER] = timer
    counts[r, CNT_STAGES] = stage
    if t_now >= t_end:
        counts[r, CNT_STATUS] = FINISHED


# --- A variant without the time clock and the rack, for a quick first run -------------------
# numba compiles every helper a kernel can call, reached or not: for run_one_queue that
# includes the time clock's integrated hazard (kernels/hazard.py) and the rack's modes
# (kernels/rack.py), a third of its cold compilation. The variant below is the same Python
# function (the same body, no copy of its source) compiled with those helpers replaced by
# stubs that raise if they are ever called; run_ensemble_queue takes it for runs that cannot
# reach them (distance clock or no noise, no rack), as the Quickstart's. Its results are those
# of run_one_queue bit for bit (tests/test_kernel_threads.py).

LEFT_OUT = "a path left out of the kernel variant run_one_queue_distance_norack was reached"


@callee(cache=True)
def _left_out(x):
    """Raise: a stub of the variant was called (the dispatch in run_ensemble_queue is wrong).
    The condition holds for every x (NaN included) but is decided at run time, so the stubs
    keep their return types."""
    if x == x or x != x:
        raise AssertionError(LEFT_OUT)


@callee(cache=True)
def _stub_clock_candidate(row, i, lam_i, E_i, clock, Tr, Vr, cs, thr, direction, eps, A, B,
                          alpha, s_cap):
    _left_out(s_cap)
    return s_cap, s_cap, s_cap, s_cap


@callee(cache=True)
def _stub_closed_time(T0, a, b, T_u, eps, s):
    _left_out(T0)
    return T0


@callee(cache=True)
def _stub_hazard_cum(row, s):
    _left_out(s)
    return s


@callee(cache=True)
def _stub_stage_mode(stages, stage, K, timer, Pn, msum, p_on, p_off, min_step):
    _left_out(Pn)
    return Pn, Pn, Pn, Pn, np.int64(1), False


@callee(cache=True)
def _stub_open_cross_lin(T0, k, g, f, P0, c, L, direction, s_lo):
    _left_out(T0)
    return T0


@callee(cache=True)
def _stub_temp_open_lin(T0, k, g, f, P0, c, s):
    _left_out(T0)
    return T0


def _variant(fn, name, replace, doc):
    """The Python function ``fn`` (same code) with the module globals in ``replace`` swapped,
    compiled as ``name`` (numba caches it under that name, apart from ``fn``)."""
    globals_ = dict(fn.__globals__)
    globals_.update(replace)
    py = types.FunctionType(fn.__code__, globals_, name, fn.__defaults__, fn.__closure__)
    py.__qualname__ = name
    py.__module__ = fn.__module__
    py.__doc__ = doc
    return njit(cache=True, nogil=True, no_cfunc_wrapper=True)(py)


run_one_queue_distance_norack = _variant(
    run_one_queue.py_func, "run_one_queue_distance_norack",
    {"clock_candidate": _stub_clock_candidate, "closed_time_switch": _stub_closed_time,
     "closed_time_lam": _stub_closed_time, "hazard_cum": _stub_hazard_cum,
     "stage_mode": _stub_stage_mode, "open_cross_lin": _stub_open_cross_lin,
     "temp_open_lin": _stub_temp_open_lin},
    "run_one_queue without the time clock's hazard and the rack's modes (stubs that raise): "
    "for options[OPT_CLOCK] != CLOCK_TIME and one stage row.")


def uses_distance_norack(options, stages) -> bool:
    """Whether a run can take :data:`run_one_queue_distance_norack`: not the time clock (its
    hazard is left out) and no rack (one stage row: the rack's modes are left out)."""
    return int(options[OPT_CLOCK]) != CLOCK_TIME and stages.shape[0] == 1


def run_ensemble_queue(t_stop, times, options, cs, stages, control, group, kg, x, valve,
                       clock_state, counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v,
                       sm_count, qstats, fold, threads=None):
    """Advance every running trajectory to t_stop (s) with :func:`run_one_queue` (or its
    variant without the time clock and the rack, where the run cannot reach them), on
    ``threads`` threads (default numba's setting; :mod:`refsync.kernels.threads`). Plain
    Python: a compiled ``prange`` wrapper cost 10 s of cold compilation."""
    status = counts[:, CNT_STATUS]
    rows = np.nonzero((status != FINISHED) & (status != ZENO))[0]
    status[rows] = RUNNING
    if int(options[OPT_CLOCK]) == CLOCK_ARCLENGTH:
        from .queue_arc import rate_groups  # (imports this module)
        from .queue_arc import run_one_queue_arc as run_one
        group, kg = rate_groups(cs)  # its groups share a, k and g, not k alone
    elif uses_distance_norack(options, stages):
        run_one = run_one_queue_distance_norack
    else:
        run_one = run_one_queue
    t_stop = float(t_stop)
    args = (t_stop, times, options, cs, stages, control, group, kg, x, valve, clock_state,
            counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count, qstats, fold)
    for_each_trajectory(lambda r: run_one(r, *args), rows, threads)
