"""The closed-form dynamics of planar arms (pumasim._closedform): generated from the symbolic
derivation, checked against the general kernels, used by the servo loop's physics."""
import os
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import pumasim
from pumasim import _closedform as cf
from pumasim import _simkernels as sk
from pumasim.model import Model
from pumasim.robot import Robot, register_robot, robot

def planar_arm():
    """A planar arm with what the course's lacks: joint offsets, d offsets, a flipped axis
    (alpha = pi), COMs off the link axes, motor inertia and gravity with a part along the
    joint axes."""
    L = [dict(alpha=0, a=0, d=0, theta=0.3, mass=2.0, com=[0.2, 0.03, 0.01],
              inertia=[0.03, 0.04, 0.05], motor_inertia=0.4),
         dict(alpha=0, a=0.5, d=0.1, theta=-0.2, mass=1.5, com=[0.25, -0.02, 0.0],
              inertia=[0.02, 0.02, 0.03], motor_inertia=0.2),
         dict(alpha=np.pi, a=0.4, d=0, theta=0, mass=0.7, com=[0.1, 0.0, 0.05],
              inertia=[0.002, 0.003, 0.004])]
    return Robot(Model.from_dh(L, name="planar_offsets", gravity=(0.0, -9.81, -2.0),
                               opspace="position", position_axes=["x", "y"]))


def _states(n, k=20, seed=3):
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (k, n)), rng.uniform(-4, 4, (k, n))


def _eval(fn, q, dq):
    n = q.shape[0]
    A, h, G = np.full((n, n), np.nan), np.full(n, np.nan), np.full(n, np.nan)
    fn(q, dq, A, h, G)
    return A, h, G


@pytest.mark.parametrize("name", ["puma3", "rrr", "planar_arm"])
def test_closed_form_equals_general_kernels(name):
    r = planar_arm() if name == "planar_arm" else robot(name)
    fn = cf.closed_form(r)
    assert fn is not None, cf.why_not(r)
    Q, DQ = _states(r.dof)
    for q, dq in zip(Q, DQ):
        A, h, G = _eval(fn, q, dq)
        np.testing.assert_allclose(A, r.mass_matrix(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(G, r.gravity(q), rtol=0, atol=1e-11)
        np.testing.assert_allclose(h, r.bias(q, dq) + r.gravity(q), rtol=0, atol=1e-11)
        assert np.array_equal(A, A.T)


def test_not_planar_runs_the_general_kernels():
    r = robot("puma560")
    assert cf.closed_form(r) is None
    assert "planar" in cf.why_not(r)


def _runs(monkeypatch, tmp_path, on, name="puma3", **kw):
    """proj2 (friction, torque limits, joint stops: the stiction and stop paths), a Python
    law and a batch, with the closed form on or off."""
    monkeypatch.setenv("PUMASIM_CLOSED_FORM", "1" if on else "0")
    out = {}
    sim = pumasim.Simulator(name, friction=True, torque_limits=True, **kw)
    assert (sim.closed_form() is not None) == on
    assert bool(sim.physics_record().flags[sk.FLAG_CLOSED_FORM]) == on
    sim.set_mode("proj2")
    out["proj2"] = sim.run(2.0).q
    sim.set_mode("float")
    out["float"] = sim.run(1.0).q                     # falls, sticks, hits the stops
    law = tmp_path / "pd.py"
    law.write_text("def jhold(s):\n    return s.G - 20.0 * (s.q - s.qd) - 4.0 * s.dq\n")
    sim = pumasim.Simulator(name, friction=True)
    sim.load_controller(law, compile=False)
    sim.set_mode("jhold")
    out["python"] = sim.run(0.5).q
    rng = np.random.default_rng(1)
    kp = np.array([400.0, 400.0, 40.0]) * rng.uniform(0.5, 1.5, (6, 3))
    out["batch"] = pumasim.simulate_batch(name, "proj2", duration=1.0, kp=kp,
                                          kv=np.sqrt(kp), friction=True,
                                          torque_limits=True)["q"]
    return out


def test_the_physics_with_the_closed_form_equals_the_general_kernels(monkeypatch, tmp_path):
    """The servo loop's physics (compiled loop, Python-law tick, batch) calls the closed form
    for puma3: the same motion as the general kernels, to rounding."""
    on, off = _runs(monkeypatch, tmp_path, True), _runs(monkeypatch, tmp_path, False)
    for k in on:
        assert on[k].shape == off[k].shape
        np.testing.assert_allclose(on[k], off[k], rtol=0, atol=1e-9, err_msg=k)


def test_not_planar_runs_the_general_kernels_without_sympy(tmp_path):
    """puma560 has no closed form (and does not import sympy to find out); a second process
    loads puma3's from the cache (no sympy either) and gets the same numbers."""
    code = textwrap.dedent("""
        import sys, numpy as np, pumasim
        from pumasim import _closedform as cf
        r6 = pumasim.robot("puma560")
        sim = pumasim.Simulator("puma560")
        sim.set_mode("float"); sim.run(0.01)
        assert cf.closed_form(r6) is None and "planar" in cf.why_not(r6)
        fn = cf.closed_form(pumasim.robot("puma3"))
        A, h, G = np.empty((3, 3)), np.empty(3), np.empty(3)
        fn(np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 0.5]), A, h, G)
        print("sympy" in sys.modules, repr(float(A[0, 1])), repr(float(h[2])))
    """)
    r = robot("puma3")
    fn = cf.closed_form(r)
    A, h, G = _eval(fn, np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 0.5]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env=dict(os.environ))
    assert out.returncode == 0, out.stderr
    imported, a01, h2 = out.stdout.split()
    assert imported == "False"
    assert float(a01) == A[0, 1] and float(h2) == h[2]
    assert "deriving" not in out.stderr


@pytest.fixture
def fresh_cache(monkeypatch, tmp_path):
    """closed_form with an empty cache folder and nothing loaded in this process."""
    monkeypatch.setattr(cf, "_LOADED", {})
    monkeypatch.setattr(cf, "_WHY", {})
    monkeypatch.setattr(cf, "cache_dir", lambda: tmp_path / "cf")
    return tmp_path / "cf"


def test_generated_once_and_kept(fresh_cache, capsys):
    r = planar_arm()
    fn = cf.closed_form(r)
    assert fn is not None
    assert "deriving the closed-form dynamics of planar_offsets once" in capsys.readouterr().err
    files = list(fresh_cache.glob("dyn_*.py"))
    assert len(files) == 1 and "def dynamics(q, dq, A, h, G):" in files[0].read_text()
    assert cf.closed_form(r) is fn                    # (in this process: kept)


def test_a_wrong_closed_form_is_refused(fresh_cache, monkeypatch):
    """Code that disagrees with the general kernels is never used: a run gets the general
    kernels, and why_not says by how much it differed."""
    _refused_and_kept(monkeypatch, robot("puma3"), ("    A[0, 0] = ", "    A[0, 0] = 1e-6 + "),
                      "differs from the general kernels by")
    sim = pumasim.Simulator("puma3")
    assert sim.closed_form() is None and not sim.physics_record().flags[sk.FLAG_CLOSED_FORM]
    sim.set_mode("proj2")
    assert sim.run(0.1).status == "ok"


@pytest.mark.parametrize("damage", ["cut", "line", "garbage"])
def test_a_damaged_kept_file_is_generated_again(fresh_cache, damage):
    """A kept file that is not whole (cut anywhere, a line lost, garbage) is never trusted:
    its seal (the sha256 of the rest) does not match, and the code is generated again."""
    r = robot("rrr")
    assert cf.closed_form(r) is not None
    k = cf.key(r.kernel_model)
    f = fresh_cache / f"dyn_{k}.py"
    text = f.read_text()
    lines = text.splitlines(keepends=True)
    if damage == "cut":
        f.write_text(text[:len(text) // 2])
    elif damage == "line":                     # the last h[...] line gone, the seal kept
        i = max(j for j, ln in enumerate(lines) if ln.lstrip().startswith("h["))
        f.write_text("".join(lines[:i] + lines[i + 1:]))
    else:
        f.write_bytes(b"\xff\xfe garbage")
    cf._LOADED.clear()
    fn = cf.closed_form(r)
    assert fn is not None, cf.why_not(r)
    assert f.read_text() == text                    # generated again, the same text
    q, dq = np.array([0.3, -0.4, 0.5]), np.array([1.0, 2.0, -1.0])
    A, h, G = _eval(fn, q, dq)
    np.testing.assert_allclose(h, r.bias(q, dq) + r.gravity(q), rtol=0, atol=1e-11)


def test_an_unwritable_cache_still_runs_the_closed_form(fresh_cache, monkeypatch, tmp_path,
                                                        capsys):
    """A cache folder that cannot be written: the code is compiled in memory for this
    process (said once), and no file is left anywhere."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setattr(cf, "cache_dir", lambda: blocker / "cf")
    r = robot("rrr")
    assert cf.closed_form(r) is not None, cf.why_not(r)
    assert cf.closed_form(r) is not None
    assert capsys.readouterr().err.count("this process only") == 1
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["file"]


def test_another_process_generating_is_waited_for(fresh_cache, monkeypatch):
    """While another process holds the lock of a key, this one waits for its file instead
    of deriving the same code at the same time."""
    r = robot("rrr")
    k = cf.key(r.kernel_model)
    text = cf.source(r.model)
    fresh_cache.mkdir(parents=True)
    lock = fresh_cache / f"dyn_{k}.lock"
    lock.write_text("")

    def other():
        time.sleep(0.3)
        cf._write(fresh_cache / f"dyn_{k}.py", cf._sealed(text))
        lock.unlink()
    th = threading.Thread(target=other)
    th.start()
    monkeypatch.setattr(cf, "source", lambda model: pytest.fail("derived twice"))
    try:
        assert cf.closed_form(r) is not None, cf.why_not(r)
    finally:
        th.join()


def test_nearly_parallel_axes_of_a_small_arm_are_refused(fresh_cache):
    """alpha = 3.14159 (not pi) on a 4 cm arm: close enough to parallel for the planar
    derivation, which then drops the tilt; the check (relative to the entries' size, however
    small) refuses it, and the general kernels run."""
    def link(**kw):
        return dict(dict(alpha=0.0, a=0.04, d=0.0, theta=0.0, mass=0.0032,
                         com=[0.02, 0.0, 0.012], inertia=[4e-7] * 3), **kw)
    r = Robot(Model.from_dh([link(a=0.0), link(alpha=3.14159), link()], name="mini",
                            opspace="position", position_axes=["x", "y"]))
    assert cf.closed_form(r) is None
    assert "differs from the general kernels" in cf.why_not(r)


def test_more_joints_than_max_dof_run_the_general_kernels(monkeypatch):
    links = [dict(alpha=0, a=0.0 if j == 0 else 0.3, d=0, theta=0, mass=1.0,
                  com=[0.15, 0, 0], inertia=[0.001, 0.002, 0.002])
             for j in range(cf.MAX_DOF + 1)]
    r = Robot(Model.from_dh(links, name="long", opspace="position", position_axes=["x", "y"]))
    monkeypatch.setattr(cf, "source", lambda model: pytest.fail("derived"))
    assert cf.closed_form(r) is None and "derived for at most" in cf.why_not(r)


@pytest.mark.parametrize("value", ["0", "off", "OFF", "False", " no "])
def test_switched_off(monkeypatch, value):
    monkeypatch.setenv("PUMASIM_CLOSED_FORM", value)
    r = robot("puma3")
    assert cf.closed_form(r) is None
    assert cf.why_not(r) == f"PUMASIM_CLOSED_FORM={value.strip()}"


def test_a_python_law_does_not_derive(fresh_cache, tmp_path, capsys):
    """A Python law's tick runs the general kernels: its run derives nothing."""
    law = tmp_path / "pd.py"
    law.write_text("def jhold(s):\n    return s.G - 20.0 * (s.q - s.qd) - 4.0 * s.dq\n")
    sim = pumasim.Simulator(register_robot(planar_arm()), friction=False)
    sim.load_controller(law, compile=False)
    sim.set_mode("jhold")
    assert sim.run(0.05).status == "ok"
    assert "deriving" not in capsys.readouterr().err and not fresh_cache.exists()


def test_code_numba_refuses_is_kept_as_refused(fresh_cache, monkeypatch):
    _refused_and_kept(monkeypatch, robot("rrr"), ("math.sin(", 'getattr(math, "sin")('),
                      "numba does not compile its code")      # (Python: fine; numba: no)


def _refused_and_kept(monkeypatch, r, edit, expect):
    """Generated code with ``edit`` (old, new) made to it is refused saying ``expect``, and
    kept so: the next process does not derive it again."""
    good = cf.source(r.model)
    bad = good.replace(*edit, 1)
    assert bad != good
    monkeypatch.setattr(cf, "source", lambda model: bad)
    assert cf.closed_form(r) is None
    why = cf.why_not(r)
    assert expect in why
    monkeypatch.setattr(cf, "_LOADED", {})
    monkeypatch.setattr(cf, "source", lambda model: pytest.fail("derived again"))
    assert cf.closed_form(r) is None and cf.why_not(r) == why


def test_a_failure_of_this_process_is_not_kept(fresh_cache, monkeypatch):
    """Out of memory (or a missing module) while deriving: the general kernels run, and the
    next process derives again (nothing kept, the lock released)."""
    r = robot("rrr")
    calls = []

    def oom(model):
        calls.append(1)
        raise MemoryError("test")
    monkeypatch.setattr(cf, "source", oom)
    assert cf.closed_form(r) is None and "MemoryError" in cf.why_not(r)
    assert not list(fresh_cache.glob("dyn_*"))
    monkeypatch.setattr(cf, "_LOADED", {})
    assert cf.closed_form(r) is None and len(calls) == 2


def test_ctrl_c_while_deriving_leaves_no_lock(fresh_cache, monkeypatch):
    r = robot("rrr")

    def interrupted(model):
        raise KeyboardInterrupt
    monkeypatch.setattr(cf, "source", interrupted)
    with pytest.raises(KeyboardInterrupt):
        cf.closed_form(r)
    assert not list(fresh_cache.glob("*"))
    monkeypatch.undo()


def test_a_lock_left_by_a_dead_process_is_taken_over(fresh_cache):
    r = robot("rrr")
    k = cf.key(r.kernel_model)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    fresh_cache.mkdir(parents=True)
    (fresh_cache / f"dyn_{k}.lock").write_text(dead)
    t0 = time.monotonic()
    assert cf.closed_form(r) is not None, cf.why_not(r)
    assert time.monotonic() - t0 < 30.0 and not (fresh_cache / f"dyn_{k}.lock").exists()


@pytest.mark.parametrize("edit", [("    h[0] = ", "    h[0] = 1e-6 + "),
                                  ("    G[2] = ", "    G[2] = 1e-6 + "),
                                  ("    A[0, 0] = ", "    A[0, 0] = math.nan + ")])
def test_wrong_h_g_or_nan_is_refused(fresh_cache, monkeypatch, edit):
    _refused_and_kept(monkeypatch, robot("rrr"), edit, "differs from the general kernels by")


def test_a_numba_refusal_is_kept_in_the_file(fresh_cache, monkeypatch):
    r = robot("rrr")
    good = cf.source(r.model)
    monkeypatch.setattr(cf, "source", lambda model: good.replace("math.sin(",
                                                                 'getattr(math, "sin")(', 1))
    assert cf.closed_form(r) is None
    kept = cf._read_kept(fresh_cache / f"dyn_{cf.key(r.kernel_model)}.py")
    assert kept.startswith(cf.REFUSED) and "numba does not compile" in kept


def test_five_planar_joints_are_not_derived(monkeypatch):
    links = [dict(alpha=0, a=0.0 if j == 0 else 0.3, d=0, theta=0, mass=1.0,
                  com=[0.15, 0, 0], inertia=[0.001, 0.002, 0.002]) for j in range(5)]
    r = Robot(Model.from_dh(links, name="five", opspace="position", position_axes=["x", "y"]))
    monkeypatch.setattr(cf, "source", lambda model: pytest.fail("derived"))
    assert cf.closed_form(r) is None and "derived for at most 4" in cf.why_not(r)


def test_the_key_follows_the_code(monkeypatch):
    K = robot("puma3").kernel_model
    k = cf.key(K)
    monkeypatch.setattr(cf, "_code_hash", lambda: b"another derivation")
    assert cf.key(K) != k


def test_the_physics_runs_the_closed_form_it_is_given(fresh_cache, monkeypatch):
    """A closed form that is off by a constant torque (and let through the check): the run
    moves differently, so the physics does call it; with it off the run is the general
    kernels' again."""
    r = robot("puma3")
    good = cf.source(r.model)
    monkeypatch.setattr(cf, "source", lambda model: good.replace("    h[0] = ", "    h[0] = 5.0 + ", 1))
    monkeypatch.setattr(cf, "check", lambda fn, robot: 0.0)

    def run():
        sim = pumasim.Simulator("puma3", friction=False)
        sim.set_mode("float")
        return sim.run(0.2).q
    planted = run()
    monkeypatch.setenv("PUMASIM_CLOSED_FORM", "0")
    general = run()
    assert np.abs(planted - general).max() > 1e-3


def test_a_python_tick_given_a_closed_form_record_still_runs_the_general_kernels(
        monkeypatch, tmp_path):
    """python_tick gives the physics no closed form: even with the record's flag set (a
    caller that forgot to clear it), its physics is the general kernels'."""
    law = tmp_path / "pd.py"
    law.write_text("def jhold(s):\n    return s.G - 20.0 * (s.q - s.qd) - 4.0 * s.dq\n")

    def run():
        sim = pumasim.Simulator("puma3", friction=False)
        sim.load_controller(law, compile=False)
        sim.reset([0.3, -0.5, 0.4], [1.0, -1.0, 2.0])
        sim.set_mode("jhold")
        rec = sim.run(0.2)
        assert sim.mode == "jhold" and rec.status == "ok"
        return rec.q
    ref = run()
    real = pumasim.Simulator.physics_record
    monkeypatch.setattr(pumasim.Simulator, "physics_record",
                        lambda self, closed_form=True: real(self, True))
    forced = run()
    np.testing.assert_allclose(forced, ref, rtol=0, atol=1e-12)
