"""Recordings of simulation runs: arrays per tick, saved as CSV, NumPy .npz, MATLAB .mat or
the original simulator's tab-separated gather format, and loaded back from any of them.

Columns (one row per recorded tick): t, q (n), dq (n), tau (n) applied torque after limits,
qd (n) the joint setpoint actually used, x (m), dx (m), xd (m), goal (n) the command's joint
goal (NaN for op-space goals), mode.
The gather format (``.txt`` / ``.dat``) is the original's column order:
time, q, dq, qd, tau, x, dx, xd (22 columns for 3 joints), without mode; as in the original,
its qd column is the command's goal (``goal``), not the spline setpoint.

Durability (docs/saving-and-access.md): every file is written by :func:`atomic_write` (a temporary file
in the same folder, flushed to disk, then renamed over the target), so the previous file
survives any failure; a recording that is still running streams to ``<file>.part``
(:class:`RecordingStream`, raw rows appended, flushed at least once a second), which
:func:`load_recording` reads too. How a run ended (``meta["status"]``: ok, diverged,
interrupted, law failed, and ``meta["error"]``, the reason) is kept in every format.
"""
from __future__ import annotations

import ast
import contextlib
import io
import json
import os
import re
import secrets
import stat
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, unquote

import numpy as np

__all__ = ["Recording", "load_recording", "FORMATS", "atomic_write", "RecordingStream",
           "SaveError", "Interrupted", "interrupts", "check_writable", "format_of",
           "RECORD_LAYOUT", "RECORD_FIELDS", "row_width"]

FORMATS = {".csv": "csv", ".npz": "npz", ".mat": "mat", ".txt": "gather", ".dat": "gather",
           ".part": "part"}
# the recorded fields, one row per tick, and their width ("joint": n, "op": m, "": scalar):
# the one definition the compiled loop (its Record), the Simulator, simulate_batch and the
# file formats read
RECORD_LAYOUT = (("t", ""), ("q", "joint"), ("dq", "joint"), ("tau", "joint"),
                 ("qd", "joint"), ("x", "op"), ("dx", "op"), ("xd", "op"))
RECORD_FIELDS = tuple(f for f, _ in RECORD_LAYOUT)
_ARRAYS = RECORD_FIELDS + ("goal", "mode")
MAT_VARIABLES = _ARRAYS + ("robot", "mode_names", "x_names", "meta")   # a .mat's (save, load)
MODE_MAX = 999          # mode numbers a file may hold: -1 (unknown: a gather text) .. this
PART_MAGIC = b"PUMASIM-PART 2 "
PART_MAGIC_1 = b"PUMASIM-PART 1 "     # written before the goal columns: read, with goal = qd


def row_width(n, m, goal=True):
    """Numbers per row of :meth:`Recording.columns` (and of a ``.part`` file): t, q, dq, tau,
    qd, x, dx, xd, goal, mode (``goal=False``: the layout before the goal columns)."""
    return 2 + (5 if goal else 4) * n + 3 * m


def gather_width(n, m):
    """Numbers per row of a gather text: t, q, dq, goal, tau (n each), x, dx, xd (m each)."""
    return 1 + 4 * n + 3 * m


def column_names(n, m, x_names=(), goal=True):
    """The CSV's column names (:meth:`Recording.columns`): t, q1.., dq1.., tau1.., qd1..,
    the x names, d + each, each + _d, qgoal1.. (``goal``), mode."""
    names = ["t"]
    for a in ("q", "dq", "tau", "qd"):
        names += [f"{a}{i + 1}" for i in range(n)]
    xn = list(x_names) or [f"x{i + 1}" for i in range(m)]
    names += xn + [f"d{nm}" for nm in xn] + [f"{nm}_d" for nm in xn]
    if goal:
        names += [f"qgoal{i + 1}" for i in range(n)]
    return names + ["mode"]


def format_of(path):
    """The recording format ("csv", "npz", "mat", "gather", "part") that ``path``'s extension
    names; ValueError naming the accepted extensions for any other."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"unknown recording format {ext!r} of {str(path)!r}; accepted: "
                         f"{', '.join(e for e in FORMATS if e != '.part')}")
    return FORMATS[ext]


class SaveError(OSError):
    """A file could not be written; the previous file (if any) is untouched and nothing in
    memory is lost. ``.kept`` says where the data still is."""

    def __init__(self, msg, kept=None):
        super().__init__(msg)
        self.kept = kept

    def __str__(self):
        return self.args[0]


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, SIGTERM or SIGHUP while running: what was recorded is saved, then the program
    exits with 128 + ``signum`` (130, 143, 129)."""

    def __init__(self, signum=2):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self):
        import signal
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    @property
    def exit_code(self):
        return 128 + self.signum


from ._signals import raise_is_safe, redeliver, signals_held  # noqa: E402,F401


# s a signal may wait for the main thread before the process exits anyway: longer than any
# honest compiled chunk (signals wait for the end of one: 4096 ticks, 6.5 s for a compiled
# law of 1.6 ms a tick, 11 s for a puma560 at 1000 substeps)
STUCK_S = float(os.environ.get("PUMASIM_STUCK_S", 30.0))   # (tests shorten it)
_WATCHED = (2, 15, 1)     # SIGINT, SIGTERM, SIGHUP: the handler's signals


class _Signals:
    """While active (main thread only): SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted`
    once; further signals are ignored until :meth:`rearm` (so the save that follows is not cut
    short).

    A watchdog thread hears every such signal too (``signal.set_wakeup_fd``). Python runs
    a handler only between bytecodes of the main thread, so a main thread stuck in compiled
    code (a compiled user law that never returns) made the process deaf to Ctrl-C and
    SIGTERM, SIGKILL the only way out. When the handler has not run :data:`STUCK_S` seconds
    after a first signal, the watchdog says so and ends the process with the signal's exit
    code; the chunks a run finished stay in its ``.part`` file. The interactive prompt's
    line editor (prompt_toolkit, through asyncio) takes the wakeup fd over: there the
    watchdog hears nothing, and Ctrl-C is the editor's."""

    def __init__(self):
        self.raised = None
        self._old = {}
        self._heard = 0          # signals the handler ran for, and that the watchdog saw:
        self._seen = 0           # a signal seen and not yet handled is _seen > _heard
        self._wake = None

    def _handler(self, signum, frame):
        self._heard += 1
        if self.raised is not None:
            return
        if not raise_is_safe(frame):    # come back in a moment, outside that code
            redeliver(signum)
            return
        self.raised = signum
        raise Interrupted(signum)

    def rearm(self):
        self.raised = None

    def __enter__(self):
        import signal
        import threading
        if threading.current_thread() is threading.main_thread():
            for name in ("SIGINT", "SIGTERM", "SIGHUP"):
                sig = getattr(signal, name, None)
                if sig is not None:
                    try:
                        self._old[sig] = signal.signal(sig, self._handler)
                    except (ValueError, OSError):
                        pass
            if self._old:
                self._watch()
        return self

    def _watch(self):
        import signal
        import threading
        try:
            r, w = os.pipe()
            os.set_blocking(w, False)
            old = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except (ValueError, OSError, AttributeError):   # (no pipes, or not allowed here)
            return
        self._wake = (r, w, old)
        threading.Thread(target=self._watchdog, args=(r,), daemon=True,
                         name="pumasim-signals").start()

    def _watchdog(self, r):
        import time
        while True:
            try:
                got = os.read(r, 64)
            except OSError:
                return
            if not got:                      # the write end closed: __exit__
                with contextlib.suppress(OSError):
                    os.close(r)
                return
            mine = [b for b in got if b in _WATCHED]     # (another handler's signals pass)
            if not mine:
                continue
            self._seen += len(mine)
            if self.raised is not None:      # (handled already: what runs now is the save,
                continue                     # which a second signal must not cut short)
            deadline = time.monotonic() + STUCK_S
            while time.monotonic() < deadline:
                # handled (the handler may have run before this thread saw the signal)
                if self._heard >= self._seen or self._wake is None:
                    break
                time.sleep(0.05)
            else:
                signum = mine[-1]
                name = Interrupted(signum).name
                with contextlib.suppress(Exception):
                    sys.stderr.write(f"pumasim: {name}: the main thread has not returned from "
                                     f"compiled code for {STUCK_S:g} s (a compiled law that "
                                     f"never returns?): exiting; the chunks a run finished "
                                     f"stay in its .part file\n")
                    sys.stderr.flush()
                os._exit(128 + signum)

    def __exit__(self, *exc):
        import signal
        for sig, h in self._old.items():
            with contextlib.suppress(ValueError, OSError):
                signal.signal(sig, h)
        self._old = {}
        if self._wake is not None:
            r, w, old = self._wake
            self._wake = None
            with contextlib.suppress(ValueError, OSError):
                signal.set_wakeup_fd(old)
            with contextlib.suppress(OSError):
                os.close(w)                  # (the watchdog's read returns: it ends)
        return False


def interrupts():
    """``with interrupts() as sig:`` Ctrl-C, SIGTERM and SIGHUP raise :class:`Interrupted`."""
    return _Signals()


# the robot a header-less gather text is read as, by its column count (the original's
# files have no header; a file of another robot gets one: Recording.save)
GATHER_ROBOTS = {22: "puma3", 8: "puma1", 29: "puma4", 46: "puma560"}


def robot_x_names(robot):
    """The x names of ``robot`` (a name) in its default orientation; () if pumasim does not
    know it (a model of another session: then the header says them)."""
    from .robot import known_robot
    r = known_robot(robot)
    return () if r is None else tuple(r.x_names)


def _check_folder(path):
    """The path a save writes (where a link points), refused with SaveError when its
    folder is missing, or it is a folder, a device or a pipe."""
    path = Path(path)
    try:
        if path.is_symlink():           # (a save writes where it points: check there)
            path = path.resolve()
    except (OSError, RuntimeError) as e:    # (a name too long; a symlink loop: RuntimeError
        raise SaveError(f"cannot write {str(path)!r}: "       # before Python 3.13)
                        f"{getattr(e, 'strerror', None) or e}") from None
    d = path.parent
    try:
        if not d.exists():
            raise SaveError(f"cannot write {str(path)!r}: folder {str(d)!r} does not exist")
        if not d.is_dir():
            raise SaveError(f"cannot write {str(path)!r}: {str(d)!r} is not a folder")
        if path.is_dir():
            raise SaveError(f"cannot write {str(path)!r}: it is a folder")
        if path.exists() and not path.is_file():
            raise SaveError(f"cannot write {str(path)!r}: it is not a regular file (a "
                            f"device or a pipe), and a save would replace it")
    except SaveError:
        raise
    except OSError as e:            # (a name too long for the file system, say)
        raise SaveError(f"cannot write {str(path)!r}: {e.strerror or e}") from None
    return path


def check_writable(path):
    """Raise :class:`SaveError` now if ``path`` cannot be written (missing folder, a folder of
    that name, no permission, full disk for a first byte), without touching it."""
    _check_folder(path)
    path = Path(path)
    probe = path.parent / f".{path.name}.{secrets.token_hex(4)}.probe"
    try:
        with open(probe, "xb") as fh:
            fh.write(b"\0")
    except OSError as e:
        raise SaveError(f"cannot write {str(path)!r}: {e.strerror or e}") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()


@contextlib.contextmanager
def atomic_write(path, mode="w", encoding=None):
    """Write ``path`` all or nothing: yields a file object on a temporary file in the same
    folder; on success it is flushed, fsync'ed and renamed over ``path`` (``os.replace``); on
    any failure (an exception, a full disk, Ctrl-C) it is removed and ``path`` keeps its old
    content. Errors of the file system come out as :class:`SaveError` naming the file.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> with atomic_write(p) as fh:
    ...     _ = fh.write("hello")
    >>> p.read_text()
    'hello'
    """
    path = _check_folder(path)      # (where a link points: replaced, the link would go)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
    if "b" not in mode and encoding is None:
        encoding = "utf-8"
    try:
        fh = open(tmp, mode.replace("w", "x"), encoding=encoding)
    except OSError as e:
        raise SaveError(f"cannot write {str(path)!r}: {e.strerror or e}") from None
    try:
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if path.exists():
            with contextlib.suppress(OSError):
                os.chmod(tmp, path.stat().st_mode & 0o7777)
        _replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(e, SaveError):
            raise
        raise SaveError(f"cannot write {str(path)!r}: {e.strerror or e}; "
                        f"{'the previous file is unchanged' if path.exists() else 'nothing written'}"
                        ) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _replace(tmp, path, tries=20):
    """``os.replace``, tried again for up to a second while it fails with PermissionError:
    on Windows while another process (a reader, a virus scanner) has ``path`` open."""
    for attempt in range(tries):
        try:
            os.replace(tmp, path)
            return
        except PermissionError:
            if attempt == tries - 1:
                raise
            time.sleep(0.05)


def write_text(path, text):
    """``Path.write_text`` through :func:`atomic_write`."""
    with atomic_write(path) as fh:
        fh.write(text)
    return Path(path)


def _quote(v):
    """A header value as one word with no comma (a CSV's first line must not split into
    fields: with 26 of them, the data's count, a reader took it for the column names)."""
    return quote(str(v), safe=".:/-_+()[]=<>;")


def _meta_pair(k, v):
    """``key=value`` of a header line: the key quoted so that it has no '=' or space; a
    string that would read as a number or a bool between single quotes (so that it reads
    back as text: see :func:`_meta_from_header`)."""
    text = _quote(v)
    if isinstance(v, str) and (_NUMBER.fullmatch(v) or v in ("True", "False")):
        text = f"'{text}'"
    return f"{quote(str(k), safe='.:/-_+()[]<>')}={text}"


def _not_a_recording(path, why):
    return ValueError(f"{str(path)!r} is not a readable pumasim recording: {why}")


@dataclass
class Recording:
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    qd: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    xd: np.ndarray
    mode: np.ndarray
    robot: str = "puma3"
    mode_names: tuple = ()
    x_names: tuple = ()
    meta: dict = field(default_factory=dict)
    # the command's joint goal per row (the original logs it in its qd column); NaN where
    # the goal is an op-space one; not given: the setpoint qd
    goal: np.ndarray = None

    def __post_init__(self):
        if self.goal is None:
            self.goal = self.qd
        elif np.shape(self.goal) != np.shape(self.qd):
            raise ValueError(f"goal has shape {np.shape(self.goal)}, qd {np.shape(self.qd)}")

    def __len__(self):
        return len(self.t)

    @property
    def n(self):
        return self.q.shape[1]

    @property
    def m(self):
        return self.x.shape[1]

    @property
    def status(self):
        return self.meta.get("status", "ok")

    def __repr__(self):
        span = f"{self.t[0]:.3f}..{self.t[-1]:.3f} s" if len(self) else "empty"
        return f"<Recording {self.robot}: {len(self)} rows, {span}, status {self.status}>"

    @staticmethod
    def concatenate(recs):
        given = [r for r in recs if r is not None]
        recs = [r for r in given if len(r)]
        if not recs:
            if given:                       # only empty recordings: the (empty) first one
                return given[0]
            raise ValueError("nothing to concatenate")
        kw = {a: np.concatenate([getattr(r, a) for r in recs]) for a in _ARRAYS}
        meta = {}
        for r in recs:                  # in order: a later piece's meta over an earlier's
            meta.update(r.meta)         # (a failed run's status survives a later ok one)
        names = max((r.mode_names for r in recs), key=len)   # (a law added meanwhile)
        return Recording(**kw, robot=recs[0].robot, mode_names=names,
                         x_names=recs[0].x_names, meta=meta)

    def slice(self, t0=-np.inf, t1=np.inf):
        sel = (self.t >= t0) & (self.t <= t1)
        return Recording(**{a: getattr(self, a)[sel] for a in _ARRAYS}, robot=self.robot,
                         mode_names=self.mode_names, x_names=self.x_names, meta=dict(self.meta))

    def mode_name(self, i):
        code = int(self.mode[i])
        return self.mode_names[code] if 0 <= code < len(self.mode_names) else str(code)

    # -- columns ----------------------------------------------------------------------------
    def columns(self):
        cols = [self.t[:, None], self.q, self.dq, self.tau, self.qd, self.x, self.dx, self.xd,
                self.goal, self.mode[:, None].astype(float)]
        return column_names(self.n, self.m, self.x_names), np.hstack(cols)

    # -- saving -----------------------------------------------------------------------------
    def _file_meta(self):
        return {"robot": self.robot, "mode_names": list(self.mode_names),
                "x_names": list(self.x_names), **{k: v for k, v in self.meta.items()
                                                   if isinstance(v, (str, int, float))}}

    def csv_header(self):
        """The CSV file's first line (meta: robot, dt, status, error, ...) and its second
        (column names)."""
        meta = self._file_meta()
        header = "# pumasim recording " + " ".join(_meta_pair(k, v) for k, v in meta.items()
                                                   if not isinstance(v, list))
        header += f" modes={_quote(';'.join(self.mode_names))} xnames={_quote(';'.join(self.x_names))}"
        return header + "\n" + ",".join(self.columns()[0]) + "\n"

    def save(self, path):
        """Save by extension: .csv, .npz, .mat, or .txt/.dat (the original's gather format:
        its columns only, numbers to 6 decimals, no meta and no mode column, which reads
        back as -1).
        All or nothing (:func:`atomic_write`): the previous file survives any failure, which
        raises :class:`SaveError`; the recording in memory is untouched. The folder must
        exist."""
        path = Path(path)
        kind = format_of(path)
        if kind == "part":
            raise ValueError(f"{str(path)!r}: .part files are written by a running recording; "
                             f"save as .csv, .npz, .mat or .txt")
        meta = self._file_meta()
        if kind == "csv":
            names, data = self.columns()
            with atomic_write(path) as fh:
                fh.write(self.csv_header())
                np.savetxt(fh, data, delimiter=",", fmt="%.10g")
        elif kind == "npz":
            with atomic_write(path, "wb") as fh:
                np.savez_compressed(fh, **{a: getattr(self, a) for a in _ARRAYS},
                                    meta=np.array(json.dumps(meta)))
        elif kind == "mat":
            from scipy.io import savemat
            d = {a: getattr(self, a) for a in _ARRAYS}
            d["t"] = self.t[:, None]
            d["mode"] = self.mode[:, None]
            d["robot"] = self.robot
            d["mode_names"] = np.array(self.mode_names or [""], dtype=object)
            d["x_names"] = np.array(self.x_names or [""], dtype=object)
            d["meta"] = json.dumps({k: v for k, v in meta.items() if not isinstance(v, list)})
            assert set(d) == set(MAT_VARIABLES)
            with atomic_write(path, "wb") as fh:
                savemat(fh, d)
        else:
            data = self.gather_columns()
            head = []                            # MATLAB's load skips '%' lines, as we do
            if self.status != "ok":
                head += [f"status={_quote(self.status)}",
                         f"error={_quote(self.meta.get('error', ''))}"]
            if (self.x_names and tuple(self.x_names) != robot_x_names(self.robot)) or \
                    GATHER_ROBOTS.get(data.shape[1]) != self.robot or not len(data):
                # (or a robot the column count would not name: an rrr read back as puma3;
                # or no rows, which name nothing)
                # x in another orientation than the robot's default: its width and names
                # (else the file could not be read back: 43 columns for a puma560)
                head += [f"robot={_quote(self.robot)}",
                         f"x_names={_quote(','.join(self.x_names))}"]
            with atomic_write(path) as fh:
                if head:
                    fh.write(f"% pumasim {' '.join(head)}\n")
                _write_gather_rows(fh, data)
        return path

    def gather_columns(self):
        """The original gather file's columns: t, q, dq, qd, tau, x, dx, xd; as the original,
        its qd is the command's goal (:attr:`goal`), not the setpoint."""
        return np.hstack([self.t[:, None], self.q, self.dq, self.goal, self.tau, self.x,
                          self.dx, self.xd])


def _write_gather_rows(fh, data):
    for row in data:
        fh.write("".join(f"{v:.6f}\t" for v in row) + "\n")


class RecordingStream:
    """A recording written while it runs: raw rows appended to ``<target>.part`` (a JSON
    header line, then float64 rows in :meth:`Recording.columns` order), flushed to the file at
    least every ``flush_s`` seconds of wall time; :meth:`finish` writes the target in its
    format (atomically) and removes the part. If the process dies, the part stays and
    :func:`load_recording` reads it (status "interrupted"). Memory stays bounded: nothing is
    kept but the file handle."""

    def __init__(self, target, robot, n, m, mode_names, x_names, meta=None, flush_s=0.5):
        self.target = Path(target)
        kind = format_of(self.target)
        if kind == "part":
            raise ValueError("the target of a recording must be .csv, .npz, .mat or .txt")
        _check_folder(self.target)
        self.part = self.target.with_name(self.target.name + ".part")
        self.n, self.m = int(n), int(m)
        self.mode_names = tuple(mode_names)     # (finish may be told of more)
        self.width = row_width(self.n, self.m)
        self.head = {"robot": robot, "n": self.n, "m": self.m, "mode_names": list(mode_names),
                     "x_names": list(x_names), "target": self.target.name,
                     "meta": {k: v for k, v in (meta or {}).items()
                              if isinstance(v, (str, int, float))}}
        self.rows = 0
        self.flush_s = float(flush_s)
        self.error = None               # the first write error (the rows stay in memory)
        self._mem = []                  # rows that could not be written
        try:
            # "x": a .part left by a process that was killed holds its ticks (load_recording
            # reads it); a new recording to the same target must not overwrite them
            self._fh = open(self.part, "xb")
        except FileExistsError:
            raise SaveError(f"{str(self.part)!r} holds the ticks of a recording to "
                            f"{str(self.target)!r} that was not finished (its process was "
                            f"killed, or its save failed): pumasim.load_recording reads "
                            f"it; move or delete it before recording to "
                            f"{str(self.target)!r} again") from None
        except OSError as e:
            raise SaveError(f"cannot write {str(self.target)!r}: {e.strerror or e}") from None
        try:
            self._fh.write(PART_MAGIC + json.dumps(self.head).encode() + b"\n")
            self._fh.flush()
        except OSError as e:
            with contextlib.suppress(OSError, AttributeError):
                self._fh.close()
            with contextlib.suppress(OSError):
                self.part.unlink()
            raise SaveError(f"cannot write {str(self.target)!r}: {e.strerror or e}") from None
        self._flushed = time.monotonic()

    @classmethod
    def for_recording(cls, target, rec, **kw):
        return cls(target, rec.robot, rec.n, rec.m, rec.mode_names, rec.x_names, rec.meta,
                   **kw)

    def append(self, rec):
        if rec is None or not len(rec):
            return
        data = np.ascontiguousarray(rec.columns()[1], dtype="<f8")
        if data.shape[1] != self.width:
            raise ValueError(f"a recording of {data.shape[1]} columns does not fit a stream of "
                             f"{self.width}")
        if self.error is None:
            try:
                self._fh.write(data.tobytes())
                if time.monotonic() - self._flushed >= self.flush_s:
                    self.flush()
            except OSError as e:        # disk full: keep the rows in memory from here on
                self.error = f"{e.strerror or e}"
                self._mem.append(data)
        else:
            self._mem.append(data)
        self.rows += len(data)

    def flush(self):
        if self.error is None and not self._fh.closed:
            self._fh.flush()
        self._flushed = time.monotonic()

    def close(self):
        with contextlib.suppress(OSError):
            if not self._fh.closed:
                self._fh.flush()
                self._fh.close()

    def recording(self, status=None, error=None):
        """Everything streamed so far, read back from the part (and memory)."""
        self.flush()
        rec = _load_part(self.part, keep_status=True, extra=self._mem)
        if status is not None:
            rec.meta["status"] = status
            if error:
                rec.meta["error"] = error
            else:
                rec.meta.pop("error", None)
        return rec

    def finish(self, status="ok", error=None, target=None, meta=None, mode_names=None):
        """Write the target (or ``target``) with this status; remove the part. On failure
        :class:`SaveError` says where the rows still are (the part stays). ``mode_names``:
        the simulator's now, when laws were loaded while it recorded (their modes are
        numbered past the names the stream began with; a mode keeps its number)."""
        target = self.target if target is None else Path(target)
        self.final = (status, error)        # a retry to another file keeps how it ended
        if mode_names is not None:
            self.mode_names = tuple(mode_names)
        self.close()
        try:
            rec = self.recording(status, error)
            names = self.mode_names
            if len(names) > len(rec.mode_names) and names[:len(rec.mode_names)] == \
                    tuple(rec.mode_names):
                rec.mode_names = names
            rec.meta.update(meta or {})
            if status == "ok":
                rec.meta.pop("error", None)
            rec.save(target)
        except (OSError, ValueError) as e:
            where = f"{str(self.part)!r}" if self.part.exists() else "memory"
            raise SaveError(f"{e}; the {self.rows} recorded ticks are kept in {where}",
                            kept=self.part) from None
        with contextlib.suppress(OSError):
            self.part.unlink()
        return target, len(rec)

    def discard(self):
        self.close()
        with contextlib.suppress(OSError):
            self.part.unlink()


def _load_part(path, keep_status=False, extra=(), data=None):
    """A .part file's recording (its bytes ``data``, else read from path)."""
    if data is None:
        with open(path, "rb") as f:
            data = f.read()
    with io.BytesIO(data) as fh:
        first = _line(fh, path)
        if not first.startswith((PART_MAGIC, PART_MAGIC_1)):
            raise _not_a_recording(path, "no part header")
        goal = first.startswith(PART_MAGIC)
        try:
            head = json.loads(first[len(PART_MAGIC):])
            n, m = int(head["n"]), int(head["m"])
            if not (0 < n <= 64 and 0 < m <= 64):
                raise ValueError(f"sizes n={n}, m={m}")
            if not isinstance(head, dict) or not isinstance(head.get("meta", {}), dict):
                raise ValueError("its header or meta is not a JSON object")
        except (ValueError, KeyError, TypeError, OverflowError) as e:
            raise _not_a_recording(path, f"bad part header ({e})") from None
        raw = fh.read()
    width = row_width(n, m, goal)
    rows = len(raw) // (8 * width)              # a torn last row (a kill mid-write) is dropped
    data = np.frombuffer(raw[:rows * 8 * width], dtype="<f8").reshape(rows, width)
    t = data[:, 0]          # one run's ticks in order: else the rows are not of this width
    if rows > 1 and not np.all(t[1:] > t[:-1]):
        k = int(np.argmin(t[1:] > t[:-1]))
        raise _not_a_recording(path, f"t does not increase (row {k + 1}: {t[k]:g}, then "
                               f"{t[k + 1]:g}): its header's sizes (n={n}, m={m}) are not "
                               f"those of its rows")
    if len(extra):
        data = np.concatenate([data, *extra])
    meta = dict(head.get("meta", {}))
    if not keep_status:
        meta["status"] = "interrupted"
        meta["error"] = ("the recording did not finish (the program ended while recording); "
                         "these are the ticks streamed to the part file")
    return _from_columns(data, n, m, head.get("robot", "puma3"),
                         _names(path, head.get("mode_names", ()), "mode_names"),
                         _names(path, head.get("x_names", ()), "x_names"), meta)


def _names(path, v, what):
    """A list of names from a file: a list or tuple (a string would become its letters)."""
    if not isinstance(v, (list, tuple, np.ndarray)):
        raise _not_a_recording(path, f"{what} is not a list of names: {v!r}")
    return tuple(v)


def _from_columns(data, n, m, robot, mode_names, x_names, meta):
    """A Recording from rows in :meth:`Recording.columns` order (with or without goal)."""
    goal = data.shape[1] == row_width(n, m)
    cols = np.split(data[:, 1:-1], np.cumsum([n, n, n, n, m, m, m]), axis=1)
    return Recording(t=data[:, 0].copy(), q=cols[0], dq=cols[1], tau=cols[2], qd=cols[3],
                     x=cols[4], dx=cols[5], xd=cols[6], goal=cols[7] if goal else None,
                     mode=np.where(np.abs(data[:, -1]) <= MODE_MAX, data[:, -1],
                                   -2).astype(int),       # (-2: refused by name, no cast)
                     robot=robot, mode_names=mode_names,
                     x_names=x_names, meta=meta)


_TEXT_META = ("robot", "status", "error", "modes", "xnames", "x_names", "source")
_NUMBER = re.compile(r"[-+]?((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf|nan)")


def _name_list(text):
    """The names of a CSV header's modes= or xnames= (';'-separated; older files used ',',
    which made the line split into CSV fields)."""
    return tuple(s for s in text.split(";" if ";" in text else ",") if s)


def _meta_from_header(line):
    """The key=value pairs of a CSV's first line (or a gather text's '%' line). A value
    that reads as a number is one again (meta holds str, int and float), but for the keys
    that are always text."""
    meta = {}
    for tok in line.lstrip("#%").split():        # (the words without '=': "pumasim" ...)
        if "=" in tok:
            k, v = tok.split("=", 1)
            k, u = unquote(k), unquote(v)
            if len(v) >= 2 and v[0] == v[-1] == "'":       # text that reads as a number
                u = unquote(v[1:-1])
            elif k not in _TEXT_META and _NUMBER.fullmatch(u):
                u = int(u) if u.lstrip("+-").isdigit() else float(u)
            elif k not in _TEXT_META and v in ("True", "False"):
                u = v == "True"
            meta[k] = u
    return meta


def load_recording(path, robot=None) -> Recording:
    """Load a recording saved by :meth:`Recording.save`, streamed to a ``.part`` file, or
    written by the original simulator (gather text: give ``robot`` if it is not the 3-DOF
    puma3). A file that is not a readable recording raises ValueError naming it."""
    path = Path(path)
    data = _read_once(path)
    kind = _sniff(data) or format_of(path)
    if not data and not (kind == "gather" and robot is not None):
        raise _not_a_recording(path, "the file is empty" + (
            " (a gather text: give robot= to read it as an empty recording)"
            if kind == "gather" else ""))
    try:
        rec = _load(path, data, kind, robot)
        _check_consistent(path, rec)
    except MemoryError as e:
        raise MemoryError(f"{str(path)!r}: not enough memory to load it"
                          + (f" ({e})" if str(e) else "")) from None
    except ValueError as e:
        if repr(str(path)) in str(e):       # (ours, naming it: pumasim quotes the path)
            raise
        raise _not_a_recording(path, e) from None
    except Exception as e:              # zip, MATLAB, unicode, ... errors of a corrupt file
        raise _not_a_recording(path, f"{type(e).__name__}: {e}") from None
    if robot is not None and kind != "gather" and getattr(robot, "name", robot) != rec.robot:
        raise ValueError(f"{str(path)!r} is a recording of {rec.robot}, not of "
                         f"{getattr(robot, 'name', robot)!r}: "
                         f"robot= is for gather texts, which do not always say; a {kind} "
                         f"file says its robot (load it without robot=)")
    return rec


def _read_once(path):
    """The bytes of the recording file at path, from one open: a name checked and then
    opened again can be swapped in between (for a pipe that blocks, a device that never
    ends, or an unchecked .mat that crashed scipy: 116 of 300 loads while another process
    re-saved the file)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise FileNotFoundError(f"no recording at {str(path)!r}") from None
    except IsADirectoryError:
        raise ValueError(f"{str(path)!r} is a folder, not a recording") from None
    except OSError as e:
        if path.is_dir():           # (Windows: a folder cannot be opened)
            raise ValueError(f"{str(path)!r} is a folder, not a recording") from None
        raise OSError(e.errno, f"cannot read {str(path)!r}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ValueError(f"{str(path)!r} is a folder, not a recording")
        if not stat.S_ISREG(st.st_mode):    # a FIFO blocks the first read, a device never ends
            raise ValueError(f"{str(path)!r} is not a regular file (a device or a pipe), not "
                             f"a recording")
        if st.st_size > load_limit():
            raise MemoryError(f"{str(path)!r}: {_mb(st.st_size)}, more than this machine's "
                              f"memory")
    except BaseException:
        os.close(fd)
        raise
    with os.fdopen(fd, "rb") as fh:
        return fh.read()


def _sniff(data):
    """The format of a recording file from its first bytes (the content, not the name: the
    original saves its tab-separated gather text as ``data.mat``); None if unclear."""
    head = data[:512]
    if head.startswith(b"MATLAB") or head.startswith(b"\x89HDF"):
        return "mat"
    if head.startswith(b"PK\x03\x04"):
        return "npz"
    if head.startswith((PART_MAGIC, PART_MAGIC_1)):
        return "part"
    if head.startswith(b"# pumasim recording"):
        return "csv"
    text = head.decode("ascii", errors="replace")
    first = next((ln for ln in text.splitlines() if ln.strip() and not ln.startswith("%")), "")
    if "\t" in first or (first and "," not in first and
                         all(is_number(tok) for tok in first.split())):
        return "gather"
    return None


def is_number(word):
    """A number as typed (nan and inf count: the validators refuse them by name)."""
    try:
        float(word)
        return True
    except ValueError:
        return False


def _text(data, errors="strict"):
    """A text file object over the bytes ``data`` (decoded as it is read, sharing the
    buffer: a decoded copy and a StringIO of it took 6.5 times a CSV's size)."""
    return io.TextIOWrapper(io.BytesIO(data), encoding="utf-8", errors=errors)


def _text_rows(path, data, how, width=None, errors="strict"):
    """The rows of numbers of a text recording (np.loadtxt of its bytes ``data`` with
    ``how``); a row of another length (a file cut off, or edited) is refused by its line."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)     # "no data": an empty recording
        try:
            with _text(data, errors) as fh:
                data = np.loadtxt(fh, ndmin=2, **how)
        except ValueError as e:
            m = re.search(r"number of columns changed from (\d+) to (\d+) at row (\d+)",
                          str(e))
            if not m:
                raise
            raise _not_a_recording(path, f"data row {m[3]} has {m[2]} numbers, the rows "
                                   f"before it {m[1]} (a file cut off or edited?)") from None
    if data.size == 0 and width is not None:
        data = np.empty((0, width))
    return data


LINE_MAX = 1 << 20          # bytes of a header line (a CSV's, a part's, a gather text's)


def _line(fh, path):
    """The next line of fh (a file object of the file's bytes or text), refused past
    LINE_MAX (a file with no line ends)."""
    line = fh.readline(LINE_MAX)
    if len(line) >= LINE_MAX:
        raise _not_a_recording(path, f"a header line longer than {LINE_MAX} bytes")
    return line


def _robot_name(path, name, in_file=False):
    """A recording's robot: a name (a user model's too: any text of one line). Named by the
    file itself (``in_file``) it is never a model file: what reads or re-saves the recording
    looks the robot up by it, and a path would be opened."""
    if not isinstance(name, str) or not name.strip() or len(name) > 200 or \
            not name.isprintable():
        raise _not_a_recording(path, f"robot {name!r} is not a robot's name")
    if in_file:
        from .robot import names_a_file
        if names_a_file(name):
            raise _not_a_recording(path, f"robot {name!r} names a file; a recording names "
                                   f"its robot (give robot= to read it as a model file's)")
    return name


def _rows_agree(path, dims):
    """The recording's arrays (a .mat's, by their headers: before anything is inflated)
    have one row count: a small file whose t declares 350 million rows beside 25 rows of q
    inflated gigabytes before its shapes were compared."""
    rows = {}
    for a, d in dims.items():
        if a in _ARRAYS and len(d) == 2:
            vector = a in ("t", "mode") and d[0] == 1 and d[1] != 1   # (a row: MATLAB's)
            rows[a] = d[1] if vector else d[0]
    if len(set(rows.values())) > 1:
        raise _not_a_recording(path, f"its arrays have different row counts: {rows}")


def _npz_sizes(path, z):
    """Refuse an .npz whose members would inflate past the recording limit (a small file
    can declare gigabytes) or whose arrays declare more numbers than their data holds."""
    limit = load_limit()
    total = 0
    dims = {}
    for info in z.zip.infolist():
        total += info.file_size
        if total > limit:
            raise ValueError(f"its arrays inflate to more than {_mb(limit)}, this machine's "
                             f"memory")
        if not info.filename.endswith(".npy"):
            continue
        with z.zip.open(info) as fh:
            version = np.lib.format.read_magic(fh)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                np.lib.format.read_array_header_2_0
            shape, _, dtype = read(fh, max_header_size=10000)
            need = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if need > info.file_size:
                raise ValueError(f"{info.filename} declares {shape} of {dtype} "
                                 f"({need} bytes) in {info.file_size} bytes")
            if shape:
                dims[info.filename[:-4]] = (shape[0], 1) if len(shape) == 1 else shape
    _rows_agree(path, dims)


def load_limit():
    """Bytes a loaded recording may inflate to: this machine's memory (a recording streamed
    to a file may be larger than the in-memory limit of a run, but never loads beyond it;
    16 GiB where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 16 * 1024 ** 3


def _mb(n):
    return f"{n / 1024 ** 2:.0f} MB" if n >= 1024 ** 2 else f"{n} bytes"


def _check_consistent(path, rec):
    for a in _ARRAYS:
        if np.ndim(getattr(rec, a)) == 0:
            raise _not_a_recording(path, f"{a} is a single number, not a column per tick")
    N = len(rec.t)
    if rec.t.ndim != 1:
        raise _not_a_recording(path, f"t has shape {rec.t.shape}")
    for a in _ARRAYS[1:]:
        v = getattr(rec, a)
        if v.shape[0] != N or (a != "mode" and v.ndim != 2):
            raise _not_a_recording(path, f"{a} has shape {v.shape} for {N} ticks")
        if v.dtype.kind not in "fiu":
            raise _not_a_recording(path, f"{a} is not numeric ({v.dtype})")
    if rec.t.dtype.kind not in "fiu":
        raise _not_a_recording(path, f"t is not numeric ({rec.t.dtype})")
    if rec.mode.ndim != 1:
        raise _not_a_recording(path, f"mode has shape {rec.mode.shape}")
    if N and not np.all(np.isfinite(rec.t)):
        raise _not_a_recording(path, "t is not finite on every row")
    if N and not (np.all(np.isfinite(rec.mode)) and np.all(rec.mode == np.round(rec.mode))
                  and rec.mode.min() >= -1 and rec.mode.max() <= MODE_MAX):
        raise _not_a_recording(path, f"mode is not a mode number (an integer -1..{MODE_MAX}) "
                               f"on every row")
    shapes = {a: getattr(rec, a).shape[1] for a in ("q", "dq", "tau", "qd")}
    if len(set(shapes.values())) != 1 or rec.n < 1:
        raise _not_a_recording(path, f"joint columns disagree: {shapes}")
    if not (rec.x.shape[1] == rec.dx.shape[1] == rec.xd.shape[1]) or rec.m < 1:
        raise _not_a_recording(path, "op-space columns disagree")
    _robot_name(path, rec.robot, in_file=True)
    from .robot import known_dof
    dof = known_dof(rec.robot)
    if dof is not None and dof != rec.n:
        raise _not_a_recording(path, f"robot {rec.robot} has {dof} joints, the data {rec.n}")
    for what, names, size in (("x_names", rec.x_names, rec.m),
                              ("mode_names", rec.mode_names, None)):
        if not all(isinstance(v, str) and v for v in names) or \
                (size is not None and names and len(names) != size):
            raise _not_a_recording(path, f"{what} {tuple(names)!r} do not name the {size or ''}"
                                   f" columns".replace("  ", " "))


def _literal(text):
    """A Python literal (an .npz's meta before it was JSON), inf and nan included: repr()
    wrote them bare, which literal_eval does not read."""
    try:
        return ast.literal_eval(text)
    except ValueError:
        tree = ast.parse(text, mode="eval")
        for node in ast.walk(tree):
            for field, value in ast.iter_fields(node):
                if isinstance(value, ast.Name) and value.id in ("inf", "nan"):
                    setattr(node, field, ast.Constant(float(value.id)))
                elif isinstance(value, list):
                    value[:] = [ast.Constant(float(v.id)) if isinstance(v, ast.Name) and
                                v.id in ("inf", "nan") else v for v in value]
        return ast.literal_eval(tree)


def _load(path, data, kind, robot):
    if kind == "part":
        return _load_part(path, data=data)
    if kind == "npz":
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            _npz_sizes(path, z)
            missing = [a for a in RECORD_FIELDS + ("mode", "meta") if a not in z.files]
            if missing:
                raise _not_a_recording(path, f"no array {', '.join(missing)}")
            text = str(z["meta"])
            if len(text) > 1 << 20:
                raise ValueError(f"meta of {len(text)} characters")
            try:        # JSON (inf and nan too); files before it: a Python literal
                meta = json.loads(text) if text.startswith('{"') or text == "{}" else \
                    _literal(text)
            except (MemoryError, RecursionError):
                raise ValueError("meta is nested too deep to read") from None
            except SyntaxError:
                raise ValueError("meta is not a dict") from None
            if not isinstance(meta, dict) or "robot" not in meta:
                raise ValueError("meta is not a dict naming the robot")
            arrays = {a: z[a] for a in _ARRAYS if a in z.files}
        return Recording(**arrays, robot=str(meta.pop("robot")),
                         mode_names=_names(path, meta.pop("mode_names", ()), "mode_names"),
                         x_names=_names(path, meta.pop("x_names", ()), "x_names"), meta=meta)
    if kind == "mat":
        from scipy.io import loadmat
        from scipy.io.matlab import matfile_version
        from ._matfile import check
        names = MAT_VARIABLES
        if matfile_version(io.BytesIO(data))[0] == 1:     # level 5 (v4 has no C reader;
            check(data, names, inflate_max=load_limit(),   # v7.3 is HDF5); scipy's reader
                  dims_ok=lambda d: _rows_agree(path, d))  # crashes on some damage
        d = loadmat(io.BytesIO(data), squeeze_me=False, variable_names=names)
        missing = [a for a in names if a not in d and a not in ("goal", "meta")]
        if missing:
            raise _not_a_recording(path, f"no variable {', '.join(missing)} (a recording "
                                   f"has {', '.join(names)})")

        def strings(a):         # (a blank keeps its place: the names are by index; an
            out = []            # empty list was saved as one blank)
            for s in np.asarray(a, dtype=object).ravel():
                while isinstance(s, np.ndarray):
                    s = s.ravel()[0] if s.size else ""
                out.append(str(s).strip())
            return [] if out == [""] else out
        names, xn = strings(d["mode_names"]), strings(d["x_names"])
        meta = {}
        if "meta" in d:
            meta = json.loads(strings(d["meta"])[0]) if strings(d["meta"]) else {}
            if not isinstance(meta, dict):
                raise ValueError("meta is not a dict")
            for k in ("robot", "mode_names", "x_names"):
                meta.pop(k, None)
        return Recording(t=d["t"].reshape(-1), q=d["q"], dq=d["dq"], tau=d["tau"], qd=d["qd"],
                         x=d["x"], dx=d["dx"], xd=d["xd"], goal=d.get("goal"),
                         mode=d["mode"].reshape(-1),
                         robot=str(strings(d["robot"])[0]), mode_names=tuple(names),
                         x_names=tuple(xn), meta=meta)
    if kind == "csv":
        with _text(data) as fh:
            first, header = _line(fh, path), _line(fh, path).strip().split(",")
        if not first.startswith("# pumasim recording"):
            raise _not_a_recording(path, "the first line is not '# pumasim recording ...' "
                                   "(a CSV saved by pumasim has it)")
        meta = _meta_from_header(first)
        modes, xn = (_name_list(meta.pop(k, "")) for k in ("modes", "xnames"))
        n = sum(1 for h in header if h.startswith("q") and h[1:].isdigit())
        if xn:          # the first line names x: its width, and so whether goal columns are
            m = len(xn)
            goal = len(header) == row_width(n, m, True)
        else:
            goal = "qgoal1" in header
            m = (len(header) - row_width(n, 0, goal)) // 3
        if header[:1] != ["t"] or header[-1:] != ["mode"] or n < 1 or m < 1 or \
                len(header) != row_width(n, m, goal):
            raise _not_a_recording(path, f"the second line is not the column names of {n} "
                                   f"joints and x = {', '.join(xn) or '?'} (t, q1.., dq1.., "
                                   f"tau1.., qd1.., x.., dx.., x.._d.., qgoal1.., mode)")
        want = column_names(n, m, xn, goal)
        if header != want:
            k = next((i for i, (a, b) in enumerate(zip(header, want)) if a != b),
                     min(len(header), len(want)))
            got = repr(header[k]) if k < len(header) else "nothing"
            raise _not_a_recording(path, f"column {k + 1} of the names (second line) is {got}, "
                                   f"where {n} joints and x = {', '.join(xn) or m} (first "
                                   f"line) have {want[k] if k < len(want) else 'no more'!r}")
        data = _text_rows(path, data, dict(delimiter=",", skiprows=2), len(header))
        if data.shape[1] != len(header):
            raise _not_a_recording(path, f"{data.shape[1]} columns of data, {len(header)} "
                                   f"names")
        return _from_columns(data, n, m, meta.pop("robot", "puma3"), modes, xn, meta)
    # original gather text ('%' lines: comments, as MATLAB's load; pumasim's status line)
    meta = {"source": "gather"}
    with _text(data, "replace") as fh:
        first = _line(fh, path)
    if first.startswith("% pumasim "):
        meta.update(_meta_from_header(first))
        if "robot" in meta:         # a name: a data file does not make us open a model file
            meta["robot"] = _robot_name(path, meta["robot"], in_file=True)
    data = _text_rows(path, data, dict(comments=("%", "#")), errors="replace")
    x_names = tuple(meta.pop("x_names").split(",")) if meta.get("x_names") else None
    given, named = robot, meta.pop("robot", None)
    robot = given or named
    if data.size == 0 and robot is None:
        raise _not_a_recording(path, "no data rows (an empty file names no robot: give "
                               "robot= to read it as an empty recording)")
    if robot is None:
        robot = GATHER_ROBOTS.get(data.shape[1])
        if robot is None:
            known = ", ".join(f"{v} {k}" for k, v in GATHER_ROBOTS.items())
            raise _not_a_recording(path, f"its rows have {data.shape[1]} numbers, which no "
                                   f"built-in robot's gather text has ({known}); another "
                                   f"robot's: give robot= (pumasim plot --robot NAME)")
    from .robot import known_robot, robot as get_robot
    r = get_robot(robot) if given else known_robot(robot)
    if r is None:           # a model of another session, named by the file with its x names
        n, m, name = None, len(x_names or ()), robot
        if m and (data.shape[1] - 1 - 3 * m) % 4 == 0 and data.shape[1] > 1 + 3 * m:
            n = (data.shape[1] - 1 - 3 * m) // 4
        if n is None:
            raise _not_a_recording(path, f"robot {robot!r} is not one pumasim knows here: "
                                   f"give robot= its model file")
    else:
        n, m, name = r.dof, (len(x_names) if x_names else r.m), r.name
        if not len(data):
            data = np.empty((0, gather_width(n, m)))
        k = len(r.model.position_axes)
        rest = data.shape[1] - 1 - 4 * n
        if not x_names and r.model.opspace == "position_quaternion" and rest == 3 * (k + 3):
            # a log of an older pumasim in another orientation, with no header: its
            # orientation coordinates are there, unnamed
            m = rest // 3
            x_names = tuple(r.x_names[:k]) + tuple(f"o{i + 1}" for i in range(m - k))
            meta["x_names_unknown"] = f"{m - k} orientation coordinates, not named in the file"
    want = gather_width(n, m)
    if data.shape[1] != want:
        raise _not_a_recording(path, f"its rows have {data.shape[1]} numbers, but a {robot} "
                               f"gather text has 1 + 4n + 3m = {want}")
    c = np.split(data[:, 1:], np.cumsum([n, n, n, n, m, m]), axis=1)
    # the original's qd column is the goal (the setpoint it followed is not in the file)
    return Recording(t=data[:, 0], q=c[0], dq=c[1], qd=c[2], tau=c[3], x=c[4], dx=c[5],
                     xd=c[6], mode=np.full(len(data), -1), robot=name,
                     x_names=x_names or tuple(r.x_names), meta=meta)
