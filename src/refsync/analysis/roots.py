"""Bracketed root finding for the analyses (the orbit's fixed point, the costs' levels).

:func:`brentq` is scipy's ``scipy.optimize.brentq`` (Brent's method: bisection, secant and
inverse quadratic interpolation on a sign-changing bracket), transcribed step for step from
scipy's C implementation (``scipy/optimize/Zeros/brentq.c``), so that it takes the same
iterates and returns the same float, bit for bit (``tests/test_roots.py`` compares the two).

Why not scipy's: importing ``scipy.optimize`` costs about 0.3 s of every command that finds
an orbit (``refsync orbit``, ``prevalence``, ``sweep``, ``reproduce``), measured on top of the
numpy, scipy.linalg and scipy.special that those commands load anyway
(``python -c "import scipy.special, numba; import time; t = time.perf_counter();
import scipy.optimize; print(time.perf_counter() - t)"``: 0.28 s); a sweep's chunks wait for
the orbit. The independent reference simulator (:mod:`refsync.hybrid`) keeps scipy's.
"""
from __future__ import annotations

import math

from ..errors import SimulationError


def brentq(f, a: float, b: float, xtol: float = 2e-12, rtol: float = 8.881784197001252e-16,
           maxiter: int = 100) -> float:
    """A root of ``f`` in [a, b], where f(a) and f(b) differ in sign; converged when the
    bracket is below ``xtol + rtol |x|`` (the arguments and defaults of scipy's). Raises
    ValueError for a bracket without a sign change (as scipy does) and SimulationError when
    ``maxiter`` iterations do not converge."""
    xpre, xcur = float(a), float(b)
    xblk = fblk = spre = scur = 0.0
    fpre = float(f(xpre))
    fcur = float(f(xcur))
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    if math.copysign(1.0, fpre) == math.copysign(1.0, fcur):
        raise ValueError("f(a) and f(b) must have different signs")
    for _ in range(maxiter):
        if fpre != 0.0 and fcur != 0.0 and \
                math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry  # a good short step
            else:
                spre = scur = sbis  # bisect
        else:
            spre = scur = sbis  # bisect
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = float(f(xcur))
    raise SimulationError(f"root finding did not converge in {maxiter} iterations "
                          f"(last x = {xcur!r})")
