"""Trajectories on several cores: a compiled per-trajectory kernel called from Python threads.

Why not ``numba.prange``: numba compiles a ``parallel=True`` wrapper by linking the whole
callee (the per-trajectory kernel and every helper it calls) into the wrapper's module and
optimizing it all again, plus the parallel gufunc around the loop; for the event-queue kernel
that wrapper alone took 10.4 s of a 50 s cold compile (``benchmarks/cold_start.py
--profile``, docs/performance.md "Cold start"), for a loop of four lines. Here the
per-trajectory kernels are compiled with ``nogil=True`` and called once per trajectory from
``threads`` Python threads (the calling thread is one of them), each taking the next
trajectory not yet taken. A trajectory owns its rows of every array (state, counters, random
stream, buffers), so the results do not depend on the number of threads or on which thread
ran which trajectory. The threads take the trajectories in an order that keeps the rows
they write at the same time far apart in memory (:func:`_spread`).

The number of threads is :func:`kernel_threads`: as set by
:func:`refsync.simulation.set_threads` (``--threads``) in the calling thread, else numba's
(``numba.set_num_threads``), all cores by default.
"""
from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor, wait

_pool: ThreadPoolExecutor | None = None
_pool_workers = 0
_pool_lock = threading.Lock()
POOL_PREFIX = "refsync-kernel"  # the kept threads' names


_setting = threading.local()  # refsync's number of kernel threads, per calling thread


def kernel_threads() -> int:
    """The number of threads the kernels use, for the calling thread: the last
    :func:`set_kernel_threads` of this thread; else numba's setting (``numba.set_num_threads``)
    where numba's threading layer runs, else ``NUMBA_NUM_THREADS`` (all cores by default).

    Why refsync keeps its own number: ``numba.get_num_threads()`` and ``numba.set_num_threads``
    first launch numba's threading layer (OpenMP here: its library, its worker threads,
    multiprocessing and 8 more modules imported): 5 to 8 ms in a sweep's first chunk after
    the kernel modules (``benchmarks/sweep_overheads.py --threading-layer``), 17 to 20 ms
    right after ``import numba``, for the ``prange`` loops that refsync's kernels do not use
    (only :func:`refsync.kernels.summaries.reduce_events` has one: :func:`numba_threads_as_set`
    before it). Numba's number is ``NUMBA_NUM_THREADS`` until ``numba.set_num_threads`` is
    called, and that call launches the layer (numba's documentation says as much)."""
    n = getattr(_setting, "threads", None)
    if n is not None:
        return n
    import numba
    return numba.get_num_threads() if _numba_launched() else int(numba.config.NUMBA_NUM_THREADS)


def set_kernel_threads(n: int) -> None:
    """Set this thread's number of kernel threads (an int in [1, NUMBA_NUM_THREADS], checked
    by the caller); numba's setting too where its threading layer runs already."""
    _setting.threads = int(n)
    if _numba_launched():
        import numba
        numba.set_num_threads(int(n))


def numba_threads_as_set() -> None:
    """Before a ``prange`` kernel: numba's setting for this thread = :func:`kernel_threads`
    (launching numba's threading layer where it is not running yet)."""
    import numba
    n = kernel_threads()
    if not _numba_launched() or numba.get_num_threads() != n:
        numba.set_num_threads(n)


def _numba_launched() -> bool:
    try:
        from numba.np.ufunc import parallel
        return bool(parallel._is_initialized)
    except (ImportError, AttributeError):  # pragma: no cover - another numba layout
        return True


def _executor(workers: int) -> ThreadPoolExecutor:
    """A pool with at least ``workers`` threads, kept for the next call (starting threads
    costs ~0.1 ms each, a kernel call can be shorter)."""
    global _pool, _pool_workers
    with _pool_lock:
        if _pool is None or _pool_workers < workers:
            if _pool is not None:
                _pool.shutdown(wait=False)
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix=POOL_PREFIX)
            _pool_workers = workers
        return _pool


def release_pool() -> bool:
    """Stop the kept threads where no other thread could be using them (every thread but
    the caller is one of them: idle, since only callers outside the pool submit work), so
    that this process has no other Python thread, e.g. before it forks
    (:mod:`refsync.forked`); the next call starts new ones. True if this process now runs
    no other thread."""
    global _pool, _pool_workers
    with _pool_lock:
        others = [t for t in threading.enumerate() if t is not threading.current_thread()]
        if _pool is not None and all(t.name.startswith(POOL_PREFIX) for t in others):
            _pool.shutdown(wait=True)
            _pool = None
            _pool_workers = 0
            others = []
        return not others


def _spread(rows: list, threads: int) -> list:
    """``rows`` in the order the threads take them: ``threads`` consecutive items come from
    parts of the list ``len(rows) / threads`` apart.

    Why: the threads run trajectories taken one after the other at the same time, and a
    trajectory writes its rows of the shared arrays at every event (its random stream,
    32 bytes a row; its counters, 40 bytes). Taken in order, trajectories r and r + 1 shared
    cache lines, which the two cores then passed back and forth at every write (false
    sharing): on 2 cores the paper preset ran slower on two threads than on one (3.4 against
    3.0 s for 1000 trajectories over 1e6 s; 1.5 s on two threads in this order,
    docs/performance.md)."""
    n = len(rows)
    part = -(-n // threads)
    return [rows[i * part + j] for j in range(part) for i in range(threads) if i * part + j < n]


def for_each_trajectory(run_one, rows, threads: int | None = None) -> None:
    """Call ``run_one(r)`` for every trajectory index r in ``rows`` (ints), on ``threads``
    threads (default :func:`kernel_threads`). ``run_one`` should spend its time in a
    ``nogil`` kernel; it must touch only trajectory r's rows. An exception in any call is
    raised here, after the other threads have stopped taking trajectories."""
    rows = [int(r) for r in rows]
    threads = kernel_threads() if threads is None else int(threads)
    threads = max(1, min(threads, len(rows)))
    if threads == 1:
        for r in rows:
            run_one(r)
        return
    taken = iter(_spread(rows, threads))
    lock = threading.Lock()
    stop = threading.Event()

    def work():
        while not stop.is_set():
            with lock:
                r = next(taken, None)
            if r is None:
                return
            try:
                run_one(r)
            except BaseException:
                stop.set()
                raise

    futures = [_executor(threads - 1).submit(work) for _ in range(threads - 1)]
    try:
        work()
    except BaseException:
        stop.set()
        raise
    finally:
        wait(futures)  # the others finish their current trajectory
    for fut in futures:
        fut.result()  # raises a worker's exception
