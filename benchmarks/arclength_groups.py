"""The arclength clock's event queue against its number of rate groups (issue 12, tenth
session; kernels/queue_arc.py, rate_groups).

    python benchmarks/arclength_groups.py [--cases 1000] [--t-end 4e3] [--dense]

The physical preset grown to N cases, each case's c (so k = a + c) taken in turn from G
values spread over +-10 % of its own (G = 1, 2, 4, 8, 16, 32 rate groups), one trajectory from
the spread start, eps = 0.1, one thread, events counted (not recorded): events/s of kernel
time (compile apart: a 50 s run first) and candidates decided per switching. ``--dense``
adds, for every case its own group (G = N), the dense kernel over a tenth of the horizon
beside the queue (forced), where ``simulate`` would not take the queue (more than
``simulation.ARC_MAX_GROUPS`` groups).
"""
from __future__ import annotations

import argparse
import dataclasses

import refsync
import refsync.simulation as S
from refsync.benchmarking import spread_start
from refsync.noise.thickening import NoiseSpec


def plant_with_groups(n_cases: int, groups: int):
    base = refsync.preset("physical", n_cases=n_cases)
    spread = lambda i: 1.0 + 0.2 * ((i % groups) / max(groups - 1, 1) - 0.5)  # noqa: E731
    cases = [dataclasses.replace(c, c=c.c * spread(i)) for i, c in enumerate(base.cases)]
    return dataclasses.replace(base, cases=tuple(cases))


def rate(plant, t_end, kernel):
    old = S.KERNEL
    S.KERNEL = kernel
    try:
        noise = NoiseSpec(0.1, clock="arclength")
        S.simulate(plant, 50.0, [spread_start(plant)], noise=noise, threads=1, progress=False)
        res = S.simulate(plant, t_end, [spread_start(plant)], noise=noise, threads=1,
                         progress=False, record_events=False)
    finally:
        S.KERNEL = old
    st = S.LAST_KERNEL_STATS
    per = st.get("refinements", 0) / max(1, st.get("switchings", 1))
    return st["kernel"], res.n_jumps.sum() / res.kernel_seconds, per


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--t-end", type=float, default=4e3)
    ap.add_argument("--dense", action="store_true")
    args = ap.parse_args(argv)
    print(f"# physical preset, N = {args.cases}, eps = 0.1, arclength, one trajectory over "
          f"[0, {args.t_end:g}] s, 1 thread")
    print("| groups | kernel | events/s | candidates per switching |")
    print("|---|---|---|---|")
    for groups in (1, 2, 4, 8, 16, 32):
        kernel, ev, per = rate(plant_with_groups(args.cases, groups), args.t_end, "auto")
        print(f"| {groups} | {kernel} | {ev:.3g} | {per:.2f} |", flush=True)
    if args.dense:
        plant = plant_with_groups(args.cases, args.cases)
        for kernel, t_end in (("queue", args.t_end), ("dense", args.t_end / 10)):
            name, ev, per = rate(plant, t_end, kernel)
            print(f"| {args.cases} (every case) | {name} | {ev:.3g} | "
                  f"{per:.2f} |" if name == "queue" else
                  f"| {args.cases} (every case) | {name} | {ev:.3g} | |", flush=True)


if __name__ == "__main__":
    main()
