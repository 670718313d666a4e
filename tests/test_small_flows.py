"""The small-N kernel's own flow helpers (kernels/small.py) against kernels/flows.py and mpmath.

kernels/small.py evaluates the flows with the per-case reciprocals 1/k, 1/a, 1/(alpha - k)
and b/a precomputed, log1p as one log plus a rounding correction, a Halley step with one
division, and the slow frozen-pressure crossing only where a step needs it. These must be as
accurate as the flows.py functions they replace (which tests/test_flows.py checks against
expm and brentq): the same values to a few ulps, the same crossings (the same root to
rounding, inf where there is none), whatever the first guess.
"""
import math

import mpmath as mp
import numpy as np
import pytest

from refsync.kernels import flows as F
from refsync.kernels import small as SM
from test_flows import ALPHA, HUMP_OPEN, PAPER_OPEN, PHYS_OPEN, first_crossing, open_flow, \
    open_mpmath  # noqa: E402

mp.mp.dps = 60
ULP = 2.0 ** -52


def log1p_exact(u):
    return float(mp.log1p(mp.mpf(u)))


U_VALUES = [1e-300, -1e-300, 1e-20, -1e-20, 1e-17, 1.2e-16, -1.2e-16, 3e-9, -3e-9, 1e-3,
            -1e-3, 0.0035, -0.0035, 0.1, -0.3, 0.5, -0.5, 0.64, 1.0, -0.9, -0.999999, 1.5, 3.0,
            1e3, 1e15, 1e300]


@pytest.mark.parametrize("u", U_VALUES)
def test_fast_log1p_as_accurate_as_log1p(u):
    exact = log1p_exact(u)
    got = SM.fast_log1p(u)
    # within two ulps of the exact value, and no more than one ulp worse than libm's log1p
    assert abs(got - exact) <= 2 * ULP * abs(exact)
    assert abs(got - exact) <= abs(math.log1p(u) - exact) + ULP * abs(exact)


def test_fast_log1p_random_arguments():
    rng = np.random.default_rng(3)
    us = np.concatenate([10.0 ** rng.uniform(-18, 2, 400), -10.0 ** rng.uniform(-18, -1e-3, 400)])
    worst = max(abs(SM.fast_log1p(u) - log1p_exact(u)) / abs(log1p_exact(u)) for u in us)
    assert worst <= 2 * ULP


FLOWS = {"paper": PAPER_OPEN, "physical": PHYS_OPEN, "hump": HUMP_OPEN,
         # the paper preset with both valves open (Pinf twice as far), and after a closing
         "paper2": (4.9, 0.0007, -0.0506, 0.0244 - 0.1065, (0.0038 + 2.0) / ALPHA, -20.0),
         "paper-down": (2.0, 0.0007, -0.0506, 0.0244 - 0.1065, (0.0038 + 1.0) / ALPHA, 15.0)}
S_GRID = [0.0, 1e-300, 1e-12, 1e-6, 0.3, 1.0, 13.8, 50.0, 269.46, 1e4]


def inverses(k):
    return 1.0 / k, 1.0 / (ALPHA - k), abs(ALPHA - k) >= 0.5 * max(ALPHA, abs(k))


@pytest.mark.parametrize("name", sorted(FLOWS))
@pytest.mark.parametrize("s", S_GRID)
def test_open_eval_against_mpmath_and_open_state(name, s):
    T0, k, g, f, Pinf, dP = FLOWS[name]
    ik, ir, far = inverses(k)
    T, P = SM.open_eval(T0, k, g, f, Pinf, dP, ALPHA, ik, ir, far, s)
    T_ref, P_ref = F.open_state(T0, k, g, f, Pinf, dP, ALPHA, s)
    exact = open_mpmath(T0, k, g, f, Pinf, dP, s)
    # the terms of T reach |g Pinf + f| s and |g dP| / |alpha - k|: a few ulps of those
    scale = max(abs(T0), abs(g * Pinf + f) * min(s, 1.0 / k), abs(g * dP * ir), 1.0)
    assert abs(T - exact) <= 8 * ULP * scale
    assert abs(T - T_ref) <= 8 * ULP * scale
    assert abs(P - P_ref) <= 4 * ULP * max(abs(Pinf), abs(dP))


@pytest.mark.parametrize("a,b", [(0.0019, 0.0244), (0.0018731, 0.0243506), (1e-9, 0.0244)])
@pytest.mark.parametrize("T0", [0.0, 2.5, 4.999999999, -0.1])
@pytest.mark.parametrize("s", S_GRID)
def test_closed_temp_and_crossing(a, b, T0, s):
    exact = float(mp.mpf(T0) * mp.exp(-mp.mpf(a) * s)
                  + mp.mpf(b) * (-mp.expm1(-mp.mpf(a) * s)) / a)
    got = SM.closed_temp_inv(T0, a, b / a, s)
    # T0 + expm1(-a s) (T0 - b/a): a few ulps of its two terms (of T0 + b s where a s is small)
    scale = max(abs(T0), abs(math.expm1(-a * s) * (T0 - b / a)), 1.0)
    assert abs(got - exact) <= 4 * ULP * scale
    assert abs(got - F.temp_closed(T0, a, b, s)) <= 8 * ULP * scale
    for L in (5.0, 5.1, T0 + 1e-9, 13.0):
        ref = F.closed_cross_up(T0, a, b, L)
        got = SM.closed_cross_up_inv(T0, a, 1.0 / a, b / a, L)
        if math.isinf(ref):
            assert math.isinf(got)
        else:
            assert abs(got - ref) <= 1e-14 * max(1.0, ref)


@pytest.mark.parametrize("name", sorted(FLOWS))
@pytest.mark.parametrize("L", [0.0, -0.1, 0.1, 4.0, 6.0, -2000.0])
@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_frozen_cross_inv(name, L, direction):
    T0, k, g, f, Pinf, dP = FLOWS[name]
    ik, _, _ = inverses(k)
    for P in (Pinf, Pinf + dP, 0.5 * Pinf):
        ref = F.frozen_cross(T0, k, g * P + f, L, direction)
        got = SM.frozen_cross_inv(T0, k, ik, g * P + f, L, direction)
        if math.isinf(ref):
            assert math.isinf(got)
        else:
            assert abs(got - ref) <= 1e-14 * max(1.0, ref)


def lazy_cross(flow, L, direction, guess):
    """The small kernel's crossing as it calls it: the fast frozen flow's crossing (s_fast) as
    the lower bound, inf if even that never gets there, else halley_lazy from ``guess``."""
    T0, k, g, f, Pinf, dP = flow
    if direction * (T0 - L) >= 0.0:
        return 0.0
    ik, ir, far = inverses(k)
    forcings = (g * (Pinf + dP) + f, g * Pinf + f)
    fast, slow = (max(forcings), min(forcings)) if direction > 0 else (min(forcings),
                                                                       max(forcings))
    lo = SM.frozen_cross_inv(T0, k, ik, fast, L, direction)
    if math.isinf(lo):
        return math.inf
    return SM.halley_lazy(T0, k, g, f, Pinf, dP, ALPHA, L, direction, lo, slow, guess, ik, ir,
                          far)


CROSSINGS = [("paper", 0.0, -1), ("paper", -0.1, -1), ("physical", 0.0, -1),
             ("paper2", 0.0, -1), ("paper-down", -0.05, -1), ("paper-down", 3.0, 1),
             ("hump", 5.0, 1), ("hump", 1.0, -1), ("hump", 1e3, 1), ("paper", -1e4, -1),
             ("paper", 5.0, -1)]


@pytest.mark.parametrize("name,L,direction", CROSSINGS)
@pytest.mark.parametrize("offset", [0.0, 1e-6, -1e-6, 0.07, -0.07, 2.0, -2.0, 30.0, -30.0, 1e4,
                                    -math.inf])
def test_halley_lazy_finds_the_first_crossing_from_any_guess(name, L, direction, offset):
    """The same crossing as flows.open_cross (and the brentq reference) from guesses at, near,
    below, above and far beyond the root (past a second crossing of the hump), or none."""
    flow = FLOWS[name]
    T0, k, g, f, Pinf, dP = flow
    ref = F.open_cross(T0, k, g, f, Pinf, dP, ALPHA, L, direction, 0.0)
    base = ref if math.isfinite(ref) else 10.0
    got = lazy_cross(flow, L, direction, base + offset)
    if math.isinf(ref):
        assert math.isinf(got)
        assert math.isinf(first_crossing(*open_flow(flow), L, direction))
        return
    assert abs(got - ref) <= 1e-12 * max(1.0, ref)
    assert abs(got - first_crossing(*open_flow(flow), L, direction)) <= 1e-11 * max(1.0, ref)
    if got > 0.0:
        assert abs(F.temp_open(T0, k, g, f, Pinf, dP, ALPHA, got) - L) < 1e-12


def test_halley_lazy_random_states_of_the_paper_preset():
    """Random states of the paper preset's cooling phases (one or two valves open, any P on
    its way): the crossing equals flows.open_cross to rounding from the guesses the kernel
    makes (the crossing perturbed by up to a few seconds)."""
    rng = np.random.default_rng(7)
    k, g, f = 0.0007, -0.0506, 0.0244 - 0.1065
    worst = 0.0
    for _ in range(400):
        Pinf = (0.0038 + rng.integers(1, 3)) / ALPHA
        P0 = rng.uniform(0.06, 36.0)
        T0 = rng.uniform(0.5, 5.1)
        L = rng.uniform(-0.1, 0.1)
        flow = (T0, k, g, f, Pinf, P0 - Pinf)
        ref = F.open_cross(T0, k, g, f, Pinf, P0 - Pinf, ALPHA, L, -1, 0.0)
        got = lazy_cross(flow, L, -1, ref + rng.normal(0.0, 2.0))
        assert math.isfinite(ref)
        worst = max(worst, abs(got - ref) / max(1.0, ref))
    assert worst <= 1e-13
