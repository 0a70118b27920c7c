"""Closed-form dynamics of planar arms, generated from the symbolic derivation and compiled.

For a planar arm (every joint axis parallel: the course's puma3, a planar arm from a DH
table) :mod:`pumasim.symbolic` derives the mass matrix A(q), the Coriolis and centrifugal
torques B(q, dq) and gravity G(q) in closed form. This module turns them, with the model's
numbers substituted, into straight-line code (common subexpressions shared, sines and cosines
of single joint angles only) that numba compiles: for puma3 about 130 operations and 6 sines
and cosines, against the 4x4 chain, the spatial inertias, the CRBA and the RNEA of the
general kernels (:func:`pumasim._kernels.crba`, :func:`~pumasim._kernels.rnea`), which is
about 6 times the time. The servo loop's physics calls it in each evaluation of the
dynamics: the 4 RK4 stages of a tick, and the stiction test's.

Nothing here is a second implementation of the dynamics: the code is printed from the
derivation, and before it is kept it is checked against the general kernels at random
states (:func:`check`; code that differs by more than :data:`TOLERANCE` of the entries' size
is refused, and the general kernels run). Generating takes sympy a few seconds, once per
model and machine: the generated source is kept in a cache folder (:func:`cache_dir`) under a
key of the model's numbers, of this code and of numba's and sympy's versions (:func:`key`),
and numba caches its compilation (in its own cache); a refused model is kept as one line
saying why. ``PUMASIM_CLOSED_FORM=0`` turns it off (every robot runs the general kernels).
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

VERSION = 1               # of the generated code: part of the key
TOLERANCE = 1e-10         # relative to the entries' size (check), at the checked states
MAX_DOF = 4               # sympy takes 21 s for 5 planar joints, 50 s for 6: no gain left
_LOADED = {}              # key -> the compiled function, or None (not planar / refused)
_WHY = {}                 # key -> why there is none
_LOCK = threading.Lock()


def signature():
    """The compiled function's signature: ``dynamics(q, dq, A, h, G)`` writes the mass matrix
    into A (n, n), B + G into h (n,) and G into G (n,)."""
    from numba import types
    v, M = types.float64[::1], types.float64[:, ::1]
    return types.none(v, v, M, v, v)


def enabled():
    """False when ``PUMASIM_CLOSED_FORM`` is 0, false, no or off (any case)."""
    v = os.environ.get("PUMASIM_CLOSED_FORM", "1").strip().lower()
    return v not in ("0", "false", "no", "off")


def key(K):
    """The key of a packed model (:func:`pumasim._kernels.pack`): its numbers, VERSION and
    the code that generates and checks it (a changed derivation or kernel is a new key)."""
    h = hashlib.sha256(f"pumasim closed form {VERSION}".encode())
    h.update(_code_hash())
    h.update(_versions().encode())
    for a in K:
        a = np.asarray(a)
        h.update(repr((a.shape, str(a.dtype))).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:24]


@functools.cache
def _versions():
    """numba's and sympy's versions (without importing sympy): a new one derives again."""
    from importlib import metadata
    out = []
    for name in ("numba", "sympy"):
        try:
            out.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(f"{name} -")
    return ", ".join(out)


@functools.cache
def _code_hash():
    here = Path(__file__).parent
    h = hashlib.sha256()
    for name in ("_closedform.py", "symbolic.py", "_kernels.py", "model.py", "robot.py"):
        try:
            h.update((here / name).read_bytes())
        except OSError:
            h.update(name.encode())
    return h.digest()


def source(model):
    """The Python source of ``dynamics(q, dq, A, h, G)`` for a planar model (None for any
    other), printed from :class:`pumasim.symbolic.Derivation`'s M, B and G."""
    import sympy as sp
    from sympy.printing.pycode import PythonCodePrinter

    from .symbolic import derive
    d = derive(model)
    if not d.planar:
        return None
    n = d.n
    # (a float angle, alpha = 3.14159..., can leave imaginary parts of 1e-20 in the products:
    # rounding, dropped; the check against the general kernels has the last word)
    exprs = [sp.expand_trig(e.subs(d.params)).xreplace({sp.I: 0})
             for e in list(d.M) + list(d.B) + list(d.G)]
    reps, out = sp.cse(exprs, symbols=sp.numbered_symbols("c"))

    class Printer(PythonCodePrinter):
        def _print_Float(self, e):                  # every bit of the double
            return repr(float(e))

        def _print_Pow(self, e, rational=False):
            b, x = e.args
            if x == 2:
                s = self._print(b)
                return f"({s} * {s})"
            return super()._print_Pow(e, rational)
    pr = Printer({"fully_qualified_modules": True})
    lines = ["# generated by pumasim._closedform from pumasim.symbolic: do not edit",
             "import math", "", "",
             "def dynamics(q, dq, A, h, G):"]
    lines += [f"    {q} = q[{j}]" for j, q in enumerate(d.q)]
    lines += [f"    {v} = dq[{j}]" for j, v in enumerate(d.dq)]
    lines += [f"    {s} = {pr.doprint(v)}" for s, v in reps]
    for k in range(n * n):
        lines.append(f"    A[{k // n}, {k % n}] = {pr.doprint(out[k])}")
    for j in range(n):
        lines.append(f"    G[{j}] = {pr.doprint(out[n * n + n + j])}")
        lines.append(f"    h[{j}] = {pr.doprint(out[n * n + j])} + G[{j}]")
    return "\n".join(lines) + "\n"


def cache_dir():
    """Where the generated sources are kept: ``$NUMBA_CACHE_DIR/pumasim-closed-form`` when
    numba's cache is moved, else the user's cache folder (``$XDG_CACHE_HOME`` or
    ``~/.cache``, ``%LOCALAPPDATA%`` on Windows, ``~/Library/Caches`` on macOS) +
    ``pumasim/closed-form``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / "pumasim-closed-form"
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        base = Path(os.environ["LOCALAPPDATA"])
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "pumasim" / "closed-form"


def _write(path, text):
    """Keep ``text`` at ``path``, whole or not at all (pumasim.recording's atomic write:
    another process may write it too); the folder is made first."""
    from .recording import write_text
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, text)


REFUSED = "# refused: "     # the first line of a kept file whose code is not used
_END = "# end "             # the last line of a kept file: the sha256 of the lines above


def _sealed(text):
    return f"{text}{_END}{hashlib.sha256(text.encode()).hexdigest()}\n"


def _read_kept(path):
    """The text of the kept file ``path`` without its seal, or None: no file, or one that is
    not whole (its last line is not the sha256 of the rest)."""
    try:
        data = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    body, sep, last = data.rstrip("\n").rpartition("\n" + _END)
    if not sep or hashlib.sha256((body + "\n").encode()).hexdigest() != last.strip():
        return None
    return body + "\n"


_SECONDS = {1: 1, 2: 1, 3: 4, 4: 7}         # sympy's time by joint count (2 cores, measured)


class _Transient(Exception):
    """A derivation that failed for a reason of this process (memory, a missing module): not
    kept, so that the next process tries again."""


def _generate(robot):
    """The code of ``robot``, checked against the general kernels as plain Python; refused
    code (or a derivation that failed) is one line saying why."""
    from ._warm import say
    say(f"deriving the closed-form dynamics of {robot.model.name} once (sympy, about "
        f"{_SECONDS.get(robot.dof, 10)} s)")
    try:
        text = source(robot.model)
        if text is None:
            return REFUSED + "the symbolic derivation gives no dynamics for it\n"
        ns = {}
        exec(compile(text, "<pumasim closed form>", "exec"), ns)
        err = check(ns["dynamics"], robot)
    except (ImportError, MemoryError, RecursionError) as e:
        raise _Transient(f"its derivation failed ({type(e).__name__}: {e})") from e
    except Exception as e:                      # (kept: the next process does not retry)
        return REFUSED + f"its derivation failed ({type(e).__name__}: {e})\n"
    if not err <= TOLERANCE:
        return (REFUSED + f"it differs from the general kernels by {err:.1e} (relative to the "
                f"entries' size), over {TOLERANCE:g}\n")
    return text


def _take(lock):
    """Take the cross-process ``lock`` (a file holding the taker's process id): True, or
    False when another live process holds it. A lock whose process is gone, or that is
    older than two minutes, is taken over."""
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            if not _stale(lock):
                return False
            try:
                os.unlink(lock)
            except OSError:
                return False
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return True
    return False


def _stale(lock):
    try:
        if time.time() - lock.stat().st_mtime > 120.0:
            return True
        pid = int(lock.read_text() or 0)
    except (OSError, ValueError):
        return False               # (being written: not stale)
    if not pid or pid == os.getpid():
        return pid == os.getpid()
    if sys.platform == "win32":
        return False               # (no cheap test there: the age alone)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        pass
    return False


def _kept(robot, path):
    """The kept text for ``robot`` at ``path``: read, or generated and kept (one process at a
    time: while another live process generates it, this one waits for its file, up to a
    minute, and says so). Returns (text, path), path None when the text could not be kept
    (it is then compiled in memory)."""
    text = _read_kept(path)
    if text is not None:
        return text, path
    lock = path.with_suffix(".lock")
    mine = False
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        mine = _take(lock)
        if not mine:
            from ._warm import say
            say(f"waiting for another process that derives the closed-form dynamics of "
                f"{robot.model.name}")
            t0 = time.monotonic()
            while time.monotonic() - t0 < 60.0 and lock.exists() and not _stale(lock):
                time.sleep(0.05)
            mine = _take(lock)
        text = _read_kept(path)         # (another process may have kept it meanwhile)
        if text is not None:
            return text, path
    except OSError:
        pass
    try:
        text = _generate(robot)
        try:
            _write(path, _sealed(text))
            return text, path
        except OSError as e:
            from ._warm import say
            say(f"could not keep the closed-form dynamics in {path.parent} "
                f"({type(e).__name__}: {e}): this process only")
            return text, None
    finally:
        if mine:
            try:
                os.unlink(lock)
            except OSError:
                pass


def _compile(text, path, k):
    """numba's compilation of the kept code ``text`` (from ``path``, in numba's cache; in
    memory when path is None)."""
    from numba import njit
    name = f"pumasim_closed_form_{k}"
    if path is None:
        ns = {}
        exec(compile(text, f"<{name}>", "exec"), ns)
        fn, cache = ns["dynamics"], False
    else:
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        sys.modules[name] = mod
        fn, cache = mod.dynamics, True
    return njit(signature(), cache=cache, nogil=True, error_model="numpy",   # (compiled, or
                fastmath={"contract"})(fn)                                  # loaded, here)


def check(fn, robot, states=4, seed=0):
    """The largest difference of ``fn``'s A, B + G and G from the general kernels' at random
    states: A's relative to A's largest entry, h's and G's to the largest of theirs and A's
    (``states`` states in the joint range)."""
    rng = np.random.default_rng(seed)
    n = robot.dof
    worst = 0.0
    A, h, G = np.empty((n, n)), np.empty(n), np.empty(n)
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-3.0, 3.0, n)
        fn(q, dq, A, h, G)
        if not (np.isfinite(A).all() and np.isfinite(h).all() and np.isfinite(G).all()):
            return np.inf                       # (max() would pass a NaN over)
        rA, rG = robot.mass_matrix(q), robot.gravity(q)
        rh = robot.bias(q, dq) + rG
        sA = max(float(np.abs(rA).max()), 1e-300)
        sh = max(sA, float(np.abs(rh).max()), float(np.abs(rG).max()))
        worst = max(worst, float(np.abs(A - rA).max()) / sA,
                    max(float(np.abs(h - rh).max()), float(np.abs(G - rG).max())) / sh)
    return worst


def closed_form(robot):
    """The compiled closed-form dynamics of ``robot`` (:func:`signature`), or None: not a
    planar arm of at most MAX_DOF joints, ``PUMASIM_CLOSED_FORM=0``, or refused
    (:func:`why_not` says which)."""
    if not enabled():
        return None
    k = _key_of(robot)
    got = _LOADED.get(k, False)
    if got is not False:
        return got
    with _LOCK:
        if k not in _LOADED:
            _LOADED[k] = _build(robot, k)
        return _LOADED[k]


def _key_of(robot):
    code = _code_hash()           # (kept with the key: a Robot pickled by another version)
    got = robot.__dict__.get("_closed_form_key")
    if got is None or got[0] != code:
        got = robot.__dict__["_closed_form_key"] = (code, key(robot.kernel_model))
    return got[1]



def _build(robot, k):
    """Load the kept code of ``robot`` (generated and checked on first use). None (and
    _WHY[k]) when there is none."""
    from .robot import axis_signs
    if axis_signs(robot) is None:              # (no sympy for the others)
        _WHY[k] = "not a planar arm (its joint axes are not all parallel)"
        return None
    if robot.dof > MAX_DOF:
        _WHY[k] = (f"{robot.dof} joints: derived for at most {MAX_DOF} (sympy's time grows "
                   f"fast, and the general kernels are as fast beyond)")
        return None
    try:
        text, path = _kept(robot, cache_dir() / f"dyn_{k}.py")
    except _Transient as e:
        _WHY[k] = str(e)
        return None
    if text.startswith(REFUSED):
        _WHY[k] = text[len(REFUSED):].strip()
        return None
    try:
        return _compile(text, path, k)
    except Exception as e:            # (checked as Python, refused by numba: kept so)
        why = f"numba does not compile its code ({type(e).__name__}: {str(e)[:200]})"
        if path is not None:
            try:
                _write(path, _sealed(REFUSED + why + "\n"))
            except OSError:
                pass
        _WHY[k] = why
        return None


def why_not(robot):
    """Why ``robot`` runs the general kernels (None when it has closed-form dynamics)."""
    if not enabled():
        return f"PUMASIM_CLOSED_FORM={os.environ.get('PUMASIM_CLOSED_FORM', '').strip()}"
    if closed_form(robot) is not None:
        return None
    return _WHY.get(_key_of(robot))
