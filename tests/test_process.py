"""refsync.process: freed blocks are reused, not page-faulted in anew (fresh processes: the
thresholds are process-wide), and the collector runs less often."""
import subprocess
import sys

import pytest

# Five 4 MB arrays allocated and freed ten times over; the page faults of the ten rounds.
ROUNDS = """
import resource, sys
import numpy as np
if sys.argv[1] == "tuned":
    from refsync.process import keep_freed_memory
    assert keep_freed_memory()
def rounds(k):
    for _ in range(k):
        arrays = [np.ones(500_000) for _ in range(5)]
        del arrays
rounds(1)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
rounds(10)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", ROUNDS, mode], capture_output=True, text=True,
                         check=True)
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux")
def test_freed_blocks_are_reused():
    # 10 rounds x 20 MB = 50,000 pages: the default hands the blocks back (a fault per page
    # on each round), the raised thresholds reuse them
    default, tuned = _faults("default"), _faults("tuned")
    assert default > 10_000
    assert tuned < 500


def test_the_command_sets_them(monkeypatch):
    import refsync.process as process
    from refsync.cli.main import main
    calls = []
    monkeypatch.setattr(process, "tune", lambda: calls.append(1))
    with pytest.raises(SystemExit):
        main(["--version"])
    assert calls == [1]


def test_collect_less_raises_the_thresholds():
    import gc

    from refsync.process import GC_THRESHOLD, collect_less
    before = gc.get_threshold()
    try:
        gc.set_threshold(700, 10, 10)  # Python's defaults (a CLI test may have tuned already)
        collect_less()
        assert gc.get_threshold() == GC_THRESHOLD and GC_THRESHOLD[0] > 700
    finally:
        gc.set_threshold(*before)


@pytest.mark.parametrize("value", ["yes", "2", "off"])
def test_a_wrong_numba_import_switch_is_one_line_exit_2(value):
    import os
    from refsync.process import NUMBA_LEAN_IMPORT
    env = dict(os.environ, **{NUMBA_LEAN_IMPORT: value})
    p = subprocess.run([sys.executable, "-m", "refsync.cli.main", "orbit", "--preset", "paper"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and NUMBA_LEAN_IMPORT in lines[0] and repr(value) in lines[0]
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("value", ["0", "1", ""])
def test_the_numba_import_switch_values_run(value):
    import os
    from refsync.process import NUMBA_LEAN_IMPORT
    env = dict(os.environ, **{NUMBA_LEAN_IMPORT: value})
    p = subprocess.run([sys.executable, "-m", "refsync.cli.main", "orbit", "--preset", "paper"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
