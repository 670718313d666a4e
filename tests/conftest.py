import numpy as np
import pytest

import refsync


@pytest.fixture(scope="session")
def paper():
    return refsync.preset("paper")


@pytest.fixture(scope="session")
def physical():
    return refsync.preset("physical")
