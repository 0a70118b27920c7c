"""pumasim against Pinocchio, MuJoCo, Robotics Toolbox and Modern Robotics: same robot, same
work, one run.

    python -m benchmarks [--quick] [--json FILE] [--only SUBSTRING] [--conditions TEXT]
    python -m benchmarks --markdown FILE.json                    (or: pumasim bench)

Every case times pumasim and each installed peer doing the same work, the same way:

- the same inputs, the same quantities (one call of the peer's API per quantity where it has
  one, see peers.py), and in the closed loops the same setpoints, computed once for the whole
  run as one vectorised ``path.sample`` (as pumasim does, per 4096-tick chunk), the same law,
  and one classical RK4 step per 2 ms tick;
- the same timing: one warm-up call, then the median of ``repeat`` (3) timed calls, for
  pumasim and for every peer alike;
- the same cores where it matters: peers run on one core; pumasim's batch kernels and
  ``simulate_batch`` split their work over every core, so those cases are timed twice, on all
  cores and on one thread, and the table shows both (and the speed-up on one core each).

Every case that claims the peers compute the same thing checks it: the largest |difference|
of each peer's result from pumasim's over the case's sample (``agreement``; the closed loops:
the joint angles at every recorded tick and at the end), asserted within 1e-9 by
tests/test_bench_agreement.py. A case that cannot check says why (``no_agreement``); a case
that compares different algorithms says so and claims no speed-up (``comparable``: false).
Slow peers are timed on a subset and scaled (the notes say so). Peers that are not installed
are skipped with a note (pip install "pumasim[bench]").
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import pumasim

from . import peers as peer_mod

warnings.filterwarnings("ignore", category=DeprecationWarning)

PEERS = ("pinocchio", "mujoco", "rtb", "mr")
SLOW = ("rtb", "mr")                     # pure-Python peers: timed on subsets, scaled
TOL = 1e-9                               # what "agrees" means (tests/test_bench_agreement.py)

# the sizes of each configuration: full (the README's table), quick, tiny (the agreement test)
SIZES = {
    "full": dict(repeat=3, warm=True, single=200, single_slow=20, check=20,
                 batch=(("puma3", 1_000_000, None), ("puma560", 100_000, ("kin", "fwddyn"))),
                 batch_fast=20_000, batch_slow=200, batch_check=200,
                 proj3=20.0, slow_ticks=250, every=25,
                 sweep=1000, sweep_dur=5.0, sweep_runs=2, traj=1_000_000),
    "quick": dict(repeat=3, warm=True, single=100, single_slow=10, check=10,
                  batch=(("puma3", 100_000, ("kin", "fwddyn")),
                         ("puma560", 20_000, ("kin", "fwddyn"))),
                  batch_fast=5_000, batch_slow=50, batch_check=50,
                  proj3=5.0, slow_ticks=50, every=25,
                  sweep=100, sweep_dur=5.0, sweep_runs=2, traj=200_000),
    "tiny": dict(repeat=1, warm=False, single=8, single_slow=2, check=5,
                 batch=(("puma3", 30, None), ("puma560", 30, None)),
                 batch_fast=30, batch_slow=3, batch_check=10,
                 proj3=0.2, slow_ticks=30, every=5,
                 sweep=3, sweep_dur=0.2, sweep_runs=2, traj=2_000),
}


def timeit(fn, repeat=3, warm=True):
    """(median seconds of ``repeat`` calls after one warm-up call, the last result)."""
    if warm:
        fn()                                    # warm-up: compilation, caches
    ts = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


_rmod = importlib.import_module("pumasim.robot")
_smod = importlib.import_module("pumasim.sim")


class _OneCPU:
    """``os`` as pumasim.sim sees it, with one CPU (simulate_batch then runs on one thread)."""

    def __getattr__(self, name):
        return getattr(os, name)

    @staticmethod
    def cpu_count():
        return 1


@contextlib.contextmanager
def one_thread():
    """pumasim on one thread: its batch kernels and simulate_batch size their thread pools
    from the CPU count (pumasim has no public switch for it)."""
    cpus, osm = _rmod._CPUS, _smod.os
    _rmod._CPUS, _smod.os = 1, _OneCPU()
    try:
        yield
    finally:
        _rmod._CPUS, _smod.os = cpus, osm


def batch_threads(N):
    """The threads pumasim's batch kernels use for N configurations (robot._batched)."""
    cpus = _rmod._CPUS
    return 1 if N < 2 * _rmod._PAR_MIN or cpus == 1 else min(cpus, N // _rmod._PAR_MIN)


def _maxdiff(a, b):
    return float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))))


class Bench:
    def __init__(self, size="full"):
        self.size = size
        self.quick = size != "full"
        self.z = SIZES[size]
        self.rows = []
        self.notes = []
        self._peers = {}

    def timeit(self, fn):
        return timeit(fn, self.z["repeat"], self.z["warm"])

    def peers(self, name):
        if name not in self._peers:
            ps, notes = peer_mod.build(pumasim.robot(name))
            self._peers[name] = ps
            for n in notes:
                if n not in self.notes:
                    self.notes.append(n)
        return self._peers[name]

    def add(self, case, group, t_ps, peer_times=None, *, t_1t=None, threads=1, agree=None,
            agree_on=None, no_agree=None, comparable=True, note=None, **extra):
        """One row. ``agree``: {peer: max |peer - pumasim|} over ``agree_on``; or
        ``no_agree``: why the case does not check. ``comparable`` false: different
        algorithms, no speed-up claimed."""
        row = {"case": case, "group": group, "pumasim_s": t_ps,
               "pumasim_threads": threads, "peers_s": dict(peer_times or {}),
               "peer_threads": 1, "comparable": comparable}
        if t_1t is not None:
            row["pumasim_1thread_s"] = t_1t
        if agree is not None:
            row["agreement"] = dict(agree)
            row["agreement_on"] = agree_on
        else:
            row["no_agreement"] = no_agree or "no peer does this"
        if row["peers_s"] and comparable:
            fastest = min(row["peers_s"], key=row["peers_s"].get)
            row["fastest_peer"] = fastest
            base = t_1t if t_1t is not None else (t_ps if threads == 1 else None)
            if base is not None:
                row["speedup_vs_fastest"] = row["peers_s"][fastest] / base
            if threads > 1:
                row["speedup_vs_fastest_all_cores"] = row["peers_s"][fastest] / t_ps
        if note:
            row["note"] = note
        row.update(extra)
        self.rows.append(row)
        self._print(row)

    @staticmethod
    def _print(r):
        def f(v):
            return f"{v:9.3g}" if v is not None else f"{'-':>9s}"
        ps = r["peers_s"]
        cells = " ".join(f(ps.get(p)) for p in PEERS)
        sp = f"{r['speedup_vs_fastest']:7.1f}x" if "speedup_vs_fastest" in r else f"{'-':>8s}"
        ag = r.get("agreement")
        ds = f"{max(ag.values()):8.1e}" if ag else f"{'-':>8s}"
        print(f"{r['case'][:50]:50s} {r['pumasim_threads']:2d} {f(r['pumasim_s'])} "
              f"{f(r.get('pumasim_1thread_s'))} {cells} {sp} {ds}"
              + (f"  {r['note']}" if r.get("note") else ""), flush=True)


HEADER = (f"{'case':50s} {'th':>2s} {'pumasim':>9s} {'1 thread':>9s} {'pinocchio':>9s} "
          f"{'mujoco':>9s} {'rtb':>9s} {'mr':>9s} {'speedup':>8s} {'maxdiff':>8s}\n"
          f"(seconds; th: pumasim's threads, peers use one; speed-up: the fastest peer over "
          f"pumasim on one thread; maxdiff: the largest |peer - pumasim|)")


# -- kinematics and dynamics ----------------------------------------------------------------
QUANTITIES = (("kin", "tip position + geometric Jacobian"), ("mass", "mass matrix"),
              ("bias", "bias B"), ("grav", "gravity G"), ("invdyn", "inverse dynamics"),
              ("fwddyn", "forward dynamics"))
NARGS = {"kin": 1, "mass": 1, "bias": 2, "grav": 1, "invdyn": 3, "fwddyn": 3}


def _ours(r, attr):
    """pumasim's call for a quantity. The tip and its geometric Jacobian, what the peers
    return, take two calls (fk, jacobian_geometric): pumasim has no single call for them."""
    return {"kin": lambda q: (r.fk(q), r.jacobian_geometric(q)), "mass": r.mass_matrix,
            "bias": r.bias, "grav": r.gravity, "invdyn": r.inverse_dynamics,
            "fwddyn": r.forward_dynamics}[attr]


def _flat_ours(attr, out, N=None):
    """pumasim's result as one row per configuration (N: a batch)."""
    if attr == "kin":
        T, J = out
        if N is None:
            return np.r_[T[:3, 3], J.ravel()]
        return np.c_[T[:, :3, 3], J.reshape(N, -1)]
    return np.ravel(out) if N is None else np.reshape(out, (N, -1))


def _flat_peer(attr, out):
    return np.r_[out[0], np.ravel(out[1])] if attr == "kin" else np.ravel(out)


def _inputs(n, N, seed):
    rng = np.random.default_rng(seed)
    Q, DQ, DDQ = (rng.uniform(-1, 1, (N, n)) for _ in range(3))
    TAU = rng.uniform(-5, 5, (N, n))
    return {"kin": (Q,), "mass": (Q,), "grav": (Q,), "bias": (Q, DQ), "invdyn": (Q, DQ, DDQ),
            "fwddyn": (Q, DQ, TAU)}


def _per_call(B, fn, args, k):
    """Median seconds per call of fn over the first k argument tuples."""
    def run():
        for a in args[:k]:
            fn(*a)
    return B.timeit(run)[0] / k


KIN_NOTE = ("pumasim: fk + jacobian_geometric (two calls; pumasim has no single call for "
            "the tip position and its geometric Jacobian); Pinocchio: computeFrameJacobian; "
            "MuJoCo: mj_kinematics, mj_comPos, mj_jacBody")


def case_single(B, name):
    r = pumasim.robot(name)
    z = B.z
    S = z["single"]
    inputs = _inputs(r.dof, S, 0)
    for attr, label in QUANTITIES:
        A = [tuple(a[k] for a in inputs[attr]) for k in range(S)]
        fn = _ours(r, attr)
        t_ps = _per_call(B, fn, A, S)
        nc = min(z["check"], S)
        mine = [_flat_ours(attr, fn(*A[k])) for k in range(nc)]
        times, agree, sub = {}, {}, {}
        for p in B.peers(name):
            pf = getattr(p, attr)
            k = min(S, z["single_slow"]) if p.name in SLOW else S
            times[p.name] = _per_call(B, pf, A, k)
            if k < S:
                sub[p.name] = k
            agree[p.name] = max(_maxdiff(_flat_peer(attr, p.value(attr, *A[i])), mine[i])
                                for i in range(nc))
        note = KIN_NOTE if attr == "kin" else None
        B.add(f"{label}, one call ({name})", "single", t_ps, times, agree=agree,
              agree_on=f"{nc} random states", note=note,
              peer_subsets={p: f"{k} of {S} calls" for p, k in sub.items()})


def case_batch(B, name, N, only=None):
    """Batch calls: pumasim's leading batch axis (on all cores, and on one thread) against a
    Python loop over each peer (one core)."""
    r = pumasim.robot(name)
    z = B.z
    inputs = _inputs(r.dof, N, 1)
    th = batch_threads(N)
    for attr, label in QUANTITIES:
        if only is not None and attr not in only:
            continue
        arrs = inputs[attr]
        f = _ours(r, attr)

        def fn(f=f, arrs=arrs):
            return f(*arrs)
        t_ps, out = B.timeit(fn)
        if th > 1:
            with one_thread():
                t_1t, out1 = B.timeit(fn)
            assert _maxdiff(_flat_ours(attr, out1, N), _flat_ours(attr, out, N)) == 0.0
        else:
            t_1t = None
        nc = min(N, z["batch_check"])
        mine = _flat_ours(attr, out, N)[:nc]
        times, sub, agree = {}, {}, {}
        for p in B.peers(name):
            k = min(N, z["batch_slow"] if p.name in SLOW else z["batch_fast"])
            pf = getattr(p, attr)

            def loop(pf=pf, k=k):
                for i in range(k):
                    pf(*(a[i] for a in arrs))
            times[p.name] = B.timeit(loop)[0] * N / k
            if k < N:
                sub[p.name] = k
            agree[p.name] = max(_maxdiff(_flat_peer(attr, p.value(attr, *(a[i] for a in arrs))),
                                         mine[i]) for i in range(nc))
        note = ("peers timed on " + ", ".join(f"{p} {k}" for p, k in sub.items()) +
                f" configurations, scaled to {N:g}") if sub else None
        B.add(f"{label}, batch of {N:g} ({name})", "batch", t_ps, times, t_1t=t_1t,
              threads=th, agree=agree, agree_on=f"the first {nc} configurations of the batch",
              note=note)


# -- closed loops ---------------------------------------------------------------------------
def course_law(xd, dxd, kp, kv):
    """proj2/proj3's law on a peer's own kinematics, with the setpoints precomputed for every
    tick (xd, dxd: (ticks, 3)): F = -kp (x - xd) - kv (dx - dxd), tau = J^T F + G,
    x = (X, Z, alpha) of the planar arm."""
    sel = [0, 2, 4]

    def law(k, p, Jg, G, q, dq):
        J = Jg[sel]
        x = np.array([p[0], p[2], q.sum()])
        F = -kp * (x - xd[k]) - kv * (J @ dq - dxd[k])
        return J.T @ F + G
    return law


def _pumasim_after(sim, q0, mode, k, **gains):
    """pumasim's q after k ticks of ``mode`` from rest at q0 (untimed: the reference for a
    peer that ran only k ticks)."""
    sim.reset(q0)
    sim.set_mode(mode, **gains)
    sim.run_ticks(k, keep=False)
    return sim.q.copy()


def _loop_agreement(final, rows, ref_final, ref_rows):
    """max |peer - pumasim| over the recorded ticks the peer ran and at its last tick."""
    return max(_maxdiff(rows, ref_rows[:len(rows)]), _maxdiff(final, ref_final))


USER_LAW = ("def proj3(s):\n"
            "    F = -s.kp * (s.x - s.xd) - s.kv * (s.dx - s.dxd)\n"
            "    return s.J.T @ F + s.G\n")


def case_proj3(B):
    from pumasim.sim import course_circle, proj1_goal
    z = B.z
    r = pumasim.robot("puma3")
    q0 = proj1_goal(r)
    dur, dt, every = z["proj3"], 0.002, z["every"]
    nt = int(round(dur / dt))
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False, record_every=every)

    def run(s=sim):
        s.reset(q0)
        s.set_mode("proj3")
        rec = s.run(dur, keep=False)
        return s.q.copy(), rec.q.copy()
    t_ps, (ref_q, ref_rows) = B.timeit(run)
    path = course_circle("proj3")
    kp, kv = (np.array(g, float) for g in sim.gains["proj3"])
    times, finals, ticks, notes = {}, {}, {}, []
    for p in B.peers("puma3"):
        k = min(nt, z["slow_ticks"]) if p.name in SLOW else nt
        ticks[p.name] = k

        def peer_run(p=p, k=k):
            xd, dxd, _ = path.sample(dt * np.arange(k))   # once, vectorised, as pumasim
            return p.loop(q0, dt, k, course_law(xd, dxd, kp, kv), every)
        t, finals[p.name] = B.timeit(peer_run)
        times[p.name] = t * nt / k
        if k < nt:
            notes.append(f"{p.name} timed on {k} of {nt} ticks, scaled")
    sub = "; ".join(notes)

    def agreement(s, rf, rr):
        return {p: _loop_agreement(*finals[p], rf if ticks[p] == nt else
                                   _pumasim_after(s, q0, "proj3", ticks[p]), rr)
                for p in finals}
    on = (f"q at every recorded tick (every {every}) and at the last (the slow peers: over "
          f"the ticks they ran)")
    B.add(f"proj3 closed loop {dur:g} s, built-in law (puma3)", "proj3", t_ps, times,
          agree=agreement(sim, ref_q, ref_rows), agree_on=on,
          note="peers: the same law in Python, the same precomputed setpoints, one RK4 step "
               "per 2 ms tick" + (f"; {sub}" if sub else ""))
    # the same law written as a user controller file: compiled into the loop (the default,
    # load_controller(compile="auto")), and in Python (compile=False)
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "laws.py"
        f.write_text(USER_LAW)
        sims = {}
        for how in (True, False):
            sims[how] = pumasim.Simulator("puma3", friction=False, torque_limits=False,
                                          record_every=every)
            sims[how].load_controller(f, compile=how)
    assert "proj3" in sims[True].compiled_laws and not sims[False].compiled_laws
    t_c, (c_q, c_rows) = B.timeit(lambda: run(sims[True]))
    B.add(f"proj3 closed loop {dur:g} s, compiled user law (puma3)", "proj3", t_c, times,
          agree=agreement(sims[True], c_q, c_rows), agree_on=on,
          vs_builtin=t_c / t_ps,
          note=f"the law file compiled into the servo loop (load_controller, compile='auto'): "
               f"{t_c / t_ps:.2f}x the built-in law's time; the peers: as in the row above")
    t_u, (u_q, u_rows) = B.timeit(lambda: run(sims[False]))
    B.add(f"proj3 closed loop {dur:g} s, Python user law, compile=False (puma3)", "proj3",
          t_u, times, agree=agreement(sims[False], u_q, u_rows), agree_on=on,
          note="pumasim calls the law in Python each tick (a ServoState built in Python: x, J, "
               "dx, G), then its compiled RK4 step; the peers: as in the row above")


def case_sweep(B):
    from pumasim.sim import course_circle, proj1_goal
    z = B.z
    r = pumasim.robot("puma3")
    q0 = proj1_goal(r)
    N, dur, dt, every = z["sweep"], z["sweep_dur"], 0.002, z["every"]
    nt = int(round(dur / dt))
    rng = np.random.default_rng(1)
    KP = np.array([5000, 4500, 180]) * rng.uniform(0.5, 1.5, (N, 3))
    KV = np.array([150.0, 40.0, 11.0]) * rng.uniform(0.5, 1.5, (N, 3))

    def run():
        return pumasim.simulate_batch("puma3", "proj2", duration=dur, q0=q0, kp=KP, kv=KV,
                                      friction=False, torque_limits=False,
                                      record_every=every)
    th = max(1, min(os.cpu_count() or 1, N))
    t_ps, out = B.timeit(run)
    t_1t = None
    if th > 1:
        with one_thread():
            t_1t, out1 = B.timeit(run)
        assert _maxdiff(out1["q"], out["q"]) == 0.0
    path = course_circle("proj2")
    ref = pumasim.Simulator("puma3", friction=False, torque_limits=False, record_every=every)
    times, agree, notes = {}, {}, []
    runs = min(N, z["sweep_runs"])
    for p in B.peers("puma3"):
        k, nr = (min(nt, z["slow_ticks"]), 1) if p.name in SLOW else (nt, runs)
        # the setpoints once for the whole sweep, vectorised, as simulate_batch does
        t_sp, (xd, dxd, _) = B.timeit(lambda k=k: path.sample(dt * np.arange(k)))

        def peer_runs(p=p, k=k, nr=nr, xd=xd, dxd=dxd):
            return [p.loop(q0, dt, k, course_law(xd, dxd, KP[i], KV[i]), every)
                    for i in range(nr)]
        t, res = B.timeit(peer_runs)
        times[p.name] = (t_sp + t / nr * N) * nt / k
        agree[p.name] = max(_loop_agreement(final, rows, _pumasim_after(
            ref, q0, "proj2", k, kp=KP[i], kv=KV[i]), out["q"][i])
            for i, (final, rows) in enumerate(res))
        notes.append(f"{p.name} {nr} run{'s' * (nr > 1)}" +
                     (f" of {k} of {nt} ticks" if k < nt else ""))
    B.add(f"proj2 gain sweep, {N} runs of {dur:g} s (puma3)", "sweep", t_ps, times, t_1t=t_1t,
          threads=th, agree=agree, **_per_tick(t_1t if t_1t is not None else t_ps, N * nt),
          agree_on=f"q at every recorded tick (every {every}) and at the last, of the runs "
                   f"the peers ran (the slow peers: over the ticks they ran)",
          note="peers: one run after another with the setpoints computed once; timed on " +
               ", ".join(notes) + f", scaled to {N} runs")


# the machine's limit for a servo run-tick (puma3, proj2, RK4, one step per tick), counted:
# the law (chain, geometric Jacobian, gravity RNEA, J^T F) about 350 floating-point
# operations; each of the 4 RK4 stages the closed-form dynamics of a planar arm
# (pumasim._closedform: about 130 operations and 6 sines and cosines) + friction + a 3x3
# Cholesky solve, about 330; friction, limits and the update about 50: about 1,700 in all,
# with sin/cos, sqrt and a division counted as 20, 10 and 10. At 2 scalar operations a cycle
# (one FMA port busy, no SIMD across runs) and this machine's 2 to 3 GHz: about 0.34 us a
# run-tick a core. (With the general kernels in the stages, 850 each: about 3,800.)
LIMIT_FLOPS = 1700
LIMIT_FLOPS_PER_S = 2 * 2.5e9


def _per_tick(t_one_core, run_ticks):
    """The cost per run-tick on one core, next to the counted limit."""
    per = t_one_core / run_ticks
    lim = LIMIT_FLOPS / LIMIT_FLOPS_PER_S
    return {"per_run_tick_1core_s": per, "limit_per_run_tick_s": lim,
            "per_tick_note": f"{per * 1e6:.2f} us a run-tick on one core; the counted limit "
                             f"about {lim * 1e6:.2f} us ({LIMIT_FLOPS} operations at "
                             f"{LIMIT_FLOPS_PER_S / 1e9:.0f} G/s): {per / lim:.1f}x from it"}


V_STICK = 1e-3        # pumasim._simkernels.V_STICK


def friction_loop(peer, q0, dt, nt, law, every, visc, coul, taumax):
    """A peer's closed loop with pumasim's torque limits (tau clipped to +-taumax), viscous
    and Coulomb friction inside every RK4 stage, and the zero-crossing stop (a joint whose
    speed changes sign in a tick stops at its end). Not reproduced: pumasim's static friction
    (the stick test of joints slower than 1 mm/s at a tick's start)."""
    q, dq = np.array(q0, float), np.zeros(len(q0))
    rows = []
    kin, grav, fd = peer.kin, peer.grav, peer.fwddyn

    def fdf(q, dq, tau):
        return fd(q, dq, tau - visc * dq - coul * np.sign(dq))
    for k in range(nt):
        if k % every == 0:
            rows.append(q)
        p, J = kin(q)
        tau = np.clip(law(k, p, J, grav(q), q, dq), -taumax, taumax)
        s0 = np.sign(dq)
        q, dq = peer_mod._rk4(q, dq, tau, dt, fdf)
        dq = np.where((s0 != 0) & (np.sign(dq) == -s0), 0.0, dq)
    return q, np.array(rows)


def _friction_sweep_inputs(N, seed=2):
    rng = np.random.default_rng(seed)
    KP = np.array([5000, 4500, 180]) * rng.uniform(0.5, 1.5, (N, 3))
    KV = np.array([150.0, 40.0, 11.0]) * rng.uniform(0.5, 1.5, (N, 3))
    return KP, KV


def case_sweep_friction(B):
    """proj2 with friction and torque limits on, a different kp and kv per run."""
    from pumasim.sim import course_circle, proj1_goal
    z = B.z
    r = pumasim.robot("puma3")
    md = r.model
    q0 = proj1_goal(r)
    N, dur, dt, every = z["sweep"], z["sweep_dur"], 0.002, z["every"]
    nt = int(round(dur / dt))
    KP, KV = _friction_sweep_inputs(N)

    def run():
        return pumasim.simulate_batch("puma3", "proj2", duration=dur, q0=q0, kp=KP, kv=KV,
                                      friction=True, torque_limits=True, record_every=every)
    th = max(1, min(os.cpu_count() or 1, N))
    t_ps, out = B.timeit(run)
    t_1t = None
    if th > 1:
        with one_thread():
            t_1t, out1 = B.timeit(run)
        assert _maxdiff(out1["q"], out["q"]) == 0.0
    path = course_circle("proj2")
    times, diffs, notes = {}, {}, []
    runs = min(N, z["sweep_runs"])
    for p in B.peers("puma3"):
        if p.name in SLOW:
            continue
        t_sp, (xd, dxd, _) = B.timeit(lambda: path.sample(dt * np.arange(nt)))

        def peer_runs(p=p, xd=xd, dxd=dxd):
            return [friction_loop(p, q0, dt, nt, course_law(xd, dxd, KP[i], KV[i]), every,
                                  md.viscous, md.coulomb, md.tau_max) for i in range(runs)]
        t, res = B.timeit(peer_runs)
        times[p.name] = t_sp + t / runs * N
        diffs[p.name] = max(_maxdiff(rows, out["q"][i][:len(rows)])
                            for i, (_, rows) in enumerate(res))
        notes.append(f"{p.name} {runs} runs")
    dtext = ", ".join(f"{k} {v:.1e} rad" for k, v in diffs.items())
    B.add(f"proj2 sweep with friction and torque limits, a kp and kv per run, {N} runs of "
          f"{dur:g} s (puma3)", "friction", t_ps, times, t_1t=t_1t, threads=th,
          no_agree=f"the peers do less: torque limits, viscous and Coulomb friction in every "
                   f"RK4 stage and the zero-crossing stop, but not pumasim's static friction "
                   f"(the stick test at rest, which starts every run): q differs by {dtext} "
                   f"(the largest over the recorded ticks)",
          diff_without_stiction=diffs, **_per_tick(t_1t if t_1t is not None else t_ps, N * nt),
          note="peers: one run after another, the setpoints computed once; timed on " +
               ", ".join(notes) + f", scaled to {N} runs; Robotics Toolbox and Modern "
               "Robotics not run (minutes a run)")
    return KP, KV, q0, dur, every, out


def case_dask(B):
    """The friction sweep on a local Dask cluster of 1 and 2 worker processes (one thread
    each): simulate_batch(..., client=), equal to the local call."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        B.notes.append("dask not installed: no Dask rows (pip install 'pumasim[dask]')")
        return
    from pumasim.sim import proj1_goal
    z = B.z
    N, dur, every = z["sweep"], z["sweep_dur"], z["every"]
    KP, KV = _friction_sweep_inputs(N)
    q0 = proj1_goal(pumasim.robot("puma3"))
    kw = dict(duration=dur, q0=q0, kp=KP, kv=KV, friction=True, torque_limits=True,
              record_every=every)
    local = pumasim.simulate_batch("puma3", "proj2", **kw)
    t1 = None
    for w in (1, 2):
        with LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cl, Client(cl) as c:
            t, out = B.timeit(lambda: pumasim.simulate_batch("puma3", "proj2", client=c, **kw))
        same = all(np.array_equal(out[k], local[k]) for k in ("q", "dq", "tau", "status"))
        assert same, "the Dask sweep differs from the local call"
        t1 = t if w == 1 else t1
        B.add(f"the friction sweep on a local Dask cluster, {w} worker{'s' * (w > 1)} "
              f"({N} runs)", "dask", t, threads=w,
              no_agree="no peer does this; the result equals the local simulate_batch call "
                       "bit for bit (checked)",
              note=(f"{t1 / t:.2f}x the 1-worker time" if w == 2 else
                    "one process, one thread; the warm-up call starts the worker's numba "
                    "(loads the cache) and is not timed"), workers=w)


def case_report_cold(B):
    """A first ``pumasim report`` on a fresh machine: an empty NUMBA_CACHE_DIR, so every
    kernel compiles (in the report's process and its warm-up processes)."""
    import subprocess
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "pumasim.cli", "report", "--out", out,
                            "--quiet"], env=env, capture_output=True, text=True, timeout=900)
        t = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr[-2000:]
    line = next((ln for ln in p.stderr.splitlines() if "compiling" in ln), "")
    B.add("pumasim report, first run (empty numba cache: every kernel compiles)", "report", t,
          threads=2 if (os.cpu_count() or 1) > 1 else 1,
          note="one run, two processes (a warm-up process compiles the servo loop)" +
               (f"; it printed: {line.strip()!r}" if line else ""))


# -- trajectories ---------------------------------------------------------------------------
def _rtb():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox as rtb
    return rtb


def case_trajectories(B):
    from pumasim.trajectory import LSPB, CubicVia
    pts = np.random.default_rng(2).uniform(-1, 1, (5, 6))
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    M = B.z["traj"]
    t = np.linspace(0, 4, M)
    t_ps = B.timeit(lambda: CubicVia(pts, times).sample(t))[0]
    peer_t = {}
    try:
        rtb = _rtb()
        dtm = 4.0 / (M - 1)
        peer_t["rtb"] = B.timeit(lambda: rtb.mstraj(pts, dt=dtm, tacc=0.2,
                                                    tsegment=[1, 1, 1, 1]))[0]
    except ImportError:
        pass
    B.add(f"via-point trajectory, 6 joints, 5 points, {M:g} samples", "trajectory", t_ps,
          peer_t, comparable=False,
          no_agree="different algorithms: pumasim's CubicVia is piecewise cubic through the "
                   "points at the given times, rtb's mstraj is straight segments with "
                   "blends of its own",
          note="different algorithms (rtb: mstraj through the same via points): times for "
               "scale only, no speed-up claimed")
    # LSPB vs trapezoidal: the same profile (cruise velocity 1.5 D / tf)
    q0, qf, tf = np.zeros(6), np.linspace(0.5, 2.0, 6), 4.0
    D = qf - q0
    amax = 4.5 * np.abs(D) / tf ** 2                # tb = tf / 3 for every joint

    def ours():
        return LSPB(q0, qf, tf=tf, amax=amax).sample(t)
    t_ps, mine = B.timeit(ours)
    peer_t, agree = {}, {}
    try:
        rtb = _rtb()
        V = 1.5 * D / tf                            # rtb's default cruise velocity

        def theirs():
            return [rtb.trapezoidal(q0[j], qf[j], t, V=V[j]) for j in range(6)]
        peer_t["rtb"], got = B.timeit(theirs)
        agree["rtb"] = max(max(_maxdiff(got[j].q, mine[0][:, j]),
                               _maxdiff(got[j].qd, mine[1][:, j])) for j in range(6))
    except ImportError:
        pass
    B.add(f"LSPB / trapezoidal, 6 joints, {M:g} samples", "trajectory", t_ps, peer_t,
          agree=agree, agree_on="q and dq at every sample",
          note="rtb.trapezoidal per joint, the same cruise velocity and blend time")


def case_report(B):
    from pumasim.report import generate
    with tempfile.TemporaryDirectory() as tmp:
        t = B.timeit(lambda: generate(tmp, progress=False))[0]
    B.add("pumasim report, end to end (cached compile)", "report", t,
          threads=2 if (os.cpu_count() or 1) > 1 else 1,
          note="two processes: a second one writes the figures (plots.Saver) while the "
               "report computes the next section")


def case_view(B):
    """The live view while the servo runs proj2 in real time (no browser attached): the
    server-side cost of drawing one frame, and the frame rate of the draw loop (capped at
    the viewer's fps, 40)."""
    import socket
    from pumasim.live import LiveSim
    from pumasim.sim import proj1_goal
    from pumasim.viewer import Viewer
    live = LiveSim("puma3", speed=1.0)
    live.sim.reset(proj1_goal(live.robot))
    live.sim.set_mode("proj2")
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    v = Viewer(live, port=port, open_browser=False)
    draws = []
    draw = v._draw

    def timed_draw():                      # the draw loop looks _draw up on every frame
        t = time.perf_counter()
        draw()
        draws.append(time.perf_counter() - t)
    v._draw = timed_draw
    live.start()
    time.sleep(1.0)
    n0, k0, t0 = v.frames_drawn, len(draws), time.perf_counter()
    time.sleep(3.0)
    fps = (v.frames_drawn - n0) / (time.perf_counter() - t0)
    cost = draws[k0:]
    sim_t = live.sim.t
    v.close()
    live.stop()
    med = statistics.median(cost)
    B.add("live view, proj2 running: draw cost per frame (server side)", "view", med,
          note=f"frame rate {fps:.1f} frames/s (the draw loop is capped at {v.fps:g}; target "
               f">= 30), with the servo in real time (t = {sim_t:.1f} s simulated); draw cost: "
               f"the median of {len(cost)} frames (90th percentile "
               f"{np.percentile(cost, 90) * 1e3:.2f} ms)",
          fps=fps, draw_p90_s=float(np.percentile(cost, 90)))


# -- the run ----------------------------------------------------------------------------------
def machine():
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    info = {"cpu": cpu, "cores": os.cpu_count(), "os": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "pumasim": pumasim.__version__}
    for p in peer_mod.build(pumasim.robot("puma3"))[0]:
        info[p.name] = p.version
    return info


GROUPS = ("single", "batch", "proj3", "sweep", "friction", "dask", "trajectory", "report",
          "view")


def run_groups(B, only=None, groups=GROUPS):
    runners = {
        "single": lambda: [case_single(B, nm) for nm in ("puma3", "puma560")],
        "batch": lambda: [case_batch(B, nm, N, o) for nm, N, o in B.z["batch"]],
        "proj3": lambda: case_proj3(B),
        "sweep": lambda: case_sweep(B),
        "friction": lambda: case_sweep_friction(B),
        "dask": lambda: case_dask(B),
        "trajectory": lambda: case_trajectories(B),
        "report": lambda: (case_report(B), case_report_cold(B)),
        "view": lambda: case_view(B)}
    for name in groups:
        if only and only not in name:
            continue
        runners[name]()


def _fmt_t(v):
    if v is None:
        return "-"
    return f"{v * 1e6:.3g} us" if v < 1e-3 else f"{v * 1e3:.3g} ms" if v < 1 else f"{v:.3g} s"


def markdown(doc):
    """The tables of a --json file as Markdown (for the README)."""
    names = {"pinocchio": "Pinocchio", "mujoco": "MuJoCo", "rtb": "RTB", "mr": "MR"}
    out = ["| case | pumasim threads (peers: 1) | pumasim | pumasim, 1 thread | Pinocchio | MuJoCo | RTB | "
           "MR | speed-up vs fastest peer, 1 core each |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        ps = r["peers_s"]
        if not r.get("comparable", True):
            sp = "not comparable (different algorithm)"
        elif "speedup_vs_fastest" in r:
            sp = f"{r['speedup_vs_fastest']:.2g}x"
            if "speedup_vs_fastest_all_cores" in r:
                sp += f" ({r['speedup_vs_fastest_all_cores']:.2g}x on " \
                      f"{r['pumasim_threads']} threads)"
        else:
            sp = "-"
        out.append(f"| {r['case']} | {r['pumasim_threads']} | {_fmt_t(r['pumasim_s'])} | "
                   f"{_fmt_t(r.get('pumasim_1thread_s'))} | " +
                   " | ".join(_fmt_t(ps.get(p)) for p in PEERS) + f" | {sp} |")
    out += ["", "Agreement: the largest |peer − pumasim| over each case's sample "
            f"(tests/test_bench_agreement.py asserts every peer within {TOL:g}):", "",
            "| case | compared on | " + " | ".join(names[p] for p in PEERS) + " |",
            "|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        if not r["peers_s"]:
            continue
        ag = r.get("agreement")
        if ag is None:
            out.append(f"| {r['case']} | not compared: {r['no_agreement']} | " +
                       " | ".join("-" for _ in PEERS) + " |")
        else:
            out.append(f"| {r['case']} | {r['agreement_on']} | " +
                       " | ".join(f"{ag[p]:.1e}" if p in ag else "-" for p in PEERS) + " |")
    notes = [f"- {r['case']}: {r['note']}" for r in doc["rows"]
             if r.get("note") and not r["note"].startswith("peers timed on")]
    notes += [f"- {r['case']}, cost per run-tick: {r['per_tick_note']}" for r in doc["rows"]
              if r.get("per_tick_note")]
    if notes:
        out += ["", "Notes:"] + notes
    m = doc["machine"]
    out.append("")
    cond = f" {doc['conditions']}." if doc.get("conditions") else ""
    load = doc.get("loadavg")
    ld = (f" Load average (1 min) {load[0]:.1f} at the start, {load[1]:.1f} at the end."
          if load else "")
    smp = doc.get("load_samples")
    if smp:
        ld += (f" Sampled every 10 s during the run: median {statistics.median(smp):.1f}, "
               f"{min(smp):.1f} to {max(smp):.1f} (on {m.get('cores', '?')} cores; above "
               f"{m.get('cores', '?')} other jobs shared them).")
    out.append("Machine: " + ", ".join(f"{k} {v}" for k, v in m.items()) +
               f"; {'--quick' if doc['quick'] else 'full'} run, {doc['total_s']:.0f} s."
               + ld + cond)
    return "\n".join(out)


def _sample_load(samples, every=10.0):
    """Record the 1-minute load average every ``every`` s in a thread; returns its stop."""
    import threading
    if not hasattr(os, "getloadavg"):
        return lambda: None
    ev = threading.Event()

    def loop():
        while not ev.wait(every):
            samples.append(os.getloadavg()[0])
    th = threading.Thread(target=loop, daemon=True)
    th.start()
    return ev.set


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks")
    ap.add_argument("--quick", action="store_true", help="smaller cases (about a minute)")
    ap.add_argument("--json", help="write the table (and the machine) to this file")
    ap.add_argument("--only", help="run only the case groups whose name contains this text "
                    f"({', '.join(GROUPS)})")
    ap.add_argument("--conditions", help="a sentence on the run's conditions for the table "
                    "(e.g. 'measured with the machine shared with other jobs')")
    ap.add_argument("--markdown", metavar="JSON", help="print the table of a --json file as "
                    "Markdown and exit")
    a = ap.parse_args(argv)
    if a.markdown:
        print(markdown(json.loads(Path(a.markdown).read_text())))
        return 0
    B = Bench("quick" if a.quick else "full")
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    info = machine()
    print("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    print(HEADER)
    samples = []
    stop = _sample_load(samples)
    run_groups(B, a.only)
    stop()
    for n in B.notes:
        print("note:", n)
    total = time.perf_counter() - t0
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print(f"total {total:.0f} s; load average {load0} -> {load1}")
    if a.json:
        Path(a.json).write_text(json.dumps({"machine": info, "quick": a.quick,
                                            "total_s": total, "rows": B.rows,
                                            "loadavg": [load0, load1] if load0 is not None
                                            else None, "load_samples": samples,
                                            "conditions": a.conditions,
                                            "notes": B.notes}, indent=1))
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
