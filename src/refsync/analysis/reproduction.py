"""The paper's Fig. 4 and its claims, recomputed: :func:`reproduce_figure4` computes,
:func:`write_reproduction` writes the PNGs, the NetCDF data and ``report.md``.

Setting (paper, Sec. 4 and the caption of Fig. 4): the ``paper`` preset, switching noise
eps = 0.1 degrees C (``distance`` clock, exact event-driven simulation), n = 10 trajectories
started at the synchronized orbit's cut-out state (0, 0, 15.23) computed by
:func:`refsync.find_orbit`, valves closed, simulated on [0, 1.1e6] s. From that one ensemble:

* curve intensity on I = [0, 1e6] s in the T_1 T_2 and T_1 P planes
  (:mod:`refsync.analysis.intensity`), by the exact estimator (projected arc length, and
  occupation time) and by the paper's sample-counting estimator (samples every
  ``sample_dt`` s) for comparison;
* trajectory 0 on [1e6, 1.1e6] s in both planes;
* the suction pressure of trajectories 0-3 on [0, 1.1e6] s, with each cooling episode's peak
  marked synchronized or alternating (:mod:`refsync.analysis.levels`);

and, separately, f(eps) on a grid of eps (:func:`refsync.analysis.prevalence.prevalence_curve`,
the same start, seed and horizon I, common random numbers).

``quick=True`` shrinks the ensemble and horizons (for tests); its numbers are not the paper's
setting and the report says so.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..results.io import json_ready
from .. import __version__
from .. import validation as v

PAPER_EPS_GRID = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)
REPORT_NAME = "report.md"

# Numbers the paper states (Sec. 3-4 and the caption of Fig. 4).
PAPER = {
    "period_s": 261.0,
    "orbit_P": 15.23,
    "single_peak": 10.0,
    "epsilon": 0.1,
    "interval_s": (0.0, 1e6),
    "shown_s": (1e6, 1.1e6),
    "n": 10,
}


@dataclass(frozen=True)
class ReproductionConfig:
    """What :func:`reproduce_figure4` runs.

    Attributes
    ----------
    preset : plant preset (the paper's: ``paper``).
    epsilon : degrees C, noise half-width of Fig. 4; ``clock`` the noise clock.
    n : trajectories of Fig. 4.
    t_intensity : s, end of the intensity interval I = [0, t_intensity].
    t_end : s, end of the simulation; trajectory 0 is shown on [t_intensity, t_end].
    bins : cells per axis of the intensity grids.
    sample_dt : s, sampling step of the paper's sample-counting estimator.
    eps_grid : degrees C, the f(eps) grid; ``prevalence_n`` and ``prevalence_t_end`` (s) its
        ensemble and horizon.
    seed : seed of the random streams; ``threads`` kernel threads (None: all cores).
    quick : a reduced run for tests.
    """

    preset: str = "paper"
    epsilon: float = 0.1
    clock: str = "distance"
    n: int = 10
    t_intensity: float = 1e6
    t_end: float = 1.1e6
    bins: int = 100
    sample_dt: float = 1.0
    eps_grid: tuple = PAPER_EPS_GRID
    prevalence_n: int = 10
    prevalence_t_end: float = 1e6
    seed: int = 1
    threads: int | None = None
    quick: bool = False

    @classmethod
    def make(cls, quick: bool = False, seed: int = 1, threads: int | None = None,
             **changes) -> "ReproductionConfig":
        """The paper's setting, or with ``quick`` a reduced one (4 trajectories, I = [0, 1e5] s,
        shown [1e5, 1.1e5] s, 60 cells per axis, f(eps) from 4 trajectories on [0, 5e4] s)."""
        seed = v.as_int(seed, "--seed", 0)
        if threads is not None:
            threads = v.as_int(threads, "--threads", 1, 1024)
        base = dict(seed=seed, threads=threads, quick=bool(quick))
        if quick:
            base.update(n=4, t_intensity=1e5, t_end=1.1e5, bins=60, sample_dt=2.0,
                        prevalence_n=4, prevalence_t_end=5e4)
        base.update(changes)
        return cls(**base)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["eps_grid"] = list(self.eps_grid)
        return d


@dataclass
class Reproduction:
    """Everything Fig. 4 and the report need (see the module docstring).

    Attributes
    ----------
    config : the :class:`ReproductionConfig`.
    orbit : :class:`~refsync.analysis.orbit.OrbitResult` of the plant.
    levels : :class:`~refsync.analysis.levels.PeakLevels` (sync and single-case peaks, bar).
    det_period_s : s, mean period of the deterministic run from the start (between cut-outs).
    intensity : xarray Dataset, variables ``<estimator>_<quantity>_<x>_<y>``.
    trajectory : (times s, states) of trajectory 0 on [t_intensity, t_end].
    pressure : list of (times s, P bar) of trajectories 0-3 through every switching (P is
        monotone between switchings, so the polyline has the exact extremes).
    pressure_zoom : list of (times s, P bar), the same trajectories evaluated densely on a
        window of ``ZOOM_S`` seconds around their first alternating peak.
    episodes : DataFrame of the cooling episodes of the Fig. 4 runs (peak_P bar, peak_t s,
        ``synchronized``).
    prevalence : list of :class:`~refsync.analysis.prevalence.PrevalenceResult`, one per eps.
    timings : seconds per stage.
    """

    config: ReproductionConfig
    orbit: object
    levels: object
    det_period_s: float
    intensity: object
    trajectory: tuple
    pressure: list
    pressure_zoom: list
    episodes: object
    prevalence: list
    provenance: dict
    timings: dict = field(default_factory=dict)

    # ----- derived numbers -----
    def fig4_sync_share(self) -> float:
        """Share of synchronized peaks among the complete cooling episodes of the Fig. 4 runs
        peaking in I (pooled over trajectories)."""
        ep = self._episodes_in_interval()
        return float(ep["synchronized"].mean()) if len(ep) else math.nan

    def _episodes_in_interval(self):
        ep = self.episodes
        return ep[ep["complete"] & (ep["peak_t"] <= self.config.t_intensity)]

    def peak_medians(self) -> tuple[float, float]:
        """Median peak (bar) of the synchronized and of the alternating episodes in I."""
        ep = self._episodes_in_interval()
        s = ep[ep["synchronized"]]["peak_P"]
        d = ep[~ep["synchronized"]]["peak_P"]
        return (float(s.median()) if len(s) else math.nan,
                float(d.median()) if len(d) else math.nan)

    def prevalence_at(self, eps: float):
        for r in self.prevalence:
            if abs(float(np.mean(r.epsilon)) - eps) < 1e-12:
                return r
        return None

    def diagonal_share(self, width: float = 0.25) -> float:
        """Share of the exact T_1 T_2 arc-length intensity in cells whose centre lies within
        ``width`` degrees C of the diagonal T_1 = T_2."""
        da = self.intensity["exact_arclength_T_1_T_2"]
        T1, T2 = np.meshgrid(da["T_1"].values, da["T_2"].values, indexing="ij")
        near = np.abs(T1 - T2) <= width
        tot = float(da.values.sum())
        return float(da.values[near].sum() / tot) if tot > 0 else math.nan

    def estimator_difference(self, plane: str = "T_1_P", quantity: str = "time") -> float:
        """Relative L1 difference sum|samples - exact| / sum(exact) of the two estimators."""
        ex = self.intensity[f"exact_{quantity}_{plane}"].values
        sm = self.intensity[f"samples_{quantity}_{plane}"].values
        return float(np.abs(sm - ex).sum() / ex.sum())

    def claims(self) -> list[dict]:
        """Each claim of the paper beside the number refsync measures.

        Returns a list of dicts: ``claim``, ``paper``, ``refsync``, ``verdict``, ``key`` (a short
        name), ``value`` (the main number, for machine reading).
        """
        cfg = self.config
        o = self.orbit
        lv = self.levels
        rows = []
        rel = (o.period_s - PAPER["period_s"]) / PAPER["period_s"]
        rows.append(dict(
            key="period", value=o.period_s,
            claim="An asymptotically stable (T_p, 2)-periodic trajectory with T_p ~ 261 s",
            paper="T_p ~ 261 s",
            refsync=(f"T_p = {o.period_s:.2f} s (orbit analysis); {self.det_period_s:.2f} s "
                     f"between cut-outs of the deterministic run; multiplier {o.multiplier:.4f} "
                     f"({'stable' if o.stable else 'unstable'}), "
                     f"{o.transitions_per_period} switching instants per period"),
            verdict=_verdict(abs(rel) <= 0.01, abs(rel) <= 0.05,
                             f"{100 * rel:+.1f} %; the printed coefficients and the paper's "
                             "15.23 bar imply 269.46 s, docs/model.md section 7")))
        P = float(o.cut_out_state[-1])
        rows.append(dict(
            key="orbit_P", value=P,
            claim="The orbit passes through (T_1, T_2, P) = (0, 0, 15.23)",
            paper="(0, 0, 15.23)",
            refsync="cut-out state (" + ", ".join(f"{x:.4g}" for x in o.cut_out_state) + ")",
            verdict=_verdict(abs(P - PAPER["orbit_P"]) < 0.005, False,
                             f"{P - PAPER['orbit_P']:+.4f} bar")))
        f01 = self.prevalence_at(cfg.epsilon)
        dw = f01.dwell if f01 is not None else {}
        share = self.fig4_sync_share()
        intermittent = (f01 is not None and 0.02 < f01.f < 0.98
                        and dw.get("n_sync_episodes", 0) + dw.get("n_sync_censored", 0) > 0
                        and dw.get("n_desync_episodes", 0) + dw.get("n_desync_censored", 0) > 0)
        rows.append(dict(
            key="intermittent", value=f01.f if f01 is not None else math.nan,
            claim="With noise the system synchronizes only occasionally (intermittently) over I",
            paper="intermittent synchronization",
            refsync=(f"Fig. 4 runs: {100 * share:.1f} % synchronized peaks; "
                     + _dwell_text(dw)) if f01 is not None else "not computed",
            verdict=_verdict(intermittent, False, "")))
        if f01 is not None:
            rows.append(dict(
                key="little_time", value=f01.f,
                claim=f"For eps = {cfg.epsilon:g} relatively little time is spent on the "
                      "(T_p, 2)-periodic trajectory",
                paper="f(0.1) small",
                refsync=_f_text(f01),
                verdict=_verdict(f01.f < 0.5, False,
                                 "most peaks stay synchronized in the exact simulation; clock "
                                 "and sampling step: docs/reproduction.md")))
        f0 = self.prevalence_at(0.0)
        f001 = self.prevalence_at(0.01)
        if f0 is not None and f001 is not None:
            close = abs(f001.f - f0.f) <= 0.01
            rows.append(dict(
                key="eps_0.01", value=f001.f,
                claim="eps = 0.01 behaves almost like the deterministic system",
                paper="f(0.01) ~ f(0)",
                refsync=f"f(0.01) = {f001.f:.4f} [{f001.ci_low:.4f}, {f001.ci_high:.4f}] vs "
                        f"f(0) = {f0.f:.4f}",
                verdict=_verdict(close, abs(f001.f - f0.f) <= 0.05,
                                 f"difference {f001.f - f0.f:+.4f}")))
        if self.prevalence:
            from .prevalence import non_increasing_within_ci
            fs = ", ".join(f"f({_eps(r):g}) = {r.f:.3f}" for r in self.prevalence)
            mono = non_increasing_within_ci(self.prevalence)
            strict = all(b.f <= a.f for a, b in zip(self.prevalence, self.prevalence[1:]))
            f0v = f0.f if f0 is not None else math.nan
            rows.append(dict(
                key="monotone", value=f0v,
                claim="f(eps) is monotonically decreasing with f(0) = 1",
                paper="f decreasing, f(0) = 1",
                refsync=fs + (" (non-increasing point by point)" if strict else
                              " (non-increasing within the 95 % intervals)" if mono else
                              " (increases beyond the intervals)"),
                verdict=_verdict(mono and f0v == 1.0, False, "")))
        s_med, d_med = self.peak_medians()
        ok = (abs(lv.sync - PAPER["orbit_P"]) < 0.05 and abs(lv.single - PAPER["single_peak"]) < 0.75)
        rows.append(dict(
            key="peaks", value=lv.single,
            claim="Pressure peaks near 15.23 mean synchronization, peaks near 10 the cases "
                  "taking turns",
            paper="peaks at 15.23 and 10",
            refsync=(f"levels from the model: sync {lv.sync:.3f} bar, one case alone "
                     f"{lv.single:.3f} bar; Fig. 4 runs: median synchronized peak "
                     f"{s_med:.3f} bar, median alternating peak {d_med:.3f} bar"),
            verdict=_verdict(ok, False, "")))
        rows.append(dict(
            key="diagonal", value=self.diagonal_share(),
            claim="Intensity (T_1 T_2): coloured area off the diagonal besides the diagonal "
                  "itself",
            paper="diagonal plus a spread-out area",
            refsync=(f"{100 * self.diagonal_share():.1f} % of the arc length within 0.25 °C of "
                     "the diagonal"),
            verdict="measured"))
        rows.append(dict(
            key="estimators", value=self.estimator_difference("T_1_P", "time"),
            claim="Z approximated by the number of sampling points per cell",
            paper="sample counts",
            refsync=(f"sample counts (dt = {cfg.sample_dt:g} s) vs exact occupation time: "
                     f"{100 * self.estimator_difference('T_1_P', 'time'):.2f} % (T_1 P), "
                     f"{100 * self.estimator_difference('T_1_T_2', 'time'):.2f} % (T_1 T_2) "
                     "relative L1 difference; counts measure time, not arc length"),
            verdict="measured"))
        return rows

    def summary(self) -> dict:
        """JSON-ready numbers of the run (written as summary.json)."""
        return json_ready({
            "config": self.config.to_dict(),
            "orbit": self.orbit.to_dict(),
            "levels": self.levels.to_dict(),
            "det_period_s": self.det_period_s,
            "fig4_sync_share": self.fig4_sync_share(),
            "peak_medians": list(self.peak_medians()),
            "prevalence": [r.to_dict(per_trajectory=True) for r in self.prevalence],
            "claims": [{k: r[k] for k in ("key", "claim", "paper", "refsync", "verdict", "value")}
                       for r in self.claims()],
            "intensity": {k: {"total": float(self.intensity[k].attrs["total"]),
                              "outside": float(self.intensity[k].attrs["outside"]),
                              "error_bound": float(self.intensity[k].attrs.get("error_bound", 0.0)),
                              "units": self.intensity[k].attrs["units"]}
                          for k in self.intensity.data_vars},
            "timings_s": self.timings,
            "provenance": self.provenance,
        })


def _eps(r) -> float:
    return float(np.mean(r.epsilon))


def _verdict(match: bool, close: bool, detail: str) -> str:
    word = "matches" if match else "close" if close else "differs"
    return f"{word}: {detail}" if detail else word


def _f_text(r) -> str:
    return (f"f({_eps(r):g}) = {r.f:.3f} [{r.ci_low:.3f}, {r.ci_high:.3f}] "
            f"({r.n} runs, [0, {r.t_end:g}] s)")


def _dwell_text(dw: dict) -> str:
    if not dw:
        return ""
    def s(x):
        return "n/a" if x is None or not np.isfinite(x) else f"{x:.0f} s"
    return (f"{dw.get('n_sync_episodes', 0)} synchronized spells, mean {s(dw.get('sync_mean_s'))}"
            f" (max {s(dw.get('sync_max_s'))}); alternating spells mean "
            f"{s(dw.get('desync_mean_s'))}")




def _pressure_trace(run, r: int):
    ev = run.trajectory_events(r)
    t = np.concatenate([[run.provenance.get("t0", 0.0)], ev["t"].to_numpy(float),
                        [run.provenance["t_end"]]])
    P = np.concatenate([[run.init[r, -1]], ev["P"].to_numpy(float), [run.final[r, -1]]])
    return t, P


ZOOM_S = 3000.0


def _zoom_window(ep, t_max: float) -> tuple[float, float]:
    """[t - ZOOM_S / 3, t + 2 ZOOM_S / 3] around the first alternating peak after ZOOM_S / 3
    (s), or the last ZOOM_S seconds before t_max if there is none."""
    late = ep[ep["complete"] & ~ep["synchronized"] & (ep["peak_t"] > ZOOM_S / 3)
              & (ep["peak_t"] < t_max - ZOOM_S)]
    if len(late):
        t = float(late["peak_t"].iloc[0])
        return t - ZOOM_S / 3, t + 2 * ZOOM_S / 3
    return t_max - ZOOM_S, t_max


def reproduce_figure4(config: ReproductionConfig | None = None, progress=None) -> Reproduction:
    """Compute Fig. 4 and the f(eps) curve (see the module docstring).

    Parameters
    ----------
    config : what to run (default: the paper's setting).
    progress : optional callable taking one line of text per stage.
    """
    from ..model.presets import preset
    from ..noise.thickening import NoiseSpec
    from ..simulation import simulate
    from .cold_start import overlapped
    from .intensity import default_bounds, dense_trajectory, intensity_planes
    from .levels import peak_levels
    from .orbit import find_orbit
    from .prevalence import prevalence_curve
    from .sync import classify_episodes, cooling_episodes, orbit_start

    cfg = config or ReproductionConfig()
    say = progress or (lambda line: None)
    timings = {}
    t_start = time.perf_counter()

    def lap(name, t0):
        timings[name] = round(time.perf_counter() - t0, 3)

    t0 = time.perf_counter()
    plant = preset(cfg.preset)
    noise = NoiseSpec(epsilon=cfg.epsilon, clock=cfg.clock)
    # On an empty numba cache a child process compiles the simulation kernels while this one
    # compiles the intensity kernels (analysis/cold_start.py); the orbit and the peak levels
    # simulate, so they come after.
    with overlapped(plant, noise) as compiling:
        lap("compile_ahead", t0)
        tw = time.perf_counter()
        compiling.wait()
        lap("compile_wait", tw)
    orbit = find_orbit(plant)
    levels = peak_levels(plant, orbit)
    start = orbit_start(plant, orbit)
    det = simulate(plant, 20.5 * orbit.period_s, [start], progress=False, threads=cfg.threads)
    det_ep = cooling_episodes(det.events, plant.n_cases, init_valves=det.init_valves)
    ends = det_ep["end_s"].dropna().to_numpy()
    det_period = float(np.mean(np.diff(ends))) if len(ends) > 1 else math.nan
    lap("orbit_and_levels", t0)
    say(f"orbit: period {orbit.period_s:.2f} s, cut-out P {orbit.cut_out_state[-1]:.4f} bar; "
        f"peak levels {levels.sync:.3f} / {levels.single:.3f} bar")

    t0 = time.perf_counter()
    run = simulate(plant, cfg.t_end, [start], noise=noise, n=cfg.n, seed=cfg.seed,
                   threads=cfg.threads, sample_dt=cfg.sample_dt, progress=False)
    lap("simulate_fig4", t0)
    say(f"simulated {cfg.n} trajectories on [0, {cfg.t_end:g}] s: {run.n_events} switchings")

    t0 = time.perf_counter()
    interval = (0.0, cfg.t_intensity)
    # One set of cells for both estimators and both planes (T_1 shared).
    bounds = {name: default_bounds(run, name, plant) for name in ("T_1", "T_2", "P")}
    exact = intensity_planes(run, bins=cfg.bins, bounds=bounds, estimators=("exact",),
                             quantities=("arclength", "time"), interval=interval, plant=plant)
    lap("intensity_exact", t0)
    t0 = time.perf_counter()
    samples = intensity_planes(run, bins=cfg.bins, bounds=bounds, estimators=("samples",),
                               quantities=("arclength", "time"), interval=interval, plant=plant)
    ds = exact.merge(samples)
    ds.attrs.update(exact.attrs)
    run.samples = None  # free the samples (hundreds of MB at the paper's setting)
    lap("intensity_samples", t0)
    say(f"curve intensity on {cfg.bins}x{cfg.bins} cells: exact and sample-counting estimators")

    t0 = time.perf_counter()
    traj = dense_trajectory(run, 0, (cfg.t_intensity, cfg.t_end), max_step=0.5, plant=plant)
    pressure = [_pressure_trace(run, r) for r in range(min(4, cfg.n))]
    episodes = cooling_episodes(run.events, plant.n_cases, n_trajectories=cfg.n,
                                init_valves=run.init_valves, init_P=run.init[:, -1])
    episodes = episodes.assign(synchronized=classify_episodes(episodes, levels))
    zoom = []
    for r in range(len(pressure)):
        w = _zoom_window(episodes[episodes["trajectory"] == r], cfg.t_intensity)
        tz, xz = dense_trajectory(run, r, w, max_step=0.5, plant=plant)
        zoom.append((tz, xz[:, -1]))
    lap("trajectory_and_peaks", t0)

    t0 = time.perf_counter()
    curve = prevalence_curve(plant, list(cfg.eps_grid), clock=cfg.clock, n=cfg.prevalence_n,
                             t_end=cfg.prevalence_t_end, seed=cfg.seed, init=start,
                             threads=cfg.threads)
    lap("prevalence", t0)
    say("f(eps): " + ", ".join(f"{_eps(r):g}: {r.f:.3f}" for r in curve))
    timings["compute_total"] = round(time.perf_counter() - t_start, 3)
    provenance = {"package": "refsync", "version": __version__, "preset": plant.name,
                  "plant": plant.to_dict(), "config": cfg.to_dict(), "init": start,
                  "simulation": run.provenance}
    return Reproduction(config=cfg, orbit=orbit, levels=levels, det_period_s=det_period,
                        intensity=ds, trajectory=traj, pressure=pressure, pressure_zoom=zoom,
                        episodes=episodes,
                        prevalence=curve, provenance=provenance, timings=timings)


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------

FIGURES = {
    "figure4.png": "Fig. 4 recomputed: intensity, one trajectory, four pressure traces",
    "intensity_T1_T2.png": "Curve intensity (exact projected arc length), T_1 T_2 plane",
    "intensity_T1_P.png": "Curve intensity (exact projected arc length), T_1 P plane",
    "trajectory_T1_T2.png": "Trajectory 0 on the first 1500 s of the shown interval, T_1 T_2 "
                            "plane, coloured by time",
    "trajectory_T1_P.png": "Trajectory 0 on the first 1500 s of the shown interval, T_1 P "
                           "plane, coloured by time",
    "pressure_runs.png": "Suction pressure of four runs, peaks marked",
    "estimators_T1_P.png": "The paper's sample counts against the exact estimators, T_1 P plane",
    "prevalence.png": "f(eps) with 95 % intervals",
}
DATA = ("intensity.nc", "prevalence.nc", "summary.json")


def check_outputs(out, overwrite: bool, source: str = "--out") -> Path:
    """Create ``out`` (InputError if it cannot be written) and refuse an existing report unless
    ``overwrite``; call before computing so a refusal costs nothing."""
    from ..results.io import check_overwrite, ensure_dir
    out = ensure_dir(out, source)
    check_overwrite(out / REPORT_NAME, overwrite, source)
    return out


def prevalence_dataset(results):
    """The f(eps) table as an xarray Dataset (dimension epsilon)."""
    import xarray as xr
    eps = np.array([_eps(r) for r in results])
    cols = {
        "f": ([r.f for r in results], "share of synchronized pressure peaks", "1"),
        "ci_low": ([r.ci_low for r in results], "lower end of the 95 % interval of f", "1"),
        "ci_high": ([r.ci_high for r in results], "upper end of the 95 % interval of f", "1"),
        "n_peaks": ([r.n_peaks for r in results], "cooling episodes counted", "1"),
        "sync_mean_s": ([r.dwell.get("sync_mean_s", np.nan) for r in results],
                        "mean synchronized dwell time", "s"),
        "desync_mean_s": ([r.dwell.get("desync_mean_s", np.nan) for r in results],
                          "mean desynchronized dwell time", "s"),
    }
    data = {k: ("epsilon", np.asarray(vals, dtype=float), {"long_name": ln, "units": u})
            for k, (vals, ln, u) in cols.items()}
    per = np.array([np.asarray(r.per_trajectory, dtype=float) for r in results])
    data["f_per_trajectory"] = (("epsilon", "trajectory"), per,
                                {"long_name": "share of synchronized peaks per trajectory"})
    first = results[0]
    return xr.Dataset(data, coords={"epsilon": ("epsilon", eps, {"units": "degC"}),
                                    "trajectory": np.arange(per.shape[1])},
                      attrs={"package": "refsync", "version": __version__,
                             "preset": first.preset, "clock": first.clock,
                             "metric": first.metric, "n": first.n, "t_end_s": first.t_end,
                             "seed": first.seed, "ci_method": first.ci_method})


def _netcdf(ds, path: Path) -> None:
    from ..results.io import atomic_path
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4")


def write_reproduction(rep: Reproduction, out, overwrite: bool = False) -> dict:
    """Write the PNGs, intensity.nc, prevalence.nc, summary.json and report.md (last) into
    ``out``, each atomically. Returns {name: path}."""
    from ..kernels.threads import release_pool
    from ..plots import figure4 as F
    from ..plots.intensity import plot_intensity
    from ..plots.io import save_figures
    from ..plots.prevalence import plot_prevalence
    from ..results.io import write_json_atomic
    out = check_outputs(out, overwrite)
    t0 = time.perf_counter()
    ds = rep.intensity
    t, x = F.trajectory_window(*rep.trajectory)
    # (name, figure, cost: seconds measured for each at the paper's setting, to share the
    # rendering between two processes; plots/io.py)
    jobs = [("figure4.png", lambda: F.plot_figure4(rep), 2.8),
            ("intensity_T1_T2.png",
             lambda: plot_intensity(ds["exact_arclength_T_1_T_2"], log=True), 0.4),
            ("intensity_T1_P.png", lambda: plot_intensity(ds["exact_arclength_T_1_P"], log=True),
             0.4),
            ("trajectory_T1_T2.png", lambda: F.plot_trajectory(t, x, ("T_1", "T_2")), 0.3),
            ("trajectory_T1_P.png", lambda: F.plot_trajectory(t, x, ("T_1", "P")), 0.3),
            ("pressure_runs.png", lambda: F.plot_pressure_runs(rep), 1.8),
            ("estimators_T1_P.png", lambda: F.plot_estimators(ds, "T_1_P"), 1.1),
            ("prevalence.png", lambda: plot_prevalence(rep.prevalence), 0.2)]
    release_pool()  # no idle kernel threads: the figures may be shared with a forked child
    written = save_figures(jobs, out, dpi=110)
    rep.timings["plots"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    enc = ds.copy()
    for name in enc.data_vars:
        enc[name].attrs = {k: (json.dumps(val) if isinstance(val, (dict, list, bool)) else val)
                           for k, val in enc[name].attrs.items()}
    _netcdf(enc, out / "intensity.nc")
    written["intensity.nc"] = out / "intensity.nc"
    _netcdf(prevalence_dataset(rep.prevalence), out / "prevalence.nc")
    written["prevalence.nc"] = out / "prevalence.nc"
    rep.timings["data"] = round(time.perf_counter() - t0, 3)
    write_json_atomic(out / "summary.json", rep.summary())
    written["summary.json"] = out / "summary.json"
    from ..results.io import atomic_path
    with atomic_path(out / REPORT_NAME) as tmp:
        tmp.write_text(report_markdown(rep))
    written[REPORT_NAME] = out / REPORT_NAME
    return written


def report_markdown(rep: Reproduction) -> str:
    """The report: setting, the claims table, the figures, the f(eps) table."""
    cfg = rep.config
    lines = ["# refsync reproduction of Fig. 4 (Leth, Wisniewski, Rasmussen, Schioler)", ""]
    if cfg.quick:
        lines += ["> **Quick run** (`--quick`): a reduced ensemble and horizon for testing. "
                  "The numbers below are *not* those of the paper's setting; run "
                  "`refsync reproduce --out DIR` without `--quick` for them.", ""]
    lines += [
        f"Setting: preset `{cfg.preset}`, eps = {cfg.epsilon:g} °C ({cfg.clock} clock, exact "
        f"event-driven simulation), n = {cfg.n} trajectories from the synchronized orbit's "
        "cut-out state (" + ", ".join(f"{x:.4g}" for x in rep.provenance["init"]) +
        f"), valves closed, simulated on [0, {cfg.t_end:g}] s, seed {cfg.seed}. "
        f"Curve intensity on I = [0, {cfg.t_intensity:g}] s, {cfg.bins} x {cfg.bins} cells; "
        f"trajectory 0 shown on [{cfg.t_intensity:g}, {cfg.t_end:g}] s. f(eps) from "
        f"{cfg.prevalence_n} trajectories per eps on [0, {cfg.prevalence_t_end:g}] s, the same "
        "start and seed (common random numbers). refsync " + __version__ + ".", "",
        "## The paper's claims and what refsync measures", "",
        "| claim (paper) | paper | refsync | verdict |", "|---|---|---|---|"]
    for r in rep.claims():
        lines.append(f"| {r['claim']} | {r['paper']} | {r['refsync']} | {r['verdict']} |")
    lines += ["", "Peak classification: a cooling episode is synchronized when its pressure peak "
              f"is closer to the orbit's peak ({rep.levels.sync:.3f} bar) than to one case "
              f"cooling alone ({rep.levels.single:.3f} bar); threshold "
              f"{rep.levels.threshold:.3f} bar. Both levels are computed from the model.", "",
              "## f(eps)", "", "| eps [°C] | f | 95 % interval | peaks | mean sync spell [s] | "
              "mean alternating spell [s] |", "|---|---|---|---|---|---|"]
    for r in rep.prevalence:
        d = r.dwell
        lines.append(f"| {_eps(r):g} | {r.f:.4f} | [{r.ci_low:.4f}, {r.ci_high:.4f}] | "
                     f"{r.n_peaks} | {_spell(d, 'sync')} | {_spell(d, 'desync')} |")
    lines += ["", "## Figures", ""]
    for name, caption in FIGURES.items():
        lines += [f"**{caption}** (`{name}`)", "", f"![{caption}]({name})", ""]
    lines += ["## Curve intensity estimators", "",
              "`exact`: the trajectory's closed-form segments between switchings, clipped to "
              "the cells at every crossing of a cell edge; arc length of the projected 2-D "
              "curve (in the T_1 P plane degrees C and bar added as plain numbers), quadrature "
              "error estimate in the table below. `samples`: the paper's estimator, the state "
              f"every {cfg.sample_dt:g} s counted per cell (times the sampling step: time; "
              "times the sampling step and the projected speed: arc length).", "",
              "| variable | total per trajectory | outside grid | error bound | units |",
              "|---|---|---|---|---|"]
    for k in rep.intensity.data_vars:
        a = rep.intensity[k].attrs
        bound = f"{float(a['error_bound']):.2g}" if "error_bound" in a else "n/a"
        lines.append(f"| `{k}` | {a['total']:.6g} | {a['outside']:.3g} | {bound} | "
                     f"{a['units']} |")
    lines += ["", "## Data", "",
              "- `intensity.nc`: the intensity grids (xarray/NetCDF; cell centres as "
              "coordinates, the edges and provenance as attributes).",
              "- `prevalence.nc`: the f(eps) table with per-trajectory values.",
              "- `summary.json`: every number of this report.", "",
              "Timings [s]: " + ", ".join(f"{k} {val:g}" for k, val in rep.timings.items()), ""]
    return "\n".join(lines)


def _spell(dwell: dict, kind: str) -> str:
    """Mean complete spell (s), or the longest censored one when no spell ended."""
    x = dwell.get(f"{kind}_mean_s")
    if x is not None and np.isfinite(x):
        return f"{x:.0f}"
    c = dwell.get(f"{kind}_censored_max_s")
    if dwell.get(f"n_{kind}_censored", 0) and c is not None and np.isfinite(c):
        return f"none ended (> {c:.0f}, censored)"
    return "none"
