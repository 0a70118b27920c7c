"""The simulator: physics invariants, modes, stiction, user controllers, recordings, batch."""
import math

import numpy as np
import pytest

import pumasim
from pumasim.sim import MODES, proj1_goal


def test_energy_conserved_without_control_and_friction():
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False)
    r = sim.robot
    sim.reset(q=[0.3, -0.5, 0.4], dq=[0.5, -0.3, 1.0])
    sim.set_mode("nocontrol")
    rec = sim.run(10.0)
    ke, pe = r.energy(rec.q, rec.dq)
    E = ke + pe
    assert np.abs(E - E[0]).max() < 1e-6 * max(1, abs(E[0]))


def test_float_kinetic_energy_drift_is_first_order_in_dt():
    """float holds tau = G(q_k) over each tick while gravity changes along the motion: the
    kinetic energy (conserved by the continuous law) drifts by O(dt)."""
    drift = {}
    for dt in (0.002, 0.001):
        sim = pumasim.Simulator("puma3", dt=dt, friction=False, torque_limits=False)
        sim.reset(q=[0.2, 0.3, -0.2], dq=[0.4, -0.4, 0.8])
        sim.set_mode("float")
        rec = sim.run(10.0)
        ke, _ = sim.robot.energy(rec.q, rec.dq)
        drift[dt] = abs(ke[-1] - ke[0]) / ke[0]
    assert drift[0.002] < 0.1
    assert 1.6 < drift[0.002] / drift[0.001] < 2.4


def test_passive_swing_matches_reference_integration():
    from scipy.integrate import solve_ivp
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False)
    q0 = np.array([0.4, -0.6, 0.3])
    sim.reset(q=q0)
    sim.set_mode("nocontrol")
    rec = sim.run(2.0)
    r = sim.robot

    def f(t, y):
        return np.r_[y[3:], r.forward_dynamics(y[:3], y[3:], np.zeros(3))]
    sol = solve_ivp(f, (0, 2.0), np.r_[q0, 0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sim.q, sol.y[:3, -1], atol=1e-6)


def test_njmove_10_degrees_like_the_original():
    sim = pumasim.Simulator("puma3")          # kp 400, kv 40, friction and torque limits on
    goal = np.radians([10, 10, 10])
    sim.set_mode("njmove", *goal)
    rec = sim.run(4.0)
    assert rec.tau[0, 2] == pytest.approx(20.1)        # joint 3 saturates at first
    assert np.abs(rec.tau[:, 2]).max() == pytest.approx(20.1)
    err = np.abs(rec.q[-1] - goal)
    assert err.max() < 5e-3 and err.max() > 0          # rests a few mrad off, with stiction
    np.testing.assert_array_equal(rec.dq[-1], 0.0)     # stuck by static friction


@pytest.mark.parametrize("robot", ["puma3", "puma560"])
@pytest.mark.parametrize("friction", [True, False])
@pytest.mark.parametrize("mode", ["njmove", "jmove", "njgoto", "jgoto", "njtrack", "jtrack"])
def test_joint_modes_reach_goal(robot, friction, mode):
    sim = pumasim.Simulator(robot, friction=friction)
    n = sim.robot.dof
    goal = np.linspace(0.1, 0.3, n)
    sim.set_mode(mode, *goal)
    sim.run(6.0)
    tol = 0.03 if friction else 2e-3
    assert np.abs(sim.q - goal).max() < tol, (sim.q, goal)


@pytest.mark.parametrize("robot", ["puma3", "puma560"])
@pytest.mark.parametrize("mode", ["ngoto", "goto", "ntrack", "track", "xtrack", "nxtrack"])
def test_op_modes_reach_goal(robot, mode):
    sim = pumasim.Simulator(robot, friction=False)
    r = sim.robot
    q_start = np.full(r.dof, 0.2)
    q_goal = q_start + 0.15
    sim.reset(q_start)
    xg = r.x(q_goal)
    sim.set_mode(mode, *xg)
    sim.run(8.0)
    e = np.empty(r.m_task)
    pumasim._simkernels.task_error(r._K, r.x(sim.q), xg, e)
    assert np.abs(e).max() < 5e-3, (mode, e)


def test_hold_modes_keep_position():
    sim = pumasim.Simulator("puma3", friction=False)
    sim.reset([0.2, 0.3, -0.4])
    for mode, tol in (("jhold", 1e-3), ("hold", 2e-3), ("nhold", 5e-3)):
        sim.reset([0.2, 0.3, -0.4])
        x0 = sim.x
        sim.set_mode(mode)
        sim.run(2.0)
        assert np.abs(sim.x - x0).max() < tol, mode


def test_goto_near_singularity_stays_bounded():
    sim = pumasim.Simulator("rrr", friction=False)
    sim.reset([-math.pi / 2, math.pi / 2 - 0.01, 0.1])   # nearly stretched: singular
    sim.set_mode("goto", 0.1, 0.7, 0.0)
    rec = sim.run(3.0)
    assert np.all(np.isfinite(rec.tau)) and np.abs(rec.dq).max() < 20


def test_proj1_reaches_circle_start_and_floats():
    sim = pumasim.Simulator("puma3")
    sim.set_mode("proj1")
    tf = sim._plan.info["tf"]
    rec = sim.run(tf + 1.0)
    np.testing.assert_allclose(rec.x[np.searchsorted(rec.t, tf), :2], [0.8, 0.35], atol=5e-3)
    after = rec.t > tf + 0.01
    np.testing.assert_allclose(rec.tau[after], sim.robot.gravity(rec.q[after]), atol=1e-9)
    # the course's rounded goal is this branch
    np.testing.assert_allclose(proj1_goal(sim.robot), [0.096, 0.967, -1.061], atol=0.02)


def test_proj2_tracks_and_lower_kp_is_worse():
    sim = pumasim.Simulator("puma3")
    sim.reset(proj1_goal(sim.robot))
    B = pumasim.simulate_batch("puma3", "proj2", duration=5.0, q0=sim.q,
                               kp=[[5000, 4500, 180], [500, 450, 18]], kv=[150, 40, 11],
                               record_every=1)
    sel = B["t"] >= 1.0
    err = np.linalg.norm((B["x"] - B["xd"])[:, sel, :2], axis=-1).max(1)
    assert err[0] < 0.03
    assert err[1] > 3 * err[0]
    # the batch and the single run are the same code and agree
    sim.set_mode("proj2")
    rec = sim.run(5.0)
    np.testing.assert_allclose(rec.q, B["q"][0], atol=1e-12)


def test_batch_gain_sweep_shapes():
    B = pumasim.simulate_batch("puma3", "njmove", 0.1, 0.1, 0.1, duration=1.0,
                               kp=np.linspace(100, 800, 8)[:, None] * np.ones(3), record_every=10)
    assert B["q"].shape == (8, 50, 3) and np.all(B["status"] == 0)
    e = np.abs(B["q"][:, -1] - 0.1).max(1)
    assert e[-1] < e[0]


def test_sim_gains_refuses_a_bad_pair_as_it_is_set():
    """sim.gains was a plain dict: (-1, 2) or NaN went in, set_mode switched to the mode,
    and only run refused it, the mode already changed (helper-36). Now a pair is checked as
    it is set, naming the mode and the rule, and nothing changes; set_mode checks the pair
    it will use (an array edited in place) before it switches; ``sim.gains = {...}`` sets
    those modes over the defaults."""
    sim = pumasim.Simulator("puma3")
    before = {m: (kp.copy(), kv.copy()) for m, (kp, kv) in sim.gains.items()}
    for bad, msg in (((-1, 2), r"kp of njmove must be finite and in \[0, 1e\+09\], got "
                                r"\[-1\.0\]"),
                     ((1, float("nan")), r"kv of njmove must be finite"),
                     ((1,), r"sim.gains\['njmove'\] must be a pair \(kp, kv\), got \(1,\)"),
                     (([1, 2], 3), r"kp of njmove takes 1 or 3 values, got 2")):
        with pytest.raises(pumasim.InputError, match=msg):
            sim.gains["njmove"] = bad
    with pytest.raises(pumasim.InputError, match="kp of float"):
        sim.gains.update({"njmove": (1, 2), "float": (-1, 0)})      # (whole or nothing)
    with pytest.raises(pumasim.InputError, match="mode names as keys"):
        sim.gains[3] = (1, 2)
    assert sim.gains.keys() == before.keys()
    for m, (kp, kv) in before.items():
        np.testing.assert_array_equal(sim.gains[m][0], kp)
        np.testing.assert_array_equal(sim.gains[m][1], kv)
    sim.gains["njmove"] = (100, [20, 30, 40])
    np.testing.assert_array_equal(sim.gains["njmove"][0], [100.0] * 3)
    sim.gains["njmove"][0][1] = np.nan                  # (an array edited in place)
    with pytest.raises(pumasim.InputError, match=r"kp of njmove must be finite"):
        sim.set_mode("njmove", 0.1, 0.2, 0.3)
    assert sim.mode == "float"
    sim.gains = {"njmove": (50, 5)}
    assert sim.gains.keys() == before.keys()
    np.testing.assert_array_equal(sim.gains["proj2"][0], before["proj2"][0])
    sim.set_mode("njmove", 0.1, 0.2, 0.3)
    assert sim.run(0.1).status == "ok"


def test_a_batch_s_time_axis_does_not_depend_on_its_first_run():
    """t is the recording's time axis: it was the first run's own t, NaN after that run
    stopped, so a sweep whose first gains diverged had no time axis for the others."""
    B = pumasim.simulate_batch("puma3", "proj2", duration=1.0, kp=[[4e8] * 3, [400] * 3],
                               kv=[[0] * 3, [40] * 3], torque_limits=False)
    assert list(B["status"]) == [1, 0] and B["ticks"][0] < 10
    np.testing.assert_array_equal(B["t"], 0.002 * np.arange(0, 500, 5))
    assert np.isnan(B["q"][0, -1]).all() and np.isfinite(B["q"][1]).all()


def test_divergence_stops_cleanly_and_keeps_recording(tmp_path):
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False, dq_bound=50)
    sim.set_mode("njmove", 0.5, 0.5, 0.5, kp=[1e7] * 3, kv=[0, 0, 0])
    out = tmp_path / "div.npz"
    with pytest.raises(pumasim.SimulationError, match=r"diverged at tick \d+ .* mode njmove") as ei:
        sim.run(2.0, out=out)
    rec = ei.value.recording
    assert len(rec) > 0 and np.all(np.isfinite(rec.q))
    assert pumasim.load_recording(out).status == "diverged"
    assert sim.mode == "float"


@pytest.mark.parametrize("every", [1, 3])
def test_a_diverging_python_law_records_as_its_compiled_twin(tmp_path, every):
    """The rows kept when a law's run diverges follow record_every in Python as compiled
    (the Python path kept every tick of the last chunk: 7 rows for 3 at every = 3)."""
    f = tmp_path / "laws.py"
    f.write_text("def jhold(s):\n    return s.G * (1e12 if s.t > 0.0101 else 1.0)\n")
    recs = []
    for comp in (True, False):
        sim = pumasim.Simulator("puma3", record_every=every, torque_limits=False)
        sim.warn = False
        sim.load_controller(f, compile=comp)
        sim.set_mode("jhold")
        with pytest.raises(pumasim.SimulationError, match="diverged") as ei:
            sim.run(0.1)
        recs.append(ei.value.recording)
    a, b = recs
    assert len(a) == len(b) == (7 if every == 1 else 3)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)


def test_user_controller_and_failure(tmp_path):
    f = tmp_path / "laws.py"
    f.write_text(
        "import numpy as np\n"
        "def proj2(state):\n"
        "    e = state.x - state.xd\n"
        "    F = -state.kp * e - state.kv * (state.dx - state.dxd)\n"
        "    return state.J.T @ F + state.G\n"
        "def init_mypd(state):\n"
        "    state.data['q0'] = state.q.copy()\n"
        "def mypd(state):\n"
        "    return -100 * (state.q - state.data['q0'] - 0.1) - 10 * state.dq + state.G\n"
        "def broken(state):\n"
        "    raise RuntimeError('boom')\n"
        "def wrongshape(state):\n"
        "    return np.zeros(2)\n")
    sim = pumasim.Simulator("puma3")
    sim.reset(proj1_goal(sim.robot))
    names = sim.load_controller(f)
    assert "proj2" in names and "mypd" in sim.modes
    sim.set_mode("proj2")
    rec_user = sim.run(2.0)
    sim2 = pumasim.Simulator("puma3")
    sim2.reset(proj1_goal(sim2.robot))
    sim2.set_mode("proj2")
    rec_builtin = sim2.run(2.0)
    np.testing.assert_allclose(rec_user.q, rec_builtin.q, atol=1e-9)
    sim.set_mode("mypd")
    q0 = sim.q.copy()
    sim.run(3.0)
    assert np.abs(sim.q - q0 - 0.1).max() < 0.05
    for bad, msg in (("broken", "RuntimeError: boom"), ("wrongshape", r"shape \(2,\)")):
        sim.set_mode(bad)
        with pytest.warns(RuntimeWarning, match=msg):
            rec = sim.run(0.5)
        assert sim.mode == "float" and len(rec) > 0
        assert "mode " + bad in sim.events[-1][1]


@pytest.mark.parametrize("ext", [".csv", ".npz", ".mat", ".txt"])
def test_recording_round_trip(tmp_path, ext):
    sim = pumasim.Simulator("puma3")
    sim.set_mode("njmove", 0.1, 0.2, 0.3)
    rec = sim.run(0.5)
    p = rec.save(tmp_path / f"r{ext}")
    back = pumasim.load_recording(p)
    tol = 1e-6 if ext == ".txt" else 1e-9
    for a in ("t", "q", "dq", "tau", "qd", "x", "dx", "xd"):
        np.testing.assert_allclose(getattr(back, a), getattr(rec, a), atol=tol, rtol=tol)
    if ext == ".txt":
        assert len(open(p).readline().split("\t")) == 23      # 22 columns + trailing tab
    else:
        assert back.mode_name(0) == "njmove"


def test_reads_original_gather_file():
    import pathlib
    rec = pumasim.load_recording(pathlib.Path(__file__).with_name("gather_sample.txt"))
    assert rec.q.shape == (300, 3) and rec.robot == "puma3"
    assert np.median(np.diff(rec.t)) == pytest.approx(0.002014, abs=1e-5)


def test_every_mode_runs():
    sim = pumasim.Simulator("puma3")
    sim.obstacles.append(((0.5, 0.0, 0.5), 0.05))
    sim.line = ((0.5, 0.15, 0.3), (0.0, 0.0, 1.0))
    for mode in MODES:
        sim.reset([0.1, 0.2, -0.3])
        goal = []
        if mode in ("njmove", "jmove", "njgoto", "jgoto", "njtrack", "jtrack"):
            goal = [0.2, 0.3, -0.2]
        elif mode in ("ngoto", "goto", "ntrack", "track", "pfmove", "nxtrack", "xtrack"):
            goal = list(sim.robot.x([0.2, 0.3, -0.2]))
        sim.set_mode(mode, *goal)
        rec = sim.run(0.3)
        assert np.all(np.isfinite(rec.q)), mode


def test_bad_input_is_clear():
    sim = pumasim.Simulator("puma3")
    with pytest.raises(pumasim.InputError, match="unknown mode 'fly'"):
        sim.set_mode("fly")
    with pytest.raises(pumasim.InputError, match="takes 3 goal values, got 2"):
        sim.set_mode("njmove", 1, 2)
    with pytest.raises(pumasim.InputError, match=r"dt must be .* \[1e-5, 0.1\] s, got 1.0"):
        pumasim.Simulator("puma3", dt=1.0)
    with pytest.raises(pumasim.InputError, match="proj2 is the course's planar circle"):
        pumasim.Simulator("puma560").set_mode("proj2")


def test_python_law_state_members_read_by_name_or_by_getattr_agree(tmp_path):
    """A Python law's state: members the law names are views of the tick's compiled state,
    members it reads by getattr are computed on demand; both equal the Robot's own values.
    The limits it sees are read-only: a law cannot change the settings through them."""
    f = tmp_path / "laws.py"
    f.write_text(
        "import numpy as np\n"
        "SEEN = []\n"
        "def njhold(s):\n"
        "    SEEN.append({n: np.array(getattr(s, n)) for n in\n"
        "                 ('q', 'dq', 'x', 'Jx', 'J', 'dx', 'A', 'B', 'G', 'Lambda', 'mu')})\n"
        "    SEEN[-1]['named'] = (np.array(s.x), np.array(s.G), np.array(s.J))\n"
        "    return s.G\n"
        "def jhold(s):\n"
        "    s.qmin[0] = 5.0\n"
        "    return s.G\n")
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.load_controller(f, compile=False)
    sim.reset(q=[0.2, 0.7, -0.4], dq=[0.3, -0.2, 0.5])
    sim.set_mode("njhold")
    sim.run_ticks(3)
    mod = sim.user_laws["njhold"].__globals__
    r = sim.robot
    for seen in mod["SEEN"]:
        q, dq = seen["q"], seen["dq"]
        x, Jx = r.x_and_jacobian(q)
        want = {"x": x, "Jx": Jx, "J": r.task_jacobian(q), "dx": Jx @ dq,
                "A": r.mass_matrix(q), "B": r.bias(q, dq), "G": r.gravity(q),
                "Lambda": r.opspace(q, dq)[0], "mu": r.opspace(q, dq)[1]}
        for k, v in want.items():
            np.testing.assert_allclose(seen[k], v, rtol=1e-12, atol=1e-12, err_msg=k)
        for got, k in zip(seen["named"], ("x", "G", "J")):
            np.testing.assert_allclose(got, want[k], rtol=1e-12, atol=1e-12, err_msg=k)
    qmin = sim.q_min.copy()
    sim.set_mode("jhold")
    sim.run_ticks(2)
    assert sim.mode == "float"                   # the law failed: read-only
    assert any("read-only" in m for _, m in sim.events)
    np.testing.assert_array_equal(sim.q_min, qmin)


def test_the_progress_bar_restarts_its_clock_after_the_loop_compiles(monkeypatch):
    """A run's progress bar does not count the first compile (or cache load) of the loop
    into its rate: the chunk that compiled restarts the bar's clock, and the count ends at
    the run's ticks."""
    import tqdm.auto
    from pumasim import servostate
    calls = []

    class Bar:
        def __init__(self, total, **kw):
            self.total, self.n = total, 0

        def update(self, k):
            self.n += k
            calls.append(("update", self.n))

        def reset(self, total):
            self.n = 0
            calls.append(("reset", total))

        def close(self):
            calls.append(("close", self.n))
    monkeypatch.setattr(tqdm.auto, "tqdm", Bar)
    sim = pumasim.Simulator("puma3")
    sim.set_mode("float")
    sim.run(0.01)                               # the loop is ready in this process
    monkeypatch.setattr(servostate, "_ENTRIES", {})   # as if it had not been called yet
    sim.run(20.0, progress=True, keep=False)   # 10000 ticks: 3 chunks
    assert calls[0] == ("reset", 10000) and calls[1] == ("update", 4096)
    assert [c[0] for c in calls[2:]] == ["update", "update", "close"]
    assert calls[-1] == ("close", 10000)


@pytest.mark.parametrize("compile", ["auto", False])
@pytest.mark.parametrize("law", ["def float(state):\n    raise ValueError('x')\n",
                                 "def init_float(state):\n    raise ValueError('x')\n"])
def test_a_failing_float_law_of_the_users_falls_back_to_pumasims_own(tmp_path, law, compile):
    """A failing law switches to float; a float law of the user's own that fails (or its
    init) switched to itself again, until RecursionError, and reset() could never succeed.
    It is unloaded, and pumasim's own float (tau = G) holds the arm."""
    f = tmp_path / "laws.py"
    f.write_text(law)
    sim = pumasim.Simulator("puma3", friction=False)
    sim.warn = False
    sim.load_controller(f, compile=compile)
    sim.reset(q=[0.3, -0.2, 0.1])                   # (enters float: its init runs)
    rec = sim.run(0.02)
    assert sim.mode == "float" and "float" not in sim.user_laws | sim.user_inits
    assert "switching to pumasim's own float" in sim.events[-1][1]
    np.testing.assert_allclose(rec.tau[-1], sim.robot.gravity(rec.q[-1]), atol=1e-9)
    sim.reset()
    assert len(sim.run(0.01)) == 5


def test_a_batch_of_a_robot_in_euler_angles_returns_x_in_euler_angles():
    """simulate_batch took the goal in the robot's orientation but returned the loop's
    quaternion x, dx, xd (7 columns for 6 names); a Simulator returns 6. Each run now
    equals the Simulator's recording."""
    re = pumasim.robot("puma560", orientation="euler_zyx")
    xe = re.x(np.full(6, 0.3))
    Q0 = [np.zeros(6), np.full(6, 0.1)]
    out = pumasim.simulate_batch(re, "goto", *xe, duration=0.02, record_every=1, q0=Q0)
    assert out["x"].shape == out["dx"].shape == out["xd"].shape == (2, 10, 6)
    for k, q0 in enumerate(Q0):
        sim = pumasim.Simulator(re)
        sim.reset(q0)
        sim.set_mode("goto", *xe)
        rec = sim.run(0.02)
        for f in ("q", "x", "dx", "xd"):
            np.testing.assert_array_equal(getattr(rec, f), out[f][k])
    np.testing.assert_allclose(out["xd"][0, 0], xe, atol=1e-12)


def test_track_takes_a_duration_and_modes_refuse_what_they_would_ignore():
    """set_mode(track, ..., duration=7) planned 1.33 s (the limits' time) and jtrack took
    elbow="sideways" without a word: track and ntrack take a duration as the joint splines
    do, and a mode refuses a duration or an elbow it has no use for."""
    sim = pumasim.Simulator("puma3", friction=False)
    sim.warn = False
    x0 = sim.x.copy()
    goal = (0.6, 0.3, 0.0)
    for mode in ("track", "ntrack"):
        sim.reset()
        sim.set_mode(mode, *goal, duration=7.0)
        assert sim.plan_end == 7.0 and sim.plan_info["tf"] == 7.0
        rec = sim.run(3.5)                       # halfway through the cubic: halfway there
        np.testing.assert_allclose(rec.xd[-1], x0 + 0.5 * (np.array(goal) - x0), atol=2e-3)
    s6 = pumasim.Simulator("puma560")
    s6.set_mode("ntrack", *s6.robot.x(np.full(6, 0.3)), duration=4.0)
    assert s6.plan_end == 4.0
    for args, kw, why in ((("jtrack", 0.1, 0.2, 0.3), dict(elbow="sideways"),
                           "mode jtrack takes no elbow=: elbow is for nxtrack, xtrack"),
                          (("goto", *goal), dict(duration=2.0),
                           "mode goto takes no duration=: duration is for njtrack, jtrack"),
                          (("proj2",), dict(duration=3.0), "mode proj2 takes no duration=")):
        mode0, end0 = sim.mode, sim.plan_end
        with pytest.raises(pumasim.InputError, match=why):
            sim.set_mode(*args, **kw)
        assert (sim.mode, sim.plan_end) == (mode0, end0)


@pytest.mark.parametrize("compile", [False, "auto"])
def test_a_failing_laws_message_says_where_and_what(tmp_path, compile):
    """`return None` was "returned shape ()", text and bools were taken as torques, and a
    failure had no file or line outside sim.events' traceback."""
    p = tmp_path / "h.py"
    p.write_text("import numpy as np\n"
                 "def proj2(state):\n"
                 "    A = np.zeros((3, 3))\n"
                 "    return np.linalg.solve(A, state.G)\n"
                 "def jhold(state):\n"
                 "    if state.t > 1.0:\n"
                 "        return state.G\n"
                 "def njhold(state):\n"
                 "    return ['1', '2', '3']\n"
                 "def nocontrol(state):\n"
                 "    return [True, False, True]\n"
                 "def open(state):\n"
                 "    import json\n"
                 "    return json.loads('x')\n")
    for mode, why in (("proj2", "LinAlgError: Singular matrix [h.py, line 4]"),
                      ("jhold", "returned None (a path without a return?): a law returns "
                                "the torque, (3,) N m"),
                      ("njhold", "must be numeric (real numbers), got strings"),
                      ("nocontrol", "must be numeric (real numbers), got booleans"),
                      ("open", "JSONDecodeError: Expecting value: line 1 column 1 (char 0) "
                               "[h.py, line 14]")):     # (the law's line, not json's)
        sim = pumasim.Simulator("puma3")
        sim.warn = False
        sim.load_controller(p, compile=compile)
        sim.set_mode(mode)
        sim.run(0.004)
        assert sim.mode == "float"
        assert why in sim.events[-1][1].splitlines()[0], sim.events[-1][1]


def test_steps_join_into_the_recording_of_one_run():
    """sim.recording is joined when read (each step re-joined the whole recording: 0.47 ms
    a step at 2k rows, 1.04 ms at 12k); it is the same as one run's, and reset clears it."""
    a, b = pumasim.Simulator("puma3"), pumasim.Simulator("puma3")
    for s in (a, b):
        s.set_mode("proj2")
    for _ in range(40):
        a.step()
    mid = a.recording
    assert len(mid) == 40
    for _ in range(10):
        a.step()
    rec = b.run(0.1)
    np.testing.assert_array_equal(a.recording.mode, rec.mode)
    for f in ("t", "q", "dq", "tau", "x"):      # (a step's t is the last one's + dt: t
        np.testing.assert_allclose(getattr(a.recording, f), getattr(rec, f),   # rounds
                                   rtol=0, atol=1e-12)                          # apart)
    assert len(mid) == 40                       # (a piece read before is not changed)
    a.reset()
    assert a.recording is None


def test_a_failed_runs_status_survives_the_runs_after_it(tmp_path):
    """sim.recording joins its pieces when read: the meta of the first and last only, so a
    failed run between two good ones came back "ok" (and reading the recording between the
    runs changed the answer). Every piece's meta counts, in order, as when each run was
    joined at its end."""
    p = tmp_path / "laws.py"
    p.write_text("def proj2(state):\n    raise ValueError('x')\n")
    for read_between in (False, True):
        sim = pumasim.Simulator("puma3")
        sim.warn = False
        sim.load_controller(p, compile=False)
        sim.set_mode("jhold")
        sim.run(0.01)
        sim.set_mode("proj2")
        sim.run(0.01)
        if read_between:
            assert sim.recording.status == "law failed"
        sim.set_mode("jhold")
        sim.run(0.01)
        assert sim.recording.status == "law failed" and "ValueError" in sim.recording.meta["error"]


def test_the_circle_modes_say_when_the_robot_does_not_reach_the_circle():
    """rrr (the course's simplified arm) starts proj2 and misses the circle by 32 mm without
    a word; puma3 reaches it and is told nothing. A list given as sim.obstacles is kept as
    given (a copy did not see later appends)."""
    notes = {}
    for name in ("rrr", "puma3"):
        sim = pumasim.Simulator(name)
        sim.warn = False
        sim.set_mode("proj2")
        notes[name] = [m for _, m in sim.events if "the circle's point" in m]
    assert notes["puma3"] == [] and len(notes["rrr"]) == 1
    assert notes["rrr"][0].startswith("proj2: the circle's point x 0.8000 m, y 0.3500 m, "
                                      "alpha 0.0000 rad is out of reach (wrist distance")
    obs = []
    sim.obstacles = obs
    obs.append(([0.5, 0.1, 0.3], 0.05))
    assert sim.obstacles is obs and len(sim.obstacles) == 1


def test_gains_edited_in_place_keep_working_and_gains_or_is_checked():
    """set_mode replaced the mode's arrays with checked copies, so a script that edited
    kp in place between runs changed nothing after the first (helper-38); ``sim.gains |=``
    went around the check."""
    sim = pumasim.Simulator("puma3", friction=False)
    kp, kv = sim.gains["njmove"]
    ends = []
    for v in (50.0, 2000.0):
        kp[:] = v
        sim.reset([0.0, 0.0, 0.0])
        sim.set_mode("njmove", 0.2, 0.3, 0.4)
        assert sim.gains["njmove"][0] is kp
        ends.append(sim.run(0.05).q[-1])
    assert np.abs(ends[1] - ends[0]).max() > 1e-3
    with pytest.raises(pumasim.InputError, match="kp of jhold"):
        sim.gains |= {"jhold": (-1, 5)}
    assert sim.gains["jhold"][0][0] == 400.0
    sim.gains |= {"jhold": (100, 10)}               # (kept checked: float arrays a joint)
    assert sim.gains["jhold"][0].shape == (3,) and sim.gains["jhold"][0].dtype == float
    with pytest.raises(pumasim.InputError, match=r"kp must have shape \(3,\) or \(2, 3\)"):
        pumasim.simulate_batch("puma3", "njmove", 0.5, 0.5, 0.5, kp=np.zeros((2, 0)),
                               kv=np.ones((2, 3)))


def test_simulate_batch_settings_in_any_order():
    """{"kpnull": 6000, "kvnull": 20} was refused ("raise kvnull first") and the same in
    the other order accepted (helper-38): a rule between settings is tried after the rest."""
    kw = dict(duration=0.1, friction=False)
    a = pumasim.simulate_batch("puma3", "njmove", 0.5, 0.2, 0.1,
                               settings={"kpnull": 6000, "kvnull": 20}, **kw)
    b = pumasim.simulate_batch("puma3", "njmove", 0.5, 0.2, 0.1,
                               settings={"kvnull": 20, "kpnull": 6000}, **kw)
    np.testing.assert_array_equal(a["q"], b["q"])
    with pytest.raises(pumasim.InputError, match="raise kvnull first"):
        pumasim.simulate_batch("puma3", "njmove", 0.5, 0.2, 0.1,
                               settings={"kpnull": 60000, "kvnull": 20}, **kw)


@pytest.mark.parametrize("bad", [{"jhold": print}, print, 3, None])
def test_load_controller_takes_a_path(bad):
    """Anything but a path is refused by name (a dict of laws gave pathlib's TypeError)."""
    sim = pumasim.Simulator("puma3")
    with pytest.raises(pumasim.InputError, match="path of a Python file of laws"):
        sim.load_controller(bad)
    assert sim.user_laws == {}
