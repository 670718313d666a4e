"""The cold start of refsync reproduce (refsync.analysis.cold_start): a forked child compiles
kernels into numba's cache for this process, and what is compiled ahead has the argument
types of the real run (else the run would compile again)."""
import os
import subprocess
import sys
import textwrap

import pytest

from refsync.analysis import cold_start as C

SRC = os.path.join(os.path.dirname(__file__), os.pardir, "src")


# Prepended to the code of run_python: ``with compiles() as names:`` lists the functions numba
# compiles inside the block (numba's numba:compile events).
COMPILES = """
import contextlib as _contextlib
from numba.core import event as _event


@_contextlib.contextmanager
def compiles():
    names = []

    class Seen(_event.Listener):
        def on_start(self, ev):
            names.append(ev.data["dispatcher"].py_func.__qualname__)

        def on_end(self, ev):
            pass

    with _event.install_listener("numba:compile", Seen()):
        yield names
"""


def run_python(code, env_extra=None, timeout=600):
    env = dict(os.environ, PYTHONPATH=os.path.abspath(SRC), **(env_extra or {}))
    return subprocess.run([sys.executable, "-c", COMPILES + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the overlap forks (Linux)")
def test_forked_child_compiles_into_the_cache_this_process_loads(tmp_path):
    # An empty cache: the child compiles dense_kernel, the parent then loads it (a cache hit,
    # no compilation here) and gets the closed-form pressure.
    p = run_python("""
        import math
        import numpy as np
        from refsync.analysis import cold_start as C
        from refsync.kernels.intensity import dense_kernel
        from refsync.kernels.layout import case_table, manifold_array
        import refsync

        plant = refsync.preset("paper")
        cases, manifold = case_table(plant), manifold_array(plant)
        X0 = np.array([1.0, 2.0, 10.0])
        V = np.array([1, 0], dtype=np.int8)
        times = np.linspace(0.0, 50.0, 6)

        def evaluate():
            out = np.empty((times.size, 3))
            dense_kernel(0.0, 50.0, X0, V, cases, manifold, times, out)
            return out

        assert not C.cached(dense_kernel)
        child = C.fork_compile(evaluate)
        assert child.active
        child.wait()
        assert child.status == 0 and C.cached(dense_kernel)
        with compiles() as compiled:
            out = evaluate()
        assert compiled == [] and dense_kernel.stats.cache_hits, (compiled, dense_kernel.stats)
        Pinf = (plant.beta + plant.cases[0].m) / plant.alpha
        P = Pinf + (10.0 - Pinf) * np.exp(-plant.alpha * times)
        assert np.allclose(out[:, 2], P, rtol=1e-14, atol=0)
        print("ok")
    """, {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), C.ENV_SWITCH: "1"})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


def test_no_child_when_switched_off_or_threaded(monkeypatch):
    monkeypatch.setenv(C.ENV_SWITCH, "0")
    child = C.fork_compile(lambda: None)
    assert not child.active
    child.wait()  # nothing to wait for
    monkeypatch.setenv(C.ENV_SWITCH, "1")  # whatever the load
    import threading
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        assert not C.fork_compile(lambda: None).active  # never fork a threaded process
    finally:
        stop.set()
        worker.join()


def test_compiled_ahead_are_the_signatures_reproduce_runs():
    # In a fresh process: compile ahead (here, not forked), then the reproduction itself; no
    # kernel may gain a signature (a new one would be compiled on the critical path).
    p = run_python("""
        import importlib, pkgutil
        from numba.core.registry import CPUDispatcher
        import refsync, refsync.kernels
        from refsync.analysis import cold_start as C
        from refsync.analysis.reproduction import ReproductionConfig, reproduce_figure4

        def signatures():
            out = {}
            for m in pkgutil.iter_modules(refsync.kernels.__path__):
                mod = importlib.import_module("refsync.kernels." + m.name)
                for name, obj in vars(mod).items():
                    if isinstance(obj, CPUDispatcher):
                        out[m.name + "." + name] = set(obj.signatures)
            return out

        plant = refsync.preset("paper")
        cfg = ReproductionConfig.make(quick=True, n=2, t_intensity=2e4, t_end=2.2e4,
                                      prevalence_n=2, prevalence_t_end=1e4, threads=1)
        C.compile_here(plant)
        C.compile_child(plant, refsync.NoiseSpec(epsilon=cfg.epsilon, clock=cfg.clock))
        ahead = signatures()
        for name in ("small.run_one_small", "intensity.exact_intensity_kernel",
                     "intensity.samples_intensity_kernel", "intensity.dense_kernel"):
            assert ahead[name], name
        reproduce_figure4(cfg)
        after = signatures()
        new = {k: after[k] - ahead.get(k, set()) for k in after if after[k] - ahead.get(k, set())}
        assert not new, new
        print("ok")
    """, {C.ENV_SWITCH: "0"})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the overlap forks (Linux)")
def test_the_child_loads_the_crossing_fallback_compiled_here(tmp_path):
    # An empty cache: compile_crossing_fallback (in another process, as in the overlap) uses
    # the signature the simulation kernel calls open_cross with, so compiling the simulation
    # here loads it from the cache instead of compiling it again (else the split would only
    # add work).
    p = run_python("""
        import refsync
        from refsync.analysis import cold_start as C
        from refsync.kernels import flows

        other = C.fork_compile(C.compile_crossing_fallback)
        assert other.active
        other.wait()
        assert other.status == 0 and C.cached(flows.open_cross) and not flows.open_cross.signatures
        with compiles() as compiled:
            C.compile_child(refsync.preset("paper"), refsync.NoiseSpec(epsilon=0.1))
        assert "run_one_small" in compiled, compiled
        assert "open_cross" not in compiled and "_open_cross_search" not in compiled, compiled
        assert "halley_bracketed" not in compiled, compiled
        assert flows.open_cross.stats.cache_hits, flows.open_cross.stats
        print("ok")
    """, {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), C.ENV_SWITCH: "1"})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the overlap forks (Linux)")
def test_claims_give_each_shared_unit_to_one_process(tmp_path):
    p = run_python(f"""
        from refsync.analysis import cold_start as C
        names = [f"unit{{i}}" for i in range(40)]
        claims = C.Claims(names)
        record = {str(tmp_path / "child.txt")!r}

        def take_all():
            with open(record, "w") as f:
                f.write("\\n".join(n for n in names if claims.take(n)))

        child = C.fork_compile(take_all)
        assert child.active
        mine = [n for n in reversed(names) if claims.take(n)]
        child.wait()
        assert child.succeeded
        theirs = open(record).read().split()
        assert sorted(mine + theirs) == sorted(names)  # every unit once, by one process or the other
        assert not [n for n in names if claims.take(n)]  # all taken now
        print("ok", len(mine), len(theirs))
    """, {C.ENV_SWITCH: "1"})
    assert p.returncode == 0 and p.stdout.startswith("ok"), p.stderr
