"""IK on every robot: all branches reproduce x, one of them is the configuration x came
from, every angle lies in (-pi, pi]; xtrack stays put (and says so) when the goal is out of
reach, on every robot."""
import numpy as np
import pytest

import pumasim
from pumasim.ik import UnreachableError, branch_names

ROBOTS = ["rrr", "puma1", "puma3", "puma4", "puma560"]


def wrapped(a):
    return np.angle(np.exp(1j * a))


@pytest.mark.parametrize("name", ROBOTS)
def test_every_branch_reproduces_x_and_one_is_the_source(name, rng):
    r = pumasim.robot(name)
    Q = rng.uniform(-np.pi, np.pi, (300, r.dof))
    X = r.x(Q)
    S = r.ik(X, nan_unreachable=True)
    assert S.shape == (300, len(branch_names(r)), r.dof)
    fin = np.all(np.isfinite(S), axis=-1)
    Xs = r.x(np.where(fin[..., None], S, 0.0))
    d = Xs - X[:, None, :]
    if r.model.opspace == "position_quaternion":       # q and -q are one orientation
        d[..., 3:] = np.minimum(np.abs(d[..., 3:]), np.abs(Xs[..., 3:] + X[:, None, 3:]))
    else:
        d[..., -1] = wrapped(d[..., -1])               # alpha, a sum of angles: mod 2 pi
    assert np.abs(d[fin]).max() < 1e-12
    hit = np.all(np.abs(wrapped(S - Q[:, None, :])) < 1e-8, axis=-1)
    assert np.all(np.any(hit, axis=1))
    assert np.all(S[fin] <= np.pi) and np.all(S[fin] > -np.pi)


def test_puma4_branches_by_name(rng):
    r = pumasim.robot("puma4")
    q = np.array([0.4, -0.3, 1.2, 0.5])
    names = branch_names(r)
    assert names == ["right-up", "right-down", "left-up", "left-down"]
    S = r.ik(r.x(q))
    for i, nm in enumerate(names):
        np.testing.assert_allclose(r.ik(r.x(q), elbow=nm), S[i])
    with pytest.raises(UnreachableError, match="unreachable"):
        r.ik([3.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("mode", ["xtrack", "nxtrack"])
def test_xtrack_stays_put_when_unreachable(name, mode):
    sim = pumasim.Simulator(name)
    sim.warn = False
    q0 = np.linspace(0.1, 0.3, sim.robot.dof)
    sim.reset(q=q0)
    far = sim.x.copy()
    far[0] += 10.0 if sim.robot.m > 1 else 0.0
    if sim.robot.m == 1:
        pytest.skip("puma1's single coordinate alpha = q2 is reachable everywhere")
    sim.set_mode(mode, *far)
    assert "unreachable" in sim.events[-1][1]
    rec = sim.run(0.5)
    np.testing.assert_allclose(rec.qd, np.broadcast_to(q0, rec.qd.shape))
    assert np.abs(sim.q - q0).max() < 0.02


@pytest.mark.parametrize("name", ["puma3", "puma4", "puma560"])
def test_xtrack_reaches_a_reachable_goal(name):
    sim = pumasim.Simulator(name, friction=False)
    r = sim.robot
    goal_q = np.linspace(0.2, -0.2, r.dof) + 0.3
    goal = r.x(goal_q)
    sim.reset(q=goal_q - 0.1)
    sim.set_mode("xtrack", *goal)
    sim.run(6.0)
    assert np.abs(r.x(sim.q)[:3] - goal[:3]).max() < 2e-3


def test_wrap_is_half_open_at_minus_pi():
    """(-pi, pi]: an angle of exactly -pi or pi comes back as pi."""
    r = pumasim.robot("puma1")
    assert float(r.ik([np.pi])[0, 0]) == np.pi
    assert float(r.ik([-np.pi])[0, 0]) == np.pi
    assert float(r.ik([3 * np.pi / 2])[0, 0]) == pytest.approx(-np.pi / 2)


def test_xtrack_with_an_elbow_stays_put_when_unreachable():
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    q0 = np.array([0.1, 0.9, -1.0])
    sim.reset(q=q0)
    sim.set_mode("xtrack", 5.0, 0.0, 0.0, elbow="down")
    assert "unreachable" in sim.events[-1][1]
    np.testing.assert_allclose(sim.run(0.1).qd, np.broadcast_to(q0, (50, 3)))
    assert sim.plan_end == np.inf and "Simulator 'puma3'" in repr(sim)


@pytest.mark.parametrize("mode", ["goto", "ngoto", "track", "ntrack", "pfmove"])
def test_an_op_space_goal_out_of_reach_is_said(mode):
    """The op-space laws drive towards any goal; one that no joint angles reach is said
    when the mode starts (as the user typed it: Euler angles here), and the tip stops at
    the workspace's edge. A reachable goal says nothing."""
    sim = pumasim.Simulator("puma560", orientation="euler_zyz", friction=False)
    with pytest.warns(RuntimeWarning, match=r"goal x 3.0000 m, y 0.0000 m, z 0.2000 m, "
                      r"zyz_alpha 0.0000 rad, zyz_beta 0.0000 rad, zyz_gamma 0.0000 rad is "
                      r"out of reach \(wrist-centre distance 2.99\d* m is outside the "
                      r"reachable range \[.*\] m\)"):
        sim.set_mode(mode, 3.0, 0.0, 0.2, 0.0, 0.0, 0.0)
    assert "out of reach" in sim.events[-1][1]
    n = len(sim.events)
    sim.set_mode(mode, *sim.op_robot.x(np.array([0.3, -0.4, 0.5, 0.1, 0.2, 0.3])))
    assert len(sim.events) == n
    sim3 = pumasim.Simulator("puma3", friction=False)
    sim3.warn = False
    sim3.set_mode(mode, 5.0, 5.0, 0.0)
    assert "out of reach (wrist distance 6.95" in sim3.events[-1][1]
    sim3.run(2.0)
    # stretched towards it, 6 m short: its reach is 0.865 m to the wrist and 0.16 m of hand
    assert 0.8 < np.linalg.norm(sim3.x[:2]) < 0.865375 + 0.16


def test_a_goal_reached_only_outside_the_joint_limits_is_said():
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    x = sim.robot.x([0.0, 1.0, 2.6])                   # q3 beyond its limit of 1.745
    assert np.all(np.isnan(sim.robot.ik(x, within_limits=True)))
    sim.set_mode("goto", *x)
    assert "only joint angles outside the joint limits reach it" in sim.events[-1][1]


def test_within_limits_takes_a_joint_angle_by_its_turns():
    """q1 = -3.5 rad is inside puma3's range [-3.89, 0.75]; IK gives it as 2.78 in
    (-pi, pi], outside that range. within_limits gives the turn that is inside."""
    r = pumasim.robot("puma3")
    q = np.array([-3.5, -0.6, 1.7])
    S = r.ik(r.x(q), within_limits=True)
    assert np.any(np.all(np.abs(S - q) < 1e-9, axis=1))
    assert np.all(np.isnan(S) | ((S >= r.model.q_min) & (S <= r.model.q_max)))
    Sw = r.ik(r.x(q))
    assert not np.any(np.all(np.abs(Sw - q) < 1e-9, axis=1))    # wrapped: 2.78


def test_puma560_up_is_the_higher_elbow_on_both_shoulders(rng):
    """The right shoulder's "up" and "down" were swapped on the puma560 (its branches were
    named by the sign in the solution, not by the elbow's height): "right-up" put the elbow
    below the shoulder-wrist line, where puma4 (and the left shoulder) put it above."""
    from pumasim.ik import branch_names
    r = pumasim.robot("puma560")
    names = branch_names(r)
    done = 0
    for q in rng.uniform(r.model.q_min, r.model.q_max, (300, 6)):
        S = r.ik(r.x(q), nan_unreachable=True)
        if not np.all(np.isfinite(S)):
            continue
        z = r.joint_frames(S)[:, 2, 2, 3]          # the elbow's height (frame 3's origin)
        for s in ("right", "left"):
            up, down = (names.index(f"{s}-{e}-noflip") for e in ("up", "down"))
            assert z[up] >= z[down] - 1e-9, (q, s)
        done += 1
    assert done > 100
