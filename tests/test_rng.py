"""The random streams' seeding: ``refsync.noise.streams.seed_states`` restates numpy's
SeedSequence on arrays (all of a chunk's streams at once); it must give numpy's states bit for
bit, for seeds of one to seven 32-bit words and for trajectory indices up to 2**32 and past it
(the per-child fallback)."""
import numpy as np
import pytest

from refsync.noise.streams import seed_states


def numpys_states(seed: int, n: int, offset: int) -> np.ndarray:
    """Trajectory j's state as the kernels' docstring defines it, one child at a time."""
    out = np.empty((n, 4), dtype=np.uint64)
    for i in range(n):
        st = np.random.SeedSequence(seed, spawn_key=(offset + i,)).generate_state(
            4, dtype=np.uint64)
        if not st.any():
            st[0] = 1
        out[i] = st
    return out


SEEDS = [0, 1, 12345, 2**32 - 1, 2**32, 2**63 + 11, 2**64 - 1, 2**64, 2**96 + 5,
         2**128 - 1, 2**128 + 3, 2**200 + 17]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("offset", [0, 1, 999, 2**31, 2**32 - 40])
def test_seed_states_are_numpys_seed_sequence(seed, offset):
    np.testing.assert_array_equal(seed_states(seed, 40, offset), numpys_states(seed, 40, offset))


def test_indices_past_two_to_the_32_take_numpys_children():
    # spawn keys of two words: the per-child path, on both sides of 2**32
    offset = 2**32 - 3
    got = seed_states(7, 6, offset)
    np.testing.assert_array_equal(got, numpys_states(7, 6, offset))
    np.testing.assert_array_equal(got[:3], seed_states(7, 3, offset))


def test_a_chunk_is_the_slice_of_the_whole():
    whole = seed_states(3, 300)
    np.testing.assert_array_equal(seed_states(3, 100, 100), whole[100:200])
    assert seed_states(3, 0).shape == (0, 4)
    assert len(np.unique(whole, axis=0)) == 300


def test_a_wrong_hash_constant_is_caught(monkeypatch):
    # the comparison has power: one constant off and no state matches numpy's
    import refsync.noise.streams as rng
    monkeypatch.setattr(rng, "_MULT_B", rng._MULT_B ^ 2)
    assert not (seed_states(1, 10) == numpys_states(1, 10, 0)).all(axis=1).any()

