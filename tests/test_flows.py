"""The kernel's closed-form flows and level crossings against independent references.

References: the matrix exponential of the augmented matrix (``refsync.hybrid.AffineMode``,
i.e. scipy.linalg.expm) and, where expm itself loses digits (nearly equal rates k ~ alpha,
where it is off by up to 3e-6 relative), 60-digit mpmath evaluations of the same formulas.
Crossings: a fine scan of the expm solution for the first sign change, refined by brentq.
"""
import math

import mpmath as mp
import numpy as np
import pytest
from scipy.optimize import brentq

from refsync.hybrid import AffineMode
from refsync.kernels import flows as F

mp.mp.dps = 60
ALPHA = 0.056

# (T0, k, g, f, Pinf, dP): open-valve flows. Paper and physical presets at cut-in, and a
# synthetic flow that first warms and then cools (one interior maximum).
PAPER_OPEN = (5.0, 0.0007, -0.0506, 0.0244 - 0.1065, (0.0038 + 2.0) / ALPHA,
              0.0679 - (0.0038 + 2.0) / ALPHA)
PHYS_OPEN = (5.0, 0.0068681, -0.0505969, 0.0243506 - 0.1064857, (0.0038261 + 0.0869565) / ALPHA,
             0.0683 - (0.0038261 + 0.0869565) / ALPHA)
HUMP_OPEN = (2.0, 0.01, -0.05, 0.2, 10.0, -9.9)


def open_mode(k, g, f, Pinf):
    """dT/dt = -k T + g P + f, dP/dt = -alpha (P - Pinf) as an affine mode on (T, P)."""
    return AffineMode([[-k, g], [0.0, -ALPHA]], [f, ALPHA * Pinf])


def open_expm(T0, k, g, f, Pinf, dP, s):
    return open_mode(k, g, f, Pinf).flow([T0, Pinf + dP], s)


def open_mpmath(T0, k, g, f, Pinf, dP, s):
    T0, k, g, f, Pinf, dP, al, s = (mp.mpf(x) for x in (T0, k, g, f, Pinf, dP, ALPHA, s))
    ph = s if k == 0 else -mp.expm1(-k * s) / k
    ps = s * mp.exp(-k * s) if k == al else (mp.exp(-al * s) - mp.exp(-k * s)) / (k - al)
    return float(T0 * mp.exp(-k * s) + (g * Pinf + f) * ph + g * dP * ps)


def close(x, ref, rtol):
    return abs(x - ref) <= rtol * max(1.0, abs(ref))


S_VALUES = [0.0, 1e-300, 1e-12, 1e-6, 1.0, 269.46, 1e4, 1e7, 1e12]


@pytest.mark.parametrize("r,s", [(r, s) for r in (0.0, 1e-300, 1e-20, 1e-9, 0.0007, 0.056, 1.0)
                                 for s in S_VALUES] +
                         [(-0.01, s) for s in (1e-12, 1.0, 269.46)])  # negative r: growth
def test_phi_against_expm(r, s):
    ref = AffineMode([[-r]], [1.0]).flow([0.0], s)[0]  # (1 - exp(-r s)) / r
    exact = float(s if r == 0 else -mp.expm1(-mp.mpf(r) * s) / r)
    assert math.isclose(F.phi(r, s), exact, rel_tol=1e-14, abs_tol=1e-300)
    assert math.isclose(F.phi(r, s), ref, rel_tol=1e-12, abs_tol=1e-300)


@pytest.mark.parametrize("k", [0.0, 1e-14, 1e-9, 0.0007, ALPHA * (1 - 1e-12), ALPHA,
                               ALPHA * (1 + 1e-9), 0.3])
@pytest.mark.parametrize("s", S_VALUES)
def test_psi_against_expm_and_mpmath(k, s):
    """psi(k, alpha, s) = int_0^s exp(-k (s - r) - alpha r) dr, the (0, 1) entry of
    expm(s [[-k, 1], [0, -alpha]])."""
    kk, al, ss = mp.mpf(k), mp.mpf(ALPHA), mp.mpf(s)
    exact = float(ss * mp.exp(-kk * ss) if kk == al else
                  (mp.exp(-al * ss) - mp.exp(-kk * ss)) / (kk - al))
    got = F.psi(k, ALPHA, s)
    assert math.isclose(got, exact, rel_tol=1e-13, abs_tol=1e-300)
    if abs(k - ALPHA) > 1e-6 or k == ALPHA:  # expm is inaccurate for nearly equal rates
        from scipy.linalg import expm
        ref = expm(s * np.array([[-k, 1.0], [0.0, -ALPHA]]))[0, 1]
        assert math.isclose(got, ref, rel_tol=1e-11, abs_tol=1e-300)


@pytest.mark.parametrize("s", S_VALUES)
def test_pressure_and_closed_temperature(s):
    Pinf, dP = 35.78, -35.71
    P = AffineMode([[-ALPHA]], [ALPHA * Pinf]).flow([Pinf + dP], s)[0]
    assert close(F.pressure(Pinf, dP, ALPHA, s), P, 1e-13)
    for a, b, T0 in [(0.0019, 0.0244, 0.0), (0.0018731, 0.0243506, 2.5), (1e-12, 0.02, 1.0)]:
        T = AffineMode([[-a]], [b]).flow([T0], s)[0]
        assert close(F.temp_closed(T0, a, b, s), T, 1e-12)


@pytest.mark.parametrize("flow", [PAPER_OPEN, PHYS_OPEN, HUMP_OPEN],
                         ids=["paper", "physical", "hump"])
@pytest.mark.parametrize("s", S_VALUES)
def test_open_temperature_against_expm(flow, s):
    T0, k, g, f, Pinf, dP = flow
    ref = open_expm(T0, k, g, f, Pinf, dP, s)
    assert close(F.temp_open(T0, k, g, f, Pinf, dP, ALPHA, s), ref[0], 1e-12)
    assert close(F.pressure(Pinf, dP, ALPHA, s), ref[1], 1e-12)


@pytest.mark.parametrize("k", [0.0, 1e-14, 1e-9, ALPHA, ALPHA * (1 + 1e-9), ALPHA * (1 - 1e-12)])
@pytest.mark.parametrize("s", [1e-12, 1.0, 269.46, 1e4, 1e8])
def test_open_temperature_edge_rates(k, s):
    """k -> 0 (a case that barely relaxes) and k == alpha (the defective, Jordan-block mode)."""
    T0, _, g, f, Pinf, dP = PAPER_OPEN
    got = F.temp_open(T0, k, g, f, Pinf, dP, ALPHA, s)
    assert close(got, open_mpmath(T0, k, g, f, Pinf, dP, s), 1e-13)
    if abs(k - ALPHA) > 1e-6 or k == ALPHA:
        assert close(got, open_expm(T0, k, g, f, Pinf, dP, s)[0], 1e-12)


# --- crossings -----------------------------------------------------------------------------

def first_crossing(mode, x0, L, direction, s_lo=0.0, s_max=2e4, step=0.25):
    """First s >= s_lo with direction * (x(s)[0] - L) >= 0 for the expm flow of ``mode`` from
    x0: a scan on a grid (repeated products with expm(step M)), refined by brentq on expm
    itself; inf if none up to s_max."""
    u = lambda s: direction * (mode.flow(x0, s)[0] - L)  # noqa: E731
    if u(s_lo) >= 0:
        return s_lo
    n = int(math.ceil((s_max - s_lo) / step))
    vals = direction * (mode.flow_grid(mode.flow(x0, s_lo), step, n)[:, 0] - L)
    hit = np.nonzero(vals >= 0)[0]
    if not len(hit):
        return math.inf
    lo, hi = s_lo + (hit[0] - 1) * step, s_lo + hit[0] * step
    return brentq(u, lo, hi, xtol=1e-14, rtol=1e-15)


def open_flow(flow):
    T0, k, g, f, Pinf, dP = flow
    return open_mode(k, g, f, Pinf), [T0, Pinf + dP]


@pytest.mark.parametrize("flow,L,direction,s_lo", [
    (PAPER_OPEN, 0.0, -1, 0.0),      # the paper's cooling phase, monotone
    (PHYS_OPEN, 0.0, -1, 0.0),       # the physical preset's cooling phase
    (PAPER_OPEN, 0.0, -1, 3.0),      # restart from a later time
    (HUMP_OPEN, 5.0, 1, 0.0),        # rising part, before the maximum
    (HUMP_OPEN, 1.0, -1, 0.0),       # after the maximum, on the way down
    (HUMP_OPEN, 1e3, 1, 0.0),        # above the maximum: never
    (PAPER_OPEN, -1e4, -1, 0.0),     # below the open equilibrium: never
    (PAPER_OPEN, 5.0, -1, 0.0),      # already there: s_lo
], ids=["paper", "physical", "paper-s_lo", "hump-up", "hump-down", "never-up", "never-down",
        "at-start"])
def test_open_cross_against_brentq(flow, L, direction, s_lo):
    T0, k, g, f, Pinf, dP = flow
    got = F.open_cross(T0, k, g, f, Pinf, dP, ALPHA, L, direction, s_lo)
    ref = first_crossing(*open_flow(flow), L, direction, s_lo)
    if math.isinf(ref):
        assert math.isinf(got)
    else:
        assert abs(got - ref) <= 1e-11 * max(1.0, ref)
        assert abs(F.temp_open(T0, k, g, f, Pinf, dP, ALPHA, got) - L) < 1e-12
    via_cross = F.cross(T0, 1, 0.0019, 0.0244, k, g, f, Pinf, dP, ALPHA, L, direction, s_lo)
    assert via_cross == got


def test_open_cross_near_the_maximum():
    """A level just below the hump's maximum: two crossings close together; the first wins."""
    T0, k, g, f, Pinf, dP = HUMP_OPEN
    s_star = F.open_critical(T0, k, g, f, Pinf, dP, ALPHA)
    T_max = F.temp_open(T0, k, g, f, Pinf, dP, ALPHA, s_star)
    L = T_max - 1e-6
    up = F.open_cross(T0, k, g, f, Pinf, dP, ALPHA, L, 1, 0.0)
    assert up < s_star
    assert abs(up - first_crossing(*open_flow(HUMP_OPEN), L, 1, s_max=s_star, step=1e-3)) < 1e-8
    assert math.isinf(F.open_cross(T0, k, g, f, Pinf, dP, ALPHA, T_max + 1e-9, 1, 0.0))


@pytest.mark.parametrize("a,b,T0,L", [
    (0.0019, 0.0244, 0.0, 5.0), (0.0018731, 0.0243506, 2.5, 5.0),
    (0.0019, 0.0244, 4.999999999, 5.0),  # a hair below the level
    (0.0019, 0.0244, 0.0, 13.0),         # above the closed equilibrium b/a: never
    (1e-9, 0.0244, 0.0, 5.0)])           # a -> 0: nearly linear warming
def test_closed_cross_up_against_brentq(a, b, T0, L):
    got = F.closed_cross_up(T0, a, b, L)
    ref = first_crossing(AffineMode([[-a]], [b]), [T0], L, 1, step=1.0, s_max=5e3)
    if b / a <= L:
        assert math.isinf(got)
    else:
        assert abs(got - ref) <= 1e-11 * max(1.0, ref)
    via_cross = F.cross(T0, 0, a, b, 0.0, 0.0, 0.0, 0.0, 0.0, ALPHA, L, 1, 0.0)
    assert via_cross == got or (math.isinf(got) and math.isinf(via_cross))


def test_closed_cross_down():
    """A closed case above its equilibrium b/a cools towards it; below it never falls."""
    a, b = 0.0019, 0.0244
    got = F.cross(20.0, 0, a, b, 0.0, 0.0, 0.0, 0.0, 0.0, ALPHA, 15.0, -1, 0.0)
    ref = first_crossing(AffineMode([[-a]], [b]), [20.0], 15.0, -1, step=1.0, s_max=5e3)
    assert abs(got - ref) <= 1e-11 * ref
    assert math.isinf(F.cross(3.0, 0, a, b, 0.0, 0.0, 0.0, 0.0, 0.0, ALPHA, 0.0, -1, 0.0))
