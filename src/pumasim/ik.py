"""Analytic inverse kinematics.

* planar arms (``puma3``, ``rrr``): x = (x, y, alpha). The wrist point is the tip minus the last
  link turned by alpha; the two links before it are a 2R arm with two elbow branches.
* two-joint planar arms (``planar2``): x = the tip's position in the plane of the two
  ``position_axes``: the 2R arm itself, two elbow branches.
* ``puma560``: x = (p, quaternion). The wrist centre is the tip minus the tool offset; joint 1
  from the shoulder offset (two shoulder branches), joints 2, 3 as the planar 2R arm in the
  turned arm plane (two elbow branches), joints 4, 5, 6 as Z-Y-Z Euler angles of the wrist
  rotation (two wrist branches): eight solutions.
* ``puma4``: x = (X, Y, Z, alpha). Joint 1 from the shoulder offset (two shoulder branches),
  then joints 2, 3, 5 as the planar arm in the turned arm plane (two elbow branches): four.
* ``puma1``: q = alpha.

Which of these a robot uses is its model file's ``ik`` field (the variant's table: ``planar``,
``planar2``, ``puma560``, ``puma4``, ``angle``; by default the one its op-space fits, see
:data:`pumasim.model.IK_KINDS`), not its name.

Every angle is returned in (-pi, pi]; alpha (a sum of joint angles) is matched modulo 2 pi.

The link geometry is read from the model itself (joint frames at q = 0), so the same code
serves the exact Puma geometry and the course's simplified arm.
"""
from __future__ import annotations

import math

import numpy as np

from .checks import InputError, check_vec
from .model import IK_KINDS, ik_fit_text
from .orientation import normalized

__all__ = ["UnreachableError", "solve", "branch_names"]


class UnreachableError(InputError):
    """The goal is outside the workspace (the message gives the reachable range; ``why``
    holds that reason alone: which distance, its value and the range)."""
    why = ""


def _wrap(a):
    """Angles into (-pi, pi]."""
    return np.pi - (np.pi - a) % (2 * np.pi)


def _rot2(phi, v):
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


class _Planar:
    """Geometry of a chain of parallel joints, in plane coordinates (u, v)."""

    def __init__(self, T0, joints, end_point, u, v, mixed=False):
        """``mixed``: the joint axes may point either way along the normal (each joint's
        turn in the plane is its sign times q); else they must all point the same way
        (``sigma``, the sign)."""
        sig = np.array([T0[j, :3, 2] @ np.cross(u, v) for j in joints])
        if not np.allclose(np.abs(sig), 1, atol=1e-9):
            raise NotImplementedError("joints are not parallel to the plane normal")
        if not mixed and not np.allclose(sig, sig[0]):
            raise NotImplementedError("joint axes point opposite ways along the plane normal")
        self.signs = np.sign(sig)
        self.sigma = float(self.signs[0])
        pts = [T0[j, :3, 3] for j in joints] + [end_point]
        P = np.array([[p @ u, p @ v] for p in pts])
        self.p0 = P[0]
        self.r = np.diff(P, axis=0)            # link vectors at q = 0

    def solve2(self, w, branch):
        """Joint angles (q_a, q_b) of the first two links reaching point w (..., 2)."""
        r0, r1 = self.r[0], self.r[1]
        l0, l1 = np.hypot(*r0), np.hypot(*r1)
        d = w - self.p0
        dd = np.einsum("...i,...i->...", d, d)
        D = (dd - l0 ** 2 - l1 ** 2) / (2 * l0 * l1)
        reach = (abs(l0 - l1), l0 + l1)
        th0, th1 = math.atan2(r0[1], r0[0]), math.atan2(r1[1], r1[0])
        beta = branch * np.arccos(np.clip(D, -1, 1)) - (th1 - th0)
        vv = r0 + _rot2(beta, np.broadcast_to(r1, beta.shape + (2,)))
        a = np.arctan2(d[..., 1], d[..., 0]) - np.arctan2(vv[..., 1], vv[..., 0])
        elbow = self.p0 + _rot2(a, np.broadcast_to(r0, a.shape + (2,)))
        ok = np.abs(D) <= 1 + 1e-12
        return self.signs[0] * a, self.signs[1] * beta, elbow, ok, reach, np.sqrt(dd)


def _up_then_down(geo, w):
    """The two arm branches of the planar problem geo reaching w, as ((q_a, q_b, ok) of the
    higher elbow, of the lower) per row ("up", "down": the elbow above or below the line
    from the shoulder to w), and the reach and distance of solve2."""
    arms = [geo.solve2(w, br) for br in (1.0, -1.0)]
    swap = arms[1][2][:, 1] > arms[0][2][:, 1]
    ordered = [tuple(np.where(swap, arms[1 - i][c], arms[i][c]) for c in (0, 1, 3))
               for i in (0, 1)]
    return ordered, arms[0][4], arms[0][5]


def _planar_geometry(robot, mixed=False):
    md = robot.model
    T0 = robot.joint_frames(np.zeros(robot.dof))
    u, v = md.selection[0], md.selection[1]
    return _Planar(T0, list(range(robot.dof)), T0[-1, :3, 3], u, v, mixed)


def branch_names(robot):
    """Labels of the solutions that ``ik(x)`` returns, in order (by the model's ``ik``)."""
    kind = robot.model.ik
    if kind == "puma560":
        return [f"{s}-{e}-{w}" for s in ("right", "left") for e in ("up", "down")
                for w in ("noflip", "flip")]
    if kind == "angle":
        return ["only"]
    if kind == "puma4" or robot.model.opspace == "position_angle":
        return [f"{s}-{e}" for s in ("right", "left") for e in ("up", "down")]
    return ["up", "down"]


def _raise_unreachable(ok, x, what, reach, dist):
    bad = int(np.argmin(ok.reshape(-1)))
    entry = f" (batch entry {bad})" if ok.size > 1 else ""
    why = (f"{what} distance {float(dist.reshape(-1)[bad]):.6g} m is outside the reachable "
           f"range [{reach[0]:.6g}, {reach[1]:.6g}] m")
    e = UnreachableError(f"goal x = {np.round(x.reshape(-1, x.shape[-1])[bad], 6).tolist()}"
                         f"{entry} is unreachable: {why}")
    e.why = why
    raise e


def _planar_solutions(robot, X, nan_unreachable):
    try:
        geo = _planar_geometry(robot)
    except NotImplementedError as e:
        raise NotImplementedError(f"planar IK of {robot.name!r}: {e} (it solves three parallel "
                                  f"joints turning the same way; ik = \"none\" in the model "
                                  f"file says there is no IK)") from None
    md = robot.model
    if not np.allclose(md.angle_weights, 1):
        raise NotImplementedError("planar IK needs alpha = sum of the joint angles")
    alpha = X[:, 2]
    w = X[:, :2] - _rot2(geo.sigma * alpha, np.broadcast_to(geo.r[2], (len(X), 2)))
    arms, reach, dist = _up_then_down(geo, w)
    ok = arms[0][2]                         # (both branches reach, or neither)
    if not np.all(ok) and not nan_unreachable:
        _raise_unreachable(ok, X, "wrist", reach, dist)
    S = np.stack([_wrap(np.stack([a, b, alpha - a - b], axis=-1))     # sum(q) = alpha
                  for a, b, _ in arms], axis=1)                       # mod 2 pi
    S[~ok] = np.nan
    return S


def _planar2_solutions(robot, X, nan_unreachable):
    """x = the tip's position (u, v) in the plane of the position axes: the 2R arm."""
    try:
        geo = _planar_geometry(robot, mixed=True)
    except NotImplementedError:
        raise NotImplementedError(
            f"planar2 IK needs both joint axes normal to the plane of position_axes "
            f"{list(robot.model.position_axes)}; {robot.name!r}'s are not") from None
    if min(np.hypot(*geo.r[0]), np.hypot(*geo.r[1])) < 1e-12:
        raise NotImplementedError(f"planar2 IK needs two links of nonzero length in the plane "
                                  f"of position_axes; a link of {robot.name!r} has none")
    arms, reach, dist = _up_then_down(geo, X)
    ok = arms[0][2]                         # (both branches reach, or neither)
    if not np.all(ok) and not nan_unreachable:
        _raise_unreachable(ok, X, "tip", reach, dist)
    S = np.stack([_wrap(np.stack([a, b], axis=-1)) for a, b, _ in arms], axis=1)
    S[~ok] = np.nan
    return S


def _puma4_solutions(robot, X, nan_unreachable):
    """(X, Y, Z, alpha) of the 4-DOF Puma: joint 1 turns the arm plane (offset d from the base
    axis), joints 2, 3, 5 are the planar arm in it."""
    md = robot.model
    if not np.allclose(md.angle_weights, [0, 1, 1, 1]):
        raise NotImplementedError("puma4 IK needs alpha = q2 + q3 + q5")
    T0 = robot.joint_frames(np.zeros(robot.dof))
    ex, ey, ez = np.eye(3)
    geo = _Planar(T0, [1, 2, 3], T0[-1, :3, 3], ex, ez)
    d = float(T0[-1, :3, 3] @ ey)
    p, alpha = X[:, :3], X[:, 3]
    rho2 = p[:, 0] ** 2 + p[:, 1] ** 2
    ok_s = rho2 >= d * d - 1e-12
    last = _rot2(geo.sigma * alpha, np.broadcast_to(geo.r[2], (len(X), 2)))
    sols, oks = [], []
    for shoulder in (1.0, -1.0):
        Xs = shoulder * np.sqrt(np.maximum(rho2 - d * d, 0))
        q1 = np.arctan2(p[:, 1], p[:, 0]) - np.arctan2(d, Xs)
        w = np.stack([Xs, p[:, 2]], axis=-1) - last
        arms, reach, dist = _up_then_down(geo, w)
        sols.append(np.stack([_wrap(np.stack([q1, a, b, alpha - a - b], axis=-1))
                              for a, b, _ in arms], axis=1))
        oks.append(np.stack([ok & ok_s for _, _, ok in arms], axis=1))
    S, OK = np.concatenate(sols, axis=1), np.concatenate(oks, axis=1)
    # each shoulder is its own planar problem: a branch may be out of reach while another
    # is not; the goal is unreachable only when no branch reaches it
    if not nan_unreachable and not np.all(np.any(OK, axis=1)):
        if not np.all(ok_s):
            _raise_unreachable(ok_s, X, "tip distance from the base axis", (d, math.inf),
                               np.sqrt(rho2))
        _raise_unreachable(np.any(OK, axis=1), X, "wrist", reach, dist)
    S[~OK] = np.nan
    return S


def _puma560_solutions(robot, X, nan_unreachable):
    md = robot.model
    alphas = [md.chain.links[k - 1].alpha for k in md.active]
    if not np.allclose(alphas[3:], [np.pi / 2, -np.pi / 2, np.pi / 2]) or \
            not np.allclose(md.tool[:3, :3], np.eye(3)):
        raise NotImplementedError("the analytic IK needs the Puma's spherical wrist")
    N = len(X)
    p = X[:, :3]
    Qn = normalized(X[:, 3:], "x's quaternion")
    w_, x_, y_, z_ = Qn.T
    R = np.stack([np.stack([1 - 2 * (y_ * y_ + z_ * z_), 2 * (x_ * y_ - w_ * z_), 2 * (x_ * z_ + w_ * y_)], -1),
                  np.stack([2 * (x_ * y_ + w_ * z_), 1 - 2 * (x_ * x_ + z_ * z_), 2 * (y_ * z_ - w_ * x_)], -1),
                  np.stack([2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_), 1 - 2 * (x_ * x_ + y_ * y_)], -1)],
                 axis=1)
    pw = p - R @ md.tool[:3, 3]
    T0 = robot.joint_frames(np.zeros(6))
    wrist0 = T0[5, :3, 3]
    ex, ey, ez = np.eye(3)
    geo = _Planar(T0, [1, 2], wrist0, ex, ez)
    d = float(wrist0 @ ey)
    rho2 = pw[:, 0] ** 2 + pw[:, 1] ** 2
    ok_s = rho2 >= d * d - 1e-12
    sols = np.full((N, 8, 6), np.nan)
    k = 0
    all_ok = ok_s.copy()
    for shoulder in (1.0, -1.0):
        Xs = shoulder * np.sqrt(np.maximum(rho2 - d * d, 0))
        q1 = np.arctan2(pw[:, 1], pw[:, 0]) - np.arctan2(d, Xs)
        wpl = np.stack([Xs, pw[:, 2]], axis=-1)
        arms, reach, dist = _up_then_down(geo, wpl)
        for a, b, ok in arms:
            all_ok &= ok
            q123 = np.stack([q1, a, b], -1)
            T3 = robot.frames(np.concatenate([q123, np.zeros((N, 3))], axis=1))
            R03 = T3[:, robot.frame_names.index("3"), :3, :3]
            M = np.swapaxes(R03, -1, -2) @ R
            Rx = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])   # Rx(-pi/2)
            Mp = Rx @ M                                           # = Rz(q4) Ry(q5) Rz(q6)
            for wflip in (1.0, -1.0):
                s5 = wflip * np.hypot(Mp[:, 0, 2], Mp[:, 1, 2])
                q5 = np.arctan2(s5, Mp[:, 2, 2])
                deg = np.abs(s5) < 1e-10
                q4 = np.where(deg, 0.0, np.arctan2(Mp[:, 1, 2] * np.sign(s5 + deg),
                                                   Mp[:, 0, 2] * np.sign(s5 + deg)))
                q6 = np.where(deg, np.arctan2(Mp[:, 1, 0], Mp[:, 0, 0]) - q4,
                              np.arctan2(Mp[:, 2, 1] * np.sign(s5 + deg),
                                         -Mp[:, 2, 0] * np.sign(s5 + deg)))
                sols[:, k] = _wrap(np.stack([q1, a, b, q4, q5, q6], -1))
                k += 1
    if not np.all(all_ok):
        if not nan_unreachable:
            if not np.all(ok_s):
                _raise_unreachable(ok_s, X, "wrist-centre distance from the base axis",
                                   (d, math.inf), np.sqrt(rho2))
            _raise_unreachable(all_ok, X, "wrist-centre", reach, dist)
        sols[~all_ok] = np.nan
    return sols


def _flag(name, v):
    """A switch: True / False, 1 / 0 or None (False); anything else is refused."""
    if v is None or isinstance(v, (bool, np.bool_)) or (isinstance(v, (int, np.integer))
                                                        and v in (0, 1)):
        return bool(v)
    raise InputError(f"{name} must be True or False, got {v!r}")


def _limits(robot, within_limits):
    """(q_min, q_max) of ``within_limits``: False / 0 / None (none), the model's (True / 1),
    or a pair."""
    if within_limits is None or isinstance(within_limits, (bool, np.bool_, int, np.integer)):
        try:
            on = _flag("within_limits", within_limits)
        except InputError:
            raise InputError(f"within_limits must be True, False or (q_min, q_max), got "
                             f"{within_limits!r}") from None
        return (robot.model.q_min, robot.model.q_max) if on else None
    try:
        lo, hi = within_limits
    except (TypeError, ValueError):
        raise InputError(f"within_limits must be True, False or (q_min, q_max), got "
                         f"{within_limits!r}") from None
    return (check_vec("within_limits q_min", lo, robot.dof, batch=False)[0][0],
            check_vec("within_limits q_max", hi, robot.dof, batch=False)[0][0])


def solve(robot, x, elbow=None, *, within_limits=False, nan_unreachable=False):
    """All analytic IK solutions of x: shape (..., k, n), ordered as ``branch_names(robot)``;
    with ``elbow`` (a branch name, or +1 / -1 for "up" / "down") only that branch (..., n);
    for the puma560 a part of a name ("up", "left", "flip"; +1 / -1) gives the branches that
    have it (..., k, n), in the order of the names.

    Unreachable goals raise :class:`UnreachableError` naming the goal and the reachable range
    (or give NaN rows with ``nan_unreachable=True``). ``within_limits=True`` gives each
    joint angle as its first turn (by 2 pi) inside the model's [q_min, q_max] (or inside
    ``within_limits=(q_min, q_max)``, a simulator's), and NaN rows for the solutions that
    have none.

    >>> import pumasim
    >>> r = pumasim.robot("rrr")
    >>> S = r.ik(r.x([0.3, -0.5, 0.2]))          # both elbow branches, angles in (-pi, pi]
    >>> bool(np.allclose(r.x(S)[:, :2], r.x([0.3, -0.5, 0.2])[:2]))
    True
    >>> any(np.allclose(s, [0.3, -0.5, 0.2]) for s in S)
    True
    """
    nan_unreachable = _flag("nan_unreachable", nan_unreachable)
    X, bs = check_vec("x", x, robot.m)
    kind = robot.model.ik                 # the model file's choice (pumasim.model.IK_KINDS)
    if kind == "planar":
        S = _planar_solutions(robot, X, nan_unreachable)
    elif kind == "planar2":
        S = _planar2_solutions(robot, X, nan_unreachable)
    elif kind == "puma560":
        S = _puma560_solutions(robot, X, nan_unreachable)
    elif kind == "puma4":
        S = _puma4_solutions(robot, X, nan_unreachable)
    elif kind == "angle":
        S = _wrap(X[:, None, :] / robot.model.angle_weights)
    else:
        md = robot.model
        kinds = "; ".join(f"{ik_fit_text(*fits)} (ik = {k!r})" for k, fits in IK_KINDS.items())
        raise NotImplementedError(
            f"no analytic IK for {robot.name!r}, "
            f"{ik_fit_text(md.opspace, robot.dof, len(md.position_axes))}; pumasim solves {kinds} "
            f"(puma1, puma3, rrr, puma4, puma560, two-joint planar arms)")
    lims = _limits(robot, within_limits)
    if lims is not None:        # a joint angle is also its turns by 2 pi: the first one in
        lo, hi = lims           # range, if any
        S = np.where((S >= lo) & (S <= hi), S, lo + (S - lo) % (2 * np.pi))
        bad = np.any(~(S <= hi), axis=-1)
        S = np.where(bad[..., None], np.nan, S)
    names = branch_names(robot)
    if elbow is not None:
        number = isinstance(elbow, (int, float, np.integer, np.floating)) and \
            not isinstance(elbow, (bool, np.bool_))     # (np.sign(...) gives +-1.0)
        key = elbow if isinstance(elbow, str) else \
            {1: "up", -1: "down"}.get(elbow) if number else None
        matches = [i for i, nm in enumerate(names) if key is not None and
                   (nm == key or key in nm.split("-"))]
        if not matches:
            raise InputError(f"elbow must be one of {names} (or +1 / -1), got {elbow!r}")
        S = S[:, matches[0]] if len(matches) == 1 or kind != "puma560" else S[:, matches]
        return S.reshape(bs + S.shape[1:])
    return S.reshape(bs + S.shape[1:])
