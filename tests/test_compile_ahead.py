"""A first simulate compiles its kernel's costliest non-inlined callees in a forked child
(refsync.kernels.ahead): the signatures compiled ahead are the kernel's (else the child's
work would be lost), and the child is started only where the kernel is not cached and is
reaped by the call."""
import os
import subprocess
import sys
import textwrap

import pytest

from test_cold_start import COMPILES

SRC = os.path.join(os.path.dirname(__file__), os.pardir, "src")
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks (Linux)")


def run_python(code, env_extra, timeout=900):
    env = dict(os.environ, PYTHONPATH=os.path.abspath(SRC), **env_extra)
    return subprocess.run([sys.executable, "-c", COMPILES + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=timeout, env=env)


def test_the_time_clock_kernel_loads_the_callees_compiled_ahead(tmp_path):
    # In one process (no fork): what the child compiles, then the kernel; the kernel's compile
    # must not compile them again (a signature drift would).
    p = run_python("""
        import refsync
        from refsync import simulation
        from refsync.analysis.sync import spread_start
        from refsync.kernels import ahead, hazard

        ahead.compile_callees("small_clock")
        plant = refsync.preset("paper")
        with compiles() as names:
            simulation.simulate(plant, 50.0, [spread_start(plant)],
                                noise=refsync.NoiseSpec(0.1, clock="time"), n=2, seed=1,
                                threads=1, progress=False)
        assert "run_one_small_clock" in names, names
        assert "hazard_represent" not in names and "window_end" not in names, names
        assert ahead.cached(hazard.hazard_represent) and ahead.cached(hazard.window_end)
        print("ok")
    """, {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "REFSYNC_COMPILE_AHEAD": "0"})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


@linux_only
def test_a_first_simulate_forks_the_child_and_reaps_it(tmp_path):
    p = run_python("""
        import os
        import refsync
        from refsync import simulation
        from refsync.analysis.sync import spread_start
        from refsync.kernels import ahead, flows
        from refsync.kernels import small as SK

        forks = []
        real_fork = os.fork
        os.fork = lambda: forks.append(1) or real_fork()
        plant = refsync.preset("paper")
        run = lambda: simulation.simulate(plant, 200.0, [spread_start(plant)],
                                          noise=refsync.NoiseSpec(0.1), n=2, seed=1,
                                          threads=1, progress=False)
        first = run()
        assert forks == [1], forks  # the kernel was not cached: a child compiled ahead
        try:
            os.waitpid(-1, os.WNOHANG)
            raise AssertionError("a child is left")
        except ChildProcessError:
            pass  # reaped
        assert ahead.cached(flows.open_cross) and ahead.cached(SK.run_one_small)
        second = run()
        assert forks == [1], forks  # cached now: no child
        assert first.events.equals(second.events)
        assert not ahead.start("small", SK.run_one_small).active
        print("ok")
    """, {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "REFSYNC_COMPILE_AHEAD": "1"})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


def test_the_small_kernel_loads_every_callee_compiled_ahead(tmp_path):
    # The distance clock's list (open_cross, halley_bracketed, the samples, the event record,
    # the noise draw): written by hand, so a signature that drifts from the kernel's call would
    # compile that callee twice; a sampled, recorded run calls them all.
    p = run_python("""
        import refsync
        from refsync import simulation
        from refsync.analysis.sync import spread_start
        from refsync.kernels import ahead

        ahead.compile_callees("small")
        listed = [d for d, _ in ahead._callees("small")]
        assert all(d.signatures for d in listed)
        plant = refsync.preset("paper")
        with compiles() as names:
            simulation.simulate(plant, 300.0, [spread_start(plant)],
                                noise=refsync.NoiseSpec(0.1), n=2, seed=1, threads=1,
                                sample_dt=0.5, progress=False)
        assert "run_one_small" in names, names
        again = [d.py_func.__name__ for d in listed if d.py_func.__qualname__ in names]
        assert not again, again
        assert all(len(d.signatures) == 1 for d in listed), [d.signatures for d in listed]
        print("ok")
    """, {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "REFSYNC_COMPILE_AHEAD": "0"})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr
