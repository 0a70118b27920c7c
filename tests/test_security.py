"""The live view is private: a per-launch token and an Origin check in front of viser, refused
before any message is processed; file names typed in the page stay in the working folder."""
import asyncio
import os
import socket
import urllib.error
import urllib.request

import numpy as np
import pytest

from pumasim.live import LiveSim
from pumasim.robot import InputError


@pytest.fixture
def viewer(tmp_path):
    from pumasim.viewer import Viewer
    live = LiveSim("puma3", speed=1.0)
    live.sim.set_mode("jhold")
    v = Viewer(live, port=0, open_browser=False, workdir=tmp_path)
    yield v
    v.close()
    live.stop()


def _ws(url, origin=None, headers=None, send=None):
    """A raw WebSocket client (an attacker's script): 'accepted' or the refusal."""
    import viser
    import websockets.asyncio.client as wc

    async def go():
        try:
            async with wc.connect(url, origin=origin, additional_headers=headers or {},
                                  subprotocols=[f"viser-v{viser.__version__}"],
                                  open_timeout=10) as ws:
                if send is not None:
                    await ws.send(send)
                    await asyncio.sleep(0.3)
                return "accepted"
        except Exception as e:
            return f"{type(e).__name__}: {e}"
    return asyncio.run(go())


def _get(url, headers=None):
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.headers.get("Set-Cookie"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, None, e.read()


def test_printed_url_carries_an_unguessable_token_per_launch(viewer):
    from pumasim.viewer import Viewer
    assert viewer.url.startswith(f"http://127.0.0.1:{viewer.port}/?token=")
    assert len(viewer.token) >= 40 and viewer.url.endswith(viewer.token)
    other = Viewer(viewer.live, port=0, open_browser=False)
    try:
        assert other.token != viewer.token
    finally:
        other.close()
    assert viewer.warning is None          # loopback: nothing to warn about


def test_raw_websocket_attacks_are_refused_before_any_message(viewer):
    base = f"ws://127.0.0.1:{viewer.port}"
    own = f"http://127.0.0.1:{viewer.port}"
    tok = viewer.token
    mode0 = viewer.live.sim.mode
    attacks = {
        "no token, foreign Origin": (base + "/", "http://evil.example", None),
        "no token, own Origin": (base + "/", own, None),
        "wrong token": (base + "/?token=" + "x" * len(tok), own, None),
        "token prefix": (base + "/?token=" + tok[:-1], own, None),
        "empty token": (base + "/?token=", own, None),
        "right token, foreign Origin": (base + "/?token=" + tok, "http://evil.example", None),
        "right token, null Origin": (base + "/?token=" + tok, "null", None),
        "right token, other port Origin": (base + "/?token=" + tok, "http://127.0.0.1:1", None),
        "right token, no Origin": (base + "/?token=" + tok, None, None),
        "wrong cookie": (base + "/", own, {"Cookie": f"{viewer.guard.cookie_name}=nope"}),
        "malformed cookie": (base + "/", own, {"Cookie": "a=\"\\x;;=;b=\"" * 3}),
        "DNS rebinding Host": (base + "/?token=" + tok, "http://evil.example:80",
                               {"Host": "evil.example:80"}),
    }
    before = len(viewer.guard.refused)
    for name, (url, origin, headers) in attacks.items():
        res = _ws(url, origin, headers, send=b"\x00" * 64)
        assert "403" in res, f"{name}: {res}"
    assert len(viewer.guard.refused) - before == len(attacks)
    assert not viewer.server.get_clients(), "a refused client reached viser"
    assert viewer.live.sim.mode == mode0
    reasons = " ".join(r[3] for r in viewer.guard.refused)
    assert "missing or wrong token" in reasons and "Origin" in reasons and "Host" in reasons
    # the owner's client (token in the URL or the cookie, own Origin) gets through
    assert _ws(base + "/?token=" + tok, own) == "accepted"
    assert _ws(base + "/", own, {"Cookie": f"{viewer.guard.cookie_name}={tok}"}) == "accepted"
    assert _ws(base + "/", own, {"Authorization": f"token {tok}"}) == "accepted"


def test_refusals_are_logged(viewer, caplog):
    import logging
    with caplog.at_level(logging.WARNING, logger="pumasim.view"):
        _ws(f"ws://127.0.0.1:{viewer.port}/", "http://evil.example")
    assert any("refused WebSocket" in r.getMessage() and "token" in r.getMessage()
               for r in caplog.records)


def test_page_needs_the_token_and_sets_a_strict_cookie(viewer):
    root = f"http://127.0.0.1:{viewer.port}"
    assert _get(root + "/")[0] == 403
    assert _get(root + "/?token=wrong")[0] == 403
    assert _get(root + "/index.html")[0] == 403
    status, cookie, body = _get(viewer.url)
    assert status == 200 and b"<html" in body[:200].lower()
    assert cookie.startswith(f"{viewer.guard.cookie_name}={viewer.token}")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert _get(root + "/", {"Cookie": cookie.split(";")[0]})[0] == 200
    # a rebinding page (its own host name resolving to 127.0.0.1) is refused even with it
    assert _get(viewer.url, {"Host": f"evil.example:{viewer.port}"})[0] == 403


def test_port_and_host_are_checked_before_serving():
    from pumasim.viewer import check_address
    for port in (99999, -1, 65536, 1.5, "8080", True, None):
        with pytest.raises(InputError, match="port"):
            check_address("127.0.0.1", port)
    for host in ("", "   ", "no-such-host.invalid", "203.0.113.77", 5):
        with pytest.raises(InputError, match="host"):
            check_address(host, 8080)


def test_non_loopback_host_warns_and_names_the_interfaces():
    from pumasim.viewer import Viewer
    live = LiveSim("puma3", speed=1.0)
    v = Viewer(live, port=0, host="0.0.0.0", open_browser=False)
    try:
        assert v.warning and "other machines" in v.warning and "token" in v.warning
        from pumasim.viewer import interfaces
        named = [n for n, a in interfaces() if a]
        assert named and any(n in v.warning for n in named)
        # still refuses without the token, still serves the owner through 127.0.0.1
        assert "403" in _ws(f"ws://127.0.0.1:{v.port}/", f"http://127.0.0.1:{v.port}")
        assert _ws(f"ws://127.0.0.1:{v.port}/?token={v.token}",
                   f"http://127.0.0.1:{v.port}") == "accepted"
    finally:
        v.close()
        live.stop()


def test_record_file_names_stay_in_the_working_folder(viewer, tmp_path):
    outside = tmp_path.parent / "outside.csv"
    os.symlink(outside, tmp_path / "link.csv")
    (tmp_path / "sub").mkdir()
    for bad in ("../x.csv", "/tmp/x.csv", "sub/../../x.csv", "~/x.csv", "", "  ", "a\x00.csv",
                "link.csv", "sub", "x.exe", "x" * 300 + ".csv"):
        with pytest.raises(ValueError):
            viewer.record_path(bad)
    assert viewer.record_path("sub/run.csv") == tmp_path / "sub" / "run.csv"
    assert not outside.exists()


def test_record_never_overwrites_without_asking(viewer, tmp_path):
    old = tmp_path / "run.csv"
    old.write_text("precious\n")
    viewer.g_file.value = "run.csv"
    with pytest.raises(InputError, match="exists"):
        viewer._record(client=None)
    assert not viewer.live.gathering and old.read_text() == "precious\n"
    # the page's answer 'Overwrite' records over it
    viewer._record(overwrite=True)
    assert viewer.live.gathering == old
    viewer.live.wait(0.05)
    viewer._record()
    assert not viewer.live.gathering
    from pumasim.recording import load_recording
    assert len(load_recording(old)) > 0
