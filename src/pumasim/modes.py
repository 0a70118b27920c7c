"""The control modes: one table that every part of pumasim reads.

Each :class:`Mode` says what a mode is: its stable ``id`` (the code in recordings and the order
of the original's gains files: append-only), what its goal is, which gains it takes, how its
setpoints are planned, which law family the compiled loop runs with which flags, and its law in
one line. The simulator, ``simulate_batch``, the compiled loop's flags, the prompt, the view,
``pumasim run --help`` and docs/simulator.md read it; adding a mode is one entry here plus its
law (a new law family in ``_simkernels.control`` only when no existing one fits).

>>> MODES["goto"].goal, MODES["goto"].gains, MODES["goto"].decoupled
('op', 'task', True)
>>> [m.name for m in MODES.values() if m.goal == "optional"]
['proj1']
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Mode", "MODES", "NAMES", "by_id", "law_flags", "gain_size", "LAW_FLAGS"]

# the compiled law's flags (the layout of law_flags(); _simkernels.control reads them)
LAW_FLAGS = ("family", "decoupled", "gravity", "saturate", "feedforward", "obstacles", "line",
             "float_after_end")
FAMILY = {"zero": 0, "gravity": 1, "joint": 2, "op": 3}
GOALS = ("joint", "op", "none", "optional")


@dataclass(frozen=True)
class Mode:
    """One control mode.

    ``goal``: "joint" (n angles), "op" (m op-space values), "none", or "optional" (a joint
    goal that has a default). ``gains``: "joint" (one kp/kv per joint) or "task" (per task
    coordinate). ``plan``: the setpoint builder (sim.py's ``_PLANS``). ``family`` and the flags
    select the compiled law. ``uses_start``: the setpoints depend on the state the mode is
    entered in (so a batch of runs needs one initial state)."""
    name: str
    id: int
    goal: str
    gains: str
    plan: str
    family: str
    help: str
    decoupled: bool = False
    gravity: bool = True
    saturate: bool = False
    feedforward: bool = False
    obstacles: bool = False
    line: bool = False
    float_after_end: bool = False
    uses_start: bool = False
    course: bool = False

    @property
    def needs(self):
        """What the compiled law computes besides x, J and G."""
        out = set()
        if self.decoupled:
            out |= {"A", "B"} | ({"Lambda", "mu", "p"} if self.family == "op" else set())
        return frozenset(out)

    def usage(self, robot=None):
        """The goal as a user types it ("njmove q1 .. qn", "goto x y alpha")."""
        if self.goal == "none":
            return self.name
        if robot is None:
            names = ["q..."] if self.goal in ("joint", "optional") else ["x..."]
        elif self.goal in ("joint", "optional"):
            names = [f"q{i + 1}" for i in range(robot.dof)]
        else:
            names = list(robot.x_names)
        args = " ".join(names)
        return f"{self.name} [{args}]" if self.goal == "optional" else f"{self.name} {args}"


def _table():
    J, O = "joint", "task"
    rows = [
        Mode("nocontrol", 0, "none", J, "hold_joint", "zero", "tau = 0: the arm falls"),
        Mode("float", 1, "none", J, "hold_joint", "gravity",
             "tau = G: gravity compensated, the arm floats"),
        Mode("open", 2, "none", J, "hold_joint", "gravity",
             "as float (placeholder of the original)"),
        Mode("njhold", 3, "none", J, "hold_joint", "joint",
             "hold q at entry: tau = -kp e - kv dq (no gravity compensation)",
             gravity=False, uses_start=True),
        Mode("jhold", 4, "none", J, "hold_joint", "joint",
             "hold q at entry, decoupled: tau = A(-kp e - kv dq) + B + G", decoupled=True,
             uses_start=True),
        Mode("njmove", 5, "joint", J, "joint_goal", "joint",
             "step to qd: tau = -kp e - kv dq + G"),
        Mode("jmove", 6, "joint", J, "joint_goal", "joint",
             "step to qd, decoupled: tau = A(-kp e - kv dq) + B + G", decoupled=True),
        Mode("njgoto", 7, "joint", J, "joint_goal_clamped", "joint",
             "to qd at velocity <= dqmax: tau = -kv (dq - v) + G", saturate=True),
        Mode("jgoto", 8, "joint", J, "joint_goal_clamped", "joint",
             "to qd at velocity <= dqmax, decoupled", saturate=True, decoupled=True),
        Mode("njtrack", 9, "joint", J, "joint_spline", "joint",
             "cubic spline to qd (duration from dqmax, ddqmax), PD + feed-forward + G",
             feedforward=True, uses_start=True),
        Mode("jtrack", 10, "joint", J, "joint_spline", "joint",
             "cubic spline to qd, decoupled", feedforward=True, decoupled=True,
             uses_start=True),
        Mode("nxtrack", 11, "op", J, "ik_spline", "joint",
             "inverse kinematics of the goal pose, then njtrack", feedforward=True,
             uses_start=True),
        Mode("xtrack", 12, "op", J, "ik_spline", "joint",
             "inverse kinematics of the goal pose, then jtrack", feedforward=True,
             decoupled=True, uses_start=True),
        Mode("nhold", 13, "none", O, "hold_op", "op", "hold x at entry: tau = J^T F' + G",
             saturate=True, uses_start=True),
        Mode("hold", 14, "none", O, "hold_op", "op",
             "hold x at entry, op-space decoupled: tau = J^T (Lambda F' + mu + p)",
             saturate=True, decoupled=True, uses_start=True),
        Mode("ngoto", 15, "op", O, "op_goal", "op",
             "to xd at op-space speed <= dxmax, wmax: tau = J^T F' + G", saturate=True),
        Mode("goto", 16, "op", O, "op_goal", "op",
             "to xd, op-space decoupled (damped near singularities)", saturate=True,
             decoupled=True),
        Mode("ntrack", 17, "op", O, "op_spline", "op",
             "op-space cubic spline to xd: tau = J^T F + G", uses_start=True),
        Mode("track", 18, "op", O, "op_spline", "op",
             "op-space cubic spline to xd, decoupled", feedforward=True, decoupled=True,
             uses_start=True),
        Mode("pfmove", 19, "op", O, "op_goal", "op",
             "goto with potential-field repulsion from the obstacles", saturate=True,
             obstacles=True, decoupled=True),
        Mode("line", 20, "none", O, "hold_op", "op",
             "tip to the nearest point of the line, free along it", line=True,
             decoupled=True, uses_start=True),
        Mode("proj1", 21, "optional", J, "course_start", "joint",
             "course: joint cubic spline to the circle start, PD + G, float after",
             float_after_end=True, uses_start=True, course=True),
        Mode("proj2", 22, "none", O, "circle", "op",
             "course: circle at 2 pi / 5 rad/s, tau = J^T F + G (kp 5000 4500 180)",
             course=True),
        Mode("proj3", 23, "none", O, "circle", "op",
             "course: three circle revolutions with parabolic blends (tf 20 s, tb 5 s)",
             course=True),
    ]
    table = {m.name: m for m in rows}
    assert [m.id for m in rows] == list(range(len(rows))), "ids are the table's order"
    for m in rows:
        assert m.goal in GOALS and m.gains in (J, O) and m.family in FAMILY, m
    return table


MODES = _table()
NAMES = tuple(MODES)          # in id order: the order of gains files and recording codes


def by_id(code):
    return MODES[NAMES[code]]


def law_flags(mode):
    """The compiled law's selector for ``mode`` (a name or a Mode): int64 flags in the
    order of :data:`LAW_FLAGS`."""
    m = MODES[mode] if isinstance(mode, str) else mode
    return np.array([FAMILY[m.family], m.decoupled, m.gravity, m.saturate, m.feedforward,
                     m.obstacles, m.line, m.float_after_end], np.int64)


def gain_size(mode, robot):
    """Number of kp (and kv) values of ``mode`` on ``robot``."""
    m = MODES[mode] if isinstance(mode, str) else mode
    return robot.m_task if m.gains == "task" else robot.dof


def markdown():
    """The mode table as docs/simulator.md shows it (a test keeps the two equal)."""
    rows = ["| id | mode | goal | gains | law |", "|---|---|---|---|---|"]
    for m in MODES.values():
        rows.append(f"| {m.id} | `{m.name}` | {m.goal} | {m.gains} | {m.help} |")
    return "\n".join(rows) + "\n"
