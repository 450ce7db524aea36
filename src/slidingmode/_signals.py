"""Signal handlers that raise (Ctrl-C's ``KeyboardInterrupt``, SIGTERM's ``SystemExit``) without
losing their exception to a callback whose exceptions Python ignores.

Python runs a signal's handler in the main thread at the next bytecode boundary, wherever that
is: also inside a garbage-collector callback (Dask's scheduler installs one in
``gc.callbacks``), a weakref callback (importlib's module locks have one), a ``__del__`` or a
``weakref.finalize``. An exception raised there is "ignored": printed as ``Exception ignored
in: ...`` and dropped, and the program goes on as if the signal had never come (a sweep ran to
its end and exited 0 after a Ctrl-C).

:func:`guarded_signals` wraps the Python handlers of SIGINT and SIGTERM for as long as it is
entered (in the main thread; elsewhere it does nothing):

- a signal that comes while such a callback is on the stack is held, not raised there;
- an exception of the handler swallowed anyway (by a callback the stack does not show, such as
  any weakref callback) is recognised in ``sys.unraisablehook``, by identity, and not printed;

and a held signal is sent again to the main thread (``pthread_kill``, so a blocking call is
woken as by the first one) every few milliseconds until its handler runs in ordinary code,
where the exception takes its usual way through ``finally`` blocks and ``except`` clauses. A
resend that comes after its signal went through is dropped, so cleanup is not interrupted a
second time. A signal still held when the block ends is acted on there. :func:`guard_process`
does the same for the rest of a worker process's life.
"""

from __future__ import annotations

import _thread
import contextlib
import gc
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator

RESEND = 0.005  # s: how soon a held signal is sent again
ACK_WAIT = 1.0  # s: how long a resend waits for its handler before the next one

# weakref and finalizer callbacks of the standard library that run code (the stack shows them)
_CALLBACKS = {"_get_module_lock.<locals>.cb", "finalize.__call__", "finalize._exitfunc",
              "WeakValueDictionary.__init__.<locals>.remove", "WeakKeyDictionary.__init__.<locals>.remove",
              "WeakSet.__init__.<locals>._remove", "_removeHandlerRef"}


def _code(fn):
    fn = getattr(fn, "__func__", fn)
    return getattr(fn, "__code__", None)


class _Guard:
    """The wrapped handlers of one process (or one :func:`guarded_signals` block)."""

    def __init__(self, signals):
        self.main = threading.get_ident()
        self.pid = os.getpid()
        self.original: dict[int, object] = {}
        for sig in signals:
            handler = signal.getsignal(sig)
            if callable(handler) and not _is_guard(handler):  # SIG_DFL, SIG_IGN, C handlers: left alone
                self.original[sig] = handler
        self.pending: int | None = None  # a signal held, to be sent again
        self.outstanding = False  # a resend is on its way and its handler has not run yet
        self.runner = False  # the resending thread runs
        self.active = True
        self.raised: tuple[int, type, int] | None = None  # (id, type, signal) of the last exception raised
        self.previous_hook = None
        self.own = {_code(self.handler), _code(self.hook), _code(_Guard._unsafe), _code(_Guard._hold)}

    def install(self) -> None:
        for sig in self.original:
            signal.signal(sig, self.handler)
        hook = sys.unraisablehook
        owner = getattr(hook, "__self__", None)
        if isinstance(owner, _Guard) and owner.pid != self.pid:  # inherited through fork: not this process's
            hook = owner.previous_hook
        self.previous_hook = hook
        sys.unraisablehook = self.hook

    def handler(self, signum, frame):
        mine, self.outstanding = self.outstanding, False
        if self._unsafe(frame):
            self._hold(signum)
            return
        if mine and self.pending is None:
            return  # a resend that came after its signal went through
        self.pending = None
        try:
            self.original[signum](signum, frame)
        except BaseException as exc:
            self.raised = (id(exc), type(exc), signum)
            raise

    def _unsafe(self, frame) -> bool:
        """Whether ``frame`` (where the signal found the main thread) runs inside a callback
        whose exceptions Python ignores, or inside this guard."""
        codes = {_code(cb) for cb in list(gc.callbacks)} | self.own
        while frame is not None:
            code = frame.f_code
            if code in codes or code.co_name == "__del__" or code.co_qualname in _CALLBACKS:
                return True
            frame = frame.f_back
        return False

    def _hold(self, signum: int) -> None:
        self.pending = signum
        if not self.runner and self.active:
            self.runner = True
            # a bare thread: threading's own locks may be held by the code the signal interrupted
            _thread.start_new_thread(self._resend, ())

    def _resend(self) -> None:
        kill = getattr(signal, "pthread_kill", None)
        while True:
            time.sleep(RESEND)
            sig = self.pending
            if sig is None or not self.active:
                self.runner = False
                if self.pending is None or not self.active:
                    return
                self.runner = True  # held again meanwhile
                continue
            self.outstanding = True
            try:
                if kill is not None:
                    kill(self.main, sig)
                else:  # pragma: no cover - Windows: no signal to a thread; the main thread's next bytecode
                    _thread.interrupt_main(sig)
            except (OSError, ValueError):  # the main thread is gone
                self.runner = False
                return
            deadline = time.monotonic() + ACK_WAIT
            while self.outstanding and self.active and time.monotonic() < deadline:
                time.sleep(RESEND / 5)

    def hook(self, unraisable) -> None:
        exc = unraisable.exc_value
        raised = self.raised
        if (raised is not None and exc is not None and id(exc) == raised[0] and type(exc) is raised[1]
                and threading.get_ident() == self.main):
            self._hold(raised[2])  # swallowed: sent again, and not printed
            return
        previous = self.previous_hook or sys.__unraisablehook__
        previous(unraisable)

    def uninstall(self) -> None:
        """Restore the handlers and the hook; a signal still held is acted on here."""
        self.active = False
        try:
            deadline = time.monotonic() + 2 * ACK_WAIT
            while (self.runner or self.outstanding) and time.monotonic() < deadline:
                time.sleep(RESEND / 5)  # a resend under way lands here, in the guard's handler
        finally:
            for sig, handler in self.original.items():
                if signal.getsignal(sig) == self.handler:
                    signal.signal(sig, handler)
            if sys.unraisablehook == self.hook:
                sys.unraisablehook = self.previous_hook or sys.__unraisablehook__
        sig, self.pending = self.pending, None
        if sig is not None:
            self.original[sig](sig, None)


def _is_guard(handler) -> bool:
    owner = getattr(handler, "__self__", None)
    return isinstance(owner, _Guard) and owner.active and owner.pid == os.getpid()


@contextlib.contextmanager
def guarded_signals(signals=(signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """Within the block, an exception a handler of ``signals`` raises is not lost to a callback
    (see the module's text). Re-entrant: an inner block inside an outer one does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    guard = _Guard(signals)
    if not guard.original:
        yield
        return
    guard.install()
    try:
        yield
    finally:
        guard.uninstall()


def guard_process(signals=(signal.SIGTERM,)) -> None:
    """:func:`guarded_signals` for the rest of this process (a worker's, after it set its
    handlers)."""
    if threading.current_thread() is threading.main_thread():
        guard = _Guard(signals)
        if guard.original:
            guard.install()


@contextlib.contextmanager
def held(signals=(signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """A block that an interrupt does not cut short: ``signals`` are blocked in this thread
    (and so in the processes it starts, until they unblock them) and, in the main thread,
    their Python handlers are replaced by one that notes the signal (it may reach the process
    through any thread); each signal that came is raised again as the block ends, to its own
    handler. For short steps only: a swap of folders, the start of worker processes."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows
        yield
        return
    came: list[int] = []

    def note(signum, frame):
        came.append(signum)

    handlers = {}
    before = signal.pthread_sigmask(signal.SIG_BLOCK, ())  # the mask as it is (nothing changed)
    try:
        signal.pthread_sigmask(signal.SIG_BLOCK, signals)
        if threading.current_thread() is threading.main_thread():
            for sig in signals:
                handler = signal.getsignal(sig)
                if callable(handler):
                    handlers[sig] = handler  # first: restored below even if interrupted here
                    signal.signal(sig, note)
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(came):
            signal.raise_signal(sig)  # to its own handler, now (a KeyboardInterrupt is raised here)
