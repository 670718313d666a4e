"""xoshiro256** random streams, one per trajectory, on a plain uint64[4] state.

Streams are seeded from :class:`numpy.random.SeedSequence` (one child per trajectory,
:func:`refsync.noise.streams.seed_states`), so a trajectory's draws depend on the seed and its
index only, never on threads or workers.
"""
import math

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
