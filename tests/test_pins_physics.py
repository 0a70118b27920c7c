"""The physics of a servo tick pinned by hand-computed steps: RK4 and its sub-steps, viscous
and Coulomb friction, stiction's stick / slip threshold and the zero-crossing stop at the .prm's
values, joint stops, torque limits, the joint-limit potential and the drag spring. The
reference dynamics are Pinocchio models built from the .prm rows (tests/reference.py)."""
import numpy as np
import pytest

import pumasim

import reference as R

pin = pytest.importorskip("pinocchio")
V_STICK = 1e-3        # docs/simulator.md: below this speed a joint may stick


@pytest.fixture(scope="module")
def refs():
    return {name: R.build(pin, name) for name in ("puma1", "puma3", "puma560")}


def const_law(tau):
    return lambda st: np.array(tau, float)


def one_tick(robot, q, dq, law=None, mode="nocontrol", **kw):
    sim = pumasim.Simulator(robot, torque_limits=False, **kw)
    sim.warn = False
    sim.reset(q=q, dq=dq)
    if law is not None:
        sim.user_laws["const"] = law
        mode = "const"
    sim.set_mode(mode)
    rec = sim.run_ticks(1)
    return sim, rec


@pytest.mark.parametrize("robot", ["puma3", "puma560"])
@pytest.mark.parametrize("mode", ["nocontrol", "float"])
def test_one_tick_is_one_rk4_step_of_the_reference(robot, mode, refs, rng):
    ref = refs[robot]
    n = ref.n
    q, dq = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    sim, rec = one_tick(robot, q, dq, mode=mode, friction=False)
    tau = np.zeros(n) if mode == "nocontrol" else ref.G(q)      # held over the tick
    np.testing.assert_allclose(rec.tau[0], tau, rtol=0, atol=1e-11)
    qn, dqn = R.rk4(ref, q, dq, tau, 0.002)
    np.testing.assert_allclose(sim.q, qn, rtol=0, atol=1e-13)
    np.testing.assert_allclose(sim.dq, dqn, rtol=0, atol=1e-11)
    assert sim.t == pytest.approx(0.002)


def test_substeps_are_rk4_sub_steps_with_fourth_order_error(refs):
    ref = refs["puma3"]
    q, dq = np.array([0.3, 0.8, -0.6]), np.array([1.5, -2.0, 2.5])
    dt = 0.05
    fine = (q, dq)
    for _ in range(400):
        fine = R.rk4(ref, *fine, np.zeros(3), dt / 400)
    err = {}
    for nsub in (1, 2, 4):
        sim, _ = one_tick("puma3", q, dq, friction=False, dt=dt, substeps=nsub)
        hand = (q, dq)
        for _ in range(nsub):
            hand = R.rk4(ref, *hand, np.zeros(3), dt / nsub)
        np.testing.assert_allclose(sim.q, hand[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(sim.dq, hand[1], rtol=0, atol=1e-10)
        err[nsub] = np.abs(sim.q - fine[0]).max()
    # RK4's error over the tick is O(h^4) (m sub-steps of h / m: m (h/m)^5 = h^5 / m^4):
    # doubling the sub-steps divides it by about 2^4 = 16
    assert 13 < err[1] / err[2] < 19 and 13 < err[2] / err[4] < 19, err


def test_viscous_and_coulomb_friction_of_moving_joints(refs):
    """Joints well above the stick speed: ddq = A^-1 (tau - B - G - viscous dq - coulomb
    sign(dq)) with the .prm's friction values, integrated by RK4."""
    ref = refs["puma3"]
    q, dq = np.array([0.2, 0.9, -0.7]), np.array([0.5, -0.4, 0.6])
    tau = np.array([-30.0, 5.0, 1.0])
    sim, _ = one_tick("puma3", q, dq, law=const_law(tau), friction=True)

    def acc(q_, v_):
        return ref.fd(q_, v_, tau - ref.viscous * v_ - ref.coulomb * np.sign(v_))
    qn, dqn = R.rk4(ref, q, dq, tau, 0.002, accel=acc)
    np.testing.assert_allclose(sim.q, qn, rtol=0, atol=1e-13)
    np.testing.assert_allclose(sim.dq, dqn, rtol=0, atol=1e-11)
    # the .prm values (links 2, 3, 5): viscous 10, 5, 0.5; dynamic 2.5, 1.2, 0.1
    np.testing.assert_array_equal(ref.viscous, [10.0, 5.0, 0.5])
    np.testing.assert_array_equal(ref.coulomb, [2.5, 1.2, 0.1])


@pytest.mark.parametrize("extra,sticks", [(4.9, True), (-4.9, True), (5.1, False),
                                           (-5.1, False)])
def test_stiction_threshold_is_the_prm_static_friction(extra, sticks, refs):
    """puma1 (joint 2 of the Puma, static friction 5.0 N m in the .prm): at rest, a torque
    4.9 N m beyond the holding torque G sticks (q, dq unchanged exactly); 5.1 N m breaks
    away in the direction pushed, with the dynamic Coulomb friction opposing the push."""
    ref = refs["puma1"]
    assert ref.static[0] == 5.0 and ref.coulomb[0] == 2.5
    q = np.array([0.4])
    tau = ref.G(q) + extra
    sim, rec = one_tick("puma1", q, [0.0], law=const_law(tau), friction=True)
    if sticks:
        assert sim.q[0] == q[0] and sim.dq[0] == 0.0
        return
    push = np.sign(extra)

    def acc(q_, v_):
        return ref.fd(q_, v_, tau - ref.viscous * v_ - ref.coulomb * push)
    qn, dqn = R.rk4(ref, q, np.zeros(1), tau, 0.002, accel=acc)
    assert np.sign(sim.dq[0]) == push and abs(sim.dq[0]) < V_STICK
    np.testing.assert_allclose(sim.dq, dqn, rtol=1e-9, atol=0)
    np.testing.assert_allclose(sim.q, qn, rtol=0, atol=1e-14)


@pytest.mark.parametrize("speed,sticks", [(0.5 * V_STICK, True), (5 * V_STICK, False)])
def test_a_joint_counts_as_at_rest_below_the_stick_speed(speed, sticks, refs):
    """Below V_STICK (1e-3 rad/s) a joint is at rest: a push under the static friction holds
    it (dq exactly 0 after the tick); above it the joint slides, the dynamic Coulomb friction
    opposing its motion, the same push notwithstanding."""
    assert V_STICK == 1e-3
    ref = refs["puma1"]
    q = np.array([0.4])
    tau = ref.G(q) + 4.9                       # under the 5.0 N m static friction
    sim, _ = one_tick("puma1", q, [speed], law=const_law(tau), friction=True)
    if sticks:
        assert sim.dq[0] == 0.0 and sim.q[0] == q[0]
        return

    def acc(q_, v_):
        return ref.fd(q_, v_, tau - ref.viscous * v_ - ref.coulomb * np.sign(speed))
    qn, dqn = R.rk4(ref, q, np.array([speed]), tau, 0.002, accel=acc)
    np.testing.assert_allclose(sim.dq, dqn, rtol=1e-9, atol=0)
    np.testing.assert_allclose(sim.q, qn, rtol=0, atol=1e-14)


def test_zero_crossing_stops_the_joint(refs):
    """A joint whose speed changes sign inside a tick is stopped at its end (friction on);
    without friction it swings through."""
    ref = refs["puma1"]
    q = np.array([0.4])
    tau = ref.G(q) - 40.0                      # decelerates 0.005 rad/s to zero in < 2 ms
    sim, _ = one_tick("puma1", q, [0.005], law=const_law(tau), friction=True)
    assert sim.dq[0] == 0.0
    sim, _ = one_tick("puma1", q, [0.005], law=const_law(tau), friction=False)
    assert sim.dq[0] < -1e-3


@pytest.mark.parametrize("side", ["max", "min"])
def test_joint_stops_clamp_position_and_velocity(side, refs):
    ref = refs["puma3"]
    lim = ref.q_max if side == "max" else ref.q_min
    sgn = 1 if side == "max" else -1
    q = np.array([0.1, 0.5, 0.2])
    q[0] = lim[0] - sgn * 1e-4                 # 0.1 mrad inside, moving out at 0.5 rad/s
    dq = np.array([sgn * 0.5, 0.0, 0.0])
    sim, _ = one_tick("puma3", q, dq, mode="float", friction=False, joint_stops=True)
    assert sim.q[0] == lim[0] and sim.dq[0] == 0.0
    sim, _ = one_tick("puma3", q, dq, mode="float", friction=False, joint_stops=False)
    assert sgn * (sim.q[0] - lim[0]) > 5e-4
    # the .prm's limits of joint 2
    assert (ref.q_min[0], ref.q_max[0]) == (-3.8920809444, 0.7504909444)


@pytest.mark.parametrize("robot", ["puma3", "puma560"])
def test_torque_limits_clip_to_the_course_values(robot, refs):
    ref = refs[robot]
    n = ref.n
    sim = pumasim.Simulator(robot, torque_limits=True)
    goal = np.resize([1.0, -1.0], n)           # far: every joint asks for more than its limit
    kp, kv = np.full(n, 5000.0), np.full(n, 40.0)
    sim.set_mode("njmove", *goal, kp=kp, kv=kv)
    rec = sim.run_ticks(1)
    s = R.State(ref, np.zeros(n), np.zeros(n))
    raw = R.law("njmove", s, (goal, 0, 0, None, None, None), kp, kv)
    assert np.all(np.abs(raw) > ref.tau_max)
    np.testing.assert_allclose(rec.tau[0], np.clip(raw, -ref.tau_max, ref.tau_max), atol=1e-12)
    want = {"puma3": [156.4, 89.4, 20.1], "puma560": list(R.TAU_MAX_560)}[robot]
    np.testing.assert_array_equal(sim.robot.tau_max, want)


def test_joint_limit_potential_pushes_away_from_both_limits(refs):
    ref = refs["puma3"]
    q = np.array([ref.q_min[0] + 0.05, ref.q_max[1] - 0.07, 0.0])
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.reset(q=q)
    sim.joint_limit_potential = True
    q0, kj = sim.jl_q0, sim.jl_kj
    assert (q0, kj) == (0.1, 0.01)
    rec = sim.run_ticks(1)
    pot = R.joint_limit_potential(q, ref.q_min, ref.q_max, q0, kj, ref.tau_max)
    assert pot[0] > 0 and pot[1] < 0 and pot[2] == 0
    np.testing.assert_allclose(rec.tau[0], ref.G(q) + pot, rtol=1e-12, atol=1e-12)
    # in closed form: kj (1/rho - 1/q0) / rho^2
    assert pot[0] == pytest.approx(0.01 * (1 / 0.05 - 1 / 0.1) / 0.05 ** 2)   # 40 N m


def test_joint_limit_potential_is_bounded_beyond_the_limit(refs):
    """Turned on with a joint 0.2 rad beyond q_max and torque limits off: the push is the
    joint's torque limit (not the 1e13 N m of 1/rho^2 at rho -> 0), and the run does not
    diverge; close to the limit the push is capped at that bound too."""
    ref = refs["puma3"]
    q = np.array([0.2, ref.q_max[1] + 0.2, 0.0])
    q[2] = ref.q_min[2] + 1e-4
    sim = pumasim.Simulator("puma3", torque_limits=False, friction=False)
    sim.reset(q=q)
    sim.joint_limit_potential = True
    rec = sim.run_ticks(1)
    pot = rec.tau[0] - ref.G(q)
    np.testing.assert_allclose(pot, [0.0, -ref.tau_max[1], ref.tau_max[2]], atol=1e-9)
    np.testing.assert_allclose(pot, R.joint_limit_potential(q, ref.q_min, ref.q_max, 0.1, 0.01,
                                                            ref.tau_max), atol=1e-9)
    rec = sim.run(2.0)
    assert rec.status == "ok" and np.all(np.abs(rec.tau) <= ref.tau_max + np.abs(ref.G(q)) + 50)


def test_drag_spring_is_a_force_at_the_grabbed_point(refs):
    """sim.spring = (body, point, dest, k): tau_ext = J_p^T k (dest - p), p the grabbed point
    of the body, held over the tick; not part of the recorded control torque."""
    ref = refs["puma3"]
    q, dq = np.array([0.2, 0.9, -0.7]), np.zeros(3)
    p = ref.T(q)[:3, 3]
    dest = p + [0.05, 0.02, -0.04]
    k = 200.0
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False)
    sim.reset(q=q)
    sim.set_mode("nocontrol")
    sim.spring = (3, np.zeros(3), dest, k)         # body n = 3: the tool frame E
    rec = sim.run_ticks(1)
    np.testing.assert_array_equal(rec.tau[0], 0.0)
    tau_ext = ref.Jgeo(q)[:3].T @ (k * (dest - p))
    qn, dqn = R.rk4(ref, q, dq, tau_ext, 0.002)
    np.testing.assert_allclose(sim.dq, dqn, rtol=0, atol=1e-11)
    np.testing.assert_allclose(sim.q, qn, rtol=0, atol=1e-13)


def test_failing_user_law_keeps_a_clean_recording():
    """A law that raises at tick 5: ticks 0..4 are the law's, the rest float, and no row
    of the recording is left unwritten."""
    calls = []

    def law(st):
        calls.append(st.t)
        if len(calls) > 5:
            raise RuntimeError("boom")
        return st.G + 1.0
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.user_laws["mine"] = law
    sim.reset(q=[0.1, 0.9, -0.7])
    sim.set_mode("mine")
    rec = sim.run_ticks(20)
    assert len(rec) == 20 and sim.mode == "float"
    np.testing.assert_allclose(rec.t, 0.002 * np.arange(20), atol=1e-12)
    G = sim.robot.gravity(rec.q)
    np.testing.assert_allclose(rec.tau[:5], G[:5] + 1.0, atol=1e-12)
    np.testing.assert_allclose(rec.tau[5:], G[5:], atol=1e-12)
    assert rec.mode_name(0) == "mine" and rec.mode_name(19) == "float"


def test_divergence_leaves_the_arm_at_rest_where_it_was():
    """After a divergence the arm rests where it was last finite: no jump to the joint
    limits (the old recovery clipped q into [q_min, q_max]) nor to zero."""
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False, dq_bound=5)
    sim.warn = False
    sim.reset(q=[1.2, 0.0, 0.0])                   # joint 1 beyond its q_max of 0.75 rad
    sim.set_mode("njmove", 1.2, 3.0, 3.0, kp=[50.0] * 3, kv=[0, 0, 0])
    with pytest.raises(pumasim.SimulationError) as ei:
        sim.run(3.0)
    q_end = sim.q.copy()
    assert np.all(np.isfinite(q_end)) and np.all(sim.dq == 0) and sim.mode == "float"
    rec = ei.value.recording
    assert len(rec) > 2
    # within one tick of the last recorded state (|dq| a little over 5 rad/s, 2 ms)
    assert np.abs(q_end - rec.q[-1]).max() < 0.02
    assert q_end[0] > sim.robot.q_max[0] + 0.3


@pytest.mark.parametrize("friction", [False, True])
@pytest.mark.parametrize("substeps", [1, 3])
def test_the_law_s_kinematics_reused_by_the_physics_change_no_bit(friction, substeps):
    """A built-in law leaves the kinematics at q in the loop's scratch, and the tick's first
    dynamics evaluation at q (the stick test's, or RK4's first stage) reuses them; a Python
    law does not, so the physics computes them itself. float (tau = G) against a Python law
    replaying float's torques tick by tick (the same torques bit for bit: a Python law's own
    G is another compile of the kernels, whose fused multiply-adds can fall otherwise): the
    same ticks bit for bit, a joint below the stick speed included."""
    q0, dq0 = [0.4, 0.9, -0.7], [0.0, 0.5 * V_STICK, 0.3]
    runs = []
    for python in (False, True):
        sim = pumasim.Simulator("puma3", friction=friction, substeps=substeps)
        sim.warn = False
        sim.reset(q=q0, dq=dq0)
        if python:
            taus = runs[0][2]
            sim.user_laws["g"] = lambda st: taus[int(round(st.t / st.dt))].copy()
        sim.set_mode("g" if python else "float")
        rec = sim.run_ticks(40)
        runs.append((rec.q.copy(), rec.dq.copy(), rec.tau.copy(), sim.q.copy(), sim.dq.copy()))
    assert len(runs[0][2]) == 40
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
    assert np.abs(runs[0][3] - q0).max() > 1e-3         # the arm moved
