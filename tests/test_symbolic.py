"""pumasim.symbolic: every derived expression equals the numeric model; check() flags the
seed report's wrong transforms and names the slip."""
import numpy as np
import pytest
import sympy as sp

import pumasim
from pumasim import symbolic as S

# The seed report's matrices, written from its text (Assignment 2, section 1.1 - 1.3).
SEED = {
    "T01": "[[c1, s1, 0, 0], [s1, -c1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]",
    "T12": "[[s2, c2, 0, L1], [-c2, s2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "T23": "[[c3, -s3, 0, L2], [s3, -c3, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "T3E": "[[1, 0, 0, L3], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "T_0E": "[[s123, c123, 0, s123*L3 + s12*L2 + c1*L1],"
            " [c123, -s123, 0, c123*L3 + c12*L2 - s1*L1], [0, 0, -1, 0], [0, 0, 0, 1]]",
    "F": "[s123*L3 + s12*L2 + c1*L1, c123*L3 + c12*L2 - s1*L1, q1 + q2 + q3]",
    "J": "[[c123*L3 + c12*L2 - s1*L1, c123*L3 + c12*L2, c123*L3],"
         " [-s123*L3 - s12*L2 - c1*L1, -s123*L3 - s12*L2, -s123*L3], [1, 1, 1]]",
}


def _close(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.all(np.abs(a - b) <= 1e-12 * np.maximum(1.0, np.abs(b))), np.abs(a - b).max()


def _compare(name, simplify, keys, rng, k=4):
    d = S.derive(name, simplify=simplify)
    r = pumasim.robot(name)
    quat = r.model.opspace == "position_quaternion"
    for _ in range(k):
        q = rng.uniform(-np.pi, np.pi, r.dof)
        dq = rng.uniform(-2, 2, r.dof)
        ref = {"T_0E": r.fk(q), "J_geometric": r.jacobian_geometric(q),
               "F": r.x(q)[:3] if quat else r.x(q),
               "J": r.task_jacobian(q) if quat else r.jacobian(q)}
        if d.planar:
            ref.update(M=r.mass_matrix(q), G=r.gravity(q), B=r.bias(q, dq))
        T = np.eye(4)
        for j, name_j in enumerate(d.T_names):
            T = T @ d.numeric(name_j)(q)
            # the product of the adjacent transforms up to joint j is joint j's frame
            _close(T, r.joint_frames(q)[j])
        for key in keys:
            val = d.numeric(key)(q, dq) if key in ("C", "B") else d.numeric(key)(q)
            if key == "C":
                _close(val @ dq, r.bias(q, dq))
                _close(val, r.coriolis_matrix(q, dq, form="christoffel"))
            else:
                _close(val, ref[key])


@pytest.mark.parametrize("name", ["rrr", "puma3", "puma1"])
def test_planar_derivation_equals_numeric_model(name, rng):
    _compare(name, True, ["T_0E", "F", "J", "J_geometric", "M", "G", "C", "B"], rng)


@pytest.mark.parametrize("name", ["puma4", "puma560"])
def test_spatial_kinematics_equal_numeric_model(name, rng):
    # unsimplified (simplifying the 6-joint products takes ~15 s); the same values
    d = S.derive(name, simplify=False)
    assert not d.planar
    with pytest.raises(ValueError, match="planar"):
        d.M
    _compare(name, False, ["T_0E", "F", "J", "J_geometric"], rng, k=3)


def test_coriolis_matrix_is_the_christoffel_one(rng):
    """dM/dt - 2C is skew-symmetric (checked by a central difference of M along dq)."""
    d = S.derive("rrr")
    Mf, Cf = d.numeric("M"), d.numeric("C")
    for _ in range(3):
        q, dq = rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3)
        h = 1e-6
        dM = (Mf(q + h * dq) - Mf(q - h * dq)) / (2 * h)
        N = dM - 2 * Cf(q, dq)
        assert np.abs(N + N.T).max() < 1e-6


def test_rrr_forms_and_parameters():
    d = S.derive("rrr")
    q1, q2, q3 = d.q
    L1, L2, L3 = sp.symbols("L1 L2 L3", real=True)
    x = L1 * sp.cos(q1) + L2 * sp.sin(q1 + q2) + L3 * sp.sin(q1 + q2 + q3)
    assert sp.simplify(d.F[0] - x) == 0
    assert d.F[2] == q1 + q2 + q3
    # simplified as a student writes it: angle sums collapsed, no products of sines
    assert d.J[0, 2] == L3 * sp.cos(q1 + q2 + q3)
    assert d.params[L1] == 0.4115 and d.params[L2] == 0.4331 and d.params[L3] == 0.055
    assert d.J.subs(d.params).free_symbols <= set(d.q)
    assert d.M.subs(d.params).free_symbols <= set(d.q)
    assert d.C.subs(d.params).free_symbols <= set(d.q) | set(d.dq)
    names = {str(s) for s in d.params}
    assert {"m1", "r1", "I1", "Im1", "g"} <= names
    assert d.G[2] == -sp.Symbol("g", real=True) * sp.Symbol("m3", real=True) * \
        sp.Symbol("r3", real=True) * sp.sin(q1 + q2 + q3)
    assert d.T_names == ["T01", "T12", "T23", "T3E"]
    assert d["t_0e"] is d.T_0E and d["T_12"] is d.T[1]


def test_printing():
    d = S.derive("rrr")
    assert "L₁⋅cos(q₁)" in d.pretty("F")
    tex = d.latex("T,J")
    assert tex.count("\n") == 4 and "{}^{0}T_{1}" in tex and r"\sin" in tex
    ml = d.mathml("J")
    assert ml.startswith("<math") and "<mi>J</mi>" in ml and "cos" in ml
    with pytest.raises(ValueError, match="accepted"):
        d["K"]


def test_seed_transforms_flagged_and_its_T0E_passes():
    """The seed report: T01 and T23 are wrong (a sign each), T12, T3E, T_E^0, F, J right."""
    res = {k: S.check("rrr", k, v) for k, v in SEED.items()}
    assert {k for k, r in res.items() if not r.ok} == {"T01", "T23"}
    t01 = res["T01"]
    assert [(df.row, df.col) for df in t01.differences] == [(1, 2), (2, 1)]
    assert t01.hint.startswith("sign")
    df = t01.differences[0]
    assert df.expected == -sp.sin(S.derive("rrr").q[0]) and df.given == sp.sin(
        S.derive("rrr").q[0])
    assert abs(df.expected_value + df.given_value) < 1e-12 and abs(df.given_value) > 1e-3
    assert set(df.at) == {"q1", "q2", "q3"}
    t23 = res["T23"]
    assert [(df.row, df.col) for df in t23.differences] == [(2, 2)]
    assert "sign" in t23.hint and "(2, 2)" in t23.hint
    assert "entry (2, 2): expected cos(q3), given -cos(q3)" in str(t23)
    assert str(res["T_0E"]) == "T_0E: correct"


def test_hints():
    c = S.check
    # sin and cos swapped in x
    r = c("rrr", "F", "[c123*L3 + c12*L2 + s1*L1, c123*L3 + c12*L2 - s1*L1, q1 + q2 + q3]")
    assert not r.ok and r.hint.startswith("sin and cos swapped")
    # the DH offset of joint 2 (-pi/2) forgotten
    r = c("rrr", "T12", "[[c2, -s2, 0, L1], [s2, c2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]")
    assert r.hint.startswith("missing joint offset") and "-pi/2" in r.hint
    # T32 given for T23
    r = c("rrr", "T23", "[[c3, s3, 0, -L2*c3], [-s3, c3, 0, L2*s3], [0, 0, 1, 0], [0, 0, 0, 1]]")
    assert r.hint.startswith("transposed frames") and "T_32" in r.hint
    # T01 without the base rotation of the rrr model
    r = c("rrr", "T01", "[[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]")
    assert r.hint.startswith("missing base transform")
    # J transposed
    r = c("rrr", "J", sp.Matrix(sp.sympify(SEED["J"], locals=S._locals(S.derive("rrr")) | {
        f"{f}{k}": getattr(sp, "cos" if f == "c" else "sin")(
            sum(S.derive("rrr").q[int(i) - 1] for i in k)) for f in "cs"
        for k in ("1", "12", "123")})).T)
    assert r.hint.startswith("transposed")
    d = S.derive("rrr")
    # G with the wrong sign, M without the motor inertia
    r = c("rrr", "G", -d.G)
    assert r.hint.startswith("sign: this is the torque gravity exerts")
    r = c("rrr", "M", d.M - sp.diag(*sp.symbols("Im1 Im2 Im3", real=True)))
    assert r.hint.startswith("motor inertia left out")
    assert c("rrr", "C", d.C).ok and c("rrr", "M", d.M).ok


def test_answers_in_other_forms():
    d = S.derive("rrr")
    # the student's own symbols (no assumptions) and numbers for the lengths
    q1, q2, q3 = sp.symbols("q1 q2 q3")
    F = [0.4115 * sp.cos(q1) + 0.4331 * sp.sin(q1 + q2) + 0.055 * sp.sin(q1 + q2 + q3),
         -0.4115 * sp.sin(q1) + 0.4331 * sp.cos(q1 + q2) + 0.055 * sp.cos(q1 + q2 + q3),
         q1 + q2 + q3]
    assert S.check("rrr", "F", F).ok
    assert S.check("rrr", "F", sp.Matrix([F])).ok          # a row is read as the column
    assert S.check("rrr", "T3E", np.array([[1, 0, 0, 0.055], [0, 1, 0, 0], [0, 0, 1, 0],
                                           [0, 0, 0, 1]])).ok
    assert S.check("rrr", "F", d.F.subs(d.params)).ok
    r = S.check("rrr", "J", "[[1, 2], [3, 4]]")
    assert not r.ok and "shape 2x2, expected 3x3" in r.message
    with pytest.raises(ValueError, match="unknown symbol 'L4'.*L1, L2, L3"):
        S.check("rrr", "F", "[L4, 0, 0]")
    with pytest.raises(ValueError, match="cannot read"):
        S.check("rrr", "F", "[[1, 2")
    with pytest.raises(ValueError, match="planar"):
        S.check("puma560", "M", "[[0]]")


def test_puma3_check_uses_its_dh_names():
    d = S.derive("puma3")
    assert {"a2", "d4", "a3", "d2", "d3"} <= {str(s) for s in d.params}
    r = S.check("puma3", "F", d.F)
    assert r.ok


def test_check_command_reads_an_answer_with_numbers(tmp_path, capsys, monkeypatch):
    """`pumasim check`: an argument is a file only if it names one (or looks like a file
    name: answer.txt); a matrix with numbers in it ('0.4115*c1', which it took for a file
    name: 'no answer file', exit 2) is the answer, as for symbolic.check."""
    from pumasim.cli import main
    monkeypatch.chdir(tmp_path)
    F = "[[0.4115*c1 + 0.4331*s12 + 0.055*s123], [-0.4115*s1 + 0.4331*c12 + 0.055*c123], " \
        "[q1 + q2 + q3]]"
    assert S.check("rrr", "F", F).ok
    assert main(["check", "rrr", "F", F]) == 0
    J = SEED["J"]
    for short, long in [("L1", "0.4115"), ("L2", "0.4331"), ("L3", "0.055"),
                        ("c123", "cos(q_1 + q_2 + q_3)"), ("s123", "sin(q_1 + q_2 + q_3)"),
                        ("c12", "cos(q_1 + q_2)"), ("s12", "sin(q_1 + q_2)")]:
        J = J.replace(short, long)
    assert len(J) > 255 and main(["check", "rrr", "J", J]) == 0     # (no 'name too long')
    capsys.readouterr()
    assert main(["check", "rrr", "F", "answer.txt"]) == 2
    assert "no answer file 'answer.txt'" in capsys.readouterr().err
    (tmp_path / "my.answer").write_text(F)                 # a file by any name is read
    assert main(["check", "rrr", "F", "my.answer"]) == 0



def test_numeric_gives_the_robot_s_shapes_and_takes_a_batch():
    """numeric("G")(q) was (3, 1) where robot.gravity(q) is (3,), so their difference
    broadcast to a 3x3 array (a bogus 40.6 "error"); a batch of q was a raw "takes 3
    positional arguments but 5 were given" (helper-36). Columns come as vectors, a batch
    (..., n) gives (..., shape), and a wrong q says what it must be."""
    d = S.derive("rrr")
    r = pumasim.robot("rrr")
    rng = np.random.default_rng(5)
    Q, DQ = rng.uniform(-2, 2, (5, 3)), rng.uniform(-2, 2, (5, 3))
    G, F, M, B = (d.numeric(k) for k in ("G", "F", "M", "B"))
    assert G(Q[0]).shape == (3,) and F(Q[0]).shape == (3,) and M(Q[0]).shape == (3, 3)
    np.testing.assert_allclose(G(Q[0]) - r.gravity(Q[0]), 0, atol=1e-12)
    np.testing.assert_allclose(G(Q), r.gravity(Q), atol=1e-12)
    np.testing.assert_allclose(M(Q.reshape(5, 1, 3)), r.mass_matrix(Q)[:, None], atol=1e-12)
    np.testing.assert_allclose(B(Q, DQ), r.bias(Q, DQ), atol=1e-10)
    with pytest.raises(ValueError, match=r"numeric\('G'\): q must have shape \(\.\.\., 3\) "
                                         r"\(one value a joint\), got shape \(5,\)"):
        G(np.zeros(5))
    with pytest.raises(ValueError, match="a function of q and dq: give both"):
        B(Q[0])
    assert G(np.zeros((0, 3))).shape == (0, 3) and M(np.zeros((0, 3))).shape == (0, 3, 3)
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 3\)"):
        G(0.5)
    with pytest.raises(ValueError, match="q and dq must have the same shape"):
        B(Q[0], DQ[:2])
