"""Model files: shipped data equals the original .prm; validation names field and rule."""
import importlib.resources as res

import numpy as np
import pytest

import pumasim
from pumasim.model import ModelError, load_chain, read_prm


def test_toml_matches_original_prm():
    prm = read_prm(res.files("pumasim.data") / "puma560.prm")
    chain = load_chain("puma560")
    assert list(chain.gravity) == prm["gravity"]
    for k, (L, row) in enumerate(zip(chain.links, prm["links"]), start=1):
        alpha, a, d, theta, m, cx, cy, cz, ixx, iyy, izz, im, vf, cf, sf, qmin, qmax = row
        assert (L.alpha, L.a, L.d, L.theta, L.mass) == pytest.approx((alpha, a, d, theta, m))
        assert L.com == pytest.approx((cx, cy, cz))
        assert (L.motor_inertia, L.viscous, L.coulomb, L.static) == pytest.approx((im, vf, cf, sf))
        assert (L.q_min, L.q_max) == pytest.approx((qmin, qmax), abs=1e-5)
        if k == 1:      # documented: Ixx, Iyy never act (link 1 turns about z only)
            assert L.inertia[2] == izz
        elif k == 3:    # documented: Ixx raised to Izz - Iyy (triangle inequality)
            assert L.inertia[1:] == (iyy, izz) and L.inertia[0] == pytest.approx(izz - iyy)
        else:
            assert L.inertia == pytest.approx((ixx, iyy, izz))
    ee = prm["end_effector"]
    assert chain.end_effector.d == ee[2] and chain.end_effector.mass == ee[4]
    assert chain.tip == tuple(ee[-3:])
    assert [L.tau_max for L in chain.links] == [97.6, 156.4, 89.4, 24.2, 20.1, 21.2]


def test_tip_is_016_beyond_wrist():
    r = pumasim.robot("puma560")
    F = r.frames(np.zeros(6))
    wrist = F[r.frame_names.index("6"), :3, 3]
    np.testing.assert_allclose(r.fk(np.zeros(6))[:3, 3] - wrist, [0, 0, 0.16], atol=1e-15)


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    base = (res.files("pumasim.data") / "rrr.toml").read_text()
    p.write_text(text(base))
    return p


@pytest.mark.parametrize("edit,match", [
    (lambda s: s.replace("mass = 17.40", "mass = -1.0", 1), r"link 1\.mass: must be > 0, got -1.0"),
    (lambda s: s.replace("inertia = [0.2695, 0.2695, 0.539]", "inertia = [0.1, 0.1, 0.539]"),
     r"link 1.inertia: .*triangle inequality Ixx \+ Iyy >= Izz"),
    (lambda s: s.replace("q_min = -3.8920809444", "q_min = 1.0", 1),
     r"link 1: q_min = 1.0 must be < q_max"),
    (lambda s: s.replace("com = [0.068, 0.0, 0.0]", "com = [0.068, 0.0]"),
     r"link 1.com: must be a list of 3"),
    (lambda s: s.replace("static = 5.0", "static = 1.0", 1), r"static Coulomb friction"),
    (lambda s: s.replace('opspace = "planar"', 'opspace = "euler"'), r"opspace: must be one of"),
    # misspelled keys outside a link were ignored: [end_efector] dropped the tool
    (lambda s: s.replace("[end_effector]", "[end_efector]"),
     r"unknown field\(s\) \['end_efector'\] \('end_efector': did you mean 'end_effector'\?\)"),
    (lambda s: "convnetion = 'standard'\n" + s,
     r"unknown field\(s\) \['convnetion'\] \('convnetion': did you mean 'convention'\?\)"),
    (lambda s: s.replace("sbound = 0.01", "sbond = 0.01"),
     r"limits: unknown field\(s\) \['sbond'\] \('sbond': did you mean 'sbound'\?\)"),
    # degrees given as radians: a twist of 90 rad loaded
    (lambda s: s.replace("alpha = 0.0", "alpha = 90.0", 1),
     r"link 1.alpha: must be an angle in \[-2 pi, 2 pi\] rad, got 90 \(degrees\? 90 deg is "
     r"1.5708 rad\)"),
    (lambda s: s.replace('opspace = "planar"', 'opspace = "planar"\nik_kind = "planar"'),
     r"variants.rrr: unknown field\(s\) \['ik_kind'\]"),
])
def test_bad_model_file_names_field_and_rule(tmp_path, edit, match):
    with pytest.raises(ModelError, match=match):
        pumasim.robot(str(_write(tmp_path, edit)))


def test_a_model_file_without_variants_moves_every_joint_in_position_and_quaternion(tmp_path):
    """The documented default: no [variants.*] table gives one variant that moves every
    joint with x = (position, quaternion). It was refused ("position_quaternion needs the
    three axes", naming a table the file does not have); Model.from_dh without opspace= too."""
    import re
    base = (res.files("pumasim.data") / "rrr.toml").read_text()
    text = re.sub(r"(?ms)^\[variants\.rrr\]$.*?(?=^\[|\Z)", "", base)
    assert "[variants" not in text
    p = tmp_path / "novar.toml"
    p.write_text(text)
    r, ref = pumasim.robot(str(p)), pumasim.robot("rrr")
    assert r.dof == 3 and list(r.x_names) == ["x", "y", "z", "qw", "qx", "qy", "qz"]
    q = np.array([0.3, -0.2, 0.5])
    T = ref.fk(q)
    np.testing.assert_allclose(r.x(q)[:3], T[:3, 3], atol=1e-15)     # the same chain
    m = pumasim.model.Model.from_dh([{"alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 1,
                                      "com": [0.1, 0, 0], "inertia": [0.01, 0.01, 0.01]}])
    assert pumasim.robot(m).m == 7


@pytest.mark.parametrize("link, kw, why", [
    (dict(q_max=20), {}, r"link 1.q_max: setting qmax must be in \[-12.5664, 12.5664\] rad"),
    (dict(dq_max=200), {}, r"link 1.dq_max: setting dqmax must be in \[1e-09, 100\] rad/s"),
    (dict(viscous=1e5), {}, r"link 1.viscous: setting viscous must be in \[0, 10000\]"),
    ({}, dict(limits={"sbound": 5}), r"limits.sbound: setting sbound must be in \(0, 1\]"),
    ({}, dict(name="a\nb"), r"field 'name' must be a non-empty line of text, got 'a\\nb'"),
])
def test_a_model_holds_only_values_its_simulator_accepts(link, kw, why):
    """q_max = 20 built a Robot whose every Simulator failed ("setting qmax must be in
    [-12.57, 12.57]", a setting the user never set); a name with a newline gave recordings
    that saved and never loaded. The model refuses them, with the setting's range."""
    from pumasim.model import Model
    base = dict(alpha=0, a=0, d=0, theta=0, mass=1, com=[0.1, 0, 0], inertia=[0.01] * 3)
    with pytest.raises(ModelError, match=why):
        Model.from_dh([{**base, **link}], **kw)
    pumasim.Simulator(pumasim.robot(Model.from_dh([base])))     # (the defaults: accepted)


def test_x_names_that_would_split_a_recordings_header_are_refused(tmp_path):
    p = _write(tmp_path, lambda s: s.replace('x_names = ["x", "y", "alpha"]',
                                             'x_names = ["x", "y,z", "alpha"]'))
    assert 'x_names = ["x", "y,z", "alpha"]' in p.read_text()
    with pytest.raises(ModelError, match="without ',' or ';'"):
        pumasim.robot(str(p))


def test_a_copy_of_the_rrr_file_shipped_before_still_loads(tmp_path):
    """rrr.toml had a top-level note L = [L1, L2, L3]; users' copies of it must load."""
    p = _write(tmp_path, lambda s: "L = [0.4115, 0.4331, 0.055]\n" + s)
    np.testing.assert_allclose(pumasim.robot(str(p)).x(np.zeros(3)),
                               pumasim.robot("rrr").x(np.zeros(3)))
