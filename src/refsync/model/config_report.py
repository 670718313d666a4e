"""What a plant file resolves to: the plant, the base preset, which values the file sets and
which come from the base, and the warnings (``refsync check-config``, docs/config.md)."""
from __future__ import annotations

import dataclasses
import tomllib
import warnings
from pathlib import Path

from .config import CASE_KEYS, ConfigWarning, load_config


def config_report(path, source: str | None = None) -> dict:
    """Load and validate the plant file ``path`` and describe it.

    Returns
    -------
    dict with ``file``, ``name``, ``base`` (the preset unset values come from), ``n_cases``,
    ``identical_cases``, ``alpha`` (1/s), ``beta`` (bar/s), ``sizing`` (the manifold sizing
    applied when n_cases differs from the base's, or {}), ``set_in_file`` (table -> keys),
    ``from_base`` (keys no table sets), ``ranges`` (per case key: [min, max] over the cases),
    ``cases`` (one dict per case) and ``warnings`` (one line each). Raises
    :class:`~refsync.errors.InputError` for an invalid file.
    """
    path = Path(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConfigWarning)
        plant = load_config(path, source=source)
    data = tomllib.loads(path.read_text())
    set_in_file = {}
    for table in ("case", "manifold", "physical"):
        if isinstance(data.get(table), dict) and data[table]:
            set_in_file[f"[{table}]"] = sorted(data[table])
    if data.get("cases"):
        set_in_file["[[cases]]"] = sorted({k for t in data["cases"] for k in t})
    if data.get("distribution"):
        set_in_file["[distribution]"] = sorted(k for k in data["distribution"] if k != "seed")
    for key in ("preset", "name", "n_cases", "sizing"):
        if key in data:
            set_in_file.setdefault("top level", []).append(key)
    case_keys_set = set().union(*(set(k) for t, k in set_in_file.items()
                                  if t in ("[case]", "[[cases]]", "[distribution]")))
    from_base = [k for k in CASE_KEYS if k not in case_keys_set]
    if "physical" not in data:
        from_base += [k for k in ("alpha", "beta") if k not in data.get("manifold", {})]
    cases = [dataclasses.asdict(c) for c in plant.cases]
    ranges = {k: [min(c[k] for c in cases), max(c[k] for c in cases)] for k in CASE_KEYS}
    return {"file": str(path), "name": plant.name, "base": plant.base,
            "n_cases": plant.n_cases, "identical_cases": plant.identical_cases(),
            "alpha": plant.alpha, "beta": plant.beta, "sizing": dict(plant.sizing),
            "set_in_file": set_in_file, "from_base": from_base,
            "derived_from_physical": "physical" in data, "ranges": ranges,
            "cases": cases,
            "warnings": [str(w.message) for w in caught if issubclass(w.category, ConfigWarning)]}
