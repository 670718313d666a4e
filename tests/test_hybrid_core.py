"""The generic hybrid core (P, S, R): affine modes, facets, resets, hybrid time domains and
the reference simulator, on a 1-D thermostat (a non-refrigeration instance) and on the
refrigeration instance."""
import dataclasses
import math

import numpy as np
import pytest

import refsync
from refsync import hybrid
from refsync.errors import ZenoError
from refsync.hybrid import AffineMode, Facet, HybridSystem, Reset
from refsync.model.refrigeration import events_frame, refrigeration_system

# A thermostat: heater "on" drives the room to 30 degC, "off" to 0 degC, rate 1e-3 1/s,
# band [18, 22] degC.
RATE, HOT, LOW, HIGH = 1e-3, 30.0, 18.0, 22.0


def thermostat(low=LOW, high=HIGH):
    modes = {"on": AffineMode([[-RATE]], [RATE * HOT]), "off": AffineMode([[-RATE]], [0.0])}
    guards = {"on": (Facet(0, high, +1, key="cut-out"),), "off": (Facet(0, low, -1, key="cut-in"),)}
    return HybridSystem(1, mode=modes.__getitem__, facets=guards.__getitem__,
                        reset=lambda mode, facet: Reset("off" if mode == "on" else "on"),
                        state_names=["T"], name="thermostat")


# --- building blocks -----------------------------------------------------------------------

def test_affine_mode_flow_closed_form():
    mode = AffineMode([[-RATE]], [RATE * HOT])
    for s in (0.0, 1.0, 693.0, 1e5):
        assert math.isclose(mode.flow([LOW], s)[0], HOT + (LOW - HOT) * math.exp(-RATE * s),
                            rel_tol=1e-14)
    grid = mode.flow_grid([LOW], 10.0, 50)
    assert np.allclose(grid[:, 0], [mode.flow([LOW], 10.0 * k)[0] for k in range(51)],
                       rtol=1e-13, atol=0)
    assert np.allclose(mode.vector_field([LOW]), [RATE * (HOT - LOW)])
    with pytest.raises(ValueError):
        AffineMode(np.eye(2), [1.0, 2.0, 3.0])


def test_affine_mode_singular_and_defective_matrices():
    """The augmented exponential needs no inverse of A: a pure integrator (A = 0) and a Jordan
    block (double eigenvalue, defective) have exact flows."""
    integ = AffineMode([[0.0]], [2.0])
    assert math.isclose(integ.flow([1.0], 3.0)[0], 7.0, rel_tol=1e-15)
    lam = 0.05
    jordan = AffineMode([[-lam, 1.0], [0.0, -lam]], [0.0, 0.0])
    s = 7.0
    x = jordan.flow([0.0, 1.0], s)
    assert np.allclose(x, [s * math.exp(-lam * s), math.exp(-lam * s)], rtol=1e-14)


def test_facet_signed_distance_and_reset():
    up, down = Facet(0, 5.0, +1), Facet(1, 0.0, -1)
    x = np.array([4.0, 0.5])
    assert up.distance(x) == -1.0 and not up.reached(x)
    assert down.distance(x) == -0.5
    assert up.distance([6.0, 0.0]) == 1.0 and up.reached([5.0, 0.0])
    with pytest.raises(ValueError):
        Facet(0, 1.0, 0)
    x_new, mode = Reset("b")(x)
    assert mode == "b" and np.array_equal(x_new, x) and x_new is not x
    assert hybrid.flip((0, 1, 0), 1).target == (0, 0, 0)
    moved, _ = Reset("c", map=lambda y: y + 1)(x)
    assert np.array_equal(moved, x + 1)


# --- the thermostat ------------------------------------------------------------------------

def test_thermostat_switching_times_are_exact():
    """Heating 18 -> 22 takes ln(12/8)/rate, cooling 22 -> 18 takes ln(22/18)/rate."""
    t_heat = math.log((HOT - LOW) / (HOT - HIGH)) / RATE
    t_cool = math.log(HIGH / LOW) / RATE
    traj = hybrid.simulate(thermostat(), [LOW], 10 * (t_heat + t_cool), mode0="on")
    times = np.array(traj.times)
    assert traj.n_jumps == 20
    assert traj.modes[:3] == ["on", "off", "on"]
    gaps = np.diff(times)
    assert np.allclose(gaps[0::2], t_heat, rtol=1e-12, atol=0)
    assert np.allclose(gaps[1::2], t_cool, rtol=1e-12, atol=0)
    states = np.array(traj.states)[1:, 0]
    assert np.allclose(states[0::2], HIGH, atol=1e-11)
    assert np.allclose(states[1::2], LOW, atol=1e-11)
    jumps = traj.jumps()
    assert list(jumps.columns) == ["t", "j", "facet", "mode", "T"]
    assert list(jumps["facet"][:2]) == ["cut-out", "cut-in"]


def test_hybrid_time_domain_properties():
    """Intervals [t_j, t_{j+1}] x {j} tile [t0, t_end]; j grows by one per jump; the flow of
    interval j ends where interval j + 1 starts (identity resets); every state lies in its
    mode's domain and every jump lies on the facet that triggered it."""
    system = thermostat()
    traj = hybrid.simulate(system, [20.0], 5000.0, mode0="off", t0=100.0)
    dom = traj.domain()
    assert dom[0][0] == 100.0 and dom[-1][1] == 5000.0
    assert [j for _, _, j in dom] == list(range(traj.n_jumps + 1))
    for (a0, a1, _), (b0, _, _) in zip(dom, dom[1:]):
        assert a0 <= a1 == b0
    for j in range(traj.n_jumps):
        end = system.mode(traj.modes[j]).flow(traj.states[j], traj.times[j + 1] - traj.times[j])
        assert np.allclose(end, traj.states[j + 1], atol=1e-12)
        assert abs(traj.facets[j].distance(end)) < 1e-11
        assert traj.facets[j] in system.facets(traj.modes[j])
    for (t0, t1, j) in dom:
        for t in np.linspace(t0, t1, 5):
            assert system.inside(traj(t, j), traj.modes[j], tol=1e-11)
    assert np.allclose(traj(traj.times[1], 0), traj(traj.times[1], 1))  # same point, two j
    assert traj.final().shape == (1,)


def test_zero_width_band_is_zeno():
    with pytest.raises(ZenoError, match="Zeno"):
        hybrid.simulate(thermostat(low=20.0, high=20.0), [19.0], 1e4, mode0="on")


def test_start_on_a_facet_switches_at_once_and_max_jumps():
    traj = hybrid.simulate(thermostat(), [HIGH], 1e5, mode0="on", max_jumps=3)
    assert traj.times[1] == 0.0 and traj.modes[1] == "off"
    assert traj.n_jumps == 3 and traj.t_end == traj.times[-1]


# --- the refrigeration instance ------------------------------------------------------------

def test_refrigeration_modes_match_the_concise_form(paper):
    """A_delta and B_delta of the paper (Sec. 2) for delta = (1, 0)."""
    a, b, c, d, e = 0.0019, 0.0244, -0.0012, -0.0506, -0.1065
    system = refrigeration_system(paper)
    mode = system.mode((1, 0))
    A = np.array([[-a - c, 0, d], [0, -a, 0], [0, 0, -0.056]])
    B = np.array([b + e, b, 0.0038 + 1.0])
    assert np.allclose(mode.A, A, rtol=1e-15) and np.allclose(mode.B, B, rtol=1e-15)
    facets = system.facets((1, 0))
    assert facets == (Facet(0, 0.0, -1, key=1), Facet(1, 5.0, +1, key=2))
    assert system.reset((1, 0), facets[1]).target == (1, 1)
    assert system.initial_mode([1.0, 2.0, 3.0]) == (0, 0)
    assert system.state_names == ("T_1", "T_2", "P")


def test_modes_are_built_lazily_for_large_n():
    """N = 1000 cases: 2^1000 modes are never enumerated; one is built on request."""
    system = refrigeration_system(refsync.preset("paper", n_cases=1000))
    delta = tuple(int(x) for x in np.random.default_rng(0).integers(0, 2, 1000))
    mode = system.mode(delta)
    assert mode.A.shape == (1001, 1001)
    assert math.isclose(mode.B[-1], 0.0038 + sum(delta) * 2 / 1000, rel_tol=1e-12)
    assert len(system.facets(delta)) == 1000


def test_refrigeration_simultaneous_switchings(paper):
    """From the synchronized cut-out both cases open at one instant and close at one instant:
    one jump per case (j + 1, j + 2), case 1 first, the same t and state."""
    orbit = refsync.find_orbit(paper)
    traj = hybrid.simulate(refrigeration_system(paper), orbit.cut_out_state, 3 * orbit.period_s)
    ev = events_frame(traj)
    assert len(ev) == 12  # 3 periods x jumps_per_period = 2N = 4
    assert list(ev["case"]) == [1, 2] * 6 and list(ev["valve"][:4]) == [1, 1, 0, 0]
    assert list(ev["j"]) == list(range(1, 13))
    assert (ev["t"].to_numpy()[0::2] == ev["t"].to_numpy()[1::2]).all()
    closings = ev["t"][ev["valve"] == 0].to_numpy()[1::2]
    assert np.allclose(np.diff(closings), orbit.period_s, rtol=1e-11)
    assert np.allclose(ev["P"][ev["valve"] == 0], orbit.cut_out_state[-1], rtol=1e-10)


def test_refrigeration_zero_band_is_zeno(paper):
    flat = paper.replace(cases=tuple(dataclasses.replace(c, T_l=5.0) for c in paper.cases))
    with pytest.raises(refsync.InputError):
        refrigeration_system(flat)
    with pytest.raises(ZenoError):
        hybrid.simulate(refrigeration_system(flat, validate=False), [4.0, 4.0, 1.0], 1e4)


def test_refrigeration_trajectory_stays_in_q(physical):
    system = refrigeration_system(physical)
    traj = hybrid.simulate(system, [0.0, 2.5, 0.068], 3000.0)
    assert traj.n_jumps > 10
    for (t0, t1, j) in traj.domain():
        for t in np.linspace(t0, t1, 4):
            x = traj(t, j)
            assert system.inside(x, traj.modes[j], tol=1e-10)
            assert (x[:2] >= -1e-10).all() and (x[:2] <= 5 + 1e-10).all() and x[2] > 0
