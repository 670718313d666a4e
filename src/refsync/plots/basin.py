"""Plot of a basin of attraction."""
from __future__ import annotations

import numpy as np


def plot_basin(result):
    """Heat map of the periods each start takes to synchronize (grey: not within the horizon).
    Returns the matplotlib Figure."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    d = result.data
    T1 = d["T_1"].values
    T2 = d["T_2"].values
    per = np.where(d["synchronized"].values, d["periods_to_sync"].values, np.nan)
    fig, ax = plt.subplots(figsize=(5.6, 4.6), constrained_layout=True)
    ax.set_facecolor("0.75")
    mesh = ax.pcolormesh(T1, T2, per.T, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="periods to synchronize")
    ax.set_xlabel("initial $T_1$ [°C]")
    ax.set_ylabel("initial $T_2$ [°C]")
    p = result.provenance
    ax.set_title(f"{p['preset']}: basin at P = {p['pressure']:g} bar, horizon {p['horizon_s']:g} s\n"
                 f"synchronized: {100 * result.share_synchronized:.0f} % (grey: not within horizon)",
                 fontsize=9)
    return fig
