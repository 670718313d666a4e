"""What a sweep spends beside its kernels, one cost at a time (issue 12, item 1; eleventh
session). Each section measures one change with and without it, alternated, in fresh
processes where the cost is a process's first (paper preset, eps 0.15, distance clock):

    python benchmarks/sweep_overheads.py [--repeat 3] [SECTION ...]

``--seeds``
    ``refsync.noise.streams.seed_states`` for a chunk of 100 trajectories against numpy's
    SeedSequence built one child at a time (the same states, bit for bit), ms per chunk.
``--one-offs``
    What the first chunk thread of a sweep does before its first kernel, step by step in a
    fresh process: ``import numba`` (through ``refsync.kernels``, as refsync imports it),
    refsync's kernel modules, the references (the kernels'
    cache loads, numba's runtime, the orbit), then two small chunks.
``--faults``
    One chunk's work (``run_chunk``: 100 trajectories over 1e6 s, one kernel thread) in a
    process with glibc's default thresholds and in one after
    ``refsync.process.keep_freed_memory``: minor page faults and Python ms per chunk (its
    seconds less its kernel seconds), medians over 6 chunks after a warm-up.
``--gc``
    The cycle collector during ``refsync sweep --n 200 --t-end 1e4`` (a command's start
    dominates it) with Python's thresholds and with ``refsync.process.collect_less``:
    collections and their ms.
``--t-quantile``
    The first t interval of a fresh process that has imported numba (as a sweep's writing
    thread has): with refsync's quantile file warm, and with ``REFSYNC_T_CACHE=0`` (scipy.special
    imported), CPU ms.
``--entrypoints``
    numba's extension scan (``importlib.metadata.entry_points()``) against refsync's scan of
    the ``entry_points.txt`` files (``kernels.cache_load.numba_extension_declared``), ms, in a
    fresh process each.
``--writer``
    A whole sweep in this process (3000 trajectories over 1e6 s, chunks of 100, warm), with
    its chunk files written and with the files left out (each result kept for the summary
    only): wall s, the chunks' kernel seconds and their threads' CPU seconds over the kernel
    calls; kernel minus CPU is time a kernel thread was neither running nor done (another
    thread had its core, or it waited for the GIL between two trajectories).

``--numba-import`` (twelfth session)
    ``import refsync.kernels`` in a fresh process with refsync's lean import of numba
    (``kernels.cache_load.import_numba``: scipy absent, yaml and importlib.metadata lazy) and
    with ``REFSYNC_NUMBA_LEAN_IMPORT=0``: ms, and which of the three ended up imported.
``--threading-layer`` (twelfth session)
    A chunk's ``set_threads(1)`` and ``kernel_threads()`` in a fresh process after the kernel
    modules: refsync's own setting, against ``numba.set_num_threads(1)`` (which launches
    numba's threading layer first): ms.
``--summary`` (twelfth session)
    The dwell part of a sweep's summary (``combine_chunks``): ``DwellTimes.concatenate`` of
    30 chunks' samples (2 x 1.14 million dwell times, as at n = 3000) and ``summary()``, on two
    threads (``analysis.sync.both_ways``) and on one, in a fresh process each (the first
    touches of the new arrays are part of it): ms.

Without a section, all of them. The host's speed drifts by up to 1.5x within minutes: read
each pair, not one number against another measured apart.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


def _python(code: str, env=None, *args: str) -> dict:
    """Run ``code`` in a fresh Python with ``args``; the JSON its last line prints."""
    p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                       env=dict(os.environ, **(env or {})), cwd=tempfile.gettempdir())
    if p.returncode != 0:
        sys.exit(p.stderr[-2000:])
    return json.loads(p.stdout.strip().splitlines()[-1])


def seeds(repeat: int) -> None:
    import numpy as np

    from refsync.noise.streams import seed_states

    def numpys(seed, n, offset):
        out = np.empty((n, 4), dtype=np.uint64)
        for i in range(n):
            out[i] = np.random.SeedSequence(seed, spawn_key=(offset + i,)).generate_state(
                4, dtype=np.uint64)
        return out
    print("\n## seeds: 100 trajectories' stream states, ms per chunk (min of 20 calls)")
    print("| round | refsync.noise.streams | numpy, a child at a time |")
    print("|---|---|---|")
    for k in range(repeat):
        row = []
        for fn in (seed_states, numpys):
            best = float("inf")
            for i in range(20):
                t = time.perf_counter()
                fn(1, 100, 100 * i)
                best = min(best, time.perf_counter() - t)
            row.append(best * 1e3)
        print(f"| {k + 1} | {row[0]:.3f} | {row[1]:.3f} |", flush=True)


FAULTS = """
import json, resource, statistics, sys
if sys.argv[1] == "kept":
    from refsync.process import keep_freed_memory
    assert keep_freed_memory()
import refsync
from refsync.noise.thickening import NoiseSpec
from refsync.sweeps.engine import run_chunk
plant = refsync.preset("paper")
def job(s, t_end=1e6):
    return {"plant": plant, "noise": NoiseSpec(0.15), "t_end": t_end, "burn_in": 0.0,
            "metric": "peak", "seed": 1, "start": s, "stop": s + 100, "threads": 1,
            "name": "c", "task_id": 0, "coords": {}}
run_chunk(job(0))
faults, python = [], []
for k in range(1, 7):
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    m = run_chunk(job(100 * k))["meta"]
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
    python.append(1e3 * (m["seconds"] - m["kernel_seconds"]))
print(json.dumps({"faults": statistics.median(faults), "python": statistics.median(python)}))
"""


def _modes(repeat: int, title: str, columns: str, code: str, modes, row) -> None:
    """A table of ``code`` run fresh with each (mode, label) of ``modes``, ``repeat`` rounds;
    ``row(d)`` the cells of its JSON ``d``."""
    print(title)
    print(f"| round | {columns} |")
    print("|---|" + "---|" * (columns.count("|") + 1))
    for k in range(repeat):
        for mode, label in modes:
            print(f"| {k + 1} | {label} | {row(_python(code, None, mode))} |", flush=True)


GC = """
import gc, json, shutil, sys, tempfile, time
import refsync.process as P
if sys.argv[1] == "default":
    P.collect_less = lambda: None
acc = {"n": 0, "s": 0.0}
started = {}
def cb(phase, info):
    if phase == "start":
        started["t"] = time.perf_counter()
    else:
        acc["n"] += 1
        acc["s"] += time.perf_counter() - started["t"]
gc.callbacks.append(cb)
store = tempfile.mkdtemp()
shutil.rmtree(store)
from refsync.cli.main import main
try:
    main(["sweep", "--preset", "paper", "--epsilon", "0.15", "--n", "200", "--t-end", "1e4",
          "--chunk", "100", "--store", store])
except SystemExit:
    pass
shutil.rmtree(store, ignore_errors=True)
print(json.dumps(acc))
"""


TQ = """
import json, time
import numba  # as in a sweep: numba (and the scipy package) imported
import numpy as np
from refsync.analysis.prevalence import confidence_interval
values = np.random.default_rng(1).random(100)
c = time.process_time()
confidence_interval(values)
print(json.dumps({"ms": 1e3 * (time.process_time() - c)}))
"""


def t_quantile(repeat: int) -> None:
    from refsync.analysis.t_quantile import t_quantile as tq
    tq(99, 0.975)  # the file warm for df = 99
    print("\n## the first t interval of a process (100 values), CPU ms")
    print("| round | quantile file warm | REFSYNC_T_CACHE=0 (scipy.special imported) |")
    print("|---|---|---|")
    for k in range(repeat):
        warm = _python(TQ)["ms"]
        off = _python(TQ, {"REFSYNC_T_CACHE": "0"})["ms"]
        print(f"| {k + 1} | {warm:.1f} | {off:.1f} |", flush=True)


EP = """
import json, sys, time
import numba
from refsync.kernels.cache_load import numba_extension_declared
t = time.perf_counter()
if sys.argv[1] == "numba":
    from importlib import metadata
    found = list(metadata.entry_points().select(group="numba_extensions", name="init"))
else:
    found = numba_extension_declared()
print(json.dumps({"ms": 1e3 * (time.perf_counter() - t), "found": bool(found)}))
"""


def entrypoints(repeat: int) -> None:
    print("\n## numba's extension scan, ms (fresh process each)")
    print("| round | importlib.metadata.entry_points() | refsync's entry_points.txt scan |")
    print("|---|---|---|")
    for k in range(repeat):
        row = [_python(EP, None, mode) for mode in ("numba", "refsync")]
        print(f"| {k + 1} | {row[0]['ms']:.1f} (found: {row[0]['found']}) | "
              f"{row[1]['ms']:.1f} (found: {row[1]['found']}) |", flush=True)


def writer(repeat: int) -> None:
    import refsync.kernels.small as KS
    from refsync.process import tune
    from refsync.sweeps import run_sweep
    from refsync.sweeps import store as ST
    tune()
    acc = {"kernel": 0.0, "cpu": 0.0}
    original = KS.for_each_trajectory

    def timed(run_one, rows, threads=None):
        w, c = time.perf_counter(), time.thread_time()
        original(run_one, rows, threads)
        acc["kernel"] += time.perf_counter() - w
        acc["cpu"] += time.thread_time() - c
    KS.for_each_trajectory = timed
    write = ST.SweepStore.write_chunk

    def kept_only(self, result):  # what the summary needs, no file
        self._written[result["name"]] = ST.decoded_chunk(result)
    grid = dict(plants=["paper"], epsilon=[0.15], n=3000, t_end=1e6, chunk=100)
    tmp = tempfile.mkdtemp()
    run_sweep(store=os.path.join(tmp, "warm"), **(grid | {"n": 200, "t_end": 1e4}))
    print("\n## the writing thread: a sweep in this process (3000 trajectories, 1e6 s, "
          "chunks of 100, warm)")
    print("| round | chunk files | sweep wall s | kernel s | kernel threads' CPU s | "
          "kernel - CPU s |")
    print("|---|---|---|---|---|---|")
    try:
        for k in range(repeat):
            for files in (True, False):
                ST.SweepStore.write_chunk = write if files else kept_only
                acc.update(kernel=0.0, cpu=0.0)
                store = os.path.join(tmp, "s")
                shutil.rmtree(store, ignore_errors=True)
                t = time.perf_counter()
                run_sweep(store=store, **grid)
                wall = time.perf_counter() - t
                print(f"| {k + 1} | {'written' if files else 'not written'} | {wall:.2f} | "
                      f"{acc['kernel']:.2f} | {acc['cpu']:.2f} | "
                      f"{acc['kernel'] - acc['cpu']:.2f} |", flush=True)
    finally:
        ST.SweepStore.write_chunk = write
        KS.for_each_trajectory = original
        shutil.rmtree(tmp, ignore_errors=True)


ONE_OFFS = """
import json, time
import refsync, numpy
from refsync.process import tune
tune()
import refsync.sweeps.engine as E, refsync.analysis.prevalence as P
from refsync.noise.thickening import NoiseSpec
marks = [("start", time.perf_counter())]
def mark(label):
    marks.append((label, time.perf_counter()))
import refsync.kernels  # numba's import as refsync does it (kernels.cache_load.import_numba)
mark("import numba (through refsync.kernels)")
import refsync.simulation
mark("refsync.simulation (the kernel modules)")
import refsync.analysis.orbit, refsync.analysis.levels
mark("orbit and levels modules")
plant = refsync.preset("paper")
P.reference_context(plant, "peak")
mark("references (cache loads, NRT, the orbit)")
job = {"plant": plant, "noise": NoiseSpec(0.15), "t_end": 1e2, "burn_in": 0.0, "metric": "peak",
       "seed": 1, "start": 0, "stop": 100, "threads": 1, "name": "c", "task_id": 0,
       "coords": {}}
E.run_chunk(job)
mark("a first chunk (100 trajectories over 100 s)")
E.run_chunk(job)
mark("a second one")
print(json.dumps([(label, 1e3 * (t - marks[i][1])) for i, (label, t) in enumerate(marks[1:])]))
"""


def one_offs(repeat: int) -> None:
    print("\n## a sweep chunk thread's one-offs, in a fresh process, ms (each step in turn)")
    rows = [_python(ONE_OFFS) for _ in range(repeat)]
    print("| step | " + " | ".join(f"round {k + 1}" for k in range(repeat)) + " |")
    print("|---|" + "---|" * repeat)
    for i, (label, _) in enumerate(rows[0]):
        print(f"| {label} | " + " | ".join(f"{r[i][1]:.1f}" for r in rows) + " |")


NUMBA_IMPORT = """
import json, os, sys, time
if sys.argv[1] == "plain":
    os.environ["REFSYNC_NUMBA_LEAN_IMPORT"] = "0"
t = time.perf_counter()
import refsync.kernels
ms = 1e3 * (time.perf_counter() - t)
print(json.dumps({"ms": ms, "imported": [m for m in ("scipy", "yaml", "importlib.metadata")
                                         if m in sys.modules]}))
"""

THREADING_LAYER = """
import json, sys, time
import numba
import refsync.simulation
from refsync.kernels.threads import kernel_threads
from refsync.simulation import set_threads
t = time.perf_counter()
if sys.argv[1] == "numba":
    numba.set_num_threads(1)
    n = numba.get_num_threads()
else:
    set_threads(1)
    n = kernel_threads()
print(json.dumps({"ms": 1e3 * (time.perf_counter() - t), "n": n,
                  "modules": len(sys.modules)}))
"""

SUMMARY = """
import json, sys, time
import numpy as np
from refsync.process import tune
tune()
from refsync.analysis import sync as S
if sys.argv[1] == "one":
    S.BOTH_WAYS_MIN = 10 ** 12
rng = np.random.default_rng(1)
m = 38_000  # per chunk and distribution: 2 x 1.14 million over 30 chunks
parts = [{"sync_s": rng.exponential(900.0, m), "desync_s": rng.exponential(400.0, m),
          "sync_peaks": rng.integers(1, 9, m), "desync_peaks": rng.integers(1, 9, m),
          "censored_sync_s": rng.exponential(900.0, 50),
          "censored_desync_s": rng.exponential(400.0, 50)} for _ in range(30)]
t = time.perf_counter()
dwell = S.DwellTimes.concatenate(parts, 1, 1)
c = time.perf_counter()
dwell.summary()
e = time.perf_counter()
print(json.dumps({"concatenate": 1e3 * (c - t), "summary": 1e3 * (e - c)}))
"""


# The sections that run one script fresh per setting: (title, columns, script, settings, cells)
FRESH = {
    "faults": ("page faults: one chunk (100 trajectories, 1e6 s, one thread), medians of 6",
               "allocator | minor faults a chunk | Python ms a chunk", FAULTS,
               (("default", "glibc's thresholds"), ("kept", "keep_freed_memory")),
               lambda d: f"{d['faults']:.0f} | {d['python']:.2f}"),
    "gc": ("cycle collector: refsync sweep --preset paper --epsilon 0.15 --n 200 --t-end 1e4 "
           "--chunk 100", "thresholds | collections | ms", GC,
           (("default", "Python's (700, 10, 10)"), ("collect_less", "collect_less")),
           lambda d: f"{d['n']} | {1e3 * d['s']:.1f}"),
    "numba-import": ("import refsync.kernels (numba's import), fresh process",
                     "import | ms | imported of scipy, yaml, importlib.metadata", NUMBA_IMPORT,
                     (("lean", "lean (refsync's)"), ("plain", "REFSYNC_NUMBA_LEAN_IMPORT=0")),
                     lambda d: f"{d['ms']:.1f} | {', '.join(d['imported']) or 'none'}"),
    "threading-layer": ("a chunk's set_threads(1) and kernel_threads(), fresh process",
                        "setting | ms | threads | modules loaded", THREADING_LAYER,
                        (("refsync", "refsync's"), ("numba", "numba.set_num_threads")),
                        lambda d: f"{d['ms']:.1f} | {d['n']} | {d['modules']}"),
    "summary": ("a sweep's dwell summary: 30 chunks, 2 x 1.14 million dwell times, ms",
                "threads | DwellTimes.concatenate | summary()", SUMMARY,
                (("two", "two (both_ways)"), ("one", "one")),
                lambda d: f"{d['concatenate']:.1f} | {d['summary']:.1f}"),
}


def _fresh(name: str):
    title, columns, code, modes, row = FRESH[name]
    return lambda repeat: _modes(repeat, f"\n## {title}", columns, code, modes, row)


SECTIONS = {"seeds": seeds, "one-offs": one_offs, "faults": _fresh("faults"),
            "gc": _fresh("gc"), "t-quantile": t_quantile, "entrypoints": entrypoints,
            "writer": writer, "numba-import": _fresh("numba-import"),
            "threading-layer": _fresh("threading-layer"), "summary": _fresh("summary")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    for name in SECTIONS:
        ap.add_argument(f"--{name}", action="store_true")
    args = ap.parse_args(argv)
    chosen = [n for n in SECTIONS if getattr(args, n.replace("-", "_"))] or list(SECTIONS)
    for name in chosen:
        SECTIONS[name](args.repeat)


if __name__ == "__main__":
    main()
