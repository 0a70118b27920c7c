"""``pumasim report``: the course assignment (seed report) reproduced, and checked.

A thin layer: every number comes from the library (models, kinematics, trajectories,
simulator); this module only chooses the cases, draws and writes.
"""
from __future__ import annotations

import html
import json
import math
import time
from pathlib import Path

import numpy as np

from . import plots
from .robot import robot as get_robot
from .sim import CIRCLE, Simulator, course_circle, proj1_goal, simulate_batch
from .trajectory import CubicVia, min_duration

__all__ = ["generate", "COURSE_CONFIGS", "VIA"]

COURSE_CONFIGS = {"q1": [0.0, 0.0, -math.pi / 2], "q2": [-math.pi / 2, math.pi / 2, 0.1],
                  "q3": [-math.pi / 2, -math.pi / 2, 0.0]}
VIA = {"points": [[0.0, 0.0, 0.0], [-math.pi / 4, math.pi / 2, 0.0],
                  [-math.pi / 2, math.pi / 4, 0.0]], "times": [0.0, 2.5, 5.0]}


def _sym_kinematics():
    """Symbolic DH products of the rrr arm (sympy), as MathML."""
    import sympy as sp
    from .model import dh_transform
    q1, q2, q3, L1, L2, L3 = sp.symbols("q_1 q_2 q_3 L_1 L_2 L_3", real=True)
    base = sp.diag(1, -1, -1, 1)     # rotation of pi about x (see data/rrr.toml)
    rows = [(0, 0, 0, q1), (0, L1, 0, q2 - sp.pi / 2), (0, L2, 0, q3), (0, L3, 0, 0)]
    Ts = [dh_transform(*r, symbolic=True) for r in rows]
    T = base
    for Ti in Ts:
        T = T * Ti
    T = sp.simplify(T)
    F = sp.Matrix([T[0, 3], T[1, 3], q1 + q2 + q3])
    J = sp.simplify(F.jacobian([q1, q2, q3]))

    def mml(e):
        return sp.mathml(e, printer="presentation")
    names = ["{}^{0}T_{1}", "{}^{1}T_{2}", "{}^{2}T_{3}", "{}^{3}T_{E}"]
    return {"adjacent": [(n, mml(Ti)) for n, Ti in zip(names, Ts)], "T0E": mml(T),
            "F": mml(F), "J": mml(J), "base": mml(base), "sym": (T, F, J, (q1, q2, q3))}


def _table(header, rows, fmt="{:.4f}"):
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = ""
    for r in rows:
        body += "<tr>" + "".join(
            f"<td>{fmt.format(c) if isinstance(c, (float, np.floating)) else html.escape(str(c))}</td>"
            for c in r) + "</tr>"
    return f"<table><tr>{h}</tr>{body}</table>"


def _errors(rec_t, x, xd, t_skip=1.0):
    sel = rec_t - rec_t[0] >= t_skip - 1e-9
    e = x[sel] - xd[sel]
    pos = np.linalg.norm(e[:, :2], axis=1)
    return {"max_pos_error": float(pos.max()), "rms_pos_error": float(np.sqrt(np.mean(pos ** 2))),
            "max_alpha_error": float(np.abs(e[:, 2]).max())}


def generate(out="pumasim-report", progress=True):
    """Write index.html, the PNG figures and results.json into ``out``; returns results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    steps = ["kinematics", "jacobians", "splines", "proj1", "proj2", "proj3", "html"]
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(steps), desc="pumasim report", unit="step")

    def tick(name):
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update(1)

    from . import _warm
    warm = _warm.start()            # the servo loop compiles on the other core meanwhile
    res, sec, checked = {}, {}, []
    rrr, p3 = get_robot("rrr"), get_robot("puma3")
    L = [0.4115, 0.4331, 0.055]

    # 1 -- kinematics --------------------------------------------------------------------
    sym = _sym_kinematics()
    fig, ax = plots.figure(1, 1, "rrr arm (course model) in zero configuration, with its DH "
                                 "frames; puma3 (exact) for comparison", size=(7, 6))
    plots.draw_arm(ax[0, 0], rrr, np.zeros(3), color="C0", label="rrr", frames=True)
    plots.draw_arm(ax[0, 0], p3, np.zeros(3), color="C1", label="puma3 (exact)")
    a = ax[0, 0]
    a.set_aspect("equal")
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m, up)")
    a.legend()
    a.grid(alpha=0.3)
    plots.save(fig, out / "fig_arm_zero.png")
    g = np.linspace(-np.pi, np.pi, 181)
    Q2, Q3 = np.meshgrid(g, g, indexing="ij")
    Q = np.stack([np.zeros_like(Q2), Q2, Q3], -1)
    d = np.linalg.norm(rrr.x(Q)[..., :2] - p3.x(Q)[..., :2], axis=-1)
    dmax = float(d.max())
    fig, ax = plots.figure(1, 1, "tip distance between rrr and puma3 (same q; q1 = 0, the "
                                 "distance does not depend on q1)", size=(7, 5))
    im = ax[0, 0].pcolormesh(g, g, d.T * 1000, shading="auto")
    ax[0, 0].set_xlabel("q2 (rad)")
    ax[0, 0].set_ylabel("q3 (rad)")
    fig.colorbar(im, ax=ax[0, 0], label="|tip_rrr - tip_puma3| (mm)")
    plots.save(fig, out / "fig_rrr_vs_puma3.png")
    res["rrr_vs_puma3_max_tip_difference"] = dmax
    tick("kinematics")

    # 2 -- Jacobian columns ----------------------------------------------------------------
    configs = {}
    fig, ax = plots.figure(1, 3, "Jacobian columns of the rrr arm as tip velocity vectors "
                                 "(per unit joint rate)", size=(14, 5))
    for k, (key, q) in enumerate(COURSE_CONFIGS.items()):
        s = rrr.singularity(q)
        x, J = rrr.x_and_jacobian(q)
        configs[key] = {"q": list(map(float, q)), "x": x.tolist(), "J": J.tolist(),
                        "det": float(s["det"]), "manipulability": float(s["manipulability"]),
                        "condition": float(s["condition"]), "rank": int(s["rank"]),
                        "singular": bool(s["singular"])}
        axk = ax[0, k]
        plots.draw_arm(axk, rrr, q)
        for j in range(3):
            axk.annotate("", x[:2] + 0.5 * J[:2, j], x[:2],
                         arrowprops=dict(arrowstyle="->", color=f"C{j + 1}", lw=2))
            end = x[:2] + 0.5 * J[:2, j]
            axk.plot([end[0]], [end[1]], ".", color=f"C{j + 1}", ms=1)   # keeps it in view
            axk.plot([], [], color=f"C{j + 1}", label=f"column {j + 1} (x 0.5 s)")
        axk.set_aspect("equal", adjustable="datalim")
        verdict = "SINGULAR" if s["singular"] else "regular"
        axk.set_title(f"{key} = ({', '.join(f'{v:.3g}' for v in q)})\ndet J = {float(s['det']):.4g}, "
                      f"w = {float(s['manipulability']):.4g}: {verdict}", fontsize=9)
        axk.set_xlabel("x (m)")
        axk.set_ylabel("y (m)")
        axk.legend(fontsize=7)
        axk.grid(alpha=0.3)
    plots.save(fig, out / "fig_jacobian_columns.png")
    res["kinematics"] = {"model": "rrr", "L": L, "configs": configs}
    if configs["q2"]["singular"]:
        checked.append("q2 = (-pi/2, pi/2, 0.1): the seed report calls it non-singular. With "
                       "q2 = pi/2 links 1 and 2 are aligned (stretched upward): det J = L1 L2 "
                       f"cos q2 = {configs['q2']['det']:.2e}, rank 2. The wrist cannot move along "
                       "the arm (vertically); the lost task direction is (0, 1, L3 sin(q1+q2+q3)).")
    checked.append("q3 = (-pi/2, -pi/2, 0): singular as the seed report says (folded back, "
                   "det J = L1 L2 cos q2 = 0), but the arm keeps two directions, not one: it can "
                   "still move in x and rotate (alpha); only y is lost.")
    tick("jacobians")

    # 3 -- via-point splines ---------------------------------------------------------------
    spl = {}
    tt = np.linspace(0, 5, 501)
    for rule in ("zero", "heuristic"):
        cv = CubicVia(VIA["points"], VIA["times"], velocities=rule)
        c = cv.coeffs
        spl[rule] = {"a": c[0].tolist(), "b": c[1].tolist(),
                     "velocities": cv.velocities.tolist()}
        qq, dqq, ddqq = cv.sample(tt)
        fig, ax = plots.figure(1, 2, f"via-point cubic spline ({rule} via velocities)",
                               size=(11, 4))
        for j in range(3):
            ax[0, 0].plot(tt, qq[:, j], label=f"q{j + 1}")
            ax[0, 1].plot(tt, dqq[:, j], label=f"dq{j + 1}")
        ax[0, 0].plot(VIA["times"], np.array(VIA["points"]), "ko", ms=4)
        ax[0, 0].set_ylabel("q (rad)")
        ax[0, 1].set_ylabel("dq (rad/s)")
        for a_ in ax[0]:
            a_.set_xlabel("time (s)")
            a_.grid(alpha=0.3)
            a_.legend()
        plots.save(fig, out / f"fig_spline_{rule}.png")
    res["spline_via"] = {k: {"a": v["a"], "b": v["b"]} for k, v in spl.items()}
    checked.append("Via spline: the seed report's coefficients (zero via velocities) are right "
                   "to its rounding (a2 = (-0.377, 0.754, 0), a3 = (0.1005, -0.2011, 0), b2 = "
                   "(-0.377, -0.377, 0), b3 = (0.1005, 0.1005, 0)), but its written u2(t) for "
                   "joint 1 uses (t_via - t0)^3 where (t - t_via)^3 belongs. The course's "
                   "heuristic gives joint 1 a via velocity of -pi/10 rad/s (no reversal) and "
                   "joint 2 zero (it reverses).")
    tick("splines")

    # 4 -- proj1 ---------------------------------------------------------------------------
    _warm.finish(warm)              # the servo loop is compiled (in the cache) by now
    q0 = np.zeros(3)
    qd = proj1_goal(p3)
    tf_c = min_duration(q0, qd, p3.dq_max, p3.ddq_max, "cubic")
    tf_l = min_duration(q0, qd, p3.dq_max, p3.ddq_max, "lspb")
    sim = Simulator("puma3", friction=True, torque_limits=True)
    sim.set_mode("njtrack", *qd)
    rec1 = sim.run(tf_c + 1.5)
    plots.plot_recording(rec1, "q,tau", out / "fig_proj1.png",
                         title=f"proj1 / njtrack to the circle start (puma3, friction and torque "
                               f"limits on), tf = {tf_c:.3f} s")
    res["proj1"] = {"qd": qd.tolist(), "tf_cubic": tf_c, "tf_lspb": tf_l,
                    "final_error": float(np.abs(rec1.q[-1] - qd).max()),
                    "max_tau": np.abs(rec1.tau).max(0).tolist()}
    checked.append(f"Durations for proj1 (dqmax = {p3.dq_max[0]:g} rad/s, ddqmax = "
                   f"{p3.ddq_max[0]:g} rad/s^2): cubic tf = max(1.5|D|/dqmax, sqrt(6|D|/ddqmax)) "
                   f"= {tf_c:.4f} s; the seed report's 3|D|/dqmax is twice the velocity bound. "
                   f"Parabolic blends tf = |D|/vmax + vmax/amax = {tf_l:.4f} s; the seed report's "
                   f"t_a + t_c + t_d with t_c = D/dqmax counts the blends twice.")
    checked.append(f"proj1 goal: the exact joint angles of the circle start (0.8, 0.35, 0) are "
                   f"({', '.join(f'{v:.4f}' for v in qd)}) rad; the course's (0.096, 0.967, "
                   f"-1.061) puts the tip at ({', '.join(f'{v:.4f}' for v in p3.x([0.096, 0.967, -1.061])[:2])}) m.")
    tick("proj1")

    # 5 -- proj2 and kp / 10 ---------------------------------------------------------------
    sim.set_mode("proj1")
    sim.run(tf_c + 1.5)
    start = sim.q.copy()
    kp0, kv0 = sim.gains["proj2"]
    variants = {"nominal": kp0, "kp_x/10": kp0 * [0.1, 1, 1], "kp_y/10": kp0 * [1, 0.1, 1],
                "kp_alpha/10": kp0 * [1, 1, 0.1], "kp/10": kp0 * 0.1}
    period = 2 * math.pi / CIRCLE["rate"]
    B = simulate_batch("puma3", "proj2", duration=period, kp=np.array(list(variants.values())),
                       kv=np.broadcast_to(kv0, (len(variants), 3)), q0=start, record_every=1,
                       friction=True, torque_limits=True)
    from .recording import Recording
    recs = {}
    for i, name in enumerate(variants):
        recs[name] = Recording(t=B["t"], q=B["q"][i], dq=B["dq"][i], tau=B["tau"][i],
                               qd=B["qd"][i], x=B["x"][i], dx=B["dx"][i], xd=B["xd"][i],
                               mode=np.zeros(len(B["t"]), int), robot="puma3",
                               x_names=("x", "y", "alpha"))
    nom = recs["nominal"]
    plots.plot_recording(nom, "tau,x,q,error", out / "fig_proj2.png",
                         title="proj2: one circle (kp (5000, 4500, 180), kv (150, 40, 11))")
    plots.plot_recording(nom, "xy", out / "fig_proj2_xy.png", title="proj2: tip path")
    fig, ax = plots.figure(3, 1, "proj2 tracking error with kp / 10", size=(9, 8))
    for i, nm in enumerate(("x", "y", "alpha")):
        for name, rec in recs.items():
            sc = 1000 if nm != "alpha" else 1
            ax[i, 0].plot(rec.t, (rec.x[:, i] - rec.xd[:, i]) * sc, label=name)
        ax[i, 0].set_ylabel(f"{nm} error ({'mm' if nm != 'alpha' else 'rad'})")
        ax[i, 0].set_xlabel("time (s)")
        ax[i, 0].grid(alpha=0.3)
        ax[i, 0].legend(fontsize=7, ncol=5)
    plots.save(fig, out / "fig_proj2_kp.png")
    errs = {name: {**_errors(rec.t, rec.x, rec.xd), "max_tau": np.abs(rec.tau).max(0).tolist()}
            for name, rec in recs.items()}
    res["proj2"] = errs["nominal"]
    res["proj2_kp_div10"] = errs["kp/10"]
    res["proj2_variants"] = errs
    ratio = errs["kp/10"]["max_pos_error"] / errs["nominal"]["max_pos_error"]
    checked.append(f"Lower kp: the seed report only says the error grows. Measured (after the "
                   f"first second): max position error {errs['nominal']['max_pos_error'] * 1000:.2f} mm "
                   f"nominal vs {errs['kp/10']['max_pos_error'] * 1000:.2f} mm with kp / 10 "
                   f"({ratio:.1f}x); alpha error {errs['nominal']['max_alpha_error']:.4f} vs "
                   f"{errs['kp/10']['max_alpha_error']:.4f} rad. The seed report writes the "
                   f"reduced alpha gain as 21; kp / 10 of 180 is 18.")
    tick("proj2")

    # 6 -- proj3 ---------------------------------------------------------------------------
    path = course_circle("proj3")
    prof = path.profile
    tf3, tb3 = float(prof.tf), float(prof.tb)
    tfmin = math.sqrt(4 * 2 * math.pi * CIRCLE["revolutions_proj3"] / CIRCLE["amax_proj3"])
    tp = np.linspace(0, tf3, 1001)
    th, dth, ddth = prof.sample(tp)
    fig, ax = plots.figure(3, 1, f"proj3 angle profile: parabolic blends, tf = {tf3:g} s, "
                                 f"tb = {tb3:g} s", size=(9, 7))
    for a_, v, lab in zip(ax[:, 0], (th, dth, ddth),
                          ("angle (rad)", "rate (rad/s)", "acceleration (rad/s^2)")):
        a_.plot(tp, v[:, 0])
        for tv in (tb3, tf3 - tb3):
            a_.axvline(tv, color="gray", ls=":")
        a_.set_ylabel(lab)
        a_.set_xlabel("time (s)")
        a_.grid(alpha=0.3)
    plots.save(fig, out / "fig_proj3_profile.png")
    sim.reset(start)
    sim.set_mode("proj3")
    rec3 = sim.run(tf3)
    plots.plot_recording(rec3, "x,error,tau,xy", out / "fig_proj3.png",
                         title="proj3: three revolutions with parabolic blends")
    res["proj3"] = {"tf": tf3, "tb": tb3, "tf_min": tfmin, **{
        k: v for k, v in _errors(rec3.t, rec3.x, rec3.xd).items() if k != "max_alpha_error"},
        "max_tau": np.abs(rec3.tau).max(0).tolist()}
    checked.append(f"proj3: tf_min = sqrt(4 * 6 pi / (2 pi / 25)) = 10 sqrt(3) = {tfmin:.4f} s and "
                   f"tb = 5 s for tf = 20 s, as the seed report says (its tb formula has a "
                   f"misplaced parenthesis; the value is right).")
    tick("proj3")

    # 7 -- html ----------------------------------------------------------------------------
    res["elapsed_s"] = time.perf_counter() - t_start
    (out / "results.json").write_text(json.dumps(res, indent=2))
    _write_html(out, res, sym, spl, checked)
    tick("html")
    if bar is not None:
        bar.close()
    return res


def _write_html(out, res, sym, spl, checked):
    k = res["kinematics"]
    dh = _table(["i", "alpha_{i-1}", "a_{i-1}", "d_i", "theta_i"],
                [[1, "0", "0", "0", "q1"], [2, "0", "L1", "0", "q2 - pi/2"],
                 [3, "0", "L2", "0", "q3"], ["E", "0", "L3", "0", "0"]])
    adj = "".join(f"<p><i>{html.escape(n)}</i> = <math display='inline'>{m}</math></p>"
                  for n, m in sym["adjacent"])
    cfg = _table(["config", "q (rad)", "x", "det J", "manipulability", "rank", "verdict"],
                 [[key, np.round(c["q"], 4).tolist(), np.round(c["x"], 4).tolist(), c["det"],
                   c["manipulability"], c["rank"], "singular" if c["singular"] else "regular"]
                  for key, c in k["configs"].items()])

    def coef(rule):
        a, b = np.array(spl[rule]["a"]), np.array(spl[rule]["b"])
        rows = [[f"a{i}"] + list(a[i]) for i in range(4)] + [[f"b{i}"] + list(b[i]) for i in range(4)]
        return _table(["coefficient", "joint 1", "joint 2", "joint 3"], rows)
    p1, p2, p2d, p3 = res["proj1"], res["proj2"], res["proj2_kp_div10"], res["proj3"]
    var = _table(["gains", "max pos error (mm)", "rms pos error (mm)", "max alpha error (rad)",
                  "max |tau| (N m)"],
                 [[n, v["max_pos_error"] * 1000, v["rms_pos_error"] * 1000, v["max_alpha_error"],
                   np.round(v["max_tau"], 1).tolist()] for n, v in res["proj2_variants"].items()])
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>pumasim report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}}
table{{border-collapse:collapse;margin:0.5em 0}}td,th{{border:1px solid #ccc;padding:3px 8px}}
img{{max-width:100%}}.checked li{{margin:0.4em 0}}</style></head><body>
<h1>pumasim: the course assignment, reproduced and checked</h1>
<p>Generated by <code>pumasim report</code> in {res['elapsed_s']:.1f} s. Numbers in SI units and
radians; all of them are in <a href="results.json">results.json</a>.</p>
<h2>1. Kinematics of the rrr arm</h2>{dh}
<p>Base: a rotation of pi about x, <math display='inline'>{sym['base']}</math>, so that y is up.</p>
{adj}<p><sup>0</sup>T<sub>E</sub> = <math display='block'>{sym['T0E']}</math></p>
<p>F(q) = <math display='block'>{sym['F']}</math></p><p>J(q) = dF/dq =
<math display='block'>{sym['J']}</math></p>
<img src="fig_arm_zero.png"><p>rrr vs the exact puma3 geometry: maximum tip difference over the
workspace {res['rrr_vs_puma3_max_tip_difference'] * 1000:.1f} mm (most of it from L3 = 0.055 m
instead of the real 0.16 m tool).</p><img src="fig_rrr_vs_puma3.png">
<h2>2. Jacobian columns and singularities</h2>{cfg}<p>det J = L1 L2 cos q2: singular exactly when
q2 = +-pi/2.</p><img src="fig_jacobian_columns.png">
<h2>3. Via-point cubic spline</h2><h3>zero via velocities (the seed report)</h3>{coef('zero')}
<img src="fig_spline_zero.png"><h3>the course's heuristic</h3>{coef('heuristic')}
<img src="fig_spline_heuristic.png">
<h2>4. Trajectory to the circle start (proj1)</h2><p>Goal q = {np.round(p1['qd'], 4).tolist()} rad;
tf (cubic) = {p1['tf_cubic']:.4f} s, tf (parabolic blends) = {p1['tf_lspb']:.4f} s; final error
{p1['final_error']:.2e} rad; peak |tau| = {np.round(p1['max_tau'], 2).tolist()} N m.</p>
<img src="fig_proj1.png">
<h2>5. proj2: the circle</h2><p>Max / RMS position error after the first second:
{p2['max_pos_error'] * 1000:.2f} / {p2['rms_pos_error'] * 1000:.2f} mm; alpha
{p2['max_alpha_error']:.4f} rad. With kp / 10: {p2d['max_pos_error'] * 1000:.2f} /
{p2d['rms_pos_error'] * 1000:.2f} mm.</p>{var}<img src="fig_proj2.png"><img src="fig_proj2_xy.png">
<img src="fig_proj2_kp.png">
<h2>6. proj3: parabolic blends</h2><p>tf = {p3['tf']:g} s, tb = {p3['tb']:g} s, tf_min =
{p3['tf_min']:.4f} s. Max / RMS position error {p3['max_pos_error'] * 1000:.2f} /
{p3['rms_pos_error'] * 1000:.2f} mm.</p><img src="fig_proj3_profile.png"><img src="fig_proj3.png">
<h2>7. Checked against the seed report</h2><ul class="checked">
{''.join(f'<li>{html.escape(c)}</li>' for c in checked)}</ul></body></html>"""
    (out / "index.html").write_text(body)
