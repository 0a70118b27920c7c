"""Figures (matplotlib, Agg backend unless a window is asked for; never blocking).

Every figure has a title, labelled axes with units, and can be rebuilt from a recording file.
"""
from __future__ import annotations

import numpy as np

__all__ = ["figure", "plot_recording", "draw_arm", "save", "WHAT"]

WHAT = ("q", "dq", "tau", "x", "error", "xy")


def _plt():
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover
            pass
    import matplotlib.pyplot as plt
    return plt


def figure(nrows=1, ncols=1, title=None, size=(8, 4.5), **kw):
    plt = _plt()
    fig, ax = plt.subplots(nrows, ncols, figsize=size, squeeze=False, **kw)
    if title:
        fig.suptitle(title)
    return fig, ax


def save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _names(rec):
    return list(rec.x_names) if rec.x_names else [f"x{i + 1}" for i in range(rec.m)]


def _xunit(name):
    return "rad" if name in ("alpha", "qw", "qx", "qy", "qz") else "m"


def plot_recording(rec, what="q,tau,x,error,xy", out=None, title=None, t0=None):
    """Figure of a recording: comma-separated panels among q, dq, tau, x, error, xy."""
    parts = [w.strip() for w in what.split(",") if w.strip()] if isinstance(what, str) else \
        list(what)
    bad = [w for w in parts if w not in WHAT]
    if bad or not parts:
        raise ValueError(f"--what takes a comma-separated list of {', '.join(WHAT)}; "
                         f"got {what!r}")
    t = rec.t - (rec.t[0] if t0 is None else t0)
    fig, axes = figure(len(parts), 1, title=title or f"{rec.robot} recording",
                       size=(9, 2.6 * len(parts)))
    xn = _names(rec)
    for ax, w in zip(axes[:, 0], parts):
        if w in ("q", "dq", "tau"):
            data = getattr(rec, w)
            unit = {"q": "rad", "dq": "rad/s", "tau": "N m"}[w]
            for j in range(rec.n):
                line, = ax.plot(t, data[:, j], label=f"{w}{j + 1}")
                if w == "q" and np.any(np.isfinite(rec.qd[:, j])):
                    ax.plot(t, rec.qd[:, j], "--", color=line.get_color(), lw=1,
                            label=f"qd{j + 1}")
            ax.set_ylabel(f"{w} ({unit})")
            ax.set_title({"q": "joint angles (dashed: setpoint qd)", "dq": "joint velocities",
                          "tau": "applied joint torques"}[w], fontsize=10)
        elif w == "x":
            for i, nm in enumerate(xn):
                line, = ax.plot(t, rec.x[:, i], label=nm)
                ax.plot(t, rec.xd[:, i], "--", color=line.get_color(), lw=1, label=f"{nm} desired")
            ax.set_ylabel("x (m, rad)")
            ax.set_title("operational-space coordinates (dashed: desired)", fontsize=10)
        elif w == "error":
            e = rec.x - rec.xd
            for i, nm in enumerate(xn):
                ax.plot(t, e[:, i] * (1000 if _xunit(nm) == "m" else 1),
                        label=f"{nm} ({'mm' if _xunit(nm) == 'm' else 'rad'})")
            ax.set_ylabel("x - xd (mm, rad)")
            ax.set_title("tracking error", fontsize=10)
        elif w == "xy":
            ax.plot(rec.xd[:, 0], rec.xd[:, 1], "--", color="gray", label="desired")
            ax.plot(rec.x[:, 0], rec.x[:, 1], label="actual")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(f"{xn[0]} (m)")
            ax.set_ylabel(f"{xn[1]} (m)")
            ax.set_title("tip path", fontsize=10)
            ax.legend(fontsize=8)
            continue
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="best")
    if out is not None:
        return save(fig, out)
    return fig


def draw_arm(ax, robot, q, color="C0", label=None, frames=False, plane=(0, 1)):
    """Draw a planar view of the arm: joint origins, links and (optionally) frame axes."""
    F = robot.frames(q)
    md = robot.model
    sel = md.selection if md.selection.shape[0] >= 2 else np.eye(3)[list(plane)]
    pts = np.array([[sel[0] @ T[:3, 3], sel[1] @ T[:3, 3]] for T in F])
    ax.plot(pts[:, 0], pts[:, 1], "-o", color=color, lw=3, ms=5, label=label)
    if frames:
        L = 0.06
        for nm, T in zip(robot.frame_names, F):
            o = np.array([sel[0] @ T[:3, 3], sel[1] @ T[:3, 3]])
            for k, c in ((0, "r"), (1, "g")):
                d = np.array([sel[0] @ T[:3, k], sel[1] @ T[:3, k]])
                if np.linalg.norm(d) > 1e-6:
                    ax.annotate("", o + L * d, o, arrowprops=dict(arrowstyle="->", color=c, lw=1))
            ax.text(o[0] + 0.01, o[1] - 0.03, nm, fontsize=8)
    return pts
