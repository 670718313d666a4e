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
# # A heterogeneous store
#
# A real supermarket's display cases are not copies of one another: their loads and
# thermostat bands differ. A TOML file describes such a plant (`docs/model.md`): here six
# cases built on the `paper` preset, the manifold sized with their number, each case's
# cut-in temperature `T_u` and heat gain `b` drawn at random (fixed seed) and one case
# given a narrower band by hand.

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import refsync

config = """
preset = "paper"
name = "store-6"
n_cases = 6

[distribution]
seed = 7
T_u = { uniform = [4.6, 5.4] }
b = { uniform = [0.0145, 0.0175] }

[[cases]]
[[cases]]
[[cases]]
T_l = 1.0
[[cases]]
[[cases]]
[[cases]]
"""
path = Path(tempfile.mkdtemp()) / "store-6.toml"
path.write_text(config)
plant = refsync.load_config(path)
for i, c in enumerate(plant.cases, start=1):
    print(f"case {i}: band [{c.T_l:.2f}, {c.T_u:.2f}] °C, b = {c.b:.5f} °C/s, m = {c.m:.3f} bar/s")
print(f"manifold: alpha = {plant.alpha:g} 1/s, beta = {plant.beta:g} bar/s")

# %% [markdown]
# Started all at their cut-in temperature with the valves closed (the worst case: all open
# together), the deterministic plant drifts apart or stays locked depending on how
# different the cases are. The number of valves open at once tells which.

# %%
init = [c.T_u - 0.01 for c in plant.cases] + [1.0]
det = refsync.simulate(plant, t_end=6000.0, init=init, sample_dt=1.0, progress=False)
s = det.samples
t = s["time"].values
fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True, constrained_layout=True)
for i in range(plant.n_cases):
    axs[0].plot(t, s["T"].isel(trajectory=0, case=i), lw=0.7, label=f"case {i + 1}")
axs[0].set_ylabel("temperature [°C]")
axs[0].legend(ncol=6, fontsize=7, loc="upper center")
axs[1].plot(t, s["valve"].isel(trajectory=0).sum("case"), color="0.2", lw=0.8,
            drawstyle="steps-post")
axs[1].set_ylabel("valves open")
axs[2].plot(t, s["P"].isel(trajectory=0), color="C3", lw=0.7)
axs[2].set_ylabel("suction pressure $P$ [bar]")
axs[2].set_xlabel("time $t$ [s]")
fig.suptitle(f"{plant.name}: deterministic run of {plant.n_cases} different cases")
plt.show()

# %% [markdown]
# How often are many valves open together? The share of time with k valves open, without
# noise and with eps = 0.1 °C:

# %%
noisy = refsync.simulate(plant, t_end=6000.0, init=init, noise=refsync.NoiseSpec(epsilon=0.1),
                         seed=1, sample_dt=1.0, progress=False)
fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
k = np.arange(plant.n_cases + 1)
for run, label, off in ((det, "no noise", -0.2), (noisy, "eps = 0.1 °C", 0.2)):
    open_count = run.samples["valve"].isel(trajectory=0).sum("case").values
    share = np.bincount(open_count.astype(int), minlength=plant.n_cases + 1) / open_count.size
    ax.bar(k + off, share, width=0.4, label=label)
ax.set_xlabel("valves open at once")
ax.set_ylabel("share of time")
ax.set_xticks(k)
ax.legend()
plt.show()
