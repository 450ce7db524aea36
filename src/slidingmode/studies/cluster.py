"""Where the tasks of a study run: this process, a local Dask cluster, or an existing one.

:class:`TaskPool` is the one place studies (sweeps, tuning, the ranking study) hand out work:

- ``workers=1`` (and no scheduler): every task runs here, in order, without Dask;
- ``workers=W`` (default: one per core): a ``distributed.LocalCluster`` of W single-threaded
  worker processes, started for the pool and closed with it;
- ``scheduler="tcp://host:port"``: the workers of an existing Dask cluster (started with
  ``dask scheduler`` and ``dask worker ADDRESS``, on this machine or others; each needs
  slidingmode installed).

A task is a module-level function and its arguments; its outcome depends only on them (seeds
travel inside the arguments), so results are bit-identical whichever pool ran them. Before
handing out simulations, callers compile the loops they need into the disk cache
(:func:`slidingmode.simulation.compile_missing`), so local workers load rather than compile.

On any exception or interrupt (``KeyboardInterrupt``, ``SystemExit``), the pool cancels its
tasks, terminates its local workers and closes its client and cluster (a fraction of a second;
at most :data:`CLOSE_TIMEOUT` each), so no worker process outlives it. A local
cluster's worker processes block SIGINT: a Ctrl-C in the terminal, which the whole process
group receives, interrupts this process alone, and the workers are shut down by it rather
than each printing a ``KeyboardInterrupt`` traceback of its own. While the pool is entered, an
interrupt's exception is not lost when the signal comes during a callback whose exceptions
Python ignores (the scheduler's gc callback runs in this process;
:func:`slidingmode._signals.guarded_signals`). An exception of the package
raised in a task reaches the caller as itself, with its message and fields
(:mod:`slidingmode.errors`).
"""

from __future__ import annotations

import contextlib
import logging
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence

from slidingmode._signals import guarded_signals
from slidingmode._validate import ParameterError, integer
from slidingmode.params import import_paths
from slidingmode.simulation.batch import default_workers

CLOSE_TIMEOUT = 2.0  # s: how long closing after an interrupt waits for the workers before killing them


def _dask():
    try:
        import distributed
    except ImportError:  # pragma: no cover - depends on the environment
        raise ParameterError("more than one worker needs Dask: pip install 'slidingmode[studies]' "
                             "(or pass workers=1 to run in this process)") from None
    return distributed


# what distributed's Client reads as a scheduler's address: an optional protocol, a host name,
# an IPv4 or a bracketed IPv6 address, and a port
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss|ucx)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(?P<port>\d{1,5})")


def _drop_all(record: logging.LogRecord) -> bool:
    """A logging filter that lets nothing through."""
    return False


def _address_ok(address: str) -> bool:
    m = _ADDRESS.fullmatch(address.strip())
    return m is not None and 0 < int(m["port"]) < 65536


class TaskPool:
    """A context manager (re-entrant: nested uses share one cluster); :meth:`run` yields
    ``(index, outcome)`` as tasks finish."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None, timeout: float = 20.0):
        if workers is not None:
            integer("workers", workers, 1)
        if scheduler is not None and not (isinstance(scheduler, str) and _address_ok(scheduler)):
            raise ParameterError(f"scheduler must be a Dask scheduler's address, [tcp|tls|ws|wss|ucx]://HOST:PORT "
                                 f"(e.g. tcp://127.0.0.1:8786), got {scheduler!r}", "scheduler", "an address",
                                 scheduler)
        self.scheduler = scheduler
        self.timeout = timeout  # s, to reach the scheduler
        self.workers = default_workers() if workers is None else workers
        self._client = self._cluster = None
        self._guard = contextlib.ExitStack()
        self._depth = 0  # entered how many times: a study shares one pool among its sweeps and tunings

    @property
    def in_process(self) -> bool:
        return self.scheduler is None and self.workers == 1

    def __enter__(self) -> TaskPool:
        if self._depth > 0:
            self._depth += 1
            return self
        guard = contextlib.ExitStack()  # the interrupts' exceptions are not lost to a callback (Dask's gc one)
        guard.enter_context(guarded_signals())
        if self.in_process:
            self._guard, self._depth = guard, 1
            return self
        try:
            distributed = _dask()
            if self.scheduler is not None:
                try:
                    self._client = distributed.Client(self.scheduler, timeout=f"{self.timeout}s")
                except OSError as exc:
                    raise ParameterError(f"scheduler: cannot reach a Dask scheduler at {self.scheduler!r}: "
                                         f"{exc}") from None
                try:  # a cluster without workers would wait forever
                    self._client.wait_for_workers(1, timeout=self.timeout)
                except TimeoutError:
                    raise ParameterError(f"scheduler: the Dask cluster at {self.scheduler!r} has no workers "
                                         f"(waited {self.timeout:g} s); start some with `dask worker "
                                         f"{self.scheduler}`") from None
            else:
                self._cluster = _local_cluster(distributed, self.workers)
                self._client = distributed.Client(self._cluster)
            folders = [p for p in import_paths() if p not in sys.path]
            if folders:  # the folders of users' modules named in scenarios, on every worker (also restarted ones)
                from slidingmode.studies._plugins import ImportFolders

                self._client.register_plugin(ImportFolders(folders), name="slidingmode-import-folders")
        except BaseException:
            with guard:
                self._close(abort=True)
            raise
        self._guard, self._depth = guard, 1
        return self

    def _close(self, abort: bool = False) -> None:
        """Close the client and the local cluster. After an exception or an interrupt
        (``abort``), promptly: the local workers are killed first (what they run is dropped; the
        outcomes are pure functions of their tasks, so nothing is lost but the work), then the
        client and the cluster close, each given :data:`CLOSE_TIMEOUT`."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        procs = _worker_processes(cluster) if cluster is not None else []
        quiet = contextlib.ExitStack()
        if abort:  # what Dask logs of the tasks and connections it loses is noise here: we drop them on purpose
            # (a filter, not the handlers' level: closing the cluster puts back the level it silenced,
            # and a connection's "Batched Comm Closed" traceback was then logged while it closed)
            for handler in logging.getLogger("distributed").handlers:
                handler.addFilter(_drop_all)
                quiet.callback(handler.removeFilter, _drop_all)
        try:
            if abort:  # SIGKILL: a worker's own SIGTERM handling (one its main module set) would be slow and noisy
                for nanny in list(getattr(cluster, "workers", {}).values()):
                    with contextlib.suppress(Exception):
                        nanny.close_gracefully(reason="slidingmode-abort")  # close when the worker exits, not restart it
                for proc in procs:
                    with contextlib.suppress(Exception):
                        proc.kill()
            if client is not None:
                with contextlib.suppress(Exception):
                    client.close(timeout=CLOSE_TIMEOUT) if abort else client.close()
            if cluster is not None:
                if abort:
                    with contextlib.suppress(Exception):
                        cluster.close(timeout=CLOSE_TIMEOUT)
                else:
                    cluster.close()
        finally:
            for proc in procs:  # a worker that outlived the cluster's close
                with contextlib.suppress(Exception):
                    if proc.is_alive():
                        proc.kill()
                        proc.join(CLOSE_TIMEOUT)
            quiet.close()

    def __exit__(self, exc_type, exc, tb) -> None:
        self._depth = max(self._depth - 1, 0)
        if self._depth == 0:
            guard, self._guard = self._guard, contextlib.ExitStack()
            with guard:  # then a signal held till the pool closed is raised
                self._close(abort=exc_type is not None)

    @property
    def capacity(self) -> int:
        """How many tasks run at once: 1 in process, else the cluster's worker threads."""
        if self.in_process:
            return 1
        if self._client is None:
            return self.workers
        return max(1, sum(w["nthreads"] for w in self._client.scheduler_info()["workers"].values()))

    def describe(self) -> str:
        if self.in_process:
            return "in this process"
        if self.scheduler is not None:
            n = len(self._client.scheduler_info()["workers"]) if self._client else "?"
            return f"Dask cluster at {self.scheduler} ({n} workers)"
        return f"local Dask cluster, {self.workers} workers"

    def run(self, fn: Callable, args: Sequence[tuple]) -> Iterator[tuple[int, object]]:
        """Run ``fn(*a)`` for every ``a`` in ``args``; yield ``(index, outcome)`` as each finishes
        (in order when in process). An exception in a task is raised here."""
        if self.in_process:
            for i, a in enumerate(args):
                yield i, fn(*a)
            return
        if self._client is None:
            raise RuntimeError("TaskPool.run needs the pool entered (use it as a context manager)")
        distributed = _dask()
        futures = []
        try:
            futures = [self._client.submit(fn, *a, pure=False) for a in args]
            index = {f.key: i for i, f in enumerate(futures)}
            for fut, outcome in distributed.as_completed(futures, with_results=True):
                yield index[fut.key], outcome
        finally:  # a failed task, an interrupt or a caller that stopped early: drop the rest
            pending = [f for f in futures if not f.done()]
            if pending and self._client is not None:
                with contextlib.suppress(Exception):
                    self._client.cancel(pending, force=True)


def _local_cluster(distributed, workers: int):
    """A ``LocalCluster`` of ``workers`` single-threaded worker processes that block SIGINT.

    The cluster is built in a helper thread that blocks SIGINT: its event-loop thread, started
    from there, inherits the mask, and so do the worker processes it spawns (a signal mask
    survives ``fork`` and ``exec``, and Python does not unblock it), while this thread keeps
    receiving SIGINT. An interrupt while the cluster starts is raised here at once; the
    cluster, once up, is then closed by the helper thread.

    multiprocessing's resource tracker is started first, here: started from the event loop, it
    would unblock SIGINT in that thread (``resource_tracker.ensure_running`` blocks and then
    unblocks SIGINT and SIGTERM around its spawn, whatever the mask was)."""
    if hasattr(signal, "pthread_sigmask"):  # POSIX
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()
    box: dict = {}
    abandoned = threading.Event()

    def start():
        if hasattr(signal, "pthread_sigmask"):
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            # silence_logs: a failing task reaches the caller as its exception; the worker's own
            # multi-line "Compute Failed" log of it (with the task's arguments) would be noise on the terminal
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               dashboard_address=None, silence_logs=logging.CRITICAL,
                                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            box["error"] = exc
            return
        if abandoned.is_set():
            with contextlib.suppress(Exception):
                cluster.close(timeout=CLOSE_TIMEOUT)
        else:
            box["cluster"] = cluster

    helper = threading.Thread(target=start, name="slidingmode-cluster-start", daemon=True)
    helper.start()
    try:
        while helper.is_alive():
            helper.join(0.05)
    except BaseException:
        abandoned.set()
        helper.join(0.5)  # a cluster that came up meanwhile is closed by the helper
        raise
    if "error" in box:
        raise box["error"]
    return box["cluster"]


def _worker_processes(cluster) -> list:
    """The ``multiprocessing.Process`` of each worker of a local cluster (their nannies live in
    this process; Dask keeps the process as ``nanny.process.process._process``)."""
    procs = []
    for nanny in list(getattr(cluster, "workers", {}).values()):
        with contextlib.suppress(Exception):
            procs.append(nanny.process.process._process)
    return [p for p in procs if p is not None]
