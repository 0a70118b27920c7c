"""simulate_batch(..., client=) on a local Dask cluster (two worker processes, one thread each):
the same arrays as a local call, bit for bit and in the same order, for built-in laws and a
compiled user law; the same errors."""
import numpy as np
import pytest

import pumasim
from pumasim._dask import chunk_edges
from pumasim.sim import batch_runs, proj1_goal

distributed = pytest.importorskip("distributed")

LAW = '''
import numpy as np

def proj2(state):
    F = -state.kp * (state.x - state.xd) - state.kv * (state.dx - state.dxd)
    return state.J.T @ F + state.G

def hold(state):
    return -state.kp * state.q - state.kv * state.dq + state.G
'''


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def law(tmp_path_factory):
    p = tmp_path_factory.mktemp("dask_law") / "sweep_laws.py"
    p.write_text(LAW)
    return p


def same(a, b, every=5):
    """Equal bit for bit. A diverged run's rows after its last recorded tick are left
    unwritten by simulate_batch (np.empty), so only its recorded rows are compared."""
    assert a.keys() == b.keys()
    rows = -(-b["ticks"] // every)
    for k in a:
        assert a[k].shape == b[k].shape, k
        assert a[k].dtype == b[k].dtype, k
        if a[k].ndim >= 2:
            for i in np.flatnonzero(b["status"] != 0):
                a[k][i, rows[i]:] = b[k][i, rows[i]:] = 0.0
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)   # exact (NaN == NaN)


def gains(n, seed=0):
    rng = np.random.default_rng(seed)
    kp = rng.uniform(0.5, 1.5, (n, 3)) * [5000, 4500, 180]
    kv = rng.uniform(0.5, 1.5, (n, 3)) * [100, 90, 3.6]
    return kp, kv


def test_chunks_cover_the_runs_in_order():
    for N, w, c in [(1, 2, None), (7, 2, 3), (100, 2, None), (1000, 8, None), (5, 1, 100)]:
        e = chunk_edges(N, w, c)
        assert e[0] == 0 and e[-1] == N and all(a < b for a, b in zip(e, e[1:]))
    assert batch_runs("proj2", None, None, np.ones((4, 3)), None) == 4
    with pytest.raises(ValueError, match="batch sizes disagree"):
        batch_runs("njhold", np.zeros((2, 3)), None, np.ones((4, 3)), None)
    with pytest.raises(ValueError, match="plans from the initial state"):
        batch_runs("proj1", np.zeros((2, 3)))
    with pytest.raises(ValueError, match="unknown 'nosuch'"):
        batch_runs("nosuch")


def test_builtin_sweep_equals_a_local_call(client):
    """proj2 with friction and torque limits, a different kp / kv per run, in several chunks
    (some runs of the local call's thread pool, some of its first thread)."""
    kp, kv = gains(37)
    q0 = proj1_goal(pumasim.robot("puma3"))
    kw = dict(duration=0.3, kp=kp, kv=kv, q0=q0, record_every=3)
    ref = pumasim.simulate_batch("puma3", "proj2", **kw)
    from pumasim._dask import simulate_batch_dask
    out = simulate_batch_dask(client, "puma3", "proj2", (), dict(kw), 37, chunk_size=10,
                              progress=False, run=pumasim.simulate_batch)
    same(out, ref, every=3)
    same(pumasim.simulate_batch("puma3", "proj2", client=client, **kw), ref, every=3)
    same(pumasim.simulate_batch("puma3", "proj2", threads=1, **kw), ref, every=3)


def test_a_chunk_runs_on_one_thread_of_its_worker(client, monkeypatch):
    """The workers' threads are the parallelism: each chunk is a simulate_batch call with
    threads=1 (else every worker would start a thread per core)."""
    from pumasim import _dask
    kp, kv = gains(20)
    kw = dict(duration=0.05, kp=kp, kv=kv, q0=proj1_goal(pumasim.robot("puma3")))
    captured = {}

    def fake_dask(client_, robot, mode, goal, kwargs, N, run, law=None):
        captured.update(kwargs)
        return run(robot, mode, *goal, **kwargs)
    monkeypatch.setattr(_dask, "simulate_batch_dask", fake_dask)
    pumasim.simulate_batch("puma3", "proj2", client=client, **kw)
    assert captured["threads"] == 1


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_threads_must_be_a_positive_integer(bad):
    with pytest.raises(pumasim.InputError, match="threads must be an integer >= 1"):
        pumasim.simulate_batch("puma3", "proj2", duration=0.01, threads=bad)


def test_per_run_initial_states_and_a_goal(client):
    """njgoto with one q0 and dq0 per run (a mode that does not plan from the start), and a
    goal argument; one diverging run keeps its status and ticks."""
    rng = np.random.default_rng(1)
    q0 = rng.uniform(-0.5, 0.5, (9, 3))
    dq0 = rng.uniform(-1, 1, (9, 3))
    dq0[4] = 200.0                                   # over dq_bound: diverges at once
    kw = dict(duration=0.2, q0=q0, dq0=dq0, friction=False, substeps=2)
    ref = pumasim.simulate_batch("puma3", "njgoto", 0.1, 0.2, 0.3, **kw)
    out = pumasim.simulate_batch("puma3", "njgoto", 0.1, 0.2, 0.3, client=client, **kw)
    same(out, ref)
    assert out["status"][4] != 0 and (out["status"] == 0).sum() == 8


def test_compiled_user_law_equals_a_local_call(client, law):
    """A controller file runs compiled on the workers (its text is shipped, not its path)."""
    kp, kv = gains(21, seed=2)
    q0 = proj1_goal(pumasim.robot("puma3"))
    kw = dict(duration=0.3, kp=kp, kv=kv, q0=q0, controller=law)
    ref = pumasim.simulate_batch("puma3", "proj2", **kw)
    out = pumasim.simulate_batch("puma3", "proj2", client=client, **kw)
    same(out, ref)
    builtin = pumasim.simulate_batch("puma3", "proj2", duration=0.3, kp=kp, kv=kv, q0=q0)
    np.testing.assert_allclose(out["q"], builtin["q"], atol=1e-9)
    # a law that is not a built-in mode, one q0 per run
    q0s = np.random.default_rng(3).uniform(-0.3, 0.3, (5, 3))
    with pytest.raises(ValueError, match="plans from the initial state"):
        pumasim.simulate_batch("puma3", "hold", duration=0.1, q0=q0s, controller=law,
                               client=client)


def test_errors_are_the_local_ones(client, law):
    with pytest.raises(ValueError, match="batch sizes disagree"):
        pumasim.simulate_batch("puma3", "proj2", kp=np.ones((3, 3)), kv=np.ones((2, 3)),
                               client=client)
    with pytest.raises(ValueError, match="unknown 'nomode'"):
        pumasim.simulate_batch("puma3", "nomode", client=client)
    with pytest.raises(ValueError, match="no law 'nolaw'"):
        pumasim.simulate_batch("puma3", "nolaw", duration=0.1, controller=law, client=client)
    with pytest.raises(ValueError, match="kp"):
        pumasim.simulate_batch("puma3", "proj2", duration=0.1, kp=[-1.0, 1, 1],
                               client=client)


class _NoWorkers:
    """A client that fails the test if it is asked to run anything."""

    def submit(self, *a, **k):
        raise AssertionError("a worker was asked")

    def nthreads(self):
        return {"w": 1}


def test_a_bad_sweep_is_refused_before_any_worker_is_asked(tmp_path, law):
    """A law that does not compile took 25 to 52 s to fail on a 2-worker cluster, once a
    chunk, naming a temporary file; a bad q0, gain or goal also failed on the workers
    (helper-37). They are refused on the client, as a local call refuses them."""
    py = tmp_path / "py_laws.py"
    py.write_text("import json\ndef mypd(state):\n    json.dumps([1])\n    return state.G\n")
    for kw, msg in ((dict(mode="mypd", controller=py), r"a batch runs compiled laws only"),
                    (dict(mode="proj2", q0=np.zeros(5)), r"q0"),
                    (dict(mode="proj2", kv=[1, -1, 1]), r"kv of proj2"),
                    (dict(mode="njmove", goal=(1, 2)), r"njmove"),
                    (dict(mode="nolaw", controller=law), r"no law 'nolaw'")):
        mode, goal = kw.pop("mode"), kw.pop("goal", ())
        with pytest.raises(ValueError, match=msg):
            pumasim.simulate_batch("puma3", mode, *goal, duration=0.1, client=_NoWorkers(),
                                   **kw)


def test_a_module_beside_the_law_file_reaches_the_workers(client, tmp_path):
    """A law file importing a module beside it (``from mylib2 import pd``) ran locally and
    failed on the cluster, "No module named 'mylib2'", naming a temporary path: only the
    file's text was sent (helper-37). The modules it imports from its folder go with it."""
    d = tmp_path / "lib2"
    (d / "gainpkg").mkdir(parents=True)
    (d / "mylib2.py").write_text("from numba import njit\nfrom gainpkg.k import KV\n"
                                 "@njit\ndef pd(q, dq, G):\n    return G - 50.0 * q - KV * dq\n")
    (d / "gainpkg" / "__init__.py").write_text("")
    (d / "gainpkg" / "k.py").write_text("KV = 10.0\n")
    f = d / "laws_lib2.py"
    f.write_text("from mylib2 import pd\ndef mypd(state):\n"
                 "    return pd(state.q, state.dq, state.G)\n")
    kw = dict(duration=0.3, dq0=np.linspace(0, 1, 6)[:, None] * [1, -1, 1], controller=f)
    local = pumasim.simulate_batch("puma3", "mypd", **kw)
    remote = pumasim.simulate_batch("puma3", "mypd", client=client, **kw)
    same(remote, local)


def test_settings_reach_the_workers_and_bad_ones_are_refused_locally(client):
    """simulate_batch(settings=...) on the cluster equals the local call with them (sbound
    reaches the decoupled laws near a singularity), and a bad one is refused before any
    worker is asked."""
    kp, kv = gains(5, seed=3)
    kw = dict(duration=0.3, kp=kp, kv=kv, q0=[0.0, 0.02, 0.0], record_every=3,
              settings={"sbound": 0.3, "vmax": 0.2})
    ref = pumasim.simulate_batch("puma3", "goto", 0.6, 0.3, 0.0, **kw)
    plain = pumasim.simulate_batch("puma3", "goto", 0.6, 0.3, 0.0,
                                   **{k: v for k, v in kw.items() if k != "settings"})
    assert not np.array_equal(ref["tau"], plain["tau"])          # the settings acted
    same(pumasim.simulate_batch("puma3", "goto", 0.6, 0.3, 0.0, client=client, **kw), ref,
         every=3)
    with pytest.raises(ValueError, match="setting sbound must be in"):
        pumasim.simulate_batch("puma3", "goto", 0.6, 0.3, 0.0, client=client,
                               settings={"sbound": 2.0})


def test_ctrl_c_keeps_the_chunks_that_came_back(client, monkeypatch):
    """Ctrl-C during a sweep on the cluster cancels what is left, as before, and now
    raises carrying ``.result``: the chunks that came back in their places (bit for bit
    the local call's), the others NaN, status NOT_RUN, 0 ticks (before: every run lost).
    The Ctrl-C lands just after the first chunk is taken."""
    import signal
    from pumasim.sim import NOT_RUN
    kp, kv = gains(400, seed=3)
    real = distributed.as_completed

    def first_then_ctrl_c(futures):
        it = iter(real(futures))
        yield next(it)
        signal.raise_signal(signal.SIGINT)
        yield from it
    monkeypatch.setattr(distributed, "as_completed", first_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt) as e:
        pumasim.simulate_batch("puma3", "proj2", client=client, duration=0.5, kp=kp, kv=kv)
    r = e.value.result
    ran = r["status"] != NOT_RUN
    assert 0 < ran.sum() < 400
    assert np.all(r["ticks"][~ran] == 0) and np.isnan(r["q"][~ran]).all()
    idx = np.flatnonzero(ran)
    ref = pumasim.simulate_batch("puma3", "proj2", duration=0.5, kp=kp[idx], kv=kv[idx])
    same({k: (v if k == "t" else v[idx]) for k, v in r.items()}, ref)



def test_a_worker_s_law_folder_changes_with_its_modules():
    """The worker's copy of a law file is kept per content: the modules beside it are part
    of that content (an edited mylib.py gets a folder of its own)."""
    from pathlib import Path
    from pumasim._dask import _law_file
    a = _law_file("l.py", "T = 1\n", (("mylib.py", "K = 1\n"),))
    b = _law_file("l.py", "T = 1\n", (("mylib.py", "K = 2\n"),))
    assert a != b and (Path(b).parent / "mylib.py").read_text() == "K = 2\n"
