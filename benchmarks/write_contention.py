"""Do a sweep's chunk writes slow its chunk threads' kernels more than their CPU time would?
(issue 12, tenth session)

    python benchmarks/write_contention.py [--repeat 2]

Two threads each run one chunk's work (``estimate_prevalence``, paper preset, 100
trajectories over 1e6 s, eps 0.15, one kernel thread; the GIL switch interval of the sweep's
chunk threads, ``refsync.sweeps.engine.GIL_SWITCH_S``), while the main thread

* ``alone``: sleeps;
* ``writes``: writes a real chunk's file to a store (``SweepStore.write_chunk``: netCDF4,
  fsync, digest, marker), then sleeps 30 ms, until the kernels are done;
* ``python``: spins in Python for 6 ms, then sleeps 30 ms;

and prints each kernel thread's kernel seconds and how long the main thread was busy. If the
writes cost the kernel threads more than the spinning (per second of the main thread's busy
time), something in them holds the GIL that a kernel thread needs between trajectories.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time

import refsync
from refsync.analysis.prevalence import estimate_prevalence, reference_context
from refsync.noise.thickening import NoiseSpec
from refsync.sweeps.engine import GIL_SWITCH_S, _job, chunk_interval, run_chunk
from refsync.sweeps.grid import sweep_spec
from refsync.sweeps.store import SweepStore


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    spec = sweep_spec(["paper"], [0.15], n=200, t_end=1e6, chunk=100)
    chunk = chunk_interval(run_chunk(_job(spec, spec.chunks(spec.tasks()[0])[0], 1)))
    store = SweepStore.open(tempfile.mkdtemp(prefix="write_contention_") + "/s", spec,
                            extend=False, source="benchmark")
    plant = refsync.preset("paper")
    orbit, levels, ref = reference_context(plant, "peak")

    def kernel(out, i):
        res = estimate_prevalence(plant, NoiseSpec(0.15), n=100, t_end=1e6, threads=1,
                                  orbit=orbit, levels=levels, overlap_reference=ref,
                                  seed_offset=1000 * i)
        out[i] = res.kernel_seconds

    default = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_S)
    written = 0
    print("| round | main thread | its busy s | events of it | kernel s, thread 1 | thread 2 |")
    print("|---|---|---|---|---|---|")
    try:
        for k in range(args.repeat):
            for mode in ("alone", "writes", "python"):
                out = {}
                threads = [threading.Thread(target=kernel, args=(out, i)) for i in range(2)]
                for t in threads:
                    t.start()
                busy, count = 0.0, 0
                while any(t.is_alive() for t in threads):
                    if mode == "alone":
                        time.sleep(0.01)
                        continue
                    started = time.perf_counter()
                    if mode == "writes":
                        store.write_chunk(dict(chunk, name=f"copy-{written}"))
                        written += 1
                    else:
                        while time.perf_counter() - started < 0.006:
                            pass
                    busy += time.perf_counter() - started
                    count += 1
                    time.sleep(0.03)
                for t in threads:
                    t.join()
                print(f"| {k + 1} | {mode} | {busy:.3f} | {count} | {out[0]:.3f} | {out[1]:.3f} |",
                      flush=True)
    finally:
        sys.setswitchinterval(default)
        store.close()


if __name__ == "__main__":
    main()
