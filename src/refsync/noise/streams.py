"""The seeds of the random streams: numpy's SeedSequence, restated on arrays.

Trajectory j of a run with seed s draws from the xoshiro256** stream
(:mod:`refsync.kernels.rng`) whose state is ``SeedSequence(s, spawn_key=(j,))
.generate_state(4, np.uint64)``, the child ``SeedSequence(s).spawn(...)[j]``: its draws depend
on s and j only, never on threads, chunks or workers.

Why restated: built one child at a time, numpy's SeedSequence cost 28 us a trajectory (2.8 ms
of a 100-trajectory sweep chunk, on the chunk's thread, beside the kernels); here a chunk's
100 children take 0.12 ms. The algorithm is numpy's (numpy/random/bit_generator.pyx,
unchanged since numpy 1.17: its streams are numpy's reproducibility contract), on uint32
arrays for sequences that differ in their last word only (a chunk's children).
``tests/test_rng.py`` pins it to numpy's SeedSequence bit for bit.
"""
from __future__ import annotations

import numpy as np

# numpy's constants (bit_generator.pyx)
_MASK32 = 0xFFFFFFFF
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_MULT_L, _MIX_MULT_R = 0xCA01F9DD, 0x4973F715
_XSHIFT = 16
_POOL = 4


def _words(n: int) -> list:
    """The little-endian uint32 words of the integer n >= 0 ([0] for 0), as numpy's
    ``_int_to_uint32_array``."""
    out = [n & _MASK32]
    n >>= 32
    while n:
        out.append(n & _MASK32)
        n >>= 32
    return out


def _hash_consts(count: int, init: int, mult: int) -> list:
    """The first ``count`` multipliers of the hash (they do not depend on the data)."""
    out, h = [], init
    for _ in range(count):
        h = (h * mult) & _MASK32
        out.append(h)
    return out


def _hashmix(value, h_before: int, h_after: int):
    """numpy's ``hashmix`` with the hash constant before and after its update; ``value``
    a Python int or a uint32 array (arithmetic mod 2**32)."""
    if isinstance(value, int):
        value = ((value ^ h_before) * h_after) & _MASK32
    else:
        value = (value ^ np.uint32(h_before)) * np.uint32(h_after)
    return value ^ (value >> _XSHIFT)


def _mix(x, y):
    if isinstance(x, int) and isinstance(y, int):
        r = (_MIX_MULT_L * x - _MIX_MULT_R * y) & _MASK32
    else:
        r = np.uint32(_MIX_MULT_L) * x - np.uint32(_MIX_MULT_R) * y
    return r ^ (r >> _XSHIFT)


def _entropy_words(entropy: int, spawn_key: tuple) -> list:
    """numpy's assembled entropy: the entropy's words, padded to the pool size where a
    spawn key follows, then each spawn key element's words."""
    run = _words(entropy)
    spawn = [w for k in spawn_key for w in _words(int(k))]
    if spawn and len(run) < _POOL:
        run += [0] * (_POOL - len(run))
    return run + spawn


def _mixed_pool(words: list, last=None) -> list:
    """numpy's ``mix_entropy`` of the entropy ``words`` (Python ints) and, where given, one
    more word last: a uint32 array, one value per sequence (the pools of many sequences
    that differ only in their last word at once). The pool: 4 ints or uint32 arrays."""
    entropy = list(words) + ([last] if last is not None else [])
    n_hash = _POOL + _POOL * (_POOL - 1) + max(0, len(entropy) - _POOL) * _POOL
    hc = [_INIT_A] + _hash_consts(n_hash, _INIT_A, _MULT_A)
    k = 0

    def hm(value):
        nonlocal k
        k += 1
        return _hashmix(value, hc[k - 1], hc[k])
    # the pool from the first words (0 past the entropy), every pool word into every
    # other, then each remaining word into each pool word
    mixer = [hm(entropy[i] if i < len(entropy) else 0) for i in range(_POOL)]
    for i_src in range(_POOL):
        for i_dst in range(_POOL):
            if i_src != i_dst:
                mixer[i_dst] = _mix(mixer[i_dst], hm(mixer[i_src]))
    for word in entropy[_POOL:]:
        for i_dst in range(_POOL):
            mixer[i_dst] = _mix(mixer[i_dst], hm(word))
    return mixer


def _generate(pool: list, n_words32: int) -> list:
    """numpy's ``generate_state``: ``n_words32`` uint32 words hashed from the pool (cycled)."""
    hc = [_INIT_B] + _hash_consts(n_words32, _INIT_B, _MULT_B)
    return [_hashmix(pool[i % _POOL], hc[i], hc[i + 1]) for i in range(n_words32)]


def seed_states(seed: int, n: int, offset: int = 0) -> np.ndarray:
    """uint64[n, 4] initial states for trajectories offset .. offset + n - 1 of ``seed``:
    trajectory j's is ``SeedSequence(seed, spawn_key=(j,)).generate_state(4, np.uint64)``,
    the child ``SeedSequence(seed).spawn(...)[j]`` (xoshiro's one forbidden state, all
    zero, becomes [1, 0, 0, 0])."""
    seed, n, offset = int(seed), int(n), int(offset)
    if n <= 0:
        return np.empty((0, 4), dtype=np.uint64)
    if seed < 0 or offset < 0 or offset + n > 2 ** 32:  # numpy's errors; several key words
        states = np.empty((n, 4), dtype=np.uint64)
        for i in range(n):
            states[i] = np.random.SeedSequence(seed, spawn_key=(offset + i,)) \
                .generate_state(4, dtype=np.uint64)
    else:
        with np.errstate(over="ignore"):
            # the children differ only in their spawn key, the entropy's last word
            pool = _mixed_pool(_entropy_words(seed, (0,))[:-1],
                               np.arange(offset, offset + n, dtype=np.uint32))
            words = np.stack(_generate(pool, 8), axis=1)  # 4 uint64 as little-endian pairs
        states = words.astype("<u4").view("<u8").astype(np.uint64)
    states[~states.any(axis=1), 0] = 1
    return states
