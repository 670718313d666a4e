"""The curve-intensity step of ``refsync reproduce``: both estimators on the paper's Fig. 4 run.

The run is the one ``refsync reproduce`` makes (``refsync.analysis.reproduction``): the paper
preset started on its synchronized orbit, eps = 0.1 on the distance clock, n trajectories over
[0, t_end] s with samples every sample_dt s. It is simulated once (not timed); then each
estimator computes, exactly as the reproduction does, the T_1 T_2 and T_1 P planes on a
bins x bins grid, projected arc length and occupation time in one pass per plane, over
I = [0, t_end] s. The first call of each estimator compiles (or loads) the kernels and is
reported apart as ``compile_seconds``; each row keeps the fastest of ``--repeat`` timed calls
(the machine may be shared). Rates: switching segments per second for ``exact`` (every
segment is processed once per plane), samples per second for ``samples``.

    python benchmarks/bench_intensity.py            # the paper's setting (1 to 2 minutes)
    python benchmarks/bench_intensity.py --quick    # n = 4, t_end = 1e5 s, 60 cells, dt = 2 s

The script uses the public API only, so it times any checkout: run it with
``PYTHONPATH=<checkout>/src`` for each of two versions, alternated, to compare them.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numba

import refsync
from refsync.analysis.intensity import default_bounds, intensity_planes
from refsync.analysis.orbit import find_orbit
from refsync.analysis.sync import orbit_start
from refsync.noise.thickening import NoiseSpec

sys.path.insert(0, str(Path(__file__).parent))
from bench_kernel import machine  # noqa: E402


def fig4_run(n, t_end, sample_dt, seed=1, eps=0.1):
    plant = refsync.preset("paper")
    start = orbit_start(plant, find_orbit(plant))
    run = refsync.simulate(plant, t_end, [start], noise=NoiseSpec(epsilon=eps), n=n, seed=seed,
                           sample_dt=sample_dt, progress=False)
    return plant, run


def time_estimator(run, plant, estimator, bins, t_end, repeat):
    bounds = {name: default_bounds(run, name, plant) for name in ("T_1", "T_2", "P")}

    def once():
        t0 = time.perf_counter()
        ds = intensity_planes(run, bins=bins, bounds=bounds, estimators=(estimator,),
                              quantities=("arclength", "time"), interval=(0.0, t_end),
                              plant=plant)
        return time.perf_counter() - t0, ds

    compile_s, ds = once()
    best = min(once()[0] for _ in range(repeat))
    return compile_s, best, ds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="n = 4, t_end = 1e5 s, 60 cells, sample_dt = 2 s (the quick reproduction)")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (the exact kernel "
                    "is parallel over trajectories)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="timed calls per row (the fastest is kept)")
    ap.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    args = ap.parse_args(argv)
    if args.quick:
        n, t_end, bins, sample_dt = 4, 1e5, 60, 2.0
    else:
        n, t_end, bins, sample_dt = 10, 1e6, 100, 1.0
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    print(f"# refsync {refsync.__version__} from {Path(refsync.__file__).parent}; {machine()}")
    plant, run = fig4_run(n, t_end, sample_dt)
    n_samples = run.samples.sizes["time"] * n
    print(f"# paper preset, eps = 0.1, {n} trajectories over [0, {t_end:g}] s: "
          f"{run.n_events} switchings, {n_samples} samples (dt = {sample_dt:g} s); "
          f"planes T_1 T_2 and T_1 P, {bins} x {bins} cells, arclength and time; "
          f"{numba.get_num_threads()} thread(s), best of {args.repeat}")
    rows = []
    for est in ("exact", "samples"):
        compile_s, best, ds = time_estimator(run, plant, est, bins, t_end, args.repeat)
        units = run.n_events + n if est == "exact" else n_samples
        total = float(ds[f"{est}_time_T_1_P"].sum() + ds[f"{est}_time_T_1_P"].attrs["outside"])
        row = {"estimator": est, "seconds": round(best, 4), "compile_seconds": round(compile_s, 3),
               "per_second": units * 2 / best, "unit": "segments" if est == "exact" else "samples",
               "n": n, "t_end": t_end, "bins": bins, "sample_dt": sample_dt,
               "events": run.n_events, "threads": numba.get_num_threads(),
               "time_check_s": total}
        rows.append(row)
        print(f"{est:8s} {best:8.4f} s  ({row['per_second']:.3g} {row['unit']}/s over both "
              f"planes; first call, compiling or loading the cache, {compile_s:.2f} s; mean "
              f"time per trajectory in the T_1 P grid and outside it {total:.6g} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
