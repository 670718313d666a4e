"""Sweep throughput against the kernel, two checkouts side by side (issue 12, item 1).

    python benchmarks/sweep_throughput.py OLD_SRC NEW_SRC [--repeat 2] [--n 3000]
        [--t-end 1e6] [--epsilon 0.15] [--chunk 100] [--threads 2] [--memory-n 200]
        [--no-memory]
    python benchmarks/sweep_throughput.py --gil [--repeat 3]

Each repeat runs, for OLD then NEW (PYTHONPATH=SRC, alternated):

* ``refsync bench --preset paper --epsilon E --n N --t-end T --threads K --json``: the
  kernel's seconds for the same trajectories (events counted, not recorded);
* ``refsync sweep --preset paper --epsilon E --n N --t-end T --chunk C --store DIR`` (the
  default local execution), timed as a whole command (wall seconds, imports and the Dask
  cluster included) under ``/usr/bin/time -v`` (peak RSS of the largest process);

and prints bench seconds / sweep wall seconds (the issue's target: >= 0.75; with its median
over the repeats per checkout: the host's speed drifts within minutes, so one pair decides
little) and the chunks' kernel seconds over the bench's (both threads), then where each
sweep's wall seconds went, from its store (``log.jsonl`` times, each chunk's ``seconds``,
``kernel_seconds`` and ``started_at``): ``start`` from the command's start to the run's
first log line (imports, store), ``cluster`` from there to the first chunk's start (a Dask cluster where one is
started; the first chunk's own one-offs, the references and numba's cache loads, count in its
``chunk python``), ``kernel`` and ``chunk python`` (the chunks' kernel seconds and the rest of
their seconds, summed over chunks: where chunks run in parallel, on worker processes or on
the chunk threads of the default, the sums exceed the span), ``summary`` from the last chunk
to the run's end (combining, summary.nc) and ``exit`` from there to the command's end. Then
the memory in the horizon: the default sweep and ``refsync sweep ... --n M --workers 1
--threads K`` (one process, so that the peak RSS is the whole sweep's) at t_end T and 4 T,
peak RSS of each. One untimed warm-up sweep per checkout first (numba loads or compiles its
caches), after ``python -m compileall`` of each checkout (the bytecode an install has).

``--sweeps-only``: no bench; each pair runs the two sweeps in alternating order (old first,
then new first), and the medians of the sweeps' wall seconds and of their chunks' kernel
seconds per checkout end the table: the sweep's own change, where the host drifts between a
bench and its sweep (twelfth session).

``--gil`` (no checkouts; the code on ``PYTHONPATH``): why the chunk threads shorten Python's
GIL switch interval (``refsync.sweeps.engine.GIL_SWITCH_S``). One chunk's work
(``estimate_prevalence``, 100 trajectories over 1e6 s, eps 0.15, one kernel thread) timed
alone, beside a thread spinning in Python at the default interval (5 ms) and at
``GIL_SWITCH_S``, and beside a spinning process (the same competition for a core, no GIL):
wall seconds and the kernel thread's CPU seconds, ``--repeat`` rounds.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time


def _run(src, args, timed=False):
    env = dict(os.environ, PYTHONPATH=src)
    cmd = [sys.executable, "-m", "refsync.cli.main", *args]
    if timed:
        cmd = ["/usr/bin/time", "-v", *cmd]
    started = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - started
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(args)}\n{p.stderr[-2000:]}")
    rss = None
    if timed:
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
        rss = int(m.group(1)) / 1024.0 if m else None
    return p.stdout, wall, rss


def _sweep(src, flags, tmp):
    store = os.path.join(tmp, "store")
    shutil.rmtree(store, ignore_errors=True)
    began = time.time()
    _, wall, rss = _run(src, ["sweep", "--preset", "paper", *flags, "--store", store], timed=True)
    return wall, rss, _split(store, began, wall)


def _split(store, began, wall):
    """Seconds of one sweep by phase (see the module docstring), from its store."""
    import glob

    import xarray as xr
    log = [json.loads(line) for line in open(os.path.join(store, "log.jsonl"))]
    start = next(r["time"] for r in log if r["event"] == "run-start")
    chunks = [r for r in log if r["event"] == "chunk"]
    end = next(r["time"] for r in log if r["event"] == "run-end")
    kernel = python = 0.0
    for path in glob.glob(os.path.join(store, "chunks", "*.nc")):
        with xr.open_dataset(path, engine="netcdf4") as ds:
            meta = json.loads(ds.attrs["meta"])
        kernel += meta["kernel_seconds"]
        python += meta["seconds"] - meta["kernel_seconds"]
    starts = []
    for path in glob.glob(os.path.join(store, "chunks", "*.nc")):
        with xr.open_dataset(path, engine="netcdf4") as ds:
            starts.append(json.loads(ds.attrs["meta"]).get("started_at"))
    if None in starts:  # code before the chunks recorded their start: from the first's log line
        first = min(chunks, key=lambda r: r["time"])
        first_start = first["time"] - first["seconds"]
    else:
        first_start = min(starts)
    return {"start": start - began, "cluster": first_start - start,
            "kernel": kernel, "chunk python": python,
            "summary": end - max(r["time"] for r in chunks), "exit": began + wall - end}


def gil(repeat: int) -> None:
    """The ``--gil`` measurement (see the module docstring), in this process."""
    import threading

    import refsync
    from refsync.analysis.prevalence import estimate_prevalence, reference_context
    from refsync.noise.thickening import NoiseSpec
    from refsync.sweeps.engine import GIL_SWITCH_S
    plant = refsync.preset("paper")
    orbit, levels, ref = reference_context(plant, "peak")
    kw = dict(noise=NoiseSpec(0.15), threads=1, orbit=orbit, levels=levels,
              overlap_reference=ref)
    estimate_prevalence(plant, n=2, t_end=1e4, **kw)  # numba cache loads

    def spin(stop):
        while not stop.is_set():
            pass
    default = sys.getswitchinterval()
    modes = (("alone", default), ("python thread", default),
             ("python thread", GIL_SWITCH_S), ("spinning process", default))
    print("# one chunk: estimate_prevalence(paper, eps 0.15, n=100, t_end=1e6, threads=1)")
    print("| round | beside | switch interval s | wall s | kernel thread CPU s | load |")
    print("|---|---|---|---|---|---|")
    for k in range(repeat):
        for beside, interval in modes:
            stop, other, proc = threading.Event(), None, None
            sys.setswitchinterval(interval)
            if beside == "python thread":
                other = threading.Thread(target=spin, args=(stop,))
                other.start()
            elif beside == "spinning process":
                proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            try:
                wall, cpu = time.perf_counter(), time.thread_time()
                estimate_prevalence(plant, n=100, t_end=1e6, **kw)
                wall, cpu = time.perf_counter() - wall, time.thread_time() - cpu
            finally:
                stop.set()
                if other is not None:
                    other.join()
                if proc is not None:
                    proc.kill()
                    proc.wait()
                sys.setswitchinterval(default)
            print(f"| {k + 1} | {beside} | {interval:g} | {wall:.3f} | {cpu:.3f} | "
                  f"{os.getloadavg()[0]:.2f} |", flush=True)


def sweeps_only(srcs, work, args, tmp) -> None:
    """The ``--sweeps-only`` table (see the module docstring)."""
    import statistics
    print(f"# sweep: refsync sweep --preset paper {' '.join(work)} --chunk {args.chunk} "
          "--store DIR, the two checkouts in alternating order")
    names = None
    walls = {label: [] for label, _ in srcs}
    kernels = {label: [] for label, _ in srcs}
    for k in range(args.repeat):
        for label, src in (srcs if k % 2 == 0 else srcs[::-1]):
            wall, _, split = _sweep(src, [*work, "--chunk", str(args.chunk)], tmp)
            if names is None:
                names = list(split)
                print("| repeat | code | sweep wall s | " + " | ".join(f"{n} s" for n in names)
                      + " |")
                print("|---|---|---|" + "---|" * len(names))
            walls[label].append(wall)
            kernels[label].append(split["kernel"])
            print(f"| {k + 1} | {label} | {wall:.2f} | "
                  + " | ".join(f"{split[n]:.2f}" for n in names) + " |", flush=True)
    print("\n| code | sweep wall s, median (min to max) | kernel s, median |")
    print("|---|---|---|")
    for label, _ in srcs:
        w = walls[label]
        print(f"| {label} | {statistics.median(w):.3f} ({min(w):.2f} to {max(w):.2f}) | "
              f"{statistics.median(kernels[label]):.3f} |")


def main(argv=None):
    if argv is None:
        argv = sys.argv[1:]
    if "--gil" in argv:
        ap = argparse.ArgumentParser()
        ap.add_argument("--gil", action="store_true")
        ap.add_argument("--repeat", type=int, default=3)
        gil(ap.parse_args(argv).repeat)
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--t-end", type=float, default=1e6)
    ap.add_argument("--epsilon", type=float, default=0.15)
    ap.add_argument("--chunk", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--memory-n", type=int, default=200)
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--sweeps-only", action="store_true")
    args = ap.parse_args(argv)
    srcs = (("old", args.old), ("new", args.new))
    work = ["--epsilon", str(args.epsilon), "--n", str(args.n), "--t-end", f"{args.t_end:g}"]
    tmp = tempfile.mkdtemp(prefix="sweep_throughput_")
    try:
        for _, src in srcs:
            # Bytecode for both checkouts, as an install has (pip compiles it): where
            # PYTHONDONTWRITEBYTECODE is set (this project's machines) every command would
            # otherwise compile refsync's ~50 modules from source, 0.13 s of each.
            subprocess.run([sys.executable, "-m", "compileall", "-q", src], check=True,
                           stdout=subprocess.DEVNULL)
        for _, src in srcs:  # warm-up
            _sweep(src, ["--epsilon", str(args.epsilon), "--n", "200", "--t-end", "1e4",
                         "--chunk", str(args.chunk)], tmp)
        if args.sweeps_only:
            sweeps_only(srcs, work, args, tmp)
            return
        print(f"# sweep: refsync sweep --preset paper {' '.join(work)} --chunk {args.chunk} "
              f"--store DIR; bench: refsync bench --preset paper {' '.join(work)} "
              f"--threads {args.threads} --json")
        print("| repeat | code | bench s | events | sweep wall s | bench / sweep | "
              "sweep kernel / bench kernel | sweep peak RSS MB |")
        print("|---|---|---|---|---|---|---|---|")
        splits, ratios = [], {label: [] for label, _ in srcs}
        for k in range(args.repeat):
            for label, src in srcs:
                out, _, _ = _run(src, ["bench", "--preset", "paper", *work, "--threads",
                                       str(args.threads), "--json"])
                b = json.loads(out)
                wall, rss, split = _sweep(src, [*work, "--chunk", str(args.chunk)], tmp)
                splits.append((k + 1, label, wall, split))
                ratios[label].append(b["seconds"] / wall)
                # the chunks' kernel seconds over both threads' bench seconds: the kernels'
                # own slowdown in the sweep (the fold, Python beside them)
                kernel = split["kernel"] / (args.threads * b["seconds"])
                print(f"| {k + 1} | {label} | {b['seconds']:.2f} | {b['events']:,} | {wall:.2f} | "
                      f"{b['seconds'] / wall:.3f} | {kernel:.3f} | {rss:.0f} |", flush=True)
        import statistics
        print("\n| code | bench / sweep, median | mean | min | max |")
        print("|---|---|---|---|---|")
        for label, r in ratios.items():
            print(f"| {label} | {statistics.median(r):.3f} | {statistics.mean(r):.3f} | "
                  f"{min(r):.3f} | {max(r):.3f} |")
        names = list(splits[0][3])
        print("\n| repeat | code | sweep wall s | " + " | ".join(f"{n} s" for n in names) + " |")
        print("|---|---|---|" + "---|" * len(names))
        for k, label, wall, split in splits:
            print(f"| {k} | {label} | {wall:.2f} | "
                  + " | ".join(f"{split[n]:.2f}" for n in names) + " |")
        if args.no_memory:
            return
        print(f"\n# memory: refsync sweep --preset paper --epsilon {args.epsilon} --n "
              f"{args.memory_n} --t-end T --chunk {args.chunk} [--workers 1 --threads "
              f"{args.threads}] --store DIR")
        print("| code | execution | t_end s | wall s | peak RSS MB |")
        print("|---|---|---|---|---|")
        one = ["--workers", "1", "--threads", str(args.threads)]
        for extra, execution in (([], "default"), (one, "--workers 1")):
            for t_end in (args.t_end, 4 * args.t_end):
                for label, src in srcs:
                    wall, rss, _ = _sweep(src, ["--epsilon", str(args.epsilon), "--n",
                                             str(args.memory_n), "--t-end", f"{t_end:g}",
                                             "--chunk", str(args.chunk), *extra], tmp)
                    print(f"| {label} | {execution} | {t_end:g} | {wall:.2f} | {rss:.0f} |",
                          flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
