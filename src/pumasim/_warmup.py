"""What a warm-up process of :func:`pumasim._warm.start` runs: ``python -m pumasim._warmup PARTS``
compiles parts of the servo loop that a run with a built-in law needs (the control laws, the
physics step, the loop itself) into numba's cache, with the exact types the loop passes them.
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
    """A proj2 simulator and the arguments of its compiled loop (sk.run_ticks, as
    Simulator._run_chunk passes them, without the first-class functions), and the
    signatures of the loop's parts (pumasim.servostate.loop_signatures)."""
    import numpy as np
    from . import _simkernels as sk
    from .servostate import loop_signatures
    from .sim import Simulator
    sim = Simulator("puma3")
    sim.set_mode("proj2")
    sp = sim.plan_setpoints(sim.dt * np.arange(2))
    kp, kv = (np.array(g, float) for g in sim.gains["proj2"])
    # (no closed form here: it is a part of its own, closed_form(), and the loop's types are
    # the same either way)
    K, P, L, W = sim.robot.kernel_model, sim.physics_record(closed_form=False), \
        sim.law_record("proj2", kp, kv), \
        sim.work_arrays()
    SP = sk.Setpoints(*sp, 3)
    args = (K, P, L, None, SP, sim.q.copy(), sim.dq.copy(), 0.0, 1,
            sk.Record(*sim._scratch_rec(2)), W)
    return sim, args, loop_signatures(K, P, L, SP, args[5], W)


def _helpers_first(sim, args):
    """Compile the control laws' helpers one by one before the laws themselves
    (_simkernels.control_helpers: the kinematics ones the report's own process needs too
    come first). Compiled inside the laws, they came after the laws' typing, and both
    processes compiled the kinematics helpers at the same time (about 2 CPU-s). A helper
    given other types than the laws pass it would only compile a variant for nothing
    (tests/test_warm.py checks that none recompiles)."""
    from numba import typeof, types
    from . import _simkernels as sk
    K, q, W = args[0], args[5], args[10]
    for fn, values in sk.control_helpers(K, q, W, sim.robot.m, sim.robot.m_task):
        fn.compile(tuple(types.none if v is None else typeof(v) for v in values))


def closed_form():
    """The closed-form dynamics of the report's arm (derived with sympy, then kept: the
    report's process finds it, or waits for it, when its first run needs it)."""
    from .sim import Simulator
    Simulator("puma3").closed_form()


def control():
    from . import _simkernels as sk
    sim, args, sigs = _setup()
    _helpers_first(sim, args)
    sk.control.get_compile_result(sigs["control"])


def physics():
    """The physics step, after the two small parts the loop calls directly (first, so that
    the loop compiling in the warm-up process meanwhile finds them in the cache)."""
    from . import _simkernels as sk
    sim, args, sigs = _setup()
    P, W = args[1], args[10]
    fr = (P.viscous, P.coulomb, P.static, P.q_min, P.q_max)
    q, tau = sim.q.copy(), W[22][1]
    tau[:] = 0.0
    sk.finish_torque(q, tau, fr, P.tau_max, P.jl, P.flags[3], P.flags[1])
    sk.spring_torque(sim.robot.kernel_model, q, int(P.spring[0]), P.spring, tau, W[0])
    sk.physics_tick.get_compile_result(sigs["physics"])


def loop():
    """The servo loop around the parts (sk.run_ticks), with the stand-ins a built-in law
    gives it for a user law and the servo state: compiled without its parts (it calls them
    through their addresses), so it needs none of them compiled first."""
    from . import servostate
    sim, args, sigs = _setup()
    fns = servostate.loop_functions()
    for name, fn in zip(servostate.LOOP_FUNCTIONS, fns):
        if name in ("law", "state", "dyn"):
            fn.get_compile_result(sigs[name])
    servostate.compile_loop(args)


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
