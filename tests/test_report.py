"""The report as a course handout: results.json's gains, limits and seed checks (against
numbers derived here by hand), MathML without raw TeX, and every figure's layout, in Python
and in headless Chromium."""
import functools
import http.server
import json
import math
import re
import threading

import numpy as np
import pytest

from helpers import start_browser

TEX = re.compile(r"\\[A-Za-z]+|\^\{|_\{|\$|\{\}\^|[A-Za-z]_[A-Za-z0-9]")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from pumasim.report import generate
    out = tmp_path_factory.mktemp("handout")
    res = generate(out, progress=False)
    return out, res


def _checks(res, section_prefix, claim_part):
    hits = [c for c in res["seed_checks"] if c["section"].startswith(section_prefix)
            and claim_part in c["claim"]]
    assert hits, (section_prefix, claim_part)
    return hits[0]


def test_gains_torque_limits_and_peaks(report):
    _, res = report
    # puma560.prm torque limits of joints 2, 3, 5 (the puma3 arm); course and .prm gains
    lim = [156.4, 89.4, 20.1]
    want = {"proj1": ([400] * 3, [40] * 3), "proj2": ([5000, 4500, 180], [150, 40, 11]),
            "proj3": ([5000, 4500, 180], [150, 40, 11])}
    for task, (kp, kv) in want.items():
        r = res[task]
        assert r["gains"] == {"kp": kp, "kv": kv}
        assert r["torque_limit"] == pytest.approx(lim)
        assert len(r["max_tau"]) == 3
        assert all(0 < t <= L + 1e-9 for t, L in zip(r["max_tau"], lim))


def test_seed_checks_verdicts(report):
    _, res = report
    sc = res["seed_checks"]
    assert all(set(c) == {"section", "claim", "verdict", "correct"} for c in sc)
    assert {c["verdict"] for c in sc} <= {"right", "wrong", "approximate"}
    assert len(sc) >= 25
    # T_3^2 = Rz(q3) with a_2 = L2: row 2 is (s3, c3, 0, 0); the seed writes -c3
    c = _checks(res, "1.1", "T_3^2")
    assert c["verdict"] == "wrong" and "(2,2) = cos(q_3)" in c["correct"]
    # T_1^0 = Rx(pi) Rz(q1) = [[c1, -s1], [-s1, -c1]]: the seed's +s1 entries are wrong
    c = _checks(res, "1.1", "T_1^0")
    assert c["verdict"] == "wrong" and "(1,2) = -sin(q_1)" in c["correct"]
    for name in ("T_2^1", "T_E^3", "T_E^0"):
        assert _checks(res, "1.1", name)["verdict"] == "right"
    assert _checks(res, "1.1", "general transform")["verdict"] == "wrong"
    # det J = L1 L2 cos q2: q2 = pi/2 is singular, the seed says it is not
    assert _checks(res, "1.4", "q2 =")["verdict"] == "wrong"
    assert _checks(res, "1.4", "q1 =")["verdict"] == "right"
    assert _checks(res, "1.4", "q3 =")["verdict"] == "approximate"     # x and alpha still move
    # a2 = 3 (-pi/4) / 2.5^2 = -0.37699: the seed's -0.37 is truncated, not rounded
    c = _checks(res, "2.1", "a2 = (-0.37")
    assert c["verdict"] == "approximate" and "truncated" in c["correct"]
    # 2.2: the time variable, with the numbers: -3 pi/4 / 6.25 = -0.3770, pi/2 / 15.625 = 0.1005
    c = _checks(res, "2.2", "u1(t)")
    assert c["verdict"] == "wrong"
    assert "(t - t_via)" in c["correct"] and "- 0.377 t² + 0.1005 t³" in c["correct"]
    assert "u2(t) = 1.5708 - 0.377 (t - 2.5)² + 0.1005 (t - 2.5)³" in c["correct"]
    # 2.3: t_f = D / vmax + vmax / amax, not D / vmax + 2 vmax / amax
    D = max(abs(v) for v in res["proj1"]["qd"])
    c = _checks(res, "2.3", "approach 1")
    assert c["verdict"] == "wrong" and f"{D / 1.0 + 1.0 / 2.0:.4f} s" in c["correct"]
    c = _checks(res, "2.3", "3 (q_f - q_0)")
    assert c["verdict"] == "wrong" and "1.5 D / dqmax" in c["correct"]
    # each bound with its own number (the velocity bound was given the duration, which is
    # the acceleration bound's): proj1's limits are dqmax 1, 1, 1 and ddqmax 2, 2, 2 rad/s(²)
    Ds = [abs(v) for v in res["proj1"]["qd"]]
    tv, ta = 1.5 * max(Ds) / 1.0, math.sqrt(6 * max(Ds) / 2.0)
    assert f"for proj1 {tv:.4f} s" in c["correct"], c["correct"]
    c = _checks(res, "2.3", "√(6")
    assert c["verdict"] == "right" and f"for proj1 {ta:.4f} s" in c["correct"]
    assert f"t_f = {max(tv, ta):.4f} s, the acceleration bound" in c["correct"], c["correct"]
    c = _checks(res, "3.1", "(500, 450, 21)")
    assert c["verdict"] == "wrong" and "(500, 450, 18)" in c["correct"]
    assert _checks(res, "3.1", "error grows")["verdict"] == "right"
    assert _checks(res, "3.2", "10 √3")["verdict"] == "right"
    for eq, verdict in (("(1)", "right"), ("(2)", "right"), ("(3)", "right"), ("(4)", "right"),
                        ("(5)", "wrong"), ("(6)", "wrong")):
        assert _checks(res, "3.2", f"equation {eq}")["verdict"] == verdict
    # equation (5) at t = tf: theta(tf - tb) = 6 pi - a tb^2 / 2 instead of 6 pi; off by pi
    assert f"{0.5 * 2 * math.pi / 25 * 25:.4g}" in _checks(res, "3.2", "equation (5)")["correct"]
    # equation (6): -a (tf - t) against a (tf - t), 2 a tb = 4 pi / 5 at the blend's start
    # (2.508 when the grid left that instant out, helper-36)
    assert f"off by up to {4 * math.pi / 5:.4g}" in _checks(res, "3.2", "equation (6)")["correct"]


def test_every_check_on_the_page_and_no_raw_tex(report):
    out, res = report
    page = (out / "index.html").read_text()
    assert page.count("<math") >= 30
    assert page.count('<table class="checks">') == 1
    table = page.split('<table class="checks">')[1]
    assert table.count("<tr>") == len(res["seed_checks"]) + 1
    text = re.sub(r"<[^>]+>", " ", re.sub(r"<(style|script)[^>]*>.*?</\1>", " ", page, flags=re.S))
    assert not TEX.search(text), TEX.search(text).group(0)
    assert "rounding" not in text


def _png_border_is_blank(path, k=2):
    import matplotlib.image as mpimg
    img = mpimg.imread(path)[..., :3]
    edge = np.concatenate([img[:k].reshape(-1, 3), img[-k:].reshape(-1, 3),
                           img[:, :k].reshape(-1, 3), img[:, -k:].reshape(-1, 3)])
    return float(edge.min()) > 0.98, img.shape[1], img.shape[0]


def test_figures_fit_their_images(report):
    out, res = report
    figs = res["figures"]
    assert len(figs) >= 12 and "fig_lspb_construction.png" in figs
    page = (out / "index.html").read_text()
    for name, meta in figs.items():
        blank, w, h = _png_border_is_blank(out / name)
        assert blank, f"{name}: something is drawn on the image border (clipped?)"
        assert (w, h) == (meta["width"], meta["height"]), name
        assert f'src="{name}"' in page


def test_plot_helpers_layout_and_legends():
    from pumasim import plots
    from pumasim.trajectory import CubicVia, LSPB
    cv = CubicVia([[0, 0], [1, -1], [0, 2]], [0, 1, 3])
    fig = plots.plot_trajectory(cv, names=["a", "b"])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["a", "b", "via points"]
    marks = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "o"]
    np.testing.assert_allclose(marks[1].get_xdata(), [0, 1, 3])
    np.testing.assert_allclose(marks[1].get_ydata(), [0, -1, 2])
    assert plots.layout_problems(fig) == []
    boxes, (W, H) = plots.text_boxes(fig)
    assert any(b["kind"] == "suptitle" for b in boxes) and (W, H) == (880, 825)
    # an LSPB's blend ends are dotted on every panel
    p = LSPB(0.0, 2.0, tf=3.0, amax=2.0)       # tb = 1.5 - sqrt(36 - 16) / 4
    fig = plots.plot_trajectory(p)
    xs = sorted({float(ln.get_xdata()[0]) for ln in fig.axes[0].get_lines() if ln.get_linestyle() == ":"})
    tb = 1.5 - math.sqrt(20) / 4
    np.testing.assert_allclose(xs, [tb, 3 - tb])
    # a title too long for its figure is wrapped, not clipped
    fig, ax = plots.figure(1, 1, "a very long title " * 8, size=(4, 3))
    ax[0, 0].plot([0, 1e6], [0, 1])
    assert plots.layout_problems(fig) == []
    plots._plt().close("all")


def test_plot_recording_separates_units(tmp_path):
    from pumasim import plots
    from pumasim.recording import Recording
    t = np.linspace(0, 1, 50)
    x = np.stack([0.6 + 0.2 * np.cos(t), 0.35 + 0.2 * np.sin(t), 0.01 * t], -1)
    rec = Recording(t=t, q=np.zeros((50, 3)), dq=np.zeros((50, 3)), tau=np.ones((50, 3)),
                    qd=np.full((50, 3), np.nan), x=x, dx=np.zeros_like(x), xd=x * 0.99,
                    mode=np.zeros(50, int), robot="puma3", x_names=("x", "y", "alpha"))
    fig = plots.plot_recording(rec, "q,error,xy", tau_max=[1, 2, 3])
    by_title = {a.get_title(): a for a in fig.axes}
    assert sorted(a.get_ylabel() for a in fig.axes) == ["error (mm)", "error (rad)", "q (rad)",
                                                        "y (m)"]
    assert "joint angles" in by_title             # no dashed qd promised: qd is NaN
    np.testing.assert_allclose(by_title["orientation tracking error (rad)"].get_lines()[0].get_ydata(),
                               0.01 * t * 0.01, atol=1e-15)
    np.testing.assert_allclose(by_title["position tracking error (mm)"].get_lines()[0].get_ydata(),
                               1000 * 0.01 * x[:, 0], atol=1e-9)
    assert plots.layout_problems(fig) == []
    plots._plt().close("all")


@pytest.mark.parametrize("what", ["q,xy", "q,tau,x,error,xy", "xy"])
def test_a_3d_tip_path_has_a_top_and_a_side_view(what):
    """A puma560's tip path in x-y alone hid its z, often the coordinate that moves most:
    the side view (x-z) is drawn beside the top view, each square so that its tick labels
    have room (a path 10 mm wide and 100 mm tall crowded them into one another)."""
    from pumasim import plots
    from pumasim.recording import Recording
    t = np.linspace(0, 1, 60)
    x = np.zeros((60, 7))
    x[:, 0], x[:, 1], x[:, 2], x[:, 3] = 0.41 - 0.01 * t, 0.15 + 0.05 * t, 0.6 - 0.1 * t, 1.0
    xd = np.tile(x[-1], (60, 1))
    rec = Recording(t=t, q=np.zeros((60, 6)), dq=np.zeros((60, 6)), tau=np.ones((60, 6)),
                    qd=np.full((60, 6), np.nan), x=x, dx=np.zeros_like(x), xd=xd,
                    mode=np.zeros(60, int), robot="puma560")
    fig = plots.plot_recording(rec, what)
    by_title = {a.get_title(): a for a in fig.axes}
    top, side = (by_title[f"tip path, {v} view (equal scales)"] for v in ("top", "side"))
    assert (top.get_xlabel(), top.get_ylabel()) == ("x (m)", "y (m)")
    assert (side.get_xlabel(), side.get_ylabel()) == ("x (m)", "z (m)")
    actual = [ln for ln in side.get_lines() if ln.get_label() == "actual"][0]
    np.testing.assert_array_equal(actual.get_ydata(), x[:, 2])
    lo, hi = side.get_ylim()
    assert lo < 0.5 and hi > 0.6
    for ax in (top, side):            # square: the same span across and up
        assert np.ptp(ax.get_xlim()) == pytest.approx(np.ptp(ax.get_ylim()))
    assert plots.layout_problems(fig) == []
    plots._plt().close("all")
    rec3 = Recording(t=t, q=np.zeros((60, 3)), dq=np.zeros((60, 3)), tau=np.ones((60, 3)),
                     qd=np.full((60, 3), np.nan), x=x[:, :3], dx=np.zeros((60, 3)),
                     xd=xd[:, :3], mode=np.zeros(60, int), robot="puma3")
    fig = plots.plot_recording(rec3, what)       # a planar arm: its one plane, no views
    assert [a.get_title() for a in fig.axes if "tip path" in a.get_title()] == \
        ["tip path (equal scales)"]
    plots._plt().close("all")


@pytest.mark.parametrize("orient, label", [
    ("quaternion", "qw, qx, qy, qz"), ("euler_zyz", "zyz_alpha, zyz_beta, zyz_gamma (rad)"),
    ("axis_angle", "rotvec_x, rotvec_y, rotvec_z (rad)")])
def test_a_puma560s_orientation_has_its_own_panel_and_unit(orient, label):
    """Quaternion components are pure numbers (no "(rad)"); Euler angles and axis-angle are
    rad, in a panel of their own (they were drawn with the positions, in m)."""
    import pumasim
    from pumasim import plots
    sim = pumasim.Simulator("puma560", orientation=orient)
    sim.set_mode("jhold")
    fig = plots.plot_recording(sim.run(0.05), "x,error")
    err = "error" if orient == "quaternion" else "error (rad)"
    assert [a.get_ylabel() for a in fig.axes] == ["x, y, z (m)", label, "error (mm)", err]
    plots._plt().close("all")


@pytest.fixture
def browser():
    d = start_browser("1200,900")
    yield d
    d.quit()


_LAYOUT_JS = r"""
const out = [];
const vw = document.documentElement.clientWidth;
for (const f of document.querySelectorAll('figure')) {
  const img = f.querySelector('img');
  const r = img.getBoundingClientRect();
  const W = +f.dataset.width, H = +f.dataset.height;
  const texts = JSON.parse(f.dataset.texts);
  const s = r.width / img.naturalWidth;
  const bad = texts.filter(t => ['suptitle', 'title', 'xtick', 'ytick', 'xlabel', 'ylabel',
                                 'legend'].includes(t.kind)).filter(t =>
      r.left + t.box[0] * s < r.left - 0.5 || r.top + t.box[1] * s < r.top - 0.5 ||
      r.left + t.box[2] * s > r.right + 0.5 || r.top + t.box[3] * s > r.bottom + 0.5)
    .map(t => t.kind + ':' + t.text);
  // the image's border pixels, drawn on a canvas (same origin: served over http)
  const c = document.createElement('canvas');
  c.width = img.naturalWidth; c.height = img.naturalHeight;
  const g = c.getContext('2d');
  g.drawImage(img, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  let inked = 0;
  for (let y = 0; y < c.height; y++) for (let x = 0; x < c.width; x++) {
    if (x > 1 && x < c.width - 2 && y > 1 && y < c.height - 2) continue;
    const i = 4 * (y * c.width + x);
    if (d[i] < 245 || d[i + 1] < 245 || d[i + 2] < 245) inked++;
  }
  out.push({name: f.dataset.png, complete: img.complete, natural: [img.naturalWidth, img.naturalHeight],
            size: [W, H], inside_page: r.left >= -0.5 && r.right <= vw + 0.5,
            aspect: Math.abs(r.height / r.width - H / W) < 0.01,
            kinds: [...new Set(texts.map(t => t.kind))], bad: bad, inked: inked});
}
const maths = [...document.querySelectorAll('math')];
return {figs: out, mathml: typeof MathMLElement !== 'undefined' &&
          maths.every(m => m instanceof MathMLElement),
        nmath: maths.length, empty_math: maths.filter(m => m.getBoundingClientRect().width < 1).length,
        text: document.body.innerText, scroll: document.documentElement.scrollWidth, vw: vw};
"""


def _clipped_figure(out):
    """A negative control: a figure whose title runs off both sides of its image."""
    import html as h
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pumasim import plots
    fig, ax = plt.subplots(figsize=(3, 2), dpi=plots.DPI)
    fig.suptitle("a title far too long for a figure three inches wide, clipped on both sides")
    ax.plot([0, 1], [0, 1])
    boxes, (W, H) = plots.text_boxes(fig)
    fig.savefig(out / "control_clipped.png", dpi=plots.DPI)
    plt.close(fig)
    return (f'<figure data-png="control_clipped.png" data-width="{W}" data-height="{H}" '
            f'data-texts="{h.escape(json.dumps(boxes), quote=True)}"><img src="control_clipped.png"></figure>')


def test_report_page_in_chromium(report, browser):
    out, res = report
    control = _clipped_figure(out)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(out))
    handler.log_message = lambda *a, **k: None
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        browser.get(f"http://127.0.0.1:{srv.server_address[1]}/index.html")
        browser.execute_async_script(
            "const done = arguments[0]; Promise.all([...document.images].map(i => i.complete ? 1 :"
            " new Promise(r => { i.onload = r; i.onerror = r; }))).then(() => done(1));")
        info = browser.execute_script(_LAYOUT_JS)
        browser.execute_async_script(
            "const done = arguments[1]; document.body.insertAdjacentHTML('beforeend', arguments[0]);"
            "const i = document.images[document.images.length - 1];"
            "i.complete ? done(1) : (i.onload = () => done(1));", control)
        ctrl = browser.execute_script(_LAYOUT_JS)["figs"][-1]
    finally:
        srv.shutdown()
        srv.server_close()
    assert info["mathml"] and info["nmath"] >= 30 and info["empty_math"] == 0
    assert not TEX.search(info["text"]), TEX.search(info["text"]).group(0)
    assert info["scroll"] <= info["vw"] + 1                 # nothing sticks out of the page
    assert len(info["figs"]) == len(res["figures"])
    assert ctrl["name"] == "control_clipped.png" and ctrl["inked"] > 0
    assert any(b.startswith("suptitle:") for b in ctrl["bad"])
    for f in info["figs"]:
        assert f["complete"] and f["natural"] == f["size"], f["name"]
        assert f["inside_page"] and f["aspect"], f["name"]
        assert {"suptitle", "xtick", "ytick"} <= set(f["kinds"]), f["name"]
        assert f["bad"] == [], f
        assert f["inked"] == 0, f"{f['name']}: {f['inked']} border pixels inked (clipped?)"


def _fig(title):
    from pumasim import plots
    fig, ax = plots.figure(1, 2, title=title, size=(6, 3))
    ax[0, 0].plot([0, 1, 2], [0, 1, 4], label="q1")
    ax[0, 1].set_xlabel("t (s)")
    ax[0, 0].legend()
    return fig


def test_the_background_saver_writes_what_save_writes(tmp_path):
    """Pickled to a worker process, drawn there: the same bytes and text boxes as save()."""
    from pumasim import plots
    _, boxes, size = plots.save(_fig("here"), tmp_path / "a.png", boxes=True)
    s = plots.Saver().start()
    s.submit(_fig("here"), tmp_path / "b.png")
    bad = _fig("here")
    bad.not_picklable = threading.Lock()          # this one is saved in this process
    s.submit(bad, tmp_path / "c.png")
    done = s.finish()
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes() == \
        (tmp_path / "c.png").read_bytes()
    assert done[str(tmp_path / "b.png")] == done[str(tmp_path / "c.png")] == (boxes, size)
    assert size == (660, 330)


def test_the_background_saver_survives_its_worker_dying(tmp_path):
    import os
    import signal
    from pumasim import plots
    s = plots.Saver().start()
    s.submit(_fig("one"), tmp_path / "a.png")
    s.finish()
    s = plots.Saver().start()
    os.kill(s._proc.pid, signal.SIGKILL)
    s.submit(_fig("two"), tmp_path / "b.png")
    s.submit(_fig("three"), tmp_path / "c.png")
    done = s.finish()
    assert all((tmp_path / n).stat().st_size > 1000 for n in ("a.png", "b.png", "c.png"))
    assert set(done) == {str(tmp_path / "b.png"), str(tmp_path / "c.png")}


def test_a_stalled_background_saver_is_killed_and_its_figures_drawn_here(tmp_path):
    """A worker stopped mid-report (SIGSTOP) no longer blocks finish() for ever: after
    stall_s seconds without a figure written it is killed and finish() draws the rest."""
    import os
    import signal
    import time
    from pumasim import plots
    _, boxes, size = plots.save(_fig("one"), tmp_path / "ref.png", boxes=True)
    s = plots.Saver().start()
    s.stall_s = 1.0
    s.max_pending = 100
    os.kill(s._proc.pid, signal.SIGSTOP)
    proc = s._proc
    s.submit(_fig("one"), tmp_path / "a.png")
    s.submit(_fig("one"), tmp_path / "b.png")
    t0 = time.monotonic()
    done = s.finish()
    assert time.monotonic() - t0 < 20
    assert proc.poll() is not None                 # the worker is gone
    for n in ("a.png", "b.png"):
        assert (tmp_path / n).read_bytes() == (tmp_path / "ref.png").read_bytes()
        assert done[str(tmp_path / n)] == (boxes, size)


def test_a_worker_stopped_mid_write_leaves_no_temporary_file(tmp_path):
    """Stopped while it writes a figure (its temporary file is there), the worker is ended
    with SIGTERM and SIGCONT, so it removes that file; finish() draws the figure here."""
    import os
    import signal
    import time
    from pumasim import plots
    fig, ax = plots.figure(1, 1, size=(30, 30))
    ax[0, 0].imshow(np.random.default_rng(0).random((1500, 1500)))   # a slow PNG
    s = plots.Saver().start()
    s.stall_s = 1.0
    s.submit(fig, tmp_path / "big.png")
    t0 = time.monotonic()
    while not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):
        assert time.monotonic() - t0 < 60, "the worker never started writing"
        time.sleep(0.005)
    os.kill(s._proc.pid, signal.SIGSTOP)
    s.finish()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.png"]
    assert (tmp_path / "big.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_slow_but_busy_worker_is_not_stopped(tmp_path):
    """Progress is the worker's CPU time too (where the system tells): a figure that takes
    longer than stall_s to write is left to finish."""
    import sys
    from pumasim import plots
    if not sys.platform.startswith("linux"):
        pytest.skip("the worker's CPU time is read from /proc")
    fig, ax = plots.figure(1, 1, size=(6, 4))
    ax[0, 0].scatter(*np.random.default_rng(1).random((2, 1_500_000)), s=1)
    s = plots.Saver().start()
    s.stall_s = 0.3
    proc = s._proc
    s.submit(fig, tmp_path / "slow.png")
    done = s.finish()
    assert proc.returncode == 0 and str(tmp_path / "slow.png") in done


def test_a_failing_figure_write_is_an_error_and_leaves_no_file(tmp_path):
    from pumasim import plots
    from pumasim.recording import SaveError
    s = plots.Saver().start()
    s.submit(_fig("x"), tmp_path / "missing" / "a.png")
    with pytest.raises(SaveError, match="does not exist"):
        s.finish()
    assert not (tmp_path / "missing").exists()


def test_the_background_saver_keeps_the_callers_rcparams_and_the_last_figure(tmp_path):
    import matplotlib as mpl
    from pumasim import plots
    with mpl.rc_context({"savefig.facecolor": "yellow"}):
        plots.save(_fig("here"), tmp_path / "a.png")
        s = plots.Saver().start()
        s.max_pending = 100                    # everything to the worker
        s.submit(_fig("first"), tmp_path / "b.png")
        s.submit(_fig("here"), tmp_path / "b.png")   # the same path again: this one wins
        done = s.finish()
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    assert [b["text"] for b in done[str(tmp_path / "b.png")][0] if b["kind"] == "suptitle"] \
        == ["here"]


def test_closing_the_background_saver_leaves_whole_files_only(tmp_path):
    from pumasim import plots
    s = plots.Saver().start()
    s.max_pending = 100
    for i in range(6):
        s.submit(_fig(f"f{i}"), tmp_path / f"f{i}.png")
    s.close()                                  # mid-queue, perhaps mid-write
    left = sorted(p.name for p in tmp_path.iterdir())
    assert all(n.endswith(".png") and not n.startswith(".") for n in left), left
    assert all((tmp_path / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in left)


def test_a_user_models_angle_is_plotted_in_rad_whatever_its_name():
    """x_names of a model file are the user's: a planar arm's third coordinate named
    "theta" is its angle (rad), known from the robot's position axes, not from the name."""
    import pumasim
    from pumasim import plots
    link = {"alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 1.0, "com": [0.25, 0, 0],
            "inertia": [0, 0.005, 0.005]}
    arm = pumasim.model.from_dh(
        [link, dict(link, a=0.5)], end_effector=dict(link, a=0.5, mass=0, com=[0, 0, 0],
                                                     inertia=[0, 0, 0]),
        name="thetarm", opspace="planar", position_axes=["x", "y"], angle_weights=[1, 1],
        gravity=(0, -9.81, 0), variants={"thetarm": {"active": [1, 2], "opspace": "planar",
                                                     "position_axes": ["x", "y"],
                                                     "angle_weights": [1, 1],
                                                     "x_names": ["px", "py", "theta"]}})
    rec = pumasim.Simulator(pumasim.robot(arm)).run(0.02)
    assert rec.x_names == ("px", "py", "theta")
    fig = plots.plot_recording(rec, "x")
    assert [a.get_ylabel() for a in fig.axes] == ["px, py (m)", "theta (rad)"]
    plots._plt().close("all")
