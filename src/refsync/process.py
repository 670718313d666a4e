"""Settings of a refsync process: the C allocator keeps freed memory for reuse, and Python's
cycle collector runs less often. :func:`tune` makes both; the ``refsync`` command calls it at
its start, and so do a sweep's Dask workers (:mod:`refsync.sweeps._worker_setup`); the library
leaves a caller's process as it is.

The allocator
-------------
Why: glibc's malloc returns large blocks to the system when they are freed (blocks over its
mmap threshold, 128 KiB at first and rising with the blocks freed, and a heap top over its
trim threshold), so the next array of that size is new memory and every one of its 4 KiB
pages costs a page fault on first touch, about 2 us each on this project's machines. A
sweep chunk allocates and frees a few MB of arrays (the kernel's dwell-run buffers, the
runs gathered from them, their split into sync and desync): 1,400 to 1,800 page faults a
chunk, 3 ms of its 11 ms of Python (``benchmarks/sweep_overheads.py --faults``), on the
cores the kernels need. With the thresholds raised the same memory is reused: 5 faults a
chunk.

:func:`keep_freed_memory` raises them for the process (glibc's ``mallopt``): blocks up to
:data:`MMAP_THRESHOLD` come from the heap, and up to :data:`TRIM_THRESHOLD` of freed heap
stays mapped. Larger blocks (a 1000-case event table) are mapped and unmapped as before, so
a process keeps at most about TRIM_THRESHOLD per allocator arena beyond what it uses.
Elsewhere than glibc (macOS, musl) it does nothing.

The cycle collector
-------------------
Why: a command's start creates some 10^5 Python objects (numba's types and dispatchers, the
kernels' modules), and Python's collector, run every 700 new container objects, went through
them 142 times on a sweep's start, 45 to 51 ms with one full collection, on the path before
the kernels start (``benchmarks/sweep_overheads.py --gc``). :func:`collect_less` raises the
first generation's threshold to :data:`GC_THRESHOLD`: one or two collections instead.
Cycles are still collected; a process holds at most that many more young objects (a few MB).

The numba import switch
-----------------------
``REFSYNC_NUMBA_LEAN_IMPORT`` (:data:`NUMBA_LEAN_IMPORT`): ``0`` imports numba as it is, ``1``
or unset without the modules its import does not need here
(:func:`refsync.kernels.cache_load.import_numba`). Named here, in a module that imports
nothing heavy, so that the ``refsync`` command checks its value (:func:`check_switches`)
before numba is imported.
"""
from __future__ import annotations

import sys

MMAP_THRESHOLD = 32 << 20   # bytes: glibc's largest (4 MiB * sizeof(long))
TRIM_THRESHOLD = 32 << 20   # bytes: a chunk frees a few MB at a time
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
GC_THRESHOLD = (50_000, 20, 20)  # gc.set_threshold's (Python's default: 700, 10, 10)
NUMBA_LEAN_IMPORT = "REFSYNC_NUMBA_LEAN_IMPORT"


def check_switches() -> None:
    """The process's switches in the environment: :data:`NUMBA_LEAN_IMPORT` ``0``, ``1`` or
    unset (anything else: InputError naming the variable)."""
    import os
    value = os.environ.get(NUMBA_LEAN_IMPORT, "").strip()
    if value not in ("", "0", "1"):
        from . import validation
        validation.fail(f"environment variable {NUMBA_LEAN_IMPORT}", value,
                        "0 (numba's plain import), 1 or unset (without the modules numba "
                        "does not need here)")
_done = False


def tune() -> None:
    """The process settings of the module docstring (for a process refsync owns)."""
    keep_freed_memory()
    collect_less()


def collect_less() -> None:
    """Run Python's cycle collector less often (see the module docstring)."""
    import gc
    gc.set_threshold(*GC_THRESHOLD)


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process (see the module docstring);
    True where they were set (once per process; later calls return the first answer)."""
    global _done
    if _done is not False:
        return bool(_done)
    _done = None
    if sys.platform.startswith("linux"):
        import ctypes  # here: ctypes is 3 ms of import, and only Linux uses it
        try:
            libc = ctypes.CDLL(None)  # the process's own symbols, libc's among them
            mallopt = libc.mallopt
        except (OSError, AttributeError):
            mallopt = None
        if mallopt is not None and hasattr(libc, "gnu_get_libc_version"):  # glibc only
            mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
            _done = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and \
                bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return bool(_done)
