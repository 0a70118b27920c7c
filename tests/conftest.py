import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# every call into the compiled servo loop checked against its compiled signature
# (pumasim.servostate.run_loop calls the loop's entry point, which trusts its argument types)
os.environ.setdefault("PUMASIM_CHECK_TYPES", "1")


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)
