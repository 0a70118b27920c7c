"""``pumasim report``: the course assignment (seed report) reproduced, and checked.

A thin layer: every number comes from the library (models, kinematics, trajectories,
simulator); this module only chooses the cases, draws and writes. The report is a list of
sections (:data:`SECTIONS`); each is a function ``section(ctx) -> Section`` returning its
title, HTML, figures, results (merged into results.json) and seed checks. A seed check
compares one claim of the seed report, transcribed in :data:`SEED`, with what the library
computes, and its verdict ("right", "wrong", "approximate") is decided by that comparison, not
written in. Math is MathML (sympy's presentation printer, or written out), so the page needs no
script and works offline.
"""
from __future__ import annotations

import html
import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .recording import write_text
from . import plots
from .robot import robot as get_robot
from .sim import CIRCLE, Simulator, course_circle, proj1_goal, simulate_batch
from .trajectory import Cubic, CubicVia, min_duration, via_times

__all__ = ["generate", "COURSE_CONFIGS", "VIA", "SEED", "SECTIONS", "Section", "Check"]

COURSE_CONFIGS = {"q1": [0.0, 0.0, -math.pi / 2], "q2": [-math.pi / 2, math.pi / 2, 0.1],
                  "q3": [-math.pi / 2, -math.pi / 2, 0.0]}
VIA = {"points": [[0.0, 0.0, 0.0], [-math.pi / 4, math.pi / 2, 0.0],
                  [-math.pi / 2, math.pi / 4, 0.0]], "times": [0.0, 2.5, 5.0]}

# The seed report's claims, transcribed (matrices as strings in c_i, s_i, c_ij = cos(q_i + q_j),
# ...; the checks parse them with sympy).
SEED = {
    "dh": [(0, "0", 0, "q1"), (0, "L1", 0, "q2 - pi/2"), (0, "L2", 0, "q3"), (0, "L3", 0, "0")],
    "T_general": "[[ct, -st, 0, a], [ca*st, ca*ct, sa, sa*d], [sa*st, sa*ct, ca, ca*d], [0, 0, 0, 1]]",
    "T01": "[[c1, s1, 0, 0], [s1, -c1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]",
    "T12": "[[s2, c2, 0, L1], [-c2, s2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "T23": "[[c3, -s3, 0, L2], [s3, -c3, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "T3E": "[[1, 0, 0, L3], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "T0E": "[[s123, c123, 0, s123*L3 + s12*L2 + c1*L1], [c123, -s123, 0, c123*L3 + c12*L2 - s1*L1],"
           " [0, 0, -1, 0], [0, 0, 0, 1]]",
    "F": "[s123*L3 + s12*L2 + c1*L1, c123*L3 + c12*L2 - s1*L1, q1 + q2 + q3]",
    "J": "[[c123*L3 + c12*L2 - s1*L1, c123*L3 + c12*L2, c123*L3],"
         " [-s123*L3 - s12*L2 - c1*L1, -s123*L3 - s12*L2, -s123*L3], [1, 1, 1]]",
    "singular": {"q1": False, "q2": False, "q3": True},
    "q3_movable": ["x"],                      # "only movable in the x-direction"
    "spline": {"a0": [0, 0, 0], "a1": [0, 0, 0], "a2": [-0.37, 0.75, 0], "a3": [0.1, -0.2, 0],
               "b0": [-0.78, 1.57, 0], "b1": [0, 0, 0], "b2": [-0.37, -0.37, 0],
               "b3": [0.1, 0.1, 0]},
    "via_velocity": [0, 0, 0],
    "tf_lspb": "t_a + t_c + t_d, t_a = t_d = dqmax / ddqmax, t_c = D / dqmax",
    "tf_cubic_velocity_factor": 3.0,          # tf >= 3 D / dqmax
    "tf_cubic_acceleration_factor": 6.0,      # tf >= sqrt(6 D / ddqmax)
    "gains_proj2": {"kp": [5000, 4500, 180], "kv": [150, 40, 11]},
    "kp_div10": [500, 450, 21],
    "proj3": {"tf_min": 10 * math.sqrt(3), "tb": 5.0, "tf": 20.0},
}


@dataclass
class Check:
    """One claim of the seed report and its verdict."""
    section: str
    claim: str
    verdict: str                     # "right", "wrong" or "approximate"
    correct: str                     # plain text (results.json)
    detail: str = ""                 # HTML with MathML (the page)

    def as_json(self):
        return {"section": self.section, "claim": self.claim, "verdict": self.verdict,
                "correct": self.correct}


@dataclass
class Section:
    title: str
    html: str
    figures: list = field(default_factory=list)
    results: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)


class _Ctx:
    """What the sections share: the output folder, robots, the simulator, earlier results."""

    def __init__(self, out):
        self.out = Path(out)
        self.rrr, self.p3 = get_robot("rrr"), get_robot("puma3")
        self.res = {}
        self.figmeta = {}
        self.sim = None
        self.warm = None
        self.saver = plots.Saver()

    def save(self, fig, name):
        """Hand the figure to the background saver; its size is known now (figsize * DPI),
        its text boxes when the saver finishes (see :func:`_fill_figures`)."""
        w, h = fig.get_size_inches() * plots.DPI
        self.figmeta[name] = {"width": int(round(w)), "height": int(round(h)), "texts": None}
        self.saver.submit(fig, self.out / name)
        return name


# -- MathML helpers ----------------------------------------------------------------------------

def _math(inner, block=False):
    return f'<math display="{"block" if block else "inline"}">{inner}</math>'


def _mml(e):
    import sympy as sp
    return sp.mathml(e, printer="presentation")


def _mi(name):
    """An identifier with an optional subscript: "L_1" -> L with subscript 1."""
    if "_" in name:
        b, s = name.split("_", 1)
        return f"<msub><mi>{html.escape(b)}</mi><mi>{html.escape(s)}</mi></msub>"
    return f"<mi>{html.escape(name)}</mi>"


def _Tm(sup, sub):
    """The transform T with a pre-superscript (from frame) and a subscript (to frame)."""
    return (f"<mmultiscripts><mi>T</mi><mn>{sub}</mn><none/><mprescripts/><none/>"
            f"<mn>{sup}</mn></mmultiscripts>")


def _num(v, d=4):
    s = f"{v:.{d}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") or float(s) == 0 else s


def _matrix(M, mark=()):
    """A sympy matrix as MathML, entries in ``mark`` (set of (i, j)) highlighted."""
    rows = []
    for i in range(M.rows):
        cells = []
        for j in range(M.cols):
            st = ' style="background:#fcd9d9"' if (i, j) in mark else ""
            cells.append(f"<mtd{st}>{_mml(M[i, j])}</mtd>")
        rows.append("<mtr>" + "".join(cells) + "</mtr>")
    # square brackets drawn by CSS (class bm): no stretchy glyphs, so no math font needed
    return f'<mtable class="bm">{"".join(rows)}</mtable>'


def _poly(coeffs, var="<mi>t</mi>", d=4):
    """c0 + c1 v + c2 v^2 + c3 v^3 as MathML (zero terms left out)."""
    terms = []
    for k, c in enumerate(coeffs):
        if abs(c) < 10 ** -(d + 1):
            continue
        mag = _num(abs(c), d)
        v = "" if k == 0 else (var if k == 1 else f"<msup>{var}<mn>{k}</mn></msup>")
        body = f"<mn>{mag}</mn>" + (f"<mo>&#x2062;</mo>{v}" if v else "")
        sign = "<mo>−</mo>" if c < 0 else ("<mo>+</mo>" if terms else "")
        terms.append(sign + body)
    return "<mrow>" + ("".join(terms) or "<mn>0</mn>") + "</mrow>"


def _poly_text(coeffs, var="t", d=4):
    sup = {2: "²", 3: "³"}
    out = []
    for k, c in enumerate(coeffs):
        if abs(c) < 10 ** -(d + 1):
            continue
        v = "" if k == 0 else (var if k == 1 else f"{var}{sup[k]}" if len(var) == 1 else
                               f"({var}){sup[k]}")
        out.append(("- " if c < 0 else ("+ " if out else "")) + _num(abs(c), d) +
                   (f" {v}" if v else ""))
    return " ".join(out) or "0"


_SUB = re.compile(r"(?<=[A-Za-z0-9θαπ\u0307\u0308])_(\([^)]*\)|[A-Za-z0-9]+)")
_SUP = re.compile(r"\^(-?[0-9A-Za-z]+)")


def _rich(text):
    """Plain-text math of the checks (x_i, x^2, a*b, a**2) as HTML sub- and superscripts."""
    t = html.escape(text).replace("**", "^").replace("*", "·")
    t = _SUB.sub(lambda m: f"<sub>{m.group(1).strip('()')}</sub>", t)
    return _SUP.sub(r"<sup>\1</sup>", t)


def _verdict_box(c):
    mark = {"right": "✔ right", "wrong": "✘ wrong", "approximate": "≈ approximate"}[c.verdict]
    return (f'<div class="check {c.verdict}"><b>Seed report, {html.escape(c.section)}:</b> '
            f'{_rich(c.claim)} <span class="verdict">{mark}</span>'
            f'{"<br>" + c.detail if c.detail else ""}'
            f'{"<br>Correct: " + _rich(c.correct) if c.verdict != "right" else ""}</div>')


def _table(header, rows, fmt="{:.4g}", cls=""):
    def cell(c):
        if isinstance(c, (float, np.floating)):
            return fmt.format(c)
        if isinstance(c, str) and c.startswith("<"):
            return c                                     # MathML / HTML already
        return html.escape(str(c))
    h = "".join(f"<th>{cell(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><tr>{h}</tr>{body}</table>'


def _fig(ctx, name, caption):
    meta = ctx.figmeta[name]
    data = _TEXTS.format(name)          # the text boxes, once the saver has drawn it
    return (f'<figure data-png="{name}" data-width="{meta["width"]}" '
            f'data-height="{meta["height"]}" data-texts="{data}">'
            f'<img src="{name}" alt="{html.escape(caption)}" width="{meta["width"]}" '
            f'height="{meta["height"]}"><figcaption>{_rich(caption)}</figcaption></figure>')


_TEXTS = "\x00texts:{}\x00"


def _fill_figures(ctx, sections):
    """Wait for the saver; put each figure's measured text boxes into the sections' HTML."""
    done = ctx.saver.finish()
    for name, meta in ctx.figmeta.items():
        boxes, (W, H) = done[str(ctx.out / name)]
        if (W, H) != (meta["width"], meta["height"]):
            raise RuntimeError(f"{name}: drawn {W}x{H}, expected {meta['width']}x{meta['height']}")
        meta["texts"] = boxes
    for s in sections:
        for name, meta in ctx.figmeta.items():
            key = _TEXTS.format(name)
            if key in s.html:
                s.html = s.html.replace(key, html.escape(json.dumps(meta["texts"]), quote=True))


def _vec(v, d=4):
    return "(" + ", ".join(_num(float(x), d) for x in v) + ")"


# -- symbolic kinematics -------------------------------------------------------------------------

def _seed_matrix(text, syms):
    """Parse a transcribed seed matrix; c1 = cos q1, s12 = sin(q1 + q2), ..."""
    import sympy as sp
    q = syms["q"]
    loc = {"L1": syms["L"][0], "L2": syms["L"][1], "L3": syms["L"][2],
           "q1": q[0], "q2": q[1], "q3": q[2]}
    for name in ("1", "2", "3", "12", "123"):
        ang = sum(q[int(k) - 1] for k in name)
        loc["c" + name], loc["s" + name] = sp.cos(ang), sp.sin(ang)
    return sp.Matrix(sp.sympify(text, locals=loc))


def _diff_entries(A, B):
    import sympy as sp
    return {(i, j) for i in range(A.rows) for j in range(A.cols)
            if sp.simplify(sp.expand_trig(A[i, j] - B[i, j])) != 0}


def _sym_kinematics(model):
    """The rrr arm's DH products from its model file's DH rows, symbolic (sympy)."""
    import sympy as sp
    from .model import dh_transform
    from .symbolic import collapse_trig, trig_simplify
    q = sp.symbols("q_1 q_2 q_3", real=True)
    L = sp.symbols("L_1 L_2 L_3", positive=True)
    ch = model.chain
    links = list(ch.links) + [ch.end_effector]
    Lnum = [links[1].a, links[2].a, ch.end_effector.a]
    rows = []
    for i, lk in enumerate(links):
        a = L[Lnum.index(lk.a)] if lk.a in Lnum and lk.a != 0 else sp.nsimplify(lk.a)
        th = sp.nsimplify(lk.theta / math.pi) * sp.pi + (q[i] if i < 3 else 0)
        rows.append((sp.nsimplify(lk.alpha / math.pi) * sp.pi, a, sp.nsimplify(lk.d), th))
    base = sp.Matrix(np.round(np.array(ch.base), 12).astype(int).tolist())
    Ts = [dh_transform(*r, symbolic=True) for r in rows]
    # each partial product collapsed to sines and cosines of angle sums (0.15 s; simplifying
    # the whole product at the end took 0.8 s, with the same expressions)
    T01 = (base * Ts[0]).applyfunc(collapse_trig)
    T = base
    for Ti in Ts:
        T = (T * Ti).applyfunc(collapse_trig)
    F = sp.Matrix([T[0, 3], T[1, 3], sum(q)])
    J = F.jacobian(q).applyfunc(collapse_trig)
    det = sp.factor(trig_simplify(sp.expand_trig(J.det())))
    return {"q": q, "L": L, "Lnum": Lnum, "rows": rows, "base": base, "Ts": Ts, "T01": T01,
            "T": T, "F": F, "J": J, "det": det}


# == sections ====================================================================================

def sec_kinematics(ctx):
    import sympy as sp
    sym = ctx.sym = _sym_kinematics(ctx.rrr.model)
    q, L = sym["q"], sym["L"]
    checks = []
    S = "1.1 Transformation between frames"

    # DH table: the seed's rows against the model file's
    def same(seed_val, ours):
        return sp.simplify(sp.sympify(seed_val, locals={"L1": L[0], "L2": L[1], "L3": L[2],
                                                        "q1": q[0], "q2": q[1], "q3": q[2],
                                                        "pi": sp.pi}) - ours) == 0
    dh_ok = all(same(s[k], r[k]) for s, r in zip(SEED["dh"], sym["rows"]) for k in range(4))
    dh_rows = [[i + 1 if i < 3 else "E"] + [_math(_mml(v)) for v in r]
               for i, r in enumerate(sym["rows"])]
    heads = ["i", _math("<msub><mi>α</mi><mrow><mi>i</mi><mo>−</mo><mn>1</mn></mrow></msub>"),
             _math("<msub><mi>a</mi><mrow><mi>i</mi><mo>−</mo><mn>1</mn></mrow></msub>"),
             _math("<msub><mi>d</mi><mi>i</mi></msub>"),
             _math("<msub><mi>θ</mi><mi>i</mi></msub>")]
    checks.append(Check(S, "DH table (0, 0, 0, q1), (0, L1, 0, q2 - pi/2), (0, L2, 0, q3), "
                           "(0, L3, 0, 0)", "right" if dh_ok else "wrong",
                        "the model file's rows: " + "; ".join(
                            ", ".join(str(v) for v in r) for r in sym["rows"])))

    # the general modified-DH transform
    al, a_, d_, th = sp.symbols("alpha_i-1 a_i-1 d_i theta_i", real=True)
    from .model import dh_transform
    Tg = dh_transform(al, a_, d_, th, symbolic=True)
    loc = {"ct": sp.cos(th), "st": sp.sin(th), "ca": sp.cos(al), "sa": sp.sin(al), "a": a_,
           "d": d_}
    Tg_seed = sp.Matrix(sp.sympify(SEED["T_general"], locals=loc))
    bad = _diff_entries(Tg_seed, Tg)
    checks.append(Check(S, "the general transform has row 2 = (cos α sin θ, cos α cos θ, sin α, "
                           "sin α d)", "right" if not bad else "wrong",
                        "Rx(α) Tx(a) Rz(θ) Tz(d): row 2 = (sin θ cos α, cos θ cos α, −sin α, "
                        "−sin α d)" if bad else "as written",
                        f"Craig's modified DH, differing entries marked: "
                        f"{_math(_Tm('i−1', 'i') + '<mo>=</mo>' + _matrix(Tg, bad), True)}"
                        if bad else ""))
    # adjacent transforms and the product
    ours = {"T01": sym["T01"], "T12": sym["Ts"][1], "T23": sym["Ts"][2], "T3E": sym["Ts"][3],
            "T0E": sym["T"]}
    labels = {"T01": ("0", "1"), "T12": ("1", "2"), "T23": ("2", "3"), "T3E": ("3", "E"),
              "T0E": ("0", "E")}
    adj_html = ""
    for key, M in ours.items():
        seed = _seed_matrix(SEED[key], sym)
        bad = _diff_entries(seed, M)
        sup, sub = labels[key]
        where = ", ".join(f"row {i + 1} column {j + 1}" for i, j in sorted(bad))
        correct = "as written" if not bad else "; ".join(
            f"entry ({i + 1},{j + 1}) = {sp.sstr(M[i, j])}, not {sp.sstr(seed[i, j])}"
            for i, j in sorted(bad))
        c = Check(S if key != "T0E" else "1.1 (the product)",
                  f"T_{sub}^{sup} as written in the seed report", "right" if not bad else "wrong",
                  correct, "" if not bad else
                  f"Wrong at {where} (marked red above).")
        checks.append(c)
        adj_html += (_math(_Tm(sup, sub) + '<mo>=</mo>' + _matrix(M, bad), True)
                     + (_verdict_box(c) if bad else
                        '<p class="ok">✔ as in the seed report.</p>'))
    # F and J
    F_seed = _seed_matrix(SEED["F"], sym)
    J_seed = _seed_matrix(SEED["J"], sym)
    badF, badJ = _diff_entries(F_seed, sym["F"]), _diff_entries(J_seed, sym["J"])
    checks.append(Check("1.2 End-effector position", "F(q) = (s123 L3 + s12 L2 + c1 L1, "
                        "c123 L3 + c12 L2 - s1 L1, q1 + q2 + q3)", "right" if not badF else "wrong",
                        "as written" if not badF else sp.sstr(sym["F"].T)))
    checks.append(Check("1.3 Jacobian", "J(q) = dF/dq as written", "right" if not badJ else "wrong",
                        "as written" if not badJ else sp.sstr(sym["J"])))

    # figures: the zero configuration and the rrr-vs-puma3 map
    rrr, p3 = ctx.rrr, ctx.p3
    fig, ax = plots.figure(1, 2, "The rrr arm (course model) with its DH frames, and beside it "
                                 "the exact puma3 geometry, at q = (0, 0, 0)", size=(12, 6.6),
                           width_ratios=[1, 1])
    a = ax[0, 0]
    plots.draw_arm(a, rrr, np.zeros(3), color="C0", lw=2, alpha=0.6, frames=True, label="rrr")
    a.plot([], [], "o", mfc="white", mec="k", label="z axis into the page (⊗)")
    a.set_title("rrr: DH frames (x red, y green)", fontsize=10)
    b = ax[0, 1]
    P3 = plots.draw_arm(b, p3, np.zeros(3), color="C1", lw=7, alpha=0.45, ms=7,
                        label="puma3 (exact geometry)")
    R = plots.draw_arm(b, rrr, np.zeros(3), color="C0", lw=1.6, ls="--", ms=4, zorder=4,
                       label="rrr (course model)")
    for pt, nm, dx in ((P3[-1], "puma3 tip", -12), (R[-1], "rrr tip", -12)):
        b.annotate(f"{nm}\n({pt[0]:.4f}, {pt[1]:.4f}) m", pt, xytext=(dx, 0),
                   textcoords="offset points", ha="right", va="center", fontsize=8)
    b.set_title("rrr (dashed) over puma3 (wide)", fontsize=10)
    for axk in (a, b):
        axk.set_aspect("equal", adjustable="datalim")
        axk.margins(0.12)
        axk.set_xlabel("x (m)")
        axk.set_ylabel("y (m, up)")
        axk.grid(alpha=0.3)
        axk.legend(fontsize=8, loc="center left")
    f1 = ctx.save(fig, "fig_arm_zero.png")

    g = np.linspace(-np.pi, np.pi, 181)
    Q2, Q3 = np.meshgrid(g, g, indexing="ij")
    Q = np.stack([np.zeros_like(Q2), Q2, Q3], -1)
    d = np.linalg.norm(rrr.x(Q)[..., :2] - p3.x(Q)[..., :2], axis=-1)
    # the same map for the wrist (frame 3 of rrr, the wrist centre of puma3): no tool
    i3 = list(rrr.frame_names).index("3")
    iw = list(p3.frame_names).index("5")
    Wr = rrr.frames(Q)[..., i3, :3, 3] @ rrr.model.selection.T
    Wp = p3.frames(Q)[..., iw, :3, 3] @ p3.model.selection.T
    dw = np.linalg.norm(Wr - Wp, axis=-1)
    fig, ax = plots.figure(1, 1, "Tip distance between rrr and puma3 at the same q "
                                 "(q1 = 0; it does not depend on q1)", size=(7.5, 5.6))
    im = ax[0, 0].pcolormesh(g, g, d.T * 1000, shading="auto")
    ax[0, 0].set_xlabel("q2 (rad)")
    ax[0, 0].set_ylabel("q3 (rad)")
    fig.colorbar(im, ax=ax[0, 0], label="tip distance (mm)")
    f2 = ctx.save(fig, "fig_rrr_vs_puma3.png")
    dmax, dwmax = float(d.max()), float(dw.max())
    Lv = [float(v) for v in sym["Lnum"]]
    tool_p3 = float(np.linalg.norm((p3.frames(np.zeros(3))[-1, :3, 3] -
                                    p3.frames(np.zeros(3))[iw, :3, 3])))

    def eq(lhs, rhs):
        return _math(lhs + "<mo>=</mo>" + rhs, True)
    h = f"""<p>The DH table of the rrr arm, read from its model file (modified / Craig DH, with a
rotation of π about x in front of it so that y points up):</p>
{_table(heads, dh_rows)}
<p>with {_math(_mi('L_1') + '<mo>=</mo><mn>' + _num(Lv[0]) + '</mn>')} m,
{_math(_mi('L_2') + '<mo>=</mo><mn>' + _num(Lv[1]) + '</mn>')} m,
{_math(_mi('L_3') + '<mo>=</mo><mn>' + _num(Lv[2]) + '</mn>')} m.
Each adjacent transform is
{_math(_Tm('i−1', 'i') + '<mo>=</mo><msub><mi>R</mi><mi>x</mi></msub><mo>(</mo><msub><mi>α</mi><mrow><mi>i</mi><mo>−</mo><mn>1</mn></mrow></msub><mo>)</mo><msub><mi>T</mi><mi>x</mi></msub><mo>(</mo><msub><mi>a</mi><mrow><mi>i</mi><mo>−</mo><mn>1</mn></mrow></msub><mo>)</mo><msub><mi>R</mi><mi>z</mi></msub><mo>(</mo><msub><mi>θ</mi><mi>i</mi></msub><mo>)</mo><msub><mi>T</mi><mi>z</mi></msub><mo>(</mo><msub><mi>d</mi><mi>i</mi></msub><mo>)</mo>')}
(the base rotation included in {_math(_Tm('0', '1'))}). Entries that the seed report gets
wrong are marked red.</p>
{''.join(_verdict_box(c) for c in checks[:2] if c.verdict != 'right')}
{adj_html}
<p>End-effector position and orientation, and the Jacobian:</p>
{eq('<mi>F</mi><mo>(</mo><mi>q</mi><mo>)</mo>', _matrix(sym['F']))}
{eq('<mi>J</mi><mo>(</mo><mi>q</mi><mo>)</mo><mo>=</mo><mfrac><mrow><mo>∂</mo><mi>F</mi></mrow><mrow><mo>∂</mo><mi>q</mi></mrow></mfrac>', _matrix(sym['J']))}
{''.join(_verdict_box(c) for c in checks[-2:])}
{_fig(ctx, f1, "Zero configuration. Left: the rrr arm with each DH frame's x (red) and y "
      "(green) axes; frames that coincide share a label (frames 0 and 1); ⊗ marks a z axis "
      "pointing into the page. Right: the rrr arm (dashed) drawn over the exact puma3 "
      "geometry (wide): the puma3 elbow is 0.0203 m further out and its tool is longer.")}
<p>The rrr model against the exact puma3 geometry: over all (q2, q3) the tips differ by up to
{dmax * 1000:.1f} mm; the wrists (without the tool) by up to {dwmax * 1000:.1f} mm. The rest
comes from the tool: {_math(_mi('L_3') + '<mo>=</mo><mn>' + _num(Lv[2]) + '</mn>')} m in the
course model against {tool_p3:.3f} m from the wrist centre to the tip of the real Puma.</p>
{_fig(ctx, f2, "Distance between the rrr tip and the puma3 tip at the same joint angles.")}"""
    res = {"rrr_vs_puma3_max_tip_difference": dmax, "rrr_vs_puma3_max_wrist_difference": dwmax}
    return Section("Kinematics of the rrr arm", h, [f1, f2], res, checks)


def sec_jacobians(ctx):
    import sympy as sp
    rrr, sym = ctx.rrr, ctx.sym
    S = "1.4 Singularities"
    configs, checks = {}, []
    fig, ax = plots.figure(1, 3, "Jacobian columns of the rrr arm as tip velocity vectors "
                                 "(per unit joint rate, drawn for 0.5 s)", size=(14, 5.6))
    for k, (key, q) in enumerate(COURSE_CONFIGS.items()):
        s = rrr.singularity(q)
        x, J = rrr.x_and_jacobian(q)
        U, sv, Vt = np.linalg.svd(J)
        rank = int(s["rank"])
        lost = U[:, rank:].T if rank < 3 else np.zeros((0, 3))
        lost = [(v * np.sign(v[np.argmax(np.abs(v))])).tolist() for v in lost]
        configs[key] = {"q": list(map(float, q)), "x": x.tolist(), "J": J.tolist(),
                        "det": float(s["det"]), "manipulability": float(s["manipulability"]),
                        "condition": float(s["condition"]), "rank": rank,
                        "singular": bool(s["singular"]), "lost_directions": lost}
        axk = ax[0, k]
        plots.draw_arm(axk, rrr, q)
        for j in range(3):
            end = x[:2] + 0.5 * J[:2, j]
            axk.annotate("", end, x[:2], arrowprops=dict(arrowstyle="-|>", color=f"C{j + 1}",
                                                          lw=2, shrinkA=0, shrinkB=0))
            axk.plot(*np.transpose([x[:2], end]), alpha=0)          # keeps the arrow in view
            axk.plot([], [], color=f"C{j + 1}", lw=2,
                     label=f"column {j + 1}, dα/dq{j + 1} = {J[2, j]:.0f}")
        axk.set_aspect("equal", adjustable="datalim")
        axk.margins(0.1)
        verdict = "singular" if s["singular"] else "regular"
        axk.set_title(f"{key} = ({', '.join(f'{v:.3g}' for v in q)}) rad\n"
                      f"det J = {_num(float(s['det']), 4)}: {verdict}", fontsize=10)
        axk.set_xlabel("x (m)")
        axk.set_ylabel("y (m)")
        axk.legend(fontsize=7, loc="best")
        axk.grid(alpha=0.3)
    f1 = ctx.save(fig, "fig_jacobian_columns.png")
    det = sym["det"]
    detval = {key: float(det.subs({**dict(zip(sym["q"], c["q"])),
                                   **dict(zip(sym["L"], sym["Lnum"]))}))
              for key, c in configs.items()}
    for key, c in configs.items():
        seed_sing = SEED["singular"][key]
        lost = c["lost_directions"]
        dv = 0.0 if abs(detval[key]) < 1e-12 else detval[key]
        txt = (f"singular: det J = {sp.sstr(det)} = {dv:.3g}, rank {c['rank']}; lost "
               f"task direction {_vec(lost[0], 3)} in (x, y, α)" if c["singular"] else
               f"regular: det J = {detval[key]:.4g}")
        if seed_sing != c["singular"]:
            verdict = "wrong"
        elif key == "q3":
            movable = {nm for nm, e in zip("xy", np.eye(3)[:2])
                       if np.linalg.matrix_rank(np.column_stack([c["J"], e]), tol=1e-9) == c["rank"]}
            ang = np.linalg.matrix_rank(np.column_stack([c["J"], [0, 0, 1]]), tol=1e-9) == c["rank"]
            only_x = movable == set(SEED["q3_movable"]) and not ang
            verdict = "right" if only_x else "approximate"
            if not only_x:
                txt += ("; the arm still moves in " + ", ".join(sorted(movable) + (["α"] if ang else []))
                        + f" (rank {c['rank']}, not 1): only y is lost")
        else:
            verdict = "right"
        checks.append(Check(S, f"{key} = {_vec(c['q'], 3)} is "
                               f"{'singular' if seed_sing else 'not singular'}"
                            + (", only movable in the x-direction" if key == "q3" else ""),
                            verdict, txt))
    rows = [[key, _vec(c["q"], 3), _vec(c["x"], 4), c["det"], c["manipulability"], c["rank"],
             "singular" if c["singular"] else "regular",
             "; ".join(_vec(v, 3) for v in c["lost_directions"]) or "–"]
            for key, c in configs.items()]
    h = f"""<p>The determinant of the Jacobian, derived symbolically:
{_math('<mo>det</mo><mi>J</mi><mo>=</mo>' + _mml(det), True)}
so the arm is singular exactly where {_math(_mml(det) + '<mo>=</mo><mn>0</mn>')}. At the
course's three configurations (lost directions from the SVD of J, in (x, y, α)):</p>
{_table(["config", "q (rad)", "x (m, m, rad)", "det J", "manipulability", "rank", "verdict",
         "lost direction"], rows)}
{''.join(_verdict_box(c) for c in checks)}
{_fig(ctx, f1, "Tip velocity of each Jacobian column at the three configurations. At a "
      "singular configuration the columns no longer span the plane of (x, y) and α together.")}"""
    return Section("Jacobian columns and singularities", h, [f1],
                   {"kinematics": {"model": "rrr", "L": [float(v) for v in sym["Lnum"]],
                                   "configs": configs, "det_J": str(det)}}, checks)


def _compare_rounded(seed, exact, decimals=2):
    """Verdict of a rounded number of the seed report: "right" if it is the exact value
    rounded, "approximate" (with the reason) if truncated or otherwise off by less than one
    unit of its last digit, "wrong" otherwise."""
    seed, exact = np.asarray(seed, float), np.asarray(exact, float)
    unit = 10.0 ** -decimals
    if np.allclose(np.round(exact, decimals), seed, atol=1e-12):
        return "right", "rounded to two decimals"
    trunc = np.trunc(exact / unit) * unit
    if np.allclose(trunc, seed, atol=1e-12):
        return "approximate", "truncated to two decimals, not rounded"
    if np.all(np.abs(seed - exact) < unit):
        return "approximate", "within one unit of its last digit"
    return "wrong", "off by more than its precision"


def sec_splines(ctx):
    import sympy as sp
    checks = []
    S1, S2 = "2.1 Polynomial splines", "2.2 Trajectory to a point"
    # the coefficient formulas, from the boundary conditions (sympy)
    t, T, u0, uv, du0, duv = sp.symbols("t T u_0 u_v du_0 du_v", real=True)
    a2, a3 = sp.symbols("a2 a3")
    u = u0 + du0 * t + a2 * t ** 2 + a3 * t ** 3
    sol = sp.solve([u.subs(t, T) - uv, sp.diff(u, t).subs(t, T) - duv], [a2, a3])
    seed_a2 = 3 / T ** 2 * (uv - u0) - 2 / T * du0 - 1 / T * duv
    seed_a3 = -2 / T ** 3 * (uv - u0) + 1 / T ** 2 * (du0 + duv)
    ok = sp.simplify(sol[a2] - seed_a2) == 0 and sp.simplify(sol[a3] - seed_a3) == 0
    checks.append(Check(S1, "a2 = 3 (u_via - u0) / t_via² - (2 u̇0 + u̇_via) / t_via, a3 = "
                            "-2 (u_via - u0) / t_via³ + (u̇0 + u̇_via) / t_via² (and b2, b3 alike)",
                        "right" if ok else "wrong", f"a2 = {sp.sstr(sol[a2])}, a3 = {sp.sstr(sol[a3])}"))
    spl, figs = {}, []
    for rule in ("zero", "heuristic"):
        cv = CubicVia(VIA["points"], VIA["times"], velocities=rule)
        c = cv.coeffs
        spl[rule] = {"a": c[0].tolist(), "b": c[1].tolist(), "velocities": cv.velocities.tolist()}
    exact = {f"{s}{k}": np.array(spl["zero"]["ab"[i]][k]) for i, s in enumerate("ab")
             for k in range(4)}
    groups = {}
    for key, val in SEED["spline"].items():
        v, why = _compare_rounded(val, exact[key])
        groups.setdefault((v, why), []).append(key)
    for (v, why), keys in groups.items():
        checks.append(Check(S1, "spline coefficients " + ", ".join(
            f"{k} = {_vec(SEED['spline'][k], 2)}" for k in keys), v,
            "; ".join(f"{k} = {_vec(exact[k], 4)}" for k in keys) + f" ({why})"))
    V = np.array(spl["heuristic"]["velocities"])[1]
    vz = np.allclose(V, SEED["via_velocity"])
    checks.append(Check(S1, "via velocities u̇_via = 0", "right" if vz else "approximate",
                        f"a valid spline, but the course's rule (the mean of the two segment "
                        f"slopes, 0 where a joint reverses) gives u̇_via = {_vec(V, 4)} rad/s"))

    # 2.2: u(t) with the time variable
    a_, b_ = np.array(spl["zero"]["a"]), np.array(spl["zero"]["b"])
    tv = VIA["times"][1]
    seed_const = [float(sum(SEED["spline"][f"a{k}"][j] * (tv - 0) ** k for k in range(4)))
                  for j in range(3)]
    u_rows, u_txt = [], []
    var2 = "<mrow><mo>(</mo><mi>t</mi><mo>−</mo><mn>2.5</mn><mo>)</mo></mrow>"
    for j in range(3):
        u_rows.append([f"joint {j + 1}", _math(_poly(a_[:, j])), _math(_poly(b_[:, j], var2))])
        u_txt.append(f"joint {j + 1}: u1(t) = {_poly_text(a_[:, j])}, "
                     f"u2(t) = {_poly_text(b_[:, j], 't - 2.5')}")
    gen1 = (_math("<msub><mi>u</mi><mn>1</mn></msub><mo>(</mo><mi>t</mi><mo>)</mo><mo>=</mo>"
                  "<msub><mi>a</mi><mn>0</mn></msub><mo>+</mo><msub><mi>a</mi><mn>1</mn></msub>"
                  "<mo>(</mo><mi>t</mi><mo>−</mo><msub><mi>t</mi><mn>0</mn></msub><mo>)</mo><mo>+</mo>"
                  "<msub><mi>a</mi><mn>2</mn></msub><msup><mrow><mo>(</mo><mi>t</mi><mo>−</mo>"
                  "<msub><mi>t</mi><mn>0</mn></msub><mo>)</mo></mrow><mn>2</mn></msup><mo>+</mo>"
                  "<msub><mi>a</mi><mn>3</mn></msub><msup><mrow><mo>(</mo><mi>t</mi><mo>−</mo>"
                  "<msub><mi>t</mi><mn>0</mn></msub><mo>)</mo></mrow><mn>3</mn></msup>", True))
    gen2 = (_math("<msub><mi>u</mi><mn>2</mn></msub><mo>(</mo><mi>t</mi><mo>)</mo><mo>=</mo>"
                  "<msub><mi>b</mi><mn>0</mn></msub><mo>+</mo><msub><mi>b</mi><mn>1</mn></msub>"
                  "<mo>(</mo><mi>t</mi><mo>−</mo><msub><mi>t</mi><mi>via</mi></msub><mo>)</mo><mo>+</mo>"
                  "<msub><mi>b</mi><mn>2</mn></msub><msup><mrow><mo>(</mo><mi>t</mi><mo>−</mo>"
                  "<msub><mi>t</mi><mi>via</mi></msub><mo>)</mo></mrow><mn>2</mn></msup><mo>+</mo>"
                  "<msub><mi>b</mi><mn>3</mn></msub><msup><mrow><mo>(</mo><mi>t</mi><mo>−</mo>"
                  "<msub><mi>t</mi><mi>via</mi></msub><mo>)</mo></mrow><mn>3</mn></msup>", True))
    c22 = Check(S2, "u1(t) = a2 (t_via - t0)² + a3 (t_via - t0)³ and u2(t) = b0 + b2 (t_f - t_via)² "
                    "+ b3 (t_f - t_via)³ per joint", "wrong",
                "u1(t) = a0 + a1 (t - t0) + a2 (t - t0)² + a3 (t - t0)³, u2(t) = b0 + b1 (t - t_via) "
                "+ b2 (t - t_via)² + b3 (t - t_via)³; " + "; ".join(u_txt),
                "The seed's expressions hold constants where the time belongs (its u1 of joints "
                f"1 and 2 is the constant {_vec(seed_const[:2], 4)} rad). In general: {gen1}{gen2}")
    # the verdict follows from the transcription: a polynomial in (t_via - t0) has no t in it
    seed_u1 = sp.sympify("a2*(t_via - t0)**2 + a3*(t_via - t0)**3")
    c22.verdict = "wrong" if sp.Symbol("t") not in seed_u1.free_symbols else "right"
    checks.append(c22)

    tt = np.linspace(0, 5, 501)
    for rule, name in (("zero", "zero via velocities (the seed report)"),
                       ("heuristic", "the course's via velocities")):
        cv = CubicVia(VIA["points"], VIA["times"], velocities=rule)
        fig = plots.plot_trajectory(cv, title=f"Via-point cubic spline, {name}",
                                    names=["q1", "q2", "q3"], t=tt)
        _, dq, _ = cv.sample(tt)
        same = [f"dq{i + 1} = dq{j + 1} on [{VIA['times'][s]:g}, {VIA['times'][s + 1]:g}] s"
                for s in range(2) for i in range(3) for j in range(i + 1, 3)
                if np.allclose(dq[(tt >= VIA["times"][s]) & (tt <= VIA["times"][s + 1]), i],
                               dq[(tt >= VIA["times"][s]) & (tt <= VIA["times"][s + 1]), j])
                and np.ptp(dq[(tt >= VIA["times"][s]) & (tt <= VIA["times"][s + 1]), i]) > 0]
        figs.append((ctx.save(fig, f"fig_spline_{rule}.png"), rule, same))

    def coef(rule):
        a, b = np.array(spl[rule]["a"]), np.array(spl[rule]["b"])
        rows = [[_math(f"<msub><mi>a</mi><mn>{i}</mn></msub>")] + list(a[i]) for i in range(4)] + \
               [[_math(f"<msub><mi>b</mi><mn>{i}</mn></msub>")] + list(b[i]) for i in range(4)]
        return _table(["coefficient", "joint 1", "joint 2", "joint 3"], rows, fmt="{:.4f}")
    figs_html = ""
    for f, rule, same in figs:
        note = (" Lines drawn with different dashes: " + "; ".join(same) + " (the same "
                "distance in the same time).") if same else ""
        figs_html += (f"<h3>{'zero via velocities (the seed report)' if rule == 'zero' else 'the course’s via velocities'}</h3>"
                      f"{coef(rule)}"
                      + _fig(ctx, f, f"Position, velocity and acceleration; circles: the via "
                                      f"points.{note}"))
    h = f"""<p>From {_vec(VIA['points'][0], 0)} through {_math('<mrow><mo>(</mo><mo>−</mo><mfrac><mi>π</mi><mn>4</mn></mfrac><mo>,</mo><mfrac><mi>π</mi><mn>2</mn></mfrac><mo>,</mo><mn>0</mn><mo>)</mo></mrow>')}
at 2.5 s to {_math('<mrow><mo>(</mo><mo>−</mo><mfrac><mi>π</mi><mn>2</mn></mfrac><mo>,</mo><mfrac><mi>π</mi><mn>4</mn></mfrac><mo>,</mo><mn>0</mn><mo>)</mo></mrow>')}
at 5 s, one cubic per segment:</p>{gen1}{gen2}
{''.join(_verdict_box(c) for c in checks)}
<p>The trajectory written out (zero via velocities, as the seed report):</p>
{_table(["", _math("<msub><mi>u</mi><mn>1</mn></msub><mo>(</mo><mi>t</mi><mo>)</mo>") + ", 0 ≤ t ≤ 2.5 s",
         _math("<msub><mi>u</mi><mn>2</mn></msub><mo>(</mo><mi>t</mi><mo>)</mo>") + ", 2.5 ≤ t ≤ 5 s"], u_rows)}
{figs_html}"""
    return Section("Via-point cubic spline", h, [f for f, _, _ in figs],
                   {"spline_via": {k: {"a": v["a"], "b": v["b"]} for k, v in spl.items()}}, checks)


def sec_durations(ctx):
    p3 = ctx.p3
    S = "2.3 Trajectory duration"
    checks = []
    q0 = np.zeros(3)
    qd = proj1_goal(p3)
    vm, am = p3.dq_max, p3.ddq_max
    D = np.abs(qd - q0)
    tf_c = min_duration(q0, qd, vm, am, "cubic")
    tf_l = min_duration(q0, qd, vm, am, "lspb")
    j = int(np.argmax(D))
    # approach 1: parabolic blends. The seed's t_c = D / dqmax
    seed_l = float(np.max(D / vm + 2 * vm / am))
    # the seed's profile covers more than D: its area
    area_seed = float(D[j] + vm[j] ** 2 / am[j])
    ok_l = abs(seed_l - tf_l) < 1e-9
    checks.append(Check(S, "approach 1: t_f = t0 + t_a + t_c + t_d with t_a = t_d = dqmax / ddqmax, "
                           "t_c = D / dqmax", "right" if ok_l else "wrong",
                        "t_c = D / dqmax - dqmax / ddqmax, so t_f = t0 + D / dqmax + dqmax / ddqmax "
                        "(when D >= dqmax² / ddqmax; else t_f = t0 + 2 √(D / ddqmax)); for proj1 "
                        f"{tf_l:.4f} s, not {seed_l:.4f} s",
                        f"The seed's speed profile covers {area_seed:.4f} rad for a distance of "
                        f"{D[j]:.4f} rad: the blends are counted twice (figure below)."))
    # approach 2: the cubic. Its peak speed 1.5 D / T, found by sampling
    Tt = 1.0
    tt = np.linspace(0, Tt, 100001)
    _, v, a = Cubic(0.0, 1.0, Tt).sample(tt)
    kv_, ka_ = float(np.abs(v).max()), float(np.abs(a).max())      # D = T = 1
    bv, ba = kv_ * D / vm, np.sqrt(ka_ * D / am)       # each joint's velocity, acceleration bound
    jv, ja = int(np.argmax(bv)), int(np.argmax(ba))
    tv, ta = float(bv[jv]), float(ba[ja])
    checks.append(Check(S, "approach 2: t_f >= 3 (q_f - q_0) / dqmax (velocity bound)",
                        "right" if abs(kv_ - SEED["tf_cubic_velocity_factor"]) < 1e-6 else "wrong",
                        f"the peak speed of a rest-to-rest cubic is {kv_:.4f} D / t_f (at t_f / 2), "
                        f"so t_f >= {kv_:.4g} D / dqmax; for proj1 {tv:.4f} s (joint {jv + 1})"))
    checks.append(Check(S, "approach 2: t_f >= √(6 (q_f - q_0) / ddqmax) (acceleration bound)",
                        "right" if abs(ka_ - SEED["tf_cubic_acceleration_factor"]) < 1e-6 else "wrong",
                        f"the peak acceleration is {ka_:.4f} D / t_f² (at the ends), so t_f >= "
                        f"√({ka_:.4g} D / ddqmax); for proj1 {ta:.4f} s (joint {ja + 1}). Both "
                        f"bounds hold: t_f = {tf_c:.4f} s, the {'velocity' if tv >= ta else 'acceleration'}"
                        f" bound"))
    fig, ax = plots.figure(1, 1, f"Parabolic-blend duration for proj1's longest joint (joint "
                                 f"{j + 1}, D = {D[j]:.4f} rad, dqmax = {vm[j]:g} rad/s, "
                                 f"ddqmax = {am[j]:g} rad/s²)", size=(9, 5))
    cons = plots.lspb_construction(ax[0, 0], D[j], vm[j], am[j], seed=True)
    f1 = ctx.save(fig, "fig_lspb_construction.png")
    # via points: times from the limits
    vt = {rule: via_times(VIA["points"], vm, am, rule).tolist() for rule in ("zero", "heuristic")}
    cvl = CubicVia.from_limits(VIA["points"], vm, am, "heuristic")
    tl = np.linspace(0, cvl.tf, 4001)
    _, dq, ddq = cvl.sample(tl)
    h = f"""<p>The shortest duration of a rest-to-rest move of distance D under dqmax and ddqmax
(per joint; every joint then takes the slowest joint's time):</p>
{_math('<msub><mi>t</mi><mi>f</mi></msub><mo>=</mo><mo>max</mo><mo>(</mo><mfrac><mrow><mn>1.5</mn><mi>D</mi></mrow><msub><mi>q̇</mi><mi>max</mi></msub></mfrac><mo>,</mo><msqrt><mfrac><mrow><mn>6</mn><mi>D</mi></mrow><msub><mi>q̈</mi><mi>max</mi></msub></mfrac></msqrt><mo>)</mo>', True)}
<p>for a cubic, and for parabolic blends</p>
{_math('<msub><mi>t</mi><mi>f</mi></msub><mo>=</mo><mfrac><mi>D</mi><msub><mi>q̇</mi><mi>max</mi></msub></mfrac><mo>+</mo><mfrac><msub><mi>q̇</mi><mi>max</mi></msub><msub><mi>q̈</mi><mi>max</mi></msub></mfrac>', True)}
<p>(triangular, {_math('<msub><mi>t</mi><mi>f</mi></msub><mo>=</mo><mn>2</mn><msqrt><mrow><mi>D</mi><mo>/</mo><msub><mi>q̈</mi><mi>max</mi></msub></mrow></msqrt>')},
when {_math('<mi>D</mi><mo>&lt;</mo><msubsup><mi>q̇</mi><mi>max</mi><mn>2</mn></msubsup><mo>/</mo><msub><mi>q̈</mi><mi>max</mi></msub>')}).
For proj1 (from q = 0 to the circle start): cubic {tf_c:.4f} s, parabolic blends
{tf_l:.4f} s (t<sub>a</sub> = {cons['ta']:.3g} s, t<sub>c</sub> = {cons['tc']:.3g} s).</p>
{''.join(_verdict_box(c) for c in checks)}
{_fig(ctx, f1, "The construction of the seed report's Figure 4: accelerate at ddqmax for "
      "t_a, cruise at dqmax for t_c, decelerate for t_d = t_a; the shaded area is the "
      "distance. Dashed: the seed's construction with t_c = D / dqmax, which covers more "
      "than D and ends late.")}
<p>The same rule gives a via path its times (each segment as short as the limits allow,
lengthened where the via velocities would break a limit): the course's via points under
dqmax = {vm[0]:g} rad/s and ddqmax = {am[0]:g} rad/s² take the times
{_vec(vt['zero'], 3)} s with zero via velocities and {_vec(vt['heuristic'], 3)} s with the
course's; peak speed {np.abs(dq).max():.3f} rad/s, peak acceleration {np.abs(ddq).max():.3f} rad/s².</p>"""
    res = {"durations": {"tf_cubic": tf_c, "tf_lspb": tf_l, "tf_lspb_seed": seed_l,
                         "via_times_limits": vt}}
    ctx.proj1 = {"qd": qd, "tf_c": tf_c, "tf_l": tf_l}
    return Section("Trajectory durations from the limits", h, [f1], res, checks)


def _task_table(ctx, rows):
    """Gains, torque limits and peak torques of a task: rows of (label, kp, kv, max_tau, sat)."""
    lim = ctx.p3.model.tau_max
    out = []
    for j in range(3):
        r = [f"joint {j + 1}"]
        for label, kp, kv, mt, sat in rows:
            r += [float(mt[j]), f"{100 * sat[j]:.1f} %"]
        r += [float(lim[j])]
        out.append(r)
    head = ["joint"]
    for label, *_ in rows:
        head += [f"peak |τ| (N m), {label}", f"time at the limit, {label}"]
    head += ["torque limit (N m)"]
    g = []
    for label, kp, kv, mt, sat in rows:
        g.append([label, _vec(kp, 1), _vec(kv, 1)])
    return (_table(["gains", "kp", "kv"], g) + _table(head, out, fmt="{:.2f}"))


def _torques(rec, lim):
    mt = np.abs(rec.tau).max(0)
    sat = np.mean(np.abs(rec.tau) >= lim * (1 - 1e-9), axis=0)
    return mt, sat


def sec_proj1(ctx):
    from . import _warmup
    _warmup.finish(ctx.warm)            # the servo loop is compiled (in the cache) by now
    p3 = ctx.p3
    qd, tf_c = ctx.proj1["qd"], ctx.proj1["tf_c"]
    sim = ctx.sim = Simulator("puma3", friction=True, torque_limits=True)
    sim.set_mode("proj1")
    rec1 = sim.run(tf_c + 1.5)
    ctx.start = sim.q.copy()
    lim = p3.model.tau_max
    kp, kv = sim.gains["proj1"]
    mt, sat = _torques(rec1, lim)
    f1 = "fig_proj1.png"
    fig = plots.plot_recording(rec1, "q,tau", title=f"proj1: cubic spline to the circle start "
                               f"(puma3, friction and torque limits on), tf = {tf_c:.3f} s",
                               tau_max=lim)
    ctx.save(fig, f1)
    course_q = np.array([0.096, 0.967, -1.061])
    xc = p3.x(course_q)
    start = np.array([CIRCLE["centre"][0] + CIRCLE["radius"], CIRCLE["centre"][1]])
    miss = float(np.linalg.norm(xc[:2] - start))
    chk = Check("proj1 (course sheet)", "qd = (0.096, 0.967, -1.061) rad is the circle's start "
                                        f"{_vec(start, 2)} m",
                "right" if miss < 1e-4 else "approximate",
                f"the exact angles are {_vec(qd, 5)} rad; the rounded ones put the tip at "
                f"{_vec(xc[:2], 4)} m, {miss * 1000:.1f} mm away")
    err = float(np.abs(rec1.q[-1] - qd).max())
    h = f"""<p>proj1 moves the arm from q = 0 to the circle's start (0.8, 0.35) m, α = 0 (elbow
down: q = {_vec(qd, 4)} rad) along a joint-space cubic of the limits-driven duration
{tf_c:.4f} s, with {_math('<mi>τ</mi><mo>=</mo><mo>−</mo><msub><mi>k</mi><mi>p</mi></msub><mo>(</mo><mi>q</mi><mo>−</mo><msub><mi>q</mi><mi>s</mi></msub><mo>)</mo><mo>−</mo><msub><mi>k</mi><mi>v</mi></msub><mo>(</mo><mi>q̇</mi><mo>−</mo><msub><mi>q̇</mi><mi>s</mi></msub><mo>)</mo><mo>+</mo><mi>G</mi>')}.
Final error {err:.2e} rad.</p>
{_task_table(ctx, [("proj1", kp, kv, mt, sat)])}
{_verdict_box(chk)}
{_fig(ctx, f1, "proj1: joint angles against the spline setpoint (dashed) and the applied "
      "torques with the torque limits (dotted).")}"""
    res = {"proj1": {"qd": qd.tolist(), "tf_cubic": tf_c, "tf_lspb": ctx.proj1["tf_l"],
                     "final_error": err, "gains": {"kp": kp.tolist(), "kv": kv.tolist()},
                     "torque_limit": lim.tolist(), "max_tau": mt.tolist(),
                     "saturated_fraction": sat.tolist()}}
    return Section("Trajectory to the circle start (proj1)", h, [f1], res, [chk])


def sec_proj2(ctx):
    from .recording import Recording
    p3, sim = ctx.p3, ctx.sim
    lim = p3.model.tau_max
    kp0, kv0 = sim.gains["proj2"]
    checks = []
    S = "3.1 proj2"
    same = np.allclose(kp0, SEED["gains_proj2"]["kp"]) and np.allclose(kv0, SEED["gains_proj2"]["kv"])
    variants = {"nominal": kp0, "kp_x/10": kp0 * [0.1, 1, 1], "kp_y/10": kp0 * [1, 0.1, 1],
                "kp_alpha/10": kp0 * [1, 1, 0.1], "kp/10": kp0 * 0.1}
    shown = {"nominal": "nominal", "kp_x/10": "kp of x / 10", "kp_y/10": "kp of y / 10",
             "kp_alpha/10": "kp of α / 10", "kp/10": "all kp / 10"}
    period = 2 * math.pi / CIRCLE["rate"]
    B = simulate_batch("puma3", "proj2", duration=period, kp=np.array(list(variants.values())),
                       kv=np.broadcast_to(kv0, (len(variants), 3)), q0=ctx.start, record_every=1,
                       friction=True, torque_limits=True)
    recs = {}
    for i, name in enumerate(variants):
        recs[name] = Recording(t=B["t"], q=B["q"][i], dq=B["dq"][i], tau=B["tau"][i],
                               qd=B["qd"][i], x=B["x"][i], dx=B["dx"][i], xd=B["xd"][i],
                               mode=np.zeros(len(B["t"]), int), robot="puma3",
                               x_names=("x", "y", "alpha"))
    nom = recs["nominal"]
    gtxt = f"kp {_vec(kp0, 0)}, kv {_vec(kv0, 0)}"
    fig = plots.plot_recording(nom, "tau,x,q,error", title=f"proj2: one circle ({gtxt})",
                               tau_max=lim)
    f1 = ctx.save(fig, "fig_proj2.png")
    fig = plots.plot_recording(nom, "xy", title="proj2: tip path over one circle")
    f2 = ctx.save(fig, "fig_proj2_xy.png")
    fig, ax = plots.figure(3, 1, "proj2 tracking error with kp divided by 10", size=(9, 8.5),
                           sharex=True)
    for i, nm in enumerate(("x", "y", "alpha")):
        for name, rec in recs.items():
            sc = 1000 if nm != "alpha" else 1
            ax[i, 0].plot(rec.t - rec.t[0], (rec.x[:, i] - rec.xd[:, i]) * sc, label=shown[name])
        ax[i, 0].set_ylabel(f"{nm} error ({'mm' if nm != 'alpha' else 'rad'})")
        ax[i, 0].grid(alpha=0.3)
        ax[i, 0].legend(fontsize=7, ncol=5, loc="best")
    ax[-1, 0].set_xlabel("time (s)")
    f3 = ctx.save(fig, "fig_proj2_kp.png")
    errs = {}
    for name, rec in recs.items():
        mt, sat = _torques(rec, lim)
        errs[name] = {**_errors(rec.t, rec.x, rec.xd), "max_tau": mt.tolist(),
                      "saturated_fraction": sat.tolist(), "kp": variants[name].tolist()}
    ratio = errs["kp/10"]["max_pos_error"] / errs["nominal"]["max_pos_error"]
    grows = all(errs[n]["max_pos_error"] > errs["nominal"]["max_pos_error"]
                for n in ("kp_x/10", "kp_y/10", "kp/10"))
    checks.append(Check(S, "as kp decreases the error grows", "right" if grows else "wrong",
                        f"max position error after the first second {errs['nominal']['max_pos_error'] * 1000:.2f} mm "
                        f"nominal, {errs['kp/10']['max_pos_error'] * 1000:.2f} mm with kp / 10 "
                        f"({ratio:.1f} times)"))
    want = kp0 * 0.1
    off = [j for j in range(3) if abs(SEED["kp_div10"][j] - want[j]) > 1e-9]
    checks.append(Check(S, "kp reduced 10 times: (500, 450, 21)", "right" if not off else "wrong",
                        f"kp / 10 = {_vec(want, 1)}" + (f" (joint {', '.join(str(j + 1) for j in off)} "
                                                         f"differs)" if off else "")))
    sat_nom = np.array(errs["nominal"]["saturated_fraction"])
    checks.append(Check(S, f"gains kp {_vec(SEED['gains_proj2']['kp'], 0)}, kv "
                           f"{_vec(SEED['gains_proj2']['kv'], 0)} tuned under the torque limits",
                        "right" if same and sat_nom.max() < 0.02 else "approximate",
                        f"peak |τ| {_vec(errs['nominal']['max_tau'], 1)} N m against the limits "
                        f"{_vec(lim, 1)} N m; at the limit {_vec(100 * sat_nom, 1)} % of the ticks"
                        + ("" if same else f"; pumasim's default gains are {gtxt}")))
    p2, p2d = errs["nominal"], errs["kp/10"]
    var = _table(["gains", "kp", "max pos error (mm)", "rms pos error (mm)", "max α error (rad)",
                  "peak |τ| (N m)"],
                 [[shown[n], _vec(v["kp"], 0), v["max_pos_error"] * 1000, v["rms_pos_error"] * 1000,
                   v["max_alpha_error"], _vec(v["max_tau"], 1)] for n, v in errs.items()])
    h = f"""<p>The circle of centre (0.6, 0.35) m and radius 0.2 m, counter-clockwise at
2π/5 rad/s from (0.8, 0.35) m, α held at 0, with
{_math('<mi>F</mi><mo>=</mo><mo>−</mo><msub><mi>k</mi><mi>p</mi></msub><mo>(</mo><mi>x</mi><mo>−</mo><msub><mi>x</mi><mi>d</mi></msub><mo>)</mo><mo>−</mo><msub><mi>k</mi><mi>v</mi></msub><mo>(</mo><mi>ẋ</mi><mo>−</mo><msub><mi>ẋ</mi><mi>d</mi></msub><mo>)</mo><mo>,</mo><mspace width="1em"/><mi>τ</mi><mo>=</mo><msup><mi>J</mi><mi>T</mi></msup><mi>F</mi><mo>+</mo><mi>G</mi>')}.
Max / RMS position error after the first second: {p2['max_pos_error'] * 1000:.2f} /
{p2['rms_pos_error'] * 1000:.2f} mm; α {p2['max_alpha_error']:.4f} rad. With kp / 10:
{p2d['max_pos_error'] * 1000:.2f} / {p2d['rms_pos_error'] * 1000:.2f} mm.</p>
{_task_table(ctx, [("proj2", kp0, kv0, np.array(p2['max_tau']), np.array(p2['saturated_fraction'])),
                   ("kp / 10", want, kv0, np.array(p2d['max_tau']), np.array(p2d['saturated_fraction']))])}
{''.join(_verdict_box(c) for c in checks)}
{_fig(ctx, f1, "proj2 over one circle: torques (dotted: limits), tip position and orientation "
      "against the desired (dashed), joint angles, and the tracking error in millimetres and "
      "radians on separate axes.")}
{_fig(ctx, f2, "The tip path against the circle.")}
<h3>Lower gains</h3>{var}
{_fig(ctx, f3, "Tracking error with kp divided by 10 on one axis or all.")}"""
    res = {"proj2": {**p2, "gains": {"kp": kp0.tolist(), "kv": kv0.tolist()},
                     "torque_limit": lim.tolist()},
           "proj2_kp_div10": p2d, "proj2_variants": errs}
    return Section("proj2: the circle", h, [f1, f2, f3], res, checks)


def sec_proj3(ctx):
    p3, sim = ctx.p3, ctx.sim
    lim = p3.model.tau_max
    S = "3.2 proj3"
    checks = []
    path = course_circle("proj3")
    prof = path.profile
    tf3, tb3, amax = float(prof.tf - prof.t0), float(prof.tb), CIRCLE["amax_proj3"]
    th_f = 2 * math.pi * CIRCLE["revolutions_proj3"]
    tfmin = float(prof.tf_min)
    s3 = SEED["proj3"]
    checks.append(Check(S, "t_f² >= 4 (θ_f - θ_0) / θ̈, so t_f >= 10 √3 s",
                        "right" if abs(s3["tf_min"] - tfmin) < 1e-9 else "wrong",
                        f"t_f >= √(4 · 6π / (2π/25)) = {tfmin:.4f} s"))
    checks.append(Check(S, "t_b = t_f / 2 - √(θ̈² t_f² - 4 θ̈) θ_f - θ_0) / (2 θ̈) = 5 s",
                        "approximate" if abs(s3["tb"] - tb3) < 1e-9 else "wrong",
                        f"t_b = t_f / 2 - √(θ̈² t_f² - 4 θ̈ (θ_f - θ_0)) / (2 θ̈) = {tb3:.6g} s: "
                        f"the value is right, the parenthesis misplaced"))
    # the seed's equations (1)-(6), evaluated against the profile
    # (each phase closed: the blends' ends are on the grid, where the largest deviations are)
    t = np.union1d(np.linspace(0, tf3, 2001), [tb3, tf3 - tb3])
    th, dth, _ = (v[:, 0] for v in prof.sample(t))
    th_tb, dth_tb = 0.5 * amax * tb3 ** 2, amax * tb3
    th_ftb = float(prof.sample(tf3 - tb3)[0][0])
    ph = [t <= tb3, (t >= tb3) & (t <= tf3 - tb3), t >= tf3 - tb3]
    seed_eq = {
        "(1) θ(t) = θ0 + 0.5 θ̈ t²": (0, 0.5 * amax * t ** 2, th),
        "(2) θ̇(t) = θ̈ t": (0, amax * t, dth),
        "(3) θ(t) = θ_tb + θ̇_tb (t - t_b)": (1, th_tb + dth_tb * (t - tb3), th),
        "(4) θ̇(t) = θ̇_tb": (1, np.full_like(t, dth_tb), dth),
        "(5) θ(t) = θ_(tf-tb) - 0.5 θ̈ (t_f - t)²": (2, th_ftb - 0.5 * amax * (tf3 - t) ** 2, th),
        "(6) θ̇(t) = -θ̈ (t_f - t)": (2, -amax * (tf3 - t), dth),
    }
    fixes = {"(5) θ(t) = θ_(tf-tb) - 0.5 θ̈ (t_f - t)²": "θ(t) = θ_f - 0.5 θ̈ (t_f - t)²",
             "(6) θ̇(t) = -θ̈ (t_f - t)": "θ̇(t) = θ̈ (t_f - t) (the speed is positive while "
                                          "it decelerates)"}
    for claim, (k, seed_v, ours) in seed_eq.items():
        dev = float(np.abs(seed_v[ph[k]] - ours[ph[k]]).max())
        checks.append(Check(S, f"equation {claim}", "right" if dev < 1e-9 else "wrong",
                            "as written" if dev < 1e-9 else
                            f"{fixes.get(claim, 'see the profile')}; the seed's is off by up to "
                            f"{dev:.4g}"))
    fig, ax = plots.figure(3, 1, f"proj3 angle profile: parabolic blends, tf = {tf3:g} s, "
                                 f"tb = {tb3:g} s", size=(9, 7.5), sharex=True)
    tp = np.linspace(0, tf3, 1001)
    vals = prof.sample(tp)
    for a_, v, lab in zip(ax[:, 0], vals, ("angle (rad)", "rate (rad/s)", "acceleration (rad/s²)")):
        a_.plot(tp, v[:, 0], label="θ" if lab.startswith("angle") else None)
        for tv in (tb3, tf3 - tb3):
            a_.axvline(tv, color="gray", ls=":")
        a_.set_ylabel(lab)
        a_.grid(alpha=0.3)
    ax[-1, 0].set_xlabel("time (s)")
    f1 = ctx.save(fig, "fig_proj3_profile.png")
    sim.reset(ctx.start)
    sim.set_mode("proj3")
    rec3 = sim.run(tf3)
    kp, kv = sim.gains["proj3"]
    fig = plots.plot_recording(rec3, "x,error,tau,xy", tau_max=lim,
                               title="proj3: three revolutions with parabolic blends")
    f2 = ctx.save(fig, "fig_proj3.png")
    mt, sat = _torques(rec3, lim)
    e3 = _errors(rec3.t, rec3.x, rec3.xd)
    wrong = [c for c in checks if c.verdict != "right"]
    h = f"""<p>The same circle, three revolutions ({_math('<msub><mi>θ</mi><mi>f</mi></msub><mo>=</mo><mn>6</mn><mi>π</mi>')}),
with the angle on a linear segment with parabolic blends,
{_math('<mo>|</mo><mi>θ̈</mi><mo>|</mo><mo>≤</mo><mn>2</mn><mi>π</mi><mo>/</mo><mn>25</mn>')} rad/s²:</p>
{_math('<msub><mi>t</mi><mi>f</mi></msub><mo>≥</mo><msqrt><mfrac><mrow><mn>4</mn><mo>(</mo><msub><mi>θ</mi><mi>f</mi></msub><mo>−</mo><msub><mi>θ</mi><mn>0</mn></msub><mo>)</mo></mrow><mi>θ̈</mi></mfrac></msqrt><mo>=</mo><mn>10</mn><msqrt><mn>3</mn></msqrt><mo>=</mo><mn>' + f'{tfmin:.4f}' + '</mn>', True)}
{_math('<msub><mi>t</mi><mi>b</mi></msub><mo>=</mo><mfrac><msub><mi>t</mi><mi>f</mi></msub><mn>2</mn></mfrac><mo>−</mo><mfrac><msqrt><mrow><msup><mi>θ̈</mi><mn>2</mn></msup><msubsup><mi>t</mi><mi>f</mi><mn>2</mn></msubsup><mo>−</mo><mn>4</mn><mi>θ̈</mi><mo>(</mo><msub><mi>θ</mi><mi>f</mi></msub><mo>−</mo><msub><mi>θ</mi><mn>0</mn></msub><mo>)</mo></mrow></msqrt><mrow><mn>2</mn><mi>θ̈</mi></mrow></mfrac><mo>=</mo><mn>' + f'{tb3:.6g}' + '</mn>', True)}
<p>with t<sub>f</sub> = {tf3:g} s. The deceleration phase, correctly:
{_math('<mi>θ</mi><mo>(</mo><mi>t</mi><mo>)</mo><mo>=</mo><msub><mi>θ</mi><mi>f</mi></msub><mo>−</mo><mfrac><mn>1</mn><mn>2</mn></mfrac><mi>θ̈</mi><msup><mrow><mo>(</mo><msub><mi>t</mi><mi>f</mi></msub><mo>−</mo><mi>t</mi><mo>)</mo></mrow><mn>2</mn></msup><mo>,</mo><mspace width="1em"/><mi>θ̇</mi><mo>(</mo><mi>t</mi><mo>)</mo><mo>=</mo><mi>θ̈</mi><mo>(</mo><msub><mi>t</mi><mi>f</mi></msub><mo>−</mo><mi>t</mi><mo>)</mo>', True)}</p>
{''.join(_verdict_box(c) for c in wrong)}
<p>{len(checks) - len(wrong)} of the seed's {len(checks)} proj3 formulas are right as written
(the summary lists each). Max / RMS position error {e3['max_pos_error'] * 1000:.2f} /
{e3['rms_pos_error'] * 1000:.2f} mm.</p>
{_task_table(ctx, [("proj3", kp, kv, mt, sat)])}
{_fig(ctx, f1, "The angle, its rate and acceleration; dotted: the blend ends t_b and t_f − t_b.")}
{_fig(ctx, f2, "proj3 on puma3: tip position and orientation against the desired (dashed), the "
      "tracking error in millimetres and radians on separate axes, the torques (dotted: "
      "limits) and the tip path.")}"""
    res = {"proj3": {"tf": tf3, "tb": tb3, "tf_min": tfmin,
                     **{k: v for k, v in e3.items() if k != "max_alpha_error"},
                     "max_alpha_error": e3["max_alpha_error"],
                     "gains": {"kp": kp.tolist(), "kv": kv.tolist()}, "torque_limit": lim.tolist(),
                     "max_tau": mt.tolist(), "saturated_fraction": sat.tolist()}}
    return Section("proj3: parabolic blends", h, [f1, f2], res, checks)


SECTIONS = [sec_kinematics, sec_jacobians, sec_splines, sec_durations, sec_proj1, sec_proj2,
            sec_proj3]


def _errors(rec_t, x, xd, t_skip=1.0):
    sel = rec_t - rec_t[0] >= t_skip - 1e-9
    e = x[sel] - xd[sel]
    pos = np.linalg.norm(e[:, :2], axis=1)
    return {"max_pos_error": float(pos.max()), "rms_pos_error": float(np.sqrt(np.mean(pos ** 2))),
            "max_alpha_error": float(np.abs(e[:, 2]).max())}


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em;line-height:1.45}
table{border-collapse:collapse;margin:0.6em 0}td,th{border:1px solid #ccc;padding:3px 8px}
figure{margin:1em 0}img{max-width:100%;height:auto;display:block}
figcaption{font-size:0.9em;color:#444}math[display=block]{margin:0.5em 0}
mtable.bm{border-left:1.5px solid #000;border-right:1.5px solid #000;padding:0.15em 0.35em;
background:linear-gradient(#000,#000) left top/0.4em 1.5px no-repeat,
linear-gradient(#000,#000) left bottom/0.4em 1.5px no-repeat,
linear-gradient(#000,#000) right top/0.4em 1.5px no-repeat,
linear-gradient(#000,#000) right bottom/0.4em 1.5px no-repeat}
.check{border-left:4px solid #999;padding:0.3em 0.7em;margin:0.6em 0;background:#f7f7f7}
.check.wrong{border-color:#c0392b}.check.approximate{border-color:#d68910}
.check.right{border-color:#1e8449}.verdict{font-weight:bold;margin-left:0.4em}
td.wrong{color:#c0392b;font-weight:bold}td.approximate{color:#b9770e;font-weight:bold}
td.right{color:#1e8449;font-weight:bold}p.ok{color:#1e8449;margin:0 0 0.8em;font-size:0.9em}"""


def _write_html(out, res, sections, checks):
    toc = "".join(f'<li><a href="#s{i + 1}">{html.escape(s.title)}</a></li>'
                  for i, s in enumerate(sections))
    body = "".join(f'<h2 id="s{i + 1}">{i + 1}. {html.escape(s.title)}</h2>{s.html}'
                   for i, s in enumerate(sections))
    counts = {v: sum(c.verdict == v for c in checks) for v in ("right", "approximate", "wrong")}
    rows = "".join(f'<tr><td>{html.escape(c.section)}</td><td>{_rich(c.claim)}</td>'
                   f'<td class="{c.verdict}">{c.verdict}</td><td>{_rich(c.correct)}</td></tr>'
                   for c in checks)
    n = len(sections) + 1
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>pumasim report</title><style>{_CSS}</style></head><body>
<h1>pumasim: the course assignment, reproduced and checked</h1>
<p>Generated by <code>pumasim report</code> in {res['elapsed_s']:.1f} s. Numbers in SI units and
radians; all of them are in <a href="results.json">results.json</a>. Each claim of the seed
report is checked against the computation: {counts['right']} right, {counts['approximate']}
approximate, {counts['wrong']} wrong (summary in section {n}).</p>
<ol>{toc}<li><a href="#s{n}">Seed report checks</a></li></ol>{body}
<h2 id="s{n}">{n}. Seed report checks</h2>
<table class="checks"><tr><th>section</th><th>claim</th><th>verdict</th><th>correct</th></tr>
{rows}</table></body></html>"""
    write_text(out / "index.html", page)           # all or nothing: temp file + rename


def generate(out="pumasim-report", progress=True):
    """Write index.html, the PNG figures and results.json into ``out``; returns results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    bar = None
    from . import _warm
    _warm.announce(parallel=2, groups=_warm.REPORT)     # a cold cache says so: one line
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(SECTIONS) + 1, desc="pumasim report", unit="step")
    ctx = _Ctx(out)
    ctx.warm = _warm.start()            # the servo loop compiles on the other core meanwhile
    if not ctx.warm and (os.cpu_count() or 1) > 1:
        ctx.saver.start()               # cached: a second process writes the figures
    else:
        ctx.saver.background = False    # cold (the other core compiles) or one core: here
    sections, checks = [], []
    try:
        for fn in SECTIONS:
            s = fn(ctx)
            sections.append(s)
            ctx.res.update(s.results)
            checks += s.checks
            if bar is not None:
                bar.set_postfix_str(s.title[:30])
                bar.update(1)
        _fill_figures(ctx, sections)
    finally:
        ctx.saver.close()
    res = ctx.res
    res["seed_checks"] = [c.as_json() for c in checks]
    res["figures"] = {k: {"width": v["width"], "height": v["height"]} for k, v in ctx.figmeta.items()}
    res["elapsed_s"] = time.perf_counter() - t_start
    write_text(out / "results.json", json.dumps(res, indent=2))
    _write_html(out, res, sections, checks)
    if bar is not None:
        bar.update(1)
        bar.close()
    return res
