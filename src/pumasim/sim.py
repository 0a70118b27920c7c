"""The simulator: the servo loop of the original PumaSim with every control mode.

>>> import pumasim
>>> sim = pumasim.Simulator("puma3")
>>> sim.set_mode("njmove", 0.1, 0.2, 0.3)
>>> rec = sim.run(2.0)
>>> bool(abs(rec.q[-1] - [0.1, 0.2, 0.3]).max() < 0.05)
True

Goals are SI / radians here (degrees only at the shell and CLI). See docs/simulator.md for
the laws, the physics and the behaviour near singularities.
"""
from __future__ import annotations

import contextlib
import importlib.util
import dataclasses
import hashlib
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from importlib import resources
from pathlib import Path

import numpy as np

from . import _simkernels as sk
from . import orientation as ori
from .modes import MODES as MODE_TABLE, NAMES, gain_size, law_flags
from .servostate import (DATA_SIZE, FAIL_RAISED, FAILURES, LawCompileError,
                         PythonLawLayout, announce_loop, compile_law, fill_state,
                         loop_functions, prepare_loop, python_tick, run_loop)
from .settings import Settings, check_gains, setting_property, validate
from .recording import (RECORD_FIELDS, RECORD_LAYOUT, Recording, SaveError, is_number,
                        row_width)
from .ik import UnreachableError
from .robot import InputError, Robot, check_vec, robot as get_robot
from .checks import VALUE_MAX, InputTypeError, as_float, short_repr as _short, unwrap_scalar
from .trajectory import LSPB, TIME_MAX, Circle, ConstantRate, Cubic, min_duration
from ._signals import first_call_safe, signals_held

__all__ = ["Simulator", "SimulationError", "MODES", "simulate_batch", "ServoState",
           "default_gains", "CIRCLE"]

MODES = NAMES                  # built-in mode names, in id order (pumasim.modes.MODES)
# views of the mode table, kept for the modules that read them
OP_MODES = frozenset(m.name for m in MODE_TABLE.values() if m.gains == "task")
X_GOAL = frozenset(m.name for m in MODE_TABLE.values() if m.goal == "op" or m.gains == "task")
NO_GOAL = frozenset(m.name for m in MODE_TABLE.values() if m.goal == "none")
MODE_HELP = {m.name: m.help for m in MODE_TABLE.values()}

# the course's circle (PUMASIM.md, seed report): centre, radius, start angle, alpha
CIRCLE = {"centre": (0.6, 0.35), "radius": 0.2, "start_angle": 0.0, "alpha": 0.0,
          "rate": 2 * math.pi / 5, "revolutions_proj3": 3, "amax_proj3": 2 * math.pi / 25,
          "tf_proj3": 20.0}


def goal_angles(robot, mode):
    """Which goal values of ``mode`` are angles (converted when a user types degrees): all of
    a joint-space goal; the orientation angles of an op-space goal (none for a quaternion)."""
    r = robot if isinstance(robot, Robot) else get_robot(robot)
    if mode in X_GOAL:
        if r.model.opspace == "position_quaternion" and r.orientation == "quaternion":
            return np.zeros(r.m, bool)
        return np.arange(r.m) >= len(r.model.position_axes)
    return np.ones(r.dof, bool)


def x_text(robot, x, deg=False, digits=4):
    """Op-space coordinates x of ``robot`` for a message: "x 0.3000 m, y 0.2000 m, alpha
    1.2000 rad": positions in m, angles in rad (``deg``: in degrees), a quaternion's
    components without a unit."""
    r = robot if isinstance(robot, Robot) else get_robot(robot)
    mask = goal_angles(r, "goto")
    k = len(r.model.position_axes)
    parts = []
    for i, (name, v, ang) in enumerate(zip(r.x_names, np.asarray(x, float), mask)):
        unit = (" deg" if deg else " rad") if ang else " m" if i < k else ""
        parts.append(f"{name} {math.degrees(v) if ang and deg else v:.{digits}f}{unit}")
    return ", ".join(parts)


GOAL_MAX = 1e3          # |goal value| accepted (rad or m): beyond is a typo, not a goal


def split_elbow(robot, mode, args):
    """(goal words, elbow) of a mode command as typed (the prompt, ``pumasim run``): an IK
    mode's last word may name its branch (a name of pumasim.ik.branch_names, a part of one,
    or its number); the elbow is None when not given."""
    from .ik import branch_names
    m = MODE_TABLE.get(mode)
    r = robot if isinstance(robot, Robot) else get_robot(robot)
    if m is None or m.plan not in _ELBOW_PLANS or not args or \
            (is_number(args[-1]) and len(args) != r.m + 1):
        return list(args), None
    text, names = args[-1], branch_names(r)
    if is_number(text):
        v = float(text)
        if not math.isfinite(v) or v != int(v) or not 0 <= v < len(names):
            raise InputError(f"ELBOW number must be an integer 0..{len(names) - 1} "
                             f"({', '.join(f'{i} {n}' for i, n in enumerate(names))}), "
                             f"got {text!r}")
        return list(args[:-1]), names[int(v)]
    parts = {p for n in names for p in n.split("-")}
    if text not in names and text not in parts:
        raise InputError(f"ELBOW must be one of {', '.join(names)} (or its number), got "
                         f"{text!r}")
    return list(args[:-1]), text


def goal_from_user(robot, mode, values, deg):
    """Goal values as typed (degrees for angles when ``deg``) -> SI / radians."""
    g = check_vec("goal", list(values) or [0.0], max(1, len(values)), batch=False)[0][0]
    g = g.copy() if len(values) else np.zeros(0)
    if deg and len(g):
        mask = goal_angles(robot, mode)
        if len(mask) == len(g):
            g[mask] = np.radians(g[mask])
    return g


class LawInPythonWarning(UserWarning):
    """A user law numba could not compile runs in Python (slower); the message says why."""


class SimulationError(RuntimeError):
    """The run stopped (divergence); ``.recording`` holds everything up to that tick."""

    def __init__(self, msg, recording=None, tick=None):
        super().__init__(msg)
        self.recording = recording
        self.tick = tick


def _gains_data():
    return json.loads((resources.files("pumasim.data") / "gains.json").read_text())


def has_own_gains(robot_name):
    """Whether ``data/gains.json`` tunes gains for this robot (else: its default, kp 400 /
    kv 40 on every axis)."""
    return robot_name in _gains_data()


def default_gains(robot_name):
    """Per-mode default gains of a robot, from ``data/gains.json`` (kp 400 / kv 40 on every
    axis, the proj2/proj3 gains of the course)."""
    data = _gains_data()
    r = get_robot(robot_name)
    out = {}
    spec = data.get(robot_name, {})
    for mode in MODES:
        size = gain_size(mode, r) if mode in MODE_TABLE else r.dof
        g = spec.get(mode, data["default"])
        kp = np.broadcast_to(np.asarray(g["kp"], float), (size,)).copy()
        kv = np.broadcast_to(np.asarray(g["kv"], float), (size,)).copy()
        out[mode] = (kp, kv)
    return out


class _RoutedDict(dict):
    """A dict whose setdefault and |= go through its own __setitem__ and update (dict's
    own go around them)."""

    def setdefault(self, k, v=None):
        if k not in self:
            self[k] = v
        return self[k]

    def __ior__(self, other):
        self.update(other)
        return self


class LawData(_RoutedDict):
    """A Python law's ``state.data``: a dict that also keeps which keys were written since
    ``written`` was cleared (so that what ``init_<mode>`` wrote reaches a compiled law)."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.written = set(self)

    def __setitem__(self, k, v):
        super().__setitem__(k, v)
        self.written.add(k)

    def update(self, *args, **kw):
        new = dict(*args, **kw)
        super().update(new)
        self.written.update(new)

    def __reduce__(self):                   # (pickles as a dict would)
        return LawData, (dict(self),)


class GainTable(_RoutedDict):
    """``sim.gains``: {mode: (kp, kv)}, each pair checked as it is set (:func:`check_gains`:
    one value or one per axis, finite, in [0, GAIN_MAX]; a built-in mode's size, else one a
    joint) and kept as two float arrays (size,); a refusal names the mode and changes
    nothing. Arrays edited in place are checked again by set_mode and run."""

    def __init__(self, robot, items=()):
        super().__init__()
        self.robot = robot
        self.update(items)

    def _checked(self, mode, pair):
        if not isinstance(mode, str):
            raise InputError(f"sim.gains takes mode names as keys, got {mode!r}")
        try:
            kp, kv = pair
        except (TypeError, ValueError):
            raise InputError(f"sim.gains[{mode!r}] must be a pair (kp, kv), got "
                             f"{pair!r}") from None
        r = self.robot
        size = gain_size(mode, r) if mode in MODE_TABLE else r.dof
        return check_gains("kp", kp, size, mode), check_gains("kv", kv, size, mode)

    def __setitem__(self, mode, pair):
        super().__setitem__(mode, self._checked(mode, pair))

    def update(self, *args, **kw):
        new = dict(*args, **kw)
        checked = {m: self._checked(m, p) for m, p in new.items()}     # (all, then any)
        super().update(checked)

    def copy(self):
        return GainTable(self.robot, self)

    def of(self, mode):
        """The pair mode ``mode`` runs with: its own, else data/gains.json's default (kp
        400 / kv 40 on every axis: a law of the user's own that was given none)."""
        if mode in self:
            return self[mode]
        d = _gains_data()["default"]
        return self._checked(mode, (d["kp"], d["kv"]))

    def __reduce__(self):
        return GainTable, (self.robot, dict(self))


def save_gains(gains, path):
    """Write per-mode gains: ``.json`` (pumasim's readable format, as ``data/gains.json``) or
    ``.txt`` (the original's ``gains_<robot>.txt`` layout: the number of modes, then per mode
    its size, the kp row and the kv row, modes in :data:`MODES` order). All or nothing: the
    previous file survives a failed save."""
    from .recording import write_text
    path = Path(path)
    if path.suffix.lower() == ".txt":
        lines = [str(len(MODES))]
        for mode in MODES:
            kp, kv = gains[mode]
            lines += [str(len(kp)), " ".join(f"{v:g}" for v in kp), " ".join(f"{v:g}" for v in kv)]
        write_text(path, "\n".join(lines) + "\n")
    else:
        write_text(path, json.dumps({m: {"kp": list(map(float, gains[m][0])),
                                        "kv": list(map(float, gains[m][1]))} for m in gains},
                                   indent=1) + "\n")


def load_gains(path, robot_name):
    """Read gains written by :func:`save_gains` (or the original's text file) for a robot;
    modes not in the file keep their defaults. Sizes are checked against the robot."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"no gains file {str(path)!r}")
    if path.is_dir():
        raise InputError(f"{str(path)!r} is a folder, not a gains file")
    out = default_gains(robot_name)
    if path.suffix.lower() == ".txt":
        try:
            text = path.read_text()
        except UnicodeDecodeError as e:
            raise InputError(f"{path}: not a gains file: {e}") from None
        rows = [ln.split() for ln in text.splitlines() if ln.strip()]
        try:
            count = int(rows[0][0])
            spec, i = {}, 1
            for mode in MODES[:count]:
                size = int(rows[i][0])
                spec[mode] = {"kp": [float(v) for v in rows[i + 1][:size]],
                              "kv": [float(v) for v in rows[i + 2][:size]]}
                i += 3
        except (IndexError, ValueError) as e:
            raise InputError(f"{path}: not a gains file (count, then size / kp / kv rows per "
                             f"mode): {e}") from None
    else:
        try:
            spec = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError, IsADirectoryError) as e:
            raise InputError(f"{path}: not a gains file (JSON of mode: {{kp, kv}}): {e}") \
                from None
    if not isinstance(spec, dict):
        raise InputError(f"{path}: not a gains file (JSON of mode: {{kp, kv}})")
    for mode, g in spec.items():
        if mode not in out:
            continue
        size = len(out[mode][0])
        if not isinstance(g, dict) or "kp" not in g or "kv" not in g:
            raise InputError(f"{path}: gains of mode {mode} must be {{\"kp\": [...], "
                             f"\"kv\": [...]}}")
        out[mode] = (check_gains(f"{path}: kp", g["kp"], size, mode),
                     check_gains(f"{path}: kv", g["kv"], size, mode))
    return out


def _real(name, value):
    """A finite real scalar (no bool, str, complex), else InputError naming it."""
    value = unwrap_scalar(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise InputError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{name} must be finite, got {value!r}")
    return v


def _size(nbytes):
    """A size in bytes for a message: MB from 1 MB, else bytes (not "0 MB")."""
    return f"{nbytes / 1e6:,.0f} MB" if nbytes >= 1e6 else f"{int(nbytes):,} bytes"


T_MAX = TIME_MAX        # s: |sim.t| accepted (beyond, t + dt == t: time would stand still)
DURATION_MAX = TIME_MAX     # s of simulated time one run, mode spline or batch may ask for


def _in_range(name, value, lo, hi, what="a number", unit="", rng=None):
    """A real number in [lo, hi], else InputError naming the value and the range (``rng``:
    the range as the message writes it, default [lo, hi] and the unit)."""
    v = _real(name, value)
    if not lo <= v <= hi:
        got = f"{value!r}" + (f" (= {v!r} as a float64)" if isinstance(value, np.floating)
                              else "")
        rng = rng or f"[{lo:g}, {hi:g}]{unit}"
        raise InputError(f"{name} must be {what} in {rng}, got {got}")
    return v


def _count(name, value, lo, hi):
    """An integer (no bool) in lo..hi, else InputError naming the value and the range."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or \
            not lo <= value <= hi:
        raise InputError(f"{name} must be an integer in {lo}..{int(hi):,}, got {value!r}")
    return int(value)


# the servo settings the constructor, their setters and simulate_batch check (one place)
def check_dt(v):
    return _in_range("dt", v, 1e-5, 0.1, "a servo period", rng="[1e-5, 0.1] s")


def check_substeps(v):
    return _count("substeps", v, 1, 1000)


def check_record_every(v):
    return _count("record_every", v, 1, 1e9)


def check_duration(v, name="duration"):
    return _in_range(name, v, 0.0, DURATION_MAX, "a number of seconds")


def _scalar(name, lo, hi=math.inf, lo_open=True, doc=""):
    """A validated float attribute of the Simulator (it feeds the compiled loop)."""
    key = "_" + name

    def get(self):
        return getattr(self, key)

    def set_(self, value):
        v = _real(name, value)
        if not (v > lo if lo_open else v >= lo) or v > hi:
            raise InputError(f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}"
                             f"{')' if math.isinf(hi) else ']'}, got {value!r}")
        setattr(self, key, v)
    return property(get, set_, doc=doc)


def _where(e, fn):
    """ " [file, line N]": the last frame of the exception's traceback in the law's own
    folder (its file and modules beside it: not numpy's, the standard library's or
    pumasim's), or nothing."""
    code = getattr(fn, "__code__", None)
    if code is None:
        return ""
    folder = os.path.dirname(os.path.abspath(code.co_filename)) + os.sep
    ours = os.path.dirname(os.path.abspath(__file__)) + os.sep
    frames = [f for f in traceback.extract_tb(e.__traceback__)
              if os.path.abspath(f.filename).startswith(folder) and
              not os.path.abspath(f.filename).startswith(ours)]
    return f" [{os.path.basename(frames[-1].filename)}, line {frames[-1].lineno}]" \
        if frames else ""


def _tick_count(duration, dt):
    """The servo ticks of a run of ``duration`` s (checked): 0 for 0, else at least one."""
    duration = check_duration(duration)
    ticks = int(round(duration / dt))
    if duration > 0 and not ticks:              # (ran 0 ticks without a word)
        raise InputError(f"duration must be 0 or more than half a servo tick ({0.5 * dt:g} "
                         f"s; a tick is {dt:g} s), got {duration!r}")
    return ticks


def world_hint(robot):
    """How ``robot``'s x position coordinates sit in the world, for messages about points
    given in world coordinates (obstacles, the line): "" when they are the world's x, y, z."""
    axes = tuple(robot.model.position_axes)
    names = robot.x_names[:len(axes)]
    if axes == ("x", "y", "z") and tuple(names) == axes:
        return ""
    if not axes:
        return f"; {robot.name}'s x has no position coordinates"
    return (f"; {robot.name}'s x coordinates {', '.join(names)} are the world's "
            f"{', '.join(a.upper() for a in axes)}")


def _checked_obstacles(obstacles, robot):
    """A list of obstacles (spheres: (centre(3), radius > 0)), refused by name if not."""
    def where():                # (said when refused: the check runs before every run)
        return (f"in world coordinates, m{world_hint(robot)} (the prompt's 'obstacle add' "
                f"takes x's coordinates)")

    def what():
        return f"(centre(3), radius), {where()}"
    if isinstance(obstacles, (str, bytes)) or not hasattr(obstacles, "__iter__"):
        raise InputError(f"obstacles must be a list of {what()}, got {obstacles!r}")
    if not isinstance(obstacles, list):     # (a list is kept as given: appends reach it)
        obstacles = list(obstacles)
    for i, ob in enumerate(obstacles):
        try:
            c, rad = ob
        except (TypeError, ValueError):
            raise InputError(f"obstacle {i} must be {what()}, got {ob!r}") from None
        if np.ndim(c) != 1 or len(c) != 3:
            raise InputError(f"obstacle {i}: its centre takes 3 values, {where()}, got "
                             f"{c!r}")
        check_vec(f"obstacle {i} centre", c, 3, batch=False)
        if not _real(f"obstacle {i} radius", rad) > 0:
            raise InputError(f"obstacle {i} radius must be > 0, got {rad!r}")
    return obstacles


def _checked_line(line, robot):
    """None or (point(3), direction(3) not zero), refused by name if not."""
    if line is None:
        return None
    def where():                # (said when refused: the check runs before every run)
        return (f"in world coordinates, m{world_hint(robot)} (the prompt's 'line' takes x's "
                f"coordinates)")
    try:
        lp, ld = line
    except (TypeError, ValueError):
        raise InputError(f"line must be None or (point(3), direction(3)), {where()}, got "
                         f"{line!r}") from None
    for name, v in (("point", lp), ("direction", ld)):
        if np.ndim(v) != 1 or len(v) != 3:
            raise InputError(f"the line's {name} takes 3 values, {where()}, got {v!r}")
    p = check_vec("line point", lp, 3, batch=False)[0][0]
    d = check_vec("line direction", ld, 3, batch=False)[0][0]
    if not np.linalg.norm(d) > 0:
        raise InputError("the line's direction must not be zero")
    return (p, d)


def _switch(name):
    key = "_" + name

    def get(self):
        return getattr(self, key)

    def set_(self, value):
        if not isinstance(value, (bool, np.bool_)) and not (
                isinstance(value, (int, np.integer)) and value in (0, 1)):
            raise InputError(f"{name} is a switch: True or False, got {value!r}")
        setattr(self, key, bool(value))
    return property(get, set_)


def _joint_vec(name, positive=False, doc=""):
    """A validated (n,) float64 attribute (q, dq, dq_max, ddq_max)."""
    key = "_" + name

    def get(self):
        return getattr(self, key)

    def set_(self, value):
        n = self.robot.dof
        v = check_vec(name, value, n, batch=False)[0][0].copy()
        if positive and not np.all(v > 0):
            raise InputError(f"{name} must be > 0 on every joint, got {v.tolist()}")
        setattr(self, key, v)
    return property(get, set_, doc=doc)


def _setpoints(sp, end):
    """The compiled loop's Setpoints record: writable contiguous float64 rows (fixed types)."""
    return sk.Setpoints(*(np.require(a, np.float64, ["C", "W"]) for a in sp), int(end))


class _Plan:
    """Setpoints of a mode as functions of the time since the mode started."""

    def __init__(self, robot, q=None, x=None, joint=None, op=None, end=math.inf, info=None):
        self.robot, self.q, self.x = robot, q, x
        self.joint, self.op, self.end = joint, op, end
        self.info = info or {}

    @property
    def goal(self):
        """The command's joint goal (what the original logs as qd); NaN for op-space goals."""
        g = self.q if self.q is not None else self.info.get("qd")
        return np.full(self.robot.dof, np.nan) if g is None else np.asarray(g, float)

    def setpoints(self, trel):
        r = self.robot
        N = len(trel)
        n, m, mt = r.dof, r.m, r.m_task
        if self.joint is not None:
            qd, dqd, ddqd = self.joint.sample(trel)
            xd = r.x(qd)
            dxd = np.zeros((N, mt))
            ddxd = np.zeros((N, mt))
        elif self.op is not None:
            xd, dxd, ddxd = self.op(trel)
            qd = np.full((N, n), np.nan)
            dqd = np.zeros((N, n))
            ddqd = np.zeros((N, n))
        else:
            qd = np.broadcast_to(self.q, (N, n)).copy() if self.q is not None else \
                np.full((N, n), np.nan)
            dqd = np.zeros((N, n))
            ddqd = np.zeros((N, n))
            xd = np.broadcast_to(self.x, (N, m)).copy() if self.x is not None else \
                (r.x(qd) if self.q is not None else np.full((N, m), np.nan))
            dxd = np.zeros((N, mt))
            ddxd = np.zeros((N, mt))
        return tuple(np.ascontiguousarray(a) for a in (qd, dqd, ddqd, xd, dxd, ddxd))


_TIMED_PLANS = ("joint_spline", "ik_spline", "course_start", "op_spline")
_ELBOW_PLANS = ("ik_spline",)


_OP_LIMITS = ("vmax (wmax for an angle)", "amax (wmax for an angle)")   # the settings


def _op_cubic(robot, x0, xf, dxmax, wmax, ddxmax, duration=None):
    """Op-space cubic from x0 to xf (quaternion: slerp driven by a cubic), its duration from
    the limits (or ``duration``)."""
    k = len(robot.model.position_axes)
    if robot.model.opspace == "position_quaternion":
        Q0, Qf = x0[k:], xf[k:] * (1 if x0[k:] @ xf[k:] >= 0 else -1)
        ang = 2 * math.acos(min(1.0, abs(float(Q0 @ Qf))))
        D = np.concatenate([np.abs(xf[:k] - x0[:k]), [ang]])
        vm = np.r_[np.full(k, dxmax), wmax]
        T = max(min_duration(np.zeros(k + 1), D, vm, np.r_[np.full(k, ddxmax), wmax],
                             names=_OP_LIMITS, axis="coordinate"), 1e-3) \
            if duration is None else float(duration)
        p = Cubic(x0[:k], xf[:k], T)
        s = Cubic(0.0, 1.0, T)
        # axis of the rotation Qf Q0^-1 in the world frame
        w0, v0 = Q0[0], Q0[1:]
        wf, vf = Qf[0], Qf[1:]
        rel_v = w0 * vf - wf * v0 - np.cross(vf, v0)
        nv = np.linalg.norm(rel_v)
        axis = rel_v / nv if nv > 1e-12 else np.zeros(3)

        def op(t):
            P, dP, ddP = p.sample(t)
            S, dS, ddS = (a[:, 0] for a in s.sample(t))
            sin_full = math.sin(ang) if ang > 1e-9 else 1.0
            if ang > 1e-9:
                a_ = np.sin((1 - S) * ang) / sin_full
                b_ = np.sin(S * ang) / sin_full
            else:
                a_, b_ = 1 - S, S
            Q = a_[:, None] * Q0 + b_[:, None] * Qf
            Q /= np.linalg.norm(Q, axis=1, keepdims=True)
            w = ang * dS[:, None] * axis
            dw = ang * ddS[:, None] * axis
            return np.hstack([P, Q]), np.hstack([dP, w]), np.hstack([ddP, dw])
        return op, T
    lin = np.r_[np.full(k, dxmax), np.full(robot.m - k, wmax)]
    acc = np.r_[np.full(k, ddxmax), np.full(robot.m - k, wmax)]
    T = max(min_duration(x0, xf, lin, acc, names=_OP_LIMITS, axis="coordinate"), 1e-3) \
        if duration is None else float(duration)
    c = Cubic(x0, xf, T)
    return c.sample, T


# module name -> folder: the modules under a law file's folder that loading it imported.
# Loading a file of that folder again imports them afresh (an edited mylib.py is seen, as it
# is in the law file itself); a module imported otherwise first (by the notebook) is reused.
_HELPER_MODULES = {}


def _helpers_of(folder):
    """The names of the modules that loading law files of ``folder`` imported, sorted."""
    return sorted(k for k, f in _HELPER_MODULES.items() if f == folder)


def law_files(path):
    """A law file as the Dask workers get it: (its name, its text, ((path relative to its
    folder, text), ...) of the modules beside it that loading it imported), read after it
    was loaded here (``from mylib import pd`` works there as here)."""
    p = Path(path)
    folder = str(p.resolve().parent)
    helpers = []
    for name in _helpers_of(folder):
        f = _module_file(name, folder)
        if f is not None:
            helpers.append((f.relative_to(folder).as_posix(), f.read_text(encoding="utf-8")))
    return p.name, p.read_text(encoding="utf-8"), tuple(sorted(set(helpers)))


def _module_file(name, folder):
    """The file of loaded module ``name`` if it lies under ``folder``, else None."""
    f = getattr(sys.modules.get(name), "__file__", None)
    if not f:
        return None
    f = Path(f).resolve()
    return f if f.is_file() and f.is_relative_to(folder) else None


_IN_BUFFER = (None,) * 6        # the setpoints of a state whose buffer holds them


class _member:
    """A ServoState member computed on first read and kept. A non-data descriptor: a value
    the state already holds (a view of the compiled call's buffer) is read instead."""

    def __init__(self, fn, doc=None):
        self.fn, self.__doc__ = fn, doc

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        v = self.fn(obj)
        obj.__dict__[self.name] = v
        return v


class ServoState:
    """What a control law sees each tick (PumaSim's "global variables"). Members that cost
    something (A, B, G, J, Lambda, mu, p, singularity) are computed on first use and kept.

    With ``buf`` (the Python-law loop), this tick's state was computed in one compiled call
    (pumasim.servostate): the members the law reads are views of a copy of that buffer (so
    that what the law keeps stays as it was), made at once; any other member on first use."""

    def __init__(self, sim, qd, dqd, ddqd, xd, dxd, ddxd, kp, kv, buf=None, layout=None,
                 constants=None):
        d = self.__dict__
        t = sim.t
        d["_sim"], d["_r"], d["t"], d["_b"] = sim, sim.robot, t, None
        if buf is not None:
            b = d["_b"] = buf.copy()
            d["_lay"] = layout
            for name, o, e, shp in layout.eager:      # what the law reads
                d[name] = b[o] if e is None else (b[o:e] if shp is None else
                                                  b[o:e].reshape(shp))
        else:
            self.q = sim.q.copy()
            self.dq = sim.dq.copy()
            self.qd, self.dqd, self.ddqd = qd, dqd, ddqd
            self.xd, self.dxd, self.ddxd = xd, dxd, ddxd
        self.kp, self.kv = kp, kv
        # mode, limits, obstacles, line, data: the same for every tick of a chunk
        d.update(sim.state_constants() if constants is None else constants)
        d["mode_time"] = t - sim._mode_t0

    _BUF_FIELDS = frozenset(("q", "dq", "qd", "dqd", "ddqd", "xd", "dxd", "ddxd"))

    def __getattr__(self, name):          # the buffer's q, dq, setpoints read by getattr
        b = self.__dict__.get("_b")
        if b is None or name not in ServoState._BUF_FIELDS:
            raise AttributeError(name)
        v = self._lay.view(b, name)
        setattr(self, name, v)
        return v

    def _buf(self, name):
        """The buffer's ``name`` if the compiled call computed it this tick, else None."""
        if self._b is not None and self._lay.computed(name):
            return self._lay.view(self._b, name)
        return None

    def _xJ(self):
        b = self._buf("x")
        xj = (b, self._lay.view(self._b, "Jx")) if b is not None else \
            self._r.x_and_jacobian(self.q)
        self.__dict__.update(x=xj[0], Jx=xj[1])
        return xj

    def _ops(self):
        b = self._buf("Lambda")
        o = (b, self._lay.view(self._b, "mu"), self._lay.view(self._b, "p")) \
            if b is not None else self._r.opspace(self.q, self.dq)
        self.__dict__.update(Lambda=o[0], mu=o[1], p=o[2])
        return o

    def _from(name, compute, doc=None):
        """The member ``name``: the buffer's if computed this tick, else ``compute(state)``."""
        def get(s):
            b = s._buf(name)
            return compute(s) if b is None else b
        return _member(get, doc)

    x = _member(lambda s: s._xJ()[0], doc="tip coordinates (m,)")
    Jx = _member(lambda s: s._xJ()[1], doc="dx/dq (m x n)")
    J = _from("J", lambda s: s.Jx if s._r.m == s._r.m_task else s._r.task_jacobian(s.q),
              doc="task Jacobian (m_task x n), consistent with x")
    dx = _from("dx", lambda s: s.Jx @ s.dq)
    A = _from("A", lambda s: s._r.mass_matrix(s.q))
    B = _from("B", lambda s: s._r.bias(s.q, s.dq))
    G = _from("G", lambda s: s._r.gravity(s.q))
    T = _member(lambda s: s._r.fk(s.q))
    Lambda = _member(lambda s: s._ops()[0])
    mu = _member(lambda s: s._ops()[1])
    p = _member(lambda s: s._ops()[2])
    singularity = _member(lambda s: s._r.singularity(s.q))
    del _from

    def x_error(self, x=None, xd=None):
        """E^-1 (x - xd) in task coordinates (quaternion -> rotation vector)."""
        e = np.empty(self._r.m_task)
        first_call_safe(sk.task_error, self._r.kernel_model,
                        np.asarray(self.x if x is None else x, float),
                        np.asarray(self.xd if xd is None else xd, float), e)
        return e


class Simulator:
    """The simulated arm and its servo loop.

    Parameters: robot name or :class:`Robot`; ``dt`` servo period (s, default 2 ms as the
    original); ``substeps`` RK4 sub-steps per tick; ``friction``, ``torque_limits``,
    ``joint_stops`` switches; ``record_every`` k-th tick recorded; ``dq_bound`` joint speed
    (rad/s) beyond which the run counts as diverged; ``orientation`` the representation of
    x's orientation in op-space goals, ``sim.x`` and recordings (puma560: ``"quaternion"``,
    ``"euler_zyz"``, ``"euler_zyx"``, ``"axis_angle"``, see :mod:`pumasim.orientation`;
    default: the robot's); the compiled loop works in quaternions whichever is chosen.

    Every attribute the compiled loop reads is validated when set (shape, finite, range;
    InputError names it and the accepted range), so nothing unchecked reaches compiled code.
    """

    q = _joint_vec("q", doc="joint angles (n,), rad")
    dq = _joint_vec("dq", doc="joint rates (n,), rad/s")
    dq_bound = _scalar("dq_bound", 0.0, doc="joint speed (rad/s) beyond which a run diverged")
    t = _scalar("t", -T_MAX, T_MAX, lo_open=False, doc="simulated time (s), |t| <= T_MAX")
    @property
    def recording(self):
        """Everything run since the last reset (None before the first run); the runs'
        pieces are joined when this is read."""
        if len(self._pieces) > 1:
            self._pieces[:] = [Recording.concatenate(self._pieces)]
        return self._pieces[0] if self._pieces else None

    @recording.setter
    def recording(self, rec):
        self._pieces = [] if rec is None else [rec]

    obstacles = property(lambda self: self._obstacles,
                         lambda self, v: setattr(self, "_obstacles",
                                                           _checked_obstacles(v, self.robot)),
                         doc="pfmove's spheres: a list of (centre(3), radius), world, m")
    line = property(lambda self: self._line,
                    lambda self, v: setattr(self, "_line", _checked_line(v, self.robot)),
                    doc="line's line: None or (point(3), direction(3)), world, m")
    @property
    def gains(self):
        """{mode: (kp, kv)}: a :class:`GainTable`, which checks each pair as it is set;
        ``sim.gains = {mode: (kp, kv), ...}`` sets those over the robot's defaults."""
        return self._gains

    @gains.setter
    def gains(self, value):
        if not isinstance(value, dict):
            raise InputError(f"sim.gains must be a dict {{mode: (kp, kv)}}, got {value!r}")
        table = GainTable(self.robot, default_gains(self.robot.name))
        table.update(value)             # (over the defaults, checked whole before it is kept)
        self._gains = table

    # the settings of the original's Settings tab (pumasim.settings: one table, one validator)
    dq_max = setting_property("dqmax")
    ddq_max = setting_property("ddqmax")
    dx_max = setting_property("vmax")
    ddx_max = setting_property("amax")
    w_max = setting_property("wmax")
    rho0 = setting_property("rho0")
    eta = setting_property("eta")
    sbound = setting_property("sbound")
    kv_null = setting_property("kvnull")
    kp_null = setting_property("kpnull")
    q_null = setting_property("qnull")
    jl_q0 = setting_property("q0")
    jl_kj = setting_property("kj")
    joint_limit_potential = setting_property("jlimit")
    friction = setting_property("friction")
    viscous = setting_property("viscous")
    coulomb = setting_property("coulomb")
    static = setting_property("static")
    torque_limits = setting_property("torque_limits")
    joint_stops = setting_property("stops")
    q_min = setting_property("qmin")
    q_max = setting_property("qmax")

    @property
    def motor_inertia(self):
        """Setting motor_inertia: the motors' rotor inertia on A's diagonal (on or off)."""
        return self._motor_inertia

    @motor_inertia.setter
    def motor_inertia(self, value):
        on = validate("motor_inertia", value)
        full = self.__dict__.get("_robot_full", self.robot)
        self._robot_full = full
        if on:
            self.robot = full
        else:
            self.robot = Robot(dataclasses.replace(full.model,
                                                   armature=np.zeros(full.dof)))
        self._motor_inertia = on
        self._W = None

    @property
    def settings(self):
        """Every setting by name: ``sim.settings.vmax = 0.3``, ``sim.settings.names()``."""
        return Settings(self, getattr(self, "_live", None))

    @property
    def spring(self):
        """The original's mouse contact: None or (body, point (3,), dest (3,), springk):
        body 0..n (n: the tool tip), point in the body frame (m), dest in the world (m),
        springk >= 0 (N/m)."""
        return self._spring

    @spring.setter
    def spring(self, value):
        if value is None:
            self._spring = None
            return
        try:
            body, point, dest, k = value
        except (TypeError, ValueError):
            raise InputError(f"spring must be None or (body, point(3), dest(3), springk), got "
                             f"{value!r}") from None
        n = self.robot.dof
        if isinstance(body, (bool, np.bool_)) or not isinstance(body, (int, np.integer)) or \
                not 0 <= body <= n:
            raise InputError(f"spring body must be an integer in 0..{n}, got {body!r}")
        point = check_vec("spring point", point, 3, batch=False)[0][0].copy()
        dest = check_vec("spring dest", dest, 3, batch=False)[0][0].copy()
        k = _real("springk", k)
        if k < 0:
            raise InputError(f"springk must be >= 0, got {k}")
        self._spring = (int(body), point, dest, k)

    def __init__(self, robot="puma3", dt=0.002, friction=True, torque_limits=True,
                 joint_stops=False, substeps=1, record_every=1, dq_bound=100.0, gains=None,
                 orientation=None):
        from ._kernels import b_xj
        from ._warm import announce
        # a cold cache says so before the first compile (the robot's x), with what a first
        # run compiles: the robot's kernels and the loop with a built-in law
        announce(groups=("robot", "loop", "control"), kernels=(b_xj,))
        self.robot = robot if isinstance(robot, Robot) else get_robot(robot)
        # x's orientation at the edges (goals, sim.x, recordings; default: the robot's);
        # self.robot is the quaternion Robot the compiled loop works with
        self._orientation = self.robot.with_orientation(
            self.robot.orientation if orientation is None else orientation).orientation
        self.robot = self.robot.with_orientation("quaternion")
        self.dt, self.substeps, self.record_every = dt, substeps, record_every   # (checked)
        self.friction, self.torque_limits, self.joint_stops = friction, torque_limits, joint_stops
        self.dq_bound = dq_bound
        r = self.robot
        md = r.model
        # the defaults of every setting: the model file's, then the original's
        self.dq_max, self.ddq_max = r.dq_max, r.ddq_max
        lim = md.limits
        self.dx_max, self.ddx_max, self.w_max = lim["dx_max"], lim["ddx_max"], lim["w_max"]
        self.sbound = lim["sbound"]
        self.rho0, self.eta = 0.1, 0.01
        self.kv_null, self.kp_null = 10.0, 0.0
        self.joint_limit_potential = False
        self.jl_q0, self.jl_kj = 0.1, 0.01
        self.viscous, self.coulomb, self.static = md.viscous, md.coulomb, md.static
        self.q_min, self.q_max = md.q_min, md.q_max
        self.q_null = (np.asarray(md.q_min) + np.asarray(md.q_max)) / 2
        self.motor_inertia = True
        self.spring = None            # (body, point(3), dest(3), springk)
        self.obstacles = []           # spheres (centre(3), radius)
        self.line = None              # (point(3), direction(3))
        if gains is not None:         # {mode: (kp, kv)} over the defaults, checked now
            if not isinstance(gains, dict):
                raise InputError(f"gains must be a dict {{mode: (kp, kv)}}, got {gains!r}")
            for mode in gains:
                if mode not in MODE_TABLE:
                    raise InputError(f"gains: unknown mode {mode!r}")
        self.gains = gains or {}
        self.user_laws, self.user_inits = {}, {}
        self.compiled_laws = {}       # mode -> CompiledLaw (pumasim.servostate)
        self._py_layouts, self._law_siblings = {}, {}
        self.events = []              # (t, message) of reported problems
        self.in_python_law = False    # True while a Python law runs (LiveSim.interrupt_law)
        self.law_cancel = threading.Event()   # set: stop the compiled law running (see
                                              # _run_watched; LiveSim.interrupt_law sets it)
        self.warn = True              # also issue reported problems as RuntimeWarnings
        self._user_data = LawData()
        self._entry = 0               # mode entries so far (a compiled law's state is per entry)
        self.report_deg = False       # angles in reports in degrees: the user typed degrees
                                      # (the prompt's 'units deg', pumasim run --deg)
        self._law_failures = (0, None)    # (count, last message) of user laws that failed
        self.recording = None
        self.reset()

    # -- state ------------------------------------------------------------------------------
    # the servo period, RK4 sub-steps a tick and the recording's stride: checked when set
    # (the compiled loop reads them; substeps = 10**9 hung it, record_every = -1 recorded
    # nothing, dt = 5 ran no tick)
    dt = property(lambda self: self._dt,
                  lambda self, v: setattr(self, "_dt", check_dt(v)),
                  doc="servo period (s), in [1e-5, 0.1]")
    substeps = property(lambda self: self._substeps,
                        lambda self, v: setattr(self, "_substeps", check_substeps(v)),
                        doc="RK4 sub-steps a servo tick, 1..1000")
    record_every = property(lambda self: self._record_every,
                            lambda self, v: setattr(self, "_record_every",
                                                    check_record_every(v)),
                            doc="record every k-th tick, k >= 1")

    def reset(self, q=None, dq=None, t=0.0):
        """Put the arm at rest at q (default zeros) and switch to float."""
        n = self.robot.dof
        q = np.zeros(n) if q is None else check_vec("q", q, n, batch=False)[0][0].copy()
        dq = np.zeros(n) if dq is None else check_vec("dq", dq, n, batch=False)[0][0].copy()
        t = _in_range("t", t, -T_MAX, T_MAX, "a time", " s")  # (all checked before any change)
        self.q, self.dq, self.t = q, dq, t
        self.recording = None
        self._chunks = []
        self.set_mode("float")

    @property
    def x(self):
        """The tip's x now, in :attr:`orientation` (names: ``sim.op_robot.x_names``)."""
        return self.op_robot.x(self.q)

    @property
    def orientation(self):
        """The representation of x's orientation in goals, :attr:`x` and recordings
        (``"quaternion"``, ``"euler_zyz"``, ``"euler_zyx"``, ``"axis_angle"``: see
        :mod:`pumasim.orientation`); the compiled loop and user laws work in quaternions.
        Assigning it (e.g. from the prompt) also rewrites the kept ``sim.recording``'s x, dx
        and xd in the new representation, so its columns stay of one kind."""
        return self._orientation

    @orientation.setter
    def orientation(self, value):
        new = self.robot.with_orientation(value)          # InputError for a bad value
        old, rec = self._orientation, self.recording
        if rec is not None and new.orientation != old:
            k = len(self.robot.model.position_axes)

            def conv(a):
                return ori.x_from_quaternion(new.orientation, ori.x_to_quaternion(old, a, k), k)
            ok = np.all(np.isfinite(rec.q) & np.isfinite(rec.dq), axis=1)
            dx = np.full((len(rec), new.m), np.nan)
            dx[ok] = new.dx(rec.q[ok], rec.dq[ok])      # = the loop's J_x dq, converted
            self.recording = dataclasses.replace(rec, x=conv(rec.x), dx=dx, xd=conv(rec.xd),
                                                 x_names=tuple(new.x_names))
        self._orientation = new.orientation

    @property
    def op_robot(self):
        """``sim.robot`` in :attr:`orientation`: its ``x``, ``jacobian``, ``x_names`` and ``m``
        are those of the goals a user types and of the recordings."""
        return self.robot.with_orientation(self._orientation)

    def _goal_in_quaternion(self, name, goal):
        """An op-space goal given in :attr:`orientation` -> the loop's quaternion form."""
        if name not in MODE_TABLE or MODE_TABLE[name].goal != "op":
            return goal
        xr = self.op_robot
        if self._orientation == "quaternion":
            if xr.model.opspace != "position_quaternion" or len(goal) != xr.m:
                return goal                     # (a wrong count is refused by the plan)
            g = np.array(goal, float)          # (2 q or 0.5 q planned another motion)
            g[3:] = ori.normalized(g[3:], f"mode {name}'s goal quaternion")
            return g.tolist()
        if len(goal) != xr.m:
            raise InputError(f"mode {name} takes {xr.m} goal values ({' '.join(xr.x_names)}), "
                             f"got {len(goal)}: {goal}")
        k = len(xr.model.position_axes)
        return ori.x_to_quaternion(self._orientation, np.array(goal, float), k).tolist()

    # -- modes ------------------------------------------------------------------------------
    @property
    def plan_end(self):
        """Time (s, since the mode started) at which the mode's plan ends (inf: never)."""
        return self._plan.end

    @property
    def plan_info(self):
        """What the mode's plan knows: its duration "tf", joint goal "qd", or "path"."""
        return dict(self._plan.info)

    def plan_setpoints(self, t):
        """The mode's plan at times ``t`` (s since the mode started): its setpoints (qd, dqd,
        ddqd, xd, dxd, ddxd, each one row per time), as the compiled loop takes them."""
        return self._plan.setpoints(np.asarray(t, float))

    def __repr__(self):
        return (f"<pumasim.Simulator {self.robot.name!r}: mode {self.mode}, t = {self.t:.3f} s, "
                f"{self.robot.dof} joint{'s' * (self.robot.dof != 1)}>")

    @property
    def modes(self):
        return list(MODES) + [m for m in self.user_laws if m not in MODES]

    def set_mode(self, name, *goal, kp=None, kv=None, duration=None, elbow=None):
        """Switch to mode ``name`` with its goal values (radians / metres)."""
        if name not in self.modes:
            import difflib
            near = difflib.get_close_matches(str(name), self.modes, n=3)
            raise InputError(f"unknown mode {name!r}" +
                             (f" (did you mean {', '.join(near)}?)" if near else "") +
                             f"; modes: {', '.join(self.modes)}")
        r = self.robot
        if name in MODE_TABLE and MODE_TABLE[name].family == "op" and r.m_task > r.dof:
            # (J has more rows than columns: Lambda is singular, the law's F ill-posed)
            k = min(r.dof, 3)
            raise InputError(
                f"mode {name} controls {r.m_task} task coordinates (x = "
                f"({', '.join(r.x_names)})) of {r.name}, which has {r.dof} joint"
                f"{'s' * (r.dof > 1)}: too few to move them independently. Use a joint mode, "
                f"or give the model a variant with at most {r.dof} task coordinate"
                f"{'s' * (r.dof > 1)} (such as opspace = \"position\" with {k} position_ax"
                f"{'es' if k > 1 else 'is'}: the tip's position alone)")
        if goal:
            g = check_vec("goal", np.ravel(np.asarray(goal, dtype=object)).tolist() or [0.0],
                          max(1, len(np.ravel(np.asarray(goal, dtype=object)))),
                          batch=False)[0][0]
            if np.any(np.abs(g) > GOAL_MAX):
                raise InputError(f"goal values must be within +-{GOAL_MAX:g} (rad, m), got "
                                 f"{g.tolist()}")
            goal = [float(v) for v in g]
        else:
            goal = []
        new_gains = None
        if kp is not None or kv is not None:
            okp, okv = self.gains.of(name)
            new_gains = self.gains._checked(name, (okp if kp is None else kp,
                                                   okv if kv is None else kv))
        elif name in self.gains:            # (arrays edited in place: checked, kept as they are)
            self.gains._checked(name, self.gains[name])
        if name in MODE_TABLE and MODE_TABLE[name].line and self.line is None:
            k = r.model.position_axes
            names = r.x_names[:len(k)]
            raise InputError(f"mode {name} needs a line: set sim.line = (point(3), "
                             f"direction(3)) first, in world coordinates, m{world_hint(r)}; "
                             f"at the prompt: line {' '.join(names)} "
                             f"{' '.join('d' + nm for nm in names)}, in x's coordinates")
        if duration is not None:
            duration = check_duration(duration)
            if 0 < duration < self.dt:      # (1e-300 gave infinite accelerations: NaN)
                raise InputError(f"duration must be 0 (a step) or at least one servo tick "
                                 f"({self.dt:g} s), got {duration!r}")
        plan_kind = MODE_TABLE[name].plan if name in MODE_TABLE else None
        for arg, value, kinds in (("duration", duration, _TIMED_PLANS),
                                  ("elbow", elbow, _ELBOW_PLANS)):
            if value is not None and plan_kind not in kinds:    # (it would be ignored)
                takes = [m.name for m in MODE_TABLE.values() if m.plan in kinds]
                raise InputError(f"mode {name} takes no {arg}=: {arg} is for "
                                 f"{', '.join(takes)}")
        typed = goal
        goal = self._goal_in_quaternion(name, goal)
        plan = self._make_plan(name, goal, duration, elbow)   # checks before any change
        if new_gains is not None:
            self.gains[name] = new_gains
        self._plan = plan
        self.mode = name
        self._mode_t0 = self.t
        self._entry += 1                    # (a re-entry at the same t is another entry)
        self._note_units(name, typed)
        if name in self.compiled_laws:      # (the compiled law starts from what init wrote)
            self._data_seed = ((name, self._entry), self._init_data(name))
        elif name in self.user_inits:
            self._call_user(self.user_inits[name], init=True)

    def _init_data(self, mode, fresh=False):
        """Run ``init_<mode>`` (in Python, on the ``data`` dict) for a compiled law's entry:
        the numbers it wrote at data[0] .. data[63], as the compiled state's first ``data``
        (64 floats, the rest zero). A key or value the compiled law cannot read is reported.
        ``fresh``: on a dict of its own (a batch's run: the runs are independent)."""
        seed = np.zeros(DATA_SIZE)
        fn = self.user_inits.get(mode)
        if fn is None:
            return seed
        kept = self._user_data
        d = LawData() if fresh else kept
        d.written.clear()
        self._user_data = d
        try:
            self._call_user(fn, init=True)
        finally:
            self._user_data = kept
        bad = []
        for k in sorted(d.written, key=repr):
            v = d.get(k)
            if isinstance(k, (int, np.integer)) and not isinstance(k, bool) and \
                    0 <= k < DATA_SIZE and isinstance(v, (int, float, np.integer, np.floating)) \
                    and not isinstance(v, (bool, np.bool_)) and math.isfinite(float(v)):
                seed[int(k)] = float(v)
            else:
                bad.append(f"data[{k!r}] = {v!r}")
        if bad:
            self._report(f"init_{mode} wrote {', '.join(bad)}, which the compiled law {mode} "
                         f"does not see: compiled, state.data is {DATA_SIZE} floats, data[0] "
                         f".. data[{DATA_SIZE - 1}] (numbers init writes there are its "
                         f"first values)")
        return seed

    def _want(self, name, goal, size):
        if len(goal) != size:
            some = "no goal or " if MODE_TABLE[name].goal == "optional" else ""
            raise InputError(f"mode {name} takes {some}{size} goal values, got {len(goal)}: "
                             f"{np.round(np.asarray(goal, float), 6).tolist()}")
        return np.array(goal)

    def _make_plan(self, name, goal, duration, elbow):
        """The setpoints of mode ``name`` entered now: the table's plan builder."""
        r = self.robot
        q0, x0 = self.q.copy(), r.x(self.q)
        if name in self.user_laws and name not in MODE_TABLE:      # a user's own mode
            g = np.array(goal)
            if len(g) not in (0, r.dof, r.m):
                raise InputError(f"mode {name} (a law of your own) takes no goal, {r.dof} "
                                 f"joint values (its qd) or {r.m} op-space values (its xd: "
                                 f"{', '.join(r.x_names)}); got {len(g)}: {goal}")
            if len(g):
                return _Plan(r, q=g if len(g) == r.dof else q0, x=g if len(g) == r.m else x0)
            return _Plan(r, q=q0, x=x0)
        mode = MODE_TABLE[name]
        if mode.goal == "none" and goal:
            raise InputError(f"mode {name} takes no goal values, got {goal}")
        want = {"joint": r.dof, "op": r.m}.get(mode.goal)
        if want is not None:
            goal = self._want(name, goal, want)
        return getattr(self, "_plan_" + mode.plan)(name, np.asarray(goal, float), q0, x0,
                                                   duration, elbow)

    # plan builders, one per `plan` of the mode table: (name, goal, q0, x0, duration, elbow);
    # those of _TIMED_PLANS take a duration, of _ELBOW_PLANS an IK branch (module level)
    def _plan_hold_joint(self, name, goal, q0, x0, *_):
        return _Plan(self.robot, q=q0, x=x0)

    def _plan_joint_goal(self, name, goal, *_):
        return _Plan(self.robot, q=goal)

    def _plan_joint_goal_clamped(self, name, goal, *_):
        return _Plan(self.robot, q=np.clip(goal, self.q_min, self.q_max))

    def _joint_spline(self, qd, q0, duration):
        """Cubic from q0 to qd, its duration from dq_max / ddq_max (or ``duration``)."""
        T = min_duration(q0, qd, self.dq_max, self.ddq_max)
        if duration is not None:
            T = float(duration)     # (checked by set_mode)
        if T <= 0:
            return _Plan(self.robot, q=qd)
        return _Plan(self.robot, joint=Cubic(q0, qd, T), end=T, info={"tf": T, "qd": qd})

    def _plan_joint_spline(self, name, goal, q0, x0, duration, elbow):
        return self._joint_spline(goal, q0, duration)

    def _plan_ik_spline(self, name, xg, q0, x0, duration, elbow):
        r = self.robot
        try:
            sols = r.ik(xg, nan_unreachable=True) if elbow is None else \
                r.ik(xg, elbow=elbow, nan_unreachable=True)[None]
        except NotImplementedError as e:    # (a mode the robot cannot plan: the user's input)
            op, joint = ("ntrack", "njtrack") if name == "nxtrack" else ("track", "jtrack")
            raise InputError(f"mode {name} plans its spline through the analytic IK, which "
                             f"{r.name} has not ({e}); {op} goes to the same goal by an "
                             f"op-space spline, or give {joint} a joint goal") from None
        ok = np.all(np.isfinite(sols), axis=-1)
        if not np.any(ok):
            self.events.append((self.t, f"{name}: goal {xg.tolist()} is unreachable; "
                                        f"staying put"))
            return _Plan(r, q=q0)
        sols = sols[ok]
        qd = sols[np.argmin(np.abs(np.angle(np.exp(1j * (sols - q0)))).sum(1))]
        return self._joint_spline(qd, q0, duration)

    def _plan_course_start(self, name, goal, q0, x0, duration, elbow):
        r = self.robot
        qd = proj1_goal(r) if not len(goal) else self._want(name, list(goal), r.dof)
        return self._joint_spline(qd, q0, duration)

    def _plan_hold_op(self, name, goal, q0, x0, *_):
        return _Plan(self.robot, x=x0)

    def _plan_op_goal(self, name, goal, *_):
        plan = _Plan(self.robot, x=goal)
        self._note_reach(name, goal)
        return plan

    def _plan_op_spline(self, name, xg, q0, x0, duration, elbow):
        if duration == 0:                       # a step to the goal
            self._note_reach(name, xg)
            return _Plan(self.robot, x=xg, info={"tf": 0.0})
        op, T = _op_cubic(self.robot, x0, xg, self.dx_max, self.w_max, self.ddx_max,
                          duration)
        plan = _Plan(self.robot, op=op, end=T, info={"tf": T})
        self._note_reach(name, xg)
        return plan

    def _note_units(self, name, goal):
        """Say so when a goal looks like degrees given as radians: joint angles outside the
        joint limits (the arm stops at a limit), or op-space angles past a full turn (the
        law turns the tip that many times round)."""
        mode = MODE_TABLE.get(name)
        if mode is None or not len(goal):
            return
        g = np.asarray(goal, float)
        deg = self.report_deg                   # (the user typed degrees: no such slip)
        hint = ("the arm stops at the limit" if deg else
                "degrees meant? (angles are radians: np.radians(...), pumasim run --deg, "
                "'units deg' at the prompt)")
        u, f = ("deg", np.degrees) if deg else ("rad", np.asarray)
        if mode.goal in ("joint", "optional") and len(g) == self.robot.dof:
            bad = np.flatnonzero((g < self.q_min) | (g > self.q_max))
            if len(bad):
                self._report(f"{name}: goal q = {np.round(f(g), 4).tolist()} {u} lies outside "
                             f"the joint limits on joint(s) "
                             f"{', '.join(str(j + 1) for j in bad)} "
                             f"([{', '.join(f'{v:.3g}' for v in f(self.q_min))}] .. "
                             f"[{', '.join(f'{v:.3g}' for v in f(self.q_max))}] {u}): {hint}")
        elif mode.goal == "op" and len(g) == self.op_robot.m:
            ang = goal_angles(self.op_robot, name)
            big = [n for n, v, a in zip(self.op_robot.x_names, g, ang)
                   if a and abs(v) > 2 * math.pi]
            if big:
                self._report(f"{name}: goal {x_text(self.op_robot, g, deg)} turns "
                             f"{', '.join(big)} more than a full turn "
                             f"({'360 deg' if deg else '2 pi rad'}): "
                             f"{'the law turns the tip that many times round' if deg else hint}")

    def _note_reach(self, name, xg, what="goal", limits=True):
        """Report an op-space goal that no joint angles reach, or (``limits``) only angles
        outside the joint limits: the law drives towards it all the same and the tip stops
        short (at the workspace's edge, or at a limit). Robots without analytic IK are not
        checked. Returns whether it reported."""
        r = self.op_robot                       # the goal as the user gave it
        if self._orientation != "quaternion":
            xg = ori.x_from_quaternion(self._orientation, np.asarray(xg, float),
                                       len(r.model.position_axes))
        try:
            sols = r.ik(xg, within_limits=(self.q_min, self.q_max) if limits else False)
        except NotImplementedError:
            return False
        except UnreachableError as e:
            why, sols = e.why, None
        else:
            why = None if np.any(np.all(np.isfinite(sols), axis=-1)) else \
                "only joint angles outside the joint limits reach it"
        if why:
            self._report(f"{name}: {what} {x_text(r, xg, self.report_deg)} is out of reach "
                         f"({why}); the tip will stop short of it")
        return bool(why)

    def _plan_circle(self, name, goal, *_):
        r = self.robot
        if r.model.opspace != "planar":
            raise InputError(f"{name} is the course's planar circle, in puma3's plane: use "
                             f"robot puma3 (this is {r.name})")
        path = course_circle(name)
        # rrr does not reach all of it: said for its first point out of reach (one batched
        # IK for the 24 points; the joint limits are the law's business: alpha gives way)
        X = path.sample(np.linspace(0.0, path.tf if math.isfinite(path.tf) else 5.0, 24))[0]
        with contextlib.suppress(NotImplementedError):
            out = ~np.any(np.all(np.isfinite(r.ik(X, nan_unreachable=True)), axis=-1), axis=-1)
            if out.any():
                self._note_reach(name, X[np.argmax(out)], "the circle's point", limits=False)
        return _Plan(r, op=path.sample, end=path.tf, info={"path": path})

    # -- user controllers -------------------------------------------------------------------
    def load_controller(self, path, compile="auto"):
        """Load control laws from a Python file: functions named after modes (``def
        proj2(state): return tau``) replace or add modes; ``init_<mode>(state)`` runs when the
        mode is entered. Returns the names of this file's laws and inits. A second file adds
        its laws to those loaded before and replaces those of the same name (with their
        ``init_``: an old file's init does not run before a new file's law).

        ``compile``: "auto" (default) compiles each law numba accepts, to run inside the
        compiled servo loop (pumasim.servostate), and runs the others in Python with one line
        saying why (a warning, and ``sim.events``); True makes a refusal an error; False runs
        every law in Python."""
        if compile not in ("auto", True, False):
            raise InputError(f"compile must be 'auto', True or False, got {compile!r}")
        if not isinstance(path, (str, os.PathLike)):
            raise InputTypeError(f"load_controller takes the path of a Python file of laws "
                                 f"(def MODE(state): return tau), got {_short(path)}")
        path = Path(path)
        if not path.exists():
            raise InputError(f"no controller file {str(path)!r}")
        spec = None if path.is_dir() or path.suffix != ".py" else \
            importlib.util.spec_from_file_location(f"pumasim_user_{path.stem}", path)
        if spec is None or spec.loader is None:
            raise InputError(f"controller {str(path)!r} is not a Python file (a .py file of "
                             f"functions named after modes)")
        mod = importlib.util.module_from_spec(spec)
        folder = str(path.resolve().parent)     # its own modules beside it import (as a
        added = folder not in sys.path          # script's would): on the path while it runs
        if added:
            sys.path.insert(0, folder)
        for name in list(_HELPER_MODULES):      # imported afresh: the student edited mylib.py
            sys.modules.pop(name, None)         # (or another folder has a mylib.py of its own)
        importlib.invalidate_caches()           # (or has just written it)
        before = set(sys.modules)
        try:
            spec.loader.exec_module(mod)
        except (Exception, SystemExit, KeyboardInterrupt) as e:
            from .recording import Interrupted
            if isinstance(e, Interrupted):
                raise
            raise InputError(f"controller file {path} failed to import: "
                             f"{type(e).__name__}: {e}") from e
        finally:
            if added:
                with contextlib.suppress(ValueError):
                    sys.path.remove(folder)
            for name in set(sys.modules) - before:
                if _module_file(name, folder) is not None:
                    _HELPER_MODULES[name] = folder
        laws, inits = {}, {}
        for nm in dir(mod):
            fn = getattr(mod, nm)
            if not callable(fn) or nm.startswith("_") or getattr(fn, "__module__", "") != \
                    mod.__name__:
                continue
            if isinstance(fn, type) or hasattr(fn, "py_func"):
                continue        # a class (a jitclass) or a numba function: a helper, not a law
            if nm.startswith("init_"):
                inits[nm[5:]] = fn
            else:
                laws[nm] = fn
        compiled, why = {}, {}
        siblings = [f for f in vars(mod).values() if callable(f) and
                    getattr(f, "__module__", "") == mod.__name__]
        if compile is not False:
            r = self.robot
            # the file's content (a copy kept its size and time: cp -p, tar, rsync -t), and
            # that of the modules beside it that it imported (a law may be all in mylib.py)
            digest = hashlib.sha256(path.read_bytes())
            for name in _helpers_of(folder):
                helper = _module_file(name, folder)
                if helper is not None:
                    digest.update(name.encode() + b"\0" + helper.read_bytes())
            file_key = (str(path.resolve()), digest.hexdigest())
            for nm, fn in laws.items():
                size = gain_size(nm, r) if nm in MODE_TABLE else r.dof
                try:
                    compiled[nm] = compile_law(fn, r, size, siblings, key=file_key + (nm,))
                except LawCompileError as e:
                    if compile is True:
                        raise InputError(f"{path}: {e}") from None
                    why[nm] = str(e)
        # nothing above changed the simulator: a refusal leaves it as it was
        for nm in laws:                 # (a law replaced: an init of the old file's goes too)
            if nm not in inits:
                self.user_inits.pop(nm, None)
        self.user_inits.update(inits)
        for nm in laws:
            self._law_siblings[nm] = siblings
        self.user_laws.update(laws)
        for nm in laws:
            self.compiled_laws.pop(nm, None)
        self.compiled_laws.update(compiled)
        for nm, msg in why.items():
            first = msg.splitlines()[0]
            self.events.append((self.t, f"law {nm} runs in Python: {first}"))
            if self.warn:
                warnings.warn(f"law {nm} runs in Python: {first}", LawInPythonWarning,
                              stacklevel=2)
        return sorted(laws) + sorted(f"init_{k}" for k in inits)

    def _report(self, msg):
        self.events.append((self.t, msg))
        if self.warn:
            warnings.warn(msg, RuntimeWarning, stacklevel=3)

    def state_constants(self):
        """The members of a law's state that stay put while a mode runs: mode, the limits
        (read-only copies: a law cannot change the settings through its state), obstacles,
        line and the law's own ``data``."""
        def ro(a):
            a = np.array(a, float)
            a.flags.writeable = False
            return a
        r = self.robot
        return {"mode": self.mode, "qmin": ro(self.q_min), "qmax": ro(self.q_max),
                "dqmax": ro(self.dq_max), "ddqmax": ro(self.ddq_max), "taumax": ro(r.tau_max),
                "dxmax": self.dx_max, "ddxmax": self.ddx_max, "wmax": self.w_max,
                "sbound": self.sbound, "obstacles": list(self.obstacles),
                "line": self.line, "data": self._user_data}

    def _call_user(self, fn, init=False, sp=None, buf=None, layout=None, constants=None):
        r = self.robot
        if sp is None:
            sp = self._plan.setpoints(np.array([self.t - self._mode_t0]))
            sp = tuple(a[0] for a in sp)
        kp, kv = self.gains.of(self.mode)
        st = ServoState(self, *sp, kp, kv, buf=buf, layout=layout, constants=constants)
        self._last_state = st
        try:
            self.in_python_law = True       # LiveSim.interrupt_law raises only in here
            try:
                out = fn(st)
            finally:
                self.in_python_law = False
            if init:
                return None
            if out is None:
                raise ValueError(f"returned None (a path without a return?): a law returns "
                                 f"the torque, ({r.dof},) N m")
            tau = as_float("the torque it returned", out)   # (not text, bools, complex)
            if tau.shape != (r.dof,):
                raise ValueError(f"returned shape {tau.shape}, expected ({r.dof},)")
            if not math.isfinite(tau @ tau) and not np.isfinite(tau).all():
                raise ValueError(f"returned non-finite torque {tau.tolist()}")
            return tau
        except (Exception, SystemExit, KeyboardInterrupt) as e:
            # sys.exit() or a KeyboardInterrupt raised by the law is the law's failure; a real
            # Ctrl-C (Python's own SIGINT handler, or the CLI's Interrupted) stops the run
            from .recording import Interrupted
            if isinstance(e, KeyboardInterrupt) and (
                    isinstance(e, Interrupted) or
                    signal.getsignal(signal.SIGINT) is signal.default_int_handler):
                raise
            self._fail_user(fn, f"{type(e).__name__}: {e}{_where(e, fn)}",
                            traceback.format_exc(limit=-3))
            return None

    def _fail_user(self, fn, why, tb=""):
        """Report a user law's failure (mode, tick, why) and switch to float. A failing
        float law of the user's own (or its init) is unloaded first: float is where a
        failure goes, so pumasim's own float (tau = G) takes its place."""
        tick = int(round(self.t / self.dt))
        own = self.mode == "float" and ("float" in self.user_laws or
                                        "float" in self.user_inits)
        msg = (f"user law {getattr(fn, '__name__', fn)} of mode {self.mode} failed "
               f"at tick {tick} (t = {self.t:.3f} s): {why}; switching to " +
               ("pumasim's own float (tau = G; the file's float law and init are unloaded)" if own
                else "float"))
        if own:
            for laws in (self.user_laws, self.user_inits, self.compiled_laws):
                laws.pop("float", None)
        self._law_failures = (self._law_failures[0] + 1, msg)
        self._report(f"{msg}\n{tb}" if tb else msg)
        self.set_mode("float")

    # -- running ----------------------------------------------------------------------------
    def _checked_gains(self, mode):
        """kp, kv of a built-in mode as the compiled loop needs them (sim.gains may have been
        edited by hand): float64 (size,), finite, >= 0."""
        if mode not in self.gains:
            raise InputError(f"sim.gains[{mode!r}] must be a pair (kp, kv)")
        return list(self.gains._checked(mode, self.gains[mode]))

    def _arrays(self):
        r = self.robot
        md = r.model
        _checked_obstacles(self.obstacles, r)      # (the list may have been appended to)
        _checked_line(self.line, r)
        obst = np.array([list(c) + [rad] for c, rad in self.obstacles], float).reshape(-1, 4)
        line = np.zeros(6) if self.line is None else np.r_[self.line[0], self.line[1]].astype(float)
        lim = np.array([self.dx_max, self.w_max, self.sbound, self.rho0, self.eta,
                        self.kv_null, self.kp_null])
        return obst, line, lim

    def closed_form(self):
        """The robot's closed-form dynamics, which the physics calls in place of the general
        kernels (pumasim._closedform: planar arms), or None."""
        from ._closedform import closed_form
        return closed_form(self.robot)

    def _closed_for(self, P):
        """The closed-form dynamics the loop is given with the Physics record P (its flag)."""
        return self.closed_form() if P.flags[sk.FLAG_CLOSED_FORM] else None

    def physics_record(self, closed_form=True):
        """The compiled loop's Physics record, from the (validated) settings. ``closed_form``:
        whether the physics calls the robot's closed-form dynamics when it has one
        (:meth:`closed_form`; derived on first use): the loop must then be given it."""
        spring = np.zeros(8)
        if self.spring is not None:
            b, pt, dest, k = self.spring
            spring = np.r_[b, pt, dest, k].astype(float)
        on = {"friction": self.friction, "torque_limits": self.torque_limits,
              "joint_stops": self.joint_stops,
              "joint_limit_potential": self.joint_limit_potential,
              "spring": self.spring is not None,
              "closed_form": closed_form and self.closed_form() is not None}
        flags = np.array([on[name] for name in sk.PHYSICS_FLAGS], np.bool_)
        def f(a, dtype):          # one type for the compiled loop: writable, contiguous
            return np.array(a, dtype)
        return sk.Physics(f(self.viscous, float), f(self.coulomb, float), f(self.static, float),
                          f(self.q_min, float), f(self.q_max, float),
                          f(self.robot.model.tau_max, float),
                          np.array([self.jl_q0, self.jl_kj], float), spring, flags,
                          float(self.dt), int(self.substeps), float(self.dq_bound))

    def law_record(self, mode, kp, kv, compiled=None, mode_time0=0.0):
        """The compiled loop's Law record: a built-in mode, or a compiled user law."""
        obst, line, lim = self._arrays()
        kp, kv = np.array(kp, float), np.array(kv, float)    # writable, contiguous: one type
        qn = np.array(self.q_null, float)
        n_off = len(sk.STATE_FIELDS)
        if compiled is None:
            return sk.Law(law_flags(mode), kp, kv, lim, np.array(self.dq_max, float), qn, obst,
                          line, 0, np.zeros(3, np.int64), np.zeros(1), np.zeros(n_off, np.int64),
                          float(mode_time0))
        S = self._state_buffer(compiled, mode, kp, kv)
        return sk.Law(np.zeros(8, np.int64), kp, kv, lim, np.array(self.dq_max, float), qn, obst,
                      line, 1, compiled.need, S, compiled.off, float(mode_time0))

    def _state_buffer(self, compiled, mode, kp, kv):
        """The compiled law's state buffer of this mode entry: its static fields written
        now, ``data`` kept from tick to tick (what init_<mode> wrote when the mode was
        entered, else zero)."""
        key = (mode, self._entry, id(compiled))
        off = dict(zip(sk.STATE_FIELDS, compiled.off))
        if getattr(self, "_state_key", None) != key:
            self._state_key = key
            self._state_buf = np.zeros(compiled.size)
            seed = getattr(self, "_data_seed", None)
            if seed is not None and seed[0] == key[:2]:     # (what init_<mode> wrote)
                self._state_buf[off["data"]:off["data"] + DATA_SIZE] = seed[1]
        S = self._state_buf
        S[off["dt"]] = self.dt
        for name, v in (("kp", kp), ("kv", kv), ("qmin", self.q_min), ("qmax", self.q_max),
                        ("dqmax", self.dq_max), ("ddqmax", self.ddq_max),
                        ("taumax", self.robot.model.tau_max)):
            S[off[name]:off[name] + len(v)] = v
        for name, v in (("dxmax", self.dx_max), ("ddxmax", self.ddx_max), ("wmax", self.w_max),
                        ("sbound", self.sbound)):
            S[off[name]] = v
        return S

    def step(self, keep=True):
        """Advance one servo tick; returns the recording of that tick."""
        return self.run(self.dt, keep=keep, _ticks=1)

    def run_ticks(self, ticks, keep=True, _sink=None):
        """Advance ``ticks`` servo ticks (as :meth:`run`)."""
        if not (isinstance(ticks, (int, np.integer)) and not isinstance(ticks, bool) and
                ticks >= 0):
            raise InputError(f"ticks must be an integer >= 0, got {ticks!r}")
        return self.run(ticks * self.dt, keep=keep, _ticks=int(ticks), _sink=_sink)

    max_recording_bytes = 2 * 1024 ** 3    # a run's recording in memory; beyond: out= streams

    def recording_bytes(self, ticks):
        """Bytes of memory the recording of ``ticks`` servo ticks takes."""
        r = self.robot
        rows = -(-int(ticks) // self.record_every)
        return rows * 8 * row_width(r.dof, r.m)

    def run(self, duration, progress=False, out=None, keep=True, _ticks=None, _sink=None):
        """Run for ``duration`` seconds of simulated time; returns the Recording of this run
        (also kept, appended, in ``sim.recording`` unless ``keep=False``, which long live
        sessions use to bound memory). A zero duration returns an empty recording.

        ``out``: also save it there; the ticks stream to ``<out>.part`` while the run goes
        (so a killed process leaves them), and ``out`` is written all or nothing at the end.
        A recording larger than ``max_recording_bytes`` is refused up front (the message
        gives the size) unless ``out`` is given: then it only streams to the file and the
        returned recording holds the last chunk (``meta["streamed"]`` is the file).

        Ctrl-C (and SIGTERM / SIGHUP in the CLI) ends the run: what was recorded is kept
        and saved (status "interrupted"), then the interrupt goes on. Raises SimulationError
        (with the recording so far, status "diverged") when the simulation diverges; a user
        law that failed gives status "law failed".

        ``_sink(rec)``: also given each piece of the recording as it is kept, with signals
        held (``LiveSim``'s gather: a signal between the run's end and the caller's keeping
        of its recording lost it)."""
        from .recording import RecordingStream, format_of
        if _ticks is None:
            _ticks = _tick_count(duration, self.dt)
        if out is not None:
            format_of(out)
        # a setting, gain or law array refused: before any file or state changes (the
        # first chunk uses these records)
        first_records = self._records() if _ticks else None
        need = self.recording_bytes(_ticks)
        in_memory = need <= self.max_recording_bytes
        if not in_memory and out is None:
            raise InputError(
                f"a {_ticks * self.dt:g} s run records {_size(need)}, over the limit of "
                f"{_size(self.max_recording_bytes)} (sim.max_recording_bytes): record "
                f"every k-th tick (Simulator(record_every=k)), run shorter pieces, or give "
                f"out= to stream it to a file")
        r = self.robot
        run_meta = {"dt": self.dt, "substeps": self.substeps, "friction": int(self.friction),
                    "torque_limits": int(self.torque_limits)}
        failures0 = self._law_failures[0]
        # a first compile says so (before a progress bar): the loop with the law's parts
        # (as _run_chunk runs it), or a Python law's tick
        compiled = self.compiled_laws.get(self.mode) if self.mode in self.user_laws else None
        if self.mode in self.user_laws and compiled is None:
            from ._warm import announce
            announce(groups=("python",), kernels=(sk.python_tick, sk.servo_state,
                                                  sk.physics_tick))
        else:
            announce_loop(loop_functions(compiled.fn if compiled else None,
                                         self.closed_form()))
        chunks, err, stop, stream = [], None, None, None
        bar = None
        done = 0

        def commit(rec, ticks):
            """Keep a piece of the run: its rows (streamed, and in memory) and its ticks. The
            chunks call it with the simulator's state already advanced past those ticks, with
            signals held (a signal between the two lost a chunk's rows: 4096 ticks)."""
            nonlocal chunks, done
            if stream is not None:
                stream.append(rec)
            chunks = chunks + [rec] if in_memory else [rec]
            done += ticks
            if _sink is not None and len(rec):
                _sink(rec)
        if out is not None:         # (refused, or a signal meanwhile: no .part left behind)
            try:
                with signals_held():
                    stream = RecordingStream(out, r.name, r.dof, self.op_robot.m, self.modes,
                                             self.op_robot.x_names, meta=run_meta)
            except BaseException:
                if stream is not None:
                    stream.discard()
                raise
        try:
            if progress:
                from tqdm.auto import tqdm
                bar = tqdm(total=_ticks, unit="tick", desc=f"sim {self.mode}", leave=False)
            from .servostate import kernels_ready
            while done < _ticks:
                nt = min(4096, _ticks - done)
                ready = kernels_ready()
                status = self._run_chunk(nt, commit, first_records)
                first_records = None
                if bar is not None:
                    if kernels_ready() > ready:    # this chunk compiled (or loaded) the loop:
                        bar.reset(total=_ticks)    # its time says nothing of the rate
                        bar.update(done)
                    else:
                        bar.update(nt)
                if status != sk.OK:
                    err = status
                    break
        except BaseException as e:       # Ctrl-C, a signal, an error: keep what was recorded
            stop = e
        finally:
            if bar is not None:
                bar.close()
        rec = None
        try:
            with signals_held():    # what was run is kept, saved and (diverged) put to rest
                rec, msg = self._end_run(chunks, run_meta, in_memory, out, stream, keep, err,
                                         stop, failures0, done)                  # whole
        except BaseException as e:  # (a signal held meanwhile goes on: with the recording)
            if rec is not None:
                with contextlib.suppress(AttributeError):
                    e.recording = rec
            raise
        if stop is not None:
            with contextlib.suppress(AttributeError):
                stop.recording = rec            # for a caller with keep=False
            raise stop
        if err is not None:
            raise SimulationError(msg, recording=rec, tick=int(round(self.t / self.dt)))
        return rec

    def _end_run(self, chunks, run_meta, in_memory, out, stream, keep, err, stop, failures0,
                 done):
        """The end of :meth:`run` (with signals held): the run's Recording and its message;
        kept in ``sim.recording``, saved to ``out``, and after a divergence the arm put to
        rest in float."""
        chunks = [c for c in chunks if len(c)]
        rec = Recording.concatenate(chunks) if chunks else \
            self._rec(self._empty_rec(0), 0, self.mode)
        rec.meta.update(run_meta)
        if not in_memory and stream is not None:
            rec.meta.update({"streamed": str(out), "rows": stream.rows})
        msg = None
        if err is not None:
            tick = int(round(self.t / self.dt))
            msg = (f"simulation diverged at tick {tick} (t = {self.t:.4f} s) in mode "
                   f"{self.mode}: q = {np.round(self.q, 4).tolist()}, dq = "
                   f"{np.round(self.dq, 3).tolist()} (bound {self.dq_bound} rad/s); the "
                   f"recording up to here is kept; the arm is reset to rest in float")
            if not has_own_gains(self.robot.name):
                msg += (f" ({self.robot.name} has no gains of its own: every mode starts at "
                        f"kp 400, kv 40, which may be too stiff for this arm: set "
                        f"sim.gains[{self.mode!r}] = (kp, kv))")
            rec.meta["status"] = "diverged"
            self.events.append((self.t, msg))
        elif stop is not None:
            name = getattr(stop, "name", None) if isinstance(stop, KeyboardInterrupt) else None
            why = (f"interrupted ({name or 'Ctrl-C'})" if isinstance(stop, KeyboardInterrupt)
                   else f"stopped by {type(stop).__name__}: {stop}")
            msg = f"{why} at t = {self.t:.4f} s after {done} ticks"
            rec.meta["status"] = "interrupted"
        elif self._law_failures[0] > failures0:
            msg = self._law_failures[1]
            rec.meta["status"] = "law failed"
        if msg is not None:
            rec.meta["error"] = msg
        if keep and in_memory:
            self._pieces.append(rec)        # (joined when read: a loop of step() was O(n^2))
        if stream is not None and stop is not None and done == 0:
            stream.discard()            # stopped before a tick: nothing to save, FILE alone
        elif stream is not None:
            try:
                if in_memory:
                    stream.close()
                    try:
                        rec.save(out)
                    except OSError as e:        # (the rows stay in the .part: say so)
                        raise SaveError(f"{e}; the ticks are kept in {str(stream.part)!r}") \
                            from None
                    stream.discard()
                else:
                    stream.finish(rec.status, rec.meta.get("error"), meta=rec.meta)
            except OSError as e:
                if stop is None and err is None:
                    raise
                # (an interrupt goes on, a divergence still puts the arm at rest, below; the
                # recording stays in memory: the exception carries it)
                self.events.append((self.t, f"could not save {out}: {e}"))
                if msg is not None:
                    msg = f"{msg}; could not save {out}: {e}"
        if err is not None:
            # at rest where the arm was last finite (no jump to the limits or to zero)
            q = self.q                  # (a state q = ... takes: |q| <= VALUE_MAX)
            if not np.all(np.abs(q) <= VALUE_MAX):
                fin = np.flatnonzero(np.all(np.abs(rec.q) <= VALUE_MAX, axis=1)) \
                    if len(rec) else []
                q = rec.q[fin[-1]] if len(fin) else np.zeros_like(q)
            self.q, self.dq = np.array(q, float), np.zeros_like(q)
            self.set_mode("float")
        return rec, msg

    def _empty_rec(self, N):
        width = {"joint": self.robot.dof, "op": self.robot.m}
        return {f: np.empty((N, width[kind]) if kind else N) for f, kind in RECORD_LAYOUT}

    def _user_x(self, R):
        """The records R with the loop's quaternion x, dx, xd in the user's orientation
        (any leading axes: ticks, runs)."""
        if self._orientation != "quaternion":      # the loop's quaternion x -> the edges'
            o, k = self._orientation, len(self.robot.model.position_axes)
            R["dx"] = ori.dx_from_quaternion(o, R["x"], R["dx"], k)
            R["x"] = ori.x_from_quaternion(o, R["x"], k)
            R["xd"] = ori.x_from_quaternion(o, R["xd"], k)
        return R

    def _rec(self, R, count, mode, goal=None):
        """A Recording of the loop's record arrays ``R``; ``goal``: the command's joint goal
        (default: the current plan's)."""
        code = self.modes.index(mode)
        goal = self._plan.goal if goal is None else goal
        R = self._user_x({k: v[:count] for k, v in R.items()})
        return Recording(**R, mode=np.full(count, code),
                         goal=np.tile(goal, (count, 1)),
                         robot=self.robot.name, mode_names=tuple(self.modes),
                         x_names=tuple(self.op_robot.x_names))

    def _records(self):
        """(P, L, compiled) of the compiled loop for the current mode: the physics and law
        records (Simulator.physics_record, law_record) and its compiled user law (or None);
        L is None for a Python law. Building them checks the settings, gains and the law's
        arrays: :meth:`run` does so before it opens its file (a refusal changes nothing)."""
        mode = self.mode
        compiled = None
        if mode in self.user_laws:
            compiled = self.compiled_laws.get(mode)
            if compiled is None:        # a Python law: its tick keeps the general kernels
                return self.physics_record(closed_form=False), None, None
            kp, kv = self.gains._checked(mode, self.gains.of(mode))   # (edited in place?)
        else:
            kp, kv = self._checked_gains(mode)                      # one compiled signature
        P = self.physics_record()
        return P, self.law_record(mode, kp, kv, compiled, self.t - self._mode_t0), compiled

    def _run_chunk(self, nt, commit, records=None):
        """Run ``nt`` ticks, handing each piece of the recording to ``commit(rec, ticks)``
        (see :meth:`run`) as soon as the state has advanced past it; returns the status.
        ``records``: :meth:`_records` of this moment, if the caller has them."""
        r = self.robot
        every = self.record_every
        k0 = int(round(self.t / self.dt))
        trel = self.t - self._mode_t0 + self.dt * np.arange(nt)
        sp = self._plan.setpoints(trel)
        sp_end = int(np.searchsorted(trel, self._plan.end, side="right")) \
            if math.isfinite(self._plan.end) else nt + 1
        first = (-k0) % every
        mode = self.mode
        P, L, compiled = self._records() if records is None else records
        if L is None:
            return self._run_python(nt, sp, every, k0, P, commit)
        q, dq = self.q.copy(), self.dq.copy()
        # record indexes are aligned to the global tick count
        args = (r.kernel_model, P, L, loop_functions(compiled.fn if compiled else None,
                                                     self._closed_for(P)),
                _setpoints(sp, sp_end), q, dq, float(self.t), 1,
                sk.Record(*self._scratch_rec(nt)), self.work_arrays())
        prepare_loop(*args)         # a first compile (outside the hold: Ctrl-C stays prompt)
        stop = why = None
        if compiled is None:
            with signals_held():    # a signal meanwhile waits until the chunk is kept
                status, done, _ = run_loop(*args)
                self._keep_chunk(q, dq, first, every, done, mode, commit)
        else:                       # on a thread of its own, watched (a law may never return)
            status, done, q, dq, stop, why = self._run_watched(args, compiled, q, dq)
            with signals_held():    # (the chunk kept and the law failed, whole)
                self._keep_chunk(q, dq, first, every, done, mode, commit)
                if why is not None:
                    self._fail_user(compiled.python, why)       # (the arm floats)
        if stop is not None:
            raise stop
        if why is not None:
            return sk.OK            # (LiveSim's Ctrl-C: time goes on, in float)
        if status >= sk.LAW_FAILED:
            # the compiled law failed at tick `done`: run it in Python there for the real
            # error (reported, the mode becomes float), then the rest of the chunk in float
            spk = tuple(a[done] for a in sp)
            off = compiled.off[sk.F_DATA]
            const = dict(self.state_constants(),     # (the compiled law's data, as a dict)
                         data=LawData(enumerate(self._state_buf[off:off + DATA_SIZE].tolist())))
            if self._call_user(compiled.python, sp=spk, constants=const) is not None:
                code = status - sk.LAW_FAILED
                why = FAILURES.get(code, f"failed ({code})")
                if code == FAIL_RAISED:     # (the same law in Python did not raise)
                    why += (" that the same law in Python does not (compiled, state.data is "
                            "64 floats, not a dict, and an index past an array raises)")
                self._fail_user(compiled.python, f"the compiled law {why}")
            return self._run_chunk(nt - done, commit)
        return status

    def _keep_chunk(self, q, dq, first, every, done, mode, commit):
        """A compiled chunk's first ``done`` ticks: the state after them (q, dq), the time,
        and their rows, handed to ``commit``."""
        R2 = self._gather(first, every, done)
        self._q, self._dq = q, dq           # (may be non-finite after a divergence)
        self.t = self.t + done * self.dt
        commit(self._rec(R2, len(R2["t"]), mode), done)

    LAW_GRACE_S = 1.0   # after an interrupt, how long a compiled law's chunk may take to end

    def _run_watched(self, args, compiled, q, dq):
        """``run_loop(*args)`` of a compiled user law, on a thread of its own while this one
        waits: a law that never returns (an endless loop) cannot be stopped in compiled code,
        and Ctrl-C had no effect (a Jupyter kernel to restart, its recordings lost).

        Returns (status, ticks done, q, dq, the interrupt or None, the law's failure or
        None). An interrupt (Ctrl-C, the CLI's SIGTERM) or ``law_cancel`` while the chunk
        runs gives it LAW_GRACE_S s to end (more interrupts meanwhile do not shorten it); if
        it does not, it is left running (into buffers of its own: the simulator takes new
        ones), and what it completed is kept: its ticks up to the last two recorded, and the
        state it recorded there (none: the state before the chunk). The interrupt goes on;
        ``law_cancel`` (LiveSim's Ctrl-C) fails the law and time goes on, in float."""
        scratch = self._scratch
        scratch["t"][:] = np.nan            # (each tick writes its t: how far it got)
        box, ended = [], threading.Event()

        def work():
            try:
                box.append(run_loop(*args))
            except BaseException as e:      # (to be raised here, in the caller's thread)
                box.append(e)
            finally:
                ended.set()
        self.law_cancel.clear()
        # (waited for with an Event: a Thread.join cut by Ctrl-C marks the thread ended)
        th = threading.Thread(target=work, name=f"pumasim law {compiled.name}", daemon=True)
        stop = None
        try:
            try:
                with signals_held():        # (a signal in Thread.start: raised, caught, below)
                    th.start()
            except RuntimeError:            # (no thread to be had: the chunk runs here,
                with signals_held():        # unwatched; a signal held meanwhile is caught
                    work()                  # below, the chunk ended)
            while not ended.wait(0.05) and not self.law_cancel.is_set():
                pass
        except BaseException as e:          # (raised by a signal handler, in Python here)
            stop = e
        stop = _wait_grace([ended], self.LAW_GRACE_S, stop)
        out = None
        try:
            with signals_held():            # (done whole: a signal waits, then goes on)
                out = self._watched_end(box, scratch, q, dq, stop is None)
        except BaseException as e:
            if out is None:
                raise
            stop = e
        return out[:4] + (stop,) + out[4:]

    def _watched_end(self, box, scratch, q, dq, quiet):
        """The end of :meth:`_run_watched`: (status, done, q, dq, the law's failure or None)
        of the chunk that ended (``box``), or of the one left running."""
        cancel = self.law_cancel.is_set()
        self.law_cancel.clear()
        if box and isinstance(box[0], BaseException):
            raise box[0]
        if box:
            status, done, _ = box[0]
            why = "it was stopped from outside (Ctrl-C at the prompt, or a mode change " \
                "that could not wait)" if cancel and quiet else None
            return status, done, q, dq, why
        # still running: drop its buffers (it writes into them) and keep what it completed
        self._W = None
        self._state_key = None
        k = int(np.count_nonzero(np.isfinite(scratch["t"])))
        done = max(k - 2, 0)        # (rows below the newest one are complete)
        if done:
            q, dq = scratch["q"][done].copy(), scratch["dq"][done].copy()
        else:                       # (q, dq are the thread's: the state before the chunk)
            q, dq = self._q.copy(), self._dq.copy()
        t_stuck = self.t + max(k - 1, 0) * self.dt
        why = (f"it did not return within {self.LAW_GRACE_S:g} s of the interrupt (an "
               f"endless loop, or a tick that slow?), at t = {t_stuck:.3f} s or just after; "
               f"the ticks up to there are kept; its thread runs on, a core busy, until the "
               f"law returns (an endless loop: until Python exits; restart the kernel to free "
               f"it; with compile=False Ctrl-C stops a Python law at once)")
        return sk.OK, done, q, dq, why

    def work_arrays(self):
        """The compiled loop's scratch arrays (allocated once per simulator)."""
        if getattr(self, "_W", None) is None:
            self._W = sk.work(self.robot.dof, self.robot.m)
        return self._W

    # the compiled loop records every tick of a chunk into a scratch buffer; _gather keeps
    # every k-th, aligned to the global tick count
    def _scratch_rec(self, nt):
        self._scratch = self._empty_rec(nt)
        s = self._scratch
        return tuple(s[f] for f in RECORD_FIELDS)

    def _gather(self, first, every, done):
        s = self._scratch
        return {k: v[first:done:every] for k, v in s.items()}

    def _python_layout(self, mode):
        """The state layout of a Python law (cached per law)."""
        fn = self.user_laws[mode]
        lay = self._py_layouts.get(mode)
        if lay is None or lay[0] is not fn:
            size = gain_size(mode, self.robot) if mode in MODE_TABLE else self.robot.dof
            lay = (fn, PythonLawLayout([fn, *self._law_siblings.get(mode, ())], self.robot,
                                       size))
            self._py_layouts[mode] = lay
        return lay[1]

    def _run_python(self, nt, sp, every, k0, P, commit):
        """A chunk of a Python law: per tick, the law on a state computed in one compiled
        call, then one compiled call for the torque limits, the record, the physics and the
        next tick's state (pumasim.servostate)."""
        r = self.robot
        fn = self.user_laws[self.mode]
        mode = self.mode
        goal = self._plan.goal              # (the plan changes if the law fails)
        lay = self._python_layout(mode)
        size = lay.shapes["kp"][0]
        try:          # the buffer's copy (the law reads sim.gains through its state)
            kp, kv = self.gains._checked(mode, self.gains.of(mode))
        except InputError:
            kp = kv = np.zeros(size)
        L = self.law_record(mode, kp, kv, lay, self.t - self._mode_t0)
        SP = _setpoints(sp, nt + 1)
        S = self._empty_rec(nt)
        R = sk.Record(*(S[f] for f in RECORD_FIELDS))
        K, W = r.kernel_model, self.work_arrays()
        t0, dt = self.t, self.dt
        fill_state(K, L, self._q, self._dq, float(t0), float(t0 - self._mode_t0), SP, 0, W)
        constants = self.state_constants()

        def part(rows):
            sel = slice((-k0) % every, rows, every)
            return self._rec({a: v[sel] for a, v in S.items()}, len(S["t"][sel]), mode, goal)
        tcol = S["t"]
        kept = False            # (each piece is kept once, with signals held)

        def keep(rec, ticks):
            nonlocal kept
            with signals_held():
                commit(rec, ticks)
                kept = True

        try:
            for k in range(nt):
                self._t = t0 + k * dt
                tcol[k] = math.nan      # (set by the tick: it ran, if a signal follows it)
                tau = self._call_user(fn, sp=_IN_BUFFER, buf=L.state, layout=lay,
                                      constants=constants)
                if tau is None:
                    # the law failed at this tick (reported; the mode is now float): keep
                    # the ticks recorded so far and run the rest of the chunk in float
                    keep(part(k), k)
                    return self._run_chunk(nt - k, commit)
                code = python_tick(K, P, L, SP, k, self._q, self._dq, float(self._t),
                                   np.ascontiguousarray(tau), R, W)
                if code == sk.TAU_NONFINITE:       # (refused before its row, as compiled)
                    keep(part(k), k)
                    return sk.DIVERGED
                self._t = t0 + (k + 1) * dt
                if code != sk.OK:
                    keep(part(k + 1), k + 1)
                    return code
            keep(part(nt), nt)
        except BaseException:
            # Ctrl-C or a signal inside the law or between ticks: keep the ticks the state
            # has advanced past (those recorded), then let it go on. A signal that came
            # during a tick's compiled call lands right after it: the tick ran (its row is
            # written, q and dq moved) though t was not advanced yet
            if not kept:
                with signals_held():
                    k = int(round((self._t - t0) / dt))
                    if k < nt and not math.isnan(tcol[k]):
                        k += 1
                        self._t = t0 + k * dt
                    commit(part(k), k)
            raise
        return sk.OK


def course_circle(mode="proj2"):
    """The course's circle path: proj2 at a constant angle rate (one revolution in 5 s, and
    on), proj3 three revolutions with parabolic blends (tf = 20 s, tb = 5 s)."""
    c = CIRCLE
    if mode == "proj2":
        prof = ConstantRate(c["rate"])
    else:
        prof = LSPB(0.0, 2 * math.pi * c["revolutions_proj3"], tf=c["tf_proj3"],
                    amax=c["amax_proj3"])
    return Circle(c["centre"], c["radius"], c["start_angle"], "ccw", prof, alpha=c["alpha"])


def proj1_goal(robot):
    """proj1's goal: the joint angles that put the tip exactly at the circle's start
    (0.8, 0.35, alpha 0), elbow down (the course's qd = (0.096, 0.967, -1.061) rad is this
    branch rounded; it puts the tip 3.4 mm away)."""
    if robot.model.opspace != "planar":
        raise InputError(f"proj1's default goal is the start of the course's circle, a pose "
                         f"(x, y, alpha) of a planar arm such as puma3; {robot.name}'s x is "
                         f"({', '.join(robot.x_names)}): give proj1 a joint goal "
                         f"(proj1 q1 .. q{robot.dof}), or use robot puma3")
    c = CIRCLE
    start = np.array([c["centre"][0] + c["radius"] * math.cos(c["start_angle"]),
                      c["centre"][1] + c["radius"] * math.sin(c["start_angle"]), c["alpha"]])
    return robot.ik(start, elbow="down")


def _apply_settings(sim, settings):
    """simulate_batch's ``settings``: each through sim.settings (the table's validation)."""
    if settings is None:
        return
    if not isinstance(settings, dict) or not all(isinstance(k, str) for k in settings):
        raise InputError(f"settings must be a dict of setting names to values (such as "
                         f"{{'kvnull': 5.0}}), got {settings!r}")
    todo = list(settings.items())
    while todo:                 # (in any order: a rule between two of them, kpnull <= kvnull /
        later = []              # dt or qmin < qmax, is tried again after the others)
        for name, value in todo:
            try:
                sim.settings.set(name, value)
            except AttributeError as e:     # (unknown, or a live session's own)
                raise InputError(str(e)) from None
            except InputError as e:
                if getattr(e, "rule", None) is None:
                    raise
                later.append((name, value, e))
        if len(later) == len(todo):
            raise later[0][2]
        todo = [(name, value) for name, value, _ in later]


def batch_runs(mode, q0=None, dq0=None, kp=None, kv=None, controller=None):
    """N, the number of runs of a :func:`simulate_batch` call (the largest leading size of its
    per-run arguments); InputError when they disagree, when ``mode`` is not a built-in one
    (without ``controller``), or when a mode that plans from the initial state gets several."""
    if controller is None and mode not in MODES:
        raise InputError(f"simulate_batch runs built-in modes or the compiled laws of a "
                         f"controller=FILE; unknown {mode!r}")
    def shape(name, a):
        try:
            return np.shape(a)
        except ValueError:          # (numpy refuses ragged rows)
            raise InputError(f"{name}'s rows have different lengths: one row a run, each "
                             f"of the same length") from None
    s0 = () if q0 is None else shape("q0", q0)
    sizes = [s0[0] if len(s0) >= 2 else 1]
    for name, a in (("kp", kp), ("kv", kv), ("dq0", dq0)):
        sa = () if a is None else shape(name, a)
        if len(sa) == 2:
            sizes.append(sa[0])
    N = max(sizes)
    if min(sizes) == 0:
        raise InputError(f"a batch needs at least one run: a per-run argument has 0 rows "
                         f"(sizes {sizes})")
    if any(s not in (1, N) for s in sizes):
        raise InputError(f"batch sizes disagree: {sizes}")
    if sizes[0] > 1 and mode not in MODE_TABLE:
        raise InputError(f"mode {mode} (a law of your own) has its setpoints qd, xd from the "
                         f"state it starts in (its x, or a goal's q and the start's x): one "
                         f"for the whole batch, so give one q0 (a per-run start: a law named "
                         f"after a built-in mode whose plan does not use it, such as proj2)")
    if sizes[0] > 1 and MODE_TABLE[mode].uses_start:
        raise InputError(f"mode {mode} plans from the initial state: give one q0 for the "
                         f"whole batch")
    return N


def simulate_batch(robot, mode, *goal, duration=5.0, kp=None, kv=None, q0=None, dq0=None,
                   dt=0.002, substeps=1, friction=True, torque_limits=True, joint_stops=False,
                   record_every=5, dq_bound=100.0, controller=None, client=None,
                   threads=None, settings=None):
    """Run N simulations of one mode at once (different gains and/or initial states), with
    the same physics and laws as :class:`Simulator` (the same compiled loop).

    ``mode``: a built-in mode, or with ``controller`` (a law file) a law of that file that
    numba compiles (it must: a batch runs no Python per tick); a law named after a built-in
    mode keeps that mode's plan.

    ``kp``, ``kv``: (N, size) or (size,); ``q0``, ``dq0``: (n,) or (N, n). Returns a dict of
    arrays with a leading run axis: t (T,), q, dq, tau, qd (N, T, n), x, dx, xd (N, T, m),
    status (N,) and ticks (N,) completed. A status is 0 (ok), 1 (diverged), 2 (NOT_RUN: not
    run, the batch was interrupted first) or, for a compiled law that failed (the run stops
    there), 16 + the failure's code: 17 it raised, 18 it returned the wrong shape, 19 a
    non-finite torque (``pumasim.servostate.FAILURES``).

    Ctrl-C (or a signal the CLI turns into an exception) stops the batch at once: no run
    starts after it, the runs under way get ``Simulator.LAW_GRACE_S`` to end, and the
    exception carries ``.result``, this dict of what was run (the rest NaN, status 2, 0
    ticks); a compiled law that never returns is left running in its thread, and a note
    on the exception says so. With ``client``, the chunks back so far.

    ``client``: a ``dask.distributed.Client``: the runs go in chunks to its workers, each
    chunk one call of this function there; the result is the same, in the same order
    (pumasim._dask; needs the ``dask`` extra). Each chunk runs on one thread of its worker
    (the workers' threads are the parallelism).

    ``threads``: how many threads run the runs locally (default: one per core).

    ``settings``: ``{name: value}`` of :data:`pumasim.settings.SETTINGS` for every run, as
    ``sim.settings.NAME = value`` would set them (validated the same way; after
    ``friction=``, ``torque_limits=`` and ``joint_stops=``), e.g. ``{"kvnull": 5.0,
    "sbound": 0.02}``.
    """
    N = batch_runs(mode, q0, dq0, kp, kv, controller)
    if mode in MODE_TABLE and MODE_TABLE[mode].line:
        raise InputError(f"simulate_batch cannot run mode {mode}: it needs a line "
                         f"(Simulator.line), which a batch has no way to give")
    duration, dt = check_duration(duration), check_dt(dt)
    record_every = check_record_every(record_every)
    if threads is not None and (isinstance(threads, bool) or
                                not isinstance(threads, (int, np.integer)) or threads < 1):
        raise InputError(f"threads must be an integer >= 1 (or None: one per core), "
                         f"got {threads!r}")
    sim = Simulator(robot, dt=dt, friction=friction, torque_limits=torque_limits,
                    joint_stops=joint_stops, substeps=substeps, dq_bound=dq_bound)
    _apply_settings(sim, settings)          # (refused here, before any worker is asked)
    r = sim.robot
    compiled = None
    if controller is not None:              # (here too with client=: a law that does not
        sim.warn = False                    # compile is refused at once, not per chunk)
        sim.load_controller(controller)
        compiled = sim.compiled_laws.get(mode)
        if compiled is None:
            why = [m for _, m in sim.events if m.startswith(f"law {mode} runs in Python")]
            raise InputError(f"{controller}: a batch runs compiled laws only: " +
                             (why[0].split(": ", 1)[1] if why else
                              f"the file has no law {mode!r}; its laws: "
                              f"{', '.join(sorted(sim.user_laws))}"))
    size = gain_size(mode, r) if mode in MODE_TABLE else r.dof

    def rows(a, default, width, name):
        """(N, width): a row for every run, or one for all (checked as a Simulator would)."""
        A, bs = check_vec(name, default if a is None else a, width)
        if len(bs) > 1 or len(A) not in (1, N):
            raise InputError(f"{name} must have shape ({width},) or ({N}, {width}) (one row "
                             f"a run), got shape {np.shape(a)}")
        return np.array(np.broadcast_to(A, (N, width)))      # a writable copy: one signature

    Q0 = rows(q0, np.zeros(r.dof), r.dof, "q0")
    DQ0 = rows(dq0, np.zeros(r.dof), r.dof, "dq0")
    sim.reset(Q0[0])
    dkp, dkv = sim.gains.of(mode)

    def gain_rows(a, default, label):
        if a is None:
            return np.array(np.broadcast_to(default, (N, size)))
        if np.ndim(a) > 2 or np.size(a) == 0:
            raise InputError(f"{label} must have shape ({size},) or ({N}, {size}) (one row a "
                             f"run), got shape {np.shape(a)}")
        a = np.asarray(a, dtype=object) if not isinstance(a, np.ndarray) else a
        per_run = a.reshape(-1, a.shape[-1]) if np.ndim(a) == 2 else [a]
        checked = [check_gains(label, g, size, mode) for g in per_run]
        return np.array(np.broadcast_to(np.array(checked), (N, size)))

    KP, KV = gain_rows(kp, dkp, "kp"), gain_rows(kv, dkv, "kv")
    sim.set_mode(mode, *goal)               # (the goal checked here too with client=)
    if client is not None:
        if not callable(getattr(client, "submit", None)):
            raise InputError(f"client must be a dask.distributed.Client, got {client!r}")
        kw = {k: v for k, v in locals().items() if k in _BATCH_KW}
        kw["threads"] = 1                   # a chunk a worker thread
        from ._dask import simulate_batch_dask
        kw.pop("controller")
        law = None if controller is None else law_files(controller)
        return simulate_batch_dask(client, robot, mode, goal, kw, N, law=law,
                                   run=simulate_batch)
    seeds = None
    if compiled is not None and mode in sim.user_inits:
        seeds = []                          # (init_<mode> of each run, in Python, here: its
        for k in range(N):                  # start, gains and a data dict of its own)
            sim.q, sim.dq = Q0[k], DQ0[k]
            sim.gains[mode] = (KP[k], KV[k])
            seeds.append(sim._init_data(mode, fresh=True))
    nt = _tick_count(duration, dt)
    nrec = len(range(0, nt, record_every))
    n, m = r.dof, r.m
    # the records, and the setpoints of every tick (q, dq, ddq, x, dx, ddx), in memory
    need = N * nrec * 8 * row_width(n, m) + nt * 8 * (3 * n + 3 * m + 1)
    if need > Simulator.max_recording_bytes:
        raise InputError(f"{N} run{'s' * (N > 1)} of {duration:g} s need {_size(need)}, "
                         f"over the limit of {_size(Simulator.max_recording_bytes)} "
                         f"(Simulator.max_recording_bytes): record every k-th tick "
                         f"(record_every=k), fewer or shorter runs, or split the batch")
    trel = dt * np.arange(nt)
    sp = sim._plan.setpoints(trel)
    sp_end = int(np.searchsorted(trel, sim._plan.end, side="right")) \
        if math.isfinite(sim._plan.end) else nt + 1
    width = {"joint": n, "op": m}
    out = {f: np.full((N, nrec, width[kind]) if kind else (N, nrec), np.nan)   # NaN after a stop
           for f, kind in RECORD_LAYOUT}
    status = np.full(N, NOT_RUN, np.int64)
    done = np.zeros(N, np.int64)
    K, P = r.kernel_model, sim.physics_record()
    SP = _setpoints(sp, sp_end)
    law = loop_functions(None if compiled is None else compiled.fn, sim._closed_for(P))

    def args_of(k, W):
        q, dq = Q0[k].copy(), DQ0[k].copy()
        L = sim.law_record(mode, KP[k], KV[k], compiled)
        if compiled is not None:                    # each run its own state buffer
            L = L._replace(state=L.state.copy())
            if seeds is not None:
                o = compiled.off[sk.F_DATA]
                L.state[o:o + DATA_SIZE] = seeds[k]
        return (K, P, L, law, SP, q, dq, 0.0, record_every,
                sk.Record(*(out[a][k] for a in RECORD_FIELDS)), W)

    def run(k, W):
        status[k], done[k], _ = run_loop(*args_of(k, W))

    prepare_loop(*args_of(0, sk.work(n, m)))    # a first compile here (Ctrl-C stays prompt)
    workers = max(1, min(int(threads) if threads is not None else os.cpu_count() or 1, N))
    trec = np.arange(0, nt, record_every) * dt      # (as the loop computes each row's t)

    def finish(o):              # x, dx, xd in the robot's orientation, as a recording
        return sim._user_x(dict(o, t=trec))
    _run_batch(run, n, m, N, workers, out, status, done, finish)
    out = finish(out)
    out["status"], out["ticks"] = status, done
    return out


_BATCH_KW = ("duration", "kp", "kv", "q0", "dq0", "dt", "substeps", "friction",
             "torque_limits", "joint_stops", "record_every", "dq_bound", "controller",
             "threads", "settings")                 # (simulate_batch's, for its Dask chunks)
NOT_RUN = sk.NOT_RUN     # simulate_batch's status of a run it did not start (interrupted)


def _wait_grace(events, seconds, stop):
    """After the interrupt ``stop``: wait up to ``seconds`` in all for each of ``events``
    (threads that end). Another interrupt meanwhile takes its place (it goes on; the grace
    stands). Returns the interrupt to raise."""
    deadline = time.monotonic() + seconds
    for ev in events:
        while not ev.is_set() and time.monotonic() < deadline:
            try:
                ev.wait(max(deadline - time.monotonic(), 0.0))
            except BaseException as e:
                stop = e
    return stop


def _run_batch(run, n, m, N, workers, out, status, done, finish):
    """simulate_batch's runs, ``run(k, W)`` for k < N, on ``workers`` threads (the compiled
    loop releases the GIL), each taking its runs in order from a shared counter with scratch
    arrays W of its own. The caller's thread waits in Python, so Ctrl-C (or the CLI's
    SIGTERM / SIGHUP) is seen at once: no run starts after it, the runs under way get
    Simulator.LAW_GRACE_S to end (a compiled law that never returns is left running in its
    thread, which is a daemon), and the interrupt goes on carrying ``.result``: simulate_batch's
    dict of what was run, the other runs NaN with status NOT_RUN and 0 ticks."""
    cancel, lock, nxt, errors = threading.Event(), threading.Lock(), [0], []
    ended = [threading.Event() for _ in range(workers)]

    def work(i):
        try:
            W = sk.work(n, m)
            while not cancel.is_set():
                with lock:
                    k = nxt[0]
                    nxt[0] += 1
                if k >= N:
                    break
                run(k, W)
        except BaseException as e:      # (raised in the caller's thread, below)
            errors.append(e)
            cancel.set()
        finally:
            ended[i].set()
    stop = None
    try:
        with signals_held():            # (a signal meanwhile: raised just after, caught below)
            for i in range(workers):
                threading.Thread(target=work, args=(i,), daemon=True,
                                 name=f"pumasim batch {i}").start()
        for ev in ended:                # (Events: a Thread.join cut by Ctrl-C marks it ended)
            while not ev.wait(0.05):
                pass
    except BaseException as e:          # Ctrl-C, a signal's exception
        stop = e
    if stop is None:
        if errors:
            raise errors[0]
        return
    cancel.set()
    stop = _wait_grace(ended, Simulator.LAW_GRACE_S, stop)
    part = None
    try:
        with signals_held():            # (a signal meanwhile: raised at the end, below)
            stuck = sum(not ev.is_set() for ev in ended)
            st = status.copy()          # (a run left running writes into the originals)
            part = {k: v.copy() for k, v in out.items()}
            for a in part.values():
                if a.ndim > 1:
                    a[st == NOT_RUN] = np.nan
            part = finish(part)
            part["status"], part["ticks"] = st, np.where(st == NOT_RUN, 0, done)
            note = (f"simulate_batch: {stuck} run(s) did not end within "
                    f"{Simulator.LAW_GRACE_S:g} s of the interrupt (a long run, or a compiled "
                    f"law that never returns?); their threads run on, a core busy each, "
                    f"until the run ends (a law's endless loop: until Python exits)")
            with contextlib.suppress(AttributeError):
                stop.result = part
                if stuck:
                    stop.add_note(note)
    except BaseException as e:          # (a second Ctrl-C: it goes on, with the result)
        if part is not None:
            with contextlib.suppress(AttributeError):
                e.result = part
        raise
    raise stop
