"""The panels of the paper's Fig. 4 and the composite figure, from a
:class:`refsync.analysis.reproduction.Reproduction`. Each function returns the Figure."""
from __future__ import annotations

import numpy as np

from ..analysis.intensity import axis_index, axis_label
from .intensity import plot_intensity

SYNC_COLOR = "#d62728"
ALT_COLOR = "#1f77b4"


def _plt(ax):
    import matplotlib
    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_trajectory(times, states, axes=("T_1", "T_2"), ax=None, title: str | None = None,
                    color: str = "C0"):
    """One trajectory projected on a plane (the modes identified).

    Parameters
    ----------
    times : s, shape (m,); states : shape (m, N + 1), T_1..T_N (degrees C), P (bar), e.g. from
        :func:`refsync.analysis.intensity.dense_trajectory`.
    axes : the plane, two of T_1..T_N, P.
    """
    plt = _plt(ax)
    N = states.shape[1] - 1
    i, j = axis_index(axes[0], N), axis_index(axes[1], N)
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.0, 4.4), constrained_layout=True)
    else:
        fig = ax.figure
    ax.plot(states[:, i], states[:, j], color=color, lw=0.3, alpha=0.6)
    ax.set_xlabel(axis_label(axes[0]))
    ax.set_ylabel(axis_label(axes[1]))
    if title is None and len(times):
        title = f"one trajectory on [{times[0]:.4g}, {times[-1]:.4g}] s"
    ax.set_title(title or "", fontsize=9)
    ax.grid(alpha=0.25)
    return fig


def _envelope(t, P, n_bins=1500):
    """Min and max of the polyline (t, P) per time bin: the band a dense line would fill,
    drawn at a fraction of the cost."""
    edges = np.linspace(t[0], t[-1], n_bins + 1)
    idx = np.clip(np.searchsorted(t, edges[:-1], side="left"), 0, len(t) - 1)
    idx = np.unique(idx)
    lo = np.minimum.reduceat(P, idx)
    hi = np.maximum.reduceat(P, idx)
    return t[idx], lo, hi


def _pressure_panel(ax, t, P, ep, levels, r, show_legend):
    tt, lo, hi = _envelope(t, P)
    ax.fill_between(tt, lo, hi, step="post", color="0.85", linewidth=0, zorder=1,
                    label="range of P(t)")
    sync = ep["synchronized"].to_numpy(bool)
    ax.scatter(ep["peak_t"][~sync], ep["peak_P"][~sync], s=2, color=ALT_COLOR, zorder=2,
               label="alternating peak", linewidths=0)
    ax.scatter(ep["peak_t"][sync], ep["peak_P"][sync], s=2, color=SYNC_COLOR, zorder=3,
               label="synchronized peak", linewidths=0)
    ax.axhline(levels.sync, color=SYNC_COLOR, lw=0.6, ls="--")
    ax.axhline(levels.single, color=ALT_COLOR, lw=0.6, ls="--")
    share = 100 * sync.mean() if len(sync) else float("nan")
    ax.set_title(f"run {r}: P(t), {share:.0f} % of peaks synchronized", fontsize=8)
    ax.set_ylabel("$P$ [bar]")
    ax.set_ylim(-0.3, max(levels.sync * 1.12, float(np.max(P)) * 1.05))
    ax.set_xlim(t[0], t[-1])
    if show_legend:
        ax.legend(fontsize=7, loc="lower right", markerscale=4, framealpha=0.85)


def plot_pressure_runs(rep, axes=None):
    """Suction pressure of (up to) four runs: left, the whole horizon (the range of P(t) in
    grey, each cooling episode's peak marked synchronized (red) or alternating (blue), the two
    model levels dashed); middle, P(t) itself on a window around a change of regime; right,
    the histogram of all peaks of the ensemble."""
    plt = _plt(None)
    runs = rep.pressure
    lv = rep.levels
    ep_all = rep.episodes[rep.episodes["complete"]]
    fig = plt.figure(figsize=(13, 1.9 * len(runs) + 0.7), constrained_layout=True)
    gs = fig.add_gridspec(len(runs), 3, width_ratios=[5, 2.2, 1.1])
    ax0 = None
    for r, (t, P) in enumerate(runs):
        ax = fig.add_subplot(gs[r, 0], sharex=ax0)
        ax0 = ax0 or ax
        ep = ep_all[ep_all["trajectory"] == r]
        _pressure_panel(ax, t, P, ep, lv, r, r == 0)
        if r == len(runs) - 1:
            ax.set_xlabel("time $t$ [s]")
        z = fig.add_subplot(gs[r, 1])
        if r < len(rep.pressure_zoom):
            tz, Pz = rep.pressure_zoom[r]
            z.plot(tz, Pz, color="0.3", lw=0.6)
            epz = ep[(ep["peak_t"] >= tz[0]) & (ep["peak_t"] <= tz[-1])]
            sz = epz["synchronized"].to_numpy(bool)
            z.scatter(epz["peak_t"][sz], epz["peak_P"][sz], s=9, color=SYNC_COLOR, zorder=3)
            z.scatter(epz["peak_t"][~sz], epz["peak_P"][~sz], s=9, color=ALT_COLOR, zorder=3)
            z.axhline(lv.sync, color=SYNC_COLOR, lw=0.6, ls="--")
            z.axhline(lv.single, color=ALT_COLOR, lw=0.6, ls="--")
            z.set_xlim(tz[0], tz[-1])
            z.set_ylim(-0.3, lv.sync * 1.12)
            z.set_title(f"run {r}: P(t) on [{tz[0]:.0f}, {tz[-1]:.0f}] s", fontsize=8)
            z.ticklabel_format(axis="x", style="plain", useOffset=False)
            z.tick_params(axis="x", labelsize=7)
            if r == len(runs) - 1:
                z.set_xlabel("time $t$ [s]")
    h = fig.add_subplot(gs[:, 2])
    peaks = ep_all["peak_P"].to_numpy(float)
    bins = np.linspace(min(peaks.min(), lv.single) - 0.5, max(peaks.max(), lv.sync) + 0.5, 80) \
        if len(peaks) else 10
    sync = ep_all["synchronized"].to_numpy(bool)
    h.hist([peaks[~sync], peaks[sync]], bins=bins, orientation="horizontal", stacked=True,
           color=[ALT_COLOR, SYNC_COLOR], log=True)
    h.axhline(lv.sync, color=SYNC_COLOR, lw=0.6, ls="--")
    h.axhline(lv.single, color=ALT_COLOR, lw=0.6, ls="--")
    h.set_xlabel("number of peaks")
    h.set_ylabel("peak $P$ [bar]")
    h.set_title(f"all {len(peaks)} peaks,\n{rep.config.n} runs", fontsize=8)
    fig.suptitle(f"suction pressure of {len(runs)} runs, eps = {rep.config.epsilon:g} °C; dashed: "
                 f"synchronized orbit's peak {lv.sync:.2f} bar (red), one case alone "
                 f"{lv.single:.2f} bar (blue)", fontsize=10)
    return fig


def plot_estimators(ds, plane: str = "T_1_P"):
    """The exact estimators (arc length, time) beside the paper's sample counts, one plane;
    each row shares its colour scale."""
    plt = _plt(None)
    fig, axs = plt.subplots(2, 2, figsize=(10, 8), constrained_layout=True)
    for row, q in enumerate(("arclength", "time")):
        ex = ds[f"exact_{q}_{plane}"]
        sm = ds[f"samples_{q}_{plane}"]
        top = float(max(ex.max(), sm.max()))
        low = top * 1e-5
        dt = sm.attrs.get("sample_dt", float("nan"))
        plot_intensity(ex, ax=axs[row, 0], vmin=low, vmax=top, colorbar=False,
                       title=f"exact, {q}")
        plot_intensity(sm, ax=axs[row, 1], vmin=low, vmax=top,
                       title=(f"sample points every {dt:g} s, " +
                              ("x dt x speed (arc length)" if q == "arclength"
                               else "counts x dt (the paper's)")))
    fig.suptitle("curve intensity estimators (same cells, same trajectories)", fontsize=10)
    return fig


def plot_figure4(rep):
    """The paper's Fig. 4 layout: column 1 the intensity (top T_1 T_2, bottom T_1 P), column 2
    one trajectory on the shown interval, columns 3-4 the suction pressure of four runs."""
    plt = _plt(None)
    fig, axs = plt.subplots(2, 4, figsize=(19, 8.2), constrained_layout=True)
    ds = rep.intensity
    plot_intensity(ds["exact_arclength_T_1_T_2"], ax=axs[0, 0],
                   title="curve intensity, $T_1 T_2$ plane")
    plot_intensity(ds["exact_arclength_T_1_P"], ax=axs[1, 0],
                   title="curve intensity, $T_1 P$ plane")
    t, x = rep.trajectory
    span = f"[{t[0]:.4g}, {t[-1]:.4g}] s" if len(t) else ""
    plot_trajectory(t, x, ("T_1", "T_2"), ax=axs[0, 1], title=f"trajectory 0 on {span}")
    plot_trajectory(t, x, ("T_1", "P"), ax=axs[1, 1], title=f"trajectory 0 on {span}")
    ep_all = rep.episodes[rep.episodes["complete"]]
    slots = [axs[0, 2], axs[1, 2], axs[0, 3], axs[1, 3]]
    for r, (tt, P) in enumerate(rep.pressure[:4]):
        ax = slots[r]
        _pressure_panel(ax, tt, P, ep_all[ep_all["trajectory"] == r], rep.levels, r, r == 0)
        ax.set_xlabel("time $t$ [s]")
    c = rep.config
    fig.suptitle(f"Fig. 4 recomputed: {c.preset} preset, eps = {c.epsilon:g} °C ({c.clock} "
                 f"clock), n = {c.n}, I = [0, {c.t_intensity:g}] s, start "
                 "(" + ", ".join(f"{v:.4g}" for v in rep.provenance["init"]) + ")"
                 + ("  [QUICK RUN]" if c.quick else ""), fontsize=11)
    return fig
