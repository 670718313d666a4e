"""Heat maps of the curve intensity (:mod:`refsync.analysis.intensity`)."""
from __future__ import annotations

import numpy as np

from ..analysis.intensity import axis_label

# Grey of the cells no trajectory visits: darker than a light colour of the map's high end
# so that an empty cell inside a bright region does not read as white.
EMPTY_COLOR = "0.62"


def _edges(da, name):
    e = da.attrs.get(f"{name}_edges")
    if e is not None:
        return np.asarray(e, dtype=float)
    c = da[name].values
    if c.size < 2:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    w = np.diff(c)
    return np.concatenate([[c[0] - w[0] / 2], c[:-1] + w / 2, [c[-1] + w[-1] / 2]])


def colorbar_label(da) -> str:
    """'mean ... per cell [unit]' from the DataArray's quantity and units."""
    q = da.attrs.get("quantity", "arclength")
    units = da.attrs.get("units", "")
    if q == "time":
        return "mean time per cell per trajectory [s]"
    if units in ("degC", "bar"):
        return f"mean arc length per cell per trajectory [{'°C' if units == 'degC' else 'bar'}]"
    # A plane of a temperature and the pressure: the length sqrt(dT^2 + dP^2) counts 1 °C
    # as long as 1 bar.
    return "mean arc length per cell per trajectory\n[length in the plane, 1 °C ≙ 1 bar]"


def plot_intensity(da, ax=None, log: bool = True, cmap: str = "viridis", title: str | None = None,
                   vmin: float | None = None, vmax: float | None = None, colorbar: bool = True,
                   overlay=None):
    """Heat map of one curve-intensity grid.

    Parameters
    ----------
    da : a DataArray from :func:`refsync.analysis.intensity.curve_intensity` (dims x, y).
    ax : Axes to draw into (default: a new figure).
    log : logarithmic colour scale. Cells no trajectory visits are grey (said in a legend
        entry); with ``log``, cells below vmin get the lowest colour (the colour bar's
        pointed end).
    cmap : matplotlib colour map.
    title : default: estimator, quantity, interval and number of trajectories.
    vmin, vmax : colour limits (default: the data's; with ``log`` vmin is at least vmax * 1e-5).
    colorbar : draw the colour bar.
    overlay : optional list of (x, y, style dict) curves drawn on top (e.g. the orbit).

    Returns
    -------
    matplotlib Figure.
    """
    import matplotlib
    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize
    if da.ndim != 2:
        raise ValueError(f"plot_intensity: a 2-D grid is needed, got dims {da.dims}")
    xn, yn = da.dims
    ex, ey = _edges(da, xn), _edges(da, yn)
    z = np.asarray(da.values, dtype=float)
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.4, 4.4), constrained_layout=True)
    else:
        fig = ax.figure
    ax.set_facecolor(EMPTY_COLOR)
    pos = z[z > 0]
    top = vmax if vmax is not None else (float(pos.max()) if pos.size else 1.0)
    if log:
        low = vmin if vmin is not None else (max(float(pos.min()), top * 1e-5) if pos.size else top * 1e-5)
        norm = LogNorm(vmin=low, vmax=top)
        zz = np.ma.masked_less_equal(z, 0.0)
    else:
        norm = Normalize(vmin=vmin if vmin is not None else 0.0, vmax=top)
        zz = np.ma.masked_equal(z, 0.0)
    mesh = ax.pcolormesh(ex, ey, zz.T, cmap=cmap, norm=norm, shading="flat", rasterized=True)
    below = bool(log and np.any((z > 0) & (z < norm.vmin)))
    if colorbar:
        fig.colorbar(mesh, ax=ax, label=colorbar_label(da) + (" (log scale)" if log else ""),
                     extend="min" if below else "neither")
    if np.any(z <= 0):
        from matplotlib.patches import Patch
        ax.legend(handles=[Patch(facecolor=EMPTY_COLOR, edgecolor="0.3", lw=0.5,
                                 label="no trajectory in the cell")],
                  loc="upper right", fontsize=7, framealpha=0.9)
    for curve in overlay or []:
        x, y, style = (curve + ({},))[:3] if len(curve) == 2 else curve
        ax.plot(x, y, **({"color": "w", "lw": 0.8, "ls": "--"} | dict(style)))
    ax.set_xlim(ex[0], ex[-1])
    ax.set_ylim(ey[0], ey[-1])
    ax.set_xlabel(axis_label(xn))
    ax.set_ylabel(axis_label(yn))
    if title is None:
        iv = da.attrs.get("interval_s", [np.nan, np.nan])
        est = da.attrs.get("estimator", "")
        q = da.attrs.get("quantity", "")
        what = {"exact": "exact", "samples": "sample counts"}.get(est, est)
        title = (f"curve intensity E[Z(A_i, I)] ({what}, {q})\n"
                 f"I = [{iv[0]:g}, {iv[1]:g}] s, n = {da.attrs.get('n_trajectories', '?')}, "
                 f"{len(ex) - 1} x {len(ey) - 1} cells")
    ax.set_title(title, fontsize=9)
    return fig
