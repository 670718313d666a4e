"""Designing de-synchronization: remedies, their objectives, targets and a recommendation.

A *remedy* (strategy) changes a plant, or the noise it runs with, according to one *level*:

* ``noise``: deliberate switching noise of half-width ``level`` degrees C on every case (the
  paper's mechanism used as a control), a :class:`~refsync.noise.thickening.NoiseSpec` with the
  design's clock (distance unless told otherwise) and method. It replaces the base noise.
* ``stagger``: deterministic offsets (the patent's adjusted cut-in / cut-out temperatures):
  case i's band [T_l, T_u] is shifted by ``-level * (i - 1) / (N - 1)`` degrees C (case 1 keeps
  its band, case N is shifted by ``-level``; N = 1: no shift). The base noise still applies.
* ``dither``: each case's band shifted by a fresh uniform draw in [-level, level] degrees C at
  every cut-out, held for the cycle; ``lockout``: a valve reaching its cut-in less than
  ``level`` seconds after another opened waits (until then, or until T_u + 1 degree C). Both
  are switching rules inside the compiled kernels (:class:`~refsync.model.remedies.Remedy`,
  ``docs/remedies.md``): the plant and the base noise stay as they are.

For each row (strategy, level) :func:`evaluate_row` runs **one** simulation of ``n``
trajectories and computes every objective from it, per trajectory:

* ``f``: the synchronization measure ``metric``: ``peak`` (share of synchronized pressure
  peaks, the default where the untreated plant has a synchronized orbit) or ``chi`` (otherwise).
  Orbit-relative measures use the **untreated** plant's references (its synchronized orbit's
  peak level and the single-case peak), so every row is measured on the same scale.
* the pressure-peak statistics per cooling episode (``peak_mean``, ``peak_p99``,
  ``peak_max``, bar; the maxima of P over each complete
  cooling episode peaking in the window);
* the costs of :mod:`refsync.analysis.costs` (issue 10), through :func:`cost_objectives`,
  measured against the **untreated** plant's bands: ``share_above_t_u`` is the time above the
  design cut-in T_u (the food's limit), also for a staggered case whose own band was moved.

Every row's means carry a 95 % Student-t interval across trajectories (``_ci_low`` /
``_ci_high``). All rows share the same random streams (trajectory r uses child r of
``SeedSequence(seed)`` in every row: common random numbers, as
:func:`refsync.analysis.prevalence.prevalence_curve`), and start from the same state: the
untreated plant's synchronized cut-out state (valves closed) clipped into each remedied band,
so a remedy has to break synchronization rather than avoid it.

Targets are conditions such as ``f<=0.5`` (:func:`parse_target`). The recommendation
(:func:`recommend`): among rows whose estimates (means) meet every target, the least ``cost``
(default ``share_above_t_u``, then ``temperature_mean_c`` as tie-breaker); remaining ties go to the
smallest ``|level|`` (the gentlest setting), then to the first row in grid order; None when no
row meets the targets.
"""
from __future__ import annotations

import dataclasses
import math
import operator
import re
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .. import __version__
from .. import validation as v
from ..errors import InputError, RefsyncError
from ..model.parameters import Plant
from ..model.remedies import Remedy
from ..noise.thickening import NoiseSpec

CONFIDENCE = 0.95
BATCH = 256  # trajectories simulated at once (bounds the memory of the event tables)
SYNC_METRICS = ("auto", "peak", "chi", "overlap", "phase", "coincidence")
DEFAULT_COST = "share_above_t_u"
TIE_BREAKER = "temperature_mean_c"


# -- objectives --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Objective:
    """An objective: its name (a key of the rows and of targets), unit and value range."""

    name: str
    unit: str
    description: str
    lower: float | None = None  # the interval is clipped to [lower, upper]
    upper: float | None = None


SYNC_OBJECTIVES = {
    "f": Objective("f", "1", "the synchronization measure (see metric)", 0.0, None),
    "chi": Objective("chi", "1", "synchrony index of Golomb and Rinzel", 0.0, 1.0),
}
PEAK_OBJECTIVES = {  # issue 9's episode peak statistics (plants without a rack)
    "peak_mean": Objective("peak_mean", "bar", "mean of the cooling episodes' pressure peaks",
                           0.0),
    "peak_p99": Objective("peak_p99", "bar", "99th percentile of the episodes' pressure peaks",
                          0.0),
    "peak_max": Objective("peak_max", "bar", "largest pressure peak of the episodes", 0.0),
}
#: Costs from refsync.analysis.costs (issue 10), under its names; the rack ones with a rack.
COST_OBJECTIVES = {
    "share_above_t_u": Objective("share_above_t_u", "1", "share of time a case is above its "
                                 "cut-in temperature T_u (mean over cases)", 0.0, 1.0),
    "temperature_mean_c": Objective("temperature_mean_c", "degC",
                                    "time-mean case temperature (mean over cases)"),
    "temperature_max_c": Objective("temperature_max_c", "degC", "largest case temperature"),
    "valve_cycles_per_hour": Objective("valve_cycles_per_hour", "1/h",
                                       "valve openings per case per hour (mean over cases)",
                                       0.0),
}
RACK_OBJECTIVES = {
    "starts_per_day": Objective("starts_per_day", "1/day", "compressor (stage) starts per day",
                                0.0),
    "stage_changes_per_day": Objective("stage_changes_per_day", "1/day",
                                       "stage starts and stops per day", 0.0),
    "pressure_p99_bar": Objective("pressure_p99_bar", "bar",
                                  "99th percentile of the suction pressure over time", 0.0),
}


def objectives_for(plant: Plant) -> dict[str, Objective]:
    """The objectives a design of ``plant`` reports, in row order (the costs only where this
    build has them: see :func:`cost_objectives`)."""
    out = {"f": SYNC_OBJECTIVES["f"], "chi": SYNC_OBJECTIVES["chi"]}
    if costs_available():
        out.update(COST_OBJECTIVES)
        if plant.compressor is not None:
            out.update(RACK_OBJECTIVES)
    if plant.compressor is None:
        out.update(PEAK_OBJECTIVES)
    return out


# -- the APIs of issues 9 and 10 ---------------------------------------------------------------
def costs_available() -> bool:
    """True when :mod:`refsync.analysis.costs` (issue 10) is in this build."""
    import importlib.util
    return importlib.util.find_spec("refsync.analysis.costs") is not None


def chi_values(run, t_end: float, burn_in: float) -> np.ndarray:
    """Per-trajectory chi of one simulation, from issue 9's measure
    (:func:`refsync.analysis.sync.sync_measure` with ``metric="chi"``)."""
    from .sync import sync_measure
    values, _ = sync_measure(run, "chi", t_end, burn_in=burn_in)
    return np.asarray(values, dtype=float)


def cost_objectives(run, plant: Plant, t_end: float, burn_in: float) -> dict[str, np.ndarray]:
    """Per-trajectory costs of one simulation from
    :func:`refsync.analysis.costs.trajectory_costs` (issue 10): ``{name: array over
    trajectories}`` for the names of :data:`COST_OBJECTIVES` (and :data:`RACK_OBJECTIVES` with
    a rack). Empty when the costs are not in this build."""
    if not costs_available():
        return {}
    from .costs import trajectory_costs
    names = list(COST_OBJECTIVES) + (list(RACK_OBJECTIVES) if plant.compressor is not None
                                     else [])
    if plant.compressor is not None and "stages" not in run.events.columns:
        raise RefsyncError("the simulation kernels of this build ignore the compressor rack "
                           "(no 'stages' in the events); the costs of a rack need them")
    events = run.events
    groups = dict(tuple(events.groupby("trajectory", sort=True)))
    empty = events.iloc[:0]
    out = {k: np.full(run.n_trajectories, np.nan) for k in names}
    for r in range(run.n_trajectories):
        c = trajectory_costs(plant, groups.get(r, empty), run.init[r], t_end,
                             init_valves=run.init_valves[r], burn_in=burn_in,
                             **_init_stages(run, r))
        for k in names:
            out[k][r] = c[k]
    return out


def _init_stages(run, r) -> dict:
    stages = getattr(run, "init_stages", None)
    return {} if stages is None else {"init_stages": int(np.ravel(stages)[r])}


def peak_pressure_objectives(episodes: pd.DataFrame, n: int, burn_in: float,
                             t_end: float) -> dict[str, np.ndarray]:
    """Per trajectory, the mean, 99th percentile and maximum (bar) of the pressure peaks of the
    complete cooling episodes peaking in [burn_in, t_end] s (issue 9's
    :func:`refsync.analysis.sync.episode_peak_stats`; NaN for a trajectory with none)."""
    from .sync import episode_peak_stats
    stats = episode_peak_stats(episodes, n, burn_in, t_end)
    return {"peak_mean": stats["mean"], "peak_p99": stats["p99"], "peak_max": stats["max"]}


# -- remedies ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Strategy:
    """A remedy with one level parameter.

    Attributes
    ----------
    name : the name used in ``--strategy NAME=LO:HI:COUNT`` and in the rows.
    unit : unit of the level.
    description : what the level means.
    available : False for remedies registered but not implemented in this build.
    """

    name: str
    unit: str
    description: str
    available: bool = True

    def check_level(self, plant: Plant, level: float, source: str) -> float:
        return v.as_float(level, source)

    def apply(self, plant: Plant, level: float, base_noise: NoiseSpec,
              source: str) -> tuple[Plant, NoiseSpec]:
        """The plant and noise of a row at ``level``."""
        raise NotImplementedError

    def remedy(self, level: float) -> Remedy | None:
        """The kernel remedy of a row at ``level`` (None: the plant and noise say it all)."""
        return None


@dataclass(frozen=True)
class NoiseStrategy(Strategy):
    def check_level(self, plant, level, source):
        level = v.in_range(level, source, 0.0, None)
        NoiseSpec(epsilon=level).eps_array(plant, source=f"{source} (noise half-width)")
        return level

    def apply(self, plant, level, base_noise, source):
        level = self.check_level(plant, level, source)
        return plant, dataclasses.replace(base_noise, epsilon=float(level))


@dataclass(frozen=True)
class StaggerStrategy(Strategy):
    def check_level(self, plant, level, source):
        self.apply(plant, level, NoiseSpec(), source)
        return float(level)

    def apply(self, plant, level, base_noise, source):
        level = v.as_float(level, source)
        staggered = stagger_plant(plant, level, source)
        base_noise.eps_array(staggered, source=f"{source} (base noise on the shifted bands)")
        return staggered, base_noise


@dataclass(frozen=True)
class KernelRemedyStrategy(Strategy):
    """``dither`` and ``lockout``: a :class:`~refsync.model.remedies.Remedy` the kernels
    simulate; the plant and the base noise are unchanged."""

    def check_level(self, plant, level, source, base_noise=None):
        level = v.in_range(level, source, 0.0, None)
        if plant is not None:
            eps = None if base_noise is None else base_noise.eps_array(plant)
            Remedy(self.name, level).validated(plant, eps, source=source)
        return level

    def apply(self, plant, level, base_noise, source):
        self.check_level(plant, level, source, base_noise)
        return plant, base_noise

    def remedy(self, level):
        return Remedy(self.name, float(level))


@dataclass(frozen=True)
class UnavailableStrategy(Strategy):
    reason: str = ""

    def check_level(self, plant, level, source):
        raise InputError(f"{source}: {self.name!r} is not available yet ({self.reason}); "
                         f"allowed: {', '.join(available_strategies())}")

    def apply(self, plant, level, base_noise, source):
        self.check_level(plant, level, source)


STRATEGIES: dict[str, Strategy] = {
    "noise": NoiseStrategy("noise", "degC", "half-width of deliberate switching noise on every "
                           "case"),
    "stagger": StaggerStrategy("stagger", "degC", "case i's band shifted by "
                               "-level (i - 1) / (N - 1)"),
    "dither": KernelRemedyStrategy("dither", "degC", "each band shifted by a fresh uniform "
                                   "draw in [-level, level] at every cut-out"),
    "lockout": KernelRemedyStrategy("lockout", "s", "a valve due to open within level seconds "
                                    "of another's opening waits (at most until T_u + 1 degC)"),
}


def available_strategies() -> list[str]:
    return [k for k, s in STRATEGIES.items() if s.available]


def get_strategy(name: str, source: str = "argument strategy") -> Strategy:
    v.choice(name, source, list(STRATEGIES))
    s = STRATEGIES[name]
    if not s.available:
        s.check_level(None, 0.0, source)
    return s


def stagger_offsets(n_cases: int, level: float) -> np.ndarray:
    """degrees C: the shift of case i's band, ``-level * (i - 1) / (N - 1)`` (0 when N = 1)."""
    if n_cases < 2:
        return np.zeros(n_cases)
    i = np.arange(1, n_cases + 1)
    return -float(level) * (i - 1) / (n_cases - 1)


def stagger_plant(plant: Plant, level: float, source: str = "argument level") -> Plant:
    """The plant with case i's band [T_l, T_u] shifted by ``-level (i - 1) / (N - 1)`` degrees C,
    checked: an infeasible shift (a case that can no longer warm past its cut-in, or whose open
    valve no longer cools it at its cut-in) raises a one-line :class:`InputError`."""
    level = v.as_float(level, source)
    shifts = stagger_offsets(plant.n_cases, level)
    cases = tuple(dataclasses.replace(c, T_l=c.T_l + s, T_u=c.T_u + s)
                  for c, s in zip(plant.cases, shifts))
    shifted = plant.replace(cases=cases, name=plant.name)
    try:
        return shifted.validated()
    except InputError as exc:
        lo, hi = stagger_range(plant)
        raise InputError(f"{source}: stagger level {level:g} degrees C makes the plant "
                         f"infeasible ({str(exc).split(';')[0]}); allowed: levels in "
                         f"({lo:g}, {hi:g}) degrees C for this plant") from None


def stagger_range(plant: Plant) -> tuple[float, float]:
    """The open interval of stagger levels (degrees C) the fixed-capacity feasibility conditions
    allow (a rack's own limits may narrow it): a shifted T_u must stay below b/a (the closed
    case warms past it) and above (g P_max + f) / k (the open valve cools the case there)."""
    p_max = (plant.beta + sum(c.m for c in plant.cases)) / plant.alpha
    n = plant.n_cases
    if n < 2:
        return -math.inf, math.inf
    lo, hi = -math.inf, math.inf
    for i, c in enumerate(plant.cases[1:], start=2):
        w = (i - 1) / (n - 1)
        k, f = c.a + c.c, c.b + c.e
        worst_p = p_max if c.d > 0 else 0.0
        hi = min(hi, (c.T_u - (c.d * worst_p + f) / k) / w)
        lo = max(lo, (c.T_u - c.b / c.a) / w)
    return lo, hi


# -- grid ---------------------------------------------------------------------------------------
def parse_strategy(text: str, source: str = "--strategy") -> tuple[str, list[float]]:
    """``NAME=LO:HI:COUNT`` -> (name, COUNT evenly spaced levels from LO to HI)."""
    if not isinstance(text, str) or "=" not in text:
        v.fail(source, text, "NAME=LO:HI:COUNT with NAME one of " + ", ".join(STRATEGIES),
               "malformed")
    name, _, spec = text.partition("=")
    name = name.strip()
    v.choice(name, source, list(STRATEGIES))
    get_strategy(name, f"{source} {name}")
    parts = spec.split(":")
    if len(parts) != 3:
        v.fail(source, text, "NAME=LO:HI:COUNT (three numbers separated by ':')", "malformed")
    lo = v.as_float(parts[0].strip(), f"{source} {name} LO")
    hi = v.as_float(parts[1].strip(), f"{source} {name} HI")
    count = v.as_int(parts[2].strip(), f"{source} {name} COUNT", 1, 10_000)
    if count == 1 and lo != hi:
        v.fail(f"{source} {name}", text, "LO == HI when COUNT is 1", "ambiguous")
    if count > 1 and not hi > lo:
        v.fail(f"{source} {name} HI", hi, f"HI > LO = {lo:g} when COUNT > 1", "not above LO")
    levels = [lo] if count == 1 else np.linspace(lo, hi, count).tolist()
    return name, [float(np.round(x, 12)) for x in levels]


def design_rows(strategies, plant: Plant, source: str = "--strategy") -> list[tuple[str, float]]:
    """The rows (strategy, level) of a grid, each level validated against the plant.

    ``strategies``: items ``"NAME=LO:HI:COUNT"`` or ``(name, levels)``.
    """
    if isinstance(strategies, (str, tuple)):
        strategies = [strategies]
    if not strategies:
        v.fail(source, None, "at least one NAME=LO:HI:COUNT")
    rows, seen = [], set()
    for item in strategies:
        if isinstance(item, str):
            name, levels = parse_strategy(item, source)
        else:
            name, levels = item
            get_strategy(name, source)
            levels = [v.as_float(x, f"{source} {name}") for x in np.atleast_1d(levels)]
        strat = STRATEGIES[name]
        for lv in levels:
            strat.check_level(plant, lv, f"{source} {name}")
            if (name, lv) in seen:
                v.fail(f"{source} {name}", lv, "each (strategy, level) once", "repeated")
            seen.add((name, lv))
            rows.append((name, float(lv)))
    return rows


# -- targets -----------------------------------------------------------------------------------
_OPS = {"<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt}
_TARGET_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|<|>)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Target:
    """A condition ``objective op value`` on a row's estimate (its mean)."""

    objective: str
    op: str
    value: float

    def met(self, estimate) -> bool:
        x = float(estimate) if estimate is not None else math.nan
        return bool(math.isfinite(x) and _OPS[self.op](x, self.value))

    def __str__(self):
        return f"{self.objective}{self.op}{self.value:g}"


def parse_target(text: str, allowed, source: str = "--target", aliases=None) -> Target:
    """``NAME<=X``, ``NAME<X``, ``NAME>=X``, ``NAME>X`` with NAME one of ``allowed`` (or an
    ``aliases`` key, e.g. the metric's own name for ``f``)."""
    m = _TARGET_RE.match(text) if isinstance(text, str) else None
    if not m:
        v.fail(source, text, "OBJECTIVE OP VALUE with OP one of <=, <, >=, > (e.g. f<=0.5)",
               "malformed")
    name, op, value = m.groups()
    aliases = aliases or {}
    names = list(allowed) + [a for a in aliases if a not in allowed]
    if name not in allowed and name not in aliases:
        v.fail(source, text, "objectives " + ", ".join(names), f"on an unknown objective {name!r}")
    value = v.as_float(value, f"{source} {name}")
    return Target(aliases.get(name, name), op, value)


# -- intervals ---------------------------------------------------------------------------------
def mean_interval(values, lower=None, upper=None, confidence: float = CONFIDENCE):
    """(mean, low, high) of i.i.d. per-trajectory values (NaN ignored): the Student-t interval
    of :func:`refsync.analysis.prevalence.confidence_interval`, clipped to [lower, upper]
    (None: no clip; temperatures can be negative)."""
    from .prevalence import confidence_interval
    return confidence_interval(values, "t", confidence, upper=upper, lower=lower)


# -- one row ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignContext:
    """What every row of a design shares: the untreated plant, its references and start."""

    plant: Plant
    metric: str
    init: tuple
    init_source: str
    orbit: object = None
    levels: object = None
    overlap_reference: float | None = None


def design_context(plant: Plant, metric: str = "auto", init=None,
                   source: str = "argument metric") -> DesignContext:
    """Resolve ``metric`` (``auto``: peak where the plant has a synchronized orbit, else chi),
    the references of the orbit-relative measures and the start state (issue 9's
    :func:`~refsync.analysis.prevalence.reference_context` and
    :func:`~refsync.analysis.prevalence.default_start`)."""
    from .prevalence import default_start, reference_context
    plant = plant.validated()
    metric = v.choice(metric, source, SYNC_METRICS)
    if plant.n_cases < 2:
        v.fail("plant", plant.n_cases, "at least 2 display cases (a synchronization measure)",
               "too few cases")
    resolved = None
    if metric == "auto":
        try:
            resolved = reference_context(plant, "peak", source=source)
            metric = "peak"
        except InputError:  # no synchronized orbit
            metric = "chi"
    orbit, levels, ref = resolved or reference_context(plant, metric, source=source)
    if init is not None:
        x, init_source = list(np.asarray(init, dtype=float)), "given"
    else:
        x, init_source = default_start(plant, orbit)
    return DesignContext(plant=plant, metric=metric, init=tuple(float(t) for t in x),
                         init_source=init_source, orbit=orbit, levels=levels,
                         overlap_reference=ref)


def _row_start(ctx: DesignContext, plant: Plant) -> list[float]:
    """The design's start, each T_i clipped into the remedied band of case i."""
    x = list(ctx.init)
    for i, c in enumerate(plant.cases):
        x[i] = min(max(x[i], c.T_l), c.T_u)
    return x


def evaluate_row(ctx: DesignContext, strategy: str, level: float, base_noise: NoiseSpec, *,
                 n: int, t_end: float, burn_in: float = 0.0, seed: int = 1, start: int = 0,
                 threads: int | None = None, source: str = "argument strategy") -> dict:
    """Simulate one row once and compute every objective per trajectory.

    Returns ``{"objectives": {name: array over trajectories start .. start + n - 1},
    "plant": the remedied plant, "noise": its NoiseSpec, "init": the start, "kernel_seconds"}``.
    """
    from ..simulation import simulate
    from .sync import cooling_episodes, sync_measure
    strat = get_strategy(strategy, source)
    plant, noise = strat.apply(ctx.plant, level, base_noise, f"{source} {strategy}")
    noise = noise.validated(plant)
    init = _row_start(ctx, plant)
    wanted = objectives_for(ctx.plant)
    parts: dict[str, list] = {k: [] for k in wanted}
    kernel = 0.0
    for lo in range(0, n, BATCH):
        m = min(BATCH, n - lo)
        run = simulate(plant, t_end, init, noise=noise, n=m, seed=seed, threads=threads,
                       seed_offset=start + lo, progress=False, remedy=strat.remedy(level))
        kernel += run.kernel_seconds
        metric = ctx.metric
        episodes = None
        if metric == "chi":
            f = chi_values(run, t_end, burn_in)
        else:
            f, episodes = sync_measure(run, metric, t_end, levels=ctx.levels,
                                       overlap_reference=ctx.overlap_reference, burn_in=burn_in)
        if plant.compressor is None and episodes is None:
            episodes = cooling_episodes(run.events, run.n_cases, n_trajectories=m,
                                        init_valves=run.init_valves,
                                        init_P=run.init[:, run.n_cases])
        parts["f"].append(np.asarray(f, dtype=float))
        if "chi" in parts:
            parts["chi"].append(f if metric == "chi" else chi_values(run, t_end, burn_in))
        if plant.compressor is None:
            for k, x in peak_pressure_objectives(episodes, m, burn_in, t_end).items():
                parts[k].append(x)
        # Costs against the untreated plant's limits: the dynamics between events do not
        # depend on the bands, and the food's limit is the design T_u, not a shifted one.
        for k, x in cost_objectives(run, ctx.plant, t_end, burn_in).items():
            parts[k].append(x)
    objectives = {k: np.concatenate(x) if x else np.full(n, np.nan) for k, x in parts.items()}
    return {"objectives": objectives, "plant": plant, "noise": noise, "init": init,
            "kernel_seconds": kernel}


def summarize_row(strategy: str, level: float, objectives: dict, metric: str,
                  plant: Plant) -> dict:
    """A row: strategy, level, and per objective the mean with its 95 % interval."""
    defs = objectives_for(plant)
    row = {"strategy": strategy, "level": float(level), "metric": metric}
    n_valid = None
    for name, values in objectives.items():
        d = defs[name]
        upper = d.upper
        if name == "f":
            from .sync import METRIC_UPPER
            upper = METRIC_UPPER.get(metric)
        mean, lo, hi = mean_interval(values, d.lower, upper)
        row[name], row[f"{name}_ci_low"], row[f"{name}_ci_high"] = mean, lo, hi
        if name == "f":
            n_valid = int(np.isfinite(np.asarray(values, dtype=float)).sum())
    row["n_valid"] = n_valid
    return row


# -- the design --------------------------------------------------------------------------------
@dataclass
class DesignResult:
    """A design: one row per (strategy, level), the per-trajectory objectives and the
    recommendation.

    Attributes
    ----------
    rows : DataFrame, one row per (strategy, level): ``strategy``, ``level``, ``metric``,
        ``n_valid`` and per objective its mean and ``_ci_low`` / ``_ci_high`` (95 % Student-t
        across trajectories).
    per_trajectory : DataFrame, one row per (strategy, level, trajectory) with every objective.
    recommendation : dict or None (see :func:`recommend`).
    targets : the targets; ``cost`` the objective minimised.
    objectives : name -> :class:`Objective` of the reported objectives.
    provenance : plant, noise, n, t_end, burn_in, seed, metric, init, version.
    """

    rows: pd.DataFrame
    per_trajectory: pd.DataFrame
    recommendation: dict | None
    targets: list
    cost: str
    objectives: dict
    provenance: dict
    seconds: float = 0.0
    store: str | None = None
    store_counts: dict | None = None  # {"computed": chunks, "reused": chunks} with a store

    def to_pandas(self) -> pd.DataFrame:
        return self.rows.copy()

    def to_dict(self) -> dict:
        """``{"rows": [...], "recommendation": {...} or None, ...}`` (JSON-ready)."""
        from ..results.io import json_ready
        rows = []
        for r in self.rows.to_dict(orient="records"):
            rows.append({k: (x.item() if hasattr(x, "item") else x) for k, x in r.items()})
        return json_ready({
            "rows": rows, "recommendation": self.recommendation,
            "targets": [str(t) for t in self.targets], "cost": self.cost,
            "objectives": {k: {"unit": o.unit, "description": o.description}
                           for k, o in self.objectives.items()},
            "provenance": self.provenance,
        })

    def to_xarray(self):
        """An ``xarray.Dataset`` along ``row`` (coordinates ``strategy``, ``level``) with each
        objective's mean and interval, and ``<objective>_per_trajectory`` along
        (``row``, ``trajectory``)."""
        import json

        import xarray as xr
        n_rows = len(self.rows)
        n = int(self.provenance["n"])
        data = {}
        for col in self.rows.columns:
            if col in ("strategy", "level"):
                continue
            vals = self.rows[col].to_numpy()
            if vals.dtype == object:
                vals = vals.astype(str)
            data[col] = (("row",), vals)
        pt = self.per_trajectory
        for name in self.objectives:
            arr = np.full((n_rows, n), np.nan)
            for i, (s, lv) in enumerate(zip(self.rows["strategy"], self.rows["level"])):
                sel = pt[(pt["strategy"] == s) & (pt["level"] == lv)]
                arr[i, sel["trajectory"].to_numpy(int)] = sel[name].to_numpy(float)
            data[f"{name}_per_trajectory"] = (("row", "trajectory"), arr,
                                              {"units": self.objectives[name].unit})
        ds = xr.Dataset(data, coords={"row": np.arange(n_rows),
                                      "strategy": ("row", self.rows["strategy"].astype(str).to_numpy()),
                                      "level": ("row", self.rows["level"].to_numpy(float)),
                                      "trajectory": np.arange(n)})
        for name, o in self.objectives.items():
            if name in ds:
                ds[name].attrs.update({"units": o.unit, "long_name": o.description})
        ds.attrs.update({"refsync_version": __version__,
                         "provenance": json.dumps(self.provenance, default=str),
                         "recommendation": json.dumps(self.recommendation, default=str),
                         "targets": json.dumps([str(t) for t in self.targets]),
                         "cost": self.cost,
                         "ci": f"{CONFIDENCE:.0%} Student-t across trajectories"})
        return ds


def recommend(rows, targets, cost: str = DEFAULT_COST) -> dict | None:
    """The recommended row: among the rows whose estimates meet every target, the least
    ``cost`` (with the default cost, ties broken by ``temperature_mean_c``); remaining ties to the
    smallest ``|level|``, then the first in grid order. None when no row meets the targets.

    ``rows``: a DataFrame or a list of dicts with ``strategy``, ``level`` and the objectives.
    """
    records = rows.to_dict(orient="records") if isinstance(rows, pd.DataFrame) else list(rows)
    keys = [cost] + ([TIE_BREAKER] if cost == DEFAULT_COST else [])
    best, best_key = None, None
    for order, r in enumerate(records):
        if not all(t.met(r.get(t.objective)) for t in targets):
            continue
        vals = [_finite(r.get(k)) for k in keys]
        if not math.isfinite(vals[0]):
            continue
        key = tuple(_rounded(x) for x in vals) + (abs(float(r["level"])), order)
        if best_key is None or key < best_key:
            best, best_key = r, key
    if best is None:
        return None
    out = {"strategy": best["strategy"], "level": float(best["level"]), "cost": cost,
           "cost_value": _finite(best.get(cost)),
           "cost_ci_low": _finite(best.get(f"{cost}_ci_low")),
           "cost_ci_high": _finite(best.get(f"{cost}_ci_high")),
           "targets_met": [{"target": str(t), "objective": t.objective,
                            "estimate": _finite(best.get(t.objective)),
                            "ci_low": _finite(best.get(f"{t.objective}_ci_low")),
                            "ci_high": _finite(best.get(f"{t.objective}_ci_high"))}
                           for t in targets]}
    if cost == DEFAULT_COST:
        out["tie_breaker"] = TIE_BREAKER
        out["tie_breaker_value"] = _finite(best.get(TIE_BREAKER))
    return out


def _finite(x) -> float:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return math.nan
    return x


def _rounded(x: float) -> float:
    """Costs compared to 12 decimals and 12 significant digits: equal costs computed in
    different orders, and a share of 1e-16 from rounding beside an exact 0, count as ties."""
    if not math.isfinite(x):
        return math.inf
    x = round(x, 12)
    return 0.0 if x == 0 else float(f"{x:.12g}")


def check_objective(name: str, allowed, source: str = "--cost") -> str:
    if name not in allowed:
        v.fail(source, name, "objectives " + ", ".join(allowed), "an unknown objective")
    return name


def prepare(plant: Plant, strategies, *, targets=(), cost: str = DEFAULT_COST,
            metric: str = "auto", init=None, sources: dict | None = None):
    """Validate a design's grid, targets and cost against the plant (before any simulation).
    Returns (context, rows, targets, allowed objectives)."""
    src = {"strategy": "argument strategies", "target": "argument targets",
           "cost": "argument cost", "metric": "argument metric"}
    src.update(sources or {})
    plant = plant.validated()
    v.choice(metric, src["metric"], SYNC_METRICS)
    rows = design_rows(strategies, plant, src["strategy"])
    allowed = list(objectives_for(plant))
    missing_costs = [] if costs_available() else list(COST_OBJECTIVES) + (
        list(RACK_OBJECTIVES) if plant.compressor is not None else [])
    ctx = design_context(plant, metric, init, src["metric"])
    aliases = {ctx.metric: "f"} if ctx.metric not in allowed else {}
    parsed = []
    for t in ([targets] if isinstance(targets, str) else list(targets)):
        if isinstance(t, Target):
            parsed.append(t)
            continue
        name = _TARGET_RE.match(t).group(1) if isinstance(t, str) and _TARGET_RE.match(t) else None
        _pending(name, missing_costs, src["target"], allowed)
        parsed.append(parse_target(t, allowed, src["target"], aliases))
    _pending(cost, missing_costs, src["cost"], allowed)
    check_objective(aliases.get(cost, cost), allowed, src["cost"])
    return ctx, rows, parsed, allowed


def _pending(name, missing, source, allowed):
    if name in missing:
        raise InputError(f"{source}: objective {name!r} is not in this build (the costs of "
                         "issue 10, refsync.analysis.costs, have not landed); allowed: "
                         "objectives " + ", ".join(allowed))


def run_design(plant: Plant, strategies, *, targets=(), cost: str = DEFAULT_COST,
               metric: str = "auto", noise: NoiseSpec | None = None, n: int = 20,
               t_end: float = 2e5, burn_in: float = 0.0, seed: int = 1, init=None,
               threads: int | None = None, store=None, scheduler: str | None = None,
               workers: int | None = None, chunk: int | None = None,
               progress=None, sources: dict | None = None) -> DesignResult:
    """Compare remedies on a plant.

    Parameters
    ----------
    plant : the untreated plant (at least two cases).
    strategies : items ``"NAME=LO:HI:COUNT"`` (levels evenly spaced) or ``(name, levels)``.
    targets : conditions such as ``"f<=0.5"`` or :class:`Target` objects.
    cost : objective minimised among the rows that meet the targets (default
        ``share_above_t_u``, ties by ``temperature_mean_c``).
    metric : ``auto`` (peak where the plant has a synchronized orbit, else chi), ``peak``,
        ``chi``, ``overlap``, ``phase``.
    noise : base noise of every row (default none; the ``noise`` remedy replaces its eps with
        the level and keeps its clock, distance by default).
    n : trajectories per row; t_end : s, horizon; burn_in : s, start of the counted window.
    seed : seed of the random streams, the same in every row (common random numbers).
    init : start state T_1..T_N (degrees C), P (bar); default the synchronized orbit's cut-out
        state (clipped into each remedied band).
    threads : kernel threads.
    store : a sweep store folder: run the rows on the sweep engine (Dask distributed,
        resumable); ``scheduler`` its address (default a local cluster), ``workers`` local
        worker processes, ``chunk`` trajectories per chunk.
    progress : callable given ``(strategy, level)`` after each row (in-process runs).
    sources : names of the arguments for error messages.

    Returns
    -------
    DesignResult
    """
    started = time.perf_counter()
    src = {"n": "argument n", "t_end": "argument t_end", "burn_in": "argument burn_in",
           "seed": "argument seed", "threads": "argument threads"}
    src.update(sources or {})
    n = v.as_int(n, src["n"], 1, 10_000_000)
    t_end = v.in_range(t_end, src["t_end"], 0.0, 1e15, lo_open=True)
    burn_in = v.in_range(burn_in, src["burn_in"], 0.0, t_end, hi_open=True)
    seed = v.as_int(seed, src["seed"], 0)
    if threads is not None:
        threads = v.as_int(threads, src["threads"], 1, 4096)
    base_noise = (noise or NoiseSpec()).validated(plant)
    ctx, rows, targets, allowed = prepare(plant, strategies, targets=targets, cost=cost,
                                          metric=metric, init=init, sources=sources)
    cost = {ctx.metric: "f"}.get(cost, cost) if cost not in allowed else cost
    if store is not None:
        from ..sweeps.design_tasks import DesignSpec, run_design_store
        spec = DesignSpec.make(ctx, rows, base_noise, n=n, t_end=t_end, burn_in=burn_in,
                               seed=seed, chunk=chunk)
        per_row, computed, reused = run_design_store(spec, store=store, scheduler=scheduler,
                                                     workers=workers, threads=threads,
                                                     sources=sources)
        store_counts = {"computed": computed, "reused": reused}
    else:
        per_row, store_counts = {}, None
        for strategy, level in rows:
            res = evaluate_row(ctx, strategy, level, base_noise, n=n, t_end=t_end,
                               burn_in=burn_in, seed=seed, threads=threads,
                               source=src.get("strategy", "argument strategies"))
            per_row[(strategy, level)] = res["objectives"]
            if progress is not None:
                progress(strategy, level)
    result = assemble(ctx, rows, per_row, targets, cost, base_noise, n=n, t_end=t_end,
                      burn_in=burn_in, seed=seed, seconds=time.perf_counter() - started,
                      store=None if store is None else str(store))
    result.store_counts = store_counts
    return result


def assemble(ctx: DesignContext, rows, per_row: dict, targets, cost, base_noise, *, n, t_end,
             burn_in, seed, seconds=0.0, store=None) -> DesignResult:
    """The :class:`DesignResult` from each row's per-trajectory objectives."""
    summary, long = [], []
    for strategy, level in rows:
        obj = per_row[(strategy, level)]
        summary.append(summarize_row(strategy, level, obj, ctx.metric, ctx.plant))
        frame = pd.DataFrame({k: np.asarray(x, dtype=float) for k, x in obj.items()})
        frame.insert(0, "trajectory", np.arange(len(frame)))
        frame.insert(0, "level", float(level))
        frame.insert(0, "strategy", strategy)
        long.append(frame)
    table = pd.DataFrame(summary)
    provenance = {
        "package": "refsync", "version": __version__, "plant": ctx.plant.to_dict(),
        "preset": ctx.plant.name, "n_cases": ctx.plant.n_cases,
        "rack": ctx.plant.compressor is not None, "metric": ctx.metric,
        "noise": dataclasses.asdict(base_noise), "n": n, "t_end": t_end, "burn_in": burn_in,
        "seed": seed, "init": list(ctx.init), "init_source": ctx.init_source,
        "strategies": {k: {"unit": s.unit, "level": s.description, "available": s.available}
                       for k, s in STRATEGIES.items()},
        "references": "orbit-relative measures use the untreated plant's synchronized orbit",
        "confidence": CONFIDENCE,
    }
    return DesignResult(rows=table, per_trajectory=pd.concat(long, ignore_index=True),
                        recommendation=recommend(table, targets, cost), targets=list(targets),
                        cost=cost, objectives=objectives_for(ctx.plant), provenance=provenance,
                        seconds=seconds, store=store)


# -- the sweep engine's task function ------------------------------------------------------------
def run_design_chunk(job: dict) -> dict:
    """One chunk of one design row on a sweep worker (see :mod:`refsync.sweeps.design_tasks`):
    a plain dict for the store, per-trajectory objectives under ``per_trajectory``."""
    import os
    import socket
    started = time.perf_counter()
    ctx = job["context"]
    res = evaluate_row(ctx, job["strategy"], job["level"], job["noise"],
                       n=job["stop"] - job["start"], t_end=job["t_end"], burn_in=job["burn_in"],
                       seed=job["seed"], start=job["start"], threads=job["threads"])
    f, lo, hi = mean_interval(res["objectives"]["f"], 0.0, None)
    worker = None
    try:
        from distributed import get_worker
        worker = get_worker().address
    except (ImportError, ValueError):
        pass
    return {"name": job["name"], "task_id": job["task_id"], "coords": job["coords"],
            "start": job["start"], "stop": job["stop"], "seed": job["seed"],
            "per_trajectory": {k: np.asarray(x, dtype=float)
                               for k, x in res["objectives"].items()},
            "arrays": {}, "f": f, "ci_low": lo, "ci_high": hi, "dwell": {},
            "meta": {"kind": "design", "strategy": job["strategy"], "level": job["level"],
                     "plant": res["plant"].to_dict(), "noise": dataclasses.asdict(res["noise"]),
                     "init": res["init"], "kernel_seconds": res["kernel_seconds"],
                     "seconds": time.perf_counter() - started, "host": socket.gethostname(),
                     "pid": os.getpid(), "worker": worker, "refsync": __version__}}


__all__ = ["STRATEGIES", "Strategy", "Target", "DesignResult", "Objective", "run_design",
           "evaluate_row", "design_context", "recommend", "parse_target", "parse_strategy",
           "design_rows", "stagger_plant", "stagger_offsets", "stagger_range", "mean_interval",
           "objectives_for", "cost_objectives", "chi_values", "run_design_chunk"]
