"""The first run: say that it compiles, and compile the servo loop's parts in other processes.

pumasim's kernels are compiled by numba on first use and cached on disk (numba's cache: next to
the package, or ``NUMBA_CACHE_DIR``). :func:`announce` is the one place that finds out whether
that cache holds them (numba's own index files, checked against this source and this CPU) and,
when it does not, prints one line to stderr before the first compile, so that no command sits
silent for half a minute. Commands call it where they are about to compile (``pumasim
report``, the Simulator's first run; the shell, the view and ``pumasim run`` should too).

``pumasim report`` also starts processes (:func:`start`) that compile the servo loop's parts
(the control laws, the physics step, the compiled-law state) on the second core while the
report's kinematics sections compile and draw; the loop around them then compiles in the
report's process, loading its parts from the cache. With a warm cache they only load and exit.
A failure here only means compiling later. What each process runs is in
:mod:`pumasim._warmup` (it builds a Simulator; this module imports none of pumasim, so that
the Simulator can call :func:`announce`).
"""
from __future__ import annotations

import os
import subprocess
import sys

PARTS = ("control", "physics", "state")

# CPU seconds each kernel group takes to compile (measured cold on the 2-core machine of
# benchmarks/: the servo loop with its parts 17 s, the Robot's kernels 6.5 s)
COMPILE_S = {"loop": 17.0, "robot": 6.5}

_announced = []          # the groups checked (announced, or found cached) in this process
# the kernel groups and the dispatchers that stand for them, registered by _kernels ("robot")
# and _simkernels ("loop") when imported (so that this module imports none of pumasim)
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


def cold():
    """The registered kernel groups ("loop", "robot": those of the kernel modules imported so
    far) that are not in numba's cache yet."""
    return sorted(g for g, fns in GROUPS.items() if any(_cached(f) is False for f in fns))


def cache_dir():
    """Where numba keeps pumasim's compiled kernels."""
    from numba.core.config import CACHE_DIR
    if CACHE_DIR:
        return CACHE_DIR
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")


def estimate(groups, parallel=1):
    """Seconds the compile of ``groups`` takes on this machine. ``parallel``: processes
    compiling at once; measured, they shorten a cold ``pumasim report`` little (its own
    process compiles the Robot's kernels and then the loop, in turn: 59 s wall for 34 CPU-s
    at a load of 2.3 on 2 cores), so the estimate is the CPU time, stretched by the load."""
    ncpu = os.cpu_count() or 1
    try:                                  # a busy machine gives each process less of a core
        busy = max(1.0, os.getloadavg()[0] / ncpu)
    except (OSError, AttributeError):
        busy = 1.0
    return sum(COMPILE_S[g] for g in groups) * busy


def announce(parallel=1, stream=None):
    """Print "compiling pumasim's kernels once, about N s" to stderr when numba's cache lacks
    them (once per process and group; nothing when they are cached). Returns the line, or
    None. Called before the first compile of each group: the Robot's first kernel call, the
    servo loop's first run."""
    if all(g in _announced for g in GROUPS):
        return None
    groups = [g for g in cold() if g not in _announced]
    _announced.extend(g for g in GROUPS if g not in _announced)
    if not groups:
        return None
    n = estimate(groups, parallel)
    line = (f"pumasim: compiling pumasim's kernels once, about {n:.0f} s "
            f"(numba, cached in {cache_dir()})")
    stream = sys.stderr if stream is None else stream
    try:
        print(line, file=stream, flush=True)
    except (OSError, ValueError):
        pass
    return line


def start():
    """Start the warm-up processes; returns them (an empty list if they could not start, or
    when the servo loop is already cached)."""
    if "loop" not in cold():
        return []
    procs = []
    for group in groups(os.cpu_count() or 1):
        try:
            procs.append(subprocess.Popen([sys.executable, "-P", "-m", "pumasim._warmup",
                                           ",".join(group)],
                                          stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
        except OSError:
            pass
    return procs


def groups(ncpu):
    """The parts each warm-up process compiles: one process per spare core (the report's own
    process keeps one), at most one per part. Every process first builds a Simulator (about
    4 CPU-s cold), so on 2 cores one process compiles every part: measured on 2 busy cores,
    a cold report took 60 CPU-s with three processes and 42 with one."""
    k = max(1, min(len(PARTS), ncpu - 1))
    return [PARTS[i::k] for i in range(k)]


def finish(procs, timeout=300):
    """Wait for the warm-up processes."""
    for p in procs or ():
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
