"""pumasim: the Stanford Puma Simulator, re-created in Python.

>>> import pumasim
>>> r = pumasim.robot("puma3")
>>> r.dof
3
"""
__version__ = "0.1.0"

from .model import Model, ModelError, available_models  # noqa: E402
from .robot import InputError, Robot, robot  # noqa: E402
from .recording import Recording, load_recording  # noqa: E402
from .sim import MODES, SimulationError, Simulator, simulate_batch  # noqa: E402
from . import trajectory  # noqa: E402


def view(target="puma3", **kw):
    """The live 3D view, inline in a Jupyter notebook: ``pumasim.view(sim)`` (a Simulator, a
    LiveSim or a robot name) runs the simulation in real time and returns the viewer, which
    the cell shows; ``.close()`` stops it. See :func:`pumasim.viewer.view`."""
    from .viewer import view as _view       # (viser is imported only when asked for)
    return _view(target, **kw)


__all__ = ["robot", "Robot", "Model", "InputError", "ModelError", "available_models", "view",
           "Simulator",
           "SimulationError", "simulate_batch", "MODES", "Recording", "load_recording",
           "trajectory", "__version__"]
