"""refsync design: compare de-synchronizing remedies by what they cost (docs/design.md)."""
import click

from .. import validation as v
from ..analysis.design import DEFAULT_COST, STRATEGIES, SYNC_METRICS
from .common import (check_ensemble, clock_options, echo_json, ensemble_options, make_noise,
                     plant_options, progress_wanted, threads_option)


@click.command("design")
@plant_options
@click.option("--strategy", "strategies", multiple=True, metavar="NAME=LO:HI:COUNT",
              help=f"A remedy and COUNT evenly spaced levels from LO to HI (repeatable). NAME: "
                   f"{', '.join(STRATEGIES)}.")
@click.option("--target", "targets", multiple=True, metavar="COND",
              help="A condition every recommended setting meets, e.g. 'f<=0.5', 'chi<=0.5', "
                   "'starts_per_day<=120' (repeatable; <=, <, >=, >).")
@click.option("--cost", default=DEFAULT_COST, show_default=True, metavar="NAME",
              help="Objective minimised among the settings that meet the targets (the default "
                   "breaks ties by temperature_mean_c).")
@click.option("--metric", default="auto", show_default=True, metavar="NAME",
              help="Synchronization measure f: auto (peak where the plant has a synchronized "
                   f"orbit, else chi), {', '.join(m for m in SYNC_METRICS if m != 'auto')}.")
@click.option("--epsilon", default="0", show_default=True, metavar="EPS",
              help="Base switching noise, degrees C, of every setting (the noise remedy "
                   "replaces it by its level).")
@clock_options("Clock of the noise")
@ensemble_options(n="20", t_end="2e5", per="setting", burn_in_help="Count only [S, t_end].",
                  seed_help="Seed; the same streams in every setting (common random numbers).",
                  init_help="Start state (degrees C, bar); default the synchronized orbit's "
                            "cut-out state (else temperatures spread over the bands).")
@threads_option
@click.option("--out", default=None, metavar="DIR",
              help="Write design.nc, design.json, objectives.png, tradeoff.png, report.md.")
@click.option("--overwrite", is_flag=True, help="Replace a design's files in --out.")
@click.option("--store", default=None, metavar="DIR",
              help="Run the settings on the sweep engine (Dask distributed) into this "
                   "resumable store; a rerun computes only what is missing.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="With --store: run on this Dask scheduler (tcp://HOST:PORT).")
@click.option("--workers", default=None, metavar="K",
              help="With --store and no --scheduler: local worker processes (1: this process).")
@click.option("--chunk", default=None, metavar="K",
              help="With --store: split each setting into chunks of K trajectories.")
@click.option("--json", "as_json", is_flag=True,
              help='Print {"rows": [...], "recommendation": {...} or null}.')
def command(plant, strategies, targets, cost, metric, epsilon, clock, method, dt, n, t_end,
            burn_in, seed, init, threads, out, overwrite, store, scheduler, workers, chunk,
            as_json):
    """Compare remedies against synchronization (deliberate noise, staggered bands, dithered
    bands, an opening lockout) on one plant: for each setting, the synchronization measure and
    the costs with 95 % intervals, and the least-cost setting that meets every --target."""
    from ..analysis.design import run_design
    from ..analysis.design_report import check_outputs, write_design
    if not strategies:
        v.fail("--strategy", None, "at least one NAME=LO:HI:COUNT, NAME one of "
               + ", ".join(STRATEGIES))
    noise = make_noise(epsilon, clock, method, dt)
    n, t_end, burn_in, seed, threads, init = check_ensemble(plant, n, t_end, burn_in, seed,
                                                            threads, init)
    workers = None if workers is None else v.as_int(workers, "--workers", 1, 4096)
    if store is None:
        for flag, value in (("--scheduler", scheduler), ("--workers", workers),
                            ("--chunk", chunk)):
            if value is not None:
                v.fail(flag, value, f"{flag} only with --store DIR", "given without --store")
    out_dir = None if out is None else check_outputs(out, overwrite)
    say = None
    if progress_wanted() and not as_json:
        def say(s, lv):
            click.echo(f"  done {s} = {lv:g}", err=True)
    sources = {"strategy": "--strategy", "target": "--target", "cost": "--cost",
               "metric": "--metric", "store": "--store", "scheduler": "--scheduler",
               "n": "--n", "t_end": "--t-end", "burn_in": "--burn-in", "seed": "--seed",
               "threads": "--threads"}
    result = run_design(plant, list(strategies), targets=list(targets), cost=cost,
                        metric=metric, noise=noise, n=n, t_end=t_end, burn_in=burn_in,
                        seed=seed, init=init, threads=threads, store=store,
                        scheduler=scheduler, workers=workers, chunk=chunk, progress=say,
                        sources=sources)
    written = write_design(result, out_dir, overwrite=overwrite) if out_dir is not None else {}
    if as_json:
        echo_json(result.to_dict())
        return
    _table(result, written)


def _table(result, written):
    p = result.provenance
    click.echo(f"refsync design: {p['preset']}, N = {p['n_cases']}, metric {p['metric']}, "
               f"n = {p['n']}, window [{p['burn_in']:g}, {p['t_end']:g}] s, seed {p['seed']}")
    cols = ["f"] + ([result.cost] if result.cost != "f" else [])
    cols += [t.objective for t in result.targets if t.objective not in cols]
    click.echo("  " + f"{'strategy':<10} {'level':>8} " + " ".join(f"{c:>24}" for c in cols))
    for _, r in result.rows.iterrows():
        cells = []
        for c in cols:
            lo, hi = r[f"{c}_ci_low"], r[f"{c}_ci_high"]
            cells.append(f"{r[c]:>8.4g} [{lo:.3g}, {hi:.3g}]".rjust(24))
        click.echo(f"  {r['strategy']:<10} {r['level']:>8.4g} " + " ".join(cells))
    rec = result.recommendation
    if rec is None:
        click.echo("  recommendation: none (no setting meets every target)")
    else:
        click.echo(f"  recommendation: {rec['strategy']} = {rec['level']:g} "
                   f"({rec['cost']} = {rec['cost_value']:.4g})")
    if result.store_counts is not None:
        click.echo(f"  store {result.store}: {result.store_counts['computed']} chunks computed, "
                   f"{result.store_counts['reused']} reused")
    for name, path in written.items():
        click.echo(f"  wrote {path}")
