"""Parameters of a refrigeration plant: N display cases and one suction manifold.

The model (paper, Sec. 2 and Appendix A), for case i with valve delta_i in {0, 1}::

    dT_i/dt = -a_i T_i + b_i - delta_i (c_i T_i - d_i P - e_i)      [degrees C / s]
    dP/dt   = -alpha P + beta + sum_i m_i delta_i                      [bar / s]

Temperatures are in degrees C, pressure in bar, time in seconds. Each case has its own
hysteresis band [T_l, T_u]: its valve opens when T_i reaches T_u and closes at T_l.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .. import validation as v
from .compressor import Compressor  # noqa: F401  (type of Plant.compressor)


@dataclass(frozen=True)
class CaseParameters:
    """One display case.

    Attributes
    ----------
    a : 1/s, rate of heat exchange with the goods when the valve is closed.
    b : degrees C / s, heat gain (goods at T_g0 and the load) when closed.
    c : 1/s, change of the temperature rate per degree when the valve is open.
    d : degrees C / (s bar), effect of the suction pressure on the cooling.
    e : degrees C / s, constant part of the evaporator heat flow.
    T_l, T_u : degrees C, cut-out (valve closes) and cut-in (valve opens) temperatures.
    m : bar / s, rise rate of the suction pressure contributed by this case's open valve.
    """

    a: float
    b: float
    c: float
    d: float
    e: float
    T_l: float = 0.0
    T_u: float = 5.0
    m: float = 1.0

    def validated(self, source: str = "case", p_max: float | None = None,
                  p_min: float = 0.0) -> "CaseParameters":
        """Check the case; ``p_min``, ``p_max`` (bar) bound the pressure the plant can reach."""
        for f in ("a", "b", "c", "d", "e", "T_l", "T_u", "m"):
            v.as_float(getattr(self, f), f"{source} {f}")
        v.in_range(self.a, f"{source} a", 0.0, None, lo_open=True)
        if not self.a + self.c > 0:
            v.fail(f"{source} c", self.c, f"c > -a = {-self.a:g} (the open case's temperature "
                   "must relax, k = a + c > 0)", "too small")
        v.in_range(self.m, f"{source} m", 0.0, None)
        if not self.T_l < self.T_u:
            v.fail(f"{source} T_l", self.T_l, f"T_l < T_u = {self.T_u:g} (a band of positive width)",
                   "not below T_u")
        if not self.b / self.a > self.T_u:
            # The closed-valve equilibrium b/a must lie above T_u or the valve never opens.
            v.fail(f"{source} b", self.b,
                   f"b > a*T_u = {self.a * self.T_u:g}, so that a closed case warms past T_u",
                   "too small")
        # The open valve must cool the case at its cut-in temperature for every reachable
        # pressure, or the temperature leaves the band upwards while the valve is open.
        worst_p = p_min if self.d <= 0 else (p_max if p_max is not None else 0.0)
        rate = -(self.a + self.c) * self.T_u + self.d * worst_p + self.b + self.e
        if not rate < 0:
            v.fail(f"{source} e", self.e, f"e < {(self.a + self.c) * self.T_u - self.d * worst_p - self.b:g}"
                   " so that the open valve cools the case at T_u", "too large")
        return self

    def cooling_pressure(self) -> float | None:
        """bar: the pressure P* at which the open valve stops cooling the case at T_u
        (rate -(a + c) T_u + d P + b + e = 0); it cools for P > P* when d < 0 and for P < P*
        when d > 0. None when d = 0 (no dependence on P)."""
        if self.d == 0:
            return None
        return ((self.a + self.c) * self.T_u - self.b - self.e) / self.d


@dataclass(frozen=True)
class Plant:
    """A refrigeration plant: display cases sharing one suction manifold.

    Attributes
    ----------
    cases : the display cases (N >= 1).
    alpha : 1/s, compressor draw rate of the suction manifold.
    beta : bar / s, constant inflow to the suction manifold.
    name : label recorded in results' provenance (preset name or config file).
    compressor : the compressor rack (:class:`refsync.model.compressor.Compressor`), or None
        for the paper's fixed-capacity manifold (alpha, beta constant). With a rack, alpha and
        beta depend on the running stages and ``alpha``/``beta`` here are the values with every
        stage running (for descriptions only).
    base : for a plant read from a file, the preset its unset values came from (``paper`` or
        ``physical``; recorded in :meth:`to_dict`); empty for a preset itself.
    """

    cases: tuple[CaseParameters, ...]
    alpha: float
    beta: float
    name: str = "custom"
    sizing: dict = field(default_factory=dict, compare=False)
    compressor: "Compressor | None" = None
    base: str = field(default="", compare=False)  # preset a config file's missing values came from

    def __post_init__(self):
        object.__setattr__(self, "cases", tuple(self.cases))

    @property
    def n_cases(self) -> int:
        return len(self.cases)

    def validated(self, source: str = "plant") -> "Plant":
        if self.n_cases < 1:
            v.fail(f"{source} cases", self.n_cases, "at least one display case", "too few")
        if self.compressor is not None:  # the rack first: alpha, beta below are its full-rack values
            self.compressor.validated(f"{source} compressor", sep=".")
        v.in_range(self.alpha, f"{source} alpha", 0.0, None, lo_open=True)
        v.in_range(self.beta, f"{source} beta", 0.0, None)
        m_sum = sum(c.m for c in self.cases)
        if self.compressor is None:
            p_max = (self.beta + m_sum) / self.alpha
            for i, c in enumerate(self.cases, start=1):
                c.validated(f"{source}, case {i}", p_max)
            return self
        self._validate_rack(source, m_sum)
        return self

    def _validate_rack(self, source: str, m_sum: float) -> None:
        """The rack on its own, then against the cases: the pressure must stay where every
        case's open valve cools at T_u (the condition of CaseParameters.validated with the
        rack's reachable range, :meth:`Compressor.pressure_range`)."""
        rack = self.compressor.validated(f"{source} compressor", sep=".")
        p_lo, p_hi = rack.pressure_range(m_sum)
        for i, c in enumerate(self.cases, start=1):
            p_star = c.cooling_pressure()
            if p_star is None:
                continue
            if c.d > 0 and not p_hi < p_star:
                v.fail(f"{source} compressor", f"P up to {p_hi:.4g} bar",
                       f"a rack that holds P below {p_star:.4g} bar, where case {i}'s open valve "
                       "still cools at T_u (more stages or stage flow, a lower p_on or a "
                       "shorter min_step_s)", "too small")
            if c.d < 0 and not p_lo > p_star:
                v.fail(f"{source} compressor", f"P down to {p_lo:.4g} bar",
                       f"a rack that holds P above {p_star:.4g} bar, where case {i}'s open "
                       "valve still cools at T_u (fewer stages or less stage flow)", "too large")
        for i, c in enumerate(self.cases, start=1):
            c.validated(f"{source}, case {i}", p_hi, p_lo)

    def with_cases(self, n: int) -> "Plant":
        """The same plant with ``n`` copies of its first case, the manifold sized by
        :func:`refsync.model.sizing.size_manifold`."""
        from .sizing import size_manifold
        return size_manifold(self, n)

    def replace(self, **changes) -> "Plant":
        return dataclasses.replace(self, **changes)

    def with_compressor(self, compressor: "Compressor | None") -> "Plant":
        """The plant on the rack ``compressor`` (None: the fixed-capacity manifold, alpha and
        beta kept); ``alpha``/``beta`` become the rack's all-stages values."""
        if compressor is None:
            return dataclasses.replace(self, compressor=None)
        K = compressor.stages
        return dataclasses.replace(self, compressor=compressor, alpha=compressor.alpha(K),
                                   beta=compressor.beta(K))

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Plain per-case arrays for the compiled kernels.

        Open-valve flow: dT/dt = -k T + g P + f with k = a + c, g = d, f = b + e.
        """
        arr = {f: np.array([getattr(c, f) for c in self.cases], dtype=np.float64)
               for f in ("a", "b", "c", "d", "e", "T_l", "T_u", "m")}
        arr["k"] = arr["a"] + arr["c"]
        arr["g"] = arr["d"].copy()
        arr["f"] = arr["b"] + arr["e"]
        return arr

    def identical_cases(self) -> bool:
        return all(c == self.cases[0] for c in self.cases)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "alpha": self.alpha,
            "beta": self.beta,
            # a compressor table only with a rack: the fixed-capacity provenance is unchanged
            **({"compressor": self.compressor.to_dict()} if self.compressor is not None else {}),
            "cases": [dataclasses.asdict(c) for c in self.cases],
        } | ({"base": self.base} if self.base else {})

    def describe(self) -> str:
        c = self.cases[0]
        het = "" if self.identical_cases() else " (heterogeneous)"
        base = f" (base {self.base})" if self.base and self.base != self.name else ""
        return (f"{self.name}{base}: N={self.n_cases}{het}, a={c.a:g}, b={c.b:g}, c={c.c:g}, d={c.d:g}, "
                f"e={c.e:g}, alpha={self.alpha:g}, beta={self.beta:g}, m={c.m:g}, "
                f"band=[{c.T_l:g}, {c.T_u:g}]"
                + ("" if self.compressor is None else "; " + self.compressor.describe()))
