"""Student-t quantiles: scipy's, kept on disk between processes.

Why: the t interval of every prevalence estimate needs t_{p, df} (``scipy.special.stdtrit``),
and importing scipy.special costs 0.2 to 0.29 s of CPU (scipy 1.17: its array-API layer
clones numpy and so imports numpy.f2py, numpy.testing and numpy.ma). In a sweep that import
ran on the thread that writes the results, beside the kernel threads, on the cores they need
(``benchmarks/sweep_overheads.py --t-quantile``). A quantile depends only on (df, p), and a
sweep asks for the same few again and again (its chunk size and n, at 0.975), so the values
scipy gave are kept in a small JSON file in refsync's cache folder
(:func:`refsync.cache.cache_root`), under scipy's version; a process that finds its value
there does not import scipy.special. The values are scipy's own, bit for bit (JSON keeps a
float's shortest repr, which reads back to the same double).

A file that cannot be read or written (a read-only home, a corrupt file) costs only the
import: the value comes from scipy as before. ``REFSYNC_T_CACHE=0`` turns the file off.
"""
from __future__ import annotations

import json
import os
import re
import sys
import threading

from ..cache import cache_root

FILE_NAME = "t_quantiles.json"
MAX_ENTRIES = 4096  # a file that grows past this starts again
_lock = threading.Lock()
_memory: dict = {}      # (df, p) -> value, this process
_file: dict | None = None  # the file's entries for this scipy, as read once


def _scipy_version() -> str:
    """scipy's version, without importing scipy where it is not (75 ms) and without
    importlib.metadata (10 ms, on the thread that writes a sweep's chunks): from the
    ``version.py`` that scipy's build writes into the package (``version = "1.17.1"``),
    found without importing the package; importlib.metadata where that file says nothing."""
    scipy = sys.modules.get("scipy")
    if scipy is not None:
        return scipy.__version__
    try:
        import importlib.util
        spec = importlib.util.find_spec("scipy")
        folder = list(spec.submodule_search_locations or [])[0]
        with open(os.path.join(folder, "version.py"), encoding="utf-8") as fh:
            found = _VERSION_LINE.search(fh.read())
        if found:
            return found.group(1)
    except (ImportError, AttributeError, IndexError, OSError, ValueError):
        pass
    from importlib.metadata import version
    return version("scipy")


_VERSION_LINE = re.compile(r"""^version\s*(?::\s*str\s*)?=\s*["']([^"']+)["']""", re.MULTILINE)


def cache_path() -> str:
    return os.path.join(cache_root(), FILE_NAME)


def _enabled() -> bool:
    return os.environ.get("REFSYNC_T_CACHE", "1") != "0"


def _key(df: float, p: float) -> str:
    return f"{float(df)!r},{float(p)!r}"


def _read(version: str) -> dict:
    try:
        with open(cache_path(), encoding="utf-8") as f:
            data = json.load(f)
        entries = data.get(version, {}) if isinstance(data, dict) else {}
        return {k: float(x) for k, x in entries.items()} if isinstance(entries, dict) else {}
    except (OSError, ValueError, TypeError):
        return {}


def _write(version: str, entries: dict) -> None:
    """Write the file with this scipy's entries (other versions' are dropped), atomically."""
    path = cache_path()
    tmp = f"{path}.{os.getpid()}.{threading.get_ident()}.part"
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump({version: entries}, f)
        os.replace(tmp, path)
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _from_scipy(df: float, p: float) -> float:
    from scipy.special import stdtrit
    return float(stdtrit(df, p))


def t_quantile(df: float, p: float) -> float:
    """The p quantile of Student's t with ``df`` degrees of freedom
    (``scipy.special.stdtrit(df, p)``), from this process's memory, the cache file, or scipy."""
    global _file
    key = (float(df), float(p))
    value = _memory.get(key)
    if value is not None:
        return value
    with _lock:
        if not _enabled():
            value = _memory[key] = _from_scipy(df, p)
            return value
        version = _scipy_version()
        if _file is None:
            _file = _read(version)
        text = _key(df, p)
        value = _file.get(text)
        if value is None:
            value = _from_scipy(df, p)
            # the file may have gained entries from other processes since it was read
            entries = _read(version)
            entries = {} if len(entries) >= MAX_ENTRIES else entries
            entries.update(_file if len(_file) < MAX_ENTRIES else {})
            entries[text] = value
            _write(version, entries)
            _file = entries
        _memory[key] = value
        return value
