"""The rack in the two independent references: solve_ivp (reference/ivp.py) and the generic
hybrid core (model/refrigeration.rack_system), on the issue's 'Done when' run."""
import numpy as np
import pytest

from refsync.hybrid import simulate as hybrid_simulate
from refsync.model.compressor import Compressor
from refsync.model.refrigeration import events_frame, rack_initial_state, rack_system
from refsync.model.presets import preset
from refsync.reference.ivp import simulate_ivp

INIT = [0.0, 2.5, 0.8]


@pytest.fixture(scope="module")
def plant():
    return preset("physical").with_compressor(
        Compressor.from_stage_flow(4, 0.07, p_on=1.0, p_off=0.6, min_step_s=30.0, start_stages=4))


@pytest.fixture(scope="module")
def reference(plant):
    return simulate_ivp(plant, 5000.0, INIT)


def test_reference_and_hybrid_core_agree(plant, reference):
    traj = hybrid_simulate(rack_system(plant), rack_initial_state(plant, INIT), 5000.0)
    hybrid = events_frame(traj)
    assert len(hybrid) == len(reference) > 100
    for col in ("case", "valve", "stages", "j"):
        np.testing.assert_array_equal(hybrid[col].to_numpy(), reference[col].to_numpy())
    np.testing.assert_allclose(hybrid["t"], reference["t"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(hybrid["P"], reference["P"], rtol=0, atol=1e-8)


def test_controller_semantics_hold_in_the_reference(plant, reference):
    rack = plant.compressor
    ev = reference
    stage = ev[ev["case"] == 0]
    # The first change comes at once when due (no change before t0): P fell to p_off.
    assert stage["valve"].iloc[0] == 0 and stage["P"].iloc[0] == pytest.approx(rack.p_off)
    gaps = np.diff(stage["t"].to_numpy())
    assert gaps.min() >= rack.min_step_s - 1e-9
    for (_, row), gap_before in zip(stage.iterrows(), np.r_[np.inf, gaps]):
        if row["valve"] == 1:
            assert row["P"] >= rack.p_on - 1e-9  # a start needs P >= p_on
        else:
            assert row["P"] <= rack.p_off + 1e-9  # a stop needs P <= p_off
        if gap_before > rack.min_step_s + 1e-6:  # not delayed by the timer: at the threshold
            level = rack.p_on if row["valve"] == 1 else rack.p_off
            assert row["P"] == pytest.approx(level, abs=1e-9)
    # Stages change by one per row, valve rows keep them.
    s = np.r_[rack.start_stages, ev["stages"].to_numpy()]
    step = np.diff(s)
    is_stage = ev["case"].to_numpy() == 0
    np.testing.assert_array_equal(step[is_stage], np.where(ev["valve"][is_stage] == 1, 1, -1))
    assert (step[~is_stage] == 0).all()


def test_start_stages_argument(plant):
    ev = simulate_ivp(plant, 200.0, INIT, stages=0)
    assert ev["stages"].iloc[0] in (0, 1)
    with pytest.raises(Exception, match="argument stages"):
        simulate_ivp(plant, 200.0, INIT, stages=9)


def test_kernel_matches_the_solve_ivp_reference(plant, reference):
    """The issue's 'Done when': the compiled kernel's events (time, case, valve, stages) equal
    the independent solve_ivp reference's to 1e-6 s."""
    import refsync
    from refsync import simulation
    for kernel in ("auto", "dense"):
        old = simulation.KERNEL
        simulation.KERNEL = kernel
        try:
            ev = refsync.simulate(plant, 5000.0, [INIT], progress=False).events
        finally:
            simulation.KERNEL = old
        assert len(ev) == len(reference)
        for col in ("case", "valve", "stages", "j"):
            np.testing.assert_array_equal(ev[col].to_numpy(), reference[col].to_numpy())
        np.testing.assert_allclose(ev["t"], reference["t"], rtol=0, atol=1e-6)


def test_rack_orbit_against_the_reference(plant):
    """find_orbit with a rack: period and offset multiplier checked on solve_ivp runs."""
    from refsync.analysis.orbit import find_orbit, opening_lags
    orbit = find_orbit(plant)
    assert orbit.method == "rack-section" and orbit.stable
    rack = plant.compressor
    # Period: late openings of case 1 in the reference from the same synchronized start.
    ref = simulate_ivp(plant, 40 * orbit.period_s, [0.0, 0.0, rack.p_off])
    opens = ref[(ref["case"] == 1) & (ref["valve"] == 1)]["t"].to_numpy()
    assert np.diff(opens)[-5:] == pytest.approx([orbit.period_s] * 5, abs=1e-6)
    # Multiplier: lag ratios of an offset case 2 in the reference.
    start = list(orbit.cut_out_state)
    start[1] += 1e-5
    ref = simulate_ivp(plant, 12 * orbit.period_s, start, stages=int(ref["stages"].iloc[-1]))
    lags = opening_lags(ref[ref["case"] >= 1], 2, case=2)
    ratios = lags[3:9] / lags[2:8]
    assert np.median(ratios) == pytest.approx(orbit.offset_multiplier, abs=1e-3)
