"""Compiled servo loop: servo state, the built-in control laws, and the physics of one tick.

One implementation serves every caller: ``Simulator.run`` (built-in laws), the Python
controller loop (which calls :func:`physics_tick` per tick) and ``simulate_batch`` (which runs
:func:`run_ticks` for many runs on threads: the compiled loop releases the GIL).

Physics of a tick (torque held constant over the tick, ``nsub`` RK4 sub-steps):
  A(q) ddq = tau + tau_ext - B(q, dq) - G(q) + f(dq)
with friction f = -viscous dq - coulomb sign(dq) for moving joints. Static friction: at the
start of a tick every joint slower than ``V_STICK`` is a candidate to stick; it is locked
(ddq = 0) while the torque needed to hold it stays within its static friction, otherwise it
is released in the direction it is pushed. A joint whose speed changes sign inside a tick is
stopped at the end of it (the next tick decides whether it sticks). Joint stops clamp q to
[q_min, q_max] after every sub-step and remove the velocity into the stop.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

from . import _warm
from .recording import RECORD_FIELDS
from ._kernels import (OP_POSITION_QUATERNION, chain, chol_solve, crba, dyn_work, jac_geo,
                       gravity_torque, opspace, opspace_jac, opspace_x, rnea, spatial, task_jac,
                       tip_bias)

from ._kernels import _INL, _RAW      # (the same compile options: see there)

# a part of the loop that run_ticks calls through its address (pumasim.servostate): never
# called from Python, so without the wrapper that would unbox its arguments there
_PART = dict(_RAW, no_cpython_wrapper=True)

@intrinsic
def _ref(typingctx, value):
    """``_ref(v)`` in compiled code: a pointer to a copy of ``v`` (a tuple of arrays, a
    record) in the calling function's frame, valid until it returns. The loop passes its
    records to its parts (:func:`run_ticks`) by these pointers: numba passes a tuple of
    arrays as all their fields, 360 words a physics call with the model and the work
    arrays, about 6 % of a tick."""
    def codegen(context, builder, signature, args):
        data = context.data_model_manager[signature.args[0]].as_data(builder, args[0])
        slot = cgutils.alloca_once(builder, data.type)
        builder.store(data, slot)
        return slot
    return types.CPointer(value)(value), codegen


@intrinsic
def _deref(typingctx, ptr):
    """The value a pointer of :func:`_ref` points to. A new reference, as numba expects of a
    function's result (the loop's kernels run without reference counts; in a function
    with them, the array members would otherwise be released once too often)."""
    def codegen(context, builder, signature, args):
        val = context.data_model_manager[ptr.dtype].from_data(builder, builder.load(args[0]))
        if context.enable_nrt:
            context.nrt.incref(builder, ptr.dtype, val)
        return val
    return ptr.dtype(ptr), codegen


V_STICK = 1e-3          # rad/s: below this a joint may stick


@njit(cache=True, nogil=True, no_cpython_wrapper=True)
def no_dyn(q, dq, A, h, G):
    """The closed-form dynamics' stand-in in the loop's ``fns``, never called (the physics
    record's closed-form flag off); compiled for pumasim._closedform.signature() when first
    given to the loop."""
    return None


def _call_dyn(dyn, q, dq, A, h, G):
    """dyn(q, dq, A, h, G); nothing when dyn is None (python_tick's physics)."""


@overload(_call_dyn, inline="always")
def _call_dyn_impl(dyn, q, dq, A, h, G):
    if isinstance(dyn, types.NoneType):
        return lambda dyn, q, dq, A, h, G: None
    return lambda dyn, q, dq, A, h, G: dyn(q, dq, A, h, G)


def _is_function(dyn):
    """False for None (compiled away), True for a function."""


@overload(_is_function, inline="always")
def _is_function_impl(dyn):
    flag = not isinstance(dyn, types.NoneType)
    return lambda dyn: flag

# the compiled user law's state: field order of its offsets array (pumasim.servostate reads it)
STATE_FIELDS = ("t", "dt", "mode_time", "q", "dq", "qd", "dqd", "ddqd", "x", "dx", "xd",
                "dxd", "ddxd", "J", "Jx", "A", "B", "G", "Lambda", "mu", "p", "kp", "kv",
                "qmin", "qmax", "dqmax", "ddqmax", "taumax", "dxmax", "ddxmax", "wmax",
                "sbound", "data")
(F_T, F_DT, F_MT, F_Q, F_DQ, F_QD, F_DQD, F_DDQD, F_X, F_DX, F_XD, F_DXD, F_DDXD, F_J, F_JX,
 F_A, F_B, F_G, F_LAM, F_MU, F_P) = range(21)
F_DATA = len(STATE_FIELDS) - 1           # the last field: the law's own data
OK, DIVERGED, LAW_FAILED = 0, 1, 16      # LAW_FAILED + the law's own code
NOT_RUN = 2                              # simulate_batch: a run it did not start
TAU_NONFINITE = 3                        # python_tick: the torque was not finite

def work(n, m):
    """Scratch arrays of one servo loop (n joints, m op-space coordinates), allocated once so
    that the per-tick kernels allocate nothing: see the unpacking in each kernel. Plain
    Python (a tuple of arrays reaches the kernels with the same types as one built there;
    compiled, it took 1 s of the first run)."""
    return dyn_work.py_func(n) + (np.zeros(n, np.bool_), np.zeros(n), np.empty((12, n)),
            np.empty((6, n)), np.empty((m + 1, n)), np.empty((10, m + 4)), np.empty((4, n)),
            np.empty((m + 1, m + 1)), np.empty((6, max(n, m) + 1, max(n, m) + 1)),
            np.empty((3, max(n, m) + 1)), np.empty((2, n)), np.empty((2, m)), np.empty(1))


@njit(**_INL)
def _dyn(K, q, dq, W, kin, dyn, closed):
    """A and h = B + G at (q, dq) into W's A and h. kin: compute the kinematics at q (T, S6,
    Iw of W) first; False when W holds them already. closed: call the model's closed-form
    dynamics ``dyn`` (pumasim._closedform) instead, which needs no kinematics (and leaves
    W's untouched)."""
    T, S6, Iw, Ic, A, h, f = W[0], W[1], W[2], W[3], W[4], W[5], W[8]
    if closed:
        _call_dyn(dyn, q, dq, A, h, W[10])      # (G into rhs, which _accel then overwrites)
        return
    n = q.shape[0]
    if kin:
        chain(K, q, T)
        spatial(K, T, n, S6, Iw)
    crba(K, S6, Iw, A, Ic)
    rnea(K, S6, Iw, dq, None, 1.0, h, None, None, f)      # the bias only


@njit(**_INL)
def _accel(K, q, dq, tau, fr, friction, locked, pushdir, W, kin, out, dyn, closed):
    """ddq for the tick's dynamics, with locked joints held at ddq = 0 (kin, dyn, closed:
    as _dyn)."""
    A, h, rhs, L = W[4], W[5], W[10], W[11]
    n = q.shape[0]
    _dyn(K, q, dq, W, kin, dyn, closed)
    visc, coul = fr[0], fr[1]
    for j in range(n):
        f = 0.0
        if friction:
            f = -visc[j] * dq[j]
            if pushdir[j] != 0.0 and abs(dq[j]) < V_STICK:
                f -= coul[j] * pushdir[j]
            elif dq[j] > 0.0:
                f -= coul[j]
            elif dq[j] < 0.0:
                f += coul[j]
        rhs[j] = tau[j] - h[j] + f
    for j in range(n):
        if locked[j]:
            for i in range(n):
                A[i, j] = 0.0
                A[j, i] = 0.0
            A[j, j] = 1.0
            rhs[j] = 0.0
    chol_solve(A, rhs, out, L)


@njit(**_PART)
def physics_tick(Kp, Pp, q, dq, tau, fresh, Wp, dyn):
    """Advance (q, dq) in place by one tick (torque tau) of the physics record P (Physics);
    Kp, Pp, Wp point (:func:`_ref`) to the model, P and W = work(n, m). fresh: W's T, S6
    and Iw hold the kinematics at q already (the built-in law computed them this tick), so
    the first evaluation at q skips them (one of the tick's five: about a tenth of it).
    dyn: the model's closed-form dynamics (pumasim._closedform), called in place of the
    kinematics, CRBA and RNEA when P's FLAG_CLOSED_FORM is set and dyn is not None.
    Returns OK or DIVERGED."""
    K, P, W = _deref(Kp), _deref(Pp), _deref(Wp)
    fr = (P.viscous, P.coulomb, P.static, P.q_min, P.q_max)
    dt, nsub, dq_bound, friction, stops = P.dt, P.nsub, P.dq_bound, P.flags[0], P.flags[2]
    closed = P.flags[FLAG_CLOSED_FORM] and _is_function(dyn)
    n = q.shape[0]
    A, h = W[4], W[5]
    locked, pushdir, V = W[12], W[13], W[14]
    dql, dd, sgn0, qt = V[0], V[1], V[2], V[11]
    for j in range(n):
        locked[j] = False
        pushdir[j] = 0.0
    fs, qmin, qmax = fr[2], fr[3], fr[4]
    # --- static friction: decide which slow joints stick during this tick
    if friction:
        for j in range(n):
            if abs(dq[j]) < V_STICK:
                locked[j] = True
        for _ in range(n + 1):
            anyl = False
            for j in range(n):
                anyl = anyl or locked[j]
            if not anyl:
                break
            for j in range(n):
                dql[j] = 0.0 if locked[j] else dq[j]
            _accel(K, q, dql, tau, fr, True, locked, pushdir, W, not fresh, dd, dyn, closed)
            fresh = True                  # (the kinematics at q are in W now)
            # _accel overwrote A's locked rows: rebuild A and h for the holding torques
            _dyn(K, q, dql, W, False, dyn, closed)
            worst = -1
            wval = 1.0
            for j in range(n):
                if locked[j]:
                    need = h[j] - tau[j]          # friction torque that holds joint j
                    for i in range(n):
                        if not locked[i]:
                            need += A[j, i] * dd[i]
                    ratio = abs(need) / fs[j] if fs[j] > 0.0 else math.inf
                    if ratio > wval:
                        wval = ratio
                        worst = j
                        pushdir[j] = 1.0 if need < 0.0 else -1.0
            if worst < 0:
                break
            locked[worst] = False
        for j in range(n):
            if locked[j]:
                dq[j] = 0.0
    # --- RK4 sub-steps
    h_ = dt / nsub
    for j in range(n):
        sgn0[j] = np.sign(dq[j])
    vt = dql
    kq, kv = V[3:7], V[7:11]                 # RK4 stage slopes of q and dq
    for sub in range(nsub):
        for st in range(4):
            if st == 0:
                for j in range(n):
                    qt[j] = q[j]
                    vt[j] = dq[j]
            else:
                c = h_ if st == 3 else 0.5 * h_
                for j in range(n):
                    qt[j] = q[j] + c * kq[st - 1, j]
                    vt[j] = dq[j] + c * kv[st - 1, j]
            for j in range(n):
                kq[st, j] = vt[j]
            _accel(K, qt, vt, tau, fr, friction, locked, pushdir, W,
                   not (fresh and sub == 0 and st == 0), kv[st], dyn, closed)
        for j in range(n):
            q[j] += h_ / 6.0 * (kq[0, j] + 2 * kq[1, j] + 2 * kq[2, j] + kq[3, j])
            dq[j] += h_ / 6.0 * (kv[0, j] + 2 * kv[1, j] + 2 * kv[2, j] + kv[3, j])
            if locked[j]:
                dq[j] = 0.0
            if stops:
                if q[j] < qmin[j]:
                    q[j] = qmin[j]
                    if dq[j] < 0.0:
                        dq[j] = 0.0
                elif q[j] > qmax[j]:
                    q[j] = qmax[j]
                    if dq[j] > 0.0:
                        dq[j] = 0.0
    if friction:
        for j in range(n):
            if sgn0[j] != 0.0 and np.sign(dq[j]) == -sgn0[j]:
                dq[j] = 0.0          # zero crossing: stop here, next tick decides
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])) or abs(dq[j]) > dq_bound:
            return DIVERGED
    return OK


@njit(**_INL)
def task_error(K, x, xd, e):
    """x - xd in task coordinates (E^-1 (x - xd)): position difference, then the angle
    difference, or for quaternions the rotation error -2 E(Q)^T Qd (Qd sign-aligned)."""
    _task_error(K[7], K[9], x, xd, e)


@njit(**_RAW)
def _task_error(S, optype, x, xd, e):
    k = S.shape[0]
    for i in range(k):
        e[i] = x[i] - xd[i]
    if optype == OP_POSITION_QUATERNION:
        # dQ/dt = E(Q) w / 2 with E = [[-qx, -qy, -qz], [qw, qz, -qy], [-qz, qw, qx],
        # [qy, -qx, qw]] (E^T E = 1); the error is -2 E(Q)^T Qd, Qd sign-aligned with Q
        qw, qx, qy, qz = x[k], x[k + 1], x[k + 2], x[k + 3]
        d0, d1, d2, d3 = xd[k], xd[k + 1], xd[k + 2], xd[k + 3]
        if qw * d0 + qx * d1 + qy * d2 + qz * d3 < 0.0:
            d0, d1, d2, d3 = -d0, -d1, -d2, -d3
        e[k] = -2.0 * (-qx * d0 + qw * d1 - qz * d2 + qy * d3)
        e[k + 1] = -2.0 * (-qy * d0 + qz * d1 + qw * d2 - qx * d3)
        e[k + 2] = -2.0 * (-qz * d0 - qy * d1 + qx * d2 + qw * d3)
    elif e.shape[0] > k:
        e[k] = x[k] - xd[k]


@njit(**_INL)
def _saturate(v, k, dxmax, wmax):
    """Scale a task velocity so that its linear part (first k rows) is <= dxmax and the rest
    (angular) <= wmax."""
    ln = 0.0
    for i in range(k):
        ln += v[i] * v[i]
    an = 0.0
    for i in range(k, v.shape[0]):
        an += v[i] * v[i]
    ln, an = math.sqrt(ln), math.sqrt(an)
    s = 1.0
    if ln > dxmax:
        s = min(s, dxmax / ln)
    if an > wmax:
        s = min(s, wmax / an)
    for i in range(v.shape[0]):
        v[i] *= s


def control_helpers(K, q, W, m, mt):
    """The compiled helpers :func:`control` calls (not inlined), each with values of the
    types it passes them (the model K, the work arrays W = work(n, m) and their slices; m,
    mt: the robot's x and task sizes): (dispatcher, values) pairs, the kinematics helpers
    that the Robot's kernels share first. pumasim._warmup compiles them in this order."""
    from . import _kernels as kn
    n = q.shape[0]
    T, Jg, Jx, X, N3 = W[0], W[15], W[16], W[17], W[18]
    S = K[7:11]                                     # selection, weights, optype, has_angle
    return (
        (kn._chain, (K[0], K[1], q, T)),
        (kn.jac_geo, (T, n, Jg)),
        (kn._task_jac, (*S, Jg, Jx[:mt])),
        (kn._opspace_jac, (*S, T, Jg, Jx[:m])),
        (kn._opspace_x, (*S, T, q, X[3, :m])),
        (kn.opspace, (Jx[:mt], W[4], N3[1], N3[0], X[7, :mt], 0.0, W[19][:mt, :mt],
                      X[5, :mt], X[6, :mt], W[20], W[21])),
        (_task_error, (K[7], K[9], X[0], X[1], X[2])),
        (kn._tip_bias, (K[7], K[9], T, n, W[6], W[7], X[7, :mt])),
        (kn._rnea, (K[5], K[6], W[1], W[2], q, W[9], 0.0, N3[1], W[6], W[7], W[8])),
        (kn._crba, (K[5], W[1], W[2], W[4], W[3])),
        (kn._spatial, (K[2], K[3], K[4], T, n, W[1], W[2])),
        (kn._gravity, (K[6], W[1], W[2], N3[0])))


@njit(**_PART)
def control(Kp, Lp, SPp, k, q, dq, tau, xout, dxout, smin_out, Wp):
    """Built-in control law of the law record L (Law; its flags: pumasim.modes.law_flags:
    family, decoupled, gravity, saturate, feedforward, obstacles, line, float_after_end) at
    state (q, dq), towards the setpoint of tick k of SP (Setpoints). Writes tau, and x, dx
    (J_x dq) of the tip. Kp, Lp, SPp, Wp point (:func:`_ref`) to the model, L, SP and
    W = work(n, m). L.lim = (dxmax, wmax, sbound, rho0, eta, kvnull, kpnull); L.q_null
    (n,) the null-space posture; L.obst (k, 4) spheres (centre, radius); L.line (6,) = point,
    direction."""
    K, L, SP, W = _deref(Kp), _deref(Lp), _deref(SPp), _deref(Wp)
    law, kp, kv, lim, dqmax, obst, line = L.flags, L.kp, L.kv, L.lim, L.dq_max, L.obst, L.line
    qd, dqd, ddqd, xd, dxd, ddxd = SP.q[k], SP.dq[k], SP.ddq[k], SP.x[k], SP.dx[k], SP.ddx[k]
    after_end = k >= SP.end
    n = q.shape[0]
    m = xout.shape[0]
    mt = dxd.shape[0]
    S = K[7]
    kpos = S.shape[0]
    T, S6, Iw, Ic, A, vel, acc, f, zero = W[0], W[1], W[2], W[3], W[4], W[6], W[7], W[8], W[9]
    Jg, Jx, X, N3 = W[15], W[16], W[17], W[18]
    G, B, u = N3[0], N3[1], N3[2]
    family, decoupled, gravity, saturate = law[0], law[1] != 0, law[2] != 0, law[3] != 0
    feedforward, obstacles, online = law[4] != 0, law[5] != 0, law[6] != 0
    chain(K, q, T)
    spatial(K, T, n, S6, Iw)
    gravity_torque(K, S6, Iw, G)
    jac_geo(T, n, Jg)
    opspace_jac(K, T, Jg, Jx[:m])
    opspace_x(K, T, q, xout)
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += Jx[i, j] * dq[j]
        dxout[i] = s
    smin_out[0] = -1.0
    if after_end and law[7] != 0:           # proj1: float after the end of the spline
        family = 1
    if family == 0:                         # no control
        for j in range(n):
            tau[j] = 0.0
        return
    if family == 1:                         # gravity compensation only
        for j in range(n):
            tau[j] = G[j]
        return
    if decoupled:
        crba(K, S6, Iw, A, Ic)
        rnea(K, S6, Iw, dq, zero, 0.0, B, vel, acc, f)
    if family == 2:                         # ---- joint-space laws
        for j in range(n):
            e = q[j] - qd[j]
            if saturate:                    # goto: velocity towards qd, clipped to dqmax
                v = dqd[j] - kp[j] / max(kv[j], 1e-4) * e
                v = min(max(v, -dqmax[j]), dqmax[j])
                u[j] = -kv[j] * (dq[j] - v)
            else:
                u[j] = -kp[j] * e - kv[j] * (dq[j] - dqd[j])
                if feedforward:
                    u[j] += ddqd[j]
        if decoupled:
            for i in range(n):
                s = B[i] + G[i]
                for j in range(n):
                    s += A[i, j] * u[j]
                tau[i] = s
        elif gravity:
            for j in range(n):
                tau[j] = u[j] + G[j]
        else:
            for j in range(n):
                tau[j] = u[j]
        return
    # ---- operational-space laws
    J = Jx[:mt]
    task_jac(K, Jg, J)
    dxt, e, F, xl, vs, mu, pp, Jd, Fs, dvec = X[0, :mt], X[1, :mt], X[2, :mt], X[3, :m], \
        X[4, :mt], X[5, :mt], X[6, :mt], X[7, :mt], X[8, :mt], X[9, :3]
    for i in range(mt):
        s = 0.0
        for j in range(n):
            s += J[i, j] * dq[j]
        dxt[i] = s
    if online:                              # line: goal = nearest point of the line
        for i in range(m):
            xl[i] = xd[i]
        p0 = line[:3]
        d = line[3:6]
        dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        pt = T[n, :3, 3]
        s = ((pt[0] - p0[0]) * d[0] + (pt[1] - p0[1]) * d[1] + (pt[2] - p0[2]) * d[2]) / \
            max(dd, 1e-300)
        for i in range(kpos):
            v = 0.0
            for r in range(3):
                v += S[i, r] * (p0[r] + s * d[r])
            xl[i] = v
        task_error(K, xout, xl, e)
        for i in range(mt):
            F[i] = -kp[i] * e[i] - kv[i] * dxt[i]
    else:
        task_error(K, xout, xd, e)
        if saturate:                        # the goto family
            for i in range(mt):
                vs[i] = dxd[i] - kp[i] / max(kv[i], 1e-4) * e[i]
            _saturate(vs, kpos, lim[0], lim[1])
            for i in range(mt):
                F[i] = -kv[i] * (dxt[i] - vs[i])
        else:                               # tracking
            for i in range(mt):
                F[i] = -kp[i] * e[i] - kv[i] * (dxt[i] - dxd[i])
            if feedforward:
                for i in range(mt):
                    F[i] += ddxd[i]
    if obstacles:                           # potential-field obstacles
        pt = T[n, :3, 3]
        rho0, eta = lim[3], lim[4]
        for o in range(obst.shape[0]):
            for r in range(3):
                dvec[r] = pt[r] - obst[o, r]
            dist = math.sqrt(dvec[0] ** 2 + dvec[1] ** 2 + dvec[2] ** 2)
            rho = max(dist - obst[o, 3], 1e-6)
            if rho < rho0:
                mag = eta * (1.0 / rho - 1.0 / rho0) / (rho * rho)
                for i in range(kpos):
                    F[i] += mag * (S[i, 0] * dvec[0] + S[i, 1] * dvec[1] + S[i, 2] * dvec[2]) \
                        / max(dist, 1e-12)
    # A redundant arm (fewer task coordinates than joints) has joint motion that leaves x
    # unchanged (the null space of J). The laws drive it with the dynamically consistent
    # projector N^T = 1 - J^T Jbar^T (Jbar^T = Lambda J A^-1) acting on A u0, a joint-space
    # PD towards the posture q_null: u0 = -kpnull (q - q_null) - kvnull dq.
    # tau += A u0 - J^T Lambda J u0 gives the task no acceleration (J A^-1 of it is 0); with
    # kpnull = 0 it only dissipates. The decoupled laws also compensate the null space's
    # share of B + G, N^T (B + G), which with J^T (mu + p) makes all of B + G:
    # tau = J^T Lambda (F - dJ dq - J u0) + B + G + A u0. A square arm: neither.
    redundant = mt < n
    kvn = lim[5] if redundant else 0.0
    kpn = lim[6] if redundant else 0.0
    null = kvn > 0.0 or kpn > 0.0
    qn = L.q_null
    Lam = W[19][:mt, :mt]
    if decoupled:                           # dynamically decoupled: Lambda F + mu + p
        tip_bias(K, T, n, vel, acc, Jd)
        smin_out[0] = opspace(J, A, B, G, Jd, lim[2], Lam, mu, pp, W[20], W[21])
    elif null:                              # (A and Lambda, for the null-space term only)
        crba(K, S6, Iw, A, Ic)
        for i in range(mt):
            Jd[i] = 0.0
        opspace(J, A, zero, G, Jd, lim[2], Lam, mu, pp, W[20], W[21])
    Ju = vs                                 # (free here: J u0)
    if null:
        for j in range(n):
            u[j] = -kpn * (q[j] - qn[j]) - kvn * dq[j]
        for i in range(mt):
            s = 0.0
            for j in range(n):
                s += J[i, j] * u[j]
            Ju[i] = s
    for i in range(mt):                     # the task force, then tau = J^T of it
        if decoupled and redundant:
            s = 0.0
            for k in range(mt):
                s += Lam[i, k] * (F[k] - Jd[k])
        elif decoupled:
            s = mu[i] + pp[i]
            for k in range(mt):
                s += Lam[i, k] * F[k]
        else:
            s = F[i]
        if null:
            for k in range(mt):
                s -= Lam[i, k] * Ju[k]
        Fs[i] = s
    for j in range(n):
        s = (B[j] + G[j] if redundant else 0.0) if decoupled else G[j]
        for i in range(mt):
            s += J[i, j] * Fs[i]
        if null:
            for i in range(n):
                s += A[j, i] * u[i]
        tau[j] = s


@njit(**_RAW)
def joint_limit_torque(q, qmin, qmax, q0, kj, taumax, tau):
    """Joint-limit potential: near q_min (closer than q0) tau += kj (1/rho - 1/q0) / rho^2,
    rho = q - q_min; mirrored near q_max. Bounded: the push never exceeds the joint's torque
    limit (where that is infinite, its value at rho = q0 / 10), and a joint at or beyond its
    limit gets that bound, so turning the potential on anywhere cannot blow up."""
    for j in range(q.shape[0]):
        cap = taumax[j]
        if not math.isfinite(cap):
            r = 0.1 * q0
            cap = kj * (1.0 / r - 1.0 / q0) / (r * r)
        rho = q[j] - qmin[j]
        if rho < q0:
            push = cap if rho <= 0.0 else min(kj * (1.0 / rho - 1.0 / q0) / (rho * rho), cap)
            tau[j] += push
        rho = qmax[j] - q[j]
        if rho < q0:
            push = cap if rho <= 0.0 else min(kj * (1.0 / rho - 1.0 / q0) / (rho * rho), cap)
            tau[j] -= push


@njit(**_RAW)
def spring_torque(K, q, body, spring, tau, T):
    """tau += J_p^T springk (dest - p): a spring dragging a point (body frame) of moving body
    ``body`` (n = the tip frame E) towards dest (world). spring = (body, point(3), dest(3),
    springk); T: (n + 1, 4, 4) scratch."""
    n = q.shape[0]
    chain(K, q, T)
    px, py, pz = spring[1], spring[2], spring[3]
    p0 = T[body, 0, 0] * px + T[body, 0, 1] * py + T[body, 0, 2] * pz + T[body, 0, 3]
    p1 = T[body, 1, 0] * px + T[body, 1, 1] * py + T[body, 1, 2] * pz + T[body, 1, 3]
    p2 = T[body, 2, 0] * px + T[body, 2, 1] * py + T[body, 2, 2] * pz + T[body, 2, 3]
    k = spring[7]
    f0, f1, f2 = k * (spring[4] - p0), k * (spring[5] - p1), k * (spring[6] - p2)
    for j in range(min(body, n - 1) + 1):
        z0, z1, z2 = T[j, 0, 2], T[j, 1, 2], T[j, 2, 2]
        r0, r1, r2 = p0 - T[j, 0, 3], p1 - T[j, 1, 3], p2 - T[j, 2, 3]
        tau[j] += (z1 * r2 - z2 * r1) * f0 + (z2 * r0 - z0 * r2) * f1 + \
            (z0 * r1 - z1 * r0) * f2


@njit(**_RAW)
def finish_torque(q, tau, fr, taumax, jl, jlp, tlim):
    """Joint-limit potential (if on), then torque limits (if on). False if tau is not finite."""
    if jlp:
        joint_limit_torque(q, fr[3], fr[4], jl[0], jl[1], taumax, tau)
    for j in range(q.shape[0]):
        if not math.isfinite(tau[j]):
            return False
        if tlim:
            tau[j] = min(max(tau[j], -taumax[j]), taumax[j])
    return True


# Physics.flags, by index: the settings, then whether the physics calls the closed-form
# dynamics given it (fns' "dyn", pumasim._closedform; python_tick gives none)
PHYSICS_FLAGS = ("friction", "torque_limits", "joint_stops", "joint_limit_potential",
                 "spring", "closed_form")
FLAG_CLOSED_FORM = PHYSICS_FLAGS.index("closed_form")


class Physics(NamedTuple):
    """What the physics of a tick needs (built by ``Simulator``; see its settings)."""
    viscous: np.ndarray         # (n,) N m s / rad
    coulomb: np.ndarray         # (n,) N m
    static: np.ndarray          # (n,) N m
    q_min: np.ndarray           # (n,) rad
    q_max: np.ndarray           # (n,) rad
    tau_max: np.ndarray         # (n,) N m
    jl: np.ndarray              # (2,) joint-limit potential q0, kj
    spring: np.ndarray          # (8,) body, point (3), dest (3), springk
    flags: np.ndarray           # (6,) bool: PHYSICS_FLAGS
    dt: float
    nsub: int
    dq_bound: float


class Law(NamedTuple):
    """The law of a run: a built-in one (pumasim.modes.law_flags) or a user's compiled one
    (user = 1: the loop fills ``state`` at the offsets ``off`` and calls the law function)."""
    flags: np.ndarray           # (8,) int64, pumasim.modes.LAW_FLAGS
    kp: np.ndarray
    kv: np.ndarray
    lim: np.ndarray             # (7,) dxmax, wmax, sbound, rho0, eta, kvnull, kpnull
    dq_max: np.ndarray          # (n,)
    q_null: np.ndarray          # (n,) the null-space posture (redundant arms)
    obst: np.ndarray            # (k, 4) spheres
    line: np.ndarray            # (6,) point, direction
    user: int
    need: np.ndarray            # (3,) int64: A, B, Lambda / mu / p (compiled user laws)
    state: np.ndarray           # float64 buffer of the compiled state (pumasim.servostate)
    off: np.ndarray             # int64 offsets of its fields
    mode_time0: float           # time since the mode started, at the first tick


class Setpoints(NamedTuple):
    q: np.ndarray               # (T, n) joint setpoints of every tick
    dq: np.ndarray
    ddq: np.ndarray
    x: np.ndarray               # (T, m) op-space setpoints
    dx: np.ndarray              # (T, m_task)
    ddx: np.ndarray
    end: int                    # first tick after the plan's end


# the recording buffers, one row per recorded tick: the fields of pumasim.recording's
# RECORD_LAYOUT, the one definition of what a recording holds
Record = NamedTuple("Record", [(f, np.ndarray) for f in RECORD_FIELDS])


@njit(**_INL)
def record_row(R, row, t, q, dq, tau, SP, k, x, dx):
    """Row ``row`` of the recording: the tick's t, q, dq, applied tau, the setpoint qd of
    tick k, x, dx (J_x dq) and the op-space setpoint xd (pumasim.recording.RECORD_LAYOUT)."""
    R.t[row] = t
    for j in range(q.shape[0]):
        R.q[row, j] = q[j]
        R.dq[row, j] = dq[j]
        R.tau[row, j] = tau[j]
        R.qd[row, j] = SP.q[k, j]
    for i in range(R.x.shape[1]):
        R.x[row, i] = x[i]
        R.dx[row, i] = dx[i]
        R.xd[row, i] = SP.x[k, i]


@njit(**_RAW)
def run_ticks(K, P, L, fns, SP, q, dq, t0, every, R, W):
    """Run len(SP.q) ticks from (q, dq) at time t0 (both updated in place): the law (L), the
    joint-limit potential and torque limits, the recording of every ``every``-th tick into R,
    the drag spring and the physics (P). W = work(n, m): nothing is allocated here. Returns
    (status, ticks done, records written); status LAW_FAILED + the law's code when a compiled
    user law failed at the tick returned.

    fns = (the user's law, state_part, control, physics_tick, the model's closed-form
    dynamics (P's FLAG_CLOSED_FORM; a stand-in without)) as first-class functions
    (pumasim.servostate.loop_functions), given the records by pointers (:func:`_ref`):
    called through their addresses, they are compiled (and cached) on their own, and this
    loop does not carry a copy of them. Compiled with them as ordinary calls, it
    re-optimised and re-emitted all their code (2.3 of its 3.2 CPU-s to compile), and a run
    with a built-in law had to compile the servo state too."""
    law_fn, state_fn, control_fn, physics_fn, dyn_fn = fns
    Kp, Pp, Lp, SPp, Wp = _ref(K), _ref(P), _ref(L), _ref(SP), _ref(W)
    n = q.shape[0]
    nt = SP.q.shape[0]
    m = R.x.shape[1]
    TE, XX, sm = W[22], W[23], W[24]
    tau, ext, x, dx = TE[0], TE[1], XX[0], XX[1]
    rec = 0
    fr = (P.viscous, P.coulomb, P.static, P.q_min, P.q_max)
    flags = P.flags
    tlim, jlp, spr = flags[1], flags[3], flags[4]
    for k in range(nt):
        t = t0 + k * P.dt
        fresh = True                        # the law's kinematics at q are in W (below)
        if L.user:
            fresh = state_fn(Kp, Lp, q, dq, t, L.mode_time0 + k * P.dt, SPp, k, Wp)
            code = law_fn(L.state, tau)
            if code != 0:
                return LAW_FAILED + code, k, rec
            ox, odx = L.off[F_X], L.off[F_DX]
            for i in range(m):
                x[i] = L.state[ox + i]
                dx[i] = L.state[odx + i]
        else:
            control_fn(Kp, Lp, SPp, k, q, dq, tau, x, dx, sm, Wp)
        if not finish_torque(q, tau, fr, P.tau_max, P.jl, jlp, tlim):
            return DIVERGED, k, rec
        if k % every == 0 and rec < R.t.shape[0]:
            record_row(R, rec, t, q, dq, tau, SP, k, x, dx)
            rec += 1
        for j in range(n):
            ext[j] = tau[j]
        if spr:
            spring_torque(K, q, int(P.spring[0]), P.spring, ext, W[0])
        st = physics_fn(Kp, Pp, q, dq, ext, fresh, Wp, dyn_fn)
        if st != OK:
            return DIVERGED, k + 1, rec
    return OK, nt, rec


@njit(**_RAW)
def servo_state(K, L, q, dq, t, mode_time, SP, k, W):
    """Fill the compiled user law's state buffer L.state (layout: pumasim.servostate.FIELDS,
    offsets L.off) at (q, dq) with the setpoint of tick k: t, mode_time, q, dq, the setpoint,
    x, dx (= J_x dq), J (task), J_x, G, and as L.need asks A, B, and Lambda, mu, p. The static
    fields (dt, gains, limits, data) are written once by the caller. A buffer that does not
    hold the layout (a built-in law's placeholder) is left alone. Returns True when it filled
    the buffer (W's T, S6 and Iw then hold the kinematics at q)."""
    n = q.shape[0]
    S, o = L.state, L.off
    if o.shape[0] != F_DATA + 1 or o[F_DATA] <= 0 or S.shape[0] <= o[F_DATA]:
        return False
    m = SP.x.shape[1]
    mt = SP.dx.shape[1]
    T, S6, Iw, Ic, A, vel, acc, f, zero = W[0], W[1], W[2], W[3], W[4], W[6], W[7], W[8], W[9]
    Jg, Jx, X, N3 = W[15], W[16], W[17], W[18]
    G, B = N3[0], N3[1]
    S[o[F_T]] = t
    S[o[F_MT]] = mode_time
    for j in range(n):
        S[o[F_Q] + j] = q[j]
        S[o[F_DQ] + j] = dq[j]
        S[o[F_QD] + j] = SP.q[k, j]
        S[o[F_DQD] + j] = SP.dq[k, j]
        S[o[F_DDQD] + j] = SP.ddq[k, j]
    for i in range(m):
        S[o[F_XD] + i] = SP.x[k, i]
    for i in range(mt):
        S[o[F_DXD] + i] = SP.dx[k, i]
        S[o[F_DDXD] + i] = SP.ddx[k, i]
    chain(K, q, T)
    spatial(K, T, n, S6, Iw)
    gravity_torque(K, S6, Iw, G)
    jac_geo(T, n, Jg)
    opspace_jac(K, T, Jg, Jx[:m])
    opspace_x(K, T, q, S[o[F_X]:o[F_X] + m])
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += Jx[i, j] * dq[j]
            S[o[F_JX] + i * n + j] = Jx[i, j]
        S[o[F_DX] + i] = s
    J = Jx[:mt]
    task_jac(K, Jg, J)
    for i in range(mt):
        for j in range(n):
            S[o[F_J] + i * n + j] = J[i, j]
    for j in range(n):
        S[o[F_G] + j] = G[j]
    needA, needB, needL = L.need[0] != 0, L.need[1] != 0, L.need[2] != 0
    if needA or needL:
        crba(K, S6, Iw, A, Ic)
        for i in range(n):
            for j in range(n):
                S[o[F_A] + i * n + j] = A[i, j]
    if needB or needL:
        rnea(K, S6, Iw, dq, zero, 0.0, B, vel, acc, f)
        for j in range(n):
            S[o[F_B] + j] = B[j]
    if needL:
        Lam, mu, pp, Jd = W[19][:mt, :mt], X[5, :mt], X[6, :mt], X[7, :mt]
        tip_bias(K, T, n, vel, acc, Jd)
        opspace(J, A, B, G, Jd, L.lim[2], Lam, mu, pp, W[20], W[21])
        for i in range(mt):
            S[o[F_MU] + i] = mu[i]
            S[o[F_P] + i] = pp[i]
            for c in range(mt):
                S[o[F_LAM] + i * mt + c] = Lam[i, c]
    return True


@njit(**_PART)
def state_part(Kp, Lp, q, dq, t, mode_time, SPp, k, Wp):
    """:func:`servo_state` as run_ticks calls it (the records by pointers, :func:`_ref`)."""
    return servo_state(_deref(Kp), _deref(Lp), q, dq, t, mode_time, _deref(SPp), k,
                       _deref(Wp))


@njit(**_RAW)
def python_tick(K, P, L, SP, k, q, dq, t, tau, R, W):
    """The rest of tick k after a Python law returned ``tau`` for the state in L.state: the
    joint-limit potential and torque limits, row k of the recording, the drag spring and the
    physics, then the state of tick k + 1 into L.state (one compiled call a tick). Returns OK,
    TAU_NONFINITE (row k recorded, no physics) or DIVERGED (after the physics). Its physics
    runs the general kernels (it gives physics_tick no closed form): handing it the
    closed-form dynamics as a first-class function cost 10 us a tick in Python (the
    function unboxed, signals held), against 0.9 us it saves."""
    n = q.shape[0]
    m = R.x.shape[1]
    fr = (P.viscous, P.coulomb, P.static, P.q_min, P.q_max)
    flags = P.flags
    ok = finish_torque(q, tau, fr, P.tau_max, P.jl, flags[3], flags[1])
    o = L.off
    record_row(R, k, t, q, dq, tau, SP, k, L.state[o[F_X]:o[F_X] + m],
               L.state[o[F_DX]:o[F_DX] + m])
    if not ok:
        return TAU_NONFINITE
    ext = W[22][1]
    for j in range(n):
        ext[j] = tau[j]
    if flags[4]:
        spring_torque(K, q, int(P.spring[0]), P.spring, ext, W[0])
    st = physics_tick(_ref(K), _ref(P), q, dq, ext, False, _ref(W), None)
    if st != OK:
        return DIVERGED
    if k + 1 < SP.q.shape[0]:
        servo_state(K, L, q, dq, t + P.dt, L.mode_time0 + (k + 1) * P.dt, SP, k + 1, W)
    return OK


# the kernel groups (pumasim._warm): what every run compiles, and what its law needs (a
# compiled law never compiles the built-in control: in one group, a run with a compiled law
# found the loop cold at every start)
_warm.register("loop", run_ticks, physics_tick)
_warm.register("control", control)
_warm.register("state", state_part)
_warm.register("python", python_tick, servo_state)
