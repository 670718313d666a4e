"""refsync bench: events per second of the ensemble kernel, compile time apart."""
import click

from .. import validation as v
from ..benchmarking import run_bench
from .common import check_noise, echo_json, horizon, noise_options, plant_options


@click.command("bench")
@plant_options
@noise_options
@click.option("--n", "n", default="100", metavar="N", help="Number of trajectories.")
@click.option("--t-end", default="1e6", metavar="S", help="Horizon, s.")
@click.option("--threads", default="1", metavar="K",
              help="Kernel threads: 1 measures the single-thread rate (the other commands "
                   "use all cores by default).")
@click.option("--seed", default="1", metavar="INT", help="Seed of the random streams.")
@click.option("--record/--no-record", default=False,
              help="Record the event table too (else count events only).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def command(plant, noise, n, t_end, threads, seed, record, as_json):
    """Time the kernel on n trajectories over [0, t_end]: events, seconds (compile
    excluded), events_per_second, compile_seconds."""
    noise = check_noise(noise, plant)
    n = v.as_int(n, "--n", 1, 10_000_000)
    t_end = horizon(t_end)
    threads = v.as_int(threads, "--threads", 1, 1024)
    seed = v.as_int(seed, "--seed", 0)
    res = run_bench(plant, noise, n=n, t_end=t_end, threads=threads, seed=seed, record=record)
    if as_json:
        echo_json(res)
    else:
        click.echo(f"{res['events']} events in {res['seconds']:.4f} s: "
                   f"{res['events_per_second']:.4g} events/s on {threads} thread(s) "
                   f"(compile {res['compile_seconds']:.2f} s)")
