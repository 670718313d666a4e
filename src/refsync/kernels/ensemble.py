"""The ensemble simulation kernel: exact event-driven simulation of the refrigeration hybrid
system with (optional) switching noise, on several threads over trajectories
(:mod:`refsync.kernels.threads`).

Everything here works on plain arrays. One call advances every trajectory from its state in
the state arrays to ``t_stop`` (or until its event or sample buffer is full), so the driver
in :mod:`refsync.simulation` can run long horizons in chunks, show progress and bound memory.

The plant, the run and the per-trajectory state come as a few packed arrays
(:mod:`refsync.kernels.layout`): ``cases`` (per-case coefficients), ``stages`` and
``control`` (the manifold per running-stage count and the rack's controller), ``times`` and
``options``, and the state block (``x``, ``valve``, ``clock``, ``counts``, ``noise``,
``rng``) with the event and sample buffers.

The compressor rack (when ``stages`` has more than one row): the stage count changes alpha
and beta; a stage change is an event of its own (:func:`refsync.kernels.rack.rack_next`),
recorded with case -1. At one instant the rack changes first, then the valves.

Simultaneous switchings: cases whose switching times agree to ``TIE_RTOL`` (relative, and
at least ``TIE_ATOL`` seconds) switch at the same instant, one jump each, in increasing case
order, so j grows by one per switching and no event is lost or duplicated.

This dense kernel recomputes every case's next crossing at every event (cost O(N) per event).
For the exact method with the distance or time clock, and without noise, :func:`refsync.simulate`
runs the event-queue kernel of :mod:`refsync.kernels.queue` instead, which follows the same
rules and gives the same events at a cost per event independent of N (docs/performance.md).
"""
import math

import numpy as np
from numba import njit

from .callee import callee, hold
from .layout import (CASE_A, CASE_B, CASE_EPS, CASE_F, CASE_G, CASE_K, CASE_M, CASE_TL,
                     CASE_TU, CLK_OPEN_LAST, CLK_OPEN_OTHER, CLK_T, CLK_TIMER, CNT_J,
                     CNT_KSAMPLE, CNT_OPEN_CASE, CNT_STAGES, CNT_STATUS, CTRL_MIN_STEP,
                     CTRL_P_OFF, CTRL_P_ON, CTRL_REM_LEVEL, CTRL_REM_OVER, CTRL_REMEDY, EV_T,
                     EVI_CASE, EVI_J, EVI_STAGES, EVI_VALVE, NOISE_AUX, NOISE_BAND, NOISE_LAM,
                     NOISE_LEV, NOISE_WAIT, OPT_CLOCK, OPT_METHOD, REM_DITHER, REM_LOCKOUT,
                     OPT_RECORD_EVENTS, OPT_RECORD_STATES, RACK_CASE, RUN_DT, RUN_SAMPLE_DT,
                     RUN_T0, RUN_T_END, STAGE_ALPHA, STAGE_BETA)
from .hazard import (HZ_COLS, HZ_S_OUT, hazard_cum, hazard_represent, speed_rates,
                     window_end, window_entry)
from .rack import m_cross, m_pressure, m_temp, mode_coeffs, rack_next
from .rng import exponential, uniform01
from .threads import for_each_trajectory

INF = math.inf
CLOCK_DISTANCE, CLOCK_ARCLENGTH, CLOCK_TIME = 0, 1, 2
METHOD_EXACT, METHOD_SAMPLED = 0, 1
RUNNING, FINISHED, BUFFER_FULL, ZENO = 0, 1, 2, 3
TIE_RTOL = 1e-13
TIE_ATOL = 1e-12
MAX_ZERO_STEPS_PER_CASE = 4
LOCK_RTOL = 1e-15  # lockout: a valve is free within this (relative to |t|, >= TIE_ATOL) of
                   # its free time (the free time is computed as t_now + (free - t_now))


@callee(cache=True)
def lock_free_time(q, clock_row, count_row, level):
    """Lockout: the time (s) from which case q may open: ``level`` seconds after the last
    opening of any other case (-inf before any)."""
    last = clock_row[CLK_OPEN_LAST] if count_row[CNT_OPEN_CASE] != q else clock_row[CLK_OPEN_OTHER]
    return last + level


@callee(cache=True)
def lock_is_free(t, free):
    return t >= free - max(TIE_ATOL, LOCK_RTOL * abs(t))


@callee(cache=True)
def lock_record_opening(q, t, clock_row, count_row):
    """Lockout: case q opened at t (keeps the last opening and the last one by another case)."""
    if count_row[CNT_OPEN_CASE] != q:
        clock_row[CLK_OPEN_OTHER] = clock_row[CLK_OPEN_LAST]
        count_row[CNT_OPEN_CASE] = q
    clock_row[CLK_OPEN_LAST] = t
    hold(clock_row, count_row)  # (callee.hold: no reference counts in the caller's loop)


@callee(cache=True)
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


@callee(cache=True)
def _case_temp(cs, q, T0, valve, A, B, alpha, s):
    """Temperature of case q (coefficients in row q of ``cs``) s seconds into the mode."""
    return m_temp(T0, valve, cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_K], cs[q, CASE_G],
                  cs[q, CASE_F], A, B, alpha, s)


@callee(cache=True)
def _case_cross(cs, q, T0, valve, A, B, alpha, L, direction, s_lo):
    return m_cross(T0, valve, cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_K], cs[q, CASE_G],
                   cs[q, CASE_F], A, B, alpha, L, direction, s_lo)


@callee(cache=True)
def record_event(r, t_ev, j_ev, q, valve_q, stages, X, P_ev, record_states, ev_real, ev_int,
                 ev_count):
    """Append one event (time, jump, 0-based case or -1 for a stage change, new valve or
    start/stop, stages running after it, state X[0..N-1] and P) to trajectory r's buffers
    (the caller checked there is room)."""
    c = ev_count[r]
    ev_real[r, c, EV_T] = t_ev
    ev_int[r, c, EVI_J] = j_ev
    ev_int[r, c, EVI_CASE] = q
    ev_int[r, c, EVI_VALVE] = valve_q
    ev_int[r, c, EVI_STAGES] = stages
    if record_states:
        N = X.shape[0]
        for p in range(N):
            ev_real[r, c, 1 + p] = X[p]
        ev_real[r, c, 1 + N] = P_ev
    ev_count[r] = c + 1
    hold(X, ev_real, ev_int, ev_count)  # (callee.hold: no reference counts in the caller's loop)


@callee(cache=True)
def _record_samples(r, t_from, t_to, inclusive, Tr, Vr, A, B, alpha, cs, t0, sample_dt,
                    counts, sm_x, sm_v, sm_count):
    """Write the samples with t_from <= t0 + k dt < t_to (<= t_to if inclusive). Returns False
    (and writes nothing more) if the sample buffer fills."""
    if sample_dt <= 0.0:
        return True
    N = Tr.shape[0]
    cap = sm_x.shape[1]
    while True:
        tau = t0 + counts[r, CNT_KSAMPLE] * sample_dt
        if tau > t_to or (tau == t_to and not inclusive):
            return True
        if sm_count[r] >= cap:
            return False
        s = tau - t_from
        c = sm_count[r]
        for q in range(N):
            sm_x[r, c, q] = _case_temp(cs, q, Tr[q], Vr[q], A, B, alpha, s)
            sm_v[r, c, q] = Vr[q]
        sm_x[r, c, N] = m_pressure(A, B, alpha, s)
        sm_count[r] = c + 1
        counts[r, CNT_KSAMPLE] += 1


@callee(cache=True)
def samples_before(r, t_to, t0, sample_dt, counts):
    """Number of sample times before t_to still to be written."""
    if sample_dt <= 0.0:
        return 0
    n_end = math.floor((t_to - t0) / sample_dt) + 1
    return max(0, n_end - counts[r, CNT_KSAMPLE])


@callee(cache=True)
def step_within_sample_room(r, t_now, step, t0, sample_dt, counts, sm_x, sm_count):
    """The step (s) from t_now, cut short (and the trajectory marked BUFFER_FULL) where the
    samples it spans do not fit in the sample buffer; and whether it was cut (then the step
    ends at a sample time, without a switching). Shared by the simulation kernels."""
    room = sm_x.shape[1] - sm_count[r]
    if samples_before(r, t_now + step, t0, sample_dt, counts) > room:
        counts[r, CNT_STATUS] = BUFFER_FULL
        return t0 + (counts[r, CNT_KSAMPLE] + room) * sample_dt - t_now, True
    return step, False


@njit(cache=True, nogil=True, no_cfunc_wrapper=True)
def run_one_exact(r, t_stop, times, options, cs, stages, control, x, valve, clock_state,
                  counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count):
    """Advance trajectory r to t_stop with the exact method (arrays: module docstring)."""
    t0 = times[RUN_T0]
    t_end = times[RUN_T_END]
    sample_dt = times[RUN_SAMPLE_DT]
    clock = options[OPT_CLOCK]
    record_events = options[OPT_RECORD_EVENTS] != 0
    record_states = options[OPT_RECORD_STATES] != 0
    K = stages.shape[0] - 1
    has_rack = K >= 1
    p_on = control[CTRL_P_ON]
    p_off = control[CTRL_P_OFF]
    min_step = control[CTRL_MIN_STEP]
    dither = control[CTRL_REMEDY] == REM_DITHER
    lockout = control[CTRL_REMEDY] == REM_LOCKOUT
    rem_level = control[CTRL_REM_LEVEL]
    N = valve.shape[1]
    xr = x[r]
    Tr = xr[:N]
    Vr = valve[r]
    lev = noise[r, NOISE_LEV]
    lam = noise[r, NOISE_LAM]
    band = noise[r, NOISE_BAND]
    wait = noise[r, NOISE_WAIT]
    forced = np.zeros(N, dtype=np.bool_)  # lockout: the opening is forced by the overshoot
    cand = np.empty(N)
    hz = np.empty((N, HZ_COLS))  # per case: Lambda on its window (kernels/hazard.py)
    win_in = np.empty(N)
    win_out = np.empty(N)
    win_forced = np.zeros(N, dtype=np.bool_)
    win_thr = np.empty(N)
    pend = np.empty(N, dtype=np.int64)  # cases whose window opens in the mode
    r0 = np.empty(N)  # arclength: each case's dT/ds at the mode's start (hazard.speed_rates)
    ev_cap = ev_real.shape[1]
    per_instant = N + 1 if has_rack else N
    zero_steps = 0
    msum = 0.0
    for q in range(N):
        if Vr[q]:
            msum += cs[q, CASE_M]
    while clock_state[r, CLK_T] < t_stop:
        if record_events and ev_count[r] + per_instant > ev_cap:
            counts[r, CNT_STATUS] = BUFFER_FULL
            return
        st = counts[r, CNT_STAGES]
        alpha = stages[st, STAGE_ALPHA]
        A, B = mode_coeffs(xr[N], alpha, stages[st, STAGE_BETA] + msum)
        s_min = INF
        s_brk = INF  # earliest re-entry into a neighbourhood (a stop without switching)
        t_now = clock_state[r, CLK_T]
        s_rack = INF
        rack_dir = 0
        if has_rack:
            s_rack, rack_dir = rack_next(st, K, clock_state[r, CLK_TIMER], A, B, alpha, p_on,
                                         p_off, min_step)
        # Time and arclength clocks: each case's entry into its neighbourhood first (one
        # level crossing), and an upper bound on the step: the earliest known candidate,
        # stage change or stop. Then, in the order of the entries and only while a window
        # opens before the bound, the window's end and the hazard on it (kernels/hazard.py),
        # represented only as far as it is needed: up to the switching, or just past the
        # bound; each switching (or stop) found lowers the bound.
        n_pend = 0
        s_bound = min(s_rack, t_stop - t_now)
        for q in range(N):
            direction = -1.0 if Vr[q] else 1.0
            thr = cs[q, CASE_TL] if Vr[q] else cs[q, CASE_TU]
            if dither:
                thr += band[q]
            eq = cs[q, CASE_EPS]
            win_in[q] = INF
            if lockout and wait[q] != 0.0:
                # Waiting after its cut-in: it opens when free, or at T_u + max_overshoot.
                s_free = lock_free_time(q, clock_state[r], counts[r], rem_level) - t_now
                s_over = _case_cross(cs, q, Tr[q], 0, A, B, alpha,
                                     cs[q, CASE_TU] + control[CTRL_REM_OVER], 1.0, 0.0)
                forced[q] = s_over <= s_free
                cand[q] = max(0.0, min(s_free, s_over))
            elif eq == 0.0 or clock == CLOCK_DISTANCE:
                L = thr + direction * lev[q] if eq > 0.0 else thr
                cand[q] = _case_cross(cs, q, Tr[q], Vr[q], A, B, alpha, L, direction, 0.0)
            else:
                cand[q] = INF
                w_in = window_entry(q, Tr, Vr, cs, thr, direction, eq, A, B, alpha)
                if w_in < INF:
                    win_in[q] = w_in
                    win_thr[q] = thr
                    pend[n_pend] = q
                    n_pend += 1
            if cand[q] < s_min:
                s_min = cand[q]
        if n_pend > 0:
            s_bound = min(s_bound, s_min)
            if clock == CLOCK_ARCLENGTH:
                speed_rates(r0, Tr, Vr, cs, A, B, alpha)
            while n_pend > 0:
                p_best = 0
                for p in range(1, n_pend):
                    if win_in[pend[p]] < win_in[pend[p_best]]:
                        p_best = p
                q = pend[p_best]
                if win_in[q] > s_bound + 2.0 * max(1e-12, 1e-13 * s_bound):
                    break  # this window and the later ones open after the step ends
                n_pend -= 1
                pend[p_best] = pend[n_pend]
                direction = -1.0 if Vr[q] else 1.0
                win_out[q], win_forced[q] = window_end(q, win_in[q], Tr, Vr, cs, win_thr[q],
                                                       direction, cs[q, CASE_EPS], A, B, alpha)
                cand[q], s_stop = hazard_represent(
                    hz[q], q, clock, Tr, Vr, cs, r0, win_thr[q], direction, cs[q, CASE_EPS],
                    A, B, alpha, win_in[q], win_out[q], win_forced[q], lev[q] - lam[q],
                    s_bound)
                win_out[q] = hz[q, HZ_S_OUT]
                if cand[q] < s_min:
                    s_min = cand[q]
                if s_stop < s_brk:
                    s_brk = s_stop
                s_bound = min(s_bound, cand[q], s_stop)
            for p in range(n_pend):
                win_in[pend[p]] = INF  # not represented: its window opens after the step
        s_event = min(s_min, s_rack)
        step = s_event
        switching = True
        if s_brk < s_event:
            step = s_brk
            switching = False
        if t_now + step > t_stop:
            step = t_stop - t_now
            switching = False
        if sample_dt > 0.0:
            # Stop short of the step if the samples it spans do not fit.
            step, cut = step_within_sample_room(r, t_now, step, t0, sample_dt, counts, sm_x,
                                                sm_count)
            if cut:
                switching = False
        inclusive = (not switching) and t_now + step >= t_end
        if not _record_samples(r, t_now, t_now + step, inclusive, Tr, Vr, A, B, alpha, cs, t0,
                               sample_dt, counts, sm_x, sm_v, sm_count):
            counts[r, CNT_STATUS] = BUFFER_FULL
        # Accumulate the integrated hazard over the part of each window this step covers.
        if clock != CLOCK_DISTANCE:
            for q in range(N):
                if cs[q, CASE_EPS] > 0.0 and win_in[q] < step:
                    lam[q] += hazard_cum(hz[q], min(win_out[q], step))
        # Advance the continuous state in closed form.
        for q in range(N):
            Tr[q] = _case_temp(cs, q, Tr[q], Vr[q], A, B, alpha, step)
        xr[N] = m_pressure(A, B, alpha, step)
        if has_rack:
            clock_state[r, CLK_TIMER] += step
        if switching:
            clock_state[r, CLK_T] = t_now + step
        else:
            clock_state[r, CLK_T] = t_stop if step == t_stop - t_now else t_now + step
            if counts[r, CNT_STATUS] == BUFFER_FULL:
                return
            continue
        if step == 0.0:
            zero_steps += 1
            if zero_steps > MAX_ZERO_STEPS_PER_CASE * N + 4:
                counts[r, CNT_STATUS] = ZENO
                return
        else:
            zero_steps = 0
        tol = max(TIE_ATOL, TIE_RTOL * s_event)
        t_ev = clock_state[r, CLK_T]
        if has_rack and s_rack - s_event <= tol:
            # The rack first: a stage change leaves x as it is and restarts the timer.
            counts[r, CNT_STAGES] += rack_dir
            clock_state[r, CLK_TIMER] = 0.0
            counts[r, CNT_J] += 1
            if record_events:
                record_event(r, t_ev, counts[r, CNT_J], RACK_CASE, 1 if rack_dir > 0 else 0,
                             counts[r, CNT_STAGES], Tr, xr[N], record_states, ev_real, ev_int,
                             ev_count)
        for q in range(N):
            if cand[q] - s_event <= tol:
                if lockout and not Vr[q]:
                    if not forced[q] and not lock_is_free(
                            t_ev, lock_free_time(q, clock_state[r], counts[r], rem_level)):
                        wait[q] = 1.0  # its cut-in while locked out (no jump): it waits
                        continue
                    wait[q] = 0.0
                    forced[q] = False
                    lock_record_opening(q, t_ev, clock_state[r], counts[r])
                Vr[q] = 1 - Vr[q]
                msum += cs[q, CASE_M] if Vr[q] else -cs[q, CASE_M]
                counts[r, CNT_J] += 1
                lam[q] = 0.0
                if dither and not Vr[q]:  # a cut-out: the next cycle's band offset
                    band[q] = rem_level * (2.0 * uniform01(rng[r]) - 1.0)
                lev[q] = _new_level(clock, METHOD_EXACT, cs[q, CASE_EPS], rng[r])
                if record_events:
                    record_event(r, t_ev, counts[r, CNT_J], q, Vr[q], counts[r, CNT_STAGES], Tr,
                                 xr[N], record_states, ev_real, ev_int, ev_count)
        if msum < 0.0:  # rounding of the running sum when all valves close
            msum = 0.0
    if clock_state[r, CLK_T] >= t_end:
        counts[r, CNT_STATUS] = FINISHED


@njit(cache=True, nogil=True, no_cfunc_wrapper=True)
def run_one_sampled(r, t_stop, times, options, cs, stages, control, x, valve, clock_state,
                    counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count):
    """The paper's sampled implementation: the exact flow is sampled every dt seconds, the
    intensity is integrated sample by sample (right-point rule) and a valve switches at the
    first sample where the integral exceeds its exponential target. Plants without a rack
    only (the driver rejects a rack)."""
    t0 = times[RUN_T0]
    t_end = times[RUN_T_END]
    dt = times[RUN_DT]
    sample_dt = times[RUN_SAMPLE_DT]
    clock = options[OPT_CLOCK]
    record_events = options[OPT_RECORD_EVENTS] != 0
    record_states = options[OPT_RECORD_STATES] != 0
    alpha = stages[0, STAGE_ALPHA]
    beta = stages[0, STAGE_BETA]
    N = valve.shape[1]
    xr = x[r]
    Tr = xr[:N]
    Vr = valve[r]
    lev = noise[r, NOISE_LEV]
    lam = noise[r, NOISE_LAM]
    aux = noise[r, NOISE_AUX]
    Tprev = np.empty(N)
    ev_cap = ev_real.shape[1]
    msum = 0.0
    for q in range(N):
        if Vr[q]:
            msum += cs[q, CASE_M]
    while clock_state[r, CLK_T] < t_stop:
        if record_events and ev_count[r] + N > ev_cap:
            counts[r, CNT_STATUS] = BUFFER_FULL
            return
        t_now = clock_state[r, CLK_T]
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
        A, B = mode_coeffs(xr[N], alpha, beta + msum)
        if sample_dt > 0.0:
            room = sm_x.shape[1] - sm_count[r]
            if samples_before(r, t_now + step, t0, sample_dt, counts) > room:
                counts[r, CNT_STATUS] = BUFFER_FULL
                return
        inclusive = t_now + step >= t_end
        _record_samples(r, t_now, t_now + step, inclusive, Tr, Vr, A, B, alpha, cs, t0,
                        sample_dt, counts, sm_x, sm_v, sm_count)
        P_old = xr[N]
        for q in range(N):
            Tprev[q] = Tr[q]
            Tr[q] = _case_temp(cs, q, Tr[q], Vr[q], A, B, alpha, step)
        xr[N] = m_pressure(A, B, alpha, step)
        clock_state[r, CLK_T] = t_now + step
        if clock_state[r, CLK_T] < t_next and clock_state[r, CLK_T] < t_end:
            continue  # a chunk boundary inside a step: no sample point here
        dist = 0.0
        if clock == CLOCK_ARCLENGTH:
            dist = (xr[N] - P_old) ** 2
            for q in range(N):
                dist += (Tr[q] - Tprev[q]) ** 2
            dist = math.sqrt(dist)
        for q in range(N):
            direction = -1.0 if Vr[q] else 1.0
            thr = cs[q, CASE_TL] if Vr[q] else cs[q, CASE_TU]
            u = direction * (Tr[q] - thr)
            e = cs[q, CASE_EPS]
            fire = False
            if e == 0.0:
                fire = u >= 0.0
            elif u >= e:
                fire = True
            elif u >= -e:
                h = 1.0 / (e - u)
                if clock == CLOCK_TIME:
                    lam[q] += h * step
                elif clock == CLOCK_ARCLENGTH:
                    lam[q] += h * dist
                else:
                    if u > aux[q]:
                        lam[q] += h * (u - max(aux[q], -e))
                        aux[q] = u
                fire = lam[q] >= lev[q]
            if fire:
                Vr[q] = 1 - Vr[q]
                msum += cs[q, CASE_M] if Vr[q] else -cs[q, CASE_M]
                counts[r, CNT_J] += 1
                lam[q] = 0.0
                aux[q] = -INF
                lev[q] = _new_level(clock, METHOD_SAMPLED, e, rng[r])
                if record_events:
                    record_event(r, clock_state[r, CLK_T], counts[r, CNT_J], q, Vr[q], 0, Tr,
                                 xr[N], record_states, ev_real, ev_int, ev_count)
        if msum < 0.0:
            msum = 0.0
    if clock_state[r, CLK_T] >= t_end:
        counts[r, CNT_STATUS] = FINISHED


def run_ensemble(t_stop, times, options, cs, stages, control, x, valve, clock_state, counts,
                 noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count, threads=None):
    """Advance every running trajectory to t_stop (s) (arrays: :mod:`refsync.kernels.layout`),
    on ``threads`` threads (default numba's setting; :mod:`refsync.kernels.threads`). Plain
    Python: a compiled ``prange`` wrapper recompiles the whole kernel (docs/performance.md,
    "Cold start")."""
    status = counts[:, CNT_STATUS]
    rows = np.nonzero((status != FINISHED) & (status != ZENO))[0]
    status[rows] = RUNNING
    run_one = run_one_exact if options[OPT_METHOD] == METHOD_EXACT else run_one_sampled
    args = (float(t_stop), times, options, cs, stages, control, x, valve, clock_state, counts,
            noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count)
    for_each_trajectory(lambda r: run_one(r, *args), rows, threads)


@njit(cache=True, no_cfunc_wrapper=True)
def init_levels(method, clock, cs, x, valve, noise, rng):
    """Draw the noise of each trajectory's initially active facets, in case order. A start
    inside a neighbourhood (u0 > -eps) has survived to u0: the integral of h starts there, so
    the distance clock's offset is uniform on [u0, eps] (one draw either way)."""
    n, N = valve.shape
    for r in range(n):
        for q in range(N):
            direction = -1.0 if valve[r, q] else 1.0
            thr = (cs[q, CASE_TL] if valve[r, q] else cs[q, CASE_TU]) + noise[r, NOISE_BAND, q]
            eq = cs[q, CASE_EPS]
            lo = max(direction * (x[r, q] - thr), -eq)
            if clock == CLOCK_DISTANCE and method == METHOD_EXACT:
                noise[r, NOISE_LEV, q] = lo + (eq - lo) * uniform01(rng[r])
            else:
                noise[r, NOISE_LEV, q] = exponential(rng[r])
            noise[r, NOISE_AUX, q] = lo if eq > 0.0 else -INF


@njit(cache=True, no_cfunc_wrapper=True)
def init_remedy(control, noise, rng):
    """Dither: draw each trajectory's first band offsets (cases in order), before the noise
    draws of :func:`init_levels`. Other remedies draw nothing."""
    if control[CTRL_REMEDY] != REM_DITHER:
        return
    n, _, N = noise.shape
    for r in range(n):
        for q in range(N):
            noise[r, NOISE_BAND, q] = control[CTRL_REM_LEVEL] * (2.0 * uniform01(rng[r]) - 1.0)
