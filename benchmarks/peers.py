"""The libraries pumasim is compared with, each built from pumasim's own model so that all
compute the same thing: Pinocchio and MuJoCo and Robotics Toolbox from the exported URDF
(motor inertia set as armature / Jm, friction off, joint limits off), Modern Robotics from the
model's parameters (home frames, screw axes, spatial inertias; motor inertia added to the
mass matrix, which Modern Robotics has no field for).

Every peer offers, for one configuration: ``kin(q)`` -> (tip position (3,), geometric
Jacobian (6, n) rows v; w in the world frame), ``mass(q)``, ``bias(q, dq)`` (Coriolis and
centrifugal, without gravity: pumasim's ``bias``), ``grav(q)``, ``invdyn(q, dq, ddq)``,
``fwddyn(q, dq, tau)``, each one call of the peer's API where it has one, and a closed loop
``loop(q0, dt, nt, law, every)``: per servo tick the tip position and geometric Jacobian,
gravity, the law, then one classical RK4 step of dt (pumasim's default: 2 ms, one step).
A peer that is not installed raises ImportError from its constructor.
"""
from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np


def _rk4(q, dq, tau, dt, fd):
    k1q, k1v = dq, fd(q, dq, tau)
    k2q = dq + dt / 2 * k1v
    k2v = fd(q + dt / 2 * k1q, k2q, tau)
    k3q = dq + dt / 2 * k2v
    k3v = fd(q + dt / 2 * k2q, k3q, tau)
    k4q = dq + dt * k3v
    k4v = fd(q + dt * k3q, k4q, tau)
    return q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)


class Peer:
    name = "?"
    version = "?"

    def value(self, attr, *args):
        """The result to compare (``<attr>_full`` where the timed call returns less, e.g.
        Pinocchio's crba fills only the upper triangle)."""
        return getattr(self, attr + "_full", getattr(self, attr))(*args)

    def loop(self, q0, dt, nt, law, every=25):
        """nt ticks from rest at q0 of tau = law(k, p, J, G, q, dq) (k: the tick, for the
        setpoint arrays) with the peer's own kinematics and gravity. Returns the final q and
        the q of the ticks k % every == 0 (before their step), as pumasim records them."""
        q, dq = np.array(q0, float), np.zeros(len(q0))
        rows = []
        kin, grav, fd = self.kin, self.grav, self.fwddyn
        for k in range(nt):
            if k % every == 0:
                rows.append(q)
            p, J = kin(q)
            tau = law(k, p, J, grav(q), q, dq)
            q, dq = _rk4(q, dq, tau, dt, fd)
        return q, np.array(rows)


class Pinocchio(Peer):
    name = "pinocchio"

    def __init__(self, robot):
        import pinocchio as pin
        self.pin, self.version = pin, pin.__version__
        m = pin.buildModelFromXML(robot.to_urdf(z_up=False))
        m.gravity.linear = robot.gravity_vector
        m.armature = robot.armature
        self.m, self.d = m, m.createData()
        m0 = pin.Model(m)                     # a copy without gravity: B in one call
        m0.gravity.linear = np.zeros(3)
        self.m0, self.d0 = m0, m0.createData()
        self.fid = m.getFrameId("E")
        self.n = robot.dof
        self.z = np.zeros(self.n)

    def kin(self, q):
        # one call: forward kinematics, the frame's placement (data.oMf) and its Jacobian
        J = self.pin.computeFrameJacobian(self.m, self.d, q, self.fid,
                                          self.pin.LOCAL_WORLD_ALIGNED)
        return self.d.oMf[self.fid].translation, J

    def mass(self, q):
        return self.pin.crba(self.m, self.d, q)          # upper triangle, as Pinocchio gives it

    def mass_full(self, q):
        M = self.pin.crba(self.m, self.d, q)
        return np.triu(M) + np.triu(M, 1).T

    def bias(self, q, dq):
        return self.pin.nonLinearEffects(self.m0, self.d0, q, dq)   # gravity-free model

    def grav(self, q):
        return self.pin.computeGeneralizedGravity(self.m, self.d, q)

    def invdyn(self, q, dq, ddq):
        return self.pin.rnea(self.m, self.d, q, dq, ddq)

    def fwddyn(self, q, dq, tau):
        return self.pin.aba(self.m, self.d, q, dq, tau)


class MuJoCo(Peer):
    name = "mujoco"

    def __init__(self, robot):
        import mujoco
        self.mj, self.version = mujoco, mujoco.__version__
        urdf = robot.to_urdf(z_up=False)
        head = urdf.index(">", urdf.index("<robot")) + 1
        urdf = urdf[:head] + ('<mujoco><compiler discardvisual="true" fusestatic="false" '
                              'balanceinertia="false"/></mujoco>') + urdf[head:]
        m = mujoco.MjModel.from_xml_string(urdf)
        m.opt.gravity[:] = robot.gravity_vector
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        m.dof_armature[:] = robot.armature
        m.dof_damping[:] = 0.0
        m.dof_frictionloss[:] = 0.0
        m.jnt_limited[:] = 0
        self.m, self.d = m, mujoco.MjData(m)
        self.dg = mujoco.MjData(m)            # qvel = 0 always: kinematics and G
        m0 = mujoco.MjModel.from_xml_string(urdf)   # the same model without gravity: B
        m0.opt.gravity[:] = 0.0
        m0.dof_armature[:] = robot.armature
        m0.dof_damping[:] = 0.0
        m0.dof_frictionloss[:] = 0.0
        m0.jnt_limited[:] = 0
        self.m0, self.d0 = m0, mujoco.MjData(m0)
        self.bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "E")
        self.n = robot.dof
        self.jp, self.jr = np.zeros((3, self.n)), np.zeros((3, self.n))
        self.M = np.zeros((self.n, self.n))
        self.out = np.zeros(self.n)

    def _set(self, q, dq=None):
        self.d.qpos[:] = q
        self.d.qvel[:] = 0.0 if dq is None else dq

    def kin(self, q):
        mj, m, d = self.mj, self.m, self.d
        self._set(q)
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_jacBody(m, d, self.jp, self.jr, self.bid)
        return d.xpos[self.bid].copy(), np.vstack([self.jp, self.jr])

    def mass(self, q):
        mj, m, d = self.mj, self.m, self.d
        self._set(q)
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_crb(m, d)
        mj.mj_fullM(m, d, self.M)
        return self.M.copy()

    def _rne(self, m, d, q, dq):
        """mj_rne without acceleration (C dq + G of model m) after the stages it reads."""
        mj = self.mj
        d.qpos[:] = q
        d.qvel[:] = dq
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_comVel(m, d)                  # cvel, cdof_dot at this qvel (mj_rne reads them)
        mj.mj_rne(m, d, 0, self.out)
        return self.out.copy()

    def bias(self, q, dq):
        return self._rne(self.m0, self.d0, q, dq)      # one pass, on the gravity-free model

    def grav(self, q):
        return self._rne(self.m, self.dg, q, 0.0)

    def invdyn(self, q, dq, ddq):
        # mj_rne with acceleration needs the mass matrix terms (armature) added by mj_inverse
        mj, m, d = self.mj, self.m, self.d
        self._set(q, dq)
        d.qacc[:] = ddq
        mj.mj_inverse(m, d)
        return d.qfrc_inverse.copy()

    def fwddyn(self, q, dq, tau):
        mj, m, d = self.mj, self.m, self.d
        self._set(q, dq)
        d.qfrc_applied[:] = tau
        mj.mj_forward(m, d)
        d.qfrc_applied[:] = 0.0
        return d.qacc.copy()

    def loop(self, q0, dt, nt, law, every=25):
        """MuJoCo's own loop: mj_step with its RK4 integrator, timestep = the servo period.
        The tip, its Jacobian and G come from one pass over a second MjData whose qvel is
        always 0 (mj_rne reads the velocity stage: without mj_comVel at qvel = 0, G would
        carry the stepping data's velocity terms)."""
        mj, m, d, g = self.mj, self.m, self.d, self.dg
        m.opt.timestep = dt
        d.qpos[:] = q0
        d.qvel[:] = 0.0
        d.time = 0.0
        g.qvel[:] = 0.0
        G = np.zeros(self.n)
        rows = []
        for k in range(nt):
            q, dq = d.qpos.copy(), d.qvel.copy()
            if k % every == 0:
                rows.append(q)
            g.qpos[:] = q
            mj.mj_kinematics(m, g)
            mj.mj_comPos(m, g)
            mj.mj_jacBody(m, g, self.jp, self.jr, self.bid)
            mj.mj_comVel(m, g)
            mj.mj_rne(m, g, 0, G)
            tau = law(k, g.xpos[self.bid], np.vstack([self.jp, self.jr]), G, q, dq)
            d.qfrc_applied[:] = tau
            mj.mj_step(m, d)
        return d.qpos.copy(), np.array(rows)


class RoboticsToolbox(Peer):
    name = "rtb"

    def __init__(self, robot):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb
            self.version = rtb.__version__
            with tempfile.TemporaryDirectory() as tmp:
                f = Path(tmp) / f"{robot.name}.urdf"
                f.write_text(robot.to_urdf(z_up=False))
                R = rtb.Robot.URDF(str(f))
        R.gravity = robot.gravity_vector
        for link, arm in zip([lk for lk in R.links if lk.isjoint], robot.armature):
            link.Jm, link.G, link.B, link.Tc = arm, 1.0, 0.0, [0.0, 0.0]
        self.R, self.rtb = R, rtb
        self.n = robot.dof
        self.z = np.zeros(self.n)

    def kin(self, q):
        return self.R.fkine(q, end="E").t, self.R.jacob0(q, end="E")

    def mass(self, q):
        return self.R.inertia(q)

    def bias(self, q, dq):
        return self.R.rne(q, dq, self.z, gravity=[0.0, 0.0, 0.0])

    def grav(self, q):
        return self.R.gravload(q)

    def invdyn(self, q, dq, ddq):
        return self.R.rne(q, dq, ddq)

    def fwddyn(self, q, dq, tau):
        return self.R.accel(q, dq, tau)


class ModernRobotics(Peer):
    name = "mr"

    def __init__(self, robot):
        import importlib.metadata
        import modern_robotics as mr
        self.mr = mr
        self.version = importlib.metadata.version("modern_robotics")
        md = robot.model
        n = robot.dof
        T0 = robot.joint_frames(np.zeros(n))            # joint frames and tip at q = 0
        Slist = np.zeros((6, n))
        Mc = []
        Glist = []
        for j in range(n):
            w = T0[j, :3, 2]
            Slist[:3, j] = w
            Slist[3:, j] = -np.cross(w, T0[j, :3, 3])
            C = T0[j].copy()
            C[:3, 3] = T0[j, :3, :3] @ md.com[j] + T0[j, :3, 3]     # COM frame, link axes
            Mc.append(C)
            G = np.zeros((6, 6))
            G[:3, :3] = md.inertia[j]
            G[3:, 3:] = md.mass[j] * np.eye(3)
            Glist.append(G)
        Mlist = [Mc[0]] + [np.linalg.inv(Mc[j - 1]) @ Mc[j] for j in range(1, n)] + \
            [np.linalg.inv(Mc[-1]) @ T0[n]]
        self.M, self.S, self.Ml, self.Gl = T0[n], Slist, Mlist, Glist
        self.g = robot.gravity_vector
        self.arm = robot.armature
        self.n = n
        self.F0 = np.zeros(6)

    def kin(self, q):
        mr = self.mr
        T = mr.FKinSpace(self.M, self.S, q)
        Js = mr.JacobianSpace(self.S, q)             # rows (w; v at the space origin)
        p = T[:3, 3]
        Jv = Js[3:] + np.cross(Js[:3].T, p).T         # velocity of the tip point
        return p, np.vstack([Jv, Js[:3]])

    def mass(self, q):
        return self.mr.MassMatrix(q, self.Ml, self.Gl, self.S) + np.diag(self.arm)

    def bias(self, q, dq):
        return self.mr.VelQuadraticForces(q, dq, self.Ml, self.Gl, self.S)

    def grav(self, q):
        return self.mr.GravityForces(q, self.g, self.Ml, self.Gl, self.S)

    def invdyn(self, q, dq, ddq):
        return self.mr.InverseDynamics(q, dq, ddq, self.g, self.F0, self.Ml, self.Gl,
                                       self.S) + self.arm * ddq

    def fwddyn(self, q, dq, tau):
        # ForwardDynamics has no motor inertia: solve with the mass matrix that has it
        h = self.mr.InverseDynamics(q, dq, np.zeros(self.n), self.g, self.F0, self.Ml,
                                    self.Gl, self.S)
        return np.linalg.solve(self.mass(q), tau - h)


ALL = (Pinocchio, MuJoCo, RoboticsToolbox, ModernRobotics)


def build(robot):
    """The peers that are installed, built for ``robot``, and notes for the missing ones."""
    peers, notes = [], []
    for cls in ALL:
        try:
            peers.append(cls(robot))
        except ImportError as e:
            notes.append(f"{cls.name} skipped: not installed ({e.name or e}); "
                         f"pip install 'pumasim[bench]'")
    return peers, notes
