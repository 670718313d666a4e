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
# # The three clocks
#
# Switching noise: each switching surface is thickened to a band of half-width eps around
# it, and a trajectory crossing the band switches at a random point of it. The hazard of
# switching is integrated against a *clock* (`docs/noise.md`):
#
# * `distance` (the default): the signed distance covered into the band, so where in the
#   band a valve switches does not depend on how fast the trajectory moves;
# * `arclength`: the length of the path in the band;
# * `time`: the time spent in the band, so slow passages switch earlier.
#
# Here one case's valve switchings are collected under each clock and the positions of the
# switching temperatures in the band compared.

# %%
import matplotlib.pyplot as plt
import numpy as np

import refsync

plant = refsync.preset("paper")
orbit = refsync.find_orbit(plant)
EPS = 0.2
case = plant.cases[0]

# %%
switch_T = {}
for clock in refsync.CLOCKS:
    run = refsync.simulate(plant, t_end=1e4, init=orbit.cut_out_state, n=4, seed=1,
                           noise=refsync.NoiseSpec(epsilon=EPS, clock=clock), progress=False)
    ev = run.events
    first = ev[ev["case"] == 1]  # cases are numbered from 1
    # The temperature of case 1 at its switchings: openings near T_u, closings near T_l.
    switch_T[clock] = {"open": first.loc[first["valve"] == 1, "T_1"].to_numpy(),
                       "close": first.loc[first["valve"] == 0, "T_1"].to_numpy()}
    print(f"{clock:>9}: {len(first)} switchings of case 1")

# %%
fig, axs = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
for ax, kind, level in ((axs[0], "open", case.T_u), (axs[1], "close", case.T_l)):
    bins = np.linspace(level - EPS, level + EPS, 31)
    for clock in refsync.CLOCKS:
        ax.hist(switch_T[clock][kind], bins=bins, histtype="step", density=True, lw=1.4,
                label=clock)
    ax.axvline(level, color="0.3", ls="--", lw=0.8)
    ax.set_xlabel("$T_1$ at the switching [°C]")
    ax.set_ylabel("density [1/°C]")
    ax.set_title(f"valve {'opens' if kind == 'open' else 'closes'}: band "
                 f"[{level - EPS:g}, {level + EPS:g}] °C around {level:g} °C", fontsize=9)
    ax.legend(title="clock", fontsize=8)
fig.suptitle(f"where in the band case 1 switches, eps = {EPS} °C, 4 runs of 1e4 s")
plt.show()

# %% [markdown]
# The mean switching temperature under each clock:

# %%
for clock in refsync.CLOCKS:
    print(f"{clock:>9}: opens at {switch_T[clock]['open'].mean():.3f} °C, closes at "
          f"{switch_T[clock]['close'].mean():.3f} °C")
