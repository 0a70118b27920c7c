"""Hostile input, everywhere a user can type or pass something: the Python API, the prompt,
the recording loaders and the command line (each CLI case in its own process). Every case
must be refused with a clean error (ValueError / TypeError at the API, one line at the prompt,
exit 1 or 2 and no traceback on the command line) and must never crash, hang or change state.
"""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import pumasim
from pumasim.live import LiveSim
from pumasim.recording import load_recording
from pumasim.shell import Shell

FUZZ = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
NASTY = [np.nan, np.inf, -np.inf, 1e308, -1e308, "0.1", 1j, None, object(), [], [[1, 2], [3]],
         {"a": 1}, True, b"\x00"]


# -- the Python API ---------------------------------------------------------------------------
def _api_cases():
    r = pumasim.robot("puma3")
    q = np.zeros(3)
    cases = []
    for bad in NASTY + [[0.1, 0.2], np.zeros((2, 2)), ["0.1", "0.2", "0.3"], [1j, 0, 0],
                        [0, np.nan, 0], np.array([0, 0, np.inf])]:
        for name in ("x", "fk", "jacobian", "mass_matrix", "gravity", "frames",
                     "task_jacobian", "singularity"):
            cases.append((f"robot.{name}({bad!r:.30})", lambda n=name, b=bad: getattr(r, n)(b)))
        for name in ("bias", "coriolis_matrix", "energy", "dx", "opspace"):
            cases.append((f"robot.{name}(q, {bad!r:.30})",
                          lambda n=name, b=bad: getattr(r, n)(q, b)))
        if bad is not None:                    # (ddq=None means zero)
            cases.append((f"inverse_dynamics ddq={bad!r:.30}",
                          lambda b=bad: r.inverse_dynamics(q, q, b)))
        cases.append((f"forward_dynamics tau={bad!r:.30}", lambda b=bad: r.forward_dynamics(q, q, b)))
    for bad in (np.nan, -1.0, np.inf, "1", 1j, None if False else [1.0]):
        cases.append((f"opspace damping={bad!r}", lambda b=bad: r.opspace(q, q, damping=b)))
        cases.append((f"singularity tol={bad!r}", lambda b=bad: r.singularity(q, tol=b)))
    for bad in (5, 1.5, None, ["puma3"], "nope", "../../etc/passwd.toml"):
        cases.append((f"robot({bad!r})", lambda b=bad: pumasim.robot(b)))
    return cases


def _sim_cases():
    """(description, fn(sim)) that must raise before any state changes."""
    c = []
    for bad in (4, -1, 3.0, "0", None, True, 10**30):
        c.append((f"spring body {bad!r}", lambda s, b=bad: setattr(
            s, "spring", (b, np.zeros(3), np.zeros(3), 10.0))))
    for bad in ([np.nan, 0, 0], [0, 0], "abc", [1j, 0, 0]):
        c.append((f"spring point {bad!r}", lambda s, b=bad: setattr(
            s, "spring", (3, b, np.zeros(3), 10.0))))
    c += [("spring k nan", lambda s: setattr(s, "spring", (3, np.zeros(3), np.zeros(3), np.nan))),
          ("spring k < 0", lambda s: setattr(s, "spring", (3, np.zeros(3), np.zeros(3), -1.0))),
          ("spring not a tuple", lambda s: setattr(s, "spring", 5))]
    for attr in ("q", "dq", "dq_max", "ddq_max"):
        for bad in ([0, 0], [np.nan, 0, 0], ["1", "2", "3"], [1j, 0, 0], None, np.zeros((3, 3))):
            c.append((f"sim.{attr} = {bad!r:.30}", lambda s, a=attr, b=bad: setattr(s, a, b)))
    for bad in ([0, 0, 0], [-1, 1, 1]):
        c.append((f"dq_max = {bad}", lambda s, b=bad: setattr(s, "dq_max", b)))
    for attr in ("dq_bound", "dx_max", "ddx_max", "w_max", "rho0", "jl_q0", "t"):
        for bad in (np.nan, np.inf if attr != "t" else np.nan, "1", 1j, None, True):
            c.append((f"sim.{attr} = {bad!r}", lambda s, a=attr, b=bad: setattr(s, a, b)))
    for attr in ("dq_bound", "dx_max", "w_max"):
        c.append((f"sim.{attr} = 0", lambda s, a=attr: setattr(s, a, 0.0)))
    for attr in ("friction", "torque_limits", "joint_stops", "joint_limit_potential"):
        c.append((f"sim.{attr} = 'no'", lambda s, a=attr: setattr(s, a, "no")))
    for goal in ((np.nan, 0, 0), (np.inf, 0, 0), (1e300, 0, 0), ("a", 0, 0), (1j, 0, 0),
                 (0, 0), (0, 0, 0, 0), ([[0, 0]],)):
        for mode in ("njmove", "njtrack", "goto", "track", "xtrack"):
            c.append((f"set_mode {mode} {goal!r:.30}", lambda s, m=mode, g=goal: s.set_mode(m, *g)))
    for kp in (np.nan, -1.0, [1, 2], "a", 1j, [np.inf, 0, 0]):
        c.append((f"set_mode kp={kp!r}", lambda s, k=kp: s.set_mode("njmove", 0, 0, 0, kp=k)))
    c += [("set_mode unknown", lambda s: s.set_mode("fly")),
          ("set_mode float with goal", lambda s: s.set_mode("float", 1.0)),
          ("reset wrong q", lambda s: s.reset([0, 0])),
          ("reset nan t", lambda s: s.reset(t=np.nan)),
          ("reset dq nan", lambda s: s.reset(None, [np.nan, 0, 0]))]
    for d in (-1, np.nan, np.inf, "1", None, 1j, True):
        c.append((f"run({d!r})", lambda s, d=d: s.run(d)))
    for t in (-1, 1.5, "3", None):
        c.append((f"run_ticks({t!r})", lambda s, t=t: s.run_ticks(t)))
    c.append(("run to an unknown format", lambda s: s.run(0.01, out="x.exe")))
    return c


def _hand_edited_cases():
    """Attributes a user edits by hand (dicts, lists): refused at the next run."""
    c = []
    for kp in ([1, 2], [np.nan] * 3, [-1] * 3, "abc", None):
        c.append((f"sim.gains['njmove'] = ({kp!r:.20}, ...)",
                  lambda s, k=kp: s.gains.__setitem__("njmove", (k, np.ones(3)))))
    for ob in (([0, 0], 0.1), ([0, 0, 0], -1), ([np.nan, 0, 0], 0.1), (1, 2, 3), "x"):
        c.append((f"sim.obstacles = [{ob!r:.20}]", lambda s, o=ob: s.obstacles.append(o)))
    for ln in (([0, 0, 0], [0, 0, 0]), ([0, 0], [1, 0, 0]), "ab", ([np.nan] * 3, [1, 0, 0])):
        c.append((f"sim.line = {ln!r:.20}", lambda s, v=ln: setattr(s, "line", v)))
    return c


API_CASES = _api_cases()
SIM_CASES = _sim_cases()
EDIT_CASES = _hand_edited_cases()


@pytest.mark.parametrize("i", range(len(API_CASES)))
def test_robot_api_refuses_hostile_input(i):
    name, fn = API_CASES[i]
    with pytest.raises((ValueError, TypeError)):
        fn()


def test_simulator_refuses_hostile_input_before_changing_state(tmp_path):
    sim = pumasim.Simulator("puma3")
    sim.set_mode("njmove", 0.1, 0.2, 0.3)
    sim.run(0.1)
    for name, fn in SIM_CASES:
        before = (sim.q.copy(), sim.dq.copy(), sim.t, sim.mode, sim.spring,
                  {k: (v[0].copy(), v[1].copy()) for k, v in sim.gains.items()})
        with pytest.raises((ValueError, TypeError)) as e:
            fn(sim)
        assert str(e.value), name
        assert np.array_equal(sim.q, before[0]) and np.array_equal(sim.dq, before[1]), name
        assert sim.t == before[2] and sim.mode == before[3] and sim.spring == before[4], name
        assert all(np.array_equal(sim.gains[k][0], v[0]) for k, v in before[5].items()), name
    assert sim.q.dtype == np.float64


@pytest.mark.parametrize("i", range(len(EDIT_CASES)))
def test_hand_edited_settings_are_refused_at_the_compiled_boundary(i):
    name, fn = EDIT_CASES[i]
    sim = pumasim.Simulator("puma3")
    sim.line = ((0.6, 0.15, 0.4), (1.0, 0.0, 0.0))      # (mode line needs one to start)
    sim.set_mode("njmove" if "gains" in name else "pfmove" if "obst" in name else "line",
                 *([0.1, 0.2, 0.3] if "gains" in name else [0.6, 0.4, 0.0] if "obst" in name
                   else []))
    t0 = sim.t
    try:
        fn(sim)
    except (ValueError, TypeError):     # refused when set (sim.line, sim.obstacles, sim.t)
        assert sim.t == t0 and len(sim.run(0.01)) == 5
        return
    with pytest.raises((ValueError, TypeError)):
        sim.run(0.01)
    assert sim.t == t0


@FUZZ
@given(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6)),
                min_size=0, max_size=5),
       st.sampled_from(["x", "jacobian", "gravity", "mass_matrix", "singularity"]))
def test_robot_methods_give_finite_results_or_refuse(vals, method):
    r = pumasim.robot("puma3")
    try:
        out = getattr(r, method)(vals)
    except (ValueError, TypeError):
        return
    assert len(vals) == 3 and all(math.isfinite(v) for v in vals)
    arrays = out.values() if isinstance(out, dict) else [out]
    for a in arrays:
        a = np.asarray(a, float)
        assert np.all(np.isfinite(a) | np.isinf(a)) if method == "singularity" else \
            np.all(np.isfinite(a)), (vals, method)


@FUZZ
@given(st.sampled_from(["njmove", "jgoto", "njtrack", "goto", "ntrack", "pfmove", "xtrack"]),
       st.lists(st.floats(-20, 20), min_size=3, max_size=3))
def test_any_finite_goal_runs_without_crashing(mode, goal):
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    try:
        sim.set_mode(mode, *goal)
        rec = sim.run(0.05)
    except pumasim.sim.SimulationError as e:
        rec = e.recording
    except ValueError:
        return
    assert len(rec) > 0 and np.all(np.isfinite(rec.t))


# -- the prompt -------------------------------------------------------------------------------
PROMPT_LINES = [
    "", ";;;", "#", "'", '"unterminated', "\x00", "\x1b[A", "é" * 50, "njmove", "njmove 1 2",
    "njmove a b c", "njmove nan 0 0", "njmove inf 0 0", "njmove 1e300 0 0", "njtrack 1e300 0 0",
    "goto 1e300 1e300 1e300", "xtrack 5 5 5", "kp nan", "kp -1", "kp 1 2", "kp inf", "kv 1e400",
    "kp fly 1", "wait", "wait -1", "wait nan", "wait inf", "wait 1e300", "wait 0", "wait 1 2",
    "speed 0", "speed -1", "speed nan", "speed fast", "units furlongs", "robot r2d2",
    "robot ../../x", "friction", "friction 2", "stops maybe", "obstacle add", "obstacle add 1",
    "obstacle add 0.5 0.5 -1", "obstacle add nan 0 0.1", "obstacle del 99", "obstacle del x",
    "obstacle frobnicate", "line 0 0 0 0", "line 1 2 3", "line nan 0 1 0", "line",
    "gather", "gather start", "gather start x.exe", "gather start /nonexistent/dir/x.csv",
    "gather stop", "gather save", "gather save x.csv", "gather discard", "gather start .",
    "plot", "plot /nonexistent.csv", "plot .", "plot notes.txt", "plot corrupt.csv",
    "plot garbage.npz", "plot garbage.mat", "plot --what nothing corrupt.csv",
    "controller", "controller load", "controller load /nonexistent.py", "controller load .",
    "controller load exits.py", "controller load interrupts.py", "controller load syntax.py",
    "gains", "gains save /nonexistent/dir/g.json", "gains load /nonexistent.json",
    "gains load bad.json", "gains load wrong.json", "gains load bad.txt", "gains load .",
    "reset 1 2", "reset nan 0 0", "help nope", "q extra", "proj2 1", "float 1 2 3",
    "exitlaw", "kbdlaw", "badlaw", "quit now",
]


@pytest.fixture
def hostile_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("hello world\n")
    (tmp_path / "corrupt.csv").write_text("# pumasim recording robot=puma3\nt,q1,mode\n1,2\n")
    (tmp_path / "garbage.npz").write_bytes(os.urandom(300))
    (tmp_path / "garbage.mat").write_bytes(b"MATLAB 5.0" + os.urandom(300))
    (tmp_path / "exits.py").write_text("import sys\nsys.exit(3)\n")
    (tmp_path / "interrupts.py").write_text("raise KeyboardInterrupt\n")
    (tmp_path / "syntax.py").write_text("def (:\n")
    (tmp_path / "laws.py").write_text(
        "import sys\n"
        "def exitlaw(state):\n    sys.exit(1)\n"
        "def kbdlaw(state):\n    raise KeyboardInterrupt\n"
        "def badlaw(state):\n    return 'tau'\n")
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "wrong.json").write_text('{"njmove": {"kp": "a"}, "jmove": 5}')
    (tmp_path / "bad.txt").write_text("3\nx\n")
    return tmp_path


def test_the_shell_survives_every_hostile_line(hostile_dir):
    from pumasim.recording import interrupts
    with interrupts():              # as in `pumasim shell`: a real Ctrl-C is Interrupted
        _hostile_lines()


def _hostile_lines():
    out = []
    live = LiveSim("puma3", speed="max")
    live.sim.warn = False
    sh = Shell(live, out=out.append)
    sh.execute("controller load laws.py")
    assert "exitlaw" in out[-1]
    for line in PROMPT_LINES:
        out.clear()
        state = (live.sim.q.copy(), live.sim.robot.name)
        sh.execute(line)
        assert not sh.done or line.startswith("quit"), line
        if line.split("#")[0].replace(";", "").strip() and \
                not line.startswith(("wait", "quit")) and \
                line.split()[0] not in ("exitlaw", "kbdlaw", "badlaw"):
            assert out, f"no answer to {line!r}"
        assert not any("Traceback" in o for o in out), line
        sh.done = False
        assert live.sim.robot.name == state[1]
    # the laws that exit or interrupt failed cleanly: the arm floats and time goes on
    sh.execute("kbdlaw; wait 0.01")
    assert live.sim.mode == "float"
    sh.execute("exitlaw; wait 0.01")
    assert live.sim.mode == "float"
    t = live.sim.t
    sh.execute("wait 0.1")
    assert live.sim.t == pytest.approx(t + 0.1)
    live.stop()


@FUZZ
@given(st.text(max_size=60))
def test_the_shell_survives_random_text(text):
    out = []
    sh = Shell(LiveSim("puma3", speed="max"), out=out.append)
    sh.execute(text.replace("quit", "").replace("exit", ""))
    assert not any("Traceback" in o for o in out)


@FUZZ
@given(st.sampled_from(["njmove", "jgoto", "goto", "kp", "kv", "obstacle add", "line",
                        "reset", "speed", "wait", "njtrack", "ntrack"]),
       st.lists(st.one_of(st.floats(), st.integers(), st.sampled_from(["nan", "-inf", "x",
                                                                       "1e999", "--"])),
                max_size=5))
def test_the_shell_survives_random_arguments(cmd, args):
    out = []
    sh = Shell(LiveSim("puma3", speed="max"), out=out.append)
    if cmd == "wait":
        args = [a for a in args if not (isinstance(a, (int, float)) and abs(a) > 1)]
    sh.execute(cmd + " " + " ".join(map(str, args)))
    assert not any("Traceback" in o for o in out)


# -- the recording loaders --------------------------------------------------------------------
def _good_files(tmp_path):
    sim = pumasim.Simulator("puma3")
    sim.set_mode("njmove", 0.1, 0.2, 0.3)
    rec = sim.run(0.05)
    files = []
    for ext in ("csv", "npz", "mat", "txt"):
        p = tmp_path / f"good.{ext}"
        rec.save(p)
        files.append(p)
    return files


def test_corrupt_and_truncated_recordings_are_refused_cleanly(tmp_path):
    files = _good_files(tmp_path)
    n = 0
    for f in files:
        data = f.read_bytes()
        for cut in (0, 1, 10, 64, len(data) // 3, len(data) // 2, len(data) - 7, len(data) - 1):
            bad = tmp_path / f"cut{cut}{f.suffix}"
            bad.write_bytes(data[:cut])
            try:
                rec = load_recording(bad)
            except ValueError as e:
                assert str(bad.name) in str(e) or "columns" in str(e), e
            else:                      # a cut at a row boundary: a shorter valid recording
                assert 0 < len(rec) <= 25 and np.all(np.isfinite(rec.q))
            n += 1
        flipped = bytearray(data)
        for i in range(5, len(flipped), max(1, len(flipped) // 20)):
            flipped[i] ^= 0x5A
        bad = tmp_path / f"flip{f.suffix}"
        bad.write_bytes(bytes(flipped))
        try:
            load_recording(bad)
        except ValueError:
            pass
        n += 1
    assert n == 36
    # a CSV without its header is not garbage data
    body = (tmp_path / "good.csv").read_text().splitlines()[2:]
    (tmp_path / "nohead.csv").write_text("\n".join(body) + "\n")
    with pytest.raises(ValueError, match="pumasim recording"):
        load_recording(tmp_path / "nohead.csv")
    with pytest.raises(ValueError, match="folder"):
        load_recording(tmp_path)
    with pytest.raises(FileNotFoundError):
        load_recording(tmp_path / "missing.csv")


@FUZZ
@given(st.binary(max_size=400), st.sampled_from([".csv", ".npz", ".mat", ".txt", ".part"]))
def test_random_bytes_never_crash_the_loaders(tmp_path_factory, blob, ext):
    p = tmp_path_factory.mktemp("blob") / f"x{ext}"
    p.write_bytes(blob)
    try:
        load_recording(p)
    except ValueError:
        pass


def _mat_tags(path, monkeypatch):
    """The bytes of the MAT-file at path and the offset of every element tag that the
    check reads (uncompressed, little-endian): pumasim._matfile's walk, recorded."""
    from pumasim import _matfile as mf
    tags = []

    class Walk(mf._Elements):
        def tag(self, small_ok=True, into=False):
            tags.append(self.pos)
            return super().tag(small_ok, into)
    with monkeypatch.context() as m:
        m.setattr(mf, "_Elements", Walk)
        mf.check(path, {"t", "q", "dq", "tau", "qd", "x", "dx", "xd", "goal", "mode",
                        "robot", "mode_names", "x_names", "meta"})
    return path.read_bytes(), tags


def test_a_damaged_mat_file_is_refused_not_a_crash(tmp_path, monkeypatch):
    """scipy's loadmat segfaults when an element's data-type code is out of range (its C
    reader indexes a table of 20 pointers with it): pumasim checks the file's structure
    first. Every tag of a recording gets each bad code, and huge or negative sizes; all
    the files load in one child process, which must survive them."""
    good = _good_files(tmp_path)[2]
    buf, tags = _mat_tags(good, monkeypatch)
    assert len(tags) > 40
    bad = []
    for k, off in enumerate(tags):
        for code in (0, 8, 10, 11, 14, 15, 19, 20, 36, 255):
            b = bytearray(buf)
            if b[off + 2] or b[off + 3]:          # a small element: its type is 2 bytes
                b[off:off + 2] = code.to_bytes(2, "little")
            else:
                b[off:off + 4] = code.to_bytes(4, "little")
            bad.append(bytes(b))
        for size in (0, 1, 4, 0x7FFFFFFF, 0xFFFFFFF8, 0x80000000):       # byte counts
            b = bytearray(buf)
            if not (b[off + 2] or b[off + 3]):
                b[off + 4:off + 8] = size.to_bytes(4, "little")
                bad.append(bytes(b))
    # dimensions: the int32 pairs after each array's flags (negative, huge)
    for k, off in enumerate(tags[:-1]):
        if int.from_bytes(buf[off:off + 4], "little") == 5:      # miINT32 dims
            for dims in ((-1, 5), (1, 1 << 30), (1 << 16, 1 << 16)):
                b = bytearray(buf)
                b[off + 8:off + 16] = b"".join(d.to_bytes(4, "little", signed=True)
                                               for d in dims)
                bad.append(bytes(b))
    for i, b in enumerate(bad):
        (tmp_path / f"bad{i}.mat").write_bytes(b)
    code = f"""
import sys, pumasim
ok = refused = 0
for i in range({len(bad)}):
    try:
        pumasim.load_recording(r"{tmp_path}/bad%d.mat" % i)
        ok += 1
    except ValueError as e:
        assert "bad%d.mat" % i in str(e), e
        refused += 1
print(ok, refused)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    ok, refused = map(int, r.stdout.split())
    assert ok + refused == len(bad) and refused > 0.8 * len(bad), (ok, refused)
    msg = str(pytest.raises(ValueError, load_recording, tmp_path / "bad0.mat").value)
    assert "bad0.mat" in msg and "pumasim recording" in msg


def test_mat_files_that_matlab_or_scipy_rewrite_still_load(tmp_path):
    """The check refuses damage, not other writers: a recording re-saved compressed (as
    MATLAB's save does), or with extra variables of classes a recording never holds
    (structs, sparse, complex), loads the same; a v4 file (no cells) says what it lacks."""
    import scipy.io as sio
    import scipy.sparse as sp
    good = _good_files(tmp_path)[2]
    rec = load_recording(good)
    d = {k: v for k, v in sio.loadmat(good).items() if not k.startswith("__")}
    extra = dict(d, notes={"who": "me", "n": 3}, S=sp.eye(3).tocsc(), z=np.array([1 + 2j]))
    for name, dd, comp in (("zip", d, True), ("extra", extra, False),
                           ("extrazip", extra, True)):
        sio.savemat(tmp_path / f"{name}.mat", dd, do_compression=comp)
        r2 = load_recording(tmp_path / f"{name}.mat")
        assert np.array_equal(r2.q, rec.q) and r2.mode_names == rec.mode_names
        assert r2.x_names == rec.x_names and r2.robot == rec.robot
    sio.savemat(tmp_path / "v4.mat", {k: v for k, v in d.items() if v.dtype != object},
                format="4")
    with pytest.raises(ValueError, match="no variable mode_names, x_names"):
        load_recording(tmp_path / "v4.mat")


def _refused(path, match):
    with pytest.raises(ValueError, match=match) as ei:
        load_recording(path)
    assert str(path) in str(ei.value)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_files_that_are_not_regular_or_name_a_path_are_refused_unread(tmp_path):
    """A FIFO blocked the first read forever, /dev/zero read until memory ran out, and a
    gather text's '% pumasim robot=PATH' line made the loader open PATH as a model file."""
    import threading
    fifo = tmp_path / "x.npz"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(pytest.raises(
        ValueError, load_recording, fifo).value), daemon=True)
    reader.start()
    reader.join(20)                         # (a blocked open would never return)
    assert got and "not a regular file" in str(got[0])
    (tmp_path / "zero.csv").symlink_to("/dev/zero")
    _refused(tmp_path / "zero.csv", "not a regular file")
    good = load_recording(_good_files(tmp_path)[3])
    txt = tmp_path / "good.txt"
    body = txt.read_text()
    (tmp_path / "model.toml").symlink_to(fifo)          # a model "file" that would block
    txt.write_text(f"% pumasim robot={tmp_path}/model.toml\n" + body)
    _refused(txt, "names a file; a recording names its robot")
    assert len(good) == 25


def test_archives_that_declare_more_than_they_hold_are_refused_before_inflating(tmp_path,
                                                                              monkeypatch):
    """An .npz of 3 MB inflated to 3 GB before its shapes were checked (now: never past this
    machine's memory); one declaring a shape of 1e10 rows asked for 224 GiB; a deeply
    nested meta gave a bare MemoryError."""
    import io
    import zipfile
    npz = _good_files(tmp_path)[1]
    from pumasim import recording
    size = npz.stat().st_size              # (a machine with just the file's size of memory)
    monkeypatch.setattr(recording, "load_limit", lambda: size)
    _refused(npz, rf"inflate to more than {size} bytes, this machine's memory")
    monkeypatch.setattr(recording, "load_limit", lambda: size - 1)
    with pytest.raises(MemoryError, match="more than this machine's memory"):
        load_recording(npz)
    monkeypatch.undo()
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                              "shape": (10 ** 10, 3)})
    with zipfile.ZipFile(npz, "a") as z:
        z.writestr("big.npy", buf.getvalue() + b"\0" * 64)
    _refused(npz, r"big.npy declares \(10000000000, 3\) of float64")
    rec = load_recording(_good_files(tmp_path)[1])
    deep = tmp_path / "deep.npz"
    np.savez(deep, **{a: getattr(rec, a) for a in ("t", "q", "dq", "tau", "qd", "x", "dx",
                                                    "xd", "goal", "mode")},
             meta=np.array("-" * 200000 + "1"))
    _refused(deep, "meta is nested too deep|meta is not a dict")


def test_a_mat_files_ignored_variables_are_not_inflated(tmp_path):
    """Only the recording's variables are inflated in full (a 1.9 MB .mat with a big
    variable of zeros beside them peaked at 3.9 GB); one of them past the limit is refused."""
    import scipy.io as sio
    from pumasim import _matfile as mf
    good = _good_files(tmp_path)[2]
    d = {k: v for k, v in sio.loadmat(good).items() if not k.startswith("__")}
    d["junk"] = np.zeros((1000, 1000))
    sio.savemat(tmp_path / "junk.mat", d, do_compression=True)
    names = {"t", "q", "dq", "tau", "qd", "x", "dx", "xd", "goal", "mode", "robot",
             "mode_names", "x_names", "meta"}
    mf.check(tmp_path / "junk.mat", names, inflate_max=200_000)     # junk: 8 MB inflated
    with pytest.raises(mf.MatError, match="inflates past 200000 bytes"):
        mf.check(tmp_path / "junk.mat", names | {"junk"}, inflate_max=200_000)
    assert load_recording(tmp_path / "junk.mat").robot == "puma3"


def test_damage_that_would_load_wrong_data_is_refused(tmp_path):
    """Each of these loaded, with data shifted, swapped or meaningless."""
    csv, npz, mat, txt = _good_files(tmp_path)
    text = csv.read_text()
    for name, bad, why in (
            ("flip", text.replace("qgoal1", "qgoa11", 1), "column 23 of the names .* is "
                                                          "'qgoa11'"),
            ("swap", text.replace("q1,q2,q3,dq1", "dq1,q2,q3,q1", 1), "column 2 of the names"),
            ("xn", text.replace("xnames=x;y;alpha", "xnames=x;y", 1), "column"),
            ("torn", text[:len(text) * 2 // 3].rsplit(",", 3)[0] + "\n",
             r"data row \d+ has \d+ numbers, the rows before it 26 \(a file cut off")):
        (tmp_path / f"{name}.csv").write_text(bad)
        _refused(tmp_path / f"{name}.csv", why)
    rec = load_recording(npz)
    arrays = {a: getattr(rec, a) for a in ("t", "q", "dq", "tau", "qd", "x", "dx", "xd",
                                             "goal", "mode")}
    for name, change, why in (
            ("robot", {"robot": "puma1"}, "robot puma1 has 1 joints, the data 3"),
            ("path", {"robot": "/dev/zero.toml"}, "names a file"),
            ("lines", {"robot": "a\nb"}, "is not a robot's name"),
            ("xnames", {"x_names": ["x"]}, r"x_names \('x',\) do not name the 3 columns"),
            ("blank", {"mode_names": ["nocontrol", ""]}, "mode_names"),
            ("tstr", {"t": rec.t.astype(str)}, "t is not numeric"),
            ("tnan", {"t": np.where(rec.t > 0.02, np.nan, rec.t)}, "t is not finite"),
            ("mode", {"mode": rec.mode + 0.5}, "mode is not a mode number"),
            ("modebig", {"mode": rec.mode + 1000}, "mode is not a mode number")):
        meta = dict(rec._file_meta())
        a = dict(arrays)
        for k, v in change.items():
            (a if k in a else meta)[k] = v
        np.savez(tmp_path / f"{name}.npz", **a, meta=np.array(repr(meta)))
        _refused(tmp_path / f"{name}.npz", why)
    meta = dict(rec._file_meta(), robot="my_arm")       # a user's model: loads without it
    np.savez(tmp_path / "user.npz", **arrays, meta=np.array(repr(meta)))
    assert load_recording(tmp_path / "user.npz").robot == "my_arm"
    again = dict(arrays, t=np.concatenate([rec.t[:10], rec.t[:15]]))    # two runs joined:
    np.savez(tmp_path / "joined.npz", **again, meta=np.array(repr(rec._file_meta())))
    assert len(load_recording(tmp_path / "joined.npz")) == 25      # t restarts, and loads
    from pumasim.recording import RecordingStream
    stream = RecordingStream(tmp_path / "run.csv", "puma3", 3, 3, rec.mode_names, rec.x_names)
    stream.append(rec)
    stream.close()
    raw = stream.part.read_bytes()
    for name, bad in (("magic", raw.replace(b"PUMASIM-PART 2", b"PUMASIM-PART 1", 1)),
                      ("n", raw.replace(b'"n": 3', b'"n": 2', 1))):
        (tmp_path / f"{name}.part").write_bytes(bad)        # rows sliced at the wrong width
        _refused(tmp_path / f"{name}.part", "t does not increase")


def test_a_nan_mode_or_an_unknown_width_is_said_plainly(tmp_path, recwarn):
    csv = _good_files(tmp_path)[0]
    lines = csv.read_text().splitlines()
    lines[3] = lines[3].rsplit(",", 1)[0] + ",nan"
    (tmp_path / "nan.csv").write_text("\n".join(lines) + "\n")
    _refused(tmp_path / "nan.csv", "mode is not a mode number")
    assert not [w for w in recwarn if "invalid value" in str(w.message)]   # (a cast's)
    (tmp_path / "five.txt").write_text("0 1 2 3 4\n0.1 1 2 3 4\n")
    _refused(tmp_path / "five.txt", r"its rows have 5 numbers, which no built-in robot's "
             r"gather text has \(puma3 22, puma1 8, puma4 29, puma560 46\)")


def test_plot_never_writes_over_its_recording_and_says_when_it_has_no_rows(tmp_path,
                                                                         capsys):
    """Files are recognised by content: `pumasim plot run.png` of a gather text named
    run.png wrote its PNG over it; `plot proj.v1/gather` wrote proj.png in the parent."""
    from pumasim.cli import main
    txt = _good_files(tmp_path)[3]
    keep = txt.read_bytes()
    (tmp_path / "run.png").write_bytes(keep)
    assert main(["plot", str(tmp_path / "run.png")]) == 0
    assert (tmp_path / "run.png").read_bytes() == keep
    assert (tmp_path / "run.png.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", str(tmp_path / "run.png"), "--out", str(tmp_path / "run.png")]) == 2
    assert "would overwrite the recording" in capsys.readouterr().err
    (tmp_path / "proj.v1").mkdir()
    (tmp_path / "proj.v1" / "gather").write_bytes(keep)
    assert main(["plot", str(tmp_path / "proj.v1" / "gather")]) == 0
    assert (tmp_path / "proj.v1" / "gather.png").exists() and not (tmp_path / "proj.png").exists()
    empty = tmp_path / "empty.csv"
    empty.write_text("".join(_good_files(tmp_path)[0].read_text().splitlines(True)[:2]))
    assert len(load_recording(empty)) == 0
    assert main(["plot", str(empty)]) == 2
    assert "the recording has no rows: nothing to plot" in capsys.readouterr().err


# -- the command line, each case in its own process --------------------------------------------
CLI_CASES = [
    ["run", "fly"], ["run", "njmove", "1", "2"], ["run", "njmove", "a", "b", "c"],
    ["run", "njmove", "nan", "0", "0"], ["run", "njmove", "0", "0", "0", "--duration", "-1"],
    ["run", "njmove", "0", "0", "0", "--duration", "nan"],
    ["run", "njmove", "0", "0", "0", "--dt", "5"], ["run", "njmove", "0", "0", "0", "--kp", "x"],
    ["run", "njmove", "0", "0", "0", "--kp", "1,2"], ["run", "njmove", "0", "0", "0", "--q0", "1"],
    ["run", "njmove", "0", "0", "0", "--robot", "r2d2"],
    ["run", "njmove", "0", "0", "0", "--out", "x.exe"],
    ["run", "njmove", "0", "0", "0", "--out", "nodir/x.csv"],
    ["run", "njmove", "0", "0", "0", "--controller", "nope.py"],
    ["run", "badlaw", "--controller", "laws.py", "--duration", "0.1", "--out", "l.csv"],
    ["plot", "nope.csv"], ["plot", "."], ["plot", "corrupt.csv"], ["plot", "garbage.npz"],
    ["plot", "notes.txt"],
    ["traj", "cubic", "0,0", "1,1"], ["traj", "cubic", "0,0", "1", "--tf", "1"],
    ["traj", "cubic-via", "0", "1", "2"], ["traj", "cubic-via", "--times", "0,1", "0", "1", "2"],
    ["traj", "cubic-via", "--times", "a,b", "0", "1"], ["traj", "lspb", "0"],
    ["traj", "lspb", "0", "x"], ["traj", "lspb", "0", "1", "--tf", "nan"],
    ["export-urdf", "r2d2"], ["export-urdf", "puma3", "--out", "nodir/p.urdf"],
    ["view", "--port", "99999", "--no-browser"], ["view", "--host", "203.0.113.9", "--no-browser"],
    ["view", "--speed", "fast", "--no-browser"], ["shell", "--robot", "r2d2", "-c", "q"],
    ["shell", "--speed", "-3", "-c", "q"], ["nonsense"],
]


def test_cli_mistakes_exit_1_or_2_without_a_traceback(hostile_dir):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    results = []
    for i in range(0, len(CLI_CASES), 6):          # a few processes at a time
        batch = [(args, subprocess.Popen([sys.executable, "-m", "pumasim.cli", *args],
                                         cwd=hostile_dir, env=env, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True))
                 for args in CLI_CASES[i:i + 6]]
        for args, p in batch:
            try:
                out, err = p.communicate(timeout=120)
            except subprocess.TimeoutExpired:
                p.kill()
                pytest.fail(f"pumasim {' '.join(args)} hangs")
            results.append((args, p.returncode, err))
    for args, rc, err in results:
        assert rc in (1, 2), (args, rc, err)
        assert "Traceback" not in err, (args, err)
        assert err.strip(), args
    rc = {tuple(a): r for a, r, _ in results}
    assert rc[("run", "badlaw", "--controller", "laws.py", "--duration", "0.1", "--out",
               "l.csv")] == 1
    assert load_recording(hostile_dir / "l.csv").status == "law failed"


def hostile_count():
    """How many hostile inputs this file tries (without hypothesis' generated ones)."""
    return (len(API_CASES) + len(SIM_CASES) + len(EDIT_CASES) + len(PROMPT_LINES) + 36 + 3 +
            len(CLI_CASES))


def test_a_file_swapped_while_it_loads_is_read_once(tmp_path, monkeypatch):
    """The loader reads the file's bytes from one open: a .mat swapped between the check and
    scipy's read crashed the interpreter (116 of 300 loads beside a process re-saving it).
    Here every later open of the path would give the damaged file: none happens."""
    import builtins
    good = _good_files(tmp_path)[2]
    bad = bytearray(good.read_bytes())
    bad[176:180] = (127).to_bytes(4, "little")           # t's data tag: type 127
    (tmp_path / "bad.mat").write_bytes(bytes(bad))
    real_open, opened = builtins.open, []

    def swapped(f, *a, **kw):                            # any open of good.mat: the bad one
        opened.append(str(f))
        return real_open(tmp_path / "bad.mat" if str(f) == str(good) else f, *a, **kw)
    monkeypatch.setattr(builtins, "open", swapped)
    rec = load_recording(good)
    assert len(rec) == 25 and str(good) not in opened


def test_a_small_archive_whose_t_declares_millions_of_rows_is_refused_uninflated(tmp_path):
    """Declared row counts are compared before anything is inflated (a 2.7 MB .mat with t
    of 350 million doubles beside 25 rows of q peaked at 5.6 GB before it was refused)."""
    import scipy.io as sio
    import zipfile
    csv, npz, mat, txt = _good_files(tmp_path)
    d = {k: v for k, v in sio.loadmat(mat).items() if not k.startswith("__")}
    d["t"] = np.zeros((3_000_000, 1))
    sio.savemat(tmp_path / "bomb.mat", d, do_compression=True)
    _refused(tmp_path / "bomb.mat", r"different row counts: \{'t': 3000000, .*'q': 25")
    rec = load_recording(npz)
    arrays = {a: getattr(rec, a) for a in ("q", "dq", "tau", "qd", "x", "dx", "xd", "goal",
                                             "mode")}
    np.savez_compressed(tmp_path / "bomb.npz", t=np.zeros(3_000_000), **arrays,
                        meta=np.array(json.dumps(rec._file_meta())))
    _refused(tmp_path / "bomb.npz", r"different row counts")
    with zipfile.ZipFile(tmp_path / "bomb.npz") as z:      # (small on disk, 24 MB inflated)
        assert z.getinfo("t.npy").compress_size < 100_000


def test_odd_arrays_and_names_are_refused_by_name(tmp_path):
    rec = load_recording(_good_files(tmp_path)[1])
    arrays = {a: getattr(rec, a) for a in ("t", "q", "dq", "tau", "qd", "x", "dx", "xd",
                                             "goal", "mode")}
    for name, change, why in (("q0", {"q": np.array(1.0)}, "q is a single number"),
                              ("t0", {"t": np.array(1.0)}, "t is a single number"),
                              ("letters", {"x_names": "xya"}, "x_names is not a list")):
        meta = dict(rec._file_meta())
        a = dict(arrays)
        for k, v in change.items():
            (a if k in a else meta)[k] = v
        np.savez(tmp_path / f"{name}.npz", **a, meta=np.array(json.dumps(meta)))
        _refused(tmp_path / f"{name}.npz", why)
    np.savez(tmp_path / "noq.npz", **{k: v for k, v in arrays.items() if k != "q"},
             meta=np.array(json.dumps(rec._file_meta())))
    _refused(tmp_path / "noq.npz", "no array q")


def test_saving_over_a_device_or_through_a_link(tmp_path):
    """`pumasim plot r.csv --out /dev/full` replaced the device with a PNG (as root); a save
    through a symlink replaced the link. Now a device or a pipe is refused, and a link is
    written through."""
    from pumasim.recording import SaveError
    rec = load_recording(_good_files(tmp_path)[0])
    real = tmp_path / "real.npz"
    rec.save(real)
    (tmp_path / "link.npz").symlink_to(real)
    before = real.stat().st_mtime_ns
    rec.save(tmp_path / "link.npz")
    assert (tmp_path / "link.npz").is_symlink() and real.stat().st_mtime_ns >= before
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "pipe.csv")
        with pytest.raises(SaveError, match="not a regular file"):
            rec.save(tmp_path / "pipe.csv")
        assert not (tmp_path / "pipe.csv").is_file()


def test_a_gather_text_read_as_the_wrong_robot_is_refused_and_links_are_checked(tmp_path):
    """The orientation guess for old puma560 logs is for a 3-D orientation only: a puma560
    log read with robot="puma3" became puma3 with x = (x, y, o1..o9). A symlink loop is a
    SaveError (it escaped as RuntimeError), and the checks before a run look where a link
    points (the run recorded, then its save failed)."""
    from pumasim.recording import SaveError, check_writable
    rec = pumasim.Simulator("puma560").run(0.02)
    rows = rec.gather_columns()
    (tmp_path / "p560.txt").write_text(
        "\n".join("\t".join(f"{v:.12g}" for v in row) for row in rows) + "\n")
    assert load_recording(tmp_path / "p560.txt").robot == "puma560"
    _refused_args = dict(robot="puma3")
    with pytest.raises(ValueError, match="46 numbers, but a puma3 gather text has"):
        load_recording(tmp_path / "p560.txt", **_refused_args)
    (tmp_path / "a.csv").symlink_to(tmp_path / "b.csv")
    (tmp_path / "b.csv").symlink_to(tmp_path / "a.csv")
    with pytest.raises(SaveError, match="cannot write"):
        rec.save(tmp_path / "a.csv")
    (tmp_path / "away.csv").symlink_to(tmp_path / "nofolder" / "x.csv")
    with pytest.raises(SaveError, match="does not exist"):
        check_writable(tmp_path / "away.csv")


def _opaque_element(name):
    """An uncompressed miMATRIX element holding a MATLAB object (class 17), as MATLAB
    writes a string or datetime: flags, its name, "MCOS", a class name, then its data (no
    dims after the flags)."""
    import struct

    def el(mdtype, data):
        return struct.pack("<II", mdtype, len(data)) + data + b"\0" * (-len(data) % 8)
    inner = el(6, struct.pack("<II", 6, 0)) + el(5, struct.pack("<ii", 1, 2)) + \
        el(1, b"") + el(6, struct.pack("<II", 7, 9))        # a uint32 1x2 array
    body = el(6, struct.pack("<II", 17, 0)) + el(1, name.encode()) + el(1, b"MCOS") + \
        el(1, b"string") + struct.pack("<II", 14, len(inner)) + inner
    return struct.pack("<II", 14, len(body)) + body


def test_a_mat_file_with_a_matlab_object_beside_the_recording_loads(tmp_path):
    """MATLAB objects (strings, datetimes: class 17) have no dims after their flags; the
    check read them as dims and refused the whole file. Beside the recording such a
    variable is skipped; in the place of one of the recording's variables it is refused."""
    import scipy.io as sio
    good = _good_files(tmp_path)[2]
    d = {k: v for k, v in sio.loadmat(good).items() if not k.startswith("__")}
    plain = tmp_path / "plain.mat"
    sio.savemat(plain, d, do_compression=False)
    withobj = tmp_path / "obj.mat"
    withobj.write_bytes(plain.read_bytes() + _opaque_element("note"))
    rec = load_recording(withobj)
    np.testing.assert_array_equal(rec.q, load_recording(plain).q)
    d.pop("mode")
    sio.savemat(plain, d, do_compression=False)
    (tmp_path / "objmode.mat").write_bytes(plain.read_bytes() + _opaque_element("mode"))
    _refused(tmp_path / "objmode.mat", "'mode' is a MATLAB object, not an array")


@pytest.mark.parametrize("kw, why", [
    (dict(kp=np.ones((3, 3)), dq0=[[1.0], [2.0], [3.0]]), r"dq0 must have shape \(\.\.\., 3\), got shape \(3, 1\)"),
    (dict(dq0=[0.0, 0.0]), r"dq0 must have shape \(\.\.\., 3\), got shape \(2,\)"),
    (dict(q0=np.array([0.1 + 0.5j, 0.2, 0.3])), "q0 must be numeric .*complex"),
    (dict(q0=["a", "b", "c"]), "q0 must be numeric .*strings"),
    (dict(q0=[True, False, True]), "q0 must be numeric .*booleans"),
    (dict(kp=[[1, 2, 3], [1, 2]]), "kp's rows have different lengths"),
    (dict(q0=np.zeros((2, 2, 3))), r"q0 must have shape \(3,\) or \(2, 3\) \(one row a run\)"),
])
def test_simulate_batch_refuses_per_run_arrays_as_the_simulator_does(kw, why):
    """(N, 1) was spread over the joints, complex q0 lost its imaginary part, strings and
    bools ran, ragged or short rows gave numpy's own errors, not naming the argument."""
    with pytest.raises(pumasim.InputError, match=why):
        pumasim.simulate_batch("puma3", "float", duration=0.002, record_every=1, **kw)


def test_time_line_and_obstacles_are_checked_when_set():
    """sim.t = 1e17 was taken (time then stood still: t + dt == t, 500 rows at one t) while
    reset(t=1e17) was refused; sim.line = "abc" let mode line start and every run fail;
    sim.obstacles = None gave a raw TypeError at the next run."""
    sim = pumasim.Simulator("puma3")
    for name, value, why in (
            ("t", 1e17, r"t must be in \[-1e\+09, 1e\+09\], got 1e\+17"),
            ("t", math.nan, "t must be finite"),
            ("line", "abc", r"line must be None or \(point\(3\), direction\(3\)\), in world "
                            r"coordinates, m; puma3's x coordinates x, y are the world's X, Z "
                            r"\(the prompt's 'line' takes x's coordinates\), got 'abc'"),
            ("line", ([0.5, 0.3], [1, 0]), r"the line's point takes 3 values, in world"),
            ("line", ([0, 0, 0], [0, 0, 0]), "the line's direction must not be zero"),
            ("obstacles", None, r"obstacles must be a list of \(centre\(3\), radius\)"),
            ("obstacles", [([0, 1, 2], -1.0)], "obstacle 0 radius must be > 0")):
        before = getattr(sim, name)
        with pytest.raises(pumasim.InputError, match=why):
            setattr(sim, name, value)
        assert getattr(sim, name) is before or getattr(sim, name) == before
    with pytest.raises(pumasim.InputError, match=r"needs a line: .*world's X, Z; at the "
                                                 r"prompt: line x y dx dy, in x's"):
        sim.set_mode("line")        # (it said "line X Y Z DX DY DZ", which the prompt refuses)
    sim.line = ([0.5, 0.0, 0.3], [1, 0, 0])
    sim.set_mode("line")
    assert len(sim.run(0.01)) == 5
    sim.obstacles.append(([0, 0], 1.0))          # (appended: checked at the next run)
    with pytest.raises(pumasim.InputError, match=r"obstacle 0: its centre takes 3 values, "
                                                 r"in world coordinates"):
        sim.run(0.01)


def test_ik_refuses_arguments_it_would_misread():
    r = pumasim.robot("puma3")
    x = r.x(np.array([0.3, -0.2, 0.1]))
    for kw, why in ((dict(elbow=[1]), r"elbow must be one of \['up', 'down'\]"),
                    (dict(elbow=True), "elbow must be one of"),
                    (dict(nan_unreachable="no"), "nan_unreachable must be True or False"),
                    (dict(within_limits=2), r"within_limits must be True, False or \(q_min")):
        with pytest.raises(pumasim.InputError, match=why):
            r.ik(x, **kw)
    # what worked before stays: np.sign's +-1.0, switches as 0 / 1 / None (helper 30)
    np.testing.assert_array_equal(r.ik(x, elbow=np.sign(-3.0)), r.ik(x, elbow="down"))
    np.testing.assert_array_equal(r.ik(x, within_limits=1), r.ik(x, within_limits=True))
    np.testing.assert_array_equal(r.ik(x, within_limits=None, nan_unreachable=0), r.ik(x))


def test_the_reach_check_uses_the_simulators_joint_limits():
    """Its limits were the model's: with the simulator's widened, a goal inside them was
    said to need angles outside the limits; narrowed, goals outside them were not said."""
    sim = pumasim.Simulator("puma3", friction=False)
    sim.warn = False
    q = np.array([0.82, -1.38, -2.75])              # joint 3 beyond the model's -0.698
    assert q[2] < sim.robot.model.q_min[2]
    sim.set_mode("goto", *sim.robot.x(q))
    assert "only joint angles outside the joint limits" in sim.events[-1][1]
    n = len(sim.events)
    sim.q_min, sim.q_max = np.full(3, -np.pi), np.full(3, np.pi)
    sim.set_mode("goto", *sim.robot.x(q))
    assert len(sim.events) == n                     # inside the simulator's limits: silent
    sim.q_min, sim.q_max = np.full(3, -0.1), np.full(3, 0.1)
    sim.set_mode("goto", *sim.robot.x(np.array([0.3, -0.3, 0.3])))
    assert "only joint angles outside the joint limits" in sim.events[-1][1]


def test_a_goal_quaternion_of_any_length_is_the_same_orientation():
    """track planned another motion for 2 q (1.05 s) or 0.5 q (3.66 s) than for the unit
    q (2.43 s), goto ended 0.65 deg off for 0.5 q; a zero quaternion was refused as "q must
    be finite"; ik of a quaternion scaled by 1e155 gave the identity orientation, by 1e-200
    NaN (its norm underflows to 0)."""
    sim = pumasim.Simulator("puma560")
    sim.warn = False
    g = sim.robot.x(np.array([0.3, -0.3, 0.6, 0.1, 0.4, 0.3]))
    ends = []
    for scale in (1.0, 2.0, 0.5, 1e-6):
        sim.set_mode("track", *g[:3], *(scale * g[3:]))
        ends.append(sim.plan_end)
    assert ends == [ends[0]] * 4
    with pytest.raises(pumasim.InputError, match=r"mode goto's goal quaternion \(qw, qx, "
                       r"qy, qz\) = \[0.0, 0.0, 0.0, 0.0\] names no orientation"):
        sim.set_mode("goto", *g[:3], 0, 0, 0, 0)
    r = pumasim.robot("puma560")
    x = r.x(np.full(6, 0.3))
    for scale in (1e90, 3.0, 1e-200):           # (past 1e100 refused: VALUE_MAX)
        S = r.ik(np.r_[x[:3], scale * x[3:]])
        np.testing.assert_allclose(r.x(S), np.broadcast_to(x, S.shape[:-1] + (7,)),
                                   atol=1e-9)


def test_values_past_what_float64_multiplies_are_refused():
    """Joint rates of 1e154 (finite) gave NaN torques and a NaN kinetic energy without an
    error, through the fast single call and the checked batch path alike."""
    r, r6 = pumasim.robot("puma3"), pumasim.robot("puma560")
    q = np.full(3, 0.3)
    for call in (lambda: r.bias(q, np.full(3, 1e154)),
                 lambda: r.bias(np.tile(q, (5, 1)), np.full((5, 3), 1e154)),
                 lambda: r.forward_dynamics(q, np.full(3, 1e154), np.zeros(3)),
                 lambda: r6.energy(np.zeros(6), np.full(6, 1e155)),
                 lambda: r.x(np.full(3, 1e200))):
        with pytest.raises(pumasim.InputError, match=r"must be within \+-1e\+100"):
            call()
    B = r.bias(q, np.full(3, 1e100))             # the largest accepted: finite
    assert np.all(np.isfinite(B))


def test_a_run_shorter_than_half_a_tick_and_ticks_of_true_are_refused():
    """run(0.0009) ran 0 ticks without a word (set_mode refuses 0 < duration < dt);
    simulate_batch(duration=1e-4) too; run_ticks(True) ran one tick."""
    sim = pumasim.Simulator("puma3")
    for d in (0.0009, 0.001):                   # (0.001 s is 0.5 tick: rounds to 0)
        with pytest.raises(pumasim.InputError, match=r"duration must be 0 or more than half "
                           r"a servo tick \(0.001 s; a tick is 0.002 s\), got 0.00"):
            sim.run(d)
    assert len(sim.run(0.0)) == 0 and len(sim.run(0.0011)) == 1
    with pytest.raises(pumasim.InputError, match="duration must be 0 or more than half"):
        pumasim.simulate_batch("puma3", "float", duration=1e-4)
    with pytest.raises(pumasim.InputError, match="ticks must be an integer >= 0, got True"):
        sim.run_ticks(True)
    with pytest.raises(pumasim.InputError, match="use robot puma3 \\(this is puma560\\)"):
        pumasim.Simulator("puma560").set_mode("proj2")


def test_singularity_with_tol_zero_agrees_with_its_condition_number():
    """tol=0 at the puma560's q = 0 (a singular wrist: sigma_min 3e-18, rounding) said rank
    6 and not singular beside condition = inf; a singular value below rounding's floor
    counts as 0 whatever the tol."""
    r = pumasim.robot("puma560")
    d = r.singularity(np.zeros(6), tol=0)
    assert d["condition"] == np.inf and d["rank"] == 5 and d["singular"]
    d = r.singularity(np.full((3, 6), 0.3), tol=0)
    assert np.all(d["rank"] == 6) and not np.any(d["singular"])


def test_a_0d_array_is_a_number_where_a_number_is_taken():
    """np.array(0.01), what NumPy reductions hand back, was "not a real number" for run's
    duration, the settings and dq_bound; a 1-element array or a 0-d bool still is refused."""
    sim = pumasim.Simulator("puma3")
    assert len(sim.run(np.array(0.01))) == 5
    sim.dx_max = np.array(0.3)
    sim.dq_bound = np.array(50.0)
    assert (sim.dx_max, sim.dq_bound) == (0.3, 50.0)
    for bad in (np.array([0.3]), np.array(True)):
        with pytest.raises(pumasim.InputError, match="setting vmax must be a real number"):
            sim.dx_max = bad
