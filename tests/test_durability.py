"""Nothing recorded is lost: atomic saves, streamed gathers, signals, full disks, missing
folders, bounded memory."""
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

import pumasim
from pumasim.live import BLOCK, LiveSim
from helpers import law_sim, wait_until
from pumasim.recording import (RecordingStream, SaveError, atomic_write, load_recording)

FORMATS = ("csv", "npz", "mat", "txt")
ENV = dict(os.environ, PYTHONUNBUFFERED="1")


def _rec(duration=0.2):
    sim = pumasim.Simulator("puma3")
    sim.set_mode("njmove", 0.1, 0.2, 0.3)
    return sim.run(duration)


def _cli(args, cwd, **kw):
    return subprocess.Popen([sys.executable, "-m", "pumasim.cli", *args], cwd=cwd, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _wait_for(cond, timeout=60):
    return wait_until(cond, timeout)


@pytest.mark.parametrize("ext", FORMATS)
def test_a_failing_save_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch, ext):
    path = tmp_path / f"r.{ext}"
    old = _rec(0.1)
    old.save(path)
    before = path.read_bytes()
    new = _rec(0.3)

    def boom(*a, **k):
        raise OSError(28, "No space left on device")
    target = {"csv": "numpy.savetxt", "npz": "numpy.savez_compressed",
              "mat": "scipy.io.savemat", "txt": "pumasim.recording._write_gather_rows"}[ext]
    monkeypatch.setattr(target, boom)
    with pytest.raises(SaveError, match="No space left"):
        new.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    assert len(new) == 150                 # the recording in memory is untouched


def test_atomic_write_survives_ctrl_c_in_the_middle(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(p) as fh:
            fh.write("half")
            raise KeyboardInterrupt
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["a.txt"]


def test_save_into_a_missing_folder_or_onto_a_folder_says_so(tmp_path):
    rec = _rec(0.05)
    with pytest.raises(SaveError, match="does not exist"):
        rec.save(tmp_path / "nope" / "r.csv")
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(SaveError, match="folder"):
        rec.save(tmp_path / "d.csv")
    live = LiveSim("puma3", speed="max")
    with pytest.raises(SaveError, match="does not exist"):
        live.gather_start(tmp_path / "nope" / "g.csv")
    assert live.gathering is None


@pytest.mark.parametrize("ext", FORMATS)
def test_how_a_run_ended_is_kept_after_reload(tmp_path, ext):
    # diverged
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False, dq_bound=5.0)
    sim.set_mode("njmove", 1.5, 1.5, 1.5, kp=1e6, kv=0)
    with pytest.raises(pumasim.sim.SimulationError):
        sim.run(1.0, out=tmp_path / f"d.{ext}")
    r = load_recording(tmp_path / f"d.{ext}")
    assert r.status == "diverged" and "diverged at tick" in r.meta["error"]
    # a user law that failed
    law = tmp_path / "law.py"
    law.write_text("def wobble(state):\n    if state.t > 0.05:\n        raise RuntimeError('no')\n"
                   "    return state.G\n")
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.load_controller(law)
    sim.set_mode("wobble")
    rec = sim.run(0.2, out=tmp_path / f"l.{ext}")
    assert rec.status == "law failed"
    r = load_recording(tmp_path / f"l.{ext}")
    assert r.status == "law failed" and "RuntimeError: no" in r.meta["error"]
    assert len(r) == len(rec) == 100
    # a clean run says ok
    _rec(0.05).save(tmp_path / f"ok.{ext}")
    assert load_recording(tmp_path / f"ok.{ext}").status == "ok"


@pytest.mark.parametrize("ext", FORMATS[:3])
def test_zero_length_runs_give_an_empty_recording(tmp_path, ext):
    sim = pumasim.Simulator("puma3")
    rec = sim.run(0)
    assert len(rec) == 0 and rec.q.shape == (0, 3) and rec.status == "ok"
    assert len(sim.run_ticks(0)) == 0      # (0 < duration <= half a tick is refused)
    rec.save(tmp_path / f"e.{ext}")
    back = load_recording(tmp_path / f"e.{ext}")
    assert len(back) == 0 and back.q.shape == (0, 3)
    live = LiveSim("puma3", speed="max")
    live.wait(0)
    assert live.sim.t == 0


def test_gather_stop_keeps_the_data_when_the_save_fails(tmp_path):
    live = LiveSim("puma3", speed="max")
    target = tmp_path / "g.csv"
    live.gather_start(target)
    live.sim.set_mode("njmove", 0.2, 0.1, 0.0)
    live.wait(0.5)
    target.mkdir()                         # the name is taken by a folder meanwhile
    with pytest.raises(SaveError) as e:
        live.gather_stop()
    assert "gather save" in str(e.value) and "250" in str(e.value)
    assert live.unsaved is not None and live.gathering is None
    with pytest.raises(ValueError, match="not saved"):
        live.gather_start(tmp_path / "other.csv")
    path, rows = live.gather_save(tmp_path / "kept.npz")
    assert rows == 250 and live.unsaved is None
    rec = load_recording(path)
    assert len(rec) == 250 and rec.t[0] == 0 and rec.status == "ok"
    assert not (tmp_path / "g.csv.part").exists()


def test_gather_at_the_prompt_after_a_failed_save(tmp_path):
    from pumasim.shell import Shell
    out = []
    sh = Shell(LiveSim("puma3", speed="max"), out=out.append)
    (tmp_path / "x.csv").mkdir()
    sh.execute(f"gather start {tmp_path}/nope/a.csv")
    assert "does not exist" in out[-1] and not sh.live.gathering
    sh.execute(f"gather start {tmp_path}/a.csv; njmove 10 0 0; wait 0.2")
    os.rename(tmp_path / "x.csv", tmp_path / "b")
    (tmp_path / "a.csv").mkdir()
    sh.execute("gather stop")
    assert "kept in" in out[-1] and "gather save FILE" in out[-1]
    sh.execute(f"gather save {tmp_path}/c.csv")
    assert "gathered 100 ticks" in out[-1]
    assert len(load_recording(tmp_path / "c.csv")) == 100


def test_a_gather_streams_to_its_part_file_while_it_runs(tmp_path):
    live = LiveSim("puma3", speed="max")
    live.gather_start(tmp_path / "g.mat")
    stream = live._gather[1]
    live.wait(0.2)
    stream.flush()
    part = load_recording(tmp_path / "g.mat.part")
    assert len(part) == 100 and part.status == "interrupted"   # what a crash would leave
    live.wait(0.2)
    path, rows = live.gather_stop()
    assert rows == 200 and len(load_recording(path)) == 200
    assert not (tmp_path / "g.mat.part").exists()


def test_a_torn_part_file_loads_up_to_its_last_whole_row(tmp_path):
    rec = _rec(0.1)
    s = RecordingStream.for_recording(tmp_path / "t.csv", rec)
    s.append(rec)
    s.close()
    raw = (tmp_path / "t.csv.part").read_bytes()
    (tmp_path / "t.csv.part").write_bytes(raw[:-13])
    back = load_recording(tmp_path / "t.csv.part")
    assert len(back) == len(rec) - 1
    np.testing.assert_array_equal(back.q, rec.q[:-1])


def test_long_waits_hold_one_block_at_a_time():
    live = LiveSim("puma3", speed="max")
    sizes = []
    run = live.sim.run_ticks

    def spy(n, keep=True, **kw):
        sizes.append(n)
        return run(n, keep=keep, **kw)
    live.sim.run_ticks = spy
    live.wait(30.0)
    assert max(sizes) <= BLOCK and sum(sizes) == 15000
    assert live.sim.recording is None
    assert len(live.hist["t"]) <= live.hist["t"].maxlen


def test_a_run_too_large_for_memory_is_refused_up_front_or_streamed(tmp_path):
    sim = pumasim.Simulator("puma3")
    sim.max_recording_bytes = 1_000_000
    t0 = sim.t
    with pytest.raises(ValueError, match=r"MB.*max_recording_bytes.*record_every"):
        sim.run(60.0)
    assert sim.t == t0                               # refused before anything ran
    sim.set_mode("njmove", 0.1, 0.1, 0.1)
    rec = sim.run(20.0, out=tmp_path / "big.csv")
    assert rec.meta["streamed"].endswith("big.csv") and len(rec) <= 4096
    full = load_recording(tmp_path / "big.csv")
    assert len(full) == 10000 and full.status == "ok"
    np.testing.assert_allclose(full.q[-len(rec):], rec.q, rtol=1e-9)


# -- the real thing: signals and a full disk on the command line ------------------------------
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_run_saves_what_was_recorded(tmp_path, sig, code):
    p = _cli(["run", "njmove", "10", "10", "10", "--deg", "--duration", "100000", "--out",
              "run.npz", "--quiet"], tmp_path)
    assert _wait_for(lambda: (tmp_path / "run.npz.part").exists() and
                     (tmp_path / "run.npz.part").stat().st_size > 100_000)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "interrupted" in err and "saved to run.npz" in err
    rec = load_recording(tmp_path / "run.npz")
    assert len(rec) > 100 and rec.status == "interrupted"
    assert signal.Signals(sig).name in rec.meta["error"]
    assert not (tmp_path / "run.npz.part").exists()


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129),
                                      (signal.SIGINT, 130)])
def test_signal_during_a_scripted_gather_saves_it(tmp_path, sig, code):
    p = _cli(["shell", "-c", "gather start g.csv; njmove 10 10 10; wait 100000"], tmp_path)
    assert _wait_for(lambda: (tmp_path / "g.csv.part").exists() and
                     (tmp_path / "g.csv.part").stat().st_size > 100_000)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "gathered" in err
    rec = load_recording(tmp_path / "g.csv")
    assert len(rec) > 100 and rec.status == "interrupted"
    assert signal.Signals(sig).name in rec.meta["error"]


def test_a_killed_realtime_gather_leaves_its_part(tmp_path):
    p = _cli(["shell", "--realtime", "--speed", "max", "-c",
              "gather start g.csv; njmove 10 10 10; wait 100000"], tmp_path)
    assert _wait_for(lambda: (tmp_path / "g.csv.part").exists() and
                     (tmp_path / "g.csv.part").stat().st_size > 100_000)
    p.kill()
    p.communicate(timeout=30)
    rec = load_recording(tmp_path / "g.csv.part")
    assert len(rec) > 100 and rec.status == "interrupted"


def test_full_disk_during_a_save_over_an_existing_file(tmp_path):
    old = _rec(0.1)
    old.save(tmp_path / "run.csv")
    before = (tmp_path / "run.csv").read_bytes()
    cmd = (f"ulimit -f 64; exec {sys.executable} -m pumasim.cli run njmove 10 10 10 --deg "
           f"--duration 20 --out run.csv --quiet")
    p = subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=ENV, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert "File too large" in p.stderr and "run.csv" in p.stderr
    assert (tmp_path / "run.csv").read_bytes() == before
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_run_into_a_missing_folder_fails_before_running(tmp_path):
    p = _cli(["run", "njmove", "0", "0", "0", "--duration", "1", "--out", "no/run.csv",
              "--quiet"], tmp_path)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1 and "does not exist" in err and "Traceback" not in err


STORM = r'''
import collections, os, signal, sys, threading, time, traceback
import pumasim
sim = pumasim.Simulator("puma3")
sim.set_mode("njhold")
sim.run_ticks(10, keep=False)
armed = [False]

def handler(s, f):                      # raise once, until the loop re-arms (as the CLI's)
    if armed[0]:
        armed[0] = False
        raise KeyboardInterrupt

signal.signal(signal.SIGINT, handler)
go, stop = threading.Event(), threading.Event()

def storm():
    go.wait()
    while not stop.is_set():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.0005)

threading.Thread(target=storm, daemon=True).start()
inside, caught, t0 = collections.Counter(), 0, time.time()
go.set()
while time.time() - t0 < float(sys.argv[1]):
    try:
        armed[0] = True
        while time.time() - t0 < float(sys.argv[1]):
            sim.run_ticks(200, keep=False)
    except KeyboardInterrupt as e:
        caught += 1
        for fr in traceback.extract_tb(e.__traceback__):
            if "llvmlite" in fr.filename or "ctypes" in fr.filename or \
                    fr.name == "_get_wrapper_address":
                inside[fr.filename.split("site-packages")[-1]] += 1
armed[0] = False
stop.set()
print(caught, dict(inside))
'''


def test_ctrl_c_never_lands_inside_numbas_unboxing_of_the_loop(tmp_path):
    """A Ctrl-C storm while the servo loop runs: numba unboxes the loop's first-class law
    argument by calling back into Python (_get_wrapper_address, llvmlite, ctypes), and a
    KeyboardInterrupt raised in there has crashed the interpreter (SIGSEGV). Every handler's
    exception must land outside that code (the handler waits for the compiled call to
    return), and the process must survive."""
    (tmp_path / "storm.py").write_text(STORM)
    p = subprocess.run([sys.executable, str(tmp_path / "storm.py"), "3"], env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    caught, inside = p.stdout.split(" ", 1)
    assert int(caught) > 100                  # the storm did interrupt the runs
    assert inside.strip() == "{}", inside     # none inside the unboxing


def test_the_clis_interrupt_waits_for_a_safe_frame():
    """The CLI's handler does not raise inside llvmlite / ctypes / numba's unboxing callback
    or a weakref callback (where an exception crashes or is ignored): it sends the signal
    again a moment later, and raises then."""
    import sys as _sys
    import time as _time
    from pumasim.recording import Interrupted, interrupts, raise_is_safe
    here = _sys._getframe()
    assert raise_is_safe(here)
    fake = {}
    exec(compile("import sys\ndef f():\n    return sys._getframe()\n",
                 os.sep.join(["", "x", "llvmlite", "binding", "ffi.py"]), "exec"), fake)
    assert not raise_is_safe(fake["f"]())

    def __del__():
        return _sys._getframe()
    assert not raise_is_safe(__del__())
    with interrupts() as sig:
        with pytest.raises(Interrupted):
            sig._handler(signal.SIGINT, fake["f"]())     # unsafe: comes back in 5 ms
            t0 = _time.monotonic()
            while _time.monotonic() - t0 < 5:
                _time.sleep(0.001)
        assert sig.raised == signal.SIGINT


def test_first_calls_take_ctrl_c_only_where_it_is_safe():
    """interrupts_when_safe (around a first call into numba, a compile or a cache load):
    with Python's own handler in place, Ctrl-C raises only at a safe frame; at a frame in
    numba / llvmlite it comes back 5 ms later; a user's own handler is left alone. (Under a
    SIGINT every 2 ms the first calls of a plain session ended in 'double free detected' 5
    times in 6, or left numba's registries half written.)"""
    import sys as _sys
    import time as _time
    from pumasim._signals import _when_safe, interrupts_when_safe
    fake = {}
    exec(compile("import sys\ndef f():\n    return sys._getframe()\n",
                 os.sep.join(["", "x", "numba", "core", "dispatcher.py"]), "exec"), fake)
    old = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with interrupts_when_safe():
            assert signal.getsignal(signal.SIGINT) is _when_safe
            with pytest.raises(KeyboardInterrupt):
                _when_safe(signal.SIGINT, _sys._getframe())      # safe: now
            with pytest.raises(KeyboardInterrupt):
                _when_safe(signal.SIGINT, fake["f"]())            # unsafe: 5 ms later
                t0 = _time.monotonic()
                while _time.monotonic() - t0 < 5:
                    _time.sleep(0.001)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler

        def mine(signum, frame):
            pass
        signal.signal(signal.SIGINT, mine)
        with interrupts_when_safe():
            assert signal.getsignal(signal.SIGINT) is mine
    finally:
        signal.signal(signal.SIGINT, old)


# -- a signal at any point of a chunk: the rows kept are the ticks the state advanced past ----
def _signal_at(monkeypatch, cls, name, after=2):
    """SIGINT (the default handler: KeyboardInterrupt) raised from inside ``cls.name`` on
    its call number ``after`` + 1, once: where a signal can land between a chunk's run and
    the keeping of its rows."""
    orig = getattr(cls, name)
    calls = []

    def wrapped(*a, **kw):
        calls.append(1)
        if len(calls) == after + 1:
            signal.raise_signal(signal.SIGINT)
        return orig(*a, **kw)
    monkeypatch.setattr(cls, name, wrapped)
    return calls


@pytest.mark.parametrize("where", ["_rec", "append"])
def test_a_signal_while_a_chunk_is_kept_loses_no_ticks(tmp_path, monkeypatch, where):
    """Ticks the state has advanced past are all in the recording, in memory and in the
    file, whatever bytecode a signal lands on: after the chunk's state update (in building
    its recording) or while its rows stream to the .part file. Either lost the chunk's 4096
    ticks (seen from the command line, 2 times in about 15 SIGTERMs)."""
    from pumasim.sim import Simulator
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    sim = pumasim.Simulator("puma3")
    sim.set_mode("proj2")
    _signal_at(monkeypatch, Simulator if where == "_rec" else RecordingStream, where)
    with pytest.raises(KeyboardInterrupt) as e:
        sim.run(60.0, out=tmp_path / "run.npz")
    ticks = int(round(sim.t / sim.dt))
    assert ticks >= 2 * 4096                        # (the signal came at the third chunk)
    assert len(sim.recording) == ticks
    assert sim.recording.t[-1] == pytest.approx(sim.t - sim.dt)
    assert len(e.value.recording) == ticks          # (for callers with keep=False)
    saved = load_recording(tmp_path / "run.npz")
    assert len(saved) == ticks and saved.status == "interrupted"
    np.testing.assert_array_equal(saved.q[-1], sim.recording.q[-1])


def test_a_signal_inside_a_python_law_keeps_the_ticks_of_its_chunk(tmp_path):
    """Ctrl-C inside a Python law (here: its 1000th call, mid-chunk) ends the run with the
    ticks before it recorded: the state and the recording agree."""
    sim = law_sim(tmp_path, "import signal\ncalls = [0]\ndef slow(s):\n"
                  "    calls[0] += 1\n    if calls[0] == 1000:\n"
                  "        signal.raise_signal(signal.SIGINT)\n    return s.G\n", "slow",
                  compile=False)
    with pytest.raises(KeyboardInterrupt):
        sim.run(20.0, out=tmp_path / "run.csv")
    ticks = int(round(sim.t / sim.dt))
    assert ticks == 999                    # the 1000th call did not finish its tick
    assert len(sim.recording) == ticks
    assert len(load_recording(tmp_path / "run.csv")) == ticks


@pytest.mark.parametrize("where", ["_rec", "_flush_events"])
def test_a_signal_during_a_gather_keeps_the_interrupted_block(tmp_path, monkeypatch, where):
    """LiveSim (the prompt's wait, the view) runs blocks with keep=False: the block a
    signal ends goes into the gather too, and so does a block whose run had ended when the
    signal came (between the run and the gather's keeping of it: a lost block, seen from
    the command line)."""
    from pumasim.sim import Simulator
    live = LiveSim("puma3")
    live.sim.set_mode("proj2")
    live.gather_start(str(tmp_path / "g.npz"))
    _signal_at(monkeypatch, Simulator if where == "_rec" else LiveSim, where, after=1)
    with pytest.raises(KeyboardInterrupt):
        live.advance(3 * BLOCK)
    ticks = int(round(live.sim.t / live.sim.dt))
    assert BLOCK < ticks < 3 * BLOCK
    path, n = live.gather_stop()
    assert n == ticks and len(load_recording(path)) == ticks


def test_a_run_refused_at_its_start_leaves_the_file_and_the_recording_alone(tmp_path):
    """A setting or gain refused when the run builds its records (here: a bad obstacle, a
    gain edited in place to NaN; sim.gains refuses a bad pair as it is set) raises before
    the run opens its file: the previous file stays, and so do the simulator's recording
    and state."""
    sim = pumasim.Simulator("puma3")
    sim.set_mode("proj1")
    sim.run(0.5).save(tmp_path / "prev.csv")
    before = (tmp_path / "prev.csv").read_bytes()
    rec0, t0 = sim.recording, sim.t
    for spoil in (lambda: sim.obstacles.append("bad"),        # (a set one is refused at once)
                  lambda: sim.gains["proj1"][0].__setitem__(0, np.nan)):
        spoil()
        with pytest.raises(ValueError):
            sim.run(0.2, out=tmp_path / "prev.csv")
        assert (tmp_path / "prev.csv").read_bytes() == before
        assert not (tmp_path / "prev.csv.part").exists()
        assert sim.recording is rec0 and sim.t == t0 and rec0.status == "ok"
        sim.obstacles = []
        sim.gains = {}                              # (the defaults)


def test_a_part_file_left_by_a_killed_run_is_not_overwritten(tmp_path):
    """The .part of a run whose process was killed holds its ticks: a new recording to the
    same target is refused, naming it, and the .part still loads."""
    sim = pumasim.Simulator("puma3")
    sim.set_mode("proj1")
    st = RecordingStream(tmp_path / "run.csv", "puma3", 3, 3, sim.modes,
                         sim.op_robot.x_names)
    st.append(sim.run(0.1))
    st.flush()                                       # (and then the process "dies")
    before = (tmp_path / "run.csv.part").read_bytes()
    with pytest.raises(SaveError, match="was not finished"):
        sim.run(0.1, out=tmp_path / "run.csv")
    assert (tmp_path / "run.csv.part").read_bytes() == before
    assert len(load_recording(tmp_path / "run.csv.part")) == 50


def test_a_divergence_whose_save_fails_still_puts_the_arm_at_rest(tmp_path, monkeypatch):
    """A run that diverges raises SimulationError (with its recording) and the arm rests in
    float even when the save of its file fails; the failure is in the message."""
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.set_mode("njmove", 0.5, 0.5, 0.5, kp=1e9, kv=0)

    def full(*a, **k):
        raise SaveError("cannot write: No space left on device")
    monkeypatch.setattr(pumasim.Recording, "save", full)
    with pytest.raises(pumasim.SimulationError, match="could not save") as e:
        sim.run(1.0, out=tmp_path / "div.csv")
    assert sim.mode == "float" and np.all(np.isfinite(sim.q)) and np.all(sim.dq == 0)
    assert len(e.value.recording) > 0


# a law that loops for ever once t > 0.1 s (the ticks before it are recorded)
STUCK_LAW = ("def proj2(state):\n    x = 0.0\n"
             "    while state.t > 0.1 and x >= 0.0:\n        x += state.dt\n"
             "    return state.G - 50.0 * state.q - 10.0 * state.dq\n")
# in this process: as good as for ever at the tick of t = 0.1 s alone (2e9 additions of
# 0.1, a second or more, against the simulator's patience of 0.2 s here; of 1.0, LLVM counts
# in integers and skips the loop), so that the thread left behind ends (one that spins for
# ever would take a core from the rest of the suite)
SLOW_TICK_LAW = STUCK_LAW.replace("state.t > 0.1 and x >= 0.0", "abs(state.t - 0.1) < 1e-6 "
                                  "and x < 2e8").replace("x += state.dt", "x += 0.1")


def _sigterm_a_stuck_run(tmp_path, law, stuck_s):
    """`pumasim run proj2 --controller loop.py` (``law``'s text, if given) with the watchdog
    at ``stuck_s``: SIGTERM 2 s into the run (the law compiles, then loops). Returns (exit
    code, stderr, seconds from the signal to the exit)."""
    import time
    if law is not None:
        (tmp_path / "loop.py").write_text(law)
    p = subprocess.Popen([sys.executable, "-m", "pumasim.cli", "run", "proj2", "--controller",
                          "loop.py", "--duration", "5", "--out", "lc.csv", "--quiet"],
                         cwd=tmp_path, env=dict(ENV, PUMASIM_STUCK_S=str(stuck_s)),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: (tmp_path / "lc.csv.part").exists())
    time.sleep(2.0)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    try:
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:            # (a process that did not end is not left spinning)
            p.kill()
            p.wait()
    return p.returncode, err, time.monotonic() - t0


def test_a_compiled_law_that_never_returns_ends_on_sigterm_with_its_ticks(tmp_path):
    """A compiled law stuck in a loop made `pumasim run` deaf to SIGTERM and Ctrl-C until a
    watchdog killed the process (30 s, the recording left in its .part). The law's chunk
    runs on a thread of its own, watched from Python: within a second of the signal the run
    ends, says which law did not return, saves the ticks before it (status interrupted)
    and exits with the signal's code, long before the watchdog."""
    code, err, took = _sigterm_a_stuck_run(tmp_path, STUCK_LAW, 60.0)
    assert code == 143, err
    assert took < 20, err
    assert "user law proj2 of mode proj2 failed" in err and "did not return" in err
    rec = load_recording(tmp_path / "lc.csv")
    assert rec.status == "interrupted" and not (tmp_path / "lc.csv.part").exists()
    assert 0.09 < rec.t[-1] <= 0.1 and np.all(np.diff(rec.t) > 0)


def test_the_watchdog_ends_a_python_law_stuck_in_compiled_code_on_sigterm(tmp_path):
    """A Python law (numba refuses the import in it) that calls an @njit(nogil=True) helper
    which never returns: the main thread is in compiled code and never runs the signal
    handler. The watchdog ends the process STUCK_S seconds after the signal, saying why,
    with the signal's exit code; the run's .part stays. (A helper that holds the GIL
    stops the watchdog's thread too: nothing but SIGKILL ends that.)"""
    from pumasim.recording import STUCK_S
    (tmp_path / "loop.py").write_text("from numba import njit\n@njit(nogil=True)\n"
                                      "def spin(t):\n"
                                      "    x = 0.0\n    while t > 0.1 and x >= 0.0:\n"
                                      "        x += 1.0\n    return x\n"
                                      "def proj2(state):\n    import math\n"
                                      "    spin(state.t)\n    return state.G\n")
    stuck = 3.0                                      # (PUMASIM_STUCK_S; STUCK_S is 30)
    assert STUCK_S == 30.0
    code, err, took = _sigterm_a_stuck_run(tmp_path, None, stuck)
    assert code == 143, err
    assert stuck <= took < stuck + 10
    assert "has not returned from compiled code" in err
    assert load_recording(tmp_path / "lc.csv.part").status == "interrupted"


def _ctrl_c_in(delay, run):
    """``run()`` with a SIGINT to this process ``delay`` s after it starts: the
    KeyboardInterrupt it raises (pytest.raises fails the test if it raises none)."""
    import threading
    timer = threading.Timer(delay, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt) as e:
            run()
    finally:
        timer.cancel()
    return e.value


def test_ctrl_c_stops_a_compiled_law_that_never_returns_and_keeps_its_ticks(tmp_path):
    """In Python (a notebook): Ctrl-C during a compiled law stuck in a loop had no effect,
    the kernel to restart and its recordings lost. Now the run stops within LAW_GRACE_S
    of it with KeyboardInterrupt, its recording (status interrupted) holds every tick up
    to the law's loop, the state is the one recorded there (the same as a law that returns
    reaches at that time), the arm floats and the simulator runs on."""
    import time
    sim = law_sim(tmp_path, SLOW_TICK_LAW, "proj2")
    sim.warn = False
    sim.LAW_GRACE_S = 0.2
    assert "proj2" in sim.compiled_laws
    sim.reset([0.3, 0.2, -0.1])
    sim.set_mode("proj2")
    sim.run(0.02)                                    # (compiled and loaded: no compile below)
    t0 = time.monotonic()
    rec = _ctrl_c_in(0.3, lambda: sim.run(5.0)).recording
    assert time.monotonic() - t0 < 0.3 + sim.LAW_GRACE_S + 5
    assert rec.status == "interrupted" and sim.mode == "float"
    assert any("did not return" in m for _, m in sim.events)
    assert 0.09 < rec.t[-1] <= 0.1 and np.isclose(sim.t, rec.t[-1] + sim.dt)
    # the same law without the loop, compiled, run to the same time: the same state
    (tmp_path / "ref").mkdir()
    ref = law_sim(tmp_path / "ref", STUCK_LAW.replace("state.t > 0.1 and ", "False and "),
                  "proj2")                                # (another file, the same law)
    ref.reset([0.3, 0.2, -0.1])
    ref.set_mode("proj2")
    ref.run_ticks(int(round(sim.t / sim.dt)))
    np.testing.assert_allclose(sim.q, ref.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.dq, ref.dq, rtol=0, atol=1e-12)
    after = sim.run(0.05)                            # in float, with fresh buffers
    assert after.status == "ok" and np.isclose(after.t[0], sim.t - 0.05 + 0.0)


PD_LAW = "def proj2(state):\n    return state.G - 50.0 * state.q - 10.0 * state.dq\n"


# PD_LAW with 3000 additions a tick (several us: a chunk of 4096 ticks takes 20 ms or more)
HEAVY_PD_LAW = ("def proj2(state):\n    x = 0.0\n    for i in range(3000):\n"
                "        x += 1e-300 * i\n"
                "    return state.G - 50.0 * state.q - 10.0 * state.dq + 0.0 * x\n")


def _reference_q(tmp_path, ticks, q0=(0.3, 0.2, -0.1), law=PD_LAW):
    """q, dq of ``law`` run ``ticks`` ticks from rest at q0, uninterrupted."""
    ref = law_sim(tmp_path, law, "proj2")
    ref.reset(list(q0))
    ref.set_mode("proj2")
    ref.run_ticks(ticks)
    return ref.q, ref.dq


def test_ctrl_c_as_the_laws_thread_starts_still_stops_the_run_whole(tmp_path, monkeypatch):
    """A Ctrl-C that landed while the compiled law's thread was starting (Thread.start
    waits for it: 0.1 to 5 ms) skipped the watch: the thread ran on in the simulator's own
    buffers, and the next run of a healthy law diverged, or returned |q| = 5e293 as "ok".
    Now it is held until the thread has started, and handled as any other."""
    import threading
    start = threading.Thread.start

    def start_then_ctrl_c(self):
        start(self)
        if self.name.startswith("pumasim law"):
            signal.raise_signal(signal.SIGINT)
    (tmp_path / "sim").mkdir()
    sim = law_sim(tmp_path / "sim", HEAVY_PD_LAW, "proj2")
    sim.warn = False
    sim.reset([0.3, 0.2, -0.1])
    sim.set_mode("proj2")
    sim.run_ticks(0)
    monkeypatch.setattr(threading.Thread, "start", start_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt) as e:
        sim.run(20.0)
    monkeypatch.setattr(threading.Thread, "start", start)
    assert e.value.recording.status == "interrupted" and sim.mode == "proj2"
    assert not any("did not return" in m for _, m in sim.events)
    ticks = int(round(sim.t / sim.dt))
    assert ticks == len(e.value.recording)                # (the chunk ended and was kept)
    rec = sim.run(2.0)
    assert rec.status == "ok"
    q, dq = _reference_q(tmp_path, ticks + 1000, law=HEAVY_PD_LAW)
    np.testing.assert_allclose(sim.q, q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.dq, dq, rtol=0, atol=1e-12)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_a_law_stuck_at_a_chunks_first_ticks_leaves_the_state_before_it(tmp_path, index):
    """Stuck at the chunk's first, second or third tick, nothing of it is kept, and the
    state is the one before it: it used to be the law thread's own arrays (1 or 2 ticks
    ahead of sim.t, and moving on when the slow tick ended: 0.285 rad while sim.t stood)."""
    import time
    law = (f"def proj2(state):\n    x = 0.0\n    while abs(state.mode_time - {index} * "
           f"state.dt) < 1e-9 and x < 2e8:\n        x += 0.1\n"
           f"    return state.G - 50.0 * state.q - 10.0 * state.dq\n")
    sim = law_sim(tmp_path, law, "float")
    sim.warn = False
    sim.LAW_GRACE_S = 0.2
    sim.reset([0.3, 0.2, -0.1])
    t0, q0 = sim.t, sim.q.copy()
    sim.set_mode("proj2")
    rec = _ctrl_c_in(0.3, lambda: sim.run_ticks(50)).recording
    assert any("did not return" in m for _, m in sim.events) and sim.mode == "float"
    assert len(rec) == 0 and sim.t == t0
    np.testing.assert_array_equal(sim.q, q0)
    np.testing.assert_array_equal(sim.dq, 0.0)
    time.sleep(3.0)                                  # (the slow tick ends; its thread goes on)
    np.testing.assert_array_equal(sim.q, q0)
    assert sim.run(0.02).status == "ok"


def test_two_quick_ctrl_cs_on_a_law_that_returns_do_not_give_it_up(tmp_path):
    """A second Ctrl-C 2 ms after the first cut the law's grace short: a chunk that needed a
    few ms more was given up and the law failed as "did not return (an endless loop?)".
    Now the grace stands; the run ends interrupted with its recording, the law stays.
    (The run is long, 1e6 ticks of a law of a few us, so that both signals land in it; one
    that landed after it would end the whole pytest session.)"""
    import threading
    import time
    sim = law_sim(tmp_path, HEAVY_PD_LAW, "proj2")
    sim.warn = False
    sim.run(0.01)
    for delay in (0.05, 0.11, 0.17, 0.23):
        caught, sent = [], threading.Event()

        def two():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.002)
            os.kill(os.getpid(), signal.SIGINT)
            sent.set()
        timer = threading.Timer(delay, two)
        try:
            try:
                timer.start()
                sim.run(2000.0, keep=False)
            except KeyboardInterrupt as e:
                caught.append(e)
            sent.wait(10)                            # (the second one lands here at worst)
            time.sleep(0.05)
        except KeyboardInterrupt as e:
            caught.append(e)
        timer.cancel()
        assert caught and getattr(caught[0], "recording", None) is not None
        assert caught[0].recording.status == "interrupted"
        assert sim.mode == "proj2", sim.events[-1:]
    assert not any("did not return" in m for _, m in sim.events)


def test_a_file_name_too_long_for_the_file_system_is_a_save_error(tmp_path):
    rec = _rec(0.02)
    with pytest.raises(SaveError, match="too long"):
        rec.save(tmp_path / ("a" * 300 + ".csv"))


def _python_law(tmp_path):
    return law_sim(tmp_path, "def half(s):\n    return 0.5 * s.G\n", "half", compile=False)


def test_a_signal_right_after_a_python_laws_tick_keeps_state_and_rows_together(
        tmp_path, monkeypatch):
    """A signal that comes during a Python law's compiled tick lands right after it: the
    tick ran (q moved, its row written) before t advanced. The rows kept, t and q all
    describe the same tick (q was one tick ahead)."""
    import pumasim.sim as S
    sim = _python_law(tmp_path)
    orig, calls = S.python_tick, []

    def tick_then_signal(*a):
        code = orig(*a)
        calls.append(1)
        if len(calls) == 100:
            signal.raise_signal(signal.SIGINT)     # (lands before `code` is assigned)
        return code
    monkeypatch.setattr(S, "python_tick", tick_then_signal)
    with pytest.raises(KeyboardInterrupt):
        sim.run(1.0)
    ticks = int(round(sim.t / sim.dt))
    assert ticks == len(sim.recording) == 100
    monkeypatch.undo()
    ref = _python_law(tmp_path)
    ref.run_ticks(ticks)
    np.testing.assert_array_equal(sim.q, ref.q)


@pytest.mark.parametrize("where", ["_rec", "concatenate"])
def test_a_signal_as_a_run_ends_keeps_and_saves_every_tick(tmp_path, monkeypatch, where):
    """The end of a run (a Python law's last piece, the recording's concatenation, its
    keeping and save) runs with signals held: a signal there (as a re-sent Ctrl-C did after
    a cold compile) kept no rows, wrote no file and left a .part that blocked the next run."""
    from pumasim.sim import Simulator
    sim = _python_law(tmp_path)
    if where == "_rec":
        _signal_at(monkeypatch, Simulator, "_rec", after=0)
    else:
        _signal_at(monkeypatch, pumasim.Recording, "concatenate", after=0)
    with pytest.raises(KeyboardInterrupt):
        sim.run(0.3, out=tmp_path / "r.csv")
    ticks = int(round(sim.t / sim.dt))
    assert ticks == 150 and len(sim.recording) == ticks
    assert len(load_recording(tmp_path / "r.csv")) == ticks
    assert not (tmp_path / "r.csv.part").exists()


WATCH = r"""
import os, signal, sys, time
from pumasim.recording import Interrupted, interrupts
with interrupts() as sig:
    signal.signal(signal.SIGUSR1, lambda *a: None)      # another handler's signal
    os.kill(os.getpid(), signal.SIGUSR1)
    try:                                                # a Ctrl-C handled, then re-armed
        os.kill(os.getpid(), signal.SIGINT)             # (as the prompt does)
        time.sleep(0.5)
    except Interrupted:
        sig.rearm()
    time.sleep(2.0)
print("alive")
"""


def test_the_watchdog_leaves_handled_and_other_signals_alone(tmp_path):
    """The watchdog ends only a process whose handler did not run for one of its signals:
    not for another handler's signal (SIGUSR1 killed it), nor for a Ctrl-C the handler ran
    before the watchdog saw it, then re-armed (it waited for a second handling)."""
    (tmp_path / "w.py").write_text(WATCH)
    p = subprocess.run([sys.executable, str(tmp_path / "w.py")], capture_output=True,
                       text=True, timeout=60, env=dict(ENV, PUMASIM_STUCK_S="0.5"))
    assert p.returncode == 0 and p.stdout.strip() == "alive", (p.returncode, p.stderr)


def test_a_compiled_law_runs_unwatched_when_no_thread_can_be_had(tmp_path, monkeypatch):
    """Out of threads (RuntimeError: can't start new thread, a process at its limit), the
    compiled law's chunk runs in the caller's thread, as before the watch, and the same."""
    import threading

    def no_thread(self):
        raise RuntimeError("can't start new thread")
    sim = law_sim(tmp_path, PD_LAW, "proj2")
    sim.reset([0.3, 0.2, -0.1])
    sim.set_mode("proj2")
    monkeypatch.setattr(threading.Thread, "start", no_thread)
    rec = sim.run(0.5)
    assert rec.status == "ok" and not sim.events
    monkeypatch.undo()                              # (the reference: watched, on a thread)
    (tmp_path / "ref").mkdir()
    q, dq = _reference_q(tmp_path / "ref", int(round(sim.t / sim.dt)))
    np.testing.assert_array_equal(sim.q, q)
    np.testing.assert_array_equal(sim.dq, dq)


def test_ctrl_c_in_a_chunk_run_unwatched_keeps_the_chunk(tmp_path, monkeypatch):
    """Without a thread, a Ctrl-C held while the chunk ran in the caller's thread came out
    where an interrupt of the watch is caught, and the chunk that had ended was taken for
    one left running: its last ticks dropped and the law failed as "did not return"."""
    import threading
    import pumasim.sim as simmod

    def no_thread(self):
        raise RuntimeError("can't start new thread")
    loop = simmod.run_loop

    def loop_then_ctrl_c(*args):
        out = loop(*args)
        signal.raise_signal(signal.SIGINT)          # (held: it comes at the hold's end)
        return out
    sim = law_sim(tmp_path, PD_LAW, "proj2")
    sim.warn = False
    sim.run(0.01)
    t0 = sim.t
    monkeypatch.setattr(threading.Thread, "start", no_thread)
    monkeypatch.setattr(simmod, "run_loop", loop_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt) as e:
        sim.run(1.0)
    assert not any("did not return" in m for _, m in sim.events) and sim.mode == "proj2"
    assert len(e.value.recording) == 500 and np.isclose(sim.t, t0 + 1.0)


def test_ctrl_c_stops_a_batch_at_once_and_keeps_the_runs_it_finished():
    """Ctrl-C during simulate_batch waited for the whole batch (7 s for 600 runs of 5 s,
    the interrupt at 0.5 s), then raised with every run lost. Now no run starts after it,
    the KeyboardInterrupt comes within a run's time and carries ``.result``: the runs it
    finished, bit for bit those of a batch of them alone, the others NaN, status NOT_RUN
    and 0 ticks; t is the recording's time axis either way."""
    import time
    from pumasim.sim import NOT_RUN
    N = 3000
    kp = np.c_[np.linspace(200, 600, N), np.full(N, 400.0), np.full(N, 300.0)]
    kw = dict(duration=2.0, friction=True, torque_limits=True)
    import threading

    def batch_threads():
        return {t for t in threading.enumerate() if t.name.startswith("pumasim batch")}
    pumasim.simulate_batch("puma3", "proj2", kp=kp[:2], **kw)     # (compiled before the clock)
    before = batch_threads()                        # (another test's, left behind)
    t0 = time.monotonic()
    e = _ctrl_c_in(0.3, lambda: pumasim.simulate_batch("puma3", "proj2", kp=kp, **kw))
    assert time.monotonic() - t0 < 3.0
    assert not getattr(e, "__notes__", None)        # (every run under way ended)
    while batch_threads() - before and time.monotonic() - t0 < 5.0:
        time.sleep(0.01)                            # (an ended thread exits just after)
    assert not batch_threads() - before             # (none takes a run after the interrupt)
    r = e.result
    ran = r["status"] != NOT_RUN
    assert 0 < ran.sum() < N and set(r["status"][ran]) == {0}
    assert np.all(r["ticks"][~ran] == 0) and np.all(r["ticks"][ran] == 1000)
    assert np.isnan(r["q"][~ran]).all() and np.isnan(r["x"][~ran]).all()
    np.testing.assert_array_equal(r["t"], 0.002 * 5 * np.arange(200))
    idx = np.flatnonzero(ran)[::max(1, ran.sum() // 7)]
    ref = pumasim.simulate_batch("puma3", "proj2", kp=kp[idx], **kw)
    for k in ("q", "dq", "tau", "x", "dx"):
        np.testing.assert_array_equal(r[k][idx], ref[k])


def test_ctrl_c_leaves_a_batch_s_stuck_law_behind_and_returns(tmp_path, monkeypatch):
    """A compiled law that never returns in one run of a batch made the batch deaf to
    Ctrl-C: the notebook's kernel had to be restarted. Now the other runs go on to the
    end, the interrupt comes LAW_GRACE_S after Ctrl-C saying how many runs did not end,
    and the stuck run is NOT_RUN in ``.result`` while its thread (a daemon) runs on."""
    import time
    from pumasim.sim import NOT_RUN
    monkeypatch.setattr(pumasim.Simulator, "LAW_GRACE_S", 0.2)
    f = tmp_path / "laws.py"
    f.write_text("def proj2(state):\n    x = 0.0\n"
                 "    while abs(state.t - 0.1) < 1e-6 and state.kp[0] > 450 and x < 1e9:\n"
                 "        x += 0.1\n"
                 "    return state.G - 50.0 * state.q - 10.0 * state.dq\n")
    kp = np.full((40, 3), 400.0)
    kp[3, 0] = 500.0
    kw = dict(duration=0.5, controller=f)
    pumasim.simulate_batch("puma3", "proj2", kp=kp[:1], **kw)       # (compiled)
    t0 = time.monotonic()
    e = _ctrl_c_in(0.5, lambda: pumasim.simulate_batch("puma3", "proj2", kp=kp, **kw))
    assert time.monotonic() - t0 < 0.5 + 0.2 + 2.0
    assert any("1 run(s) did not end within 0.2 s" in n for n in e.__notes__)
    st = e.result["status"]
    assert st[3] == NOT_RUN and np.isnan(e.result["q"][3]).all()
    assert np.all(np.delete(st, 3) == 0)


def test_an_interrupted_streamed_run_counts_the_rows_of_its_file(tmp_path, monkeypatch,
                                                                  capsys):
    """A run too long for memory streams to its file; interrupted, `pumasim run` said
    "0 ticks saved" (it counted the last chunk in memory) while the file held 1.4 million
    rows (helper-37). It counts the file's rows."""
    import threading
    from pumasim.cli import main
    monkeypatch.setattr(pumasim.Simulator, "max_recording_bytes", 200_000)
    out = tmp_path / "long.npz"
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        code = main(["run", "njmove", "0.1", "0.2", "0.3", "--duration", "100000", "--out",
                     str(out), "--quiet"])
    finally:
        timer.cancel()
    assert code == 130
    rows = len(load_recording(out))
    assert rows > 4096
    assert f"; {rows} ticks saved to {out}" in capsys.readouterr().err
