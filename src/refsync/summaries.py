"""Streaming summaries: the measures of :mod:`refsync.analysis.sync` without the event table.

``simulate(..., summaries=SummarySpec(...))`` folds the kernel's event buffers after every
kernel call (:func:`refsync.kernels.summaries.reduce_events`) into per-trajectory
accumulators of fixed size, whatever the horizon, and builds no event table; the result's
``summaries`` is a :class:`TrajectorySummaries`.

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
  runs), not O(events): the reducer holds at most one call's runs and the driver moves them
  out after each call (the sweep store keeps them as the dwell-time samples).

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


class StreamingSummaries:
    """The accumulators of one run; :func:`refsync.simulate` calls :meth:`consume` after
    every kernel call and :meth:`finish` at the end."""

    def __init__(self, spec: SummarySpec, n: int, N: int, init_x, init_valves, t0: float,
                 t_end: float, ev_cap: int, states: bool):
        from . import validation as v
        from .kernels import summaries as KS
        self.KS = KS
        v.in_range(spec.burn_in, "argument summaries (burn_in)", 0.0, t_end, hi_open=True)
        self.spec, self.t_end = spec, float(t_end)
        self.lo = max(float(t0), float(spec.burn_in))
        self.use_p = bool(states)
        lv = spec.levels
        self.classify = lv is not None
        self.levels = np.array([lv.sync, lv.single] if lv is not None else [0.0, 0.0])
        self.acc_f = np.zeros((n, KS.AF_COLS))
        self.acc_f[:, KS.AF_LAST_T] = t0
        self.acc_f[:, KS.AF_PEAK_MAX] = -np.inf
        self.acc_f[:, KS.AF_INIT_P] = init_x[:, N]
        self.acc_f[:, KS.AF_EP_START] = t0
        self.acc_f[:, KS.AF_EP_PEAK] = -np.inf
        self.acc_f[:, KS.AF_EP_PEAK_T] = t0
        self.acc_i = np.zeros((n, KS.AI_COLS), dtype=np.int64)
        self.valve = np.ascontiguousarray(init_valves, dtype=np.int64).copy()
        n_open = self.valve.sum(axis=1)
        self.acc_i[:, KS.AI_N_OPEN] = n_open
        self.acc_i[:, KS.AI_IN_EP] = n_open > 0       # an episode in progress at t0
        self.acc_i[:, KS.AI_EP_INITIAL] = n_open > 0
        self.acc_i[:, KS.AI_RUN_LABEL] = -1
        self.last_switch = np.full((n, N), float(t0))
        self.open_time = np.zeros((n, N))
        self.count_time = np.zeros((n, N + 1))
        cap = ev_cap // 2 + 1
        self.run_len = np.zeros((n, cap))
        self.run_label = np.zeros((n, cap), dtype=np.int64)
        self.run_peaks = np.zeros((n, cap), dtype=np.int64)
        self._runs = []

    def consume(self, ev_real, ev_int, ev_count) -> None:
        KS = self.KS
        KS.reduce_events(ev_real, ev_int, ev_count, self.use_p, self.lo, self.t_end,
                         self.levels, self.classify, self.acc_f, self.acc_i, self.valve,
                         self.last_switch, self.open_time, self.count_time, self.run_len,
                         self.run_label, self.run_peaks)
        new = self.acc_i[:, KS.AI_RUNS_NEW]
        if self.classify and new.any():
            for r in np.nonzero(new)[0]:
                k = new[r]
                self._runs.append((np.full(k, r, dtype=np.int64), self.run_len[r, :k].copy(),
                                   self.run_label[r, :k].copy(), self.run_peaks[r, :k].copy()))
            new[:] = 0

    def finish(self) -> TrajectorySummaries:
        KS = self.KS
        KS.finish_window(self.lo, self.t_end, self.acc_f, self.acc_i, self.valve,
                         self.last_switch, self.open_time, self.count_time)
        cat = lambda i, dt: (np.concatenate([p[i] for p in self._runs]) if self._runs  # noqa
                             else np.zeros(0, dtype=dt))
        tr, length, label, peaks = cat(0, np.int64), cat(1, float), cat(2, np.int64), \
            cat(3, np.int64)
        order = np.argsort(tr, kind="stable")
        have = self.acc_i[:, KS.AI_RUN_LABEL] >= 0 if self.classify else \
            np.zeros(len(self.acc_i), dtype=bool)
        runs = {"trajectory": tr[order], "length_s": length[order], "sync": label[order],
                "peaks": peaks[order], "censored_trajectory": np.nonzero(have)[0],
                "censored_s": self.t_end - self.acc_f[have, KS.AF_RUN_START],
                "censored_sync": self.acc_i[have, KS.AI_RUN_LABEL]}
        return TrajectorySummaries(
            window=(self.lo, self.t_end), open_time=self.open_time,
            count_time=self.count_time, n_sync=self.acc_i[:, KS.AI_N_SYNC].copy(),
            n_desync=self.acc_i[:, KS.AI_N_DESYNC].copy(),
            peak_sum=self.acc_f[:, KS.AF_PEAK_SUM].copy(),
            peak_max=self.acc_f[:, KS.AF_PEAK_MAX].copy(), runs=runs,
            classified=self.classify)
