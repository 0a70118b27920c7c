"""Kinematics: closed forms, finite differences, IK round trips, singularities, bad input."""
import numpy as np
import pytest

import pumasim
from pumasim.ik import UnreachableError

from helpers import ROBOTS, random_q

L1, L2, L3 = 0.4115, 0.4331, 0.055


def report_F(q):
    q1, q2, q3 = np.moveaxis(q, -1, 0)
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    s123, c123 = np.sin(q1 + q2 + q3), np.cos(q1 + q2 + q3)
    return np.stack([s123 * L3 + s12 * L2 + c1 * L1, c123 * L3 + c12 * L2 - s1 * L1,
                     q1 + q2 + q3], -1)


def report_J(q):
    q1, q2, q3 = q
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    s123, c123 = np.sin(q1 + q2 + q3), np.cos(q1 + q2 + q3)
    return np.array([[c123 * L3 + c12 * L2 - s1 * L1, c123 * L3 + c12 * L2, c123 * L3],
                     [-s123 * L3 - s12 * L2 - c1 * L1, -s123 * L3 - s12 * L2, -s123 * L3],
                     [1, 1, 1]])


def report_T0E(q):
    q1, q2, q3 = q
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    s123, c123 = np.sin(q1 + q2 + q3), np.cos(q1 + q2 + q3)
    return np.array([[s123, c123, 0, s123 * L3 + s12 * L2 + c1 * L1],
                     [c123, -s123, 0, c123 * L3 + c12 * L2 - s1 * L1],
                     [0, 0, -1, 0], [0, 0, 0, 1]])


def test_rrr_matches_report_closed_forms(rng):
    r = pumasim.robot("rrr")
    Q = rng.uniform(-np.pi, np.pi, (200, 3))
    np.testing.assert_allclose(r.x(Q), report_F(Q), atol=1e-14)
    J = r.jacobian(Q)
    T = r.fk(Q)
    for k in range(len(Q)):
        np.testing.assert_allclose(J[k], report_J(Q[k]), atol=1e-14)
        np.testing.assert_allclose(T[k], report_T0E(Q[k]), atol=1e-14)


def test_puma3_exact_planar_formula(rng):
    r = pumasim.robot("puma3")
    Q = rng.uniform(-np.pi, np.pi, (200, 3))
    a, b, c = Q[:, 0], Q[:, 0] + Q[:, 1], Q.sum(1)
    x = 0.4318 * np.cos(a) - 0.0203 * np.cos(b) + 0.4331 * np.sin(b) + 0.16 * np.sin(c)
    y = -0.4318 * np.sin(a) + 0.0203 * np.sin(b) + 0.4331 * np.cos(b) + 0.16 * np.cos(c)
    np.testing.assert_allclose(r.x(Q), np.stack([x, y, c], 1), atol=1e-14)
    # the tip moves in the world X-Z plane 0.1501 m off in Y
    np.testing.assert_allclose(r.fk(Q)[:, 1, 3], 0.2435 - 0.0934, atol=1e-14)


def test_puma3_reads_the_original_log():
    """The original's gather log: its x column follows from its q column (to print precision)."""
    from pumasim.recording import load_recording
    import pathlib
    rec = load_recording(pathlib.Path(__file__).with_name("gather_sample.txt"), robot="puma3")
    r = pumasim.robot("puma3")
    np.testing.assert_allclose(r.x(rec.q), rec.x, atol=1e-5)


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_matches_finite_differences(name, rng):
    r = pumasim.robot(name)
    Q = random_q(r, rng, 30)
    h = 1e-6
    J = r.jacobian(Q)
    Jg = r.jacobian_geometric(Q)
    for k in range(len(Q)):
        for j in range(r.dof):
            e = np.zeros(r.dof)
            e[j] = h
            d = (r.x(Q[k] + e) - r.x(Q[k] - e)) / (2 * h)
            np.testing.assert_allclose(J[k, :, j], d, atol=1e-8)
            Tp, Tm = r.fk(Q[k] + e), r.fk(Q[k] - e)
            np.testing.assert_allclose(Jg[k, :3, j], (Tp[:3, 3] - Tm[:3, 3]) / (2 * h), atol=1e-8)
            dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ r.fk(Q[k])[:3, :3].T
            w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
            np.testing.assert_allclose(Jg[k, 3:, j], w, atol=1e-8)


@pytest.mark.parametrize("name", ROBOTS)
def test_batch_shapes(name, rng):
    r = pumasim.robot(name)
    Q = random_q(r, rng, 24).reshape(2, 3, 4, r.dof)
    assert r.x(Q).shape == (2, 3, 4, r.m)
    assert r.jacobian(Q).shape == (2, 3, 4, r.m, r.dof)
    assert r.fk(Q).shape == (2, 3, 4, 4, 4)
    assert r.frames(Q).shape == (2, 3, 4, len(r.frame_names), 4, 4)
    np.testing.assert_allclose(r.x(Q)[1, 2, 3], r.x(Q[1, 2, 3]))
    np.testing.assert_allclose(r.frames(Q)[..., -1, :, :], r.fk(Q))


def test_frames_of_full_chain_are_dh_products():
    from pumasim.model import dh_transform
    r = pumasim.robot("puma3")
    chain = r.model.chain
    q3 = np.array([0.3, -0.4, 0.5])
    qfull = np.zeros(6)
    qfull[[1, 2, 4]] = q3
    T = np.eye(4)
    F = r.frames(q3)
    for k, L in enumerate(chain.links, start=1):
        T = T @ dh_transform(L.alpha, L.a, L.d, L.theta + qfull[k - 1])
        np.testing.assert_allclose(F[r.frame_names.index(str(k))], T, atol=1e-14)


@pytest.mark.parametrize("name", ["rrr", "puma3"])
def test_planar_ik_round_trip(name, rng):
    r = pumasim.robot(name)
    Q = rng.uniform(-np.pi, np.pi, (500, 3))
    X = r.x(Q)
    S = r.ik(X)
    assert S.shape == (500, 2, 3)
    d = r.x(S) - X[:, None]
    d[..., 2] = np.angle(np.exp(1j * d[..., 2]))       # angles in (-pi, pi]: alpha mod 2 pi
    assert np.abs(d).max() < 1e-10
    # the configuration we came from is one of the branches (angles modulo 2 pi)
    d = np.abs(np.angle(np.exp(1j * (S - Q[:, None]))))
    assert np.all(d.max(axis=2).min(axis=1) < 1e-8)
    up = r.ik(X, elbow="up")
    np.testing.assert_allclose(up, S[:, 0])


def test_puma560_ik_eight_branches(rng):
    r = pumasim.robot("puma560")
    Q = rng.uniform(-2.5, 2.5, (200, 6))
    X = r.x(Q)
    S = r.ik(X)
    assert S.shape == (200, 8, 6)
    T = r.fk(S)
    np.testing.assert_allclose(T, np.repeat(r.fk(Q)[:, None], 8, 1), atol=1e-9)
    d = np.abs(np.angle(np.exp(1j * (S - Q[:, None]))))
    assert np.all(d.max(axis=2).min(axis=1) < 1e-8)


def test_unreachable_goal_is_reported():
    r = pumasim.robot("puma3")
    with pytest.raises(UnreachableError, match=r"unreachable.*reachable range \[0.0.*, 0.8"):
        r.ik([2.0, 0.0, 0.0])
    S = pumasim.ik.solve(r, [[2.0, 0.0, 0.0], [0.6, 0.3, 0.0]], nan_unreachable=True)
    assert np.all(np.isnan(S[0])) and np.all(np.isfinite(S[1]))
    with pytest.raises(UnreachableError):
        pumasim.robot("puma560").ik([3.0, 0, 0, 1, 0, 0, 0])


def test_course_singularities():
    """Derived: for the rrr arm det J = L1 L2 cos(q2) (x, y, alpha rows), so the arm is
    singular exactly when q2 = +-pi/2 (links 1 and 2 aligned)."""
    r = pumasim.robot("rrr")
    Q = np.array([[0, 0, -np.pi / 2], [-np.pi / 2, np.pi / 2, 0.1], [-np.pi / 2, -np.pi / 2, 0]])
    s = r.singularity(Q)
    np.testing.assert_allclose(s["det"], L1 * L2 * np.cos(Q[:, 1]), atol=1e-15)
    assert s["singular"].tolist() == [False, True, True]
    assert s["rank"].tolist() == [3, 2, 2]
    # q3 (folded back): every column has zero y velocity -> y is the lost direction
    J3 = r.jacobian(Q[2])
    np.testing.assert_allclose(J3[1], 0, atol=1e-15)
    # q2 (stretched upward): the wrist cannot move along the arm (y); the lost task direction
    # is n = (0, 1, L3 sin(q1 + q2 + q3)): n^T J = 0
    n = np.array([0.0, 1.0, L3 * np.sin(Q[1].sum())])
    np.testing.assert_allclose(n @ r.jacobian(Q[1]), 0, atol=1e-15)
    rng = np.random.default_rng(0)
    Qr = rng.uniform(-3, 3, (100, 3))
    np.testing.assert_allclose(r.singularity(Qr)["det"], L1 * L2 * np.cos(Qr[:, 1]), atol=1e-14)


@pytest.mark.parametrize("bad,match", [
    ([0.0, 0.0], r"shape \(\.\.\., 3\)"),
    ([0.0, np.nan, 0.0], "finite"),
    ("abc", "numeric"),
])
def test_bad_q_is_rejected(bad, match):
    r = pumasim.robot("puma3")
    with pytest.raises(pumasim.InputError, match=match):
        r.x(bad)


def test_unknown_robot_name():
    with pytest.raises(pumasim.InputError, match="unknown robot 'puma7'.*accepted: .*puma3"):
        pumasim.robot("puma7")
