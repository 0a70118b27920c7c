"""Orientation representations of a 6-DOF pose: conversions from and to the unit quaternion
the compiled kernels use, and the rate maps E with d(o)/dt = E(o) w.

The original simulator's PUMA_6DOF offers its orientation as a quaternion (the default),
as Euler angles in two conventions, or as axis-angle. pumasim's names (the original's own
names for them are not in the material we have):

``"quaternion"`` (4 values ``qw, qx, qy, qz``)
    Unit quaternion, scalar first, Hamilton product; the rotation R(Q) maps tool-frame vectors
    to base-frame vectors. Returned with ``qw >= 0`` (Q and -Q are the same rotation).
    scipy: ``Rotation.from_quat([qx, qy, qz, qw])`` (scalar last).
``"euler_zyz"`` (3 values ``zyz_alpha, zyz_beta, zyz_gamma``)
    R = Rz(alpha) Ry(beta) Rz(gamma): rotate about the base Z by alpha, then about the *new*
    Y by beta, then about the newest Z by gamma (intrinsic z-y'-z''; the same R as extrinsic
    rotations about the fixed axes Z by gamma, Y by beta, Z by alpha, in that order).
    Ranges: alpha, gamma in (-pi, pi], beta in [0, pi]. scipy: ``Rotation.from_euler("ZYZ",
    [alpha, beta, gamma])`` (upper case: intrinsic; scipy's lower-case "zyz" is the extrinsic
    sequence, which is this one only with alpha and gamma swapped).
``"euler_zyx"`` (3 values ``zyx_alpha, zyx_beta, zyx_gamma``)
    R = Rz(alpha) Ry(beta) Rx(gamma): yaw alpha about Z, then pitch beta about the new Y, then
    roll gamma about the newest X (intrinsic z-y'-x'', Craig's "Z-Y-X Euler angles"; the same
    R as extrinsic X by gamma, Y by beta, Z by alpha: roll-pitch-yaw about the fixed axes).
    Ranges: alpha, gamma in (-pi, pi], beta in [-pi/2, pi/2]. scipy:
    ``Rotation.from_euler("ZYX", [alpha, beta, gamma])`` (not "zyx", which is extrinsic).
``"axis_angle"`` (3 values ``rotvec_x, rotvec_y, rotvec_z``)
    The rotation vector r = theta u (unit axis u, angle theta in radians, right hand):
    R = exp([r]x). Returned with |r| = theta in [0, pi]. scipy: ``Rotation.from_rotvec(r)``.

Singular configurations (where the representation is not unique or not smooth):

- Gimbal lock, Euler angles: ZYZ at beta = 0 or pi, ZYX at beta = +-pi/2. There only
  alpha + gamma (ZYZ beta = 0, ZYX beta = -pi/2) or alpha - gamma (ZYZ beta = pi, ZYX beta =
  pi/2) is defined. Within :data:`GIMBAL_TOL` (rad) of it the conversion returns gamma = 0
  and puts the whole rotation about the locked axis into alpha (as scipy does; the rotation
  is still exact to about GIMBAL_TOL * |gamma|). The rates of alpha and gamma go to
  infinity there (E has 1 / sin(beta) resp. 1 / cos(beta) terms); at the lock itself
  :func:`rate_map` returns the finite convention "gamma stays 0": d(alpha)/dt = w_z,
  d(beta)/dt as away from it, d(gamma)/dt = 0 (the component of w about the lost axis,
  which moves the angles by a jump, is dropped). So a robot at rest in a locked pose records
  zero rates, not NaN. The Puma 560 at q = 0 (tool frame = base frame) is exactly at the
  ZYZ lock beta = 0.
- Angle pi, axis-angle: r and -r with |r| = pi are the same rotation. The returned vector
  has qw >= 0, so |r| <= pi; at |r| = pi exactly (qw = 0) the one whose first non-zero
  component is positive. A path through angle pi jumps from pi u to -pi u. The rate map E(r)
  is finite at pi (its singularity is at |r| = 2 pi, which is never returned).

Everything is batch-first: arrays of shape (..., 4) or (..., 3) give (..., 3) / (..., 4),
and rate maps (..., k, 3). Angles are radians.

>>> import numpy as np
>>> Q = to_quaternion("euler_zyx", [0.3, -0.2, 0.1])
>>> np.round(from_quaternion("euler_zyx", Q), 12).tolist()
[0.3, -0.2, 0.1]
>>> np.round(from_quaternion("axis_angle", [0.0, 0.0, 0.0, 1.0]), 6).tolist()   # pi about z
[0.0, 0.0, 3.141593]
"""
from __future__ import annotations

import numpy as np

from ._signals import first_call_safe
from .checks import InputError

__all__ = ["REPRESENTATIONS", "SIZE", "NAMES", "GIMBAL_TOL", "check", "from_x_names",
           "from_quaternion", "to_quaternion", "rate_map", "angular_velocity",
           "quaternion_to_matrix", "matrix_to_quaternion", "x_from_quaternion", "x_to_quaternion",
           "dx_from_quaternion", "jacobian_from_task", "normalized"]

REPRESENTATIONS = ("quaternion", "euler_zyz", "euler_zyx", "axis_angle")
SIZE = {"quaternion": 4, "euler_zyz": 3, "euler_zyx": 3, "axis_angle": 3}
NAMES = {"quaternion": ("qw", "qx", "qy", "qz"),
         "euler_zyz": ("zyz_alpha", "zyz_beta", "zyz_gamma"),
         "euler_zyx": ("zyx_alpha", "zyx_beta", "zyx_gamma"),
         "axis_angle": ("rotvec_x", "rotvec_y", "rotvec_z")}
GIMBAL_TOL = 1e-12      # rad from the lock at which an Euler conversion sets gamma = 0


def check(name):
    """The representation's name, or ValueError naming the accepted ones."""
    if not isinstance(name, str) or name not in SIZE:
        raise ValueError(f"orientation must be one of {', '.join(REPRESENTATIONS)}, got "
                         f"{name!r}")
    return name


def from_x_names(x_names):
    """The representation whose column names end ``x_names`` (a recording's), else None."""
    tail = tuple(x_names)
    for name in REPRESENTATIONS:
        k = SIZE[name]
        if tail[-k:] == NAMES[name]:
            return name
    return None


def _wrap(a):
    """Angles into (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def _arr(v, k, what):
    a = np.asarray(v, dtype=float)
    if a.ndim == 0 or a.shape[-1] != k:
        raise ValueError(f"{what} must have shape (..., {k}), got {a.shape}")
    return a


def normalized(Q, what="quaternion"):
    """Quaternions Q (..., 4) scaled to unit length (any finite scale: 1e155 overflowed the
    norm); a zero one names no orientation and is refused by ``what``."""
    Q = np.asarray(Q, float)
    s = np.max(np.abs(Q), axis=-1, keepdims=True)
    bad = ~(s > 0) | ~np.isfinite(s)
    if np.any(bad):
        i = int(np.argmax(bad.reshape(-1)))
        raise InputError(f"{what} (qw, qx, qy, qz) = {Q.reshape(-1, 4)[i].tolist()} names no "
                         f"orientation: give a non-zero quaternion (it is scaled to unit "
                         f"length)")
    Q = Q / s
    return Q / np.linalg.norm(Q, axis=-1, keepdims=True)


def _unit(Q):
    """Unit quaternions with w >= 0 (w = 0: first non-zero of x, y, z positive)."""
    Q = Q / np.linalg.norm(Q, axis=-1, keepdims=True)
    w, v = Q[..., 0], Q[..., 1:]
    first = np.take_along_axis(v, np.argmax(v != 0, axis=-1)[..., None], -1)[..., 0]
    flip = (w < 0) | ((w == 0) & (first < 0))
    return np.where(flip[..., None], -Q, Q)


# -- quaternion <-> each representation ---------------------------------------------------------

def _quat_to_zyz(Q):
    w, x, y, z = np.moveaxis(Q, -1, 0)
    beta = 2 * np.arctan2(np.hypot(x, y), np.hypot(w, z))      # [0, pi]
    s = 2 * np.arctan2(z, w)                                   # alpha + gamma
    d = 2 * np.arctan2(-x, y)                                  # alpha - gamma
    lock0, lockpi = beta <= GIMBAL_TOL, beta >= np.pi - GIMBAL_TOL
    alpha = np.where(lock0, s, np.where(lockpi, d, (s + d) / 2))
    gamma = np.where(lock0 | lockpi, 0.0, (s - d) / 2)
    return np.stack([_wrap(alpha), beta, _wrap(gamma)], axis=-1)


def _zyz_to_quat(E):
    a, b, c = np.moveaxis(E, -1, 0) / 2
    cb, sb = np.cos(b), np.sin(b)
    return np.stack([cb * np.cos(a + c), -sb * np.sin(a - c), sb * np.cos(a - c),
                     cb * np.sin(a + c)], axis=-1)


def _quat_to_zyx(Q):
    w, x, y, z = np.moveaxis(Q, -1, 0)
    # w + y = k+ cos((a - c)/2), z - x = k+ sin((a - c)/2), w - y = k- cos((a + c)/2),
    # z + x = k- sin((a + c)/2), with k+ = cos(b/2) + sin(b/2), k- = cos(b/2) - sin(b/2)
    beta = 2 * np.arctan2(np.hypot(w + y, z - x), np.hypot(w - y, z + x)) - np.pi / 2
    d = 2 * np.arctan2(z - x, w + y)                           # alpha - gamma
    s = 2 * np.arctan2(z + x, w - y)                           # alpha + gamma
    up, down = beta >= np.pi / 2 - GIMBAL_TOL, beta <= -np.pi / 2 + GIMBAL_TOL
    alpha = np.where(up, d, np.where(down, s, (s + d) / 2))
    gamma = np.where(up | down, 0.0, (s - d) / 2)
    return np.stack([_wrap(alpha), beta, _wrap(gamma)], axis=-1)


def _zyx_to_quat(E):
    a, b, c = np.moveaxis(E, -1, 0) / 2
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    return np.stack([ca * cb * cc + sa * sb * sc, ca * cb * sc - sa * sb * cc,
                     ca * sb * cc + sa * cb * sc, sa * cb * cc - ca * sb * sc], axis=-1)


def _quat_to_rotvec(Q):
    w, v = Q[..., 0], Q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    small = s < 1e-8
    ss = np.where(small, 1.0, s)
    f = np.where(small, 2 / w * (1 - s * s / (3 * w * w)), 2 * np.arctan2(s, w) / ss)
    return v * f[..., None]


def _rotvec_to_quat(R):
    th = np.linalg.norm(R, axis=-1)
    small = th < 1e-4
    tt = np.where(small, 1.0, th)
    f = np.where(small, 0.5 - th ** 2 / 48 + th ** 4 / 3840, np.sin(th / 2) / tt)
    return np.concatenate([np.cos(th / 2)[..., None], R * f[..., None]], axis=-1)


_FROM = {"euler_zyz": _quat_to_zyz, "euler_zyx": _quat_to_zyx, "axis_angle": _quat_to_rotvec,
         "quaternion": lambda Q: Q}
_TO = {"euler_zyz": _zyz_to_quat, "euler_zyx": _zyx_to_quat, "axis_angle": _rotvec_to_quat,
       "quaternion": lambda Q: Q}


def from_quaternion(name, Q):
    """Quaternions (..., 4) (w, x, y, z; normalised here, either sign) -> the representation
    ``name`` (..., SIZE[name]). NaN rows stay NaN."""
    Q = _unit(_arr(Q, 4, "Q"))
    with np.errstate(invalid="ignore", divide="ignore"):
        return _FROM[check(name)](Q)


def to_quaternion(name, o):
    """The representation ``name`` (..., SIZE[name]) -> unit quaternions (..., 4) with w >= 0.
    Any angles are accepted (Euler angles out of their ranges, |r| > pi)."""
    o = _arr(o, SIZE[check(name)], name)
    return _unit(_TO[name](o))


# -- rates --------------------------------------------------------------------------------------

def _skew(v):
    z = np.zeros(v.shape[:-1])
    x, y, w = np.moveaxis(v, -1, 0)
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def rate_map(name, o):
    """E(o) (..., SIZE[name], 3) with d(o)/dt = E(o) w, w the angular velocity in the base
    frame (the angular rows of the geometric Jacobian). Quaternion: E = 1/2 [-v^T; w I + [v]x]
    (d(Q)/dt = 1/2 (0, w) * Q). At an Euler gimbal lock see the module's doc (a finite
    convention); near it the entries grow as 1 / sin(beta) (ZYZ), 1 / cos(beta) (ZYX)."""
    o = _arr(o, SIZE[check(name)], name)
    if name == "quaternion":
        w, x, y, z = np.moveaxis(o, -1, 0)
        return 0.5 * np.stack([np.stack([-x, -y, -z], -1), np.stack([w, z, -y], -1),
                               np.stack([-z, w, x], -1), np.stack([y, -x, w], -1)], -2)
    if name == "axis_angle":
        th = np.linalg.norm(o, axis=-1)
        small = th < 1e-4
        h = np.where(small, 1.0, th / 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(small, 1 / 12 + th ** 2 / 720 + th ** 4 / 30240,
                         (1 - h * np.cos(h) / np.sin(h)) / np.where(small, 1.0, th * th))
        S = _skew(o)
        return np.eye(3) - 0.5 * S + c[..., None, None] * (S @ S)
    a, b = o[..., 0], o[..., 1]
    ca, sa = np.cos(a), np.sin(a)
    zero, one = np.zeros_like(a), np.ones_like(a)
    if name == "euler_zyz":
        lock = (b <= GIMBAL_TOL) | (b >= np.pi - GIMBAL_TOL) | (np.abs(np.sin(b)) == 0)
        ct = np.cos(b) / np.where(lock, 1.0, np.sin(b))        # cot(beta)
        cs = 1 / np.where(lock, 1.0, np.sin(b))
        row0 = [-ct * ca, -ct * sa, one]
        row2 = [ca * cs, sa * cs, zero]
    else:
        lock = (np.abs(b) >= np.pi / 2 - GIMBAL_TOL) | (np.cos(b) == 0)
        tn = np.sin(b) / np.where(lock, 1.0, np.cos(b))        # tan(beta)
        sc = 1 / np.where(lock, 1.0, np.cos(b))
        row0 = [tn * ca, tn * sa, one]
        row2 = [ca * sc, sa * sc, zero]
    E = np.stack([np.stack(row0, -1), np.stack([-sa, ca, zero], -1), np.stack(row2, -1)], -2)
    locked = np.stack([np.stack([zero, zero, one], -1), np.stack([-sa, ca, zero], -1),
                       np.stack([zero, zero, zero], -1)], -2)
    return np.where(lock[..., None, None], locked, E)


def angular_velocity(Q, dQ):
    """w (..., 3) in the base frame from a quaternion and its rate: w = 2 vec(dQ * conj(Q))
    (Q of unit length; the inverse of the quaternion's rate map)."""
    Q, dQ = _arr(Q, 4, "Q"), _arr(dQ, 4, "dQ")
    w, v = Q[..., :1], Q[..., 1:]
    dw, dv = dQ[..., :1], dQ[..., 1:]
    return 2 * (w * dv - dw * v + np.cross(v, dv))


def quaternion_to_matrix(Q):
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) (w, x, y, z)."""
    Q = _arr(Q, 4, "Q")
    Q = Q / np.linalg.norm(Q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(Q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def matrix_to_quaternion(R):
    """Unit quaternions (..., 4) (w, x, y, z), w >= 0, of rotation matrices (..., 3, 3):
    Shepperd's method, the kernels' own (the x of a tip pose)."""
    from . import _kernels as kn
    R = np.asarray(R, float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices must be (..., 3, 3), got shape {R.shape}")
    flat = np.ascontiguousarray(R.reshape(-1, 3, 3))
    out = np.empty((flat.shape[0], 4))
    first_call_safe(kn.b_quat, flat, out)
    return out.reshape(R.shape[:-2] + (4,))


# -- whole op-space vectors: k position values, then the orientation ---------------------------

def x_from_quaternion(name, x, k=3):
    """x = (position (k), quaternion (4)) (..., k + 4) -> (position, representation)."""
    x = _arr(x, k + 4, "x")
    if check(name) == "quaternion":
        return x.copy()
    return np.concatenate([x[..., :k], from_quaternion(name, x[..., k:])], axis=-1)


def x_to_quaternion(name, x, k=3):
    """(position (k), representation) (..., k + SIZE[name]) -> (position, quaternion)."""
    x = _arr(x, k + SIZE[check(name)], "x")
    if name == "quaternion":
        return x.copy()
    return np.concatenate([x[..., :k], to_quaternion(name, x[..., k:])], axis=-1)


def dx_from_quaternion(name, x, dx, k=3):
    """Rates of x in the representation, (..., k + SIZE[name]), from the quaternion form
    x (..., k + 4) and its rate dx = d(x)/dt (..., k + 4): (d(position)/dt, E(o) w) with
    w = 2 vec(dQ * conj(Q))."""
    x, dx = _arr(x, k + 4, "x"), _arr(dx, k + 4, "dx")
    if check(name) == "quaternion":
        return dx.copy()
    with np.errstate(invalid="ignore"):
        Q = x[..., k:] / np.linalg.norm(x[..., k:], axis=-1, keepdims=True)
        w = angular_velocity(Q, dx[..., k:])
        E = rate_map(name, from_quaternion(name, Q))
        return np.concatenate([dx[..., :k], np.einsum("...ij,...j->...i", E, w)], axis=-1)


def jacobian_from_task(name, x_rep, J_task, k=3):
    """dx/dq of the representation (..., k + SIZE[name], n) = [J_p; E(o) J_w] from the task
    Jacobian (..., k + 3, n) (linear rows, then the base-frame angular velocity rows) and
    x in the representation (..., k + SIZE[name])."""
    J_task = np.asarray(J_task, float)
    E = rate_map(name, np.asarray(x_rep, float)[..., k:])
    return np.concatenate([J_task[..., :k, :], E @ J_task[..., k:, :]], axis=-2)

