"""Pinning tests for the math modules (trajectory, ik, orientation, grade, symbolic): each
asserts a closed form, an invariant or the exact refusal of bad input, and each kills a
one-line mutant the rest of the suite let through (see the comment above each test)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp

import pumasim
from pumasim import grade as G
from pumasim import orientation as O
from pumasim import symbolic as S
from pumasim.ik import UnreachableError, branch_names, solve
from pumasim.trajectory import (LSPB, Circle, ConstantRate, Cubic, CubicVia, TrajectoryError,
                                via_times)


# -- trajectory -----------------------------------------------------------------------------

def test_heuristic_via_velocity_is_zero_next_to_a_flat_segment():
    """The course rule averages the slopes only where the joint keeps going the same way; a
    via point followed (or preceded) by a hold gets 0, or the joint overshoots the hold."""
    for pts in ([0.0, 1.0, 1.0], [1.0, 1.0, 0.0]):
        cv = CubicVia(pts, [0.0, 1.0, 2.0], "heuristic")
        assert cv.velocities.tolist() == [0.0, 0.0, 0.0]
        q = cv.sample(np.linspace(0.0, 2.0, 2001))[0][:, 0]
        assert q.max() <= 1.0 + 1e-12 and q.min() >= -1e-12


def test_continuous_rule_is_the_clamped_spline():
    """A clamped cubic spline through samples of a rest-to-rest cubic is that cubic:
    q = 3 t^2 - 2 t^3, dq = 6 t - 6 t^2, ddq = 6 - 12 t (zero end velocities)."""
    t = np.array([0.0, 0.25, 0.6, 1.0])
    cv = CubicVia(3 * t ** 2 - 2 * t ** 3, t, "continuous")
    np.testing.assert_allclose(cv.velocities, 6 * t - 6 * t ** 2, atol=1e-12)
    s = np.linspace(0.0, 1.0, 101)
    q, dq, ddq = (v[:, 0] for v in cv.sample(s))
    np.testing.assert_allclose(q, 3 * s ** 2 - 2 * s ** 3, atol=1e-12)
    np.testing.assert_allclose(ddq, 6 - 12 * s, atol=1e-9)


@pytest.mark.parametrize("pts", [[0.0, 1.0, 0.0, 2.0], [0.0, 3.0, 0.0, 1.0],
                                 [0.0, 2.0, 1.0, 3.0]])
def test_from_limits_respects_a_speed_peak_inside_a_segment(pts):
    """With spline via velocities the speed of a segment peaks between its ends: the times of
    from_limits must keep that peak within dqmax too (sampled densely)."""
    cv = CubicVia.from_limits(pts, 1.0, 10.0, "continuous")
    _, dq, ddq = cv.sample(np.linspace(cv.t0, cv.tf, 40001))
    assert np.abs(dq).max() <= 1.0 + 1e-9
    assert np.abs(ddq).max() <= 10.0 + 1e-9
    np.testing.assert_allclose(cv.sample(cv.times)[0][:, 0], pts, atol=1e-12)


def test_lspb_tf_amax_with_a_vmax_refuses_a_cruise_above_it():
    # tb = T/2 - sqrt(a^2 T^2 - 4 a D) / (2 a) = 2 - sqrt(1200) / 20 = 0.268 s: v = 2.68 > 1
    with pytest.raises(TrajectoryError, match="exceeds vmax"):
        LSPB(0.0, 10.0, tf=4.0, amax=10.0, vmax=1.0)
    p = LSPB(0.0, 10.0, tf=4.0, amax=10.0, vmax=3.0)
    assert p.v == pytest.approx(10 * (2 - math.sqrt(1200) / 20), abs=1e-12)


@pytest.mark.parametrize("vmax,tmin", [(2.0, 2.0), (0.5, 2.5)])
def test_lspb_tf_amax_vmax_reports_the_minimum_time(vmax, tmin):
    """D = 1, amax = 1: triangular 2 sqrt(D / a) = 2 s when vmax^2 / a > D (vmax = 2), else
    D / vmax + vmax / a = 2.5 s (vmax = 0.5)."""
    p = LSPB(0.0, 1.0, tf=3.0, amax=1.0, vmax=vmax)
    assert p.tf_min == pytest.approx(tmin, abs=1e-12)


def test_lspb_tf_vmax_refuses_a_too_short_tf_and_reports_d_over_vmax():
    with pytest.raises(TrajectoryError, match="too short for vmax"):
        LSPB(0.0, 10.0, tf=1.0, vmax=1.0)
    # D = 1, T = 2, vmax = 0.8: cruise at vmax, tb = T - D / v = 0.75 s; minimum D / vmax
    p = LSPB(0.0, 1.0, tf=2.0, vmax=0.8)
    assert (p.v, p.tb) == (pytest.approx(0.8), pytest.approx(0.75))
    assert p.tf_min == pytest.approx(1.25, abs=1e-12)
    q, dq, _ = p.sample(np.linspace(0.0, 2.0, 20001))
    assert q[-1, 0] == pytest.approx(1.0, abs=1e-12) and np.abs(dq).max() <= 0.8 + 1e-12


def test_lspb_with_a_start_time_is_shifted_not_cut():
    """t0 = 5: at t0 + T/2 the symmetric profile is half-way, at the cruise speed."""
    p = LSPB(0.0, 1.0, tf=2.0, amax=2.0, t0=5.0)
    q, dq, _ = p.sample(6.0)
    assert q[0] == pytest.approx(0.5, abs=1e-12)
    assert dq[0] == pytest.approx(p.v, abs=1e-12) and p.v > 0
    assert p.sample(7.0)[0][0] == pytest.approx(1.0) and p.sample(4.0)[0][0] == 0.0


@pytest.mark.parametrize("make,match", [
    (lambda: ConstantRate(1.0, duration=-1.0), "duration must be"),
    (lambda: ConstantRate(1.0, duration=0.0), "duration must be"),
    (lambda: Circle((0.6, 0.35), 0.2, direction="CW"), "direction must be 'ccw' or 'cw'"),
    (lambda: Circle((0.6, 0.35), 0.0), "radius must be > 0"),
    (lambda: Cubic(0.0, float("nan"), 1.0), "qf must be finite"),
    (lambda: LSPB([0.0, math.inf], [1.0, 1.0], tf=2.0, amax=2.0), "q0 must be finite"),
])
def test_bad_trajectory_parameters_are_refused(make, match):
    with pytest.raises(TrajectoryError, match=match):
        make()


# -- orientation ----------------------------------------------------------------------------

def test_euler_angles_at_pi_come_back_as_plus_pi():
    """The ranges are (-pi, pi]: a half turn about x is ZYX (0, 0, pi), about z (lock of
    ZYZ at beta = 0) ZYZ (pi, 0, 0), never -pi."""
    np.testing.assert_array_equal(O.from_quaternion("euler_zyx", [0.0, 1.0, 0.0, 0.0]),
                                  [0.0, 0.0, math.pi])
    np.testing.assert_array_equal(O.from_quaternion("euler_zyz", [0.0, 0.0, 0.0, 1.0]),
                                  [math.pi, 0.0, 0.0])


def _rotate(name, o, w, h):
    """The representation after turning o by h about the base-frame axis w."""
    Q0 = O.to_quaternion(name, o)
    dQ = np.concatenate([[math.cos(h / 2)], math.sin(h / 2) * np.asarray(w)])
    w0, v0, w1, v1 = Q0[0], Q0[1:], dQ[0], dQ[1:]
    Q = np.concatenate([[w1 * w0 - v1 @ v0], w1 * v0 + w0 * v1 + np.cross(v1, v0)])
    return O.from_quaternion(name, Q)


@pytest.mark.parametrize("name,o", [("euler_zyz", [0.7, 0.0, 0.0]),
                                    ("euler_zyx", [0.7, -math.pi / 2, 0.0])])
def test_rate_map_at_the_gimbal_lock_keeps_the_beta_rate(name, o):
    """At the lock d(beta)/dt is as away from it: turning about the new y axis
    (-sin alpha, cos alpha, 0) moves beta at rate 1 (one-sided finite difference)."""
    a = o[0]
    w = np.array([-math.sin(a), math.cos(a), 0.0])
    E = O.rate_map(name, o)
    np.testing.assert_allclose(E[1], w, atol=1e-15)
    np.testing.assert_allclose(E @ w, [0.0, 1.0, 0.0], atol=1e-15)
    h = 1e-6
    assert (_rotate(name, o, w, h)[1] - o[1]) / h == pytest.approx(1.0, abs=1e-6)
    # and about z, alpha moves at rate 1 (the convention d(alpha)/dt = w_z)
    np.testing.assert_allclose(E @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=1e-15)


def test_quaternion_to_matrix_normalises():
    rng = np.random.default_rng(5)
    Q = rng.normal(size=(20, 4))
    R = O.quaternion_to_matrix(Q)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    Qn = Q / np.linalg.norm(Q, axis=-1, keepdims=True)
    np.testing.assert_allclose(R, O.quaternion_to_matrix(Qn), atol=1e-12)


def test_x_conversions_take_k_position_values():
    """puma4-style x with k = 2 position values: the orientation starts at index k."""
    e = [0.3, -0.2, 0.1]
    Q = O.to_quaternion("euler_zyx", e)
    x = O.x_to_quaternion("euler_zyx", [1.0, 2.0, *e], k=2)
    np.testing.assert_allclose(x, [1.0, 2.0, *Q], atol=1e-15)
    np.testing.assert_allclose(O.x_from_quaternion("euler_zyx", x, k=2), [1.0, 2.0, *e],
                               atol=1e-12)


# -- ik -------------------------------------------------------------------------------------

def _plane(r, q):
    """Plane coordinates (u, v) of the joint origins of a planar arm."""
    return r.joint_frames(q)[..., :3, 3] @ r.model.selection[:2].T


@pytest.mark.parametrize("name", ["rrr", "puma3"])
def test_planar_up_is_the_higher_elbow_and_plus_one_is_up(name, rng):
    r = pumasim.robot(name)
    Q = rng.uniform(-np.pi, np.pi, (200, 3))
    X = r.x(Q)
    S_ = r.ik(X)
    v_up, v_down = _plane(r, S_[:, 0])[:, 1, 1], _plane(r, S_[:, 1])[:, 1, 1]
    assert np.all(v_up >= v_down - 1e-12) and np.mean(v_up > v_down + 1e-6) > 0.9
    np.testing.assert_array_equal(r.ik(X, elbow=1), S_[:, 0])
    np.testing.assert_array_equal(r.ik(X, elbow=-1), S_[:, 1])


def test_puma4_up_branches_have_the_higher_elbow(rng):
    r = pumasim.robot("puma4")
    Q = rng.uniform(-2.5, 2.5, (200, 4))
    S_ = r.ik(r.x(Q), nan_unreachable=True)
    z = r.joint_frames(np.nan_to_num(S_))[..., 2, 2, 3]       # the elbow: joint 3's origin
    ok = np.all(np.isfinite(S_), axis=-1)
    for up, down in ((0, 1), (2, 3)):
        both = ok[:, up] & ok[:, down]
        assert both.sum() > 100
        assert np.all(z[both, up] >= z[both, down] - 1e-12)


@pytest.mark.parametrize("name", ["rrr", "puma3"])
def test_planar_reach_boundary(name):
    """Stretched out (wrist at L1 + L2 from the shoulder) is reachable; 1e-4 of the reach
    further out is not (the arccos argument is then about 1 + 4e-4, not a rounding error)."""
    from scipy.optimize import minimize_scalar
    r = pumasim.robot(name)

    def q_of(a):
        return np.stack(np.broadcast_arrays(0.3, a, 0.2), axis=-1)

    def reach(a):                       # shoulder (joint 1) to wrist (joint 3) distance
        P = _plane(r, q_of(a))
        return np.linalg.norm(P[..., 2, :] - P[..., 0, :], axis=-1)

    grid = np.linspace(-np.pi, np.pi, 3601)
    a0 = grid[np.argmax(reach(grid))]
    a = minimize_scalar(lambda v: -reach(v), bounds=(a0 - 0.01, a0 + 0.01), method="bounded",
                        options={"xatol": 1e-12}).x
    q = q_of(a)
    x = r.x(q)
    np.testing.assert_allclose(r.x(r.ik(x))[:, :2], np.tile(x[:2], (2, 1)), atol=1e-7)
    P = _plane(r, q)
    far = x.copy()
    far[:2] += 1e-4 * (P[2] - P[0])               # the wrist moves with the tip (alpha kept)
    with pytest.raises(UnreachableError, match="wrist distance"):
        r.ik(far)


@pytest.mark.parametrize("name,x", [("puma4", [0.0, 0.0, 0.3, 0.0]),
                                    ("puma560", [0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])])
def test_goal_inside_the_shoulder_offset_is_unreachable(name, x):
    """On the base axis the wrist is nearer it than the shoulder offset d: no q1 exists."""
    r = pumasim.robot(name)
    with pytest.raises(UnreachableError, match="from the base axis"):
        r.ik(x)
    assert np.all(np.isnan(r.ik(x, nan_unreachable=True)))


def test_puma560_wrist_singularity_solutions_reach_the_pose():
    """q5 = 0: only q4 + q6 is defined; every branch must still reproduce the pose."""
    r = pumasim.robot("puma560")
    for q in ([0.3, -0.5, 0.4, 0.7, 0.0, 0.2], [-1.0, 0.2, -0.3, -2.0, 0.0, 1.5]):
        T = r.fk(np.array(q))
        S_ = r.ik(r.x(np.array(q)))
        np.testing.assert_allclose(r.fk(S_), np.repeat(T[None], 8, 0), atol=1e-9)


def test_unreachable_batch_entry_is_named():
    r = pumasim.robot("puma3")
    with pytest.raises(UnreachableError, match=r"batch entry 1\b"):
        solve(r, [[0.6, 0.3, 0.0], [2.0, 0.0, 0.0], [0.6, 0.2, 0.0]])


def test_puma560_elbow_by_one_part_gives_those_branches(rng):
    r = pumasim.robot("puma560")
    x = r.x(np.array([0.2, -0.4, 0.3, 0.5, 0.6, -0.2]))
    S_ = r.ik(x)
    names = branch_names(r)
    for part in ("left", "right", "flip", "noflip", "up", "down"):
        want = [i for i, nm in enumerate(names) if part in nm.split("-")]
        np.testing.assert_array_equal(r.ik(x, elbow=part), S_[want])
    np.testing.assert_array_equal(r.ik(x, elbow="left-down-flip"), S_[7])


# -- grade ----------------------------------------------------------------------------------

def _rec(t, x, xd=None, tau=None):
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    return SimpleNamespace(t=t, x=x, xd=x if xd is None else np.asarray(xd, float),
                           tau=np.zeros((len(t), 3)) if tau is None else np.asarray(tau, float))


START = np.array([0.8, 0.35])           # the course circle's start: centre + radius (cos 0, sin 0)


def test_bounds_are_inclusive_and_a_non_finite_value_fails():
    assert G._passes({"max": 0.25}, 0.25) and not G._passes({"max": 0.25}, 0.2500001)
    assert G._passes({"min": 0.25}, 0.25) and not G._passes({"min": 0.25}, 0.2499999)
    assert G._passes({"target": 3.0, "tol": 0.25}, 3.25)
    assert G._passes({"target": 3.0, "tol": 0.25}, 2.75)
    assert not G._passes({"target": 3.0, "tol": 0.25}, 3.2500001)
    for c in ({"max": 1.0}, {"min": 1.0}, {"target": 1.0, "tol": 1e9}):
        assert not G._passes(c, math.inf) and not G._passes(c, math.nan)


def test_settle_time_is_the_first_tick_after_the_last_one_out_of_tolerance():
    """The tip closes in at 1 m/s along x: |e| = 0.2 - t until t = 0.2, then 0. With
    tol_m = 5 mm the last tick out is t = 0.19 (|e| = 10 mm), so it settles at t = 0.20."""
    t = np.round(np.arange(0.0, 0.5001, 0.01), 12) + 3.0          # a run that starts at 3 s
    e = np.maximum(0.2 - (t - 3.0), 0.0)
    x = np.column_stack([START[0] - e, np.full_like(t, START[1]), np.zeros_like(t)])
    ctx = {"criterion": {"tol_m": 0.005}}
    assert G.m_settle_time(_rec(t, x), ctx) == pytest.approx(0.20, abs=1e-9)
    assert G.m_settle_time(_rec(t, x), {"criterion": {"tol_m": 0.25}}) == 0.0
    x[-1, 0] -= 0.01                                            # out again at the last tick
    assert G.m_settle_time(_rec(t, x), ctx) == math.inf


def test_error_measures_skip_the_first_seconds_and_use_magnitudes():
    t = np.arange(0.0, 3.0001, 0.5) + 10.0
    xd = np.zeros((len(t), 3))
    x = xd.copy()
    x[:2, :2] = [1.0, 1.0]                               # big errors before skip = 1 s
    x[2:, 0] = [0.003, -0.004, 0.0, 0.003, -0.004]       # then |e| = 3, 4, 0, 3, 4 mm
    x[2:, 2] = [0.0, -0.02, 0.01, 0.0, 0.0]
    ctx = {"skip": 1.0}
    rec = _rec(t, x, xd)
    assert G.m_max_position_error(rec, ctx) == pytest.approx(0.004, abs=1e-15)
    assert G.m_rms_position_error(rec, ctx) == pytest.approx(math.sqrt(50e-6 / 5), abs=1e-15)
    assert G.m_max_alpha_error(rec, ctx) == pytest.approx(0.02, abs=1e-15)
    xe = np.zeros((2, 3))
    xe[:, :2] = START
    xe[-1, 2] = -0.03
    assert G.m_final_alpha_error(_rec([0.0, 1.0], xe), {}) == pytest.approx(0.03)
    r = pumasim.robot("puma3")
    tau = np.zeros((3, 3))
    tau[1] = -0.5 * r.tau_max
    tau[2, 0] = -0.9 * r.tau_max[0]
    tau[2, 1] = 0.7 * r.tau_max[1]
    assert G.m_max_torque_ratio(_rec([0, 1, 2], np.zeros((3, 3)), tau=tau),
                                {"robot": r}) == pytest.approx(0.9)


def _criteria_file(tmp_path, body):
    p = tmp_path / "c.toml"
    p.write_text('tasks = ["proj2"]\n[proj2]\nstart = "circle"\n' + body)
    return p


@pytest.mark.parametrize("body,where", [
    ('duration = 0\n[[proj2.criterion]]\nmeasure = "turns"\nmax = 1\n', "proj2.duration"),
    ('duration = 6\n[[proj2.criterion]]\nmeasure = "turns"\nmax = true\n', "criterion 1.max"),
    ('duration = 6\n[[proj2.criterion]]\nmeasure = "turns"\ntarget = 1\n', "criterion 1.tol"),
])
def test_criteria_files_breaking_a_rule_are_refused(tmp_path, body, where):
    with pytest.raises(G.CriteriaError, match=where.replace(".", r"\.")):
        G.load_criteria(_criteria_file(tmp_path, body))


def test_a_failed_criterion_scores_nothing_and_max_score_counts_every_point(tmp_path):
    crit = G.load_criteria(_criteria_file(tmp_path, (
        'duration = 6\nskip = 0\n'
        '[[proj2.criterion]]\nmeasure = "max_position_error"\nmax = 0.001\npoints = 2\n'
        '[[proj2.criterion]]\nmeasure = "rms_position_error"\nmax = 0.01\npoints = 3\n')))
    t = np.linspace(0.0, 1.0, 11)
    x = np.zeros((11, 3))
    x[:, 0] = 0.002                    # 2 mm: above the max's 1 mm, below the RMS's 10 mm
    rows = G._measure(_rec(t, x, np.zeros((11, 3))), "proj2", crit["task"]["proj2"], crit)
    assert [(r.passed, r.points, r.max_points) for r in rows] == [(False, 0.0, 2.0),
                                                                  (True, 3.0, 3.0)]
    g = G.Grade("s", [G.TaskResult("proj2", "ok", rows=rows)])
    assert (g.score, g.max_score, g.passed) == (3.0, 5.0, False)


def test_grade_passes_only_with_a_task_run_and_no_required_task_missing():
    ok = G.TaskResult("proj1", "ok", rows=[G.Row("proj1", "a", "turns", 1.0, "<= 2", True,
                                                 1.0, 1.0)])
    miss = G.TaskResult("proj3", "missing", "no proj3 law in the file")
    assert G.Grade("s", [ok, miss]).passed
    assert not G.Grade("s", [ok, miss], required=("proj3",)).passed
    assert not G.Grade("s", [miss]).passed


# -- symbolic -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["rrr", "puma3"])
def test_derivation_constants_are_exact(name):
    """DH angles that are multiples of pi/12 and the base's 0 / +-1 entries are exact: no
    floats in the transforms (so cos(q2 - pi/2) simplifies to sin(q2))."""
    d = S.derive(name)
    for T in d.T + [d.T_0E, d.base]:
        assert not T.atoms(sp.Float), T.atoms(sp.Float)
    alphas = [row[0] for row in d.dh]
    assert all(a == 0 or (a / sp.pi).is_Rational for a in alphas)


def test_check_refuses_a_shorthand_of_no_joint():
    with pytest.raises(ValueError, match="unknown symbol 'c0'"):
        S.check("rrr", "F", "[c0, 0, 0]")
    with pytest.raises(ValueError, match="unknown symbol 's14'"):
        S.check("rrr", "F", "[s14, 0, 0]")


def test_check_compares_away_from_the_zero_configuration_and_to_relative_precision():
    d = S.derive("rrr")
    # right at q = 0 (sin q2 = 0), wrong anywhere else
    assert not S.check("rrr", "F", d.F + sp.Matrix([sp.sin(d.q[1]), 0, 0])).ok
    # a length 0.1 mm off (0.4116 for L1 = 0.4115 m) is a wrong answer
    L1 = [s for s in d.params if str(s) == "L1"][0]
    assert d.params[L1] == 0.4115
    off = S.check("rrr", "F", d.F.subs(L1, 0.4116))
    assert not off.ok and [(df.row, df.col) for df in off.differences] == [(1, 1), (2, 1)]
    assert S.check("rrr", "F", d.F.subs(L1, 0.4115)).ok


def test_a_sign_slip_in_one_gravity_entry_is_named_as_that_entry():
    d = S.derive("rrr")
    r = S.check("rrr", "G", sp.Matrix([-d.G[0], d.G[1], d.G[2]]))
    assert not r.ok and r.hint == "sign: entry (1, 1) has the opposite sign"
    assert S.check("rrr", "G", -d.G).hint.startswith("sign: this is the torque gravity exerts")


def test_x_is_read_as_f():
    d = S.derive("rrr")
    assert d["x"] == d.F and S.check("rrr", "x", d.F).ok
