"""refsync's kernel against a plain C loop of the same exact algorithm (issue 12, item 4).

Compiles ``benchmarks/plain_loop.c`` with the machine's gcc (-O2 and -O3 -march=native), then
runs, alternated, ``repeats`` times each:

* the C loop on the Fig. 4 workload (paper preset, N = 2, 100 trajectories over [0, 1e6] s,
  eps = 0.1, distance clock, one thread, events counted, not recorded);
* ``refsync bench --preset paper --epsilon 0.1 --n 100 --t-end 1e6 --threads 1 --json``
  (the same workload; kernel seconds, compile apart), with and without ``--record``.

It checks that the two count the same events statistically: the per-trajectory event counts of
refsync (``simulate(..., record_events=False).n_jumps``) and of the C loop (its mean and
standard deviation), Welch's z on the means (the draws differ: the pin is statistical).

    python benchmarks/bench_plain_loop.py [--repeats 3] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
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
    out = subprocess.run([str(exe), str(n), repr(t_end), repr(eps), str(seed)], check=True,
                         capture_output=True, text=True).stdout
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
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        exes = build(Path(tmp))
        run_refsync(False)  # compile or load the numba cache before timing
        for rep in range(args.repeats):
            for name, exe in exes.items():
                r = run_c(exe, seed=1 + rep)
                rows.setdefault(name, []).append(r)
            for record in (False, True):
                r = run_refsync(record)
                rows.setdefault("refsync bench" + (" --record" if record else ""), []).append(r)
    c_mean = rows["C -O3 -march=native"][0]["mean_events_per_trajectory"]
    c_sd = rows["C -O3 -march=native"][0]["sd_events_per_trajectory"]
    r_mean, r_sd, n = refsync_counts()
    z = (c_mean - r_mean) / math.sqrt(c_sd ** 2 / 100 + r_sd ** 2 / n)
    summary = {name: {"events": [r["events"] for r in rs],
                      "events_per_second": [r["events_per_second"] for r in rs],
                      "best_events_per_second": max(r["events_per_second"] for r in rs)}
               for name, rs in rows.items()}
    best_c = summary["C -O3 -march=native"]["best_events_per_second"]
    for name in summary:
        summary[name]["ratio_to_C_O3"] = summary[name]["best_events_per_second"] / best_c
    check = {"C_mean_events_per_trajectory": c_mean, "C_sd": c_sd,
             "refsync_mean_events_per_trajectory": r_mean, "refsync_sd": r_sd, "welch_z": z}
    if args.json:
        print(json.dumps({"rows": summary, "event_count_check": check}, indent=1))
        return
    print(f"{'run':40s} {'events (1st)':>13s} {'best events/s':>14s} {'ratio':>6s}   all events/s")
    for name, s in summary.items():
        rates = ", ".join(f"{x:.3g}" for x in s["events_per_second"])
        print(f"{name:40s} {s['events'][0]:13,d} {s['best_events_per_second']:14.3g} "
              f"{s['ratio_to_C_O3']:6.2f}   {rates}")
    print(f"events per trajectory: C {c_mean:.2f} (sd {c_sd:.2f}), refsync {r_mean:.2f} "
          f"(sd {r_sd:.2f}); Welch z = {z:.2f}")


if __name__ == "__main__":
    main()
