"""Reset maps R: (x, delta) -> (map(x), new mode), applied when a trajectory reaches a facet.

The paper's reset maps are the identity on x and change only the mode; ``map`` is there for
models whose jumps also move the state.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Hashable

import numpy as np


@dataclass(frozen=True)
class Reset:
    """A reset map to mode ``target``.

    Attributes
    ----------
    target : the mode after the jump.
    map : x -> x+, the state after the jump; None for the identity.
    """

    target: Hashable
    map: Callable | None = None

    def __call__(self, x) -> tuple[np.ndarray, Hashable]:
        x = np.asarray(x, dtype=float)
        return (x.copy() if self.map is None else np.asarray(self.map(x), dtype=float)), self.target


def flip(delta: tuple, i: int) -> Reset:
    """The reset that toggles component i of a binary mode delta (the paper's l(i, delta))."""
    new = list(delta)
    new[i] = 1 - new[i]
    return Reset(target=tuple(new))
