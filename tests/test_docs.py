"""The documentation: every example executes as a notebook, and the site builds strictly.

The examples (jupytext percent scripts, examples/*.py) are executed as notebooks, as the site
build does (a local Dask cluster's spawned workers cannot re-import a script's __main__, a
notebook has none). The build check then runs ``mkdocs build --strict`` with the examples'
execution switched off (REFSYNC_DOCS_EXECUTE=false): they ran here already; a broken link,
a missing page or an API docstring mkdocstrings cannot render fails it.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def test_there_are_the_five_examples():
    assert {p.stem for p in EXAMPLES} >= {"quickstart", "figure4", "clocks", "sweep_dask",
                                          "heterogeneous_store"}


def _kernel_env():
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("MPLBACKEND", None)  # the kernel's inline backend shows the figures
    return env


@pytest.mark.timeout(600)
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_executes_as_a_notebook(path, tmp_path, monkeypatch):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    for key, value in _kernel_env().items():
        monkeypatch.setenv(key, value)
    nb = jupytext.read(path)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError on the first failing cell
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.get("execution_count") for c in code)
    images = sum(1 for c in code for o in c.get("outputs", [])
                 if "image/png" in o.get("data", {}))
    assert images >= 1, f"{path.name} shows no figure"


@pytest.mark.timeout(600)
def test_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    site = tmp_path / "site"
    env = _kernel_env() | {"REFSYNC_DOCS_EXECUTE": "false", "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(site)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    for page in ("index.html", "api/index.html", "examples/figure4/index.html",
                 "reproduction/index.html"):
        assert (site / page).is_file(), page
    api = (site / "api" / "analysis" / "index.html").read_text()
    assert "estimate_prevalence" in api and "find_orbit" in api
    # The site's pages link the examples' sources, so a reader can download them.
    assert (site / "examples" / "quickstart" / "quickstart.py").is_file()
