"""User laws at compiled speed (pumasim.servostate): a law numba compiles runs inside the
compiled loop, sees the same state as a Python law, equals the built-in law it restates, and
fails as cleanly as a Python law; the loop itself is compiled once for every law."""
import numpy as np
import pytest

import pumasim
from pumasim import _simkernels as sk
from pumasim.sim import LawInPythonWarning, proj1_goal

LAWS = '''
import numpy as np

def proj2(state):
    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd)
    return state.J.T @ F + state.G

def jmove(state):
    u = -state.kp * (state.q - state.qd) - state.kv * (state.dq - state.dqd)
    return state.A @ u + state.B + state.G

def jtrack(state):
    u = -state.kp * (state.q - state.qd) - state.kv * (state.dq - state.dqd) + state.ddqd
    return state.A @ u + state.B + state.G

def track(state):
    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd) + state.ddxd
    return state.J.T @ (state.Lambda @ F + state.mu + state.p)

def counter(state):
    state.data[0] += 1.0
    state.data[1] = state.mode_time
    state.data[2] = state.dt
    return state.G * (1.0 + 0.0 * state.data[0])

def raises(state):
    if state.mode_time > 0.01:
        raise ValueError("boom")
    return state.G

def short(state):
    return state.G[:2]

def nan_after(state):
    return state.G * (np.nan if state.mode_time > 0.01 else 1.0)

def usesdict(state):
    return state.G + state.data["x"]
'''


@pytest.fixture(scope="module")
def laws(tmp_path_factory):
    p = tmp_path_factory.mktemp("laws") / "laws.py"
    p.write_text(LAWS)
    return p


def run(robot, mode, laws, goal=(), compile="auto", q0=None, t=0.6):
    sim = pumasim.Simulator(robot, torque_limits=False)
    sim.warn = False
    if laws is not None:
        sim.load_controller(laws, compile=compile)
    sim.reset(q=q0 if q0 is not None else (proj1_goal(sim.robot) if robot == "puma3" and
                                            mode == "proj2" else
                                            np.linspace(0.1, 0.3, sim.robot.dof)))
    sim.set_mode(mode, *goal)
    return sim, sim.run(t)


@pytest.mark.parametrize("robot,mode,goal", [
    ("puma3", "proj2", ()), ("puma3", "jmove", (0.3, 0.5, -0.4)),
    ("puma560", "jtrack", (0.3, -0.2, 0.4, 0.1, 0.5, -0.3)),
    ("puma3", "track", (0.5, 0.4, 0.2))])
def test_compiled_law_equals_the_builtin_and_the_python_law(robot, mode, goal, laws):
    sim, rec = run(robot, mode, laws, goal)
    assert mode in sim.compiled_laws
    _, ref = run(robot, mode, None, goal)                  # the built-in law (pinned)
    _, py = run(robot, mode, laws, goal, compile=False)     # the same law in Python
    for other in (ref, py):
        np.testing.assert_allclose(rec.tau, other.tau, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(rec.q, other.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.x, ref.x, atol=1e-12)
    np.testing.assert_allclose(rec.dx, ref.dx, atol=1e-10)


def test_state_data_mode_time_and_dt(laws):
    sim, rec = run("puma3", "counter", laws, t=0.1)
    assert "counter" in sim.compiled_laws
    S = sim._state_buf
    off = dict(zip(sk.STATE_FIELDS, sim.compiled_laws["counter"].off))
    assert S[off["data"]] == 50 and S[off["data"] + 2] == 0.002
    assert S[off["data"] + 1] == pytest.approx(49 * 0.002)
    np.testing.assert_allclose(rec.tau, sim.robot.gravity(rec.q), atol=1e-12)
    sim.set_mode("counter")                       # a new entry starts from zero data
    sim.run(0.01)
    assert sim._state_buf[off["data"]] == 5


@pytest.mark.parametrize("law,why", [("raises", "ValueError: boom"), ("short", "shape"),
                                      ("nan_after", "non-finite")])
def test_failing_compiled_law_reports_the_python_error_and_floats(law, why, laws):
    sim, rec = run("puma3", law, laws, t=0.2)
    assert law in sim.compiled_laws
    assert sim.mode == "float" and why in sim.events[-1][1]
    assert len(rec) == 100 and np.all(np.isfinite(rec.tau)) and rec.status == "law failed"
    k = [i for i in range(len(rec)) if rec.mode_name(i) == "float"][0]
    np.testing.assert_allclose(rec.tau[k:], sim.robot.gravity(rec.q[k:]), atol=1e-12)


def test_auto_falls_back_to_python_and_true_refuses(laws):
    sim = pumasim.Simulator("puma3")
    with pytest.warns(LawInPythonWarning, match="usesdict runs in Python"):
        sim.load_controller(laws)
    assert "usesdict" not in sim.compiled_laws and "proj2" in sim.compiled_laws
    with pytest.raises(ValueError, match="numba cannot compile usesdict"):
        pumasim.Simulator("puma3").load_controller(laws, compile=True)
    with pytest.raises(ValueError, match="compile must be"):
        pumasim.Simulator("puma3").load_controller(laws, compile="yes")


def test_the_loop_is_compiled_once_for_every_law(laws):
    run("puma3", "proj2", laws, t=0.01)
    run("puma3", "jmove", laws, (0.1, 0.2, 0.3), t=0.01)
    run("puma3", "jmove", None, (0.1, 0.2, 0.3), t=0.01)
    assert len(sk.run_ticks.signatures) == 1


def test_batch_of_a_compiled_law(laws):
    sim = pumasim.Simulator("puma3")
    q0 = proj1_goal(sim.robot)
    kp = np.array([[5000, 4500, 180], [2500, 2250, 90.0]])
    out = pumasim.simulate_batch("puma3", "proj2", duration=0.5, q0=q0, kp=kp,
                                 controller=laws)
    ref = pumasim.simulate_batch("puma3", "proj2", duration=0.5, q0=q0, kp=kp)
    np.testing.assert_allclose(out["q"], ref["q"], atol=1e-9)
    with pytest.raises(ValueError, match="numba cannot compile"):
        pumasim.simulate_batch("puma3", "usesdict", duration=0.1, controller=laws)


def test_a_diverged_batch_run_leaves_nan_not_garbage():
    out = pumasim.simulate_batch("puma3", "njmove", 0.3, 0.3, 0.3, duration=1.0,
                                 kp=[[400, 400, 400], [1e6, 1e6, 1e6]], kv=[[40] * 3, [0] * 3],
                                 torque_limits=False, friction=False, dq_bound=20, record_every=1)
    assert list(out["status"]) == [0, 1]
    k = out["ticks"][1]
    assert np.all(np.isnan(out["q"][1, k + 1:])) and np.all(np.isfinite(out["q"][1, :k]))
    assert np.all(np.isfinite(out["q"][0]))


def test_state_data_survives_chunk_boundaries(laws):
    """A run is computed in chunks of 4096 ticks: the law's data carries over."""
    sim, rec = run("puma3", "counter", laws, t=9.0)
    off = dict(zip(sk.STATE_FIELDS, sim.compiled_laws["counter"].off))
    assert len(rec) == 4500 and sim._state_buf[off["data"]] == 4500


def test_an_unchanged_file_is_compiled_once_a_process(laws, tmp_path):
    """Loading the same unchanged file again reuses what was compiled (or refused); a changed
    file is compiled again and runs its new law."""
    from pumasim import servostate
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.load_controller(laws)
    before = len(servostate._COMPILED)
    sim.load_controller(laws)              # again, unchanged: nothing compiled
    assert len(servostate._COMPILED) == before
    assert "proj2" in sim.compiled_laws and "usesdict" not in sim.compiled_laws
    p = tmp_path / "laws.py"
    p.write_text("def proj2(state):\n    return state.G\n")
    sim.load_controller(p)
    sim.reset(proj1_goal(sim.robot))
    sim.set_mode("proj2")
    rec = sim.run(0.02)
    np.testing.assert_allclose(rec.tau, sim.robot.gravity(rec.q), atol=1e-12)
    p.write_text("def proj2(state):\n    return state.G * 0.0 + 1.0\n")   # a new size
    sim.load_controller(p)
    sim.set_mode("proj2")
    np.testing.assert_allclose(sim.run(0.02).tau, 1.0)


def test_a_file_replaced_with_the_same_size_and_time_is_compiled_again(tmp_path):
    """A copy that keeps size and modification time (cp -p, tar, rsync -t) kept running
    the old compiled law, while compile=False ran the new code: the key is the content."""
    import os
    p = tmp_path / "laws.py"
    p.write_text("def proj2(state):\n    return state.G * 0.0 + 1.0\n")
    st = p.stat()
    sim = pumasim.Simulator("puma3", friction=False)
    sim.warn = False
    sim.load_controller(p, compile=True)
    sim.set_mode("proj2")
    np.testing.assert_allclose(sim.run(0.01).tau, 1.0)
    p.write_text("def proj2(state):\n    return state.G * 0.0 + 2.0\n")    # the same size
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert (p.stat().st_size, p.stat().st_mtime_ns) == (st.st_size, st.st_mtime_ns)
    sim.load_controller(p, compile=True)
    sim.set_mode("proj2")
    np.testing.assert_allclose(sim.run(0.01).tau, 2.0)


def test_a_law_file_imports_a_module_beside_it(tmp_path, monkeypatch):
    """`from mylib import pd` in a law file, mylib.py beside it: ModuleNotFoundError from
    the command line and from Python run elsewhere (the folder was not on sys.path)."""
    import sys
    from pumasim.cli import main
    sub = tmp_path / "student"
    sub.mkdir()
    (sub / "mylib_pd.py").write_text("def pd(state):\n    return state.G + 0.5\n")
    (sub / "laws.py").write_text("from mylib_pd import pd\n"
                                 "def proj2(state):\n    return pd(state)\n")
    monkeypatch.chdir(tmp_path)
    path0 = list(sys.path)
    sim = pumasim.Simulator("puma3", friction=False)
    sim.warn = False
    assert "proj2" in sim.load_controller("student/laws.py")
    assert sys.path == path0                    # (the folder is on it only for the import)
    sim.set_mode("proj2")
    rec = sim.run(0.01)
    np.testing.assert_allclose(rec.tau, sim.robot.gravity(rec.q) + 0.5, atol=1e-12)
    sys.modules.pop("mylib_pd", None)
    assert main(["run", "proj2", "--controller", "student/laws.py", "--duration", "0.01",
                 "--quiet"]) == 0


@pytest.mark.parametrize("compile_", [True, False])
def test_an_edited_module_beside_the_law_file_is_seen_when_loaded_again(tmp_path,
                                                                         compile_):
    """A law whose arithmetic is in mylib.py beside it: the student edits mylib.py (not the
    law file) and loads the file again; the new helper runs, compiled or in Python (it used
    to be the module imported the first time, and the compiled law cached for it)."""
    import sys
    name = f"edited_helper_{int(compile_)}"
    helper = tmp_path / f"{name}.py"
    law = tmp_path / "laws.py"
    law.write_text(f"from {name} import pd\n"
                   "def proj2(state):\n    return pd(state)\n")
    sim = pumasim.Simulator("puma3", friction=False)
    sim.warn = False
    for bias in (0.5, -1.25):
        helper.write_text(("from numba import njit\n@njit\n" if compile_ else "") +
                          f"def pd(state):\n    return state.G + {bias}\n")
        assert "proj2" in sim.load_controller(law, compile=compile_)
        assert ("proj2" in sim.compiled_laws) == compile_
        sim.set_mode("proj2")
        rec = sim.run(0.01)
        np.testing.assert_allclose(rec.tau, sim.robot.gravity(rec.q) + bias, atol=1e-12)
    sys.modules.pop(name, None)


def test_a_law_that_reads_only_a_gets_the_mass_matrix(tmp_path):
    """The compiled state computes A, B and Lambda/mu/p only when the file reads them: a file
    whose laws read A (and B, G) but no op-space quantity still gets the true A."""
    p = tmp_path / "only_a.py"
    p.write_text(LAWS.split("def track(state):")[0])       # proj2, jmove, jtrack: no Lambda
    assert "Lambda" not in p.read_text() and "state.A" in p.read_text()
    goal = (0.2, -0.3, 0.4)
    sim, rec = run("puma3", "jmove", p, goal)
    assert "jmove" in sim.compiled_laws
    _, ref = run("puma3", "jmove", None, goal)             # the built-in law (pinned)
    np.testing.assert_allclose(rec.tau, ref.tau, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(rec.q, ref.q, rtol=0, atol=1e-9)


def test_a_helper_from_another_file_gets_the_costly_members_it_reads(tmp_path):
    """Lambda, mu and p are computed only when the law's code reads them; a numba helper the
    law file reaches (imported by name, as a module's attribute, through a default argument)
    counts as the law's code (it used to be missed: the helper read zeros). The compiled law
    equals the built-in track law it restates."""
    (tmp_path / "mylib.py").write_text(
        "from numba import njit\n"
        "@njit\n"
        "def decoupled(s, F):\n"
        "    return s.J.T @ (s.Lambda @ F + s.mu + s.p)\n")
    goal = (0.5, 0.4, 0.2)
    _, ref = run("puma3", "track", None, goal)               # the built-in law
    body = "    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd) + " \
           "state.ddxd\n"
    for i, (head, call) in enumerate([
            ("from mylib import decoupled\n", "decoupled(state, F)"),      # by name
            ("import mylib\n", "mylib.decoupled(state, F)"),               # module attribute
            ("import mylib\n", "h(state, F)")]):                           # a default
        law = tmp_path / f"uselib{i}.py"
        sig = "state, h=mylib.decoupled" if call.startswith("h(") else "state"
        law.write_text("import sys, os\nsys.path.insert(0, os.path.dirname(__file__))\n" +
                       head + f"def track({sig}):\n" + body + f"    return {call}\n")
        sim, rec = run("puma3", "track", law, goal, compile=True)
        assert "track" in sim.compiled_laws and sim.compiled_laws["track"].need[2] == 1
        np.testing.assert_allclose(rec.tau, ref.tau, rtol=1e-9, atol=1e-9)
    assert np.abs(rec.tau).max() > 1.0


def test_a_member_read_through_getattr(tmp_path):
    """getattr(state, "G") in a compiled law reads the true G."""
    p = tmp_path / "getattr_law.py"
    p.write_text("def proj2(state):\n"
                 "    return getattr(state, 'G') * 1.0\n")
    sim = pumasim.Simulator("puma3")
    sim.load_controller(p, compile=True)
    assert "proj2" in sim.compiled_laws
    sim.reset(proj1_goal(sim.robot))
    sim.set_mode("proj2")
    rec = sim.run(0.02)
    np.testing.assert_allclose(rec.tau, sim.robot.gravity(rec.q), atol=1e-12)


def test_numba_helpers_and_classes_in_a_law_file_are_not_laws(tmp_path):
    """An @njit helper or a class defined in the law file is a helper: it is not taken for a
    law (numba was handed it as one and load_controller crashed with a TypeError), and the
    law that calls it compiles."""
    p = tmp_path / "withhelper.py"
    p.write_text("from numba import njit\n"
                 "@njit\n"
                 "def pd(s):\n"
                 "    return -s.kp * (s.x - s.xd) - s.kv * (s.dx - s.dxd)\n"
                 "class Gains:\n"
                 "    pass\n"
                 "def proj2(state):\n"
                 "    return state.J.T @ pd(state) + state.G\n")
    sim, rec = run("puma3", "proj2", p, compile=True)
    assert "pd" not in sim.user_laws and "Gains" not in sim.user_laws
    assert "proj2" in sim.compiled_laws
    _, ref = run("puma3", "proj2", None)
    np.testing.assert_allclose(rec.tau, ref.tau, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("body,why", [
    ("return s.G * s.q[100000000]", "index 100000000 is out of bounds"),   # was a segfault
    ("tau = s.G.copy()\n    tau[2] += 0.0 * s.q[3]\n    return tau",
     "index 3 is out of bounds"),                  # was a silent read of other memory
    ("for i in range(64, 4096):\n        s.data[i] = 1e308\n    return s.G",
     "compiled law raised")])                      # was a heap corruption (an abort)
def test_a_compiled_law_indexing_out_of_bounds_fails_cleanly(tmp_path, body, why):
    """Compiled laws are bounds-checked: an index past a member (or past the 64 floats of
    the compiled state's data) is the law's failure, reported, the arm floating, as in
    Python, instead of a crash of the interpreter or a silent wrong result."""
    f = tmp_path / "laws.py"
    f.write_text(f"def proj2(s):\n    {body}\n")
    sim = pumasim.Simulator("puma3")
    sim.load_controller(f, compile=True)
    assert "proj2" in sim.compiled_laws
    sim.set_mode("proj2")
    rec = sim.run(0.1)
    assert rec.status == "law failed" and sim.mode == "float"
    assert why in sim.events[-1][1]
    np.testing.assert_allclose(rec.tau, sim.robot.gravity(rec.q), atol=1e-12)


def test_a_law_numba_cannot_read_runs_in_python_and_a_refusal_changes_nothing(tmp_path):
    """A law with an import inside (bytecode numba refuses outright) runs in Python with a
    warning; with compile=True the refusal leaves the simulator as it was: no law and no
    init hook of the file registered. A folder or a file that is not .py is refused."""
    f = tmp_path / "laws.py"
    f.write_text("def init_proj2(s):\n    raise RuntimeError('init ran')\n"
                 "def proj2(s):\n    import math\n    return s.G * math.cos(0.0)\n")
    sim = pumasim.Simulator("puma3")
    with pytest.raises(ValueError, match="numba cannot compile proj2"):
        sim.load_controller(f, compile=True)
    assert sim.user_inits == {} and "proj2" not in sim.user_laws
    sim.set_mode("proj2")                                  # the built-in one, no init hook
    with pytest.warns(LawInPythonWarning, match="proj2 runs in Python"):
        sim.load_controller(f)
    assert "proj2" in sim.user_laws and "proj2" not in sim.compiled_laws
    for bad in (tmp_path, tmp_path / "laws.txt"):
        (tmp_path / "laws.txt").write_text("def proj2(s):\n    return s.G\n")
        with pytest.raises(ValueError, match="not a Python file"):
            pumasim.Simulator("puma3").load_controller(bad)


def test_a_laws_own_njit_helper_is_bounds_checked_too(tmp_path):
    """A law's @njit helper compiles inside the law's compile, bounds-checked as the law:
    one that wrote past state.data segfaulted the process."""
    from helpers import law_sim
    sim = law_sim(tmp_path, "from numba import njit\n@njit\n"
                  "def poke(d, i):\n    d[i] = 1.0\n    return d[0]\n"
                  "def proj2(s):\n    poke(s.data, 50000000)\n    return s.G\n", "proj2")
    rec = sim.run(0.05)
    assert rec.status == "law failed" and sim.mode == "float"
    np.testing.assert_allclose(rec.tau, sim.robot.gravity(rec.q), atol=1e-12)


def test_why_a_law_runs_in_python_is_said_in_a_laws_terms(tmp_path):
    """numba's reason was the first line of its message: a 1 kB CompiledState signature,
    "Unknown attribute 'shape' of type none", a getitem listing for the shipped example.
    The usual cases are said in a law's terms, with the file and line."""
    p = tmp_path / "laws.py"
    p.write_text("def proj2(state):\n"
                 "    k = state.data['gain']\n"
                 "    return state.G * k\n")
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.load_controller(p)
    why = dict(m.split(": ", 1) for _, m in sim.events)
    assert why["law proj2 runs in Python"].startswith(
        "numba cannot compile proj2: state.data is a dict only in Python: compiled, it is 64 "
        "floats"), why
    assert why["law proj2 runs in Python"].endswith("[laws.py, line 2]")
    assert all(len(m) < 600 and "CompiledState(" not in m for _, m in sim.events)


INIT_LAWS = '''
import numpy as np

def init_hold0(state):
    for i in range(3):
        state.data[i] = state.q[i] + 0.1 * state.kp[0] / 400.0
    state.data["label"] = 1.0

def hold0(state):
    qd = np.zeros(3)
    for i in range(3):
        qd[i] = state.data[i]
    return state.G - 200.0 * (state.q - qd) - 20.0 * state.dq
'''


def test_what_init_writes_in_data_reaches_the_compiled_law(tmp_path):
    """init_<mode> runs in Python on the data dict; a compiled law started from 64 zeros,
    so init_hold0's hold point was lost and the arm went to q = 0, where the same file run
    in Python holds it (helper-37). Now the numbers init writes at data[0] .. data[63] are
    the compiled law's first data; a key it cannot read is reported by name."""
    f = tmp_path / "init_laws.py"
    f.write_text(INIT_LAWS)
    q = {}
    for how in (True, False):
        sim = pumasim.Simulator("puma3", friction=False)
        sim.warn = False
        sim.q = [0.2, 0.7, -0.9]
        sim.load_controller(f, compile=how)
        assert ("hold0" in sim.compiled_laws) == how
        sim.set_mode("hold0")
        sim.run(3.0)
        q[how] = sim.q
        said = [m for _, m in sim.events if "init_hold0 wrote" in m]
        assert len(said) == how and (not how or "data['label'] = 1.0, which the compiled "
                                     "law hold0 does not see" in said[0])
    np.testing.assert_allclose(q[True], [0.3, 0.8, -0.8], atol=1e-3)
    np.testing.assert_allclose(q[True], q[False], atol=1e-12)
    # a batch runs each run's init (here: per-run gains): its own first data
    kp = np.array([[400.0] * 3, [800.0] * 3])
    out = pumasim.simulate_batch("puma3", "hold0", q0=[0.2, 0.7, -0.9], kp=kp, duration=3.0,
                                 friction=False, controller=f)
    np.testing.assert_allclose(out["q"][0, -1], [0.3, 0.8, -0.8], atol=5e-3)
    np.testing.assert_allclose(out["q"][1, -1], [0.4, 0.9, -0.7], atol=5e-3)


def test_a_failed_compiled_law_is_run_again_in_python_with_its_own_data(tmp_path):
    """The Python re-run that names a compiled law's failure got an empty dict as data, so
    a law counting in data[0] was reported as "KeyError: 0", not the real cause (its
    data[64], past the compiled 64 floats). It now gets the compiled data, as a dict."""
    from helpers import law_sim
    sim = law_sim(tmp_path, "def mypd(state):\n    state.data[0] += 1.0\n"
                            "    if state.data[0] > 100:\n        state.data[64] = 1.0\n"
                            "    return state.G - 50.0 * state.q - 10.0 * state.dq\n", "mypd")
    sim.warn = False
    assert "mypd" in sim.compiled_laws
    assert sim.run(1.0).status == "law failed"
    msg = [m for _, m in sim.events if "failed at tick" in m][0]
    assert "at tick 100" in msg and "KeyError" not in msg
    assert "that the same law in Python does not (compiled, state.data is 64 floats" in msg


def test_a_batch_takes_one_gain_for_every_axis_and_says_why_a_user_mode_takes_one_q0(laws):
    """kp=100 (or np.float64(100)) was refused by simulate_batch with "must be real numbers,
    got array(100, dtype=object)", where set_mode, --kp and the prompt take one value for
    every axis; a kp of three dimensions said "takes 1 or 3 values, got 12"; per-run q0 of a
    user mode was refused as a mode that "plans from the initial state" (helper-37)."""
    one = pumasim.simulate_batch("puma3", "njmove", 0.5, 0.5, 0.5, kp=100, kv=np.float64(20),
                                 duration=0.2)
    three = pumasim.simulate_batch("puma3", "njmove", 0.5, 0.5, 0.5, kp=[100] * 3,
                                   kv=[20] * 3, duration=0.2)
    np.testing.assert_array_equal(one["q"], three["q"])
    with pytest.raises(pumasim.InputError, match=r"kp must have shape \(3,\) or \(2, 3\) "
                                                 r"\(one row a run\), got shape \(2, 2, 3\)"):
        pumasim.simulate_batch("puma3", "njmove", 0.5, 0.5, 0.5, kp=np.ones((2, 2, 3)),
                               kv=np.ones((2, 3)))
    with pytest.raises(pumasim.InputError, match=r"mode counter \(a law of your own\) has its "
                                                 r"setpoints qd, xd from the state it starts"):
        pumasim.simulate_batch("puma3", "counter", q0=np.zeros((2, 3)), controller=laws)


def test_a_second_law_file_replaces_a_law_with_its_init_and_lists_its_own(tmp_path):
    """Loading B after A kept A's init_hold0 for B's hold0 (it ran before B's law) and
    listed it as loaded from B (helper-37). A law replaced takes its init with it, unless
    the new file has its own; the names returned are the file's."""
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text(INIT_LAWS + "\ndef other(state):\n    return state.G\n"
                 "def init_other(state):\n    pass\n")
    b.write_text("def hold0(state):\n    return state.G\n")
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    assert sim.load_controller(a) == ["hold0", "other", "init_hold0", "init_other"]
    assert sim.load_controller(b) == ["hold0"]
    assert "hold0" not in sim.user_inits and "other" in sim.user_laws
    assert "other" in sim.user_inits
    sim.set_mode("hold0")
    assert not any("init_hold0" in m for _, m in sim.events)


def test_a_plain_python_helper_is_named_with_what_to_do(tmp_path):
    """A law calling a plain (undecorated) helper ran in Python "because _pd ... is a
    Python object, or a module other than numpy and math" (helper-37): the message says it
    is a plain function and that @njit makes it compile; with it, it compiles."""
    f = tmp_path / "laws_h.py"
    body = ("def _pd(q, dq, G):\n    return G - 50.0 * q - 10.0 * dq\n"
            "def mypd(state):\n    return _pd(state.q, state.dq, state.G)\n")
    f.write_text(body)
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.load_controller(f)
    assert "mypd" not in sim.compiled_laws
    assert any("it calls _pd, a plain Python function: a compiled law calls only numba "
               "functions, so decorate _pd with @numba.njit" in m for _, m in sim.events)
    g = tmp_path / "laws_j.py"
    g.write_text("from numba import njit\n" + body.replace("def _pd", "@njit\ndef _pd"))
    sim.load_controller(g)
    assert "mypd" in sim.compiled_laws


STORE_Q_LAWS = '''
def init_proj2(state):
    for i in range(3):
        state.data[i] = state.q[i] + 0.1 * state.kp[0] / 400.0 + 0.1 * state.dq[0]
    state.data[5] = state.data.get(5, 0.0) + 1.0

def proj2(state):
    qd = state.q.copy()
    for i in range(3):
        qd[i] = state.data[i]
    return state.G - 200.0 * (state.q - qd) - 20.0 * state.dq - (state.data[5] - 1.0)
'''


def test_each_entry_and_each_batch_run_gets_its_own_init(tmp_path):
    """helper-38: (1) a compiled law entered again at the same time (after reset to t = 0)
    kept the first entry's state, its init ignored; in a batch (2) each run's init saw run
    0's q, (3) with one run the init ignored the batch's kp and dq0, (4) the runs' inits
    shared one data dict, so identical runs ended apart. Each entry and each run now gets
    its own init, with its own start, gains and data."""
    f = tmp_path / "store_q.py"
    f.write_text(STORE_Q_LAWS)
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False)
    sim.warn = False
    sim.load_controller(f)
    sim.gains["proj2"] = (400.0, 40.0)
    assert "proj2" in sim.compiled_laws
    for q0 in ([0.2, 0.7, -0.9], [-0.5, 0.2, 0.3]):
        sim.reset(q0)
        sim.set_mode("proj2")
        sim.run(3.0)
        np.testing.assert_allclose(sim.q, np.array(q0) + 0.1, atol=5e-3)
    kw = dict(duration=3.0, friction=False, torque_limits=False, controller=f)
    Q0 = np.array([[0.2, 0.7, -0.9], [-0.5, 0.2, 0.3], [-0.5, 0.2, 0.3]])
    out = pumasim.simulate_batch("puma3", "proj2", q0=Q0, kp=[400.0] * 3, **kw)
    np.testing.assert_allclose(out["q"][:, -1], Q0 + 0.1, atol=5e-3)
    np.testing.assert_array_equal(out["q"][1], out["q"][2])       # (independent runs)
    one = pumasim.simulate_batch("puma3", "proj2", q0=Q0[0], kp=[800.0] * 3,
                                 dq0=[0.5, 0, 0], **kw)
    two = pumasim.simulate_batch("puma3", "proj2", q0=Q0[0], kp=[[800.0] * 3] * 2,
                                 dq0=[0.5, 0, 0], **kw)
    np.testing.assert_allclose(one["q"][0, -1], Q0[0] + 0.2 + 0.05, atol=5e-3)
    np.testing.assert_array_equal(one["q"][0], two["q"][1])


def test_law_files_of_two_folders_each_get_their_own_helper_module(tmp_path):
    """A helper module imported by a law file stayed in sys.modules for a file of another
    folder with a module of that name (and on a Dask worker, whose folder changes with the
    content: an edited mylib.py was not seen, helper-38). Each load imports them afresh."""
    out = {}
    for name, k in (("a", 10.0), ("b", 30.0)):
        d = tmp_path / name
        d.mkdir()
        (d / "mylib.py").write_text(f"from numba import njit\nK = {k}\n"
                                    f"@njit\ndef pd(q, dq, G):\n    return G - K * q\n")
        (d / "laws.py").write_text("from mylib import pd\ndef mypd(state):\n"
                                   "    return pd(state.q, state.dq, state.G)\n")
        sim = pumasim.Simulator("puma3")
        sim.load_controller(d / "laws.py")
        sim.reset([0.3, 0.2, 0.1])
        sim.set_mode("mypd")
        out[name] = sim.step().tau[0] - pumasim.robot("puma3").gravity([0.3, 0.2, 0.1])
    np.testing.assert_allclose(out["a"], -10.0 * np.array([0.3, 0.2, 0.1]), atol=1e-9)
    np.testing.assert_allclose(out["b"], -30.0 * np.array([0.3, 0.2, 0.1]), atol=1e-9)



def test_what_init_writes_by_update_reaches_the_compiled_law_and_bad_values_are_said(tmp_path):
    """data.update({...}) in init counts as written; data[64] (past the 64 floats) and a NaN
    are reported, not taken; the data dict pickles as itself (mutation survivors)."""
    import pickle
    from pumasim.sim import LawData
    f = tmp_path / "upd.py"
    f.write_text("def init_hold0(state):\n"
                 "    state.data.update({0: 0.3, 1: 0.8, 2: -0.8})\n"
                 "    state.data[64] = 1.0\n    state.data[3] = float('nan')\n"
                 "def hold0(state):\n    qd = state.q.copy()\n    for i in range(3):\n"
                 "        qd[i] = state.data[i]\n"
                 "    return state.G - 200.0 * (state.q - qd) - 20.0 * state.dq\n")
    sim = pumasim.Simulator("puma3", friction=False)
    sim.warn = False
    sim.load_controller(f)
    assert "hold0" in sim.compiled_laws
    sim.set_mode("hold0")
    sim.run(3.0)
    np.testing.assert_allclose(sim.q, [0.3, 0.8, -0.8], atol=5e-3)
    said = [m for _, m in sim.events if "init_hold0 wrote" in m][0]
    assert "data[3] = nan" in said and "data[64] = 1.0" in said
    d = LawData({1: 2.0})
    back = pickle.loads(pickle.dumps(d))
    assert type(back) is LawData and back == d and back.written == {1}
