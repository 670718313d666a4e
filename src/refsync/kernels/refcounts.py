"""Where numba's reference counting is left in compiled code (a developer's check, no
compiled functions here).

numba increfs an array when a function takes it and decrefs it after its last use; its LLVM
pass pairs and removes most of these, but not where the decrefs differ between branches (see
:func:`refsync.kernels.callee.hold`) or where an error from a called function may propagate.
What is left costs two atomic operations per array, per call or per loop iteration
(measured: 41 against 6 ns per folded event, ``benchmarks/refcounts.py``). These functions
read numba's optimized LLVM IR of a function compiled in this process (not loaded from
numba's cache, whose entries hold no IR).
"""
from __future__ import annotations

import re

_LABEL = re.compile(r"^([-\w.$]+):")
_TARGET = re.compile(r"label %([-\w.$]+)")
_REFOP = re.compile(r"call void @NRT_(incref|decref)\(")
_DEFINE = re.compile(r"^define [^@]*@(\S+?)\(", re.M)


def functions(module_ir: str) -> dict:
    """The functions defined in an LLVM module's text: {symbol: its text}."""
    starts = [(m.start(), m.group(1)) for m in _DEFINE.finditer(module_ir)]
    out = {}
    for k, (pos, name) in enumerate(starts):
        end = starts[k + 1][0] if k + 1 < len(starts) else len(module_ir)
        out[name] = module_ir[pos:end]
    return out


def symbol_of(module_ir: str, name: str) -> str:
    """The symbol of the (compiled, not wrapper) function named ``name`` in a module (numba
    mangles ``name`` as its length followed by the name)."""
    tag = f"{len(name)}{name}B"
    found = [s for s in functions(module_ir) if tag in s and not s.startswith("_ZN7cpython")
             and not s.startswith("cfunc.")]
    if not found:
        raise LookupError(f"no compiled function {name!r} in the module")
    return found[0]


def refops(function_ir: str, in_loops: bool = False) -> dict:
    """Counts {"incref": n, "decref": m} of the NRT reference-count calls in one function's
    IR; with ``in_loops`` only those in basic blocks on a cycle of its control-flow graph
    (executed once per loop iteration or more)."""
    blocks: dict = {}
    current = None
    for line in function_ir.split("\n")[1:]:
        m = _LABEL.match(line)
        if m:
            current = m.group(1)
            blocks[current] = []
        elif current is None:
            current = "<entry>"
            blocks[current] = [line]
        else:
            blocks[current].append(line)
    chosen = _blocks_on_cycles(blocks) if in_loops else set(blocks)
    counts = {"incref": 0, "decref": 0}
    for b in chosen:
        for line in blocks[b]:
            m = _REFOP.search(line)
            if m:
                counts[m.group(1)] += 1
    return counts


def _blocks_on_cycles(blocks: dict) -> set:
    """Blocks in a strongly connected component with a cycle (Tarjan's algorithm, iterative:
    kernels have thousands of blocks)."""
    succ = {b: {t for line in lines for t in _TARGET.findall(line) if t in blocks}
            for b, lines in blocks.items()}
    index: dict = {}
    low: dict = {}
    stack: list = []
    on_stack: set = set()
    cyclic: set = set()
    counter = 0
    for root in blocks:
        if root in index:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(succ[root]))]
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is None:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[v])
                if low[v] == index[v]:
                    component = set()
                    while True:
                        x = stack.pop()
                        on_stack.discard(x)
                        component.add(x)
                        if x == v:
                            break
                    if len(component) > 1 or v in succ[v]:
                        cyclic |= component
            elif w not in index:
                index[w] = low[w] = counter
                counter += 1
                stack.append(w)
                on_stack.add(w)
                work.append((w, iter(succ[w])))
            elif w in on_stack:
                low[v] = min(low[v], index[w])
    return cyclic
