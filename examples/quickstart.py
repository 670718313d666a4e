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
# # Quickstart
#
# Two display cases share one suction manifold (the paper's `paper` preset). Without noise
# their valves lock into a synchronized periodic orbit: both open and close together, and
# the suction pressure peaks high. This notebook finds that orbit, simulates the plant with
# and without switching noise, and looks at the result tables.

# %%
import matplotlib.pyplot as plt
import numpy as np

import refsync

plant = refsync.preset("paper")
orbit = refsync.find_orbit(plant)
print(orbit.summary())

# %% [markdown]
# The orbit's cut-out state is where both valves close; a run started there stays on the
# orbit. With switching noise (half-width `epsilon` of the thickened switching surfaces,
# degrees C) the valves switch at random inside the band and synchronization is lost now
# and then.

# %%
det = refsync.simulate(plant, t_end=3000.0, init=orbit.cut_out_state, progress=False)
noisy = refsync.simulate(plant, t_end=3000.0, init=orbit.cut_out_state,
                         noise=refsync.NoiseSpec(epsilon=0.2), seed=1, sample_dt=1.0,
                         progress=False)
noisy.events.head()

# %% [markdown]
# `events` has one row per switching (time `t` in s, which case, the valve after it, and the
# state). `samples` is an `xarray.Dataset` of the state every `sample_dt` seconds.

# %%
s = noisy.samples
s

# %%
fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True, constrained_layout=True)
t = s["time"].values
for i in range(plant.n_cases):
    axs[0].plot(t, s["T"].isel(trajectory=0, case=i), lw=0.8, label=f"$T_{i + 1}$")
axs[0].set_ylabel("temperature [°C]")
axs[0].legend(loc="upper right")
axs[1].plot(t, s["P"].isel(trajectory=0), color="0.2", lw=0.8)
axs[1].axhline(orbit.peak_pressure, color="C3", ls="--", lw=0.8,
               label=f"synchronized peak {orbit.peak_pressure:.2f} bar")
axs[1].set_ylabel("suction pressure $P$ [bar]")
axs[1].set_xlabel("time $t$ [s]")
axs[1].legend(loc="upper right")
fig.suptitle("paper preset, eps = 0.2 °C, one trajectory")
plt.show()

# %% [markdown]
# Every result carries its provenance and converts to the usual containers:

# %%
print({k: noisy.provenance[k] for k in ("t_end", "seed", "n")})
print(f"{det.n_events} switchings without noise, {noisy.n_events} with eps = 0.2 °C")
