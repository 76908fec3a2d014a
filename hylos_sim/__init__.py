"""hylos-sim: a MuJoCo closed-loop testbed for the posture and trajectory control of Hylos."""

from .errors import ConfigError, HylosError, SimulationError
from .scenario import Scenario, load_scenario
from .simulation import RunResult, Simulation

__version__ = "0.1.0"
__all__ = ["ConfigError", "HylosError", "RunResult", "Scenario", "Simulation", "SimulationError", "load_scenario", "__version__"]
