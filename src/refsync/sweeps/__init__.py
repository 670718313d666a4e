"""Sweeps of the synchronization prevalence over grids of plants, plant sizes, eps and clocks,
run on Dask distributed (a local cluster or an existing scheduler) into a resumable store.

::

    from refsync.sweeps import run_sweep, load_sweep
    res = run_sweep(plants=["paper"], epsilon=[0, 0.1, 0.2], n=8, t_end=5e4, seed=7,
                    store="sweep-store")
    res.to_pandas()      # one row per task: plant, cases, epsilon, clock, f, ci_low, ci_high, ...
    res.to_xarray()      # dims plant, cases, epsilon, clock (and trajectory)

See ``docs/sweeps.md``.
"""
from .engine import SweepError, SweepResult, load_sweep, run_sweep
from .grid import CONFIG_KEYS, SweepSpec, Task, read_sweep_config, sweep_spec, task_seed
from .store import SweepStore, read_log

__all__ = ["run_sweep", "load_sweep", "SweepResult", "SweepError", "SweepSpec", "Task",
           "sweep_spec", "read_sweep_config", "task_seed", "CONFIG_KEYS", "SweepStore", "read_log"]
