"""The console script (``_slidingmode:entry``): a Ctrl-C or SIGTERM while the command line and
its dependencies load, before ``slidingmode.cli.main`` runs, ends the command with exit 130/143
and one line, no traceback (it printed KeyboardInterrupt's 40-line traceback; a SIGTERM ended it
with nothing said). The signal is raised from inside an import of the package's dependencies
(an audit hook), then sent for real at moments of the start-up."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENTRY = "import _slidingmode; _slidingmode.entry()"

pytestmark = pytest.mark.skipif(not hasattr(signal, "pthread_kill"), reason="POSIX signals")

# the signal comes while numba loads, from inside the import (so before main)
DURING_IMPORT = """
import signal, sys
def hook(event, args):
    if event == "import" and args[0] == "numba.core.config":
        signal.raise_signal(SIG)
sys.addaudithook(hook)
""" + ENTRY

CASES = [(signal.SIGINT, 130, "slidingmode: interrupted"), (signal.SIGTERM, 143, "slidingmode: terminated")]


def _start(code: str, tmp_path: Path) -> subprocess.Popen:
    # default handlers in the child, as a terminal gives them (not the SIG_IGN of a background job)
    return subprocess.Popen([sys.executable, "-c", code, "run", "sun2022", "--no-figures", "--out",
                             str(tmp_path / "out")], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"}, start_new_session=True,
                            restore_signals=True)


@pytest.mark.parametrize("sig, code, line", CASES, ids=["sigint", "sigterm"])
def test_a_signal_while_the_command_loads_ends_it_in_one_line(tmp_path, sig, code, line):
    p = _start(f"SIG = {int(sig)}\n{DURING_IMPORT}", tmp_path)
    out, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert err.splitlines() == [line], err
    assert out == ""
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("sig, code, line", CASES, ids=["sigint", "sigterm"])
def test_a_signal_at_any_moment_of_the_start_up_ends_the_command_in_one_line(tmp_path, sig, code, line):
    """Real signals from 0.15 s on (before that the interpreter itself is starting: a SIGTERM
    there ends it silently, before any of slidingmode's code exists)."""
    for delay in (0.15, 0.3, 0.5, 0.8, 1.2):
        p = _start(ENTRY, tmp_path)
        time.sleep(delay)
        p.send_signal(sig)
        t = time.monotonic()
        out, err = p.communicate(timeout=60)
        assert p.returncode == code, f"at {delay} s: {err}"
        assert err.splitlines() == [line], f"at {delay} s: {err}"
        assert time.monotonic() - t < 2.0, f"at {delay} s"
        assert not list(tmp_path.glob(".out.*")), f"at {delay} s"


def test_python_m_slidingmode_is_the_same_command(tmp_path):
    res = subprocess.run([sys.executable, "-m", "slidingmode", "--version"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and res.stdout.startswith("slidingmode "), res.stderr


def test_the_entry_leaves_ignored_signals_ignored():
    """A command started with Ctrl-C ignored (``nohup``, a background job) keeps it ignored."""
    code = ("import signal; signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "import _slidingmode; _slidingmode.install()\n"
            "print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN, signal.getsignal(signal.SIGTERM).__name__)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.stdout.split() == ["True", "_end"], res.stderr


def test_main_puts_the_entry_handlers_back_when_it_returns():
    code = ("import signal, _slidingmode; _slidingmode.install()\n"
            "from slidingmode.cli import main\n"
            "main(['scenario', 'list'])\n"
            "print(signal.getsignal(signal.SIGINT).__name__, signal.getsignal(signal.SIGTERM).__name__)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[-2:] == ["_end", "_end"], res.stdout


@pytest.mark.parametrize("argv", [["run", "x"], ["-q", "run", "x"], ["--debug", "-q", "reproduce", "x"]])
def test_an_interrupted_command_skips_the_interpreters_exit_whatever_flags_come_first(argv):
    """After an interrupt the command exits without the interpreter's finalization, where a
    daemon thread stopped halfway holds h5py's lock and the exit waits for it for ever: seen with
    ``slidingmode -q run ...`` under ``timeout -s INT``, where the command was taken from
    ``argv[1]`` ("-q") and the exit ran the whole finalization."""
    code = ("import atexit, sys\n"
            "import slidingmode.cli as cli\n"
            "cli.main = lambda argv=None: 130\n"
            "atexit.register(lambda: print('finalized'))\n"
            f"sys.argv = ['slidingmode', *{argv!r}]\n"
            "cli.entry()\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 130 and "finalized" not in res.stdout, (res.stdout, res.stderr)
