"""The ``slidingmode`` console script (``_slidingmode:entry``), outside the package on purpose.

A Ctrl-C or SIGTERM can come while the command line and its dependencies load (a second or more:
NumPy, numba, matplotlib), before :func:`slidingmode.cli.main` handles them. Importing anything of
the package runs ``slidingmode/__init__.py`` (those imports) first, so the handling that covers
that time is set here, before the first import of the package: the signal ends the command at
once, as at any other moment, with exit 130 (143 for SIGTERM) and one line, no traceback. Nothing
has been started or written yet, so there is nothing to clean up. ``main`` replaces these handlers
with its own and puts them back when it returns, for the rest of the exit. Importing the package
itself sets no handler (tests/test_import.py); only this entry does.
"""

import os
import signal

_ENDS = {signal.SIGINT: (130, b"slidingmode: interrupted\n"), signal.SIGTERM: (143, b"slidingmode: terminated\n")}


def _end(signum, frame):
    code, line = _ENDS[signum]
    try:
        os.write(2, line)
    finally:
        os._exit(code)


_end.slidingmode_early = True  # recognised by slidingmode.cli.main


def install() -> None:
    """Set :func:`_end` for SIGINT and SIGTERM where they have their default handling (not where
    the caller ignores them, as ``nohup`` does)."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _end)
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _end)


def entry() -> None:
    """The ``slidingmode`` command."""
    install()
    from slidingmode.cli import entry as cli_entry

    cli_entry()


if __name__ == "__main__":
    entry()
