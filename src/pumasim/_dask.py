"""``simulate_batch(..., client=client)``: the runs of one batch split into chunks, each chunk
one ordinary compiled ``simulate_batch`` call on a Dask worker, the results put back together
in the order of the runs (exactly what a local call returns: every run is independent of the
others, so a chunk computes its runs bit for bit as the whole batch would, on the same CPU and
numba build).

What goes to the workers: the Robot itself (a user robot needs no file there), the arguments,
and a controller file's text (written to a temporary file of the same name on the worker), so
the workers need pumasim and numba installed but none of the client's files.
"""
from __future__ import annotations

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


def _law_file(name, text):
    """The controller's text as a file on this worker (one per content, kept while the
    worker lives)."""
    key = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = _LAW_FILES.get(key)
    if path is None or not os.path.exists(path):
        d = tempfile.mkdtemp(prefix=f"pumasim-law-{key}-")
        path = os.path.join(d, name)
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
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
                        *, run):
    """simulate_batch's runs on ``client``'s workers (see the module's docstring); ``kwargs``
    are simulate_batch's keyword arguments and ``run`` is simulate_batch itself (each worker
    calls it on its chunk; passed in so that this module does not import pumasim.sim, which
    imports it). ``N``: the number of runs, as simulate_batch counted and checked them."""
    from .robot import InputError, Robot, robot as get_robot
    r = robot if isinstance(robot, Robot) else get_robot(robot)
    controller = kwargs.pop("controller", None)
    law = None
    if controller is not None:
        p = Path(controller)
        if not p.is_file():
            raise InputError(f"no controller file {str(p)!r}")
        law = (p.name, p.read_text(encoding="utf-8"))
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
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        if bar is not None:
            bar.close()
    out = {k: (v if k == "t" else np.concatenate([p[k] for p in parts]))
           for k, v in parts[0].items()}
    return out
