"""Compiled kernels: the one implementation of each kinematics / dynamics algorithm.

Every kernel works on one configuration and writes into arrays it is given; the batch
wrappers at the bottom loop over a leading axis. All quantities are in the base (world)
frame, spatial vectors in Featherstone's Plucker convention (angular part first) about the
world origin:

* motion  m = (w, v_O)   (v_O: velocity of the body point at the world origin)
* force   f = (n_O, f)

``K`` is the model tuple built by :func:`pack` (see there for its members).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_OPT = dict(cache=True, fastmath=False, nogil=True)

OP_POSITION_ANGLE = 0      # rows: selected position axes, then (optionally) w . q
OP_POSITION_QUATERNION = 1  # rows: selected position axes, then quaternion w, x, y, z


def pack(model):
    """The tuple of arrays the kernels take, built once per :class:`pumasim.model.Model`."""
    optype = OP_POSITION_QUATERNION if model.opspace == "position_quaternion" else \
        OP_POSITION_ANGLE
    has_angle = 1 if model.opspace in ("planar", "angle", "position_angle") else 0
    w = np.ascontiguousarray(model.angle_weights if has_angle else np.zeros(model.dof))
    return (np.ascontiguousarray(model.placement), np.ascontiguousarray(model.tool),
            np.ascontiguousarray(model.mass), np.ascontiguousarray(model.com),
            np.ascontiguousarray(model.inertia), np.ascontiguousarray(model.armature),
            np.ascontiguousarray(model.gravity), np.ascontiguousarray(model.selection, float),
            w, optype, has_angle)


# --------------------------------------------------------------------------------------------
# kinematics

@njit(**_OPT)
def chain(K, q, T):
    """T[j] = pose of moving joint j's frame (j < n), T[n] = tip frame E. T: (n+1, 4, 4)."""
    P, tool = K[0], K[1]
    n = q.shape[0]
    for j in range(n):
        c = math.cos(q[j])
        s = math.sin(q[j])
        Pj = P[j]
        # L = Pj @ Rz(q_j), built in T[j] (first joint) or in T[n] used as scratch
        L = T[0] if j == 0 else T[n]
        for r in range(4):
            p0 = Pj[r, 0]
            p1 = Pj[r, 1]
            L[r, 0] = c * p0 + s * p1
            L[r, 1] = -s * p0 + c * p1
            L[r, 2] = Pj[r, 2]
            L[r, 3] = Pj[r, 3]
        if j > 0:
            _mul4(T[j - 1], L, T[j])
    _mul4(T[n - 1], tool, T[n])


@njit(**_OPT)
def _mul4(A, B, out):
    for r in range(3):
        for c in range(4):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]
        out[r, 3] += A[r, 3]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(**_OPT)
def jac_geo(T, n, Jg):
    """Geometric Jacobian of the tip, rows (v; w) in the world frame. Jg: (6, n)."""
    px, py, pz = T[n, 0, 3], T[n, 1, 3], T[n, 2, 3]
    for j in range(n):
        zx, zy, zz = T[j, 0, 2], T[j, 1, 2], T[j, 2, 2]
        rx, ry, rz = px - T[j, 0, 3], py - T[j, 1, 3], pz - T[j, 2, 3]
        Jg[0, j] = zy * rz - zz * ry
        Jg[1, j] = zz * rx - zx * rz
        Jg[2, j] = zx * ry - zy * rx
        Jg[3, j] = zx
        Jg[4, j] = zy
        Jg[5, j] = zz


@njit(**_OPT)
def rot_to_quat(R, out):
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0 (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, \
            (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, \
            (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, \
            (R[1, 2] + R[2, 1]) / s
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, \
            (R[1, 2] + R[2, 1]) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    nrm = math.sqrt(w * w + x * x + y * y + z * z)
    out[0], out[1], out[2], out[3] = w / nrm, x / nrm, y / nrm, z / nrm


@njit(**_OPT)
def opspace_x(K, T, q, x):
    """Operational-space coordinates of the tip."""
    S, w, optype, has_angle = K[7], K[8], K[9], K[10]
    n = q.shape[0]
    k = S.shape[0]
    for i in range(k):
        x[i] = S[i, 0] * T[n, 0, 3] + S[i, 1] * T[n, 1, 3] + S[i, 2] * T[n, 2, 3]
    if optype == OP_POSITION_QUATERNION:
        rot_to_quat(T[n, :3, :3], x[k:k + 4])
    elif has_angle:
        a = 0.0
        for j in range(n):
            a += w[j] * q[j]
        x[k] = a


@njit(**_OPT)
def quat_rate_matrix(Q, E):
    """E (4x3) with dQ/dt = E(Q) w / 2 for the world-frame angular velocity w; E^T E = I."""
    qw, qx, qy, qz = Q[0], Q[1], Q[2], Q[3]
    E[0, 0], E[0, 1], E[0, 2] = -qx, -qy, -qz
    E[1, 0], E[1, 1], E[1, 2] = qw, qz, -qy
    E[2, 0], E[2, 1], E[2, 2] = -qz, qw, qx
    E[3, 0], E[3, 1], E[3, 2] = qy, -qx, qw


@njit(**_OPT)
def task_jac(K, Jg, J):
    """Task Jacobian used by the controllers (m_task x n): selected linear rows, then the
    angular velocity (quaternion modes) or the angle-weight row."""
    S, w, optype, has_angle = K[7], K[8], K[9], K[10]
    n = Jg.shape[1]
    k = S.shape[0]
    for i in range(k):
        for j in range(n):
            J[i, j] = S[i, 0] * Jg[0, j] + S[i, 1] * Jg[1, j] + S[i, 2] * Jg[2, j]
    if optype == OP_POSITION_QUATERNION:
        for r in range(3):
            for j in range(n):
                J[k + r, j] = Jg[3 + r, j]
    elif has_angle:
        for j in range(n):
            J[k, j] = w[j]


@njit(**_OPT)
def opspace_jac(K, T, Jg, J):
    """dx/dq (m x n), consistent with opspace_x (quaternion rows = E(Q) Jw / 2)."""
    S, optype = K[7], K[9]
    n = Jg.shape[1]
    k = S.shape[0]
    if optype != OP_POSITION_QUATERNION:
        task_jac(K, Jg, J)
        return
    for i in range(k):
        for j in range(n):
            J[i, j] = S[i, 0] * Jg[0, j] + S[i, 1] * Jg[1, j] + S[i, 2] * Jg[2, j]
    Q = np.empty(4)
    rot_to_quat(T[n, :3, :3], Q)
    E = np.empty((4, 3))
    quat_rate_matrix(Q, E)
    for r in range(4):
        for j in range(n):
            J[k + r, j] = 0.5 * (E[r, 0] * Jg[3, j] + E[r, 1] * Jg[4, j] + E[r, 2] * Jg[5, j])


# --------------------------------------------------------------------------------------------
# spatial quantities

@njit(**_OPT)
def spatial(K, T, n, S6, Iw):
    """Joint axes S6[j] = (z_j, o_j x z_j) and body inertias Iw[j] (6x6) in the world frame."""
    mass, com, Ic = K[2], K[3], K[4]
    for j in range(n):
        zx, zy, zz = T[j, 0, 2], T[j, 1, 2], T[j, 2, 2]
        ox, oy, oz = T[j, 0, 3], T[j, 1, 3], T[j, 2, 3]
        S6[j, 0], S6[j, 1], S6[j, 2] = zx, zy, zz
        S6[j, 3] = oy * zz - oz * zy
        S6[j, 4] = oz * zx - ox * zz
        S6[j, 5] = ox * zy - oy * zx
        R = T[j, :3, :3]
        m = mass[j]
        c = np.empty(3)
        for r in range(3):
            c[r] = R[r, 0] * com[j, 0] + R[r, 1] * com[j, 1] + R[r, 2] * com[j, 2] + T[j, r, 3]
        # R Ic R^T
        RI = np.empty((3, 3))
        for r in range(3):
            for s in range(3):
                RI[r, s] = R[r, 0] * Ic[j, 0, s] + R[r, 1] * Ic[j, 1, s] + R[r, 2] * Ic[j, 2, s]
        cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        I = Iw[j]
        for r in range(3):
            for s in range(3):
                v = RI[r, 0] * R[s, 0] + RI[r, 1] * R[s, 1] + RI[r, 2] * R[s, 2]
                v -= m * c[r] * c[s]
                if r == s:
                    v += m * cc
                I[r, s] = v
                I[3 + r, 3 + s] = m if r == s else 0.0
        # top-right m [c]x, bottom-left its transpose
        I[0, 3], I[0, 4], I[0, 5] = 0.0, -m * c[2], m * c[1]
        I[1, 3], I[1, 4], I[1, 5] = m * c[2], 0.0, -m * c[0]
        I[2, 3], I[2, 4], I[2, 5] = -m * c[1], m * c[0], 0.0
        for r in range(3):
            for s in range(3):
                I[3 + r, s] = I[s, 3 + r]


@njit(**_OPT)
def _crm(v, m, out):
    """Motion cross product v x m."""
    out[0] = v[1] * m[2] - v[2] * m[1]
    out[1] = v[2] * m[0] - v[0] * m[2]
    out[2] = v[0] * m[1] - v[1] * m[0]
    out[3] = v[1] * m[5] - v[2] * m[4] + v[4] * m[2] - v[5] * m[1]
    out[4] = v[2] * m[3] - v[0] * m[5] + v[5] * m[0] - v[3] * m[2]
    out[5] = v[0] * m[4] - v[1] * m[3] + v[3] * m[1] - v[4] * m[0]


@njit(**_OPT)
def _crf(v, f, out):
    """Force cross product v x* f."""
    out[0] = v[1] * f[2] - v[2] * f[1] + v[4] * f[5] - v[5] * f[4]
    out[1] = v[2] * f[0] - v[0] * f[2] + v[5] * f[3] - v[3] * f[5]
    out[2] = v[0] * f[1] - v[1] * f[0] + v[3] * f[4] - v[4] * f[3]
    out[3] = v[1] * f[5] - v[2] * f[4]
    out[4] = v[2] * f[3] - v[0] * f[5]
    out[5] = v[0] * f[4] - v[1] * f[3]


@njit(**_OPT)
def _mv6(I, v, out):
    for r in range(6):
        out[r] = (I[r, 0] * v[0] + I[r, 1] * v[1] + I[r, 2] * v[2] + I[r, 3] * v[3] +
                  I[r, 4] * v[4] + I[r, 5] * v[5])


@njit(**_OPT)
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


# --------------------------------------------------------------------------------------------
# dynamics

@njit(**_OPT)
def rnea(K, S6, Iw, dq, ddq, gscale, tau, vel, acc):
    """Recursive Newton-Euler: tau = A(q) ddq + B(q, dq) + gscale * G(q), motor inertia
    included. vel / acc (n, 6) receive each body's spatial velocity and acceleration (the
    acceleration with gravity removed when gscale = 0)."""
    arm, g = K[5], K[6]
    n = dq.shape[0]
    f = np.empty((n, 6))
    tmp = np.empty(6)
    h = np.empty(6)
    for j in range(n):
        if j == 0:
            for r in range(6):
                vel[0, r] = S6[0, r] * dq[0]
            acc[0, 0], acc[0, 1], acc[0, 2] = 0.0, 0.0, 0.0
            acc[0, 3], acc[0, 4], acc[0, 5] = -gscale * g[0], -gscale * g[1], -gscale * g[2]
        else:
            for r in range(6):
                vel[j, r] = vel[j - 1, r] + S6[j, r] * dq[j]
                acc[j, r] = acc[j - 1, r]
        _crm(vel[j], S6[j], tmp)
        for r in range(6):
            acc[j, r] += S6[j, r] * ddq[j] + tmp[r] * dq[j]
        _mv6(Iw[j], acc[j], f[j])
        _mv6(Iw[j], vel[j], h)
        _crf(vel[j], h, tmp)
        for r in range(6):
            f[j, r] += tmp[r]
    for j in range(n - 1, -1, -1):
        tau[j] = _dot6(S6[j], f[j]) + arm[j] * ddq[j]
        if j > 0:
            for r in range(6):
                f[j - 1, r] += f[j, r]


@njit(**_OPT)
def crba(K, S6, Iw, A):
    """Composite-rigid-body mass matrix (motor inertia on the diagonal)."""
    arm = K[5]
    n = A.shape[0]
    Ic = Iw.copy()
    F = np.empty(6)
    for j in range(n - 1, -1, -1):
        _mv6(Ic[j], S6[j], F)
        A[j, j] = _dot6(S6[j], F) + arm[j]
        for i in range(j):
            A[i, j] = _dot6(S6[i], F)
            A[j, i] = A[i, j]
        if j > 0:
            for r in range(6):
                for s in range(6):
                    Ic[j - 1, r, s] += Ic[j, r, s]


@njit(**_OPT)
def coriolis(S6, Iw, dq, C):
    """Coriolis matrix C(q, dq) with C dq = B and dA/dt - 2C skew-symmetric:
    C = sum_b J_b^T (I_b dJ_b/dt + v_b x* I_b J_b)."""
    n = dq.shape[0]
    v = np.zeros((n, 6))
    Sd = np.empty((n, 6))
    for j in range(n):
        for r in range(6):
            v[j, r] = (v[j - 1, r] if j > 0 else 0.0) + S6[j, r] * dq[j]
        _crm(v[j], S6[j], Sd[j])
    for i in range(n):
        for j in range(n):
            C[i, j] = 0.0
    X = np.empty(6)
    t1 = np.empty(6)
    t2 = np.empty(6)
    for b in range(n):
        for j in range(b + 1):
            _mv6(Iw[b], Sd[j], X)
            _mv6(Iw[b], S6[j], t1)
            _crf(v[b], t1, t2)
            for r in range(6):
                X[r] += t2[r]
            for i in range(b + 1):
                C[i, j] += _dot6(S6[i], X)


@njit(**_OPT)
def tip_bias(K, T, n, vel, acc, out):
    """Task-space bias acceleration dJ/dt dq of the tip (task rows, as task_jac), from the
    last body's spatial velocity and its acceleration at ddq = 0 without gravity."""
    S, optype = K[7], K[9]
    k = S.shape[0]
    p = T[n, :3, 3]
    v = vel[n - 1]
    a = acc[n - 1]
    w0, w1, w2 = v[0], v[1], v[2]
    # point velocity v_p = v_O + w x p
    vp0 = v[3] + w1 * p[2] - w2 * p[1]
    vp1 = v[4] + w2 * p[0] - w0 * p[2]
    vp2 = v[5] + w0 * p[1] - w1 * p[0]
    # classical point acceleration a_O + alpha x p + w x v_p
    ap0 = a[3] + a[1] * p[2] - a[2] * p[1] + w1 * vp2 - w2 * vp1
    ap1 = a[4] + a[2] * p[0] - a[0] * p[2] + w2 * vp0 - w0 * vp2
    ap2 = a[5] + a[0] * p[1] - a[1] * p[0] + w0 * vp1 - w1 * vp0
    for i in range(k):
        out[i] = S[i, 0] * ap0 + S[i, 1] * ap1 + S[i, 2] * ap2
    if optype == OP_POSITION_QUATERNION:
        out[k], out[k + 1], out[k + 2] = a[0], a[1], a[2]
    elif out.shape[0] > k:
        out[k] = 0.0


@njit(**_OPT)
def chol_solve(A, b, out):
    """Solve A out = b for a symmetric positive-definite A (small, in place of a LAPACK call)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if s <= 0.0:
                    s = 1e-300
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@njit(**_OPT)
def spd_inverse(A, out):
    n = A.shape[0]
    e = np.zeros(n)
    col = np.empty(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        chol_solve(A, e, col)
        out[:, j] = col


@njit(**_OPT)
def opspace(J, A, B, G, Jdqd, damping, Lam, mu, p):
    """Operational-space terms (Khatib): Lambda = (J A^-1 J^T)^-1, mu = Jbar^T B - Lambda
    dJ dq, p = Jbar^T G with Jbar = A^-1 J^T Lambda. Near a singularity (smallest eigenvalue
    of Lambda^-1 below damping^2) Lambda is the damped inverse V diag(e / (e^2 + d^2)) V^T,
    d^2 = damping^2 - e_min^2 ... (see docs/conventions.md). Returns the smallest singular
    value of J A^-1/2 (sqrt of Lambda^-1's smallest eigenvalue)."""
    m, n = J.shape
    Ainv = np.empty((n, n))
    spd_inverse(A, Ainv)
    JAi = J @ Ainv
    Li = JAi @ J.T
    for i in range(m):
        for j in range(i):
            s = 0.5 * (Li[i, j] + Li[j, i])
            Li[i, j] = s
            Li[j, i] = s
    e, V = np.linalg.eigh(Li)
    emin = max(e[0], 0.0)
    d2 = 0.0
    thr = damping * damping
    if emin < thr:
        d2 = thr * thr - emin * emin
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(m):
                ek = max(e[k], 0.0)
                s += V[i, k] * V[j, k] * ek / (ek * ek + d2) if (ek > 0.0 or d2 > 0.0) else 0.0
            Lam[i, j] = s
    # Jbar^T = Lambda J A^-1
    JbT = Lam @ JAi
    LJ = Lam @ Jdqd
    for i in range(m):
        sb = 0.0
        sg = 0.0
        for j in range(n):
            sb += JbT[i, j] * B[j]
            sg += JbT[i, j] * G[j]
        mu[i] = sb - LJ[i]
        p[i] = sg
    return math.sqrt(emin)


# --------------------------------------------------------------------------------------------
# batch wrappers (leading axis N)

@njit(**_OPT)
def b_frames(K, Q, out):
    N, n = Q.shape
    for k in range(N):
        chain(K, Q[k], out[k])


@njit(**_OPT)
def b_xj(K, Q, X, J, want_x, want_j, geometric):
    N, n = Q.shape
    T = np.empty((n + 1, 4, 4))
    Jg = np.empty((6, n))
    for k in range(N):
        chain(K, Q[k], T)
        if want_x:
            opspace_x(K, T, Q[k], X[k])
        if want_j:
            jac_geo(T, n, Jg)
            if geometric:
                J[k] = Jg
            else:
                opspace_jac(K, T, Jg, J[k])


@njit(**_OPT)
def b_task_jac(K, Q, J):
    N, n = Q.shape
    T = np.empty((n + 1, 4, 4))
    Jg = np.empty((6, n))
    for k in range(N):
        chain(K, Q[k], T)
        jac_geo(T, n, Jg)
        task_jac(K, Jg, J[k])


@njit(**_OPT)
def b_rnea(K, Q, DQ, DDQ, gscale, out):
    N, n = Q.shape
    T = np.empty((n + 1, 4, 4))
    S6 = np.empty((n, 6))
    Iw = np.empty((n, 6, 6))
    vel = np.empty((n, 6))
    acc = np.empty((n, 6))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        rnea(K, S6, Iw, DQ[k], DDQ[k], gscale, out[k], vel, acc)


@njit(**_OPT)
def b_crba(K, Q, out):
    N, n = Q.shape
    T = np.empty((n + 1, 4, 4))
    S6 = np.empty((n, 6))
    Iw = np.empty((n, 6, 6))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, out[k])


@njit(**_OPT)
def b_coriolis(K, Q, DQ, out):
    N, n = Q.shape
    T = np.empty((n + 1, 4, 4))
    S6 = np.empty((n, 6))
    Iw = np.empty((n, 6, 6))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        coriolis(S6, Iw, DQ[k], out[k])


@njit(**_OPT)
def b_forward(K, Q, DQ, TAU, out):
    N, n = Q.shape
    T = np.empty((n + 1, 4, 4))
    S6 = np.empty((n, 6))
    Iw = np.empty((n, 6, 6))
    A = np.empty((n, n))
    h = np.empty(n)
    rhs = np.empty(n)
    zero = np.zeros(n)
    vel = np.empty((n, 6))
    acc = np.empty((n, 6))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, A)
        rnea(K, S6, Iw, DQ[k], zero, 1.0, h, vel, acc)
        for i in range(n):
            rhs[i] = TAU[k, i] - h[i]
        chol_solve(A, rhs, out[k])


@njit(**_OPT)
def b_energy(K, Q, DQ, out):
    """out[k] = (kinetic, potential); potential = -sum m g . c (zero at the world origin)."""
    N, n = Q.shape
    mass, com, g = K[2], K[3], K[6]
    T = np.empty((n + 1, 4, 4))
    S6 = np.empty((n, 6))
    Iw = np.empty((n, 6, 6))
    A = np.empty((n, n))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, A)
        ke = 0.0
        for i in range(n):
            for j in range(n):
                ke += 0.5 * DQ[k, i] * A[i, j] * DQ[k, j]
        pe = 0.0
        for j in range(n):
            for r in range(3):
                c = (T[j, r, 0] * com[j, 0] + T[j, r, 1] * com[j, 1] + T[j, r, 2] * com[j, 2] +
                     T[j, r, 3])
                pe -= mass[j] * g[r] * c
        out[k, 0] = ke
        out[k, 1] = pe


@njit(**_OPT)
def b_opspace(K, Q, DQ, damping, LAM, MU, PP, SMIN):
    N, n = Q.shape
    m = LAM.shape[1]
    T = np.empty((n + 1, 4, 4))
    S6 = np.empty((n, 6))
    Iw = np.empty((n, 6, 6))
    A = np.empty((n, n))
    B = np.empty(n)
    G = np.empty(n)
    zero = np.zeros(n)
    vel = np.empty((n, 6))
    acc = np.empty((n, 6))
    Jg = np.empty((6, n))
    J = np.empty((m, n))
    Jd = np.empty(m)
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, A)
        rnea(K, S6, Iw, zero, zero, 1.0, G, vel, acc)
        rnea(K, S6, Iw, DQ[k], zero, 0.0, B, vel, acc)
        jac_geo(T, n, Jg)
        task_jac(K, Jg, J)
        tip_bias(K, T, n, vel, acc, Jd)
        SMIN[k] = opspace(J, A, B, G, Jd, damping, LAM[k], MU[k], PP[k])
