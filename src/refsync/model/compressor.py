"""The compressor rack: K equal stages under a neutral-zone controller on the suction pressure.

The manifold balance of the paper's Appendix A,

    dP/dt = (sum_i delta_i m0_i + m_r,const - V_comp (a_rho P + b_rho)) / (V_suc drho_suc0),

with a rack of K equal stages of volume flow V_stage, s of them running (V_comp = s V_stage),
is affine in every mode (valves, stages)::

    dP/dt = -alpha(s) P + beta(s) + sum_i m_i delta_i
    alpha(s) = s * alpha_stage                 alpha_stage = V_stage a_rho / (V_suc drho_suc0)
    beta(s)  = beta_0 + s * beta_stage         beta_0 = m_r,const / (V_suc drho_suc0)
                                               beta_stage = -V_stage b_rho / (V_suc drho_suc0)

Note alpha(0) = 0: with no stage running P rises linearly.

Controller (neutral zone, ``p_off < p_on``, bar): a stage starts when P >= p_on and fewer than
K run; a stage stops when P <= p_off and at least one runs; two stage changes are at least
``min_step_s`` seconds apart (a change that comes due earlier waits and happens then if its
condition still holds). At t = 0 no change has happened yet, so the first may come at once.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .. import validation as v


@dataclass(frozen=True)
class Compressor:
    """A rack of ``stages`` equal compressor stages.

    Attributes
    ----------
    stages : K, number of stages (>= 1).
    alpha_stage : 1/s, pressure relaxation rate added by each running stage.
    beta_0 : bar/s, constant inflow with no stage running (m_r,const / (V_suc drho_suc0)).
    beta_stage : bar/s, change of the constant inflow per running stage
        (-V_stage b_rho / (V_suc drho_suc0)).
    p_on : bar, a stage starts when P rises to p_on.
    p_off : bar, a stage stops when P falls to p_off (< p_on).
    min_step_s : s, least time between two stage changes (> 0 when stages > 1).
    start_stages : stages running at t = 0 (0..K).
    """

    stages: int
    alpha_stage: float
    beta_0: float
    beta_stage: float
    p_on: float
    p_off: float
    min_step_s: float = 30.0
    start_stages: int | None = None

    def __post_init__(self):
        if self.start_stages is None:
            object.__setattr__(self, "start_stages", self.stages)

    def alpha(self, s: int) -> float:
        """1/s, alpha with ``s`` stages running."""
        return s * self.alpha_stage

    def beta(self, s: int) -> float:
        """bar/s, beta with ``s`` stages running."""
        return self.beta_0 + s * self.beta_stage

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> "Compressor":
        return dataclasses.replace(self, **changes)

    def validated(self, source: str = "compressor") -> "Compressor":
        """Check the rack on its own (the plant checks it against the cases)."""
        v.as_int(self.stages, f"{source} stages", 1, 64)
        for key in ("alpha_stage", "beta_0", "beta_stage", "p_on", "p_off", "min_step_s"):
            v.as_float(getattr(self, key), f"{source} {key}")
        v.in_range(self.alpha_stage, f"{source} alpha_stage", 0.0, None, lo_open=True)
        v.in_range(self.p_off, f"{source} p_off", 0.0, None)
        if not self.p_off < self.p_on:
            v.fail(f"{source} p_off", self.p_off, f"p_off < p_on = {self.p_on:g} bar", "not below p_on")
        if self.stages > 1 and not self.min_step_s > 0:
            v.fail(f"{source} min_step_s", self.min_step_s, "> 0 s when stages > 1", "not positive")
        v.in_range(self.min_step_s, f"{source} min_step_s", 0.0, None)
        v.as_int(self.start_stages, f"{source} start_stages", 0, self.stages)
        return self
