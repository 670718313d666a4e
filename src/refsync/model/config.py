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
"""
from __future__ import annotations

import dataclasses
import tomllib
import warnings
from pathlib import Path

import numpy as np

from .. import validation as v
from ..errors import InputError
from .parameters import CaseParameters, Plant
from .physical import PhysicalParameters, plant_from_physical
from .presets import preset as _preset
from .sizing import size_manifold

CASE_KEYS = tuple(f.name for f in dataclasses.fields(CaseParameters))
PHYSICAL_KEYS = tuple(f.name for f in dataclasses.fields(PhysicalParameters))
TOP_KEYS = ("preset", "name", "n_cases", "sizing", "physical", "manifold", "case", "cases",
            "distribution")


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
