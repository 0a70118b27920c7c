"""Robot descriptions: modified-DH chains with inertial, friction and limit data.

A model file (TOML, shipped in ``pumasim/data``) describes the *full* chain of a robot and the
variants it can run as (which joints move, which operational-space coordinates are used; the
TOML's ``[variants.NAME]`` tables, e.g. the Puma's puma1/puma3/puma4). Loading validates every
field; :func:`compile_variant` turns one variant into a :class:`Model`: the chain of
the moving joints only, with frozen joints (rigid at 0) merged into the bodies before them. That
reduction is exact: a frozen joint with q = 0 is a constant transform.

Convention (Craig, modified DH): the transform from frame i-1 to frame i is
``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i + q_i) Tz(d_i)``.
"""
from __future__ import annotations

import math
import tomllib
import warnings
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .checks import unknown_keys

__all__ = ["ModelError", "Link", "ChainSpec", "Model", "load_chain", "compile_variant",
           "available_models", "read_prm", "dh_transform", "chain_from_prm", "load_model",
           "from_dh"]


class ModelError(ValueError):
    """A model file breaks a rule (the message names the field and the rule)."""


@dataclass(frozen=True)
class Link:
    alpha: float
    a: float
    d: float
    theta: float
    mass: float
    com: tuple
    inertia: tuple          # Ixx, Iyy, Izz about the COM along the link axes
    motor_inertia: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0
    static: float = 0.0
    q_min: float = -math.pi
    q_max: float = math.pi
    tau_max: float = math.inf
    dq_max: float = 1.0
    ddq_max: float = 2.0


@dataclass(frozen=True)
class ChainSpec:
    """The full chain as read from a model file."""
    name: str
    links: tuple
    end_effector: Link
    tip: tuple
    gravity: tuple
    base: tuple
    limits: dict
    variants: dict          # name -> {active, opspace, position_axes, angle_weights}
    source: str = ""

    @property
    def modes(self):
        """Deprecated name of :attr:`variants` (a "mode" is a control mode)."""
        warnings.warn("ChainSpec.modes is now ChainSpec.variants", DeprecationWarning,
                      stacklevel=2)
        return self.variants


_AXES = {"x": 0, "y": 1, "z": 2}
# The op-space kinds, the one table of what x is for each (model files' ``opspace``): x is
# the selected position axes of the tip, then ``tail``: the angle alpha = w . q (the
# ``angle_weights``), the tip's unit quaternion, or nothing; ``axes``: how many position axes
# the kind takes. Everything else (the kernels, the symbolic x, the robot's names) reads it.
OPSPACES = {
    "planar": {"tail": ("alpha",), "axes": (2,)},
    "angle": {"tail": ("alpha",), "axes": (0, 1, 2, 3)},
    "position_angle": {"tail": ("alpha",), "axes": (0, 1, 2, 3)},
    "position_quaternion": {"tail": ("qw", "qx", "qy", "qz"), "axes": (3,)},
    "position": {"tail": (), "axes": (1, 2, 3)},
}
_OPSPACE = tuple(OPSPACES)
# the analytic inverse kinematics pumasim has (pumasim.ik), a variant's ``ik`` field: the
# opspace, number of moving joints and number of position axes it solves
IK_KINDS = {"planar": ("planar", 3, 2), "angle": ("angle", 1, 0),
            "puma4": ("position_angle", 4, 3), "puma560": ("position_quaternion", 6, 3),
            "planar2": ("position", 2, 2)}


def has_angle(opspace):
    """True when x ends with the angle alpha = w . q (the variant has ``angle_weights``)."""
    return OPSPACES[opspace]["tail"] == ("alpha",)


def _x_size(opspace, axes):
    return len(axes) + len(OPSPACES[opspace]["tail"])


def default_x_names(opspace, axes):
    """x's coordinate names of a variant without an ``x_names`` field."""
    return tuple(axes) + OPSPACES[opspace]["tail"]


def _default_ik(opspace, dof, axes):
    """The analytic IK that fits a variant without an ``ik`` field (None: none does)."""
    return next((k for k, fits in IK_KINDS.items() if fits == (opspace, dof, axes)), None)


def ik_fit_text(op, dof, axes):
    """What a variant is, for the IK messages ("a position variant of 2 moving joints and 2
    position axes")."""
    return (f"{'an' if op[0] in 'aeiou' else 'a'} {op} variant of {dof} moving "
            f"joint{'s' * (dof != 1)} and {axes} position ax{'es' if axes != 1 else 'is'}")


def dh_transform(alpha, a, d, theta, symbolic=False):
    """4x4 modified-DH transform Rx(alpha) Tx(a) Rz(theta) Tz(d) (Craig's eq. 3.6); with
    ``symbolic=True`` the same matrix as a sympy Matrix of sympy expressions.

    >>> np.round(dh_transform(0.0, 1.0, 0.0, np.pi / 2), 12).tolist()[0]
    [0.0, -1.0, 0.0, 1.0]
    """
    if symbolic:
        import sympy as lib
        mat = lib.Matrix
    else:
        lib, mat = math, np.array
    ca, sa, ct, st = lib.cos(alpha), lib.sin(alpha), lib.cos(theta), lib.sin(theta)
    return mat([[ct, -st, 0, a],
                [st * ca, ct * ca, -sa, -sa * d],
                [st * sa, ct * sa, ca, ca * d],
                [0, 0, 0, 1]]) * (1 if symbolic else 1.0)


def _err(where, msg):
    raise ModelError(f"{where}: {msg}")


def _num(where, value, *, positive=False, nonneg=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _err(where, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) and not (v == math.inf and where.endswith("tau_max")):
        _err(where, f"must be finite, got {value!r}")
    if positive and not v > 0:
        _err(where, f"must be > 0, got {v}")
    if nonneg and v < 0:
        _err(where, f"must be >= 0, got {v}")
    return v


def _vec(where, value, n):
    if not isinstance(value, (list, tuple)) or len(value) != n:
        _err(where, f"must be a list of {n} numbers, got {value!r}")
    return tuple(_num(f"{where}[{i}]", v) for i, v in enumerate(value))


def _check_inertia(where, inertia, mass):
    ixx, iyy, izz = inertia
    for name, v in zip(("Ixx", "Iyy", "Izz"), inertia):
        if v < 0:
            _err(where, f"{name} = {v} must be >= 0")
    tol = 1e-12 * max(1.0, ixx + iyy + izz)
    for (p, q, r, names) in ((ixx, iyy, izz, "Ixx + Iyy >= Izz"),
                             (iyy, izz, ixx, "Iyy + Izz >= Ixx"),
                             (izz, ixx, iyy, "Izz + Ixx >= Iyy")):
        if p + q < r - tol:
            _err(where, f"inertia {list(inertia)} breaks the triangle inequality {names} "
                        f"({p + q:g} < {r:g})")
    if mass == 0 and any(v != 0 for v in inertia):
        _err(where, "a massless body must have zero inertia")


def _as_setting(where, field, value):
    """A model's value that the simulator's setting of the same attribute (pumasim.settings:
    qmax is q_max, vmax dx_max, ...) accepts, else ModelError: a model file's q_max = 20
    loaded, and every Simulator of it then failed, naming a setting the user never set."""
    from .settings import SETTINGS, validate
    s = next((s for s in SETTINGS.values() if s.attr == field and s.shape != "switch"), None)
    if s is not None:
        try:
            validate(s.name, value, 1 if s.shape == "joint" else None)
        except (ValueError, TypeError) as e:
            _err(where, f"{e} (the simulator's setting of it: a model's value must be one "
                        f"the setting accepts)")


def _known(where, table, accepted):
    """Refuse a table's keys outside ``accepted`` (a typo would be silently ignored)."""
    unknown = sorted(unknown_keys(table, sorted(accepted)))
    if unknown:
        hint = "; ".join(f"{k!r}: did you mean {m!r}?" for k, m in unknown if m)
        _err(where, f"unknown field(s) {[k for k, _ in unknown]}" +
             (f" ({hint})" if hint else "") + f"; accepted: {sorted(accepted)}")


_TOP_KEYS = ("name", "gravity", "base", "link", "end_effector", "limits", "variants", "modes",
             "convention",       # (read before: here for the nearest-name hint)
             "L")                # (the shipped rrr.toml's link lengths, and users' copies of
#                                   it: a note of the file's, ignored)
_VARIANT_KEYS = ("active", "opspace", "position_axes", "angle_weights", "x_names", "ik")


def _parse_link(where, raw, *, end_effector=False):
    if not isinstance(raw, dict):
        _err(where, "must be a table")
    _known(where, raw, set(Link.__dataclass_fields__) | ({"tip"} if end_effector else set()))
    required = ("alpha", "a", "d", "theta", "mass", "com", "inertia")
    for key in required:
        if key not in raw:
            _err(where, f"missing field {key!r}")
    kw = {k: _num(f"{where}.{k}", raw[k]) for k in ("alpha", "a", "d", "theta")}
    for k in ("alpha", "theta"):            # (alpha = 90 loaded: degrees given as radians)
        if abs(kw[k]) > 2 * math.pi + 1e-9:
            _err(f"{where}.{k}", f"must be an angle in [-2 pi, 2 pi] rad, got {kw[k]:g} "
                                 f"(degrees? {kw[k]:g} deg is {math.radians(kw[k]):.6g} rad)")
    kw["mass"] = _num(f"{where}.mass", raw["mass"], nonneg=end_effector, positive=not end_effector)
    kw["com"] = _vec(f"{where}.com", raw["com"], 3)
    kw["inertia"] = _vec(f"{where}.inertia", raw["inertia"], 3)
    _check_inertia(f"{where}.inertia", kw["inertia"], kw["mass"])
    for k in ("motor_inertia", "viscous", "coulomb", "static"):
        if k in raw:
            kw[k] = _num(f"{where}.{k}", raw[k], nonneg=True)
    for k in ("tau_max", "dq_max", "ddq_max"):
        if k in raw:
            kw[k] = _num(f"{where}.{k}", raw[k], positive=True)
    for k in ("q_min", "q_max"):
        if k in raw:
            kw[k] = _num(f"{where}.{k}", raw[k])
    if not end_effector:
        for k, v in kw.items():
            _as_setting(f"{where}.{k}", k, v)
    link = Link(**kw)
    if not end_effector and not link.q_min < link.q_max:
        _err(where, f"q_min = {link.q_min} must be < q_max = {link.q_max}")
    if link.static < link.coulomb:
        _err(f"{where}.static", f"static Coulomb friction {link.static} must be >= the dynamic "
                                f"one ({link.coulomb})")
    tip = _vec(f"{where}.tip", raw.get("tip", [0, 0, 0]), 3) if end_effector else None
    return link, tip


def _parse(data: dict, source: str) -> ChainSpec:
    data = _convention(data, source)
    _known(source, data, _TOP_KEYS)
    name = data.get("name")
    if not isinstance(name, str) or not name or not name.isprintable():
        _err(source, f"field 'name' must be a non-empty line of text, got {name!r}")
    grav = _vec(f"{source}: gravity", data.get("gravity"), 3)
    base = data.get("base", np.eye(4).tolist())
    b = np.asarray(base, dtype=float)
    if b.shape != (4, 4):
        _err(f"{source}: base", f"must be a 4x4 matrix, got shape {b.shape}")
    R = b[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or abs(np.linalg.det(R) - 1) > 1e-9 \
            or not np.allclose(b[3], [0, 0, 0, 1]):
        _err(f"{source}: base", "must be a rigid transform (orthonormal rotation, det +1, "
                                "last row 0 0 0 1)")
    raw_links = data.get("link")
    if not isinstance(raw_links, list) or not raw_links:
        _err(source, "needs at least one [[link]] table")
    links = tuple(_parse_link(f"{source}: link {i + 1}", r)[0] for i, r in enumerate(raw_links))
    ee, tip = _parse_link(f"{source}: end_effector", data.get("end_effector", {
        "alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 0, "com": [0, 0, 0],
        "inertia": [0, 0, 0]}), end_effector=True)
    limits = {"dx_max": 0.5, "ddx_max": 1.0, "w_max": 1.0, "sbound": 0.01}
    _known(f"{source}: limits", data.get("limits", {}), limits)
    for k, v in data.get("limits", {}).items():
        limits[k] = _num(f"{source}: limits.{k}", v, positive=True)
        _as_setting(f"{source}: limits.{k}", k, limits[k])
    key = "variants"
    if "modes" in data:                   # the old name of [variants.NAME]
        if "variants" in data:
            _err(source, "has both [modes.*] and [variants.*] tables; [modes.NAME] is the old "
                         "name of [variants.NAME]: keep only [variants.*]")
        warnings.warn(f"{source}: [modes.NAME] tables are now called [variants.NAME] (a "
                      f"'mode' is a control mode); rename them in the file", DeprecationWarning,
                      stacklevel=4)
        key = "modes"
    variants = {}
    raw_variants = data.get(key) or {name: {"active": list(range(1, len(links) + 1)),
                                            "opspace": "position_quaternion",
                                            "position_axes": ["x", "y", "z"]}}
    if not isinstance(raw_variants, dict):
        _err(f"{source}: {key}", f"must be tables [{key}.NAME], got {raw_variants!r}")
    for mname, m in raw_variants.items():
        where = f"{source}: {key}.{mname}"
        if not isinstance(m, dict):
            _err(where, f"must be a table, got {m!r}")
        _known(where, m, _VARIANT_KEYS)
        act = m.get("active")
        if (not isinstance(act, list) or not act or
                any(not isinstance(j, int) or not 1 <= j <= len(links) for j in act) or
                sorted(set(act)) != act):
            _err(where + ".active", f"must be an increasing list of joint numbers in "
                                    f"1..{len(links)}, got {act!r}")
        op = m.get("opspace")
        if op not in _OPSPACE:
            _err(where + ".opspace", f"must be one of {list(_OPSPACE)}, got {op!r}")
        axes = m.get("position_axes", [])
        if not isinstance(axes, list) or any(not isinstance(a, str) or a not in _AXES
                                             for a in axes) or len(set(axes)) != len(axes):
            _err(where + ".position_axes", f"must be distinct names among x, y, z, got {axes!r}")
        if len(axes) not in OPSPACES[op]["axes"]:
            *most, last = map(str, OPSPACES[op]["axes"])
            counts = f"{', '.join(most)} or {last}" if most else last
            _err(where + ".position_axes", f"{op} needs {counts} position axes (among x, y, "
                                           f"z), got {axes!r}")
        w = m.get("angle_weights")
        if has_angle(op):
            w = _vec(where + ".angle_weights", w, len(act))
        elif w is not None:
            _err(where + ".angle_weights", f"{op} has no angle in x: remove angle_weights (or "
                                           f"use an opspace with alpha: planar, angle, "
                                           f"position_angle)")
        xn = m.get("x_names")
        if xn is not None and (not isinstance(xn, list) or len(xn) != _x_size(op, axes) or
                               any(not isinstance(s, str) or not s or not s.isprintable() or
                                   set(s) & set(",;") for s in xn) or
                               len(set(xn)) != len(xn)):
            _err(where + ".x_names", f"must be {_x_size(op, axes)} distinct names (one per "
                                     f"coordinate of x; printable, without ',' or ';', which "
                                     f"separate them in a recording), got {xn!r}")
        ik = m.get("ik", _default_ik(op, len(act), len(axes)))
        if ik == "none":                    # (the way to say: no analytic IK)
            ik = None
        elif ik is not None and (not isinstance(ik, str) or ik not in IK_KINDS):
            _err(where + ".ik", f"must be one of {list(IK_KINDS) + ['none']}, got {ik!r}")
        if ik is not None and IK_KINDS[ik] != (op, len(act), len(axes)):
            _err(where + ".ik", f"{ik!r} solves {ik_fit_text(*IK_KINDS[ik])}; this one is "
                                f"{ik_fit_text(op, len(act), len(axes))}")
        variants[mname] = {"active": tuple(act), "opspace": op, "position_axes": tuple(axes),
                           "angle_weights": None if w is None else tuple(w),
                           "x_names": default_x_names(op, axes) if xn is None else tuple(xn),
                           "ik": ik}
    return ChainSpec(name=name, links=links, end_effector=ee, tip=tip, gravity=grav,
                     base=tuple(map(tuple, b.tolist())), limits=limits, variants=variants,
                     source=source)


def load_chain(path_or_name) -> ChainSpec:
    """Read and validate a model file (a path, or the name of a shipped model file)."""
    p = Path(path_or_name)
    if p.suffix == ".toml" and p.exists():
        text, source = p.read_text(), str(p)
    else:
        res = resources.files("pumasim.data") / f"{path_or_name}.toml"
        if not res.is_file():
            raise ModelError(f"no model file {path_or_name!r}")
        text, source = res.read_text(), f"{path_or_name}.toml"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ModelError(f"{source}: not valid TOML: {e}") from None
    return _parse(data, source)


def _shipped_files():
    return sorted(r.name[:-5] for r in resources.files("pumasim.data").iterdir()
                  if r.name.endswith(".toml"))


def available_models() -> dict:
    """Names accepted by :func:`pumasim.robot`, mapped to their model file."""
    out = {}
    for f in _shipped_files():
        if f.startswith("gains"):
            continue
        for m in load_chain(f).variants:
            out[m] = f
    return out


def read_prm(path) -> dict:
    """Read the original simulator's .prm parameter file into plain rows (for comparison)."""
    lines = [ln.split() for ln in Path(path).read_text().splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    grav = [float(v) for v in lines[1]]
    links, extra = [], {}
    for row in lines[2:]:
        ident = int(row[0])
        vals = [float(v) for v in row[2:]]
        if ident in (888, 999):
            extra[ident] = vals
        else:
            links.append(vals)
    return {"gravity": grav, "links": links, "force_sensor": extra.get(888),
            "end_effector": extra.get(999)}


# --------------------------------------------------------------------------------------------
# Compiled (reduced) model

def _rigid_inertia(mass, com, inertia):
    return float(mass), np.asarray(com, float), np.diag(np.asarray(inertia, float))


def _merge(bodies):
    """Lump rigid bodies given as (mass, com, I_com 3x3), all in one frame."""
    m = sum(b[0] for b in bodies)
    if m == 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    c = sum(b[0] * b[1] for b in bodies) / m
    I = np.zeros((3, 3))
    for mb, cb, Ib in bodies:
        r = cb - c
        I += Ib + mb * (r @ r * np.eye(3) - np.outer(r, r))
    return m, c, I


def _move(T, body):
    """Express a rigid body (mass, com, I_com) given in frame F in the frame where T maps F."""
    m, c, I = body
    R = T[:3, :3]
    return m, R @ c + T[:3, 3], R @ I @ R.T


@dataclass(frozen=True, eq=False)
class Model:
    """One variant of a robot: the chain of its moving joints, ready for the kernels.

    Attributes are plain NumPy arrays (read-only). ``placement[j]`` is the constant transform
    from moving joint j-1's frame (after its rotation; the world for j = 0) to joint j's frame
    before its rotation, so that ``T_0j = T_0(j-1) @ placement[j] @ Rz(q_j)``.
    """
    name: str
    chain: ChainSpec
    active: tuple
    placement: np.ndarray       # (n, 4, 4)
    tool: np.ndarray            # (4, 4) last moving frame -> tip frame E
    mass: np.ndarray            # (n,)
    com: np.ndarray             # (n, 3) in the joint frame
    inertia: np.ndarray         # (n, 3, 3) about the COM, joint frame axes
    armature: np.ndarray        # (n,) motor inertia
    viscous: np.ndarray
    coulomb: np.ndarray
    static: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    tau_max: np.ndarray
    dq_max: np.ndarray
    ddq_max: np.ndarray
    gravity: np.ndarray         # (3,) in the base (world) frame
    opspace: str
    position_axes: tuple
    selection: np.ndarray       # (k, 3): rows of the position part of x
    angle_weights: np.ndarray   # (n,) or empty
    frame_names: tuple
    frame_parent: np.ndarray    # (K,) moving joint index each DH frame rides on, -1 = world
    frame_offset: np.ndarray    # (K, 4, 4) constant transform from that joint's frame
    limits: dict = field(default_factory=dict)
    x_names: tuple = ()         # (m,) names of x's coordinates (the variant's x_names)
    ik: str = None              # the analytic IK (one of IK_KINDS), None: none

    @property
    def dof(self):
        return len(self.active)

    @property
    def m(self):
        """Number of operational-space coordinates (length of x)."""
        return _x_size(self.opspace, self.position_axes)

    @property
    def m_task(self):
        """Rows of the task Jacobian used by the controllers (quaternion -> angular velocity)."""
        return self.m - 1 if self.opspace == "position_quaternion" else self.m

    @classmethod
    def from_dh(cls, links, **kw):
        """A robot from a DH table in Python (see :func:`pumasim.model.from_dh`)."""
        return from_dh(links, **kw)

    @classmethod
    def from_file(cls, path, variant=None, *, mode=None):
        """One variant of a ``.toml`` or ``.prm`` model file (see :func:`load_model`)."""
        return load_model(path, variant, mode=mode)


def _old_variant_kw(variant, mode, where):
    """``mode=`` is the old name of ``variant=`` (a "mode" is a control mode)."""
    if mode is None:
        return variant
    warnings.warn(f"{where}(mode=...) is now {where}(variant=...)", DeprecationWarning,
                  stacklevel=3)
    if variant is not None and variant != mode:
        raise ModelError(f"{where}: give variant= only (mode= is its old name)")
    return mode


def compile_variant(chain: ChainSpec, variant: str) -> Model:
    """The :class:`Model` of one variant of ``chain`` (its moving joints only)."""
    if variant not in chain.variants:
        raise ModelError(f"{chain.source}: no variant {variant!r}; variants: "
                         f"{sorted(chain.variants)}")
    spec = chain.variants[variant]
    active = spec["active"]
    n = len(active)
    M = np.asarray(chain.base, float)        # constant transform from the last moving frame
    parent = -1
    placements, bodies = [], [[] for _ in range(n)]
    fnames, fparent, foffset = ["0"], [-1], [M.copy()]
    for k, L in enumerate(chain.links, start=1):
        C = dh_transform(L.alpha, L.a, L.d, L.theta)
        if k in active:
            placements.append(M @ C)
            parent += 1
            M = np.eye(4)
        else:
            M = M @ C
        body = _rigid_inertia(L.mass, L.com, L.inertia)
        if parent >= 0:
            bodies[parent].append(_move(M, body))
        fnames.append(str(k))
        fparent.append(parent)
        foffset.append(M.copy())
    ee = chain.end_effector
    M = M @ dh_transform(ee.alpha, ee.a, ee.d, ee.theta)
    if ee.mass > 0:
        bodies[parent].append(_move(M, _rigid_inertia(ee.mass, ee.com, ee.inertia)))
    tip = np.eye(4)
    tip[:3, 3] = chain.tip
    if any(chain.tip):
        fnames.append("ee")
        fparent.append(parent)
        foffset.append(M.copy())
    M = M @ tip
    fnames.append("E")
    fparent.append(parent)
    foffset.append(M.copy())
    merged = [_merge(b) for b in bodies]
    for j, (m, _, _) in enumerate(merged):
        if m <= 0:
            raise ModelError(f"{chain.source}: variant {variant}: moving body {j + 1} has no mass")

    def arr(attr):
        return np.array([getattr(chain.links[k - 1], attr) for k in active], float)

    axes = spec["position_axes"]
    sel = np.zeros((len(axes), 3))
    for i, a in enumerate(axes):
        sel[i, _AXES[a]] = 1.0
    w = np.array(spec["angle_weights"] if spec["angle_weights"] is not None else [], float)
    fields = dict(
        name=variant, chain=chain, active=active, placement=np.array(placements), tool=M,
        mass=np.array([b[0] for b in merged]), com=np.array([b[1] for b in merged]),
        inertia=np.array([b[2] for b in merged]), armature=arr("motor_inertia"),
        viscous=arr("viscous"), coulomb=arr("coulomb"), static=arr("static"),
        q_min=arr("q_min"), q_max=arr("q_max"), tau_max=arr("tau_max"), dq_max=arr("dq_max"),
        ddq_max=arr("ddq_max"), gravity=np.array(chain.gravity, float), opspace=spec["opspace"],
        position_axes=axes, selection=sel, angle_weights=w, frame_names=tuple(fnames),
        frame_parent=np.array(fparent, np.int64), frame_offset=np.array(foffset),
        limits=dict(chain.limits), x_names=spec["x_names"], ik=spec["ik"])
    for key, v in fields.items():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    return Model(**fields)


def compile_mode(chain: ChainSpec, mode: str) -> Model:
    """Deprecated name of :func:`compile_variant`."""
    warnings.warn("compile_mode is now compile_variant", DeprecationWarning, stacklevel=2)
    return compile_variant(chain, mode)


# --------------------------------------------------------------------------------------------
# A user's own robot: standard-DH tables, .prm files, Python tables

_CONVENTIONS = ("modified", "standard")


def _standard_to_modified(data: dict, source: str) -> dict:
    """A standard-DH (Denavit-Hartenberg) table rewritten as the modified (Craig) one.

    Standard link i is ``Rz(theta_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, its frame at the
    link's far end. Tx and Rx commute, so the chain regroups into modified rows
    (0, 0, d_1, theta_1), (alpha_{i-1}, a_{i-1}, d_i, theta_i) and an end-effector row
    (alpha_n, a_n, 0, 0). Standard frame i is modified frame i times Tx(a_i) Rx(alpha_i):
    each link's COM and inertia move by that transform (the inertia stays diagonal when
    alpha_i is a multiple of pi/2 or Iyy = Izz; otherwise the link must be given in modified
    DH). In standard DH the end effector is a body fixed to the last link's frame: only its
    mass, com, inertia and tip, no DH row."""
    raw = data.get("link")
    if not isinstance(raw, list) or not raw:
        _err(source, "needs at least one [[link]] table")
    rows = []
    for i, r in enumerate(raw, start=1):
        where = f"{source}: link {i}"
        if not isinstance(r, dict):
            _err(where, "must be a table")
        for k in ("alpha", "a", "d", "theta"):
            if k not in r:
                _err(where, f"missing field {k!r}")
        rows.append({k: _num(f"{where}.{k}", r[k]) for k in ("alpha", "a", "d", "theta")})
    links = []
    for i, r in enumerate(raw):
        new = dict(r)
        prev = rows[i - 1] if i else {"alpha": 0.0, "a": 0.0}
        new.update(alpha=prev["alpha"], a=prev["a"], d=rows[i]["d"], theta=rows[i]["theta"])
        al, a = rows[i]["alpha"], rows[i]["a"]
        ca, sa = math.cos(al), math.sin(al)
        where = f"{source}: link {i + 1}"
        if "com" in r:
            c = _vec(f"{where}.com", r["com"], 3)
            new["com"] = [a + c[0], ca * c[1] - sa * c[2], sa * c[1] + ca * c[2]]
        if "inertia" in r:
            ixx, iyy, izz = _vec(f"{where}.inertia", r["inertia"], 3)
            k = al / (math.pi / 2)
            if abs(k - round(k)) < 1e-9:
                new["inertia"] = [ixx, izz, iyy] if round(k) % 2 else [ixx, iyy, izz]
            elif abs(iyy - izz) <= 1e-12 * max(1.0, iyy):
                new["inertia"] = [ixx, iyy, izz]
            else:
                _err(f"{where}.inertia", f"standard DH with alpha = {al} (not a multiple of "
                                         f"pi/2) makes this inertia non-diagonal in the "
                                         f"joint's frame; give this robot in modified DH")
        links.append(new)
    ee = dict(data.get("end_effector") or {"mass": 0, "com": [0, 0, 0], "inertia": [0, 0, 0]})
    for k in ("alpha", "a", "d", "theta"):
        if ee.get(k, 0) != 0:
            _err(f"{source}: end_effector.{k}", "in standard DH the end effector is fixed to "
                                                "the last link's frame: give its mass, com, "
                                                "inertia and tip only")
    ee.update(alpha=rows[-1]["alpha"], a=rows[-1]["a"], d=0.0, theta=0.0)
    ee.setdefault("mass", 0)
    ee.setdefault("com", [0, 0, 0])
    ee.setdefault("inertia", [0, 0, 0])
    out = {k: v for k, v in data.items() if k not in ("link", "end_effector", "convention")}
    out.update(link=links, end_effector=ee)
    return out


def _convention(data: dict, source: str) -> dict:
    conv = data.get("convention", "modified")
    if conv not in _CONVENTIONS:
        _err(f"{source}: convention", f"must be one of {list(_CONVENTIONS)}, got {conv!r}")
    if conv == "standard":
        return _standard_to_modified(data, source)
    return {k: v for k, v in data.items() if k != "convention"}


def _physical_inertia(inertia, first_link):
    """The smallest change that makes a .prm inertia obey the triangle inequality (the
    corrections of the shipped puma560.toml): the first link, which only ever turns about its
    own z axis, gets Ixx = Iyy = Izz / 2 (exact: they never enter its dynamics); any other
    link raises the first component on the short side by the deficit."""
    ixx, iyy, izz = inertia
    if first_link and ixx + iyy < izz:
        return (izz / 2, izz / 2, izz)
    I = [ixx, iyy, izz]
    for p, q, r in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        if I[p] + I[q] < I[r]:
            I[p] = I[r] - I[q]
    return tuple(I)


def chain_from_prm(path) -> ChainSpec:
    """A model from a ``.prm`` parameter file of the original simulator.

    Rows as in the original (id, type, alpha, a, d, theta, mass, com(3), I(3), motor inertia,
    viscous, dynamic and static Coulomb friction, q_min, q_max; id 999 the end effector with
    its tip offset). Inertias that break the triangle inequality are corrected as in the
    shipped Puma (see :func:`_physical_inertia`), each change named in a ``UserWarning``. A
    .prm has no torque, speed or acceleration limits: tau_max is unlimited, dq_max 1 rad/s
    and ddq_max 2 rad/s^2 (pumasim's defaults), also said in the warning. Variants: the full arm
    (position + quaternion, named after the file) and, for a 6-link arm, the original's robot
    types puma1, puma3, puma4 (the shipped Puma's variants)."""
    p = Path(path)
    source = str(p)
    try:
        prm = read_prm(p)
    except FileNotFoundError:
        raise ModelError(f"no .prm file {source!r}") from None
    except (ValueError, IndexError) as e:
        raise ModelError(f"{source}: not a .prm file of the original's format ({e})") from None
    names = ("alpha", "a", "d", "theta", "mass", "com", "inertia", "motor_inertia",
             "viscous", "coulomb", "static", "q_min", "q_max")
    links, notes = [], []
    for i, v in enumerate(prm["links"], start=1):
        if len(v) != 17:
            _err(f"{source}: link {i}", f"needs 17 values after id and type (alpha a d theta "
                                        f"mass com(3) I(3) Imotor viscous dynC staticC qmin "
                                        f"qmax), got {len(v)}")
        vals = v[:5] + [v[5:8], v[8:11]] + v[11:]
        row = dict(zip(names, vals))
        fixed = _physical_inertia(tuple(row["inertia"]), i == 1)
        if fixed != tuple(row["inertia"]):
            notes.append(f"link {i} inertia {tuple(row['inertia'])} -> {fixed} (the triangle "
                         f"inequality every rigid body obeys" +
                         ("; link 1 only turns about its z axis, so this is exact)"
                          if i == 1 else "; the smallest change)"))
            row["inertia"] = list(fixed)
        links.append(row)
    ee_v = prm["end_effector"]
    ee = {"alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 0, "com": [0, 0, 0],
          "inertia": [0, 0, 0]}
    if ee_v is not None:
        if len(ee_v) != 14:
            _err(f"{source}: end effector (999)", f"needs 14 values after id and type (alpha a "
                                                  f"d theta mass com(3) I(3) offset(3)), got "
                                                  f"{len(ee_v)}")
        ee = dict(zip(("alpha", "a", "d", "theta", "mass"), ee_v[:5]),
                  com=ee_v[5:8], inertia=ee_v[8:11], tip=ee_v[11:14])
    notes.append("no torque, speed or acceleration limits in a .prm: tau_max unlimited, "
                 "dq_max = 1 rad/s, ddq_max = 2 rad/s^2")
    stem = p.stem
    variants = {stem: {"active": list(range(1, len(links) + 1)), "opspace": "position_quaternion",
                       "position_axes": ["x", "y", "z"]}}
    if len(links) == 6:
        variants.update({
            "puma1": {"active": [2], "opspace": "angle", "angle_weights": [1.0]},
            "puma3": {"active": [2, 3, 5], "opspace": "planar", "position_axes": ["x", "z"],
                      "angle_weights": [1.0, 1.0, 1.0], "x_names": ["x", "y", "alpha"]},
            "puma4": {"active": [1, 2, 3, 5], "opspace": "position_angle",
                      "position_axes": ["x", "y", "z"], "angle_weights": [0.0, 1.0, 1.0, 1.0]}})
    data = {"name": stem, "gravity": prm["gravity"], "link": links, "end_effector": ee,
            "variants": variants}
    chain = _parse(data, source)
    warnings.warn(f"{source}: " + "; ".join(notes), UserWarning, stacklevel=4)
    return chain


def _link_table(link):
    if isinstance(link, Link):
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in link.__dict__.items() if v != math.inf}
    if isinstance(link, dict):
        return dict(link)
    raise ModelError(f"a link must be a dict of [[link]] fields or a Link, got {link!r}")


def load_model(path_or_name, variant=None, *, mode=None) -> "Model":
    """One variant (default: the file's first) of a model file: a shipped name, a ``.toml``
    (modified or standard DH) or a ``.prm`` of the original simulator. (``mode=`` is the
    deprecated old name of ``variant=``.)"""
    variant = _old_variant_kw(variant, mode, "load_model")
    chain = chain_from_prm(path_or_name) if str(path_or_name).endswith(".prm") else \
        load_chain(path_or_name)
    return compile_variant(chain, next(iter(chain.variants)) if variant is None else variant)


def from_dh(links, *, convention="modified", name="custom", end_effector=None,
            gravity=(0.0, 0.0, -9.81), base=None, limits=None, variants=None, opspace=None,
            position_axes=None, angle_weights=None, variant=None, modes=None,
            mode=None) -> "Model":
    """A robot from a DH table in Python: ``links`` a list of dicts with the fields of a
    model file's ``[[link]]`` table (alpha, a, d, theta, mass, com, inertia, and optionally
    motor_inertia, viscous, coulomb, static, q_min, q_max, tau_max, dq_max, ddq_max), or
    :class:`Link` objects; ``convention`` "modified" (Craig) or "standard". Without
    ``variants``, one variant named ``name`` moves every joint, with op-space coordinates ``opspace`` (default
    position + quaternion; "position" takes 1 to 3 ``position_axes``, "planar" two and
    ``angle_weights``: see :data:`OPSPACES`).
    Validated as a model file: an invalid row raises ModelError naming the link and field.

    >>> arm = from_dh([{"alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 1.0,
    ...                 "com": [0.25, 0, 0], "inertia": [0, 0.005, 0.005]},
    ...                {"alpha": 0, "a": 0.5, "d": 0, "theta": 0, "mass": 1.0,
    ...                 "com": [0.25, 0, 0], "inertia": [0, 0.005, 0.005]}],
    ...               end_effector={"alpha": 0, "a": 0.5, "d": 0, "theta": 0, "mass": 0,
    ...                             "com": [0, 0, 0], "inertia": [0, 0, 0]},
    ...               name="two_link", opspace="position", position_axes=["x", "y"],
    ...               gravity=(0, -9.81, 0))
    >>> arm.dof, arm.m, arm.ik
    (2, 2, 'planar2')
    """
    variant = _old_variant_kw(variant, mode, "from_dh")
    if modes is not None:                 # the old name of variants=
        warnings.warn("from_dh(modes=...) is now from_dh(variants=...)", DeprecationWarning,
                      stacklevel=2)
        if variants is not None:
            raise ModelError("from_dh: give variants= only (modes= is its old name)")
        variants = modes
    if not isinstance(links, (list, tuple)) or not links:
        raise ModelError("from_dh: links must be a non-empty list of link tables")
    data = {"name": name, "convention": convention, "gravity": list(gravity),
            "link": [_link_table(lk) for lk in links]}
    if end_effector is not None:
        data["end_effector"] = _link_table(end_effector)
    if base is not None:
        data["base"] = np.asarray(base, float).tolist()
    if limits is not None:
        data["limits"] = dict(limits)
    if variants is None and opspace is not None:
        m = {"active": list(range(1, len(links) + 1)), "opspace": opspace}
        if position_axes is not None:       # (anything but a sequence: refused by _parse)
            m["position_axes"] = [str(a) if isinstance(a, np.str_) else a for a in
                                  position_axes] if isinstance(
                position_axes, (list, tuple, np.ndarray)) else position_axes
        elif opspace == "position_quaternion":
            m["position_axes"] = ["x", "y", "z"]
        if angle_weights is not None:
            m["angle_weights"] = list(angle_weights) if isinstance(
                angle_weights, (list, tuple, np.ndarray)) else angle_weights
        variants = {name: m}
    if variants is not None:
        data["variants"] = variants
    chain = _parse(data, "from_dh")
    return compile_variant(chain, next(iter(chain.variants)) if variant is None else variant)
