"""A user's own robot (TOML in modified or standard DH, the original's .prm, a Python DH table)
works where a built-in name works: robot(), Simulator, symbolic, export-urdf."""
import math
import warnings
from importlib import resources

import numpy as np
import pytest

import pumasim
from pumasim import symbolic
from pumasim.cli import main
from pumasim.model import Model, ModelError

PRM = str(resources.files("pumasim.data") / "puma560.prm")

# a planar two-link arm in modified DH: links of 0.5 m and 0.4 m, COMs at the middle
TWO_LINK = """
name = "two_link"
gravity = [0.0, -9.81, 0.0]

[[link]]
alpha = 0.0
a = 0.0
d = 0.0
theta = 0.0
mass = 2.0
com = [0.25, 0.0, 0.0]
inertia = [0.001, 0.04, 0.04]
motor_inertia = 0.1
viscous = 1.0
tau_max = 50.0

[[link]]
alpha = 0.0
a = 0.5
d = 0.0
theta = 0.0
mass = 1.0
com = [0.2, 0.0, 0.0]
inertia = [0.001, 0.013, 0.013]
motor_inertia = 0.05
tau_max = 20.0

[end_effector]
alpha = 0.0
a = 0.4
d = 0.0
theta = 0.0
mass = 0.0
com = [0.0, 0.0, 0.0]
inertia = [0.0, 0.0, 0.0]

[variants.two_link]
active = [1, 2]
opspace = "planar"
position_axes = ["x", "y"]
angle_weights = [1.0, 1.0]
"""

# the same arm in standard DH: each frame at the link's far end, COMs measured from there
TWO_LINK_STD = """
name = "two_link_std"
convention = "standard"
gravity = [0.0, -9.81, 0.0]

[[link]]
alpha = 0.0
a = 0.5
d = 0.0
theta = 0.0
mass = 2.0
com = [-0.25, 0.0, 0.0]
inertia = [0.001, 0.04, 0.04]
motor_inertia = 0.1
viscous = 1.0
tau_max = 50.0

[[link]]
alpha = 0.0
a = 0.4
d = 0.0
theta = 0.0
mass = 1.0
com = [-0.2, 0.0, 0.0]
inertia = [0.001, 0.013, 0.013]
motor_inertia = 0.05
tau_max = 20.0

[variants.two_link_std]
active = [1, 2]
opspace = "planar"
position_axes = ["x", "y"]
angle_weights = [1.0, 1.0]
"""


@pytest.fixture()
def arm_files(tmp_path):
    a, b = tmp_path / "two_link.toml", tmp_path / "two_link_std.toml"
    a.write_text(TWO_LINK)
    b.write_text(TWO_LINK_STD)
    return str(a), str(b)


def _prm_robot(spec=PRM):
    with pytest.warns(UserWarning) as w:
        r = pumasim.robot(spec)
    return r, " ".join(str(x.message) for x in w)


def test_prm_gets_the_builtin_puma_corrections(rng):
    r, msg = _prm_robot()
    b = pumasim.robot("puma560")
    # each change named
    assert "link 1 inertia (0.0, 0.0, 0.35) -> (0.175, 0.175, 0.35)" in msg
    assert "link 3 inertia (0.192, 0.0154, 0.212) -> (0.1966, 0.0154, 0.212)" in msg
    assert "tau_max unlimited" in msg
    assert np.all(np.isinf(r.tau_max))
    q, dq = rng.uniform(-2, 2, (2, 6))
    for f in ("fk", "mass_matrix", "gravity"):
        assert np.allclose(getattr(r, f)(q), getattr(b, f)(q), atol=1e-14, rtol=0)
    assert np.allclose(r.bias(q, dq), b.bias(q, dq), atol=1e-13, rtol=0)
    for attr in ("viscous", "coulomb", "static", "q_min", "q_max", "armature", "inertia"):
        assert np.array_equal(getattr(r.model, attr), getattr(b.model, attr)), attr


def test_prm_modes_run_in_the_simulator():
    r3, _ = _prm_robot(PRM + ":puma3")
    p3 = pumasim.robot("puma3")
    q = np.array([0.3, -0.4, 0.5])
    assert np.allclose(r3.mass_matrix(q), p3.mass_matrix(q), atol=1e-14)
    assert np.allclose(r3.x(q), p3.x(q), atol=1e-15)
    sim = pumasim.Simulator(r3)
    sim.set_mode("njgoto", 0.2, 0.5, -0.3)
    rec = sim.run(2.0)
    assert np.abs(rec.q[-1] - [0.2, 0.5, -0.3]).max() < 0.02


def test_toml_arm_everywhere(arm_files, rng, tmp_path, capsys):
    path, _ = arm_files
    r = pumasim.robot(path)
    assert (r.name, r.dof, r.m) == ("two_link", 2, 3)
    for _ in range(3):
        q = rng.uniform(-3, 3, 2)
        x = [0.5 * math.cos(q[0]) + 0.4 * math.cos(q[0] + q[1]),
             0.5 * math.sin(q[0]) + 0.4 * math.sin(q[0] + q[1]), q[0] + q[1]]
        assert np.allclose(r.x(q), x, atol=1e-15)
        # the two-link mass matrix of the textbook, motor inertias on the diagonal
        m1, m2, c1, c2, I1, I2, l1 = 2.0, 1.0, 0.25, 0.2, 0.04, 0.013, 0.5
        h = m2 * l1 * c2 * math.cos(q[1])
        A = [[m1 * c1 ** 2 + I1 + m2 * (l1 ** 2 + c2 ** 2) + I2 + 2 * h + 0.1,
              m2 * c2 ** 2 + I2 + h], [m2 * c2 ** 2 + I2 + h, m2 * c2 ** 2 + I2 + 0.05]]
        assert np.allclose(r.mass_matrix(q), A, atol=1e-14)
    # by name once loaded, in the simulator (its gains are looked up by name)
    assert pumasim.robot("two_link") is not None
    sim = pumasim.Simulator(path)
    sim.set_mode("njgoto", 0.5, -0.5)
    rec = sim.run(3.0)
    assert np.abs(rec.q[-1] - [0.5, -0.5]).max() < 0.02
    # symbolic: its lengths are L1, L2 (a planar chain) and it matches the numbers
    d = symbolic.derive(path)
    assert {str(s) for s in d.params} >= {"L1", "L2", "m1", "m2", "I1", "I2", "Im1", "g"}
    q = np.array([0.7, -1.1])
    assert np.allclose(d.numeric("M")(q), r.mass_matrix(q), atol=1e-12)
    assert np.allclose(d.numeric("G")(q), r.gravity(q), atol=1e-12)
    # export-urdf from the command line
    out = tmp_path / "arm.urdf"
    assert main(["export-urdf", path, "--out", str(out)]) == 0
    assert "<robot" in out.read_text() and "two_link" in out.read_text()


def test_standard_dh_equals_modified(arm_files, rng):
    mod, std = (pumasim.robot(p) for p in arm_files)
    for _ in range(3):
        q, dq = rng.uniform(-3, 3, (2, 2))
        assert np.allclose(std.fk(q), mod.fk(q), atol=1e-14)
        assert np.allclose(std.mass_matrix(q), mod.mass_matrix(q), atol=1e-14)
        assert np.allclose(std.gravity(q), mod.gravity(q), atol=1e-13)
        assert np.allclose(std.bias(q, dq), mod.bias(q, dq), atol=1e-13)


def _std_fk(rows, q):
    """Standard DH by its definition: prod Rz(theta + q) Tz(d) Tx(a) Rx(alpha), every frame."""
    T, out = np.eye(4), []
    for (al, a, d, th), qi in zip(rows, q):
        c, s, ca, sa = math.cos(th + qi), math.sin(th + qi), math.cos(al), math.sin(al)
        T = T @ np.array([[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s],
                          [0, sa, ca, d], [0, 0, 0, 1]])
        out.append(T)
    return out


def test_standard_dh_spatial_arm_against_its_definition(rng):
    """A spatial 3-joint arm in standard DH: the tip is the definition's; the potential and the
    kinetic energy equal the ones computed from the definition's frames (COM and inertia given
    in the standard link frames)."""
    rows = [(math.pi / 2, 0.1, 0.3, 0.2), (0.0, 0.45, 0.05, -0.4), (-math.pi / 2, 0.05, 0.1, 0.0)]
    com = [[0.02, -0.1, 0.03], [-0.2, 0.01, 0.02], [0.0, 0.03, -0.05]]
    inert = [[0.02, 0.03, 0.04], [0.01, 0.05, 0.045], [0.004, 0.003, 0.005]]
    mass = [3.0, 2.0, 0.5]
    links = [dict(alpha=r[0], a=r[1], d=r[2], theta=r[3], mass=m, com=c, inertia=i)
             for r, m, c, i in zip(rows, mass, com, inert)]
    model = Model.from_dh(links, convention="standard", name="std3", gravity=(0, 0, -9.81),
                          opspace="position_quaternion")
    r = pumasim.robot(model)
    g = np.array([0, 0, -9.81])
    for _ in range(3):
        q, dq = rng.uniform(-2, 2, (2, 3))
        F = _std_fk(rows, q)
        assert np.allclose(r.fk(q), F[-1], atol=1e-14)
        pot = -sum(m * g @ (T[:3, :3] @ c + T[:3, 3]) for m, c, T in zip(mass, com, F))
        h = 1e-6
        Fp, Fm = _std_fk(rows, q + h * dq), _std_fk(rows, q - h * dq)
        kin = 0.0
        for m, c, I, T, Tp, Tm in zip(mass, com, inert, F, Fp, Fm):
            v = ((Tp[:3, :3] @ c + Tp[:3, 3]) - (Tm[:3, :3] @ c + Tm[:3, 3])) / (2 * h)
            W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T[:3, :3].T
            w = np.array([W[2, 1], W[0, 2], W[1, 0]])
            kin += 0.5 * m * v @ v + 0.5 * w @ T[:3, :3] @ np.diag(I) @ T[:3, :3].T @ w
        ke, pe = r.energy(q, dq)
        assert abs(pe - pot) < 1e-12 and abs(ke - kin) < 1e-7 * max(1, kin)


# the links of the Python DH tables below (1 kg, COM at 0.15 m along x), and a massless tip
LINK = dict(alpha=0, d=0, theta=0, mass=1.0, com=[0.15, 0, 0], inertia=[0, 0.002, 0.002])


def _tip(a):
    """A massless end effector a metres along the last link's x."""
    return dict(LINK, a=a, mass=0, com=[0, 0, 0], inertia=[0, 0, 0])


def test_from_dh_in_python_runs_and_registers():
    model = Model.from_dh([dict(LINK, a=0.0), dict(LINK, a=0.3)], name="py_arm",
                          end_effector=_tip(0.3),
                          opspace="planar", position_axes=["x", "y"], angle_weights=[1, 1],
                          gravity=(0, -9.81, 0))
    r = pumasim.robot(model)
    assert pumasim.robot("py_arm") is r
    assert np.allclose(r.x([0, 0]), [0.6, 0, 0])
    sim = pumasim.Simulator(r)
    sim.set_mode("float")
    assert len(sim.run(0.1)) == 50
    assert symbolic.check(model, "F", "[L1*c1 + L2*c12, L1*s1 + L2*s12, q1 + q2]").ok


def test_a_builtin_name_with_other_sizes_is_qualified(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(TWO_LINK.replace('"two_link"', '"puma3"').replace("variants.two_link",
                                                                    "variants.puma3"))
    r = pumasim.robot(str(p))
    assert r.name.startswith("puma3 (") and r.dof == 2
    assert pumasim.robot("puma3").dof == 3
    pumasim.Simulator(r).run(0.01)


@pytest.mark.parametrize("edit, where", [
    (("mass = 1.0", "mass = -1.0"), r"link 2\.mass: must be > 0"),
    (("inertia = [0.001, 0.013, 0.013]", "inertia = [0.1, 0.013, 0.013]"),
     r"link 2\.inertia: .*triangle inequality"),
    (("a = 0.5", "a = 'long'"), r"link 2\.a: must be a number"),
    (('opspace = "planar"', 'opspace = "polar"'), r"variants\.two_link\.opspace"),
])
def test_invalid_tables_name_the_row_and_field(tmp_path, edit, where):
    p = tmp_path / "bad.toml"
    p.write_text(TWO_LINK.replace(*edit, 1) if edit[0] != "mass = 1.0" else
                 TWO_LINK.replace("mass = 1.0", "mass = -1.0"))
    with pytest.raises(ModelError, match=where):
        pumasim.robot(str(p))


def test_invalid_standard_and_prm_inputs(tmp_path):
    with pytest.raises(ModelError, match=r"link 1\.inertia: standard DH with alpha = 0\.3"):
        Model.from_dh([dict(alpha=0.3, a=0.1, d=0, theta=0, mass=1, com=[0, 0, 0],
                            inertia=[0.1, 0.2, 0.25])], convention="standard")
    with pytest.raises(ModelError, match=r"convention: must be one of"):
        Model.from_dh([dict(alpha=0, a=0.1, d=0, theta=0, mass=1, com=[0, 0, 0],
                            inertia=[0, 0, 0])], convention="craig")
    with pytest.raises(ModelError, match=r"end_effector\.a: in standard DH"):
        Model.from_dh([dict(alpha=0, a=0.1, d=0, theta=0, mass=1, com=[0, 0, 0],
                            inertia=[0, 0, 0])], convention="standard",
                      end_effector=dict(a=0.1, mass=0, com=[0, 0, 0], inertia=[0, 0, 0]))
    bad = tmp_path / "bad.prm"
    lines = open(PRM).read().splitlines()
    lines[2] = lines[2].rsplit(" ", 1)[0]            # link 1 (id 0) loses its q_max
    bad.write_text("\n".join(lines))
    with pytest.raises(ModelError, match=r"bad\.prm: link 1: needs 17 values"):
        pumasim.robot(str(bad))
    with pytest.raises(ModelError, match="no .prm file"):
        pumasim.robot(str(tmp_path / "none.prm"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ModelError, match="no variant 'puma9'"):
            pumasim.robot(PRM + ":puma9")


def test_old_modes_tables_still_load_with_a_deprecation_warning(tmp_path):
    """[modes.NAME] is the old name of [variants.NAME] (a "mode" is a control mode): a file
    written with it loads the same robot and says the new name."""
    from pumasim.model import compile_mode, compile_variant, load_chain, load_model
    old, new = tmp_path / "old_arm.toml", tmp_path / "new_arm.toml"
    old.write_text(TWO_LINK.replace("[variants.two_link]", "[modes.two_link]"))
    new.write_text(TWO_LINK)
    with pytest.warns(DeprecationWarning, match=r"\[variants\.NAME\]"):
        a = load_model(str(old))
    b = load_model(str(new))
    assert a.name == b.name == "two_link" and a.opspace == b.opspace == "planar"
    assert np.array_equal(a.placement, b.placement) and a.active == b.active
    with pytest.warns(DeprecationWarning, match=r"\[modes\.NAME\]"):
        assert list(load_chain(str(old)).variants) == ["two_link"]
    both = tmp_path / "both.toml"
    both.write_text(TWO_LINK + TWO_LINK[TWO_LINK.index("[variants.two_link]"):].replace(
        "[variants.two_link]", "[modes.two_link]"))
    with pytest.raises(ModelError, match=r"both \[modes\.\*\] and \[variants\.\*\]"):
        load_chain(str(both))
    chain = load_chain(str(new))
    with pytest.warns(DeprecationWarning, match="ChainSpec.variants"):
        assert chain.modes is chain.variants
    with pytest.warns(DeprecationWarning, match="compile_variant"):
        assert compile_mode(chain, "two_link").name == compile_variant(chain, "two_link").name
    with pytest.warns(DeprecationWarning, match=r"variant=\.\.\."):
        assert load_model(str(new), mode="two_link").name == "two_link"


def test_x_names_and_ik_are_fields_of_the_variant(tmp_path):
    """x's names and the analytic IK come from the variant's table (x_names, ik), each with
    a default from its opspace; a wrong value names the field."""
    from pumasim.model import IK_KINDS, load_model
    p = tmp_path / "named.toml"
    p.write_text(TWO_LINK.replace('"two_link"', '"named_arm"').replace(
        "[variants.two_link]", "[variants.named_arm]").replace(
        "angle_weights = [1.0, 1.0]\n",
        'angle_weights = [1.0, 1.0]\nx_names = ["u", "v", "phi"]\n'))
    r = pumasim.robot(str(p))
    assert r.x_names == ["u", "v", "phi"] and r.model.ik is None     # no IK fits 2 joints
    with pytest.raises(NotImplementedError, match="no analytic IK"):
        r.ik(r.x([0.1, 0.2]))
    plain = tmp_path / "plain.toml"
    plain.write_text(TWO_LINK)
    d = load_model(str(plain))
    assert d.x_names == ("x", "y", "alpha") and d.ik is None          # the defaults
    rrr = resources.files("pumasim.data").joinpath("rrr.toml").read_text()
    mine = tmp_path / "my_rrr.toml"
    mine.write_text(rrr.replace('name = "rrr"', 'name = "my_rrr"').replace(
        "[variants.rrr]", "[variants.my_rrr]").replace('ik = "planar"\n', ""))
    m = pumasim.robot(str(mine))
    assert m.model.ik == "planar" and m.x_names == ["x", "y", "alpha"]  # by its opspace
    q = np.array([0.4, -0.7, 0.2])
    assert any(np.allclose(s, q) for s in m.ik(m.x(q)))
    for edit, where in ((('angle_weights = [1.0, 1.0]\n', 'angle_weights = [1.0, 1.0]\n'
                          'x_names = ["x", "y"]\n'), r"variants\.two_link\.x_names: must be 3"),
                        (('angle_weights = [1.0, 1.0]\n', 'angle_weights = [1.0, 1.0]\n'
                          'ik = "polar"\n'), r"variants\.two_link\.ik: must be one of"),
                        (('angle_weights = [1.0, 1.0]\n', 'angle_weights = [1.0, 1.0]\n'
                          'ik = "planar"\n'), r"variants\.two_link\.ik: 'planar' solves a "
                                             r"planar variant of 3 moving joints and 2 "
                                             r"position axes; this one is a planar "
                                             r"variant of 2 moving joints")):
        bad = tmp_path / "bad.toml"
        bad.write_text(TWO_LINK.replace(*edit))
        with pytest.raises(ModelError, match=where):
            load_model(str(bad))
    assert set(IK_KINDS) == {"planar", "angle", "puma4", "puma560", "planar2"}
    for name, ik in (("puma560", "puma560"), ("puma1", "angle"), ("puma3", "planar"),
                     ("puma4", "puma4"), ("rrr", "planar")):
        assert pumasim.robot(name).model.ik == ik
    assert pumasim.robot("puma3").x_names == ["x", "y", "alpha"]     # the file says so


def test_a_light_arm_that_diverges_under_the_default_gains_is_told_why():
    """A robot of one's own starts every mode at kp 400, kv 40: a 10 g four-link arm under
    njmove diverged at tick 9 with no hint that the gains were not its own."""
    from pumasim.model import Model
    from pumasim.sim import SimulationError
    links = [dict(alpha=0, a=0.2 * (i > 0), d=0, theta=0, mass=0.01, com=[0.05, 0, 0],
                  inertia=[1e-5] * 3) for i in range(4)]
    sim = pumasim.Simulator(pumasim.robot(Model.from_dh(links, name="light4")),
                            friction=False)
    sim.warn = False
    sim.set_mode("njmove", 0.5, 0.5, 0.5, 0.5)
    with pytest.raises(SimulationError, match=r"light4 has no gains of its own: every mode "
                       r"starts at kp 400, kv 40, .* set sim.gains\['njmove'\] = \(kp, kv\)"):
        sim.run(0.5)
    sim.reset()
    sim.gains["njmove"] = (np.full(4, 0.05), np.full(4, 0.005))    # sized to its inertia
    sim.set_mode("njmove", 0.5, 0.5, 0.5, 0.5)
    rec = sim.run(5.0)                                  # no divergence, and on its way
    assert rec.status == "ok" and np.all(np.abs(rec.q[-1] - 0.5) < 0.2)


# the same arm with x = the tip's position alone: two coordinates for its two joints
TWO_LINK_POSITION = TWO_LINK.replace('opspace = "planar"', 'opspace = "position"').replace(
    "angle_weights = [1.0, 1.0]\n", "")


def _two_link_tip(q):
    return np.array([0.5 * math.cos(q[0]) + 0.4 * math.cos(q[0] + q[1]),
                     0.5 * math.sin(q[0]) + 0.4 * math.sin(q[0] + q[1])])


def test_a_two_link_arm_with_x_its_tip_position_has_opspace_and_ik(tmp_path, rng):
    """opspace = "position": x = the tip's (x, y), a square Jacobian, Lambda = J^-T A J^-1,
    the 2R arm's closed-form IK (both elbows), and the op-space modes reach their goals.
    (Before, a two-joint arm's x had to carry alpha: 3 coordinates for 2 joints, no IK, and
    goto ran an ill-posed law.)"""
    p = tmp_path / "two_link_position.toml"
    p.write_text(TWO_LINK_POSITION.replace('"two_link"', '"rr_pos"').replace(
        "[variants.two_link]", "[variants.rr_pos]"))
    r = pumasim.robot(str(p))
    assert (r.dof, r.m, r.m_task, r.x_names, r.model.ik) == (2, 2, 2, ["x", "y"], "planar2")
    for _ in range(5):
        q = rng.uniform(-3, 3, 2)
        assert np.allclose(r.x(q), _two_link_tip(q), atol=1e-15)
        h = 1e-6
        fd = np.stack([(_two_link_tip(q + h * e) - _two_link_tip(q - h * e)) / (2 * h)
                       for e in np.eye(2)], axis=1)
        J = r.jacobian(q)
        assert J.shape == (2, 2) and np.allclose(J, fd, atol=1e-9)
        Lam, mu, pp = r.opspace(q, np.zeros(2))
        Ji = np.linalg.inv(J)
        assert np.allclose(Lam, Ji.T @ r.mass_matrix(q) @ Ji, rtol=1e-9)
        assert np.allclose(pp, Ji.T @ r.gravity(q), rtol=1e-9, atol=1e-12)
        S = r.ik(r.x(q))                    # up and down: both reach, q among them
        assert S.shape == (2, 2) and np.allclose(r.x(S), r.x(q), atol=1e-12)
        assert any(np.allclose(s, (q + np.pi) % (2 * np.pi) - np.pi) for s in S)
        assert S[0, 1] * S[1, 1] <= 0                   # the two elbows bend opposite ways
    with pytest.raises(pumasim.ik.UnreachableError, match=r"tip distance 1\.2 m is outside "
                                                          r"the reachable range \[0\.1, 0\.9\]"):
        r.ik([1.2, 0.0])
    assert np.all(np.isnan(r.ik([0.05, 0.0], nan_unreachable=True)))
    # the op-space modes (2 gains each) and the IK mode reach their goals
    sim = pumasim.Simulator(r, friction=False)
    for mode, goal in (("goto", [0.3, 0.5]), ("track", [-0.2, 0.6]), ("xtrack", [0.6, -0.2])):
        sim.set_mode(mode, *goal)
        assert sim.gains[mode][0].shape == (2,)
        sim.run(4.0)
        assert np.abs(sim.x - goal).max() < 2e-3, (mode, sim.x)
    sim.set_mode("hold")
    x0 = sim.x.copy()
    sim.run(1.0)
    assert np.abs(sim.x - x0).max() < 1e-3
    # symbolic: F is the tip's position, J its Jacobian; a student's answer is checked
    assert symbolic.check(str(p), "F", "[L1*c1 + L2*c12, L1*s1 + L2*s12]").ok
    assert symbolic.check(str(p), "J", "[[-L1*s1 - L2*s12, -L2*s12], "
                                       "[L1*c1 + L2*c12, L2*c12]]").ok
    assert not symbolic.check(str(p), "J", "[[-L1*s1 - L2*s12, -L2*s12], "
                                           "[L1*c1 + L2*c12, L1*c12]]").ok


def test_an_arm_with_fewer_joints_than_x_refuses_the_op_space_modes(arm_files):
    """A two-joint arm whose x is (x, y, alpha): an op-space law would have to move three
    coordinates with two joints (Lambda singular). Refused by name before anything changes,
    with the way out; the joint modes still run."""
    r = pumasim.robot(arm_files[0])
    sim = pumasim.Simulator(r)
    sim.set_mode("njhold")
    for mode, goal in (("goto", (0.3, 0.5, 1.0)), ("hold", ()), ("track", (0.3, 0.5, 1.0)),
                       ("ngoto", (0.3, 0.5, 1.0)), ("pfmove", (0.3, 0.5, 1.0))):
        with pytest.raises(pumasim.InputError, match=rf"mode {mode} controls 3 task "
                           r"coordinates \(x = \(x, y, alpha\)\) of two_link, which has 2 "
                           r'joints.*opspace = "position" with 2 position_axes'):
            sim.set_mode(mode, *goal)
        assert sim.mode == "njhold"
    with pytest.raises(pumasim.InputError, match="mode goto controls 3 task coordinates"):
        pumasim.simulate_batch(r, "goto", 0.3, 0.5, 1.0, duration=0.1, kp=[[1, 1, 1]] * 2)
    sim.set_mode("njgoto", 0.4, -0.4)
    sim.run(3.0)
    assert np.abs(sim.q - [0.4, -0.4]).max() < 0.02


def test_position_opspace_on_a_spatial_arm_and_its_validation(tmp_path):
    """opspace = "position" with three axes: the Puma's first three joints with x = the tip's
    (x, y, z) (no analytic IK: it says so); goto reaches the goal. The variant's fields are
    checked: the axes' count, no angle_weights for an x without an angle."""
    from pumasim.model import load_model
    src = resources.files("pumasim.data").joinpath("puma560.toml").read_text()
    p = tmp_path / "arm3.toml"
    src = src.replace('name = "puma560"', 'name = "arm3"')
    arm3 = """
[variants.arm3]
active = [1, 2, 3]
opspace = "position"
position_axes = ["x", "y", "z"]
"""
    p.write_text(src + arm3)
    r = pumasim.robot(f"{p}:arm3")
    assert (r.dof, r.m, r.x_names, r.model.ik) == (3, 3, ["x", "y", "z"], None)
    full = pumasim.robot("puma560")
    q = np.array([0.3, -0.6, 0.4])
    assert np.allclose(r.x(q), full.fk(np.r_[q, 0, 0, 0])[:3, 3], atol=1e-15)
    assert np.allclose(r.jacobian(q), full.jacobian_geometric(np.r_[q, 0, 0, 0])[:3, :3],
                       atol=1e-14)
    with pytest.raises(NotImplementedError, match="no analytic IK for 'arm3'"):
        r.ik(r.x(q))
    sim = pumasim.Simulator(r, friction=False)
    sim.reset(q)
    goal = r.x(q) + [0.05, -0.05, 0.05]
    sim.set_mode("goto", *goal)
    sim.run(3.0)
    assert np.abs(sim.x - goal).max() < 2e-3
    for edit, where in ((('position_axes = ["x", "y", "z"]\n', 'position_axes = []\n'),
                         r"variants\.arm3\.position_axes: position needs 1, 2 or 3 "
                         r"position axes"),
                        (('position_axes = ["x", "y", "z"]\n',
                          'position_axes = ["x", "y", "z"]\nangle_weights = [1.0, 1.0, 1.0]\n'),
                         r"variants\.arm3\.angle_weights: position has no angle in x"),
                        (('opspace = "position"', 'opspace = "planar"'),
                         r"variants\.arm3\.position_axes: planar needs 2 position axes")):
        bad = tmp_path / "bad.toml"
        bad.write_text(src + arm3.replace(*edit))
        with pytest.raises(ModelError, match=where):
            load_model(str(bad))


def test_planar2_ik_needs_joints_normal_to_the_plane(tmp_path):
    """The two-joint IK solves a 2R arm in the plane of its position axes: a two-joint arm
    whose x is a position in another plane is told so, not given wrong angles."""
    p = tmp_path / "tilted.toml"
    p.write_text(TWO_LINK_POSITION.replace('position_axes = ["x", "y"]',
                                           'position_axes = ["x", "z"]'))
    r = pumasim.robot(str(p))
    assert r.model.ik == "planar2"
    with pytest.raises(NotImplementedError, match=r"planar2 IK needs both joint axes normal "
                                                  r"to the plane of position_axes \['x', 'z'\]"):
        r.ik([0.5, 0.0])


def test_the_model_file_of_the_docs_loads_and_names_every_opspace_kind(tmp_path):
    """docs/teaching.md's model file is a file pumasim loads (its ik = "planar" for two joints
    was one it refused), its Python example runs, and its table has every op-space kind."""
    import re
    from pathlib import Path
    from pumasim.model import OPSPACES
    doc = (Path(__file__).parents[1] / "docs" / "teaching.md").read_text()
    toml = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)
    p = tmp_path / "doc_arm.toml"
    p.write_text(toml.replace('name = "two_link"', 'name = "doc_arm"').replace(
        "[variants.two_link]", "[variants.doc_arm]"))
    r = pumasim.robot(str(p))
    assert (r.dof, r.x_names, r.model.ik) == (2, ["x", "y"], "planar2")
    q = np.array([0.4, 0.9])
    assert any(np.allclose(s, q) for s in r.ik(r.x(q)))
    code = re.search(r"```python\n(from pumasim.model import Model\n.*?)```", doc, re.S).group(1)
    ns = {"pumasim": pumasim}
    exec(code.replace('name="py_arm"', 'name="doc_py_arm"'), ns)
    assert ns["sim"].robot.m == 2
    table = re.findall(r"^\| `(\w+)` \|", doc, re.M)
    assert set(table) >= set(OPSPACES), set(OPSPACES) - set(table)


def _rrr_xy():
    """A three-joint planar arm whose x is the tip's (x, y): redundant by one joint."""
    from pumasim.model import from_dh
    return pumasim.robot(from_dh([dict(LINK, a=0.0), dict(LINK, a=0.3), dict(LINK, a=0.3)],
                                 name="rrr_xy", opspace="position", position_axes=["x", "y"],
                                 end_effector=_tip(0.3), gravity=(0, -9.81, 0)))


@pytest.mark.parametrize("mode", ["goto", "ngoto", "track", "ntrack"])
def test_a_redundant_arm_comes_to_rest_in_the_op_space_modes(mode):
    """x = (x, y) on three joints: the op-space laws leave one joint motion free. Without
    damping of it (kvnull = 0, the laws before) the tip reached its goal but the joints kept
    swinging (max |dq| 0.3 to 5 rad/s after 10 s; goto diverged after 35 s); with the default
    kvnull the arm comes to rest at the goal."""
    r = _rrr_xy()
    out = {}
    for kvn in (0.0, 10.0):
        sim = pumasim.Simulator(r)
        sim.warn = False
        sim.settings.kvnull = kvn
        sim.reset([0.3, 0.4, 0.5])
        sim.set_mode(mode, 0.4, 0.3)
        sim.run(10.0)
        out[kvn] = np.abs(sim.x - [0.4, 0.3]).max(), np.abs(sim.dq).max()
    assert out[10.0][0] < 1e-9 and out[10.0][1] < 1e-9, out
    assert out[0.0][1] > 0.1, out                       # the free motion, undamped


@pytest.mark.parametrize("mode", ["goto", "ngoto", "track", "hold"])
def test_the_null_space_damping_torque_leaves_the_task_alone(mode, rng):
    """The kvnull term is -kvnull (A - J^T Lambda J) dq: it gives the tip no acceleration
    (J A^-1 of it is 0), only dissipates (dq . it <= 0), and is absent on a square arm (the
    course's laws: the same torque bit for bit)."""
    r = _rrr_xy()
    for _ in range(3):
        q, dq = rng.uniform(-1, 1, 3) + [0, 0.8, 0.8], rng.uniform(-1, 1, 3)
        tau = {}
        for kvn in (0.0, 7.0):
            sim = pumasim.Simulator(r, friction=False, torque_limits=False)
            sim.settings.kvnull = kvn
            sim.reset(q, dq)
            sim.set_mode(mode, *([] if mode == "hold" else [0.4, 0.3]))
            tau[kvn] = sim.step().tau[0]
        d = tau[7.0] - tau[0.0]
        A, J = r.mass_matrix(q), r.jacobian(q)
        Lam = r.opspace(q, dq)[0]
        assert np.allclose(d, -7.0 * (A - J.T @ Lam @ J) @ dq, rtol=1e-9, atol=1e-12)
        assert np.abs(J @ np.linalg.solve(A, d)).max() < 1e-10 * max(1, np.abs(d).max())
        assert dq @ d <= 1e-12
    p3 = pumasim.Simulator("puma3", friction=False, torque_limits=False)
    taus = []
    for kvn in (0.0, 50.0):
        p3.settings.kvnull = kvn
        p3.reset([0.1, 0.9, -1.0], [0.3, -0.2, 0.4])
        p3.set_mode("goto", 0.7, 0.3, 0.0)
        taus.append(p3.step().tau[0])
    assert np.array_equal(*taus)


def test_the_two_joint_ik_fits_two_axes_only_and_ik_none_turns_it_off(tmp_path):
    """planar2 was the default of every two-joint "position" variant, whatever its axes: with
    one axis goto crashed (IndexError in the reach check), with three the IK raised a raw
    ValueError. It fits two axes only; ``ik = "none"`` says there is none; a value that is not
    a name is refused by the field."""
    from pumasim.model import load_model
    for axes in ('["x"]', '["x", "y", "z"]'):
        p = tmp_path / "axes.toml"
        p.write_text(TWO_LINK_POSITION.replace('position_axes = ["x", "y"]',
                                               f"position_axes = {axes}"))
        r = pumasim.robot(str(p))
        assert r.model.ik is None
        with pytest.raises(NotImplementedError, match="no analytic IK for 'two_link'"):
            r.ik(r.x([0.3, 0.2]))
    p.write_text(TWO_LINK_POSITION.replace('position_axes = ["x", "y"]', 'position_axes = ["x"]'))
    sim = pumasim.Simulator(pumasim.robot(str(p)))
    sim.reset([0.3, 0.5])                   # (at q = 0 the arm is stretched along x: dx/dq = 0)
    sim.set_mode("goto", 0.5)                        # a redundant arm: runs, and settles
    sim.run(5.0)
    assert abs(sim.x[0] - 0.5) < 1e-6 and np.abs(sim.dq).max() < 1e-4
    for edit, where in (('ik = "planar2"', r"ik: 'planar2' solves a position variant of 2 "
                                           r"moving joints and 2 position axes; this one is a "
                                           r"position variant of 2 moving joints and 1 "
                                           r"position axis"),
                        ('ik = ["planar2"]',
                         r"ik: must be one of \[.*'none'\], got \['planar2'\]")):
        bad = tmp_path / "bad.toml"
        bad.write_text(p.read_text() + edit + "\n")
        with pytest.raises(ModelError, match=where):
            load_model(str(bad))
    off = tmp_path / "off.toml"
    off.write_text(TWO_LINK_POSITION + 'ik = "none"\n')
    assert pumasim.robot(str(off)).model.ik is None


@pytest.mark.parametrize("flip", ["second", "both", "standard"])
def test_the_two_joint_ik_solves_axes_that_point_either_way(flip, rng):
    """A link with alpha = pi turns the next joint's axis over: the 2R arm is the same in the
    plane, each joint turning it by its sign times q (the IK refused it, saying the axes were
    not normal to the plane)."""
    from pumasim.model import from_dh
    if flip == "standard":
        links = [dict(LINK, a=0.5, alpha=math.pi), dict(LINK, a=0.4)]
        kw = dict(convention="standard")
    else:
        links = [dict(LINK, a=0.0, alpha=math.pi if flip == "both" else 0.0),
                 dict(LINK, a=0.5, alpha=math.pi if flip == "second" else 0.0)]
        kw = dict(end_effector=_tip(0.4))
    r = pumasim.robot(from_dh(links, name=f"rr_flip_{flip}", opspace="position",
                              position_axes=["x", "y"], gravity=(0, -9.81, 0), **kw))
    assert r.model.ik == "planar2"
    for _ in range(20):
        q = rng.uniform(-3, 3, 2)
        S = r.ik(r.x(q))
        assert np.allclose(r.x(S), r.x(q), atol=1e-12)
        assert any(np.allclose(s, (q + np.pi) % (2 * np.pi) - np.pi, atol=1e-9) for s in S)


def test_proj1_on_an_arm_without_the_course_pose_says_so_and_a_recording_knows_its_robot(
        tmp_path):
    """proj1's default goal is the course's circle start (x, y, alpha): on an arm whose x is
    its tip's position it said "x must have shape (..., 2), got shape (3,)". And a recording
    loaded with robot= the Robot object that made it was refused as another robot's."""
    p = tmp_path / "rr.toml"
    p.write_text(TWO_LINK_POSITION)
    r = pumasim.robot(str(p))
    sim = pumasim.Simulator(r)
    with pytest.raises(pumasim.InputError, match=r"proj1's default goal is the start of the "
                       r"course's circle.*two_link's x is \(x, y\): give proj1 a joint goal "
                       r"\(proj1 q1 \.\. q2\)"):
        sim.set_mode("proj1")
    sim.set_mode("proj1", 0.2, 0.3)
    rec = sim.run(0.2)
    out = tmp_path / "rr.npz"
    rec.save(out)
    assert pumasim.load_recording(out, robot=r).robot == "two_link"
    with pytest.raises(ValueError, match="is a recording of two_link, not of 'puma3'"):
        pumasim.load_recording(out, robot="puma3")


def test_the_two_joint_ik_refuses_a_link_of_no_length_in_the_plane(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(TWO_LINK_POSITION.replace("a = 0.5", "a = 0.0"))
    with pytest.raises(NotImplementedError, match="planar2 IK needs two links of nonzero "
                                                  "length"):
        pumasim.robot(str(p)).ik([0.4, 0.0])


@pytest.mark.parametrize("mode", ["hold", "goto", "nhold"])
def test_a_redundant_arm_at_rest_on_its_goal_stays_there(mode):
    """Held where it is, a redundant arm must not sag along its free motion: the decoupled
    laws compensated only the task's share of gravity (J^T p), so hold let the three-joint
    arm fall 0.23 rad along its null space, swinging at up to 3.3 rad/s (helper-34)."""
    r = _rrr_xy()
    q0 = np.array([0.3, 0.4, 0.5])
    sim = pumasim.Simulator(r, friction=False, torque_limits=False)
    sim.reset(q0)
    sim.set_mode(mode, *([] if "hold" in mode else r.x(q0)))
    rec = sim.run(5.0)
    assert np.allclose(rec.tau[0], r.gravity(q0), rtol=0, atol=1e-12)     # at rest: G
    assert np.abs(rec.q - q0).max() < 1e-9 and np.abs(rec.dq).max() < 1e-9


@pytest.mark.parametrize("mode", ["goto", "track", "hold", "nhold"])
def test_kpnull_pulls_a_redundant_arm_to_its_posture_without_moving_the_tip(mode):
    """kpnull > 0 adds (A - J^T Lambda J) (-kpnull (q - qnull)) to the null-space term: the
    tip still reaches (or holds) its goal, and the arm settles where the pull has no
    component left in the null space, N^T A (q - qnull) = 0, the configuration on the
    goal's self-motion closest to qnull in A's metric. kpnull = 0 (the default) leaves the
    arm wherever its free motion stopped."""
    r = _rrr_xy()
    q0, goal = np.array([0.3, 0.4, 0.5]), [0.4, 0.3]
    qn = np.array([0.9, -0.6, 1.2])
    out = {}
    for kpn in (0.0, 40.0):
        sim = pumasim.Simulator(r, friction=False)
        sim.warn = False
        sim.settings.kpnull, sim.settings.qnull = kpn, qn
        sim.reset(q0)
        sim.set_mode(mode, *([] if "hold" in mode else goal))
        sim.run(15.0)
        q = sim.q
        A, J = r.mass_matrix(q), r.jacobian(q)
        Lam = np.linalg.inv(J @ np.linalg.solve(A, J.T))
        pull = A @ (q - qn) - J.T @ Lam @ J @ (q - qn)          # N^T A (q - qnull)
        out[kpn] = (np.abs(sim.x - (r.x(q0) if "hold" in mode else goal)).max(),
                    np.abs(pull).max(), np.abs(sim.dq).max(), np.abs(q - q0).max())
    tip, pull, dq, moved = out[40.0]
    assert tip < 1e-7 and pull < 1e-7 and dq < 1e-6, out
    assert moved > 0.1, out                             # it went along its self-motion
    assert out[0.0][1] > 1e-3, out                      # without the pull it does not


def test_the_posture_pull_leaves_the_task_alone_and_a_square_arm_unchanged(rng):
    """The kpnull term gives the tip no acceleration (J A^-1 of it is 0) at any state, and
    a square arm's torque is the same bit for bit whatever kpnull and qnull."""
    r = _rrr_xy()
    for _ in range(3):
        q, dq = rng.uniform(-1, 1, 3) + [0, 0.8, 0.8], rng.uniform(-1, 1, 3)
        qn = rng.uniform(-1, 1, 3)
        tau = {}
        for kpn in (0.0, 30.0):
            sim = pumasim.Simulator(r, friction=False, torque_limits=False)
            sim.settings.kpnull, sim.settings.qnull = kpn, qn
            sim.reset(q, dq)
            sim.set_mode("goto", 0.4, 0.3)
            tau[kpn] = sim.step().tau[0]
        d = tau[30.0] - tau[0.0]
        A, J = r.mass_matrix(q), r.jacobian(q)
        Lam = r.opspace(q, dq)[0]
        assert np.allclose(d, -30.0 * (A - J.T @ Lam @ J) @ (q - qn), rtol=1e-9, atol=1e-12)
        assert np.abs(J @ np.linalg.solve(A, d)).max() < 1e-10 * max(1, np.abs(d).max())
    p3 = pumasim.Simulator("puma3", friction=False, torque_limits=False)
    taus = []
    for kpn in (0.0, 500.0):
        p3.settings.kpnull = kpn
        p3.settings.qnull = [kpn / 1000, 0.2, -0.3]
        p3.reset([0.1, 0.9, -1.0], [0.3, -0.2, 0.4])
        p3.set_mode("goto", 0.7, 0.3, 0.0)
        taus.append(p3.step().tau[0])
    assert np.array_equal(*taus)


def test_kpnull_needs_damping_of_its_servo_period_and_qnull_defaults_to_mid_range():
    """The posture pull is a stiffness acting through a torque held for a tick: per tick
    the null-space PD is stable iff kpnull dt < 2 kvnull (and kvnull dt < 2). Past that it
    grew from a 1e-4 rad offset (kvnull 10: at kpnull 1e4; 100: at 1e5; 500: at 1e6),
    inside it settles. kpnull is refused above kvnull / dt and kvnull below kpnull dt,
    naming both (at the bound the arm settles, slowly for kvnull 10). qnull is one angle a
    joint, by default the middle of each joint's range."""
    r = _rrr_xy()
    q0 = np.array([0.3, 0.4, 0.5])
    for kvn in (10.0, 100.0, 500.0):
        sim = pumasim.Simulator(r, friction=False, torque_limits=False)
        sim.settings.kvnull = kvn
        sim.settings.kpnull = kvn / sim.dt                      # the bound: accepted
        sim.settings.qnull = q0 + 1e-4
        sim.reset(q0)
        sim.set_mode("hold")
        dq = np.abs(sim.run(3.0).dq).max(axis=1)
        assert dq[-500:].max() < 1e-2 * dq[:250].max(), kvn       # it settles
    sim = pumasim.Simulator(r)
    md = sim.robot.model
    assert (sim.kp_null, sim.kv_null) == (0.0, 10.0)
    np.testing.assert_allclose(sim.q_null, (np.asarray(md.q_min) + md.q_max) / 2)
    with pytest.raises(pumasim.InputError, match=r"kpnull must be <= kvnull / dt .* dt = "
                                                 r"0\.002 s .*raise kvnull first\), got "
                                                 r"kpnull 5001\.0, kvnull 10\.0"):
        sim.settings.kpnull = 5001.0
    sim.settings.kpnull = 5000.0
    with pytest.raises(pumasim.InputError, match=r"lower kpnull first\), got kpnull 5000\.0, "
                                                 r"kvnull 9\.0"):
        sim.settings.kvnull = 9.0
    assert (sim.kp_null, sim.kv_null) == (5000.0, 10.0)
    with pytest.raises(pumasim.InputError, match=r"setting qnull must be one value or 3 "
                                                 r"\(one per joint\)"):
        sim.settings.qnull = [0.1, 0.2]
    with pytest.raises(pumasim.InputError, match=r"setting kpnull must be in \[0, 1e\+06\]"):
        sim.kp_null = -1.0


def test_kvnull_is_bounded_by_the_servo_period():
    """The null-space damping is a torque held for a tick: kvnull dt > 2 diverged (1100 1/s
    at 2 ms did). kvnull is refused above 1 / dt, naming it; the default is within it for
    every dt a Simulator takes (at most 0.1 s)."""
    sim = pumasim.Simulator(_rrr_xy())
    sim.settings.kvnull = 500.0
    with pytest.raises(pumasim.InputError, match=r"kvnull must be <= 1 / dt = 500 1/s for "
                                                 r"this simulator's servo period dt = 0\.002"):
        sim.settings.kvnull = 501.0
    assert sim.kv_null == 500.0
    slow = pumasim.Simulator(_rrr_xy(), dt=0.1)
    assert slow.kv_null == 10.0
    with pytest.raises(pumasim.InputError, match="<= 1 / dt = 10 1/s"):
        slow.kv_null = 10.5


def test_the_refusal_counts_task_coordinates_and_the_model_it_suggests_exists(tmp_path):
    """Five Puma joints with x = position + quaternion: six task rows (x's seven names) for
    five joints. The message counts task coordinates and suggests a position variant of at
    most three axes (it said "position with 5 position_axes", which no model file takes)."""
    src = resources.files("pumasim.data").joinpath("puma560.toml").read_text()
    p = tmp_path / "p5.toml"
    p.write_text(src.replace('name = "puma560"', 'name = "p5"') + """
[variants.p5]
active = [1, 2, 3, 4, 5]
opspace = "position_quaternion"
position_axes = ["x", "y", "z"]
""")
    sim = pumasim.Simulator(pumasim.robot(f"{p}:p5"))
    with pytest.raises(pumasim.InputError, match=r"mode goto controls 6 task coordinates "
                       r"\(x = \(x, y, z, qw, qx, qy, qz\)\) of p5, which has 5 joints.*"
                       r'opspace = "position" with 3 position_axes'):
        sim.set_mode("goto", 0.3, 0.2, 0.4, 1, 0, 0, 0)


def test_from_dh_takes_axes_as_an_array_and_the_planar_ik_names_opposite_axes():
    from pumasim.model import from_dh
    E = _tip(0.3)
    r = pumasim.robot(from_dh([dict(LINK, a=0.0), dict(LINK, a=0.5)], name="rr_np",
                              end_effector=E, opspace="position",
                              position_axes=np.array(["x", "y"])))
    assert r.x_names == ["x", "y"] and r.model.ik == "planar2"
    flip = pumasim.robot(from_dh([dict(LINK, a=0.0), dict(LINK, a=0.3, alpha=math.pi),
                                  dict(LINK, a=0.3)], name="rrr_flip", end_effector=E,
                                 opspace="planar", position_axes=["x", "y"],
                                 angle_weights=[1, 1, 1]))
    with pytest.raises(NotImplementedError, match=r"planar IK of 'rrr_flip': joint axes "
                                                  r"point opposite ways.*ik = \"none\""):
        flip.ik([0.5, 0.3, 0.2])


def test_simulate_batch_takes_the_settings_of_the_table():
    """A sweep of a redundant arm needs its kvnull (and any sweep its sbound, rho0, ...):
    simulate_batch(settings={name: value}) sets them as sim.settings would, refusing an
    unknown or live-only name and a bad value by name."""
    r = _rrr_xy()
    kw = dict(duration=6.0, q0=[0.3, 0.4, 0.5], kp=[[400, 400], [300, 300]], friction=False)
    out = {kvn: pumasim.simulate_batch(r, "goto", 0.4, 0.3, settings={"kvnull": kvn}, **kw)
           for kvn in (0.0, 10.0)}
    assert np.abs(out[10.0]["dq"][:, -1]).max() < 1e-6
    assert np.abs(out[0.0]["dq"][:, -1]).max() > 0.1
    same = pumasim.simulate_batch(r, "goto", 0.4, 0.3, **kw)            # the default: 10
    assert np.array_equal(same["q"], out[10.0]["q"])
    for bad, msg in (({"kvnull": -1}, r"setting kvnull must be in \[0, 10000\]"),
                     ({"kvnull": 600}, r"kvnull must be <= 1 / dt = 500"),
                     ({"nope": 1}, r"unknown setting 'nope'"),
                     ({"speed": 2}, "exists only in a live session"),
                     ("kvnull=1", "settings must be a dict")):
        with pytest.raises(pumasim.InputError, match=msg):
            pumasim.simulate_batch(r, "goto", 0.4, 0.3, settings=bad, **kw)


@pytest.mark.parametrize("mode", ["hold", "goto"])
def test_the_decoupled_laws_give_a_redundant_arm_s_tip_the_commanded_acceleration(mode, rng):
    """Decoupled means ddx = F' (unit mass) on a redundant arm as on a square one, whatever
    dq: the null space's B + G and the task's -dJ dq are in the torque. (The other tests
    pin the kvnull difference, or dq = 0, where neither term shows: dropping B or dJ dq
    from the law moved the tip's acceleration by 0.1 to 1 m/s^2, found by mutation.)"""
    r = _rrr_xy()
    for _ in range(3):
        q, dq = rng.uniform(-1, 1, 3) + [0, 0.8, 0.8], rng.uniform(-1, 1, 3)
        sim = pumasim.Simulator(r, friction=False, torque_limits=False)
        sim.settings.kvnull = 0.0
        sim.reset(q, dq)
        goal = r.x(q) + ([0.0, 0.0] if mode == "hold" else [1e-3, -1e-3])
        sim.set_mode(mode, *([] if mode == "hold" else goal))
        tau = sim.step().tau[0]
        kp, kv = sim.gains[mode]
        ddq = np.linalg.solve(r.mass_matrix(q), tau - r.bias(q, dq) - r.gravity(q))
        h = 1e-6
        Jd_dq = (r.jacobian(q + h * dq) - r.jacobian(q - h * dq)) @ dq / (2 * h)
        J = r.jacobian(q)
        ddx = J @ ddq + Jd_dq
        F = -kv * (J @ dq) if mode == "hold" else -kv * (J @ dq + kp / kv * (r.x(q) - goal))
        assert np.abs(ddx - F).max() < 1e-5 * max(1.0, np.abs(F).max()), (ddx, F)


def test_the_ik_fit_text_and_string_axes_and_proj1_on_the_other_pumas():
    """Three small pins from mutation: the IK-kind text's plural; position_axes given as a
    string ("xy" iterates as names) is refused; proj1's default goal needs a planar arm on
    every built-in robot that is not one (puma560, puma1, puma4 gave a raw shape error)."""
    from pumasim.model import from_dh, ik_fit_text
    assert ik_fit_text("angle", 1, 0) == "an angle variant of 1 moving joint and 0 position axes"
    assert ik_fit_text("position", 2, 1) == \
        "a position variant of 2 moving joints and 1 position axis"
    with pytest.raises(ModelError, match=r"position_axes: must be distinct names among x, y, "
                                         r"z, got 'xy'"):
        from_dh([dict(LINK, a=0.0), dict(LINK, a=0.5)], name="rr_s", opspace="position",
                position_axes="xy")
    for name in ("puma560", "puma1", "puma4"):
        with pytest.raises(pumasim.InputError, match="proj1's default goal is the start of "
                                                     "the course's circle"):
            pumasim.Simulator(name).set_mode("proj1")


@pytest.mark.parametrize("mode, op, joint", [("xtrack", "track", "jtrack"),
                                              ("nxtrack", "ntrack", "njtrack")])
def test_the_ik_modes_on_a_robot_without_an_ik_are_refused_with_the_way_out(mode, op, joint):
    """xtrack / nxtrack on a robot with no analytic IK raised a bare NotImplementedError from
    inside the planner; now an InputError naming the mode and the modes that do the same
    move, and nothing changes."""
    sim = pumasim.Simulator(_rrr_xy())
    sim.set_mode("njhold")
    with pytest.raises(pumasim.InputError, match=rf"mode {mode} plans its spline through the "
                       rf"analytic IK, which rrr_xy has not \(no analytic IK for 'rrr_xy'.*"
                       rf"\); {op} goes to the same goal by an op-space spline, or give "
                       rf"{joint} a joint goal"):
        sim.set_mode(mode, 0.4, 0.3)
    assert sim.mode == "njhold"
    sim.set_mode(op, 0.4, 0.3)                       # the way out works
