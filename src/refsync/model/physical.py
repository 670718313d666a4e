"""Concise coefficients derived from physical parameters (paper, Appendix A and Table 1).

For display case i (paper eq. (TairApp))::

    dT_air/dt = (Q_goods-air + Q_load - delta Q_e,max) / ((1 + UA_ga / UA_aw) M_wall C_p,wall)
    T_wall    = T_air - (Q_goods-air + Q_load) / UA_aw
    Q_goods-air = UA_ga (T_g0 - T_air)
    Q_e,max   = UA_wr (T_wall - a_T P - b_T)

and for the suction manifold (paper eq. (PsucApp))::

    dP/dt = (sum_i delta_i m0_i + m_r,const - V_comp (a_rho P + b_rho)) / (V_suc drho_suc0)

Collecting terms into dT/dt = -a T + b - delta (c T - d P - e) and
dP/dt = -alpha P + beta + sum_i m_i delta_i gives, with D = (1 + UA_ga/UA_aw) M_wall C_p,wall::

    a = UA_ga / D
    b = (UA_ga T_g0 + Q_load) / D
    c = UA_wr (1 + UA_ga / UA_aw) / D
    d = UA_wr a_T / D                      (so the open flow has  + d P)
    e = UA_wr (b_T + (UA_ga T_g0 + Q_load) / UA_aw) / D
    alpha = V_comp a_rho / (V_suc drho_suc0)
    beta  = (m_r,const - V_comp b_rho) / (V_suc drho_suc0)
    m     = m0 / (V_suc drho_suc0)

``docs/model.md`` compares these with the coefficients the paper prints.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .parameters import CaseParameters, Plant


@dataclass(frozen=True)
class PhysicalParameters:
    """Physical parameters of one display case and the shared plant (paper, Table 1).

    Units: UA in J/(s K), temperatures in degrees C, heat flows in J/s (W), masses in kg,
    heat capacity in J/(kg K), mass flows in kg/s, volumes in m^3, volume flow in m^3/s,
    density gradient in kg/(m^3 bar), a_T in K/bar, b_T in degrees C, a_rho in kg/(m^3 bar),
    b_rho in kg/m^3.
    """

    UA_wall_ref_max: float = 500.0
    UA_goods_air: float = 300.0
    UA_air_wall: float = 500.0
    T_g0: float = 3.0
    m0: float = 1.0
    Q_load: float = 3000.0
    M_wall: float = 260.0
    Cp_wall: float = 385.0
    m_r_const: float = 0.2
    drho_suc0: float = 4.6
    V_comp: float = 0.28
    V_suc: float = 5.0
    T_l: float = 0.0
    T_u: float = 5.0
    a_T: float = -16.2072
    b_T: float = -41.9095
    a_rho: float = 4.6
    b_rho: float = 0.4

    def replace(self, **changes) -> "PhysicalParameters":
        return dataclasses.replace(self, **changes)


def derive_coefficients(p: PhysicalParameters) -> dict[str, float]:
    """Concise coefficients a, b, c, d, e (per case), alpha, beta, m (manifold).

    Parameters
    ----------
    p : physical parameters (Table 1 by default).

    Returns
    -------
    dict with keys a [1/s], b [degrees C/s], c [1/s], d [degrees C/(s bar)], e [degrees C/s],
    alpha [1/s], beta [bar/s], m [bar/s], in the sign convention of
    ``dT/dt = -a T + b - delta (c T - d P - e)``.
    """
    D = (1.0 + p.UA_goods_air / p.UA_air_wall) * p.M_wall * p.Cp_wall  # J/K
    gain = p.UA_goods_air * p.T_g0 + p.Q_load  # J/s: Q_goods-air + Q_load at T_air = 0
    manifold = p.V_suc * p.drho_suc0  # kg/bar
    return {
        "a": p.UA_goods_air / D,
        "b": gain / D,
        "c": p.UA_wall_ref_max * (1.0 + p.UA_goods_air / p.UA_air_wall) / D,
        "d": p.UA_wall_ref_max * p.a_T / D,
        "e": p.UA_wall_ref_max * (p.b_T + gain / p.UA_air_wall) / D,
        "alpha": p.V_comp * p.a_rho / manifold,
        "beta": (p.m_r_const - p.V_comp * p.b_rho) / manifold,
        "m": p.m0 / manifold,
    }


def plant_from_physical(p: PhysicalParameters, n_cases: int = 2, name: str = "physical") -> Plant:
    """A plant of ``n_cases`` identical cases with coefficients derived from ``p``."""
    k = derive_coefficients(p)
    case = CaseParameters(a=k["a"], b=k["b"], c=k["c"], d=k["d"], e=k["e"],
                          T_l=p.T_l, T_u=p.T_u, m=k["m"])
    return Plant(cases=(case,) * n_cases, alpha=k["alpha"], beta=k["beta"], name=name)
