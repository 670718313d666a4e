"""The numba cache folder follows the kernels' sources (refsync/kernels/__init__.py): numba's
``cache=True`` checks only a function's own file, so a changed callee in another kernel file
must lead to another cache folder, or stale machine code would run."""
import os
import shutil
from pathlib import Path

import refsync.kernels as kernels


def test_cache_folder_changes_with_any_kernel_file(tmp_path):
    pkg = Path(kernels.__file__).parent
    copy = tmp_path / "kernels"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    same = kernels._numba_cache_dir(copy)
    assert same == kernels._numba_cache_dir(pkg)
    with open(copy / "flows.py", "a") as f:  # a callee's file, not the compiled loop's
        f.write("\n# changed\n")
    assert kernels._numba_cache_dir(copy) != same
    assert Path(kernels._numba_cache_dir(copy)).parent == Path(same).parent


def test_numba_uses_the_cache_folder():
    import numba
    assert os.environ["NUMBA_CACHE_DIR"]
    assert numba.config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]
