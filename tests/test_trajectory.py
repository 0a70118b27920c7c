"""Trajectories: the seed report's right numbers, hand-derived checks, properties, bad input."""
import math

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from pumasim.robot import InputError, InputTypeError
from pumasim.trajectory import (LSPB, Circle, ConstantRate, Cubic, CubicVia, Line, Quintic,
                                TrajectoryError, min_duration, via_times)

P = [[0, 0, 0], [-math.pi / 4, math.pi / 2, 0], [-math.pi / 2, math.pi / 4, 0]]
T = [0, 2.5, 5]


def test_seed_report_via_spline_zero_velocities():
    c = CubicVia(P, T, "zero").coeffs
    # hand: a2 = 3 D / T^2, a3 = -2 D / T^3 with T = 2.5
    np.testing.assert_allclose(c[0, 2], [3 * (-math.pi / 4) / 6.25, 3 * (math.pi / 2) / 6.25, 0])
    np.testing.assert_allclose(c[0, 3], [2 * (math.pi / 4) / 15.625, -2 * (math.pi / 2) / 15.625, 0])
    np.testing.assert_allclose(np.round(c[0, 2], 2), [-0.38, 0.75, 0])
    np.testing.assert_allclose(np.round(c[1], 2), [[-0.79, 1.57, 0], [0, 0, 0], [-0.38, -0.38, 0],
                                                   [0.1, 0.1, 0]])


def test_heuristic_via_velocities():
    cv = CubicVia(P, T, "heuristic")
    # joint 1 keeps going down: average slope -pi/10; joint 2 reverses: 0; joint 3 stays: 0
    np.testing.assert_allclose(cv.velocities[1], [-math.pi / 10, 0, 0])
    np.testing.assert_allclose(cv.velocities[[0, 2]], 0)


@pytest.mark.parametrize("rule", ["zero", "heuristic", "continuous"])
def test_via_continuity(rule):
    cv = CubicVia(P, T, rule)
    eps = 1e-9
    for tv, pv in zip(T, P):
        np.testing.assert_allclose(cv.sample(tv)[0], pv, atol=1e-12)
    lo, hi = cv.sample(2.5 - eps), cv.sample(2.5 + eps)
    np.testing.assert_allclose(lo[1], hi[1], atol=1e-7)
    if rule == "continuous":
        np.testing.assert_allclose(lo[2], hi[2], atol=1e-6)


def test_report_proj3_blend():
    p = LSPB(0, 6 * math.pi, tf=20, amax=2 * math.pi / 25)
    assert type(p.tb) is float and p.tb == pytest.approx(5.0, abs=1e-12)
    # the minimum duration is 10 sqrt(3)
    with pytest.raises(TrajectoryError, match=r"tf >= sqrt\(4 \|D\| / amax\) = 17.3205"):
        LSPB(0, 6 * math.pi, tf=17.3, amax=2 * math.pi / 25)
    LSPB(0, 6 * math.pi, tf=10 * math.sqrt(3), amax=2 * math.pi / 25)


def test_cubic_min_duration_is_not_the_seed_reports():
    """Peak speed of a rest-to-rest cubic is 1.5 D / T (not 3 D / T as the seed report says)."""
    D, vmax, amax = 1.0, 1.0, 100.0
    T = min_duration(0, D, vmax, amax, "cubic")
    assert T == pytest.approx(1.5)
    t = np.linspace(0, T, 20001)
    _, v, a = Cubic(0, D, T).sample(t)
    assert np.abs(v).max() == pytest.approx(vmax, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       st.lists(st.floats(0.2, 3), min_size=3, max_size=3),
       st.lists(st.floats(0.2, 5), min_size=3, max_size=3),
       st.sampled_from(["cubic", "lspb"]))
def test_min_duration_binding_joint(q0, qf, vm, am, profile):
    q0, qf, vm, am = map(np.array, (q0, qf, vm, am))
    if np.abs(qf - q0).max() < 1e-3:
        return
    Tm = min_duration(q0, qf, vm, am, profile)
    prof = Cubic(q0, qf, Tm) if profile == "cubic" else LSPB(q0, qf, tf=Tm, amax=am)
    t = np.linspace(0, Tm, 4001)
    # analytic peaks
    if profile == "cubic":
        pv, pa = 1.5 * np.abs(qf - q0) / Tm, 6 * np.abs(qf - q0) / Tm ** 2
    else:
        pv, pa = np.abs(prof.v), np.where(np.abs(qf - q0) > 0, am, 0)
    assert np.all(pv <= vm * (1 + 1e-9)) and np.all(pa <= am * (1 + 1e-9))
    ratio = np.maximum(pv / vm, pa / am)
    assert ratio.max() == pytest.approx(1.0, abs=1e-9)
    _, v, a = prof.sample(t)
    assert np.all(np.abs(v) <= vm * (1 + 1e-9) + 1e-12)
    np.testing.assert_allclose(prof.sample(Tm)[0], qf, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(0.1, 3), st.floats(0.1, 5))
# a hypothesis find: a full profile at its boundary (dist = 0.12501, vmax^2 / amax = 0.125)
# cruised at vmax (1 + 1.1e-12)
@example(q0=0.125, qf=-1e-05, vm=0.125, am=0.125)
def test_lspb_area_equals_distance(q0, qf, vm, am):
    p = LSPB(q0, qf, vmax=vm, amax=am)
    t = np.linspace(0, p.tf, 200001)
    _, v, _ = p.sample(t)
    area = np.trapezoid(v[:, 0], t)
    assert area == pytest.approx(qf - q0, abs=1e-6 * max(1, abs(qf - q0)))
    assert np.abs(v).max() <= vm * (1 + 1e-12)


def test_clamping_and_quintic():
    c = Cubic([0, 1], [1, 3], 2.0, t0=1.0)
    p, v, a = c.sample([0.0, 5.0])
    np.testing.assert_allclose(p, [[0, 1], [1, 3]])
    np.testing.assert_allclose(v, 0)
    qn = Quintic(0, 1, 1.0, ddq0=0.5, ddqf=-0.5)
    p, v, a = qn.sample(np.array([0.0, 1.0]))
    np.testing.assert_allclose(a[:, 0], [0.5, -0.5], atol=1e-12)
    np.testing.assert_allclose(p[:, 0], [0, 1], atol=1e-12)


def test_circle_derivatives():
    circ = Circle((0.6, 0.35), 0.2, profile=LSPB(0, 6 * math.pi, tf=20, amax=2 * math.pi / 25))
    t = np.linspace(0.1, 19.9, 50)
    h = 1e-6
    x, dx, ddx = circ.sample(t)
    np.testing.assert_allclose(dx, (circ.sample(t + h)[0] - circ.sample(t - h)[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(ddx, (circ.sample(t + h)[1] - circ.sample(t - h)[1]) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(x[:, :2] - [0.6, 0.35], axis=1), 0.2)
    x0 = Circle((0.6, 0.35), 0.2, profile=ConstantRate(1.0)).sample(0.0)[0]
    np.testing.assert_allclose(x0, [0.8, 0.35, 0.0])
    ln = Line([0, 0], [1, 2], duration=2.0)
    np.testing.assert_allclose(ln.sample(2.0)[0], [1, 2])


@pytest.mark.parametrize("make,match", [
    (lambda: Cubic(0, 1, 0.0), "tf must be"),
    (lambda: CubicVia([[0], [1], [2]], [0, 2, 1]), "strictly increasing"),
    (lambda: LSPB(0, 1, vmax=-1, amax=1), "vmax must be > 0"),
    (lambda: Cubic([0, 0], [1, 1, 1], 1.0), "entries"),
    (lambda: CubicVia([[0, 0], [1, 1]], [0, 1, 2]), "times has 3 entries"),
    (lambda: min_duration(0, 1, 1, 1, "quartic"), "profile must be"),
])
def test_bad_input(make, match):
    with pytest.raises(TrajectoryError, match=match):
        make()


def test_vectorised_sampling_shape():
    cv = CubicVia(np.zeros((3, 6)) + np.arange(3)[:, None], [0, 1, 2])
    q, dq, ddq = cv.sample(np.linspace(0, 2, 1_000_000))
    assert q.shape == (1_000_000, 6)


# -- scalar in, scalar out -------------------------------------------------------------------

def test_scalar_profiles_have_float_attributes():
    p = LSPB(0, 6 * math.pi, tf=20, amax=2 * math.pi / 25)
    assert p.tb == 5.0                               # the README tour's number, exactly
    a = 2 * math.pi / 25
    for name, want in (("tb", 5.0), ("v", a * 5), ("a", a), ("q0", 0.0), ("qf", 6 * math.pi),
                       ("tf_joint", 20.0), ("tf_min", 10 * math.sqrt(3)), ("tf", 20.0),
                       ("t0", 0.0), ("duration", 20.0)):
        val = getattr(p, name)
        assert type(val) is float, name
        assert val == pytest.approx(want, rel=1e-12), name
    for prof in (LSPB(1.0, -2.0, vmax=1.0, amax=2.0), LSPB(1.0, -2.0, tf=4.0, vmax=1.0)):
        assert all(type(getattr(prof, k)) is float for k in ("tb", "v", "a", "tf_joint", "tf_min"))
        assert prof.v < 0 and prof.a < 0
    c = Cubic(0.0, 2.0, 2.0)
    assert type(c.q0) is float and type(c.qf) is float
    np.testing.assert_allclose(c.coeffs, [0, 0, 1.5, -0.5])        # 3 D / T^2, -2 D / T^3
    assert Quintic(0.0, 1.0, 1.0).coeffs.tolist() == [0, 0, 0, 10, -15, 6]
    cv = CubicVia([0.0, 1.0, 3.0], [0.0, 1.0, 2.0])
    assert cv.points.shape == (3,) and cv.velocities.shape == (3,) and cv.coeffs.shape == (2, 4)
    np.testing.assert_allclose(cv.velocities, [0, 1.5, 0])          # mean of slopes 1 and 2
    # sample keeps the joint axis, for scalar and vector profiles alike
    assert p.sample(3.0)[0].shape == (1,) and p.sample([1.0, 2.0])[0].shape == (2, 1)
    # vector in, vector out
    pv = LSPB([0, 0], [1, 2], tf=3, amax=2)
    assert pv.tb.shape == (2,) and Cubic([0], [1], 1).coeffs.shape == (4, 1)


# -- synchronised LSPB ----------------------------------------------------------------------

def test_lspb_synchronised_to_the_slowest_joint():
    D = np.array([1.0, 1.7, 0.45])
    vm, am = 1.0, 2.0
    # hand: joint 2 cruises (D >= vm^2 / am = 0.5): T = D / vm + vm / am = 1.7 + 0.5 = 2.2;
    # joint 1 alone would take 1.0 + 0.5 = 1.5, joint 3 (triangular) 2 sqrt(0.45 / 2) = 0.9487
    p = LSPB(np.zeros(3), D, vmax=vm, amax=am)
    assert p.sync and p.tf == pytest.approx(2.2, abs=1e-12)
    np.testing.assert_allclose(p.tf_joint, 2.2, atol=1e-12)
    np.testing.assert_allclose(p.tf_min, [1.5, 2.2, 2 * math.sqrt(0.225)], atol=1e-12)
    # each joint keeps amax: tb = T / 2 - sqrt(am^2 T^2 - 4 am D) / (2 am)
    tb = 1.1 - np.sqrt(4 * 4.84 - 8 * D) / 4
    np.testing.assert_allclose(p.tb, tb, atol=1e-12)
    np.testing.assert_allclose(p.a, am)
    np.testing.assert_allclose(p.v, am * tb, atol=1e-12)
    assert np.all(np.abs(p.v) <= vm * (1 + 1e-12))
    t = np.linspace(0, 2.2, 22001)
    q, dq, ddq = p.sample(t)
    # every joint arrives at 2.2 s, none earlier
    np.testing.assert_allclose(q[-1], D, atol=1e-12)
    assert np.all(q[-50] < D - 1e-6)
    assert np.all(np.abs(dq) <= vm + 1e-12) and np.all(np.abs(ddq) <= am + 1e-12)
    np.testing.assert_allclose(np.trapezoid(dq, t, axis=0), D, atol=1e-6)

    ind = LSPB(np.zeros(3), D, vmax=vm, amax=am, sync=False)
    np.testing.assert_allclose(ind.tf_joint, [1.5, 2.2, 2 * math.sqrt(0.225)], atol=1e-12)
    assert ind.tf == pytest.approx(2.2)
    q, _, _ = ind.sample(np.array([1.5, 0.95]))
    assert q[0, 0] == pytest.approx(1.0) and q[1, 2] == pytest.approx(0.45)
    np.testing.assert_allclose(ind.tb, [0.5, 0.5, math.sqrt(0.225)], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       st.lists(st.floats(0.2, 3), min_size=3, max_size=3),
       st.lists(st.floats(0.2, 5), min_size=3, max_size=3))
# CI's find: a subnormal distance gave v / tb = 2 for amax = 1.5 (both rounded)
@example(qf=[0.0, 1.0, 5e-324], vm=[1.0, 1.0, 1.0], am=[1.0, 2.0, 1.5])
@example(qf=[5e-324, -5e-324, 1e-310], vm=[1.0, 0.3, 2.0], am=[0.2, 5.0, 0.7])
def test_lspb_sync_respects_every_limit(qf, vm, am):
    qf, vm, am = map(np.array, (qf, vm, am))
    p = LSPB(np.zeros(3), qf, vmax=vm, amax=am)
    full = np.abs(qf) >= vm ** 2 / am
    tmin = np.where(full, np.abs(qf) / vm + vm / am, 2 * np.sqrt(np.abs(qf) / am))
    assert p.tf == pytest.approx(tmin.max(), abs=1e-12)
    t = np.linspace(0, p.tf, 4001)
    q, dq, ddq = p.sample(t)
    assert np.all(np.abs(dq) <= vm * (1 + 1e-9)) and np.all(np.abs(ddq) <= am * (1 + 1e-12))
    np.testing.assert_allclose(q[-1], qf, atol=1e-9)
    np.testing.assert_allclose(p.sample(p.tf + 1.0)[1], 0.0)


# -- via points with limits-driven times ----------------------------------------------------

def test_via_times_zero_velocities_is_min_duration_per_segment():
    # the course's via path, dqmax = 1 rad/s, ddqmax = 2 rad/s^2 (hand):
    # segment 1, |D| = (pi/4, pi/2, 0): max(1.5 pi/2, sqrt(6 (pi/2) / 2)) = 1.5 pi/2
    # segment 2, |D| = (pi/4, pi/4, 0): max(1.5 pi/4, sqrt(6 (pi/4) / 2)) = sqrt(3 pi/4)
    h1, h2 = 1.5 * math.pi / 2, math.sqrt(3 * math.pi / 4)
    np.testing.assert_allclose(via_times(P, 1.0, 2.0, "zero"), [0, h1, h1 + h2], atol=1e-12)
    cv = CubicVia.from_limits(P, 1.0, 2.0, velocities="zero", t0=1.0)
    np.testing.assert_allclose(cv.times, [1, 1 + h1, 1 + h1 + h2], atol=1e-12)
    np.testing.assert_allclose(cv.segment_times, [h1, h2], atol=1e-12)
    t = np.linspace(cv.t0, cv.tf, 40001)
    _, dq, ddq = cv.sample(t)
    # each segment is at its limit: the binding joint reaches dqmax or ddqmax exactly
    assert np.abs(dq).max() == pytest.approx(1.0, abs=1e-6)
    assert np.abs(ddq).max() == pytest.approx(2.0, abs=1e-9)


def test_via_times_lengthen_where_via_velocities_break_a_limit():
    pts = [0.0, 0.1, 3.0]
    # rest-to-rest times: max(0.15, sqrt(0.6)) and max(4.35, sqrt(17.4)) (hand)
    h = [math.sqrt(0.6), 4.35]
    np.testing.assert_allclose(via_times(pts, 1.0, 1.0, "zero"), [0, h[0], h[0] + h[1]])
    # with the heuristic the via velocity (mean slope) makes segment 1 end too hard:
    plain = CubicVia(pts, [0, h[0], h[0] + h[1]], "heuristic")
    t = np.linspace(0, plain.tf, 40001)
    assert np.abs(plain.sample(t)[2]).max() > 1.05
    for rule in ("heuristic", "continuous"):
        cv = CubicVia.from_limits(pts, 1.0, 1.0, rule)
        assert np.all(cv.segment_times >= np.array(h) - 1e-12)
        if rule == "heuristic":
            assert cv.segment_times[0] > 1.1 * h[0]
        t = np.linspace(0, cv.tf, 40001)
        _, dq, ddq = cv.sample(t)
        assert np.abs(dq).max() <= 1 + 1e-9 and np.abs(ddq).max() <= 1 + 1e-9
        np.testing.assert_allclose(cv.sample(cv.times)[0][:, 0], pts, atol=1e-12)


def test_via_times_bad_input():
    with pytest.raises(TrajectoryError, match="are equal"):
        via_times([[0, 0], [0, 0], [1, 1]], 1, 1)
    with pytest.raises(TrajectoryError, match="dqmax must be > 0"):
        via_times(P, 0.0, 1.0)


def test_course_proj3_profile_unchanged():
    """The simulator's proj3 drives its circle with a scalar LSPB: the angle must follow the
    closed form theta = a t^2 / 2 (t < tb), a tb (t - tb / 2), 6 pi - a (tf - t)^2 / 2."""
    from pumasim.sim import course_circle
    prof = course_circle("proj3").profile
    a, tb, tf = 2 * math.pi / 25, 5.0, 20.0
    assert (prof.tb, prof.tf) == (pytest.approx(5.0, abs=1e-12), 20.0)
    t = np.array([0.0, 2.0, 5.0, 12.0, 17.5, 20.0, 25.0])
    want = np.where(t < tb, a * t ** 2 / 2, np.where(t < tf - tb, a * tb * (t - tb / 2),
                                                      6 * math.pi - a * np.maximum(tf - t, 0) ** 2 / 2))
    th, dth, _ = prof.sample(t)
    np.testing.assert_allclose(th[:, 0], want, atol=1e-12)
    np.testing.assert_allclose(dth[:, 0], [0, 2 * a, 5 * a, 5 * a, 2.5 * a, 0, 0], atol=1e-12)


def test_limits_and_segments_too_small_for_floats_are_refused():
    """A via segment of 1e-300 s gave NaN coefficients, a limit of 1e-300 an OverflowError:
    both are refused by name, with the smallest accepted value."""
    with pytest.raises(TrajectoryError, match="at least 1e-09 s"):
        CubicVia([[0], [1], [2]], [0, 1e-300, 1])
    with pytest.raises(TrajectoryError, match=r"dqmax must be > 0, in \[1e-09, 1e\+09\]"):
        CubicVia.from_limits([[0, 0], [1, 1]], [1e-300, 1], [1, 1])
    assert np.all(np.isfinite(CubicVia([[0], [1], [2]], [0, 1e-6, 1]).sample(
        np.linspace(0, 1, 5))[0]))


# -- input checks: every duration, time and parameter, by name and range ----------------------

@pytest.mark.parametrize("make", [
    lambda d: Cubic(0.0, 1.0, d), lambda d: Quintic(0.0, 1.0, d),
    lambda d: Line([0.0], [1.0], duration=d), lambda d: LSPB(0.0, 0.0, tf=d, amax=1.0),
    lambda d: ConstantRate(1.0, duration=d)])
def test_every_duration_is_in_1e_9_to_1e9_s(make):
    """1e-300 s gave NaN samples (only CubicVia had the guard), 1e200 s an OverflowError."""
    for bad in (1e-300, 1e-10, 0.0, -1.0, 1e200, 1.1e9, math.inf, math.nan):
        with pytest.raises(TrajectoryError, match=r"must be a finite duration in "
                                                  r"\[1e-09, 1e\+09\] s, got "):
            make(bad)
    for ok in (1e-9, 1e9):                     # the ends of the range sample finite numbers
        prof = make(ok)
        assert np.all([np.isfinite(a).all() for a in prof.sample([0.0, ok / 2, ok])])


def test_via_times_are_bounded():
    with pytest.raises(TrajectoryError, match=r"times must be finite, in \[-1e\+09, 1e\+09\] s, "
                                              r"got \[0.0, 1e\+200, 2e\+200\]"):
        CubicVia([0.0, 1.0, 2.0], [0, 1e200, 2e200])
    with pytest.raises(TrajectoryError, match="at most 1e[+]09 s from point to point"):
        CubicVia([0.0, 1.0, 2.0], [-9e8, 5e8, 6e8])
    cv = CubicVia([0.0, 1.0, 2.0], [-1e9, 0.0, 1e9])
    assert np.isfinite(cv.sample(np.linspace(-1e9, 1e9, 11))[2]).all()


def test_lspb_limits_have_an_upper_bound():
    """amax = 1e300 gave tb = -inf and v = NaN."""
    for kw in (dict(tf=2.0, amax=1e300), dict(tf=2.0, vmax=1e300), dict(vmax=1.0, amax=1e20)):
        with pytest.raises(TrajectoryError, match=r"must be > 0, in \[1e-09, 1e\+09\], got 1e\+"):
            LSPB(0.0, 1.0, **kw)
    p = LSPB(0.0, 1.0, tf=2.0, amax=1e9)      # the bound itself: a near-rectangle of speed 0.5
    assert 0 < p.tb < 1e-8 and p.v == pytest.approx(0.5, rel=1e-8)


@pytest.mark.parametrize("make", [
    lambda t0: LSPB(0.0, 1.0, tf=2.0, amax=1.0, t0=t0), lambda t0: Cubic(0.0, 1.0, 1.0, t0=t0),
    lambda t0: Quintic(0.0, 1.0, 1.0, t0=t0), lambda t0: ConstantRate(1.0, t0=t0),
    lambda t0: via_times([0.0, 1.0], 1.0, 1.0, t0=t0)])
def test_start_time_t0_is_checked(make):
    """LSPB(..., t0=nan).sample(1.0) was NaN."""
    for bad in (math.nan, math.inf, -1e10):
        with pytest.raises(TrajectoryError, match=r"t0 must be a finite time in "
                                                  r"\[-1e\+09, 1e\+09\] s"):
            make(bad)
    make(-1e9)


@pytest.mark.parametrize("make,match", [
    (lambda: ConstantRate(math.nan), r"rate must be a finite rate in \[-1e\+09, 1e\+09\] rad/s, "
                                     r"got nan"),
    (lambda: ConstantRate(-math.inf), "rate must be a finite rate"),
    (lambda: Circle((0.0, 0.0), math.inf), r"radius must be > 0, in \[1e-09, 1e\+09\] m, got inf"),
    (lambda: Circle((0.0, 0.0), math.nan), "radius must be > 0"),
    (lambda: Circle((0.0, 0.0), 1.0, start_angle=math.nan), "start_angle must be a finite number"),
    (lambda: Circle((0.0, 0.0), 1.0, alpha=math.nan), "alpha must be a finite number, got nan"),
])
def test_constant_rate_and_circle_parameters_are_checked(make, match):
    """These were accepted and sampled NaN."""
    with pytest.raises(TrajectoryError, match=match):
        make()


def test_via_velocities_given_as_numbers_are_named_velocities():
    """A NaN via velocity was refused as "dq0 must be finite"."""
    with pytest.raises(InputError, match=r"velocities must be finite; velocities\[0, 0\] is nan"):
        CubicVia([0.0, 1.0, 2.0], [0, 1, 2], velocities=[math.nan, 0, 0])
    with pytest.raises(InputError, match=r"velocities must be finite; velocities\[1, 1\] is inf"):
        CubicVia([[0, 0], [1, 1], [2, 2]], [0, 1, 2], velocities=[[0, 0], [0, math.inf], [0, 0]])


@pytest.mark.parametrize("make,what", [
    (lambda: Cubic(0, "1", "2"), "qf .*strings"), (lambda: Cubic(0, 1, "2"), "tf .*strings"),
    (lambda: Cubic(0, True, 2), "qf .*booleans"), (lambda: Cubic(0, 1, True), "tf .*booleans"),
    (lambda: Cubic(0, np.array([1 + 2j]), 2), "qf .*complex"),
    (lambda: Cubic(0, 1, 2, dq0=1j), "dq0 .*complex"),
    (lambda: LSPB(0, 1, tf=2, amax="1"), "amax .*strings"),
    (lambda: CubicVia([[0, 0], [1, 1j]], [0, 1]), "points .*complex"),
    (lambda: CubicVia([0, 1], [0, 1 + 0j]), "times .*complex"),
    (lambda: CubicVia([0, 1], [0, 1], velocities=[0, 1j]), "velocities .*complex"),
    (lambda: via_times([0, 1], True, 1), "dqmax .*booleans"),
    (lambda: Cubic(0, 1, 2).sample("1"), "t .*strings"),
    (lambda: Cubic(0, 1, 2).sample(1j), "t .*complex"),
    (lambda: ConstantRate("1"), "rate .*strings"),
    (lambda: Circle((0, 0), True), "radius .*booleans"),
])
def test_strings_booleans_and_complex_numbers_are_refused(make, what):
    """Strings ("1") and booleans passed as numbers, complex arrays lost their imaginary part."""
    with pytest.raises(InputTypeError, match=what):
        make()


def test_min_duration_is_one_a_cubic_accepts():
    """A move of 1e-20 had a minimum duration of 8e-12 s, shorter than a Cubic takes."""
    T = min_duration(0.0, 1e-20, 1.0, 1000.0)
    assert T == 1e-9 and min_duration(0.0, 0.0, 1.0, 1.0) == 0.0
    _, dq, ddq = Cubic(0.0, 1e-20, T).sample(np.linspace(0, T, 101))
    assert np.abs(dq).max() <= 1.0 and np.abs(ddq).max() <= 1000.0


# -- from_limits: every returned path within its limits ---------------------------------------

def _peak_ratio(cv, vm, am, n=2001):
    """max over joints of peak |dq| / dqmax and |ddq| / ddqmax, each segment sampled densely
    (both ends included)."""
    r = 0.0
    for s in cv.segments:
        _, dq, ddq = s.sample(np.linspace(s.t0, s.tf, n))
        r = max(r, (np.abs(dq) / vm).max(), (np.abs(ddq) / am).max())
    _, dq, ddq = cv.sample(np.linspace(cv.t0, cv.tf, 20 * n))      # and the path as a whole
    return max(r, (np.abs(dq) / vm).max(), (np.abs(ddq) / am).max())


def test_from_limits_continuous_repro_within_its_limits():
    """This path stopped at the 100-iteration cap at 1.00017 dqmax."""
    pts = [[0.00615, -0.12333], [0.00603, -0.12233], [-1.24021, 5.43311], [0.00615, -0.12333],
           [-1.93919, 5.43011]]
    vm, am = np.array([0.5439, 0.01007]), np.array([55.16, 26.45])
    cv = CubicVia.from_limits(pts, vm, am, "continuous")
    assert _peak_ratio(cv, vm, am) <= 1 + 1e-9
    assert _peak_ratio(cv, vm, am) > 1 - 1e-3         # and not much slower than it may be
    np.testing.assert_allclose(cv.sample(cv.times)[0], pts, atol=1e-12)


def test_from_limits_random_paths_within_their_limits():
    rng = np.random.default_rng(20240611)
    worst = []
    for i in range(300):
        k, n = rng.integers(2, 7), rng.integers(1, 4)
        pts = rng.uniform(-3, 3, (k, n)) * rng.choice([1.0, 1e-3, 10.0], (1, n))
        vm, am = 10 ** rng.uniform(-2, 1, n), 10 ** rng.uniform(-1, 2, n)
        cv = CubicVia.from_limits(pts, vm, am, ("heuristic", "continuous")[i % 2])
        worst.append(_peak_ratio(cv, vm, am, 401))
    assert max(worst) <= 1 + 1e-9, (int(np.argmax(worst)), max(worst))
