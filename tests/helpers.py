import numpy as np

ROBOTS = ["rrr", "puma1", "puma3", "puma4", "puma560"]


def random_q(robot, rng, N):
    lo = np.maximum(robot.q_min, -np.pi)
    hi = np.minimum(robot.q_max, np.pi)
    return rng.uniform(lo, hi, size=(N, robot.dof))


def wait_until(cond, timeout=20.0, every=0.1):
    """Poll ``cond()`` until it is true (True) or ``timeout`` seconds pass (False)."""
    import time
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        time.sleep(every)
    return False


CHROMIUM_FLAGS = ("--headless --no-sandbox --disable-gpu --disable-background-networking "
                  "--disable-component-update --disable-sync --no-first-run").split()


def start_browser(window_size="1200,800", extra=()):
    """Headless Chromium through Selenium (the flags of CHROMIUM_FLAGS). Without chromium /
    chromedriver on PATH the test is skipped, or fails when PUMASIM_REQUIRE_BROWSER is set
    (CI, .ci/run, which installs them)."""
    import os
    import shutil
    import pytest
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        if os.environ.get("PUMASIM_REQUIRE_BROWSER"):
            pytest.fail("headless Chromium is required here (PUMASIM_REQUIRE_BROWSER) but "
                        "chromium / chromedriver are not on PATH")
        pytest.skip("headless Chromium not installed (Debian: chromium chromium-driver); "
                    ".ci/run installs it")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    for f in (*CHROMIUM_FLAGS, f"--window-size={window_size}", *extra):
        opts.add_argument(f)
    opts.binary_location = chromium
    return webdriver.Chrome(service=Service(driver), options=opts)


def said(sh):
    """What the shell fixture ``sh`` printed since the last call (and forget it)."""
    text = "\n".join(sh.lines)
    sh.lines.clear()
    return text


def law_sim(tmp_path, source, mode, compile=True, robot="puma3"):
    """A Simulator with the law file ``source`` (written to tmp_path/laws.py) loaded
    (``compile`` as load_controller's) and in ``mode``."""
    import pumasim
    f = tmp_path / "laws.py"
    f.write_text(source)
    sim = pumasim.Simulator(robot)
    sim.load_controller(f, compile=compile)
    sim.set_mode(mode)
    return sim
