"""refsync simulate: event-driven simulation, deterministic or with switching noise."""
from pathlib import Path

import click

from .. import validation as v
from ..results.io import check_overwrite, ensure_dir
from ..simulation import simulate
from .common import check_noise, echo_json, horizon, noise_options, plant_options, progress_wanted


@click.command("simulate")
@plant_options
@noise_options
@click.option("--t-end", required=True, metavar="S", help="End of the horizon, s.")
@click.option("--init", default=None, metavar="T1,..,TN,P",
              help="Initial state (degrees C and bar); default: all cases at T_l, P = beta/alpha.")
@click.option("--valves", default=None, metavar="D1,..,DN",
              help="Initial valves, 0 or 1 each (default all closed).")
@click.option("--n", "n", default="1", metavar="N", help="Number of trajectories.")
@click.option("--seed", default="1", metavar="INT", help="Seed of the random streams.")
@click.option("--threads", default=None, metavar="K", help="Kernel threads (default all cores).")
@click.option("--sample-dt", default=None, metavar="S",
              help="Also record the state every S seconds (written as samples.nc).")
@click.option("--layout", default="auto", metavar="auto|wide|narrow",
              help="Event columns: wide = T_1..T_N at every event, narrow = the switching "
                   "case's T and P only (size O(events)); auto = wide up to 16 cases.")
@click.option("--out", required=True, metavar="DIR", help="Output folder.")
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def command(plant, noise, t_end, init, valves, n, seed, threads, sample_dt, layout, out, overwrite,
            as_json):
    """Simulate trajectories and write OUT/events.parquet (one row per switching) and, with
    --sample-dt, OUT/samples.nc."""
    noise = check_noise(noise, plant)
    t_end = horizon(t_end)
    n = v.as_int(n, "--n", 1, 10_000_000)
    seed = v.as_int(seed, "--seed", 0)
    from ..simulation import set_threads
    set_threads(threads, "--threads")
    threads = None
    sample_dt = None if sample_dt is None else v.in_range(sample_dt, "--sample-dt", 0.0, None,
                                                          lo_open=True)
    N = plant.n_cases
    from ..results.events import resolve_layout
    layout = resolve_layout(layout, N, "--layout",
                            rack=getattr(plant, "compressor", None) is not None)
    if init is None:
        init = [plant.cases[i].T_l for i in range(N)] + [plant.beta / plant.alpha]
    else:
        init = v.float_list(init, "--init", N + 1)
    from ..simulation import validate_init
    validate_init(plant, [init], valves, source="--init", valves_source="--valves")
    # Every input is checked before the output folder is created.
    out = ensure_dir(out)
    events_path = Path(out) / "events.parquet"
    samples_path = Path(out) / "samples.nc"
    check_overwrite(events_path, overwrite)
    if sample_dt is not None:
        check_overwrite(samples_path, overwrite)
    result = simulate(plant, t_end, [init], valves=valves, noise=noise, n=n, seed=seed,
                      threads=threads, sample_dt=sample_dt, progress=progress_wanted(),
                      layout=layout)
    result.to_parquet(events_path)
    if sample_dt is not None:
        result.samples_to_netcdf(samples_path)
    if as_json:
        echo_json({"events": result.n_events, "trajectories": result.n_trajectories,
                   "layout": layout,
                   "kernel_seconds": result.kernel_seconds, "files": [str(events_path)] +
                   ([str(samples_path)] if sample_dt is not None else []),
                   "provenance": result.provenance})
    else:
        click.echo(result.summary())
        click.echo(f"  wrote {events_path}" + (f" and {samples_path}" if sample_dt else ""))
