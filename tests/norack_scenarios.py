"""Scenarios of the bit-identity test without a rack (tests/test_norack_bitwise.py): each
runs refsync.simulate on a plant without a compressor and returns the event columns and the
final states as numpy arrays. Shared with tests/data/make_norack_expected.py, which stored
the expectations with the code before the packed-array kernels (issue 10)."""
import numpy as np

import refsync
import refsync.simulation as S
from refsync.noise.thickening import NoiseSpec

SCENARIOS = {
    # name: (preset, n_cases, eps, clock, method, dt, kernel, n, t_end, init); the "_queue"
    # scenarios of N = 2 force the event queue ("auto" runs kernels/small.py there, which
    # gives these events to rounding: tests/test_kernel_small.py); the noisy time and arclength
    # runs force the dense kernel ("auto" runs kernels/small_clock.py at N = 2, which draws
    # differently: the same law, other events; tests/test_kernel_small_clock.py)
    "paper_det_queue": ("paper", None, 0.0, "distance", "exact", None, "queue", 1, 3000.0,
                        [0.0, 2.5, 0.8]),
    "paper_det_dense": ("paper", None, 0.0, "distance", "exact", None, "dense", 1, 3000.0,
                        [0.0, 2.5, 0.8]),
    "paper_dist_queue": ("paper", None, 0.1, "distance", "exact", None, "queue", 3, 3000.0,
                         [1.0, 3.0, 0.5]),
    "paper_dist_dense": ("paper", None, 0.1, "distance", "exact", None, "dense", 3, 3000.0,
                         [1.0, 3.0, 0.5]),
    "paper_time_dense": ("paper", None, 0.2, "time", "exact", None, "dense", 2, 1500.0,
                         [1.0, 3.0, 0.5]),
    "paper_arc_dense": ("paper", None, 0.2, "arclength", "exact", None, "dense", 2, 800.0,
                        [1.0, 3.0, 0.5]),
    # Longer runs (a few hundred events) of the time and arclength clocks, stored with the
    # code of main at e3f2e00 (adaptive quadrature) by tests/data/make_clock_expected.py.
    "paper_time_long": ("paper", None, 0.1, "time", "exact", None, "dense", 2, 1.2e4,
                        [1.0, 3.0, 0.5]),
    "paper_arc_long": ("paper", None, 0.1, "arclength", "exact", None, "dense", 2, 1.2e4,
                       [1.0, 3.0, 0.5]),
    "paper_sampled": ("paper", None, 0.2, "time", "sampled", 1.0, "auto", 2, 1500.0,
                      [1.0, 3.0, 0.5]),
    "physical_dist_queue": ("physical", None, 0.1, "distance", "exact", None, "queue", 2,
                            5000.0, [0.0, 2.5, 0.8]),
    "physical10_dist_queue": ("physical", 10, 0.1, "distance", "exact", None, "auto", 2,
                              2000.0, None),
    "physical10_dist_dense": ("physical", 10, 0.1, "distance", "exact", None, "dense", 2,
                              2000.0, None),
}

LONG_SCENARIOS = ("paper_time_long", "paper_arc_long")


def run_scenario(name):
    preset, n_cases, eps, clock, method, dt, kernel, n, t_end, init = SCENARIOS[name]
    plant = refsync.preset(preset, n_cases=n_cases)
    if init is None:
        from refsync.benchmarking import spread_start
        init = spread_start(plant)
    old = S.KERNEL
    S.KERNEL = kernel
    try:
        res = S.simulate(plant, t_end, [init], noise=NoiseSpec(epsilon=eps, clock=clock,
                                                               method=method, dt=dt),
                         n=n, seed=7, threads=1, progress=False)
    finally:
        S.KERNEL = old
    ev = res.events
    cols = {c: ev[c].to_numpy() for c in ev.columns}
    return cols, np.column_stack([res.final, res.final_valves])
