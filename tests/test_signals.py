"""A Ctrl-C or SIGTERM whose exception lands in a callback Python ignores exceptions of (a gc
callback, a weakref callback, a ``__del__``) still ends the command (exit 130/143, one line) and
a worker (143, its ``finally`` run, nothing printed). Python prints such an exception as
"Exception ignored in: ..." and goes on: seen in CI with Dask's gc callback (a sweep ran to its
end and exited 0 after a Ctrl-C) and with importlib's module-lock weakref callback (in a figure
worker). Each child here raises the signal from inside the callback, so its handler runs there."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not hasattr(signal, "pthread_kill"), reason="POSIX signals")

# the callbacks, each of which raises the signal inside itself (its handler runs there)
CALLBACKS = textwrap.dedent("""
    import gc, signal, sys, time, weakref

    def fire(*args):
        signal.raise_signal(SIG)
        time.sleep(0.05)  # the handler runs in here, in the callback

    class Obj:
        pass

    class Finalized:
        def __del__(self):
            fire()

    def land_in(where):
        if where == "gc":
            once = []

            def cb(phase, info):
                if not once:
                    once.append(1)
                    fire()

            gc.callbacks.append(cb)
            gc.collect()
        elif where == "weakref":
            o = Obj()
            ref = weakref.ref(o, fire)  # noqa: F841
            del o
        else:
            o = Finalized()
            del o
""")

COMMAND = CALLBACKS + textwrap.dedent("""
    import slidingmode.cli as cli

    listed = cli._list

    def armed(args):
        t0 = time.monotonic()
        try:
            land_in(WHERE)
            while time.monotonic() - t0 < 3.0:  # the command would go on: the interrupt was lost
                time.sleep(0.01)
            return listed(args)
        finally:
            took = time.monotonic() - t0
            time.sleep(0.2)  # the cleanup is not interrupted again
            print(f"cleaned up {took:.3f}", flush=True)

    cli._list = armed
    sys.exit(cli.main(["list", "robots"]))
""")

WORKER = CALLBACKS + textwrap.dedent("""
    from slidingmode._workers import worker_signals

    worker_signals()
    t0 = time.monotonic()
    try:
        land_in(WHERE)
        time.sleep(3.0)
        print("went on", flush=True)
    finally:
        print(f"cleaned up {time.monotonic() - t0:.3f}", flush=True)
""")


def _child(script: str, sig: int, where: str):
    """The child's exit code, its stderr, and the lines of its stdout with how long the signal
    took to end the block it landed in (s), from the child's ``cleaned up <s>``."""
    code = f"SIG = {int(sig)}\nWHERE = {where!r}\n" + script
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONWARNINGS": "ignore"})
    lines = p.stdout.strip().splitlines()
    took = float(lines[-1].split()[-1]) if lines and lines[-1].startswith("cleaned up ") else None
    return p, [ln.rsplit(" ", 1)[0] if ln.startswith("cleaned up ") else ln for ln in lines], took


@pytest.mark.parametrize("where", ["gc", "weakref", "del"])
@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "slidingmode: interrupted"),
                                             (signal.SIGTERM, 143, "slidingmode: terminated")],
                         ids=["sigint", "sigterm"])
def test_an_interrupt_lost_in_a_callback_still_ends_the_command(sig, code, line, where):
    p, out, took = _child(COMMAND, sig, where)
    assert p.returncode == code, p.stderr
    assert p.stderr.strip().splitlines() == [line], p.stderr
    assert out == ["cleaned up"], p.stdout  # not the robots: the command ended
    assert took < 1.0, f"took {took:.2f} s"


@pytest.mark.parametrize("where", ["gc", "weakref", "del"])
def test_a_sigterm_lost_in_a_callback_still_ends_a_worker(where):
    p, out, took = _child(WORKER, signal.SIGTERM, where)
    assert p.returncode == 143, p.stderr
    assert p.stderr == "", p.stderr
    assert out == ["cleaned up"], p.stdout
    assert took < 1.0, f"took {took:.2f} s"
