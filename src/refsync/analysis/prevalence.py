"""Prevalence of synchronization f(eps): the share of synchronized pressure peaks under
switching noise, with a 95 % confidence interval across trajectories.

:func:`estimate_prevalence` simulates ``n`` trajectories of the noisy system
(:func:`refsync.simulate`, exact event-driven method by default) from the synchronized orbit's
cut-out state (the paper's (0, 0, 15.23), valves closed) where the plant has a stable one, else
from temperatures spread evenly over the bands (:func:`default_start`), and computes, per
trajectory, one of the measures of :mod:`refsync.analysis.sync`:

* ``peak`` (default): the share of synchronized cooling-episode peaks (measure (a));
* ``overlap``: the share of time valves are open together relative to the synchronized orbit
  (measure (b));
* ``phase``: the time-averaged Kuramoto order parameter of the opening phases (measure (c));
* ``chi``: the Golomb-Rinzel synchrony index (measure (d));
* ``coincidence``: the pair co-opening time relative to independent valves (measure (e));
* ``peak_mean``, ``peak_p99``, ``peak_max``: statistics of the episode peaks, bar (measure (f)).

``peak`` and ``overlap`` are relative to the synchronized orbit and refuse a plant without one
(:class:`InputError` naming the others); the rest need no orbit.

``f`` is the mean of the per-trajectory values (each trajectory weighs the same; over the
same horizon they hold nearly the same number of peaks).

Confidence interval (``ci_method``):

* ``"t"`` (default): Student-t on the per-trajectory values,
  f +- t_{0.975, n-1} s / sqrt(n), clipped to [0, 1] for ``peak``, ``phase`` and ``chi``
  and below at 0 for the others (:data:`refsync.analysis.sync.METRIC_UPPER`). Trajectories
  are independent (one random stream each), so the per-trajectory values are i.i.d.; the t
  interval's coverage is checked on synthetic Beta and Bernoulli values in
  ``tests/test_prevalence.py``.
* ``"bca"``: the bias-corrected accelerated bootstrap (:func:`scipy.stats.bootstrap`, 9999
  resamples, seeded by ``seed``), clipped the same way.

When every per-trajectory value is the same (for instance f = 1 for all trajectories at
eps = 0) the interval is [f, f]; with a single usable trajectory it is undefined (NaN, null in
JSON). A trajectory with no complete cooling episode in the counted window has no value and is
left out (``n_valid`` counts the others).

:func:`prevalence_curve` runs a grid of eps with the **same seed and seed_offset for every
eps** (common random numbers): trajectory r draws the same exponential variables at every eps,
which makes differences between neighbouring eps far less noisy than independent seeds would
and the curve smoother; the intervals are still per eps and valid marginally.
"""
from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import validation as v
from ..errors import SimulationError
from ..model.parameters import Plant
from ..noise.thickening import CLOCKS, METHODS, NoiseSpec
from ..results.io import json_ready
from ..summaries import SUMMARY_METRICS, SummarySpec
from .sync import (METRIC_UNITS, METRIC_UPPER, METRICS, ORBIT_FREE_METRICS, ORBIT_METRICS,
                   DwellTimes, _counted, dwell_times, orbit_pair_open_share, orbit_start,
                   spread_start, sync_measure)

CI_METHODS = ("t", "bca")
BATCH = 256  # trajectories simulated at once: bounds the memory of the event tables
EVENT_VALUES = 1 << 26  # values (8 bytes) the event tables of one batch may hold, about
# (fewer trajectories per batch for large plants; at least one)
# Metrics computed from the switching times alone: their runs record no states (for N = 1000
# cases the states at every switching cost far more memory and time than the run).
STATE_FREE_METRICS = ("chi", "coincidence", "phase")
# The metrics of refsync.summaries.SUMMARY_METRICS run with streaming summaries (no event
# table; the same numbers, tests/test_summaries.py); False: every metric takes the table path.
STREAMING = True
STREAMING_BATCH = 4096  # trajectories at once on the streaming path (fixed memory each)


@dataclass
class PrevalenceResult:
    """f(eps) at one eps.

    Attributes
    ----------
    epsilon : degrees C, half-width of the thickened surfaces (float, or one per case).
    f : mean over trajectories of the per-trajectory measure.
    ci_low, ci_high : the confidence interval of f (``confidence``, default 95 %).
    n : trajectories simulated; ``n_valid`` those with a value.
    t_end : s, horizon; ``burn_in`` s, start of the counted window.
    clock : noise clock; ``method`` noise method.
    metric : the measure (:data:`refsync.analysis.sync.METRICS`); ``units`` in ``to_dict``
        (bar for the ``peak_*`` statistics, else a share or ratio).
    per_trajectory : the per-trajectory values.
    dwell : dwell-time summaries (s) of the peak classification (see
        :meth:`refsync.analysis.sync.DwellTimes.summary`); ``dwell_times`` the distributions.
    levels : the peak levels (bar) used; ``overlap_reference`` the orbit's pair-open share.
    seed, seed_offset : the random streams (trajectory r uses child seed_offset + r of seed).
    preset : the plant's name; ``base`` the parameter set its missing values came from (a
        preset name; for a config file its ``preset``, or ``physical`` for a [physical] table).
    init : the initial state (degrees C, bar); ``init_source`` where it came from:
        ``orbit`` (the stable synchronized orbit's cut-out), ``spread`` (temperatures spread
        over the bands: no stable orbit, or heterogeneous cases with an orbit-free metric) or
        ``given``.
    """

    epsilon: float | list
    f: float
    ci_low: float
    ci_high: float
    n: int
    n_valid: int
    t_end: float
    burn_in: float
    clock: str
    method: str
    metric: str
    ci_method: str
    confidence: float
    per_trajectory: np.ndarray
    dwell: dict
    dwell_times: DwellTimes
    levels: dict
    overlap_reference: float | None
    seed: int
    seed_offset: int
    preset: str
    n_peaks: int
    kernel_seconds: float
    wall_seconds: float
    init: list = field(default_factory=list)
    init_source: str = "given"
    base: str = ""
    n_cases: int = 0

    def to_dict(self, per_trajectory: bool = True) -> dict:
        """JSON-ready dict: plain Python numbers, NaN (an undefined value) as None."""
        d = {
            "epsilon": self.epsilon, "f": self.f, "ci_low": self.ci_low, "ci_high": self.ci_high,
            "n": self.n, "n_valid": self.n_valid, "t_end": self.t_end, "burn_in": self.burn_in,
            "clock": self.clock, "method": self.method, "metric": self.metric,
            "ci_method": self.ci_method, "confidence": self.confidence, "seed": self.seed,
            "seed_offset": self.seed_offset, "preset": self.preset, "n_peaks": self.n_peaks,
            "dwell": dict(self.dwell), "levels": dict(self.levels),
            "overlap_reference": self.overlap_reference, "init": list(self.init),
            "init_source": self.init_source, "base": self.base, "n_cases": self.n_cases,
            "units": METRIC_UNITS.get(self.metric, ""),
            "kernel_seconds": self.kernel_seconds, "wall_seconds": self.wall_seconds,
        }
        if per_trajectory:
            d["per_trajectory"] = [float(x) for x in self.per_trajectory]
        return json_ready(d)




def confidence_interval(values, method: str = "t", confidence: float = 0.95,
                        upper: float | None = 1.0, seed: int = 0,
                        lower: float | None = 0.0) -> tuple[float, float, float]:
    """(mean, low, high) of i.i.d. per-trajectory values (NaN ignored); see the module
    docstring. ``upper`` and ``lower`` clip the interval (None: no clip; by default a share's
    [0, 1])."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    mean = float(np.mean(x))
    if len(x) < 2:
        return mean, math.nan, math.nan
    if np.all(x == x[0]):
        return mean, mean, mean
    if method == "t":
        # the Student-t quantile, scipy.special.stdtrit's (scipy.stats.t.ppf calls the same;
        # importing scipy.stats costs each sweep worker about 0.6 s), kept between processes
        # (refsync.analysis.t_quantile: importing scipy.special is 0.2 to 0.29 s)
        from .t_quantile import t_quantile
        half = t_quantile(len(x) - 1, 0.5 + confidence / 2) * np.std(x, ddof=1) / \
            math.sqrt(len(x))
        lo, hi = mean - half, mean + half
    elif method == "bca":
        from scipy import stats
        res = stats.bootstrap((x,), np.mean, confidence_level=confidence, method="BCa",
                              n_resamples=9999, random_state=np.random.default_rng(seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return confidence_interval(x, "t", confidence, upper, lower=lower)
    else:
        v.choice(method, "argument ci_method", CI_METHODS)
    if lower is not None:
        lo = max(lo, lower)
    if upper is not None:
        hi = min(hi, upper)
    return mean, float(lo), float(hi)


def _noise(noise, clock: str | None = None) -> NoiseSpec:
    if isinstance(noise, NoiseSpec):
        return noise
    if isinstance(noise, (list, tuple, np.ndarray)):
        eps = tuple(float(e) for e in noise)
    else:
        eps = v.in_range(noise, "argument noise (epsilon)", 0.0, None)
    return NoiseSpec(epsilon=eps, clock=clock or "distance")


def reference_context(plant: Plant, metric: str, orbit=None, levels=None,
                      overlap_reference=None, source: str = "argument metric"):
    """The orbit, peak levels and overlap reference a prevalence estimate needs, each None
    where the plant has none. They depend on the plant only and are cached per plant (a sweep
    calls :func:`estimate_prevalence` many times with the same plant).

    The orbit-relative metrics (``peak``, ``overlap``) need the synchronized orbit: without
    one they raise :class:`InputError` naming ``source`` and the orbit-free metrics. The
    orbit-free metrics need none of the three (the start is chosen by :func:`default_start`).
    """
    try:
        hash(plant)
        refs, overlap = _references, _overlap_reference
    except TypeError:  # a plant built with unhashable fields: no cache
        refs, overlap = _references.__wrapped__, _overlap_reference.__wrapped__
    if (orbit is None or levels is None) and metric in ORBIT_METRICS:
        try:
            c_orbit, c_levels = refs(plant)
        except SimulationError as exc:
            v.fail(source, metric, "an orbit-free metric: " + ", ".join(ORBIT_FREE_METRICS),
                   f"relative to the synchronized orbit, which plant {plant.name!r} does "
                   f"not have ({exc})")
        orbit = orbit if orbit is not None else c_orbit
        levels = levels if levels is not None else c_levels
    if metric == "overlap" and overlap_reference is None:
        overlap_reference = overlap(plant)
    return orbit, levels, overlap_reference


def default_start(plant: Plant, orbit=None) -> tuple[list[float], str]:
    """The initial state used without ``init``, and where it comes from.

    * ``"orbit"``: the synchronized orbit's cut-out state, when the plant has an asymptotically
      stable one: ``orbit`` when given (the orbit-relative metrics compute it); else, for
      identical cases, the orbit on the diagonal (:func:`synchronized_start`);
    * ``"spread"``: otherwise (an unstable or no synchronized orbit, or heterogeneous cases
      with an orbit-free metric, whose orbit search follows up to 4000 periods), temperatures
      spread evenly over each case's band (:func:`refsync.analysis.sync.spread_start`).
    """
    if orbit is not None:
        if orbit.stable:
            return orbit_start(plant, orbit), "orbit"
    elif plant.identical_cases():
        try:
            hash(plant)
            start, stable = synchronized_start(plant)
        except TypeError:
            start, stable = synchronized_start.__wrapped__(plant)
        if stable:
            return start, "orbit"
    return spread_start(plant), "spread"


@functools.lru_cache(maxsize=64)
def synchronized_start(plant: Plant) -> tuple[list[float] | None, bool]:
    """For identical cases: the cut-out state of the synchronized orbit (degrees C, bar) and
    whether it is asymptotically stable, without the N-case orbit search (whose root finding
    simulates all N cases ~100 times: minutes for N = 1000).

    On the diagonal the N cases move as one, so the orbit is that of two cases with the
    pressure step N m / 2 each (the same total N m): found by :func:`find_orbit` on that
    plant (for N = 2 it is the plant itself). The offset multiplier is then measured on the
    N-case plant from that orbit, as :func:`find_orbit` does; stable when both multipliers
    are below 1 in modulus. ``(None, False)`` when there is no orbit.
    """
    import dataclasses
    from .orbit import find_orbit
    N, c = plant.n_cases, plant.cases[0]
    reduced = plant if N == 2 else plant.replace(cases=(dataclasses.replace(c, m=c.m * N / 2),) * 2)
    try:
        o = find_orbit(reduced)
        start = orbit_start(reduced, o)
        start = [start[0]] * N + [start[-1]]
        if N == 2:
            return start, bool(o.stable)
        mult = _offset_multiplier(plant, start[-1], o.period_s, 1e-5)
    except SimulationError:
        return None, False
    return start, bool(abs(mult) < 1.0 and abs(o.pressure_multiplier) < 1.0)


def _offset_multiplier(plant: Plant, p_star: float, period: float, offset: float) -> float:
    """The per-period contraction of a small offset of case 2 from the others, measured as
    :func:`refsync.analysis.orbit.find_orbit` does (median ratio of successive opening lags
    after the first period), from a run that records no states: the states of N = 1000 cases
    at every switching cost far more than the run."""
    from ..simulation import simulate
    from .orbit import opening_lags
    c = plant.cases[0]
    state = [c.T_l] * plant.n_cases + [p_star]
    state[1] = c.T_l + offset
    run = simulate(plant, 9.0 * period, [state], record_states=False, progress=False,
                   table="numpy")
    lags = opening_lags(run.events, plant.n_cases, case=2)[:7]
    merged = np.nonzero(lags == 0.0)[0]
    lags = lags[: merged[0]] if len(merged) else lags
    if len(lags) < 4:
        raise SimulationError("could not follow the offset between the cases for 4 periods")
    return float(np.median(lags[2:] / lags[1:-1]))


@functools.lru_cache(maxsize=64)
def _references(plant: Plant):
    from .levels import peak_levels
    from .orbit import find_orbit
    orbit = find_orbit(plant)
    return orbit, peak_levels(plant, orbit)


@functools.lru_cache(maxsize=64)
def _overlap_reference(plant: Plant) -> float:
    return orbit_pair_open_share(plant, _references(plant)[0])


def estimate_prevalence(plant: Plant, noise, n: int = 20, t_end: float = 2e5, seed: int = 1,
                        init=None, burn_in: float = 0.0, metric: str = "peak",
                        threads: int | None = None, seed_offset: int = 0, *, valves=None,
                        ci_method: str = "t", confidence: float = 0.95, orbit=None, levels=None,
                        overlap_reference=None, interval: bool = True) -> PrevalenceResult:
    """Estimate the prevalence of synchronization f at one noise level.

    Parameters
    ----------
    plant : the plant (at least two cases).
    noise : a :class:`~refsync.noise.thickening.NoiseSpec`, or eps (degrees C; distance clock).
    n : number of trajectories (>= 1).
    t_end : s, horizon [0, t_end] (finite, > 0).
    seed : seed of the random streams; ``seed_offset`` the index of the first trajectory's stream.
    init : initial state T_1..T_N (degrees C), P (bar); default (:func:`default_start`) the
        synchronized orbit's cut-out state (0, 0, 15.23 for the paper preset) where the plant
        has a stable one, else temperatures spread evenly over each case's band; valves closed
        (``valves`` to change them). The result's ``init_source`` says which.
    burn_in : s, count only episodes peaking (and time) in [burn_in, t_end]; 0 <= burn_in < t_end.
    metric : one of :data:`refsync.analysis.sync.METRICS`: relative to the synchronized orbit
        ``peak`` (default), ``overlap``; orbit-free ``chi``, ``coincidence``, ``phase``,
        ``peak_mean``, ``peak_p99``, ``peak_max`` (see :mod:`refsync.analysis.sync`).
    threads : kernel threads (default all cores).
    ci_method : ``t`` (Student-t, default) or ``bca`` (bootstrap); ``confidence`` its level.
    orbit, levels, overlap_reference : precomputed reference quantities (optional).
    interval : False leaves ``ci_low`` and ``ci_high`` NaN (f is the mean all the same), for
        a caller that computes the interval elsewhere (a sweep's chunk threads: the first
        interval imports scipy.special, 0.15 s during which both chunk threads would wait).

    Returns
    -------
    PrevalenceResult
    """
    from ..simulation import simulate
    started = time.perf_counter()
    plant = plant.validated()
    metric = v.choice(metric, "argument metric", METRICS)
    ci_method = v.choice(ci_method, "argument ci_method", CI_METHODS)
    confidence = v.in_range(confidence, "argument confidence", 0.0, 1.0, lo_open=True, hi_open=True)
    n = v.as_int(n, "argument n", 1, 10_000_000)
    t_end = v.in_range(t_end, "argument t_end", 0.0, 1e15, lo_open=True)
    burn_in = v.in_range(burn_in, "argument burn_in", 0.0, t_end, hi_open=True)
    seed = v.as_int(seed, "argument seed", 0)
    seed_offset = v.as_int(seed_offset, "argument seed_offset", 0)
    noise = _noise(noise).validated(plant)
    if plant.n_cases < 2:
        v.fail("plant", plant.n_cases, "at least 2 display cases (a synchronization measure)",
               "too few cases")
    orbit, levels, overlap_reference = reference_context(plant, metric, orbit, levels,
                                                         overlap_reference)
    if init is None:
        init, init_source = default_start(plant, orbit)
    else:
        init_source = "given"
    values, dwell_parts, kernel, n_peaks = [], [], 0.0, 0
    states = metric not in STATE_FREE_METRICS
    batch = _batch_size(plant, t_end, states)
    streaming = STREAMING and metric in SUMMARY_METRICS
    if streaming:  # no event tables: the batch only bounds the kernel's buffers
        batch = min(n, STREAMING_BATCH)
    for lo in range(0, n, batch):
        m = min(batch, n - lo)
        run = simulate(plant, t_end, init if np.ndim(init) == 1 or np.shape(init)[0] == 1
                       else np.asarray(init)[lo:lo + m], valves=valves, noise=noise, n=m, seed=seed,
                       threads=threads, seed_offset=seed_offset + lo, progress=False,
                       record_states=states,
                       summaries=SummarySpec(burn_in, levels if states else None, states)
                       if streaming else None, table="numpy" if streaming else "pandas")
        kernel += run.kernel_seconds
        if streaming:
            sm = run.summaries
            values.append(sm.metric(metric, overlap_reference))
            n_peaks += int(sm.n_counted.sum())
            dwell_parts.append(sm.dwell_times(t_end, burn_in) if levels is not None and states
                               else _no_dwell(t_end, burn_in))
            continue
        vals, episodes = sync_measure(run, metric, t_end, levels=levels,
                                      overlap_reference=overlap_reference, burn_in=burn_in)
        values.append(vals)
        n_peaks += len(_counted(episodes, burn_in, t_end))
        dwell_parts.append(dwell_times(episodes, levels, t_end, burn_in)
                           if levels is not None and states else _no_dwell(t_end, burn_in))
    per = np.concatenate(values)
    dwell = _merge_dwell(dwell_parts)
    if interval:
        f, ci_lo, ci_hi = confidence_interval(per, ci_method, confidence, METRIC_UPPER[metric],
                                              seed)
    else:
        finite = per[np.isfinite(per)]
        f, ci_lo, ci_hi = float(np.mean(finite)) if len(finite) else math.nan, math.nan, math.nan
    eps = noise.eps_array(plant)
    return PrevalenceResult(
        epsilon=float(eps[0]) if np.all(eps == eps[0]) else eps.tolist(), f=f, ci_low=ci_lo,
        ci_high=ci_hi, n=n, n_valid=int(np.isfinite(per).sum()), t_end=t_end, burn_in=burn_in,
        clock=noise.clock, method=noise.method, metric=metric, ci_method=ci_method,
        confidence=confidence, per_trajectory=per, dwell=dwell.summary(), dwell_times=dwell,
        levels=levels.to_dict() if levels is not None else {},
        overlap_reference=overlap_reference, seed=seed,
        seed_offset=seed_offset, preset=plant.name, n_peaks=int(n_peaks), kernel_seconds=kernel,
        wall_seconds=time.perf_counter() - started,
        init=np.asarray(init, dtype=float).tolist(), init_source=init_source,
        base=getattr(plant, "base", "") or plant.name, n_cases=plant.n_cases)


def _batch_size(plant: Plant, t_end: float, states: bool) -> int:
    """Trajectories simulated at once: at most :data:`BATCH`, and few enough that their event
    tables stay near :data:`EVENT_VALUES` values (two switchings per case per closed phase,
    the shortest period there is; a table with states holds N + 6 values per switching)."""
    t_closed = min(math.log((c.b / c.a - c.T_l) / (c.b / c.a - c.T_u)) / c.a
                   for c in plant.cases)
    per_trajectory = 2.0 * plant.n_cases * (t_end / t_closed + 1.0) * (
        plant.n_cases + 6 if states else 5)
    return int(max(1, min(BATCH, EVENT_VALUES // per_trajectory)))


def _no_dwell(t_end: float, burn_in: float) -> DwellTimes:
    """Empty dwell times: without the orbit's peak levels there is no classification."""
    f, i = np.zeros(0), np.zeros(0, dtype=np.int64)
    return DwellTimes(sync_s=f, desync_s=f, sync_peaks=i, desync_peaks=i, censored_sync_s=f,
                      censored_desync_s=f, n_sync_peaks=0, n_desync_peaks=0,
                      meta={"burn_in": burn_in, "t_end": t_end})


def _merge_dwell(parts: list[DwellTimes]) -> DwellTimes:
    if len(parts) == 1:
        return parts[0]
    return DwellTimes.concatenate([vars(p) for p in parts],
                                  sum(p.n_sync_peaks for p in parts),
                                  sum(p.n_desync_peaks for p in parts), meta=parts[0].meta)


def validate_epsilons(epsilons, plant: Plant, source: str = "argument epsilons") -> list[float]:
    """A non-empty, strictly increasing list of eps (degrees C), each in [0, half the narrowest
    band) and below the closed-case margin b/a - T_u."""
    eps = v.float_list(epsilons, source)
    for e in eps:
        NoiseSpec(epsilon=e).eps_array(plant, source=source)
    for a, b in zip(eps, eps[1:]):
        if b == a:
            v.fail(source, b, "distinct values (no duplicates)", "duplicated")
        if b < a:
            v.fail(source, ",".join(f"{x:g}" for x in eps), "an increasing list", "not sorted")
    return eps


def prevalence_curve(plant: Plant, epsilons, clock: str = "distance", n: int = 20,
                     t_end: float = 2e5, seed: int = 1, init=None, burn_in: float = 0.0,
                     metric: str = "peak", threads: int | None = None, seed_offset: int = 0, *,
                     method: str = "exact", dt: float | None = None, ci_method: str = "t",
                     confidence: float = 0.95, source: str = "argument epsilons",
                     progress=None, metric_source: str = "argument metric"
                     ) -> list[PrevalenceResult]:
    """f(eps) on a grid of eps (degrees C, strictly increasing), one
    :class:`PrevalenceResult` each, with common random numbers (the same ``seed`` and
    ``seed_offset`` at every eps; see the module docstring). ``clock``, ``method`` and ``dt``
    define the noise; the other arguments are those of :func:`estimate_prevalence`.
    ``progress`` is called with each result as it is done; ``source`` and ``metric_source``
    name the eps grid and the metric in error messages."""
    plant = plant.validated()
    eps = validate_epsilons(epsilons, plant, source)
    v.choice(clock, "argument clock", CLOCKS)
    v.choice(method, "argument method", METHODS)
    metric = v.choice(metric, "argument metric", METRICS)
    if plant.n_cases < 2:
        v.fail("plant", plant.n_cases, "at least 2 display cases (a synchronization measure)",
               "too few cases")
    orbit, levels, ref = reference_context(plant, metric, source=metric_source)
    out = []
    for e in eps:
        res = estimate_prevalence(plant, NoiseSpec(epsilon=e, clock=clock, method=method, dt=dt),
                                  n=n, t_end=t_end, seed=seed, init=init, burn_in=burn_in,
                                  metric=metric, threads=threads, seed_offset=seed_offset,
                                  ci_method=ci_method, confidence=confidence, orbit=orbit,
                                  levels=levels, overlap_reference=ref)
        out.append(res)
        if progress is not None:
            progress(res)
    return out


def non_increasing_within_ci(results: list[PrevalenceResult]) -> bool:
    """True when f is non-increasing over the grid within the intervals: for every pair of eps
    i < j the interval at j does not lie entirely above the interval at i."""
    for i, a in enumerate(results):
        for b in results[i + 1:]:
            if b.ci_low > a.ci_high:
                return False
    return True
