"""Parameter sets from TOML files. Every key is validated; unknown keys are rejected.

Layout (all tables optional; see ``docs/config.md``)::

    preset = "paper"            # base parameter set: "paper" or "physical"
    name = "store-42"           # label for provenance (default: the file name)
    n_cases = 10                # number of display cases (default: the base's, or len(cases))
    sizing = "proportional"     # manifold sizing rule when n_cases differs: "proportional" | "none"

    [physical]                  # physical parameters (Table 1 names) to derive coefficients from;
    Q_load = 3500.0             # implies the derivation of refsync.model.physical

    [manifold]                  # override alpha [1/s], beta [bar/s]
    alpha = 0.056

    [case]                      # defaults for every case: a b c d e T_l T_u m
    T_u = 5.0

    [[cases]]                   # per-case overrides, one table per case
    T_u = 4.5

    [distribution]              # per-case values drawn at random (heterogeneous plants)
    seed = 1
    T_u = { uniform = [4.5, 5.5] }       # or { normal = [mean, sd] }

    [compressor]                # a rack of equal stages (docs/compressor.md); without it the
    stages = 4                  # manifold is the paper's fixed-capacity one
    stage_flow = 0.07           # m^3/s per stage, with V_suc, drho_suc0, a_rho, b_rho,
                                # m_r_const from [physical] (default Table 1), or instead:
    # alpha_stage = 0.014       # 1/s      alpha(s) = s alpha_stage
    # beta_0 = 0.0087           # bar/s    beta(s) = beta_0 + s beta_stage
    # beta_stage = -0.0012      # bar/s
    p_on = 1.0                  # bar
    p_off = 0.6                 # bar, below p_on
    min_step_s = 30             # s, > 0 when stages > 1
    start_stages = 4            # stages running at t = 0 (default all)
"""
from __future__ import annotations

import dataclasses
import tomllib
import warnings
from pathlib import Path

import numpy as np

from .. import validation as v
from ..errors import InputError
from .compressor import Compressor
from .parameters import CaseParameters, Plant
from .physical import PhysicalParameters, plant_from_physical
from .presets import preset as _preset
from .sizing import size_manifold

CASE_KEYS = tuple(f.name for f in dataclasses.fields(CaseParameters))
PHYSICAL_KEYS = tuple(f.name for f in dataclasses.fields(PhysicalParameters))
TOP_KEYS = ("preset", "name", "n_cases", "sizing", "physical", "manifold", "case", "cases",
            "distribution", "compressor")
COMPRESSOR_KEYS = ("stages", "stage_flow", "alpha_stage", "beta_0", "beta_stage", "p_on", "p_off",
                   "min_step_s", "start_stages")


class ConfigWarning(UserWarning):
    """A plant file that is valid but probably not what its author meant (docs/config.md)."""


def _warn(message: str) -> None:
    warnings.warn(message, ConfigWarning, stacklevel=4)


def _check_keys(table: dict, allowed, where: str) -> None:
    if not isinstance(table, dict):
        raise InputError(f"{where}: {table!r} is not a table; allowed: a TOML table")
    for key in table:
        if key not in allowed:
            raise InputError(f"{where}: unknown key {key!r}; allowed: {', '.join(allowed)}")


def load_config(path, source: str | None = None) -> Plant:
    """Read a plant from a TOML file. Raises :class:`InputError` naming the file and key."""
    path = Path(path)
    where = source or f"config {path}"
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{where}: cannot read ({exc.strerror}); allowed: a readable TOML file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: malformed TOML ({exc}); allowed: valid TOML") from None
    return plant_from_dict(data, where, default_name=path.stem)


def plant_from_dict(data: dict, where: str = "config", default_name: str = "config") -> Plant:
    """Build and validate a plant from a parsed config (the TOML layout above)."""
    _check_keys(data, TOP_KEYS, where)
    base_name = v.choice(data.get("preset", "paper"), f"{where} key preset", ("paper", "physical"))
    _check_intent(data, where)
    if "physical" in data:
        base_name = "physical"  # the [physical] table overrides Table 1, the physical preset's
        _check_keys(data["physical"], PHYSICAL_KEYS, f"{where} [physical]")
        phys = {k: v.as_float(x, f"{where} key physical.{k}") for k, x in data["physical"].items()}
        plant = plant_from_physical(PhysicalParameters(**phys))
    else:
        plant = _preset(base_name)
    name = data.get("name", default_name)
    if not isinstance(name, str):
        v.fail(f"{where} key name", name, "a string", "not a string")

    manifold = data.get("manifold", {})
    _check_keys(manifold, ("alpha", "beta"), f"{where} [manifold]")
    changes = {k: v.as_float(x, f"{where} key manifold.{k}") for k, x in manifold.items()}

    per_case = data.get("cases", [])
    if not isinstance(per_case, list):
        v.fail(f"{where} key cases", per_case, "an array of tables [[cases]]", "not an array")
    n_default = len(per_case) if per_case else plant.n_cases
    n = v.as_int(data.get("n_cases", n_default), f"{where} key n_cases", 1, 100_000)
    if per_case and len(per_case) != n:
        v.fail(f"{where} key n_cases", n, f"the number of [[cases]] tables ({len(per_case)})",
               "inconsistent")
    sizing = v.choice(data.get("sizing", "proportional"), f"{where} key sizing",
                      ("proportional", "none"))
    if n != plant.n_cases:
        plant = size_manifold(plant, n, rule=sizing)

    if "compressor" in data:  # the rack sets alpha, beta (all stages running) and the stages
        if manifold:
            v.fail(f"{where} [manifold]", sorted(manifold), "either [manifold] or [compressor] "
                   "(a rack sets alpha and beta per stage)", "given with [compressor]")
        rack = _compressor(data["compressor"], where, plant,
                           PhysicalParameters(**phys) if "physical" in data else PhysicalParameters())
        changes.update(compressor=rack, alpha=rack.alpha(rack.stages), beta=rack.beta(rack.stages))

    defaults = data.get("case", {})
    _check_keys(defaults, CASE_KEYS, f"{where} [case]")
    defaults = {k: v.as_float(x, f"{where} key case.{k}") for k, x in defaults.items()}
    cases = [dataclasses.replace(c, **defaults) for c in plant.cases]
    for i, table in enumerate(per_case):
        _check_keys(table, CASE_KEYS, f"{where} [[cases]] #{i + 1}")
        over = {k: v.as_float(x, f"{where} key cases[{i + 1}].{k}") for k, x in table.items()}
        cases[i] = dataclasses.replace(cases[i], **over)

    dist = data.get("distribution")
    if dist is not None:
        cases = _draw_cases(cases, dist, f"{where} [distribution]")

    plant = dataclasses.replace(plant, cases=tuple(cases), name=name, base=base_name, **changes)
    return plant.validated(where)


def _check_intent(data: dict, where: str) -> None:
    """Reject what a plant file cannot have meant, and warn about what it may not have meant
    (the rules are listed in docs/config.md)."""
    per_case = data.get("cases")
    dist = data.get("distribution")
    if "physical" in data and data.get("preset", "physical") != "physical":
        v.fail(f"{where} key preset", data["preset"], "preset = \"physical\" or no preset key "
               "with a [physical] table (it derives every coefficient from Table 1)",
               "contradicted by the [physical] table")
    if isinstance(per_case, list) and len(per_case) == 1 and "n_cases" not in data:
        v.fail(f"{where} [[cases]]", 1, "n_cases = 1 to mean a one-case plant, or [case] for "
               "values every case shares", "one table without n_cases")
    if isinstance(dist, dict):
        drawn = [k for k in dist if k != "seed"]
        for k in drawn:
            if isinstance(data.get("case"), dict) and k in data["case"]:
                v.fail(f"{where} key case.{k}", data["case"][k], f"{k} in [case] or in "
                       "[distribution], not both (the draw replaces it)", "also drawn")
            if isinstance(per_case, list):
                for i, t in enumerate(per_case):
                    if isinstance(t, dict) and k in t:
                        v.fail(f"{where} key cases[{i + 1}].{k}", t[k], f"{k} in [[cases]] or "
                               "in [distribution], not both (the draw replaces it)", "also drawn")
        if "n_cases" not in data and not per_case:
            _warn(f"{where}: [distribution] without n_cases draws the base preset's 2 cases; "
                  "write n_cases = N for a store of N cases")
    if "preset" not in data and "physical" not in data:
        _warn(f"{where}: no key preset: every value the file does not set comes from the "
              "'paper' preset; write preset = \"paper\" (or \"physical\") to say so")


def _draw_cases(cases, dist: dict, where: str):
    _check_keys(dist, ("seed",) + CASE_KEYS, where)
    seed = v.as_int(dist.get("seed", 0), f"{where} key seed", 0)
    rng = np.random.default_rng(seed)
    cases = list(cases)
    for key in CASE_KEYS:
        if key not in dist:
            continue
        spec = dist[key]
        src = f"{where} key {key}"
        if not isinstance(spec, dict) or len(spec) != 1:
            v.fail(src, spec, "{ uniform = [lo, hi] } or { normal = [mean, sd] }", "malformed")
        (kind, args), = spec.items()
        if kind not in ("uniform", "normal") or not isinstance(args, list) or len(args) != 2:
            v.fail(src, spec, "{ uniform = [lo, hi] } or { normal = [mean, sd] }", "malformed")
        p, q = (v.as_float(x, src) for x in args)
        if kind == "uniform":
            if not p <= q:
                v.fail(src, args, "lo <= hi", "unsorted")
            draws = rng.uniform(p, q, size=len(cases))
        else:
            if q < 0:
                v.fail(src, args, "sd >= 0", "negative sd")
            draws = rng.normal(p, q, size=len(cases))
        cases = [dataclasses.replace(c, **{key: float(x)}) for c, x in zip(cases, draws)]
    return cases


def _compressor(table, where: str, plant: Plant, phys: PhysicalParameters) -> Compressor:
    """The [compressor] table: stage_flow (m^3/s, with the [physical] manifold scaled as the
    plant's cases were) or alpha_stage, beta_0 and beta_stage; every key checked."""
    _check_keys(table, COMPRESSOR_KEYS, f"{where} [compressor]")
    src = lambda key: f"{where} key compressor.{key}"  # noqa: E731
    if "stages" not in table:
        v.fail(src("stages"), None, "an integer in [1, 64] (the number of stages)")
    stages = v.as_int(table["stages"], src("stages"), 1, 64)
    coeffs = [k for k in ("alpha_stage", "beta_0", "beta_stage") if k in table]
    if "stage_flow" in table and coeffs:
        v.fail(src(coeffs[0]), table[coeffs[0]], "either stage_flow or alpha_stage, beta_0 and "
               "beta_stage, not both", "given with stage_flow")
    if "stage_flow" not in table and len(coeffs) != 3:
        missing = "stage_flow" if not coeffs else next(
            k for k in ("alpha_stage", "beta_0", "beta_stage") if k not in table)
        v.fail(src(missing), None, "stage_flow (m^3/s) or all of alpha_stage, beta_0, beta_stage")
    for key in ("p_on", "p_off"):
        if key not in table:
            v.fail(src(key), None, "a pressure in bar")
    p_on = v.in_range(table["p_on"], src("p_on"), 0.0, None, lo_open=True)
    p_off = v.in_range(table["p_off"], src("p_off"), 0.0, None)
    if not p_off < p_on:
        v.fail(src("p_off"), p_off, f"p_off < p_on = {p_on:g} bar", "not below p_on")
    min_step = v.in_range(table.get("min_step_s", 30.0), src("min_step_s"), 0.0, None)
    if stages > 1 and not min_step > 0:
        v.fail(src("min_step_s"), min_step, "> 0 s when stages > 1", "not positive")
    start = v.as_int(table.get("start_stages", stages), src("start_stages"), 0, stages)
    if "stage_flow" in table:
        flow = v.in_range(table["stage_flow"], src("stage_flow"), 0.0, None, lo_open=True)
        # size_manifold scaled m by m_scale: the suction volume (and m_r,const) by 1 / m_scale.
        scale = 1.0 / plant.sizing.get("m_scale", 1.0)
        rack = Compressor.from_stage_flow(stages, flow, p_on, p_off, min_step, start, phys, scale)
        if rack.beta(stages) < 0:
            v.fail(src("stage_flow"), flow, f"<= {phys.m_r_const * scale / (stages * phys.b_rho):g} "
                   "m^3/s (m_r,const / (stages b_rho)), so that beta(K) >= 0 (else the pressure "
                   "can become negative)", "too large")
    else:
        c = {k: v.as_float(table[k], src(k)) for k in ("alpha_stage", "beta_0", "beta_stage")}
        rack = Compressor(stages=stages, p_on=p_on, p_off=p_off, min_step_s=min_step,
                          start_stages=start, **c)
    return rack.validated(f"{where} key compressor", sep=".")

