"""The grid of a sweep: its definition, validation, tasks, chunks and per-task seeds.

A sweep is the cartesian product ``plants x cases x epsilon x clocks``; each point is a *task*
that estimates the synchronization prevalence f from ``n`` trajectories on [0, t_end] s. A task
may be split into *chunks* of at most ``chunk`` trajectories; chunk ``[start, stop)`` runs the
trajectories ``start .. stop - 1`` of the task's random streams, so the union of the chunks is
the same ensemble whatever the chunking.

Seeds (see ``docs/sweeps.md``): the task's seed is

    SeedSequence(sweep_seed, spawn_key=(key(plant), cases)).generate_state(1, uint64)[0] >> 1

where ``key(s)`` is the first 8 bytes of sha256(s) read as an integer, so it depends on the
sweep seed and the task's plant coordinates only: never on Python's salted ``hash``, the order
of the grid, the chunking, the worker or the machine. Trajectory r of a task uses child r of
``SeedSequence(task_seed)`` (``seed_offset = start`` for a chunk), through
:func:`refsync.analysis.prevalence.estimate_prevalence`.

epsilon and clock are left out of the key on purpose: the tasks of one plant along the eps
(and clock) axes share their random streams (common random numbers), as
:func:`refsync.analysis.prevalence.prevalence_curve` does, so the differences between
neighbouring eps are far less noisy than with independent streams. Every interval is still
valid for its own task.
"""
from __future__ import annotations

import hashlib
import re
import struct
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation as v
from ..errors import InputError
from ..analysis.prevalence import CI_METHODS
from ..analysis.sync import METRICS
from ..model.config import load_config
from ..model.presets import PRESETS, preset as get_preset
from ..noise.thickening import CLOCKS, METHODS, NoiseSpec

#: Keys of a sweep TOML file (``--config sweep.toml``); any other key is refused.
CONFIG_KEYS = ("presets", "configs", "epsilon", "cases", "clocks", "n", "t_end", "seed",
               "burn_in", "metric", "ci", "method", "dt", "chunk")

#: Largest grid accepted (tasks); beyond it the store's index gets unwieldy.
MAX_TASKS = 100_000
MAX_TRAJECTORIES = 10_000_000


@dataclass(frozen=True)
class Task:
    """One grid point: (plant, cases, epsilon, clock) and its seed.

    Attributes
    ----------
    plant : label of the parameter set (preset name or the config's name).
    cases : number of display cases N.
    epsilon : degrees C, half-width of the thickened switching surfaces.
    clock : what the hazard is integrated against.
    seed : the task's derived seed (see the module docstring).
    task_id : a stable file-name-safe identifier of the coordinates.
    """

    plant: str
    cases: int
    epsilon: float
    clock: str
    seed: int
    task_id: str

    def coords(self) -> dict:
        return {"plant": self.plant, "cases": self.cases, "epsilon": self.epsilon,
                "clock": self.clock}


@dataclass(frozen=True)
class Chunk:
    """Trajectories ``start .. stop - 1`` of a task."""

    task: Task
    start: int
    stop: int

    @property
    def name(self) -> str:
        return f"{self.task.task_id}__{self.start:08d}-{self.stop:08d}"

    @property
    def n(self) -> int:
        return self.stop - self.start


def chunk_ranges(n: int, chunk: int | None) -> list[tuple[int, int]]:
    """``[start, stop)`` of each chunk of ``n`` trajectories split ``chunk`` at a time."""
    k = chunk or n
    return [(a, min(a + k, n)) for a in range(0, n, k)]


def _str_key(s: str) -> int:
    return int.from_bytes(hashlib.sha256(s.encode("utf-8")).digest()[:8], "little")


def _float_key(x: float) -> int:
    x = float(x) + 0.0  # -0.0 -> 0.0
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def task_seed(sweep_seed: int, plant: str, cases: int) -> int:
    """The seed of the tasks of plant ``plant`` with ``cases`` display cases (63-bit integer),
    derived from the sweep seed and those coordinates (see the module docstring)."""
    ss = np.random.SeedSequence(int(sweep_seed), spawn_key=(_str_key(plant), int(cases)))
    return int(ss.generate_state(1, dtype=np.uint64)[0]) >> 1


def task_id(plant: str, cases: int, epsilon: float, clock: str) -> str:
    """Readable, file-name-safe and unique: ``paper_N2_eps0.1_distance_<8 hex>``."""
    safe = re.sub(r"[^A-Za-z0-9.-]+", "-", plant)[:40]
    digest = hashlib.sha256(repr((plant, int(cases), _float_key(epsilon), clock))
                            .encode()).hexdigest()[:8]
    return f"{safe}_N{int(cases)}_eps{float(epsilon)!r}_{clock}_{digest}"


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep definition; build it with :func:`sweep_spec`.

    Attributes
    ----------
    plants : ``(label, kind, ref)`` per parameter set: kind ``"preset"`` (ref = the name) or
        ``"config"`` (ref = the TOML file's resolved path).
    cases : numbers of display cases, or ``(None,)`` for each plant's own.
    epsilon : degrees C.
    clocks : clock names.
    n : trajectories per task.
    t_end : s, horizon of every trajectory.
    seed : sweep seed.
    burn_in : s, start of the window over which f is measured.
    metric : synchronization measure of :func:`refsync.analysis.prevalence.estimate_prevalence`.
    ci : confidence interval across trajectories: ``t`` (Student-t) or ``bca`` (bootstrap).
    method, dt : the noise simulation method (and its step, s).
    chunk : trajectories per chunk (``n`` when the tasks are not split).
    """

    plants: tuple
    cases: tuple
    epsilon: tuple
    clocks: tuple
    n: int
    t_end: float
    seed: int
    burn_in: float = 0.0
    metric: str = "peak"
    ci: str = "t"
    method: str = "exact"
    dt: float | None = None
    chunk: int = 0
    _plants: dict = field(default_factory=dict, compare=False, repr=False)

    # -- plants -------------------------------------------------------------------------
    def plant(self, label: str, cases: int):
        """The :class:`refsync.Plant` of a task."""
        return self._plants[(label, cases)]

    def plant_points(self) -> list[tuple[str, int]]:
        """``(label, N)`` for every plant and number of cases, in grid order."""
        return list(self._plants)

    # -- tasks --------------------------------------------------------------------------
    def tasks(self) -> list[Task]:
        out = []
        for label, cases in self._plants:
            for eps in self.epsilon:
                for clock in self.clocks:
                    out.append(Task(label, cases, float(eps), clock,
                                    task_seed(self.seed, label, cases),
                                    task_id(label, cases, eps, clock)))
        return out

    def chunks(self, task: Task) -> list[Chunk]:
        return [Chunk(task, a, b) for a, b in chunk_ranges(self.n, self.chunk)]

    def noise(self, task: Task) -> NoiseSpec:
        return NoiseSpec(epsilon=task.epsilon, clock=task.clock, method=self.method, dt=self.dt)

    # -- fingerprint ----------------------------------------------------------------------
    def fixed(self) -> dict:
        """The parameters every task shares; a store made with others is refused."""
        return {"n": self.n, "t_end": self.t_end, "seed": self.seed, "burn_in": self.burn_in,
                "metric": self.metric, "ci": self.ci, "method": self.method, "dt": self.dt,
                "chunk": self.chunk or None}

    def grid(self) -> dict:
        return {"plants": [list(p) for p in self.plants],
                "cases": list(self.cases), "epsilon": [float(e) for e in self.epsilon],
                "clocks": list(self.clocks)}

    def plant_parameters(self) -> dict:
        """``"label/N" -> plant.to_dict()`` for every plant point."""
        return {f"{label}/{n}": _plant_dict(p) for (label, n), p in self._plants.items()}


def _plant_dict(plant) -> dict:
    d = plant.to_dict()
    d["sizing"] = dict(plant.sizing)
    return d


def _list(value, source: str, item=None) -> list:
    """A comma-separated string or a sequence, non-empty."""
    if isinstance(value, str):
        parts = [p.strip() for p in value.split(",")]
        if parts == [""]:
            parts = []
        if any(p == "" for p in parts):
            v.fail(source, value, "a comma-separated list", "malformed")
    elif isinstance(value, (list, tuple)):
        parts = list(value)
    else:
        parts = [value]
    if not parts:
        v.fail(source, value, "a non-empty list", "empty")
    out = [item(p) if item else p for p in parts]
    seen = set()
    for x in out:
        if x in seen:
            v.fail(source, value, "a list without repeated values", f"repeating {x!r}")
        seen.add(x)
    return out


def sweep_spec(plants=("paper",), epsilon=(0.0,), *, cases=None, clocks=("distance",), n=8,
               t_end=5e4, seed=0, burn_in=0.0, metric="peak", ci="t", method="exact", dt=None,
               chunk=None,
               sources: dict | None = None, base_dir=None) -> SweepSpec:
    """Validate a sweep definition.

    Parameters
    ----------
    plants : preset names and/or plant TOML files (items ending in ``.toml``); a list or a
        comma-separated string.
    epsilon : degrees C, each in [0, half the narrowest band).
    cases : numbers of display cases (default: each plant's own).
    clocks : clock names (``distance``, ``arclength``, ``time``).
    n : trajectories per task; t_end : s; seed : sweep seed (>= 0); burn_in : s, in [0, t_end).
    metric : synchronization measure; ci : ``t`` or ``bca``.
    method, dt : noise simulation method and its step (s).
    chunk : trajectories per chunk (default: one chunk per task).
    sources : names to use in error messages per parameter (CLI flags, config keys); the
        default is ``argument <name>``.
    base_dir : folder that relative plant TOML paths are relative to (default: the cwd).
    """
    src = {k: f"argument {k}" for k in ("plants", "epsilon", "cases", "clocks", "n", "t_end",
                                        "seed", "burn_in", "metric", "ci", "method", "dt", "chunk")}
    src.update(sources or {})
    n = v.as_int(n, src["n"], 1, MAX_TRAJECTORIES)
    t_end = v.in_range(t_end, src["t_end"], 0.0, 1e15, lo_open=True)
    seed = v.as_int(seed, src["seed"], 0)
    burn_in = v.in_range(burn_in, src["burn_in"], 0.0, t_end, hi_open=True)
    from ..analysis.costs import SWEEP_METRICS
    v.choice(metric, src["metric"], METRICS + tuple(m for m in SWEEP_METRICS if m not in METRICS))
    v.choice(ci, src["ci"], CI_METHODS)
    v.choice(method, src["method"], METHODS)
    if dt is not None:
        dt = v.in_range(dt, src["dt"], 0.0, None, lo_open=True)
    if method == "sampled" and dt is None:
        v.fail(src["dt"], None, "a step > 0 s (required by method sampled)", "missing")
    chunk = 0 if chunk is None else v.as_int(chunk, src["chunk"], 1, MAX_TRAJECTORIES)
    if chunk >= n:
        chunk = 0  # one chunk per task: the same partition as no chunking
    eps = _list(epsilon, src["epsilon"], lambda x: v.in_range(x, src["epsilon"], 0.0, None))
    clocks = _list(clocks, src["clocks"], lambda x: v.choice(str(x).strip(), src["clocks"], CLOCKS))
    case_list = (None,) if cases is None else tuple(
        _list(cases, src["cases"], lambda x: v.as_int(x, src["cases"], 1, 100_000)))
    refs = _list(plants, src["plants"], lambda x: str(x).strip())

    plant_defs, built = [], {}
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    for ref in refs:
        if ref.endswith(".toml"):
            path = Path(ref) if Path(ref).is_absolute() else base / ref
            plant = load_config(path, source=f"{src['plants']} {ref}")
            kind, stored = "config", str(path.resolve())
        else:
            if ref not in PRESETS:
                v.fail(src["plants"], ref, "one of " + ", ".join(sorted(PRESETS))
                       + ", or a plant FILE.toml", "unknown")
            plant = get_preset(ref)
            kind, stored = "preset", ref
        label = plant.name if kind == "config" else ref
        if any(p[0] == label for p in plant_defs):
            v.fail(src["plants"], ref, "parameter sets with distinct names", f"repeating {label!r}")
        plant_defs.append((label, kind, stored))
        for c in case_list:
            p = plant if c is None or c == plant.n_cases else plant.with_cases(c)
            if p.n_cases < 2:
                v.fail(src["cases"] if c is not None else src["plants"], p.n_cases,
                       "at least 2 display cases (synchronization needs two)", "too few cases")
            key = (label, p.n_cases)
            if key in built:
                v.fail(src["cases"], c, "distinct numbers of cases", "repeating")
            # eps must fit every plant's bands; the message names the flag/key
            for e in eps:
                NoiseSpec(epsilon=e).eps_array(p, source=src["epsilon"])
            built[key] = p
    n_tasks = len(built) * len(eps) * len(clocks)
    if n_tasks > MAX_TASKS:
        v.fail("sweep grid", n_tasks, f"at most {MAX_TASKS} tasks", "too large")
    return SweepSpec(plants=tuple(plant_defs), cases=case_list, epsilon=tuple(eps),
                     clocks=tuple(clocks), n=n, t_end=t_end, seed=seed, burn_in=burn_in,
                     metric=metric, ci=ci, method=method, dt=dt, chunk=chunk, _plants=built)


def read_sweep_config(path) -> dict:
    """The keys of a sweep TOML file (validated by :func:`sweep_spec` later).

    Returns the keyword arguments of :func:`sweep_spec` plus ``sources`` and ``base_dir``.
    Unknown keys are refused; see :data:`CONFIG_KEYS` and ``docs/sweeps.md``.
    """
    path = Path(path)
    where = f"--config {path}"
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"{where}: cannot read ({exc.strerror}); allowed: a readable TOML file") \
            from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: malformed TOML ({exc}); allowed: valid TOML") from None
    if "sweep" in data and isinstance(data["sweep"], dict) and len(data) == 1:
        data = data["sweep"]  # a [sweep] table is accepted too
    for key in data:
        if key not in CONFIG_KEYS:
            raise InputError(f"{where}: unknown key {key!r}; allowed: {', '.join(CONFIG_KEYS)}")
    kw = {}
    sources = {}
    plants = []
    for key in ("presets", "configs"):
        if key in data:
            val = data[key]
            if not isinstance(val, list) or not all(isinstance(x, str) for x in val):
                v.fail(f"{where} key {key}", val, "a list of strings", "malformed")
            if key == "configs":
                bad = [x for x in val if not x.endswith(".toml")]
                if bad:
                    v.fail(f"{where} key configs", bad[0], "plant files ending in .toml",
                           "not a .toml file")
            else:
                bad = [x for x in val if x not in PRESETS]
                if bad:
                    v.fail(f"{where} key presets", bad[0], "one of " + ", ".join(sorted(PRESETS)),
                           "unknown")
            plants += val
    if "presets" in data or "configs" in data:
        if not plants:
            v.fail(f"{where} keys presets/configs", [], "at least one parameter set", "empty")
        kw["plants"] = plants
        sources["plants"] = f"{where} key {'configs' if 'configs' in data else 'presets'}"
    for key in ("epsilon", "cases", "clocks", "n", "t_end", "seed", "burn_in", "metric", "ci",
                "method", "dt", "chunk"):
        if key in data:
            val = data[key]
            if key in ("epsilon", "cases", "clocks") and not isinstance(val, list):
                val = [val]
            kw[key] = val
            sources[key] = f"{where} key {key}"
    kw["sources"] = sources
    kw["base_dir"] = path.parent
    return kw


__all__ = ["CONFIG_KEYS", "Task", "Chunk", "SweepSpec", "sweep_spec", "read_sweep_config",
           "task_seed", "task_id", "chunk_ranges"]
