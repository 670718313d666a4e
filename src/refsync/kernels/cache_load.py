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

And numba's own import (:func:`import_numba`): ``import numba`` imports scipy only to check
its version, yaml only to read a ``.numba_config.yaml`` where the working folder has one, and
importlib.metadata only for that extension scan. Without them ``import refsync.kernels``
took 15 to 146 ms less (median 37 ms, 8 alternated pairs of fresh processes, of 0.26 to 0.44
s; ``benchmarks/sweep_overheads.py --numba-import``), in every refsync command before its
first kernel. :func:`import_numba` imports numba with
scipy absent (numba's check is for scipy >= 1.0; refsync's own requirement is higher) and
with yaml and importlib.metadata loaded lazily (:class:`importlib.util.LazyLoader`: the module
loads on its first attribute access, so a config file or a declared extension is still read,
where there is one); only for the importing thread, and only during that import: afterwards
``import yaml`` or ``import importlib.metadata`` anywhere loads the real modules as before.
``REFSYNC_NUMBA_LEAN_IMPORT=0`` imports numba plainly.

Guarded: installed only for the numba versions it was checked against
(:data:`CHECKED_NUMBA`) and where the names it relies on exist; ``REFSYNC_NUMBA_REFRESH=1``
in the environment leaves numba as it is (both changes). ``tests/test_cache_load.py`` checks a
load that allocates (NRT), a compilation after such a load (the refresh then happens), that a
refsync run gives the same events either way, and that a declared extension is initialized.
"""
from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import sys
import threading
import types

# (lowest, first excluded) numba versions whose Cache.load_overload is
# "target_context.refresh(); guarded self._load_overload(...)" (checked: 0.59 to 0.68)
CHECKED_NUMBA = ((0, 59), (0, 69))
OPT_OUT = "REFSYNC_NUMBA_REFRESH"

_installed = False

from ..process import NUMBA_LEAN_IMPORT as LEAN_OPT_OUT  # noqa: E402 (a light module)
# what numba's import imports for nothing here (see the module docstring)
_ABSENT_DURING_IMPORT = ("scipy",)
_LAZY_DURING_IMPORT = ("yaml", "importlib.metadata")


class _LeanNumbaFinder:
    """A meta path finder for the thread importing numba, during that import: scipy is not
    found, yaml and importlib.metadata load lazily; any other thread or name passes through
    (``find_spec`` returns None, and the import system asks the next finder)."""

    def __init__(self, thread: int):
        self.thread = thread

    def find_spec(self, fullname, path=None, target=None):
        if threading.get_ident() != self.thread:
            return None
        if fullname in _ABSENT_DURING_IMPORT:
            raise ModuleNotFoundError(f"No module named {fullname!r} (while numba imports)",
                                      name=fullname)
        if fullname not in _LAZY_DURING_IMPORT:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or not hasattr(spec.loader, "exec_module"):
            return None
        spec.loader = importlib.util.LazyLoader(spec.loader)
        return spec


def import_numba() -> None:
    """Import numba without the scipy, yaml and importlib.metadata imports it does not need
    here (see the module docstring); nothing where numba is imported already."""
    if "numba" in sys.modules:
        return
    if os.environ.get(LEAN_OPT_OUT, "").strip() == "0":  # (the command checks the value)
        importlib.import_module("numba")
        return
    finder = _LeanNumbaFinder(threading.get_ident())
    before = {name: sys.modules.get(name) for name in _LAZY_DURING_IMPORT}
    sys.meta_path.insert(0, finder)
    try:
        importlib.import_module("numba")
    finally:
        sys.meta_path.remove(finder)
        for name in _LAZY_DURING_IMPORT:
            module = sys.modules.get(name)
            if module is None or module is before[name] or type(module) is types.ModuleType:
                continue  # not ours, or loaded already: the real module
            # Loaded lazily and not used yet: numba's references to it become an import on
            # first use, and the module object leaves sys.modules, so that everyone (numba
            # included) gets the real module, through the import system's locks. (A lazy
            # module left in sys.modules would be shared by all threads: in Python 3.11 two
            # threads that first touch it together can see it half executed.)
            _import_on_use(module, name)
            del sys.modules[name]
            parent, _, child = name.rpartition(".")
            if parent and getattr(sys.modules.get(parent), child, None) is module:
                delattr(sys.modules[parent], child)


class _ImportOnUse:
    """Stands for a module in numba's globals: the module is imported on first use."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr):
        return getattr(importlib.import_module(self._name), attr)


def _import_on_use(module, name: str) -> None:
    """Replace every numba module's global that is ``module`` by an :class:`_ImportOnUse`."""
    for mod_name, mod in list(sys.modules.items()):
        if mod_name == "numba" or mod_name.startswith(("numba.", "llvmlite")):
            namespace = getattr(mod, "__dict__", None) or {}
            for key, value in list(namespace.items()):
                if value is module:
                    namespace[key] = _ImportOnUse(name)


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
