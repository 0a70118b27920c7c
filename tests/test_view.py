"""The live view in a real browser (headless Chromium through Selenium) and the live engine."""
import time

import numpy as np
import pytest

from pumasim.live import LiveSim

from helpers import start_browser, wait_until



def _free_port():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def browser():
    d = start_browser("1200,800", ["--enable-unsafe-swiftshader"])
    yield d
    d.quit()


@pytest.fixture
def viewer():
    from pumasim.viewer import Viewer
    live = LiveSim("puma3", speed=1.0)
    live.sim.set_mode("jhold")
    v = Viewer(live, port=_free_port(), open_browser=False)
    live.start()
    yield v
    v.close()
    live.stop()




def _arm_pixels(png):
    """Pixels of the arm's link colour in a screenshot (RGB within 40 of LINK_COLOR)."""
    import io
    from matplotlib import image
    from pumasim.viewer import LINK_COLOR
    img = image.imread(io.BytesIO(png), format="png")[..., :3] * 255.0
    return np.argwhere(np.all(np.abs(img - np.array(LINK_COLOR)) < 40, axis=-1))


def test_browser_draws_the_arm_and_a_mode_change_moves_it(viewer, browser, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    live = viewer.live
    browser.get(viewer.url)
    assert wait_until(lambda: browser.find_elements(By.TAG_NAME, "canvas")), "no 3D canvas"
    assert wait_until(lambda: len(_arm_pixels(browser.get_screenshot_as_png())) > 150), \
        "the arm (link colour) is not drawn"
    before = _arm_pixels(browser.get_screenshot_as_png())
    q0 = live.snapshot()["q"]
    assert live.sim.mode == "jhold" and viewer.g_mode.value == "jhold"   # (the picker too)
    assert not viewer.g_goal.visible                                   # jhold takes no goal
    # pick njgoto (its goal field starts at the present angles), type a goal into the page
    # and press Start: the arm must go there in njgoto
    viewer.g_mode.value = "njgoto"
    assert wait_until(lambda: viewer.g_goal.visible and viewer.g_goal.value, 5)
    shown = viewer.g_goal.value
    assert np.allclose([float(v) for v in shown.split()], np.degrees(live.sim.q), atol=0.01)
    assert wait_until(lambda: any(i.get_attribute("value") == shown for i in
                                  browser.find_elements(By.TAG_NAME, "input")), 10)
    goal = next(i for i in browser.find_elements(By.TAG_NAME, "input")
                if i.get_attribute("value") == shown)
    goal.send_keys(Keys.CONTROL, "a")
    goal.send_keys("40 30 -20")
    goal.send_keys(Keys.TAB)
    time.sleep(0.5)
    next(b for b in browser.find_elements(By.TAG_NAME, "button") if b.text == "Start").click()
    assert wait_until(lambda: live.sim.mode == "njgoto", 10), "the page did not change the mode"
    target = np.radians([40, 30, -20])
    assert wait_until(lambda: np.max(np.abs(live.snapshot()["q"] - target)) < np.radians(3), 20), \
        f"arm did not move to the goal: q = {live.snapshot()['q']}"
    assert np.max(np.abs(live.snapshot()["q"] - q0)) > 0.5
    # the picture follows the arm
    after = _arm_pixels(browser.get_screenshot_as_png())
    assert len(after) > 150
    assert abs(after.mean(0) - before.mean(0)).max() > 5, "the drawn arm did not move"
    browser.save_screenshot(str(tmp_path / "view.png"))
    # FLOAT from the page
    next(b for b in browser.find_elements(By.TAG_NAME, "button") if b.text == "FLOAT").click()
    assert wait_until(lambda: live.sim.mode == "float", 10)
    # a disconnect and reconnect: the view keeps drawing
    n = viewer.frames_drawn
    browser.get("about:blank")
    browser.get(viewer.url)
    assert wait_until(lambda: len(_arm_pixels(browser.get_screenshot_as_png())) > 150)
    assert viewer.frames_drawn > n


def test_skeleton_follows_dh_frames():
    import pumasim
    from pumasim.viewer import skeleton
    r = pumasim.robot("puma560")
    q = np.array([0.3, -0.5, 0.4, 0.2, -0.7, 0.1])
    F = r.frames(q)
    segs = skeleton(F)
    # the skeleton is connected, starts at the base and ends at the tool tip
    assert np.allclose(segs[0, 0], F[0, :3, 3])
    assert np.allclose(segs[-1, 1], r.fk(q)[:3, 3])
    assert np.allclose(segs[1:, 0], segs[:-1, 1])
    # every DH frame origin is on it
    pts = np.r_[segs[:, 0], segs[-1:, 1]]
    for T in F:
        assert np.min(np.linalg.norm(pts - T[:3, 3], axis=1)) < 1e-12


def test_dragging_the_tip_pulls_the_arm_with_the_spring_force():
    live = LiveSim("puma3", speed="max")
    live.sim.set_mode("float")
    tip0 = live.robot.fk(live.sim.q)[:3, 3]
    dest = tip0 + np.array([0.15, 0.0, -0.1])
    live.springk = 300.0
    live.drag(dest)
    live.wait(3.0)
    tip = live.robot.fk(live.sim.q)[:3, 3]
    # float holds gravity; friction and the spring's stiffness leave a small offset
    assert np.linalg.norm(tip - dest) < 0.3 * np.linalg.norm(tip0 - dest)
    live.drag(None)
    assert live.sim.spring is None
    live.stop()


def test_view_follows_robot_switch_and_mode_changes_made_elsewhere(viewer):
    live = viewer.live
    live.set_robot("puma560")
    assert wait_until(lambda: len(viewer.g_joints) == 6, 10), "teach pendant not rebuilt"
    n = viewer.frames_drawn
    assert wait_until(lambda: viewer.frames_drawn > n + 5, 10)
    assert not [m for m in viewer.messages if "view error" in m]
    with live.lock:
        live.sim.set_mode("jgoto", *np.radians([10, 20, 30, 0, 10, 0]))
    assert wait_until(lambda: viewer.g_mode.value == "jgoto", 5), "mode picker did not follow"
    with live.lock:
        live.sim.set_mode("float")
    assert wait_until(lambda: viewer.g_mode.value == "float" and viewer.g_goal.value == "", 5)


def test_browser_needs_the_token_and_a_foreign_page_cannot_drive_the_view(viewer, browser,
                                                                         tmp_path):
    """The printed URL works in the browser; the bare address does not; a page from another
    origin in the same browser (even one that knows the token) cannot open the WebSocket."""
    import http.server
    import threading
    from selenium.webdriver.common.by import By
    assert "token=" in viewer.url
    bare = f"http://127.0.0.1:{viewer.port}/"
    browser.get(bare)
    assert "403" in browser.page_source or "Forbidden" in browser.page_source
    assert not browser.find_elements(By.TAG_NAME, "canvas")
    browser.get(viewer.url)
    assert wait_until(lambda: browser.find_elements(By.TAG_NAME, "canvas")), "no 3D canvas"
    assert wait_until(lambda: len(viewer.server.get_clients()) >= 1, 10)
    # an attacker's page on another port of the same machine
    (tmp_path / "evil.html").write_text(
        "<html><body><script>"
        f"const ws = new WebSocket('ws://127.0.0.1:{viewer.port}/?token={viewer.token}',"
        f" ['viser-v' + '{__import__('viser').__version__}']);"
        "ws.onopen = () => { document.title = 'OPEN'; };"
        "ws.onerror = () => { document.title = 'REFUSED'; };"
        "</script></body></html>")
    handler = lambda *a, **k: http.server.SimpleHTTPRequestHandler(*a, directory=str(tmp_path),
                                                                   **k)
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", _free_port()), handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        n = len(viewer.guard.refused)
        browser.get(f"http://127.0.0.1:{srv.server_address[1]}/evil.html")
        assert wait_until(lambda: browser.title in ("OPEN", "REFUSED"), 10)
        assert browser.title == "REFUSED"
        assert any("Origin" in r[3] for r in list(viewer.guard.refused)[n:])
    finally:
        srv.shutdown()
