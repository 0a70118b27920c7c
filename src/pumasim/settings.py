"""Every setting of the original's Settings tab, in one table, validated in one place.

A :class:`Setting` has a name (as the original's GUI says it), a unit, a shape ("scalar",
"joint" = one value per joint, or "switch"), an accepted range, where its default comes from
and a help line. ``sim.settings`` (and ``live.settings`` in a live session) reads and assigns
them by name; the Simulator's attributes (``sim.dx_max``, ``sim.rho0`` ...) are views of the
same values, and every assignment, from Python, the prompt or the view, goes through
:func:`validate`: NaN, inf, a wrong length or type, or a value out of range is refused with a
``ValueError`` naming the setting and its range, before anything changes.

>>> import pumasim
>>> sim = pumasim.Simulator("puma3")
>>> sim.settings.vmax
0.5
>>> sim.settings.vmax = 0.3
>>> sim.dx_max
0.3
>>> sim.settings.vmax = -1
Traceback (most recent call last):
...
pumasim.robot.InputError: setting vmax must be in [1e-09, 10] m/s, got -1
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import InputError, InputTypeError, unwrap_scalar
from .trajectory import LIMIT_MIN      # (the smallest limit a trajectory is built from)

__all__ = ["Setting", "SETTINGS", "Settings", "validate", "check_gains", "GAIN_MAX"]

GAIN_MAX = 1e9          # kp / kv accepted per axis


@dataclass(frozen=True)
class Setting:
    name: str
    unit: str
    shape: str            # "scalar", "joint" or "switch"
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    attr: str = ""        # the Simulator's attribute holding it ("" = the name)
    help: str = ""
    live: bool = False    # only in a live session (pumasim shell / view)
    angle: bool = False   # shown in degrees at the prompt and in the view

    @property
    def range(self):
        if self.shape == "switch":
            return "on or off"
        unit = f" {self.unit}" if self.unit else ""
        if math.isinf(self.hi):
            return (">" if self.lo_open else ">=") + f" {self.lo:g}{unit}"
        lo = "(" if self.lo_open else "["
        return f"{lo}{self.lo:g}, {self.hi:g}]{unit}"


SETTINGS = {s.name: s for s in [
    Setting("vmax", "m/s", "scalar", LIMIT_MIN, 10.0, False, "dx_max",
            "op-space linear speed bound of the goto family, and of track's duration"),
    Setting("amax", "m/s^2", "scalar", LIMIT_MIN, 100.0, False, "ddx_max",
            "op-space acceleration bound of track's duration"),
    Setting("wmax", "rad/s", "scalar", LIMIT_MIN, 100.0, False, "w_max",
            "op-space angular speed bound (goto family, track); track's duration also takes "
            "it as the angular acceleration bound, per s (the original has no setting of its "
            "own for that)", angle=True),
    Setting("rho0", "m", "scalar", 0.0, 10.0, True, "rho0",
            "pfmove: distance within which an obstacle repels"),
    Setting("eta", "N m^2", "scalar", 0.0, 1e6, False, "eta", "pfmove: obstacle gain"),
    Setting("sbound", "", "scalar", 0.0, 1.0, True, "sbound",
            "singularity bound: Lambda is damped below this singular value"),
    Setting("kvnull", "1/s", "scalar", 0.0, 1e4, False, "kv_null",
            "op-space modes on a redundant arm (fewer task coordinates than joints): damping "
            "of the joint motion that leaves x where it is, tau += -kvnull (A - J^T Lambda J) "
            "dq; at most 1 / dt (not in the original, whose arms are not redundant)"),
    Setting("kpnull", "1/s^2", "scalar", 0.0, 1e6, False, "kp_null",
            "op-space modes on a redundant arm: stiffness of a pull towards the posture "
            "qnull in the motion that leaves x where it is, tau += (A - J^T Lambda J) "
            "(-kpnull (q - qnull) - kvnull dq); 0 (the default): none; at most kvnull / dt"),
    Setting("qnull", "rad", "joint", -4 * math.pi, 4 * math.pi, False, "q_null",
            "the posture kpnull pulls a redundant arm towards (default: the middle of its "
            "joint range)", angle=True),
    Setting("springk", "N/m", "scalar", 0.0, 1e6, False, "springk",
            "stiffness of the mouse drag spring", live=True),
    Setting("speed", "", "scalar", 0.1, math.inf, False, "speed",
            "simulated seconds per wall-clock second (inf: as fast as possible)", live=True),
    Setting("jlimit", "", "switch", attr="joint_limit_potential",
            help="joint-limit potential (q0, kj)"),
    Setting("q0", "rad", "scalar", 0.0, math.pi, True, "jl_q0",
            "joint-limit potential: distance of influence", angle=True),
    Setting("kj", "N m rad^2", "scalar", 0.0, 1e3, False, "jl_kj",
            "joint-limit potential gain"),
    Setting("friction", "", "switch", attr="friction",
            help="viscous, Coulomb and static friction"),
    Setting("viscous", "N m s/rad", "joint", 0.0, 1e4, False, "viscous",
            "viscous friction per joint"),
    Setting("coulomb", "N m", "joint", 0.0, 1e4, False, "coulomb",
            "dynamic Coulomb friction per joint"),
    Setting("static", "N m", "joint", 0.0, 1e4, False, "static",
            "static (stiction) friction per joint, >= coulomb"),
    Setting("motor_inertia", "", "switch", attr="motor_inertia",
            help="rotor inertia of the motors on A's diagonal"),
    Setting("torque_limits", "", "switch", attr="torque_limits",
            help="clip the commanded torque to +-tau_max"),
    Setting("stops", "", "switch", attr="joint_stops",
            help="hard joint stops at qmin / qmax"),
    Setting("qmin", "rad", "joint", -4 * math.pi, 4 * math.pi, False, "q_min",
            "lower joint limit (stops, goto's clamp, joint-limit potential)", angle=True),
    Setting("qmax", "rad", "joint", -4 * math.pi, 4 * math.pi, False, "q_max",
            "upper joint limit", angle=True),
    Setting("dqmax", "rad/s", "joint", LIMIT_MIN, 100.0, False, "dq_max",
            "joint speed bound of goto and of track's duration", angle=True),
    Setting("ddqmax", "rad/s^2", "joint", LIMIT_MIN, 1000.0, False, "ddq_max",
            "joint acceleration bound of track's duration", angle=True),
]}


def _err(s, value, why=None):
    rng = s.range if s.range[0] in "<>" else "in " + s.range
    return InputError(f"setting {s.name} must be {why or rng}, got {value!r}")


def _real(s, v):
    v = unwrap_scalar(v)
    if isinstance(v, (bool, np.bool_, str, bytes, complex, np.complexfloating)) or \
            not isinstance(v, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"setting {s.name} must be a real number ({s.range}), got "
                             f"{v!r}")
    return float(v)


def validate(name, value, n=None, owner=None):
    """The accepted value of setting ``name`` (a float, an (n,) array or a bool), or a
    ValueError / TypeError naming it and its range. ``n``: joints, for the "joint" shape."""
    if name not in SETTINGS:
        raise InputError(f"unknown setting {name!r}; settings: {', '.join(SETTINGS)}")
    s = SETTINGS[name]
    if s.shape == "switch":
        if isinstance(value, str) and value.lower() in ("on", "off", "true", "false", "1", "0"):
            return value.lower() in ("on", "true", "1")
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, (int, np.integer))
                                                   and value in (0, 1)):
            return bool(value)
        raise _err(s, value, "on or off (True / False)")
    if s.shape == "scalar":
        if isinstance(value, str) and name == "speed" and value.lower() in ("max", "inf"):
            return math.inf
        if isinstance(value, str) and name == "speed":     # typed at the prompt
            try:
                value = float(value)
            except ValueError:
                raise _err(s, value, f"a number {s.range} or 'max'") from None
        v = _real(s, value)
        if math.isnan(v) or (math.isinf(v) and not (name == "speed" and v > 0)):
            raise _err(s, value, "finite, " + s.range)
        if not ((v > s.lo) if s.lo_open else (v >= s.lo)) or v > s.hi:
            raise _err(s, value)
        if owner is not None:
            _cross_check(name, v, owner)
        return v
    if np.ndim(value) > 1:
        raise _err(s, value, f"one value or {n or 'n'} (one per joint), each in {s.range}")
    vals = np.ravel(np.asarray(value, dtype=object)) if np.ndim(value) else [value]
    a = np.array([_real(s, v) for v in vals], float)
    if a.size == 1 and n:
        a = np.full(n, a[0])
    if n is not None and a.size != n:
        raise _err(s, value, f"one value or {n} (one per joint), each in {s.range}")
    if not np.all(np.isfinite(a)):
        raise _err(s, value, "finite, " + s.range)
    ok = ((a > s.lo) if s.lo_open else (a >= s.lo)) & (a <= s.hi)
    if not np.all(ok):
        raise _err(s, value, f"in {s.range} on every joint")
    if owner is not None:
        _cross_check(name, a, owner)
    return a


def _rule_error(name, rule, values, angle=False):
    """InputError for a rule between settings; it keeps the rule, the values (rad for
    angles: ``angle``) for a front end that shows them in its own units."""
    e = InputError(f"setting {name}: {rule}, got " +
                   ", ".join(f"{k} {np.round(v, 6).tolist()}" for k, v in values.items()))
    e.name, e.rule, e.values, e.angle = name, rule, values, angle
    return e


def rule_message(e, fmt=None):
    """The message of a rule's InputError (:func:`_rule_error`) with its angle values in
    degrees, formatted by ``fmt`` (a list of numbers -> text; default 3 decimals); any other
    error's message as it is. For the front ends that show angles in degrees."""
    if not getattr(e, "angle", False):
        return str(e)
    fmt = fmt or (lambda v: "[" + ", ".join(f"{x:.3f}" for x in v) + "]")
    got = ", ".join(f"{k} {fmt(np.degrees(v))}" for k, v in e.values.items())
    return f"setting {e.name}: {e.rule}, got {got} deg"


def _cross_check(name, a, sim):
    """Rules between settings: qmin < qmax; static >= coulomb; kvnull dt <= 1; kpnull dt <=
    kvnull."""
    # The null-space PD acts through a torque held for a tick: per tick, on a unit mass,
    # x' = x + dt v + dt^2/2 u, v' = v + dt u, u = -kp x - kv v, whose roots are inside the
    # unit circle iff kp dt < 2 kv and kv dt < 2 (kvnull dt > 2 diverged; kpnull with
    # kvnull = 0 grew at any stiffness). The rules keep half of that.
    kvn = a if name == "kvnull" else getattr(sim, "kv_null", 0.0)
    kpn = a if name == "kpnull" else getattr(sim, "kp_null", 0.0)
    if name == "kvnull" and a * sim.dt > 1.0:
        raise _rule_error(name, f"kvnull must be <= 1 / dt = {1 / sim.dt:g} 1/s for this "
                                f"simulator's servo period dt = {sim.dt:g} s (the damping "
                                f"acts through a torque held for a tick)", {"kvnull": a})
    if name in ("kpnull", "kvnull") and kpn * sim.dt > kvn:
        first = "raise kvnull first" if name == "kpnull" else "lower kpnull first"
        raise _rule_error(name, f"kpnull must be <= kvnull / dt for this simulator's servo "
                                f"period dt = {sim.dt:g} s (the pull acts through a torque "
                                f"held for a tick and needs that much damping: {first})",
                          {"kpnull": kpn, "kvnull": kvn})
    if name in ("qmin", "qmax"):
        lo = a if name == "qmin" else sim.q_min
        hi = a if name == "qmax" else sim.q_max
        if not np.all(lo < hi):
            raise _rule_error(name, "qmin must be < qmax on every joint",
                              {"qmin": lo, "qmax": hi}, angle=True)
    if name in ("static", "coulomb"):
        st = a if name == "static" else sim.static
        co = a if name == "coulomb" else sim.coulomb
        if not np.all(st >= co):
            raise _rule_error(name, "static friction must be >= the Coulomb one on every "
                              "joint", {"static": st, "coulomb": co})


def check_gains(label, value, size, mode=""):
    """kp or kv of a mode: 1 or ``size`` finite values in [0, GAIN_MAX] -> float64 (size,).
    The one check of gains, for Python, files, the prompt, the view and batches."""
    where = f"{label} of {mode}" if mode else label
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype == object:
        value = value.item()                # (one value for every axis, as np.asarray made it)
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
        a = value.astype(float).ravel()     # (real numbers already: every run's gains)
    else:
        vals = np.ravel(np.asarray(value, dtype=object)) if np.ndim(value) else [value]
        out = []
        for v in vals:
            if isinstance(v, (bool, np.bool_, str, bytes, complex, np.complexfloating)) or \
                    not isinstance(v, (int, float, np.integer, np.floating)):
                raise InputTypeError(f"{where} must be real numbers in [0, {GAIN_MAX:g}], "
                                     f"got {v!r}")
            out.append(float(v))
        a = np.array(out, float)
    if a.size not in (1, size):
        raise InputError(f"{where} takes 1 or {size} values, got {a.size}")
    if not ((a >= 0) & (a <= GAIN_MAX)).all():         # (NaN fails both; inf the second)
        raise InputError(f"{where} must be finite and in [0, {GAIN_MAX:g}], got {a.tolist()}")
    return np.full(size, a[0]) if a.size == 1 else a


class Settings:
    """``sim.settings``: the table's values of one simulator (and its live session).

    ``names()`` lists them; ``settings.NAME`` reads, ``settings.NAME = v`` validates and
    assigns; ``rows()`` gives (setting, value) pairs for display."""

    def __init__(self, sim, live=None):
        object.__setattr__(self, "_sim", sim)
        object.__setattr__(self, "_live", live)

    def names(self):
        return [n for n, s in SETTINGS.items() if not s.live or self._live is not None]

    def _owner(self, name):
        s = SETTINGS.get(name)
        if s is None:
            raise AttributeError(f"unknown setting {name!r}; settings: "
                                 f"{', '.join(self.names())}")
        if s.live:
            if self._live is None:
                raise AttributeError(f"setting {name} exists only in a live session "
                                     f"(pumasim shell / view)")
            return self._live, s
        return self._sim, s

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        owner, s = self._owner(name)
        v = getattr(owner, s.attr)
        return v.copy() if isinstance(v, np.ndarray) else v

    def __setattr__(self, name, value):
        owner, s = self._owner(name)
        setattr(owner, s.attr, value)        # the owner's property validates

    def __dir__(self):
        return self.names()

    def get(self, name):
        return getattr(self, name)

    def set(self, name, value):
        setattr(self, name, value)

    def rows(self):
        return [(SETTINGS[n], self.get(n)) for n in self.names()]

    def __repr__(self):
        def fmt(v):
            if isinstance(v, bool):
                return "on" if v else "off"
            if isinstance(v, np.ndarray):
                return "[" + ", ".join(f"{x:g}" for x in v) + "]"
            return f"{v:g}"
        return "\n".join(f"{s.name:14s} {fmt(v):32s} {s.unit:10s} {s.help}"
                         for s, v in self.rows())


def setting_property(name, doc=None):
    """A Simulator / LiveSim attribute that stores one setting, validated by the table."""
    s = SETTINGS[name]
    key = "_" + s.attr

    def get(self):
        return getattr(self, key)

    def set_(self, value):
        n = self.robot.dof if s.shape == "joint" else None
        setattr(self, key, validate(name, value, n, owner=self if hasattr(self, key) else None))
    return property(get, set_, doc=doc or f"setting {name}: {s.help} ({s.range})")
