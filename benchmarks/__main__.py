"""pumasim benchmarks against Pinocchio (and MuJoCo where installed), same work, one run.

    python -m benchmarks [--quick] [--json FILE]

Each case prints the median time of pumasim and of each peer, the ratio (peer / pumasim,
> 1 means pumasim is faster) and the largest disagreement with Pinocchio. Peers that are not
installed are skipped with a note (pip install "pumasim[bench]").
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import pumasim


def timeit(fn, repeat=5):
    fn()                                    # warm-up (compilation, caches)
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def pin_model(r):
    import pinocchio as pin
    m = pin.buildModelFromXML(r.to_urdf())
    m.gravity.linear = r.gravity_vector
    m.armature = r.armature
    return pin, m, m.createData()


def case_xj_batch(N, rows):
    r = pumasim.robot("puma3")
    Q = np.random.default_rng(0).uniform(-1, 1, (N, 3))
    t_ps = timeit(lambda: r.x_and_jacobian(Q), 3)
    X, J = r.x_and_jacobian(Q)
    row = {"case": f"x + J, batch {N:g} (puma3)", "pumasim_s": t_ps}
    try:
        pin, m, d = pin_model(r)
        fid = m.getFrameId("E")
        sel = [0, 2, 4]                     # v_x, v_z, w_y: puma3's (x, y = Z, alpha) rows
        n_pin = min(N, 100_000)

        def loop():
            out = np.empty((n_pin, 3, 3))
            for k in range(n_pin):
                pin.computeJointJacobians(m, d, Q[k])
                pin.updateFramePlacements(m, d)
                out[k] = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[sel]
            return out
        t_pin = timeit(loop, 1) * N / n_pin
        Jp = loop()
        row.update(pinocchio_s=t_pin, ratio_pinocchio=t_pin / t_ps,
                   max_diff=float(np.abs(Jp - J[:n_pin]).max()),
                   note=f"pinocchio timed on {n_pin} configurations, scaled to {N}")
    except ImportError:
        row["note"] = "pinocchio not installed"
    rows.append(row)


def case_single_dynamics(rows):
    r = pumasim.robot("puma3")
    q, dq = np.array([0.1, 0.9, -1.0]), np.array([0.3, -0.2, 0.5])
    reps = 2000
    for name, fn in (("mass_matrix", lambda: r.mass_matrix(q)), ("gravity", lambda: r.gravity(q)),
                     ("bias", lambda: r.bias(q, dq))):
        t_ps = timeit(lambda: [fn() for _ in range(reps)], 3) / reps
        row = {"case": f"{name}, one call (puma3)", "pumasim_s": t_ps}
        try:
            pin, m, d = pin_model(r)
            pf = {"mass_matrix": lambda: pin.crba(m, d, q),
                  "gravity": lambda: pin.computeGeneralizedGravity(m, d, q),
                  "bias": lambda: pin.rnea(m, d, q, dq, np.zeros(3)) -
                  pin.computeGeneralizedGravity(m, d, q)}[name]
            t_pin = timeit(lambda: [pf() for _ in range(reps)], 3) / reps
            a = fn()
            b = pf()
            if name == "mass_matrix":
                b = np.triu(b) + np.triu(b, 1).T
            row.update(pinocchio_s=t_pin, ratio_pinocchio=t_pin / t_ps,
                       max_diff=float(np.abs(a - b).max()))
        except ImportError:
            row["note"] = "pinocchio not installed"
        rows.append(row)


def _pin_closed_loop(r, q0, duration, dt, law):
    """proj3 / proj2 as a Python loop over Pinocchio: same law, RK4 with 2 sub-steps, no
    friction (the pumasim run below is timed with friction off too: same work)."""
    pin, m, d = pin_model(r)
    fid = m.getFrameId("E")
    sel = [0, 2, 4]
    q, dq = q0.copy(), np.zeros(3)
    nt = int(round(duration / dt))
    h = dt / 2
    for k in range(nt):
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[sel]
        p = d.oMf[fid].translation
        x = np.array([p[0], p[2], q.sum()])
        G = pin.computeGeneralizedGravity(m, d, q)
        tau = law(k * dt, x, J @ dq, J, G)
        for _ in range(2):
            k1q, k1v = dq, pin.aba(m, d, q, dq, tau)
            k2q = dq + h / 2 * k1v
            k2v = pin.aba(m, d, q + h / 2 * k1q, k2q, tau)
            k3q = dq + h / 2 * k2v
            k3v = pin.aba(m, d, q + h / 2 * k2q, k3q, tau)
            k4q = dq + h * k3v
            k4v = pin.aba(m, d, q + h * k3q, k4q, tau)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            dq = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q


def case_proj3(rows, quick):
    from pumasim.sim import course_circle, proj1_goal
    r = pumasim.robot("puma3")
    q0 = proj1_goal(r)
    dur = 20.0 if not quick else 5.0
    sim = pumasim.Simulator("puma3", friction=False)

    def run():
        sim.reset(q0)
        sim.set_mode("proj3")
        sim.run(dur)
    t_ps = timeit(run, 3)
    row = {"case": f"proj3 closed loop {dur:g} s, built-in law (puma3)", "pumasim_s": t_ps}
    path = course_circle("proj3")
    kp, kv = sim.gains["proj3"]

    def law(t, x, dx, J, G):
        xd, dxd, _ = path.sample(np.array([t]))
        F = -kp * (x - xd[0]) - kv * (dx - dxd[0])
        return J.T @ F + G
    try:
        t_pin = timeit(lambda: _pin_closed_loop(r, q0, dur, 0.002, law), 1)
        qp = _pin_closed_loop(r, q0, dur, 0.002, law)
        run()
        row.update(pinocchio_s=t_pin, ratio_pinocchio=t_pin / t_ps,
                   max_diff=float(np.abs(qp - sim.q).max()))
    except ImportError:
        row["note"] = "pinocchio not installed"
    rows.append(row)
    # the same law written as a Python user controller
    import tempfile
    import os
    src = ("import numpy as np\n"
           "def proj3(s):\n"
           "    F = -s.kp * (s.x - s.xd) - s.kv * (s.dx - s.dxd)\n"
           "    return s.J.T @ F + s.G\n")
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
        fh.write(src)
    simu = pumasim.Simulator("puma3", friction=False)
    simu.load_controller(fh.name)
    os.unlink(fh.name)

    def runu():
        simu.reset(q0)
        simu.set_mode("proj3")
        simu.run(dur)
    t_u = timeit(runu, 1)
    row2 = {"case": f"proj3 closed loop {dur:g} s, Python user law (puma3)", "pumasim_s": t_u}
    if "pinocchio_s" in row:
        row2.update(pinocchio_s=row["pinocchio_s"], ratio_pinocchio=row["pinocchio_s"] / t_u,
                    max_diff=float(np.abs(simu.q - sim.q).max()))
    rows.append(row2)


def case_gain_sweep(rows, quick):
    from pumasim.sim import proj1_goal
    r = pumasim.robot("puma3")
    q0 = proj1_goal(r)
    N = 1000 if not quick else 200
    rng = np.random.default_rng(1)
    KP = np.array([5000, 4500, 180]) * rng.uniform(0.5, 1.5, (N, 3))
    KV = np.broadcast_to([150, 40, 11], (N, 3))
    t_ps = timeit(lambda: pumasim.simulate_batch("puma3", "proj2", duration=5.0, q0=q0, kp=KP,
                                                 kv=KV, friction=False, record_every=50), 1)
    row = {"case": f"proj2 gain sweep, {N} runs of 5 s (puma3)", "pumasim_s": t_ps}
    try:
        from pumasim.sim import course_circle
        path = course_circle("proj2")
        n_pin = 3

        def one(k):
            kp, kv = KP[k], KV[k]

            def law(t, x, dx, J, G):
                xd, dxd, _ = path.sample(np.array([t]))
                return J.T @ (-kp * (x - xd[0]) - kv * (dx - dxd[0])) + G
            return _pin_closed_loop(r, q0, 5.0, 0.002, law)
        t0 = time.perf_counter()
        qs = [one(k) for k in range(n_pin)]
        t_pin = (time.perf_counter() - t0) / n_pin * N
        B = pumasim.simulate_batch("puma3", "proj2", duration=5.0, q0=q0, kp=KP[:n_pin],
                                   kv=KV[:n_pin], friction=False, record_every=1)
        sim = pumasim.Simulator("puma3", friction=False)
        sim.reset(q0)
        sim.set_mode("proj2", kp=KP[0], kv=KV[0])
        sim.run(5.0)
        row.update(pinocchio_s=t_pin, ratio_pinocchio=t_pin / t_ps,
                   max_diff=float(np.abs(np.array(qs[0]) - sim.q).max()),
                   note=f"pinocchio timed on {n_pin} runs, scaled to {N}")
        del B
    except ImportError:
        row["note"] = "pinocchio not installed"
    rows.append(row)


def case_trajectory(rows):
    from pumasim.trajectory import LSPB, CubicVia
    pts = np.random.default_rng(2).uniform(-1, 1, (5, 6))
    t = np.linspace(0, 4, 1_000_000)
    t_ps = timeit(lambda: CubicVia(pts, [0, 1, 2, 3, 4]).sample(t), 3)
    rows.append({"case": "CubicVia 6 joints, 5 points, sample 1e6 times", "pumasim_s": t_ps})
    t_ps = timeit(lambda: LSPB(np.zeros(6), np.ones(6), tf=4.0, amax=2.0).sample(t), 3)
    rows.append({"case": "LSPB 6 joints, sample 1e6 times", "pumasim_s": t_ps})


def main():
    ap = argparse.ArgumentParser(prog="python -m benchmarks")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json")
    a = ap.parse_args()
    rows = []
    case_xj_batch(100_000 if a.quick else 1_000_000, rows)
    case_single_dynamics(rows)
    case_proj3(rows, a.quick)
    case_gain_sweep(rows, a.quick)
    case_trajectory(rows)
    print(f"{'case':58s} {'pumasim':>11s} {'pinocchio':>11s} {'ratio':>8s} {'max diff':>9s}")
    for r in rows:
        pin = f"{r['pinocchio_s']:.3e}" if "pinocchio_s" in r else "-"
        ratio = f"{r['ratio_pinocchio']:.1f}x" if "ratio_pinocchio" in r else "-"
        diff = f"{r['max_diff']:.1e}" if "max_diff" in r else "-"
        print(f"{r['case']:58s} {r['pumasim_s']:11.3e} {pin:>11s} {ratio:>8s} {diff:>9s}"
              + (f"  ({r['note']})" if "note" in r else ""))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
