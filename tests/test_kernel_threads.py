"""The trajectory dispatcher of the kernels (refsync.kernels.threads): every trajectory once,
on the threads asked for, and a failing call raised in the caller."""
import threading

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
