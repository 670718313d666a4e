"""refsync: stochastic analysis of synchronization in supermarket refrigeration systems.

The public API (see ``docs/api.md``)::

    import refsync
    plant = refsync.preset("paper")                 # a Plant (model parameters)
    orbit = refsync.find_orbit(plant)               # the synchronized periodic orbit
    run = refsync.simulate(plant, t_end=5000.0, init=[0, 2.5, 0.068])
    run.events                                       # pandas DataFrame, one row per switching
"""
# From the package itself, not importlib.metadata (25 to 40 ms of every command's start).
from ._version import __version__  # noqa: F401

from .errors import RefsyncError, InputError, ZenoError  # noqa: E402

# The rest of the API is imported on first use (PEP 562), so that ``import refsync`` and every
# ``refsync`` command (the CLI imports this package) do not pay for numba, pandas and scipy
# until they need them (docs/performance.md, "Cold start").
_LAZY = {
    "CaseParameters": "model.parameters", "Plant": "model.parameters",
    "preset": "model.presets", "PRESETS": "model.presets", "load_config": "model.config",
    "PhysicalParameters": "model.physical", "derive_coefficients": "model.physical",
    "NoiseSpec": "noise.thickening", "CLOCKS": "noise.thickening", "METHODS": "noise.thickening",
    "simulate": "simulation", "find_orbit": "analysis.orbit", "Remedy": "model.remedies",
}


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'refsync' has no attribute {name!r}")
    import importlib
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "__version__", "RefsyncError", "InputError", "ZenoError",
    "CaseParameters", "Plant", "preset", "PRESETS", "load_config",
    "PhysicalParameters", "derive_coefficients", "NoiseSpec", "CLOCKS", "METHODS",
    "simulate", "find_orbit", "Remedy",
]
