"""Reference counting left in compiled code, and what it costs (issue 12, item 1).

    python benchmarks/refcounts.py [--repeat 3] [--scan]
    PYTHONPATH=OLD/src python benchmarks/refcounts.py     # the same for another checkout

Part 1, the streaming fold (``refsync.kernels.summaries.fold_event``), the sweep's per-event
work: the events of one trajectory (paper preset, eps 0.15, 1e6 s, about 15,000 events)
folded 100 times by a compiled loop; nanoseconds per event (best of ``--repeat``), and the
increfs numba left in the loop's blocks (``refsync.kernels.refcounts``).

Part 2, ``--scan``: in a child process with an empty numba cache (so that numba keeps the IR)
and without the compile-ahead processes, every kernel path is compiled by short runs (the
three kernels, the three clocks, sampled and folded runs); then, per compiled function of
``refsync.kernels``, the increfs in its own body (its arguments', where the pruner left them)
and, for the kernel entry points, those in blocks on a loop. A few minutes of compilation.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def _refcounts_module():
    """refsync.kernels.refcounts of this checkout (it imports nothing of refsync), so that
    an older checkout on PYTHONPATH, which lacks it, can be measured too."""
    import importlib.util
    path = os.path.join(HERE, "..", "src", "refsync", "kernels", "refcounts.py")
    spec = importlib.util.spec_from_file_location("_refsync_refcounts", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fold_rate(repeat: int):
    from numba import njit

    import refsync
    from refsync.analysis.prevalence import default_start, reference_context
    from refsync.kernels import summaries as KS
    from refsync.noise.thickening import NoiseSpec
    from refsync.simulation import simulate

    plant = refsync.preset("paper")
    orbit, levels, _ = reference_context(plant, "peak")
    init, _ = default_start(plant, orbit)
    ev = simulate(plant, 1e6, init, n=1, noise=NoiseSpec(0.15), seed=1, progress=False).events
    t = ev["t"].to_numpy()
    case = ev["case"].to_numpy().astype(np.int64) - 1
    new = ev["valve"].to_numpy().astype(np.int8)
    p = ev["P"].to_numpy()
    fold_event = KS.fold_event
    RC = _refcounts_module()

    @njit
    def fold_all(reps, t, case, new, p, fold):
        for _ in range(reps):
            fold[2][0, KS.AI_RUNS_NEW] = 0  # (the driver empties the run buffer)
            for e in range(t.shape[0]):
                fold_event(0, t[e], case[e], new[e], p[e], fold)

    N = int(case.max()) + 1
    fold_par = np.array([0.0, 1e6, levels.sync, levels.single, 1.0])
    fold = (fold_par, np.zeros((1, KS.AF_COLS + 3 * N + 1)),
            np.zeros((1, KS.AI_COLS + N), dtype=np.int64), np.zeros((1, len(t))),
            np.zeros((1, len(t), KS.RI_COLS), dtype=np.int64))
    fold_all(1, t, case, new, p, fold)
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        fold_all(100, t, case, new, p, fold)
        best = min(best, time.perf_counter() - start)
    module = fold_all.inspect_llvm(fold_all.signatures[0])
    loop = RC.functions(module)[RC.symbol_of(module, "fold_all")]
    print(f"fold_event: {best * 1e9 / (100 * len(t)):.1f} ns per event (best of {repeat}, "
          f"{len(t)} events x 100); increfs in the loop: "
          f"{RC.refops(loop, in_loops=True)['incref']}")


ENTRY_POINTS = ("run_one_small", "run_one_small_clock", "run_one_queue",
                "run_one_queue_distance_norack", "run_one_exact")


def scan_child():
    from numba.core.registry import CPUDispatcher

    import refsync
    import refsync.kernels
    from refsync import simulation as SIM
    from refsync.analysis.prevalence import default_start, reference_context
    from refsync.kernels import refcounts as RC
    from refsync.noise.thickening import NoiseSpec
    from refsync.simulation import simulate
    from refsync.summaries import SummarySpec

    plant = refsync.preset("paper")
    orbit, levels, _ = reference_context(plant, "peak")
    init, _ = default_start(plant, orbit)
    for kernel in ("auto", "queue", "dense"):
        SIM.KERNEL = kernel
        for clock in ("distance", "time", "arclength"):
            noise = NoiseSpec(0.15, clock=clock)
            simulate(plant, 1e3, init, n=1, noise=noise, seed=1, progress=False,
                     sample_dt=10.0)
            simulate(plant, 1e3, init, n=1, noise=noise, seed=1, progress=False,
                     summaries=SummarySpec(0.0, levels))
    rows = []
    for info in pkgutil.iter_modules(refsync.kernels.__path__):
        module = importlib.import_module(f"refsync.kernels.{info.name}")
        for name, obj in vars(module).items():
            if not (isinstance(obj, CPUDispatcher) and obj.__module__ == module.__name__):
                continue
            for sig in obj.signatures:
                try:
                    ir = obj.inspect_llvm(sig)
                    own = RC.functions(ir)[RC.symbol_of(ir, name)]
                except LookupError:
                    continue
                body = RC.refops(own)["incref"]
                loops = RC.refops(own, in_loops=True)["incref"] if name in ENTRY_POINTS else ""
                if body:
                    rows.append((info.name, name, body, loops))
    print("| module | function | increfs in its body | of them in loops (entry points) |")
    print("|---|---|---|---|")
    for row in sorted(set(rows), key=lambda r: (-r[2], r[1])):
        print("| " + " | ".join(str(x) for x in row) + " |")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scan", action="store_true")
    ap.add_argument("--scan-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scan_child:
        scan_child()
        return
    fold_rate(args.repeat)
    if args.scan:
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache, REFSYNC_COMPILE_AHEAD="0",
                       REFSYNC_COLD_OVERLAP="0")
            subprocess.run([sys.executable, __file__, "--scan-child"], env=env, check=True)


if __name__ == "__main__":
    main()
