"""refsync's cache folder: ``$XDG_CACHE_HOME/refsync`` (``~/.cache/refsync`` without it).

What lives there: numba's compiled kernels (``numba-<hash of the kernel sources>``, see
:mod:`refsync.kernels`) and the Student-t quantiles scipy gave
(:mod:`refsync.analysis.t_quantile`). Everything in it can be deleted; it is rebuilt on use.
"""
from __future__ import annotations

import os


def cache_root() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "refsync")
