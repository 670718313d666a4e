"""Callees of the small-N kernels compiled ahead, in a forked child, while the first call of a
kernel compiles it (issue 12, item 3: a quick first run).

Why: numba compiles a kernel and its callees in the calling process, one after the other, and
holds the GIL meanwhile; on a machine with two cores one of them idles. A callee that the
kernel calls (not inlines) and that numba caches (``cache=True``) can be compiled by another
process: numba loads a callee another process has cached while it types the caller. Only
such callees qualify: a callee loaded from the cache is machine code, which the caller calls
but cannot inline, so the ``forceinline`` helpers stay with the kernel. Each kernel's list is
ordered by when the kernel's own compile reaches them, so the child has them in the cache in
time (measured with numba's compile events, one process: the time-clock kernel reaches its
Chebyshev fallback about 12 s into its own compile, the distance kernel the open-valve
crossing's fallback about 5 s in, which takes 3 to 4 s to compile). Where the child is late, the kernel's compile compiles the callee itself, as before:
the same cache entries, only the time is lost.

:func:`start` forks the child (:mod:`refsync.forked`: Linux, no other thread, a core free at
that instant; ``REFSYNC_COMPILE_AHEAD=0`` never, ``1`` whatever the load) unless the kernel
is cached already; ``tests/test_compile_ahead.py`` checks that the kernel's compile then loads
each callee instead of compiling it.
"""
from __future__ import annotations

from .. import forked

FORK_SWITCH = "REFSYNC_COMPILE_AHEAD"


def _callees(kernel: str):
    """(dispatcher, signature) pairs to compile ahead for ``kernel`` ("small" or
    "small_clock"), in order."""
    from numba import float64, int8, int64, types

    from . import flows
    if kernel == "small":
        from . import ensemble, small
        vec = types.Array(float64, 1, "C")
        ints = types.Array(int64, 1, "C")
        table = types.Array(float64, 2, "C")
        # In the order the kernel's compile reaches them (init_levels first, then
        # run_one_small; measured with numba's compile events, one process: the crossing's
        # fallbacks about 2 s in, the samples and the event record about 3 s in):
        return [
            # halley_lazy's fallbacks: the general open-valve crossing, where the
            # frozen-pressure bracket has no finite end, and the bracketed Halley iteration.
            (flows.open_cross, (float64,) * 10),
            (small.halley_bracketed, (float64,) * 14 + (types.boolean,)),
            (ensemble.step_within_sample_room,  # r, t_now, step, t0, sample_dt, counts, sm_x,
             (int64,) + (float64,) * 4 + (types.Array(int64, 2, "C"),  # sm_count
                                          types.Array(float64, 3, "C"), ints)),
            (small.record_samples,  # r, t_now, step, inclusive, tc, Pinf, dP, alpha, times,
             (int64, float64, float64, types.boolean) + (float64,) * 4 + (vec,)  # cs, work,
             + (table, table, types.Array(int8, 2, "C"), types.Array(int8, 1, "C"),  # flags,
                types.Array(int64, 2, "C"), types.Array(float64, 3, "C"),  # Vr, counts, sm_x,
                types.Array(int8, 3, "C"), ints)),  # sm_v, sm_count
            (ensemble._new_level,  # the distance clock's exact draw (literal clock and method)
             (types.literal(ensemble.CLOCK_DISTANCE), types.literal(ensemble.METHOD_EXACT),
              float64, types.Array(types.uint64, 1, "C"))),
            (ensemble.record_event,  # r, t_ev, j_ev, q, valve_q, stages (literal 0), X, P_ev,
             (int64, float64, int64, int64, int64, types.literal(0), vec, float64,
              types.boolean, types.Array(float64, 3, "C"), types.Array(int64, 3, "C"), ints)),
        ]
    if kernel == "small_clock":
        from . import hazard
        vec = types.Array(float64, 1, "C")
        valves = types.Array(int8, 1, "C")
        table = types.Array(float64, 2, "C")
        # The Chebyshev fallback's two costliest parts (kernels/small_clock.py's
        # _fallback_candidate calls window_entry, window_end and hazard_represent), in the
        # reverse of the order the kernel's compile reaches them: it reaches the fallback
        # about 12 s in, and hazard_represent takes the child about 8 s, window_end 2 s
        # (window_entry, 3 s with the crossing under it, would come too late).
        return [(hazard.hazard_represent,  # row, i, clock, Tr, Vr, cs, r0, thr, direction,
                 (vec, int64, int64, vec, valves, table, vec)  # eps, A, B, alpha, s_in, s_out,
                 + (float64,) * 8 + (types.boolean, float64, float64)),  # forced, need, cap
                (hazard.window_end,  # i, s_in, Tr, Vr, cs, thr, direction, eps, A, B, alpha
                 (int64, float64, vec, valves, table) + (float64,) * 6)]
    raise ValueError(f"no callees to compile ahead for kernel {kernel!r}")


def cached(dispatcher) -> bool:
    """Whether numba's cache holds a compiled version of ``dispatcher`` for its current
    source (False where it cannot tell)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # numba internals: any surprise means "not cached"
        return False


def compile_callees(kernel: str, first: int | None = None) -> None:
    """Compile ``kernel``'s callees (:func:`_callees`; only the ``first`` of them where given)
    with their signatures, each unless it is cached."""
    for dispatcher, signature in _callees(kernel)[:first]:
        if not cached(dispatcher):
            dispatcher.compile(signature)


def start(kernel: str, dispatcher) -> forked.Child:
    """Fork a child compiling ``kernel``'s callees ahead, unless ``dispatcher`` (the kernel
    itself) is compiled in this process or cached, or forking is not possible; returns at
    once (``Child(None)`` where no child was started). Wait for it
    (:meth:`refsync.forked.Child.wait`) once the kernel has been called."""
    if dispatcher.overloads or cached(dispatcher):
        # (compiled or loaded in this process already: no index to read, 0.5 ms a call)
        return forked.Child(None)
    from .threads import release_pool
    release_pool()  # idle kernel threads of an earlier call would forbid the fork
    return forked.fork_call(compile_callees, kernel, switch_env=FORK_SWITCH)
