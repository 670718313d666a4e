"""Process CPU time of the two kernels, old checkout against new, alternated.

On a shared machine wall times swing by tens of percent with the load; the CPU time of a
single-threaded run (``time.process_time`` around ``refsync.simulate``, compile apart) is
far steadier, so this script is the one to judge a few-percent change by:

    python benchmarks/cpu_side_by_side.py OLD_SRC NEW_SRC --repeat 4

Workloads (physical preset grown to N cases, spread start, eps = 0.1, distance clock,
events counted, not recorded, 1 thread; the plants and horizons of bench_cases.py):
dense kernel N = 2 and 1000 over 1e4 s, event-queue kernel N = 2 and 1000 over 1e5 s, with
n = max(1, 1000 // N) trajectories. Each repeat runs OLD then NEW in fresh processes.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

WORKLOADS = [("dense", 2, 1e4), ("dense", 1000, 1e4), ("auto", 2, 1e5), ("auto", 1000, 1e5)]


def inner():
    import time

    import numba
    numba.set_num_threads(1)
    import refsync
    import refsync.simulation as S
    from refsync.benchmarking import spread_start
    from refsync.noise.thickening import NoiseSpec
    out = {}
    for kernel, N, t_end in WORKLOADS:
        plant = refsync.preset("physical", n_cases=N)
        S.KERNEL = kernel
        init = [spread_start(plant)]
        S.simulate(plant, 10.0, init, noise=NoiseSpec(0.1), threads=1, progress=False,
                   record_events=False)
        c = time.process_time()
        r = S.simulate(plant, t_end, init, noise=NoiseSpec(0.1), n=max(1, 1000 // N), threads=1,
                       progress=False, record_events=False, record_states=False)
        out[f"{'queue' if kernel == 'auto' else kernel} N={N}"] = (int(r.n_jumps.sum()),
                                                                  time.process_time() - c)
    print(json.dumps(out))


def main():
    if sys.argv[1:] == ["--inner"]:
        return inner()
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--repeat", type=int, default=4)
    args = ap.parse_args()
    res = {"old": [], "new": []}
    for k in range(args.repeat):
        for tag, src in (("old", args.old), ("new", args.new)):
            out = subprocess.run([sys.executable, __file__, "--inner"], check=True, text=True,
                                 capture_output=True, env=dict(os.environ, PYTHONPATH=src)).stdout
            res[tag].append(json.loads(out))
            print(tag, out.strip(), flush=True)
    print(f"{'workload':14s} {'events':>8s} {'old CPU s (min..max)':>22s} "
          f"{'new CPU s (min..max)':>22s} {'new/old, paired median':>22s}")
    for key in res["old"][0]:
        o = [r[key][1] for r in res["old"]]
        n = [r[key][1] for r in res["new"]]
        ratios = sorted(b / a for a, b in zip(o, n))
        med = ratios[len(ratios) // 2] if len(ratios) % 2 else \
            0.5 * (ratios[len(ratios) // 2 - 1] + ratios[len(ratios) // 2])
        print(f"{key:14s} {res['old'][0][key][0]:8d} {min(o):10.4f}..{max(o):<10.4f} "
              f"{min(n):10.4f}..{max(n):<10.4f} {med:22.3f}")


if __name__ == "__main__":
    main()
