"""Figures (matplotlib, Agg backend unless a window is asked for; never blocking).

Every figure has a title, labelled axes with units, and can be rebuilt from a recording file.
Figures use matplotlib's constrained layout, so titles, labels and tick labels stay inside the
image; :func:`text_boxes` and :func:`layout_problems` measure that (the report stores the boxes
beside each figure and its test checks them in a browser).
"""
from __future__ import annotations

import contextlib
import os
import textwrap
from pathlib import Path

import numpy as np

__all__ = ["figure", "plot_recording", "plot_trajectory", "draw_arm", "lspb_construction",
           "save", "Saver", "text_boxes", "layout_problems", "WHAT", "DPI"]

WHAT = ("q", "dq", "tau", "x", "error", "xy")
DPI = 110


def _plt():
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover
            pass
    import matplotlib.pyplot as plt
    return plt


def _wrap(title, size):
    """Wrap a title to the figure width (about 11 characters per inch at the title size)."""
    return "\n".join(textwrap.wrap(title, max(30, int(size[0] * 11)))) if title else title


def figure(nrows=1, ncols=1, title=None, size=(8, 4.5), **kw):
    """A figure with a (wrapped) title and a (nrows, ncols) array of axes, constrained layout."""
    plt = _plt()
    fig, ax = plt.subplots(nrows, ncols, figsize=size, squeeze=False, layout="constrained",
                           dpi=DPI, **kw)
    if title:
        fig.suptitle(_wrap(title, size))
    return fig, ax


def _mosaic(layout, title, size, **kw):
    plt = _plt()
    fig, ax = plt.subplot_mosaic(layout, figsize=size, layout="constrained", dpi=DPI, **kw)
    if title:
        fig.suptitle(_wrap(title, size))
    return fig, ax


def text_boxes(fig, draw=True):
    """Every visible text of the figure (titles, axis labels, tick labels, legend and other
    texts) with its box in image pixels, origin at the top left: a list of
    {"kind", "text", "box": [x0, y0, x1, y1]}, plus the image size (width, height).
    ``draw=False``: the figure was just drawn at its own dpi (:func:`save`), measure that."""
    if draw:
        fig.canvas.draw()
    r = fig.canvas.get_renderer()
    W, H = fig.canvas.get_width_height()
    out = []

    def add(kind, t):
        if t is None or not t.get_visible() or not t.get_text().strip():
            return
        b = t.get_window_extent(r)
        out.append({"kind": kind, "text": t.get_text(),
                    "box": [float(b.x0), float(H - b.y1), float(b.x1), float(H - b.y0)]})
    add("suptitle", fig._suptitle)
    for ax in fig.axes:
        for t in (ax.title, ax._left_title, ax._right_title):
            add("title", t)
        add("xlabel", ax.xaxis.label)
        add("ylabel", ax.yaxis.label)
        for axis, kind in ((ax.xaxis, "xtick"), (ax.yaxis, "ytick")):
            lo, hi = sorted(axis.get_view_interval())
            for tk in axis.get_major_ticks():
                if lo - 1e-9 * max(1, abs(hi - lo)) <= tk.get_loc() <= hi + 1e-9 * max(1, abs(hi - lo)):
                    add(kind, tk.label1)
                    add(kind, tk.label2)
        leg = ax.get_legend()
        if leg is not None:
            for t in leg.get_texts():
                add("legend", t)
        for t in ax.texts:
            add("text", t)
    return out, (W, H)


def layout_problems(fig, margin=0.0):
    """Texts that stick out of the image (each as its dict from :func:`text_boxes`)."""
    boxes, (W, H) = text_boxes(fig)
    return [b for b in boxes if b["box"][0] < -margin or b["box"][1] < -margin
            or b["box"][2] > W + margin or b["box"][3] > H + margin]


def save(fig, path, boxes=False):
    """Write the figure (PNG at DPI, the image exactly figsize * DPI) and close it; with
    ``boxes=True`` return (path, text boxes, (width, height)) measured before closing."""
    plt = _plt()
    import io
    from .recording import atomic_write
    buf = io.BytesIO()                  # drawn first, then written all or nothing
    fig.savefig(buf, dpi=DPI, format=str(path).rsplit(".", 1)[-1].lower()
                if "." in str(path) else "png")
    # the boxes of that drawing (same dpi, the layout done): no second draw
    meas = text_boxes(fig, draw=False) if boxes else None
    with atomic_write(path, "wb") as fh:
        fh.write(buf.getvalue())
    plt.close(fig)
    return (path, *meas) if boxes else path


class Saver:
    """Figures written by a second process while the caller goes on (the report draws its
    next section meanwhile): each figure is pickled (milliseconds), with the caller's
    rcParams, to ``python -P -m pumasim.plots`` (a plain subprocess: multiprocessing would
    re-run the caller's script; ``-P``: not a ``pumasim`` folder in the working directory),
    which draws and writes it with :func:`save`, byte for byte what :func:`save` writes here;
    while the worker is behind (:attr:`max_pending` figures queued) the caller draws the next
    figure itself. ``submit(fig, path)``; ``finish()`` waits and returns {path: (text boxes,
    (width, height))} (the last figure given for each path). A figure that cannot be
    pickled, or a worker that cannot start or dies, is saved here instead; an error of the
    save itself (a missing folder, a full disk) is raised by ``finish``, as :func:`save`
    would raise it. A worker without progress for :attr:`stall_s` seconds while finish()
    waits (stopped, hung) is stopped and its figures are drawn here. ``close()`` (or an
    interrupt) stops the worker with SIGTERM: a figure it was writing is left out whole (no
    partial file, no temporary)."""

    max_pending = 2     # with this many figures still queued there, draw the next one here
    stall_s = 30.0      # finish(): a worker without progress for this long is stopped

    def __init__(self, background=True):
        self.background = bool(background)
        self._proc, self._reader, self._writer, self._queue = None, None, None, None
        self._finalizer = None
        self._jobs = []           # (seq, path, data) sent to the worker, in order
        self._got = {}            # seq -> (ok, value), filled by the reader thread
        self._done = {}           # path -> (boxes, size), the last one per path
        self._order = {}          # path -> the seq of its last figure (-1: drawn here)

    def start(self):
        """Start the worker now (it imports matplotlib while the caller works)."""
        if self.background and self._proc is None:
            import subprocess
            import sys
            import threading
            import weakref
            try:
                self._proc = subprocess.Popen([sys.executable, "-P", "-m", "pumasim.plots"],
                                              stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                              stderr=subprocess.DEVNULL)
            except OSError:
                self.background = False
                return self
            self._reader = threading.Thread(target=self._read, args=(self._proc, self._got),
                                            daemon=True)
            self._reader.start()
            import queue
            self._queue = queue.Queue()          # a writer thread feeds the pipe, so that
            self._writer = threading.Thread(target=self._write,  # submit() never waits
                                            args=(self._proc, self._queue), daemon=True)
            self._writer.start()
            self._finalizer = weakref.finalize(self, _stop, self._proc)   # never finished
        return self

    @staticmethod
    def _write(proc, q):
        try:
            while True:
                data = q.get()
                if data is None:
                    break
                _send(proc.stdin, data)
        except (OSError, ValueError):    # the worker died: its figures are drawn here
            pass
        finally:
            try:
                proc.stdin.close()           # no more figures: the worker ends
            except OSError:
                pass

    @staticmethod
    def _read(proc, got):               # results as they come (the pipe never fills up)
        import pickle
        try:
            while True:
                item = _recv(proc.stdout)
                if item is None:
                    return
                seq, ok, value = pickle.loads(item)
                got[seq] = (ok, value)
        except (OSError, EOFError, pickle.UnpicklingError, ValueError):
            return

    def submit(self, fig, path):
        import pickle
        path = str(path)
        queued = self._order.get(path, -1) >= 0  # the worker holds an earlier one: after it
        busy = len(self._jobs) - len(self._got) >= self.max_pending and not queued
        if self.background and not busy:         # (busy: no pickle made for nothing)
            try:
                data = pickle.dumps((len(self._jobs), path, fig, _rc()))
            except Exception:                    # an artist that does not pickle
                data = None
            if data is not None and self.start()._proc is not None and \
                    self._proc.poll() is None:
                self._queue.put(data)
                self._order[path] = len(self._jobs)
                self._jobs.append((len(self._jobs), path, data))
                _plt().close(fig)
                return
        if queued:                               # keep the order: the earlier one first
            self._drain()
        _, boxes, size = save(fig, path, boxes=True)
        self._done[path] = (boxes, size)
        self._order[path] = -1

    def _drain(self):
        """Wait for the worker to end (every queued figure written or given up). A worker
        that makes no progress for :attr:`stall_s` seconds (no figure written and, where
        the system tells, no CPU time used: stopped, hung) is stopped (:func:`_stop`), and
        finish() draws what it had not written here. Time this process itself spends
        stopped (Ctrl-Z) does not count."""
        if self._proc is None:
            return
        import subprocess
        import time
        self._queue.put(None)                     # no more figures: the worker ends
        mark, idle = None, 0.0
        while True:
            t0 = time.monotonic()
            try:
                self._proc.wait(timeout=0.25)
                break
            except subprocess.TimeoutExpired:
                pass
            step = time.monotonic() - t0
            now = (len(self._got), _cpu_ticks(self._proc.pid))
            if now != mark:
                mark, idle = now, 0.0
            elif step < 2.0:                      # (longer: we were stopped meanwhile)
                idle += step
            if idle >= self.stall_s:
                _stop(self._proc)
                break
        self._writer.join()                       # (the pipe is closed now: both end)
        self._reader.join()
        self.background = False                   # later figures: here

    def finish(self):
        import pickle
        try:
            self._drain()
            for seq, path, data in self._jobs:
                ok, value = self._got.get(seq, (None, None))
                if self._order.get(path) != seq:
                    continue                      # a later figure replaced it
                if ok is None:                    # not done (the worker died): draw it here
                    _, _, fig, rc = pickle.loads(data)
                    with _rc_context(rc):
                        _, *value = save(fig, path, boxes=True)
                    ok = True
                if not ok:
                    from .recording import SaveError
                    raise SaveError(value)
                self._done[path] = tuple(value)
        finally:
            self.close()
        return dict(self._done)

    def close(self):
        self._jobs = []
        if self._proc is not None:
            self._queue.put(None)                 # the writer thread ends
            _stop(self._proc)
            if self._finalizer is not None:
                self._finalizer.detach()
            self._proc = None


def _stop(proc, grace=10.0):
    """End the worker: SIGTERM (it removes a figure it was writing; SIGCONT too, should it be
    stopped), then after ``grace`` seconds SIGKILL (a worker stuck in the kernel, say on a
    hung network drive, may then leave its temporary file)."""
    import signal
    import subprocess
    if proc.poll() is None:
        proc.terminate()
        if hasattr(signal, "SIGCONT"):
            try:
                os.kill(proc.pid, signal.SIGCONT)
            except OSError:
                pass
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for fh in (proc.stdin, proc.stdout):
        try:
            fh.close()
        except OSError:
            pass


def _cpu_ticks(pid):
    """CPU time a process has used so far, in clock ticks (Linux's /proc), or None where
    the system does not tell."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[1].split()
        return int(fields[11]) + int(fields[12])      # utime, stime
    except (OSError, ValueError, IndexError):
        return None


_RC_SKIP = ("backend", "backend_fallback", "interactive")


def _rc():
    """The caller's rcParams that a save reads (savefig.*, text and path settings...)."""
    import matplotlib as mpl
    return {k: v for k, v in mpl.rcParams.items() if k not in _RC_SKIP}


@contextlib.contextmanager
def _rc_context(rc):
    """The caller's rcParams while a figure is saved (restored after)."""
    import warnings
    import matplotlib as mpl
    with mpl.rc_context():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # deprecated keys warn when set
            mpl.rcParams.update(rc)
        yield


def _send(fh, data):
    fh.write(len(data).to_bytes(8, "little") + data)
    fh.flush()


def _recv(fh):
    n = fh.read(8)
    if len(n) < 8:
        return None
    size = int.from_bytes(n, "little")
    data = fh.read(size)
    return data if len(data) == size else None


def _serve(stdin, stdout):
    """The worker of :class:`Saver`: (seq, path, figure, rcParams) pickles in, (seq, ok,
    result) out. SIGTERM / SIGHUP end it like Ctrl-C: a file being written is removed."""
    import pickle
    import signal

    def leave(signum, frame):
        raise SystemExit(128 + signum)
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), leave)
    _plt()
    while True:
        data = _recv(stdin)
        if data is None:
            return
        seq, path, fig, rc = pickle.loads(data)
        try:
            with _rc_context(rc):
                _, boxes, size = save(fig, path, boxes=True)
            out = (seq, True, (boxes, size))
        except OSError as e:
            out = (seq, False, str(e))
        _send(stdout, pickle.dumps(out))


def _names(rec):
    """x's names: the recording's, else its robot's (in its default orientation, when
    pumasim knows it and the count agrees), else x1, x2, ..."""
    if rec.x_names:
        return list(rec.x_names)
    from .recording import robot_x_names
    names = list(robot_x_names(rec.robot))
    return names if len(names) == rec.m else [f"x{i + 1}" for i in range(rec.m)]


def _xunit(name, i=0, k=None):
    """The unit of the op-space coordinate ``name`` (number i of x; the robot's first k are
    positions, when it is known): m, rad (the planar angle, Euler angles, axis-angle), or 1
    for a quaternion's components (pumasim.orientation.NAMES)."""
    from .orientation import NAMES
    if k is not None and i < k:
        return "m"
    if name in NAMES["quaternion"]:
        return "1"
    if k is not None or name == "alpha" or any(name in v for v in NAMES.values()):
        return "rad"
    return "m"


def _groups(names, k=None):
    """Op-space coordinates split by unit: [(unit, [indices])], linear first."""
    return [(u, ix) for u in ("m", "rad", "1")
            if (ix := [i for i, nm in enumerate(names) if _xunit(nm, i, k) == u])]


def _positions(rec):
    """How many of x's coordinates are positions: the recording's robot's, when pumasim knows
    it (a user model may name its angle anything), else None (then the names tell)."""
    from .robot import known_robot
    r = known_robot(rec.robot)
    return None if r is None else len(r.model.position_axes)


def _in(unit):
    """' (unit)' for an axis label; nothing for a pure number."""
    return "" if unit == "1" else f" ({unit})"


def figure_path(recording, out=None):
    """Where the plot of the recording file goes: ``out``, or beside it with .png for its
    suffix (``run.png`` itself a recording: ``run.png.png``). Never the recording itself:
    files are recognised by their content, so a recording can carry any name."""
    src = Path(recording)
    dst = Path(out) if out else src.with_suffix(".png")
    if not out and dst.name == src.name:
        dst = src.with_name(src.name + ".png")
    if src.exists() and dst.exists() and os.path.samefile(dst, src):
        raise ValueError(f"the plot would overwrite the recording {str(src)!r}: give another "
                         f"output file")
    return dst


def plot_recording(rec, what="q,tau,x,error,xy", out=None, title=None, t0=None, tau_max=None):
    """Figure of a recording: comma-separated panels among q, dq, tau, x, error, xy.

    Linear and angular coordinates get separate axes ("x" and "error" give one panel per
    unit: metres / millimetres and radians); "xy" (the tip path, equal scales: a 3-D tip's
    top view x-y and side view x-z) goes in a column of its own beside the time panels.
    ``tau_max`` draws the torque limits."""
    parts = [w.strip() for w in what.split(",") if w.strip()] if isinstance(what, str) else \
        list(what)
    bad = [w for w in parts if w not in WHAT]
    if bad or not parts:
        raise ValueError(f"--what takes a comma-separated list of {', '.join(WHAT)}; "
                         f"got {what!r}")
    if not len(rec):
        raise ValueError("the recording has no rows: nothing to plot")
    t = rec.t - (rec.t[0] if t0 is None else t0)
    xn = _names(rec)
    groups = _groups(xn, _positions(rec))
    panels = []                      # (kind, unit group)
    for w in parts:
        if w in ("x", "error"):
            panels += [(w, g) for g in groups]
        elif w != "xy":
            panels.append((w, None))
    xy = "xy" in parts and rec.m >= 2
    paths = {}                       # panel: (coordinate across, coordinate up, its view)
    if xy:
        k = _positions(rec)
        spatial = rec.m >= 3 and _xunit(xn[2], 2, k) == "m" and (k is None or k >= 3)
        paths = {"xy": (0, 1, "top view" if spatial else "")}
        if spatial:                  # a 3-D tip: the side view too (z often moves most)
            paths["xz"] = (0, 2, "side view")
    rows = max(len(panels), 1)
    if panels and xy:
        half = max(rows // len(paths), 1)
        layout = [[f"p{i}", list(paths)[min(i // half, len(paths) - 1)]] for i in range(rows)]
        if rows < len(paths):        # one time panel: it spans both paths
            layout = [["p0", key] for key in paths]
        size = (13, max(2.3 * rows, 5.5 * len(paths)))
        fig, axd = _mosaic(layout, title or f"{rec.robot} recording", size,
                           width_ratios=[1.6, 1])
    elif xy:
        fig, axd = _mosaic([[key] for key in paths], title or f"{rec.robot} recording",
                           (6.5, 6.5 * len(paths)))
    else:
        size = (9, 2.3 * rows + 0.8)
        fig, axd = _mosaic([[f"p{i}"] for i in range(rows)], title or f"{rec.robot} recording",
                           size)
    for i, (w, g) in enumerate(panels):
        ax = axd[f"p{i}"]
        if w in ("q", "dq", "tau"):
            data = getattr(rec, w)
            unit = {"q": "rad", "dq": "rad/s", "tau": "N m"}[w]
            dashed = False
            for j in range(rec.n):
                line, = ax.plot(t, data[:, j], label=f"{w}{j + 1}")
                if w == "q" and np.any(np.isfinite(rec.qd[:, j])):
                    dashed = True
                    ax.plot(t, rec.qd[:, j], "--", color=line.get_color(), lw=1,
                            label=f"qd{j + 1}")
                if w == "tau" and tau_max is not None:
                    for s in (1, -1):
                        ax.axhline(s * tau_max[j], color=line.get_color(), ls=":", lw=1)
            ax.set_ylabel(f"{w} ({unit})")
            ax.set_title({"q": "joint angles" + (" (dashed: setpoint qd)" if dashed else ""),
                          "dq": "joint velocities",
                          "tau": "applied joint torques" + (" (dotted: torque limits)"
                                                            if tau_max is not None else "")}[w],
                         fontsize=10)
        elif w == "x":
            unit, ix = g
            for k in ix:
                line, = ax.plot(t, rec.x[:, k], label=xn[k])
                ax.plot(t, rec.xd[:, k], "--", color=line.get_color(), lw=1,
                        label=f"{xn[k]} desired")
            ax.set_ylabel(f"{', '.join(xn[k] for k in ix)}{_in(unit)}")
            ax.set_title(("tip position" if unit == "m" else "orientation") +
                         " (dashed: desired)", fontsize=10)
        elif w == "error":
            unit, ix = g
            sc, u = (1000.0, "mm") if unit == "m" else (1.0, unit)
            e = rec.x - rec.xd
            for k in ix:
                ax.plot(t, e[:, k] * sc, label=f"{xn[k]} - {xn[k]}d")
            ax.set_ylabel(f"error{_in(u)}")
            ax.set_title(("position" if unit == "m" else "orientation") +
                         f" tracking error{_in(u)}", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="best")
    for key, (i, j, view) in paths.items():
        _path_panel(axd[key], rec, i, j, xn, view)
    if out is not None:
        return save(fig, out)
    return fig


def _path_panel(ax, rec, i, j, xn, view):
    """The tip path in coordinates (i, j) of x (both in m), equal scales: the desired path
    dashed, the start and the setpoint's last point marked."""
    ax.plot(rec.xd[:, i], rec.xd[:, j], "--", color="gray", lw=2, label="desired")
    ax.plot(rec.x[:, i], rec.x[:, j], color="C0", lw=1.2, label="actual")
    ax.plot(rec.x[:1, i], rec.x[:1, j], "o", color="C0", ms=5, label="start")
    fin = np.flatnonzero(np.all(np.isfinite(rec.xd[:, [i, j]]), axis=1))
    if len(fin):                    # where the setpoint ends (a fixed goal is only a point)
        ax.plot(rec.xd[fin[-1], i], rec.xd[fin[-1], j], "x", color="gray", ms=8, mew=2,
                label="desired, last")
    ax.set_aspect("equal", adjustable="box")
    u, v = (np.concatenate([rec.x[:, c], rec.xd[:, c]]) for c in (i, j))
    u, v = u[np.isfinite(u)], v[np.isfinite(v)]           # (a NaN setpoint, a diverged x)
    if len(u) and len(v):           # a square box: the same span on both axes, centred
        half = 0.6 * max(np.ptp(u), np.ptp(v), 0.01)
        for c, setlim in ((u, ax.set_xlim), (v, ax.set_ylim)):
            mid = 0.5 * (c.min() + c.max())
            setlim(mid - half, mid + half)
    from matplotlib.ticker import MaxNLocator
    ax.xaxis.set_major_locator(MaxNLocator(5))          # (long tick labels must not touch)
    ax.set_xlabel(f"{xn[i]} (m)")
    ax.set_ylabel(f"{xn[j]} (m)")
    ax.set_title("tip path" + (f", {view}" if view else "") + " (equal scales)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def plot_trajectory(prof, out=None, title=None, deg=False, names=None, t=None):
    """Position, velocity and acceleration of a trajectory profile against time, one line and
    one legend entry per joint; via points (a :class:`~pumasim.trajectory.CubicVia`) marked
    on the position panel with their times dotted on every panel; blend ends (an LSPB) dotted.
    ``deg`` shows degrees. Returns the figure, or the path when ``out`` is given."""
    if t is None:
        tf = prof.tf if np.isfinite(prof.tf) else prof.t0 + 10.0
        t = np.linspace(prof.t0, tf, 801)
    vals = prof.sample(t)
    n = vals[0].shape[-1]
    names = list(names) if names is not None else [f"q{j + 1}" for j in range(n)]
    unit = "deg" if deg else "rad"
    sc = 180 / np.pi if deg else 1.0
    fig, ax = figure(3, 1, title or f"{type(prof).__name__} trajectory", size=(8, 7.5),
                     sharex=True)
    styles = ["-", "--", "-.", ":"]
    labs = (f"position ({unit})", f"velocity ({unit}/s)", f"acceleration ({unit}/s²)")
    times = getattr(prof, "times", None)
    marks = list(times) if times is not None else []
    tb = getattr(prof, "tb", None)          # an LSPB: its blend times and per-joint tf
    if tb is not None:
        tb, tf_joint = np.atleast_1d(tb), np.atleast_1d(prof.tf_joint)
        for j in range(n):
            T = tf_joint[j]
            marks += [prof.t0 + tb[j], prof.t0 + T - tb[j]] if tb[j] > 0 else []
    for k, (axk, v, lab) in enumerate(zip(ax[:, 0], vals, labs)):
        for j in range(n):
            axk.plot(t, v[:, j] * sc, styles[j % 4], color=f"C{j}", lw=2 if j == 0 else 1.4,
                     label=names[j])
        for tm in sorted(set(np.round(marks, 12))):
            axk.axvline(tm, color="gray", ls=":", lw=0.8)
        axk.set_ylabel(lab)
        axk.grid(alpha=0.3)
    if times is not None:
        pts = getattr(prof, "_P", None)
        pts = np.asarray(prof.points).reshape(len(times), -1) if pts is None else pts
        for j in range(n):
            ax[0, 0].plot(times, pts[:, j] * sc, "o", color=f"C{j}", ms=6, mfc="white",
                          label="via points" if j == 0 else None)
    ax[-1, 0].set_xlabel("time (s)")
    ax[0, 0].legend(fontsize=8, ncol=min(n + 1, 4), loc="best")
    ax[1, 0].legend(fontsize=8, ncol=min(n, 4), loc="best")
    if out is not None:
        return save(fig, out)
    return fig


def _frame_groups(names, F, sel):
    """Frames with the same origin and in-plane axes drawn once, with a joint label."""
    groups = []
    for nm, T in zip(names, F):
        o = np.array([sel[0] @ T[:3, 3], sel[1] @ T[:3, 3]])
        d = [np.array([sel[0] @ T[:3, k], sel[1] @ T[:3, k]]) for k in (0, 1, 2)]
        for g in groups:
            if np.allclose(g["o"], o, atol=1e-9) and all(np.allclose(a, b, atol=1e-9)
                                                         for a, b in zip(g["d"], d)):
                g["names"].append(nm)
                break
        else:
            groups.append({"o": o, "d": d, "names": [nm]})
    return groups


def draw_arm(ax, robot, q, color="C0", label=None, frames=False, plane=(0, 1), lw=3, ls="-",
             ms=5, alpha=1.0, zorder=2, axis_len=0.05, frame_names=None):
    """Draw a planar view of the arm: joint origins and links, and (``frames=True``) each DH
    frame's x (red) and y (green) axes as arrows labelled x_i, y_i (the labels name the
    frame), with its z axis marked out of (⊙) or into (⊗) the page. Frames that coincide are
    labelled together ("x_0,1").
    ``frame_names`` picks the frames to draw (default: all)."""
    F = robot.frames(q)
    md = robot.model
    sel = md.selection if md.selection.shape[0] >= 2 else np.eye(3)[list(plane)]
    pts = np.array([[sel[0] @ T[:3, 3], sel[1] @ T[:3, 3]] for T in F])
    ax.plot(pts[:, 0], pts[:, 1], ls, marker="o", color=color, lw=lw, ms=ms, label=label,
            alpha=alpha, zorder=zorder)
    if frames:
        keep = [(nm, T) for nm, T in zip(robot.frame_names, F)
                if frame_names is None or nm in frame_names]
        normal = np.cross(sel[0], sel[1])
        for g in _frame_groups([k[0] for k in keep], [k[1] for k in keep], sel):
            o, d = g["o"], g["d"]
            sub = ",".join(g["names"])
            for k, c in ((0, "#c0392b"), (1, "#1e8449")):
                if np.linalg.norm(d[k]) < 1e-6:
                    continue
                tip = o + axis_len * d[k]
                ax.annotate("", tip, o, arrowprops=dict(arrowstyle="-|>", color=c, lw=2,
                                                        shrinkA=0, shrinkB=0),
                            zorder=zorder + 2)
                # the label beside the arrow head, on the side away from the other axis
                other = d[1 - k] if np.linalg.norm(d[1 - k]) > 1e-6 else np.zeros(2)
                at = o + 0.8 * axis_len * d[k] - 0.45 * axis_len * other
                ax.text(*at, f"${'xy'[k]}_{{{sub}}}$", color=c, fontsize=11, ha="center",
                        va="center", zorder=zorder + 3)
                ax.plot(*np.transpose([tip, at]), alpha=0)          # keeps both in view
            T = dict(zip(robot.frame_names, F))[g["names"][0]]
            zdir = float(normal @ T[:3, 2])
            if abs(zdir) > 0.5:
                ax.plot(*o, marker="o", ms=9, mfc="white", mec="k", zorder=zorder + 3)
                ax.plot(*o, marker="." if zdir > 0 else "x", ms=5 if zdir > 0 else 5, color="k",
                        zorder=zorder + 4)
    return pts


def lspb_construction(ax, D, vmax, amax, seed=True):
    """The linear-segment-with-parabolic-blends duration, drawn as the speed against time
    (the seed report's Figure 4): accelerate for t_a = vmax / amax, cruise for
    t_c = D / vmax - vmax / amax, decelerate for t_d = t_a; the area under the speed is the
    distance D. With ``seed``, also the seed report's construction (t_c = D / vmax), whose
    area is D + vmax^2 / amax. Returns the durations (t_a, t_c, t_f) and, with ``seed``,
    the seed's t_f."""
    D, vmax, amax = abs(float(D)), float(vmax), float(amax)
    if D >= vmax * vmax / amax:
        ta, v = vmax / amax, vmax
        tc = D / vmax - ta
    else:                                   # triangular: vmax never reached
        ta = np.sqrt(D / amax)
        v, tc = amax * ta, 0.0
    tf = 2 * ta + tc
    ax.fill_between([0, ta, ta + tc, tf], [0, v, v, 0], color="C0", alpha=0.25,
                    label=f"area = distance D = {D:.4g} rad")
    ax.plot([0, ta, ta + tc, tf], [0, v, v, 0], color="C0", lw=2, label="speed (correct)")
    out = {"ta": ta, "tc": tc, "tf": tf}
    top = v
    if seed:
        ts = vmax / amax
        tcs = D / vmax
        tfs = 2 * ts + tcs
        ax.plot([0, ts, ts + tcs, tfs], [0, vmax, vmax, 0], "--", color="C3", lw=1.5,
                label=f"seed: $t_c$ = D / vmax, area {D + vmax * vmax / amax:.4g} rad")
        out["tf_seed"] = tfs
        top = max(top, vmax)
    y = -0.12 * top
    for a, b, nm in ((0, ta, "t_a"), (ta, ta + tc, "t_c"), (ta + tc, tf, "t_d")):
        if b - a > 1e-9:
            ax.annotate("", (b, y), (a, y), arrowprops=dict(arrowstyle="<->", color="k", lw=1))
            ax.text((a + b) / 2, y * 1.9, f"${nm[0]}_{nm[2]}$ = {b - a:.3g} s", ha="center",
                    va="top", fontsize=9)
    for tm in (ta, ta + tc):
        ax.axvline(tm, color="gray", ls=":", lw=0.8)
    ax.set_ylim(3.6 * y, 1.3 * top)
    ax.set_xlim(-0.03 * tf, 1.05 * out.get("tf_seed", tf))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint speed (rad/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return out


if __name__ == "__main__":
    import sys as _sys
    _serve(_sys.stdin.buffer, _sys.stdout.buffer)
