"""``pumasim shell``: the PumaSim prompt.

The original's text commands over a live simulation (:class:`~pumasim.live.LiveSim`):
every mode name with its goal (``njmove 10 20 30``, ``goto 0.6 0.4 0``, ``proj2``), gains,
switches, obstacles, data gathering, status, plots, user controllers. Angles are typed in
degrees, as in the original's GUI (``units rad`` switches), positions in metres.

Interactive (a terminal): the arm runs in real time (``speed``) while you type; history and
tab completion come from prompt_toolkit. Ctrl-C stops the current mode (float); a second
Ctrl-C in a row exits. Scripted (``pumasim shell < cmds.txt`` or ``-c "proj1; wait 4"``):
simulated time passes only in ``wait SECONDS`` (deterministic, as fast as the machine goes)
unless ``--realtime`` or ``--view`` is given. A wrong command prints a one-line reason and its
usage and never stops the simulation or the script; ``quit`` exits 0. A gather in progress is
saved on exit.
"""
from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path

import numpy as np

from . import orientation as ori
from .ik import branch_names
from .live import LawInterrupted, LiveSim
from .model import available_models
from .modes import MODES
from .recording import Interrupted, SaveError, interrupts, is_number
from .robot import InputError
from .settings import SETTINGS, check_gains, rule_message
from .sim import goal_angles, goal_from_user, load_gains, save_gains, split_elbow, x_text

__all__ = ["Shell", "main"]

PROMPT = "pumasim> "
WAIT_MAX = 1e6              # seconds of simulated time one 'wait' may ask for
SAY_SAVING = 200_000        # gathered rows from which a signal's save says it is saving (the
                            # .part of 700,000 rows took 4 to 12 s to become the file)


class CommandError(ValueError):
    """A wrong command or argument: the message and the command's usage are shown."""


def _onoff(args, what):
    if len(args) != 1 or args[0].lower() not in ("on", "off", "1", "0", "true", "false"):
        raise CommandError(f"{what} takes on or off")
    return args[0].lower() in ("on", "1", "true")


def _nums(args, what):
    try:
        vals = [float(a) for a in args]
    except ValueError:
        bad = next(a for a in args if not is_number(a))
        raise CommandError(f"{what}: {bad!r} is not a number") from None
    for a, v in zip(args, vals):
        if not math.isfinite(v):
            raise CommandError(f"{what}: {a!r} is not a finite number")
    return vals




class Shell:
    """Executes PumaSim commands on a :class:`LiveSim`; ``out`` receives every line of output."""

    def __init__(self, live: LiveSim, deg=True, out=print, interactive=False):
        self.live = live
        self.deg = deg
        self.out = out
        self.interactive = interactive      # Ctrl-C during a command floats and goes on
        self.signals = None                 # the session's interrupts() (re-armed after Ctrl-C)
        self.done = False
        self.errors = 0                 # commands that failed (a script's exit status says so)
        self.last_plot_source = None
        c = self._commands = {}
        # name: (handler, usage, help)
        c["help"] = (self.c_help, "help [COMMAND]", "list the commands, or explain one")
        c["kp"] = (self.c_gain, "kp [MODE] [VALUES...]",
                   "show or set kp of the current mode (one value sets every axis)")
        c["kv"] = (self.c_gain, "kv [MODE] [VALUES...]", "show or set kv, as kp")
        c["gains"] = (self.c_gains, "gains save|load [FILE]",
                      "save / load every mode's gains (.json, or .txt as the original's "
                      "gains_<robot>.txt); default file gains_<robot>.json")
        c["robot"] = (self.c_robot, "robot [NAME|FILE.toml|FILE.prm[:VARIANT]] [ORIENTATION]",
                      "show or switch the robot: " + ", ".join(available_models()) +
                      ", or a model file; ORIENTATION of a 6-DOF pose: " +
                      ", ".join(ori.REPRESENTATIONS))
        c["set"] = (self.c_set, "set NAME VALUE...",
                    "change a setting (angles in the prompt's units; one value or one per "
                    "joint for per-joint settings; on/off for switches): " +
                    ", ".join(SETTINGS))
        c["get"] = (self.c_get, "get NAME", "show one setting, its unit, range and meaning")
        c["settings"] = (self.c_settings, "settings", "every setting with its value and unit")
        for name, setting in SETTINGS.items():       # the switches as commands of their own
            if setting.shape == "switch":
                cmd = name.replace("_", "-")
                c[cmd] = (self.c_switch, f"{cmd} on|off", setting.help)
        c["obstacle"] = (self.c_obstacle, "obstacle add X Y [Z] RADIUS | del [INDEX|all] | list",
                         "sphere obstacles for pfmove; centre in op-space position "
                         "coordinates (m), completed by the arm's plane for a planar arm")
        c["line"] = (self.c_line, "line [POINT... DIRECTION...] | show | off",
                     f"mode line: {MODES['line'].help}; the line: a point and a direction in "
                     "op-space position coordinates (2 + 2 values for a planar arm, 3 + 3 "
                     "otherwise)")
        c["gather"] = (self.c_gather, "gather start FILE | stop | save FILE | discard",
                       "record every servo tick to FILE (.csv, .npz, .mat, or .txt = the "
                       "original's data.mat text format); it streams to FILE.part and "
                       "becomes FILE at stop; if that save fails, 'save FILE' writes it "
                       "elsewhere")
        c["q"] = (self.c_show, "q", "joint angles")
        c["dq"] = (self.c_show, "dq", "joint rates")
        c["x"] = (self.c_show, "x", "op-space coordinates")
        c["tau"] = (self.c_show, "tau", "the last torque command (N m)")
        c["status"] = (self.c_status, "status", "time, mode, q, x, tau, gains, switches")
        c["pdebug"] = (self.c_pdebug, "pdebug",
                       "the servo state of the last tick: t, mode, q, dq, qd, x, xd, tau, F, "
                       "gains; F is the op-space force of that tick, J^T F = tau - G solved "
                       "in least squares (J the task Jacobian, G the gravity torque)")
        c["plot"] = (self.c_plot, "plot [FILE] [--what q,tau,x,error,xy] [--out PNG]",
                     "plot a recording file (default: the last gather) to a PNG")
        c["controller"] = (self.c_controller, "controller load FILE",
                           "load user control laws from a Python file")
        c["wait"] = (self.c_wait, "wait SECONDS", "let simulated time pass")
        c["speed"] = (self.c_speed, "speed [FACTOR|max]",
                      "simulated seconds per wall-clock second (0.1 .. max)")
        c["units"] = (self.c_units, "units [deg|rad]", "angle units at this prompt")
        c["reset"] = (self.c_reset, "reset [Q...]", "put the arm at rest (at Q) in float")
        c["pause"] = (self.c_pause, "pause", "stop simulated time (the servo thread idles)")
        c["resume"] = (self.c_pause, "resume", "let simulated time run again")
        c["quit"] = (self.c_quit, "quit", "leave (a gather in progress is saved)")
        c["exit"] = c["quit"]

    # -- entry points -----------------------------------------------------------------------
    @property
    def sim(self):
        return self.live.sim

    def words(self):
        """Every word the completer offers."""
        return sorted(set(self._commands) | set(self.sim.modes) | set(available_models()) |
                      set(self.live.settings.names()) | set(ori.REPRESENTATIONS) |
                      {"on", "off", "start", "stop", "save", "load", "add", "del", "list",
                       "deg", "rad", "max"})

    def complete(self, before):
        """Words that may follow ``before`` (the line up to the cursor): commands and modes
        first, then what each command takes (setting names after set / get, robots and
        orientations after robot, modes after kp / kv / help, on / off for switches)."""
        part = before.split(";")[-1].lstrip()
        words = part.split()
        if not words or (len(words) == 1 and not part.endswith(" ")):
            return sorted(set(self._commands) | set(self.sim.modes))
        cmd = words[0]
        pos = len(words) - (0 if part.endswith(" ") else 1)     # index of the word typed
        names = self.live.settings.names()
        if cmd in ("set", "get"):
            if pos == 1:
                return names
            if cmd == "set" and pos == 2 and words[1] in SETTINGS and \
                    SETTINGS[words[1]].shape == "switch":
                return ["on", "off"]
            if cmd == "set" and words[1] == "speed":
                return ["max"]
            return []
        if cmd == "robot":
            return sorted(available_models()) if pos == 1 else \
                list(ori.REPRESENTATIONS) if pos == 2 else []
        if cmd in ("kp", "kv"):
            return list(self.sim.modes) if pos == 1 else []
        if cmd == "help":
            return sorted(set(self._commands) | set(self.sim.modes)) if pos == 1 else []
        if cmd == "units":
            return ["deg", "rad"]
        if cmd == "speed":
            return ["max"]
        if cmd in self._commands and self._commands[cmd][0] == self.c_switch:
            return ["on", "off"]
        m = MODES.get(cmd)
        if m is not None and m.plan == "ik_spline" and pos == self.sim.op_robot.m + 1:
            return branch_names(self.sim.robot)
        sub = {"gather": ["start", "stop", "save", "discard"], "gains": ["save", "load"],
               "obstacle": ["add", "del", "list"], "line": ["show", "off"],
               "controller": ["load"]}
        return sub.get(cmd, []) if pos == 1 else []

    def execute(self, line):
        """Run one line (commands separated by ';', '#' starts a comment). Returns False
        once ``quit`` was given. Errors are printed, never raised."""
        for part in line.split("#", 1)[0].split(";"):    # a comment may hold a ';'
            part = part.strip()
            if not part or self.done:
                continue
            self.one(part)
        return not self.done

    def one(self, text):
        """Run one command. Nothing a user types ends the session: every error is one line
        (and the command's usage); Ctrl-C floats the arm when interactive."""
        try:
            words = shlex.split(text)
        except ValueError as e:
            self.errors += 1
            self.out(f"error: {e}")
            return
        if not words:
            return
        name, args = words[0], words[1:]
        try:
            if name in self._commands:
                self._commands[name][0](name, args)
            elif name in self.sim.modes:
                self.c_mode(name, args)
            else:
                near = [w for w in self.words() if w.startswith(name[:2])][:6]
                raise CommandError(f"unknown command {name!r}" +
                                   (f" (did you mean {', '.join(near)}?)" if near else "") +
                                   "; 'help' lists the commands")
        except (CommandError, InputError, ValueError, TypeError, FileNotFoundError,
                NotImplementedError, TimeoutError, LawInterrupted) as e:
            self.errors += 1
            self.out(f"error: {e}")
            usage = self.usage(name)
            if usage:
                self.out(f"usage: {usage}")
        except OSError as e:                  # a file that cannot be read or written
            self.errors += 1
            self.out(f"error: {e}")
        except Interrupted as e:
            if not (self.interactive and e.signum == 2):
                raise
            self._ctrl_c()
        except KeyboardInterrupt:
            if not self.interactive:
                raise
            self._ctrl_c()
        except (Exception, SystemExit) as e:   # anything else: say it, keep the session
            self.out(f"error: {name}: {type(e).__name__}: {e}")

    def _ctrl_c(self, msg="interrupted: float"):
        if self.signals is not None:
            self.signals.rearm()
        with self.live.claim(wait=0.0, timeout=math.inf):      # (a law in the way: stopped)
            self.sim.set_mode("float")
        self.out(msg)

    def usage(self, name):
        if name in self._commands:
            return self._commands[name][1]
        if name in self.sim.modes:
            return self._mode_usage(name)
        return None

    def mode_help(self, name):
        """A mode's law (the mode table's help line) and, for the IK modes, the elbow."""
        m = MODES.get(name)
        if m is None:
            return "a user control law"
        h = m.help
        if m.plan == "ik_spline":
            names = branch_names(self.sim.robot)
            h += (f"; ELBOW (optional): the IK branch, a name ({', '.join(names)}"
                  + (", or one part of it: up, down, left, flip ..." if "-" in names[0] else "")
                  + f") or its number 0..{len(names) - 1} in that order (its bits: "
                  + self._branch_bits(names) + "); default: the branch nearest the arm")
        if m.goal == "optional":
            h += "; without a goal it goes to its default"
        return h

    @staticmethod
    def _branch_bits(names):
        """The original's configuration bits: the branch number's binary digits, the first
        part of the name the highest bit."""
        parts = names[-1].split("-")                 # the last branch: every second choice
        k = len(parts)
        return ", ".join(f"{1 << (k - 1 - i)} = {p}" for i, p in enumerate(parts))

    # -- formatting -------------------------------------------------------------------------
    def _ang(self, v):
        return np.degrees(v) if self.deg else np.asarray(v)

    @property
    def _au(self):
        return "deg" if self.deg else "rad"

    def _fmt(self, v, digits=4):
        return "[" + ", ".join(f"{x:.{digits}f}" for x in np.ravel(v)) + "]"

    def _xfmt(self, x):
        return x_text(self.sim.op_robot, x, self.deg)

    def _mode_usage(self, name):
        """The mode table's usage on this robot, with the units of this prompt."""
        m = MODES.get(name)
        if m is None:                    # a user's own mode: goal values as its law reads
            return name
        xr = self.sim.op_robot
        u = m.usage(xr)
        if m.goal in ("joint", "optional"):
            u += f"   (angles in {self._au})"
        elif m.goal == "op":
            if m.plan == "ik_spline":
                u += " [ELBOW]"
            mask = goal_angles(xr, name)
            ang = [n for n, a in zip(xr.x_names, mask) if a]
            u += "   (positions in m" + (f"; {', '.join(ang)} in {self._au}" if ang else "") + ")"
        return u

    # -- commands ---------------------------------------------------------------------------
    def c_help(self, _, args):
        if args:
            u = self.usage(args[0])
            if u is None:
                raise CommandError(f"no command {args[0]!r}")
            h = self._commands[args[0]][2] if args[0] in self._commands else \
                self.mode_help(args[0])
            self.out(f"{u}\n  {h}")
            return
        self.out("modes: " + " ".join(self.sim.modes) + "   ('help MODE' explains one)")
        self.out("commands:")
        for name, (_, usage, h) in self._commands.items():
            if name != "exit":
                self.out(f"  {usage:<44} {h}")
        self.out(f"angles in {self._au}; positions in m; commands may be joined with ';'")

    def c_mode(self, name, args):
        args, elbow = split_elbow(self.sim.op_robot, name, args)
        goal = goal_from_user(self.sim.op_robot, name, _nums(args, name), self.deg)
        self.sim.report_deg = self.deg              # (its reports in the units typed)
        info = self.live.set_mode(name, *goal, elbow=elbow)
        extra = f" (spline {info['tf']:.3f} s)" if "tf" in info else ""
        self.out(f"mode {name}{extra}")

    def c_gain(self, which, args):
        sim = self.sim
        mode = sim.mode
        if args and not is_number(args[0]):
            mode, args = args[0], args[1:]
            if mode not in sim.modes:
                raise CommandError(f"no gains for mode {mode!r}: no such mode")
        with self.live.lock:
            kp, kv = sim.gains.of(mode)     # (a law of your own: the default, until set)
            if args:
                new = check_gains(which, _nums(args, which), kp.size, mode)
                sim.gains[mode] = (new, kv) if which == "kp" else (kp, new)
            kp, kv = sim.gains.of(mode)
        self.out(f"{mode}: {which} = {self._fmt(kp if which == 'kp' else kv, 2)}")

    def _gains_file(self, args):
        return Path(args[1]) if len(args) > 1 else Path(f"gains_{self.sim.robot.name}.json")

    def c_gains(self, _, args):
        if not args or args[0] not in ("save", "load"):
            raise CommandError("gains takes save or load")
        path = self._gains_file(args)
        with self.live.lock:
            if args[0] == "save":
                save_gains(self.sim.gains, path)
                self.out(f"gains saved to {path}")
            else:
                self.sim.gains = load_gains(path, self.sim.robot.name)
                self.out(f"gains loaded from {path}")

    def c_robot(self, _, args):
        if not args:
            r = self.sim.robot
            o = self.sim.orientation
            self.out(f"robot {r.name} ({r.dof} joints), x = ({', '.join(self.sim.op_robot.x_names)})"
                     + (f", orientation {o}" if r.model.opspace == "position_quaternion" else ""))
            return
        if len(args) > 2:
            raise CommandError("robot takes a name (or model file) and an orientation")
        name = args[0]
        orientation = ori.check(args[1]) if len(args) > 1 else None
        import warnings
        from .robot import robot as get_robot
        try:
            with warnings.catch_warnings(record=True) as notes:
                warnings.simplefilter("always")
                r = get_robot(name)
            for w in notes:                  # a model file's corrections, one line each
                self.out(f"note: {w.message}")
        except (InputError, ValueError, OSError) as e:
            raise CommandError(f"robot {name!r}: {e}") from None
        except Exception as e:               # a model file that breaks the loader
            raise CommandError(f"robot {name!r}: {type(e).__name__}: {e}") from None
        if orientation not in (None, "quaternion") and r.model.opspace != "position_quaternion":
            raise CommandError(f"{r.name} has no 6-DOF pose: the orientation choice is for "
                               f"puma560 (x of {r.name}: {', '.join(r.x_names)})")
        was = self.live.gathering
        self.live.set_robot(r, orientation)
        if was:
            self.out(f"gather saved to {was} (a new robot starts a new recording)")
        r = self.sim.robot
        self.out(f"robot {r.name} ({r.dof} joints), x = ({', '.join(self.sim.op_robot.x_names)}), "
                 "float")

    # -- settings ---------------------------------------------------------------------------
    def _setting(self, name):
        if name not in SETTINGS:
            near = [n for n in SETTINGS if n.startswith(name[:2])]
            raise CommandError(f"unknown setting {name!r}" +
                               (f" (did you mean {', '.join(near)}?)" if near else "") +
                               f"; settings: {', '.join(self.live.settings.names())}")
        return SETTINGS[name]

    def _sunit(self, s):
        """A setting's unit at this prompt (degrees for angles when the prompt is in deg)."""
        return s.unit.replace("rad", "deg") if s.angle and self.deg else s.unit

    def _srange(self, s):
        if s.shape == "switch" or not (s.angle and self.deg):
            return s.range
        lo, hi = math.degrees(s.lo), math.degrees(s.hi)
        unit = f" {self._sunit(s)}"
        if math.isinf(s.hi):
            return (">" if s.lo_open else ">=") + f" {lo:g}{unit}"
        return f"{'(' if s.lo_open else '['}{lo:g}, {hi:g}]{unit}"

    def _sval(self, s, v):
        if s.shape == "switch":
            return "on" if v else "off"
        if s.name == "speed" and math.isinf(v):
            return "max"
        a = np.degrees(v) if s.angle and self.deg else np.asarray(v)
        if np.ndim(a):
            return "[" + ", ".join(f"{x:.6g}" for x in a) + "]"
        return f"{float(a):.6g}"

    def c_set(self, _, args):
        if len(args) < 2:
            raise CommandError("set takes a setting's name and its value(s)")
        s = self._setting(args[0])
        vals = args[1:]
        if s.shape == "switch":
            if len(vals) != 1:
                raise CommandError(f"{s.name} takes on or off")
            value = vals[0]
        elif s.name == "speed" and len(vals) == 1 and vals[0].lower() in ("max", "inf"):
            value = "max"
        else:
            bad = [v for v in vals if not is_number(v)]
            if bad:
                raise CommandError(f"{s.name}: {bad[0]!r} is not a number")
            x = np.array([float(v) for v in vals])
            if s.angle and self.deg:
                x = np.radians(x)
            if s.shape == "scalar":
                if len(vals) != 1:
                    raise CommandError(f"{s.name} takes one value")
                value = float(x[0])
            else:
                value = x.tolist()
        try:
            with self.live.lock:
                self.live.settings.set(s.name, value)
        except (InputError, ValueError, TypeError, AttributeError) as e:
            if getattr(e, "angle", False) and self.deg:      # a rule between angle settings
                raise CommandError(rule_message(e, lambda v: self._fmt(v, 3))) from None
            n = self.sim.robot.dof
            n_ok = len(vals) in ((1,) if s.shape == "scalar" else (1, n))
            if s.angle and self.deg and not (n_ok and all(s.lo <= v <= s.hi for v in x)):
                # (the range and the values as typed, in degrees; other rules' errors as is)
                shape = "in" if n_ok else "a value in" if s.shape == "scalar" else \
                    f"one value or {n} (one per joint), each in"
                every = " on every joint" if n_ok and s.shape != "scalar" else ""
                raise CommandError(f"setting {s.name} must be {shape} {self._srange(s)}"
                                   f"{every}, got {' '.join(vals)}") from None
            raise CommandError(str(e)) from None
        self.c_get("get", [s.name])

    def c_get(self, _, args):
        if len(args) != 1:
            raise CommandError("get takes one setting's name")
        s = self._setting(args[0])
        try:
            v = self.live.settings.get(s.name)
        except AttributeError as e:
            raise CommandError(str(e)) from None
        unit = self._sunit(s)
        self.out(f"{s.name} = {self._sval(s, v)}{' ' + unit if unit and s.shape != 'switch' else ''}"
                 f"   ({self._srange(s)}; {s.help})")

    def c_settings(self, _, args):
        with self.live.lock:
            rows = self.live.settings.rows()
        for s, v in rows:
            unit = self._sunit(s) if s.shape != "switch" else ""
            self.out(f"  {s.name:<14} {self._sval(s, v) + ' ' + unit:<36} {s.help}")
        self.out(f"angles in {self._au}; 'set NAME VALUE...' changes one, 'get NAME' shows its "
                 "range")

    def c_switch(self, name, args):
        v = _onoff(args, name)
        with self.live.lock:
            self.live.settings.set(name.replace("-", "_"), v)
        self.out(f"{name} {'on' if v else 'off'}")

    def _pos(self, vals):
        """Op-space position coordinates -> a world point (in the arm's plane if planar)."""
        k = len(self.sim.robot.model.position_axes)
        if len(vals) != k:
            raise CommandError(f"a position takes {k} values for {self.sim.robot.name}")
        tip = self.sim.robot.fk(self.sim.q)[:3, 3]
        return self.live.world_point(tip, np.asarray(vals))

    def _centre(self, c):
        """A world point as typed (op-space position coordinates), and for a planar arm
        the world point too (its plane fills in the third coordinate)."""
        r = self.sim.robot
        k = len(r.model.position_axes)
        typed = r.model.selection @ np.asarray(c, float)
        if k == 3 and tuple(r.x_names[:3]) == tuple(r.model.position_axes):
            return f"{self._fmt(typed, 3)} m"
        named = ", ".join(f"{nm} {v:.3f}" for nm, v in zip(r.x_names[:k], typed))
        return f"({named}) m, world {self._fmt(c, 3)} m"

    def c_obstacle(self, _, args):
        sim = self.sim
        if not args or args[0] == "list":
            for i, (c, rad) in enumerate(sim.obstacles):
                self.out(f"  {i}: centre {self._centre(c)}, radius {rad:.3f} m")
            if not sim.obstacles:
                self.out("no obstacles")
            return
        if args[0] == "add":
            vals = _nums(args[1:], "obstacle add")
            if len(vals) < 2:
                raise CommandError("obstacle add takes a centre and a radius")
            if vals[-1] <= 0:
                raise CommandError(f"radius must be > 0, got {vals[-1]}")
            c = self._pos(vals[:-1])
            with self.live.lock:
                sim.obstacles.append((c, float(vals[-1])))
            self.out(f"obstacle {len(sim.obstacles) - 1}: centre {self._centre(c)}, "
                     f"radius {vals[-1]:.3f} m")
        elif args[0] == "del":
            with self.live.lock:
                if len(args) < 2 or args[1] == "all":
                    sim.obstacles.clear()
                    self.out("obstacles deleted")
                    return
                try:
                    i = int(args[1])
                    sim.obstacles.pop(i)
                except (ValueError, IndexError):
                    raise CommandError(f"no obstacle {args[1]!r} " + (
                        f"(0..{len(sim.obstacles) - 1})" if sim.obstacles else "(there are none)"))
            self.out(f"obstacle {i} deleted")
        else:
            raise CommandError(f"obstacle takes add, del or list, got {args[0]!r}")

    def c_line(self, _, args):
        """The mode 'line' and its line: 'line P D' sets the line and starts the mode, 'line'
        restarts it, 'line show' / 'line off' show / clear the line."""
        sim = self.sim
        if args == ["off"]:
            with self.live.lock:
                sim.line = None
                if sim.mode == "line":
                    sim.set_mode("float")
            self.out("line off")
            return
        if args == ["show"]:
            self.out("no line" if sim.line is None else
                     f"line through {self._fmt(sim.line[0], 3)} along {self._fmt(sim.line[1], 3)}"
                     " (world)")
            return
        if args:
            k = len(sim.robot.model.position_axes)
            vals = _nums(args, "line")
            if len(vals) != 2 * k:
                raise CommandError(f"line takes {k} point and {k} direction values")
            d = np.asarray(vals[k:]) @ np.asarray(sim.robot.model.selection, float)
            if np.linalg.norm(d) == 0:
                raise CommandError("the line's direction must not be zero")
            with self.live.lock:
                sim.line = (self._pos(vals[:k]), d)
        elif sim.line is None:
            raise CommandError("no line set yet: give a point and a direction")
        with self.live.lock:
            sim.set_mode("line")
        self.out(f"mode line: through {self._fmt(sim.line[0], 3)} along "
                 f"{self._fmt(sim.line[1], 3)} (world)")

    def c_gather(self, _, args):
        live = self.live
        if args[:1] == ["start"] and len(args) == 2:
            live.gather_start(args[1])
            self.out(f"gathering to {args[1]} (streaming to {args[1]}.part)")
        elif args == ["stop"]:
            res = live.gather_stop()
            if res is None:
                raise CommandError("not gathering")
            self.last_plot_source = res[0]
            self.out(f"gathered {res[1]} ticks to {res[0]}")
        elif args[:1] == ["save"] and len(args) == 2:
            res = live.gather_save(args[1])
            self.last_plot_source = res[0]
            self.out(f"gathered {res[1]} ticks to {res[0]}")
        elif args == ["discard"]:
            self.out(f"discarded {live.gather_discard()} unsaved ticks")
        else:
            raise CommandError("gather takes 'start FILE', 'stop', 'save FILE' or 'discard'")

    def c_show(self, name, args):
        with self.live.lock:
            sim = self.sim
            if name == "q":
                self.out(f"q = {self._fmt(self._ang(sim.q))} {self._au}")
            elif name == "dq":
                self.out(f"dq = {self._fmt(self._ang(sim.dq))} {self._au}/s")
            elif name == "x":
                self.out(f"x = {self._xfmt(sim.x)}")
            else:
                self.out(f"tau = {self._tau()}")

    def _f_units(self):
        """The units of the op-space force F, one per task row: N for a position, N m for
        an orientation."""
        r = self.sim.robot
        k = len(r.model.position_axes)
        return ", ".join(["N"] * k + ["N m"] * (r.m_task - k))

    def _tau(self):
        """The last tick's torque, or that there was none (before the first, after reset)."""
        if self.live.last is None:
            return "none yet (no servo tick since the start or the reset)"
        return f"{self._fmt(self.live.last_tau, 3)} N m"

    def c_status(self, _, args):
        with self.live.lock:
            sim = self.sim
            kp, kv = sim.gains.of(sim.mode)
            sp = "max" if math.isinf(self.live.speed) else f"{self.live.speed:g}x"
            self.out(f"t = {sim.t:.3f} s  robot {sim.robot.name}  mode {sim.mode}  speed {sp}"
                     f"{'  paused' if self.live.paused else ''}")
            self.out(f"q = {self._fmt(self._ang(sim.q))} {self._au}   dq = "
                     f"{self._fmt(self._ang(sim.dq))} {self._au}/s")
            self.out(f"x: {self._xfmt(sim.x)}")
            F = "" if self.live.last is None else \
                f"   F = {self._fmt(self.live.opspace_force(), 3)} ({self._f_units()})"
            self.out(f"tau = {self._tau()}{F}   kp = {self._fmt(kp, 1)}  kv = {self._fmt(kv, 1)}")
            self.out(f"friction {'on' if sim.friction else 'off'}, torque limits "
                     f"{'on' if sim.torque_limits else 'off'}, joint-limit potential "
                     f"{'on' if sim.joint_limit_potential else 'off'}, stops "
                     f"{'on' if sim.joint_stops else 'off'}, obstacles {len(sim.obstacles)}"
                     + (f", gathering to {self.live.gathering}" if self.live.gathering else ""))

    def c_pdebug(self, _, args):
        """The original's dump of the servo state (of the last tick)."""
        d = self.live.last_tick()
        sim = self.sim
        au = self._au
        when = "no servo tick yet: the state now" if np.isnan(d["qd"]).all() and \
            np.isnan(d["xd"]).all() else f"last servo tick, mode {d['mode']}"
        if d["stale"]:
            when += f" (before the switch to {sim.mode})"
        self.out(f"t    = {d['t']:.4f} s   mode {sim.mode}   robot {sim.robot.name}   ({when})")
        self.out(f"q    = {self._fmt(self._ang(d['q']))} {au}")
        self.out(f"dq   = {self._fmt(self._ang(d['dq']))} {au}/s")
        self.out(f"qd   = {self._fmt(self._ang(d['qd']))} {au}")
        self.out(f"x    = {self._xfmt(d['x'])}")
        self.out(f"xd   = {self._xfmt(d['xd'])}")
        self.out(f"tau  = {self._fmt(d['tau'], 3)} N m")
        self.out(f"F    = {self._fmt(d['F'], 3)} ({self._f_units()}; J^T F = tau - G, least "
                 f"squares)")
        self.out(f"kp   = {self._fmt(d['kp'], 1)}   kv = {self._fmt(d['kv'], 1)}"
                 f"   ({MODES[sim.mode].gains if sim.mode in MODES else 'joint'} space)")

    def c_plot(self, _, args):
        from .plots import figure_path, plot_recording
        from .recording import load_recording
        what, out, files = "q,tau,x,error,xy", None, []
        it = iter(args)
        for a in it:
            if a == "--what":
                what = next(it, what)
            elif a == "--out":
                out = next(it, None)
            else:
                files.append(a)
        src = files[0] if files else self.last_plot_source
        if src is None:
            raise CommandError("nothing to plot: give a recording file or gather one first")
        out = figure_path(src, out)
        rec = load_recording(src)
        plot_recording(rec, what, out)
        self.out(f"wrote {out}")

    def c_controller(self, _, args):
        if len(args) != 2 or args[0] != "load":
            raise CommandError("controller takes 'load FILE'")
        names = self.live.load_controller(args[1])     # (a law that runs in Python says so)
        self.out(f"loaded {', '.join(names) if names else 'no laws'} from {args[1]}")

    def c_wait(self, _, args):
        vals = _nums(args, "wait")
        if len(vals) != 1 or not (0 <= vals[0] <= WAIT_MAX):
            raise CommandError(f"wait takes one number of seconds in [0, {WAIT_MAX:g}]")
        self.live.wait(vals[0])

    def c_speed(self, _, args):
        if args:
            if len(args) != 1:
                raise CommandError("speed takes one value")
            self.live.set_speed(args[0])
        s = self.live.speed
        self.out(f"speed {'max' if math.isinf(s) else f'{s:g}x'}")

    def c_units(self, _, args):
        if args:
            if args[0] not in ("deg", "rad"):
                raise CommandError(f"units are deg or rad, got {args[0]!r}")
            self.deg = args[0] == "deg"
        self.out(f"angles in {self._au}")

    def c_reset(self, _, args):
        r = self.sim.robot
        q = None
        if args:
            vals = _nums(args, "reset")
            if len(vals) != r.dof:
                raise CommandError(f"reset takes {r.dof} joint angles")
            q = np.radians(vals) if self.deg else np.asarray(vals)
        self.live.reset(q)
        self.out(f"at rest, float, q = {self._fmt(self._ang(self.sim.q))} {self._au}")

    def c_pause(self, name, args):
        self.live.paused = name == "pause"
        self.out("paused" if self.live.paused else "running")

    def c_quit(self, _, args):
        self.done = True


# -- the program ------------------------------------------------------------------------------
def _interactive(shell, live, pt_input=None, pt_output=None):
    from prompt_toolkit import PromptSession
    from prompt_toolkit.completion import Completer, Completion

    class _Words(Completer):
        """What may follow the text before the cursor (Shell.complete)."""
        def get_completions(self, document, complete_event):
            before = document.text_before_cursor
            word = "" if before.endswith((" ", ";")) else before.split()[-1].split(";")[-1] \
                if before.split() else ""
            for w in shell.complete(before):
                if w.startswith(word):
                    yield Completion(w, start_position=-len(word))
    from prompt_toolkit.history import FileHistory, InMemoryHistory
    from prompt_toolkit.patch_stdout import patch_stdout
    try:
        hist = FileHistory(str(Path.home() / ".pumasim_history"))
    except OSError:
        hist = InMemoryHistory()
    session = PromptSession(history=hist, input=pt_input, output=pt_output)
    shell.out("pumasim shell: 'help' lists the commands; Ctrl-C floats the arm, twice exits")
    interrupts = 0
    with patch_stdout(raw=True):
        while not shell.done:
            try:
                line = session.prompt(PROMPT, completer=_Words())
                interrupts = 0
            except KeyboardInterrupt as e:
                if isinstance(e, Interrupted) and e.signum != 2:
                    raise                       # SIGTERM / SIGHUP: save and leave
                interrupts += 1
                if interrupts >= 2:
                    break
                shell._ctrl_c("float (Ctrl-C again to exit)")
                continue
            except EOFError:
                break
            shell.execute(line)


def _scripted(shell, lines):
    for line in lines:
        if not shell.execute(line):
            break


def main(a):
    """Entry point of ``pumasim shell`` (``a``: the arguments parsed by
    :func:`pumasim.cli.build_parser`; from a list of strings, ``pumasim.cli.main(["shell",
    ...])``). Exit status 0; 1 when a scripted command (``-c``, or lines on stdin) failed (the
    script goes on after it, as at the prompt) or a gather could not be saved; 2 for a wrong
    start-up argument; after Ctrl-C / SIGTERM / SIGHUP outside the prompt 130 / 143 / 129,
    once the gather in progress is saved."""
    if a is None or isinstance(a, (list, tuple)):   # the parser lives in cli (which imports us)
        raise TypeError("pumasim.shell.main takes the parsed arguments; for a list of strings "
                        "call pumasim.cli.main(['shell', ...])")
    interactive = a.commands is None and sys.stdin.isatty()
    speed = a.speed if a.speed is not None else ("1" if interactive or a.view else "max")
    try:
        live = LiveSim(a.robot, speed=speed)
    except (InputError, ValueError) as e:
        print(f"pumasim shell: error: {e}", file=sys.stderr)
        return 2
    shell = Shell(live, deg=not a.rad, interactive=interactive)
    live.listeners.append(lambda msg: print(msg, flush=True))
    viewer = None
    if a.view:
        from .viewer import open_view
        viewer = open_view(live, a, "pumasim shell")
        if viewer is None:
            return 2
        print(f"3D view on {viewer.url}", flush=True)
    if interactive or a.view or a.realtime:
        live.start()
    rc, status, why = 0, "ok", None
    with interrupts() as sig:
        shell.signals = sig
        try:
            if a.commands is not None:
                _scripted(shell, [a.commands])
            elif interactive:
                _interactive(shell, live)
            else:
                _scripted(shell, sys.stdin)
        except KeyboardInterrupt as e:
            signum = e.signum if isinstance(e, Interrupted) else 2
            rc = 128 + signum
            why = Interrupted(signum).name
            status = "interrupted"
        finally:
            if rc >= 128 and live.gathered >= SAY_SAVING:    # (seconds of writing: say so)
                print(f"pumasim shell: {why}: saving {live.gathered} gathered ticks to "
                      f"{live.gathering}...", file=sys.stderr, flush=True)
            try:
                res = live.stop(status, why and f"the session ended by {why} at t = "
                                f"{live.sim.t:.3f} s")   # saves a gather in progress
            except SaveError as e:
                res = None
                print(f"pumasim shell: error: {e}", file=sys.stderr, flush=True)
                rc = rc or 1
            if viewer is not None:
                viewer.close()
    if rc >= 128:
        print(f"pumasim shell: {why}: stopped at t = {live.sim.t:.3f} s" +
              (f"; gathered {res[1]} ticks to {res[0]}" if res else ""), file=sys.stderr,
              flush=True)
    elif res:
        print(f"gathered {res[1]} ticks to {res[0]}", flush=True)
    if live.unsaved is not None and rc == 0:
        rc = 1
    if shell.errors and not interactive and rc == 0:
        print(f"pumasim shell: {shell.errors} command{'s' if shell.errors > 1 else ''} "
              f"failed", file=sys.stderr, flush=True)
        rc = 1
    return rc
