"""``pumasim view``: the arm in 3D in the browser, with the original's controls beside it.

Built on viser (a bundled three.js client with GUI widgets and live plots; no WebGL of our
own). The server listens on 127.0.0.1 unless another host is asked for, and only its user can
drive it (see :class:`AccessGuard` and docs/saving-and-access.md): the printed URL carries a
per-launch token, and every page request and WebSocket connection must present it (in the
URL or the cookie the page sets) and, for a WebSocket, an ``Origin`` equal to the page's own;
anything else is refused (HTTP 403) before any message is processed, and logged. A drawing thread
updates the scene at ``fps`` (40 by default) from :meth:`LiveSim.snapshot` while the servo
thread runs at its own rate; every browser that connects (or reconnects) sees the same scene.

What is drawn (world frame, z up, metres): the arm as its DH skeleton (links along a_{i-1}
and d_i, joints as spheres, the tool tip), the DH frames on demand, the actual (orange) and
desired (blue) tip traces, the course circle of proj2/proj3, the line of mode 'line',
obstacles and the floor plane. Controls: mode picker with its goal (degrees for angles),
Start, FLOAT, gains of the picked mode, joint sliders (teach pendant: moving one sends the arm
there in jgoto), friction / torque-limit switches, sim speed, record start/stop, and live plots
of q, tau and the tracking error. "Drag the tip" attaches the original's spring contact force
springk (dest - tip) to a handle you move with the mouse.
"""
from __future__ import annotations

import hashlib
import hmac
import ipaddress
import logging
import math
import os
import secrets
import socket
import sys
import threading
import time
import webbrowser
from collections import deque
from http.cookies import SimpleCookie
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np

from .live import LiveSim
from .recording import _fmt
from .robot import InputError
from .sim import MODE_HELP, MODES, NO_GOAL, X_GOAL, goal_angles, goal_from_user

__all__ = ["Viewer", "AccessGuard", "main"]

log = logging.getLogger("pumasim.view")

LINK_COLOR = (235, 130, 30)
JOINT_COLOR = (60, 60, 70)
TRACE_COLOR = (235, 130, 30)
DESIRED_COLOR = (40, 110, 230)
FLOOR_Z = -0.67            # the floor, below the shoulder (the Puma's pedestal height)
PLOT_COLORS = ("#e8821e", "#2a6ee6", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "5", "10", "max")


def skeleton(frames):
    """DH skeleton of the arm: points origin_{i-1} -> origin_{i-1} + a_{i-1} x_{i-1} ->
    origin_i for consecutive frames (..., K, 4, 4) -> line segments (S, 2, 3)."""
    F = np.asarray(frames)
    segs = []
    for i in range(1, F.shape[-3]):
        p0, p1 = F[..., i - 1, :3, 3], F[..., i, :3, 3]
        x0 = F[..., i - 1, :3, 0]
        a = float(np.dot(p1 - p0, x0))            # the part of the offset along x_{i-1}
        mid = p0 + a * x0
        for u, v in ((p0, mid), (mid, p1)):
            if np.linalg.norm(v - u) > 1e-9:
                segs.append((u, v))
    return np.array(segs, float).reshape(-1, 2, 3)


def _quat_wxyz(R):
    """Rotation matrices (..., 3, 3) -> unit quaternions (w, x, y, z)."""
    from ._kernels import _quat
    R = np.ascontiguousarray(np.asarray(R, float).reshape(-1, 3, 3))
    return np.array([_quat(R, i) for i in range(R.shape[0])]).reshape(-1, 4)


# -- access -------------------------------------------------------------------------------------
def is_loopback(host):
    """True for names and addresses of this machine only (localhost, 127.0.0.0/8, ::1)."""
    h = str(host).strip().strip("[]").lower()
    if h == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def _split_host(hostport):
    """'name:port' / '[v6]:port' / 'name' -> name (lower case, no brackets)."""
    h = hostport.strip().lower()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def interfaces():
    """(name, IPv4 address) of this machine's network interfaces, best effort (Linux reads
    them with an ioctl; elsewhere the host name's addresses)."""
    out = []
    try:
        import fcntl
        import struct
        for _, name in socket.if_nameindex():
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                try:
                    raw = fcntl.ioctl(s.fileno(), 0x8915,      # SIOCGIFADDR
                                      struct.pack("256s", name[:15].encode()))
                    out.append((name, socket.inet_ntoa(raw[20:24])))
                except OSError:
                    out.append((name, None))
    except (ImportError, OSError, AttributeError):
        pass
    if not any(a for _, a in out):
        try:
            addrs = {ai[4][0] for ai in socket.getaddrinfo(socket.gethostname(), None)}
            out += [(socket.gethostname(), a) for a in sorted(addrs)]
        except OSError:
            pass
    return out


class AccessGuard:
    """The check in front of viser's request handler (viser has no hook of its own).

    viser serves its page and its WebSocket through websockets' ``serve(process_request=...)``;
    :meth:`wrap` returns a ``process_request`` that runs before viser's and refuses (HTTP 403,
    logged, kept in ``refused``) every request that does not carry ``token``:

    - a page request must carry it as ``?token=...`` (the printed URL) or in the cookie that
      the first such request sets (HttpOnly, SameSite=Strict, named after the token's hash so
      views on several ports do not clash);
    - a WebSocket upgrade must carry it (cookie, ``?token=`` or ``Authorization: token ...``)
      and an ``Origin`` equal to the page's own (``http://`` + its ``Host``), so no other web
      page open in the user's browser can drive the arm;
    - when served on loopback, the ``Host`` must name this machine (no DNS rebinding).

    A refused WebSocket never reaches viser: the handshake ends with the 403 response.
    """

    def __init__(self, host="127.0.0.1", token=None):
        self.token = token or secrets.token_urlsafe(32)
        self.loopback = is_loopback(host)
        self.cookie_name = "pumasim_" + hashlib.sha256(self.token.encode()).hexdigest()[:12]
        self.refused = deque(maxlen=200)         # (time, peer, path, reason)
        self.accepted = 0
        self.installed = False

    def _token_ok(self, value):
        return isinstance(value, str) and hmac.compare_digest(value.encode(), self.token.encode())

    def _presented(self, request):
        """Tokens the request carries: query, cookie, Authorization header."""
        found = []
        q = parse_qs(urlsplit(request.path).query)
        found += q.get("token", [])
        for raw in request.headers.get_all("Cookie"):
            c = SimpleCookie()
            try:
                c.load(raw)
            except Exception:                    # a malformed cookie header: no token from it
                continue
            if self.cookie_name in c:
                found.append(c[self.cookie_name].value)
        auth = request.headers.get("Authorization", "")
        if auth.lower().startswith("token "):
            found.append(auth[6:].strip())
        return found

    def check(self, request):
        """None if the request may pass, else the reason it is refused."""
        hosts = request.headers.get_all("Host")
        if len(hosts) != 1:
            return "Host header missing or repeated"
        host = hosts[0]
        if self.loopback and not is_loopback(_split_host(host)):
            return f"Host {host!r} is not this machine"
        if not any(self._token_ok(t) for t in self._presented(request)):
            return "missing or wrong token"
        if any(u.lower() == "websocket" for u in request.headers.get_all("Upgrade")):
            origins = request.headers.get_all("Origin")
            if len(origins) > 1:
                return "several Origin headers"
            origin = origins[0] if origins else None
            if origin is None:
                return "WebSocket without an Origin"
            if origin.rstrip("/").lower() != f"http://{host}".lower():
                return f"WebSocket from Origin {origin!r}, not the page's own (http://{host})"
        return None

    def refuse(self, connection, request, reason):
        from websockets.datastructures import Headers
        from websockets.http11 import Response
        try:
            peer = connection.remote_address[0]
        except Exception:
            peer = "?"
        path = urlsplit(request.path).path
        self.refused.append((time.time(), peer, path, reason))
        log.warning("pumasim view: refused %s %s from %s: %s",
                    "WebSocket" if request.headers.get("Upgrade") else "request", path, peer,
                    reason)
        body = (b"403 Forbidden: open the pumasim view with the URL it printed at start "
                b"(it carries the access token).\n")
        return Response(403, "Forbidden", Headers({"Content-Type": "text/plain; charset=utf-8",
                                                   "Content-Length": str(len(body))}), body)

    def wrap(self, inner):
        """viser's ``process_request`` behind the check."""
        self.installed = True

        def process_request(connection, request):
            try:
                why = self.check(request)
            except Exception as e:               # anything odd in the request: refuse
                why = f"unreadable request ({type(e).__name__})"
            if why is not None:
                return self.refuse(connection, request, why)
            self.accepted += 1
            resp = inner(connection, request)
            if resp is not None and resp.status_code == 200 and \
                    self._token_ok(parse_qs(urlsplit(request.path).query).get("token", [""])[0]):
                resp.headers["Set-Cookie"] = (f"{self.cookie_name}={self.token}; Path=/; "
                                              f"HttpOnly; SameSite=Strict")
            return resp
        return process_request


_serve_lock = threading.Lock()


def guarded_viser_server(guard, host, port):
    """A ``viser.ViserServer`` whose request handler sits behind ``guard``. viser calls
    websockets' ``serve`` in its own thread while its constructor waits; for that window
    ``serve`` is replaced by one that wraps viser's handler. If the wrapping did not happen
    (a viser that serves differently) the server is stopped and an error raised: no view
    without the check."""
    import viser
    import websockets.asyncio.server as wss
    orig = wss.serve

    def serve(handler, *args, process_request=None, **kw):
        if process_request is not None and \
                getattr(process_request, "__name__", "") == "viser_http_server":
            process_request = guard.wrap(process_request)
        return orig(handler, *args, process_request=process_request, **kw)

    import io
    import rich
    from rich.console import Console
    with _serve_lock:
        wss.serve = serve
        console, rich._console = rich._console, Console(file=io.StringIO())  # viser's URL box
        try:                                         # (without the token) is not for users
            server = viser.ViserServer(host=host, port=port, verbose=False)
        finally:
            wss.serve = orig
            rich._console = console
    if not guard.installed:
        server.stop()
        raise RuntimeError("could not put the access check in front of viser's request "
                           "handler (a viser version that serves differently?); refusing to "
                           "serve the view without it")
    return server


def check_address(host, port):
    """A host and port to serve on, checked before viser tries (it would retry forever)."""
    if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or \
            not 0 <= int(port) <= 65535:
        raise InputError(f"port must be an integer in 0..65535, got {port!r}")
    if not isinstance(host, str) or not host.strip():
        raise InputError(f"host must be an interface name or address, got {host!r}")
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as e:
        raise InputError(f"cannot serve on host {host!r}: {e}") from None
    fam, _, _, _, addr = infos[0]
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        try:
            s.bind((addr[0], 0))
        except OSError as e:
            raise InputError(f"cannot serve on host {host!r}: {e.strerror or e}") from None
    return host, int(port)


class Viewer:
    """Serve a :class:`LiveSim` in the browser. ``url`` is where to open it (it carries the
    per-launch ``token``); ``warning`` is set when serving beyond this machine. File names
    typed in the page stay inside ``workdir`` (default: the current folder)."""

    def __init__(self, live: LiveSim, port=8080, host="127.0.0.1", open_browser=True, fps=40.0,
                 token=None, workdir=None):
        import viser
        self._viser = viser
        host, port = check_address(host, port)
        self.live = live
        self.fps = float(fps)
        self.workdir = Path.cwd() if workdir is None else Path(workdir)
        self.guard = AccessGuard(host, token)
        self.token = self.guard.token
        self.server = guarded_viser_server(self.guard, host, port)
        self.port = self.server.get_port()
        cam = self.server.initial_camera
        cam.position, cam.look_at = (1.25, -1.45, 0.85), (0.3, 0.15, 0.15)
        wildcard = host in ("0.0.0.0", "", "::")
        shown = "127.0.0.1" if wildcard else f"[{host}]" if ":" in host else host
        self.url = f"http://{shown}:{self.port}/?token={self.token}"
        self.warning = None
        if not is_loopback(host):
            if wildcard:
                where = [f"{n} {a}" for n, a in interfaces() if a] or ["every interface"]
                urls = [f"http://{a}:{self.port}/?token={self.token}"
                        for n, a in interfaces() if a and not is_loopback(a)]
            else:
                where, urls = [host], [self.url]
            self.warning = ("warning: the view is reachable from other machines on "
                            f"{', '.join(where)} (port {self.port}); anyone with the URL and "
                            "its token can drive the arm" +
                            (f"; from elsewhere: {' '.join(urls)}" if urls else ""))
        self.frames_drawn = 0
        self.messages = []
        self._robot_name = None
        self._pendant_touched = -math.inf
        self._last_mode = live.sim.mode
        self._stop = threading.Event()
        live.listeners.append(self._on_message)
        self._build_gui()
        self._build_scene()
        self._thread = threading.Thread(target=self._draw_loop, name="pumasim-view", daemon=True)
        self._thread.start()
        if open_browser:
            webbrowser.open(self.url)

    # -- messages ---------------------------------------------------------------------------
    def _on_message(self, msg):
        first = msg.strip().splitlines()[0] if msg.strip() else msg
        self.messages = (self.messages + [first])[-5:]
        self.g_msg.content = "\n\n".join(f"`{m}`" for m in self.messages)
        for client in self.server.get_clients().values():
            client.add_notification("pumasim", first, color="red", auto_close_seconds=8.0)

    # -- GUI --------------------------------------------------------------------------------
    def _build_gui(self):
        gui, live = self.server.gui, self.live
        sim = live.sim
        self.g_status = gui.add_markdown("")
        with gui.add_folder("Control"):
            self.g_mode = gui.add_dropdown("mode", list(sim.modes), initial_value="njgoto")
            self.g_law = gui.add_markdown("")
            self.g_goal = gui.add_text("goal", "0 0 0", hint="goal values: degrees for "
                                       "angles, metres for positions")
            self.g_start = gui.add_button("Start")
            self.g_float = gui.add_button("FLOAT", color="red")
            self.g_kp = gui.add_text("kp", "")
            self.g_kv = gui.add_text("kv", "")
            self.g_setgains = gui.add_button("Set gains")
        self._pendant_folder = gui.add_folder("Teach pendant (deg, jgoto)")
        self.g_joints = []
        with gui.add_folder("Settings"):
            self.g_friction = gui.add_checkbox("friction", sim.friction)
            self.g_tlim = gui.add_checkbox("torque limits", sim.torque_limits)
            self.g_frames = gui.add_checkbox("show frames", False)
            self.g_speed = gui.add_dropdown("sim speed", SPEEDS, initial_value=self._speed_str())
            self.g_drag = gui.add_checkbox("drag the tip (spring)", False)
            self.g_springk = gui.add_number("springk (N/m)", live.springk, min=0.0, step=10.0)
        with gui.add_folder("Record"):
            self.g_file = gui.add_text("file", "run.csv")
            self.g_record = gui.add_button("Record start")
        self._plots_folder = gui.add_folder("Plots")
        self._plots = {key: (None, title) for key, title in
                       (("q", "q (deg)"), ("tau", "tau (N m)"), ("err", "tip error (m)"))}
        self.g_msg = gui.add_markdown("")

        self.g_start.on_click(lambda e: self._guard(self._start))
        self.g_float.on_click(lambda e: self._guard(lambda: self._set_mode("float", [])))
        self.g_mode.on_update(lambda e: self._guard(self._mode_picked))
        self.g_setgains.on_click(lambda e: self._guard(self._set_gains))
        self.g_friction.on_update(lambda e: setattr(live.sim, "friction", self.g_friction.value))
        self.g_tlim.on_update(lambda e: setattr(live.sim, "torque_limits", self.g_tlim.value))
        self.g_speed.on_update(lambda e: self._guard(lambda: live.set_speed(self.g_speed.value)))
        self.g_drag.on_update(lambda e: self._guard(self._drag_toggled))
        self.g_springk.on_update(lambda e: setattr(live, "springk", float(self.g_springk.value)))
        self.g_record.on_click(lambda e: self._guard(lambda: self._record(e.client)))
        self._mode_picked()

    def _speed_str(self):
        s = self.live.speed
        return "max" if math.isinf(s) else min(SPEEDS[:-1], key=lambda v: abs(float(v) - s))

    def _guard(self, fn):
        """Run a GUI action; a wrong input is shown, never raised into viser's thread."""
        try:
            fn()
        except (InputError, ValueError) as e:
            self._on_message(f"error: {e}")

    def _set_mode(self, name, values):
        live = self.live
        with live.lock:
            goal = goal_from_user(live.sim.robot, name, values, deg=True)
            live.sim.set_mode(name, *goal)

    def _start(self):
        text = self.g_goal.value.replace(",", " ").split()
        try:
            vals = [float(v) for v in text]
        except ValueError:
            raise InputError(f"goal {self.g_goal.value!r} must be numbers") from None
        self._set_mode(self.g_mode.value, vals)

    def _mode_picked(self):
        """Show the picked mode's law, gains and a goal to start from (the current state)."""
        live = self.live
        name = self.g_mode.value
        self.g_law.content = f"*{MODE_HELP.get(name, 'a user control law')}*"
        with live.lock:
            sim = live.sim
            if name in sim.gains:
                kp, kv = sim.gains[name]
                self.g_kp.value = " ".join(f"{v:g}" for v in kp)
                self.g_kv.value = " ".join(f"{v:g}" for v in kv)
            cur = sim.x if name in X_GOAL else sim.q
            mask = goal_angles(sim.robot, name)
            shown = [] if name in NO_GOAL or name not in MODES else \
                np.where(mask, np.degrees(cur), cur)
        self.g_goal.value = " ".join(f"{v:.4g}" for v in shown)

    def _set_gains(self):
        live = self.live
        name = self.g_mode.value
        with live.lock:
            kp0, kv0 = live.sim.gains[name]
            vals = []
            for label, text, old in (("kp", self.g_kp.value, kp0), ("kv", self.g_kv.value, kv0)):
                try:
                    v = np.array([float(s) for s in text.replace(",", " ").split()])
                except ValueError:
                    raise InputError(f"{label} {text!r} must be numbers") from None
                if v.size not in (1, old.size) or np.any(v < 0):
                    raise InputError(f"{label} of {name} takes 1 or {old.size} values >= 0, "
                                     f"got {text!r}")
                vals.append(np.broadcast_to(v, old.shape).astype(float).copy())
            live.sim.gains[name] = tuple(vals)

    def _drag_toggled(self):
        if self.g_drag.value:
            tip = self.live.snapshot()["fk"][:3, 3]
            self.h_drag.position = tip
            self.h_drag.visible = True
        else:
            self.h_drag.visible = False
            self.live.drag(None)

    def record_path(self, text):
        """The file a name typed in the page means: relative, inside ``workdir`` (no '..',
        no absolute path, no symlink out), with a recording extension."""
        name = str(text).strip()
        if not name:
            raise InputError("the Record file name is empty")
        if "\x00" in name or len(name) > 255:
            raise InputError("the Record file name must be a plain name of up to 255 "
                             "characters")
        p = Path(name)
        if p.is_absolute() or p.drive or ".." in p.parts or name.startswith("~"):
            raise InputError(f"the Record file must be inside the working folder "
                             f"{self.workdir}: a relative name without '..', got {name!r}")
        _fmt(p)
        full = self.workdir / p
        root = self.workdir.resolve()
        try:
            full.resolve().relative_to(root)
        except ValueError:
            raise InputError(f"the Record file {name!r} leads outside the working folder "
                             f"{self.workdir}") from None
        if full.is_dir():
            raise InputError(f"{name!r} is a folder")
        return full

    def _record(self, client=None, overwrite=False):
        live = self.live
        if live.gathering:
            res = live.gather_stop()
            self.g_record.label = "Record start"
            if res is not None:
                self._on_message(f"saved {res[1]} ticks to {res[0]}")
            return
        path = self.record_path(self.g_file.value)
        if path.exists() and not overwrite:
            if client is None:
                raise InputError(f"{self.g_file.value!r} exists; not overwritten")
            self._ask_overwrite(client, path)
            return
        live.gather_start(path)
        self.g_record.label = "Record stop"

    def _ask_overwrite(self, client, path):
        """The page asks before a recording replaces an existing file."""
        with client.gui.add_modal(f"{path.name} exists") as modal:
            client.gui.add_markdown(f"Replace `{path.name}` with the new recording?")
            yes = client.gui.add_button("Overwrite", color="red")
            no = client.gui.add_button("Cancel")

        def answer(ok):
            modal.close()
            if ok and self.g_file.value.strip() and self.record_path(self.g_file.value) == path:
                self._record(overwrite=True)
        yes.on_click(lambda e: self._guard(lambda: answer(True)))
        no.on_click(lambda e: self._guard(lambda: answer(False)))

    def _build_pendant(self):
        for h in self.g_joints:
            h.remove()
        r = self.live.robot
        q = self.live.snapshot()["q"]
        self.g_joints = []
        with self._pendant_folder:
            for j in range(r.dof):
                lo, hi = np.round(np.degrees(r.q_min[j]), 1), np.round(np.degrees(r.q_max[j]), 1)
                s = self.server.gui.add_slider(f"q{j + 1}", float(lo), float(hi), 0.5,
                                               float(np.clip(np.degrees(q[j]), lo, hi)))
                s.on_update(self._pendant_moved)
                self.g_joints.append(s)

    def _pendant_moved(self, event):
        if event.client is None:            # set by us, not by a user
            return
        self._pendant_touched = time.monotonic()
        self._guard(lambda: self._set_mode("jgoto", [s.value for s in self.g_joints]))

    def _sync_pendant(self, snap):
        """Sliders follow the arm, except for 2 s after a user moved one."""
        if self.frames_drawn % 10 or time.monotonic() - self._pendant_touched < 2.0:
            return
        for s, v in zip(self.g_joints, np.degrees(snap["q"])):
            v = float(np.clip(round(v, 1), s.min, s.max))
            if abs(s.value - v) > 0.05:
                s.value = v

    # -- scene ------------------------------------------------------------------------------
    def _build_scene(self):
        sc = self.server.scene
        live = self.live
        snap = live.snapshot()
        self._robot_name = snap["robot"]
        r = live.robot
        sc.set_up_direction("+z")
        sc.add_grid("/floor", width=2.0, height=2.0, cell_size=0.1, section_size=0.5,
                    position=(0.0, 0.0, FLOOR_Z))
        sc.add_line_segments("/arm/pedestal", np.array([[[0.0, 0.0, FLOOR_Z], [0.0, 0.0, 0.0]]]),
                             JOINT_COLOR, thickness=0.08)
        F = r.frames(snap["q"])
        self.h_links = sc.add_line_segments("/arm/links", skeleton(F), LINK_COLOR,
                                            thickness=0.035)
        self.h_joints = [sc.add_icosphere(f"/arm/joint{j}", radius=0.035, color=JOINT_COLOR)
                         for j in range(r.dof + 1)]
        self.h_frames = sc.add_batched_axes("/arm/frames", _quat_wxyz(F[:, :3, :3]),
                                            F[:, :3, 3], axes_length=0.08, axes_radius=0.004,
                                            visible=False)
        self.h_trace = sc.add_line_segments("/trace/actual", np.zeros((1, 2, 3)), TRACE_COLOR,
                                            thickness=0.004)
        self.h_trace_d = sc.add_line_segments("/trace/desired", np.zeros((1, 2, 3)),
                                              DESIRED_COLOR, thickness=0.004)
        self.h_drag = sc.add_transform_controls("/drag", scale=0.15, disable_rotations=True,
                                                visible=False)
        self.h_drag.on_update(lambda h: self._dragged())
        self._scene_extras(snap)
        self._build_pendant()

    def _dragged(self):
        if self.g_drag.value:
            self.live.drag(np.asarray(self.h_drag.position, float))

    def _scene_extras(self, snap):
        """The circle of the course (planar arms), line, obstacles: redrawn when changed."""
        sc = self.server.scene
        live = self.live
        r = live.robot
        if r.model.opspace == "planar":
            from .sim import CIRCLE
            phi = np.linspace(0, 2 * np.pi, 121)
            xs = np.asarray(CIRCLE["centre"]) + CIRCLE["radius"] * np.c_[np.cos(phi),
                                                                         np.sin(phi)]
            pts = live.world_point(np.broadcast_to(snap["fk"][:3, 3], (len(xs), 3)), xs)
            sc.add_line_segments("/scene/circle", np.stack([pts[:-1], pts[1:]], 1),
                                 (150, 150, 150), thickness=0.003)
        self._extras_key = None         # (a robot switch resets the whole scene first)
        self._extra_names = []

    def _update_extras(self):
        sim = self.live.sim
        key = (tuple((tuple(np.round(c, 6)), rad) for c, rad in sim.obstacles),
               None if sim.line is None else tuple(np.r_[sim.line[0], sim.line[1]]))
        if key == self._extras_key:
            return
        self._extras_key = key
        sc = self.server.scene
        for name in getattr(self, "_extra_names", []):
            sc.remove_by_name(name)
        self._extra_names = []
        for i, (c, rad) in enumerate(sim.obstacles):
            name = f"/scene/obstacle{i}"
            sc.add_icosphere(name, radius=rad, color=(200, 40, 40), opacity=0.6,
                             position=tuple(c))
            self._extra_names.append(name)
        if sim.line is not None:
            p, d = np.asarray(sim.line[0]), np.asarray(sim.line[1], float)
            d = d / np.linalg.norm(d)
            sc.add_line_segments("/scene/line", np.array([[p - d, p + d]]), (40, 160, 40),
                                 thickness=0.004)
            self._extra_names.append("/scene/line")

    def _draw(self):
        live = self.live
        snap = live.snapshot()
        if snap["robot"] != self._robot_name:       # robot switched: rebuild the arm
            self.server.scene.reset()
            self._build_scene()
            self.g_mode.options = list(live.sim.modes)
            snap = live.snapshot()
        r = live.robot
        F = r.frames(snap["q"])
        self.h_links.points = skeleton(F)
        J = snap["frames"]
        for j, h in enumerate(self.h_joints):
            h.position = tuple(J[j, :3, 3])
        if self.g_frames.value:
            self.h_frames.batched_positions = F[:, :3, 3]
            self.h_frames.batched_wxyzs = _quat_wxyz(F[:, :3, :3])
        self.h_frames.visible = self.g_frames.value
        for h, tr in ((self.h_trace, snap["trace"]), (self.h_trace_d, snap["trace_d"])):
            if len(tr) >= 2:
                h.points = np.stack([tr[:-1], tr[1:]], 1)
        if not self.g_drag.value:
            self.h_drag.position = tuple(snap["fk"][:3, 3])
        self._update_extras()
        self._sync_pendant(snap)
        if snap["mode"] != self._last_mode:         # the picker follows mode changes made
            self._last_mode = snap["mode"]          # elsewhere (shell, a failing law)
            if self.g_mode.value != snap["mode"] and snap["mode"] in self.g_mode.options:
                self.g_mode.value = snap["mode"]
        self._update_status(snap)
        self.frames_drawn += 1

    def _update_status(self, snap):
        r = self.live.robot
        if self.frames_drawn % 3:               # text at ~13 Hz is plenty; frames stay cheap
            return
        self.g_status.content = (
            f"**{snap['robot']}** &nbsp; t = {snap['t']:.2f} s &nbsp; mode **{snap['mode']}**"
            + (f" &nbsp; recording to `{snap['gathering']}`" if snap["gathering"] else "")
            + "  \nq = " + ", ".join(f"{v:.1f}" for v in np.degrees(snap["q"])) + " deg")
        if self.frames_drawn % 6:
            return
        h = snap["hist"]
        if len(h["t"]) < 2:
            return
        t = h["t"]
        uplot = self._viser.uplot
        for key, (handle, title) in list(self._plots.items()):
            if key == "err":
                cols, labels = [h["err"]], ["|e| (m)"]
            else:
                v = h[key] if key == "tau" else np.degrees(h[key])
                cols, labels = [v[:, j] for j in range(r.dof)], \
                    [f"{key}{j + 1}" for j in range(r.dof)]
            data = (t, *cols)
            if handle is None or len(handle.data) != len(data):
                if handle is not None:
                    handle.remove()
                series = (uplot.Series(label="t (s)"),) + tuple(
                    uplot.Series(label=lab, stroke=PLOT_COLORS[j % 6], width=1.5)
                    for j, lab in enumerate(labels))
                with self._plots_folder:
                    handle = self.server.gui.add_uplot(
                        data=data, series=series, title=title, aspect=2.0,
                        scales={"x": uplot.Scale(time=False, auto=True)})
                self._plots[key] = handle, title
            else:
                handle.data = data

    def _draw_loop(self):
        period = 1.0 / self.fps
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                with self.server.atomic():       # one consistent picture per frame
                    self._draw()
            except Exception as e:                 # a drawing glitch must not stop the view
                self._on_message(f"view error: {type(e).__name__}: {e}")
                time.sleep(0.5)
            time.sleep(max(0.0, period - (time.perf_counter() - t0)))

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.stop()


def main(a):
    """Entry point of ``pumasim view``: the view and a running simulation, until Ctrl-C."""
    try:
        live = LiveSim(a.robot, speed=a.speed)
    except (InputError, ValueError) as e:
        print(f"pumasim view: error: {e}", file=sys.stderr)
        return 2
    live.listeners.append(lambda msg: print(msg, flush=True))
    try:
        viewer = Viewer(live, port=a.port, host=a.host, open_browser=not a.no_browser)
    except (InputError, ValueError) as e:
        print(f"pumasim view: error: {e}", file=sys.stderr)
        return 2
    log_refusals()
    if viewer.warning:
        print(viewer.warning, file=sys.stderr, flush=True)
    print(f"pumasim view on {viewer.url} (Ctrl-C to stop)", flush=True)
    live.start()
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        res = live.stop()
        if res:
            print(f"gathered {res[1]} ticks to {res[0]}")
        viewer.close()
    return 0


def log_refusals():
    """Refused connections are printed (stderr) in ``pumasim view`` and ``shell --view``."""
    if not log.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(h)
        log.setLevel(logging.INFO)
        log.propagate = False


__all__ += ["skeleton"]
