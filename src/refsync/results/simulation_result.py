"""The result of a simulation: switching events, optional samples, final states, provenance."""
from __future__ import annotations

from typing import TYPE_CHECKING

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .io import atomic_path

if TYPE_CHECKING:  # pandas takes 0.35 to 0.5 s to import: loaded where a table is built
    import pandas as pd

SUMMARY_MAX_CASES = 8  # the terminal summary lists each case's final temperature up to this N


@dataclass
class SimulationResult:
    """Events and samples of an ensemble of trajectories.

    Attributes
    ----------
    events : DataFrame (a dict of its columns as numpy arrays with ``simulate(...,
        table="numpy")``; :meth:`events_frame` gives the DataFrame either way), one row per
        switching: ``trajectory`` (0-based run index), ``t`` (s),
        ``j`` (jump count after the switching), ``case`` (1-based), ``valve`` (the case's new
        delta), ``T_1`` ... ``T_N`` (degrees C) and ``P`` (bar) at the switching; in the
        ``narrow`` layout ``T`` (the switching case's temperature) replaces ``T_1 .. T_N``
        (:mod:`refsync.results.events`; :meth:`state_at` recovers every case's state). With a
        compressor rack also ``stages`` (stages running after the event), and a stage change
        is a row with ``case = 0`` and ``valve`` 1 (a start) or 0 (a stop).
    samples : xarray Dataset with ``T`` (trajectory, time, case), ``P`` (trajectory, time) and
        ``valve`` (trajectory, time, case) on the grid t0 + k sample_dt, or None.
    init : initial states, shape (n, N + 1): T_1 ... T_N, P; ``init_valves`` shape (n, N).
    final : final states, shape (n, N + 1); ``final_valves`` shape (n, N).
    provenance : preset, parameters, noise, seed, horizon, package version.
    kernel_seconds : wall time spent in the compiled kernel (compile excluded).
    final_stages, init_stages : with a compressor rack, the stages running at t_end and at t0
        per trajectory (shape (n,)); None without a rack.
    summaries : :class:`refsync.summaries.TrajectorySummaries` of a run with
        ``simulate(..., summaries=SummarySpec(...))``, else None.
    """

    events: pd.DataFrame
    samples: object
    init: np.ndarray
    init_valves: np.ndarray
    final: np.ndarray
    final_valves: np.ndarray
    n_jumps: np.ndarray
    provenance: dict = field(default_factory=dict)
    kernel_seconds: float = 0.0
    final_stages: np.ndarray | None = None
    init_stages: np.ndarray | None = None
    summaries: object = None

    @property
    def n_trajectories(self) -> int:
        return self.init.shape[0]

    @property
    def n_cases(self) -> int:
        return self.init.shape[1] - 1

    @property
    def n_events(self) -> int:
        return int(self.n_jumps.sum())

    def state_at(self, trajectory: int, t: float):
        """Every case's state (T_1 .. T_N degrees C, P bar) and valves at time ``t`` (s) of
        one trajectory, from the event record (:func:`refsync.results.events.state_at`)."""
        from .events import state_at
        return state_at(self, trajectory, t)

    def events_frame(self) -> pd.DataFrame:
        """``events`` as a DataFrame (a run with ``simulate(..., table="numpy")`` holds a dict
        of numpy arrays, converted here)."""
        if isinstance(self.events, dict):
            import pandas as pd
            return pd.DataFrame(self.events)
        return self.events

    def trajectory_events(self, r: int) -> pd.DataFrame:
        ev = self.events_frame()
        return ev[ev["trajectory"] == r]

    def to_parquet(self, path) -> Path:
        """Write the events with the provenance in the file's key-value metadata (atomically)."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        table = pa.Table.from_pandas(self.events_frame(), preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[b"refsync"] = json.dumps(self.provenance, default=float).encode()
        table = table.replace_schema_metadata(meta)
        path = Path(path)
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return path

    def samples_to_netcdf(self, path) -> Path:
        if self.samples is None:
            raise ValueError("no samples were recorded (pass sample_dt)")
        path = Path(path)
        with atomic_path(path) as tmp:
            self.samples.to_netcdf(tmp, engine="netcdf4")
        return path

    def summary(self) -> str:
        p = self.provenance
        base = (p.get("plant") or {}).get("base")
        base = f", base {base}" if base and base != p.get("preset") else ""
        lines = [f"refsync simulate: {p.get('preset')} (N={self.n_cases}{base}), "
                 f"{self.n_trajectories} trajectories on [{p.get('t0', 0):g}, {p.get('t_end'):g}] s, "
                 f"eps={p.get('epsilon')}, clock={p.get('clock')}, method={p.get('method')}, "
                 f"seed={p.get('seed')}",
                 f"  {self.n_events} switchings ({self.n_events / max(self.n_trajectories, 1):.1f} "
                 f"per trajectory), kernel {self.kernel_seconds:.3f} s"]
        ev = self.events_frame()
        if len(ev):
            if "stages" in ev:
                rack = ev[ev["case"] == 0]
                starts = int((rack["valve"] == 1).sum())
                lines.append(f"  compressor: {starts} stage starts, {len(rack) - starts} stops; "
                             f"stages running at t_end: {self.final_stages.tolist()[:8]}"
                             + (" ..." if self.n_trajectories > 8 else ""))
                ev = ev[ev["case"] > 0]
            opens = ev[ev["valve"] == 1]
            lines.append(f"  valve openings: {len(opens)}, closings: {len(ev) - len(opens)}; "
                         f"P at switchings in [{ev['P'].min():.3f}, {ev['P'].max():.3f}] bar"
                         if "P" in ev and len(ev) else "")
        fin = self.final[0]
        if self.n_cases <= SUMMARY_MAX_CASES:
            temps = ", ".join(f"T_{i + 1}={x:.4f}" for i, x in enumerate(fin[:-1]))
        else:  # a short line whatever N
            temps = (f"T in [{fin[:-1].min():.4f}, {fin[:-1].max():.4f}] (mean "
                     f"{fin[:-1].mean():.4f}) over {self.n_cases} cases, "
                     f"{int(self.final_valves[0].sum())} valves open")
        lines.append(f"  final state of trajectory 0: {temps}, P={fin[-1]:.4f}")
        return "\n".join(x for x in lines if x)
