"""Options shared by the commands, and their conversion into API objects."""
from __future__ import annotations

import functools
import json
import sys

import click
import numpy as np

from .. import validation as v
from ..model.config import load_config
from ..model.presets import PRESETS, preset as get_preset
from ..noise.thickening import CLOCKS, METHODS, NoiseSpec


def plant_options(f):
    """--preset, --config, --cases."""
    @click.option("--preset", "preset_name", default=None, metavar="NAME",
                  help=f"Parameter set: {', '.join(sorted(PRESETS))}  [default: paper]")
    @click.option("--config", "config_path", default=None, metavar="FILE.toml",
                  help="Parameter set from a TOML file (see docs/config.md).")
    @click.option("--cases", "n_cases", default=None, metavar="N",
                  help="Number of display cases (copies of the first case; manifold sized "
                       "with the plant)  [default: the parameter set's]")
    @functools.wraps(f)
    def wrapper(*args, preset_name, config_path, n_cases, **kwargs):
        kwargs["plant"] = make_plant(preset_name, config_path, n_cases)
        return f(*args, **kwargs)
    return wrapper


def make_plant(preset_name, config_path, n_cases):
    if preset_name is not None and config_path is not None:
        v.fail("--config", config_path, "either --preset or --config, not both", "given with --preset")
    if config_path is not None:
        plant = load_plant_file(config_path, f"--config {config_path}")
        if n_cases is not None:
            n = v.as_int(n_cases, "--cases", 1, 100_000)
            if n != plant.n_cases:
                plant = plant.with_cases(n)
        return plant
    name = preset_name or "paper"
    v.choice(name, "--preset", sorted(PRESETS))
    n = None if n_cases is None else v.as_int(n_cases, "--cases", 1, 100_000)
    return get_preset(name, n)


def load_plant_file(path, source: str):
    """:func:`load_config`, its warnings (:class:`ConfigWarning`) printed as one line each,
    ``refsync: warning: ...``, on stderr."""
    import warnings
    from ..model.config import ConfigWarning
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConfigWarning)
        plant = load_config(path, source=source)
    for w in caught:
        if issubclass(w.category, ConfigWarning):
            click.echo(f"refsync: warning: {w.message}", err=True)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return plant


def _declare(options):
    """A decorator that declares the click ``options`` in the order given (top to bottom in
    --help)."""
    def decorate(f):
        for option in reversed(options):
            f = option(f)
        return f
    return decorate


def clock_options(clock_help: str = "What the hazard is integrated against"):
    """--clock, --method, --dt of the ensemble commands (prevalence, costs, design), declared
    once; the values are checked by :func:`make_noise`."""
    return _declare([
        click.option("--clock", default="distance", show_default=True, metavar="NAME",
                     help=f"{clock_help}: {', '.join(CLOCKS)}."),
        click.option("--method", default="exact", show_default=True, metavar="NAME",
                     help=f"{', '.join(METHODS)} (sampled needs --dt)."),
        click.option("--dt", default=None, metavar="S", help="Sampling step of --method sampled, s."),
    ])


def ensemble_options(*, n: str, t_end: str, per: str, burn_in_help: str, seed_help: str,
                     init_help: str):
    """--n, --t-end, --burn-in, --seed, --init of the ensemble commands, declared once with
    each command's defaults and wording; the values are checked by :func:`check_ensemble`."""
    return _declare([
        click.option("--n", "n", default=n, show_default=True, metavar="N",
                     help=f"Trajectories per {per}."),
        click.option("--t-end", default=t_end, show_default=True, metavar="S", help="Horizon, s."),
        click.option("--burn-in", default="0", show_default=True, metavar="S", help=burn_in_help),
        click.option("--seed", default="1", show_default=True, metavar="INT", help=seed_help),
        click.option("--init", default=None, metavar="T1,..,TN,P", help=init_help),
    ])


def threads_option(f):
    """--threads (kernel threads)."""
    return click.option("--threads", default=None, metavar="K",
                        help="Kernel threads (default all cores).")(f)


def check_ensemble(plant, n, t_end, burn_in, seed, threads, init):
    """The ensemble flags of prevalence, costs and design (--n, --t-end, --burn-in, --seed,
    --threads, --init) checked and converted: (n, t_end s, burn_in s, seed, threads or None,
    init as a list T_1..T_N, P or None)."""
    n = v.as_int(n, "--n", 1, 10_000_000)
    t_end = horizon(t_end)
    burn_in = v.in_range(burn_in, "--burn-in", 0.0, t_end, hi_open=True)
    seed = v.as_int(seed, "--seed", 0)
    threads = None if threads is None else v.as_int(threads, "--threads", 1, 1024)
    if init is not None:
        from ..simulation import validate_init
        init = v.float_list(init, "--init", plant.n_cases + 1)
        validate_init(plant, [init], source="--init")
    return n, t_end, burn_in, seed, threads, init


def noise_options(f):
    """--epsilon, --clock, --method, --dt."""
    @click.option("--epsilon", default="0", metavar="EPS",
                  help="Half-width of the thickened switching surfaces, degrees C; one value, "
                       "or one per case separated by commas (0: deterministic).")
    @click.option("--clock", default="distance", metavar="NAME",
                  help=f"What the hazard is integrated against: {', '.join(CLOCKS)}.")
    @click.option("--method", default="exact", metavar="NAME",
                  help=f"{', '.join(METHODS)}: event-driven exact simulation, or the paper's "
                       "sampled implementation (needs --dt).")
    @click.option("--dt", default=None, metavar="S", help="Sampling step of --method sampled, s.")
    @functools.wraps(f)
    def wrapper(*args, epsilon, clock, method, dt, **kwargs):
        kwargs["noise"] = make_noise(epsilon, clock, method, dt)
        return f(*args, **kwargs)
    return wrapper


def make_noise(epsilon, clock, method, dt) -> NoiseSpec:
    eps = v.float_list(epsilon, "--epsilon")
    for e in eps:
        v.in_range(e, "--epsilon", 0.0, None)
    v.choice(clock, "--clock", CLOCKS)
    v.choice(method, "--method", METHODS)
    if dt is not None:
        dt = v.in_range(dt, "--dt", 0.0, None, lo_open=True)
    if method == "sampled" and dt is None:
        v.fail("--dt", None, "a step > 0 s (required by --method sampled)", "missing")
    return NoiseSpec(epsilon=eps[0] if len(eps) == 1 else tuple(eps), clock=clock, method=method,
                     dt=dt)


def check_noise(noise: NoiseSpec, plant) -> NoiseSpec:
    """Validate eps against the plant's bands, naming the flag."""
    noise.eps_array(plant, source="--epsilon")
    return noise


def horizon(value, source="--t-end", lo=0.0) -> float:
    return v.in_range(value, source, lo, 1e15, lo_open=True)


def echo_json(obj) -> None:
    """Print strict JSON (NaN and infinities become null)."""
    from ..results.io import json_ready
    click.echo(json.dumps(json_ready(obj), indent=2, default=_default, allow_nan=False))


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def progress_wanted() -> bool:
    return sys.stderr.isatty()
