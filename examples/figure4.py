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
# # The paper's Fig. 4, step by step
#
# Fig. 4 of Leth et al. shows, for the `paper` preset with switching noise eps = 0.1 °C:
# the curve intensity of an ensemble in the T_1 T_2 and T_1 P planes, one trajectory,
# and the suction pressure of four runs. `refsync reproduce` computes it at the paper's
# setting (n = 10 runs, I = [0, 1e6] s); here each step is done by hand on a smaller
# ensemble (4 runs, I = [0, 1e5] s) so that the notebook runs in seconds. The pictures are
# the same kind; the numbers are not the paper's setting.

# %%
import matplotlib.pyplot as plt
import numpy as np

import refsync
from refsync.analysis.intensity import dense_trajectory, intensity_planes
from refsync.analysis.levels import peak_levels
from refsync.analysis.sync import classify_episodes, cooling_episodes
from refsync.plots.figure4 import plot_trajectory
from refsync.plots.intensity import plot_intensity

# %% [markdown]
# ## 1. The synchronized orbit and the two peak levels
#
# The runs start at the orbit's cut-out state (0, 0, 15.23). A pressure peak of a cooling
# episode is called synchronized when it is closer to the orbit's peak than to the peak of
# one case cooling alone.

# %%
plant = refsync.preset("paper")
orbit = refsync.find_orbit(plant)
levels = peak_levels(plant, orbit)
print(f"period {orbit.period_s:.2f} s, start {np.round(orbit.cut_out_state, 4)}")
print(f"synchronized peak {levels.sync:.2f} bar, one case alone {levels.single:.2f} bar, "
      f"threshold {levels.threshold:.2f} bar")

# %% [markdown]
# ## 2. The noisy ensemble
#
# Exact event-driven simulation: closed-form flows between switchings, switching times by
# root finding, the noise's hazard integrated against the distance clock.

# %%
T_I, T_END, N_RUNS = 1e5, 1.1e5, 4
run = refsync.simulate(plant, t_end=T_END, init=orbit.cut_out_state,
                       noise=refsync.NoiseSpec(epsilon=0.1), n=N_RUNS, seed=1, progress=False)
print(f"{run.n_events} switchings in {N_RUNS} runs on [0, {T_END:g}] s")

# %% [markdown]
# ## 3. Curve intensity on I = [0, 1e5] s
#
# The mean projected arc length of the trajectories in each cell of the plane (exact: the
# closed-form segments are clipped to the cells). Cells the ensemble never visits are left
# grey.

# %%
ds = intensity_planes(run, planes=[("T_1", "T_2"), ("T_1", "P")], bins=60,
                      interval=(0.0, T_I), plant=plant)
fig, axs = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
plot_intensity(ds["exact_arclength_T_1_T_2"], ax=axs[0])
plot_intensity(ds["exact_arclength_T_1_P"], ax=axs[1])
plt.show()

# %% [markdown]
# ## 4. One trajectory after I
#
# A stretch of run 0 just after the intensity interval, coloured by time so the direction
# of motion and the cycles show.

# %%
t, x = dense_trajectory(run, 0, (T_I, T_I + 2000.0), max_step=0.5, plant=plant)
fig, axs = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
plot_trajectory(t, x, ("T_1", "T_2"), ax=axs[0])
plot_trajectory(t, x, ("T_1", "P"), ax=axs[1])
plt.show()

# %% [markdown]
# ## 5. The suction pressure of the runs, peaks classified

# %%
episodes = cooling_episodes(run.events, plant.n_cases, n_trajectories=N_RUNS,
                            init_valves=run.init_valves, init_P=run.init[:, -1])
episodes = episodes.assign(synchronized=classify_episodes(episodes, levels))
done = episodes[episodes["complete"]]
fig, axs = plt.subplots(N_RUNS, 1, figsize=(10, 1.7 * N_RUNS), sharex=True,
                        constrained_layout=True)
for r, ax in enumerate(axs):
    ep = done[done["trajectory"] == r]
    sync = ep["synchronized"].to_numpy(bool)
    ax.scatter(ep["peak_t"][sync], ep["peak_P"][sync], s=3, color="C3",
               label="synchronized peak")
    ax.scatter(ep["peak_t"][~sync], ep["peak_P"][~sync], s=3, color="C0",
               label="alternating peak")
    ax.axhline(levels.threshold, color="0.4", lw=0.7, ls=":",
               label=f"threshold {levels.threshold:.2f} bar")
    ax.set_ylabel("peak $P$ [bar]")
    ax.set_title(f"run {r}: {100 * sync.mean():.0f} % of peaks synchronized", fontsize=9)
axs[0].legend(fontsize=7, loc="lower left", markerscale=3)
axs[-1].set_xlabel("time $t$ [s]")
plt.show()

# %% [markdown]
# The share of synchronized peaks over all runs is the paper's f(eps) at this eps:

# %%
print(f"f(0.1) = {done['synchronized'].mean():.3f} from {len(done)} peaks")
