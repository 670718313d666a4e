"""The ``time`` and ``arclength`` clocks: switching points follow the law the integrated hazard
predicts along the trajectory.

Algorithm 7.4.III draws E ~ Exp(1) when a facet becomes active and switches when the hazard
integrated along the trajectory, Lambda, reaches E. So for every switching of case i,
Lambda_i accumulated from the moment its facet became active (its previous switching, or
t0) up to the switching equals the E that was drawn: the Lambda's of all switchings are iid
Exp(1) (the random time change theorem), whatever the trajectory did meanwhile.

The tests recompute Lambda independently of the kernel: between two recorded events the mode
is fixed and the flow is affine, so the reference below writes it in closed form (numpy) from
the recorded state and integrates h(u_i) * d(clock)/dt with ``scipy.integrate.quad``:
d(clock)/dt = 1 for ``time`` and |dx/dt| in (T_1, ..., T_N, P) space for ``arclength`` (the
other cases' temperatures and the pressure move too, which is why this needs the full flow).

For the opening facet the closed flow dT/dt = -a T + b does not depend on P, so for the
``time`` clock Lambda is a closed-form function of the offset u alone,

    Lambda(u) = [log(2 eps / (eps - u)) - log((c0 + a eps) / (c0 - a u))] / (c0 - a eps),
    c0 = b - a T_u,

and the opening offsets have the CDF F(u) = 1 - exp(-Lambda(u)) on [-eps, eps].

Every test uses a fixed seed, so it is deterministic; the significance level ALPHA = 1e-3 of
each Kolmogorov-Smirnov test is the probability that a correct implementation fails it for a
seed drawn at random.
"""
import warnings

import numpy as np
import pytest
from scipy import integrate, optimize, stats

import refsync
from refsync import CaseParameters, NoiseSpec, Plant
from refsync.model.presets import PAPER_CASE

ALPHA = 1e-3  # per KS test: false-failure rate for a random seed


# --------------------------------------------------------------------------------------------
# Reference closed-form flow of one mode (numpy, independent of refsync.kernels.flows)
# --------------------------------------------------------------------------------------------
class ModeFlow:
    """x(s) for s >= 0 in the mode ``valves`` from the state x0 = (T_1..T_N, P)."""

    def __init__(self, arr, alpha, beta, x0, valves):
        N = len(valves)
        self.N = N
        self.valves = np.asarray(valves, dtype=bool)
        self.arr = arr
        self.alpha = alpha
        self.Pinf = (beta + float(np.sum(arr["m"][self.valves]))) / alpha
        self.dP = x0[N] - self.Pinf
        self.T0 = np.asarray(x0[:N], dtype=float)
        # closed: dT/dt = -a T + b;  open: dT/dt = -k T + g P + f
        a, b, k, g, f = arr["a"], arr["b"], arr["k"], arr["g"], arr["f"]
        self.rate = np.where(self.valves, k, a)
        self.Teq = np.where(self.valves, (g * self.Pinf + f) / k, b / a)
        # forced part of the open flow from the decaying pressure: C exp(-alpha s)
        self.C = np.where(self.valves, g * self.dP / (k - alpha), 0.0)

    def P(self, s):
        return self.Pinf + self.dP * np.exp(-self.alpha * s)

    def T(self, s, i):
        C = self.C[i]
        return (self.Teq[i] + C * np.exp(-self.alpha * s)
                + (self.T0[i] - self.Teq[i] - C) * np.exp(-self.rate[i] * s))

    def Tdot(self, s, i):
        C = self.C[i]
        return (-self.alpha * C * np.exp(-self.alpha * s)
                - self.rate[i] * (self.T0[i] - self.Teq[i] - C) * np.exp(-self.rate[i] * s))

    def speed(self, s):
        acc = (self.alpha * self.dP * np.exp(-self.alpha * s)) ** 2
        for q in range(self.N):
            acc += self.Tdot(s, q) ** 2
        return np.sqrt(acc)


def _facet(arr, valves, i):
    """(direction, threshold): u_i = direction * (T_i - threshold)."""
    return (-1.0, arr["T_l"][i]) if valves[i] else (1.0, arr["T_u"][i])


def segment_hazard(flow, i, duration, eps, clock, direction, thr):
    """int_0^duration h(u_i(x(s))) d(clock)(s) along one mode (inf once u_i reaches eps)."""
    u = lambda s: direction * (flow.T(s, i) - thr)  # noqa: E731
    # T_i has at most one critical point in a mode: split there into monotone pieces.
    cuts = [0.0, duration]
    d0, d1 = flow.Tdot(0.0, i), flow.Tdot(duration, i)
    if d0 * d1 < 0:
        cuts.insert(1, optimize.brentq(lambda s: flow.Tdot(s, i), 0.0, duration, xtol=1e-14))
    total = 0.0
    for p0, p1 in zip(cuts[:-1], cuts[1:]):
        if max(u(p0), u(p1)) >= eps:
            # past the forced point (the sampled method overshoots it): the hazard is infinite
            return np.inf
        u0, u1 = u(p0) + eps, u(p1) + eps
        if u0 < 0 and u1 < 0:
            continue
        lo, hi = p0, p1
        if u0 < 0 or u1 < 0:
            r = optimize.brentq(lambda s: u(s) + eps, p0, p1, xtol=1e-14, rtol=1e-15)
            lo, hi = (r, p1) if u0 < 0 else (p0, r)
        if hi <= lo:
            continue
        if clock == "time":
            w = lambda s: 1.0 / (eps - u(s))  # noqa: E731
        else:
            w = lambda s: flow.speed(s) / (eps - u(s))  # noqa: E731
        with warnings.catch_warnings():
            # quad warns of roundoff when a (sampled-method) switching lies within ~1e-9 of
            # the pole at u = eps; the value is still accurate far beyond what KS resolves.
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            val, _ = integrate.quad(w, lo, hi, epsabs=1e-13, epsrel=1e-11, limit=200)
        total += val
    return total


def integrated_hazards(plant, run, eps, clock):
    """Lambda of every switching, keyed by (case (1-based), new valve)."""
    arr = plant.as_arrays()
    N = plant.n_cases
    eps = np.broadcast_to(np.asarray(eps, dtype=float), (N,))
    cols = [f"T_{i}" for i in range(1, N + 1)] + ["P"]
    out = {}
    t0 = run.provenance["t0"]
    for r, ev in run.events.groupby("trajectory", sort=True):
        x = run.init[r].copy()
        valves = run.init_valves[r].astype(bool).copy()
        t_prev = t0
        lam = np.zeros(N)
        for t, q, val, xs in zip(ev["t"].to_numpy(), ev["case"].to_numpy() - 1,
                                 ev["valve"].to_numpy(), ev[cols].to_numpy()):
            dur = t - t_prev
            if dur > 0:
                flow = ModeFlow(arr, plant.alpha, plant.beta, x, valves)
                for i in range(N):
                    direction, thr = _facet(arr, valves, i)
                    lam[i] += segment_hazard(flow, i, dur, eps[i], clock, direction, thr)
            out.setdefault((q + 1, int(val)), []).append(lam[q])
            lam[q] = 0.0
            valves[q] = bool(val)
            x = xs
            t_prev = t
    return {key: np.array(v) for key, v in out.items()}


def _paper_single():
    return Plant(cases=(PAPER_CASE,), alpha=0.056, beta=0.0038, name="paper, one case")


def _heterogeneous():
    """Three different cases (bands, loads, valve strengths) on one manifold."""
    c1 = PAPER_CASE
    c2 = CaseParameters(a=0.0025, b=0.03, c=-0.001, d=-0.045, e=-0.12, T_l=-1.0, T_u=3.0, m=0.6)
    c3 = CaseParameters(a=0.0015, b=0.02, c=0.0005, d=-0.06, e=-0.09, T_l=1.0, T_u=7.0, m=0.8)
    return Plant(cases=(c1, c2, c3), alpha=0.056, beta=0.0038, name="heterogeneous")


# --------------------------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------------------------
def _lambda_open_time(u, eps, a, b, Tu):
    """Closed-form time-clock Lambda(u) of the opening facet (see the module docstring)."""
    c0 = b - a * Tu
    u = np.clip(u, -eps, eps)
    with np.errstate(divide="ignore"):
        lam = np.log(2 * eps / (eps - u)) - np.log((c0 + a * eps) / (c0 - a * u))
    return lam / (c0 - a * eps)


def test_closed_form_time_hazard_matches_quadrature():
    """The closed-form Lambda(u) of the opening facet equals quad along the reference flow."""
    c = PAPER_CASE
    eps = 0.3
    for u_end in (-0.29, 0.0, 0.25, 0.299):
        # time for the closed flow to go from T_u - eps to T_u + u_end
        Ts = c.b / c.a
        s_end = np.log((Ts - (c.T_u - eps)) / (Ts - (c.T_u + u_end))) / c.a
        T = lambda s: Ts + (c.T_u - eps - Ts) * np.exp(-c.a * s)  # noqa: E731
        ref, _ = integrate.quad(lambda s: 1.0 / (eps - (T(s) - c.T_u)), 0.0, s_end,
                                epsabs=1e-13, epsrel=1e-12, limit=200)
        assert _lambda_open_time(u_end, eps, c.a, c.b, c.T_u) == pytest.approx(ref, rel=1e-9)


def test_time_clock_opening_offsets_closed_form(paper):
    """H0: under the ``time`` clock, case i's opening offsets T_i - T_u at its openings are iid
    with CDF F_i(u) = 1 - exp(-Lambda_i(u)) (closed form above), eps_i = 0.1 and 0.4.

    Test: one-sample KS per case, level ALPHA = 1e-3 each (false-failure rate 1e-3 per case for
    a random seed). About 2,000 openings per case.
    """
    eps = (0.1, 0.4)
    run = refsync.simulate(paper, 1.5e5, [0.0, 2.5, 0.068], noise=NoiseSpec(eps, clock="time"),
                           n=4, seed=20240601, threads=1)
    ev = run.events
    c = PAPER_CASE
    for i, e in enumerate(eps, start=1):
        sel = ev[(ev["case"] == i) & (ev["valve"] == 1)]
        u = sel[f"T_{i}"].to_numpy() - c.T_u
        assert len(u) > 1500
        assert np.all(u >= -e - 1e-12) and np.all(u <= e + 1e-12)
        F = lambda x: 1.0 - np.exp(-_lambda_open_time(x, e, c.a, c.b, c.T_u))  # noqa: E731
        p = stats.kstest(u, F).pvalue
        assert p > ALPHA, f"case {i}: KS p = {p:.3g}"
        # and the law is far from uniform: the time clock piles the offsets up near -eps
        assert stats.kstest(u, "uniform", args=(-e, 2 * e)).pvalue < 1e-10


PIT_SETTINGS = {
    # plant, eps, init, t_end, n
    "paper": (lambda: refsync.preset("paper"), (0.1, 0.3), [0.0, 2.5, 0.068], 6e4, 4),
    "one case": (_paper_single, (0.2,), [2.0, 0.068], 1.2e5, 2),
    "heterogeneous": (_heterogeneous, (0.1, 0.3, 0.5), [0.0, 1.0, 4.0, 0.068], 4e4, 4),
}


@pytest.mark.parametrize("clock", ["time", "arclength"])
@pytest.mark.parametrize("setting", sorted(PIT_SETTINGS))
def test_integrated_hazard_at_switching_is_exponential(setting, clock):
    """H0: the integrated hazard Lambda (against ``clock``) from the activation of a facet to
    its switching, recomputed along the exact flow from the recorded events, is iid Exp(1), for
    every case and both facets (openings and closings), eps differing per case.

    Test: one-sample KS of the Lambda's against Exp(1) per (case, facet), level ALPHA = 1e-3
    each: the false-failure rate for a random seed is 1e-3 per (case, facet), at most
    1 - (1 - 1e-3)^6 = 0.6 % for the three-case plant. At least 300 switchings per group.
    """
    make, eps, init, t_end, n = PIT_SETTINGS[setting]
    plant = make()
    run = refsync.simulate(plant, t_end, init, noise=NoiseSpec(eps, clock=clock), n=n,
                           seed=7 + len(setting), threads=1)
    lams = integrated_hazards(plant, run, eps, clock)
    assert len(lams) == 2 * plant.n_cases
    for (case, valve), lam in sorted(lams.items()):
        assert len(lam) >= 300
        p = stats.kstest(lam, "expon").pvalue
        assert p > ALPHA, f"case {case}, {'opening' if valve else 'closing'}: KS p = {p:.3g}"


def test_reference_detects_a_wrong_clock(paper):
    """Power check of the reference: Lambda computed with the wrong clock is rejected."""
    eps = (0.1, 0.3)
    run = refsync.simulate(paper, 3e4, [0.0, 2.5, 0.068], noise=NoiseSpec(eps, clock="arclength"),
                           n=2, seed=11, threads=1)
    lams = integrated_hazards(paper, run, eps, "time")
    assert stats.kstest(lams[(1, 1)], "expon").pvalue < 1e-6


def _turning_plant():
    """One case whose open-valve temperature rises at low pressure and turns down as P rises:
    started open just inside the closing neighbourhood, it leaves it, turns, and re-enters in
    the same mode (the open flow's one critical point lies after the exit)."""
    c = CaseParameters(a=0.0019, b=0.0244, c=-0.0012, d=-0.0506, e=-0.0214, T_l=0.0, T_u=5.0,
                       m=0.003)
    return Plant(cases=(c,), alpha=0.056, beta=0.0038, name="turning")


def test_reentry_in_the_same_mode_is_not_missed():
    """A trajectory that leaves the closing neighbourhood and re-enters it without a mode change
    must still close within [T_l - eps, T_l + eps], with Lambda ~ Exp(1) (KS, ALPHA = 1e-3)."""
    plant = _turning_plant()
    eps = 0.1
    run = refsync.simulate(plant, 300.0, [0.09, 0.0], valves=[1],
                           noise=NoiseSpec(eps, clock="arclength"), n=300, seed=5, threads=1)
    first = run.events[run.events["j"] == 1]
    assert first["trajectory"].nunique() == 300, "some trajectories never closed"
    assert np.all(first["T_1"].to_numpy() >= -eps - 1e-12)
    lam = integrated_hazards(plant, run, eps, "arclength")[(1, 0)]
    assert stats.kstest(lam, "expon").pvalue > ALPHA
