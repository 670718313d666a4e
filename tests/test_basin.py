"""Basins of attraction: the diagonal synchronizes at once, the grid runs end to end."""
import json
import subprocess
import sys

import numpy as np

import refsync
from refsync.analysis.basin import basin, nearest_lags


def test_nearest_lags_signed():
    lags = nearest_lags(np.array([0.0, 10.0, 20.0]), np.array([1.0, 9.0, 25.0]))
    assert np.allclose(lags, [1.0, -1.0, 5.0])


def test_diagonal_synchronizes_immediately_and_far_offsets_take_longer(paper):
    res = basin(paper, pressure=0.068, grid=5, horizon=5e4)
    d = res.data
    diag = np.array([d["periods_to_sync"].values[i, i] for i in range(5)])
    # On the diagonal both cases switch together from the first opening on.
    assert np.all(diag == 0)
    assert bool(d["synchronized"].values[0, 0])
    # A start half a band apart needs many periods (it sits near the basin boundary).
    assert not np.isfinite(d["periods_to_sync"].values[0, 2]) or d["periods_to_sync"].values[0, 2] > 10
    assert 0 < res.share_synchronized <= 1


def test_basin_cli(tmp_path):
    p = subprocess.run([sys.executable, "-m", "refsync.cli.main", "basin", "--grid", "4", "--horizon",
                        "2e4", "--out", str(tmp_path), "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert (tmp_path / "basin.png").stat().st_size > 1000
    assert 0 <= out["share_synchronized"] <= 1
    again = subprocess.run([sys.executable, "-m", "refsync.cli.main", "basin", "--grid", "4",
                            "--out", str(tmp_path)], capture_output=True, text=True)
    assert again.returncode == 2 and "exists" in again.stderr and again.stderr.count("\n") == 1
