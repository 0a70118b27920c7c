"""Assignment 2, walked through with pumasim's teaching tools: derive the planar arm's
kinematics, check answers (the seed report's among them), find the singularities, simulate
the course's tasks with your own laws, and grade them.

Run from the repository root:  python examples/assignment2.py
"""
import math
from pathlib import Path

import numpy as np
import sympy as sp

import pumasim
from pumasim import grade, symbolic

HERE = Path(__file__).resolve().parent

# -- A1 to A3: frames, F(q) and J(q) of the course's rrr arm -----------------------------------
d = symbolic.derive("rrr")
print("DH rows (alpha_{i-1}, a_{i-1}, d_i, theta_i):")
for i, row in enumerate(d.dh, start=1):
    print(f"  {i if i <= d.n else 'E'}: {row}")
print(d.pretty("T_0E,F,J"))
print("parameters:", {str(k): v for k, v in d.params.items() if str(k).startswith("L")})

# -- check answers: the seed report's transforms, and a J written by hand ----------------------
seed = {
    "T01": "[[c1, s1, 0, 0], [s1, -c1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]",
    "T23": "[[c3, -s3, 0, L2], [s3, -c3, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "T_0E": "[[s123, c123, 0, s123*L3 + s12*L2 + c1*L1],"
            " [c123, -s123, 0, c123*L3 + c12*L2 - s1*L1], [0, 0, -1, 0], [0, 0, 0, 1]]",
}
verdicts = {}
for what, answer in seed.items():
    res = symbolic.check("rrr", what, answer)
    verdicts[what] = res.ok
    print(res)
assert verdicts == {"T01": False, "T23": False, "T_0E": True}

mine = ("[[-L1*s1 + L2*c12 + L3*c123, L2*c12 + L3*c123, L3*c123],"
        " [-L1*c1 - L2*s12 - L3*s123, -L2*s12 - L3*s123, -L3*s123], [1, 1, 1]]")
assert symbolic.check("rrr", "J", mine).ok

# -- A4: singularities: det J = L1 L2 cos(q2) (the wrist does not matter) -------------------
det = sp.factor(sp.trigsimp(d.J.det()))
print("det J =", det)
q1, q2, q3 = d.q
assert sp.simplify(det - d.J.det()) == 0
detf = sp.lambdify(d.q, det.subs(d.params))
configs = {"q1": (0, 0, -math.pi / 2), "q2": (-math.pi / 2, math.pi / 2, 0.1),
           "q3": (-math.pi / 2, -math.pi / 2, 0)}
for name, q in configs.items():
    dv = detf(*q)
    print(f"{name} = {q}: det J = {dv:.3g} -> {'singular' if abs(dv) < 1e-9 else 'regular'}")
singular = {n for n, q in configs.items() if abs(detf(*q)) < 1e-9}
assert singular == {"q2", "q3"}        # q2 = +pi/2 and q2 = -pi/2: arm stretched or folded

# -- C: simulate proj1 then proj2 with your laws (examples/assignment2_laws.py) ---------------
laws = HERE / "assignment2_laws.py"
sim = pumasim.Simulator("puma3")           # friction and torque limits on, as in the course
sim.load_controller(laws)
sim.set_mode("proj1")
sim.run(3.0)
print("after proj1: tip at", np.round(sim.x, 4))
sim.set_mode("proj2")
rec = sim.run(6.0)
err = np.linalg.norm(rec.x[500:, :2] - rec.xd[500:, :2], axis=1)
print(f"proj2: max tracking error after 1 s {1000 * err.max():.1f} mm")
assert not [m for _, m in sim.events if "user law" in m]     # no law failed

# -- grade them on the course's criteria ---------------------------------------------------------
g = grade.grade_file(laws)
print(grade.table(g))
assert g.passed and g.score == g.max_score
