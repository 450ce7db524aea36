"""The tuning study's database: its URL shown without the password, failures in one line, and
operations retried through a passing outage.

- :func:`mask_url` is the one way a storage URL is shown (messages, logs, the dict
  :func:`~slidingmode.studies.tune.run_tune` returns): ``postgresql+psycopg2://user:***@host/db``.
- :func:`open_storage` opens an Optuna ``RDBStorage``; an unreachable server, a missing driver
  or database, or a refused login raise one :class:`~slidingmode.errors.StorageError` line:
  ``storage URL: cannot connect: <the driver's first line>``.
- :class:`Retrying` runs each database operation of a study; a transient failure (the server
  restarting, a dropped connection, a locked SQLite file: SQLAlchemy's ``OperationalError``
  or ``InterfaceError``, also as the cause of Optuna's ``StorageInternalError``) is retried
  with a short backoff for up to :data:`RETRY_FOR` seconds, then raised as one
  ``StorageError`` line naming the URL and the operation. Other database errors are raised
  as that line at once. A Ctrl-C or SIGTERM during an operation takes effect when it returns
  (:func:`deferred_interrupts`): raised inside the database library, it could leave a
  transaction open (and an SQLite lock held), or turn into another exception.
"""

from __future__ import annotations

import contextlib
import logging
import re
import signal
import threading
import time
from collections.abc import Callable
from urllib.parse import quote, unquote

from slidingmode.errors import ParameterError, StorageError

RETRY_FOR = 30.0  # s: how long an operation is retried through a database outage
BACKOFF = (0.1, 2.0)  # s: the first wait between tries, doubling up to the second
CONNECT_TIMEOUT = 10  # s: libpq's connect_timeout unless the URL sets one

log = logging.getLogger("slidingmode.studies.storage")

#: query parameters that carry a password (libpq reads ``?password=``; some drivers ``passwd``)
_SECRET_KEYS = ("password", "passwd", "pwd")
_QUERY_SECRET = re.compile(r"(?P<head>[?&](?:" + "|".join(_SECRET_KEYS) + r")=)(?P<pw>[^&#]*)", re.IGNORECASE)


def _userinfo(text: str) -> tuple[int, int] | None:
    """Where the password of ``[scheme://]user:password@host...`` is in ``text`` (start, end),
    or ``None``. The password ends at the *last* ``@`` before the path or the query, so an
    unescaped ``@`` in it is masked with the rest (SQLAlchemy's parser splits at the first)."""
    begin = text.find("//") + 2 if "//" in text else 0
    stop = len(text)
    for sep in ("?", "#"):
        if sep in text[begin:]:
            stop = min(stop, text.index(sep, begin))
    at = text.rfind("@", begin, stop)
    if at < 0:
        return None
    colon = text.find(":", begin, at)
    if colon < 0:
        return None
    return colon + 1, at


def mask_url(url) -> str | None:
    """``url`` with its password replaced by ``***`` (``None`` stays ``None``): the password
    of the user part and any ``password=`` (``passwd``, ``pwd``) query parameter."""
    if url is None:
        return None
    text = str(url)
    span = _userinfo(text)
    if span is not None and span[1] > span[0]:
        text = text[:span[0]] + "***" + text[span[1]:]
    return _QUERY_SECRET.sub(lambda m: m["head"] + ("***" if m["pw"] else ""), text)


def _passwords(url) -> list[str]:
    """The passwords in ``url`` as typed (user part, query parameters)."""
    text = str(url)
    found = [m["pw"] for m in _QUERY_SECRET.finditer(text) if m["pw"]]
    span = _userinfo(text)
    if span is not None and span[1] > span[0]:
        found.append(text[span[0]:span[1]])
    return found


def scrub(text: str, url) -> str:
    """``text`` with ``url`` shown masked and its password (as typed and URL-decoded) replaced by
    ``***``: for messages of drivers and libraries that may quote either."""
    text = str(text)
    if url is None:
        return text
    text = text.replace(str(url), mask_url(url))
    secrets = _passwords(url)
    # pieces of a password with an unescaped "@", which a parser that splits at the first "@"
    # shows apart (SQLAlchemy: user:***@rest-of-password@host)
    secrets += [piece for pw in secrets for piece in unquote(pw).split("@") if len(piece) >= 4 and "@" in unquote(pw)]
    for pw in sorted(secrets, key=len, reverse=True):
        for form in sorted({pw, unquote(pw), quote(unquote(pw), safe=""), quote(unquote(pw))}, key=len, reverse=True):
            text = text.replace(form, "***")
    return text


def _chain(exc: BaseException):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def driver_message(exc: BaseException, url=None) -> str:
    """The first line of what the database driver said (the innermost cause of ``exc``), with
    the password scrubbed."""
    try:
        from sqlalchemy.exc import DBAPIError
    except ImportError:  # pragma: no cover - SQLAlchemy comes with Optuna
        DBAPIError = ()  # noqa: N806
    chain = list(_chain(exc))
    inner = chain[-1]
    for e in chain:
        if isinstance(e, DBAPIError) and e.orig is not None:
            inner = e.orig
            break
    lines = [ln.strip() for ln in str(inner).splitlines() if ln.strip()]
    text = lines[0] if lines else type(inner).__name__
    return scrub(text, url)


def is_database_error(exc: BaseException) -> bool:
    """A failure of the database or the connection to it (SQLAlchemy's, or Optuna's
    ``StorageInternalError``), not of the caller."""
    try:
        from optuna.exceptions import StorageInternalError
        from sqlalchemy.exc import SQLAlchemyError
    except ImportError:  # pragma: no cover
        return False
    return isinstance(exc, SQLAlchemyError | StorageInternalError)


def is_transient(exc: BaseException) -> bool:
    """Worth retrying: the connection failed or dropped, or the database was busy."""
    from sqlalchemy.exc import DBAPIError, DisconnectionError, InterfaceError, OperationalError

    for e in _chain(exc):
        if isinstance(e, OperationalError | InterfaceError | DisconnectionError):
            return True
        if isinstance(e, DBAPIError) and e.connection_invalidated:
            return True
    return False


@contextlib.contextmanager
def deferred_interrupts(signals=(signal.SIGINT, signal.SIGTERM)):
    """Hold SIGINT and SIGTERM while the block runs, then act on the first that came as its
    handler would have (``KeyboardInterrupt``, the caller's handler, or the default action).
    Only in the main thread (where Python runs signal handlers); elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    saved = {}
    for sig in signals:
        handler = signal.getsignal(sig)
        if handler in (signal.SIG_IGN, None):  # ignored, or set outside Python: left alone
            continue
        saved[sig] = handler
        signal.signal(sig, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        if pending:
            sig = pending[0]
            handler = saved[sig]
            if handler is signal.SIG_DFL:
                signal.raise_signal(sig)
            else:
                handler(sig, None)


class Retrying:
    """Runs a study's database operations for one storage ``url``: transient failures are
    retried for up to ``retry_for`` seconds (backoff :data:`BACKOFF`); then, or for any other
    database error at once, one :class:`StorageError` line. ``retries`` counts the tries
    repeated, ``outages`` the operations that needed any."""

    def __init__(self, url: str, retry_for: float = RETRY_FOR):
        if isinstance(retry_for, bool) or not isinstance(retry_for, int | float) or not retry_for >= 0:
            raise ParameterError(f"storage_retry must be a number of seconds >= 0, got {retry_for!r}",
                                 field="storage_retry", constraint=">= 0", value=retry_for)
        self.url = url
        self.masked = mask_url(url)
        self.retry_for = float(retry_for)
        self.retries = 0
        self.outages = 0

    def error(self, op: str, exc: BaseException, waited: float | None = None) -> StorageError:
        after = f" (retried for {waited:.0f} s)" if waited else ""
        return StorageError(f"storage {self.masked}: {op} failed{after}: {driver_message(exc, self.url)}",
                            url=self.masked)

    def __call__(self, op: str, fn: Callable, *args, **kwargs):
        """``fn(*args, **kwargs)``, retried as the class says; ``op`` names it in messages."""
        start = None
        delay = BACKOFF[0]
        while True:
            try:
                with deferred_interrupts():
                    out = fn(*args, **kwargs)
            except Exception as exc:
                if not is_database_error(exc):
                    raise
                now = time.monotonic()
                if not is_transient(exc):
                    raise self.error(op, exc) from None
                if start is None:
                    start = now
                    self.outages += 1
                    log.warning("storage %s: %s failed (%s); retrying for up to %g s", self.masked, op,
                                driver_message(exc, self.url), self.retry_for)
                waited = now - start
                if waited >= self.retry_for:
                    raise self.error(op, exc, waited) from None
                self.retries += 1
                time.sleep(min(delay, self.retry_for - waited))
                delay = min(2 * delay, BACKOFF[1])
                continue
            if start is not None:
                log.warning("storage %s: %s succeeded after %.1f s of retries", self.masked, op,
                            time.monotonic() - start)
            return out


def engine_kwargs(url: str) -> dict:
    """SQLAlchemy engine options for a study's storage: a 60 s busy timeout for SQLite; for
    other servers, a connection checked before use (a restarted server's dropped connections
    are replaced, not failed), and for libpq a bounded :data:`CONNECT_TIMEOUT`."""
    if url.startswith("sqlite"):
        return {"connect_args": {"timeout": 60}}
    kw: dict = {"pool_pre_ping": True}
    try:
        from sqlalchemy.engine import make_url

        u = make_url(url)
        if u.get_backend_name() == "postgresql" and u.get_driver_name() == "psycopg2" \
                and "connect_timeout" not in u.query:
            kw["connect_args"] = {"connect_timeout": CONNECT_TIMEOUT}
    except Exception:  # an unparsable URL fails in open_storage, with its message
        pass
    return kw


def open_storage(optuna, url: str, **kwargs):
    """An Optuna ``RDBStorage`` on ``url`` (``kwargs`` go to it); a failure to connect is one
    :class:`StorageError` line with the password masked."""
    masked = mask_url(url)
    try:
        from sqlalchemy.engine import make_url

        make_url(url)
    except Exception:
        raise ParameterError(f"storage {masked}: not a database URL (e.g. sqlite:///study.db or "
                             "postgresql://user@host/db)", field="storage", constraint="a database URL",
                             value=masked) from None
    try:
        with deferred_interrupts():
            return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs(url), **kwargs)
    except Exception as exc:  # an unreachable server, a missing driver or database, a refused login
        if "IntegrityError" in type(exc).__name__ or "already exists" in str(exc):
            raise  # processes starting together on a fresh database race to create its tables
        why = driver_message(exc, url)
        missing = next((e.name for e in _chain(exc) if isinstance(e, ModuleNotFoundError) and e.name), None)
        if missing:  # the URL names a driver that is not installed
            why += (" (the URL's database driver is not installed: pip install 'slidingmode[postgres]' "
                    "installs PostgreSQL's, for postgresql:// and postgresql+psycopg2:// URLs; for another "
                    f"database, its driver: pip install {missing})")
        raise StorageError(f"storage {masked}: cannot connect: {why}", url=masked) from None
