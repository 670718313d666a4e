"""Cache loads without numba's registry refresh (refsync/kernels/cache_load.py).

Each check runs fresh Python processes (the refresh happens once per process): the first
compiles a function into a cache folder of the test's own, the next loads it."""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from refsync.kernels import cache_load

MODULE = '''
import numba
import numpy as np


@numba.njit(cache=True)
def allocate(n):
    # allocates: the loaded machine code calls numba's runtime (NRT)
    out = np.zeros(n)
    for i in range(n):
        out[i] = 0.5 * i
    return out
'''

SCRIPT = '''
import json, sys
import refsync.kernels
from refsync.kernels import cache_load
import numba, numpy as np
import cached_mod
values = cached_mod.allocate(5).tolist()
hits = sum(cached_mod.allocate.stats.cache_hits.values())
linalg_after_load = "scipy.linalg" in sys.modules


@numba.njit
def compiled_after(a):  # lowering that the refresh brings: np.sort, np.linalg.norm (BLAS)
    return np.linalg.norm(a) + np.sort(a)[-1]


later = float(compiled_after(np.asarray(values)))
print(json.dumps({"installed": cache_load.installed(), "hits": hits, "values": values,
                  "linalg_after_load": linalg_after_load, "later": later}))
'''


def _json_of(script: str, env: dict, switch: str, value: str | None, cwd=None,
             timeout: float = 300):
    """Run ``script`` in a fresh Python with ``env``, ``switch`` set to ``value`` (removed
    where None); the JSON of its last line."""
    env = dict(env)
    env.pop(switch, None)
    if value is not None:
        env[switch] = value
    p = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                       text=True, cwd=cwd, timeout=timeout)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _run(tmp_path, opt_out=False):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    return _json_of(SCRIPT, env, cache_load.OPT_OUT, "1" if opt_out else None, tmp_path)


@pytest.fixture
def cached_module(tmp_path):
    (tmp_path / "cached_mod.py").write_text(textwrap.dedent(MODULE))
    first = _run(tmp_path)  # compiles and writes the cache
    assert first["hits"] == 0
    return tmp_path


def test_a_load_skips_the_refresh_and_runs(cached_module):
    out = _run(cached_module)
    assert out["installed"] and out["hits"] == 1  # loaded from the cache, not compiled
    assert out["values"] == [0.0, 0.5, 1.0, 1.5, 2.0]  # NRT allocated the array
    assert not out["linalg_after_load"]  # the refresh (numba.np.linalg -> scipy.linalg) skipped
    # a compilation after the load refreshes the registries itself
    assert out["later"] == pytest.approx(float(np.linalg.norm(out["values"])) + 2.0)


def test_opt_out_keeps_numbas_refresh(cached_module):
    out = _run(cached_module, opt_out=True)
    assert not out["installed"] and out["hits"] == 1
    assert out["linalg_after_load"]  # numba's own load imported its registries
    assert out["values"] == [0.0, 0.5, 1.0, 1.5, 2.0]


KERNEL_SCRIPT = '''
import json, sys
import numpy as np
import refsync
from refsync.kernels import cache_load, small
from refsync.noise.thickening import NoiseSpec
res = refsync.simulate(refsync.preset("paper"), 5e3, [0.0, 1.0, 15.0],
                       noise=NoiseSpec(epsilon=0.1), n=2, seed=3, progress=False)
ev = res.events
print(json.dumps({"installed": cache_load.installed(),
                  "hits": sum(small.run_one_small.stats.cache_hits.values()),
                  "t": np.asarray(ev["t"], float).tolist(),
                  "T_1": np.asarray(ev["T_1"], float).tolist()}))
'''


def _kernel_run(opt_out):
    return _json_of(KERNEL_SCRIPT, os.environ, cache_load.OPT_OUT, "1" if opt_out else None,
                    timeout=600)


def test_refsync_events_are_the_same_either_way():
    """numba's own load (which also fills the cache where it is empty), then the fast one:
    the same events to the bit."""
    slow = _kernel_run(opt_out=True)
    fast = _kernel_run(opt_out=False)
    assert fast["installed"] and not slow["installed"]
    assert fast["hits"] >= 1  # the fast path loaded the kernel
    assert len(fast["t"]) > 10
    assert fast["t"] == slow["t"] and fast["T_1"] == slow["T_1"]


def test_version_guard():
    assert cache_load._version("0.68.1") == (0, 68)
    assert cache_load._version("0.70.0rc1") == (0, 70)
    lo, hi = cache_load.CHECKED_NUMBA
    assert not lo <= cache_load._version("0.70.0") < hi


# -- numba's extension scan ---------------------------------------------------------------
EXT_SCRIPT = '''
import json, os
import refsync.kernels
import numba
from numba.core import entrypoints
marked = entrypoints._already_initialized


@numba.njit
def first(x):  # numba's first compilation: it runs its extensions' init here
    return x + 1


first(1)
print(json.dumps({"marked_before": marked, "ext_ran": os.path.exists(os.environ["EXT_MARK"])}))
'''


def _ext_run(tmp_path, with_extension: bool, opt_out=False):
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    if with_extension:  # a distribution that declares a numba extension, as pip installs one
        (site / "fakeext.py").write_text(
            "import os\n\ndef init():\n    open(os.environ['EXT_MARK'], 'w').close()\n")
        info = site / "fakeext-0.1.dist-info"
        info.mkdir(exist_ok=True)
        (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeext\nVersion: 0.1\n")
        (info / "entry_points.txt").write_text("[numba_extensions]\ninit = fakeext:init\n")
    env = dict(os.environ, EXT_MARK=str(tmp_path / "ran"),
               PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    return _json_of(EXT_SCRIPT, env, cache_load.OPT_OUT, "1" if opt_out else None, tmp_path)


def test_no_declared_extension_skips_numbas_scan(tmp_path):
    if cache_load.numba_extension_declared() is not False:
        pytest.skip("this environment declares a numba extension or hides its distributions")
    assert _ext_run(tmp_path, False) == {"marked_before": True, "ext_ran": False}
    assert _ext_run(tmp_path, False, opt_out=True) == {"marked_before": False, "ext_ran": False}


def test_a_declared_extension_is_initialized_by_numba(tmp_path):
    assert _ext_run(tmp_path, True) == {"marked_before": False, "ext_ran": True}


def test_the_scan_finds_the_declaration(tmp_path, monkeypatch):
    from importlib.machinery import PathFinder
    info = tmp_path / "x-1.dist-info"
    info.mkdir()
    monkeypatch.setattr(sys, "path", [str(tmp_path)])
    # only the standard finder of distributions (other tests of a session may add theirs)
    monkeypatch.setattr(sys, "meta_path", [PathFinder])
    assert cache_load.numba_extension_declared() is False
    (info / "entry_points.txt").write_text("[console_scripts]\nx = x:main\n")
    assert cache_load.numba_extension_declared() is False
    (info / "entry_points.txt").write_text("[numba_extensions]\ninit = x:init\n")
    assert cache_load.numba_extension_declared() is True
    (tmp_path / "lib.zip").write_bytes(b"PK")
    monkeypatch.setattr(sys, "path", [str(tmp_path / "lib.zip"), str(tmp_path)])
    assert cache_load.numba_extension_declared() is None  # a zip file: cannot tell

    class Finder:  # an import hook that finds distributions of its own: cannot tell
        def find_distributions(self, context=None):
            return iter(())
    monkeypatch.setattr(sys, "path", [str(tmp_path)])
    monkeypatch.setattr(sys, "meta_path", [Finder(), PathFinder])
    assert cache_load.numba_extension_declared() is None


# -- numba's import without scipy, yaml and importlib.metadata -----------------------------
LEAN_SCRIPT = '''
import json, sys, types
import refsync.kernels
import numba
absent = {name: name in sys.modules for name in ("scipy", "yaml", "importlib.metadata")}


@numba.njit
def twice(x):
    return 2 * x


import importlib.metadata, scipy, yaml  # the real modules, for everyone, from now on
real = all(type(m) is types.ModuleType for m in (importlib.metadata, scipy, yaml))
print(json.dumps({"imported": absent, "real": real, "twice": twice(21),
                  "numpy": importlib.metadata.version("numpy") == __import__("numpy").__version__,
                  "yaml": yaml.safe_load("a: 1"), "boundscheck": numba.config.BOUNDSCHECK}))
'''


def _lean_run(cwd, lean=True):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_BOUNDSCHECK"}
    return _json_of(LEAN_SCRIPT, env, cache_load.LEAN_OPT_OUT, None if lean else "0", cwd)


def test_numba_imports_without_scipy_yaml_and_metadata(tmp_path):
    out = _lean_run(tmp_path)
    assert out["imported"] == {"scipy": False, "yaml": False, "importlib.metadata": False}
    assert out["real"] and out["twice"] == 42 and out["numpy"] and out["yaml"] == {"a": 1}
    plain = _lean_run(tmp_path, lean=False)  # the opt-out: numba's import as it is
    assert plain["imported"] == {"scipy": True, "yaml": True, "importlib.metadata": True}


def test_a_numba_config_file_is_still_read(tmp_path):
    # numba reads .numba_config.yaml from the working folder with yaml: the lazy module
    # loads there
    (tmp_path / ".numba_config.yaml").write_text("boundscheck: 1\n")
    assert _lean_run(tmp_path)["boundscheck"] == 1
    (tmp_path / ".numba_config.yaml").unlink()
    assert not _lean_run(tmp_path)["boundscheck"]


def test_the_lean_finder_is_for_its_thread_only():
    import importlib.util
    import threading
    mine = cache_load._LeanNumbaFinder(threading.get_ident())
    with pytest.raises(ModuleNotFoundError):
        mine.find_spec("scipy")
    spec = mine.find_spec("yaml")
    assert isinstance(spec.loader, importlib.util.LazyLoader)
    assert mine.find_spec("json") is None
    other = cache_load._LeanNumbaFinder(threading.get_ident() + 1)
    assert other.find_spec("scipy") is None and other.find_spec("yaml") is None
