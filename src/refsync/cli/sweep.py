"""refsync sweep: f(eps) over a grid of plants, plant sizes, eps and clocks, on threads of
this process, local worker processes or a Dask cluster, into a resumable store
(docs/sweeps.md)."""
import atexit
import gc

import click

from .. import validation as v
from ..analysis.prevalence import CI_METHODS
from ..analysis.sync import METRICS
from ..noise.thickening import CLOCKS, METHODS
from .common import echo_json, progress_wanted

# Used when neither the flag nor the --config file gives a value (as refsync prevalence).
DEFAULTS = {"plants": "paper", "epsilon": "0,0.01,0.05,0.1,0.2", "clocks": "distance", "n": "20",
            "t_end": "2e5", "seed": "1", "burn_in": "0", "metric": "peak", "ci": "t",
            "method": "exact"}
FLAGS = {"plants": "--preset", "epsilon": "--epsilon", "cases": "--cases", "clocks": "--clock",
         "n": "--n", "t_end": "--t-end", "seed": "--seed", "burn_in": "--burn-in",
         "metric": "--metric", "ci": "--ci", "method": "--method", "dt": "--dt",
         "chunk": "--chunk"}


@click.command("sweep")
@click.option("--preset", "plants", default=None, metavar="P1,P2,..",
              help="Parameter sets: preset names (paper, physical, store) and/or plant FILE.toml "
                   "(default paper).")
@click.option("--config", "config_path", default=None, metavar="SWEEP.toml",
              help="Sweep definition (docs/sweeps.md); flags given as well override its keys.")
@click.option("--cases", default=None, metavar="N1,N2,..",
              help="Numbers of display cases (default each plant's own; manifold sized with "
                   "the plant).")
@click.option("--epsilon", default=None, metavar="E1,E2,..",
              help="Noise half-widths, degrees C, each in [0, half the band) "
                   "(default 0,0.01,0.05,0.1,0.2).")
@click.option("--clock", "clocks", default=None, metavar="C1,..",
              help=f"Clocks: {', '.join(CLOCKS)} (default distance).")
@click.option("--method", default=None, metavar="NAME",
              help=f"{', '.join(METHODS)} (default exact; sampled needs --dt).")
@click.option("--dt", default=None, metavar="S", help="Sampling step of --method sampled, s.")
@click.option("--n", "n", default=None, metavar="N",
              help="Trajectories per grid point (default 20).")
@click.option("--t-end", default=None, metavar="S", help="Horizon, s (default 2e5).")
@click.option("--burn-in", default=None, metavar="S",
              help="Count only peaks (and time) in [S, t_end] (default 0).")
@click.option("--seed", default=None, metavar="INT",
              help="Sweep seed; each task's seed derives from it and the plant (default 1).")
@click.option("--metric", default=None, metavar="NAME",
              help=f"Synchronization measure: {', '.join(METRICS)} (default peak), or a cost "
                   "of refsync costs (e.g. starts_per_day, pressure_p99_bar; docs/compressor.md): "
                   "f is then its mean.")
@click.option("--ci", default=None, metavar="NAME",
              help=f"Confidence interval across trajectories: {', '.join(CI_METHODS)} (default t).")
@click.option("--chunk", default=None, metavar="K",
              help="Split each grid point into chunks of K trajectories (results do not depend "
                   "on K).")
@click.option("--store", required=True, metavar="DIR",
              help="Result store folder; rerunning the same sweep resumes it.")
@click.option("--extend", is_flag=True,
              help="Add grid points to a store made with the same n, t_end, seed, ...")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run on this Dask scheduler (tcp://HOST:PORT) instead of locally.")
@click.option("--connect-timeout", default="5", show_default=True, metavar="S",
              help="Seconds to wait for --scheduler to answer.")
@click.option("--workers", default=None, metavar="K",
              help="Local Dask worker processes (default: threads of this process, one "
                   "chunk each, one per core; 1 runs the chunks one by one in this process).")
@click.option("--threads", default=None, metavar="K",
              help="Kernel threads per chunk (default: 1 on the default threads, which are "
                   "cores / K then; cores / workers with --workers; 1 on a cluster).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list, one object per task.")
def command(plants, config_path, cases, epsilon, clocks, method, dt, n, t_end, burn_in, seed,
            metric, ci, chunk, store, extend, scheduler, connect_timeout, workers, threads,
            as_json):
    """Estimate f(eps) on every point of a grid (plants x cases x eps x clocks), as refsync
    prevalence does for one plant, locally on all cores or on a Dask cluster; results go to
    the store DIR as they complete, and a rerun computes only what is missing."""
    from ..sweeps import read_sweep_config, run_sweep, sweep_spec
    given = {"plants": plants, "epsilon": epsilon, "cases": cases, "clocks": clocks, "n": n,
             "t_end": t_end, "seed": seed, "burn_in": burn_in, "metric": metric, "ci": ci,
             "method": method, "dt": dt, "chunk": chunk}
    kw, sources, base_dir = {}, {}, None
    if config_path is not None:
        kw = read_sweep_config(config_path)
        sources, base_dir = kw.pop("sources"), kw.pop("base_dir")
    for key, value in given.items():
        if value is not None:
            kw[key] = value
            sources[key] = FLAGS[key]
            if key == "plants":
                base_dir = None  # plant files on the command line are relative to the cwd
        elif key not in kw:
            if key in DEFAULTS:
                kw[key] = DEFAULTS[key]
            sources.setdefault(key, FLAGS[key])
    spec = sweep_spec(sources=sources, base_dir=base_dir, **kw)
    timeout = v.in_range(connect_timeout, "--connect-timeout", 0.0, 3600.0, lo_open=True)
    workers = None if workers is None else v.as_int(workers, "--workers", 1, 4096)
    threads = None if threads is None else v.as_int(threads, "--threads", 1, 4096)
    result = run_sweep(spec, store=store, scheduler=scheduler, workers=workers, threads=threads,
                       progress=progress_wanted(), extend=extend, connect_timeout=timeout,
                       sources={"store": "--store", "scheduler": "--scheduler",
                                "workers": "--workers", "threads": "--threads"})
    # Everything is in the store: at the interpreter's exit its garbage collections over the
    # objects of numba, pandas and scipy would take 0.3 to 0.5 s (docs/performance.md) to
    # free memory the process gives back anyway; frozen objects are not traversed.
    atexit.register(gc.freeze)
    if as_json:
        echo_json(result.to_list())
        return
    fixed = result.manifest["fixed"]
    click.echo(f"refsync sweep: {len(result.rows)} grid points, n = {fixed['n']} trajectories "
               f"on [{fixed['burn_in']:g}, {fixed['t_end']:g}] s, metric {fixed['metric']}, "
               f"seed {fixed['seed']}")
    click.echo(f"  {'plant':<12} {'N':>5} {'eps':>8} {'clock':<10} {'f':>7}  95 % CI")
    for r in result.to_list():
        f = "nan" if r["f"] is None else f"{r['f']:.4f}"
        lo = "nan" if r["ci_low"] is None else f"{r['ci_low']:.4f}"
        hi = "nan" if r["ci_high"] is None else f"{r['ci_high']:.4f}"
        click.echo(f"  {r['plant']:<12} {r['cases']:>5} {r['epsilon']:>8g} {r['clock']:<10} "
                   f"{f:>7}  [{lo}, {hi}]")
    click.echo(f"  {result.computed} chunks computed, {result.reused} reused from the store, "
               f"{result.seconds:.1f} s; store {result.store}")
