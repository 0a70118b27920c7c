"""User control laws at compiled speed.

A law file's functions (``def proj2(state): return tau``) that numba can compile run inside
the compiled servo loop. The loop is compiled once (and cached); it takes the law as a
first-class function of one fixed signature, ``int64(float64[::1] state, float64[::1] tau)``,
so loading a law compiles only the law (a second or two), never the loop.

Each tick the loop writes the servo state into one flat float64 buffer (fields and order:
``_simkernels.STATE_FIELDS``); the wrapper generated here views that buffer as a named tuple
with the same members as the Python :class:`~pumasim.sim.ServoState` (t, dt, mode_time, q,
dq, qd, dqd, ddqd, x, dx, xd, dxd, ddxd, J, Jx, A, B, G, Lambda, mu, p, kp, kv, qmin, qmax,
dqmax, ddqmax, taumax, dxmax, ddxmax, wmax, sbound and ``data``, 64 floats that the law may
write and that persist while the mode runs), calls the user's function and copies its torque
back. A law that raises, returns a wrong shape or a non-finite torque returns a code instead;
the simulator then runs the same law in Python at that state to report the real error.

A, B and Lambda, mu, p cost time: the loop computes them only when the law file reads them
(``state.A`` ...), as found in the file's code.
"""
from __future__ import annotations

import collections
import contextlib
import warnings
import types as pytypes
from pathlib import Path

import numpy as np
from numba.core import types as nbtypes
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.extending import intrinsic

from . import _simkernels as sk
from ._signals import interrupts_when_safe, signals_held

__all__ = ["CompiledLaw", "LawCompileError", "compile_law", "layout", "DATA_SIZE",
           "builtin_law"]

# run_ticks takes its parts as first-class functions on purpose: numba's warning that they
# are experimental says nothing a user can act on. A filter of this one message for the
# process (a context manager alone is not thread-safe: Dask's threads leaked it), and
# _no_first_class_warning where the loop's type is built or compiled (for callers that
# reset the filters, as pytest does around each test)
warnings.filterwarnings("ignore", ".*First-class function type feature is experimental",
                        NumbaExperimentalFeatureWarning)


@contextlib.contextmanager
def _no_first_class_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        yield

DATA_SIZE = 64
CompiledState = collections.namedtuple("CompiledState", sk.STATE_FIELDS)
FAIL_RAISED, FAIL_SHAPE, FAIL_NONFINITE = 1, 2, 3
FAILURES = {FAIL_RAISED: "raised an exception", FAIL_SHAPE: "returned a torque of the wrong "
            "shape", FAIL_NONFINITE: "returned a non-finite torque"}


class LawCompileError(ValueError):
    """numba could not compile the law (the message says why)."""


# numba's words for what students' laws do most, and what they mean for a law
_UNTYPED = r"Untyped global name '([^']+)'"     # (a plain Python helper: see _reason)
_HINTS = (
    (r"getitem.*Literal\[str\]", "state.data is a dict only in Python: compiled, it is 64 "
                                  "floats (state.data[0] ...)"),
    (r"Unknown attribute .* of type none", "a path through the law returns None (each must "
                                           "return the torque)"),
    (_UNTYPED, "it uses {0}, which numba cannot compile (a Python "
                                       "object, or a module other than numpy and math)"),
    (r"Use of unsupported NumPy function '([^']+)'", "numba has no {0}"),
)


def _reason(e, fn=None):
    """numba's reason, in a line: what it means for a law when it is a usual case, then
    numba's first words (its type listings cut), and where in the file, if it says. ``fn``:
    the law (its globals tell a plain Python helper from another Python object)."""
    import re
    import types
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e)).strip()
    lines = [ln.strip() for ln in text.splitlines()
             if ln.strip() and not ln.startswith("Failed in")]
    why = " ".join(lines[:2]) if lines and lines[0].endswith(":") else \
        (lines[0] if lines else type(e).__name__)
    why = re.sub(r"CompiledState\([^)]*\)", "CompiledState", why)
    if len(why) > 300:
        why = why[:300] + " ..."
    m = re.search(_UNTYPED, text)
    g = getattr(fn, "__globals__", {}).get(m.group(1)) if m else None
    if isinstance(g, types.FunctionType):
        why = (f"it calls {m.group(1)}, a plain Python function: a compiled law calls only "
               f"numba functions, so decorate {m.group(1)} with @numba.njit (from numba "
               f"import njit), or the law runs in Python (numba: {why})")
    else:
        for pattern, hint in _HINTS:
            m = re.search(pattern, text)
            if m:
                why = f"{hint.format(*m.groups())} (numba: {why})"
                break
    at = re.search(r'File "([^"<]+)", line (\d+)', text)
    return why + (f" [{Path(at.group(1)).name}, line {at.group(2)}]" if at else "")


def layout(n, m, mt, k):
    """(offsets (int64, in STATE_FIELDS order), shapes, total size) of the state buffer for
    n joints, m op-space coordinates, mt task rows and k gains per axis."""
    shapes = {"t": (), "dt": (), "mode_time": (), "q": (n,), "dq": (n,), "qd": (n,),
              "dqd": (n,), "ddqd": (n,), "x": (m,), "dx": (m,), "xd": (m,), "dxd": (mt,),
              "ddxd": (mt,), "J": (mt, n), "Jx": (m, n), "A": (n, n), "B": (n,), "G": (n,),
              "Lambda": (mt, mt), "mu": (mt,), "p": (mt,), "kp": (k,), "kv": (k,),
              "qmin": (n,), "qmax": (n,), "dqmax": (n,), "ddqmax": (n,), "taumax": (n,),
              "dxmax": (), "ddxmax": (), "wmax": (), "sbound": (), "data": (DATA_SIZE,)}
    off, pos = [], 0
    for name in sk.STATE_FIELDS:
        off.append(pos)
        pos += int(np.prod(shapes[name], dtype=int)) if shapes[name] else 1
    return np.array(off, np.int64), shapes, pos


def _names(fns):
    """Every attribute and global name the code of ``fns`` mentions, and that of the Python
    (or numba) functions it reaches: defined in it, named as globals wherever they come from
    (``from mylib import helper``), as attributes of modules it names (``mylib.helper``,
    ``pkg.sub.helper``), in its closures and default arguments. A function reached another
    way (stored in a tuple, a jitclass method) is not followed: see :func:`_needs`."""
    names = set()
    todo = []
    seen = set()

    def reach(v):
        v = getattr(v, "py_func", v)                  # a numba dispatcher's function
        if isinstance(v, pytypes.FunctionType):
            todo.append(v)
        return v
    for f in fns:
        reach(f)
    while todo:
        f = todo.pop()
        if id(f) in seen:
            continue
        seen.add(id(f))
        glob = getattr(f, "__globals__", {})
        for cell in f.__closure__ or ():
            try:
                reach(cell.cell_contents)
            except ValueError:                          # an empty cell
                pass
        for v in f.__defaults__ or ():
            reach(v)
        codes = [f.__code__]
        while codes:
            c = codes.pop()
            names |= set(c.co_names)
            codes += [k for k in c.co_consts if isinstance(k, pytypes.CodeType)]
            mods = []
            for g in c.co_names:
                v = reach(glob.get(g))
                if isinstance(v, pytypes.ModuleType):
                    mods.append(v)
            while mods:                                 # mylib.helper, pkg.sub.helper
                mod = mods.pop()
                for g in c.co_names:
                    v = reach(getattr(mod, g, None))
                    if isinstance(v, pytypes.ModuleType) and v is not mod and \
                            id(v) not in seen:
                        seen.add(id(v))
                        mods.append(v)
    return names


def _needs(fns):
    """Which costly members the law's file reads (its functions ``fns``): (A, B,
    Lambda / mu / p) as 0 / 1."""
    names = _names(fns)
    ops = bool(names & {"Lambda", "mu", "p"})
    return np.array(["A" in names, "B" in names, ops], np.int64)


class CompiledLaw:
    """A user law compiled for one robot and gain size: ``fn`` is the first-class function
    the loop calls, ``need`` what it reads, ``python`` the original function."""

    def __init__(self, python, fn, need, n, m, mt, k):
        self.python, self.fn, self.need = python, fn, need
        self.off, self.shapes, self.size = layout(n, m, mt, k)
        self.name = getattr(python, "__name__", "law")

    def __repr__(self):
        return f"<compiled law {self.name}>"


_COMPILED = {}          # (key, n, m, mt, k) -> CompiledLaw or LawCompileError


def compile_law(fn, robot, k, siblings=(), key=None):
    """Compile ``fn(state) -> tau`` for the loop (robot's n, m, m_task; k gains per axis;
    ``siblings``: the other functions of its file, which it may call). Raises
    :class:`LawCompileError` with numba's reason when it cannot be compiled.

    ``key`` (the law file's path and a hash of its content, and the law's name): a file
    loaded again unchanged in the same process reuses what was compiled (or refused)."""
    ck = None if key is None else (key, robot.dof, robot.m, robot.m_task, k)
    if ck is not None and ck in _COMPILED:
        got = _COMPILED[ck]
        if isinstance(got, LawCompileError):
            raise got
        return CompiledLaw(fn, got.fn, got.need, robot.dof, robot.m, robot.m_task, k)
    try:
        out = _compile_law(fn, robot, k, siblings)
    except LawCompileError as e:
        if ck is not None:
            _COMPILED[ck] = e
        raise
    if ck is not None:
        _COMPILED[ck] = out
    return out


@contextlib.contextmanager
def _all_bounds_checked():
    """numba's bounds checks on for every function compiled meanwhile: a law's ``@njit``
    helpers compile (on first use) inside its compile, with their own options, and one that
    indexed past ``state.data`` segfaulted. A helper compiled before, elsewhere, stays as it
    was. (numba's process-wide switch: a kernel of pumasim compiling at the same moment on
    another thread would be checked too, a little slower, and cached apart.)"""
    from numba.core import config
    old = config.BOUNDSCHECK
    config.BOUNDSCHECK = 1
    try:
        yield
    finally:
        config.BOUNDSCHECK = old


def _compile_law(fn, robot, k, siblings):
    from numba import njit
    from numba.core.errors import NumbaError, UnsupportedBytecodeError
    n, m, mt = robot.dof, robot.m, robot.m_task
    off, shapes, _ = layout(n, m, mt, k)
    # every member an array over the buffer without a reference count (numba.carray of a
    # pointer into it: the buffer outlives the call): as views, the 23 members cost an
    # atomic reference-count pair each a tick, 8 % of a proj3 tick
    args = []
    for name, o in zip(sk.STATE_FIELDS, off):
        shp = shapes[name]
        if not shp:
            args.append(f"buf[{o}]")
        else:
            args.append(f"carray(_at(buf, {o}), {tuple(shp)})")
    src = (f"def law_wrapper(buf, out):\n"
           f"    st = CompiledState({', '.join(args)})\n"
           f"    try:\n"
           f"        tau = user(st)\n"
           f"    except Exception:\n"
           f"        return {FAIL_RAISED}\n"
           f"    if tau is None:\n"          # (a path without a return: numba's Optional)
           f"        return {FAIL_SHAPE}\n"
           f"    if tau.shape[0] != {n}:\n"
           f"        return {FAIL_SHAPE}\n"
           f"    for j in range({n}):\n"
           f"        v = float(tau[j])\n"
           f"        if not math.isfinite(v):\n"
           f"            return {FAIL_NONFINITE}\n"
           f"        out[j] = v\n"
           f"    return 0\n")
    try:
        # bounds checked: an index past a member (or past the law's 64 data floats) is an
        # IndexError, the law's failure (reported, the arm floats), as in Python; unchecked,
        # it read or wrote other memory (a segfault, a heap corruption, or a silent result)
        user = njit(fn, boundscheck=True)
        from numba import carray
        ns = {"CompiledState": CompiledState, "user": user, "math": __import__("math"),
              "carray": carray, "_at": _at}
        exec(compile(src, f"<compiled law {getattr(fn, '__name__', '?')}>", "exec"), ns)
        with _all_bounds_checked():     # (the law's own @njit helpers compile now too)
            wrapper = njit(LAW_SIG)(ns["law_wrapper"])
    except (NumbaError, UnsupportedBytecodeError) as e:   # (e.g. an import in the law)
        raise LawCompileError(f"numba cannot compile {getattr(fn, '__name__', fn)}: "
                              f"{_reason(e, fn)}") from None
    return CompiledLaw(fn, wrapper, _needs([fn, *siblings]), n, m, mt, k)


@intrinsic
def _at(typingctx, arr, offset):
    """``_at(buf, o)`` in compiled code: a pointer to ``buf[o]`` (a float64 array), for
    ``numba.carray``, which makes an array over it without a reference count."""
    sig = nbtypes.CPointer(nbtypes.float64)(arr, offset)

    def codegen(context, builder, signature, args):
        a = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.gep(a.data, [args[1]])
    return sig, codegen


def _signature():
    from numba import types
    A1 = types.float64[::1]
    return types.int64(A1, A1)


LAW_SIG = _signature()


def _no_law(buf, out):
    return 0


def _no_state(Kp, Lp, q, dq, t, mode_time, SPp, k, Wp):
    return False


def _no_control(Kp, Lp, SPp, k, q, dq, tau, xout, dxout, smin_out, Wp):
    return None


_PLACEHOLDERS = {}


def _placeholder(fn, sig=None):
    """A compiled stand-in for a first-class function the loop is given but never calls (a
    built-in law gets no user law and no servo state; a user law no built-in control): so
    that a first run compiles only what it runs."""
    got = _PLACEHOLDERS.get(fn.__name__)
    if got is None:
        from numba import njit
        opt = dict(cache=True, no_cpython_wrapper=True)
        got = _PLACEHOLDERS[fn.__name__] = (njit(sig, **opt) if sig else njit(**opt))(fn)
    return got


def builtin_law():
    """The placeholder the loop gets with a built-in law (never called)."""
    return _placeholder(_no_law, LAW_SIG)


def loop_functions(law=None, dyn=None):
    """run_ticks' first-class functions (its ``fns``, in the order of LOOP_FUNCTIONS): the
    user's compiled law, the servo state, the built-in control, the physics, the model's
    closed-form dynamics. ``law=None``: a built-in law runs (the user law and the servo
    state are stand-ins); otherwise ``law`` runs (the control is). ``dyn``: the robot's
    closed-form dynamics (pumasim._closedform.closed_form; the physics record's
    FLAG_CLOSED_FORM says whether it is called), None: a stand-in."""
    dyn = sk.no_dyn if dyn is None else dyn
    if law is None:
        return (builtin_law(), _placeholder(_no_state), sk.control, sk.physics_tick, dyn)
    return (law, sk.state_part, _placeholder(_no_control), sk.physics_tick, dyn)


def loop_signatures(K, P, L, SP, q, W):
    """The signatures run_ticks calls its first-class functions with, by name ("law",
    "state", "control", "physics"), from the types of run_ticks' own arguments (a mismatch
    is a typing error when the loop compiles, naming the call)."""
    from numba import typeof, types

    def row(a):                 # a row of a 2-D array, as run_ticks slices it
        return typeof(a[0])
    b1, f8, i8 = types.boolean, types.float64, types.int64
    pK, pP, pL, pSP, pW = (types.CPointer(typeof(r)) for r in (K, P, L, SP, W))
    tq = typeof(q)
    from ._closedform import signature
    dyn = signature()
    return {"law": LAW_SIG,
            "state": b1(pK, pL, tq, tq, f8, f8, pSP, i8, pW),
            "control": types.none(pK, pL, pSP, i8, tq, tq, row(W[22]), row(W[23]),
                                  row(W[23]), typeof(W[24]), pW),
            "physics": i8(pK, pP, tq, tq, row(W[22]), b1, pW, types.FunctionType(dyn)),
            "dyn": dyn}


def loop_type(K, P, L, SP, q, W):
    """The numba type of run_ticks' ``fns`` (:func:`loop_functions`)."""
    from numba import types
    sigs = loop_signatures(K, P, L, SP, q, W)
    with _no_first_class_warning():
        return types.Tuple(tuple(types.FunctionType(sigs[f]) for f in LOOP_FUNCTIONS))


LOOP_FUNCTIONS = ("law", "state", "control", "physics", "dyn")    # the order of ``fns``


_ENTRIES = {}
_RUN_LOCK = __import__("threading").Lock()


def _signature_of(args, slot, slot_type):
    import numba
    return tuple(slot_type() if i == slot else numba.typeof(a) for i, a in enumerate(args))


def compile_kernel(kernel, sig):
    """Compile ``kernel`` for ``sig`` (or load it from numba's cache), with no
    KeyboardInterrupt inside llvmlite (Ctrl-C waits for the end)."""
    with interrupts_when_safe(), _no_first_class_warning():
        kernel.compile(sig)


def entry(kernel, args, slot=None, slot_type=None):
    """Call a compiled kernel of the servo loop through its overload's entry point.

    The kernel is compiled (or loaded from numba's cache) once, for the types of the first
    call (the argument at ``slot``, first-class functions, typed ``slot_type()``), then called
    without numba's type dispatch: that would specialise the loop on each law, and
    dispatching these records costs milliseconds a call. The entry point trusts the types,
    so every record is built with fixed dtypes and layouts (``Simulator.physics_record``,
    ``law_record``, ``_setpoints``, ``pack``, ``work``); with ``PUMASIM_CHECK_TYPES=1`` (the
    test suite sets it) every call is checked against the compiled signature."""
    got = _entry_point(kernel, args, slot, slot_type)
    if _CHECK:
        want = _signature_of(args, slot, slot_type)
        if want != got[0]:
            bad = [(i, a, b) for i, (a, b) in enumerate(zip(want, got[0])) if a != b]
            raise TypeError(f"{kernel.__name__} argument types changed: {bad}")
    if slot is None:
        return got[1](*args)
    with signals_held():       # numba unboxes the first-class functions in Python: no
        return got[1](*args)   # handler may raise in there (it has crashed the interpreter)


def _entry_point(kernel, args, slot, slot_type):
    """(signature, entry point) of ``kernel`` for :func:`entry`, compiled on first use."""
    name = kernel.__name__
    got = _ENTRIES.get(name)
    if got is None:
        with _RUN_LOCK:
            if name not in _ENTRIES:
                from ._warm import announce, group_of
                announce(groups=group_of(kernel), kernels=(kernel,))    # (batches too)
                sig = _signature_of(args, slot, slot_type)
                compile_kernel(kernel, sig)
                _ENTRIES[name] = (sig, kernel.overloads[sig].entry_point)
            got = _ENTRIES[name]
    return got


def kernels_ready():
    """How many of the servo loop's kernels this process has compiled or loaded (it grows
    when a call of :func:`entry` compiled one)."""
    return len(_ENTRIES)


def run_loop(K, P, L, fns, SP, q, dq, t0, every, R, W):
    """``_simkernels.run_ticks``; ``fns``: :func:`loop_functions` (see :func:`entry`)."""
    args = (K, P, L, fns, SP, q, dq, t0, every, R, W)
    args = args[:3] + (_parts(fns, args),) + args[4:]
    return entry(sk.run_ticks, args, 3, _fns_type(args))


def prepare_loop(K, P, L, fns, SP, q, dq, t0, every, R, W):
    """Compile (or load) what :func:`run_loop` with these arguments runs, without running
    it: the caller can then hold signals around the run alone (a first compile stays
    interruptible; ``Simulator._run_chunk``)."""
    args = (K, P, L, fns, SP, q, dq, t0, every, R, W)
    args = args[:3] + (_parts(fns, args),) + args[4:]
    _entry_point(sk.run_ticks, args, 3, _fns_type(args))


class _Part:
    """A part of the loop as run_ticks is given it: numba's wrapper-address protocol, with
    the address of the part's compiled version looked up once. Given the dispatchers
    themselves, numba looked each up twice a call (hashing the records' types): 0.35 ms a
    call of run_ticks for the four, which doubled the cost of a ``step()``."""

    __slots__ = ("fn", "address")

    def __init__(self, fn, sig):
        self.fn = fn                                # (keeps the compiled code alive)
        cres = fn.get_compile_result(sig)
        self.address = cres.library.get_pointer_to_function(
            cres.fndesc.llvm_cfunc_wrapper_name)

    def __wrapper_address__(self):
        return self.address


_PARTS = {}             # loop_functions' tuple -> its _Part tuple


def _parts(fns, args):
    """``fns`` (dispatchers) as run_ticks takes them: :class:`_Part` objects for the
    signatures of this loop (compiled, or loaded from numba's cache, on first use). The
    loop's argument types are the same for every call in a process (:func:`entry`)."""
    got = _PARTS.get(fns)
    if got is None:
        announce_loop(fns)
        K, P, L, _, SP, q, _, _, _, _, W = args
        sigs = loop_signatures(K, P, L, SP, q, W)
        with interrupts_when_safe():
            got = _PARTS[fns] = tuple(_Part(f, sigs[name])
                                      for name, f in zip(LOOP_FUNCTIONS, fns))
    return got


def announce_loop(fns):
    """Say so before the loop with the parts ``fns`` (:func:`loop_functions`) compiles for
    the first time (pumasim._warm.announce: the loop and its parts, and their groups)."""
    from ._warm import announce, group_of
    kernels = (sk.run_ticks,) + tuple(fns)
    announce(groups=sum((group_of(f) for f in kernels), ()), kernels=kernels)


def compile_loop(args):
    """Compile (or load) ``_simkernels.run_ticks`` for the types of ``args`` (its arguments,
    the first-class functions at 3 typed by :func:`loop_type`), as :func:`run_loop`'s first
    call does: it needs none of the functions compiled."""
    compile_kernel(sk.run_ticks, _signature_of(args, 3, _fns_type(args)))


def _fns_type(args):
    K, P, L, _, SP, q, _, _, _, _, W = args
    return lambda: loop_type(K, P, L, SP, q, W)


def fill_state(K, L, q, dq, t, mode_time, SP, k, W):
    """``_simkernels.servo_state``: the state of tick k into L.state (one compiled call)."""
    return entry(sk.servo_state, (K, L, q, dq, t, mode_time, SP, k, W))


def python_tick(K, P, L, SP, k, q, dq, t, tau, R, W):
    """``_simkernels.python_tick``: the rest of a Python law's tick (one compiled call; its
    physics runs the general kernels)."""
    return entry(sk.python_tick, (K, P, L, SP, k, q, dq, t, tau, R, W))


class PythonLawLayout:
    """The state buffer's layout for a Python law (what it reads is computed in one compiled
    call a tick, the rest on demand)."""

    # what the compiled call computes every tick, and (by the need flags A, B, ops) on demand
    ALWAYS = frozenset(("q", "dq", "qd", "dqd", "ddqd", "x", "dx", "xd", "dxd", "ddxd", "J",
                        "Jx", "G"))
    BY_NEED = {"A": (0, 2), "B": (1, 2), "Lambda": (2,), "mu": (2,), "p": (2,)}

    def __init__(self, fns, robot, k):
        self.off, self.shapes, self.size = layout(robot.dof, robot.m, robot.m_task, k)
        self.need = _needs(fns)
        self.field = dict(zip(sk.STATE_FIELDS, self.off))
        self._computed = set(self.ALWAYS) | {f for f, ix in self.BY_NEED.items()
                                             if any(self.need[i] for i in ix)}
        # the members the law's code names, made as views at once each tick:
        # (name, start, end or None for a scalar, shape or None for a vector)
        read = _names(fns)
        self.eager = []
        for f in sorted(self._computed & read):
            o, shp = self.field[f], self.shapes[f]
            self.eager.append((f, o, o + int(np.prod(shp, dtype=int)) if shp else None,
                               shp if len(shp) > 1 else None))

    def computed(self, name):
        """Whether the compiled call computes ``name`` into the buffer for this law."""
        return name in self._computed

    def view(self, buf, name):
        o, shp = self.field[name], self.shapes[name]
        if not shp:
            return buf[o]
        if len(shp) == 1:
            return buf[o:o + shp[0]]
        return buf[o:o + shp[0] * shp[1]].reshape(shp)


_CHECK = __import__("os").environ.get("PUMASIM_CHECK_TYPES", "") == "1"
