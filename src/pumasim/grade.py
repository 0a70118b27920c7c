"""``pumasim grade``: run the course's tasks (proj1, proj2, proj3) with a student's control
laws and check them against the course's criteria.

A submission is a law file (functions named after the modes, as for
``Simulator.load_controller``) or a Jupyter notebook defining them (its code cells run with
plotting and display calls harmless). Each task runs in a fresh simulator of the course robot
(puma3, friction and torque limits on); a task whose law the submission does not define is
"not submitted" (it scores nothing). A law that raises, returns NaN or the wrong shape fails
its task with the reason, and grading goes on. :func:`grade_apart` grades in worker processes,
so that a law that hangs, crashes or ends its process fails its own task only. Criteria
(measure, bound, points, the pass mark) live in a TOML file: ``data/grading/criteria.toml`` is
the course's (documented in docs/teaching.md).

>>> g = grade_file(None, tasks=["proj2"])        # the built-in laws
>>> g.passed, [round(r.value, 4) for r in g.tasks[0].rows][:2]
(True, [0.0168, 0.0081])
"""
from __future__ import annotations

import html
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
import traceback
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .checks import unknown_keys

__all__ = ["load_criteria", "grade_file", "grade_apart", "grade_many", "Grade", "TaskResult",
           "Row", "MEASURES", "POSITION_MEASURES", "GATED_MEASURES", "gradescope",
           "summary_table"]

TASKS = ("proj1", "proj2", "proj3")


class CriteriaError(ValueError):
    """A criteria file breaks a rule (the message names the field)."""


class NoValue(Exception):
    """A measure that has no value for this run (the message says why)."""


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
    (least squares over the whole run; three turns). NoValue when the tip went less than a
    tenth of a turn round: a fit to an arm that did not move is meaningless."""
    t, th = _tip_angle(rec)
    most = float(np.max(np.abs(th))) / (2 * math.pi)
    if most < 0.1:
        raise NoValue(f"the tip did not go round the circle ({most:.2f} turns at most): "
                      f"nothing to fit")
    if "lspb_fit" not in ctx:
        from scipy.optimize import least_squares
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
# the measures that say the tip followed its path, and those a motionless arm passes (alpha
# stays put, no torque): these count only when every position criterion of the task passes
POSITION_MEASURES = frozenset({"final_position_error", "settle_time", "max_position_error",
                               "rms_position_error"})
GATED_MEASURES = frozenset({"final_alpha_error", "max_alpha_error", "max_torque_ratio"})
NOT_TRACKED = "the tip did not track the path (a position criterion missed by more than " \
              "twice its bound)"
NEAR = 2.0      # a position criterion within NEAR times its bound: the tip tracked the path


# -- criteria ----------------------------------------------------------------------------------

TOP_KEYS = ("robot", "friction", "torque_limits", "dt", "tasks", "pass_fraction") + TASKS
TASK_KEYS = ("start", "duration", "skip", "criterion")
CRITERION_KEYS = ("name", "measure", "max", "min", "target", "tol", "tol_m", "unit", "points")
# the numbers of a criterion: (what it must be, the test)
_NUMBERS = {"max": ("a finite number", math.isfinite), "min": ("a finite number", math.isfinite),
            "target": ("a finite number", math.isfinite),
            "tol": ("a number > 0", lambda v: 0 < v < math.inf),
            "tol_m": ("a distance > 0 (m)", lambda v: 0 < v < math.inf),
            "points": ("a number of points > 0", lambda v: 0 < v < math.inf)}


def _cerr(where, msg):
    raise CriteriaError(f"{where}: {msg}")


def _check_keys(where, table, accepted):
    for k, near in unknown_keys(table, accepted)[:1]:
        _cerr(where, f"unknown key {k!r}" + (f" (did you mean {near!r}?)" if near else "")
              + f"; accepted: {', '.join(accepted)}")


def _number(where, v, rule, ok):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not ok(v):
        _cerr(where, f"must be {rule}, got {v!r}")
    return float(v)


def _flag(source, data, key):
    v = data.get(key, True)
    if not isinstance(v, bool):
        _cerr(f"{source}: {key}", f"must be true or false, got {v!r}")
    return v


def _check_robot(source, name):
    """The course robot's name, if it loads, has the tasks' planar x = (x, y, alpha) and
    reaches the circle's start."""
    from .robot import robot
    from .sim import proj1_goal
    if not isinstance(name, str):
        _cerr(f"{source}: robot", f"must be a robot name or model file, got {name!r}")
    try:
        r = robot(name)
    except (ValueError, LookupError, OSError) as e:
        _cerr(f"{source}: robot", str(e))
    if r.model.opspace != "planar":
        _cerr(f"{source}: robot", f"the tasks need a planar arm, x = (x, y, alpha); {name!r} "
                                  f"has x = ({', '.join(r.x_names)})")
    try:
        proj1_goal(r)
    except ValueError as e:
        _cerr(f"{source}: robot", f"{name!r} cannot do the tasks: {e}")
    return name


def _check_dt(source, v):
    from .sim import check_dt
    try:
        return float(check_dt(v))
    except ValueError as e:
        _cerr(f"{source}: dt", str(e))


def _task_list(source, v):
    if not isinstance(v, list) or not v or not all(isinstance(t, str) and t in TASKS
                                                   for t in v) or len(set(v)) != len(v):
        _cerr(f"{source}: tasks", f"must be a list of distinct tasks among {list(TASKS)}, got "
                                  f"{v!r}")
    return list(v)


def load_criteria(path=None) -> dict:
    """Read and validate a criteria file (default: the course's): every key and value, with
    an error naming the key and what it accepts."""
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
    _check_keys(source, data, TOP_KEYS)
    out = {"source": source, "robot": _check_robot(source, data.get("robot", "puma3")),
           "friction": _flag(source, data, "friction"),
           "torque_limits": _flag(source, data, "torque_limits"),
           "dt": _check_dt(source, data.get("dt", 0.002)),
           "pass_fraction": _number(f"{source}: pass_fraction", data.get("pass_fraction", 1),
                                    "a fraction of the points in (0, 1]",
                                    lambda v: 0 < v <= 1),
           "tasks": _task_list(source, data.get("tasks", list(TASKS)))}
    out["task"] = {t: _load_task(source, t, data.get(t)) for t in out["tasks"]}
    return out


def _load_task(source, t, spec):
    if not isinstance(spec, dict):
        _cerr(source, f"missing table [{t}]")
    where = f"{source}: {t}"
    _check_keys(f"{where}", spec, TASK_KEYS)
    start = spec.get("start", "rest")
    if start not in ("rest", "circle"):
        _cerr(f"{where}.start", f"must be 'rest' (q = 0) or 'circle', got {start!r}")
    dur = _number(f"{where}.duration", spec.get("duration"),
                  "a number of seconds in (0, 600]", lambda v: 0 < v <= 600)
    skip = _number(f"{where}.skip", spec.get("skip", 1.0),
                   f"a number of seconds in [0, duration = {dur:g})", lambda v: 0 <= v < dur)
    crits = spec.get("criterion", [])
    if not isinstance(crits, list) or not crits:
        _cerr(where, f"has no [[criterion]] (tables [[{t}.criterion]])")
    return {"start": start, "duration": dur, "skip": skip,
            "criteria": [_load_criterion(f"{where}.criterion {i}", c)
                         for i, c in enumerate(crits, start=1)]}


def _load_criterion(where, c):
    if not isinstance(c, dict):
        _cerr(where, f"must be a table, got {c!r}")
    _check_keys(where, c, CRITERION_KEYS)
    if c.get("measure") not in MEASURES:
        _cerr(where + ".measure", f"must be one of {sorted(MEASURES)}, got {c.get('measure')!r}")
    if len([k for k in ("max", "min", "target") if k in c]) != 1:
        _cerr(where, "needs exactly one of max, min or target (with tol)")
    if "target" in c and "tol" not in c:
        _cerr(where + ".tol", "a target needs a tol")
    nums = {k: _number(f"{where}.{k}", c[k], *_NUMBERS[k]) for k in _NUMBERS if k in c}
    for k in ("name", "unit"):
        if not isinstance(c.get(k, ""), str):
            _cerr(f"{where}.{k}", f"must be a string, got {c[k]!r}")
    return {"name": c.get("name", c["measure"]), "measure": c["measure"],
            "unit": c.get("unit", ""), **nums, "points": nums.get("points", 1.0)}


def _bound_text(c):
    u = f" {c['unit']}" if c["unit"] else ""
    if "max" in c:
        return f"<= {c['max']:g}{u}"
    if "min" in c:
        return f">= {c['min']:g}{u}"
    return f"{c['target']:g} +- {c['tol']:g}{u}"


def _passes(c, v, slack=1.0):
    """Whether v meets criterion c (``slack`` times its bound's margin: NEAR for _gate)."""
    if not math.isfinite(v):
        return False
    if "max" in c:
        return v <= c["max"] * slack if c["max"] > 0 else v <= c["max"]
    if "min" in c:
        return v >= c["min"] / slack if c["min"] > 0 else v >= c["min"]
    return abs(v - c["target"]) <= c["tol"] * slack


# -- results -----------------------------------------------------------------------------------

@dataclass
class Row:
    task: str
    name: str
    measure: str
    value: float
    bound: str
    passed: bool                    # it earned its points
    points: float
    max_points: float
    unit: str = ""
    note: str = ""                  # why there is no value, or why it does not count
    counted: bool = True            # False: not counted, the task's position criteria failed
    near: bool = True               # within NEAR times its bound (a position row: _gate)

    def as_dict(self):
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d):
        return cls(**{**d, "value": math.nan if d["value"] is None else d["value"]})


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

    @classmethod
    def from_dict(cls, d, recording=None):
        return cls(d["task"], d["status"], d["reason"], [Row.from_dict(r) for r in d["rows"]],
                   recording)


@dataclass
class Grade:
    """One submission's result. PASS takes ``pass_fraction`` of the points (the criteria's
    ``pass_fraction``, default 1: full marks), no error, and every task asked for by name."""
    submission: str
    tasks: list
    required: tuple = ()
    error: str = ""
    pass_fraction: float = 1.0

    @property
    def passed(self):
        if self.error or self.max_score <= 0 or any(
                t.status == "missing" and t.task in self.required for t in self.tasks):
            return False
        return self.score >= self.pass_score - 1e-9

    @property
    def score(self):
        return sum(r.points for t in self.tasks for r in t.rows)

    @property
    def max_score(self):
        return sum(r.max_points for t in self.tasks for r in t.rows)

    @property
    def pass_score(self):
        return self.pass_fraction * self.max_score

    def as_dict(self):
        return {"submission": self.submission, "passed": self.passed, "score": self.score,
                "max_score": self.max_score, "pass_score": self.pass_score,
                "error": self.error, "tasks": [t.as_dict() for t in self.tasks]}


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


def _read_notebook(path):
    try:
        nb = json.loads(Path(path).read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a Jupyter notebook (not valid JSON: {e})") from None
    cells = nb.get("cells") if isinstance(nb, dict) else None
    if cells is None and isinstance(nb, dict) and "worksheets" in nb:       # nbformat 3
        cells = [c for w in nb["worksheets"] for c in w.get("cells", [])]
    if not isinstance(cells, list):
        raise ValueError(f"{path}: not a Jupyter notebook (no cells)")
    return cells


_CELL_MARK = "# --- cell "


def notebook_to_py(path, out_dir):
    """The code cells of a notebook as a law file: magics (%, !) commented out, display(),
    plt.show() and get_ipython() made harmless, the Agg backend for plots. Each cell starts
    with a line ``# --- cell N`` (N counted from 1 over all cells), which errors are traced
    back to."""
    cells = _read_notebook(path)
    parts = ["import matplotlib as _mpl\n_mpl.use('Agg')\n"
             "import matplotlib.pyplot as _plt\n"
             "from pumasim.grade import _nb_display as display, _nb_get_ipython as get_ipython\n"
             "_plt.show = display\n"]
    for i, c in enumerate(cells, start=1):
        if not isinstance(c, dict) or c.get("cell_type") != "code":
            continue
        src = c.get("source", "")
        src = "".join(src) if isinstance(src, list) else str(src)
        lines = ["# " + ln if ln.lstrip().startswith(("%", "!")) else ln
                 for ln in src.splitlines()]
        parts.append(f"{_CELL_MARK}{i}\n" + "\n".join(lines) + "\n")
    out = Path(out_dir) / (Path(path).stem.replace("-", "_").replace(" ", "_") + "_nb.py")
    out.write_text("\n".join(parts), encoding="utf-8")
    return out


def _cell_of(py, line):
    """'cell N, line L' of line ``line`` of a notebook's law file ('' before the first cell)."""
    lines = py.read_text(encoding="utf-8").splitlines()[:line]
    for k in range(len(lines) - 1, -1, -1):
        if lines[k].startswith(_CELL_MARK):
            return f"cell {lines[k][len(_CELL_MARK):]}, line {line - k - 1}"
    return ""


def _error_line(exc, py):
    """The line of ``py`` an import error happened on (None if not in it)."""
    if isinstance(exc, SyntaxError) and exc.filename == str(py):
        return exc.lineno
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == str(py)]
    return frames[-1].lineno if frames else None


def _notebook_error(e, nb, py):
    """An error importing a notebook's code, naming the notebook and the cell (not the
    temporary law file)."""
    cause = e.__cause__ or e
    line = _error_line(cause, py)
    where = _cell_of(py, line) if line else ""
    msg = str(e).replace(f" ({py.name}, line {line})", "").replace(str(py), str(nb))
    msg = f"{msg} ({where})" if where else msg
    try:
        return type(e)(msg)                     # (InputError: the simulator's own type)
    except Exception:                           # pragma: no cover (another constructor)
        return ValueError(f"{type(e).__name__}: {msg}")


def _prepare(path, tmp, crit):
    """(the law file, the tasks it defines) of a submission (None: the built-in laws)."""
    if path is None:
        return None, set(TASKS)
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no submission file {str(p)!r}")
    if p.suffix != ".ipynb":
        return p, _laws_in(p, crit)
    py = notebook_to_py(p, tmp)
    try:
        return py, _laws_in(py, crit)
    except Exception as e:
        raise _notebook_error(e, p, py) from None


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


def _task_names(crit, tasks):
    """(the tasks to grade, those asked for by name)."""
    required = tuple(tasks) if tasks else ()
    for t in required:
        if t not in crit["task"]:
            raise CriteriaError(f"task {t!r} is not in the criteria ({crit['source']}); "
                                f"tasks: {', '.join(crit['task'])}")
    return list(required or crit["tasks"]), required


def _reason(e):
    return f"{type(e).__name__}: {e}"


def _failed(t, crit, reason):
    return TaskResult(t, "failed", reason, _zero_rows(t, crit))


def _assemble(label, results, crit, required, error=""):
    if not error and all(r.status == "missing" for r in results):
        error = f"the file defines none of {', '.join(r.task for r in results)}"
    return Grade(label, results, required, error, crit["pass_fraction"])


def grade_file(path, criteria=None, tasks=None, keep_recordings=False) -> Grade:
    """Grade one submission in this process (a law file, a notebook, or None for the
    built-in laws). A law that never returns hangs it, one that calls ``os._exit`` ends it:
    :func:`grade_apart` grades in worker processes, which survive both."""
    crit = criteria if isinstance(criteria, dict) else load_criteria(criteria)
    names, required = _task_names(crit, tasks)
    label = "built-in laws" if path is None else str(path)
    with tempfile.TemporaryDirectory(prefix="pumasim-grade-") as tmp:
        try:
            laws, defined = _prepare(path, tmp, crit)
        except Exception as e:
            reason = _reason(e)
            return _assemble(label, [_failed(t, crit, reason) for t in names], crit, required,
                             reason)
        results = [_grade_task(laws, t, defined, crit, keep_recordings) for t in names]
    return _assemble(label, results, crit, required)


def _grade_task(laws, t, defined, crit, keep_recordings=False):
    """One task's result: not submitted, failed with the reason, or measured."""
    if t not in defined:
        return TaskResult(t, "missing", f"no {t} law in the file", _zero_rows(t, crit))
    spec = crit["task"][t]
    try:
        rec, reason = _run_task(laws, t, spec, crit)
    except Exception as e:                       # pragma: no cover (defensive)
        rec, reason = None, _reason(e)
    kept = rec if keep_recordings else None
    if reason:
        return TaskResult(t, "failed", reason, _zero_rows(t, crit), kept)
    return TaskResult(t, "ok", "", _measure(rec, t, spec, crit), kept)


def _zero_rows(t, crit):
    return [Row(t, c["name"], c["measure"], math.nan, _bound_text(c), False, 0.0, c["points"],
                c["unit"]) for c in crit["task"][t]["criteria"]]


def _measure(rec, t, spec, crit):
    from .robot import robot
    ctx = {"skip": spec["skip"], "robot": robot(crit["robot"])}
    return _gate([_row(rec, t, c, ctx) for c in spec["criteria"]])


def _row(rec, t, c, ctx):
    ctx["criterion"] = c
    note = ""
    try:
        v = float(MEASURES[c["measure"]](rec, ctx))
    except NoValue as e:
        v, note = math.nan, str(e)
    except Exception:                                   # pragma: no cover (defensive)
        v = math.nan
    ok = _passes(c, v)
    return Row(t, c["name"], c["measure"], v, _bound_text(c), ok, c["points"] if ok else 0.0,
               c["points"], c["unit"], note, near=_passes(c, v, NEAR))


def _gate(rows):
    """Rows of GATED_MEASURES (alpha, torque: a motionless arm passes them) count only when
    the tip tracked the path: every position criterion of the task within NEAR times its
    bound (a still arm misses the course's by 10x or more; a task without any: they count)."""
    if all(r.near for r in rows if r.measure in POSITION_MEASURES):
        return rows
    for r in rows:
        if r.measure in GATED_MEASURES and r.passed:
            r.passed, r.points, r.counted, r.note = False, 0.0, False, NOT_TRACKED
    return rows


# -- grading apart: worker processes ---------------------------------------------------------------

def _worker_cmd(path, criteria, tasks, progress, recordings, tmp):
    cmd = [sys.executable, "-P", "-m", "pumasim.grade", "--worker", "--progress", progress,
           "--task", ",".join(tasks),      # -P: not a pumasim folder among the submissions
           "--tmp", tmp]                   # (inside the grader's: removed with it, killed or not)
    if criteria:
        cmd += ["--criteria", str(criteria)]
    if recordings:
        cmd += ["--recordings", recordings]
    return cmd + [str(path)]


def _exit_reason(rc, err):
    """Why a worker process ended before its task's result: its status and stderr."""
    tail = f": {err[-500:]}" if err else ""
    if rc < 0:
        try:
            sig = signal.Signals(-rc).name
        except ValueError:
            sig = f"signal {-rc}"
        return f"the grading process was killed by {sig} (a crash, or out of memory){tail}"
    if "Traceback (most recent call last)" in err:
        return f"the grading process failed with status {rc}{tail}"
    return f"the law ended the process (os._exit / sys.exit), status {rc}" + (
        f"; it printed{tail}" if err else "")


class _Apart:
    """One submission graded in worker processes, its tasks in order. The worker reports its
    progress in a file (a JSON object a line: ``defined``, then ``start`` and ``result`` per
    task, or ``error`` when the file fails to load). A task that makes no progress for
    ``timeout`` s, crashes or ends the process fails alone; the tasks after it run in a new
    process."""

    def __init__(self, path, names, tmp, key, opts):
        self.path, self.todo, self.tmp, self.key, self.opts = str(path), list(names), tmp, key, \
            opts
        self.results, self.error, self.runs, self.proc = {}, "", 0, None

    def start(self, env):
        self.runs += 1
        base = os.path.join(self.tmp, f"{self.key}-{self.runs}")
        self.progress = base + ".jsonl"
        self.rec_dir = base + "-rec" if self.opts["keep"] else None
        if self.rec_dir:
            os.mkdir(self.rec_dir)
        self.err = open(base + ".err", "w+b")        # (a pipe could fill up and stall it)
        self.proc = subprocess.Popen(_worker_cmd(self.path, self.opts["criteria"], self.todo,
                                                 self.progress, self.rec_dir, self.tmp),
                                     env=env, stdout=subprocess.DEVNULL, stderr=self.err,
                                     start_new_session=hasattr(os, "killpg"))
        self.seen, self.t_last = 0, time.monotonic()

    def _lines(self):
        try:
            text = Path(self.progress).read_text(encoding="utf-8")
        except FileNotFoundError:
            return []
        return [json.loads(ln) for ln in text.splitlines(keepends=True) if ln.endswith("\n")]

    def ended(self):
        """Poll the worker: True once it has ended (stopped after ``timeout`` s without
        progress) and its results are taken."""
        lines = self._lines()
        if len(lines) > self.seen:
            self.seen, self.t_last = len(lines), time.monotonic()
        rc = self.proc.poll()
        if rc is None and time.monotonic() - self.t_last <= self.opts["timeout"]:
            return False
        if rc is None:
            self.stop()
            why = f"timed out after {self.opts['timeout']:g} s"
        else:
            self.stop()             # (what its law started, that outlived it: its group)
            why = _exit_reason(rc, self._stderr())
        self._collect(self._lines(), why)
        self.err.close()
        return True

    def stop(self):
        """Kill the worker (and what its law started: its own process group)."""
        if hasattr(os, "killpg"):
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:           # pragma: no cover (it ended meanwhile)
                pass
        else:                                    # pragma: no cover (Windows)
            self.proc.kill()
        self.proc.wait()

    def _stderr(self):
        """The end of what the worker wrote to stderr."""
        self.err.seek(max(0, self.err.seek(0, os.SEEK_END) - 2000))
        return self.err.read().decode(errors="replace").strip()

    def _collect(self, lines, why):
        loaded, started = False, None
        for d in lines:
            if "error" in d:                 # the file did not load: every task fails
                return self._fail_all(d["error"])
            loaded = loaded or "defined" in d
            started = d.get("start", started)
            if "result" in d:
                self._take(d["result"])
                started = None
        if not loaded:
            return self._fail_all(f"{why} (loading the file)")
        if started or self.todo:
            self._fail(started or self.todo[0], why)

    def _take(self, d):
        if d["task"] not in self.todo:      # (a law that forked: its copy reported too)
            return
        rec = None
        if self.rec_dir and os.path.exists(os.path.join(self.rec_dir, d["task"] + ".npz")):
            from .recording import load_recording
            rec = load_recording(os.path.join(self.rec_dir, d["task"] + ".npz"))
        self.results[d["task"]] = TaskResult.from_dict(d, rec)
        self.todo.remove(d["task"])

    def _fail(self, t, why):
        if t not in self.todo:
            return
        self.results[t] = _failed(t, self.opts["crit"], why)
        self.todo.remove(t)

    def _fail_all(self, why):
        self.error = why
        for t in list(self.todo):
            self._fail(t, why)

    def grade(self, names, required):
        return _assemble(self.path, [self.results[t] for t in names], self.opts["crit"],
                         required, self.error)


def _run_jobs(queue, jobs):
    """Run the submissions' workers, ``jobs`` at a time, until every task has a result."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
    running = []
    try:
        while queue or running:
            while queue and len(running) < jobs:
                queue[0].start(env)
                running.append(queue.pop(0))
            time.sleep(0.05)
            for a in [a for a in running if a.ended()]:
                running.remove(a)
                if a.todo:                   # a task failed with its process: the next ones
                    queue.insert(0, a)
    finally:
        for a in running:
            a.stop()


def grade_apart(paths, criteria=None, tasks=None, jobs=None, timeout=300.0,
                keep_recordings=False):
    """Grade each submission in worker processes, ``jobs`` at a time (default: the CPUs);
    returns a Grade per path, in order. A task whose law hangs (``timeout`` s without
    progress; loading the file has as long), crashes or ends the process fails with the
    reason and the other tasks are graded on. ``criteria``: a criteria file or None (the
    course's); ``keep_recordings``: the tasks' recordings (for :func:`write_html`)."""
    crit = load_criteria(criteria)                       # fail early on a bad file
    names, required = _task_names(crit, tasks)
    opts = {"crit": crit, "criteria": criteria, "timeout": timeout, "keep": keep_recordings}
    with tempfile.TemporaryDirectory(prefix="pumasim-grade-") as tmp:
        subs = [_Apart(p, names, tmp, i, opts) for i, p in enumerate(paths)]
        _run_jobs(list(subs), max(1, jobs or os.cpu_count() or 1))
        return [s.grade(names, required) for s in subs]


def grade_many(paths, criteria=None, tasks=None, jobs=None, timeout=300.0):
    """:func:`grade_apart`, one result dict per path."""
    return [g.as_dict() for g in grade_apart(paths, criteria, tasks, jobs, timeout)]


# -- output ------------------------------------------------------------------------------------

def _value_text(r):
    """A row's (dict's) measured value with its unit, '-' for none."""
    v = r["value"]
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.4g}" + (f" {r['unit']}" if r["unit"] else "")


def _result_text(r, status):
    """pass, FAIL or not counted (with the row's note), or not submitted."""
    if status == "missing":
        return "not submitted"
    word = "pass" if r["passed"] else "FAIL" if r["counted"] else "not counted"
    return f"{word}: {r['note']}" if r["note"] else word


def _status_text(t):
    return "not submitted" if t["status"] == "missing" else t["status"]


def verdict(g) -> str:
    """'score S / M: PASS' or 'FAIL', with the pass mark unless it is full marks and met."""
    d = g.as_dict() if isinstance(g, Grade) else g
    mark = "" if d["passed"] and d["pass_score"] >= d["max_score"] else \
        f" (pass mark {d['pass_score']:g})"
    return f"score {d['score']:g} / {d['max_score']:g}: " \
           f"{'PASS' if d['passed'] else 'FAIL'}{mark}"


def table(g) -> str:
    """One row per criterion: task, criterion, measured value, threshold, result."""
    d = g.as_dict() if isinstance(g, Grade) else g
    lines = [f"{d['submission']}"]
    head = ("task", "criterion", "measured", "threshold", "result")
    rows = [(t["task"], r["name"], _value_text(r), r["bound"], _result_text(r, t["status"]))
            for t in d["tasks"] for r in t["rows"]]
    w = [max(len(str(x[i])) for x in rows + [head]) for i in range(5)]
    lines.append("  ".join(h.ljust(w[i]) for i, h in enumerate(head)).rstrip())
    lines += ["  ".join(str(c).ljust(w[i]) for i, c in enumerate(x)).rstrip() for x in rows]
    lines += [f"{t['task']}: {_status_text(t)}: {t['reason']}" for t in d["tasks"]
              if t["status"] != "ok"]
    lines.append(verdict(d))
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
            out = (f"measured {_value_text(r)}, threshold {r['bound']}: "
                   f"{_result_text(r, t['status'])}" if t["status"] == "ok" else
                   f"{_status_text(t)}: {t['reason']}")
            tests.append({"name": f"{t['task']}: {r['name']}", "score": r["points"],
                          "max_score": r["max_points"], "output": out})
    return {"score": d["score"], "tests": tests, "output": f"{d['submission']}: {verdict(d)}"}


def _html_rows(g):
    out = []
    for t in g.tasks:
        for r in t.rows:
            d = r.as_dict()
            kind = "missing" if t.status == "missing" else "pass" if r.passed else "fail"
            out.append(f"<tr class='{kind}'><td>{r.task}</td><td>{html.escape(r.name)}</td>"
                       f"<td>{html.escape(_value_text(d))}</td><td>{html.escape(r.bound)}</td>"
                       f"<td>{html.escape(_result_text(d, t.status))}</td>"
                       f"<td>{r.points:g} / {r.max_points:g}</td></tr>")
    return "".join(out)


def _html_figure(t, g, out):
    """The task's plots (tip path, position error, tau / tau_max) as TASK.png in ``out``."""
    from . import plots
    from .robot import robot
    rec = t.recording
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
    return name


def write_html(g, out_dir):
    """index.html with the criteria table and, per task that ran, its plots (tip path vs the
    circle, position error, torques relative to the limits)."""
    from .recording import write_text
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = [_html_figure(t, g, out) for t in g.tasks
            if t.recording is not None and len(t.recording)]
    notes = "".join(f"<p><b>{t.task}</b>: {_status_text(t.as_dict())}: "
                    f"{html.escape(t.reason)}</p>" for t in g.tasks if t.status != "ok")
    imgs = "".join(f"<figure><img src='{f}' alt='{f}'></figure>" for f in figs)
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>pumasim grade: "
            f"{html.escape(g.submission)}</title><style>body{{font-family:sans-serif;margin:2em}}"
            f"td,th{{padding:2px 10px;text-align:left}}tr.fail td{{color:#b00}}"
            f"tr.missing td{{color:#777}}img{{max-width:100%}}</style></head><body>"
            f"<h1>pumasim grade: {html.escape(g.submission)}</h1>"
            f"<p><b>{html.escape(verdict(g))}</b></p>"
            f"<table><tr><th>task</th><th>criterion</th><th>measured</th><th>threshold</th>"
            f"<th>result</th><th>points</th></tr>{_html_rows(g)}</table>{notes}{imgs}"
            f"</body></html>")
    write_text(out / "index.html", page)
    return out / "index.html"


# -- the worker entry point (one submission, its tasks in order) --------------------------------

class _Capped:
    """A text stream that passes on its first ``most`` characters, then says once that it
    keeps no more (a worker's stderr is a file: a law printing 100 kB a tick wrote 300 MB)."""

    def __init__(self, stream, most=1 << 20):
        self.stream, self.left, self.most = stream, most, most

    def write(self, text):
        if self.left > 0:
            self.stream.write(text[:self.left])
            self.left -= len(text)
            if self.left <= 0:
                self.stream.write(f"\n[the law's output past {self.most} characters is not "
                                  f"kept]\n")
        return len(text)

    def __getattr__(self, name):
        return getattr(self.stream, name)


def _end_with_the_grader():
    """A worker ends when the grader does, even SIGKILLed (a CI or Gradescope limit): it is
    in a session of its own (so that a timeout kills what its law started), which the
    grader's end no longer reaches. Linux: the kernel's parent-death signal; elsewhere a
    thread that watches the parent (a law in compiled code releases the GIL)."""
    parent = os.getppid()
    try:
        import ctypes
        libc = ctypes.CDLL(None)
        if libc.prctl(1, signal.SIGKILL, 0, 0, 0) == 0:       # PR_SET_PDEATHSIG
            if os.getppid() != parent:                        # (it ended meanwhile)
                os._exit(1)
            return
    except (OSError, AttributeError, TypeError):     # (no prctl: macOS, Windows)
        pass
    import threading

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _worker(argv):
    """Grade the tasks of one submission, reporting progress to ``--progress`` (see _Apart);
    ``--recordings DIR``: save each task's recording there as TASK.npz."""
    import argparse
    p = argparse.ArgumentParser(prog="python -m pumasim.grade")
    p.add_argument("--worker", action="store_true")
    p.add_argument("--progress", required=True)
    p.add_argument("--criteria")
    p.add_argument("--task", required=True)
    p.add_argument("--recordings")
    p.add_argument("--tmp")
    p.add_argument("submission")
    a = p.parse_args(argv)
    _end_with_the_grader()
    sys.stderr = _Capped(sys.stderr)        # (a law printing 100 kB a tick wrote 300 MB)
    crit = load_criteria(a.criteria)
    me = os.getpid()
    with open(a.progress, "a", encoding="utf-8") as fh, \
            tempfile.TemporaryDirectory(prefix="pumasim-grade-", dir=a.tmp) as tmp:
        def say(**d):
            if os.getpid() == me:           # (a process the law forked says nothing)
                fh.write(json.dumps(d) + "\n")
                fh.flush()
        try:
            laws, defined = _prepare(a.submission, tmp, crit)
        except Exception as e:
            say(error=_reason(e))
            return 0
        say(defined=sorted(defined))
        for t in a.task.split(","):
            say(start=t)
            r = _grade_task(laws, t, defined, crit, keep_recordings=bool(a.recordings))
            if a.recordings and r.recording is not None and len(r.recording):
                r.recording.save(Path(a.recordings) / f"{t}.npz")
            say(result=r.as_dict())
    return 0


if __name__ == "__main__":
    sys.exit(_worker(sys.argv[1:]))
