"""An independent pin of the synchronization measure for a plant with the compressor rack
(issue 12, item 6, second half; the plant without a rack: tests/test_pin_prevalence.py).

Plant: the ``physical`` preset's two Table-1 cases on the 4-stage rack of docs/compressor.md
section 2 (stages of 0.07 m^3/s, p_off = 0.6 bar, p_on = 1.0 bar, min_step_s = 30 s, all 4
stages running at t0), whose synchronized orbit is stable (period 287.5053 s).

The event loop below shares no code with ``refsync.kernels``, ``refsync.reference`` or
``refsync.analysis``: its coefficients are derived here from Table 1's physical parameters
(typed in again), each mode (valves, stages) is advanced in closed form (alpha(0) = 0: P
linear in time, the open temperature then a line plus an exponential), the open valve's
crossing is a bracketed root (:func:`scipy.optimize.brentq`), the closed valve's and the
pressure thresholds' crossings are closed forms. The controller follows docs/compressor.md
section 2 literally: a start is due when P >= p_on and s < K, a stop when P <= p_off and
s >= 1; a due change happens once the timer (time since the last change, +inf at t0) has
reached min_step_s: at the threshold crossing if the timer has run out, else at its expiry if
still due; at one instant the rack acts first (one change), then the valves in case order.
Random switching levels come from numpy's PCG64 (the distance clock: each switching at the
facet's level plus an offset uniform on [-eps, eps], drawn when the facet becomes active);
refsync draws from its xoshiro streams, so the pin is statistical, not bit for bit.

Measures (refsync's ``metric="chi"`` and ``"peak_max"``), re-implemented from their
definitions (analysis/sync.py) over the window [0, t_end]:

* chi, the Golomb-Rinzel synchrony index: with n(t) the number of open valves and p_i the
  share of time valve i is open, chi^2 = Var_t[n] / (N sum_i p_i (1 - p_i));
* peak_max, the largest cooling-episode peak (bar): an episode runs from an opening while all
  valves are closed to the closing that leaves all closed, its peak is the largest P at its
  jumps (stage changes inside it included; P is monotone between jumps).

chi measures synchrony but hardly sees the controller; peak_max hardly sees eps but sees the
controller (below), so the two together pin both halves. Why not ``peak`` (the share of
synchronized peaks): its two reference levels do not separate the regimes on a rack.
``analysis/levels.py`` takes the single-case peak from a fixed-capacity sub-plant (0.835
bar), but on the rack a case cooling alone starts with few stages running and peaks at about
1.95 bar (the alternating run's observed single peaks), close to the synchronized orbit's
2.143 bar: the threshold 1.489 bar calls lone-case episodes synchronized. chi and peak_max
need no orbit and no levels.

Deterministic cross-checks (eps = 0): the loop's record of the issue-10 run (from
(0, 2.5, 0.8), 5000 s) equals refsync's row by row (case, valve, stages; t to 1e-6 s, P to
1e-8 bar), and from (0, 0, p_off) the loop settles on find_orbit's orbit (period to 1e-6 s,
peak to 1e-8 bar). These see every controller rule; the statistical tests add the noise.

Statistical test: per eps (0.05, 0.1, 0.2 degC) and measure, the two-sided Mann-Whitney U
test (:func:`scipy.stats.mannwhitneyu`) of the per-trajectory values, this loop's ``N_PIN``
trajectories against refsync's ``N_REF`` (independent seeds; the same start (0, 0, 0.6) bar,
closed valves, 4 stages; about 170 periods each), failing at p < 5e-4: under the null both
samples are i.i.d. draws of one continuous law, so the level holds whatever the law, and the
six tests fail falsely with probability at most 0.003.
Why not Welch's t-test (tests/test_pin_prevalence.py): at eps = 0.1 the per-trajectory chi is
skewed (skewness -1.7: some trajectories lose synchrony for a while), and with samples of 60
and 1000 the t statistic's tail is too. False-alarm rates at p < 5e-4, from 20000 pairs of
samples drawn from 40000 refsync values: Welch 0.0044, 0.0008, 0.0016 at eps 0.1, 0.05, 0.2
(skewness -1.7, -0.4, 1.2), Mann-Whitney 0.0004, 0.0001, 0.0007.
Power for chi (the same resampling, 60 values at a shifted eps from 20000 refsync values
against 1000 at the pinned eps; per-trajectory sd 0.070, 0.037, 0.0034 at eps 0.1, 0.2,
0.05): a shift of chi by 0.05 (eps 0.1 -> 0.115, 0.2 -> 0.143) is detected with probability
1.000 and 0.968, by 0.1 (eps 0.1 -> 0.13, 0.2 -> 0.123) with probability 1.000; at eps = 0.05
a shift by 0.0015 (eps 0.05 -> 0.052) with probability 0.35. This loop itself run once at the
shifted eps against refsync at the pinned one gave p = 2.4e-11 (0.115 vs 0.1), 1.4e-16
(0.13 vs 0.1), 1.8e-9 (0.143 vs 0.2), 3e-15 (0.123 vs 0.2), 0.0033 (0.052 vs 0.05).
Deliberate bugs in refsync's plant, caught by peak_max (p at eps 0.05 / 0.1 / 0.2): a timer
of 33 s instead of 30: 1e-33 / 5e-20 / 2e-29; p_on = 1.05 instead of 1.0: 2e-38 / 4e-23 /
1.6e-5 (chi: p >= 0.17 for both); refsync's eps 10 % high, caught by chi: 3e-12 / 9e-9 at
eps 0.05 / 0.1 (at 0.2 chi is on its plateau: p = 0.94). Not seen by either (p >= 0.016):
p_off = 0.62 (stops come while all valves are closed) and 3 stages at t0 (a transient): the
deterministic cross-checks are what pin those rules.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, stats

# --- the plant, derived from the paper's Table 1 (typed in again on purpose) ---------------
UA_WALL_REF, UA_GOODS_AIR, UA_AIR_WALL = 500.0, 300.0, 500.0   # J/(s K)
T_GOODS, Q_LOAD = 3.0, 3000.0                                 # degC, W
M_WALL, CP_WALL = 260.0, 385.0                                # kg, J/(kg K)
A_T, B_T = -16.2072, -41.9095                                 # K/bar, degC
M0, M_R_CONST = 1.0, 0.2                                      # kg/s
V_SUC, DRHO_SUC0, A_RHO, B_RHO = 5.0, 4.6, 4.6, 0.4           # m^3, kg/(m^3 bar), .., kg/m^3
STAGE_FLOW, STAGES = 0.07, 4                                  # m^3/s per stage, K
P_ON, P_OFF, MIN_STEP = 1.0, 0.6, 30.0                        # bar, bar, s
T_LOW, T_UP = 0.0, 5.0                                        # degC
N_CASES = 2

# dT/dt = -A T + B closed, -K T + G P + F open (docs/model.md; paper eq. (TairApp))
_D = (1.0 + UA_GOODS_AIR / UA_AIR_WALL) * M_WALL * CP_WALL
A = UA_GOODS_AIR / _D
B = (UA_GOODS_AIR * T_GOODS + Q_LOAD) / _D
_C = UA_WALL_REF * (1.0 + UA_GOODS_AIR / UA_AIR_WALL) / _D
G = UA_WALL_REF * A_T / _D
_E = UA_WALL_REF * (B_T + (UA_GOODS_AIR * T_GOODS + Q_LOAD) / UA_AIR_WALL) / _D
K = A + _C
F = B + _E
# dP/dt = -s ALPHA_STAGE P + BETA_0 + s BETA_STAGE + M n_open (docs/compressor.md section 1)
_MANIFOLD = V_SUC * DRHO_SUC0                                 # kg/bar
M = M0 / _MANIFOLD
ALPHA_STAGE = STAGE_FLOW * A_RHO / _MANIFOLD
BETA_0 = M_R_CONST / _MANIFOLD
BETA_STAGE = -STAGE_FLOW * B_RHO / _MANIFOLD

START = (T_LOW, T_LOW, P_OFF)   # every case at T_l, valves closed, P = p_off, all stages on
T_END = 5e4      # s
N_PIN = 60       # trajectories of this loop per eps
N_REF = 1000     # refsync trajectories per eps (its kernel is cheap)
P_FAIL = 5e-4    # level of each of the 6 tests (eps x metric)
U_TOL = 1e-10    # degC: a facet this close at a switching instant switches with it

def alpha(s):
    return s * ALPHA_STAGE


def forcing(s, n_open):
    """bar/s: the constant part of dP/dt with s stages and n_open valves open."""
    return BETA_0 + s * BETA_STAGE + M * n_open


def pressure(P0, s, n_open, dt):
    c = forcing(s, n_open)
    if s == 0:
        return P0 + c * dt
    Pinf = c / alpha(s)
    return Pinf + (P0 - Pinf) * math.exp(-alpha(s) * dt)


def temp_closed(T0, dt):
    Tinf = B / A
    return Tinf + (T0 - Tinf) * math.exp(-A * dt)


def temp_open(T0, P0, s, n_open, dt):
    """Closed form of dT/dt = -K T + G P(t) + F with P(t) of the mode (s stages, n_open)."""
    c = forcing(s, n_open)
    if s == 0:   # P = P0 + c t: T = u + w t + (T0 - u) e^{-K t}
        w = G * c / K
        u = (G * P0 + F - w) / K
        return u + w * dt + (T0 - u) * math.exp(-K * dt)
    al = alpha(s)
    Pinf = c / al
    Teq = (G * Pinf + F) / K
    Cx = G * (P0 - Pinf) / (K - al)
    return Teq + Cx * math.exp(-al * dt) + (T0 - Teq - Cx) * math.exp(-K * dt)


def crossing_closed(T0, level):
    """Seconds until a closed case warming from T0 reaches ``level``, in closed form."""
    Tinf = B / A
    return max(0.0, math.log((Tinf - T0) / (Tinf - level)) / A)


def crossing_open(T0, P0, s, n_open, level):
    """Seconds until an open case cooling from T0 reaches ``level``: a bracket by doubling,
    then brentq. (dT/dt <= -K T + F < 0 on the band for every P >= 0, and P stays above
    min_s beta(s) / alpha(s) > 0: the crossing is unique.)"""
    if T0 <= level:
        return 0.0
    lo, hi = 0.0, 16.0
    while temp_open(T0, P0, s, n_open, hi) > level:
        lo, hi = hi, 2.0 * hi
        if hi > 1e7:
            raise AssertionError("no crossing of the open flow")
    return optimize.brentq(lambda x: temp_open(T0, P0, s, n_open, x) - level, lo, hi,
                           xtol=1e-10, rtol=1e-14)


def crossing_pressure(P0, s, n_open, level):
    """Seconds until P, monotone in the mode, reaches ``level`` (inf if it never does)."""
    c = forcing(s, n_open)
    if s == 0:
        return (level - P0) / c if (level - P0) * c > 0 else math.inf
    Pinf = c / alpha(s)
    ratio = (P0 - Pinf) / (level - Pinf)
    return math.log(ratio) / alpha(s) if ratio > 1.0 else math.inf


def run(T_init, P_init, t_end, eps, rng, stages=STAGES):
    """One trajectory from closed valves; returns the jumps as (t s, case (0 = rack), valve
    (rack: 1 start, 0 stop), stages after, P bar)."""
    T, P, s = list(T_init), float(P_init), stages
    valve = [0] * N_CASES
    draw = (lambda: eps * rng.uniform(-1.0, 1.0)) if eps > 0 else (lambda: 0.0)
    # A closed case at T_l is outside the T_u neighbourhood: its offset is drawn now.
    level = [T_UP + draw() for _ in range(N_CASES)]
    t, t_last = 0.0, -math.inf   # no stage change before t0: the timer has run out
    rack_due = None              # "start"/"stop" when the last event was a threshold crossing
    forced = None                # the case whose crossing was the last event
    events = []
    while True:
        # The rack first: at most one change per instant, then the timer restarts.
        if t >= t_last + MIN_STEP:
            if s < STAGES and (P >= P_ON or rack_due == "start"):
                s, t_last = s + 1, t
                events.append((t, 0, 1, s, P))
            elif s >= 1 and (P <= P_OFF or rack_due == "stop"):
                s, t_last = s - 1, t
                events.append((t, 0, 0, s, P))
        rack_due = None
        # Then every valve whose facet is reached at this instant, in case order.
        for i in range(N_CASES):
            reached = (level[i] - T[i] if valve[i] else T[i] - level[i]) >= -U_TOL
            if reached or i == forced:
                T[i] = level[i]
                valve[i] = 1 - valve[i]
                level[i] = T_LOW - draw() if valve[i] else T_UP + draw()
                events.append((t, i + 1, valve[i], s, P))
        forced = None
        # The next event of this mode.
        n_open = sum(valve)
        waits = [crossing_open(T[i], P, s, n_open, level[i]) if valve[i]
                 else crossing_closed(T[i], level[i]) for i in range(N_CASES)]
        if t < t_last + MIN_STEP:
            rack_wait, rack_kind = t_last + MIN_STEP - t, "timer"
        else:
            up = crossing_pressure(P, s, n_open, P_ON) if s < STAGES else math.inf
            down = crossing_pressure(P, s, n_open, P_OFF) if s >= 1 else math.inf
            rack_wait, rack_kind = (up, "start") if up <= down else (down, "stop")
        i = int(np.argmin(waits))
        dt = min(waits[i], rack_wait)
        if t + dt > t_end:
            return events
        T = [temp_open(T[q], P, s, n_open, dt) if valve[q] else temp_closed(T[q], dt)
             for q in range(N_CASES)]
        P = pressure(P, s, n_open, dt)
        if rack_wait <= waits[i]:   # a tie: the rack first, the valve then at the same instant
            if rack_kind == "timer":
                t = t_last + MIN_STEP   # exactly, so that the timer reads "run out"
            else:
                t += dt
                P = P_ON if rack_kind == "start" else P_OFF
                rack_due = rack_kind
        else:
            t += dt
            forced = i


def valve_shares(events, t_end):
    """(duty of each valve, share of time with n = 0..N valves open) over [0, t_end]."""
    valve, n_open = [0] * N_CASES, 0
    open_time = [0.0] * N_CASES
    hist = [0.0] * (N_CASES + 1)
    t_prev = 0.0
    for t, case, v, _, _ in events:
        if case == 0:
            continue
        hist[n_open] += t - t_prev
        for q in range(N_CASES):
            open_time[q] += valve[q] * (t - t_prev)
        t_prev = t
        valve[case - 1] = v
        n_open = sum(valve)
    hist[n_open] += t_end - t_prev
    for q in range(N_CASES):
        open_time[q] += valve[q] * (t_end - t_prev)
    return np.array(open_time) / t_end, np.array(hist) / t_end


def chi(events, t_end):
    p, share = valve_shares(events, t_end)
    k = np.arange(N_CASES + 1)
    var_n = share @ (k * k) - (share @ k) ** 2
    return math.sqrt(min(var_n / (N_CASES * np.sum(p * (1 - p))), 1.0))


def episode_peaks(events):
    """Peaks (bar) of the complete cooling episodes: an episode runs from an opening while all
    valves are closed to the closing that leaves all closed; P is monotone between jumps, so
    its peak is the largest P at the episode's jumps (valves, and stage changes inside it)."""
    peaks, n_open, peak = [], 0, None
    for _, case, v, _, P in events:
        if case == 0:
            if n_open > 0:
                peak = max(peak, P)
            continue
        if v == 1 and n_open == 0:
            peak = P
        peak = max(peak, P)
        n_open += 1 if v == 1 else -1
        if n_open == 0:
            peaks.append(peak)
    return peaks


def refsync_plant():
    import refsync
    from refsync.model.compressor import Compressor
    rack = Compressor.from_stage_flow(STAGES, STAGE_FLOW, p_on=P_ON, p_off=P_OFF,
                                      min_step_s=MIN_STEP, start_stages=STAGES)
    return refsync.preset("physical").with_compressor(rack)


def test_coefficients_agree_with_refsync():
    plant = refsync_plant()
    for case in plant.cases:
        assert (case.a, case.b, case.a + case.c, case.d, case.b + case.e, case.m) == \
            pytest.approx((A, B, K, G, F, M), rel=1e-12)
        assert (case.T_l, case.T_u) == (T_LOW, T_UP)
    rack = plant.compressor
    assert (rack.alpha_stage, rack.beta_0, rack.beta_stage) == pytest.approx(
        (ALPHA_STAGE, BETA_0, BETA_STAGE), rel=1e-12)
    assert (rack.stages, rack.p_on, rack.p_off, rack.min_step_s, rack.start_stages) == \
        (STAGES, P_ON, P_OFF, MIN_STEP, STAGES)


def test_deterministic_run_matches_refsync():
    """The issue-10 run: from (0, 2.5, 0.8), 5000 s, no noise: the same jumps, row by row,
    and the same pressure at each (so the same episode peaks)."""
    import refsync
    mine = np.array(run([0.0, 2.5], 0.8, 5000.0, 0.0, None))
    ev = refsync.simulate(refsync_plant(), 5000.0, [[0.0, 2.5, 0.8]], threads=1,
                          progress=False).events
    got = ev[["t", "case", "valve", "stages", "P"]].to_numpy()
    assert (mine[:, 1] == 0).sum() > 100 and (mine[:, 3] == 0).any()  # the rack acts, s = 0 too
    assert got.shape == mine.shape
    np.testing.assert_array_equal(got[:, 1:4], mine[:, 1:4])
    np.testing.assert_allclose(got[:, 0], mine[:, 0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(got[:, 4], mine[:, 4], rtol=0, atol=1e-8)


def test_orbit_period_agrees_with_refsync():
    """From the synchronized start the loop settles on a periodic orbit: case 1's openings
    repeat with refsync's period (one valve cycle per period), with refsync's peak."""
    from refsync.analysis.orbit import find_orbit
    ev = run([T_LOW, T_LOW], P_OFF, 40 * 288.0, 0.0, None)
    opens = np.array([t for t, case, v, _, _ in ev if case == 1 and v == 1])
    periods = np.diff(opens[-10:])
    assert np.ptp(periods) < 1e-6
    orbit = find_orbit(refsync_plant())
    assert periods.mean() == pytest.approx(orbit.period_s, abs=1e-6)
    # both cases open together on it
    both = [t for t, case, v, _, _ in ev if case == 2 and v == 1]
    assert both[-1] == pytest.approx(opens[-1], abs=1e-9)
    # and its episode peak is the orbit's peak pressure
    assert episode_peaks(ev)[-1] == pytest.approx(orbit.peak_pressure, abs=1e-8)


SEEDS = {0.05: 51, 0.1: 101, 0.2: 202}


@pytest.fixture(scope="module")
def loop_values():
    """Per eps (computed once, shared by both metrics): this loop's per-trajectory chi and
    largest episode peak."""
    cache = {}

    def values(eps):
        if eps not in cache:
            rng = np.random.default_rng(SEEDS[eps])
            runs = [run(START[:2], START[2], T_END, eps, rng) for _ in range(N_PIN)]
            cache[eps] = {"chi": np.array([chi(ev, T_END) for ev in runs]),
                          "peak_max": np.array([max(episode_peaks(ev)) for ev in runs])}
        return cache[eps]
    return values


@pytest.mark.parametrize("metric", ["chi", "peak_max"])
@pytest.mark.parametrize("eps", sorted(SEEDS))
def test_measure_matches_independent_loop(loop_values, eps, metric):
    from refsync.analysis.prevalence import estimate_prevalence
    values = loop_values(eps)[metric]
    ref = estimate_prevalence(refsync_plant(), eps, n=N_REF, t_end=T_END, seed=SEEDS[eps] + 7,
                              init=list(START), metric=metric, threads=1)
    assert ref.n_valid == N_REF and ref.metric == metric and ref.burn_in == 0.0
    assert ref.init == list(START) and np.isfinite(values).all()
    test = stats.mannwhitneyu(values, ref.per_trajectory)
    assert test.pvalue > P_FAIL, (
        f"eps={eps} {metric}: independent {values.mean():.4f} +- "
        f"{values.std(ddof=1) / N_PIN ** 0.5:.4f} (n={N_PIN}), refsync {ref.f:.4f} "
        f"[{ref.ci_low:.4f}, {ref.ci_high:.4f}] (n={N_REF}); Mann-Whitney p = {test.pvalue:.2g}")
