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

    @classmethod
    def from_stage_flow(cls, stages: int, stage_flow: float, p_on: float, p_off: float,
                        min_step_s: float = 30.0, start_stages: int | None = None,
                        physical=None, volume_scale: float = 1.0) -> "Compressor":
        """A rack from physical parameters (the paper's Table 1 names).

        Parameters
        ----------
        stages : K, number of equal stages.
        stage_flow : m^3/s, volume flow V_stage of one running stage.
        p_on, p_off : bar, controller thresholds.
        min_step_s : s, least time between two stage changes.
        start_stages : stages running at t = 0 (default all).
        physical : :class:`refsync.model.physical.PhysicalParameters` giving V_suc [m^3],
            drho_suc0, a_rho [kg/(m^3 bar)], b_rho [kg/m^3], m_r_const [kg/s]
            (default Table 1).
        volume_scale : factor on V_suc and m_r_const (a plant of N cases sized from Table 1's
            two cases has N / 2, as :func:`refsync.model.sizing.size_manifold` does).
        """
        from .physical import PhysicalParameters
        p = physical if physical is not None else PhysicalParameters()
        manifold = p.V_suc * volume_scale * p.drho_suc0  # kg/bar
        return cls(stages=stages, alpha_stage=stage_flow * p.a_rho / manifold,
                   beta_0=p.m_r_const * volume_scale / manifold,
                   beta_stage=-stage_flow * p.b_rho / manifold, p_on=p_on, p_off=p_off,
                   min_step_s=min_step_s, start_stages=start_stages)

    def pressure_range(self, m_sum: float) -> tuple[float, float]:
        """(p_lo, p_hi), bar: bounds of the suction pressure the rack lets the plant reach
        (apart from the transient of a start below p_lo or above p_hi).

        ``m_sum`` is the sum of the cases' m_i (bar/s, every valve open).

        * Below: every mode with s >= 1 stages flows towards its equilibrium
          (beta(s) + sum m_i delta_i) / alpha(s) >= beta(s) / alpha(s), and with no stage
          P rises; so P >= min_{s >= 1} beta(s) / alpha(s).
        * Above: P exceeds max(p_on, P_K) (P_K the equilibrium of the full rack with every
          valve open) only while fewer than K stages run and P >= p_on; then a stage starts
          at least every ``min_step_s``, so within K min_step_s the full rack runs, while P
          rises at most at R = max_s beta(s) + m_sum bar/s. So P <= max(P_K, p_on + R K
          min_step_s).
        """
        K = self.stages
        p_lo = min(self.beta(s) / self.alpha(s) for s in range(1, K + 1))
        p_full = (self.beta(K) + m_sum) / self.alpha(K)
        rate = max(self.beta(0), self.beta(K)) + m_sum
        p_hi = max(p_full, self.p_on + rate * K * self.min_step_s)
        return p_lo, p_hi

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> "Compressor":
        return dataclasses.replace(self, **changes)

    def describe(self) -> str:
        return (f"rack of {self.stages} stages (alpha_stage={self.alpha_stage:g} 1/s, "
                f"beta_0={self.beta_0:g}, beta_stage={self.beta_stage:g} bar/s), "
                f"p_on={self.p_on:g} bar, p_off={self.p_off:g} bar, "
                f"min_step={self.min_step_s:g} s, start_stages={self.start_stages}")

    def validated(self, source: str = "compressor", sep: str = " ") -> "Compressor":
        """Check the rack on its own (:meth:`Plant.validated` checks it against the cases).

        Error messages name ``f"{source}{sep}{key}"`` (``sep="."`` gives
        ``config FILE key compressor.p_on``).
        """
        name = lambda key: f"{source}{sep}{key}"  # noqa: E731
        v.as_int(self.stages, name("stages"), 1, 64)
        for key in ("alpha_stage", "beta_0", "beta_stage", "p_on", "p_off", "min_step_s"):
            v.as_float(getattr(self, key), name(key))
        v.in_range(self.alpha_stage, name("alpha_stage"), 0.0, None, lo_open=True)
        v.in_range(self.p_off, name("p_off"), 0.0, None)
        if not self.p_off < self.p_on:
            v.fail(name("p_off"), self.p_off, f"p_off < p_on = {self.p_on:g} bar", "not below p_on")
        v.in_range(self.min_step_s, name("min_step_s"), 0.0, None)
        if self.stages > 1 and not self.min_step_s > 0:
            v.fail(name("min_step_s"), self.min_step_s, "> 0 s when stages > 1", "not positive")
        v.as_int(self.start_stages, name("start_stages"), 0, self.stages)
        # beta(s) < 0 for some s would let the pressure fall below 0 bar with every valve closed.
        v.in_range(self.beta_0, name("beta_0"), 0.0, None)
        if self.beta(self.stages) < 0:
            v.fail(name("beta_stage"), self.beta_stage,
                   f">= {-self.beta_0 / self.stages:g} bar/s, so that beta(K) = beta_0 + K "
                   "beta_stage >= 0 (else the pressure can become negative)", "too negative")
        return self
