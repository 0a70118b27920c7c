"""The front ends read the tables: every setting through the prompt and the view page, the
mode table's goal kinds in the view (proj1 to the circle start), a link drag, pdebug, the
notebook view, and the command line's help, durations, warnings and hints."""
import math

import numpy as np
import pytest

import pumasim
from pumasim.cli import main
from pumasim.live import LiveSim
from pumasim.modes import MODES
from pumasim.settings import SETTINGS
from pumasim.viewer import _label

from helpers import said, wait_until

from test_view import _arm_pixels, _free_port, browser  # noqa: F401  (fixture)


def _valid(s, v):
    """A value other than the present one that the setting accepts (SI)."""
    if s.shape == "switch":
        return not v
    if s.name == "speed":
        return 2.0
    a = np.asarray(v, float) * 0.9
    if s.name == "qmin":
        a = np.asarray(v, float) - 0.1          # (qmin < qmax stays true)
    return a if s.shape == "joint" else float(a)


def _bad(s):
    """A value the setting refuses, as typed (SI)."""
    if s.shape == "switch":
        return "maybe"
    return (s.hi * 2 if math.isfinite(s.hi) else s.lo - 1.0) if s.name != "static" else -1.0


def _typed(s, v, deg=True):
    if s.shape == "switch":
        return "on" if v else "off"
    a = np.degrees(v) if s.angle and deg else np.asarray(v)
    return " ".join(f"{x:.10g}" for x in np.ravel(a))




def test_every_setting_through_the_prompt_and_a_bad_value_refused(sh):
    settings = sh.live.settings
    assert settings.names() == list(SETTINGS)          # a live session has every one
    for name, s in SETTINGS.items():
        before = settings.get(name)
        want = _valid(s, before)
        sh.execute(f"set {name} {_typed(s, want)}")
        text = said(sh)
        assert not text.startswith("error"), (name, text)
        np.testing.assert_allclose(np.asarray(settings.get(name), float),
                                   np.asarray(want, float), rtol=1e-9, err_msg=name)
        sh.execute(f"get {name}")
        got = said(sh)
        assert got.startswith(f"{name} = ") and s.help in got
        if s.angle:
            assert "deg" in got                        # the prompt's units
        # a bad value: the validator's message, nothing changes
        now = settings.get(name)
        bad = _bad(s)
        sh.execute(f"set {name} {bad if isinstance(bad, str) else _typed(s, bad)}")
        text = said(sh)
        assert text.startswith("error: setting ") and name in text, (name, text)
        np.testing.assert_array_equal(np.asarray(settings.get(name)), np.asarray(now))
    sh.execute("set vmax nan")
    assert "finite" in said(sh)
    sh.execute("set qmin 1 2")                          # 3 joints: one value or three
    assert "one value or 3 (one per joint)" in said(sh)
    sh.execute("set bogus 1")
    assert "unknown setting 'bogus'" in said(sh)
    # settings: all of them, with units in the prompt's units
    sh.execute("settings")
    text = said(sh)
    for name, s in SETTINGS.items():
        assert f"  {name} " in text
    assert "deg/s" in text and "N m s/rad" in text
    sh.execute("units rad; settings")
    assert "rad/s" in said(sh)
    # completion offers the settings and the modes
    assert sh.complete("set ") == list(SETTINGS)
    assert sh.complete("set friction ") == ["on", "off"]
    assert set(MODES) <= set(sh.complete(""))
    assert sh.complete("robot puma560 ")[:2] == ["quaternion", "euler_zyz"]


def test_pdebug_dumps_the_servo_state_and_F_solves_JT_F_equals_tau_minus_G(sh):
    sh.execute("pdebug")
    assert "no servo tick yet" in said(sh)
    sh.execute("goto 0.6 0.4 10; wait 0.3; pdebug")
    text = said(sh)
    for key in ("t ", "q ", "dq ", "qd ", "x ", "xd ", "tau ", "F ", "kp ", "kv "):
        assert any(line.startswith(key) or f"   {key.strip()} =" in line
                   for line in text.splitlines()), (key, text)
    d = sh.live.last_tick()
    r = sh.sim.robot
    J, G = r.task_jacobian(d["q"]), r.gravity(d["q"])
    np.testing.assert_allclose(J.T @ d["F"], d["tau"] - G, atol=1e-8)
    Fline = next(ln for ln in text.splitlines() if ln.startswith("F "))
    shown = [float(v) for v in Fline.split("[")[1].split("]")[0].split(",")]
    np.testing.assert_allclose(shown, d["F"], atol=1e-3)
    assert "xd   = x 0.6000 m, y 0.4000 m, alpha 10.0000 deg" in text
    sh.execute("help pdebug")
    assert "J^T F = tau - G" in said(sh)


def test_xtrack_elbow_bits_and_robot_files_and_orientation(sh):
    r = sh.sim.robot
    x = r.x([0.3, 0.6, -0.4])
    up, down = r.ik(x, elbow="up"), r.ik(x, elbow="down")
    for elbow, q in (("up", up), ("1", down), ("0", up), ("down", down)):   # 1: elbow down
        sh.execute(f"units rad; xtrack {x[0]} {x[1]} {x[2]} {elbow}; wait 6")
        np.testing.assert_allclose(sh.sim.q, q, atol=0.03, err_msg=elbow)
    sh.execute(f"xtrack {x[0]} {x[1]} {x[2]} sideways")
    assert "ELBOW must be one of up, down" in said(sh)
    sh.execute("help xtrack")
    assert "1 = down" in said(sh)
    # a model file (.prm), with its corrections as notes; then an orientation
    from pathlib import Path
    prm = Path(__file__).parent / "data" / "puma560.prm"
    sh.execute(f"robot {prm}:puma3")
    text = said(sh)
    assert "robot puma3 (3 joints)" in text and "error" not in text
    sh.execute("robot no_such_arm.toml")
    assert "error: robot 'no_such_arm.toml'" in said(sh)
    sh.execute("robot puma560 euler_zyx; units deg; help goto")
    text = said(sh)
    assert "zyx_alpha zyx_beta zyx_gamma" in text and sh.sim.orientation == "euler_zyx"
    sh.execute("goto 0.5 0.2 0.4 30 20 10; wait 3")
    np.testing.assert_allclose(sh.sim.x[3:], np.radians([30, 20, 10]), atol=0.02)
    sh.execute("robot puma3 euler_zyx")
    assert "no 6-DOF pose" in said(sh)


# -- the view ---------------------------------------------------------------------------------
@pytest.fixture
def viewer():
    from pumasim.viewer import Viewer
    live = LiveSim("puma3", speed=2.0)
    v = Viewer(live, port=_free_port(), open_browser=False)
    live.start()
    yield v
    v.close()
    live.stop()


def _input(browser, label):
    from selenium.webdriver.common.by import By
    return browser.find_element(By.XPATH, f"//label[normalize-space()='{label}']"
                                          "/ancestor::div[.//input][1]//input")


def _type(el, text):
    from selenium.webdriver.common.keys import Keys
    el.send_keys(Keys.CONTROL, "a")
    el.send_keys(Keys.BACKSPACE)
    el.send_keys(text)


def _type_checked(browser, viewer, s, text):
    """Type into a setting's field until the server has every keystroke (a busy machine may
    drop one between the page and the server)."""
    for _ in range(3):
        _type(_input(browser, _label(s)), text)
        if wait_until(lambda: viewer.g_settings[s.name].value == text, 3):
            return
    raise AssertionError(f"{s.name}: the field holds {viewer.g_settings[s.name].value!r}")


def _button(browser, text):
    from selenium.webdriver.common.by import By
    return next(b for b in browser.find_elements(By.TAG_NAME, "button") if b.text == text)


def test_every_setting_through_the_view_page_and_bad_values_refused(viewer, browser):
    from selenium.webdriver.common.by import By

    live = viewer.live
    browser.get(viewer.url)
    assert wait_until(lambda: browser.find_elements(By.XPATH, "//*[normalize-space(text())="
                                                          "'Settings']"))
    browser.find_element(By.XPATH, "//*[normalize-space(text())='Settings']").click()
    assert wait_until(lambda: _input(browser, _label(SETTINGS["vmax"])).is_displayed(), 10)
    assert set(viewer.g_settings) == set(SETTINGS)        # one field per row of the table
    settings = live.settings
    want = {}
    for name, s in SETTINGS.items():                      # valid values, one Apply
        v = _valid(s, settings.get(name))
        want[name] = v
        if s.shape == "switch":                            # a switch acts at once
            browser.execute_script("arguments[0].click();", _input(browser, _label(s)))
            assert wait_until(lambda: settings.get(name) == v, 10), name
        else:
            _type_checked(browser, viewer, s, _typed(s, v))
    _button(browser, "Apply settings").click()

    def matches():
        return all(np.allclose(np.asarray(settings.get(n), float), np.asarray(w, float),
                               rtol=1e-6) for n, w in want.items())
    assert wait_until(matches, 15), ({n: (settings.get(n), w) for n, w in want.items()
                                 if not np.allclose(np.asarray(settings.get(n), float),
                                                    np.asarray(w, float), rtol=1e-6)},
                                viewer.messages)
    # bad values: each refused with the validator's message, nothing changes
    now = {n: settings.get(n) for n in SETTINGS}
    typed = [n for n, s in SETTINGS.items() if s.shape != "switch"]
    for name in typed:
        s = SETTINGS[name]
        _type_checked(browser, viewer, s, _typed(s, _bad(s)))
    _button(browser, "Apply settings").click()
    assert wait_until(lambda: len([m for m in viewer.refusals]) >= len(typed), 15), \
        viewer.refusals
    for name in typed:
        assert any(f"setting {name} " in m for m in viewer.refusals), name
        np.testing.assert_array_equal(np.asarray(settings.get(name)), np.asarray(now[name]))
    last = viewer.refusals[-1][:40]
    assert wait_until(lambda: last in browser.find_element(By.TAG_NAME, "body").text, 10)
    # the fields show the settings again (degrees for angles)
    assert wait_until(lambda: _input(browser, _label(SETTINGS["wmax"])).get_attribute("value") ==
                 f"{math.degrees(settings.get('wmax')):.6g}", 10)


def test_view_proj1_without_a_goal_goes_to_the_circle_start(viewer, browser):
    from selenium.webdriver.common.by import By
    from pumasim.sim import proj1_goal
    live = viewer.live
    browser.get(viewer.url)
    assert wait_until(lambda: browser.find_elements(By.TAG_NAME, "canvas"))
    viewer.g_mode.value = "float"                       # a mode without a goal: no field
    assert wait_until(lambda: not browser.find_elements(
        By.XPATH, "//label[normalize-space()='goal']"), 10)
    viewer.g_mode.value = "proj1"                       # optional goal: an empty field
    assert wait_until(lambda: browser.find_elements(By.XPATH, "//label[normalize-space()='goal']")
                 and _input(browser, "goal").get_attribute("value") == "", 10)
    assert MODES["proj1"].help in browser.find_element(By.TAG_NAME, "body").text
    _button(browser, "Start").click()
    assert wait_until(lambda: live.sim.mode == "proj1", 10)
    goal = proj1_goal(live.robot)
    assert wait_until(lambda: np.max(np.abs(live.snapshot()["q"] - goal)) < 0.02, 30), \
        live.snapshot()["q"]
    body = browser.find_element(By.TAG_NAME, "body").text
    for key in ("q =", "dq =", "tau =", "x:", "F ="):    # the status
        assert key in body, key


def test_view_click_grabs_a_link_and_dragging_it_moves_the_arm(viewer, browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    live = viewer.live
    with live.lock:
        live.sim.set_mode("float")
    browser.get(viewer.url)
    assert wait_until(lambda: len(_arm_pixels(browser.get_screenshot_as_png())) > 150)
    viewer.g_drag.value = True
    assert wait_until(lambda: live.sim.spring is not None, 5)      # the tip, until a click
    def arm():                          # the 3D arm's pixels, not the GUI's orange
        px = _arm_pixels(browser.get_screenshot_as_png())
        return px[(px[:, 1] > 150) & (px[:, 1] < 850) & (px[:, 0] > 100)]
    assert wait_until(lambda: len(arm()) > 100, 20)      # (the page fades in)
    px = arm()
    canvas = browser.find_element(By.TAG_NAME, "canvas")
    # click the arm's pixel nearest the middle of the drawn arm (not the tip)
    centre = np.median(px, axis=0)
    yx = px[np.argmin(np.linalg.norm(px - centre, axis=1))]
    rect = browser.execute_script("const r = arguments[0].getBoundingClientRect();"
                                  "return [r.left, r.top, r.width, r.height];", canvas)
    ActionChains(browser).move_to_element_with_offset(
        canvas, int(yx[1] - rect[0] - rect[2] / 2), int(yx[0] - rect[1] - rect[3] / 2)) \
        .click().perform()
    n = live.robot.dof
    assert wait_until(lambda: live.sim.spring is not None and live.sim.spring[0] < n, 10), \
        (live.sim.spring, getattr(viewer, "last_click", None), yx, rect)
    body, point = live.sim.spring[0], live.sim.spring[1]
    T = live.robot.joint_frames(live.sim.q)[body]
    p0 = (T @ np.r_[point, 1])[:3]
    q0 = live.sim.q.copy()
    dest = p0 + np.array([0.0, 0.0, -0.25])
    viewer.drag_to(dest)
    assert wait_until(lambda: np.linalg.norm(
        (live.robot.joint_frames(live.sim.q)[body] @ np.r_[point, 1])[:3] - dest) <
        0.5 * np.linalg.norm(p0 - dest), 20)
    assert np.max(np.abs(live.sim.q - q0)) > 0.05
    viewer.g_drag.value = False
    assert wait_until(lambda: live.sim.spring is None, 5)


def test_notebook_view_inline_frame_from_another_site(browser, tmp_path):
    """pumasim.view(sim) in a notebook: a frame on another site (no cookie reaches it) still
    loads the page and drives the arm; the repr is the frame."""
    import http.server
    import threading
    from selenium.webdriver.common.by import By
    sim = pumasim.Simulator("puma3")
    v = pumasim.view(sim, port=_free_port())
    try:
        assert v.live.sim is sim and v.live.running
        html = v._repr_html_()
        assert "<iframe" in html and v.token in html
        (tmp_path / "nb.html").write_text(f"<html><body>{html}</body></html>")
        handler = lambda *a, **k: http.server.SimpleHTTPRequestHandler(  # noqa: E731
            *a, directory=str(tmp_path), **k)
        srv = http.server.ThreadingHTTPServer(("127.0.0.1", _free_port()), handler)
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        try:
            # "localhost" is another site than the frame's 127.0.0.1
            browser.get(f"http://localhost:{srv.server_address[1]}/nb.html")
            assert wait_until(lambda: len(v.server.get_clients()) >= 1, 20), v.guard.refused
            browser.switch_to.frame(browser.find_element(By.TAG_NAME, "iframe"))
            assert wait_until(lambda: browser.find_elements(By.TAG_NAME, "canvas"), 10)
            browser.switch_to.default_content()
        finally:
            srv.shutdown()
    finally:
        v.close()
    assert not v.live.running


def test_reprs_are_short():
    r = pumasim.robot("puma3")
    assert repr(r) == "<pumasim.Robot 'puma3': 3 joints, x = (x, y, alpha)>"
    sim = pumasim.Simulator("puma3")
    sim.set_mode("njmove", 0.1, 0.1, 0.1)
    rec = sim.run(0.1)
    assert repr(rec).startswith("<Recording puma3: 50 rows") and len(repr(rec)) < 100


# -- the command line -------------------------------------------------------------------------
def test_run_help_lists_modes_robots_and_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    for name, m in MODES.items():
        assert f"  {name} " in text and m.help in text
    for r in pumasim.available_models():
        assert r in text
    assert "default" in text and "proj3 20 s" in text
    with pytest.raises(SystemExit):
        main(["plot", "--help"])
    from pumasim.plots import WHAT
    assert ", ".join(WHAT) in capsys.readouterr().out


def test_run_defaults_warnings_and_hints(tmp_path, capsys):
    out = tmp_path / "p3.npz"
    assert main(["run", "proj3", "--out", str(out), "--quiet"]) == 0
    rec = pumasim.load_recording(out)
    assert rec.t[-1] == pytest.approx(20.0, abs=0.005)        # the whole task
    err = capsys.readouterr().err
    assert "hint: proj3 starts" in err and "--q0" in err       # from q = 0: far away
    q0 = ",".join(f"{v:.6f}" for v in pumasim.sim.proj1_goal(pumasim.robot("puma3")))
    assert main(["run", "proj2", "--q0", q0, "--duration", "0.1", "--quiet"]) == 0
    assert "hint" not in capsys.readouterr().err
    assert main(["run", "njmove", "10", "20", "30", "--duration", "0.1", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "lies outside the joint limits" in err and "--deg" in err
    assert main(["run", "njmove", "10", "20", "30", "--deg", "--duration", "0.1",
                 "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main(["run", "njmove", "200", "0", "0", "--deg", "--duration", "0.1",
                 "--quiet"]) == 0             # (typed in degrees: said in degrees)
    err = capsys.readouterr().err
    assert "goal q = [200.0, 0.0, 0.0] deg" in err and "degrees meant" not in err
    assert main(["run", "njtrack", "0.3", "0.2", "0.1", "--out", str(tmp_path / "t.csv"),
                 "--quiet"]) == 0
    rec = pumasim.load_recording(tmp_path / "t.csv")
    from pumasim.trajectory import min_duration
    sim = pumasim.Simulator("puma3")
    tf = min_duration(np.zeros(3), [0.3, 0.2, 0.1], sim.dq_max, sim.ddq_max)
    assert rec.t[-1] == pytest.approx(tf + 1.0, abs=0.005)    # the spline and a second


def test_traj_plot_has_a_legend_and_via_markers(tmp_path, monkeypatch):
    import pumasim.plots as plots
    seen = {}
    real = plots.plot_trajectory

    def spy(prof, out=None, **kw):
        seen["kw"], seen["prof"] = kw, prof
        fig = real(prof, None, **kw)
        seen["legend"] = [ax.get_legend() is not None for ax in fig.axes]
        seen["markers"] = sum(len(ln.get_xdata()) for ax in fig.axes[:1] for ln in ax.lines
                              if ln.get_marker() not in (None, "None", ""))
        return real(prof, out, **kw)
    monkeypatch.setattr(plots, "plot_trajectory", spy)
    png = tmp_path / "t.png"
    assert main(["traj", "cubic-via", "--times", "0,2.5,5", "--deg", "--plot", str(png), "--",
                 "0,0,0", "-45,90,0", "-90,45,0"]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert seen["kw"]["deg"] is True and "via" in seen["kw"]["title"]
    assert any(seen["legend"]) and seen["markers"] >= 3


def test_traj_prints_one_line_a_joint_with_units(capsys):
    """cubic: a2 = 3 D / T^2, a3 = -2 D / T^3 per joint; lspb on one joint prints numbers,
    not one-element lists: tb = T/2 - sqrt(a^2 T^2 - 4 a D) / (2 a)."""
    assert main(["traj", "cubic", "0,0", "1,2", "--tf", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == ["q(t) = a0 + a1 t + a2 t^2 + a3 t^3 (rad, s)",
                   "  joint 1: a0..a3 = [0.0, 0.0, 0.75, -0.25]",
                   "  joint 2: a0..a3 = [0.0, 0.0, 1.5, -0.5]"]
    assert main(["traj", "lspb", "0", "1", "--tf", "2", "--amax", "2"]) == 0
    tb = 1 - math.sqrt(16 - 8) / 4
    assert capsys.readouterr().out.strip() == (
        f"tf = 2 s, tb = {tb:.6f} s, cruise v = {2 * tb:.6f} rad/s, a = 2 rad/s^2")


def test_the_views_rule_refusals_speak_degrees(viewer):
    """The page shows angle settings in degrees: qmin > qmax is refused in degrees too
    (the rule's message gave radians), as at a degrees prompt (one formatter:
    settings.rule_message)."""
    viewer.g_settings["qmin"].value = "300 0 0"
    viewer.apply_settings()
    msg = viewer.refusals[-1]
    assert "qmin must be < qmax on every joint, got qmin [300.000, 0.000, 0.000], qmax " \
           "[43.000, 240.000, 100.000] deg" in msg, msg


def test_run_with_a_controller_that_has_no_law_for_the_mode_is_refused(tmp_path, capsys):
    """A student's `def proj_2(state)` with `pumasim run proj2 --controller f.py` ran the
    built-in proj2 and exited 0, as if it were theirs."""
    from pumasim.cli import main
    f = tmp_path / "f.py"
    f.write_text("def proj_2(state):\n    return state.G\n")
    assert main(["run", "proj2", "--controller", str(f), "--duration", "0.01"]) == 2
    err = capsys.readouterr().err
    assert f"{f} has no law proj2 (its functions: proj_2); did you mean to name proj_2 " \
           f"proj2?" in err
    f.write_text("def proj2(state):\n    return state.G\n")
    assert main(["run", "proj2", "--controller", str(f), "--duration", "0.01"]) == 0
    assert f"loaded proj2 from {f}" in capsys.readouterr().err


def test_a_goal_that_looks_like_degrees_is_said_in_every_front_end(capsys):
    """Only pumasim run njmove warned: goto 0.6 0.4 45 turned the tip 7 times round without a
    word, and so did the prompt and Python. The Simulator says it (a warning and an event)."""
    from pumasim.cli import main
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.set_mode("goto", 0.6, 0.4, 45.0)
    assert "goto: goal x 0.6000 m, y 0.4000 m, alpha 45.0000 rad turns alpha more than a " \
           "full turn (2 pi rad): degrees meant?" in sim.events[-1][1]
    sim.set_mode("proj1", 5, 56, -61)
    assert "goal q = [5.0, 56.0, -61.0] rad lies outside the joint limits on joint(s) 1, " \
           "2, 3" in sim.events[-1][1]
    n = len(sim.events)
    sim.set_mode("goto", 0.6, 0.4, 1.0)
    sim.set_mode("njmove", 0.1, 0.2, 0.3)
    assert len(sim.events) == n                     # radians: nothing said
    assert main(["run", "goto", "0.6", "0.4", "45", "--duration", "0.01", "--quiet"]) == 0
    assert "degrees meant?" in capsys.readouterr().err
    assert main(["run", "goto", "0.6", "0.4", "45", "--deg", "--duration", "0.01",
                 "--quiet"]) == 0
    assert "degrees meant?" not in capsys.readouterr().err
    from pumasim.shell import Shell
    out = []
    live = pumasim.live.LiveSim("puma3", speed="max")
    live.listeners.append(out.append)              # (as pumasim shell does: its events)
    Shell(live, deg=False, out=out.append).execute("njmove 1000 20 30")
    assert any("degrees meant?" in line for line in out), out
