"""Many closed-loop runs in one call, in parallel over the machine's cores.

Each :class:`Job` is an independent ``simulate(...)`` call; :func:`simulate_many` runs them in a
pool of forked worker processes and returns their outcomes in job order. A run is a pure
function of its job (no random numbers, no shared state), so the outcomes are bit-identical for
any worker count (tested). The compiled loops a batch needs are compiled, or loaded from the
disk cache, once in the parent before the fork, so workers start with machine code in memory;
loops not yet in the cache are compiled in parallel first, one per process.

``reduce`` maps a result to what the caller keeps (e.g. ``slidingmode.metrics.all_metrics``):
it runs in the worker, so only the reduced value crosses the process boundary. It must be
picklable (a module-level function). A job that diverges yields its
:class:`SimulationDivergedError` as its outcome (with ``errors="return"``) or raises it.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

from slidingmode._validate import ParameterError, integer
from slidingmode.observers import NoObserver
from slidingmode.simulation.compose import forget, is_cached, loop_source
from slidingmode.simulation.simulate import Loop, SimOptions, SimulationDivergedError, simulate


@dataclass(frozen=True)
class Job:
    """The arguments of one :func:`~slidingmode.simulation.simulate` call."""

    plant: object
    nominal: object
    controller: object
    reference: object
    q0: tuple
    qd0: tuple
    horizon: float
    observer: object = None
    options: SimOptions | None = None

    def run(self, loop: Loop | None = None):
        return simulate(self.plant, self.nominal, self.controller, self.reference, q0=self.q0, qd0=self.qd0,
                        horizon=self.horizon, observer=self.observer, options=self.options, loop=loop)

    def own_loop(self) -> Loop:
        observer = self.observer or NoObserver(self.plant.n_joints)
        sampled = (self.options or SimOptions()).sampled
        return Loop.of(self.plant, self.nominal, self.controller, self.reference, observer, sampled=sampled)


def shared_loops(jobs: Sequence[Job]) -> list[Loop]:
    """The loop each job runs in a batch: jobs that differ only in the control law share one
    (:meth:`Loop.union`), so a batch of several controllers compiles one loop, not one per law."""
    for i, job in enumerate(jobs):
        if not isinstance(job, Job):
            raise ParameterError(f"jobs[{i}] must be a slidingmode.simulation.Job, got {type(job).__name__}")
    own = [job.own_loop() for job in jobs]
    groups: dict[tuple, list[Loop]] = {}
    for lp in own:
        groups.setdefault(lp.merge_key(), []).append(lp)
    merged = {k: Loop.union(v) for k, v in groups.items()}
    return [merged[lp.merge_key()] for lp in own]


_JOBS: Sequence[Job] = ()
_LOOPS: Sequence[Loop] = ()
_REDUCE: Callable | None = None
_ERRORS = "raise"


def _run_one(i: int):
    try:
        r = _JOBS[i].run(_LOOPS[i])
    except SimulationDivergedError as exc:
        if _ERRORS == "raise":
            raise
        return exc
    return r if _REDUCE is None else _REDUCE(r)


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _one_step(job: Job) -> Job:
    opts = job.options or SimOptions()
    return Job(job.plant, job.nominal, job.controller, job.reference, job.q0, job.qd0, opts.dt, job.observer,
               replace(opts, log_interval=opts.dt))


_WARM: list[tuple[Job, Loop]] = []


def _compile_one(i: int) -> bool:
    job, loop = _WARM[i]
    forget(loop_source(loop)[0])  # the loop is missing on disk: compile it there even if loaded here
    try:
        job.run(loop)
    except SimulationDivergedError:
        pass
    return True


LOOP_SETS = ("shared", "own", "both")


def _distinct_loops(jobs: Sequence[Job], loops: str = "shared") -> list[tuple[Job, Loop, str]]:
    """One one-step job per distinct compiled loop that ``jobs`` run in, with the loop and its
    cache key: their shared loops (as :func:`simulate_many` runs them), each job's own loop (as
    ``job.run()`` does), or both."""
    if loops not in LOOP_SETS:
        raise ParameterError(f"loops must be one of {LOOP_SETS}, got {loops!r}")
    pairs = []
    if loops in ("shared", "both"):
        pairs += list(zip(jobs, shared_loops(jobs), strict=True))
    if loops in ("own", "both"):
        pairs += [(job, job.own_loop()) for job in jobs]
    seen, todo = set(), []
    for job, loop in pairs:
        key = loop_source(loop)[0]
        if key not in seen:
            seen.add(key)
            todo.append((_one_step(job), loop, key))
    return todo


def _missing(jobs: Sequence[Job], loops: str) -> list[tuple[Job, Loop]]:
    return [(job, loop) for job, loop, key in _distinct_loops(jobs, loops) if not is_cached(key)]


def missing_loops(jobs: Sequence[Job], loops: str = "shared") -> list[Loop]:
    """The loops ``jobs`` need (see :func:`compile_missing` for ``loops``) that the disk cache
    lacks: what a first run would compile."""
    return [loop for _, loop in _missing(jobs, loops)]


def compile_missing(jobs: Sequence[Job], workers: int | None = None, loops: str = "shared",
                    alongside: Callable[[], object] | None = None) -> int:
    """Compile every loop ``jobs`` need that the disk cache lacks, in parallel (one loop per
    forked process, each writing its loop to the cache); returns how many were compiled. Other
    processes (pool or Dask workers on this machine) then load the loops instead of compiling.
    ``loops``: ``"shared"`` (the loops of :func:`shared_loops`, which batches and sweeps run),
    ``"own"`` (each job's own loop, which ``job.run()`` and tuning trials run) or ``"both"``.
    ``alongside``: work for this process while the loops compile elsewhere (e.g. compiling the
    kernels a report needs on the otherwise idle core); it runs in any case (before the loops
    if they compile here) and must not fork (the pool's threads are running)."""
    global _WARM
    missing = _missing(jobs, loops)
    workers = default_workers() if workers is None else workers
    _WARM = missing
    try:
        if missing and workers > 1 and (len(missing) > 1 or alongside is not None):
            ctx = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(max_workers=min(workers, len(missing)), mp_context=ctx) as pool:
                pending = [pool.submit(_compile_one, i) for i in range(len(missing))]
                if alongside is not None:
                    alongside()
                for f in pending:
                    f.result()
        else:
            if alongside is not None:
                alongside()
            for i in range(len(missing)):
                _compile_one(i)
    finally:
        _WARM = []
    return len(missing)


def _warm(jobs: Sequence[Job], workers: int) -> None:
    """Compile (or load) each distinct loop once, here, before the workers fork: missing loops
    are compiled in parallel first (:func:`compile_missing`), then this process loads them all."""
    compile_missing(jobs, workers)
    for job, loop, _ in _distinct_loops(jobs):  # one-step jobs: loading is all they do
        try:
            job.run(loop)
        except SimulationDivergedError:
            pass


def simulate_many(jobs: Sequence[Job], *, workers: int | None = None, reduce: Callable | None = None,
                  errors: str = "raise", alongside: Callable[[], object] | None = None) -> list:
    """Run every job; return ``reduce(result)`` (or the result) per job, in job order.

    ``workers``: processes (default: the cores available; 1 runs in this process, no pool).
    ``errors``: ``"raise"`` (default) re-raises the first divergence; ``"return"`` puts the
    :class:`SimulationDivergedError` in that job's place.
    ``alongside``: work for this process while the workers run (e.g. ``reproduce`` loads its
    plotting there); with one worker it runs before the jobs. It must not fork (the pool's
    threads are running).
    """
    global _JOBS, _LOOPS, _REDUCE, _ERRORS
    jobs = list(jobs)
    loops = shared_loops(jobs)  # checks every job first
    if errors not in ("raise", "return"):
        raise ParameterError(f"errors must be 'raise' or 'return', got {errors!r}")
    workers = default_workers() if workers is None else workers
    integer("workers", workers, 1)
    workers = min(workers, max(len(jobs), 1))
    _JOBS, _LOOPS, _REDUCE, _ERRORS = jobs, loops, reduce, errors
    try:
        if workers == 1 or len(jobs) <= 1:
            if alongside is not None:
                alongside()
            return [_run_one(i) for i in range(len(jobs))]
        _warm(jobs, workers)
        ctx = multiprocessing.get_context("fork")  # workers inherit the jobs and the compiled loops
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            chunk = max(1, len(jobs) // (4 * workers))
            # map submits every job (and forks every worker) before it returns
            outs = pool.map(_run_one, range(len(jobs)), chunksize=chunk)
            if alongside is not None:
                alongside()
            return list(outs)
    finally:
        _JOBS, _LOOPS, _REDUCE, _ERRORS = (), (), None, "raise"
