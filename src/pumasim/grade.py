"""``pumasim grade``: run the course's tasks (proj1, proj2, proj3) with a student's control
laws and check them against the course's criteria.

A submission is a law file (functions named after the modes, as for
``Simulator.load_controller``) or a Jupyter notebook defining them (its code cells run with
plotting and display calls harmless). Each task runs in a fresh simulator of the course robot
(puma3, friction and torque limits on); a task whose law the submission does not define is
"not submitted" (it scores nothing; it fails the grade only when asked for by ``tasks=`` or
``--task``). A law that raises, returns NaN or the wrong shape fails its task with the reason,
and grading goes on. Criteria (measure, bound, points) live in a TOML file:
``data/grading/criteria.toml`` is the course's (documented in docs/teaching.md).

>>> g = grade_file(None, tasks=["proj2"])        # the built-in laws
>>> g.passed, [round(r.value, 4) for r in g.tasks[0].rows][:2]
(True, [0.0168, 0.0081])
"""
from __future__ import annotations

import html
import json
import math
import os
import sys
import tomllib
import traceback
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["load_criteria", "grade_file", "grade_many", "Grade", "TaskResult", "Row",
           "MEASURES", "gradescope", "summary_table"]

TASKS = ("proj1", "proj2", "proj3")


class CriteriaError(ValueError):
    """A criteria file breaks a rule (the message names the field)."""


# -- measures: one function per name, (recording, context) -> float --------------------------

def _tip_error(rec, ctx):
    sel = rec.t - rec.t[0] >= ctx["skip"] - 1e-9
    e = rec.x[sel] - rec.xd[sel]
    return np.linalg.norm(e[:, :2], axis=1), np.abs(e[:, 2])


def _circle_start(ctx):
    from .sim import CIRCLE
    c, R, a = CIRCLE["centre"], CIRCLE["radius"], CIRCLE["start_angle"]
    return np.array([c[0] + R * math.cos(a), c[1] + R * math.sin(a)]), CIRCLE["alpha"]


def _tip_angle(rec):
    from .sim import CIRCLE
    c = np.asarray(CIRCLE["centre"])
    th = np.unwrap(np.arctan2(rec.x[:, 1] - c[1], rec.x[:, 0] - c[0]))
    return rec.t - rec.t[0], th - CIRCLE["start_angle"]


def _lspb(t, tb, tf, total):
    tb = min(max(tb, 1e-3), tf / 2)
    w = total / (tf - tb)
    a = w / tb
    return np.where(t < tb, 0.5 * a * t ** 2,
                    np.where(t < tf - tb, 0.5 * a * tb ** 2 + w * (t - tb),
                             np.where(t < tf, total - 0.5 * a * (tf - t) ** 2, total)))


def _fit_lspb(rec, ctx):
    """(tb, tf) of the parabolic-blend profile that best fits the tip's angle on the circle
    (least squares over the whole run; three turns)."""
    if "lspb_fit" not in ctx:
        from scipy.optimize import least_squares
        t, th = _tip_angle(rec)
        total = 2 * math.pi * ctx.get("revolutions", 3)
        fit = least_squares(lambda p: _lspb(t, p[0], p[1], total) - th, x0=[4.0, 19.0],
                            bounds=([0.05, 1.0], [30.0, 60.0]))
        ctx["lspb_fit"] = (float(fit.x[0]), float(fit.x[1]))
    return ctx["lspb_fit"]


def m_final_position_error(rec, ctx):
    """|tip - circle start| at the end of the run (m)."""
    p0, _ = _circle_start(ctx)
    return float(np.linalg.norm(rec.x[-1, :2] - p0))


def m_final_alpha_error(rec, ctx):
    """|alpha - alpha of the circle| at the end of the run (rad)."""
    return float(abs(rec.x[-1, 2] - _circle_start(ctx)[1]))


def m_settle_time(rec, ctx):
    """Time from the start after which the tip stays within tol_m of the circle start (s;
    inf if it never does)."""
    p0, _ = _circle_start(ctx)
    e = np.linalg.norm(rec.x[:, :2] - p0, axis=1)
    out = np.nonzero(e > ctx["criterion"].get("tol_m", 0.005))[0]
    if not len(out):
        return 0.0
    if out[-1] == len(e) - 1:
        return math.inf
    return float(rec.t[out[-1] + 1] - rec.t[0])


def m_max_position_error(rec, ctx):
    """max |x - xd| of the tip position after the first ``skip`` seconds (m)."""
    return float(_tip_error(rec, ctx)[0].max())


def m_rms_position_error(rec, ctx):
    """RMS of |x - xd| of the tip position after the first ``skip`` seconds (m)."""
    e = _tip_error(rec, ctx)[0]
    return float(np.sqrt(np.mean(e ** 2)))


def m_max_alpha_error(rec, ctx):
    """max |alpha - alpha_d| after the first ``skip`` seconds (rad)."""
    return float(_tip_error(rec, ctx)[1].max())


def m_max_torque_ratio(rec, ctx):
    """max over joints and ticks of |tau| / tau_max (the applied torque; 1 = at the limit)."""
    return float(np.max(np.abs(rec.tau) / ctx["robot"].tau_max))


def m_turns(rec, ctx):
    """Turns the tip made around the circle's centre by the end of the run."""
    return float(_tip_angle(rec)[1][-1] / (2 * math.pi))


def m_fitted_tf(rec, ctx):
    """tf of the parabolic-blend profile fitted to the tip's angle (s)."""
    return _fit_lspb(rec, ctx)[1]


def m_fitted_tb(rec, ctx):
    """Blend time tb of the parabolic-blend profile fitted to the tip's angle (s)."""
    return _fit_lspb(rec, ctx)[0]


MEASURES = {k[2:]: v for k, v in dict(globals()).items() if k.startswith("m_")}


# -- criteria ----------------------------------------------------------------------------------

def _cerr(where, msg):
    raise CriteriaError(f"{where}: {msg}")


def load_criteria(path=None) -> dict:
    """Read and validate a criteria file (default: the course's)."""
    if path is None:
        res = resources.files("pumasim.data") / "grading" / "criteria.toml"
        text, source = res.read_text(), "criteria.toml (the course's)"
    else:
        p = Path(path)
        if not p.is_file():
            raise CriteriaError(f"no criteria file {str(p)!r}")
        text, source = p.read_text(), str(p)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CriteriaError(f"{source}: not valid TOML: {e}") from None
    out = {"source": source, "robot": data.get("robot", "puma3"),
           "friction": bool(data.get("friction", True)),
           "torque_limits": bool(data.get("torque_limits", True)),
           "dt": float(data.get("dt", 0.002)), "tasks": list(data.get("tasks", TASKS)),
           "task": {}}
    for t in out["tasks"]:
        if t not in TASKS:
            _cerr(f"{source}: tasks", f"{t!r} is not one of {list(TASKS)}")
        spec = data.get(t)
        if not isinstance(spec, dict):
            _cerr(source, f"missing table [{t}]")
        start = spec.get("start", "rest")
        if start not in ("rest", "circle"):
            _cerr(f"{source}: {t}.start", f"must be 'rest' (q = 0) or 'circle', got {start!r}")
        dur = spec.get("duration")
        if not isinstance(dur, (int, float)) or not 0 < dur <= 600:
            _cerr(f"{source}: {t}.duration", f"must be a number of seconds in (0, 600], got "
                                             f"{dur!r}")
        crits = []
        for i, c in enumerate(spec.get("criterion", []), start=1):
            where = f"{source}: {t}.criterion {i}"
            if c.get("measure") not in MEASURES:
                _cerr(where + ".measure", f"must be one of {sorted(MEASURES)}, got "
                                          f"{c.get('measure')!r}")
            bounds = [k for k in ("max", "min", "target") if k in c]
            if len(bounds) != 1:
                _cerr(where, "needs exactly one of max, min or target (with tol)")
            if "target" in c and "tol" not in c:
                _cerr(where + ".tol", "a target needs a tol")
            for k in ("max", "min", "target", "tol", "points", "tol_m"):
                if k in c and (isinstance(c[k], bool) or not isinstance(c[k], (int, float))):
                    _cerr(f"{where}.{k}", f"must be a number, got {c[k]!r}")
            crits.append({"name": str(c.get("name", c["measure"])), "measure": c["measure"],
                          "unit": str(c.get("unit", "")), "points": float(c.get("points", 1)),
                          **{k: float(c[k]) for k in ("max", "min", "target", "tol", "tol_m")
                             if k in c}})
        if not crits:
            _cerr(f"{source}: {t}", "has no [[criterion]]")
        out["task"][t] = {"start": start, "duration": float(dur),
                          "skip": float(spec.get("skip", 1.0)), "criteria": crits}
    return out


def _bound_text(c):
    u = f" {c['unit']}" if c["unit"] else ""
    if "max" in c:
        return f"<= {c['max']:g}{u}"
    if "min" in c:
        return f">= {c['min']:g}{u}"
    return f"{c['target']:g} +- {c['tol']:g}{u}"


def _passes(c, v):
    if not math.isfinite(v):
        return False
    if "max" in c:
        return v <= c["max"]
    if "min" in c:
        return v >= c["min"]
    return abs(v - c["target"]) <= c["tol"]


# -- results -----------------------------------------------------------------------------------

@dataclass
class Row:
    task: str
    name: str
    measure: str
    value: float
    bound: str
    passed: bool
    points: float
    max_points: float
    unit: str = ""

    def as_dict(self):
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self.__dict__.items()}


@dataclass
class TaskResult:
    task: str
    status: str                     # "ok" (ran), "failed" (law failed / diverged), "missing"
    reason: str = ""
    rows: list = field(default_factory=list)
    recording: object = None

    @property
    def passed(self):
        return self.status == "ok" and all(r.passed for r in self.rows)

    def as_dict(self):
        return {"task": self.task, "status": self.status, "reason": self.reason,
                "passed": self.passed, "rows": [r.as_dict() for r in self.rows]}


@dataclass
class Grade:
    submission: str
    tasks: list
    required: tuple = ()
    error: str = ""

    @property
    def passed(self):
        if self.error:
            return False
        return all(t.passed for t in self.tasks if t.status != "missing" or
                   t.task in self.required) and any(t.status != "missing" for t in self.tasks)

    @property
    def score(self):
        return sum(r.points for t in self.tasks for r in t.rows)

    @property
    def max_score(self):
        return sum(r.max_points for t in self.tasks for r in t.rows)

    def as_dict(self):
        return {"submission": self.submission, "passed": self.passed, "score": self.score,
                "max_score": self.max_score, "error": self.error,
                "tasks": [t.as_dict() for t in self.tasks]}


# -- running -----------------------------------------------------------------------------------

def _nb_display(*args, **kw):
    """display() / show() inside a graded notebook: nothing."""
    return None


class _NoIPython:
    def run_line_magic(self, *a, **k):
        return None

    run_cell_magic = system = run_line_magic

    def __getattr__(self, name):
        return _nb_display


def _nb_get_ipython():
    return _NoIPython()


def notebook_to_py(path, out_dir):
    """The code cells of a notebook as a law file: magics (%, !) commented out, display(),
    plt.show() and get_ipython() made harmless, the Agg backend for plots."""
    nb = json.loads(Path(path).read_text(encoding="utf-8"))
    cells = nb.get("cells")
    if cells is None and "worksheets" in nb:                # nbformat 3
        cells = [c for w in nb["worksheets"] for c in w.get("cells", [])]
    if not isinstance(cells, list):
        raise ValueError(f"{path}: not a Jupyter notebook (no cells)")
    parts = ["import matplotlib as _mpl\n_mpl.use('Agg')\n"
             "import matplotlib.pyplot as _plt\n"
             "from pumasim.grade import _nb_display as display, _nb_get_ipython as get_ipython\n"
             "_plt.show = display\n"]
    for i, c in enumerate(cells, start=1):
        if c.get("cell_type") != "code":
            continue
        src = c.get("source", "")
        src = "".join(src) if isinstance(src, list) else str(src)
        lines = ["# " + ln if ln.lstrip().startswith(("%", "!")) else ln
                 for ln in src.splitlines()]
        parts.append(f"# --- cell {i}\n" + "\n".join(lines) + "\n")
    out = Path(out_dir) / (Path(path).stem.replace("-", "_").replace(" ", "_") + "_nb.py")
    out.write_text("\n".join(parts), encoding="utf-8")
    return out


def _start_q(robot, start):
    from .sim import proj1_goal
    return np.zeros(robot.dof) if start == "rest" else proj1_goal(robot)


def _run_task(laws_path, task, spec, crit):
    """Run one task in a fresh simulator; (recording, failure reason or '')."""
    import warnings
    from .sim import SimulationError, Simulator
    sim = Simulator(crit["robot"], dt=crit["dt"], friction=crit["friction"],
                    torque_limits=crit["torque_limits"])
    sim.warn = False
    if laws_path is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim.load_controller(laws_path)
    sim.reset(_start_q(sim.robot, spec["start"]))
    try:
        sim.set_mode(task)
        rec = sim.run(spec["duration"])
    except SimulationError as e:
        return getattr(e, "recording", None), f"the run diverged: {e}"
    except Exception as e:                     # a failing init_<task>, a bad goal ...
        return None, f"{type(e).__name__}: {e}"
    for _, msg in sim.events:
        if "user law" in msg:
            return rec, msg.splitlines()[0]
    if rec.status != "ok":
        return rec, f"the run ended with status {rec.status}"
    return rec, ""


def _laws_in(path, crit):
    """The task laws a submission defines (imports it, as the simulator will)."""
    from .sim import Simulator
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        names = Simulator(crit["robot"]).load_controller(path)
    return {n for n in names if n in TASKS}


def grade_file(path, criteria=None, tasks=None, keep_recordings=False) -> Grade:
    """Grade one submission (a law file, a notebook, or None for the built-in laws)."""
    import tempfile
    crit = criteria if isinstance(criteria, dict) else load_criteria(criteria)
    required = tuple(tasks) if tasks else ()
    for t in required:
        if t not in crit["task"]:
            raise CriteriaError(f"task {t!r} is not in the criteria ({crit['source']}); "
                                f"tasks: {', '.join(crit['task'])}")
    names = list(required or crit["tasks"])
    label = "built-in laws" if path is None else str(path)
    with tempfile.TemporaryDirectory(prefix="pumasim-grade-") as tmp:
        laws = None
        defined = set(TASKS)
        if path is not None:
            p = Path(path)
            try:
                if not p.is_file():
                    raise FileNotFoundError(f"no submission file {str(p)!r}")
                laws = notebook_to_py(p, tmp) if p.suffix == ".ipynb" else p
                defined = _laws_in(laws, crit)
            except Exception as e:
                reason = f"{type(e).__name__}: {e}"
                return Grade(label, [TaskResult(t, "failed", reason, _zero_rows(t, crit,
                                                                                reason))
                                     for t in names], required, error=reason)
            if not defined & set(names):
                reason = f"the file defines none of {', '.join(names)}"
                return Grade(label, [TaskResult(t, "missing", reason,
                                                _zero_rows(t, crit, "not submitted"))
                                     for t in names], required, error=reason)
        results = []
        for t in names:
            spec = crit["task"][t]
            if t not in defined:
                results.append(TaskResult(t, "missing", f"no {t} law in the file",
                                          _zero_rows(t, crit, "not submitted")))
                continue
            try:
                rec, reason = _run_task(laws, t, spec, crit)
            except Exception as e:                       # pragma: no cover (defensive)
                rec, reason = None, f"{type(e).__name__}: {e}"
            if reason:
                results.append(TaskResult(t, "failed", reason, _zero_rows(t, crit, reason),
                                          rec if keep_recordings else None))
                continue
            results.append(TaskResult(t, "ok", "", _measure(rec, t, spec, crit),
                                      rec if keep_recordings else None))
    return Grade(label, results, required)


def _zero_rows(t, crit, why):
    return [Row(t, c["name"], c["measure"], math.nan, _bound_text(c), False, 0.0, c["points"],
                c["unit"]) for c in crit["task"][t]["criteria"]]


def _measure(rec, t, spec, crit):
    from .robot import robot
    ctx = {"skip": spec["skip"], "robot": robot(crit["robot"])}
    rows = []
    for c in spec["criteria"]:
        ctx["criterion"] = c
        try:
            v = float(MEASURES[c["measure"]](rec, ctx))
        except Exception:                               # pragma: no cover (defensive)
            v = math.nan
        ok = _passes(c, v)
        rows.append(Row(t, c["name"], c["measure"], v, _bound_text(c), ok,
                        c["points"] if ok else 0.0, c["points"], c["unit"]))
    return rows


# -- many submissions, each in its own process ---------------------------------------------------

def _worker_cmd(path, criteria, tasks, out):
    cmd = [sys.executable, "-P", "-m", "pumasim.grade", "--worker", "--out", out]   # -P: not
    # a pumasim folder among the submissions
    if criteria:
        cmd += ["--criteria", str(criteria)]
    if tasks:
        cmd += ["--task", ",".join(tasks)]
    return cmd + [str(path)]


def grade_many(paths, criteria=None, tasks=None, jobs=None, timeout=300.0):
    """Grade each submission in its own process, ``jobs`` at a time (default: the CPUs);
    returns one result dict per path, in order (a submission that hangs past ``timeout``
    seconds or crashes its process fails with the reason)."""
    import subprocess
    import tempfile
    import time
    jobs = max(1, jobs or os.cpu_count() or 1)
    crit = load_criteria(criteria)                       # fail early on a bad file
    names = list(tasks or crit["tasks"])
    results = [None] * len(paths)
    with tempfile.TemporaryDirectory(prefix="pumasim-grade-") as tmp:
        queue = list(enumerate(paths))
        running = {}
        env = dict(os.environ, MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
        while queue or running:
            while queue and len(running) < jobs:
                i, p = queue.pop(0)
                out = os.path.join(tmp, f"{i}.json")
                proc = subprocess.Popen(_worker_cmd(p, criteria, tasks, out), env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
                running[i] = (proc, out, time.monotonic(), p)
            time.sleep(0.05)
            for i, (proc, out, t0, p) in list(running.items()):
                rc = proc.poll()
                if rc is None and time.monotonic() - t0 <= timeout:
                    continue
                if rc is None:
                    proc.kill()
                    proc.wait()
                    why = f"timed out after {timeout:g} s"
                else:
                    why = f"the grading process exited with status {rc}: " + \
                        (proc.stderr.read().decode(errors="replace").strip()[-500:] or "")
                proc.stderr.close()
                if rc == 0 and os.path.exists(out):
                    with open(out) as fh:
                        results[i] = json.load(fh)
                else:
                    g = Grade(str(p), [TaskResult(t, "failed", why, _zero_rows(t, crit, why))
                                       for t in names], tuple(tasks or ()), error=why)
                    results[i] = g.as_dict()
                del running[i]
    return results


# -- output ------------------------------------------------------------------------------------

def _fmt_value(r):
    if not math.isfinite(r.value):
        return "-"
    return f"{r.value:.4g}"


def table(g) -> str:
    """One row per criterion: task, criterion, measured value, threshold, pass/fail."""
    d = g.as_dict() if isinstance(g, Grade) else g
    lines = [f"{d['submission']}"]
    head = ("task", "criterion", "measured", "threshold", "result")
    rows = []
    for t in d["tasks"]:
        for r in t["rows"]:
            v = "-" if r["value"] is None or (isinstance(r["value"], float) and
                                              not math.isfinite(r["value"])) else \
                f"{r['value']:.4g}"
            res = "pass" if r["passed"] else ("not submitted" if t["status"] == "missing"
                                               else "FAIL")
            rows.append((t["task"], r["name"], v + (f" {r['unit']}" if v != "-" and r["unit"]
                                                     else ""), r["bound"], res))
    w = [max(len(str(x[i])) for x in rows + [head]) for i in range(5)]
    lines.append("  ".join(h.ljust(w[i]) for i, h in enumerate(head)).rstrip())
    lines += ["  ".join(str(c).ljust(w[i]) for i, c in enumerate(x)).rstrip() for x in rows]
    for t in d["tasks"]:
        if t["status"] != "ok":
            lines.append(f"{t['task']}: {t['status']}: {t['reason']}")
    lines.append(f"score {d['score']:g} / {d['max_score']:g}: "
                 f"{'PASS' if d['passed'] else 'FAIL'}")
    return "\n".join(lines)


def summary_table(results) -> str:
    """One line per submission: tasks passed, score, verdict, first reason."""
    head = ("submission", "proj1", "proj2", "proj3", "score", "result")
    rows = []
    for d in results:
        st = {t["task"]: ("pass" if t["passed"] else "-" if t["status"] == "missing" else
                          "FAIL") for t in d["tasks"]}
        rows.append((Path(d["submission"]).name, st.get("proj1", ""), st.get("proj2", ""),
                     st.get("proj3", ""), f"{d['score']:g}/{d['max_score']:g}",
                     "PASS" if d["passed"] else "FAIL"))
    w = [max(len(str(x[i])) for x in rows + [head]) for i in range(len(head))]
    out = ["  ".join(h.ljust(w[i]) for i, h in enumerate(head)).rstrip()]
    out += ["  ".join(str(c).ljust(w[i]) for i, c in enumerate(x)).rstrip() for x in rows]
    for d in results:
        bad = [f"{t['task']}: {t['reason']}" for t in d["tasks"] if t["status"] == "failed"]
        if bad:
            out.append(f"{Path(d['submission']).name}: " + "; ".join(bad))
    return "\n".join(out)


def gradescope(g) -> dict:
    """Gradescope's autograder results: ``tests`` (name, score, max_score, output) and the
    total ``score``; points per criterion from the criteria file."""
    d = g.as_dict() if isinstance(g, Grade) else g
    tests = []
    for t in d["tasks"]:
        for r in t["rows"]:
            v = r["value"]
            if t["status"] == "ok":
                out = (f"measured {v:.4g} {r['unit']}".rstrip() if v is not None else
                       "measured: -") + f", threshold {r['bound']}: " + \
                    ("pass" if r["passed"] else "fail")
            else:
                out = f"{t['status']}: {t['reason']}"
            tests.append({"name": f"{t['task']}: {r['name']}", "score": r["points"],
                          "max_score": r["max_points"], "output": out})
    return {"score": d["score"], "tests": tests,
            "output": f"{d['submission']}: {'PASS' if d['passed'] else 'FAIL'}"}


def write_html(g, out_dir):
    """index.html with the criteria table and, per task that ran, its plots (tip path vs the
    circle, position error, torques relative to the limits)."""
    from . import plots
    from .recording import write_text
    from .robot import robot
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = []
    for t in g.tasks:
        rec = t.recording
        if rec is None or not len(rec):
            continue
        tt = rec.t - rec.t[0]
        fig, ax = plots.figure(1, 3, f"{t.task}: {g.submission}", size=(13, 4))
        a = ax[0, 0]
        a.plot(rec.xd[:, 0], rec.xd[:, 1], "k--", lw=1, label="desired")
        a.plot(rec.x[:, 0], rec.x[:, 1], "C0", lw=1.5, label="tip")
        a.set_aspect("equal")
        a.set_xlabel("x (m)")
        a.set_ylabel("y (m, up)")
        a.set_title("tip path")
        a.legend()
        e = np.linalg.norm(rec.x[:, :2] - rec.xd[:, :2], axis=1)
        ax[0, 1].plot(tt, e * 1000)
        ax[0, 1].set_xlabel("time (s)")
        ax[0, 1].set_ylabel("|x - xd| (mm)")
        ax[0, 1].set_title("position error")
        tm = robot(rec.robot).tau_max if rec.robot else 1.0
        for j in range(rec.tau.shape[1]):
            ax[0, 2].plot(tt, rec.tau[:, j] / tm[j], label=f"joint {j + 1}")
        ax[0, 2].axhline(1, color="k", lw=0.8, ls=":")
        ax[0, 2].axhline(-1, color="k", lw=0.8, ls=":")
        ax[0, 2].set_xlabel("time (s)")
        ax[0, 2].set_ylabel("tau / tau_max (1)")
        ax[0, 2].set_title("torques")
        ax[0, 2].legend()
        for a in ax[0]:
            a.grid(alpha=0.3)
        name = f"{t.task}.png"
        plots.save(fig, out / name)
        figs.append(name)
    rows = "".join(
        f"<tr class='{'pass' if r.passed else 'fail'}'><td>{r.task}</td>"
        f"<td>{html.escape(r.name)}</td><td>{_fmt_value(r)} {html.escape(r.unit)}</td>"
        f"<td>{html.escape(r.bound)}</td><td>{'pass' if r.passed else 'fail'}</td>"
        f"<td>{r.points:g} / {r.max_points:g}</td></tr>" for t in g.tasks for r in t.rows)
    notes = "".join(f"<p><b>{t.task}</b>: {t.status}: {html.escape(t.reason)}</p>"
                    for t in g.tasks if t.status != "ok")
    imgs = "".join(f"<figure><img src='{f}' alt='{f}'></figure>" for f in figs)
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>pumasim grade: "
            f"{html.escape(g.submission)}</title><style>body{{font-family:sans-serif;margin:2em}}"
            f"td,th{{padding:2px 10px;text-align:left}}tr.fail td{{color:#b00}}"
            f"img{{max-width:100%}}</style></head><body>"
            f"<h1>pumasim grade: {html.escape(g.submission)}</h1>"
            f"<p>Score {g.score:g} / {g.max_score:g}: "
            f"<b>{'PASS' if g.passed else 'FAIL'}</b></p>"
            f"<table><tr><th>task</th><th>criterion</th><th>measured</th><th>threshold</th>"
            f"<th>result</th><th>points</th></tr>{rows}</table>{notes}{imgs}</body></html>")
    write_text(out / "index.html", page)
    return out / "index.html"


# -- the worker entry point (one submission per process) -----------------------------------------

def _worker(argv):
    import argparse
    p = argparse.ArgumentParser(prog="python -m pumasim.grade")
    p.add_argument("--worker", action="store_true")
    p.add_argument("--out", required=True)
    p.add_argument("--criteria")
    p.add_argument("--task")
    p.add_argument("submission")
    a = p.parse_args(argv)
    tasks = [t.strip() for t in a.task.split(",")] if a.task else None
    try:
        d = grade_file(a.submission, a.criteria, tasks).as_dict()
    except Exception as e:
        crit = load_criteria(a.criteria)
        why = f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=-2)}"
        d = Grade(a.submission, [TaskResult(t, "failed", why, _zero_rows(t, crit, why))
                                 for t in (tasks or crit["tasks"])], error=why).as_dict()
    tmp = a.out + ".part"
    with open(tmp, "w") as fh:
        json.dump(d, fh)
    os.replace(tmp, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(_worker(sys.argv[1:]))
