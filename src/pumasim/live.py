"""A simulator that runs while people watch and type: the engine of ``pumasim shell`` and
``pumasim view``.

:class:`LiveSim` owns a :class:`~pumasim.sim.Simulator`, a lock, and (when started) a servo
thread that advances simulated time in step with the wall clock times ``speed`` (0.1x up to
``math.inf``, as fast as possible). Everything that touches the simulator goes through the
lock, so the prompt, the browser and the servo thread never see a half-updated state.

It keeps what a live session needs and nothing that grows without bound: the last seconds of
q, tau and tracking error for live plots, the tip traces (actual and desired) for the 3D view,
and, only while gathering, the recording being written. Problems (a user law that raised, a
diverging run) are reported to the listeners and the arm goes to float; nothing is lost.
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from .recording import Recording, _fmt
from .robot import InputError
from .sim import SimulationError, Simulator

__all__ = ["LiveSim"]

SPEED_MIN = 0.1
HISTORY_S = 10.0            # seconds of live-plot history
HISTORY_HZ = 50.0           # live-plot samples per simulated second
TRACE_LEN = 600             # tip trace points kept


class LiveSim:
    """A live simulation session (thread-safe).

    ``speed``: simulated seconds per wall-clock second (``math.inf``: as fast as possible).
    Without :meth:`start`, time passes only in :meth:`advance` / :meth:`wait` (scripts).
    Other keywords go to :class:`~pumasim.sim.Simulator`.
    """

    def __init__(self, robot="puma3", speed=1.0, **sim_kw):
        self.lock = threading.RLock()
        self._sim_kw = dict(sim_kw)
        self.speed = self._check_speed(speed)
        self.paused = False
        self.springk = 200.0
        self.listeners = []          # callables(message)
        self._gather = None          # (path, [recordings])
        self._thread = None
        self._stop = threading.Event()
        self._tick_event = threading.Condition(self.lock)
        self.sim = Simulator(robot, **sim_kw)
        self.sim.warn = False            # problems reach the listeners instead
        self._new_history()

    # -- settings ---------------------------------------------------------------------------
    @staticmethod
    def _check_speed(speed):
        if isinstance(speed, str) and speed.lower() in ("max", "inf", "fastest"):
            return math.inf
        try:
            s = float(speed)
        except (TypeError, ValueError):
            raise InputError(f"speed must be a number in [{SPEED_MIN}, inf) or 'max', got "
                             f"{speed!r}") from None
        if not (s >= SPEED_MIN):
            raise InputError(f"speed must be >= {SPEED_MIN} (or 'max'), got {speed!r}")
        return s

    def set_speed(self, speed):
        with self.lock:
            self.speed = self._check_speed(speed)

    @property
    def robot(self):
        return self.sim.robot

    def set_robot(self, name):
        """Switch robot: a new simulator at rest in float, with the same switches."""
        with self.lock:
            old = self.sim
            kw = dict(self._sim_kw, friction=old.friction, torque_limits=old.torque_limits,
                      joint_stops=old.joint_stops, dt=old.dt)
            sim = Simulator(name, **kw)
            sim.joint_limit_potential = old.joint_limit_potential
            sim.warn = False
            if self._gather is not None:
                self.gather_stop()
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

    # -- time -------------------------------------------------------------------------------
    def advance(self, ticks):
        """Run ``ticks`` servo ticks now (under the lock). A divergence is reported and the
        arm goes to float; the recording so far stays in the gather."""
        with self.lock:
            sim = self.sim
            seen = len(sim.events)
            try:
                rec = sim.run_ticks(int(ticks), keep=False)
            except SimulationError as e:
                rec = e.recording
            self._flush_events(seen)
            if rec is not None and len(rec):
                self._absorb(rec)
            self._tick_event.notify_all()

    def _absorb(self, rec):
        if self._gather is not None:
            self._gather[1].append(rec)
        self.last_tau = rec.tau[-1].copy()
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

    def stop(self):
        """Stop the servo thread and save a gather in progress (returns what
        :meth:`gather_stop` returns)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with self.lock:
            return self.gather_stop()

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
        path = Path(path)
        _fmt(path)                       # unknown extension: a clear error now, not at stop
        with self.lock:
            if self._gather is not None:
                self.gather_stop()
            self._gather = (path, [])

    @property
    def gathering(self):
        return None if self._gather is None else self._gather[0]

    def gather_stop(self):
        """Stop gathering and save; returns (path, rows) or None if nothing was gathered."""
        with self.lock:
            if self._gather is None:
                return None
            path, recs = self._gather
            self._gather = None
            if not any(len(r) for r in recs):
                return path, 0
            rec = Recording.concatenate(recs)
            rec.meta.update({"dt": self.sim.dt})
            rec.save(path)
            return path, len(rec)

    # -- interaction ------------------------------------------------------------------------
    def drag(self, dest):
        """Drag the tool tip towards ``dest`` (world, m) with the spring force springk
        (dest - tip), as the original's mouse contact; ``None`` lets go."""
        with self.lock:
            if dest is None:
                self.sim.spring = None
            else:
                n = self.sim.robot.dof
                self.sim.spring = (n, np.zeros(3), np.asarray(dest, float), self.springk)

    def snapshot(self):
        """A consistent copy of what a view draws: t, q, mode, frames, traces, history."""
        with self.lock:
            sim = self.sim
            F = sim.robot.joint_frames(sim.q)           # the last one is the tip, T_0E
            return {"t": sim.t, "q": sim.q.copy(), "mode": sim.mode, "robot": sim.robot.name,
                    "frames": F, "fk": F[-1],
                    "trace": np.array(self.trace), "trace_d": np.array(self.trace_d),
                    "hist": {k: np.array(v) for k, v in self.hist.items()},
                    "gathering": self.gathering}
