"""What a new user meets in the CLI: defaults in --help, suggestions for typos, one-line
errors, the same seed default everywhere, numbers as numbers in basin.nc, the peak levels once
in the prevalence JSON."""
import json
import subprocess
import sys

import pytest
import xarray as xr


def run(*args):
    return subprocess.run([sys.executable, "-m", "refsync.cli.main", *args], capture_output=True,
                          text=True, timeout=300)


def test_a_mistyped_command_gets_one_prefix_and_a_suggestion():
    p = run("orbt")
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [p.stderr.strip()]
    assert p.stderr.startswith("refsync: error: no such command 'orbt'; did you mean 'orbit'?")
    assert "refsync: error: refsync:" not in p.stderr


def test_a_mistyped_choice_gets_a_suggestion():
    p = run("orbit", "--preset", "papr")
    assert p.returncode == 2
    assert "'papr' is unknown" in p.stderr and "did you mean paper?" in p.stderr
    p = run("prevalence", "--clock", "tme", "--n", "1")
    assert p.returncode == 2 and "did you mean time?" in p.stderr


def test_top_level_help_gives_each_command_a_whole_line():
    out = run("--help").stdout
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("reproduce"))
    assert "Fig. 4" in line and not line.rstrip().endswith("...")


@pytest.mark.parametrize("command, flag, default", [
    ("basin", "--grid", "21"), ("basin", "--horizon", "1e5"), ("simulate", "--seed", "1"),
    ("simulate", "--n", "1"), ("bench", "--threads", "1"), ("bench", "--seed", "1"),
    ("prevalence", "--seed", "1"), ("reproduce", "--seed", "1"), ("orbit", "--preset", "paper"),
])
def test_help_shows_the_default(command, flag, default):
    out = " ".join(run(command, "--help").stdout.split())
    at = out.index(flag)
    nxt = out.find(" --", at + len(flag))
    assert f"[default: {default}]" in out[at:nxt if nxt > 0 else None], out[at:nxt]


def test_basin_nc_attributes_are_numbers(tmp_path):
    p = run("basin", "--grid", "3", "--horizon", "2000", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    with xr.open_dataset(tmp_path / "basin.nc") as ds:
        for key in ("pressure", "horizon_s", "tol_s", "grid", "n_cases"):
            assert not isinstance(ds.attrs[key], str), (key, ds.attrs[key])
        assert ds.attrs["grid"] == 3 and ds.attrs["horizon_s"] == 2000.0


def test_prevalence_json_gives_the_levels_once():
    p = run("prevalence", "--epsilon", "0,0.1", "--n", "2", "--t-end", "1e4", "--json")
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)
    assert len(rows) == 2
    assert "sync" in rows[0]["levels"] and "threshold" in rows[0]["levels"]
    assert "levels" not in rows[1]
    for r in rows:
        assert {"epsilon", "f", "ci_low", "ci_high", "n", "t_end", "clock"} <= set(r)
