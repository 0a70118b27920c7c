"""What a warm-up process of :func:`pumasim._warm.start` runs: ``python -m pumasim._warmup PARTS``
compiles parts of the servo loop (the control laws, the physics step, the compiled-law state,
the loop itself) into numba's cache, with the exact argument types the loop passes them.
"""
from __future__ import annotations

import sys


def _no_kinematics():
    """Make the Robot's x and J return zeros of their shapes in this process. A warm-up needs
    the types of the loop's arguments, not their values, and the report's own process
    compiles the Robot's kernels at the same time: computed here, the Simulator's first x
    compiled them twice (4 CPU-s of each warm-up process)."""
    import numpy as np
    from .robot import Robot

    def xj(self, q, want_x, want_j, geometric=False):
        lead = np.shape(q)[:-1]
        return (np.zeros(lead + (self.m,)) if want_x else None,
                np.zeros(lead + (6 if geometric else self.m, self.dof)) if want_j else None)
    Robot._xj = xj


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
                    P.dq_bound, False, W)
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


def loop():
    """The servo loop around the parts (sk.run_ticks, through a Simulator's run): it loads
    the parts that are in the cache by now and compiles the others."""
    sim = _setup()[0]
    sim.run_ticks(2, keep=False)


def finish(procs, timeout=300):
    """In the process that started the warm-up processes (:func:`pumasim._warm.start`):
    compile the parts none of them took (when any was started), then wait for them."""
    from . import _warm
    given = set()
    for p in procs or ():
        given.update(getattr(p, "parts", _warm.PARTS))
    if procs:
        try:
            for name in _warm.PARTS:
                if name not in given:
                    _part(name)()
        except Exception:                 # a failure here only means compiling later
            pass
    _warm.finish(procs, timeout)


def _part(name):
    """The function of this module that compiles part ``name`` of pumasim._warm.PARTS."""
    return globals()[name]


def main(parts="all"):
    """Compile the parts named in ``parts`` (comma-separated, or "all"), in the order of
    pumasim._warm.PARTS."""
    from . import _warm
    want = set(parts.split(","))
    for name in _warm.PARTS:
        if name in want or "all" in want:
            _part(name)()


if __name__ == "__main__":          # a warm-up process (only there: it changes the Robot)
    _no_kinematics()
    main(*sys.argv[1:2])
