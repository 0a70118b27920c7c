"""The assignment's math, derived symbolically (SymPy): frames, F(q), J(q) and, for planar
arms, the dynamics M(q), C(q, dq), G(q); and a checker for a student's own matrices.

:func:`derive` reads the model's modified-DH rows (the same rows the numeric kernels use,
frozen joints included as constant transforms) and returns a :class:`Derivation`:

- ``T``: the adjacent transforms in chain order, ``T[0]`` = T_01 (from the base frame 0 of
  ``fk``, the model's base rotation included) ... ``T[-1]`` = T_nE (the tool); their product is
  ``T_0E`` (equal to ``robot.fk``);
- ``F``: the op-space coordinates (``robot.x``; for a quaternion model only the position
  part, the orientation being ``T_0E[:3, :3]``), ``J``: the Jacobian the controllers use
  (dF/dq; for a quaternion model (J_v; J_w), ``robot.task_jacobian``), ``J_geometric``
  (6 x n, rows v then w in the base frame);
- for planar arms (every joint axis parallel): ``M`` (motor inertia on the diagonal), ``C``
  (Christoffel symbols, C dq = B) and ``G`` (the torque that holds the arm);
- ``q``, ``dq``: the joint symbols; ``params``: each length / mass / inertia symbol mapped to
  the model's value, so that ``J.subs(params)`` depends on q alone.

Symbol names: joints q1..qn (the model's moving joints, in order), velocities dq1..dqn. A
planar chain with every alpha and d zero (the course's rrr arm) names its link lengths L1, L2,
... in chain order; any other chain names them as in its DH table, a{i-1} and d{i} of link i,
aE / dE for the end-effector row and tx, ty, tz for the tool tip. Dynamics: m{j} the mass of
moving body j (frozen bodies merged into it), r{j} its COM distance along x_j (c{j}x, c{j}y
when the COM is off that axis), I{j} its inertia about the COM along the joint axis, Im{j}
the motor inertia, g the magnitude of gravity.

>>> d = derive("rrr")
>>> d.F.T
Matrix([[L1*cos(q1) + L2*sin(q1 + q2) + L3*sin(q1 + q2 + q3), -L1*sin(q1) + L2*cos(q1 + q2) + L3*cos(q1 + q2 + q3), q1 + q2 + q3]])
>>> check("rrr", "J", "[[-L1*s1 + L2*c12 + L3*c123, L2*c12 + L3*c123, L3*c123],"
...       " [-L1*c1 - L2*s12 - L3*s123, -L2*s12 - L3*s123, -L3*s123], [1, 1, 1]]").ok
True
"""
from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

__all__ = ["derive", "check", "Derivation", "CheckResult", "Difference", "QUANTITIES"]

QUANTITIES = ("T", "T_0E", "F", "J", "J_geometric", "M", "C", "G")
_ALIASES = {"t0e": "T_0E", "t_0e": "T_0E", "0te": "T_0E", "te0": "T_0E", "t_e0": "T_0E",
            "f": "F", "x": "F", "j": "J", "jg": "J_geometric", "j_geometric": "J_geometric",
            "j_geo": "J_geometric", "m": "M", "a": "M", "c": "C", "g": "G", "t": "T"}


# -- turning the model's numbers into exact constants and named symbols ---------------------

def _angle(v):
    """An angle: an exact multiple of pi/12 when it is one (to 1e-9), else a Float."""
    k = v / (math.pi / 12)
    if abs(k - round(k)) < 1e-9:
        return sp.Rational(round(k), 12) * sp.pi
    return sp.Float(v)


def _const(v):
    """A matrix entry of a constant transform: an exact integer when it is one."""
    if abs(v - round(v)) < 1e-12:
        return sp.Integer(round(v))
    return sp.Float(v)


def _model(model):
    """A :class:`pumasim.model.Model` from a model, a Robot, a name or a model file path."""
    from .model import Model
    from .robot import Robot, robot
    if isinstance(model, Model):
        return model
    if isinstance(model, Robot):
        return model.model
    if isinstance(model, str):
        return robot(model).model
    raise TypeError(f"model must be a robot name, a model file path, a Robot or a Model, "
                    f"got {model!r}")


def _real(name):
    return sp.Symbol(name, real=True)


def _rows(model, offsets=True, base=True):
    """The chain's DH rows with named length symbols: (rows, tool rows, params, base)."""
    ch = model.chain
    links = ch.links
    ee = ch.end_effector
    course_style = all(abs(L.alpha) < 1e-12 and L.d == 0 for L in links) and \
        abs(ee.alpha) < 1e-12 and ee.d == 0
    params = {}
    count = [0]

    def length(value, name):
        if value == 0:
            return sp.Integer(0)
        if course_style and name[0] == "a":
            count[0] += 1
            name = f"L{count[0]}"
        s = _real(name)
        params[s] = float(value)
        return s

    rows = []
    for k, L in enumerate(links, start=1):
        rows.append((_angle(L.alpha), length(L.a, f"a{k - 1}"), length(L.d, f"d{k}"),
                     _angle(L.theta) if offsets else sp.Integer(0)))
    ee_row = (_angle(ee.alpha), length(ee.a, "aE"), length(ee.d, "dE"),
              _angle(ee.theta) if offsets else sp.Integer(0))
    tip = [length(v, n) for v, n in zip(ch.tip, ("tx", "ty", "tz"))]
    B = sp.Matrix([[_const(v) for v in row] for row in ch.base]) if base else sp.eye(4)
    return rows, ee_row, tip, params, B


def trig_simplify(e):
    """``trigsimp(expand(e))``: the simplification of every derivation (much faster than
    ``sympy.simplify`` on these products of sines and cosines, with the same results)."""
    return sp.trigsimp(sp.expand(e)) if e.free_symbols else e


def simplify_matrix(M, on=True):
    """Each entry expanded and trigsimp'd (``on=False``: unchanged)."""
    return M.applyfunc(trig_simplify) if on else M


def collapse_trig(e):
    """A trigonometric polynomial as a sum of sines and cosines of angle sums (products of
    trigonometric functions collapsed, like terms combined): fast for the planar dynamics."""
    if not e.free_symbols:
        return e
    x = sp.powsimp(sp.expand(e.rewrite(sp.exp)), combine="exp")
    return sp.expand(x.rewrite(sp.cos))


def _simp_dyn(M, on=True):
    return M.applyfunc(collapse_trig) if on else M


# -- the derivation ------------------------------------------------------------------------

class Derivation:
    """The symbolic kinematics (and planar dynamics) of one model; see the module text.

    Every quantity is computed on first use and kept. ``d[what]`` reads one by name
    (``"T01"``, ``"T_0E"``, ``"F"``, ``"J"``, ``"J_geometric"``, ``"M"``, ``"C"``, ``"G"``);
    :meth:`pretty`, :meth:`latex` and :meth:`mathml` print one; :meth:`numeric` turns one into
    a NumPy function of q (and dq for C).
    """

    def __init__(self, model, simplify=True, _offsets=True, _base=True):
        from .model import dh_transform
        self.model = model
        self.name = model.name
        self.simplify = simplify
        n = model.dof
        self.n = n
        self.q = tuple(_real(f"q{j}") for j in range(1, n + 1))
        self.dq = tuple(_real(f"dq{j}") for j in range(1, n + 1))
        rows, ee_row, tip, params, B = _rows(model, _offsets, _base)
        self.params = params
        self.base = B
        self.dh = []                         # (alpha_{i-1}, a_{i-1}, d_i, theta_i) per link
        M = B
        Ts = []
        for k, (al, a, d, th) in enumerate(rows, start=1):
            if k in model.active:
                th = th + self.q[model.active.index(k)]
            self.dh.append((al, a, d, th))
            M = M * dh_transform(al, a, d, th, symbolic=True)
            if k in model.active:
                Ts.append(M)
                M = sp.eye(4)
        self.dh.append(ee_row)
        tool = M * dh_transform(*ee_row, symbolic=True)
        P = sp.eye(4)
        P[:3, 3] = sp.Matrix(tip)
        Ts.append(tool * P)
        self.T = [simplify_matrix(T, simplify) for T in Ts]
        self.T_names = [f"T{j}{j + 1}" for j in range(n)] + [f"T{n}E"]
        self._planar = None
        if self.planar:
            self._bodies                      # names the dynamic parameters in params

    # ---- kinematics ----------------------------------------------------------------------
    @functools.cached_property
    def frames(self):
        """T_0j of the moving joints' frames j = 1..n, then T_0E (simplified products)."""
        out, T = [], sp.eye(4)
        for Ti in self.T:
            T = simplify_matrix(T * Ti, self.simplify)
            out.append(T)
        return out

    @property
    def T_0E(self):
        return self.frames[-1]

    @functools.cached_property
    def J_geometric(self):
        p = self.T_0E[:3, 3]
        Jv = simplify_matrix(p.jacobian(self.q), self.simplify)
        Jw = sp.Matrix.hstack(*[F[:3, 2] for F in self.frames[:-1]])
        return Jv.col_join(Jw)

    @functools.cached_property
    def F(self):
        from .model import has_angle
        md = self.model
        p = self.T_0E[:3, 3]
        rows = [(sp.Matrix([list(s)]) * p)[0] for s in md.selection.astype(int).tolist()]
        if has_angle(md.opspace):
            rows.append(sum(_const(w) * qj for w, qj in zip(md.angle_weights, self.q)))
        return sp.Matrix(rows)

    @functools.cached_property
    def J(self):
        md = self.model
        if md.opspace == "position_quaternion":
            k = len(md.position_axes)
            return simplify_matrix(self.F.jacobian(self.q), self.simplify).col_join(
                self.J_geometric[3:, :]) if k else self.J_geometric[3:, :]
        return simplify_matrix(self.F.jacobian(self.q), self.simplify)

    # ---- planar dynamics -----------------------------------------------------------------
    @property
    def planar(self):
        """True when every joint axis is parallel (then M, C and G are derived)."""
        if self._planar is None:
            self._planar = _axis_signs(self.model) is not None
        return self._planar

    def _need_planar(self, what):
        if not self.planar:
            raise ValueError(f"{what} is derived for planar arms (every joint axis parallel); "
                             f"{self.name} is not one: use robot({self.name!r}).mass_matrix / "
                             f"bias / gravity for its numbers")

    @functools.cached_property
    def _bodies(self):
        md = self.model
        signs = _axis_signs(md)
        bodies = []
        for j in range(self.n):
            c = md.com[j]
            m = _real(f"m{j + 1}")
            self.params[m] = float(md.mass[j])
            if abs(c[1]) < 1e-15:
                r = _real(f"r{j + 1}") if c[0] != 0 else sp.Integer(0)
                cvec = [r, 0]
                if c[0] != 0:
                    self.params[r] = float(c[0])
            else:
                cvec = []
                for i, ax in enumerate("xy"):
                    if c[i] == 0:
                        cvec.append(sp.Integer(0))
                    else:
                        s = _real(f"c{j + 1}{ax}")
                        self.params[s] = float(c[i])
                        cvec.append(s)
            Izz = float(md.inertia[j][2, 2])
            I = _real(f"I{j + 1}") if Izz else sp.Integer(0)
            if Izz:
                self.params[I] = Izz
            Im = sp.Integer(0)
            if md.armature[j]:
                Im = _real(f"Im{j + 1}")
                self.params[Im] = float(md.armature[j])
            bodies.append((m, sp.Matrix([cvec[0], cvec[1], 0, 1]), I, Im, signs[j]))
        gn = float(np.linalg.norm(md.gravity))
        if gn:
            self.params[_real("g")] = gn
        return bodies

    @functools.cached_property
    def M(self):
        """Joint-space mass matrix A(q) (motor inertia on the diagonal)."""
        self._need_planar("M")
        n = self.n
        A = sp.zeros(n, n)
        for j, (m, c, I, Im, s) in enumerate(self._bodies):
            pc = (self.frames[j] * c)[:3, 0]
            Jv = pc.jacobian(self.q)
            w = sp.Matrix([[s[i] if i <= j else 0 for i in range(n)]])
            A += m * (Jv.T * Jv) + I * (w.T * w)
            A[j, j] += Im
        return _simp_dyn(A, self.simplify)

    @functools.cached_property
    def G(self):
        """Gravity torques: the torque that holds the arm (tau = M ddq + C dq + G)."""
        self._need_planar("G")
        bodies = self._bodies
        gv = np.asarray(self.model.gravity, float)
        gn = float(np.linalg.norm(gv))
        if gn == 0:
            return sp.zeros(self.n, 1)
        g = _real("g")
        u = [_const(v / gn) if abs(v / gn - round(v / gn)) < 1e-12 else sp.Float(v / gn)
             for v in gv]
        V = 0
        for j, (m, c, *_rest) in enumerate(bodies):
            pc = (self.frames[j] * c)[:3, 0]
            V += -m * g * sum(ui * pi for ui, pi in zip(u, pc))
        return _simp_dyn(sp.Matrix([V]).jacobian(self.q).T, self.simplify)

    @functools.cached_property
    def C(self):
        """Coriolis matrix from the Christoffel symbols: C dq = B, dM/dt - 2C skew."""
        self._need_planar("C")
        A, q, dq, n = self.M, self.q, self.dq, self.n
        dA = [A.diff(qi) for qi in q]
        C = sp.zeros(n, n)
        for k in range(n):
            for j in range(n):
                C[k, j] = sum(sp.Rational(1, 2) * (dA[i][k, j] + dA[j][k, i] - dA[k][i, j])
                              * dq[i] for i in range(n))
        return _simp_dyn(C, self.simplify)

    @functools.cached_property
    def B(self):
        """Coriolis and centrifugal torques C dq."""
        return _simp_dyn(self.C * sp.Matrix(self.dq), self.simplify)

    # ---- access and printing ---------------------------------------------------------------
    def names(self):
        """The names :meth:`__getitem__` accepts for this model."""
        out = list(self.T_names) + ["T_0E", "F", "J", "J_geometric"]
        return out + (["M", "C", "G"] if self.planar else [])

    def __getitem__(self, what):
        key = canonical(what, self)
        if key in self.T_names:
            return self.T[self.T_names.index(key)]
        if key == "T":
            return self.T
        return getattr(self, key)

    def symbols(self):
        """Every symbol name the derivation uses -> its Symbol (joints, velocities, params)."""
        if self.planar:
            self._bodies
        out = {str(s): s for s in self.q + self.dq}
        out.update({str(s): s for s in self.params})
        return out

    def numeric(self, what):
        """``what`` as a NumPy function f(q) (f(q, dq) for C and B), parameters substituted,
        shaped as the Robot's functions give it: a column (x as F, G, B) as a vector (m,), a
        matrix as a matrix; q of shape (..., n) gives (..., shape) (a batch, row by row)."""
        key = canonical(what, self)
        cache = self.__dict__.setdefault("_numeric", {})
        if key not in cache:
            cache[key] = self._numeric_fn(key)
        return cache[key]

    def _numeric_fn(self, what):
        expr = self[what]
        if isinstance(expr, list):
            raise ValueError("numeric() takes one matrix; ask for T01, T12, ...")
        expr = expr.subs(self.params)
        key = canonical(what, self)
        rates = key in ("C", "B")
        f = sp.lambdify(self.q + self.dq if rates else self.q, expr, "numpy")
        column = key in ("F", "G", "B")         # (vectors, as the Robot's give them)
        shape = expr.shape[:1] if column else expr.shape
        n = len(self.q)

        def vec(name, v):
            a = np.asarray(v, float)
            if a.ndim == 0 or a.shape[-1] != n:
                raise ValueError(f"numeric({what!r}): {name} must have shape (..., {n}) (one "
                                 f"value a joint), got shape {a.shape}")
            return a

        def fn(q, dq=None):
            Q = vec("q", q)
            if rates and dq is None:
                raise ValueError(f"numeric({what!r}) is a function of q and dq: give both")
            D = vec("dq", dq) if rates else np.zeros(Q.shape)
            if rates and D.shape != Q.shape:
                raise ValueError(f"numeric({what!r}): q and dq must have the same shape, got "
                                 f"{Q.shape} and {D.shape}")
            Q2, D2 = Q.reshape(-1, n), D.reshape(-1, n)
            out = [np.asarray(f(*(list(a) + (list(b) if rates else []))), float).reshape(shape)
                   for a, b in zip(Q2, D2)]
            if not out:                         # (an empty batch)
                return np.empty(Q.shape[:-1] + shape)
            return np.stack(out).reshape(Q.shape[:-1] + shape)
        return fn

    def _items(self, what):
        keys = self.names() if what is None else [canonical(w, self) for w in
                                                   _split(what)]
        out = []
        for k in keys:
            if k == "T":
                out += [(n, T) for n, T in zip(self.T_names, self.T)]
            else:
                out.append((k, self[k]))
        return out

    def pretty(self, what=None):
        """Plain-text (Unicode) rendering of one or more quantities (all by default)."""
        return "\n\n".join(f"{_label(k)} =\n{sp.pretty(v, use_unicode=True, wrap_line=False)}"
                           for k, v in self._items(what))

    def latex(self, what=None):
        """LaTeX: one ``name = matrix`` line per quantity."""
        return "\n".join(f"{_latex_label(k)} = {sp.latex(v)}" for k, v in self._items(what))

    def mathml(self, what=None):
        """Presentation MathML, one ``<math>`` element per quantity."""
        return "\n".join(
            f"<math display='block'><mrow><mi>{_label(k)}</mi><mo>=</mo>"
            f"{sp.mathml(v, printer='presentation')}</mrow></math>"
            for k, v in self._items(what))

    def __repr__(self):
        return f"<pumasim.symbolic.Derivation of {self.name!r}: {', '.join(self.names())}>"


def _split(what):
    if isinstance(what, str):
        return [w.strip() for w in what.split(",") if w.strip()]
    return list(what)


def canonical(what, d):
    """The canonical name of ``what`` (``"t0e"`` -> ``"T_0E"``, ``"T_01"`` -> ``"T01"``)."""
    if not isinstance(what, str):
        raise TypeError(f"what must be a string, got {what!r}")
    w = what.strip()
    low = w.lower().replace("^", "")
    if low in _ALIASES:
        return _ALIASES[low]
    if w in ("B",):
        return "B"
    flat = low.replace("_", "")
    for name in d.T_names:
        if flat == name.lower():
            return name
    accepted = ", ".join(d.T_names + ["T (all adjacent)", "T_0E", "F", "J", "J_geometric"] +
                         (["M", "C", "G"] if d.planar else []))
    raise ValueError(f"unknown quantity {what!r} for {d.name}; accepted: {accepted}")


def _label(k):
    if re.fullmatch(r"T\d+[\dE]", k):
        return f"T_{k[1:]}"
    return k


def _latex_label(k):
    if re.fullmatch(r"T\d+[\dE]", k):
        return f"{{}}^{{{k[1:-1]}}}T_{{{k[-1]}}}"
    if k == "T_0E":
        return "{}^{0}T_{E}"
    return {"J_geometric": "J_{geo}"}.get(k, k)


def _axis_signs(model):
    """For a planar arm: per body j the signs s_i (i <= j) with z_i = s_i z_j; else None."""
    from .robot import Robot, axis_signs
    return axis_signs(Robot(model))


@functools.lru_cache(maxsize=32)
def _derive(model, simplify):
    return Derivation(model, simplify=simplify)


def derive(model, simplify=True) -> Derivation:
    """The symbolic derivation of ``model`` (a name, a model file path, a Robot or a Model).

    Cached per model; ``simplify=False`` skips the trigonometric simplification (fast, the
    same values: useful for large chains, whose simplification takes seconds).
    """
    return _derive(_model(model), bool(simplify))


# -- checking a student's answer ---------------------------------------------------------------

@dataclass
class Difference:
    """One entry where the answer differs: 1-based row and column (as matrices are written),
    the expected and the given entry, and a configuration ``at`` (joint values, and joint
    rates for C) where their values differ (``expected_value``, ``given_value``)."""
    row: int
    col: int
    expected: sp.Expr
    given: sp.Expr
    at: dict
    expected_value: float
    given_value: float

    def __str__(self):
        at = ", ".join(f"{k} = {v:.4g}" for k, v in self.at.items())
        return (f"entry ({self.row}, {self.col}): expected {self.expected}, given {self.given}"
                f" (at {at}: {self.expected_value:.6g} vs {self.given_value:.6g})")

    def as_dict(self):
        return {"row": self.row, "col": self.col, "expected": str(self.expected),
                "given": str(self.given), "at": dict(self.at),
                "expected_value": self.expected_value, "given_value": self.given_value}


@dataclass
class CheckResult:
    """The verdict on one answer: ``ok``, the ``differences`` and a ``hint`` (a known slip:
    a sign, sin and cos swapped, a missing joint offset, transposed frames ...) or None."""
    what: str
    ok: bool
    differences: list = field(default_factory=list)
    hint: str | None = None
    expected: sp.Matrix | None = None
    given: sp.Matrix | None = None
    message: str = ""

    def __bool__(self):
        return self.ok

    def __str__(self):
        if self.ok:
            return f"{self.what}: correct" + (f" ({self.message})" if self.message else "")
        lines = [f"{self.what}: {len(self.differences)} entr"
                 f"{'y differs' if len(self.differences) == 1 else 'ies differ'}"
                 if self.differences else f"{self.what}: wrong ({self.message})"]
        lines += [f"  {d}" for d in self.differences]
        if self.hint:
            lines.append(f"  hint: {self.hint}")
        return "\n".join(lines)

    def as_dict(self):
        return {"what": self.what, "ok": self.ok, "hint": self.hint, "message": self.message,
                "differences": [d.as_dict() for d in self.differences]}


def _locals(d):
    """Names an answer string may use: the derivation's symbols, and c1 = cos q1,
    s12 = sin(q1 + q2) ... (any run of joint digits), q_1 for q1, pi."""
    loc = {"pi": sp.pi, "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "sqrt": sp.sqrt}
    for name, s in d.symbols().items():
        loc[name] = s
        m = re.fullmatch(r"([A-Za-z]+)(\d+)", name)
        if m:
            loc[f"{m.group(1)}_{m.group(2)}"] = s
    return loc


def _shorthand(name, d):
    m = re.fullmatch(r"([cs])_?(\d+)", name)
    if not m or any(not 1 <= int(ch) <= d.n for ch in m.group(2)):
        return None
    ang = sum(d.q[int(ch) - 1] for ch in m.group(2))
    return (sp.cos if m.group(1) == "c" else sp.sin)(ang)


def parse_answer(d, answer):
    """An answer (SymPy matrix, nested list, NumPy array or string) as a SymPy Matrix over
    the derivation's symbols. Unknown names raise ValueError listing the accepted ones."""
    loc = _locals(d)
    if isinstance(answer, str):
        names = set(re.findall(r"[A-Za-z_][A-Za-z_0-9]*", answer))
        for nm in names:
            if nm not in loc:
                e = _shorthand(nm, d)
                if e is not None:
                    loc[nm] = e
        try:
            val = sp.sympify(answer.strip(), locals=loc)
        except (sp.SympifyError, SyntaxError, TypeError) as e:
            raise ValueError(f"cannot read the answer as a matrix: {e}") from None
    else:
        val = answer
    try:
        M = sp.Matrix(val)
    except (TypeError, ValueError) as e:
        raise ValueError(f"the answer is not a matrix or a list of rows: {e}") from None
    # symbols made elsewhere (sp.symbols("q1") without assumptions) -> ours, by name
    ours = d.symbols()
    rep = {}
    for s in M.free_symbols:
        nm = str(s)
        if nm in ours:
            rep[s] = ours[nm]
        elif _shorthand(nm, d) is not None:
            rep[s] = _shorthand(nm, d)
        elif nm.replace("_", "") in ours:
            rep[s] = ours[nm.replace("_", "")]
        else:
            raise ValueError(
                f"unknown symbol {nm!r} in the answer; {d.name}'s derivation names: "
                f"{', '.join(sorted(ours))} (and c1 = cos q1, s12 = sin(q1 + q2), ...)")
    return M.xreplace(rep)


def _configs(d, k, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-math.pi, math.pi, (k, d.n)), rng.uniform(-2, 2, (k, d.n))


def _evaluator(d, M, rate):
    args = d.q + (d.dq if rate else ())
    f = sp.lambdify(args, M.subs(d.params), "numpy")

    def ev(q, dq):
        vals = list(q) + (list(dq) if rate else [])
        out = np.asarray(f(*vals), dtype=complex if M.has(sp.I) else float)
        return np.broadcast_to(out, M.shape).astype(float)
    return ev


def _same(a, b, tol):
    return np.abs(a - b) <= tol * (1 + np.abs(a))


def _swap_sin_cos(M):
    X = sp.Function("_swap")
    return M.replace(sp.sin, X).replace(sp.cos, sp.sin).replace(X, sp.cos)


def _hints(d, key, E, G, bad, ev, evals, qs, dqs, rate, tol):
    """Known slips, most specific first: each a test that the given matrix equals a
    variant of the expected one at every configuration."""
    def eq(V, entries=None):
        try:
            fv = _evaluator(d, V, rate)
        except Exception:                     # pragma: no cover (variant not evaluable)
            return False
        for (q, dq), g in zip(zip(qs, dqs), evals):
            v = fv(q, dq)
            if entries is None:
                if v.shape != g.shape or not np.all(_same(v, g, tol)):
                    return False
            elif not all(_same(v[i, j], g[i, j], tol) for i, j in entries):
                return False
        return True

    out = []
    square = E.shape[0] == E.shape[1]
    is_T = key in d.T_names or key == "T_0E"
    if is_T and eq(_inverse_T(E)):
        a, b = (key[1:-1], key[-1]) if key != "T_0E" else ("0", "E")
        out.append(f"transposed frames: this is T_{b}{a} (frame {a} seen from frame {b}), the "
                   f"inverse of T_{a}{b}; T_{a}{b} gives frame {b}'s axes and origin in frame "
                   f"{a}")
    elif square and not is_T and eq(E.T):
        out.append("transposed: your matrix is the transpose of the expected one")
    elif is_T and eq(E[:3, :3].T.row_join(E[:3, 3]).col_join(E[3:, :])):
        out.append("transposed rotation: the rotation block is transposed (rows and columns "
                   "of R swapped)")
    if key in d.T_names or key in ("T_0E", "F", "J", "J_geometric"):
        if any(r[3] != 0 for r in _rows(d.model)[0]):
            V = Derivation(d.model, simplify=False, _offsets=False)
            if eq(V[key]):
                offs = [f"theta_{k} = {sp.sstr(r[3])}" for k, r in
                        enumerate(_rows(d.model)[0], start=1) if r[3] != 0]
                out.append("missing joint offset: your matrix is the one without the DH "
                           f"offset{'s' if len(offs) > 1 else ''} {', '.join(offs)} (the "
                           "angle of that frame is q + offset)")
        if (key == "T01" or key in ("T_0E", "F", "J", "J_geometric")) and \
                d.base != sp.eye(4):
            V = Derivation(d.model, simplify=False, _base=False)
            if eq(V[key]):
                out.append(f"missing base transform: frame 0 of fk is the world, in which "
                           f"the model's DH frame 0 sits at base = {sp.sstr(d.base.tolist())};"
                           f" T01 = base * (DH row 1)")
    if key == "M" and np.any(d.model.armature):
        Mno = E - sp.diag(*[b[3] for b in d._bodies])
        if eq(Mno):
            out.append("motor inertia left out: A includes each joint's motor (rotor) inertia "
                       "Im on its diagonal")
    if all(eq(-E, [(i, j)]) for i, j in bad):
        where = ", ".join(f"({i + 1}, {j + 1})" for i, j in bad)
        if key == "G" and len(bad) == E.rows:
            out.append("sign: this is the torque gravity exerts; G is the torque that holds "
                       "the arm (float mode: tau = G)")
        else:
            out.append(f"sign: entr{'y' if len(bad) == 1 else 'ies'} {where} "
                       f"{'has' if len(bad) == 1 else 'have'} the opposite sign")
    if eq(_swap_sin_cos(E), bad):
        out.append("sin and cos swapped in entr" + ("y " if len(bad) == 1 else "ies ") +
                   ", ".join(f"({i + 1}, {j + 1})" for i, j in bad))
    return out


def _inverse_T(T):
    R, p = T[:3, :3], T[:3, 3]
    return R.T.row_join(-R.T * p).col_join(sp.Matrix([[0, 0, 0, 1]]))


def canonical_check(d, what):
    key = canonical(what, d)
    if key == "T":
        raise ValueError(f"check one adjacent transform at a time: {', '.join(d.T_names)}")
    return key


def check(model, what, answer, *, tol=1e-9, configs=8, seed=0) -> CheckResult:
    """Check a student's ``answer`` for ``what`` of ``model`` against the derivation.

    ``what``: ``"T_0E"``, ``"F"``, ``"J"``, ``"J_geometric"``, ``"M"``, ``"C"``, ``"G"`` or an
    adjacent transform ``"T01"``, ``"T12"``, ... ``"T3E"`` (chain order; T01 includes the
    model's base transform, so that their product is T_0E). ``answer``: a SymPy matrix, a
    list of rows, or a string such as ``"[[-L1*sin(q1) - ..., ...], ...]"`` with the
    derivation's symbol names and the shorthands c1 = cos q1, s12 = sin(q1 + q2) ... .
    Lengths may be symbols or numbers: entries are compared by value with the model's
    parameters at ``configs`` random configurations (relative tolerance ``tol``).
    """
    d = derive(model)
    key = canonical_check(d, what)
    if key in ("M", "C", "G"):
        d._need_planar(key)
    E = d[key]
    G = parse_answer(d, answer)
    rate = key in ("C", "B")
    if G.shape != E.shape:
        if G.shape == E.shape[::-1] and 1 in E.shape:
            G = G.T
        else:
            hint = "transposed: your matrix is the transpose of the expected one" \
                if G.shape == E.shape[::-1] else None
            return CheckResult(key, False, hint=hint, expected=E, given=G,
                               message=f"shape {G.shape[0]}x{G.shape[1]}, expected "
                                       f"{E.shape[0]}x{E.shape[1]}")
    qs, dqs = _configs(d, configs, seed)
    ee, eg = _evaluator(d, E, rate), _evaluator(d, G, rate)
    evals_e = [ee(q, dq) for q, dq in zip(qs, dqs)]
    evals_g = [eg(q, dq) for q, dq in zip(qs, dqs)]
    diffs = []
    for i in range(E.rows):
        for j in range(E.cols):
            for k, (a, b) in enumerate(zip(evals_e, evals_g)):
                if not _same(a[i, j], b[i, j], tol):
                    at = {str(s): float(v) for s, v in zip(d.q, qs[k])}
                    if rate:
                        at.update({str(s): float(v) for s, v in zip(d.dq, dqs[k])})
                    diffs.append(Difference(i + 1, j + 1, E[i, j], G[i, j], at,
                                            float(a[i, j]), float(b[i, j])))
                    break
    if not diffs:
        return CheckResult(key, True, expected=E, given=G)
    bad = [(df.row - 1, df.col - 1) for df in diffs]
    hints = _hints(d, key, E, G, bad, eg, evals_g, qs, dqs, rate, tol)
    return CheckResult(key, False, diffs, hints[0] if hints else None, expected=E, given=G,
                       message="; ".join(hints[1:]))
