"""pumasim shell: commands, units, scripts, gathers, robustness."""
import subprocess
import sys

import numpy as np
import pytest

from pumasim.live import LiveSim
from pumasim.recording import load_recording
from pumasim.shell import Shell

from helpers import said




def test_mode_goal_in_degrees_and_wait_lets_exact_time_pass(sh):
    sh.execute("njmove 10 20 30")
    assert sh.sim.mode == "njmove"
    assert np.allclose(sh.sim._plan.q, np.radians([10, 20, 30]))
    sh.execute("wait 1.5")
    assert sh.sim.t == pytest.approx(1.5, abs=1e-9)
    sh.execute("wait 2.5; q")
    assert sh.sim.t == pytest.approx(4.0, abs=1e-9)
    shown = [float(v) for v in said(sh).split("[")[-1].split("]")[0].split(",")]
    assert np.allclose(shown, np.degrees(sh.sim.q), atol=1e-4)
    assert np.allclose(shown, [10, 20, 30], atol=1.0)     # settled near the goal (stiction)
    sh.execute("units rad; njmove 0.1 0.2 0.3")
    assert np.allclose(sh.sim._plan.q, [0.1, 0.2, 0.3])


def test_op_space_goal_alpha_in_degrees(sh):
    sh.execute("goto 0.6 0.4 10")
    assert np.allclose(sh.sim._plan.x, [0.6, 0.4, np.radians(10)])
    sh.execute("wait 3; x")
    x = sh.sim.x
    assert np.allclose(x[:2], [0.6, 0.4], atol=5e-3)
    assert f"{np.degrees(x[2]):.4f} deg" in said(sh)


def test_wrong_commands_explain_and_never_stop_the_simulation(sh):
    sh.execute("njmove 10 20 30; wait 0.2")
    said(sh)
    for bad, why in (("bogus 1", "unknown command 'bogus'"),
                     ("njmove 1 2", "takes 3 goal values"),
                     ("njmove a b c", "'a' is not a number"),
                     ("kp 1 2", "takes 1 or 3 values"),
                     ("kp -5", "in [0, 1e+09]"),
                     ("friction maybe", "on or off"),
                     ("robot nope", "unknown robot"),
                     ("speed 0.01", ">= 0.1"),
                     ("gather start out.xyz", "unknown recording format"),
                     ("gather stop", "not gathering"),
                     ("wait -1", "wait takes"),
                     ("controller load /nonexistent.py", "no controller file"),
                     ("proj2 1", "takes no goal values")):
        sh.execute(bad)
        text = said(sh)
        assert why in text, (bad, text)
        assert text.startswith("error:") and "usage:" in text or "unknown command" in text
        assert len(text.splitlines()) <= 2
    assert sh.sim.mode == "njmove"
    t = sh.sim.t
    sh.execute("wait 0.1")
    assert sh.sim.t == pytest.approx(t + 0.1)


def test_gains_show_set_save_load(sh, tmp_path):
    sh.execute("njmove 0 0 0; kp 100 200 300; kv 7")
    kp, kv = sh.sim.gains["njmove"]
    assert kp.tolist() == [100, 200, 300] and kv.tolist() == [7, 7, 7]
    assert "kp = [100.00, 200.00, 300.00]" in said(sh)
    sh.execute("kp proj2")
    assert "proj2: kp = [5000.00, 4500.00, 180.00]" in said(sh)
    for name in ("g.json", "gains_puma3.txt"):
        sh.execute(f"gains save {tmp_path / name}")
        sh.sim.gains["njmove"] = (np.ones(3), np.ones(3))
        sh.execute(f"gains load {tmp_path / name}")
        assert sh.sim.gains["njmove"][0].tolist() == [100, 200, 300]
        assert sh.sim.gains["proj2"][1].tolist() == [150, 40, 11]
    txt = (tmp_path / "gains_puma3.txt").read_text().split("\n")
    assert int(txt[0]) == len(sh.sim.modes) and txt[1] == "3"      # the original's layout


def test_gather_to_every_format_and_plot(sh, tmp_path):
    for ext in ("csv", "npz", "mat", "txt"):
        f = tmp_path / f"run.{ext}"
        sh.execute(f"gather start {f}; njmove 5 5 5; wait 0.5; gather stop")
        assert "gathered 250 ticks" in said(sh)
        rec = load_recording(f, robot="puma3")
        assert len(rec) == 250
        assert np.allclose(np.diff(rec.t), 0.002)
    sh.execute(f"plot {tmp_path / 'run.csv'}")
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_switches_obstacles_line_robot(sh):
    sh.execute("friction off; torque-limits off; jlimit on; stops on")
    s = sh.sim
    assert (s.friction, s.torque_limits, s.joint_limit_potential, s.joint_stops) == \
        (False, False, True, True)
    sh.execute("obstacle add 0.5 0.3 0.05")
    c, rad = s.obstacles[0]
    assert rad == 0.05 and np.allclose(s.robot.model.selection @ c, [0.5, 0.3])
    assert np.isclose(c[1], s.robot.fk(s.q)[1, 3])          # in the arm's plane
    sh.execute("line")
    assert "no line set yet" in said(sh)
    sh.execute("jlimit off")
    sh.execute("obstacle del 0; line 0.5 0.3 1 0")
    assert not s.obstacles and np.allclose(s.line[1], [1, 0, 0]) and s.mode == "line"
    sh.execute("wait 2")
    assert abs(s.x[1] - 0.3) < 0.01                         # the tip went to the line
    sh.execute("line off")
    assert s.mode == "float" and s.line is None
    sh.execute("robot puma560")
    assert sh.sim.robot.dof == 6 and sh.sim.mode == "float"
    assert sh.sim.friction is False                          # switches are kept
    sh.execute("jgoto 10 10 10 10 10 10; wait 2")
    assert np.allclose(sh.sim.q, np.radians(10), atol=np.radians(1))


def test_failing_user_law_and_divergence_are_reported_then_float(sh, tmp_path):
    f = tmp_path / "laws.py"
    f.write_text("def mine(state):\n    raise RuntimeError('oops')\n"
                 "def wild(state):\n    return 1e9 * (state.q + 1)\n")
    msgs = []
    sh.live.listeners.append(msgs.append)
    sh.execute(f"controller load {f}; mine; wait 0.1")
    assert sh.sim.mode == "float"
    assert any("oops" in m and "mine" in m for m in msgs)
    sh.execute(f"torque-limits off; gather start {tmp_path / 'd.npz'}; wild; wait 0.5")
    assert sh.sim.mode == "float"
    assert any("diverged" in m for m in msgs)
    sh.execute("gather stop")
    rec = load_recording(tmp_path / "d.npz")
    assert len(rec) > 0                                      # kept up to the divergence
    assert np.all(np.isfinite(sh.sim.q))


def test_controller_load_says_which_laws_run_in_python_and_why(sh, tmp_path):
    """The prompt's `controller load` printed only "loaded mypd from ..." when numba refused
    the law: the reason went to sim.events alone (helper-37). It is said at the prompt."""
    f = tmp_path / "py_laws.py"
    f.write_text("import json\ndef mypd(state):\n    json.dumps([1])\n    return state.G\n")
    msgs = []
    sh.live.listeners.append(msgs.append)
    sh.execute(f"controller load {f}")
    assert any("law mypd runs in Python: numba cannot compile mypd" in m for m in msgs), msgs


def _run(args, stdin=None, cwd=None):
    return subprocess.run([sys.executable, "-m", "pumasim.cli", "shell", *args], input=stdin,
                          capture_output=True, text=True, timeout=300, cwd=cwd)


def test_script_from_c_and_from_stdin(tmp_path):
    p = _run(["-c", "proj1; wait 2; bogus; q; gather start g.csv; proj2; wait 1; quit; q"],
             cwd=tmp_path)
    # the script goes on after a failed command, and its exit status says one failed
    assert p.returncode == 1, p.stderr
    assert "pumasim shell: 1 command failed" in p.stderr
    lines = p.stdout.splitlines()
    assert "error: unknown command 'bogus'" in p.stdout
    qline = next(ln for ln in lines if ln.startswith("q = "))
    q = np.radians([float(v) for v in qline[5:].split("]")[0].split(",")])
    import pumasim
    from pumasim.sim import proj1_goal
    assert np.allclose(q, proj1_goal(pumasim.robot("puma3")), atol=0.02)
    assert "gathered 500 ticks to g.csv" in p.stdout                # saved on quit
    assert len(load_recording(tmp_path / "g.csv")) == 500
    assert sum(ln.startswith("q = ") for ln in lines) == 1          # nothing after quit
    p = _run([], stdin="njmove 10 0 0\nwait 1\nstatus\n", cwd=tmp_path)
    assert p.returncode == 0 and "mode njmove" in p.stdout and "t = 1.000 s" in p.stdout


def test_interactive_prompt_ctrl_c_floats_then_exits():
    from prompt_toolkit.input import create_pipe_input
    from prompt_toolkit.output import DummyOutput
    from pumasim.shell import _interactive
    out = []
    live = LiveSim("puma3", speed="max")
    sh = Shell(live, out=out.append)
    with create_pipe_input() as inp:
        inp.send_text("njmove 10 0 0\r")
        inp.send_text("\x03")           # Ctrl-C: float
        inp.send_text("q\r")
        inp.send_text("\x03\x03")       # twice: exit
        _interactive(sh, live, pt_input=inp, pt_output=DummyOutput())
    assert "mode njmove" in out and "float (Ctrl-C again to exit)" in out
    assert any(o.startswith("q = ") for o in out)
    assert live.sim.mode == "float"
    live.stop()


def test_completion_words(sh):
    w = sh.words()
    for x in ("njmove", "proj2", "gather", "puma560", "torque-limits", "help"):
        assert x in w
    sh.execute("help")
    text = said(sh)
    assert "gather start FILE | stop" in text and "proj3" in text
    sh.execute("help njmove")
    assert "njmove q1 q2 q3   (angles in deg)" in said(sh)
    from pumasim.modes import MODES
    for name, m in MODES.items():        # every built-in mode: the table's usage and law
        sh.execute(f"help {name}")
        text = said(sh)
        assert m.help in text and m.usage(sh.sim.op_robot) in text


# as good as a law that never returns, compiled, to a simulator that waits 0.2 s for it:
# a first tick of 2e9 additions (a second or more; the thread left behind ends after it)
SLOW_FIRST_TICK = ("def stuck(state):\n    x = 0.0\n"
                   "    while state.mode_time < 0.5 * state.dt and x < 2e8:\n"
                   "        x += 0.1\n    return state.G\n")


def _until_the_servo_thread_is_in_the_law(live):
    """Wait until the servo thread holds the session's lock (it is inside the law)."""
    import time
    t0 = time.monotonic()
    while live.lock.acquire(timeout=0.05):
        live.lock.release()
        assert time.monotonic() - t0 < 30


@pytest.mark.parametrize("source,compiled,why", [
    ("def stuck(state):\n    while True:\n        pass\n", False, "LawInterrupted"),
    (SLOW_FIRST_TICK, True, "did not return")])
def test_ctrl_c_stops_a_user_law_stuck_in_a_loop(tmp_path, source, compiled, why):
    """A law that never returns, run by the servo thread: Ctrl-C (interrupt_law) makes it
    fail like any other law; the arm floats and time goes on. Compiled, it used to hold the
    session's lock for ever (the prompt hung at Ctrl-C): its chunk is watched from Python,
    which gives up on it."""
    import time
    law = tmp_path / "stuck.py"
    law.write_text(source)
    out = []
    live = LiveSim("puma3", speed=1.0)
    live.sim.warn = False
    live.sim.LAW_GRACE_S = 0.2
    live.listeners.append(out.append)
    sh = Shell(live, out=out.append, interactive=True)
    sh.execute(f"controller load {law}")
    assert ("stuck" in live.sim.compiled_laws) == compiled
    live.start()
    sh.execute("stuck")
    _until_the_servo_thread_is_in_the_law(live)
    sh._ctrl_c()
    assert live.sim.mode == "float"
    assert any(why in o for o in out), out
    t = live.sim.t
    t0 = time.monotonic()
    while live.sim.t <= t + 0.05 and time.monotonic() - t0 < 20:
        time.sleep(0.05)
    assert live.sim.t > t + 0.05
    live.stop()


@pytest.mark.parametrize("compile_", [False, True])
def test_a_mode_change_gets_through_a_law_stuck_in_a_loop(tmp_path, compile_):
    """The view's mode change (LiveSim.set_mode, from viser's thread) waited for the
    session's lock for ever while a user law looped in the servo thread: the browser's
    only way out hung. It now interrupts the law (it fails, the arm floats) and the new
    mode is set; a mode change that does not wait on a law takes the lock at once."""
    import time
    law = tmp_path / "stuck.py"
    law.write_text(SLOW_FIRST_TICK if compile_ else
                   "def stuck(state):\n    while True:\n        pass\n")
    live = LiveSim("puma3", speed=1.0)
    live.sim.warn = False
    live.sim.LAW_GRACE_S = 0.2
    live.sim.load_controller(law, compile=compile_)
    assert ("stuck" in live.sim.compiled_laws) == compile_
    live.set_mode("njhold")                     # (not stuck: at once)
    live.start()
    live.set_mode("stuck")
    _until_the_servo_thread_is_in_the_law(live)
    t0 = time.monotonic()
    live.set_mode("njhold")
    assert time.monotonic() - t0 < 8
    assert live.sim.mode == "njhold"
    assert any("user law stuck of mode stuck failed" in m for _, m in live.sim.events)
    live.stop()


def test_a_goal_out_of_reach_is_said_at_the_prompt(sh):
    """What set_mode reports reaches the prompt's listeners (it used to stay in
    sim.events): an op-space goal out of reach, and xtrack staying put."""
    lines = []
    sh.live.listeners.append(lines.append)
    sh.execute("goto 5 5 0")
    sh.execute("xtrack 5 5 0")
    sh.execute("goto 0.6 0.4 10")
    assert len(lines) == 2, lines
    assert "goto: goal x 5.0000 m, y 5.0000 m, alpha 0.0000 deg is out of reach" in lines[0]
    assert "xtrack: goal [5.0, 5.0, 0.0] is unreachable; staying put" in lines[1]
    assert said(sh).splitlines() == ["mode goto", "mode xtrack", "mode goto"]


def test_status_has_no_torque_before_a_tick_or_after_reset(sh):
    """tau is the last tick's: none before the first, none after reset (it showed zeros,
    then the previous mode's torque)."""
    sh.execute("status")
    assert "tau = none yet" in said(sh)
    sh.execute("njmove 10 20 30; wait 0.2; tau")
    tau = said(sh).splitlines()[-1]
    assert tau.startswith("tau = [") and "N m" in tau
    sh.execute("reset; status")
    out = said(sh)
    assert "tau = none yet" in out and "F = " not in out
    sh.execute("wait 0.1; status")
    out = said(sh)
    assert "tau = [" in out and "] (N, N, N m)   kp" in out     # F's units: x, y, alpha


def test_obstacle_echo_and_angle_rules_in_the_units_typed(sh):
    """A planar arm's obstacle comes back as typed (x, y) and as the world point; a rule
    between angle settings (qmin < qmax) speaks degrees at a degrees prompt."""
    sh.execute("obstacle add 0.5 0.3 0.1")
    assert said(sh) == "obstacle 0: centre (x 0.500, y 0.300) m, world [0.500, 0.150, " \
                       "0.300] m, radius 0.100 m"
    sh.execute("set qmin 300 0 0")
    assert "got qmin [300.000, 0.000, 0.000], qmax [43.000, 240.000, 100.000] deg" in said(sh)


def test_reports_at_the_degree_prompt_are_in_degrees(sh):
    """At the default degree prompt, `njtrack 400 0 0` was reported as "goal q = [6.9813,
    0.0, 0.0] rad ... degrees meant?" and an unreachable goto's alpha in rad; `set dqmax 0`
    said it "must be 3 values" (one is accepted: the range is what is wrong); `obstacle
    del 7` with none said "0..-1"; a wrong goal count printed np.float64(...) (helper-36)."""
    msgs = []
    sh.live.listeners.append(msgs.append)
    assert sh.deg
    sh.execute("njtrack 400 0 0")
    lim = [m for m in msgs if "outside the joint limits" in m]
    assert lim and "goal q = [400.0, 0.0, 0.0] deg" in lim[0], msgs
    assert "-223" in lim[0] and "degrees meant" not in lim[0]
    sh.execute("goto 5 5 0")
    assert any("alpha 0.0000 deg is out of reach" in m for m in msgs), msgs
    said(sh)
    for line, want in (("set dqmax 0", "must be in [5.72958e-08, 5729.58] deg/s on every "
                                       "joint, got 0"),
                       ("set dqmax 1 2", "must be one value or 3 (one per joint), each in"),
                       ("set qmin -900", "must be in [-720, 720] deg on every joint, got -900"),
                       ("obstacle del 7", "no obstacle '7' (there are none)"),
                       ("proj1 1 2", "takes no goal or 3 goal values, got 2: [1.0, 2.0]")):
        sh.execute(line)
        text = said(sh)
        assert want in text, (line, text)
    sh.execute("units rad; njtrack 7 0 0")
    assert any("7.0, 0.0, 0.0] rad" in m and "degrees meant?" in m for m in msgs), msgs


def test_the_gains_of_a_law_of_your_own_at_the_prompt(sh, tmp_path):
    """`kp hold0` for a law of the user's own said "KeyError: 'hold0'" while `status`
    showed kp 400 (helper-38): it runs with the default until set, and the prompt says so
    and sets it."""
    f = tmp_path / "own.py"
    f.write_text("def hold0(state):\n    return state.G - state.kp * state.q\n")
    sh.execute(f"controller load {f}")
    said(sh)
    sh.execute("kp hold0")
    assert "hold0: kp = [400.00, 400.00, 400.00]" in said(sh)
    sh.execute("kp hold0 50")
    assert "hold0: kp = [50.00, 50.00, 50.00]" in said(sh)
    assert list(sh.sim.gains["hold0"][0]) == [50.0] * 3
    sh.execute("kp nomode 5")
    assert "no gains for mode 'nomode': no such mode" in said(sh)
