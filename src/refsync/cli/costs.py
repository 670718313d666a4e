"""refsync costs: compressor starts, stage changes, suction pressure, valve cycles and food
temperatures against eps, with 95 % intervals (refsync.analysis.costs)."""
import click

from .. import validation as v
from ..analysis.costs import costs_curve
from ..analysis.prevalence import CI_METHODS, validate_epsilons
from .common import (check_ensemble, clock_options, echo_json, ensemble_options, make_noise,
                     plant_options, threads_option)


@click.command("costs")
@plant_options
@click.option("--epsilon", default="0,0.1", show_default=True, metavar="E1,E2,..",
              help="Increasing list of noise half-widths, degrees C, each in [0, half the band).")
@clock_options()
@ensemble_options(n="10", t_end="1e5", per="eps",
                  burn_in_help="Count only events and time in [S, t_end].",
                  seed_help="Seed; the same streams at every eps (common random numbers).",
                  init_help="Initial state (degrees C, bar); default the synchronized start: "
                            "every case at T_l, P the orbit's cut-out pressure (no rack) or "
                            "p_off (rack).")
@click.option("--ci", "ci_method", default="t", show_default=True, metavar="NAME",
              help="Confidence interval across trajectories: t (Student-t) or bca (bootstrap).")
@threads_option
@click.option("--json", "as_json", is_flag=True,
              help="Print a JSON list, one object per eps (keys in docs/compressor.md).")
def command(plant, epsilon, clock, method, dt, n, t_end, burn_in, seed, init, ci_method, threads,
            as_json):
    """Costs of the plant per eps: compressor starts and stage changes per day, running
    stages, suction pressure mean / 99th percentile / maximum, valve cycles per hour, case
    temperatures (mean, share of time above T_u, maximum), as ensemble means with 95 %
    intervals across trajectories."""
    dt = make_noise("0", clock, method, dt).dt
    v.choice(ci_method, "--ci", CI_METHODS)
    eps = validate_epsilons(epsilon, plant, "--epsilon")
    n, t_end, burn_in, seed, threads, init = check_ensemble(plant, n, t_end, burn_in, seed,
                                                            threads, init)
    results = costs_curve(plant, eps, clock=clock, n=n, t_end=t_end, seed=seed, init=init,
                          burn_in=burn_in, threads=threads, method=method, dt=dt,
                          ci_method=ci_method, source="--epsilon")
    if as_json:
        echo_json([r.to_dict() for r in results])
        return
    _table(results)


ROWS = [("starts_per_day", "compressor starts / day", "{:.1f}"),
        ("stage_changes_per_day", "stage changes / day", "{:.1f}"),
        ("mean_stages", "mean running stages", "{:.3f}"),
        ("pressure_mean_bar", "P mean, bar", "{:.4f}"),
        ("pressure_p99_bar", "P 99th percentile, bar", "{:.4f}"),
        ("pressure_max_bar", "P max, bar", "{:.4f}"),
        ("valve_cycles_per_hour", "valve cycles / h per case", "{:.3f}"),
        ("temperature_mean_c", "T mean, degC", "{:.4f}"),
        ("share_above_t_u", "share of time above T_u", "{:.5f}"),
        ("temperature_max_c", "T max, degC", "{:.4f}"),
        ("chi", "synchrony chi", "{:.4f}"),
        ("share_all_open", "share of time all open", "{:.5f}")]


def _table(results):
    r0 = results[0]
    click.echo(f"refsync costs: {r0.preset} ({'rack' if r0.has_rack else 'fixed capacity'}), "
               f"clock {r0.clock}, n = {r0.n}, window [{r0.burn_in:g}, {r0.t_end:g}] s, "
               f"seed {r0.seed}; mean [95% CI]")
    for r in results:
        eps = r.epsilon if isinstance(r.epsilon, float) else max(r.epsilon)
        click.echo(f"  eps = {eps:g}")
        for key, label, fmt in ROWS:
            m = r.summary.get(key)
            if m is None or m != m:
                continue
            lo, hi = r.summary[f"{key}_ci_low"], r.summary[f"{key}_ci_high"]
            ci = "" if lo != lo else f"  [{fmt.format(lo)}, {fmt.format(hi)}]"
            click.echo(f"    {label:<28} {fmt.format(m)}{ci}")
