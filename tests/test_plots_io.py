"""A command's figures on two cores (refsync.plots.io.save_figures, refsync.forked): the same
files, byte for byte, whether a forked child renders a share or not; a child that fails or is
stopped leaves neither a missing figure nor a temporary file behind."""
import os
import sys
import threading
import time

import pytest

from refsync import forked
from refsync.plots import io as PIO
from refsync.results.io import atomic_path

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks (Linux)")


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


@linux_only
def test_the_same_files_with_and_without_the_child(tmp_path, monkeypatch):
    serial, shared = tmp_path / "serial", tmp_path / "shared"
    serial.mkdir()
    shared.mkdir()
    monkeypatch.setenv(PIO.FORK_SWITCH, "0")
    out0 = PIO.save_figures(jobs(), serial)
    forks = []
    real_fork = os.fork
    monkeypatch.setattr(os, "fork", lambda: forks.append(1) or real_fork())
    monkeypatch.setenv(PIO.FORK_SWITCH, "1")
    out1 = PIO.save_figures(jobs(), shared)
    assert forks == [1]  # a child rendered a share
    assert list(out0) == list(out1) == [j[0] for j in jobs()]
    assert files(serial) == files(shared)  # byte for byte, no temporary file left
    assert len(files(shared)) == 5


@linux_only
def test_a_failing_child_leaves_its_share_to_this_process(tmp_path, monkeypatch):
    parent = os.getpid()

    def build(k):
        if os.getpid() != parent:
            raise RuntimeError("only in the child")
        return figure(k)

    ref, out = tmp_path / "ref", tmp_path / "out"
    ref.mkdir()
    out.mkdir()
    monkeypatch.setenv(PIO.FORK_SWITCH, "0")
    PIO.save_figures(jobs(), ref)
    monkeypatch.setenv(PIO.FORK_SWITCH, "1")
    PIO.save_figures(jobs(build), out)
    assert files(out) == files(ref)


@linux_only
def test_an_error_here_stops_the_child_and_leaves_no_part_files(tmp_path, monkeypatch):
    parent = os.getpid()

    def build(k):
        if os.getpid() == parent:
            raise ValueError("figure failed here")
        time.sleep(30)  # the child's share: still rendering when this process fails
        return figure(k)

    monkeypatch.setenv(PIO.FORK_SWITCH, "1")
    started = time.monotonic()
    with pytest.raises(ValueError, match="figure failed here"):
        PIO.save_figures(jobs(build), tmp_path)
    assert time.monotonic() - started < 10  # the child was stopped, not waited for
    assert list(tmp_path.iterdir()) == []


@linux_only
def test_a_stopped_child_removes_the_file_it_was_writing(tmp_path, monkeypatch):
    target = tmp_path / "result.bin"

    def write_slowly():
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            time.sleep(30)

    monkeypatch.setenv("REFSYNC_TEST_FORK", "1")
    child = forked.fork_call(write_slowly, switch_env="REFSYNC_TEST_FORK")
    assert child.active
    deadline = time.monotonic() + 10
    while not list(tmp_path.glob(".result.bin.*.part")) and time.monotonic() < deadline:
        time.sleep(0.02)
    child.stop()  # SIGTERM: the child unwinds its atomic write
    assert not child.succeeded
    assert list(tmp_path.iterdir()) == []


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
