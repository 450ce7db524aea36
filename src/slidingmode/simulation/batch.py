"""Many closed-loop runs in one call, in parallel over the machine's cores.

Each :class:`Job` is an independent ``simulate(...)`` call; :func:`simulate_many` runs them in a
pool of worker processes and returns their outcomes in job order. A run is a pure function of its
job (no random numbers drawn outside it, no shared state), so the outcomes are bit-identical for
any worker count and any start method (tested). Jobs that differ only in the control law and the
observer share one compiled loop (:func:`shared_loops`); the loops a batch needs and the disk
cache lacks are compiled first, in parallel, one per process, so no worker compiles.

Workers start by ``fork`` where it is available and safe (Linux), else by ``spawn`` (macOS,
Windows); ``SLIDINGMODE_START_METHOD`` (``fork``, ``spawn``, ``forkserver``) chooses. Spawned
workers import the package and load the loops from the disk cache; a user's own components must
be importable there: the folders of users' modules named in scenarios and the parent's
``sys.path`` are put on the workers' (:func:`slidingmode.params.import_paths`).

``reduce`` maps a result to what the caller keeps (e.g. ``slidingmode.metrics.all_metrics``): it
runs in the worker, so only the reduced value crosses the process boundary; it must be picklable
(a module-level function). A job that diverges yields its :class:`SimulationDivergedError` as its
outcome (``errors="return"``) or raises it once every job has run (``errors="raise"``).
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

from slidingmode._validate import integer
from slidingmode._workers import start_method, starting_workers, task, worker_signals
from slidingmode.errors import ParameterError, SimulationDivergedError
from slidingmode.simulation.compose import Loop, forget, is_cached, loop_source
from slidingmode.simulation.simulate import SimOptions, own_loop, simulate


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
        return own_loop(self.plant, self.nominal, self.controller, self.reference, self.observer,
                        self.options or SimOptions())


def shared_loops(jobs: Sequence[Job]) -> list[Loop]:
    """The loop each job runs in a batch: jobs that differ only in the control law and the
    observer share one (:meth:`Loop.union`), so a batch of several controllers compiles one loop."""
    for i, job in enumerate(jobs):
        if not isinstance(job, Job):
            raise ParameterError(f"jobs[{i}] must be a slidingmode.simulation.Job, got {type(job).__name__}",
                                 f"jobs[{i}]", "a Job", job)
    own = [job.own_loop() for job in jobs]
    groups: dict[tuple, list[Loop]] = {}
    for lp in own:
        groups.setdefault(lp.frame(), []).append(lp)
    merged = {k: Loop.union(v) for k, v in groups.items()}
    return [merged[lp.frame()] for lp in own]


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def mp_context():
    return multiprocessing.get_context(start_method())


def _worker_init(paths: list[str], env: dict) -> None:
    """In each worker: the signals of :func:`~slidingmode._workers.worker_signals`; the parent's
    import paths (a user's own components) and cache folder."""
    worker_signals()
    for p in reversed(paths):
        if p not in sys.path:
            sys.path.insert(0, p)
    os.environ.update(env)


def _pool_args() -> tuple:
    env = {k: v for k, v in os.environ.items() if k.startswith("SLIDINGMODE_") or k.startswith("NUMBA_")}
    from slidingmode.params import import_paths

    return (import_paths(), env)


def pool(workers: int) -> ProcessPoolExecutor:
    """A process pool of ``workers`` by :func:`start_method`, set up as :func:`_worker_init` says."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp_context(), initializer=_worker_init,
                               initargs=_pool_args())


def shutdown(executor: ProcessPoolExecutor, grace: float = 1.0) -> None:
    """Stop a pool now (after an interrupt or an error): cancel what has not started and end the
    workers, without waiting for the running jobs. SIGTERM first (a worker's ``finally`` blocks
    run); a worker still there ``grace`` seconds later is killed: its SIGTERM handler runs only
    between Python's steps, so one inside a long native call (numba compiling a loop) kept a
    Ctrl-C waiting 5 s, the grace before. Killed, it leaves nothing half-written: the loop cache
    is written by atomic renames and the lock it held goes with it."""
    procs = list(getattr(executor, "_processes", {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace
    for p in procs:
        p.join(timeout=max(deadline - time.monotonic(), 0.0))
        if p.is_alive():
            p.kill()
            p.join(timeout=grace)


def _run_job(job: Job, loop: Loop, reduce: Callable | None):
    try:
        r = job.run(loop)
    except SimulationDivergedError as exc:
        return exc
    return r if reduce is None else reduce(r)


def _run_chunk(chunk):
    return [_run_job(job, loop, reduce) for job, loop, reduce in chunk]


def _one_step(job: Job) -> Job:
    opts = job.options or SimOptions()
    return Job(job.plant, job.nominal, job.controller, job.reference, job.q0, job.qd0, opts.dt, job.observer,
               replace(opts, log_interval=opts.dt))


def _compile_one(job: Job, loop: Loop) -> bool:
    forget(loop_source(loop)[0])  # missing on disk: compile it there even if loaded here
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
        raise ParameterError(f"loops must be one of {LOOP_SETS}, got {loops!r}", "loops", LOOP_SETS, loops)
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


def missing_loops(jobs: Sequence[Job], loops: str = "shared") -> list[Loop]:
    """The loops ``jobs`` need that the disk cache lacks: what a first run would compile."""
    return [loop for _, loop, key in _distinct_loops(jobs, loops) if not is_cached(key)]


def compile_missing(jobs: Sequence[Job], workers: int | None = None, loops: str = "shared") -> int:
    """Compile every loop ``jobs`` need that the disk cache lacks, in parallel (one loop per worker
    process, each writing it to the cache); returns how many were compiled. Other processes (pool
    or Dask workers on this machine) then load the loops instead of compiling them. ``loops``:
    ``"shared"`` (the loops of :func:`shared_loops`, which batches and sweeps run), ``"own"``
    (each job's own loop, which ``job.run()`` and tuning trials run) or ``"both"``."""
    missing = [(job, loop) for job, loop, key in _distinct_loops(jobs, loops) if not is_cached(key)]
    workers = default_workers() if workers is None else workers
    if len(missing) > 1 and workers > 1:
        ex = pool(min(workers, len(missing)))
        try:
            with starting_workers():  # the workers start at the first submit
                futures = [ex.submit(task, _compile_one, job, loop) for job, loop in missing]
            for f in futures:
                f.result()
        except BaseException:
            shutdown(ex)
            raise
        ex.shutdown()
    else:
        for job, loop in missing:
            _compile_one(job, loop)
    return len(missing)


def simulate_many(jobs: Sequence[Job], *, workers: int | None = None, reduce: Callable | None = None,
                  errors: str = "raise") -> list:
    """Run every job; return ``reduce(result)`` (or the result) per job, in job order.

    ``workers``: processes (default: the cores available; 1 runs in this process, no pool).
    ``errors``: ``"raise"`` (default) raises the first job's divergence after every job has run;
    ``"return"`` puts each :class:`SimulationDivergedError` in its job's place. Ctrl-C stops the
    pool at once (its workers are ended) and is raised here.
    """
    jobs = list(jobs)
    loops = shared_loops(jobs)  # checks every job first
    if errors not in ("raise", "return"):
        raise ParameterError(f"errors must be 'raise' or 'return', got {errors!r}", "errors", "raise or return",
                             errors)
    if reduce is not None and not callable(reduce):
        raise ParameterError(f"reduce must be a function, got {reduce!r}", "reduce", "callable", reduce)
    workers = default_workers() if workers is None else workers
    integer("workers", workers, 1)
    workers = min(workers, max(len(jobs), 1))
    if reduce is not None and workers > 1 and len(jobs) > 1:
        try:  # it goes to the worker processes by pickle
            pickle.dumps(reduce)
        except Exception as exc:  # noqa: BLE001  (pickle raises several kinds)
            raise ParameterError(f"reduce must be picklable to run in the worker processes (a function defined at the "
                                 f"top of a module, not a lambda or a nested function), or pass workers=1; got "
                                 f"{reduce!r} ({type(exc).__name__})", "reduce", "picklable", repr(reduce)) from None
    items = [(job, loop, reduce) for job, loop in zip(jobs, loops, strict=True)]
    if workers == 1 or len(jobs) <= 1:
        outs = _run_chunk(items)
    else:
        compile_missing(jobs, workers)
        if start_method() == "fork":  # workers inherit the loops: load them here once, not in every worker
            for job, loop, _ in _distinct_loops(jobs):
                _compile_one_loaded(job, loop)
        size = max(1, len(items) // (4 * workers))
        chunks = [items[i:i + size] for i in range(0, len(items), size)]
        ex = pool(workers)
        try:
            with starting_workers():  # the workers start at the first submit
                futures = [ex.submit(task, _run_chunk, c) for c in chunks]
            outs = [o for f in futures for o in f.result()]
        except BaseException:
            shutdown(ex)
            raise
        ex.shutdown()
    if errors == "raise":
        for o in outs:
            if isinstance(o, SimulationDivergedError):
                raise o
    return outs


def _compile_one_loaded(job: Job, loop: Loop) -> None:
    try:
        job.run(loop)
    except SimulationDivergedError:
        pass
