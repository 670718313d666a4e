"""refsync reproduce: the paper's Fig. 4 and f(eps), with a report of each claim."""
import time

import click

from .. import validation as v
from .common import progress_wanted


@click.command("reproduce")
@click.option("--out", required=True, metavar="DIR", help="Output folder (created if needed).")
@click.option("--overwrite", is_flag=True, help="Replace an existing DIR/report.md and its files.")
@click.option("--seed", default="1", show_default=True, metavar="INT",
              help="Seed of the random streams (Fig. 4 runs and f(eps)).")
@click.option("--threads", default=None, metavar="K", help="Kernel threads (default all cores).")
@click.option("--bins", default=None, metavar="N",
              help="Cells per axis of the intensity grids (default 100; 60 with --quick).")
@click.option("--quick", is_flag=True,
              help="A reduced run for testing: 4 trajectories, I = [0, 1e5] s, f(eps) from 4 "
                   "trajectories on [0, 5e4] s. Not the paper's setting.")
def command(out, overwrite, seed, threads, bins, quick):
    """Regenerate the paper's Fig. 4 (preset paper, eps = 0.1, I = [0, 1e6] s, n = 10, start
    at the orbit's cut-out state (0, 0, 15.23), distance clock) and an f(eps) figure. Writes
    PNGs, intensity.nc, prevalence.nc, summary.json and DIR/report.md (the claims of the paper
    beside the numbers refsync measures)."""
    from ..analysis.reproduction import (ReproductionConfig, check_outputs, reproduce_figure4,
                                         write_reproduction)
    seed = v.as_int(seed, "--seed", 0)
    threads = None if threads is None else v.as_int(threads, "--threads", 1, 1024)
    extra = {} if bins is None else {"bins": v.as_int(bins, "--bins", 1, 4096)}
    started = time.perf_counter()
    out_dir = check_outputs(out, overwrite)
    cfg = ReproductionConfig.make(quick=quick, seed=seed, threads=threads, **extra)
    verbose = progress_wanted()
    say = (lambda line: click.echo(f"  {line}", err=True)) if verbose else None
    rep = reproduce_figure4(cfg, progress=say)
    written = write_reproduction(rep, out_dir, overwrite=overwrite)
    total = time.perf_counter() - started
    click.echo(f"refsync reproduce: wrote {len(written)} files to {out_dir} in {total:.1f} s")
    for row in rep.claims():
        click.echo(f"  {row['verdict'].split(':')[0]:8s} {row['claim']}: {row['refsync']}")
    click.echo(f"  report: {written['report.md']}")
