r"""Trajectories: small value objects with ``sample(t) -> (position, velocity, acceleration)``.

``sample`` accepts scalar or array ``t`` and always returns a trailing joint axis (result shape
``t.shape + (n,)``, n = 1 for a scalar profile), so one caller serves every profile; it is
clamped to the ends: before the start it holds the start, after the end it holds the goal with
zero velocity and acceleration. Attributes follow the input: scalar q0 and qf give float
attributes (``LSPB(0, 1, tf=2, amax=2).tb`` is a float), vectors give one entry per joint.

Formulas (derived in docs/trajectories.md):

* cubic from q0 to qf in T with end velocities v0, vf:
  a0 = q0, a1 = v0, a2 = 3 D / T^2 - (2 v0 + vf) / T, a3 = -2 D / T^3 + (v0 + vf) / T^2,
  D = qf - q0. With v0 = vf = 0 the peak speed is 1.5 |D| / T (at T/2) and the peak
  acceleration 6 |D| / T^2 (at the ends), so the shortest duration under dqmax, ddqmax is
  T = max(1.5 |D| / dqmax, sqrt(6 |D| / ddqmax)).
* LSPB (linear segment with parabolic blends) with acceleration a, duration T:
  tb = T / 2 - sqrt(a^2 T^2 - 4 a |D|) / (2 a), which needs T >= sqrt(4 |D| / a); cruise
  speed v = a tb. Minimum time under vmax, amax: T = |D| / vmax + vmax / amax when
  |D| >= vmax^2 / amax, else the triangular profile T = 2 sqrt(|D| / amax). Several joints
  end together at the slowest joint's time (``sync=True``, each keeping its amax and cruising
  slower) unless ``sync=False``.
* via points: each segment's duration from the rest-to-rest cubic rule above
  (:func:`via_times`), lengthened where the via velocities push the segment past a limit.

Accepted input, else an :class:`~pumasim.robot.InputError` naming the value and the range
(mostly its :class:`TrajectoryError`; strings, booleans and complex numbers raise its
:class:`~pumasim.robot.InputTypeError`), before anything is built: durations (tf, a via segment) in [SEGMENT_MIN, TIME_MAX] = [1e-9, 1e9] s, start and via
times in [-1e9, 1e9] s, speed and acceleration limits and a circle's radius in
[LIMIT_MIN, LIMIT_MAX] = [1e-9, 1e9], a constant rate in [-1e9, 1e9] rad/s, positions,
velocities, angles and sample times finite.
"""
from __future__ import annotations

import math

import numpy as np

from .checks import InputError, as_float, check_vec, short_repr

__all__ = ["TrajectoryError", "Cubic", "Quintic", "CubicVia", "LSPB", "ConstantRate",
           "Circle", "Line", "min_duration", "via_velocities", "via_times"]


class TrajectoryError(InputError):
    """Bad trajectory parameters (the message names the value and the accepted range)."""


LIMIT_MIN, LIMIT_MAX = 1e-9, 1e9    # a speed or acceleration limit outside is a typo
#                                     (1e-300 overflowed, 1e300 gave a blend time of -inf)
SEGMENT_MIN = 1e-9    # s: a shorter duration has no finite cubic in floats (1e-300: NaN)
TIME_MAX = 1e9        # s: the longest duration, the largest |t0| and |via time|, and the
#                       simulator's longest run (sim.DURATION_MAX; 1e200 overflowed)


def _vec(name, v, n=None, lo=-math.inf, hi=math.inf, what="finite"):
    """A scalar or 1-D vector of real numbers in [lo, hi] (``what`` says so in the message),
    broadcast to n entries when n is given; checks.as_float refuses strings, booleans and
    complex numbers."""
    a = np.atleast_1d(as_float(name, v))
    if a.ndim != 1:
        raise TrajectoryError(f"{name} must be a scalar or a 1-D vector, got shape {a.shape}")
    if not np.all(np.isfinite(a) & (a >= lo) & (a <= hi)):
        got = a.tolist() if np.ndim(v) else a[0].item()
        raise TrajectoryError(f"{name} must be {what}, got {short_repr(got)}")
    if n is not None and a.shape[0] not in (1, n):
        raise TrajectoryError(f"{name} must have {n} entries (one per joint), got {a.shape[0]}")
    return a if n is None else np.broadcast_to(a, (n,)).copy()


def _num(name, v, lo=-math.inf, hi=math.inf, what="a finite number"):
    """One real number in [lo, hi], as a float."""
    a = _vec(name, v, None, lo, hi, what)
    if np.ndim(v) != 0:
        raise TrajectoryError(f"{name} must be a single number, got shape {np.shape(v)}")
    return float(a[0])


def _positive(name, v, n):
    """A speed or acceleration limit per joint, in [LIMIT_MIN, LIMIT_MAX]."""
    return _vec(name, v, n, LIMIT_MIN, LIMIT_MAX,
                f"> 0, in [{LIMIT_MIN:g}, {LIMIT_MAX:g}]")


def _duration(name, v):
    """A duration in [SEGMENT_MIN, TIME_MAX] s."""
    return _num(name, v, SEGMENT_MIN, TIME_MAX,
                f"a finite duration in [{SEGMENT_MIN:g}, {TIME_MAX:g}] s")


def _start(t0):
    """A start time in [-TIME_MAX, TIME_MAX] s."""
    return _num("t0", t0, -TIME_MAX, TIME_MAX,
                f"a finite time in [-{TIME_MAX:g}, {TIME_MAX:g}] s")


def _is_scalar(*vals):
    return all(np.ndim(v) == 0 for v in vals)


def _pub(a, scalar):
    """A public attribute: a float for a scalar profile, else the per-joint array."""
    return float(a[0]) if scalar else a


def _time(t):
    t = as_float("t", t)
    if not np.all(np.isfinite(t)):
        raise TrajectoryError(f"sample times t must be finite, got {short_repr(t)}")
    return t


def _cubic_coeffs(q0, qf, T, v0, vf):
    """a0..a3 of the cubic from q0 to qf in T with end velocities v0, vf (arrays broadcast)."""
    D = qf - q0
    return np.array([q0, v0, 3 * D / T ** 2 - (2 * v0 + vf) / T,
                     -2 * D / T ** 3 + (v0 + vf) / T ** 2])


class _Profile:
    t0: float
    tf: float

    @property
    def duration(self):
        return self.tf - self.t0

    def __call__(self, t):
        return self.sample(t)


class _Poly(_Profile):
    """A polynomial in (t - t0) with coefficients (k+1, n), clamped outside [t0, tf]."""

    def __init__(self, coeffs, t0, tf, scalar=False):
        self._c = coeffs
        self.coeffs = coeffs[:, 0].copy() if scalar else coeffs
        self.t0, self.tf = float(t0), float(tf)

    def sample(self, t):
        t = _time(t)
        c = self._c
        tau = np.clip(t - self.t0, 0.0, self.tf - self.t0)[..., None]
        k = c.shape[0]
        pos = np.zeros(tau.shape[:-1] + (c.shape[1],))
        vel = np.zeros_like(pos)
        acc = np.zeros_like(pos)
        for i in range(k):
            pos = pos + c[i] * tau ** i
            if i >= 1:
                vel = vel + i * c[i] * tau ** (i - 1)
            if i >= 2:
                acc = acc + i * (i - 1) * c[i] * tau ** (i - 2)
        inside = ((t >= self.t0) & (t <= self.tf))[..., None]
        before = (t < self.t0)[..., None]
        # before the start: hold the start position, with the start velocity kept out
        vel = np.where(inside, vel, 0.0)
        acc = np.where(inside, acc, 0.0)
        pos = np.where(before, c[0], pos)
        return pos, vel, acc


class Cubic(_Poly):
    """Cubic from q0 to qf over [t0, t0 + tf] with end velocities dq0, dqf.

    >>> c = Cubic(0.0, 1.0, 2.0)
    >>> c.coeffs.tolist()                # a0..a3 = 0, 0, 3/4, -1/4 (scalar in: one column)
    [0.0, 0.0, 0.75, -0.25]
    >>> [float(v[0]) for v in c.sample(1.0)]
    [0.5, 0.75, 0.0]
    """

    def __init__(self, q0, qf, tf, dq0=0.0, dqf=0.0, t0=0.0):
        n = max(_vec("q0", q0).shape[0], _vec("qf", qf).shape[0])
        scalar = _is_scalar(q0, qf)
        q0, qf = _vec("q0", q0, n), _vec("qf", qf, n)
        v0, vf = _vec("dq0", dq0, n), _vec("dqf", dqf, n)
        T, t0 = _duration("tf", tf), _start(t0)
        super().__init__(_cubic_coeffs(q0, qf, T, v0, vf), t0, t0 + T, scalar)
        self.q0, self.qf = _pub(q0, scalar), _pub(qf, scalar)


class Quintic(_Poly):
    """Quintic from q0 to qf over [t0, t0 + tf] with end velocities and accelerations."""

    def __init__(self, q0, qf, tf, dq0=0.0, dqf=0.0, ddq0=0.0, ddqf=0.0, t0=0.0):
        n = max(_vec("q0", q0).shape[0], _vec("qf", qf).shape[0])
        scalar = _is_scalar(q0, qf)
        q0, qf = _vec("q0", q0, n), _vec("qf", qf, n)
        v0, vf, a0, af = (_vec(nm, v, n) for nm, v in
                          (("dq0", dq0), ("dqf", dqf), ("ddq0", ddq0), ("ddqf", ddqf)))
        T, t0 = _duration("tf", tf), _start(t0)
        D = qf - q0
        c3 = (20 * D - (8 * vf + 12 * v0) * T - (3 * a0 - af) * T ** 2) / (2 * T ** 3)
        c4 = (-30 * D + (14 * vf + 16 * v0) * T + (3 * a0 - 2 * af) * T ** 2) / (2 * T ** 4)
        c5 = (12 * D - 6 * (vf + v0) * T + (af - a0) * T ** 2) / (2 * T ** 5)
        super().__init__(np.array([q0, v0, a0 / 2, c3, c4, c5]), t0, t0 + T, scalar)
        self.q0, self.qf = _pub(q0, scalar), _pub(qf, scalar)


def via_velocities(points, times, rule="heuristic"):
    """Velocities at the points of a via path: "zero", "heuristic" (the course rule: 0 at the
    ends and where a joint reverses direction, else the average of the two segment slopes) or
    "continuous" (clamped cubic spline: continuous acceleration, zero end velocities)."""
    P, T = as_float("points", points), as_float("times", times)
    V = np.zeros_like(P)
    if rule == "zero":
        return V
    if rule == "heuristic":
        slope = np.diff(P, axis=0) / np.diff(T).reshape((-1,) + (1,) * (P.ndim - 1))
        a, b = slope[:-1], slope[1:]
        V[1:-1] = np.where(np.sign(a) * np.sign(b) > 0, 0.5 * (a + b), 0.0)
        return V
    if rule == "continuous":
        from scipy.interpolate import CubicSpline
        return CubicSpline(T, P, bc_type="clamped", axis=0)(T, 1)
    raise TrajectoryError(f"velocities must be an array, 'zero', 'heuristic' or 'continuous', "
                          f"got {rule!r}")


def _cubic_peaks(c, h):
    """Peak |velocity| and |acceleration| per joint of a cubic with coefficients c (4, n) in
    powers of tau over [0, h]: velocity at the ends and at its vertex, acceleration (linear) at
    the ends."""
    c1, c2, c3 = c[1], c[2], c[3]
    vel = lambda tau: c1 + 2 * c2 * tau + 3 * c3 * tau * tau          # noqa: E731
    vmax = np.maximum(np.abs(vel(0.0)), np.abs(vel(h)))
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.where(c3 != 0, -c2 / (3 * np.where(c3 != 0, c3, 1)), -1.0)
    inside = (tv > 0) & (tv < h)
    vmax = np.where(inside, np.maximum(vmax, np.abs(vel(np.where(inside, tv, 0.0)))), vmax)
    amax = np.maximum(np.abs(2 * c2), np.abs(2 * c2 + 6 * c3 * h))
    return vmax, amax


def _points(points):
    """Via points (k >= 2, n), or (k,) for one joint: (the (k, n) array, one-joint flag)."""
    P0 = as_float("points", points)
    P = P0[:, None] if P0.ndim == 1 else P0
    if P.ndim != 2 or P.shape[0] < 2 or P.shape[1] < 1:
        raise TrajectoryError(f"points must be (k >= 2, n), got shape {P0.shape}")
    check_vec("points", P, P.shape[1])                    # finite, else names the entry
    return P, P0.ndim == 1


PASSES = 20     # via_times: passes lengthening the offending segments before the last scaling


def via_times(points, dqmax, ddqmax, velocities="heuristic", t0=0.0):
    """Limits-driven times for a via path ``points`` (k, n) (or (k,) for one joint): each
    segment takes the rest-to-rest cubic time of :func:`min_duration`,
    max_i max(1.5 |D_i| / dqmax_i, sqrt(6 |D_i| / ddqmax_i)); with non-zero via velocities
    ("heuristic", "continuous") a segment they push past a limit is lengthened by its ratio
    max(peak |dq| / dqmax, sqrt(peak |ddq| / ddqmax)), the velocities recomputed, for up to
    PASSES passes; if a limit is still passed, every segment is lengthened by the largest
    ratio, which meets every limit exactly (the velocities scale as 1 / s, the accelerations
    as 1 / s^2). Every joint then respects |dq| <= dqmax and |ddq| <= ddqmax. Returns the k
    times, starting at t0.

    >>> via_times([0.0, 1.0, 3.0], 1.0, 6.0, "zero").tolist()   # segments 1.5 * 1 and 1.5 * 2
    [0.0, 1.5, 4.5]
    """
    P, _ = _points(points)
    n = P.shape[1]
    vm, am, t0 = _positive("dqmax", dqmax, n), _positive("ddqmax", ddqmax, n), _start(t0)
    h = np.array([min_duration(P[i], P[i + 1], vm, am) for i in range(len(P) - 1)])
    if np.any(h <= 0):
        i = int(np.argmin(h))
        raise TrajectoryError(f"points {i} and {i + 1} are equal: a segment needs a distance "
                              f"> 0 to get a duration from the limits")
    if not isinstance(velocities, str):
        raise TrajectoryError("via_times takes a velocity rule ('zero', 'heuristic', "
                              "'continuous'), not an array: velocities given as numbers "
                              "need times given as numbers")

    def ratios(h):
        """Per segment: the factor its duration needs to meet every joint's limits."""
        V = via_velocities(P, np.concatenate([[0.0], np.cumsum(h)]), velocities)
        pv, pa = _cubic_peaks(_cubic_coeffs(P[:-1], P[1:], h[:, None], V[:-1], V[1:]),
                              h[:, None])
        return np.max(np.maximum(pv / vm, np.sqrt(pa / am)), axis=1)

    if velocities != "zero":
        for _ in range(PASSES):
            r = ratios(h)
            if r.max() <= 1 + 1e-12:
                break
            h = h * np.maximum(r, 1.0)
        else:
            h = h * max(1.0, ratios(h).max())
            if ratios(h).max() > 1 + 1e-9:      # (the scaling is exact: never, but say so)
                raise TrajectoryError(f"via_times found no times within the limits in "
                                      f"{PASSES} passes and a last scaling")
    return t0 + np.concatenate([[0.0], np.cumsum(h)])


class CubicVia(_Profile):
    """Piecewise cubic through ``points`` (k, n) at ``times`` (k,), strictly increasing.

    ``velocities``: an array (k, n), or "heuristic" (default; the course rule), "zero"
    (the seed report's choice) or "continuous" (continuous acceleration). ``segments`` holds
    each segment's :class:`Cubic`. One joint: ``points`` of shape (k,), and then
    ``points``, ``velocities`` are (k,) and ``coeffs`` is (k - 1, 4).
    :meth:`from_limits` derives the times from dqmax and ddqmax.

    >>> cv = CubicVia([0.0, 1.0, 3.0], [0.0, 1.0, 2.0])       # heuristic: mean slope 1.5
    >>> cv.velocities.tolist()
    [0.0, 1.5, 0.0]
    """

    def __init__(self, points, times, velocities="heuristic"):
        P, scalar = _points(points)
        T = _vec("times", as_float("times", times).reshape(-1), None, -TIME_MAX, TIME_MAX,
                 f"finite, in [-{TIME_MAX:g}, {TIME_MAX:g}] s")
        if T.shape[0] != P.shape[0]:
            raise TrajectoryError(f"times has {T.shape[0]} entries for {P.shape[0]} points")
        h = np.diff(T)
        if np.any((h < SEGMENT_MIN) | (h > TIME_MAX)):
            raise TrajectoryError(f"times must be strictly increasing, by at least "
                                  f"{SEGMENT_MIN:g} s and at most {TIME_MAX:g} s from point "
                                  f"to point, got {T.tolist()}")
        if velocities is None:
            velocities = "heuristic"
        if isinstance(velocities, str):
            V = via_velocities(P, T, velocities)
        else:
            V = as_float("velocities", velocities)
            V = V[:, None] if scalar and V.ndim == 1 else V
            if V.shape != P.shape:
                raise TrajectoryError(f"velocities must have shape "
                                      f"{P.shape[:1] if scalar else P.shape}, got {V.shape}")
            check_vec("velocities", V, P.shape[1])        # finite, else names the entry
        self._P, self._V = P, V
        self.points = P[:, 0].copy() if scalar else P
        self.velocities = V[:, 0].copy() if scalar else V
        self.times = T
        self.segments = [Cubic(P[i], P[i + 1], T[i + 1] - T[i], V[i], V[i + 1], t0=T[i])
                         for i in range(len(T) - 1)]
        self._scalar = scalar
        self.t0, self.tf = float(T[0]), float(T[-1])

    @classmethod
    def from_limits(cls, points, dqmax, ddqmax, velocities="heuristic", t0=0.0):
        """The via path with the times of :func:`via_times` (each segment as short as the
        limits allow).

        >>> CubicVia.from_limits([[0.0], [1.0], [3.0]], 1.0, 6.0, "zero").times.tolist()
        [0.0, 1.5, 4.5]
        """
        return cls(points, via_times(points, dqmax, ddqmax, velocities, t0), velocities)

    @property
    def segment_times(self):
        """Duration of each segment."""
        return np.diff(self.times)

    @property
    def coeffs(self):
        """(segments, 4, n): a0..a3 of each segment in powers of (t - t_i); (segments, 4) for
        one joint given as (k,) points."""
        c = np.array([s._c for s in self.segments])
        return c[..., 0] if self._scalar else c

    def sample(self, t):
        t = _time(t)
        idx = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.segments) - 1)
        out = [np.empty(t.shape + (self._P.shape[1],)) for _ in range(3)]
        for i, seg in enumerate(self.segments):
            m = idx == i
            if np.any(m):
                for o, v in zip(out, seg.sample(t[m])):
                    o[m] = v
        after = t > self.tf
        out[1][after] = 0.0
        out[2][after] = 0.0
        return tuple(out)


class LSPB(_Profile):
    """Linear segment with parabolic blends from q0 to qf, per joint.

    Give ``tf`` and ``amax`` (blend time from the formula above; an error states the minimum
    tf when tf is too short), ``tf`` and ``vmax``, or ``vmax`` and ``amax`` (minimum time;
    triangular when vmax is never reached). With ``vmax`` and ``amax`` and several joints,
    ``sync=True`` (default) makes every joint end at the slowest joint's minimum time, each
    joint keeping its amax and cruising slower (its blend time from the tf-and-amax formula);
    ``sync=False`` lets each joint finish at its own minimum time (``tf`` is then the last).
    With ``tf`` given the joints always end together.

    Attributes (floats for scalar q0, qf; else one entry per joint): ``tb`` (blend time),
    ``v`` (cruise speed, signed), ``a`` (blend acceleration, signed), ``tf_joint`` (when
    each joint arrives, relative to t0), ``tf_min`` (each joint's shortest duration under the
    given limits).

    >>> p = LSPB(0.0, 6 * np.pi, tf=20.0, amax=2 * np.pi / 25)   # the course's proj3
    >>> p.tb, round(p.v, 12), round(p.tf_min, 12)                 # tf_min = 10 sqrt(3)
    (5.0, 1.256637061436, 17.320508075689)
    >>> p = LSPB([0.0, 0.0], [1.0, 4.0], vmax=1.0, amax=1.0)      # joint 2 is the slowest
    >>> p.tf, p.tf_joint.tolist(), p.tf_min.tolist()
    (5.0, [5.0, 5.0], [2.0, 5.0])
    """

    def __init__(self, q0, qf, tf=None, vmax=None, amax=None, t0=0.0, sync=True):
        n = max(_vec("q0", q0).shape[0], _vec("qf", qf).shape[0])
        scalar = _is_scalar(q0, qf)
        q0, qf = _vec("q0", q0, n), _vec("qf", qf, n)
        D = qf - q0
        dist = np.abs(D)
        sgn = np.where(D >= 0, 1.0, -1.0)
        given = (tf is not None, vmax is not None, amax is not None)
        t0 = _start(t0)

        def blend(T, a):
            """tb and cruise speed of the (tf, amax) profile, per joint."""
            need = np.sqrt(4 * dist / a)
            if np.any(T < need * (1 - 1e-12)):
                i = int(np.argmax(need - T))
                raise TrajectoryError(f"tf = {T:g} s is too short for amax = {a[i]:g}: the "
                                      f"blend needs tf >= sqrt(4 |D| / amax) = {need.max():.6g} s")
            # tb = T/2 - sqrt(T^2/4 - D/a) written as (D/a) / (T/2 + sqrt(...)): no cancellation
            # for a large amax (its error was 1e-7 at amax = 1e9), no a^2 T^2 to overflow
            root = T / 2 + np.sqrt(np.maximum(T * T / 4 - dist / a, 0.0))
            tb = np.minimum(np.where(dist > 0, dist / a / np.where(dist > 0, root, 1.0), 0.0),
                            T / 2)
            return tb, a * tb, need, np.where(tb > 0, a, 0.0)

        if given[0] and given[2]:
            T = _duration("tf", tf)
            a = _positive("amax", amax, n)
            tb, v, tmin, acc = blend(T, a)
            if vmax is not None:
                vm = _positive("vmax", vmax, n)
                if np.any(v > vm * (1 + 1e-12)):
                    i = int(np.argmax(v / vm))
                    raise TrajectoryError(f"with tf = {T:g} and amax the cruise speed of joint "
                                          f"{i + 1}, {v[i]:.6g}, exceeds vmax = {vm[i]:.6g}")
                full = dist >= vm * vm / a
                tmin = np.where(full, dist / vm + vm / a, 2 * np.sqrt(dist / a))
            tfs = np.full(n, T)
        elif given == (True, True, False):
            T = _duration("tf", tf)
            vm = _positive("vmax", vmax, n)
            if np.any(dist > vm * T * (1 + 1e-12)):
                raise TrajectoryError(f"tf = {T:g} s is too short for vmax: needs tf >= "
                                      f"|D| / vmax = {(dist / vm).max():.6g} s")
            v = np.where(dist > 0, np.maximum(dist / T, np.minimum(vm, 2 * dist / T)), 0.0)
            tb = np.where(v > 0, T - dist / np.where(v > 0, v, 1), 0.0)
            acc = np.where(tb > 0, v / np.where(tb > 0, tb, 1), 0.0)
            tmin = dist / vm
            tfs = np.full(n, T)
        elif given == (False, True, True):
            vm, a = _positive("vmax", vmax, n), _positive("amax", amax, n)
            by_speed, tmin = _lspb_fastest(dist, vm, a)
            tb_fast = np.where(by_speed, vm / a, np.sqrt(dist / a))   # each joint's fastest
            if sync:
                T = float(tmin.max())
                tb, v, _, acc = blend(T, a)
                # the joint whose tmin is T: its own fastest profile (blend's square root
                # of about 0 gave v = vmax (1 + 1e-12) at the boundary of a full profile)
                over = v > vm
                tb, v = np.where(over, tb_fast, tb), np.minimum(v, vm)
                tfs = np.full(n, T)
            else:
                tb = tb_fast
                v = a * tb
                acc = np.where(tb > 0, a, 0.0)
                tfs = tmin
                T = float(tfs.max())
        else:
            raise TrajectoryError("LSPB needs (tf, amax), (tf, vmax) or (vmax, amax)")
        # the blends' acceleration is amax itself where it is given: v / tb rounds up to
        # 4/3 amax for a distance near the smallest float (v and tb are subnormal)
        self._q0, self._qf = q0, qf
        self._tb, self._v, self._a, self._T = tb, sgn * v, sgn * acc, tfs
        self.q0, self.qf = _pub(q0, scalar), _pub(qf, scalar)
        self.tb, self.v, self.a = _pub(tb, scalar), _pub(sgn * v, scalar), _pub(sgn * acc, scalar)
        self.tf_joint, self.tf_min = _pub(tfs, scalar), _pub(tmin, scalar)
        self.sync = bool(sync)
        self.t0 = t0
        self.tf = self.t0 + float(T)

    def sample(self, t):
        t = _time(t)
        tau = np.clip(t - self.t0, 0, None)[..., None]
        T, tb, v, a = self._T, self._tb, self._v, self._a
        tau = np.minimum(tau, T)
        q0, qf = self._q0, self._qf
        acc_ph = tau < tb
        dec_ph = tau > T - tb
        pos = np.where(acc_ph, q0 + 0.5 * a * tau ** 2,
                       np.where(dec_ph, qf - 0.5 * a * (T - tau) ** 2,
                                q0 + v * (tau - 0.5 * tb)))
        vel = np.where(acc_ph, a * tau, np.where(dec_ph, a * (T - tau), v))
        acc = np.where(acc_ph, a, np.where(dec_ph, -a, 0.0))
        done = (t[..., None] - self.t0) >= T
        before = (t < self.t0)[..., None]
        vel = np.where(done | before, 0.0, vel)
        acc = np.where(done | before, 0.0, acc)
        pos = np.where(done, qf, pos)
        return pos, vel, acc


class ConstantRate(_Profile):
    """theta(t) = rate (t - t0) (scalar), optionally ending at t0 + duration."""

    def __init__(self, rate, duration=None, t0=0.0):
        rate = _num("rate", rate, -LIMIT_MAX, LIMIT_MAX,
                    f"a finite rate in [-{LIMIT_MAX:g}, {LIMIT_MAX:g}] rad/s")
        t0 = _start(t0)
        T = math.inf if duration is None else _duration("duration", duration)
        self.rate, self.t0, self.tf = rate, t0, t0 + T

    def sample(self, t):
        t = _time(t)
        tau = np.clip(t - self.t0, 0, self.tf - self.t0)[..., None]
        moving = ((t >= self.t0) & (t < self.tf))[..., None]
        return self.rate * tau, np.where(moving, self.rate, 0.0), np.zeros_like(tau)


class Circle(_Profile):
    """A circle in the plane of the first two op-space coordinates, angle driven by a scalar
    profile theta(t) (e.g. :class:`ConstantRate` for proj2, :class:`LSPB` for proj3).

    x(t) = centre + radius (cos(phi0 + s theta), sin(phi0 + s theta)), alpha held; s = +1
    for counter-clockwise (direction="ccw"), -1 for clockwise. ``sample`` returns
    (xd, dxd, ddxd), each (..., 3) = (x, y, alpha).
    """

    def __init__(self, centre, radius, start_angle=0.0, direction="ccw", profile=None,
                 alpha=0.0):
        centre = _vec("centre", centre, 2)
        radius = _num("radius", radius, LIMIT_MIN, LIMIT_MAX,
                      f"> 0, in [{LIMIT_MIN:g}, {LIMIT_MAX:g}] m")
        phi0, alpha = _num("start_angle", start_angle), _num("alpha", alpha)
        if direction not in ("ccw", "cw"):
            raise TrajectoryError(f"direction must be 'ccw' or 'cw', got {direction!r}")
        self.centre, self.radius, self.phi0, self.alpha = centre, radius, phi0, alpha
        self.sgn = 1.0 if direction == "ccw" else -1.0
        self.profile = profile if profile is not None else ConstantRate(2 * np.pi / 5)
        self.t0, self.tf = self.profile.t0, self.profile.tf

    def sample(self, t):
        th, dth, ddth = (v[..., 0] for v in self.profile.sample(t))
        phi = self.phi0 + self.sgn * th
        c, s = np.cos(phi), np.sin(phi)
        r, sg = self.radius, self.sgn
        x = np.stack([self.centre[0] + r * c, self.centre[1] + r * s,
                      np.full_like(c, self.alpha)], -1)
        dx = np.stack([-r * s * sg * dth, r * c * sg * dth, np.zeros_like(c)], -1)
        ddx = np.stack([-r * s * sg * ddth - r * c * dth ** 2, r * c * sg * ddth - r * s * dth ** 2,
                        np.zeros_like(c)], -1)
        return x, dx, ddx


class Line(_Profile):
    """A straight line from p0 to p1 (any dimension), driven by a scalar profile s(t) in
    [0, 1] (default: a cubic over ``duration``)."""

    def __init__(self, p0, p1, duration=None, profile=None):
        p0 = _vec("p0", p0)
        p1 = _vec("p1", p1, p0.shape[0])
        if profile is None:
            if duration is None:
                raise TrajectoryError("Line needs a duration or a profile")
            profile = Cubic(0.0, 1.0, _duration("duration", duration))
        self.p0, self.p1, self.profile = p0, p1, profile
        self.t0, self.tf = profile.t0, profile.tf

    def sample(self, t):
        s, ds, dds = self.profile.sample(t)
        d = self.p1 - self.p0
        return self.p0 + s * d, ds * d, dds * d


def _lspb_fastest(D, vm, am):
    """Per joint, whether the fastest LSPB over distance D reaches vm (else it is a
    triangle), and its duration."""
    by_speed = D >= vm * vm / am
    return by_speed, np.where(by_speed, D / vm + vm / am, 2 * np.sqrt(D / am))


def min_duration(q0, qf, dqmax, ddqmax, profile="cubic", names=("dqmax", "ddqmax"),
                 axis="joint"):
    """Shortest duration for which every joint respects |dq| <= dqmax and |ddq| <= ddqmax with
    the given profile ("cubic" with zero end velocities, or "lspb"), all joints synchronised
    to the slowest (see the module docstring for the formulas); 0 when nothing moves, and at
    least SEGMENT_MIN (1e-9 s, the shortest duration a :class:`Cubic` takes) when it does.
    A move longer than TIME_MAX is refused naming the limit that makes it so (``names``: the
    limits' names, ``axis``: what they limit, for the message).

    >>> round(min_duration(0.0, 1.0, 1.0, 6.0), 12)      # max(1.5 * 1 / 1, sqrt(6 / 6))
    1.5
    """
    n = max(_vec("q0", q0).shape[0], _vec("qf", qf).shape[0])
    D = np.abs(_vec("qf", qf, n) - _vec("q0", q0, n))
    vm, am = _positive("dqmax", dqmax, n), _positive("ddqmax", ddqmax, n)
    if profile == "cubic":
        by_speed = 1.5 * D / vm >= np.sqrt(6 * D / am)
        Tj = np.maximum(1.5 * D / vm, np.sqrt(6 * D / am))
    elif profile == "lspb":
        by_speed, Tj = _lspb_fastest(D, vm, am)
    else:
        raise TrajectoryError(f"profile must be 'cubic' or 'lspb', got {profile!r}")
    T = float(Tj.max())
    if T > TIME_MAX:
        j = int(np.argmax(Tj))
        nm, lim = (names[0], vm[j]) if by_speed[j] else (names[1], am[j])
        raise TrajectoryError(f"the move would take {T:.3g} s ({axis} {j + 1}: distance "
                              f"{D[j]:.6g}, {nm} = {lim:.3g}), longer than the longest "
                              f"duration, {TIME_MAX:.0e} s: raise {nm}")
    return max(T, SEGMENT_MIN) if T > 0 else 0.0        # (the shortest a Cubic accepts)
