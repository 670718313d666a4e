"""The sweep grid: validation of flags and sweep TOML keys, tasks, chunks and seeds."""
import numpy as np
import pytest

from refsync.errors import InputError
from refsync.sweeps import read_sweep_config, sweep_spec, task_seed
from refsync.sweeps.grid import chunk_ranges


def test_tasks_are_the_cartesian_product_in_grid_order():
    s = sweep_spec(["paper", "physical"], [0, 0.1, 0.2], cases=[2, 3], clocks="distance,time",
                   n=4, t_end=1e4)
    tasks = s.tasks()
    assert len(tasks) == 2 * 2 * 3 * 2
    assert [(t.plant, t.cases) for t in tasks[:6]] == [("paper", 2)] * 6
    assert len({t.task_id for t in tasks}) == len(tasks)
    assert s.plant("paper", 3).n_cases == 3


def test_task_seed_is_stable_and_depends_on_the_plant_only():
    # The formula of docs/sweeps.md, written out independently.
    import hashlib
    key = int.from_bytes(hashlib.sha256(b"paper").digest()[:8], "little")
    want = int(np.random.SeedSequence(7, spawn_key=(key, 2)).generate_state(1, np.uint64)[0]) >> 1
    assert task_seed(7, "paper", 2) == want
    s = sweep_spec(["physical", "paper"], [0.2, 0.0], n=2, t_end=1e4, seed=7)
    by_plant = {t.plant: t.seed for t in s.tasks()}
    assert by_plant["paper"] == want            # independent of the grid's order
    assert by_plant["physical"] != want
    assert len({t.seed for t in s.tasks() if t.plant == "paper"}) == 1   # CRN along eps
    assert task_seed(8, "paper", 2) != want and task_seed(7, "paper", 3) != want


def test_chunk_ranges_cover_the_trajectories():
    assert chunk_ranges(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert chunk_ranges(3, 0) == [(0, 3)]
    assert sweep_spec(n=4, chunk=9, t_end=1e4).chunk == 0      # one chunk: same as none


@pytest.mark.parametrize("kwargs, needle", [
    ({"epsilon": ""}, "argument epsilon"),
    ({"epsilon": [0.1, 0.1]}, "repeating"),
    ({"epsilon": [0, 3.0]}, "epsilon"),             # eps >= half the band (2.5 degrees C)
    ({"epsilon": [-0.1]}, "out of range"),
    ({"plants": []}, "empty"),
    ({"plants": ["nope"]}, "nope"),
    ({"clocks": ["wall"]}, "wall"),
    ({"cases": [1]}, "at least 2"),
    ({"n": 0}, "argument n"),
    ({"t_end": 0}, "argument t_end"),
    ({"burn_in": 1e4}, "argument burn_in"),
    ({"metric": "nope"}, "argument metric"),
    ({"chunk": 0}, "argument chunk"),
    ({"seed": 1.5}, "argument seed"),
])
def test_bad_grid_is_one_line_input_error(kwargs, needle):
    base = {"plants": ["paper"], "epsilon": [0, 0.1], "n": 2, "t_end": 1e4}
    base.update(kwargs)
    with pytest.raises(InputError) as e:
        sweep_spec(**base)
    msg = str(e.value)
    assert needle in msg and "\n" not in msg


def test_sweep_toml_keys_are_validated(tmp_path):
    good = tmp_path / "sweep.toml"
    good.write_text('presets = ["paper"]\nepsilon = [0, 0.1]\ncases = [2]\nclocks = ["distance"]\n'
                    'n = 2\nt_end = 1e4\nseed = 3\nchunk = 1\nmetric = "peak"\n')
    kw = read_sweep_config(good)
    s = sweep_spec(**kw)
    assert s.n == 2 and s.seed == 3 and s.chunk == 1 and len(s.tasks()) == 2

    bad = tmp_path / "bad.toml"
    bad.write_text('presets = ["paper"]\nepsilons = [0.1]\n')
    with pytest.raises(InputError, match="unknown key 'epsilons'"):
        read_sweep_config(bad)
    empty = tmp_path / "empty.toml"
    empty.write_text('presets = ["paper"]\nepsilon = []\n')
    with pytest.raises(InputError, match="key epsilon"):
        sweep_spec(**read_sweep_config(empty))
    out = tmp_path / "out.toml"
    out.write_text('epsilon = [0.1, 2.6]\n')
    with pytest.raises(InputError, match="key epsilon"):
        sweep_spec(**read_sweep_config(out))


def test_plant_files_in_the_grid(tmp_path):
    (tmp_path / "store42.toml").write_text(
        'preset = "paper"\nname = "store42"\n[case]\nT_u = 4.5\n')
    sw = tmp_path / "sweep.toml"
    sw.write_text('presets = ["paper"]\nconfigs = ["store42.toml"]\nepsilon = [0.1]\nn = 2\n'
                  't_end = 1e4\n')
    s = sweep_spec(**read_sweep_config(sw))
    assert [p[0] for p in s.plants] == ["paper", "store42"]
    assert s.plant("store42", 2).cases[0].T_u == 4.5
