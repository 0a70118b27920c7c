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

from . import _warm
from .checks import VALUE_MAX
from .model import has_angle as opspace_has_angle

# fastmath "contract" only: a * b + c may become one fused multiply-add (one rounding
# instead of two; no other reassociation, NaN and inf as IEEE): a servo tick takes about 11 %
# less (interleaved, best of 8: proj3 26.3 -> 23.3 ms for 20 s); results move by an ulp or so,
# and two compilations of the same sum (a kernel inlined in two places) may differ by that
_OPT = dict(cache=True, fastmath={"contract"}, nogil=True, error_model="numpy")
_INL = dict(_OPT, inline="always")      # tiny helpers: inlined into their callers
# A larger helper shared by several kernels (the chain, the Jacobians, x, the tip bias) is a
# _RAW function of arrays, compiled once, behind an _INL wrapper that unpacks the model:
# numba types an inlined body again at every call site, and with all of them inlined the
# cold compile took 30 CPU-s instead of 20 (the run time is the same).
# kernels that allocate nothing run without the runtime's reference counting: in the servo
# loop the atomic reference-count updates on array views cost more than the arithmetic
_RAW = dict(_OPT, _nrt=False)

OP_POSITION_ANGLE = 0      # rows: selected position axes, then (optionally) w . q
OP_POSITION_QUATERNION = 1  # rows: selected position axes, then quaternion w, x, y, z


def pack(model):
    """The tuple of arrays the kernels take, built once per :class:`pumasim.model.Model`."""
    optype = OP_POSITION_QUATERNION if model.opspace == "position_quaternion" else \
        OP_POSITION_ANGLE
    has_angle = 1 if opspace_has_angle(model.opspace) else 0
    w = model.angle_weights if has_angle else np.zeros(model.dof)

    def ro(a):              # every model the same kernel types: read-only contiguous float64
        a = np.array(a, np.float64, order="C")
        a.setflags(write=False)
        return a
    return (ro(model.placement), ro(model.tool), ro(model.mass), ro(model.com),
            ro(model.inertia), ro(model.armature), ro(model.gravity), ro(model.selection),
            ro(w), optype, has_angle)


# --------------------------------------------------------------------------------------------
# kinematics

@njit(**_INL)
def chain(K, q, T):
    """T[j] = pose of moving joint j's frame (j < n), T[n] = tip frame E. T: (n+1, 4, 4)."""
    _chain(K[0], K[1], q, T)


@njit(**_RAW)
def _chain(P, tool, q, T):
    n = q.shape[0]
    for j in range(n):
        c = math.cos(q[j])
        s = math.sin(q[j])
        # T[j] = T[j-1] @ P[j] @ Rz(q_j): rows of T[j-1] @ P[j], then the rotation about z
        for r in range(3):
            if j == 0:
                m0, m1, m2, m3 = P[0, r, 0], P[0, r, 1], P[0, r, 2], P[0, r, 3]
            else:
                a0, a1, a2 = T[j - 1, r, 0], T[j - 1, r, 1], T[j - 1, r, 2]
                m0 = a0 * P[j, 0, 0] + a1 * P[j, 1, 0] + a2 * P[j, 2, 0]
                m1 = a0 * P[j, 0, 1] + a1 * P[j, 1, 1] + a2 * P[j, 2, 1]
                m2 = a0 * P[j, 0, 2] + a1 * P[j, 1, 2] + a2 * P[j, 2, 2]
                m3 = a0 * P[j, 0, 3] + a1 * P[j, 1, 3] + a2 * P[j, 2, 3] + T[j - 1, r, 3]
            T[j, r, 0] = c * m0 + s * m1
            T[j, r, 1] = -s * m0 + c * m1
            T[j, r, 2] = m2
            T[j, r, 3] = m3
        T[j, 3, 0], T[j, 3, 1], T[j, 3, 2], T[j, 3, 3] = 0.0, 0.0, 0.0, 1.0
    for r in range(3):
        a0, a1, a2 = T[n - 1, r, 0], T[n - 1, r, 1], T[n - 1, r, 2]
        for cc in range(4):
            T[n, r, cc] = a0 * tool[0, cc] + a1 * tool[1, cc] + a2 * tool[2, cc]
        T[n, r, 3] += T[n - 1, r, 3]
    T[n, 3, 0], T[n, 3, 1], T[n, 3, 2], T[n, 3, 3] = 0.0, 0.0, 0.0, 1.0


@njit(**_INL)
def _mul4(A, B, out):
    for r in range(3):
        for c in range(4):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]
        out[r, 3] += A[r, 3]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(**_RAW)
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


@njit(**_INL)
def _quat(T, i):
    """Unit quaternion (w, x, y, z) of the rotation of pose T[i], w >= 0 (Shepperd)."""
    r00, r01, r02 = T[i, 0, 0], T[i, 0, 1], T[i, 0, 2]
    r10, r11, r12 = T[i, 1, 0], T[i, 1, 1], T[i, 1, 2]
    r20, r21, r22 = T[i, 2, 0], T[i, 2, 1], T[i, 2, 2]
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2.0
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2.0
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2.0
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    nrm = math.sqrt(w * w + x * x + y * y + z * z)
    return w / nrm, x / nrm, y / nrm, z / nrm


@njit(**_OPT)
def b_quat(R, out):
    """out[i] = :func:`_quat` of rotation matrix R[i] (R: (N, >=3, >=3), out: (N, 4))."""
    for i in range(R.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _quat(R, i)


@njit(**_INL)
def opspace_x(K, T, q, x):
    """Operational-space coordinates of the tip."""
    _opspace_x(K[7], K[8], K[9], K[10], T, q, x)


@njit(**_RAW)
def _opspace_x(S, w, optype, has_angle, T, q, x):
    n = q.shape[0]
    k = S.shape[0]
    for i in range(k):
        x[i] = S[i, 0] * T[n, 0, 3] + S[i, 1] * T[n, 1, 3] + S[i, 2] * T[n, 2, 3]
    if optype == OP_POSITION_QUATERNION:
        x[k], x[k + 1], x[k + 2], x[k + 3] = _quat(T, n)
    elif has_angle:
        a = 0.0
        for j in range(n):
            a += w[j] * q[j]
        x[k] = a


@njit(**_INL)
def task_jac(K, Jg, J):
    """Task Jacobian used by the controllers (m_task x n): selected linear rows, then the
    angular velocity (quaternion modes) or the angle-weight row."""
    _task_jac(K[7], K[8], K[9], K[10], Jg, J)


@njit(**_RAW)
def _task_jac(S, w, optype, has_angle, Jg, J):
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


@njit(**_INL)
def opspace_jac(K, T, Jg, J):
    """dx/dq (m x n), consistent with opspace_x (quaternion rows = E(Q) Jw / 2)."""
    _opspace_jac(K[7], K[8], K[9], K[10], T, Jg, J)


@njit(**_RAW)
def _opspace_jac(S, w, optype, has_angle, T, Jg, J):
    n = Jg.shape[1]
    k = S.shape[0]
    if optype != OP_POSITION_QUATERNION:
        _task_jac(S, w, optype, has_angle, Jg, J)
        return
    for i in range(k):
        for j in range(n):
            J[i, j] = S[i, 0] * Jg[0, j] + S[i, 1] * Jg[1, j] + S[i, 2] * Jg[2, j]
    qw, qx, qy, qz = _quat(T, n)
    for j in range(n):                      # 0.5 E(Q) Jw (E: see task_error)
        w0, w1, w2 = Jg[3, j], Jg[4, j], Jg[5, j]
        J[k, j] = 0.5 * (-qx * w0 - qy * w1 - qz * w2)
        J[k + 1, j] = 0.5 * (qw * w0 + qz * w1 - qy * w2)
        J[k + 2, j] = 0.5 * (-qz * w0 + qw * w1 + qx * w2)
        J[k + 3, j] = 0.5 * (qy * w0 - qx * w1 + qw * w2)


# --------------------------------------------------------------------------------------------
# spatial quantities

@njit(**_INL)
def spatial(K, T, n, S6, Iw):
    """Joint axes and compact body inertias in the world frame (see :func:`_spatial`)."""
    _spatial(K[2], K[3], K[4], T, n, S6, Iw)


@njit(**_RAW)
def _spatial(mass, com, Ic, T, n, S6, Iw):
    """Joint axes S6[j] = (z_j, o_j x z_j) and body inertias Iw[j] in the world frame, in the
    compact form Iw[j] = (m, h = m c, Ixx, Iyy, Izz, Ixy, Ixz, Iyz) of the 6x6 spatial inertia
    [[Ibar, [h]x], [[h]x^T, m 1]] about the world origin, Ibar = R Ic R^T + m (|c|^2 1 - c c^T).
    Iw: (n, 10)."""
    for j in range(n):
        zx, zy, zz = T[j, 0, 2], T[j, 1, 2], T[j, 2, 2]
        ox, oy, oz = T[j, 0, 3], T[j, 1, 3], T[j, 2, 3]
        S6[j, 0], S6[j, 1], S6[j, 2] = zx, zy, zz
        S6[j, 3] = oy * zz - oz * zy
        S6[j, 4] = oz * zx - ox * zz
        S6[j, 5] = ox * zy - oy * zx
        m = mass[j]
        c0 = T[j, 0, 0] * com[j, 0] + T[j, 0, 1] * com[j, 1] + T[j, 0, 2] * com[j, 2] + ox
        c1 = T[j, 1, 0] * com[j, 0] + T[j, 1, 1] * com[j, 1] + T[j, 1, 2] * com[j, 2] + oy
        c2 = T[j, 2, 0] * com[j, 0] + T[j, 2, 1] * com[j, 1] + T[j, 2, 2] * com[j, 2] + oz
        # B = R Ic (rows), then Ibar = B R^T - m c c^T + m |c|^2 1
        b00 = T[j, 0, 0] * Ic[j, 0, 0] + T[j, 0, 1] * Ic[j, 1, 0] + T[j, 0, 2] * Ic[j, 2, 0]
        b01 = T[j, 0, 0] * Ic[j, 0, 1] + T[j, 0, 1] * Ic[j, 1, 1] + T[j, 0, 2] * Ic[j, 2, 1]
        b02 = T[j, 0, 0] * Ic[j, 0, 2] + T[j, 0, 1] * Ic[j, 1, 2] + T[j, 0, 2] * Ic[j, 2, 2]
        b10 = T[j, 1, 0] * Ic[j, 0, 0] + T[j, 1, 1] * Ic[j, 1, 0] + T[j, 1, 2] * Ic[j, 2, 0]
        b11 = T[j, 1, 0] * Ic[j, 0, 1] + T[j, 1, 1] * Ic[j, 1, 1] + T[j, 1, 2] * Ic[j, 2, 1]
        b12 = T[j, 1, 0] * Ic[j, 0, 2] + T[j, 1, 1] * Ic[j, 1, 2] + T[j, 1, 2] * Ic[j, 2, 2]
        b20 = T[j, 2, 0] * Ic[j, 0, 0] + T[j, 2, 1] * Ic[j, 1, 0] + T[j, 2, 2] * Ic[j, 2, 0]
        b21 = T[j, 2, 0] * Ic[j, 0, 1] + T[j, 2, 1] * Ic[j, 1, 1] + T[j, 2, 2] * Ic[j, 2, 1]
        b22 = T[j, 2, 0] * Ic[j, 0, 2] + T[j, 2, 1] * Ic[j, 1, 2] + T[j, 2, 2] * Ic[j, 2, 2]
        cc = c0 * c0 + c1 * c1 + c2 * c2
        Iw[j, 0] = m
        Iw[j, 1], Iw[j, 2], Iw[j, 3] = m * c0, m * c1, m * c2
        Iw[j, 4] = b00 * T[j, 0, 0] + b01 * T[j, 0, 1] + b02 * T[j, 0, 2] + m * (cc - c0 * c0)
        Iw[j, 5] = b10 * T[j, 1, 0] + b11 * T[j, 1, 1] + b12 * T[j, 1, 2] + m * (cc - c1 * c1)
        Iw[j, 6] = b20 * T[j, 2, 0] + b21 * T[j, 2, 1] + b22 * T[j, 2, 2] + m * (cc - c2 * c2)
        Iw[j, 7] = b00 * T[j, 1, 0] + b01 * T[j, 1, 1] + b02 * T[j, 1, 2] - m * c0 * c1
        Iw[j, 8] = b00 * T[j, 2, 0] + b01 * T[j, 2, 1] + b02 * T[j, 2, 2] - m * c0 * c2
        Iw[j, 9] = b10 * T[j, 2, 0] + b11 * T[j, 2, 1] + b12 * T[j, 2, 2] - m * c1 * c2


# Row-indexed helpers: they read and write rows of 2-D arrays instead of taking row views,
# because every array view costs an atomic reference-count pair in compiled code; in the
# servo loop those pairs, not the arithmetic, were most of the time.

@njit(**_INL)
def _ixm(I, V):
    """I V for a compact inertia I = (m, hx, hy, hz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz) and a
    motion V = (w, v_O), in scalars: (Ibar w + h x v_O, m v_O - h x w)."""
    m, hx, hy, hz, ixx, iyy, izz, ixy, ixz, iyz = I
    w0, w1, w2, u0, u1, u2 = V
    return (ixx * w0 + ixy * w1 + ixz * w2 + hy * u2 - hz * u1,
            ixy * w0 + iyy * w1 + iyz * w2 + hz * u0 - hx * u2,
            ixz * w0 + iyz * w1 + izz * w2 + hx * u1 - hy * u0,
            m * u0 - (hy * w2 - hz * w1),
            m * u1 - (hz * w0 - hx * w2),
            m * u2 - (hx * w1 - hy * w0))


@njit(**_INL)
def _imv(Iw, j, V, i, O, o):
    """O[o] = I_j V[i] for the compact inertia Iw[j] and a motion V[i] (:func:`_ixm`)."""
    I = (Iw[j, 0], Iw[j, 1], Iw[j, 2], Iw[j, 3], Iw[j, 4], Iw[j, 5], Iw[j, 6], Iw[j, 7],
         Iw[j, 8], Iw[j, 9])
    O[o, 0], O[o, 1], O[o, 2], O[o, 3], O[o, 4], O[o, 5] = _ixm(
        I, (V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]))


@njit(**_INL)
def _crm(V, i, M, k, O, o):
    """Motion cross product O[o] = V[i] x M[k]."""
    v0, v1, v2, v3, v4, v5 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
    m0, m1, m2, m3, m4, m5 = M[k, 0], M[k, 1], M[k, 2], M[k, 3], M[k, 4], M[k, 5]
    O[o, 0] = v1 * m2 - v2 * m1
    O[o, 1] = v2 * m0 - v0 * m2
    O[o, 2] = v0 * m1 - v1 * m0
    O[o, 3] = v1 * m5 - v2 * m4 + v4 * m2 - v5 * m1
    O[o, 4] = v2 * m3 - v0 * m5 + v5 * m0 - v3 * m2
    O[o, 5] = v0 * m4 - v1 * m3 + v3 * m1 - v4 * m0


@njit(**_INL)
def _crf(V, i, F, k, O, o):
    """Force cross product O[o] = V[i] x* F[k]."""
    v0, v1, v2, v3, v4, v5 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
    f0, f1, f2, f3, f4, f5 = F[k, 0], F[k, 1], F[k, 2], F[k, 3], F[k, 4], F[k, 5]
    O[o, 0] = v1 * f2 - v2 * f1 + v4 * f5 - v5 * f4
    O[o, 1] = v2 * f0 - v0 * f2 + v5 * f3 - v3 * f5
    O[o, 2] = v0 * f1 - v1 * f0 + v3 * f4 - v4 * f3
    O[o, 3] = v1 * f5 - v2 * f4
    O[o, 4] = v2 * f3 - v0 * f5
    O[o, 5] = v0 * f4 - v1 * f3


@njit(**_INL)
def _dot6(A, i, B, k):
    return (A[i, 0] * B[k, 0] + A[i, 1] * B[k, 1] + A[i, 2] * B[k, 2] + A[i, 3] * B[k, 3] +
            A[i, 4] * B[k, 4] + A[i, 5] * B[k, 5])


# --------------------------------------------------------------------------------------------
# dynamics

@njit(**_INL)
def rnea(K, S6, Iw, dq, ddq, gscale, tau, vel, acc, f):
    """Recursive Newton-Euler (see :func:`_rnea`)."""
    _rnea(K[5], K[6], S6, Iw, dq, ddq, gscale, tau, vel, acc, f)


@njit(**_RAW)
def _rnea(arm, g, S6, Iw, dq, ddq, gscale, tau, vel, acc, f):
    """Recursive Newton-Euler: tau = A(q) ddq + B(q, dq) + gscale * G(q), motor inertia
    included. vel / acc (n, 6) receive each body's spatial velocity and acceleration (the
    acceleration with gravity removed when gscale = 0). f: (n + 2, 6) scratch.
    ddq None: ddq = 0 (the bias B + gscale G); vel and acc None: not kept. The servo
    loop's physics wants only the bias, 4 times a tick: this variant (a compile of its own,
    the same code with those terms pruned) saves about a tenth of the tick.
    The body's velocity and acceleration are carried in scalars from body to body: written
    with array rows, every store could alias the next load and the compiled code re-read
    them (this kernel took twice as long)."""
    n = dq.shape[0]
    v0, v1, v2, v3, v4, v5 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    a0, a1, a2 = 0.0, 0.0, 0.0
    a3, a4, a5 = -gscale * g[0], -gscale * g[1], -gscale * g[2]
    for j in range(n):
        s0, s1, s2, s3, s4, s5 = S6[j, 0], S6[j, 1], S6[j, 2], S6[j, 3], S6[j, 4], S6[j, 5]
        qd = dq[j]
        qdd = 0.0 if ddq is None else ddq[j]
        if j == 0:
            v0, v1, v2, v3, v4, v5 = s0 * qd, s1 * qd, s2 * qd, s3 * qd, s4 * qd, s5 * qd
        else:
            v0, v1, v2 = v0 + s0 * qd, v1 + s1 * qd, v2 + s2 * qd
            v3, v4, v5 = v3 + s3 * qd, v4 + s4 * qd, v5 + s5 * qd
        # c = v x S (motion cross product), then a += S ddq + c dq
        c0 = v1 * s2 - v2 * s1
        c1 = v2 * s0 - v0 * s2
        c2 = v0 * s1 - v1 * s0
        c3 = v1 * s5 - v2 * s4 + v4 * s2 - v5 * s1
        c4 = v2 * s3 - v0 * s5 + v5 * s0 - v3 * s2
        c5 = v0 * s4 - v1 * s3 + v3 * s1 - v4 * s0
        a0 += c0 * qd if ddq is None else s0 * qdd + c0 * qd
        a1 += c1 * qd if ddq is None else s1 * qdd + c1 * qd
        a2 += c2 * qd if ddq is None else s2 * qdd + c2 * qd
        a3 += c3 * qd if ddq is None else s3 * qdd + c3 * qd
        a4 += c4 * qd if ddq is None else s4 * qdd + c4 * qd
        a5 += c5 * qd if ddq is None else s5 * qdd + c5 * qd
        if vel is not None:
            vel[j, 0], vel[j, 1], vel[j, 2], vel[j, 3], vel[j, 4], vel[j, 5] = \
                v0, v1, v2, v3, v4, v5
        if acc is not None:
            acc[j, 0], acc[j, 1], acc[j, 2], acc[j, 3], acc[j, 4], acc[j, 5] = \
                a0, a1, a2, a3, a4, a5
        I = (Iw[j, 0], Iw[j, 1], Iw[j, 2], Iw[j, 3], Iw[j, 4], Iw[j, 5], Iw[j, 6], Iw[j, 7],
             Iw[j, 8], Iw[j, 9])
        p0, p1, p2, p3, p4, p5 = _ixm(I, (a0, a1, a2, a3, a4, a5))      # I a
        h0, h1, h2, h3, h4, h5 = _ixm(I, (v0, v1, v2, v3, v4, v5))      # I v
        # f_j = I a + v x* (I v) (as _crf)
        f[j, 0] = p0 + (v1 * h2 - v2 * h1 + v4 * h5 - v5 * h4)
        f[j, 1] = p1 + (v2 * h0 - v0 * h2 + v5 * h3 - v3 * h5)
        f[j, 2] = p2 + (v0 * h1 - v1 * h0 + v3 * h4 - v4 * h3)
        f[j, 3] = p3 + (v1 * h5 - v2 * h4)
        f[j, 4] = p4 + (v2 * h3 - v0 * h5)
        f[j, 5] = p5 + (v0 * h4 - v1 * h3)
    # backward pass: F = the force across joint j (body j and every body after it)
    F0, F1, F2, F3, F4, F5 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for j in range(n - 1, -1, -1):
        if j == n - 1:
            F0, F1, F2, F3, F4, F5 = f[j, 0], f[j, 1], f[j, 2], f[j, 3], f[j, 4], f[j, 5]
        else:
            F0, F1, F2 = f[j, 0] + F0, f[j, 1] + F1, f[j, 2] + F2
            F3, F4, F5 = f[j, 3] + F3, f[j, 4] + F4, f[j, 5] + F5
        tau[j] = (S6[j, 0] * F0 + S6[j, 1] * F1 + S6[j, 2] * F2 + S6[j, 3] * F3 +
                  S6[j, 4] * F4 + S6[j, 5] * F5)
        if ddq is not None:
            tau[j] += arm[j] * ddq[j]


@njit(**_INL)
def gravity_torque(K, S6, Iw, G):
    """G(q): the RNEA at dq = ddq = 0 (see :func:`_gravity`)."""
    _gravity(K[6], S6, Iw, G)


@njit(**_RAW)
def _gravity(g, S6, Iw, G):
    """G(q) = rnea(..., dq = 0, ddq = 0, gscale = 1), without the terms that vanish there:
    every body accelerates at -g with no velocity, so body j's force is
    (h_j x (-g), m_j (-g)). The same numbers as the full RNEA, which adds exact zeros to
    them (only the sign of a zero can differ). A servo tick's law needs G, and the full RNEA
    cost about 8 % of the tick."""
    n = G.shape[0]
    a3, a4, a5 = -g[0], -g[1], -g[2]
    F0, F1, F2, F3, F4, F5 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for j in range(n - 1, -1, -1):
        m, hx, hy, hz = Iw[j, 0], Iw[j, 1], Iw[j, 2], Iw[j, 3]
        p0 = hy * a5 - hz * a4
        p1 = hz * a3 - hx * a5
        p2 = hx * a4 - hy * a3
        p3, p4, p5 = m * a3, m * a4, m * a5
        if j == n - 1:
            F0, F1, F2, F3, F4, F5 = p0, p1, p2, p3, p4, p5
        else:
            F0, F1, F2, F3, F4, F5 = p0 + F0, p1 + F1, p2 + F2, p3 + F3, p4 + F4, p5 + F5
        G[j] = (S6[j, 0] * F0 + S6[j, 1] * F1 + S6[j, 2] * F2 + S6[j, 3] * F3 +
                S6[j, 4] * F4 + S6[j, 5] * F5)


@njit(**_INL)
def crba(K, S6, Iw, A, Ic):
    """Composite-rigid-body mass matrix (see :func:`_crba`)."""
    _crba(K[5], S6, Iw, A, Ic)


@njit(**_RAW)
def _crba(arm, S6, Iw, A, Ic):
    """Composite-rigid-body mass matrix (motor inertia on the diagonal). Ic: (n + 1, 10)
    scratch (composite inertias, compact form; row n holds the force S_j -> F)."""
    n = A.shape[0]
    for j in range(n):
        for r in range(10):
            Ic[j, r] = Iw[j, r]
    for j in range(n - 1, -1, -1):
        _imv(Ic, j, S6, j, Ic, n)           # row n (first 6 entries): F = Ic_j S_j
        A[j, j] = _dot6(S6, j, Ic, n) + arm[j]
        for i in range(j):
            A[i, j] = _dot6(S6, i, Ic, n)
            A[j, i] = A[i, j]
        if j > 0:
            for r in range(10):
                Ic[j - 1, r] += Ic[j, r]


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
        _crm(v, j, S6, j, Sd, j)
    for i in range(n):
        for j in range(n):
            C[i, j] = 0.0
    X = np.empty((3, 6))                    # rows: I_b dS_j, I_b S_j, v_b x* I_b S_j
    for b in range(n):
        for j in range(b + 1):
            _imv(Iw, b, Sd, j, X, 0)
            _imv(Iw, b, S6, j, X, 1)
            _crf(v, b, X, 1, X, 2)
            for r in range(6):
                X[0, r] += X[2, r]
            for i in range(b + 1):
                C[i, j] += _dot6(S6, i, X, 0)


@njit(**_INL)
def tip_bias(K, T, n, vel, acc, out):
    """Task-space bias acceleration dJ/dt dq of the tip (task rows, as task_jac), from the
    last body's spatial velocity and its acceleration at ddq = 0 without gravity."""
    _tip_bias(K[7], K[9], T, n, vel, acc, out)


@njit(**_RAW)
def _tip_bias(S, optype, T, n, vel, acc, out):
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


@njit(**_RAW)
def chol_solve(A, b, out, L):
    """Solve A out = b for a symmetric positive-definite A (small, in place of a LAPACK call).
    L: (n, n + 1) scratch (the factor, then y in its last column)."""
    n = A.shape[0]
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
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * L[k, n]
        L[i, n] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = L[i, n]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@njit(**_RAW)
def sym_eig(S, e, V, Wk):
    """Eigen-decomposition S = V diag(e) V^T of a small symmetric matrix by cyclic Jacobi
    rotations (no allocation; exact to rounding for the m <= 7 matrices used here).
    Wk: (m, m) scratch."""
    m = S.shape[0]
    scale = 0.0
    for i in range(m):
        for j in range(m):
            Wk[i, j] = S[i, j]
            V[i, j] = 1.0 if i == j else 0.0
            scale += S[i, j] * S[i, j]
    for _ in range(60):
        off = 0.0
        for i in range(m):
            for j in range(i + 1, m):
                off += Wk[i, j] * Wk[i, j]
        if off <= 1e-32 * scale:
            break
        for p in range(m):
            for q in range(p + 1, m):
                apq = Wk[p, q]
                if apq == 0.0:
                    continue
                theta = (Wk[q, q] - Wk[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):          # columns p, q
                    akp, akq = Wk[k, p], Wk[k, q]
                    Wk[k, p] = c * akp - s * akq
                    Wk[k, q] = s * akp + c * akq
                for k in range(m):          # rows p, q
                    apk, aqk = Wk[p, k], Wk[q, k]
                    Wk[p, k] = c * apk - s * aqk
                    Wk[q, k] = s * apk + c * aqk
                for k in range(m):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(m):
        e[i] = Wk[i, i]


@njit(**_RAW)
def opspace(J, A, B, G, Jdqd, damping, Lam, mu, p, OM, OV):
    """Operational-space terms (Khatib): Lambda = (J A^-1 J^T)^-1, mu = Jbar^T B - Lambda
    dJ dq, p = Jbar^T G with Jbar = A^-1 J^T Lambda. Near a singularity (smallest eigenvalue
    of Lambda^-1 = V diag(e) V^T below damping^2) Lambda is the damped inverse
    V diag(e / (e^2 + d^2)) V^T with d^2 = damping^4 - e_min^2, so that no eigenvalue of
    Lambda exceeds 1 / damping^2 (docs/simulator.md). Returns the smallest singular value
    of J A^-1/2 (the square root of Lambda^-1's smallest eigenvalue).
    OM (6, P, P), OV (3, P), P = max(n, m) + 1: scratch (nothing is allocated)."""
    m, n = J.shape
    Ainv, JAi, Li, V, Wk, L = OM[0], OM[1], OM[2], OM[3], OM[4], OM[5]
    e, unit, col = OV[0], OV[1], OV[2]
    for j in range(n):                      # A^-1, column by column
        for i in range(n):
            unit[i] = 1.0 if i == j else 0.0
        chol_solve(A, unit[:n], col[:n], L[:n, :n + 1])
        for i in range(n):
            Ainv[i, j] = col[i]
    for i in range(m):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += J[i, k] * Ainv[k, j]
            JAi[i, j] = s
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += JAi[i, k] * J[j, k]
            Li[i, j] = s
            Li[j, i] = s
    sym_eig(Li[:m, :m], e[:m], V[:m, :m], Wk[:m, :m])
    emin = e[0]
    for k in range(1, m):
        emin = min(emin, e[k])
    emin = max(emin, 0.0)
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
    for i in range(m):
        sb = 0.0
        sg = 0.0
        sj = 0.0
        for k in range(m):
            sj += Lam[i, k] * Jdqd[k]
        for j in range(n):
            jb = 0.0
            for k in range(m):
                jb += Lam[i, k] * JAi[k, j]
            sb += jb * B[j]
            sg += jb * G[j]
        mu[i] = sb - sj
        p[i] = sg
    return math.sqrt(emin)


@njit(**_OPT)
def dyn_work(n):
    """Scratch of the dynamics kernels for n joints: (T, S6, Iw, Ic, A, h, vel, acc, f, zero,
    rhs, L), allocated once per loop."""
    return (np.empty((n + 1, 4, 4)), np.empty((n, 6)), np.empty((n, 10)),
            np.empty((n + 1, 10)), np.empty((n, n)), np.empty(n), np.empty((n, 6)),
            np.empty((n, 6)), np.empty((n + 2, 6)), np.zeros(n), np.empty(n),
            np.empty((n, n + 1)))


# --------------------------------------------------------------------------------------------
# batch wrappers (leading axis N): the Robot's entry points

def pack_flat(K):
    """The model tuple ``K`` (:func:`pack`) as one read-only float64 array, which is what the
    Robot's calls pass across the Python-to-compiled boundary (one array is unboxed in about
    a fifth of the time of the eleven members): a header (n, rows of the selection, optype,
    has_angle, placements, columns of the selection), then the arrays of K in its order;
    :func:`unpack` rebuilds K, with the same types, inside the kernel."""
    P, tool, mass, com, inertia, arm, g, sel, w, optype, has_angle = K
    head = np.array([mass.shape[0], sel.shape[0], optype, has_angle, P.shape[0],
                     sel.shape[1], 0, 0], float)
    Kf = np.concatenate([head] + [np.ravel(np.asarray(a, float)) for a in K[:9]])
    Kf.setflags(write=False)
    return Kf


@njit(**_INL)
def unpack(Kf):
    """The model tuple K from :func:`pack_flat`'s array (views, no copies)."""
    n, k, npl, kc = int(Kf[0]), int(Kf[1]), int(Kf[4]), int(Kf[5])
    o = 8
    P = Kf[o:o + 16 * npl].reshape((npl, 4, 4))
    o += 16 * npl
    tool = Kf[o:o + 16].reshape((4, 4))
    o += 16
    mass = Kf[o:o + n]
    o += n
    com = Kf[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    inertia = Kf[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    arm = Kf[o:o + n]
    o += n
    g = Kf[o:o + 3]
    o += 3
    sel = Kf[o:o + k * kc].reshape((k, kc))
    o += k * kc
    w = Kf[o:o + n]
    return (P, tool, mass, com, inertia, arm, g, sel, w, int(Kf[2]), int(Kf[3]))


@njit(**_INL)
def _finite(A):
    """Every entry of the 2-D array A finite and within +-VALUE_MAX (the Robot's fast path
    leaves this check to the kernel: a kernel returns 1 without computing when it fails,
    and the Robot then validates in Python, checks.check_vec, for the error message)."""
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            if not abs(A[i, j]) <= VALUE_MAX:       # (False for NaN too)
                return False
    return True


@njit(**_OPT)
def b_frames(Kf, Q, out):
    if not _finite(Q):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    for k in range(N):
        chain(K, Q[k], out[k])
    return 0


@njit(**_OPT)
def b_xj(Kf, Q, X, J, want_x, want_j, geometric):
    if not _finite(Q):
        return 1
    n = Q.shape[1]
    buf = np.empty(16 * (n + 1) + 6 * n)
    _b_xj(unpack(Kf), Q, X, J, want_x, want_j, geometric,
          buf[:16 * (n + 1)].reshape((n + 1, 4, 4)), buf[16 * (n + 1):].reshape((6, n)))
    return 0


@njit(**_RAW)
def _b_xj(K, Q, X, J, want_x, want_j, geometric, T, Jg):
    N, n = Q.shape
    for k in range(N):
        chain(K, Q[k], T)
        if want_x:
            opspace_x(K, T, Q[k], X[k])
        if want_j:
            if geometric:
                jac_geo(T, n, J[k])
            else:
                jac_geo(T, n, Jg)
                opspace_jac(K, T, Jg, J[k])


@njit(**_OPT)
def b_task_jac(Kf, Q, J):
    if not _finite(Q):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    T = np.empty((n + 1, 4, 4))
    Jg = np.empty((6, n))
    for k in range(N):
        chain(K, Q[k], T)
        jac_geo(T, n, Jg)
        task_jac(K, Jg, J[k])
    return 0


@njit(**_OPT)
def b_rnea(Kf, Q, DQ, DDQ, gscale, out):
    if not (_finite(Q) and _finite(DQ) and _finite(DDQ)):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    T, S6, Iw = np.empty((n + 1, 4, 4)), np.empty((n, 6)), np.empty((n, 10))
    vel, acc, f = np.empty((n, 6)), np.empty((n, 6)), np.empty((n + 2, 6))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        rnea(K, S6, Iw, DQ[k], DDQ[k], gscale, out[k], vel, acc, f)
    return 0


@njit(**_OPT)
def b_crba(Kf, Q, out):
    if not _finite(Q):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    T, S6, Iw = np.empty((n + 1, 4, 4)), np.empty((n, 6)), np.empty((n, 10))
    Ic = np.empty((n + 1, 10))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, out[k], Ic)
    return 0


@njit(**_OPT)
def b_coriolis(Kf, Q, DQ, out):
    if not (_finite(Q) and _finite(DQ)):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    T, S6, Iw = np.empty((n + 1, 4, 4)), np.empty((n, 6)), np.empty((n, 10))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        coriolis(S6, Iw, DQ[k], out[k])
    return 0


@njit(**_OPT)
def b_forward(Kf, Q, DQ, TAU, out):
    if not (_finite(Q) and _finite(DQ) and _finite(TAU)):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    T, S6, Iw, Ic, A, h, vel, acc, f, zero, rhs, L = dyn_work(n)
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, A, Ic)
        rnea(K, S6, Iw, DQ[k], zero, 1.0, h, vel, acc, f)
        for i in range(n):
            rhs[i] = TAU[k, i] - h[i]
        chol_solve(A, rhs, out[k], L)
    return 0


@njit(**_OPT)
def b_energy(Kf, Q, DQ, out):
    """out[k] = (kinetic, potential); potential = -sum m g . c (zero at the world origin)."""
    if not (_finite(Q) and _finite(DQ)):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    mass, com, g = K[2], K[3], K[6]
    T, S6, Iw = np.empty((n + 1, 4, 4)), np.empty((n, 6)), np.empty((n, 10))
    Ic = np.empty((n + 1, 10))
    A = np.empty((n, n))
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, A, Ic)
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
    return 0


@njit(**_OPT)
def b_opspace(Kf, Q, DQ, damping, LAM, MU, PP, SMIN):
    if not (_finite(Q) and _finite(DQ)):
        return 1
    K = unpack(Kf)
    N, n = Q.shape
    m = LAM.shape[1]
    P = max(n, m) + 1
    OM = np.empty((6, P, P))
    OV = np.empty((3, P))
    T, S6, Iw, Ic, A, h, vel, acc, f, zero, rhs, L = dyn_work(n)
    B = np.empty(n)
    G = np.empty(n)
    Jg = np.empty((6, n))
    J = np.empty((m, n))
    Jd = np.empty(m)
    for k in range(N):
        chain(K, Q[k], T)
        spatial(K, T, n, S6, Iw)
        crba(K, S6, Iw, A, Ic)
        gravity_torque(K, S6, Iw, G)
        rnea(K, S6, Iw, DQ[k], zero, 0.0, B, vel, acc, f)
        jac_geo(T, n, Jg)
        task_jac(K, Jg, J)
        tip_bias(K, T, n, vel, acc, Jd)
        SMIN[k] = opspace(J, A, B, G, Jd, damping, LAM[k], MU[k], PP[k], OM, OV)
    return 0


_warm.register("robot", b_xj, b_frames)
