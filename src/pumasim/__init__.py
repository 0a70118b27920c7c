"""pumasim: the Stanford Puma Simulator, re-created in Python.

>>> import pumasim
>>> r = pumasim.robot("puma3")
>>> r.dof
3
"""
__version__ = "0.1.0"

from .model import ModelError, available_models  # noqa: E402
from .robot import InputError, Robot, robot  # noqa: E402
from .recording import Recording, load_recording  # noqa: E402
from .sim import MODES, SimulationError, Simulator, simulate_batch  # noqa: E402
from . import trajectory  # noqa: E402

__all__ = ["robot", "Robot", "InputError", "ModelError", "available_models", "Simulator",
           "SimulationError", "simulate_batch", "MODES", "Recording", "load_recording",
           "trajectory", "__version__"]
