"""The trajectory dispatcher of the kernels (refsync.kernels.threads): every trajectory once,
on the threads asked for, and a failing call raised in the caller."""
import threading

import numpy as np

import pytest

from refsync.kernels.threads import for_each_trajectory


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_every_trajectory_runs_once(threads):
    seen, names = [], set()
    lock = threading.Lock()

    def run_one(r):
        with lock:
            seen.append(r)
            names.add(threading.current_thread().name)

    for_each_trajectory(run_one, range(3, 40), threads)
    assert sorted(seen) == list(range(3, 40))
    assert len(names) <= threads


def test_threads_run_at_the_same_time():
    """Two calls that wait for each other finish only if they run on two threads at once."""
    barrier = threading.Barrier(2, timeout=10)
    for_each_trajectory(lambda r: barrier.wait(), [0, 1], 2)


def test_an_exception_in_a_call_is_raised_and_stops_the_others():
    ran = []

    def run_one(r):
        ran.append(r)
        if r == 2:
            raise ValueError("trajectory 2")

    with pytest.raises(ValueError, match="trajectory 2"):
        for_each_trajectory(run_one, range(1000), 2)
    assert len(ran) < 1000


def _queue_run(plant, noise, monkeypatch, variant):
    from refsync import simulation as S
    from refsync.kernels import queue as Q
    monkeypatch.setattr(S, "KERNEL", "queue")  # ("auto": N = 2 takes a small-N kernel)
    if variant is not None:
        monkeypatch.setattr(Q, "uses_distance_norack", lambda options, stages: variant)
    return S.simulate(plant, 3e4, [[0.0, 2.5, 0.068]], noise=noise, n=3, seed=12, threads=2,
                      progress=False)


def test_the_distance_norack_variant_gives_the_full_kernels_bits(monkeypatch):
    """run_one_queue_distance_norack (the queue kernel compiled without the time clock and
    the rack) gives the same events, bit for bit, as run_one_queue."""
    import refsync
    from refsync.kernels import queue as Q
    plant = refsync.preset("paper")
    noise = refsync.NoiseSpec(0.1)
    assert Q.uses_distance_norack(np.array([0, 0, 1, 1]), np.zeros((1, 2)))
    lean = _queue_run(plant, noise, monkeypatch, None)
    full = _queue_run(plant, noise, monkeypatch, False)
    assert len(lean.events) > 100
    assert lean.events.equals(full.events)


def test_the_variants_stubs_raise_if_reached(monkeypatch):
    """Forced onto a time-clock run, the variant raises instead of computing nonsense."""
    import refsync
    from refsync.kernels import queue as Q
    plant = refsync.preset("paper")
    with pytest.raises(AssertionError, match=Q.LEFT_OUT):
        _queue_run(plant, refsync.NoiseSpec(0.1, clock="time"), monkeypatch, True)


@pytest.mark.parametrize("n,threads", [(1, 2), (2, 2), (7, 2), (1000, 2), (10, 3), (97, 16)])
def test_threads_take_rows_far_apart(n, threads):
    """Every row once, and the rows the threads take together (consecutive items) lie
    n / threads apart, not next to each other (false sharing, kernels/threads.py)."""
    from refsync.kernels.threads import _spread
    rows = list(range(100, 100 + n))
    order = _spread(rows, threads)
    assert sorted(order) == rows
    part = -(-n // threads)
    # While every part still has rows, each round of `threads` items takes one from each.
    for j in range(max(0, n - (threads - 1) * part)):
        assert order[j * threads:(j + 1) * threads] == [100 + j + i * part
                                                      for i in range(threads)]


THREADS_SCRIPT = '''
import json, sys, threading
import numba
import refsync
from numba.np.ufunc import parallel
from refsync.analysis.prevalence import estimate_prevalence
from refsync.kernels.threads import kernel_threads, numba_threads_as_set
from refsync.simulation import set_threads
plant = refsync.preset("paper")
res = estimate_prevalence(plant, 0.15, n=4, t_end=2e4)
out = {"launched": parallel._is_initialized, "mp": "multiprocessing" in sys.modules,
       "default": kernel_threads(), "config": numba.config.NUMBA_NUM_THREADS, "f": res.f}
one = estimate_prevalence(plant, 0.15, n=4, t_end=2e4, threads=1)  # set, still not launched
out.update(launched_set=parallel._is_initialized, set=kernel_threads(), f1=one.f)
seen = []
t = threading.Thread(target=lambda: seen.append(kernel_threads()))  # per thread, as numba
t.start(); t.join()
numba_threads_as_set()  # before a prange kernel: numba's own setting follows refsync's
out.update(launched_after=parallel._is_initialized, numba_after=numba.get_num_threads(),
           other_thread=seen[0])
set_threads(2 if out["config"] >= 2 else 1)  # once launched, both change together
out.update(both=[kernel_threads(), numba.get_num_threads()])
print(json.dumps(out))
'''


def test_kernel_threads_without_numbas_threading_layer():
    # refsync's number of kernel threads without launching numba's threading layer (a
    # prevalence run, with and without threads given), numba's setting following it before a
    # prange kernel, per calling thread as numba's; the same results either way
    import json
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}
    p = subprocess.run([sys.executable, "-c", THREADS_SCRIPT], capture_output=True, text=True,
                       env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert not out["launched"] and not out["mp"] and not out["launched_set"]
    assert out["default"] == out["config"] == out["other_thread"] >= 1
    assert out["set"] == 1 and out["f1"] == out["f"]
    assert out["launched_after"] and out["numba_after"] == 1
    expect = 2 if out["config"] >= 2 else 1
    assert out["both"] == [expect, expect]
