"""Interrupts at the narrow moments where one did harm, made to come there.

- A signal that comes while worker processes start is not lost (a figure pool stopped by a
  Ctrl-C hung for ever, about one run in ten): workers are started inside
  ``starting_workers()``, which keeps Ctrl-C and SIGTERM blocked in the starting thread and in
  every worker it starts until the worker has set its own handlers (``worker_signals``).
- A Ctrl-C while an output folder is swapped in is raised once the swap is done (it left no
  run in ``--out`` and the earlier one aside as ``.NAME.old-*``)."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not hasattr(signal, "pthread_sigmask") or sys.platform != "linux",
                                reason="POSIX signal masks, fork")

# a worker told to stop (SIGTERM) before it has set its handlers: here its parent's SIGTERM
# handler (the command line's, inherited through fork) would raise in it, print a traceback
# and exit 1; a signal that came in the instant after the fork was forgotten, and the worker
# lived on
EARLY = textwrap.dedent("""
    import multiprocessing, os, signal, sys, time
    from slidingmode._workers import starting_workers, worker_signals

    class Terminated(BaseException):
        pass

    def on_term(signum, frame):
        raise Terminated()

    def work(ready):
        ready.set()
        time.sleep(0.5)  # still starting: the SIGTERM comes now
        worker_signals()
        print("worker went on", flush=True)  # not reached: the SIGTERM is delivered by worker_signals
        time.sleep(30)

    signal.signal(signal.SIGTERM, on_term)
    ctx = multiprocessing.get_context("fork")
    ready = ctx.Event()
    with starting_workers():
        p = ctx.Process(target=work, args=(ready,))
        p.start()
    ready.wait(10)
    os.kill(p.pid, signal.SIGTERM)
    p.join(10)
    print("exitcode", p.exitcode, flush=True)
    if p.exitcode is None:
        p.kill()
""")

# a pool stopped the moment it has started, many times: the way a Ctrl-C while the figures'
# pools start stops them; without the blocked signals its SIGTERM was sometimes forgotten by a
# worker just forked, which then waited for ever on the queue lock that the stopping pool holds
LOOP = textwrap.dedent("""
    import multiprocessing, time
    from slidingmode._workers import starting_workers, stop_pool, worker_signals

    ctx = multiprocessing.get_context("fork")
    t0 = time.monotonic()
    for i in range(N):
        with starting_workers():
            pool = ctx.Pool(1, initializer=worker_signals)
        stop_pool(pool)
    print("stopped", N, "pools", flush=True)
""")


def _python(code: str, timeout: float):
    try:
        return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                              timeout=timeout, env={**os.environ, "PYTHONWARNINGS": "ignore"}, start_new_session=True)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"still running after {timeout} s (a worker lost its SIGTERM): {exc.stdout!r} {exc.stderr!r}")


def test_a_sigterm_before_a_worker_set_its_handlers_ends_it_quietly():
    p = _python(EARLY, 60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines() == ["exitcode 143"], p.stdout + p.stderr
    assert p.stderr == "", p.stderr  # no traceback of the parent's handler in the worker


def test_the_starting_thread_holds_the_signals_only_while_workers_start():
    from slidingmode._workers import starting_workers

    before = signal.pthread_sigmask(signal.SIG_BLOCK, ())
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with starting_workers():
        inside = signal.pthread_sigmask(signal.SIG_BLOCK, ())
        assert {signal.SIGINT, signal.SIGTERM} <= inside
    assert signal.pthread_sigmask(signal.SIG_BLOCK, ()) == before
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers
    with pytest.raises(RuntimeError), starting_workers():
        raise RuntimeError("a pool that failed to start")
    assert signal.pthread_sigmask(signal.SIG_BLOCK, ()) == before


def test_a_sigint_while_workers_start_is_raised_once_they_can_be_stopped():
    """Held while the pool starts, raised as the block ends (not inside the pool's start-up,
    which would leave a half-made pool and its worker behind)."""
    code = textwrap.dedent("""
        import multiprocessing, os, signal
        from slidingmode._workers import starting_workers, worker_signals

        ctx = multiprocessing.get_context("fork")
        pool = None
        try:
            with starting_workers():
                os.kill(os.getpid(), signal.SIGINT)
                pool = ctx.Pool(1, initializer=worker_signals)
                print("started", flush=True)
        except KeyboardInterrupt:
            print("interrupted", pool is not None, flush=True)
        pool.terminate()
        print("stopped", flush=True)
    """)
    p = _python(code, 60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines() == ["started", "interrupted True", "stopped"], p.stdout + p.stderr
    assert p.stderr == ""


@pytest.mark.slow
def test_pools_stopped_as_they_start_do_not_hang():
    """Not certain to fail without the fix (the race is narrow: a hang in one of a few hundred
    pools here), so it repeats the stop many times; the deterministic test is the one above."""
    p = _python(f"N = 400\n{LOOP}", 240)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines() == ["stopped 400 pools"], p.stdout + p.stderr
    assert p.stderr == "", p.stderr


def test_an_interrupt_during_the_swap_of_the_output_folder_is_raised_once_it_is_done(tmp_path, monkeypatch):
    from slidingmode import io as sio

    out = tmp_path / "out"
    out.mkdir()
    (out / sio.MARKER).write_text("")
    (out / "table1.csv").write_text("the earlier run\n")
    replace = os.replace

    def set_aside_then_interrupt(src, dst):
        replace(src, dst)
        if ".old-" in str(dst):  # the earlier run was just set aside: Ctrl-C now
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(sio.os, "replace", set_aside_then_interrupt)
    with pytest.raises(KeyboardInterrupt), sio.staged(out) as tmp:
        (tmp / "table1.csv").write_text("the new run\n")
    monkeypatch.undo()
    assert (out / "table1.csv").read_text() == "the new run\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no .out.*.tmp, no .out.old-*
