"""The model's inputs: the physical derivation (paper, Appendix A, Table 1), TOML parameter
sets, and the CLI's handling of bad input (exit code 2, one line on stderr, no traceback)."""
import math
import subprocess
import sys

import pytest

import refsync
from refsync import InputError
from refsync.model.config import load_config
from refsync.model.physical import PhysicalParameters, derive_coefficients

# Table 1 by hand: D = (1 + UA_ga/UA_aw) M_wall Cp_wall = 1.6 * 260 * 385 = 160160 J/K and
# V_suc drho_suc0 = 5 * 4.6 = 23 kg/bar.
D, V = 160160.0, 23.0
BY_HAND = {
    "a": 300 / D,                               # 1.8731e-3 1/s
    "b": (300 * 3.0 + 3000) / D,                # 2.4351e-2 degC/s
    "c": 500 * (1 + 300 / 500) / D,             # 4.9950e-3 1/s
    "d": 500 * -16.2072 / D,                    # -5.0597e-2 degC/(s bar)
    "e": 500 * (-41.9095 + 3900 / 500) / D,     # -1.0649e-1 degC/s
    "alpha": 0.28 * 4.6 / V,                    # 0.056 1/s
    "beta": (0.2 - 0.28 * 0.4) / V,             # 3.8261e-3 bar/s
    "m": 1.0 / V,                               # 4.3478e-2 bar/s
}
# As printed (paper eq. (RefrigerationApp)), in the convention -delta (c T - d P - e), with the
# number of decimals printed.
PRINTED = {"a": (0.0019, 4), "b": (0.0244, 4), "c": (-0.0012, 4), "d": (-0.0506, 4),
           "e": (-0.1065, 4), "alpha": (0.056, 3), "beta": (0.0038, 4), "m": (1.0, 0)}


def test_derivation_matches_hand_computation():
    derived = derive_coefficients(PhysicalParameters())
    assert set(derived) == set(BY_HAND)
    for key, value in BY_HAND.items():
        assert math.isclose(derived[key], value, rel_tol=1e-12), key


@pytest.mark.parametrize("key", ["a", "b", "d", "e", "alpha", "beta"])
def test_coefficients_that_agree_with_the_paper(key):
    """Rounded to the printed decimals, the derived value is the printed one."""
    printed, decimals = PRINTED[key]
    assert round(derive_coefficients(PhysicalParameters())[key], decimals) == printed


def test_coefficients_that_differ_from_the_paper():
    derived = derive_coefficients(PhysicalParameters())
    # c: +0.004995 derived against -0.0012 printed (sign and magnitude differ) ...
    assert round(derived["c"], 4) == 0.0050 and PRINTED["c"][0] == -0.0012
    # ... the printed magnitude is what (1 - UA_ga/UA_aw) in place of (1 + UA_ga/UA_aw) gives
    assert round(500 * (1 - 300 / 500) / D, 4) == 0.0012
    # m: 1/(V_suc drho_suc0) = 0.0435 bar/s per open valve derived, 1 printed (= m0 in kg/s)
    assert round(derived["m"], 4) == 0.0435 and PRINTED["m"][0] == 1.0


def test_presets_use_the_printed_and_derived_coefficients():
    paper, physical = refsync.preset("paper"), refsync.preset("physical")
    for key in ("a", "b", "c", "d", "e", "m"):
        assert getattr(paper.cases[0], key) == PRINTED[key][0]
        assert math.isclose(getattr(physical.cases[0], key), BY_HAND[key], rel_tol=1e-12)
    assert (paper.alpha, paper.beta) == (0.056, 0.0038)
    assert math.isclose(physical.beta, BY_HAND["beta"], rel_tol=1e-12)


# --- TOML configs --------------------------------------------------------------------------

def write(tmp_path, text, name="plant.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_valid_config(tmp_path):
    path = write(tmp_path, """
preset = "paper"
name = "store-42"
[case]
T_u = 4.5
[[cases]]
c = 0.004995
[[cases]]
T_l = 0.5
""")
    plant = load_config(path)
    assert plant.name == "store-42" and plant.n_cases == 2
    assert plant.cases[0].c == 0.004995 and plant.cases[1].c == -0.0012
    assert plant.cases[1].T_l == 0.5 and all(c.T_u == 4.5 for c in plant.cases)
    phys = load_config(write(tmp_path, "[physical]\nQ_load = 3500.0\n", "phys.toml"))
    assert math.isclose(phys.cases[0].b, (900 + 3500) / D, rel_tol=1e-12)


def assert_one_line_naming(exc, *words):
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


@pytest.mark.parametrize("text,words", [
    ('preset = "paper"\nfoo = 1\n', ["'foo'", "allowed"]),
    ('[case]\nT_uu = 1.0\n', ["'T_uu'", "[case]"]),
    ('[[cases]]\nA = 1.0\n[[cases]]\n', ["'A'", "[[cases]] #1"]),
    ('[physical]\nQ_lod = 1.0\n', ["'Q_lod'", "[physical]"]),
    ('[manifold]\ngamma = 1.0\n', ["'gamma'", "[manifold]"]),
], ids=["top", "case", "cases", "physical", "manifold"])
def test_unknown_keys(tmp_path, text, words):
    with pytest.raises(InputError) as exc:
        load_config(write(tmp_path, text))
    assert_one_line_naming(exc, "unknown key", *words)


def test_malformed_toml(tmp_path):
    with pytest.raises(InputError) as exc:
        load_config(write(tmp_path, '[case\nT_u = 5\n'))
    assert_one_line_naming(exc, "malformed TOML", "plant.toml")


@pytest.mark.parametrize("text,words", [
    ('[case]\nT_l = 5.0\nT_u = 5.0\n', ["T_l", "T_u"]),
    ('[[cases]]\n[[cases]]\nT_l = 6.0\n', ["case 2", "T_l"]),
])
def test_band_of_no_width(tmp_path, text, words):
    with pytest.raises(InputError) as exc:
        load_config(write(tmp_path, text))
    assert_one_line_naming(exc, *words)


@pytest.mark.parametrize("text,key", [
    ('[case]\nT_u = nan\n', "case.T_u"),
    ('[manifold]\nalpha = nan\n', "manifold.alpha"),
    ('[physical]\nQ_load = nan\n', "physical.Q_load"),
    ('[[cases]]\nb = inf\n[[cases]]\n', "cases[1].b"),
])
def test_nan_values(tmp_path, text, key):
    with pytest.raises(InputError) as exc:
        load_config(write(tmp_path, text))
    assert_one_line_naming(exc, key, "not finite")


# --- the CLI on bad input ------------------------------------------------------------------

SIM = ["simulate", "--preset", "paper", "--t-end", "100"]
BAD_INPUT = {
    "preset": (["orbit", "--preset", "nope"], ["--preset", "'nope'", "paper, physical"]),
    "malformed": (["orbit", "--config", "bad.toml"], ["bad.toml", "malformed TOML"]),
    "unknown-key": (["orbit", "--config", "unknown.toml"], ["unknown.toml", "'foo'"]),
    "band": (["orbit", "--config", "band.toml"], ["band.toml", "T_l", "T_u"]),
    "nan-init": (SIM + ["--init", "0,nan,1", "--out", "o1"], ["--init", "nan"]),
    "outside-band": (SIM + ["--init", "0,7,1", "--out", "o2"], ["--init (T_2)", "7.0", "[0, 5]"]),
    "length": (SIM + ["--init", "0,1", "--out", "o3"], ["--init", "'0,1'", "3 values"]),
    "unwritable-out": (SIM + ["--init", "0,1,1", "--out", "a_file/run"], ["--out", "a_file/run"]),
}


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    """Run every bad-input command at once (each start costs seconds of imports)."""
    d = tmp_path_factory.mktemp("cli")
    (d / "bad.toml").write_text('[case\nT_u = 5\n')
    (d / "unknown.toml").write_text('preset = "paper"\nfoo = 1\n')
    (d / "band.toml").write_text('[case]\nT_l = 5.0\nT_u = 5.0\n')
    (d / "a_file").write_text("not a folder\n")  # --out below a file cannot be created
    procs = {key: subprocess.Popen([sys.executable, "-m", "refsync.cli.main", *args], cwd=d,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for key, (args, _) in BAD_INPUT.items()}
    return {key: (p.communicate(timeout=300), p.returncode) for key, p in procs.items()}


@pytest.mark.parametrize("key", list(BAD_INPUT))
def test_cli_bad_input_exit_2_one_line(cli_runs, key):
    (out, err), code = cli_runs[key]
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("refsync: error: "), err
    assert "Traceback" not in err and out == ""
    for w in BAD_INPUT[key][1]:
        assert w in lines[0], (w, lines[0])
