"""End-to-end runs of the refsync command (real subprocesses)."""
import json
import subprocess
import sys

import pyarrow.parquet as pq


def run(*args):
    return subprocess.run([sys.executable, "-m", "refsync.cli.main", *args], capture_output=True,
                          text=True, timeout=600)


def test_orbit_json_paper():
    p = run("orbit", "--preset", "paper", "--json")
    assert p.returncode == 0, p.stderr
    o = json.loads(p.stdout)
    assert o["preset"] == "paper"
    assert len(o["cut_out_state"]) == 3
    assert o["stable"] is True
    assert 0 < o["multiplier"] < 1


def test_simulate_writes_events(tmp_path):
    p = run("simulate", "--preset", "paper", "--t-end", "5000", "--init", "0,2.5,0.068",
            "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    t = pq.read_table(tmp_path / "events.parquet").to_pandas()
    assert list(t.columns[:5]) == ["trajectory", "t", "j", "case", "valve"]
    assert (t["j"].diff().dropna() == 1).all()
    assert set(t["case"]) == {1, 2}


def test_unknown_preset_is_one_line_exit_2():
    p = run("orbit", "--preset", "nope")
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "nope" in p.stderr and "paper" in p.stderr
