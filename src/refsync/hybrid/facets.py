"""Facets: the switching surfaces x[index] = level of a polyhedral mode domain.

A facet is active in a mode when trajectories of that mode can leave the domain through it.
Its signed distance u(x) = direction * (x[index] - level) is negative inside the domain,
zero on the facet and positive outside (the convention of the paper, Sec. 4): direction +1
for an upper bound (x[index] <= level inside), -1 for a lower bound (x[index] >= level).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable


@dataclass(frozen=True)
class Facet:
    """The guard x[index] = level, crossed in ``direction``.

    Attributes
    ----------
    index : the state coordinate the facet bounds (0-based).
    level : the coordinate's value on the facet (state units, e.g. degrees C).
    direction : +1 if the domain lies below the level (the facet is reached from below),
        -1 if it lies above.
    key : label of the facet in events (e.g. the display case), any hashable value.
    """

    index: int
    level: float
    direction: int
    key: Hashable = None

    def __post_init__(self):
        if self.direction not in (1, -1):
            raise ValueError(f"Facet.direction: {self.direction!r} is not allowed; "
                             "allowed: +1 or -1")

    def distance(self, x) -> float:
        """Signed distance u(x), positive outside the domain (state units)."""
        return self.direction * (float(x[self.index]) - self.level)

    def reached(self, x, tol: float = 0.0) -> bool:
        """True when x lies on the facet or beyond it (u(x) >= -tol)."""
        return self.distance(x) >= -tol
