"""Trajectories: the seed report's right numbers, hand-derived checks, properties, bad input."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pumasim.trajectory import (LSPB, Circle, ConstantRate, Cubic, CubicVia, Line, Quintic,
                                TrajectoryError, min_duration)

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
    assert p.tb[0] == pytest.approx(5.0, abs=1e-12)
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
