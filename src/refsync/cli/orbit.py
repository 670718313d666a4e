"""refsync orbit: the synchronized periodic orbit and its stability."""
import click

from ..analysis.orbit import find_orbit
from .common import echo_json, plant_options


@click.command("orbit")
@plant_options
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def command(plant, as_json):
    """Find the synchronized (T, l)-periodic orbit: period, cut-out state, jumps per period,
    the per-period multiplier of a small offset between the cases, and stability."""
    orbit = find_orbit(plant)
    if as_json:
        echo_json(orbit.to_dict())
    else:
        click.echo(orbit.summary())
