"""Example user control laws for pumasim (the Python counterpart of the original's
libcontrolDLL.so). Load with ``sim.load_controller("examples/my_laws.py")``,
``pumasim run proj2 --controller examples/my_laws.py`` or, in the shell,
``controller load examples/my_laws.py``.

A function named after a mode replaces its law; a new name adds a mode; ``init_<mode>`` runs
when the mode is entered. ``state`` carries t, q, dq, the goals (qd, dqd, ddqd, xd, dxd,
ddxd), kp, kv, the limits and, computed on first use, x, dx, J, A, B, G, Lambda, mu, p.
All in SI units and radians; return the joint torques (n,).

Laws that numba can compile (plain NumPy and math on the state's arrays, like proj2 here)
run inside the compiled servo loop, at the built-in laws' speed; the others (wiggle keeps
its starting q in the ``state.data`` dict) run in Python, and loading says so in one line.
"""
import numpy as np


def proj2(state):
    """The course's proj2 law written out: op-space PD on the circle, gravity compensated."""
    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd)
    return state.J.T @ F + state.G


def init_wiggle(state):
    state.data["q0"] = state.q.copy()          # remembered for the mode's lifetime


def wiggle(state):
    """A new mode: joint 1 swings +-0.2 rad at 0.5 Hz about where the mode started, the other
    joints hold (PD + gravity)."""
    qd = state.data["q0"].copy()
    qd[0] += 0.2 * np.sin(np.pi * state.mode_time)
    return -400.0 * (state.q - qd) - 40.0 * state.dq + state.G
