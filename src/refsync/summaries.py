"""Streaming summaries: the measures of :mod:`refsync.analysis.sync` without the event table.

``simulate(..., summaries=SummarySpec(...))`` folds every event into per-trajectory
accumulators of fixed size, whatever the horizon, and builds no event table; the result's
``summaries`` is a :class:`TrajectorySummaries`. The event-queue kernel folds each event in
its event loop (:func:`refsync.kernels.summaries.fold_event`) and records nothing; the dense
kernel records into its buffers and they are folded after every kernel call
(:func:`refsync.kernels.summaries.reduce_events`, the same fold).

What is kept, per trajectory, and how exact it is (each compared with the event-table path
in ``tests/test_summaries.py``):

* the time each valve is open and the time with k = 0..N valves open, on the counted window
  [max(t0, burn_in), t_end] s: exact sums of interval lengths (a segment straddling burn_in
  is split), from which duty cycles, ``chi``, ``coincidence`` and the overlap follow exactly
  (to rounding: the sums run in another order);
* the counted cooling episodes (complete, peaking in [burn_in, t_end]): their number, the
  synchronized and desynchronized counts against the peak levels, the sum and the maximum of
  their peaks (``peak``, ``peak_mean``, ``peak_max``): exact;
* the dwell runs of the peak classification: every completed run's length (s), label and
  number of episodes, and each trajectory's censored last run: exact. These are O(dwell
  runs), not O(events): the run buffer holds at most one call's runs and the driver moves
  them out after each call (the sweep store keeps them as the dwell-time samples).

Not covered (the event-table path computes them): ``peak_p99`` (a quantile needs every peak
or a binned approximation) and ``phase`` (the phases need every opening).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The metrics of refsync.analysis.sync that the streaming summaries give exactly.
SUMMARY_METRICS = ("peak", "overlap", "chi", "coincidence", "peak_mean", "peak_max")


@dataclass(frozen=True)
class SummarySpec:
    """What to accumulate while simulating.

    Attributes
    ----------
    burn_in : s, start of the counted window (episodes peaking and time from there on).
    levels : the peak levels (:class:`refsync.analysis.levels.PeakLevels`) to classify the
        episode peaks against, or None (no classification, no dwell runs).
    states : whether the kernel records the states (P is needed for the episode peaks;
        without it the event time stands in for P, so only the episode counts mean anything,
        as in the event path of a run without states).
    """

    burn_in: float = 0.0
    levels: object = None
    states: bool = True


@dataclass
class TrajectorySummaries:
    """Per-trajectory summaries of a run (see the module docstring).

    Attributes
    ----------
    window : (lo, hi) s, the counted window.
    open_time : (n, N) s, time each valve was open in the window.
    count_time : (n, N + 1) s, time with k = 0..N valves open in the window.
    n_sync, n_desync : (n,) counted episodes classified synchronized / desynchronized (all
        counted episodes are ``n_desync`` without levels).
    peak_sum, peak_max : (n,) bar, sum and maximum of the counted episode peaks (-inf: none).
    runs : dict of flat arrays ``trajectory``, ``length_s``, ``sync``, ``peaks`` (completed
        dwell runs, in order) and ``censored_trajectory``, ``censored_s``, ``censored_sync``.
    classified : whether the peaks were classified (levels given).
    """

    window: tuple
    open_time: np.ndarray
    count_time: np.ndarray
    n_sync: np.ndarray
    n_desync: np.ndarray
    peak_sum: np.ndarray
    peak_max: np.ndarray
    runs: dict
    classified: bool

    @property
    def n_counted(self) -> np.ndarray:
        return self.n_sync + self.n_desync

    def occupancy(self):
        """The exact valve occupancy (:class:`refsync.analysis.sync.ValveOccupancy`)."""
        from .analysis.sync import ValveOccupancy
        width = self.window[1] - self.window[0]
        return ValveOccupancy(duty=self.open_time / width, open_share=self.count_time / width,
                              window=self.window)

    def pair_open_share(self) -> np.ndarray:
        """Per trajectory, the time average of C(n, 2) / C(N, 2) (unnormalized overlap)."""
        N = self.open_time.shape[1]
        k = np.arange(N + 1, dtype=float)
        return (self.count_time @ (k * (k - 1) / 2.0)) / (N * (N - 1) / 2.0) / (
            self.window[1] - self.window[0])

    def metric(self, metric: str, overlap_reference=None) -> np.ndarray:
        """Per-trajectory values of one of :data:`SUMMARY_METRICS`."""
        from . import validation as v
        metric = v.choice(metric, "argument metric", SUMMARY_METRICS)
        if metric == "overlap" and overlap_reference is None:
            v.fail("argument overlap_reference", None, "the orbit's pair-open share (> 0)",
                   "missing for the overlap metric")
        total = self.n_counted
        with np.errstate(invalid="ignore", divide="ignore"):
            if metric == "peak":
                return np.where(total > 0, self.n_sync / np.maximum(total, 1), np.nan)
            if metric == "peak_mean":
                return np.where(total > 0, self.peak_sum / np.maximum(total, 1), np.nan)
        if metric == "peak_max":
            return np.where(total > 0, self.peak_max, np.nan)
        if metric == "overlap":
            return self.pair_open_share() / overlap_reference
        if metric == "chi":
            return self.occupancy().chi()
        if metric == "coincidence":
            return self.occupancy().coincidence()
        raise AssertionError(metric)  # unreachable: checked above

    def dwell_times(self, t_end: float, burn_in: float):
        """The dwell times (:class:`refsync.analysis.sync.DwellTimes`), as the event path's
        :func:`refsync.analysis.sync.dwell_times` gives them."""
        from .analysis.sync import DwellTimes
        ru = self.runs
        sync, csync = ru["sync"].astype(bool), ru["censored_sync"].astype(bool)
        return DwellTimes(sync_s=ru["length_s"][sync], desync_s=ru["length_s"][~sync],
                          sync_peaks=ru["peaks"][sync], desync_peaks=ru["peaks"][~sync],
                          censored_sync_s=ru["censored_s"][csync],
                          censored_desync_s=ru["censored_s"][~csync],
                          n_sync_peaks=int(self.n_sync.sum()),
                          n_desync_peaks=int(self.n_desync.sum()),
                          meta={"burn_in": burn_in, "t_end": t_end})


# Dwell runs each trajectory's buffer holds between two flushes when the kernel folds its
# events itself (no event buffer bounds them then): the kernel stops when it is full and the
# driver moves the runs out, as it does for full event buffers.
RUNS_PER_CALL = 1024


class StreamingSummaries:
    """The accumulators of one run (:mod:`refsync.kernels.summaries`, packed in ``fold``);
    :func:`refsync.simulate` passes ``fold`` to a kernel that folds its events itself, or
    calls :meth:`consume` with a kernel's event buffers, then :meth:`flush_runs` after every
    kernel call and :meth:`finish` at the end.

    ``run_cap``: the dwell runs the buffer holds per trajectory between two flushes (at
    least the events of one call when :meth:`consume` folds buffers: an event completes at
    most one run)."""

    def __init__(self, spec: SummarySpec, n: int, N: int, init_x, init_valves, t0: float,
                 t_end: float, run_cap: int, states: bool):
        from . import validation as v
        from .kernels import summaries as KS
        self.KS = KS
        v.in_range(spec.burn_in, "argument summaries (burn_in)", 0.0, t_end, hi_open=True)
        self.spec, self.t_end, self.N = spec, float(t_end), N
        self.lo = max(float(t0), float(spec.burn_in))
        self.use_p = bool(states)
        lv = spec.levels
        self.classify = lv is not None
        par = np.zeros(KS.FP_COLS)
        par[KS.FP_LO], par[KS.FP_T_END] = self.lo, self.t_end
        if lv is not None:
            par[KS.FP_SYNC], par[KS.FP_SINGLE], par[KS.FP_CLASSIFY] = lv.sync, lv.single, 1.0
        acc_f = np.zeros((n, KS.AF_COLS + 3 * N + 1))
        acc_f[:, KS.AF_LAST_T] = t0
        acc_f[:, KS.AF_PEAK_MAX] = -np.inf
        acc_f[:, KS.AF_INIT_P] = init_x[:, N]
        acc_f[:, KS.AF_EP_START] = t0
        acc_f[:, KS.AF_EP_PEAK] = -np.inf
        acc_f[:, KS.AF_EP_PEAK_T] = t0
        acc_f[:, KS.AF_COLS:KS.AF_COLS + N] = t0          # each valve's last switching
        acc_i = np.zeros((n, KS.AI_COLS + N), dtype=np.int64)
        acc_i[:, KS.AI_COLS:] = init_valves
        n_open = acc_i[:, KS.AI_COLS:].sum(axis=1)
        acc_i[:, KS.AI_N_OPEN] = n_open
        acc_i[:, KS.AI_IN_EP] = n_open > 0       # an episode in progress at t0
        acc_i[:, KS.AI_EP_INITIAL] = n_open > 0
        acc_i[:, KS.AI_RUN_LABEL] = -1
        run_f = np.zeros((n, run_cap))
        run_i = np.zeros((n, run_cap, KS.RI_COLS), dtype=np.int64)
        self.acc_f, self.acc_i = acc_f, acc_i
        self.fold = (par, acc_f, acc_i, run_f, run_i)
        self._runs = []

    def consume(self, ev_real, ev_int, ev_count) -> None:
        """Fold a kernel's event buffers (then :meth:`flush_runs`)."""
        from .kernels.threads import numba_threads_as_set
        numba_threads_as_set()  # reduce_events is a prange loop: numba's threads
        self.KS.reduce_events(ev_real, ev_int, ev_count, self.use_p, self.fold)
        self.flush_runs()

    def flush_runs(self) -> None:
        """Move the completed dwell runs out of the kernel's run buffer."""
        KS = self.KS
        new = self.acc_i[:, KS.AI_RUNS_NEW]
        if not new.any():
            return
        _, _, _, run_f, run_i = self.fold
        if self.classify:  # row slices (a boolean mask over the buffer costs 10 times more)
            rows = np.nonzero(new)[0]
            self._runs.append((np.repeat(rows, new[rows]),
                               np.concatenate([run_f[r, :new[r]] for r in rows]),
                               np.concatenate([run_i[r, :new[r]] for r in rows])))
        new[:] = 0

    def finish(self) -> TrajectorySummaries:
        KS, N = self.KS, self.N
        finish_window(self.fold)
        self.flush_runs()
        if self._runs:
            tr = np.concatenate([p[0] for p in self._runs]).astype(np.int64)
            length = np.concatenate([p[1] for p in self._runs])
            ints = np.concatenate([p[2] for p in self._runs])
        else:
            tr, length = np.zeros(0, dtype=np.int64), np.zeros(0)
            ints = np.zeros((0, KS.RI_COLS), dtype=np.int64)
        # each flush is in trajectory order; several are merged (stable: runs stay in order)
        order = np.argsort(tr, kind="stable") if len(self._runs) > 1 else slice(None)
        have = self.acc_i[:, KS.AI_RUN_LABEL] >= 0 if self.classify else \
            np.zeros(len(self.acc_i), dtype=bool)
        runs = {"trajectory": tr[order], "length_s": length[order],
                "sync": ints[order, KS.RI_LABEL], "peaks": ints[order, KS.RI_PEAKS],
                "censored_trajectory": np.nonzero(have)[0],
                "censored_s": self.t_end - self.acc_f[have, KS.AF_RUN_START],
                "censored_sync": self.acc_i[have, KS.AI_RUN_LABEL]}
        af = self.acc_f
        return TrajectorySummaries(
            window=(self.lo, self.t_end),
            open_time=af[:, KS.AF_COLS + N:KS.AF_COLS + 2 * N].copy(),
            count_time=af[:, KS.AF_COLS + 2 * N:].copy(),
            n_sync=self.acc_i[:, KS.AI_N_SYNC].copy(),
            n_desync=self.acc_i[:, KS.AI_N_DESYNC].copy(),
            peak_sum=af[:, KS.AF_PEAK_SUM].copy(),
            peak_max=af[:, KS.AF_PEAK_MAX].copy(), runs=runs,
            classified=self.classify)


def finish_window(fold) -> None:
    """Close the time integrals of the accumulators ``fold`` at the window's end: the last
    interval of the open-valve count and of each open valve (numpy, once per run: compiled,
    this was 0.6 CPU s of a cold start for a few array operations; the same floats, element
    by element, as the kernels' per-event updates, ``tests/test_summaries.py``)."""
    from .kernels import summaries as KS
    par, acc_f, acc_i = fold[0], fold[1], fold[2]
    lo, t_end = par[KS.FP_LO], par[KS.FP_T_END]
    n, N = acc_i.shape[0], acc_i.shape[1] - KS.AI_COLS
    if n == 0:
        return
    clip = lambda x: np.minimum(np.maximum(x, lo), t_end)  # noqa: E731  (the kernels' _clip)
    ce = min(max(t_end, lo), t_end)
    rows = np.arange(n)
    count_col = KS.AF_COLS + 2 * N + acc_i[:, KS.AI_N_OPEN]
    acc_f[rows, count_col] += ce - clip(acc_f[:, KS.AF_LAST_T])
    acc_f[:, KS.AF_LAST_T] = t_end
    last = acc_f[:, KS.AF_COLS:KS.AF_COLS + N]          # each valve's last switching (a view)
    open_time = acc_f[:, KS.AF_COLS + N:KS.AF_COLS + 2 * N]
    is_open = acc_i[:, KS.AI_COLS:] == 1
    open_time[is_open] += ce - clip(last[is_open])
    last[is_open] = t_end


def empty_fold(N: int):
    """The ``fold`` argument of a kernel call that does not fold (zero-size arrays of the
    types the kernel is compiled for)."""
    from .kernels import summaries as KS
    return (np.zeros(KS.FP_COLS), np.zeros((0, KS.AF_COLS + 3 * N + 1)),
            np.zeros((0, KS.AI_COLS + N), dtype=np.int64), np.zeros((0, 0)),
            np.zeros((0, 0, KS.RI_COLS), dtype=np.int64))
