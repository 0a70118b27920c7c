"""Independent reference for the pinning tests: the robots built from their *sources* (the
original's puma560.prm, copied in tests/data, and the course numbers of PUMASIM.md), never from
pumasim's model files or its URDF export, and every control law written out from its formula.

Nothing here imports pumasim: the dynamics come from Pinocchio models assembled joint by joint
from the modified-DH rows (frozen joints become constant placements, their bodies are appended
to the moving body before them by Pinocchio's own inertia algebra), the laws from the
formulas of PUMASIM.md, the trajectories from their closed forms.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

DATA = Path(__file__).with_name("data")

# --- the sources -------------------------------------------------------------------------
# PUMASIM.md: torque limits of joints 1..6 (N m), default gains, the course's numbers
TAU_MAX_560 = np.array([97.6, 156.4, 89.4, 24.2, 20.1, 21.2])
DEFAULT_KP, DEFAULT_KV = 400.0, 40.0
PROJ2_KP, PROJ2_KV = np.array([5000.0, 4500.0, 180.0]), np.array([150.0, 40.0, 11.0])
CIRCLE_CENTRE, CIRCLE_RADIUS = np.array([0.6, 0.35]), 0.2
CIRCLE_RATE = 2 * math.pi / 5          # rad/s, counter-clockwise (angle increasing)
PROJ3_AMAX, PROJ3_TB, PROJ3_TF, PROJ3_TURNS = 2 * math.pi / 25, 5.0, 20.0, 3
PROJ1_QD_COURSE = np.array([0.096, 0.967, -1.061])
# pumasim's documented defaults (not in the .prm): joint speed / acceleration limits and the
# op-space limits of the model file's [limits] table
DQ_MAX, DDQ_MAX = 1.0, 2.0
DX_MAX, DDX_MAX, W_MAX, SBOUND = 0.5, 1.0, 1.0, 0.01
# the documented corrections of the .prm's inertias (puma560.toml's header), one by one:
# (link number, inertia index, .prm value, corrected value)
CORRECTIONS = [(1, 0, 0.0, 0.175), (1, 1, 0.0, 0.175), (3, 0, 0.192, 0.1966)]

# which joints of the Puma move in each variant, and the op-space weights of alpha
VARIANTS = {"puma560": (1, 2, 3, 4, 5, 6), "puma1": (2,), "puma3": (2, 3, 5),
            "puma4": (1, 2, 3, 5)}
ANGLE_WEIGHTS = {"puma1": [1.0], "puma3": [1.0, 1.0, 1.0], "puma4": [0.0, 1.0, 1.0, 1.0]}


def read_prm(path=DATA / "puma560.prm"):
    """The .prm rows as the original defines them (PUMASIM.md): link rows id type alpha a d
    theta mass com(3) I(3) Imotor viscous coulomb static qmin qmax; 999 the end effector
    (dh(4) mass com(3) I(3) offset(3))."""
    rows = [ln.split() for ln in Path(path).read_text().splitlines()
            if ln.strip() and not ln.lstrip().startswith("#")]
    assert rows[0] == ["2"]
    out = {"gravity": [float(v) for v in rows[1]], "links": [], "ee": None}
    for r in rows[2:]:
        vals = [float(v) for v in r[2:]]
        ident = int(r[0])
        if ident == 999:
            out["ee"] = dict(dh=vals[0:4], mass=vals[4], com=vals[5:8], inertia=vals[8:11],
                             tip=vals[11:14])
        elif ident == 888:
            out["force_sensor"] = vals
        else:
            out["links"].append(dict(dh=vals[0:4], mass=vals[4], com=vals[5:8],
                                     inertia=vals[8:11], motor=vals[11], viscous=vals[12],
                                     coulomb=vals[13], static=vals[14], q_min=vals[15],
                                     q_max=vals[16]))
    return out


def corrected_prm():
    prm = read_prm()
    for link, idx, old, new in CORRECTIONS:
        assert prm["links"][link - 1]["inertia"][idx] == old
        prm["links"][link - 1]["inertia"][idx] = new
    return prm


def dh(alpha, a, d, theta):
    """Craig's modified DH: Rx(alpha) Tx(a) Rz(theta) Tz(d), written out."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d],
                     [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1.0]])


# --- the independent models ----------------------------------------------------------------
class Ref:
    """A Pinocchio model of one robot variant with the quantities a law needs."""

    def __init__(self, pin, model, tip_frame, opspace, weights, limits, tau_max, frictions):
        self.pin, self.model, self.data = pin, model, model.createData()
        self.fid, self.opspace = tip_frame, opspace
        self.w = np.array(weights, float)
        self.n = model.nq
        self.q_min, self.q_max = limits
        self.tau_max = tau_max
        self.viscous, self.coulomb, self.static = frictions

    # kinematics
    def T(self, q):
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.data.oMf[self.fid].homogeneous.copy()

    def Jgeo(self, q):
        pin = self.pin
        J = pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float), self.fid,
                                     pin.LOCAL_WORLD_ALIGNED)
        return np.array(J)

    def x(self, q):
        T = self.T(q)
        p = T[:3, 3]
        if self.opspace == "planar":                # (world X, world Z, alpha)
            return np.array([p[0], p[2], self.w @ q])
        if self.opspace == "planar_xy":             # rrr: (x, y, alpha)
            return np.array([p[0], p[1], self.w @ q])
        if self.opspace == "angle":
            return np.array([self.w @ q])
        if self.opspace == "position_angle":
            return np.r_[p, self.w @ q]
        return np.r_[p, quat_from_R(T[:3, :3])]

    def J(self, q):
        """Task Jacobian: selected linear rows, then the alpha row (weights) or w."""
        Jg = self.Jgeo(q)
        if self.opspace == "planar":
            return np.vstack([Jg[0], Jg[2], self.w])
        if self.opspace == "planar_xy":
            return np.vstack([Jg[0], Jg[1], self.w])
        if self.opspace == "angle":
            return self.w[None, :]
        if self.opspace == "position_angle":
            return np.vstack([Jg[:3], self.w])
        return Jg

    def Jdot_dq(self, q, dq):
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, q, dq, np.zeros(self.n))
        pin.updateFramePlacements(self.model, self.data)
        a = pin.getFrameClassicalAcceleration(self.model, self.data, self.fid,
                                              pin.LOCAL_WORLD_ALIGNED)
        lin, ang = np.array(a.linear), np.array(a.angular)
        if self.opspace == "planar":
            return np.array([lin[0], lin[2], 0.0])
        if self.opspace == "planar_xy":
            return np.array([lin[0], lin[1], 0.0])
        if self.opspace == "angle":
            return np.zeros(1)
        if self.opspace == "position_angle":
            return np.r_[lin, 0.0]
        return np.r_[lin, ang]

    # dynamics (A includes the motor inertia as armature)
    def A(self, q):
        M = self.pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(M) + np.triu(M, 1).T

    def G(self, q):
        return np.array(self.pin.computeGeneralizedGravity(self.model, self.data,
                                                           np.asarray(q, float)))

    def B(self, q, dq):
        return np.array(self.pin.nonLinearEffects(self.model, self.data, q, dq)) - self.G(q)

    def fd(self, q, dq, tau):
        return np.array(self.pin.aba(self.model, self.data, q, dq, tau))

    def opspace_terms(self, q, dq, sbound=SBOUND):
        """Khatib's Lambda, mu, p; near a singularity (smallest eigenvalue e of
        J A^-1 J^T below sbound^2) Lambda = V diag(e / (e^2 + d^2)) V^T, d^2 = sbound^4 -
        e_min^2 (pumasim's documented damping)."""
        A, J = self.A(q), self.J(q)
        Ai = np.linalg.inv(A)
        Li = J @ Ai @ J.T
        e, V = np.linalg.eigh(Li)
        e = np.maximum(e, 0.0)
        thr = sbound ** 2
        d2 = thr ** 2 - e.min() ** 2 if e.min() < thr else 0.0
        Lam = (V * (e / (e ** 2 + d2))) @ V.T
        JbarT = Lam @ J @ Ai
        mu = JbarT @ self.B(q, dq) - Lam @ self.Jdot_dq(q, dq)
        p = JbarT @ self.G(q)
        return Lam, mu, p, math.sqrt(e.min())


def quat_from_R(R):
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0 (Shepperd's method)."""
    tr = np.trace(R)
    cands = [1 + tr, 1 + 2 * R[0, 0] - tr, 1 + 2 * R[1, 1] - tr, 1 + 2 * R[2, 2] - tr]
    i = int(np.argmax(cands))
    s = math.sqrt(cands[i]) * 2
    if i == 0:
        Q = [s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif i == 1:
        Q = [(R[2, 1] - R[1, 2]) / s, s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif i == 2:
        Q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s]
    else:
        Q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4]
    Q = np.array(Q)
    return Q if Q[0] >= 0 else -Q


def quat_mul(a, b):
    aw, av, bw, bv = a[0], np.asarray(a[1:]), b[0], np.asarray(b[1:])
    return np.r_[aw * bw - av @ bv, aw * bv + bw * av + np.cross(av, bv)]


def task_error(ref, x, xd):
    """x - xd in task coordinates; for a quaternion the rotation vector 2 vec(Q Qd^*)
    (Qd sign-aligned with Q), in the world frame."""
    x, xd = np.asarray(x, float), np.asarray(xd, float)
    if ref.opspace != "position_quaternion":
        return x - xd
    Q, Qd = x[3:], xd[3:] * (1 if x[3:] @ xd[3:] >= 0 else -1)
    conj = np.r_[Qd[0], -Qd[1:]]
    return np.r_[x[:3] - xd[:3], 2 * quat_mul(Q, conj)[1:]]


def puma(pin, variant, prm=None):
    """The Puma 560 variant from the (corrected) .prm rows: joints not in the variant are
    frozen at 0 (constant placements), every body is appended to the moving joint before it."""
    prm = corrected_prm() if prm is None else prm
    active = VARIANTS[variant]
    model = pin.Model()
    model.gravity.linear = np.array(prm["gravity"])
    parent, M = 0, np.eye(4)
    arm = []
    for k, L in enumerate(prm["links"], start=1):
        C = dh(*L["dh"])
        if k in active:
            parent = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(M @ C), f"j{k}")
            arm.append(L["motor"])
            M = np.eye(4)
        else:
            M = M @ C
        if parent > 0:
            Y = pin.Inertia(L["mass"], np.array(L["com"]), np.diag(L["inertia"]))
            model.appendBodyToJoint(parent, Y, pin.SE3(M))
    ee = prm["ee"]
    M = M @ dh(*ee["dh"])
    model.appendBodyToJoint(parent, pin.Inertia(ee["mass"], np.array(ee["com"]),
                                                np.diag(ee["inertia"])), pin.SE3(M))
    tip = np.eye(4)
    tip[:3, 3] = ee["tip"]
    fid = model.addFrame(pin.Frame("E", parent, pin.SE3(M @ tip), pin.FrameType.OP_FRAME))
    model.armature = np.array(arm)
    idx = [k - 1 for k in active]
    links = prm["links"]
    limits = (np.array([links[i]["q_min"] for i in idx]),
              np.array([links[i]["q_max"] for i in idx]))
    fr = tuple(np.array([links[i][f] for i in idx]) for f in ("viscous", "coulomb", "static"))
    op = {"puma560": "position_quaternion", "puma1": "angle", "puma3": "planar",
          "puma4": "position_angle"}[variant]
    return Ref(pin, model, fid, op, ANGLE_WEIGHTS.get(variant, []), limits,
               TAU_MAX_560[idx], fr)


def rrr(pin):
    """The course's planar RRR arm from its simplified parameters (PUMASIM.md, "param.h"):
    L = (0.4115, 0.4331, 0.055), masses (17.40, 6.04 + 0.82 + 0.34, 0.09), COM distances
    (0.068, 0.189738, 0.032) along each link, Izz (0.539, 0.212, 0.00004) plus the motor
    inertias (4.71, 0.83, 0.193); y up, gravity -y; at q = 0 link 1 along +x, the forearm up;
    positive joint motion turns the arm downward (clockwise in x-y)."""
    L = (0.4115, 0.4331, 0.055)
    mass = (17.40, 6.04 + 0.82 + 0.34, 0.09)
    r = (0.068, 0.189738, 0.032)
    izz = (0.539, 0.212, 0.00004)
    motor = (4.71, 0.83, 0.193)
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -9.81, 0.0])
    flip = np.diag([1.0, -1.0, -1.0, 1.0])      # joint axes along -z: positive = clockwise
    place = [flip, dh(0, L[0], 0, -math.pi / 2), dh(0, L[1], 0, 0)]
    parent = 0
    for j in range(3):
        parent = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(place[j]), f"j{j + 1}")
        model.appendBodyToJoint(parent, pin.Inertia(mass[j], np.array([r[j], 0, 0]),
                                                    np.diag([izz[j] / 2, izz[j] / 2, izz[j]])),
                                pin.SE3.Identity())
    fid = model.addFrame(pin.Frame("E", parent, pin.SE3(dh(0, L[2], 0, 0)),
                                   pin.FrameType.OP_FRAME))
    model.armature = np.array(motor)
    big = np.array([3.8920809444, 0.6981311111, 4.6425718888])
    return Ref(pin, model, fid, "planar_xy", [1.0, 1.0, 1.0], (-big, big), None,
               (None, None, None))


def build(pin, name):
    return rrr(pin) if name == "rrr" else puma(pin, name)


# --- the control laws, from their formulas (PUMASIM.md) ------------------------------------
class State:
    """The servo state of the reference at (q, dq)."""

    def __init__(self, ref, q, dq, sbound=SBOUND):
        self.ref, self.q, self.dq = ref, np.asarray(q, float), np.asarray(dq, float)
        self.A, self.G, self.B = ref.A(q), ref.G(q), ref.B(q, dq)
        self.J, self.x = ref.J(q), ref.x(q)
        self.dx = self.J @ self.dq                  # task-space velocity
        self.Lam, self.mu, self.p, self.smin = ref.opspace_terms(q, dq, sbound)
        self.tip = ref.T(q)[:3, 3]


def saturate(v, k, dxmax, wmax):
    """Scale v so that |v[:k]| <= dxmax and |v[k:]| <= wmax (one common factor)."""
    s = 1.0
    ln, an = np.linalg.norm(v[:k]), np.linalg.norm(v[k:])
    if ln > dxmax:
        s = min(s, dxmax / ln)
    if an > wmax:
        s = min(s, wmax / an)
    return v * s


def pos_rows(ref, v):
    """The position rows of x from a world vector (planar: world X, Z; rrr: x, y)."""
    return {"planar": v[[0, 2]], "planar_xy": v[[0, 1]], "angle": v[:0],
            "position_angle": v[:3], "position_quaternion": v[:3]}[ref.opspace]


def npos(ref):
    return {"planar": 2, "planar_xy": 2, "angle": 0, "position_angle": 3,
            "position_quaternion": 3}[ref.opspace]


def law(mode, s, sp, kp, kv, lim=None, obstacles=(), line=None, dqmax=None):
    """tau of a built-in mode at state s with setpoint sp = (qd, dqd, ddqd, xd, dxd, ddxd)."""
    lim = dict(dxmax=DX_MAX, wmax=W_MAX, rho0=0.1, eta=0.01) | (lim or {})
    qd, dqd, ddqd, xd, dxd, ddxd = sp
    q, dq, A, B, G = s.q, s.dq, s.A, s.B, s.G
    e = q - qd
    if mode == "nocontrol":
        return np.zeros_like(q)
    if mode in ("float", "open"):
        return G.copy()
    if mode == "njhold":
        return -kp * e - kv * (dq - dqd)
    if mode in ("jhold", "jmove"):
        return A @ (-kp * e - kv * (dq - dqd)) + B + G
    if mode == "njmove":
        return -kp * e - kv * (dq - dqd) + G
    if mode in ("njgoto", "jgoto"):
        dqmax = np.full_like(q, DQ_MAX) if dqmax is None else dqmax
        v = np.clip(dqd - kp / np.maximum(kv, 1e-4) * e, -dqmax, dqmax)
        u = -kv * (dq - v)
        return u + G if mode == "njgoto" else A @ u + B + G
    if mode in ("njtrack", "nxtrack"):
        return -kp * e - kv * (dq - dqd) + ddqd + G
    if mode in ("jtrack", "xtrack"):
        return A @ (-kp * e - kv * (dq - dqd) + ddqd) + B + G
    if mode == "proj1":
        return -kp * e - kv * (dq - dqd) + G
    k = npos(s.ref)
    if mode == "line":
        p0, d = np.asarray(line[0], float), np.asarray(line[1], float)
        near = p0 + ((s.tip - p0) @ d) / (d @ d) * d
        goal = np.array(xd, float)
        goal[:k] = pos_rows(s.ref, near)
        F = -kp * task_error(s.ref, s.x, goal) - kv * s.dx
        return s.J.T @ (s.Lam @ F + s.mu + s.p)
    ex = task_error(s.ref, s.x, xd)
    if mode in ("nhold", "hold", "ngoto", "goto", "pfmove"):
        vstar = saturate(dxd - kp / np.maximum(kv, 1e-4) * ex, k, lim["dxmax"], lim["wmax"])
        F = -kv * (s.dx - vstar)
    else:                                       # ntrack, track, proj2, proj3
        F = -kp * ex - kv * (s.dx - dxd)
        if mode == "track":
            F = F + ddxd
    if mode == "pfmove":
        for c, radius in obstacles:
            dvec = s.tip - np.asarray(c, float)
            dist = np.linalg.norm(dvec)
            rho = max(dist - radius, 1e-6)
            if rho < lim["rho0"]:
                # F = -grad U, U = eta / 2 (1/rho - 1/rho0)^2 (Khatib): away from the sphere
                Fo = lim["eta"] * (1 / rho - 1 / lim["rho0"]) / rho ** 2 * dvec / dist
                F = F.copy()
                F[:k] += pos_rows(s.ref, Fo)
    if mode in ("hold", "goto", "track", "pfmove"):
        return s.J.T @ (s.Lam @ F + s.mu + s.p)
    return s.J.T @ F + G


def joint_limit_potential(q, qmin, qmax, q0, kj, cap):
    """tau += kj (1/rho - 1/q0) / rho^2 near q_min (rho = q - q_min < q0), mirrored (pushing
    down) near q_max; each push bounded by cap (the joint's torque limit), and equal to it at
    or beyond the limit."""
    out = np.zeros_like(q)
    for j in range(len(q)):
        for rho, sign in ((q[j] - qmin[j], 1.0), (qmax[j] - q[j], -1.0)):
            if rho < q0:
                out[j] += sign * (cap[j] if rho <= 0 else
                                  min(kj * (1 / rho - 1 / q0) / rho ** 2, cap[j]))
    return out


# --- trajectories, closed forms -------------------------------------------------------------
def cubic(q0, qf, T, t):
    """Rest-to-rest cubic q0 -> qf over T: q = q0 + D (3 s^2 - 2 s^3), s = t / T (held after)."""
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    D = qf - q0
    if t >= T:
        return qf.copy(), np.zeros_like(D), np.zeros_like(D)
    return (q0 + D * (3 * t ** 2 / T ** 2 - 2 * t ** 3 / T ** 3),
            D * (6 * t / T ** 2 - 6 * t ** 2 / T ** 3), D * (6 / T ** 2 - 12 * t / T ** 3))


def track_duration(D, vmax, amax):
    """The limits-driven cubic duration: max_i max(1.5 |D_i| / vmax_i, sqrt(6 |D_i| / amax_i))
    (a cubic's peak speed is 1.5 D / T, its peak acceleration 6 D / T^2)."""
    D = np.abs(np.asarray(D, float))
    return float(np.max(np.maximum(1.5 * D / vmax, np.sqrt(6 * D / amax))))


def circle(t, mode):
    """The course circle's setpoint (xd, dxd, ddxd) at time t after the mode started."""
    if mode == "proj2":
        th, w, dw = CIRCLE_RATE * t, CIRCLE_RATE, 0.0
    else:
        a, tb, tf = PROJ3_AMAX, PROJ3_TB, PROJ3_TF
        total, v = 2 * math.pi * PROJ3_TURNS, PROJ3_AMAX * PROJ3_TB
        if t < tb:
            th, w, dw = a * t * t / 2, a * t, a
        elif t <= tf - tb:
            th, w, dw = a * tb * tb / 2 + v * (t - tb), v, 0.0
        elif t < tf:
            r = tf - t
            th, w, dw = total - a * r * r / 2, a * r, -a
        else:
            th, w, dw = total, 0.0, 0.0
    c, R = CIRCLE_CENTRE, CIRCLE_RADIUS
    xd = np.array([c[0] + R * math.cos(th), c[1] + R * math.sin(th), 0.0])
    dxd = np.array([-R * math.sin(th) * w, R * math.cos(th) * w, 0.0])
    ddxd = np.array([-R * math.cos(th) * w * w - R * math.sin(th) * dw,
                     -R * math.sin(th) * w * w + R * math.cos(th) * dw, 0.0])
    return xd, dxd, ddxd


def rk4(ref, q, dq, tau, dt, accel=None):
    """One classical RK4 step of (q, dq) under constant tau."""
    f = accel or (lambda q_, v_: ref.fd(q_, v_, tau))
    k1q, k1v = dq, f(q, dq)
    k2q, k2v = dq + dt / 2 * k1v, f(q + dt / 2 * k1q, dq + dt / 2 * k1v)
    k3q, k3v = dq + dt / 2 * k2v, f(q + dt / 2 * k2q, dq + dt / 2 * k2v)
    k4q, k4v = dq + dt * k3v, f(q + dt * k3q, dq + dt * k3v)
    return (q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q),
            dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))
