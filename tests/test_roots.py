"""refsync.analysis.roots.brentq takes scipy's iterates: the same float, bit for bit."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq as scipy_brentq

from refsync.analysis.roots import brentq
from refsync.errors import SimulationError

FUNCTIONS = [
    (lambda x: x ** 3 - 2 * x - 5, 2.0, 3.0),
    (lambda x: math.exp(x) - 10.0, 0.0, 5.0),
    (lambda x: math.cos(x) - x, 0.0, 1.0),
    (lambda x: math.tanh(50 * (x - 0.3)), -1.0, 1.0),  # steep
    (lambda x: (x - 1.0) ** 3, 0.0, 3.0),  # a triple root
    (lambda x: math.log(x), 0.5, 7.0),
    (lambda x: x, -1.0, 0.0),  # the root at an end
]


@pytest.mark.parametrize("k", range(len(FUNCTIONS)))
@pytest.mark.parametrize("tol", [(2e-12, 8.881784197001252e-16), (1e-14, 1e-15), (1e-6, 1e-6)])
def test_same_float_as_scipy(k, tol):
    f, a, b = FUNCTIONS[k]
    xtol, rtol = tol
    for lo, hi in ((a, b), (b, a)):
        try:
            expected = scipy_brentq(f, lo, hi, xtol=xtol, rtol=rtol)
        except RuntimeError:  # no convergence in 100 iterations (the triple root, tight)
            with pytest.raises(SimulationError, match="did not converge"):
                brentq(f, lo, hi, xtol=xtol, rtol=rtol)
            continue
        assert brentq(f, lo, hi, xtol=xtol, rtol=rtol) == expected


def test_same_float_as_scipy_on_random_cubics():
    rng = np.random.default_rng(12)
    for _ in range(200):
        c = rng.normal(size=4)
        f = lambda x, c=c: ((c[0] * x + c[1]) * x + c[2]) * x + c[3]  # noqa: E731
        a, b = sorted(rng.uniform(-5, 5, size=2))
        if f(a) * f(b) >= 0:
            continue
        assert brentq(f, a, b, xtol=1e-14, rtol=1e-15) == \
            scipy_brentq(f, a, b, xtol=1e-14, rtol=1e-15)


def test_bad_bracket_and_no_convergence():
    with pytest.raises(ValueError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(SimulationError, match="did not converge in 2"):
        brentq(lambda x: math.cos(x) - x, 0.0, 1.0, xtol=1e-15, rtol=1e-15, maxiter=2)
