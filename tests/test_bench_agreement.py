"""The benchmark's agreement column, asserted: every case of benchmarks/ run in a tiny
configuration (a few configurations, a short closed loop, a couple of sweep runs), and every
installed peer within 1e-9 of pumasim on every case that claims agreement; a case that does
not check must say why, and a case that compares different algorithms claims no speed-up.
No timing is asserted."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if not (ROOT / "benchmarks" / "peers.py").exists():            # pragma: no cover
    pytest.skip("the benchmarks live in the source tree", allow_module_level=True)
sys.path.insert(0, str(ROOT))
bench = pytest.importorskip("benchmarks.__main__")

MODULES = {"pinocchio": "pinocchio", "mujoco": "mujoco", "rtb": "roboticstoolbox",
           "mr": "modern_robotics"}
GROUPS = ("single", "batch", "proj3", "sweep", "friction", "trajectory")
# the groups in which every installed peer must be timed and checked
ALL_PEERS = ("single", "batch", "proj3", "sweep")


@pytest.fixture(scope="module")
def rows():
    B = bench.Bench("tiny")
    bench.run_groups(B, groups=GROUPS)
    return B.rows


def test_every_case_checks_or_says_why(rows):
    assert {r["group"] for r in rows} == set(GROUPS)
    for r in rows:
        if r["peers_s"]:
            assert ("agreement" in r) != ("no_agreement" in r), r["case"]
        if "agreement" in r:
            assert set(r["agreement"]) == set(r["peers_s"]), r["case"]
            assert r["agreement_on"], r["case"]
        else:
            assert r["no_agreement"].strip(), r["case"]
        if not r["comparable"]:                 # different algorithms: no speed-up claimed
            assert "speedup_vs_fastest" not in r and "fastest_peer" not in r, r["case"]
            assert "different algorithm" in r["note"], r["case"]
        if r["pumasim_threads"] > 1:            # the table shows pumasim on one thread too
            assert "pumasim_1thread_s" in r, r["case"]


@pytest.mark.parametrize("peer", list(MODULES))
def test_peer_agrees_with_pumasim(peer, rows):
    pytest.importorskip(MODULES[peer])
    checked = 0
    for r in rows:
        if r["group"] in ALL_PEERS:
            assert peer in r["peers_s"], f"{peer} not run in {r['case']}"
        if peer in r.get("agreement", {}):
            d = r["agreement"][peer]
            assert d <= bench.TOL, f"{r['case']}: {peer} differs from pumasim by {d:.3g}"
            checked += 1
    assert checked >= 27


def test_the_loop_check_sees_a_changed_law():
    """The closed-loop comparison is not vacuous: the same loop with kp 0.1 % off is far
    outside the tolerance."""
    import numpy as np
    import pumasim
    from pumasim.sim import course_circle, proj1_goal
    pytest.importorskip("pinocchio")
    r = pumasim.robot("puma3")
    pin = bench.peer_mod.Pinocchio(r)
    q0 = proj1_goal(r)
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False)
    kp, kv = (np.array(g, float) for g in sim.gains["proj3"])
    xd, dxd, _ = course_circle("proj3").sample(0.002 * np.arange(100))
    ref = bench._pumasim_after(sim, q0, "proj3", 100)
    same, _ = pin.loop(q0, 0.002, 100, bench.course_law(xd, dxd, kp, kv))
    off, _ = pin.loop(q0, 0.002, 100, bench.course_law(xd, dxd, kp * 1.001, kv))
    assert bench._maxdiff(same, ref) <= bench.TOL
    assert bench._maxdiff(off, ref) > 100 * bench.TOL


def test_markdown_renders(rows):
    doc = {"machine": {"cores": 2}, "quick": True, "total_s": 1.0, "rows": rows}
    md = bench.markdown(doc)
    assert md.count("\n| ") >= 2 * len([r for r in rows if r["peers_s"]])
    assert "not comparable" in md
