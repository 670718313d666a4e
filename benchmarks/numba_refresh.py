"""What numba's registry refresh costs a command, and what skipping it on cache loads saves
(refsync/kernels/cache_load.py; issue 12, tenth session).

    python benchmarks/numba_refresh.py [--repeat 3] [--src SRC ...]

Each repeat, in fresh processes (the refresh happens once per process):

* ``import numpy``, ``import numba`` and numba's ``cpu_target.target_context.refresh()``,
  timed apart (``time.perf_counter``), and whether the refresh imported scipy.linalg;
* ``refsync sweep --preset paper --epsilon 0.15 --n 2 --t-end 1e3 --store DIR``, a sweep
  whose work is nothing but its one-offs, as a whole command (wall seconds), with
  ``REFSYNC_NUMBA_REFRESH=1`` (numba's own cache loads) and without, alternated, for each
  ``--src`` (``PYTHONPATH``; default the installed refsync).

The bytecode of each ``--src`` is compiled first (``python -m compileall``), as an install
has it: where ``PYTHONDONTWRITEBYTECODE`` is set every command would otherwise compile
refsync's modules from source (0.13 s of each). One untimed sweep per source first (numba's
cache).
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

PROBE = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
import numba
t2 = time.perf_counter()
from numba.core.registry import cpu_target
ctx = cpu_target.target_context
t3 = time.perf_counter()
ctx.refresh()
t4 = time.perf_counter()
print(json.dumps({"numpy_s": t1 - t0, "numba_s": t2 - t1, "refresh_s": t4 - t3,
                  "refresh_imported_scipy_linalg": "scipy.linalg" in sys.modules}))
"""


def _sweep(src, store, opt_out):
    env = dict(os.environ)
    env.pop("REFSYNC_NUMBA_REFRESH", None)
    if opt_out:
        env["REFSYNC_NUMBA_REFRESH"] = "1"
    if src:
        env["PYTHONPATH"] = src
    shutil.rmtree(store, ignore_errors=True)
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "refsync.cli.main", "sweep", "--preset", "paper",
                    "--epsilon", "0.15", "--n", "2", "--t-end", "1e3", "--store", store],
                   env=env, check=True, capture_output=True, cwd=tempfile.gettempdir())
    return time.perf_counter() - started


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--src", action="append", default=None,
                    help="a checkout's src folder (PYTHONPATH); repeatable")
    args = ap.parse_args(argv)
    srcs = args.src or [None]
    for src in srcs:
        if src:
            subprocess.run([sys.executable, "-m", "compileall", "-q", src], check=True,
                           stdout=subprocess.DEVNULL)
    tmp = tempfile.mkdtemp(prefix="numba_refresh_")
    store = os.path.join(tmp, "store")
    try:
        print("| repeat | import numpy s | import numba s | refresh s | scipy.linalg imported |")
        print("|---|---|---|---|---|")
        for k in range(args.repeat):
            p = subprocess.run([sys.executable, "-c", PROBE], check=True, capture_output=True,
                               text=True)
            r = json.loads(p.stdout)
            print(f"| {k + 1} | {r['numpy_s']:.3f} | {r['numba_s']:.3f} | {r['refresh_s']:.3f} "
                  f"| {r['refresh_imported_scipy_linalg']} |", flush=True)
        for src in srcs:
            _sweep(src, store, False)  # numba's cache
        print("\n# refsync sweep --preset paper --epsilon 0.15 --n 2 --t-end 1e3 --store DIR, "
              "whole command")
        print("| repeat | src | REFSYNC_NUMBA_REFRESH=1 s | default s |")
        print("|---|---|---|---|")
        for k in range(args.repeat):
            for src in srcs:
                slow = _sweep(src, store, True)
                fast = _sweep(src, store, False)
                print(f"| {k + 1} | {src or 'installed'} | {slow:.2f} | {fast:.2f} |",
                      flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
