"""The servo loop's parts as run_ticks takes them: first-class functions looked up once, and
its records handed to them by pointer (pumasim._simkernels._ref / _deref)."""
import numpy as np
from numba import njit

from pumasim import servostate
from pumasim._simkernels import _deref, _ref
from pumasim.sim import Simulator


@njit(cache=False)
def _read(p):
    v = _deref(p)
    return v[0] + (10.0 if v[1] else 0.0) + v[2][2]


@njit(cache=False)
def _through_pointer(x, flag, a):
    return _read(_ref((x, flag, a)))


def test_a_record_survives_the_pointer_with_a_boolean_member():
    """A boolean is one byte in memory and one bit as a value: the pointer holds the data
    form (a record with a boolean member did not compile before). In a function with
    reference counts (these two), the array member comes back as a new reference: it was
    released once too often and corrupted the heap."""
    a = np.array([1.0, 2.0, 4.0])
    assert _through_pointer(0.5, True, a) == 14.5
    assert _through_pointer(0.5, False, a) == 4.5


def test_the_loop_looks_its_parts_up_once():
    """The parts' addresses are found once per tuple of parts (numba looked each up twice a
    call, doubling the cost of a step), and a step still equals a run of one tick."""
    sim = Simulator("puma3")
    sim.set_mode("proj2")
    sim.run(0.01)
    fns = servostate.loop_functions(None, sim.closed_form())
    got = servostate._PARTS[fns]
    assert [p.fn for p in got] == list(fns) and all(p.address > 0 for p in got)
    q0, dq0, t0 = sim.q.copy(), sim.dq.copy(), sim.t
    a = sim.step()
    assert servostate._PARTS[fns] is got
    other = Simulator("puma3")
    other.set_mode("proj2")
    other.run(0.01)
    b = other.run(other.dt)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)
    assert not np.array_equal(sim.q, q0) or not np.array_equal(sim.dq, dq0) or sim.t > t0
