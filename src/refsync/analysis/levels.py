"""The two reference levels of the suction-pressure peak, computed from the model.

A *cooling episode* is a maximal interval during which at least one valve is open
(:mod:`refsync.analysis.sync`); its *peak* is the largest suction pressure P (bar) during it.
Two peak levels tell a synchronized episode from a desynchronized one:

``sync`` (bar)
    The peak of the synchronized orbit, ``find_orbit(plant).peak_pressure``: all cases open
    together at T_u and close together at T_l. Paper preset: 15.2331 bar (the paper's 15.23).

``single`` (bar)
    The peak of one case cooling alone, in the alternating (desynchronized) regime. Defined as
    follows, for each case i:

    1. *Alternating cut-in pressure* ``p_in``. The deterministic system is run from the
       staggered start T_i = T_l,i + (i - 1) (T_u,i - T_l,i) / N (the paper's (0, 2.5) for
       N = 2), P = beta / alpha (0.0679 bar for the paper preset, the paper's 0.068), for
       ``periods`` orbit periods; after the first ``skip`` periods, the cooling episodes in
       which exactly one valve opened are collected, and ``p_in`` is the mean pressure at
       their openings (cut-ins); the mean, because the alternating pattern of two cases has
       two cut-in pressures, 0.071 and 0.103 bar for the paper preset. If there are none (the
       staggered start locks into synchronization or clusters within ``skip`` periods),
       ``p_in`` falls back to
       beta / alpha, the pressure the manifold relaxes to while all valves are closed, and
       ``p_in_method`` says so.
    2. Case i opens alone at T_i = T_u,i and pressure ``p_in``, the other valves closed (they
       do not affect P while closed), and is followed with the model's own flow (a one-case
       plant with the same manifold, simulated by :func:`refsync.simulate`) until it reaches
       T_l,i and closes. Its peak is the largest P on that interval; P is monotone between
       switchings (dP/dt = -alpha P + beta + m), so it is max(p_in, P at the closing).

    ``single`` is the mean over the cases of these peaks (they are equal for identical
    cases). **With a compressor rack** the controller starts and stops stages as P moves, so
    a case cooling alone does not follow the fixed-capacity manifold of step 2; ``single`` is
    then the mean steady single peak of the alternating run itself (``single_observed``,
    which runs the plant with its rack), and step 2 only gives ``single_by_case`` and the
    ladder below (both on the full-capacity manifold; ``notes`` says so). Without an
    alternating run (``p_in_method`` the fallback) step 2 stands, with a note. Where the
    controller lets a lone case's peak reach the threshold (the physical pair on a 4-stage
    rack: lone peaks 1.85 and 2.10 bar in turn against the synchronized 2.14 bar), ``notes``
    says the peak measure does not separate the regimes there. Paper preset: p_in = 0.0862 bar, single = 9.6863 bar (the paper says "about 10");
    the deterministic run from (0, 2.5, 0.068) shows steady single peaks of 9.685 and 9.688
    bar in turn (mean 9.6863 bar, reported as ``single_observed``). Physical preset: sync
    1.3906 bar, single 0.7607 bar.

For N cases the ladder ``by_count[k]`` (k = 1..N) is the peak when cases 1..k open together at
their T_u from ``p_in`` with the others closed, an indication of the level of a cluster of k
cases; ``by_count[1]`` is ``single`` for identical cases. The classification uses only
``sync`` and ``single``: an episode is synchronized when its peak is closer to ``sync`` than to
``single``, i.e. above the midpoint ``threshold`` (when sync > single).

Reproduce the numbers above with::

    python -c "import refsync; from refsync.analysis.levels import peak_levels; \\
               print(peak_levels(refsync.preset('paper')))"
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputError, SimulationError
from ..model.parameters import Plant


@dataclass(frozen=True)
class PeakLevels:
    """Reference pressure-peak levels (bar) of a plant; see the module docstring.

    Attributes
    ----------
    sync : bar, peak of the synchronized orbit.
    single : bar, peak of one case cooling alone from the alternating cut-in pressure.
    threshold : bar, midpoint of ``sync`` and ``single``; a peak above it (when sync > single)
        is closer to ``sync`` and counts as synchronized.
    p_in : bar, the alternating cut-in pressure used for ``single``.
    p_in_method : ``"alternating run"`` or ``"fallback beta/alpha"``.
    single_by_case : bar, the single-case peak of each case.
    single_observed : bar, mean steady single peak of the alternating run (NaN if none).
    by_count : bar, {k: peak when k cases open together from p_in}, k = 1..N.
    period_s : s, period of the synchronized orbit.
    """

    sync: float
    single: float
    threshold: float
    p_in: float
    p_in_method: str
    single_by_case: tuple
    single_observed: float
    by_count: dict
    period_s: float
    notes: tuple = field(default_factory=tuple)

    def is_synchronized(self, peak):
        """True where ``peak`` (bar) is strictly closer to ``sync`` than to ``single``."""
        peak = np.asarray(peak, dtype=float)
        return np.abs(peak - self.sync) < np.abs(peak - self.single)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["single_by_case"] = list(self.single_by_case)
        d["by_count"] = {str(k): float(x) for k, x in self.by_count.items()}
        d["notes"] = list(self.notes)
        return d

    def __str__(self) -> str:
        ladder = ", ".join(f"{k}: {x:.4f}" for k, x in self.by_count.items())
        return (f"peak levels: sync {self.sync:.4f} bar, single {self.single:.4f} bar "
                f"(threshold {self.threshold:.4f} bar; p_in {self.p_in:.4f} bar by "
                f"{self.p_in_method}; observed single peaks {self.single_observed:.4f} bar); "
                f"k open together: {ladder}")


def _staggered_start(plant: Plant) -> list[float]:
    N = plant.n_cases
    T = [c.T_l + i * (c.T_u - c.T_l) / N for i, c in enumerate(plant.cases)]
    return T + [plant.beta / plant.alpha]


def alternating_cut_in(plant: Plant, period_s: float, periods: int = 12, skip: int = 2):
    """The alternating cut-in pressure (bar), how it was found, and the mean and the largest
    steady single peak (bar) of the deterministic run from the staggered start (see the module
    docstring)."""
    from ..simulation import simulate
    from .sync import episode_columns
    run = simulate(plant, periods * period_s, [_staggered_start(plant)], progress=False,
                   table="numpy")
    ep = episode_columns(run.events, plant.n_cases, init_valves=run.init_valves)
    steady = ep["complete"].astype(bool) & (ep["start_s"] >= skip * period_s) \
        & (ep["n_opened"] == 1)
    if not steady.any():
        return plant.beta / plant.alpha, "fallback beta/alpha", float("nan"), float("nan")
    return (float(np.mean(ep["P_start"][steady])), "alternating run",
            float(np.mean(ep["peak_P"][steady])), float(np.max(ep["peak_P"][steady])))


def cluster_peak(plant: Plant, cases, p_in: float) -> float:
    """Peak P (bar) when ``cases`` (0-based indices) open together at their T_u from pressure
    ``p_in`` (bar) with the other valves closed, followed until the last of them closes."""
    from ..simulation import simulate
    sub = Plant(cases=tuple(plant.cases[i] for i in cases), alpha=plant.alpha, beta=plant.beta,
                name=f"{plant.name} (cases {[i + 1 for i in cases]})")
    k = len(cases)
    # Generous bound on the open time: a case cooling from T_u to T_l takes well under this
    # (the open flow's slowest rate is alpha or k_i; the bound is the sum of ten time constants).
    arr = sub.as_arrays()
    rates = np.concatenate([np.abs(arr["k"]), [plant.alpha]])
    horizon = 10.0 * float(np.sum(1.0 / np.maximum(rates, 1e-6)))
    horizon = min(max(horizon, 1000.0), 1e7)
    run = simulate(sub, horizon, [[c.T_u for c in sub.cases] + [p_in]], valves=[1] * k,
                   progress=False, table="numpy")
    ev = run.events
    closes = np.nonzero(ev["valve"] == 0)[0]
    if len(closes) < k or (ev["valve"][: closes[k - 1] + 1] == 1).any():
        raise SimulationError(f"{plant.name}: a case opened alone at T_u never reached T_l "
                              f"within {horizon:g} s (the open equilibrium lies above T_l)")
    last = closes[k - 1]
    # P is monotone between switchings, so its maximum is at p_in or at one of the closings.
    return float(max(p_in, ev["P"][: last + 1].max()))


def peak_levels(plant: Plant, orbit=None) -> PeakLevels:
    """The sync and single-case peak levels (bar) of ``plant``, computed from the model.

    Parameters
    ----------
    plant : the plant (at least two cases).
    orbit : its :class:`~refsync.analysis.orbit.OrbitResult`, if already computed.
    """
    from .orbit import find_orbit
    plant = plant.validated()
    if plant.n_cases < 2:
        raise InputError(f"plant: {plant.n_cases!r} display case is too few for a synchronization "
                         "measure; allowed: at least 2 cases")
    orbit = orbit if orbit is not None else find_orbit(plant)
    p_in, how, observed, observed_max = alternating_cut_in(plant, orbit.period_s)
    by_case = tuple(cluster_peak(plant, [i], p_in) for i in range(plant.n_cases))
    single = float(np.mean(by_case))
    by_count = {1: single}
    for k in range(2, plant.n_cases + 1):
        by_count[k] = cluster_peak(plant, list(range(k)), p_in)
    sync = float(orbit.peak_pressure)
    notes = []
    if plant.compressor is not None:
        # The rack's stages follow P: a lone case's peak is the one the alternating run shows
        # (on the fixed full-capacity manifold it would be far lower: 0.84 against 1.95 bar
        # for the physical pair on the 4-stage rack of tests/test_pin_rack.py).
        if np.isfinite(observed):
            single = float(observed)
            notes.append("compressor rack: single is the alternating run's observed single "
                         "peak; single_by_case and by_count are on the full-capacity manifold")
            if sync > single and observed_max >= 0.5 * (sync + single):
                notes.append(f"compressor rack: lone-case peaks reach {observed_max:.4g} bar, "
                             "above the threshold: the peak classification counts some "
                             "desynchronized episodes as synchronized for this plant; prefer "
                             "an orbit-free measure (chi, coincidence)")
        else:
            notes.append("compressor rack without an alternating run: single is computed on "
                         "the full-capacity manifold and may be too low")
    if not sync > single:
        notes.append("the synchronized peak is not above the single-case peak: the peak "
                     "classification does not separate the regimes for this plant")
    return PeakLevels(sync=sync, single=single, threshold=0.5 * (sync + single), p_in=p_in,
                      p_in_method=how, single_by_case=by_case, single_observed=observed,
                      by_count=by_count, period_s=float(orbit.period_s), notes=tuple(notes))
