"""Orientation representations (pumasim.orientation) and the orientation option of Robot and
Simulator: round trips, singular configurations, agreement with scipy, rate maps and
Jacobians against finite differences, goals and recordings in each representation."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pumasim
from pumasim import orientation as ori
from pumasim.robot import InputError
from pumasim.sim import goal_angles

REPS = ("euler_zyz", "euler_zyx", "axis_angle")
ALL = ("quaternion",) + REPS
Q_TEST = np.array([0.1, -0.5, 0.3, 0.4, 0.8, -0.2])


def random_quats(n, seed=0):
    Q = np.random.default_rng(seed).normal(size=(n, 4))
    Q /= np.linalg.norm(Q, axis=1, keepdims=True)
    return Q * np.sign(Q[:, :1])


def same_rotation(Q1, Q2, tol=1e-12):
    """|<Q1, Q2>| = 1: the same rotation (Q and -Q)."""
    d = np.abs(np.sum(np.asarray(Q1) * np.asarray(Q2), axis=-1))
    return np.all(np.abs(1 - d) < tol) and np.allclose(
        ori.quaternion_to_matrix(Q1), ori.quaternion_to_matrix(Q2), atol=1e-10)


def scipy_rot(Q):
    return Rotation.from_quat(np.asarray(Q)[..., [1, 2, 3, 0]])      # scalar last


def angle_diff(a, b):
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


# -- conversions ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ALL)
def test_round_trip_random(name):
    Q = random_quats(2000)
    o = ori.from_quaternion(name, Q)
    assert o.shape == (2000, ori.SIZE[name])
    back = ori.to_quaternion(name, o)
    assert np.all(back[:, 0] >= 0)
    assert np.allclose(back, Q, atol=1e-13)              # canonical w >= 0: equal, not only +-


@pytest.mark.parametrize("name", ALL)
def test_batch_shapes(name):
    Q = random_quats(24).reshape(2, 3, 4, 4)
    o = ori.from_quaternion(name, Q)
    assert o.shape == (2, 3, 4, ori.SIZE[name])
    assert np.allclose(ori.from_quaternion(name, Q[1, 2]), o[1, 2])
    assert ori.rate_map(name, o).shape == (2, 3, 4, ori.SIZE[name], 3)


def test_in_range_angles_come_back():
    rng = np.random.default_rng(1)
    N = 1000
    a, c = rng.uniform(-np.pi, np.pi, N), rng.uniform(-np.pi, np.pi, N)
    for name, b in (("euler_zyz", rng.uniform(0.01, np.pi - 0.01, N)),
                    ("euler_zyx", rng.uniform(-np.pi / 2 + 0.01, np.pi / 2 - 0.01, N))):
        E = np.stack([a, b, c], -1)
        assert np.allclose(ori.from_quaternion(name, ori.to_quaternion(name, E)), E, atol=1e-12)
    r = rng.normal(size=(N, 3))
    r *= (rng.uniform(0, np.pi - 1e-3, N) / np.linalg.norm(r, axis=1))[:, None]
    assert np.allclose(ori.from_quaternion("axis_angle", ori.to_quaternion("axis_angle", r)), r,
                       atol=1e-12)


@pytest.mark.parametrize("name,locks", [("euler_zyz", (0.0, np.pi)),
                                        ("euler_zyx", (np.pi / 2, -np.pi / 2))])
def test_gimbal_lock(name, locks):
    rng = np.random.default_rng(2)
    for lock in locks:
        for off in (0.0, 1e-14, 1e-11, 1e-8, 1e-5):
            b = lock - off * np.sign(lock) if lock else off        # inside the range
            if name == "euler_zyz" and lock == np.pi:
                b = np.pi - off
            E = np.stack([rng.uniform(-3, 3, 50), np.full(50, b), rng.uniform(-3, 3, 50)], -1)
            Q = ori.to_quaternion(name, E)
            o = ori.from_quaternion(name, Q)
            assert np.all(np.isfinite(o))
            assert same_rotation(ori.to_quaternion(name, o), Q, tol=1e-12), (lock, off)
            assert np.allclose(o[:, 1], b, atol=1e-7)
            if off < ori.GIMBAL_TOL:                             # locked: gamma = 0
                assert np.all(o[:, 2] == 0)
            # rate maps: finite (a convention) at the lock, growing as 1 / distance near it
            Em = ori.rate_map(name, o)
            assert np.all(np.isfinite(Em))
            if off < ori.GIMBAL_TOL:
                assert np.allclose(Em[:, 0], [0, 0, 1]) and np.allclose(Em[:, 2], 0)
            elif off >= 1e-8:
                assert np.max(np.abs(Em)) > 0.5 / off


def test_puma_home_is_the_zyz_lock_and_records_zero_rates_at_rest():
    r = pumasim.robot("puma560", orientation="euler_zyz")
    x = r.x(np.zeros(6))
    assert x[4] == 0 and x[5] == 0                              # beta = 0, gamma = 0
    J = r.jacobian(np.zeros(6))
    assert np.all(np.isfinite(J))
    sim = pumasim.Simulator("puma560", orientation="euler_zyz")
    sim.set_mode("jhold")
    rec = sim.run(0.02)
    assert np.all(np.isfinite(rec.dx)) and np.all(np.isfinite(rec.x))


def test_axis_angle_near_pi_and_zero():
    rng = np.random.default_rng(3)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for th in (0.0, 1e-12, 1e-7, 1e-3, np.pi - 1e-3, np.pi - 1e-9, np.pi):
        r = u * th
        Q = ori.to_quaternion("axis_angle", r)
        back = ori.from_quaternion("axis_angle", Q)
        assert np.all(np.linalg.norm(back, axis=1) <= np.pi + 1e-15)
        assert same_rotation(ori.to_quaternion("axis_angle", back), Q)
        if th < np.pi:
            assert np.allclose(back, r, atol=1e-12)
        else:                                 # angle pi: r or -r
            assert np.allclose(np.abs(back), np.abs(r), atol=1e-12)
    # qw = 0 exactly: of r and -r, the one whose first non-zero component is positive
    for v in (u, -u, np.array([[0.0, -1, 0], [0, 0, -2], [0, 3, -4], [-1, 0, 0]])):
        v = v / np.linalg.norm(v, axis=1, keepdims=True)
        back = ori.from_quaternion("axis_angle", np.hstack([np.zeros((len(v), 1)), v]))
        first = back[np.arange(len(back)), np.argmax(back != 0, axis=1)]
        assert np.all(first > 0) and np.allclose(np.abs(back), np.abs(v) * np.pi)
    # beyond pi: the same rotation, returned with the angle 2 pi - |r| about -u
    r = u * 4.0
    back = ori.from_quaternion("axis_angle", ori.to_quaternion("axis_angle", r))
    assert np.allclose(back, -u * (2 * np.pi - 4.0), atol=1e-12)
    # E is finite at pi
    assert np.all(np.isfinite(ori.rate_map("axis_angle", u * np.pi)))


def test_nan_rows_stay_nan_and_bad_names_are_refused():
    Q = np.array([[np.nan] * 4, [1.0, 0, 0, 0]])
    for name in REPS:
        o = ori.from_quaternion(name, Q)
        assert np.all(np.isnan(o[0])) and np.allclose(o[1], 0)
    with pytest.raises(ValueError, match="orientation must be one of"):
        ori.from_quaternion("zyx", Q)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        ori.to_quaternion("euler_zyx", [1.0, 2.0])
    assert ori.from_x_names(["x", "y", "z", "zyx_alpha", "zyx_beta", "zyx_gamma"]) == "euler_zyx"
    assert ori.from_x_names(pumasim.robot("puma560").x_names) == "quaternion"
    assert ori.from_x_names(["x", "y", "alpha"]) is None


# -- scipy as an independent reference -------------------------------------------------------

def test_agrees_with_scipy():
    Q = random_quats(3000, seed=4)
    R = scipy_rot(Q)
    assert np.allclose(ori.quaternion_to_matrix(Q), R.as_matrix(), atol=1e-14)
    # our euler_zyz is scipy's intrinsic "ZYZ", euler_zyx its intrinsic "ZYX"
    for name, seq in (("euler_zyz", "ZYZ"), ("euler_zyx", "ZYX")):
        mine = ori.from_quaternion(name, Q)
        assert np.allclose(angle_diff(mine, R.as_euler(seq)), 0, atol=1e-12), name
        back = Rotation.from_euler(seq, mine).as_quat()[:, [3, 0, 1, 2]]
        assert same_rotation(back, Q)
        assert same_rotation(ori.to_quaternion(name, mine),
                             Rotation.from_euler(seq, mine).as_quat()[:, [3, 0, 1, 2]])
    # scipy's lower-case (extrinsic) strings are the reversed sequences, not ours
    E = ori.from_quaternion("euler_zyz", Q[:10])
    assert not np.allclose(Rotation.from_euler("zyz", E).as_matrix(), R[:10].as_matrix())
    assert np.allclose(Rotation.from_euler("zyz", E[:, ::-1]).as_matrix(), R[:10].as_matrix())
    E = ori.from_quaternion("euler_zyx", Q[:10])
    assert np.allclose(Rotation.from_euler("xyz", E[:, ::-1]).as_matrix(), R[:10].as_matrix())
    assert np.allclose(ori.from_quaternion("axis_angle", Q), R.as_rotvec(), atol=1e-12)
    assert np.allclose(ori.to_quaternion("axis_angle", R.as_rotvec()), Q, atol=1e-13)


# -- rate maps --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ALL)
def test_rate_map_against_finite_differences(name):
    rng = np.random.default_rng(5)
    Q = random_quats(300, seed=6)
    o = ori.from_quaternion(name, Q)
    if name == "euler_zyz":
        keep = np.sin(o[:, 1]) > 0.1
    elif name == "euler_zyx":
        keep = np.cos(o[:, 1]) > 0.1
    else:
        keep = np.ones(len(o), bool)
    if name == "axis_angle":
        keep &= np.linalg.norm(o, axis=1) < np.pi - 0.05      # away from the jump at pi
    Q, o = Q[keep], o[keep]
    w = rng.normal(size=(len(Q), 3))
    h = 1e-6
    R = scipy_rot(Q)

    def after(s):        # orientation after rotating by s * w about the base axes
        Qs = (Rotation.from_rotvec(s * w) * R).as_quat()[:, [3, 0, 1, 2]]
        out = ori.from_quaternion(name, Qs)
        if name == "quaternion":
            out *= np.sign(np.sum(out * Q, axis=1))[:, None]
        return out
    d = after(h) - after(-h)
    if name.startswith("euler"):
        d = angle_diff(after(h), after(-h))
    fd = d / (2 * h)
    E = ori.rate_map(name, o)
    assert np.allclose(fd, np.einsum("bij,bj->bi", E, w), atol=2e-7, rtol=1e-6)


def test_angular_velocity_inverts_the_quaternion_rate_map():
    Q = random_quats(100, seed=7)
    w = np.random.default_rng(8).normal(size=(100, 3))
    dQ = np.einsum("bij,bj->bi", ori.rate_map("quaternion", Q), w)
    assert np.allclose(ori.angular_velocity(Q, dQ), w, atol=1e-14)
    for name in REPS:                # dx in a representation from the quaternion form's dx
        x = np.hstack([np.zeros((100, 3)), Q])
        dx = np.hstack([np.ones((100, 3)), dQ])
        got = ori.dx_from_quaternion(name, x, dx)
        E = ori.rate_map(name, ori.from_quaternion(name, Q))
        assert np.allclose(got[:, 3:], np.einsum("bij,bj->bi", E, w))
        assert np.allclose(got[:, :3], 1)


# -- Robot -------------------------------------------------------------------------------------

def test_robot_option_and_refusals():
    base = pumasim.robot("puma560")
    for name in REPS:
        r = pumasim.robot("puma560", orientation=name)
        assert r.orientation == name and r.m == 6 and r.m_task == 6 and r.dof == 6
        assert r.x_names == ["x", "y", "z", *ori.NAMES[name]]
        assert r is pumasim.robot("puma560", orientation=name)     # one per representation
        assert r.with_orientation("quaternion") is base
        assert r.model is base.model
    assert pumasim.robot("puma560", orientation="quaternion") is base
    for other in ("puma3", "puma1", "puma4", "rrr"):
        with pytest.raises(InputError, match="needs a robot whose x holds a 3D orientation"):
            pumasim.robot(other, orientation="euler_zyx")
        with pytest.raises(InputError, match="needs a robot whose x holds a 3D orientation"):
            pumasim.Simulator(other, orientation="axis_angle")
    for bad in ("zyx", "Euler_ZYX", None, 3):
        with pytest.raises(InputError, match="orientation must be one of"):
            pumasim.robot("puma560", orientation=bad)
        if bad is not None:                  # Simulator: None is "the robot's"
            with pytest.raises(InputError, match="orientation must be one of"):
                pumasim.Simulator("puma560", orientation=bad)


def random_q(n, seed):
    return np.random.default_rng(seed).uniform(-2.5, 2.5, size=(n, 6))


@pytest.mark.parametrize("name", ALL)
def test_jacobian_is_dx_dq(name):
    r = pumasim.robot("puma560", orientation=name)
    base = pumasim.robot("puma560")
    Q = random_q(40, 9)
    X, J = r.x_and_jacobian(Q)
    assert np.allclose(X, r.x(Q)) and np.allclose(J, r.jacobian(Q))
    assert np.allclose(X[:, :3], base.x(Q)[:, :3])
    assert np.allclose(r.task_jacobian(Q), base.task_jacobian(Q))   # controllers unchanged
    h = 1e-6
    checked = 0
    for q, x, Jq in zip(Q, X, J):
        if name == "euler_zyz" and np.sin(x[4]) < 0.05 or \
                name == "euler_zyx" and np.cos(x[4]) < 0.05 or \
                name == "axis_angle" and np.linalg.norm(x[3:]) > np.pi - 0.05:
            continue
        fd = np.empty_like(Jq)
        for j in range(6):
            e = np.zeros(6)
            e[j] = h
            d = r.x(q + e) - r.x(q - e)
            if name.startswith("euler"):
                d[3:] = angle_diff(r.x(q + e)[3:], r.x(q - e)[3:])
            fd[:, j] = d / (2 * h)
        assert np.allclose(fd, Jq, atol=1e-7), name
        checked += 1
    assert checked > 20
    dq = np.random.default_rng(10).normal(size=(40, 6))
    assert np.allclose(r.dx(Q, dq), np.einsum("bij,bj->bi", J, dq))
    shaped = Q[:12].reshape(3, 4, 6)
    assert r.x(shaped).shape == (3, 4, r.m) and r.jacobian(shaped).shape == (3, 4, r.m, 6)
    assert r.jacobian_geometric(Q).shape == (40, 6, 6)


@pytest.mark.parametrize("name", REPS)
def test_ik_takes_the_representation(name):
    r = pumasim.robot("puma560", orientation=name)
    Q = random_q(20, 11)
    S = r.ik(r.x(Q))
    assert S.shape == (20, 8, 6)
    for q, sols in zip(Q, S):
        ok = np.all(np.isfinite(sols), axis=1)
        assert np.allclose(r.x(sols[ok])[:, :3], r.x(q)[:3], atol=1e-9)
        assert np.min(np.abs(angle_diff(sols[ok], q)).sum(axis=1)) < 1e-8
    with pytest.raises(InputError, match=r"shape \(\.\.\., 6\)"):
        r.ik(pumasim.robot("puma560").x(Q[0]))                    # a quaternion x: 7 values


def test_goal_angles_of_a_representation():
    assert goal_angles(pumasim.robot("puma560"), "goto").tolist() == [False] * 7
    for name in REPS:
        r = pumasim.robot("puma560", orientation=name)
        assert goal_angles(r, "goto").tolist() == [False] * 3 + [True] * 3
        assert goal_angles(r, "njmove").tolist() == [True] * 6


# -- Simulator ---------------------------------------------------------------------------------

GOAL_Q = np.array([0.3, -0.6, 0.4, 0.5, 0.7, -0.3])


def run_to(mode, orientation, duration):
    sim = pumasim.Simulator("puma560", orientation=orientation, record_every=10)
    goal = sim.op_robot.x(GOAL_Q)
    sim.set_mode(mode, *goal)
    return sim, sim.run(duration), goal


@pytest.mark.parametrize("mode,duration", [("goto", 3.0), ("xtrack", 4.0)])
def test_goal_in_each_representation_reaches_the_same_pose(mode, duration):
    ref_sim, ref, _ = run_to(mode, "quaternion", duration)
    base = ref_sim.robot
    assert np.linalg.norm(base.x(ref_sim.q)[:3] - base.x(GOAL_Q)[:3]) < 5e-3
    for name in REPS:
        sim, rec, goal = run_to(mode, name, duration)
        assert sim.orientation == name and sim.robot is base and sim.op_robot.m == 6
        # the same goal, so the same run: the arm ends where the quaternion goal put it
        assert np.allclose(sim.q, ref_sim.q, atol=1e-9), name
        assert np.allclose(sim.x, sim.op_robot.x(sim.q))
        # the recording is in the representation: x, dx, xd
        assert rec.x_names == tuple(sim.op_robot.x_names) and rec.m == 6
        assert np.allclose(rec.x, sim.op_robot.x(rec.q), atol=1e-12)
        assert np.allclose(rec.dx, sim.op_robot.dx(rec.q, rec.dq), atol=1e-9)
        assert np.allclose(ori.x_to_quaternion(name, rec.x), ref.x, atol=1e-12)
        if mode == "goto":                                     # xd is the goal itself
            assert np.allclose(angle_diff(rec.xd, goal), 0, atol=1e-12)
        assert np.allclose(ori.x_to_quaternion(name, rec.xd), ref.xd, atol=1e-12)


def test_simulator_takes_the_robots_orientation_and_checks_goal_lengths():
    r = pumasim.robot("puma560", orientation="axis_angle")
    sim = pumasim.Simulator(r)
    assert sim.orientation == "axis_angle" and sim.robot is pumasim.robot("puma560")
    assert pumasim.Simulator(r, orientation="quaternion").orientation == "quaternion"
    with pytest.raises(InputError, match=r"takes 6 goal values \(x y z rotvec_x"):
        sim.set_mode("goto", *pumasim.robot("puma560").x(GOAL_Q))
    assert sim.mode == "float"
    sim.set_mode("njmove", *GOAL_Q)              # joint goals are not touched
    sim.set_mode("hold")
    rec = sim.run(0.01)
    assert np.allclose(rec.xd[-1], r.x(rec.q[0]), atol=1e-12)
    sim.motor_inertia = False                    # a new quaternion robot: the edges follow
    assert sim.op_robot.orientation == "axis_angle" and sim.x.shape == (6,)


@pytest.mark.parametrize("name", REPS)
def test_recordings_saved_and_reloaded_with_the_representations_columns(name, tmp_path):
    sim = pumasim.Simulator("puma560", orientation=name, record_every=20)
    sim.set_mode("goto", *sim.op_robot.x(GOAL_Q))
    rec = sim.run(0.4, out=tmp_path / "streamed.csv")          # streamed while it runs
    for path in [tmp_path / "streamed.csv"] + [rec.save(tmp_path / f"r.{ext}")
                                               for ext in ("csv", "npz", "mat")]:
        back = pumasim.load_recording(path) if hasattr(pumasim, "load_recording") else \
            __import__("pumasim.recording", fromlist=["x"]).load_recording(path)
        assert tuple(back.x_names) == ("x", "y", "z", *ori.NAMES[name]), path
        assert ori.from_x_names(back.x_names) == name
        for a in ("x", "dx", "xd", "q"):
            assert np.allclose(getattr(back, a), getattr(rec, a), atol=1e-8), (path, a)
    names, _ = rec.columns()
    i = names.index(rec.x_names[0])
    assert names[i:i + 18] == [*rec.x_names, *[f"d{n}" for n in rec.x_names],
                             *[f"{n}_d" for n in rec.x_names]]


def test_switching_the_representation_rewrites_the_kept_recording():
    sim = pumasim.Simulator("puma560", record_every=25)
    sim.set_mode("goto", *pumasim.robot("puma560").x(GOAL_Q))
    sim.run(0.3)
    quat = sim.recording
    for name in REPS + ("quaternion",):
        sim.orientation = name
        rec = sim.recording
        assert sim.orientation == name and rec.x_names == tuple(sim.op_robot.x_names)
        assert np.allclose(ori.x_to_quaternion(name, rec.x), quat.x, atol=1e-12)
        assert np.allclose(ori.x_to_quaternion(name, rec.xd), quat.xd, atol=1e-12)
        assert np.allclose(rec.dx, sim.op_robot.dx(rec.q, rec.dq), atol=1e-12)
    sim.orientation = "axis_angle"
    sim.set_mode("goto", *sim.op_robot.x(GOAL_Q))
    sim.run(0.1)                                   # appended rows are of the same kind
    assert sim.recording.x_names == tuple(sim.op_robot.x_names)
    assert np.allclose(sim.recording.x, sim.op_robot.x(sim.recording.q), atol=1e-12)
    with pytest.raises(InputError, match="orientation must be one of"):
        sim.orientation = "rpy"
    assert sim.orientation == "axis_angle"
    with pytest.raises(InputError, match="needs a robot whose x holds a 3D orientation"):
        pumasim.Simulator("puma3").orientation = "euler_zyx"
