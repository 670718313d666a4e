"""Experiments on copies of refsync's kernels (issue 12, items 3 and 4): changes measured before
they are made in ``src/refsync/kernels/`` (which this script never edits).

Each variant is a copy of ``src/refsync/kernels`` in a temporary package with text patches
applied. For each variant, in its own subprocess with an empty ``NUMBA_CACHE_DIR``:

* ``compile_s``: the first call of ``run_ensemble_queue`` (the distance-clock kernel) on a tiny
  run, i.e. its cold compile, and the number of compiled signatures of ``run_one_queue``;
* ``events_per_s``: then, warm, the Fig. 4 workload (paper preset, N = 2, 100 trajectories on
  [0, 1e6] s, eps = 0.1, one thread, events counted), best of ``--repeats``, the variants
  taking turns.

    python benchmarks/kernel_variants.py [--variants as_is,int64_index] [--repeats 3]

Variants:

``as_is``        the kernels unchanged.
``int64_index``  ``run_ensemble_queue`` passes ``np.int64(r)`` to ``run_one_queue``: inside a
                 ``prange`` numba types the loop index as int64 while typing the function and
                 as uint64 in the parallel loop body, so ``run_one_queue`` (and the helpers
                 that take r) is compiled twice.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "refsync" / "kernels"

PATCHES = {
    "as_is": [],
    "int64_index": [("queue.py", "        run_one_queue(r, t_stop,", "        run_one_queue(np.int64(r), t_stop,")],
}

CHILD = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
import kvariant.queue as Q
from kvariant.rng import seed_states
from kvariant import ensemble as K
import refsync
from refsync.benchmarking import spread_start

plant = refsync.preset("paper")
arr = plant.as_arrays()
mode, repeats = sys.argv[2], int(sys.argv[3])


def run(n, t_end, eps=0.1, seed=0):
    N = plant.n_cases
    x0 = spread_start(plant)
    T = np.tile(np.array(x0[:N]), (n, 1)); P = np.full(n, x0[N]); valve = np.zeros((n, N), np.int8)
    t = np.zeros(n); j = np.zeros(n, np.int64); lev = np.zeros((n, N)); aux = np.zeros((n, N))
    rng = seed_states(seed, n); epsa = np.full(N, eps)
    K.init_levels(K.METHOD_EXACT, K.CLOCK_DISTANCE, epsa, lev, aux, rng, T, valve, arr["T_l"], arr["T_u"])
    group, kg = Q.k_groups(arr["k"])
    z = lambda *s, d=np.float64: np.zeros(s, d)
    ksample = z(n, d=np.int64); status = z(n, d=np.int64); qstats = z(n, len(Q.QSTATS), d=np.int64)
    started = time.perf_counter()
    Q.run_ensemble_queue(t_end, t_end, 0.0, arr["a"], arr["b"], arr["k"], arr["g"], arr["f"], arr["m"],
                         arr["T_l"], arr["T_u"], epsa, plant.alpha, plant.beta, group, kg, t, j, T, P,
                         valve, lev, rng, ksample, status, False, False, z(n, 0), z(n, 0, d=np.int64),
                         z(n, 0, d=np.int32), z(n, 0, d=np.int8), z(n, 0, 0), z(n, d=np.int64), 0.0,
                         z(n, 0, N + 1), z(n, 0, N, d=np.int8), z(n, d=np.int64), qstats)
    return time.perf_counter() - started, int(j.sum())


if mode == "compile":
    secs, _ = run(1, 10.0)
    print(json.dumps({"compile_s": secs, "run_one_queue_signatures": len(Q.run_one_queue.signatures)}))
else:
    run(1, 10.0)
    best, events = min(run(100, 1e6) for _ in range(repeats))
    print(json.dumps({"seconds": best, "events": events, "events_per_s": events / best}))
"""


def make_variant(root: Path, name: str) -> Path:
    base = root / name
    pkg = base / "kvariant"
    shutil.copytree(SRC, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    for fname, old, new in PATCHES[name]:
        path = pkg / fname
        text = path.read_text()
        if old not in text:
            sys.exit(f"kernel_variants: patch of {name} does not apply to {fname}: {old!r}")
        path.write_text(text.replace(old, new))
    return base


def child(base: Path, mode: str, cache: Path, repeats: int) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CHILD, str(base), mode, str(repeats)], env=env,
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", default=",".join(PATCHES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=1, help="cold compiles per variant, alternated")
    args = ap.parse_args()
    names = args.variants.split(",")
    results = {n: {"compile": [], "speed": []} for n in names}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        bases = {n: make_variant(root, n) for n in names}
        for rnd in range(args.rounds):
            for n in names:
                cache = root / f"cache_{n}_{rnd}"
                cache.mkdir()
                results[n]["compile"].append(child(bases[n], "compile", cache, 1))
        for rnd in range(args.repeats):
            for n in names:
                results[n]["speed"].append(child(bases[n], "speed", root / f"cache_{n}_0", 1))
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
