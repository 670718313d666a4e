"""The compressor rack in the model and the config: sizing, validation, the store preset."""
import dataclasses

import pytest

import refsync
from refsync.errors import InputError
from refsync.model.compressor import Compressor
from refsync.model.config import load_config
from refsync.model.physical import PhysicalParameters

RACK = """preset = "physical"
[compressor]
stages = 4
stage_flow = 0.07
p_on = 1.0
p_off = 0.6
min_step_s = 30
start_stages = 4
"""


def write(tmp_path, text, name="rack.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_four_stages_of_a_quarter_give_the_physical_manifold():
    rack = Compressor.from_stage_flow(4, 0.07, p_on=1.0, p_off=0.6)
    phys = refsync.preset("physical")
    assert rack.alpha(4) == pytest.approx(phys.alpha, rel=1e-14)
    assert rack.beta(4) == pytest.approx(phys.beta, rel=1e-14)
    assert rack.alpha(0) == 0.0
    assert rack.beta(0) == pytest.approx(0.2 / (5 * 4.6), rel=1e-14)


def test_config_rack_matches_the_api(tmp_path):
    plant = load_config(write(tmp_path, RACK))
    assert plant.compressor == Compressor.from_stage_flow(4, 0.07, 1.0, 0.6, 30.0, 4)
    assert plant.alpha == pytest.approx(0.056) and plant.to_dict()["compressor"]["stages"] == 4
    assert "rack of 4 stages" in plant.describe()


def test_config_rack_honours_physical_table(tmp_path):
    plant = load_config(write(tmp_path, RACK + "\n[physical]\nV_suc = 10.0\n"))
    assert plant.compressor.alpha_stage == pytest.approx(0.07 * 4.6 / (10.0 * 4.6))


def test_config_rack_scales_with_the_cases(tmp_path):
    plant = load_config(write(tmp_path, RACK.replace('preset = "physical"',
                                                     'preset = "physical"\nn_cases = 8')))
    # 8 cases sized from 2: V_suc and m_r,const times 4, so the same stage_flow draws 1/4.
    assert plant.compressor.alpha_stage == pytest.approx(0.07 * 4.6 / (20 * 4.6))
    assert plant.compressor.beta_0 == pytest.approx(0.2 / (5 * 4.6))


@pytest.mark.parametrize("line, key, fragment", [
    ("p_off = 1.2", "compressor.p_off", "not below p_on"),
    ("stages = 0", "compressor.stages", "out of range"),
    ("min_step_s = 0", "compressor.min_step_s", "not positive"),
    ("start_stages = 5", "compressor.start_stages", "out of range"),
    ("alpha_stage = 0.1", "compressor.alpha_stage", "given with stage_flow"),
    ("stage_flow = 3.0", "compressor.stage_flow", "too large"),
    ("p_on = 'x'", "compressor.p_on", "not a number"),
])
def test_config_rack_errors_name_the_key(tmp_path, line, key, fragment):
    key_name = line.split(" =")[0]
    text = "\n".join(x for x in RACK.splitlines() if not x.startswith(key_name + " ")) + "\n" + line
    with pytest.raises(InputError) as err:
        load_config(write(tmp_path, text))
    msg = str(err.value)
    assert f"key {key}" in msg and fragment in msg and "\n" not in msg


def test_config_rack_unknown_key_and_manifold(tmp_path):
    with pytest.raises(InputError, match="unknown key 'bogus'"):
        load_config(write(tmp_path, RACK + "bogus = 1\n"))
    with pytest.raises(InputError, match=r"\[manifold\].*given with \[compressor\]"):
        load_config(write(tmp_path, RACK + "[manifold]\nalpha = 0.1\n"))
    with pytest.raises(InputError, match="compressor.stage_flow: missing"):
        load_config(write(tmp_path, RACK.replace("stage_flow = 0.07\n", "")))


def test_rack_coefficients_from_config(tmp_path):
    text = RACK.replace("stage_flow = 0.07", "alpha_stage = 0.014\nbeta_0 = 0.0087\nbeta_stage = -0.0012")
    plant = load_config(write(tmp_path, text))
    assert plant.compressor.beta(2) == pytest.approx(0.0087 - 0.0024)


def test_rack_too_small_for_a_pressure_sensitive_case():
    # A case whose open valve stops cooling at T_u above P* (d > 0): a slow rack lets P rise
    # past P*, which the plant check reports against the compressor.
    base = refsync.preset("physical")
    case = dataclasses.replace(base.cases[0], d=0.01)
    p_star = case.cooling_pressure()
    assert p_star > 0
    plant = base.replace(cases=(case, case))
    fine = Compressor.from_stage_flow(4, 0.07, p_on=p_star / 10, p_off=p_star / 20, min_step_s=0.01)
    plant.with_compressor(fine).validated()
    slow = fine.replace(min_step_s=1e4)
    with pytest.raises(InputError, match="plant compressor: .* too small"):
        plant.with_compressor(slow).validated()


def test_negative_beta_refused():
    rack = Compressor.from_stage_flow(4, 0.07, 1.0, 0.6).replace(beta_stage=-0.01)
    with pytest.raises(InputError, match="compressor.beta_stage.*too negative"):
        refsync.preset("physical").with_compressor(rack).validated()


def test_store_preset_is_feasible_and_sized_from_table_1():
    store = refsync.preset("store").validated()
    phys = refsync.preset("physical")
    rack = store.compressor
    assert store.n_cases == 8 and rack.stages == 4
    # Full rack, every valve open: the two-case plant's pressure.
    m_sum = sum(c.m for c in store.cases)
    p_full = (rack.beta(4) + m_sum) / rack.alpha(4)
    assert p_full == pytest.approx((phys.beta + 2 * phys.cases[0].m) / phys.alpha, rel=1e-12)
    p_lo, p_hi = rack.pressure_range(m_sum)
    assert 0 <= p_lo < rack.p_off < rack.p_on < p_full
    # The open valve cools at T_u at every reachable pressure (d < 0: above P*).
    assert store.cases[0].cooling_pressure() < p_lo
    assert rack.stages * rack.alpha_stage * PhysicalParameters().V_suc * 4 * 4.6 / 4.6 == \
        pytest.approx(4 * 0.28)
    assert "store" in refsync.PRESETS
