"""refsync.analysis.t_quantile: scipy's Student-t quantiles, kept in a file between processes.
The values are scipy's bit for bit; a warm file spares a process the import of
scipy.special; a file that is corrupt, from another scipy, or cannot be written changes
nothing but the time."""
import json
import os
import subprocess
import sys

import pytest
from scipy.special import stdtrit

import refsync.analysis.t_quantile as TQ


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("REFSYNC_T_CACHE", raising=False)
    monkeypatch.setattr(TQ, "_memory", {})
    monkeypatch.setattr(TQ, "_file", None)
    return tmp_path


def _forget(monkeypatch):
    """A new process's state: nothing in memory, the file not read yet."""
    monkeypatch.setattr(TQ, "_memory", {})
    monkeypatch.setattr(TQ, "_file", None)


CASES = [(1, 0.975), (2, 0.975), (9, 0.95), (99, 0.975), (2999, 0.975), (8999, 0.995),
         (1e6, 0.975), (4, 0.5), (30, 0.025)]


def test_the_values_are_scipys_bit_for_bit_cold_and_warm(fresh, monkeypatch):
    for df, p in CASES:
        assert TQ.t_quantile(df, p) == stdtrit(df, p)
    _forget(monkeypatch)
    for df, p in CASES:  # from the file now
        assert TQ.t_quantile(df, p) == stdtrit(df, p)
    data = json.loads((fresh / "refsync" / TQ.FILE_NAME).read_text())
    import scipy
    assert list(data) == [scipy.__version__] and len(data[scipy.__version__]) == len(CASES)


PROBE = ("import sys; from refsync.analysis.t_quantile import t_quantile; "
         "print(repr(t_quantile(99, 0.975)), 'scipy.special' in sys.modules)")


def _probe(env) -> tuple[str, bool]:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True, env=env).stdout.split()
    return out[0], out[1] == "True"


def test_a_warm_file_spares_the_import_of_scipy_special(tmp_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path))
    env.pop("REFSYNC_T_CACHE", None)
    first, imported_first = _probe(env)
    second, imported_second = _probe(env)
    off, imported_off = _probe(dict(env, REFSYNC_T_CACHE="0"))
    assert first == second == off == repr(float(stdtrit(99, 0.975)))
    assert imported_first and not imported_second and imported_off


def test_a_corrupt_file_or_another_scipys_entries_are_not_used(fresh, monkeypatch):
    path = fresh / "refsync" / TQ.FILE_NAME
    path.parent.mkdir(parents=True)
    path.write_text("{not json")
    assert TQ.t_quantile(99, 0.975) == stdtrit(99, 0.975)
    assert json.loads(path.read_text())  # rewritten, readable
    _forget(monkeypatch)
    path.write_text(json.dumps({"0.0.0": {TQ._key(99, 0.975): 5.0}}))
    assert TQ.t_quantile(99, 0.975) == stdtrit(99, 0.975)


def test_a_wrong_value_in_the_file_would_be_returned(fresh, monkeypatch):
    # the file is trusted for its own scipy: the test above has power only if this holds
    import scipy
    path = fresh / "refsync" / TQ.FILE_NAME
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({scipy.__version__: {TQ._key(99, 0.975): 5.0}}))
    assert TQ.t_quantile(99, 0.975) == 5.0


def test_an_unwritable_cache_folder_changes_nothing(fresh, monkeypatch):
    blocker = fresh / "refsync"
    blocker.write_text("a file where the folder should be")
    assert TQ.t_quantile(9, 0.95) == stdtrit(9, 0.95)
    assert blocker.is_file()


def test_scipy_version_without_scipy_or_metadata():
    # from scipy's version.py, imported neither scipy nor importlib.metadata; the same string
    # importlib.metadata gives
    import json
    import subprocess
    import sys
    code = ("import json, sys\nfrom refsync.analysis.t_quantile import _scipy_version\n"
            "v = _scipy_version()\n"
            "mods = [m in sys.modules for m in ('scipy', 'importlib.metadata')]\n"
            "import importlib.metadata\n"
            "print(json.dumps([v, importlib.metadata.version('scipy'), mods]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    version, expect, mods = json.loads(p.stdout.strip().splitlines()[-1])
    assert version == expect and mods == [False, False]
