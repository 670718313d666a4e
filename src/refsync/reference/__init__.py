"""Independent reference simulators, for cross-checks and as speed baselines."""
from .ivp import simulate_ivp

__all__ = ["simulate_ivp"]
