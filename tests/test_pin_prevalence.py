"""An independent pin of the headline result f(eps) (issue 12, item 6).

The event loop below shares no code with ``refsync.kernels`` (nor with ``refsync.analysis``):
it is written from the model's equations (docs/model.md; paper, Appendix A) with the paper's
printed coefficients, closed-form flows in each mode, and a bracketed root finder
(:func:`scipy.optimize.brentq`) for the open valve's crossing. Its random draws come from
numpy's PCG64, not from refsync's xoshiro streams, so the pin is statistical, not bit for bit.

The ``peak`` measure is re-implemented from its definition (``analysis/sync.py``): a cooling
episode runs from an opening while all valves are closed to the closing that leaves all
closed; its peak is the largest P at its switchings (P is monotone between switchings); it is
synchronized when the peak is closer to the synchronized orbit's peak than to the single-case
peak. Both levels are computed here as well (``analysis/levels.py``'s definitions): the
orbit's fixed point by brentq on the period map of the diagonal, and the single-case peak
from the alternating cut-in pressure of the deterministic run from (0, 2.5, beta/alpha).
refsync's levels are only compared with them, never used.

Statistical test: per eps, Welch's two-sample t-test of the per-trajectory shares (this
loop's ``N_PIN`` trajectories against refsync's ``N_REF``, independent seeds), failing at
p < 0.001; the two eps together fail falsely with probability at most 0.002. The per-trajectory
shares over 5e4 s (about 200 to 300 peaks each) are close to normal, so the t-test's level
holds. Power (per-trajectory standard deviations 0.064 and 0.10 at eps = 0.1 and 0.2): a
shift of f by 0.05 is 6.4 and 4.0 standard errors of the difference, detected with
probability about 1.0 and 0.76; a shift by 0.1 with probability 1.0. (Pinning refsync's
eps = 0.1 against this loop run at eps = 0.13 gives p = 1e-11.)
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, stats

# The paper's concise coefficients (Appendix A), typed in again on purpose, not imported.
A, B = 0.0019, 0.0244                  # closed: dT/dt = -A T + B
K_OPEN = 0.0019 - 0.0012               # open:   dT/dt = -K T + G P + F
G_OPEN = -0.0506
F_OPEN = 0.0244 - 0.1065
ALPHA, BETA, M = 0.056, 0.0038, 1.0    # dP/dt = -ALPHA P + BETA + M * (open valves)
T_LOW, T_UP = 0.0, 5.0
N_CASES = 2

T_END = 5e4      # s
N_PIN = 100      # trajectories of this loop per eps
N_REF = 200      # refsync trajectories per eps
P_FAIL = 1e-3    # per-eps level of the t-test


def pressure(P0, n_open, s):
    Pinf = (BETA + M * n_open) / ALPHA
    return Pinf + (P0 - Pinf) * math.exp(-ALPHA * s)


def temp_closed(T0, s):
    Tinf = B / A
    return Tinf + (T0 - Tinf) * math.exp(-A * s)


def temp_open(T0, P0, n_open, s):
    """Closed form of dT/dt = -K T + G P(s) + F with P(s) = Pinf + (P0 - Pinf) e^{-ALPHA s}."""
    Pinf = (BETA + M * n_open) / ALPHA
    Teq = (G_OPEN * Pinf + F_OPEN) / K_OPEN
    C = G_OPEN * (P0 - Pinf) / (K_OPEN - ALPHA)
    return Teq + C * math.exp(-ALPHA * s) + (T0 - Teq - C) * math.exp(-K_OPEN * s)


def crossing_closed(T0, level):
    """Seconds until a closed case warming from T0 reaches ``level`` (> T0), in closed form."""
    Tinf = B / A
    return math.log((Tinf - T0) / (Tinf - level)) / A


def crossing_open(T0, P0, n_open, level):
    """Seconds until an open case cooling from T0 reaches ``level`` (< T0): a bracket by
    doubling, then brentq. (For the paper's coefficients dT/dt < 0 on the band whatever P >= 0,
    so the crossing is unique.)"""
    lo, hi = 0.0, 16.0
    while temp_open(T0, P0, n_open, hi) > level:
        lo, hi = hi, 2.0 * hi
        if hi > 1e7:
            raise AssertionError("no crossing of the open flow")
    if lo == 0.0 and T0 <= level:
        return 0.0
    return optimize.brentq(lambda s: temp_open(T0, P0, n_open, s) - level, lo, hi,
                           xtol=1e-10, rtol=1e-14)


def run(T_init, P_init, t_end, eps, rng):
    """One trajectory from closed valves; returns the switchings as (t, case, valve, P)."""
    T = list(T_init)
    P = P_init
    valve = [0] * N_CASES
    # A closed case at T_l is outside the T_u neighbourhood: its offset is uniform on [-eps, eps].
    level = [T_UP + (eps * rng.uniform(-1.0, 1.0) if eps > 0 else 0.0) for _ in range(N_CASES)]
    t = 0.0
    events = []
    while True:
        n_open = sum(valve)
        waits = [crossing_open(T[i], P, n_open, level[i]) if valve[i]
                 else crossing_closed(T[i], level[i]) for i in range(N_CASES)]
        i = int(np.argmin(waits))
        s = waits[i]
        if t + s > t_end:
            return events
        for q in range(N_CASES):
            T[q] = temp_open(T[q], P, n_open, s) if valve[q] else temp_closed(T[q], s)
        P = pressure(P, n_open, s)
        t += s
        T[i] = level[i]
        valve[i] = 1 - valve[i]
        U = eps * rng.uniform(-1.0, 1.0) if eps > 0 else 0.0
        level[i] = T_LOW - U if valve[i] else T_UP + U
        events.append((t, i, valve[i], P))


def episodes(events):
    """(start t, P at start, peak P, number of openings) of each complete cooling episode."""
    out, n_open, current = [], 0, None
    for t, _, v, P in events:
        if v == 1:
            if n_open == 0:
                current = [t, P, P, 0]
            current[2] = max(current[2], P)
            current[3] += 1
            n_open += 1
        else:
            n_open -= 1
            current[2] = max(current[2], P)
            if n_open == 0:
                out.append(tuple(current))
    return out


def sync_orbit():
    """(P at the cut-out, period) of the diagonal orbit: both cases close at T_l with P = P*,
    warm to T_u closed, open together and cool to T_l; P* is the fixed point of that map."""
    closed_s = crossing_closed(T_LOW, T_UP)

    def period_map(P_star):
        P_cut_in = pressure(P_star, 0, closed_s)
        return pressure(P_cut_in, 2, crossing_open(T_UP, P_cut_in, 2, T_LOW)), P_cut_in

    P_star = optimize.brentq(lambda p: period_map(p)[0] - p, 1.0, (BETA + 2 * M) / ALPHA,
                             xtol=1e-12)
    P_in = period_map(P_star)[1]
    return P_star, closed_s + crossing_open(T_UP, P_in, 2, T_LOW)


def single_peak(period_s):
    """The single-case peak: mean cut-in pressure of the one-valve episodes of the
    deterministic run from (0, 2.5, beta/alpha) after 2 periods (of 12), then one case opened
    alone at T_u from it and followed to T_l (P rises while it is open)."""
    ev = run([0.0, 2.5], BETA / ALPHA, 12 * period_s, 0.0, None)
    ep = [e for e in episodes(ev) if e[0] >= 2 * period_s and e[3] == 1]
    assert ep, "the staggered start did not alternate"
    p_in = float(np.mean([e[1] for e in ep]))
    s = crossing_open(T_UP, p_in, 1, T_LOW)
    return max(p_in, pressure(p_in, 1, s))


@pytest.fixture(scope="module")
def pin_levels():
    P_star, period = sync_orbit()
    return P_star, single_peak(period), period


def test_levels_agree_with_refsync(pin_levels):
    import refsync
    from refsync.analysis.levels import peak_levels
    P_star, single, period = pin_levels
    lv = peak_levels(refsync.preset("paper"))
    assert P_star == pytest.approx(lv.sync, abs=1e-6)
    assert period == pytest.approx(lv.period_s, abs=1e-6)
    assert single == pytest.approx(lv.single, abs=1e-6)


@pytest.mark.parametrize("eps, seed", [(0.1, 101), (0.2, 202)])
def test_prevalence_matches_independent_loop(pin_levels, eps, seed):
    import refsync
    from refsync.analysis.prevalence import estimate_prevalence
    P_star, single, _ = pin_levels
    rng = np.random.default_rng(seed)
    shares = []
    for _ in range(N_PIN):
        ep = episodes(run([T_LOW, T_LOW], P_star, T_END, eps, rng))
        peaks = np.array([e[2] for e in ep])
        shares.append(np.mean(np.abs(peaks - P_star) < np.abs(peaks - single)))
    shares = np.array(shares)
    ref = estimate_prevalence(refsync.preset("paper"), eps, n=N_REF, t_end=T_END, seed=seed + 7,
                              threads=1)
    assert ref.n_valid == N_REF and ref.metric == "peak" and ref.init[:2] == [0.0, 0.0]
    test = stats.ttest_ind(shares, ref.per_trajectory, equal_var=False)
    assert test.pvalue > P_FAIL, (
        f"eps={eps}: independent f = {shares.mean():.4f} +- {shares.std(ddof=1) / N_PIN ** 0.5:.4f}"
        f" (n={N_PIN}), refsync f = {ref.f:.4f} [{ref.ci_low:.4f}, {ref.ci_high:.4f}] "
        f"(n={N_REF}); Welch p = {test.pvalue:.2g}")
