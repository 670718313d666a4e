"""Figures of a design (``refsync design``): each objective against the level per remedy, and
the trade-off plane with the recommendation marked."""
from __future__ import annotations

import numpy as np

LABELS = {
    "f": "sync measure f",
    "chi": "synchrony index chi",
    "peak_mean": "mean episode peak P [bar]",
    "peak_p99": "p99 episode peak P [bar]",
    "peak_max": "max episode peak P [bar]",
    "temperature_mean_c": "mean case temperature [°C]",
    "temperature_max_c": "max case temperature [°C]",
    "share_above_t_u": "time share above T_u",
    "valve_cycles_per_hour": "valve cycles per hour",
    "starts_per_day": "compressor starts per day",
    "stage_changes_per_day": "stage changes per day",
    "pressure_p99_bar": "p99 suction pressure [bar]",
}


def _agg():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _label(name, metric=None):
    if name == "f" and metric:
        return f"f ({metric})"
    return LABELS.get(name, name)


def _err(rows, name):
    y = rows[name].to_numpy(float)
    lo = rows[f"{name}_ci_low"].to_numpy(float)
    hi = rows[f"{name}_ci_high"].to_numpy(float)
    lo = np.where(np.isfinite(lo), lo, y)
    hi = np.where(np.isfinite(hi), hi, y)
    return y, np.vstack([np.maximum(y - lo, 0), np.maximum(hi - y, 0)])


def plot_objectives(result):
    """One panel per (objective, remedy): the objective's mean against the level with its 95 %
    interval; targets as dashed lines, the recommendation as a star."""
    plt = _agg()
    rows = result.rows
    names = [k for k in result.objectives if k in rows.columns]
    strategies = list(dict.fromkeys(rows["strategy"]))
    from ..analysis.design import STRATEGIES
    fig, axes = plt.subplots(len(names), len(strategies), squeeze=False, sharex="col",
                             figsize=(3.6 * len(strategies) + 0.6, 1.9 * len(names) + 0.9),
                             constrained_layout=True)
    rec = result.recommendation
    metric = result.provenance.get("metric")
    for j, s in enumerate(strategies):
        sub = rows[rows["strategy"] == s].sort_values("level")
        x = sub["level"].to_numpy(float)
        for i, name in enumerate(names):
            ax = axes[i, j]
            y, err = _err(sub, name)
            ax.errorbar(x, y, yerr=err, fmt="o-", ms=3, capsize=2, color=f"C{j}")
            for t in result.targets:
                if t.objective == name:
                    ax.axhline(t.value, ls="--", lw=0.8, color="k")
                    ax.text(x[0], t.value, f" target {t}", fontsize=6, va="bottom")
            if rec is not None and rec["strategy"] == s:
                at = sub["level"].to_numpy(float) == rec["level"]
                ax.plot(x[at], y[at], marker="*", ms=11, color="gold", mec="k", ls="none")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_ylabel(_label(name, metric), fontsize=7)
        unit = STRATEGIES[s].unit if s in STRATEGIES else ""
        axes[0, j].set_title(f"{s}", fontsize=9)
        axes[-1, j].set_xlabel(f"{s} level [{unit}]", fontsize=8)
    p = result.provenance
    fig.suptitle(f"{p['preset']} (N = {p['n_cases']}): objectives against the remedy's level, "
                 f"means with 95 % intervals\nn = {p['n']} trajectories on "
                 f"[{p['burn_in']:g}, {p['t_end']:g}] s, seed {p['seed']}; "
                 "star: recommendation", fontsize=9)
    return fig


def plot_tradeoff(result, x_names=None):
    """The trade-off plane: sync measure f against the temperature costs (panels: the design's
    cost objective and, where it differs, the mean case temperature), one point per row with
    its intervals, coloured by remedy and labelled with its level; with a rack the marker size
    and a number give the compressor starts per day. The recommendation is ringed; targets on
    f are dashed lines."""
    plt = _agg()
    rows = result.rows
    if x_names is None:
        x_names = [result.cost] + [k for k in ("temperature_mean_c",) if k != result.cost]
    x_names = [k for k in x_names if k in rows.columns and k != "f"] or \
        [k for k in ("peak_mean", "chi") if k in rows.columns][:1]
    fig, axes = plt.subplots(1, len(x_names), figsize=(5.2 * len(x_names), 4.6), squeeze=False,
                             sharey=True, constrained_layout=True)
    rack = "starts_per_day" in rows.columns
    top = float(np.nanmax(rows["starts_per_day"].to_numpy(float))) if rack else 1.0
    rec = result.recommendation
    metric = result.provenance.get("metric")
    for ax, x_name in zip(axes[0], x_names):
        for j, s in enumerate(dict.fromkeys(rows["strategy"])):
            sub = rows[rows["strategy"] == s].sort_values("level")
            x, xerr = _err(sub, x_name)
            y, yerr = _err(sub, "f")
            ax.errorbar(x, y, xerr=xerr, yerr=yerr, fmt="none", ecolor=f"C{j}", alpha=0.4,
                        lw=0.8)
            if rack:
                st = sub["starts_per_day"].to_numpy(float)
                ax.scatter(x, y, s=15 + 150 * st / max(top, 1e-9), color=f"C{j}", alpha=0.7,
                           label=f"{s} (size, number: starts/day)")
                for xi, yi, si in zip(x, y, st):
                    if np.isfinite(si):
                        ax.annotate(f"{si:.0f}", (xi, yi), fontsize=6, xytext=(4, 3),
                                    textcoords="offset points")
            else:
                ax.plot(x, y, "o-", ms=4, color=f"C{j}", label=s, lw=0.8)
            for xi, yi, lv in zip(x, y, sub["level"].to_numpy(float)):
                ax.annotate(f"{lv:g}", (xi, yi), fontsize=6, xytext=(-3, -9),
                            textcoords="offset points", color=f"C{j}")
        for t in result.targets:
            if t.objective == "f":
                ax.axhline(t.value, ls="--", lw=0.8, color="k", label=f"target {t}")
        if rec is not None:
            r = rows[(rows["strategy"] == rec["strategy"])
                     & (rows["level"] == rec["level"])].iloc[0]
            ax.plot([r[x_name]], [r["f"]], "o", ms=16, mfc="none", mec="k", mew=1.5,
                    label=f"recommended: {rec['strategy']} = {rec['level']:g}")
        role = "  (cost)" if x_name == result.cost else (
            "  (tie-breaker)" if rec is not None and x_name == rec.get("tie_breaker") else "")
        ax.set_xlabel(_label(x_name) + role)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel(_label("f", metric))
    axes[0, -1].legend(fontsize=7, loc="best")
    p = result.provenance
    fig.suptitle(f"{p['preset']}: synchronization against cost (small labels: level)"
                 + ("" if rec is not None else "; no setting meets every target")
                 + f"\nn = {p['n']}, horizon {p['t_end']:g} s, seed {p['seed']}", fontsize=9)
    return fig
