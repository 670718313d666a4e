"""Ctrl-C in a real ``refsync sweep``: one line, exit 130, and the rerun resumes."""
import os
import re
import signal
import subprocess
import sys
import time

import pytest

SWEEP = ["sweep", "--epsilon", "0.05,0.1,0.2", "--n", "40", "--chunk", "1", "--t-end", "1e6",
         "--workers", "2", "--seed", "3"]
ABORTED = re.compile(r"^refsync: aborted; (\d+) of (\d+) chunks are in the store (.+), rerun "
                     r"the same command to resume$")


def _cmd(store, sweep=SWEEP):
    return [sys.executable, "-m", "refsync.cli.main", *sweep, "--store", str(store)]


@pytest.mark.timeout(600)
@pytest.mark.parametrize("where", ["worker processes", "in-process worker"])
def test_sigint_to_a_running_sweep_stops_it_with_one_line_and_the_rerun_resumes(tmp_path,
                                                                                 where):
    """Both local clusters: ``--workers 2`` (worker processes) and the default (one Dask
    worker thread in the sweep's process, whose running chunk is not waited for)."""
    sweep = SWEEP if where == "worker processes" else \
        [a for a in SWEEP if a not in ("--workers", "2")]
    assert len(sweep) == len(SWEEP) - (0 if where == "worker processes" else 2)
    store = tmp_path / "store"
    # Own process group, signalled as a whole: what a terminal's Ctrl-C does (the Dask
    # worker processes get the SIGINT too).
    proc = subprocess.Popen(_cmd(store, sweep), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if list((store / "chunks").glob("*.done")) if (store / "chunks").exists() else []:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    m = ABORTED.match(lines[0])
    assert m, lines[0]
    in_store, total = int(m.group(1)), int(m.group(2))
    assert total == 120
    assert 1 <= in_store < total
    assert len(list((store / "chunks").glob("*.done"))) == in_store

    rerun = subprocess.run(_cmd(store, sweep), capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    m = re.search(r"(\d+) chunks computed, (\d+) reused from the store", rerun.stdout)
    assert m, rerun.stdout
    assert int(m.group(2)) == in_store
    assert int(m.group(1)) == total - in_store


def test_sigint_before_the_cluster_is_up_is_honoured(tmp_path):
    """A Ctrl-C while the local cluster starts is held back until it is up, then honoured:
    never lost, never an atexit error or a worker's traceback."""
    store = tmp_path / "store"
    proc = subprocess.Popen(_cmd(store), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (store / "workers.log").exists():
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert len(err.splitlines()) == 1 and ABORTED.match(err.strip()), err


def test_sigint_is_honoured_even_when_inherited_ignored():
    """A shell starts background jobs with SIGINT ignored; refsync.interrupt.install (what the
    command calls first) makes it raise KeyboardInterrupt all the same, and records it."""
    code = ("import os, signal, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "from refsync import interrupt\n"
            "interrupt.install()\n"
            "try:\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "    time.sleep(5)\n"
            "    print('ignored')\n"
            "except KeyboardInterrupt:\n"
            "    print('interrupted', interrupt.requested())\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.stdout.strip() == "interrupted True", p.stdout + p.stderr
