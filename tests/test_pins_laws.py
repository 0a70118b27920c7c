"""Every control law pinned by its formula.

For each built-in mode, the simulator runs a few dozen ticks from a random state with random
per-axis gains; at several recorded ticks the applied torque must equal the mode's law
evaluated by the test itself (tests/reference.py) at the recorded (q, dq), with the setpoint
computed in closed form from the mode's definition, and A, B, G, J, Lambda, mu, p taken from
Pinocchio models built from the original's .prm rows (not from pumasim's model file or URDF).
The recorded setpoint and x are checked by value too.

The same table runs twice: the compiled built-in law, and the same law written in Python on
the ServoState a user's control law receives (that pins every member of the state).
"""
import math
import zlib

import numpy as np
import pytest

import pumasim

import reference as ref_mod
from reference import State, law, cubic, track_duration, circle

pin = pytest.importorskip("pinocchio")

JOINT_MODES = ["njhold", "jhold", "njmove", "jmove", "njgoto", "jgoto", "njtrack", "jtrack",
               "nxtrack", "xtrack"]
OP_MODES = ["nhold", "hold", "ngoto", "goto", "ntrack", "track", "pfmove", "line"]
TRIVIAL = ["nocontrol", "float", "open"]
COURSE = ["proj1", "proj2", "proj3"]
CHECK_TICKS = (0, 1, 7, 23, 39)
NT = 40
_REFS = {}


def reference(name):
    if name not in _REFS:
        _REFS[name] = ref_mod.build(pin, name)
    return _REFS[name]


def close(a, b, tol=1e-8):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b)) <= tol * max(1.0, np.max(np.abs(b)))


def slerp_setpoint(x0, xf, T, t):
    """Op-space track of a position + quaternion pose: a cubic on the position, the
    orientation slerped by a cubic s(t) from 0 to 1 (world angular velocity ang ds/dt axis)."""
    P0, Pf, Q0, Qf = x0[:3], xf[:3], x0[3:], xf[3:]
    if Q0 @ Qf < 0:
        Qf = -Qf
    ang = 2 * math.acos(min(1.0, abs(Q0 @ Qf)))
    P, dP, ddP = cubic(P0, Pf, T, t)
    S, dS, ddS = (float(v[0]) for v in cubic([0.0], [1.0], T, t))
    Q = (math.sin((1 - S) * ang) * Q0 + math.sin(S * ang) * Qf) / math.sin(ang)
    rel = ref_mod.quat_mul(Qf, np.r_[Q0[0], -Q0[1:]])     # Qf Q0^-1, in the world frame
    axis = rel[1:] / np.linalg.norm(rel[1:]) * (1 if rel[0] >= 0 else -1)
    return np.r_[P, Q / np.linalg.norm(Q)], np.r_[dP, ang * dS * axis], np.r_[ddP, ang * ddS * axis]


def op_track_duration(x0, xf, opspace):
    if opspace == "position_quaternion":
        Q0, Qf = x0[3:], xf[3:]
        ang = 2 * math.acos(min(1.0, abs(Q0 @ Qf)))
        D = np.r_[np.abs(xf[:3] - x0[:3]), ang]
        return max(track_duration(D, np.r_[[ref_mod.DX_MAX] * 3, ref_mod.W_MAX],
                                  np.r_[[ref_mod.DDX_MAX] * 3, ref_mod.W_MAX]), 1e-3)
    k = len(x0) - 1
    vmax = np.r_[[ref_mod.DX_MAX] * k, ref_mod.W_MAX]
    amax = np.r_[[ref_mod.DDX_MAX] * k, ref_mod.W_MAX]
    return max(track_duration(np.abs(xf - x0), vmax, amax), 1e-3)


class Case:
    """One run: a mode, its goal, gains, the initial state and the setpoint function."""

    def __init__(self, robot, mode, rng, far=True):
        self.robot, self.mode = robot, mode
        r = pumasim.robot(robot)
        ref = reference(robot)
        n, mt = r.dof, r.m_task
        self.q0 = rng.uniform(-0.6, 0.6, n)
        if robot == "puma3":
            self.q0 += [0.0, 1.0, -1.0]            # tip well inside the workspace
        self.dq0 = rng.uniform(-0.3, 0.3, n)
        size = mt if mode in OP_MODES or mode in ("proj2", "proj3") else n
        self.kp = rng.uniform(50, 600, size)
        self.kv = rng.uniform(15, 60, size)
        self.goal = []
        self.obstacles, self.line = [], None
        x0 = ref.x(self.q0)
        self.x0 = x0
        if mode in ("njmove", "jmove", "njtrack", "jtrack"):
            self.goal = list(self.q0 + rng.uniform(-0.5, 0.5, n) * (1 if far else 0.01))
        elif mode in ("njgoto", "jgoto"):
            g = self.q0 + rng.uniform(-0.8, 0.8, n)
            g[0] = r.q_max[0] + 0.3                # beyond the limit: clamped
            self.goal = list(g)
        elif mode in ("nxtrack", "xtrack"):
            self.q_goal = self.q0 + rng.uniform(-0.15, 0.15, n)
            self.goal = list(ref.x(self.q_goal))
        elif mode in ("ngoto", "goto", "pfmove", "ntrack", "track"):
            if ref.opspace == "position_quaternion":
                q_goal = self.q0 + rng.uniform(-0.4, 0.4, n) * (1 if far else 0.02)
                self.goal = list(ref.x(q_goal))
            else:
                d = rng.uniform(-0.25, 0.25, len(x0)) * (1 if far else 0.02)
                self.goal = list(x0 + d)
            if mode == "pfmove":
                # a sphere 0.05 m beyond its radius from the tip, in the arm's plane
                tip = ref.T(self.q0)[:3, 3]
                direction = np.array([1.0, 0.0, -1.0]) / math.sqrt(2)
                self.obstacles = [(tuple(tip + (0.08 + 0.05) * direction), 0.08)]
        elif mode == "line":
            tip = ref.T(self.q0)[:3, 3]
            self.line = (tip + [0.05, 0.0, -0.03], np.array([1.0, 0.0, 1.0]))
        elif mode == "proj1":
            self.q0 = proj1_goal_reference() + rng.uniform(-0.02, 0.02, n)
        elif mode in ("proj2", "proj3"):
            self.q0 = proj1_goal_reference() + rng.uniform(-0.01, 0.01, n)
            self.kp, self.kv = ref_mod.PROJ2_KP * rng.uniform(0.5, 1, 3), \
                ref_mod.PROJ2_KV * rng.uniform(0.5, 1, 3)
        if mode in ("proj1", "proj2", "proj3"):
            self.dq0 = rng.uniform(-0.05, 0.05, n)
        self.x0 = ref.x(self.q0)

    def setpoint(self, t):
        """(qd, dqd, ddqd, xd, dxd, ddxd) of the mode at time t since it started, or None
        where the law does not use them."""
        r, ref, mode = pumasim.robot(self.robot), reference(self.robot), self.mode
        n, mt = r.dof, r.m_task
        z, zt = np.zeros(n), np.zeros(mt)
        nanq = np.full(n, np.nan)
        if mode in ("njhold", "jhold") or mode in TRIVIAL:
            return self.q0, z, z, self.x0, zt, zt
        if mode in ("njmove", "jmove"):
            qd = np.array(self.goal)
            return qd, z, z, ref.x(qd), zt, zt
        if mode in ("njgoto", "jgoto"):
            qd = np.clip(self.goal, r.q_min, r.q_max)
            return qd, z, z, ref.x(qd), zt, zt
        if mode in ("njtrack", "jtrack", "nxtrack", "xtrack", "proj1"):
            qf = {"nxtrack": getattr(self, "q_goal", None), "xtrack": getattr(self, "q_goal", None),
                  "proj1": proj1_goal_reference()}.get(mode, np.array(self.goal))
            T = track_duration(qf - self.q0, ref_mod.DQ_MAX, ref_mod.DDQ_MAX)
            qd, dqd, ddqd = cubic(self.q0, qf, T, t)
            return qd, dqd, ddqd, ref.x(qd), zt, zt
        if mode in ("nhold", "hold", "line"):
            return nanq, z, z, self.x0, zt, zt
        if mode in ("ngoto", "goto", "pfmove"):
            return nanq, z, z, np.array(self.goal), zt, zt
        if mode in ("ntrack", "track"):
            xf = np.array(self.goal)
            T = op_track_duration(self.x0, xf, ref.opspace)
            if ref.opspace == "position_quaternion":
                xd, dxd, ddxd = slerp_setpoint(self.x0, xf, T, min(t, T))
                if t >= T:
                    dxd, ddxd = zt, zt
            else:
                xd, dxd, ddxd = cubic(self.x0, xf, T, t)
            return nanq, z, z, xd, dxd, ddxd
        if mode in ("proj2", "proj3"):
            xd, dxd, ddxd = circle(t, mode)
            return nanq, z, z, xd, dxd, ddxd
        raise AssertionError(mode)

    def end(self):
        """When proj1's spline ends (the mode floats after it)."""
        T = track_duration(proj1_goal_reference() - self.q0, ref_mod.DQ_MAX, ref_mod.DDQ_MAX)
        return T

    def expected(self, q, dq, t):
        ref = reference(self.robot)
        s = State(ref, q, dq)
        sp = self.setpoint(t)
        mode = self.mode
        if mode == "proj1" and t >= self.end() - 1e-12:
            mode = "float"
        return law(mode, s, sp, self.kp, self.kv, obstacles=self.obstacles, line=self.line), sp

    def simulator(self):
        sim = pumasim.Simulator(self.robot, torque_limits=False, friction=True)
        sim.warn = False
        sim.reset(q=self.q0, dq=self.dq0)
        sim.obstacles = list(self.obstacles)
        if self.line is not None:
            sim.line = self.line
        return sim

    def start(self, sim):
        kw = {}
        if self.mode not in TRIVIAL:
            kw = dict(kp=self.kp, kv=self.kv)
        sim.set_mode(self.mode, *self.goal, **kw)


def proj1_goal_reference():
    """The circle start (0.8, 0.35, alpha 0) solved by Newton on the reference kinematics
    from the course's rounded qd = (0.096, 0.967, -1.061)."""
    if "proj1_goal" not in _REFS:
        ref = reference("puma3")
        q = ref_mod.PROJ1_QD_COURSE.copy()
        target = np.array([0.8, 0.35, 0.0])
        for _ in range(30):
            q = q - np.linalg.solve(ref.J(q), ref.x(q) - target)
        assert np.abs(ref.x(q) - target).max() < 1e-13
        # the course's qd is this branch, rounded: it puts the tip 3.4 mm from the start
        miss = np.linalg.norm(ref.x(ref_mod.PROJ1_QD_COURSE)[:2] - target[:2])
        assert 3e-3 < miss < 4e-3 and np.abs(q - ref_mod.PROJ1_QD_COURSE).max() < 0.02
        _REFS["proj1_goal"] = q
    return _REFS["proj1_goal"]


def check_run(case, rec, ticks, dt=0.002):
    for i in ticks:
        t = i * dt
        tau, sp = case.expected(rec.q[i], rec.dq[i], t)
        assert close(rec.tau[i], tau), (case.mode, i, rec.tau[i], tau)
        ref = reference(case.robot)
        assert close(rec.x[i], ref.x(rec.q[i]), 1e-12), (case.mode, "x", i)
        if case.mode in OP_MODES or case.mode in ("proj2", "proj3"):
            assert close(rec.xd[i], sp[3], 1e-12), (case.mode, "xd", i, rec.xd[i], sp[3])
        elif case.mode not in TRIVIAL:
            assert close(rec.qd[i], sp[0], 1e-11), (case.mode, "qd", i, rec.qd[i], sp[0])


ROBOT_MODES = [(r, m) for r in ("puma3", "puma560") for m in TRIVIAL + JOINT_MODES + OP_MODES] \
    + [("rrr", m) for m in ("jmove", "njtrack", "goto", "track", "pfmove")] \
    + [("puma4", m) for m in ("jtrack", "ngoto", "track")] \
    + [("puma1", m) for m in ("njmove", "jgoto")] \
    + [("puma3", m) for m in COURSE]


@pytest.mark.parametrize("robot,mode", ROBOT_MODES)
def test_compiled_law_equals_its_formula(robot, mode):
    rng = np.random.default_rng(zlib.crc32(f"{robot}/{mode}".encode()))
    for far in (True, False):
        case = Case(robot, mode, rng, far=far)
        sim = case.simulator()
        case.start(sim)
        rec = sim.run_ticks(NT)
        assert len(rec) == NT and rec.status == "ok"
        check_run(case, rec, CHECK_TICKS)


@pytest.mark.parametrize("robot,mode", [("puma3", "goto"), ("puma3", "ngoto"),
                                        ("puma560", "goto"), ("puma3", "njgoto"),
                                        ("puma560", "jgoto")])
def test_goto_family_saturates_and_clips(robot, mode):
    """Far goals: dx* is scaled to dxmax (and w to wmax), njgoto's v clipped to dqmax; the
    torque still equals the law (so the pins feel the saturation)."""
    rng = np.random.default_rng(11)
    case = Case(robot, mode, rng)
    ref = reference(robot)
    s = State(ref, case.q0, case.dq0)
    if mode.endswith("jgoto"):
        case.goal = list(case.q0 + np.linspace(0.6, -0.9, len(case.q0)))
        v = case.kp / case.kv * (case.q0 - np.array(case.goal))
        assert np.abs(v).max() > 2 * ref_mod.DQ_MAX
    else:
        goal = s.x.copy()
        goal[:3] += [0.3, -0.3, 0.4][:3]
        if ref.opspace == "position_quaternion":
            goal = ref.x(case.q0 + [0.5, -0.5, 0.5, 0.8, -0.6, 0.7])
            goal[:3] += [0.3, -0.3, 0.2]
        case.goal = list(goal)
        ex = ref_mod.task_error(ref, s.x, goal)
        assert np.linalg.norm((case.kp / case.kv * ex)[:2]) > 2 * ref_mod.DX_MAX
    sim = case.simulator()
    case.start(sim)
    rec = sim.run_ticks(3)
    check_run(case, rec, (0, 2))


def test_obstacle_repels():
    """The sign, in plain terms: with the goal at the tip (no pull), the sphere's task force
    on the tip points away from the sphere, in the reference and in the simulator."""
    rng = np.random.default_rng(3)
    case = Case("puma3", "pfmove", rng)
    ref = reference("puma3")
    s = State(ref, case.q0, np.zeros(3))
    kp, kv = np.full(3, 100.0), np.full(3, 40.0)
    sp = (np.full(3, np.nan), np.zeros(3), np.zeros(3), s.x, np.zeros(3), np.zeros(3))
    free = law("pfmove", s, sp, kp, kv, obstacles=[])
    away = (s.tip - np.array(case.obstacles[0][0]))[[0, 2]]
    F = np.linalg.solve(s.J.T, law("pfmove", s, sp, kp, kv, obstacles=case.obstacles) - free)
    sim = case.simulator()
    sim.reset(q=case.q0)
    sim.set_mode("pfmove", *s.x, kp=kp, kv=kv)
    Fsim = np.linalg.solve(s.J.T, sim.run_ticks(1).tau[0] - free)
    for f in (F, Fsim):
        assert f[:2] @ away > 0 and np.linalg.norm(f[:2]) > 1e-3


@pytest.mark.parametrize("beyond,acts", [(0.095, True), (0.105, False), (0.19, False)])
def test_obstacle_acts_only_within_rho0(beyond, acts):
    """The sphere's field reaches rho0 = 0.1 m beyond its surface and no farther: just inside,
    the torque differs from the free law's (and equals the reference's); just outside and at
    twice the range, it is the free law's."""
    rng = np.random.default_rng(5)
    case = Case("puma3", "pfmove", rng)
    ref = reference("puma3")
    tip = ref.T(case.q0)[:3, 3]
    direction = np.array([1.0, 0.0, -1.0]) / math.sqrt(2)
    case.obstacles = [(tuple(tip + (0.08 + beyond) * direction), 0.08)]
    s = State(ref, case.q0, case.dq0)
    kp, kv = np.full(3, 100.0), np.full(3, 40.0)
    sp = (np.full(3, np.nan), np.zeros(3), np.zeros(3), s.x, np.zeros(3), np.zeros(3))
    free = law("pfmove", s, sp, kp, kv, obstacles=[])
    want = law("pfmove", s, sp, kp, kv, obstacles=case.obstacles)
    sim = case.simulator()
    sim.set_mode("pfmove", *s.x, kp=kp, kv=kv)
    got = sim.run_ticks(1).tau[0]
    assert np.allclose(got, want, rtol=1e-9, atol=1e-9)
    assert (np.abs(got - free).max() > 1e-6) == acts


def test_goto_singular_branch_is_damped():
    """At a singular configuration (the elbow stretched) goto's Lambda is the damped inverse
    of the reference: no eigenvalue above 1 / sbound^2, and the torque still equals the law."""
    ref = reference("puma3")
    # find the stretched elbow: det J = 0 along q2 (Newton on the reference)
    q = np.array([0.3, 0.05, 0.2])
    for _ in range(40):
        f = np.linalg.det(ref.J(q))
        h = 1e-7
        q[1] -= f / ((np.linalg.det(ref.J(q + [0, h, 0])) - f) / h)
    s = State(ref, q, np.zeros(3))
    assert s.smin < ref_mod.SBOUND
    assert np.linalg.eigvalsh(s.Lam).max() <= 1 / ref_mod.SBOUND ** 2 * (1 + 1e-9)
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.warn = False
    sim.reset(q=q)
    kp, kv = np.full(3, 100.0), np.full(3, 20.0)
    goal = s.x + [-0.05, 0.02, 0.1]
    sim.set_mode("goto", *goal, kp=kp, kv=kv)
    rec = sim.run_ticks(1)
    sp = (np.full(3, np.nan), np.zeros(3), np.zeros(3), goal, np.zeros(3), np.zeros(3))
    assert close(rec.tau[0], law("goto", s, sp, kp, kv), 1e-6)


# --- the same table through the Python user-law path --------------------------------------
class StateView:
    """The reference law's view of a ServoState (what a student's law reads)."""

    def __init__(self, st, ref):
        self.ref, self.q, self.dq = ref, st.q, st.dq
        self.A, self.B, self.G, self.J, self.x = st.A, st.B, st.G, st.J, st.x
        self.dx = st.J @ st.dq
        self.Lam, self.mu, self.p = st.Lambda, st.mu, st.p
        self.tip = st.T[:3, 3]


@pytest.mark.parametrize("robot,mode", [(r, m) for r in ("puma3", "puma560")
                                        for m in ("njhold", "jmove", "njgoto", "jtrack",
                                                  "nhold", "goto", "track", "pfmove", "line")]
                         + [("puma3", "proj1"), ("puma3", "proj2"), ("puma3", "proj3")])
def test_python_law_on_servo_state_equals_formula(robot, mode):
    rng = np.random.default_rng(zlib.crc32(f"py/{robot}/{mode}".encode()))
    case = Case(robot, mode, rng)
    sim = case.simulator()
    ref = reference(robot)
    seen = []

    def user_law(st):
        sp = (st.qd, st.dqd, st.ddqd, st.xd, st.dxd, st.ddxd)
        seen.append((st.t, sp))
        m = mode
        if m == "proj1" and st.mode_time >= case.end() - 1e-12:
            m = "float"
        return law(m, StateView(st, ref), sp, st.kp, st.kv, lim=dict(dxmax=st.dxmax,
                   wmax=st.wmax), obstacles=st.obstacles, line=st.line, dqmax=st.dqmax)

    sim.user_laws[mode] = user_law          # replaces the built-in law, keeps its plan
    case.start(sim)
    rec = sim.run_ticks(12)
    assert len(rec) == 12 and rec.status == "ok"
    check_run(case, rec, (0, 5, 11))
    # the setpoints handed to the law are the mode's (by value)
    for (t, sp), i in zip(seen, range(12)):
        want = case.setpoint(i * sim.dt)
        for a, b in zip(sp, want):
            if not np.all(np.isnan(b)):
                assert close(a, b, 1e-11), (mode, i)


@pytest.mark.parametrize("mode", ["njtrack", "jtrack", "proj1"])
def test_track_duration_when_the_speed_limit_dominates(mode):
    """With dqmax = 0.2 rad/s the spline's duration is 1.5 D / dqmax (its peak speed), not
    sqrt(6 D / ddqmax): the setpoints follow that cubic tick by tick."""
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.warn = False
    q0 = proj1_goal_reference() - [0.3, -0.2, 0.1]
    sim.reset(q=q0)
    sim.settings.dqmax = 0.2
    goal = proj1_goal_reference() if mode == "proj1" else q0 + [0.3, -0.2, 0.1]
    sim.set_mode(mode, *([] if mode == "proj1" else goal))
    D = np.abs(goal - q0)
    T = max(np.max(1.5 * D / 0.2), np.max(np.sqrt(6 * D / ref_mod.DDQ_MAX)))
    assert T == pytest.approx(1.5 * 0.3 / 0.2)
    assert sim.plan_info["tf"] == pytest.approx(T, rel=1e-12)
    rec = sim.run_ticks(400)
    for i in (0, 100, 399):
        np.testing.assert_allclose(rec.qd[i], cubic(q0, goal, T, i * 0.002)[0], atol=1e-12)


@pytest.mark.parametrize("mode", ["ntrack", "track"])
@pytest.mark.parametrize("axis, limit", [(0, "vmax"), (2, "wmax")])
def test_op_space_track_duration_from_the_op_space_limits(mode, axis, limit):
    """The op-space cubic's duration is the same rule on x: 1.5 D / vmax for the position
    axes, 1.5 D / wmax for the orientation (the speed limits dominate here); the setpoints
    follow that cubic from the tip's start tick by tick."""
    ref = reference("puma3")
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.warn = False
    q0 = np.array([0.2, 0.8, -0.6])
    sim.reset(q=q0)
    setattr(sim.settings, limit, 0.1)
    x0 = ref.x(q0)
    step = np.zeros(3)
    step[axis] = 0.3
    sim.set_mode(mode, *(x0 + step))
    T = 1.5 * 0.3 / 0.1
    assert sim.plan_info["tf"] == pytest.approx(T, rel=1e-9)
    rec = sim.run_ticks(300)
    for i in (0, 150, 299):
        np.testing.assert_allclose(rec.xd[i], cubic(x0, x0 + step, T, i * 0.002)[0], atol=1e-12)


def test_proj1_floats_after_its_spline():
    """proj1 (PUMASIM.md): a joint spline to the circle start, then float: every tick after
    the spline's end applies exactly G(q) (no PD pull), by the reference model."""
    ref = reference("puma3")
    sim = pumasim.Simulator("puma3", torque_limits=False, friction=False)
    sim.warn = False
    sim.reset(q=proj1_goal_reference() - [0.02, -0.03, 0.01])
    sim.set_mode("proj1")
    T = sim.plan_info["tf"]
    n = int(round(T / 0.002))
    rec = sim.run_ticks(n + 20)
    after = rec.t - rec.t[0] > T + 1e-9
    assert after.sum() >= 15
    for q, tau in zip(rec.q[after], rec.tau[after]):
        np.testing.assert_allclose(tau, ref.G(q), rtol=1e-9, atol=1e-9)
    before = n // 2                              # on the spline: not float
    assert np.abs(rec.tau[before] - ref.G(rec.q[before])).max() > 1e-3


def test_sbound_setting_reaches_the_decoupled_laws():
    """The singularity bound is a setting: with sbound = 0.3 the decoupled goto's Lambda is
    the damped inverse of the reference at that bound (not at the default 0.01)."""
    ref = reference("puma3")
    q, dq = np.array([0.2, 0.8, -0.6]), np.array([0.1, -0.2, 0.3])
    kp, kv = np.full(3, 100.0), np.full(3, 20.0)
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.reset(q=q, dq=dq)
    sim.settings.sbound = 0.3
    goal = ref.x(q) + [0.05, -0.03, 0.1]
    sim.set_mode("goto", *goal, kp=kp, kv=kv)
    rec = sim.run_ticks(1)
    sp = (np.full(3, np.nan), np.zeros(3), np.zeros(3), goal, np.zeros(3), np.zeros(3))
    s = State(ref, q, dq, sbound=0.3)
    assert s.smin < 0.3                                   # the damping is active there
    assert close(rec.tau[0], law("goto", s, sp, kp, kv), 1e-8)
    assert not close(rec.tau[0], law("goto", State(ref, q, dq), sp, kp, kv), 1e-6)
