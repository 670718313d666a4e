"""A command's figures on two cores (refsync.plots.io.save_figures, refsync.forked): the same
files, byte for byte, whether a forked child renders a share or not; a child that fails or is
stopped leaves neither a missing figure nor a temporary file behind."""
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from refsync import forked
from refsync.plots import io as PIO
from refsync.results.io import atomic_path

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks (Linux)")
HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.join(HERE, os.pardir, "src")


def in_fresh_process(scenario, tmp_path, **env):
    """Run ``scenario(tmp_path)`` (a function of this module) in a new Python process: a
    pytest worker has threads of its own (pytest-xdist), and refsync never forks a threaded
    process."""
    code = (f"import sys; sys.path[:0] = [{HERE!r}, {os.path.abspath(SRC)!r}]; "
            f"import pathlib, test_plots_io as T; T.{scenario.__name__}(pathlib.Path({str(tmp_path)!r}))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, env=dict(os.environ, **env))
    assert p.returncode == 0, p.stderr


def figure(k):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(3, 2), constrained_layout=True)
    ax.plot([0, 1, 2], [k, k * k, 1 - k], label=f"curve {k}")
    ax.set_title(f"figure {k}")
    ax.legend()
    return fig


def jobs(build=figure):
    return [(f"f{k}.png", (lambda k=k: build(k)), float(c))
            for k, c in zip(range(5), (3, 1, 2, 2, 1))]


def files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_share_out_balances_and_keeps_the_order():
    js = jobs()
    mine, theirs = PIO.share_out(js)
    assert sorted(j[0] for j in mine + theirs) == [j[0] for j in js]
    assert sorted([sum(j[2] for j in mine), sum(j[2] for j in theirs)]) == [4.0, 5.0]  # of 9
    for share in (mine, theirs):
        assert [j[0] for j in share] == sorted(j[0] for j in share)
    assert PIO.share_out([("a", None, 1.0)]) == ([("a", None, 1.0)], [])


def same_files_with_and_without_the_child(tmp_path: Path):
    serial, shared = tmp_path / "serial", tmp_path / "shared"
    serial.mkdir()
    shared.mkdir()
    os.environ[PIO.FORK_SWITCH] = "0"
    out0 = PIO.save_figures(jobs(), serial)
    forks = []
    real_fork = os.fork
    os.fork = lambda: forks.append(1) or real_fork()
    os.environ[PIO.FORK_SWITCH] = "1"
    out1 = PIO.save_figures(jobs(), shared)
    os.fork = real_fork
    assert forks == [1]  # a child rendered a share
    assert list(out0) == list(out1) == [j[0] for j in jobs()]
    assert files(serial) == files(shared)  # byte for byte, no temporary file left
    assert len(files(shared)) == 5


def failing_child_leaves_its_share(tmp_path: Path):
    parent = os.getpid()

    def build(k):
        if os.getpid() != parent:
            raise RuntimeError("only in the child")
        return figure(k)

    ref, out = tmp_path / "ref", tmp_path / "out"
    ref.mkdir()
    out.mkdir()
    os.environ[PIO.FORK_SWITCH] = "0"
    PIO.save_figures(jobs(), ref)
    os.environ[PIO.FORK_SWITCH] = "1"
    PIO.save_figures(jobs(build), out)
    assert files(out) == files(ref)


def error_here_stops_the_child(tmp_path: Path):
    parent = os.getpid()

    def build(k):
        if os.getpid() == parent:
            raise ValueError("figure failed here")
        time.sleep(30)  # the child's share: still rendering when this process fails
        return figure(k)

    os.environ[PIO.FORK_SWITCH] = "1"
    started = time.monotonic()
    with pytest.raises(ValueError, match="figure failed here"):
        PIO.save_figures(jobs(build), tmp_path)
    assert time.monotonic() - started < 10  # the child was stopped, not waited for
    assert list(tmp_path.iterdir()) == []


def stopped_child_removes_its_file(tmp_path: Path):
    target = tmp_path / "result.bin"

    def write_slowly():
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            time.sleep(30)

    os.environ["REFSYNC_TEST_FORK"] = "1"
    child = forked.fork_call(write_slowly, switch_env="REFSYNC_TEST_FORK")
    assert child.active
    deadline = time.monotonic() + 10
    while not list(tmp_path.glob(".result.bin.*.part")) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert list(tmp_path.glob(".result.bin.*.part"))  # the child is writing
    child.stop()  # SIGTERM: the child unwinds its atomic write
    assert not child.succeeded
    assert list(tmp_path.iterdir()) == []


@linux_only
@pytest.mark.parametrize("scenario", [same_files_with_and_without_the_child,
                                      failing_child_leaves_its_share,
                                      error_here_stops_the_child,
                                      stopped_child_removes_its_file])
def test_figures_shared_with_a_forked_child(scenario, tmp_path):
    in_fresh_process(scenario, tmp_path)


def test_no_fork_when_switched_off_threaded_or_without_a_spare_core(monkeypatch):
    monkeypatch.setenv("REFSYNC_TEST_FORK", "0")
    assert not forked.fork_possible("REFSYNC_TEST_FORK", spare_core=lambda: True)
    monkeypatch.setenv("REFSYNC_TEST_FORK", "")
    assert not forked.fork_possible("REFSYNC_TEST_FORK", spare_core=lambda: False)
    monkeypatch.setenv("REFSYNC_TEST_FORK", "1")  # whatever the load
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        assert not forked.fork_possible("REFSYNC_TEST_FORK")  # never fork a threaded process
    finally:
        stop.set()
        worker.join()
    child = forked.Child(None)
    child.wait()
    child.stop()
    assert not child.active and not child.succeeded


def test_a_wrong_switch_is_a_one_line_usage_error(tmp_path):
    env = dict(os.environ, REFSYNC_PLOT_FORK="yes", PYTHONPATH=os.path.abspath(SRC))
    p = subprocess.run([sys.executable, "-m", "refsync.cli.main", "orbit", "--preset", "paper"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "REFSYNC_PLOT_FORK" in lines[0] and "'yes'" in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    os.environ["REFSYNC_TEST_FORK"] = "2"
    try:
        with pytest.raises(ValueError, match="REFSYNC_TEST_FORK"):
            forked.fork_possible("REFSYNC_TEST_FORK")
    finally:
        del os.environ["REFSYNC_TEST_FORK"]
