"""Thickened switching surfaces.

Each active switching surface F_i of case i (T_i = T_u,i when the valve is closed, T_i = T_l,i
when it is open) is replaced by its eps_i-neighbourhood. For a state x the signed distance

    u_i(x) = T_i - T_u,i   (valve closed: opening facet)
    u_i(x) = T_l,i - T_i   (valve open: closing facet)

is positive outside the polyhedron Q. With U uniform on [-eps, eps] the hazard is

    h(u) = 0 for u < -eps,   1 / (eps - u) on [-eps, eps),   infinity for u >= eps.

Switching follows Algorithm 7.4.III of Daley & Vere-Jones: draw E ~ Exp(1) when the facet
becomes active, integrate h along the trajectory against a *clock*, switch when the integral
reaches E. Clocks (``docs/noise.md``):

* ``distance``: integrate against the running maximum of u. The switching point is then
  exactly uniform on [-eps, eps]: switch when u first reaches U = eps - 2 eps exp(-E).
* ``arclength``: integrate against arc length in state space (T_1, ..., T_N, P).
* ``time``: integrate against time in seconds.

Near two surfaces at once the switchings compete independently and the first wins.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validation as v

CLOCKS = ("distance", "arclength", "time")
METHODS = ("exact", "sampled")
CLOCK_CODE = {name: i for i, name in enumerate(CLOCKS)}
METHOD_CODE = {name: i for i, name in enumerate(METHODS)}


def hazard(u, eps):
    """Hazard h(u) of the uniform switching offset on [-eps, eps] (1/unit of u)."""
    u = np.asarray(u, dtype=float)
    with np.errstate(divide="ignore"):
        h = np.where(u < -eps, 0.0, 1.0 / (eps - u))
    return np.where(u >= eps, np.inf, h)


def integrated_hazard(u, eps):
    """Integral of h over [-eps, u] against u: log(2 eps / (eps - u)), 0 below -eps."""
    u = np.asarray(u, dtype=float)
    with np.errstate(divide="ignore"):
        out = np.log(2 * eps / (eps - np.clip(u, -eps, eps)))
    return np.where(u < -eps, 0.0, out)


def offset_from_exponential(E, eps):
    """The switching offset U solving integrated_hazard(U) = E: U = eps - 2 eps exp(-E)."""
    return eps - 2.0 * eps * np.exp(-np.asarray(E, dtype=float))


@dataclass(frozen=True)
class NoiseSpec:
    """Switching noise.

    Attributes
    ----------
    epsilon : half-width of the thickened surfaces, degrees C; a float or one per case.
        0 gives the deterministic hybrid system.
    clock : what the hazard is integrated against: ``distance`` (default), ``arclength``, ``time``.
    method : ``exact`` (event-driven, root finding on the closed-form flow) or ``sampled``
        (the paper's implementation: the trajectory sampled every ``dt`` seconds).
    dt : s, sampling step of the ``sampled`` method.
    """

    epsilon: float | tuple = 0.0
    clock: str = "distance"
    method: str = "exact"
    dt: float | None = None

    def eps_array(self, plant, source: str = "epsilon") -> np.ndarray:
        """Per-case eps, validated against each case's band (eps < half the band)."""
        eps = np.atleast_1d(np.asarray(self.epsilon, dtype=float))
        if eps.size == 1:
            eps = np.full(plant.n_cases, float(eps[0]))
        if eps.size != plant.n_cases:
            v.fail(source, self.epsilon, f"one value or {plant.n_cases} values (one per case)",
                   f"of length {eps.size}")
        uniform = bool(np.all(eps == eps[0]))
        for i, (e, c) in enumerate(zip(eps, plant.cases)):
            half = 0.5 * (c.T_u - c.T_l)
            src = source if uniform else f"{source} (case {i + 1})"
            v.in_range(e, src, 0.0, half, hi_open=True)
            if c.T_u + e >= c.b / c.a:
                v.fail(src, float(e), f"eps < b/a - T_u = {c.b / c.a - c.T_u:g} (the closed "
                       "case must warm past T_u + eps)", "too large")
        return eps

    def validated(self, plant=None) -> "NoiseSpec":
        v.choice(self.clock, "clock", CLOCKS)
        v.choice(self.method, "method", METHODS)
        if self.method == "sampled":
            if self.dt is None:
                v.fail("dt", None, "a step > 0 s (required by --method sampled)", "missing")
            v.in_range(self.dt, "dt", 0.0, None, lo_open=True)
        elif self.dt is not None:
            v.in_range(self.dt, "dt", 0.0, None, lo_open=True)
        if plant is not None:
            self.eps_array(plant)
        return self
