"""Loading the kernels from numba's on-disk cache without numba's registry refresh.

Why: before numba loads a function from its cache (``numba.core.caching.Cache.load_overload``)
it refreshes its CPU target context: it imports every lowering module it has (numba's
``numba.np.arraymath``, ``npdatetime``, the typed containers, the random generators, ...,
and scipy.linalg, through ``numba.np.linalg``'s check for a BLAS), so that a compilation
could find any implementation. A function loaded from the cache is machine code already: it
needs numba's runtime (NRT) initialized, which the refresh also does, but none of the
registries. On this project's 2-core machine the refresh was 0.43 s of every refsync
command's start (``python benchmarks/numba_refresh.py``), more than the loads of all the
kernels a command uses; a sweep of 3000 trajectories waits for it with one core idle.

What :func:`install` changes: ``Cache.load_overload`` initializes NRT and loads, and leaves
the refresh to the first compilation, which does it anyway (numba's ``compile_extra``
refreshes the typing and target contexts before it types anything, and
``BaseContext.get_function`` refreshes on a miss). A cache miss goes on to numba's compiler
as before; the loaded machine code is the same.

Guarded: installed only for the numba versions it was checked against
(:data:`CHECKED_NUMBA`) and where the names it relies on exist; ``REFSYNC_NUMBA_REFRESH=1``
in the environment leaves numba as it is. ``tests/test_cache_load.py`` checks a load that
allocates (NRT), a compilation after such a load (the refresh then happens), and that a
refsync run gives the same events either way.
"""
from __future__ import annotations

import os

# (lowest, first excluded) numba versions whose Cache.load_overload is
# "target_context.refresh(); guarded self._load_overload(...)" (checked: 0.59 to 0.68)
CHECKED_NUMBA = ((0, 59), (0, 69))
OPT_OUT = "REFSYNC_NUMBA_REFRESH"

_installed = False


def _version(text: str) -> tuple[int, int]:
    major, minor = text.split(".")[:2]
    return int(major), int("".join(ch for ch in minor if ch.isdigit()) or 0)


def install() -> bool:
    """Make numba's cache loads skip the registry refresh (see the module docstring); True
    if installed (now or before), False where the version, the names or the environment
    say no."""
    global _installed
    if _installed:
        return True
    if os.environ.get(OPT_OUT, "") not in ("", "0"):
        return False
    import numba
    from numba.core import caching
    try:
        from numba.core.runtime import rtsys
    except ImportError:  # pragma: no cover - another numba layout
        return False
    lo, hi = CHECKED_NUMBA
    if not lo <= _version(numba.__version__) < hi:
        return False
    cache = caching.Cache
    if not all(hasattr(cache, name) for name in
               ("load_overload", "_load_overload", "_guard_against_spurious_io_errors")) \
            or not hasattr(rtsys, "initialize"):
        return False  # pragma: no cover - another numba layout

    def load_overload(self, sig, target_context):
        # numba's own, less the refresh: NRT is what loaded code needs (it is idempotent)
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)
        # None where the guard swallowed a spurious I/O error (numba's behaviour)

    load_overload.__doc__ = cache.load_overload.__doc__
    load_overload.__wrapped__ = cache.load_overload
    cache.load_overload = load_overload
    _installed = True
    return True


def installed() -> bool:
    """Whether :func:`install` has changed numba's cache loads in this process."""
    return _installed
