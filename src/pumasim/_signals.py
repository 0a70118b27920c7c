"""Signals around compiled code: where a signal handler may raise, and holding or re-sending
a signal until it may. No pumasim imports (the Robot, the servo loop and the recordings use
it)."""
from __future__ import annotations

import contextlib
import os
import signal as _signal
import _signal as _csignal      # (the same calls without the enum conversions: 4x faster)
import threading as _threading

__all__ = ["raise_is_safe", "redeliver", "signals_held", "interrupts_when_safe",
           "first_call_safe"]


_UNSAFE_DIRS = tuple(f"{os.sep}{d}{os.sep}" for d in ("numba", "llvmlite", "ctypes"))


def raise_is_safe(frame, depth=64):
    """False when an exception raised by a signal handler at ``frame`` could crash the
    interpreter or be lost: inside llvmlite or ctypes (numba loading compiled code from its
    cache, or unboxing a first-class function argument through ``_get_wrapper_address``: a
    KeyboardInterrupt there has ended in SIGSEGV or a double free), or inside a callback
    whose exceptions Python prints and ignores (``__del__``, weakref callbacks); and inside
    numba's own Python (a compile or a cache load cut short left numba's registries half
    written: "duplicate registration" errors from then on). So a Ctrl-C during a first
    compile takes effect when that kernel is compiled."""
    f = frame
    while f is not None and depth > 0:
        code = f.f_code
        name = code.co_filename
        if code.co_name in ("__del__", "_get_wrapper_address") or \
                name.endswith(("_weakrefset.py", "weakref.py")) or \
                any(d in name for d in _UNSAFE_DIRS):
            return False
        f, depth = f.f_back, depth - 1
    return True


def redeliver(signum, delay=0.005):
    """Send ``signum`` to this process again after ``delay`` seconds (from a helper thread;
    the main thread's handler runs again then)."""
    t = _threading.Timer(delay, _resend, (signum,))
    t.daemon = True
    t.start()


class interrupts_when_safe:
    """``with interrupts_when_safe():`` around a first call into numba (a compile, or a load
    from its cache, which runs llvmlite): where Python's own Ctrl-C handler is in place, it
    is replaced by one that raises KeyboardInterrupt only where that is safe
    (:func:`raise_is_safe`) and otherwise sends the signal again 5 ms later. Under a
    SIGINT every 2 ms, first calls crashed a plain Python session with a double free 5
    times in 6. Only the main thread, only the default handler: the CLI's handler does this
    itself, and a user's own handler is left alone."""

    __slots__ = ("old",)

    def __enter__(self):
        self.old = None
        if _threading.current_thread() is _threading.main_thread():
            with contextlib.suppress(ValueError, OSError):
                if _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
                    _signal.signal(_signal.SIGINT, _when_safe)
                    self.old = _signal.default_int_handler
        return self

    def __exit__(self, *exc):
        if self.old is not None:
            with contextlib.suppress(ValueError, OSError):
                if _signal.getsignal(_signal.SIGINT) is _when_safe:
                    _signal.signal(_signal.SIGINT, self.old)
        return False


_CALLED = set()          # id()s of the kernels first_call_safe has called once


def first_call_safe(kernel, *args):
    """``kernel(*args)``, its first call in this process under :class:`interrupts_when_safe`
    (that call compiles or loads it); later calls go straight through (a set lookup). For
    the numba kernels Python calls directly, outside the Robot's entry points and the servo
    loop's, which do the same."""
    if id(kernel) in _CALLED:
        return kernel(*args)
    with interrupts_when_safe():
        out = kernel(*args)
    _CALLED.add(id(kernel))
    return out


def _when_safe(signum, frame):
    if raise_is_safe(frame):
        raise KeyboardInterrupt
    redeliver(signum)


def _resend(signum):
    # not when the signal is now ignored or back to its default action (the program set it,
    # or the interpreter is shutting down: the default would kill the process)
    with contextlib.suppress(ValueError, OSError, TypeError):
        if callable(_signal.getsignal(signum)):
            _signal.raise_signal(signum)


_HELD = tuple(getattr(_signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
              if hasattr(_signal, n))


class signals_held:
    """``with signals_held():`` a Python signal handler (Ctrl-C's KeyboardInterrupt, the
    CLI's :class:`Interrupted`) waits until the block ends, then runs as it would have.

    For calls into compiled code whose argument unboxing runs Python: numba unboxes a
    first-class function argument by calling back into Python (llvmlite), and an exception
    raised by a handler in there crashed the interpreter (SIGSEGV, once in about 50 Ctrl-C's
    of a scripted gather). Only the main thread receives signals; elsewhere, and for
    handlers that act in C (SIG_DFL, SIG_IGN), this does nothing. Costs a few us a call
    (getsignal and signal are system calls)."""

    __slots__ = ("old", "pending")

    def __enter__(self):
        self.old, self.pending = [], []
        if _threading.current_thread() is _threading.main_thread():
            for sig in _HELD:
                h = _csignal.getsignal(sig)
                if getattr(h, "__func__", None) is signals_held._hold:
                    continue            # inside another hold already: it waits there
                if callable(h):
                    with contextlib.suppress(ValueError, OSError):
                        _csignal.signal(sig, self._hold)
                        self.old.append((sig, h))
        return self

    def _hold(self, signum, frame):
        self.pending.append((signum, frame))

    def __exit__(self, *exc):
        now = {}
        for sig, h in self.old:
            with contextlib.suppress(ValueError, OSError):
                cur = _csignal.getsignal(sig)
                if cur == self._hold:         # still ours: put the old one back
                    _csignal.signal(sig, h)
                    cur = h
                now[sig] = cur                # (a handler set inside the block stays)
        for signum, _ in self.pending:        # as if it had come now (raises, typically)
            h = now.get(signum)
            if callable(h):
                h(signum, None)
        return False
