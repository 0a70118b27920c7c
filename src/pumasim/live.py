"""A simulator that runs while people watch and type: the engine of ``pumasim shell`` and
``pumasim view``.

:class:`LiveSim` owns a :class:`~pumasim.sim.Simulator`, a lock, and (when started) a servo
thread that advances simulated time in step with the wall clock times ``speed`` (0.1x up to
``math.inf``, as fast as possible). Everything that touches the simulator goes through the
lock, so the prompt, the browser and the servo thread never see a half-updated state.

It keeps what a live session needs and nothing that grows without bound: the last seconds of
q, tau and tracking error for live plots and the tip traces (actual and desired) for the 3D
view. A gather streams to ``<file>.part`` as the servo runs (flushed at least once a second)
and becomes ``<file>`` at ``gather_stop`` (all or nothing); if that save fails, the ticks stay
in the part file and :meth:`gather_save` writes them elsewhere. Problems (a user law that
raised, a diverging run) are reported to the listeners and the arm goes to float; nothing is
lost. Time passes in blocks of at most :data:`BLOCK` ticks, so a long ``wait`` holds no more
than one block in memory and Ctrl-C stops it between blocks.
"""
from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

import ctypes

from .recording import RecordingStream, SaveError, check_writable, format_of
from .robot import InputError
from .settings import Settings, setting_property, validate
from .sim import SimulationError, Simulator

__all__ = ["LiveSim"]

SPEED_MIN = 0.1
HISTORY_S = 10.0            # seconds of live-plot history
HISTORY_HZ = 50.0           # live-plot samples per simulated second
TRACE_LEN = 600             # tip trace points kept
BLOCK = 4096                # servo ticks run at a time


class LawInterrupted(Exception):
    """Raised inside a user law that runs too long when the user presses Ctrl-C."""


class LiveSim:
    """A live simulation session (thread-safe).

    ``speed``: simulated seconds per wall-clock second (``math.inf``: as fast as possible).
    Without :meth:`start`, time passes only in :meth:`advance` / :meth:`wait` (scripts).
    Other keywords go to :class:`~pumasim.sim.Simulator`.
    """

    def __init__(self, robot="puma3", speed=1.0, **sim_kw):
        self.lock = threading.RLock()
        if isinstance(robot, Simulator):        # a simulator of the user's (notebooks)
            if sim_kw:
                raise InputError("LiveSim(simulator) takes no Simulator keywords; "
                                 f"got {', '.join(sim_kw)}")
            sim_kw = {"orientation": robot.orientation}
        self._sim_kw = dict(sim_kw)
        self.speed = self._check_speed(speed)
        self.paused = False
        self.springk = 200.0
        self.listeners = []          # callables(message)
        self._gather = None          # (path, RecordingStream, [status, error])
        self.unsaved = None          # a RecordingStream whose save failed (gather_save)
        self._thread = None
        self._stop = threading.Event()
        self._tick_event = threading.Condition(self.lock)
        self.sim = robot if isinstance(robot, Simulator) else Simulator(robot, **sim_kw)
        self.sim.warn = False            # problems reach the listeners instead
        self._new_history()

    # -- settings ---------------------------------------------------------------------------
    springk = setting_property("springk")
    speed = setting_property("speed")

    @staticmethod
    def _check_speed(speed):
        if isinstance(speed, str) and speed.lower() == "fastest":
            return math.inf
        if isinstance(speed, str) and speed.lower() not in ("max", "inf"):
            try:                            # as typed at the prompt or on the command line
                speed = float(speed)
            except ValueError:
                pass
        return validate("speed", speed)

    @property
    def settings(self):
        """Every setting of the session by name (the simulator's and speed, springk)."""
        return Settings(self.sim, self)

    def set_speed(self, speed):
        with self.lock:
            self.speed = self._check_speed(speed)

    @property
    def robot(self):
        return self.sim.robot

    def set_robot(self, name, orientation=None):
        """Switch robot (a built-in name, a model file ``arm.toml`` / ``puma560.prm`` or
        ``FILE:VARIANT``): a new simulator at rest in float, with the same switches.
        ``orientation``: x's orientation representation for a 6-DOF arm (default: keep the
        current one where it applies, else quaternion)."""
        from .robot import Robot, robot as get_robot
        r = name if isinstance(name, Robot) else get_robot(name)   # (a wrong name raises)
        with self.lock:
            old = self.sim
            kw = dict(self._sim_kw, friction=old.friction, torque_limits=old.torque_limits,
                      joint_stops=old.joint_stops, dt=old.dt)
            if orientation is None:
                orientation = old.orientation
            if r.model.opspace != "position_quaternion":
                orientation = "quaternion"    # only a 6-DOF pose has a choice
            kw["orientation"] = orientation
            sim = Simulator(r, **kw)
            sim.joint_limit_potential = old.joint_limit_potential
            sim.warn = False
            self._sim_kw["orientation"] = orientation
            if self._gather is not None:
                self.gather_stop()          # (a failing save keeps it in self.unsaved)
            self.sim = sim
            self._new_history()

    def _new_history(self):
        r = self.sim.robot
        n = HISTORY_S * HISTORY_HZ
        self.hist = {k: deque(maxlen=int(n)) for k in ("t", "q", "tau", "err")}
        self.trace = deque(maxlen=TRACE_LEN)
        self.trace_d = deque(maxlen=TRACE_LEN)
        self._hist_every = max(1, int(round(1.0 / (HISTORY_HZ * self.sim.dt))))
        self._k = len(r.model.position_axes)
        self.last_tau = np.zeros(r.dof)
        self.last = None                 # the last servo tick (see last_tick)

    # -- events -----------------------------------------------------------------------------
    def emit(self, msg):
        for fn in list(self.listeners):
            try:
                fn(msg)
            except Exception:       # a broken listener (closed browser tab) must not stop us
                pass

    def _flush_events(self, seen):
        for t, msg in self.sim.events[seen:]:
            self.emit(f"[t = {t:.3f} s] {msg.rstrip()}")

    def reset(self, q=None):
        """The arm at rest at q (sim.reset's default without one), in float; time goes on.
        The last tick is forgotten: until the next one there is no torque to show."""
        with self.lock:
            self.sim.reset(q=q, t=self.sim.t)
            self.last_tau = np.zeros(self.sim.robot.dof)
            self.last = None

    @contextlib.contextmanager
    def claim(self, wait=0.5, timeout=10.0):
        """``with live.claim():`` the lock, for a command that must have it even from a user
        law stuck in a loop (a mode change: the way out). Not had within ``wait`` s, the law
        in the servo thread is interrupted (:meth:`interrupt_law`: it fails, the arm
        floats); not had ``timeout`` s later, InputError."""
        deadline = time.monotonic() + wait + timeout
        got = self.lock.acquire(timeout=wait)
        while not got and time.monotonic() < deadline:
            self.interrupt_law()        # (again and again: one sent between two chunks of a
            got = self.lock.acquire(timeout=0.5)    # run is cleared by the next)
        if not got:
            raise InputError("the servo thread does not let go of the simulator (a user "
                             "law that never returns, or catches every exception?)")
        try:
            yield
        finally:
            self.lock.release()

    def set_mode(self, name, *goal, **kw):
        """``sim.set_mode`` under the lock (:meth:`claim`: a law stuck in a loop is
        interrupted); what it reports (a goal out of reach) goes to the listeners. Returns
        the plan's info (``tf``: a spline's duration)."""
        with self.claim():
            seen = len(self.sim.events)
            try:
                self.sim.set_mode(name, *goal, **kw)
            finally:
                self._flush_events(seen)
            return dict(self.sim.plan_info)

    def load_controller(self, path, compile="auto"):
        """``sim.load_controller`` under the lock; what it reports (a law that runs in
        Python, and why) goes to the listeners. Returns the names it loaded."""
        with self.claim():
            seen = len(self.sim.events)
            try:
                return self.sim.load_controller(path, compile=compile)
            finally:
                self._flush_events(seen)

    # -- time -------------------------------------------------------------------------------
    def advance(self, ticks):
        """Run ``ticks`` servo ticks now (under the lock). A divergence is reported and the
        arm goes to float; the recording so far stays in the gather."""
        if isinstance(ticks, bool) or not isinstance(ticks, (int, np.integer)) or ticks < 0:
            raise InputError(f"ticks must be an integer >= 0, got {ticks!r}")
        left = int(ticks)
        while left > 0:
            nt = min(BLOCK, left)
            left -= nt
            with self.lock:
                sim = self.sim
                seen = len(sim.events)
                try:        # each piece of the run is absorbed as the run keeps it
                    rec = sim.run_ticks(nt, keep=False, _sink=self._absorb)
                except SimulationError as e:
                    rec = e.recording
                finally:    # (Ctrl-C, a signal: what ran is in the gather already)
                    self._flush_events(seen)
                if rec is not None and rec.status != "ok" and self._gather is not None:
                    self._gather[2][:] = [rec.status, rec.meta.get("error")]  # for reload
                self._tick_event.notify_all()

    def _absorb(self, rec):
        if self._gather is not None:
            self._gather[1].append(rec)
        self.last_tau = rec.tau[-1].copy()
        self.last = {f: np.array(getattr(rec, f)[-1]) for f in
                     ("q", "dq", "tau", "qd", "x", "dx", "xd")}
        self.last["t"] = float(rec.t[-1])
        self.last["mode"] = self.sim.mode
        sel = slice((-int(round(rec.t[0] / self.sim.dt))) % self._hist_every, None,
                    self._hist_every)
        t, q, tau = rec.t[sel], rec.q[sel], rec.tau[sel]
        k = self._k
        err = np.linalg.norm(rec.x[sel, :k] - rec.xd[sel, :k], axis=1) if k else \
            np.abs(rec.x[sel, 0] - rec.xd[sel, 0])
        for row in zip(t, q, tau, err):
            for key, v in zip(("t", "q", "tau", "err"), row):
                self.hist[key].append(v)
        if len(t):
            T = self.sim.robot.fk(q)
            p = T[..., :3, 3]
            self.trace.extend(p)
            self.trace_d.extend(self.world_point(p, rec.xd[sel]))

    def world_point(self, p_world, x):
        """World points whose op-space position coordinates are those of ``x``, completing
        the others from ``p_world`` (for a planar arm: the plane's offset)."""
        md = self.sim.robot.model
        S = np.asarray(md.selection, float)           # (k, 3) rows: world axes
        k = S.shape[0]
        p = np.array(p_world, float)
        return p + (np.asarray(x)[..., :k] - p @ S.T) @ S

    def start(self):
        """Start the servo thread (real time times ``speed``)."""
        if self._thread is None or not self._thread.is_alive():
            self._stop.clear()
            self._thread = threading.Thread(target=self._loop, name="pumasim-servo",
                                            daemon=True)
            self._thread.start()

    @property
    def running(self):
        return self._thread is not None and self._thread.is_alive()

    def stop(self, status="ok", error=None):
        """Stop the servo thread and save a gather in progress (returns what
        :meth:`gather_stop` returns; ``status`` / ``error``: how the session ended, e.g.
        "interrupted", "SIGTERM")."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            if self._thread.is_alive():         # a user law stuck in a loop
                self.interrupt_law()
                self._thread.join(timeout=2)
        if not self.lock.acquire(timeout=5):
            raise SaveError("the servo thread does not let go (a user law that never "
                            "returns?); the gather so far is in "
                            f"{self._gather[1].part if self._gather else 'nothing'}")
        try:
            return self.gather_stop(status, error)
        finally:
            self.lock.release()

    def interrupt_law(self):
        """Ctrl-C for a user law running in the servo thread: raise :class:`LawInterrupted`
        in it (the law fails, the arm floats, time goes on). True if there was one to stop."""
        t = self._thread
        if t is None or not t.is_alive() or t.ident is None:
            return False
        if self.lock.acquire(timeout=0.2):      # the servo thread is not inside a law
            self.lock.release()
            return False
        if not self.sim.in_python_law:
            # a built-in or compiled law: an asynchronous exception could land inside numba's
            # unboxing of the compiled call (a crash). A built-in law's chunk ends by itself;
            # a compiled user law's chunk is watched from Python (Simulator._run_watched),
            # which stops waiting for it when asked: the law fails, the arm floats
            if self.sim.mode not in self.sim.compiled_laws:
                return False
            self.sim.law_cancel.set()
            return True
        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(t.ident),
                                                   ctypes.py_object(LawInterrupted))
        return True

    def _loop(self):
        last = time.perf_counter()
        debt = 0.0
        while not self._stop.is_set():
            now = time.perf_counter()
            wall, last = now - last, now
            dt = self.sim.dt
            if self.paused:
                debt = 0.0
                time.sleep(0.01)
                continue
            if math.isinf(self.speed):
                ticks = max(1, int(round(0.05 / dt)))        # 50 ms of simulated time a go
            else:
                debt = min(debt + wall * self.speed, 0.25 * max(self.speed, 1.0))
                ticks = int(debt / dt)
                debt -= ticks * dt
            if ticks:
                try:
                    self.advance(ticks)
                except Exception as e:          # never let the servo thread die silently
                    self.emit(f"servo error: {type(e).__name__}: {e}; switching to float")
                    with self.lock:
                        self.sim.set_mode("float")
            if not math.isinf(self.speed):
                time.sleep(0.004)

    def wait(self, seconds, timeout=None):
        """Let ``seconds`` of simulated time pass: run them now if the servo thread is off
        (or paused), else wait for the thread."""
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds >= 0):
            raise InputError(f"wait takes a number of seconds >= 0, got {seconds!r}")
        with self.lock:
            dt = self.sim.dt
            target = self.sim.t + seconds - 0.5 * dt
            if not self.running or self.paused:
                self.advance(int(round(seconds / dt)))
                return
            deadline = None if timeout is None else time.monotonic() + timeout
            while self.sim.t < target:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise TimeoutError(f"simulated time did not reach {target:.3f} s")
                self._tick_event.wait(0.1 if left is None else min(0.1, left))

    # -- gathering --------------------------------------------------------------------------
    def gather_start(self, path):
        """Record every tick to ``path`` from now on. The path is checked now (extension,
        folder, permission); the ticks stream to ``<path>.part`` while gathering."""
        path = Path(path)
        format_of(path)                   # unknown extension: a clear error now, not at stop
        if path.suffix.lower() == ".part":
            raise InputError("gather to .csv, .npz, .mat or .txt (.part is the running file)")
        check_writable(path)
        with self.lock:
            if self.unsaved is not None:
                raise InputError(f"the last gather ({self.unsaved.rows} ticks) is not saved: "
                                 f"'gather save FILE' writes it, 'gather discard' drops it")
            if self._gather is not None:
                self.gather_stop()
            r = self.sim.robot
            xr = self.sim.op_robot              # x as the recording holds it
            stream = RecordingStream(path, r.name, r.dof, xr.m, self.sim.modes, xr.x_names,
                                     meta={"dt": self.sim.dt})
            self._gather = (path, stream, ["ok", None])

    @property
    def gathering(self):
        return None if self._gather is None else self._gather[0]

    @property
    def gathered(self):
        """Rows of the gather in progress so far (0 when not gathering)."""
        return 0 if self._gather is None else self._gather[1].rows

    def gather_stop(self, status="ok", error=None):
        """Stop gathering and save; returns (path, rows) or None if nothing was gathered.
        If the save fails, :class:`~pumasim.recording.SaveError` says so and where the ticks
        are kept; they stay available to :meth:`gather_save`."""
        with self.lock:
            if self._gather is None:
                return None
            path, stream, (st, err) = self._gather
            self._gather = None
            if status == "ok" and st != "ok":
                status, error = st, err
            try:
                return stream.finish(status, error, mode_names=self.sim.modes)
            except SaveError as e:
                self.unsaved = stream
                raise SaveError(f"{e}; 'gather save FILE' writes them elsewhere",
                                kept=stream.part) from None

    def gather_save(self, path):
        """Save the gather whose save failed to ``path``: (path, rows)."""
        path = Path(path)
        format_of(path)
        with self.lock:
            if self.unsaved is None:
                raise InputError("no unsaved gather")
            st = self.unsaved
            res = st.finish(*getattr(st, "final", ("ok", None)), target=path)
            self.unsaved = None
            return res

    def gather_discard(self):
        with self.lock:
            if self.unsaved is None:
                raise InputError("no unsaved gather")
            rows = self.unsaved.rows
            self.unsaved.discard()
            self.unsaved = None
            return rows

    # -- interaction ------------------------------------------------------------------------
    def drag(self, dest, body=None, point=None):
        """The original's mouse contact: pull ``point`` (m, in the frame of moving body
        ``body``: 0 .. n - 1 the links, n the tool tip, the default) towards ``dest`` (world,
        m) with the force springk (dest - point); ``dest=None`` lets go."""
        with self.lock:
            if dest is None:
                self.sim.spring = None
            else:
                n = self.sim.robot.dof
                body = n if body is None else body
                point = np.zeros(3) if point is None else point
                self.sim.spring = (body, point, np.asarray(dest, float), self.springk)

    def grab(self, p_world, body):
        """The point ``p_world`` (m) of moving body ``body`` in the body's frame (what
        :meth:`drag` takes as ``point``)."""
        with self.lock:
            T = self.sim.robot.joint_frames(self.sim.q)[body]
        return np.linalg.solve(T, np.r_[np.asarray(p_world, float), 1.0])[:3]

    def opspace_force(self, q=None, tau=None):
        """F, the op-space force of the last tick: the least-squares solution of
        J^T F = tau - G (J the task Jacobian at q, G the gravity torque): the force (N; N m
        on the angular rows) at the tip that the commanded torque adds to holding the arm."""
        with self.lock:
            r = self.sim.robot
            q = self.sim.q if q is None else q
            tau = self.last_tau if tau is None else tau
            J = r.task_jacobian(q)
            G = r.gravity(q)
        return np.linalg.lstsq(J.T, np.asarray(tau) - G, rcond=None)[0]

    def last_tick(self):
        """The servo state of the last tick (t, mode, q, dq, qd, x, dx, xd, tau, F, kp, kv)
        or, before any tick, the present state (qd, xd NaN: no setpoints computed yet)."""
        with self.lock:
            sim = self.sim
            if self.last is not None:
                d = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                     for k, v in self.last.items()}
            else:
                xr = sim.op_robot
                d = {"t": sim.t, "mode": sim.mode, "q": sim.q.copy(), "dq": sim.dq.copy(),
                     "tau": self.last_tau.copy(), "qd": np.full(sim.robot.dof, np.nan),
                     "x": sim.x, "dx": np.zeros(xr.m),
                     "xd": np.full(xr.m, np.nan)}
            d["stale"] = d["mode"] != sim.mode        # the mode changed since that tick
            d["F"] = self.opspace_force(d["q"], d["tau"])
            kp, kv = sim.gains.of(sim.mode)
            d["kp"], d["kv"] = kp.copy(), kv.copy()
            return d

    def snapshot(self):
        """A consistent copy of what a view draws: t, q, mode, frames, traces, history."""
        with self.lock:
            sim = self.sim
            F = sim.robot.joint_frames(sim.q)           # the last one is the tip, T_0E
            return {"t": sim.t, "q": sim.q.copy(), "dq": sim.dq.copy(), "mode": sim.mode,
                    "robot": sim.robot.name, "x": sim.x, "tau": self.last_tau.copy(),
                    "F": self.opspace_force(), "frames": F, "fk": F[-1],
                    "trace": np.array(self.trace), "trace_d": np.array(self.trace_d),
                    "hist": {k: np.array(v) for k, v in self.hist.items()},
                    "gathering": self.gathering}
