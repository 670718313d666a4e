"""Binary min-heaps on plain arrays, for the event queue of :mod:`refsync.kernels.queue`.

A heap of size ``n`` is a pair of arrays: ``keys[:n]`` (float64, the priorities) and
``items[:n]`` (int64, the payload, here case indices), with ``keys[p] <= keys[2p + 1]`` and
``keys[p] <= keys[2p + 2]``. Functions return the new size; the caller keeps it. Equal keys
come out in no particular order (the kernel sorts simultaneous switchings by case itself).
"""
import numpy as np

from .callee import callee, hold


@callee(cache=True)
def heap_push(keys, items, n, key, item):
    """Insert (key, item) into the heap of size n; returns n + 1."""
    p = n
    while p > 0:
        parent = (p - 1) >> 1
        if keys[parent] <= key:
            break
        keys[p] = keys[parent]
        items[p] = items[parent]
        p = parent
    keys[p] = key
    items[p] = item
    return n + 1


@callee(cache=True)
def _sift_down(keys, items, n, p, key, item):
    """Place (key, item) at slot p of a heap of size n whose children of p are heaps."""
    while True:
        c = 2 * p + 1
        if c >= n:
            break
        if c + 1 < n and keys[c + 1] < keys[c]:
            c += 1
        if key <= keys[c]:
            break
        keys[p] = keys[c]
        items[p] = items[c]
        p = c
    keys[p] = key
    items[p] = item


@callee(cache=True)
def heap_pop(keys, items, n):
    """Remove the minimum of a non-empty heap of size n; returns its item and n - 1 (the
    key was keys[0] before the call)."""
    item = items[0]
    n -= 1
    if n > 0:  # the root as int64: one compile of _sift_down, not one more for the literal 0
        _sift_down(keys, items, n, np.int64(0), keys[n], items[n])
    hold(keys, items)  # (callee.hold: no reference counts in the caller's loop)
    return item, n


@callee(cache=True)
def heapify(keys, items, n):
    """Make keys[:n], items[:n] a heap in place (O(n))."""
    for p in range(n // 2 - 1, -1, -1):
        _sift_down(keys, items, n, p, keys[p], items[p])
