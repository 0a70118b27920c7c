"""pumasim grade: the course's tasks with a student's laws, checked against the criteria."""
import json
import math
import time
from pathlib import Path

import pytest

from pumasim import grade as gr
from pumasim.cli import main

ROOT = Path(__file__).resolve().parents[1]

CORRECT = '''
import numpy as np

def proj1(state):
    return -state.kp * (state.q - state.qd) - state.kv * (state.dq - state.dqd) + state.G

def proj2(state):
    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd)
    return state.J.T @ F + state.G

proj3 = proj2
'''

RAISING = '''
import numpy as np

def proj1(state):
    return np.full(3, np.nan)

def proj2(state):
    if state.t > 0.5:
        raise ZeroDivisionError("the student's bug")
    return state.G

def proj3(state):
    return state.G[:2]
'''

BADLY_TUNED = '''
def proj2(state):     # kp / 10, kv * 0.3: lags the circle by centimetres
    F = -0.1 * state.kp * (state.x - state.xd) - 0.3 * state.kv * (state.dx - state.dxd)
    return state.J.T @ F + state.G
'''


@pytest.fixture(scope="module")
def builtin():
    return gr.grade_file(None)


def test_builtin_laws_pass_every_criterion(builtin):
    assert builtin.passed and builtin.score == builtin.max_score == 16
    v = {(r.task, r.measure): r.value for t in builtin.tasks for r in t.rows}
    # the course's numbers behind the default thresholds (docs/teaching.md)
    assert v["proj1", "final_position_error"] < 0.002
    assert 1.6 < v["proj1", "settle_time"] < 1.8           # the spline lasts 1.78 s
    assert 0.012 < v["proj2", "max_position_error"] < 0.02
    assert abs(v["proj3", "turns"] - 3) < 0.002
    assert abs(v["proj3", "fitted_tf"] - 20) < 0.1 and abs(v["proj3", "fitted_tb"] - 5) < 0.1
    text = gr.table(builtin)
    assert "proj2  max position error" in text and text.endswith("score 16 / 16: PASS")


def test_example_laws_pass():
    g = gr.grade_file(ROOT / "examples" / "my_laws.py")
    assert g.passed
    st = {t.task: t.status for t in g.tasks}
    assert st == {"proj1": "missing", "proj2": "ok", "proj3": "missing"}
    # asked for explicitly, a task the file does not define fails
    g = gr.grade_file(ROOT / "examples" / "my_laws.py", tasks=["proj2", "proj3"])
    assert not g.passed and g.tasks[1].reason == "no proj3 law in the file"


def test_a_folder_of_submissions_in_parallel(tmp_path, capsys):
    sub = tmp_path / "submissions"
    sub.mkdir()
    for name, text in (("alice.py", CORRECT), ("bob.py", RAISING), ("carol.py", BADLY_TUNED)):
        (sub / name).write_text(text)
    files = sorted(str(p) for p in sub.glob("*.py"))
    rc = main(["grade", *files, "--jobs", "2", "--json", str(tmp_path / "all.json")])
    out = capsys.readouterr().out
    assert rc == 1
    lines = {ln.split()[0]: ln for ln in out.splitlines() if ln.split() and
             ln.split()[0] in ("alice.py", "bob.py", "carol.py") and "  " in ln}
    assert lines["alice.py"].split()[1:4] == ["pass", "pass", "pass"]
    assert lines["alice.py"].endswith("PASS")
    assert lines["bob.py"].split()[1:4] == ["FAIL", "FAIL", "FAIL"]
    assert lines["carol.py"].split()[1:4] == ["-", "FAIL", "-"]
    assert "bob.py: proj1: user law proj1" in out and "ZeroDivisionError: the student's bug" \
        in out and "returned shape (2,), expected (3,)" in out
    res = json.loads((tmp_path / "all.json").read_text())
    assert [Path(d["submission"]).name for d in res] == ["alice.py", "bob.py", "carol.py"]
    carol = {r["measure"]: r for r in res[2]["tasks"][1]["rows"]}
    assert carol["max_position_error"]["value"] > 0.05 and not carol["max_position_error"][
        "passed"]
    assert carol["max_torque_ratio"]["passed"]


def test_notebook_submission(tmp_path):
    cells = [
        {"cell_type": "markdown", "source": ["# my proj2\n"]},
        {"cell_type": "code", "source": ["%matplotlib inline\n", "import numpy as np\n",
                                         "import matplotlib.pyplot as plt\n", "!ls\n"]},
        {"cell_type": "code", "source": CORRECT},
        {"cell_type": "code", "source": ["plt.plot([1, 2], [3, 4]); plt.show()\n",
                                         "display('hello')\n",
                                         "get_ipython().run_line_magic('time', '1')\n"]},
    ]
    nb = tmp_path / "student.ipynb"
    nb.write_text(json.dumps({"cells": cells, "nbformat": 4, "nbformat_minor": 5,
                              "metadata": {}}))
    g = gr.grade_file(nb, tasks=["proj2"])
    assert g.passed, gr.table(g)


def test_outputs_json_html_gradescope(tmp_path, capsys):
    law = tmp_path / "laws.py"
    law.write_text(BADLY_TUNED)
    gs, js, hd = tmp_path / "results.json", tmp_path / "g.json", tmp_path / "html"
    rc = main(["grade", str(law), "--task", "proj2", "--gradescope", str(gs), "--json", str(js),
               "--html", str(hd)])
    assert rc == 1
    out = capsys.readouterr().out
    assert "proj2  max position error" in out and "FAIL" in out
    r = json.loads(gs.read_text())
    assert set(r) >= {"score", "tests"} and r["score"] == 1.0
    assert {t["name"] for t in r["tests"]} == {
        "proj2: max position error", "proj2: RMS position error", "proj2: max alpha error",
        "proj2: torques within limits"}
    assert all(set(t) == {"name", "score", "max_score", "output"} for t in r["tests"])
    assert sum(t["max_score"] for t in r["tests"]) == 6
    d = json.loads(js.read_text())
    assert d["passed"] is False and d["tasks"][0]["task"] == "proj2"
    page = (hd / "index.html").read_text()
    assert "proj2.png" in page and (hd / "proj2.png").stat().st_size > 10000
    assert main(["grade", "--builtin", "--task", "proj1"]) == 0


def test_criteria_file(tmp_path, builtin):
    text = (ROOT / "src/pumasim/data/grading/criteria.toml").read_text()
    tight = tmp_path / "tight.toml"
    tight.write_text(text.replace('measure = "max_position_error"\nmax = 0.025',
                                  'measure = "max_position_error"\nmax = 0.01'))
    g = gr.grade_file(None, tight, tasks=["proj2"])
    row = next(r for r in g.tasks[0].rows if r.measure == "max_position_error")
    assert not row.passed and row.bound == "<= 0.01 m" and not g.passed
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('measure = "turns"', 'measure = "laps"'))
    with pytest.raises(gr.CriteriaError, match=r"proj3\.criterion 1\.measure: must be one of"):
        gr.load_criteria(bad)
    bad.write_text(text.replace("target = 3.0\ntol = 0.01", "target = 3.0"))
    with pytest.raises(gr.CriteriaError, match=r"a target needs a tol"):
        gr.load_criteria(bad)
    assert gr.load_criteria()["tasks"] == ["proj1", "proj2", "proj3"]


def test_broken_submissions(tmp_path):
    p = tmp_path / "syntax.py"
    p.write_text("def proj2(state):\n    return state.G +\n")
    g = gr.grade_file(p)
    assert not g.passed and "failed to import" in g.error
    assert all(t.status == "failed" for t in g.tasks)
    p = tmp_path / "none.py"
    p.write_text("def helper(state):\n    return 0\n")
    g = gr.grade_file(p)
    assert not g.passed and "defines none of" in g.error
    g = gr.grade_file(tmp_path / "missing.py")
    assert not g.passed and "no submission file" in g.error
    assert all(math.isnan(r.value) for t in g.tasks for r in t.rows)


def test_derive_and_check_commands(tmp_path, capsys):
    assert main(["derive", "rrr", "--what", "F", "--latex"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("F = ") and r"L_{1} \cos{\left(q_{1} \right)}" in out
    assert main(["derive", "rrr", "--what", "G", "--params"]) == 0
    out = capsys.readouterr().out
    assert "g = 9.81" in out and "m₃" in out
    ans = tmp_path / "T23.txt"
    ans.write_text("[[c3, -s3, 0, L2], [s3, -c3, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]")
    assert main(["check", "rrr", "T23", str(ans)]) == 1
    out = capsys.readouterr().out
    assert "entry (2, 2): expected cos(q3), given -cos(q3)" in out and "hint: sign" in out
    assert main(["check", "rrr", "T3E", "[[1, 0, 0, L3], [0, 1, 0, 0], [0, 0, 1, 0], "
                                       "[0, 0, 0, 1]]"]) == 0
    assert main(["check", "rrr", "K", str(ans)]) == 2


def test_assignment2_walkthrough_runs(tmp_path):
    """examples/assignment2.py: derive, check, simulate, grade (it asserts its own results)."""
    import subprocess
    import sys
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "assignment2.py")],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path,
                       env={**__import__("os").environ, "MPLBACKEND": "Agg"})
    assert p.returncode == 0, p.stderr
    assert "det J = L1*L2*cos(q2)" in p.stdout
    assert "T01: 2 entries differ" in p.stdout and "T_0E: correct" in p.stdout
    assert p.stdout.rstrip().endswith("score 16 / 16: PASS")


def test_one_submission_with_a_timeout_is_graded_apart_and_a_hang_still_scores(tmp_path,
                                                                                capsys):
    """An autograder runs `pumasim grade FILE --gradescope results.json`: with --timeout, a
    law that never returns is stopped and scored 0 with the reason, and results.json is
    written (in-process, the grader hung with it). A good law grades the same apart."""
    hang = tmp_path / "hang.py"
    hang.write_text("def proj2(s):\n    while True:\n        pass\n    return s.G\n")
    gs = tmp_path / "results.json"
    t0 = time.monotonic()
    rc = main(["grade", str(hang), "--task", "proj2", "--timeout", "20", "--gradescope",
               str(gs)])
    assert rc == 1 and time.monotonic() - t0 < 60
    out = capsys.readouterr().out
    assert "timed out after 20 s" in out
    r = json.loads(gs.read_text())
    assert r["score"] == 0 and all("timed out" in t["output"] for t in r["tests"])
    good = tmp_path / "good.py"
    good.write_text(CORRECT)
    js = tmp_path / "g.json"
    assert main(["grade", str(good), "--task", "proj2", "--timeout", "120", "--json",
                 str(js)]) == 0
    assert json.loads(js.read_text())["passed"] is True
    capsys.readouterr()
    assert main(["grade", str(good), "--timeout", "0"]) == 2
    assert "--timeout must be a number of seconds > 0, got 0" in capsys.readouterr().err
    assert main(["grade", "--builtin", "--timeout", "60"]) == 2
    assert "--timeout is for submission files" in capsys.readouterr().err
