"""Named parameter sets.

* ``paper``: the concise coefficients as printed in the paper (Appendix A, eq. (RefrigerationApp)).
* ``physical``: the same model with coefficients derived from the paper's Table 1 by
  :func:`refsync.model.physical.derive_coefficients`.
"""
from __future__ import annotations

from .. import validation as v
from .parameters import CaseParameters, Plant
from .physical import PhysicalParameters, plant_from_physical

# As printed:  dT_i/dt = -0.0019 T_i + 0.0244 - delta_i (-0.0012 T_i + 0.0506 P + 0.1065)
#              dP/dt   = -0.056 P + 0.0038 + delta_1 + delta_2
# In the convention -delta (c T - d P - e): c = -0.0012, d = -0.0506, e = -0.1065.
PAPER_CASE = CaseParameters(a=0.0019, b=0.0244, c=-0.0012, d=-0.0506, e=-0.1065,
                            T_l=0.0, T_u=5.0, m=1.0)


def _paper(n_cases: int = 2) -> Plant:
    return Plant(cases=(PAPER_CASE,) * 2, alpha=0.056, beta=0.0038, name="paper")


def _physical(n_cases: int = 2) -> Plant:
    return plant_from_physical(PhysicalParameters(), n_cases=2, name="physical")


PRESETS = {"paper": _paper, "physical": _physical}


def preset(name: str, n_cases: int | None = None, source: str = "argument name") -> Plant:
    """The named parameter set, optionally grown to ``n_cases`` identical cases with the
    manifold sized by :func:`refsync.model.sizing.size_manifold`.

    Parameters
    ----------
    name : ``"paper"`` or ``"physical"``.
    n_cases : number of display cases (default 2, the paper's plant).
    """
    v.choice(name, source, sorted(PRESETS))
    plant = PRESETS[name]()
    if n_cases is not None and n_cases != plant.n_cases:
        n_cases = v.as_int(n_cases, "number of cases", 1, 100_000)
        plant = plant.with_cases(n_cases)
    return plant
