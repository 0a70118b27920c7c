"""Robot descriptions: modified-DH chains with inertial, friction and limit data.

A model file (TOML, shipped in ``pumasim/data``) describes the *full* chain of a robot and the
modes it can run in (which joints move, which operational-space coordinates are used). Loading
validates every field; :func:`compile_mode` turns one mode into a :class:`Model`: the chain of
the moving joints only, with frozen joints (rigid at 0) merged into the bodies before them. That
reduction is exact: a frozen joint with q = 0 is a constant transform.

Convention (Craig, modified DH): the transform from frame i-1 to frame i is
``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i + q_i) Tz(d_i)``.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["ModelError", "Link", "ChainSpec", "Model", "load_chain", "compile_mode",
           "available_models", "read_prm", "dh_transform"]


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
    modes: dict
    source: str = ""


_AXES = {"x": 0, "y": 1, "z": 2}
_OPSPACE = ("planar", "angle", "position_angle", "position_quaternion")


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


def _parse_link(where, raw, *, end_effector=False):
    if not isinstance(raw, dict):
        _err(where, "must be a table")
    known = set(Link.__dataclass_fields__) | ({"tip"} if end_effector else set())
    unknown = set(raw) - known
    if unknown:
        _err(where, f"unknown field(s) {sorted(unknown)}; accepted: {sorted(known)}")
    required = ("alpha", "a", "d", "theta", "mass", "com", "inertia")
    for key in required:
        if key not in raw:
            _err(where, f"missing field {key!r}")
    kw = {k: _num(f"{where}.{k}", raw[k]) for k in ("alpha", "a", "d", "theta")}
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
    link = Link(**kw)
    if not end_effector and not link.q_min < link.q_max:
        _err(where, f"q_min = {link.q_min} must be < q_max = {link.q_max}")
    if link.static < link.coulomb:
        _err(f"{where}.static", f"static Coulomb friction {link.static} must be >= the dynamic "
                                f"one ({link.coulomb})")
    tip = _vec(f"{where}.tip", raw.get("tip", [0, 0, 0]), 3) if end_effector else None
    return link, tip


def _parse(data: dict, source: str) -> ChainSpec:
    name = data.get("name")
    if not isinstance(name, str) or not name:
        _err(source, "field 'name' must be a non-empty string")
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
    for k, v in data.get("limits", {}).items():
        if k not in limits:
            _err(f"{source}: limits", f"unknown field {k!r}; accepted: {sorted(limits)}")
        limits[k] = _num(f"{source}: limits.{k}", v, positive=True)
    modes = {}
    raw_modes = data.get("modes") or {name: {"active": list(range(1, len(links) + 1)),
                                             "opspace": "position_quaternion"}}
    for mname, m in raw_modes.items():
        where = f"{source}: modes.{mname}"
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
        if any(a not in _AXES for a in axes) or len(set(axes)) != len(axes):
            _err(where + ".position_axes", f"must be distinct names among x, y, z, got {axes!r}")
        w = m.get("angle_weights")
        if op in ("planar", "angle", "position_angle"):
            w = _vec(where + ".angle_weights", w, len(act))
        if op == "planar" and len(axes) != 2:
            _err(where + ".position_axes", "a planar mode needs exactly two axes")
        if op == "position_quaternion" and len(axes) != 3:
            _err(where + ".position_axes", "position_quaternion needs the three axes")
        modes[mname] = {"active": tuple(act), "opspace": op, "position_axes": tuple(axes),
                        "angle_weights": None if w is None else tuple(w)}
    return ChainSpec(name=name, links=links, end_effector=ee, tip=tip, gravity=grav,
                     base=tuple(map(tuple, b.tolist())), limits=limits, modes=modes,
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
        for m in load_chain(f).modes:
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
    """One mode of a robot: the chain of its moving joints, ready for the kernels.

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

    @property
    def dof(self):
        return len(self.active)

    @property
    def m(self):
        """Number of operational-space coordinates (length of x)."""
        k = len(self.position_axes)
        return k + {"planar": 1, "angle": 1, "position_angle": 1, "position_quaternion": 4}[
            self.opspace]

    @property
    def m_task(self):
        """Rows of the task Jacobian used by the controllers (quaternion -> angular velocity)."""
        return self.m - 1 if self.opspace == "position_quaternion" else self.m


def compile_mode(chain: ChainSpec, mode: str) -> Model:
    if mode not in chain.modes:
        raise ModelError(f"{chain.source}: no mode {mode!r}; modes: {sorted(chain.modes)}")
    spec = chain.modes[mode]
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
            raise ModelError(f"{chain.source}: mode {mode}: moving body {j + 1} has no mass")

    def arr(attr):
        return np.array([getattr(chain.links[k - 1], attr) for k in active], float)

    axes = spec["position_axes"]
    sel = np.zeros((len(axes), 3))
    for i, a in enumerate(axes):
        sel[i, _AXES[a]] = 1.0
    w = np.array(spec["angle_weights"] if spec["angle_weights"] is not None else [], float)
    fields = dict(
        name=mode, chain=chain, active=active, placement=np.array(placements), tool=M,
        mass=np.array([b[0] for b in merged]), com=np.array([b[1] for b in merged]),
        inertia=np.array([b[2] for b in merged]), armature=arr("motor_inertia"),
        viscous=arr("viscous"), coulomb=arr("coulomb"), static=arr("static"),
        q_min=arr("q_min"), q_max=arr("q_max"), tau_max=arr("tau_max"), dq_max=arr("dq_max"),
        ddq_max=arr("ddq_max"), gravity=np.array(chain.gravity, float), opspace=spec["opspace"],
        position_axes=axes, selection=sel, angle_weights=w, frame_names=tuple(fnames),
        frame_parent=np.array(fparent, np.int64), frame_offset=np.array(foffset),
        limits=dict(chain.limits))
    for key, v in fields.items():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    return Model(**fields)
