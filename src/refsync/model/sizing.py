"""Sizing the suction manifold and compressor with the number of display cases.

Rule (documented in ``docs/model.md``): a plant of N cases built from a reference plant of
N_ref cases has compressor volume flow, suction volume and constant inflow all scaled by
N / N_ref. Then alpha = V_comp a_rho / (V_suc drho) and beta are unchanged, and each case's
pressure rise rate m_i = m0 / (V_suc drho) scales by N_ref / N. The pressure with a given
*share* of valves open is the same for every N, so it stays in the range of the reference.
"""
from __future__ import annotations

import dataclasses

from .parameters import Plant


def size_manifold(plant: Plant, n_cases: int, n_ref: int | None = None,
                  rule: str = "proportional") -> Plant:
    """``plant`` grown (or shrunk) to ``n_cases`` copies of its first case.

    Parameters
    ----------
    plant : reference plant; its first case is copied.
    n_cases : number of display cases of the new plant.
    n_ref : number of cases the reference manifold was sized for (default ``plant.n_cases``).
    rule : ``"proportional"`` (scale m by n_ref / n_cases) or ``"none"`` (keep m).
    """
    n_ref = plant.n_cases if n_ref is None else n_ref
    scale = n_ref / n_cases if rule == "proportional" else 1.0
    cases = tuple(dataclasses.replace(c, m=c.m * scale) for c in
                  (plant.cases * (n_cases // plant.n_cases + 1))[:n_cases])
    return dataclasses.replace(plant, cases=cases,
                               sizing={"rule": rule, "n_ref": n_ref, "m_scale": scale})
