"""refsync's kernel against a plain C loop of the same exact algorithm (issue 12, item 4).

Compiles ``benchmarks/plain_loop.c`` with the machine's gcc (-O2 and -O3 -march=native), then
runs, alternated, ``repeats`` times each:

* the C loop on the Fig. 4 workload (paper preset, N = 2, 100 trajectories over [0, 1e6] s,
  eps = 0.1, distance clock, one thread, events counted, not recorded);
* ``refsync bench --preset paper --epsilon 0.1 --n 100 --t-end 1e6 --threads 1 --json``
  (the same workload; kernel seconds, compile apart), with and without ``--record``.

Each row is the best of ``repeats`` runs (default 5); the load average of the machine is
printed before and after (on a shared machine the ratio is the robust part), and the kernel
``refsync bench`` ran (``small`` for N = 2: kernels/small.py). A second table gives the
process CPU time of the same runs, steadier than wall time under load: the C process's own
(``getrusage`` of the child) and refsync's kernel calls (``time.process_time`` around each
call of the kernel ``simulate`` runs, in a fresh process, one thread, after a warm-up call;
seed 1 as ``refsync bench``).

It checks that the two count the same events statistically: the per-trajectory event counts of
refsync (``simulate(..., record_events=False).n_jumps``) and of the C loop (its mean and
standard deviation), Welch's z on the means (the draws differ: the pin is statistical).

    python benchmarks/bench_plain_loop.py [--repeats 5] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
WORKLOAD = ["--preset", "paper", "--epsilon", "0.1", "--n", "100", "--t-end", "1e6",
            "--threads", "1", "--json"]


def build(out_dir: Path) -> dict:
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        sys.exit("bench_plain_loop: no C compiler (gcc or cc) on PATH")
    exes = {}
    for name, flags in (("C -O3 -march=native", ["-O3", "-march=native"]), ("C -O2", ["-O2"]),
                        ("C -O3 -march=native, xoshiro256+", ["-O3", "-march=native",
                                                              "-DXOSHIRO_PLUS"])):
        exe = out_dir / f"plain_loop_{len(exes)}"
        subprocess.run([gcc, *flags, "-o", str(exe), str(HERE / "plain_loop.c"), "-lm"],
                       check=True)
        exes[name] = exe
    return exes


def run_c(exe: Path, n=100, t_end=1e6, eps=0.1, seed=1) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([str(exe), str(n), repr(t_end), repr(eps), str(seed)], check=True,
                         capture_output=True, text=True).stdout
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    res = json.loads(out)
    # CPU seconds of the whole process (its start-up is below a millisecond).
    res["cpu_seconds"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return res


def cpu_inner(record: bool) -> None:
    """In a fresh process: the process CPU time of the refsync kernel calls on the workload
    (after a warm-up call; the event table that simulate builds after them apart), one JSON
    line."""
    import time

    import refsync
    import refsync.simulation as S
    from refsync.benchmarking import spread_start
    plant = refsync.preset("paper")
    init = [spread_start(plant)]
    kw = dict(noise=refsync.NoiseSpec(0.1), threads=1, progress=False, record_events=record,
              record_states=record)
    S.simulate(plant, 10.0, init, **kw)
    spent = [0.0]

    def timed(kernel):
        def call(*args):
            c = time.process_time()
            kernel(*args)
            spent[0] += time.process_time() - c
        return call

    from refsync.kernels import ensemble, queue, small  # (simulation imports queue lazily)
    for module, name in ((small, "run_ensemble_small"), (queue, "run_ensemble_queue"),
                         (ensemble, "run_ensemble")):
        setattr(module, name, timed(getattr(module, name)))
    run = S.simulate(plant, 1e6, init, n=100, seed=1, **kw)
    print(json.dumps({"events": int(run.n_jumps.sum()), "cpu_seconds": spent[0],
                      "kernel": S.LAST_KERNEL_STATS["kernel"]}))


def run_refsync_cpu(record: bool) -> dict:
    out = subprocess.run([sys.executable, __file__, "--cpu-inner"] + (["--record"] if record
                                                                       else []),
                         check=True, capture_output=True, text=True, env=os.environ).stdout
    return json.loads(out)


def run_refsync(record: bool) -> dict:
    cmd = ["refsync", "bench", *WORKLOAD] + (["--record"] if record else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=os.environ).stdout
    return json.loads(out)


def refsync_counts():
    import refsync
    from refsync.benchmarking import spread_start
    plant = refsync.preset("paper")
    run = refsync.simulate(plant, 1e6, [spread_start(plant)], noise=refsync.NoiseSpec(0.1),
                           n=100, seed=0, threads=1, record_events=False, record_states=False,
                           progress=False)
    x = run.n_jumps.astype(float)
    return float(x.mean()), float(x.std(ddof=1)), len(x)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cpu-inner", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--record", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.cpu_inner:
        return cpu_inner(args.record)
    cpu = {}
    rows = {}
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        exes = build(Path(tmp))
        run_refsync(False)  # compile or load the numba cache before timing
        for rep in range(args.repeats):
            for name, exe in exes.items():
                r = run_c(exe, seed=1 + rep)
                rows.setdefault(name, []).append(r)
                cpu.setdefault(name, []).append(r)
            for record in (False, True):
                r = run_refsync(record)
                rows.setdefault("refsync bench" + (" --record" if record else ""), []).append(r)
                r = run_refsync_cpu(record)
                cpu.setdefault("refsync kernel" + (" recording" if record else ""),
                               []).append(r)
    load_after = os.getloadavg()
    c_mean = rows["C -O3 -march=native"][0]["mean_events_per_trajectory"]
    c_sd = rows["C -O3 -march=native"][0]["sd_events_per_trajectory"]
    r_mean, r_sd, n = refsync_counts()
    z = (c_mean - r_mean) / math.sqrt(c_sd ** 2 / 100 + r_sd ** 2 / n)
    summary = {name: {"events": [r["events"] for r in rs],
                      "events_per_second": [r["events_per_second"] for r in rs],
                      "best_events_per_second": max(r["events_per_second"] for r in rs),
                      "kernel": rs[0].get("kernel", "C")}
               for name, rs in rows.items()}
    best_c = summary["C -O3 -march=native"]["best_events_per_second"]
    for name in summary:
        summary[name]["ratio_to_C_O3"] = summary[name]["best_events_per_second"] / best_c
    cpu_summary = {name: {"events": rs[0]["events"],
                          "best_cpu_seconds": min(r["cpu_seconds"] for r in rs),
                          "cpu_seconds": [r["cpu_seconds"] for r in rs]}
                   for name, rs in cpu.items()}
    best_c_cpu = cpu_summary["C -O3 -march=native"]["best_cpu_seconds"]
    for name, s in cpu_summary.items():
        s["events_per_cpu_second"] = s["events"] / s["best_cpu_seconds"]
        s["ratio_to_C_O3"] = best_c_cpu / s["best_cpu_seconds"] * s["events"] / \
            cpu_summary["C -O3 -march=native"]["events"]
    check = {"C_mean_events_per_trajectory": c_mean, "C_sd": c_sd,
             "refsync_mean_events_per_trajectory": r_mean, "refsync_sd": r_sd, "welch_z": z}
    if args.json:
        print(json.dumps({"rows": summary, "cpu_rows": cpu_summary, "event_count_check": check,
                          "load_average_before": load_before, "load_average_after": load_after},
                         indent=1))
        return
    print(f"load average before: {', '.join(f'{x:.2f}' for x in load_before)}; after: "
          f"{', '.join(f'{x:.2f}' for x in load_after)}")
    print(f"{'run':40s} {'kernel':>6s} {'events (1st)':>13s} {'best events/s':>14s} {'ratio':>6s}"
          "   all events/s")
    for name, s in summary.items():
        rates = ", ".join(f"{x:.3g}" for x in s["events_per_second"])
        print(f"{name:40s} {s['kernel']:>6s} {s['events'][0]:13,d} "
              f"{s['best_events_per_second']:14.3g} {s['ratio_to_C_O3']:6.2f}   {rates}")
    print(f"{'process CPU time':40s} {'events':>13s} {'best CPU s':>11s} {'events/CPU s':>13s} "
          f"{'ratio':>6s}   all CPU s")
    for name, s in cpu_summary.items():
        secs = ", ".join(f"{x:.3f}" for x in s["cpu_seconds"])
        print(f"{name:40s} {s['events']:13,d} {s['best_cpu_seconds']:11.3f} "
              f"{s['events_per_cpu_second']:13.3g} {s['ratio_to_C_O3']:6.2f}   {secs}")
    print(f"events per trajectory: C {c_mean:.2f} (sd {c_sd:.2f}), refsync {r_mean:.2f} "
          f"(sd {r_sd:.2f}); Welch z = {z:.2f}")


if __name__ == "__main__":
    main()
