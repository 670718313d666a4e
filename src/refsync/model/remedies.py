"""De-synchronizing remedies simulated exactly by the kernels (issue 11).

* ``dither``: each case's band [T_l, T_u] is shifted by an offset o drawn uniform on
  [-level, level] degrees C at every cut-out (valve closing) and held for the whole cycle (the
  closed phase up to the cut-in at T_u + o, then the open phase up to the cut-out at T_l + o,
  where the next offset is drawn). The first offset of each case is drawn at t0. Switching
  noise, if any, is relative to the shifted band.
* ``lockout``: a closed valve that reaches its cut-in (its noisy switching point with noise)
  less than ``level`` seconds after another valve opened waits until ``level`` seconds after
  the last opening of any other valve, or until its temperature reaches
  T_u + ``max_overshoot``, whichever comes first.

Draw order (per trajectory, from its own xoshiro stream): at t0 the dither offsets of cases
1..N, then the noise draws of today (one per case); at a cut-out the case's new offset, then
its new noise draw. ``lockout`` draws nothing.

Several deferred valves that become free at one instant: the lowest case opens, and its opening
locks the others again, so they open one at a time ``level`` seconds apart (in case order)
unless the overshoot limit forces one open earlier. Valves reaching their cut-in at the same
instant with no lock: the lowest case opens, the others wait. An opening forced by the
overshoot counts as an opening (it locks the others). Valves open at t0 have not "opened":
the first lock starts with the first opening after t0.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .. import validation as v
from ..kernels.layout import REM_DITHER, REM_LOCKOUT, REM_NONE

REMEDY_KINDS = ("dither", "lockout")
REMEDY_CODE = {"dither": REM_DITHER, "lockout": REM_LOCKOUT}  # REM_NONE: no remedy


@dataclass(frozen=True)
class Remedy:
    """A remedy and its level.

    Attributes
    ----------
    kind : ``"dither"`` (level: half-width of the band offsets, degrees C) or ``"lockout"``
        (level: the least time between two valve openings, s).
    level : the level, >= 0 (0: the untreated plant's dynamics).
    max_overshoot : lockout only: degrees C above T_u at which a waiting valve opens anyway
        (> 0, default 1).
    """

    kind: str
    level: float
    max_overshoot: float = 1.0

    def validated(self, plant=None, eps=None, source: str = "argument remedy") -> "Remedy":
        """Check the remedy (against the plant's bands for dither): one-line InputError.

        Dither needs level + eps < (T_u - T_l) / 2 for every case (eps: the case's switching
        noise half-width), so that consecutive switching points of a case stay apart: the
        cut-out at T_l + o_old (+ eps) lies below the next cut-in at T_u + o_new (- eps)."""
        kind = v.choice(self.kind, f"{source} kind", REMEDY_KINDS)
        level = v.in_range(self.level, f"{source} level", 0.0, None)
        over = v.in_range(self.max_overshoot, f"{source} max_overshoot", 0.0, None,
                          lo_open=True)
        if kind == "dither" and plant is not None:
            eps = np.zeros(plant.n_cases) if eps is None else np.asarray(eps, dtype=float)
            for i, c in enumerate(plant.cases):
                half = 0.5 * (c.T_u - c.T_l) - float(eps[i])
                if not level < half:
                    v.fail(f"{source} level", level,
                           f"[0, {half:g}) degrees C for dither (level + eps < half the band "
                           f"width of case {i + 1})", "too large")
        return Remedy(kind, level, over)

    @property
    def code(self) -> int:
        return REMEDY_CODE[self.kind]

    def to_dict(self) -> dict:
        return asdict(self)
