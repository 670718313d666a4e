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


TRAJECTORY_WINDOW_S = 1500.0  # s of the shown trajectory drawn: about 5.5 periods


def trajectory_window(times, states, window_s: float = TRAJECTORY_WINDOW_S):
    """The first ``window_s`` seconds of a dense trajectory (times s, states)."""
    times = np.asarray(times, dtype=float)
    if not len(times):
        return times, states
    keep = times <= times[0] + window_s
    return times[keep], np.asarray(states)[keep]


def plot_trajectory(times, states, axes=("T_1", "T_2"), ax=None, title: str | None = None,
                    cmap: str = "plasma", colorbar: bool = True, arrows: int = 12):
    """One trajectory projected on a plane, coloured by time, with arrows along it.

    A long stretch of a noisy trajectory fills the plane with overlapping cycles, so pass a
    window of a few periods (:func:`trajectory_window`): the colour (time since the window's
    start, s) and the arrows show the direction of motion and the cycles.

    Parameters
    ----------
    times : s, shape (m,); states : shape (m, N + 1), T_1..T_N (degrees C), P (bar), e.g. from
        :func:`refsync.analysis.intensity.dense_trajectory`.
    axes : the plane, two of T_1..T_N, P.
    arrows : number of direction arrows drawn along the curve.
    """
    from matplotlib.collections import LineCollection
    plt = _plt(ax)
    times = np.asarray(times, dtype=float)
    states = np.asarray(states, dtype=float)
    N = states.shape[1] - 1
    i, j = axis_index(axes[0], N), axis_index(axes[1], N)
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.4, 4.4), constrained_layout=True)
    else:
        fig = ax.figure
    x, y = states[:, i], states[:, j]
    if len(times) > 1:
        pts = np.column_stack([x, y])
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap=cmap, linewidths=0.9)
        lc.set_array(times[:-1] - times[0])
        ax.add_collection(lc)
        if colorbar:
            fig.colorbar(lc, ax=ax, label=f"time since {times[0]:.6g} s [s]")
        # Arrows at evenly spaced times, pointing along the motion.
        for k in np.linspace(0, len(times) - 2, arrows + 2)[1:-1].astype(int):
            ax.annotate("", xy=(x[k + 1], y[k + 1]), xytext=(x[k], y[k]),
                        arrowprops=dict(arrowstyle="-|>", color="k", lw=0.6,
                                        mutation_scale=9))
        pad_x = 0.04 * (np.ptp(x) or 1.0)
        pad_y = 0.04 * (np.ptp(y) or 1.0)
        ax.set_xlim(x.min() - pad_x, x.max() + pad_x)
        ax.set_ylim(y.min() - pad_y, y.max() + pad_y)
    ax.set_xlabel(axis_label(axes[0]))
    ax.set_ylabel(axis_label(axes[1]))
    if title is None and len(times):
        title = f"one trajectory on [{times[0]:.6g}, {times[-1]:.6g}] s"
    ax.set_title(title or "", fontsize=9)
    ax.grid(alpha=0.25)
    return fig


def _pressure_panel(ax, ep, levels, r, show_legend, t_span, t_interval=None):
    """The peaks of one run's cooling episodes against time (P(t) between them drops to the
    cut-in pressure and would fill the panel), with the two levels and the threshold."""
    sync = ep["synchronized"].to_numpy(bool)
    ax.scatter(ep["peak_t"][~sync], ep["peak_P"][~sync], s=3, color=ALT_COLOR, zorder=2,
               label="alternating peak", linewidths=0)
    ax.scatter(ep["peak_t"][sync], ep["peak_P"][sync], s=3, color=SYNC_COLOR, zorder=3,
               label="synchronized peak", linewidths=0)
    ax.axhline(levels.sync, color=SYNC_COLOR, lw=0.6, ls="--",
               label=f"orbit's peak {levels.sync:.2f} bar")
    ax.axhline(levels.single, color=ALT_COLOR, lw=0.6, ls="--",
               label=f"one case alone {levels.single:.2f} bar")
    ax.axhline(levels.threshold, color="0.35", lw=0.8, ls=":",
               label=f"threshold {levels.threshold:.2f} bar")
    if t_interval is not None and t_interval < t_span[1]:
        ax.axvline(t_interval, color="0.5", lw=0.7, ls="-.")
    share = 100 * sync.mean() if len(sync) else float("nan")
    ax.set_title(f"run {r}: pressure peaks, {share:.0f} % synchronized", fontsize=8)
    ax.set_ylabel("peak $P$ [bar]")
    lo = min(levels.single, float(ep["peak_P"].min()) if len(ep) else levels.single)
    # Room below the lowest level for the legend, the same in every panel.
    ax.set_ylim(lo - 3.0, levels.sync + 1.0)
    ax.set_xlim(*t_span)
    if show_legend:
        ax.legend(fontsize=6.5, loc="lower left", markerscale=3, framealpha=0.9, ncol=3)


def plot_pressure_runs(rep, axes=None):
    """Suction pressure of (up to) four runs: left, each cooling episode's peak over the whole
    horizon, marked synchronized (red, above the threshold) or alternating (blue), the two
    model levels dashed and the threshold dotted; middle, P(t) itself on a window around a
    change of regime; right, the histogram of all peaks of the ensemble."""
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
        _pressure_panel(ax, ep, lv, r, r == 0, (float(t[0]), float(t[-1])),
                        rep.config.t_intensity)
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
            z.axhline(lv.threshold, color="0.35", lw=0.8, ls=":")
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
    h.axhline(lv.threshold, color="0.35", lw=0.8, ls=":")
    h.set_xlabel("number of peaks")
    h.set_ylabel("peak $P$ [bar]")
    h.set_title(f"all {len(peaks)} peaks,\n{rep.config.n} runs", fontsize=8)
    c = rep.config
    fig.suptitle(f"suction pressure of {len(runs)} runs on [0, {c.t_end:g}] s, eps = "
                 f"{c.epsilon:g} °C; dashed: synchronized orbit's peak {lv.sync:.2f} bar (red), "
                 f"one case alone {lv.single:.2f} bar (blue);\ndotted: threshold "
                 f"{lv.threshold:.2f} bar (a peak above it counts as synchronized); dash-dot: "
                 f"end of I = [0, {c.t_intensity:g}] s", fontsize=9)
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
    t, x = trajectory_window(*rep.trajectory)
    span = f"[{t[0]:.6g}, {t[-1]:.6g}] s" if len(t) else ""
    plot_trajectory(t, x, ("T_1", "T_2"), ax=axs[0, 1], title=f"trajectory 0 on {span}")
    plot_trajectory(t, x, ("T_1", "P"), ax=axs[1, 1], title=f"trajectory 0 on {span}")
    ep_all = rep.episodes[rep.episodes["complete"]]
    c = rep.config
    slots = [axs[0, 2], axs[0, 3], axs[1, 2], axs[1, 3]]  # runs 0 1 / 2 3, read by rows
    for r, (tt, P) in enumerate(rep.pressure[:4]):
        ax = slots[r]
        _pressure_panel(ax, ep_all[ep_all["trajectory"] == r], rep.levels, r, r == 0,
                        (float(tt[0]), float(tt[-1])), c.t_intensity)
        ax.set_xlabel("time $t$ [s]")
    fig.suptitle(f"Fig. 4 recomputed: {c.preset} preset, eps = {c.epsilon:g} °C ({c.clock} "
                 f"clock), n = {c.n} runs on [0, {c.t_end:g}] s from "
                 "(" + ", ".join(f"{v:.4g}" for v in rep.provenance["init"]) + "); "
                 f"intensity on I = [0, {c.t_intensity:g}] s (dash-dot: its end)"
                 + ("  [QUICK RUN]" if c.quick else ""), fontsize=11)
    return fig
