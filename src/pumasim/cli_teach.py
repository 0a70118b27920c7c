"""The teaching sub-commands of ``pumasim``: ``derive``, ``check`` and ``grade``.

``cli.build_parser`` calls :func:`add_subcommands`; the handlers return the exit status
(0 all good, 1 a wrong answer or a failed criterion, 2 a wrong argument via the CLI's
ValueError handling).
"""
from __future__ import annotations

import json
import math
import os
import re
import sys
from pathlib import Path

__all__ = ["add_subcommands"]


def _cmd_derive(a):
    from .symbolic import derive
    d = derive(a.robot, simplify=not a.no_simplify)
    what = a.what or ",".join(["T", "T_0E", "F", "J"] + (["M", "C", "G"] if d.planar else []))
    if a.latex:
        text = d.latex(what)
    elif a.mathml:
        text = d.mathml(what)
    else:
        text = d.pretty(what)
    print(text)
    if a.params:
        print("\nparameters (the model's values):")
        for s, v in d.params.items():
            print(f"  {s} = {v:g}")
    return 0


# the suffixes of an answer file: a word with one of them that names no file is refused as a
# missing file (not read as a matrix)
ANSWER_SUFFIXES = (".txt", ".py", ".json", ".tex", ".md", ".m", ".csv")


def _read_answer(text):
    """The answer: stdin for '-', the file if ``text`` names one, else the text itself (a
    matrix such as '[[0.4115*c1, ...]]'). A path-like word with an answer file's suffix that
    names no file is an error."""
    if text == "-":
        return sys.stdin.read()
    if os.path.isfile(text):                       # (False, not an error, for a long text)
        return Path(text).read_text()
    if os.path.splitext(text)[1].lower() in ANSWER_SUFFIXES and \
            re.fullmatch(r"[\w./\\~:-]+", text):
        raise FileNotFoundError(f"no answer file {text!r}")
    return text                                    # the matrix itself on the command line


def _cmd_check(a):
    from .symbolic import check
    res = check(a.robot, a.what, _read_answer(a.answer), tol=a.tol)
    print(json.dumps(res.as_dict(), indent=2) if a.json else res)
    return 0 if res.ok else 1


def _grade_files(a, crit, tasks):
    """The submissions to grade (None: the built-in laws), the arguments checked."""
    for t in tasks or ():
        if t not in crit["task"]:
            raise ValueError(f"--task {t!r}: not a task of the criteria "
                             f"({', '.join(crit['task'])})")
    files = ([None] if a.builtin else []) + list(a.submissions)
    if not files:
        raise ValueError("give one or more submissions (law files .py or notebooks .ipynb), "
                         "or --builtin for the built-in laws")
    if None in files and len(files) > 1:
        raise ValueError("--builtin grades the built-in laws alone")
    if a.jobs is not None and a.jobs < 1:
        raise ValueError(f"--jobs must be a number of processes >= 1, got {a.jobs}")
    missing = [f for f in files if f is not None and not os.path.isfile(f)]
    if missing:
        raise FileNotFoundError(f"no submission file {missing[0]!r}" + (
            f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    if len(files) > 1 and (a.gradescope or a.html):
        raise ValueError("--gradescope and --html grade one submission at a time")
    if a.timeout is not None and not (0 < a.timeout < math.inf):
        raise ValueError(f"--timeout must be a number of seconds > 0, got {a.timeout:g}")
    if a.timeout is not None and files == [None]:
        raise ValueError("--timeout is for submission files: --builtin grades the built-in "
                         "laws in this process")
    return files


def _write_one(a, g):
    """One submission's table, and its --html and --gradescope files."""
    from . import grade as gr
    from .recording import write_text
    print(gr.table(g))
    if a.html:
        print(f"wrote {gr.write_html(g, a.html)}")
    if a.gradescope:
        write_text(a.gradescope, json.dumps(gr.gradescope(g), indent=2))
        print(f"wrote {a.gradescope}")


def _cmd_grade(a):
    from . import grade as gr
    from .recording import write_text
    tasks = [t.strip() for t in a.task.split(",") if t.strip()] if a.task else None
    crit = gr.load_criteria(a.criteria)
    files = _grade_files(a, crit, tasks)
    if files == [None]:
        grades = [gr.grade_file(None, crit, tasks, keep_recordings=bool(a.html))]
    else:
        # each submission in worker processes: a law that hangs, crashes or ends its process
        # fails its task only, and the results (Gradescope's too) are still written
        grades = gr.grade_apart(files, a.criteria, tasks, jobs=a.jobs,
                                timeout=300.0 if a.timeout is None else a.timeout,
                                keep_recordings=bool(a.html))
    results = [g.as_dict() for g in grades]
    if len(grades) == 1:
        _write_one(a, grades[0])
    else:
        print(gr.summary_table(results))
    if a.json:
        write_text(a.json, json.dumps(results[0] if len(results) == 1 else results, indent=2))
        print(f"wrote {a.json}")
    return 0 if all(d["passed"] for d in results) else 1


def add_subcommands(sub):
    """Add ``derive``, ``check`` and ``grade`` to the ``pumasim`` sub-parsers."""
    s = sub.add_parser("derive", help="print the symbolic frames, F, J (and M, C, G) of a robot")
    s.add_argument("robot", help="robot name or model file (.toml, .prm)")
    s.add_argument("--what", help="comma separated: T (all adjacent), T01.., T_0E, F, J, "
                   "J_geometric, M, C, G (default: all)")
    fmt = s.add_mutually_exclusive_group()
    fmt.add_argument("--latex", action="store_true", help="LaTeX instead of plain text")
    fmt.add_argument("--mathml", action="store_true", help="MathML instead of plain text")
    s.add_argument("--params", action="store_true", help="also list the parameter values")
    s.add_argument("--no-simplify", action="store_true",
                   help="skip the trigonometric simplification (fast for 6-joint arms)")
    s.set_defaults(fn=_cmd_derive)
    s = sub.add_parser("check", help="check a matrix of yours against the derivation")
    s.add_argument("robot", help="robot name or model file")
    s.add_argument("what", help="T_0E, F, J, J_geometric, M, C, G, or T01, T12, ... T3E")
    s.add_argument("answer", help="a file with the matrix ('[[...], ...]', symbols q1 L1 ..., "
                   "c1 = cos q1, s12 = sin(q1 + q2)), '-' for stdin, or the matrix itself")
    s.add_argument("--tol", type=float, default=1e-9, help="relative tolerance (default 1e-9)")
    s.add_argument("--json", action="store_true", help="the result as JSON")
    s.set_defaults(fn=_cmd_check)
    s = sub.add_parser("grade", help="grade control-law submissions on the course's tasks")
    s.add_argument("submissions", nargs="*", help="law files (.py) or notebooks (.ipynb)")
    s.add_argument("--builtin", action="store_true", help="grade the built-in laws")
    s.add_argument("--task", help="comma separated tasks (default: the criteria's); a task "
                   "named here fails when the submission does not define it")
    s.add_argument("--criteria", help="criteria TOML (default: the course's)")
    s.add_argument("--json", help="write the results as JSON")
    s.add_argument("--html", help="write index.html and plots into this folder")
    s.add_argument("--gradescope", help="write Gradescope's results.json")
    s.add_argument("--jobs", type=int, default=None, help="parallel processes (default: CPUs)")
    s.add_argument("--timeout", type=float, default=None,
                   help="seconds a task may run (and the file take to load) in its worker "
                   "process before it fails as timed out (default 300)")
    s.set_defaults(fn=_cmd_grade)
