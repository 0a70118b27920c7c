"""The first run says that it compiles (pumasim._warm): numba's cache is read, not guessed."""
import io
import os
import subprocess
import sys

import numpy as np

import pumasim
from pumasim import _warm


def test_an_empty_cache_is_cold_and_says_so_once(tmp_path):
    code = ("from pumasim import _warm\n"
            "print(_warm.cold())\n"
            "assert _warm.announce(parallel=2)\n"
            "assert _warm.announce() is None\n")            # once a process
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "['control', 'loop', 'python', 'robot', 'state']"
    lines = [ln for ln in p.stderr.splitlines() if "compiling" in ln]
    assert len(lines) == 1
    assert lines[0].startswith("pumasim: compiling pumasim's kernels once, about ")
    assert str(tmp_path) in lines[0]
    assert not list(tmp_path.iterdir()) or all(  # checking compiled nothing
        not f.name.endswith(".nbc") for f in tmp_path.rglob("*"))


def _fresh(monkeypatch, cold=None):
    """This process as if it had announced nothing; ``cold``: the kernels to count as not
    in numba's cache (None: ask the cache)."""
    monkeypatch.setattr(_warm, "_state", {"printed": set(), "checked": set()})
    if cold is not None:
        monkeypatch.setattr(_warm, "_cached", lambda f: f not in cold)
    buf = io.StringIO()
    monkeypatch.setattr(sys, "stderr", buf)
    return buf


def test_a_warm_cache_is_silent(monkeypatch):
    r = pumasim.robot("puma3")
    r.x(np.zeros(3))
    r.fk(np.zeros(3))
    sim = pumasim.Simulator("puma3")
    sim.set_mode("proj2")
    sim.run(0.01)                       # compiled (or loaded) and cached by now
    assert _warm.cold(_warm.REPORT) == []
    buf = _fresh(monkeypatch)
    assert _warm.announce(groups=_warm.REPORT) is None and buf.getvalue() == ""
    from pumasim import _simkernels as sk
    buf = _fresh(monkeypatch, cold={sk.run_ticks})
    assert "about" in _warm.announce() and buf.getvalue().count("\n") == 1
    assert _warm.announce() is None                 # one line a process
    c = _warm.COMPILE_S
    if (os.cpu_count() or 1) > 1:       # two processes: the longest, or the sum shared out
        assert _warm.estimate(["loop", "robot"], parallel=2) >= max(
            c["robot"], (c["loop"] + c["robot"]) / 2)


def test_the_compile_line_clears_a_progress_bar_first(monkeypatch):
    """A compile that starts under a running progress bar (a kernel first used mid-run)
    wrote its line into the bar's: "sim proj2:   0%|...pumasim: compiling ...". The bar is
    cleared first and drawn again after the line."""
    from tqdm import tqdm
    from pumasim import _simkernels as sk
    buf = _fresh(monkeypatch, cold={sk.run_ticks})
    bar = tqdm(total=10, file=buf, desc="sim proj2")
    bar.update(3)
    line = _warm.announce()
    bar.update(2)
    bar.close()
    out = buf.getvalue()
    assert line.startswith("pumasim: compiling") and f"\r{line}\n" in out
    before = out[:out.index(line)].rsplit("\r", 2)[-2]
    assert before.strip() == ""                     # the bar's line blanked, not written on


def test_a_start_announces_only_what_it_compiles(monkeypatch, tmp_path):
    """One line a process, before a kernel that is not cached compiles; kernels a process
    does not compile are never asked about (a compiled law never compiles the built-in
    control laws, a run never the Robot's frames, a Python law never the loop): each of
    these printed a line at every start of such a process."""
    from pumasim import _kernels as kn
    from pumasim import _simkernels as sk
    from pumasim import servostate
    law = tmp_path / "laws.py"
    law.write_text("import numpy as np\n"
                   "def proj2(s):\n"
                   "    return s.G - s.kv * s.dq\n")

    def start(cold, compiled=None):
        buf = _fresh(monkeypatch, cold)
        sim = pumasim.Simulator("puma3")
        if compiled is not None:
            sim.load_controller(law, compile=compiled)
        sim.set_mode("proj2")
        sim.run(0.004)
        return buf.getvalue().count("compiling")
    everything = {f for fns in _warm.GROUPS.values() for f in fns}
    assert start(everything) == 1                         # a cold machine: one line
    never = {kn.b_frames}                                 # (a run draws no frames)
    # what each kind of run never compiles, left cold: silent; what it compiles: a line
    assert start(never | {sk.state_part, sk.python_tick, sk.servo_state}) == 0
    assert start(never | {sk.control, sk.python_tick, sk.servo_state}, compiled=True) == 0
    assert start(never | {sk.control, sk.state_part}, compiled=False) == 0
    # a Python law never compiles the loop either (it printed at every start)
    assert start(never | {sk.run_ticks, sk.control, sk.state_part}, compiled=False) == 0
    assert start({sk.control}) == 1
    assert start({sk.state_part}, compiled=True) == 1
    assert start({sk.python_tick}, compiled=False) == 1
    sim = pumasim.Simulator("puma3")
    sim.load_controller(law, compile=True)
    sim.set_mode("proj2")
    sim.run(0.004)
    parts = servostate._PARTS[servostate.loop_functions(sim.compiled_laws["proj2"].fn,
                                                        sim.closed_form())]
    assert parts[1].fn is sk.state_part and parts[2].fn is not sk.control
    r = pumasim.robot("puma3")
    buf = _fresh(monkeypatch, {sk.run_ticks, sk.physics_tick, kn.b_xj})
    r.fk(np.zeros(3))                         # fk alone: the loop and x stay cold, silent
    assert buf.getvalue() == ""
    # kinematics first, then a simulation: told about each compile (the Robot's, the loop's)
    buf = _fresh(monkeypatch, {sk.run_ticks, kn.b_xj})
    _warm.announce(groups=("robot",), kernels=(kn.b_xj,))     # as the Robot's first x
    assert buf.getvalue().count("compiling") == 1
    sim = pumasim.Simulator("puma3")
    sim.set_mode("proj2")
    sim.run(0.004)
    assert buf.getvalue().count("compiling") == 2


def test_warm_up_parts_are_shared_out_between_the_processes():
    """Every part is compiled exactly once: by the one warm-up process, or (on two cores or
    more) by the report's own process (HERE), and the loop comes last in the warm-up."""
    from pumasim import _warm
    assert _warm.groups(1) == [list(_warm.PARTS)]
    for ncpu in (2, 3, 64):
        (g,) = _warm.groups(ncpu)
        assert sorted(g + list(_warm.HERE)) == sorted(_warm.PARTS) and g[-1] == "loop"


def test_finish_compiles_the_parts_no_warm_up_process_took(monkeypatch):
    from pumasim import _warm, _warmup
    ran = []
    for name in _warm.PARTS:
        monkeypatch.setattr(_warmup, name, lambda name=name: ran.append(name))

    class Done:
        parts = ("control", "loop")

        def wait(self, timeout):
            ran.append("waited")
    _warmup.finish([Done()])
    assert ran == ["closed_form", "physics", "waited"]
    ran.clear()
    _warmup.finish([])                  # nothing started (a warm cache): nothing compiles here
    assert ran == []


def test_a_warm_up_process_compiles_the_parts_it_is_given(monkeypatch):
    from pumasim import _warmup
    ran = []
    for name in ("closed_form", "control", "physics", "loop"):
        monkeypatch.setattr(_warmup, name, lambda name=name: ran.append(name))
    _warmup.main("loop,physics")
    assert ran == ["physics", "loop"]           # in the order of _warm.PARTS
    ran.clear()
    _warmup.main()
    assert ran == ["closed_form", "control", "physics", "loop"]


def test_warm_up_process_and_a_placeholder_state_buffer_exit_cleanly():
    """The warm-up parts run as the report starts them (a process of their own), call none
    of the Robot's kernels (the report's process compiles those meanwhile) and exit 0;
    the compiled state kernel leaves a buffer alone that does not hold its layout (a built-in
    law's 1-element placeholder; it used to write past it, a heap corruption that crashed
    the process at exit)."""
    code = ("import numpy as np\n"
            "import pumasim._warmup as w\n"
            "from pumasim import _simkernels as sk\n"
            "from pumasim.servostate import fill_state\n"
            "from pumasim import _kernels as kn\n"
            "w._no_kinematics()                 # as in a warm-up process\n"
            "w.main()\n"
            "assert not kn.b_xj.signatures, kn.b_xj.signatures   # no Robot kernel here\n"
            "sim, args, sigs = w._setup()\n"
            "K, P, L, _, SP, q, dq, t0, every, R, W = args\n"
            "before = L.state.copy()\n"
            "for _ in range(50):\n"
            "    fill_state(K, L, q, dq, 0.0, 0.0, SP, 0, W)\n"
            "assert (L.state == before).all()\n"
            "import gc; gc.collect()\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])


def test_the_warm_up_compiles_the_control_laws_helpers_first_with_their_own_types(tmp_path):
    """The warm-up compiles the control laws' helpers one by one before the laws (the
    report's process, compiling its first sections meanwhile, then finds the kinematics
    helpers in the cache): given the types the laws pass them, the laws then compile none
    of them again (on an empty cache, the compile events of numba say which functions
    compiled)."""
    code = ("from numba.core import event as ev\n"
            "import pumasim._warmup as w\n"
            "from pumasim import _simkernels as sk\n"
            "w._no_kinematics()\n"
            "sim, args, sigs = w._setup()\n"
            "w._helpers_first(sim, args)\n"
            "seen = []\n"
            "class L(ev.Listener):\n"
            "    def on_start(self, e):\n"
            "        seen.append(e.data['dispatcher'].py_func.__qualname__)\n"
            "    def on_end(self, e):\n"
            "        pass\n"
            "ev.register('numba:compile', L())\n"
            "sk.control.get_compile_result(sigs['control'])\n"
            "print(sorted(set(seen)))\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    compiled = eval(p.stdout.strip().splitlines()[-1])
    # numba's own small overloads (min, max) compile inside it; no pumasim helper does
    assert "control" in compiled
    assert [f for f in compiled if f != "control" and not f.startswith("ol_")] == [], compiled
