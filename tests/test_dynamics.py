"""Dynamics against Pinocchio on the exported URDF, and physical invariants."""
import math
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import pumasim

from helpers import ROBOTS, random_q

pin = pytest.importorskip("pinocchio")


def pin_model(r):
    model = pin.buildModelFromXML(r.to_urdf(z_up=False))
    model.gravity.linear = r.gravity_vector
    model.armature = r.armature
    return model, model.createData()


def rel(a, b):
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


@pytest.mark.parametrize("name", ROBOTS)
def test_dynamics_match_pinocchio(name, rng):
    r = pumasim.robot(name)
    model, data = pin_model(r)
    N = 120
    Q = random_q(r, rng, N)
    DQ = rng.uniform(-2, 2, (N, r.dof))
    DDQ = rng.uniform(-5, 5, (N, r.dof))
    TAU = rng.uniform(-50, 50, (N, r.dof))
    A, B, G = r.mass_matrix(Q), r.bias(Q, DQ), r.gravity(Q)
    ID = r.inverse_dynamics(Q, DQ, DDQ)
    FD = r.forward_dynamics(Q, DQ, TAU)
    fid = model.getFrameId("E")
    for k in range(N):
        q, dq = Q[k], DQ[k]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert rel(A[k], M) < 1e-9
        nle = pin.nonLinearEffects(model, data, q, dq)
        g = pin.computeGeneralizedGravity(model, data, q)
        assert rel(G[k], g) < 1e-9
        assert rel(B[k], nle - g) < 1e-9
        assert rel(ID[k], pin.rnea(model, data, q, dq, DDQ[k])) < 1e-9
        assert rel(FD[k], pin.aba(model, data, q, dq, TAU[k])) < 1e-9
        pin.framesForwardKinematics(model, data, q)
        assert rel(r.fk(q), data.oMf[fid].homogeneous) < 1e-12
        Jp = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        assert rel(r.jacobian_geometric(q), np.reshape(Jp, (6, r.dof))) < 1e-12


@pytest.mark.parametrize("name", ["rrr", "puma3", "puma560"])
def test_the_urdf_gives_pumasims_torques_in_tools_that_take_gravity_along_minus_z(name, rng):
    """URDF has no gravity: its consumers take -z of the root. rrr's gravity is -y of its
    base, so Pinocchio on the plain file computed gravity torques of 1e-15 where pumasim
    has (-52, -11, -0.006) N m; the exported file's root (world) turns -y to -z. A joint
    without a torque limit (tau_max inf, as in a .prm) was written effort="inf", which
    Pinocchio refuses."""
    r = pumasim.robot(name)
    text = r.to_urdf()
    assert ('<link name="world"/>' in text) == (name == "rrr")     # the Puma's is -z already
    model = pin.buildModelFromXML(text)                  # its gravity: the default, -9.81 z
    np.testing.assert_allclose(model.gravity.linear, [0, 0, -9.81])
    model.armature = r.armature
    data = model.createData()
    for q in random_q(r, rng, 20):
        assert rel(r.gravity(q), pin.computeGeneralizedGravity(model, data, q)) < 1e-12
        M = pin.crba(model, data, q)
        assert rel(r.mass_matrix(q), np.triu(M) + np.triu(M, 1).T) < 1e-12
    from importlib import resources
    prm = pumasim.robot(str(resources.files("pumasim.data") / "puma560.prm"))
    assert np.all(np.isinf(prm.model.tau_max))
    pm = pin.buildModelFromXML(prm.to_urdf())
    np.testing.assert_allclose(pm.effortLimit, 1e9)


def test_the_urdf_escapes_the_robots_name():
    """A name with quotes or markup made the file invalid XML, or injected elements."""
    import xml.etree.ElementTree as ET
    r = pumasim.robot("rrr")
    for name in ('a"b', "x --> <y/>", "<robot>&"):
        root = ET.fromstring(r.to_urdf(name=name))
        assert root.tag == "robot" and root.get("name") == name
        assert [c.tag for c in root].count("link") == r.dof + 3     # world, base, E
    from pumasim.model import Model
    m = Model.from_dh([{"alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 1, "com": [0.1, 0, 0],
                        "inertia": [0.01, 0.01, 0.01]}], name="x --> <y/>")
    root = ET.fromstring(pumasim.robot(m).to_urdf())     # (the name is in a comment too)
    assert [c.tag for c in root] == ["link", "link", "joint", "link", "joint"]


def test_gravity_of_puma3_at_zero():
    """Hand derivation from the .prm: joint 2 holds sum(m x_com) g, all masses to the +x side."""
    r = pumasim.robot("puma3")
    g = 9.81
    outer = 0.82 + 0.34 + 0.09 + 0.20            # links 4, 5, 6 and the tool, at the wrist
    G2 = -g * (17.40 * 0.068 + 6.04 * 0.4318 + outer * 0.4115)
    G3 = -g * outer * (0.4115 - 0.4318)
    np.testing.assert_allclose(r.gravity([0, 0, 0]), [G2, G3, 0.0], atol=1e-12)
    # PUMASIM.md's logged state: about (-43.1, 0.22, 0)
    np.testing.assert_allclose(r.gravity([-0.001773, 0.006223, -0.006984]), [-43.1, 0.22, 0.0],
                               atol=0.02)


@pytest.mark.parametrize("name", ROBOTS)
def test_invariants(name, rng):
    r = pumasim.robot(name)
    Q = random_q(r, rng, 50)
    DQ = rng.uniform(-2, 2, Q.shape)
    DDQ = rng.uniform(-3, 3, Q.shape)
    A = r.mass_matrix(Q)
    np.testing.assert_allclose(A, np.swapaxes(A, -1, -2), atol=1e-14)
    assert np.all(np.linalg.eigvalsh(A) > 0)
    C = r.coriolis_matrix(Q, DQ)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", C, DQ), r.bias(Q, DQ), atol=1e-11)
    # dA/dt by central differences along dq
    h = 1e-6
    Adot = (r.mass_matrix(Q + h * DQ) - r.mass_matrix(Q - h * DQ)) / (2 * h)
    S = Adot - 2 * C
    np.testing.assert_allclose(S, -np.swapaxes(S, -1, -2), atol=1e-7)
    np.testing.assert_allclose(r.inverse_dynamics(Q, DQ, DDQ),
                               np.einsum("kij,kj->ki", A, DDQ) + r.bias(Q, DQ) + r.gravity(Q),
                               atol=1e-10)
    # G is the gradient of the potential energy
    for j in range(r.dof):
        e = np.zeros(r.dof)
        e[j] = h
        dU = (r.energy(Q + e, 0 * DQ)[1] - r.energy(Q - e, 0 * DQ)[1]) / (2 * h)
        np.testing.assert_allclose(r.gravity(Q)[:, j], dU, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_hypothesis_puma3_mass_matrix_and_skew(q, dq):
    r = pumasim.robot("puma3")
    A = r.mass_matrix(q)
    assert np.allclose(A, A.T, atol=1e-14)
    assert np.linalg.eigvalsh(A).min() > 0.1        # motor inertia bounds it from below
    h = 1e-6
    Adot = (r.mass_matrix(np.add(q, h * np.array(dq))) -
            r.mass_matrix(np.subtract(q, h * np.array(dq)))) / (2 * h)
    S = Adot - 2 * r.coriolis_matrix(q, dq)
    assert np.allclose(S, -S.T, atol=1e-7)


@pytest.mark.parametrize("name", ["puma3", "rrr", "puma560"])
def test_opspace_terms(name, rng):
    """Lambda = (J A^-1 J^T)^-1; mu and p reproduce the joint dynamics in task space:
    with tau = J^T F and the arm unconstrained, Lambda (J ddq + dJ dq) + mu + p = F."""
    r = pumasim.robot(name)
    Q = random_q(r, rng, 20)
    DQ = rng.uniform(-1, 1, Q.shape)
    L, mu, p = r.opspace(Q, DQ, damping=0.0)
    J = r.task_jacobian(Q)
    A = r.mass_matrix(Q)
    for k in range(len(Q)):
        if r.singularity(Q[k])["sigma_min"] < 0.05 or r.dof != r.m_task:
            continue
        Linv = J[k] @ np.linalg.solve(A[k], J[k].T)
        np.testing.assert_allclose(L[k], np.linalg.inv(Linv), rtol=1e-8, atol=1e-8)
        F = rng.uniform(-10, 10, r.m_task)
        ddq = r.forward_dynamics(Q[k], DQ[k], J[k].T @ F)
        h = 1e-6
        Jdot_dq = (r.task_jacobian(Q[k] + h * DQ[k]) - r.task_jacobian(Q[k] - h * DQ[k])) \
            / (2 * h) @ DQ[k]
        lhs = L[k] @ (J[k] @ ddq + Jdot_dq) + mu[k] + p[k]
        np.testing.assert_allclose(lhs, F, rtol=1e-6, atol=1e-6)


def test_opspace_damped_at_singularity():
    r = pumasim.robot("rrr")
    L, mu, p = r.opspace([-np.pi / 2, np.pi / 2, 0.1], [0.1, 0.1, 0.1])
    assert np.all(np.isfinite(L)) and np.all(np.isfinite(mu)) and np.all(np.isfinite(p))
    sb = r.model.limits["sbound"]
    # the damped inverse is bounded by 1 / sbound^2, for configurations approaching the
    # singularity (q2 -> pi/2) on both sides and exactly at it
    for eps in (1e-1, 1e-3, 1e-6, 0.0, -1e-4):
        Lq = r.opspace([-np.pi / 2, np.pi / 2 + eps, 0.1], [0.1, 0.1, 0.1])[0]
        ev = np.linalg.eigvalsh(Lq)
        assert ev.max() <= 1.0 / sb ** 2 * (1 + 1e-9) and ev.min() > 0
    # away from singularities it is the exact inverse of J A^-1 J^T
    q = np.array([0.1, 0.9, -1.0])
    J, A = r.task_jacobian(q), r.mass_matrix(q)
    np.testing.assert_allclose(r.opspace(q, np.zeros(3))[0],
                               np.linalg.inv(J @ np.linalg.solve(A, J.T)), rtol=1e-10)


def test_energy_kinetic_is_quadratic_form(rng):
    r = pumasim.robot("puma560")
    Q = random_q(r, rng, 10)
    DQ = rng.uniform(-1, 1, Q.shape)
    ke, _ = r.energy(Q, DQ)
    np.testing.assert_allclose(ke, 0.5 * np.einsum("ki,kij,kj->k", DQ, r.mass_matrix(Q), DQ))


def test_small_symmetric_eigen_solver_matches_lapack(rng):
    from pumasim._kernels import sym_eig
    for m in (1, 2, 3, 6, 7):
        for _ in range(20):
            X = rng.normal(size=(m, m))
            S = X @ X.T if m > 1 else X * X
            S[0, 0] *= rng.choice([1.0, 1e-12])          # include nearly singular ones
            e, V, W = np.empty(m), np.empty((m, m)), np.empty((m, m))
            sym_eig(S, e, V, W)
            np.testing.assert_allclose(np.sort(e), np.linalg.eigvalsh(S),
                                       atol=1e-12 * max(1.0, np.abs(S).max()))
            np.testing.assert_allclose(V @ np.diag(e) @ V.T, S, atol=1e-12 * max(1.0, np.abs(S).max()))
            np.testing.assert_allclose(V.T @ V, np.eye(m), atol=1e-12)


@pytest.mark.parametrize("name", ["puma3", "puma560"])
def test_single_calls_equal_batch_rows_for_any_array_kind(name, rng):
    """One configuration (the fast path: compiled entry point, no dispatch) gives exactly the
    batch result, also for read-only, strided and list inputs."""
    r = pumasim.robot(name)
    Q = random_q(r, rng, 4)
    DQ, DDQ = rng.uniform(-1, 1, Q.shape), rng.uniform(-1, 1, Q.shape)
    batch = {"A": r.mass_matrix(Q), "G": r.gravity(Q), "B": r.bias(Q, DQ),
             "ID": r.inverse_dynamics(Q, DQ, DDQ), "FD": r.forward_dynamics(Q, DQ, DDQ),
             "x": r.x(Q), "J": r.jacobian(Q)}
    for k in range(4):
        ro = Q[k].copy()
        ro.setflags(write=False)
        strided = np.repeat(Q[k], 2)[::2]
        for q in (Q[k], ro, strided, Q[k].tolist()):
            single = {"A": r.mass_matrix(q), "G": r.gravity(q), "B": r.bias(q, DQ[k]),
                      "ID": r.inverse_dynamics(q, DQ[k], DDQ[k]),
                      "FD": r.forward_dynamics(q, DQ[k], DDQ[k]), "x": r.x(q),
                      "J": r.jacobian(q)}
            for key, v in single.items():
                np.testing.assert_array_equal(v, batch[key][k], err_msg=key)


@pytest.mark.parametrize("name", ["rrr", "puma3", "puma560"])
def test_christoffel_coriolis_matrix(name, rng):
    """form="christoffel" is the textbook C: c_ijk = (dA_ij/dq_k + dA_ik/dq_j - dA_jk/dq_i)/2
    from central differences of A; it also gives C dq = B and dA/dt - 2C skew."""
    r = pumasim.robot(name)
    n = r.dof
    h = 1e-6
    for _ in range(3):
        q, dq = rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n)
        dA = np.array([(r.mass_matrix(q + h * e) - r.mass_matrix(q - h * e)) / (2 * h)
                       for e in np.eye(n)])                          # dA[k] = dA/dq_k
        c = 0.5 * (np.einsum("kij->ijk", dA) + np.einsum("jik->ijk", dA)
                   - dA)                                     # dA[i, j, k] = dA_jk/dq_i
        C_fd = np.einsum("ijk,k->ij", c, dq)
        C = r.coriolis_matrix(q, dq, form="christoffel")
        np.testing.assert_allclose(C, C_fd, atol=1e-6 * max(1, np.abs(C_fd).max()))
        np.testing.assert_allclose(C @ dq, r.bias(q, dq), atol=1e-10)
        Adot = np.einsum("kij,k->ij", dA, dq)
        S = Adot - 2 * C
        np.testing.assert_allclose(S, -S.T, atol=1e-6 * max(1, np.abs(Adot).max()))
    with pytest.raises(ValueError, match="form"):
        r.coriolis_matrix(q, dq, form="hand")


def _kernel_scratch(name):
    """robot, its kernel model, n and the kernels' scratch (T, S6, Iw, vel, acc, f, zero)."""
    from pumasim import _kernels as kn
    r = pumasim.robot(name)
    T, S6, Iw, _, _, _, vel, acc, f, zero, _, _ = kn.dyn_work.py_func(r.dof)
    return r, r.kernel_model, r.dof, (T, S6, Iw, vel, acc, f, zero)


@pytest.mark.parametrize("name", ["rrr", "puma1", "puma3", "puma560"])
def test_the_servo_loop_s_gravity_kernel_is_the_rnea_at_rest(name):
    """The servo loop's G (kernels.gravity_torque, the RNEA without the terms that vanish at
    dq = ddq = 0) equals the full RNEA's, to rounding (the kernels' fused multiply-adds fall
    differently in the two: an ulp or so), for the model's gravity and a tilted one."""
    from pumasim import _kernels as kn
    r, K, n, (T, S6, Iw, vel, acc, f, zero) = _kernel_scratch(name)
    rng = np.random.default_rng(7)
    G, tau = np.empty(n), np.empty(n)
    for g in (K[6], np.array([1.3, -2.1, -9.2])):
        for _ in range(20):
            q = rng.uniform(-3, 3, n)
            kn._chain(K[0], K[1], q, T)
            kn._spatial(K[2], K[3], K[4], T, n, S6, Iw)
            kn._gravity(g, S6, Iw, G)
            kn._rnea(K[5], g, S6, Iw, zero, zero, 1.0, tau, vel, acc, f)
            np.testing.assert_allclose(G, tau, rtol=0, atol=1e-14 * np.abs(tau).max())
            assert np.abs(G).max() > 0.1


@pytest.mark.parametrize("name", ["rrr", "puma3", "puma560"])
def test_the_servo_physics_bias_variant_is_the_full_rnea(name):
    """The servo loop's physics calls the RNEA with ddq, vel and acc None (the bias B + G
    only, a variant compiled with those terms pruned): the same torques to rounding (an ulp
    or so: fused multiply-adds) as the full RNEA at ddq = 0, and the full RNEA's vel and acc are the bodies' velocities (v of
    the last body = J_geo dq in spatial form) and accelerations at ddq = 0."""
    from pumasim import _kernels as kn
    r, K, n, (T, S6, Iw, vel, acc, f, zero) = _kernel_scratch(name)
    rng = np.random.default_rng(11)
    full, bias = np.empty(n), np.empty(n)
    for gscale in (1.0, 0.0):
        for _ in range(20):
            q, dq = rng.uniform(-3, 3, n), rng.uniform(-2, 2, n)
            kn._chain(K[0], K[1], q, T)
            kn._spatial(K[2], K[3], K[4], T, n, S6, Iw)
            kn._rnea(K[5], K[6], S6, Iw, dq, zero, gscale, full, vel, acc, f)
            kn._rnea(K[5], K[6], S6, Iw, dq, None, gscale, bias, None, None, f)
            np.testing.assert_allclose(bias, full, rtol=0, atol=1e-14 * np.abs(full).max())
            np.testing.assert_allclose(full, r.bias(q, dq) + gscale * r.gravity(q),
                                       rtol=1e-12, atol=1e-12)
            # the last body's spatial velocity (w, v_O) gives the tip's velocity
            p = T[n, :3, 3]
            w, vO = vel[n - 1, :3], vel[n - 1, 3:]
            Jg = r.jacobian_geometric(q)
            np.testing.assert_allclose(vO + np.cross(w, p), Jg[:3] @ dq, atol=1e-12)
            np.testing.assert_allclose(w, Jg[3:] @ dq, atol=1e-12)


def test_a_urdf_of_another_gravity_says_the_magnitude_its_consumers_must_set(rng):
    """URDF has no gravity field: its consumers take 9.81 m/s^2, so a model with g = -5 z gave
    Pinocchio gravity torques off by 1.6 N m with nothing in the file to say why
    (helper-37). The file's first comment gives the magnitude to set; with it set,
    Pinocchio's G is pumasim's."""
    from pumasim.model import Model
    m = Model.from_dh([{"alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 1, "com": [0.3, 0, 0],
                        "inertia": [0.01, 0.01, 0.01]},
                       {"alpha": math.pi / 2, "a": 0.3, "d": 0, "theta": 0, "mass": 2,
                        "com": [0.2, 0, 0], "inertia": [0.02, 0.02, 0.02]}],
                      name="light_g", gravity=(0, 0, -5.0))
    r = pumasim.robot(m)
    text = r.to_urdf()
    assert "consumers take 9.81 m/s^2: set theirs to 5.0 m/s^2" in text
    assert "set theirs" not in pumasim.robot("puma560").to_urdf()
    assert "set theirs" not in pumasim.robot("rrr").to_urdf()        # (9.81 along -y)
    model = pin.buildModelFromXML(text)
    model.gravity.linear = np.array([0, 0, -5.0])
    data = model.createData()
    for q in rng.uniform(-2, 2, (5, 2)):
        assert rel(r.gravity(q), pin.computeGeneralizedGravity(model, data, q)) < 1e-12
