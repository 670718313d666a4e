"""Sweeps on real Dask clusters and real process kills (no mocks).

A scheduler and two workers run as separate processes on 127.0.0.1 (a free port, no
dashboards); sweeps run as separate ``refsync sweep`` processes. Checked: the same numbers
locally (distributed.LocalCluster), through --scheduler, after a worker is killed with SIGKILL
mid-sweep, and after the sweep process itself is killed with SIGKILL and rerun (finished chunks
are not recomputed)."""
import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from refsync.sweeps import read_log, run_sweep

SMALL = ["--preset", "paper,physical", "--epsilon", "0,0.1,0.2", "--n", "3", "--t-end", "1e4",
         "--seed", "7"]
# Chunks long enough (~0.5 s each, 8 of them) to be caught while running.
LONG = dict(plants=["paper"], epsilon=[0.05, 0.1, 0.15, 0.2], n=2, t_end=1e7, seed=3, chunk=1)
LONG_FLAGS = ["--preset", "paper", "--epsilon", "0.05,0.1,0.15,0.2", "--n", "2", "--t-end", "1e7",
              "--seed", "3", "--chunk", "1"]
HOST = "127.0.0.1"


def refsync_cmd(*args):
    return [sys.executable, "-m", "refsync.cli.main", *args]


def cli(*args, timeout=300):
    return subprocess.run(refsync_cmd(*args), capture_output=True, text=True, timeout=timeout)


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def stop(proc, sig=signal.SIGTERM, wait=15):
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(wait)


class Cluster:
    """A Dask scheduler and single-threaded workers, each its own process (no nanny, so the
    worker's pid is the process this test started)."""

    def __init__(self, tmp):
        self.tmp = tmp
        self.port = free_port()
        self.address = f"tcp://{HOST}:{self.port}"
        self.workers = []
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", HOST, "--port",
             str(self.port), "--no-dashboard"], stdout=subprocess.DEVNULL,
            stderr=open(tmp / "scheduler.log", "w"))
        for _ in range(2):
            self.add_worker()
        self.wait_for_workers(2)

    def add_worker(self):
        i = len(self.workers)
        self.workers.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", self.address, "--nworkers", "1",
             "--nthreads", "1", "--no-dashboard", "--no-nanny", "--host", HOST,
             "--local-directory", str(self.tmp / f"w{i}")],
            stdout=subprocess.DEVNULL, stderr=open(self.tmp / f"worker{i}.log", "w")))

    def client(self):
        from distributed import Client
        return Client(self.address, timeout=30, set_as_default=False)

    def wait_for_workers(self, n):
        with self.client() as c:
            c.wait_for_workers(n, timeout=120)

    def close(self):
        for w in self.workers:
            stop(w)
        stop(self.scheduler)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("dask"))
    yield c
    c.close()


@pytest.fixture(scope="module")
def long_reference(tmp_path_factory):
    """The LONG sweep run without interruption, in this process."""
    return run_sweep(store=tmp_path_factory.mktemp("long") / "s", workers=1, progress=False,
                     **LONG)


def numbers(rows):
    return [(r["task_id"], r["f"], r["ci_low"], r["ci_high"], r["n_valid"], r["dwell"])
            for r in rows]


def test_scheduler_gives_the_local_numbers(cluster, tmp_path):
    local = cli("sweep", *SMALL, "--store", str(tmp_path / "local"), "--workers", "2", "--json")
    assert local.returncode == 0, local.stderr
    remote = cli("sweep", *SMALL, "--store", str(tmp_path / "remote"), "--scheduler",
                 cluster.address, "--json")
    assert remote.returncode == 0, remote.stderr
    a, b = json.loads(local.stdout), json.loads(remote.stdout)
    assert len(a) == 6 and numbers(a) == numbers(b)
    for r in a:
        assert {"plant", "cases", "epsilon", "clock", "f", "ci_low", "ci_high", "dwell"} <= set(r)
    used = {e["worker"] for e in read_log(tmp_path / "remote") if e["event"] == "chunk"}
    assert used <= {w for w in _worker_addresses(cluster)} and len(used) >= 1


def _worker_addresses(cluster):
    with cluster.client() as c:
        return list(c.scheduler_info()["workers"])


def test_worker_killed_mid_sweep(cluster, long_reference, tmp_path):
    store = tmp_path / "s"
    sweep = subprocess.Popen(refsync_cmd("sweep", *LONG_FLAGS, "--store", str(store),
                                         "--scheduler", cluster.address, "--json"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with cluster.client() as c:
            ours = {w.pid: w for w in cluster.workers if w.poll() is None}
            by_address = {a: ours[pid] for a, pid in c.run(os.getpid).items() if pid in ours}
            assert len(by_address) == 2
            victim, deadline = None, time.time() + 120
            while victim is None and time.time() < deadline and sweep.poll() is None:
                for addr, keys in c.processing().items():
                    if addr in by_address and any(str(k).startswith("refsync-sweep")
                                                  for k in keys):
                        victim = by_address[addr]
                        break
                time.sleep(0.01)
            assert victim is not None and sweep.poll() is None, "no chunk was seen running"
            os.kill(victim.pid, signal.SIGKILL)   # a worker we started, by its pid
            victim.wait(30)
        out, err = sweep.communicate(timeout=240)
    finally:
        stop(sweep, signal.SIGKILL)
    assert sweep.returncode == 0, err
    assert numbers(json.loads(out)) == numbers(long_reference.to_list())
    cluster.add_worker()              # leave two workers for the tests that follow
    cluster.wait_for_workers(2)


def test_sweep_process_killed_and_rerun(long_reference, tmp_path):
    store = tmp_path / "s"
    chunks = store / "chunks"
    sweep = subprocess.Popen(refsync_cmd("sweep", *LONG_FLAGS, "--store", str(store),
                                         "--workers", "1"),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and sweep.poll() is None:
            if chunks.is_dir() and len(list(chunks.glob("*.done"))) >= 2:
                break
            time.sleep(0.01)
        assert sweep.poll() is None, "the sweep ended before it could be killed"
        os.kill(sweep.pid, signal.SIGKILL)
        sweep.wait(30)
    finally:
        stop(sweep, signal.SIGKILL)
    done = {p.stem: (p.stat().st_ino, p.stat().st_mtime_ns) for p in chunks.glob("*.done")}
    total = len(long_reference.tasks) * 2
    assert 2 <= len(done) < total
    again = cli("sweep", *LONG_FLAGS, "--store", str(store), "--workers", "1", "--json")
    assert again.returncode == 0, again.stderr
    assert numbers(json.loads(again.stdout)) == numbers(long_reference.to_list())
    # Finished chunks were not recomputed: markers unchanged, and the rerun's log lists only
    # the others.
    for name, stamp in done.items():
        p = chunks / f"{name}.done"
        assert (p.stat().st_ino, p.stat().st_mtime_ns) == stamp
    runs = [e["run"] for e in read_log(store) if e["event"] == "run-start"]
    rerun = [e["name"] for e in read_log(store) if e["event"] == "chunk" and e["run"] == runs[-1]]
    assert sorted(rerun + list(done)) == sorted(
        f"{t}__{a:08d}-{a + 1:08d}" for t in long_reference.tasks["task_id"] for a in range(2))


def test_scheduler_that_does_not_answer(tmp_path):
    port = free_port()   # nothing listens there
    p = cli("sweep", "--epsilon", "0", "--n", "2", "--t-end", "1e4", "--store",
            str(tmp_path / "s"), "--scheduler", f"tcp://{HOST}:{port}", "--connect-timeout", "2")
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "does not answer within 2 s" in p.stderr
    assert not (tmp_path / "s").exists()
