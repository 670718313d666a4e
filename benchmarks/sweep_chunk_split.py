"""Where one sweep chunk's time goes (issue 12, item 1), in one process after a warm-up.

    python benchmarks/sweep_chunk_split.py [--n 100] [--t-end 1e6] [--epsilon 0.15]
        [--threads 1] [--repeat 3]

Per repeat, the same trajectories five ways (paper preset, distance clock), each timed by
``time.perf_counter`` (wall) and ``time.process_time`` (CPU of the whole process: with one
kernel thread the steadier figure on a shared machine):

* ``bench``: :func:`refsync.benchmarking.run_bench` (events counted, not recorded), its
  kernel;
* ``fused``: ``simulate(..., summaries=SummarySpec(0, levels))``, the event-queue kernel
  folding each event into the summaries in its event loop (``kernel`` its kernel seconds,
  ``wall`` the call);
* ``buffered``: the same with ``simulation.FUSED_SUMMARIES = False``: the kernel records every
  event into its buffers and they are folded after each call (what the streaming summaries
  did before the fold moved into the kernel);
* ``table``: ``simulate(...)`` recording the event table (what a chunk did before streaming);
* ``prevalence``: ``estimate_prevalence(..., metric="peak")``, a sweep chunk's whole work.
"""
from __future__ import annotations

import argparse
import time

import refsync
from refsync import simulation as SIM
from refsync.analysis.prevalence import default_start, estimate_prevalence, reference_context
from refsync.benchmarking import run_bench
from refsync.noise.thickening import NoiseSpec
from refsync.simulation import simulate


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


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
    orbit, levels, ref = reference_context(plant, "peak")
    init, _ = default_start(plant, orbit)
    noise = NoiseSpec(args.epsilon)
    kw = dict(noise=noise, n=args.n, seed=1, threads=args.threads, progress=False)
    spec = SummarySpec(0.0, levels)
    prev = dict(n=args.n, t_end=args.t_end, threads=args.threads, orbit=orbit, levels=levels,
                overlap_reference=ref)
    # warm-up: every path once (numba cache loads)
    estimate_prevalence(plant, args.epsilon, **{**prev, "n": 2, "t_end": 1e4})
    run_bench(plant, noise, n=2, t_end=1e4, threads=args.threads)
    for fused in (True, False):
        SIM.FUSED_SUMMARIES = fused
        simulate(plant, 1e4, init, summaries=spec, **{**kw, "n": 2})
    SIM.FUSED_SUMMARIES = True
    print("| repeat | bench kernel s (CPU s) | fused kernel s | fused wall s (CPU s) | buffered "
          "wall s (CPU s) | table wall s | prevalence wall s (CPU s) | bench / prevalence, "
          "CPU |")
    print("|---|---|---|---|---|---|---|---|")
    for k in range(args.repeat):
        b, _, bc = _timed(lambda: run_bench(plant, noise, n=args.n, t_end=args.t_end,
                                            threads=args.threads))
        s, sw, sc = _timed(lambda: simulate(plant, args.t_end, init, summaries=spec, **kw))
        SIM.FUSED_SUMMARIES = False
        try:
            _, uw, uc = _timed(lambda: simulate(plant, args.t_end, init, summaries=spec, **kw))
        finally:
            SIM.FUSED_SUMMARIES = True
        _, tw, _ = _timed(lambda: simulate(plant, args.t_end, init, **kw))
        _, pw, pc = _timed(lambda: estimate_prevalence(plant, args.epsilon, **prev))
        print(f"| {k + 1} | {b['seconds']:.3f} ({bc:.3f}) | {s.kernel_seconds:.3f} | {sw:.3f} "
              f"({sc:.3f}) | {uw:.3f} ({uc:.3f}) | {tw:.3f} | {pw:.3f} ({pc:.3f}) | "
              f"{bc / pc:.2f} |", flush=True)


if __name__ == "__main__":
    main()
