"""Do the kernel threads run at the same time? (kernels/threads.py: per-trajectory nogil
kernels called from Python threads.)

Runs ``simulate`` (preset paper, eps 0.1, n = 8, t_end 5e7 s, no event records) on 2 threads
and records each per-trajectory kernel call's wall interval: the sum of the calls' wall
seconds over the run's wall seconds is about 2 when both threads compute at once (the GIL is
released), 1 if they took turns. Also the process CPU seconds: about 2x the wall on 2 free
cores, less on a loaded machine (load average printed).

    python benchmarks/thread_overlap.py [--threads 2] [--t-end 5e7]
"""
import argparse
import os
import threading
import time

import refsync
from refsync import NoiseSpec, simulation
from refsync.kernels import queue, threads as kernel_threads


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--t-end", type=float, default=5e7)
    args = ap.parse_args()
    spans = []
    dispatch = kernel_threads.for_each_trajectory

    def traced(run_one, rows, threads=None):
        def one(r):
            start = time.perf_counter()
            run_one(r)
            spans.append((threading.current_thread().name, time.perf_counter() - start))
        return dispatch(one, rows, threads)

    queue.for_each_trajectory = traced
    plant = refsync.preset("paper")
    kw = dict(noise=NoiseSpec(0.1), seed=1, progress=False, record_events=False)
    simulation.simulate(plant, 10.0, [[0.0, 2.5, 0.068]], n=1, threads=1, **kw)  # compile
    spans.clear()
    wall, cpu = time.perf_counter(), time.process_time()
    simulation.simulate(plant, args.t_end, [[0.0, 2.5, 0.068]], n=8, threads=args.threads, **kw)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    busy = sum(s for _, s in spans)
    print(f"{len({n for n, _ in spans})} threads ran kernel calls; calls' wall {busy:.2f} s over "
          f"{wall:.2f} s (overlap {busy / wall:.2f}); process CPU {cpu:.2f} s; load average "
          f"{os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
