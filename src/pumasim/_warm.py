"""The first run: say that it compiles, and compile the servo loop's parts in other processes.

pumasim's kernels are compiled by numba on first use and cached on disk (numba's cache: next to
the package, or ``NUMBA_CACHE_DIR``). :func:`announce` is the one place that finds out whether
that cache holds them (numba's own index files, checked against this source and this CPU) and,
when it does not, prints one line to stderr before the first compile, so that no command sits
silent for half a minute. The code about to compile calls it: ``pumasim report``, the
Simulator and its runs (so the shell, the view and ``pumasim run`` too), the Robot's first
call of each kernel.

``pumasim report`` also starts a process (:func:`start`) that compiles the servo loop's
control laws (their helpers first, the kinematics ones the report's process needs too
before the rest) and then the loop itself on the second core while the report's kinematics
sections compile and draw; the report's process then compiles the physics step
(:data:`HERE`) and loads the rest from the cache. With a warm cache nothing starts.
A failure here only means compiling later. What each process runs is in
:mod:`pumasim._warmup` (it builds a Simulator; this module imports none of pumasim, so that
the Simulator can call :func:`announce`).
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading

# the servo loop's parts that a run with a built-in law compiles (pumasim._warmup has a
# function for each); a compiled user law's state compiles on its first run. First the
# closed-form dynamics of the report's arm (pumasim._closedform, sympy): derived in the
# report's own process, it made a cold report 6 to 11 s longer, in the warm-up process
# about 3 s (interleaved cold reports: 29.6 and 30.7 s against 26.8 without it)
PARTS = ("closed_form", "control", "physics", "loop")
REPORT = ("robot", "loop", "control")      # the kernel groups a report compiles

# CPU seconds each kernel group takes to compile, measured cold on the 2-core machine of
# benchmarks/: "loop" (the loop and the physics step, which every run compiles) 4.5, the
# built-in "control" laws 8.5, the compiled law's "state" 3, the Python law's tick
# ("python") 3.5, the Robot's kernels ("robot") 6.5. A cold report compiles the loop, the
# control laws and the Robot's kernels in two processes, and took about 15 s in all.
COMPILE_S = {"loop": 4.5, "control": 8.5, "state": 3.0, "python": 3.5, "robot": 6.5}

# this process: whether it printed the line, and the kernels it found cached
_state = {"printed": set(), "checked": set()}
_LOCK = threading.Lock()
# the kernel groups and the dispatchers that stand for them, registered by _kernels ("robot")
# and _simkernels (the others) when imported (so that this module imports none of pumasim)
GROUPS = {}


def register(group, *dispatchers):
    """Name a group of kernels by the dispatchers whose cache entries stand for it."""
    GROUPS[group] = dispatchers


def _cached(dispatcher):
    """True when numba's cache holds a compiled version of ``dispatcher`` valid for this
    source and this CPU, False when it does not, None when it cannot tell."""
    try:
        c = dispatcher._cache
        cg = dispatcher.targetctx.codegen()
        magic = cg.magic_tuple()
        index = c._cache_file._load_index()       # {} when the source changed
        return any(k[1] == magic and k[2] == c._index_key(k[0], cg)[2] for k in index)
    except Exception:
        return None


def cold(groups=None):
    """The registered kernel groups (of ``groups``, or all those of the kernel modules
    imported so far: COMPILE_S names them) that are not in numba's cache yet."""
    return sorted(g for g, fns in GROUPS.items() if (groups is None or g in groups) and
                  any(_cached(f) is False for f in fns))


def group_of(kernel):
    """The registered groups ``kernel`` stands for (a tuple, maybe empty)."""
    return tuple(g for g, fns in GROUPS.items() if kernel in fns)


def cache_dir():
    """Where numba keeps pumasim's compiled kernels."""
    from numba.core.config import CACHE_DIR
    if CACHE_DIR:
        return CACHE_DIR
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")


def _phase(group):
    return "robot" if group == "robot" else "loop"


def estimate(groups, parallel=1, share=None):
    """Seconds the compile of ``groups`` takes on this machine. ``parallel`` > 1: that many
    processes share them out (a cold ``pumasim report``: the control laws and the loop in a
    warm-up process, the Robot's kernels and the physics step in the report's), so the
    longest group or the sum shared out, whichever is more; otherwise their sum. ``share``:
    the part of each group that compiles (default all of it). Stretched by the load: a
    busy machine gives each process less of a core."""
    ncpu = os.cpu_count() or 1
    try:
        busy = max(1.0, os.getloadavg()[0] / ncpu)
    except (OSError, AttributeError):
        busy = 1.0
    cost = [COMPILE_S[g] * (share or {}).get(g, 1.0) for g in groups]
    if not cost:
        return 0.0
    if parallel > 1 and ncpu > 1:
        return max(max(cost), sum(cost) / min(parallel, ncpu)) * busy
    return sum(cost) * busy


def announce(parallel=1, stream=None, groups=None, kernels=None):
    """Print "compiling pumasim's kernels once, about N s" to stderr when a kernel about to
    compile is not in numba's cache: one of ``kernels`` (dispatchers; by default those that
    stand for ``groups``), with the estimate of ``groups`` (the kernel groups this compile
    is part of; default all), counting the share of each group that is not cached. At most
    one line a process for each phase, the Robot's kernels ("robot") and the servo loop (the
    other groups): a script that computes kinematics before it simulates is told about each
    compile, a first simulation (or report) once about both. A kernel found cached is not
    checked again. Returns the line, or None."""
    with _LOCK:
        groups = list(GROUPS) if groups is None else [g for g in groups if g in GROUPS]
        phases = {_phase(g) for g in groups}
        if phases <= _state["printed"]:
            return None
        if kernels is None:
            kernels = [f for g in groups for f in GROUPS[g]]
        todo = [k for k in kernels if k not in _state["checked"]]
        _state["checked"].update(todo)
        if not any(_cached(k) is False for k in todo):
            return None
        _state["printed"] |= phases
        share = {}
        for g in groups:
            n_cold = sum(_cached(f) is not True for f in GROUPS[g])
            if n_cold:
                share[g] = n_cold / len(GROUPS[g])
        if not share:                  # a kernel of no group: count its groups whole
            share = dict.fromkeys(groups, 1.0)
    n = max(1.0, estimate(list(share), parallel, share))
    return say(f"compiling pumasim's kernels once, about {n:.0f} s "
               f"(numba, cached in {cache_dir()})", stream)


def say(text, stream=None):
    """Print "pumasim: ``text``" on one line of stderr (or ``stream``); returns the line."""
    line = f"pumasim: {text}"
    stream = sys.stderr if stream is None else stream
    try:                    # (tqdm's write: a progress bar on the stream is cleared first)
        from tqdm import tqdm
        tqdm.write(line, file=stream)
        stream.flush()
    except (OSError, ValueError):
        pass
    return line


def start():
    """Start the warm-up processes; returns them (an empty list if they could not start, or
    when the servo loop is already cached)."""
    if not cold(("loop", "control")):        # what the warm-up process compiles
        return []
    procs = []
    for group in groups(os.cpu_count() or 1):
        try:
            p = subprocess.Popen([sys.executable, "-P", "-m", "pumasim._warmup",
                                  ",".join(group)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except OSError:
            continue
        p.parts = tuple(group)
        procs.append(p)
    return procs


# the part the report's own process compiles (pumasim._warmup.finish) once its kinematics
# sections are done, while the warm-up process compiles the others (the loop calls its
# parts through their addresses, so it compiles without them)
HERE = ("physics",)


def groups(ncpu):
    """The parts each warm-up process compiles, in order. On two cores or more: one process,
    every part but HERE's, which the report's own process compiles once its kinematics
    sections are done. On one core: one process, every part."""
    if ncpu < 2:
        return [list(PARTS)]
    return [[p for p in PARTS if p not in HERE]]


def finish(procs, timeout=300):
    """Wait for the warm-up processes (pumasim._warmup.finish first compiles the parts none
    of them took)."""
    for p in procs or ():
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
