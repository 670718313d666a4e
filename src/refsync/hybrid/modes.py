"""Affine modes: the continuous dynamics dx/dt = A x + B of one discrete state.

The flow has the closed form

    [x(s); 1] = expm(s M) [x(0); 1],   M = [[A, B], [0, 0]],

the matrix exponential of the augmented (n + 1) x (n + 1) matrix, which holds for any A
(singular, defective or not) and needs no inverse of A. scipy's expm loses digits when two
eigenvalues nearly coincide without being equal (measured: 3e-6 relative for rates 0.056
and 0.056 (1 - 1e-12) at s = 1e4 s); the kernels' closed forms do not.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True, eq=False)
class AffineMode:
    """The affine vector field dx/dt = A x + B.

    Attributes
    ----------
    A : (n, n) array, 1/s.
    B : (n,) array, state units per second.
    """

    A: np.ndarray
    B: np.ndarray
    _M: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        A = np.array(self.A, dtype=float)
        B = np.array(self.B, dtype=float).reshape(-1)
        n = B.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A has shape {A.shape}; allowed: ({n}, {n}) to match B")
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = A
        M[:n, n] = B
        for name, value in (("A", A), ("B", B), ("_M", M)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def dim(self) -> int:
        return self.B.shape[0]

    def vector_field(self, x) -> np.ndarray:
        """dx/dt at state x (state units per second)."""
        return self.A @ np.asarray(x, dtype=float) + self.B

    def transition(self, s: float) -> np.ndarray:
        """expm(s M): maps the augmented state [x(0); 1] to [x(s); 1] (s in seconds)."""
        return expm(float(s) * self._M)

    def flow(self, x0, s: float) -> np.ndarray:
        """The state x(s) reached from x0 after s seconds."""
        z = np.append(np.asarray(x0, dtype=float), 1.0)
        return (self.transition(s) @ z)[:-1]

    def flow_grid(self, x0, h: float, n_steps: int) -> np.ndarray:
        """x(0), x(h), ..., x(n_steps h) by repeated products with expm(h M), shape
        (n_steps + 1, n). Rounding grows with the number of steps: use it to bracket, and
        :meth:`flow` for accurate values."""
        Phi = self.transition(h)
        z = np.append(np.asarray(x0, dtype=float), 1.0)
        out = np.empty((n_steps + 1, z.shape[0]))
        out[0] = z
        for k in range(n_steps):
            out[k + 1] = Phi @ out[k]
        return out[:, :-1]

    @cached_property
    def rate_scale(self) -> float:
        """The fastest rate of the flow, 1/s: the spectral radius of A (at least 1e-12)."""
        if self.dim == 0:
            return 1e-12
        return max(float(np.max(np.abs(np.linalg.eigvals(self.A)))), 1e-12)
