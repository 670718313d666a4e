"""How trajectories share two cores: the row order of the kernel threads, and a sweep's chunk
threads against one multi-threaded run (issue 12, item 1; docs/performance.md, eighth
session).

    python benchmarks/thread_layouts.py [--n 1000] [--t-end 1e6] [--repeat 3]

In one process, the paper preset at eps = 0.15 from the orbit's cut-out state, events folded
into the sweep's summaries unless said otherwise, kernel wall seconds of each (numba compiles
first, untimed), the rounds alternated:

* ``1 thread``: ``simulate(n=N, threads=1)``;
* ``2 threads, rows in order``: the same on two threads with the kernel threads taking the
  trajectories in order (``refsync.kernels.threads._spread`` replaced by the identity, as
  before the eighth session): neighbouring trajectories run at the same time and write rows
  that share cache lines;
* ``2 threads``: the same with the threads' own order (parts of the list n / 2 apart);
* ``2 threads, no fold``: the bench's work (events counted, not folded);
* ``chunk threads``: what a sweep does by default, N / 100 runs of 100 trajectories with one
  kernel thread each, on two Python threads taking the next chunk (wall seconds of the
  whole).
"""
from __future__ import annotations

import argparse
import threading
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--t-end", type=float, default=1e6)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    from refsync.analysis.prevalence import default_start, reference_context
    from refsync.kernels import threads as KT
    from refsync.model.presets import preset
    from refsync.noise.thickening import NoiseSpec
    from refsync.simulation import simulate
    from refsync.summaries import SummarySpec

    plant = preset("paper")
    orbit, levels, _ = reference_context(plant, "peak")
    init, _ = default_start(plant, orbit)
    noise = NoiseSpec(epsilon=0.15)
    spread = KT._spread

    def run(n, threads, offset=0, fold=True, in_order=False):
        KT._spread = (lambda rows, k: list(rows)) if in_order else spread
        try:
            started = time.perf_counter()
            simulate(plant, args.t_end, [init], noise=noise, n=n, seed=1, seed_offset=offset,
                     threads=threads, progress=False, table="numpy", record_events=False,
                     summaries=SummarySpec(0.0, levels, True) if fold else None)
            return time.perf_counter() - started
        finally:
            KT._spread = spread

    def chunk_threads(n, chunk=100):
        offsets = iter(range(0, n, chunk))
        lock = threading.Lock()

        def work():
            while True:
                with lock:
                    offset = next(offsets, None)
                if offset is None:
                    return
                run(min(chunk, n - offset), 1, offset)
        workers = [threading.Thread(target=work) for _ in range(2)]
        started = time.perf_counter()
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        return time.perf_counter() - started

    for threads, fold in ((1, True), (2, True), (2, False)):
        run(4, threads, fold=fold)  # compile (or load) every path first
    cases = [("1 thread", lambda: run(args.n, 1)),
             ("2 threads, rows in order", lambda: run(args.n, 2, in_order=True)),
             ("2 threads", lambda: run(args.n, 2)),
             ("2 threads, no fold", lambda: run(args.n, 2, fold=False)),
             ("chunk threads", lambda: chunk_threads(args.n))]
    print(f"# paper preset, eps 0.15, {args.n} trajectories over {args.t_end:g} s; wall s")
    print("| round | " + " | ".join(name for name, _ in cases) + " |")
    print("|---" * (len(cases) + 1) + "|")
    for k in range(args.repeat):
        print(f"| {k + 1} | " + " | ".join(f"{f():.2f}" for _, f in cases) + " |")


if __name__ == "__main__":
    main()
