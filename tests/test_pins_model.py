"""Every parameter pinned by its source: the model files against the original's puma560.prm
(a copy in tests/data, read by the test's own parser) with the documented corrections named
one by one, the course's numbers against PUMASIM.md, and the dynamics of every variant against
an independent model assembled from the .prm rows (tests/reference.py), which merges the frozen
bodies with Pinocchio's own inertia algebra."""
import math

import numpy as np
import pytest

import pumasim
from pumasim.model import load_chain
from pumasim.sim import CIRCLE, course_circle, default_gains

import reference as R

pin = pytest.importorskip("pinocchio")

ROBOTS = ["puma560", "puma1", "puma3", "puma4", "rrr"]


def test_the_shipped_prm_is_the_original():
    from importlib import resources
    shipped = (resources.files("pumasim.data") / "puma560.prm").read_text()
    assert shipped == (R.DATA / "puma560.prm").read_text()


def test_model_file_equals_prm_but_for_the_named_corrections():
    prm = R.read_prm()
    chain = load_chain("puma560")
    assert list(chain.gravity) == prm["gravity"] == [0.0, 0.0, -9.81]
    corrected = {(link, idx): (old, new) for link, idx, old, new in R.CORRECTIONS}
    for k, (L, row) in enumerate(zip(chain.links, prm["links"]), start=1):
        assert (L.alpha, L.a, L.d, L.theta) == tuple(row["dh"]), k
        assert L.mass == row["mass"] and L.com == tuple(row["com"]), k
        for i in range(3):
            if (k, i) in corrected:
                old, new = corrected[(k, i)]
                assert row["inertia"][i] == old and L.inertia[i] == new, (k, i)
            else:
                assert L.inertia[i] == row["inertia"][i], (k, i)
        assert (L.motor_inertia, L.viscous, L.coulomb, L.static) == \
            (row["motor"], row["viscous"], row["coulomb"], row["static"]), k
        assert (L.q_min, L.q_max) == (row["q_min"], row["q_max"]), k
        assert (L.dq_max, L.ddq_max) == (R.DQ_MAX, R.DDQ_MAX), k
    assert [L.tau_max for L in chain.links] == list(R.TAU_MAX_560)
    ee, EE = prm["ee"], chain.end_effector
    assert (EE.alpha, EE.a, EE.d, EE.theta) == tuple(ee["dh"])
    assert EE.mass == ee["mass"] and EE.com == tuple(ee["com"])
    assert EE.inertia == tuple(ee["inertia"]) and chain.tip == tuple(ee["tip"])
    assert chain.limits == {"dx_max": R.DX_MAX, "ddx_max": R.DDX_MAX, "w_max": R.W_MAX,
                            "sbound": R.SBOUND}


def test_corrections_make_the_inertias_physical():
    """Why the corrections exist: the raw .prm's links 1 and 3 break Ixx + Iyy >= Izz."""
    raw = R.read_prm()["links"]
    for k in (1, 3):
        ixx, iyy, izz = raw[k - 1]["inertia"]
        assert ixx + iyy < izz or iyy + izz < ixx or izz + ixx < iyy
    fixed = R.corrected_prm()["links"]
    for L in fixed:
        ixx, iyy, izz = L["inertia"]
        assert ixx + iyy >= izz - 1e-12 and iyy + izz >= ixx - 1e-12 and izz + ixx >= iyy - 1e-12


@pytest.mark.parametrize("name", ROBOTS)
def test_dynamics_and_kinematics_equal_the_independent_model(name, rng):
    r = pumasim.robot(name)
    ref = R.build(pin, name)
    for _ in range(25):
        q = rng.uniform(-2, 2, r.dof)
        dq = rng.uniform(-2, 2, r.dof)
        np.testing.assert_allclose(r.mass_matrix(q), ref.A(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.gravity(q), ref.G(q), rtol=0, atol=1e-11)
        np.testing.assert_allclose(r.bias(q, dq), ref.B(q, dq), rtol=0, atol=1e-11)
        np.testing.assert_allclose(r.x(q), ref.x(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(r.task_jacobian(q), ref.J(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(r.jacobian_geometric(q), ref.Jgeo(q).reshape(6, r.dof), rtol=0,
                                   atol=1e-13)
        np.testing.assert_allclose(r.fk(q), ref.T(q), rtol=0, atol=1e-13)
        L, mu, p = r.opspace(q, dq)
        L2, mu2, p2, smin = ref.opspace_terms(q, dq)
        # within sbound of a singularity Lambda is the damped inverse, whose small
        # eigenvalues are only as accurate as the eigen-solver (conditioning, not the law)
        scale = max(1.0, np.abs(L2).max()) * (1 if smin > R.SBOUND else 100)
        np.testing.assert_allclose(L, L2, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(mu, mu2, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(p, p2, rtol=0, atol=1e-9 * scale)


def test_puma3_tip_closed_form_and_zero_pose():
    """PUMASIM.md: a = q1, b = q1 + q2, c = q1 + q2 + q3;
    x = 0.4318 cos a - 0.0203 cos b + 0.4331 sin b + 0.16 sin c,
    y = -0.4318 sin a + 0.0203 sin b + 0.4331 cos b + 0.16 cos c; at q = 0 (0.4115, 0.5931)."""
    r = pumasim.robot("puma3")
    rng = np.random.default_rng(5)
    for q in rng.uniform(-2, 2, (20, 3)):
        a, b, c = q[0], q[0] + q[1], q.sum()
        x = 0.4318 * math.cos(a) - 0.0203 * math.cos(b) + 0.4331 * math.sin(b) + 0.16 * math.sin(c)
        y = -0.4318 * math.sin(a) + 0.0203 * math.sin(b) + 0.4331 * math.cos(b) + \
            0.16 * math.cos(c)
        np.testing.assert_allclose(r.x(q), [x, y, c], atol=1e-14)
    np.testing.assert_allclose(r.x(np.zeros(3))[:2], [0.4115, 0.5931], atol=1e-15)
    # the arm plane is offset 0.1501 m in world Y (d2 + d3 of the .prm: 0.2435 - 0.0934)
    assert r.fk(np.zeros(3))[1, 3] == pytest.approx(0.1501, abs=1e-12)


def test_puma3_gravity_at_the_logged_rest_pose():
    """PUMASIM.md (checked against the original's log): G about (-43.11, 0.225, 0.0006) N m
    at the log's rest pose and (-43.05, 0.289, 0.0) at q = 0."""
    r = pumasim.robot("puma3")
    G = r.gravity([-0.001773, 0.006223, -0.006984])
    assert np.all(np.abs(G - [-43.11, 0.225, 0.0006]) <= [0.005, 0.0005, 0.00005]), G
    np.testing.assert_allclose(r.gravity(np.zeros(3)), [-43.05, 0.289, 0.0], atol=0.005)


def test_course_numbers():
    assert CIRCLE["centre"] == tuple(R.CIRCLE_CENTRE) and CIRCLE["radius"] == R.CIRCLE_RADIUS
    assert CIRCLE["rate"] == R.CIRCLE_RATE and CIRCLE["revolutions_proj3"] == R.PROJ3_TURNS
    assert CIRCLE["amax_proj3"] == R.PROJ3_AMAX and CIRCLE["tf_proj3"] == R.PROJ3_TF
    # the paths themselves, against the closed forms (counter-clockwise from (0.8, 0.35))
    for mode in ("proj2", "proj3"):
        path = course_circle(mode)
        t = np.linspace(0, 21, 211)
        xd, dxd, ddxd = path.sample(t)
        for k, tk in enumerate(t):
            want = R.circle(tk, mode)
            np.testing.assert_allclose(xd[k], want[0], atol=1e-12)
            np.testing.assert_allclose(dxd[k], want[1], atol=1e-12)
            np.testing.assert_allclose(ddxd[k], want[2], atol=1e-12)
    assert course_circle("proj3").tf == R.PROJ3_TF
    for robot in ("puma3", "rrr"):
        g = default_gains(robot)
        for mode in ("proj2", "proj3"):
            np.testing.assert_array_equal(g[mode][0], R.PROJ2_KP)
            np.testing.assert_array_equal(g[mode][1], R.PROJ2_KV)
    for robot in ROBOTS:
        g = default_gains(robot)
        for mode, (kp, kv) in g.items():
            if mode in ("proj2", "proj3") and robot in ("puma3", "rrr"):
                continue
            assert np.all(kp == R.DEFAULT_KP) and np.all(kv == R.DEFAULT_KV), (robot, mode)
