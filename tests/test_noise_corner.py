"""Competing switchings at a corner: which case switches first.

Both cases start closed below their opening facets, with P at its all-closed equilibrium
beta / alpha (so P stays constant), and enter their eps-neighbourhoods at about the same time.
Each facet has its own intensity lambda_i(t) = h_i(u_i(t)) d(clock)/dt and its own
exponential target; the switchings compete independently and the first wins, so

    P(case 1 first) = int_0^inf lambda_1(t) exp(-Lambda_1(t) - Lambda_2(t)) dt,

Lambda_i(t) = int_0^t lambda_i. Before the first switching the closed flows
T_i(t) = b/a + (T_i(0) - b/a) exp(-a t) do not depend on P, so lambda_i(t) is known in closed
form for every clock (``arclength`` measures |dx/dt| in (T_1, T_2, P), here
sqrt(T_1'^2 + T_2'^2) since P' = 0). The integral is solved below with ``solve_ivp`` at
rtol 1e-10 and checked to give P(1 first) + P(2 first) = 1 (for ``distance``, where
Lambda_i = log(2 eps_i / (eps_i - u_i)) in closed form, by ``quad``).

Identical cases started at the same temperature: 1/2 by symmetry, for every clock (a bias
would mean the kernel favours a case by its index). With eps = (0.1, 0.3) and a lag between
the cases the share is far from 1/2 and depends on the clock.

H0 for each setting: the number of trajectories in which case 1 switches first is
Binomial(n, p_predicted). Test: exact two-sided binomial test (scipy.stats.binomtest), level
ALPHA = 1e-3: for a seed drawn at random a correct implementation fails one setting with
probability 1e-3. Fixed seeds keep each test deterministic.
"""
import numpy as np
import pytest
from scipy import integrate, stats

import refsync
from refsync import NoiseSpec

ALPHA = 1e-3
N_RUNS = 4000


def predicted_first_share(plant, T0, eps, clock):
    """P(case 1 switches first) for two closed cases started at T0 (degrees C), P = beta/alpha."""
    c = plant.cases
    a = np.array([c[0].a, c[1].a])
    b = np.array([c[0].b, c[1].b])
    Tu = np.array([c[0].T_u, c[1].T_u])
    eps = np.asarray(eps, dtype=float)
    T0 = np.asarray(T0, dtype=float)
    Ts = b / a

    def T(t):
        return Ts + (T0 - Ts) * np.exp(-a * t)

    def level_time(L):  # when each case reaches level L (array)
        return np.log((Ts - T0) / (Ts - L)) / a

    t_in = level_time(Tu - eps)
    t_force = level_time(Tu + eps)
    assert np.all(t_in > 0), "start outside both neighbourhoods"
    t_stop = t_force.min()

    if clock == "distance":
        # Lambda_i = log(2 eps_i / (eps_i - u_i)) in closed form, so lambda_1 S_1 = u_1' / (2 eps_1)
        # and the integrand u_1'(t) S_2(t) / (2 eps_1) is bounded.
        def S2(t):
            u = T(t)[1] - Tu[1]
            return 1.0 if u < -eps[1] else max(eps[1] - u, 0.0) / (2 * eps[1])

        def f(t):
            return (b[0] - a[0] * T(t)[0]) * S2(t) / (2 * eps[0])
        pts = [x for x in (t_in[1], t_force[1]) if t_in[0] < x < t_force[0]]
        p1, _ = integrate.quad(f, t_in[0], t_force[0], points=pts or None, epsabs=1e-13,
                               epsrel=1e-12, limit=200)
        return float(p1)

    def intensities(t):
        Tt = T(t)
        u = Tt - Tu
        udot = b - a * Tt
        gap = np.maximum(eps - u, 1e-300)
        h = np.where(u >= -eps, 1.0 / gap, 0.0)
        if clock == "distance":
            return h * udot
        if clock == "time":
            return h
        return h * np.sqrt(np.sum(udot ** 2))

    def rhs(t, y):
        lam = intensities(t)
        s = np.exp(-y[0] - y[1])
        return [lam[0], lam[1], lam[0] * s, lam[1] * s]

    # Integrate piecewise between the entry times (h jumps there); stop once both cases
    # have surely switched (Lambda_1 + Lambda_2 = 30, survival 1e-13), short of the forced
    # switching where lambda is infinite.
    def done(t, y):
        return y[0] + y[1] - 30.0
    done.terminal = True
    knots = sorted({0.0, *[x for x in t_in if x < t_stop]})
    y = np.zeros(4)
    for lo, hi in zip(knots, knots[1:] + [t_stop]):
        sol = integrate.solve_ivp(rhs, (lo, hi), y, method="DOP853", rtol=1e-10, atol=1e-13,
                                  events=done)
        y = sol.y[:, -1]
        if sol.status == 1:
            break
    assert abs(y[2] + y[3] - 1.0) < 1e-7, y
    return float(y[2])


def _lagged_start(plant, T1, eps):
    """T_2(0) such that case 2 enters its (wider) neighbourhood when case 1 enters its own."""
    c = plant.cases[0]
    Ts = c.b / c.a
    L1, L2 = c.T_u - eps[0], c.T_u - eps[1]
    return Ts - (Ts - L2) * (Ts - T1) / (Ts - L1)


def first_share(plant, T0, eps, clock, seed):
    run = refsync.simulate(plant, 120.0, [T0[0], T0[1], plant.beta / plant.alpha],
                           noise=NoiseSpec(tuple(eps), clock=clock), n=N_RUNS, seed=seed,
                           threads=1, record_states=False)
    first = run.events[run.events["j"] == 1]
    assert len(first) == N_RUNS and np.all(first["valve"] == 1)
    return int(np.sum(first["case"] == 1))


@pytest.mark.parametrize("clock", ["distance", "time", "arclength"])
def test_identical_cases_split_evenly(paper, clock):
    """Identical cases, the same start (4.5, 4.5) degrees C, eps = 0.1: p = 1/2."""
    p = predicted_first_share(paper, [4.5, 4.5], [0.1, 0.1], clock)
    assert p == pytest.approx(0.5, abs=1e-9)
    k = first_share(paper, [4.5, 4.5], [0.1, 0.1], clock, seed=101)
    assert stats.binomtest(k, N_RUNS, 0.5).pvalue > ALPHA, k / N_RUNS


def _settings(paper):
    eps = (0.1, 0.3)
    lagged = _lagged_start(paper, 4.5, eps)
    return {
        # the uniform offsets on [-0.1, 0.1] and [-0.3, 0.3] share their centre: p = 1/2
        "distance, same start": ([4.5, 4.5], eps, "distance"),
        "distance, lag": ([4.5, 4.45], eps, "distance"),
        "time, same entry": ([4.5, lagged], eps, "time"),
        "arclength, lag": ([4.5, 4.45], eps, "arclength"),
        "arclength, same entry": ([4.5, lagged], eps, "arclength"),
    }


@pytest.mark.parametrize("name", ["distance, same start", "distance, lag", "time, same entry",
                                  "arclength, lag", "arclength, same entry"])
def test_competing_intensity_rule(paper, name):
    """eps = (0.1, 0.3): the share of first switchings by case 1 matches the integral of
    lambda_1 S_1 S_2 (binomial test, ALPHA = 1e-3)."""
    T0, eps, clock = _settings(paper)[name]
    p = predicted_first_share(paper, T0, eps, clock)
    assert 0.05 < p < 0.95
    k = first_share(paper, T0, eps, clock, seed=202 + len(name))
    assert stats.binomtest(k, N_RUNS, p).pvalue > ALPHA, (k / N_RUNS, p)


def test_prediction_has_power(paper):
    """The binomial test at N_RUNS separates the clocks' predictions for the same corner: the
    wrong clock's prediction is rejected for the 'same entry' setting."""
    T0, eps, _ = _settings(paper)["time, same entry"]
    p_time = predicted_first_share(paper, T0, eps, "time")
    p_dist = predicted_first_share(paper, T0, eps, "distance")
    k = first_share(paper, T0, eps, "time", seed=303)
    assert stats.binomtest(k, N_RUNS, p_dist).pvalue < 1e-9, (p_time, p_dist)
