"""Cost of the arclength hazard's parts (kernels/hazard.py), and what an event does.

    python benchmarks/bench_hazard.py            # ns per Chebyshev point, per root, per window
    python benchmarks/bench_hazard.py --count    # per-event counts on one Fig. 4 trajectory

The timings call the compiled helpers in a loop on one closed valve's window of the paper
preset (both valves closed, 9.6 bar of pressure transient: the case whose 8-point fit fails).
``--count`` runs the dense kernel's Python source (``py_func``) for 1e5 s of one trajectory
(paper preset, eps = 0.1, arclength clock, spread start) with counting wrappers around the
compiled helpers: hazard builds, fits and their points, roots, level crossings per event.
Slow (minutes): the kernel loop runs as Python. Rates, not pass/fail.
"""
from __future__ import annotations

import argparse
import collections
import time

import numba
import numpy as np

import refsync
import refsync.simulation as S
from refsync.benchmarking import spread_start
from refsync.kernels import ensemble as E
from refsync.kernels import hazard as H
from refsync.kernels.rack import mode_coeffs
from refsync.noise.thickening import NoiseSpec


@numba.njit
def _fits(k, row, T, V, cs, r0, A, B, alpha, s_in, s_out, n):
    acc = 0.0
    for _ in range(k):
        acc += H._fit(row, H.HZ_HEAD, n, 0, s_in, s_out, True, H.CLOCK_ARCLENGTH, T, V, cs, r0,
                      5.0, 1.0, 0.1, A, B, alpha)[2]
    return acc


@numba.njit
def _roots(k, row, need):
    acc = 0.0
    for j in range(k):
        acc += H._solve_piece(row, H.HZ_HEAD, need * (1 + 1e-9 * j), need)
    return acc


@numba.njit
def _windows(k, T, V, cs, A, B, alpha):
    acc = 0.0
    for j in range(k):
        acc += H.clock_window(0, T, V, cs, 5.0 + 1e-12 * j, 1.0, 0.1, A, B, alpha)[0]
    return acc


def timings(reps=200_000):
    cs, stages, _ = S.pack_plant(refsync.preset("paper"), np.full(2, 0.1))
    alpha = stages[0, 0]
    V = np.zeros(2, dtype=np.int8)
    T = np.array([2.0, 1.9])
    A, B = mode_coeffs(9.6 + 0.068, alpha, stages[0, 1])
    r0 = np.empty(2)
    H.speed_rates(r0, T, V, cs, A, B, alpha)
    s_in, s_out, _ = H.clock_window(0, T, V, cs, 5.0, 1.0, 0.1, A, B, alpha)
    row = np.zeros(H.HZ_COLS)
    H.hazard_represent(row, 0, H.CLOCK_ARCLENGTH, T, V, cs, r0, 5.0, 1.0, 0.1, A, B, alpha,
                       s_in, s_out, True, H.INF, H.INF)
    cases = [("fit, 8 points (ns per point)", _fits, (row.copy(), T, V, cs, r0, A, B, alpha,
                                                      s_in, s_out, 8), 8),
             ("fit, 16 points (ns per point)", _fits, (row.copy(), T, V, cs, r0, A, B, alpha,
                                                       s_in, s_out, 16), 16),
             ("root on the window's piece (ns)", _roots, (row, 1.3), 1),
             ("window: entry, forced end (ns)", _windows, (T, V, cs, A, B, alpha), 1)]
    print(f"window [{s_in:.3f}, {s_out:.3f}] s")
    for label, f, args, per in cases:
        f(10, *args)
        best = min(_timed(f, reps, args) for _ in range(5))
        print(f"{label:34s} {best / reps / per * 1e9:8.1f}")


def _timed(f, reps, args):
    t = time.perf_counter()
    f(reps, *args)
    return time.perf_counter() - t


def counts(t_end=1e5):
    plant = refsync.preset("paper")
    noise = NoiseSpec(0.1, clock="arclength")
    S.simulate(plant, 2e3, [spread_start(plant)], noise=noise, n=1, threads=1, progress=False)
    C = collections.Counter()

    def wrap(mod, name, tag=None, py=False, points=False):
        f = getattr(mod, name)
        inner = f.py_func if py else f

        def g(*a):
            C[tag or name] += 1
            if points:
                C["points"] += a[2]
            return inner(*a)
        setattr(mod, name, g)
    wrap(E, "hazard_represent", py=True)
    wrap(E, "window_end", py=True)
    wrap(E, "window_entry", py=True)
    wrap(E, "hazard_cum")
    wrap(H, "_fit", points=True)
    wrap(H, "_solve_piece", tag="roots")
    wrap(H, "_case_cross", tag="level crossings")

    def run_ensemble(t_stop, times, options, cs, stages, control, x, valve, clock_state, cnt,
                     nz, rng, ev_real, ev_int, ev_count, sm_x, sm_v, sm_count):
        for r in range(x.shape[0]):
            if cnt[r, S.LY.CNT_STATUS] in (E.FINISHED, E.ZENO):
                continue
            cnt[r, S.LY.CNT_STATUS] = E.RUNNING
            E.run_one_exact.py_func(np.int64(r), t_stop, times, options, cs, stages, control,
                                    x, valve, clock_state, cnt, nz, rng, ev_real, ev_int,
                                    ev_count, sm_x, sm_v, sm_count)
    S.K.run_ensemble = run_ensemble
    run = S.simulate(plant, t_end, [spread_start(plant)], noise=noise, n=1, threads=1,
                     record_events=False, record_states=False, progress=False)
    ev = int(run.n_jumps.sum())
    print(f"events {ev}")
    for k, v in sorted(C.items()):
        print(f"{k:20s} {v:9d} {v / ev:8.2f} per event")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", action="store_true")
    ap.add_argument("--t-end", type=float, default=1e5)
    a = ap.parse_args()
    counts(a.t_end) if a.count else timings()
