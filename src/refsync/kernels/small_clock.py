"""The small-N kernel of the ``time`` and ``arclength`` clocks: exact simulation of plants with
a few display cases (N = 2 in the paper) with switching noise integrated against time or arc
length, by a scan over the cases at every switching event and **thinning** of the hazard
(issue 12).

It runs the hybrid system, noise and event rules of :func:`refsync.kernels.small.run_one_small`
(ties, Zeno detection, samples, streaming summaries, resumption across calls: see there) for
the exact method with the time or arclength clock and eps > 0 for at least one case (a case
with eps = 0 switches on its threshold, as there), on plants without a compressor rack and
without a remedy. :func:`refsync.simulate` chooses it for N up to
``refsync.simulation.SMALL_MAX_CASES``. Its draws come from the trajectory's own stream
(:mod:`refsync.kernels.rng`), so a seed gives the same events every time, but not the same
draws as the event-queue or dense kernel: they agree in law, not event by event
(``tests/test_kernel_small_clock.py`` compares them statistically).

The noise (docs: MODEL.md section 3): on the eps-band of its active facet, case i switches at
the rate ``w(s) = c(s) / gap(s)``, ``gap = eps - u_i`` (degrees C), ``c = 1`` (time) or the
speed ``|dx/ds|`` in (T_1, ..., T_N, P) space (arclength); gap reaches 0 at the forced point
s_f (the band's far edge), where w has a pole. Three ways to a switching time:

* **Closed valve, time clock: closed-form inversion.** The closed flow does not involve P, so
  the switching time (:func:`refsync.kernels.hazard.closed_time_switch`, from an Exp(1)
  target drawn when the valve closes) is computed once and holds whatever the other cases do
  (as in the event-queue kernel); between calls the hazard integrated so far is written back
  (:func:`refsync.kernels.hazard.closed_time_lam`).
* **Open valve (time clock) and every valve (arclength): thinning** (Lewis and Shedler) against
  a dominating intensity with a closed-form inverse. On the mode's window [s_a, s_f] (s_a the
  entry into the band, or now if inside it; s_f its far edge, both by the bracketed crossing
  functions of :mod:`refsync.kernels.flows`), u_i rises at least at the rate m > 0 (a rigorous
  lower bound, :func:`_thinning_setup`), so gap(s) >= m (s_f - s), and c <= C (an upper bound
  of the speed over the window; 1 for time). Hence

      w(s) <= w_bar(s) = 1 / (rho (s_f - s)),   rho = m / C   (1/s),

  a Poisson process whose points in sigma = s_f - s are sigma' = sigma exp(-rho E), E ~ Exp(1)
  (the inverse of its integrated intensity (1 / rho) log(sigma / sigma')). Each point is kept
  with probability w / w_bar = c rho sigma / gap (a uniform draw), where the gap is evaluated
  from the forced state run back by sigma (no difference of nearly equal temperatures near
  the pole); the first kept point is the switching. m: in a mode ``T'(s) = exp(-k s) D(s)``
  with D monotone (``D' = -g alpha dP exp((k - alpha) s)``; a closed valve: D constant), so
  where T' has the facet's sign at both ends of the window it keeps it in between and
  ``|T'| >= min(1, e^{-k (s_f - s_a)}) min(|T'(s_a)|, |T'(s_f)| e^{k (s_f - s_a)})``; the same
  argument bounds every coordinate's rate from above (and |P'| decreases), which gives C.
  Both are widened by 1e-10 relative against rounding.
* **Fallback: the Chebyshev representation** of the integrated hazard
  (:func:`refsync.kernels.hazard.hazard_represent`, as the dense kernel) where no bound exists:
  T' changes sign on the window (an open valve that leaves the band and comes back), or the
  flow never reaches the forced point in this mode (it settles inside the band, or turns
  back).

**Restarts (memorylessness).** At every switching (any case: the mode changes) each
thinning or fallback case drops its pending candidate (or its target and the hazard
integrated so far) and starts again from now in the new mode, with a fresh draw. This is
exact: the switching of case i is the first point of a Poisson process of rate w_i in its
band, and given that it has had no point up to the stopping time t (the switching of
another case), its points after t form a Poisson process of rate w_i on (t, inf) independent
of the past; a new dominating process from t, or a new E ~ Exp(1) and a hazard integrated
from t, generates exactly that. The same argument lets a thinning case start its process at
the entry into its band (w = 0 before).

**Draw order and resumption.** Every draw of a thinning or fallback case is made at a point of
time: the start of its process (s_a: the first E), each candidate (its uniform and, when it
is rejected, the next E). These points are taken in the order of their times across cases
(ties in case order), and only as far as the step reaches (the earliest known switching, or
the call's end): so the draws, hence the events, do not depend on how a run is cut into calls
(to rounding). A pending candidate (forced point, sigma, rho) is kept in the noise rows
NOISE_THIN* (:mod:`refsync.kernels.layout`) between calls; a case whose process has not
started yet starts it from the state at the next call's start, at the same s_a.

Cost per event (paper preset, time clock): the closed valves' closed form, and per open valve
its two band crossings, one draw of E and about one candidate (near the forced point a
candidate is kept with probability about m / u'(s_f), close to 1 on a short window). Counted
on ``refsync bench --preset paper --epsilon 0.1 --n 100 --t-end 1e6``: 1.01 candidates per
thinned switching under the time clock, 1.05 under arclength (1.4 windows set up per event).
"""
import math

import numpy as np
from numba import njit

from .callee import callee
from . import flows
from .ensemble import (BUFFER_FULL, FINISHED, MAX_ZERO_STEPS_PER_CASE, RUNNING, TIE_ATOL,
                       TIE_RTOL, ZENO, record_event, step_within_sample_room)
from .hazard import (CLOCK_ARCLENGTH, CLOCK_TIME, HZ_COLS, HZ_S_OUT, closed_time_lam,
                     closed_time_switch, hazard_cum, hazard_represent, window_end,
                     window_entry)
from .layout import (CASE_A, CASE_B, CASE_EPS, CASE_F, CASE_G, CASE_K, CASE_M, CASE_TL,
                     CASE_TU, CLK_T, CNT_J, CNT_KSAMPLE, CNT_STATUS, NOISE_LAM, NOISE_LEV,
                     NOISE_THIN, NOISE_THIN_RHO, NOISE_THIN_SF, NOISE_THIN_SIG, OPT_CLOCK,
                     OPT_FOLD, OPT_RECORD_EVENTS, OPT_RECORD_STATES, RUN_SAMPLE_DT, RUN_T0,
                     RUN_T_END, STAGE_ALPHA, STAGE_BETA)
from . import hazard, rng as rng_streams
from .small import LB_ABS, LB_REL, _inlined
from .summaries import fold_event, fold_room
from .threads import for_each_trajectory

INF = math.inf


@callee(cache=True)
def transient_free_cross(T0, k, g, f, Pinf, dP, alpha, L):
    """The open valve's crossing of L (s) with the pressure transient dropped:
    T(s) = Tinf + A exp(-k s) + B exp(-alpha s) without the B term; -inf where it has none.
    The starting point of the opening guess (as kernels/small.py's before issue 12's
    third session, which now shifts the previous opening's crossing without a log)."""
    if not (k > 0.0 and k != alpha):
        return -INF
    Tinf = (g * Pinf + f) / k
    q = (T0 - Tinf - g * dP / (k - alpha)) / (L - Tinf)
    return math.log(q) / k if q > 1.0 else -INF


(closed_cross_up, open_cross_guess, open_state, temp_closed, frozen_cross, phi, psi,
 _newton_bracketed) = _inlined(flows, ("closed_cross_up", "open_cross_guess", "open_state",
                                       "temp_closed", "frozen_cross", "phi", "psi",
                                       "_newton_bracketed"))
open_cross = flows.open_cross
# The speed of the arclength clock and the random draws, inlined as well: a call passes arrays
# (their reference counts) and costs more than the arithmetic.
clock_speed = _inlined(hazard, ("clock_speed", "_open_rate"))[0]
(uniform01, exponential) = _inlined(rng_streams, ("uniform01", "exponential", "next_u64"))[:2]

# How a case's switching is found while its valve keeps its value.
KIND_LEVEL = 0        # eps = 0: the threshold crossing (as kernels/small.py)
KIND_CLOSED_TIME = 1  # closed valve, time clock: the closed form
KIND_GENERAL = 2      # thinning (or its Chebyshev fallback)
# A thinning case's state (kept between calls in NOISE_THIN), and two states within a step.
TH_NONE, TH_PENDING, TH_ACCEPTED, TH_FALLBACK = 0, 1, 2, 3
TH_START, TH_START_FALLBACK = 4, 5  # its process starts at its draw point in this step
SETUP_SKIP, SETUP_THIN, SETUP_FALLBACK = 0, 1, 2
BOUND_RTOL = 1e-10  # the bounds m and C are widened by this (relative) against rounding
# A window on which u' varies more than this factor takes the fallback: near the forced point
# a candidate is kept with probability about m / u'(s_f), so a small share would cost many
# rejected candidates (thinning stays exact, only slow).
MIN_RATE_SHARE = 0.01


@callee(forceinline=True)
def case_kind(valve_q, eps_q, clock, a, b, T_u):
    """How case q's switching is found while its valve stays ``valve_q`` (KIND_*). The closed
    form needs a closed flow that crosses the band's far edge (b / a > T_u + eps)."""
    if eps_q == 0.0:
        return KIND_LEVEL
    if clock == CLOCK_TIME and not valve_q and a > 0.0 and b / a - T_u - eps_q > 0.0:
        return KIND_CLOSED_TIME
    return KIND_GENERAL


@callee(forceinline=True)
def _rate_bound(d_a, d_f, E, upper):
    """Bound of |T'| over a window of span s where T'(s) = exp(-rate s) D(s) with D monotone,
    from T' at its ends (d_a, d_f) and E = exp(rate span): the upper bound if ``upper``, else
    the lower one (0 where T' may change sign)."""
    Da = abs(d_a)
    Df = abs(d_f) * E
    if upper:
        return max(1.0, 1.0 / E) * max(Da, Df)
    if not d_a * d_f > 0.0:
        return 0.0
    return min(1.0, 1.0 / E) * min(Da, Df)


@callee(forceinline=True)
def _thinning_setup(q, clock, Tcur, Vr, cs, eps, Pinf, dP, alpha, limit, guess_f, lb_in, c_in,
                    c_f):
    """Case q's window in the mode, from now (relative s): (status, s_a, s_f, rho,
    exp(-alpha s_f)).

    status SETUP_SKIP: its band is entered after ``limit``, nothing to do in this step;
    SETUP_THIN: thinning on [s_a, s_f] with the dominating rate 1 / (rho (s_f - s)) (module
    docstring); SETUP_FALLBACK: no forced point in this mode, or no positive lower bound m of
    u' on the window (the Chebyshev fallback, from s_a). An open valve: ``guess_f`` a first
    guess of s_f (the one found in the previous mode; -inf for none), ``lb_in`` a lower bound
    of its entry (:func:`_entry_bound`). A closed valve: its entry and forced point ``c_in``,
    ``c_f`` (closed forms, computed when it closed: its flow does not involve P)."""
    open_ = Vr[q] != 0
    direction = -1.0 if open_ else 1.0
    thr = cs[q, CASE_TL] if open_ else cs[q, CASE_TU]
    L_in = thr - direction * eps
    L_f = thr + direction * eps
    T = Tcur[q]
    inside = direction * (T - L_in) >= 0.0
    if open_:
        k = cs[q, CASE_K]
        g = cs[q, CASE_G]
        f = cs[q, CASE_F]
        s_f = open_cross_guess(T, k, g, f, Pinf, dP, alpha, L_f, -1.0, guess_f)
        if s_f == -1.0:
            s_f = open_cross(T, k, g, f, Pinf, dP, alpha, L_f, -1.0, 0.0)
        Ef = math.exp(-alpha * s_f)
        P_f = Pinf + dP * Ef
        d_f = -k * L_f + g * P_f + f
        s_a = 0.0
        T_a = T
        if not inside:
            if s_f < INF:
                # The one crossing of the entry level in [lb_in, s_f] (the flow has at most one
                # critical point), from a first-order guess 2 eps before the forced point.
                s_in = _newton_bracketed(T, k, g, f, Pinf, dP, alpha, L_in, -1.0, lb_in, s_f,
                                         s_f - (L_f - L_in) / d_f)
            else:
                s_in = open_cross(T, k, g, f, Pinf, dP, alpha, L_in, -1.0, 0.0)
            if s_in > limit:
                return SETUP_SKIP, INF, INF, 0.0, 0.0
            s_a = s_in
            T_a = L_in
        if s_f == INF:
            return SETUP_FALLBACK, s_a, INF, 0.0, 0.0
        rate = k
        Ea = math.exp(-alpha * s_a)
        P_a = Pinf + dP * Ea
        d_a = -k * T_a + g * P_a + f
        scale = abs(k) * (abs(T_a) + abs(L_f)) + abs(g) * (abs(P_a) + abs(P_f)) + abs(f)
    else:
        a = cs[q, CASE_A]
        b = cs[q, CASE_B]
        s_a = 0.0 if inside else max(0.0, c_in)
        if s_a > limit:
            return SETUP_SKIP, INF, INF, 0.0, 0.0
        s_f = max(s_a, c_f)
        if s_f == INF:
            return SETUP_FALLBACK, s_a, INF, 0.0, 0.0
        T_a = T if inside else L_in
        rate = a
        d_a = -a * T_a + b
        d_f = -a * L_f + b
        scale = abs(a) * (abs(T_a) + abs(L_f)) + abs(b)
        Ea = math.exp(-alpha * s_a)
        Ef = math.exp(-alpha * s_f)
        P_a = Pinf + dP * Ea
        P_f = Pinf + dP * Ef
    span = s_f - s_a
    if not (direction * d_a > 0.0 and direction * d_f > 0.0):
        return SETUP_FALLBACK, s_a, s_f, 0.0, 0.0
    E_self = math.exp(rate * span)
    m = _rate_bound(d_a, d_f, E_self, False) * (1.0 - BOUND_RTOL) - 1e-15 * scale
    if not m > MIN_RATE_SHARE * max(abs(d_a), abs(d_f)):
        return SETUP_FALLBACK, s_a, s_f, 0.0, 0.0
    if clock != CLOCK_ARCLENGTH:
        return SETUP_THIN, s_a, s_f, m, Ef
    # The speed's upper bound C: |P'| = alpha |dP| exp(-alpha s) is largest at s_a; every
    # temperature's rate is exp(-rate s) times a monotone function (as above).
    acc = (alpha * dP * Ea) ** 2
    acc += _rate_bound(d_a, d_f, E_self, True) ** 2
    for p in range(Vr.shape[0]):
        if p == q:
            continue
        if Vr[p]:
            kp = cs[p, CASE_K]
            gp = cs[p, CASE_G]
            fp = cs[p, CASE_F]
            Tpa = open_state(Tcur[p], kp, gp, fp, Pinf, dP, alpha, s_a)[0]
            Tpf = open_state(Tcur[p], kp, gp, fp, Pinf, dP, alpha, s_f)[0]
            Mp = _rate_bound(-kp * Tpa + gp * P_a + fp, -kp * Tpf + gp * P_f + fp,
                             math.exp(kp * span), True)
        else:
            # dT/ds = (b - a T) exp(-a s): largest in magnitude at s_a (a > 0).
            ap = cs[p, CASE_A]
            Mp = abs(cs[p, CASE_B] - ap * Tcur[p]) * math.exp(-ap * s_a)
            if ap < 0.0:
                Mp *= math.exp(-ap * span)  # (then largest at s_f)
        acc += Mp * Mp
    C = math.sqrt(acc) * (1.0 + BOUND_RTOL) + 1e-300
    return SETUP_THIN, s_a, s_f, m / C, Ef


@callee(forceinline=True)
def _entry_bound(q, Tcur, Vr, cs, eps, Pn, Pinf, c_in):
    """A lower bound (relative s, >= 0) of case q's entry into the band of its active facet in
    this mode: 0 inside it; a closed valve's entry c_in (closed form); for an open valve the
    crossing of the flow with P frozen at the end of its way that cools fastest (comparison
    principle), lowered against rounding."""
    if not Vr[q]:
        return max(0.0, c_in)
    T = Tcur[q]
    L_in = cs[q, CASE_TL] + eps
    if T <= L_in:
        return 0.0
    g = cs[q, CASE_G]
    lb = frozen_cross(T, cs[q, CASE_K], min(g * Pn, g * Pinf) + cs[q, CASE_F], L_in, -1.0)
    return max(0.0, lb - (LB_ABS + LB_REL * lb))


@callee(forceinline=True)
def _accept_ratio(q, sig, s_f, dP_f, clock, Vr, cs, eps, rho, r0, Pinf, dP, alpha):
    """(w / w_bar, T): the probability of keeping case q's candidate sigma s before its forced
    point s_f (relative s; dP_f = P(s_f) - Pinf), and its temperature there (degrees C).

    The gap is the flow's displacement from the forced state (T_f, P(s_f)) run back by sigma:
    T - T_f = phi(k, -sigma) (g Pinf + f - k T_f) + g dP_f psi(k, alpha, -sigma) for an open
    valve, phi(a, -sigma) (b - a T_f) for a closed one: full relative accuracy as sigma -> 0.
    At sigma = 0 (or a gap rounded to 0) the candidate is the forced point: kept."""
    open_ = Vr[q] != 0
    direction = -1.0 if open_ else 1.0
    T_f = (cs[q, CASE_TL] if open_ else cs[q, CASE_TU]) + direction * eps
    if open_:
        k = cs[q, CASE_K]
        g = cs[q, CASE_G]
        dT = phi(k, -sig) * (g * Pinf + cs[q, CASE_F] - k * T_f) + g * dP_f * psi(k, alpha, -sig)
    else:
        a = cs[q, CASE_A]
        dT = phi(a, -sig) * (cs[q, CASE_B] - a * T_f)
    gap = -direction * dT
    T = T_f + dT
    if not (sig > 0.0 and gap > 0.0):
        return 1.0, T
    if gap >= 2.0 * eps:
        return 0.0, T  # before the band (rounding at its entry): w = 0
    c = 1.0
    if clock == CLOCK_ARCLENGTH:
        c = clock_speed(s_f - sig, r0, Vr, cs, Pinf, dP, alpha)
    return c * rho * sig / gap, T


@callee(cache=True)
def _fallback_candidate(row, q, clock, Tcur, Vr, cs, r0, eps, Pinf, dP, alpha, need, cap):
    """The Chebyshev fallback (as the dense kernel): (switching, stop, window start, end of the
    represented window) of case q in this mode, relative s, with ``need`` = E - lam still to
    integrate; nothing (inf) if its band is entered after ``cap``."""
    direction = -1.0 if Vr[q] else 1.0
    thr = cs[q, CASE_TL] if Vr[q] else cs[q, CASE_TU]
    w_in = window_entry(q, Tcur, Vr, cs, thr, direction, eps, Pinf, dP, alpha)
    if not w_in <= cap + 2.0 * max(1e-12, 1e-13 * cap):
        return INF, INF, INF, INF
    w_out, forced = window_end(q, w_in, Tcur, Vr, cs, thr, direction, eps, Pinf, dP, alpha)
    s_sw, s_stop = hazard_represent(row, q, clock, Tcur, Vr, cs, r0, thr, direction, eps, Pinf,
                                    dP, alpha, w_in, w_out, forced, need, cap)
    return s_sw, s_stop, w_in, row[HZ_S_OUT]


@callee(forceinline=True)
def _closed_temp(cs, q, Tref, d):
    """Temperature (degrees C) of closed case q d seconds after its stored state Tref."""
    return temp_closed(Tref, cs[q, CASE_A], cs[q, CASE_B], d)


@callee(forceinline=True)
def _open_temp(cs, q, T, Pinf, dP, alpha, s):
    """Temperature (degrees C) of open case q s seconds into the mode (Pinf, dP, alpha)."""
    return open_state(T, cs[q, CASE_K], cs[q, CASE_G], cs[q, CASE_F], Pinf, dP, alpha, s)[0]


@njit(cache=True, nogil=True, error_model="numpy", no_cfunc_wrapper=True)
def run_one_small_clock(r, t_stop, times, options, cs, stages, control, x, valve, clock_state,
                        counts, noise, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count,
                        fold):
    """Advance trajectory r to t_stop under the time or arclength clock (arrays:
    :mod:`refsync.kernels.layout`; ``control`` is not read: no rack, no remedy). ``fold``: the
    streaming summaries' accumulators, into which each event is folded instead of recorded
    when ``options[OPT_FOLD]`` is set (as in :func:`refsync.kernels.small.run_one_small`)."""
    t0 = times[RUN_T0]
    t_end = times[RUN_T_END]
    sample_dt = times[RUN_SAMPLE_DT]
    record_events = options[OPT_RECORD_EVENTS] != 0
    record_states = options[OPT_RECORD_STATES] != 0
    fold_events = options[OPT_FOLD] != 0
    clock = options[OPT_CLOCK]
    arc = clock == CLOCK_ARCLENGTH
    alpha = stages[0, STAGE_ALPHA]
    beta = stages[0, STAGE_BETA]
    N = valve.shape[1]
    xr = x[r]
    Tr = xr[:N]
    Vr = valve[r]
    lev = noise[r, NOISE_LEV]   # closed form and fallback: the Exp(1) target
    lam = noise[r, NOISE_LAM]   # and the hazard integrated so far
    rs = rng[r]
    ev_cap = ev_real.shape[1]
    t_now = clock_state[r, CLK_T]
    tc = 0.0                    # compensation: the clock is t_now + tc
    Pn = xr[N]

    kind = np.empty(N, dtype=np.int8)
    Lv = np.empty(N)            # KIND_LEVEL: the threshold of the active facet, degrees C
    Tref = np.empty(N)          # open: temperature at t_now; closed: at tref (degrees C)
    tref = np.empty(N)          # closed: time of the stored state, s (and cref: its compensation)
    cref = np.zeros(N)
    scr = np.empty(N)           # closed, level or closed form: switching relative to tref, s
    lamref = np.zeros(N)        # closed form: lam at tref
    sx = np.empty(N)            # switching time relative to t_now, s
    tx = np.full(N, -INF)       # open, level: the crossing found in the previous mode (abs. s)
    # Thinning (relative s): state, forced point, candidate's distance before it, rho, the
    # window's start (a process starting in this step), the next draw point, P(s_f) - Pinf.
    gst = np.zeros(N, dtype=np.int64)
    gsf = np.zeros(N)
    gsig = np.zeros(N)
    grho = np.zeros(N)
    gsa = np.zeros(N)
    gp = np.full(N, INF)
    gdpf = np.zeros(N)
    gT = np.empty(N)            # temperature at the candidate kept in this step
    gnew = np.zeros(N, dtype=np.int8)
    gtxf = np.full(N, -INF)     # forced point found in the previous mode (abs. s): a guess
    glb = np.zeros(N)           # the lower bound of the entry its setup is taken at
    fresh = np.zeros(N, dtype=np.int8)  # open: its window not found since its opening
    s_open = np.full(N, -INF)   # forced point found at the previous opening, s after it
    s_slow = np.full(N, -INF)   # the transient-free crossing then, s
    cin = np.zeros(N)           # closed, thinning: entry into the band and forced point, s
    cfp = np.zeros(N)           # after tref (closed forms: the flow does not involve P)
    hz = np.empty((N, HZ_COLS))  # fallback: Lambda on the window (kernels/hazard.py)
    win_in = np.full(N, INF)
    win_out = np.full(N, INF)
    Tcur = np.empty(N)          # temperatures at t_now (the thinning cases', all for arclength)
    r0 = np.zeros(N)            # arclength: dT/ds at t_now (as hazard.speed_rates)
    xs = np.empty(N)            # states at the switching instant
    msum = 0.0
    n_gen = 0
    for q in range(N):
        e = cs[q, CASE_EPS]
        tref[q] = t_now
        Tref[q] = Tr[q]
        if Vr[q]:
            msum += cs[q, CASE_M]
        kind[q] = case_kind(Vr[q], e, clock, cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_TU])
        if kind[q] == KIND_LEVEL:
            Lv[q] = cs[q, CASE_TL] if Vr[q] else cs[q, CASE_TU]
            if not Vr[q]:
                scr[q] = closed_cross_up(Tr[q], cs[q, CASE_A], cs[q, CASE_B], Lv[q])
        elif kind[q] == KIND_CLOSED_TIME:
            lamref[q] = lam[q]
            scr[q] = closed_time_switch(Tr[q], cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_TU], e,
                                        lev[q] - lam[q])
        else:
            n_gen += 1
            if not Vr[q]:
                cin[q] = closed_cross_up(Tr[q], cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_TU] - e)
                cfp[q] = closed_cross_up(Tr[q], cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_TU] + e)
            gst[q] = int(noise[r, NOISE_THIN, q])
            gsf[q] = noise[r, NOISE_THIN_SF, q]
            gsig[q] = noise[r, NOISE_THIN_SIG, q]
            grho[q] = noise[r, NOISE_THIN_RHO, q]

    zero_steps = 0
    while t_now < t_stop:
        if (record_events and ev_count[r] + N > ev_cap) or (fold_events and fold_room(r, fold) < N):
            counts[r, CNT_STATUS] = BUFFER_FULL
            break
        Pinf = (beta + msum) / alpha
        dP = Pn - Pinf
        s_best = INF
        for q in range(N):
            if not Vr[q] and kind[q] != KIND_GENERAL:
                sx[q] = ((tref[q] - t_now) + (cref[q] - tc)) + scr[q]
                if sx[q] < s_best:
                    s_best = sx[q]
        for q in range(N):
            if not Vr[q] or kind[q] != KIND_LEVEL:
                continue
            kq = cs[q, CASE_K]
            gq = cs[q, CASE_G]
            fq = cs[q, CASE_F]
            guess = tx[q] - (t_now + tc) if tx[q] > -INF else -INF
            if s_best < INF and (not guess > -INF or guess >= s_best):
                # A switching is due before this crossing is likely to come: the lower bound of
                # kernels/small.py (P frozen at the end of its way that cools fastest).
                lb = frozen_cross(Tref[q], kq, min(gq * Pn, gq * Pinf) + fq, Lv[q], -1.0)
                lb -= LB_ABS + LB_REL * lb
                if lb > s_best + max(TIE_ATOL, TIE_RTOL * s_best):
                    sx[q] = lb
                    continue
            s = open_cross_guess(Tref[q], kq, gq, fq, Pinf, dP, alpha, Lv[q], -1.0, guess)
            if s == -1.0:
                s = open_cross(Tref[q], kq, gq, fq, Pinf, dP, alpha, Lv[q], -1.0, 0.0)
            tx[q] = t_now + (tc + s)
            sx[q] = s
            if s < s_best:
                s_best = s

        # Thinning and fallback cases: their draw points in time order, up to the step's bound.
        s_brk = INF  # fallback: a stop without switching (re-entry into the band, a cut window)
        if n_gen > 0:
            bound = min(s_best, t_stop - t_now)
            for q in range(N):
                if kind[q] != KIND_GENERAL:
                    continue
                Tcur[q] = Tref[q] if Vr[q] else _closed_temp(
                    cs, q, Tref[q], (t_now - tref[q]) + (tc - cref[q]))
            if arc:
                for q in range(N):
                    if kind[q] != KIND_GENERAL:
                        Tcur[q] = Tref[q] if Vr[q] else _closed_temp(
                            cs, q, Tref[q], (t_now - tref[q]) + (tc - cref[q]))
                for q in range(N):
                    r0[q] = (-cs[q, CASE_K] * Tcur[q] + cs[q, CASE_G] * Pn + cs[q, CASE_F]
                             if Vr[q] else cs[q, CASE_B] - cs[q, CASE_A] * Tcur[q])
            for q in range(N):
                sx_q = INF
                gp[q] = INF
                gnew[q] = 0
                win_in[q] = INF
                if kind[q] != KIND_GENERAL:
                    continue
                if gst[q] == TH_ACCEPTED:
                    sx_q = gsf[q] - gsig[q]
                elif gst[q] == TH_FALLBACK:
                    sx_q, stop, win_in[q], win_out[q] = _fallback_candidate(
                        hz[q], q, clock, Tcur, Vr, cs, r0, cs[q, CASE_EPS], Pinf, dP, alpha,
                        lev[q] - lam[q], bound)
                    s_brk = min(s_brk, stop)
                    bound = min(bound, stop)
                sx[q] = sx_q
                bound = min(bound, sx_q)
                s_best = min(s_best, sx_q)
            for q in range(N):
                if kind[q] != KIND_GENERAL:
                    continue
                if gst[q] == TH_PENDING:
                    gp[q] = gsf[q] - gsig[q]
                    gdpf[q] = dP * math.exp(-alpha * gsf[q])
                elif gst[q] == TH_NONE:
                    # Its window is found when the step reaches a lower bound of its entry.
                    age = (tref[q] - t_now) + (cref[q] - tc)
                    gp[q] = _entry_bound(q, Tcur, Vr, cs, cs[q, CASE_EPS], Pn, Pinf,
                                         age + cin[q])
                    glb[q] = gp[q]
            while True:
                # int64, not the constant -1: numba would type the calls below once with q the
                # literal -1 as well, and compile each callee twice (9 CPU s of the cold compile).
                qb = np.int64(-1)
                pb = INF
                for q in range(N):
                    if gp[q] < pb:
                        pb = gp[q]
                        qb = q
                if qb < 0 or pb > bound + max(TIE_ATOL, TIE_RTOL * bound):
                    break
                q = qb
                st = gst[q]
                if st == TH_NONE:
                    # No draw here: the window, and the start of its process (or fallback).
                    lim = bound + max(TIE_ATOL, TIE_RTOL * bound)
                    guess_f = gtxf[q] - (t_now + tc) if gtxf[q] > -INF else -INF
                    x0 = -INF
                    if fresh[q]:
                        # At an opening: the forced point found at the previous opening,
                        # shifted by the change of the transient-free crossing (as
                        # kernels/small.py).
                        x0 = transient_free_cross(Tcur[q], cs[q, CASE_K], cs[q, CASE_G], cs[q, CASE_F],
                                         Pinf, dP, alpha, cs[q, CASE_TL] - cs[q, CASE_EPS])
                        if s_open[q] > -INF and x0 > -INF:
                            guess_f = s_open[q] + (x0 - s_slow[q])
                    age = (tref[q] - t_now) + (cref[q] - tc)
                    status, s_a, s_f, rho, Ef = _thinning_setup(
                        q, clock, Tcur, Vr, cs, cs[q, CASE_EPS], Pinf, dP, alpha, lim, guess_f,
                        glb[q], age + cin[q], age + cfp[q])
                    gp[q] = INF
                    if fresh[q] and status != SETUP_SKIP:
                        fresh[q] = 0
                        if x0 > -INF and s_f < INF:
                            s_open[q] = s_f
                            s_slow[q] = x0
                    if status == SETUP_THIN:
                        gst[q] = TH_START
                        gsa[q] = s_a
                        gsf[q] = s_f
                        grho[q] = rho
                        gp[q] = max(s_a, pb)
                        gdpf[q] = dP * Ef
                        gtxf[q] = t_now + (tc + s_f)
                    elif status == SETUP_FALLBACK:
                        gst[q] = TH_START_FALLBACK
                        gp[q] = max(s_a, pb)
                elif st == TH_START:
                    gsig[q] = (gsf[q] - gsa[q]) * math.exp(-grho[q] * exponential(rs))
                    gst[q] = TH_PENDING
                    gp[q] = gsf[q] - gsig[q]
                elif st == TH_START_FALLBACK:
                    lev[q] = exponential(rs)
                    lam[q] = 0.0
                    gst[q] = TH_FALLBACK
                    gp[q] = INF
                    sx_q, stop, win_in[q], win_out[q] = _fallback_candidate(
                        hz[q], q, clock, Tcur, Vr, cs, r0, cs[q, CASE_EPS], Pinf, dP, alpha,
                        lev[q], bound)
                    sx[q] = sx_q
                    s_brk = min(s_brk, stop)
                    bound = min(bound, sx_q, stop)
                    s_best = min(s_best, sx_q)
                else:
                    ratio, Tq = _accept_ratio(q, gsig[q], gsf[q], gdpf[q], clock, Vr, cs,
                                              cs[q, CASE_EPS], grho[q], r0, Pinf, dP, alpha)
                    if uniform01(rs) < ratio:
                        gst[q] = TH_ACCEPTED
                        sx[q] = pb
                        gT[q] = Tq
                        gnew[q] = 1
                        gp[q] = INF
                        bound = min(bound, pb)
                        s_best = min(s_best, pb)
                    else:
                        gsig[q] *= math.exp(-grho[q] * exponential(rs))
                        gp[q] = gsf[q] - gsig[q]
            for q in range(N):
                if gst[q] == TH_START or gst[q] == TH_START_FALLBACK:
                    gst[q] = TH_NONE  # its process starts in a later step
                gp[q] = INF

        step = s_best
        switching = True
        if s_brk < step:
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
        tol = max(TIE_ATOL, TIE_RTOL * s_best)
        if switching and step == 0.0 and zero_steps + 1 > MAX_ZERO_STEPS_PER_CASE * N + 4:
            counts[r, CNT_STATUS] = ZENO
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
                c = sm_count[r]
                for q in range(N):
                    if Vr[q]:
                        sm_x[r, c, q] = _open_temp(cs, q, Tref[q], Pinf, dP, alpha, s)
                    else:
                        sm_x[r, c, q] = _closed_temp(cs, q, Tref[q], ((t_now - tref[q])
                                                                      + (tc - cref[q])) + s)
                    sm_v[r, c, q] = Vr[q]
                sm_x[r, c, N] = Pinf + dP * math.exp(-alpha * s)
                sm_count[r] = c + 1
                counts[r, CNT_KSAMPLE] += 1

        # Fallback: the hazard over the part of the window this step covers.
        for q in range(N):
            if kind[q] == KIND_GENERAL and gst[q] == TH_FALLBACK and win_in[q] < step:
                lam[q] += hazard_cum(hz[q], min(win_out[q], step))

        # States at t_now + step: open valves always (their flow depends on P); closed ones
        # where recorded or switching. A threshold crossing is at its level by construction;
        # a kept candidate at its temperature from the forced state.
        for q in range(N):
            at_own = switching and sx[q] == step and step > 0.0
            if at_own and kind[q] == KIND_GENERAL and gnew[q]:
                xq = gT[q]
            elif at_own and kind[q] == KIND_LEVEL and not record_states:
                xq = Lv[q]
            elif Vr[q] or record_states or (switching and sx[q] - s_best <= tol):
                xq = _open_temp(cs, q, Tref[q], Pinf, dP, alpha, step) if Vr[q] else \
                    _closed_temp(cs, q, Tref[q], ((t_now - tref[q]) + (tc - cref[q])) + step)
            else:
                continue
            xs[q] = xq
            if Vr[q]:
                Tref[q] = xq
        if step > 0.0:
            Pn = Pinf + dP * math.exp(-alpha * step)
        if not switching:
            # The mode goes on: pending candidates keep their place (relative to the clock).
            for q in range(N):
                if kind[q] == KIND_GENERAL and (gst[q] == TH_PENDING or gst[q] == TH_ACCEPTED):
                    gsf[q] -= step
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

        # The switchings at this instant, in case order (a closing under the time clock draws
        # its Exp(1) target).
        for q in range(N):
            if sx[q] - s_best > tol:
                continue
            v = 1 - Vr[q]
            Vr[q] = v
            msum += cs[q, CASE_M] if v else -cs[q, CASE_M]
            counts[r, CNT_J] += 1
            e = cs[q, CASE_EPS]
            Tref[q] = xs[q]
            gtxf[q] = -INF
            kind[q] = case_kind(v, e, clock, cs[q, CASE_A], cs[q, CASE_B], cs[q, CASE_TU])
            if kind[q] == KIND_LEVEL:
                Lv[q] = cs[q, CASE_TL] if v else cs[q, CASE_TU]
                tx[q] = -INF
            fresh[q] = v
            if not v:
                tref[q] = t_now
                cref[q] = tc
                if kind[q] == KIND_LEVEL:
                    scr[q] = closed_cross_up(xs[q], cs[q, CASE_A], cs[q, CASE_B], Lv[q])
                elif kind[q] == KIND_GENERAL:
                    cin[q] = closed_cross_up(xs[q], cs[q, CASE_A], cs[q, CASE_B],
                                             cs[q, CASE_TU] - e)
                    cfp[q] = closed_cross_up(xs[q], cs[q, CASE_A], cs[q, CASE_B],
                                             cs[q, CASE_TU] + e)
                elif kind[q] == KIND_CLOSED_TIME:
                    E = exponential(rs)
                    lev[q] = E
                    lam[q] = 0.0
                    lamref[q] = 0.0
                    scr[q] = closed_time_switch(xs[q], cs[q, CASE_A], cs[q, CASE_B],
                                                cs[q, CASE_TU], e, E)
            if record_events:
                record_event(r, t_now, counts[r, CNT_J], q, v, 0, xs, Pn, record_states,
                             ev_real, ev_int, ev_count)
            elif fold_events:
                fold_event(r, t_now, q, v, Pn if record_states else t_now, fold)
        if msum < 0.0:  # rounding of the running sum when all valves close
            msum = 0.0
        # A new mode: every thinning or fallback case starts again from now (memorylessness).
        n_gen = 0
        for q in range(N):
            if kind[q] == KIND_GENERAL:
                gst[q] = TH_NONE
                n_gen += 1

    # Write the lazily held closed states (and the closed form's hazard so far) back at t_now,
    # and the thinning cases' pending candidates.
    for q in range(N):
        if Vr[q]:
            Tr[q] = Tref[q]
        else:
            age = (t_now - tref[q]) + (tc - cref[q])
            Tr[q] = _closed_temp(cs, q, Tref[q], age)
            if kind[q] == KIND_CLOSED_TIME:
                lam[q] = lamref[q] + closed_time_lam(Tref[q], cs[q, CASE_A], cs[q, CASE_B],
                                                     cs[q, CASE_TU], cs[q, CASE_EPS], age)
        noise[r, NOISE_THIN, q] = gst[q] if kind[q] == KIND_GENERAL else TH_NONE
        noise[r, NOISE_THIN_SF, q] = gsf[q]
        noise[r, NOISE_THIN_SIG, q] = gsig[q]
        noise[r, NOISE_THIN_RHO, q] = grho[q]
    xr[N] = Pn
    clock_state[r, CLK_T] = t_now
    if t_now >= t_end:
        counts[r, CNT_STATUS] = FINISHED


def run_ensemble_small_clock(t_stop, times, options, cs, stages, control, x, valve,
                             clock_state, counts, noise, rng, ev_real, ev_int, ev_count, sm_x,
                             sm_v, sm_count, fold, threads=None):
    """Advance every running trajectory to t_stop (s) with :func:`run_one_small_clock`, on
    ``threads`` threads (default numba's setting; :mod:`refsync.kernels.threads`)."""
    status = counts[:, CNT_STATUS]
    rows = np.nonzero((status != FINISHED) & (status != ZENO))[0]
    status[rows] = RUNNING
    t_stop = float(t_stop)
    args = (t_stop, times, options, cs, stages, control, x, valve, clock_state, counts, noise,
            rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count, fold)
    for_each_trajectory(lambda r: run_one_small_clock(r, *args), rows, threads)
