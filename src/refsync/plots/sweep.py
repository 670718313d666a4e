"""Plot of a sweep: f against eps with its confidence band, one line per plant and size."""
from __future__ import annotations

import numpy as np

from .prevalence import METRIC_LABELS


def plot_sweep(result, ax=None, clock: str | None = None):
    """f against eps (degrees C), one line with a shaded CI band per (plant, cases) and, when
    the sweep has several clocks, per clock.

    Parameters
    ----------
    result : a :class:`refsync.sweeps.SweepResult` (``run_sweep`` or ``load_sweep``).
    ax : matplotlib Axes to draw into (default: a new figure).
    clock : draw only this clock (default: all).

    Returns
    -------
    matplotlib Figure (save it with :func:`refsync.plots.io.save_figure`, atomic).
    """
    import matplotlib
    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    df = result.tasks[result.tasks["complete"]]
    if clock is not None:
        df = df[df["clock"] == clock]
    fixed = result.manifest["fixed"]
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.0, 4.2), constrained_layout=True)
    else:
        fig = ax.figure
    several_clocks = df["clock"].nunique() > 1
    top = 1.05
    groups = df.groupby(["plant", "cases", "clock"], sort=False)
    for i, ((plant, cases, clk), g) in enumerate(groups):
        g = g.sort_values("epsilon")
        eps = g["epsilon"].to_numpy(float)
        f = g["f"].to_numpy(float)
        lo = g["ci_low"].to_numpy(float)
        hi = g["ci_high"].to_numpy(float)
        lo = np.where(np.isfinite(lo), lo, f)
        hi = np.where(np.isfinite(hi), hi, f)
        color = f"C{i % 10}"
        label = f"{plant}, N = {cases}" + (f", {clk} clock" if several_clocks else "")
        ax.fill_between(eps, lo, hi, color=color, alpha=0.2, linewidth=0)
        ax.plot(eps, f, "o-", color=color, ms=4, label=label)
        if np.isfinite(hi).any():
            top = max(top, float(np.nanmax(hi)) + 0.05)
    ax.set_xlabel(r"noise half-width $\varepsilon$ [°C]")
    ax.set_ylabel(METRIC_LABELS.get(fixed["metric"], fixed["metric"]))
    ax.set_ylim(-0.02, top)
    ax.grid(alpha=0.3)
    if len(groups):
        ax.legend(fontsize=8, loc="best", title=f"bands: 95 % CI ({fixed.get('ci', 't')})",
                  title_fontsize=8)
    window = f"[{fixed['burn_in']:g}, {fixed['t_end']:g}] s"
    missing = int((~result.tasks["complete"]).sum())
    ax.set_title(f"sweep: prevalence of synchronization ({fixed['metric']})\n"
                 f"n = {fixed['n']} trajectories per point on {window}, seed {fixed['seed']}"
                 + (f"; {missing} points not computed yet" if missing else ""), fontsize=9)
    return fig
