"""numba's ``njit`` for functions that only compiled code calls: compiled without the CPython
wrapper, which is most of the cold compile of a small helper (issue 12, item 3).

Why: numba compiles, for every function, a wrapper that lets Python call it (unboxing each
argument, boxing the result, error handling), machine code and cache entry included. A helper
that only kernels call never runs it. Measured in one process with an empty cache (numba
0.68, CPU time per function, ``no_cfunc_wrapper=True`` both): a two-float helper 36.5 ms
with the wrapper against 18.6 ms without; one taking twelve 2-d arrays 369 against 217 ms.
The kernels' own entry points (called from Python threads) keep it.

numba crashes (a segmentation fault) where Python calls a function compiled without it, so
:class:`Callee` sends a call from Python to a twin compiled with it (same source and options,
compiled on first such call, never cached: numba's cache does not tell the two apart). Tests
call the helpers that way; compiled callers get the version without the wrapper.
"""
from __future__ import annotations

from numba import njit
from numba.core.registry import CPUDispatcher

_COMPILER_SET = ("no_cpython_wrapper", "nopython", "boundscheck")  # set by njit itself


class Callee(CPUDispatcher):
    """A numba dispatcher compiled without the CPython wrapper; called from Python, it runs a
    twin that has one (see the module docstring)."""

    def __call__(self, *args, **kwargs):
        twin = self.__dict__.get("_python_twin")
        if twin is None:
            options = {k: v for k, v in self.targetoptions.items() if k not in _COMPILER_SET}
            twin = self._python_twin = njit(**options)(self.py_func)
        return twin(*args, **kwargs)


def callee(function=None, *, cache: bool = False, **options):
    """``njit(no_cpython_wrapper=True, no_cfunc_wrapper=True, **options)`` for a function that
    only compiled code calls (``forceinline=True`` and the like pass through); usable as
    ``@callee`` or ``@callee(cache=True, ...)``. Under ``NUMBA_DISABLE_JIT`` the plain
    function, as njit gives."""
    def decorate(fn):
        dispatcher = njit(cache=cache, no_cpython_wrapper=True, no_cfunc_wrapper=True,
                          **options)(fn)
        if isinstance(dispatcher, CPUDispatcher):  # not the plain function (JIT disabled)
            dispatcher.__class__ = Callee
        return dispatcher
    return decorate if function is None else decorate(function)


@callee(cache=True, forceinline=True)
def hold(*arrays):
    """Does nothing: a last use of the arrays, at the exit of a branching callee that takes
    arrays (``hold(a, b)`` as its last statement, and before any early ``return``).

    Why: numba increfs each array argument on entry and decrefs it after its last use on each
    path. Where that last use differs between branches, LLVM's function passes merge the
    branches' decrefs through a phi node before numba's reference-count pruner runs, and the
    pruner no longer pairs them with the entry's increfs: two atomic operations per array per
    call stay in the caller's loop, inlined or not. A use of every array at every exit keeps
    the decrefs in one place, where they are pruned. Measured (``benchmarks/refcounts.py``):
    the streaming fold of a valve event, five arrays, 38 ns per event with them, 5 to 8 ns
    without.

    It does not help where the callee calls a function that is not inlined (numba's calls
    return an error status, and on that path the decrefs are missing, so the pruner keeps
    the increfs): the hazard functions of the time and arclength clocks keep theirs
    (``python benchmarks/refcounts.py --scan`` lists what is left)."""
    return
