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
obstacles and the floor plane. Controls: a robot picker (and, for the 6-DOF pose, its
orientation representation), the mode picker with its usage, law and goal field from the mode
table (no goal field for a mode without a goal; an empty one for proj1, whose goal is
optional: Start then goes to the circle's start), Start, FLOAT, gains of the picked mode, joint
sliders (teach pendant: moving one sends the arm there in jgoto), the Settings folder
generated from the settings table (every setting; Enter or Apply validates, a refused value
is named with the validator's message), record start/stop, live plots of q, tau and the
tracking error, and a status of t, mode, q, dq, tau, x and F. With "drag" on, a click on any
link grabs it at the point clicked and a handle appears there: moving the handle pulls that
point with the original's spring force springk (handle - point). In a notebook,
:func:`view` shows the live view inline.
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

from . import orientation as ori
from .live import LiveSim
from .model import available_models
from .modes import MODES
from .recording import format_of
from .robot import InputError
from .settings import SETTINGS, check_gains, rule_message
from .sim import CIRCLE, goal_angles, goal_from_user

__all__ = ["Viewer", "AccessGuard", "main", "view"]

log = logging.getLogger("pumasim.view")

LINK_COLOR = (235, 130, 30)
JOINT_COLOR = (60, 60, 70)
TRACE_COLOR = (235, 130, 30)
DESIRED_COLOR = (40, 110, 230)
FLOOR_Z = -0.67            # the floor, below the shoulder (the Puma's pedestal height)
PLOT_COLORS = ("#e8821e", "#2a6ee6", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def skeleton_bodies(robot):
    """The moving body (0 .. n - 1; -1 the base) that carries each segment of
    :func:`skeleton` (the segments from DH frame i - 1 to frame i are rigid with frame i - 1);
    the same shape logic as skeleton, from the frames at q = 0 and a generic q."""
    q = np.linspace(0.3, 0.9, robot.dof)           # no zero-length segment appears by chance
    F = robot.frames(q)
    par = np.asarray(robot.model.frame_parent)
    out = []
    for i in range(1, F.shape[-3]):
        p0, p1 = F[i - 1, :3, 3], F[i, :3, 3]
        x0 = F[i - 1, :3, 0]
        mid = p0 + float(np.dot(p1 - p0, x0)) * x0
        for u, v in ((p0, mid), (mid, p1)):
            if np.linalg.norm(v - u) > 1e-9:
                out.append(int(par[i - 1]))
    return np.array(out, int)


def nearest_on_segments(segs, origin, direction):
    """The point of segments (S, 2, 3) nearest the ray origin + s direction (s >= 0):
    (segment index, point (3,), distance to the ray)."""
    o = np.asarray(origin, float)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    best = (None, None, math.inf)
    for i, (a, b) in enumerate(np.asarray(segs, float)):
        u = b - a
        # minimise |a + t u - (o + s d)| over t in [0, 1], s >= 0 (a small 2x2 solve, clipped)
        for t in np.linspace(0.0, 1.0, 41):
            p = a + t * u
            s_ = max(0.0, float(np.dot(p - o, d)))
            dist = float(np.linalg.norm(p - (o + s_ * d)))
            if dist < best[2]:
                best = (i, p, dist)
    return best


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
    return ori.matrix_to_quaternion(R).reshape(-1, 4)


def _val_text(setting, value):
    """A setting's value as the page shows it (degrees for angles)."""
    if setting.shape == "switch":
        return bool(value)
    if setting.name == "speed" and math.isinf(value):
        return "max"
    a = np.degrees(value) if setting.angle else np.asarray(value)
    return " ".join(f"{v:.6g}" for v in np.ravel(a))


def _label(setting):
    unit = setting.unit.replace("rad", "deg") if setting.angle else setting.unit
    return f"{setting.name} ({unit})" if unit else setting.name


def _parse_setting(setting, text):
    """A value typed in the page -> what the validator takes (radians for angles)."""
    words = str(text).replace(",", " ").split()
    if setting.name == "speed" and len(words) == 1 and words[0].lower() in ("max", "inf"):
        return "max"
    try:
        vals = [float(w) for w in words]
    except ValueError:
        raise InputError(f"setting {setting.name}: {text!r} must be numbers "
                         f"({setting.range})") from None
    if setting.angle:
        vals = [math.radians(v) for v in vals]
    if setting.shape == "scalar":
        if len(vals) != 1:
            raise InputError(f"setting {setting.name} takes one value ({setting.range}), got "
                             f"{text!r}")
        return vals[0]
    return vals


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
      views on several ports do not clash), or come from the page opened with it (a Referer
      on this host whose query carries the token: the page embedded in a notebook, where
      the browser sends no cookie to a frame of another site);
    - a WebSocket upgrade must carry it (cookie, ``?token=`` or ``Authorization: token ...``;
      never the Referer) and an ``Origin`` equal to the page's own (``http://`` + its ``Host``), so no other web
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

    def _presented(self, request, referer=False):
        """Tokens the request carries: query, cookie, Authorization header (and, with
        ``referer``, the query of a Referer on this host)."""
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
        # a page's own files (scripts, styles) requested by the page opened with the token,
        # when its cookie is not sent (the page embedded in a notebook of another site): the
        # Referer is that page's URL on this very host (not a WebSocket: see check)
        hosts = request.headers.get_all("Host")
        for ref in (request.headers.get_all("Referer") if referer else ()):
            r = urlsplit(ref)
            if r.scheme == "http" and len(hosts) == 1 and r.netloc.lower() == hosts[0].lower():
                found += parse_qs(r.query).get("token", [])
        return found

    def check(self, request):
        """None if the request may pass, else the reason it is refused."""
        hosts = request.headers.get_all("Host")
        if len(hosts) != 1:
            return "Host header missing or repeated"
        host = hosts[0]
        if self.loopback and not is_loopback(_split_host(host)):
            return f"Host {host!r} is not this machine"
        upgrade = any(u.lower() == "websocket" for u in request.headers.get_all("Upgrade"))
        if not any(self._token_ok(t) for t in self._presented(request, referer=not upgrade)):
            return "missing or wrong token"
        if upgrade:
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


def status_text(live, snap):
    """The status line of the view: t, mode, q, dq, tau, x and F (the original's status)."""
    sim = live.sim
    xr = sim.op_robot
    mask = goal_angles(xr, "goto")
    k = len(sim.robot.model.position_axes)

    def row(v, digits=1):
        return ", ".join(f"{x:.{digits}f}" for x in v)
    x = ", ".join(f"{n} {np.degrees(v):.1f}°" if a else f"{n} {v:.3f}"
                  for n, v, a in zip(xr.x_names, snap["x"], mask))
    Fu = "N" if len(snap["F"]) == k else "N; N m"
    return (f"**{snap['robot']}** &nbsp; t = {snap['t']:.2f} s &nbsp; mode **{snap['mode']}**"
            + (f" &nbsp; recording to `{snap['gathering']}`" if snap["gathering"] else "")
            + f"  \nq = {row(np.degrees(snap['q']))} deg"
            + f"  \ndq = {row(np.degrees(snap['dq']))} deg/s"
            + f"  \ntau = {row(snap['tau'])} N m"
            + f"  \nx: {x} (m)"
            + f"  \nF = {row(snap['F'])} ({Fu})")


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
        self.height = 520                # of the notebook frame (show, _repr_html_)
        self._owns_live = False
        self.messages = []
        self.refusals = []               # settings refused in the page (the validator's words)
        self._robot_name = None
        self._pendant_touched = -math.inf
        self._last_mode = live.sim.mode
        self._stop = threading.Event()
        live.listeners.append(self._on_message)
        self._build_gui()
        self._build_scene()
        # a click anywhere in the scene (drag on) grabs the link point nearest its ray
        self.server.scene.on_click()(lambda e: self._guard(lambda: self._clicked(e)))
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
            robots = list(available_models())
            if sim.robot.name not in robots:
                robots.append(sim.robot.name)
            self.g_robot = gui.add_dropdown("robot", robots, initial_value=sim.robot.name)
            self.g_orient = gui.add_dropdown("orientation", ori.REPRESENTATIONS,
                                             initial_value=sim.orientation,
                                             visible=self._has_pose())
            self.g_mode = gui.add_dropdown("mode", list(sim.modes), initial_value=sim.mode
                                           if sim.mode in sim.modes else "njgoto")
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
        with gui.add_folder("View"):
            self.g_frames = gui.add_checkbox("show frames", False)
            self.g_drag = gui.add_checkbox("drag (click a link, move the handle)", False,
                                           hint="the original's mouse contact: the force "
                                           "springk (handle - grabbed point) at the point of "
                                           "the link you clicked (the tip until you click)")
        self.g_settings = {}
        self._settings_folder = None
        self._build_settings()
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
        self._guard(self._mode_picked)          # the picker starts on the running mode
        self.g_robot.on_update(lambda e: self._guard(lambda: self._robot_picked(e)))
        self.g_orient.on_update(lambda e: self._guard(lambda: self._robot_picked(e)))
        self.g_setgains.on_click(lambda e: self._guard(self._set_gains))
        self.g_drag.on_update(lambda e: self._guard(self._drag_toggled))
        self.g_record.on_click(lambda e: self._guard(lambda: self._record(e.client)))
        self._mode_picked()

    def _has_pose(self):
        return self.live.robot.model.opspace == "position_quaternion"

    # -- settings: one field per row of pumasim.settings.SETTINGS ---------------------------
    def _build_settings(self):
        """The Settings folder, generated from the settings table: a checkbox per switch, a
        text field per number (one value, or one per joint; degrees for angles). Enter or
        Apply validates the edited fields; a refused value is named in the messages and its
        field shows the setting's value again."""
        gui = self.server.gui
        if self._settings_folder is not None:
            self._settings_folder.remove()
        self.g_settings = {}
        self._settings_shown = {}
        live = self.live
        with gui.add_form("Settings", expand_by_default=False) as form:
            self._settings_folder = form
            for s, v in live.settings.rows():
                shown = _val_text(s, v)
                hint = f"{s.help} ({s.range if not s.angle else 'in degrees'})"
                if s.shape == "switch":
                    h = gui.add_checkbox(_label(s), shown, hint=hint)
                    h.on_update(lambda e, s=s: self._guard(lambda: self._switch(s, e)))
                else:
                    h = gui.add_text(_label(s), shown, hint=hint)
                self.g_settings[s.name] = h
                self._settings_shown[s.name] = shown
            apply = gui.add_button("Apply settings")
        apply.on_click(lambda e: form.submit())
        form.on_submit(lambda e: self._guard(self.apply_settings))

    def _switch(self, s, event):
        if event.client is None:                  # set by us (sync), not by a user
            return
        with self.live.lock:
            self.live.settings.set(s.name, bool(self.g_settings[s.name].value))
        self._settings_shown[s.name] = bool(self.g_settings[s.name].value)

    def apply_settings(self):
        """Validate and assign every edited setting field; a refused one is reported with the
        validator's message and shows the current value again."""
        live = self.live
        errors = []
        for name, h in self.g_settings.items():
            s = SETTINGS[name]
            if s.shape == "switch" or h.value == self._settings_shown.get(name):
                continue
            try:
                value = _parse_setting(s, h.value)
                with live.lock:
                    live.settings.set(name, value)
            except (InputError, ValueError, TypeError) as e:
                errors.append(rule_message(e))       # (the page shows angles in degrees)
            shown = _val_text(s, live.settings.get(name))
            self._settings_shown[name] = shown
            h.value = shown
        for msg in errors:
            self.refusals.append(msg)
            self._on_message(f"refused: {msg}")

    def _sync_settings(self):
        """Fields the user has not edited follow the settings (changed at the prompt too)."""
        if self.frames_drawn % 20:
            return
        live = self.live
        for s, v in live.settings.rows():
            h = self.g_settings.get(s.name)
            if h is None:
                continue
            shown = _val_text(s, v)
            if h.value == self._settings_shown.get(s.name) and shown != h.value:
                h.value = shown
                self._settings_shown[s.name] = shown

    def _speed_str(self):
        s = self.live.speed
        return "max" if math.isinf(s) else f"{s:g}"

    def _guard(self, fn):
        """Run a GUI action; a wrong input is shown, never raised into viser's thread."""
        try:
            fn()
        except (InputError, ValueError) as e:
            self._on_message(f"error: {e}")

    def _robot_picked(self, event):
        if event.client is None:                  # the view following a switch elsewhere
            return
        live = self.live
        name = self.g_robot.value
        live.set_robot(live.robot if name == live.robot.name else name, self.g_orient.value)

    def _set_mode(self, name, values):
        live = self.live
        with live.claim():          # (a law stuck in a loop is interrupted: the way out)
            goal = goal_from_user(live.sim.op_robot, name, values, deg=True)
            live.set_mode(name, *goal)

    def _start(self):
        name = self.g_mode.value
        m = MODES.get(name)
        text = self.g_goal.value.replace(",", " ").split() \
            if m is None or m.goal != "none" else []
        try:
            vals = [float(v) for v in text]
        except ValueError:
            raise InputError(f"goal {self.g_goal.value!r} must be numbers") from None
        self._set_mode(name, vals)

    def _mode_picked(self):
        """The picked mode's law and gains from the mode table, and its goal field: none for
        a mode without a goal, empty for one whose goal is optional (proj1: the circle's
        start), else the present state to start from."""
        live = self.live
        name = self.g_mode.value
        m = MODES.get(name)
        with live.lock:
            sim = live.sim
            xr = sim.op_robot
            if name in sim.gains:
                kp, kv = sim.gains[name]
                self.g_kp.value = " ".join(f"{v:g}" for v in kp)
                self.g_kv.value = " ".join(f"{v:g}" for v in kv)
            goal = "joint" if m is None else m.goal
            usage = name if m is None else m.usage(xr)
            cur = sim.x if goal == "op" else sim.q
            mask = goal_angles(xr, name)
            shown = np.where(mask, np.degrees(cur), cur) if len(mask) == len(cur) else cur
        law = "a user control law" if m is None else m.help
        self.g_law.content = f"`{usage}`  \n*{law}*"
        self.g_goal.visible = goal != "none"
        if goal == "op":
            names = [f"{n}{' (deg)' if a else ''}" for n, a in zip(xr.x_names, mask)]
            self.g_goal.hint = "goal: " + ", ".join(names) + " (m for positions)"
        elif goal == "optional":
            self.g_goal.hint = "goal (deg), optional: empty for the mode's own (proj1: the " \
                "course circle's start)"
        else:
            self.g_goal.hint = "goal: " + ", ".join(f"q{i + 1}" for i in range(len(cur))) + \
                " (deg)"
        self.g_goal.value = "" if goal in ("none", "optional") else \
            " ".join(f"{v:.4g}" for v in shown)

    def _set_gains(self):
        live = self.live
        name = self.g_mode.value
        with live.lock:
            kp0, kv0 = live.sim.gains[name]
            vals = []
            for label, text, old in (("kp", self.g_kp.value, kp0), ("kv", self.g_kv.value, kv0)):
                try:
                    v = [float(s) for s in text.replace(",", " ").split()]
                except ValueError:
                    raise InputError(f"{label} {text!r} must be numbers") from None
                vals.append(check_gains(label, v, old.size, name))
            live.sim.gains[name] = tuple(vals)

    # -- dragging: the original's mouse contact at any link ---------------------------------
    def _drag_toggled(self):
        if self.g_drag.value:
            tip = self.live.snapshot()["fk"][:3, 3]
            self.grab(tip, self.live.robot.dof)
        else:
            self.h_drag.visible = False
            self._grabbed = None
            self.live.drag(None)

    def grab(self, p_world, body):
        """Attach the spring to the point ``p_world`` of moving body ``body`` (n: the tip),
        with the handle there (no force until the handle moves)."""
        live = self.live
        point = live.grab(p_world, body)
        self._grabbed = (body, point)
        self.h_drag.position = tuple(np.asarray(p_world, float))
        self.h_drag.visible = True
        live.drag(np.asarray(p_world, float), body, point)

    def _clicked(self, event):
        """A click on the arm (drag on): grab the link point nearest the click's ray."""
        self.last_click = (event.ray_origin, event.ray_direction)
        if not self.g_drag.value:
            return
        self.grab_ray(event.ray_origin, event.ray_direction)

    def grab_ray(self, origin, direction):
        """Grab the arm where the ray (a click) passes nearest: (body, point in the body
        frame), or None when the ray misses the arm by more than 5 cm."""
        r = self.live.robot
        segs = skeleton(r.frames(self.live.snapshot()["q"]))
        bodies = self._seg_bodies
        i, p, dist = nearest_on_segments(segs, origin, direction)
        if i is None or dist > 0.05:
            return None
        body = int(bodies[i]) if i < len(bodies) else r.dof
        if body < 0:                       # the base does not move
            return None
        self.grab(p, body)
        return self._grabbed

    def drag_to(self, dest):
        """Move the spring's end (the handle) to ``dest`` (world, m)."""
        self.h_drag.position = tuple(np.asarray(dest, float))
        self._dragged()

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
        format_of(p)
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
        self._robot_name = (snap["robot"], live.sim.orientation, id(live.sim))
        r = live.robot
        sc.set_up_direction("+z")
        sc.add_grid("/floor", width=2.0, height=2.0, cell_size=0.1, section_size=0.5,
                    position=(0.0, 0.0, FLOOR_Z))
        sc.add_line_segments("/arm/pedestal", np.array([[[0.0, 0.0, FLOOR_Z], [0.0, 0.0, 0.0]]]),
                             JOINT_COLOR, thickness=0.08)
        F = r.frames(snap["q"])
        self.h_links = sc.add_line_segments("/arm/links", skeleton(F), LINK_COLOR,
                                            thickness=0.035)
        self._seg_bodies = skeleton_bodies(r)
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

    def _robot_switched(self):
        """A new robot (or orientation): the scene, the pickers, the settings and the goal."""
        live = self.live
        self.server.scene.reset()
        self._build_scene()
        self._grabbed = None
        self.g_drag.value = False
        name = live.robot.name
        if name not in self.g_robot.options:
            self.g_robot.options = list(self.g_robot.options) + [name]
        if self.g_robot.value != name:
            self.g_robot.value = name
        self.g_orient.visible = self._has_pose()
        if self.g_orient.value != live.sim.orientation:
            self.g_orient.value = live.sim.orientation
        self.g_mode.options = list(live.sim.modes)
        self._build_settings()
        self._mode_picked()

    def _dragged(self):
        if self.g_drag.value and getattr(self, "_grabbed", None) is not None:
            body, point = self._grabbed
            self.live.drag(np.asarray(self.h_drag.position, float), body, point)

    def _scene_extras(self, snap):
        """The circle of the course (planar arms), line, obstacles: redrawn when changed."""
        sc = self.server.scene
        live = self.live
        r = live.robot
        if r.model.opspace == "planar":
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
        key = (snap["robot"], live.sim.orientation, id(live.sim))
        if key != self._robot_name:                 # robot switched: rebuild the arm
            self._robot_switched()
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
        self._sync_settings()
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
        self.g_status.content = status_text(self.live, snap)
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

    # -- notebooks --------------------------------------------------------------------------
    @property
    def embed_url(self):
        """The page's URL for a frame in a notebook: it also tells the page to open its
        WebSocket with the token (a frame of another site gets no cookie)."""
        from urllib.parse import quote
        ws = "ws" + self.url[len("http"):]
        return f"{self.url}&websocket={quote(ws, safe='')}"

    def _repr_html_(self, height=None):
        h = int(height or self.height)
        return (f'<iframe src="{self.embed_url}" width="100%" height="{h}" '
                f'style="border:1px solid #ddd" allow="fullscreen"></iframe>'
                f'<div style="font-size:smaller">pumasim view of {self.live.robot.name}: '
                f'<a href="{self.url}" target="_blank">open in a tab</a>; '
                f'<code>.close()</code> stops it</div>')

    def show(self, height=None):
        """Display the live view: inline in a Jupyter notebook, else in the browser."""
        try:
            from IPython import get_ipython
            from IPython.display import HTML, display
            if get_ipython() is not None:
                display(HTML(self._repr_html_(height)))
                return
        except ImportError:
            pass
        webbrowser.open(self.url)

    def __repr__(self):        # (not the token itself: a repr lands in logs and outputs)
        return (f"<pumasim.Viewer of {self.live.robot.name} on {self.url.split('?')[0]}: "
                f"open .url (it carries the access token) or call .show()>")

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.stop()
        if self._owns_live:
            self.live.stop()


def view(target="puma3", *, port=0, host="127.0.0.1", height=520, speed=1.0):
    """The live 3D view of a simulation, for notebooks: ``pumasim.view(sim)`` (a
    :class:`~pumasim.sim.Simulator`, a :class:`~pumasim.live.LiveSim`, or a robot name)
    starts the simulation running in real time times ``speed`` and returns a
    :class:`Viewer`, which a notebook cell shows inline (``viewer.show()`` shows it again;
    ``viewer.close()`` stops it). The view is served on ``port`` (0: a free one) of this
    machine with its per-launch token."""
    if isinstance(target, LiveSim):
        live, owns = target, False
    else:
        live, owns = LiveSim(target, speed=speed), True
    v = Viewer(live, port=port, host=host, open_browser=False)
    v._owns_live = owns
    v.height = height
    live.start()
    return v


def open_view(live, a, prog):
    """The view of a command's session (``pumasim view``, ``pumasim shell --view``): the
    Viewer, with its access log on and its warning printed, or None after one error line."""
    try:
        viewer = Viewer(live, port=a.port, host=a.host, open_browser=not a.no_browser)
    except (InputError, ValueError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return None
    log_refusals()
    if viewer.warning:
        print(viewer.warning, file=sys.stderr, flush=True)
    return viewer


def main(a):
    """Entry point of ``pumasim view``: the view and a running simulation, until Ctrl-C."""
    try:
        live = LiveSim(a.robot, speed=a.speed)
    except (InputError, ValueError) as e:
        print(f"pumasim view: error: {e}", file=sys.stderr)
        return 2
    live.listeners.append(lambda msg: print(msg, flush=True))
    viewer = open_view(live, a, "pumasim view")
    if viewer is None:
        return 2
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
