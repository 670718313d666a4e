"""The integrated hazard of the ``time`` and ``arclength`` clocks (kernels/hazard.py) against a
30-digit reference on random windows.

kernels/hazard.py represents Lambda(s) = int_{s_in}^{s} c(r) / (eps - u(r)) dr on a case's
window of a mode by a closed form (closed valve, time clock) or by Chebyshev product
integration with the pole at the forced point split off analytically; its stated error bound
is a relative error of a few times TAIL_TOL = 2e-14 on Lambda. Here the reference flow is
written independently in mpmath (closed forms of the affine modes, including the rack's
alpha = 0 mode), Lambda is integrated by mpmath's tanh-sinh quadrature at 30 digits, and the
kernel's Lambda must agree to RTOL = 1e-12 relative at random points of random windows,
including points close to the pole (there Lambda is as sensitive to the pole's position, a
crossing time known to rounding, as w(s) per second: the reference is taken at the same
distance from its own 30-digit pole, which must agree with the kernel's to 1e-14); its
inverse (the switching time for a target E) must give Lambda_ref = E to the same accuracy.
The dense kernel's lazy path (:func:`refsync.kernels.hazard.hazard_represent`: pieces from
s_in only up to the switching or a cap) is checked the same way.
"""
import math

import mpmath as mp
import numpy as np
import pytest

import refsync
import refsync.simulation as S
from refsync.kernels import hazard as H
from refsync.kernels.layout import CASE_M, CASE_TL, CASE_TU
from refsync.kernels.rack import mode_coeffs

RTOL = 1e-12
CLOCKS = {"time": H.CLOCK_TIME, "arclength": H.CLOCK_ARCLENGTH}


class MpFlow:
    """x(s) of one mode at 30 digits: P = A + B e^{-alpha s} (alpha > 0) or B + A s."""

    def __init__(self, cs, T0, V, A, B, alpha):
        self.cs, self.T0, self.V = cs, [mp.mpf(float(t)) for t in T0], V
        self.A, self.B, self.alpha = mp.mpf(float(A)), mp.mpf(float(B)), mp.mpf(float(alpha))

    def P(self, s):
        if self.alpha == 0:
            return self.B + self.A * s
        return self.A + self.B * mp.e ** (-self.alpha * s)

    def dP(self, s):
        return self.A if self.alpha == 0 else -self.alpha * self.B * mp.e ** (-self.alpha * s)

    def T(self, q, s):
        a, b, k, g, f = (mp.mpf(float(v)) for v in self.cs[q, :5])
        T0 = self.T0[q]
        if not self.V[q]:
            return b / a + (T0 - b / a) * mp.e ** (-a * s)
        ek = mp.e ** (-k * s)
        if self.alpha == 0:  # P = B + A s: Duhamel in closed form
            return (T0 * ek + (g * self.B + f) * (1 - ek) / k
                    + g * self.A * (s - (1 - ek) / k) / k)
        al = self.alpha
        return (T0 * ek + (g * self.A + f) * (1 - ek) / k
                + g * self.B * (mp.e ** (-al * s) - ek) / (k - al))

    def rate(self, q, s):
        a, b, k, g, f = (mp.mpf(float(v)) for v in self.cs[q, :5])
        if not self.V[q]:
            return -a * self.T(q, s) + b
        return -k * self.T(q, s) + g * self.P(s) + f

    def speed(self, s):
        acc = self.dP(s) ** 2
        for q in range(len(self.V)):
            acc += self.rate(q, s) ** 2
        return mp.sqrt(acc)


def w_ref(flow, i, clock, thr, direction, eps, r):
    u = direction * (flow.T(i, r) - mp.mpf(float(thr)))
    c = 1 if clock == "time" else flow.speed(r)
    return c / (mp.mpf(float(eps)) - u)


def lam_ref(flow, i, clock, thr, direction, eps, s_in, s):
    """30-digit Lambda on [s_in, s]; the interval is cut geometrically towards s, which may lie
    close to the pole (tanh-sinh converges slowly near a singularity outside the interval)."""
    a, b = mp.mpf(float(s_in)), mp.mpf(s)
    pts = [a] + [b - (b - a) * mp.mpf(10) ** (-j) for j in range(1, 10)] + [b]
    return mp.quad(lambda r: w_ref(flow, i, clock, thr, direction, eps, r), pts)


def random_windows(preset, n_cases, alpha_zero, seed, count):
    """(cs, T, V, A, B, alpha, i) for random states whose case i enters its band in the mode."""
    rng = np.random.default_rng(seed)
    plant = refsync.preset(preset, n_cases=n_cases)
    N = plant.n_cases
    cs, stages, _ = S.pack_plant(plant, np.full(N, 0.1))
    out = []
    while len(out) < count:
        V = rng.integers(0, 2, N).astype(np.int8)
        T = np.where(V == 1, cs[:, CASE_TL] + rng.uniform(-0.1, 1.5, N),
                     cs[:, CASE_TU] - rng.uniform(-0.1, 1.0, N))
        P = rng.uniform(0.5, 12.0)
        alpha = 0.0 if alpha_zero else stages[0, 0]
        forcing = stages[0, 1] + float(cs[:, CASE_M] @ V)
        A, B = mode_coeffs(P, alpha, forcing)
        i = int(rng.integers(N))
        direction = -1.0 if V[i] else 1.0
        thr = cs[i, CASE_TL] if V[i] else cs[i, CASE_TU]
        s_in, s_out, _ = H.clock_window(i, T, V, cs, thr, direction, 0.1, A, B, alpha)
        if s_in < math.inf and s_out < math.inf and s_out > s_in:
            out.append((cs, T, V, A, B, alpha, i))
    return out


CASES = [("paper", None, False, 1), ("physical", 3, False, 2), ("paper", None, True, 3)]


@pytest.mark.parametrize("clock", sorted(CLOCKS))
@pytest.mark.parametrize("preset,n_cases,alpha_zero,seed", CASES)
def test_cumulative_hazard_matches_30_digit_reference(clock, preset, n_cases, alpha_zero, seed):
    mp.mp.dps = 30
    rng = np.random.default_rng(100 + seed)
    row = np.zeros(H.HZ_COLS)
    worst = 0.0
    for cs, T, V, A, B, alpha, i in random_windows(preset, n_cases, alpha_zero, seed, 4):
        direction = -1.0 if V[i] else 1.0
        thr = cs[i, CASE_TL] if V[i] else cs[i, CASE_TU]
        s_in, s_out, forced = H.hazard_build(row, i, CLOCKS[clock], T, V, cs, thr, direction,
                                             0.1, A, B, alpha)
        flow = MpFlow(cs, T, V, A, B, alpha)
        shift = mp.mpf(0)
        if forced:
            s_f = mp.findroot(lambda r: mp.mpf("0.1") - direction * (flow.T(i, r) - thr),
                              mp.mpf(s_out))
            shift = s_f - mp.mpf(H.hazard_pole(row))
            assert abs(float(shift)) <= 1e-14 * s_out
        # Points across the window and close to its end (the pole of a forced window).
        fr = np.concatenate([rng.uniform(0.05, 0.95, 2), [1 - 1e-3, 1 - 1e-5]])
        for x in fr:
            s = s_in + x * (s_out - s_in)
            got = H.hazard_cum(row, s)
            # Near the pole Lambda is as sensitive to the pole's position (the forced
            # crossing time, computed to rounding by kernels/flows.py) as w(s) per second:
            # compare at the same distance from the 30-digit pole s_f as s is from the kernel's.
            ref = float(lam_ref(flow, i, clock, thr, direction, 0.1, s_in, mp.mpf(s) + shift))
            tol = RTOL * ref
            worst = max(worst, abs(got - ref) / tol)
            assert abs(got - ref) <= tol, (clock, preset, i, V, x, got, ref, tol)
        # The inverse: the switching time for a target E inside the window's range.
        E = H.hazard_cum(row, s_in + 0.7 * (s_out - s_in))
        s_sw = H.hazard_solve(row, E)
        ref = float(lam_ref(flow, i, clock, thr, direction, 0.1, s_in, mp.mpf(s_sw) + shift))
        assert abs(ref - E) <= RTOL * E
    assert worst <= 1.0


def test_closed_valve_time_clock_is_the_closed_form():
    """The closed valve under the time clock takes the closed-form path, and its switching
    time for E is where the closed form Lambda(u) of tests/test_noise_clocks.py reaches E."""
    plant = refsync.preset("paper")
    cs, stages, _ = S.pack_plant(plant, np.full(2, 0.1))
    T = np.array([4.0, 4.5])
    V = np.zeros(2, dtype=np.int8)
    A, B = mode_coeffs(3.0, stages[0, 0], stages[0, 1])
    row = np.zeros(H.HZ_COLS)
    s_in, s_out, forced = H.hazard_build(row, 0, H.CLOCK_TIME, T, V, cs, 5.0, 1.0, 0.1, A, B,
                                         stages[0, 0])
    assert row[H.HZ_KIND] == H.KIND_CLOSED_TIME and forced
    a, b = cs[0, 0], cs[0, 1]
    c0 = b - a * 5.0
    for E in (0.1, 1.0, 5.0):
        s = H.hazard_solve(row, E)
        u = b / a + (4.0 - b / a) * math.exp(-a * s) - 5.0
        lam = (math.log(0.2 / (0.1 - u)) - math.log((c0 + a * 0.1) / (c0 - a * u))) / (c0 - a * 0.1)
        assert lam == pytest.approx(E, rel=1e-12)


@pytest.mark.parametrize("clock", sorted(CLOCKS))
@pytest.mark.parametrize("preset,n_cases,alpha_zero,seed", CASES)
def test_lazy_representation_up_to_the_switching_or_the_cap(clock, preset, n_cases,
                                                             alpha_zero, seed):
    """The dense kernel's path (hazard_represent with a need and a cap): pieces are built from
    s_in only as far as needed. The switching time it returns must give Lambda_ref = need
    (30 digits) to RTOL; with a cap inside the window and a need beyond it, it must return no
    switching and represent Lambda correctly up to the cap."""
    mp.mp.dps = 30
    rng = np.random.default_rng(200 + seed)
    row = np.zeros(H.HZ_COLS)
    for cs, T, V, A, B, alpha, i in random_windows(preset, n_cases, alpha_zero, seed, 3):
        direction = -1.0 if V[i] else 1.0
        thr = cs[i, CASE_TL] if V[i] else cs[i, CASE_TU]
        s_in, s_out, forced = H.clock_window(i, T, V, cs, thr, direction, 0.1, A, B, alpha)
        r0 = np.empty(len(T))
        H.speed_rates(r0, T, V, cs, A, B, alpha)
        flow = MpFlow(cs, T, V, A, B, alpha)
        shift = mp.mpf(0)
        if forced:
            s_f = mp.findroot(lambda r: mp.mpf("0.1") - direction * (flow.T(i, r) - thr),
                              mp.mpf(s_out))
            shift = s_f - mp.mpf(s_out)

        def stretch(x):
            # The kernel's window [s_in, s_out] onto the reference's [s_in, s_f]: the same
            # point near s_in, the same distance from the pole near it (see above).
            return mp.mpf(x) + shift * (mp.mpf(x) - s_in) / (s_out - s_in)
        full = float(lam_ref(flow, i, clock, thr, direction, 0.1, s_in, mp.mpf(s_out) + shift)
                     ) if not forced else math.inf
        for need in rng.exponential(1.0, 2):
            s_sw, s_stop = H.hazard_represent(row, i, CLOCKS[clock], T, V, cs, r0, thr,
                                              direction, 0.1, A, B, alpha, s_in, s_out,
                                              forced, need, math.inf)
            if need > full:
                assert s_sw == math.inf
                continue
            assert s_in <= s_sw <= s_out
            assert abs(H.hazard_cum(row, s_sw) - need) <= RTOL * need
            ref = float(lam_ref(flow, i, clock, thr, direction, 0.1, s_in, stretch(s_sw)))
            assert abs(ref - need) <= RTOL * need, (clock, preset, need, ref)
        cap = s_in + 0.4 * (s_out - s_in)
        at_cap = float(lam_ref(flow, i, clock, thr, direction, 0.1, s_in, stretch(cap)))
        s_sw, s_stop = H.hazard_represent(row, i, CLOCKS[clock], T, V, cs, r0, thr, direction,
                                          0.1, A, B, alpha, s_in, s_out, forced,
                                          2.0 * at_cap + 1.0, cap)
        # No switching before the cap (a piece that comes close to the pole may run on to
        # it, and then the switching beyond the cap is found, and must be right).
        assert s_stop == math.inf and row[H.HZ_S_OUT] >= cap
        assert s_sw == math.inf or (s_sw > cap and abs(H.hazard_cum(row, s_sw) - 2.0 * at_cap
                                                       - 1.0) <= RTOL * (2.0 * at_cap + 1.0))
        got = H.hazard_cum(row, cap)
        assert abs(got - at_cap) <= RTOL * at_cap
