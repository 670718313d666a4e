"""Throughput of the ensemble kernel: the ``refsync bench`` figures for each clock, eps = 0 and
0.1, on 1 and 2 threads, and the paper's Fig. 4 workload.

Each row is one ``refsync.benchmarking.run_bench`` call, the code behind ``refsync bench``
(``refsync bench --preset paper --epsilon EPS --clock CLOCK --n 100 --t-end 1e6 --threads K
--json`` prints the same numbers): one short run to compile (``compile_seconds``), then the
timed run; ``seconds`` is the kernel's wall time only, the fastest of ``--repeat`` runs.
Rates, not pass/fail.

    python benchmarks/bench_kernel.py                 # the full table (about a minute)
    python benchmarks/bench_kernel.py --quick         # t_end = 1e5 s, for development
    python benchmarks/bench_kernel.py --json out.json # also write the rows as JSON
    python benchmarks/bench_kernel.py --rack-only     # only the compressor-rack lines

The last lines time a plant with a compressor rack (issue 10): the physical preset on the
4-stage rack of docs/compressor.md (stage_flow 0.07 m^3/s, p_on 1.0, p_off 0.6 bar,
min_step_s 30), eps = 0.1, distance clock, with the event-queue kernel and the dense one;
stage changes count as events.
"""
from __future__ import annotations

import argparse
import json
import os
import platform

import numba

import refsync
import refsync.simulation as S
from refsync.benchmarking import run_bench
from refsync.model.compressor import Compressor
from refsync.noise.thickening import NoiseSpec

CLOCKS = ("distance", "arclength", "time")
# Trajectories per run: 100 (the refsync bench default) for every clock since issue 12 (the
# time and arclength hazards are no longer adaptive quadratures: a few seconds per run).
N_TRAJ = {("distance", 0.0): 100, ("arclength", 0.0): 100, ("time", 0.0): 100,
          ("distance", 0.1): 100, ("arclength", 0.1): 100, ("time", 0.1): 100}


def best_of(repeat, *args, **kwargs) -> dict:
    """The fastest of ``repeat`` run_bench calls (the machine is shared: the minimum is the
    least disturbed run); compile_seconds is the first call's."""
    best = None
    for i in range(repeat):
        r = run_bench(*args, **kwargs)
        if best is None:
            compile_seconds = r["compile_seconds"]
        if best is None or r["seconds"] < best["seconds"]:
            best = r
    best["compile_seconds"] = compile_seconds
    best["repeat"] = repeat
    return best


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if "model name" in line)
    except (OSError, StopIteration):
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}, {os.cpu_count()} cores, numba {numba.__version__}, "
            f"load average {load:.2f} at start")


def rack_plant():
    """The physical preset on the issue's 4-stage rack (Table 1: V_suc drho = 23, a_rho = 4.6,
    b_rho = 0.4, m_r,const = 0.2 kg/s; 0.07 m^3/s per stage)."""
    rack = Compressor(stages=4, alpha_stage=0.07 * 4.6 / 23, beta_0=0.2 / 23,
                      beta_stage=-0.07 * 0.4 / 23, p_on=1.0, p_off=0.6, min_step_s=30,
                      start_stages=4)
    return refsync.preset("physical").replace(compressor=rack)


def rack_rows(repeat, t_end=1e5, n=100):
    """Events/s with a compressor rack, both kernels, 1 thread (the kernels take turns)."""
    plant = rack_plant()
    print(f"# compressor rack: physical preset on a 4-stage rack, eps = 0.1, distance clock, "
          f"{n} trajectories over [0, {t_end:g}] s, 1 thread, stage changes counted as events; "
          "and the same plant without the rack (fixed capacity) for comparison")
    rows = []
    cases = {("rack", "auto"): plant, ("rack", "dense"): plant,
             ("no rack", "auto"): plant.replace(compressor=None),
             ("no rack", "dense"): plant.replace(compressor=None)}
    runs = {key: [] for key in cases}
    old = S.KERNEL
    try:
        for _ in range(repeat):
            for key, p in cases.items():
                S.KERNEL = key[1]
                runs[key].append(run_bench(p, NoiseSpec(epsilon=0.1), n=n, t_end=t_end,
                                           threads=1))
    finally:
        S.KERNEL = old
    for (what, _), rs in runs.items():
        r = min(rs, key=lambda x: x["seconds"])
        r["workload"] = what
        rows.append(r)
        print(f"{what:7s}, {r['kernel']:>5s} kernel: {r['events']} events in {r['seconds']:.4f} s "
              f"({r['events_per_second']:.3g} events/s), compile {rs[0]['compile_seconds']:.2f} s",
              flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="t_end = 1e5 s instead of 1e6 s")
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    ap.add_argument("--repeat", type=int, default=3,
                    help="timed runs per row (the fastest is kept)")
    ap.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    ap.add_argument("--rack-only", action="store_true", help="only the compressor-rack lines")
    args = ap.parse_args(argv)
    if args.rack_only:
        rows = rack_rows(args.repeat, t_end=1e4 if args.quick else 1e5)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=1)
        return
    t_end = 1e5 if args.quick else 1e6
    threads = [int(x) for x in args.threads.split(",") if int(x) <= numba.config.NUMBA_NUM_THREADS]
    plant = refsync.preset("paper")
    print(f"# refsync {refsync.__version__}; {machine()}")
    print(f"# paper preset, N = 2, n trajectories over [0, {t_end:g}] s, "
          "start: temperatures spread over the band (1.25, 3.75 degC), P = beta/alpha; events "
          "counted (not recorded)")
    rows = []
    head = (f"{'clock':10s} {'eps':>4s} {'n':>4s} {'thr':>3s} {'kernel':>6s} {'events':>9s} "
            f"{'seconds':>8s} "
            f"{'events/s':>10s} {'ns/event':>8s} {'compile s':>9s} {'x 1 thr':>7s}")
    print(head)
    for eps in (0.0, 0.1):
        for clock in CLOCKS:
            base = None
            n = N_TRAJ[clock, eps]
            # The thread counts take turns, so that a disturbance hits them alike.
            runs = {k: [] for k in threads}
            for _ in range(args.repeat):
                for k in threads:
                    runs[k].append(run_bench(plant, NoiseSpec(epsilon=eps, clock=clock), n=n,
                                             t_end=t_end, threads=k))
            for k in threads:
                r = min(runs[k], key=lambda x: x["seconds"])
                r["compile_seconds"] = runs[k][0]["compile_seconds"]
                r["repeat"] = args.repeat
                r["command"] = (f"refsync bench --preset paper --epsilon {eps:g} --clock {clock} "
                                f"--n {n} --t-end {t_end:g} --threads {k} --json")
                rows.append(r)
                base = base or r["events_per_second"]
                print(f"{clock:10s} {eps:4.1f} {n:4d} {k:3d} {r['kernel']:>6s} {r['events']:9d} "
                      f"{r['seconds']:8.3f} {r['events_per_second']:10.3g} "
                      f"{1e9 / r['events_per_second']:8.0f} {r['compile_seconds']:9.2f} "
                      f"{r['events_per_second'] / base:7.2f}", flush=True)
    print()
    print("# Fig. 4 workload: paper preset, eps = 0.1, distance clock, 10 trajectories over "
          "[0, 1e6] s, 1 thread")
    for record in (False, True):
        r = best_of(args.repeat, plant, NoiseSpec(epsilon=0.1), n=10, t_end=1e6, threads=1,
                    record=record)
        r["workload"] = "fig4"
        rows.append(r)
        what = "events and states recorded" if record else "events counted"
        print(f"{what:28s}: {r['events']} events in {r['seconds']:.4f} s "
              f"({r['events_per_second']:.3g} events/s), compile {r['compile_seconds']:.2f} s",
              flush=True)
    print()
    rows += rack_rows(args.repeat, t_end=1e4 if args.quick else 1e5)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
