"""The settings table: every setting read and assigned by name through the Python API, a bad
value refused (naming the setting and its range) before anything changes, and each setting
felt by the simulation where it acts."""
import math

import numpy as np
import pytest

import pumasim
from pumasim.live import LiveSim
from pumasim.settings import SETTINGS, check_gains, validate

NAMES = ["vmax", "amax", "wmax", "rho0", "eta", "sbound", "kvnull", "kpnull", "qnull",
         "springk", "speed", "jlimit", "q0", "kj", "friction", "viscous", "coulomb", "static",
         "motor_inertia", "torque_limits", "stops", "qmin", "qmax", "dqmax", "ddqmax"]


def good_value(s, st):
    if s.shape == "switch":
        return not st.get(s.name)
    cur = st.get(s.name)
    if s.name == "speed":
        return 2.0
    if s.name == "qmin":
        return cur - 0.1
    if s.name == "qmax":
        return cur + 0.1
    if s.name in ("static", "coulomb"):
        return cur * 1.0 + (0.5 if s.name == "static" else 0.0)
    if s.shape == "joint":
        return cur * 0.5 + 0.01
    return cur * 0.5 + (0.01 if cur == 0 else 0.0)


def bad_values(s, n):
    if s.shape == "switch":
        return ["maybe", 2, 0.5, None, [True]]
    base = [math.nan, -math.inf, "0.1x", 1 + 2j, None, s.hi * 10 if math.isfinite(s.hi) else -1,
            s.lo - 1 if math.isfinite(s.lo) else math.nan]
    if s.lo_open:
        base.append(s.lo)                  # the open end itself (vmax = 0) is refused
    if s.shape == "joint":
        base += [np.ones(n + 1), [0.1] * (n - 1) if n > 1 else [0.1, 0.2], [[0.1] * n]]
    return base


def test_the_table_has_the_originals_settings():
    assert list(SETTINGS) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_set_every_setting_and_refuse_bad_values(name):
    live = LiveSim("puma3") if SETTINGS[name].live else None
    sim = live.sim if live else pumasim.Simulator("puma3")
    st = live.settings if live else sim.settings
    assert name in st.names()
    s = SETTINGS[name]
    v = good_value(s, st)
    st.set(name, v)
    got = st.get(name)
    np.testing.assert_allclose(np.asarray(got, float), np.asarray(v, float))
    if not s.live:
        np.testing.assert_allclose(np.asarray(getattr(sim, s.attr), float),
                                   np.asarray(v, float))
    for bad in bad_values(s, sim.robot.dof):
        before = st.get(name)
        with pytest.raises(ValueError, match=f"setting {name}"):
            st.set(name, bad)
        np.testing.assert_array_equal(np.asarray(st.get(name)), np.asarray(before))


def test_every_setting_of_a_simulator_is_validated_on_assignment():
    """Each setting's Simulator attribute is a property that validates (a setting added to
    the table without one took NaN as a plain attribute)."""
    for s in SETTINGS.values():
        if not s.live:
            assert isinstance(getattr(pumasim.Simulator, s.attr, None), property), s.name


def test_live_only_settings_need_a_live_session():
    sim = pumasim.Simulator("puma3")
    assert "springk" not in sim.settings.names()
    with pytest.raises(AttributeError, match="live session"):
        sim.settings.springk = 10


def test_cross_rules():
    sim = pumasim.Simulator("puma3")
    with pytest.raises(ValueError, match="qmin must be < qmax"):
        sim.settings.qmin = sim.q_max + 0.1
    with pytest.raises(ValueError, match="static friction must be >= the Coulomb"):
        sim.settings.static = sim.coulomb * 0.5


def test_settings_act_on_the_simulation():
    """sbound, viscous, qmax (goto's clamp), dqmax and motor_inertia change what runs."""
    sim = pumasim.Simulator("puma3", torque_limits=False)
    A_on = sim.robot.mass_matrix(np.zeros(3))
    sim.settings.motor_inertia = False
    A_off = sim.robot.mass_matrix(np.zeros(3))
    # the .prm motor inertias of joints 2, 3, 5
    np.testing.assert_allclose(np.diag(A_on - A_off), [4.71, 0.83, 0.179], atol=1e-12)
    sim.settings.motor_inertia = "on"
    np.testing.assert_allclose(sim.robot.mass_matrix(np.zeros(3)), A_on)
    sim.settings.qmax = [0.2, 2.0, 2.0]
    sim.set_mode("njgoto", 0.5, 0.0, 0.0)
    rec = sim.run_ticks(2)
    assert rec.qd[0, 0] == 0.2                       # the goal clamped to the new qmax
    sim.reset()
    sim.settings.viscous = [50.0, 0.0, 0.0]
    sim.settings.friction = True
    sim.reset(dq=[1.0, 0.0, 0.0])
    sim.set_mode("float")
    sim.run_ticks(10)
    slow = sim.dq[0]
    sim2 = pumasim.Simulator("puma3", torque_limits=False)
    sim2.reset(dq=[1.0, 0.0, 0.0])
    sim2.run_ticks(10)
    assert slow < sim2.dq[0] - 0.05                 # more viscous friction, slower


@pytest.mark.parametrize("bad", [math.nan, -1.0, math.inf, "5", 1j, [1.0, 2.0],
                                 np.array([1.0, math.nan, 1.0]), np.array([1.0, -1e-300, 1.0]),
                                 np.array([1, 2, 10 ** 10]), np.array([True, True, True]),
                                 np.array([1j, 1, 1]), np.array([1.0, 2.0])])
def test_gains_one_check_everywhere(bad, tmp_path):
    with pytest.raises(ValueError, match="kp"):
        check_gains("kp", bad, 3, "njmove")
    sim = pumasim.Simulator("puma3")
    with pytest.raises(ValueError):
        sim.set_mode("njmove", 0, 0, 0, kp=bad)
    with pytest.raises(ValueError):
        pumasim.simulate_batch("puma3", "njmove", 0, 0, 0, duration=0.01, kp=bad)


def test_validate_names_the_range():
    with pytest.raises(ValueError, match=r"setting vmax must be in \[1e-09, 10\] m/s, got 11"):
        validate("vmax", 11)
    with pytest.raises(ValueError, match="unknown setting 'vmx'"):
        validate("vmx", 1)
    assert validate("speed", "max") == math.inf and validate("jlimit", "on") is True


def test_servo_settings_are_checked_when_assigned_and_in_batches():
    """dt, substeps and record_every are checked when assigned as when the simulator is
    built (unchecked, substeps = 10**9 hung the next run, record_every = -1 recorded
    nothing, dt = 5 ran no tick), and so are simulate_batch's duration, dt and
    record_every; a refusal names the value and the range and changes nothing."""
    sim = pumasim.Simulator("puma3")
    for attr, bad in [("substeps", 10 ** 9), ("substeps", 0), ("substeps", 2.5),
                      ("record_every", -1), ("record_every", 0), ("dt", 5), ("dt", 0),
                      ("dt", float("nan")), ("dt", True)]:
        with pytest.raises(ValueError, match=attr):
            setattr(sim, attr, bad)
    assert (sim.dt, sim.substeps, sim.record_every) == (0.002, 1, 1)
    sim.substeps, sim.record_every, sim.dt = 4, 2, 0.001
    sim.set_mode("proj1")
    rec = sim.run(0.01)
    assert len(rec) == 5 and rec.t[1] - rec.t[0] == pytest.approx(0.002)
    for kw, what in [(dict(duration=-1), "duration"), (dict(duration=float("inf")), "duration"),
                     (dict(duration=None), "duration"), (dict(record_every=0), "record_every"),
                     (dict(record_every=1.5), "record_every"), (dict(dt=0), "dt"),
                     (dict(duration=1e7), "max_recording_bytes"),
                     (dict(q0=np.zeros((0, 3))), "at least one run"),
                     (dict(client="localhost"), "dask.distributed.Client")]:
        with pytest.raises(ValueError, match=what):
            pumasim.simulate_batch("puma3", "jhold", **kw)


def test_mode_durations_and_times_out_of_range_are_refused():
    """A spline shorter than a tick (1e-300 s gave infinite accelerations, then NaN in every
    later run), a negative or absurd duration, and a time at which t + dt == t are refused;
    0 is a step."""
    sim = pumasim.Simulator("puma3")
    for bad in (1e-300, -5, "x", 1e300):
        with pytest.raises(ValueError, match="duration"):
            sim.set_mode("njtrack", 0.1, 0.1, 0.1, duration=bad)
    assert sim.mode == "float"
    for bad in (1e20, float("inf")):
        with pytest.raises(ValueError, match="t must"):
            sim.reset(t=bad)
    sim.set_mode("njtrack", 0.1, 0.1, 0.1, duration=0)
    rec = sim.run(0.01)
    assert rec.status == "ok" and np.all(rec.qd == 0.1)


def test_constructor_gains_are_checked_and_go_over_the_defaults():
    """Simulator(gains=...) takes {mode: (kp, kv)} over the defaults, checked when built
    (gains=5 was accepted, and every later run failed naming sim.gains)."""
    for bad, what in [(5, "must be a dict"), ({"proj2": 3}, "must be a pair"),
                      ({"fly": (1, 2)}, "unknown mode"), ({"proj2": ([1, 2], 1)}, "kp")]:
        with pytest.raises(ValueError, match=what):
            pumasim.Simulator("puma3", gains=bad)
    sim = pumasim.Simulator("puma3", gains={"njmove": ([100] * 3, 20)})
    np.testing.assert_array_equal(sim.gains["njmove"][1], [20.0] * 3)
    assert "proj2" in sim.gains                        # (the other modes keep theirs)
    sim.set_mode("njmove", 0.1, 0.1, 0.1)
    assert sim.run(0.01).status == "ok"


def test_a_speed_limit_below_the_trajectories_floor_is_refused_as_that_setting():
    """vmax = 1e-12 was taken, and the next track failed with "dqmax must be > 0, in
    [1e-09, 1e+09]", naming a limit the user had not touched: the settings' floor is the
    trajectories' (LIMIT_MIN)."""
    from pumasim.trajectory import LIMIT_MIN
    sim = pumasim.Simulator("puma3")
    for name in ("vmax", "amax", "wmax", "dqmax", "ddqmax"):
        with pytest.raises(ValueError, match=rf"setting {name} must be in \[1e-09, "):
            sim.settings.set(name, LIMIT_MIN / 1000)
    sim.settings.set("vmax", LIMIT_MIN)
    assert sim.dx_max == LIMIT_MIN


def test_a_move_too_slow_for_the_limits_names_the_limit_not_tf():
    """dqmax at its floor (1e-9 rad/s) makes a 2 rad jtrack take 3e9 s: it was refused as
    "tf must be a finite duration in [1e-09, 1e+09] s", a value the user never gave. Now the
    message names the limit that binds and the joint, and nothing changes."""
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.settings.set("dqmax", 1e-9)
    with pytest.raises(ValueError, match=r"3e\+09 s \(joint 2: distance 2, dqmax = 1e-09\)"
                                         r".*raise dqmax") as e:
        sim.set_mode("jtrack", 0.0, 2.0, 0.0)
    assert "tf" not in str(e.value) and sim.mode == "float"
    sim.settings.set("dqmax", 1.0)
    sim.settings.set("ddqmax", 1e-9)            # sqrt(6 * 2 / 1e-9) = 1.1e5 s: taken
    sim.set_mode("jtrack", 0.0, 2.0, 0.0)
    assert sim.mode == "jtrack"
    sim.settings.set("vmax", 1e-9)              # 1.5 m / 1e-9: refused naming vmax's name
    with pytest.raises(ValueError, match=r"coordinate \d: .*vmax.*raise vmax"):
        sim.set_mode("track", 0.4115 + 1.5, 0.5931, 0.0)
    assert sim.mode == "jtrack"


def test_checked_gains_are_a_copy():
    """The gains kept are the simulator's own: editing the array passed afterwards changes
    nothing (the checks' fast path for arrays of numbers copies, as the general one)."""
    kp = np.array([100.0, 200.0, 300.0])
    for given in (kp, kp.astype(np.float32), kp.astype(np.int64), kp[::-1][::-1]):
        out = check_gains("kp", given, 3)
        assert out.dtype == np.float64 and out.flags.c_contiguous and out.flags.writeable
        assert not np.shares_memory(out, given)
        np.testing.assert_array_equal(out, [100.0, 200.0, 300.0])
    np.testing.assert_array_equal(check_gains("kv", np.array([7.0]), 3), [7.0] * 3)
    sim = pumasim.Simulator("puma3")
    sim.set_mode("njmove", 0, 0, 0, kp=kp)
    kp[:] = -1.0
    np.testing.assert_array_equal(sim.gains["njmove"][0], [100.0, 200.0, 300.0])
