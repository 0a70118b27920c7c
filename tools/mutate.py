"""Mutation testing: apply each one-line mutant of tools/mutants.py to a copy of the tree and run
the test suite on it; a mutant the suite does not fail on is a survivor.

    python tools/mutate.py                  # every mutant, report of survivors
    python tools/mutate.py --list           # the mutants
    python tools/mutate.py --only law: physics:   # mutants whose name starts with these
    python tools/mutate.py --json mutants.json

How: the last commit (``--worktree``: the working tree as it is) is copied once to a fixed scratch folder; the
unmutated copy runs the suite first (it must pass) and so fills a numba cache. Each mutant is
then applied to the copy, and the suite runs with ``-x`` (stop at the first failure: a killed
mutant costs seconds), the pinning tests first (a pytest run of their own), then the rest,
with the copy's ``src`` first on the path.
A mutant of a compiled-kernel file gets an empty numba cache (numba's cache does not notice a
change in a callee of another file), the others a copy of the warm one. The original file is
restored after each mutant. On demand, not in CI: every kernel mutant recompiles (about 30 s).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from mutants import MUTANTS  # noqa: E402

KERNEL_FILES = {"src/pumasim/_kernels.py", "src/pumasim/_simkernels.py"}
# the fast, sharp tests first: a killed mutant usually stops in seconds
FIRST = ["tests/test_pins_model.py", "tests/test_pins_formats.py", "tests/test_pins_physics.py",
         "tests/test_modes.py", "tests/test_settings.py", "tests/test_ik_branches.py",
         "tests/test_compiled_laws.py", "tests/test_pins_laws.py"]


def apply(text, mutant):
    name, _, old, new, *nth = mutant
    count = text.count(old)
    if count == 0:
        raise SystemExit(f"mutant {name!r}: its text is no longer in the file: {old!r}")
    if not nth and count > 1:
        raise SystemExit(f"mutant {name!r}: its text occurs {count} times; give which")
    k = nth[0] if nth else 1
    if k > count:
        raise SystemExit(f"mutant {name!r}: occurrence {k} of {count}")
    i = -1
    for _ in range(k):
        i = text.index(old, i + 1)
    return text[:i] + new + text[i + len(old):]


def valid(mutant, text):
    """A mutant must leave its file valid (Python that compiles, JSON and TOML that parse): a
    syntax error is not a kill."""
    import tomllib
    check = {".py": lambda t: compile(t, mutant[1], "exec"), ".json": json.loads,
             ".toml": tomllib.loads}.get(Path(mutant[1]).suffix)
    if check is not None:
        try:
            check(text)
        except (SyntaxError, ValueError) as e:
            raise SystemExit(f"mutant {mutant[0]!r} makes {mutant[1]} invalid: {e}")
    return text


def run_suite(tree, cache, timeout, stages):
    """Run the test stages in turn (each a list of pytest arguments), stopping at the first
    that fails: the pinning tests first, so that a killed mutant costs seconds (one pytest
    call over overlapping paths would not do: pytest 8 collects ``tests`` in its own order)."""
    total, out = 0.0, ""
    for tests in stages:
        code, o, dt = _run_pytest(tree, cache, timeout - total, tests)
        total += dt
        out += o
        if code != 0:
            return code, out, total
    return 0, out, total


def _run_pytest(tree, cache, timeout, tests):
    env = dict(os.environ, PYTHONPATH=str(tree / "src") + os.pathsep + str(tree / "tests"),
               NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    env.pop("PUMASIM_REQUIRE_BROWSER", None)
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p",
           "no:randomly",
           "--import-mode=importlib", *tests]
    t0 = time.time()
    try:
        p = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True,
                           timeout=timeout)
        out = p.stdout + p.stderr
        code = p.returncode
    except subprocess.TimeoutExpired as e:
        out, code = (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) \
            else (e.stdout or ""), "timeout"
    return code, out, time.time() - t0


def first_failure(out):
    for line in out.splitlines():
        if line.startswith(("FAILED", "ERROR")):
            return line[:160]
    return out.strip().splitlines()[-1][:160] if out.strip() else ""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--only", nargs="*", default=None, help="name prefixes to run")
    ap.add_argument("--scratch", default=str(Path(os.environ.get("TMPDIR", "/tmp")) /
                                             "pumasim-mutate"))
    ap.add_argument("--timeout", type=float, default=1200, help="seconds per suite run")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--rev", default="HEAD", help="the commit to mutate (default HEAD)")
    ap.add_argument("--worktree", action="store_true",
                    help="mutate the working tree as it is (default: the last commit)")
    ap.add_argument("--tests", nargs="*", default=None,
                    help="test paths (default: the pinning tests, then tests/ and src/)")
    a = ap.parse_args(argv)
    todo = [m for m in MUTANTS if a.only is None or any(m[0].startswith(p) for p in a.only)]
    if a.list:
        for m in todo:                   # every mutant applies to the working tree
            valid(m, apply((ROOT / m[1]).read_text(), m))
        for m in todo:
            print(f"{m[0]:60s} {m[1]}")
        return 0
    stages = [a.tests] if a.tests else \
        [FIRST, ["tests", "src/pumasim", *(f"--ignore={f}" for f in FIRST)]]
    scratch = Path(a.scratch)
    tree, warm = scratch / "tree", scratch / "cache-warm"
    shutil.rmtree(scratch, ignore_errors=True)
    tree.mkdir(parents=True)
    if a.worktree:
        shutil.rmtree(tree)
        shutil.copytree(ROOT, tree, ignore=shutil.ignore_patterns(
            ".git", "__pycache__", "*.egg-info", "pumasim-report", ".pytest_cache",
            ".hypothesis"))
    else:                                # the committed tree: what lands
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", a.rev],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    for m in todo:                       # every mutant applies, and is still Python
        valid(m, apply((tree / m[1]).read_text(), m))
    probe = subprocess.run([sys.executable, "-c", "import pumasim; print(pumasim.__file__)"],
                           env=dict(os.environ, PYTHONPATH=str(tree / "src")),
                           capture_output=True, text=True, cwd=tree)
    if not probe.stdout.strip().startswith(str(tree)):
        raise SystemExit(f"the copy's pumasim is not the one imported: {probe.stdout}"
                         f"{probe.stderr}")
    print(f"baseline: the unmutated copy ({len(todo)} mutants to try) ...", flush=True)
    code, out, dt = run_suite(tree, warm, a.timeout, stages)
    if code != 0:
        print(out[-3000:])
        raise SystemExit(f"the unmutated tree fails its own suite ({code}): fix that first")
    print(f"baseline passes ({dt:.0f} s)", flush=True)
    # the mutants that reuse the warm cache first: they cost seconds, the kernel ones minutes
    todo.sort(key=lambda m: m[1] in KERNEL_FILES)
    results = []
    for i, m in enumerate(todo, 1):
        name, rel = m[0], m[1]
        path = tree / rel
        orig = path.read_text()
        cache = scratch / f"cache-{i}"
        if rel not in KERNEL_FILES:
            shutil.copytree(warm, cache)
        try:
            path.write_text(apply(orig, m))
            code, out, dt = run_suite(tree, cache, a.timeout, stages)
        finally:
            path.write_text(orig)
            shutil.rmtree(cache, ignore_errors=True)
        verdict = "killed" if code not in (0, "timeout") else \
            ("timeout" if code == "timeout" else "SURVIVED")
        results.append({"name": name, "file": rel, "verdict": verdict, "seconds": round(dt, 1),
                        "by": first_failure(out) if verdict == "killed" else ""})
        print(f"[{i}/{len(todo)}] {verdict:8s} {dt:6.0f} s  {name}  "
              f"{results[-1]['by']}", flush=True)
    killed = sum(r["verdict"] == "killed" for r in results)
    survivors = [r["name"] for r in results if r["verdict"] != "killed"]
    print(f"\n{killed} of {len(results)} mutants killed")
    for s in survivors:
        print(f"  survived: {s}")
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1) + "\n")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
