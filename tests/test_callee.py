"""Helpers compiled without the CPython wrapper (refsync.kernels.callee): compiled callers call
them directly, a call from Python runs a twin with the wrapper (numba would crash), and the
two give the same numbers."""
import math

import numpy as np
from numba import njit
from numba.core.registry import CPUDispatcher

from refsync.kernels import callee as C
from refsync.kernels import flows, small


def test_a_helper_has_no_python_wrapper_and_python_calls_its_twin():
    @C.callee(forceinline=True)
    def twice_plus(x, y):
        return 2.0 * x + y

    @njit
    def caller(x):
        return twice_plus(x, 1.0)

    assert isinstance(twice_plus, C.Callee) and isinstance(twice_plus, CPUDispatcher)
    assert twice_plus.targetoptions["no_cpython_wrapper"]
    assert caller(3.0) == 7.0
    assert twice_plus(3.0, 1.0) == 7.0  # from Python: the twin, not a crash
    twin = twice_plus._python_twin
    assert not twin.targetoptions.get("no_cpython_wrapper")
    assert twin.targetoptions["forceinline"]  # the other options carried over
    assert twin._cache.__class__.__name__ == "NullCache"  # never cached


def test_kernel_helpers_called_from_python_match_the_compiled_callers():
    # open_state through the kernel-side flow (small.open_eval with far = False calls it) and
    # from Python: the same closed form, bit for bit.
    args = (-1.5, 0.05, -0.02, 0.03, 1.2, 0.4, 0.01)
    s = 17.0

    @njit
    def via_kernel(s):
        return flows.open_state(*args, s)

    assert isinstance(flows.open_state, C.Callee)
    assert via_kernel(s) == flows.open_state(*args, s)
    k = args[1]
    alpha = args[-1]
    T, P = small.open_eval(args[0], k, args[2], args[3], args[4], args[5], alpha, 1.0 / k,
                           1.0 / (alpha - k), True, s)
    T_ref, P_ref = flows.open_state(*args, s)
    assert math.isclose(T, T_ref, rel_tol=1e-13) and math.isclose(P, P_ref, rel_tol=1e-13)
    assert np.isfinite(T) and np.isfinite(P)
