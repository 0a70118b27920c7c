"""What a warm-up process of :func:`pumasim._warm.start` runs: ``python -m pumasim._warmup PART``
compiles one part of the servo loop (the control laws, the physics step, the compiled-law
state) into numba's cache, with the exact argument types the loop passes them.
"""
from __future__ import annotations

import sys


def _setup():
    """A proj2 simulator and the exact arguments its compiled loop passes to its parts."""
    import numpy as np
    from .sim import Simulator
    sim = Simulator("puma3")
    sim.set_mode("proj2")
    sp = sim.plan_setpoints(sim.dt * np.arange(2))
    kp, kv = (np.array(g, float) for g in sim.gains["proj2"])
    return sim, sp, kp, kv, sim.work_arrays()


def control():
    from . import _simkernels as sk
    sim, sp, kp, kv, W = _setup()
    L = sim.law_record("proj2", kp, kv)
    sk.control(sim.robot.kernel_model, L.flags, sim.q.copy(), sim.dq.copy(), L.kp, L.kv,
               *(a[0] for a in sp), L.lim, L.dq_max, L.obst, L.line, False, W[22][0],
               W[23][0], W[23][1], W[24], W)


def physics():
    from . import _simkernels as sk
    sim, sp, kp, kv, W = _setup()
    P = sim.physics_record()
    fr = (P.viscous, P.coulomb, P.static, P.q_min, P.q_max)
    q, dq, tau = sim.q.copy(), sim.dq.copy(), W[22][1]
    tau[:] = 0.0
    sk.physics_tick(sim.robot.kernel_model, fr, q, dq, tau, P.dt, P.nsub, P.flags[0], P.flags[2],
                    P.dq_bound, W)
    sk.finish_torque(q, tau, fr, P.tau_max, P.jl, P.flags[3], P.flags[1])
    sk.spring_torque(sim.robot.kernel_model, q, int(P.spring[0]), P.spring, tau, W[0])


def state():
    """The compiled user law's state (sk.servo_state), with the types the loop passes, into a
    state buffer of a law's layout (a built-in law's record has a 1-element placeholder)."""
    from . import _simkernels as sk
    from .servostate import PythonLawLayout, fill_state
    sim, sp, kp, kv, W = _setup()
    L = sim.law_record("proj2", kp, kv, PythonLawLayout([], sim.robot, len(kp)))
    SP = sk.Setpoints(*sp, 3)
    fill_state(sim.robot.kernel_model, L, sim.q.copy(), sim.dq.copy(), 0.0, 0.0, SP, 0, W)


def main(parts="all"):
    """Compile the parts named in ``parts`` (comma-separated, or "all"), in turn."""
    want = set(parts.split(","))
    for name, fn in (("control", control), ("physics", physics), ("state", state)):
        if name in want or "all" in want:
            fn()


if __name__ == "__main__":
    main(*sys.argv[1:2])
