"""Cost per switching event against the number of display cases N (physical preset).

The plant is ``refsync.preset("physical", n_cases=N)`` (the first case copied N times, the
manifold sized with the plant: ``Plant.with_cases``), started from temperatures spread evenly
over the band (``refsync.benchmarking.spread_start``), noise eps = 0.1 on the distance clock.
Every N gets the same number of case-seconds (n * N * t_end): n = max(1, 1000 // N)
trajectories over [0, 1e5] s, about 660,000 switchings. Each row is one
``refsync.benchmarking.run_bench`` call, the code of ``refsync bench --preset physical
--cases N --epsilon 0.1 --n n --t-end 1e5 --json``; compile time apart, kernel time only,
the fastest of ``--repeat`` runs.

With ``--dense`` the dense kernel (every case's crossing recomputed at every event, the only
kernel before the event queue) runs the same plants over a ten times shorter horizon, for the
comparison.

    python benchmarks/bench_cases.py            # the table (tens of seconds)
    python benchmarks/bench_cases.py --dense    # and the dense kernel (a minute more)
    python benchmarks/bench_cases.py --quick    # t_end = 1e4 s, for development
    python benchmarks/bench_cases.py --compare  # N = 1000 over 4e4 s with both kernels: same
                                                # events? and the two times (half a minute)
    python benchmarks/bench_cases.py --clock time   # the time clock (N <= 6: kernels/
                                                # small_clock.py; beyond: the event queue)
    python benchmarks/bench_cases.py --clock arclength   # (beyond N = 6: kernels/queue_arc.py)
    python benchmarks/bench_cases.py --clock arclength --preset store   # with the rack
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import refsync
import refsync.simulation as S
from refsync.benchmarking import spread_start
from refsync.noise.thickening import NoiseSpec

sys.path.insert(0, str(Path(__file__).parent))
from bench_kernel import best_of, machine  # noqa: E402

SIZES = (2, 10, 100, 1000)


def open_share(N, eps, t_end, clock="distance", preset="physical"):
    """Time-averaged share of open valves over [0, t_end] on one trajectory (from its event
    table), and the largest share seen at once."""
    plant = refsync.preset(preset, n_cases=N)
    res = S.simulate(plant, t_end, [spread_start(plant)],
                     noise=NoiseSpec(epsilon=eps, clock=clock), n=1,
                     threads=1, record_states=False, progress=False)
    ev = res.events
    ev = ev[ev["case"].to_numpy() > 0]  # (a rack's stage changes)
    n_open = np.cumsum(np.where(ev["valve"].to_numpy() == 1, 1, -1))
    t = np.append(ev["t"].to_numpy(), t_end)
    return float((n_open * np.diff(t)).sum() / (t_end * N)), float(n_open.max() / N)


def bench(N, eps, t_end, kernel="auto", repeat=3, clock="distance", preset="physical"):
    plant = refsync.preset(preset, n_cases=N)
    n = max(1, 1000 // N)
    old = S.KERNEL
    S.KERNEL = kernel
    try:
        r = best_of(repeat, plant, NoiseSpec(epsilon=eps, clock=clock), n=n, t_end=t_end,
                    threads=1)
    finally:
        S.KERNEL = old
    r["command"] = (f"refsync bench --preset {preset} --cases {N} --epsilon {eps:g} --n {n} "
                    f"--t-end {t_end:g} --threads 1 --clock {clock} --json")
    return r


def compare(N=1000, eps=0.1, t_end=4e4, seed=2):
    """Both kernels on one trajectory into the synchronized regime: the event sequences must be
    the same and the times equal up to rounding."""
    plant = refsync.preset("physical", n_cases=N)
    init = [spread_start(plant)]
    runs = {}
    for kernel in ("dense", "auto"):
        old = S.KERNEL
        S.KERNEL = kernel
        try:
            S.simulate(plant, 10.0, init, noise=NoiseSpec(epsilon=eps), threads=1, progress=False)
            runs[kernel] = S.simulate(plant, t_end, init, noise=NoiseSpec(epsilon=eps), seed=seed,
                                      threads=1, record_states=False, progress=False)
        finally:
            S.KERNEL = old
    a, b = runs["dense"].events, runs["auto"].events
    same = len(a) == len(b) and all((a[c].to_numpy() == b[c].to_numpy()).all()
                                    for c in ("j", "case", "valve"))
    dt = float(np.abs(a["t"].to_numpy() - b["t"].to_numpy()).max()) if same else float("nan")
    print(f"# N = {N}, eps = {eps:g}, one trajectory over [0, {t_end:g}] s, seed {seed}: "
          f"{len(a)} and {len(b)} events, same sequence: {same}, max |dt| = {dt:.2g} s; "
          f"dense kernel {runs['dense'].kernel_seconds:.2f} s, event queue "
          f"{runs['auto'].kernel_seconds:.2f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="t_end = 1e4 s instead of 1e5 s")
    ap.add_argument("--dense", action="store_true", help="also time the dense kernel")
    ap.add_argument("--compare", action="store_true",
                    help="only compare the two kernels' events at N = 1000 over 4e4 s")
    ap.add_argument("--eps", type=float, default=0.1, help="noise half-width, degrees C")
    ap.add_argument("--clock", choices=("distance", "time", "arclength"), default="distance",
                    help="noise clock (beyond N = 6 the event queue runs them all; arclength "
                         "on plants whose cases share their rates, kernels/queue_arc.py)")
    ap.add_argument("--preset", choices=("physical", "store"), default="physical",
                    help="the plant grown to N cases (store: with its 4-stage rack)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="timed runs per row (the fastest is kept)")
    ap.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    args = ap.parse_args(argv)
    if args.compare:
        compare(eps=args.eps)
        return
    t_end = 1e4 if args.quick else 1e5
    print(f"# refsync {refsync.__version__}; {machine()}")
    print(f"# {args.preset} preset grown to N cases, spread start, eps = {args.eps:g}, {args.clock} "
          f"clock, n = max(1, 1000 // N) trajectories over [0, {t_end:g}] s, 1 thread")
    print(f"{'N':>5s} {'kernel':>6s} {'n':>4s} {'events':>8s} {'seconds':>8s} {'events/s':>9s} "
          f"{'ns/event':>8s} {'x N=2':>6s} {'refine/ev':>9s} {'resets':>6s} {'open/N':>6s} "
          f"{'open(t)':>7s} {'max':>5s}")
    rows = []
    kernels = [("auto", t_end)] + ([("dense", t_end / 10)] if args.dense else [])
    for kernel, horizon in kernels:
        base = None
        for N in SIZES:
            r = bench(N, args.eps, horizon, kernel, 1 if kernel == "dense" else args.repeat,
                      args.clock, args.preset)
            rows.append(r)
            cost = r["seconds"] / r["events"]
            base = base or cost
            st = r["kernel_stats"]
            if st:
                share, peak = open_share(N, args.eps, horizon, args.clock, args.preset)
                r["open_share_time_average"], r["open_share_max"] = share, peak
                extra = (f"{st['refinements'] / st['switchings']:9.2f} {st['band_resets']:6d} "
                         f"{st['open_valve_sum'] / st['switchings'] / N:6.3f} {share:7.3f} "
                         f"{peak:5.2f}")
            else:
                extra = f"{'':9s} {'':6s} {'':6s}"
            print(f"{N:5d} {r['kernel']:>6s} {r['n']:4d} {r['events']:8d} {r['seconds']:8.3f} "
                  f"{r['events_per_second']:9.3g} {1e9 * cost:8.0f} {cost / base:6.2f} {extra}",
                  flush=True)
    print("# x N=2: cost per event relative to N = 2 with the same kernel; refine/ev: open valves "
          "refined exactly per event; resets: pressure-band resets; open/N: mean share of open "
          "valves seen at the events; open(t), max: time-averaged and largest share of open "
          "valves on trajectory 0 (untimed run)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
