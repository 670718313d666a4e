"""refsync check-config: validate a plant file and show what it resolves to (docs/config.md)."""
import click

from .common import echo_json

SHOWN_CASES = 12  # cases listed one per line; a larger plant is summarized by key ranges


@click.command("check-config")
@click.argument("path", metavar="FILE.toml")
@click.option("--json", "as_json", is_flag=True, help="Print the report as a JSON object.")
def command(path, as_json):
    """Validate the plant file FILE.toml and print what it resolves to: the base preset, the
    values it sets and those taken from the base, every case, and its warnings. Exits 2 with
    a one-line error for an invalid file."""
    from ..model.config_report import config_report
    rep = config_report(path, source=f"check-config {path}")
    for w in rep["warnings"]:
        click.echo(f"refsync: warning: {w}", err=True)
    if as_json:
        echo_json(rep)
        return
    het = "identical cases" if rep["identical_cases"] else "heterogeneous cases"
    click.echo(f"refsync check-config {path}: valid")
    click.echo(f"  plant {rep['name']!r}, base preset {rep['base']!r}, N = {rep['n_cases']} "
               f"({het})")
    click.echo(f"  manifold: alpha = {rep['alpha']:.6g} 1/s, beta = {rep['beta']:.6g} bar/s")
    sz = rep["sizing"]
    if sz:
        click.echo(f"  sizing {sz['rule']}: grown from the base's {sz['n_ref']} cases, m scaled "
                   f"by {sz['m_scale']:.6g}")
    for table, keys in rep["set_in_file"].items():
        click.echo(f"  set in the file, {table}: {', '.join(keys)}")
    origin = ("derived from the [physical] table and Table 1" if rep["derived_from_physical"]
              else f"from the base {rep['base']!r}")
    click.echo(f"  {origin}: {', '.join(rep['from_base']) or '(nothing)'}")
    keys = list(rep["ranges"])
    if rep["n_cases"] <= SHOWN_CASES:
        click.echo("  case " + " ".join(f"{k:>11}" for k in keys))
        for i, c in enumerate(rep["cases"], start=1):
            click.echo(f"  {i:>4} " + " ".join(f"{c[k]:>11.5g}" for k in keys))
    else:
        click.echo(f"  {rep['n_cases']} cases; per key min .. max:")
        for k in keys:
            lo, hi = rep["ranges"][k]
            click.echo(f"    {k:>4}  {lo:.6g}" + ("" if lo == hi else f" .. {hi:.6g}"))
    click.echo("  units: a, c 1/s; b, e degC/s; d degC/(s bar); T_l, T_u degC; m bar/s")
