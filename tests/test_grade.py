"""pumasim grade: the course's tasks with a student's laws, checked against the criteria."""
import json
import math
import os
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

# proj1 and proj3 as CORRECT's; proj2 never returns
HANGS_IN_PROJ2 = '''
import os
import signal

import numpy as np

def proj1(state):
    return -state.kp * (state.q - state.qd) - state.kv * (state.dq - state.dqd) + state.G

def proj2(state):
    while True:
        pass
    return state.G

def proj3(state):
    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd)
    return state.J.T @ F + state.G
'''

STILL = """
def proj1(state):
    return state.G          # holds the arm where it is

proj2 = proj3 = proj1
"""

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


def test_example_laws_pass_their_task_and_pass_means_the_pass_mark(tmp_path):
    """my_laws.py defines proj2 alone: graded on proj2 it passes. On all three tasks it has 6
    of the 16 points: no PASS at the default pass mark, full marks (it said PASS), unless the
    criteria file states a lower one."""
    laws = ROOT / "examples" / "my_laws.py"
    assert gr.grade_file(laws, tasks=["proj2"]).passed
    g = gr.grade_file(laws, keep_recordings=True)
    st = {t.task: t.status for t in g.tasks}
    assert st == {"proj1": "missing", "proj2": "ok", "proj3": "missing"}
    assert not g.passed and gr.table(g).endswith("score 6 / 16: FAIL (pass mark 16)")
    assert gr.gradescope(g)["output"].endswith("score 6 / 16: FAIL (pass mark 16)")
    text = (ROOT / "src/pumasim/data/grading/criteria.toml").read_text()
    lenient = tmp_path / "lenient.toml"
    lenient.write_text("pass_fraction = 0.375\n" + text)
    g6 = gr.grade_file(laws, lenient)
    assert g6.passed and gr.table(g6).endswith("score 6 / 16: PASS (pass mark 6)")
    # the HTML page says "not submitted" for the tasks the file does not define
    page = gr.write_html(g, tmp_path / "html").read_text()
    assert page.count("<td>not submitted</td>") == 9 and "- turns" not in page
    assert "<td>fail</td>" not in page and "proj2.png" in page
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
    # within the torque limit, but not counted: the tip did not track the circle
    assert not carol["max_torque_ratio"]["counted"] and carol["max_torque_ratio"]["note"] == \
        "the tip did not track the path (a position criterion missed by more than twice its bound)"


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
    assert set(r) >= {"score", "tests"} and r["score"] == 0
    torque = next(t for t in r["tests"] if t["name"] == "proj2: torques within limits")
    assert torque["output"].endswith("not counted: the tip did not track the path (a position criterion missed by more than twice its bound)")
    assert {t["name"] for t in r["tests"]} == {
        "proj2: max position error", "proj2: RMS position error", "proj2: max alpha error",
        "proj2: torques within limits"}
    assert all(set(t) == {"name", "score", "max_score", "output"} for t in r["tests"])
    assert sum(t["max_score"] for t in r["tests"]) == 6
    d = json.loads(js.read_text())
    assert d["passed"] is False and d["tasks"][0]["task"] == "proj2"
    page = (hd / "index.html").read_text()      # (graded in a worker process)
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


@pytest.mark.parametrize("old, new, message", [
    ("points = 2", "points = -2", r"proj1\.criterion 1\.points: must be a number of points > 0, "
                                  r"got -2"),
    ('robot = "puma3"', 'robot = "puma33"', r"robot: unknown robot 'puma33'; accepted: .*puma3"),
    ('robot = "puma3"', 'robot = "puma560"', r"robot: the tasks need a planar arm"),
    ('robot = "puma3"', 'robot = "rrr"', r"robot: 'rrr' cannot do the tasks: goal x = "
                                         r"\[0\.8, 0\.35, 0\.0\] is unreachable"),
    ("friction = true", "fricton = false", r"unknown key 'fricton' \(did you mean 'friction'\?\); "
                                           r"accepted: robot, friction, torque_limits"),
    ("friction = true", 'friction = "no"', r"friction: must be true or false, got 'no'"),
    ("skip = 1.0", "skp = 1.0", r"proj2: unknown key 'skp' \(did you mean 'skip'\?\)"),
    ("skip = 1.0", "skip = 6.0", r"proj2\.skip: must be a number of seconds in "
                                 r"\[0, duration = 6\)"),
    ('unit = "m"\npoints = 2', 'unit = "m"\npoint = 2', r"proj1\.criterion 1: unknown key 'point'"),
    ("tasks = [", "pass_fraction = 1.5\ntasks = [", r"pass_fraction: must be a fraction of the "
                                                   r"points in \(0, 1\], got 1\.5"),
    ("dt = 0.002", "dt = 0", r"dt: dt must be a servo period"),
    ("max = 0.025", "max = nan", r"proj2\.criterion 1\.max: must be a finite number, got nan"),
])
def test_the_criteria_file_is_checked_when_it_loads(tmp_path, old, new, message):
    """Every key and value: a bad one is refused when the file loads, naming it and what is
    accepted (not: 'points = -2' giving 'score 0 / 0: PASS', an unknown robot failing every
    student, a misspelt key ignored)."""
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "src/pumasim/data/grading/criteria.toml").read_text().replace(
        old, new, 1))
    with pytest.raises(gr.CriteriaError, match=message):
        gr.load_criteria(bad)


def test_a_bad_criteria_file_is_a_usage_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "src/pumasim/data/grading/criteria.toml").read_text().replace(
        'robot = "puma3"', 'robot = "puma33"'))
    assert main(["grade", "--builtin", "--criteria", str(bad)]) == 2
    assert "robot: unknown robot 'puma33'" in capsys.readouterr().err


def test_a_motionless_arm_earns_nothing(tmp_path):
    """Holding the arm still (or letting it fall) passes the alpha and torque criteria
    trivially: they count only when the task's position criteria pass (it scored 4 / 16)."""
    p = tmp_path / "still.py"
    p.write_text(STILL)
    g = gr.grade_file(p)
    assert g.score == 0 and not g.passed
    rows = {(r.task, r.measure): r for t in g.tasks for r in t.rows}
    for key in [("proj1", "final_alpha_error"), ("proj2", "max_alpha_error"),
                ("proj2", "max_torque_ratio"), ("proj3", "max_torque_ratio")]:
        r = rows[key]
        assert not r.counted and r.points == 0 and r.note == "the tip did not track the path (a position criterion missed by more than twice its bound)"
    assert rows["proj2", "max_alpha_error"].value == 0
    assert "max alpha error                     0 rad              <= 0.1 rad          not " \
           "counted: the tip did not track the path (a position criterion missed by more than twice its bound)" in gr.table(g)
    # proj3's profile is not fitted to an arm that did not move (it said tf 60 s, tb 30 s)
    for m in ("fitted_tf", "fitted_tb"):
        assert math.isnan(rows["proj3", m].value)
        assert rows["proj3", m].note.startswith("the tip did not go round the circle (0.00 turns")
    assert "FAIL: the tip did not go round the circle" in gr.table(g)
    p.write_text("import numpy as np\n\ndef proj2(state):\n    return np.zeros(3)\n")
    assert gr.grade_file(p, tasks=["proj2"]).score == 0          # the arm falls: it was 2 / 6
    # a task without a position criterion: its torque criterion counts
    only = tmp_path / "torque.toml"
    only.write_text('tasks = ["proj2"]\n[proj2]\nstart = "circle"\nduration = 1.0\nskip = 0.5\n'
                    '[[proj2.criterion]]\nmeasure = "max_torque_ratio"\nmax = 0.99\n')
    p.write_text(STILL)
    assert gr.grade_file(p, only).score == 1


def test_a_task_that_hangs_loses_its_own_points_only(tmp_path, capsys):
    """`pumasim grade sub.py --timeout T --gradescope gs.json`: a law that never returns
    fails its own task as timed out; the tasks before and after it (in a new process) are
    graded (it gave 0 / 16, every task 'timed out')."""
    sub = tmp_path / "sub.py"
    sub.write_text(HANGS_IN_PROJ2)
    gs = tmp_path / "gs.json"
    assert main(["grade", str(sub), "--timeout", "25", "--gradescope", str(gs)]) == 1
    out = capsys.readouterr().out
    assert "proj2: failed: timed out after 25 s" in out
    assert "score 10 / 16: FAIL" in out
    r = json.loads(gs.read_text())
    assert r["score"] == 10
    by_task = {}
    for t in r["tests"]:
        by_task.setdefault(t["name"].split(":")[0], []).append(t)
    assert all(t["score"] == t["max_score"] for t in by_task["proj1"] + by_task["proj3"])
    assert all(t["output"] == "failed: timed out after 25 s" for t in by_task["proj2"])


def test_a_law_that_ends_the_process_fails_its_task(tmp_path):
    """Graded without --timeout: a law calling os._exit(0) left no output, no Gradescope file
    and exit status 0 (an autograder's success). Now its task fails with the reason, as does
    one whose process is killed, and the others are graded."""
    import subprocess
    import sys
    sub = tmp_path / "sub.py"
    sub.write_text(HANGS_IN_PROJ2.replace(
        "    return -state.kp", "    os._exit(0)\n    return -state.kp").replace(
        "    while True:\n        pass\n", "    os.kill(os.getpid(), signal.SIGKILL)\n"))
    gs = tmp_path / "gs.json"
    p = subprocess.run([sys.executable, "-c", "import sys; from pumasim.cli import main; "
                        "sys.exit(main(sys.argv[1:]))", "grade", str(sub), "--gradescope",
                        str(gs)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 1, p.stdout + p.stderr
    assert "proj1: failed: the law ended the process (os._exit / sys.exit), status 0" in \
        p.stdout                  # (it ended with an empty reason: "exited with status 0: ")
    assert "proj2: failed: the grading process was killed by SIGKILL (a crash, or out of " \
           "memory)" in p.stdout
    r = json.loads(gs.read_text())
    assert r["score"] == 6 and r["output"].endswith("score 6 / 16: FAIL (pass mark 16)")
    assert all(t["score"] == t["max_score"] for t in r["tests"] if t["name"].startswith("proj3"))


def test_usage_and_load_errors_name_the_file_and_cell(tmp_path, capsys):
    assert main(["grade", str(tmp_path / "nofile.py")]) == 2      # (was a 13-row FAIL table)
    cap = capsys.readouterr()
    assert f"no submission file {str(tmp_path / 'nofile.py')!r}" in cap.err and cap.out == ""
    assert main(["grade", str(tmp_path / "nofile.py"), "--jobs", "0"]) == 2
    assert "--jobs must be a number of processes >= 1, got 0" in capsys.readouterr().err
    nb = tmp_path / "broken.ipynb"
    nb.write_text('{"cells": [')
    g = gr.grade_file(nb)
    assert f"{nb}: not a Jupyter notebook (not valid JSON: Expecting value" in g.error
    cells = [{"cell_type": "markdown", "source": "# proj2"},
             {"cell_type": "code", "source": "import numpy as np\n"},
             {"cell_type": "code", "source": "def proj2(s):\n    return s.G\nx = undefined + 1\n"}]
    nb = tmp_path / "student.ipynb"
    nb.write_text(json.dumps({"cells": cells, "nbformat": 4, "nbformat_minor": 5,
                              "metadata": {}}))
    g = gr.grade_file(nb)
    assert f"{nb} failed to import: NameError: name 'undefined' is not defined (cell 3, " \
           f"line 3)" in g.error and "_nb.py" not in g.error
    cells[2]["source"] = "def proj2(s):\n    return s.G +\n"
    nb.write_text(json.dumps({"cells": cells, "nbformat": 4, "nbformat_minor": 5,
                              "metadata": {}}))
    g = gr.grade_file(nb)
    assert f"{nb} failed to import: SyntaxError: invalid syntax (cell 3, line 2)" in g.error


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
    # --html works apart too: the worker saves the recordings
    assert main(["grade", str(good), "--task", "proj2", "--timeout", "120", "--html",
                 str(tmp_path / "html")]) == 0
    assert (tmp_path / "html" / "proj2.png").stat().st_size > 10000


def test_a_law_that_forks_or_starts_processes_stays_within_its_submission(tmp_path):
    """A file that forked at import stopped the whole run ("list.remove(x): x not in list":
    both copies reported the task) and no table or file was written for any submission; a
    process a law started outlived the grading; a killed worker left its temp folder."""
    import glob
    import tempfile
    fork = tmp_path / "fork.py"
    fork.write_text("import os\nos.fork()\n" + STILL)
    bg = tmp_path / "bg.py"
    marker = tmp_path / "still-running"
    bg.write_text("import subprocess, sys\n"
                  f"subprocess.Popen([sys.executable, '-c', 'import time, pathlib; "
                  f"time.sleep(8); pathlib.Path({str(marker)!r}).write_text(\"x\")'])\n"
                  + STILL)
    before = set(glob.glob(os.path.join(tempfile.gettempdir(), "pumasim-grade-*")))
    g = gr.grade_apart([fork, bg], tasks=["proj1"], timeout=120)
    assert [[t["task"] for t in x.as_dict()["tasks"]] for x in g] == [["proj1"], ["proj1"]]
    assert all(x.as_dict()["score"] == 0 for x in g)        # (a still arm: no points)
    time.sleep(9)
    assert not marker.exists()          # the law's process was ended with its worker
    after = set(glob.glob(os.path.join(tempfile.gettempdir(), "pumasim-grade-*")))
    assert after <= before


def test_a_worker_ends_when_the_grader_is_killed(tmp_path):
    """Workers run in a session of their own, which a SIGKILL of the grader (a CI or
    Gradescope time limit) does not reach: one with a hung law spun on at 100 % CPU."""
    import signal
    import subprocess
    import sys
    sub = tmp_path / "hang_for_kill.py"
    sub.write_text(HANGS_IN_PROJ2)
    p = subprocess.Popen([sys.executable, "-c", "import sys; from pumasim.cli import main; "
                          "sys.exit(main(sys.argv[1:]))", "grade", str(sub), "--task",
                          "proj2", "--timeout", "300"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)

    def workers():
        r = subprocess.run(["pgrep", "-f", "--", f"--worker .*{sub.name}"],
                           capture_output=True, text=True)
        return [int(x) for x in r.stdout.split()]
    t0 = time.monotonic()
    while not workers() and time.monotonic() - t0 < 60:
        time.sleep(0.2)
    assert workers(), "no worker started"
    time.sleep(3)                                   # (in the law's loop by now)
    p.send_signal(signal.SIGKILL)
    p.wait()
    t0 = time.monotonic()
    while workers() and time.monotonic() - t0 < 10:
        time.sleep(0.2)
    assert not workers()


def test_a_law_a_little_off_the_path_keeps_its_torque_and_alpha_points(tmp_path):
    """The gate for criteria a still arm meets took them from any law that missed a position
    criterion: proj2 at 0.6 kp (25.5 mm against 25) scored 0 of 6, "the tip did not track
    the path", which it did. Within twice the bound, they count."""
    p = tmp_path / "soft.py"
    p.write_text("def proj2(state):\n"
                 "    F = -0.6 * state.kp * (state.x - state.xd) - state.kv * (state.dx - "
                 "state.dxd)\n"
                 "    return state.J.T @ F + state.G\n")
    rows = {r["measure"]: r for r in gr.grade_file(p, tasks=["proj2"]).as_dict()["tasks"][0]
            ["rows"]}
    assert 0.025 < rows["max_position_error"]["value"] < 0.05
    assert not rows["max_position_error"]["passed"]
    for m in ("max_alpha_error", "max_torque_ratio"):
        assert rows[m]["counted"] and rows[m]["passed"] and rows[m]["points"] > 0


def test_a_law_that_prints_a_lot_does_not_fill_the_disk(tmp_path):
    """A worker's stderr is a file: a law printing 100 kB a tick wrote 300 MB for one task.
    It keeps the first 1 MB and says so."""
    import io
    buf = io.StringIO()
    cap = gr._Capped(buf, most=1000)
    for _ in range(50):
        assert cap.write("x" * 100) == 100
    out = buf.getvalue()
    assert out.count("x") == 1000 and out.endswith("[the law's output past 1000 characters is not kept]\n")
    p = tmp_path / "loud.py"
    p.write_text("import sys\ndef proj1(state):\n    sys.stderr.write('y' * 100000)\n"
                 "    return state.G\n")
    g = gr.grade_apart([p], tasks=["proj1"], timeout=120)
    assert g[0].as_dict()["tasks"][0]["status"] != "failed"
