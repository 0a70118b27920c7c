"""The ``pumasim`` command line. Heavy modules are imported per sub-command (fast start-up)."""
from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path

__all__ = ["main"]


class UsageError(ValueError):
    """A wrong argument: one line, exit status 2."""


def _floats(vals, deg, what="value"):
    out = []
    for v in vals:
        try:
            f = float(v)
        except ValueError:
            hint = (f" (separate the values with spaces: {' '.join(v.split(','))})"
                    if "," in str(v) else "")
            raise UsageError(f"{what} {v!r} is not a number{hint}") from None
        if not math.isfinite(f):
            raise UsageError(f"{what} {v!r} is not a finite number")
        out.append(f)
    return [math.radians(v) for v in out] if deg else out


def _port(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer in 0..65535, got "
                                         f"{text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port must be an integer in 0..65535, got {v}")
    return v


def _finite(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def _cmd_report(a):
    from .report import generate
    res = generate(a.out, progress=not a.quiet)
    print(f"report written to {a.out}/index.html ({res['elapsed_s']:.1f} s)")


def _cmd_export(a):
    from .robot import robot
    from .recording import write_text
    text = robot(a.name).to_urdf(z_up=not a.base_root)
    if a.out:
        write_text(a.out, text)
        print(f"wrote {a.out}")
    else:
        sys.stdout.write(text)


DEFAULT_DURATION = 5.0      # s, for a mode whose plan has no end
SETTLE = 1.0                # s after a spline's end, to see the arm settle
FAR_FROM_START = 0.05       # m from the circle's start: a course mode starts saturated


def _mode_duration(sim, mode):
    """The default duration of ``mode`` just entered on ``sim``: its plan's end where it has
    one (proj3: its 20 s; a spline: its duration plus SETTLE s), one revolution for proj2,
    else DEFAULT_DURATION."""
    from .modes import MODES
    from .sim import CIRCLE
    m = MODES.get(mode)
    end = sim.plan_end
    if m is not None and m.plan == "circle":
        return float(end) if math.isfinite(end) else 2 * math.pi / CIRCLE["rate"]
    if math.isfinite(end) and end > 0:
        return float(end) + SETTLE
    return DEFAULT_DURATION


def _run_warnings(sim, mode):
    """One line: a course mode that starts far from the circle's start (a goal that looks
    like degrees is the Simulator's own note, printed with its events)."""
    import numpy as np
    from .modes import MODES
    from .sim import CIRCLE
    m = MODES.get(mode)
    out = []
    if m is None:
        return out
    r = sim.robot
    if m.course and m.plan == "circle" and r.model.opspace == "planar":
        c = CIRCLE
        start = np.array(c["centre"]) + c["radius"] * np.array([math.cos(c["start_angle"]),
                                                                math.sin(c["start_angle"])])
        d = float(np.linalg.norm(sim.x[:2] - start))
        if d > FAR_FROM_START:
            out.append(f"hint: {mode} starts {d:.3f} m from the circle's start "
                       f"({start[0]:.2f}, {start[1]:.2f}) m, so it begins saturated; run "
                       f"proj1 first (pumasim shell -c \"proj1; wait 3; {mode}; ...\") or start "
                       f"there with --q0 {','.join(f'{v:.4f}' for v in _proj1_q(r))}")
    return out


def _proj1_q(r):
    from .sim import proj1_goal
    return proj1_goal(r)


def _cmd_run(a):
    import numpy as np
    from .recording import Interrupted
    from .robot import InputError
    from .sim import SimulationError, Simulator, goal_from_user, split_elbow, x_text
    if a.out:
        from .recording import check_writable, format_of
        format_of(a.out)
        check_writable(a.out)
    sim = Simulator(a.robot, dt=a.dt, friction=not a.no_friction,
                    torque_limits=not a.no_torque_limits, joint_stops=a.joint_stops)
    sim.warn = False                   # problems are printed below, one line each
    if a.controller:
        loaded = sim.load_controller(a.controller)
        if a.mode not in loaded:        # (the built-in law would run, as if it were theirs)
            import difflib
            near = difflib.get_close_matches(a.mode, loaded, n=1)
            raise InputError(f"{a.controller} has no law {a.mode} (its functions: "
                             f"{', '.join(loaded) or 'none'})" +
                             (f"; did you mean to name {near[0]} {a.mode}?" if near else "") +
                             f": a law is a function named after its mode, def {a.mode}(state)")
        if not a.quiet:
            print(f"loaded {', '.join(loaded)} from {a.controller}", file=sys.stderr)
    if a.q0:
        try:
            sim.reset(_floats(a.q0.replace(",", " ").split(), a.deg, "--q0"))
        except InputError as e:
            raise InputError(f"--q0: {e}") from None
    r = sim.robot
    words, elbow = split_elbow(sim.op_robot, a.mode, a.args)    # (an IK mode's branch)
    goal = goal_from_user(sim.op_robot, a.mode, _floats(words, False, "goal value"), a.deg)
    sim.report_deg = a.deg
    kw = {} if elbow is None else {"elbow": elbow}
    if a.kp:
        kw["kp"] = _floats(a.kp.replace(",", " ").split(), False, "--kp")
    if a.kv:
        kw["kv"] = _floats(a.kv.replace(",", " ").split(), False, "--kv")
    sim.set_mode(a.mode, *goal, **kw)
    for line in _run_warnings(sim, a.mode):
        print(line, file=sys.stderr)
    duration = a.duration
    if duration is None:
        duration = _mode_duration(sim, a.mode)
        if not a.quiet:
            print(f"{a.mode}: {duration:g} s (its default; --duration changes it)",
                  file=sys.stderr)
    try:
        rec = sim.run(duration, progress=not a.quiet, out=a.out)
    except SimulationError as e:
        print(f"pumasim run: error: {e}", file=sys.stderr)
        if a.out:
            print(f"partial recording saved to {a.out}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:
        sig = e if isinstance(e, Interrupted) else Interrupted(2)
        _print_events(sim)          # (a compiled law that did not return says so)
        rec = getattr(e, "recording", None) or sim.recording
        # (a run streamed to its file keeps only its last chunk in memory: the file's rows)
        rows = 0 if rec is None else int(rec.meta.get("rows", len(rec)))
        saved = f"; {rows} ticks saved to {a.out}" if a.out and Path(a.out).exists() and \
            not _unsaved(sim) else ""
        print(f"pumasim run: interrupted ({sig.name}) at t = {sim.t:.3f} s{saved}",
              file=sys.stderr, flush=True)
        return sig.exit_code
    _print_events(sim)
    if not len(rec):
        print(f"{a.mode} on {r.name}: 0 ticks (duration {duration:g} s)")
    else:
        q, unit = (np.degrees(rec.q[-1]), "deg") if a.deg else (rec.q[-1], "rad")
        print(f"{a.mode} on {r.name}: {len(rec)} ticks, final q = "
              f"{np.round(q, 5).tolist()} {unit}, x: {x_text(sim.op_robot, rec.x[-1], a.deg, 5)}")
    if a.out:
        print(f"recording saved to {a.out}")
    if rec.status != "ok":
        print(f"pumasim run: error: {rec.meta.get('error', rec.status)}", file=sys.stderr)
        return 1
    return 0


def _print_events(sim):
    """What the run reported (sim.events), a line each on stderr; a failing law's traceback
    only with PUMASIM_DEBUG=1."""
    import os
    for t, msg in sim.events:
        text = msg if os.environ.get("PUMASIM_DEBUG") else msg.strip().splitlines()[0]
        print(f"[t = {t:.3f} s] {text}", file=sys.stderr)


def _unsaved(sim):
    return any("could not save" in m for _, m in sim.events[-3:])


def _cmd_plot(a):
    from .plots import figure_path, plot_recording
    from .recording import load_recording
    out = figure_path(a.recording, a.out)         # (refused before the load if it is it)
    rec = load_recording(a.recording, robot=a.robot)
    plot_recording(rec, a.what, out)
    print(f"wrote {out}")


_CUBIC = "q(t) = a0 + a1 t + a2 t^2 + a3 t^3 (rad, s)"


def _per_joint(v):
    """A value per joint as printed: one number for one joint, else the list."""
    import numpy as np
    v = np.round(np.ravel(v), 6).tolist()
    return f"{v[0]:g}" if len(v) == 1 else str(v)


def _print_coeffs(c):
    """A cubic's coefficients (4, joints) or (4,), one line a joint."""
    import numpy as np
    c = np.asarray(c).reshape(4, -1)
    for j in range(c.shape[1]):
        print(f"  joint {j + 1}: a0..a3 = {(np.round(c[:, j], 6) + 0.0).tolist()}")


def _cmd_traj(a):
    import numpy as np
    from . import trajectory as tr
    pts = [_floats(p.replace(",", " ").split(), a.deg, "point value") for p in a.points]
    if len({len(p) for p in pts}) > 1 or not pts[0]:
        raise UsageError(f"every point needs the same number of values, got "
                         f"{[len(p) for p in pts]}")
    if a.kind in ("cubic", "lspb") and len(pts) != 2:
        raise UsageError(f"{a.kind} takes two points (start and end), got {len(pts)}")
    if a.kind == "cubic" and a.tf is None:
        raise UsageError("cubic needs --tf (the duration, s)")
    if a.kind == "cubic-via":
        if not a.times:
            raise UsageError("cubic-via needs --times, one per point, comma separated")
        times = _floats(a.times.split(","), False, "time")
        if len(times) != len(pts):
            raise UsageError(f"--times has {len(times)} values for {len(pts)} points")
        prof = tr.CubicVia(pts, times, velocities=a.velocities)
        print(f"via velocities ({a.velocities}), rad/s:")
        for t, v in zip(times, np.asarray(prof.velocities).reshape(len(times), -1)):
            print(f"  point at t = {t:g} s: {(np.round(v, 6) + 0.0).tolist()}")
        print(_CUBIC + ", t from the segment's start")
        for i, c in enumerate(prof.coeffs):
            print(f"segment {i + 1} [{times[i]:g}, {times[i + 1]:g}] s:")
            _print_coeffs(c)
    elif a.kind == "cubic":
        prof = tr.Cubic(pts[0], pts[1], a.tf)
        print(_CUBIC)
        _print_coeffs(prof.coeffs)
    else:
        kw = {"tf": a.tf, "amax": a.amax, "vmax": a.vmax}
        if a.deg:
            kw["amax"] = None if a.amax is None else math.radians(a.amax)
            kw["vmax"] = None if a.vmax is None else math.radians(a.vmax)
        prof = tr.LSPB(pts[0], pts[1], **{k: v for k, v in kw.items() if v is not None})
        print(f"tf = {prof.tf:.6g} s, tb = {_per_joint(prof.tb)} s, cruise v = "
              f"{_per_joint(prof.v)} rad/s, a = {_per_joint(prof.a)} rad/s^2")
    if a.plot:
        from .plots import plot_trajectory
        title = {"cubic": "cubic", "cubic-via": "cubic through via points",
                 "lspb": "LSPB (parabolic blends)"}[a.kind] + " profile"
        plot_trajectory(prof, a.plot, title=title, deg=a.deg)
        print(f"wrote {a.plot}")


def _cmd_shell(a):
    from .shell import main as shell_main
    return shell_main(a)


def _live_args(s, speed_default, speed_help):
    """The arguments of a live session (shell, view): robot, speed and where to serve."""
    s.add_argument("--robot", default="puma3", help="a robot (puma560, puma1, puma3, puma4, "
                   "rrr) or a model file (.toml, .prm; FILE:VARIANT for one of its variants) "
                   "(default: %(default)s)")
    s.add_argument("--speed", default=speed_default, help=speed_help)
    s.add_argument("--port", type=_port, default=8080)
    s.add_argument("--host", default="127.0.0.1",
                   help="interface to serve on (default: this machine only)")
    s.add_argument("--no-browser", action="store_true", help="do not open a browser")


def _cmd_view(a):
    from .viewer import main as view_main
    return view_main(a)


def _cmd_bench(a):
    import importlib.util
    import runpy
    from pathlib import Path
    for d in [Path.cwd(), *Path.cwd().parents]:     # the checkout we are in, if any
        if (d / "benchmarks" / "peers.py").exists() and (d / "pyproject.toml").exists():
            sys.path.insert(0, str(d))
            break
    if importlib.util.find_spec("benchmarks") is None:
        raise FileNotFoundError("the benchmark suite lives in the source tree (benchmarks/): "
                                "run 'pumasim bench' from a checkout of pumasim, after "
                                "pip install -e '.[bench]'")
    sys.argv = ["benchmarks"] + list(a.args)          # its own options (and --help)
    runpy.run_module("benchmarks", run_name="__main__")


def _mode_usage(a):
    """``run``'s mode as a user types it with its goal ("njmove q1 q2 q3"), or None."""
    from .modes import MODES
    mode = MODES.get(getattr(a, "mode", None)) if getattr(a, "cmd", None) == "run" else None
    if mode is None:
        return None
    try:
        from .robot import robot as get_robot
        return mode.usage(get_robot(a.robot))
    except Exception:                  # a robot that does not load: the generic form
        return mode.usage()


def _run_epilog():
    """``run --help``'s table of modes (from pumasim.modes) and robots."""
    from .model import available_models
    from .modes import MODES
    lines = ["modes (goal values after the mode; see pumasim.modes):"]
    for m in MODES.values():
        goal = {"joint": "q1..qn", "op": "x (op-space)", "none": "no goal",
                "optional": "[q1..qn]"}[m.goal]
        lines.append(f"  {m.name:<10} {goal:<14} {m.help}")
    lines.append("")
    lines.append("robots: " + ", ".join(available_models()) + ", or a model file "
                 "(arm.toml, puma560.prm, FILE:VARIANT)")
    lines.append("defaults: puma3, friction and torque limits on, joint stops off, gains "
                 "from the robot's gains file")
    return "\n".join(lines)


def build_parser():
    from . import __version__
    p = argparse.ArgumentParser(prog="pumasim", description="The Stanford Puma Simulator, in "
                                "Python. Angles in radians unless --deg is given.")
    p.add_argument("--version", action="version", version=f"pumasim {__version__}")
    sub = p.add_subparsers(dest="cmd")
    s = sub.add_parser("report", help="reproduce the course assignment (HTML + results.json)")
    s.add_argument("--out", default="pumasim-report",
                   help="the folder it writes: index.html, the figures, results.json "
                        "(default: %(default)s)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(fn=_cmd_report)
    s = sub.add_parser("export-urdf", help="write a model as URDF")
    s.add_argument("name")
    s.add_argument("--out")
    s.add_argument("--base-root", action="store_true",
                   help="root the file at the model's base frame even when its gravity is "
                        "not -z there (rrr: -y; then set the gravity in the tool by hand). "
                        "Default: a root 'world' whose -z is the gravity, as URDF tools take it")
    s.set_defaults(fn=_cmd_export)
    s = sub.add_parser("run", help="run one control mode and save the recording",
                       description="Run one control mode from rest and save what it did.",
                       epilog=_run_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("mode", help="a control mode (listed below) or a user law's name")
    s.add_argument("args", nargs="*", help="the mode's goal values (radians and metres; "
                   "degrees for the angles with --deg)")
    s.add_argument("--robot", default="puma3", help="a robot (listed below) or a model file "
                   "(.toml, .prm; FILE:VARIANT for one of its variants) (default: %(default)s)")
    s.add_argument("--duration", type=_finite, default=None,
                   help="simulated seconds (default: the mode's plan: a spline's duration "
                   f"+ {SETTLE:g} s, proj2 one revolution (5 s), proj3 20 s; else "
                   f"{DEFAULT_DURATION:g} s)")
    s.add_argument("--dt", type=_finite, default=0.002, help="servo period, s (default: "
                   "%(default)s, the original's 500 Hz)")
    s.add_argument("--q0", help="initial joint angles, comma separated (default: all 0)")
    s.add_argument("--deg", action="store_true", help="angles in degrees")
    s.add_argument("--kp", help="the mode's kp: one value or one per axis, comma separated "
                   "(default: the robot's gains for the mode; 'pumasim shell -c \"kp MODE\"' "
                   "shows them)")
    s.add_argument("--kv", help="the mode's kv, as --kp")
    s.add_argument("--out", help="recording file (.npz, .csv, .mat, .txt)")
    s.add_argument("--controller", help="Python file with user control laws")
    s.add_argument("--no-friction", action="store_true", help="friction off (default: on)")
    s.add_argument("--no-torque-limits", action="store_true",
                   help="torque limits off (default: on)")
    s.add_argument("--joint-stops", action="store_true", help="hard stops at q_min / q_max")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(fn=_cmd_run)
    from .plots import WHAT
    s = sub.add_parser("plot", help="plot a recording")
    s.add_argument("recording")
    s.add_argument("--what", default="q,tau,x,error,xy",
                   help="panels, comma separated, among: " + ", ".join(WHAT) +
                   " (q, dq, tau against time; x and error per unit, metres and radians; xy "
                   "the tip's path, equal scales: a 3-D tip's top and side views) "
                   "(default: %(default)s)")
    s.add_argument("--out")
    s.add_argument("--robot", help="robot of an original gather file (default: by columns)")
    s.set_defaults(fn=_cmd_plot)
    s = sub.add_parser("traj", aliases=["trajectory"],
                       help="print a trajectory profile's coefficients (--plot: and draw it)")
    s.add_argument("kind", choices=["cubic", "cubic-via", "lspb"])
    s.add_argument("points", nargs="+", help="points, each 'v1,v2,...'")
    s.add_argument("--times", help="cubic-via: times, comma separated")
    s.add_argument("--velocities", default="heuristic",
                   choices=["heuristic", "zero", "continuous"])
    s.add_argument("--tf", type=_finite, help="duration, s (cubic: needed; lspb: with "
                   "--amax or --vmax)")
    s.add_argument("--vmax", type=_finite, help="lspb: cruise velocity limit, rad/s")
    s.add_argument("--amax", type=_finite, help="lspb: acceleration, rad/s^2")
    s.add_argument("--deg", action="store_true", help="points (and limits) in degrees")
    s.add_argument("--plot", help="write a PNG of the profile")
    s.set_defaults(fn=_cmd_traj)
    s = sub.add_parser("shell", help="the interactive PumaSim prompt (with --view: and the 3D view)")
    s.add_argument("-c", dest="commands", help="commands separated by ';', then exit")
    s.add_argument("--realtime", action="store_true",
                   help="scripts: let time run between commands, as at a terminal")
    s.add_argument("--rad", action="store_true", help="angles in radians at the prompt")
    _live_args(s, None, "sim speed: 0.1 .. max (default 1 at a terminal or with --view; "
               "scripts: max, time passing only in 'wait')")
    s.add_argument("--view", action="store_true", help="also serve the 3D view")
    s.set_defaults(fn=_cmd_shell)
    s = sub.add_parser("view", help="the live 3D view of the arm in the browser")
    _live_args(s, "1", "sim speed: 0.1 .. max")
    s.set_defaults(fn=_cmd_view)
    s = sub.add_parser("bench", add_help=False,
                       help="run the benchmark suite (from a checkout; its options: "
                            "pumasim bench --help)")
    s.set_defaults(fn=_cmd_bench)      # (its options pass through: main)
    from .cli_teach import add_subcommands
    add_subcommands(sub)          # derive, check, grade
    return p


def main(argv=None):
    """``pumasim``: 0 on success; 2 for a wrong argument (one line, no traceback); 1 when the
    work failed (a file that cannot be written, a diverged run, a failing user law); 130 /
    143 / 129 after Ctrl-C / SIGTERM / SIGHUP (what was recorded is saved first)."""
    import warnings
    p = build_parser()
    a, rest = p.parse_known_args(argv)
    if getattr(a, "cmd", None) == "bench":      # the suite's own options, its --help too
        a.args = rest
    elif rest:
        p.parse_args(argv)                      # (the usual error for unknown arguments)
    if not getattr(a, "fn", None):
        p.print_help()
        return 0
    name = f"pumasim {a.cmd}"

    def note(message, category, filename, lineno, file=None, line=None):
        print(f"{name}: note: {message}", file=sys.stderr)   # (not a source line: a user's
    shown = warnings.showwarning                            # command, not their code)
    warnings.showwarning = note
    try:
        return _main(a, name)
    finally:
        warnings.showwarning = shown


def _main(a, name):
    import os
    from .recording import Interrupted, interrupts
    with interrupts():
        try:
            rc = a.fn(a)
        except KeyboardInterrupt as e:
            sig = e if isinstance(e, Interrupted) else Interrupted(2)
            print(f"{name}: interrupted ({sig.name})", file=sys.stderr)
            return sig.exit_code
        except (ValueError, TypeError, LookupError, NotImplementedError,
                FileNotFoundError) as e:
            print(f"{name}: error: {e}", file=sys.stderr)
            usage = _mode_usage(a)
            if usage:
                print(f"usage: pumasim run {usage} [options]  (pumasim run --help)",
                      file=sys.stderr)
            return 2
        except BrokenPipeError:          # the reader went away (``| head``): quietly
            with contextlib.suppress(OSError, ValueError):
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())   # (no second error at exit's flush)
            return 141                   # 128 + SIGPIPE, as a program killed by it
        except OSError as e:             # includes SaveError and FileNotFoundError
            print(f"{name}: error: {e}", file=sys.stderr)
            return 1
        except RuntimeError as e:        # SimulationError and the like
            print(f"{name}: error: {e}", file=sys.stderr)
            return 1
        except Exception as e:
            if os.environ.get("PUMASIM_DEBUG"):
                raise
            print(f"{name}: internal error: {type(e).__name__}: {e} (PUMASIM_DEBUG=1 shows "
                  f"the traceback)", file=sys.stderr)
            return 1
    return rc or 0


if __name__ == "__main__":
    sys.exit(main())
