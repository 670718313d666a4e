"""Streaming summaries in fixed memory: the per-event fold and the reducer of event buffers.

:func:`fold_event` folds one valve event (time, case, new valve, P) of trajectory r into its
accumulators, :func:`fold_stage_change` a stage change of the rack (time, P). The event-queue kernel calls it in its event loop in place of recording the
event (``options[OPT_FOLD]``, :mod:`refsync.kernels.queue`): nothing is written to the event
buffers then. :func:`reduce_events` folds the kernels' event buffers (``ev_real``, ``ev_int``,
``ev_count`` of :mod:`refsync.kernels.layout`) with the same function, right after a kernel
call (the dense kernel :mod:`refsync.kernels.ensemble` records, it does not fold). The Python
side (:mod:`refsync.summaries`) allocates the accumulators and turns them into the measures
of :mod:`refsync.analysis.sync`.

The accumulators: one tuple ``fold = (fold_par, acc_f, acc_i, run_f, run_i)``
------------------------------------------------------------------------------
``fold_par`` float64 [FP_COLS]: the counted window FP_LO, FP_T_END (s), the peak levels
FP_SYNC, FP_SINGLE (bar) and FP_CLASSIFY (1: classify the peaks against them, 0: do not).

``acc_f`` float64 [n, AF_COLS + 3 N + 1], row r = trajectory r: the AF_* columns below, then
from column ``AF_COLS`` each valve's last switching (s, N columns), from ``AF_COLS + N`` the
exact time each valve was open in the counted window (s, N columns), from ``AF_COLS + 2 N``
the exact time with k = 0..N valves open in the window (s, N + 1 columns).

``acc_i`` int64 [n, AI_COLS + N]: the AI_* columns below, then from column ``AI_COLS`` the
valves as the fold has seen them (0/1).

Dwell runs (completed runs of consecutive synchronized or desynchronized counted episodes)
since the last flush: ``run_f`` float64 [n, cap] (run lengths, s) and ``run_i`` int64
[n, cap, RI_COLS] (RI_LABEL: 1 sync, 0 desync; RI_PEAKS: episodes in the run);
``acc_i[r, AI_RUNS_NEW]`` of them. An event completes at most one run, so a caller with
:func:`fold_room` >= the events it is about to fold has room; the driver moves the runs out
after each kernel call.

Exactness: every quantity here is computed from the same event times and pressures, by the
same formulas, as the event-table path of :mod:`refsync.analysis.sync` (window clipping,
episode boundaries, the first event at the peak, the initial episode's P at t0); only the
order of floating-point sums differs (rounding, about 1e-16 relative).
"""
from __future__ import annotations

from numba import njit, prange

from .callee import callee, hold
from .layout import EV_T, EVI_CASE, EVI_VALVE

# fold_event, fold_stage_change and fold_room are inlined into their callers (numba's
# forceinline, LLVM's alwaysinline): a call into them from the event-queue kernel passes five arrays and
# their reference counts, which cost more than the fold itself (benchmarks/
# sweep_chunk_split.py, docs/performance.md).

# fold_par entries
FP_LO = 0          # s, start of the counted window
FP_T_END = 1       # s, its end
FP_SYNC = 2        # bar, the synchronized peak level
FP_SINGLE = 3      # bar, the single-valve peak level
FP_CLASSIFY = 4    # 1: classify the episode peaks against the levels
FP_COLS = 5

# acc_f columns (then last switching, open time, count time: see the module docstring)
AF_LAST_T = 0      # s, time of the trajectory's last valve event (t0 before the first)
AF_EP_START = 1    # s, current episode's start (t0 for the initial episode)
AF_EP_PEAK = 2     # bar, largest P over the current episode's events so far (-inf: none)
AF_EP_PEAK_T = 3   # s, time of the first event at that peak
AF_RUN_START = 4   # s, start of the current dwell run
AF_PEAK_SUM = 5    # bar, sum of the counted episode peaks
AF_PEAK_MAX = 6    # bar, largest counted episode peak (-inf: none)
AF_INIT_P = 7      # bar, P at t0 (counts in the peak of an episode in progress at t0)
AF_COLS = 8

# acc_i columns (then the valves)
AI_N_OPEN = 0      # valves open now
AI_IN_EP = 1       # 1 while a cooling episode is in progress
AI_EP_INITIAL = 2  # 1 if the current episode was in progress at t0
AI_RUN_LABEL = 3   # label of the current dwell run (-1: none yet)
AI_RUN_COUNT = 4   # counted episodes in the current dwell run
AI_N_SYNC = 5      # counted synchronized episodes
AI_N_DESYNC = 6    # counted desynchronized episodes (all counted ones without levels)
AI_RUNS_NEW = 7    # completed runs in the run buffer since the last flush
AI_COLS = 8

# run_i columns
RI_LABEL, RI_PEAKS = 0, 1
RI_COLS = 2


@callee(cache=True)
def _clip(t, lo, hi):
    return min(max(t, lo), hi)


@callee(cache=True, forceinline=True)
def fold_room(r, fold):
    """Events trajectory r may still fold before its dwell-run buffer must be flushed."""
    run_f = fold[3]
    acc_i = fold[2]
    return run_f.shape[1] - acc_i[r, AI_RUNS_NEW]


@callee(cache=True, forceinline=True)
def fold_stage_change(r, t, p, fold):
    """Fold a stage change of the rack of trajectory r at time t (s), P = p (bar): no valve
    moves; inside an episode its P counts in the peak."""
    acc_f, acc_i = fold[1], fold[2]
    if acc_i[r, AI_N_OPEN] > 0 and p > acc_f[r, AF_EP_PEAK]:
        acc_f[r, AF_EP_PEAK] = p
        acc_f[r, AF_EP_PEAK_T] = t
    hold(acc_f, acc_i)


@callee(cache=True, forceinline=True)
def fold_event(r, t, case, new, p, fold):
    """Fold one valve event of trajectory r: at time t (s) valve ``case`` (0-based) switches
    to ``new`` (0/1) with P = p (bar)."""
    fold_par, acc_f, acc_i, run_f, run_i = fold
    lo = fold_par[FP_LO]
    t_end = fold_par[FP_T_END]
    N = acc_i.shape[1] - AI_COLS
    n_before = acc_i[r, AI_N_OPEN]
    # the time since the last valve event, at the count of open valves it had
    ct = _clip(t, lo, t_end)
    acc_f[r, AF_COLS + 2 * N + n_before] += ct - _clip(acc_f[r, AF_LAST_T], lo, t_end)
    acc_f[r, AF_LAST_T] = t
    if acc_i[r, AI_COLS + case] == 1:
        acc_f[r, AF_COLS + N + case] += ct - _clip(acc_f[r, AF_COLS + case], lo, t_end)
    acc_i[r, AI_COLS + case] = new
    acc_f[r, AF_COLS + case] = t
    n_after = n_before + (1 if new == 1 else -1)
    acc_i[r, AI_N_OPEN] = n_after
    if new == 1 and n_before == 0:  # an opening with every valve closed
        acc_i[r, AI_IN_EP] = 1
        acc_i[r, AI_EP_INITIAL] = 0
        acc_f[r, AF_EP_START] = t
        acc_f[r, AF_EP_PEAK] = p
        acc_f[r, AF_EP_PEAK_T] = t
    elif p > acc_f[r, AF_EP_PEAK]:
        acc_f[r, AF_EP_PEAK] = p
        acc_f[r, AF_EP_PEAK_T] = t
    if n_after == 0 and acc_i[r, AI_IN_EP] == 1:  # the episode is complete
        acc_i[r, AI_IN_EP] = 0
        peak = acc_f[r, AF_EP_PEAK]
        peak_t = acc_f[r, AF_EP_PEAK_T]
        if acc_i[r, AI_EP_INITIAL] == 1 and not (peak >= acc_f[r, AF_INIT_P]):
            peak = acc_f[r, AF_INIT_P]
            peak_t = acc_f[r, AF_EP_START]
        if peak_t >= lo and peak_t <= t_end:
            _count_episode(r, peak, acc_f[r, AF_EP_START], fold_par, acc_f, acc_i, run_f,
                           run_i)
    hold(fold_par, acc_f, acc_i, run_f, run_i)  # (callee.hold: no reference counts)


# Inlined into fold_event: a call passing eight arrays costs more than its body (measured:
# 45 against 35 ns per folded event, paper preset, eps 0.15).
@callee(cache=True, forceinline=True)
def _count_episode(r, peak, start, fold_par, acc_f, acc_i, run_f, run_i):
    acc_f[r, AF_PEAK_SUM] += peak
    if peak > acc_f[r, AF_PEAK_MAX]:
        acc_f[r, AF_PEAK_MAX] = peak
    label = 0
    if fold_par[FP_CLASSIFY] != 0.0:
        label = 1 if abs(peak - fold_par[FP_SYNC]) < abs(peak - fold_par[FP_SINGLE]) else 0
    if label == 1:
        acc_i[r, AI_N_SYNC] += 1
    else:
        acc_i[r, AI_N_DESYNC] += 1
    cur = acc_i[r, AI_RUN_LABEL]
    if cur == label:
        acc_i[r, AI_RUN_COUNT] += 1
    else:
        if cur >= 0:  # a run ends where the next begins
            k = acc_i[r, AI_RUNS_NEW]
            run_f[r, k] = start - acc_f[r, AF_RUN_START]
            run_i[r, k, RI_LABEL] = cur
            run_i[r, k, RI_PEAKS] = acc_i[r, AI_RUN_COUNT]
            acc_i[r, AI_RUNS_NEW] = k + 1
        acc_i[r, AI_RUN_LABEL] = label
        acc_i[r, AI_RUN_COUNT] = 1
        acc_f[r, AF_RUN_START] = start
    hold(fold_par, acc_f, acc_i, run_f, run_i)


@callee(cache=True)
def _fold_buffered(r, t, case, new, p, fold):
    """One buffered event (``case`` < 0: a stage change). A plain call: numba's inlining of
    fold_event straight into the prange body of reduce_events folds nothing (measured)."""
    if case < 0:
        fold_stage_change(r, t, p, fold)
    else:
        fold_event(r, t, case, new, p, fold)


@njit(cache=True, parallel=True, no_cfunc_wrapper=True)
def reduce_events(ev_real, ev_int, ev_count, use_p, fold):
    """Fold the buffered events of every trajectory into its accumulators (see the module
    docstring). ``use_p``: column 1 + N of ``ev_real`` holds P (else the event time stands
    in for P, as the event path does for a run without states). The run buffer must hold
    ``ev_count[r]`` more runs (:func:`fold_room`)."""
    n = ev_count.shape[0]
    N = fold[2].shape[1] - AI_COLS
    for r in prange(n):  # trajectories are independent
        for e in range(ev_count[r]):
            t = ev_real[r, e, EV_T]
            p = ev_real[r, e, 1 + N] if use_p else t
            _fold_buffered(r, t, ev_int[r, e, EVI_CASE], ev_int[r, e, EVI_VALVE], p, fold)
