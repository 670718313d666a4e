"""The packed arrays the simulation kernels take (plain Python constants: numba folds them).

The driver (:func:`refsync.simulate`) packs the plant and the per-trajectory state into these
arrays; the kernels of :mod:`refsync.kernels.ensemble` and :mod:`refsync.kernels.queue` read
and update them in place.

Plant
-----
``cases``  float64 [N, CASE_COLS], one row per display case::

    CASE_A    a    1/s            closed valve: dT/dt = -a T + b
    CASE_B    b    degrees C / s
    CASE_K    k    1/s            open valve: dT/dt = -k T + g P + f  (k = a + c)
    CASE_G    g    degrees C / (s bar)   (g = d)
    CASE_F    f    degrees C / s         (f = b + e)
    CASE_M    m    bar / s        pressure rise of this case's open valve
    CASE_TL   T_l  degrees C      cut-out (the valve closes)
    CASE_TU   T_u  degrees C      cut-in (the valve opens)
    CASE_EPS  eps  degrees C      switching-noise half-width (0: deterministic)

``stages`` float64 [K + 1, STAGE_COLS]: the manifold with s stages running,
``dP/dt = -alpha(s) P + beta(s) + sum_i m_i delta_i``::

    STAGE_ALPHA  alpha(s)  1/s     (alpha(0) = 0 is allowed: P linear in time)
    STAGE_BETA   beta(s)   bar / s

Without a rack the table has one row (K = 0): the paper's fixed (alpha, beta), and no
controller events. With a rack (K >= 1) ``control`` float64 [CTRL_COLS] holds the
neutral-zone controller::

    CTRL_P_ON      bar   a stage starts when P >= p_on and s < K
    CTRL_P_OFF     bar   a stage stops when P <= p_off and s >= 1
    CTRL_MIN_STEP  s     least time between two stage changes

and, for every plant, the remedy (:mod:`refsync.model.remedies`; 0 0 0 without one)::

    CTRL_REMEDY     code   0 none, 1 dither, 2 lockout
    CTRL_REM_LEVEL  degrees C (dither: offsets uniform on [-level, level]) or s (lockout)
    CTRL_REM_OVER   degrees C  lockout: a waiting valve opens at T_u + max_overshoot

Run
---
``times`` float64 [4]: RUN_T0, RUN_T_END (s), RUN_DT (sampled method's step, s),
RUN_SAMPLE_DT (s, 0: no samples). ``options`` int64 [OPT_COLS]: OPT_METHOD, OPT_CLOCK,
OPT_RECORD_EVENTS, OPT_RECORD_STATES (0/1), OPT_FOLD (1: the event-queue kernel folds each
event into the streaming summaries of :mod:`refsync.kernels.summaries` instead of recording
it; OPT_RECORD_STATES then says whether P is the pressure or the event time stands in).

Per-trajectory state (row r)
----------------------------
``x``      float64 [n, N + 1]: T_1 ... T_N (degrees C), P (bar).
``valve``  int8 [n, N]: delta_i.
``clock``  float64 [n, CLK_COLS]: CLK_T (hybrid time, s), CLK_TIMER (s since the last stage
           change, +inf before the first), lockout: CLK_OPEN_LAST (time of the last valve
           opening, s, -inf before the first) and CLK_OPEN_OTHER (time of the last opening of
           a case other than that one); the thinning of the event queue's time and arclength
           clocks: CLK_P_LO, CLK_P_HI (bar, the pressure range its bounds hold on, fixed at
           the run's first call, so that a run cut into calls draws the same candidates; 0 and
           0 before it).
``counts`` int64 [n, CNT_COLS]: CNT_J (jumps), CNT_STAGES (stages running), CNT_KSAMPLE (next
           sample index), CNT_STATUS (RUNNING, FINISHED, BUFFER_FULL, ZENO), lockout:
           CNT_OPEN_CASE (0-based case of the last opening, -1 before the first).
``noise``  float64 [n, NOISE_ROWS, N]: NOISE_LEV (distance clock: the switching offset U of
           the active facet; other clocks: its exponential target E), NOISE_LAM (integrated
           hazard so far), NOISE_AUX (sampled method, distance clock: running maximum of u),
           NOISE_BAND (dither: the band offset of the current cycle, degrees C; else 0),
           NOISE_WAIT (lockout: 1 while the valve has reached its cut-in and waits, else 0);
           the small-N kernel of the time and arclength clocks (:mod:`refsync.kernels.
           small_clock`) keeps each case's thinning between calls in NOISE_THIN (0 none, 1 a
           candidate pending, 2 accepted, 3 the Chebyshev fallback), NOISE_THIN_SF (its forced
           point, s after the trajectory's clock), NOISE_THIN_SIG (the candidate's distance
           before it, s) and NOISE_THIN_RHO (the dominating intensity's constant: 1 / (rho
           sigma) is its rate, 1/s); the event-queue kernel (:mod:`refsync.kernels.queue`)
           keeps an open valve's thinning under the time clock (and
           :mod:`refsync.kernels.queue_arc` every valve's under the arclength clock) in
           NOISE_THIN (0 none, 1 a candidate pending, 2 accepted), NOISE_THIN_SF (the
           candidate's time, s on the trajectory's clock) and NOISE_THIN_SIG (the bound's
           gap there, degrees C; under arclength that over the speed bound C, and -1 / C for
           a closed valve, whose gap is exact).
``rng``    uint64 [n, 4]: xoshiro256** states.

Buffers (flushed by the driver when full)
-----------------------------------------
``ev_real``  float64 [n, cap, 1 + nx]: EV_T (s), then the state (T_1 ... T_N, P) at the event
             when states are recorded (nx = N + 1, else 0).
``ev_int``   int64 [n, cap, EVI_COLS]: EVI_J, EVI_CASE (0-based case; -1 for a stage change),
             EVI_VALVE (new delta; for a stage change 1 start, 0 stop), EVI_STAGES (stages
             running after the event).
``ev_count`` int64 [n].
``sm_x`` float64 [n, cap, N + 1], ``sm_v`` int8 [n, cap, N], ``sm_count`` int64 [n]: samples.
"""

CASE_A, CASE_B, CASE_K, CASE_G, CASE_F, CASE_M, CASE_TL, CASE_TU, CASE_EPS = range(9)
CASE_COLS = 9
CASE_COLUMNS = ("a", "b", "k", "g", "f", "m", "T_l", "T_u", "eps")

STAGE_ALPHA, STAGE_BETA = 0, 1
STAGE_COLS = 2
# The curve-intensity kernels take one stage row, the manifold (alpha, beta) of a mode.
MANIFOLD_ALPHA, MANIFOLD_BETA, MANIFOLD_COLS = STAGE_ALPHA, STAGE_BETA, STAGE_COLS

CTRL_P_ON, CTRL_P_OFF, CTRL_MIN_STEP = 0, 1, 2
CTRL_REMEDY, CTRL_REM_LEVEL, CTRL_REM_OVER = 3, 4, 5
CTRL_COLS = 6
REM_NONE, REM_DITHER, REM_LOCKOUT = 0, 1, 2  # CTRL_REMEDY codes

RUN_T0, RUN_T_END, RUN_DT, RUN_SAMPLE_DT = 0, 1, 2, 3
OPT_METHOD, OPT_CLOCK, OPT_RECORD_EVENTS, OPT_RECORD_STATES, OPT_FOLD = 0, 1, 2, 3, 4
OPT_COLS = 5

CLK_T, CLK_TIMER, CLK_OPEN_LAST, CLK_OPEN_OTHER, CLK_P_LO, CLK_P_HI = 0, 1, 2, 3, 4, 5
CLK_COLS = 6
CNT_J, CNT_STAGES, CNT_KSAMPLE, CNT_STATUS, CNT_OPEN_CASE = 0, 1, 2, 3, 4
CNT_COLS = 5
NOISE_LEV, NOISE_LAM, NOISE_AUX, NOISE_BAND, NOISE_WAIT = 0, 1, 2, 3, 4
NOISE_THIN, NOISE_THIN_SF, NOISE_THIN_SIG, NOISE_THIN_RHO = 5, 6, 7, 8
NOISE_ROWS = 9

EV_T = 0
EVI_J, EVI_CASE, EVI_VALVE, EVI_STAGES = 0, 1, 2, 3
EVI_COLS = 4
RACK_CASE = -1  # EVI_CASE of a stage change (case 0 in the event table)


def case_table(plant, eps=0.0):
    """The per-case table ``cases`` float64 [N, CASE_COLS] of a plant (a
    :class:`refsync.model.Plant` or anything with ``as_arrays()``); column CASE_EPS holds
    ``eps`` (degrees C, one value or one per case). The curve-intensity kernels read the
    columns before CASE_EPS only."""
    import numpy as np
    arr = plant.as_arrays()
    cases = np.empty((len(arr["a"]), CASE_COLS), dtype=np.float64)
    for col, name in enumerate(CASE_COLUMNS):
        cases[:, col] = eps if name == "eps" else arr[name]
    return np.ascontiguousarray(cases)


def manifold_array(plant):
    """The fixed-capacity manifold (alpha 1/s, beta bar/s) as a float64 [MANIFOLD_COLS]."""
    import numpy as np
    out = np.empty(MANIFOLD_COLS, dtype=np.float64)
    out[MANIFOLD_ALPHA] = float(plant.alpha)
    out[MANIFOLD_BETA] = float(plant.beta)
    return out


# The event-queue kernel's per-trajectory counters (kernels/queue.py), in this order.
QSTATS = ("refinements", "band_resets", "switchings", "open_valve_sum")


def k_groups(k):
    """Group index per case and the distinct open-valve rates k = a + c (1/s), as the
    event-queue kernels take them (here, not in kernels/queue.py: a run on another kernel
    need not import that one)."""
    import numpy as np
    kg, group = np.unique(np.asarray(k, dtype=np.float64), return_inverse=True)
    return group.astype(np.int64), kg
