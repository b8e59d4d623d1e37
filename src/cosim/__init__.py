"""auv-cosim's generic FMI 2.0 co-simulation master and command line."""

from .api import run_scenario, simulate
from .errors import CosimError, InputError, SimulationError
from .master import Master, Result

__version__ = "0.1.0"
__all__ = [
    "CosimError", "InputError", "Master", "Result", "SimulationError", "run_scenario",
    "simulate", "__version__",
]
