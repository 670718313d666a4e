"""Plant files: the base preset is explicit, and what a user cannot have meant is rejected or
warned about (docs/config.md)."""
import json
import subprocess
import sys
import warnings

import pytest

from refsync import InputError
from refsync.model.config import ConfigWarning, load_config


def write(tmp_path, text, name="plant.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,words", [
    ('[[cases]]\nT_u = 4.5\n', ["[[cases]]", "n_cases = 1", "[case]"]),
    ('preset = "paper"\n[physical]\nQ_load = 3500.0\n', ["preset", "'paper'", "[physical]"]),
    ('preset = "paper"\nn_cases = 4\n[case]\nT_u = 4.5\n[distribution]\nT_u = { uniform = [4, 5] }\n',
     ["case.T_u", "[distribution]"]),
    ('preset = "paper"\n[[cases]]\nb = 0.025\n[[cases]]\n[distribution]\nb = { normal = [0.025, 0.001] }\n',
     ["cases[1].b", "[distribution]"]),
], ids=["one-cases-table", "preset-and-physical", "case-and-distribution", "cases-and-distribution"])
def test_rejected(tmp_path, text, words):
    with pytest.raises(InputError) as exc:
        load_config(write(tmp_path, text))
    msg = str(exc.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_one_case_plant_when_said(tmp_path):
    plant = load_config(write(tmp_path, 'preset = "paper"\nn_cases = 1\n[[cases]]\nT_u = 4.5\n'))
    assert plant.n_cases == 1 and plant.cases[0].T_u == 4.5


@pytest.mark.parametrize("text,word", [
    ('[case]\nT_u = 4.5\n', "no key preset"),
    ('preset = "paper"\n[distribution]\nT_u = { uniform = [4.5, 5.5] }\n', "without n_cases"),
])
def test_warned(tmp_path, text, word):
    with pytest.warns(ConfigWarning, match=word):
        plant = load_config(write(tmp_path, text))
    assert plant.base == "paper" and plant.n_cases == 2


def test_base_recorded(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigWarning)  # explicit files warn about nothing
        paper = load_config(write(tmp_path, 'preset = "paper"\nn_cases = 4\n', "a.toml"))
        phys = load_config(write(tmp_path, '[physical]\nQ_load = 3500.0\n', "b.toml"))
    assert paper.base == "paper" and paper.to_dict()["base"] == "paper"
    assert phys.base == "physical" and "base physical" in phys.describe()
    # The presets' own provenance is unchanged (no base key).
    import refsync
    assert "base" not in refsync.preset("paper").to_dict()


def cli(*args):
    return subprocess.run([sys.executable, "-m", "refsync.cli.main", *args], capture_output=True,
                          text=True, timeout=300)


def test_check_config_command(tmp_path):
    good = write(tmp_path, 'preset = "paper"\nname = "store"\nn_cases = 10\n[distribution]\n'
                 'seed = 1\nT_u = { uniform = [4.5, 5.5] }\n', "good.toml")
    p = cli("check-config", str(good), "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["base"] == "paper" and rep["n_cases"] == 10 and not rep["identical_cases"]
    assert rep["set_in_file"]["[distribution]"] == ["T_u"] and "a" in rep["from_base"]
    assert rep["sizing"]["m_scale"] == pytest.approx(0.2) and rep["warnings"] == []
    lo, hi = rep["ranges"]["T_u"]
    assert 4.5 <= lo < hi <= 5.5
    p = cli("check-config", str(good))
    assert p.returncode == 0 and "base preset 'paper'" in p.stdout
    implicit = write(tmp_path, '[case]\nT_u = 4.5\n', "implicit.toml")
    p = cli("check-config", str(implicit))
    assert p.returncode == 0 and "refsync: warning:" in p.stderr and "no key preset" in p.stderr
    bad = write(tmp_path, '[[cases]]\nT_u = 4.5\n', "bad.toml")
    p = cli("check-config", str(bad))
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "n_cases = 1" in p.stderr


def test_documented_plant_files_load_without_warnings():
    from pathlib import Path
    files = sorted((Path(__file__).resolve().parents[1] / "docs" / "plants").glob("*.toml"))
    assert len(files) >= 3
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConfigWarning)
        plants = {p.stem: load_config(p) for p in files}
    assert plants["store-10"].n_cases == 10 and not plants["store-10"].identical_cases()
    assert plants["store-1000"].n_cases == 1000
    phys = plants["physical-3500W"]
    assert phys.base == "physical" and phys.alpha == pytest.approx(0.064)
    assert phys.cases[3].T_u == 4.0 and phys.cases[0].m == pytest.approx(1 / 23 / 2)
