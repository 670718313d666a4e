"""Result objects (labelled data with provenance) and their file formats."""
from .simulation_result import SimulationResult  # noqa: F401
