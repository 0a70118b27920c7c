import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# every call into the compiled servo loop checked against its compiled signature
# (pumasim.servostate.run_loop calls the loop's entry point, which trusts its argument types)
os.environ.setdefault("PUMASIM_CHECK_TYPES", "1")

# imported before collection: otherwise, collecting src/pumasim/robot.py's doctests first
# (`pytest src/pumasim/robot.py tests/...`), pytest's importlib mode imported a second copy
# of that module and set it as the package's attribute `robot`, hiding the pumasim.robot()
# function (and the second copy's classes are not the package's)
import pumasim  # noqa: E402,F401


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def sh():
    """A prompt (pumasim.shell.Shell) on a live puma3 at full speed; what it prints is
    collected in ``sh.lines`` (helpers.said reads it)."""
    from pumasim.live import LiveSim
    from pumasim.shell import Shell
    out = []
    s = Shell(LiveSim("puma3", speed="max"), out=out.append)
    s.lines = out
    yield s
    s.live.stop()
