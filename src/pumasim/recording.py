"""Recordings of simulation runs: arrays per tick, saved as CSV, NumPy .npz, MATLAB .mat or
the original simulator's tab-separated gather format, and loaded back from any of them.

Columns (one row per recorded tick): t, q (n), dq (n), tau (n) applied torque after limits,
qd (n) the joint setpoint actually used, x (m), dx (m), xd (m), mode.
The gather format (``.txt`` / ``.dat``) is the original's column order:
time, q, dq, qd, tau, x, dx, xd (22 columns for 3 joints), without mode.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Recording", "load_recording", "FORMATS"]

FORMATS = {".csv": "csv", ".npz": "npz", ".mat": "mat", ".txt": "gather", ".dat": "gather"}
_ARRAYS = ("t", "q", "dq", "tau", "qd", "x", "dx", "xd", "mode")


def _fmt(path):
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"unknown recording format {ext!r} of {str(path)!r}; accepted: "
                         f"{', '.join(FORMATS)}")
    return FORMATS[ext]


@dataclass
class Recording:
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    qd: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    xd: np.ndarray
    mode: np.ndarray
    robot: str = "puma3"
    mode_names: tuple = ()
    x_names: tuple = ()
    meta: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.t)

    @property
    def n(self):
        return self.q.shape[1]

    @property
    def m(self):
        return self.x.shape[1]

    @property
    def status(self):
        return self.meta.get("status", "ok")

    def __repr__(self):
        span = f"{self.t[0]:.3f}..{self.t[-1]:.3f} s" if len(self) else "empty"
        return f"<Recording {self.robot}: {len(self)} rows, {span}, status {self.status}>"

    @staticmethod
    def concatenate(recs):
        recs = [r for r in recs if r is not None and len(r)]
        if not recs:
            raise ValueError("nothing to concatenate")
        kw = {a: np.concatenate([getattr(r, a) for r in recs]) for a in _ARRAYS}
        meta = dict(recs[0].meta)
        meta.update(recs[-1].meta)
        return Recording(**kw, robot=recs[0].robot, mode_names=recs[0].mode_names,
                         x_names=recs[0].x_names, meta=meta)

    def slice(self, t0=-np.inf, t1=np.inf):
        sel = (self.t >= t0) & (self.t <= t1)
        return Recording(**{a: getattr(self, a)[sel] for a in _ARRAYS}, robot=self.robot,
                         mode_names=self.mode_names, x_names=self.x_names, meta=dict(self.meta))

    def mode_name(self, i):
        code = int(self.mode[i])
        return self.mode_names[code] if 0 <= code < len(self.mode_names) else str(code)

    # -- columns ----------------------------------------------------------------------------
    def columns(self):
        names, cols = ["t"], [self.t[:, None]]
        for a in ("q", "dq", "tau", "qd"):
            names += [f"{a}{i + 1}" for i in range(self.n)]
            cols.append(getattr(self, a))
        xn = list(self.x_names) or [f"x{i + 1}" for i in range(self.m)]
        for a, pre in (("x", ""), ("dx", "d"), ("xd", "")):
            names += [f"{pre}{nm}{'_d' if a == 'xd' else ''}" for nm in xn]
            cols.append(getattr(self, a))
        names.append("mode")
        cols.append(self.mode[:, None].astype(float))
        return names, np.hstack(cols)

    # -- saving -----------------------------------------------------------------------------
    def save(self, path):
        """Save by extension: .csv, .npz, .mat, or .txt/.dat (original gather format)."""
        path = Path(path)
        kind = _fmt(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"robot": self.robot, "mode_names": list(self.mode_names),
                "x_names": list(self.x_names), **{k: v for k, v in self.meta.items()
                                                   if isinstance(v, (str, int, float))}}
        if kind == "csv":
            names, data = self.columns()
            header = "# pumasim recording " + " ".join(f"{k}={v}" for k, v in meta.items()
                                                       if not isinstance(v, list))
            header += f" modes={','.join(self.mode_names)} xnames={','.join(self.x_names)}"
            with open(path, "w") as fh:
                fh.write(header + "\n" + ",".join(names) + "\n")
                np.savetxt(fh, data, delimiter=",", fmt="%.10g")
        elif kind == "npz":
            np.savez_compressed(path, **{a: getattr(self, a) for a in _ARRAYS},
                                meta=np.array(repr(meta)))
        elif kind == "mat":
            from scipy.io import savemat
            d = {a: getattr(self, a) for a in _ARRAYS}
            d["t"] = self.t[:, None]
            d["mode"] = self.mode[:, None]
            d["robot"] = self.robot
            d["mode_names"] = np.array(self.mode_names or [""], dtype=object)
            d["x_names"] = np.array(self.x_names or [""], dtype=object)
            savemat(path, d)
        else:
            data = np.hstack([self.t[:, None], self.q, self.dq, self.qd, self.tau, self.x,
                              self.dx, self.xd])
            with open(path, "w") as fh:
                for row in data:
                    fh.write("".join(f"{v:.6f}\t" for v in row) + "\n")
        return path


def _meta_from_header(line):
    meta = {}
    for tok in line.lstrip("#").split()[2:]:
        if "=" in tok:
            k, v = tok.split("=", 1)
            meta[k] = v
    return meta


def load_recording(path, robot=None) -> Recording:
    """Load a recording saved by :meth:`Recording.save` or written by the original simulator
    (gather text: give ``robot`` if it is not the 3-DOF puma3)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no recording at {str(path)!r}")
    kind = _fmt(path)
    if kind == "npz":
        z = np.load(path, allow_pickle=False)
        import ast
        meta = ast.literal_eval(str(z["meta"]))
        return Recording(**{a: z[a] for a in _ARRAYS}, robot=meta.pop("robot"),
                         mode_names=tuple(meta.pop("mode_names")),
                         x_names=tuple(meta.pop("x_names")), meta=meta)
    if kind == "mat":
        from scipy.io import loadmat
        d = loadmat(path, squeeze_me=False)
        def strings(a):
            out = []
            for s in np.asarray(a, dtype=object).ravel():
                while isinstance(s, np.ndarray):
                    s = s.ravel()[0] if s.size else ""
                if str(s).strip():
                    out.append(str(s).strip())
            return out
        names, xn = strings(d["mode_names"]), strings(d["x_names"])
        return Recording(t=d["t"].reshape(-1), q=d["q"], dq=d["dq"], tau=d["tau"], qd=d["qd"],
                         x=d["x"], dx=d["dx"], xd=d["xd"], mode=d["mode"].reshape(-1),
                         robot=str(d["robot"][0]), mode_names=tuple(names), x_names=tuple(xn))
    if kind == "csv":
        with open(path) as fh:
            first = fh.readline()
            header = fh.readline().strip().split(",")
        meta = _meta_from_header(first) if first.startswith("#") else {}
        data = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
        n = sum(1 for h in header if h.startswith("q") and h[1:].isdigit())
        m = (len(header) - 2 - 4 * n) // 3
        cols = np.split(data[:, 1:-1], np.cumsum([n, n, n, n, m, m])[:], axis=1)
        modes = tuple(s for s in meta.pop("modes", "").split(",") if s)
        xn = tuple(s for s in meta.pop("xnames", "").split(",") if s)
        return Recording(t=data[:, 0], q=cols[0], dq=cols[1], tau=cols[2], qd=cols[3],
                         x=cols[4], dx=cols[5], xd=cols[6], mode=data[:, -1].astype(int),
                         robot=meta.pop("robot", "puma3"), mode_names=modes, x_names=xn,
                         meta=meta)
    # original gather text
    data = np.loadtxt(path, ndmin=2)
    if robot is None:
        robot = {22: "puma3", 9: "puma1", 29: "puma4", 46: "puma560"}.get(data.shape[1])
        if robot is None:
            raise ValueError(f"{path}: {data.shape[1]} columns; pass robot= to read it")
    from .robot import robot as get_robot
    r = get_robot(robot)
    n, m = r.dof, r.m
    want = 1 + 4 * n + 3 * m
    if data.shape[1] != want:
        raise ValueError(f"{path}: {data.shape[1]} columns, but a {robot} gather file has "
                         f"1 + 4n + 3m = {want}")
    c = np.split(data[:, 1:], np.cumsum([n, n, n, n, m, m]), axis=1)
    return Recording(t=data[:, 0], q=c[0], dq=c[1], qd=c[2], tau=c[3], x=c[4], dx=c[5],
                     xd=c[6], mode=np.full(len(data), -1), robot=robot,
                     x_names=tuple(r.x_names), meta={"source": "gather"})
