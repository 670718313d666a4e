"""The compressor rack in the compiled kernels (issue 10): closed forms at alpha(0) = 0, the
'Done when' run against an independent event loop, both kernels giving the same events, the
event table's stages column and the API around it."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import refsync
import refsync.simulation as S
from refsync.errors import InputError
from refsync.kernels import rack as R
from refsync.model.compressor import Compressor
from refsync.noise.thickening import NoiseSpec
from rack_reference_loop import reference_events

# The issue's [compressor] table: 4 stages of 0.07 m^3/s on the physical plant (Table 1:
# V_suc drho = 5 * 4.6 = 23, a_rho = 4.6, b_rho = 0.4, m_r,const = 0.2 kg/s).
RACK = Compressor(stages=4, alpha_stage=0.07 * 4.6 / 23, beta_0=0.2 / 23,
                  beta_stage=-0.07 * 0.4 / 23, p_on=1.0, p_off=0.6, min_step_s=30,
                  start_stages=4)


def rack_plant():
    return refsync.preset("physical").replace(compressor=RACK)


def run(plant, t_end, init, kernel="auto", **kw):
    old = S.KERNEL
    S.KERNEL = kernel
    try:
        return S.simulate(plant, t_end, [init], threads=1, progress=False, **kw)
    finally:
        S.KERNEL = old


# --- closed forms with no stage running (alpha = 0: P linear in time) -----------------------

K_, G_, F_ = 0.0069, -0.0506, -0.0822   # an open physical case: k = a + c, g = d, f = b + e
P0, C = 0.4, 0.0087 + 0.0435          # bar, bar/s


def t_open_quad(T0, s):
    """T(s) of dT/ds = -k T + g (P0 + C s) + f by quadrature (Duhamel)."""
    val, _ = quad(lambda r: math.exp(-K_ * (s - r)) * (G_ * (P0 + C * r) + F_), 0.0, s,
                  epsabs=1e-14, epsrel=1e-13)
    return T0 * math.exp(-K_ * s) + val


@pytest.mark.parametrize("s", [1e-6, 0.3, 20.0, 400.0])
def test_open_temperature_at_alpha_zero(s):
    assert R.temp_open_lin(3.0, K_, G_, F_, P0, C, s) == pytest.approx(t_open_quad(3.0, s),
                                                                        rel=1e-12, abs=1e-13)
    # the mode dispatch takes this form at alpha = 0 (A = forcing, B = P0)
    A, B = R.mode_coeffs(P0, 0.0, C)
    assert R.m_temp(3.0, 1, 0.0, 0.0, K_, G_, F_, A, B, 0.0, s) == \
        R.temp_open_lin(3.0, K_, G_, F_, P0, C, s)
    assert R.m_pressure(A, B, 0.0, s) == P0 + C * s


def test_lin_int_series_and_closed_form_agree():
    for k in (1e-9, 1e-3, 0.05):
        for s in (0.1, 1.0, 50.0, 1.9, 2.1):
            exact, _ = quad(lambda r: math.exp(-k * (s - r)) * r, 0.0, s, epsrel=1e-14)
            assert R.lin_int(k, s) == pytest.approx(exact, rel=1e-13)


def test_open_crossing_at_alpha_zero():
    # cooling from 3 degrees C towards the level 1 while P rises linearly
    s = R.open_cross_lin(3.0, K_, G_, F_, P0, C, 1.0, -1.0, 0.0)
    root = brentq(lambda u: t_open_quad(3.0, u) - 1.0, 0.0, s * 1.5 + 1.0, xtol=1e-13)
    assert s == pytest.approx(root, abs=1e-9)
    # a rising pressure that stops the cooling before the level (a case with g > 0): never;
    # the critical point is where T' = T'(0) exp(-k s) + g c phi(k, s) vanishes
    assert R.open_cross_lin(3.0, K_, 0.05, -0.01, P0, 0.2, -1.0, -1.0, 0.0) == math.inf
    s_star = R.m_open_critical(3.0, K_, 0.05, -0.01, 0.2, P0, 0.0)
    d0 = -K_ * 3.0 + 0.05 * P0 - 0.01
    assert d0 * math.exp(-K_ * s_star) + 0.05 * 0.2 * (1 - math.exp(-K_ * s_star)) / K_ == \
        pytest.approx(0.0, abs=1e-15)


def test_pressure_reach_and_controller():
    # alpha = 0: P = B + A s reaches p_on = 1 at (1 - 0.4) / 0.05 = 12 s
    assert R.pressure_reach(0.05, 0.4, 0.0, 1.0, 1.0, 0.0) == pytest.approx(12.0, rel=1e-15)
    s, d = R.rack_next(0, 4, math.inf, 0.05, 0.4, 0.0, 1.0, 0.6, 30.0)
    assert (s, d) == (pytest.approx(12.0), 1)
    # the timer holds the start back to its expiry, where the condition still holds
    s, d = R.rack_next(0, 4, 10.0, 0.05, 0.4, 0.0, 1.0, 0.6, 30.0)
    assert (s, d) == (pytest.approx(20.0), 1)
    # alpha > 0, P falling towards Pinf = 0.3 from 0.9: the stop at p_off = 0.6
    A, B = R.mode_coeffs(0.9, 0.05, 0.015)
    s, d = R.rack_next(2, 4, math.inf, A, B, 0.05, 1.0, 0.6, 30.0)
    assert d == -1 and s == pytest.approx(math.log(0.6 / 0.3) / 0.05, rel=1e-13)
    # all stages running and P high: no start possible, no stop due
    assert R.rack_next(4, 4, math.inf, 2.0, 0.5, 0.05, 1.0, 0.6, 30.0)[0] == math.inf


# --- the 'Done when' run against an independent implementation -----------------------------

@pytest.fixture(scope="module")
def reference():
    return np.array(reference_events(rack_plant(), [0.0, 2.5, 0.8], 5000.0))


@pytest.mark.parametrize("kernel", ["dense", "auto"])
def test_done_when_run_matches_independent_loop(reference, kernel):
    res = run(rack_plant(), 5000.0, [0.0, 2.5, 0.8], kernel)
    ev = res.events
    assert list(ev.columns[:6]) == ["trajectory", "t", "j", "case", "valve", "stages"]
    got = ev[["t", "case", "valve", "stages"]].to_numpy()
    assert len(reference) > 150 and (reference[:, 1] == 0).sum() > 50  # the rack acts
    assert got.shape == reference.shape
    np.testing.assert_array_equal(got[:, 1:], reference[:, 1:])
    np.testing.assert_allclose(got[:, 0], reference[:, 0], rtol=0, atol=1e-6)
    assert (ev["j"].to_numpy() == np.arange(1, len(ev) + 1)).all()  # j counts every jump
    assert res.final_stages.tolist() == [int(reference[-1, 3])]
    assert set(np.unique(ev["stages"])) <= set(range(5)) and 0 in set(ev["stages"])
    # open valves with no stage running: the alpha = 0 closed forms are exercised
    assert ((ev["case"] > 0) & (ev["valve"] == 1) & (ev["stages"] == 0)).any()


@pytest.mark.parametrize("kernel", ["dense", "auto"])
def test_simultaneous_stage_change_and_switching(kernel):
    """At t0 a start is due (P = 1.2 >= p_on, no change yet) and case 1 starts at its cut-in
    temperature: the rack comes first, then the valve, both at t0, one jump each."""
    plant = refsync.preset("physical").replace(compressor=RACK.replace(start_stages=2))
    res = run(plant, 100.0, [5.0, 2.5, 1.2], kernel)
    ev = res.events
    assert ev["t"].iloc[0] == 0.0 and ev["t"].iloc[1] == 0.0
    assert ev[["j", "case", "valve", "stages"]].iloc[:2].to_numpy().tolist() == [[1, 0, 1, 3],
                                                                                 [2, 1, 1, 3]]
    # the next start waits for the timer: not before min_step_s
    later = ev[(ev["case"] == 0) & (ev["t"] > 0)]
    assert len(later) == 0 or later["t"].iloc[0] >= 30.0


# --- API ---------------------------------------------------------------------------------

def test_stages_argument_and_errors():
    plant = rack_plant()
    res = run(plant, 200.0, [0.0, 2.5, 0.8], stages=[0, 4], n=2)
    assert res.init_stages.tolist() == [0, 4]
    first = res.events.groupby("trajectory").first()
    # with no stage running P rises linearly from 0.8: a start at once is due (P < p_on, no),
    # so trajectory 0's first event is the start at P = p_on
    assert first.loc[0, "case"] == 0 and first.loc[0, "valve"] == 1
    assert first.loc[0, "P"] == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(InputError, match="stages"):
        run(plant, 10.0, [0.0, 2.5, 0.8], stages=5)
    with pytest.raises(InputError, match="stages"):
        run(refsync.preset("physical"), 10.0, [0.0, 2.5, 0.8], stages=1)
    with pytest.raises(InputError, match="sampled"):
        run(plant, 10.0, [0.0, 2.5, 0.8], noise=NoiseSpec(0.1, method="sampled", dt=1.0))


def test_no_rack_no_stages_column():
    res = run(refsync.preset("physical"), 500.0, [0.0, 2.5, 0.8])
    assert "stages" not in res.events and res.final_stages is None


# --- both kernels, with noise --------------------------------------------------------------

def grown_rack_plant(N):
    """The physical plant grown to N cases with a 4-stage rack scaled like the manifold."""
    plant = refsync.preset("physical", n_cases=N)
    scale = plant.alpha / 0.056
    rack = Compressor(stages=4, alpha_stage=plant.alpha / 4, beta_0=0.2 / 23 * scale,
                      beta_stage=-0.07 * 0.4 / 23 * scale, p_on=1.0, p_off=0.6,
                      min_step_s=30, start_stages=2)
    return plant.replace(compressor=rack)


@pytest.mark.parametrize("N,eps,t_end", [(2, 0.1, 20000.0), (2, 0.0, 20000.0), (12, 0.1, 8000.0)])
def test_dense_and_queue_kernels_agree_with_a_rack(N, eps, t_end):
    plant = rack_plant() if N == 2 else grown_rack_plant(N)
    from refsync.benchmarking import spread_start
    init = [0.0, 2.5, 0.8] if N == 2 else spread_start(plant)
    kw = dict(noise=NoiseSpec(epsilon=eps), n=3, seed=11)
    dense = run(plant, t_end, init, "dense", **kw)
    assert S.LAST_KERNEL_STATS["kernel"] == "dense"
    queue = run(plant, t_end, init, "auto", **kw)
    assert S.LAST_KERNEL_STATS["kernel"] == "queue"
    a, b = dense.events, queue.events
    assert (a["case"] == 0).sum() > 20 and (a["case"] > 0).sum() > 20
    assert len(a) == len(b)
    for c in ("trajectory", "j", "case", "valve", "stages"):
        np.testing.assert_array_equal(a[c].to_numpy(), b[c].to_numpy(), err_msg=c)
    np.testing.assert_allclose(a["t"].to_numpy(), b["t"].to_numpy(), rtol=0, atol=1e-9)
    cols = [f"T_{i}" for i in range(1, N + 1)] + ["P"]
    np.testing.assert_allclose(a[cols].to_numpy(), b[cols].to_numpy(), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(dense.final_stages, queue.final_stages)
    np.testing.assert_allclose(dense.final, queue.final, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kernel", ["dense", "auto"])
def test_chunked_run_equals_one_call_with_a_rack(kernel):
    """The timer and the stage count survive the driver's buffer flushes (the kernel returns
    and resumes): the dense kernel resumes bit for bit; the event-queue kernel rebuilds its
    lazy states at each call, so its times agree to rounding."""
    plant = rack_plant()
    kw = dict(noise=NoiseSpec(epsilon=0.1), n=2, seed=5)
    one = run(plant, 6000.0, [0.0, 2.5, 0.8], kernel, **kw)
    old = S.EVENTS_PER_CALL
    S.EVENTS_PER_CALL = 7   # forces many buffer-full returns
    try:
        many = run(plant, 6000.0, [0.0, 2.5, 0.8], kernel, **kw)
    finally:
        S.EVENTS_PER_CALL = old
    assert len(one.events) == len(many.events) > 100
    ints = ["trajectory", "j", "case", "valve", "stages"]
    np.testing.assert_array_equal(one.events[ints].to_numpy(), many.events[ints].to_numpy())
    reals = ["t", "T_1", "T_2", "P"]
    if kernel == "dense":
        np.testing.assert_array_equal(one.events[reals].to_numpy(), many.events[reals].to_numpy())
    else:
        np.testing.assert_allclose(one.events[reals].to_numpy(), many.events[reals].to_numpy(),
                                   rtol=0, atol=1e-9)


def test_sync_measures_skip_the_rack_rows():
    """Cooling episodes of a run with a rack: stage changes change no valve; those inside an
    episode count in its peak, those between episodes belong to none."""
    from refsync.analysis.sync import cooling_episodes, pair_open_share
    res = run(rack_plant(), 5000.0, [0.0, 2.5, 0.8])
    ev = res.events
    valves = ev[ev["case"] > 0]
    ep = cooling_episodes(ev, 2, init_valves=[0, 0])
    ep_v = cooling_episodes(valves.drop(columns="stages"), 2, init_valves=[0, 0])
    assert len(ep) == len(ep_v) > 10
    np.testing.assert_array_equal(ep["start_s"], ep_v["start_s"])
    np.testing.assert_array_equal(ep["end_s"], ep_v["end_s"])
    np.testing.assert_array_equal(ep["n_opened"], ep_v["n_opened"])
    assert (ep["peak_P"].to_numpy() >= ep_v["peak_P"].to_numpy()).all()
    # the peak is the largest P at the events inside the episode, stage changes included
    for row in ep.itertuples():
        inside = ev[(ev["t"] >= row.start_s) & (ev["t"] <= row.end_s)]
        assert row.peak_P == inside["P"].max()
    np.testing.assert_array_equal(pair_open_share(ev, 2, 5000.0, init_valves=[0, 0]),
                                  pair_open_share(valves.drop(columns="stages"), 2, 5000.0,
                                                  init_valves=[0, 0]))


def test_time_clock_queue_matches_dense_with_rack():
    """With the rack (modes with alpha = 0 included when no stage runs), the time clock in
    the event queue gives the dense kernel's events up to rounding."""
    kw = dict(noise=NoiseSpec(epsilon=0.2, clock="time"), seed=4)
    dense = run(rack_plant(), 3000.0, [0.0, 2.5, 0.8], kernel="dense", **kw)
    queue = run(rack_plant(), 3000.0, [0.0, 2.5, 0.8], **kw)
    assert S.LAST_KERNEL_STATS["kernel"] == "queue"
    a, b = dense.events, queue.events
    assert len(a) == len(b) > 50
    for col in ("j", "case", "valve", "stages"):
        np.testing.assert_array_equal(a[col].values, b[col].values, err_msg=col)
    np.testing.assert_allclose(a["t"].values, b["t"].values, rtol=0, atol=1e-9)


@pytest.mark.parametrize("clock", ["distance", "time", "arclength"])
def test_controller_semantics_in_the_event_table(clock):
    """Every stage change is a crossing of p_on (start) / p_off (stop) after the timer ran
    out, or the timer's expiry with the condition holding; every valve switching lies in the
    eps-neighbourhood of its facet. With noise on every clock (the event queue for distance
    and time, the dense kernel for arclength)."""
    eps = 0.2
    res = run(rack_plant(), 3000.0, [0.0, 2.5, 0.8], noise=NoiseSpec(epsilon=eps, clock=clock),
              seed=3)
    ev = res.events
    rack = ev[ev["case"] == 0]
    assert len(rack) > 20
    t_last = -math.inf
    stages = RACK.start_stages
    for row in rack.itertuples():
        start = row.valve == 1
        assert row.stages == stages + (1 if start else -1)
        level = RACK.p_on if start else RACK.p_off
        at_crossing = abs(row.P - level) <= 1e-9
        at_expiry = abs(row.t - (t_last + RACK.min_step_s)) <= 1e-9 and \
            (row.P >= level - 1e-12 if start else row.P <= level + 1e-12)
        assert at_crossing or at_expiry, row
        assert row.t - t_last >= RACK.min_step_s - 1e-9
        t_last, stages = row.t, row.stages
    valves = ev[ev["case"] > 0]
    for i, c in enumerate(rack_plant().cases, start=1):
        v_i = valves[valves["case"] == i]
        T = v_i[f"T_{i}"].to_numpy()
        opened = v_i["valve"].to_numpy() == 1
        assert (np.abs(T[opened] - c.T_u) <= eps + 1e-9).all()
        assert (np.abs(T[~opened] - c.T_l) <= eps + 1e-9).all()
    assert res.final_stages[0] == stages
