"""What every worker process of the package sets up first (batch pools, figure pools)."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys

START_METHODS = ("fork", "spawn", "forkserver")
_HELD = (signal.SIGINT, signal.SIGTERM)  # blocked while workers start, until each set its handlers


def start_method() -> str:
    """How worker processes start (batch pools and figure pools alike):
    ``$SLIDINGMODE_START_METHOD``, else ``fork`` on Linux (where it is safe and workers inherit
    the loaded loops and fonts) and ``spawn`` elsewhere (macOS, Windows). Results and pixels do
    not depend on it (tested under fork and spawn)."""
    from slidingmode.errors import ParameterError

    method = os.environ.get("SLIDINGMODE_START_METHOD", "").strip().lower()
    if method:
        have = [m for m in START_METHODS if m in multiprocessing.get_all_start_methods()]
        if method not in have:
            raise ParameterError(f"SLIDINGMODE_START_METHOD must be one of {', '.join(have)}, got {method!r}",
                                 "SLIDINGMODE_START_METHOD", "a start method", method)
        return method
    return "fork" if sys.platform.startswith("linux") else "spawn"


def _exit_143(signum, frame):
    sys.exit(143)


def task(fn, *args):
    """Run ``fn(*args)`` as a process pool's task; the ``SystemExit`` of a SIGTERM (see
    :func:`worker_signals`) ends the worker once the task's own cleanup has run.
    ``concurrent.futures`` workers catch any exception of a task as its result and wait for the
    next one, so a stopped pool's workers lived on until killed (5 s each)."""
    try:
        return fn(*args)
    except SystemExit as exc:
        os._exit(exc.code if isinstance(exc.code, int) else 1)


def worker_signals() -> None:
    """Ctrl-C is the parent's to handle (it stops its pools); SIGTERM, which the parent sends when
    it stops a pool, ends the worker through ``SystemExit``, so ``finally`` blocks run (no
    temporary file is left) and nothing is printed. A forked worker would otherwise inherit the
    command line's own SIGTERM handler and print its traceback. The ``SystemExit`` is not lost
    to a callback whose exceptions Python ignores (:mod:`slidingmode._signals`)."""
    from slidingmode._signals import guard_process  # imported first: not between the handler and its guard

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_143)
    guard_process((signal.SIGTERM,))  # a SystemExit that lands in a callback (an import lock's) is not lost
    if hasattr(signal, "pthread_sigmask"):
        # started inside starting_workers(): a SIGTERM that came meanwhile is delivered now, to
        # the handler above (a SIGINT is dropped: ignored)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD)


@contextlib.contextmanager
def starting_workers():
    """Start worker processes (whose first step is :func:`worker_signals`) inside this block.
    Ctrl-C and SIGTERM are blocked in this thread while it lasts, and so in each worker it
    starts until the worker has set its handlers; in the main thread, their Python handlers are
    held meanwhile too (the signals reach this process through any of its threads, such as a
    BLAS library's) and an interrupt that came is raised as the block ends, once the pools
    exist and can be stopped, not halfway through a pool's start.

    Without it, a Ctrl-C while the figures' pools started stopped them at once, and the SIGTERM
    that stops a worker could reach one forked a moment before, not yet running Python code,
    whose interpreter then forgot it (CPython drops the signals pending at a fork): the worker
    lived on, waiting on the pool's queue lock that the stopping parent holds, and the parent
    waited for it for ever. Blocked, the signal stays pending in the kernel until the worker's
    handler is in place; one that comes before then ends the worker quietly, as at any other
    time, not through the parent's handlers that a forked worker inherits."""
    from slidingmode._signals import held

    with held(_HELD):
        yield


def stop_pool(pool, grace: float = 1.0) -> None:
    """``pool.terminate()`` (a :class:`multiprocessing.pool.Pool`) that cannot wait for ever:
    a worker not gone ``grace`` seconds later is killed. A worker that missed its SIGTERM
    (forked a moment before it) waited on the queue lock the terminating pool holds, and the
    pool's join waited for it without end; killed, it has nothing to leave behind but a file in
    a folder being thrown away, or written beside its target (atomic_path)."""
    import threading

    done = threading.Event()
    procs = list(getattr(pool, "_pool", []))

    def watchdog() -> None:
        if not done.wait(grace):
            for p in procs + list(getattr(pool, "_pool", [])):
                p.kill()  # a worker already reaped is left alone

    threading.Thread(target=watchdog, name="slidingmode-pool-stop", daemon=True).start()
    try:
        pool.terminate()
    finally:
        done.set()
