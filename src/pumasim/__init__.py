"""pumasim: the Stanford Puma Simulator, re-created in Python.

>>> import pumasim
>>> r = pumasim.robot("puma3")
>>> r.dof
3
"""
__version__ = "0.1.0"

from .model import ModelError, available_models  # noqa: E402
from .robot import InputError, Robot, robot  # noqa: E402

__all__ = ["robot", "Robot", "InputError", "ModelError", "available_models", "__version__"]
