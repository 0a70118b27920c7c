"""The files in examples/ keep working."""
import subprocess
import sys
from pathlib import Path

import numpy as np

import pumasim
from pumasim.recording import load_recording
from pumasim.sim import proj1_goal

EX = Path(__file__).resolve().parents[1] / "examples"


def test_example_laws_match_the_builtin_and_add_a_mode():
    sim = pumasim.Simulator("puma3")
    loaded = sim.load_controller(EX / "my_laws.py")
    assert "proj2" in loaded and "wiggle" in loaded
    ref = pumasim.Simulator("puma3")
    for s in (sim, ref):
        s.reset(proj1_goal(s.robot))
        s.set_mode("proj2")
    a, b = sim.run(2.0), ref.run(2.0)
    np.testing.assert_allclose(a.q, b.q, atol=1e-12)       # the Python law == the built-in
    # proj2 runs compiled; wiggle keeps its data in a dict, so it runs in Python (said once)
    assert "proj2" in sim.compiled_laws and "wiggle" not in sim.compiled_laws
    assert [m for _, m in sim.events] == [m for _, m in sim.events if "runs in Python" in m]
    n_events = len(sim.events)
    sim.set_mode("wiggle")
    rec = sim.run(2.0)
    assert len(sim.events) == n_events
    swing = rec.q[:, 0] - rec.q[0, 0]
    assert 0.1 < swing.max() < 0.3 and -0.3 < swing.min() < -0.1


def test_course_command_file(tmp_path):
    text = (EX / "course.txt").read_text()
    p = subprocess.run([sys.executable, "-m", "pumasim.cli", "shell"], input=text,
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "error" not in p.stdout, p.stdout
    assert "gathered 2500 ticks to proj2.csv" in p.stdout
    rec = load_recording(tmp_path / "proj2.csv")
    err = np.linalg.norm(rec.x[:, :2] - rec.xd[:, :2], axis=1)
    assert err[rec.t - rec.t[0] > 1.0].max() < 0.03            # tracks the circle
    assert (tmp_path / "proj2.png").read_bytes()[:4] == b"\x89PNG"
