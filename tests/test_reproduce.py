"""refsync reproduce: the quick run end to end (real subprocess), its files, and bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from refsync.analysis.reproduction import DATA, FIGURES, REPORT_NAME


def run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "refsync.cli.main", "reproduce", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "out"
    p = run("--out", str(out), "--quick", "--seed", "3", "--threads", "2")
    return out, p


def test_quick_run_writes_every_file(quick):
    out, p = quick
    assert p.returncode == 0, p.stderr
    import matplotlib.image as mpimg
    for name in FIGURES:
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200, name
        # Not a blank canvas: the figure has drawn content.
        assert img[..., :3].std() > 0.05, name
    for name in list(DATA) + [REPORT_NAME]:
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob(".*.part"))  # atomic writes leave no temporary files


def test_quick_run_data_and_report(quick):
    out, p = quick
    ds = xr.open_dataset(out / "intensity.nc")
    for est in ("exact", "samples"):
        for q in ("arclength", "time"):
            for plane in ("T_1_T_2", "T_1_P"):
                assert f"{est}_{q}_{plane}" in ds
    t = ds["exact_time_T_1_P"]
    assert t.attrs["units"] == "s" and ds["P"].attrs["units"] == "bar"
    # The exact time over the default grid is the whole interval I = [0, 1e5] s per trajectory.
    assert float(t.sum()) == pytest.approx(1e5, rel=1e-9)
    prev = xr.open_dataset(out / "prevalence.nc")
    assert list(prev["epsilon"].values) == [0.0, 0.01, 0.02, 0.05, 0.1, 0.2]
    assert float(prev["f"].sel(epsilon=0.0)) == 1.0
    report = (out / REPORT_NAME).read_text()
    assert "| claim (paper) | paper | refsync | verdict |" in report
    assert "Quick run" in report
    for name in FIGURES:
        assert f"]({name})" in report
    summary = json.loads((out / "summary.json").read_text())
    keys = {c["key"] for c in summary["claims"]}
    assert {"period", "orbit_P", "intermittent", "eps_0.01", "monotone", "peaks"} <= keys
    period = next(c for c in summary["claims"] if c["key"] == "period")
    assert period["value"] == pytest.approx(269.46, abs=0.01)
    assert summary["config"]["seed"] == 3


def test_existing_report_needs_overwrite(quick):
    out, _ = quick
    before = (out / REPORT_NAME).read_text()
    p = run("--out", str(out), "--quick")
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "--overwrite" in p.stderr and "report.md" in p.stderr
    assert (out / REPORT_NAME).read_text() == before


@pytest.mark.parametrize("args, needle", [
    (["--seed", "-1"], "--seed"),
    (["--seed", "x"], "--seed"),
    (["--threads", "0"], "--threads"),
    (["--bins", "0"], "--bins"),
    (["--bins", "1.5"], "--bins"),
])
def test_bad_flags_one_line_exit_2(tmp_path, args, needle):
    p = run("--out", str(tmp_path / "o"), "--quick", *args)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and needle in p.stderr


def test_unwritable_out_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    p = run("--out", str(blocker / "sub"), "--quick")
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "--out" in p.stderr
    p = run("--out", str(blocker), "--quick")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "file" in p.stderr


def test_missing_out_is_usage_error():
    p = run("--quick")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--out" in p.stderr


def test_claims_verdicts_on_a_small_reproduction():
    """The claims table is computed from the Reproduction's numbers (no I/O)."""
    from refsync.analysis.reproduction import ReproductionConfig, reproduce_figure4
    cfg = ReproductionConfig.make(quick=True, n=2, t_intensity=2e4, t_end=2.2e4, bins=20,
                                  prevalence_n=2, prevalence_t_end=1e4,
                                  eps_grid=(0.0, 0.01, 0.1))
    rep = reproduce_figure4(cfg)
    rows = {r["key"]: r for r in rep.claims()}
    assert rows["orbit_P"]["verdict"].startswith("matches")
    assert rows["period"]["verdict"].startswith("close")  # 269.46 s against the paper's 261 s
    assert rows["eps_0.01"]["verdict"].startswith("matches")
    assert rows["peaks"]["verdict"].startswith("matches")
    assert np.isfinite(rep.fig4_sync_share())
    t, x = rep.trajectory
    assert t[0] == pytest.approx(2e4) and t[-1] == pytest.approx(2.2e4)
