"""refsync sweep-plot: f against eps from a sweep store, one line per plant and size."""
from pathlib import Path

import click

from .. import validation as v
from ..results.io import check_overwrite

PLOT_SUFFIXES = (".png", ".pdf", ".svg")


@click.command("sweep-plot")
@click.option("--store", required=True, metavar="DIR", help="Store folder of refsync sweep.")
@click.option("--out", required=True, metavar="FILE.png", help="Figure (.png, .pdf or .svg).")
@click.option("--clock", default=None, metavar="NAME", help="Draw only this clock (default all).")
@click.option("--overwrite", is_flag=True, help="Replace an existing --out file.")
def command(store, out, clock, overwrite):
    """Draw f against eps with the 95 % confidence bands of every (plant, cases) line of a
    sweep store (points still missing are left out and counted in the title)."""
    from ..plots.io import save_figure
    from ..plots.sweep import plot_sweep
    from ..sweeps import load_sweep
    out = Path(out)
    if out.suffix.lower() not in PLOT_SUFFIXES:
        v.fail("--out", str(out), "a file name ending in " + ", ".join(PLOT_SUFFIXES),
               "of an unknown format")
    if not out.parent.is_dir():
        v.fail("--out", str(out), "a file in an existing folder", "in a missing folder")
    check_overwrite(out, overwrite, "--out")
    result = load_sweep(store)
    if clock is not None:
        v.choice(clock, "--clock", sorted(set(result.tasks["clock"])))
    if not result.tasks["complete"].any():
        v.fail("--store", str(store), "a store with at least one complete grid point",
               "without complete results")
    save_figure(plot_sweep(result, clock=clock), out)
    done = int(result.tasks["complete"].sum())
    click.echo(f"refsync sweep-plot: {done} of {len(result.tasks)} grid points; wrote {out}")
