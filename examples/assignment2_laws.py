"""Assignment 2, part C, as a student writes it: the control laws of proj1, proj2 and proj3
(the Python counterpart of the course's control.cpp). Grade them with

    pumasim grade examples/assignment2_laws.py

``state`` is the servo state (docs/simulator.md, "User controllers"): q, dq, the goals of the
mode's plan (qd, dqd for proj1; xd, dxd for proj2), kp, kv, and x, dx, J, G on demand.
"""
import math

import numpy as np

CENTRE, RADIUS = np.array([0.6, 0.35]), 0.2        # the course's circle (m)
TF, TB = 20.0, 5.0                                  # proj3: three turns, parabolic blends
ACC = 2 * math.pi / 25                              # |angle acceleration| (rad/s^2)


def proj1(state):
    """Joint-space PD along the cubic spline to the circle start, gravity compensated."""
    return -state.kp * (state.q - state.qd) - state.kv * (state.dq - state.dqd) + state.G


def proj2(state):
    """Op-space PD on the circle (the plan's setpoint), gravity compensated: tau = J^T F + G."""
    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd)
    return state.J.T @ F + state.G


def proj3(state):
    """The same law on the student's own setpoint: three turns on the circle with parabolic
    blends of ACC for TB seconds, cruise, blend down, done in TF (the seed report's
    equations (1) to (6))."""
    t = state.mode_time
    w = ACC * TB                                    # cruise rate (2 pi / 5 rad/s)
    if t < TB:
        th, dth = 0.5 * ACC * t ** 2, ACC * t
    elif t < TF - TB:
        th, dth = 0.5 * ACC * TB ** 2 + w * (t - TB), w
    elif t < TF:
        th, dth = 6 * math.pi - 0.5 * ACC * (TF - t) ** 2, ACC * (TF - t)
    else:
        th, dth = 6 * math.pi, 0.0
    c, s = math.cos(th), math.sin(th)
    xd = np.array([CENTRE[0] + RADIUS * c, CENTRE[1] + RADIUS * s, 0.0])
    dxd = np.array([-RADIUS * dth * s, RADIUS * dth * c, 0.0])
    F = -state.kp * (state.x - xd) - state.kv * (state.dx - dxd)
    return state.J.T @ F + state.G
