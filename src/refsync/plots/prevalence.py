"""Plot of the prevalence of synchronization f against eps, with its confidence band."""
from __future__ import annotations

import numpy as np

METRIC_LABELS = {
    "peak": "f: share of synchronized pressure peaks",
    "overlap": "share of time open together / orbit's",
    "phase": "mean phase order parameter R",
    "chi": "synchrony index chi",
    "coincidence": "time two valves open together / chance",
    "peak_mean": "mean episode peak of P [bar]",
    "peak_p99": "99th percentile of episode peaks [bar]",
    "peak_max": "largest episode peak of P [bar]",
}


def plot_prevalence(results, ax=None, label: str | None = None):
    """f against eps (degrees C), one point per computed eps with its confidence interval as
    an error bar (no line or band between the points: nothing was computed there).

    Parameters
    ----------
    results : list of :class:`refsync.analysis.prevalence.PrevalenceResult` (or their
        ``to_dict()``), increasing in eps.
    ax : matplotlib Axes to draw into (default: a new figure).
    label : legend label of the curve (default: the clock).

    Returns
    -------
    matplotlib Figure (save it with :func:`refsync.plots.io.save_figure`, atomic).
    """
    import matplotlib
    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r if isinstance(r, dict) else r.to_dict(per_trajectory=False) for r in results]
    eps = np.array([_scalar(r["epsilon"]) for r in rows], dtype=float)
    f = np.array([_num(r["f"]) for r in rows])
    lo = np.array([_num(r["ci_low"]) for r in rows])
    hi = np.array([_num(r["ci_high"]) for r in rows])
    first = rows[0]
    metric = first.get("metric", "peak")
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.6, 4.0), constrained_layout=True)
    else:
        fig = ax.figure
    conf = 100 * first.get("confidence", 0.95)
    yerr = np.vstack([f - np.where(np.isfinite(lo), lo, f), np.where(np.isfinite(hi), hi, f) - f])
    ax.errorbar(eps, f, yerr=yerr, fmt="o", color="C0", capsize=3, ms=4,
                label=(label or f"{first.get('clock', '')} clock") +
                f", {conf:.0f} % CI across trajectories")
    ax.set_xlabel(r"noise half-width $\varepsilon$ [°C]")
    ax.set_ylabel(METRIC_LABELS.get(metric, metric))
    top = max(1.05, float(np.nanmax(hi)) + 0.05) if np.isfinite(hi).any() else 1.05
    ax.set_ylim(-0.02, top)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    burn = first.get("burn_in", 0.0) or 0.0
    window = f"[{burn:g}, {first['t_end']:g}] s"
    ax.set_title(f"prevalence of synchronization ({metric}), computed by refsync\n"
                 f"preset {first.get('preset', '')}, n = {first['n']} trajectories on {window}, "
                 f"seed {first.get('seed', '')}", fontsize=9)
    return fig


def _scalar(e):
    return float(np.mean(e)) if isinstance(e, (list, tuple)) else float(e)


def _num(x):
    return float("nan") if x is None else float(x)
