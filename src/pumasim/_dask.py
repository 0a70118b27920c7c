"""``simulate_batch(..., client=client)``: the runs of one batch split into chunks, each chunk
one ordinary compiled ``simulate_batch`` call on a Dask worker, the results put back together
in the order of the runs (exactly what a local call returns: every run is independent of the
others, so a chunk computes its runs bit for bit as the whole batch would, on the same CPU and
numba build).

What goes to the workers: the Robot itself (a user robot needs no file there), the arguments,
and a controller file's text with the modules beside it that it imports (``from mylib import
pd``; written to a temporary folder on the worker, under the same names), so the workers need
pumasim and numba installed but none of the client's files. The file is loaded (and its law
compiled) on the client first: a law that does not load or compile is refused there, naming
the user's file, before any worker is asked.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["simulate_batch_dask", "chunk_edges"]

PER_RUN = ("q0", "dq0", "kp", "kv")        # arguments that may carry one row per run


def chunk_edges(N, workers, chunk_size=None):
    """Edges of the chunks of N runs: ``chunk_size`` runs each, by default about four chunks
    per worker thread (a slow worker then holds back at most a quarter of its share), and
    never fewer than 16 runs a chunk (a chunk's fixed cost, the plan and the transfer, is
    about a millisecond)."""
    if chunk_size is None:
        chunk_size = max(16, -(-N // (4 * max(1, workers))))
    chunk_size = max(1, int(chunk_size))
    return list(range(0, N, chunk_size)) + [N]


_LAW_FILES = {}


def _law_file(name, text, helpers=()):
    """The controller's text as a file on this worker, with the modules beside it
    (``helpers``: (relative path, text) pairs), one folder per content, kept while the
    worker lives."""
    key = hashlib.sha256(repr((name, text, helpers)).encode()).hexdigest()[:16]
    path = _LAW_FILES.get(key)
    if path is None or not os.path.exists(path):
        d = tempfile.mkdtemp(prefix=f"pumasim-law-{key}-")
        for rel, body in ((name, text),) + tuple(helpers):
            f = Path(d, rel)
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text(body, encoding="utf-8")
        path = os.path.join(d, name)
        _LAW_FILES[key] = path
    return path


def _run_chunk(run, robot, mode, goal, kwargs, law):
    """One chunk on a worker: a plain call of ``run`` (simulate_batch)."""
    from .robot import register_robot, robot as get_robot
    try:
        get_robot(robot.name)
    except Exception:                     # a user robot: known by name on this worker too
        register_robot(robot)
    if law is not None:
        kwargs = dict(kwargs, controller=_law_file(*law))
    return run(robot, mode, *goal, **kwargs)


def simulate_batch_dask(client, robot, mode, goal, kwargs, N, chunk_size=None, progress=True,
                        *, law=None, run):
    """simulate_batch's runs on ``client``'s workers (see the module's docstring); ``kwargs``
    are simulate_batch's keyword arguments but the controller, ``law`` the controller's
    files (pumasim.sim.law_files) and ``run`` is simulate_batch itself (each worker calls it
    on its chunk; passed in so that this module does not import pumasim.sim, which imports
    it). ``N``: the number of runs, as simulate_batch counted and checked them."""
    from .robot import Robot, robot as get_robot
    r = robot if isinstance(robot, Robot) else get_robot(robot)
    split = {k for k in PER_RUN if kwargs.get(k) is not None and np.ndim(kwargs[k]) == 2
             and np.shape(kwargs[k])[0] == N and N > 1}
    try:
        workers = sum(client.nthreads().values())
    except Exception:
        workers = 1
    edges = chunk_edges(N, workers, chunk_size)
    futures = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        kw = {k: (np.asarray(v)[lo:hi] if k in split else v) for k, v in kwargs.items()}
        futures.append(client.submit(_run_chunk, run, r, mode, tuple(goal), kw, law,
                                     pure=False))
    index = {f.key: i for i, f in enumerate(futures)}
    parts = [None] * len(futures)
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=N, unit="run", desc=f"simulate_batch {mode} on dask", leave=False,
                   disable=None)
    from distributed import as_completed
    try:
        for fut in as_completed(futures):
            i = index[fut.key]
            parts[i] = fut.result()       # a worker's error is raised here, as it was raised
            if bar is not None:
                bar.update(edges[i + 1] - edges[i])
    except BaseException as e:          # Ctrl-C: the chunks back so far go with it
        client.cancel(futures)
        if any(p is not None for p in parts):
            with contextlib.suppress(AttributeError):
                e.result = _joined(parts, edges)
        raise
    finally:
        if bar is not None:
            bar.close()
    return _joined(parts, edges)


def _joined(parts, edges):
    """The chunks' results as one simulate_batch result, in the order of the runs; a chunk
    that did not come back (an interrupt) is NaN, status NOT_RUN, 0 ticks."""
    from ._simkernels import NOT_RUN
    some = next(p for p in parts if p is not None)

    def missing(k, lo, hi):
        a = some[k]
        if k == "status":
            return np.full(hi - lo, NOT_RUN, a.dtype)
        if k == "ticks":
            return np.zeros(hi - lo, a.dtype)
        return np.full((hi - lo,) + a.shape[1:], np.nan, a.dtype)
    return {k: (v if k == "t" else np.concatenate(
                [p[k] if p is not None else missing(k, lo, hi)
                 for p, lo, hi in zip(parts, edges[:-1], edges[1:])]))
            for k, v in some.items()}
