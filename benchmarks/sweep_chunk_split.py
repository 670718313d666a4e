"""Where one sweep chunk's time goes (issue 12, item 1), in one process after a warm-up.

    python benchmarks/sweep_chunk_split.py [--n 100] [--t-end 1e6] [--epsilon 0.15]
        [--threads 1] [--repeat 3]

Per repeat, the same trajectories four ways (paper preset, distance clock, seconds by
``time.perf_counter``):

* ``bench``: :func:`refsync.benchmarking.run_bench` (events counted, not recorded), its
  ``seconds`` (kernel only);
* ``summaries``: ``simulate(..., summaries=SummarySpec(0, levels))``: kernel seconds (the
  kernel recording every event into its buffers) and wall seconds (the reducer and the
  driver on top);
* ``table``: ``simulate(...)`` recording the event table (what a chunk did before);
* ``prevalence``: ``estimate_prevalence(..., metric="peak")``, a sweep chunk's whole work.
"""
from __future__ import annotations

import argparse
import time

import refsync
from refsync.analysis.prevalence import default_start, estimate_prevalence, reference_context
from refsync.benchmarking import run_bench
from refsync.noise.thickening import NoiseSpec
from refsync.simulation import simulate


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--t-end", type=float, default=1e6)
    ap.add_argument("--epsilon", type=float, default=0.15)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    from refsync.summaries import SummarySpec
    plant = refsync.preset("paper")
    orbit, levels, _ = reference_context(plant, "peak")
    init, _ = default_start(plant, orbit)
    noise = NoiseSpec(args.epsilon)
    kw = dict(noise=noise, n=args.n, seed=1, threads=args.threads, progress=False)
    estimate_prevalence(plant, args.epsilon, n=2, t_end=1e4, threads=args.threads)  # warm-up
    simulate(plant, 1e4, init, summaries=SummarySpec(0.0, levels), **{**kw, "n": 2})
    print("| repeat | bench kernel s | summaries kernel s | summaries wall s | table wall s "
          "| prevalence wall s | bench / prevalence |")
    print("|---|---|---|---|---|---|---|")
    for k in range(args.repeat):
        b = run_bench(plant, noise, n=args.n, t_end=args.t_end, threads=args.threads)
        t = time.perf_counter()
        s = simulate(plant, args.t_end, init, summaries=SummarySpec(0.0, levels), **kw)
        ts = time.perf_counter() - t
        t = time.perf_counter()
        simulate(plant, args.t_end, init, **kw)
        tt = time.perf_counter() - t
        t = time.perf_counter()
        estimate_prevalence(plant, args.epsilon, n=args.n, t_end=args.t_end, threads=args.threads)
        tp = time.perf_counter() - t
        print(f"| {k + 1} | {b['seconds']:.3f} | {s.kernel_seconds:.3f} | {ts:.3f} | {tt:.3f} | "
              f"{tp:.3f} | {b['seconds'] / tp:.2f} |", flush=True)


if __name__ == "__main__":
    main()
