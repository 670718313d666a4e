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

Also numba's scan for extensions (:func:`skip_empty_extension_scan`): before its first
compilation or cache load numba runs the ``init`` entry point of every installed
``numba_extensions``, found through ``importlib.metadata.entry_points()``, which reads the
metadata of every installed distribution: 47 ms with this project's 180. Where a scan of the
``entry_points.txt`` files on ``sys.path`` (5 ms) finds no distribution that declares one,
numba's scan is marked done; where it finds one, or cannot tell, numba scans as before.

Guarded: installed only for the numba versions it was checked against
(:data:`CHECKED_NUMBA`) and where the names it relies on exist; ``REFSYNC_NUMBA_REFRESH=1``
in the environment leaves numba as it is (both changes). ``tests/test_cache_load.py`` checks a
load that allocates (NRT), a compilation after such a load (the refresh then happens), that a
refsync run gives the same events either way, and that a declared extension is initialized.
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
    skip_empty_extension_scan()
    _installed = True
    return True


def numba_extension_declared() -> bool | None:
    """Whether an installed distribution declares a ``numba_extensions`` entry point, from
    the ``entry_points.txt`` of each ``*.dist-info`` and ``*.egg-info`` folder on
    ``sys.path`` (where ``importlib.metadata`` finds them): True, False, or None where this
    scan cannot tell (an import hook of its own that finds distributions, a zip file or an
    unreadable folder on ``sys.path``)."""
    import sys
    from importlib.machinery import PathFinder

    def same_as_path_finder(finder) -> bool:
        # the importlib_metadata backport (which Dask's imports bring) adds its own finder,
        # which reads the same folders on sys.path
        return finder is PathFinder or (type(finder).__name__ == "MetadataPathFinder" and
                                        type(finder).__module__.startswith("importlib_metadata"))
    if any(hasattr(f, "find_distributions") and not same_as_path_finder(f)
           for f in sys.meta_path):
        return None
    for entry in sys.path:
        path = entry or os.getcwd()
        if not os.path.isdir(path):
            if os.path.exists(path):
                return None  # a zip file or an egg
            continue
        try:
            names = os.listdir(path)
        except OSError:
            return None
        for name in names:
            if not name.endswith((".dist-info", ".egg-info")):
                continue
            try:
                with open(os.path.join(path, name, "entry_points.txt"), encoding="utf-8",
                          errors="replace") as f:
                    if "numba_extensions" in f.read():
                        return True
            except OSError:
                pass  # no entry points (or an egg-info file)
    return False


def skip_empty_extension_scan() -> bool:
    """Mark numba's extension scan done where no installed distribution declares a numba
    extension (see the module docstring); True if marked now or before."""
    try:
        from numba.core import entrypoints
    except ImportError:  # pragma: no cover - another numba layout
        return False
    if not hasattr(entrypoints, "_already_initialized") or not hasattr(entrypoints, "init_all"):
        return False  # pragma: no cover - another numba layout
    if entrypoints._already_initialized:
        return True
    if numba_extension_declared() is False:
        entrypoints._already_initialized = True
        return True
    return False


def installed() -> bool:
    """Whether :func:`install` has changed numba's cache loads in this process."""
    return _installed
