"""Named parameter sets.

* ``paper``: the concise coefficients as printed in the paper (Appendix A, eq. (RefrigerationApp)).
* ``physical``: the same model with coefficients derived from the paper's Table 1 by
  :func:`refsync.model.physical.derive_coefficients`.
* ``store``: 8 Table-1 display cases on a 4-stage compressor rack sized from Table 1
  (``docs/compressor.md``): the manifold of the two-case plant scaled by 8 / 2
  (V_suc = 20 m^3, m_r,const = 0.8 kg/s, total compressor flow 4 x 0.28 m^3/s, as
  :func:`refsync.model.sizing.size_manifold` scales it), each stage 0.28 m^3/s (Table 1's
  V_comp), controller band p_off = 0.6 bar, p_on = 1.0 bar, 30 s between stage changes.
"""
from __future__ import annotations

from .. import validation as v
from .parameters import CaseParameters, Plant
from .compressor import Compressor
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


STORE_CASES = 8
STORE_STAGES = 4
STORE_BAND = (0.6, 1.0)  # bar: p_off, p_on
STORE_MIN_STEP_S = 30.0


def store_rack(n_cases: int = STORE_CASES) -> Compressor:
    """The store's rack: ``STORE_STAGES`` stages of Table 1's V_comp = 0.28 m^3/s each, on a
    manifold of Table 1's two-case plant scaled by n_cases / 2 (V_suc, m_r,const), so that
    the full rack with every valve open has the pressure of the two-case plant."""
    p = PhysicalParameters()
    scale = n_cases / 2
    return Compressor.from_stage_flow(STORE_STAGES, p.V_comp * scale / STORE_STAGES,
                                      p_on=STORE_BAND[1], p_off=STORE_BAND[0],
                                      min_step_s=STORE_MIN_STEP_S, physical=p,
                                      volume_scale=scale)


def _store(n_cases: int = STORE_CASES) -> Plant:
    plant = plant_from_physical(PhysicalParameters(), n_cases=2, name="store").with_cases(STORE_CASES)
    return plant.with_compressor(store_rack(STORE_CASES))


PRESETS = {"paper": _paper, "physical": _physical, "store": _store}


def preset(name: str, n_cases: int | None = None, source: str = "argument name") -> Plant:
    """The named parameter set, optionally grown to ``n_cases`` identical cases with the
    manifold sized by :func:`refsync.model.sizing.size_manifold`.

    Parameters
    ----------
    name : ``"paper"``, ``"physical"`` or ``"store"``.
    n_cases : number of display cases (default 2, the paper's plant; 8 for ``store``). The
        store's rack stays as it is when the cases are grown: the manifold sizing keeps
        alpha(s) and beta(s) and scales each case's m.
    """
    v.choice(name, source, sorted(PRESETS))
    plant = PRESETS[name]()
    if n_cases is not None and n_cases != plant.n_cases:
        n_cases = v.as_int(n_cases, "number of cases", 1, 100_000)
        plant = plant.with_cases(n_cases)
    return plant
