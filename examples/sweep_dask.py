# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A sweep on a local Dask cluster
#
# `run_sweep` estimates f(eps) on every point of a grid (plants x numbers of cases x eps x
# clocks). Each grid point is split into chunks of trajectories; the chunks run on a Dask
# distributed cluster (here a local one with two worker processes) and land in a store
# folder as they complete, so a rerun computes only what is missing (`docs/sweeps.md`).
# The CLI equivalent is `refsync sweep ... --store DIR`.

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from refsync.sweeps import load_sweep, run_sweep

store = Path(tempfile.mkdtemp()) / "sweep"
grid = dict(plants="paper", epsilon=[0.05, 0.1, 0.2], cases=[2, 3], n=8, t_end=2e4, seed=1,
            chunk=4)

# %%
result = run_sweep(store=store, workers=2, progress=False, **grid)
print(f"{result.computed} chunks computed, {result.reused} reused, {result.seconds:.1f} s")
result.to_pandas()[["plant", "cases", "epsilon", "clock", "f", "ci_low", "ci_high", "n_peaks"]]

# %% [markdown]
# Running the same sweep again reads every chunk from the store and computes nothing:

# %%
again = run_sweep(store=store, workers=2, progress=False, **grid)
print(f"{again.computed} chunks computed, {again.reused} reused")
assert again.computed == 0
assert again.to_pandas()["f"].equals(result.to_pandas()["f"])

# %% [markdown]
# The store is plain files: a manifest, one NetCDF file per chunk with a completion marker,
# a log. `load_sweep` reads it back without running anything, and `to_xarray` gives the
# grid as labelled dimensions.

# %%
print(sorted(p.name for p in store.iterdir()))
ds = load_sweep(store).to_xarray()
ds["f"]

# %%
fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
result.plot(ax=ax)
plt.show()
