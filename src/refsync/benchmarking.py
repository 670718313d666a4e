"""Kernel benchmarks (used by ``refsync bench`` and ``benchmarks/``)."""
from __future__ import annotations

import time

import numpy as np

from . import __version__
from .noise.thickening import NoiseSpec
from .simulation import LAST_KERNEL_STATS, simulate


def spread_start(plant) -> list:
    """Temperatures spread evenly over each case's band (closed valves), P = beta / alpha."""
    N = plant.n_cases
    frac = (np.arange(N) + 0.5) / N
    T = [c.T_l + f * (c.T_u - c.T_l) for c, f in zip(plant.cases, frac)]
    return T + [plant.beta / plant.alpha]


def run_bench(plant, noise: NoiseSpec, n: int, t_end: float, threads: int = 1, seed: int = 0,
              record: bool = False, start=None) -> dict:
    """Run the kernel once briefly to compile (timed as compile_seconds), then time it.

    The default start (:func:`spread_start`) spreads the temperatures evenly over the band,
    so the plant starts desynchronized; ``seconds`` is the kernel's wall time only.
    """
    start = spread_start(plant) if start is None else start
    t_c = time.perf_counter()
    simulate(plant, min(t_end, 10.0), [start], noise=noise, n=1, seed=seed, threads=threads,
             record_events=record, record_states=record, progress=False)
    compile_seconds = time.perf_counter() - t_c
    run = simulate(plant, t_end, [start], noise=noise, n=n, seed=seed, threads=threads,
                   record_events=record, record_states=record, progress=False)
    events = int(run.n_jumps.sum())
    secs = run.kernel_seconds
    # Which kernel ran (dispatch in refsync.simulation) and, for the event-queue kernel, its
    # counters (refinements of open valves, band resets): docs/performance.md.
    kernel = dict(LAST_KERNEL_STATS)
    return {"events": events, "seconds": secs, "events_per_second": events / secs if secs > 0 else None,
            "compile_seconds": compile_seconds, "n": n, "t_end": t_end, "threads": threads,
            "n_cases": plant.n_cases, "preset": plant.name, "epsilon": noise.epsilon,
            "clock": noise.clock, "method": noise.method, "record": record, "version": __version__,
            "kernel": kernel.pop("kernel", None), "kernel_stats": kernel}
