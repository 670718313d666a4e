"""Cold and warm start of a refsync command, and where the compilation goes (issue 12, item 3).

Cold: the command runs with ``NUMBA_CACHE_DIR`` pointing at a new empty folder, so numba
compiles every kernel it uses (and writes the cache there; the project's own
``__pycache__`` caches are not touched: numba reads and writes only NUMBA_CACHE_DIR when it
is set). Warm: the same command again with that folder, now filled. Cold and warm runs are
alternated ``--repeats`` times, each cold run with its own new folder.

    python benchmarks/cold_start.py                  # refsync reproduce --quick, 2 repeats
    python benchmarks/cold_start.py --full           # refsync reproduce (the Quickstart)
    python benchmarks/cold_start.py --profile        # compile seconds per function (quick)
    python benchmarks/cold_start.py --kernel         # cold compile of the simulation kernel
                                                     # (and the exact intensity), CPU s
    python benchmarks/cold_start.py --full --src /tmp/old/src --src src
                                   # old and new source trees alternated, cold and warm each
    python benchmarks/cold_start.py --signatures     # kernels compiled more than once (the
                                                     # paper preset's three clocks, the
                                                     # event queue with 8 cases)

``--profile`` runs the command in this process with an empty cache and numba's event API
(``numba.core.event``: one ``numba:compile`` event per compiled signature, nested for
functions compiled while compiling a caller), and prints each function's own compile time
(its event's duration less the nested ones, in CPU seconds of the compiling thread, which
depend less on the load of a shared machine than wall seconds, and in wall seconds) and the
import time of refsync's modules. ``--full`` with ``--profile`` profiles the Quickstart.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def command(full: bool, out: str) -> list[str]:
    return ["refsync", "reproduce", "--out", out, "--overwrite"] + ([] if full else ["--quick"])


def timed_run(cmd, cache_dir: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    started = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def cold_warm(full: bool, repeats: int, extra_cmd=None) -> dict:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(repeats):
            cache = Path(tmp) / f"cache{rep}"
            cache.mkdir()
            cmd = extra_cmd or command(full, str(Path(tmp) / "out"))
            cold = timed_run(cmd, str(cache))
            warm = timed_run(cmd, str(cache))
            rows.append({"cold_s": cold, "warm_s": warm, "cold_minus_warm_s": cold - warm})
    return {"command": " ".join(extra_cmd or command(full, "DIR")), "runs": rows}


def timed_src_run(src: str, full: bool, out: str, cache_dir: str, extra_env=None) -> dict:
    """Wall and CPU seconds (this child and its children, a forked compiler included) of
    ``python -m refsync.cli.main reproduce`` with ``PYTHONPATH=src``."""
    import resource
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=src, **(extra_env or {}))
    cmd = [sys.executable, "-m", "refsync.cli.main"] + command(full, out)[1:]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    started = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "load_before": round(load, 2)}


def side_by_side(variants: list[tuple[str, dict]], full: bool, repeats: int) -> dict:
    """Cold then warm run of each (source tree, environment) in turn (old, new, old, new,
    ...), each cold run with its own new cache folder."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(repeats):
            for i, (src, env) in enumerate(variants):
                cache = Path(tmp) / f"cache{rep}_{i}"
                cache.mkdir()
                out = str(Path(tmp) / f"out{i}")
                cold = timed_src_run(src, full, out, str(cache), env)
                warm = timed_src_run(src, full, out, str(cache), env)
                row = {"src": src, "env": env, "repeat": rep, "cold": cold, "warm": warm,
                       "cold_minus_warm_s": round(cold["wall_s"] - warm["wall_s"], 2)}
                print(json.dumps(row), flush=True)
                rows.append(row)
    return {"command": " ".join(command(full, "DIR")), "runs": rows}


def profile(full: bool) -> dict:
    """Compile time per function, in this process, with an empty cache."""
    tmp = tempfile.mkdtemp()
    os.environ["NUMBA_CACHE_DIR"] = str(Path(tmp) / "cache")
    t_import = time.perf_counter()
    from numba.core import event
    import refsync  # noqa: F401
    from refsync.cli.main import main
    import_s = time.perf_counter() - t_import

    spans = []
    top = []

    class Listener(event.Listener):
        def __init__(self):
            self.stack = []

        def on_start(self, ev):
            self.stack.append([time.perf_counter(), time.thread_time(), 0.0, 0.0])

        def on_end(self, ev):
            start, start_cpu, nested, nested_cpu = self.stack.pop()
            total = time.perf_counter() - start
            total_cpu = time.thread_time() - start_cpu
            if self.stack:
                self.stack[-1][2] += total
                self.stack[-1][3] += total_cpu
            disp = ev.data["dispatcher"]
            name = f"{disp.py_func.__module__}.{disp.py_func.__qualname__}"
            spans.append((name, total - nested, total_cpu - nested_cpu))
            if not self.stack:  # a compilation the command asked for (callees included)
                top.append((name, total, total_cpu))

    listener = Listener()
    started = time.perf_counter()
    started_cpu = time.process_time()
    with event.install_listener("numba:compile", listener):
        try:
            main(command(full, str(Path(tmp) / "out"))[1:])
        except SystemExit as stop:
            if stop.code not in (0, None):
                raise
    wall = time.perf_counter() - started
    cpu = time.process_time() - started_cpu
    per = {}
    for name, own, own_cpu in spans:
        n, s, c = per.get(name, (0, 0.0, 0.0))
        per[name] = (n + 1, s + own, c + own_cpu)
    rows = sorted(({"function": k, "signatures": n, "own_compile_s": s, "own_compile_cpu_s": c}
                   for k, (n, s, c) in per.items()), key=lambda r: -r["own_compile_cpu_s"])
    return {"command": " ".join(command(full, "DIR")), "import_refsync_s": import_s,
            "wall_s": wall, "cpu_s": cpu, "compile_s": sum(r["own_compile_s"] for r in rows),
            "compile_cpu_s": sum(r["own_compile_cpu_s"] for r in rows), "functions": rows,
            "top_level": [{"function": k, "compile_s": s, "compile_cpu_s": c}
                          for k, s, c in top]}


def kernel_compile(intensity: bool = True) -> dict:
    """CPU and wall seconds of the cold compilation of what a short distance-clock simulate
    (preset paper, eps 0.1, 1 thread) and then the exact curve intensity compile, in this
    process with an empty cache, and the CPU seconds of numba's two costliest compiler
    passes (own time: type inference, and native lowering, which includes LLVM)."""
    import collections
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp()
    from numba.core import compiler_machinery as machinery
    own = collections.Counter()
    stack = []
    run_pass = machinery.PassManager._runPass

    def timed_pass(self, index, pss, state):
        stack.append(0.0)
        start = time.thread_time()
        try:
            return run_pass(self, index, pss, state)
        finally:
            spent = time.thread_time() - start
            own[pss.name()] += spent - stack.pop()
            if stack:
                stack[-1] += spent

    machinery.PassManager._runPass = timed_pass
    import refsync
    from refsync import simulation
    plant = refsync.preset("paper")
    res = {}
    cpu, wall = time.process_time(), time.perf_counter()
    run = simulation.simulate(plant, 50.0, [[0.0, 2.5, 0.068]], noise=refsync.NoiseSpec(0.1),
                              n=2, seed=1, threads=1, progress=False)
    res["simulate"] = {"cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - wall}
    if intensity:
        from refsync.analysis.intensity import curve_intensity
        cpu, wall = time.process_time(), time.perf_counter()
        curve_intensity(run, ("T_1", "T_2"), bins=10, plant=plant)
        res["intensity"] = {"cpu_s": time.process_time() - cpu,
                            "wall_s": time.perf_counter() - wall}
    res["passes_cpu_s"] = {k: round(v, 2) for k, v in own.most_common(4)}
    res["load_average"] = os.getloadavg()[0]
    return res


def several_signatures() -> dict:
    """Compile, in this process with an empty cache, short simulations of the paper preset
    with each clock and of the physical preset with 8 cases (the event queue), and list every
    refsync function compiled for more than one set of argument types (each set is a
    compile of its own: a literal constant passed where a variable is passed elsewhere
    doubles a callee's compile; ``kernels/__init__.py``, "Compilation options")."""
    import importlib
    import pkgutil
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp()
    from numba.core.registry import CPUDispatcher
    import refsync
    import refsync.kernels
    from refsync import simulation
    from refsync.analysis.sync import spread_start
    runs = [("paper", None, c) for c in ("distance", "time", "arclength")] + \
        [("physical", 8, c) for c in ("distance", "time")]
    for name, cases, clock in runs:
        plant = refsync.preset(name, cases)
        simulation.simulate(plant, 50.0, [spread_start(plant)],
                            noise=refsync.NoiseSpec(0.1, clock=clock), n=2, seed=1, threads=1,
                            progress=False)
    out = {}
    for m in pkgutil.iter_modules(refsync.kernels.__path__):
        mod = importlib.import_module("refsync.kernels." + m.name)
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher) and len(obj.signatures) > 1:
                key = f"{obj.py_func.__module__}.{obj.py_func.__qualname__}"
                out[key] = [[str(t) for t in sig] for sig in obj.signatures]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--full", action="store_true", help="refsync reproduce without --quick")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--top", type=int, default=40, help="--profile: functions listed")
    ap.add_argument("--kernel", action="store_true",
                    help="cold compile of the simulation kernel and the exact intensity only")
    ap.add_argument("--signatures", action="store_true",
                    help="list the kernels compiled for more than one set of argument types")
    ap.add_argument("--cmd", default=None, help="another command line to time cold and warm")
    ap.add_argument("--src", action="append", default=None, metavar="DIR",
                    help="source trees (PYTHONPATH) to alternate, cold and warm each, e.g. "
                         "--src /tmp/old/src --src src; CPU includes child processes")
    ap.add_argument("--without-overlap", action="store_true",
                    help="with --src: also the last tree with REFSYNC_COLD_OVERLAP=0 (the others "
                         "run with the environment as it is; REFSYNC_COLD_OVERLAP=1 forks "
                         "whatever the load)")
    args = ap.parse_args()
    if args.src:
        variants = [(str(Path(p).resolve()), {}) for p in args.src]
        if args.without_overlap:  # the last tree once more, without the forked compiler
            variants.append((variants[-1][0], {"REFSYNC_COLD_OVERLAP": "0"}))
        side_by_side(variants, args.full, args.repeats)
        return
    if args.kernel:
        print(json.dumps(kernel_compile(), indent=1))
        return
    if args.signatures:
        for name, sigs in several_signatures().items():
            print(f"{name}: {len(sigs)} signatures")
            first = sigs[0]
            for sig in sigs:  # the argument positions where the signatures differ
                print("   ", {i: t for i, t in enumerate(sig) if any(
                    len(o) <= i or o[i] != t for o in sigs)} or "(same types)")
        return
    if args.profile:
        res = profile(args.full)
        print(f"{res['command']}: wall {res['wall_s']:.1f} s (cold; CPU {res['cpu_s']:.1f} s),"
              f" compile {res['compile_s']:.1f} s (CPU {res['compile_cpu_s']:.1f} s),"
              f" import refsync {res['import_refsync_s']:.1f} s")
        print("compilations the command started (callees included), in order: CPU s (wall s)")
        for r in res["top_level"]:
            print(f"  {r['compile_cpu_s']:7.2f} ({r['compile_s']:6.2f})  {r['function']}")
        print("per function: own compile CPU s (wall s), signatures")
        for r in res["functions"][:args.top]:
            print(f"  {r['own_compile_cpu_s']:7.2f} ({r['own_compile_s']:6.2f})  {r['signatures']:2d}"
                  f"  {r['function']}")
        return
    res = cold_warm(args.full, args.repeats, args.cmd.split() if args.cmd else None)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
