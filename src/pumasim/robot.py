"""The user-facing robot: kinematics and dynamics of one model, batch-first.

Every method taking ``q``-like arguments accepts any leading batch dimensions: ``q`` of shape
``(..., n)`` gives results of shape ``(..., <result shape>)``. Units are SI, angles radians.

Frames: ``fk`` and every other pose are in the robot's base (world) frame, the frame in which
``gravity_vector`` is given: the exported URDF's link ``base`` (its root, unless the gravity
is not along -z there: then a root ``world`` turns it so, see :mod:`pumasim.urdf`).
"""
from __future__ import annotations

import functools

import os

import numpy as np

from . import _kernels as kn
from . import orientation as ori
from .checks import InputError, InputTypeError, check_vec
from .checks import nonneg as _nonneg, short_repr as _short
from .model import Model, available_models, compile_variant, default_x_names, load_chain

__all__ = ["Robot", "robot", "InputError"]


_PAR_MIN = 20_000        # configurations per thread below which a batch runs on one thread
_CPUS = os.cpu_count() or 1
_F64 = np.dtype(np.float64)
_pool = None


class _EntryPoints:
    """The compiled entry points of the batch kernels, by name (``_ep.rnea`` is
    ``_kernels.b_rnea``'s), skipping numba's per-call type dispatch (half of a single call's
    cost): the Robot always passes the same types (the model's flat read-only array, float64
    C arrays, Python scalars), so the overload compiled on the first call serves them all.
    The first call goes through the dispatcher (it compiles or loads from the cache) and then
    puts the entry point in its place; if anything about it is unexpected the dispatcher
    stays. Each returns the kernel's status (0 done, 1 a non-finite input)."""

    def __getattr__(self, name):
        kernel = getattr(kn, "b_" + name)

        def first(*args):
            from ._warm import announce
            from ._signals import interrupts_when_safe
            announce(groups=("robot",), kernels=(kernel,))  # a first compile says so
            with interrupts_when_safe():    # no KeyboardInterrupt inside llvmlite
                status = kernel(*args)
            try:
                (cres,) = kernel.overloads.values()
                ep = cres.entry_point
            except (AttributeError, ValueError):    # several overloads, or another numba
                ep = kernel
            setattr(self, name, ep)
            return status
        return first


_ep = _EntryPoints()


def _call(kernel, K, *args):
    """Call a batch kernel (``_kernels.b_<name>``) through its entry point."""
    return getattr(_ep, kernel.__name__[2:])(K, *args)


def _batched(kernel, K, N, *args):
    """Run a batch kernel over N (validated) configurations, split across threads for large
    N (the compiled kernels release the GIL; arrays with a leading axis of N are split)."""
    global _pool
    if N < 2 * _PAR_MIN or _CPUS == 1:
        _call(kernel, K, *args)
        return
    from ._warm import announce
    announce(groups=("robot",), kernels=(kernel,))  # (the threads below compile it)
    workers = min(_CPUS, N // _PAR_MIN)
    if _pool is None:
        from concurrent.futures import ThreadPoolExecutor
        _pool = ThreadPoolExecutor(_CPUS, thread_name_prefix="pumasim")
    edges = np.linspace(0, N, workers + 1).astype(int)

    def part(a, b):
        kernel(K, *[x[a:b] if isinstance(x, np.ndarray) and x.ndim and x.shape[0] == N else x
                    for x in args])
    for f in [_pool.submit(part, a, b) for a, b in zip(edges[:-1], edges[1:])]:
        f.result()


class Robot:
    """Kinematics and dynamics of one robot model (see :func:`robot`).

    >>> r = robot("rrr")
    >>> r.dof, r.m
    (3, 3)
    >>> np.round(r.x([0.0, 0.0, 0.0]), 4).tolist()   # x = L1, y = L2 + L3, alpha = 0
    [0.4115, 0.4881, 0.0]
    """

    def __init__(self, model: Model):
        self.model = model
        # the packed model record the compiled kernels take (_kernels.pack); _K: its old name
        self.kernel_model = self._K = kn.pack(model)
        self._Kf = kn.pack_flat(self._K)  # what the Robot's kernels take (one array to unbox)
        n = model.dof
        self._shape1, self._row = (n,), (1, n)
        self._zero = np.zeros((1, n))     # dq = ddq = 0 of gravity (never written)
        self.orientation = "quaternion"   # of x's orientation part (see with_orientation)
        self._base = self                 # the quaternion Robot the kernels work for

    # -- description -------------------------------------------------------------------------
    name = property(lambda self: self.model.name)
    dof = property(lambda self: self.model.dof, doc="number of moving joints n")
    m = property(lambda self: self.model.m if self.orientation == "quaternion" else
                 self.model.m - 4 + ori.SIZE[self.orientation],
                 doc="length of the op-space vector x")
    m_task = property(lambda self: self.model.m_task,
                      doc="rows of the task Jacobian used for control (6 for quaternion x)")
    gravity_vector = property(lambda self: self.model.gravity.copy(),
                              doc="gravity in the base frame of fk and of the URDF's link "
                                  "base (m/s^2)")
    frame_names = property(lambda self: self.model.frame_names)
    q_min = property(lambda self: self.model.q_min.copy())
    q_max = property(lambda self: self.model.q_max.copy())
    tau_max = property(lambda self: self.model.tau_max.copy())
    dq_max = property(lambda self: self.model.dq_max.copy())
    ddq_max = property(lambda self: self.model.ddq_max.copy())
    armature = property(lambda self: self.model.armature.copy(), doc="motor inertia (kg m^2)")

    @property
    def x_names(self):
        md = self.model                   # the variant's x_names (model file), else x, y, ...
        names = list(md.x_names or default_x_names(md.opspace, md.position_axes))
        if self.orientation != "quaternion":
            names = names[:-4] + list(ori.NAMES[self.orientation])
        return names

    def __repr__(self):
        return (f"<pumasim.Robot {self.name!r}: {self.dof} joint{'s' * (self.dof != 1)}, "
                f"x = ({', '.join(self.x_names)})>")

    # -- helpers -----------------------------------------------------------------------------
    def _fast(self, q):
        """A single contiguous float64 configuration (n,) as a (1, n) view, else None: the
        fast path of one call per servo tick. Its finiteness is checked by the kernel, which
        returns 1 instead of computing; the method then takes the general path, whose
        validation raises the error (so every input is validated as before)."""
        if type(q) is np.ndarray and q.shape == self._shape1 and q.dtype is _F64 and \
                q.flags.c_contiguous:
            return q[None]
        return None

    def _q(self, q, name="q"):
        return check_vec(name, q, self.dof)

    def _q_pair(self, q, dq):
        Q, bs = self._q(q)
        DQ, bs2 = check_vec("dq", dq, self.dof)
        try:
            shape = np.broadcast_shapes(bs, bs2)
        except ValueError:
            raise InputError(f"q batch shape {bs} and dq batch shape {bs2} do not broadcast") \
                from None
        n = self.dof
        Q = np.ascontiguousarray(np.broadcast_to(Q.reshape(bs + (n,)), shape + (n,)).reshape(-1, n))
        DQ = np.ascontiguousarray(np.broadcast_to(DQ.reshape(bs2 + (n,)), shape + (n,)).reshape(-1, n))
        return Q, DQ, shape

    # -- kinematics --------------------------------------------------------------------------
    def frames(self, q):
        """Pose of every frame (..., K, 4, 4), named by ``frame_names``: the DH frames 0..N of
        the full chain (frozen joints included), the end-effector body "ee" (if any) and the
        tool tip "E"."""
        Q, bs = self._q(q)
        T = np.empty((Q.shape[0], self.dof + 1, 4, 4))
        _batched(kn.b_frames, self._Kf, Q.shape[0], Q, T)
        par, off = self.model.frame_parent, self.model.frame_offset
        base = np.where(par[None, :, None, None] >= 0, T[:, np.maximum(par, 0)], np.eye(4))
        out = base @ off
        return out.reshape(bs + out.shape[1:])

    def joint_frames(self, q):
        """Poses of the moving joints' frames and the tip (..., n + 1, 4, 4)."""
        Q = self._fast(q)
        if Q is not None:
            T = np.empty((1, self.dof + 1, 4, 4))
            if _ep.frames(self._Kf, Q, T) == 0:
                return T[0]
        Q, bs = self._q(q)
        T = np.empty((Q.shape[0], self.dof + 1, 4, 4))
        _batched(kn.b_frames, self._Kf, Q.shape[0], Q, T)
        return T.reshape(bs + T.shape[1:])

    def fk(self, q):
        """T_0E: pose of the tool tip frame E in the base frame (..., 4, 4)."""
        Q = self._fast(q)
        if Q is not None:
            T = np.empty((1, self.dof + 1, 4, 4))
            if _ep.frames(self._Kf, Q, T) == 0:
                return T[0, -1]
        return self.joint_frames(q)[..., -1, :, :]

    def with_orientation(self, orientation):
        """This robot with x's orientation in another representation (see
        :mod:`pumasim.orientation`): ``"quaternion"`` (the default, what the kernels use),
        ``"euler_zyz"``, ``"euler_zyx"`` or ``"axis_angle"``. Its ``x``, ``jacobian`` (= dx/dq
        exactly: [J_p; E(x) J_w]), ``x_names``, ``m`` and ``ik`` use that representation;
        ``task_jacobian`` (angular-velocity rows), the dynamics and the controllers do not
        change. Only robots whose x is a position and a quaternion (puma560) take it."""
        if not isinstance(orientation, str) or orientation not in ori.SIZE:
            raise InputError(f"orientation must be one of {', '.join(ori.REPRESENTATIONS)}, "
                             f"got {_short(orientation)}")
        base = self._base
        if orientation == "quaternion":
            return base
        if base.model.opspace != "position_quaternion":
            raise InputError(f"orientation={orientation!r} needs a robot whose x holds a 3D "
                             f"orientation (position + quaternion, as puma560); {base.name}'s "
                             f"x is ({', '.join(base.x_names)})")
        cache = base.__dict__.setdefault("_variants", {})
        if orientation not in cache:
            import copy
            r = copy.copy(base)
            r.orientation, r._base = orientation, base
            cache[orientation] = r
        return cache[orientation]

    def _xj_rep(self, q, want_x, want_j):
        """x and dx/dq in the orientation representation, from the quaternion kernels."""
        b, k = self._base, len(self.model.position_axes)
        X = ori.x_from_quaternion(self.orientation, b.x(q), k)
        J = ori.jacobian_from_task(self.orientation, X, b.task_jacobian(q), k) \
            if want_j else None
        return X if want_x else None, J

    def _xj(self, q, want_x, want_j, geometric=False):
        if self.orientation != "quaternion" and not geometric:
            return self._xj_rep(q, want_x, want_j)
        Q = self._fast(q)
        if Q is not None:
            X = np.empty((1, self.m))
            J = np.empty((1, 6 if geometric else self.m, self.dof))
            if _ep.xj(self._Kf, Q, X, J, want_x, want_j, geometric) == 0:
                return X[0] if want_x else None, J[0] if want_j else None
        Q, bs = self._q(q)
        N, n = Q.shape
        X = np.empty((N, self.m)) if want_x else np.empty((1, self.m))
        rows = 6 if geometric else self.m
        J = np.empty((N, rows, n)) if want_j else np.empty((1, rows, n))
        _batched(kn.b_xj, self._Kf, Q.shape[0], Q, X, J, want_x, want_j, geometric)
        return X.reshape(bs + X.shape[1:]) if want_x else None, \
            J.reshape(bs + J.shape[1:]) if want_j else None

    def x(self, q):
        """Operational-space coordinates (..., m): see ``x_names``."""
        return self._xj(q, True, False)[0]

    def jacobian(self, q):
        """dx/dq (..., m, n), exactly the derivative of :meth:`x`."""
        return self._xj(q, False, True)[1]

    def x_and_jacobian(self, q):
        """x and dx/dq in one pass."""
        return self._xj(q, True, True)

    def jacobian_geometric(self, q):
        """Geometric Jacobian of the tip (..., 6, n): rows (v_x, v_y, v_z, w_x, w_y, w_z) in the
        base frame (Pinocchio's LOCAL_WORLD_ALIGNED)."""
        return self._xj(q, False, True, geometric=True)[1]

    def task_jacobian(self, q):
        """The Jacobian the op-space controllers use (..., m_task, n): dx/dq for planar and
        angle coordinates; (J_v; J_w) for quaternion coordinates."""
        Q = self._fast(q)
        if Q is not None:
            J = np.empty((1, self.m_task, self.dof))
            if _ep.task_jac(self._Kf, Q, J) == 0:
                return J[0]
        Q, bs = self._q(q)
        J = np.empty((Q.shape[0], self.m_task, self.dof))
        _batched(kn.b_task_jac, self._Kf, Q.shape[0], Q, J)
        return J.reshape(bs + J.shape[1:])

    def dx(self, q, dq):
        """Op-space velocity dx/dt = J(q) dq."""
        Q, DQ, shape = self._q_pair(q, dq)
        J = self.jacobian(Q)
        return np.einsum("...ij,...j->...i", J, DQ).reshape(shape + (self.m,))

    # -- dynamics ----------------------------------------------------------------------------
    def _third(self, name, v, shape):
        """A third per-joint argument (ddq, tau) as (N, n) for the batch shape of q and dq."""
        n = self.dof
        V, bv = check_vec(name, v, n)
        try:
            V = np.broadcast_to(V.reshape(bv + (n,)), shape + (n,))
        except ValueError:
            raise InputError(f"{name} batch shape {bv} does not match {shape}") from None
        return np.ascontiguousarray(V.reshape(-1, n))

    def _rnea(self, q, dq, ddq, gscale):
        Q, DQ = self._fast(q), self._fast(dq)
        if Q is not None and DQ is not None:
            DDQ = self._zero if ddq is None else self._fast(ddq)
            if DDQ is not None:
                out = np.empty(self._row)
                if _ep.rnea(self._Kf, Q, DQ, DDQ, gscale, out) == 0:
                    return out[0]
        Q, DQ, shape = self._q_pair(q, dq)
        DDQ = np.zeros_like(Q) if ddq is None else self._third("ddq", ddq, shape)
        out = np.empty_like(Q)
        _batched(kn.b_rnea, self._Kf, Q.shape[0], Q, DQ, DDQ, gscale, out)
        return out.reshape(shape + (self.dof,))

    def mass_matrix(self, q):
        """Joint-space mass matrix A(q) (..., n, n), motor inertia included."""
        Q = self._fast(q)
        if Q is not None:
            out = np.empty((1, self.dof, self.dof))
            if _ep.crba(self._Kf, Q, out) == 0:
                return out[0]
        Q, bs = self._q(q)
        out = np.empty((Q.shape[0], self.dof, self.dof))
        _batched(kn.b_crba, self._Kf, Q.shape[0], Q, out)
        return out.reshape(bs + out.shape[1:])

    def bias(self, q, dq):
        """Coriolis and centrifugal torques B(q, dq) (..., n) (PumaSim's B)."""
        s1 = self._shape1                                 # the single call, inline
        if type(q) is np.ndarray and type(dq) is np.ndarray and q.shape == s1 and \
                dq.shape == s1 and q.dtype is _F64 and dq.dtype is _F64 and \
                q.flags.c_contiguous and dq.flags.c_contiguous:
            out = np.empty(self._row)
            if _ep.rnea(self._Kf, q[None], dq[None], self._zero, 0.0, out) == 0:
                return out[0]
        return self._rnea(q, dq, None, 0.0)

    def gravity(self, q):
        """Gravity torques G(q) (..., n): the torque that holds the arm still (float: tau = G)."""
        Q = self._fast(q)
        if Q is not None:
            out = np.empty(self._row)
            if _ep.rnea(self._Kf, Q, self._zero, self._zero, 1.0, out) == 0:
                return out[0]
        Q, bs = self._q(q)
        Z = np.zeros_like(Q)
        out = np.empty_like(Q)
        _batched(kn.b_rnea, self._Kf, Q.shape[0], Q, Z, Z, 1.0, out)
        return out.reshape(bs + (self.dof,))

    def coriolis_matrix(self, q, dq, form="spatial"):
        """C(q, dq) (..., n, n) with C dq = B and dA/dt - 2C skew-symmetric.

        Such a C is not unique. ``form="spatial"`` (default) is the one of the spatial
        algorithm (as Pinocchio's computeCoriolisMatrix), fast. ``form="christoffel"`` is the
        one students derive by hand: C_ij = sum_k c_ijk dq_k with the Christoffel symbols
        c_ijk = (dA_ij/dq_k + dA_ik/dq_j - dA_jk/dq_i) / 2. It is computed exactly from B,
        which is the quadratic form dq^T c_i dq: c_ijj = B_i(e_j) and, for j != k,
        c_ijk = (B_i(e_j + e_k) - B_i(e_j) - B_i(e_k)) / 2 (n (n + 1) / 2 bias evaluations).
        """
        if form == "christoffel":
            Q, DQ, shape = self._q_pair(q, dq)
            n = self.dof
            E = np.eye(n)
            pairs = [(j, k) for j in range(n) for k in range(j, n)]
            V = np.array([E[j] + E[k] if j != k else E[j] for j, k in pairs])
            Bv = self.bias(np.repeat(Q, len(pairs), axis=0), np.tile(V, (len(Q), 1)))
            Bv = Bv.reshape(len(Q), len(pairs), n)
            idx = {p: i for i, p in enumerate(pairs)}
            c = np.empty((len(Q), n, n, n))          # c[:, i, j, k]
            for (j, k), i in idx.items():
                if j == k:
                    c[:, :, j, j] = Bv[:, i]
            for (j, k), i in idx.items():
                if j != k:
                    c[:, :, j, k] = c[:, :, k, j] = \
                        (Bv[:, i] - Bv[:, idx[(j, j)]] - Bv[:, idx[(k, k)]]) / 2
            out = np.einsum("bijk,bk->bij", c, DQ)
            return out.reshape(shape + out.shape[1:])
        if form != "spatial":
            raise InputError(f"form must be 'spatial' or 'christoffel', got {form!r}")
        Q, DQ, shape = self._q_pair(q, dq)
        out = np.empty((Q.shape[0], self.dof, self.dof))
        _batched(kn.b_coriolis, self._Kf, Q.shape[0], Q, DQ, out)
        return out.reshape(shape + out.shape[1:])

    def inverse_dynamics(self, q, dq, ddq):
        """tau = A ddq + B + G (no friction; the simulator adds it)."""
        return self._rnea(q, dq, ddq, 1.0)

    def forward_dynamics(self, q, dq, tau):
        """ddq = A^-1 (tau - B - G)."""
        Q, DQ, TAU = self._fast(q), self._fast(dq), self._fast(tau)
        if Q is not None and DQ is not None and TAU is not None:
            out = np.empty(self._row)
            if _ep.forward(self._Kf, Q, DQ, TAU, out) == 0:
                return out[0]
        Q, DQ, shape = self._q_pair(q, dq)
        TAU = self._third("tau", tau, shape)
        out = np.empty_like(Q)
        _batched(kn.b_forward, self._Kf, Q.shape[0], Q, DQ, TAU, out)
        return out.reshape(shape + (self.dof,))

    def energy(self, q, dq):
        """(kinetic, potential) in J, each (...). Kinetic includes the motors' rotors;
        potential is -sum m g . c_com, zero with every COM at the base origin."""
        Q, DQ = self._fast(q), self._fast(dq)
        if Q is not None and DQ is not None:
            out = np.empty((1, 2))
            if _ep.energy(self._Kf, Q, DQ, out) == 0:
                return out[0, ..., 0], out[0, ..., 1]
        Q, DQ, shape = self._q_pair(q, dq)
        out = np.empty((Q.shape[0], 2))
        _batched(kn.b_energy, self._Kf, Q.shape[0], Q, DQ, out)
        out = out.reshape(shape + (2,))
        return out[..., 0], out[..., 1]

    def opspace(self, q, dq, damping=None):
        """Operational-space dynamics (Lambda (..., m_task, m_task), mu (..., m_task),
        p (..., m_task)) for the task Jacobian, so that the tip obeys
        Lambda (d/dt)(J dq) + mu + p = F with tau = J^T F. Near a singularity Lambda is damped
        (docs/simulator.md, "Laws"); ``damping`` defaults to the model's sbound."""
        d = self.model.limits["sbound"] if damping is None else _nonneg("damping", damping)
        Q, DQ = self._fast(q), self._fast(dq)
        if Q is not None and DQ is not None:
            m = self.m_task
            L, mu, p, smin = np.empty((1, m, m)), np.empty((1, m)), np.empty((1, m)), \
                np.empty(1)
            if _ep.opspace(self._Kf, Q, DQ, d, L, mu, p, smin) == 0:
                return L[0], mu[0], p[0]
        Q, DQ, shape = self._q_pair(q, dq)
        N, m = Q.shape[0], self.m_task
        L = np.empty((N, m, m))
        mu = np.empty((N, m))
        p = np.empty((N, m))
        smin = np.empty(N)
        _batched(kn.b_opspace, self._Kf, Q.shape[0], Q, DQ, d, L, mu, p, smin)
        return L.reshape(shape + (m, m)), mu.reshape(shape + (m,)), p.reshape(shape + (m,))

    # -- analysis ----------------------------------------------------------------------------
    def singularity(self, q, tol=None):
        """Singularity measures of the task Jacobian at q: a dict of arrays with
        ``det`` (square J only, else NaN), ``manipulability`` sqrt(det(J J^T)),
        ``sigma_min``, ``condition`` (sigma_max / sigma_min, inf when singular), ``rank`` (the
        number of singular values above tol: the rank the laws see at the singularity bound,
        not the exact rank; a J with det 0.009 has rank 2 at tol 0.01) and ``singular``
        (sigma_min < tol; tol defaults to the model's sbound)."""
        tol = self.model.limits["sbound"] if tol is None else _nonneg("tol", tol)
        J = self.task_jacobian(q)
        s = np.linalg.svd(J, compute_uv=False)
        smin, smax = s[..., -1], s[..., 0]
        det = np.linalg.det(J) if J.shape[-1] == J.shape[-2] else np.full(s.shape[:-1], np.nan)
        floor = 1e-15 * np.maximum(smax, 1)     # rounding's: a singular value below is 0
        with np.errstate(divide="ignore"):
            cond = np.where(smin > floor, smax / smin, np.inf)
        tol = np.maximum(tol, floor)            # (tol=0 gave rank 6 beside condition inf)
        return {"det": det, "manipulability": np.prod(s, axis=-1), "sigma_min": smin,
                "sigma_max": smax, "condition": cond,
                "rank": np.sum(s > tol[..., None], axis=-1), "singular": smin < tol}

    def ik(self, x, elbow=None, *, within_limits=False, nan_unreachable=False):
        """Analytic inverse kinematics; see :func:`pumasim.ik.solve`."""
        from .ik import solve
        if self.orientation != "quaternion":
            X, bs = check_vec("x", x, self.m)
            k = len(self.model.position_axes)
            x = ori.x_to_quaternion(self.orientation, X, k).reshape(bs + (k + 4,))
            return solve(self._base, x, elbow=elbow, within_limits=within_limits,
                         nan_unreachable=nan_unreachable)
        return solve(self, x, elbow=elbow, within_limits=within_limits,
                     nan_unreachable=nan_unreachable)

    def to_urdf(self, **kw):
        """URDF text of this model (see :func:`pumasim.urdf.to_urdf`)."""
        from .urdf import to_urdf
        return to_urdf(self, **kw)


@functools.lru_cache(maxsize=None)
def _robot_cached(name):
    models = available_models()
    if name not in models:
        raise InputError(f"unknown robot {name!r}; accepted: {', '.join(sorted(models))}")
    return Robot(compile_variant(load_chain(models[name]), name))


_user_robots = {}      # name -> Robot of each user model loaded (found by name afterwards)


def _user_robot(model):
    """A Robot of a user's model, registered so that ``robot(its name)`` finds it (the
    simulator looks robots up by name); a name that is a built-in one with other sizes is
    qualified by the model's file."""
    import dataclasses
    try:
        builtin = _robot_cached(model.name)
    except InputError:
        builtin = None
    if builtin is not None and builtin.model is not model and \
            (builtin.dof, builtin.m_task) != (model.dof, model.m_task):
        model = dataclasses.replace(model, name=f"{model.name} ({model.chain.source})")
    r = Robot(model)
    _user_robots[r.name] = r
    return r


def register_robot(r):
    """Make ``robot(r.name)`` find the Robot ``r`` of a user's model (as loading it does;
    e.g. on a dask worker that received it). A name already registered keeps its Robot;
    returns the registered one."""
    return _user_robots.setdefault(r.name, r)


def _file_and_variant(name):
    """'arm.toml' -> ('arm.toml', None); 'arm.toml:puma3' -> ('arm.toml', 'puma3')."""
    for ext in (".toml", ".prm"):
        if name.endswith(ext):
            return name, None
        head, sep, variant = name.rpartition(":")
        if sep and head.endswith(ext) and variant and not any(c in variant for c in "/\\"):
            return head, variant
    return None, None


def names_a_file(name):
    """Whether ``name`` (given where a robot is) is a model file's path, which robot()
    would open: a .toml or .prm file (with or without :VARIANT), or any path."""
    return _file_and_variant(name)[0] is not None or any(c in name for c in "/\\")


def known_robot(name):
    """The Robot pumasim knows by ``name`` (a built-in, or a model loaded in this process),
    else None; never opens a file."""
    if name in _user_robots:
        return _user_robots[name]
    return robot(name) if name in _builtin_names() else None


def known_dof(name):
    """The joint count of :func:`known_robot` (None for a robot it does not know)."""
    r = known_robot(name)
    return None if r is None else r.dof


@functools.lru_cache(maxsize=None)
def _builtin_names():
    return frozenset(available_models())


def robot(name: str = "puma3", orientation: str = "quaternion") -> Robot:
    """The robot model ``name``: one of ``puma560``, ``puma1``, ``puma3``, ``puma4``, ``rrr``;
    a model file ``my_arm.toml`` (modified or standard DH) or ``puma560.prm`` (the original's
    format), optionally ``FILE:VARIANT`` for one of its variants (default: its first); or a
    :class:`~pumasim.model.Model` (``pumasim.Model.from_dh(...)``)."""
    if orientation != "quaternion":      # x's orientation: see Robot.with_orientation
        return robot(name).with_orientation(orientation)
    if isinstance(name, Model):
        return _user_robot(name)
    if not isinstance(name, str):
        raise InputError(f"robot name must be a string, got {name!r}")
    path, variant = _file_and_variant(name)
    if path is not None:
        from .model import load_model
        return _user_robot(load_model(path, variant))
    try:
        return _robot_cached(name)
    except InputError:
        if name in _user_robots:
            return _user_robots[name]
        raise


def axis_signs(r):
    """For a planar arm (every joint axis parallel; :class:`Robot` ``r``): per body j the
    signs s_i (i <= j) with z_i = s_i z_j; else None. Tested numerically at 4 postures."""
    rng = np.random.default_rng(7)
    Z = None
    for q in [np.zeros(r.dof)] + list(rng.uniform(-3, 3, (3, r.dof))):
        F = r.joint_frames(q)[:-1, :3, 2]
        z = F[0]
        if not np.allclose(np.abs(F @ z), 1.0, atol=1e-9):
            return None
        Z = F if Z is None else Z
    dots = np.rint(Z @ Z.T)
    return [[int(dots[i, j]) for i in range(r.dof)] for j in range(r.dof)]
