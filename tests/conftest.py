import os

# Small dense LAPACK calls (scipy.linalg.expm in the reference simulators) run ~100x slower
# when OpenBLAS threads compete for a few busy cores; one thread is fastest at these sizes.
# Set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pytest

import refsync


@pytest.fixture(scope="session")
def paper():
    return refsync.preset("paper")


@pytest.fixture(scope="session")
def physical():
    return refsync.preset("physical")
