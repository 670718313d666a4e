"""Hybrid systems (P, S, R) and their trajectories on a hybrid time domain.

A :class:`HybridSystem` is the paper's triple (Appendix, "Hybrid systems"):

* P: for each mode delta a polyhedral domain, described by the facets through which
  trajectories leave it (:meth:`HybridSystem.facets`);
* S: for each mode an affine vector field dx/dt = A_delta x + B_delta
  (:meth:`HybridSystem.mode`);
* R: for each active facet a reset map to the next mode (:meth:`HybridSystem.reset`).

Modes are produced lazily by functions of delta and cached, so systems with 2^N modes
(N = 1000 display cases, say) are described without enumerating them.

A :class:`HybridTrajectory` lives on a hybrid time domain: the union of the intervals
[t_j, t_{j+1}] x {j}, j = 0, 1, ..., J, with t_0 <= t_1 <= ... (equal times are simultaneous
jumps). Interval j starts at state x_j in mode delta_j; jump j + 1 happens on a facet at
t_{j+1}.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Hashable, Sequence

import numpy as np
import pandas as pd

from .facets import Facet
from .modes import AffineMode
from .resets import Reset


class HybridSystem:
    """A hybrid system with affine modes, coordinate facets and reset maps.

    Parameters
    ----------
    dim : dimension n of the continuous state.
    mode : delta -> AffineMode, the flow of mode delta (delta any hashable value).
    facets : delta -> sequence of Facet, the active facets of mode delta. Their order is the
        order in which facets reached at the same instant switch.
    reset : (delta, facet) -> Reset, the jump taken on reaching ``facet`` in mode delta.
    initial_mode : x -> delta, the mode a trajectory starting at x begins in (optional).
    state_names : names of the n coordinates (default x_0, ..., x_{n-1}).
    name : label.
    cache_size : number of modes kept (None: unbounded).
    """

    def __init__(self, dim: int, mode: Callable[[Hashable], AffineMode],
                 facets: Callable[[Hashable], Sequence[Facet]],
                 reset: Callable[[Hashable, Facet], Reset],
                 initial_mode: Callable[[np.ndarray], Hashable] | None = None,
                 state_names: Sequence[str] | None = None, name: str = "hybrid system",
                 cache_size: int | None = 4096):
        self.dim = int(dim)
        self.name = name
        self.state_names = tuple(state_names) if state_names is not None else tuple(
            f"x_{i}" for i in range(self.dim))
        if len(self.state_names) != self.dim:
            raise ValueError(f"state_names has {len(self.state_names)} names; allowed: {self.dim}")
        self._initial_mode = initial_mode
        self._mode = lru_cache(maxsize=cache_size)(mode)
        self._facets = lru_cache(maxsize=cache_size)(lambda delta: tuple(facets(delta)))
        self._reset = reset

    def mode(self, delta) -> AffineMode:
        """The affine flow of mode delta."""
        m = self._mode(delta)
        if m.dim != self.dim:
            raise ValueError(f"mode {delta!r} has dimension {m.dim}; allowed: {self.dim}")
        return m

    def facets(self, delta) -> tuple[Facet, ...]:
        """The active facets of mode delta, in switching order."""
        return self._facets(delta)

    def reset(self, delta, facet: Facet) -> Reset:
        """The reset map taken on ``facet`` in mode delta."""
        return self._reset(delta, facet)

    def initial_mode(self, x):
        if self._initial_mode is None:
            raise ValueError(f"{self.name}: no initial_mode rule; pass the initial mode")
        return self._initial_mode(np.asarray(x, dtype=float))

    def inside(self, x, delta, tol: float = 0.0) -> bool:
        """True when x lies in the domain of mode delta, up to tol (u(x) <= tol on every
        active facet)."""
        return all(f.distance(x) <= tol for f in self.facets(delta))

    def __repr__(self) -> str:
        return f"HybridSystem({self.name!r}, dim={self.dim})"


@dataclass
class HybridTrajectory:
    """A trajectory on a hybrid time domain.

    Attributes
    ----------
    system : the hybrid system.
    times : t_0, ..., t_J (s): the start t_0 and the jump times t_1 <= ... <= t_J.
    states : x_j at the start of interval j, shape (J + 1, n) (the state right after jump j).
    modes : delta_j, the mode on interval j.
    facets : facets[j - 1] is the facet of jump j (j = 1..J).
    t_end : s, end of the last interval.
    """

    system: HybridSystem
    times: list = field(default_factory=list)
    states: list = field(default_factory=list)
    modes: list = field(default_factory=list)
    facets: list = field(default_factory=list)
    t_end: float = 0.0

    @property
    def n_jumps(self) -> int:
        return len(self.times) - 1

    def domain(self) -> list[tuple[float, float, int]]:
        """The hybrid time domain as intervals (t_j, t_{j+1}, j), the last ending at t_end."""
        ends = self.times[1:] + [self.t_end]
        return [(self.times[j], ends[j], j) for j in range(len(self.times))]

    def __call__(self, t: float, j: int | None = None) -> np.ndarray:
        """The state at hybrid time (t, j); j defaults to the last interval containing t."""
        if j is None:
            j = int(np.searchsorted(np.asarray(self.times), t, side="right")) - 1
        t0, t1, _ = self.domain()[j]
        if not (t0 <= t <= t1):
            raise ValueError(f"t = {t!r} is outside interval {j}; allowed: [{t0}, {t1}]")
        return self.system.mode(self.modes[j]).flow(self.states[j], t - t0)

    def final(self) -> np.ndarray:
        """The state at t_end."""
        return self(self.t_end, len(self.times) - 1)

    def jumps(self) -> pd.DataFrame:
        """One row per jump: t (s), j, facet key, new mode, then the state at the jump."""
        rows = []
        for j in range(1, len(self.times)):
            rows.append([self.times[j], j, self.facets[j - 1].key, self.modes[j],
                         *self.states[j]])
        return pd.DataFrame(rows, columns=["t", "j", "facet", "mode", *self.system.state_names])
