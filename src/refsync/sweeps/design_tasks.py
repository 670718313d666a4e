"""Design rows as a task kind of the sweep engine (``refsync design --store``).

A design row (strategy, level) is a task; its ``n`` trajectories may be split into chunks as
a sweep's are. The engine (:func:`refsync.sweeps.engine.run_tasks`) runs each chunk with
:func:`refsync.analysis.design.run_design_chunk` on Dask distributed (a local cluster or
``--scheduler``), writes it to the same resumable store format (one NetCDF file per chunk and
a completion marker) and skips the chunks already complete on a rerun. Every row uses the
design's seed (common random numbers; chunk ``[start, stop)`` runs streams start .. stop - 1),
so the numbers do not depend on the chunking, the workers or on resuming, and equal those of an
in-process run.

The store's manifest holds ``fixed.kind = "design"``: a sweep store and a design store refuse
each other (their fixed parameters differ), as do designs of other plants, n, t_end, seeds or
grids.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass

import numpy as np

from .grid import chunk_ranges


@dataclass(frozen=True)
class DesignTask:
    strategy: str
    level: float
    seed: int
    task_id: str

    def coords(self) -> dict:
        return {"strategy": self.strategy, "level": self.level}


@dataclass(frozen=True)
class DesignChunk:
    task: DesignTask
    start: int
    stop: int

    @property
    def name(self) -> str:
        return f"{self.task.task_id}__{self.start:08d}-{self.stop:08d}"


def design_task_id(strategy: str, level: float) -> str:
    digest = hashlib.sha256(repr((strategy, float(level))).encode()).hexdigest()[:8]
    safe = re.sub(r"[^A-Za-z0-9.-]+", "-", f"{float(level)!r}")
    return f"design_{strategy}_{safe}_{digest}"


@dataclass(frozen=True)
class DesignSpec:
    """The rows of a design with everything a worker needs (the store's fingerprint too)."""

    context: object
    rows: tuple
    noise: object
    n: int
    t_end: float
    burn_in: float
    seed: int
    chunk: int = 0

    @classmethod
    def make(cls, context, rows, noise, *, n, t_end, burn_in, seed, chunk=None):
        from .. import validation as v
        chunk = 0 if chunk is None else v.as_int(chunk, "argument chunk", 1, 10_000_000)
        if chunk >= n:
            chunk = 0
        return cls(context, tuple((s, float(lv)) for s, lv in rows), noise, int(n),
                   float(t_end), float(burn_in), int(seed), chunk)

    def tasks(self) -> list[DesignTask]:
        return [DesignTask(s, lv, self.seed, design_task_id(s, lv)) for s, lv in self.rows]

    def chunks(self, task: DesignTask) -> list[DesignChunk]:
        return [DesignChunk(task, a, b) for a, b in chunk_ranges(self.n, self.chunk)]

    def fixed(self) -> dict:
        return {"kind": "design", "n": self.n, "t_end": self.t_end, "seed": self.seed,
                "burn_in": self.burn_in, "metric": self.context.metric,
                # through JSON, as the stored manifest is (a per-case eps tuple becomes a list)
                "noise": json.loads(json.dumps(dataclasses.asdict(self.noise))),
                "init": list(self.context.init),
                "chunk": self.chunk or None}

    def grid(self) -> dict:
        return {"rows": [[s, lv] for s, lv in self.rows]}

    def plant_parameters(self) -> dict:
        d = self.context.plant.to_dict()
        d["sizing"] = dict(self.context.plant.sizing)
        if getattr(self.context.plant, "compressor", None) is not None:
            d["compressor"] = self.context.plant.compressor.to_dict()
        return {"base": d}


def _design_job(spec: DesignSpec, chunk: DesignChunk, threads) -> dict:
    t = chunk.task
    return {"context": spec.context, "strategy": t.strategy, "level": t.level,
            "noise": spec.noise, "n": spec.n, "t_end": spec.t_end, "burn_in": spec.burn_in,
            "seed": spec.seed, "start": chunk.start, "stop": chunk.stop, "threads": threads,
            "name": chunk.name, "task_id": t.task_id, "coords": t.coords()}


def run_design_store(spec: DesignSpec, *, store, scheduler=None, workers=None, threads=None,
                     progress=False, sources=None) -> dict:
    """Run (or resume) the design's rows in the store folder; returns
    ``({(strategy, level): {objective: array over the n trajectories}}, chunks computed,
    chunks reused from the store)``."""
    from ..analysis.design import run_design_chunk
    from .engine import run_tasks
    src = {"store": "argument store", "scheduler": "argument scheduler"}
    src.update({k: x for k, x in (sources or {}).items() if k in ("store", "scheduler")})

    def finish(st, computed, n_chunks, n_todo, started):
        out = {}
        for task in spec.tasks():
            parts = sorted((st.read_chunk(c.name) for c in spec.chunks(task)),
                           key=lambda p: p["start"])
            names = list(parts[0]["per_trajectory"])
            out[(task.strategy, task.level)] = {
                k: np.concatenate([np.asarray(p["per_trajectory"][k], dtype=float)
                                   for p in parts]) for k in names}
        return out, computed, n_chunks - n_todo
    return run_tasks(spec, store=store, runner=run_design_chunk, job=_design_job,
                     finish=finish, scheduler=scheduler, workers=workers, threads=threads,
                     progress=progress, src=src)
