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
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence

from slidingmode._validate import ParameterError, integer
from slidingmode.simulation.batch import default_workers


def _dask():
    try:
        import distributed
    except ImportError:  # pragma: no cover - depends on the environment
        raise ParameterError("more than one worker needs Dask: pip install 'slidingmode[studies]' "
                             "(or pass workers=1 to run in this process)") from None
    return distributed


class TaskPool:
    """A context manager (re-entrant: nested uses share one cluster); :meth:`run` yields
    ``(index, outcome)`` as tasks finish."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None, timeout: float = 20.0):
        if workers is not None:
            integer("workers", workers, 1)
        if scheduler is not None and (not isinstance(scheduler, str) or not scheduler):
            raise ParameterError(f"scheduler must be an address such as 'tcp://127.0.0.1:8786', got {scheduler!r}")
        self.scheduler = scheduler
        self.timeout = timeout  # s, to reach the scheduler
        self.workers = default_workers() if workers is None else workers
        self._client = self._cluster = None
        self._depth = 0  # entered how many times: a study shares one pool among its sweeps and tunings

    @property
    def in_process(self) -> bool:
        return self.scheduler is None and self.workers == 1

    def __enter__(self) -> TaskPool:
        if self.in_process or self._depth > 0:
            self._depth += 1
            return self
        distributed = _dask()
        try:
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
                self._cluster = distributed.LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                                         processes=True, dashboard_address=None,
                                                         silence_logs=logging.ERROR,
                                                         scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
                self._client = distributed.Client(self._cluster)
        except BaseException:
            self._close()
            raise
        self._depth = 1
        return self

    def _close(self) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    def __exit__(self, *exc) -> None:
        self._depth = max(self._depth - 1, 0)
        if self._depth == 0:
            self._close()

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
        futures = [self._client.submit(fn, *a, pure=False) for a in args]
        index = {f.key: i for i, f in enumerate(futures)}
        for fut, outcome in distributed.as_completed(futures, with_results=True):
            yield index[fut.key], outcome
