"""Streaming reducers of the event buffers: per-trajectory summaries in fixed memory.

:func:`reduce_events` consumes the kernels' event buffers (``ev_real``, ``ev_int``,
``ev_count`` of :mod:`refsync.kernels.layout`) right after a kernel call, before the driver
reuses them, and folds them into fixed-size per-trajectory accumulators, whatever the
horizon. The Python side (:mod:`refsync.summaries`) allocates the accumulators, calls this
after every kernel call and turns them into the measures of :mod:`refsync.analysis.sync`.

Accumulators (row r = trajectory r)
-----------------------------------
``acc_f`` float64 [n, AF_COLS], ``acc_i`` int64 [n, AI_COLS] (columns below);
``valve`` int64 [n, N] (the valves as the reducer has seen them), ``last_switch`` float64
[n, N] (s, each valve's last switching), ``open_time`` float64 [n, N] (s, exact time each
valve was open in the counted window), ``count_time`` float64 [n, N + 1] (s, exact time with
k = 0..N valves open in the window).

Dwell runs (completed runs of consecutive synchronized or desynchronized counted episodes)
are written to ``run_len`` float64 [n, cap] (s), ``run_label`` int64 [n, cap] (1 sync, 0
desync) and ``run_peaks`` int64 [n, cap] (episodes in the run), ``acc_i[r, AI_RUNS_NEW]``
of them since the last flush; the driver copies them out after each call (there are at most
half as many runs as events in a call, so ``cap = ev_cap // 2 + 1`` always suffices).

Exactness: every quantity here is computed from the same event times and pressures, by the
same formulas, as the event-table path of :mod:`refsync.analysis.sync` (window clipping,
episode boundaries, the first event at the peak, the initial episode's P at t0); only the
order of floating-point sums differs (rounding, about 1e-16 relative).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .layout import EV_T, EVI_CASE, EVI_VALVE

# acc_f columns
AF_LAST_T = 0      # s, time of the trajectory's last valve event (t0 before the first)
AF_EP_START = 1    # s, current episode's start (t0 for the initial episode)
AF_EP_PEAK = 2     # bar, largest P over the current episode's events so far (-inf: none)
AF_EP_PEAK_T = 3   # s, time of the first event at that peak
AF_RUN_START = 4   # s, start of the current dwell run
AF_PEAK_SUM = 5    # bar, sum of the counted episode peaks
AF_PEAK_MAX = 6    # bar, largest counted episode peak (-inf: none)
AF_INIT_P = 7      # bar, P at t0 (counts in the peak of an episode in progress at t0)
AF_COLS = 8

# acc_i columns
AI_N_OPEN = 0      # valves open now
AI_IN_EP = 1       # 1 while a cooling episode is in progress
AI_EP_INITIAL = 2  # 1 if the current episode was in progress at t0
AI_RUN_LABEL = 3   # label of the current dwell run (-1: none yet)
AI_RUN_COUNT = 4   # counted episodes in the current dwell run
AI_N_SYNC = 5      # counted synchronized episodes
AI_N_DESYNC = 6    # counted desynchronized episodes (all counted ones without levels)
AI_RUNS_NEW = 7    # completed runs in the run buffer since the last flush
AI_COLS = 8


@njit(cache=True)
def _clip(t, lo, hi):
    return min(max(t, lo), hi)


@njit(cache=True, parallel=True)
def reduce_events(ev_real, ev_int, ev_count, use_p, lo, t_end, levels, classify,
                  acc_f, acc_i, valve, last_switch, open_time, count_time,
                  run_len, run_label, run_peaks):
    """Fold the buffered events of every trajectory into its accumulators (see the module
    docstring). ``use_p``: column 1 + N of ``ev_real`` holds P (else the event time stands
    in for P, as the event path does for a run without states); ``lo``, ``t_end`` (s): the
    counted window; ``levels`` [2] = (sync, single) peak levels (bar), used when
    ``classify``."""
    n = ev_count.shape[0]
    N = valve.shape[1]
    for r in prange(n):  # trajectories are independent
        cnt = ev_count[r]
        for e in range(cnt):
            t = ev_real[r, e, EV_T]
            p = ev_real[r, e, 1 + N] if use_p else t
            case = ev_int[r, e, EVI_CASE]
            n_before = acc_i[r, AI_N_OPEN]
            if case < 0:  # a stage change: no valve moves; inside an episode its P counts
                if n_before > 0 and p > acc_f[r, AF_EP_PEAK]:
                    acc_f[r, AF_EP_PEAK] = p
                    acc_f[r, AF_EP_PEAK_T] = t
                continue
            new = ev_int[r, e, EVI_VALVE]
            # the time since the last valve event, at the count of open valves it had
            ct = _clip(t, lo, t_end)
            count_time[r, n_before] += ct - _clip(acc_f[r, AF_LAST_T], lo, t_end)
            acc_f[r, AF_LAST_T] = t
            if valve[r, case] == 1:
                open_time[r, case] += ct - _clip(last_switch[r, case], lo, t_end)
            valve[r, case] = new
            last_switch[r, case] = t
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
                    _count_episode(r, peak, acc_f[r, AF_EP_START], levels, classify, acc_f,
                                   acc_i, run_len, run_label, run_peaks)


@njit(cache=True)
def _count_episode(r, peak, start, levels, classify, acc_f, acc_i, run_len, run_label,
                   run_peaks):
    acc_f[r, AF_PEAK_SUM] += peak
    if peak > acc_f[r, AF_PEAK_MAX]:
        acc_f[r, AF_PEAK_MAX] = peak
    label = 0
    if classify:
        label = 1 if abs(peak - levels[0]) < abs(peak - levels[1]) else 0
    if label == 1:
        acc_i[r, AI_N_SYNC] += 1
    else:
        acc_i[r, AI_N_DESYNC] += 1
    cur = acc_i[r, AI_RUN_LABEL]
    if cur == label:
        acc_i[r, AI_RUN_COUNT] += 1
        return
    if cur >= 0:  # a run ends where the next begins
        k = acc_i[r, AI_RUNS_NEW]
        run_len[r, k] = start - acc_f[r, AF_RUN_START]
        run_label[r, k] = cur
        run_peaks[r, k] = acc_i[r, AI_RUN_COUNT]
        acc_i[r, AI_RUNS_NEW] = k + 1
    acc_i[r, AI_RUN_LABEL] = label
    acc_i[r, AI_RUN_COUNT] = 1
    acc_f[r, AF_RUN_START] = start


@njit(cache=True)
def finish_window(lo, t_end, acc_f, acc_i, valve, last_switch, open_time, count_time):
    """Close the time integrals at t_end: the last interval of the open-valve count and of
    each open valve."""
    n, N = valve.shape
    ce = _clip(t_end, lo, t_end)
    for r in range(n):
        count_time[r, acc_i[r, AI_N_OPEN]] += ce - _clip(acc_f[r, AF_LAST_T], lo, t_end)
        acc_f[r, AF_LAST_T] = t_end
        for i in range(N):
            if valve[r, i] == 1:
                open_time[r, i] += ce - _clip(last_switch[r, i], lo, t_end)
                last_switch[r, i] = t_end
