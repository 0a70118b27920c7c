"""pumasim against Pinocchio, MuJoCo, Robotics Toolbox and Modern Robotics: same robot, same
work, one run.

    python -m benchmarks [--quick] [--json FILE] [--only SUBSTRING]     (or: pumasim bench)

Every case prints the median time of pumasim and of each installed peer, the speed-up of
pumasim over the fastest peer (> 1: pumasim is faster) and the largest numerical
disagreement with Pinocchio over the case's sample (pumasim's and every peer's). Peers run
their own Python API one configuration / one tick at a time, the way a user would drive them;
slow peers are timed on a subset and scaled (the table says so). Peers that are not installed
are skipped with a note (pip install "pumasim[bench]").
"""
from __future__ import annotations

import argparse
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


def timeit(fn, repeat=5, warm=True):
    if warm:
        fn()                                    # warm-up: compilation, caches
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


class Bench:
    def __init__(self, quick):
        self.quick = quick
        self.rows = []
        self.notes = []
        self._peers = {}

    def peers(self, name):
        if name not in self._peers:
            ps, notes = peer_mod.build(pumasim.robot(name))
            self._peers[name] = ps
            for n in notes:
                if n not in self.notes:
                    self.notes.append(n)
        return self._peers[name]

    def add(self, case, t_ps, peer_times=None, diffs=None, note=None):
        row = {"case": case, "pumasim_s": t_ps, "peers_s": dict(peer_times or {}),
               "max_diff_vs_pinocchio": dict(diffs or {})}
        if row["peers_s"]:
            fastest = min(row["peers_s"], key=row["peers_s"].get)
            row["fastest_peer"] = fastest
            row["speedup_vs_fastest"] = row["peers_s"][fastest] / t_ps
        if note:
            row["note"] = note
        self.rows.append(row)
        self._print(row)

    @staticmethod
    def _print(r):
        def f(v):
            return f"{v:9.3g}" if v is not None else f"{'-':>9s}"
        ps = r["peers_s"]
        cells = " ".join(f(ps.get(p)) for p in ("pinocchio", "mujoco", "rtb", "mr"))
        sp = f"{r['speedup_vs_fastest']:7.1f}x" if "speedup_vs_fastest" in r else f"{'-':>8s}"
        d = r["max_diff_vs_pinocchio"].get("pumasim")       # peers' own: in the JSON
        ds = f"{d:8.1e}" if d is not None else f"{'-':>8s}"
        print(f"{r['case'][:52]:52s} {f(r['pumasim_s'])} {cells} {sp} {ds}"
              + (f"  {r['note']}" if r.get("note") else ""), flush=True)


HEADER = (f"{'case':52s} {'pumasim':>9s} {'pinocchio':>9s} {'mujoco':>9s} {'rtb':>9s} "
          f"{'mr':>9s} {'speedup':>8s} {'maxdiff':>8s}   (seconds; speed-up over the fastest "
          f"peer; pumasim's largest |difference| from Pinocchio)")


# -- kinematics and dynamics ----------------------------------------------------------------
def _per_call(fn, args_list, reps):
    """Median seconds per call of fn over a list of argument tuples."""
    def run():
        for a in args_list[:reps]:
            fn(*a)
    return timeit(run, 3) / min(reps, len(args_list))


def _maxdiff(a, b):
    return float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))))


def case_single(B, name):
    r = pumasim.robot(name)
    rng = np.random.default_rng(0)
    n = r.dof
    S = 200
    Q, DQ, DDQ = (rng.uniform(-1, 1, (S, n)) for _ in range(3))
    TAU = rng.uniform(-5, 5, (S, n))
    ours = {
        "x + J": (lambda q: r.x_and_jacobian(q), lambda q: np.r_[r.fk(q)[:3, 3],
                                                                r.jacobian_geometric(q).ravel()],
                  "kin", lambda k, q: np.r_[k[0], np.asarray(k[1]).ravel()], 1),
        "mass matrix": (r.mass_matrix, r.mass_matrix, "mass", None, 1),
        "bias B": (r.bias, r.bias, "bias", None, 2),
        "gravity G": (r.gravity, r.gravity, "grav", None, 1),
        "inverse dynamics": (r.inverse_dynamics, r.inverse_dynamics, "invdyn", None, 3),
        "forward dynamics": (r.forward_dynamics, r.forward_dynamics, "fwddyn", None, 3),
    }
    reps = 100 if B.quick else S
    for label, (fn, val, attr, conv, nargs) in ours.items():
        def args(k):
            base = (Q[k], DQ[k], TAU[k] if attr == "fwddyn" else DDQ[k])
            return base[:nargs]
        A = [args(k) for k in range(S)]
        t_ps = _per_call(fn, A, reps)
        times, diffs = {}, {}
        pin = None
        for p in B.peers(name):
            pf = getattr(p, attr)
            pr = 20 if p.name in ("rtb", "mr") else reps
            times[p.name] = _per_call(pf, A, pr)
            vals = [p.value(attr, *A[k]) if conv is None else conv(p.value(attr, *A[k]), None)
                    for k in range(20)]
            if p.name == "pinocchio":
                pin = vals
        if pin is not None:
            mine = [val(*A[k]) for k in range(20)]
            diffs["pumasim"] = max(_maxdiff(a, b) for a, b in zip(mine, pin))
            for p in B.peers(name):
                if p.name != "pinocchio":
                    vals = [p.value(attr, *A[k]) if conv is None else
                            conv(p.value(attr, *A[k]), None) for k in range(20)]
                    diffs[p.name] = max(_maxdiff(a, b) for a, b in zip(vals, pin))
        B.add(f"{label}, one call ({name})", t_ps, times, diffs)


def case_batch(B, name, N):
    """Batch calls: pumasim's leading batch axis against a Python loop over each peer."""
    r = pumasim.robot(name)
    rng = np.random.default_rng(1)
    n = r.dof
    Q, DQ, DDQ = (rng.uniform(-1, 1, (N, n)) for _ in range(3))
    TAU = rng.uniform(-5, 5, (N, n))
    cases = [("x + J", lambda: r.x_and_jacobian(Q), "kin", (Q,)),
             ("mass matrix", lambda: r.mass_matrix(Q), "mass", (Q,)),
             ("bias B", lambda: r.bias(Q, DQ), "bias", (Q, DQ)),
             ("gravity G", lambda: r.gravity(Q), "grav", (Q,)),
             ("inverse dynamics", lambda: r.inverse_dynamics(Q, DQ, DDQ), "invdyn", (Q, DQ, DDQ)),
             ("forward dynamics", lambda: r.forward_dynamics(Q, DQ, TAU), "fwddyn", (Q, DQ, TAU))]
    if name != "puma3" or B.quick:
        cases = [c for c in cases if c[2] in ("kin", "fwddyn")]
    for label, fn, attr, arrs in cases:
        t_ps = timeit(fn, 3)
        times = {}
        sub = {}
        for p in B.peers(name):
            k = min(N, 2000 if p.name in ("rtb", "mr") else 20000)
            if B.quick:
                k = min(k, 300 if p.name in ("rtb", "mr") else 5000)
            pf = getattr(p, attr)

            def loop(pf=pf, k=k):
                for i in range(k):
                    pf(*(a[i] for a in arrs))
            times[p.name] = timeit(loop, 1, warm=False) * N / k
            sub[p.name] = k
        diffs = {}
        pins = [p for p in B.peers(name) if p.name == "pinocchio"]
        if pins and attr == "kin":
            pin = pins[0]
            J = r.jacobian_geometric(Q[:200])
            diffs["pumasim"] = max(_maxdiff(J[i], pin.kin(Q[i])[1]) for i in range(200))
        elif pins:
            pin = pins[0]
            mine = fn()[:200] if attr != "kin" else None
            diffs["pumasim"] = max(_maxdiff(mine[i], pin.value(attr, *(a[i] for a in arrs)))
                                   for i in range(200))
        note = ("peers timed on " + ", ".join(f"{p} {k}" for p, k in sub.items()) +
                f" configurations, scaled to {N:g}") if sub else None
        B.add(f"{label}, batch of {N:g} ({name})", t_ps, times, diffs, note)


# -- closed loops ---------------------------------------------------------------------------
def _course_law(path, kp, kv):
    """proj2/proj3's law on a peer's own kinematics: F = -kp (x - xd) - kv (dx - dxd),
    tau = J^T F + G, x = (X, Z, alpha) of the planar arm."""
    sel = [0, 2, 4]

    def law(t, p, Jg, G, q, dq):
        xd, dxd, _ = path.sample(np.array([t]))
        J = Jg[sel]
        x = np.array([p[0], p[2], q.sum()])
        F = -kp * (x - xd[0]) - kv * (J @ dq - dxd[0])
        return J.T @ F + G
    return law


def case_proj3(B):
    from pumasim.sim import course_circle, proj1_goal
    r = pumasim.robot("puma3")
    q0 = proj1_goal(r)
    dur = 20.0 if not B.quick else 5.0
    dt = 0.002
    nt = int(round(dur / dt))
    sim = pumasim.Simulator("puma3", friction=False, torque_limits=False)

    def run():
        sim.reset(q0)
        sim.set_mode("proj3")
        sim.run(dur)
    t_ps = timeit(run, 3)
    ref_q = sim.q.copy()
    path = course_circle("proj3")
    kp, kv = sim.gains["proj3"]
    law = _course_law(path, kp, kv)
    times, diffs, notes = {}, {}, []
    pin_q = None
    for p in B.peers("puma3"):
        k = nt if p.name in ("pinocchio", "mujoco") else min(nt, 50 if B.quick else 250)
        t = timeit(lambda p=p, k=k: p.loop(q0, dt, k, law), 1, warm=False)
        times[p.name] = t * nt / k
        if k < nt:
            notes.append(f"{p.name} timed on {k} ticks, scaled")
        if p.name == "pinocchio":
            pin_q = p.loop(q0, dt, nt, law)
        elif k == nt:
            diffs[p.name] = _maxdiff(p.loop(q0, dt, nt, law), pin_q) if pin_q is not None \
                else None
    if pin_q is not None:
        diffs["pumasim"] = _maxdiff(ref_q, pin_q)
    diffs = {k: v for k, v in diffs.items() if v is not None}
    B.add(f"proj3 closed loop {dur:g} s, built-in law (puma3)", t_ps, times, diffs,
          "; ".join(notes) + "; final q compared" if notes else "final q compared")
    # the same law written as a plain Python user controller
    src = ("def proj3(s):\n"
           "    F = -s.kp * (s.x - s.xd) - s.kv * (s.dx - s.dxd)\n"
           "    return s.J.T @ F + s.G\n")
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "laws.py"
        f.write_text(src)
        simu = pumasim.Simulator("puma3", friction=False, torque_limits=False)
        simu.load_controller(f)

    def runu():
        simu.reset(q0)
        simu.set_mode("proj3")
        simu.run(dur)
    t_u = timeit(runu, 1)
    du = {"pumasim": _maxdiff(simu.q, pin_q)} if pin_q is not None else {}
    B.add(f"proj3 closed loop {dur:g} s, Python user law (puma3)", t_u, times, du,
          "peers: the same law in Python, as above")


def case_sweep(B):
    from pumasim.sim import course_circle, proj1_goal
    r = pumasim.robot("puma3")
    q0 = proj1_goal(r)
    N = 1000 if not B.quick else 100
    dur, dt = 5.0, 0.002
    rng = np.random.default_rng(1)
    KP = np.array([5000, 4500, 180]) * rng.uniform(0.5, 1.5, (N, 3))
    KV = np.broadcast_to([150.0, 40.0, 11.0], (N, 3))

    def run():
        return pumasim.simulate_batch("puma3", "proj2", duration=dur, q0=q0, kp=KP, kv=KV,
                                      friction=False, torque_limits=False, record_every=25)
    out = run()
    t_ps = timeit(run, 1, warm=False)
    last = (out["q"].shape[1] - 1) * 25          # the tick of the last recorded row
    path = course_circle("proj2")
    times, diffs = {}, {}
    nt = int(round(dur / dt))
    for p in B.peers("puma3"):
        if p.name not in ("pinocchio", "mujoco"):
            continue                       # minutes per run: the per-tick costs above show it
        k = 2
        t0 = time.perf_counter()
        for i in range(k):
            p.loop(q0, dt, nt, _course_law(path, KP[i], KV[i]))
        times[p.name] = (time.perf_counter() - t0) / k * N
        if p.name == "pinocchio":           # the state at the last recorded tick, runs 0, 1
            qs = [p.loop(q0, dt, last, _course_law(path, KP[i], KV[i])) for i in range(k)]
            diffs["pumasim"] = _maxdiff(out["q"][:k, -1], np.array(qs))
    diffs = {a: b for a, b in diffs.items() if b is not None}
    B.add(f"proj2 gain sweep, {N} runs of {dur:g} s (puma3)", t_ps, times, diffs,
          "peers: one run after another, timed on 2 runs, scaled; rtb / mr not run (minutes "
          "per run)")


# -- trajectories ---------------------------------------------------------------------------
def case_trajectories(B):
    from pumasim.trajectory import LSPB, CubicVia
    pts = np.random.default_rng(2).uniform(-1, 1, (5, 6))
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    M = 1_000_000 if not B.quick else 200_000
    t = np.linspace(0, 4, M)
    t_ps = timeit(lambda: CubicVia(pts, times).sample(t), 3)
    peer_t, diffs, note = {}, {}, None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb
        dtm = 4.0 / (M - 1)
        peer_t["rtb"] = timeit(lambda: rtb.mstraj(pts, dt=dtm, tacc=0.2, tsegment=[1, 1, 1, 1]),
                               1, warm=False)
        note = "rtb: mstraj through the same via points (its own blends)"
    except ImportError:
        note = "rtb not installed"
    B.add(f"via-point trajectory, 6 joints, 5 points, {M:g} samples", t_ps, peer_t, diffs, note)
    # LSPB vs trapezoidal: the same profile (cruise velocity 1.5 D / tf)
    q0, qf, tf = np.zeros(6), np.linspace(0.5, 2.0, 6), 4.0
    D = qf - q0
    amax = 4.5 * np.abs(D) / tf ** 2                # tb = tf / 3 for every joint

    def ours():
        return LSPB(q0, qf, tf=tf, amax=amax).sample(t)
    t_ps = timeit(ours, 3)
    peer_t, diffs = {}, {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb
        V = 1.5 * D / tf                            # rtb's default cruise velocity

        def theirs():
            return [rtb.trapezoidal(q0[j], qf[j], t, V=V[j]) for j in range(6)]
        peer_t["rtb"] = timeit(theirs, 1)
        got = theirs()
        mine = ours()[0]
        diffs["rtb (vs pumasim)"] = max(_maxdiff(got[j].q, mine[:, j]) for j in range(6))
    except ImportError:
        pass
    d = diffs.get("rtb (vs pumasim)")
    B.add(f"LSPB / trapezoidal, 6 joints, {M:g} samples", t_ps, peer_t, diffs,
          "rtb.trapezoidal per joint, same cruise velocity and blend time" +
          (f": the two agree to {d:.1e}" if d is not None else ""))


def case_report(B):
    from pumasim.report import generate
    with tempfile.TemporaryDirectory() as tmp:
        t = timeit(lambda: generate(tmp, progress=False), 1)
    B.add("pumasim report, end to end (cached compile)", t, {}, {}, "no peer does this")


def case_view(B):
    """The live view's redraw rate while the servo runs proj2 in real time (no browser
    attached: the server-side cost of a frame)."""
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
    live.start()
    time.sleep(1.0)
    n0, t0 = v.frames_drawn, time.perf_counter()
    time.sleep(3.0)
    fps = (v.frames_drawn - n0) / (time.perf_counter() - t0)
    sim_rate = live.sim.t
    v.close()
    live.stop()
    B.add("live view: one frame (server side), proj2 running", 1.0 / fps, {}, {},
          f"{fps:.1f} frames/s (target >= 30) with the servo in real time "
          f"(t = {sim_rate:.1f} s simulated)")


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


def markdown(doc):
    """The table of a --json file as Markdown (for the README)."""
    def f(v):
        if v is None:
            return "-"
        return f"{v * 1e6:.3g} us" if v < 1e-3 else f"{v * 1e3:.3g} ms" if v < 1 else \
            f"{v:.3g} s"
    out = ["| case | pumasim | Pinocchio | MuJoCo | RTB | MR | speed-up vs fastest peer | "
           "max diff vs Pinocchio |", "|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        ps = r["peers_s"]
        d = r["max_diff_vs_pinocchio"].get("pumasim")
        out.append(f"| {r['case']} | {f(r['pumasim_s'])} | " +
                   " | ".join(f(ps.get(p)) for p in ("pinocchio", "mujoco", "rtb", "mr")) +
                   f" | {r['speedup_vs_fastest']:.1f}x |" if "speedup_vs_fastest" in r else
                   f"| {r['case']} | {f(r['pumasim_s'])} | - | - | - | - | - |")
        out[-1] += f" {d:.1e} |" if d is not None else " - |"
    notes = [f"- {r['case']}: {r['note']}" for r in doc["rows"]
             if r.get("note") and not r["note"].startswith("peers timed on")]
    if notes:
        out += ["", "Notes:"] + notes
    m = doc["machine"]
    out.append("")
    out.append("Machine: " + ", ".join(f"{k} {v}" for k, v in m.items()) +
               f"; {'--quick' if doc['quick'] else 'full'} run, {doc['total_s']:.0f} s.")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks")
    ap.add_argument("--quick", action="store_true", help="smaller cases (under 2 minutes)")
    ap.add_argument("--json", help="write the table (and the machine) to this file")
    ap.add_argument("--only", help="run only the cases whose group contains this text")
    ap.add_argument("--markdown", metavar="JSON", help="print the table of a --json file as "
                    "Markdown and exit")
    a = ap.parse_args(argv)
    if a.markdown:
        print(markdown(json.loads(Path(a.markdown).read_text())))
        return 0
    B = Bench(a.quick)
    t0 = time.perf_counter()
    info = machine()
    print("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    print(HEADER)
    groups = [("single", lambda: [case_single(B, nm) for nm in ("puma3", "puma560")]),
              ("batch", lambda: [case_batch(B, "puma3", 1_000_000 if not a.quick else 100_000),
                                 case_batch(B, "puma560", 100_000 if not a.quick else 20_000)]),
              ("proj3", lambda: case_proj3(B)),
              ("sweep", lambda: case_sweep(B)),
              ("trajectory", lambda: case_trajectories(B)),
              ("report", lambda: case_report(B)),
              ("view", lambda: case_view(B))]
    for name, fn in groups:
        if a.only and a.only not in name:
            continue
        fn()
    for n in B.notes:
        print("note:", n)
    total = time.perf_counter() - t0
    print(f"total {total:.0f} s")
    if a.json:
        Path(a.json).write_text(json.dumps({"machine": info, "quick": a.quick,
                                            "total_s": total, "rows": B.rows,
                                            "notes": B.notes}, indent=1))
        print(f"wrote {a.json}")


if __name__ == "__main__":
    sys.exit(main())
