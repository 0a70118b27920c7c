"""Compile (into numba's on-disk cache) the servo loop in other processes.

The first run on a fresh machine spends most of its time compiling. ``pumasim report`` starts
two processes at once: one compiles the control laws, the other the physics step, on the
second core and in between, while the report's kinematics sections compile and draw; the
servo loop around them then compiles in the report's process, loading both from the cache.
With a warm cache they only load and exit. A failure here only means compiling later.
"""
from __future__ import annotations

import subprocess
import sys

PARTS = ("control", "physics")


def start():
    """Start the warm-up processes; returns them (an empty list if they could not start)."""
    procs = []
    for part in PARTS:
        try:
            procs.append(subprocess.Popen([sys.executable, "-m", "pumasim._warm", part],
                                          stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
        except OSError:
            pass
    return procs


def finish(procs, timeout=300):
    """Wait for the warm-up processes."""
    for p in procs or ():
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()


def _setup():
    """A proj2 simulator and the exact arguments its compiled loop passes to its parts."""
    import numpy as np
    from .sim import Simulator
    sim = Simulator("puma3")
    sim.set_mode("proj2")
    sp = sim._plan.setpoints(sim.dt * np.arange(2))
    arrays = sim._arrays()
    kp, kv = (np.array(g, float) for g in sim.gains["proj2"])
    return sim, sp, arrays, kp, kv, sim._work()


def control():
    from . import _simkernels as sk
    from .modes import law_flags
    sim, sp, _, kp, kv, W = _setup()
    obst, line, lim = sim._arrays()
    sk.control(sim.robot._K, law_flags("proj2"), sim.q.copy(), sim.dq.copy(), kp, kv,
               *(a[0] for a in sp), lim, sim.dq_max, obst, line, False, W[22][0], W[23][0],
               W[23][1], W[24], W)


def physics():
    from . import _simkernels as sk
    sim, sp, _, kp, kv, W = _setup()
    P = sim._physics()
    fr = (P.viscous, P.coulomb, P.static, P.q_min, P.q_max)
    q, dq, tau = sim.q.copy(), sim.dq.copy(), W[22][1]
    tau[:] = 0.0
    sk.physics_tick(sim.robot._K, fr, q, dq, tau, sim.dt, sim.substeps, bool(P.flags[0]),
                    bool(P.flags[2]), sim.dq_bound, W)
    sk.finish_torque(q, tau, fr, P.tau_max, P.jl, bool(P.flags[3]), bool(P.flags[1]))
    sk.spring_torque(sim.robot._K, q, 3, P.spring, tau, W[0])


def main(part="all"):
    if part in ("control", "all"):
        control()
    if part in ("physics", "all"):
        physics()


if __name__ == "__main__":
    main(*sys.argv[1:2])
