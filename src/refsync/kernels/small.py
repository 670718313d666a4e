"""The small-N kernel: exact simulation of plants with a few display cases (N = 2 in the
paper) by a plain scan over the cases at every switching event.

It runs the same hybrid system, noise and event rules as the event-queue kernel
(:func:`refsync.kernels.queue.run_one_queue`) and the dense kernel
(:func:`refsync.kernels.ensemble.run_one_exact`) for the exact method with the distance clock
(any eps, including 0 and per-case values; with eps = 0 for every case, any clock), on plants
without a compressor rack and without a remedy, and gives their events up to rounding
(``tests/test_kernel_small.py``). :func:`refsync.simulate` chooses it for N up to
``refsync.simulation.SMALL_MAX_CASES``; the others take the event-queue or dense kernel.

Why a third kernel: at N = 2 the event queue's machinery (two heaps, pressure-band lower
bounds with a ``log1p`` each, band resets, pressure accumulators, counters) costs more than it
saves; a scan over two cases needs none of it (``docs/performance.md``, "Against a plain C
loop"). Per switching event:

* **Closed valves** switch at a time that does not depend on P: the crossing of the closed
  flow (closed form, :func:`closed_cross_up_inv`) is computed once, when the valve closes (or
  at the start of a call), and kept relative to the valve's stored state. Their temperature
  is evaluated only when needed (a recorded state, a sample, the end of the call).
* **Open valves** are advanced to every event (their flow depends on P) and their crossing
  is found again in every mode by Halley steps on the closed-form flow (:func:`halley_lazy`)
  from the crossing found in the previous mode, or at an opening from the crossing found at
  the previous opening in the same mode, shifted by the change of the transient-free
  crossing; the crossing of the flow with P frozen at the end of its way that cools fastest
  bounds it from below (comparison principle) and, where a closed valve's switching is due
  before that bound (beyond the tie tolerance), stands in for it. The other end of the
  frozen-pressure bracket is computed only where a step needs it (under 1 % of the calls on
  the presets), and :func:`refsync.kernels.flows.open_cross` decides where it is not finite.
* The flow helpers called per event (:func:`open_eval`, :func:`frozen_cross_inv`,
  :func:`halley_lazy`, ...) are inlined versions (numba's ``forceinline``: LLVM's
  ``alwaysinline``) of
  :mod:`refsync.kernels.flows`' own functions with the per-case reciprocals 1/k, 1/a,
  1/(alpha - k) and b/a computed once per call, one division per Halley step and log1p as
  one log (:func:`fast_log1p`): divisions were the longest links of the per-event chain. They
  round differently from flows.py by an ulp or two and are as accurate
  (``tests/test_small_flows.py``). flows.py's own functions, inlined (:func:`_inlined`), stay
  importable from here for the other kernels built on this one.
* The next switching is the least of the N times; the cases within the tie tolerance
  (``TIE_RTOL`` relative, at least ``TIE_ATOL`` s) switch at that instant, one jump each, in
  case order, each followed by its one draw (:func:`refsync.kernels.ensemble._new_level`).
* **Time** is a compensated sum (``t + tc``) as in the event-queue kernel, so that a closed
  valve's age is the sum of the steps since it was stored.

Buffers (a stop before an instant when fewer than N event slots are left, or when the samples
of the step do not fit), resumption across calls, sample recording and Zeno detection follow
the dense kernel.
"""
import math
import types

import numpy as np
from numba import njit

from .callee import callee
from . import flows

from .ensemble import (BUFFER_FULL, CLOCK_DISTANCE, FINISHED, MAX_ZERO_STEPS_PER_CASE,
                       METHOD_EXACT, RUNNING, TIE_ATOL, TIE_RTOL, ZENO, _new_level,
                       record_event, samples_before,
                       step_within_sample_room)
from .flows import open_cross
from .layout import (CASE_A, CASE_B, CASE_EPS, CASE_F, CASE_G, CASE_K, CASE_M, CASE_TL,
                     CASE_TU, CLK_T, CNT_J, CNT_KSAMPLE, CNT_STATUS, NOISE_LEV,
                     OPT_FOLD, OPT_RECORD_EVENTS, OPT_RECORD_STATES, RUN_SAMPLE_DT, RUN_T0,
                     RUN_T_END, STAGE_ALPHA, STAGE_BETA)
from .summaries import fold_event, fold_room
from .threads import for_each_trajectory

INF = math.inf


def _inlined(module, names):
    """The numba functions ``names`` of ``module`` (and their calls among themselves) compiled
    once more to be inlined where this kernel calls them (numba's ``forceinline``, LLVM's
    ``alwaysinline``): the same source and the same arithmetic, without a function call per
    flow evaluation. Left to LLVM's own cost model the calls stay (they cost 12 % of the
    kernel's time on the paper preset: docs/performance.md, "Against a plain C loop"; 6 % with no
    helper inlined in one pair of runs of the fourth session). ``forceinline`` rather than numba's own
    ``inline="always"``: that one copies the callee's IR into every call site and types and
    lowers each copy anew; it made the cold compile of this kernel about 10 s longer and of
    the time-clock kernel about 40 s longer, for the same speed (docs/performance.md, "Issue
    12: where the targets stand (fourth session ...)")."""
    scope = dict(vars(module))
    for name in names:
        py = getattr(module, name)
        py = getattr(py, "py_func", py)  # the plain function under NUMBA_DISABLE_JIT
        scope[name] = callee(forceinline=True)(types.FunctionType(py.__code__, scope, name,
                                                                  py.__defaults__, py.__closure__))
    return [scope[name] for name in names]


(closed_cross_up, open_cross_guess, open_state, temp_closed, frozen_cross) = _inlined(flows, (
    "closed_cross_up", "open_cross_guess", "open_state", "temp_closed", "frozen_cross",
    "_newton_bracketed", "phi"))[:5]
# A lower bound on an open valve's crossing is lowered by this much (absolute s, and relative)
# so that rounding in it never hides a switching (as kernels/queue.py's bounds).
LB_ABS = 1e-9
LB_REL = 1e-12
# Rows of run_one_small's per-case work block.
(W_LV, W_TREF, W_TREF_T, W_CREF, W_SCR, W_SX, W_TX, W_XS, W_INV_A, W_TSAT, W_INV_K,
 W_INV_R) = range(12)
W_ROWS = 12


@callee(cache=True)
def _closed_temp(cs, q, Tref, d):
    """Temperature (degrees C) of closed case q d seconds after its stored state Tref."""
    return temp_closed(Tref, cs[q, CASE_A], cs[q, CASE_B], d)


@callee(cache=True)
def _open_temp(cs, q, T, Pinf, dP, alpha, s):
    """Temperature (degrees C) of open case q s seconds into the mode (Pinf, dP, alpha), from
    T now."""
    return open_state(T, cs[q, CASE_K], cs[q, CASE_G], cs[q, CASE_F], Pinf, dP, alpha, s)[0]


# ---------------------------------------------------------------------------------------------
# The flows of the per-event loop with the per-case constants' reciprocals precomputed.
#
# A dependent division costs about 9 ns on the development machine (AMD EPYC under KVM; a C
# loop of dependent divsd against one of multiply-adds, 2 ns), and in a perf profile of the
# kernel about 30 % of the compiled code's samples fell just after divisions: -E/k and
# (E_k - E_a)/(alpha - k) in every flow evaluation, five in every Halley step, two in every
# frozen-pressure crossing. Here 1/k, 1/a, 1/(alpha - k) and b/a are computed once per call,
# the Halley step takes one division, and log1p is one log plus a correction. Each
# replacement rounds differently from kernels/flows.py by at most an ulp or two (x * (1/k)
# against x / k: at most 1.5 ulp), so the events equal the event-queue and dense kernels' to
# rounding as before (tests/test_kernel_small.py); the accuracy arguments are at each
# function, and tests/test_small_flows.py checks each against kernels/flows.py, mpmath and
# brentq.


@callee(forceinline=True)
def fast_log1p(u):
    """log(1 + u) for finite u > -1 from one ``log``. With w = fl(1 + u) and
    e = u - (w - 1): for |u| <= 1 this is Fast2Sum (w - 1 is exact by Sterbenz, w in
    [0.5, 2]), so e is exactly the rounding error (1 + u) - w, and log(1 + u) = log(w) +
    log1p(e / w) = log(w) + e / w to within (e / w)^2 / 2 < 1e-32 (|e / w| < 2^-52): the
    error is log's (below one ulp of the result, also near w = 1, where log's argument is
    exact) plus two roundings. For u > 1, |e / w| < 2^-53 against log(w) > log 2: below an ulp
    either way. As accurate as ``math.log1p`` (tests/test_small_flows.py: within two ulps of
    mpmath), with a quarter less latency on glibc (24 against 32 ns in a dependent C loop on
    the development machine). The correction comes before the call so that its division
    overlaps the log."""
    w = 1.0 + u
    corr = (u - (w - 1.0)) / w
    return math.log(w) + corr


@callee(forceinline=True)
def closed_cross_up_inv(T0, a, inv_a, Tsat, L):
    """:func:`refsync.kernels.flows.closed_cross_up` with 1/a and b/a (``Tsat``, degrees C)
    given: the first s >= 0 with T(s) >= L (inf if never)."""
    if T0 >= L:
        return 0.0
    if Tsat <= L:
        return INF
    return fast_log1p((L - T0) / (Tsat - L)) * inv_a


@callee(forceinline=True)
def closed_temp_inv(T0, a, Tsat, s):
    """Closed-valve temperature s seconds after T0: T0 + expm1(-a s) (T0 - b/a), the closed
    form of :func:`refsync.kernels.flows.temp_closed` with one transcendental call and no
    division (the same error bound: a few ulps of max(|T0|, |b/a|))."""
    return T0 + math.expm1(-a * s) * (T0 - Tsat)


@callee(forceinline=True)
def open_eval(T0, k, g, f, Pinf, dP, alpha, inv_k, inv_r, far, s):
    """(T(s), P(s)) of the open-valve flow: :func:`refsync.kernels.flows.open_state` with
    1/k (``inv_k``) and 1/(alpha - k) (``inv_r``) given; ``far`` says |alpha - k| >=
    max(alpha, |k|) / 2 (elsewhere open_state's own branches)."""
    if not far:
        return open_state(T0, k, g, f, Pinf, dP, alpha, s)
    x = k * s
    if abs(x) < 1e-9:
        em1 = -x * (1.0 - 0.5 * x)
        phik = s * (1.0 - 0.5 * x)
    else:
        em1 = math.expm1(-x)
        phik = -em1 * inv_k
    ea = math.expm1(-alpha * s)
    ps = (em1 - ea) * inv_r
    T = T0 * (1.0 + em1) + (g * Pinf + f) * phik + g * dP * ps
    return T, Pinf + dP * (1.0 + ea)


@callee(forceinline=True)
def frozen_cross_inv(T0, k, inv_k, forcing, L, direction):
    """:func:`refsync.kernels.flows.frozen_cross` with 1/k given (one division)."""
    gap = L - T0
    if not direction * gap > 0.0:
        return 0.0
    c = forcing - k * T0
    if not direction * c > 0.0:
        return INF
    y = gap / c
    ky = k * y
    if ky >= 1.0:
        return INF
    if ky == 0.0:
        return y
    return -fast_log1p(-ky) * inv_k


# Called, not inlined: halley_lazy needs it in under 1 % of its calls, and as a function of its
# own it compiles apart from the kernel (kernels/ahead.py).
@callee(cache=True)
def halley_bracketed(T0, k, g, f, Pinf, dP, alpha, L, direction, lo, hi, guess, inv_k,
                     inv_r, far):
    """:func:`refsync.kernels.flows._newton_bracketed` with one division per step: the Halley
    step nr / (1 - nr T2 / (2 T1)) (nr = D / D1) is D D1 / (D1^2 - D direction T2 / 2), the
    test den > 1/2 is D1^2 - D direction T2 / 2 > D1^2 / 2, and the stopping rule
    |T2^2 / (4 T1^2) - T3 / (6 T1)| |step|^3 <= 1e-16 (1 + s) is multiplied through by T1^2
    (> 0 where it is tested). The same iterates up to rounding, the same bracket safeguards."""
    if not hi > lo:
        return hi
    x = guess
    if not (lo < x < hi) and k > 0.0 and k != alpha:
        Tinf = (g * Pinf + f) * inv_k
        A = T0 - Tinf + g * dP * inv_r
        q = A / (L - Tinf)
        if q > 1.0:
            x = math.log(q) * inv_k
    if not (lo < x < hi):
        x = 0.5 * (lo + hi)
    for _ in range(100):
        T, P = open_eval(T0, k, g, f, Pinf, dP, alpha, inv_k, inv_r, far, x)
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
            sq = D1 * D1
            den = sq - 0.5 * D * direction * T2
            step = D * D1 / den if den > 0.5 * sq else D / D1
            a_step = abs(step)
            C = abs(0.25 * T2 * T2 - T3 * T1 * (1.0 / 6.0))
            if a_step <= 1e-3 * (1.0 + x) and C * (a_step * a_step * a_step) <= \
                    1e-16 * (1.0 + x) * sq:
                return min(max(x - step, lo), hi)
            if lo < x - step < hi:
                xn = x - step
        x = xn
    return hi


@callee(forceinline=True)
def halley_lazy(T0, k, g, f, Pinf, dP, alpha, L, direction, lo, slow_forcing, guess, inv_k,
                inv_r, far):
    """The first crossing of L by the open flow (direction*(T(s) - L) >= 0), as
    :func:`refsync.kernels.flows.open_cross_guess` from a guess (s), given the crossing
    ``lo`` of the fast frozen-pressure flow (finite), but with the slow frozen flow's crossing
    (the upper end of the bracket, a ``log``) computed only where it is needed.

    With D(s) = direction*(T(s) - L) (D(0) < 0) and at most one critical point of T, D has at
    most two zeros, the first, z, where D rises through 0. So a point x with D(x) > 0 bounds z
    from above (hi = x); once some hi is known, every x < hi with D(x) < 0 lies below z (one
    zero in (0, hi)); and before that, a point with D(x) < 0 and D'(x) > 0 lies below z (past
    the second zero D falls; where T first rises, D' < 0 too). Halley steps from the guess
    (:func:`halley_bracketed`'s) keep to these certified bounds; where they cannot (a point
    that cannot be placed, a step that leaves the bounds with no finite upper bound), the slow
    frozen crossing is computed and :func:`halley_bracketed` finishes on the full bracket
    (the general search where it is not finite). A guess at or below ``lo`` starts at ``lo``.
    On the paper and physical presets the slow crossing is needed in under 1 % of the calls.
    """
    hi = INF
    x = guess
    if -INF < x <= lo:
        x = lo  # a guess below the lower bound: the crossing is likely close above it
    if lo <= x < INF:
        for _ in range(4):
            T, P = open_eval(T0, k, g, f, Pinf, dP, alpha, inv_k, inv_r, far, x)
            D = direction * (T - L)
            T1 = -k * T + g * P + f
            D1 = direction * T1
            if D > 0.0:
                hi = x
            elif D < 0.0:
                if hi == INF and not D1 > 0.0:
                    break  # x cannot be placed against the crossing
                lo = x
            else:
                return x
            if hi < INF and hi - lo <= 4e-16 * hi:
                return hi
            if not D1 > 0.0:
                break  # bisection needs the full bracket
            P1 = -alpha * (P - Pinf)
            T2 = -k * T1 + g * P1
            T3 = -k * T2 - alpha * g * P1
            sq = D1 * D1
            den = sq - 0.5 * D * direction * T2
            step = D * D1 / den if den > 0.5 * sq else D / D1
            a_step = abs(step)
            C = abs(0.25 * T2 * T2 - T3 * T1 * (1.0 / 6.0))
            if a_step <= 1e-3 * (1.0 + x) and C * (a_step * a_step * a_step) <= \
                    1e-16 * (1.0 + x) * sq:
                return min(max(x - step, lo), hi)
            xn = x - step
            if not (lo < xn < hi):
                break
            x = xn
    s_slow = frozen_cross_inv(T0, k, inv_k, slow_forcing, L, direction)
    if s_slow == INF:
        return open_cross(T0, k, g, f, Pinf, dP, alpha, L, direction, 0.0)
    return halley_bracketed(T0, k, g, f, Pinf, dP, alpha, L, direction, lo, min(hi, s_slow),
                            x, inv_k, inv_r, far)


# Called, not inlined: the samples are written once per step that spans a sample time, and
# as a function of its own this loop compiles apart from the kernel, in another process on a
# first run (kernels/ahead.py; issue 12, item 3), which a helper LLVM inlines cannot.
@callee(cache=True)
def record_samples(r, t_now, step, inclusive, tc, Pinf, dP, alpha, times, cs, work, flags, Vr,
                   counts, sm_x, sm_v, sm_count):
    """Write the samples of :func:`run_one_small`'s trajectory r at the sample times in
    [t_now, t_now + step) (and t_now + step itself where ``inclusive``): s seconds into the
    mode (Pinf, dP, alpha: bar, bar, 1/s), open valves from ``work``'s T at t_now, closed ones
    lazily from their stored state (``work``'s rows, ``flags``' far row). Marks the trajectory
    BUFFER_FULL and stops where the sample buffer is full."""
    t0 = times[RUN_T0]
    sample_dt = times[RUN_SAMPLE_DT]
    N = Vr.shape[0]
    Tref = work[W_TREF]
    tref = work[W_TREF_T]
    cref = work[W_CREF]
    tsat = work[W_TSAT]
    inv_k = work[W_INV_K]
    inv_r = work[W_INV_R]
    far = flags[1]
    # How many sample times the step spans (and whether they fit), then case by case: the
    # per-case constants stay in registers over the samples (the arrays are arguments here,
    # which the compiler cannot prove apart from the sample buffer).
    k0 = counts[r, CNT_KSAMPLE]
    c0 = sm_count[r]
    room = sm_x.shape[1] - c0
    t_to = t_now + step
    n = 0
    while True:
        tau = t0 + (k0 + n) * sample_dt
        if tau > t_to or (tau == t_to and not inclusive):
            break
        if n >= room:
            counts[r, CNT_STATUS] = BUFFER_FULL
            break
        n += 1
    for q in range(N):
        T0 = Tref[q]
        if Vr[q]:
            k = cs[q, CASE_K]
            g = cs[q, CASE_G]
            f = cs[q, CASE_F]
            ik = inv_k[q]
            ir = inv_r[q]
            fq = far[q] != 0
            for j in range(n):
                s = (t0 + (k0 + j) * sample_dt) - t_now
                sm_x[r, c0 + j, q] = open_eval(T0, k, g, f, Pinf, dP, alpha, ik, ir, fq, s)[0]
        else:
            a = cs[q, CASE_A]
            ts = tsat[q]
            since = (t_now - tref[q]) + (tc - cref[q])
            for j in range(n):
                s = (t0 + (k0 + j) * sample_dt) - t_now
                sm_x[r, c0 + j, q] = closed_temp_inv(T0, a, ts, since + s)
        v = Vr[q]
        for j in range(n):
            sm_v[r, c0 + j, q] = v
    for j in range(n):
        s = (t0 + (k0 + j) * sample_dt) - t_now
        sm_x[r, c0 + j, N] = Pinf + dP * math.exp(-alpha * s)
    sm_count[r] = c0 + n
    counts[r, CNT_KSAMPLE] = k0 + n


# error_model="numpy": no zero-divisor check before each division of the inlined flows (a
# division by zero would be a bug either way; the results are the same).
@njit(cache=True, nogil=True, error_model="numpy", no_cfunc_wrapper=True)
def run_one_small(r, t_stop, times, options, cs, stages, control, x, valve, clock_state,
                  counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count, fold,
                  work, memory, flags):
    """Advance trajectory r to t_stop (arrays: :mod:`refsync.kernels.layout`; ``control`` is
    not read: no rack, no remedy). ``fold``: the streaming summaries' accumulators
    (:mod:`refsync.kernels.summaries`), into which each event is folded instead of recorded
    when ``options[OPT_FOLD]`` is set (P at the event, or its time without states), as in the
    event-queue kernel. ``work``, ``memory``, ``flags``: work space from the caller
    (:func:`small_work`; one set per concurrent call, its contents not read)."""
    t0 = times[RUN_T0]
    t_end = times[RUN_T_END]
    sample_dt = times[RUN_SAMPLE_DT]
    record_events = options[OPT_RECORD_EVENTS] != 0
    record_states = options[OPT_RECORD_STATES] != 0
    fold_events = options[OPT_FOLD] != 0
    alpha = stages[0, STAGE_ALPHA]
    beta = stages[0, STAGE_BETA]
    N = valve.shape[1]
    xr = x[r]
    Tr = xr[:N]
    Vr = valve[r]
    lev = noise[r, NOISE_LEV]
    ev_cap = ev_real.shape[1]
    t_now = clock_state[r, CLK_T]
    tc = 0.0                  # compensation: the clock is t_now + tc
    Pn = xr[N]

    # The per-case work arrays are rows of three blocks that the caller allocates
    # (:func:`small_work`): each np.empty / np.zeros / np.full signature compiled here would
    # be a compile of its own, about 0.05 CPU s, and the allocation's own code 0.2 s more
    # (issue 12, item 3).
    Lv = work[W_LV]           # level of the active facet, degrees C
    Tref = work[W_TREF]       # open: temperature at t_now; closed: at tref (degrees C)
    tref = work[W_TREF_T]     # closed: time of the stored state, s (and cref: its compensation)
    cref = work[W_CREF]
    scr = work[W_SCR]         # closed: crossing time relative to tref, s
    sx = work[W_SX]           # switching time relative to t_now, s
    tx = work[W_TX]           # open: the crossing found in the previous mode (absolute s)
    # At an opening, the crossing found at the case's previous opening with as many other
    # valves open (the same mode, for equal m), shifted by the change of the transient-free
    # crossing log(A / d) / k since then, starts the iteration (the transient-free crossing
    # alone is 50 % off; the previous opening in another mode 2 s off in a third of the
    # openings of the paper preset, one flow evaluation more). The shift is log(A / A') / k -
    # log(d / d') / k, from three terms of the series of log(1 + x) where |x| < 1/64 (error
    # below x^4 / 4 / k: a guess within 1e-4 s), else from one log.
    mem_s = memory[0]         # [q, other open valves]: crossing found then, s after it
    mem_A = memory[1]         # A = T0 - Tinf + g dP / (alpha - k) then (degrees C)
    mem_d = memory[2]         # d = L - Tinf then (degrees C)
    mem_iA = memory[3]        # 1 / A, 1 / d then
    mem_id = memory[4]
    fresh = flags[0]          # open: not looked at since its opening
    far = flags[1]            # |alpha - k| >= max(alpha, |k|) / 2
    rs = rng[r]
    xs = work[W_XS]           # states at the switching instant
    # Per-case constants of the flows (see "The flows of the per-event loop" above).
    inv_alpha = 1.0 / alpha  # s
    inv_a = work[W_INV_A]     # 1/a, s
    tsat = work[W_TSAT]       # b/a: where the closed flow tends, degrees C
    inv_k = work[W_INV_K]     # 1/k, s
    inv_r = work[W_INV_R]     # 1/(alpha - k), s
    for q in range(N):
        cref[q] = 0.0
        tx[q] = -INF
        fresh[q] = 0
        for p in range(N):
            mem_s[q, p] = -INF
    for q in range(N):
        a = cs[q, CASE_A]
        k = cs[q, CASE_K]
        inv_a[q] = 1.0 / a
        tsat[q] = cs[q, CASE_B] / a
        inv_k[q] = 1.0 / k
        inv_r[q] = 1.0 / (alpha - k)
        far[q] = abs(alpha - k) >= 0.5 * max(alpha, abs(k))
    msum = 0.0
    n_open = 0
    for q in range(N):
        e = cs[q, CASE_EPS]
        tref[q] = t_now
        Tref[q] = Tr[q]
        if Vr[q]:
            n_open += 1
            msum += cs[q, CASE_M]
            Lv[q] = cs[q, CASE_TL] - lev[q] if e > 0.0 else cs[q, CASE_TL]
        else:
            Lv[q] = cs[q, CASE_TU] + lev[q] if e > 0.0 else cs[q, CASE_TU]
            scr[q] = closed_cross_up_inv(Tr[q], cs[q, CASE_A], inv_a[q], tsat[q], Lv[q])

    zero_steps = 0
    while t_now < t_stop:
        if (record_events and ev_count[r] + N > ev_cap) or (fold_events and fold_room(r, fold) < N):
            counts[r, CNT_STATUS] = BUFFER_FULL
            break
        Pinf = (beta + msum) * inv_alpha
        dP = Pn - Pinf
        s_best = INF
        for q in range(N):
            if not Vr[q]:
                sx[q] = ((tref[q] - t_now) + (cref[q] - tc)) + scr[q]
                if sx[q] < s_best:
                    s_best = sx[q]
        for q in range(N):
            if not Vr[q]:
                continue
            kq = cs[q, CASE_K]
            gq = cs[q, CASE_G]
            fq = cs[q, CASE_F]
            ikq = inv_k[q]
            irq = inv_r[q]
            fq_far = far[q] != 0
            T0 = Tref[q]
            L = Lv[q]
            opening = fresh[q] != 0
            fresh[q] = 0
            A = 0.0
            d = 0.0
            if tx[q] == -INF:
                # The transient-free flow Tinf + A exp(-k s) crosses L at log(A / d) / k.
                Tinf = (gq * Pinf + fq) * ikq
                A = T0 - Tinf + gq * dP * irq
                d = L - Tinf
                ms = mem_s[q, n_open - 1]
                if ms > -INF:
                    xa = (A - mem_A[q, n_open - 1]) * mem_iA[q, n_open - 1]
                    xd = (d - mem_d[q, n_open - 1]) * mem_id[q, n_open - 1]
                    if abs(xa) < 0.015625 and abs(xd) < 0.015625:
                        guess = ms + ((xa - xd) - 0.5 * (xa * xa - xd * xd)
                                      + (xa * xa * xa - xd * xd * xd) * (1.0 / 3.0)) * ikq
                    else:
                        guess = ms + math.log((A * mem_iA[q, n_open - 1])
                                              * (mem_d[q, n_open - 1] / d)) * ikq
                elif A > d > 0.0:
                    guess = math.log(A / d) * ikq
                else:
                    guess = -INF
            else:
                # The crossing found in the previous mode is an excellent first guess.
                guess = tx[q] - (t_now + tc)
            # The open flow's crossing (flows.open_cross_guess, direction -1: cooling to L),
            # bracketed by the flows with P frozen at either end of its way (comparison
            # principle): P0 = P(0) cools fastest where g P0 <= g Pinf.
            if T0 <= L:
                s = 0.0
            else:
                P0 = Pinf + dP
                forcing0 = gq * P0 + fq
                forcing_inf = gq * Pinf + fq
                s_fast = frozen_cross_inv(T0, kq, ikq, min(forcing0, forcing_inf), L, -1.0)
                if s_best < INF and (not guess > -INF or guess >= s_best):
                    # A switching is due before the crossing is likely to come: the fast
                    # frozen flow's crossing bounds it from below; beyond the tie tolerance it
                    # need not be found.
                    lb = s_fast - (LB_ABS + LB_REL * s_fast)
                    if lb > s_best + max(TIE_ATOL, TIE_RTOL * s_best):
                        sx[q] = lb
                        continue
                if s_fast == INF:
                    s = INF  # even the fastest frozen flow never gets there
                else:
                    s = halley_lazy(T0, kq, gq, fq, Pinf, dP, alpha, L, -1.0, s_fast,
                                    max(forcing0, forcing_inf), guess, ikq, irq, fq_far)
            if opening and s < INF and A > 0.0 and d > 0.0:
                mem_s[q, n_open - 1] = s
                mem_A[q, n_open - 1] = A
                mem_d[q, n_open - 1] = d
                mem_iA[q, n_open - 1] = 1.0 / A
                mem_id[q, n_open - 1] = 1.0 / d
            tx[q] = t_now + (tc + s)
            sx[q] = s
            if s < s_best:
                s_best = s

        step = s_best
        switching = True
        if t_now + step > t_stop:
            step = t_stop - t_now
            switching = False
        if sample_dt > 0.0:
            # Stop short of the step if the samples it spans do not fit.
            step, cut = step_within_sample_room(r, t_now, step, t0, sample_dt, counts, sm_x,
                                                sm_count)
            if cut:
                switching = False
        tol = max(TIE_ATOL, TIE_RTOL * s_best)
        if switching and step == 0.0 and zero_steps + 1 > MAX_ZERO_STEPS_PER_CASE * N + 4:
            counts[r, CNT_STATUS] = ZENO
            break

        if sample_dt > 0.0 and t0 + counts[r, CNT_KSAMPLE] * sample_dt <= t_now + step:
            record_samples(r, t_now, step, (not switching) and t_now + step >= t_end, tc,
                           Pinf, dP, alpha, times, cs, work, flags, Vr, counts, sm_x, sm_v,
                           sm_count)

        # States at t_now + step: open valves always (their flow depends on P); closed ones
        # where recorded or switching. A valve switching at its own exact crossing is at its
        # level by construction, whether the event is recorded, folded or only counted: one
        # trajectory for all three, and the fold of a sweep chunk spends no flow evaluation on
        # the switching valve (it did: 15 % of a chunk's kernel, now 4 %). An open valve's flow gives P at the step too (the same closed
        # form, Pinf + dP (1 + expm1(-alpha s)), to an ulp): one exp less.
        P_step = 0.0
        have_P = False
        for q in range(N):
            exact = switching and sx[q] == step and step > 0.0
            if Vr[q]:
                if exact:
                    xs[q] = Lv[q]
                else:
                    xs[q], P_step = open_eval(Tref[q], cs[q, CASE_K], cs[q, CASE_G],
                                              cs[q, CASE_F], Pinf, dP, alpha, inv_k[q],
                                              inv_r[q], far[q] != 0, step)
                    have_P = True
                Tref[q] = xs[q]
            elif (record_states and record_events) or (switching and sx[q] - s_best <= tol):
                if exact:
                    xs[q] = Lv[q]
                else:
                    xs[q] = closed_temp_inv(Tref[q], cs[q, CASE_A], tsat[q],
                                            ((t_now - tref[q]) + (tc - cref[q])) + step)
        if step > 0.0:
            Pn = P_step if have_P else Pinf + dP * math.exp(-alpha * step)
        if not switching:
            t_new = t_stop if step == t_stop - t_now else t_now + step
            tc += step - (t_new - t_now)  # exact: t_new and t_now are close
            t_now = t_new
            if counts[r, CNT_STATUS] == BUFFER_FULL:
                break
            continue
        if step == 0.0:
            zero_steps += 1
        else:
            zero_steps = 0
        t_new = t_now + step
        bb = t_new - t_now
        tc += (t_now - (t_new - bb)) + (step - bb)  # TwoSum: the rounding error of t_new
        t_now = t_new

        # The switchings at this instant, in case order, one draw each.
        for q in range(N):
            if sx[q] - s_best > tol:
                continue
            v = 1 - Vr[q]
            Vr[q] = v
            msum += cs[q, CASE_M] if v else -cs[q, CASE_M]
            n_open += 1 if v else -1
            counts[r, CNT_J] += 1
            e = cs[q, CASE_EPS]
            U = _new_level(CLOCK_DISTANCE, METHOD_EXACT, e, rs)
            lev[q] = U
            Tref[q] = xs[q]
            if v:
                Lv[q] = cs[q, CASE_TL] - U if e > 0.0 else cs[q, CASE_TL]
                tx[q] = -INF
                fresh[q] = 1
            else:
                Lv[q] = cs[q, CASE_TU] + U if e > 0.0 else cs[q, CASE_TU]
                tref[q] = t_now
                cref[q] = tc
                scr[q] = closed_cross_up_inv(xs[q], cs[q, CASE_A], inv_a[q], tsat[q], Lv[q])
            if record_events:
                record_event(r, t_now, counts[r, CNT_J], q, v, 0, xs, Pn, record_states,
                             ev_real, ev_int, ev_count)
            elif fold_events:
                fold_event(r, t_now, q, v, Pn if record_states else t_now, fold)
        if msum < 0.0:  # rounding of the running sum when all valves close
            msum = 0.0

    # Write the lazily held closed states back at t_now.
    for q in range(N):
        if Vr[q]:
            Tr[q] = Tref[q]
        else:
            Tr[q] = closed_temp_inv(Tref[q], cs[q, CASE_A], tsat[q],
                                    (t_now - tref[q]) + (tc - cref[q]))
    xr[N] = Pn
    clock_state[r, CLK_T] = t_now
    if t_now >= t_end:
        counts[r, CNT_STATUS] = FINISHED


def run_ensemble_small(t_stop, times, options, cs, stages, control, x, valve, clock_state,
                       counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count, fold,
                       threads=None):
    """Advance every running trajectory to t_stop (s) with :func:`run_one_small`, on
    ``threads`` threads (default numba's setting; :mod:`refsync.kernels.threads`)."""
    status = counts[:, CNT_STATUS]
    rows = np.nonzero((status != FINISHED) & (status != ZENO))[0]
    status[rows] = RUNNING
    t_stop = float(t_stop)
    args = (t_stop, times, options, cs, stages, control, x, valve, clock_state, counts, noise,
            rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count, fold)
    N = valve.shape[1]
    for_each_trajectory(lambda r: run_one_small(r, *args, *small_work(N)), rows, threads)


def small_work(n_cases: int):
    """The work space of one :func:`run_one_small` call (numpy, not compiled): ``work``
    float64 [W_ROWS, N], ``memory`` float64 [5, N, N], ``flags`` int8 [2, N]."""
    return (np.empty((W_ROWS, n_cases)), np.empty((5, n_cases, n_cases)),
            np.empty((2, n_cases), dtype=np.int8))
