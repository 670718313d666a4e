"""Sweep throughput against the kernel, two checkouts side by side (issue 12, item 1).

    python benchmarks/sweep_throughput.py OLD_SRC NEW_SRC [--repeat 2] [--n 3000]
        [--t-end 1e6] [--epsilon 0.15] [--chunk 100] [--threads 2] [--memory-n 200]

Each repeat runs, for OLD then NEW (PYTHONPATH=SRC, alternated):

* ``refsync bench --preset paper --epsilon E --n N --t-end T --threads K --json``: the
  kernel's seconds for the same trajectories (events counted, not recorded);
* ``refsync sweep --preset paper --epsilon E --n N --t-end T --chunk C --store DIR`` (the
  default local execution), timed as a whole command (wall seconds, imports and the Dask
  cluster included) under ``/usr/bin/time -v`` (peak RSS of the largest process);

and prints bench seconds / sweep wall seconds (the issue's target: >= 0.75), then where each
sweep's wall seconds went, from its store (``log.jsonl`` times, each chunk's ``seconds`` and
``kernel_seconds``): ``start`` from the command's start to the run's first log line (imports,
store), ``cluster`` from there to the first chunk's start, ``kernel`` and ``chunk python``
(the chunks' kernel seconds and the rest of their seconds, summed over chunks: with worker
processes they run in parallel, so the sums exceed the span), ``summary`` from the last chunk
to the run's end (combining, summary.nc) and ``exit`` from there to the command's end. Then the memory
in the horizon: ``refsync sweep ... --n M --workers 1 --threads K`` (one process, so that the
peak RSS is the whole sweep's) at t_end T and 4 T, peak RSS of each. One untimed warm-up
sweep per checkout first (numba loads or compiles its caches).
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
    first = min(chunks, key=lambda r: r["time"])
    return {"start": start - began, "cluster": first["time"] - first["seconds"] - start,
            "kernel": kernel, "chunk python": python,
            "summary": end - max(r["time"] for r in chunks), "exit": began + wall - end}


def main(argv=None):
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
    args = ap.parse_args(argv)
    srcs = (("old", args.old), ("new", args.new))
    work = ["--epsilon", str(args.epsilon), "--n", str(args.n), "--t-end", f"{args.t_end:g}"]
    tmp = tempfile.mkdtemp(prefix="sweep_throughput_")
    try:
        for _, src in srcs:  # warm-up
            _sweep(src, ["--epsilon", str(args.epsilon), "--n", "200", "--t-end", "1e4",
                         "--chunk", str(args.chunk)], tmp)
        print(f"# sweep: refsync sweep --preset paper {' '.join(work)} --chunk {args.chunk} "
              f"--store DIR; bench: refsync bench --preset paper {' '.join(work)} "
              f"--threads {args.threads} --json")
        print("| repeat | code | bench s | events | sweep wall s | bench / sweep | sweep peak RSS MB |")
        print("|---|---|---|---|---|---|---|")
        splits = []
        for k in range(args.repeat):
            for label, src in srcs:
                out, _, _ = _run(src, ["bench", "--preset", "paper", *work, "--threads",
                                       str(args.threads), "--json"])
                b = json.loads(out)
                wall, rss, split = _sweep(src, [*work, "--chunk", str(args.chunk)], tmp)
                splits.append((k + 1, label, wall, split))
                print(f"| {k + 1} | {label} | {b['seconds']:.2f} | {b['events']:,} | {wall:.2f} | "
                      f"{b['seconds'] / wall:.2f} | {rss:.0f} |", flush=True)
        names = list(splits[0][3])
        print("\n| repeat | code | sweep wall s | " + " | ".join(f"{n} s" for n in names) + " |")
        print("|---|---|---|" + "---|" * len(names))
        for k, label, wall, split in splits:
            print(f"| {k} | {label} | {wall:.2f} | "
                  + " | ".join(f"{split[n]:.2f}" for n in names) + " |")
        if args.no_memory:
            return
        print(f"\n# memory: refsync sweep --preset paper --epsilon {args.epsilon} --n "
              f"{args.memory_n} --t-end T --chunk {args.chunk} --workers 1 --threads "
              f"{args.threads} --store DIR")
        print("| code | t_end s | wall s | peak RSS MB |")
        print("|---|---|---|---|")
        for t_end in (args.t_end, 4 * args.t_end):
            for label, src in srcs:
                wall, rss, _ = _sweep(src, ["--epsilon", str(args.epsilon), "--n",
                                         str(args.memory_n), "--t-end", f"{t_end:g}", "--chunk",
                                         str(args.chunk), "--workers", "1", "--threads",
                                         str(args.threads)], tmp)
                print(f"| {label} | {t_end:g} | {wall:.2f} | {rss:.0f} |", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
