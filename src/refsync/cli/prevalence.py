"""refsync prevalence: a synchronization measure f(eps) (default the share of synchronized
pressure peaks) with its 95 % interval."""
import sys
from pathlib import Path

import click

from .. import validation as v
from ..analysis.prevalence import CI_METHODS, prevalence_curve, validate_epsilons
from ..analysis.sync import METRIC_UNITS, METRICS
from ..results.io import check_overwrite
from .common import (check_ensemble, clock_options, echo_json, ensemble_options, make_noise,
                     plant_options, progress_wanted, threads_option)

PLOT_SUFFIXES = (".png", ".pdf", ".svg")


@click.command("prevalence")
@plant_options
@click.option("--epsilon", default="0,0.01,0.05,0.1,0.2", show_default=True, metavar="E1,E2,..",
              help="Increasing list of noise half-widths, degrees C, each in [0, half the band).")
@clock_options()
@ensemble_options(n="20", t_end="2e5", per="eps",
                  burn_in_help="Count only peaks (and time) in [S, t_end].",
                  seed_help="Seed; the same streams at every eps (common random numbers).",
                  init_help="Initial state (degrees C, bar); default the stable synchronized "
                            "orbit's cut-out state ((0, 0, 15.23) for the paper preset), else "
                            "temperatures spread evenly over each case's band (the JSON's "
                            "init_source says which).")
@click.option("--metric", default="peak", show_default=True, metavar="NAME",
              help="Relative to the synchronized orbit: peak (share of synchronized pressure "
                   "peaks), overlap (time open together). Orbit-free, for any plant: chi "
                   "(synchrony index), coincidence (pairs open together / chance), phase "
                   "(Kuramoto order parameter), peak_mean, peak_p99, peak_max (episode "
                   "pressure peaks, bar). See docs/synchronization.md.")
@click.option("--ci", "ci_method", default="t", show_default=True, metavar="NAME",
              help="Confidence interval across trajectories: t (Student-t) or bca (bootstrap).")
@threads_option
@click.option("--plot", "plot_path", default=None, metavar="FILE.png",
              help="Draw f against eps with its band (.png, .pdf or .svg).")
@click.option("--overwrite", is_flag=True, help="Replace an existing --plot file.")
@click.option("--json", "as_json", is_flag=True,
              help="Print a JSON list, one object per eps (the peak levels, the same at every "
                   "eps, in the first object only).")
def command(plant, epsilon, clock, method, dt, n, t_end, burn_in, seed, init, metric, ci_method,
            threads, plot_path, overwrite, as_json):
    """Estimate the prevalence of synchronization f(eps): by default the share of cooling
    episodes whose pressure peak is closer to the synchronized orbit's peak than to one case's;
    with --metric, another measure (docs/synchronization.md). With a 95 % confidence interval
    across trajectories."""
    # The clock, method and dt checks of every noisy command; eps is a grid here (below).
    dt = make_noise("0", clock, method, dt).dt
    v.choice(metric, "--metric", METRICS)
    v.choice(ci_method, "--ci", CI_METHODS)
    eps = validate_epsilons(epsilon, plant, "--epsilon")
    n, t_end, burn_in, seed, threads, init = check_ensemble(plant, n, t_end, burn_in, seed,
                                                            threads, init)
    if plant.n_cases < 2:
        v.fail("--cases", plant.n_cases, "at least 2 display cases", "too few")
    if plot_path is not None:
        plot_path = _check_plot_path(plot_path, overwrite)
    from tqdm import tqdm
    with tqdm(total=len(eps), desc="prevalence", unit="eps", file=sys.stderr,
              disable=not progress_wanted(), leave=False) as bar:
        results = prevalence_curve(plant, eps, clock=clock, n=n, t_end=t_end, seed=seed,
                                   init=init, burn_in=burn_in, metric=metric, threads=threads,
                                   method=method, dt=dt, ci_method=ci_method,
                                   source="--epsilon", metric_source="--metric",
                                   progress=lambda r: bar.update(1))
    if plot_path is not None:
        from ..plots.io import save_figure
        from ..plots.prevalence import plot_prevalence
        save_figure(plot_prevalence(results), plot_path)
    if as_json:
        rows = [r.to_dict() for r in results]
        # The peak levels belong to the plant, not to eps: given once, in the first object.
        for row in rows[1:]:
            if row.get("levels") == rows[0].get("levels"):
                row.pop("levels", None)
        echo_json(rows)
        return
    _table(results, plot_path)


def _check_plot_path(path, overwrite):
    p = Path(path)
    if p.suffix.lower() not in PLOT_SUFFIXES:
        v.fail("--plot", path, "a file name ending in " + ", ".join(PLOT_SUFFIXES), "not a figure name")
    if not p.parent.is_dir():
        v.fail("--plot", path, "a file in an existing folder", "in a missing folder")
    check_overwrite(p, overwrite, "--plot")
    return p


def _table(results, plot_path):
    r0 = results[0]
    lv = r0.levels
    base = "" if r0.base == r0.preset else f" (base {r0.base})"
    click.echo(f"refsync prevalence: {r0.preset}{base}, N = {r0.n_cases}, clock {r0.clock}, "
               f"metric {r0.metric}, n = {r0.n}, window [{r0.burn_in:g}, {r0.t_end:g}] s, "
               f"seed {r0.seed}")
    start = {"orbit": "the synchronized orbit's cut-out state",
             "spread": "temperatures spread over the bands (no stable synchronized orbit used)",
             "given": "--init"}[r0.init_source]
    click.echo(f"  start: {start}")
    if lv:
        click.echo(f"  peak levels: sync {lv['sync']:.4f} bar, single {lv['single']:.4f} bar "
                   f"(threshold {lv['threshold']:.4f} bar)")
        for note in lv.get("notes", []):  # e.g. a plant where the peaks do not separate
            click.echo(f"  note: {note}")
    units = METRIC_UNITS.get(r0.metric, "")
    name = "f" if not units else f"f ({units})"
    dwell = f" {'sync dwell':>11} {'desync dwell':>13}" if lv else ""
    click.echo(f"  {'eps':>8} {name:>9} {'95% CI':>19} {'peaks':>7}{dwell}")
    for r in results:
        eps = r.epsilon if isinstance(r.epsilon, float) else max(r.epsilon)
        ci = f"[{_v(r.ci_low)}, {_v(r.ci_high)}]"
        dwell = (f" {_s(r.dwell['sync_mean_s']):>11} {_s(r.dwell['desync_mean_s']):>13}"
                 if lv else "")
        click.echo(f"  {eps:>8.4g} {_v(r.f):>9} {ci:>19} {r.n_peaks:>7d}{dwell}")
    click.echo("  (peaks: complete cooling episodes counted)")
    if lv:
        click.echo("  (dwell: mean length of complete runs of synchronized / desynchronized "
                   "peaks)")
    if plot_path is not None:
        click.echo(f"  wrote {plot_path}")


def _s(x):
    return "-" if x != x else f"{x:.0f} s"


def _v(x):
    return "nan" if x != x else f"{x:.3f}"
