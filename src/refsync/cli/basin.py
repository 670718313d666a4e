"""refsync basin: which initial temperatures synchronize, and how fast."""
from pathlib import Path

import click

from .. import validation as v
from ..analysis.basin import basin
from ..results.io import atomic_path, check_overwrite, ensure_dir
from .common import echo_json, horizon, plant_options, progress_wanted


@click.command("basin")
@plant_options
@click.option("--pressure", default="0.068", metavar="P", help="Initial suction pressure, bar.")
@click.option("--grid", default="21", metavar="K", help="Grid points per temperature axis.")
@click.option("--horizon", "horizon_", default="1e5", metavar="S", help="Horizon, s.")
@click.option("--tol", default="1e-3", metavar="S", help="Opening lag that counts as synchronized, s.")
@click.option("--threads", default=None, metavar="K", help="Kernel threads (default all cores).")
@click.option("--out", required=True, metavar="DIR", help="Output folder (basin.png, basin.nc).")
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def command(plant, pressure, grid, horizon_, tol, threads, out, overwrite, as_json):
    """Simulate a grid of initial (T_1, T_2) at pressure P and report which synchronize
    within the horizon and how many periods they take (PNG and NetCDF)."""
    pressure = v.in_range(pressure, "--pressure", 0.0, None)
    grid = v.as_int(grid, "--grid", 2, 1000)
    horizon_ = horizon(horizon_, "--horizon")
    tol = v.in_range(tol, "--tol", 0.0, None, lo_open=True)
    from ..simulation import set_threads
    set_threads(threads, "--threads")
    threads = None
    if plant.n_cases < 2:
        v.fail("--cases", plant.n_cases, "at least 2 cases for a basin", "too few")
    out = ensure_dir(out)
    png, nc = Path(out) / "basin.png", Path(out) / "basin.nc"
    for p in (png, nc):
        check_overwrite(p, overwrite)
    res = basin(plant, pressure, grid=grid, horizon=horizon_, tol=tol, threads=threads,
                progress=progress_wanted())
    from ..plots.basin import plot_basin
    from ..plots.io import save_figure
    save_figure(plot_basin(res), png)
    with atomic_path(nc) as tmp:
        res.data.to_netcdf(tmp, engine="netcdf4")
    d = res.to_dict()
    d["files"] = [str(png), str(nc)]
    if as_json:
        echo_json(d)
    else:
        click.echo(f"basin of {d['preset']} at P = {d['pressure']:g} bar, {grid}x{grid} starts, "
                   f"horizon {d['horizon_s']:g} s: {100 * d['share_synchronized']:.1f} % synchronize"
                   + (f", median {d['median_periods_to_sync']:.0f} periods" if d['median_periods_to_sync']
                      is not None else ""))
        click.echo(f"  wrote {png} and {nc}")
