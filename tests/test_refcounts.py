"""The hot helpers leave no reference counting in their callers' loops (issue 12, item 1).

numba's reference-count pruner misses increfs whose decrefs differ between branches
(:func:`refsync.kernels.callee.hold`); each one left is two atomic operations per array per
call: the streaming fold of a valve event cost 41 ns with them and 6 ns without
(``benchmarks/refcounts.py``). These tests compile, in this process, a loop around each helper
(the helpers themselves may come from numba's cache) and read numba's optimized IR:
no incref may sit in a block of the loop, or in the helper's own body where the helper is
called rather than inlined. A helper written without ``hold`` shows that the check finds them.
"""
from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from refsync.kernels import ensemble as KE
from refsync.kernels import heap as KH
from refsync.kernels import layout as LY
from refsync.kernels import refcounts as RC
from refsync.kernels import summaries as KS
from refsync.kernels.callee import callee, hold

N = 3


def _loop_ir(helper, args, vary=None):
    """Compile ``for _ in range(reps): helper(*args)`` (run with reps = 0: compiled only;
    argument ``vary``, if given, takes a new value from an array at each iteration, as in a
    kernel) and return (the loop function's IR, the helper's own IR or None where it was
    inlined)."""
    names = [f"a{i}" for i in range(len(args))]
    call = ", ".join("values[k]" if i == vary else n for i, n in enumerate(names))
    namespace = {"helper": helper}
    exec(f"def loop(reps, values, {', '.join(names)}):\n    for k in range(reps):\n"
         f"        helper({call})\n", namespace)
    loop = njit(namespace["loop"])
    values = np.linspace(0.0, 1.0, 5)
    loop(0, values, *args)
    module = loop.inspect_llvm(loop.signatures[0])
    own = RC.functions(module)[RC.symbol_of(module, "loop")]
    try:
        name = helper.py_func.__name__
        inner = RC.functions(module)[RC.symbol_of(module, name)]
    except LookupError:
        inner = None
    return own, inner


def _fold():
    fold_par = np.zeros(KS.FP_COLS)
    fold_par[KS.FP_T_END] = 1e6
    fold_par[KS.FP_CLASSIFY] = 1.0
    return (fold_par, np.zeros((2, KS.AF_COLS + 3 * N + 1)),
            np.zeros((2, KS.AI_COLS + N), dtype=np.int64), np.zeros((2, 8)),
            np.zeros((2, 8, KS.RI_COLS), dtype=np.int64))


def _cases():
    cap = 8
    fold = _fold()
    keys, items = np.zeros(N), np.zeros(N, dtype=np.int64)
    clock_row = np.zeros(LY.CLK_COLS)
    count_row = np.zeros(LY.CNT_COLS, dtype=np.int64)
    ev_real = np.zeros((2, cap, 2 + N))
    ev_int = np.zeros((2, cap, LY.EVI_COLS), dtype=np.int64)
    ev_count = np.zeros(2, dtype=np.int64)
    X = np.zeros(N)
    return {
        "fold_event": (KS.fold_event, (0, 1.0, 1, np.int8(1), 2.0, fold), 4),
        "fold_stage_change": (KS.fold_stage_change, (0, 1.0, 2.0, fold), 2),
        "fold_room": (KS.fold_room, (0, fold), None),
        "heap_pop": (KH.heap_pop, (keys, items, 2), None),
        "heap_push": (KH.heap_push, (keys, items, 0, 1.0, 2), 3),
        "record_event": (KE.record_event, (0, 1.0, 3, 1, np.int8(1), 0, X, 2.0, True, ev_real,
                                           ev_int, ev_count), 7),
        "lock_record_opening": (KE.lock_record_opening, (1, 2.0, clock_row, count_row), 1),
    }


@pytest.mark.parametrize("name", sorted(_cases()))
def test_no_reference_counts_in_the_callers_loop(name):
    helper, args, vary = _cases()[name]
    own, inner = _loop_ir(helper, args, vary)
    assert RC.refops(own, in_loops=True)["incref"] == 0, f"{name} inlined with increfs"
    if inner is not None:
        assert RC.refops(inner)["incref"] == 0, f"{name} increfs its arguments"


# The pattern numba's pruner misses: a's and b's last uses differ between branches; the
# second copy ends with hold(a, b).
_BRANCHY = """
def branchy(r, a, b, x):
    if x > 0.5:
        a[r, 0] += 1.0
        if x > 0.7:
            b[r, 1] += 1
    else:
        a[r, 1] += 1.0
    {last}
"""


def _branchy_helper(last: str):
    namespace = {"hold": hold}
    exec(_BRANCHY.format(last=last), namespace)
    return callee(namespace["branchy"])


_branchy = _branchy_helper("return")
_branchy_held = _branchy_helper("hold(a, b)")


def test_the_check_finds_reference_counts_and_hold_removes_them():
    args = (0, np.zeros((1, 2)), np.zeros((1, 2), dtype=np.int64), 0.6)
    own, inner = _loop_ir(_branchy, args, vary=3)
    left = RC.refops(own, in_loops=True)["incref"] + (RC.refops(inner)["incref"] if inner else 0)
    assert left > 0
    own, inner = _loop_ir(_branchy_held, args, vary=3)
    assert RC.refops(own, in_loops=True)["incref"] == 0
    assert inner is None or RC.refops(inner)["incref"] == 0


def test_cycle_blocks_of_a_small_cfg():
    ir = ("define i32 @f() {\nentry:\n  call void @NRT_incref(ptr %a)\n  br label %loop\n"
          "loop:\n  call void @NRT_incref(ptr %b)\n  br i1 %c, label %loop, label %exit\n"
          "exit:\n  call void @NRT_decref(ptr %a)\n  ret i32 0\n}\n")
    assert RC.refops(ir) == {"incref": 2, "decref": 1}
    assert RC.refops(ir, in_loops=True) == {"incref": 1, "decref": 0}
