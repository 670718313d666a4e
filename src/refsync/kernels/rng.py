"""xoshiro256** random streams, one per trajectory, on a plain uint64[4] state.

Streams are seeded from :class:`numpy.random.SeedSequence` (one child per trajectory), so a
trajectory's draws depend on the seed and its index only, never on threads or workers.
"""
import math

import numpy as np
from numba import uint64

from .callee import callee


@callee(forceinline=True)
def _rotl(x, k):
    return (x << uint64(k)) | (x >> uint64(64 - k))


@callee
def next_u64(s):
    """Advance the state ``s`` (uint64[4], in place) and return 64 random bits."""
    result = _rotl(s[1] * uint64(5), 7) * uint64(9)
    t = s[1] << uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@callee
def uniform01(s):
    """A double uniform on [0, 1) with 53 random bits."""
    return float(next_u64(s) >> uint64(11)) * (1.0 / 9007199254740992.0)


@callee
def exponential(s):
    """A draw of Exp(1): -log(1 - U) with U uniform on [0, 1)."""
    return -math.log1p(-uniform01(s))


# numpy's SeedSequence (numpy/random/bit_generator.pyx, stable since numpy 1.17: its
# streams are numpy's reproducibility contract), restated on arrays so that the streams of
# a whole chunk are seeded at once: built one child at a time it cost 28 us a trajectory
# (2.8 ms of a 100-trajectory sweep chunk, on the chunk's thread). tests/test_rng.py pins
# it to numpy's SeedSequence bit for bit.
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


def _spawned_pools(seed: int, keys: np.ndarray) -> list:
    """The entropy pools (4 uint32 arrays) of ``SeedSequence(seed, spawn_key=(k,))`` for
    every k in ``keys`` (uint32, each < 2**32: one spawn word)."""
    run = _words(seed)
    run += [0] * max(0, _POOL - len(run))   # numpy pads a spawned sequence's seed words
    n_hash = _POOL + _POOL * (_POOL - 1) + (len(run) - _POOL + 1) * _POOL
    hc = [_INIT_A] + _hash_consts(n_hash, _INIT_A, _MULT_A)
    k = 0

    def hm(value):
        nonlocal k
        k += 1
        return _hashmix(value, hc[k - 1], hc[k])
    # mix_entropy: the pool from the first words, every word into every other, then the
    # remaining words (the seed's beyond the pool, the spawn key last) into each
    mixer = [hm(run[i]) for i in range(_POOL)]
    for i_src in range(_POOL):
        for i_dst in range(_POOL):
            if i_src != i_dst:
                mixer[i_dst] = _mix(mixer[i_dst], hm(mixer[i_src]))
    for word in run[_POOL:]:
        for i_dst in range(_POOL):
            mixer[i_dst] = _mix(mixer[i_dst], hm(word))
    mixer = [np.full(len(keys), m, dtype=np.uint32) for m in mixer]
    for i_dst in range(_POOL):
        mixer[i_dst] = _mix(mixer[i_dst], hm(keys))
    return mixer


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
            pool = _spawned_pools(seed, np.arange(offset, offset + n, dtype=np.uint32))
            # generate_state: 8 uint32 words from the pool (cycled), little-endian pairs
            words = np.empty((n, 8), dtype=np.uint32)
            hc = [_INIT_B] + _hash_consts(8, _INIT_B, _MULT_B)
            for i in range(8):
                words[:, i] = _hashmix(pool[i % _POOL], hc[i], hc[i + 1])
        states = words.astype("<u4").view("<u8").astype(np.uint64)
    states[~states.any(axis=1), 0] = 1
    return states
