"""refsync: stochastic analysis of synchronization in supermarket refrigeration systems.

The public API (see ``docs/api.md``)::

    import refsync
    plant = refsync.preset("paper")                 # a Plant (model parameters)
    orbit = refsync.find_orbit(plant)               # the synchronized periodic orbit
    run = refsync.simulate(plant, t_end=5000.0, init=[0, 2.5, 0.068])
    run.events                                       # pandas DataFrame, one row per switching
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("refsync")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from .errors import RefsyncError, InputError, ZenoError  # noqa: E402
from .model.parameters import CaseParameters, Plant  # noqa: E402
from .model.presets import preset, PRESETS  # noqa: E402
from .model.config import load_config  # noqa: E402
from .model.physical import PhysicalParameters, derive_coefficients  # noqa: E402
from .noise.thickening import NoiseSpec, CLOCKS, METHODS  # noqa: E402
from .model.remedies import Remedy  # noqa: E402
from .simulation import simulate  # noqa: E402
from .analysis.orbit import find_orbit  # noqa: E402

__all__ = [
    "__version__", "RefsyncError", "InputError", "ZenoError",
    "CaseParameters", "Plant", "preset", "PRESETS", "load_config",
    "PhysicalParameters", "derive_coefficients", "NoiseSpec", "CLOCKS", "METHODS",
    "simulate", "find_orbit", "Remedy",
]
