"""Pins of the durability details that a mutation run of the suite found unpinned: which
signals a hold holds, where a handler defers, the second signal during a save, the watchdog
thread's end; what a save does to the disk (fsync, permissions, no probe left behind, the
stream's flush and a full disk); and the exact ends of the servo settings' ranges. Each test
fails on the one-line change named in its docstring."""
import os
import signal
import threading
import time

import numpy as np
import pytest

import pumasim
from pumasim import _signals
from pumasim.recording import (Interrupted, RecordingStream, atomic_write, check_writable,
                               interrupts, load_recording)


def _frame_in(folder):
    """A frame of ordinary code whose caller's code lives in ``folder`` (numba, llvmlite):
    the frame a signal lands on when numba's own Python calls back into ours."""
    got = {}

    def inner():
        import sys
        got["frame"] = sys._getframe()
    code = compile("call()\n", os.path.join(os.sep, "site", folder, "fake.py"), "exec")
    exec(code, {"call": inner})
    return got["frame"]


# -- signals --------------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                                 if hasattr(signal, n)])
def test_a_hold_holds_sigterm_and_sighup_as_well_as_ctrl_c(sig):
    """(_HELD[:1]: only SIGINT held; a SIGTERM while a chunk was kept lost its rows.)"""
    got = []
    old = signal.signal(sig, lambda s, f: got.append(s))
    try:
        with _signals.signals_held():
            signal.raise_signal(sig)
            assert got == []                    # waits for the block's end
        assert got == [sig]
    finally:
        signal.signal(sig, old)


def test_a_handler_set_inside_a_hold_stays_after_it():
    """(`if cur == self._hold` -> `if True`: the old handler was put back over it.)"""
    mine = lambda s, f: None                                    # noqa: E731
    old = signal.signal(signal.SIGTERM, lambda s, f: None)      # a handler the hold holds
    try:
        with _signals.signals_held():
            assert signal.getsignal(signal.SIGTERM) is not mine
            signal.signal(signal.SIGTERM, mine)
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, old)


@pytest.mark.parametrize("folder", ["numba", "llvmlite", "ctypes"])
def test_a_signal_under_numbas_own_code_is_sent_again_not_raised(folder, monkeypatch):
    """A frame called from numba's (or llvmlite's, ctypes') Python is no place to raise:
    the handler sends the signal again later. (Dropping "numba" from the unsafe folders,
    checking only the innermost frame (depth 1), or raising at once all passed before.)"""
    frame = _frame_in(folder)
    assert frame.f_code.co_filename == __file__ and not _signals.raise_is_safe(frame)
    assert _signals.raise_is_safe(frame, depth=1)        # (the caller is what is unsafe)
    sent = []
    monkeypatch.setattr(_signals, "redeliver", lambda s, delay=0.005: sent.append(s))
    assert _signals._when_safe(signal.SIGINT, frame) is None
    assert sent == [signal.SIGINT]
    with pytest.raises(KeyboardInterrupt):
        _signals._when_safe(signal.SIGINT, _frame_in("site-packages"))
    from pumasim.recording import _Signals
    s = _Signals()
    monkeypatch.setattr("pumasim.recording.redeliver", lambda sg: sent.append(sg))
    assert s._handler(signal.SIGTERM, frame) is None and s.raised is None
    assert sent[-1] == signal.SIGTERM


@pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="no SIGUSR1 on this system")
def test_a_signal_is_not_sent_again_once_its_handler_is_gone(monkeypatch):
    """(_resend without its callable() check: re-sent after the handler was reset to the
    default, the signal killed the process.)"""
    sent = []
    monkeypatch.setattr(signal, "raise_signal", sent.append)
    old = signal.signal(signal.SIGUSR1, signal.SIG_IGN)
    try:
        _signals._resend(signal.SIGUSR1)
        signal.signal(signal.SIGUSR1, signal.SIG_DFL)
        _signals._resend(signal.SIGUSR1)
        assert sent == []
        signal.signal(signal.SIGUSR1, lambda s, f: None)
        _signals._resend(signal.SIGUSR1)
        assert sent == [signal.SIGUSR1]
    finally:
        signal.signal(signal.SIGUSR1, old)


def test_a_second_signal_does_not_cut_the_save_short_and_the_watchdog_ends():
    """The first SIGINT/SIGTERM raises Interrupted; the ones after it are ignored until
    rearm (the save that follows must finish). (Without the second-signal return, the
    second Ctrl-C interrupted the save; without closing the wakeup pipe at exit, each
    interrupts() block left its watchdog thread running.)"""
    frame = _frame_in("site-packages")
    with interrupts() as sig:
        with pytest.raises(Interrupted):
            sig._handler(signal.SIGTERM, frame)
        assert sig._handler(signal.SIGINT, frame) is None          # during the save
        assert sig._handler(signal.SIGTERM, frame) is None
        sig.rearm()
        with pytest.raises(Interrupted):
            sig._handler(signal.SIGINT, frame)
        watch = [t for t in threading.enumerate() if t.name == "pumasim-signals"]
        assert watch
    for t in watch:
        t.join(5)
    assert not any(t.is_alive() for t in watch)


# -- the disk -------------------------------------------------------------------------------
def _rec():
    sim = pumasim.Simulator("puma3")
    sim.set_mode("jhold")
    return sim.run(0.02)


@pytest.mark.parametrize("ext", [".csv", ".npz", ".mat", ".txt"])
def test_a_save_is_fsynced_and_keeps_the_files_permissions(tmp_path, monkeypatch, ext):
    """(Without the fsync, a power cut after the rename could leave an empty file; without
    the chmod, re-saving a private (0600) recording made it world-readable.)"""
    rec = _rec()
    p = tmp_path / f"run{ext}"
    rec.save(p)
    os.chmod(p, 0o600)
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    rec.save(p)
    assert synced and (p.stat().st_mode & 0o777) == 0o600
    assert sorted(x.name for x in tmp_path.iterdir()) == [p.name]      # no temporary left


def test_checking_a_folder_leaves_nothing_in_it(tmp_path):
    """(Without the probe's unlink, every gather start and run --out left a .probe file.)"""
    check_writable(tmp_path / "run.csv")
    assert list(tmp_path.iterdir()) == []
    with atomic_write(tmp_path / "a.txt") as fh:
        fh.write("x")
    assert [x.name for x in tmp_path.iterdir()] == ["a.txt"]


def test_a_stream_flushes_on_time_and_keeps_rows_past_a_full_disk(tmp_path):
    """Small appends reach the disk within flush_s (else a kill lost them from Python's
    buffer); a write that fails (a full disk) keeps the rows in memory, and finishing to
    another file writes them all. Also: finishing "ok" drops a stale error."""
    rec = _rec()
    s = RecordingStream(tmp_path / "run.csv", "puma3", 3, 3, rec.mode_names, rec.x_names,
                        flush_s=0.0)
    size0 = s.part.stat().st_size
    s.append(rec)
    assert s.part.stat().st_size > size0                     # on disk already
    calls = []
    real = s._fh.write

    def full(b):
        calls.append(1)
        raise OSError(28, "No space left on device")
    s._fh.write = full
    s.append(rec)
    assert calls and s.error is not None
    s._fh.write = real
    target, n = s.finish("ok", "stale", target=tmp_path / "other.npz")
    back = load_recording(target)
    assert n == len(back) == s.rows and "error" not in back.meta


def test_a_part_with_impossible_sizes_is_refused(tmp_path):
    """(The n, m <= 64 check weakened: a part claiming n = 65 loaded as an empty recording.)"""
    rec = _rec()
    s = RecordingStream(tmp_path / "run.csv", "puma3", 3, 3, rec.mode_names, rec.x_names)
    s.append(rec)
    s.close()
    raw = s.part.read_bytes().replace(b'"n": 3', b'"n": 65', 1)
    s.part.write_bytes(raw)
    with pytest.raises(ValueError, match=r"bad part header \(sizes n=65, m=3\)"):
        load_recording(s.part)


# -- the ends of the servo settings' ranges ---------------------------------------------------
@pytest.mark.parametrize("name, ok, bad", [
    ("dt", [1e-5, 0.1], [9.9e-6, 0.1001, True]),
    ("substeps", [1, 1000], [0, 1001, True, 2.0]),
    ("record_every", [1, 10 ** 9], [0, 10 ** 9 + 1, True, 1.0])])
def test_the_servo_settings_accept_their_ends_and_nothing_past_them(name, ok, bad):
    sim = pumasim.Simulator("puma3")
    for v in ok:
        setattr(sim, name, v)
        assert getattr(sim, name) == v
    for v in bad:
        with pytest.raises(pumasim.InputError, match=name):
            setattr(sim, name, v)
        assert getattr(sim, name) == ok[-1]
    sim2 = pumasim.Simulator("puma3")
    sim2.run(0.0)
    with pytest.raises(pumasim.InputError, match="duration"):
        sim2.run(1e9 + 1)


def test_a_run_of_exactly_the_memory_limit_is_kept(monkeypatch):
    """(`need <= max_recording_bytes` -> `<`: a run of exactly the limit was refused.)"""
    sim = pumasim.Simulator("puma3")
    monkeypatch.setattr(sim, "max_recording_bytes", sim.recording_bytes(100))
    assert len(sim.run(100 * sim.dt)) == 100
    with pytest.raises(pumasim.InputError, match="max_recording_bytes"):
        sim.run(101 * sim.dt)


def test_a_streamed_run_leaves_sim_recording_alone(tmp_path, monkeypatch):
    """A run over the memory limit streams to its file; sim.recording keeps what it held
    (it got the last chunk appended, a piece that looked like the run)."""
    sim = pumasim.Simulator("puma3")
    sim.set_mode("proj2")
    before = len(sim.run(0.1))
    monkeypatch.setattr(sim, "max_recording_bytes", sim.recording_bytes(1000))
    rec = sim.run(20.0, out=tmp_path / "big.npz")
    assert rec.meta["streamed"] == str(tmp_path / "big.npz")
    assert len(sim.recording) == before
    assert len(load_recording(tmp_path / "big.npz")) == 10000


# -- a run's pieces, kept once ------------------------------------------------------------------
def _raise_in(monkeypatch, cls, name, call=1, after=False):
    """SIGINT (default handler) from inside ``cls.name`` at its call number ``call``
    (``after``: once the real call has returned)."""
    orig, calls = getattr(cls, name), []

    def wrapped(*a, **kw):
        calls.append(1)
        if len(calls) == call and not after:
            signal.raise_signal(signal.SIGINT)
        out = orig(*a, **kw)
        if len(calls) == call and after:
            signal.raise_signal(signal.SIGINT)
        return out
    monkeypatch.setattr(cls, name, wrapped)


def test_a_signal_as_the_stream_opens_leaves_no_part_behind(tmp_path, monkeypatch):
    """(Without the hold around the stream's opening, a signal right after the .part was
    created left it, and the next run to that file was refused.)"""
    sim = pumasim.Simulator("puma3")
    _raise_in(monkeypatch, RecordingStream, "__init__", after=True)
    with pytest.raises(KeyboardInterrupt):
        sim.run(0.5, out=tmp_path / "run.csv")
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    sim.run(0.1, out=tmp_path / "run.csv")
    assert len(load_recording(tmp_path / "run.csv")) == 50


def _python_law(tmp_path, body):
    f = tmp_path / "laws.py"
    f.write_text(body)
    sim = pumasim.Simulator("puma3")
    sim.warn = False
    sim.load_controller(f, compile=False)
    sim.set_mode("mine")
    return sim


def test_a_python_laws_piece_is_kept_once_when_a_signal_ends_its_keeping(tmp_path,
                                                                      monkeypatch):
    """A signal that lands as a Python law's chunk is streamed waits for the keeping to end
    (without the hold in keep(), the run kept the chunk a second time: every row twice in
    the file)."""
    sim = _python_law(tmp_path, "def mine(s):\n    return s.G\n")
    _raise_in(monkeypatch, RecordingStream, "append", after=True)
    with pytest.raises(KeyboardInterrupt):
        sim.run(10.0, out=tmp_path / "run.npz")
    ticks = int(round(sim.t / sim.dt))
    saved = load_recording(tmp_path / "run.npz")
    assert len(saved) == len(sim.recording) == ticks > 0
    assert np.all(np.diff(saved.t) > 0)


def test_a_signal_after_a_python_law_failed_keeps_its_piece_once(tmp_path, monkeypatch):
    """The law fails at its 100th call: the ticks before it are kept, and the rest of the
    chunk runs in float; a signal there must not keep the first piece again (`if not kept`
    -> `if True`: its 99 rows twice)."""
    from pumasim.sim import Simulator
    sim = _python_law(tmp_path, "calls = [0]\ndef mine(s):\n    calls[0] += 1\n"
                      "    if calls[0] == 100:\n        raise RuntimeError('a bug')\n"
                      "    return s.G\n")
    _raise_in(monkeypatch, Simulator, "_run_chunk", call=2)
    with pytest.raises(KeyboardInterrupt):
        sim.run(5.0)
    t = sim.recording.t
    assert len(t) == 99 and np.all(np.diff(t) > 0)
    assert sim.mode == "float"
