"""The Python API of the simulation: validate, run the compiled kernel in chunks, wrap the
arrays into a :class:`SimulationResult` with provenance."""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from . import __version__
from . import validation as v
from .errors import SimulationError, ZenoError
from .kernels import ahead as KA
from .kernels import ensemble as K
from .kernels import layout as LY
from .kernels import small as SK
from .noise.streams import seed_states
from .model.parameters import Plant
from .model.remedies import Remedy
from .noise.thickening import CLOCK_CODE, METHOD_CODE, NoiseSpec
from .results.simulation_result import SimulationResult

EVENTS_PER_CALL = 8192       # event buffer per trajectory and kernel call (at most)
SAMPLES_PER_CALL = 65536     # sample buffer per trajectory and kernel call (at most)
BUFFER_VALUES = 1 << 25      # all trajectories' buffers together hold at most ~32 M values
                             # (256 MB); full buffers are flushed and the kernel resumes

# --- kernel dispatch (docs/performance.md) -------------------------------------------------
# "auto": the event-queue kernel (kernels/queue.py, cost per event independent of N) for the
# exact method with the distance clock, and for the exact method without noise (eps = 0 for
# every case: the clock does not matter, and every clock then gives bit-identical events);
# the dense kernel (kernels/ensemble.py) otherwise; of the event-queue runs, those with at
# most SMALL_MAX_CASES cases, no rack and no remedy (distance clock or eps = 0) take the
# small-N scan (kernels/small.py; faster than the event queue up to N = 6, as fast at 7,
# docs/performance.md), and so do those runs under the time and arclength clocks with noise
# (kernels/small_clock.py: thinning of the hazard; otherwise the time clock runs on the event
# queue, and arclength on the event queue's kernels/queue_arc.py where queue_arc.eligible
# holds, else on the dense kernel). "dense" forces the dense kernel, "queue" the event
# queue where it applies, "small" the small-N scans where they apply whatever N (tests compare
# them). Both remedies (dither, lockout) run on the dense and event-queue kernels.
KERNEL = "auto"
SMALL_MAX_CASES = 6
# s; how long a first run waits, once its kernel is compiled, for the child compiling the
# kernel's callees ahead (kernels/ahead.py) before stopping it: the kernel no longer needs them.
AHEAD_WAIT_S = 2.0


LAST_KERNEL_STATS: dict = {}  # which kernel the last simulate() ran, and its counters


def _use_small_kernel(method: int, clock: int, eps, n_cases: int, has_rack: bool = False,
                      remedy: Remedy | None = None) -> bool:
    """Whether the run takes a small-N scan (exact method, no rack, no remedy, N up to
    SMALL_MAX_CASES): kernels/small.py, or kernels/small_clock.py where
    :func:`_use_small_clock_kernel` says so."""
    if KERNEL not in ("auto", "small") or has_rack or remedy is not None:
        return False
    return method == K.METHOD_EXACT and (n_cases <= SMALL_MAX_CASES or KERNEL == "small")


def _use_small_clock_kernel(clock: int, eps) -> bool:
    """Of the small-N runs, those of the time and arclength clocks with noise (eps > 0 for a
    case) take kernels/small_clock.py; the distance clock and noise-free runs (any clock:
    bit-identical events) kernels/small.py."""
    return clock != K.CLOCK_DISTANCE and bool(np.any(eps > 0))


def _use_queue_kernel(method: int, clock: int, eps, has_rack: bool = False,
                      remedy: Remedy | None = None) -> bool:
    if KERNEL == "dense":
        return False
    if has_rack and not QUEUE_RACK:
        return False
    if remedy is not None and clock == K.CLOCK_TIME and np.any(eps > 0):
        # The queue kernel's closed-form time-clock switching of a closed valve knows neither
        # dither's band offsets nor lockout's deferrals: those runs take the dense kernel.
        return False
    # The event queue runs the distance and time clocks (issue 12); arclength's speed couples
    # every case at every instant: it runs kernels/queue_arc.py where that kernel's speed
    # bound and O(1) speed hold (queue_arc.eligible, checked by simulate), else the dense
    # kernel.
    return method == K.METHOD_EXACT and (clock in (K.CLOCK_DISTANCE, K.CLOCK_TIME)
                                         or not np.any(eps > 0))


# queue_arc's cost per candidate grows with its rate groups (cases sharing a, k and g): at
# N = 1000 (benchmarks/arclength_groups.py) 4.8e5 events/s with 1 group, 2.4e5 with 8, 8.3e4
# with 32; with every case its own group no faster than the dense kernel, and 30 times slower
# on a heterogeneous plant (docs/performance.md). It takes plants with at most this many
# groups and at least ARC_CASES_PER_GROUP cases per group.
ARC_MAX_GROUPS = 32
ARC_CASES_PER_GROUP = 8
# A plant with a rack takes queue_arc from this many cases (the store preset: 7.8e5 against
# 1.1e6 events/s on the dense kernel at 2 cases, 6.2e5 against 4.2e5 at 4).
ARC_RACK_MIN_CASES = 4


def _few_rate_groups(cases) -> bool:
    n_groups = _queue_arc().rate_groups(cases)[1].shape[0]  # the groups the kernel forms
    return n_groups == 1 or (n_groups <= ARC_MAX_GROUPS
                             and n_groups * ARC_CASES_PER_GROUP <= cases.shape[0])


def _queue_arc():
    from .kernels import queue_arc  # imported where a run may take it
    return queue_arc


QUEUE_RACK = True  # whether the event-queue kernel runs plants with a rack
# Streaming summaries on the event-queue kernel: it folds each event into the accumulators in
# its event loop (kernels/summaries.py's fold_event) and records nothing. False: it records
# into its buffers and they are folded after each call, as on the dense kernel (tests compare
# the two).
FUSED_SUMMARIES = True


def _record_kernel_stats(use_queue: bool, qstats, use_small: bool = False,
                        small_clock: bool = False) -> None:
    LAST_KERNEL_STATS.clear()
    LAST_KERNEL_STATS["kernel"] = ("small_clock" if small_clock else "small") if use_small \
        else "queue" if use_queue else "dense"
    if use_queue and not use_small:
        LAST_KERNEL_STATS.update({k: int(v_) for k, v_ in zip(LY.QSTATS, qstats.sum(axis=0))})
# --- end of kernel dispatch ----------------------------------------------------------------


def set_threads(threads: int | None, source: str = "argument threads") -> int:
    """Set the number of kernel threads; None keeps the current setting (all cores unless set
    before). Returns the number in use."""
    import numba

    from .kernels.threads import kernel_threads, set_kernel_threads
    if threads is None:
        return kernel_threads()
    threads = v.as_int(threads, source, 1, numba.config.NUMBA_NUM_THREADS)
    set_kernel_threads(threads)
    return threads


def validate_init(plant: Plant, init, valves=None, eps=None, source: str = "argument init",
                  valves_source: str = "argument valves"):
    """Initial states as arrays (n_or_1, N + 1) and valves (n_or_1, N), checked against the bands."""
    N = plant.n_cases
    if isinstance(init, str):
        x = np.array([v.float_list(init, source, N + 1)])
    else:
        x = np.atleast_2d(np.asarray(init, dtype=float))
        if x.shape[-1] != N + 1:
            v.fail(source, list(np.ravel(init)), f"{N + 1} values (T_1..T_{N}, P)",
                   f"of length {x.shape[-1]}")
        for val in x.ravel():
            v.as_float(val, source)
    if valves is None:
        d = np.zeros((x.shape[0], N), dtype=np.int8)
    else:
        vs = v.float_list(valves, valves_source, N) if isinstance(valves, str) else np.ravel(valves)
        d = np.atleast_2d(np.asarray(vs, dtype=float))
        if d.shape[-1] != N or not np.isin(d, (0, 1)).all():
            v.fail(valves_source, valves, f"{N} values, each 0 or 1", "malformed")
        d = np.broadcast_to(d, (x.shape[0], N)).astype(np.int8)
    eps = np.zeros(N) if eps is None else eps
    for row in x:
        for i, c in enumerate(plant.cases):
            lo, hi = c.T_l, c.T_u
            if not (lo <= row[i] <= hi):
                v.fail(f"{source} (T_{i + 1})", float(row[i]),
                       f"[{lo:g}, {hi:g}] degrees C, the band of case {i + 1}", "outside the band")
        if row[N] < 0:
            v.fail(f"{source} (P)", float(row[N]), "P >= 0 bar", "negative")
    return x, d


def pack_plant(plant: Plant, eps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant as the kernels' packed arrays (:mod:`refsync.kernels.layout`): the per-case
    table ``cases`` [N, CASE_COLS], the per-stage table ``stages`` [K + 1, STAGE_COLS] (one
    row, the fixed (alpha, beta), without a rack) and the controller ``control`` [CTRL_COLS]."""
    cases = LY.case_table(plant, eps)
    control = np.zeros(LY.CTRL_COLS)
    control[[LY.CTRL_P_ON, LY.CTRL_P_OFF]] = math.inf, -math.inf
    rack = plant.compressor
    if rack is None:
        stages = np.array([[plant.alpha, plant.beta]], dtype=np.float64)
    else:
        s = np.arange(rack.stages + 1)
        stages = np.column_stack([[rack.alpha(int(i)) for i in s],
                                  [rack.beta(int(i)) for i in s]]).astype(np.float64)
        control[LY.CTRL_P_ON] = rack.p_on
        control[LY.CTRL_P_OFF] = rack.p_off
        control[LY.CTRL_MIN_STEP] = rack.min_step_s
    return cases, np.ascontiguousarray(stages), control


def _initial_stages(plant: Plant, stages, n: int) -> np.ndarray:
    rack = plant.compressor
    if rack is None:
        if stages is not None:
            v.fail("argument stages", stages, "None (the plant has no compressor rack)",
                   "given for a plant without [compressor]")
        return np.zeros(n, dtype=np.int64)
    if stages is None:
        return np.full(n, int(rack.start_stages), dtype=np.int64)
    vals = np.atleast_1d(np.asarray(stages))
    if vals.size not in (1, n):
        v.fail("argument stages", list(vals.ravel()), f"one value or n={n} values",
               f"of length {vals.size}")
    out = np.array([v.as_int(x, "argument stages", 0, rack.stages) for x in vals.ravel()],
                   dtype=np.int64)
    return np.broadcast_to(out, (n,)).copy()


def simulate(plant: Plant, t_end: float, init, *, valves=None, noise: NoiseSpec | None = None,
             n: int = 1, seed: int = 0, threads: int | None = None, sample_dt: float | None = None,
             t0: float = 0.0, record_events: bool = True, record_states: bool = True,
             progress: bool | None = None, seed_offset: int = 0,
             stages=None, layout: str = "wide", summaries=None,
             remedy: Remedy | None = None, table: str = "pandas") -> SimulationResult:
    """Simulate ``n`` trajectories of the plant on [t0, t_end] seconds.

    Parameters
    ----------
    plant : the plant (see :func:`refsync.preset`, :func:`refsync.load_config`).
    t_end : s, end of the horizon (> t0).
    init : initial state T_1, ..., T_N (degrees C), P (bar); one row, or one row per trajectory.
    valves : initial valves (0/1 per case), default all closed (the paper's convention).
    noise : switching noise; default none (the deterministic hybrid system).
    n : number of trajectories.
    seed : integer seed; trajectory r uses child r of ``SeedSequence(seed)`` whatever the
        number of threads.
    threads : kernel threads (default all cores).
    sample_dt : s, record the state every ``sample_dt`` seconds from t0 as well.
    record_events, record_states : keep the event table (and the state at each event).
    progress : show a progress bar (default: when stderr is a terminal).
    stages : plants with a compressor rack only: stages running at t0, one value or one per
        trajectory (default ``plant.compressor.start_stages``).
    layout : ``wide`` (``T_1 .. T_N`` at every event), ``narrow`` (the switching case's ``T``
        and ``P`` only; memory O(events)) or ``auto`` (wide up to 16 cases); see
        :mod:`refsync.results.events`.
    summaries : a :class:`refsync.summaries.SummarySpec`: fold the events into fixed-size
        per-trajectory summaries as they come (the result's ``summaries``) and build no event
        table (``events`` is then empty); ``record_events`` and ``record_states`` are ignored.
    remedy : a de-synchronizing remedy (:class:`refsync.model.remedies.Remedy`: ``dither``
        or ``lockout``), default none (bit-identical to the plant without one); exact method
        only. The event table keeps its columns: a dithered band shows in T at each switching.
    table : ``pandas`` (default): ``events`` is a DataFrame; ``numpy``: a dict of the same
        columns as numpy arrays, in the same order (rows sorted by trajectory, then jump), built
        without importing pandas (0.35 to 0.5 s): the orbit and peak-level searches run about
        20 short simulations and need only arrays, so a sweep never loads pandas.

    Returns
    -------
    SimulationResult
        With a rack the event table gains the column ``stages`` (stages running after each
        event) and stage changes are rows with ``case = 0`` (``valve`` 1: a start, 0: a
        stop); the result's ``final_stages`` holds the stages running at t_end.
    """
    plant = plant.validated()
    noise = (noise or NoiseSpec()).validated(plant)
    eps = noise.eps_array(plant)
    t0 = v.as_float(t0, "argument t0")
    t_end = v.in_range(t_end, "t_end", t0, 1e15, lo_open=True)
    n = v.as_int(n, "n", 1, 10_000_000)
    seed = v.as_int(seed, "seed", 0)
    if sample_dt is not None:
        sample_dt = v.in_range(sample_dt, "sample_dt", 0.0, None, lo_open=True)
        if (t_end - t0) / sample_dt > 5e8 / n:
            v.fail("sample_dt", sample_dt, f">= {(t_end - t0) * n / 5e8:g} s for this horizon "
                   "and n (at most 5e8 samples in all)", "too small")
    table = v.choice(table, "argument table", ("pandas", "numpy"))
    from .results import events as EV
    layout = EV.resolve_layout(layout, plant.n_cases,
                               rack=getattr(plant, "compressor", None) is not None)
    if summaries is not None:  # the events are folded into the summaries; nothing is kept
        record_events, record_states, layout = True, bool(summaries.states), "wide"
    narrow = record_events and record_states and layout == "narrow"
    if narrow:  # the kernel records no states; add_switching_state computes T and P after
        record_states = False
    set_threads(threads)
    x0, d0 = validate_init(plant, init, valves, eps)
    if x0.shape[0] not in (1, n):
        v.fail("argument init", x0.shape[0], f"1 or n={n} rows", "a wrong number of rows")
    N = plant.n_cases
    cases, stage_table, control = pack_plant(plant, eps)
    has_rack = plant.compressor is not None
    clock = CLOCK_CODE[noise.clock]
    method = METHOD_CODE[noise.method]
    if has_rack and method != K.METHOD_EXACT:
        v.fail("method", noise.method, "exact (the sampled method does not model the "
               "compressor rack)", "not supported with [compressor]")
    start_stages = _initial_stages(plant, stages, n)
    if remedy is not None:
        if not isinstance(remedy, Remedy):
            v.fail("argument remedy", remedy, "a refsync Remedy(kind, level, max_overshoot)",
                   "not a Remedy")
        remedy = remedy.validated(plant, eps)
        if method != K.METHOD_EXACT:
            v.fail("method", noise.method, "exact (remedies are simulated by the exact "
                   "method only)", f"not supported with the {remedy.kind} remedy")
        control[[LY.CTRL_REMEDY, LY.CTRL_REM_LEVEL, LY.CTRL_REM_OVER]] = \
            remedy.code, remedy.level, remedy.max_overshoot

    x = np.ascontiguousarray(np.broadcast_to(x0, (n, N + 1)), dtype=np.float64).copy()
    valve = np.ascontiguousarray(np.broadcast_to(d0, (n, N))).astype(np.int8).copy()
    init_x = x.copy()
    init_v = valve.copy()
    clock_state = np.zeros((n, LY.CLK_COLS))
    clock_state[:, LY.CLK_T] = t0
    clock_state[:, LY.CLK_TIMER] = math.inf  # no stage change has happened yet
    clock_state[:, [LY.CLK_OPEN_LAST, LY.CLK_OPEN_OTHER]] = -math.inf  # nor a valve opening
    counts = np.zeros((n, LY.CNT_COLS), dtype=np.int64)
    counts[:, LY.CNT_OPEN_CASE] = -1
    counts[:, LY.CNT_STAGES] = start_stages
    noise_state = np.zeros((n, LY.NOISE_ROWS, N))
    rng = seed_states(seed, n, seed_offset)
    dt = float(noise.dt or 0.0)
    sdt = float(sample_dt or 0.0)
    times = np.array([t0, t_end, dt, sdt], dtype=np.float64)
    if control[LY.CTRL_REMEDY] == LY.REM_DITHER:  # the only remedy drawing at the start
        K.init_remedy(control, noise_state, rng)  # (compiled only then: 0.5 s cold)
    use_small = _use_small_kernel(method, clock, eps, N, has_rack, remedy)
    small_clock = use_small and _use_small_clock_kernel(clock, eps)
    # A first run (the kernel not in numba's cache yet): a forked child compiles the kernel's
    # costliest non-inlined callees meanwhile (kernels/ahead.py); it is waited for after the
    # first kernel call, and stopped if this call fails before.
    if small_clock:
        from .kernels import small_clock as SCK  # imported where a run takes it
    ahead = KA.start("small_clock", SCK.run_one_small_clock) if small_clock else \
        KA.start("small", SK.run_one_small) if use_small else KA.forked.Child(None)
    with ahead:
        K.init_levels(method, clock, cases, x, valve, noise_state, rng)
        use_queue = use_small or _use_queue_kernel(method, clock, eps, has_rack, remedy) or (
            KERNEL != "dense" and method == K.METHOD_EXACT and clock == K.CLOCK_ARCLENGTH
            # (with a rack its pressure bound is loose: the dense kernel is faster below
            # ARC_RACK_MIN_CASES, 1.1e6 against 7.8e5 events/s at 2; docs/performance.md)
            and (not has_rack or N >= ARC_RACK_MIN_CASES or KERNEL == "queue")
            and (KERNEL == "queue" or _few_rate_groups(cases))
            and _queue_arc().eligible(cases, stage_table, control, remedy, x))
        # The queue and small-N kernels fold the events themselves: no event buffers
        # (record_states then says whether P or the event time is folded).
        fused = summaries is not None and use_queue and FUSED_SUMMARIES
        if fused:
            record_events = False
        options = np.zeros(LY.OPT_COLS, dtype=np.int64)
        options[[LY.OPT_METHOD, LY.OPT_CLOCK, LY.OPT_RECORD_EVENTS, LY.OPT_RECORD_STATES,
                 LY.OPT_FOLD]] = method, clock, int(record_events), int(record_states), int(fused)
        if use_queue:
            k_group, k_values = LY.k_groups(cases[:, LY.CASE_K])
        qstats = np.zeros((n, len(LY.QSTATS)), dtype=np.int64)

        # At least N + 2 slots, so that a simultaneous switching of every case (and a stage
        # change) fits in one call.
        per_event = 3 + (N + 1 if record_states else 0)
        ev_cap = min(EVENTS_PER_CALL, max(64, BUFFER_VALUES // (n * per_event)))
        ev_cap = max(ev_cap, N + 2) if record_events else 0
        nx = N + 1 if record_states else 0
        ev_real = np.zeros((n, ev_cap, 1 + nx))
        ev_int = np.zeros((n, ev_cap, LY.EVI_COLS), dtype=np.int64)
        ev_count = np.zeros(n, dtype=np.int64)
        n_samples = int(math.floor((t_end - t0) / sdt)) + 1 if sdt > 0 else 0
        s_cap = min(SAMPLES_PER_CALL, max(64, BUFFER_VALUES // (n * (2 * N + 1))), n_samples) \
            if sdt > 0 else 0
        sm_x = np.zeros((n, s_cap, N + 1))
        sm_v = np.zeros((n, s_cap, N), dtype=np.int8)
        sm_count = np.zeros(n, dtype=np.int64)
        samples_x = np.zeros((n, n_samples, N + 1)) if sdt > 0 else None
        samples_v = np.zeros((n, n_samples, N), dtype=np.int8) if sdt > 0 else None
        sample_written = np.zeros(n, dtype=np.int64)
        stream = None
        if summaries is not None:
            from . import summaries as SM
            # Buffers folded after each call: an episode (and a run) needs two events at least.
            run_cap = max(N + 2, min(SM.RUNS_PER_CALL, BUFFER_VALUES // (n * 3))) if fused \
                else ev_cap // 2 + 1
            stream = SM.StreamingSummaries(summaries, n, N, init_x, init_v, t0, t_end, run_cap,
                                           record_states)
            fold = stream.fold
        elif use_queue:
            from .summaries import empty_fold
            fold = empty_fold(N)

        chunks = []
        if progress is None:
            progress = sys.stderr.isatty()
        n_chunks = 100 if progress else 1
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n_chunks, desc="simulate", unit="chunk", leave=False, file=sys.stderr)
        kernel_seconds = 0.0
        status = counts[:, LY.CNT_STATUS]
        t = clock_state[:, LY.CLK_T]
        for c in range(1, n_chunks + 1):
            t_stop = t_end if c == n_chunks else t0 + (t_end - t0) * c / n_chunks
            while True:
                started = time.perf_counter()
                if use_small:
                    run_small = SCK.run_ensemble_small_clock if small_clock else \
                        SK.run_ensemble_small
                    run_small(t_stop, times, options, cases, stage_table, control, x, valve,
                              clock_state, counts, noise_state, rng, ev_real, ev_int, ev_count,
                              sm_x, sm_v, sm_count, fold)
                    if ahead.active:  # the kernel is compiled, its callees with it
                        ahead.wait(timeout=AHEAD_WAIT_S)
                elif use_queue:
                    from .kernels import queue as Q
                    Q.run_ensemble_queue(t_stop, times, options, cases, stage_table, control,
                                         k_group, k_values, x, valve, clock_state, counts,
                                         noise_state, rng, ev_real, ev_int, ev_count, sm_x, sm_v,
                                         sm_count, qstats, fold)
                else:
                    K.run_ensemble(t_stop, times, options, cases, stage_table, control, x, valve,
                                   clock_state, counts, noise_state, rng, ev_real, ev_int, ev_count,
                                   sm_x, sm_v, sm_count)
                kernel_seconds += time.perf_counter() - started
                if fused:
                    stream.flush_runs()
                elif stream is not None:
                    stream.consume(ev_real, ev_int, ev_count)
                    ev_count[:] = 0
                elif record_events and ev_count.any():
                    rows = np.nonzero(ev_count)[0]
                    for r in rows:
                        cnt = ev_count[r]
                        chunks.append((r, ev_real[r, :cnt, LY.EV_T].copy(), ev_int[r, :cnt].copy(),
                                       ev_real[r, :cnt, 1:].copy() if record_states else None))
                    ev_count[:] = 0
                if sdt > 0 and sm_count.any():
                    for r in np.nonzero(sm_count)[0]:
                        cnt = sm_count[r]
                        w = sample_written[r]
                        samples_x[r, w:w + cnt] = sm_x[r, :cnt]
                        samples_v[r, w:w + cnt] = sm_v[r, :cnt]
                        sample_written[r] += cnt
                    sm_count[:] = 0
                if (status == K.ZENO).any():
                    r = int(np.nonzero(status == K.ZENO)[0][0])
                    raise ZenoError(f"trajectory {r}: infinitely many switchings at t = "
                                    f"{t[r]:.9g} s (a Zeno execution); allowed: bands of "
                                    "positive width and "
                                    "eps below half the band")
                if not (status == K.BUFFER_FULL).any():
                    break
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        if not (t >= t_end).all():
            raise SimulationError("the kernel stopped before t_end; this is a bug")
        _record_kernel_stats(use_queue, qstats, use_small, small_clock)

        events = _event_columns(chunks, N, record_states, has_rack)
        if table == "pandas" or narrow:
            events = _frame(events)
        if narrow:
            events = EV.add_switching_state(events, plant, init_x, init_v, t0,
                                            start_stages if has_rack else None)
            if table == "numpy":
                events = {c: events[c].to_numpy() for c in events.columns}
        samples = None
        if sdt > 0:
            samples = _samples_dataset(samples_x, samples_v, t0, sdt, n_samples)
        provenance = {
            "package": "refsync", "version": __version__, "preset": plant.name,
            "plant": plant.to_dict(), "n_cases": N, "epsilon": _eps_repr(eps), "clock": noise.clock,
            "method": noise.method, "dt": noise.dt, "seed": seed, "seed_offset": seed_offset,
            "n": n, "t0": t0, "t_end": t_end, "sample_dt": sample_dt, "layout": layout,
            "init": x0.tolist() if x0.shape[0] == 1 else "per trajectory",
            "init_valves": d0.tolist() if d0.shape[0] == 1 else "per trajectory",
        }
        if has_rack:
            provenance["compressor"] = plant.compressor.to_dict()
            provenance["init_stages"] = (int(start_stages[0])
                                         if (start_stages == start_stages[0]).all()
                                         else "per trajectory")
        if remedy is not None:
            provenance["remedy"] = remedy.to_dict()
        if samples is not None:
            samples.attrs.update({k: json_attr(v_) for k, v_ in provenance.items()})
        return SimulationResult(events=events, samples=samples, init=init_x, init_valves=init_v,
                                final=x.copy(), final_valves=valve.copy(),
                                n_jumps=counts[:, LY.CNT_J].copy(), provenance=provenance,
                                kernel_seconds=kernel_seconds,
                                final_stages=counts[:, LY.CNT_STAGES].copy() if has_rack else None,
                                init_stages=start_stages.copy() if has_rack else None,
                                summaries=stream.finish() if stream is not None else None)


def json_attr(x):
    """NetCDF attributes must be numbers or strings: encode the rest as JSON."""
    import json
    if isinstance(x, (int, float, str)) and not isinstance(x, bool):
        return x
    return json.dumps(x)


def _eps_repr(eps):
    return float(eps[0]) if np.all(eps == eps[0]) else eps.tolist()


def _event_columns(chunks, N, record_states, has_rack=False) -> dict:
    """The event table's columns (name -> numpy array) from the kernel's buffers ``chunks``
    (``(trajectory, t, ints, states)`` each), rows sorted by trajectory, then jump count."""
    cols = ["trajectory", "t", "j", "case", "valve"] + (["stages"] if has_rack else []) \
        + ([f"T_{i}" for i in range(1, N + 1)] + ["P"] if record_states or not chunks else [])
    if not chunks:
        types = {"trajectory": np.int64, "j": np.int64, "case": np.int32, "valve": np.int8,
                 "stages": np.int32}
        return {c: np.zeros(0, dtype=types.get(c, np.float64)) for c in cols}
    traj = np.concatenate([np.full(len(c[1]), c[0], dtype=np.int64) for c in chunks])
    ints = np.concatenate([c[2] for c in chunks])
    data = {
        "trajectory": traj,
        "t": np.concatenate([c[1] for c in chunks]),
        "j": ints[:, LY.EVI_J].astype(np.int64),
        "case": ints[:, LY.EVI_CASE].astype(np.int32) + 1,
        "valve": ints[:, LY.EVI_VALVE].astype(np.int8),
    }
    if has_rack:
        data["stages"] = ints[:, LY.EVI_STAGES].astype(np.int32)
    if record_states:
        x = np.concatenate([c[3] for c in chunks])
        for i in range(N):
            data[f"T_{i + 1}"] = x[:, i]
        data["P"] = x[:, N]
    # np.lexsort is stable: rows with equal keys keep the kernel's order, as a stable sort of
    # the DataFrame by (trajectory, j) keeps them.
    order = np.lexsort((data["j"], data["trajectory"]))
    if (np.diff(order) == 1).all():
        return data
    return {k: x[order] for k, x in data.items()}


def _frame(columns: dict):
    """The event table as a DataFrame (a RangeIndex, the columns' dtypes)."""
    import pandas as pd
    return pd.DataFrame(columns)


def _events_frame(chunks, N, record_states, has_rack=False):
    return _frame(_event_columns(chunks, N, record_states, has_rack))


def _samples_dataset(x, valves, t0, sdt, n_samples):
    import xarray as xr
    n, _, N1 = x.shape
    N = N1 - 1
    times = t0 + sdt * np.arange(n_samples)
    return xr.Dataset(
        {
            "T": (("trajectory", "time", "case"), x[:, :, :N], {"units": "degC",
                                                                "long_name": "air temperature"}),
            "P": (("trajectory", "time"), x[:, :, N], {"units": "bar",
                                                       "long_name": "suction pressure"}),
            "valve": (("trajectory", "time", "case"), valves, {"long_name": "valve open (delta)"}),
        },
        coords={"trajectory": np.arange(n), "time": ("time", times, {"units": "s"}),
                "case": np.arange(1, N + 1)},
    )
